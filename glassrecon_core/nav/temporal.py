"""Temporal consistency of corrected depth along a posed sequence (``correct --temporal``).

Each frame is first corrected alone (any alignment method, through
:func:`glassrecon_core.nav.sequence.correct_frame`). Then, with the poses:

1. **Fused scene.** The final corrected depth of the earlier frames (``TEMPORAL_WINDOW`` of
   them; with ``both`` also the per-frame depth of as many later frames) is kept in world
   coordinates (every ``TEMPORAL_STRIDE_PX``-th pixel, depth edges dropped) and reprojected
   into the frame on cells of ``TEMPORAL_GRID_PX`` pixels: a z-buffer per stored frame, their
   median per cell; a cell is *confident* when ``TEMPORAL_MIN_SOURCES`` stored frames see it
   and agree within ``TEMPORAL_AGREE_REL``.
2. **Check.** On confident cells: the per-pixel disagreement ``(corrected - fused) / fused``,
   the share that agrees (the frame's ``consistency``, 0..1) and the median ratio
   fused / corrected (its scale against the scene).
3. **Re-fit.** A frame with more than ``TEMPORAL_REFIT_FRACTION`` of its confident cells in
   disagreement, or whose scale is off by more than ``TEMPORAL_SCALE_REL``, is aligned again
   with its sensor depth restricted to the pixels that agree with the scene.
4. **Replace.** Regions where the frame sees *behind* the confident fused scene (a prior
   that sees through glass: the scene there was seen on the pane by earlier frames) get the
   scene's depth: the ray-plane depth of a plane fitted to the region's fused points (a
   pane) when they are planar (``TEMPORAL_PLANE_RMS_REL``), else the fused depth itself.
   The planes so found are kept in world coordinates (:attr:`TemporalCorrector.planes`);
   a region whose own fused points make no plane (a pane seen grazing, or without its
   frame) takes the kept plane most of them lie on. Not replaced: a pixel where the frame
   reads a surface in front of its own sensor, nearer the scene than the sensor
   (:func:`_own_surface`): a see-through prior reads the room behind as the see-through
   sensor does; a frame in front of that sensor reads the pane itself, and reading behind
   the scene there is the scene's error as much as the frame's (one stored frame too near).
   Nor, off the frame's glass mask (when it has one), a pixel whose own sensor refutes the
   scene (:func:`_sensor_refutes`): a sensor sees through glass only, so off the glass it
   is the judge, and a replacement (or a re-fit) that moves a pixel away from it, beyond
   ``TEMPORAL_AGREE_REL``, is refused: one stored frame whose own fit was off, or a plane
   of its points extended across an opening, no longer overwrites the walls behind it.

Frames without a pose, and frames whose pose jumps (translation or rotation since the last
fused frame beyond ``TEMPORAL_JUMP_FACTOR`` times the median step so far, per frame gap,
and beyond ``TEMPORAL_JUMP_MIN_M`` / ``TEMPORAL_JUMP_MIN_DEG``; the first step, with no
motion to judge it by, is taken), are corrected alone, kept
out of the scene, and say so (``alone``, ``reason``). Causal mode reads only earlier frames.
Numpy and OpenCV only (no Open3D).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
import numpy.typing as npt

from glassrecon_core import tolerances as tol
from glassrecon_core.camera import Intrinsics, pixel_rays
from glassrecon_core.conventions import sensor_valid
from glassrecon_core.nav.mapping import drop_depth_edges

__all__ = [
    "TEMPORAL_MODES",
    "TEMPORAL_REPORT_FILE",
    "PoseCheck",
    "StoredFrame",
    "TemporalCorrector",
    "TemporalMode",
    "TemporalResult",
    "WorldPlane",
    "fuse_into_view",
    "stored_frame",
    "temporal_report_path",
]

TemporalMode = Literal["causal", "both"]
TEMPORAL_MODES: tuple[TemporalMode, ...] = ("causal", "both")
#: The per-frame report of ``correct --temporal``.
TEMPORAL_REPORT_FILE = "temporal_report.json"

_F32 = npt.NDArray[np.float32]
_F64 = npt.NDArray[np.float64]
_B = npt.NDArray[np.bool_]


def temporal_report_path(root: str | Path, out_dir: str | Path | None = None) -> Path:
    """``temporal_report.json`` beside the uncertainty folder: ``root/temporal_report.json``
    for the default output (or any ``--out`` under the sequence: ``DIR/..``), else
    ``out_dir/temporal_report.json``."""
    from glassrecon_core.nav.uncertainty import uncertainty_dir

    return uncertainty_dir(root, out_dir).parent / TEMPORAL_REPORT_FILE


@dataclass(frozen=True)
class StoredFrame:
    """A frame in the fused store: points_w (N, 3) float64 world meters; index: its frame
    number in the walk."""

    index: int
    points_w: _F64


def stored_frame(index: int, depth_m: _F32, intrinsics: Intrinsics, T_world_camera: _F64) -> StoredFrame:  # noqa: N803
    """Every ``TEMPORAL_STRIDE_PX``-th pixel of ``depth_m`` (H, W) meters (0 = none) as world
    points, depth edges (``TEMPORAL_EDGE_REL``) and depth beyond ``TEMPORAL_MAX_DEPTH_M``
    dropped."""
    s = tol.TEMPORAL_STRIDE_PX
    d = drop_depth_edges(np.asarray(depth_m, dtype=np.float32), tol.TEMPORAL_EDGE_REL)
    h, w = d.shape
    v, u = np.mgrid[s // 2:h:s, s // 2:w:s]
    z = d[v, u].astype(np.float64)
    ok = (z > 0) & (z < tol.TEMPORAL_MAX_DEPTH_M)
    u, v, z = u[ok], v[ok], z[ok]
    x = (u - intrinsics.cx) / intrinsics.fx * z
    y = (v - intrinsics.cy) / intrinsics.fy * z
    pc = np.column_stack([x, y, z])
    t = np.asarray(T_world_camera, dtype=np.float64)
    return StoredFrame(index, pc @ t[:3, :3].T + t[:3, 3])


def fuse_into_view(stored: list[StoredFrame], intrinsics: Intrinsics, T_world_camera: _F64,  # noqa: N803
                   shape: tuple[int, int]) -> tuple[_F32, npt.NDArray[np.int32]]:
    """Reproject the stored frames into a camera (pose (4, 4), image ``shape`` (H, W)) on
    cells of ``TEMPORAL_GRID_PX`` pixels. Returns the fused depth (Hc, Wc) float32 meters
    (median over the stored frames of each one's nearest point per cell; 0 where none sees
    the cell) and the number of stored frames that agree with it (Hc, Wc) int32 (within
    ``TEMPORAL_AGREE_REL``)."""
    g = tol.TEMPORAL_GRID_PX
    h, w = shape
    hc, wc = -(-h // g), -(-w // g)
    if not stored:
        return np.zeros((hc, wc), np.float32), np.zeros((hc, wc), np.int32)
    t = np.asarray(T_world_camera, dtype=np.float64)
    r, p = t[:3, :3], t[:3, 3]
    n_src, n_cell = len(stored), hc * wc
    keys, zs = [], []
    for k, sf in enumerate(stored):
        pc = (sf.points_w - p) @ r  # world -> camera: R^T (x - p)
        z = pc[:, 2]
        ok = z > 0.05
        pc, z = pc[ok], z[ok]
        u = intrinsics.fx * pc[:, 0] / z + intrinsics.cx
        v = intrinsics.fy * pc[:, 1] / z + intrinsics.cy
        inside = (u > -0.5) & (u < w - 0.5) & (v > -0.5) & (v < h - 0.5)
        cu = ((u[inside] + 0.5) // g).astype(np.int64)
        cv_ = ((v[inside] + 0.5) // g).astype(np.int64)
        keys.append(k * n_cell + cv_ * wc + cu)
        zs.append(z[inside])
    flat = np.full(n_src * n_cell, np.inf, dtype=np.float64)
    key = np.concatenate(keys)
    if key.size:  # nearest point per (stored frame, cell): sort by key, reduce each run
        order = np.argsort(key, kind="stable")
        ks, zz = key[order], np.concatenate(zs)[order]
        start = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
        flat[ks[start]] = np.minimum.reduceat(zz, start)
    bufs = flat.reshape(n_src, n_cell)
    # median over the stored frames that see each cell (missing = inf sorts last)
    srt = np.sort(bufs, axis=0)
    cnt = np.isfinite(srt).sum(axis=0)
    lo = np.take_along_axis(srt, np.maximum(cnt - 1, 0)[None, :] // 2, axis=0)[0]
    hi = np.take_along_axis(srt, (cnt // 2)[None, :].clip(max=n_src - 1), axis=0)[0]
    fused = np.where(cnt > 0, 0.5 * (lo + hi), 0.0)
    with np.errstate(invalid="ignore"):
        agree = np.isfinite(bufs) & (np.abs(bufs - fused) <= tol.TEMPORAL_AGREE_REL * np.maximum(fused, 1e-6))
    return (fused.reshape(hc, wc).astype(np.float32),
            agree.sum(axis=0).reshape(hc, wc).astype(np.int32))


@dataclass(frozen=True)
class WorldPlane:
    """A plane found by the fusion (a pane seen through by some frame, seen on by earlier
    ones), world frame: unit normal (3,), offset (n . x + offset = 0), the frame that found
    it, the RMS of its fused points about it, meters."""

    normal: tuple[float, float, float]
    offset: float
    frame: int
    rms_m: float


@dataclass(frozen=True)
class PoseCheck:
    """Whether a frame's pose can be used: alone (True: corrected alone), reason (None,
    ``"no pose"`` or ``"pose jump ..."``)."""

    alone: bool
    reason: str | None


@dataclass(frozen=True)
class TemporalResult:
    """One frame after the temporal step: depth_m (H, W) float32 meters (0 = none);
    disagreement_m (H, W) float32 meters, |corrected - fused scene| where the scene is
    confident (0 elsewhere), on replaced pixels the disagreement that replaced them;
    consistency: share of confident cells that agreed (0..1; None when no confident cell);
    scale_vs_fused: median fused / corrected on confident cells (None when none);
    refit: re-fitted; pixels_replaced; alone, reason: see :class:`PoseCheck`;
    confident_cells: cells of the fused scene that were confident; replaced_mask (H, W)
    bool, the replaced pixels (None: none). :meth:`evidence_m` is what the store keeps."""

    depth_m: _F32
    disagreement_m: _F32
    consistency: float | None
    scale_vs_fused: float | None
    refit: bool
    pixels_replaced: int
    alone: bool
    reason: str | None
    confident_cells: int
    replaced_mask: _B | None = None

    def evidence_m(self) -> _F32:
        """The depth this frame adds to the fused store (H, W) float32 meters: its depth
        without the replaced pixels, which came from the store itself. Storing them would
        count the scene twice and let one wrong replacement (a kept plane extended past its
        pane) seed the next frame's, and so on down the walk."""
        if self.replaced_mask is None or not self.replaced_mask.any():
            return self.depth_m
        return np.where(self.replaced_mask, np.float32(0.0), self.depth_m).astype(np.float32)


