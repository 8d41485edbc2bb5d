"""RGB-D sequences: a folder of frames in the dataset layout, plus camera poses.

```
<sequence>/images/<stem>.png, sensor_depths/, intrinsics/, masks/ ...   as a dataset (design.md)
<sequence>/poses/<stem>.txt | .json     one T_world_camera per frame (4x4; wins when present)
<sequence>/groundtruth.txt              or TUM RGB-D: "timestamp tx ty tz qx qy qz qw" per line
<sequence>/rgb.txt                      TUM RGB-D: "timestamp images/<stem>.png" per line
<sequence>/priors/<name>/<stem>.npy     relative priors (as a dataset)
<sequence>/corrected_depths/<stem>.png  corrected depth (uint16, the frame's depth_scale)
```

Poses are ``T_world_camera`` (4, 4) float64: camera-frame points (x right, y down,
z forward, meters) to world. TUM quaternions are Hamilton ``(qx, qy, qz, qw)``; a frame
gets the ground-truth pose nearest its timestamp, if within ``max_dt_s`` (0.02 s, as
TUM's ``associate.py``). A frame's timestamp comes from ``rgb.txt``, else from its stem
when that is a number (TUM's own file names). ``poses/<stem>.txt`` holds 16 (or 12: the
top 3x4) whitespace-separated numbers in row-major order; ``poses/<stem>.json`` holds
``{"T_world_camera": [[...], ...]}`` or the bare 4x4 list.

Correction (:func:`correct_sequence`) aligns a prior to each frame's sensor depth with
:func:`glassrecon_core.alignment.align` and writes the aligned depth in the same uint16 units
as the sensor depth, so any RGB-D SLAM or mapping system can read it in its place.
"""

from __future__ import annotations

import functools
import json
import math
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from glassrecon_core import tolerances as tol
from glassrecon_core.alignment import DEFAULT_METHOD, Alignment, Method, Space
from glassrecon_core.alignment.common import uses_glass_mask
from glassrecon_core.alignment.request import AlignRequest, align_request
from glassrecon_core.camera import Intrinsics
from glassrecon_core.conventions import finite_or_none, sensor_valid
from glassrecon_core.errors import DatasetError, GlassReconError
from glassrecon_core.io.dataset import (
    Sample,
    atomic_write,
    list_stems,
    load_sample,
    read_depth_png,
    read_prior,
    read_prior_info,
    sample_paths,
    validate_stem,
    write_depth_png,
    write_json,
)
from glassrecon_core.nav.temporal import (
    TEMPORAL_MODES,
    PoseCheck,
    TemporalCorrector,
    TemporalMode,
    TemporalResult,
    temporal_report_path,
)
from glassrecon_core.nav.uncertainty import frame_uncertainty, write_uncertainty

__all__ = [
    "CORRECTED_DIR",
    "NAV_DIR",
    "POSES_DIR",
    "TUM_GROUNDTRUTH",
    "TUM_RGB",
    "CorrectedFrame",
    "LoadedFrame",
    "CorrectionReport",
    "MapFrames",
    "DepthSource",
    "PoseFormat",
    "SequenceInfo",
    "correct_frame",
    "correct_sequence",
    "corrected_depth_path",
    "format_tum_trajectory",
    "load_frame",
    "load_sequence",
    "matrix_to_quaternion",
    "parse_tum_trajectory",
    "quaternion_to_matrix",
    "read_poses",
    "write_poses",
]

POSES_DIR = "poses"
TUM_GROUNDTRUTH = "groundtruth.txt"
TUM_RGB = "rgb.txt"
CORRECTED_DIR = "corrected_depths"
#: Default folder (under the sequence) of the navigation outputs: nav/<name>/map.yaml ...
NAV_DIR = "nav"
#: Per-sequence record of a correction run (under the corrected depth folder).
CORRECTION_FILE = "correction.json"

DepthSource = Literal["raw", "corrected"]
PoseFormat = Literal["tum", "txt", "json"]

_F64 = npt.NDArray[np.float64]
_F32 = npt.NDArray[np.float32]
_NUM = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")  # fullmatch


# ---------------------------------------------------------------- rotations


