"""Procedural synthetic RGB-D scenes with glass, in the GlassRecon layout.

Each sample is a pinhole view of a box-shaped room (floor, ceiling, walls 2.5-8 m away,
a few furniture boxes) with 1..K framed glass panes: *windows* in a wall with an outdoor
scene behind (far walls, buildings, trees at 8-30 m), and *doors* / *partitions* standing
in the room, possibly angled 0-50 degrees to the camera. Everything is vectorised numpy
ray casting (no renderer), deterministic in ``seed``.

What is simulated, per pixel:

- ``true_depth_m``: exact z-depth of the first surface hit, glass included;
  ``behind_depth_m``: what lies behind the glass (equal to true depth off glass).
- RGB: Lambertian shading (a ceiling light indoors, the sun outdoors), per-surface colours
  with procedural texture (planks, tiles, facades, foliage), glass as a tinted blend of what
  is behind plus a faint reflection gradient and highlight, image noise.
- Sensor depth (Kinect-like): on glass ``see_through`` (depth of what is behind),
  ``no_return`` (0) or ``mixed`` (smooth blobs of both); depth-dependent Gaussian noise
  (sigma ~1.5 mm at 1 m, ~1.25 cm at 4 m), quantised to ``depth_scale``; random small holes;
  dropouts at depth edges; nothing beyond :data:`SENSOR_MAX_RANGE_M`.
- Ground truth as the paper defines it: ray-plane depth of the pane on glass pixels, sensor
  depth elsewhere (0 where the sensor has no reading).
- Annotation: 4-8 integer pixels per pane on its opaque frame, on at least 3 of its sides,
  with valid sensor depth (what a human annotator clicks).
- Two relative priors built from ``true_depth_m`` the way real networks err: a monotone
  bend with distance, blurred depth edges, low-frequency multiplicative distortion, small
  noise, (with ``prior_quality`` "poor", often "typical") a pane partly seen through
  (the paper's failure case (a)), then an unknown affine map (scale log-uniform in
  [0.05, 20]). One in depth space (like DA3 / MoGe), one in disparity space (like DAV2).

Camera frame (OpenCV): x right, y down, z forward; depth is z-depth; pixel (u, v) has ray
``K^-1 [u, v, 1]^T``. Pane planes are ``n . P + offset = 0`` with ``n`` facing the camera
(so ``offset > 0``).
"""

from __future__ import annotations

import io
import math
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal, cast

import cv2
import numpy as np
import numpy.typing as npt

from .annotation import Annotation, InstanceAnnotation
from .camera import Intrinsics, pixel_rays
from .dataset import (
    PriorInfo,
    Sample,
    atomic_write,
    validate_stem,
    write_prior,
    write_prior_info,
    write_sample,
)
from .errors import DatasetError, GlassReconError

__all__ = [
    "COVERAGE_BANDS",
    "DEPTH_PRIOR_NAME",
    "DISPARITY_PRIOR_NAME",
    "SENSOR_MAX_RANGE_M",
    "TRUTH_DIR",
    "Coverage",
    "Failure",
    "Pane",
    "PaneKind",
    "PriorQuality",
    "SceneConfig",
    "SyntheticSample",
    "SyntheticTruth",
    "generate_sample",
    "kinect_sigma_m",
    "load_truth",
    "sample_seed",
    "truth_path",
    "write_synthetic_dataset",
]

Coverage = Literal["small", "medium", "large"]
Failure = Literal["see_through", "no_return", "mixed"]
PaneKind = Literal["window", "door", "partition"]
PriorQuality = Literal["good", "typical", "poor"]

#: Fraction of the image covered by glass (visible glass pixels / all pixels) per setting:
#: generated samples land inside these closed intervals (targets are drawn inside them).
COVERAGE_BANDS: dict[str, tuple[float, float]] = {
    "small": (0.02, 0.14),
    "medium": (0.15, 0.35),
    "large": (0.36, 0.70),
}
_COVERAGE_TARGETS: dict[str, tuple[float, float]] = {
    "small": (0.035, 0.11),
    "medium": (0.18, 0.31),
    "large": (0.42, 0.64),
}
#: The simulated sensor returns nothing beyond this range, meters.
SENSOR_MAX_RANGE_M = 10.0
#: Names of the two priors written by :func:`write_synthetic_dataset`.
DEPTH_PRIOR_NAME = "synthetic-depth"
DISPARITY_PRIOR_NAME = "synthetic-disparity"
#: Folder (under the dataset root) of the generator's truth archives.
TRUTH_DIR = "truth"

_FAILURES: tuple[Failure, ...] = ("see_through", "no_return", "mixed")
_KINDS: tuple[PaneKind, ...] = ("window", "door", "partition")
_MAX_ATTEMPTS = 40
_FIT_ITERS = 5
_T_EPS = 1e-7
_F64 = npt.NDArray[np.float64]
_F32 = npt.NDArray[np.float32]


# ---------------------------------------------------------------- public dataclasses


@dataclass(frozen=True)
class SceneConfig:
    """How to generate a scene.

    width, height: image size, pixels, 48..8192 (frames must stay visible).
    n_panes: exact number of panes or an inclusive (min, max) range drawn per sample.
    coverage: target fraction of the image covered by visible glass (see
    :data:`COVERAGE_BANDS`; ``None`` = drawn per sample). failure: sensor behaviour on
    glass (``None`` = drawn per pane). noise: sensor noise, holes and edge dropouts on/off.
    prior_quality: how badly the synthetic priors err. depth_scale: uint16 units per meter
    of the sensor depth PNG.
    """

    width: int = 640
    height: int = 480
    n_panes: int | tuple[int, int] = (1, 3)
    coverage: Coverage | None = None
    failure: Failure | None = None
    noise: bool = True
    prior_quality: PriorQuality = "typical"
    depth_scale: float = 4000.0

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 48 <= v <= 8192:
                raise GlassReconError(f"SceneConfig.{name} must be an integer in [48, 8192], got {v!r}")
        lo, hi = _pane_range(self.n_panes)
        if not 1 <= lo <= hi <= 8:
            raise GlassReconError(
                f"SceneConfig.n_panes must be in 1..8 (or a range within it), got {self.n_panes!r}"
            )
        if self.coverage not in (None, "small", "medium", "large"):
            raise GlassReconError(
                f"SceneConfig.coverage must be small, medium, large or None, got {self.coverage!r}"
            )
        if self.failure not in (None, *_FAILURES):
            raise GlassReconError(
                f"SceneConfig.failure must be see_through, no_return, mixed or None, got {self.failure!r}"
            )
        if self.prior_quality not in ("good", "typical", "poor"):
            raise GlassReconError(
                f"SceneConfig.prior_quality must be good, typical or poor, got {self.prior_quality!r}"
            )
        if not (isinstance(self.depth_scale, int | float) and math.isfinite(self.depth_scale)
                and self.depth_scale > 0):
            raise GlassReconError(f"SceneConfig.depth_scale must be positive, got {self.depth_scale!r}")
        if SENSOR_MAX_RANGE_M * self.depth_scale > 65535:
            raise GlassReconError(
                f"SceneConfig.depth_scale {self.depth_scale} cannot store {SENSOR_MAX_RANGE_M} m in uint16"
            )


def _pane_range(n: int | tuple[int, int]) -> tuple[int, int]:
    if isinstance(n, bool):
        raise GlassReconError(f"SceneConfig.n_panes must be an int or (min, max), got {n!r}")
    if isinstance(n, int):
        return n, n
    try:
        lo, hi = n
    except (TypeError, ValueError):
        raise GlassReconError(f"SceneConfig.n_panes must be an int or (min, max), got {n!r}") from None
    if not all(isinstance(x, int) and not isinstance(x, bool) for x in (lo, hi)):
        raise GlassReconError(f"SceneConfig.n_panes must be integers, got {n!r}")
    return int(lo), int(hi)


@dataclass(frozen=True)
class Pane:
    """One glass pane, camera frame.

    mask_id: its id in ``sample.mask``. normal: (3,) float64 unit normal facing the camera;
    offset: meters, the plane is ``normal . P + offset = 0`` (offset > 0). failure: the
    sensor's behaviour on it. corners_m: (4, 3) float64 glass corners (not the frame),
    meters, in order (-x,-y), (+x,-y), (+x,+y), (-x,+y) of the pane's own axes
    (x along the pane, y up). kind: window (in a wall), door or partition (in the room).
    """

    mask_id: int
    normal: _F64
    offset: float
    failure: Failure
    corners_m: _F64
    kind: PaneKind


@dataclass(frozen=True)
class SyntheticSample:
    """A generated sample and everything the generator knows about it.

    sample: the dataset sample (rgb (H, W, 3) uint8; depth_m (H, W) float32 sensor depth,
    meters, 0 = no reading; mask (H, W) int32 ids 1..K; intrinsics; depth_scale; annotation
    with 4-8 frame pixels per pane and its mask_id; gt_depth_m (H, W) float32 meters, 0 = no
    reading). true_depth_m: (H, W) float32 meters, exact first-surface depth, glass included.
    behind_depth_m: (H, W) float32 meters, first surface behind the glass (== true depth off
    glass). prior_depth: (H, W) float32, relative depth ``prior_scale * f(true) +
    prior_shift`` with f a distorted, bent depth. prior_disparity: (H, W) float32, relative
    disparity ``prior_disparity_scale * g(1/true) + prior_disparity_shift`` likewise.
    panes: one :class:`Pane` per mask id, in mask-id order.
    """

    sample: Sample
    true_depth_m: _F32
    behind_depth_m: _F32
    prior_depth: _F32
    prior_disparity: _F32
    prior_scale: float
    prior_shift: float
    prior_disparity_scale: float
    prior_disparity_shift: float
    panes: tuple[Pane, ...]


