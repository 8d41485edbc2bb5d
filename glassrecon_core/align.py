"""Affine alignment of a relative depth prior to metric sensor depth.

Methods (``align(prior, raw, method, ...)``):

``global``
    Closed-form least squares of ``s * prior + t`` against the target over every valid
    pixel (MiDaS). Biased by glass: see-through and missing returns all vote.
``local``
    The published local RANSAC, as in the authors' release: a 4x4 grid (rows and columns
    beyond ``4 * (H // 4)``, ``4 * (W // 4)`` are never sampled); per patch 100 draws of
    10 valid pixels without replacement; a 2x2 least-squares fit per draw (draws with
    ``|det| < 1e-8`` of the normal matrix are skipped); every candidate is scored by
    ``sum |s * prior + t - target|`` over ALL valid pixels of the image and the lowest
    wins (first in draw order on ties); patches with fewer than 10 valid pixels are
    skipped; no candidate at all -> global least squares. Vectorised: the exact L1 score
    of every candidate is bounded from a bucketed reference residual (``_select_l1``),
    only the candidates that could still win are summed exactly, and the finalists are
    rescored with the arithmetic of :func:`plain_local_loop`, so both pick the same
    candidate from the same draws (:func:`draw_local_samples`).
``robust``
    Ours (see docs/alignment.md). Glass never returns a surface in front of itself: on
    glass the raw depth is missing or BEHIND the true surface. Candidates come from
    small local draws; each is scored on a pixel subsample with a one-sided truncated
    cost of the relative residual (raw far behind the prediction costs a constant, raw
    in front of it costs more and more); the best few are refit on their inliers
    (LO-RANSAC) and the winner is polished towards the relative-L1 fit of the pixels it
    explains. Uses ``mask`` (glass) to exclude pixels when given; needs none. Range guard:
    the returned scale is positive and never collapses the prior's range (see
    :func:`range_ratio`); a winner that compresses the range below ``collapse_ratio`` of
    the sensor's is kept only if it beats global least squares on the same one-sided
    cost with a flat inner band (``collapse_band`` x tau), else least squares is used.
``none``
    The prior is already metric (depth, or disparity in 1/m): returned as is, scale 1,
    shift 0.

``space="disparity"``: the prior is a disparity-like quantity; it is fitted against
``1 / raw`` and the result inverted back; disparity <= ``DISPARITY_EPS`` gives depth 0.

Valid pixels: raw depth in the open interval (0.01, 100) m, both raw and prior finite,
and (when given) ``valid`` true and ``mask == 0``. Output depth: (H, W) float32 meters,
0 where the prior is not finite or the aligned depth is not positive and finite.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any, Literal, get_args

import numpy as np
import numpy.typing as npt

from . import tolerances as tol
from .errors import AlignmentError

__all__ = [
    "AlignDiagnostics",
    "Alignment",
    "LocalDraws",
    "LocalOptions",
    "Method",
    "RobustOptions",
    "Space",
    "align",
    "apply_alignment",
    "draw_local_samples",
    "fit_draws",
    "fit_global",
    "local_candidates",
    "plain_local_loop",
    "range_ratio",
    "valid_pixels",
]

Method = Literal["global", "local", "robust", "none"]
Space = Literal["depth", "disparity"]
METHODS: tuple[str, ...] = get_args(Method)
SPACES: tuple[str, ...] = get_args(Space)

FloatArray = npt.NDArray[np.floating[Any]]


# ----------------------------------------------------------------------------- results


@dataclass(frozen=True)
class AlignDiagnostics:
    """How an alignment was obtained.

    n_valid: valid pixels used for fitting. n_candidates: candidate (s, t) pairs scored
    (0 for global / none). chosen_candidate: index of the winner in draw order, -1 when
    none (global, fallback, none, or a refined robust fit). chosen_patch: grid patch of
    the winner (row-major), -1 when none. inlier_fraction: fraction of valid pixels whose
    relative residual |aligned - raw| / raw (in the fitting space) is <= ``inlier_threshold``.
    fallback: why another method's result was used (e.g. ``"global: no candidate"``),
    else None. score: the winner's score in the method's own terms (L1 meters for local,
    mean robust cost for robust, RMS for global; NaN for none). seconds: wall time.
    mask_used: whether the glass mask excluded pixels. range_ratio: the aligned prior's
    robust range over the sensor's, in the fitting space (:func:`range_ratio`; NaN for
    none); robust (with its default range guard) never returns less than
    ``ALIGN_RANGE_MIN_RATIO`` (1e-4), nor a scale <= 0.
    """

    n_valid: int
    n_candidates: int = 0
    chosen_candidate: int = -1
    chosen_patch: int = -1
    inlier_fraction: float = float("nan")
    inlier_threshold: float = 0.05
    fallback: str | None = None
    score: float = float("nan")
    seconds: float = 0.0
    mask_used: bool = False
    n_exact_scored: int = 0
    range_ratio: float = float("nan")

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        return d


@dataclass(frozen=True)
class Alignment:
    """Result of :func:`align`.

    scale, shift: the affine map ``s * prior + t`` in the fitting space (depth: meters per
    prior unit, meters; disparity: 1/m per prior unit, 1/m). depth: (H, W) float32 aligned
    depth, meters; 0 = invalid. method, space: as requested. diagnostics: see
    :class:`AlignDiagnostics`.
    """

    scale: float
    shift: float
    depth: npt.NDArray[np.float32]
    method: Method
    space: Space
    diagnostics: AlignDiagnostics


@dataclass(frozen=True)
class LocalOptions:
    """Parameters of the published local RANSAC (defaults = the authors' release).

    rows, cols: grid of patches; iterations: draws per patch; sample_size: pixels per
    draw (without replacement); det_eps: draws whose 2x2 normal matrix has |det| below
    this are skipped; min_patch_valid: patches with fewer valid pixels are skipped
    (None: ``sample_size``)."""

    rows: int = 4
    cols: int = 4
    iterations: int = 100
    sample_size: int = 10
    det_eps: float = tol.DET_EPS
    min_patch_valid: int | None = None

    def __post_init__(self) -> None:
        for name in ("rows", "cols", "iterations"):
            _check_int(name, getattr(self, name), 1)
        _check_int("sample_size", self.sample_size, 2)
        if self.min_patch_valid is not None:
            _check_int("min_patch_valid", self.min_patch_valid, self.sample_size)
        if not (self.det_eps >= 0 and math.isfinite(self.det_eps)):
            raise AlignmentError(f"align: det_eps must be >= 0, got {self.det_eps!r}")


@dataclass(frozen=True)
class RobustOptions:
    """Parameters of ``robust`` (ours); defaults in brackets. Residuals are relative, in
    the fitting space: depth ``e = (raw - pred) / raw``, disparity
    ``e = pred_disp * raw - 1``; e > 0 means the raw return lies BEHIND the prediction
    (what glass does), e < 0 in front of it.

    Candidates: rows [8], cols [8], iterations [16], sample_size [5]: draws as in
    ``local`` (smaller samples on a finer grid, so that some draws avoid glass even where
    glass dominates), plus the global least-squares fit.
    Score: inlier_threshold [0.05] tau, |e| <= tau is an inlier (relative, 5 %). Cost per
    pixel with z = -e / tau: min(z^2, 1), plus front_weight [1.0] * (min(z, front_cap
    [10]) - 1) when z > 1: raw behind the prediction beyond tau costs a constant 1, raw
    in front of it costs more and more, up to 1 + front_weight * (front_cap - 1).
    screen_pixels [512]: valid pixels (random, seeded) on which every candidate is scored.
    top_k [4]: best screened candidates, each refit refine_iterations [1] times by least
    squares on its inliers over refine_pixels [8192] valid pixels and rescored there.
    Polish of the winner on polish_pixels [16384] valid pixels: polish [``"l1"``]:
    polish_iterations [4] reweighted least-squares steps towards the relative-L1 fit (what
    AbsRel measures) over the band |e| <= clip(polish_sigma [4] * sigma, tau,
    polish_band [3] * tau), sigma = 1.4826 * median |e| over |e| <= polish_band * tau (the
    fit's own spread, so prior distortion widens the band and clean data narrows it);
    each step is kept only while at least polish_keep [0.9] of the inliers remain;
    ``"ls"``: inlier least squares, kept while the cost drops.
    use_mask [True]: exclude glass-mask pixels (mask > 0) from the fit when a mask is
    given; mask_min_valid [0.05]: fraction of the valid pixels that must remain outside
    the mask, else the mask is ignored. det_eps [1e-8]: draws whose normal matrix has
    |det| below this are skipped.
    Range guard (docs/alignment.md, "Degenerate fits"): range_guard [True]; with it the
    returned scale is positive and its :func:`range_ratio` is at least
    ``ALIGN_RANGE_MIN_RATIO`` (1e-4; below it the scale is raised to that floor, pivoting
    about the fit's inliers). A winner with range_ratio below collapse_ratio [0.1] is
    compared with global least squares on the one-sided cost with a flat inner band:
    |e| <= collapse_band [2] * tau costs 0, beyond it as above with tau replaced by
    collapse_band * tau; least squares replaces it when it costs less
    (``diagnostics.fallback`` = ``"global: range collapse"``). ``range_guard=False`` is
    the unguarded method, kept for comparison only: it can return a scale <= 0.
    """

    rows: int = 8
    cols: int = 8
    iterations: int = 16
    sample_size: int = 5
    inlier_threshold: float = 0.05
    front_weight: float = 1.0
    front_cap: float = 10.0
    screen_pixels: int = 512
    top_k: int = 4
    refine_pixels: int = 8192
    refine_iterations: int = 1
    polish: Literal["ls", "l1"] = "l1"
    polish_iterations: int = 4
    polish_band: float = 3.0
    polish_sigma: float = 4.0
    polish_keep: float = 0.9
    polish_pixels: int = 16384
    use_mask: bool = True
    mask_min_valid: float = 0.05
    det_eps: float = tol.DET_EPS
    range_guard: bool = True
    collapse_ratio: float = tol.ALIGN_RANGE_SUSPECT_RATIO
    collapse_band: float = 2.0

    def __post_init__(self) -> None:
        for name in ("rows", "cols", "iterations", "screen_pixels", "top_k", "refine_pixels",
                     "polish_pixels"):
            _check_int(name, getattr(self, name), 1)
        _check_int("sample_size", self.sample_size, 2)
        _check_int("refine_iterations", self.refine_iterations, 0)
        _check_int("polish_iterations", self.polish_iterations, 0)
        for name in ("inlier_threshold", "front_cap"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise AlignmentError(f"align: {name} must be a positive number, got {v!r}")
        if not (math.isfinite(self.front_weight) and self.front_weight >= 0):
            raise AlignmentError(f"align: front_weight must be >= 0, got {self.front_weight!r}")
        if self.front_cap < 1:
            raise AlignmentError(f"align: front_cap must be >= 1, got {self.front_cap!r}")
        if not 0 <= self.mask_min_valid <= 1:
            raise AlignmentError(f"align: mask_min_valid must be in [0, 1], got {self.mask_min_valid!r}")
        if self.polish not in ("ls", "l1"):
            raise AlignmentError(f"align: polish must be 'ls' or 'l1', got {self.polish!r}")
        for name in ("polish_band", "polish_sigma"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 1):
                raise AlignmentError(f"align: {name} must be a number >= 1, got {v!r}")
        if not 0 <= self.polish_keep <= 1:
            raise AlignmentError(f"align: polish_keep must be in [0, 1], got {self.polish_keep!r}")
        if not isinstance(self.range_guard, bool):
            raise AlignmentError(f"align: range_guard must be True or False, got {self.range_guard!r}")
        v = self.collapse_ratio
        if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
            raise AlignmentError(f"align: collapse_ratio must be a number >= 0, got {v!r}")
        v = self.collapse_band
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise AlignmentError(f"align: collapse_band must be a positive number, got {v!r}")


def _check_int(name: str, value: Any, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise AlignmentError(f"align: {name} must be an integer >= {minimum}, got {value!r}")


def _options(cls: type[Any], method: str, options: Mapping[str, Any]) -> Any:
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(options) - names)
    if unknown:
        raise AlignmentError(
            f"align: unknown option(s) for method '{method}': {', '.join(unknown)}; "
            f"allowed: {', '.join(sorted(names))}"
        )
    try:
        return cls(**options)
    except TypeError as exc:  # pragma: no cover - guarded above
        raise AlignmentError(f"align: bad options for '{method}': {exc}") from None


# ----------------------------------------------------------------------------- inputs


def _as_image(name: str, a: Any) -> npt.NDArray[Any]:
    arr = np.asarray(a)
    if arr.ndim != 2:
        raise AlignmentError(f"align: {name} must be a 2-D (H, W) array, got shape {arr.shape}")
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)
            or arr.dtype == np.bool_):
        raise AlignmentError(f"align: {name} must be numeric, got dtype {arr.dtype}")
    if arr.size == 0:
        raise AlignmentError(f"align: {name} is empty")
    return arr


def valid_pixels(
    prior: FloatArray,
    raw_m: FloatArray,
    *,
    valid: npt.NDArray[np.bool_] | None = None,
    mask: npt.NDArray[Any] | None = None,
) -> npt.NDArray[np.bool_]:
    """Pixels usable for fitting: (H, W) bool.

    prior: (H, W) float, prior units. raw_m: (H, W) float sensor depth, meters; 0 / NaN =
    no reading. True where raw is finite and in (DEPTH_VALID_MIN_M, DEPTH_VALID_MAX_M) =
    (0.01, 100) m, the prior is finite, ``valid`` (if given) is true and ``mask`` (if
    given) is 0.
    """
    p = _as_image("prior", prior)
    r = _as_image("raw depth", raw_m)
    if p.shape != r.shape:
        raise AlignmentError(f"align: prior is {p.shape[1]}x{p.shape[0]} but raw depth is "
                             f"{r.shape[1]}x{r.shape[0]}")
    with np.errstate(invalid="ignore"):
        ok = (r > tol.DEPTH_VALID_MIN_M) & (r < tol.DEPTH_VALID_MAX_M) & np.isfinite(p)
    if valid is not None:
        v = _as_image("valid", valid)
        if v.shape != r.shape:
            raise AlignmentError(f"align: valid mask {v.shape} and raw depth {r.shape} differ")
        ok &= v.astype(bool)
    if mask is not None:
        m = _as_image("mask", mask)
        if m.shape != r.shape:
            raise AlignmentError(f"align: glass mask {m.shape} and raw depth {r.shape} differ")
        ok &= m == 0
    return np.asarray(ok, dtype=bool)


def _target(raw_flat: npt.NDArray[np.float64], space: Space) -> npt.NDArray[np.float64]:
    """Target values in the fitting space for valid raw depth (meters)."""
    return raw_flat if space == "depth" else 1.0 / raw_flat


def apply_alignment(
    prior: FloatArray, scale: float, shift: float, *, space: Space = "depth"
) -> npt.NDArray[np.float32]:
    """Aligned depth (H, W) float32 meters from ``prior`` (H, W) and (scale, shift).

    depth space: ``s * prior + t``; disparity space: ``1 / (s * prior + t)`` where that
    disparity exceeds DISPARITY_EPS (1/m). Non-finite prior, non-positive or non-finite
    results give 0 (invalid); never inf, NaN or negative. Computed in float64 unless the
    prior is float32 (then float32: the output precision anyway).
    """
    p = np.asarray(prior)
    dt = np.float32 if p.dtype == np.float32 else np.float64
    p = p.astype(dt, copy=False)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        v = p * dt(scale)
        v += dt(shift)
        if space == "disparity":
            q = v
            v = np.zeros_like(q)
            np.divide(1.0, q, out=v, where=q > tol.DISPARITY_EPS)
        out = v.astype(np.float32, copy=False)
        out[~np.isfinite(out) | ~(out > 0)] = 0.0
    return out


# ----------------------------------------------------------------------------- global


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


# ----------------------------------------------------------------------------- draws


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


def _gather(prior_flat: npt.NDArray[Any], raw_flat: npt.NDArray[Any], idx: npt.NDArray[np.int64],
            space: Space) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Prior and target (fitting space) at flat pixel indices, as float64."""
    p = prior_flat[idx].astype(np.float64)
    r = raw_flat[idx].astype(np.float64)
    return p, (r if space == "depth" else 1.0 / r)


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
    p, y = _gather(np.asarray(prior).ravel(), np.asarray(raw_m).ravel(), indices, space)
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


def _fit_one(p: npt.NDArray[np.float64], y: npt.NDArray[np.float64],
             det_eps: float) -> tuple[float, float] | None:
    """One draw's 2x2 least squares, scalar arithmetic in the same order as fit_draws."""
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


def _l1_error(s: float, t: float, p: npt.NDArray[np.float64], y: npt.NDArray[np.float64]) -> float:
    """sum |s * p + t - y| over the valid pixels: THE score of the published method.
    Shared by the plain loop and the vectorised selection (identical arithmetic)."""
    return float(np.abs(s * p + t - y).sum())


# ----------------------------------------------------------------------------- exact L1 selection


def _cum0(x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Prefix sums with a leading 0: out[k] = sum of x[:k]."""
    out = np.empty(x.size + 1)
    out[0] = 0.0
    np.cumsum(x, out=out[1:])
    return out


def _select_l1(
    s: npt.NDArray[np.float64],
    t: npt.NDArray[np.float64],
    p: npt.NDArray[np.float64],
    y: npt.NDArray[np.float64],
    *,
    groups: int = 64,
    bins: int = 256,
    screen_pixels: int = 256,
    chunk_elems: int = 1 << 20,
) -> tuple[int, float, int]:
    """Index of the candidate with the lowest ``sum |s_c p + t_c - y|`` (first on ties),
    its score, and how many candidates needed explicit residual windows.

    s, t: (C,) candidates; p, y: (N,) float64 valid pixels. Exact: returns what
    ``argmin([_l1_error(s_c, t_c, p, y) for c])`` returns, in O(N + C * groups) memory
    (never a C x N matrix):

    1. reference c0 = best candidate on a fixed random pixel subsample; residuals
       e0 = s0 p + t0 - y;
    2. pixels are bucketed into ``groups`` uniform bins of p times ``bins`` uniform bins
       of e0 (clipped at +-R, R = 8 x median |e0|) and laid out bucket by bucket (one
       radix sort), with prefix sums of e0, |e0| and p. For candidate c the deviation
       d = (s - s0) p + (t - t0) lies in [dlo, dhi] over a group's p range, so every
       pixel in an e0 bin below bin(-dhi) has e = e0 + d < 0 and every pixel in a bin
       above bin(-dlo) has e > 0 (bin() is monotone): their sum |e| is exact from prefix
       sums. Only the buckets between (a narrow window for candidates near c0) are
       uncertain, bounded by |sum e| <= sum |e| <= sum |e0| + n max |d|;
    3. candidates whose lower bound exceeds the best upper bound are dropped; the others
       get their windows summed explicitly (vectorised, chunked);
    4. all within a rounding margin of the best are rescored with :func:`_l1_error`
       (the plain loop's arithmetic) and the lowest, first in index order, wins.
    """
    c_total = s.size
    n = p.size
    if c_total == 1:
        return 0, _l1_error(float(s[0]), float(t[0]), p, y), 0
    p1 = float(np.abs(p).sum())
    y1 = float(np.abs(y).sum())
    # every computed bound / score below is within `margin` of the true value
    margin = tol.ALIGN_SCORE_REL_EPS * (np.abs(s) * p1 + np.abs(t) * n + y1)
    # 1. reference on a fixed random subsample
    sub_idx = np.random.default_rng(0).integers(0, n, size=min(n, screen_pixels))
    ps, ys = p[sub_idx], y[sub_idx]
    sub = np.empty(c_total)
    chunk = max(1, chunk_elems // max(ps.size, 1))
    for a in range(0, c_total, chunk):
        b = min(c_total, a + chunk)
        sub[a:b] = np.abs(s[a:b, None] * ps[None, :] + (t[a:b, None] - ys[None, :])).sum(axis=1)
    c0 = int(np.argmin(sub))
    s0, t0 = float(s[c0]), float(t[c0])
    e0 = s0 * p + t0 - y
    # 2. buckets: group by p, bin by e0
    g, nb = max(1, min(groups, n // 256)), bins
    pmin, pmax = float(p.min()), float(p.max())
    gscale = g / (pmax - pmin) if pmax > pmin else 0.0
    gid = np.minimum(((p - pmin) * gscale).astype(np.int64), g - 1)
    ae_sub = np.abs(e0[sub_idx])
    R = 8.0 * float(np.median(ae_sub)) if ae_sub.size else 1.0
    if not (R > 0 and math.isfinite(R)):
        R = max(float(np.abs(e0).max()), 1e-12)
    escale = nb / (2.0 * R)

    def ebin(v: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
        # monotone in v (IEEE add / multiply by a positive constant, floor, clip)
        return np.clip(np.floor((v + R) * escale), 0, nb - 1).astype(np.int64)

    key = (gid * nb + ebin(e0)).astype(np.uint16 if g * nb <= 1 << 16 else np.int64)
    order = np.argsort(key, kind="stable")  # radix sort for uint16
    cell_start = np.zeros(g * nb + 1, dtype=np.int64)
    np.cumsum(np.bincount(key, minlength=g * nb), out=cell_start[1:])
    del key, gid
    E = e0[order]
    P = p[order]
    del order, e0
    cE, cP, cA = _cum0(E), _cum0(P), _cum0(np.abs(E))
    gs = cell_start[0:g * nb:nb]  # (g,) group starts / ends
    ge = cell_start[nb:g * nb + 1:nb]
    nonempty = ge > gs
    pl = np.zeros(g)
    ph = np.zeros(g)
    for gi in np.flatnonzero(nonempty):
        seg = P[gs[gi]:ge[gi]]
        pl[gi], ph[gi] = seg.min(), seg.max()
    ds = (s - s0)[None, :]
    dt = (t - t0)[None, :]
    d1 = ds * pl[:, None] + dt
    d2 = ds * ph[:, None] + dt
    dlo, dhi = np.minimum(d1, d2), np.maximum(d1, d2)  # (g, C)
    base = (np.arange(g) * nb)[:, None]
    i1 = cell_start[base + ebin(-dhi)]  # first uncertain pixel per (group, candidate)
    i2 = cell_start[base + ebin(-dlo) + 1]  # one past the last
    st, en = gs[:, None], ge[:, None]
    neg = -((cE[i1] - cE[st]) + ds * (cP[i1] - cP[st]) + dt * (i1 - st))
    pos = (cE[en] - cE[i2]) + ds * (cP[en] - cP[i2]) + dt * (en - i2)
    known = (neg + pos).sum(axis=0)
    w_n = i2 - i1
    w_sum = (cE[i2] - cE[i1]) + ds * (cP[i2] - cP[i1]) + dt * w_n
    w_abs = cA[i2] - cA[i1]
    w_dmax = np.maximum(np.abs(dlo), np.abs(dhi))
    lb = known + np.abs(w_sum).sum(axis=0)
    ub = known + (w_abs + w_n * w_dmax).sum(axis=0)
    best_ub = float(np.min(ub + 2.0 * margin))
    alive = np.flatnonzero(lb - 2.0 * margin <= best_ub)
    # 3. explicit windows of the surviving candidates, chunked by window size
    exact = np.full(c_total, np.inf)
    w_tot = w_n[:, alive].sum(axis=0)
    a = 0
    while a < alive.size:
        b = a + 1
        tot = int(w_tot[a])
        while b < alive.size and tot + int(w_tot[b]) <= chunk_elems:
            tot += int(w_tot[b])
            b += 1
        cs = alive[a:b]
        lens = w_n[:, cs].T.ravel()  # candidate-major
        first = i1[:, cs].T.ravel()
        owner = np.repeat(np.repeat(np.arange(cs.size), g), lens)
        offs = np.arange(int(lens.sum())) - np.repeat(np.cumsum(lens) - lens, lens)
        idx = np.repeat(first, lens) + offs
        vals = np.abs(E[idx] + (s[cs] - s0)[owner] * P[idx] + (t[cs] - t0)[owner])
        exact[cs] = known[cs] + np.bincount(owner, weights=vals, minlength=cs.size)
        a = b
    # 4. confirm with the plain score
    best_i = int(np.argmin(exact))
    best = float(exact[best_i])
    finalists = np.flatnonzero(exact <= best + 2.0 * margin[best_i] + 2.0 * margin)
    win, win_score = -1, math.inf
    for cf in finalists:  # index order: strict < keeps the first on ties
        v = _l1_error(float(s[cf]), float(t[cf]), p, y)
        if v < win_score:
            win, win_score = int(cf), v
    return win, win_score, int(alive.size)


# ----------------------------------------------------------------------------- local


@dataclass(frozen=True)
class _Prepared:
    prior: npt.NDArray[Any]  # (H, W) as given
    raw_img: npt.NDArray[Any]  # (H, W) as given, meters
    valid: npt.NDArray[np.bool_]  # (H, W)
    p: npt.NDArray[np.float64]  # prior at valid pixels
    y: npt.NDArray[np.float64]  # target (fitting space) at valid pixels
    raw: npt.NDArray[np.float64]  # raw depth (m) at valid pixels


def _prepare(prior: npt.NDArray[Any], raw_m: npt.NDArray[Any], valid: npt.NDArray[np.bool_],
             space: Space) -> _Prepared:
    vidx = np.flatnonzero(valid)
    p, y = _gather(prior.ravel(), raw_m.ravel(), vidx, space)
    r = y if space == "depth" else raw_m.ravel()[vidx].astype(np.float64)
    return _Prepared(prior=prior, raw_img=raw_m, valid=valid, p=p, y=y, raw=r)


def _inlier_fraction(s: float, t: float, prep: _Prepared, space: Space, tau: float) -> float:
    if prep.p.size == 0:
        return float("nan")
    e = _rel_residual(s, t, prep, space)
    return float((np.abs(e) <= tau).mean())


def _rel_residual(s: float, t: float, prep: _Prepared, space: Space) -> npt.NDArray[np.float64]:
    """Relative residual e in the fitting space; e > 0: raw behind the prediction."""
    pred = s * prep.p + t
    if space == "depth":
        return 1.0 - pred / prep.raw
    return pred * prep.raw - 1.0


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


def _global_or_raise(prep: _Prepared) -> tuple[float, float]:
    return fit_global(prep.p, prep.y)


def _align_local(prep: _Prepared, opts: LocalOptions, space: Space, seed: int,
                 draws: LocalDraws | None) -> tuple[float, float, AlignDiagnostics]:
    if draws is None:
        draws = draw_local_samples(prep.valid, rows=opts.rows, cols=opts.cols,
                                   iterations=opts.iterations, sample_size=opts.sample_size,
                                   min_patch_valid=opts.min_patch_valid, seed=seed)
    s, t, keep = local_candidates(prep.prior, prep.raw_img, draws, space=space,
                                  det_eps=opts.det_eps)
    if s.size == 0:
        gs, gt = _global_or_raise(prep)
        return gs, gt, AlignDiagnostics(n_valid=int(prep.p.size), n_candidates=0,
                                        fallback="global: no candidate")
    c, score, n_exact = _select_l1(s, t, prep.p, prep.y)
    draw = int(keep[c])
    return float(s[c]), float(t[c]), AlignDiagnostics(
        n_valid=int(prep.p.size), n_candidates=int(s.size), chosen_candidate=draw,
        chosen_patch=int(draws.patch[draw]), score=score, n_exact_scored=n_exact)


# ----------------------------------------------------------------------------- range


#: At most this many valid pixels (every k-th in raster order) give the range statistics.
_RANGE_PIXELS = 8192


def _range_unit(p: npt.NDArray[np.float64], y: npt.NDArray[np.float64]) -> float:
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
    prior unit); valid, mask: as :func:`align` (the fit's pixels, :func:`valid_pixels`).
    Returns ``scale * range(prior) / range(target)`` over the valid pixels, target = raw
    depth (depth space) or 1 / raw (disparity space), range = 99th minus 1st percentile
    (order statistics of every k-th valid pixel in raster order, k = ceil(n / 8192); the
    target's range is at least 0.1 % of its level). 1 for a correct fit of an exact
    prior; about 0 for a near-constant prediction; negative for a negative scale.
    ``robust`` never returns a fit below ``ALIGN_RANGE_MIN_RATIO`` (1e-4): a fit below is
    *range-collapsing*.
    Raises AlignmentError when fewer than 2 pixels are valid.
    """
    ok = valid_pixels(prior, raw_m, valid=valid, mask=mask)
    if int(ok.sum()) < 2:
        raise AlignmentError(f"align: {int(ok.sum())} valid pixel(s); need at least 2")
    prep = _prepare(np.asarray(prior), np.asarray(raw_m), ok, space)
    return float(scale) / _range_unit(prep.p, prep.y)


def _flat_cost(e: npt.NDArray[np.float64], band: float, front_weight: float,
               front_cap: float) -> float:
    """Mean one-sided cost with a flat inner band (the range guard's tie-break): with
    z = -e / band, 0 for |z| <= 1, 1 for z < -1 (raw behind), 1 + front_weight *
    (min(z, front_cap) - 1) for z > 1 (raw in front). Unlike :func:`_robust_cost` it does
    not reward a fit for being tighter than ``band`` on the pixels it explains."""
    z = e * (-1.0 / band)
    c = (np.abs(z) > 1.0).astype(np.float64)
    c += front_weight * (np.minimum(np.maximum(z, 1.0), front_cap) - 1.0)
    return float(c.mean())


# ----------------------------------------------------------------------------- robust


def _robust_cost(e: npt.NDArray[Any], tau: float, front_weight: float,
                 front_cap: float) -> npt.NDArray[Any]:
    """Per-pixel cost of relative residuals e (any shape), in units of tau^2-normalised:
    z = e / tau; z >= -1: min(z^2, 1) (raw behind the prediction saturates at 1);
    z < -1 (raw in front): 1 + front_weight * (min(-z, front_cap) - 1)."""
    z = e * (-1.0 / tau)  # z > 0: raw in front of the prediction
    inner = np.minimum(z * z, 1.0)
    front = np.minimum(np.maximum(z, 1.0), front_cap)
    front -= 1.0
    front *= front_weight
    inner += front
    return inner


def _robust_linear(prep: _Prepared, space: Space, sel: npt.NDArray[np.int64] | slice
                   ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], float]:
    """e = s * U + t * V + c0 at the selected valid pixels."""
    p = prep.p[sel]
    r = prep.raw[sel]
    if space == "depth":
        return -p / r, -1.0 / r, 1.0
    return p * r, r, -1.0


def _align_robust(prep: _Prepared, opts: RobustOptions, space: Space, seed: int,
                  unit: float) -> tuple[float, float, AlignDiagnostics]:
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
        e = _rel_residual_at(si, ti, prep, space, sub2)
        cost = float(_robust_cost(e, *cost_args).mean())
        if cost < best[0]:
            best = (cost, si, ti, int(keep[c]), False)
        for _ in range(opts.refine_iterations):
            fit = _refit_inliers(prep, space, sub2, e, tau)
            if fit is None:
                break
            si, ti = fit
            e = _rel_residual_at(si, ti, prep, space, sub2)
            cost = float(_robust_cost(e, *cost_args).mean())
            if cost < best[0]:
                best = (cost, si, ti, int(keep[c]), True)
    _, bs, bt, draw, refined = best
    # 3. polish the winner on a large subsample (every valid pixel if fewer)
    m3 = min(n, opts.polish_pixels)
    every = np.sort(rng.choice(n, size=m3, replace=False)) if m3 < n else np.arange(n)
    e = _rel_residual_at(bs, bt, prep, space, every)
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
            e_new = _rel_residual_at(fit[0], fit[1], prep, space, every)
            if (np.abs(e_new) <= tau).sum() < opts.polish_keep * n_inl:
                break
            (bs, bt), e, refined = fit, e_new, True
        cost = float(_robust_cost(e, *cost_args).mean())
    else:
        for _ in range(opts.polish_iterations):
            fit = _refit_inliers(prep, space, every, e, tau)
            if fit is None:
                break
            e_new = _rel_residual_at(fit[0], fit[1], prep, space, every)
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
            ge = _rel_residual_at(gfit[0], gfit[1], prep, space, every)
            if (_flat_cost(ge, flat, opts.front_weight, opts.front_cap)
                    < _flat_cost(e, flat, opts.front_weight, opts.front_cap)):
                (bs, bt), e, draw, refined = gfit, ge, -1, False
                fallback = "global: range collapse"
        if not bs >= floor:  # never a non-positive or range-collapsing scale
            inl = np.abs(e) <= tau
            pivot = float(np.median(prep.p[every[inl]] if inl.any() else prep.p[every]))
            bt, bs = bt + (bs - floor) * pivot, floor
            fallback, refined = "robust: scale raised to the range floor", True
            e = _rel_residual_at(bs, bt, prep, space, every)
        if fallback is not None:
            cost = float(_robust_cost(e, *cost_args).mean())
    patch = int(draws.patch[draw]) if draw >= 0 else -1
    return bs, bt, AlignDiagnostics(
        n_valid=n, n_candidates=n_cand, chosen_candidate=-1 if refined else draw,
        chosen_patch=patch, score=cost, inlier_threshold=tau, fallback=fallback,
        n_exact_scored=int(min(opts.top_k, n_cand)))


def _rel_residual_at(s: float, t: float, prep: _Prepared, space: Space,
                     sel: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
    pred = s * prep.p[sel] + t
    if space == "depth":
        return 1.0 - pred / prep.raw[sel]
    return pred * prep.raw[sel] - 1.0


def _refit_inliers(prep: _Prepared, space: Space, sel: npt.NDArray[np.int64],
                   e: npt.NDArray[np.float64], tau: float) -> tuple[float, float] | None:
    """Least squares of the relative residual over the inliers |e| <= tau of ``sel``:
    depth: sum ((raw - s p - t) / raw)^2; disparity: sum (s p raw + t raw - 1)^2.
    None when fewer than 2 inliers or the prior is constant over them."""
    inl = sel[np.abs(e) <= tau]
    if inl.size < 2:
        return None
    return _refit_weighted(prep, space, inl, np.ones(inl.size))


def _refit_weighted(prep: _Prepared, space: Space, sel: npt.NDArray[np.int64],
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


# ----------------------------------------------------------------------------- public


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
    lopts = _options(LocalOptions, method, options) if method == "local" else None
    ropts = _options(RobustOptions, method, options) if method == "robust" else None
    if draws is not None and method != "local":
        raise AlignmentError("align: precomputed draws are only used by method 'local'")
    p_img = _as_image("prior", prior)
    r_img = _as_image("raw depth", raw_m)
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
    prep = _prepare(p_img, r_img, ok, space)
    unit = _range_unit(prep.p, prep.y)
    tau = ropts.inlier_threshold if ropts is not None else tol.ALIGN_DIAG_INLIER_REL
    if method == "global":
        s, t = _global_or_raise(prep)
        rms = float(np.sqrt(np.mean((s * prep.p + t - prep.y) ** 2)))
        diag = AlignDiagnostics(n_valid=n_valid, score=rms)
    elif method == "local":
        assert lopts is not None
        s, t, diag = _align_local(prep, lopts, space, seed, draws)
    else:
        assert ropts is not None
        s, t, diag = _align_robust(prep, ropts, space, seed, unit)
    depth = apply_alignment(p_img, s, t, space=space)
    diag = AlignDiagnostics(**{**asdict(diag),
                               "inlier_fraction": _inlier_fraction(s, t, prep, space, tau),
                               "inlier_threshold": tau, "mask_used": bool(use_mask),
                               "range_ratio": float(s) / unit,
                               "seconds": time.perf_counter() - t_start})
    return Alignment(float(s), float(t), depth, method, space, diag)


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
    opts = _options(LocalOptions, "local", options)
    p_img = _as_image("prior", prior)
    r_img = _as_image("raw depth", raw_m)
    ok = valid_pixels(p_img, r_img, valid=valid, mask=mask)
    n_valid = int(ok.sum())
    if n_valid < 2:
        raise AlignmentError(f"align: {n_valid} valid pixel(s)")
    prep = _prepare(p_img, r_img, ok, space)
    if draws is None:
        draws = draw_local_samples(ok, rows=opts.rows, cols=opts.cols,
                                   iterations=opts.iterations, sample_size=opts.sample_size,
                                   min_patch_valid=opts.min_patch_valid, seed=seed)
    best_err, best_s, best_t, best_c, n_cand = math.inf, 1.0, 0.0, -1, 0
    p_flat, r_flat = p_img.ravel(), r_img.ravel()
    for c in range(draws.indices.shape[0]):
        idx = draws.indices[c]
        pd, yd = _gather(p_flat, r_flat, idx, space)
        fit = _fit_one(pd, yd, opts.det_eps)
        if fit is None:
            continue
        n_cand += 1
        err = _l1_error(fit[0], fit[1], prep.p, prep.y)
        if err < best_err:
            best_err, best_s, best_t, best_c = err, fit[0], fit[1], c
    fallback = None
    if best_c < 0:
        best_s, best_t = _global_or_raise(prep)
        fallback = "global: no candidate"
    depth = apply_alignment(p_img, best_s, best_t, space=space)
    diag = AlignDiagnostics(
        n_valid=n_valid, n_candidates=n_cand, chosen_candidate=best_c,
        chosen_patch=int(draws.patch[best_c]) if best_c >= 0 else -1,
        inlier_fraction=_inlier_fraction(best_s, best_t, prep, space, tol.ALIGN_DIAG_INLIER_REL),
        inlier_threshold=tol.ALIGN_DIAG_INLIER_REL, fallback=fallback,
        score=best_err if best_c >= 0 else float("nan"), n_exact_scored=n_cand,
        seconds=time.perf_counter() - t_start)
    return Alignment(float(best_s), float(best_t), depth, "local", space, diag)
