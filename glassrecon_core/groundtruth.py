"""Ground truth from clicked frame points: the published annotation pipeline.

For each glass instance the annotator clicks 3+ pixels on reliable surfaces coplanar
with the pane (its frame). Each click's depth is read robustly from the sensor (median
of the valid, non-glass pixels in a small window), the clicks are matched to an instance
by intersection-over-hull, lifted to 3D, a plane is fitted, and every pixel of the
instance gets its depth by ray-plane intersection. Annotated instances get that depth;
glass pixels of unannotated (or unfittable) instances are 0 in the GT (excluded); every
other pixel keeps the sensor depth.

``completed_depth_m`` is the same except that glass left without a plane keeps whatever
the sensor returned (it is the corrected depth a robot would use; GT excludes it).
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from . import tolerances as tol
from .annotation import Annotation
from .camera import Intrinsics, backproject_pixels, pixel_rays
from .conventions import finite_or_none, sensor_valid
from .errors import DegenerateGeometryError, GlassReconError, MatchError
from .io.dataset import COMPLETED_DIR, GT_DIR, validate_stem, write_npy
from .matching import match_instance, ring_mask
from .planes import Plane, fit_plane
from .rays import ray_plane_depth, ray_plane_depth_pixels
from .sensor_noise import residual_limit_m, rms_limit_m, sigma_m

__all__ = [
    "FIT_WARNING_CODES",
    "FitWarning",
    "GroundTruth",
    "InstanceFit",
    "build_ground_truth",
    "fit_instance",
    "point_depths",
    "write_ground_truth",
]


def point_depths(
    depth_m: npt.NDArray[np.floating[Any]],
    points_uv: npt.ArrayLike,
    *,
    window_px: int = tol.POINT_DEPTH_WINDOW_PX,
    exclude: npt.NDArray[np.bool_] | None = None,
) -> npt.NDArray[np.float64]:
    """Robust sensor depth of clicked pixels.

    depth_m: (H, W) float, meters (0 = no reading). points_uv: (N, 2) pixels (u, v),
    rounded to the nearest pixel. For each point: the median of the valid sensor depths in
    the (2 * window_px + 1)^2 window around it, leaving out pixels where ``exclude``
    (H, W) bool is True (glass). Returns (N,) float64 meters; 0 where the window holds no
    valid depth or the point lies outside the image.
    """
    d = np.asarray(depth_m, dtype=np.float64)
    if d.ndim != 2:
        raise DegenerateGeometryError(f"point_depths: depth must be (H, W), got shape {d.shape}")
    h, w = d.shape
    pts = _points("point_depths", points_uv)
    ok = sensor_valid(d)
    if exclude is not None:
        ok &= ~np.asarray(exclude, dtype=bool)
    out = np.zeros(pts.shape[0], dtype=np.float64)
    for i, (u, v) in enumerate(pts):
        if not (np.isfinite(u) and np.isfinite(v)):
            continue
        ui, vi = int(round(u)), int(round(v))
        if not (0 <= ui < w and 0 <= vi < h):
            continue
        r0, r1 = max(vi - window_px, 0), min(vi + window_px + 1, h)
        c0, c1 = max(ui - window_px, 0), min(ui + window_px + 1, w)
        win = d[r0:r1, c0:c1][ok[r0:r1, c0:c1]]
        if win.size:
            out[i] = float(np.median(win))
    return out


#: Every code a FitWarning has (the annotate page has a sentence for each: fit_feedback.js).
FIT_WARNING_CODES: tuple[str, ...] = (
    "too_few_points", "collinear", "no_depth", "outside_image", "inside_glass",
    "low_hull_ratio", "mask_mismatch", "no_instance", "plane_misses_pane", "plane_too_far",
    "point_off_plane", "not_planar", "border_jump",
)


@dataclass(frozen=True)
class FitWarning:
    """A problem with an instance's clicks, in words.

    code: one of :data:`FIT_WARNING_CODES`: "too_few_points", "collinear", "no_depth",
    "outside_image", "inside_glass", "low_hull_ratio", "mask_mismatch", "no_instance",
    "plane_misses_pane" (part of the pane gets no depth from the plane), "plane_too_far"
    (part of it lies outside the sensor's valid range, beyond 100 m: the plane is seen
    almost edge-on); the plane verdict (the sensor model :mod:`~glassrecon_core.sensor_noise`):
    "point_off_plane" (a point farther off the plane of the others than the sensor's noise
    at its depth explains: on the floor, a wall, furniture), "not_planar" (the points do
    not lie on one plane, and which are off cannot be told), "border_jump" (just outside
    the pane the sensor sees a surface behind the plane: it does not meet the frame).
    point_index: the click it concerns, if one. value_m / limit_m: the measured distance
    and the largest the sensor explains (meters), for the verdict's codes.
    """

    code: str
    message: str
    point_index: int | None = None
    value_m: float | None = None
    limit_m: float | None = None

    def to_json(self) -> dict[str, Any]:
        return {"code": self.code, "message": self.message, "point_index": self.point_index,
                "value_m": self.value_m, "limit_m": self.limit_m}


@dataclass(frozen=True)
class InstanceFit:
    """The plane of one annotated instance and its diagnostics.

    mask_id: the instance the plane applies to (the annotation's own id, else the hull
    match), or None. matched_id / hull_ratio: best intersection-over-hull instance and
    |hull ∩ instance| / |hull| of ``mask_id`` (or of the match). points_uv: (N, 2) pixels.
    point_depths_m: (N,) float64 meters, 0 = none. residuals_m: (N,) float64 signed
    point-to-plane distances, meters, NaN for clicks not used in the fit. rms_m: RMS of
    the used residuals. border_jump_m: median |plane depth - sensor depth| in a thin ring
    just outside the instance (large = the plane does not meet the frame).
    residual_limits_m: (N,) float64, meters, NaN for unused clicks: the largest |residual|
    the sensor's noise explains at each point's depth
    (:func:`~glassrecon_core.sensor_noise.residual_limit_m`; the page's residual colours).
    """

    mask_id: int | None
    matched_id: int | None
    hull_ratio: float | None
    points_uv: npt.NDArray[np.float64]
    point_depths_m: npt.NDArray[np.float64]
    plane: Plane | None
    residuals_m: npt.NDArray[np.float64]
    rms_m: float | None
    border_jump_m: float | None
    warnings: tuple[FitWarning, ...]
    residual_limits_m: npt.NDArray[np.float64] | None = None

    @property
    def usable(self) -> bool:
        """True when a plane was fitted for a known instance (the ground truth uses it)."""
        return self.plane is not None and self.mask_id is not None

    @property
    def ok(self) -> bool:
        """The verdict: a usable plane without any warning (every point on it within the
        sensor's noise, the frame around it, the hull on this pane)."""
        return self.usable and not self.warnings

    def to_json(self) -> dict[str, Any]:
        """JSON-ready diagnostics (meters; NaN residuals as null)."""
        return {
            "mask_id": self.mask_id,
            "matched_id": self.matched_id,
            "hull_ratio": self.hull_ratio,
            "points": self.points_uv.tolist(),
            "point_depths_m": self.point_depths_m.tolist(),
            "plane": None if self.plane is None else self.plane.to_json(),
            "residuals_m": [finite_or_none(r) for r in self.residuals_m],
            "rms_m": self.rms_m,
            "border_jump_m": self.border_jump_m,
            "residual_limits_m": None if self.residual_limits_m is None
            else [finite_or_none(r) for r in self.residual_limits_m],
            "warnings": [w.to_json() for w in self.warnings],
            "ok": self.ok,
        }


def fit_instance(
    depth_m: npt.NDArray[np.floating[Any]],
    instances: npt.NDArray[np.integer[Any]],
    intrinsics: Intrinsics,
    points_uv: npt.ArrayLike,
    *,
    mask_id: int | None = None,
    window_px: int = tol.POINT_DEPTH_WINDOW_PX,
    ring_px: int = tol.BORDER_RING_PX,
    boxes: Mapping[int, tuple[int, int, int, int]] | None = None,
    max_window_fraction: float = 0.6,
    _has_glass: bool | None = None,
) -> InstanceFit:
    """Fit the plane of one instance from its clicks; never raises on bad clicks.

    depth_m: (H, W) float32 sensor depth, meters. instances: (H, W) int ids (0 = not
    glass). points_uv: (N, 2) clicked pixels. mask_id: the instance the clicks are for
    (None: the best hull match). Problems are reported as ``warnings``; without a usable
    plane, ``plane`` is None.

    boxes: optional bounding boxes ``{id: (x0, y0, x1, y1)}`` of every instance (see
    :func:`~glassrecon_core.matching.instance_stats`). With them the fit runs on the only
    window that can matter (the clicks' box, every instance box meeting it and
    ``mask_id``'s, plus a margin wider than the depth window and the ring) with shifted
    intrinsics: the same result, several times faster for live feedback. A window larger
    than ``max_window_fraction`` of the image is not worth it and the whole image is used.

    A sample without any glass marked yet gives the warning ``no_instance`` (and no plane
    target), never an error. Raises DegenerateGeometryError when depth, mask and
    intrinsics differ in (H, W), the depth is not float, or the points are not (N, 2)
    numbers; GlassReconError for a negative ``window_px`` or ``ring_px`` < 1.
    """
    if _has_glass is None:  # the public entry (not the cropped call below)
        _check_shapes("fit_instance", depth_m, instances, intrinsics)
        _check_options("fit_instance", window_px, ring_px)
        points_uv = _points("fit_instance", points_uv)
    has_glass = _has_glass if _has_glass is not None else (
        bool(boxes) if boxes is not None else bool(np.any(np.asarray(instances))))
    if boxes is not None and has_glass:
        cropped = _fit_in_window(depth_m, instances, intrinsics, points_uv, boxes, mask_id=mask_id,
                                 window_px=window_px, ring_px=ring_px, max_fraction=max_window_fraction)
        if cropped is not None:
            return cropped
    ids = np.asarray(instances)
    pts = np.asarray(points_uv, dtype=np.float64).reshape(-1, 2)
    inside_img, on_glass, depths, warnings = _click_checks(depth_m, ids, pts, window_px=window_px)
    target, matched_id, hull_ratio = _match_target(pts, ids, inside_img, has_glass=has_glass,
                                                   mask_id=mask_id, warnings=warnings)
    use = inside_img & ~on_glass & (depths > 0)
    plane, rms, border, residuals, limits = _fit_clicked_plane(
        depth_m, ids, intrinsics, pts, depths, use, target, ring_px=ring_px, warnings=warnings)
    return InstanceFit(
        mask_id=target,
        matched_id=matched_id,
        hull_ratio=hull_ratio,
        points_uv=pts,
        point_depths_m=depths,
        plane=plane,
        residuals_m=residuals,
        rms_m=rms,
        border_jump_m=border,
        warnings=tuple(warnings),
        residual_limits_m=limits,
    )


def _fit_in_window(
    depth_m: npt.NDArray[np.floating[Any]],
    instances: npt.NDArray[np.integer[Any]],
    intrinsics: Intrinsics,
    points_uv: npt.ArrayLike,
    boxes: Mapping[int, tuple[int, int, int, int]],
    *,
    mask_id: int | None,
    window_px: int,
    ring_px: int,
    max_fraction: float,
) -> InstanceFit | None:
    """:func:`fit_instance` on the window that can matter (see there) with intrinsics
    shifted to it, the points given back in full-image pixels; None when the window would
    be over ``max_fraction`` of the image (the caller fits on the whole image)."""
    window = _fit_window(points_uv, boxes, np.shape(instances), mask_id=mask_id,
                         margin=max(window_px, ring_px) + 2, max_fraction=max_fraction)
    if window is None:
        return None
    x0, y0, x1, y1 = window
    intr = intrinsics
    sub = Intrinsics(fx=intr.fx, fy=intr.fy, cx=intr.cx - x0, cy=intr.cy - y0,
                     width=x1 - x0, height=y1 - y0, depth_scale=intr.depth_scale)
    offset = np.array([x0, y0], dtype=np.float64)
    given = np.asarray(points_uv, dtype=np.float64).reshape(-1, 2)
    # Round to pixels in full-image coordinates: rounding after the shift would
    # move a half-integer click by one pixel (round half to even) when x0 or y0 is odd.
    cropped = fit_instance(
        np.asarray(depth_m)[y0:y1, x0:x1], np.asarray(instances)[y0:y1, x0:x1], sub,
        np.round(given) - offset,
        mask_id=mask_id, window_px=window_px, ring_px=ring_px, _has_glass=True)
    return dataclasses.replace(cropped, points_uv=given)


def _click_checks(
    depth_m: npt.NDArray[np.floating[Any]],
    ids: npt.NDArray[np.integer[Any]],
    pts: npt.NDArray[np.float64],
    *,
    window_px: int,
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_], npt.NDArray[np.float64], list[FitWarning]]:
    """Per click (``pts`` (N, 2) float64 pixels u, v): inside the image, on glass, its depth
    (float64 meters, 0 = none: :func:`point_depths` leaving out glass), and the warnings
    ``outside_image``, ``inside_glass``, ``no_depth`` of the clicks left out of the fit."""
    h, w = ids.shape
    n = pts.shape[0]
    warnings: list[FitWarning] = []
    glass = ids != 0
    inside_img = (
        np.isfinite(pts).all(axis=1)
        & (np.round(pts[:, 0]) >= 0) & (np.round(pts[:, 0]) < w)
        & (np.round(pts[:, 1]) >= 0) & (np.round(pts[:, 1]) < h)
    )
    on_glass = np.zeros(n, dtype=bool)
    for i in np.nonzero(inside_img)[0].tolist():
        on_glass[i] = bool(glass[int(round(pts[i, 1])), int(round(pts[i, 0]))])
    depths = point_depths(depth_m, pts, window_px=window_px, exclude=glass)
    for i in range(n):
        if not inside_img[i]:
            warnings.append(FitWarning("outside_image", f"point {i + 1} lies outside the image", i))
        elif on_glass[i]:
            warnings.append(FitWarning(
                "inside_glass",
                f"point {i + 1} is on glass, not on the frame; it is left out of the fit", i))
        elif depths[i] <= 0:
            warnings.append(FitWarning(
                "no_depth", f"point {i + 1} has no valid sensor depth around it; left out", i))
    return inside_img, on_glass, depths, warnings


def _match_target(
    pts: npt.NDArray[np.float64],
    ids: npt.NDArray[np.integer[Any]],
    inside_img: npt.NDArray[np.bool_],
    *,
    has_glass: bool,
    mask_id: int | None,
    warnings: list[FitWarning],
) -> tuple[int | None, int | None, float | None]:
    """The pane the clicks are for: ``mask_id`` when given (and in the mask), else the
    instance their hull overlaps most. Returns (target, matched id, hull ratio of the
    target) and appends ``no_instance``, ``low_hull_ratio``, ``mask_mismatch`` to
    ``warnings``."""
    n = pts.shape[0]
    matched_id: int | None = None
    hull_ratio: float | None = None
    ratios: dict[int, float] = {}
    if not has_glass:  # no mask yet: nothing to match, never an error
        warnings.append(FitWarning(
            "no_instance", "no glass is marked in this sample yet: draw the pane's mask first"))
    elif n and inside_img.any():
        try:
            match = match_instance(pts[inside_img], ids)
            matched_id, ratios = match.mask_id, match.ratios
        except MatchError as exc:
            msg = str(exc).split(": ", 1)[-1]
            warnings.append(FitWarning("low_hull_ratio", f"no glass instance matched: {msg}"))
    target = mask_id if mask_id else matched_id
    if mask_id and not np.any(ids == mask_id):
        if has_glass:
            warnings.append(FitWarning("no_instance", f"instance {mask_id} is not in the mask"))
        target = None
    if target is not None:
        hull_ratio = ratios.get(target, 0.0) if ratios else None
        if matched_id is not None and mask_id and matched_id != mask_id:
            warnings.append(FitWarning(
                "mask_mismatch",
                f"the clicks are labelled instance {mask_id} but their hull overlaps instance "
                f"{matched_id} most ({ratios.get(matched_id, 0.0):.2f} vs {hull_ratio or 0.0:.2f})"))
    return target, matched_id, hull_ratio


def _fit_clicked_plane(
    depth_m: npt.NDArray[np.floating[Any]],
    ids: npt.NDArray[np.integer[Any]],
    intrinsics: Intrinsics,
    pts: npt.NDArray[np.float64],
    depths: npt.NDArray[np.float64],
    use: npt.NDArray[np.bool_],
    target: int | None,
    *,
    ring_px: int,
    warnings: list[FitWarning],
) -> tuple[Plane | None, float | None, float | None, npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The plane of the usable clicks (``use``) and its verdict: returns (plane, RMS m,
    border jump m, residuals (N,) float64 m, residual limits (N,) float64 m; NaN for the
    clicks left out) and appends ``too_few_points``, ``collinear``, ``point_off_plane``,
    ``not_planar``, ``border_jump``, ``plane_misses_pane``, ``plane_too_far`` to ``warnings``."""
    n = pts.shape[0]
    residuals = np.full(n, np.nan, dtype=np.float64)
    limits = np.full(n, np.nan, dtype=np.float64)
    if int(use.sum()) < tol.MIN_PLANE_POINTS:
        warnings.append(FitWarning(
            "too_few_points",
            f"{int(use.sum())} usable point(s); a plane needs at least {tol.MIN_PLANE_POINTS} "
            "on the frame with valid depth"))
        return None, None, None, residuals, limits
    idx = np.nonzero(use)[0]
    p3 = backproject_pixels(intrinsics, np.round(pts[idx, 0]), np.round(pts[idx, 1]), depths[idx])
    try:
        pfit = fit_plane(p3)
    except DegenerateGeometryError as exc:
        warnings.append(FitWarning("collinear", str(exc).split(": ", 1)[-1]))
        return None, None, None, residuals, limits
    plane, rms = pfit.plane, pfit.rms_m
    border: float | None = None
    residuals[idx] = pfit.residuals_m
    limits[idx] = residual_limit_m(depths[idx])
    ring_px_mask = None if target is None else _ring(depth_m, ids, target, ring_px)
    ring = None if ring_px_mask is None else _ring_rays(depth_m, intrinsics, ring_px_mask)
    warnings.extend(_points_off_plane(p3, idx, residuals[idx], limits[idx], rms, ring))
    if ring_px_mask is not None and target is not None:
        border = _border_jump(depth_m, intrinsics, pfit.plane, ring_px_mask)
        warnings.extend(_ring_behind(depth_m, intrinsics, pfit.plane, target, ring_px_mask, border))
        warnings.extend(_plane_off_pane(ids == target, intrinsics, pfit.plane, target))
    return plane, rms, border, residuals, limits


def _check_shapes(
    what: str,
    depth_m: npt.ArrayLike,
    instances: npt.ArrayLike,
    intrinsics: Intrinsics,
) -> None:
    """DegenerateGeometryError unless depth and mask are both the camera's (H, W) and the
    depth is float meters (an integer map is sensor units: convert it with depth_scale)."""
    ds, ms = np.shape(depth_m), np.shape(instances)
    if ds != ms or ds != intrinsics.shape:
        raise DegenerateGeometryError(
            f"{what}: depth {ds}, mask {ms} and intrinsics {intrinsics.shape} "
            "must have the same (H, W)"
        )
    kind = np.asarray(depth_m).dtype.kind
    if kind != "f":
        raise DegenerateGeometryError(
            f"{what}: depth must be float meters, got dtype {np.asarray(depth_m).dtype} "
            "(sensor units? divide by the depth scale first)"
        )


def _check_options(what: str, window_px: Any, ring_px: Any) -> None:
    for name, value, lo in (("window_px", window_px, 0), ("ring_px", ring_px, 1)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < lo:
            raise GlassReconError(f"{what}: {name} must be an integer >= {lo}, got {value!r}")


def _points(what: str, points_uv: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Clicks as (N, 2) float64; DegenerateGeometryError when they are not numbers [u, v]."""
    try:
        raw = np.asarray(points_uv, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DegenerateGeometryError(f"{what}: points must be numbers [[u, v], ...] ({exc})") from None
    if raw.size == 0:
        return raw.reshape(0, 2)
    if raw.shape == (2,):  # one click as [u, v]
        return raw.reshape(1, 2)
    if raw.ndim != 2 or raw.shape[1] != 2:
        raise DegenerateGeometryError(f"{what}: points must be (N, 2) [u, v], got shape {raw.shape}")
    return raw


def _fit_window(
    points_uv: npt.ArrayLike,
    boxes: Mapping[int, tuple[int, int, int, int]],
    shape: tuple[int, ...],
    *,
    mask_id: int | None,
    margin: int,
    max_fraction: float,
) -> tuple[int, int, int, int] | None:
    """(x0, y0, x1, y1) of the part of the image a fit reads, or None for the whole image."""
    pts = np.asarray(points_uv, dtype=np.float64).reshape(-1, 2)
    h, w = int(shape[0]), int(shape[1])
    if pts.shape[0] == 0 or not np.isfinite(pts).all():
        return None
    ru, rv = np.round(pts[:, 0]), np.round(pts[:, 1])
    box = [int(ru.min()), int(rv.min()), int(ru.max()) + 1, int(rv.max()) + 1]
    grow = list(box)
    for mid, (bx0, by0, bx1, by1) in boxes.items():
        meets = bx0 < box[2] and box[0] < bx1 and by0 < box[3] and box[1] < by1
        if meets or mid == mask_id:
            grow = [min(grow[0], bx0), min(grow[1], by0), max(grow[2], bx1), max(grow[3], by1)]
    x0, y0 = max(grow[0] - margin, 0), max(grow[1] - margin, 0)
    x1, y1 = min(grow[2] + margin, w), min(grow[3] + margin, h)
    if x1 <= x0 or y1 <= y0 or (x1 - x0) * (y1 - y0) > max_fraction * w * h:
        return None
    return x0, y0, x1, y1


def _plane_off_pane(
    region: npt.NDArray[np.bool_], intrinsics: Intrinsics, plane: Plane, mask_id: int
) -> list[FitWarning]:
    """Warnings when the plane gives part of the pane no depth (its rays meet the plane
    behind the camera or run parallel to it) or one outside the sensor's valid range
    (:func:`~glassrecon_core.conventions.sensor_valid`: beyond 100 m when seen almost
    edge-on). A pixel's depth is in range iff n . r(u, v) lies in an interval, and n . r
    is affine in (u, v): the good pixels form a band of the image, so when the 4 corner
    pixels of the pane's bounding box are good every pixel is; only a pane that fails is
    checked pixel by pixel."""
    x, y, bw, bh = cv2.boundingRect(region.view(np.uint8))
    if bw == 0 or bh == 0:
        return []
    cu = np.array([x, x + bw - 1, x + bw - 1, x], dtype=np.float64)
    cv = np.array([y, y, y + bh - 1, y + bh - 1], dtype=np.float64)
    if bool(np.all(sensor_valid(ray_plane_depth_pixels(intrinsics, plane, cu, cv)))):
        return []
    vv, uu = np.nonzero(region)
    z = ray_plane_depth_pixels(intrinsics, plane, uu, vv)
    miss = z <= 0
    off = ~miss & ~sensor_valid(z)
    out = []
    if miss.any():
        out.append(FitWarning(
            "plane_misses_pane",
            f"the plane misses {_percent(float(miss.mean()))} of instance {mask_id} (its rays "
            "meet the plane behind the camera or run parallel to it): those pixels get no "
            "ground truth; check the clicks"))
    if off.any():
        out.append(FitWarning(
            "plane_too_far",
            f"the plane puts {_percent(float(off.mean()))} of instance {mask_id} outside the "
            "sensor's range (beyond 100 m: it is seen almost edge-on): check the clicks"))
    return out


def _cm_or_mm(x_m: float) -> str:
    """A distance in words: "21 cm" from 10 cm on, else "33 mm"."""
    return f"{100 * x_m:.0f} cm" if abs(x_m) >= 0.1 else f"{1000 * x_m:.0f} mm"


def _consensus(
    p3: npt.NDArray[np.float64],
    limits: npt.NDArray[np.float64],
    ring: tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]] | None,
) -> npt.NDArray[np.bool_] | None:
    """The points (mask over ``p3`` (N, 3) meters) that lie on the pane's plane within
    their ``limits`` (N,) meters, or None when that cannot be told.

    Every triple's plane is a hypothesis (or
    :data:`~glassrecon_core.tolerances.FIT_CONSENSUS_MAX_TRIPLES` drawn with seed 0). With
    ``ring`` (rays (M, 3) with z = 1 and sensor depths (M,) meters of the valid pixels just
    outside the pane), the hypothesis holding at least half the points (and 3) on which the
    most ring pixels lie wins: the frame borders the pane, a floor or cabinet does not (so
    three frame points outvote two on the floor that happen to share a plane with two frame
    points). Without a ring, the largest set wins; a tie between two different sets is None.
    """
    n = p3.shape[0]
    combos = list(itertools.islice(itertools.combinations(range(n), 3),
                                   tol.FIT_CONSENSUS_MAX_TRIPLES + 1))
    if len(combos) > tol.FIT_CONSENSUS_MAX_TRIPLES:
        rng = np.random.default_rng(0)
        combos = [tuple(sorted(rng.choice(n, 3, replace=False).tolist()))
                  for _ in range(tol.FIT_CONSENSUS_MAX_TRIPLES)]
    t = np.asarray(combos, dtype=np.intp)
    a, b, c = p3[t[:, 0]], p3[t[:, 1]], p3[t[:, 2]]
    e1, e2 = b - a, c - a
    normal = np.cross(e1, e2)
    norm = np.linalg.norm(normal, axis=1)
    spread = np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
    good = norm > tol.COLLINEAR_RATIO * np.maximum(spread, 1e-12)
    if not good.any():
        return None
    unit = normal[good] / norm[good, None]
    offset = -np.sum(unit * a[good], axis=1)
    inl = np.abs(p3 @ unit.T + offset[None, :]) <= limits[:, None]  # (N, T)
    counts = inl.sum(axis=0)
    if ring is not None and ring[1].size:
        rays, z = ring
        nr = rays @ unit.T  # (M, T)
        with np.errstate(divide="ignore", invalid="ignore"):
            zp = np.where(np.abs(nr) > tol.PARALLEL_EPS, -offset[None, :] / nr, 0.0)
        on = (zp > 0) & (np.abs(zp - z[:, None]) <= residual_limit_m(z)[:, None])
        support = on.mean(axis=0)
        eligible = counts >= max(3, (n + 1) // 2)
        if eligible.any():
            score = np.where(eligible, support, -1.0)
            j = int(np.argmax(score + 1e-6 * counts))  # ties: the larger set
            return inl[:, j]
    best = int(counts.max())
    sets = {tuple(inl[:, j].tolist()) for j in np.nonzero(counts == best)[0].tolist()}
    if len(sets) != 1:
        return None
    return np.asarray(next(iter(sets)), dtype=bool)


def _points_off_plane(
    p3: npt.NDArray[np.float64],
    idx: npt.NDArray[np.intp],
    residuals_m: npt.NDArray[np.float64],
    limits_m: npt.NDArray[np.float64],
    rms_m: float,
    ring: tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]] | None,
) -> list[FitWarning]:
    """The verdict on the points (``p3`` (N, 3) meters, ``idx`` their click indices,
    ``residuals_m`` / ``limits_m`` (N,) meters): with 4 or more, the points off the plane
    of the others (the consensus of :func:`_consensus`, refitted; ``ring`` picks the one the
    frame lies on) by more than FIT_OFF_PLANE_MARGIN times the sensor's noise limit at their
    depth (that plane is itself fitted from a few noisy points) are named
    (``point_off_plane``, with the distance): a least-squares plane through two floor points
    spreads their error over every residual, the plane of the others does not. Else every
    residual must be within its limit and the RMS within
    :func:`~glassrecon_core.sensor_noise.rms_limit_m`, or the set is ``not_planar``."""
    z_med = float(np.median(p3[:, 2]))
    rms_lim = rms_limit_m(z_med)
    worst = float(np.max(np.abs(residuals_m)))
    fits = bool(np.all(np.abs(residuals_m) <= limits_m)) and rms_m <= rms_lim
    on = _consensus(p3, limits_m, ring) if len(p3) >= 4 else None
    if on is not None and 3 <= int(on.sum()) < len(on):
        try:
            ref = fit_plane(p3[on]).plane
        except DegenerateGeometryError:
            ref = None
        if ref is not None:
            dist = np.abs(p3 @ ref.normal + ref.offset)
            off = np.nonzero(~on & (dist > tol.FIT_OFF_PLANE_MARGIN * limits_m))[0]
            if off.size:
                out = []
                for k in off.tolist():
                    z = float(p3[k, 2])
                    out.append(FitWarning(
                        "point_off_plane",
                        f"point {int(idx[k]) + 1} is {_cm_or_mm(float(dist[k]))} off the plane of the "
                        f"other points (the sensor's noise at {z:.1f} m explains "
                        f"{_cm_or_mm(float(tol.FIT_OFF_PLANE_MARGIN * limits_m[k]))}): is it on "
                        "the floor, a wall or furniture?",
                        int(idx[k]), value_m=float(dist[k]),
                        limit_m=float(tol.FIT_OFF_PLANE_MARGIN * limits_m[k])))
                return out
    if fits:
        return []
    sig = float(sigma_m(z_med))
    return [FitWarning(
        "not_planar",
        f"the points do not lie on one plane: RMS {_cm_or_mm(rms_m)}, up to {_cm_or_mm(worst)} off it, "
        f"where the sensor's noise at {z_med:.1f} m (sigma {1000 * sig:.1f} mm) explains "
        f"{_cm_or_mm(rms_lim)} RMS: a point is probably not on the frame (the floor, a wall, "
        "furniture?)", value_m=worst, limit_m=float(np.max(limits_m)))]


