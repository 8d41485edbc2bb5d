"""The audit log: one row per change (who, what, when, before/after as JSON)."""

from __future__ import annotations

from typing import Any

from sqlalchemy.orm import Session

from app.models import AuditEntry, Sample, User

__all__ = ["record"]


def record(
    session: Session,
    *,
    action: str,
    user: User | None = None,
    user_id: int | None = None,
    user_name: str | None = None,
    sample: Sample | None = None,
    sample_id: int | None = None,
    target: str | None = None,
    before: Any = None,
    after: Any = None,
) -> AuditEntry:
    """Add an audit entry to ``session`` (committed with the change it describes).

    action: dotted verb, e.g. ``annotation.save``, ``review.reject``, ``user.add``.
    target: what it acted on (a stem, a user name).
    """
    entry = AuditEntry(
        action=action,
        user_id=user.id if user is not None else user_id,
        user_name=user.name if user is not None else user_name,
        sample_id=sample.id if sample is not None else sample_id,
        target=target if target is not None else (sample.stem if sample is not None else None),
        before=before,
        after=after,
    )
    session.add(entry)
    return entry
