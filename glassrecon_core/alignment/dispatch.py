"""``align(prior, raw, method)``: the one entry point of the alignment methods.

``global`` (:mod:`.global_fit`), ``local`` (:mod:`.local`, the published method),
``robust`` (:mod:`.robust`, ours) or ``none`` (the prior is already metric, depth or
disparity in 1/m: returned as is, scale 1, shift 0). ``space="disparity"``: the prior is a
disparity-like quantity; it is fitted against ``1 / raw`` and the result inverted back;
disparity <= ``DISPARITY_EPS`` gives depth 0. Valid pixels and the output: see
:mod:`.common`.
"""

from __future__ import annotations

import time
from dataclasses import asdict
from typing import Any

import numpy as np
import numpy.typing as npt

from glassrecon_core import tolerances as tol
from glassrecon_core.errors import AlignmentError

from .common import (
    METHODS,
    SPACES,
    AlignDiagnostics,
    Alignment,
    FloatArray,
    LocalOptions,
    Method,
    RobustOptions,
    Space,
    apply_alignment,
    as_image,
    inlier_fraction,
    parse_options,
    prepare,
    valid_pixels,
)
from .global_fit import fit_global
from .local import LocalDraws, align_local
from .range_guard import range_unit
from .robust import align_robust

__all__ = ["align"]


def align(
    prior: FloatArray,
    raw_m: FloatArray,
    method: Method,
    *,
    space: Space = "depth",
    valid: npt.NDArray[np.bool_] | None = None,
    mask: npt.NDArray[Any] | None = None,
    seed: int = 0,
    draws: LocalDraws | None = None,
    **options: Any,
) -> Alignment:
    """Align ``prior`` to ``raw_m`` with ``method``.

    prior: (H, W) float, relative depth (space "depth") or disparity-like (space
    "disparity"); non-finite = invalid. raw_m: (H, W) float sensor depth, meters; 0 / NaN
    = no reading. valid: optional (H, W) bool further restricting the fit pixels. mask:
    optional (H, W) glass mask (0 = not glass): pixels with mask > 0 are excluded from the
    fit (``robust`` ignores it when fewer than ``mask_min_valid`` of the valid pixels
    would remain). seed: random draws (local, robust). draws: precomputed
    :func:`draw_local_samples` for ``local`` (tests). options: :class:`LocalOptions`
    fields for ``local``, :class:`RobustOptions` fields for ``robust``; none for
    ``global`` / ``none``.

    Returns an :class:`Alignment`; depth (H, W) float32 meters, 0 = invalid. Raises
    AlignmentError on bad input, when fewer than 2 pixels are valid, or when the prior is
    constant over them (global least squares, the fallback of every method, is then
    undetermined). ``local`` with no candidate (every patch too sparse or every draw
    degenerate) falls back to global least squares (diagnostics.fallback says so).
    """
    t_start = time.perf_counter()
    if method not in METHODS:
        raise AlignmentError(f"align: unknown method {method!r}; choose one of {', '.join(METHODS)}")
    if space not in SPACES:
        raise AlignmentError(f"align: unknown space {space!r}; choose depth or disparity")
    if method in ("global", "none") and options:
        raise AlignmentError(f"align: method '{method}' takes no options, got {', '.join(sorted(options))}")
    lopts = parse_options(LocalOptions, method, options) if method == "local" else None
    ropts = parse_options(RobustOptions, method, options) if method == "robust" else None
    if draws is not None and method != "local":
        raise AlignmentError("align: precomputed draws are only used by method 'local'")
    p_img = as_image("prior", prior)
    r_img = as_image("raw depth", raw_m)
    if p_img.shape != r_img.shape:
        raise AlignmentError(f"align: prior is {p_img.shape[1]}x{p_img.shape[0]} but raw depth "
                             f"is {r_img.shape[1]}x{r_img.shape[0]}")
    if draws is not None and draws.shape != r_img.shape:
        raise AlignmentError(f"align: draws are for {draws.shape}, images are {r_img.shape}")

    if method == "none":
        v = valid_pixels(p_img, r_img, valid=valid)
        depth = apply_alignment(p_img, 1.0, 0.0, space=space)
        diag = AlignDiagnostics(n_valid=int(v.sum()),
                                seconds=time.perf_counter() - t_start)
        return Alignment(1.0, 0.0, depth, "none", space, diag)

    use_mask = mask is not None and (ropts is None or ropts.use_mask)
    ok = valid_pixels(p_img, r_img, valid=valid, mask=mask if use_mask else None)
    if use_mask and ropts is not None:
        base = valid_pixels(p_img, r_img, valid=valid)
        if ok.sum() < max(2, ropts.mask_min_valid * base.sum()):
            ok, use_mask = base, False
    n_valid = int(ok.sum())
    if n_valid < 2:
        raise AlignmentError(
            f"align: {n_valid} valid pixel(s); need raw depth in ({tol.DEPTH_VALID_MIN_M}, "
            f"{tol.DEPTH_VALID_MAX_M}) m where the prior is finite"
            + (" and outside the glass mask" if use_mask else "")
        )
    prep = prepare(p_img, r_img, ok, space)
    unit = range_unit(prep.p, prep.y)
    tau = ropts.inlier_threshold if ropts is not None else tol.ALIGN_DIAG_INLIER_REL
    if method == "global":
        s, t = fit_global(prep.p, prep.y)
        rms = float(np.sqrt(np.mean((s * prep.p + t - prep.y) ** 2)))
        diag = AlignDiagnostics(n_valid=n_valid, score=rms)
    elif method == "local":
        assert lopts is not None
        s, t, diag = align_local(prep, lopts, space, seed, draws)
    else:
        assert ropts is not None
        s, t, diag = align_robust(prep, ropts, space, seed, unit)
    depth = apply_alignment(p_img, s, t, space=space)
    diag = AlignDiagnostics(**{**asdict(diag),
                               "inlier_fraction": inlier_fraction(s, t, prep, space, tau),
                               "inlier_threshold": tau, "mask_used": bool(use_mask),
                               "range_ratio": float(s) / unit,
                               "seconds": time.perf_counter() - t_start})
    return Alignment(float(s), float(t), depth, method, space, diag)