@dataclass(frozen=True)
class SyntheticTruth:
    """What ``truth/<stem>.npz`` holds: true_depth_m, behind_depth_m (H, W) float32 meters;
    the panes; the affine maps used for the two priors."""

    true_depth_m: _F32
    behind_depth_m: _F32
    panes: tuple[Pane, ...]
    prior_scale: float
    prior_shift: float
    prior_disparity_scale: float
    prior_disparity_shift: float


# ---------------------------------------------------------------- noise helpers


def kinect_sigma_m(depth_m: npt.ArrayLike) -> _F64:
    """Standard deviation (same shape, float64, meters) of the simulated sensor noise at
    z-depth ``depth_m``: ~1.5 mm at 1 m, growing with z^2 to ~1.25 cm at 4 m."""
    z = np.asarray(depth_m, dtype=np.float64)
    return 0.00077 + 0.00073 * z * z


def sample_seed(seed: int, index: int) -> int:
    """The seed of sample ``index`` of a dataset generated with ``seed`` (deterministic)."""
    ss = np.random.SeedSequence([int(seed) & 0xFFFFFFFF, int(seed) >> 32 & 0xFFFFFFFF, int(index)])
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def _smooth_field(rng: np.random.Generator, shape: tuple[int, int], cells: int) -> _F32:
    """Low-frequency random field (H, W) float32, normalised to max |value| = 1."""
    h, w = shape
    gy = max(2, int(round(cells * h / max(h, w))) + 1)
    gx = max(2, int(round(cells * w / max(h, w))) + 1)
    g = rng.standard_normal((gy, gx)).astype(np.float32)
    f = cv2.resize(g, (w, h), interpolation=cv2.INTER_CUBIC)
    m = float(np.abs(f).max())
    return (f / m if m > 0 else f).astype(np.float32)


