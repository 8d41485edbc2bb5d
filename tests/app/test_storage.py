"""Storage on SQLite and (when GLASSRECON_TEST_PG_URL is set) PostgreSQL: migrations,
users and tokens, indexing, optimistic versioning under concurrency, audit, reviews."""

from __future__ import annotations

import datetime as dt
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import sqlalchemy as sa
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext

from app.db import Database, current_revision, downgrade, migrate, open_database
from app.errors import Conflict, InvalidInput, NotFound
from app.models import AuditEntry, Base, InstanceAnnotationRow, Review, Sample, User
from app.services import reviews, users
from app.services.annotations import AnnotationService
from app.services.samples import SampleIndex, SampleStore, StemLocks
from glassrecon_core.annotation import load_annotation
from glassrecon_core.groundtruth import build_ground_truth
from glassrecon_core.io.dataset import read_gt

from .conftest import STEMS


class Inst:
    def __init__(self, mask_id: int | None, points: list[list[float]]) -> None:
        self.mask_id = mask_id
        self.points = points


def _services(db: Database, root: Path) -> tuple[SampleIndex, AnnotationService]:
    store = SampleStore(root)
    index = SampleIndex(db, store, interval_s=0)
    return index, AnnotationService(db, store, StemLocks())


# ------------------------------------------------------------------ schema


def test_migrations_create_the_models_schema_and_downgrade(database: Database) -> None:
    assert current_revision(database.engine) == "0002_instance_source"
    with database.engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn, opts={"compare_type": True}),
                                Base.metadata)
    assert diff == []
    downgrade(database.engine)
    assert current_revision(database.engine) is None
    names = set(sa.inspect(database.engine).get_table_names()) - {"alembic_version"}
    assert names == set()
    migrate(database.engine)
    assert current_revision(database.engine) == "0002_instance_source"
    migrate(database.engine)  # idempotent
    assert {"users", "samples", "instances", "annotations", "reviews", "audit_log"} <= set(
        sa.inspect(database.engine).get_table_names())


def test_datetimes_come_back_timezone_aware_utc(database: Database) -> None:
    info, _ = users.add_user(database, "u1", "annotator")
    with database.read() as s:
        user = s.get(User, info.id)
        assert user is not None
        assert user.created_at.tzinfo is not None
        assert abs(user.created_at - dt.datetime.now(dt.UTC)) < dt.timedelta(minutes=5)


def test_sqlite_runs_in_wal_with_full_sync(tmp_path: Path) -> None:
    db = open_database(f"sqlite:///{tmp_path / 'x.db'}")
    with db.engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA synchronous").scalar() == 2  # FULL
        assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    assert db.integrity_check() == "ok"
    db.dispose()


@pytest.mark.parametrize("url", ["sqlite://", "sqlite:///:memory:"])
def test_an_in_memory_database_is_refused_in_one_line(url: str) -> None:
    from app.db import DatabaseError

    with pytest.raises(DatabaseError, match="in-memory SQLite database would lose every user") as e:
        open_database(url)
    assert "\n" not in str(e.value)


# ------------------------------------------------------------------ users


def test_tokens_are_stored_hashed_and_authenticate(database: Database) -> None:
    info, token = users.add_user(database, "alice", "reviewer")
    assert token.startswith("grt_") and len(token) > 40
    with database.read() as s:
        stored = s.scalar(sa.select(User.token_hash).where(User.name == "alice"))
    assert stored == users.hash_token(token) and token not in str(stored)
    assert users.authenticate(database, token) == info
    assert users.authenticate(database, token + "x") is None
    assert users.authenticate(database, "") is None
    _, new = users.rotate_token(database, "alice")
    assert users.authenticate(database, token) is None
    assert users.authenticate(database, new) == info
    users.update_user(database, "alice", active=False)
    assert users.authenticate(database, new) is None


def test_user_errors(database: Database) -> None:
    users.add_user(database, "bob", "annotator")
    with pytest.raises(Conflict):
        users.add_user(database, "bob", "admin")
    with pytest.raises(InvalidInput, match="role"):
        users.add_user(database, "carol", "boss")
    with pytest.raises(InvalidInput, match="name"):
        users.add_user(database, "../x", "admin")
    with pytest.raises(NotFound):
        users.rotate_token(database, "nobody")


def test_last_admin_cannot_be_removed_through_the_app(database: Database) -> None:
    admin, _ = users.add_user(database, "root", "admin")
    with pytest.raises(Conflict, match="no active admin"):
        users.update_user(database, "root", active=False, actor=admin)
    with pytest.raises(Conflict):
        users.update_user(database, "root", role="reviewer", actor=admin)
    users.add_user(database, "root2", "admin")
    assert not users.update_user(database, "root", active=False, actor=admin).active


# ------------------------------------------------------------------ index


