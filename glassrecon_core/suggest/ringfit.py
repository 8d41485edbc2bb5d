"""The ring plane of a suggestion: depth residuals along the rays, weighted MSAC with
local optimisation, its three-point hypotheses (:func:`~glassrecon_core.planes.planes_through`)
and least-squares refits (:func:`~glassrecon_core.planes.fit_plane`), so every plane is made
in planes.py; the mask's hull polygon and points along its sides. Used by :mod:`.frames`."""

from __future__ import annotations

import math

import cv2
import numpy as np
import numpy.typing as npt

from glassrecon_core import tolerances as tol
from glassrecon_core.errors import DegenerateGeometryError
from glassrecon_core.planes import Plane, fit_plane, planes_through

__all__ = ["depth_residual", "hull_polygon", "msac_plane", "refit_plane", "side_samples"]

_F64 = npt.NDArray[np.float64]
#: Extra MSAC cost of a ring point next to the glass that lies behind the plane.
_BEHIND_COST = 2.0
#: MSAC hypotheses refit on their inliers (local optimisation), best first.
_LO_TOP = 16


def refit_plane(points: _F64) -> Plane | None:
    """Least-squares plane (:func:`~glassrecon_core.planes.fit_plane`) through (N, 3)
    points, or None when they are too few or coincide (no collinearity test: a MSAC
    refit only needs a plane)."""
    if points.shape[0] < tol.MIN_PLANE_POINTS:
        return None
    try:
        return fit_plane(points, collinear_ratio=0.0).plane
    except DegenerateGeometryError:
        return None


def depth_residual(pts: _F64, rays: _F64, normal: _F64, offset: _F64 | float) -> _F64:
    """z-depth residual ``z - z_plane`` (meters) of points (N, 3) on rays (N, 3) (z = 1)
    against one plane (normal (3,)) or T planes (normals (T, 3), offsets (T,)): (N,) or
    (N, T). Positive = the point lies behind the plane. +inf where the ray does not meet
    the plane in front of the camera. The sensor errs along the ray, so this (not the
    point-to-plane distance, which vanishes for planes seen at a grazing angle) is what is
    compared with ``tau(z)``."""
    n = np.asarray(normal, dtype=np.float64)
    sd = pts @ n.T + offset
    nr = rays @ n.T
    hit = nr < -1e-9
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(hit, sd / np.where(hit, nr, -1.0), np.inf)


def msac_plane(pts: _F64, rays: _F64, tau: _F64, w: _F64, near: npt.NDArray[np.bool_],
          rng: np.random.Generator, iterations: int, max_points: int) -> Plane | None:
    """Best plane of weighted MSAC + local optimisation on (N, 3) points (on rays (N, 3)).
    Cost per point, e its depth residual: ``w * min((e / tau)^2, 1)``, plus
    ``_BEHIND_COST * w`` for a ``near`` point (next to the glass) lying behind the plane
    by more than tau: next to a pane there is its frame or an occluder in front of it,
    never a surface behind it."""
    n = pts.shape[0]
    if n > max_points:
        sel = np.sort(rng.choice(n, size=max_points, replace=False))
        pts, rays, tau, w, near = pts[sel], rays[sel], tau[sel], w[sel], near[sel]
        n = max_points
    half = iterations // 2
    prob = w / w.sum()
    idx = np.concatenate([rng.integers(0, n, size=(half, 3)),
                          rng.choice(n, size=(iterations - half, 3), p=prob)])
    nrm, off, good = planes_through(pts[idx[:, 0]], pts[idx[:, 1]], pts[idx[:, 2]])
    wn = w * near
    t2 = tau[:, None]

    def cost(e: _F64) -> _F64:
        with np.errstate(invalid="ignore"):
            c = (w[:, None] * np.minimum((e / t2) ** 2, 1.0)).sum(axis=0)
        return np.asarray(c + _BEHIND_COST * (wn[:, None] * (e > t2)).sum(axis=0))

    costs = cost(depth_residual(pts, rays, nrm, off))
    costs[~good] = np.inf
    best: tuple[float, Plane] | None = None
    for j in np.argsort(costs)[:_LO_TOP]:
        if not np.isfinite(costs[j]):
            break
        nj, oj = nrm[j], float(off[j])
        for _ in range(3):  # local optimisation: refit on the inliers
            inl = np.abs(depth_residual(pts, rays, nj, oj)) <= tau
            plane = refit_plane(pts[inl])
            if plane is None:
                break
            nj, oj = plane.normal, plane.offset
        cj = float(cost(depth_residual(pts, rays, nj, oj)[:, None])[0])
        if best is None or cj < best[0]:
            try:
                best = (cj, Plane(normal=nj, offset=oj))
            except DegenerateGeometryError:
                continue
    return None if best is None else best[1]


def hull_polygon(m: npt.NDArray[np.bool_]) -> _F64:
    """(K, 2) float64 vertices (u, v) of the mask's convex hull, simplified."""
    cnts, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    pts = np.concatenate([c.reshape(-1, 2) for c in cnts]).astype(np.int32)
    hull = cv2.convexHull(pts.reshape(-1, 1, 2))
    perim = cv2.arcLength(hull, True)
    poly = cv2.approxPolyDP(hull, max(1.5, 0.03 * perim), True)
    if poly.shape[0] < 3:
        poly = hull
    return np.asarray(poly.reshape(-1, 2), dtype=np.float64)


def side_samples(poly: _F64) -> tuple[_F64, npt.NDArray[np.int64], _F64]:
    """Points every ~1 px along the polygon's sides: (S, 2) positions, (S,) side index,
    (K,) side lengths."""
    k = poly.shape[0]
    out, side = [], []
    lengths = np.zeros(k)
    for i in range(k):
        a, b = poly[i], poly[(i + 1) % k]
        length = float(np.hypot(*(b - a)))
        lengths[i] = length
        m = max(1, int(math.ceil(length)))
        t = (np.arange(m) + 0.5) / m
        out.append(a + t[:, None] * (b - a))
        side.append(np.full(m, i))
    return np.concatenate(out), np.concatenate(side), lengths
