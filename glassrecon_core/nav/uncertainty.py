"""Per-pixel uncertainty of corrected depth: one sigma, meters, per frame.

The file contract (written by ``glassrecon correct``, read by ``map`` / ``plan`` / the pages):
``<uncertainty_dir(root, out_dir)>/<stem>.npy``, float32, meters, one sigma, shape (H, W) of
the frame, finite, and exactly 0 where the corrected depth is 0 (no depth). The folder is
``SEQUENCE/uncertainty`` for the default output, ``DIR/../uncertainty`` when ``--out DIR``
lies under the sequence, else ``DIR/uncertainty`` (:func:`uncertainty_dir`).

How it is computed (:func:`frame_uncertainty`): the alignment's error, the larger of two
estimates of it (they measure the same aligned-vs-sensor error, so they are not added),

- **alignment residual**: the robust sigma (1.4826 x median) of the relative residual
  ``(aligned - sensor) / sensor`` over inlier pixels (``|.| <= UNC_INLIER_REL``), at least
  ``UNC_MIN_REL``, times the pixel's depth;
- **local disagreement**: the mean ``|aligned - sensor|`` over the valid sensor pixels of a
  ``UNC_WINDOW_PX`` window (a see-through pane: the sensor reads behind it, the prior on
  it); where no sensor pixel in the window checks the prior, ``UNC_NO_SENSOR_REL`` x depth;

and, added to it in quadrature (other sources of error):

- **glass** (when the mask is known): ``UNC_GLASS_REL`` x depth on glass pixels;
- **between frames** (``correct --temporal``): ``|corrected - fused scene|`` reprojected
  into the frame, and on replaced pixels the disagreement that made them replaced.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from glassrecon_core import tolerances as tol
from glassrecon_core.conventions import sensor_valid
from glassrecon_core.errors import DatasetError
from glassrecon_core.io.dataset import validate_stem, write_npy

__all__ = ["UNCERTAINTY_DIR", "frame_uncertainty", "read_uncertainty", "read_uncertainty_file",
           "uncertainty_dir", "uncertainty_path", "write_uncertainty"]

#: Folder name of the uncertainty maps (beside the corrected depth folder).
UNCERTAINTY_DIR = "uncertainty"
_F32 = npt.NDArray[np.float32]


def uncertainty_dir(root: str | Path, out_dir: str | Path | None = None) -> Path:
    """Folder of the uncertainty maps of sequence ``root`` corrected into ``out_dir``:
    ``root/uncertainty`` when out_dir is None; ``out_dir/../uncertainty`` when out_dir lies
    under ``root`` (the default ``root/corrected_depths`` gives ``root/uncertainty``);
    ``out_dir/uncertainty`` otherwise."""
    r = Path(root).absolute()
    if out_dir is None:
        return r / UNCERTAINTY_DIR
    o = Path(out_dir).absolute()
    if o != r and o.is_relative_to(r):
        return o.parent / UNCERTAINTY_DIR
    return o / UNCERTAINTY_DIR


def uncertainty_path(root: str | Path, stem: str, *, out_dir: str | Path | None = None) -> Path:
    """``uncertainty_dir(root, out_dir)/<stem>.npy``."""
    return uncertainty_dir(root, out_dir) / f"{validate_stem(stem)}.npy"


def frame_uncertainty(
    depth_m: npt.NDArray[np.floating[Any]],
    raw_m: npt.NDArray[np.floating[Any]],
    *,
    glass_mask: npt.NDArray[Any] | None = None,
    temporal_m: npt.NDArray[np.floating[Any]] | None = None,
) -> _F32:
    """Per-pixel one-sigma uncertainty (H, W) float32, meters, of corrected depth
    ``depth_m`` (H, W) meters (0 = none) given the sensor depth ``raw_m`` (H, W) meters
    (0 = none); glass_mask (H, W), non-zero = glass, when known; temporal_m (H, W) meters,
    >= 0, the disagreement between frames (``correct --temporal``). Finite, 0 exactly where
    ``depth_m`` is 0 (or not finite). See the module docstring for the terms."""
    d = np.nan_to_num(np.asarray(depth_m, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    d = np.maximum(d, np.float32(0.0))
    raw = np.asarray(raw_m, dtype=np.float32)
    if raw.shape != d.shape:
        raise DatasetError(f"frame_uncertainty: sensor depth is {raw.shape} but depth is {d.shape}")
    has = d > 0
    valid = sensor_valid(raw) & has
    diff = np.where(valid, np.abs(d - np.where(valid, raw, 1.0)), np.float32(0.0)).astype(np.float32)
    rel = diff[valid] / raw[valid]
    inl = rel[rel <= tol.UNC_INLIER_REL]
    s_rel = 1.4826 * float(np.median(inl)) if inl.size >= 10 else tol.UNC_NO_SENSOR_REL
    s_rel = max(s_rel, tol.UNC_MIN_REL)
    k = (tol.UNC_WINDOW_PX, tol.UNC_WINDOW_PX)
    n = cv2.blur(valid.astype(np.float32), k, borderType=cv2.BORDER_REFLECT)
    s = cv2.blur(diff, k, borderType=cv2.BORDER_REFLECT)
    checked = n > 1e-6
    local = np.where(checked, s / np.maximum(n, 1e-6), np.float32(tol.UNC_NO_SENSOR_REL) * d)
    # the residual and the local disagreement are two estimates of ONE error (aligned vs
    # sensor, frame-wide and in the window), not two independent errors: the larger, not
    # their quadrature sum (which counted it twice: 94 % of clean pixels within one sigma)
    var = np.maximum(np.float32(s_rel) * d, local.astype(np.float32)) ** 2
    if glass_mask is not None:
        g = np.asarray(glass_mask) != 0
        if g.shape != d.shape:
            raise DatasetError(f"frame_uncertainty: glass mask is {g.shape} but depth is {d.shape}")
        var = var + np.where(g, np.float32(tol.UNC_GLASS_REL) * d, np.float32(0.0)) ** 2
    if temporal_m is not None:
        t = np.nan_to_num(np.abs(np.asarray(temporal_m, dtype=np.float32)), nan=0.0, posinf=0.0)
        if t.shape != d.shape:
            raise DatasetError(f"frame_uncertainty: temporal map is {t.shape} but depth is {d.shape}")
        var = var + t**2
    out = np.where(has, np.sqrt(var), np.float32(0.0)).astype(np.float32)
    return np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0)


def write_uncertainty(root: str | Path, stem: str, sigma_m: _F32, *,
                      out_dir: str | Path | None = None) -> Path:
    """Write one frame's map (H, W) float32 meters to :func:`uncertainty_path`; returns it."""
    p = uncertainty_path(root, stem, out_dir=out_dir)
    write_npy(p, np.asarray(sigma_m, dtype=np.float32))
    return p


