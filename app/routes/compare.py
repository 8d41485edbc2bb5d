"""Compare alignment methods on a sample, and benchmark them over the dataset.

``POST /api/samples/{stem}/align`` aligns one sample with several methods (cached);
its PNGs (aligned depth, relative error map) carry an ETag. ``/api/benchmark/{prior}``
runs ``glassrecon eval`` as a background job (one per prior) and serves its result as
JSON and CSV. Any signed-in user may do all of this. The answers' models are the
services' own (:mod:`app.services.compare`, :mod:`app.services.jobs`).
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Header, Path, Query, Request, Response
from pydantic import BaseModel, ConfigDict, Field

from app.auth import CurrentUser
from app.deps import ServicesDep
from app.routes.samples import StemPath
from app.schemas import ErrorOut, Status
from app.services.compare import AlignResult, CompareService, make_requests, query_request
from app.services.images import ImageResult
from app.services.jobs import DEFAULT_STATUSES, BenchmarkJobs, BenchmarkReport, BenchmarkStatus
from glassrecon_core.alignment import Method, OptionValue, SpaceChoice
from glassrecon_core.alignment.request import AlignRequest

__all__ = ["router"]

router = APIRouter(prefix="/api", tags=["compare"])

MethodName = Method  # the core's one declaration (glassrecon_core.alignment.common)
PriorPath = Annotated[str, Path(max_length=64, description="prior name (priors/NAME)")]
MethodPath = Annotated[MethodName, Path(description="alignment method")]
IfNoneMatch = Annotated[str | None, Header(alias="If-None-Match", include_in_schema=False)]
Seed = Annotated[int, Query(ge=0, le=2**31 - 1, description="random seed of local / robust")]
UseMask = Annotated[bool, Query(description="glass mask given to the aligners")]
SpaceName = SpaceChoice
SpaceQuery = Annotated[SpaceName, Query(description="fitting space (auto: the prior's own)")]
MethodOptions = dict[str, Annotated[dict[str, OptionValue], Field(max_length=32)]]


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


class AlignIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    prior: str = Field(max_length=64, description="prior name (priors/NAME)")
    methods: list[MethodName] = Field(default=["global", "local", "robust"], min_length=1,
                                      max_length=8)
    seed: int = Field(default=0, ge=0, le=2**31 - 1)
    use_mask: bool = Field(default=False, description="give the glass mask to the aligners "
                           "(default: blind, as published; planes always uses it for its pane "
                           "planes, this decides its robust fit)")
    space: SpaceName = Field(default="auto", description="fitting space (auto: the prior's own)")
    options: MethodOptions = Field(default_factory=dict, max_length=8,
                                   description="options per method: {\"robust\": {\"iterations\": 32}}")


class BenchmarkIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    methods: list[MethodName] | None = Field(default=None, min_length=1, max_length=8,
                                             description="default: global, local, robust "
                                             "(plus none for a metric prior)")
    seed: int = Field(default=0, ge=0, le=2**31 - 1)
    use_mask: bool = False
    options: MethodOptions = Field(default_factory=dict, max_length=8,
                                   description="options per method, as in the align request")
    statuses: list[Status] | None = Field(default=None, min_length=1, max_length=5,
                                          description="evaluate samples of these workflow "
                                          "statuses only (default: accepted)")


def _png_request(method: MethodPath, request: Request, seed: Seed = 0, use_mask: UseMask = False,
                 space: SpaceQuery = "auto") -> AlignRequest:
    """The alignment request of a PNG URL: the path's method, seed, use_mask, space and
    ``opt.NAME`` query parameters (as the align answer writes them)."""
    return query_request(method, request.query_params.multi_items())


PngRequest = Annotated[AlignRequest, Depends(_png_request)]


def _png(result: ImageResult) -> Response:
    headers = {"ETag": result.etag, "Cache-Control": "private, no-cache", **result.headers}
    if result.body is None:
        return Response(status_code=304, headers=headers)
    return Response(content=result.body, media_type=result.media_type, headers=headers)


@router.post("/samples/{stem}/align", response_model=AlignResult, responses=_ERR)
def align_sample(stem: StemPath, body: AlignIn, compare: CompareDep,
                 _user: CurrentUser) -> AlignResult:
    """Align the sample's prior with each method: scale, shift, AbsRel / delta1 over the
    image and over glass, seconds, cached, and the URLs of the aligned-depth and
    error-map PNGs (one error colour scale for all methods: ``error_range``), the 3D view
    link with the same request, and whether the glass mask was used."""
    requests = make_requests(body.methods, space=body.space, seed=body.seed,
                             use_mask=body.use_mask, options=body.options)
    return compare.align(stem, body.prior, requests)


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
    return _png(compare.depth_png(stem, prior, req, vmin=vmin, vmax=vmax,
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
    return _png(compare.error_png(stem, prior, req, vmax=vmax, outline=outline,
                                  if_none_match=if_none_match))


# ---------------------------------------------------------------------- benchmark


@router.post("/benchmark/{prior}", status_code=202, response_model=BenchmarkStatus,
             responses={409: {"model": ErrorOut}, **_ERR})
def benchmark_start(prior: PriorPath, jobs: JobsDep, user: CurrentUser,
                    body: BenchmarkIn | None = None) -> BenchmarkStatus:
    """Start evaluating the samples with GT and the prior whose status is one of
    ``statuses`` (default: accepted; 422 naming the statuses there are when none is), 409
    while a job of this prior runs. Poll ``GET /api/benchmark/{prior}`` for progress."""
    b = body or BenchmarkIn()
    return jobs.start(prior, methods=list(b.methods) if b.methods else None, seed=b.seed,
                      use_mask=b.use_mask, options=b.options, user=user.name,
                      statuses=tuple(dict.fromkeys(b.statuses)) if b.statuses else DEFAULT_STATUSES)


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
