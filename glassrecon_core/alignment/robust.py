"""``robust`` (ours; docs/alignment.md): glass never returns a surface in front of itself.

On glass the raw depth is missing or BEHIND the true surface. Candidates come from small
local draws (:func:`~.local.draw_local_samples`) plus the global fit; each is scored on a
pixel subsample with a one-sided truncated cost of the relative residual
(:func:`~.common.rel_residual`: raw far behind the prediction costs a constant, raw in front
of it costs more and more); the best few are refit on their inliers (LO-RANSAC) and the
winner is polished towards the relative-L1 fit of the pixels it explains. Uses ``mask``
(glass) to exclude pixels when given; needs none. Range guard (:mod:`.range_guard`): the
returned scale is positive and never collapses the prior's range; a winner that compresses
the range below ``collapse_ratio`` of the sensor's is kept only if it beats global least
squares on the same one-sided cost with a flat inner band (``collapse_band`` x tau), else
least squares is used. Options: :class:`~.common.RobustOptions`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from glassrecon_core import tolerances as tol
from glassrecon_core.errors import AlignmentError

from .common import AlignDiagnostics, Alignment, Prepared, RobustOptions, Space, rel_residual
from .cost import robust_limits, robust_work
from .fit import affine_fit
from .global_fit import fit_global
from .local import draw_local_samples, local_candidates
from .range_guard import flat_cost
from .registry import FitCall, MethodSpec, register_method

__all__ = ["ROBUST", "align_robust", "fit_robust"]


def _robust_cost(e: npt.NDArray[Any], tau: float, front_weight: float,
                 front_cap: float) -> npt.NDArray[Any]:
    """Per-pixel cost (same shape) of relative residuals e (any shape; e > 0: raw behind the
    prediction), with z = -e / tau (z > 0: raw in front): min(z^2, 1) for z <= 1 (raw within
    tau, or behind the prediction: saturates at 1); z > 1 (raw in front by more than tau):
    1 + front_weight * (min(z, front_cap) - 1)."""
    z = e * (-1.0 / tau)  # z > 0: raw in front of the prediction
    inner = np.minimum(z * z, 1.0)
    front = np.minimum(np.maximum(z, 1.0), front_cap)
    front -= 1.0
    front *= front_weight
    inner += front
    return inner


def _robust_linear(prep: Prepared, space: Space, sel: npt.NDArray[np.int64] | slice
                   ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], float]:
    """e = s * U + t * V + c0 at the selected valid pixels."""
    p = prep.p[sel]
    r = prep.raw[sel]
    if space == "depth":
        return -p / r, -1.0 / r, 1.0
    return p * r, r, -1.0


def align_robust(prep: Prepared, opts: RobustOptions, space: Space, seed: int,
                 unit: float) -> tuple[float, float, AlignDiagnostics]:
    """(scale, shift, diagnostics) of ``robust`` on prepared inputs, random draws from
    ``seed``; unit: :func:`~.range_guard.range_unit` of the inputs (the range guard's scale)."""
    n = int(prep.p.size)
    tau = float(opts.inlier_threshold)
    rng = np.random.default_rng(seed)
    draws = draw_local_samples(prep.valid, rows=opts.rows, cols=opts.cols,
                               iterations=opts.iterations, sample_size=opts.sample_size,
                               seed=rng)
    s, t, keep = local_candidates(prep.prior, prep.raw_img, draws, space=space,
                                  det_eps=opts.det_eps)
    gfit: tuple[float, float] | None = None
    try:  # the global fit joins the pool (draw index -1)
        gfit = fit_global(prep.p, prep.y)
        s, t, keep = np.append(s, gfit[0]), np.append(t, gfit[1]), np.append(keep, -1)
    except AlignmentError:
        if s.size == 0:
            raise
    n_cand = int(s.size)
    cost_args = (tau, opts.front_weight, opts.front_cap)
    # 1. screen every candidate on a random pixel subsample (float32, chunked)
    m1 = min(n, opts.screen_pixels)
    sub1 = np.sort(rng.choice(n, size=m1, replace=False)) if m1 < n else np.arange(n)
    U, V, c0 = _robust_linear(prep, space, sub1)
    U32, V32 = U.astype(np.float32), V.astype(np.float32)
    s32, t32 = s.astype(np.float32), t.astype(np.float32)
    score = np.empty(n_cand)
    chunk = max(1, (1 << 20) // max(m1, 1))
    for a in range(0, n_cand, chunk):
        b = min(n_cand, a + chunk)
        e32 = s32[a:b, None] * U32[None, :] + t32[a:b, None] * V32[None, :] + np.float32(c0)
        score[a:b] = _robust_cost(e32, *cost_args).mean(axis=1)
    top = np.argsort(score, kind="stable")[: opts.top_k]
    # 2. refine the best on a larger subsample: least squares on their inliers (LO-RANSAC)
    m2 = min(n, opts.refine_pixels)
    sub2 = np.sort(rng.choice(n, size=m2, replace=False)) if m2 < n else np.arange(n)
    best = (math.inf, 0.0, 0.0, -1, False)
    for c in top:
        si, ti = float(s[c]), float(t[c])
        e = rel_residual(si, ti, prep, space, sub2)
        cost = float(_robust_cost(e, *cost_args).mean())
        if cost < best[0]:
            best = (cost, si, ti, int(keep[c]), False)
        for _ in range(opts.refine_iterations):
            fit = _refit_inliers(prep, space, sub2, e, tau)
            if fit is None:
                break
            si, ti = fit
            e = rel_residual(si, ti, prep, space, sub2)
            cost = float(_robust_cost(e, *cost_args).mean())
            if cost < best[0]:
                best = (cost, si, ti, int(keep[c]), True)
    _, bs, bt, draw, refined = best
    # 3. polish the winner on a large subsample (every valid pixel if fewer)
    m3 = min(n, opts.polish_pixels)
    every = np.sort(rng.choice(n, size=m3, replace=False)) if m3 < n else np.arange(n)
    e = rel_residual(bs, bt, prep, space, every)
    cost = float(_robust_cost(e, *cost_args).mean())
    if opts.polish == "l1":
        # relative-L1 (what AbsRel measures) over the plausible band |e| <= band * tau,
        # by iteratively reweighted least squares; glass (e >> tau) stays out
        n_inl = int((np.abs(e) <= tau).sum())
        for _ in range(opts.polish_iterations):
            # band half-width from the fit's own spread: clip(k * sigma, tau, band * tau),
            # sigma = 1.4826 * median |e| over |e| <= band * tau (robust)
            near = np.abs(e[np.abs(e) <= opts.polish_band * tau])
            sigma = 1.4826 * float(np.median(near)) if near.size else 0.0
            half = min(max(opts.polish_sigma * sigma, tau), opts.polish_band * tau)
            in_band = np.abs(e) <= half
            band = every[in_band]
            if band.size < 2:
                break
            w = 1.0 / np.maximum(np.abs(e[in_band]), tol.ALIGN_IRLS_FLOOR)
            fit = _refit_weighted(prep, space, band, w)
            if fit is None:
                break
            e_new = rel_residual(fit[0], fit[1], prep, space, every)
            if (np.abs(e_new) <= tau).sum() < opts.polish_keep * n_inl:
                break
            (bs, bt), e, refined = fit, e_new, True
        cost = float(_robust_cost(e, *cost_args).mean())
    else:
        for _ in range(opts.polish_iterations):
            fit = _refit_inliers(prep, space, every, e, tau)
            if fit is None:
                break
            e_new = rel_residual(fit[0], fit[1], prep, space, every)
            cost_new = float(_robust_cost(e_new, *cost_args).mean())
            if not cost_new <= cost:
                break
            (bs, bt), e, cost, refined = fit, e_new, cost_new, True
    fallback = None
    if opts.range_guard:
        # 4. range guard (docs/alignment.md, "Degenerate fits"): on a scene dominated by one
        # flat surface, a near-constant prediction fits that surface better than the prior
        # can (the prior's own distortion costs the correct fit there) and leaves the rest
        # behind it at cost 1: it can win the one-sided cost. A winner that compresses the
        # prior's range must also beat least squares without that reward (flat inner band).
        floor = tol.ALIGN_RANGE_MIN_RATIO * unit
        if not bs >= opts.collapse_ratio * unit and gfit is not None and gfit[0] >= floor:
            flat = opts.collapse_band * tau
            ge = rel_residual(gfit[0], gfit[1], prep, space, every)
            if (flat_cost(ge, flat, opts.front_weight, opts.front_cap)
                    < flat_cost(e, flat, opts.front_weight, opts.front_cap)):
                (bs, bt), e, draw, refined = gfit, ge, -1, False
                fallback = "global: range collapse"
        if not bs >= floor:  # never a non-positive or range-collapsing scale
            inl = np.abs(e) <= tau
            pivot = float(np.median(prep.p[every[inl]] if inl.any() else prep.p[every]))
            bt, bs = bt + (bs - floor) * pivot, floor
            fallback, refined = "robust: scale raised to the range floor", True
            e = rel_residual(bs, bt, prep, space, every)
        if fallback is not None:
            cost = float(_robust_cost(e, *cost_args).mean())
    patch = int(draws.patch[draw]) if draw >= 0 else -1
    return bs, bt, AlignDiagnostics(
        n_valid=n, n_candidates=n_cand, chosen_candidate=-1 if refined else draw,
        chosen_patch=patch, score=cost, inlier_threshold=tau, fallback=fallback,
        n_exact_scored=int(min(opts.top_k, n_cand)))


def _refit_inliers(prep: Prepared, space: Space, sel: npt.NDArray[np.int64],
                   e: npt.NDArray[np.float64], tau: float) -> tuple[float, float] | None:
    """Least squares of the relative residual over the inliers |e| <= tau of ``sel``:
    depth: sum ((raw - s p - t) / raw)^2; disparity: sum (s p raw + t raw - 1)^2.
    None when fewer than 2 inliers or the prior is constant over them."""
    inl = sel[np.abs(e) <= tau]
    if inl.size < 2:
        return None
    return _refit_weighted(prep, space, inl, np.ones(inl.size))


def _refit_weighted(prep: Prepared, space: Space, sel: npt.NDArray[np.int64],
                    w: npt.NDArray[np.float64]) -> tuple[float, float] | None:
    """Weighted least squares of the relative residual e over pixels ``sel`` with
    weights ``w``: minimises sum w e^2. None if degenerate."""
    p = prep.p[sel]
    r = prep.raw[sel]
    try:
        if space == "depth":
            return fit_global(p, r, weights=w / (r * r))
        return fit_global(p, 1.0 / r, weights=w * r * r)
    except AlignmentError:
        return None


def fit_robust(call: FitCall, *, method: str = "robust") -> Alignment:
    """The ``robust`` method (:class:`~.registry.MethodSpec` fit) with ``call.options``
    (:class:`RobustOptions`; its ``use_mask`` and ``mask_min_valid`` decide whether
    ``call.mask`` is used). ``method``: the name the result carries (``planes`` calls it
    for its fit)."""
    opts: RobustOptions = call.options if call.options is not None else RobustOptions()

    def solve(prep: Prepared, c: FitCall, unit: float) -> tuple[float, float, AlignDiagnostics]:
        return align_robust(prep, opts, c.space, c.seed, unit)

    return affine_fit(call, solve, method=method, use_mask=opts.use_mask,
                      mask_min_valid=opts.mask_min_valid, inlier_threshold=opts.inlier_threshold)


ROBUST = register_method(MethodSpec(
    "robust", fit_robust, options=RobustOptions, cost=robust_work, limits=robust_limits,
    label="Robust (ours)", default=True,
    description="ours: draws scored by a one-sided robust cost, refitted and polished towards "
                "relative L1, with a range guard"))
