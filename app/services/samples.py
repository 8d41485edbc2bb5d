"""Samples: the index of the dataset folder in the database, and decoded samples in memory.

:class:`SampleIndex` keeps the ``samples`` table in step with ``DATASET/images`` (new files
become new rows, vanished ones are marked ``present = False``) and imports annotations
that already exist on disk (``annotations/<stem>.json``: status ``labeled``, version 1).
It rescans when the images/ or annotations/ folder changed, at most every
``reindex_interval_s``. :class:`SampleStore` loads samples through
:func:`glassrecon_core.io.dataset.load_sample` and keeps the last few decoded (LRU), keyed
by the signatures (name, mtime, size, inode) of every file a sample is read from: RGB,
sensor depth, mask and intrinsics, and also the annotation and the GT, so an annotation
saved while the server runs is what the next load returns (only the annotation and GT
are read again when only they changed). Every file is replaced by an atomic rename,
which gives it a new inode, so two saves within one clock tick still differ. (The
database version is not the key: a save commits before its files are written, and a
load in between would cache the old files under the new version.)
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import threading
import time
from collections import OrderedDict
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import sqlalchemy as sa
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.db import Database
from app.errors import InvalidInput, NotFound
from app.models import Instance, InstanceAnnotationRow, Sample, utcnow
from app.services import audit
from glassrecon_core.annotation import load_annotation
from glassrecon_core.errors import DatasetError
from glassrecon_core.io import dataset
from glassrecon_core.matching import instance_stats

__all__ = [
    "FileSignature",
    "SampleIndex",
    "SampleStore",
    "StemLocks",
    "check_stem",
    "file_signature",
    "get_sample_row",
    "instance_summary",
]

log = logging.getLogger("glassrecon.app")

FileSignature = tuple[str, int, int, int]


def file_signature(path: Path) -> FileSignature:
    """(name, mtime_ns, size, inode) of a file, or (name, 0, -1, 0) if it does not exist.
    The inode tells apart two atomic replacements (rename) within one mtime tick."""
    try:
        st = path.stat()
    except OSError:
        return (path.name, 0, -1, 0)
    return (path.name, st.st_mtime_ns, st.st_size, st.st_ino)


def check_stem(stem: str) -> dataset.Stem:
    """``stem`` as a :class:`~glassrecon_core.io.dataset.Stem`, else InvalidInput naming the
    ``stem`` field. A Stem (the routes parse the path's once, ``app.routes.samples.StemPath``)
    is returned as it is: nothing is checked twice."""
    try:
        return dataset.Stem(stem)
    except DatasetError as exc:
        raise InvalidInput("stem", str(exc)) from None


def get_sample_row(session: Session, stem: str, *, for_update: bool = False) -> Sample:
    """The samples row of ``stem`` (present on disk), or NotFound."""
    check_stem(stem)
    q = sa.select(Sample).where(Sample.stem == stem)
    if for_update:
        q = q.with_for_update()
    row = session.scalar(q)
    if row is None or not row.present:
        raise NotFound(f"no sample named {stem!r}")
    return row


class StemLocks:
    """One in-process lock per sample: saves of one sample run one at a time, so the
    files on disk always follow the newest committed version."""

    def __init__(self) -> None:
        self._guard = threading.Lock()
        self._locks: dict[str, threading.Lock] = {}

    @contextmanager
    def hold(self, stem: str) -> Iterator[None]:
        with self._guard:
            lock = self._locks.setdefault(stem, threading.Lock())
        with lock:
            yield


@dataclass(frozen=True)
class LoadedSample:
    """A decoded sample, the signatures of the files it came from (``signature``: RGB,
    sensor depth, mask, intrinsics; ``labels``: annotation, GT), and its instance ids."""

    sample: dataset.Sample
    signature: tuple[FileSignature, ...]
    instance_ids: frozenset[int]
    #: mask id -> bounding box [x0, y0, x1, y1] pixels (x1, y1 exclusive)
    boxes: dict[int, tuple[int, int, int, int]]
    labels: tuple[FileSignature, ...] = ()


class SampleStore:
    """Decoded samples of one dataset, LRU-cached by file signature (thread-safe)."""

    def __init__(
        self,
        root: Path,
        *,
        depth_scale: float | None = None,
        default_depth_scale: float = dataset.DEFAULT_DEPTH_SCALE,
        size: int = 8,
    ) -> None:
        self.root = Path(root)
        self.depth_scale = depth_scale
        self.default_depth_scale = default_depth_scale
        self.size = size
        self._lock = threading.Lock()
        self._cache: OrderedDict[str, LoadedSample] = OrderedDict()

    def paths(self, stem: str) -> dataset.SamplePaths:
        return dataset.sample_paths(self.root, check_stem(stem))

    def signature(self, stem: str) -> tuple[FileSignature, ...]:
        """Signatures of the decoded image files: RGB, sensor depth, mask, intrinsics."""
        p = self.paths(stem)
        return tuple(file_signature(f) for f in (p.rgb, p.sensor_depth, p.mask, p.intrinsics))

    def label_signature(self, stem: str) -> tuple[FileSignature, ...]:
        """Signatures of the sample's annotation and GT files (what a save rewrites)."""
        p = self.paths(stem)
        return (file_signature(p.annotation), file_signature(p.gt))

    def load(self, stem: str) -> LoadedSample:
        """The decoded sample (RGB, sensor depth, instance mask, intrinsics, and the
        annotation and GT as they are on disk now).

        NotFound when its RGB image is gone; DatasetError (422) when a file is broken."""
        # signatures before reading: a file replaced meanwhile is read again next time
        labels = self.label_signature(stem)
        sig = self.signature(stem)
        if sig[0][2] < 0:
            raise NotFound(f"no sample named {stem!r}")
        with self._lock:
            hit = self._cache.get(stem)
            if hit is not None and hit.signature == sig and hit.labels == labels:
                self._cache.move_to_end(stem)
                return hit
        if hit is not None and hit.signature == sig:
            # only the annotation or the GT changed: read them, keep the decoded images
            loaded = dataclasses.replace(
                hit, sample=self._with_labels(hit.sample), labels=labels)
        else:
            sample = dataset.load_sample(
                self.root,
                stem,
                depth_scale=self.depth_scale,
                default_depth_scale=self.default_depth_scale,
                require_mask=False,  # no mask file yet: no glass marked (an empty mask)
            )
            summary = instance_summary(sample.mask)
            loaded = LoadedSample(
                sample=sample, signature=sig,
                instance_ids=frozenset(int(i["mask_id"]) for i in summary),
                boxes={int(i["mask_id"]): tuple(i["bbox"]) for i in summary},
                labels=labels,
            )
        with self._lock:
            self._cache[stem] = loaded
            self._cache.move_to_end(stem)
            while len(self._cache) > self.size:
                self._cache.popitem(last=False)
        return loaded

    def _with_labels(self, sample: dataset.Sample) -> dataset.Sample:
        """``sample`` with its annotation and GT read again (as load_sample reads them)."""
        p = self.paths(sample.stem)
        annotation = load_annotation(p.annotation) if p.annotation.exists() else None
        gt = None
        if p.gt.exists():
            gt = dataset.read_gt(p.gt)
            if gt.shape != sample.shape:
                raise DatasetError(f"{p.gt}: ground truth is {gt.shape[1]}x{gt.shape[0]} but the "
                                   f"sample is {sample.shape[1]}x{sample.shape[0]}")
        return dataclasses.replace(sample, annotation=annotation, gt_depth_m=gt)


def instance_summary(mask: Any) -> list[dict[str, Any]]:
    """Per instance id of an (H, W) int mask: ``{"mask_id", "pixel_count", "bbox"}`` with
    bbox = [x0, y0, x1, y1] pixels (x1, y1 exclusive)."""
    return [
        {"mask_id": st.mask_id, "pixel_count": st.pixel_count, "bbox": list(st.bbox)}
        for st in instance_stats(mask)
    ]


def _signature_text(sig: tuple[FileSignature, ...]) -> str:
    return hashlib.sha1(repr(sig).encode()).hexdigest()


class SampleIndex:
    """Keeps the samples table in step with the dataset folder (see module docstring)."""

    def __init__(self, db: Database, store: SampleStore, *, interval_s: float = 2.0) -> None:
        self.db = db
        self.store = store
        self.root = store.root
        self.interval_s = interval_s
        self._lock = threading.Lock()
        self._last_check = 0.0
        self._last_sig: tuple[FileSignature, ...] | None = None

    def _folder_signature(self) -> tuple[FileSignature, ...]:
        return tuple(
            file_signature(self.root / d) for d in (dataset.IMAGES, dataset.ANNOTATIONS)
        )

    def maybe_refresh(self) -> int:
        """Rescan if the interval passed and a folder changed; returns samples added."""
        now = time.monotonic()
        if now - self._last_check < self.interval_s:
            return 0
        self._last_check = now
        if self._folder_signature() == self._last_sig:
            return 0
        return self.refresh()

    def refresh(self) -> int:
        """Rescan the dataset folder now; returns the number of samples added."""
        with self._lock:
            sig = self._folder_signature()
            for attempt in range(3):
                try:
                    added = self._refresh_once()
                    break
                except IntegrityError:  # another process indexed the same stem
                    if attempt == 2:
                        raise
            self._last_sig = sig
            self._last_check = time.monotonic()
            return added

    def _refresh_once(self) -> int:
        on_disk = set(dataset.list_stems(self.root))
        added = 0
        with self.db.write() as s:
            rows = {r.stem: r for r in s.scalars(sa.select(Sample))}
            for stem in sorted(on_disk - rows.keys()):
                row = Sample(stem=stem, status="unlabeled", version=0, files_version=0)
                s.add(row)
                s.flush()
                rows[stem] = row
                added += 1
            for stem, row in rows.items():
                present = stem in on_disk
                if row.present != present:
                    row.present = present
                if present and row.version == 0:
                    self._import_annotation(s, row)
        if added:
            log.info("indexed %d new sample(s) in %s", added, self.root)
        return added

    def _import_annotation(self, s: Session, row: Sample) -> None:
        path = self.store.paths(row.stem).annotation
        if not path.is_file():
            return
        try:
            ann = load_annotation(path)
        except DatasetError as exc:
            log.warning("not importing %s: %s", path, exc)
            return
        for i, inst in enumerate(ann.instances):
            s.add(InstanceAnnotationRow(
                sample_id=row.id, position=i, version=1, mask_id=inst.mask_id,
                points=inst.points.tolist(), source=inst.source,
            ))
        row.version = 1
        row.files_version = 1
        row.status = "labeled"
        row.updated_at = utcnow()
        audit.record(s, action="annotation.import", sample=row,
                     after={"version": 1, "instances": len(ann.instances), "file": str(path)})

    def ensure_instances(self, stem: str) -> None:
        """Fill width/height and the instances table from the mask, when the mask file
        changed since (or was never read)."""
        p = self.store.paths(stem)
        sig = _signature_text((file_signature(p.mask), file_signature(p.rgb)))
        with self.db.read() as s:
            row = get_sample_row(s, stem)
            if row.mask_signature == sig:
                return
        mask = dataset.read_mask(p.mask) if p.mask.exists() else self.store.load(stem).sample.mask
        summary = instance_summary(mask)
        h, w = int(mask.shape[0]), int(mask.shape[1])
        with self.db.write() as s:
            row = get_sample_row(s, stem)
            if row.mask_signature == sig:
                return
            s.execute(sa.delete(Instance).where(Instance.sample_id == row.id))
            for item in summary:
                s.add(Instance(sample_id=row.id, **item))
            row.width, row.height, row.mask_signature = w, h, sig

    def fill_instances(self, stop: threading.Event | None = None) -> int:
        """Read the masks of every sample not read yet (sizes and instances for the list);
        returns how many were filled. Broken samples are skipped (logged)."""
        with self.db.read() as s:
            stems = list(s.scalars(sa.select(Sample.stem).where(
                Sample.present.is_(True), Sample.mask_signature.is_(None)).order_by(Sample.stem)))
        done = 0
        for stem in stems:
            if stop is not None and stop.is_set():
                break
            try:
                self.ensure_instances(stem)
                done += 1
            except Exception as exc:  # a broken sample must not stop the others
                log.warning("cannot read the mask of %s: %s", stem, exc)
        return done