def _rotation_deg(a: _F64, b: _F64) -> float:
    r = a[:3, :3].T @ b[:3, :3]
    c = (float(np.trace(r)) - 1.0) / 2.0
    return math.degrees(math.acos(min(1.0, max(-1.0, c))))


def _plane_fit(pts: _F64, thr_m: float) -> tuple[_F64, float, float, _B] | None:
    """The plane most points (N, 3) lie on, within ``thr_m``: (normal, offset, rms of its
    inliers, inlier mask (N,)), by a fixed-seed RANSAC of TEMPORAL_PLANE_DRAWS triples and an
    SVD refit on the inliers; None with fewer than 10 points, under half of them on the plane,
    or (nearly) collinear inliers."""
    n_pts = len(pts)
    if n_pts < 10:
        return None
    rng = np.random.default_rng(0)
    tri = rng.integers(0, n_pts, size=(tol.TEMPORAL_PLANE_DRAWS, 3))
    a, b, c = pts[tri[:, 0]], pts[tri[:, 1]], pts[tri[:, 2]]
    nrm = np.cross(b - a, c - a)
    ln = np.linalg.norm(nrm, axis=1)
    good = ln > 1e-9
    if not good.any():
        return None
    nrm = nrm[good] / ln[good, None]
    off = -np.einsum("ij,ij->i", nrm, a[good])
    dist = np.abs(pts @ nrm.T + off)  # (N, draws)
    best = int(np.argmax((dist <= thr_m).sum(axis=0)))
    inl = dist[:, best] <= thr_m
    if inl.sum() < max(10, n_pts // 2):
        return None
    q = pts[inl]
    cen = q.mean(axis=0)
    _, sv, vt = np.linalg.svd(q - cen, full_matrices=False)
    if sv[1] < 0.05 * sv[0]:
        return None
    n = vt[2]
    inl = np.abs((pts - cen) @ n) <= thr_m
    rms = float(np.sqrt(np.mean(((pts[inl] - cen) @ n) ** 2)))
    return n, -float(n @ cen), rms, inl


def _sensor_agreement(depth_m: _F32, raw_m: _F32) -> float:
    """Share of valid sensor pixels within TEMPORAL_AGREE_REL of depth_m (1 when none)."""
    v = sensor_valid(raw_m) & (depth_m > 0)
    n = int(v.sum())
    return float((np.abs(depth_m[v] - raw_m[v]) <= tol.TEMPORAL_AGREE_REL * raw_m[v]).sum()) / n if n else 1.0


def _own_surface(depth_m: npt.NDArray[np.floating[Any]], raw_m: npt.NDArray[np.floating[Any]],
                 scene_m: npt.NDArray[np.floating[Any]]) -> _B:
    """Where a frame reads a surface its own sensor does not see, nearer to the fused scene
    than to that sensor reading: depth_m, raw_m (sensor), scene_m (the fused scene's or its
    plane's depth), all of one shape, meters (0 = none). True where the sensor reads and
    ``depth < raw`` and ``depth - scene < raw - depth``. A prior that sees through a pane
    reads the room behind *as the see-through sensor does* (robust alignment then agrees
    with the sensor); a frame in front of its see-through sensor reads the pane itself, so
    reading behind the scene there is the scene's error as much as the frame's (one stored
    frame too near), and the frame is not overwritten. No threshold: the midpoint between
    the scene and the sensor decides."""
    d = np.asarray(depth_m, dtype=np.float64)
    raw = np.asarray(raw_m, dtype=np.float64)
    z = np.asarray(scene_m, dtype=np.float64)
    return np.asarray(sensor_valid(raw) & (d > 0) & (d < raw) & (d - z < raw - d), dtype=bool)


def _sensor_refutes(depth_m: npt.NDArray[np.floating[Any]], raw_m: npt.NDArray[np.floating[Any]],
                    scene_m: npt.NDArray[np.floating[Any]], glass: npt.NDArray[np.bool_] | None) -> _B:
    """Where the frame's own sensor refutes the scene off the glass: depth_m (the frame's
    corrected depth), raw_m (its sensor), scene_m (the fused scene's, its plane's or a
    re-fit's depth), all meters (0 = none), glass (the frame's glass mask, True = glass;
    None: the frame has no mask, nothing can be told apart: all False), all of one shape.
    True off the glass where the sensor reads and the scene is off it by more than
    ``TEMPORAL_AGREE_REL`` (the scene's own agreement) and by more than the frame's depth is.
    A sensor sees through glass only: off the glass it is the judge, and a scene that moves
    a pixel away from it (one stored frame whose own fit was off, a plane of its points
    extended across an opening) is the scene's error, not the frame's. A scene within the
    sensor's agreement, or nearer the sensor than the frame, may still replace. No new
    threshold."""
    if glass is None:
        return np.zeros(np.shape(depth_m), dtype=bool)
    d = np.asarray(depth_m, dtype=np.float64)
    raw = np.asarray(raw_m, dtype=np.float64)
    z = np.asarray(scene_m, dtype=np.float64)
    off = np.abs(z - raw)
    return np.asarray(sensor_valid(raw) & (d > 0) & (off > tol.TEMPORAL_AGREE_REL * raw)
                      & (off > np.abs(d - raw)) & ~np.asarray(glass, dtype=bool), dtype=bool)


def _plane_depth(rays: _F64, n: _F64, off: float) -> _F32:
    """z-depth (H, W) float32 meters where rays (H, W, 3) (z = 1) meet plane n . x + off = 0;
    0 where parallel, behind the camera or beyond TEMPORAL_MAX_DEPTH_M."""
    denom = rays @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        zp = np.where(np.abs(denom) > 1e-6, -off / denom, 0.0)
    return np.where((zp > 0) & (zp < tol.TEMPORAL_MAX_DEPTH_M), zp, 0.0).astype(np.float32)


@dataclass
class TemporalCorrector:
    """The fused store and the per-frame temporal step, fed frame after frame in walk
    order (:meth:`check_pose`, then :meth:`step`, then :meth:`add` of the final depth)."""

    window: int = tol.TEMPORAL_WINDOW
    stored: deque[StoredFrame] = field(default_factory=deque)
    planes: list[WorldPlane] = field(default_factory=list)
    _steps_m: list[float] = field(default_factory=list)
    _turns_deg: list[float] = field(default_factory=list)
    _last_pose: _F64 | None = None
    _last_index: int = -1
    _alone_run: int = 0
    _rays: tuple[Intrinsics, _F64] | None = None

    def check_pose(self, index: int, T_world_camera: _F64 | None) -> PoseCheck:  # noqa: N803
        """Whether frame ``index`` (pose (4, 4) or None) can be fused (see module docstring)."""
        if T_world_camera is None:
            return PoseCheck(True, "no pose")
        if self._last_pose is None or not self._steps_m:  # no motion to judge a step by yet
            return PoseCheck(False, None)
        gap = max(1, index - self._last_index)
        dt = float(np.linalg.norm(T_world_camera[:3, 3] - self._last_pose[:3, 3])) / gap
        dr = _rotation_deg(self._last_pose, T_world_camera) / gap
        med_t = float(np.median(self._steps_m)) if self._steps_m else 0.0
        med_r = float(np.median(self._turns_deg)) if self._turns_deg else 0.0
        lim_t = max(tol.TEMPORAL_JUMP_FACTOR * med_t, tol.TEMPORAL_JUMP_MIN_M)
        lim_r = max(tol.TEMPORAL_JUMP_FACTOR * med_r, tol.TEMPORAL_JUMP_MIN_DEG)
        if dt > lim_t or dr > lim_r:
            self._alone_run += 1
            if self._alone_run >= tol.TEMPORAL_JUMP_RESET:  # re-localised: start a new scene
                self.stored.clear()
                self._last_pose, self._alone_run = None, 0
                self._steps_m.clear()
                self._turns_deg.clear()
            return PoseCheck(True, f"pose jump {dt:.2f} m / {dr:.1f} deg per frame "
                                   f"(limit {lim_t:.2f} m / {lim_r:.1f} deg)")
        return PoseCheck(False, None)

    def _keep_plane(self, n_w: _F64, off_w: float, index: int, rms: float) -> None:
        """Keep a plane found in world coordinates; one of the same pane (normals within
        5 degrees, offsets within TEMPORAL_PLANE_SAME_M) is replaced when the new one fits
        better; at most TEMPORAL_MAX_PLANES (the oldest leave)."""
        new = WorldPlane((float(n_w[0]), float(n_w[1]), float(n_w[2])), float(off_w), index, rms)
        for k, p in enumerate(self.planes):
            c = float(np.dot(p.normal, n_w))
            if abs(c) > math.cos(math.radians(5.0)) and abs(p.offset - math.copysign(1.0, c) * off_w) \
                    < tol.TEMPORAL_PLANE_SAME_M:
                if rms < p.rms_m:
                    self.planes[k] = new
                return
        self.planes.append(new)
        del self.planes[:-tol.TEMPORAL_MAX_PLANES]

    def _known_plane(self, rays: _F64, z: _F64, t: _F64) -> tuple[_F64, float, float] | None:
        """A kept world plane (camera frame: normal, offset, rms) on which most of a region's
        fused points (rays (N, 3), depths (N,)) lie (within TEMPORAL_PLANE_RMS_REL): a pane
        seen well before, for a region whose own points do not make a plane (seen grazing, or
        without its frame). None when no kept plane fits."""
        best: tuple[_F64, float, float] | None = None
        best_share = 0.5
        r, p = t[:3, :3], t[:3, 3]
        for wp in self.planes:
            nw = np.asarray(wp.normal)
            n_c = r.T @ nw
            off_c = wp.offset + float(nw @ p)
            denom = rays @ n_c
            with np.errstate(divide="ignore", invalid="ignore"):
                zp = np.where(np.abs(denom) > 1e-6, -off_c / denom, 0.0)
            share = float(np.mean((zp > 0) & (np.abs(zp - z) <= tol.TEMPORAL_PLANE_RMS_REL * z)))
            if share > best_share:
                best, best_share = (n_c, off_c, wp.rms_m), share
        return best

    def add(self, index: int, depth_m: _F32, intrinsics: Intrinsics, T_world_camera: _F64) -> None:  # noqa: N803
        """Put frame ``index``'s final depth into the store (the oldest leaves after
        ``window`` frames) and record its step."""
        if self._last_pose is not None:
            gap = max(1, index - self._last_index)
            self._steps_m.append(float(np.linalg.norm(T_world_camera[:3, 3] - self._last_pose[:3, 3])) / gap)
            self._turns_deg.append(_rotation_deg(self._last_pose, T_world_camera) / gap)
        self._last_pose, self._last_index, self._alone_run = np.asarray(T_world_camera), index, 0
        self.stored.append(stored_frame(index, depth_m, intrinsics, T_world_camera))
        while len(self.stored) > self.window:
            self.stored.popleft()

    def step(
        self,
        index: int,
        depth_m: _F32,
        raw_m: _F32,
        intrinsics: Intrinsics,
        T_world_camera: _F64,  # noqa: N803
        *,
        refit: Any = None,
        extra: list[StoredFrame] | None = None,
        glass_mask: _B | None = None,
    ) -> TemporalResult:
        """The temporal step of frame ``index``: per-frame corrected ``depth_m`` (H, W)
        meters, its sensor depth ``raw_m`` (H, W) meters, intrinsics and pose. refit: called
        as ``refit(raw_restricted_m)`` -> new depth (H, W) meters when the frame must be
        re-fitted (None: never). extra: stored frames beyond the store (``both``: later
        frames' per-frame depth). glass_mask: the frame's glass mask (H, W) bool (True =
        glass; None: the frame has none): off the glass, no pixel is replaced (nor re-fitted)
        with a depth that its own sensor refutes (:func:`_sensor_refutes`)."""
        d = np.asarray(depth_m, dtype=np.float32)
        h, w = d.shape
        g = tol.TEMPORAL_GRID_PX
        sources = list(self.stored) + list(extra or [])
        fused_c, agree_c = fuse_into_view(sources, intrinsics, T_world_camera, (h, w))
        conf_c = (agree_c >= tol.TEMPORAL_MIN_SOURCES) & (fused_c > 0)
        hc, wc = fused_c.shape
        disagree = np.zeros((h, w), np.float32)
        if not conf_c.any():
            return TemporalResult(d, disagree, None, None, False, 0, False, None, 0)
        # the frame sampled at the cells' centres
        cy = np.minimum(np.arange(hc) * g + g // 2, h - 1)
        cx = np.minimum(np.arange(wc) * g + g // 2, w - 1)
        fused_full = cv2.resize(fused_c, (wc * g, hc * g), interpolation=cv2.INTER_NEAREST)[:h, :w]
        conf_full = cv2.resize(conf_c.astype(np.uint8), (wc * g, hc * g),
                               interpolation=cv2.INTER_NEAREST)[:h, :w].astype(bool)

        def check(dd: _F32) -> tuple[_F64, _B, float, float, float]:
            dc = dd[np.ix_(cy, cx)].astype(np.float64)
            ok = conf_c & (dc > 0)
            rel = np.zeros((hc, wc))
            rel[ok] = (dc[ok] - fused_c[ok]) / fused_c[ok]
            agree = ok & (np.abs(rel) <= tol.TEMPORAL_AGREE_REL)
            n = int(ok.sum())
            cons = float(agree.sum()) / n if n else 1.0
            # the fit is judged without the see-through cells (the replacement's business)
            fit_ok = ok & (rel <= tol.TEMPORAL_SEE_THROUGH_REL)
            m = int(fit_ok.sum())
            ratio = float(np.median(fused_c[fit_ok] / dc[fit_ok])) if m else 1.0
            fit_cons = float((agree & fit_ok).sum()) / m if m else 1.0
            return rel, ok, cons, ratio, fit_cons

        rel, ok, cons, ratio, fit_cons = check(d)
        did_refit = False
        if refit is not None and (1.0 - fit_cons > tol.TEMPORAL_REFIT_FRACTION
                                  or abs(ratio - 1.0) > tol.TEMPORAL_SCALE_REL):
            bad = conf_full & (np.abs(d - fused_full) > tol.TEMPORAL_AGREE_REL * fused_full)
            raw = np.where(bad, np.float32(0.0), np.asarray(raw_m, dtype=np.float32))
            if int(sensor_valid(raw).sum()) >= 100:
                d2 = np.asarray(refit(raw), dtype=np.float32)
                _, ok2, cons2, ratio2, _ = check(d2)
                # keep the re-fit only when it agrees better with the scene and no worse
                # with the sensor pixels it was fitted to
                if cons2 > cons and _sensor_agreement(d2, raw) >= _sensor_agreement(d, raw):
                    # a re-fit replaces the frame too: off the glass, where the sensor
                    # refutes the re-fit's depth, the per-frame depth stays (_sensor_refutes)
                    keep = _sensor_refutes(d, np.asarray(raw_m, dtype=np.float32), d2, glass_mask)
                    d2 = np.where(keep, d, d2).astype(np.float32)
                    d, ok, cons, ratio, did_refit = d2, ok2, cons2, ratio2, True
        # where the frame sees behind the fused scene: seeds (seen by one stored frame or
        # more, the frame farther), a plane through their fused points when planar, grown
        # over the connected cells that are behind that plane too and not confirmed by the
        # scene (walls around a pane lie on its plane: the growth stops there)
        dc = d[np.ix_(cy, cx)].astype(np.float64)
        seen = (agree_c >= 1) & (fused_c > 0) & (dc > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            rel_any = np.where(seen, (dc - fused_c) / np.maximum(fused_c, 1e-6), 0.0)
        confirmed = seen & (np.abs(rel_any) <= tol.TEMPORAL_AGREE_REL)
        unseen = fused_c <= 0
        # a frame that reads the pane in front of its see-through sensor did not see through
        # it: no seed there, whatever the scene says (see _own_surface)
        sensor_m = np.asarray(raw_m, dtype=np.float32)
        raw_c = sensor_m[np.ix_(cy, cx)]
        own_c = _own_surface(dc, raw_c, fused_c)
        # off the glass, where the frame's sensor refutes the scene's depth: no seed, no
        # growth, no replaced pixel (see _sensor_refutes)
        glass_c = None if glass_mask is None else np.asarray(glass_mask, dtype=bool)[np.ix_(cy, cx)]
        refuted_c = _sensor_refutes(dc, raw_c, fused_c, glass_c)
        behind = (seen & (rel_any > tol.TEMPORAL_SEE_THROUGH_REL) & ~own_c & ~refuted_c).astype(np.uint8)
        behind &= cv2.morphologyEx(behind, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        n_lab, lab, stats, _ = cv2.connectedComponentsWithStats(behind, connectivity=8)
        out = d.copy()
        replaced = np.zeros((h, w), bool)
        if self._rays is None or self._rays[0] != intrinsics:
            self._rays = (intrinsics, pixel_rays(intrinsics))  # (H, W, 3), z = 1
        rays = self._rays[1]
        rays_c = rays[np.ix_(cy, cx)]
        t = np.asarray(T_world_camera, dtype=np.float64)
        for k in range(1, n_lab):
            if stats[k, cv2.CC_STAT_AREA] < tol.TEMPORAL_MIN_REGION_CELLS:
                continue
            cells = lab == k
            vv, uu = np.nonzero(cells)
            z = fused_c[vv, uu].astype(np.float64)
            thr = tol.TEMPORAL_PLANE_RMS_REL * float(np.median(z))
            fit = _plane_fit(rays_c[vv, uu] * z[:, None], thr)
            known = None if fit is not None else self._known_plane(rays_c[vv, uu], z, t)
            if fit is not None or known is not None:
                n, off, rms = (fit[0], fit[1], fit[2]) if fit is not None else known  # type: ignore[misc]
                zp = _plane_depth(rays, n, off)
                zpc = zp[np.ix_(cy, cx)]
                # unseen cells join only when the frame reads far behind the plane there
                grow = (dc <= 0) | (dc > zpc * (1.0 + tol.TEMPORAL_SEE_THROUGH_REL))
                cand = (((zpc > 0) & unseen & grow)
                        | ((behind > 0) & (dc > zpc * (1.0 + tol.TEMPORAL_AGREE_REL)))) & ~confirmed \
                    & ~_sensor_refutes(dc, raw_c, zpc, glass_c) | cells
                n_c, lab_c = cv2.connectedComponents(cand.astype(np.uint8), connectivity=8)
                keep = np.unique(lab_c[cells])
                region = np.isin(lab_c, keep[keep > 0])
                if fit is not None:
                    self._keep_plane(t[:3, :3] @ n, off - float((t[:3, :3] @ n) @ t[:3, 3]), index, rms)
            else:
                zp = np.where(conf_full, fused_full, np.float32(0.0)).astype(np.float32)
                region = cells
            grown = cv2.dilate(region.astype(np.uint8), np.ones((3, 3), np.uint8))
            target = cv2.resize(grown, (wc * g, hc * g),
                                interpolation=cv2.INTER_NEAREST)[:h, :w].astype(bool)
            sel = (target & (zp > 0) & ((out <= 0) | (out > zp * np.float32(1.0 + tol.TEMPORAL_AGREE_REL)))
                   & ~_own_surface(out, sensor_m, zp) & ~_sensor_refutes(d, sensor_m, zp, glass_mask))
            disagree[sel] = np.abs(out[sel] - zp[sel])
            out[sel] = zp[sel]
            replaced |= sel
        # the scene's cell value stands for the pixels on the surface of the cell's centre
        # (the sample the check compared): a pixel across a depth edge inside the cell has
        # no counterpart at this resolution, so no evidence between frames, not a disagreement
        oc = out[np.ix_(cy, cx)]
        oc_full = cv2.resize(oc, (wc * g, hc * g), interpolation=cv2.INTER_NEAREST)[:h, :w]
        same = np.abs(out - oc_full) <= np.float32(tol.TEMPORAL_AGREE_REL) * oc_full
        rest = conf_full & ~replaced & (out > 0) & same
        disagree[rest] = np.abs(out[rest] - fused_full[rest])
        n_ok = int(ok.sum())
        return TemporalResult(out, disagree, cons if n_ok else None, ratio if n_ok else None,
                              did_refit, int(replaced.sum()), False, None, int(conf_c.sum()), replaced)
