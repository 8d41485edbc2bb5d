"""Sign in and out: ``POST /api/login {"token"}`` sets the login cookie."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Response

from app.auth import CurrentUser
from app.deps import ServicesDep
from app.errors import Unauthorized
from app.schemas import ErrorOut, LoginRequest, UserOut
from app.services import audit

__all__ = ["router"]

router = APIRouter(prefix="/api", tags=["session"])


@router.post("/login", response_model=UserOut, responses={401: {"model": ErrorOut}})
def login(body: LoginRequest, response: Response, services: ServicesDep) -> dict[str, Any]:
    """Check a token and set it as an HttpOnly, SameSite=Strict cookie."""
    user = services.auth.resolve(body.token)
    if user is None:
        raise Unauthorized("unknown or disabled token")
    st = services.settings
    response.set_cookie(
        st.cookie_name, body.token, max_age=st.cookie_max_age_s, httponly=True,
        samesite="strict", secure=st.cookie_secure, path="/",
    )
    with services.db.write() as s:
        audit.record(s, action="session.login", user_id=user.id, user_name=user.name,
                     target=user.name)
    return user.to_json()


@router.post("/logout", status_code=204)
def logout(response: Response, services: ServicesDep) -> Response:
    """Clear the login cookie."""
    response = Response(status_code=204)
    response.delete_cookie(services.settings.cookie_name, path="/", httponly=True,
                           samesite="strict", secure=services.settings.cookie_secure)
    return response


@router.get("/me", response_model=UserOut)
def me(user: CurrentUser) -> dict[str, Any]:
    """The signed-in user."""
    return user.to_json()
