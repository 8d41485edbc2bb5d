"""Export the accepted samples in the design's dataset layout, to a folder or a zip.

Each exported sample brings its RGB, sensor depth, mask, intrinsics, annotation (written
from the database, so it is the accepted version), GT and completed depth, and optionally
its precomputed priors. ``export.json`` lists what was exported: stem, version, who
accepted it and when.

An export never carries files that lag the database: the stale GT files are rewritten
first, and a sample whose files cannot be rewritten makes the export fail (503/507 naming
it) instead of exporting its old ground truth. A zip that cannot be written (no space for
its temporary file) is a 507/503 as well.
"""

from __future__ import annotations

import datetime as dt
import json
import shutil
import tempfile
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
import sqlalchemy as sa

from app.db import Database
from app.errors import InvalidInput, StorageUnavailable
from app.models import STATUSES, InstanceAnnotationRow, Review, Sample, User
from app.services.annotations import AnnotationService
from app.services.storage import write_error
from glassrecon_core.annotation import Annotation, InstanceAnnotation, annotation_to_json
from glassrecon_core.io import dataset

__all__ = ["ExportItem", "collect", "export_to_folder", "export_to_zip"]


@dataclass(frozen=True)
class ExportItem:
    """One sample to export: its files (relative name in the export -> source path) and
    the annotation JSON of its current version."""

    stem: str
    version: int
    status: str
    accepted_by: str | None
    accepted_at: str | None
    files: dict[str, Path]
    annotation: dict[str, Any]


def collect(
    db: Database,
    root: Path,
    *,
    statuses: Sequence[str] = ("accepted",),
    include_priors: bool = False,
    annotations: AnnotationService | None = None,
) -> list[ExportItem]:
    """The samples with one of ``statuses`` and their files (missing optional files are
    left out). With ``annotations`` given, stale GT files are rewritten first, and a
    sample to export whose files could not be rewritten is a 503 naming it."""
    for st in statuses:
        if st not in STATUSES:
            raise InvalidInput("status", f"unknown status {st!r}: use one of {', '.join(STATUSES)}")
    failed: dict[str, str] = {}
    if annotations is not None:
        annotations.reconcile_files(failed=failed)
    priors = dataset.list_priors(root) if include_priors else []
    items = []
    with db.read() as s:
        samples = list(s.scalars(
            sa.select(Sample)
            .where(Sample.status.in_(list(statuses)), Sample.present.is_(True))
            .order_by(Sample.stem)
        ))
        stale = [smp.stem for smp in samples if smp.stem in failed]
        if stale:
            raise StorageUnavailable(
                f"cannot export: the files of {len(stale)} sample(s) lag the database and "
                f"could not be rewritten ({stale[0]}: {failed[stale[0]]}); nothing was exported",
                stems=stale)
        for smp in samples:
            rows = s.scalars(sa.select(InstanceAnnotationRow)
                             .where(InstanceAnnotationRow.sample_id == smp.id)
                             .order_by(InstanceAnnotationRow.position))
            ann = Annotation(instances=tuple(
                InstanceAnnotation(mask_id=r.mask_id, points=np.asarray(r.points, dtype=np.float64))
                for r in rows
            ))
            rev = s.scalar(sa.select(Review).where(Review.sample_id == smp.id,
                                                   Review.decision == "accept")
                           .order_by(Review.id.desc()).limit(1))
            who = s.get(User, rev.reviewer_id) if rev and rev.reviewer_id else None
            p = dataset.sample_paths(root, smp.stem)
            files: dict[str, Path] = {}
            for src in (p.rgb, p.sensor_depth, p.mask, p.intrinsics, p.gt, p.completed):
                if src.is_file():
                    files[src.relative_to(root).as_posix()] = src
            for name in priors:
                src = dataset.prior_path(root, name, smp.stem)
                if src.is_file():
                    files[src.relative_to(root).as_posix()] = src
                    info = src.parent / "prior.json"
                    files[info.relative_to(root).as_posix()] = info
            items.append(ExportItem(
                stem=smp.stem, version=smp.version, status=smp.status,
                accepted_by=who.name if who else None,
                accepted_at=rev.created_at.isoformat() if rev else None,
                files=files, annotation=annotation_to_json(ann),
            ))
    return items


def _manifest(items: Sequence[ExportItem], root: Path) -> dict[str, Any]:
    return {
        "format": "glassrecon-dataset",
        "source": root.name,
        "exported_at": dt.datetime.now(dt.UTC).isoformat(),
        "samples": [
            {"stem": i.stem, "version": i.version, "status": i.status,
             "accepted_by": i.accepted_by, "accepted_at": i.accepted_at}
            for i in items
        ],
    }


def export_to_folder(items: Sequence[ExportItem], root: Path, out: Path) -> int:
    """Write ``items`` under ``out`` (created; existing files of the same names replaced,
    atomically per file). Returns the number of samples."""
    out = Path(out)
    if out.resolve() == Path(root).resolve():
        raise InvalidInput("out", "the export folder must differ from the dataset folder")
    for item in items:
        for rel, src in item.files.items():
            with dataset.atomic_write(out / rel) as f, src.open("rb") as fin:
                shutil.copyfileobj(fin, f)
        dataset.write_json(out / dataset.ANNOTATIONS / f"{item.stem}.json", item.annotation)
    dataset.write_json(out / "export.json", _manifest(items, root))
    return len(items)


def export_to_zip(items: Sequence[ExportItem], root: Path, fileobj: IO[bytes]) -> int:
    """Write ``items`` as a zip into ``fileobj`` (PNG/JPEG stored, the rest deflated)."""
    written: set[str] = set()
    with zipfile.ZipFile(fileobj, "w") as zf:
        for item in items:
            for rel, src in item.files.items():
                if rel in written:  # e.g. a prior's prior.json, shared by its samples
                    continue
                written.add(rel)
                comp = zipfile.ZIP_STORED if src.suffix.lower() in (".png", ".jpg", ".jpeg") \
                    else zipfile.ZIP_DEFLATED
                zf.write(src, rel, compress_type=comp, compresslevel=1)
            zf.writestr(f"{dataset.ANNOTATIONS}/{item.stem}.json",
                        json.dumps(item.annotation, indent=2) + "\n",
                        compress_type=zipfile.ZIP_DEFLATED)
        zf.writestr("export.json", json.dumps(_manifest(items, root), indent=2) + "\n",
                    compress_type=zipfile.ZIP_DEFLATED)
    return len(items)


def zip_to_tempfile(items: Sequence[ExportItem], root: Path) -> IO[bytes]:
    """The zip of ``items`` in a temporary file, rewound (deleted when closed)."""
    tmp: IO[bytes] | None = None
    try:
        tmp = tempfile.TemporaryFile(prefix="glassrecon-export-")
        export_to_zip(items, root, tmp)
        tmp.seek(0)
    except OSError as exc:
        if tmp is not None:
            tmp.close()
        if exc.filename is not None:  # a dataset file that could not be read
            raise StorageUnavailable(
                f"could not read {exc.filename}: {exc.strerror or exc}; nothing was exported"
            ) from exc
        where = OSError(exc.errno, exc.strerror or str(exc),
                        f"the export zip (a temporary file in {tempfile.gettempdir()})")
        raise write_error(where, root=root, unchanged="nothing was exported") from exc
    return tmp
