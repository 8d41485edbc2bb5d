"""The cost of the built-in methods' options: the request bounds (largest values, grid and
draw sizes, refinement loops) and the work models (work units, about 1 ns of CPU each,
calibrated by ``benchmarks/bench_align_limits.py``). Each method's
:class:`~.registry.MethodSpec` names its own ``limits`` and ``cost``; these are those of
``local`` (:func:`local_limits`, :func:`local_work`), ``robust`` and ``planes``
(:func:`robust_limits`, :func:`robust_work`).
"""

from __future__ import annotations

import math
from collections.abc import Collection
from typing import Any

from .registry import AlignRequestError

__all__ = [
    "MAX_DRAWN_PIXELS",
    "MAX_OPTION_INT",
    "MAX_PATCHES",
    "MAX_REFINE_LOOPS",
    "MAX_SCREENED",
    "MAX_WORK",
    "local_limits",
    "local_work",
    "robust_limits",
    "robust_work",
]

#: Largest value of an integer option (iterations, pixel counts, rows, ...): the defaults
#: are at most 16384; a larger value only asks for work nobody waits for (an aligner
#: given ``rows=10**12`` loops for hours, ``iterations=10**20`` fails in numpy).
MAX_OPTION_INT = 1_000_000
#: Largest ``rows * cols`` grid of ``local`` / ``robust`` (defaults 16 and 64; one Python
#: step per patch).
MAX_PATCHES = 65_536
#: Largest ``rows * cols * iterations * sample_size`` (the pixels drawn, int64 each:
#: 2**25 is 256 MiB; the defaults draw 16000 and 5120).
MAX_DRAWN_PIXELS = 2**25
#: Largest refinement loops of ``robust`` / ``planes``: ``refine_iterations`` and
#: ``polish_iterations`` (defaults 1 and 4; a least-squares pass over up to
#: ``refine_pixels`` / ``polish_pixels`` each), ``top_k`` (default 4) and ``top_k *
#: refine_iterations``.
MAX_REFINE_LOOPS = 1000
#: Largest ``rows * cols * iterations * screen_pixels`` of ``robust`` / ``planes`` (every
#: candidate scored on every screened pixel; the defaults score 524288).
MAX_SCREENED = 2**30
#: Largest work of one request (every method of it together), in work units: about 1 ns
#: of CPU each on the machine that calibrated the models (``benchmarks/bench_align_limits.py``
#: measures them and the worst request within this bound), so about 0.5 s, as POST /fit is
#: bounded. The defaults ask for 0.06 s (local) and 0.02 s (robust).
MAX_WORK = 500_000_000


def _bound(full: Any, given: Collection[str], factors: tuple[str, ...], limit: int,
           blame: tuple[str, ...], fallback: str) -> None:
    """AlignRequestError when the product of the options ``factors`` of ``full`` exceeds
    ``limit``; it names the first of ``blame`` that was ``given`` (else ``fallback``: an
    option, or ``options`` itself), and the values (and their product, over two factors)."""
    values = [int(getattr(full, f)) for f in factors]
    product = math.prod(values)
    if product <= limit:
        return
    name = next((n for n in blame if n in given), fallback)
    got = " x ".join(map(str, values)) + (f" = {product}" if len(values) > 2 else "")
    raise AlignRequestError(f"options.{name}" if name != "options" else name,
                            f"{' x '.join(factors)} must be at most {limit}, got {got}")


def local_limits(full: Any, given: Collection[str]) -> None:
    """The bounds between ``local``'s options (the grid and the pixels drawn); the error
    names one of the options ``given``."""
    _bound(full, given, ("rows", "cols"), MAX_PATCHES, ("rows",), "cols")
    _bound(full, given, ("rows", "cols", "iterations", "sample_size"), MAX_DRAWN_PIXELS,
           ("iterations", "sample_size", "rows", "cols"), "options")


