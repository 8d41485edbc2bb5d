"""A save, review or export is one unit: when a file or the database cannot be written,
nothing is committed and no file changes (503, or 507 for a full disk, with a detail
naming what could not be written), and the same request succeeds once the fault is gone.

Faults are injected three ways: monkeypatched ``os`` calls raising the errno a full or
read-only disk gives (tests run as root, so ``chmod`` alone would not stop a write), a
file where a folder should be, and (when the test may mount: root with ``unshare``) a real
read-only bind mount and a real full tmpfs, in a private mount namespace of a child
process so that nothing outlives the test.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import sqlite3
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import sqlalchemy as sa

from app.models import AuditEntry, Sample
from glassrecon_core.io import dataset

from .conftest import STEMS, Env, instances_of

STEM = STEMS[0]
ANN = f"/api/samples/{STEM}/annotation"
WRITTEN = ("annotations", "evaluation_depths", "completed_depths")


def _snapshot(root: Path) -> dict[str, bytes]:
    """Every file (temporary ones included) under the folders a save writes."""
    out = {}
    for top in WRITTEN:
        for p in sorted((root / top).rglob("*")):
            if p.is_file():
                out[p.relative_to(root).as_posix()] = p.read_bytes()
    return out


def _edited(env: Env) -> dict[str, Any]:
    """A valid save of STEM from version 1 whose files differ from the current ones."""
    items = instances_of(env.client.get(ANN, headers=env.h("annotator")).json())
    items[0]["points"][0][0] += 1.0
    return {"version": 1, "instances": items, "submit": True}


def _audit_count(env: Env) -> int:
    with env.services.db.read() as s:
        return int(s.scalar(sa.select(sa.func.count(AuditEntry.id))) or 0)


def _assert_nothing_changed(env: Env, before: dict[str, bytes], audits: int) -> None:
    state = env.client.get(ANN, headers=env.h("annotator")).json()
    assert state["version"] == 1 and state["status"] == "labeled"
    assert _snapshot(env.root) == before  # no file changed, no temporary file left
    assert _audit_count(env) == audits


def _assert_retry_succeeds(env: Env, body: dict[str, Any], before: dict[str, bytes]) -> None:
    r = env.client.put(ANN, json=body, headers=env.h("annotator"))
    assert r.status_code == 200, r.text  # not 409: the failed save committed nothing
    assert r.json()["version"] == 2
    after = _snapshot(env.root)
    for rel in (f"annotations/{STEM}.json", f"evaluation_depths/depths_npy/{STEM}.npy",
                f"completed_depths/{STEM}.npy"):
        assert rel in after and after[rel] != before.get(rel), rel
    assert not [k for k in after if k.endswith(".tmp")]
    with env.services.db.read() as s:
        row = s.scalar(sa.select(Sample).where(Sample.stem == STEM))
        assert row is not None and row.files_version == row.version == 2


def _failing(real: Callable[..., Any], code: int, when: Callable[[str], bool]) -> Callable[..., Any]:
    def fake(path: Any, *args: Any, **kwargs: Any) -> Any:
        if when(os.fspath(path) if isinstance(path, str | os.PathLike) else ""):
            raise OSError(code, os.strerror(code), os.fspath(path))
        return real(path, *args, **kwargs)
    return fake


# ------------------------------------------------------------------ injected faults


@pytest.mark.parametrize(("code", "status", "folder"), [
    (errno.EROFS, 503, "annotations"),
    (errno.EACCES, 503, "annotations"),
    (errno.ENOSPC, 507, "depths_npy"),  # the second file of the save: the first is undone
    (errno.EROFS, 503, "completed_depths"),
])
def test_a_file_that_cannot_be_created_commits_nothing(
    env: Env, monkeypatch: pytest.MonkeyPatch, code: int, status: int, folder: str
) -> None:
    body = _edited(env)
    before, audits = _snapshot(env.root), _audit_count(env)
    with monkeypatch.context() as m:
        m.setattr(os, "open", _failing(os.open, code, lambda p: f"/{folder}/" in p
                                        and p.endswith(".tmp")))
        r = env.client.put(ANN, json=body, headers=env.h("annotator"))
    assert r.status_code == status, r.text
    out = r.json()
    assert f"{folder}/{STEM}." in out["detail"] and os.strerror(code) in out["detail"]
    assert "nothing was saved" in out["detail"] and "still at version 1" in out["detail"]
    assert out["errno"] == errno.errorcode[code]
    _assert_nothing_changed(env, before, audits)
    _assert_retry_succeeds(env, body, before)


def test_a_full_disk_at_fsync_is_507_and_commits_nothing(
    env: Env, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Delayed allocation: the write() succeeds and the disk-full error comes at fsync."""
    body = _edited(env)
    before, audits = _snapshot(env.root), _audit_count(env)
    real_fsync = os.fsync

    def fsync(fd: int) -> None:
        name = os.readlink(f"/proc/self/fd/{fd}")
        if name.endswith(".tmp") and ".npy." in name:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real_fsync(fd)

    if not os.path.isdir("/proc/self/fd"):
        pytest.skip("needs /proc/self/fd to tell the files apart")
    with monkeypatch.context() as m:
        m.setattr(os, "fsync", fsync)
        r = env.client.put(ANN, json=body, headers=env.h("annotator"))
    assert r.status_code == 507, r.text
    assert f"evaluation_depths/depths_npy/{STEM}.npy" in r.json()["detail"]
    assert "No space left on device" in r.json()["detail"]
    _assert_nothing_changed(env, before, audits)
    _assert_retry_succeeds(env, body, before)


