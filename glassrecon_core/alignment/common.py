"""What every alignment method shares: the result (:class:`Alignment`,
:class:`AlignDiagnostics`), the options of ``local`` and ``robust`` (``planes``' are in
:mod:`.planes`), the fit's valid pixels, the prepared inputs, relative residuals and
:func:`apply_alignment`. The method names, which methods always use the glass mask and
how tables mark them are the registry's (:mod:`.registry`), re-exported here.

Valid pixels: raw depth in the open interval (0.01, 100) m
(:func:`~glassrecon_core.conventions.sensor_valid`), both raw and prior finite, and (when
given) ``valid`` true and ``mask == 0``. Output depth: (H, W) float32 meters, 0 where the
prior is not finite or the aligned depth is not positive and finite.

Residuals, one convention everywhere: the residual is target minus prediction, and the
relative residual in the fitting space is ``e = (raw - pred) / raw`` (depth space) or
``e = pred_disp * raw - 1`` (disparity space, the same to first order): ``e > 0`` means the
raw return lies BEHIND the prediction (what glass does), ``e < 0`` in front of it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from glassrecon_core import tolerances as tol
from glassrecon_core.conventions import SPACES, Space, finite_or_none, sensor_valid
from glassrecon_core.errors import AlignmentError

from .cost import MAX_REFINE_LOOPS
from .registry import (
    MASK_MARK,
    MASK_METHODS,
    MASK_NOTE,
    METHODS,
    Method,
    method_label,
    option_field,
    uses_glass_mask,
)

__all__ = [
    "MASK_MARK",
    "MASK_METHODS",
    "MASK_NOTE",
    "METHODS",
    "SPACES",
    "AlignDiagnostics",
    "Alignment",
    "FloatArray",
    "LocalOptions",
    "Method",
    "Prepared",
    "RobustOptions",
    "Space",
    "apply_alignment",
    "as_image",
    "gather",
    "inlier_fraction",
    "method_label",
    "parse_options",
    "prepare",
    "rel_residual",
    "uses_glass_mask",
    "valid_pixels",
]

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
    robust range over the sensor's, in the fitting space
    (:func:`~glassrecon_core.alignment.range_guard.range_ratio`; NaN for none); robust (with
    its default range guard) never returns less than ``ALIGN_RANGE_MIN_RATIO`` (1e-4), nor a
    scale <= 0.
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
        """The fields as JSON (NaN as null)."""
        return {k: finite_or_none(v) if isinstance(v, float) else v for k, v in asdict(self).items()}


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
    (None, or less than ``sample_size``: ``sample_size``)."""

    rows: int = option_field(4, minimum=1, description="rows of the grid of patches")
    cols: int = option_field(4, minimum=1, description="columns of the grid of patches")
    iterations: int = option_field(100, minimum=1, description="draws per patch")
    sample_size: int = option_field(10, minimum=2, description="pixels per draw (without "
                                    "replacement)")
    det_eps: float = option_field(tol.DET_EPS, minimum=0.0, description="draws whose 2x2 normal "
                                  "matrix has |det| below this are skipped")
    min_patch_valid: int | None = option_field(None, minimum=1, description="patches with fewer "
                                               "valid pixels are skipped (none: sample_size)")

    def __post_init__(self) -> None:
        for name in ("rows", "cols", "iterations"):
            _check_int(name, getattr(self, name), 1)
        _check_int("sample_size", self.sample_size, 2)
        if self.min_patch_valid is not None:
            _check_int("min_patch_valid", self.min_patch_valid, 1)
        if not (self.det_eps >= 0 and math.isfinite(self.det_eps)):
            raise AlignmentError(f"align: det_eps must be >= 0, got {self.det_eps!r}")


@dataclass(frozen=True)
class RobustOptions:
    """Parameters of ``robust`` (ours); defaults in brackets. Residuals are relative, in
    the fitting space (:func:`rel_residual`): depth ``e = (raw - pred) / raw``, disparity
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
    returned scale is positive and its
    :func:`~glassrecon_core.alignment.range_guard.range_ratio` is at least
    ``ALIGN_RANGE_MIN_RATIO`` (1e-4; below it the scale is raised to that floor, pivoting
    about the fit's inliers). A winner with range_ratio below collapse_ratio [0.1] is
    compared with global least squares on the one-sided cost with a flat inner band:
    |e| <= collapse_band [2] * tau costs 0, beyond it as above with tau replaced by
    collapse_band * tau; least squares replaces it when it costs less
    (``diagnostics.fallback`` = ``"global: range collapse"``). ``range_guard=False`` is
    the unguarded method, kept for comparison only: it can return a scale <= 0.
    """

    rows: int = option_field(8, minimum=1, description="rows of the grid of patches")
    cols: int = option_field(8, minimum=1, description="columns of the grid of patches")
    iterations: int = option_field(16, minimum=1, description="draws per patch")
    sample_size: int = option_field(5, minimum=2, description="pixels per draw")
    inlier_threshold: float = option_field(0.05, minimum=0.0, exclusive_minimum=True,
                                           description="relative residual of an inlier (tau)")
    front_weight: float = option_field(1.0, minimum=0.0, description="extra cost of raw depth in "
                                       "front of the prediction")
    front_cap: float = option_field(10.0, minimum=1.0, description="cap of that cost, in tau")
    screen_pixels: int = option_field(512, minimum=1, description="pixels every candidate is "
                                      "scored on")
    top_k: int = option_field(4, minimum=1, maximum=MAX_REFINE_LOOPS, description="best screened "
                              "candidates refitted")
    refine_pixels: int = option_field(8192, minimum=1, description="pixels of each refit")
    refine_iterations: int = option_field(1, minimum=0, maximum=MAX_REFINE_LOOPS,
                                          description="least-squares refits of each candidate")
    polish: Literal["ls", "l1"] = option_field("l1", enum=("ls", "l1"), description="polish of "
                                               "the winner: relative L1 or inlier least squares")
    polish_iterations: int = option_field(4, minimum=0, maximum=MAX_REFINE_LOOPS,
                                          description="polish steps")
    polish_band: float = option_field(3.0, minimum=1.0, description="widest polish band, in tau")
    polish_sigma: float = option_field(4.0, minimum=1.0, description="polish band, in the fit's "
                                       "own spread")
    polish_keep: float = option_field(0.9, minimum=0.0, maximum=1.0, description="share of the "
                                      "inliers a polish step must keep")
    polish_pixels: int = option_field(16384, minimum=1, description="pixels of the polish")
    use_mask: bool = True
    mask_min_valid: float = option_field(0.05, minimum=0.0, maximum=1.0, description="share of "
                                         "the valid pixels that must remain outside the mask")
    det_eps: float = option_field(tol.DET_EPS, minimum=0.0, description="draws whose normal "
                                  "matrix has |det| below this are skipped")
    range_guard: bool = option_field(True, description="keep the scale positive and its range "
                                     "ratio above 1e-4 (false: unguarded, for comparison)")
    collapse_ratio: float = option_field(tol.ALIGN_RANGE_SUSPECT_RATIO, minimum=0.0,
                                         description="range ratio below which the winner is "
                                         "compared with least squares")
    collapse_band: float = option_field(2.0, minimum=0.0, exclusive_minimum=True,
                                        description="flat inner band of that comparison, in tau")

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


