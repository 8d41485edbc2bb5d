"""Administration: users and tokens (admin), the audit log (reviewer, admin), reindexing."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Path, Query

from app.auth import AdminUser, ReviewerUser
from app.deps import ServicesDep
from app.schemas import (
    AuditPage,
    ErrorOut,
    ReindexOut,
    UserCreate,
    UserOut,
    UserPatch,
    UserWithToken,
)
from app.services import catalog, users

__all__ = ["router"]

router = APIRouter(prefix="/api", tags=["admin"])

NamePath = Annotated[str, Path(max_length=64)]


@router.get("/users", response_model=list[UserOut])
def list_users(services: ServicesDep, _admin: AdminUser) -> list[dict[str, Any]]:
    return [u.to_json() for u in users.list_users(services.db)]


@router.post("/users", response_model=UserWithToken, status_code=201,
             responses={409: {"model": ErrorOut}, 422: {"model": ErrorOut}})
def add_user(body: UserCreate, services: ServicesDep, admin: AdminUser) -> dict[str, Any]:
    """Create a user; the answer holds their token, shown this once."""
    info, token = users.add_user(services.db, body.name, body.role, actor=admin)
    return {**info.to_json(), "token": token}


@router.patch("/users/{name}", response_model=UserOut,
              responses={404: {"model": ErrorOut}, 409: {"model": ErrorOut}})
def update_user(name: NamePath, body: UserPatch, services: ServicesDep, admin: AdminUser
                ) -> dict[str, Any]:
    """Change a user's role or disable/enable them."""
    info = users.update_user(services.db, name, role=body.role, active=body.active, actor=admin)
    services.auth.forget_all()
    return info.to_json()


@router.post("/users/{name}/token", response_model=UserWithToken,
             responses={404: {"model": ErrorOut}})
def rotate_token(name: NamePath, services: ServicesDep, admin: AdminUser) -> dict[str, Any]:
    """Issue a new token for a user (the old one stops working)."""
    info, token = users.rotate_token(services.db, name, actor=admin)
    services.auth.forget_all()
    return {**info.to_json(), "token": token}


@router.get("/audit", response_model=AuditPage)
def audit_log(
    services: ServicesDep,
    _user: ReviewerUser,
    stem: Annotated[str | None, Query(max_length=200)] = None,
    action: Annotated[str | None, Query(max_length=32)] = None,
    user: Annotated[str | None, Query(max_length=64)] = None,
    offset: Annotated[int, Query(ge=0, le=2**31 - 1)] = 0,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
) -> dict[str, Any]:
    """Who did what and when, newest first, with before/after."""
    return catalog.audit_page(services.db, stem=stem, action=action, user=user,
                              offset=offset, limit=limit)


@router.post("/reindex", response_model=ReindexOut)
def reindex(services: ServicesDep, _admin: AdminUser) -> ReindexOut:
    """Rescan the dataset folder now."""
    return ReindexOut(added=services.index.refresh())
