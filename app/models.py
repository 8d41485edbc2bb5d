"""Database tables (SQLAlchemy 2 ORM). The schema itself is created by the alembic
migrations in ``app/migrations``; a test checks that they agree.

Tables: ``users`` (name, role, hashed token), ``samples`` (one row per dataset sample, with
its workflow status and annotation ``version``), ``instances`` (glass instances of a
sample's mask), ``annotations`` (per annotated instance: clicked points and the fit
saved with them), ``reviews`` and ``audit_log`` (who did what when, before/after).
"""

from __future__ import annotations

import datetime as dt
from typing import Any, Literal

import sqlalchemy as sa
from sqlalchemy.engine import Dialect
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

__all__ = [
    "ROLES",
    "STATUSES",
    "STATUS_LABELS",
    "AuditEntry",
    "Base",
    "Instance",
    "InstanceAnnotationRow",
    "Review",
    "Role",
    "Sample",
    "Status",
    "User",
    "UTCDateTime",
    "utcnow",
]

Role = Literal["annotator", "reviewer", "admin"]
ROLES: tuple[Role, ...] = ("annotator", "reviewer", "admin")
Status = Literal["unlabeled", "in_progress", "labeled", "accepted", "rejected"]
STATUSES: tuple[Status, ...] = ("unlabeled", "in_progress", "labeled", "accepted", "rejected")
#: The words the pages show for the statuses (static/js/api.js STATUS_LABELS says the same;
#: tests/app/test_viewer_server.py checks that they agree): the 3D view and the demo use these.
STATUS_LABELS: dict[str, str] = {"unlabeled": "Unlabeled", "in_progress": "In progress",
                                 "labeled": "Labeled", "accepted": "Accepted", "rejected": "Rejected"}


def utcnow() -> dt.datetime:
    """Now, timezone-aware UTC."""
    return dt.datetime.now(dt.UTC)


class UTCDateTime(sa.types.TypeDecorator[dt.datetime]):
    """Timezone-aware UTC datetimes on every backend (SQLite stores them naive)."""

    impl = sa.DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: dt.datetime | None, dialect: Dialect) -> Any:
        if value is None:
            return None
        if value.tzinfo is None:
            value = value.replace(tzinfo=dt.UTC)
        value = value.astimezone(dt.UTC)
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value: Any, dialect: Dialect) -> dt.datetime | None:
        if value is None:
            return None
        assert isinstance(value, dt.datetime)
        return value.replace(tzinfo=dt.UTC) if value.tzinfo is None else value.astimezone(dt.UTC)


NAMING = {
    "ix": "ix_%(table_name)s_%(column_0_N_name)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


class Base(DeclarativeBase):
    metadata = sa.MetaData(naming_convention=NAMING)


class User(Base):
    """An account. The token itself is never stored: only its SHA-256 (tokens are 256-bit
    random, so a fast hash is enough; lookups go by hash)."""

    __tablename__ = "users"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(sa.String(64), unique=True)
    role: Mapped[str] = mapped_column(sa.String(16))
    token_hash: Mapped[str] = mapped_column(sa.String(64), unique=True)
    active: Mapped[bool] = mapped_column(default=True)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    token_created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)

    __table_args__ = (
        sa.CheckConstraint("role IN ('annotator', 'reviewer', 'admin')", name="role"),
    )


class Sample(Base):
    """One sample of the dataset folder.

    version: number of annotation saves (0 = never annotated); a save must name the
    version it started from. files_version: the version whose annotation JSON and GT
    files are on disk (behind ``version`` only after a crash; fixed at startup).
    width/height and the instances are filled when the mask is first read
    (``mask_signature`` says which mask file they came from).
    """

    __tablename__ = "samples"

    id: Mapped[int] = mapped_column(primary_key=True)
    stem: Mapped[str] = mapped_column(sa.String(200), unique=True)
    status: Mapped[str] = mapped_column(sa.String(16), default="unlabeled", index=True)
    version: Mapped[int] = mapped_column(default=0)
    files_version: Mapped[int] = mapped_column(default=0)
    present: Mapped[bool] = mapped_column(default=True)
    width: Mapped[int | None] = mapped_column(default=None)
    height: Mapped[int | None] = mapped_column(default=None)
    mask_signature: Mapped[str | None] = mapped_column(sa.String(64), default=None)
    indexed_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    updated_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime(), default=None)
    updated_by_id: Mapped[int | None] = mapped_column(
        sa.ForeignKey("users.id", ondelete="SET NULL"), default=None
    )

    instances: Mapped[list[Instance]] = relationship(
        back_populates="sample", cascade="all, delete-orphan", order_by="Instance.mask_id"
    )
    annotations: Mapped[list[InstanceAnnotationRow]] = relationship(
        back_populates="sample",
        cascade="all, delete-orphan",
        order_by="InstanceAnnotationRow.position",
    )
    updated_by: Mapped[User | None] = relationship()

    __table_args__ = (
        sa.CheckConstraint(
            "status IN ('unlabeled', 'in_progress', 'labeled', 'accepted', 'rejected')",
            name="status",
        ),
        sa.CheckConstraint("version >= 0", name="version"),
    )


