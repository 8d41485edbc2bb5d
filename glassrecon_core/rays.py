"""Ray-plane intersection: z-depth of pixels on a plane (annotation pipeline, step iv).

Pixel (u, v) has ray r = K^-1 [u, v, 1]^T (z = 1), so the point on the ray at parameter
lambda has z-depth lambda. With the plane n . P + d = 0: lambda = -d / (n . r).
Degenerate cases give 0 (invalid), never inf, NaN or a negative depth: rays (nearly)
parallel to the plane, planes hit behind the camera (lambda <= 0), and (float32 maps)
depths beyond float32's range.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from . import tolerances as tol
from .camera import Intrinsics, pixel_rays
from .errors import GlassReconError
from .planes import Plane

__all__ = ["ray_plane_depth", "ray_plane_depth_pixels"]


def _depth_from_rays(rays: npt.NDArray[np.float64], plane: Plane) -> npt.NDArray[np.float64]:
    denom = rays @ plane.normal
    norms = np.linalg.norm(rays, axis=-1)
    ok = np.abs(denom) > tol.PARALLEL_EPS * norms
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.where(ok, -plane.offset / np.where(ok, denom, 1.0), 0.0)
    return np.where(np.isfinite(lam) & (lam > 0), lam, 0.0)


def ray_plane_depth_pixels(
    intrinsics: Intrinsics, plane: Plane, u: npt.ArrayLike, v: npt.ArrayLike
) -> npt.NDArray[np.float64]:
    """z-depth (N,) float64 meters where the rays of pixels (u, v) (N,) meet ``plane``;
    0 for parallel rays or hits behind the camera."""
    return _depth_from_rays(pixel_rays(intrinsics, u, v), plane)


def ray_plane_depth(
    intrinsics: Intrinsics,
    plane: Plane,
    *,
    mask: npt.NDArray[np.bool_] | None = None,
) -> npt.NDArray[np.float32]:
    """z-depth (H, W) float32 meters of every pixel in ``mask`` (H, W) bool (all pixels if
    None) on ``plane``; 0 outside the mask, for parallel rays and for hits behind the camera.
    """
    out = np.zeros(intrinsics.shape, dtype=np.float32)
    if mask is None:
        return _to_float32(_depth_from_rays(pixel_rays(intrinsics), plane))
    m = np.asarray(mask, dtype=bool)
    if m.shape != intrinsics.shape:
        raise GlassReconError(
            f"ray_plane_depth: mask is {m.shape[1] if m.ndim == 2 else '?'}x{m.shape[0]} "
            f"but intrinsics are {intrinsics.width}x{intrinsics.height}"
        )
    vv, uu = np.nonzero(m)
    out[vv, uu] = _to_float32(ray_plane_depth_pixels(intrinsics, plane, uu, vv))
    return out


def _to_float32(z: npt.NDArray[np.float64]) -> npt.NDArray[np.float32]:
    """float32 depths; one beyond float32's range (a far plane at a grazing angle) is 0
    (invalid), never inf."""
    with np.errstate(over="ignore"):
        z32 = z.astype(np.float32)
    z32[~np.isfinite(z32)] = 0.0
    return z32
