"""Synthetic RGB-D sequences for navigation: a camera walking through a glass lobby.

The scene (one per seed, jittered sizes and colours) is a box-shaped lobby split in two
by an opaque wall across it. The wall holds, from west to east: a **glass door**, a
**glass partition** and a **real opening** (a doorway with nothing in it). The direct
route from :attr:`NavLayout.start_xy` (south of the wall) to :attr:`NavLayout.goal_xy`
(north of it) crosses the glass door; the only free way through is the opening. A desk
stands in the south half and a bench in the north half. The camera (1.2 m high, pitched
8 degrees down) looks through the door and partition, walks east, passes through the
opening and turns back to look at the glass from behind.

Rendering, sensor, ground truth and priors are those of the single samples (the ray
caster :mod:`.raycast`, :mod:`.shading`, the Kinect-like :mod:`.sensor` with see-through /
no-return glass, :func:`~.sample.glass_ground_truth` and the two distorted relative priors
of :mod:`.prior_model`), applied per frame with the frame's own noise and prior
distortion (each frame's prior has its own unknown affine map, like a network run per
frame).

World frame (meters): x east, y north, z up (floor at z = 0), right-handed. Poses are
``T_world_camera`` (4, 4) float64 mapping camera-frame points (OpenCV: x right, y down,
z forward) to world. The generator's internal frame (x right, y up, z forward, as in
:mod:`.world`) maps to this one by swapping its y and z axes.

Written by :func:`write_synthetic_sequence` (a dataset in the GlassRecon layout plus
poses): images, sensor_depths, masks, intrinsics, evaluation_depths (GT: the ray-plane
depth of the glass on glass, sensor depth elsewhere), priors/synthetic-depth and priors/synthetic-disparity
(with prior.json), ``groundtruth.txt`` + ``rgb.txt`` (TUM RGB-D) and
``nav_scene.json`` (:class:`NavLayout`: glass and opening footprints, start, goal).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from glassrecon_core.camera import Intrinsics
from glassrecon_core.errors import DatasetError, GlassReconError
from glassrecon_core.io.dataset import (
    DEFAULT_DEPTH_SCALE,
    PriorInfo,
    Sample,
    write_json,
    write_prior,
    write_prior_info,
    write_sample,
)
from glassrecon_core.nav.sequence import write_poses
from glassrecon_core.planes import Plane

from .prior_model import PRIOR_QUALITIES, PriorQuality, make_prior
from .raycast import render_geometry
from .sample import glass_ground_truth, mask_ids
from .sensor import sensor_depth
from .shading import render_rgb
from .world import FAILURES, Box, Failure, MaterialSet, PaneGeom, Scene, camera_plane, rot_x, rot_y
from .writer import DEPTH_PRIOR_NAME, DISPARITY_PRIOR_NAME

__all__ = [
    "LAYOUT_FILE",
    "Footprint",
    "NavLayout",
    "SequenceConfig",
    "SyntheticFrame",
    "SyntheticSequence",
    "failing_frames",
    "generate_sequence",
    "load_layout",
    "write_synthetic_sequence",
]

#: File (under the sequence root) describing the scene's glass, openings, start and goal.
LAYOUT_FILE = "nav_scene.json"

_F64 = npt.NDArray[np.float64]
_F32 = npt.NDArray[np.float32]
#: generator frame (x right, y up, z forward) <-> world (x east, y north, z up): swap y, z.
_SWAP_YZ = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
_WALL_T = 0.12  # dividing wall thickness, m
_FRAME_W = 0.05  # pane frame width, m (below the usual 0.1 m band bottom)


@dataclass(frozen=True)
class SequenceConfig:
    """How to generate a sequence.

    width, height: image size, pixels (48..4096). hfov_deg: horizontal field of view,
    degrees (40..120). failure: sensor behaviour on glass (``see_through``: the depth of
    what is behind; ``no_return``: 0; ``mixed``: blobs of both). noise: sensor noise,
    holes and edge dropouts. prior_quality: how badly the synthetic priors err.
    depth_scale: uint16 units per meter of the depth PNGs. camera_height_m: camera height
    above the floor, meters. fps: frame rate (timestamps), Hz. prior_failures: how many
    frames get a prior that sees *through* the glass (reads the surface behind every pane
    in view, as real networks do now and then): the ones with the most glass in view
    (ties: the earlier frame), so the choice is fixed by the seed and the walk.
    """

    width: int = 160
    height: int = 120
    hfov_deg: float = 70.0
    failure: Failure = "see_through"
    noise: bool = True
    prior_quality: PriorQuality = "typical"
    depth_scale: float = DEFAULT_DEPTH_SCALE
    camera_height_m: float = 1.2
    fps: float = 10.0
    prior_failures: int = 0

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 48 <= v <= 4096:
                raise GlassReconError(f"SequenceConfig.{name} must be an integer in [48, 4096], got {v!r}")
        if not (isinstance(self.hfov_deg, int | float) and 40 <= self.hfov_deg <= 120):
            raise GlassReconError(f"SequenceConfig.hfov_deg must be in [40, 120], got {self.hfov_deg!r}")
        if self.failure not in FAILURES:
            raise GlassReconError(
                f"SequenceConfig.failure must be see_through, no_return or mixed, got {self.failure!r}")
        if self.prior_quality not in PRIOR_QUALITIES:
            raise GlassReconError(
                f"SequenceConfig.prior_quality must be good, typical or poor, got {self.prior_quality!r}")
        if not (isinstance(self.depth_scale, int | float) and math.isfinite(self.depth_scale)
                and 0 < self.depth_scale and 10.0 * self.depth_scale <= 65535):
            raise GlassReconError(
                f"SequenceConfig.depth_scale must be positive and store 10 m in uint16, "
                f"got {self.depth_scale!r}")
        if not (isinstance(self.camera_height_m, int | float) and 0.3 <= self.camera_height_m <= 2.0):
            raise GlassReconError(
                f"SequenceConfig.camera_height_m must be in [0.3, 2.0], got {self.camera_height_m!r}")
        if not (isinstance(self.fps, int | float) and math.isfinite(self.fps) and self.fps > 0):
            raise GlassReconError(f"SequenceConfig.fps must be positive, got {self.fps!r}")
        k = self.prior_failures
        if isinstance(k, bool) or not isinstance(k, int) or k < 0:
            raise GlassReconError(f"SequenceConfig.prior_failures must be a non-negative integer, got {k!r}")


@dataclass(frozen=True)
class Footprint:
    """A thing's footprint on the floor, world frame.

    name: ``door``, ``partition`` or ``opening``. kind: ``glass`` or ``opening``.
    polygon_xy: (4, 2) float64 rectangle corners, meters (counter-clockwise).
    z_range_m: (bottom, top) of the glass or of the opening, meters above the floor.
    """

    name: str
    kind: str
    polygon_xy: _F64
    z_range_m: tuple[float, float]

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "kind": self.kind,
                "polygon_xy": [[round(float(x), 6), round(float(y), 6)] for x, y in self.polygon_xy],
                "z_range_m": [float(self.z_range_m[0]), float(self.z_range_m[1])]}


@dataclass(frozen=True)
class NavLayout:
    """The navigation ground truth of a synthetic lobby, world frame (x east, y north,
    z up, meters).

    bounds_xy: (x_min, y_min, x_max, y_max) of the lobby's inside. wall_y: centre line of
    the dividing wall (thickness ``wall_thickness_m``). glass: footprints of the glass
    panes (door first). openings: footprints of the real openings. start_xy, goal_xy: a
    start south of the wall and a goal north of it whose straight line crosses the glass
    door. floor_z: floor height (0).
    """

    bounds_xy: tuple[float, float, float, float]
    wall_y: float
    wall_thickness_m: float
    glass: tuple[Footprint, ...]
    openings: tuple[Footprint, ...]
    start_xy: tuple[float, float]
    goal_xy: tuple[float, float]
    floor_z: float = 0.0

    def to_json(self) -> dict[str, Any]:
        return {
            "frame": "world: x east, y north, z up (meters)",
            "bounds_xy": list(self.bounds_xy),
            "wall_y": self.wall_y,
            "wall_thickness_m": self.wall_thickness_m,
            "glass": [g.to_json() for g in self.glass],
            "openings": [o.to_json() for o in self.openings],
            "start_xy": list(self.start_xy),
            "goal_xy": list(self.goal_xy),
            "floor_z": self.floor_z,
        }

    @staticmethod
    def from_json(data: Any, *, where: str = LAYOUT_FILE) -> NavLayout:
        """Parse :meth:`to_json` output; DatasetError naming ``where`` when malformed."""
        try:
            def fp(d: Any) -> Footprint:
                poly = np.asarray(d["polygon_xy"], dtype=np.float64)
                if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3:
                    raise ValueError("polygon_xy must be (N >= 3, 2)")
                z0, z1 = (float(v) for v in d["z_range_m"])
                return Footprint(str(d["name"]), str(d["kind"]), poly, (z0, z1))

            b = [float(v) for v in data["bounds_xy"]]
            s = [float(v) for v in data["start_xy"]]
            g = [float(v) for v in data["goal_xy"]]
            if len(b) != 4 or len(s) != 2 or len(g) != 2:
                raise ValueError("bounds_xy needs 4 numbers, start_xy and goal_xy 2")
            return NavLayout(
                bounds_xy=(b[0], b[1], b[2], b[3]),
                wall_y=float(data["wall_y"]),
                wall_thickness_m=float(data["wall_thickness_m"]),
                glass=tuple(fp(d) for d in data["glass"]),
                openings=tuple(fp(d) for d in data["openings"]),
                start_xy=(s[0], s[1]),
                goal_xy=(g[0], g[1]),
                floor_z=float(data.get("floor_z", 0.0)),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise DatasetError(f"{where}: not a navigation layout ({exc})") from None


@dataclass(frozen=True)
class SyntheticFrame:
    """One frame: the dataset sample (rgb, sensor depth_m, mask, intrinsics, depth_scale,
    gt_depth_m (H, W) float32 meters), true_depth_m (H, W) float32 meters (first surface,
    glass included), the two relative priors (H, W) float32, the pose ``T_world_camera``
    (4, 4) float64 and the timestamp, seconds. prior_failure: the priors of this frame see
    through the glass (:attr:`SequenceConfig.prior_failures`)."""

    sample: Sample
    true_depth_m: _F32
    prior_depth: _F32
    prior_disparity: _F32
    T_world_camera: _F64  # noqa: N815 - the standard name
    timestamp_s: float
    prior_failure: bool = False


@dataclass(frozen=True)
class SyntheticSequence:
    """A generated sequence: its frames (in time order) and the scene's layout."""

    frames: tuple[SyntheticFrame, ...]
    layout: NavLayout


