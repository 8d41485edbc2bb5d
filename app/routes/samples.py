"""Samples: the paged list, one sample's details, its reviews and history."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Path, Query

from app.auth import CurrentUser
from app.deps import ServicesDep
from app.schemas import AuditPage, ErrorOut, ReviewOut, SampleDetail, SampleList, Status
from app.services import catalog, reviews
from glassrecon_core.io.dataset import Stem

__all__ = ["STEM_PATTERN", "StemPath", "router", "sample_stem"]

router = APIRouter(prefix="/api/samples", tags=["samples"])

#: A sample name as ``glassrecon_core.io.dataset.validate_stem`` accepts it (a letter or digit,
#: then letters, digits, ``._-``, never ``..``), written without look-arounds so that
#: pydantic, JSON Schema and schemathesis read it alike.
STEM_PATTERN = r"^[A-Za-z0-9](?:\.?[A-Za-z0-9_-])*\.?$"


def sample_stem(stem: Annotated[str, Path(min_length=1, max_length=200, pattern=STEM_PATTERN,
                                          description="sample name (file stem)",
                                          examples=["synth_0000"])]) -> Stem:
    """The path's sample name, parsed once into a :class:`~glassrecon_core.io.dataset.Stem`
    that the services and the core take without checking it again. A bad name is refused by
    the pattern first (422, FastAPI's validation answer, as always)."""
    return Stem.parse(stem)


#: A route's ``stem`` path parameter, as a :class:`~glassrecon_core.io.dataset.Stem`.
StemPath = Annotated[Stem, Depends(sample_stem)]
_404: dict[int | str, dict[str, Any]] = {404: {"model": ErrorOut}, 422: {"model": ErrorOut}}


@router.get("", response_model=SampleList)
def list_samples(
    services: ServicesDep,
    _user: CurrentUser,
    status: Annotated[Status | None, Query()] = None,
    offset: Annotated[int, Query(ge=0, le=2**31 - 1)] = 0,
    limit: Annotated[int, Query(ge=1, le=1000)] = 50,
    q: Annotated[str | None, Query(max_length=200, description="stem contains")] = None,
) -> dict[str, Any]:
    """Samples ordered by stem, optionally of one status. New files in the dataset folder
    are indexed on the fly."""
    services.index.maybe_refresh()
    return catalog.list_samples(services.db, status=status, offset=offset, limit=limit, q=q)


@router.get("/{stem}", response_model=SampleDetail, responses=_404)
def sample_detail(stem: StemPath, services: ServicesDep, _user: CurrentUser) -> dict[str, Any]:
    """Size, intrinsics, instances with ids and pixel counts, status, version, URLs."""
    services.index.maybe_refresh()
    return catalog.sample_detail(services.db, services.store, services.index, stem)


@router.get("/{stem}/reviews", response_model=list[ReviewOut], responses=_404)
def sample_reviews(
    stem: StemPath, services: ServicesDep, _user: CurrentUser
) -> list[dict[str, Any]]:
    """Every review of the sample, newest first."""
    return reviews.list_reviews(services.db, stem)


@router.get("/{stem}/history", response_model=AuditPage, responses=_404)
def sample_history(
    stem: StemPath,
    services: ServicesDep,
    _user: CurrentUser,
    offset: Annotated[int, Query(ge=0, le=2**31 - 1)] = 0,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
) -> dict[str, Any]:
    """The audit log of the sample (saves, reviews), newest first, with before/after."""
    return catalog.audit_page(services.db, stem=stem, offset=offset, limit=limit)
