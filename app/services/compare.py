"""Compare alignment methods on one sample: metrics, aligned-depth and error-map PNGs.

:meth:`CompareService.align` aligns a sample's precomputed prior to its sensor depth with
each requested method (:func:`glassrecon_core.align.align`, called exactly as
:func:`glassrecon_core.evaluate.evaluate_arrays` calls it, so the numbers equal those of
``glassrecon eval`` and the benchmark page) and scores it against the ground truth
(:func:`glassrecon_core.metrics.depth_metrics`, over the image and over glass).

Results are cached on disk under ``DATASET/.glassrecon/align-cache/<prior>/<stem>/``: one
``<method>-<key>.npy`` (aligned depth, float32 meters) and ``.json`` (scale, shift,
metrics, diagnostics) per key. The key hashes the sample, prior, method, parameters
(seed, use_mask), the code version (:data:`CODE_VERSION`: the core's version and the
source of the alignment, metric and error-map modules) and the (mtime, size) of every
input file (sensor depth, intrinsics, mask, GT, prior, prior.json), so a re-annotated
sample or a new prior is never served stale. PNGs carry a strong ETag derived from the
key (answered 304 before anything is decoded) and sit in a small in-memory LRU.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

import glassrecon_core
from app.errors import InvalidInput, NotFound
from app.services.images import ImageResult, encode_png, etag_matches, etag_of
from app.services.samples import SampleStore, StemLocks, file_signature
from glassrecon_core import align as align_mod
from glassrecon_core import colormap, dataset, errormap, evaluate, metrics, planes_method, suggest
from glassrecon_core.align import Method
from glassrecon_core.errors import DatasetError, GlassReconError
from glassrecon_core.evaluate import evaluate_method

__all__ = [
    "CACHE_SUBDIR",
    "CODE_VERSION",
    "CompareService",
    "MethodEntry",
    "check_methods",
    "check_prior",
    "compare_service",
]

log = logging.getLogger("glassrecon.app")

#: Folder under ``DATASET/.glassrecon`` holding the cached alignments.
CACHE_SUBDIR = "align-cache"
#: Cached entries kept per (prior, sample, method); older ones are deleted.
KEEP_PER_METHOD = 4


def _code_version() -> str:
    h = hashlib.sha1(glassrecon_core.__version__.encode())
    for mod in (align_mod, metrics, errormap, evaluate, planes_method, suggest):
        try:
            h.update(Path(str(mod.__file__)).read_bytes())
        except OSError:  # pragma: no cover - a zipped install: the version must do
            h.update(mod.__name__.encode())
    return f"{glassrecon_core.__version__}+{h.hexdigest()[:12]}"


#: Version of the code that produces cached results (core version + source hash).
CODE_VERSION = _code_version()


def _num(v: float | None) -> float | None:
    return None if v is None or not math.isfinite(v) else float(v)


def _metrics_json(m: metrics.DepthMetrics) -> dict[str, Any]:
    return m.to_json()


@dataclass(frozen=True)
class MethodEntry:
    """One cached alignment: ``meta`` (the JSON on disk) and the aligned depth
    (H, W) float32 meters, 0 = invalid. cached: it came from the disk cache."""

    meta: dict[str, Any]
    depth_m: npt.NDArray[np.float32]
    cached: bool


@dataclass(frozen=True)
class _Inputs:
    stem: str
    prior: str
    space: str
    metric: bool
    signature: tuple[Any, ...]


class CompareService:
    """Alignments of one dataset's samples for the compare page (thread-safe)."""

    def __init__(self, store: SampleStore, cache_root: Path, *, png_cache_size: int = 64) -> None:
        self.store = store
        self.root = store.root
        self.cache_root = Path(cache_root)
        self.png_cache_size = png_cache_size
        self._locks = StemLocks()
        self._png_lock = threading.Lock()
        self._png: OrderedDict[str, tuple[bytes, dict[str, str]]] = OrderedDict()
        #: counters for tests and logs: alignments computed / served from the disk cache
        self.computed = 0
        self.hits = 0

    # ------------------------------------------------------------------ inputs

    def _prior(self, name: str, stem: str) -> tuple[str, bool]:
        """(space, metric) of prior ``name``; NotFound when it does not exist or has no
        values for ``stem``."""
        check_prior(self.root, name)
        if not dataset.prior_path(self.root, name, stem).is_file():
            raise NotFound(f"prior {name!r} has no values for sample {stem!r}")
        space, metric = evaluate.resolve_space(self.root, name, "auto")
        return space, metric

    def _inputs(self, stem: str, prior: str) -> _Inputs:
        paths = self.store.paths(stem)  # validates the stem (422)
        if file_signature(paths.rgb)[2] < 0:
            raise NotFound(f"no sample named {stem!r}")
        space, is_metric = self._prior(prior, stem)
        pdir = self.root / dataset.PRIORS_DIR / prior
        files = (paths.sensor_depth, paths.intrinsics, paths.mask, paths.gt,
                 pdir / f"{stem}.npy", pdir / "prior.json")
        sig = (tuple(file_signature(f) for f in files), self.store.depth_scale,
               self.store.default_depth_scale)
        return _Inputs(stem, prior, space, is_metric, sig)

    def _key(self, inp: _Inputs, method: str, seed: int, use_mask: bool) -> str:
        blob = json.dumps([inp.stem, inp.prior, method, {"seed": seed, "use_mask": use_mask},
                           CODE_VERSION, repr(inp.signature)], sort_keys=True)
        return hashlib.sha1(blob.encode()).hexdigest()[:20]

    def _entry_dir(self, inp: _Inputs) -> Path:
        return self.cache_root / CACHE_SUBDIR / inp.prior / inp.stem

    # ------------------------------------------------------------------ alignment

    def entry(self, stem: str, prior: str, method: str, *, seed: int = 0,
              use_mask: bool = False, inputs: _Inputs | None = None) -> MethodEntry:
        """The alignment of ``stem``'s prior ``prior`` by ``method``: from the disk cache,
        else computed (and cached). Raises NotFound, InvalidInput, or AlignmentError (422)
        when the method cannot align this sample."""
        inp = inputs if inputs is not None else self._inputs(stem, prior)
        check_methods([method], metric=inp.metric)
        key = self._key(inp, method, seed, use_mask)
        d = self._entry_dir(inp)
        meta_p, npy_p = d / f"{method}-{key}.json", d / f"{method}-{key}.npy"
        with self._locks.hold(key):
            hit = self._read_entry(meta_p, npy_p)
            if hit is not None:
                self.hits += 1
                return hit
            meta, depth = self._compute(inp, method, seed, use_mask, key)
            try:
                dataset.write_npy(npy_p, depth)
                dataset.write_json(meta_p, meta)  # last: its presence means complete
                self._prune(d, method)
            except OSError as exc:  # a read-only dataset still works, uncached
                log.warning("cannot write the alignment cache %s: %s", d, exc)
            self.computed += 1
            return MethodEntry(meta=meta, depth_m=depth, cached=False)

    def _read_entry(self, meta_p: Path, npy_p: Path) -> MethodEntry | None:
        if not meta_p.is_file():
            return None
        try:
            meta = json.loads(meta_p.read_text(encoding="utf-8"))
            depth = np.load(npy_p, allow_pickle=False)
        except (OSError, ValueError) as exc:
            log.warning("ignoring a broken alignment cache entry %s: %s", meta_p, exc)
            return None
        if not isinstance(meta, dict) or meta.get("code_version") != CODE_VERSION:
            return None
        return MethodEntry(meta=meta, depth_m=depth.astype(np.float32, copy=False), cached=True)

    def _prune(self, d: Path, method: str) -> None:
        def mtime(p: Path) -> int:
            try:
                return p.stat().st_mtime_ns
            except OSError:
                return 0

        metas = sorted(d.glob(f"{method}-*.json"), key=mtime, reverse=True)
        for old in metas[KEEP_PER_METHOD:]:
            old.unlink(missing_ok=True)
            old.with_suffix(".npy").unlink(missing_ok=True)

    def _compute(self, inp: _Inputs, method: str, seed: int, use_mask: bool, key: str
                 ) -> tuple[dict[str, Any], npt.NDArray[np.float32]]:
        sample = self.store.load(inp.stem).sample
        prior = dataset.read_prior(self.root, inp.prior, inp.stem, shape=sample.shape)
        gt = self._gt(inp.stem, sample.shape)
        # the same call as `glassrecon eval` makes for each method
        a, scored = evaluate_method(prior, sample.depth_m, gt, sample.mask,
                                    method=method,  # type: ignore[arg-type]
                                    space=inp.space,  # type: ignore[arg-type]
                                    stem=inp.stem, seed=seed, use_mask=use_mask,
                                    intrinsics=sample.intrinsics)  # planes: the pane planes
        m_all, m_glass = scored.all_m, scored.glass
        meta = {
            "key": key, "code_version": CODE_VERSION, "stem": inp.stem, "prior": inp.prior,
            "method": method, "space": inp.space, "seed": seed, "use_mask": use_mask,
            "scale": _num(a.scale), "shift": _num(a.shift),
            "seconds": _num(a.diagnostics.seconds),
            "image": _metrics_json(m_all), "glass": _metrics_json(m_glass),
            "has_gt": gt is not None,
            "diagnostics": a.diagnostics.to_json(),
            "created_at": time.time(),
        }
        return meta, a.depth

    def _gt(self, stem: str, shape: tuple[int, int]) -> npt.NDArray[np.float32] | None:
        p = self.store.paths(stem).gt
        if not p.is_file():
            return None
        gt = dataset.read_gt(p)
        if gt.shape != shape:
            raise DatasetError(f"{p}: ground truth is {gt.shape[1]}x{gt.shape[0]} but the sample "
                               f"is {shape[1]}x{shape[0]}")
        return gt

    def align(self, stem: str, prior: str, methods: Sequence[str], *, seed: int = 0,
              use_mask: bool = False) -> dict[str, Any]:
        """Every method on one sample (the body of ``POST /api/samples/{stem}/align``).

        Per method: scale, shift, AbsRel / delta1 over the image and over glass (null
        without GT), seconds (the alignment's wall time when it was computed), whether it
        came from the cache, diagnostics, and the URLs of the aligned-depth PNG and the
        error-map PNG (one colour scale shared by all methods: ``error_range``). A method
        that cannot align this sample has ``error`` instead of numbers."""
        inp = self._inputs(stem, prior)
        wanted = check_methods(methods, metric=inp.metric)
        sample = self.store.load(stem).sample
        gt = self._gt(stem, sample.shape)
        entries: dict[str, MethodEntry | str] = {}
        for m in wanted:
            try:
                entries[m] = self.entry(stem, prior, m, seed=seed, use_mask=use_mask, inputs=inp)
            except GlassReconError as exc:
                entries[m] = str(exc)
        lo, hi = colormap.value_range(sample.depth_m)
        errors = []
        if gt is not None:
            errors = [errormap.relative_error(e.depth_m, gt) for e in entries.values()
                      if isinstance(e, MethodEntry)]
        emax = errormap.shared_error_max(errors)
        base = f"/api/samples/{stem}"
        q = f"seed={seed}&use_mask={'true' if use_mask else 'false'}"
        out_methods: list[dict[str, Any]] = []
        for name, e in entries.items():
            if isinstance(e, str):
                out_methods.append({"method": name, "error": e})
                continue
            meta = e.meta
            aurl = f"{base}/align/{prior}/{name}"
            out_methods.append({
                "method": name, "scale": meta["scale"], "shift": meta["shift"],
                "image": meta["image"], "glass": meta["glass"], "seconds": meta["seconds"],
                "cached": e.cached, "diagnostics": meta["diagnostics"],
                "urls": {
                    "depth": f"{aurl}/depth.png?{q}&min={lo:.6g}&max={hi:.6g}",
                    **({"error": f"{aurl}/error.png?{q}&max={emax:g}"} if gt is not None else {}),
                    "viewer": f"/viser?stem={stem}&prior={prior}&method={name}",
                },
            })
        sensor_all = sensor_glass = metrics.DepthMetrics(float("nan"), float("nan"), 0)
        split = None
        sensor_absrel = None
        if gt is not None:
            sensor_all = metrics.depth_metrics(sample.depth_m, gt)
            sensor_glass = metrics.depth_metrics(sample.depth_m, gt, region=sample.mask > 0)
            split = metrics.split_of(sample.depth_m, gt)
            sensor_absrel = _num(metrics.sensor_absrel(sample.depth_m, gt))
        rng = f"min={lo:.6g}&max={hi:.6g}"
        return {
            "stem": stem, "prior": prior, "space": inp.space, "metric": inp.metric,
            "seed": seed, "use_mask": use_mask, "code_version": CODE_VERSION,
            "width": sample.shape[1], "height": sample.shape[0],
            "has_gt": gt is not None, "split": split, "sensor_absrel": sensor_absrel,
            "sensor": {"image": _metrics_json(sensor_all), "glass": _metrics_json(sensor_glass)},
            "glass_pixels": int((sample.mask > 0).sum()),
            "depth_range": {"min": lo, "max": hi, "unit": "m"},
            "error_range": {"min": 0.0, "max": emax, "unit": "relative"},
            "methods": out_methods,
            "urls": {
                "rgb": f"{base}/rgb.png",
                "mask": f"{base}/mask.png?style=overlay",
                "raw": f"{base}/depth/raw.png?{rng}",
                **({"gt": f"{base}/depth/gt.png?{rng}"} if gt is not None else {}),
                "prior": f"{base}/depth/prior-{prior}.png",
            },
        }

    # ------------------------------------------------------------------ PNGs

    def _serve(self, etag: str, if_none_match: str | None,
               make: Callable[[], tuple[bytes, dict[str, str]]]) -> ImageResult:
        with self._png_lock:
            hit = self._png.get(etag)
            if hit is not None:
                self._png.move_to_end(etag)
        if etag_matches(if_none_match, etag):
            return ImageResult(etag, "image/png", None, hit[1] if hit else {})
        if hit is None:
            hit = make()
            if self.png_cache_size:
                with self._png_lock:
                    self._png[etag] = hit
                    while len(self._png) > self.png_cache_size:
                        self._png.popitem(last=False)
        return ImageResult(etag, "image/png", hit[0], hit[1])

    def depth_png(self, stem: str, prior: str, method: str, *, seed: int = 0,
                  use_mask: bool = False, vmin: float | None = None, vmax: float | None = None,
                  if_none_match: str | None = None) -> ImageResult:
        """The aligned depth, TURBO over [vmin, vmax] meters (default: the sensor depth's
        1st-99th percentile, as the raw depth image), invalid black."""
        _check_range(vmin, vmax)
        inp = self._inputs(stem, prior)
        check_methods([method], metric=inp.metric)
        key = self._key(inp, method, seed, use_mask)
        etag = etag_of("aligned-depth", key, vmin, vmax)

        def make() -> tuple[bytes, dict[str, str]]:
            e = self.entry(stem, prior, method, seed=seed, use_mask=use_mask, inputs=inp)
            lo, hi = (vmin, vmax) if vmin is not None and vmax is not None else (
                colormap.value_range(self.store.load(stem).sample.depth_m))
            img = colormap.colorize_depth(e.depth_m, vmin_m=lo, vmax_m=hi)
            return encode_png(img), _range_headers(lo, hi, "m")

        return self._serve(etag, if_none_match, make)

    def error_png(self, stem: str, prior: str, method: str, *, seed: int = 0,
                  use_mask: bool = False, vmax: float | None = None, outline: bool = True,
                  if_none_match: str | None = None) -> ImageResult:
        """The relative error map |pred - GT| / GT, TURBO from 0 to ``vmax`` (default
        :data:`~glassrecon_core.errormap.DEFAULT_ERROR_MAX`), no GT black, glass outlined
        in white (``outline``). NotFound when the sample has no ground truth."""
        top = errormap.DEFAULT_ERROR_MAX if vmax is None else float(vmax)
        if not (math.isfinite(top) and top > 0):
            raise InvalidInput("max", "must be a positive number")
        inp = self._inputs(stem, prior)
        check_methods([method], metric=inp.metric)
        if not self.store.paths(stem).gt.is_file():
            raise NotFound(f"sample {stem!r} has no ground truth: no error map")
        key = self._key(inp, method, seed, use_mask)
        etag = etag_of("error-map", key, top, outline)

        def make() -> tuple[bytes, dict[str, str]]:
            e = self.entry(stem, prior, method, seed=seed, use_mask=use_mask, inputs=inp)
            sample = self.store.load(stem).sample
            gt = self._gt(stem, sample.shape)
            if gt is None:  # removed meanwhile
                raise NotFound(f"sample {stem!r} has no ground truth: no error map")
            err = errormap.relative_error(e.depth_m, gt)
            img = errormap.error_image(err, vmax=top, instances=sample.mask if outline else None)
            return encode_png(img), _range_headers(0.0, top, "relative")

        return self._serve(etag, if_none_match, make)


