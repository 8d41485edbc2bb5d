"""The compare page's values under the cursor: ``POST /api/samples/{stem}/values``.

Its request model extends the compare page's align request, built from the method
registry (:func:`app.routes.compare.request_models`), so ``router`` is rebuilt when a method
is registered, as the compare routes are."""

from typing import Annotated, Any

from fastapi import APIRouter, Depends
from pydantic import Field

from app.auth import CurrentUser
from app.deps import ServicesDep
from app.routes.compare import metric_state, request_models
from app.routes.samples import StemPath
from app.schemas import ErrorOut
from app.services.compare import make_requests
from app.services.probe import PixelValues, ProbeService
from glassrecon_core.alignment.registry import per_registry

__all__ = ["build_router", "router"]  # noqa: F822

_ERR: dict[int | str, dict[str, Any]] = {404: {"model": ErrorOut}, 422: {"model": ErrorOut},
                                         409: {"model": ErrorOut, "description": "method none "
                                               "of a relative prior"}}


def _probe(services: ServicesDep) -> ProbeService:
    return services.probe


ProbeDep = Annotated[ProbeService, Depends(_probe)]


def build_router() -> APIRouter:
    """The values route, its request model from the registry as it is now."""
    align_in: Any = request_models().align_in

    class ValuesIn(align_in):  # type: ignore[valid-type,misc]
        """The align request of the compare page, and the pixel to read."""

        u: int = Field(ge=0, le=65535, description="column of the pixel (pixel centres at integers)")
        v: int = Field(ge=0, le=65535, description="row of the pixel")

    router = APIRouter(prefix="/api", tags=["compare"])

    @router.post("/samples/{stem}/values", response_model=PixelValues, responses=_ERR)
    def sample_values(stem: StemPath, body: ValuesIn, probe: ProbeDep,
                      _user: CurrentUser) -> PixelValues:
        """Every compare map's value at pixel (u, v): sensor depth, ground truth and each
        method's aligned depth (meters), its relative error |pred - GT| / GT, the prior (its
        own units) and the glass instance there. Reads the alignments the align call cached."""
        requests = make_requests(body.methods, space=body.space, seed=body.seed,
                                 use_mask=body.use_mask, options=body.options.as_dict())
        return metric_state(lambda: probe.pixel_values(stem, body.prior, requests, body.u, body.v))

    return router


_router = per_registry(build_router)


def __getattr__(name: str) -> Any:
    """``router``: of the registry as it is now."""
    if name == "router":
        return _router()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
