"""Fuse RGB-D frames into a world map and a 2-D occupancy grid (ROS ``map_server`` format).

Fusion is Open3D's TSDF integration with its tensor ``VoxelBlockGrid`` (hashed voxel
blocks, CPU or CUDA), imported only when used. (Open3D 0.20's legacy ScalableTSDFVolume
integrates nothing in our tests and is deprecated upstream, so it is not offered.) The
fused surface is exported as a PLY mesh or point cloud (world frame, meters).

The occupancy grid is built from a height band above the floor:

- **occupied**: a cell holding at least ``min_points`` fused surface points (the TSDF's
  zero crossing) whose height lies in the band;
- **free**: a cell not occupied that some ray crossed inside the band before its return
  (rays from every frame, one per ``ray_stride`` pixels; a reading beyond ``max_depth_m``
  clears up to ``max_depth_m``; a pixel without a reading clears nothing);
- **unknown**: everything else.

So glass whose depth reads *through* it (a sensor's see-through return) leaves its cells
free, glass with no return leaves them unknown, and glass with a corrected depth on its
plane makes them occupied.

With a per-pixel uncertainty (``FusedMap.integrate(..., sigma_m=...)``: the one-sigma
uncertainty of the corrected depth, ``uncertainty/<stem>.npy`` of ``correct``) only the
samples at or under the map's cut (:func:`max_sigma_for`: max(resolution, robot radius) /
2) are evidence: fused into the TSDF and carving free space. A sample over the cut is not
fused and clears nothing; the cells its ray and return touch that end up neither
occupied nor free are **unknown because uncertain** (``OccupancyGrid.uncertain``): unknown
(-1) like any other unknown cell, never free.

Map frame: the world frame turned so that ``up`` is +z (``up="+z"``: the world frame
itself; x, y of the grid are world x, y). Grid ``data`` is (H, W) int8 with the values
of ``nav_msgs/OccupancyGrid`` (-1 unknown, 0 free, 100 occupied) in *image* order: row 0
is the top of the PGM (largest y). ``origin`` is the map-frame pose (x, y, yaw) of the
lower-left corner of the lower-left cell, as ``map_server`` defines it.

File format (``write_occupancy_map``): ``map.pgm`` (binary P5, 0 = occupied, 254 = free,
205 = unknown, as ``map_saver`` writes) and ``map.yaml`` with ``image``, ``resolution``,
``origin [x, y, yaw]``, ``negate 0``, ``occupied_thresh 0.65``, ``free_thresh 0.196``,
``mode trinary``. :func:`load_occupancy_map` reads it back with map_server's rule
(negate 0: p = (255 - value) / 255; occupied if p > occupied_thresh, free if
p < free_thresh, else unknown).
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
import numpy.typing as npt

from glassrecon_core.camera import Intrinsics, pixel_rays
from glassrecon_core.errors import DatasetError, GlassReconError
from glassrecon_core.io.dataset import atomic_write, create_temp

from .evidence import (
    UNCERTAIN_CELLS,
    max_sigma_for,
    read_uncertain_cells,
    write_uncertain_cells,
)
from .open3d_env import (
    OPEN3D_SYSTEM_LIBRARIES,
    missing_system_library,
    o3d_message,
    open3d_load_error,
    require_open3d,
)
from .uncertainty import UNCERTAINTY_DIR, read_uncertainty, read_uncertainty_file

__all__ = [
    "COLOURS",
    "FREE",
    "FREE_THRESH",
    "OCCUPIED",
    "OCCUPIED_THRESH",
    "PGM_FREE",
    "PGM_OCCUPIED",
    "PGM_UNKNOWN",
    "UNCERTAINTY_DIR",
    "UNCERTAIN_CELLS",
    "UNKNOWN",
    "OPEN3D_SYSTEM_LIBRARIES",
    "FusedMap",
    "MapError",
    "OccupancyGrid",
    "UpAxis",
    "drop_depth_edges",
    "estimate_floor",
    "load_occupancy_map",
    "max_sigma_for",
    "missing_system_library",
    "occupancy_grid",
    "read_uncertain_cells",
    "read_uncertainty",
    "read_uncertainty_file",
    "open3d_load_error",
    "render_occupancy",
    "require_open3d",
    "up_rotation",
    "write_occupancy_map",
    "write_uncertain_cells",
]

UpAxis = Literal["+z", "-z", "+y", "-y", "+x", "-x"]
PlyKind = Literal["mesh", "points"]

#: nav_msgs/OccupancyGrid cell values.
UNKNOWN, FREE, OCCUPIED = -1, 0, 100
#: PGM values written (map_saver's trinary convention).
PGM_OCCUPIED, PGM_FREE, PGM_UNKNOWN = 0, 254, 205
#: Thresholds written in map.yaml (map_server's defaults).
OCCUPIED_THRESH = 0.65
FREE_THRESH = 0.196

_F32 = npt.NDArray[np.float32]
_F64 = npt.NDArray[np.float64]
#: Largest grid side, cells: a map beyond it is refused (a stray far point, a bad pose).
_MAX_CELLS_SIDE = 8192


class MapError(GlassReconError):
    """Mapping inputs are inconsistent (shapes, poses) or the map is empty."""


def up_rotation(up: UpAxis) -> _F64:
    """R_map_world (3, 3) float64: rows are the map's x, y and up axes in world
    coordinates (right-handed), so map = R @ world."""
    rows: dict[str, tuple[tuple[float, float, float], ...]] = {
        "+z": ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
        "-z": ((1, 0, 0), (0, -1, 0), (0, 0, -1)),
        "+y": ((1, 0, 0), (0, 0, -1), (0, 1, 0)),
        "-y": ((1, 0, 0), (0, 0, 1), (0, -1, 0)),
        "+x": ((0, 1, 0), (0, 0, 1), (1, 0, 0)),
        "-x": ((0, 0, 1), (0, 1, 0), (-1, 0, 0)),
    }
    if up not in rows:
        raise GlassReconError(f"up axis must be one of {', '.join(rows)}, got {up!r}")
    return np.array(rows[up], dtype=np.float64)


# ---------------------------------------------------------------- fusion


@dataclass
class _Rays:
    origin: _F64  # (3,) world
    ends: _F32  # (M, 3) world ray ends (the return, or max depth along the ray)
    hit: npt.NDArray[np.bool_]  # (M,) True where the end is a return
    certain: npt.NDArray[np.bool_]  # (M,) False where the sample's sigma is over the map's cut


class FusedMap:
    """A TSDF map being built frame by frame (mutable; not thread-safe).

    voxel_m: TSDF voxel size, meters. trunc_m: truncation distance, meters (default
    4 voxels). max_depth_m: depths beyond this are not integrated, meters (they still
    clear space up to it). device: Open3D device (``CPU:0``, ``CUDA:0``).
    min_weight: surface voxels need an accumulated weight above this (1.0: seen in at
    least two frames) to count. edge_jump_rel: a pixel whose depth differs from one of
    its 8 neighbours by more than this fraction of its depth is dropped before fusion
    (flying pixels: a prior's blurred depth edges, a sensor's mixed returns); None keeps
    every pixel. ray_budget: about this many pixels per frame are kept for free-space
    carving. max_sigma_m: the uncertainty cut, meters (default :func:`max_sigma_for` of a
    0.05 m grid): a pixel whose ``sigma_m`` (see :meth:`integrate`) is above it is left out
    of the TSDF and its ray clears nothing; it only marks the cells it saw as
    unknown-because-uncertain (:attr:`OccupancyGrid.uncertain`). Open3D's TSDF takes no
    per-pixel weights, so this cut is the weighting: 1 at or under the cut, 0 above it.
    """

    def __init__(self, *, voxel_m: float = 0.02, trunc_m: float | None = None, max_depth_m: float = 5.0,
                 device: str = "CPU:0", min_weight: float = 1.0, edge_jump_rel: float | None = 0.1,
                 ray_budget: int = 4800, max_sigma_m: float | None = None) -> None:
        if not (isinstance(voxel_m, int | float) and math.isfinite(voxel_m) and 0.002 <= voxel_m <= 1.0):
            raise MapError(f"voxel size must be in [0.002, 1] m, got {voxel_m!r}")
        trunc = 4.0 * voxel_m if trunc_m is None else trunc_m
        if not (math.isfinite(trunc) and trunc >= voxel_m):
            raise MapError(f"truncation must be at least one voxel ({voxel_m} m), got {trunc!r}")
        if not (math.isfinite(max_depth_m) and max_depth_m > 0):
            raise MapError(f"max depth must be positive, got {max_depth_m!r}")
        if not (isinstance(min_weight, int | float) and math.isfinite(min_weight) and min_weight >= 0):
            raise MapError(f"min_weight must be >= 0, got {min_weight!r}")
        if edge_jump_rel is not None and not (math.isfinite(edge_jump_rel) and edge_jump_rel > 0):
            raise MapError(f"edge_jump_rel must be positive or None, got {edge_jump_rel!r}")
        if isinstance(ray_budget, bool) or not isinstance(ray_budget, int) or ray_budget < 1:
            raise MapError(f"ray budget must be a positive integer, got {ray_budget!r}")
        cut = max_sigma_for(0.05) if max_sigma_m is None else max_sigma_m
        if not (isinstance(cut, int | float) and math.isfinite(cut) and cut > 0):
            raise MapError(f"the uncertainty cut must be a positive number of meters, got {max_sigma_m!r}")
        self.max_sigma_m = float(cut)
        #: pixels with depth given to :meth:`integrate` with a sigma map, and those over the cut
        self.sigma_pixels = [0, 0]
        self._fused_any = False  # Open3D cannot extract from a grid that never took a pixel
        self.voxel_m = float(voxel_m)
        self.trunc_m = float(trunc)
        self.max_depth_m = float(max_depth_m)
        self.device = device
        self.min_weight = float(min_weight)
        self.edge_jump_rel = edge_jump_rel
        self.ray_budget = ray_budget
        self._o3d = require_open3d()
        self._rays: list[_Rays] = []
        self._cloud: tuple[_F64, _F64, _F32 | None] | None = None
        o3d = self._o3d
        o3c = o3d.core
        try:
            self._dev = o3c.Device(device)
        except RuntimeError as exc:
            raise MapError(f"Open3D device {device!r} is not available ({o3d_message(exc)})") from None
        if self._dev.get_type() == o3c.Device.DeviceType.CUDA and not o3c.cuda.is_available():
            raise MapError(f"Open3D device {device!r} is not available: this Open3D has no CUDA "
                           "(an open3d-cpu build) or sees no GPU; use CPU:0")
        # colour is always stored: Open3D 0.20 fails to extract an empty cloud without it
        try:
            self._vol = o3d.t.geometry.VoxelBlockGrid(
                attr_names=("tsdf", "weight", "color"), attr_dtypes=(o3c.float32,) * 3,
                attr_channels=((1), (1), (3)), voxel_size=self.voxel_m,
                block_resolution=8, block_count=20000, device=self._dev)
        except RuntimeError as exc:  # e.g. "Unimplemented device"
            raise MapError(f"Open3D device {device!r} cannot hold the map ({o3d_message(exc)})") from None

    @property
    def n_frames(self) -> int:
        """Frames integrated so far."""
        return len(self._rays)

    @property
    def camera_positions(self) -> _F64:
        """(N, 3) float64 world positions of the integrated cameras, meters."""
        if not self._rays:
            return np.zeros((0, 3))
        return np.stack([r.origin for r in self._rays])

    def integrate(
        self,
        depth_m: npt.NDArray[np.floating[Any]],
        intrinsics: Intrinsics,
        T_world_camera: npt.ArrayLike,  # noqa: N803
        *,
        rgb: npt.NDArray[np.uint8] | None = None,
        sigma_m: npt.NDArray[np.floating[Any]] | None = None,
    ) -> None:
        """Integrate one frame: depth_m (H, W) float meters (0 / non-finite = none),
        intrinsics of that size, T_world_camera (4, 4) camera -> world, rgb (H, W, 3)
        uint8 or None (grey), sigma_m (H, W) float meters, the depth's one-sigma
        uncertainty, or None (every pixel certain): pixels above ``max_sigma_m`` are not
        fused and clear nothing."""
        d = np.asarray(depth_m, dtype=np.float32)
        if d.shape != intrinsics.shape:
            raise MapError(f"depth is {d.shape[-1]}x{d.shape[0]} but intrinsics are "
                           f"{intrinsics.width}x{intrinsics.height}")
        t = np.asarray(T_world_camera, dtype=np.float64)
        if t.shape != (4, 4) or not np.isfinite(t).all():
            raise MapError(f"T_world_camera must be a finite 4x4 matrix, got shape {t.shape}")
        d = np.where(np.isfinite(d) & (d > 0), d, 0.0).astype(np.float32)
        if self.edge_jump_rel is not None:
            d = drop_depth_edges(d, self.edge_jump_rel)
        certain = np.ones(d.shape, dtype=bool)
        if sigma_m is not None:
            s = np.asarray(sigma_m, dtype=np.float32)
            if s.shape != d.shape:
                raise MapError(f"uncertainty has shape {s.shape} but depth is {d.shape[1]}x{d.shape[0]}")
            if not np.isfinite(s).all() or (s < 0).any():
                raise MapError("uncertainty must be finite and >= 0 meters")
            certain = s <= np.float32(self.max_sigma_m)
            self.sigma_pixels[0] += int((d > 0).sum())
            self.sigma_pixels[1] += int(((d > 0) & ~certain).sum())
        rays = self._frame_rays(d, intrinsics, t, certain)
        d = np.where(certain, d, np.float32(0.0)).astype(np.float32)
        if rgb is None:
            rgb = np.full((*d.shape, 3), 128, dtype=np.uint8)
        elif rgb.shape != (*d.shape, 3):
            raise MapError(f"rgb is {rgb.shape} but depth is {d.shape}")
        t_cw = np.linalg.inv(t)
        o3d = self._o3d
        o3c = o3d.core
        dt = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(d))).to(self._dev)
        ct = o3d.t.geometry.Image(o3c.Tensor(
            np.ascontiguousarray(rgb.astype(np.float32) / np.float32(255.0)))).to(self._dev)
        kk = o3c.Tensor(intrinsics.K, o3c.float64)
        ee = o3c.Tensor(t_cw, o3c.float64)
        mult = self.trunc_m / self.voxel_m
        if (d > 0).any():
            self._fused_any = True
            coords = self._vol.compute_unique_block_coordinates(
                dt, kk, ee, depth_scale=1.0, depth_max=self.max_depth_m, trunc_voxel_multiplier=mult)
            self._vol.integrate(coords, dt, ct, kk, kk, ee, depth_scale=1.0, depth_max=self.max_depth_m,
                                trunc_voxel_multiplier=mult)
        self._rays.append(rays)
        self._cloud = None

    def _frame_rays(self, d: _F32, intr: Intrinsics, t: _F64, certain: npt.NDArray[np.bool_]) -> _Rays:
        h, w = d.shape
        stride = max(1, int(round(math.sqrt(h * w / self.ray_budget))))
        vv, uu = np.mgrid[stride // 2:h:stride, stride // 2:w:stride]
        z = d[vv, uu].ravel()
        ok = z > 0
        sure = certain[vv, uu].ravel()[ok]
        rays = pixel_rays(intr, uu.ravel()[ok], vv.ravel()[ok])
        z = z[ok].astype(np.float64)
        hit = z <= self.max_depth_m
        zc = np.minimum(z, self.max_depth_m)
        pc = rays * zc[:, None]
        pw = pc @ t[:3, :3].T + t[:3, 3]
        return _Rays(origin=t[:3, 3].copy(), ends=pw.astype(np.float32), hit=hit, certain=sure)

    def surface_points(self) -> tuple[_F64, _F64, _F32 | None]:
        """Fused surface points (N, 3) float64 meters (world), their normals (N, 3)
        float64 (zeros when Open3D gives none) and colours (N, 3) float32 in [0, 1] or
        None."""
        if self._cloud is not None:
            return self._cloud
        if not self._fused_any:  # every pixel was over the uncertainty cut (or no depth)
            self._cloud = (np.zeros((0, 3)), np.zeros((0, 3)), None)
            return self._cloud
        pcd = self._vol.extract_point_cloud(weight_threshold=self.min_weight).to_legacy()
        pts = np.asarray(pcd.points, dtype=np.float64).reshape(-1, 3)
        nrm = np.asarray(pcd.normals, dtype=np.float64).reshape(-1, 3)
        if nrm.shape != pts.shape:
            nrm = np.zeros_like(pts)
        col = np.asarray(pcd.colors, dtype=np.float32).reshape(-1, 3) if pcd.has_colors() else None
        self._cloud = (pts, nrm, col)
        return self._cloud

    def write_ply(self, path: str | Path, *, kind: PlyKind = "mesh") -> Path:
        """Write the fused ``mesh`` (triangles) or ``points`` as PLY (binary, world frame,
        meters), atomically. Returns the path."""
        o3d = self._o3d
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        if kind == "mesh":
            geom = self._vol.extract_triangle_mesh(weight_threshold=self.min_weight).to_legacy()
            geom.compute_vertex_normals()
        elif kind == "points":
            geom = self._vol.extract_point_cloud(weight_threshold=self.min_weight).to_legacy()
        else:
            raise MapError(f"PLY kind must be mesh or points, got {kind!r}")
        fd, tmp_path = create_temp(p, suffix=".tmp.ply")  # the mode open() gives, not 0600
        os.close(fd)
        tmp = str(tmp_path)
        try:
            ok = (o3d.io.write_triangle_mesh(tmp, geom) if kind == "mesh"
                  else o3d.io.write_point_cloud(tmp, geom))
            if not ok:
                raise MapError(f"{p}: Open3D could not write the PLY")
            os.replace(tmp, p)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        return p


def drop_depth_edges(depth_m: npt.NDArray[np.float32], jump_rel: float) -> npt.NDArray[np.float32]:
    """depth_m (H, W) float32 meters (0 = none) with 0 wherever a valid 8-neighbour's depth
    differs by more than ``jump_rel`` times the pixel's depth (the pixels on both sides of
    a depth discontinuity, where smeared depth floats in mid-air)."""
    d = np.asarray(depth_m, dtype=np.float32)
    valid = d > 0
    big = np.where(valid, d, np.float32(0.0))
    kernel = np.ones((3, 3), np.uint8)
    hi = cv2.dilate(big, kernel)  # largest valid neighbour (0 where none)
    lo = -cv2.dilate(np.where(valid, -d, np.float32(-1e9)), kernel)  # smallest valid neighbour
    thr = np.float32(jump_rel) * d
    edge = valid & (((hi - d) > thr) | ((d - lo) > thr))
    return np.where(edge, np.float32(0.0), d).astype(np.float32)


# ---------------------------------------------------------------- occupancy grid


@dataclass(frozen=True)
class OccupancyGrid:
    """A 2-D occupancy grid (see the module docstring for frames and values).

    data: (H, W) int8, -1 unknown, 0 free, 100 occupied; row 0 = top (largest y).
    resolution_m: cell side, meters. origin: (x, y, yaw) of the lower-left corner of the
    lower-left cell, meters / radians (map frame). info: free-form provenance (written
    to map_info.json by the CLI, not to map.yaml). uncertain: (H, W) bool, the unknown
    cells whose only evidence was depth over the uncertainty cut (None: not known, e.g. a
    map read from its files alone); they are unknown in ``data`` like any other.
    """

    data: npt.NDArray[np.int8]
    resolution_m: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    info: dict[str, Any] = field(default_factory=dict, compare=False)
    uncertain: npt.NDArray[np.bool_] | None = field(default=None, compare=False)

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.data.shape[0]), int(self.data.shape[1]))

    @property
    def occupied(self) -> npt.NDArray[np.bool_]:
        return self.data == OCCUPIED

    @property
    def free(self) -> npt.NDArray[np.bool_]:
        return self.data == FREE

    @property
    def unknown(self) -> npt.NDArray[np.bool_]:
        return (self.data != OCCUPIED) & (self.data != FREE)

    def cell_of(self, x: npt.ArrayLike,
                y: npt.ArrayLike) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """(row, col) int64 arrays of the cells holding map points (x, y), meters (may lie
        outside the grid: check with :meth:`inside`)."""
        ox, oy, yaw = self.origin
        dx = np.asarray(x, dtype=np.float64) - ox
        dy = np.asarray(y, dtype=np.float64) - oy
        c, s = math.cos(yaw), math.sin(yaw)
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        col = np.floor(lx / self.resolution_m).astype(np.int64)
        row = self.shape[0] - 1 - np.floor(ly / self.resolution_m).astype(np.int64)
        return row, col

    def center_of(self, row: npt.ArrayLike, col: npt.ArrayLike) -> tuple[_F64, _F64]:
        """Map coordinates (x, y) float64 meters of cell centres (row, col)."""
        ox, oy, yaw = self.origin
        lx = (np.asarray(col, dtype=np.float64) + 0.5) * self.resolution_m
        ly = (self.shape[0] - 1 - np.asarray(row, dtype=np.float64) + 0.5) * self.resolution_m
        c, s = math.cos(yaw), math.sin(yaw)
        return ox + c * lx - s * ly, oy + s * lx + c * ly

    def inside(self, row: npt.ArrayLike, col: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        r, c = np.asarray(row), np.asarray(col)
        return (r >= 0) & (r < self.shape[0]) & (c >= 0) & (c < self.shape[1])

    def polygon_cells(self, polygon_xy: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """(H, W) bool: cells whose centre lies in (or whose area is crossed by) the
        polygon (N, 2) map-frame meters, rasterised with OpenCV (filled, with its outline)."""
        poly = np.asarray(polygon_xy, dtype=np.float64).reshape(-1, 2)
        r, c = self.cell_of(poly[:, 0], poly[:, 1])
        img = np.zeros(self.shape, dtype=np.uint8)
        pts = np.stack([c, r], axis=1).astype(np.int32).reshape(-1, 1, 2)
        cv2.fillPoly(img, [pts], 1)
        cv2.polylines(img, [pts], True, 1)
        return img.astype(bool)


def estimate_floor(points: npt.ArrayLike, normals: npt.ArrayLike, *, up: UpAxis = "+z",
                   below: float | None = None, bin_m: float = 0.02) -> float:
    """Height (along ``up``, meters) of the floor: the most populated ``bin_m`` slab of
    surface points (N, 3) whose normals (N, 3) are within ~25 degrees of vertical, among
    those below ``below`` (e.g. the lowest camera minus 0.3 m). Raises MapError if none."""
    r = up_rotation(up)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    h = p @ r[2]
    flat = np.abs(n @ r[2]) > 0.9
    sel = flat if below is None else flat & (h < below)
    if int(sel.sum()) < 50:
        raise MapError("cannot find the floor (too few horizontal surface points below the cameras); "
                       "give the floor height")
    hs = h[sel]
    lo = float(hs.min())
    idx = np.floor((hs - lo) / bin_m).astype(np.int64)
    counts = np.bincount(idx)
    k = int(np.argmax(counts))
    in_bin = hs[idx == k]
    return float(np.median(in_bin))


def occupancy_grid(
    fused: FusedMap,
    *,
    resolution_m: float = 0.05,
    band_m: tuple[float, float] = (0.1, 1.8),
    floor_z: float | Literal["auto"] = 0.0,
    up: UpAxis = "+z",
    min_points: int = 3,
    margin_m: float = 0.25,
    extent_xy: tuple[float, float, float, float] | None = None,
) -> OccupancyGrid:
    """The 2-D occupancy grid of ``fused`` from the height band ``band_m`` = (low, high)
    meters above the floor (``floor_z``: its height along ``up``, meters, or ``auto`` =
    :func:`estimate_floor`). See the module docstring for the rule. margin_m: unknown
    border around what was observed, meters. The extent covers what was observed, clipped
    to ``max_depth_m`` around the cameras, unless ``extent_xy`` = (x_min, y_min, x_max,
    y_max) map meters fixes it (so that maps of one sequence share one grid)."""
    if fused.n_frames == 0:
        raise MapError("no frames were integrated")
    if not (math.isfinite(resolution_m) and 0.005 <= resolution_m <= 2.0):
        raise MapError(f"grid resolution must be in [0.005, 2] m, got {resolution_m!r}")
    lo, hi = (float(v) for v in band_m)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise MapError(f"height band must be (low, high) with low < high, got {band_m!r}")
    if isinstance(min_points, bool) or not isinstance(min_points, int) or min_points < 1:
        raise MapError(f"min_points must be a positive integer, got {min_points!r}")
    r = up_rotation(up)
    pts, nrm, _ = fused.surface_points()
    cams = fused.camera_positions @ r.T
    if floor_z == "auto":
        fz = estimate_floor(pts, nrm, up=up, below=float(cams[:, 2].min()) - 0.3)
    elif isinstance(floor_z, int | float) and math.isfinite(floor_z):
        fz = float(floor_z)
    else:
        raise MapError(f"floor height must be a number or 'auto', got {floor_z!r}")
    zlo, zhi = fz + lo, fz + hi
    sp = pts @ r.T
    sp = sp[(sp[:, 2] >= zlo) & (sp[:, 2] <= zhi)]
    # extent: what was observed, within max depth of the cameras
    ends = [ray.ends.astype(np.float64) @ r.T for ray in fused._rays]
    allxy = np.concatenate([cams[:, :2], sp[:, :2], *[e[:, :2] for e in ends]], axis=0)
    reach = fused.max_depth_m
    if extent_xy is not None:
        ex = [float(v) for v in extent_xy]
        if len(ex) != 4 or not all(math.isfinite(v) for v in ex) or ex[0] >= ex[2] or ex[1] >= ex[3]:
            raise MapError(f"extent must be (x_min, y_min, x_max, y_max) with min < max, got {extent_xy!r}")
        bmin, bmax = np.array(ex[:2]), np.array(ex[2:])
    else:
        bmin = np.maximum(allxy.min(axis=0), cams[:, :2].min(axis=0) - reach) - margin_m
        bmax = np.minimum(allxy.max(axis=0), cams[:, :2].max(axis=0) + reach) + margin_m
    res = float(resolution_m)
    if extent_xy is not None:
        ox, oy = float(bmin[0]), float(bmin[1])
    else:
        ox, oy = math.floor(bmin[0] / res) * res, math.floor(bmin[1] / res) * res
    wc = max(1, int(math.ceil((bmax[0] - ox) / res - 1e-9)))
    hc = max(1, int(math.ceil((bmax[1] - oy) / res - 1e-9)))
    if max(wc, hc) > _MAX_CELLS_SIDE:
        raise MapError(f"the map would be {wc}x{hc} cells at {res} m; use a coarser resolution")
    n_cells = wc * hc

    def flat_index(xy: _F64) -> npt.NDArray[np.int64]:
        col = np.floor((xy[:, 0] - ox) / res).astype(np.int64)
        rfb = np.floor((xy[:, 1] - oy) / res).astype(np.int64)
        ok = (col >= 0) & (col < wc) & (rfb >= 0) & (rfb < hc)
        return ((hc - 1 - rfb) * wc + col)[ok]

    occ_count = np.bincount(flat_index(sp[:, :2]), minlength=n_cells)
    free_img = np.zeros((hc, wc), dtype=np.uint8)
    unsure_img = np.zeros((hc, wc), dtype=np.uint8)  # seen by samples over the uncertainty cut only
    sub = 16  # OpenCV fixed-point: 4 fractional bits
    for ray, e in zip(fused._rays, ends, strict=True):
        if e.shape[0] == 0:
            continue
        o = ray.origin @ r.T  # map-frame origin
        vec = e - o
        length = np.linalg.norm(vec, axis=1)
        u = vec / np.maximum(length, 1e-9)[:, None]
        # a certain ray stops short of its return; an uncertain one marks up to it, and its return
        stop = np.where(ray.hit & ray.certain, length - res, length)
        back = ray.hit & ~ray.certain & (e[:, 2] >= zlo) & (e[:, 2] <= zhi)
        if back.any():
            unsure_img.ravel()[flat_index(e[back, :2])] = 1
        # the part of each ray inside the height band: t in [t0, t1] (meters along it)
        dz = u[:, 2]
        flat = np.abs(dz) < 1e-9
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = np.where(flat, -np.inf, (zlo - o[2]) / np.where(flat, 1.0, dz))
            tb = np.where(flat, np.inf, (zhi - o[2]) / np.where(flat, 1.0, dz))
        inside = (o[2] >= zlo) & (o[2] <= zhi)
        t0 = np.where(flat, np.where(inside, 0.0, np.inf), np.maximum(0.0, np.minimum(ta, tb)))
        t1 = np.where(flat, np.where(inside, stop, -np.inf), np.minimum(stop, np.maximum(ta, tb)))
        ok = t1 > t0
        if not ok.any():
            continue
        p0 = o[:2] + t0[ok, None] * u[ok, :2]
        p1 = o[:2] + t1[ok, None] * u[ok, :2]
        seg = np.stack([p0, p1], axis=1)  # (S, 2, 2) map xy
        px = (seg[..., 0] - ox) / res - 0.5
        py = hc - (seg[..., 1] - oy) / res - 0.5
        fixed_f = np.clip(np.round(np.stack([px, py], axis=-1) * sub), -(2**20), 2**20)
        fixed = fixed_f.astype(np.int32).reshape(-1, 2, 1, 2)
        sure = ray.certain[ok]
        for img, pick in ((free_img, sure), (unsure_img, ~sure)):
            if pick.any():
                cv2.polylines(img, list(fixed[pick]), False, 1, thickness=1, lineType=cv2.LINE_8, shift=4)
    free_seen = free_img.ravel() > 0
    data = np.full(n_cells, UNKNOWN, dtype=np.int8)
    data[free_seen] = FREE
    data[occ_count >= min_points] = OCCUPIED
    uncertain = (data == UNKNOWN) & (unsure_img.ravel() > 0)
    info = {"floor_z": fz, "band_m": [lo, hi], "up": up, "min_points": min_points,
            "frames": fused.n_frames, "voxel_m": fused.voxel_m, "max_depth_m": fused.max_depth_m,
            "min_weight": fused.min_weight, "max_sigma_m": fused.max_sigma_m}
    return OccupancyGrid(data=data.reshape(hc, wc), resolution_m=res, origin=(ox, oy, 0.0), info=info,
                         uncertain=uncertain.reshape(hc, wc))


# ---------------------------------------------------------------- map_server files


def _pgm_bytes(img: npt.NDArray[np.uint8], comment: str) -> bytes:
    h, w = img.shape
    head = f"P5\n# {comment}\n{w} {h}\n255\n".encode("ascii")
    return head + np.ascontiguousarray(img, dtype=np.uint8).tobytes()


def write_occupancy_map(grid: OccupancyGrid, yaml_path: str | Path, *,
                        image: str | None = None) -> tuple[Path, Path]:
    """Write ``grid`` as a map_server map: the PGM (default: the YAML's name with .pgm)
    and the YAML next to it. Returns (pgm path, yaml path)."""
    yp = Path(yaml_path)
    name = image if image is not None else yp.with_suffix(".pgm").name
    if "/" in name or "\\" in name or not name:
        raise MapError(f"map image name must be a plain file name, got {name!r}")
    pgm = yp.parent / name
    img = np.full(grid.shape, PGM_UNKNOWN, dtype=np.uint8)
    img[grid.data == FREE] = PGM_FREE
    img[grid.data == OCCUPIED] = PGM_OCCUPIED
    with atomic_write(pgm) as f:
        f.write(_pgm_bytes(img, f"GlassRecon occupancy grid, {grid.resolution_m:g} m/cell"))
    ox, oy, yaw = grid.origin
    text = (
        f"image: {name}\n"
        f"resolution: {grid.resolution_m:.6f}\n"
        f"origin: [{ox:.6f}, {oy:.6f}, {yaw:.6f}]\n"
        "negate: 0\n"
        f"occupied_thresh: {OCCUPIED_THRESH}\n"
        f"free_thresh: {FREE_THRESH}\n"
        "mode: trinary\n"
    )
    with atomic_write(yp, "w") as f:
        f.write(text)
    return pgm, yp


_YAML_LINE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\s*:\s*(.*?)\s*$")


def _yaml_scalar(v: str) -> Any:
    if len(v) >= 2 and v[0] == v[-1] and v[0] in "'\"":
        return v[1:-1]
    low = v.lower()
    if low in ("true", "yes", "on"):
        return True
    if low in ("false", "no", "off"):
        return False
    try:
        return float(v) if any(ch in v for ch in ".eE") or low in (".inf", "-.inf") else int(v)
    except ValueError:
        return v


def _parse_map_yaml(text: str, where: str) -> dict[str, Any]:
    """The flat ``key: value`` YAML of a map (numbers, strings, ``[a, b, c]`` lists)."""
    out: dict[str, Any] = {}
    for no, raw in enumerate(text.splitlines(), start=1):
        line = raw.split(" #", 1)[0] if not raw.lstrip().startswith("#") else ""
        if not line.strip():
            continue
        m = _YAML_LINE.match(line.strip())
        if m is None:
            raise DatasetError(f"{where}:{no}: expected 'key: value', got {raw.strip()!r}")
        key, val = m.group(1), m.group(2)
        if val.startswith("["):
            if not val.endswith("]"):
                raise DatasetError(f"{where}:{no}: unterminated list for {key!r}")
            out[key] = [_yaml_scalar(x.strip()) for x in val[1:-1].split(",") if x.strip()]
        else:
            out[key] = _yaml_scalar(val)
    return out


def load_occupancy_map(yaml_path: str | Path) -> OccupancyGrid:
    """Read a map_server map (YAML + image) into an :class:`OccupancyGrid`.

    Keys: image (relative to the YAML's folder), resolution, origin [x, y, yaw],
    negate, occupied_thresh, free_thresh, mode (trinary [default], scale or raw). Pixel
    rule as map_server: the colour channels are averaged; p = (255 - value) / 255 (value
    / 255 when negate is 1); p > occupied_thresh: 100; p < free_thresh: 0; else -1
    (trinary), or 99 * (p - free) / (occupied - free) (scale; fully transparent: -1).
    raw: the value itself (values above 100: -1)."""
    yp = Path(yaml_path)
    try:
        text = yp.read_text(encoding="utf-8")
    except OSError as exc:
        raise DatasetError(f"{yp}: cannot read map YAML ({exc.strerror})") from None
    cfg = _parse_map_yaml(text, str(yp))
    for key in ("image", "resolution", "origin"):
        if key not in cfg:
            raise DatasetError(f"{yp}: missing '{key}'")
    res = cfg["resolution"]
    if not isinstance(res, int | float) or isinstance(res, bool) or not (math.isfinite(res) and res > 0):
        raise DatasetError(f"{yp}: resolution must be a positive number, got {res!r}")
    origin = cfg["origin"]
    if (not isinstance(origin, list) or len(origin) != 3
            or not all(isinstance(v, int | float) and math.isfinite(v) for v in origin)):
        raise DatasetError(f"{yp}: origin must be [x, y, yaw], got {origin!r}")
    negate = cfg.get("negate", 0)
    occ_t = cfg.get("occupied_thresh", OCCUPIED_THRESH)
    free_t = cfg.get("free_thresh", FREE_THRESH)
    mode = cfg.get("mode", "trinary")
    if negate not in (0, 1, True, False):
        raise DatasetError(f"{yp}: negate must be 0 or 1, got {negate!r}")
    if not (isinstance(occ_t, int | float) and isinstance(free_t, int | float) and 0 <= free_t <= occ_t <= 1):
        raise DatasetError(f"{yp}: need 0 <= free_thresh <= occupied_thresh <= 1, got {free_t!r}, {occ_t!r}")
    if mode not in ("trinary", "scale", "raw"):
        raise DatasetError(f"{yp}: mode must be trinary, scale or raw, got {mode!r}")
    img_path = Path(str(cfg["image"]))
    if not img_path.is_absolute():
        img_path = yp.parent / img_path
    img = cv2.imread(str(img_path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DatasetError(f"{img_path}: map image missing or unreadable (from {yp})")
    alpha = None
    if img.ndim == 3:
        if img.shape[2] == 4:
            alpha = img[..., 3]
            img = img[..., :3]
        value = img.astype(np.float64).mean(axis=2)
    else:
        value = img.astype(np.float64)
    if img.dtype == np.uint16:
        value = value / 257.0
    if negate:
        value = 255.0 - value
    if mode == "raw":
        v = np.round(value)
        data = np.where(v <= 100, v, UNKNOWN).astype(np.int8)
    else:
        p = (255.0 - value) / 255.0
        data = np.full(value.shape, UNKNOWN, dtype=np.int8)
        if mode == "scale":
            span = max(float(occ_t) - float(free_t), 1e-12)
            mid = np.round(99.0 * (p - float(free_t)) / span).astype(np.int64)
            data = np.clip(mid, 0, 99).astype(np.int8)
            if alpha is not None:
                data[alpha == 0] = UNKNOWN
        data[p > float(occ_t)] = OCCUPIED
        data[p < float(free_t)] = FREE
    info = {"yaml": str(yp), "image": str(img_path), "negate": int(bool(negate)), "mode": mode,
            "occupied_thresh": float(occ_t), "free_thresh": float(free_t)}
    return OccupancyGrid(data=data, resolution_m=float(res),
                         origin=(float(origin[0]), float(origin[1]), float(origin[2])), info=info)


# ---------------------------------------------------------------- drawing


#: RGB colours of the map drawings.
COLOURS: dict[str, tuple[int, int, int]] = {
    "free": (255, 255, 255), "unknown": (205, 205, 205), "uncertain": (150, 150, 150), "occupied": (0, 0, 0),
    "inflated": (250, 214, 214), "path": (220, 20, 20), "start": (20, 160, 40), "goal": (30, 80, 220),
    "glass": (0, 170, 200), "opening": (240, 150, 0),
}


def render_occupancy(grid: OccupancyGrid, *, scale: int = 4,
                     inflated: npt.NDArray[np.bool_] | None = None) -> npt.NDArray[np.uint8]:
    """RGB image (H * scale, W * scale, 3) uint8 of the grid: free white, unknown grey,
    unknown-because-uncertain (``grid.uncertain``) darker grey, occupied black;
    ``inflated`` (H, W) bool: free cells in it light red (too close to an obstacle for the
    robot)."""
    if isinstance(scale, bool) or not isinstance(scale, int) or not 1 <= scale <= 32:
        raise MapError(f"scale must be an integer in [1, 32], got {scale!r}")
    img = np.empty((*grid.shape, 3), dtype=np.uint8)
    img[...] = COLOURS["unknown"]
    if grid.uncertain is not None and grid.uncertain.shape == grid.shape:
        img[grid.uncertain & grid.unknown] = COLOURS["uncertain"]
    img[grid.free] = COLOURS["free"]
    if inflated is not None:
        img[inflated & grid.free] = COLOURS["inflated"]
    img[grid.occupied] = COLOURS["occupied"]
    if scale > 1:
        img = np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)
    return img