# ---------------------------------------------------------------- scene


def _rect(x0: float, y0: float, x1: float, y1: float) -> _F64:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def _wall_box(x0: float, x1: float, z0: float, z1: float, wall_y: float, mat: int) -> Box:
    """An axis-aligned piece of the dividing wall, world x in [x0, x1], height [z0, z1]
    (generator frame: x, y up, z = world y)."""
    return Box(np.array([(x0 + x1) / 2, (z0 + z1) / 2, wall_y]),
                np.array([(x1 - x0) / 2, (z1 - z0) / 2, _WALL_T / 2]), 0.0, (mat,) * 6)


def _lobby(rng: np.random.Generator, config: SequenceConfig) -> tuple[Scene, NavLayout]:
    w, h = config.width, config.height
    f = (w / 2) / math.tan(math.radians(config.hfov_deg) / 2)
    intr = Intrinsics(fx=f, fy=f, cx=(w - 1) / 2, cy=(h - 1) / 2, width=w, height=h)
    mats = MaterialSet(rng)
    width = 6.0 + rng.uniform(-0.2, 0.5)
    length = 8.0 + rng.uniform(-0.2, 0.5)
    ceil = rng.uniform(2.7, 3.0)
    wall_y = length / 2 + rng.uniform(-0.2, 0.2)
    door_x0 = rng.uniform(0.9, 1.1)
    door_x1 = door_x0 + rng.uniform(1.1, 1.3)
    part_x0 = door_x1 + rng.uniform(0.35, 0.5)
    part_x1 = part_x0 + rng.uniform(1.1, 1.3)
    open_x1 = width - rng.uniform(0.35, 0.5)
    open_x0 = open_x1 - rng.uniform(1.0, 1.15)
    door_h = rng.uniform(2.1, 2.25)
    part_h = rng.uniform(2.2, 2.4)
    open_h = rng.uniform(2.1, 2.2)

    m_wall = mats.add([0.86, 0.84, 0.78])
    m_wall2 = mats.add([0.78, 0.80, 0.84])
    m_floor = mats.add([0.62, 0.60, 0.56], tex="tiles", scale=rng.uniform(0.4, 0.6), jitter=0.1)
    m_ceil = mats.add([0.93, 0.93, 0.92], jitter=0.02)
    m_div = mats.add([0.70, 0.72, 0.78] if rng.random() < 0.5 else [0.84, 0.74, 0.70])
    m_frame = mats.add([0.15, 0.15, 0.16] if rng.random() < 0.5 else [0.55, 0.57, 0.60])
    m_desk = mats.add([0.55, 0.38, 0.22], tex="wood", scale=0.1, jitter=0.1)
    m_bench = mats.add([0.20, 0.32, 0.50], jitter=0.1)
    # generator frame: x = world x, y = up, z = world y; room from (0, 0, 0)
    room = Box(np.array([width / 2, ceil / 2, length / 2]), np.array([width / 2, ceil / 2, length / 2]),
                0.0, (m_wall, m_wall, m_floor, m_ceil, m_wall2, m_wall2), inside=True)
    pieces = [
        _wall_box(0.0, door_x0, 0.0, ceil, wall_y, m_div),
        _wall_box(door_x0, door_x1, door_h + 2 * _FRAME_W, ceil, wall_y, m_div),  # lintel
        _wall_box(door_x1, part_x0, 0.0, ceil, wall_y, m_div),
        _wall_box(part_x0, part_x1, part_h + 2 * _FRAME_W, ceil, wall_y, m_div),
        _wall_box(part_x1, open_x0, 0.0, ceil, wall_y, m_div),
        _wall_box(open_x0, open_x1, open_h, ceil, wall_y, m_div),
        _wall_box(open_x1, width, 0.0, ceil, wall_y, m_div),
    ]
    desk = Box(np.array([0.36, 0.5, rng.uniform(1.9, 2.2)]), np.array([0.35, 0.5, 0.6]), 0.0, (m_desk,) * 6)
    bench = Box(np.array([rng.uniform(part_x0 + 0.2, open_x0), 0.225, length - 0.45]),
                 np.array([0.8, 0.225, 0.25]), 0.0, (m_bench,) * 6)
    tint = np.array([0.50, 0.66, 0.68]) * rng.uniform(0.9, 1.1, 3)
    ex, ey = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    panes = (
        PaneGeom("door", np.array([(door_x0 + door_x1) / 2, _FRAME_W + door_h / 2, wall_y]), ex, ey,
                  (door_x1 - door_x0) / 2 - _FRAME_W, door_h / 2, _FRAME_W, m_frame, config.failure,
                  tint=tint, alpha=float(rng.uniform(0.12, 0.25))),
        PaneGeom("partition", np.array([(part_x0 + part_x1) / 2, _FRAME_W + part_h / 2, wall_y]), ex, ey,
                  (part_x1 - part_x0) / 2 - _FRAME_W, part_h / 2, _FRAME_W, m_frame, config.failure,
                  tint=tint, alpha=float(rng.uniform(0.12, 0.25))),
    )
    light = np.array([width / 2 + rng.uniform(-0.5, 0.5), ceil - 0.4, wall_y + rng.uniform(-1.0, 1.0)])
    sun = np.array([0.0, 1.0, 0.0])
    # supports (half walls under raised partitions) must be empty: panes stand on the floor
    scene = Scene(intr, np.zeros(3), np.eye(3), room, (*pieces, desk, bench), (), panes,
                   tuple(mats.items), light, sun, (0.0, width, ceil, 0.0, length))
    half_t = _WALL_T / 2
    glass = tuple(
        Footprint(p.kind, "glass", _rect(float(p.center[0] - p.a), wall_y - half_t,
                                          float(p.center[0] + p.a), wall_y + half_t),
                  (_FRAME_W, _FRAME_W + 2 * p.b))
        for p in panes
    )
    opening = Footprint("opening", "opening", _rect(open_x0, wall_y - half_t, open_x1, wall_y + half_t),
                        (0.0, open_h))
    dc = (door_x0 + door_x1) / 2
    layout = NavLayout(
        bounds_xy=(0.0, 0.0, float(width), float(length)), wall_y=float(wall_y),
        wall_thickness_m=_WALL_T, glass=glass, openings=(opening,),
        start_xy=(float(dc), float(wall_y - 2.4)), goal_xy=(float(dc), float(wall_y + 2.4)),
    )
    return scene, layout


