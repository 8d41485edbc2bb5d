"""Compare alignment methods on a sample, and benchmark them over the dataset.

``POST /api/samples/{stem}/align`` aligns one sample with several methods (cached);
its PNGs (aligned depth, relative error map) carry an ETag. ``/api/benchmark/{prior}``
runs ``glassrecon eval`` as a background job (one per prior) and serves its result as
JSON and CSV. Any signed-in user may do all of this. The answers' models are the
services' own (:mod:`app.services.compare`, :mod:`app.services.jobs`).

The request models name the registered methods (:mod:`glassrecon_core.alignment.registry`):
they and the router are built from the registry as it is when the app is created
(:func:`request_models`, :func:`build_router`; ``router`` is the router of the registry as
it is now, rebuilt when a method is registered), so a method registered before
``create_app`` is in the schema, the validation and the PNG paths.
"""

from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Any, Literal, TypeVar

from fastapi import APIRouter, Depends, Header, Path, Query, Request, Response
from pydantic import BaseModel, ConfigDict, Field, create_model

from app.auth import CurrentUser
from app.deps import ServicesDep
from app.errors import Conflict, InvalidInput, NotFound
from app.routes.samples import StemPath
from app.schemas import ErrorOut, Status
from app.services.compare import AlignResult, CompareService, make_requests, query_request
from app.services.images import ImageResult
from app.services.jobs import DEFAULT_STATUSES, BenchmarkJobs, BenchmarkReport, BenchmarkStatus
from glassrecon_core.alignment import SpaceChoice, default_methods, method_names, methods
from glassrecon_core.alignment.registry import per_registry
from glassrecon_core.alignment.request import (
    AlignRequest,
    option_schema,
    work_bound_text,
)

__all__ = ["RequestModels", "build_router", "metric_state", "request_models", "router"]  # noqa: F822

T = TypeVar("T")

PriorPath = Annotated[str, Path(max_length=64, description="prior name (priors/NAME)")]
IfNoneMatch = Annotated[str | None, Header(alias="If-None-Match", include_in_schema=False)]
Seed = Annotated[int, Query(ge=0, le=2**31 - 1, description="random seed of local / robust")]
UseMask = Annotated[bool, Query(description="glass mask given to the aligners")]
SpaceName = SpaceChoice
SpaceQuery = Annotated[SpaceName, Query(description="fitting space (auto: the prior's own)")]


def _option_model(method: str) -> type[BaseModel]:
    """The options of ``method`` as a strict model: the core's names, types and ranges
    (:func:`~glassrecon_core.alignment.request.option_schema`; integer maxima are the
    largest each may take alone, the work bound covers them together)."""
    fields: dict[str, Any] = {}
    for name, f in option_schema(method).items():
        kind = {"integer": int, "number": float, "boolean": bool}.get(f["type"])
        desc = (f"{f['description']}; " if f.get("description") else "") + f"default {f['default']!r}"
        if kind is None:
            typ: Any = Literal[tuple(f["enum"])]  # type: ignore[valid-type]
            field = Field(default=None, description=desc)
        elif kind is int:
            typ = int
            field = Field(default=None, ge=f["minimum"], le=f["maximum"], description=desc)
        elif kind is float:
            typ = float
            lim = {"gt" if f["exclusiveMinimum"] else "ge": f["minimum"]}
            if f["maximum"] is not None:
                lim["le"] = f["maximum"]
            field = Field(default=None, allow_inf_nan=False, description=desc, **lim)
        else:
            typ = bool
            field = Field(default=None, description=desc)
        fields[name] = (typ | None, field)
    return create_model(f"{method.capitalize()}OptionsIn",  # type: ignore[call-overload,no-any-return]
                        __config__=ConfigDict(extra="forbid"), **fields)


_WORK = f"{work_bound_text()} (GET /api/meta: limits.max_align_work)"


