"""``align(prior, raw, method)``: the one entry point of the alignment methods, dispatched
through the registry (:mod:`.registry`): the method's :class:`~.registry.MethodSpec` parses
its options and fits.

Built in: ``global`` (:mod:`.global_fit`), ``local`` (:mod:`.local`, the published method),
``robust`` (:mod:`.robust`, ours), ``none`` (:mod:`.metric`: the prior is already metric,
depth or disparity in 1/m: returned as is, scale 1, shift 0) and ``planes``
(:mod:`.planes`; it needs the sample's glass mask and camera: through
:func:`~.request.align_request`). ``space="disparity"``: the prior is a disparity-like
quantity; it is fitted against ``1 / raw`` and the result inverted back; disparity <=
``DISPARITY_EPS`` gives depth 0. Valid pixels and the output: see :mod:`.common`.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from glassrecon_core.camera import Intrinsics
from glassrecon_core.errors import AlignmentError

from .common import (
    SPACES,
    Alignment,
    FloatArray,
    Method,
    Space,
    as_image,
    parse_options,
)
from .local import LocalDraws
from .registry import FitCall, MethodSpec, get_method

__all__ = ["align", "run_method"]


def run_method(
    spec: MethodSpec,
    prior: FloatArray,
    raw_m: FloatArray,
    *,
    space: Space = "depth",
    seed: int = 0,
    options: Mapping[str, Any] | None = None,
    mask: npt.NDArray[Any] | None = None,
    valid: npt.NDArray[np.bool_] | None = None,
    glass_mask: npt.NDArray[Any] | None = None,
    intrinsics: Intrinsics | None = None,
    draws: LocalDraws | None = None,
    t_start: float | None = None,
) -> Alignment:
    """Check the inputs and run ``spec``'s fit (what :func:`align` and
    :func:`~.request.align_request` share): ``options`` parsed into ``spec.options``
    (AlignmentError naming unknown or bad ones; a method without options takes none),
    ``draws`` only for a method that takes them, prior and raw depth 2-D of one shape."""
    t0 = time.perf_counter() if t_start is None else t_start
    method = spec.name
    if space not in SPACES:
        raise AlignmentError(f"align: unknown space {space!r}; choose depth or disparity")
    opts: Any = None
    if spec.options is None:
        if options:
            raise AlignmentError(f"align: method '{method}' takes no options, got "
                                 f"{', '.join(sorted(options))}")
    else:
        opts = parse_options(spec.options, method, options or {})
    if draws is not None and not spec.takes_draws:
        raise AlignmentError(f"align: precomputed draws are not used by method '{method}' "
                             "(only by a method that draws, such as 'local')")
    p_img = as_image("prior", prior)
    r_img = as_image("raw depth", raw_m)
    if p_img.shape != r_img.shape:
        raise AlignmentError(f"align: prior is {p_img.shape[1]}x{p_img.shape[0]} but raw depth "
                             f"is {r_img.shape[1]}x{r_img.shape[0]}")
    if draws is not None and draws.shape != r_img.shape:
        raise AlignmentError(f"align: draws are for {draws.shape}, images are {r_img.shape}")
    return spec.fit(FitCall(p_img, r_img, space, seed=seed, options=opts, mask=mask, valid=valid,
                            glass_mask=glass_mask, intrinsics=intrinsics, draws=draws,
                            t_start=t0))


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
    """Align ``prior`` to ``raw_m`` with ``method`` (a registered method,
    :func:`~.registry.method_names`).

    prior: (H, W) float, relative depth (space "depth") or disparity-like (space
    "disparity"); non-finite = invalid. raw_m: (H, W) float sensor depth, meters; 0 / NaN
    = no reading. valid: optional (H, W) bool further restricting the fit pixels. mask:
    optional (H, W) glass mask (0 = not glass): pixels with mask > 0 are excluded from the
    fit (``robust`` ignores it when fewer than ``mask_min_valid`` of the valid pixels
    would remain). seed: random draws (local, robust). draws: precomputed
    :func:`draw_local_samples` for ``local`` (tests). options: the fields of the method's
    options class (:class:`LocalOptions` for ``local``, :class:`RobustOptions` for
    ``robust``; none for ``global`` / ``none``).

    Returns an :class:`Alignment`; depth (H, W) float32 meters, 0 = invalid. Raises
    AlignmentError on bad input, when fewer than 2 pixels are valid, or when the prior is
    constant over them (global least squares, the fallback of every method, is then
    undetermined). ``local`` with no candidate (every patch too sparse or every draw
    degenerate) falls back to global least squares (diagnostics.fallback says so). A
    method that needs the sample's glass mask or camera (``planes``) is refused: it runs
    through :func:`~.request.align_request`.
    """
    t_start = time.perf_counter()
    spec = get_method(method)
    if space not in SPACES:
        raise AlignmentError(f"align: unknown space {space!r}; choose depth or disparity")
    if spec.needs_mask or spec.needs_intrinsics:
        what = " and ".join(w for w, n in (("glass mask", spec.needs_mask),
                                           ("camera intrinsics", spec.needs_intrinsics)) if n)
        raise AlignmentError(f"align: method '{method}' needs a sample's {what}: use "
                             "glassrecon_core.alignment.align_request")
    return run_method(spec, prior, raw_m, space=space, seed=seed, options=options, mask=mask,
                      valid=valid, draws=draws, t_start=t_start)
