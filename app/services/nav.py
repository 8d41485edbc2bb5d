"""Navigation results of the served sequence: its maps and planned paths, from disk.

The served dataset folder is a sequence; ``glassrecon map SEQUENCE --depth raw|corrected``
writes ``SEQUENCE/nav/<name>/`` (map.yaml, map.pgm, map.png, mesh.ply, cloud.ply,
map_info.json) and ``glassrecon plan`` adds path.png / path.json / path.csv there (and
``--compare SEQUENCE/nav/compare.png``). :class:`NavService` lists those maps with their
grid facts and plans (:class:`NavOverview`) and finds their files for the routes of
:mod:`app.routes.nav`. A map_info.json or path.json that cannot be read (or holds values
of the wrong kind) counts as absent: the map is listed without those facts.

Issue 24's pictures: the frames that have a per-pixel uncertainty map (``uncertainty/<stem>.npy``
of ``correct``; the folder the corrected map was made with, else the sequence's) are listed
with the URLs of two colour maps each, the corrected depth and its uncertainty (TURBO, the
ranges in :class:`NavUncertainty`), and ``temporal_report.json`` of ``correct --temporal`` is
passed on as :class:`NavTemporal` for the page's per-frame plot. The sequence is the one the
corrected map names in its map_info.json (the demo's lobby lives in ``DATASET/nav/lobby``),
else the served folder.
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
from app.services.images import encode_png
from glassrecon_core.errors import GlassReconError
from glassrecon_core.evaluation.colormap import colorize, colorize_depth
from glassrecon_core.io.dataset import validate_stem
from glassrecon_core.nav.mapping import UNCERTAIN_CELLS, max_sigma_for
from glassrecon_core.nav.sequence import NAV_DIR, load_frame
from glassrecon_core.nav.temporal import TEMPORAL_REPORT_FILE
from glassrecon_core.nav.uncertainty import read_uncertainty_file, uncertainty_dir

__all__ = ["FILES", "FRAME_IMAGES", "NavFile", "NavFrame", "NavMap", "NavOverview", "NavPlan", "NavService",
           "NavTemporal", "NavTemporalFrame", "NavUncertainty"]

#: The per-frame colour maps of the uncertainty pictures.
FRAME_IMAGES = ("depth.png", "uncertainty.png")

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
    UNCERTAIN_CELLS: "image/png",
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


class NavFrame(BaseModel):
    """A frame with an uncertainty map: the URLs of its colour maps."""

    stem: str
    depth: str = Field(description="URL of the corrected depth's colour map (PNG)")
    uncertainty: str = Field(description="URL of the uncertainty's colour map (PNG)")


class NavUncertainty(BaseModel):
    """The per-pixel uncertainty of the corrected depth (``uncertainty/<stem>.npy``): its frames
    and the colour ranges of their pictures (TURBO: low blue, high red; black: no depth)."""

    frames: list[NavFrame]
    sigma_max_m: float = Field(description="the uncertainty colour map's top (red), meters; "
                               "above it red too")
    cut_m: float = Field(description="the map's uncertainty cut, meters: depth above it was not "
                         "mapped (its cells unknown)")
    depth_max_m: float = Field(description="the depth colour map's top (red), meters")


class NavTemporalFrame(BaseModel):
    """One frame of ``correct --temporal``'s report (fields it lacks are null)."""

    stem: str
    scale: float | None = None
    shift: float | None = Field(default=None, description="meters (in the fitting space)")
    consistency: float | None = Field(default=None, description="0..1, agreement with the fused scene")
    refit: bool | None = Field(default=None, description="re-fitted against the fused scene")
    pixels_replaced: int | None = Field(default=None, description="pixels taken from the fused scene")
    alone: bool | None = Field(default=None, description="corrected alone (no pose, pose jump, first)")
    reason: str | None = None


class NavTemporal(BaseModel):
    """``temporal_report.json`` of ``correct --temporal``: the mode, the method, the frames."""

    mode: str | None = None
    method: str | None = None
    frames: list[NavTemporalFrame]
    summary: dict[str, Any] | None = None


class NavOverview(BaseModel):
    """``GET /api/nav``: the sequence's maps (raw first, then corrected, then others by
    name), the side-by-side PNG's URL (null when not written), the uncertainty pictures and
    the temporal report (null when the sequence has none)."""

    sequence: str
    maps: list[NavMap]
    compare: str | None
    uncertainty: NavUncertainty | None = None
    temporal: NavTemporal | None = None


@dataclass(frozen=True)
class NavFile:
    """A file to serve: where it is and its media type."""

    path: Path
    media_type: str


