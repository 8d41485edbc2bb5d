"""Shortest collision-free paths on an occupancy grid, for a round robot.

Obstacles (occupied cells, and unknown cells when ``unknown="blocked"``) are inflated by
the robot radius with an exact Euclidean distance transform (OpenCV): a cell is blocked
when its centre lies closer than ``radius_m`` to the boundary of an obstacle cell. The
search is scikit-image's minimum-cost-path (``skimage.graph.route_through_array``,
Dijkstra over the 8-connected grid, diagonal steps cost sqrt(2)) on unit costs with
blocked cells impassable, so the result is the shortest 8-connected path. With
``smooth=True`` (default) it is then shortened by line-of-sight shortcuts (a segment is
kept only if every cell it crosses is free), which removes the 8-connected zig-zags.

Coordinates: map frame meters (see :mod:`glassrecon_core.nav.mapping`); start and goal
snap to the centres of their cells.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
import numpy.typing as npt

from glassrecon_core import tolerances as tol
from glassrecon_core.errors import GlassReconError
from glassrecon_core.io.dataset import atomic_write

from .mapping import COLOURS, OccupancyGrid, render_occupancy

__all__ = [
    "PlanResult",
    "PlanningError",
    "UnknownPolicy",
    "compose_side_by_side",
    "draw_plan",
    "inflate",
    "plan_path",
    "require_scikit_image",
    "write_plan",
    "write_png",
]

UnknownPolicy = Literal["blocked", "free"]
_F64 = npt.NDArray[np.float64]
_I64 = npt.NDArray[np.int64]


class PlanningError(GlassReconError):
    """Start or goal outside the map or inside an (inflated) obstacle, or bad options."""


@dataclass(frozen=True)
class PlanResult:
    """A planned path.

    found: whether a path exists. cells: (N, 2) int64 (row, col) of every cell the path
    crosses, start to goal (empty when not found). waypoints_xy: (K, 2) float64 map-frame
    meters, the polyline (cell centres; K = 0 when not found). length_m: polyline length,
    meters (0 when not found). blocked: (H, W) bool, the inflated obstacles searched
    around. start_xy, goal_xy: as asked; radius_m, unknown: the options used. reason:
    why no path was found, else None.
    """

    found: bool
    cells: _I64
    waypoints_xy: _F64
    length_m: float
    blocked: npt.NDArray[np.bool_]
    start_xy: tuple[float, float]
    goal_xy: tuple[float, float]
    radius_m: float
    unknown: UnknownPolicy
    reason: str | None = None

    def to_json(self) -> dict[str, Any]:
        return {
            "found": self.found, "length_m": round(self.length_m, 6),
            "start_xy": list(self.start_xy), "goal_xy": list(self.goal_xy),
            "radius_m": self.radius_m, "unknown": self.unknown, "reason": self.reason,
            "waypoints_xy": [[round(float(x), 6), round(float(y), 6)] for x, y in self.waypoints_xy],
            "n_cells": int(self.cells.shape[0]),
        }


def inflate(grid: OccupancyGrid, *, radius_m: float,
            unknown: UnknownPolicy = "blocked") -> npt.NDArray[np.bool_]:
    """(H, W) bool: cells a robot of radius ``radius_m`` (meters) centred there would
    touch an obstacle from (obstacles: occupied cells, plus unknown ones when ``unknown``
    is ``blocked``): a cell is blocked when its centre is closer than the radius to the
    nearest point of an obstacle *square* (not its centre: diagonally a corner is nearer
    than half a cell). Exact: a dilation of the obstacles by the set of cell offsets whose
    centre lies within the radius of a unit square. radius 0 blocks the obstacle cells only."""
    if not (isinstance(radius_m, int | float) and math.isfinite(radius_m) and radius_m >= 0):
        raise PlanningError(f"robot radius must be >= 0 m, got {radius_m!r}")
    if unknown not in ("blocked", "free"):
        raise PlanningError(f"unknown cells must be 'blocked' or 'free', got {unknown!r}")
    obstacle = grid.occupied | (grid.unknown if unknown == "blocked" else np.zeros(grid.shape, dtype=bool))
    if radius_m == 0 or not obstacle.any():
        return obstacle.copy()
    r_cells = radius_m / grid.resolution_m
    k = int(math.ceil(r_cells + 0.5))
    dy, dx = np.mgrid[-k : k + 1, -k : k + 1].astype(np.float64)
    gap = np.hypot(np.maximum(np.abs(dx) - 0.5, 0.0), np.maximum(np.abs(dy) - 0.5, 0.0))
    kernel = (gap * grid.resolution_m < radius_m - tol.PLAN_CLEARANCE_EPS_M).astype(np.uint8)
    grown = cv2.dilate(obstacle.astype(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return obstacle | (grown > 0)


def require_scikit_image() -> Any:
    """Import ``skimage`` (its ``graph`` and ``draw`` parts, the planner's search and line
    drawing), or raise GlassReconError saying how to install it (the ``nav`` extra)."""
    try:
        import skimage.draw  # noqa: PLC0415
        import skimage.graph  # noqa: PLC0415
    except ImportError as exc:
        raise GlassReconError(
            "path planning needs scikit-image, which is not installed (" + str(exc).splitlines()[0]
            + "): install the nav extra, pip install 'glassrecon[nav]'") from exc
    return skimage


def _line_cells(r0: int, c0: int, r1: int, c1: int) -> tuple[_I64, _I64]:
    """The cells of a segment (skimage.draw.line; plan_path checked that it is installed)."""
    from skimage.draw import line  # noqa: PLC0415

    rr, cc = line(r0, c0, r1, c1)
    return rr.astype(np.int64), cc.astype(np.int64)


def _shortcut(path: _I64, blocked: npt.NDArray[np.bool_]) -> _I64:
    """Greedy line-of-sight shortening of a cell path (N, 2): from each kept vertex, jump
    to the farthest later vertex whose straight segment crosses free cells only."""
    keep = [0]
    i, n = 0, path.shape[0]
    while i < n - 1:
        j = i + 1
        k = i + 2
        while k < n:
            rr, cc = _line_cells(int(path[i, 0]), int(path[i, 1]), int(path[k, 0]), int(path[k, 1]))
            if blocked[rr, cc].any():
                break
            j = k
            k += 1
        keep.append(j)
        i = j
    return path[keep]


def plan_path(
    grid: OccupancyGrid,
    start_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    *,
    radius_m: float = 0.2,
    unknown: UnknownPolicy = "blocked",
    smooth: bool = True,
) -> PlanResult:
    """Shortest path for a robot of radius ``radius_m`` (meters) from ``start_xy`` to
    ``goal_xy`` (map frame, meters) on ``grid``. unknown: treat unknown cells as
    ``blocked`` (safe) or ``free`` (optimistic). PlanningError when start or goal lie
    outside the grid or in an inflated obstacle; a result with ``found=False`` when they
    are not connected."""
    route_through_array = require_scikit_image().graph.route_through_array
    blocked = inflate(grid, radius_m=radius_m, unknown=unknown)
    cells = []
    for name, (x, y) in (("start", start_xy), ("goal", goal_xy)):
        if not (math.isfinite(x) and math.isfinite(y)):
            raise PlanningError(f"{name} must be finite, got ({x}, {y})")
        r, c = grid.cell_of(x, y)
        ri, ci = int(r), int(c)
        if not bool(grid.inside(ri, ci)):
            raise PlanningError(f"{name} ({x:.3f}, {y:.3f}) is outside the map")
        if blocked[ri, ci]:
            what = ("in an obstacle" if grid.occupied[ri, ci]
                    else "in unknown space" if grid.unknown[ri, ci] and unknown == "blocked"
                    else f"less than {radius_m:g} m from an obstacle")
            raise PlanningError(f"{name} ({x:.3f}, {y:.3f}) is {what}")
        cells.append((ri, ci))
    base = dict(blocked=blocked, start_xy=(float(start_xy[0]), float(start_xy[1])),
                goal_xy=(float(goal_xy[0]), float(goal_xy[1])), radius_m=float(radius_m), unknown=unknown)
    costs = np.where(blocked, np.inf, 1.0)
    try:
        route, _cost = route_through_array(costs, cells[0], cells[1], fully_connected=True, geometric=True)
    except ValueError:
        return PlanResult(found=False, cells=np.zeros((0, 2), dtype=np.int64), waypoints_xy=np.zeros((0, 2)),
                          length_m=0.0, reason="start and goal are not connected", **base)  # type: ignore[arg-type]
    path = np.asarray(route, dtype=np.int64).reshape(-1, 2)
    verts = _shortcut(path, blocked) if smooth and path.shape[0] > 2 else path
    if smooth and verts.shape[0] >= 2:
        segs = [_line_cells(int(a[0]), int(a[1]), int(b[0]), int(b[1])) for a, b in zip(verts[:-1], verts[1:],
                                                                                      strict=True)]
        rr = np.concatenate([s[0][:-1] for s in segs] + [verts[-1:, 0]])
        cc = np.concatenate([s[1][:-1] for s in segs] + [verts[-1:, 1]])
        crossed = np.stack([rr, cc], axis=1)
    else:
        crossed = path
    cx, cy = grid.center_of(verts[:, 0], verts[:, 1])
    wp = np.stack([cx, cy], axis=1)
    length = float(np.linalg.norm(np.diff(wp, axis=0), axis=1).sum()) if wp.shape[0] > 1 else 0.0
    return PlanResult(found=True, cells=crossed, waypoints_xy=wp, length_m=length, **base)  # type: ignore[arg-type]


# ---------------------------------------------------------------- drawing and files


def draw_plan(
    grid: OccupancyGrid,
    plan: PlanResult | None,
    *,
    scale: int = 4,
    title: str | None = None,
    overlays: Sequence[tuple[npt.ArrayLike, str]] = (),
) -> npt.NDArray[np.uint8]:
    """RGB image uint8 of the map (free white, unknown grey, occupied black, inflated
    light red) with the path (red), start (green) and goal (blue). overlays: (polygon
    (N, 2) map meters, colour name in :data:`~glassrecon_core.nav.mapping.COLOURS`) outlines,
    e.g. the true glass. title: a caption strip above (with the path length)."""
    img = render_occupancy(grid, scale=scale, inflated=None if plan is None else plan.blocked)
    img = np.ascontiguousarray(img)

    def px(x: npt.ArrayLike, y: npt.ArrayLike) -> npt.NDArray[np.int32]:
        # image pixel (column, row) of map points, at sub-cell precision (yaw 0 assumed
        # for drawing; cell_of handles any yaw)
        ox, oy, _ = grid.origin
        fx = (np.asarray(x, dtype=np.float64) - ox) / grid.resolution_m
        fy = grid.shape[0] - (np.asarray(y, dtype=np.float64) - oy) / grid.resolution_m
        return np.stack([np.round(fx * scale), np.round(fy * scale)], axis=-1).astype(np.int32)

    thick = max(1, scale // 2)
    for poly, colour in overlays:
        p = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
        cv2.polylines(img, [px(p[:, 0], p[:, 1]).reshape(-1, 1, 2)], True, COLOURS[colour], thick,
                      lineType=cv2.LINE_AA)
    if plan is not None:
        if plan.found and plan.waypoints_xy.shape[0] >= 2:
            pts = px(plan.waypoints_xy[:, 0], plan.waypoints_xy[:, 1]).reshape(-1, 1, 2)
            cv2.polylines(img, [pts], False, COLOURS["path"], max(2, scale // 2 + 1), lineType=cv2.LINE_AA)
        rad = max(3, int(round(scale * 1.5)))
        for xy, colour in ((plan.start_xy, "start"), (plan.goal_xy, "goal")):
            q = px(xy[0], xy[1])
            cv2.circle(img, (int(q[0]), int(q[1])), rad, COLOURS[colour], -1, lineType=cv2.LINE_AA)
    if title is None and plan is None:
        return img
    text = title or ""
    if plan is not None:
        part = f"path {plan.length_m:.2f} m" if plan.found else "no path"
        text = f"{text}: {part}" if text else part
    return _caption(img, text)


def _caption(img: npt.NDArray[np.uint8], text: str) -> npt.NDArray[np.uint8]:
    h = 28
    strip = np.full((h, img.shape[1], 3), 255, dtype=np.uint8)
    scale = 0.55
    (tw, _), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    while tw > img.shape[1] - 8 and scale > 0.3:
        scale -= 0.05
        (tw, _), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    cv2.putText(strip, text, (4, 19), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([strip, img], axis=0)


def compose_side_by_side(images: Sequence[npt.NDArray[np.uint8]], *, gap: int = 12) -> npt.NDArray[np.uint8]:
    """Images (H_i, W_i, 3) uint8 placed left to right on white, top-aligned."""
    if not images:
        raise PlanningError("compose_side_by_side: no images")
    h = max(int(i.shape[0]) for i in images)
    parts = []
    for k, im in enumerate(images):
        pad = np.full((h, im.shape[1] + (gap if k < len(images) - 1 else 0), 3), 255, dtype=np.uint8)
        pad[: im.shape[0], : im.shape[1]] = im
        parts.append(pad)
    return np.concatenate(parts, axis=1)


def write_png(path: str | Path, rgb: npt.NDArray[np.uint8]) -> Path:
    """Atomically write an RGB image (H, W, 3) uint8 as PNG."""
    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover
        raise PlanningError(f"{path}: could not encode PNG")
    with atomic_write(path) as f:
        f.write(buf.tobytes())
    return Path(path)


def write_plan(plan: PlanResult, json_path: str | Path, *, csv_path: str | Path | None = None,
               extra: dict[str, Any] | None = None) -> list[Path]:
    """Write the plan as JSON (:meth:`PlanResult.to_json` plus ``extra``) and, if given,
    its waypoints as CSV (``x,y`` meters, a header line). Returns the files written."""
    out = [Path(json_path)]
    with atomic_write(json_path, "w") as f:
        json.dump({**plan.to_json(), **(extra or {})}, f, indent=2)
        f.write("\n")
    if csv_path is not None:
        lines = ["x,y"] + [f"{x:.6f},{y:.6f}" for x, y in plan.waypoints_xy]
        with atomic_write(csv_path, "w") as f:
            f.write("\n".join(lines) + "\n")
        out.append(Path(csv_path))
    return out
