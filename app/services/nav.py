"""Navigation results of the served sequence: its maps and planned paths, from disk.

The served dataset folder is a sequence; ``glassrecon map SEQUENCE --depth raw|corrected``
writes ``SEQUENCE/nav/<name>/`` (map.yaml, map.pgm, map.png, mesh.ply, cloud.ply,
map_info.json) and ``glassrecon plan`` adds path.png / path.json / path.csv there (and
``--compare SEQUENCE/nav/compare.png``). :class:`NavService` lists those maps with their
grid facts and plans (:class:`NavOverview`) and finds their files for the routes of
:mod:`app.routes.nav`. A map_info.json or path.json that cannot be read (or holds values
of the wrong kind) counts as absent: the map is listed without those facts.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, Field, ValidationError

from app import urls
from app.errors import NotFound
from glassrecon_core.nav.sequence import NAV_DIR

__all__ = ["FILES", "NavFile", "NavMap", "NavOverview", "NavPlan", "NavService"]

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
_ORDER = {"raw": 0, "corrected": 1}
M = TypeVar("M", bound=BaseModel)


class NavPlan(BaseModel):
    """A map's planned path (path.json of ``glassrecon plan``)."""

    found: bool | None = None
    length_m: float | None = Field(default=None, description="meters")
    start_xy: list[float] | None = Field(default=None, description="[x, y] meters, map frame")
    goal_xy: list[float] | None = Field(default=None, description="[x, y] meters, map frame")
    radius_m: float | None = Field(default=None, description="robot radius, meters")
    unknown: str | None = Field(default=None, description="unknown cells: blocked or free")
    reason: str | None = Field(default=None, description="why no path was found")
    n_cells: int | None = None


class _MapInfo(BaseModel):
    """The facts of map_info.json shown per map (other keys are ignored)."""

    sequence: str | None = None
    depth: str | None = None
    resolution_m: float | None = None
    size: list[int] | None = None
    origin: list[float] | None = None
    band_m: list[float] | None = None
    frames: int | None = None
    cells: dict[str, int] | None = None


class NavMap(BaseModel):
    """One map folder: its grid facts (null when map_info.json lacks them), its plan
    (null before ``glassrecon plan``), the URLs of its files and of the image to show."""

    name: str
    sequence: str | None = Field(default=None, description="the name of the sequence folder it "
                                 "was fused from (null when map_info.json does not say)")
    depth: str = Field(description="the depth it was fused from: raw, corrected, ...")
    resolution_m: float | None = Field(description="cell size, meters")
    size: list[int] | None = Field(description="[width, height] cells")
    origin: list[float] | None = Field(description="[x, y, yaw] of the lower-left cell, meters")
    band_m: list[float] | None = Field(description="[low, high] height band, meters above the floor")
    frames: int | None = Field(description="frames fused")
    cells: dict[str, int] | None = Field(description="occupied, free, unknown cell counts")
    plan: NavPlan | None
    files: dict[str, str] = Field(description="file name -> URL, for the files present")
    image: str | None = Field(description="URL of path.png, else map.png")


class NavOverview(BaseModel):
    """``GET /api/nav``: the sequence's maps (raw first, then corrected, then others by
    name) and the side-by-side PNG's URL (null when not written)."""

    sequence: str
    maps: list[NavMap]
    compare: str | None


@dataclass(frozen=True)
class NavFile:
    """A file to serve: where it is and its media type."""

    path: Path
    media_type: str


def _read_json(p: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _parse(model: type[M], data: dict[str, Any] | None) -> M | None:
    """``data``'s fields of ``model``, or None when absent or of the wrong kind."""
    if data is None:
        return None
    try:
        return model.model_validate({k: data[k] for k in model.model_fields if k in data})
    except ValidationError:
        return None


class NavService:
    """The navigation maps under ``root/nav`` (``root``: the served sequence)."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self.nav_root = self.root / NAV_DIR

    def overview(self) -> NavOverview:
        """The sequence's maps and paths (no maps before ``glassrecon map`` has run)."""
        compare = self.nav_root / "compare.png"
        maps = self.maps()
        named = [m.sequence for m in maps if m.sequence]
        # the sequence the maps were fused from (the demo's lobby lives in DATASET/nav/lobby)
        return NavOverview(sequence=named[0] if named else self.root.name, maps=maps,
                           compare=urls.nav_compare() if compare.is_file() else None)

    def maps(self) -> list[NavMap]:
        """The map folders (those with a map.yaml), raw and corrected first."""
        if not self.nav_root.is_dir():
            return []
        dirs = [d for d in self.nav_root.iterdir()
                if d.is_dir() and _NAME_RE.fullmatch(d.name) and (d / "map.yaml").is_file()]
        dirs.sort(key=lambda d: (_ORDER.get(d.name, 2), d.name))
        return [self._map(d) for d in dirs]

    def _map(self, d: Path) -> NavMap:
        facts = _parse(_MapInfo, _read_json(d / "map_info.json"))
        if facts is None:
            facts = _MapInfo()
        plan = _parse(NavPlan, _read_json(d / "path.json"))
        files = {f: urls.nav_file(d.name, f) for f in FILES if (d / f).is_file()}
        return NavMap(
            name=d.name, sequence=Path(facts.sequence).name if facts.sequence else None,
            depth=facts.depth or d.name, resolution_m=facts.resolution_m,
            size=facts.size, origin=facts.origin, band_m=facts.band_m, frames=facts.frames,
            cells=facts.cells, plan=plan, files=files,
            image=files.get("path.png") or files.get("map.png"),
        )

    def file(self, name: str, file: str) -> NavFile:
        """File ``file`` of map ``name`` (one of :data:`FILES`); NotFound otherwise."""
        if not _NAME_RE.fullmatch(name) or file not in FILES:
            raise NotFound(f"no file {file!r} for map {name!r}")
        p = self.nav_root / name / file
        if not p.is_file():
            raise NotFound(f"map {name!r} has no {file}")
        return NavFile(p, FILES[file])

    def compare_png(self) -> NavFile:
        """The side-by-side PNG written by ``glassrecon plan ... --compare``; NotFound when absent."""
        p = self.nav_root / "compare.png"
        if not p.is_file():
            raise NotFound("no compare.png (run glassrecon plan with --compare SEQUENCE/nav/compare.png)")
        return NavFile(p, "image/png")