def test_index_imports_existing_annotations_and_sees_new_files(
    database: Database, dataset_dir: Path
) -> None:
    index, _ = _services(database, dataset_dir)
    assert index.refresh() == 3
    with database.read() as s:
        rows = {r.stem: r for r in s.scalars(sa.select(Sample))}
        assert set(rows) == set(STEMS)
        assert all(r.status == "labeled" and r.version == 1 for r in rows.values())
        n_ann = s.scalar(sa.select(sa.func.count(InstanceAnnotationRow.id)))
        assert n_ann and n_ann >= 3
        assert s.scalar(sa.select(sa.func.count(AuditEntry.id))
                        .where(AuditEntry.action == "annotation.import")) == 3
    assert index.refresh() == 0  # idempotent
    # a new sample appears (no annotation file): unlabeled
    for sub, ext in (("images", ".png"), ("sensor_depths", ".png"), ("masks", ".png"),
                     ("intrinsics", ".json")):
        src = dataset_dir / sub / f"synth_0000{ext}"
        (dataset_dir / sub / f"extra_1{ext}").write_bytes(src.read_bytes())
    assert index.refresh() == 1
    # a sample's image disappears: not present any more
    (dataset_dir / "images" / "synth_0002.png").unlink()
    index.refresh()
    with database.read() as s:
        rows = {r.stem: r for r in s.scalars(sa.select(Sample))}
        assert rows["extra_1"].status == "unlabeled" and rows["extra_1"].version == 0
        assert not rows["synth_0002"].present
    index.ensure_instances("extra_1")
    with database.read() as s:
        row = s.scalar(sa.select(Sample).where(Sample.stem == "extra_1"))
        assert row is not None and (row.width, row.height) == (160, 120)
        assert len(row.instances) >= 1 and all(i.pixel_count > 0 for i in row.instances)


def test_index_skips_a_broken_annotation_file(database: Database, dataset_dir: Path) -> None:
    (dataset_dir / "annotations" / "synth_0001.json").write_text("{not json")
    index, _ = _services(database, dataset_dir)
    index.refresh()
    with database.read() as s:
        row = s.scalar(sa.select(Sample).where(Sample.stem == "synth_0001"))
        assert row is not None and row.status == "unlabeled" and row.version == 0


# ------------------------------------------------------------------ saves


def _user(database: Database, name: str, role: str = "annotator") -> users.UserInfo:
    return users.add_user(database, name, role)[0]


def _points(database: Database, stem: str) -> list[Inst]:
    with database.read() as s:
        sample = s.scalar(sa.select(Sample).where(Sample.stem == stem))
        assert sample is not None
        return [Inst(r.mask_id, r.points) for r in sample.annotations]


def test_save_bumps_version_writes_files_gt_and_audit(
    database: Database, dataset_dir: Path
) -> None:
    index, svc = _services(database, dataset_dir)
    index.refresh()
    ann = _user(database, "ann")
    stem = STEMS[0]
    items = _points(database, stem)
    gt_before = read_gt(dataset_dir / "evaluation_depths/depths_npy" / f"{stem}.npy")
    moved = [Inst(items[0].mask_id, [[u + 1, v] for u, v in items[0].points]), *items[1:]]
    out = svc.save(stem, moved, version=1, submit=True, user=ann)
    assert out["version"] == 2 and out["status"] == "labeled" and out["updated_by"] == "ann"
    assert out["instances"][0]["points"][0] == [moved[0].points[0][0], moved[0].points[0][1]]
    # the dataset files follow the database
    on_disk = load_annotation(dataset_dir / "annotations" / f"{stem}.json")
    assert on_disk.instances[0].points.tolist() == moved[0].points
    sample = svc.store.load(stem).sample
    expect = build_ground_truth(sample.depth_m, sample.mask, sample.intrinsics, on_disk)
    gt_after = read_gt(dataset_dir / "evaluation_depths/depths_npy" / f"{stem}.npy")
    np.testing.assert_array_equal(gt_after, expect.gt_depth_m)
    assert not np.array_equal(gt_after, gt_before)
    assert (dataset_dir / "completed_depths" / f"{stem}.npy").is_file()
    with database.read() as s:
        row = s.scalar(sa.select(Sample).where(Sample.stem == stem))
        assert row is not None and row.files_version == 2
        entry = s.scalar(sa.select(AuditEntry).where(AuditEntry.action == "annotation.save"))
        assert entry is not None and entry.user_name == "ann"
        assert entry.before["version"] == 1 and entry.after["version"] == 2
        assert entry.after["instances"][0]["points"] == moved[0].points
    with pytest.raises(Conflict) as info:
        svc.save(stem, items, version=1, submit=False, user=ann)
    assert info.value.extra["current_version"] == 2
    assert info.value.extra["current"]["instances"][0]["points"] == moved[0].points