def test_a_file_where_a_folder_should_be_is_503(env: Env) -> None:
    body = _edited(env)
    original = _snapshot(env.root)
    folder = env.root / "completed_depths"  # the synthetic dataset has none yet
    if folder.is_dir():
        shutil.rmtree(folder)
    folder.write_text("not a folder")
    before, audits = _snapshot(env.root), _audit_count(env)
    r = env.client.put(ANN, json=body, headers=env.h("annotator"))
    assert r.status_code == 503, r.text
    assert f"completed_depths/{STEM}.npy" in r.json()["detail"]
    _assert_nothing_changed(env, before, audits)
    assert folder.read_text() == "not a folder"
    folder.unlink()
    _assert_retry_succeeds(env, body, original)


def _full_database(env: Env, table: str) -> Callable[[], None]:
    """Make every INSERT/UPDATE of ``table`` fail as SQLite does on a full disk; returns
    the function that clears the fault."""
    engine = env.services.db.engine

    def boom(_conn: Any, _cursor: Any, statement: str, *_args: Any) -> None:
        head = statement.lstrip().upper()
        if head.startswith((f"INSERT INTO {table.upper()}", f"UPDATE {table.upper()}")):
            err = sqlite3.OperationalError("database or disk is full")
            err.sqlite_errorname = "SQLITE_FULL"  # type: ignore[attr-defined]
            raise err

    sa.event.listen(engine, "before_cursor_execute", boom)
    return lambda: sa.event.remove(engine, "before_cursor_execute", boom)


def test_a_full_database_is_507_and_removes_the_staged_files(env: Env) -> None:
    body = _edited(env)
    before, audits = _snapshot(env.root), _audit_count(env)
    clear = _full_database(env, "samples")
    try:
        r = env.client.put(ANN, json=body, headers=env.h("annotator"))
    finally:
        clear()
    assert r.status_code == 507, r.text
    assert "database" in r.json()["detail"] and "nothing was saved" in r.json()["detail"]
    _assert_nothing_changed(env, before, audits)
    _assert_retry_succeeds(env, body, before)


def test_a_review_the_database_cannot_store_is_507_and_recorded_nowhere(env: Env) -> None:
    review = f"/api/samples/{STEMS[1]}/review"
    clear = _full_database(env, "reviews")
    try:
        r = env.client.post(review, json={"decision": "accept", "version": 1},
                            headers=env.h("reviewer"))
    finally:
        clear()
    assert r.status_code == 507, r.text
    assert "review was not recorded" in r.json()["detail"]
    detail = env.client.get(f"/api/samples/{STEMS[1]}", headers=env.h("reviewer")).json()
    assert detail["status"] == "labeled" and detail["last_review"] is None
    r = env.client.post(review, json={"decision": "accept", "version": 1},
                        headers=env.h("reviewer"))
    assert r.status_code == 200 and r.json()["status"] == "accepted"


