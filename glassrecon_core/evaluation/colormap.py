"""Colour-mapped images of depth and other scalar maps (TURBO), colour bars, instance overlays.

Used by the web app to show sensor depth, ground truth, priors and error maps, and by the 3D
view for its error and uncertainty colours (:func:`glassrecon_core.pointcloud.error_colors`).
The convention is the same everywhere: the low end of the range is blue, the high end dark
red, and invalid pixels are black. The map is OpenCV's TURBO without its darkest blues: it
starts at TURBO's entry :data:`TURBO_START` (a medium blue, ``(70, 107, 227)``) so that low
values stay visible on the dark pages and the dark 3D view (contrast about 3.9 : 1 against
viser's background ``#141414``). Its order is its hue, blue -> cyan -> green -> yellow ->
orange -> red; its lightness is not monotonic (brightest at the green-yellow middle).
Pure functions on numpy arrays.
"""

from __future__ import annotations

from typing import Any, Literal

import cv2
import numpy as np
import numpy.typing as npt

from glassrecon_core.errors import GlassReconError

__all__ = [
    "TURBO_START",
    "colorbar",
    "colorize",
    "colorize_depth",
    "instance_colors",
    "instance_overlay",
    "value_range",
]


#: The entry of OpenCV's 256-entry TURBO table where the map starts (0..31, the darkest
#: blues and purple, are left out: they hardly show on a dark background).
TURBO_START = 32


def _turbo_lut() -> npt.NDArray[np.uint8]:
    """(256, 3) uint8 RGB: TURBO's entries TURBO_START..255 resampled (linearly) to 256."""
    ramp = np.arange(256, dtype=np.uint8).reshape(1, 256)
    turbo = cv2.applyColorMap(ramp, cv2.COLORMAP_TURBO)[0, :, ::-1].astype(np.float64)  # RGB
    at = np.linspace(float(TURBO_START), 255.0, 256)
    rgb = np.stack([np.interp(at, np.arange(256.0), turbo[:, c]) for c in range(3)], axis=-1)
    return np.ascontiguousarray(np.clip(np.rint(rgb), 0, 255).astype(np.uint8))


#: The app's colour map, low end first: (256, 3) uint8 RGB (see the module docstring).
_TURBO_RGB = _turbo_lut()


def _check_range(vmin: float, vmax: float) -> tuple[float, float]:
    lo, hi = float(vmin), float(vmax)
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise GlassReconError(f"colour range must be finite numbers, got [{vmin}, {vmax}]")
    if not hi > lo:
        raise GlassReconError(f"colour range needs max > min, got [{vmin}, {vmax}]")
    if not np.isfinite(hi - lo):
        raise GlassReconError(f"colour range [{vmin}, {vmax}] is too wide (max - min overflows)")
    return lo, hi


def colorize(
    values: npt.NDArray[np.floating[Any]],
    *,
    vmin: float,
    vmax: float,
    valid: npt.NDArray[np.bool_] | None = None,
    invert: bool = False,
) -> npt.NDArray[np.uint8]:
    """Colour image of a scalar map (the module's TURBO, low end blue).

    values: (H, W) float, any unit. vmin, vmax: the values shown as the two ends of the
    map (same unit; values outside are clipped). valid: (H, W) bool, pixels to colour
    (default: every finite pixel); other pixels, and non-finite values, are black.
    invert: True maps vmin to red and vmax to blue (for disparity-like values, so that near
    has the same colour as in a depth map). Returns (H, W, 3) uint8 RGB.
    """
    v = np.asarray(values, dtype=np.float64)  # float64: a range of any finite size maps right
    if v.ndim != 2:
        raise GlassReconError(f"colorize: values must be (H, W), got shape {v.shape}")
    lo, hi = _check_range(vmin, vmax)
    ok = np.isfinite(v)
    if valid is not None:
        m = np.asarray(valid, dtype=bool)
        if m.shape != v.shape:
            raise GlassReconError(f"colorize: valid mask {m.shape} differs from values {v.shape}")
        ok &= m
    t = (np.where(ok, v, lo) - lo) * (255.0 / (hi - lo))
    idx = np.clip(np.rint(t), 0, 255).astype(np.uint8)
    if invert:
        idx = np.uint8(255) - idx
    out = _TURBO_RGB[idx]
    out[~ok] = 0
    return out


def colorize_depth(
    depth_m: npt.NDArray[np.floating[Any]],
    *,
    vmin_m: float,
    vmax_m: float,
    invert: bool = False,
) -> npt.NDArray[np.uint8]:
    """Colour image of a depth map (the module's TURBO): near (vmin_m) blue, far (vmax_m) red.

    depth_m: (H, W) float, meters; 0, negative or non-finite = invalid, shown black.
    Returns (H, W, 3) uint8 RGB. ``invert`` as in :func:`colorize`.
    """
    d = np.asarray(depth_m, dtype=np.float32)
    return colorize(d, vmin=vmin_m, vmax=vmax_m, valid=np.isfinite(d) & (d > 0), invert=invert)