def _ring(
    depth_m: npt.NDArray[np.floating[Any]],
    ids: npt.NDArray[np.integer[Any]],
    mask_id: int,
    ring_px: int,
) -> npt.NDArray[np.bool_]:
    """(H, W) bool: the valid, non-glass pixels in the ``ring_px`` ring just outside ``mask_id``."""
    return ring_mask(ids == mask_id, width_px=ring_px) & (ids == 0) & sensor_valid(depth_m)


def _ring_rays(
    depth_m: npt.NDArray[np.floating[Any]],
    intrinsics: Intrinsics,
    ring: npt.NDArray[np.bool_],
    *,
    max_pixels: int = 1024,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Rays (M, 3) (z = 1) and sensor depths (M,) meters of the ``ring`` pixels (:func:`_ring`),
    every k-th of them so that M <= ``max_pixels``."""
    vv, uu = np.nonzero(ring)
    step = max(1, -(-vv.size // max_pixels))
    vv, uu = vv[::step], uu[::step]
    return pixel_rays(intrinsics, uu, vv), np.asarray(depth_m, dtype=np.float64)[vv, uu]


def _ring_behind(
    depth_m: npt.NDArray[np.floating[Any]],
    intrinsics: Intrinsics,
    plane: Plane,
    mask_id: int,
    ring: npt.NDArray[np.bool_],
    border_m: float | None,
) -> list[FitWarning]:
    """``border_jump`` when more than :data:`~glassrecon_core.tolerances.FIT_RING_BEHIND_MAX`
    of the valid, non-glass ring pixels just outside the pane see a surface behind the
    plane by more than the sensor's noise there: next to a pane is its frame (on the plane)
    or an occluder (in front of it), never a surface behind it. ring: :func:`_ring`."""
    if not ring.any():
        return []
    vv, uu = np.nonzero(ring)
    z_plane = ray_plane_depth_pixels(intrinsics, plane, uu, vv)
    z = np.asarray(depth_m, dtype=np.float64)[vv, uu]
    hit = z_plane > 0
    if not hit.any():
        return []
    behind = z[hit] - z_plane[hit] > residual_limit_m(z_plane[hit])
    share = float(behind.mean())
    if share <= tol.FIT_RING_BEHIND_MAX:
        return []
    jump = float(np.median((z[hit] - z_plane[hit])[behind]))
    return [FitWarning(
        "border_jump",
        f"just outside instance {mask_id} the sensor sees a surface behind the plane on "
        f"{_percent(share)} of its border (median {_cm_or_mm(jump)} behind; border jump "
        f"{_cm_or_mm(border_m or 0.0)}): the plane does not meet the frame; check the points",
        value_m=jump, limit_m=None)]


def _percent(x: float) -> str:
    return f"{100 * x:.1f} %" if x >= 0.001 else "under 0.1 %"


def _border_jump(
    depth_m: npt.NDArray[np.floating[Any]],
    intrinsics: Intrinsics,
    plane: Plane,
    ring: npt.NDArray[np.bool_],
) -> float | None:
    """Median |plane depth - sensor depth| over the ``ring`` pixels (:func:`_ring`)."""
    if not ring.any():
        return None
    vv, uu = np.nonzero(ring)
    z_plane = ray_plane_depth_pixels(intrinsics, plane, uu, vv)
    hit = z_plane > 0
    if not hit.any():
        return None
    return float(np.median(np.abs(z_plane[hit] - np.asarray(depth_m)[vv[hit], uu[hit]])))


@dataclass(frozen=True)
class GroundTruth:
    """gt_depth_m: (H, W) float32 meters, 0 = excluded (no sensor reading, or glass without
    a plane). completed_depth_m: (H, W) float32 meters, 0 = no depth (sensor depth with
    every fitted pane replaced by its plane). instances: one InstanceFit per annotation."""

    gt_depth_m: npt.NDArray[np.float32]
    completed_depth_m: npt.NDArray[np.float32]
    instances: tuple[InstanceFit, ...]

    def to_json(self) -> dict[str, Any]:
        """Per-instance diagnostics, JSON-ready."""
        return {"instances": [f.to_json() for f in self.instances]}


def build_ground_truth(
    depth_m: npt.NDArray[np.floating[Any]],
    instances: npt.NDArray[np.integer[Any]],
    intrinsics: Intrinsics,
    annotation: Annotation,
    *,
    window_px: int = tol.POINT_DEPTH_WINDOW_PX,
) -> GroundTruth:
    """Completed depth and GT of one sample (design: annotated instances get ray-plane
    depth, glass of unannotated instances is 0, other pixels keep the sensor depth).

    depth_m: (H, W) float sensor depth, meters. instances: (H, W) int ids. When two
    annotations claim the same instance, the later one wins and the earlier gets a
    "mask_mismatch" warning.
    """
    _check_shapes("ground truth", depth_m, instances, intrinsics)
    _check_options("ground truth", window_px, tol.BORDER_RING_PX)
    d = np.asarray(depth_m, dtype=np.float32)
    ids = np.asarray(instances)
    sensor = np.where(sensor_valid(d), d, np.float32(0.0)).astype(np.float32)
    gt = sensor.copy()
    gt[ids != 0] = 0.0
    completed = sensor.copy()
    fits = [
        fit_instance(d, ids, intrinsics, inst.points, mask_id=inst.mask_id, window_px=window_px)
        for inst in annotation.instances
    ]
    claimed: dict[int, int] = {}
    for i, f in enumerate(fits):
        if f.usable and f.mask_id is not None:
            if f.mask_id in claimed:
                j = claimed[f.mask_id]
                fits[j] = _with_warning(fits[j], FitWarning(
                    "mask_mismatch",
                    f"instance {f.mask_id} is annotated again later; this plane is not used"))
            claimed[f.mask_id] = i
    for mask_id, i in claimed.items():
        plane = fits[i].plane
        assert plane is not None  # claimed only holds usable fits
        region = ids == mask_id
        z = ray_plane_depth(intrinsics, plane, mask=region)
        gt[region] = z[region]
        completed[region] = z[region]
    return GroundTruth(gt_depth_m=gt, completed_depth_m=completed, instances=tuple(fits))


def _with_warning(fit: InstanceFit, warning: FitWarning) -> InstanceFit:
    return dataclasses.replace(fit, warnings=(*fit.warnings, warning))


def write_ground_truth(root: str | Path, stem: str, gt: GroundTruth) -> tuple[Path, Path]:
    """Atomically write ``evaluation_depths/depths_npy/<stem>.npy`` and
    ``completed_depths/<stem>.npy`` under ``root``, and record the GT's provenance
    (``clicks``: :func:`~glassrecon_core.evaluation.provenance.write_gt_provenance`);
    returns the GT and completed paths."""
    from .evaluation.provenance import write_gt_provenance

    validate_stem(stem)
    r = Path(root)
    gt_path = r / GT_DIR / f"{stem}.npy"
    completed_path = r / COMPLETED_DIR / f"{stem}.npy"
    write_npy(gt_path, gt.gt_depth_m.astype(np.float32))
    write_npy(completed_path, gt.completed_depth_m.astype(np.float32))
    write_gt_provenance(r, stem, "clicks", by="glassrecon_core.groundtruth")
    return gt_path, completed_path
