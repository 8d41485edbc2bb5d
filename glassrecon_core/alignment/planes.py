"""The ``planes`` alignment method: robust alignment, then the suggested pane planes.

``planes`` = ``robust`` (its fit, :func:`~.robust.fit_robust`, with the same options, seed
and mask use), then inside every glass instance whose suggested plane
(:func:`glassrecon_core.suggest.suggest_sample`, from the sensor's ring around the mask)
is confident (``confidence >= min_confidence``, default ``tolerances.SUGGEST_CONFIDENT``)
the depth is the ray-plane depth of that plane
(:func:`glassrecon_core.rays.ray_plane_depth`); elsewhere, and in instances without a
confident plane, the aligned prior. It fixes what no scale and shift can: a prior that is
itself wrong on the glass (it sees the garden through the window).

Unlike the paper's methods it USES THE GLASS MASK (and the camera intrinsics): its
:class:`~.registry.MethodSpec` says ``needs_mask`` and ``needs_intrinsics``, so tables mark
it (:data:`~.registry.MASK_METHODS`, :func:`~.registry.uses_glass_mask`) and the request
gives it the sample's mask and camera.

As an :class:`~glassrecon_core.alignment.request.AlignRequest`: its options are
:class:`PlanesOptions` (the ``robust`` options plus ``min_confidence``), and the request's
``use_mask`` decides only whether the robust fit leaves the glass pixels out (as for
``robust``); the pane planes always use the mask, whatever ``use_mask`` says.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from glassrecon_core import tolerances as tol
from glassrecon_core.camera import Intrinsics
from glassrecon_core.errors import AlignmentError
from glassrecon_core.rays import ray_plane_depth
from glassrecon_core.suggest.frames import SampleSuggestions, SuggestOptions, suggest_sample

from .common import Alignment, RobustOptions, Space, as_image, parse_options
from .cost import robust_limits, robust_work
from .registry import FitCall, MaskWording, MethodSpec, option_field, register_method
from .robust import fit_robust

__all__ = [
    "PLANES",
    "PlanesOptions",
    "PlanesResult",
    "align_planes",
    "apply_planes",
    "fit_planes",
]


@dataclass(frozen=True)
class PlanesOptions(RobustOptions):
    """Options of ``planes``: every :class:`RobustOptions` field (its robust fit,
    ``use_mask`` aside: the request's own field), plus min_confidence
    [``tolerances.SUGGEST_CONFIDENT``]: a pane's suggested plane replaces the prior only
    with at least this confidence (0..1)."""

    min_confidence: float = option_field(tol.SUGGEST_CONFIDENT, minimum=0.0, maximum=1.0,
                                         description="a pane's suggested plane replaces the "
                                         "prior only with at least this confidence")

    def __post_init__(self) -> None:
        super().__post_init__()
        v = self.min_confidence
        if isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v)
                                       and 0.0 <= v <= 1.0):
            raise AlignmentError(f"align: min_confidence must be a number in 0..1, got {v!r}")


@dataclass(frozen=True)
class PlanesResult:
    """The ``planes`` alignment and what it used. alignment: method ``planes`` (scale and
    shift of the robust fit; depth (H, W) float32 meters, 0 = invalid). suggestions: of
    every instance. used: the mask ids whose plane replaced the prior (confident ones)."""

    alignment: Alignment
    suggestions: SampleSuggestions
    used: tuple[int, ...]


def apply_planes(
    depth_m: npt.NDArray[np.floating[Any]],
    instances: npt.NDArray[np.integer[Any]],
    intrinsics: Intrinsics,
    suggestions: SampleSuggestions,
    *,
    min_confidence: float = tol.SUGGEST_CONFIDENT,
) -> tuple[npt.NDArray[np.float32], tuple[int, ...]]:
    """``depth_m`` (H, W) meters with every instance whose suggestion has a plane and
    ``confidence >= min_confidence`` replaced by that plane's ray-plane depth (pixels whose
    ray misses the plane keep ``depth_m``). Returns (depth (H, W) float32, ids used)."""
    out = np.array(depth_m, dtype=np.float32, copy=True)
    ids = np.asarray(instances)
    used = []
    for s in suggestions.instances:
        if s.plane is None or s.confidence < min_confidence:
            continue
        region = ids == s.mask_id
        z = ray_plane_depth(intrinsics, s.plane, mask=region)
        hit = region & (z > 0)
        out[hit] = z[hit]
        used.append(s.mask_id)
    return out, tuple(used)


def align_planes(
    prior: npt.NDArray[np.floating[Any]],
    raw_m: npt.NDArray[np.floating[Any]],
    instances: npt.NDArray[np.integer[Any]] | None,
    intrinsics: Intrinsics | None,
    *,
    space: Space = "depth",
    seed: int = 0,
    mask: npt.NDArray[Any] | None = None,
    valid: npt.NDArray[np.bool_] | None = None,
    min_confidence: float = tol.SUGGEST_CONFIDENT,
    suggest_options: SuggestOptions | None = None,
    suggestions: SampleSuggestions | None = None,
    **options: Any,
) -> PlanesResult:
    """The ``planes`` method (module docstring).

    prior: (H, W) relative prior; raw_m: (H, W) sensor depth, meters, 0 = none;
    instances: (H, W) glass instance ids (0 = not glass), required; intrinsics: the
    camera, required. mask: given to the robust fit as ``align(..., mask=mask)`` does
    (None: blind, as the paper's methods by default). options: :class:`RobustOptions`
    fields. suggestions: precomputed for this sample (else computed with
    ``suggest_options``). Raises AlignmentError when the mask or intrinsics are missing or
    the robust fit fails.
    """
    t0 = time.perf_counter()
    PlanesOptions(min_confidence=min_confidence)  # its check: a number in 0..1
    opts = parse_options(PlanesOptions, "planes", {**options, "min_confidence": min_confidence})
    p_img, r_img = as_image("prior", prior), as_image("raw depth", raw_m)
    if p_img.shape != r_img.shape:
        raise AlignmentError(f"align: prior is {p_img.shape[1]}x{p_img.shape[0]} but raw depth "
                             f"is {r_img.shape[1]}x{r_img.shape[0]}")
    call = FitCall(p_img, r_img, space, seed=seed, options=opts, mask=mask, valid=valid,
                   glass_mask=instances, intrinsics=intrinsics, t_start=t0)
    return _planes(call, suggest_options=suggest_options, suggestions=suggestions)


def _planes(call: FitCall, *, suggest_options: SuggestOptions | None = None,
            suggestions: SampleSuggestions | None = None) -> PlanesResult:
    opts: PlanesOptions = call.options if call.options is not None else PlanesOptions()
    instances, intrinsics, raw_m = call.glass_mask, call.intrinsics, call.raw_m
    if instances is None or intrinsics is None:
        raise AlignmentError(
            "method 'planes' needs the glass mask and the camera intrinsics of the sample "
            "(it uses the pane planes suggested around each glass instance)")
    ids = np.asarray(instances)
    if ids.shape != intrinsics.shape or ids.shape != np.shape(raw_m):
        raise AlignmentError(
            f"planes: glass mask {ids.shape}, sensor depth {np.shape(raw_m)} and intrinsics "
            f"{intrinsics.shape} must have the same (H, W)")
    a = fit_robust(call, method="planes")
    sug = suggestions if suggestions is not None else suggest_sample(
        raw_m, ids, intrinsics, options=suggest_options)
    depth, used = apply_planes(a.depth, ids, intrinsics, sug, min_confidence=opts.min_confidence)
    diag = replace(a.diagnostics, seconds=time.perf_counter() - call.t_start)
    return PlanesResult(
        alignment=Alignment(a.scale, a.shift, depth, "planes", a.space, diag),
        suggestions=sug, used=used)


def fit_planes(call: FitCall) -> Alignment:
    """The ``planes`` method (:class:`~.registry.MethodSpec` fit): ``call.options``
    (:class:`PlanesOptions`), ``call.glass_mask`` and ``call.intrinsics`` required."""
    return _planes(call).alignment


PLANES = register_method(MethodSpec(
    "planes", fit_planes, options=PlanesOptions, cost=robust_work, limits=robust_limits,
    needs_mask=True, needs_intrinsics=True,
    label="Planes † (robust + suggested pane planes)",
    description="robust, then the depth inside each confident glass pane from its suggested "
                "plane (uses the glass mask and the intrinsics)",
    mask_wording=MaskWording(
        blind="† glass mask used by the pane planes (robust fit blind)",
        used="† glass mask used by the pane planes (robust fit leaves glass pixels out)",
        ignored="† glass mask used by the pane planes (robust fit: mask given but not used "
                "(too few valid pixels outside it))")))
