"""The annotator's work queue: which sample still needs this person's work.

One query, used by the annotate page after a submit (``GET /api/samples/{stem}/next``)
whatever the way the sample was opened (a queue row, a direct link, "Next unlabeled"):

- ``unlabeled`` samples (anyone may start them);
- ``in_progress`` samples last saved by this user (their own unfinished work), or by nobody
  (imported from disk);
- ``rejected`` samples last saved by this user (sent back to them), or by nobody.

A sample someone else has in progress, or one labeled, accepted or rejected for another
annotator is not this user's work. The order is the stem order after ``after``, wrapping
round to the start, so "that was the last" is said only when none is left anywhere.
"""

from __future__ import annotations

from typing import Any

import sqlalchemy as sa

from app.db import Database
from app.models import Sample

__all__ = ["needs_work", "next_for"]


def needs_work(user_id: int) -> sa.ColumnElement[bool]:
    """The SQL condition "this sample still needs the work of user ``user_id``"."""
    mine_or_nobody = sa.or_(Sample.updated_by_id == user_id, Sample.updated_by_id.is_(None))
    return sa.and_(
        Sample.present.is_(True),
        sa.or_(
            Sample.status == "unlabeled",
            sa.and_(Sample.status.in_(("in_progress", "rejected")), mine_or_nobody),
        ),
    )


def next_for(db: Database, user_id: int, *, after: str) -> dict[str, Any]:
    """The next sample after stem ``after`` (stem order, wrapping round, ``after`` itself
    left out) that still needs the work of user ``user_id`` (:func:`needs_work`):
    ``{"after", "stem" (None: none left), "status", "remaining"}``, ``remaining`` counting
    every such sample but ``after``."""
    cond = sa.and_(needs_work(user_id), Sample.stem != after)
    with db.read() as s:
        remaining = int(s.scalar(sa.select(sa.func.count(Sample.id)).where(cond)) or 0)
        row = s.execute(
            sa.select(Sample.stem, Sample.status).where(cond, Sample.stem > after)
            .order_by(Sample.stem).limit(1)).first()
        if row is None:  # wrap round: the first one before ``after``
            row = s.execute(sa.select(Sample.stem, Sample.status).where(cond)
                            .order_by(Sample.stem).limit(1)).first()
    return {"after": after, "stem": row[0] if row else None, "status": row[1] if row else None,
            "remaining": remaining}
