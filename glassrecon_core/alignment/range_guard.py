"""The range statistic of ``robust``'s range guard (docs/alignment.md, "Degenerate fits"):
how much of the sensor's depth range an aligned prior spans (:func:`range_ratio`), the
scale at which it spans all of it (:func:`range_unit`), and the one-sided cost with a flat
inner band that decides whether a range-compressing winner beats least squares
(:func:`flat_cost`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from glassrecon_core import tolerances as tol
from glassrecon_core.errors import AlignmentError

from .common import FloatArray, Space, prepare, valid_pixels

__all__ = ["flat_cost", "range_ratio", "range_unit"]

#: At most this many valid pixels (every k-th in raster order) give the range statistics.
_RANGE_PIXELS = 8192


def range_unit(p: npt.NDArray[np.float64], y: npt.NDArray[np.float64]) -> float:
    """The sensor's robust range over the prior's, in the fitting space: the scale at which
    the aligned prior spans the sensor's range (> 0).

    p, y: (N,) prior and target at the valid pixels. Over every k-th pixel (m of them),
    k = ceil(N / 8192): range(x) = x_(hi) - x_(lo), the order statistics (0-based, sorted)
    lo = floor(q (m - 1)), hi = ceil((1 - q) (m - 1)), q = ALIGN_RANGE_QUANTILE (0.01). The
    target's range counts as at least ALIGN_RANGE_LEVEL_REL x max(|y_(lo)|, |y_(hi)|); a
    prior whose range is 0 there uses its full range over all N (1.0 if that is 0 too).
    """
    step = max(1, -(-p.size // _RANGE_PIXELS))
    ps, ys = p[::step], y[::step]
    m = ps.size
    q = tol.ALIGN_RANGE_QUANTILE
    lo, hi = int(math.floor(q * (m - 1))), int(math.ceil((1.0 - q) * (m - 1)))
    pk, yk = np.partition(ps, (lo, hi)), np.partition(ys, (lo, hi))
    rp = float(pk[hi] - pk[lo])
    if not rp > 0:
        rp = float(p.max() - p.min())
    ylo, yhi = float(yk[lo]), float(yk[hi])
    ry = max(yhi - ylo, tol.ALIGN_RANGE_LEVEL_REL * max(abs(ylo), abs(yhi)))
    return ry / rp if rp > 0 and ry > 0 else 1.0


def range_ratio(
    prior: FloatArray,
    raw_m: FloatArray,
    scale: float,
    *,
    space: Space = "depth",
    valid: npt.NDArray[np.bool_] | None = None,
    mask: npt.NDArray[Any] | None = None,
) -> float:
    """How much of the sensor's depth range the aligned prior spans: a float, unitless.

    prior: (H, W) float prior; raw_m: (H, W) float sensor depth, meters; scale: the
    alignment's scale in the fitting space (depth: m per prior unit; disparity: 1/m per
    prior unit); valid, mask: as :func:`~glassrecon_core.alignment.align` (the fit's pixels,
    :func:`~.common.valid_pixels`). Returns ``scale * range(prior) / range(target)`` over
    the valid pixels, target = raw depth (depth space) or 1 / raw (disparity space), range =
    99th minus 1st percentile (order statistics of every k-th valid pixel in raster order,
    k = ceil(n / 8192); the target's range is at least 0.1 % of its level). 1 for a correct
    fit of an exact prior; about 0 for a near-constant prediction; negative for a negative
    scale. ``robust`` never returns a fit below ``ALIGN_RANGE_MIN_RATIO`` (1e-4): a fit below
    is *range-collapsing*.
    Raises AlignmentError when fewer than 2 pixels are valid.
    """
    ok = valid_pixels(prior, raw_m, valid=valid, mask=mask)
    if int(ok.sum()) < 2:
        raise AlignmentError(f"align: {int(ok.sum())} valid pixel(s); need at least 2")
    prep = prepare(np.asarray(prior), np.asarray(raw_m), ok, space)
    return float(scale) / range_unit(prep.p, prep.y)


def flat_cost(e: npt.NDArray[np.float64], band: float, front_weight: float,
              front_cap: float) -> float:
    """Mean one-sided cost with a flat inner band (the range guard's tie-break) of relative
    residuals e (N,): with z = -e / band, 0 for |z| <= 1, 1 for z < -1 (raw behind), 1 +
    front_weight * (min(z, front_cap) - 1) for z > 1 (raw in front). Unlike robust's own
    cost it does not reward a fit for being tighter than ``band`` on the pixels it explains."""
    z = e * (-1.0 / band)
    c = (np.abs(z) > 1.0).astype(np.float64)
    c += front_weight * (np.minimum(np.maximum(z, 1.0), front_cap) - 1.0)
    return float(c.mean())