def _options_follow_methods(default: tuple[str, ...], with_options: tuple[str, ...]) -> dict[str, Any]:
    """JSON Schema: options of a method not in ``methods`` (``default`` when methods is
    absent or null) must be null or absent (the server refuses them, naming them)."""
    rules = []
    for m in with_options:
        lacks: dict[str, Any] = {"required": ["methods"], "properties": {"methods": {
            "type": "array", "not": {"contains": {"const": m}}}}}
        cond: dict[str, Any] = lacks if m in default else {"anyOf": [
            lacks, {"not": {"required": ["methods"]}},
            {"properties": {"methods": {"type": "null"}}}]}
        rules.append({"if": cond, "then": {"properties": {"options": {
            "properties": {m: {"type": "null"}}}}}})
    return {"allOf": rules}


class _MethodOptionsBase(BaseModel):
    model_config = ConfigDict(extra="forbid")

    def as_dict(self) -> dict[str, dict[str, Any]]:
        """``{method: {name: value}}`` of the options given (null: the default)."""
        out: dict[str, dict[str, Any]] = {}
        for method in type(self).model_fields:
            opts = getattr(self, method)
            if opts is not None:
                out[method] = {k: v for k, v in opts.model_dump().items() if v is not None}
        return out


@dataclass(frozen=True)
class RequestModels:
    """The request models of one state of the method registry: ``method_name`` (a Literal
    of the registered names), ``method_options`` (options per method: one strict model per
    method that takes options, ``LocalOptionsIn`` ...), ``align_in`` (``AlignIn``) and
    ``benchmark_in`` (``BenchmarkIn``)."""

    method_name: Any
    method_options: type[BaseModel]
    align_in: type[BaseModel]
    benchmark_in: type[BaseModel]


@per_registry
def request_models() -> RequestModels:
    """The request models of the registry as it is now."""
    names = method_names()
    with_options = tuple(s.name for s in methods() if s.option_names())
    default = default_methods()
    method_name: Any = Literal[names]  # type: ignore[valid-type]

    method_options = create_model(  # type: ignore[call-overload]
        "MethodOptions", __base__=_MethodOptionsBase,
        __doc__=f"Options per method (only the methods that take options: {', '.join(with_options)}).",
        **{m: (_option_model(m) | None, None) for m in with_options})

    class AlignIn(BaseModel):
        model_config = ConfigDict(extra="forbid",
                                  json_schema_extra=_options_follow_methods(default, with_options))

        prior: str = Field(max_length=64, description="prior name (priors/NAME)")
        methods: list[method_name] = Field(  # type: ignore[valid-type]
            default=list(default), min_length=1, max_length=8,
            json_schema_extra={"uniqueItems": True}, description="each method once")
        seed: int = Field(default=0, ge=0, le=2**31 - 1)
        use_mask: bool = Field(default=False, description="give the glass mask to the aligners "
                               "(default: blind, as published; planes always uses it for its pane "
                               "planes, this decides its robust fit)")
        space: SpaceName = Field(default="auto", description="fitting space (auto: the prior's own)")
        options: method_options = Field(  # type: ignore[valid-type]
            default_factory=method_options,
            description="options per method: {\"robust\": {\"iterations\": 32}}; " + _WORK)

    class BenchmarkIn(BaseModel):
        model_config = ConfigDict(extra="forbid",
                                  json_schema_extra=_options_follow_methods(default, with_options))

        methods: list[method_name] | None = Field(  # type: ignore[valid-type]
            default=None, min_length=1, max_length=8,
            description=f"default: {', '.join(default)} (plus none for a metric prior); a "
                        "method given twice counts once")
        seed: int = Field(default=0, ge=0, le=2**31 - 1)
        use_mask: bool = False
        options: method_options = Field(  # type: ignore[valid-type]
            default_factory=method_options,
            description="options per method, as in the align request; " + _WORK + "; per sample")
        statuses: list[Status] | None = Field(default=None, min_length=1, max_length=5,
                                              description="evaluate samples of these workflow "
                                              "statuses only (default: accepted)")

    return RequestModels(method_name, method_options, AlignIn, BenchmarkIn)


def _compare(services: ServicesDep) -> CompareService:
    return services.compare


def _jobs(services: ServicesDep) -> BenchmarkJobs:
    return services.jobs


CompareDep = Annotated[CompareService, Depends(_compare)]
JobsDep = Annotated[BenchmarkJobs, Depends(_jobs)]

