"""Point-cloud helpers for 3D views: a uniform downsampling to a point budget, colours by
error, and the polygon of a glass pane on its fitted plane.

Pure numpy (and OpenCV's convex hull). Frames and units: camera frame (x right, y down,
z forward), meters; pixels (u = column, v = row, centres at integers).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from .camera import Intrinsics, backproject, pixel_rays
from .conventions import gt_valid
from .errors import GlassReconError
from .evaluation.colormap import colorize
from .planes import Plane
from .rays import ray_plane_depth_pixels

__all__ = [
    "NO_REFERENCE_RGB",
    "Cloud",
    "PanePolygon",
    "budget_stride",
    "depth_cloud",
    "depth_to_point_cloud",
    "error_colors",
    "grid_select",
    "pane_polygon",
    "robust_bounds",
]

#: Colour (uint8 RGB) of points that have no reference to compute an error against.
NO_REFERENCE_RGB = (150, 150, 150)


def _check_mask(name: str, mask: npt.NDArray[Any]) -> npt.NDArray[np.bool_]:
    m = np.asarray(mask)
    if m.ndim != 2:
        raise GlassReconError(f"{name} must be an (H, W) mask, got shape {m.shape}")
    return m.astype(bool, copy=False)


def _grid_count(valid: npt.NDArray[np.bool_], stride: int) -> int:
    return int(np.count_nonzero(valid[::stride, ::stride]))


def budget_stride(valid: npt.NDArray[np.bool_], *, budget: int) -> int:
    """The smallest pixel-grid stride ``s`` (keep rows and columns ``0, s, 2s, ...``) that
    keeps at most ``budget`` of the ``valid`` pixels.

    valid: (H, W) bool, pixels that have a point. budget: most points kept, >= 1.
    Returns an int >= 1 (1 = every valid pixel fits). A stride, not a random subset:
    the kept points are spread evenly over the image and the same for every layer of a
    sample given the same stride.
    """
    if isinstance(budget, bool) or not isinstance(budget, int | np.integer) or budget < 1:
        raise GlassReconError(f"budget_stride: budget must be an integer >= 1, got {budget!r}")
    v = _check_mask("budget_stride: valid", valid)
    n = int(np.count_nonzero(v))
    if n <= budget:
        return 1
    # The kept count is not monotone in s for sparse masks (a larger grid can land on more
    # valid pixels), so scan up from 2: each count costs O(H W / s^2), the whole scan
    # O(H W) at most.
    s = 2
    limit = max(v.shape)
    while s < limit and _grid_count(v, s) > budget:
        s += 1
    return s


def grid_select(valid: npt.NDArray[np.bool_], *, stride: int) -> npt.NDArray[np.bool_]:
    """(H, W) bool: the ``valid`` pixels on the grid of rows and columns ``0, s, 2s, ...``
    (``s = stride`` >= 1)."""
    if isinstance(stride, bool) or not isinstance(stride, int | np.integer) or stride < 1:
        raise GlassReconError(f"grid_select: stride must be an integer >= 1, got {stride!r}")
    v = _check_mask("grid_select: valid", valid)
    out = np.zeros(v.shape, dtype=bool)
    out[::stride, ::stride] = v[::stride, ::stride]
    return out


def error_colors(
    error_m: npt.NDArray[np.floating[Any]],
    *,
    vmax_m: float,
    vmin_m: float = 0.0,
    valid: npt.NDArray[np.bool_] | None = None,
) -> npt.NDArray[np.uint8]:
    """Colours of per-point errors, the pages' colour map
    (:mod:`glassrecon_core.evaluation.colormap`: TURBO without its darkest blues):
    ``vmin_m`` (default 0) medium blue, visible on the 3D view's dark background, ``vmax_m``
    and beyond dark red.

    error_m: (N,) float, meters (e.g. |depth - GT|). valid: (N,) bool, points that have
    a reference (default: the finite errors); the others get :data:`NO_REFERENCE_RGB`.
    Returns (N, 3) uint8 RGB.
    """
    e = np.asarray(error_m, dtype=np.float32).reshape(-1)
    ok = np.isfinite(e)
    if valid is not None:
        m = np.asarray(valid, dtype=bool).reshape(-1)
        if m.shape != e.shape:
            raise GlassReconError(f"error_colors: valid has {m.size} entries but error_m has {e.size}")
        ok &= m
    if e.size == 0:
        return np.zeros((0, 3), dtype=np.uint8)
    rgb = colorize(e[None, :], vmin=vmin_m, vmax=vmax_m, valid=ok[None, :])[0]
    rgb[~ok] = NO_REFERENCE_RGB
    return np.ascontiguousarray(rgb)


@dataclass(frozen=True)
class Cloud:
    """Points of selected pixels of a depth map.

    points_m: (N, 3) float32, camera frame, meters. rgb: (N, 3) uint8 colours of the
    pixels. error_m: (N,) float32 |depth - reference|, meters; NaN where the reference has
    no valid depth (or none was given). pixels: (N, 2) int32 (u, v) of each point.
    """

    points_m: npt.NDArray[np.float32]
    rgb: npt.NDArray[np.uint8]
    error_m: npt.NDArray[np.float32]
    pixels: npt.NDArray[np.int32]

    @property
    def size(self) -> int:
        """Number of points N."""
        return int(self.points_m.shape[0])


def depth_cloud(
    depth_m: npt.NDArray[np.floating[Any]],
    intrinsics: Intrinsics,
    *,
    select: npt.NDArray[np.bool_],
    rgb: npt.NDArray[np.uint8] | None = None,
    reference_m: npt.NDArray[np.floating[Any]] | None = None,
) -> Cloud:
    """The points of the ``select`` pixels of a depth map, with colours and errors.

    depth_m: (H, W) float, meters (z-depth). select: (H, W) bool, pixels to keep; those
    with depth <= 0 or non-finite are dropped as well. rgb: (H, W, 3) uint8 (RGBA,
    or grey (H, W) / (H, W, 1), also), or None (grey). reference_m: (H, W) float, meters,
    e.g. the ground truth; valid where finite and > ``GT_VALID_MIN_M``. Points are in raster order.
    """
    d = np.asarray(depth_m)
    sel = _check_mask("depth_cloud: select", select)
    if d.shape != intrinsics.shape or sel.shape != intrinsics.shape:
        raise GlassReconError(
            f"depth_cloud: depth {d.shape}, select {sel.shape} and intrinsics "
            f"{intrinsics.shape} must have the same (H, W)"
        )
    points, valid = backproject(d, intrinsics)
    keep = sel & valid
    vv, uu = np.nonzero(keep)
    if rgb is None:
        colours = np.full((vv.size, 3), 180, dtype=np.uint8)
    else:
        img = np.asarray(rgb)
        if img.shape[:2] != d.shape:
            raise GlassReconError(f"depth_cloud: rgb {img.shape} and depth {d.shape} differ in size")
        if img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 1):  # grey: as RGB
            img = np.repeat(img.reshape(d.shape + (1,)), 3, axis=2)
        if img.ndim != 3 or img.shape[2] not in (3, 4):
            raise GlassReconError(
                f"depth_cloud: rgb must be (H, W), (H, W, 1), (H, W, 3) or (H, W, 4), got {img.shape}")
        colours = np.ascontiguousarray(img[vv, uu, :3], dtype=np.uint8)
    error = np.full(vv.size, np.nan, dtype=np.float32)
    if reference_m is not None:
        ref = np.asarray(reference_m, dtype=np.float32)
        if ref.shape != d.shape:
            raise GlassReconError(f"depth_cloud: reference {ref.shape} and depth {d.shape} differ")
        r = ref[vv, uu]
        ok = gt_valid(r)
        error[ok] = np.abs(d[vv, uu][ok].astype(np.float32) - r[ok])
    return Cloud(
        points_m=np.ascontiguousarray(points[vv, uu]),
        rgb=colours,
        error_m=error,
        pixels=np.stack([uu, vv], axis=1).astype(np.int32),
    )


def depth_to_point_cloud(
    depth_m: npt.NDArray[np.floating[Any]],
    intrinsics: Intrinsics,
    *,
    rgb: npt.NDArray[np.uint8] | None = None,
    stride: int = 1,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8]]:
    """Points and colours of every valid pixel on the grid of rows and columns
    ``0, stride, 2 stride, ...`` (uniform downsampling; :func:`depth_cloud` of that grid).

    depth_m: (H, W) float, meters (<= 0 or non-finite = invalid). rgb: (H, W, 3) uint8 or
    None (grey). Returns points (N, 3) float32 meters, camera frame (x right, y down, z
    forward), and colours (N, 3) uint8, in raster order.
    """
    if isinstance(stride, bool) or not isinstance(stride, int | np.integer) or stride < 1:
        raise GlassReconError(f"depth_to_point_cloud: stride must be an integer >= 1, got {stride!r}")
    grid = grid_select(np.ones(intrinsics.shape, dtype=bool), stride=stride)
    cloud = depth_cloud(depth_m, intrinsics, select=grid, rgb=rgb)
    return cloud.points_m, cloud.rgb


def robust_bounds(
    points_m: npt.NDArray[np.floating[Any]], *, percentiles: tuple[float, float] = (2.0, 98.0)
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Per-axis (lo, hi) percentiles of points (N, 3), meters: a box that ignores stray
    points. (0, 0, 0), (0, 0, 0) for no points."""
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    p = p[np.isfinite(p).all(axis=1)]
    if p.shape[0] == 0:
        return np.zeros(3), np.zeros(3)
    lo, hi = np.percentile(p, list(percentiles), axis=0)
    return lo, hi


