"""Values under the cursor of the compare page: every map's value at one pixel.

:func:`pixel_values` reads, at pixel (u, v) of one sample, the sensor depth, the ground
truth, the prior (in its own units) and, per alignment request, the aligned depth and its
relative error |pred - GT| / GT: the numbers behind the colours of each compare tile. The
aligned depths come from :meth:`CompareService.entry` (the disk cache the page's own align
call filled), so a hover costs a few array reads, never an alignment.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from app.errors import InvalidInput, NotFound
from app.services.compare import CompareService, check_prior
from app.services.samples import file_signature
from glassrecon_core import dataset
from glassrecon_core.errors import GlassReconError
from glassrecon_core.evaluate import resolve_space
from glassrecon_core.request import AlignRequest

__all__ = ["pixel_values"]

_PRIORS: OrderedDict[tuple[Any, ...], npt.NDArray[np.float32]] = OrderedDict()
_PRIORS_LOCK = threading.Lock()
_PRIORS_KEEP = 8


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _prior(compare: CompareService, prior: str, stem: str,
           shape: tuple[int, int]) -> npt.NDArray[np.float32]:
    """The prior (H, W) float32 of ``stem`` (its own units), cached by file signature."""
    path = dataset.prior_path(compare.root, prior, stem)
    key = (str(compare.root), prior, stem, file_signature(path))
    with _PRIORS_LOCK:
        hit = _PRIORS.get(key)
        if hit is not None:
            _PRIORS.move_to_end(key)
            return hit
    values = dataset.read_prior(compare.root, prior, stem, shape=shape)
    with _PRIORS_LOCK:
        _PRIORS[key] = values
        while len(_PRIORS) > _PRIORS_KEEP:
            _PRIORS.popitem(last=False)
    return values


def pixel_values(compare: CompareService, stem: str, prior: str,
                 requests: Sequence[AlignRequest], u: int, v: int) -> dict[str, Any]:
    """Every compare map's value at pixel (u, v) (column, row; pixel centres at integers).

    Returns ``{"u", "v", "glass" (instance id, 0 = not glass), "raw_m" (sensor depth,
    meters, null = no reading), "gt_m" (null = no ground truth there), "prior" {"value",
    "space"} (the prior's own units: relative depth or disparity), "methods": {method:
    {"depth_m", "error" (|pred - GT| / GT, a fraction; null without GT), "error"
    text when the method cannot align this sample}}}``. InvalidInput (422) names ``u`` or
    ``v`` outside the image; NotFound for an unknown sample or prior.
    """
    check_prior(compare.root, prior)
    sample = compare.store.load(stem).sample
    h, w = sample.shape
    if not 0 <= u < w:
        raise InvalidInput("u", f"must be in 0..{w - 1} (the image is {w} px wide), got {u}")
    if not 0 <= v < h:
        raise InvalidInput("v", f"must be in 0..{h - 1} (the image is {h} px high), got {v}")
    raw = float(sample.depth_m[v, u])
    gt_map = sample.gt_depth_m
    gt = float(gt_map[v, u]) if gt_map is not None else 0.0
    has_gt = math.isfinite(gt) and gt > 1e-6
    if not dataset.prior_path(compare.root, prior, stem).is_file():
        raise NotFound(f"prior {prior!r} has no values for sample {stem!r}")
    space, _ = resolve_space(compare.root, prior, "auto")
    prior_value = float(_prior(compare, prior, stem, (h, w))[v, u])
    methods: dict[str, Any] = {}
    for req in requests:
        try:
            entry = compare.entry(stem, prior, req)
        except GlassReconError as exc:
            methods[req.method] = {"depth_m": None, "error": None, "message": str(exc)}
            continue
        pred = float(entry.depth_m[v, u])
        ok = math.isfinite(pred) and pred > 0
        methods[req.method] = {
            "depth_m": pred if ok else None,
            "error": (abs(pred - gt) / gt if ok else 1.0) if has_gt else None,
        }
    return {
        "u": u, "v": v, "glass": int(sample.mask[v, u]),
        "raw_m": raw if math.isfinite(raw) and raw > 0 else None,
        "gt_m": gt if has_gt else None,
        "prior": {"value": _num(prior_value), "space": space},
        "methods": methods,
    }