def _keyframes(layout: NavLayout, rng: np.random.Generator) -> _F64:
    """(K, 3) waypoints (x, y, yaw) of the walk; yaw in radians, 0 = north, + = east."""
    door = layout.glass[0].polygon_xy
    op = layout.openings[0].polygon_xy
    dc = float(door[:, 0].mean())
    oc = float(op[:, 0].mean())
    wy = layout.wall_y
    keys = np.array([
        (dc, wy - 3.3, -55.0),
        (dc + 0.6, wy - 2.6, 20.0),
        (dc + 1.8, wy - 2.0, 5.0),
        (oc - 0.5, wy - 1.6, -35.0),
        (oc, wy - 0.9, 0.0),
        (oc, wy + 0.8, -10.0),
        (oc - 0.6, wy + 1.8, -90.0),
        (dc + 1.2, wy + 2.2, -135.0),
        (dc + 0.4, wy + 2.8, -170.0),
    ])
    jitter = np.column_stack([rng.uniform(-0.08, 0.08, (len(keys), 2)), rng.uniform(-5, 5, len(keys))])
    jitter[[4, 5], 0] = 0.0  # stay centred in the opening
    keys = keys + jitter
    keys[:, 2] = np.radians(keys[:, 2])
    return keys


def _trajectory(keys: _F64, n: int) -> _F64:
    """n poses (x, y, yaw) spread along the waypoints by distance + turn (1 m ~ 1 rad)."""
    seg = np.hypot(np.diff(keys[:, 0]), np.diff(keys[:, 1])) + np.abs(np.diff(keys[:, 2]))
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.linspace(0.0, cum[-1], n) if n > 1 else np.array([0.0])
    return np.column_stack([np.interp(s, cum, keys[:, k]) for k in range(3)])