def quaternion_to_matrix(q_xyzw: npt.ArrayLike) -> _F64:
    """Rotation matrix (3, 3) float64 of a Hamilton quaternion ``(qx, qy, qz, qw)``
    (normalised first). Raises GlassReconError for a zero or non-finite quaternion."""
    q = np.asarray(q_xyzw, dtype=np.float64).reshape(-1)
    n = float(np.linalg.norm(q)) if q.size == 4 else 0.0
    if q.size != 4 or not math.isfinite(n) or n < 1e-12:
        raise GlassReconError(f"quaternion must be 4 finite numbers, not all 0, got {q.tolist()}")
    x, y, z, w = q / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quaternion(r: npt.ArrayLike) -> _F64:
    """Hamilton quaternion ``(qx, qy, qz, qw)`` (4,) float64, unit, qw >= 0, of a rotation
    matrix (3, 3) (Shepperd's method: stable for every rotation)."""
    m = np.asarray(r, dtype=np.float64)
    tr = float(np.trace(m))
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = np.array([(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s])
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = np.array([0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s])
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = np.array([(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s])
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = np.array([(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s])
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def _checked_pose(t: npt.ArrayLike, where: str) -> _F64:
    """A valid T_world_camera (4, 4): finite, bottom row 0 0 0 1, rotation orthonormal
    (within POSE_ORTHONORMAL_TOL) with det +1; the rotation is re-orthonormalised."""
    m = np.asarray(t, dtype=np.float64)
    if m.shape == (3, 4):
        m = np.vstack([m, [0.0, 0.0, 0.0, 1.0]])
    if m.shape != (4, 4):
        raise DatasetError(f"{where}: a pose must be 4x4 (or 3x4), got shape {m.shape}")
    if not np.isfinite(m).all():
        raise DatasetError(f"{where}: pose has non-finite values")
    if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], atol=tol.POSE_ORTHONORMAL_TOL):
        raise DatasetError(f"{where}: pose bottom row must be 0 0 0 1, got {m[3].tolist()}")
    r = m[:3, :3]
    err = float(np.abs(r.T @ r - np.eye(3)).max())
    if err > tol.POSE_ORTHONORMAL_TOL or np.linalg.det(r) <= 0:
        raise DatasetError(
            f"{where}: pose rotation is not a rotation "
            f"(|R^T R - I| = {err:.2g}, det = {np.linalg.det(r):.3g})")
    u, _, vt = np.linalg.svd(r)
    out = np.eye(4)
    out[:3, :3] = u @ vt
    out[:3, 3] = m[:3, 3]
    return out


# ---------------------------------------------------------------- TUM trajectories


def parse_tum_trajectory(text: str, *, where: str = TUM_GROUNDTRUTH) -> tuple[_F64, _F64]:
    """Parse TUM ``timestamp tx ty tz qx qy qz qw`` lines ('#' comments, blank lines ok).

    Returns timestamps (N,) float64 seconds, sorted, and T_world_camera (N, 4, 4) float64.
    DatasetError names the file and line of a malformed entry."""
    stamps: list[float] = []
    poses: list[_F64] = []
    for no, line in enumerate(text.splitlines(), start=1):
        s = line.split("#", 1)[0].strip()
        if not s:
            continue
        parts = s.replace(",", " ").split()
        if len(parts) != 8:
            raise DatasetError(f"{where}:{no}: expected 8 numbers (timestamp tx ty tz qx qy qz qw), "
                               f"got {len(parts)}")
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            raise DatasetError(f"{where}:{no}: not numbers: {s!r}") from None
        if not all(math.isfinite(v) for v in vals):
            raise DatasetError(f"{where}:{no}: non-finite value")
        t = np.eye(4)
        try:
            t[:3, :3] = quaternion_to_matrix(vals[4:8])
        except GlassReconError as exc:
            raise DatasetError(f"{where}:{no}: {exc}") from None
        t[:3, 3] = vals[1:4]
        stamps.append(vals[0])
        poses.append(t)
    if not stamps:
        return np.zeros(0), np.zeros((0, 4, 4))
    ts = np.asarray(stamps)
    order = np.argsort(ts, kind="stable")
    return ts[order], np.stack(poses)[order]


def format_tum_trajectory(timestamps_s: npt.ArrayLike, T_world_camera: npt.ArrayLike) -> str:  # noqa: N803
    """TUM ``groundtruth.txt`` text of timestamps (N,) seconds and poses (N, 4, 4)."""
    ts = np.asarray(timestamps_s, dtype=np.float64).reshape(-1)
    tt = np.asarray(T_world_camera, dtype=np.float64).reshape(-1, 4, 4)
    if ts.shape[0] != tt.shape[0]:
        raise GlassReconError(f"format_tum_trajectory: {ts.shape[0]} timestamps but {tt.shape[0]} poses")
    lines = ["# ground truth trajectory (T_world_camera)", "# timestamp tx ty tz qx qy qz qw"]
    for t, m in zip(ts, tt, strict=True):
        q = matrix_to_quaternion(m[:3, :3])
        x, y, z = m[:3, 3]
        lines.append(f"{t:.6f} {x:.6f} {y:.6f} {z:.6f} {q[0]:.7f} {q[1]:.7f} {q[2]:.7f} {q[3]:.7f}")
    return "\n".join(lines) + "\n"


def _frame_timestamps(root: Path, stems: Sequence[str]) -> dict[str, float]:
    """Timestamps of the frames from rgb.txt, else from numeric stems."""
    out: dict[str, float] = {}
    p = root / TUM_RGB
    if p.exists():
        for no, line in enumerate(p.read_text(encoding="utf-8").splitlines(), start=1):
            s = line.split("#", 1)[0].strip()
            if not s:
                continue
            parts = s.split()
            if len(parts) < 2:
                raise DatasetError(f"{p}:{no}: expected 'timestamp filename'")
            try:
                out[Path(parts[1]).stem] = float(parts[0])
            except ValueError:
                raise DatasetError(f"{p}:{no}: timestamp is not a number: {parts[0]!r}") from None
        return out
    for stem in stems:
        if _NUM.fullmatch(stem):
            out[stem] = float(stem)
    return out


# ---------------------------------------------------------------- poses


def _read_pose_file(path: Path) -> _F64:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read pose ({exc.strerror})") from None
    if path.suffix == ".json":
        try:
            data: Any = json.loads(text)
        except json.JSONDecodeError as exc:
            raise DatasetError(f"{path}: invalid JSON at line {exc.lineno}: {exc.msg}") from None
        if isinstance(data, dict):
            if "T_world_camera" not in data:
                raise DatasetError(f"{path}: needs a 'T_world_camera' 4x4 matrix")
            data = data["T_world_camera"]
        try:
            arr = np.asarray(data, dtype=np.float64)
        except (TypeError, ValueError):
            raise DatasetError(f"{path}: T_world_camera must be numbers") from None
    else:
        try:
            arr = np.asarray([float(v) for v in text.replace(",", " ").split()], dtype=np.float64)
        except ValueError:
            raise DatasetError(f"{path}: a pose file holds 16 (or 12) numbers") from None
    if arr.size in (12, 16):
        arr = arr.reshape(-1, 4)
    return _checked_pose(arr, str(path))


def read_poses(
    root: str | Path, stems: Sequence[str] | None = None, *, max_dt_s: float = 0.02
) -> dict[str, _F64]:
    """T_world_camera (4, 4) float64 of each frame that has one, by stem.

    stems: the frames (default: every image in ``root/images``). Per-frame files
    ``poses/<stem>.txt|.json`` win; frames without one get the TUM ``groundtruth.txt`` pose
    nearest their timestamp within ``max_dt_s`` seconds. Frames with no pose are absent."""
    r = Path(root)
    names = list(stems) if stems is not None else list_stems(r)
    out: dict[str, _F64] = {}
    pdir = r / POSES_DIR
    for stem in names:
        validate_stem(stem)
        for ext in (".txt", ".json"):
            f = pdir / f"{stem}{ext}"
            if f.exists():
                out[stem] = _read_pose_file(f)
                break
    rest = [s for s in names if s not in out]
    gt = r / TUM_GROUNDTRUTH
    if rest and gt.exists():
        ts, tt = parse_tum_trajectory(gt.read_text(encoding="utf-8"), where=str(gt))
        if ts.size:
            stamps = _frame_timestamps(r, rest)
            if not stamps:
                raise DatasetError(
                    f"{gt}: frames need timestamps to match poses: add {TUM_RGB} ('timestamp "
                    f"images/<stem>.png' lines) or name the frames by their timestamps")
            for stem in rest:
                if stem not in stamps:
                    continue
                t = stamps[stem]
                i = int(np.searchsorted(ts, t))
                cand = [j for j in (i - 1, i) if 0 <= j < ts.size]
                j = min(cand, key=lambda k: abs(ts[k] - t))
                if abs(ts[j] - t) <= max_dt_s:
                    out[stem] = _checked_pose(tt[j], f"{gt} (t = {ts[j]:.6f})")
    return out


def write_poses(
    root: str | Path,
    stems: Sequence[str],
    T_world_camera: npt.ArrayLike,  # noqa: N803
    *,
    timestamps: Sequence[float] | None = None,
    fmt: PoseFormat = "tum",
) -> list[Path]:
    """Write poses (N, 4, 4) of frames ``stems``: ``tum`` (groundtruth.txt + rgb.txt; needs
    ``timestamps``, seconds), ``txt`` or ``json`` (poses/<stem>.txt|.json). Returns the files."""
    r = Path(root)
    tt = np.asarray(T_world_camera, dtype=np.float64).reshape(-1, 4, 4)
    if len(stems) != tt.shape[0]:
        raise GlassReconError(f"write_poses: {len(stems)} stems but {tt.shape[0]} poses")
    for stem, m in zip(stems, tt, strict=True):
        validate_stem(stem)
        _checked_pose(m, f"pose of {stem}")
    if fmt == "tum":
        if timestamps is None or len(timestamps) != len(stems):
            raise GlassReconError("write_poses: the TUM format needs one timestamp per frame")
        gt, rgb = r / TUM_GROUNDTRUTH, r / TUM_RGB
        with atomic_write(gt, "w") as f:
            f.write(format_tum_trajectory(timestamps, tt))
        lines = ["# color images", "# timestamp filename"]
        for stem, t in zip(stems, timestamps, strict=True):
            img = sample_paths(r, stem).rgb
            lines.append(f"{float(t):.6f} {img.relative_to(r).as_posix()}")
        with atomic_write(rgb, "w") as f:
            f.write("\n".join(lines) + "\n")
        return [gt, rgb]
    if fmt not in ("txt", "json"):
        raise GlassReconError(f"write_poses: unknown format {fmt!r}; choose tum, txt or json")
    paths = []
    for stem, m in zip(stems, tt, strict=True):
        p = r / POSES_DIR / f"{stem}.{fmt}"
        if fmt == "json":
            write_json(p, {"T_world_camera": m.tolist()})
        else:
            with atomic_write(p, "w") as f:
                f.write("\n".join(" ".join(f"{v:.9g}" for v in row) for row in m) + "\n")
        paths.append(p)
    return paths


@dataclass(frozen=True)
class SequenceInfo:
    """A sequence's frames that have poses, in stem order.

    root: the folder. stems: (N,) frame names. T_world_camera: (N, 4, 4) float64.
    unposed: frames (images) without a pose, skipped."""

    root: Path
    stems: tuple[str, ...]
    T_world_camera: _F64  # noqa: N815
    unposed: tuple[str, ...] = ()

    def __len__(self) -> int:
        return len(self.stems)


def load_sequence(root: str | Path, *, max_dt_s: float = 0.02) -> SequenceInfo:
    """The frames of sequence ``root`` with their poses. DatasetError when the folder has
    no images or no frame has a pose."""
    r = Path(root)
    stems = list_stems(r)
    if not stems:
        raise DatasetError(f"{r}: no frames in {r / 'images'}")
    poses = read_poses(r, stems, max_dt_s=max_dt_s)
    posed = [s for s in stems if s in poses]
    if not posed:
        raise DatasetError(
            f"{r}: no frame has a pose (need {POSES_DIR}/<stem>.txt|.json, or {TUM_GROUNDTRUTH} "
            f"with {TUM_RGB} / timestamp-named frames)")
    return SequenceInfo(root=r, stems=tuple(posed),
                        T_world_camera=np.stack([poses[s] for s in posed]),
                        unposed=tuple(s for s in stems if s not in poses))


def corrected_depth_path(root: str | Path, stem: str, *, out_dir: str | Path | None = None) -> Path:
    """``root/corrected_depths/<stem>.png`` (or ``out_dir/<stem>.png``)."""
    d = Path(out_dir) if out_dir is not None else Path(root) / CORRECTED_DIR
    return d / f"{validate_stem(stem)}.png"


@dataclass(frozen=True)
class LoadedFrame:
    """One frame ready for mapping: depth_m (H, W) float32 meters, 0 = none; rgb (H, W, 3)
    uint8; the sample's intrinsics and depth_scale."""

    stem: str
    depth_m: _F32
    rgb: npt.NDArray[np.uint8]
    intrinsics: Any
    depth_scale: float


def load_frame(
    root: str | Path,
    stem: str,
    *,
    depth: DepthSource = "raw",
    depth_scale: float | None = None,
    corrected_dir: str | Path | None = None,
) -> LoadedFrame:
    """Read frame ``stem`` with its sensor depth (``raw``) or its corrected depth
    (``corrected``: ``corrected_depths/<stem>.png`` in the frame's depth_scale)."""
    s = load_sample(root, stem, depth_scale=depth_scale, require_mask=False)
    d = s.depth_m
    if depth == "corrected":
        p = corrected_depth_path(root, stem, out_dir=corrected_dir)
        if not p.exists():
            raise DatasetError(f"{p}: no corrected depth for frame '{stem}' (run glassrecon correct)")
        d = read_depth_png(p, s.depth_scale)
        if d.shape != s.shape:
            raise DatasetError(f"{p}: corrected depth is {d.shape[1]}x{d.shape[0]} but the frame is "
                               f"{s.shape[1]}x{s.shape[0]}")
    elif depth != "raw":
        raise GlassReconError(f"load_frame: depth must be raw or corrected, got {depth!r}")
    return LoadedFrame(stem, d, s.rgb, s.intrinsics, s.depth_scale)


# ---------------------------------------------------------------- correction


@dataclass(frozen=True)
class CorrectedFrame:
    """depth_m: (H, W) float32 corrected depth, meters, 0 = none. alignment: the fit
    (scale, shift, diagnostics). kept_raw: (H, W) bool, pixels where the sensor depth was
    kept (all False unless ``keep_raw``)."""

    depth_m: _F32
    alignment: Alignment
    kept_raw: npt.NDArray[np.bool_]


def correct_frame(
    prior: npt.NDArray[np.floating[Any]],
    raw_m: npt.NDArray[np.floating[Any]],
    *,
    method: Method = DEFAULT_METHOD,
    space: Space = "depth",
    mask: npt.NDArray[Any] | None = None,
    keep_raw: bool = False,
    seed: int = 0,
    request: AlignRequest | None = None,
    intrinsics: Intrinsics | None = None,
) -> CorrectedFrame:
    """Correct one frame: align ``prior`` (H, W) to sensor depth ``raw_m`` (H, W) float32
    meters (0 = none) and return the aligned depth.

    keep_raw: keep the sensor depth where it is valid and not behind the aligned prior by
    more than ``tolerances.KEEP_RAW_BEHIND_REL`` (relative): glass only ever reads missing
    or too far, so what is kept is real surface, at the sensor's precision. request: the
    alignment (:class:`~glassrecon_core.alignment.request.AlignRequest`; its ``auto`` space is
    ``space``); then ``mask`` is the frame's glass mask, given to the aligner only when
    ``request.use_mask``. Without a request: ``method``, ``seed``, and ``mask`` (when
    given) excluded from the fit. Method ``planes`` always needs ``mask`` (the frame's
    glass instance ids) and ``intrinsics`` for its pane planes
    (:func:`~glassrecon_core.suggest.planes_method.align_planes`)."""
    if request is None:
        request = AlignRequest(method=method, space=space, seed=seed, use_mask=mask is not None)
    a = align_request(prior, raw_m, request, glass_mask=mask, prior_space=space,
                      intrinsics=intrinsics)
    d = a.depth
    kept = np.zeros(d.shape, dtype=bool)
    if keep_raw:
        raw = np.asarray(raw_m, dtype=np.float32)
        valid = sensor_valid(raw)
        kept = valid & ((d <= 0) | (raw <= d * np.float32(1.0 + tol.KEEP_RAW_BEHIND_REL)))
        d = np.where(kept, raw, d).astype(np.float32)
    return CorrectedFrame(depth_m=d, alignment=a, kept_raw=kept)


@dataclass(frozen=True)
class CorrectionReport:
    """What :func:`correct_sequence` did: out_dir; written: stems written; failed:
    (stem, reason) of frames that could not be aligned; per-frame fits (stem -> scale,
    shift, inlier fraction); prior, method, space; seconds per frame (align + write);
    temporal: the temporal_report.json frames (``correct --temporal``), alone: (stem,
    reason) of the frames it corrected alone (no pose, pose jump)."""

    out_dir: Path
    written: tuple[str, ...]
    failed: tuple[tuple[str, str], ...]
    fits: dict[str, dict[str, float | None]]
    prior: str
    method: str
    space: str
    seconds: tuple[float, ...]
    temporal: tuple[dict[str, Any], ...] = ()
    alone: tuple[tuple[str, str | None], ...] = ()


_FrameOutcome = tuple[str, dict[str, float | None] | None, str | None, float]
#: ``map_frames(fn, stems)``: ``fn(stem)`` for every stem, in order (e.g. on a cluster).
MapFrames = Callable[[Callable[[str], _FrameOutcome], Sequence[str]], Iterable[_FrameOutcome]]


def _load_and_correct(r: Path, stem: str, *, prior: str, space: Space, keep_raw: bool,
                      depth_scale: float | None,
                      request: AlignRequest) -> tuple[Sample, _F32, CorrectedFrame]:
    """Read frame ``stem`` and its prior, correct it alone: (sample, prior, corrected)."""
    s = load_sample(r, stem, depth_scale=depth_scale,
                    require_mask=request.use_mask or uses_glass_mask(request.method))
    p = read_prior(r, prior, stem, shape=s.shape)
    c = correct_frame(p, s.depth_m, space=space, mask=s.mask, keep_raw=keep_raw,
                      request=request, intrinsics=s.intrinsics)
    return s, p, c


def _fit_record(c: CorrectedFrame) -> dict[str, float | None]:
    d = c.alignment.diagnostics
    return {"scale": c.alignment.scale, "shift": c.alignment.shift,
            "inlier_fraction": finite_or_none(d.inlier_fraction),
            "kept_raw_fraction": float(c.kept_raw.mean()),
            "mask_used": float(d.mask_used)}


def _correct_one(r: Path, stem: str, *, prior: str, space: Space, out: Path, keep_raw: bool,
                 depth_scale: float | None, request: AlignRequest) -> _FrameOutcome:
    """Correct and write one frame (depth and uncertainty): (stem, fit or None, error or
    None, seconds)."""
    import time

    t0 = time.perf_counter()
    try:  # a bad frame (unreadable depth, missing prior) is reported, never ends the run
        s, _, c = _load_and_correct(r, stem, prior=prior, space=space, keep_raw=keep_raw,
                                    depth_scale=depth_scale, request=request)
    except GlassReconError as exc:
        return stem, None, str(exc), time.perf_counter() - t0
    write_depth_png(corrected_depth_path(r, stem, out_dir=out), c.depth_m, s.depth_scale)
    write_uncertainty(r, stem, _stored_uncertainty(c.depth_m, s), out_dir=out)
    return stem, _fit_record(c), None, time.perf_counter() - t0


def _stored_uncertainty(depth_m: _F32, s: Sample, temporal_m: _F32 | None = None) -> _F32:
    """The uncertainty of the depth as written (uint16 PNG: 0 exactly where it reads 0)."""
    q = np.round(np.asarray(depth_m, dtype=np.float64) * s.depth_scale)
    written = np.where((q >= 1) & (q <= 65535), depth_m, np.float32(0.0)).astype(np.float32)
    return frame_uncertainty(written, s.depth_m, glass_mask=s.mask, temporal_m=temporal_m)


def correct_sequence(
    root: str | Path,
    *,
    prior: str,
    method: Method = DEFAULT_METHOD,
    space: Space | Literal["auto"] = "auto",
    out_dir: str | Path | None = None,
    stems: Sequence[str] | None = None,
    use_mask: bool = False,
    keep_raw: bool = False,
    depth_scale: float | None = None,
    seed: int = 0,
    on_progress: Callable[[int, int], None] | None = None,
    request: AlignRequest | None = None,
    map_frames: MapFrames | None = None,
    temporal: TemporalMode | None = None,
) -> CorrectionReport:
    """Correct every frame of ``root`` (or ``stems``) with precomputed prior ``prior``
    (``priors/<prior>/<stem>.npy``); write ``out_dir/<stem>.png`` (default
    ``root/corrected_depths``) in each frame's sensor units, and ``correction.json``.

    request: the alignment (:class:`~glassrecon_core.alignment.request.AlignRequest`); without one,
    ``method``, ``space``, ``seed`` and ``use_mask`` make it. space ``auto``: from
    ``priors/<prior>/prior.json``. use_mask: give the glass masks to the aligner (default
    blind, as published). Frames whose alignment fails are listed in ``failed`` and
    written nowhere. map_frames: runs the per-frame function (picklable) over the stems
    and returns its results in order (default: the builtin ``map``, here; the CLI passes
    one that runs them in worker processes or on a cluster). Every written frame also gets
    its uncertainty map (:mod:`glassrecon_core.nav.uncertainty`).

    temporal: ``causal`` or ``both`` checks and fixes each frame against the earlier (and,
    with ``both``, later) frames fused with the poses (:mod:`glassrecon_core.nav.temporal`),
    in walk order in this process (map_frames is not used), and writes
    ``temporal_report.json`` (:func:`~glassrecon_core.nav.temporal.temporal_report_path`);
    the report's ``temporal`` holds its frames, ``alone`` the frames corrected alone."""
    r = Path(root)
    if request is None:
        if space not in ("auto", "depth", "disparity"):
            raise GlassReconError(f"correct: space must be auto, depth or disparity, got {space!r}")
        request = AlignRequest(method=method, space=space, seed=seed, use_mask=use_mask)
    info = read_prior_info(r, prior)
    sp: Space = request.fit_space(info.space)
    method, use_mask = request.method, request.use_mask
    names = list(stems) if stems is not None else list_stems(r)
    out = Path(out_dir) if out_dir is not None else r / CORRECTED_DIR
    written: list[str] = []
    failed: list[tuple[str, str]] = []
    fits: dict[str, dict[str, float | None]] = {}
    secs: list[float] = []
    work = functools.partial(_correct_one, r, prior=prior, space=sp, out=out, keep_raw=keep_raw,
                             depth_scale=depth_scale, request=request)
    tframes: list[dict[str, Any]] = []
    if temporal is not None:
        if temporal not in TEMPORAL_MODES:
            raise GlassReconError(f"correct: temporal must be causal or both, got {temporal!r}")
        outcomes: Iterable[_FrameOutcome] = _correct_temporal(
            r, names, prior=prior, space=sp, out=out, keep_raw=keep_raw, depth_scale=depth_scale,
            request=request, mode=temporal, frames=tframes)
    else:
        outcomes = (map_frames or map)(work, names)
    for i, (stem, fit, err, seconds) in enumerate(outcomes):
        if fit is None:
            failed.append((stem, str(err)))
        else:
            fits[stem] = fit
            written.append(stem)
        secs.append(seconds)
        if on_progress is not None:
            on_progress(i + 1, len(names))
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / CORRECTION_FILE, {
        "prior": prior, "method": method, "space": sp, "use_mask": use_mask, "keep_raw": keep_raw,
        "seed": request.seed, "request": request.with_space(sp).to_dict(), "frames": fits,
        "failed": [{"stem": s, "error": e} for s, e in failed],
        **({"temporal": temporal} if temporal is not None else {}),
    })
    if temporal is not None:
        write_json(temporal_report_path(r, out_dir), _temporal_summary(tframes, mode=temporal, method=method))
    return CorrectionReport(out_dir=out, written=tuple(written), failed=tuple(failed), fits=fits,
                            prior=prior, method=method, space=sp, seconds=tuple(secs),
                            temporal=tuple(tframes),
                            alone=tuple((f["stem"], f["reason"]) for f in tframes if f["alone"]))


