"""Navigation results of the served sequence: its maps and planned paths, side by side.

The served dataset folder is a sequence; ``glassrecon map SEQUENCE --depth raw|corrected``
writes ``SEQUENCE/nav/<name>/`` (map.yaml, map.pgm, map.png, mesh.ply, cloud.ply,
map_info.json) and ``glassrecon plan`` adds path.png / path.json / path.csv there (and
``--compare SEQUENCE/nav/compare.png``). These routes list and serve those files; the page
is ``static/nav.html`` (served at ``/nav`` by the pages router).

- ``GET /api/nav``: every map (raw first, then corrected, then others by name) with its
  grid facts, its plan (length, start, goal, radius) and file URLs.
- ``GET /api/nav/{name}/{file}``: one of the files above.
- ``GET /api/nav/compare.png``: the side-by-side PNG, when written.
"""

from __future__ import annotations

import json
import re
from pathlib import Path as FsPath
from typing import Annotated, Any

from fastapi import APIRouter, Path
from fastapi.responses import FileResponse

from app.auth import CurrentUser
from app.deps import ServicesDep
from app.errors import NotFound
from app.schemas import ErrorOut
from glassrecon_core.sequence import NAV_DIR

__all__ = ["FILES", "router"]

router = APIRouter(prefix="/api/nav", tags=["navigation"])

#: Files served from a map folder, with their media types.
FILES: dict[str, str] = {
    "map.png": "image/png",
    "path.png": "image/png",
    "map.pgm": "image/x-portable-graymap",
    "map.yaml": "text/yaml",
    "map_info.json": "application/json",
    "path.json": "application/json",
    "path.csv": "text/csv",
    "mesh.ply": "application/octet-stream",
    "cloud.ply": "application/octet-stream",
}
_NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")  # fullmatch
_404: dict[int | str, dict[str, Any]] = {404: {"model": ErrorOut}, 422: {"model": ErrorOut}}
NamePath = Annotated[str, Path(max_length=64, description="map name (folder under nav/: raw, corrected ...)")]
FilePath = Annotated[str, Path(max_length=32, description="file: " + ", ".join(FILES))]


def _nav_root(services: Any) -> FsPath:
    return FsPath(services.settings.dataset) / NAV_DIR


def _read_json(p: FsPath) -> dict[str, Any] | None:
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _map_entry(d: FsPath) -> dict[str, Any]:
    name = d.name
    info = _read_json(d / "map_info.json") or {}
    plan = _read_json(d / "path.json")
    files = {f: f"/api/nav/{name}/{f}" for f in FILES if (d / f).is_file()}
    seq = info.get("sequence")
    return {
        "name": name,
        "sequence": FsPath(seq).name if isinstance(seq, str) and seq else None,
        "depth": info.get("depth", name),
        "resolution_m": info.get("resolution_m"),
        "size": info.get("size"),
        "origin": info.get("origin"),
        "band_m": info.get("band_m"),
        "frames": info.get("frames"),
        "cells": info.get("cells"),
        "plan": None if plan is None else {k: plan.get(k) for k in
                                           ("found", "length_m", "start_xy", "goal_xy", "radius_m",
                                            "unknown", "reason", "n_cells")},
        "files": files,
        "image": files.get("path.png") or files.get("map.png"),
    }


def list_maps(root: FsPath) -> list[dict[str, Any]]:
    """The map folders under ``root`` (those with a map.yaml), raw and corrected first."""
    if not root.is_dir():
        return []
    dirs = [d for d in root.iterdir()
            if d.is_dir() and _NAME_RE.fullmatch(d.name) and (d / "map.yaml").is_file()]
    order = {"raw": 0, "corrected": 1}
    dirs.sort(key=lambda d: (order.get(d.name, 2), d.name))
    return [_map_entry(d) for d in dirs]


@router.get("")
def nav_overview(services: ServicesDep, _user: CurrentUser) -> dict[str, Any]:
    """The sequence's maps and paths (empty ``maps`` before ``glassrecon map`` has run)."""
    root = _nav_root(services)
    compare = root / "compare.png"
    maps = list_maps(root)
    named = [m["sequence"] for m in maps if m.get("sequence")]
    return {
        # the sequence the maps were fused from (the demo's lobby lives in DATASET/nav/lobby)
        "sequence": named[0] if named else FsPath(services.settings.dataset).name,
        "maps": maps,
        "compare": "/api/nav/compare.png" if compare.is_file() else None,
    }


@router.get("/compare.png", response_class=FileResponse, responses=_404)
def nav_compare(services: ServicesDep, _user: CurrentUser) -> FileResponse:
    """The side-by-side PNG written by ``glassrecon plan ... --compare``."""
    p = _nav_root(services) / "compare.png"
    if not p.is_file():
        raise NotFound("no compare.png (run glassrecon plan with --compare SEQUENCE/nav/compare.png)")
    return FileResponse(p, media_type="image/png", headers={"Cache-Control": "no-cache"})


@router.get("/{name}/{file}", response_class=FileResponse, responses=_404)
def nav_file(name: NamePath, file: FilePath, services: ServicesDep, _user: CurrentUser) -> FileResponse:
    """One file of map ``name`` (see :data:`FILES`)."""
    if not _NAME_RE.fullmatch(name) or file not in FILES:
        raise NotFound(f"no file {file!r} for map {name!r}")
    p = _nav_root(services) / name / file
    if not p.is_file():
        raise NotFound(f"map {name!r} has no {file}")
    return FileResponse(p, media_type=FILES[file], headers={"Cache-Control": "no-cache"})