def test_concurrent_saves_from_one_version_one_wins(database: Database, dataset_dir: Path) -> None:
    """Two services (as two server processes would) on one database, saving at once."""
    index, svc1 = _services(database, dataset_dir)
    _, svc2 = _services(database, dataset_dir)
    index.refresh()
    a, b = _user(database, "a"), _user(database, "b")
    stem = STEMS[1]
    base = _points(database, stem)
    results: dict[str, Any] = {}
    barrier = threading.Barrier(2)

    def run(name: str, svc: AnnotationService, user: users.UserInfo, items: list[Inst]) -> None:
        barrier.wait()
        try:
            results[name] = svc.save(stem, items, version=1, submit=False, user=user)
        except Conflict as exc:
            results[name] = exc

    edit_a = [Inst(base[0].mask_id, base[0].points[:-1])]
    edit_b = [Inst(base[0].mask_id, base[0].points)] + base[1:]
    threads = [threading.Thread(target=run, args=("a", svc1, a, edit_a)),
               threading.Thread(target=run, args=("b", svc2, b, edit_b))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    winners = [k for k, v in results.items() if isinstance(v, dict)]
    losers = [k for k, v in results.items() if isinstance(v, Conflict)]
    assert len(winners) == 1 and len(losers) == 1, results
    won = results[winners[0]]
    assert won["version"] == 2
    current = svc1.get(stem)
    assert current["version"] == 2
    assert [i["points"] for i in current["instances"]] == [i["points"] for i in won["instances"]]
    # the loser is told the current version and can save on top of it: nothing is lost
    lost = edit_a if losers[0] == "a" else edit_b
    again = svc1.save(stem, lost, version=results[losers[0]].extra["current_version"],
                      submit=False, user=a if losers[0] == "a" else b)
    assert again["version"] == 3
    with database.read() as s:
        saves = list(s.scalars(sa.select(AuditEntry).where(AuditEntry.action == "annotation.save")
                               .order_by(AuditEntry.id)))
    assert [e.after["version"] for e in saves] == [2, 3]
    assert saves[0].after["instances"] == [{"mask_id": i["mask_id"], "points": i["points"]}
                                           for i in won["instances"]]


def test_reconcile_rewrites_files_that_lag_the_database(
    database: Database, dataset_dir: Path
) -> None:
    index, svc = _services(database, dataset_dir)
    index.refresh()
    ann = _user(database, "ann")
    stem = STEMS[2]
    items = _points(database, stem)
    svc.save(stem, items[:1], version=1, submit=False, user=ann)
    # simulate a crash between commit and file write
    (dataset_dir / "annotations" / f"{stem}.json").write_text('{"instances": []}')
    with database.write() as s:
        s.execute(sa.update(Sample).where(Sample.stem == stem).values(files_version=1))
    assert svc.reconcile_files() == [stem]
    assert len(load_annotation(dataset_dir / "annotations" / f"{stem}.json").instances) == 1
    assert svc.reconcile_files() == []


# ------------------------------------------------------------------ reviews


def test_review_workflow(database: Database, dataset_dir: Path) -> None:
    index, svc = _services(database, dataset_dir)
    index.refresh()
    ann, rev = _user(database, "ann"), _user(database, "rev", "reviewer")
    stem = STEMS[0]
    out = reviews.review(database, stem, decision="reject", reason="wrong instance",
                         comment="pane 2 is the door", version=1, user=rev)
    assert out["status"] == "rejected" and out["review"]["reason"] == "wrong instance"
    with pytest.raises(Conflict, match="only labeled"):
        reviews.review(database, stem, decision="accept", reason=None, comment=None,
                       version=None, user=rev)
    items = _points(database, stem)
    assert svc.save(stem, items, version=1, submit=False, user=ann)["status"] == "in_progress"
    with pytest.raises(Conflict):
        reviews.review(database, stem, decision="accept", reason=None, comment=None,
                       version=None, user=rev)
    svc.save(stem, items, version=2, submit=True, user=ann)
    with pytest.raises(Conflict, match="stale"):
        reviews.review(database, stem, decision="accept", reason=None, comment=None,
                       version=2, user=rev)
    with pytest.raises(InvalidInput, match="reason"):
        reviews.review(database, stem, decision="reject", reason=" ", comment=None,
                       version=3, user=rev)
    assert reviews.review(database, stem, decision="accept", reason=None, comment=None,
                          version=3, user=rev)["status"] == "accepted"
    with pytest.raises(Conflict, match="accepted"):
        svc.save(stem, items, version=3, submit=True, user=ann)
    hist = reviews.list_reviews(database, stem)
    assert [r["decision"] for r in hist] == ["accept", "reject"]
    with database.read() as s:
        assert s.scalar(sa.select(sa.func.count(Review.id))) == 2
        actions = [e.action for e in s.scalars(sa.select(AuditEntry).order_by(AuditEntry.id))]
    assert actions[-1] == "review.accept" and "review.reject" in actions
