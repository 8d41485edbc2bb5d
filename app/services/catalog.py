"""Read-only views over the samples: the paged list, one sample's details, the audit log."""

from __future__ import annotations

from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import Session

from app import urls
from app.db import Database
from app.errors import InvalidInput
from app.models import STATUSES, AuditEntry, Instance, Sample, User
from app.services.reviews import latest_reviews
from app.services.samples import SampleIndex, SampleStore, get_sample_row
from glassrecon_core.io import dataset

__all__ = ["audit_page", "list_samples", "sample_detail", "sample_urls"]


def _names(s: Session, ids: set[int]) -> dict[int, str]:
    if not ids:
        return {}
    return {int(i): str(n) for i, n in s.execute(sa.select(User.id, User.name).where(User.id.in_(ids)))}


def _summary(row: Sample, names: dict[int, str], counts: dict[int, int],
             reviews: dict[int, dict[str, Any]]) -> dict[str, Any]:
    return {
        "stem": row.stem,
        "status": row.status,
        "version": row.version,
        "width": row.width,
        "height": row.height,
        "instance_count": counts.get(row.id, 0) if row.mask_signature else None,
        "updated_at": row.updated_at.isoformat() if row.updated_at else None,
        "updated_by": names.get(row.updated_by_id) if row.updated_by_id else None,
        "last_review": reviews.get(row.id),
    }


def _instance_counts(s: Session, ids: list[int]) -> dict[int, int]:
    if not ids:
        return {}
    q = (sa.select(Instance.sample_id, sa.func.count(Instance.id))
         .where(Instance.sample_id.in_(ids)).group_by(Instance.sample_id))
    return {int(i): int(n) for i, n in s.execute(q)}


def list_samples(
    db: Database,
    *,
    status: str | None = None,
    offset: int = 0,
    limit: int = 50,
    q: str | None = None,
) -> dict[str, Any]:
    """A page of samples (ordered by stem), optionally of one ``status`` and whose stem
    contains ``q``; ``counts`` are per status over the whole dataset."""
    if status is not None and status not in STATUSES:
        raise InvalidInput("status", f"unknown status {status!r}: use one of {', '.join(STATUSES)}")
    where: list[sa.ColumnElement[bool]] = [Sample.present.is_(True)]
    if status:
        where.append(Sample.status == status)
    if q:
        esc = q.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")
        where.append(Sample.stem.like(f"%{esc}%", escape="\\"))
    with db.read() as s:
        total = int(s.scalar(sa.select(sa.func.count(Sample.id)).where(*where)) or 0)
        rows = list(s.scalars(
            sa.select(Sample).where(*where).order_by(Sample.stem).offset(offset).limit(limit)
        ))
        per_status = {str(st): int(n) for st, n in s.execute(
            sa.select(Sample.status, sa.func.count(Sample.id))
            .where(Sample.present.is_(True)).group_by(Sample.status)
        )}
        ids = [r.id for r in rows]
        names = _names(s, {r.updated_by_id for r in rows if r.updated_by_id})
        counts = _instance_counts(s, ids)
        reviews = latest_reviews(s, ids)
        items = [_summary(r, names, counts, reviews) for r in rows]
    return {
        "total": total,
        "offset": offset,
        "limit": limit,
        "counts": {st: int(per_status.get(st, 0)) for st in STATUSES},
        "items": items,
    }


def sample_urls(stem: str, priors: list[str], *, has_gt: bool, has_completed: bool) -> dict[str, str]:
    """The links of a sample's detail: its images and endpoints (from the routes' names)."""
    out = {
        "rgb": urls.sample_link("rgb", stem),
        "mask": urls.sample_link("mask", stem),
        "depth_raw": urls.depth_png(stem, "raw"),
        "sensor_depth": urls.sample_link("sensor_depth", stem),
        "annotation": urls.sample_link("get_annotation", stem),
        "fit": urls.sample_link("fit", stem),
        "review": urls.sample_link("review", stem),
    }
    if has_gt:
        out["depth_gt"] = urls.depth_png(stem, "gt")
    if has_completed:
        out["depth_completed"] = urls.depth_png(stem, "completed")
    for name in priors:
        out[f"depth_prior-{name}"] = urls.depth_png(stem, f"prior-{name}")
    return out


def sample_detail(db: Database, store: SampleStore, index: SampleIndex, stem: str) -> dict[str, Any]:
    """Size, intrinsics, instances (ids, pixel counts, boxes), status, version, files."""
    with db.read() as s:
        get_sample_row(s, stem)  # 404 before touching files
    loaded = store.load(stem)
    index.ensure_instances(stem)
    smp = loaded.sample
    paths = store.paths(stem)
    priors = [n for n in dataset.list_priors(store.root)
              if dataset.prior_path(store.root, n, stem).is_file()]
    with db.read() as s:
        row = get_sample_row(s, stem)
        names = _names(s, {row.updated_by_id} if row.updated_by_id else set())
        inst = list(s.scalars(sa.select(Instance).where(Instance.sample_id == row.id)
                              .order_by(Instance.mask_id)))
        reviews = latest_reviews(s, [row.id])
        out = _summary(row, names, {row.id: len(inst)}, reviews)
    intr = smp.intrinsics
    has_gt, has_completed = paths.gt.is_file(), paths.completed.is_file()
    out.update({
        "width": intr.width,
        "height": intr.height,
        "intrinsics": {"fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy,
                       "width": intr.width, "height": intr.height},
        "depth_scale": smp.depth_scale,
        "instances": [{"mask_id": i.mask_id, "pixel_count": i.pixel_count, "bbox": i.bbox}
                      for i in inst],
        "has_gt": has_gt,
        "has_completed": has_completed,
        "priors": priors,
        "urls": sample_urls(stem, priors, has_gt=has_gt, has_completed=has_completed),
    })
    return out


def audit_page(
    db: Database,
    *,
    stem: str | None = None,
    action: str | None = None,
    user: str | None = None,
    offset: int = 0,
    limit: int = 50,
) -> dict[str, Any]:
    """Audit entries, newest first, filtered by sample, action (prefix) or user name."""
    where: list[sa.ColumnElement[bool]] = []
    with db.read() as s:
        if stem is not None:
            row = get_sample_row(s, stem)
            where.append(AuditEntry.sample_id == row.id)
        if action:
            where.append(AuditEntry.action.startswith(action, autoescape=True))
        if user:
            where.append(AuditEntry.user_name == user)
        total = int(s.scalar(sa.select(sa.func.count(AuditEntry.id)).where(*where)) or 0)
        rows = s.scalars(sa.select(AuditEntry).where(*where).order_by(AuditEntry.id.desc())
                         .offset(offset).limit(limit))
        items = [{"id": e.id, "at": e.at.isoformat(), "user": e.user_name, "action": e.action,
                  "target": e.target, "before": e.before, "after": e.after} for e in rows]
    return {"total": total, "offset": offset, "limit": limit, "items": items}
