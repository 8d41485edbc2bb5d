"""Images of a sample for the browser: RGB, mask, colour-mapped depth (raw, gt, completed,
prior-NAME) and the colour bar, as PNG bytes with a strong ETag.

The ETag is derived from the source files' (name, mtime, size) and the request's
parameters, so a matching ``If-None-Match`` is answered 304 before anything is decoded.
Encoded PNGs are kept in a small LRU. Colour mapping is :mod:`glassrecon_core.evaluation.colormap`.
"""

from __future__ import annotations

import hashlib
import math
import re
import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import cv2
import numpy as np
import numpy.typing as npt

from app.errors import InvalidInput, NotFound
from app.services.samples import SampleStore, file_signature
from glassrecon_core.errors import DatasetError
from glassrecon_core.evaluation import colormap
from glassrecon_core.io import dataset

__all__ = ["DEPTH_KINDS", "ImageResult", "ImageService", "check_range", "encode_png", "etag_matches",
           "etag_of", "range_headers"]

DEPTH_KINDS = ("raw", "gt", "completed")
_PRIOR_KIND = re.compile(r"prior-(?P<name>[A-Za-z0-9][A-Za-z0-9._-]{0,63})")  # fullmatch


def encode_png(image: npt.NDArray[np.uint8], *, rgb: bool = True) -> bytes:
    """PNG bytes of (H, W) grey, (H, W, 3) RGB or (H, W, 4) RGBA uint8 (fast compression)."""
    img: npt.NDArray[Any] = image
    if rgb and img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR if img.shape[2] == 3 else cv2.COLOR_RGBA2BGRA)
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:  # pragma: no cover - cv2 failure
        raise RuntimeError("could not encode PNG")
    return buf.tobytes()


@dataclass(frozen=True)
class ImageResult:
    """body is None when the client's ETag matched (answer 304)."""

    etag: str
    media_type: str
    body: bytes | None
    headers: dict[str, str] = field(default_factory=dict)


def etag_of(*parts: Any) -> str:
    """A strong ETag (quoted SHA-1 prefix) of ``parts``."""
    return '"' + hashlib.sha1(repr(parts).encode()).hexdigest()[:32] + '"'


def etag_matches(if_none_match: str | None, etag: str) -> bool:
    """Whether an ``If-None-Match`` header value matches ``etag`` (weak tags compare too)."""
    if not if_none_match:
        return False
    tags = [t.strip().removeprefix("W/") for t in if_none_match.split(",")]
    return etag in tags or "*" in tags


