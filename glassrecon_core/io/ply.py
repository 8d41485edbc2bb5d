"""Coloured point clouds from depth maps, written as PLY (via trimesh)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .camera import Intrinsics, backproject
from .dataset import atomic_write

__all__ = ["depth_to_point_cloud", "write_ply"]


def depth_to_point_cloud(
    depth_m: npt.NDArray[np.floating[Any]],
    intrinsics: Intrinsics,
    *,
    rgb: npt.NDArray[np.uint8] | None = None,
    stride: int = 1,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8]]:
    """Points and colours of every valid pixel.

    depth_m: (H, W) float, meters (<= 0 or non-finite = invalid). rgb: (H, W, 3) uint8 or
    None (grey). stride: keep every ``stride``-th row and column (uniform downsampling).
    Returns points (N, 3) float32 meters, camera frame (x right, y down, z forward), and
    colours (N, 3) uint8.
    """
    if stride < 1:
        raise ValueError(f"depth_to_point_cloud: stride must be >= 1, got {stride}")
    points, valid = backproject(np.asarray(depth_m), intrinsics)
    sel = np.zeros_like(valid)
    sel[::stride, ::stride] = True
    sel &= valid
    if rgb is None:
        colours = np.full((int(sel.sum()), 3), 180, dtype=np.uint8)
    else:
        if rgb.shape[:2] != valid.shape:
            raise ValueError(f"depth_to_point_cloud: rgb {rgb.shape} and depth {valid.shape} differ")
        colours = np.asarray(rgb, dtype=np.uint8)[sel]
    return points[sel], colours


def write_ply(
    path: str | Path,
    points_m: npt.NDArray[np.floating[Any]],
    colours: npt.NDArray[np.uint8] | None = None,
) -> Path:
    """Write points (N, 3) meters with optional colours (N, 3) uint8 as a binary PLY,
    atomically. Returns the path."""
    import trimesh

    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    cols = None
    if colours is not None:
        c = np.asarray(colours, dtype=np.uint8).reshape(-1, 3)
        cols = np.concatenate([c, np.full((c.shape[0], 1), 255, np.uint8)], axis=1)
    cloud = trimesh.PointCloud(pts, colors=cols)
    data = cloud.export(file_type="ply")
    with atomic_write(path) as f:
        f.write(data if isinstance(data, bytes) else str(data).encode())
    return Path(path)
