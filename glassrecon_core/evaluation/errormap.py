"""Relative error maps of an aligned depth against ground truth, for people to look at.

:func:`relative_error` is the per-pixel term of AbsRel (:mod:`glassrecon_core.evaluation.metrics`):
``|pred - gt| / gt`` over pixels with valid GT, a non-positive or non-finite prediction
counting as a miss with error 1.0, so ``rel[valid].mean()`` is exactly the image's AbsRel.
:func:`error_image` colours it (TURBO, as every scalar map here: 0 dark blue, ``vmax`` and
above dark red, no GT black) with the glass instances outlined on top
(:func:`draw_outlines`). :func:`shared_error_max` picks one colour scale for several maps
so they can be compared side by side. Pure functions on numpy arrays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from glassrecon_core.conventions import gt_valid
from glassrecon_core.errors import GlassReconError

from .colormap import colorize

__all__ = [
    "DEFAULT_ERROR_MAX",
    "RelativeError",
    "draw_outlines",
    "error_image",
    "nice_ceiling",
    "outline_mask",
    "outline_thickness",
    "relative_error",
    "shared_error_max",
]

#: Colour scale top of an error map when nothing else is known (20 % relative error).
DEFAULT_ERROR_MAX = 0.2
_WHITE = (255, 255, 255)
_BLACK = (0, 0, 0)


@dataclass(frozen=True)
class RelativeError:
    """A relative error map.

    rel: (H, W) float32, unitless ``|pred - gt| / gt`` at valid pixels (1.0 at a miss),
    0 elsewhere; never inf or NaN. valid: (H, W) bool, pixels with GT > 1e-6 and finite.
    miss: (H, W) bool, valid pixels whose prediction is non-positive or non-finite.
    """

    rel: npt.NDArray[np.float32]
    valid: npt.NDArray[np.bool_]
    miss: npt.NDArray[np.bool_]

    @property
    def absrel(self) -> float:
        """Mean of ``rel`` over valid pixels (the image's AbsRel); NaN if none is valid."""
        n = int(self.valid.sum())
        return float(self.rel[self.valid].astype(np.float64).sum() / n) if n else float("nan")


def _image2d(name: str, a: Any) -> npt.NDArray[Any]:
    arr = np.asarray(a)
    if arr.ndim != 2:
        raise GlassReconError(f"errormap: {name} must be (H, W), got shape {arr.shape}")
    return arr


def relative_error(
    pred_m: npt.NDArray[np.floating[Any]], gt_m: npt.NDArray[np.floating[Any]]
) -> RelativeError:
    """Per-pixel relative error of a prediction.

    pred_m: (H, W) float, meters (0, negative or non-finite = no prediction: a miss where
    GT is valid). gt_m: (H, W) float, meters; valid where finite and > 1e-6. Same rule as
    :func:`glassrecon_core.evaluation.metrics.depth_metrics`.
    """
    pred = _image2d("prediction", pred_m).astype(np.float64)
    gt = _image2d("ground truth", gt_m).astype(np.float64)
    if pred.shape != gt.shape:
        raise GlassReconError(f"errormap: prediction {pred.shape} and ground truth {gt.shape} differ")
    with np.errstate(invalid="ignore"):
        valid = gt_valid(gt)
        hit = np.isfinite(pred) & (pred > 0)
    miss = valid & ~hit
    rel = np.zeros(gt.shape, dtype=np.float64)
    ok = valid & hit
    rel[ok] = np.abs(pred[ok] - gt[ok]) / gt[ok]
    rel[miss] = 1.0
    rel32 = rel.astype(np.float32)
    rel32[~np.isfinite(rel32)] = np.float32(np.finfo(np.float32).max)  # overflow only
    return RelativeError(rel=rel32, valid=np.asarray(valid), miss=np.asarray(miss))


def nice_ceiling(x: float) -> float:
    """The smallest 1-2-5 number (..., 0.05, 0.1, 0.2, 0.5, 1, 2, ...) >= ``x`` > 0; ``x``
    within a relative 1e-6 above such a number (float32 rounding) counts as that number."""
    if not (math.isfinite(x) and x > 0):
        raise GlassReconError(f"nice_ceiling: need a positive finite number, got {x!r}")
    exp = math.floor(math.log10(x))
    for e in (exp - 1, exp, exp + 1):
        for m in (1.0, 2.0, 5.0):
            v = float(f"{m}e{e}")  # exact decimal, no 0.30000000000000004
            if v * (1 + 1e-6) >= x:
                return v
    return float(f"1e{exp + 2}")  # pragma: no cover - the loop always returns


def shared_error_max(
    errors: Sequence[RelativeError],
    *,
    percentile: float = 95.0,
    floor: float = 0.01,
    cap: float = 1.0,
) -> float:
    """One colour scale top (unitless) for several error maps: the ``percentile`` of
    every valid pixel's relative error of all maps together, rounded up to a 1-2-5 number
    and clipped to [floor, cap]. :data:`DEFAULT_ERROR_MAX` when no pixel is valid."""
    if not 0 < percentile <= 100:
        raise GlassReconError(f"shared_error_max: percentile must be in (0, 100], got {percentile}")
    if not 0 < floor <= cap:
        raise GlassReconError(f"shared_error_max: need 0 < floor <= cap, got {floor}, {cap}")
    values = [e.rel[e.valid] for e in errors]
    allv = np.concatenate(values) if values else np.zeros(0, np.float32)
    if allv.size == 0:
        return DEFAULT_ERROR_MAX
    p = float(np.percentile(allv, percentile))
    return min(max(nice_ceiling(max(p, floor)), floor), cap)


def outline_thickness(shape: tuple[int, ...]) -> int:
    """Outline width in pixels for an image of ``shape`` (H, W, ...): about one screen
    pixel when the image is shown some 300 px tall: max(1, round(min(H, W) / 320))."""
    return max(1, round(min(int(shape[0]), int(shape[1])) / 320))


def outline_mask(
    instances: npt.NDArray[np.integer[Any]], *, thickness: int = 1
) -> npt.NDArray[np.bool_]:
    """Pixels on the boundary of the glass instances: (H, W) bool.

    instances: (H, W) int ids, 0 = not glass. A pixel is on the boundary when it belongs
    to an instance and one of its 4 neighbours has another id (the image border is not a
    boundary). ``thickness`` > 1 widens the line inwards and outwards (square dilation).
    """
    ids = _image2d("mask", instances)
    if isinstance(thickness, bool) or not isinstance(thickness, int) or thickness < 1:
        raise GlassReconError(f"outline_mask: thickness must be an integer >= 1, got {thickness!r}")
    m = ids.astype(np.int64, copy=False)
    edge = np.zeros(m.shape, dtype=bool)
    edge[1:, :] |= m[1:, :] != m[:-1, :]
    edge[:-1, :] |= m[:-1, :] != m[1:, :]
    edge[:, 1:] |= m[:, 1:] != m[:, :-1]
    edge[:, :-1] |= m[:, :-1] != m[:, 1:]
    edge &= m > 0
    if thickness > 1:
        k = np.ones((thickness, thickness), np.uint8)
        edge = cv2.dilate(edge.astype(np.uint8), k).astype(bool)
    return edge


def draw_outlines(
    image: npt.NDArray[np.uint8],
    instances: npt.NDArray[np.integer[Any]],
    *,
    color: tuple[int, int, int] = _WHITE,
    halo: tuple[int, int, int] | None = _BLACK,
    thickness: int = 1,
) -> npt.NDArray[np.uint8]:
    """A copy of ``image`` with the glass instance boundaries drawn on it.

    image: (H, W, 3) uint8 RGB. instances: (H, W) int ids, 0 = not glass. color: RGB of
    the line (:func:`outline_mask` of ``thickness``); halo: RGB of a 1-pixel border around
    the line so it reads on any colour (None: no halo). Returns (H, W, 3) uint8.
    """
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise GlassReconError(f"draw_outlines: image must be (H, W, 3) uint8, got {img.dtype} {img.shape}")
    ids = _image2d("mask", instances)
    if ids.shape != img.shape[:2]:
        raise GlassReconError(f"draw_outlines: mask {ids.shape} and image {img.shape[:2]} differ")
    line = outline_mask(ids, thickness=thickness)
    out = img.copy()
    if halo is not None:
        around = cv2.dilate(line.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        out[around & ~line] = np.asarray(halo, dtype=np.uint8)
    out[line] = np.asarray(color, dtype=np.uint8)
    return out


def error_image(
    error: RelativeError,
    *,
    vmax: float,
    instances: npt.NDArray[np.integer[Any]] | None = None,
    thickness: int | None = None,
) -> npt.NDArray[np.uint8]:
    """Colour image of a relative error map: (H, W, 3) uint8 RGB.

    TURBO from 0 (blue) to ``vmax`` (unitless, > 0; dark red, larger errors clipped);
    pixels without valid GT are black. instances: optional (H, W) glass ids whose
    boundaries are drawn on top in white with a black halo, ``thickness`` pixels wide
    (default :func:`outline_thickness`).
    """
    if not (math.isfinite(vmax) and vmax > 0):
        raise GlassReconError(f"error_image: vmax must be a positive number, got {vmax!r}")
    img = colorize(error.rel, vmin=0.0, vmax=float(vmax), valid=error.valid)
    if instances is None:
        return img
    return draw_outlines(img, instances,
                         thickness=thickness if thickness is not None else outline_thickness(img.shape))
