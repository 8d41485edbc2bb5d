"""HTTP routes, one module per area. Each module has a ``router`` (APIRouter).

Handlers parse input (pydantic), call one service function and return its result;
errors come from the services as :mod:`app.errors` exceptions.
"""

from __future__ import annotations

import importlib

from fastapi import FastAPI
from starlette.routing import BaseRoute

__all__ = ["ROUTERS", "include_routers", "route_table"]

ROUTERS = (
    "app.routes.session",
    "app.routes.samples",
    "app.routes.annotations",
    "app.routes.assets",
    "app.routes.admin",
    "app.routes.export",
    "app.routes.meta",
    "app.routes.compare",
    "app.routes.probe",
    "app.routes.nav",
    "app.routes.masks",
    "app.routes.suggest",
    "app.routes.health",  # GET /healthz, public (container probes)
    "app.routes.pages",  # last: its /{page} catch-all must not shadow the API
)


def include_routers(app: FastAPI) -> None:
    for name in ROUTERS:
        app.include_router(importlib.import_module(name).router)


def route_table() -> list[BaseRoute]:
    """Every route an app has, the 3D view's included (even in an app without it, so the
    compare answer's viewer links keep their form): the table :mod:`app.urls` builds the
    answers' links from (:func:`app.main.create_app` gives it there)."""
    from app.viewer.relay import router as viewer_router

    routes: list[BaseRoute] = []
    for name in ROUTERS:
        routes.extend(importlib.import_module(name).router.routes)
    routes.extend(viewer_router.routes)
    return routes
