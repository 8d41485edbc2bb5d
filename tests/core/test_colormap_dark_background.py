"""The app's colour map (glassrecon_core.evaluation.colormap, used by every page's depth and
error images, their colour bars, and the 3D view's error and uncertainty colours) shows its
low end on the 3D view's dark background and still reads blue -> red (that the pages and
the 3D view use it alike: tests/app/test_viewer_scene_colours.py).

Contrast is WCAG 2's: (L1 + 0.05) / (L2 + 0.05) of the relative luminances
L = 0.2126 R + 0.7152 G + 0.0722 B of the linearised sRGB channels.
"""

from __future__ import annotations

import colorsys

import cv2
import numpy as np
import numpy.typing as npt

from glassrecon_core.evaluation.colormap import _TURBO_RGB
from glassrecon_core.pointcloud import error_colors

#: viser 1.1.1's 3D background in dark mode (its client's App.tsx: Mantine's dark[9],
#: #141414); measured (20, 20, 20) in artifacts/screenshots/viewer-*.png.
VISER_DARK_BACKGROUND = (20, 20, 20)


def relative_luminance(rgb: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """WCAG relative luminance of uint8 sRGB colours (..., 3) -> (...,) in 0..1."""
    c = np.asarray(rgb, dtype=np.float64) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return np.asarray(lin @ np.array([0.2126, 0.7152, 0.0722]))


def contrast(a: npt.ArrayLike, b: npt.ArrayLike) -> float:
    """WCAG contrast ratio (1..21) of two uint8 sRGB colours."""
    la, lb = float(relative_luminance(a)), float(relative_luminance(b))
    return (max(la, lb) + 0.05) / (min(la, lb) + 0.05)


def hue_deg(rgb: npt.ArrayLike) -> float:
    r, g, b = (float(x) / 255.0 for x in np.asarray(rgb)[:3])
    return 360.0 * colorsys.rgb_to_hsv(r, g, b)[0]


def test_the_lowest_colour_shows_on_the_dark_3d_view() -> None:
    low = _TURBO_RGB[0]
    assert contrast(low, VISER_DARK_BACKGROUND) >= 3.0, (low.tolist(), contrast(low, VISER_DARK_BACKGROUND))
    # the 3D view's colour of a zero error and of the smallest uncertainty, the same colour
    zero = error_colors(np.array([0.0], np.float32), vmax_m=0.1)[0]
    assert contrast(zero, VISER_DARK_BACKGROUND) >= 3.0, zero.tolist()
    # every colour of the map, not only its first: the map has no darker stretch elsewhere
    # at its low end (its dark red top, TURBO's own, is left as it is: contrast ~1.6)
    lows = [contrast(c, VISER_DARK_BACKGROUND) for c in _TURBO_RGB[:128]]
    assert min(lows) >= 3.0, min(lows)


def test_the_map_still_reads_low_blue_to_high_red_in_hue_order() -> None:
    """Documented order (colormap's docstring): hue blue -> cyan -> green -> yellow ->
    orange -> red, never back; the low end a blue, the top TURBO's dark red."""
    from glassrecon_core.evaluation.colormap import TURBO_START

    hues = np.array([hue_deg(c) for c in _TURBO_RGB])
    assert 200.0 <= hues[0] <= 250.0, hues[0]  # a blue: reads as the cool, low end
    assert hues[-1] <= 10.0, hues[-1]  # red
    assert (np.diff(hues) <= 0.5).all(), np.flatnonzero(np.diff(hues) > 0.5)
    # 256 distinct colours: the pages turn colours back into values (static/js/depth.js)
    assert len({tuple(int(x) for x in c) for c in _TURBO_RGB}) == 256
    # TURBO itself from entry TURBO_START to its end
    turbo = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[None], cv2.COLORMAP_TURBO)[0, :, ::-1]
    assert _TURBO_RGB[0].tolist() == turbo[TURBO_START].tolist()
    assert _TURBO_RGB[-1].tolist() == turbo[255].tolist() == [122, 4, 3]
    # its luminance rises to the green-yellow middle, then falls: documented, not monotonic
    lum = relative_luminance(_TURBO_RGB)
    peak = int(np.argmax(lum))
    assert 64 < peak < 192
    step = np.diff(lum)  # 8-bit rounding makes a step of ~0.001 back (at entry 59) now and then
    assert (step[:peak - 8] > -0.002).all() and lum[peak - 8] > lum[0] + 0.4
    assert (step[peak + 8:] < 0.002).all() and lum[peak + 8] > lum[-1] + 0.4


def test_the_nav_pages_css_colour_bar_follows_the_map() -> None:
    """static/css/nav.css draws the nav page's depth and uncertainty colour bars as a CSS
    gradient (the pictures beside them come from the map): its stops must be the map's
    colours at their positions, or the bar says another colour than the picture."""
    import re
    from pathlib import Path

    css = (Path(__file__).resolve().parents[2] / "static/css/nav.css").read_text()
    block = re.search(r"\.cbar \{[^}]*linear-gradient\(to right,(.*?)\);", css, re.S)
    assert block, "no .cbar gradient in nav.css"
    stops = re.findall(r"rgb\((\d+),\s*(\d+),\s*(\d+)\)\s+([\d.]+)%", block.group(1))
    assert len(stops) >= 5
    lut = _TURBO_RGB
    for r, g, b, pct in stops:
        want = lut[int(round(float(pct) / 100 * (len(lut) - 1)))]
        got = np.array([int(r), int(g), int(b)])
        assert np.abs(got - want.astype(int)).max() <= 2, (pct, got, want)
