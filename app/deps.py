"""FastAPI dependencies shared by the routes."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from app.services import Services

__all__ = ["ServicesDep", "get_services"]


def get_services(request: Request) -> Services:
    """The app's :class:`~app.services.Services` (made by create_app)."""
    services = request.app.state.services
    assert isinstance(services, Services)
    return services


ServicesDep = Annotated[Services, Depends(get_services)]
