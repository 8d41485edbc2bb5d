"""Glass instances from masks, and matching clicked points to an instance by
intersection-over-hull (the published annotation pipeline, step ii).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from . import tolerances as tol
from .errors import MatchError

__all__ = [
    "HullMatch",
    "InstanceStats",
    "check_instance_ids",
    "hull_mask",
    "instance_ids",
    "instance_stats",
    "match_instance",
    "ring_mask",
]


def instance_ids(mask: npt.NDArray[Any]) -> npt.NDArray[np.int32]:
    """Instance ids (H, W) int32 from a glass mask (H, W) of any integer dtype.

    A binary mask (only 0 and 255, the design's binary form) is split into 8-connected
    components; ids 1..K are given in raster order of each component's first pixel. Any
    other mask is an instance mask and is returned as is (0 = not glass), including one
    whose only id is, say, 2 after other panes were removed: its annotations keep
    pointing at the right pane.
    """
    m = np.asarray(mask)
    if m.ndim != 2:
        raise MatchError(f"instance_ids: mask must be (H, W), got shape {m.shape}")
    check_instance_ids("instance_ids", m)
    values = np.unique(m)
    nonzero = values[values != 0]
    if nonzero.size == 0:
        return np.zeros(m.shape, dtype=np.int32)
    if nonzero.size > 1 or int(nonzero[0]) != 255:
        return m.astype(np.int32)
    n, labels = cv2.connectedComponents((m != 0).astype(np.uint8), connectivity=8, ltype=cv2.CV_32S)
    if n <= 2:
        return labels.astype(np.int32)
    flat = labels.ravel()
    first = np.full(n, flat.size, dtype=np.int64)
    np.minimum.at(first, flat, np.arange(flat.size))
    order = np.argsort(first[1:], kind="stable") + 1  # labels sorted by first raster pixel
    remap = np.zeros(n, dtype=np.int32)
    remap[order] = np.arange(1, n, dtype=np.int32)
    return remap[labels]


_ID_MAX = int(np.iinfo(np.int32).max)
_HULL_LIMIT_PX = float(2**30)
_BINCOUNT_MAX_ID = 1 << 16


def check_instance_ids(where: str, ids: npt.NDArray[Any]) -> None:
    """MatchError (naming ``where``) unless ``ids`` (any shape) holds integer (or bool)
    instance ids in 0..2^31 - 1 (int32; 0 = not glass)."""
    if ids.dtype.kind not in "biu":
        raise MatchError(f"{where}: instance ids must be integers, got dtype {ids.dtype}")
    if ids.size and ids.dtype.kind != "b":
        lo, hi = int(ids.min()), int(ids.max())
        if lo < 0 or hi > _ID_MAX:
            raise MatchError(
                f"{where}: instance ids must lie in 0..{_ID_MAX} (0 = not glass), "
                f"got {lo}..{hi}"
            )


@dataclass(frozen=True)
class InstanceStats:
    """One instance of an id mask: its id, pixel count and bounding box
    ``(x0, y0, x1, y1)`` in pixels (x1, y1 exclusive)."""

    mask_id: int
    pixel_count: int
    bbox: tuple[int, int, int, int]


def instance_stats(instances: npt.NDArray[np.integer[Any]]) -> list[InstanceStats]:
    """Pixel count and bounding box of every instance (id != 0) of an (H, W) id mask,
    sorted by id. One pass over the glass pixels, whatever the number of instances."""
    ids = np.asarray(instances)
    if ids.ndim != 2:
        raise MatchError(f"instance_stats: mask must be (H, W), got shape {ids.shape}")
    check_instance_ids("instance_stats", ids)
    rows, cols = np.nonzero(ids)
    if rows.size == 0:
        return []
    present, inverse, counts = np.unique(ids[rows, cols], return_inverse=True, return_counts=True)
    k = present.size
    x0 = np.full(k, np.iinfo(np.int64).max)
    y0 = np.full(k, np.iinfo(np.int64).max)
    x1 = np.full(k, -1, dtype=np.int64)
    y1 = np.full(k, -1, dtype=np.int64)
    np.minimum.at(x0, inverse, cols)
    np.minimum.at(y0, inverse, rows)
    np.maximum.at(x1, inverse, cols)
    np.maximum.at(y1, inverse, rows)
    return [
        InstanceStats(int(mid), int(n), (int(a), int(b), int(c) + 1, int(d) + 1))
        for mid, n, a, b, c, d in zip(present.tolist(), counts.tolist(), x0, y0, x1, y1, strict=True)
    ]


def hull_mask(points_uv: npt.ArrayLike, shape: tuple[int, int]) -> npt.NDArray[np.bool_]:
    """Filled convex hull of pixel points as an (H, W) bool mask.

    points_uv: (N, 2) finite pixels (u = column, v = row). Fewer than 3 distinct points
    give the rasterised points or segment (still a non-empty mask when inside the image).
    """
    pts = np.asarray(points_uv, dtype=np.float64).reshape(-1, 2)
    if not np.isfinite(pts).all():
        raise MatchError("hull_mask: points must be finite")
    out = np.zeros(shape, dtype=np.uint8)
    if pts.shape[0] == 0:
        return out.astype(bool)
    # int32 for OpenCV: a point beyond 2^30 px (it wrapped around before) is moved to
    # 2^30 px, which changes the hull inside any image by far less than a pixel's angle
    ipts = np.clip(np.round(pts), -_HULL_LIMIT_PX, _HULL_LIMIT_PX).astype(np.int32)
    hull = cv2.convexHull(ipts.reshape(-1, 1, 2))
    cv2.fillConvexPoly(out, hull, 1)
    cv2.polylines(out, [hull], isClosed=True, color=1, thickness=1)
    return out.astype(bool)


def ring_mask(
    mask: npt.NDArray[np.bool_], *, width_px: int = tol.BORDER_RING_PX
) -> npt.NDArray[np.bool_]:
    """Pixels within ``width_px`` (8-connected dilation) outside ``mask`` (H, W) bool."""
    m = np.asarray(mask, dtype=np.uint8)
    kernel = np.ones((2 * width_px + 1, 2 * width_px + 1), dtype=np.uint8)
    return (cv2.dilate(m, kernel) > 0) & ~m.astype(bool)


@dataclass(frozen=True)
class HullMatch:
    """Result of matching clicked points to an instance.

    mask_id: the best instance (1..K). ratio: |hull ∩ instance| / |hull| of it, in [0, 1].
    ratios: that ratio for every instance id present.
    """

    mask_id: int
    ratio: float
    ratios: dict[int, float]


def match_instance(
    points_uv: npt.ArrayLike,
    instances: npt.NDArray[np.integer[Any]],
    *,
    min_ratio: float = tol.MATCH_MIN_RATIO,
    where: str = "annotation",
) -> HullMatch:
    """Match clicked pixels to the instance with the highest intersection-over-hull.

    points_uv: (N, 2) pixels; instances: (H, W) int instance ids (0 = not glass).
    Raises MatchError (naming ``where``) when there are no points, no instances, or the
    best ratio is below ``min_ratio``. Ties go to the lower id.
    """
    ids = np.asarray(instances)
    if ids.ndim != 2:
        raise MatchError(f"{where}: the instance mask must be (H, W), got shape {ids.shape}")
    check_instance_ids(where, ids)
    raw = np.asarray(points_uv, dtype=np.float64)
    if raw.ndim > 2 or (raw.ndim == 2 and raw.shape[1] != 2) or raw.size % 2:
        raise MatchError(f"{where}: points must be (N, 2) pixels [u, v], got shape {raw.shape}")
    pts = raw.reshape(-1, 2)
    if pts.shape[0] == 0:
        raise MatchError(f"{where}: no points to match")
    bad = np.flatnonzero(~np.isfinite(pts).all(axis=1))
    if bad.size:
        raise MatchError(f"{where}: point {int(bad[0]) + 1} is not finite: {pts[bad[0]].tolist()}")
    hull = hull_mask(pts, (int(ids.shape[0]), int(ids.shape[1])))
    area = int(hull.sum())
    if area == 0:
        raise MatchError(f"{where}: the points' hull lies outside the image")
    present = [int(i) for i in np.unique(ids) if i != 0]
    if not present:
        raise MatchError(f"{where}: the mask has no glass instance")
    inside = ids[hull]
    top = int(inside.max(initial=0))
    if top <= _BINCOUNT_MAX_ID:
        table = np.bincount(inside.astype(np.int64), minlength=top + 1)
        counts = {i: int(c) for i, c in enumerate(table.tolist()) if c}
    else:  # sparse huge ids: no table up to the largest one
        hit, n_hit = np.unique(inside, return_counts=True)
        counts = dict(zip(hit.tolist(), n_hit.tolist(), strict=True))
    ratios = {i: float(counts.get(i, 0)) / area for i in present}
    best = max(present, key=lambda i: (ratios[i], -i))
    if ratios[best] < min_ratio:
        raise MatchError(
            f"{where}: the points' hull overlaps no glass instance enough (best: instance "
            f"{best} with {ratios[best]:.3f} < {min_ratio})"
        )
    return HullMatch(mask_id=best, ratio=ratios[best], ratios=ratios)