class ImageService:
    """PNG renderings of the samples of one :class:`SampleStore`."""

    def __init__(self, store: SampleStore, *, cache_size: int = 64) -> None:
        self.store = store
        self.cache_size = cache_size
        self._lock = threading.Lock()
        self._cache: OrderedDict[str, tuple[bytes, dict[str, str]]] = OrderedDict()

    def _serve(
        self,
        etag: str,
        if_none_match: str | None,
        media_type: str,
        make: Callable[[], tuple[bytes, dict[str, str]]],
        headers: dict[str, str] | None = None,
    ) -> ImageResult:
        with self._lock:
            hit = self._cache.get(etag)
            if hit is not None:
                self._cache.move_to_end(etag)
        if etag_matches(if_none_match, etag):
            return ImageResult(etag, media_type, None, hit[1] if hit else (headers or {}))
        if hit is None:
            hit = make()
            if self.cache_size:
                with self._lock:
                    self._cache[etag] = hit
                    while len(self._cache) > self.cache_size:
                        self._cache.popitem(last=False)
        return ImageResult(etag, media_type, hit[0], hit[1])

    # ------------------------------------------------------------------ RGB and mask

    def rgb(self, stem: str, *, if_none_match: str | None = None) -> ImageResult:
        """The RGB image file as stored (PNG or JPEG)."""
        p = self.store.paths(stem).rgb
        sig = file_signature(p)
        if sig[2] < 0:
            raise NotFound(f"no sample named {stem!r}")
        media = "image/png" if p.suffix.lower() == ".png" else "image/jpeg"
        return self._serve(etag_of("rgb", stem, sig), if_none_match, media,
                           lambda: (p.read_bytes(), {}))

    def mask(
        self,
        stem: str,
        *,
        style: Literal["ids", "overlay"] = "ids",
        alpha: int = 128,
        if_none_match: str | None = None,
    ) -> ImageResult:
        """``ids``: 8-bit grey PNG whose value is the instance id (0 = not glass; binary
        masks split into 1..K as the core does). ``overlay``: RGBA PNG, one colour per
        instance with opacity ``alpha``, transparent elsewhere."""
        if not 0 <= alpha <= 255:
            raise InvalidInput("alpha", "must be 0..255")
        sig = self.store.signature(stem)

        def make() -> tuple[bytes, dict[str, str]]:
            mask = self.store.load(stem).sample.mask
            if style == "overlay":
                return encode_png(colormap.instance_overlay(mask, alpha=alpha)), {}
            top = int(mask.max(initial=0))
            if top > 255:  # ids, not a count: a 16-bit mask made elsewhere may skip numbers
                n = int(np.count_nonzero(np.unique(mask)))
                raise InvalidInput("style", f"instance ids above 255 (the largest is {top}, "
                                   f"{n} instance(s)) do not fit the 8-bit ids PNG: use style=overlay")
            return encode_png(mask.astype(np.uint8), rgb=False), {}

        return self._serve(etag_of("mask", stem, sig, style, alpha), if_none_match,
                           "image/png", make)

    def sensor_depth(self, stem: str, *, if_none_match: str | None = None) -> ImageResult:
        """The sensor depth as a 16-bit grey PNG in millimetres (0 = no reading), for exact
        values under the cursor: meters = value / 1000 (``X-Depth-Scale: 1000``)."""
        sig = self.store.signature(stem)

        def make() -> tuple[bytes, dict[str, str]]:
            depth = self.store.load(stem).sample.depth_m
            mm = np.where(np.isfinite(depth) & (depth > 0), np.round(depth * 1000.0), 0.0)
            mm = np.where(mm > 65535, 0.0, mm).astype(np.uint16)
            ok, buf = cv2.imencode(".png", mm, [cv2.IMWRITE_PNG_COMPRESSION, 1])
            if not ok:  # pragma: no cover - cv2 failure
                raise RuntimeError("could not encode PNG")
            return buf.tobytes(), {"X-Depth-Scale": "1000", "X-Value-Unit": "mm"}

        return self._serve(etag_of("sensor-depth", stem, sig), if_none_match, "image/png", make,
                           {"X-Depth-Scale": "1000", "X-Value-Unit": "mm"})

    # ------------------------------------------------------------------ depth

    def depth(
        self,
        stem: str,
        kind: str,
        *,
        vmin: float | None = None,
        vmax: float | None = None,
        if_none_match: str | None = None,
    ) -> ImageResult:
        """Colour-mapped depth: ``raw`` (sensor), ``gt`` (evaluation depth), ``completed``
        or ``prior-NAME``. Range [vmin, vmax] (meters; the prior's own units for priors);
        default: 1st-99th percentile of the sensor depth (shared by raw, gt, completed so
        they compare) or of the prior. Headers ``X-Value-Min``/``X-Value-Max``/
        ``X-Value-Unit`` give the range used, for the colour bar."""
        check_range(vmin, vmax)
        paths = self.store.paths(stem)
        sig = self.store.signature(stem)
        if sig[0][2] < 0:
            raise NotFound(f"no sample named {stem!r}")
        prior = _PRIOR_KIND.fullmatch(kind)
        if kind in DEPTH_KINDS:
            src = {"raw": paths.sensor_depth, "gt": paths.gt, "completed": paths.completed}[kind]
            src_sig = file_signature(src)
            if src_sig[2] < 0:
                raise NotFound(f"sample {stem!r} has no {kind} depth yet")
            key = etag_of("depth", stem, kind, sig, src_sig, vmin, vmax)
            return self._serve(key, if_none_match, "image/png",
                               lambda: self._render_depth(stem, kind, src, vmin, vmax))
        if prior is not None:
            name = prior.group("name")
            try:
                p = dataset.prior_path(self.store.root, name, stem)
            except DatasetError as exc:
                raise InvalidInput("kind", str(exc)) from None
            info_sig = file_signature(p.parent / "prior.json")
            src_sig = file_signature(p)
            if src_sig[2] < 0 or info_sig[2] < 0:
                raise NotFound(f"prior {name!r} has no values for sample {stem!r}")
            key = etag_of("prior", stem, name, sig, src_sig, info_sig, vmin, vmax)
            return self._serve(key, if_none_match, "image/png",
                               lambda: self._render_prior(stem, name, vmin, vmax))
        raise InvalidInput(
            "kind", f"unknown depth kind {kind!r}: use raw, gt, completed or prior-NAME"
        )

    def _render_depth(
        self, stem: str, kind: str, src: Any, vmin: float | None, vmax: float | None
    ) -> tuple[bytes, dict[str, str]]:
        sample = self.store.load(stem).sample
        if kind == "raw":
            values = sample.depth_m
        else:
            values = dataset.read_gt(src)
            if values.shape != sample.depth_m.shape:
                raise InvalidInput("kind", f"{kind} depth of {stem!r} has the wrong size")
        lo, hi = (vmin, vmax) if vmin is not None and vmax is not None else (
            colormap.value_range(sample.depth_m))
        img = colormap.colorize_depth(values, vmin_m=lo, vmax_m=hi)
        return encode_png(img), range_headers(lo, hi, "m")

    def _render_prior(
        self, stem: str, name: str, vmin: float | None, vmax: float | None
    ) -> tuple[bytes, dict[str, str]]:
        info = dataset.read_prior_info(self.store.root, name)
        values = dataset.read_prior(self.store.root, name, stem)
        if vmin is not None and vmax is not None:
            lo, hi = vmin, vmax
        else:
            lo, hi = colormap.value_range(values, positive=info.space == "disparity")
        invert = info.space == "disparity"
        img = colormap.colorize(values, vmin=lo, vmax=hi, invert=invert)
        unit = "m" if info.metric else info.space
        return encode_png(img), range_headers(lo, hi, unit)

    # ------------------------------------------------------------------ colour bar

    def colorbar(
        self,
        *,
        length: int = 256,
        thickness: int = 16,
        orientation: Literal["horizontal", "vertical"] = "horizontal",
        invert: bool = False,
        if_none_match: str | None = None,
    ) -> ImageResult:
        """The colour bar of the depth images (low end left / bottom)."""
        key = etag_of("colorbar", length, thickness, orientation, invert)
        return self._serve(key, if_none_match, "image/png", lambda: (encode_png(
            colormap.colorbar(length=length, thickness=thickness, orientation=orientation,
                              invert=invert)), {}))


def check_range(vmin: float | None, vmax: float | None) -> None:
    """A colour range from a query (``min``/``max``, finite by the route): both or neither,
    max > min, and max - min a finite number. InvalidInput naming the field otherwise."""
    if (vmin is None) != (vmax is None):
        raise InvalidInput("min" if vmin is None else "max", "give both min and max, or neither")
    if vmin is not None and vmax is not None:
        if not vmax > vmin:
            raise InvalidInput("max", f"must be greater than min ({vmin:g})")
        if not math.isfinite(vmax - vmin):
            raise InvalidInput("max", f"the range {vmin:g} .. {vmax:g} is too wide to show")


def range_headers(lo: float, hi: float, unit: str) -> dict[str, str]:
    """The ``X-Value-Min``/``X-Value-Max``/``X-Value-Unit`` headers of a colour-mapped PNG."""
    return {"X-Value-Min": f"{lo:.6g}", "X-Value-Max": f"{hi:.6g}", "X-Value-Unit": unit}
