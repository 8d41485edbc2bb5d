"""``none``: the prior is already metric (depth in meters, or disparity in 1/m) and is
returned as is: scale 1, shift 0, nothing fitted (the glass mask takes no part). Only for a
prior marked ``"metric": true`` in its prior.json."""

from __future__ import annotations

import time

from .common import AlignDiagnostics, Alignment, apply_alignment, valid_pixels
from .registry import FitCall, MethodSpec, register_method

__all__ = ["NONE", "fit_none"]


def fit_none(call: FitCall) -> Alignment:
    """The ``none`` method (:class:`~.registry.MethodSpec` fit): the prior as metric depth
    (depth (H, W) float32 meters, 0 = invalid); diagnostics count the valid pixels."""
    v = valid_pixels(call.prior, call.raw_m, valid=call.valid)
    depth = apply_alignment(call.prior, 1.0, 0.0, space=call.space)
    diag = AlignDiagnostics(n_valid=int(v.sum()), seconds=time.perf_counter() - call.t_start)
    return Alignment(1.0, 0.0, depth, "none", call.space, diag)


NONE = register_method(MethodSpec(
    "none", fit_none, label="None (metric prior)", metric_only=True, fits=False,
    description="no fit: a metric prior as is (scale 1, shift 0)"))
