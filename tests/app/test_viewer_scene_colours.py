"""The pages and the 3D view colour errors and uncertainty with one map: every page's colour
bar (GET /api/colorbar.png, colormap.colorbar: what static/js/colorbar.js draws and
static/js/depth.js decodes), the error and uncertainty PNGs (colormap.colorize) and the 3D
view's points (app/viewer/scene.py ``_colours`` -> pointcloud.error_colors).
"""

from __future__ import annotations

import numpy as np

from app.viewer.scene import CloudLayer, ViewOptions, _colours
from glassrecon_core.evaluation.colormap import colorbar, colorize
from glassrecon_core.pointcloud import Cloud, error_colors


def test_the_pages_colour_bar_and_the_3d_view_use_the_same_colours() -> None:
    """GET /api/colorbar.png (colormap.colorbar) is what every page's legend draws and
    decodes (static/js/depth.js turboLut, static/js/colorbar.js); the 3D view colours its
    points with error_colors (app/viewer/scene.py _colours)."""
    bar = colorbar(length=256, thickness=1)[0]
    vmax = 0.1
    errors = np.linspace(0.0, vmax, 256, dtype=np.float64).astype(np.float32)
    np.testing.assert_array_equal(error_colors(errors, vmax_m=vmax), bar)
    np.testing.assert_array_equal(
        colorize(errors[None, :], vmin=0.0, vmax=vmax)[0], bar)  # the pages' error and uncertainty PNGs
    # the 3D view's two error-like modes go through the same map
    n = 256
    cloud = Cloud(points_m=np.zeros((n, 3), np.float32), rgb=np.zeros((n, 3), np.uint8),
                  error_m=errors, pixels=np.stack([np.arange(n), np.zeros(n)], axis=1).astype(np.int32))
    layer = CloudLayer(name="raw", label="raw sensor", cloud=cloud)
    np.testing.assert_array_equal(_colours(layer, ViewOptions(color_mode="error", error_max_m=vmax)), bar)
    sigma = np.where(errors > 0, errors, np.float32(1e-6))[None, :]  # (1, 256) map, every pixel > 0
    got = _colours(layer, ViewOptions(color_mode="uncertainty", error_max_m=vmax), sigma)
    np.testing.assert_array_equal(got, bar)