def _pose(x: float, y: float, yaw: float, height: float, pitch_deg: float) -> tuple[_F64, _F64, _F64]:
    """Generator-frame (cam_pos, r_wc) and the world ``T_world_camera`` (4, 4)."""
    flip = np.diag([1.0, -1.0, 1.0])  # camera (y down) -> generator (y up)
    r_wc = rot_y(yaw) @ rot_x(-math.radians(pitch_deg)) @ flip
    cam = np.array([x, height, y])
    t = np.eye(4)
    t[:3, :3] = _SWAP_YZ @ r_wc
    t[:3, 3] = _SWAP_YZ @ cam
    return cam, r_wc, t


def _glass_counts(scene: Scene, poses: list[tuple[_F64, _F64]]) -> npt.NDArray[np.int64]:
    """Glass pixels in view per frame, counted on a quarter-size image (cheap, and the same
    count for the same seed and walk)."""
    intr = scene.intr
    w, h = max(12, intr.width // 4), max(12, intr.height // 4)
    sx, sy = w / intr.width, h / intr.height
    small = Intrinsics(fx=intr.fx * sx, fy=intr.fy * sy, cx=(intr.cx + 0.5) * sx - 0.5,
                       cy=(intr.cy + 0.5) * sy - 0.5, width=w, height=h)
    return np.array([int((render_geometry(replace(scene, cam_pos=c, r_wc=r), small).glass >= 0).sum())
                     for c, r in poses], dtype=np.int64)


def failing_frames(counts: npt.ArrayLike, k: int) -> npt.NDArray[np.int64]:
    """Indices (sorted) of the ``k`` frames with the most glass pixels ``counts`` (N,), ties
    to the earlier frame; frames without glass are never chosen (a prior cannot see through
    glass that is not there)."""
    c = np.asarray(counts, dtype=np.int64).reshape(-1)
    order = np.argsort(-c, kind="stable")[:max(0, int(k))]
    return np.sort(order[c[order] > 0])


def generate_sequence(seed: int, *, frames: int, config: SequenceConfig = SequenceConfig(),
                      stem_prefix: str = "frame_") -> SyntheticSequence:
    """Render a walk of ``frames`` frames through a glass lobby, deterministic in ``seed``
    and ``config``. Stems are ``<stem_prefix><i:04d>``; timestamps i / fps seconds."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise GlassReconError(f"generate_sequence: seed must be a non-negative integer, got {seed!r}")
    if isinstance(frames, bool) or not isinstance(frames, int) or not 1 <= frames <= 100_000:
        raise GlassReconError(f"generate_sequence: frames must be an integer in [1, 100000], got {frames!r}")
    root = np.random.SeedSequence(int(seed))
    s_scene, s_path, s_frames = root.spawn(3)
    scene, layout = _lobby(np.random.default_rng(s_scene), config)
    path_rng = np.random.default_rng(s_path)
    poses = _trajectory(_keyframes(layout, path_rng), frames)
    heights = config.camera_height_m + path_rng.uniform(-0.03, 0.03, frames)
    pitches = -8.0 + path_rng.uniform(-2.0, 2.0, frames)
    n_panes = len(scene.panes)
    width = max(4, len(str(frames - 1)))
    views = [_pose(float(poses[i, 0]), float(poses[i, 1]), float(poses[i, 2]), float(heights[i]),
                   float(pitches[i])) for i in range(frames)]
    fail: set[int] = set()
    if config.prior_failures:
        fail = set(failing_frames(_glass_counts(scene, [(c, r) for c, r, _ in views]),
                                  config.prior_failures).tolist())
    out = []
    for i, child in enumerate(s_frames.spawn(frames)):
        rng = np.random.default_rng(child)
        cam, r_wc, t_wc = views[i]
        view = replace(scene, cam_pos=cam, r_wc=r_wc)
        geo = render_geometry(view, scene.intr)
        sensor = sensor_depth(geo, view, rng, config.noise, config.depth_scale)
        rgb = render_rgb(view, geo, rng, config.noise)
        mask, ids = mask_ids(geo.glass, n_panes)
        true = geo.t.astype(np.float32)
        gt = glass_ground_truth(sensor, mask, scene.intr,
                                {ids[k]: Plane(*camera_plane(p, view)) for k, p in enumerate(view.panes)})
        p_depth, _, _ = make_prior(geo.t, geo.behind_t, geo.glass, n_panes, config.prior_quality, "depth",
                                    rng, fail_glass=i in fail)
        p_disp, _, _ = make_prior(geo.t, geo.behind_t, geo.glass, n_panes, config.prior_quality,
                                   "disparity", rng, fail_glass=i in fail)
        sample = Sample(stem=f"{stem_prefix}{i:0{width}d}", rgb=rgb, depth_m=sensor, mask=mask,
                        intrinsics=scene.intr, depth_scale=float(config.depth_scale), gt_depth_m=gt)
        out.append(SyntheticFrame(sample, true, p_depth, p_disp, t_wc, i / float(config.fps),
                                  prior_failure=i in fail))
    return SyntheticSequence(frames=tuple(out), layout=layout)


# ---------------------------------------------------------------- writing / reading


def write_synthetic_sequence(
    out: str | Path,
    *,
    frames: int,
    seed: int,
    config: SequenceConfig = SequenceConfig(),
    on_progress: Callable[[int, int], None] | None = None,
) -> SyntheticSequence:
    """Generate a sequence (:func:`generate_sequence`) and write it into folder ``out``:
    the frames in the GlassRecon layout, priors ``synthetic-depth`` (depth) and
    ``synthetic-disparity`` (disparity), poses as TUM ``groundtruth.txt`` with ``rgb.txt``,
    and :data:`LAYOUT_FILE`. on_progress(done, frames) after each frame written.
    Same arguments, same files."""
    seq = generate_sequence(seed, frames=frames, config=config)
    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    extra: dict[str, Any] = {"generator": "glassrecon_core.synthetic.lobby", "seed": int(seed),
                             "prior_quality": config.prior_quality}
    if config.prior_failures:  # which frames' priors see through the glass (for benchmarks)
        extra["prior_failures"] = [f.sample.stem for f in seq.frames if f.prior_failure]
    write_prior_info(root, PriorInfo(name=DEPTH_PRIOR_NAME, space="depth", model="synthetic", extra=extra))
    write_prior_info(root, PriorInfo(name=DISPARITY_PRIOR_NAME, space="disparity", model="synthetic",
                                     extra=extra))
    for i, fr in enumerate(seq.frames):
        write_sample(root, fr.sample)
        write_prior(root, DEPTH_PRIOR_NAME, fr.sample.stem, fr.prior_depth)
        write_prior(root, DISPARITY_PRIOR_NAME, fr.sample.stem, fr.prior_disparity)
        if on_progress is not None:
            on_progress(i + 1, len(seq.frames))
    write_poses(root, [f.sample.stem for f in seq.frames], np.stack([f.T_world_camera for f in seq.frames]),
                timestamps=[f.timestamp_s for f in seq.frames], fmt="tum")
    write_json(root / LAYOUT_FILE, seq.layout.to_json())
    return seq


def load_layout(root: str | Path) -> NavLayout:
    """Read ``root/nav_scene.json`` (or a layout file path) written by
    :func:`write_synthetic_sequence`."""
    p = Path(root)
    if p.is_dir():
        p = p / LAYOUT_FILE
    if not p.exists():
        raise DatasetError(f"{p}: navigation layout not found")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{p}: unreadable layout ({exc})") from None
    return NavLayout.from_json(data, where=str(p))

