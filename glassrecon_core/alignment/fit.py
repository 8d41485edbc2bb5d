"""The shared steps of an affine method's fit (``s * prior + t`` in the fitting space):
the valid pixels (with or without the glass mask), the prepared inputs, the method's own
solve, then the aligned depth and the diagnostics every method reports (inlier fraction,
range ratio, mask use, seconds). ``global``, ``local``, ``robust`` and a new affine method
are each one ``solve``: :func:`affine_fit`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict

from glassrecon_core import tolerances as tol
from glassrecon_core.errors import AlignmentError

from .common import (
    AlignDiagnostics,
    Alignment,
    Prepared,
    apply_alignment,
    inlier_fraction,
    prepare,
    valid_pixels,
)
from .range_guard import range_unit
from .registry import FitCall

__all__ = ["Solve", "affine_fit"]

#: ``solve(prepared, call, unit) -> (scale, shift, diagnostics)``: a method's fit on the
#: prepared valid pixels (unit: :func:`~.range_guard.range_unit` of them, the range
#: guard's scale); the diagnostics' inlier fraction, range ratio, mask use and seconds
#: are filled in by :func:`affine_fit`.
Solve = Callable[[Prepared, FitCall, float], tuple[float, float, AlignDiagnostics]]


def affine_fit(call: FitCall, solve: Solve, *, method: str, use_mask: bool = True,
               mask_min_valid: float | None = None,
               inlier_threshold: float = tol.ALIGN_DIAG_INLIER_REL) -> Alignment:
    """The :class:`Alignment` of ``method`` whose fit is ``solve`` (see :data:`Solve`).

    use_mask: leave ``call.mask``'s glass pixels out (when given); mask_min_valid: when
    fewer than this share of the valid pixels remain outside the mask, it is ignored
    (None: never). inlier_threshold: the relative residual of the diagnostics' inliers.
    AlignmentError when fewer than 2 pixels are valid."""
    p_img, r_img, mask = call.prior, call.raw_m, call.mask
    use = mask is not None and use_mask
    ok = valid_pixels(p_img, r_img, valid=call.valid, mask=mask if use else None)
    if use and mask_min_valid is not None:
        base = valid_pixels(p_img, r_img, valid=call.valid)
        if ok.sum() < max(2, mask_min_valid * base.sum()):
            ok, use = base, False
    n_valid = int(ok.sum())
    if n_valid < 2:
        raise AlignmentError(
            f"align: {n_valid} valid pixel(s); need raw depth in ({tol.DEPTH_VALID_MIN_M}, "
            f"{tol.DEPTH_VALID_MAX_M}) m where the prior is finite"
            + (" and outside the glass mask" if use else "")
        )
    prep = prepare(p_img, r_img, ok, call.space)
    unit = range_unit(prep.p, prep.y)
    s, t, diag = solve(prep, call, unit)
    depth = apply_alignment(p_img, s, t, space=call.space)
    diag = AlignDiagnostics(**{**asdict(diag),
                               "inlier_fraction": inlier_fraction(s, t, prep, call.space,
                                                                  inlier_threshold),
                               "inlier_threshold": inlier_threshold, "mask_used": bool(use),
                               "range_ratio": float(s) / unit,
                               "seconds": time.perf_counter() - call.t_start})
    return Alignment(float(s), float(t), depth, method, call.space, diag)