def _temporal_summary(frames: list[dict[str, Any]], *, mode: str, method: str) -> dict[str, Any]:
    """The temporal_report.json document."""
    cons = [f["consistency"] for f in frames if f["consistency"] is not None]
    return {"mode": mode, "method": method, "frames": frames, "summary": {
        "frames": len(frames),
        "refit": sum(1 for f in frames if f["refit"]),
        "frames_with_replaced_pixels": sum(1 for f in frames if f["pixels_replaced"] > 0),
        "pixels_replaced": sum(int(f["pixels_replaced"]) for f in frames),
        "alone": sum(1 for f in frames if f["alone"]),
        "mean_consistency": float(np.mean(cons)) if cons else None,
        "min_consistency": float(np.min(cons)) if cons else None,
    }}


_Loaded = tuple[Sample, _F32, CorrectedFrame]


def _temporal_step(tc: TemporalCorrector, i: int, got: _Loaded, pose: _F64 | None, *, space: Space,
                   keep_raw: bool, request: AlignRequest,
                   has_mask: bool) -> tuple[TemporalResult | None, PoseCheck]:
    """Frame i through the corrector (checked, stepped, stored); None when corrected alone.
    has_mask: the frame has a glass mask file (its mask then tells the corrector which
    pixels are off the glass; without one its empty mask would say none is glass)."""
    s, p, c = got
    pc = tc.check_pose(i, pose)
    if pc.alone or pose is None:
        return None, pc

    def refit(raw_m: _F32) -> _F32:
        return correct_frame(p, raw_m, space=space, mask=s.mask, keep_raw=keep_raw, request=request,
                             intrinsics=s.intrinsics).depth_m

    res = tc.step(i, c.depth_m, s.depth_m, s.intrinsics, pose, refit=refit,
                  glass_mask=(s.mask > 0) if has_mask else None)
    tc.add(i, res.evidence_m(), s.intrinsics, pose)  # not its replaced pixels: they came from the store
    return res, pc


