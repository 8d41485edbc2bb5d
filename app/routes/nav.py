"""Navigation results of the served sequence: its maps and planned paths, side by side.

The maps are what ``glassrecon map`` and ``glassrecon plan`` wrote under
``SEQUENCE/nav/`` (:mod:`app.services.nav` reads them); the page is ``static/nav.html``
(served at ``/nav`` by the pages router).

- ``GET /api/nav``: every map (raw first, then corrected, then others by name) with its
  grid facts, its plan (length, start, goal, radius) and file URLs.
- ``GET /api/nav/{name}/{file}``: one of the files above.
- ``GET /api/nav/compare.png``: the side-by-side PNG, when written.
- ``GET /api/nav/frames/{stem}/{image}``: a frame's corrected depth (``depth.png``) or its
  per-pixel uncertainty (``uncertainty.png``) as a colour map, for frames with an
  uncertainty map (the ranges are in ``GET /api/nav``'s ``uncertainty``).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Path
from fastapi.responses import FileResponse, Response

from app.auth import CurrentUser
from app.deps import ServicesDep
from app.routes.samples import StemPath  # one stem rule: the samples' pattern, parsed once
from app.schemas import ErrorOut
from app.services.nav import FILES, NavFile, NavOverview

__all__ = ["router"]

router = APIRouter(prefix="/api/nav", tags=["navigation"])

_404: dict[int | str, dict[str, Any]] = {404: {"model": ErrorOut}, 422: {"model": ErrorOut}}
NamePath = Annotated[str, Path(max_length=64, description="map name (folder under nav/: raw, corrected ...)")]
FilePath = Annotated[str, Path(max_length=32, description="file: " + ", ".join(FILES))]
FrameImage = Literal["depth.png", "uncertainty.png"]


def _file(f: NavFile) -> FileResponse:
    return FileResponse(f.path, media_type=f.media_type, headers={"Cache-Control": "no-cache"})


@router.get("", response_model=NavOverview)
def nav_overview(services: ServicesDep, _user: CurrentUser) -> NavOverview:
    """The sequence's maps and paths (empty ``maps`` before ``glassrecon map`` has run)."""
    return services.nav.overview()


@router.get("/compare.png", response_class=FileResponse, responses={
    200: {"content": {"image/png": {}}, "description": "PNG image"}, **_404})
def nav_compare(services: ServicesDep, _user: CurrentUser) -> FileResponse:
    """The side-by-side PNG written by ``glassrecon plan ... --compare``."""
    return _file(services.nav.compare_png())


@router.get("/{name}/{file}", response_class=FileResponse, responses={
    200: {"content": {media: {} for media in sorted(set(FILES.values()))},
          "description": "the file, with its media type"}, **_404})
def nav_file(name: NamePath, file: FilePath, services: ServicesDep, _user: CurrentUser) -> FileResponse:
    """One file of map ``name`` (see :data:`app.services.nav.FILES`)."""
    return _file(services.nav.file(name, file))


@router.get("/frames/{stem}/{image}", response_class=Response, responses={
    200: {"content": {"image/png": {}}, "description": "PNG image"}, **_404})
def nav_frame(stem: StemPath, image: FrameImage, services: ServicesDep, _user: CurrentUser) -> Response:
    """Frame ``stem``'s corrected depth or uncertainty as a TURBO colour map (black: no depth)."""
    return Response(content=services.nav.frame_png(stem, image), media_type="image/png",
                    headers={"Cache-Control": "no-cache"})