def test_a_failed_rename_after_the_commit_is_repaired_from_the_database(
    env: Env, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The documented gap: the temporary files were written, the commit succeeded, then a
    rename failed. The save stands (200), the files are rewritten at the next start."""
    body = _edited(env)
    before = _snapshot(env.root)
    with monkeypatch.context() as m:
        m.setattr(os, "replace", _failing(os.replace, errno.EROFS, lambda p: p.endswith(".tmp")))
        r = env.client.put(ANN, json=body, headers=env.h("annotator"))
    assert r.status_code == 200 and r.json()["version"] == 2
    assert _snapshot(env.root) == before  # not replaced, and the temporary files are gone
    with env.services.db.read() as s:
        row = s.scalar(sa.select(Sample).where(Sample.stem == STEM))
        assert row is not None and row.files_version == 1 and row.version == 2
    from app.main import create_app

    create_app(dataset=env.root, reindex_interval_s=0).state.services.db.dispose()  # restart
    assert json.loads((env.root / "annotations" / f"{STEM}.json").read_text())[
        "instances"][0]["points"][0][0] == body["instances"][0]["points"][0][0]


def test_export_refuses_samples_whose_files_cannot_be_brought_up_to_date(
    env: Env, monkeypatch: pytest.MonkeyPatch
) -> None:
    stem = STEMS[1]
    assert env.client.post(f"/api/samples/{stem}/review", json={"decision": "accept"},
                           headers=env.h("reviewer")).status_code == 200
    with env.services.db.write() as s:  # its files lag the database (a crash after commit)
        s.execute(sa.update(Sample).where(Sample.stem == stem).values(files_version=0))
    with monkeypatch.context() as m:
        m.setattr(os, "open", _failing(os.open, errno.EROFS, lambda p: p.endswith(".tmp")))
        r = env.client.get("/api/export", headers=env.h("reviewer"))
    assert r.status_code == 503, r.text
    assert stem in r.json()["detail"] and "nothing was exported" in r.json()["detail"]
    r = env.client.get("/api/export", headers=env.h("reviewer"))
    assert r.status_code == 200 and r.headers["X-Sample-Count"] == "1"


def test_an_export_zip_that_does_not_fit_is_507(env: Env, monkeypatch: pytest.MonkeyPatch) -> None:
    import tempfile

    def full(*_a: Any, **_k: Any) -> Any:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(tempfile, "TemporaryFile", full)
    r = env.client.get("/api/export?status=labeled", headers=env.h("reviewer"))
    assert r.status_code == 507, r.text
    assert "export zip" in r.json()["detail"] and "nothing was exported" in r.json()["detail"]


# ------------------------------------------------------------------ real mounts


_CHILD = """
import json, sys
from fastapi.testclient import TestClient
from app.main import create_app
root, token, body = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
c = TestClient(create_app(dataset=root, reindex_interval_s=0), raise_server_exceptions=False)
h = {"Authorization": "Bearer " + token}
r = c.put("/api/samples/%s/annotation" % body.pop("stem"), json=body, headers=h)
print(json.dumps({"status": r.status_code, "body": r.json()}))
"""


def _can_mount() -> bool:
    if os.geteuid() != 0 or shutil.which("unshare") is None or shutil.which("mount") is None:
        return False
    probe = subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c",
                            "mount -t tmpfs -o size=4k tmpfs /mnt"], capture_output=True)
    return probe.returncode == 0


@pytest.fixture
def in_mount_namespace() -> Iterator[Callable[[str, Env, dict[str, Any]], dict[str, Any]]]:
    if not _can_mount():
        pytest.skip("needs root and unshare/mount (a private mount namespace)")

    def run(setup: str, env: Env, body: dict[str, Any]) -> dict[str, Any]:
        script = f"set -e\n{setup}\nexec \"$PY\" -c \"$CHILD\" \"$ROOT\" \"$TOKEN\" \"$BODY\"\n"
        proc = subprocess.run(
            ["unshare", "-m", "--propagation", "private", "sh", "-c", script],
            capture_output=True, text=True, timeout=120,
            env={**os.environ, "PY": sys.executable, "CHILD": _CHILD, "ROOT": str(env.root),
                 "TOKEN": env.tokens["annotator"], "BODY": json.dumps({**body, "stem": STEM})},
        )
        assert proc.returncode == 0, proc.stderr[-3000:]
        return json.loads(proc.stdout.strip().splitlines()[-1])

    yield run


def test_a_real_read_only_annotations_folder(env: Env, in_mount_namespace: Any) -> None:
    body = _edited(env)
    before, audits = _snapshot(env.root), _audit_count(env)
    out = in_mount_namespace(
        'mount --bind "$ROOT/annotations" "$ROOT/annotations"\n'
        'mount -o remount,ro,bind "$ROOT/annotations"', env, body)
    assert out["status"] == 503, out
    assert f"annotations/{STEM}.json" in out["body"]["detail"]
    assert "Read-only file system" in out["body"]["detail"]
    _assert_nothing_changed(env, before, audits)
    _assert_retry_succeeds(env, body, before)


@pytest.mark.slow
def test_a_really_full_disk(env: Env, in_mount_namespace: Any, tmp_path: Path) -> None:
    """The GT folder on a tmpfs that holds its current files and not one byte more."""
    body = _edited(env)
    before, audits = _snapshot(env.root), _audit_count(env)
    saved = tmp_path / "gt_copy"
    shutil.copytree(env.root / dataset.GT_DIR, saved)
    gt = env.root / dataset.GT_DIR
    out = in_mount_namespace(
        f'mount -t tmpfs -o size=1m tmpfs "{gt}"\n'
        f'cp -a "{saved}/." "{gt}/"\n'
        f'head -c 2000000 /dev/zero > "{gt}/filler" 2>/dev/null || true', env, body)
    assert out["status"] == 507, out
    assert f"depths_npy/{STEM}.npy" in out["body"]["detail"]
    assert "No space left on device" in out["body"]["detail"]
    _assert_nothing_changed(env, before, audits)
    _assert_retry_succeeds(env, body, before)


@pytest.mark.parametrize("at", ["open", "fsync"])
def test_a_mask_save_on_a_full_disk_names_the_file(env: Env, monkeypatch: pytest.MonkeyPatch,
                                                   at: str) -> None:
    """Issue 23: the 507 of a mask save said "could not write a file" (its crash copy's
    fsync names no file); it names the path, as the annotation save does."""
    import base64

    import cv2

    url = f"/api/samples/{STEM}/mask"
    mask = cv2.imread(str(dataset.sample_paths(env.root, STEM).mask), cv2.IMREAD_UNCHANGED)
    mask[:4, :4] = 9
    body = {"version": 1, "png": base64.b64encode(cv2.imencode(".png", mask)[1].tobytes()).decode()}
    before, audits = _snapshot(env.root), _audit_count(env)
    stored = dataset.sample_paths(env.root, STEM).mask.read_bytes()
    if at == "fsync" and not os.path.isdir("/proc/self/fd"):
        pytest.skip("needs /proc/self/fd to tell the files apart")
    real_fsync = os.fsync

    def fsync(fd: int) -> None:
        if os.readlink(f"/proc/self/fd/{fd}").endswith(".tmp"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real_fsync(fd)

    with monkeypatch.context() as m:
        if at == "open":
            m.setattr(os, "open", _failing(os.open, errno.ENOSPC, lambda p: p.endswith(".tmp")))
        else:
            m.setattr(os, "fsync", fsync)
        r = env.client.put(url, json=body, headers=env.h("annotator"))
    assert r.status_code == 507, r.text
    out = r.json()
    want = f".glassrecon/mask-pending/{STEM}.2.png"
    assert f"could not write {want}: No space left on device (ENOSPC)" in out["detail"], out
    assert out["path"] == want and "nothing was saved" in out["detail"]
    assert "a file" not in out["detail"]
    _assert_nothing_changed(env, before, audits)
    assert dataset.sample_paths(env.root, STEM).mask.read_bytes() == stored
    r = env.client.put(url, json=body, headers=env.h("annotator"))
    assert r.status_code == 200 and r.json()["version"] == 2, r.text