_ERR: dict[int | str, dict[str, Any]] = {404: {"model": ErrorOut}, 422: {"model": ErrorOut}}
_PNG: dict[int | str, dict[str, Any]] = {
    200: {"content": {"image/png": {}}, "description": "PNG image"},
    304: {"description": "not modified (ETag matched)"}, **_ERR}




def _no_such_view(method: str) -> NotFound:
    return NotFound(f"this prior is relative: it has no {method!r} view ('none' shows a "
                    f"metric prior as is; its prior.json would say \"metric\": true)")


def _png_of(method: str, make: Callable[[], ImageResult]) -> Response:
    """The PNG ``make`` gives; a method this prior has no view of (``none`` of a relative
    prior) is a 404, as a path that names no resource is (the body of an align request
    that asks for it is a 422 naming ``methods``)."""
    try:
        return _png(make())
    except InvalidInput as exc:
        if exc.extra.get("field") == "methods":
            raise _no_such_view(method) from None
        raise


def metric_state(make: Callable[[], T]) -> T:
    """``make()``; asking ``none`` of a relative prior (a valid request that this prior's
    state refuses: its prior.json does not say metric) is a 409, not a 422."""
    try:
        return make()
    except InvalidInput as exc:
        if exc.extra.get("field") == "methods" and "metric" in exc.detail:
            raise Conflict(exc.detail, field="methods") from None
        raise


def _png(result: ImageResult) -> Response:
    headers = {"ETag": result.etag, "Cache-Control": "private, no-cache", **result.headers}
    if result.body is None:
        return Response(status_code=304, headers=headers)
    return Response(content=result.body, media_type=result.media_type, headers=headers)


