"""``GET /api/export``: the accepted samples as a zip in the design's layout."""

from __future__ import annotations

import datetime as dt
from collections.abc import Iterator
from typing import IO, Annotated
from urllib.parse import quote

from fastapi import APIRouter, Query
from fastapi.responses import StreamingResponse
from starlette.background import BackgroundTask

from app.auth import CurrentUser
from app.deps import ServicesDep
from app.schemas import ErrorOut, Status
from app.services import export

__all__ = ["router"]


router = APIRouter(prefix="/api", tags=["export"])


def _chunks(f: IO[bytes], size: int = 1 << 20) -> Iterator[bytes]:
    while chunk := f.read(size):
        yield chunk


@router.get("/export", response_class=StreamingResponse,
            responses={200: {"content": {"application/zip": {}}},
                       503: {"model": ErrorOut}, 507: {"model": ErrorOut}})
def export_zip(
    services: ServicesDep,
    _user: CurrentUser,
    status: Annotated[list[Status] | None, Query()] = None,
    priors: bool = False,
) -> StreamingResponse:
    """A zip of the samples with ``status`` (default: accepted): images, sensor depth,
    masks, intrinsics, annotations, GT, completed depth (and priors with ``priors=true``),
    plus ``export.json`` listing them."""
    root = services.settings.dataset
    items = export.collect(services.db, root, statuses=status or ["accepted"],
                           include_priors=priors, annotations=services.annotations)
    name = f"{root.name}-export-{dt.datetime.now(dt.UTC):%Y%m%d-%H%M%S}.zip"
    # an ASCII name for old clients, the real one (RFC 5987) for the rest: a folder named
    # in any script must not break the header
    ascii_name = name.encode("ascii", "replace").decode().replace("?", "_").replace('"', "_")
    disposition = f"attachment; filename=\"{ascii_name}\"; filename*=UTF-8''{quote(name)}"
    f = export.zip_to_tempfile(items, root)
    size = f.seek(0, 2)
    f.seek(0)
    return StreamingResponse(
        _chunks(f), media_type="application/zip", background=BackgroundTask(f.close),
        headers={"Content-Disposition": disposition,
                 "Content-Length": str(size), "X-Sample-Count": str(len(items))},
    )
