"""Point budget, error colours and pane polygons (glassrecon_core.pointcloud)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from glassrecon_core.camera import Intrinsics
from glassrecon_core.errors import GlassReconError
from glassrecon_core.evaluation.colormap import colorize
from glassrecon_core.planes import Plane
from glassrecon_core.pointcloud import (
    NO_REFERENCE_RGB,
    budget_stride,
    error_colors,
    grid_select,
    pane_polygon,
)

INTR = Intrinsics(fx=200.0, fy=200.0, cx=79.5, cy=59.5, width=160, height=120)


@settings(max_examples=60, deadline=None)
@given(
    h=st.integers(1, 60),
    w=st.integers(1, 60),
    fill=st.floats(0.0, 1.0),
    budget=st.integers(1, 4000),
    seed=st.integers(0, 2**16),
)
@example(h=6, w=11, fill=0.25, budget=1, seed=0)  # sparse: stride 3 fits, sqrt(n/budget) = 4
def test_budget_stride_is_the_smallest_stride_within_budget(
    h: int, w: int, fill: float, budget: int, seed: int
) -> None:
    valid = np.random.default_rng(seed).random((h, w)) < fill
    s = budget_stride(valid, budget=budget)
    kept = grid_select(valid, stride=s)
    assert s >= 1
    assert kept.sum() <= budget or s >= max(h, w)  # at s >= max(H, W) only pixel (0, 0) is left
    assert not (kept & ~valid).any()
    if s > 1:
        assert grid_select(valid, stride=s - 1).sum() > budget


def test_budget_stride_keeps_everything_under_budget_and_spreads_points() -> None:
    valid = np.ones((480, 640), bool)
    assert budget_stride(valid, budget=500_000) == 1
    s = budget_stride(valid, budget=10_000)
    kept = grid_select(valid, stride=s)
    assert kept.sum() <= 10_000
    rows, cols = np.nonzero(kept)
    # evenly spread: the kept points reach every corner of the image
    assert rows.min() == 0 and cols.min() == 0
    assert rows.max() >= 480 - s and cols.max() >= 640 - s


@pytest.mark.parametrize("bad", [0, -3, 2.5, True, "10"])
def test_budget_and_stride_must_be_positive_integers(bad: object) -> None:
    valid = np.ones((4, 4), bool)
    with pytest.raises(GlassReconError, match="budget"):
        budget_stride(valid, budget=bad)  # type: ignore[arg-type]
    with pytest.raises(GlassReconError, match="stride"):
        grid_select(valid, stride=bad)  # type: ignore[arg-type]


def test_error_colors_ends_of_the_range_and_missing_reference() -> None:
    err = np.array([0.0, 0.05, 0.1, 5.0, np.nan, 0.02], np.float32)
    valid = np.array([True, True, True, True, True, False])
    rgb = error_colors(err, vmax_m=0.1, valid=valid)
    assert rgb.shape == (6, 3) and rgb.dtype == np.uint8
    ramp = colorize(np.array([[0.0, 0.1]], np.float32), vmin=0.0, vmax=0.1)[0]
    np.testing.assert_array_equal(rgb[0], ramp[0])  # 0 m: the blue end
    np.testing.assert_array_equal(rgb[2], ramp[1])  # vmax: the red end
    np.testing.assert_array_equal(rgb[3], ramp[1])  # beyond vmax: clipped to red
    np.testing.assert_array_equal(rgb[4], NO_REFERENCE_RGB)  # NaN
    np.testing.assert_array_equal(rgb[5], NO_REFERENCE_RGB)  # no reference
    assert error_colors(np.zeros(0), vmax_m=1.0).shape == (0, 3)
    with pytest.raises(GlassReconError, match="max > min"):
        error_colors(err, vmax_m=0.0)


def _tilted_plane() -> Plane:
    n = np.array([0.3, -0.1, -1.0])
    return Plane(normal=n, offset=2.0 * float(np.linalg.norm(n)))


def test_pane_polygon_lies_on_the_plane_and_covers_the_pane() -> None:
    plane = _tilted_plane()
    mask = np.zeros((120, 160), bool)
    mask[20:70, 30:110] = True
    poly = pane_polygon(plane, mask, INTR)
    assert not poly.empty
    assert poly.vertices_m.dtype == np.float32 and poly.faces.dtype == np.uint32
    k = poly.vertices_m.shape[0]
    assert k >= 4 and poly.faces.shape == (k - 2, 3)
    np.testing.assert_allclose(plane.signed_distance(poly.vertices_m), 0.0, atol=1e-5)
    edges = poly.edges_m
    assert edges.shape == (k, 2, 3)
    np.testing.assert_array_equal(edges[:, 1], np.roll(edges[:, 0], -1, axis=0))  # closed loop
    # projected back to the image, the polygon is the mask's outer box (pixel edges)
    v = poly.vertices_m.astype(np.float64)
    u_img = INTR.fx * v[:, 0] / v[:, 2] + INTR.cx
    v_img = INTR.fy * v[:, 1] / v[:, 2] + INTR.cy
    np.testing.assert_allclose([u_img.min(), u_img.max()], [29.5, 109.5], atol=1e-3)
    np.testing.assert_allclose([v_img.min(), v_img.max()], [19.5, 69.5], atol=1e-3)


def test_pane_polygon_of_a_convex_blob_is_convex_and_fan_triangulated() -> None:
    vv, uu = np.mgrid[0:120, 0:160]
    mask = (uu - 80) ** 2 / 40**2 + (vv - 60) ** 2 / 25**2 <= 1.0
    poly = pane_polygon(_tilted_plane(), mask, INTR)
    v = poly.vertices_m
    # every triangle of the fan turns the same way (convex polygon, consistent winding)
    normals = np.cross(v[poly.faces[:, 1]] - v[poly.faces[:, 0]], v[poly.faces[:, 2]] - v[poly.faces[:, 0]])
    signs = np.sign(normals @ _tilted_plane().normal)
    assert np.all(signs == signs[0])


def test_pane_polygon_degenerate_cases_are_empty() -> None:
    empty = pane_polygon(_tilted_plane(), np.zeros((120, 160), bool), INTR)
    assert empty.empty and empty.vertices_m.shape == (0, 3) and empty.edges_m.shape == (0, 2, 3)
    behind = Plane(normal=np.array([0.0, 0.0, 1.0]), offset=2.0)  # z = -2: behind the camera
    mask = np.zeros((120, 160), bool)
    mask[10:20, 10:20] = True
    assert pane_polygon(behind, mask, INTR).empty
    with pytest.raises(GlassReconError, match="intrinsics"):
        pane_polygon(_tilted_plane(), np.ones((10, 10), bool), INTR)


def test_depth_cloud_points_colours_and_errors() -> None:
    from glassrecon_core.camera import backproject
    from glassrecon_core.pointcloud import depth_cloud, robust_bounds

    rng = np.random.default_rng(1)
    depth = rng.uniform(1.0, 4.0, (120, 160)).astype(np.float32)
    depth[5, 7] = 0.0  # no reading
    depth[6, 8] = np.nan
    rgb = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
    ref = depth + np.float32(0.25)
    ref[10, 10] = 0.0  # excluded from the reference
    select = grid_select(np.ones((120, 160), bool), stride=1)
    cloud = depth_cloud(depth, INTR, select=select, rgb=rgb, reference_m=ref)
    assert cloud.size == 120 * 160 - 2
    assert cloud.points_m.dtype == np.float32
    pts, _ = backproject(depth, INTR)
    u, v = cloud.pixels[:, 0], cloud.pixels[:, 1]
    np.testing.assert_array_equal(cloud.points_m, pts[v, u])
    np.testing.assert_array_equal(cloud.rgb, rgb[v, u])
    no_ref = (u == 10) & (v == 10)
    assert np.isnan(cloud.error_m[no_ref]).all()
    np.testing.assert_allclose(cloud.error_m[~no_ref], 0.25, atol=1e-5)
    lo, hi = robust_bounds(cloud.points_m)
    assert (lo < hi).all()
    grey = depth_cloud(depth, INTR, select=np.zeros((120, 160), bool))
    assert grey.size == 0 and grey.rgb.shape == (0, 3)
    assert np.all(robust_bounds(grey.points_m)[0] == 0)


@pytest.mark.parametrize("shape", [(4, 5), (4, 5, 1), (4, 5, 3), (4, 5, 4)])
def test_depth_cloud_takes_grey_rgb_and_rgba_images(shape: tuple[int, ...]) -> None:
    # a grey (H, W) image raised IndexError; (H, W, 1) gave (N, 1) colours
    from glassrecon_core.camera import Intrinsics
    from glassrecon_core.pointcloud import depth_cloud

    k = Intrinsics(10.0, 10.0, 2.0, 1.5, 5, 4)
    img = np.full(shape, 77, np.uint8)
    c = depth_cloud(np.ones((4, 5), np.float32), k, select=np.ones((4, 5), bool), rgb=img)
    assert c.rgb.shape == (20, 3) and np.all(c.rgb == 77)


def test_depth_cloud_refuses_an_odd_channel_count() -> None:
    from glassrecon_core.camera import Intrinsics
    from glassrecon_core.errors import GlassReconError
    from glassrecon_core.pointcloud import depth_cloud

    k = Intrinsics(10.0, 10.0, 2.0, 1.5, 5, 4)
    with pytest.raises(GlassReconError, match="depth_cloud: rgb must be"):
        depth_cloud(np.ones((4, 5)), k, select=np.ones((4, 5), bool), rgb=np.zeros((4, 5, 2), np.uint8))