def build_router(models: RequestModels | None = None) -> APIRouter:
    """The compare and benchmark routes with ``models`` (default: the registry's now)."""
    m = models or request_models()
    AlignIn: Any = m.align_in
    BenchmarkIn: Any = m.benchmark_in
    MethodPath: Any = Annotated[m.method_name, Path(description="alignment method")]  # type: ignore[name-defined]
    router = APIRouter(prefix="/api", tags=["compare"])

    def _png_request(method: MethodPath, request: Request, seed: Seed = 0,  # type: ignore[valid-type]
                     use_mask: UseMask = False, space: SpaceQuery = "auto") -> AlignRequest:
        """The alignment request of a PNG URL: the path's method, seed, use_mask, space and
        ``opt.NAME`` query parameters (as the align answer writes them)."""
        return query_request(method, request.query_params.multi_items())

    PngRequest = Annotated[AlignRequest, Depends(_png_request)]

    @router.post("/samples/{stem}/align", response_model=AlignResult,
                 responses={409: {"model": ErrorOut, "description": "method none of a relative "
                                  "prior"}, **_ERR})
    def align_sample(stem: StemPath, body: AlignIn, compare: CompareDep,  # type: ignore[valid-type]
                     _user: CurrentUser) -> AlignResult:
        """Align the sample's prior with each method: scale, shift, AbsRel / delta1 over the
        image and over glass, seconds, cached, and the URLs of the aligned-depth and
        error-map PNGs (one error colour scale for all methods: ``error_range``), the 3D view
        link with the same request, and whether the glass mask was used."""
        requests = make_requests(body.methods, space=body.space, seed=body.seed,
                                 use_mask=body.use_mask, options=body.options.as_dict())
        return metric_state(lambda: compare.align(stem, body.prior, requests))


    @router.get("/samples/{stem}/align/{prior}/{method}/depth.png", responses=_PNG,
                response_class=Response)
    def aligned_depth_png(
        stem: StemPath, prior: PriorPath, req: PngRequest, compare: CompareDep,
        _user: CurrentUser,
        vmin: Annotated[float | None, Query(alias="min", allow_inf_nan=False)] = None,
        vmax: Annotated[float | None, Query(alias="max", allow_inf_nan=False)] = None,
        if_none_match: IfNoneMatch = None,
    ) -> Response:
        """The aligned depth (TURBO, meters; near blue, far red, invalid black); range in
        ``X-Value-Min``/``X-Value-Max``/``X-Value-Unit``."""
        return _png_of(req.method, lambda: compare.depth_png(stem, prior, req, vmin=vmin, vmax=vmax,
                                                             if_none_match=if_none_match))


    @router.get("/samples/{stem}/align/{prior}/{method}/error.png", responses=_PNG,
                response_class=Response)
    def error_map_png(
        stem: StemPath, prior: PriorPath, req: PngRequest, compare: CompareDep,
        _user: CurrentUser,
        vmax: Annotated[float | None, Query(alias="max", gt=0, le=100, allow_inf_nan=False)] = None,
        outline: bool = True,
        if_none_match: IfNoneMatch = None,
    ) -> Response:
        """Relative error |pred - GT| / GT (TURBO from 0 to ``max``, default 0.2; no GT
        black; glass outlined in white)."""
        return _png_of(req.method, lambda: compare.error_png(stem, prior, req, vmax=vmax,
                                                             outline=outline, if_none_match=if_none_match))


    # ---------------------------------------------------------------------- benchmark


    @router.post("/benchmark/{prior}", status_code=202, response_model=BenchmarkStatus,
                 responses={409: {"model": ErrorOut}, **_ERR})
    def benchmark_start(prior: PriorPath, jobs: JobsDep, user: CurrentUser,
                        body: BenchmarkIn | None = None) -> BenchmarkStatus:  # type: ignore[valid-type]
        """Start evaluating the samples with GT and the prior whose status is one of
        ``statuses`` (default: accepted; 409 naming the statuses there are when none is), 409
        while a job of this prior runs. Poll ``GET /api/benchmark/{prior}`` for progress."""
        b = body or BenchmarkIn()
        return metric_state(lambda: jobs.start(
            prior, methods=list(b.methods) if b.methods else None, seed=b.seed,
            use_mask=b.use_mask, options=b.options.as_dict(), user=user.name,
            statuses=tuple(dict.fromkeys(b.statuses)) if b.statuses else DEFAULT_STATUSES))


    @router.get("/benchmark/{prior}", response_model=BenchmarkStatus, responses=_ERR)
    def benchmark_status(prior: PriorPath, jobs: JobsDep, _user: CurrentUser) -> BenchmarkStatus:
        """The current or last job (status, total, done, skipped, eta_s) and last result."""
        return jobs.status(prior)


    @router.post("/benchmark/{prior}/cancel", response_model=BenchmarkStatus,
                 responses={409: {"model": ErrorOut}, **_ERR})
    def benchmark_cancel(prior: PriorPath, jobs: JobsDep, _user: CurrentUser) -> BenchmarkStatus:
        """Stop the running job (samples in flight finish first)."""
        return jobs.cancel(prior)


    @router.get("/benchmark/{prior}/result.json", response_model=BenchmarkReport, responses=_ERR)
    def benchmark_result(prior: PriorPath, jobs: JobsDep, _user: CurrentUser, response: Response,
                         download: bool = False) -> BenchmarkReport:
        """The last completed result: Table I (``methods[M][all|easy|hard|glass]``), counts,
        per-sample ``samples`` and ``rows``, skipped samples. ``download=1``: as a file."""
        report = jobs.result(prior)
        if download:
            response.headers["Content-Disposition"] = f'attachment; filename="benchmark-{prior}.json"'
        return report


    @router.get("/benchmark/{prior}/result.csv", response_class=Response, responses={
        200: {"content": {"text/csv": {}}, "description": "CSV, one row per sample and method"},
        **_ERR})
    def benchmark_csv(prior: PriorPath, jobs: JobsDep, _user: CurrentUser) -> Response:
        """The last completed result, one row per sample and method (as ``eval --csv``)."""
        return Response(content=jobs.result_csv(prior), media_type="text/csv; charset=utf-8",
                        headers={"Content-Disposition": f'attachment; filename="benchmark-{prior}.csv"'})

    return router


_router = per_registry(build_router)


def __getattr__(name: str) -> Any:
    """``router``, ``AlignIn``, ``BenchmarkIn``, ``MethodOptions``: of the registry as it
    is now (a method registered later is in them)."""
    if name == "router":
        return _router()
    models = request_models()
    found = {"AlignIn": models.align_in, "BenchmarkIn": models.benchmark_in,
             "MethodOptions": models.method_options}.get(name)
    if found is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return found