def _merge_both(fwd: TemporalResult, bwd: TemporalResult | None) -> TemporalResult:
    """``both``: the forward (causal) result, plus the pixels only the backward pass replaced."""
    if bwd is None or not bwd.pixels_replaced:
        return fwd
    add = (bwd.depth_m != fwd.depth_m) & (bwd.disagreement_m > 0) & (fwd.disagreement_m <= 0)
    if not add.any():
        return fwd
    d = np.where(add, bwd.depth_m, fwd.depth_m).astype(np.float32)
    g = np.where(add, bwd.disagreement_m, fwd.disagreement_m).astype(np.float32)
    return replace(fwd, depth_m=d, disagreement_m=g, pixels_replaced=fwd.pixels_replaced + int(add.sum()))


def _correct_temporal(r: Path, names: Sequence[str], *, prior: str, space: Space, out: Path,
                      keep_raw: bool, depth_scale: float | None, request: AlignRequest,
                      mode: TemporalMode, frames: list[dict[str, Any]]) -> Iterable[_FrameOutcome]:
    """Correct ``names`` in walk order with the temporal step; yields each frame's outcome
    after writing it, appends its report entry to ``frames``. ``causal`` reads frame i's
    files only when it corrects frame i, after the earlier ones; ``both`` corrects every
    frame alone first, runs the temporal step backwards (later frames first), then forwards,
    and adds to the forward result the pixels only the backward pass replaced."""
    import time

    poses = read_poses(r, names)

    def load(stem: str) -> _Loaded | str:
        try:
            return _load_and_correct(r, stem, prior=prior, space=space, keep_raw=keep_raw,
                                     depth_scale=depth_scale, request=request)
        except GlassReconError as exc:
            return str(exc)

    kw: dict[str, Any] = {"space": space, "keep_raw": keep_raw, "request": request}
    loaded: dict[int, _Loaded | str] = {}
    backward: dict[int, TemporalResult | None] = {}
    if mode == "both":
        loaded = {i: load(stem) for i, stem in enumerate(names)}
        tb = TemporalCorrector()
        n = len(names)
        for i in reversed(range(n)):
            got = loaded[i]
            if not isinstance(got, str):  # indices mirrored: the pose check sees a forward walk
                backward[i] = _temporal_step(tb, n - 1 - i, got, poses.get(names[i]), **kw,
                                             has_mask=sample_paths(r, names[i]).mask.exists())[0]
    tc = TemporalCorrector()
    for i, stem in enumerate(names):
        t0 = time.perf_counter()
        got = loaded.pop(i) if i in loaded else load(stem)
        if isinstance(got, str):
            yield stem, None, got, time.perf_counter() - t0
            continue
        s, _, c = got
        res, pc = _temporal_step(tc, i, got, poses.get(stem), **kw,
                                 has_mask=sample_paths(r, stem).mask.exists())
        if res is not None and mode == "both":
            res = _merge_both(res, backward.pop(i, None))
        d = c.depth_m if res is None else res.depth_m
        write_depth_png(corrected_depth_path(r, stem, out_dir=out), d, s.depth_scale)
        write_uncertainty(r, stem, _stored_uncertainty(d, s, None if res is None else res.disagreement_m),
                          out_dir=out)
        frames.append({
            "stem": stem, "scale": c.alignment.scale, "shift": c.alignment.shift,
            "consistency": None if res is None else finite_or_none(res.consistency),
            "scale_vs_fused": None if res is None else finite_or_none(res.scale_vs_fused),
            "refit": bool(res is not None and res.refit),
            "pixels_replaced": 0 if res is None else res.pixels_replaced,
            "alone": pc.alone, "reason": pc.reason,
        })
        yield stem, _fit_record(c), None, time.perf_counter() - t0
