"""``local``: the published local RANSAC, as in the authors' release.

A 4x4 grid (rows and columns beyond ``4 * (H // 4)``, ``4 * (W // 4)`` are never sampled);
per patch 100 draws of 10 valid pixels without replacement; a 2x2 least-squares fit per
draw (draws with ``|det| < 1e-8`` of the normal matrix are skipped); every candidate is
scored by ``sum |s * prior + t - target|`` over ALL valid pixels of the image and the lowest
wins (first in draw order on ties); patches with fewer than 10 valid pixels are skipped; no
candidate at all -> global least squares. Vectorised: the exact L1 score of every candidate
is bounded (:func:`~.l1bound.select_l1`), only the candidates that could still win are
summed exactly, and the finalists are rescored with the arithmetic of the plain loop
(:func:`~.reference.plain_local_loop`), so both pick the same candidate from the same
draws (:func:`draw_local_samples`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from glassrecon_core import tolerances as tol
from glassrecon_core.errors import AlignmentError

from .common import AlignDiagnostics, Alignment, FloatArray, LocalOptions, Prepared, Space, gather
from .cost import local_limits, local_work
from .fit import affine_fit
from .global_fit import fit_global
from .l1bound import select_l1
from .registry import FitCall, MethodSpec, register_method

__all__ = ["LOCAL", "LocalDraws", "align_local", "draw_local_samples", "fit_draws", "fit_local",
           "fit_one", "local_candidates"]


@dataclass(frozen=True)
class LocalDraws:
    """Random pixel draws of the local RANSAC.

    indices: (C, M) int64 flat pixel indices (row * W + col) into the (H, W) image, one
    row per draw, distinct within a row. patch: (C,) int32 patch id (row-major) of each
    draw. shape: (H, W). n_patches_skipped: patches with too few valid pixels.
    """

    indices: npt.NDArray[np.int64]
    patch: npt.NDArray[np.int32]
    shape: tuple[int, int]
    n_patches_skipped: int = 0


def _draw_rows(rng: np.random.Generator, n: int, k: int, m: int) -> npt.NDArray[np.int64]:
    """k rows of m distinct integers in [0, n), each row uniform over distinct tuples."""
    if n < 4 * m * m:
        base = np.broadcast_to(np.arange(n, dtype=np.int64), (k, n))
        return np.ascontiguousarray(rng.permuted(base, axis=1)[:, :m])
    out = rng.integers(0, n, size=(k, m), dtype=np.int64)
    while True:  # rejection of rows with a repeat: exact and, for n >= 4 m^2, fast
        srt = np.sort(out, axis=1)
        bad = (srt[:, 1:] == srt[:, :-1]).any(axis=1)
        nb = int(bad.sum())
        if nb == 0:
            return out
        out[bad] = rng.integers(0, n, size=(nb, m), dtype=np.int64)


def draw_local_samples(
    valid: npt.NDArray[np.bool_],
    *,
    rows: int = 4,
    cols: int = 4,
    iterations: int = 100,
    sample_size: int = 10,
    min_patch_valid: int | None = None,
    seed: int | np.random.Generator = 0,
) -> LocalDraws:
    """Draws of the local RANSAC, shared by the vectorised and the plain implementation.

    valid: (H, W) bool. The image is cut into ``rows x cols`` patches of ``H // rows`` by
    ``W // cols`` pixels (remainder rows / columns are never sampled, as in the release);
    for each patch in row-major order with at least ``max(sample_size, min_patch_valid)``
    valid pixels, ``iterations`` draws of ``sample_size`` distinct valid pixels. Same
    seed, same draws.
    """
    v = np.asarray(valid, dtype=bool)
    if v.ndim != 2:
        raise AlignmentError(f"align: valid mask must be (H, W), got {v.shape}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    H, W = v.shape
    rs, cs = H // rows, W // cols
    need = max(sample_size, min_patch_valid or 0)
    idx_parts: list[npt.NDArray[np.int64]] = []
    patch_parts: list[npt.NDArray[np.int32]] = []
    skipped = 0
    for r in range(rows):
        for c in range(cols):
            if rs == 0 or cs == 0:
                skipped += 1
                continue
            loc = np.flatnonzero(v[r * rs:(r + 1) * rs, c * cs:(c + 1) * cs])
            if loc.size < need:
                skipped += 1
                continue
            pick = loc[_draw_rows(rng, int(loc.size), iterations, sample_size)]
            glob = (r * rs + pick // cs) * W + (c * cs + pick % cs)
            idx_parts.append(glob.astype(np.int64))
            patch_parts.append(np.full(iterations, r * cols + c, dtype=np.int32))
    if idx_parts:
        indices = np.concatenate(idx_parts)
        patch = np.concatenate(patch_parts)
    else:
        indices = np.zeros((0, sample_size), dtype=np.int64)
        patch = np.zeros(0, dtype=np.int32)
    return LocalDraws(indices=indices, patch=patch, shape=(H, W), n_patches_skipped=skipped)


def fit_draws(
    prior: FloatArray,
    raw_m: FloatArray,
    indices: npt.NDArray[np.int64],
    *,
    space: Space = "depth",
    det_eps: float = tol.DET_EPS,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    """2x2 least squares per draw (vectorised).

    prior: (H, W) float prior; raw_m: (H, W) float sensor depth, meters (valid at every
    drawn pixel). indices: (C, M) flat pixel indices (:class:`LocalDraws`). Fits
    ``s * prior + t`` to raw (depth space) or 1 / raw (disparity space) in float64.
    Returns scale (C,), shift (C,) and ok (C,) bool; ok is False where |det| of the
    normal matrix [[sum p^2, sum p], [sum p, M]] is < det_eps (scale and shift are then
    0). Sums run in column order: the same arithmetic as the plain loop's per-draw fit.
    """
    c, m = indices.shape
    p, y = gather(np.asarray(prior).ravel(), np.asarray(raw_m).ravel(), indices, space)
    a00 = p[:, 0] * p[:, 0]
    a01 = p[:, 0].copy()
    b0 = p[:, 0] * y[:, 0]
    b1 = y[:, 0].copy()
    for k in range(1, m):
        a00 = a00 + p[:, k] * p[:, k]
        a01 = a01 + p[:, k]
        b0 = b0 + p[:, k] * y[:, k]
        b1 = b1 + y[:, k]
    a11 = float(m)
    det = a00 * a11 - a01 * a01
    ok = np.abs(det) >= det_eps
    safe = np.where(ok, det, 1.0)
    s = np.where(ok, (a11 * b0 - a01 * b1) / safe, 0.0)
    t = np.where(ok, (a00 * b1 - a01 * b0) / safe, 0.0)
    ok &= np.isfinite(s) & np.isfinite(t)
    return s, t, ok


def fit_one(p: npt.NDArray[np.float64], y: npt.NDArray[np.float64],
            det_eps: float) -> tuple[float, float] | None:
    """One draw's 2x2 least squares (p, y: (M,) float64 prior and target), scalar
    arithmetic in the same order as :func:`fit_draws`; None when skipped (|det| < det_eps
    or a non-finite fit)."""
    a00 = float(p[0]) * float(p[0])
    a01 = float(p[0])
    b0 = float(p[0]) * float(y[0])
    b1 = float(y[0])
    for k in range(1, p.size):
        pk, yk = float(p[k]), float(y[k])
        a00 = a00 + pk * pk
        a01 = a01 + pk
        b0 = b0 + pk * yk
        b1 = b1 + yk
    a11 = float(p.size)
    det = a00 * a11 - a01 * a01
    if abs(det) < det_eps:
        return None
    s = (a11 * b0 - a01 * b1) / det
    t = (a00 * b1 - a01 * b0) / det
    if not (math.isfinite(s) and math.isfinite(t)):
        return None
    return s, t


def local_candidates(
    prior: FloatArray,
    raw_m: FloatArray,
    draws: LocalDraws,
    *,
    space: Space = "depth",
    det_eps: float = tol.DET_EPS,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Candidates (scale, shift) of the draws whose fit is not skipped, and their draw
    indices (so ``chosen_candidate`` refers to the draw order). prior, raw_m: (H, W)."""
    if draws.indices.shape[0] == 0:
        e = np.zeros(0)
        return e, e, np.zeros(0, dtype=np.int64)
    s, t, ok = fit_draws(prior, raw_m, draws.indices, space=space, det_eps=det_eps)
    keep = np.flatnonzero(ok)
    return s[keep], t[keep], keep.astype(np.int64)


