"""``global``: closed-form least squares of ``s * prior + t`` against the target over every
valid pixel (MiDaS). Biased by glass: see-through and missing returns all vote. Also the
fallback of every method and a candidate of ``robust``."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from glassrecon_core import tolerances as tol
from glassrecon_core.errors import AlignmentError

from .common import AlignDiagnostics, Alignment, Prepared
from .fit import affine_fit
from .registry import FitCall, MethodSpec, register_method

__all__ = ["GLOBAL", "fit_global", "fit_global_method"]


def _dot(a: npt.NDArray[np.float64], b: npt.NDArray[np.float64]) -> float:
    """Single-threaded dot product (einsum: no BLAS threads, which stall on busy hosts
    and oversubscribe worker processes)."""
    return float(np.einsum("i,i->", a, b))


def fit_global(
    prior_v: npt.NDArray[np.float64],
    target_v: npt.NDArray[np.float64],
    *,
    weights: npt.NDArray[np.float64] | None = None,
) -> tuple[float, float]:
    """Closed-form (weighted) least squares of ``s * prior + t`` against ``target``.

    prior_v, target_v: (N,) float64 over valid pixels (prior units; target in the fitting
    space). weights: optional (N,) positive. Centred normal equations for accuracy.
    Raises AlignmentError when fewer than 2 pixels or the prior is constant over them.
    """
    n = prior_v.size
    if n < 2:
        raise AlignmentError(f"align: need at least 2 valid pixels, got {n}")
    w = np.ones(n) if weights is None else weights
    wsum = float(w.sum())
    if not (wsum > 0 and math.isfinite(wsum)):
        raise AlignmentError("align: least-squares weights must be positive and finite")
    pm = _dot(w, prior_v) / wsum
    ym = _dot(w, target_v) / wsum
    dp = prior_v - pm
    wdp = w * dp
    spp = _dot(wdp, dp)
    spy = _dot(wdp, target_v - ym)
    scale_ref = max(float(np.abs(prior_v).max()), tol.DET_EPS)
    if not spp > (tol.PRIOR_CONSTANT_REL * scale_ref) ** 2 * wsum:
        raise AlignmentError(
            f"align: the prior is constant over the {n} valid pixels; scale and shift "
            "are undetermined"
        )
    s = spy / spp
    return float(s), float(ym - s * pm)


def _solve(prep: Prepared, _call: FitCall, _unit: float) -> tuple[float, float, AlignDiagnostics]:
    s, t = fit_global(prep.p, prep.y)
    rms = float(np.sqrt(np.mean((s * prep.p + t - prep.y) ** 2)))
    return s, t, AlignDiagnostics(n_valid=int(prep.p.size), score=rms)


def fit_global_method(call: FitCall) -> Alignment:
    """The ``global`` method (:class:`~.registry.MethodSpec` fit): least squares over every
    valid pixel (without the glass pixels when a mask is given)."""
    return affine_fit(call, _solve, method="global")


GLOBAL = register_method(MethodSpec(
    "global", fit_global_method, label="Global LS", default=True,
    description="closed-form least squares over every valid pixel (MiDaS)"))