def value_range(
    values: npt.NDArray[np.floating[Any]],
    *,
    valid: npt.NDArray[np.bool_] | None = None,
    positive: bool = True,
    percentiles: tuple[float, float] = (1.0, 99.0),
    default: tuple[float, float] = (0.0, 1.0),
) -> tuple[float, float]:
    """A display range (lo, hi) for a scalar map: the given percentiles of its valid values.

    values: (H, W) float, any unit. valid: (H, W) bool, pixels to use (default: all);
    non-finite values, and with ``positive`` (the default, as for depth in meters) values
    <= 0, are always left out. Returns ``default`` when no pixel is valid; widens a flat
    map so that hi > lo always holds. Same unit as ``values``.
    """
    v = np.asarray(values, dtype=np.float64)
    ok = np.isfinite(v)
    if positive:
        ok &= v > 0
    if valid is not None:
        ok &= np.asarray(valid, dtype=bool)
    if not ok.any():
        return (float(default[0]), float(default[1]))
    p_lo, p_hi = percentiles
    if not 0.0 <= p_lo < p_hi <= 100.0:
        raise GlassReconError(f"value_range: percentiles must satisfy 0 <= lo < hi <= 100, got {percentiles}")
    lo, hi = (float(x) for x in np.percentile(v[ok], [p_lo, p_hi]))
    if not hi > lo:
        pad = max(abs(lo) * 1e-3, 1e-6)
        lo, hi = lo - pad, hi + pad
    return (lo, hi)


def colorbar(
    *,
    length: int = 256,
    thickness: int = 16,
    orientation: Literal["horizontal", "vertical"] = "horizontal",
    invert: bool = False,
) -> npt.NDArray[np.uint8]:
    """The colour bar of :func:`colorize`: the low end first (left, or bottom when vertical).

    Returns (thickness, length, 3) uint8 RGB when horizontal, (length, thickness, 3) when
    vertical. Label its ends with the vmin/vmax that were used for the image.
    """
    if not (1 <= length <= 4096 and 1 <= thickness <= 4096):
        raise GlassReconError(f"colorbar: length and thickness must be 1..4096, got {length}, {thickness}")
    ramp = np.linspace(0.0, 1.0, length, dtype=np.float32).reshape(1, length)
    row = colorize(ramp, vmin=0.0, vmax=1.0, invert=invert)  # (1, length, 3)
    bar = np.repeat(row, thickness, axis=0)
    if orientation == "vertical":
        bar = np.ascontiguousarray(np.transpose(bar, (1, 0, 2))[::-1])
    elif orientation != "horizontal":
        raise GlassReconError(f"colorbar: orientation must be horizontal or vertical, got {orientation!r}")
    return bar


def instance_colors(count: int) -> npt.NDArray[np.uint8]:
    """(count + 1, 3) uint8 RGB: row 0 black (background), rows 1..count distinct colours
    (golden-ratio hues), the same for the same id in every image."""
    n = max(int(count), 0)
    hues = (np.arange(n + 1, dtype=np.float64) * 0.618033988749895) % 1.0
    hsv = np.stack([hues * 180.0, np.full(n + 1, 200.0), np.full(n + 1, 255.0)], axis=-1)
    rgb = cv2.cvtColor(hsv.astype(np.uint8).reshape(1, -1, 3), cv2.COLOR_HSV2RGB)[0]
    rgb[0] = 0
    return np.ascontiguousarray(rgb)


def instance_overlay(
    instances: npt.NDArray[np.integer[Any]], *, alpha: int = 128
) -> npt.NDArray[np.uint8]:
    """RGBA overlay of an instance mask: each id in its :func:`instance_colors` colour with
    opacity ``alpha`` (0..255), background fully transparent.

    instances: (H, W) int ids, 0 = not glass. Returns (H, W, 4) uint8.
    """
    ids = np.asarray(instances)
    if ids.ndim != 2:
        raise GlassReconError(f"instance_overlay: mask must be (H, W), got shape {ids.shape}")
    if not 0 <= int(alpha) <= 255:
        raise GlassReconError(f"instance_overlay: alpha must be 0..255, got {alpha}")
    ids64 = np.clip(ids.astype(np.int64), 0, None)
    lut = instance_colors(int(ids64.max(initial=0)))
    out = np.zeros((*ids.shape, 4), dtype=np.uint8)
    out[..., :3] = lut[ids64]
    out[..., 3] = np.where(ids64 > 0, np.uint8(alpha), np.uint8(0))
    return out