def align_local(prep: Prepared, opts: LocalOptions, space: Space, seed: int,
                draws: LocalDraws | None) -> tuple[float, float, AlignDiagnostics]:
    """(scale, shift, diagnostics) of ``local`` on prepared inputs (``draws``: given, or drawn
    from ``seed``)."""
    if draws is None:
        draws = draw_local_samples(prep.valid, rows=opts.rows, cols=opts.cols,
                                   iterations=opts.iterations, sample_size=opts.sample_size,
                                   min_patch_valid=opts.min_patch_valid, seed=seed)
    s, t, keep = local_candidates(prep.prior, prep.raw_img, draws, space=space,
                                  det_eps=opts.det_eps)
    if s.size == 0:
        gs, gt = fit_global(prep.p, prep.y)
        return gs, gt, AlignDiagnostics(n_valid=int(prep.p.size), n_candidates=0,
                                        fallback="global: no candidate")
    c, score, n_exact = select_l1(s, t, prep.p, prep.y)
    draw = int(keep[c])
    return float(s[c]), float(t[c]), AlignDiagnostics(
        n_valid=int(prep.p.size), n_candidates=int(s.size), chosen_candidate=draw,
        chosen_patch=int(draws.patch[draw]), score=score, n_exact_scored=n_exact)


def fit_local(call: FitCall) -> Alignment:
    """The ``local`` method (:class:`~.registry.MethodSpec` fit): the published local
    RANSAC with ``call.options`` (:class:`LocalOptions`) and ``call.draws`` when given."""
    opts: LocalOptions = call.options

    def solve(prep: Prepared, c: FitCall, _unit: float) -> tuple[float, float, AlignDiagnostics]:
        return align_local(prep, opts, c.space, c.seed, c.draws)

    return affine_fit(call, solve, method="local")


LOCAL = register_method(MethodSpec(
    "local", fit_local, options=LocalOptions, cost=local_work, limits=local_limits,
    label="Local RANSAC", default=True, takes_draws=True,
    description="the published local RANSAC: a grid of patches, random draws, the lowest L1 "
                "over the whole image wins"))