def robust_limits(full: Any, given: Collection[str]) -> None:
    """``local``'s bounds, plus the refinement loops (``top_k x refine_iterations``) and
    the screened pixels of ``robust`` / ``planes``."""
    local_limits(full, given)
    _bound(full, given, ("top_k", "refine_iterations"), MAX_REFINE_LOOPS, ("top_k",),
           "refine_iterations")
    _bound(full, given, ("rows", "cols", "iterations", "screen_pixels"), MAX_SCREENED,
           ("screen_pixels", "iterations", "rows", "cols"), "options")


#
# Work units (about 1 ns of CPU each, calibrated by benchmarks/bench_align_limits.py) of the
# steps whose cost the options set. Counts the image caps (refine_pixels, a patch's pixels)
# are taken at their worst over image sizes, so that a request is valid or not whatever the
# sample (the same request is cached, linked and benchmarked across samples); the passes
# over every valid pixel of the image (validity, global least squares, the final depth) are
# not counted: every request of every method makes them.
_UNITS_PATCH = 30_000  # Python step per grid patch (slice, valid pixels, draws)
_UNITS_DRAWN = 60  # per drawn pixel: draw, sort for repeats, gather, 2x2 normal equations
_UNITS_PERMUTED = 70  # per patch pixel permuted per draw when a patch has < 4 m^2 pixels
_UNITS_L1_CANDIDATE = 17_000  # local: exact L1 selection per candidate (64 groups of bounds)
_UNITS_ROBUST_CANDIDATE = 4_500  # robust: per candidate, besides its screened pixels
_UNITS_SCREENED = 5  # robust: per candidate and screened pixel (float32 cost)
_UNITS_REFINED = 20  # robust: per refit pass and pixel (top_k x (refine_iterations + 1))
_UNITS_POLISHED = 40  # robust: per polish step and pixel (median of the band, weighted fit)


def _draw_work(rows: int, cols: int, iterations: int, sample_size: int,
               n_pixels: int | None) -> tuple[float, float]:
    """(work of the draws, candidates drawn) of a ``rows x cols`` grid with ``iterations``
    draws of ``sample_size`` pixels per patch (:func:`~.local.draw_local_samples`): a patch
    with fewer than 4 m^2 valid pixels permutes them all per draw (at worst 4 m^2, when
    ``n_pixels`` is None), a larger one draws m and rejects repeats."""
    patches = rows * cols
    cand = float(patches) * iterations
    m = sample_size
    per_patch = None if n_pixels is None else n_pixels // patches
    permuted = 4 * m * m if per_patch is None else (per_patch if per_patch < 4 * m * m else 0)
    return (patches * _UNITS_PATCH + cand * m * _UNITS_DRAWN + cand * permuted * _UNITS_PERMUTED,
            cand)


def local_work(opts: Any, n_pixels: int | None = None) -> float:
    """Work units of ``local`` with ``opts`` on an image of ``n_pixels`` valid pixels (None:
    the worst over image sizes): the draws and every candidate's exact L1 selection."""
    draws, cand = _draw_work(opts.rows, opts.cols, opts.iterations, opts.sample_size, n_pixels)
    return draws + cand * _UNITS_L1_CANDIDATE


def robust_work(opts: Any, n_pixels: int | None = None) -> float:
    """Work units of ``robust`` (and ``planes``: its robust fit; the pane planes cost what
    the sample's panes cost, whatever the options) with ``opts`` on ``n_pixels`` valid
    pixels (None: the worst over image sizes): draws, screening every candidate on
    ``screen_pixels``, ``top_k x (refine_iterations + 1)`` passes over ``refine_pixels`` and
    ``polish_iterations + 1`` over ``polish_pixels``."""
    draws, cand = _draw_work(opts.rows, opts.cols, opts.iterations, opts.sample_size, n_pixels)

    def cap(k: int) -> int:
        return k if n_pixels is None else min(k, n_pixels)

    return (draws + (cand + 1) * (_UNITS_ROBUST_CANDIDATE + cap(opts.screen_pixels) * _UNITS_SCREENED)
            + opts.top_k * (opts.refine_iterations + 1) * cap(opts.refine_pixels) * _UNITS_REFINED
            + (opts.polish_iterations + 1) * cap(opts.polish_pixels) * _UNITS_POLISHED)
