"""Values under the cursor of the compare page: every map's value at one pixel.

:meth:`ProbeService.pixel_values` reads, at pixel (u, v) of one sample, the sensor depth,
the ground truth, the prior (in its own units) and, per alignment request, the aligned
depth and its relative error |pred - GT| / GT: the numbers behind the colours of each
compare tile (:class:`PixelValues`). The aligned depths come from
:meth:`CompareService.entry` (the disk cache the page's own align call filled), so a hover
costs a few array reads, never an alignment; the priors read are kept in a small LRU.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, Field

from app.errors import InvalidInput, NotFound
from app.services.compare import CompareService, check_prior
from app.services.samples import file_signature
from glassrecon_core.alignment.request import AlignRequest
from glassrecon_core.errors import GlassReconError
from glassrecon_core.evaluation.pipeline import resolve_space
from glassrecon_core.io import dataset

__all__ = ["MethodValue", "PixelValues", "PriorValue", "ProbeService"]


class PriorValue(BaseModel):
    """The prior at the pixel, in its own units."""

    value: float | None = Field(description="relative depth or disparity (null: not finite)")
    space: str = Field(description="the prior's space: depth or disparity")


class MethodValue(BaseModel):
    """One method's aligned depth at the pixel."""

    depth_m: float | None = Field(description="aligned depth, meters (null: no valid value)")
    error: float | None = Field(description="|pred - GT| / GT, a fraction (null without GT; "
                                "1.0 where the method gives no depth)")
    message: str | None = Field(default=None, description="why the method cannot align "
                                "this sample (then depth_m and error are null)")


class PixelValues(BaseModel):
    """``POST /api/samples/{stem}/values``: every compare map's value at pixel (u, v)."""

    u: int = Field(description="column, pixels")
    v: int = Field(description="row, pixels")
    glass: int = Field(description="glass instance id there, 0 = not glass")
    raw_m: float | None = Field(description="sensor depth, meters (null: no reading)")
    gt_m: float | None = Field(description="ground-truth depth, meters (null: none there)")
    prior: PriorValue
    methods: dict[str, MethodValue] = Field(description="per method of the request")


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


class ProbeService:
    """Pixel values over ``compare``'s samples and cached alignments. Thread-safe."""

    def __init__(self, compare: CompareService, *, keep_priors: int = 8) -> None:
        self.compare = compare
        self.keep_priors = keep_priors
        self._priors: OrderedDict[tuple[Any, ...], npt.NDArray[np.float32]] = OrderedDict()
        self._lock = threading.Lock()

    def _prior(self, prior: str, stem: str, shape: tuple[int, int]) -> npt.NDArray[np.float32]:
        """The prior (H, W) float32 of ``stem`` (its own units), cached by file signature."""
        root = self.compare.root
        path = dataset.prior_path(root, prior, stem)
        key = (prior, stem, file_signature(path))
        with self._lock:
            hit = self._priors.get(key)
            if hit is not None:
                self._priors.move_to_end(key)
                return hit
        values = dataset.read_prior(root, prior, stem, shape=shape)
        with self._lock:
            self._priors[key] = values
            while len(self._priors) > self.keep_priors:
                self._priors.popitem(last=False)
        return values

    def pixel_values(self, stem: str, prior: str, requests: Sequence[AlignRequest],
                     u: int, v: int) -> PixelValues:
        """Every compare map's value at pixel (u, v) (column, row; pixel centres at
        integers): see :class:`PixelValues`. InvalidInput (422) names ``u`` or ``v``
        outside the image; NotFound for an unknown sample or prior."""
        compare = self.compare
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
        prior_value = float(self._prior(prior, stem, (h, w))[v, u])
        methods: dict[str, MethodValue] = {}
        for req in requests:
            try:
                entry = compare.entry(stem, prior, req)
            except GlassReconError as exc:
                methods[req.method] = MethodValue(depth_m=None, error=None, message=str(exc))
                continue
            pred = float(entry.depth_m[v, u])
            ok = math.isfinite(pred) and pred > 0
            methods[req.method] = MethodValue(
                depth_m=pred if ok else None,
                error=(abs(pred - gt) / gt if ok else 1.0) if has_gt else None)
        return PixelValues(
            u=u, v=v, glass=int(sample.mask[v, u]),
            raw_m=raw if math.isfinite(raw) and raw > 0 else None,
            gt_m=gt if has_gt else None,
            prior=PriorValue(value=_num(prior_value), space=space),
            methods=methods,
        )
