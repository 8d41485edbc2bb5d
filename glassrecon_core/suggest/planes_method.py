"""The ``planes`` alignment method: robust alignment, then the suggested pane planes.

``planes`` = ``robust`` (exactly as :func:`glassrecon_core.alignment.align` does it, with the
same options, seed and mask use), then inside every glass instance whose suggested plane
(:func:`glassrecon_core.suggest.suggest_sample`, from the sensor's ring around the mask)
is confident (``confidence >= min_confidence``, default ``tolerances.SUGGEST_CONFIDENT``)
the depth is the ray-plane depth of that plane
(:func:`glassrecon_core.rays.ray_plane_depth`); elsewhere, and in instances without a
confident plane, the aligned prior. It fixes what no scale and shift can: a prior that is
itself wrong on the glass (it sees the garden through the window).

Unlike the paper's methods it USES THE GLASS MASK (and the camera intrinsics): tables
mark it (:data:`MASK_METHODS`, :func:`uses_glass_mask`, :data:`MASK_NOTE`; defined with
the other methods in :mod:`glassrecon_core.alignment.common`, re-exported here).

As an :class:`~glassrecon_core.alignment.request.AlignRequest`: its options are
:class:`PlanesOptions` (the ``robust`` options plus ``min_confidence``), and the request's
``use_mask`` decides only whether the robust fit leaves the glass pixels out (as for
``robust``); the pane planes always use the mask, whatever ``use_mask`` says.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from glassrecon_core import tolerances as tol
from glassrecon_core.alignment.common import (
    MASK_MARK,
    MASK_METHODS,
    MASK_NOTE,
    Alignment,
    PlanesOptions,
    Space,
    method_label,
    uses_glass_mask,
)
from glassrecon_core.alignment.dispatch import align
from glassrecon_core.camera import Intrinsics
from glassrecon_core.errors import AlignmentError
from glassrecon_core.rays import ray_plane_depth

from .frames import SampleSuggestions, SuggestOptions, suggest_sample

__all__ = [
    "MASK_MARK",
    "MASK_METHODS",
    "MASK_NOTE",
    "PlanesOptions",
    "PlanesResult",
    "align_planes",
    "apply_planes",
    "method_label",
    "uses_glass_mask",
]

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
    if instances is None or intrinsics is None:
        raise AlignmentError(
            "method 'planes' needs the glass mask and the camera intrinsics of the sample "
            "(it uses the pane planes suggested around each glass instance)")
    ids = np.asarray(instances)
    if ids.shape != intrinsics.shape or ids.shape != np.shape(raw_m):
        raise AlignmentError(
            f"planes: glass mask {ids.shape}, sensor depth {np.shape(raw_m)} and intrinsics "
            f"{intrinsics.shape} must have the same (H, W)")
    a = align(prior, raw_m, "robust", space=space, valid=valid, mask=mask, seed=seed, **options)
    sug = suggestions if suggestions is not None else suggest_sample(
        raw_m, ids, intrinsics, options=suggest_options)
    depth, used = apply_planes(a.depth, ids, intrinsics, sug, min_confidence=min_confidence)
    diag = replace(a.diagnostics, seconds=time.perf_counter() - t0)
    return PlanesResult(
        alignment=Alignment(a.scale, a.shift, depth, "planes", a.space, diag),
        suggestions=sug, used=used)