def parse_options(cls: type[Any], method: str, options: Mapping[str, Any]) -> Any:
    """``cls(**options)`` (:class:`LocalOptions` or :class:`RobustOptions`) for ``method``;
    AlignmentError naming unknown or bad options."""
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


def as_image(name: str, a: Any) -> npt.NDArray[Any]:
    """``a`` as a non-empty numeric (H, W) array; AlignmentError naming ``name`` otherwise."""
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
    p = as_image("prior", prior)
    r = as_image("raw depth", raw_m)
    if p.shape != r.shape:
        raise AlignmentError(f"align: prior is {p.shape[1]}x{p.shape[0]} but raw depth is "
                             f"{r.shape[1]}x{r.shape[0]}")
    ok = sensor_valid(r) & np.isfinite(p)
    if valid is not None:
        v = as_image("valid", valid)
        if v.shape != r.shape:
            raise AlignmentError(f"align: valid mask {v.shape} and raw depth {r.shape} differ")
        ok &= v.astype(bool)
    if mask is not None:
        m = as_image("mask", mask)
        if m.shape != r.shape:
            raise AlignmentError(f"align: glass mask {m.shape} and raw depth {r.shape} differ")
        ok &= m == 0
    return np.asarray(ok, dtype=bool)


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


def gather(prior_flat: npt.NDArray[Any], raw_flat: npt.NDArray[Any], idx: npt.NDArray[np.int64],
           space: Space) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Prior and target (fitting space) at flat pixel indices, as float64."""
    p = prior_flat[idx].astype(np.float64)
    r = raw_flat[idx].astype(np.float64)
    return p, (r if space == "depth" else 1.0 / r)


@dataclass(frozen=True)
class Prepared:
    """The inputs of one fit: the images as given and, at the valid pixels (raster order),
    the prior, the target in the fitting space and the raw depth (meters), float64."""

    prior: npt.NDArray[Any]  # (H, W) as given
    raw_img: npt.NDArray[Any]  # (H, W) as given, meters
    valid: npt.NDArray[np.bool_]  # (H, W)
    p: npt.NDArray[np.float64]  # prior at valid pixels
    y: npt.NDArray[np.float64]  # target (fitting space) at valid pixels
    raw: npt.NDArray[np.float64]  # raw depth (m) at valid pixels


def prepare(prior: npt.NDArray[Any], raw_m: npt.NDArray[Any], valid: npt.NDArray[np.bool_],
            space: Space) -> Prepared:
    """The :class:`Prepared` inputs of ``prior`` and ``raw_m`` (H, W) at ``valid`` (H, W)."""
    vidx = np.flatnonzero(valid)
    p, y = gather(prior.ravel(), raw_m.ravel(), vidx, space)
    r = y if space == "depth" else raw_m.ravel()[vidx].astype(np.float64)
    return Prepared(prior=prior, raw_img=raw_m, valid=valid, p=p, y=y, raw=r)


def inlier_fraction(s: float, t: float, prep: Prepared, space: Space, tau: float) -> float:
    """Fraction of the valid pixels whose |relative residual| is <= ``tau`` (NaN if none)."""
    if prep.p.size == 0:
        return float("nan")
    e = rel_residual(s, t, prep, space)
    return float((np.abs(e) <= tau).mean())


def rel_residual(s: float, t: float, prep: Prepared, space: Space,
                 sel: npt.NDArray[np.int64] | None = None) -> npt.NDArray[np.float64]:
    """Relative residual (N,) float64 of the fit ``s * prior + t`` in the fitting space at
    the valid pixels ``sel`` (indices into the prepared pixels; None: all): depth
    ``e = (raw - pred) / raw = 1 - pred / raw``, disparity ``e = pred_disp * raw - 1``;
    e > 0: raw BEHIND the prediction."""
    if sel is None:
        p, raw = prep.p, prep.raw
    else:
        p, raw = prep.p[sel], prep.raw[sel]
    pred = s * p + t
    if space == "depth":
        return 1.0 - pred / raw
    return pred * raw - 1.0
