"""Compare alignment methods on one sample: metrics, aligned-depth and error-map PNGs.

:meth:`CompareService.align` aligns a sample's precomputed prior to its sensor depth as
each :class:`~glassrecon_core.alignment.request.AlignRequest` says (one per method, through
:func:`glassrecon_core.evaluation.pipeline.evaluate_method`, the call ``glassrecon eval``, the
benchmark jobs and the 3D view make, so the same request gives the same numbers there)
and scores it against the ground truth (:func:`glassrecon_core.evaluation.metrics.depth_metrics`,
over the image and over glass). Each method's answer states its request and whether the
glass mask was used, and links to the 3D view with the whole request.

Results are cached on disk under ``DATASET/.glassrecon/align-cache/<prior>/<stem>/``: one
``<method>-<key>.npy`` (aligned depth, float32 meters) and ``.json`` (scale, shift,
metrics, diagnostics) per key. The key hashes the sample, prior, the whole request (its
space resolved), the code version (:data:`CODE_VERSION`, from :mod:`app.services.cache`:
the core's version and a hash of every source file of the core package) and the
signature of every input file (sensor depth, intrinsics, mask, GT, prior, prior.json), so
a re-annotated sample, a redrawn mask, a new prior or a changed tolerance is never served
stale. PNGs carry a strong ETag derived from the key (answered 304 before anything is
decoded) and sit in a small in-memory LRU.

The answer is typed (:class:`AlignResult`, the route's response model); its links come
from :mod:`app.urls` (the routes' names).
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field

from app import urls
from app.errors import InvalidInput, NotFound
from app.services.cache import CODE_VERSION, code_version, prune, read_json_entry
from app.services.images import ImageResult, check_range, encode_png, etag_matches, etag_of, range_headers
from app.services.samples import SampleStore, StemLocks, check_stem, file_signature
from glassrecon_core.alignment import Method, OptionValue, default_methods
from glassrecon_core.alignment.request import AlignRequest, AlignRequestError, mask_statement, requests_for
from glassrecon_core.conventions import finite_or_none
from glassrecon_core.errors import DatasetError, GlassReconError
from glassrecon_core.evaluation import colormap, errormap, metrics, provenance
from glassrecon_core.evaluation import table as evaluate
from glassrecon_core.evaluation.pipeline import evaluate_method, resolve_space, sensor_facts
from glassrecon_core.io import dataset

__all__ = [
    "CACHE_SUBDIR",
    "CODE_VERSION",
    "SENSOR_DEFINITION",
    "AlignResult",
    "CompareService",
    "DiagnosticsOut",
    "MethodEntry",
    "MethodFailure",
    "MethodResult",
    "MetricsOut",
    "RangeOut",
    "RequestOut",
    "SensorOut",
    "check_methods",
    "check_prior",
    "code_version",
    "make_requests",
    "query_request",
]

log = logging.getLogger("glassrecon.app")

#: Folder under ``DATASET/.glassrecon`` holding the cached alignments.
CACHE_SUBDIR = "align-cache"
#: Cached entries kept per (prior, sample, method); older ones are deleted.
KEEP_PER_METHOD = 4
#: What the compare answer's ``sensor`` numbers (and ``sensor_absrel``, the easy / hard
#: split) measure: one definition everywhere.
SENSOR_DEFINITION = ("sensor AbsRel: mean |raw - GT| / GT over the pixels where both the sensor "
                     "and the ground truth have a value (missing readings are left out, not "
                     "counted as misses); the published easy / hard criterion, easy <= 0.03")


def _metrics_json(m: metrics.DepthMetrics) -> dict[str, Any]:
    return m.to_json()


# ---------------------------------------------------------------------- answers

class RequestOut(BaseModel):
    """An alignment request (:meth:`~glassrecon_core.alignment.request.AlignRequest.to_dict`)."""

    method: str
    space: str = Field(description="auto, depth or disparity")
    seed: int
    use_mask: bool
    options: dict[str, OptionValue] = Field(description="the method's options by name")

    @classmethod
    def of(cls, request: AlignRequest) -> RequestOut:
        return cls.model_validate(request.to_dict())


class MetricsOut(BaseModel):
    """AbsRel and delta1 over ``n`` pixels (null when n is 0)."""

    absrel: float | None
    delta1: float | None
    n: int

    @classmethod
    def of(cls, m: metrics.DepthMetrics) -> MetricsOut:
        return cls.model_validate(m.to_json())


class DiagnosticsOut(BaseModel):
    """How an alignment was obtained (:class:`~glassrecon_core.alignment.AlignDiagnostics`;
    NaN is null; fields the core adds later pass through)."""

    model_config = ConfigDict(extra="allow")

    n_valid: int
    n_candidates: int
    chosen_candidate: int
    chosen_patch: int
    inlier_fraction: float | None
    inlier_threshold: float | None
    fallback: str | None
    score: float | None
    seconds: float | None
    mask_used: bool


class _MethodBase(BaseModel):
    method: str
    request: RequestOut = Field(description="the request as given (space not resolved)")
    use_mask: bool = Field(description="the request's use_mask")
    mask_statement: str = Field(description="whether the glass mask was used, in words")


class MethodResult(_MethodBase):
    """One method's alignment: the fit, its metrics over the image and over glass (null
    without GT), the alignment's seconds (when it was computed), whether it came from the
    cache, and ``urls``: ``depth`` (aligned-depth PNG), ``error`` (error-map PNG, with GT
    only) and ``viewer`` (the 3D view with the same request)."""

    mask_used: bool = Field(description="whether the glass mask took part in the fit")
    scale: float | None
    shift: float | None
    image: MetricsOut
    glass: MetricsOut
    seconds: float | None
    cached: bool
    diagnostics: DiagnosticsOut
    urls: dict[str, str]
    independent: bool = Field(default=True, description="false: its glass depth and the GT are "
                              "planes fitted to the same sensor depth (planes vs clicked GT): "
                              "agreement, not accuracy; marked ‡ and never best")


class MethodFailure(_MethodBase):
    """A method that cannot align this sample: why (``error``), and ``urls.viewer``."""

    error: str
    urls: dict[str, str]


class SensorOut(BaseModel):
    """The raw sensor depth's metrics against the GT (null without GT), over the pixels
    where both have a value (``definition``: :data:`SENSOR_DEFINITION`)."""

    image: MetricsOut
    glass: MetricsOut
    definition: str = Field(description="what these numbers measure, for a tooltip")
    coverage: float | None = Field(default=None, description="share of the GT pixels where the "
                                   "sensor has a reading (its numbers are over that share only)")
    glass_coverage: float | None = Field(default=None, description="the same on the glass")


class RangeOut(BaseModel):
    min: float
    max: float
    unit: str = Field(description="m, or relative")


class AlignResult(BaseModel):
    """``POST /api/samples/{stem}/align``: see :meth:`CompareService.align`."""

    stem: str
    prior: str
    space: str = Field(description="the prior's space: depth or disparity")
    metric: bool
    seed: int | None = Field(description="the requests' seed (null when they differ)")
    use_mask: bool | None = Field(description="the requests' use_mask (null when they differ)")
    code_version: str
    width: int
    height: int
    has_gt: bool
    split: str | None = Field(description="easy or hard (null without GT)")
    split_pixels: int = Field(default=0, description="pixels the split was decided on (a sensor "
                              "reading and GT)")
    sensor_absrel: float | None
    sensor: SensorOut
    gt_source: str = Field(default="unknown", description="where the GT comes from: clicks, "
                           "exact, dataset or unknown (evaluation/provenance.py)")
    agreement_note: str | None = Field(default=None, description="the note of the methods "
                                       "marked ‡ (independent false), when there are any")
    glass_pixels: int
    depth_range: RangeOut = Field(description="colour range of the depth PNGs, meters")
    error_range: RangeOut = Field(description="colour range of the error maps (shared)")
    methods: list[MethodResult | MethodFailure]
    urls: dict[str, str] = Field(description="rgb, mask, raw, gt (with GT), prior PNGs")


@dataclass(frozen=True)
class MethodEntry:
    """One cached alignment: ``meta`` (the JSON on disk) and the aligned depth
    (H, W) float32 meters, 0 = invalid. cached: it came from the disk cache."""

    meta: dict[str, Any]
    depth_m: npt.NDArray[np.float32]
    cached: bool


@dataclass
class _Inputs:
    """One sample and prior as a request found them, checked once (:meth:`CompareService._inputs`):
    the parsed names, the sample's paths, the prior's space, the files' signature (the cache
    key), and the decoded sample, GT and prior, each read on first use and then shared by
    every method of the request (:meth:`sample`, :meth:`prior_values`)."""

    stem: dataset.Stem
    prior: dataset.PriorName
    space: str
    metric: bool
    signature: tuple[Any, ...]
    paths: dataset.SamplePaths
    store: SampleStore
    _sample: dataset.Sample | None = None
    _prior: npt.NDArray[np.float32] | None = None

    def sample(self) -> dataset.Sample:
        """The decoded sample with its GT (``gt_depth_m``; None without), read once."""
        if self._sample is None:
            self._sample = self.store.load(self.stem).sample
        return self._sample

    def prior_values(self) -> npt.NDArray[np.float32]:
        """The prior's values for the sample, (H, W) float32, read once."""
        if self._prior is None:
            self._prior = dataset.read_prior(self.store.root, self.prior, self.stem,
                                             shape=self.sample().shape)
        return self._prior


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

    def _inputs(self, stem: str, prior: str) -> _Inputs:
        """The request's sample and prior, checked once: a
        :class:`~glassrecon_core.io.dataset.Stem` (a route's is taken as it is; other text:
        422) and a prior of this dataset (NotFound), with values for the sample."""
        parsed = check_stem(stem)  # a Stem as is; other text checked (422)
        paths = self.store.paths(parsed)
        if file_signature(paths.rgb)[2] < 0:
            raise NotFound(f"no sample named {stem!r}")
        name = check_prior(self.root, prior)
        pdir = self.root / dataset.PRIORS_DIR / name
        values = pdir / f"{parsed}.npy"
        if not values.is_file():
            raise NotFound(f"prior {name!r} has no values for sample {stem!r}")
        space, is_metric = resolve_space(self.root, name, "auto")
        files = (paths.sensor_depth, paths.intrinsics, paths.mask, paths.gt, values,
                 pdir / "prior.json")
        sig = (tuple(file_signature(f) for f in files), self.store.depth_scale,
               self.store.default_depth_scale)
        return _Inputs(parsed, name, space, is_metric, sig, paths, self.store)

    def _key(self, inp: _Inputs, request: AlignRequest) -> str:
        blob = json.dumps([inp.stem, inp.prior, request.with_space(inp.space).to_dict(),  # type: ignore[arg-type]
                           CODE_VERSION, repr(inp.signature)], sort_keys=True)
        return hashlib.sha1(blob.encode()).hexdigest()[:20]

    def _entry_dir(self, inp: _Inputs) -> Path:
        return self.cache_root / CACHE_SUBDIR / inp.prior / inp.stem

    # ------------------------------------------------------------------ alignment

    def entry(self, stem: str, prior: str, request: AlignRequest, *,
              inputs: _Inputs | None = None) -> MethodEntry:
        """The alignment of ``stem``'s prior ``prior`` as ``request`` says: from the disk
        cache, else computed (and cached). Raises NotFound, InvalidInput, or
        AlignmentError (422) when the method cannot align this sample."""
        inp = inputs if inputs is not None else self._inputs(stem, prior)
        method = request.method
        check_methods([method], metric=inp.metric)
        key = self._key(inp, request)
        d = self._entry_dir(inp)
        meta_p, npy_p = d / f"{method}-{key}.json", d / f"{method}-{key}.npy"
        with self._locks.hold(key):
            hit = self._read_entry(meta_p, npy_p)
            if hit is not None:
                self.hits += 1
                return hit
            meta, depth = self._compute(inp, request, key)
            try:
                dataset.write_npy(npy_p, depth)
                dataset.write_json(meta_p, meta)  # last: its presence means complete
                self._prune(d, method)
            except OSError as exc:  # a read-only dataset still works, uncached
                log.warning("cannot write the alignment cache %s: %s", d, exc)
            self.computed += 1
            return MethodEntry(meta=meta, depth_m=depth, cached=False)

    def _read_entry(self, meta_p: Path, npy_p: Path) -> MethodEntry | None:
        meta = read_json_entry(meta_p, CODE_VERSION, what="alignment cache")
        if meta is None:
            return None
        try:
            depth = np.load(npy_p, allow_pickle=False)
        except (OSError, ValueError) as exc:
            log.warning("ignoring a broken alignment cache entry %s: %s", npy_p, exc)
            return None
        return MethodEntry(meta=meta, depth_m=depth.astype(np.float32, copy=False), cached=True)

    def _prune(self, d: Path, method: str) -> None:
        prune(d, f"{method}-*.json", KEEP_PER_METHOD, companions=(".npy",))

    def _compute(self, inp: _Inputs, request: AlignRequest, key: str
                 ) -> tuple[dict[str, Any], npt.NDArray[np.float32]]:
        sample = inp.sample()  # read once per request, whatever the number of methods
        prior = inp.prior_values()
        gt = sample.gt_depth_m
        # the same call as `glassrecon eval` and the 3D view make for this request
        a, scored = evaluate_method(prior, sample.depth_m, gt, sample.mask, request,
                                    space=inp.space,  # type: ignore[arg-type]
                                    stem=inp.stem,
                                    intrinsics=sample.intrinsics)  # planes: the pane planes
        m_all, m_glass = scored.all_m, scored.glass
        meta = {
            "key": key, "code_version": CODE_VERSION, "stem": inp.stem, "prior": inp.prior,
            "method": request.method, "space": a.space, "seed": request.seed,
            "use_mask": request.use_mask, "mask_used": a.diagnostics.mask_used,
            "request": request.with_space(a.space).to_dict(),
            "scale": finite_or_none(a.scale), "shift": finite_or_none(a.shift),
            "seconds": finite_or_none(a.diagnostics.seconds),
            "image": _metrics_json(m_all), "glass": _metrics_json(m_glass),
            "has_gt": gt is not None,
            "diagnostics": a.diagnostics.to_json(),
            "created_at": time.time(),
        }
        return meta, a.depth

    def align(self, stem: str, prior: str, requests: Sequence[AlignRequest]) -> AlignResult:
        """Every request (one per method) on one sample (the body of
        ``POST /api/samples/{stem}/align``).

        Per method: its request and whether the glass mask was used (``use_mask``,
        ``mask_used``, ``mask_statement``), scale, shift, AbsRel / delta1 over the image and
        over glass (null without GT), seconds (the alignment's wall time when it was
        computed), whether it came from the cache, diagnostics, and the URLs of the
        aligned-depth PNG, the error-map PNG (one colour scale shared by all methods:
        ``error_range``) and the 3D view with the same request. A method that cannot
        align this sample has ``error`` instead of numbers."""
        inp = self._inputs(stem, prior)
        check_methods([r.method for r in requests], metric=inp.metric)
        by_method: dict[str, AlignRequest] = {}
        for r in requests:
            if r.method in by_method:
                raise InvalidInput("methods", f"method {r.method!r} is requested twice")
            by_method[r.method] = r
        sample = inp.sample()
        gt = sample.gt_depth_m
        source = provenance.gt_source(self.root, inp.stem) if gt is not None else "unknown"
        entries: dict[str, MethodEntry | str] = {}
        for m, req in by_method.items():
            try:
                entries[m] = self.entry(stem, prior, req, inputs=inp)
            except GlassReconError as exc:
                entries[m] = str(exc)
        lo, hi = colormap.value_range(sample.depth_m)
        errors = []
        if gt is not None:
            errors = [errormap.relative_error(e.depth_m, gt) for e in entries.values()
                      if isinstance(e, MethodEntry)]
        emax = errormap.shared_error_max(errors)
        rng = [("min", f"{lo:.6g}"), ("max", f"{hi:.6g}")]
        out_methods: list[MethodResult | MethodFailure] = []
        for name, e in entries.items():
            req = by_method[name]
            viewer = urls.viewer_link(stem, prior, req)
            if isinstance(e, str):
                out_methods.append(MethodFailure(
                    method=name, error=e, request=RequestOut.of(req), use_mask=req.use_mask,
                    mask_statement=mask_statement(req.use_mask, method=name),
                    urls={"viewer": viewer}))
                continue
            meta = e.meta
            used = bool(meta["diagnostics"].get("mask_used", False))
            q = [(k, v) for k, v in req.to_query() if k != "method"]
            links = {"depth": urls.aligned_png(stem, prior, name, "depth", query=[*q, *rng])}
            if gt is not None:
                links["error"] = urls.aligned_png(stem, prior, name, "error",
                                                  query=[*q, ("max", f"{emax:g}")])
            links["viewer"] = viewer
            out_methods.append(MethodResult(
                method=name, request=RequestOut.of(req), use_mask=req.use_mask, mask_used=used,
                mask_statement=mask_statement(req.use_mask, used, method=name),
                scale=meta["scale"], shift=meta["shift"], image=meta["image"],
                glass=meta["glass"], seconds=meta["seconds"], cached=e.cached,
                diagnostics=meta["diagnostics"], urls=links,
                independent=not provenance.shares_sensor_planes(name, source),
            ))
        sensor_all = sensor_glass = metrics.DepthMetrics(float("nan"), float("nan"), 0)
        split = None
        sensor_absrel = None
        facts: dict[str, Any] = {"sensor_pixels": 0, "sensor_coverage": None,
                                 "sensor_glass_coverage": None}
        if gt is not None:
            facts = sensor_facts(sample.depth_m, gt, sample.mask)
            # one definition of the sensor's numbers, the published easy/hard criterion
            # (metrics.sensor_absrel): over pixels where the sensor AND the GT have a value
            read = np.isfinite(sample.depth_m) & (sample.depth_m > 0)
            sensor_all = metrics.depth_metrics(sample.depth_m, gt, region=read)
            sensor_glass = metrics.depth_metrics(sample.depth_m, gt, region=read & (sample.mask > 0))
            split = metrics.split_of(sample.depth_m, gt)
            sensor_absrel = finite_or_none(sensor_all.absrel)
        seeds = {r.seed for r in by_method.values()}
        masks = {r.use_mask for r in by_method.values()}
        inputs = {"rgb": urls.sample_link("rgb", stem),
                  "mask": urls.sample_link("mask", stem, query=[("style", "overlay")]),
                  "raw": urls.depth_png(stem, "raw", query=rng)}
        if gt is not None:
            inputs["gt"] = urls.depth_png(stem, "gt", query=rng)
        inputs["prior"] = urls.depth_png(stem, f"prior-{prior}")
        return AlignResult(
            stem=stem, prior=prior, space=inp.space, metric=inp.metric,
            seed=seeds.pop() if len(seeds) == 1 else None,
            use_mask=masks.pop() if len(masks) == 1 else None,
            code_version=CODE_VERSION, width=sample.shape[1], height=sample.shape[0],
            has_gt=gt is not None, split=split, sensor_absrel=sensor_absrel,
            split_pixels=facts["sensor_pixels"],
            sensor=SensorOut(image=MetricsOut.of(sensor_all), glass=MetricsOut.of(sensor_glass),
                             definition=SENSOR_DEFINITION,
                             coverage=finite_or_none(facts["sensor_coverage"]),
                             glass_coverage=finite_or_none(facts["sensor_glass_coverage"])),
            gt_source=source,
            agreement_note=(provenance.AGREEMENT_NOTE if any(
                isinstance(m, MethodResult) and not m.independent for m in out_methods) else None),
            glass_pixels=int((sample.mask > 0).sum()),
            depth_range=RangeOut(min=lo, max=hi, unit="m"),
            error_range=RangeOut(min=0.0, max=emax, unit="relative"),
            methods=out_methods, urls=inputs,
        )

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

    def depth_png(self, stem: str, prior: str, request: AlignRequest, *,
                  vmin: float | None = None, vmax: float | None = None,
                  if_none_match: str | None = None) -> ImageResult:
        """The aligned depth of ``request``, TURBO over [vmin, vmax] meters (default: the
        sensor depth's 1st-99th percentile, as the raw depth image), invalid black."""
        check_range(vmin, vmax)
        inp = self._inputs(stem, prior)
        check_methods([request.method], metric=inp.metric)
        key = self._key(inp, request)
        etag = etag_of("aligned-depth", key, vmin, vmax)

        def make() -> tuple[bytes, dict[str, str]]:
            e = self.entry(stem, prior, request, inputs=inp)
            lo, hi = (vmin, vmax) if vmin is not None and vmax is not None else (
                colormap.value_range(inp.sample().depth_m))
            img = colormap.colorize_depth(e.depth_m, vmin_m=lo, vmax_m=hi)
            return encode_png(img), range_headers(lo, hi, "m")

        return self._serve(etag, if_none_match, make)

    def error_png(self, stem: str, prior: str, request: AlignRequest, *,
                  vmax: float | None = None, outline: bool = True,
                  if_none_match: str | None = None) -> ImageResult:
        """The relative error map |pred - GT| / GT of ``request``, TURBO from 0 to ``vmax``
        (default :data:`~glassrecon_core.evaluation.errormap.DEFAULT_ERROR_MAX`), no GT black, glass
        outlined in white (``outline``). NotFound when the sample has no ground truth."""
        top = errormap.DEFAULT_ERROR_MAX if vmax is None else float(vmax)
        if not (math.isfinite(top) and top > 0):
            raise InvalidInput("max", "must be a positive number")
        inp = self._inputs(stem, prior)
        check_methods([request.method], metric=inp.metric)
        if not inp.paths.gt.is_file():
            raise NotFound(f"sample {stem!r} has no ground truth: no error map")
        key = self._key(inp, request)
        etag = etag_of("error-map", key, top, outline)

        def make() -> tuple[bytes, dict[str, str]]:
            e = self.entry(stem, prior, request, inputs=inp)
            sample = inp.sample()
            gt = sample.gt_depth_m
            if gt is None:  # removed meanwhile
                raise NotFound(f"sample {stem!r} has no ground truth: no error map")
            err = errormap.relative_error(e.depth_m, gt)
            img = errormap.error_image(err, vmax=top, instances=sample.mask if outline else None)
            return encode_png(img), range_headers(0.0, top, "relative")

        return self._serve(etag, if_none_match, make)


