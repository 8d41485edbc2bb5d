from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from glassrecon_core.errors import GlassReconError
from glassrecon_core.evaluation.colormap import (
    _TURBO_RGB,
    colorbar,
    colorize,
    colorize_depth,
    instance_colors,
    instance_overlay,
    value_range,
)


def _turbo(i: int) -> list[int]:
    """Entry ``i`` (0..255) of the app's map: TURBO from its entry TURBO_START on
    (tests/core/test_colormap_dark_background.py pins the map itself)."""
    return [int(x) for x in _TURBO_RGB[i]]


def test_depth_ends_and_invalid_pixels() -> None:
    d = np.array([[1.0, 3.0, 0.0], [np.nan, -1.0, 2.0]], dtype=np.float32)
    img = colorize_depth(d, vmin_m=1.0, vmax_m=3.0)
    assert img.shape == (2, 3, 3) and img.dtype == np.uint8
    assert img[0, 0].tolist() == _turbo(0)  # near: blue end
    assert img[0, 1].tolist() == _turbo(255)  # far: red end
    assert img[1, 2].tolist() == _turbo(128)  # midpoint (127.5 rounds to 128)
    for r, c in [(0, 2), (1, 0), (1, 1)]:
        assert img[r, c].tolist() == [0, 0, 0]


def test_values_outside_the_range_are_clipped() -> None:
    d = np.array([[0.5, 10.0]], dtype=np.float32)
    img = colorize_depth(d, vmin_m=1.0, vmax_m=2.0)
    assert img[0, 0].tolist() == _turbo(0) and img[0, 1].tolist() == _turbo(255)


def test_invert_swaps_the_ends() -> None:
    v = np.array([[1.0, 2.0]], dtype=np.float32)
    img = colorize(v, vmin=1.0, vmax=2.0, invert=True)
    assert img[0, 0].tolist() == _turbo(255) and img[0, 1].tolist() == _turbo(0)


def test_explicit_valid_mask_keeps_zero_values() -> None:
    err = np.array([[0.0, 0.2]], dtype=np.float32)
    img = colorize(err, vmin=0.0, vmax=0.2, valid=np.array([[True, False]]))
    assert img[0, 0].tolist() == _turbo(0) and img[0, 1].tolist() == [0, 0, 0]


@pytest.mark.parametrize("lo,hi", [(1.0, 1.0), (2.0, 1.0), (float("nan"), 1.0), (0.0, float("inf"))])
def test_bad_range_raises(lo: float, hi: float) -> None:
    with pytest.raises(GlassReconError, match="range"):
        colorize_depth(np.ones((2, 2), np.float32), vmin_m=lo, vmax_m=hi)


def test_value_range_percentiles_and_fallbacks() -> None:
    d = np.zeros((10, 10), np.float32)
    assert value_range(d) == (0.0, 1.0)
    d[:5] = 2.0
    lo, hi = value_range(d)
    assert lo < 2.0 < hi and hi - lo < 0.01
    d = np.linspace(1.0, 5.0, 100, dtype=np.float32).reshape(10, 10)
    lo, hi = value_range(d, percentiles=(0.0, 100.0))
    assert lo == pytest.approx(1.0) and hi == pytest.approx(5.0)
    rel = np.array([[-2.0, 0.0, 2.0, np.nan]], dtype=np.float32)
    assert value_range(rel, positive=False, percentiles=(0.0, 100.0)) == (-2.0, 2.0)
    assert value_range(rel, valid=np.array([[True, True, False, True]]), positive=False,
                       percentiles=(0.0, 100.0)) == (-2.0, 0.0)


@settings(max_examples=40, deadline=None)
@given(
    arrays(np.float32, (6, 7), elements=st.floats(-5, 50, width=32) | st.just(float("nan"))),
    st.floats(0.0, 10.0),
    st.floats(0.01, 20.0),
)
def test_colorize_never_fails_and_blacks_out_invalid(d: np.ndarray, lo: float, width: float) -> None:
    img = colorize_depth(d, vmin_m=lo, vmax_m=lo + width)
    assert img.shape == (6, 7, 3) and img.dtype == np.uint8
    bad = ~(np.isfinite(d) & (d > 0))
    assert not img[bad].any()


def test_colorbar_shapes_and_direction() -> None:
    bar = colorbar(length=50, thickness=4)
    assert bar.shape == (4, 50, 3)
    assert bar[0, 0].tolist() == _turbo(0) and bar[0, -1].tolist() == _turbo(255)
    vert = colorbar(length=50, thickness=4, orientation="vertical")
    assert vert.shape == (50, 4, 3)
    assert vert[-1, 0].tolist() == _turbo(0) and vert[0, 0].tolist() == _turbo(255)
    with pytest.raises(GlassReconError):
        colorbar(length=0)


def test_instance_overlay_colours_are_stable_and_distinct() -> None:
    ids = np.array([[0, 1], [2, 3]], dtype=np.int32)
    ov = instance_overlay(ids, alpha=100)
    assert ov.shape == (2, 2, 4)
    assert ov[0, 0].tolist() == [0, 0, 0, 0]
    assert (ov[..., 3] == np.array([[0, 100], [100, 100]])).all()
    colours = {tuple(ov[r, c, :3]) for r, c in [(0, 1), (1, 0), (1, 1)]}
    assert len(colours) == 3
    assert (instance_colors(5)[:4] == instance_colors(3)).all()


def test_colorize_maps_huge_finite_ranges_right() -> None:
    """Ranges beyond float32 (min/max ~1e300 from a query) map by value, not to garbage."""
    v = np.array([[0.0, 5e299, 1e300, 2.0]])
    out = colorize(v, vmin=-1e300, vmax=1e300)
    np.testing.assert_array_equal(out[0, 0], _TURBO_RGB[128])  # the middle of the range
    np.testing.assert_array_equal(out[0, 1], _TURBO_RGB[191])
    np.testing.assert_array_equal(out[0, 2], _TURBO_RGB[255])
    np.testing.assert_array_equal(out[0, 3], _TURBO_RGB[128])
    with pytest.raises(GlassReconError, match="too wide"):
        colorize(v, vmin=-1.7e308, vmax=1.7e308)
