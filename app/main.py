"""The FastAPI application factory.

``create_app(settings)`` opens (and migrates) the database, indexes the dataset folder,
repairs annotation/GT files left behind by a crash, and wires routes, auth and error
handling. Nothing is global: tests make as many apps as they like.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles

from app import urls
from app.auth import Authenticator, AuthMiddleware
from app.db import Database, open_database
from app.errors import install_error_handlers
from app.openapi import install_api_docs, install_openapi
from app.routes import include_routers, route_table
from app.security import SecurityHeadersMiddleware
from app.services import Services
from app.services.annotations import AnnotationService
from app.services.images import ImageService
from app.services.samples import SampleIndex, SampleStore, StemLocks
from app.services.storage import clean_temp_files
from app.settings import Settings
from glassrecon_core import __version__

__all__ = ["build_services", "create_app"]

log = logging.getLogger("glassrecon.app")

API_DESCRIPTION = """GlassRecon annotation server.

Authenticate with `Authorization: Bearer TOKEN` or the cookie set by `POST /api/login`.
Errors are JSON `{"detail": "...", "field": ...}` (schema `ErrorOut`): 401 without a
valid token, 403 when your role may not do it, 404 unknown sample, 409 stale version or
wrong workflow state, 413 body too large, 422 invalid input (the field is named). Each
operation lists the ones it can answer.
"""


def build_services(settings: Settings, db: Database | None = None) -> Services:
    """Open the database (migrating it) and make the app's services."""
    database = db if db is not None else open_database(settings.database_url)
    store = SampleStore(
        settings.dataset,
        depth_scale=settings.depth_scale,
        default_depth_scale=settings.default_depth_scale,
        size=settings.sample_cache_size,
    )
    locks = StemLocks()
    services = Services(
        settings=settings,
        db=database,
        store=store,
        index=SampleIndex(database, store, interval_s=settings.reindex_interval_s),
        annotations=AnnotationService(
            database, store, locks,
            max_points=settings.max_points_per_instance,
            max_instances=settings.max_instances,
            max_points_total=settings.max_points_total,
        ),
        images=ImageService(store, cache_size=settings.image_cache_size),
        auth=Authenticator(database, cookie_name=settings.cookie_name),
    )
    # a save's "suggested" / "edited" claims are checked against the suggestions
    services.annotations.suggested_points = lambda stem: services.suggest.points_of(stem)
    return services


def create_app(settings: Settings | None = None, **overrides: Any) -> FastAPI:
    """The web app for one dataset. ``settings`` default: from the environment
    (``GLASSRECON_*``) and ``overrides``."""
    st = settings if settings is not None else Settings(**overrides)
    services = build_services(st)
    clean_temp_files(st.dataset)  # temporary files of writes a crash interrupted
    services.index.refresh()
    services.masks.reconcile_files()  # masks saved just before a crash, then their GT
    services.annotations.reconcile_files()
    if st.segmentation_enabled:  # SAM models that cannot work fail the start, not a click
        services.masks.segmenter()

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        stop = threading.Event()
        worker = None
        if st.index_masks_at_startup:  # sizes and instance counts for the sample list
            worker = threading.Thread(target=services.index.fill_instances, args=(stop,),
                                      name="glassrecon-index", daemon=True)
            worker.start()
        yield
        stop.set()
        # background benchmarks (workers stopped, jobs marked cancelled) and the 3D view
        await asyncio.to_thread(services.shutdown)
        if worker is not None:
            worker.join(timeout=5)
        services.db.dispose()

    app = FastAPI(
        lifespan=lifespan,
        title="GlassRecon",
        version=__version__,
        description=API_DESCRIPTION,
        docs_url=None,  # our /docs: Swagger UI from the installed package (app.openapi)
        redoc_url=None,
        openapi_tags=[
            {"name": "session", "description": "sign in and out"},
            {"name": "samples", "description": "the dataset's samples"},
            {"name": "annotations", "description": "fit, save and review annotations"},
            {"name": "images", "description": "PNG views of a sample (ETag cached)"},
            {"name": "export", "description": "accepted samples as a dataset"},
            {"name": "admin", "description": "users, tokens, audit log"},
        ],
    )
    app.state.services = services
    install_error_handlers(app)
    install_api_docs(app, enabled=st.docs_enabled)
    include_routers(app)
    install_openapi(app, cookie_name=st.cookie_name)
    static = st.resolved_static_dir()
    if static is not None:
        app.mount("/static", StaticFiles(directory=static), name="static")
    app.add_middleware(
        AuthMiddleware, authenticator=services.auth, max_body_bytes=st.max_body_bytes
    )
    if st.viewer_enabled:  # the 3D view: built here, where it is mounted
        from app.viewer.backend import ServicesBackend
        from app.viewer.relay import mount_viewer
        from app.viewer.server import ViewerServer

        viewer = ViewerServer(ServicesBackend(services), budget=st.viewer_point_budget)
        services.viewer = mount_viewer(app, viewer)  # stopped by services.shutdown
    urls.use_routes(route_table())  # the answers' links, from the routes' names
    app.add_middleware(SecurityHeadersMiddleware)  # outermost: every answer gets them

    return app
