"""The reference implementation of ``local``: the straightforward loop over patches and
draws of the authors' release, for tests and the benchmark (slow)."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import numpy.typing as npt

from glassrecon_core import tolerances as tol
from glassrecon_core.errors import AlignmentError

from .common import (
    AlignDiagnostics,
    Alignment,
    FloatArray,
    LocalOptions,
    Space,
    apply_alignment,
    as_image,
    gather,
    inlier_fraction,
    parse_options,
    prepare,
    valid_pixels,
)
from .global_fit import fit_global
from .l1bound import l1_error
from .local import LocalDraws, draw_local_samples, fit_one

__all__ = ["plain_local_loop"]


def plain_local_loop(
    prior: FloatArray,
    raw_m: FloatArray,
    *,
    space: Space = "depth",
    valid: npt.NDArray[np.bool_] | None = None,
    mask: npt.NDArray[Any] | None = None,
    seed: int = 0,
    draws: LocalDraws | None = None,
    **options: Any,
) -> Alignment:
    """Reference implementation of ``local``: the straightforward loop over patches and
    draws (as the authors' release), scoring each candidate over all valid pixels. Same
    draws (:func:`draw_local_samples`, same seed) and arithmetic as the vectorised
    ``align(..., "local")``, so both pick the same candidate. Slow: for tests and the
    benchmark only. Arguments as :func:`align`."""
    t_start = time.perf_counter()
    opts = parse_options(LocalOptions, "local", options)
    p_img = as_image("prior", prior)
    r_img = as_image("raw depth", raw_m)
    ok = valid_pixels(p_img, r_img, valid=valid, mask=mask)
    n_valid = int(ok.sum())
    if n_valid < 2:
        raise AlignmentError(f"align: {n_valid} valid pixel(s)")
    prep = prepare(p_img, r_img, ok, space)
    if draws is None:
        draws = draw_local_samples(ok, rows=opts.rows, cols=opts.cols,
                                   iterations=opts.iterations, sample_size=opts.sample_size,
                                   min_patch_valid=opts.min_patch_valid, seed=seed)
    best_err, best_s, best_t, best_c, n_cand = math.inf, 1.0, 0.0, -1, 0
    p_flat, r_flat = p_img.ravel(), r_img.ravel()
    for c in range(draws.indices.shape[0]):
        idx = draws.indices[c]
        pd, yd = gather(p_flat, r_flat, idx, space)
        fit = fit_one(pd, yd, opts.det_eps)
        if fit is None:
            continue
        n_cand += 1
        err = l1_error(fit[0], fit[1], prep.p, prep.y)
        if err < best_err:
            best_err, best_s, best_t, best_c = err, fit[0], fit[1], c
    fallback = None
    if best_c < 0:
        best_s, best_t = fit_global(prep.p, prep.y)
        fallback = "global: no candidate"
    depth = apply_alignment(p_img, best_s, best_t, space=space)
    diag = AlignDiagnostics(
        n_valid=n_valid, n_candidates=n_cand, chosen_candidate=best_c,
        chosen_patch=int(draws.patch[best_c]) if best_c >= 0 else -1,
        inlier_fraction=inlier_fraction(best_s, best_t, prep, space, tol.ALIGN_DIAG_INLIER_REL),
        inlier_threshold=tol.ALIGN_DIAG_INLIER_REL, fallback=fallback,
        score=best_err if best_c >= 0 else float("nan"), n_exact_scored=n_cand,
        seconds=time.perf_counter() - t_start)
    return Alignment(float(best_s), float(best_t), depth, "local", space, diag)
