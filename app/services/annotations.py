"""Annotations: validate clicked points, fit planes (core), save with optimistic
versioning, regenerate the sample's ground truth, and keep the dataset files in step.

Save protocol (one sample at a time, :class:`~app.services.samples.StemLocks`). A save is
one unit: either it is committed and its files are written (2xx), or nothing is
committed and no file changed (409 stale, 422 invalid, 503/507 storage):

1. the body names the ``version`` it was edited from; a stale one is a 409 that carries
   the current version and annotation, so the client loses nothing;
2. the ground truth is computed (core :func:`~glassrecon_core.groundtruth.build_ground_truth`);
3. the new ``annotations/<stem>.json``, ``evaluation_depths/depths_npy/<stem>.npy`` and
   ``completed_depths/<stem>.npy`` are written to temporary files beside them and fsynced
   (:class:`~glassrecon_core.io.dataset.StagedFiles`). If one cannot be written (disk full:
   507; read-only, permission, a file where a folder should be: 503) the temporary files
   are removed and nothing is committed: the version is unchanged and a retry after the
   fault is cleared succeeds;
4. one transaction bumps ``samples.version`` with ``UPDATE ... WHERE version = V`` (so two
   writers can never both win, on SQLite or PostgreSQL), replaces the sample's
   annotation rows and writes the audit entry with before/after (a database that refuses
   the write is a 507/503 too; the temporary files are removed);
5. after the commit the temporary files are renamed onto their targets (folders fsynced)
   and, in a second transaction, ``files_version`` is set to the new version.

Crash windows: before 4 commits, nothing changed (stray temporary files are removed at
the next start, :func:`app.services.storage.clean_temp_files`). Between 4 and the end of
5, the database holds the new version and ``files_version`` lags it, so the next start
(and every export) rewrites the files from the database (:meth:`reconcile_files`). The
one non-crash gap: a rename in step 5 that fails although its temporary file was just
written in the same folder (the file system turned read-only in between). The save is
committed and answered 200 (the database is the truth), the failure is logged as an
error and the files are rewritten the same way.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, cast

import numpy as np
import numpy.typing as npt
import sqlalchemy as sa
from sqlalchemy.orm import Session

from app.db import Database
from app.errors import Conflict, InvalidInput
from app.models import AuditEntry, InstanceAnnotationRow, Sample, User, utcnow
from app.services import audit
from app.services.samples import LoadedSample, SampleStore, StemLocks, get_sample_row
from app.services.storage import guard_database_write, write_error
from app.services.users import UserInfo
from glassrecon_core.annotation import Annotation, InstanceAnnotation, annotation_to_json, verified_source
from glassrecon_core.groundtruth import (
    GroundTruth,
    InstanceFit,
    build_ground_truth,
    fit_instance,
)
from glassrecon_core.io.dataset import StagedFiles

__all__ = [
    "EDIT_SESSION_GAP_S",
    "AnnotationService",
    "edit_sessions",
    "fit_in_window",
    "PointsLike",
    "fit_to_json",
    "row_to_json",
]

log = logging.getLogger("glassrecon.app")


class PointsLike(Protocol):
    """One instance of a request body: ``mask_id`` (None or 0 = match by hull) and
    ``points`` [[u, v], ...] pixels (and, optionally, ``source``: suggested, edited or
    manual, default manual)."""

    @property
    def mask_id(self) -> int | None: ...

    @property
    def points(self) -> Sequence[Sequence[float]]: ...


def _num(x: float | None, scale: float = 1.0, digits: int = 6) -> float | None:
    if x is None or not math.isfinite(float(x)):
        return None
    return round(float(x) * scale, digits)


def _plain_points(points: Any) -> list[list[float]]:
    return [[float(u), float(v)] for u, v in np.asarray(points, dtype=np.float64).tolist()]


def fit_to_json(fit: InstanceFit, index: int) -> dict[str, Any]:
    """API form of one instance fit: lengths in mm except ``plane.offset`` and
    ``point_depths_m`` (meters); NaN/inf become null."""
    plane = None
    if fit.plane is not None:
        plane = {"normal": [float(x) for x in fit.plane.normal], "offset": float(fit.plane.offset)}
    return {
        "index": index,
        "mask_id": fit.mask_id,
        "matched_id": fit.matched_id,
        "hull_ratio": _num(fit.hull_ratio),
        "points": _plain_points(fit.points_uv),
        "point_depths_m": [_num(d) for d in fit.point_depths_m.tolist()],
        "plane": plane,
        "residuals_mm": [_num(r, 1000.0, 3) for r in fit.residuals_m.tolist()],
        "rms_mm": _num(fit.rms_m, 1000.0, 3),
        "border_jump_mm": _num(fit.border_jump_m, 1000.0, 3),
        "residual_limits_mm": None if fit.residual_limits_m is None
        else [_num(r, 1000.0, 3) for r in fit.residual_limits_m.tolist()],
        "warnings": [w.to_json() for w in fit.warnings],
        "ok": fit.ok,
    }


def _row_values(fit_json: dict[str, Any]) -> dict[str, Any]:
    return {
        "mask_id": fit_json["mask_id"],
        "points": fit_json["points"],
        "plane": fit_json["plane"],
        "residuals_mm": fit_json["residuals_mm"],
        "rms_mm": fit_json["rms_mm"],
        "hull_ratio": fit_json["hull_ratio"],
        "matched_id": fit_json["matched_id"],
        "border_jump_mm": fit_json["border_jump_mm"],
        "warnings": fit_json["warnings"],
        "source": fit_json.get("source", "manual"),
    }


def row_to_json(row: InstanceAnnotationRow) -> dict[str, Any]:
    """API form of a saved instance (as :func:`fit_to_json`, without point depths)."""
    return {
        "index": row.position,
        "mask_id": row.mask_id,
        "matched_id": row.matched_id,
        "hull_ratio": row.hull_ratio,
        "points": row.points,
        "plane": row.plane,
        "residuals_mm": row.residuals_mm,
        "rms_mm": row.rms_mm,
        "border_jump_mm": row.border_jump_mm,
        "warnings": row.warnings or [],
        # the verdict, as fit_to_json's: a plane for a known instance and no warning
        "ok": row.plane is not None and row.mask_id is not None and not row.warnings,
        "source": row.source or "manual",
    }


def _annotation_of_rows(rows: Sequence[InstanceAnnotationRow]) -> Annotation:
    return Annotation(instances=tuple(
        InstanceAnnotation(mask_id=r.mask_id, points=np.asarray(r.points, dtype=np.float64),
                           source=r.source or "manual")  # type: ignore[arg-type]
        for r in sorted(rows, key=lambda r: r.position)
    ))


@dataclass
class AnnotationService:
    """Fits, reads and saves annotations of one dataset (see the module docstring)."""

    db: Database
    store: SampleStore
    locks: StemLocks
    #: Work bounds of one fit or save (422 beyond; ``GET /api/meta`` lists them): the fit
    #: costs 3-8 ms of CPU per instance at 640x480 (benchmarks/bench_fit_limits.py).
    max_points: int = 64
    max_instances: int = 64
    max_points_total: int = 1024
    #: ``stem -> {mask_id: (M, 2) suggested pixels}`` (the suggest service): a save's
    #: ``suggested`` / ``edited`` claims are checked against it (verified_source); None:
    #: claims are kept as sent.
    suggested_points: Callable[[str], Mapping[int, npt.NDArray[np.float64]]] | None = None

    # ------------------------------------------------------------ validation and fit

    def check_limits(self, items: Sequence[PointsLike]) -> None:
        """InvalidInput unless ``items`` fit the work bounds (instances per request, points
        per instance, points in all); checked before anything is loaded or fitted."""
        if len(items) > self.max_instances:
            raise InvalidInput("instances", f"at most {self.max_instances} instances per "
                               f"request, got {len(items)}")
        total = 0
        for i, item in enumerate(items):
            n = len(item.points)
            if n > self.max_points:
                raise InvalidInput(f"instances[{i}].points",
                                   f"at most {self.max_points} points per instance, got {n}")
            total += n
        if total > self.max_points_total:
            raise InvalidInput("instances", f"at most {self.max_points_total} points in all "
                               f"per request, got {total}")

    def parse(self, stem: str, items: Sequence[PointsLike], *, known_ids: bool = True
              ) -> Annotation:
        """Validate request instances against sample ``stem`` (work bounds, points inside
        the image, mask ids present unless ``known_ids`` is False, no id twice). Raises
        InvalidInput naming the field."""
        self.check_limits(items)
        loaded = self.store.load(stem)
        h, w = loaded.sample.shape
        present = loaded.instance_ids
        seen: dict[int, int] = {}
        out = []
        for i, item in enumerate(items):
            pts = [list(p) for p in item.points]
            for j, p in enumerate(pts):
                if len(p) != 2 or not all(isinstance(c, int | float) and math.isfinite(c) for c in p):
                    raise InvalidInput(f"instances[{i}].points[{j}]", "must be [u, v] numbers")
                u, v = float(p[0]), float(p[1])
                if not (-0.5 <= u < w - 0.5 and -0.5 <= v < h - 0.5):
                    raise InvalidInput(
                        f"instances[{i}].points[{j}]",
                        f"[{u:g}, {v:g}] lies outside the {w}x{h} image "
                        f"(u in [0, {w - 1}], v in [0, {h - 1}])",
                    )
            mask_id = item.mask_id or None
            if mask_id is not None:
                if known_ids and mask_id not in present:
                    ids = ", ".join(str(k) for k in sorted(present)) or "none"
                    raise InvalidInput(
                        f"instances[{i}].mask_id",
                        f"instance {mask_id} is not in the mask of {stem!r} (ids: {ids})",
                    )
                if mask_id in seen:
                    raise InvalidInput(
                        f"instances[{i}].mask_id",
                        f"instance {mask_id} is already annotated by instances[{seen[mask_id]}]",
                    )
                seen[mask_id] = i
            out.append(InstanceAnnotation(
                mask_id=mask_id, points=np.asarray(pts, dtype=np.float64).reshape(-1, 2),
                source=getattr(item, "source", None) or "manual",
            ))
        return Annotation(instances=tuple(out))

    def fit(self, stem: str, items: Sequence[PointsLike]) -> list[dict[str, Any]]:
        """Per-instance plane fits of the request's points; saves nothing. An id that is
        not (or not yet) in the mask is a ``no_instance`` warning, not an error."""
        annotation = self.parse(stem, items, known_ids=False)
        loaded = self.store.load(stem)
        return [
            fit_to_json(fit_in_window(loaded, inst.points, mask_id=inst.mask_id), i)
            for i, inst in enumerate(annotation.instances)
        ]

    # ------------------------------------------------------------ read

    def _rows(self, s: Session, sample: Sample) -> list[InstanceAnnotationRow]:
        return list(s.scalars(
            sa.select(InstanceAnnotationRow)
            .where(InstanceAnnotationRow.sample_id == sample.id)
            .order_by(InstanceAnnotationRow.position)
        ))

    def _state(self, s: Session, sample: Sample) -> dict[str, Any]:
        rows = self._rows(s, sample)
        updated_by = s.get(User, sample.updated_by_id) if sample.updated_by_id else None
        return {
            "stem": sample.stem,
            "version": sample.version,
            "status": sample.status,
            "updated_at": sample.updated_at.isoformat() if sample.updated_at else None,
            "updated_by": updated_by.name if updated_by else None,
            "instances": [row_to_json(r) for r in rows],
        }

    def get(self, stem: str) -> dict[str, Any]:
        """The current annotation of ``stem`` with its version and status. Instances
        imported from disk without a fit are fitted on first read."""
        with self.db.read() as s:
            sample = get_sample_row(s, stem)
            state = self._state(s, sample)
            unfitted = any(r.warnings is None for r in self._rows(s, sample))
        if unfitted:
            self._fill_fits(stem)
            with self.db.read() as s:
                state = self._state(s, get_sample_row(s, stem))
        return state

    def _fill_fits(self, stem: str) -> None:
        with self.locks.hold(stem):
            with self.db.read() as s:
                sample = get_sample_row(s, stem)
                version = sample.version
                ann = _annotation_of_rows(self._rows(s, sample))
            smp = self.store.load(stem).sample
            gt = build_ground_truth(smp.depth_m, smp.mask, smp.intrinsics, ann)
            fits = [fit_to_json(f, i) for i, f in enumerate(gt.instances)]
            with self.db.write() as s:
                sample = get_sample_row(s, stem)
                if sample.version != version:
                    return
                for row in self._rows(s, sample):
                    if row.position < len(fits):
                        vals = _row_values(fits[row.position])
                        vals.pop("points")
                        vals.pop("mask_id")
                        vals.pop("source")
                        for k, v in vals.items():
                            setattr(row, k, v)

    def sessions(self, stem: str) -> dict[str, Any]:
        """The saves of ``stem`` grouped into editing sessions (:func:`edit_sessions`)."""
        return edit_sessions(self.db, stem)

    # ------------------------------------------------------------ save

    def _verify_sources(self, stem: str, annotation: Annotation) -> Annotation:
        """``annotation`` with each claimed source checked against the suggestions of
        ``stem`` (:func:`glassrecon_core.annotation.verified_source`); computed only when
        an instance claims a suggestion."""
        if self.suggested_points is None or all(i.source == "manual" for i in annotation.instances):
            return annotation
        sug = self.suggested_points(stem)
        return dataclasses.replace(annotation, instances=tuple(
            dataclasses.replace(inst, source=verified_source(
                inst.source, inst.points, None if inst.mask_id is None else sug.get(inst.mask_id)))
            for inst in annotation.instances))

    def save(
        self,
        stem: str,
        items: Sequence[PointsLike],
        *,
        version: int,
        submit: bool,
        user: UserInfo,
    ) -> dict[str, Any]:
        """Save a new annotation of ``stem`` edited from ``version``; regenerate its GT.

        Status becomes ``labeled`` when ``submit`` else ``in_progress``. 409 when
        ``version`` is stale, or the sample is accepted and ``user`` is not an admin."""
        with self.locks.hold(stem):
            with self.db.read() as s:
                sample = get_sample_row(s, stem)
                self._check_editable(s, sample, version, user)
            annotation = self._verify_sources(stem, self.parse(stem, items))
            smp = self.store.load(stem).sample
            gt = build_ground_truth(smp.depth_m, smp.mask, smp.intrinsics, annotation)
            fits = [fit_to_json(f, i) for i, f in enumerate(gt.instances)]
            for f, inst in zip(fits, annotation.instances, strict=True):
                f["source"] = inst.source
            resolved: dict[int, int] = {}
            for i, f in enumerate(fits):  # hull-matched instances may land on one pane
                mid = f.get("mask_id")
                if mid is not None and mid in resolved:
                    raise InvalidInput(
                        f"instances[{i}].mask_id",
                        f"these points match instance {mid}, already annotated by "
                        f"instances[{resolved[mid]}]; give each pane its own points")
                if mid is not None:
                    resolved[mid] = i
            new_status = "labeled" if submit else "in_progress"
            unchanged = f"nothing was saved; {stem!r} is still at version {version}"
            with StagedFiles() as files:  # removes the temporary files unless published
                self._stage_files(files, stem, gt_annotation(fits), gt, unchanged=unchanged)
                try:
                    with guard_database_write(unchanged=unchanged):
                        after = self._commit(stem, fits, version=version, status=new_status,
                                             user=user)
                except _Raced:
                    with self.db.read() as s:
                        self._check_editable(s, get_sample_row(s, stem), version, user)
                    raise Conflict(f"{stem!r} changed meanwhile; reload it") from None
                self._publish(stem, version + 1, files)
            return after

    def _commit(
        self, stem: str, fits: list[dict[str, Any]], *, version: int, status: str, user: UserInfo
    ) -> dict[str, Any]:
        """One transaction: version check-and-bump, annotation rows, audit entry."""
        with self.db.write() as s:
            sample = get_sample_row(s, stem)
            self._check_editable(s, sample, version, user)
            before = self._state(s, sample)
            res = cast(sa.CursorResult[Any], s.execute(
                sa.update(Sample)
                # the status too: a review that committed after our read (PostgreSQL, read
                # committed) must make this save fail, not silently un-accept the sample
                .where(Sample.id == sample.id, Sample.version == version,
                       Sample.status == sample.status)
                .values(version=version + 1, status=status, updated_at=utcnow(),
                        updated_by_id=user.id)
                .execution_options(synchronize_session=False)
            ))
            if res.rowcount != 1:  # another process saved first (PostgreSQL row lock)
                raise _Raced()
            s.execute(sa.delete(InstanceAnnotationRow)
                      .where(InstanceAnnotationRow.sample_id == sample.id))
            s.flush()
            for i, f in enumerate(fits):
                s.add(InstanceAnnotationRow(sample_id=sample.id, position=i,
                                            version=version + 1, created_by_id=user.id,
                                            **_row_values(f)))
            s.flush()
            s.refresh(sample)
            after = self._state(s, sample)
            audit.record(s, action="annotation.save", user_id=user.id, user_name=user.name,
                         sample=sample, before=_audit_form(before), after=_audit_form(after))
        return after

    def _check_editable(self, s: Session, sample: Sample, version: int, user: UserInfo) -> None:
        if sample.version != version:
            raise Conflict(
                f"stale version {version}: {sample.stem!r} is at version {sample.version}; "
                "reload it and apply your changes again",
                current_version=sample.version,
                status=sample.status,
                current=self._state(s, sample),
            )
        if sample.status == "accepted" and user.role != "admin":
            raise Conflict(
                f"{sample.stem!r} is accepted; only an admin can change it",
                current_version=sample.version,
                status=sample.status,
            )

    def _stage_files(self, files: StagedFiles, stem: str, annotation: Annotation,
                     gt: GroundTruth, *, unchanged: str) -> None:
        """Write the annotation JSON, GT and completed depth of ``stem`` to temporary files
        (fsynced); a failure is 507/503 whose detail names the file and ``unchanged``."""
        paths = self.store.paths(stem)
        try:
            files.stage_json(paths.annotation, annotation_to_json(annotation))
            files.stage_npy(paths.gt, gt.gt_depth_m.astype(np.float32))
            files.stage_npy(paths.completed, gt.completed_depth_m.astype(np.float32))
        except OSError as exc:
            raise write_error(exc, root=self.store.root, unchanged=unchanged) from exc

    def _publish(self, stem: str, version: int, files: StagedFiles) -> bool:
        """Rename the staged files of committed ``version`` onto their targets and record
        ``files_version``. False (logged) when a rename failed: the files lag the database
        and :meth:`reconcile_files` rewrites them (see the module docstring)."""
        try:
            files.commit()
        except OSError as exc:
            log.error("%s: version %d is saved in the database but its files could not be "
                      "replaced (%s); they are rewritten at the next start or export",
                      stem, version, exc)
            return False
        try:
            with self.db.write() as s:
                s.execute(
                    sa.update(Sample)
                    .where(Sample.stem == stem, Sample.version == version)
                    .values(files_version=version)
                    .execution_options(synchronize_session=False)
                )
        except (sa.exc.OperationalError, sa.exc.ProgrammingError) as exc:
            # the files are right; a lagging files_version only costs a rewrite later
            log.warning("%s: could not record that the files of version %d are written: %s",
                        stem, version, exc)
        return True

    def reconcile_files(self, *, failed: dict[str, str] | None = None) -> list[str]:
        """Rewrite annotation and GT files of samples whose files lag their database
        version (after a crash between commit and file write). Returns the stems fixed;
        those that could not be fixed are logged and, with ``failed`` given, put there
        with the reason."""
        with self.db.read() as s:
            stems = list(s.scalars(
                sa.select(Sample.stem).where(
                    Sample.present.is_(True), Sample.files_version != Sample.version,
                    Sample.version > 0,
                )
            ))
        fixed = []
        for stem in stems:
            try:
                with self.locks.hold(stem):
                    with self.db.read() as s:
                        sample = get_sample_row(s, stem)
                        version = sample.version
                        ann = _annotation_of_rows(self._rows(s, sample))
                    smp = self.store.load(stem).sample
                    gt = build_ground_truth(smp.depth_m, smp.mask, smp.intrinsics, ann)
                    with StagedFiles() as files:
                        self._stage_files(files, stem, ann, gt,
                                          unchanged="the files still hold an older version")
                        if not self._publish(stem, version, files):
                            raise OSError(f"could not replace the files of version {version}")
                fixed.append(stem)
            except Exception as exc:  # one broken sample must not stop the server
                log.warning("could not rewrite the files of %s: %s", stem, exc)
                if failed is not None:
                    failed[stem] = str(exc)
        if fixed:
            log.info("rewrote annotation/GT files of %d sample(s) after a restart", len(fixed))
        return fixed


def fit_in_window(
    loaded: LoadedSample, points_uv: Any, *, mask_id: int | None, max_fraction: float = 0.6
) -> InstanceFit:
    """:func:`~glassrecon_core.groundtruth.fit_instance` on the sample, given the cached
    instance boxes so the core fits on the window that can matter (same result, faster)."""
    s = loaded.sample
    return fit_instance(s.depth_m, s.mask, s.intrinsics, points_uv, mask_id=mask_id,
                        boxes=loaded.boxes, max_window_fraction=max_fraction)


class _Raced(Exception):
    """The conditional version update matched no row: someone saved first."""


def gt_annotation(fits: Sequence[dict[str, Any]]) -> Annotation:
    """The annotation to write to ``annotations/<stem>.json``: the clicks with each
    instance's resolved mask id (hull matches made explicit)."""
    return Annotation(instances=tuple(
        InstanceAnnotation(mask_id=f["mask_id"], points=np.asarray(f["points"], dtype=np.float64),
                           source=f.get("source", "manual"))
        for f in fits
    ))


