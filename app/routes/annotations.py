"""Fit, read and save annotations; review them."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from app.auth import AnnotatorUser, CurrentUser, ReviewerUser
from app.deps import ServicesDep
from app.routes.samples import StemPath
from app.schemas import (
    AnnotationOut,
    AnnotationPut,
    EditSessionsOut,
    ErrorOut,
    FitRequest,
    FitResponse,
    NextSampleOut,
    ReviewRequest,
    ReviewResult,
)
from app.services import reviews, work_queue

__all__ = ["router"]

router = APIRouter(prefix="/api/samples", tags=["annotations"])

_ERR: dict[int | str, dict[str, Any]] = {404: {"model": ErrorOut}, 422: {"model": ErrorOut}}
#: A save that could not be stored: nothing was committed (docs/server.md, Storage).
_STORAGE: dict[int | str, dict[str, Any]] = {503: {"model": ErrorOut}, 507: {"model": ErrorOut}}


@router.post("/{stem}/fit", response_model=FitResponse, responses=_ERR)
def fit(stem: StemPath, body: FitRequest, services: ServicesDep, _user: CurrentUser
        ) -> dict[str, Any]:
    """Fit a plane per instance: residual per point and RMS (mm), matched instance and
    hull ratio, border depth jump (mm), warnings. Saves nothing."""
    return {"stem": stem, "instances": services.annotations.fit(stem, body.instances)}


@router.get("/{stem}/annotation", response_model=AnnotationOut, responses=_ERR)
def get_annotation(stem: StemPath, services: ServicesDep, _user: CurrentUser) -> dict[str, Any]:
    """The current annotation with its version (0 = never annotated) and status."""
    return services.annotations.get(stem)


@router.put("/{stem}/annotation", response_model=AnnotationOut,
            responses={**_ERR, 409: {"model": ErrorOut}, **_STORAGE})
def put_annotation(
    stem: StemPath, body: AnnotationPut, services: ServicesDep, user: AnnotatorUser
) -> dict[str, Any]:
    """Save the annotation edited from ``version`` (409 with the current version and
    annotation when stale) and regenerate the sample's ground truth."""
    return services.annotations.save(
        stem, body.instances, version=body.version, submit=body.submit, user=user
    )


@router.get("/{stem}/next", response_model=NextSampleOut, responses=_ERR)
def next_sample(stem: StemPath, services: ServicesDep, user: CurrentUser) -> dict[str, Any]:
    """The next sample after ``stem`` (stem order, wrapping round) that still needs the
    signed-in user's work: unlabeled, or in progress or rejected with their last save.
    ``stem`` need not exist; ``stem: null`` when none is left."""
    services.index.maybe_refresh()
    return work_queue.next_for(services.db, user.id, after=stem)


@router.get("/{stem}/sessions", response_model=EditSessionsOut, responses=_ERR)
def edit_sessions(stem: StemPath, services: ServicesDep, _user: CurrentUser) -> dict[str, Any]:
    """The sample's saves (each one a version) grouped into editing sessions, newest first."""
    return services.annotations.sessions(stem)


@router.post("/{stem}/review", response_model=ReviewResult,
             responses={**_ERR, 409: {"model": ErrorOut}, **_STORAGE})
def review(
    stem: StemPath, body: ReviewRequest, services: ServicesDep, user: ReviewerUser
) -> dict[str, Any]:
    """Accept or reject (with a reason and a comment) the labeled annotation."""
    return reviews.review(
        services.db, stem, decision=body.decision, reason=body.reason, comment=body.comment,
        version=body.version, user=user,
    )