class Instance(Base):
    """A glass instance of a sample's mask: id 1..K, pixel count, bounding box (pixels,
    inclusive x0, y0, exclusive x1, y1)."""

    __tablename__ = "instances"

    id: Mapped[int] = mapped_column(primary_key=True)
    sample_id: Mapped[int] = mapped_column(sa.ForeignKey("samples.id", ondelete="CASCADE"))
    mask_id: Mapped[int]
    pixel_count: Mapped[int]
    bbox: Mapped[list[int]] = mapped_column(sa.JSON)

    sample: Mapped[Sample] = relationship(back_populates="instances")

    __table_args__ = (sa.UniqueConstraint("sample_id", "mask_id"),)


class InstanceAnnotationRow(Base):
    """One annotated instance of the current annotation of a sample.

    points: [[u, v], ...] pixels. plane: {"normal": [3], "offset": m} or null.
    residuals_mm: per point, null for points not used in the fit. warnings: the fit's
    [{code, message, point_index}]. version: the sample version this row was saved at.
    source: suggested (a suggestion accepted unchanged), edited (a suggestion then changed)
    or manual (migration 0002_instance_source).
    """

    __tablename__ = "annotations"

    id: Mapped[int] = mapped_column(primary_key=True)
    sample_id: Mapped[int] = mapped_column(
        sa.ForeignKey("samples.id", ondelete="CASCADE"), index=True
    )
    position: Mapped[int]
    version: Mapped[int]
    mask_id: Mapped[int | None]
    points: Mapped[list[list[float]]] = mapped_column(sa.JSON)
    plane: Mapped[dict[str, Any] | None] = mapped_column(sa.JSON, default=None)
    residuals_mm: Mapped[list[float | None] | None] = mapped_column(sa.JSON, default=None)
    rms_mm: Mapped[float | None] = mapped_column(default=None)
    hull_ratio: Mapped[float | None] = mapped_column(default=None)
    matched_id: Mapped[int | None] = mapped_column(default=None)
    border_jump_mm: Mapped[float | None] = mapped_column(default=None)
    warnings: Mapped[list[dict[str, Any]] | None] = mapped_column(sa.JSON, default=None)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    created_by_id: Mapped[int | None] = mapped_column(
        sa.ForeignKey("users.id", ondelete="SET NULL"), default=None
    )
    source: Mapped[str] = mapped_column(sa.String(16), default="manual", server_default="manual")

    sample: Mapped[Sample] = relationship(back_populates="annotations")

    __table_args__ = (
        sa.UniqueConstraint("sample_id", "position"),
        sa.CheckConstraint("source IN ('suggested', 'edited', 'manual')", name="source"),
    )


class Review(Base):
    """A reviewer's decision on one version of a sample's annotation."""

    __tablename__ = "reviews"

    id: Mapped[int] = mapped_column(primary_key=True)
    sample_id: Mapped[int] = mapped_column(
        sa.ForeignKey("samples.id", ondelete="CASCADE"), index=True
    )
    version: Mapped[int]
    reviewer_id: Mapped[int | None] = mapped_column(sa.ForeignKey("users.id", ondelete="SET NULL"))
    decision: Mapped[str] = mapped_column(sa.String(8))
    reason: Mapped[str | None] = mapped_column(sa.String(200), default=None)
    comment: Mapped[str | None] = mapped_column(sa.Text, default=None)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)

    reviewer: Mapped[User | None] = relationship()

    __table_args__ = (sa.CheckConstraint("decision IN ('accept', 'reject')", name="decision"),)


class AuditEntry(Base):
    """Who did what, when, with the state before and after (JSON)."""

    __tablename__ = "audit_log"

    id: Mapped[int] = mapped_column(primary_key=True)
    at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow, index=True)
    user_id: Mapped[int | None] = mapped_column(sa.ForeignKey("users.id", ondelete="SET NULL"))
    user_name: Mapped[str | None] = mapped_column(sa.String(64))
    action: Mapped[str] = mapped_column(sa.String(32), index=True)
    sample_id: Mapped[int | None] = mapped_column(
        sa.ForeignKey("samples.id", ondelete="SET NULL"), index=True
    )
    target: Mapped[str | None] = mapped_column(sa.String(200))
    before: Mapped[Any | None] = mapped_column(sa.JSON, default=None)
    after: Mapped[Any | None] = mapped_column(sa.JSON, default=None)