def check_prior(root: Path, name: str) -> dataset.PriorName:
    """``name`` as a :class:`~glassrecon_core.io.dataset.PriorName` if it is a prior of dataset
    ``root`` (``priors/NAME/prior.json``), else NotFound."""
    try:
        parsed = dataset.PriorName(name)
    except DatasetError:
        raise NotFound(f"no prior named {name!r}") from None
    names = dataset.list_priors(root)
    if name not in names:
        avail = ", ".join(names) if names else "none"
        raise NotFound(f"no prior named {name!r} in this dataset (available: {avail})")
    return parsed


def check_methods(methods: Sequence[str] | None, *, metric: bool) -> list[Method]:
    """Methods validated by :func:`glassrecon_core.evaluation.table.parse_methods` (duplicates
    removed; ``none`` only for a metric prior), else InvalidInput naming ``methods``.
    None: the registry's default methods (global, local, robust; plus none for a metric prior)."""
    if methods is None:
        methods = list(default_methods(metric=metric))
    if not methods:
        raise InvalidInput("methods", "give at least one method")
    try:
        return list(evaluate.parse_methods(list(methods), metric=metric))
    except GlassReconError as exc:
        raise InvalidInput("methods", str(exc)) from None


def _invalid(exc: AlignRequestError) -> InvalidInput:
    return InvalidInput(exc.field, exc.message)


def make_requests(methods: Sequence[str], *, space: str = "auto", seed: int = 0,
                  use_mask: bool = False,
                  options: Mapping[str, Mapping[str, Any]] | None = None) -> tuple[AlignRequest, ...]:
    """One :class:`~glassrecon_core.alignment.request.AlignRequest` per method (shared space, seed,
    use_mask; options per method), else InvalidInput naming the field."""
    try:
        return requests_for(list(methods), space=space, seed=seed, use_mask=use_mask,
                            options=options)
    except AlignRequestError as exc:
        raise _invalid(exc) from None


def query_request(method: str, query: Iterable[tuple[str, str]]) -> AlignRequest:
    """The request of a URL query (``seed``, ``use_mask``, ``space``, ``opt.NAME``; other
    parameters ignored) for ``method``, else InvalidInput naming the field."""
    try:
        return AlignRequest.from_query(list(query), method=method)
    except AlignRequestError as exc:
        raise _invalid(exc) from None
