"""The small rules every package shares, each written once: what a prior's values are
(:data:`Space`), which sensor depth counts (:func:`sensor_valid`), which ground truth counts
(:func:`gt_valid`), and how a missing number is written to JSON (:func:`finite_or_none`).
"""

from __future__ import annotations

import math
from typing import Any, Literal, get_args

import numpy as np
import numpy.typing as npt

from . import tolerances as tol

__all__ = ["SPACES", "Space", "finite_or_none", "gt_valid", "sensor_valid"]

#: What a prior's values are: relative (or metric) ``depth``, or ``disparity`` (1 / depth,
#: up to scale and shift). Alignment fits a disparity prior against ``1 / raw``.
Space = Literal["depth", "disparity"]
SPACES: tuple[str, ...] = get_args(Space)


def sensor_valid(depth_m: npt.ArrayLike) -> npt.NDArray[np.bool_]:
    """Sensor depth that counts (the authors' rule): finite and in the open interval
    (DEPTH_VALID_MIN_M, DEPTH_VALID_MAX_M) = (0.01, 100) m.

    depth_m: (H, W) (or any shape) float, meters; 0 / NaN = no reading. Returns a bool
    array of the same shape. (NaN and +-inf fail both comparisons: no separate finiteness
    pass, which the alignment of every frame would pay for.)"""
    d = np.asarray(depth_m)
    with np.errstate(invalid="ignore"):
        return np.asarray((d > tol.DEPTH_VALID_MIN_M) & (d < tol.DEPTH_VALID_MAX_M), dtype=bool)


def gt_valid(gt_m: npt.ArrayLike) -> npt.NDArray[np.bool_]:
    """Ground truth that counts (metrics, error maps, point-cloud errors): finite and above
    GT_VALID_MIN_M (1e-6 m). gt_m: any shape, float, meters; 0 = excluded. Same-shape bool."""
    g = np.asarray(gt_m)
    with np.errstate(invalid="ignore"):
        return np.asarray(np.isfinite(g) & (g > tol.GT_VALID_MIN_M), dtype=bool)


def finite_or_none(value: Any) -> float | None:
    """``value`` as a float, or None when it is None, NaN or infinite (JSON has no NaN).

    value: a Python or numpy number (or None)."""
    if value is None:
        return None
    v = float(value)
    return v if math.isfinite(v) else None
