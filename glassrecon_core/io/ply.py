"""Point clouds written as binary PLY (via trimesh); the points themselves come from
:func:`~glassrecon_core.pointcloud.depth_to_point_cloud`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .dataset import atomic_write

__all__ = ["write_ply"]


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