def _audit_form(state: dict[str, Any]) -> dict[str, Any]:
    return {
        "version": state["version"],
        "status": state["status"],
        "instances": [{"mask_id": i["mask_id"], "points": i["points"]} for i in state["instances"]],
    }


#: A pause between two saves longer than this starts a new editing session.
EDIT_SESSION_GAP_S = 20 * 60
_SAVES = ("annotation.save", "mask.save")


def edit_sessions(db: Database, stem: str, *, gap_s: int = EDIT_SESSION_GAP_S) -> dict[str, Any]:
    """The saves of sample ``stem`` (every autosave, save and mask save is a version) grouped
    into editing sessions: consecutive saves of one user less than ``gap_s`` seconds apart;
    a submit ends a session, and so do a review and another user's save. Newest first:
    ``{"stem", "saves", "submits", "gap_s", "sessions": [{"user", "started_at", "ended_at",
    "saves", "from_version", "to_version", "submitted"}]}`` (times ISO 8601, UTC)."""
    with db.read() as s:
        sample = get_sample_row(s, stem)
        rows = list(s.scalars(
            sa.select(AuditEntry)
            .where(AuditEntry.sample_id == sample.id,
                   sa.or_(AuditEntry.action.in_(_SAVES), AuditEntry.action.startswith("review.")))
            .order_by(AuditEntry.id)))
    sessions: list[dict[str, Any]] = []
    current: dict[str, Any] | None = None
    last_at = None
    for e in rows:
        if e.action.startswith("review."):
            current = None
            continue
        before = e.before if isinstance(e.before, dict) else {}
        after = e.after if isinstance(e.after, dict) else {}
        version = int(after.get("version") or 0)
        fresh = (current is None or current["user"] != e.user_name or last_at is None
                 or (e.at - last_at).total_seconds() > gap_s)
        if fresh:
            current = {"user": e.user_name, "started_at": e.at.isoformat(), "saves": 0,
                       "from_version": int(before.get("version") or max(version - 1, 0)),
                       "submitted": False}
            sessions.append(current)
        assert current is not None
        current["saves"] += 1
        current["ended_at"] = e.at.isoformat()
        current["to_version"] = version
        last_at = e.at
        if e.action == "annotation.save" and after.get("status") == "labeled" \
                and before.get("status") != "labeled":
            current["submitted"] = True
            current = None  # a submit ends the session
    return {"stem": stem, "saves": sum(x["saves"] for x in sessions),
            "submits": sum(1 for x in sessions if x["submitted"]), "gap_s": gap_s,
            "sessions": sessions[::-1]}