@dataclass(frozen=True)
class _WorldNoise:
    """Sum of a few random sinusoids of a 3-D point: smooth procedural texture."""

    freqs: _F64  # (K, 3) rad/m
    phases: _F64  # (K,)
    amps: _F64  # (K,)

    @staticmethod
    def make(rng: np.random.Generator, lo: float, hi: float, k: int = 4) -> _WorldNoise:
        dirs = rng.standard_normal((k, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        mags = np.exp(rng.uniform(math.log(lo), math.log(hi), k))
        amps = 1.0 / np.sqrt(mags)
        amps /= amps.sum()
        return _WorldNoise(dirs * mags[:, None], rng.uniform(0, 2 * math.pi, k), amps)

    def __call__(self, p: npt.NDArray[Any]) -> npt.NDArray[Any]:
        dt = p.dtype
        return np.sin(p @ self.freqs.T.astype(dt) + self.phases.astype(dt)) @ self.amps.astype(dt)


def _hash01(i: npt.NDArray[Any]) -> npt.NDArray[Any]:
    x = np.sin(i * 12.9898 + 78.233) * 43758.5453
    return x - np.floor(x)


# ---------------------------------------------------------------- scene description


@dataclass(frozen=True)
class _Material:
    base: _F64  # (3,) RGB albedo in [0, 1]
    tex: str  # plain, planks, tiles, facade, foliage, ground, sky, wood
    noise: _WorldNoise
    scale: float = 0.2  # texture period, meters
    outdoor: bool = False


@dataclass(frozen=True)
class _Box:
    center: _F64
    half: _F64
    yaw: float
    mats: tuple[int, ...]  # 6 material ids: -x, +x, -y, +y, -z, +z faces
    inside: bool = False  # the ray starts inside (room, outdoor shell)

    @property
    def rot(self) -> _F64:  # world -> local
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


@dataclass(frozen=True)
class _Sphere:
    center: _F64
    radius: float
    mat: int


@dataclass(frozen=True)
class _PaneGeom:
    kind: PaneKind
    center: _F64  # world
    ex: _F64  # along the pane (horizontal), unit
    ey: _F64  # up, unit
    a: float  # glass half width, m
    b: float  # glass half height, m
    fw: float  # frame width, m
    frame_mat: int
    failure: Failure
    wall_face: int = -1  # room face index for windows, else -1
    tint: _F64 = field(default_factory=lambda: np.array([0.55, 0.68, 0.70]))
    alpha: float = 0.2

    @property
    def normal(self) -> _F64:
        n = np.cross(self.ex, self.ey)
        return cast(_F64, n / np.linalg.norm(n))


@dataclass(frozen=True)
class _Scene:
    intr: Intrinsics
    cam_pos: _F64  # world
    r_wc: _F64  # camera -> world rotation
    room: _Box
    furniture: tuple[_Box, ...]
    outdoor: tuple[_Box | _Sphere, ...]  # the shell first
    panes: tuple[_PaneGeom, ...]
    materials: tuple[_Material, ...]
    light: _F64  # indoor point light, world
    sun: _F64  # unit direction towards the sun
    room_dims: tuple[float, float, float, float, float]  # x0, x1, height, z_back, z_front

    @property
    def supports(self) -> tuple[_Box, ...]:
        """Half walls under raised partitions (derived from the panes)."""
        out = []
        for p in self.panes:
            bottom = float(p.center[1] - p.b - p.fw)
            if p.kind == "partition" and bottom > 0.05:
                c = np.array([p.center[0], bottom / 2, p.center[2]])
                yaw = math.atan2(-float(p.ex[2]), float(p.ex[0]))
                out.append(_Box(c, np.array([p.a + p.fw, bottom / 2, 0.05]), yaw,
                                (self.room.mats[0],) * 6))
        return tuple(out)

    @property
    def objects(self) -> list[_Box | _Sphere | _PaneGeom]:
        return [self.room, *self.furniture, *self.supports, *self.outdoor, *self.panes]

    @property
    def first_pane(self) -> int:
        return 1 + len(self.furniture) + len(self.supports) + len(self.outdoor)


# ---------------------------------------------------------------- ray casting


def _slabs(o: _F64, d: _F64, half: _F64) -> tuple[_F64, _F64]:
    dd = np.where(np.abs(d) < 1e-12, np.copysign(1e-12, d), d)
    inv = 1.0 / dd
    t1 = (-half - o) * inv
    t2 = (half - o) * inv
    return np.minimum(t1, t2).max(axis=1), np.maximum(t1, t2).min(axis=1)


def _hit_box(box: _Box, o: _F64, d: _F64) -> _F64:
    rot = box.rot
    ol = (o - box.center) @ rot.T
    dl = d @ rot.T
    tn, tf = _slabs(np.broadcast_to(ol, dl.shape), dl, box.half)
    if box.inside:
        return np.where(tf > _T_EPS, tf, np.inf)
    return np.where((tn <= tf) & (tn > _T_EPS), tn, np.inf)


def _box_face(box: _Box, p: npt.NDArray[Any]) -> tuple[npt.NDArray[np.int64], npt.NDArray[Any],
                                                         npt.NDArray[Any]]:
    """Face index 0..5 (-x,+x,-y,+y,-z,+z), world normal (outward) and local point, in the
    dtype of p (N, 3)."""
    dt = p.dtype
    rot = box.rot.astype(dt)
    pl = p - box.center.astype(dt)
    if box.yaw != 0.0:
        pl = pl @ rot.T
    axis = np.argmax(np.abs(pl) / box.half.astype(dt), axis=1)
    comp = np.take_along_axis(pl, axis[:, None], axis=1)[:, 0]
    pos = comp > 0
    face = axis * 2 + pos
    nrm = rot[axis] * np.where(pos, 1.0, -1.0).astype(dt)[:, None]
    return face.astype(np.int64), nrm, pl


def _hit_sphere(s: _Sphere, o: _F64, d: _F64) -> _F64:
    oc = np.broadcast_to(o - s.center, d.shape)
    a = np.einsum("ij,ij->i", d, d)
    b = np.einsum("ij,ij->i", d, oc)
    c = np.einsum("ij,ij->i", oc, oc) - s.radius**2
    disc = b * b - a * c
    sq = np.sqrt(np.maximum(disc, 0.0))
    t0 = (-b - sq) / a
    t1 = (-b + sq) / a
    t = np.where(t0 > _T_EPS, t0, t1)
    return np.where((disc >= 0) & (t > _T_EPS), t, np.inf)


def _pane_local(p: _PaneGeom, o: _F64, d: _F64) -> tuple[_F64, _F64, _F64]:
    """t to the pane's plane (inf if parallel/behind) and local (x, y) of the hit."""
    n = p.normal
    den = d @ n
    ok = np.abs(den) > 1e-12
    t = np.where(ok, ((p.center - o) @ n) / np.where(ok, den, 1.0), np.inf)
    t = np.where(t > _T_EPS, t, np.inf)
    hit = o + np.where(np.isfinite(t), t, 0.0)[:, None] * d - p.center
    return t, hit @ p.ex, hit @ p.ey


def _hit_pane(p: _PaneGeom, o: _F64, d: _F64) -> _F64:
    t, x, y = _pane_local(p, o, d)
    inside = (np.abs(x) <= p.a + p.fw) & (np.abs(y) <= p.b + p.fw)
    return np.where(inside, t, np.inf)


def _hit_room(scene: _Scene, o: _F64, d: _F64) -> _F64:
    """Exit distance (N,) of rays from inside the (axis-aligned) room; inf through a window."""
    room = scene.room
    lo = room.center - room.half
    hi = room.center + room.half
    dd = np.where(np.abs(d) < 1e-12, 1e-12, d)
    bound = np.where(dd > 0, hi, lo)
    ta = (bound - o) / dd
    axis = np.argmin(ta, axis=1)
    t = np.take_along_axis(ta, axis[:, None], axis=1)[:, 0]
    t = np.where(t > _T_EPS, t, np.inf)
    windows = [p for p in scene.panes if p.wall_face >= 0]
    if windows:
        face = axis * 2 + (np.take_along_axis(dd, axis[:, None], axis=1)[:, 0] > 0)
        for w in windows:
            sel = np.flatnonzero((face == w.wall_face) & np.isfinite(t))
            if sel.size == 0:
                continue
            rel = (o[sel] if o.ndim == 2 else o) + t[sel, None] * d[sel] - w.center
            hole = (np.abs(rel @ w.ex) <= w.a + w.fw) & (np.abs(rel @ w.ey) <= w.b + w.fw)
            t[sel[hole]] = np.inf
    return t


def _bound(obj: _Box | _Sphere | _PaneGeom) -> tuple[_F64, float]:
    """Bounding sphere (centre, radius) of an object."""
    if isinstance(obj, _Sphere):
        return obj.center, obj.radius
    if isinstance(obj, _PaneGeom):
        return obj.center, math.hypot(obj.a + obj.fw, obj.b + obj.fw) * 1.001
    return obj.center, float(np.linalg.norm(obj.half)) * 1.001


def _candidates(o: _F64, d: _F64, dd: _F64, obj: _Box | _Sphere | _PaneGeom,
                ) -> npt.NDArray[np.intp]:
    """Indices of the rays that may hit ``obj`` (they meet its bounding sphere)."""
    c, r = _bound(obj)
    v = c - o
    if v.ndim == 1:
        dv = d @ v
        vv = float(v @ v)
        if vv <= r * r:
            return np.arange(d.shape[0])
        ok = (dv > 0) & (dv * dv >= dd * (vv - r * r))
    else:
        dv = np.einsum("ij,ij->i", d, v)
        vv2 = np.einsum("ij,ij->i", v, v)
        ok = (vv2 <= r * r) | ((dv > 0) & (dv * dv >= dd * (vv2 - r * r)))
    return np.flatnonzero(ok)


def _cast_block(
    scene: _Scene, o: _F64, d: _F64, *, skip: Sequence[int] = ()
) -> tuple[_F64, npt.NDArray[np.int64]]:
    """First hit distance t (N,) (z-depth when d has camera z = 1) and object index (N,).

    o: (3,) or (N, 3) ray origins; d: (N, 3) directions. Outdoor objects are only tested
    on rays that leave the room (through a window hole, or that start outside)."""
    n = d.shape[0]
    best = np.full(n, np.inf)
    idx = np.full(n, -1, dtype=np.int64)
    dd = np.einsum("ij,ij->i", d, d)
    objects = scene.objects
    n_in = 1 + len(scene.furniture) + len(scene.supports)
    n_out = len(scene.outdoor)
    if 0 not in skip:
        best = _hit_room(scene, o, d)
        idx = np.where(np.isfinite(best), 0, -1).astype(np.int64)
    out_rays = np.flatnonzero(~np.isfinite(best))
    for i, obj in enumerate(objects):
        if i == 0 or i in skip:
            continue
        outdoor = n_in <= i < n_in + n_out
        if outdoor:
            if out_rays.size == 0:
                continue
            if i == n_in:  # the shell: no culling, every leaving ray hits it
                sel = out_rays
            else:
                oo = o[out_rays] if o.ndim == 2 else o
                sel = out_rays[_candidates(oo, d[out_rays], dd[out_rays], obj)]
        else:
            sel = _candidates(o, d, dd, obj)
        if sel.size == 0:
            continue
        os_ = o[sel] if o.ndim == 2 else o
        ds = d[sel]
        if isinstance(obj, _PaneGeom):
            t = _hit_pane(obj, os_, ds) - 1e-9  # a pane wins a tie with what it is mounted on
        elif isinstance(obj, _Sphere):
            t = _hit_sphere(obj, os_, ds)
        else:
            t = _hit_box(obj, os_, ds)
        better = t < best[sel]
        best[sel[better]] = t[better]
        idx[sel[better]] = i
    return best, idx


#: Rays are processed in blocks of this many, so the working set stays in cache.
_BLOCK = 1 << 16


def _cast(
    scene: _Scene, o: _F64, d: _F64, *, skip: Sequence[int] = ()
) -> tuple[_F64, npt.NDArray[np.int64]]:
    """:func:`_cast_block` over blocks of rays (same result, less memory traffic)."""
    n = d.shape[0]
    if n <= _BLOCK:
        return _cast_block(scene, o, d, skip=skip)
    t = np.empty(n)
    idx = np.empty(n, dtype=np.int64)
    for a in range(0, n, _BLOCK):
        b = min(n, a + _BLOCK)
        t[a:b], idx[a:b] = _cast_block(scene, o[a:b] if o.ndim == 2 else o, d[a:b], skip=skip)
    return t, idx


def _shade(scene: _Scene, o: _F64, d: _F64, t: _F64, idx: npt.NDArray[np.int64],
           depth: int = 0, behind_hits: tuple[_F64, npt.NDArray[np.int64]] | None = None,
           ) -> npt.NDArray[np.float32]:
    """:func:`_shade_block` over blocks of rays."""
    n = d.shape[0]
    if n <= _BLOCK:
        return _shade_block(scene, o, d, t, idx, depth, behind_hits)
    out = np.empty((n, 3), dtype=np.float32)
    for a in range(0, n, _BLOCK):
        b = min(n, a + _BLOCK)
        bh = None if behind_hits is None else (behind_hits[0][a:b], behind_hits[1][a:b])
        out[a:b] = _shade_block(scene, o[a:b] if o.ndim == 2 else o, d[a:b], t[a:b], idx[a:b],
                                depth, bh)
    return out


# ---------------------------------------------------------------- shading


def _texture(mat: _Material, p: npt.NDArray[Any], local: npt.NDArray[Any] | None,
             face_axis: npt.NDArray[np.int64] | None) -> npt.NDArray[Any]:
    """Albedo (N, 3) of material ``mat`` at world points p (N, 3) (float32 in, float32 out)."""
    base = mat.base[None, :].astype(p.dtype)
    nse = mat.noise(p)
    if mat.tex == "planks" or mat.tex == "wood":
        q = p if local is None else local
        along = q[:, 0] if mat.tex == "planks" else q[:, 1] + q[:, 0]
        idx = np.floor(along / mat.scale)
        frac = along / mat.scale - idx
        var = 0.85 + 0.3 * _hash01(idx)
        grain = 1.0 + 0.05 * np.sin(q[:, 2] * 37.0 + idx * 3.1) + 0.04 * nse
        groove = np.where((frac < 0.04) | (frac > 0.96), 0.65, 1.0)
        return np.clip(base * (var * grain * groove)[:, None], 0, 1)
    if mat.tex == "tiles":
        q = p if local is None else local
        gx = q[:, 0] / mat.scale
        gz = q[:, 2] / mat.scale
        tile = _hash01(np.floor(gx) * 7.0 + np.floor(gz) * 13.0)
        grout = ((gx - np.floor(gx)) < 0.05) | ((gz - np.floor(gz)) < 0.05)
        f = (0.92 + 0.12 * tile) * (1.0 + 0.03 * nse)
        return np.clip(base * np.where(grout, 0.7, f)[:, None], 0, 1)
    if mat.tex == "facade":
        q = p if local is None else local
        ax = np.zeros(len(p), dtype=np.int64) if face_axis is None else face_axis
        u = np.where(ax == 0, q[:, 2], q[:, 0])
        v = q[:, 1]
        cu = u / mat.scale - np.floor(u / mat.scale)
        cv_ = v / (mat.scale * 1.1) - np.floor(v / (mat.scale * 1.1))
        win = (cu > 0.22) & (cu < 0.78) & (cv_ > 0.25) & (cv_ < 0.8) & (ax != 1)
        col = base * (1.0 + 0.06 * nse)[:, None]
        glass = np.array([0.25, 0.32, 0.40], dtype=p.dtype)[None, :] * (1.0 + 0.2 * nse)[:, None]
        return np.clip(np.where(win[:, None], glass, col), 0, 1)
    if mat.tex == "foliage":
        hf = 0.5 + 0.5 * np.sin(p @ np.array([23.0, 31.0, 17.0], dtype=p.dtype)) * np.sin(
            p @ np.array([-19.0, 27.0, 29.0], dtype=p.dtype))
        return np.clip(base * (0.65 + 0.45 * hf + 0.15 * nse)[:, None], 0, 1)
    if mat.tex == "ground":
        return np.clip(base * (0.9 + 0.15 * nse)[:, None], 0, 1)
    return np.clip(base * (1.0 + 0.04 * nse)[:, None], 0, 1)


def _shade_block(scene: _Scene, o: _F64, d: _F64, t: _F64, idx: npt.NDArray[np.int64],
                 depth: int = 0, behind_hits: tuple[_F64, npt.NDArray[np.int64]] | None = None,
                 ) -> npt.NDArray[np.float32]:
    """Linear RGB (N, 3) in [0, 1] of the hits (t, idx) of rays (o, d); glass recursively
    blends what lies behind it (up to two panes deep). behind_hits: the first hits (t from
    o, object index) behind the glass when already known (rays from one origin)."""
    n = d.shape[0]
    f32 = np.float32
    out = np.zeros((n, 3), dtype=f32)
    objects = scene.objects
    d32 = d.astype(f32)
    dn = d32 / np.linalg.norm(d32, axis=1, keepdims=True)
    counts = np.bincount(idx + 1, minlength=len(objects) + 1)
    for i in np.flatnonzero(counts) - 1:
        sel = np.flatnonzero(idx == i)
        if i < 0:
            out[sel] = 0.5
            continue
        obj = objects[int(i)]
        p64 = (o[sel] if o.ndim == 2 else o) + t[sel, None] * d[sel]
        p = p64.astype(f32)
        ds = dn[sel]
        if isinstance(obj, _PaneGeom):
            rel = p64 - obj.center
            x, y = rel @ obj.ex, rel @ obj.ey
            glass = (np.abs(x) < obj.a) & (np.abs(y) < obj.b)
            col = np.empty((len(sel), 3), dtype=f32)
            fsel = ~glass
            if fsel.any():
                mat = scene.materials[obj.frame_mat]
                alb = _texture(mat, p[fsel], None, None)
                nrm = np.broadcast_to(obj.normal.astype(f32), (int(fsel.sum()), 3))
                col[fsel] = alb * _light(scene, p[fsel], nrm, ds[fsel], mat.outdoor)[:, None]
            if glass.any():
                gsel = sel[glass]
                if behind_hits is not None:
                    behind = _shade(scene, o, d[gsel], behind_hits[0][gsel], behind_hits[1][gsel],
                                    depth + 1)
                elif depth < 2:
                    tb, ib = _cast(scene, p64[glass], d[gsel], skip=[int(i)])
                    behind = _shade(scene, p64[glass], d[gsel], tb, ib, depth + 1)
                else:
                    behind = np.broadcast_to(np.array([0.5, 0.55, 0.6], dtype=f32), (len(gsel), 3))
                xs = (x[glass] / max(obj.a, 1e-6)).astype(f32)
                ys = (y[glass] / max(obj.b, 1e-6)).astype(f32)
                refl = 0.05 + 0.06 * (0.5 + 0.25 * (xs + ys))
                band = np.exp(-(((xs * 0.8 - ys * 0.6) - 0.35) / 0.12) ** 2) * 0.12
                a = obj.alpha
                col[glass] = (
                    (1 - a) * 0.9 * behind + a * obj.tint[None, :].astype(f32) + (refl + band)[:, None]
                )
            out[sel] = col
            continue
        if isinstance(obj, _Sphere):
            nrm = (p - obj.center.astype(f32)) / f32(obj.radius)
            mat = scene.materials[obj.mat]
            alb = _texture(mat, p, None, None)
            out[sel] = alb * _light(scene, p, nrm, ds, mat.outdoor)[:, None]
            continue
        face, nrm, local = _box_face(obj, p)
        for f in np.flatnonzero(np.bincount(face, minlength=6)):
            fs = face == f
            mat = scene.materials[obj.mats[int(f)]]
            if mat.tex == "sky":
                up = np.clip(ds[fs, 1], 0, 1)
                col = ((1 - up)[:, None] * np.array([0.85, 0.9, 0.95], dtype=f32)
                       + up[:, None] * mat.base.astype(f32))
                out[sel[fs]] = col
                continue
            alb = _texture(mat, p[fs], local[fs], face[fs] // 2)
            out[sel[fs]] = alb * _light(scene, p[fs], nrm[fs], ds[fs], mat.outdoor)[:, None]
    return np.clip(out, 0.0, 1.0)


def _light(scene: _Scene, p: npt.NDArray[Any], nrm: npt.NDArray[Any], dn: npt.NDArray[Any],
           outdoor: bool) -> npt.NDArray[Any]:
    """Lambertian shading factor (N,) with the normal flipped to face the viewer."""
    dt = p.dtype
    nn = np.where((np.einsum("ij,ij->i", nrm, dn) > 0)[:, None], -nrm, nrm)
    if outdoor:
        lam = np.clip(nn @ scene.sun.astype(dt), 0, 1)
        return 0.55 + 0.55 * lam
    to_l = scene.light.astype(dt) - p
    dist = np.linalg.norm(to_l, axis=1)
    lam = np.clip(np.einsum("ij,ij->i", nn, to_l) / np.maximum(dist, 1e-6), 0, 1)
    return 0.38 + 0.85 * lam / (1.0 + (dist / 5.0) ** 2)


# ---------------------------------------------------------------- scene sampling


def _rot_x(a: float) -> _F64:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def _rot_y(a: float) -> _F64:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def _rot_z(a: float) -> _F64:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


_WALL_COLOURS = np.array([
    [0.86, 0.84, 0.78], [0.80, 0.83, 0.86], [0.88, 0.80, 0.70], [0.74, 0.80, 0.72],
    [0.90, 0.88, 0.86], [0.70, 0.72, 0.78], [0.84, 0.74, 0.70],
])
_FURNITURE_COLOURS = np.array([
    [0.55, 0.38, 0.22], [0.30, 0.30, 0.32], [0.75, 0.72, 0.66], [0.20, 0.32, 0.50],
    [0.62, 0.20, 0.18], [0.40, 0.50, 0.35], [0.85, 0.85, 0.82], [0.45, 0.30, 0.45],
])
_FRAME_COLOURS = np.array([
    [0.15, 0.15, 0.16], [0.92, 0.92, 0.90], [0.45, 0.30, 0.18], [0.55, 0.57, 0.60],
])


class _Mats:
    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.items: list[_Material] = []

    def add(self, base: npt.ArrayLike, tex: str = "plain", scale: float = 0.2,
            outdoor: bool = False, jitter: float = 0.05) -> int:
        b = np.clip(np.asarray(base, dtype=np.float64) * self.rng.uniform(1 - jitter, 1 + jitter, 3), 0, 1)
        self.items.append(_Material(b, tex, _WorldNoise.make(self.rng, 1.5, 25.0), scale, outdoor))
        return len(self.items) - 1


def _choice(rng: np.random.Generator, items: npt.NDArray[Any]) -> Any:
    return items[int(rng.integers(len(items)))]


def _sample_scene(rng: np.random.Generator, config: SceneConfig, coverage: Coverage,
                  target: float) -> _Scene:
    w, h = config.width, config.height
    f = rng.uniform(0.8, 1.1) * w
    intr = Intrinsics(
        fx=f, fy=f * rng.uniform(0.997, 1.003),
        cx=(w - 1) / 2 + rng.uniform(-0.01, 0.01) * w,
        cy=(h - 1) / 2 + rng.uniform(-0.01, 0.01) * h,
        width=w, height=h,
    )
    mats = _Mats(rng)
    # room (world: x right, y up, z forward; camera at x = 0, z = 0)
    if coverage == "large":
        depth = rng.uniform(2.5, 5.0)
    elif coverage == "medium":
        depth = rng.uniform(2.5, 6.5)
    else:
        depth = rng.uniform(2.5, 8.0)
    width_room = rng.uniform(max(3.0, 0.9 * depth), max(4.0, 1.6 * depth))
    x0 = -width_room * rng.uniform(0.3, 0.7)
    x1 = x0 + width_room
    ceil = rng.uniform(2.5, 3.2)
    z_back = -rng.uniform(0.6, 2.0)
    cam_h = rng.uniform(1.2, 1.6)
    cam = np.array([rng.uniform(-0.2, 0.2) * min(-x0, x1), cam_h, 0.0])
    yaw = math.radians(rng.uniform(-10, 10))
    pitch = math.radians(rng.uniform(-7, 4))
    roll = math.radians(rng.uniform(-3, 3))
    flip = np.diag([1.0, -1.0, 1.0])  # camera (y down) -> world (y up)
    r_wc = _rot_y(yaw) @ _rot_x(-pitch) @ flip @ _rot_z(roll)

    wall = _choice(rng, _WALL_COLOURS)
    m_wall = mats.add(wall)
    m_front = mats.add(_choice(rng, _WALL_COLOURS) if rng.random() < 0.4 else wall)
    floor_tex = "planks" if rng.random() < 0.6 else "tiles"
    m_floor = mats.add(
        [0.55, 0.40, 0.26] if floor_tex == "planks" else _choice(rng, _WALL_COLOURS) * 0.8,
        tex=floor_tex, scale=rng.uniform(0.12, 0.25) if floor_tex == "planks" else rng.uniform(0.3, 0.6),
        jitter=0.2,
    )
    m_ceil = mats.add([0.93, 0.93, 0.92], jitter=0.02)
    room = _Box(
        center=np.array([(x0 + x1) / 2, ceil / 2, (z_back + depth) / 2]),
        half=np.array([(x1 - x0) / 2, ceil / 2, (depth - z_back) / 2]),
        yaw=0.0,
        mats=(m_wall, m_wall, m_floor, m_ceil, m_wall, m_front),
        inside=True,
    )
    # furniture against the walls
    furniture: list[_Box] = []
    for _ in range(int(rng.integers(1, 5))):
        fw_ = rng.uniform(0.4, 1.8)
        fd = rng.uniform(0.35, 0.8)
        fh = rng.uniform(0.4, 1.1) if rng.random() < 0.7 else rng.uniform(1.4, 2.0)
        m = mats.add(_choice(rng, _FURNITURE_COLOURS), tex="wood" if rng.random() < 0.4 else "plain",
                     scale=rng.uniform(0.05, 0.2), jitter=0.1)
        where = rng.integers(3)
        if where == 0:  # front wall
            cx = rng.uniform(x0 + fw_ / 2, x1 - fw_ / 2)
            c = np.array([cx, fh / 2, depth - fd / 2 - 0.01])
            half = np.array([fw_ / 2, fh / 2, fd / 2])
        else:  # a side wall
            zc = rng.uniform(1.2, max(1.3, depth - fw_ / 2))
            xc = x0 + fd / 2 + 0.01 if where == 1 else x1 - fd / 2 - 0.01
            c = np.array([xc, fh / 2, zc])
            half = np.array([fd / 2, fh / 2, fw_ / 2])
        furniture.append(_Box(c, half, 0.0, (m,) * 6))
    # outdoor: a shell (facades, ground, sky), buildings, trees
    ground = -rng.uniform(0.0, 4.0)
    far = depth + rng.uniform(6.0, 24.0)
    m_facade = mats.add(_choice(rng, _WALL_COLOURS) * 0.85, tex="facade", scale=rng.uniform(2.0, 3.5),
                        outdoor=True, jitter=0.1)
    m_ground = mats.add([0.35, 0.45, 0.25] if rng.random() < 0.5 else [0.42, 0.42, 0.43],
                        tex="ground", outdoor=True, jitter=0.1)
    m_sky = mats.add([0.45, 0.62, 0.90], tex="sky", outdoor=True, jitter=0.05)
    shell = _Box(
        center=np.array([0.0, (ground + 40.0) / 2, (far - 30.0) / 2]),
        half=np.array([30.0, (40.0 - ground) / 2, (far + 30.0) / 2]),
        yaw=0.0, mats=(m_facade, m_facade, m_ground, m_sky, m_facade, m_facade), inside=True,
    )
    outdoor: list[_Box | _Sphere] = [shell]
    for _ in range(int(rng.integers(0, 4))):
        bw, bd, bh = rng.uniform(4, 12), rng.uniform(4, 10), rng.uniform(4, 25)
        bz = depth + rng.uniform(3.0, 18.0) + bd / 2
        bx = rng.uniform(-15, 15)
        m = mats.add(_choice(rng, _WALL_COLOURS) * rng.uniform(0.6, 0.95), tex="facade",
                     scale=rng.uniform(2.0, 3.5), outdoor=True)
        outdoor.append(_Box(np.array([bx, ground + bh / 2, bz]), np.array([bw / 2, bh / 2, bd / 2]),
                            math.radians(rng.uniform(-25, 25)), (m,) * 6))
    m_trunk = mats.add([0.35, 0.25, 0.15], outdoor=True)
    for _ in range(int(rng.integers(0, 4))):
        tz = depth + rng.uniform(1.5, 9.0)
        tx = rng.uniform(-6, 6)
        th = rng.uniform(2.0, 5.0) - ground
        r = rng.uniform(1.2, 3.0)
        m = mats.add([0.22, 0.45, 0.18], tex="foliage", outdoor=True, jitter=0.2)
        outdoor.append(_Box(np.array([tx, ground + th / 2, tz]), np.array([0.15, th / 2, 0.15]), 0.0,
                            (m_trunk,) * 6))
        outdoor.append(_Sphere(np.array([tx, ground + th + r * 0.6, tz]), r, m))

    light = np.array([(x0 + x1) / 2 + rng.uniform(-0.5, 0.5), ceil - rng.uniform(0.4, 0.8),
                      depth * rng.uniform(0.3, 0.7)])
    sun = np.array([rng.uniform(-0.6, 0.6), rng.uniform(0.4, 1.0), -rng.uniform(0.2, 0.8)])
    sun /= np.linalg.norm(sun)

    base = _Scene(intr, cam, r_wc, room, tuple(furniture), tuple(outdoor), (), tuple(mats.items),
                  light, sun, (x0, x1, ceil, z_back, depth))
    panes = _sample_panes(rng, config, base, mats, target)
    return replace(base, panes=tuple(panes), materials=tuple(mats.items))


def _pixel_ray_world(scene: _Scene, u: float, v: float) -> _F64:
    r = pixel_rays(scene.intr, [u], [v])[0]
    return cast(_F64, scene.r_wc @ r)


def _sample_panes(rng: np.random.Generator, config: SceneConfig, scene: _Scene, mats: _Mats,
                  target: float) -> list[_PaneGeom]:
    lo, hi = _pane_range(config.n_panes)
    n = int(rng.integers(lo, hi + 1))
    w, h = config.width, config.height
    f = scene.intr.fx
    x0, x1, ceil, _z_back, depth = scene.room_dims
    shares = rng.dirichlet(np.full(n, 3.0))
    slots = np.concatenate([[0.0], np.cumsum(rng.dirichlet(np.full(n, 4.0)))])
    m_frame = mats.add(_choice(rng, _FRAME_COLOURS), jitter=0.05)
    tint = np.array([0.50, 0.66, 0.68]) * rng.uniform(0.85, 1.1, 3)
    panes: list[_PaneGeom] = []
    for k in range(n):
        failure: Failure = config.failure or _FAILURES[int(rng.integers(3))]
        u_c = w * (0.06 + 0.88 * (slots[k] + (slots[k + 1] - slots[k]) * rng.uniform(0.35, 0.65)))
        area_px = target * shares[k] * w * h
        kind: PaneKind = _KINDS[int(rng.choice(3, p=[0.5, 0.25, 0.25]))]
        alpha = float(rng.uniform(0.12, 0.3))
        if kind == "window":
            v_c = h * rng.uniform(0.35, 0.55)
            d = _pixel_ray_world(scene, u_c, v_c)
            c0 = scene.cam_pos
            # which wall: front (+z) unless the ray leaves through a side wall first
            tz = (depth - c0[2]) / d[2] if d[2] > 1e-6 else np.inf
            tx = ((x1 - c0[0]) / d[0]) if d[0] > 1e-6 else ((x0 - c0[0]) / d[0] if d[0] < -1e-6 else np.inf)
            if tz <= tx:
                face, t = 5, tz
                ex, ey = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
                nrm_in = np.array([0, 0, -1.0])
            else:
                face, t = (1, tx) if d[0] > 0 else (0, tx)
                sgn = 1.0 if d[0] > 0 else -1.0
                ex, ey = np.array([0, 0, sgn]), np.array([0, 1.0, 0])
                nrm_in = np.array([-sgn, 0, 0])
            if float(np.cross(ex, ey) @ nrm_in) < 0:
                ex = -ex
            z_cam = t  # camera-frame depth of the hit
            area_m = area_px * (z_cam / f) ** 2 / max(0.3, abs(float(d @ nrm_in)) / np.linalg.norm(d))
            aspect = rng.uniform(0.6, 1.6)
            gw = math.sqrt(area_m / aspect)
            c = c0 + t * d
            fw = max(rng.uniform(0.04, 0.12), 1.6 * z_cam / f)
            sill = rng.uniform(0.3, 1.0)
            geom = _PaneGeom("window", c, ex, ey, gw / 2, gw * aspect / 2, fw, m_frame, failure,
                             wall_face=face, tint=tint, alpha=alpha)
            geom = _fit_window(geom, scene, sill)
        else:
            if kind == "door":
                bottom = 0.0
                gh = rng.uniform(1.9, 2.2)
            else:
                bottom = 0.0 if rng.random() < 0.6 else rng.uniform(0.7, 1.0)
                gh = rng.uniform(1.0, min(2.4, ceil - bottom - 0.3))
            fw = rng.uniform(0.04, 0.12)
            zmax = max(1.2, depth - 0.7)
            theta = math.radians(rng.uniform(0, 50)) * (1 if rng.random() < 0.5 else -1)
            # closest depth at which the top of the frame is still in view (3 sides visible)
            top = bottom + gh + fw
            z_vis = f * max(top - scene.cam_pos[1], 0.0) / (h * 0.42) + 0.3
            z_vis_b = f * max(scene.cam_pos[1] - bottom, 0.0) / (h * 0.42) + 0.3
            zmin = min(max(1.2, min(z_vis, z_vis_b)), zmax)
            z_cam = rng.uniform(zmin, zmin + 0.5 * (zmax - zmin)) if target > 0.3 else rng.uniform(zmin, zmax)
            fw = max(fw, 1.6 * z_cam / f)
            d = _pixel_ray_world(scene, u_c, h / 2)
            c = scene.cam_pos + z_cam * d
            gw = area_px * (z_cam / f) ** 2 / gh / max(0.5, math.cos(theta))
            gw = float(np.clip(gw, 0.3, 4.0 if kind == "partition" else 1.8))
            c[1] = bottom + fw + gh / 2
            beta = _yaw_of(scene) + theta
            ex = np.array([math.cos(beta), 0.0, -math.sin(beta)])
            ey = np.array([0.0, 1.0, 0.0])
            if float(np.cross(ex, ey) @ (scene.cam_pos - c)) < 0:
                ex = -ex
            geom = _PaneGeom(kind, c, ex, ey, gw / 2, gh / 2, fw, m_frame, failure,
                             tint=tint, alpha=alpha)
            geom = _fit_standing(geom, scene, bottom)
        panes.append(geom)
    return panes


def _yaw_of(scene: _Scene) -> float:
    """Heading (radians, about world up) of the camera's optical axis."""
    z = scene.r_wc[:, 2]
    return math.atan2(float(z[0]), float(z[2]))


def _fit_window(p: _PaneGeom, scene: _Scene, sill: float) -> _PaneGeom:
    """Clamp a window into its wall: size and centre."""
    x0, x1, ceil, _zb, depth = scene.room_dims
    margin = 0.05
    if p.wall_face == 5:
        lo_h, hi_h, coord = x0, x1, 0
    else:
        lo_h, hi_h, coord = 0.3, depth, 2
    avail_h = (hi_h - lo_h) / 2 - p.fw - margin
    a = float(np.clip(p.a, 0.1, max(0.1, avail_h)))
    b = float(np.clip(p.b, 0.1, max(0.1, (ceil - 2 * margin) / 2 - p.fw)))
    c = p.center.copy()
    c[coord] = float(np.clip(c[coord], lo_h + a + p.fw + margin, hi_h - a - p.fw - margin))
    bottom = min(sill, ceil - margin - 2 * (b + p.fw))
    bottom = max(bottom, margin)
    c[1] = bottom + p.fw + b
    return replace(p, a=a, b=b, center=c)


def _fit_standing(p: _PaneGeom, scene: _Scene, bottom: float) -> _PaneGeom:
    """Keep a door/partition inside the room, standing at ``bottom``."""
    x0, x1, ceil, _zb, depth = scene.room_dims
    ext = abs(float(p.ex[0])) * (p.a + p.fw)
    extz = abs(float(p.ex[2])) * (p.a + p.fw)
    c = p.center.copy()
    c[0] = float(np.clip(c[0], x0 + ext + 0.05, max(x0 + ext + 0.05, x1 - ext - 0.05)))
    c[2] = float(np.clip(c[2], 0.8 + extz, max(0.8 + extz, depth - extz - 0.05)))
    b = min(p.b, (ceil - bottom - 0.05) / 2 - p.fw)
    c[1] = bottom + p.fw + b
    return replace(p, center=c, b=max(b, 0.1))


def _rescale(scene: _Scene, factor: float) -> _Scene:
    """Scale every pane's glass area by about ``factor`` and refit it into the room."""
    panes = []
    for p in scene.panes:
        if p.kind == "window":
            s = math.sqrt(factor)
            bottom = p.center[1] - p.b - p.fw
            q = replace(p, a=p.a * s, b=p.b * s)
            q = _fit_window(q, scene, float(bottom))
        elif p.kind == "door":
            q = _fit_standing(replace(p, a=float(np.clip(p.a * factor, 0.15, 0.9))), scene,
                              float(p.center[1] - p.b - p.fw))
        else:
            s = math.sqrt(factor)
            q = _fit_standing(replace(p, a=float(np.clip(p.a * s, 0.15, 2.0)), b=p.b * s), scene,
                              float(p.center[1] - p.b - p.fw))
        panes.append(q)
    return replace(scene, panes=tuple(panes))


# ---------------------------------------------------------------- rendering


@dataclass(frozen=True)
class _Render:
    t: _F64  # (H, W) first-hit z-depth
    idx: npt.NDArray[np.int64]  # (H, W) object index
    glass: npt.NDArray[np.int64]  # (H, W) pane number 0..K-1 on glass, -1 elsewhere
    frame: npt.NDArray[np.int64]  # (H, W) pane number on its frame, -1 elsewhere
    side: npt.NDArray[np.int64]  # (H, W) frame side 0..3 (left, right, bottom, top), -1 corner/none
    behind_t: _F64  # (H, W)
    behind_idx: npt.NDArray[np.int64]


def _render_geometry(scene: _Scene, intr: Intrinsics) -> _Render:
    rays_cam = pixel_rays(intr).reshape(-1, 3)
    d = rays_cam @ scene.r_wc.T
    o = scene.cam_pos
    t, idx = _cast(scene, o, d)
    n = d.shape[0]
    glass = np.full(n, -1, dtype=np.int64)
    frame = np.full(n, -1, dtype=np.int64)
    side = np.full(n, -1, dtype=np.int64)
    fp = scene.first_pane
    for k, p in enumerate(scene.panes):
        sel = np.flatnonzero(idx == fp + k)
        if sel.size == 0:
            continue
        rel = o + t[sel, None] * d[sel] - p.center
        x, y = rel @ p.ex, rel @ p.ey
        g = (np.abs(x) < p.a) & (np.abs(y) < p.b)
        glass[sel[g]] = k
        fr = sel[~g]
        frame[fr] = k
        xf, yf = x[~g], y[~g]
        s = np.full(fr.size, -1, dtype=np.int64)
        s[(xf <= -p.a) & (np.abs(yf) < p.b)] = 0
        s[(xf >= p.a) & (np.abs(yf) < p.b)] = 1
        s[(yf <= -p.b) & (np.abs(xf) < p.a)] = 2
        s[(yf >= p.b) & (np.abs(xf) < p.a)] = 3
        side[fr] = s
    behind_t = t.copy()
    behind_idx = idx.copy()
    for k in range(len(scene.panes)):
        sel = np.flatnonzero(glass == k)
        if sel.size:
            pts = o + t[sel, None] * d[sel]
            tb, ib = _cast(scene, pts, d[sel], skip=[fp + k])
            behind_t[sel] = t[sel] + tb
            behind_idx[sel] = ib
    # t along d is the camera z-depth because d has camera z = 1 (rotation keeps it)
    shape = intr.shape
    return _Render(t.reshape(shape), idx.reshape(shape), glass.reshape(shape), frame.reshape(shape),
                   side.reshape(shape), behind_t.reshape(shape), behind_idx.reshape(shape))


def _render_rgb(scene: _Scene, geo: _Render, rng: np.random.Generator, noise: bool) -> npt.NDArray[np.uint8]:
    intr = scene.intr
    d = pixel_rays(intr).reshape(-1, 3) @ scene.r_wc.T
    col = _shade(scene, scene.cam_pos, d, geo.t.reshape(-1), geo.idx.reshape(-1),
                 behind_hits=(geo.behind_t.reshape(-1), geo.behind_idx.reshape(-1)))
    img = col.reshape(intr.height, intr.width, 3).astype(np.float32)
    # vignetting, slight blur (optics), sensor noise
    vv, uu = np.mgrid[0:intr.height, 0:intr.width].astype(np.float32)
    r2 = ((uu - intr.cx) / intr.width) ** 2 + ((vv - intr.cy) / intr.height) ** 2
    img *= (1.0 - 0.35 * r2)[..., None]
    sigma = 0.5 * intr.width / 640.0
    img = np.asarray(cv2.GaussianBlur(img, (0, 0), sigmaX=max(sigma, 0.3)), dtype=np.float32)
    if noise:
        img += np.float32(0.012) * rng.standard_normal(img.shape, dtype=np.float32)
    return cast(npt.NDArray[np.uint8], np.clip(np.round(img * 255.0), 0, 255).astype(np.uint8))


def _coverage(scene: _Scene, max_side: int = 96) -> tuple[float, list[int]]:
    """Visible glass fraction and per-pane glass pixel counts at low resolution."""
    intr = scene.intr
    s = min(1.0, max_side / max(intr.width, intr.height))
    w, h = max(8, int(round(intr.width * s))), max(8, int(round(intr.height * s)))
    sx, sy = w / intr.width, h / intr.height
    small = Intrinsics(fx=intr.fx * sx, fy=intr.fy * sy, cx=(intr.cx + 0.5) * sx - 0.5,
                       cy=(intr.cy + 0.5) * sy - 0.5, width=w, height=h)
    d = pixel_rays(small).reshape(-1, 3) @ scene.r_wc.T
    o = scene.cam_pos
    t, idx = _cast(scene, o, d)
    fp = scene.first_pane
    counts = []
    for k, p in enumerate(scene.panes):
        sel = np.flatnonzero(idx == fp + k)
        rel = o + t[sel, None] * d[sel] - p.center
        g = (np.abs(rel @ p.ex) < p.a) & (np.abs(rel @ p.ey) < p.b)
        counts.append(int(g.sum()))
    return sum(counts) / (w * h), counts


# ---------------------------------------------------------------- sensor simulation


def _sensor_depth(geo: _Render, scene: _Scene, rng: np.random.Generator, noise: bool,
                  depth_scale: float) -> _F32:
    h, w = geo.t.shape
    true = geo.t
    z = true.copy()
    for k, p in enumerate(scene.panes):
        g = geo.glass == k
        if not g.any():
            continue
        if p.failure == "see_through":
            z[g] = geo.behind_t[g]
        elif p.failure == "no_return":
            z[g] = 0.0
        else:
            field_ = _smooth_field(rng, (h, w), int(rng.integers(4, 10)))
            thr = np.quantile(field_[g], rng.uniform(0.3, 0.7))
            z[g] = np.where(field_[g] > thr, geo.behind_t[g], 0.0)
    valid = z > 0
    if noise:
        z = z + rng.standard_normal(z.shape) * kinect_sigma_m(z)
        # depth edges: the sensor often drops the pixels next to a jump
        zt = np.where(np.isfinite(true), true, 1e3).astype(np.float32)
        gx = np.abs(np.diff(zt, axis=1, prepend=zt[:, :1]))
        gy = np.abs(np.diff(zt, axis=0, prepend=zt[:1, :]))
        gxr = np.abs(np.diff(zt, axis=1, append=zt[:, -1:]))
        gyr = np.abs(np.diff(zt, axis=0, append=zt[-1:, :]))
        jump = np.maximum(np.maximum(gx, gy), np.maximum(gxr, gyr)) / np.maximum(zt, 0.1)
        k = max(1, int(round(w / 640)))
        edge = cv2.dilate((jump > 0.06).astype(np.uint8), np.ones((2 * k + 1, 2 * k + 1), np.uint8)) > 0
        drop = edge & (_smooth_field(rng, (h, w), max(8, w // 20)) > rng.uniform(-0.2, 0.3))
        # random small holes covering ~0.3-1.5 % of the image
        rad = max(1, int(round(2 * w / 640)))
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * rad + 1,) * 2)
        p_seed = rng.uniform(0.003, 0.015) / float(kernel.sum())
        seeds = (rng.random((h, w)) < p_seed).astype(np.uint8)
        holes = cv2.dilate(seeds, kernel) > 0
        valid &= ~(drop | holes)
    z = np.where(valid & np.isfinite(z), np.round(z * depth_scale) / depth_scale, 0.0)
    valid &= (z > 0) & (z < SENSOR_MAX_RANGE_M)
    z = np.where(valid, z, 0.0)
    return z.astype(np.float32)


# ---------------------------------------------------------------- annotation


def _annotate(geo: _Render, sensor: _F32, n_panes: int, rng: np.random.Generator,
              ) -> list[npt.NDArray[np.float64]] | None:
    """4-8 frame pixels per pane with valid sensor depth, on >= 3 sides; None if impossible."""
    h, w = sensor.shape
    out = []
    valid = sensor > 0
    for k in range(n_panes):
        fr = (geo.frame == k).astype(np.uint8)
        inner = cv2.erode(fr, np.ones((3, 3), np.uint8)) > 0
        by_side = []
        for s in range(4):
            cand = np.flatnonzero((inner & valid & (geo.side == s)).ravel())
            if cand.size < 2:
                cand = np.flatnonzero(((fr > 0) & valid & (geo.side == s)).ravel())
            if cand.size >= 1:
                by_side.append(cand)
        if len(by_side) < 3:
            return None
        n_pts = int(rng.integers(max(4, len(by_side)), 9))
        chosen: list[int] = [int(c[rng.integers(c.size)]) for c in by_side]
        pool = np.concatenate(by_side)
        while len(chosen) < n_pts:
            cand = pool[rng.integers(pool.size, size=16)]
            cu, cv_ = cand % w, cand // w
            ch = np.array(chosen)
            dist = np.min((cu[:, None] - ch[None] % w) ** 2 + (cv_[:, None] - ch[None] // w) ** 2, axis=1)
            best = int(cand[int(np.argmax(dist))])
            if best in chosen:
                break
            chosen.append(best)
        arr = np.array(chosen, dtype=np.int64)
        out.append(np.stack([arr % w, arr // w], axis=1).astype(np.float64))
    return out


# ---------------------------------------------------------------- priors


def _prior_params(quality: PriorQuality) -> dict[str, float]:
    """Distortion strengths per prior quality (calibrated so that a global least-squares fit
    of a "typical" depth prior to clean non-glass depth leaves AbsRel ~0.02-0.05)."""
    if quality == "good":
        return {"gamma": 0.1, "lowfreq": 0.025, "blur": 1.0, "noise": 0.003, "seethrough": 0.0,
                "bumps": 0.015}
    if quality == "typical":
        return {"gamma": 0.3, "lowfreq": 0.1, "blur": 2.0, "noise": 0.005, "seethrough": 0.15,
                "bumps": 0.03}
    return {"gamma": 0.45, "lowfreq": 0.16, "blur": 3.5, "noise": 0.01, "seethrough": 0.7,
            "bumps": 0.07}


def _make_prior(true: _F64, behind: _F64, glass: npt.NDArray[np.int64], n_panes: int,
                quality: PriorQuality, space: Literal["depth", "disparity"],
                rng: np.random.Generator) -> tuple[_F32, float, float]:
    """A relative prior (H, W) float32 and the (scale, shift) of its final affine map."""
    prm = _prior_params(quality)
    h, w = true.shape
    z = np.minimum(true, 80.0).astype(np.float64)
    # the network partly sees through a pane (paper failure case (a))
    if n_panes and rng.random() < prm["seethrough"]:
        k = int(rng.integers(n_panes))
        g = glass == k
        if g.any():
            strength = rng.uniform(0.1, 0.3) if quality != "poor" else rng.uniform(0.5, 1.0)
            wmap = np.clip(0.5 + 0.8 * _smooth_field(rng, (h, w), 3), 0, 1) * strength
            # blended in disparity: a far background pulls the depth less than linearly
            mix = 1.0 / ((1 - wmap) / np.maximum(z, 1e-3) + wmap / np.maximum(np.minimum(behind, 80.0), 1e-3))
            z = np.where(g, mix, z)
    x = z if space == "depth" else 1.0 / np.maximum(z, 1e-3)
    # edges: the prior blurs across depth discontinuities
    sigma = prm["blur"] * rng.uniform(0.6, 1.2) * w / 640.0
    x = cv2.GaussianBlur(x.astype(np.float32), (0, 0), sigmaX=max(sigma, 0.3)).astype(np.float64)
    # monotone bend: a power with exponent around 1, blended with a log
    gamma = 1.0 + rng.uniform(0.3, 1.0) * prm["gamma"] * (1 if rng.random() < 0.5 else -1)
    xm = float(np.median(x))
    xn = x / xm
    bent = xn**gamma
    beta = rng.uniform(0, 0.3) * prm["gamma"] / 0.3
    bent = (1 - min(beta, 0.6)) * bent + min(beta, 0.6) * np.log1p(xn) / math.log(2.0)
    # low-frequency multiplicative distortion and local bumps (textureless / thin parts)
    bent *= 1.0 + prm["lowfreq"] * _smooth_field(rng, (h, w), 2)
    bent *= 1.0 + prm["bumps"] * _smooth_field(rng, (h, w), 5)
    # pixel noise (slightly correlated)
    nz = np.asarray(cv2.GaussianBlur(rng.standard_normal((h, w)).astype(np.float32), (0, 0),
                                     sigmaX=0.7), dtype=np.float64)
    bent *= 1.0 + prm["noise"] * nz / max(float(nz.std()), 1e-6)
    bent = np.maximum(bent, 1e-4)
    scale = float(math.exp(rng.uniform(math.log(0.05), math.log(20.0))))
    lo = float(bent.min())
    med = float(np.median(bent))
    shift = float(scale * rng.uniform(-0.8 * lo, 0.5 * med))
    prior = scale * bent + shift
    return prior.astype(np.float32), scale, shift


# ---------------------------------------------------------------- public generation


def _mask_ids(glass: npt.NDArray[np.int64], n: int) -> tuple[npt.NDArray[np.int32], list[int]]:
    """Instance mask with ids 1..K in raster order of each pane's first glass pixel."""
    flat = glass.ravel()
    firsts = []
    for k in range(n):
        nz = np.flatnonzero(flat == k)
        firsts.append(int(nz[0]) if nz.size else flat.size + k)
    order = np.argsort(firsts, kind="stable")
    ids = [0] * n
    for rank, k in enumerate(order):
        ids[int(k)] = rank + 1
    lut = np.array([0, *ids], dtype=np.int32)
    return lut[glass + 1], ids


def _pane_ok(geo: _Render, k: int, min_px: int) -> bool:
    g = (geo.glass == k).astype(np.uint8)
    if int(g.sum()) < min_px:
        return False
    n_comp, _ = cv2.connectedComponents(g, connectivity=8)
    return bool(n_comp == 2)


def generate_sample(seed: int, *, config: SceneConfig = SceneConfig(), stem: str | None = None,
                    ) -> SyntheticSample:
    """Generate one synthetic sample, deterministic in ``seed`` and ``config``.

    stem: the sample's name (default ``synth_seed<seed>``). Returns a
    :class:`SyntheticSample` (all images (config.height, config.width)).
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise GlassReconError(f"generate_sample: seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    name = stem if stem is not None else f"synth_seed{seed}"
    root = np.random.SeedSequence(seed)
    pick = np.random.default_rng(root.spawn(1)[0])
    coverage: Coverage = config.coverage or cast(
        Coverage, ("small", "medium", "large")[int(pick.choice(3, p=[0.35, 0.4, 0.25]))])
    band = COVERAGE_BANDS[coverage]
    best: tuple[float, SyntheticSample] | None = None
    for attempt, child in enumerate(root.spawn(_MAX_ATTEMPTS + 1)[1:]):
        rng = np.random.default_rng(child)
        target = float(rng.uniform(*_COVERAGE_TARGETS[coverage]))
        scene = _sample_scene(rng, config, coverage, target)
        cov, counts = _coverage(scene)
        for _ in range(_FIT_ITERS):
            if band[0] <= cov <= band[1] and min(counts) > 0:
                break
            if cov <= 0:
                break
            scene = _rescale(scene, float(np.clip(target / cov, 0.25, 4.0)))
            cov, counts = _coverage(scene)
        if cov <= 0 or min(counts) == 0:
            continue
        result = _finish(scene, config, rng, name)
        if result is None:
            continue
        real = float((result.sample.mask > 0).mean())
        miss = max(band[0] - real, real - band[1], 0.0)
        if miss == 0.0:
            return result
        if best is None or miss < best[0]:
            best = (miss, result)
        if attempt >= _MAX_ATTEMPTS // 2 and best is not None:
            break
    if best is None:
        raise GlassReconError(
            f"generate_sample: no valid scene for seed {seed} at {config.width}x{config.height} "
            "(image too small for framed panes?)"
        )
    return best[1]


def _finish(scene: _Scene, config: SceneConfig, rng: np.random.Generator, stem: str,
            ) -> SyntheticSample | None:
    intr = scene.intr
    geo = _render_geometry(scene, intr)
    n = len(scene.panes)
    min_px = max(12, int(0.002 * intr.width * intr.height))
    if not all(_pane_ok(geo, k, min_px) for k in range(n)):
        return None
    sensor = _sensor_depth(geo, scene, rng, config.noise, config.depth_scale)
    points = _annotate(geo, sensor, n, rng)
    if points is None:
        return None
    rgb = _render_rgb(scene, geo, rng, config.noise)
    mask, ids = _mask_ids(geo.glass, n)

    # panes in the camera frame
    r_cw = scene.r_wc.T
    panes_cam: list[Pane | None] = [None] * n
    for k, p in enumerate(scene.panes):
        nrm = r_cw @ p.normal
        corners_w = np.array([p.center + sx * p.a * p.ex + sy * p.b * p.ey
                              for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
        corners = (corners_w - scene.cam_pos) @ r_cw.T
        c_cam = r_cw @ (p.center - scene.cam_pos)
        offset = -float(nrm @ c_cam)
        if offset < 0:
            nrm, offset = -nrm, -offset
        panes_cam[k] = Pane(mask_id=ids[k], normal=nrm, offset=offset, failure=p.failure,
                            corners_m=corners, kind=p.kind)
    order = np.argsort(ids)
    panes = tuple(cast(Pane, panes_cam[int(k)]) for k in order)

    # ground truth: exact ray-plane depth on glass, sensor depth elsewhere
    gt = sensor.astype(np.float64).copy()
    rays = pixel_rays(intr)
    for pane in panes:
        g = mask == pane.mask_id
        den = rays[g] @ pane.normal
        gt[g] = np.where(np.abs(den) > 1e-12, -pane.offset / np.where(np.abs(den) > 1e-12, den, 1.0), 0.0)
    gt = np.where(np.isfinite(gt) & (gt > 0), gt, 0.0)

    true = geo.t.astype(np.float64)
    behind = geo.behind_t.astype(np.float64)
    p_depth, s_d, t_d = _make_prior(true, behind, geo.glass, n, config.prior_quality, "depth", rng)
    p_disp, s_v, t_v = _make_prior(true, behind, geo.glass, n, config.prior_quality, "disparity", rng)

    annotation = Annotation(instances=tuple(
        InstanceAnnotation(mask_id=ids[k], points=points[k]) for k in (int(i) for i in order)
    ))
    sample = Sample(stem=stem, rgb=rgb, depth_m=sensor, mask=mask, intrinsics=intr,
                    depth_scale=float(config.depth_scale), annotation=annotation,
                    gt_depth_m=gt.astype(np.float32))
    return SyntheticSample(
        sample=sample,
        true_depth_m=true.astype(np.float32),
        behind_depth_m=behind.astype(np.float32),
        prior_depth=p_depth,
        prior_disparity=p_disp,
        prior_scale=s_d,
        prior_shift=t_d,
        prior_disparity_scale=s_v,
        prior_disparity_shift=t_v,
        panes=panes,
    )


# ---------------------------------------------------------------- writing / reading


def truth_path(root: str | Path, stem: str) -> Path:
    """``root/truth/<stem>.npz`` (stem validated)."""
    return Path(root) / TRUTH_DIR / f"{validate_stem(stem)}.npz"


def _npz_bytes(arrays: dict[str, npt.NDArray[Any]]) -> bytes:
    """A .npz archive with fixed timestamps (byte-identical for identical arrays)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for key, arr in arrays.items():
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            b = io.BytesIO()
            np.lib.format.write_array(b, np.ascontiguousarray(arr), allow_pickle=False)
            zf.writestr(info, b.getvalue())
    return buf.getvalue()


def _write_truth(root: Path, s: SyntheticSample) -> Path:
    k = len(s.panes)
    arrays: dict[str, npt.NDArray[Any]] = {
        "true_depth_m": s.true_depth_m,
        "behind_depth_m": s.behind_depth_m,
        "mask_ids": np.array([p.mask_id for p in s.panes], dtype=np.int32),
        "normals": np.array([p.normal for p in s.panes], dtype=np.float64).reshape(k, 3),
        "offsets": np.array([p.offset for p in s.panes], dtype=np.float64),
        "corners_m": np.array([p.corners_m for p in s.panes], dtype=np.float64).reshape(k, 4, 3),
        "failures": np.array([p.failure for p in s.panes], dtype="<U16"),
        "kinds": np.array([p.kind for p in s.panes], dtype="<U16"),
        "prior_affine": np.array([s.prior_scale, s.prior_shift, s.prior_disparity_scale,
                                  s.prior_disparity_shift], dtype=np.float64),
    }
    path = truth_path(root, s.sample.stem)
    data = _npz_bytes(arrays)
    with atomic_write(path) as f:
        f.write(data)
    return path


def load_truth(root: str | Path, stem: str) -> SyntheticTruth:
    """Read ``root/truth/<stem>.npz`` written by :func:`write_synthetic_dataset`."""
    path = truth_path(root, stem)
    if not path.exists():
        raise DatasetError(f"{path}: synthetic truth not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            a = {key: z[key] for key in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise DatasetError(f"{path}: unreadable truth archive ({exc})") from exc
    panes = tuple(
        Pane(mask_id=int(a["mask_ids"][i]), normal=a["normals"][i], offset=float(a["offsets"][i]),
             failure=cast(Failure, str(a["failures"][i])), corners_m=a["corners_m"][i],
             kind=cast(PaneKind, str(a["kinds"][i])))
        for i in range(len(a["mask_ids"]))
    )
    aff = a["prior_affine"]
    return SyntheticTruth(
        true_depth_m=a["true_depth_m"].astype(np.float32),
        behind_depth_m=a["behind_depth_m"].astype(np.float32),
        panes=panes,
        prior_scale=float(aff[0]), prior_shift=float(aff[1]),
        prior_disparity_scale=float(aff[2]), prior_disparity_shift=float(aff[3]),
    )


def write_synthetic_dataset(
    out: str | Path,
    *,
    count: int,
    seed: int,
    config: SceneConfig = SceneConfig(),
    on_progress: Callable[[int, int], None] | None = None,
    unannotated: int = 0,
    unmasked: int = 0,
) -> list[str]:
    """Generate ``count`` samples into dataset folder ``out`` (GlassRecon layout).

    unannotated: the last ``unannotated`` samples are written without annotation and GT
    (work for annotators, e.g. in the demo); their truth and priors are still written.
    unmasked: the last ``unmasked`` samples are written without a glass mask too (and so
    without annotation and GT): the annotator draws the glass.

    Sample i is ``generate_sample(sample_seed(seed, i), stem=f"synth_{i:04d}")``. Written:
    images, sensor_depths (uint16, ``config.depth_scale``), masks (ids), intrinsics (with
    depth_scale), annotations, evaluation_depths/depths_npy (GT), the priors
    ``synthetic-depth`` (space depth) and ``synthetic-disparity`` (space disparity), and
    ``truth/<stem>.npz``. on_progress(done, count) is called after each sample.
    Returns the stems written. Same arguments, byte-identical files.
    """
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise GlassReconError(f"write_synthetic_dataset: count must be a non-negative integer, got {count!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise GlassReconError(f"write_synthetic_dataset: seed must be a non-negative integer, got {seed!r}")
    if isinstance(unannotated, bool) or not isinstance(unannotated, int) or not 0 <= unannotated <= count:
        raise GlassReconError(
            f"write_synthetic_dataset: unannotated must be an integer in 0..count, got {unannotated!r}")
    if isinstance(unmasked, bool) or not isinstance(unmasked, int) or not 0 <= unmasked <= count:
        raise GlassReconError(
            f"write_synthetic_dataset: unmasked must be an integer in 0..count, got {unmasked!r}")
    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    width = max(4, len(str(max(count - 1, 0))))
    extra = {"generator": "glassrecon_core.synthetic", "seed": seed,
             "prior_quality": config.prior_quality}
    write_prior_info(root, PriorInfo(name=DEPTH_PRIOR_NAME, space="depth", model="synthetic",
                                     extra=extra))
    write_prior_info(root, PriorInfo(name=DISPARITY_PRIOR_NAME, space="disparity",
                                     model="synthetic", extra=extra))
    stems = []
    for i in range(count):
        stem = f"synth_{i:0{width}d}"
        s = generate_sample(sample_seed(seed, i), config=config, stem=stem)
        if i >= count - max(unannotated, unmasked):
            paths = write_sample(root, replace(s.sample, annotation=None, gt_depth_m=None))
            if i >= count - unmasked:
                paths.mask.unlink()
        else:
            write_sample(root, s.sample)
        write_prior(root, DEPTH_PRIOR_NAME, stem, s.prior_depth)
        write_prior(root, DISPARITY_PRIOR_NAME, stem, s.prior_disparity)
        _write_truth(root, s)
        stems.append(stem)
        if on_progress is not None:
            on_progress(i + 1, count)
    return stems
