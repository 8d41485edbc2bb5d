"""Reviews: a reviewer accepts or rejects the labeled version of a sample.

``labeled -> accepted | rejected``; a rejection carries a reason and a comment and sends
the sample back to the annotators (their next save moves it to ``in_progress``).
A review writes no dataset file; a database that cannot store it (disk full, read-only)
is answered 507/503 with nothing recorded.
"""

from __future__ import annotations

from typing import Any, Literal, cast

import sqlalchemy as sa
from sqlalchemy.orm import Session

from app.db import Database
from app.errors import Conflict, InvalidInput
from app.models import Review, Sample, User, utcnow
from app.services import audit
from app.services.samples import get_sample_row
from app.services.storage import guard_database_write
from app.services.users import UserInfo

__all__ = ["REJECT_REASONS", "latest_reviews", "list_reviews", "review", "review_to_json"]

#: Suggested reasons (the pages offer them; any short text is accepted).
REJECT_REASONS = (
    "points not on the glass frame",
    "wrong instance",
    "instance missing",
    "plane does not fit",
    "mask is wrong",
    "other",
)


def review_to_json(r: Review, reviewer: User | None = None) -> dict[str, Any]:
    who = reviewer if reviewer is not None else r.reviewer
    return {
        "id": r.id,
        "version": r.version,
        "decision": r.decision,
        "reason": r.reason,
        "comment": r.comment,
        "reviewer": who.name if who else None,
        "created_at": r.created_at.isoformat(),
    }


def review(
    db: Database,
    stem: str,
    *,
    decision: Literal["accept", "reject"],
    reason: str | None,
    comment: str | None,
    version: int | None,
    user: UserInfo,
) -> dict[str, Any]:
    """Record a decision on ``stem``'s labeled annotation. 409 unless the sample is
    ``labeled`` (and at ``version``, when given); a rejection needs a ``reason``."""
    if decision == "reject" and not (reason and reason.strip()):
        raise InvalidInput("reason", "a rejection needs a reason")
    # a database that refuses the write (disk full, read-only) is a 507/503, not a 500
    with guard_database_write(unchanged=f"the review was not recorded; {stem!r} is unchanged"), \
            db.write() as s:
        sample = get_sample_row(s, stem)
        if version is not None and version != sample.version:
            raise Conflict(
                f"stale version {version}: {stem!r} is at version {sample.version}; reload it",
                current_version=sample.version, status=sample.status,
            )
        if sample.status != "labeled":
            raise Conflict(
                f"{stem!r} is {sample.status}; only labeled samples can be reviewed",
                current_version=sample.version, status=sample.status,
            )
        new_status = "accepted" if decision == "accept" else "rejected"
        res = cast(sa.CursorResult[Any], s.execute(
            sa.update(Sample)
            .where(Sample.id == sample.id, Sample.version == sample.version,
                   Sample.status == "labeled")
            .values(status=new_status)
            .execution_options(synchronize_session=False)
        ))
        if res.rowcount != 1:  # pragma: no cover - concurrent change in another process
            raise Conflict(f"{stem!r} changed meanwhile; reload it")
        r = Review(sample_id=sample.id, version=sample.version, reviewer_id=user.id,
                   decision=decision, reason=(reason or None), comment=(comment or None),
                   created_at=utcnow())
        s.add(r)
        s.flush()
        audit.record(s, action=f"review.{decision}", user_id=user.id, user_name=user.name,
                     sample=sample, before={"status": "labeled", "version": sample.version},
                     after={"status": new_status, "version": sample.version,
                            "reason": r.reason, "comment": r.comment})
        reviewer = s.get(User, user.id)
        return {"stem": stem, "status": new_status, "version": sample.version,
                "review": review_to_json(r, reviewer)}


def list_reviews(db: Database, stem: str) -> list[dict[str, Any]]:
    """Every review of ``stem``, newest first."""
    with db.read() as s:
        sample = get_sample_row(s, stem)
        rows = s.scalars(sa.select(Review).where(Review.sample_id == sample.id)
                         .order_by(Review.id.desc()))
        return [review_to_json(r) for r in rows]


def latest_reviews(s: Session, sample_ids: list[int]) -> dict[int, dict[str, Any]]:
    """The newest review of each of ``sample_ids`` that has one."""
    if not sample_ids:
        return {}
    newest = (
        sa.select(sa.func.max(Review.id))
        .where(Review.sample_id.in_(sample_ids))
        .group_by(Review.sample_id)
    )
    rows = s.scalars(sa.select(Review).where(Review.id.in_(newest)))
    return {r.sample_id: review_to_json(r) for r in rows}