def check_prior(root: Path, name: str) -> None:
    """NotFound unless ``name`` is a prior of dataset ``root`` (``priors/NAME/prior.json``)."""
    try:
        dataset.validate_prior_name(name)
    except DatasetError:
        raise NotFound(f"no prior named {name!r}") from None
    names = dataset.list_priors(root)
    if name not in names:
        avail = ", ".join(names) if names else "none"
        raise NotFound(f"no prior named {name!r} in this dataset (available: {avail})")


def check_methods(methods: Sequence[str] | None, *, metric: bool) -> list[Method]:
    """Methods validated by :func:`glassrecon_core.evaluate.parse_methods` (duplicates
    removed; ``none`` only for a metric prior), else InvalidInput naming ``methods``.
    None: the default, global, local, robust (plus none for a metric prior)."""
    if methods is None:
        methods = ["global", "local", "robust", *(["none"] if metric else [])]
    if not methods:
        raise InvalidInput("methods", "give at least one method")
    try:
        return list(evaluate.parse_methods(list(methods), metric=metric))
    except GlassReconError as exc:
        raise InvalidInput("methods", str(exc)) from None


def _check_range(vmin: float | None, vmax: float | None) -> None:
    if (vmin is None) != (vmax is None):
        raise InvalidInput("min" if vmin is None else "max", "give both min and max, or neither")
    if vmin is not None and vmax is not None and not vmax > vmin:
        raise InvalidInput("max", f"must be greater than min ({vmin:g})")


def _range_headers(lo: float, hi: float, unit: str) -> dict[str, str]:
    return {"X-Value-Min": f"{lo:.6g}", "X-Value-Max": f"{hi:.6g}", "X-Value-Unit": unit}


_MAKE_LOCK = threading.Lock()


def compare_service(services: Any) -> CompareService:
    """The app's :class:`CompareService`, made on first use and kept in
    ``services.extra["compare"]`` (cache under ``DATASET/.glassrecon/align-cache``)."""
    svc = services.extra.get("compare")
    if svc is None:
        with _MAKE_LOCK:
            svc = services.extra.get("compare")
            if svc is None:
                svc = CompareService(services.store, services.settings.cache_dir,
                                     png_cache_size=services.settings.image_cache_size)
                services.extra["compare"] = svc
    assert isinstance(svc, CompareService)
    return svc
