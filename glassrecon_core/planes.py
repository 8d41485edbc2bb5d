"""Planes in the camera frame: total-least-squares fit with a unit normal.

A plane is ``n . P + offset = 0`` with ``||n|| = 1`` (the published annotation pipeline,
step iii). Its orientation is fixed so that the camera centre (origin) lies on the
positive side: ``offset >= 0`` (the normal points towards the camera).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from . import tolerances as tol
from .errors import DegenerateGeometryError

__all__ = ["Plane", "PlaneFit", "fit_plane", "planes_through"]


@dataclass(frozen=True)
class Plane:
    """normal: (3,) float64 unit vector, camera frame; offset: meters; n . P + offset = 0.

    A non-unit ``normal`` is accepted and the whole equation is divided by its norm."""

    normal: npt.NDArray[np.float64]
    offset: float

    def __post_init__(self) -> None:
        n = np.asarray(self.normal, dtype=np.float64).reshape(3)
        norm = float(np.linalg.norm(n))
        if not np.isfinite(norm) or norm < 1e-12 or not np.isfinite(self.offset):
            raise DegenerateGeometryError(f"plane: invalid normal {n.tolist()} / offset {self.offset}")
        n = n / norm
        n.setflags(write=False)
        object.__setattr__(self, "normal", n)
        object.__setattr__(self, "offset", float(self.offset) / norm)

    def signed_distance(self, points_m: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Signed distances (N,) float64 meters of points (N, 3) meters to the plane."""
        p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
        return p @ self.normal + self.offset

    def to_json(self) -> dict[str, Any]:
        return {"normal": [float(x) for x in self.normal], "offset": float(self.offset)}


@dataclass(frozen=True)
class PlaneFit:
    """A fitted plane with its quality.

    residuals_m: (N,) float64 signed point-to-plane distances, meters. rms_m: their RMS.
    flatness: sigma_3 / sigma_2 of the centred points (0 = perfectly planar).
    spread: sigma_2 / sigma_1 (small = nearly collinear).
    """

    plane: Plane
    residuals_m: npt.NDArray[np.float64]
    rms_m: float
    spread: float
    flatness: float


def fit_plane(
    points_m: npt.ArrayLike,
    *,
    collinear_ratio: float = tol.COLLINEAR_RATIO,
    where: str = "plane fit",
) -> PlaneFit:
    """Fit a plane to points minimising sum (n . P + d)^2 with ||n|| = 1 (SVD of the
    centred points; the normal is the right singular vector of the smallest singular value).

    points_m: (N, 3) float, meters, N >= 3, finite. Raises DegenerateGeometryError
    (message prefixed with ``where``) for fewer than 3 points, non-finite points, or
    points that are (nearly) collinear: sigma_2 / sigma_1 < ``collinear_ratio``.
    """
    try:
        p = np.asarray(points_m, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DegenerateGeometryError(f"{where}: points must be (N, 3) numbers ({exc})") from None
    if p.ndim != 2 or p.shape[1] != 3:
        raise DegenerateGeometryError(f"{where}: points must be (N, 3), got shape {p.shape}")
    if p.shape[0] < tol.MIN_PLANE_POINTS:
        raise DegenerateGeometryError(
            f"{where}: a plane needs at least {tol.MIN_PLANE_POINTS} points, got {p.shape[0]}"
        )
    if not np.all(np.isfinite(p)):
        raise DegenerateGeometryError(f"{where}: points contain NaN or inf")
    centroid = p.mean(axis=0)
    centred = p - centroid
    _, sigma, vt = np.linalg.svd(centred, full_matrices=False)
    s1 = float(sigma[0])
    if s1 <= 1e-12:
        raise DegenerateGeometryError(f"{where}: all {p.shape[0]} points coincide")
    spread = float(sigma[1]) / s1
    if spread < collinear_ratio:
        raise DegenerateGeometryError(
            f"{where}: the {p.shape[0]} points are (nearly) collinear "
            f"(sigma2/sigma1 = {spread:.2e} < {collinear_ratio:.0e}); click points spread "
            "around the pane's frame, not along one line"
        )
    normal = vt[2]
    offset = -float(normal @ centroid)
    if offset < 0:
        normal, offset = -normal, -offset
    offset += 0.0  # a plane through the camera: 0.0, not -0.0 (JSON "-0.0")
    plane = Plane(normal=normal, offset=offset)
    residuals = plane.signed_distance(p)
    flatness = float(sigma[2]) / float(sigma[1]) if sigma[1] > 0 else 0.0
    return PlaneFit(
        plane=plane,
        residuals_m=residuals,
        rms_m=float(np.sqrt(np.mean(residuals**2))),
        spread=spread,
        flatness=flatness,
    )


def planes_through(
    a: npt.NDArray[np.float64], b: npt.NDArray[np.float64], c: npt.NDArray[np.float64],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    """The plane through each triple of points a[i], b[i], c[i] ((T, 3) float64, meters), in
    one vectorised step (the hypotheses of a RANSAC): (normals (T, 3) unit, offsets (T,)
    meters, good (T,) bool), oriented as every :class:`Plane` (``offset >= 0``). A
    degenerate triple (coincident or collinear points, |(b - a) x (c - a)| <= 1e-12) is not
    ``good``; its normal and offset are then meaningless (finite)."""
    nrm = np.cross(b - a, c - a)
    ln = np.linalg.norm(nrm, axis=1)
    good = ln > 1e-12
    nrm = nrm / np.where(good, ln, 1.0)[:, None]
    off = -np.einsum("ij,ij->i", nrm, a)
    flip = off < 0  # the camera on the positive side, as Plane and fit_plane orient
    nrm[flip] *= -1.0
    off[flip] *= -1.0
    return nrm, off, good
