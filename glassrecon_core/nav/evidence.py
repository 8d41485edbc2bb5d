"""Which depth is evidence for a map: the uncertainty cut and the files of issue 24.

``correct`` writes each frame's per-pixel uncertainty as ``<uncertainty_dir(root, out_dir)>/<stem>.npy``
(:mod:`glassrecon_core.nav.uncertainty`, the one rule for that folder; float32, meters, one
sigma, the image's size, 0 where the corrected depth is 0);
:func:`~glassrecon_core.nav.uncertainty.read_uncertainty` reads one (by frame;
:func:`~glassrecon_core.nav.uncertainty.read_uncertainty_file` by path: the one reader).
A sample whose sigma is over the map's cut
(:func:`max_sigma_for`) is not evidence (:mod:`glassrecon_core.nav.mapping` neither fuses it
nor lets it make a cell free); the cells only such samples saw are written beside the map as
``unknown_uncertain.png`` (:func:`write_uncertain_cells`), which ``plan`` and the nav page
draw. :mod:`~glassrecon_core.nav.mapping` re-exports these names.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from glassrecon_core import tolerances as tol
from glassrecon_core.errors import GlassReconError
from glassrecon_core.io.dataset import atomic_write

__all__ = ["UNCERTAIN_CELLS", "max_sigma_for", "read_uncertain_cells", "write_uncertain_cells"]

_F32 = npt.NDArray[np.float32]

#: The file beside a map marking its unknown-because-uncertain cells (PNG, 255 = such a cell).
UNCERTAIN_CELLS = "unknown_uncertain.png"


def max_sigma_for(resolution_m: float, radius_m: float = tol.MAP_SIGMA_RADIUS_M) -> float:
    """The uncertainty cut of a map, meters (one sigma): max(resolution_m, radius_m) /
    ``tolerances.MAP_SIGMA_SAFETY`` (0.1 m for a 0.05 m grid and a 0.2 m robot). A depth
    sample above it is not evidence: not fused, it makes no cell occupied or free."""
    return max(float(resolution_m), float(radius_m)) / tol.MAP_SIGMA_SAFETY


def write_uncertain_cells(path: str | Path, uncertain: npt.NDArray[np.bool_]) -> Path:
    """Write a grid's unknown-because-uncertain cells (H, W) bool as a PNG beside its map
    (255 = such a cell, 0 = not; rows as map.pgm's)."""
    ok, buf = cv2.imencode(".png", np.where(uncertain, 255, 0).astype(np.uint8))
    if not ok:  # pragma: no cover
        raise GlassReconError(f"{path}: could not encode PNG")
    with atomic_write(path) as f:
        f.write(buf.tobytes())
    return Path(path)


def read_uncertain_cells(path: str | Path, *, shape: tuple[int, int]) -> npt.NDArray[np.bool_] | None:
    """The cells :func:`write_uncertain_cells` wrote, (H, W) bool, or None when the file is
    absent, unreadable or of another size than ``shape`` (an older map's)."""
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) if Path(path).is_file() else None
    if img is None or img.shape != tuple(shape):
        return None
    return img > 127