def _stem_ok(stem: str) -> bool:
    try:
        validate_stem(stem)
    except GlassReconError:
        return False
    return True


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
                           compare=urls.nav_compare() if compare.is_file() else None,
                           uncertainty=self.uncertainty(), temporal=self.temporal())

    # ------------------------------------------------------------ issue 24's pictures

    def _corrected_info(self) -> dict[str, Any]:
        return _read_json(self.nav_root / "corrected" / "map_info.json") or {}

    def sequence_root(self) -> Path:
        """The sequence folder the corrected map was fused from, else the served folder."""
        named = self._corrected_info().get("sequence")
        if isinstance(named, str) and Path(named).is_dir():
            return Path(named)
        return self.root

    def _corrected_dir(self) -> Path | None:
        """The corrected depth folder the corrected map read (``map --corrected-dir``), or None
        for the sequence's default one."""
        d = self._corrected_info().get("corrected_dir")
        return Path(d) if isinstance(d, str) and Path(d).is_dir() else None

    def uncertainty_dir(self) -> Path:
        """The folder the corrected map took its uncertainty from, else where ``correct``
        writes it for that corrected depth folder (:func:`uncertainty_dir`, the one rule)."""
        unc = self._corrected_info().get("uncertainty")
        d = unc.get("dir") if isinstance(unc, dict) else None
        if isinstance(d, str) and Path(d).is_dir():
            return Path(d)
        return uncertainty_dir(self.sequence_root(), self._corrected_dir())

    def served_uncertainty_path(self, stem: str) -> Path:
        """Where the served folder's own frame ``stem`` has its uncertainty map (the 3D
        view's): in :meth:`uncertainty_dir` when the corrected map was fused from the served
        folder (``correct --out DIR`` anywhere, then ``map --corrected-dir DIR``), else (no
        corrected map, or one of another sequence, as the demo's lobby) where ``correct``
        writes it for the default output."""
        if self.sequence_root().resolve() == self.root.resolve():
            return self.uncertainty_dir() / f"{validate_stem(stem)}.npy"
        return uncertainty_dir(self.root) / f"{validate_stem(stem)}.npy"

    def _ranges(self) -> tuple[float, float, float]:
        """(cut, colour top of the uncertainty, colour top of the depth), meters."""
        info = self._corrected_info()
        unc = info.get("uncertainty")
        cut = unc.get("max_sigma_m") if isinstance(unc, dict) else None
        if not (isinstance(cut, int | float) and cut > 0):
            res = info.get("resolution_m")
            cut = max_sigma_for(res if isinstance(res, int | float) and res > 0 else 0.05)
        depth = info.get("max_depth_m")
        top = float(depth) if isinstance(depth, int | float) and depth > 0 else 5.0
        return float(cut), 2.0 * float(cut), top

    def uncertainty(self) -> NavUncertainty | None:
        """The frames with an uncertainty map and the colour ranges; None when there are none."""
        d = self.uncertainty_dir()
        if not d.is_dir():
            return None
        stems = sorted(p.stem for p in d.glob("*.npy") if _stem_ok(p.stem))
        if not stems:
            return None
        cut, top, depth = self._ranges()
        return NavUncertainty(frames=[NavFrame(stem=s, depth=urls.nav_frame(s, "depth.png"),
                                               uncertainty=urls.nav_frame(s, "uncertainty.png"))
                                      for s in stems],
                              sigma_max_m=top, cut_m=cut, depth_max_m=depth)

    def temporal(self) -> NavTemporal | None:
        """temporal_report.json of the sequence, or None when absent or not a report."""
        # beside the uncertainty folder, as correct writes it (temporal_report_path)
        data = _read_json(self.uncertainty_dir().parent / TEMPORAL_REPORT_FILE)
        if data is None or not isinstance(data.get("frames"), list):
            return None
        frames = [f for f in (_parse(NavTemporalFrame, x if isinstance(x, dict) else None)
                              for x in data["frames"]) if f is not None]
        summary = data.get("summary")
        return NavTemporal(mode=data.get("mode") if isinstance(data.get("mode"), str) else None,
                           method=data.get("method") if isinstance(data.get("method"), str) else None,
                           frames=frames, summary=summary if isinstance(summary, dict) else None)

    def frame_png(self, stem: str, image: str) -> bytes:
        """PNG of frame ``stem``'s corrected depth or uncertainty colour map (``image``: one of
        :data:`FRAME_IMAGES`); NotFound when the frame has no uncertainty map or no corrected depth."""
        if not _stem_ok(stem) or image not in FRAME_IMAGES:
            raise NotFound(f"no image {image!r} for frame {stem!r}")
        npy = self.uncertainty_dir() / f"{stem}.npy"
        if not npy.is_file():
            raise NotFound(f"frame {stem!r} has no uncertainty map")
        root = self.sequence_root()
        try:
            f = load_frame(root, stem, depth="corrected", corrected_dir=self._corrected_dir())
            sigma = read_uncertainty_file(npy, shape=f.depth_m.shape)
        except GlassReconError as exc:
            raise NotFound(f"frame {stem!r}: {exc}") from None
        _, top, depth = self._ranges()
        if image == "depth.png":
            return encode_png(colorize_depth(f.depth_m, vmin_m=0.0, vmax_m=depth))
        return encode_png(colorize(sigma, vmin=0.0, vmax=top, valid=f.depth_m > 0))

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
