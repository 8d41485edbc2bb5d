"""GET /api/samples/{stem}/next (the sample that still needs this person's work) and
GET /api/samples/{stem}/sessions (saves grouped into editing sessions): issue 26, 1 and 9."""

from __future__ import annotations

import datetime as dt
from typing import Any

import sqlalchemy as sa

from app.models import AuditEntry, Sample

from .conftest import STEMS, Env, instances_of


def _set(env: Env, stem: str, status: str, by: str | None) -> None:
    """Give ``stem`` a status and a last editor directly in the database (test setup)."""
    from app.models import User

    with env.services.db.write() as s:
        uid = s.scalar(sa.select(User.id).where(User.name == by)) if by else None
        s.execute(sa.update(Sample).where(Sample.stem == stem)
                  .values(status=status, updated_by_id=uid))


def _next(env: Env, stem: str, who: str = "annotator") -> dict[str, Any]:
    r = env.client.get(f"/api/samples/{stem}/next", headers=env.h(who))
    assert r.status_code == 200, r.text
    return r.json()


def test_next_is_this_users_work_in_stem_order_wrapping_round(env: Env) -> None:
    a, b, c = STEMS
    _set(env, a, "labeled", "annotator")
    _set(env, b, "labeled", "annotator")
    _set(env, c, "unlabeled", None)
    # from a: b is labeled (done), c is unlabeled
    assert _next(env, a) == {"after": a, "stem": c, "status": "unlabeled", "remaining": 1}
    # from c itself: nothing else needs work (c is left out)
    assert _next(env, c)["stem"] is None and _next(env, c)["remaining"] == 0
    # wrap round: from c, a rejected sample of this annotator before it
    _set(env, a, "rejected", "annotator")
    assert _next(env, c) == {"after": c, "stem": a, "status": "rejected", "remaining": 1}


def test_someone_elses_work_is_not_mine(env: Env) -> None:
    a, b, c = STEMS
    _set(env, a, "labeled", "annotator")
    _set(env, b, "in_progress", "annotator2")  # another annotator's unfinished sample
    _set(env, c, "rejected", "annotator2")     # sent back to the other annotator
    assert _next(env, a)["stem"] is None
    assert _next(env, a, "annotator2") == {"after": a, "stem": b, "status": "in_progress",
                                           "remaining": 2}
    _set(env, c, "in_progress", "annotator")   # my own work in progress
    assert _next(env, a)["stem"] == c
    _set(env, c, "accepted", "annotator")
    assert _next(env, a)["stem"] is None


def test_next_after_a_stem_that_does_not_exist_and_needs_sign_in(env: Env) -> None:
    _set(env, STEMS[0], "unlabeled", None)
    assert _next(env, "zzz")["stem"] == STEMS[0]  # after the last name: round to the first
    assert env.client.get(f"/api/samples/{STEMS[0]}/next").status_code == 401


def _save(env: Env, stem: str, version: int, *, submit: bool, who: str = "annotator") -> int:
    items = instances_of(env.client.get(f"/api/samples/{stem}/annotation", headers=env.h(who)).json())
    r = env.client.put(f"/api/samples/{stem}/annotation", headers=env.h(who),
                       json={"version": version, "instances": items, "submit": submit})
    assert r.status_code == 200, r.text
    return int(r.json()["version"])


def _age_saves(env: Env, minutes: list[float]) -> None:
    """Put the audit entries' times at the given minutes (in order of the entries)."""
    t0 = dt.datetime(2026, 12, 24, 9, 0, tzinfo=dt.UTC)
    with env.services.db.write() as s:
        rows = list(s.scalars(sa.select(AuditEntry).where(
            AuditEntry.action.in_(("annotation.save", "review.reject", "review.accept")))
            .order_by(AuditEntry.id)))
        assert len(rows) == len(minutes)
        for row, m in zip(rows, minutes, strict=True):
            row.at = t0 + dt.timedelta(minutes=m)


def test_autosaves_are_grouped_into_editing_sessions(env: Env) -> None:
    stem = STEMS[0]
    v = env.client.get(f"/api/samples/{stem}/annotation", headers=env.h("annotator")).json()["version"]
    v0 = v
    for _ in range(15):
        v = _save(env, stem, v, submit=False)
    # three sittings: 5 saves, an hour's pause, 6 saves, a night, 4 saves
    _age_saves(env, [0, 1, 2, 3, 4, 64, 65, 66, 67, 68, 69, 900, 901, 902, 903])
    r = env.client.get(f"/api/samples/{stem}/sessions", headers=env.h("reviewer"))
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["saves"] == 15 and out["submits"] == 0
    assert [x["saves"] for x in out["sessions"]] == [4, 6, 5]  # newest first
    assert out["sessions"][-1]["from_version"] == v0
    assert out["sessions"][0]["to_version"] == v == v0 + 15
    assert out["sessions"][0]["user"] == "annotator"
    assert not any(x["submitted"] for x in out["sessions"])


def test_a_submit_and_a_review_end_a_session(env: Env) -> None:
    stem = STEMS[1]
    v = env.client.get(f"/api/samples/{stem}/annotation", headers=env.h("annotator")).json()["version"]
    v = _save(env, stem, v, submit=False)
    v = _save(env, stem, v, submit=True)
    r = env.client.post(f"/api/samples/{stem}/review", headers=env.h("reviewer"),
                        json={"decision": "reject", "reason": "mask is wrong", "comment": "x",
                              "version": v})
    assert r.status_code == 200, r.text
    v = _save(env, stem, v, submit=False)
    v = _save(env, stem, v, submit=False, who="annotator2")
    _age_saves(env, [0, 1, 2, 3, 4])
    out = env.client.get(f"/api/samples/{stem}/sessions", headers=env.h("annotator")).json()
    assert [(x["user"], x["saves"], x["submitted"]) for x in out["sessions"]] == [
        ("annotator2", 1, False), ("annotator", 1, False), ("annotator", 2, True)]
    assert out["submits"] == 1 and out["saves"] == 4