def read_uncertainty_file(path: str | Path, *, shape: tuple[int, int] | None = None) -> _F32:
    """One uncertainty map file (``<stem>.npy`` of ``correct``): (H, W) float32 meters, one
    sigma. The one reader of the file contract (``map``, ``plan``, the nav page and the 3D
    view read through it); DatasetError naming the file when it is missing, unreadable, not
    a 2-D float array, not of ``shape`` (H, W) when given, not finite or negative."""
    p = Path(path)
    try:
        a = np.load(p, allow_pickle=False)
    except (OSError, ValueError) as exc:
        why = "missing" if isinstance(exc, FileNotFoundError) else f"unreadable ({exc})"
        raise DatasetError(f"{p}: uncertainty map {why}") from None
    if (a.ndim != 2 or (shape is not None and a.shape != tuple(shape))
            or not np.issubdtype(a.dtype, np.floating)):
        want = f"({shape[0]}, {shape[1]})" if shape is not None else "(H, W)"
        raise DatasetError(f"{p}: uncertainty must be a float {want} array, got {a.dtype} {a.shape}")
    if not np.isfinite(a).all() or (a < 0).any():
        raise DatasetError(f"{p}: uncertainty must be finite and >= 0 meters")
    return a.astype(np.float32, copy=False)


def read_uncertainty(root: str | Path, stem: str, *, out_dir: str | Path | None = None,
                     shape: tuple[int, int] | None = None) -> _F32:
    """Frame ``stem``'s map of sequence ``root`` corrected into ``out_dir``
    (:func:`uncertainty_path`), (H, W) float32 meters, one sigma; DatasetError as
    :func:`read_uncertainty_file` (a missing one names the frame: run ``glassrecon correct``)."""
    p = uncertainty_path(root, stem, out_dir=out_dir)
    if not p.is_file():
        raise DatasetError(f"{p}: no uncertainty for frame '{stem}' (run glassrecon correct)")
    return read_uncertainty_file(p, shape=shape)
