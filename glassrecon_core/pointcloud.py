"""Point-cloud helpers for 3D views: a uniform downsampling to a point budget, colours by
error, and the polygon of a glass pane on its fitted plane.

Pure numpy (and OpenCV's convex hull). Frames and units: camera frame (x right, y down,
z forward), meters; pixels (u = column, v = row, centres at integers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from .camera import Intrinsics, pixel_rays
from .colormap import colorize
from .errors import GlassReconError
from .planes import Plane
from .rays import ray_plane_depth_pixels

__all__ = [
    "NO_REFERENCE_RGB",
    "PanePolygon",
    "budget_stride",
    "error_colors",
    "grid_select",
    "pane_polygon",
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
    # s^2 * budget >= n is necessary for an even spread; start there and step up.
    s = max(1, math.floor(math.sqrt(n / budget)))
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
    """TURBO colours of per-point errors: ``vmin_m`` (default 0) dark blue, ``vmax_m`` and
    beyond dark red.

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
