"""glassrecon_core.conventions: the shared rules, and that every package follows the one
written there (sensor validity, GT validity, NaN in JSON, ray-plane depth, back-projection)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from glassrecon_core import tolerances as tol
from glassrecon_core.alignment import AlignDiagnostics, valid_pixels
from glassrecon_core.camera import Intrinsics, backproject, backproject_pixels, pixel_rays
from glassrecon_core.conventions import SPACES, finite_or_none, gt_valid, sensor_valid
from glassrecon_core.errors import GlassReconError
from glassrecon_core.evaluation.errormap import relative_error
from glassrecon_core.evaluation.metrics import DepthMetrics, depth_metrics
from glassrecon_core.planes import Plane
from glassrecon_core.pointcloud import depth_cloud, depth_to_point_cloud, grid_select
from glassrecon_core.rays import ray_plane_depth
from glassrecon_core.synthetic import SceneConfig, generate_sample

EDGE = np.array([0.0, tol.DEPTH_VALID_MIN_M, 0.0100001, 1.0, 99.99, tol.DEPTH_VALID_MAX_M, 150.0,
                 np.nan, np.inf, -np.inf, -1.0])


def test_sensor_valid_is_the_open_interval() -> None:
    want = [False, False, True, True, True, False, False, False, False, False, False]
    assert sensor_valid(EDGE).tolist() == want
    assert sensor_valid(EDGE.reshape(1, -1)).shape == (1, EDGE.size)


def test_gt_valid_is_finite_and_positive() -> None:
    g = np.array([0.0, tol.GT_VALID_MIN_M, 2e-6, 3.0, np.nan, np.inf, -1.0])
    assert gt_valid(g).tolist() == [False, False, True, True, False, False, False]


def test_finite_or_none() -> None:
    assert finite_or_none(None) is None
    assert finite_or_none(float("nan")) is None
    assert finite_or_none(np.float32(np.inf)) is None
    assert finite_or_none(-math.inf) is None
    v = finite_or_none(np.float32(0.5))
    assert v == 0.5 and type(v) is float
    assert finite_or_none(3) == 3.0
    assert SPACES == ("depth", "disparity")


def test_alignment_uses_the_sensor_rule() -> None:
    raw = np.tile(EDGE.astype(np.float32), (2, 1))
    prior = np.ones_like(raw)
    np.testing.assert_array_equal(valid_pixels(prior, raw), sensor_valid(raw))


def test_metrics_and_error_maps_use_the_gt_rule() -> None:
    gt = np.array([[0.0, 1e-7, 2.0, np.nan, 4.0]], dtype=np.float32)
    pred = np.full_like(gt, 2.0)
    assert depth_metrics(pred, gt).n == int(gt_valid(gt).sum()) == 2
    np.testing.assert_array_equal(relative_error(pred, gt).valid, gt_valid(gt))


def test_json_forms_write_missing_numbers_as_null() -> None:
    assert DepthMetrics(float("nan"), float("inf"), 0).to_json() == {"absrel": None, "delta1": None, "n": 0}
    d = AlignDiagnostics(n_valid=3).to_json()
    assert d["score"] is None and d["inlier_fraction"] is None and d["n_valid"] == 3


def test_wrong_shapes_raise_the_projects_errors() -> None:
    intr = Intrinsics(fx=50.0, fy=50.0, cx=15.5, cy=11.5, width=32, height=24)
    plane = Plane(np.array([0.0, 0.0, -1.0]), 2.0)
    with pytest.raises(GlassReconError, match="ray_plane_depth"):
        ray_plane_depth(intr, plane, mask=np.ones((3, 3), bool))
    with pytest.raises(GlassReconError, match="pixel_rays"):
        pixel_rays(intr, [1.0], None)
    with pytest.raises(GlassReconError, match="pixel_rays"):
        pixel_rays(intr, [1.0, 2.0], [1.0])
    with pytest.raises(GlassReconError, match="backproject_pixels"):
        backproject_pixels(intr, [1.0], [1.0], [1.0, 2.0])
    with pytest.raises(GlassReconError, match="backproject"):
        backproject(np.ones((3, 3), np.float32), intr)
    with pytest.raises(GlassReconError, match="depth_metrics"):
        depth_metrics(np.ones((2, 2)), np.ones((3, 3)))
    with pytest.raises(GlassReconError, match="depth_metrics"):
        depth_metrics(np.ones((2, 2)), np.ones((2, 2)), region=np.ones((3, 3)))


def test_synthetic_ground_truth_is_the_ray_plane_depth() -> None:
    s = generate_sample(5, config=SceneConfig(width=96, height=72, n_panes=2))
    gt = s.sample.gt_depth_m
    assert gt is not None
    for p in s.panes:
        g = s.sample.mask == p.mask_id
        want = ray_plane_depth(s.sample.intrinsics, Plane(p.normal, p.offset), mask=g)
        np.testing.assert_array_equal(gt[g], want[g])  # the same function, bit for bit
    off = s.sample.mask == 0
    np.testing.assert_array_equal(gt[off], s.sample.depth_m[off])


def test_one_back_projection_for_ply_and_3d_view() -> None:
    intr = Intrinsics(fx=50.0, fy=50.0, cx=15.5, cy=11.5, width=32, height=24)
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 3.0, intr.shape).astype(np.float32)
    depth[rng.random(intr.shape) < 0.2] = 0.0
    rgb = rng.integers(0, 255, (*intr.shape, 3), dtype=np.uint8)
    pts, cols = depth_to_point_cloud(depth, intr, rgb=rgb, stride=3)
    cloud = depth_cloud(depth, intr, select=grid_select(np.ones(intr.shape, bool), stride=3), rgb=rgb)
    np.testing.assert_array_equal(pts, cloud.points_m)
    np.testing.assert_array_equal(cols, cloud.rgb)
    full, valid = backproject(depth, intr)
    keep = grid_select(valid, stride=3)
    np.testing.assert_array_equal(pts, full[keep])
    with pytest.raises(GlassReconError, match="stride"):
        depth_to_point_cloud(depth, intr, stride=0)