@dataclass(frozen=True)
class PanePolygon:
    """A glass pane as a flat convex polygon on its plane.

    vertices_m: (K, 3) float32, camera frame, meters, in order around the polygon (every
    vertex on the plane). faces: (F, 3) uint32 triangle fan over the vertices (F = K - 2).
    Both are empty ((0, 3)) when no polygon could be made (empty mask, or the pane's rays
    miss the plane).
    """

    vertices_m: npt.NDArray[np.float32]
    faces: npt.NDArray[np.uint32]

    @property
    def empty(self) -> bool:
        """True when there is no polygon to draw."""
        return self.faces.shape[0] == 0

    @property
    def edges_m(self) -> npt.NDArray[np.float32]:
        """(K, 2, 3) float32 meters: the outline, vertex k to vertex k + 1 (and back to 0)."""
        v = self.vertices_m
        return np.ascontiguousarray(np.stack([v, np.roll(v, -1, axis=0)], axis=1))


def _empty_polygon() -> PanePolygon:
    return PanePolygon(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32))


def pane_polygon(plane: Plane, mask: npt.NDArray[np.bool_], intrinsics: Intrinsics) -> PanePolygon:
    """The pane ``mask`` cut out of ``plane``: the convex hull of the mask's pixel squares
    (pixel (u, v) covers [u - 0.5, u + 0.5] x [v - 0.5, v + 0.5]), each hull corner lifted
    to 3D where its ray meets the plane.

    mask: (H, W) bool, the pane's pixels. Corners whose ray is parallel to the plane or
    meets it behind the camera are dropped; fewer than 3 left (or an empty mask) gives an
    empty :class:`PanePolygon`.
    """
    m = _check_mask("pane_polygon: mask", mask)
    if m.shape != intrinsics.shape:
        raise GlassReconError(
            f"pane_polygon: mask is {m.shape[1]}x{m.shape[0]} but intrinsics are "
            f"{intrinsics.width}x{intrinsics.height}"
        )
    if not m.any():
        return _empty_polygon()
    # Hull of the pixel centres first (cheap), then of the four corners of its vertices.
    hull0 = cv2.convexHull(cv2.findNonZero(m.astype(np.uint8))).reshape(-1, 2).astype(np.float32)
    offsets = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]], dtype=np.float32)
    corners = (hull0[:, None, :] + offsets[None, :, :]).reshape(-1, 2)
    hull = cv2.convexHull(corners).reshape(-1, 2).astype(np.float64)
    z = ray_plane_depth_pixels(intrinsics, plane, hull[:, 0], hull[:, 1])
    keep = z > 0
    if int(keep.sum()) < 3:
        return _empty_polygon()
    pts = pixel_rays(intrinsics, hull[keep, 0], hull[keep, 1]) * z[keep, None]
    k = pts.shape[0]
    faces = np.stack(
        [np.zeros(k - 2, np.int64), np.arange(1, k - 1), np.arange(2, k)], axis=1
    ).astype(np.uint32)
    return PanePolygon(vertices_m=pts.astype(np.float32), faces=faces)
