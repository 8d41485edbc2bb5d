from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glassrecon_core.annotation import Annotation, InstanceAnnotation
from glassrecon_core.camera import Intrinsics
from glassrecon_core.groundtruth import build_ground_truth, fit_instance, point_depths
from glassrecon_core.matching import instance_ids
from tests.scenes import CX, CY, FX, FY, H, W, make_scene

K = Intrinsics(FX, FY, CX, CY, W, H)


def _absrel_on(mask: np.ndarray, pred: np.ndarray, true: np.ndarray) -> float:
    return float(np.mean(np.abs(pred[mask] - true[mask]) / true[mask]))


def test_point_depth_is_a_robust_median_ignoring_glass_and_holes() -> None:
    d = np.full((9, 9), 2.0, np.float32)
    d[4, 4] = 9.0  # outlier under the click
    d[3, 3] = 0.0  # hole
    glass = np.zeros((9, 9), bool)
    glass[:, 6:] = True
    d[:, 6:] = 7.0  # see-through glass next to the click
    got = point_depths(d, [[5, 4], [100, 1], [-1, 0]], window_px=2, exclude=glass)
    assert got.tolist() == [2.0, 0.0, 0.0]
    assert point_depths(np.zeros((5, 5)), [[2, 2]]).tolist() == [0.0]


def test_ground_truth_reproduces_true_glass_depth() -> None:
    sc = make_scene(seed=3)
    ids = instance_ids(sc.mask)
    ann = Annotation(tuple(InstanceAnnotation(None, np.array(c, float)) for c in sc.clicks))
    gt = build_ground_truth(sc.sensor_m.astype(np.float32), ids, K, ann)
    glass = ids > 0
    assert _absrel_on(glass, gt.gt_depth_m, sc.true_glass_m) < 0.005
    assert all(f.ok for f in gt.instances)
    assert {f.mask_id for f in gt.instances} == {1, 2}
    # outside glass: the sensor depth, unchanged
    off = ~glass
    np.testing.assert_array_equal(gt.gt_depth_m[off], sc.sensor_m.astype(np.float32)[off])
    for f in gt.instances:
        assert f.rms_m is not None and f.rms_m < 0.01
        assert f.border_jump_m is not None and f.border_jump_m < 0.01
        assert f.hull_ratio is not None and f.hull_ratio > 0.6


def test_unannotated_glass_is_excluded_but_completed_keeps_the_sensor() -> None:
    sc = make_scene(seed=1)
    ids = instance_ids(sc.mask)
    ann = Annotation((InstanceAnnotation(1, np.array(sc.clicks[0], float)),))
    gt = build_ground_truth(sc.sensor_m.astype(np.float32), ids, K, ann)
    assert np.all(gt.gt_depth_m[ids == 2] == 0)
    np.testing.assert_array_equal(
        gt.completed_depth_m[ids == 2],
        np.where(sc.sensor_m > 0.01, sc.sensor_m, 0).astype(np.float32)[ids == 2],
    )
    assert np.all(gt.gt_depth_m[ids == 1] > 0)


def test_bad_clicks_give_warnings_not_exceptions() -> None:
    sc = make_scene()
    ids = instance_ids(sc.mask)
    d = sc.sensor_m.astype(np.float32)
    v0, v1, u0, u1 = sc.pane_boxes[0]
    two = fit_instance(d, ids, K, sc.clicks[0][:2], mask_id=1)
    assert not two.ok and "too_few_points" in [w.code for w in two.warnings]
    line = fit_instance(d, ids, K, [[u0 - 3, v0 - 3], [u0 + 20, v0 - 3], [u0 + 40, v0 - 3]], mask_id=1)
    assert "collinear" in {w.code for w in line.warnings} and line.plane is None
    inside = fit_instance(d, ids, K, [*sc.clicks[0], [u0 + 10, v0 + 10]], mask_id=1)
    assert inside.usable and not inside.ok  # the plane is used, the verdict names the point
    assert [(w.code, w.point_index) for w in inside.warnings] == [("inside_glass", 6)]
    assert np.isnan(inside.residuals_m[6])
    outside = fit_instance(d, ids, K, [*sc.clicks[0], [5000, 3]], mask_id=1)
    assert ("outside_image", 6) in [(w.code, w.point_index) for w in outside.warnings]
    wrong = fit_instance(d, ids, K, sc.clicks[0], mask_id=2)
    assert "mask_mismatch" in {w.code for w in wrong.warnings}
    assert wrong.matched_id == 1 and wrong.mask_id == 2
    missing = fit_instance(d, ids, K, sc.clicks[0], mask_id=9)
    assert "no_instance" in {w.code for w in missing.warnings} and not missing.ok
    hole = d.copy()
    u, v = sc.clicks[0][0]
    hole[v - 3 : v + 4, u - 3 : u + 4] = 0
    nodepth = fit_instance(hole, ids, K, sc.clicks[0], mask_id=1)
    assert ("no_depth", 0) in [(w.code, w.point_index) for w in nodepth.warnings]


def test_json_diagnostics_have_no_nan() -> None:
    sc = make_scene()
    ids = instance_ids(sc.mask)
    f = fit_instance(sc.sensor_m.astype(np.float32), ids, K, [*sc.clicks[0], [5000, 3]], mask_id=1)
    j = f.to_json()
    assert j["residuals_m"][-1] is None and j["ok"] is False  # outside_image: not ok
    assert j["residual_limits_m"][-1] is None and all(x > 0 for x in j["residual_limits_m"][:-1])
    assert j["plane"]["offset"] > 0


def test_shapes_must_agree() -> None:
    with pytest.raises(ValueError, match="same"):
        build_ground_truth(np.zeros((3, 3), np.float32), np.zeros((3, 3), np.int32), K, Annotation(()))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ground_truth_from_a_synthetic_scenes_own_frame_clicks(seed: int) -> None:
    from glassrecon_core.synthetic import SceneConfig, generate_sample

    syn = generate_sample(seed, config=SceneConfig(width=320, height=240))
    s = syn.sample
    assert s.annotation is not None
    gt = build_ground_truth(s.depth_m, s.mask, s.intrinsics, s.annotation)
    glass = s.mask > 0
    assert glass.any()
    assert all(f.ok for f in gt.instances)
    assert _absrel_on(glass, gt.gt_depth_m, syn.true_depth_m) < 0.005


def test_windowed_fit_equals_the_full_image_fit() -> None:
    from glassrecon_core.matching import instance_stats

    sc = make_scene(seed=2)
    ids = instance_ids(sc.mask)
    boxes = {st.mask_id: st.bbox for st in instance_stats(ids)}
    d = sc.sensor_m.astype(np.float32)
    for mid, clicks in ((1, sc.clicks[0]), (2, sc.clicks[1]), (None, sc.clicks[1])):
        full = fit_instance(d, ids, K, clicks, mask_id=mid)
        win = fit_instance(d, ids, K, clicks, mask_id=mid, boxes=boxes, max_window_fraction=1.0)
        assert win.mask_id == full.mask_id and win.matched_id == full.matched_id
        assert win.plane is not None and full.plane is not None
        np.testing.assert_allclose(win.plane.normal, full.plane.normal, atol=1e-9)
        np.testing.assert_allclose(win.residuals_m, full.residuals_m, atol=1e-9)
        np.testing.assert_array_equal(win.points_uv, full.points_uv)
        assert win.hull_ratio == pytest.approx(full.hull_ratio)
        assert win.border_jump_m == pytest.approx(full.border_jump_m)


@pytest.mark.parametrize("shift", [0.5, -0.5, 0.4999])
def test_windowed_fit_equals_the_full_fit_for_fractional_clicks(shift: float) -> None:
    # Clicks at half pixels: rounding them after the window shift (by an odd x0/y0) read
    # the neighbouring pixel, so live feedback and the final GT fitted different planes.
    from glassrecon_core.matching import instance_stats

    sc = make_scene(seed=2)
    ids = instance_ids(sc.mask)
    boxes = {st.mask_id: st.bbox for st in instance_stats(ids)}
    d = sc.sensor_m.astype(np.float32)
    clicks = np.array(sc.clicks[1], float) + shift
    full = fit_instance(d, ids, K, clicks, mask_id=2)
    win = fit_instance(d, ids, K, clicks, mask_id=2, boxes=boxes, max_window_fraction=1.0)
    assert full.plane is not None and win.plane is not None
    np.testing.assert_array_equal(win.point_depths_m, full.point_depths_m)
    np.testing.assert_allclose(win.plane.normal, full.plane.normal, atol=1e-12)
    np.testing.assert_array_equal(win.points_uv, clicks)  # the clicks as given


def test_fit_instance_refuses_mismatched_shapes() -> None:
    from glassrecon_core.errors import DegenerateGeometryError

    sc = make_scene()
    ids = instance_ids(sc.mask)
    d = sc.sensor_m.astype(np.float32)
    with pytest.raises(DegenerateGeometryError, match=r"fit_instance: depth \(100, 320\)"):
        fit_instance(d[:100], ids, K, sc.clicks[0])
    with pytest.raises(DegenerateGeometryError, match="intrinsics"):
        fit_instance(d, ids, Intrinsics(FX, FY, CX, CY, 2 * W, 2 * H), sc.clicks[0])
    with pytest.raises(DegenerateGeometryError, match="mask"):
        fit_instance(d, ids.ravel(), K, sc.clicks[0])


def test_a_plane_seen_edge_on_warns_where_it_gives_no_or_far_depth() -> None:
    # A wall at x = 1 m, parallel to the optical axis: pane pixels just right of the
    # principal point get depths beyond 100 m, those left of it none at all. Before, the
    # fit was "ok" without a word while part of the pane silently got no GT.
    from glassrecon_core.camera import pixel_rays

    k = Intrinsics(300.0, 300.0, 160.0, 120.0, 320, 240)
    x = pixel_rays(k)[..., 0]
    wall = np.where(x > 1e-9, 1.0 / np.maximum(x, 1e-9), 0.0)
    depth = np.where(wall < 90, wall, 0).astype(np.float32)
    ids = np.zeros((240, 320), np.int32)
    ids[80:160, 157:205] = 1
    depth[ids > 0] = 0
    clicks = [[165, 70], [210, 70], [210, 170], [165, 170]]
    gt = build_ground_truth(depth, ids, k, Annotation((InstanceAnnotation(1, np.array(clicks, float)),)))
    f = gt.instances[0]
    assert f.usable and not f.ok
    codes = {w.code for w in f.warnings}
    assert {"plane_misses_pane", "plane_too_far"} <= codes
    z = gt.gt_depth_m[ids == 1]
    assert np.isfinite(z).all() and (z >= 0).all() and (z == 0).any()
    # the same clicks on a pane away from the principal point: no such warning
    ids2 = np.zeros((240, 320), np.int32)
    ids2[80:160, 175:205] = 1
    f2 = fit_instance(np.where(ids2 > 0, 0, depth), ids2, k, clicks, mask_id=1)
    assert f2.ok and not {"plane_misses_pane", "plane_too_far"} & {w.code for w in f2.warnings}


@settings(max_examples=40, deadline=None)
@given(
    tilt=st.floats(-1.2, 1.2), yaw=st.floats(-1.2, 1.2), dist=st.floats(0.5, 8.0),
    box=st.tuples(st.integers(10, 150), st.integers(10, 100), st.integers(3, 140), st.integers(1, 120)),
    renumber=st.integers(2, 1000),
)
def test_gt_invariants_on_random_planes(
    tilt: float, yaw: float, dist: float, box: tuple[int, int, int, int], renumber: int
) -> None:
    # GT > 0 and finite where written, 0 on glass without depth; every written pane pixel
    # lies on the fitted plane; unit normal, offset >= 0; the same GT whatever the id.
    from glassrecon_core.camera import backproject_pixels, pixel_rays

    n = np.array([np.sin(yaw), np.sin(tilt), -np.cos(yaw) * np.cos(tilt)])
    n /= np.linalg.norm(n)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = -dist / (pixel_rays(K) @ n)
    depth = np.where((z > 0.05) & (z < 50), z, 0).astype(np.float32)
    u0, v0, bw, bh = box
    u1, v1 = min(u0 + bw, W - 12), min(v0 + bh, H - 12)
    ids = np.zeros((H, W), np.int32)
    ids[v0:v1, u0:u1] = 1
    depth[ids > 0] = 0
    clicks = np.array([[u0 - 6, v0 - 6], [u1 + 5, v0 - 6], [u1 + 5, v1 + 5], [u0 - 6, v1 + 5]], float)
    ann = Annotation((InstanceAnnotation(None, clicks),))
    gt = build_ground_truth(depth, ids, K, ann)
    g = gt.gt_depth_m
    assert np.isfinite(g).all() and (g >= 0).all()
    f = gt.instances[0]
    if f.plane is not None:
        assert abs(np.linalg.norm(f.plane.normal) - 1) < 1e-12 and f.plane.offset >= 0
    if f.usable:
        vv, uu = np.nonzero((ids == 1) & (g > 0))
        p = backproject_pixels(K, uu, vv, g[vv, uu].astype(np.float64))
        tol_m = 1e-6 * np.maximum(1.0, p[:, 2])  # float32 rounding of the depth
        assert np.all(np.abs(f.plane.signed_distance(p)) <= tol_m * 10)
    ids2 = np.where(ids > 0, renumber, 0).astype(np.int32)
    gt2 = build_ground_truth(depth, ids2, K, ann)
    np.testing.assert_array_equal(gt2.gt_depth_m, g)


def test_hostile_fit_inputs_raise_glassrecon_errors() -> None:
    # each raised a bare numpy ValueError, or (uint16 depth, window_px=-1) silently
    # gave no depth at all
    from glassrecon_core.errors import DegenerateGeometryError, GlassReconError

    sc = make_scene()
    ids = instance_ids(sc.mask)
    d = sc.sensor_m.astype(np.float32)
    with pytest.raises(DegenerateGeometryError, match=r"fit_instance: points must be \(N, 2\)"):
        fit_instance(d, ids, K, [[1, 2, 3]] * 3)
    with pytest.raises(DegenerateGeometryError, match="fit_instance: points must be numbers"):
        fit_instance(d, ids, K, [["a", "b"]] * 3)
    with pytest.raises(GlassReconError, match="fit_instance: ring_px must be an integer >= 1"):
        fit_instance(d, ids, K, sc.clicks[0], ring_px=-1)
    with pytest.raises(GlassReconError, match="fit_instance: window_px must be an integer >= 0"):
        fit_instance(d, ids, K, sc.clicks[0], window_px=-1)
    with pytest.raises(DegenerateGeometryError, match="ground truth: depth must be float meters"):
        build_ground_truth((d * 1000).astype(np.uint16), ids, K, Annotation(()))
    with pytest.raises(DegenerateGeometryError, match=r"point_depths: depth must be \(H, W\)"):
        point_depths(np.ones(5), [[1, 1]])
    assert fit_instance(d, ids, K, sc.clicks[0][0]).points_uv.shape == (1, 2)  # one [u, v]


# ---- the plane verdict (issue 22): ok only when the plane is plausible for this sensor


def _room_fit(points: list[list[int]]):  # noqa: ANN202 - test helper
    from tests.scenes import make_room_scene

    sc = make_room_scene()
    return fit_instance(sc.sensor_m, sc.ids, K, points, mask_id=1)


def _named(fit) -> list[int]:  # noqa: ANN001 - test helper
    return sorted(w.point_index for w in fit.warnings if w.code == "point_off_plane")


def test_frame_clicks_in_the_room_are_ok() -> None:
    from tests.scenes import make_room_scene

    sc = make_room_scene()
    for pts in (sc.frame, sc.frame[::2], sc.frame[1::2]):
        f = _room_fit(pts)
        assert f.ok, [w.message for w in f.warnings]
        assert f.residual_limits_m is not None
        assert np.all(np.abs(f.residuals_m) <= f.residual_limits_m)  # every point "green/amber"


def test_three_of_eight_points_on_the_floor_and_a_cabinet_are_named() -> None:
    # issue 22: 8 frame points of which 3 lie on a cabinet or the floor: RMS ~ 0.2 m, every
    # residual red, and the card said "plane fits" (`warnings: [], ok: true`).
    from tests.scenes import make_room_scene

    sc = make_room_scene()
    f = _room_fit(sc.frame[:5] + sc.floor[:2] + sc.cabinet[:1])
    assert f.usable and not f.ok
    assert f.rms_m is not None and f.rms_m > 0.1
    assert _named(f) == [5, 6, 7]
    msg = next(w.message for w in f.warnings if w.point_index == 5)
    assert msg.startswith("point 6 is ") and " cm off the plane" in msg and "floor" in msg
    off = next(w for w in f.warnings if w.point_index == 5)
    assert off.value_m is not None and off.limit_m is not None and off.value_m > 10 * off.limit_m
    assert "border_jump" in {w.code for w in f.warnings}


def test_one_floor_point_is_named_with_its_distance() -> None:
    from tests.scenes import make_room_scene

    sc = make_room_scene()
    f = _room_fit(sc.frame[::2] + sc.floor[:1])
    assert not f.ok and f.rms_m is not None and f.rms_m > 0.1
    assert _named(f) == [4]
    assert f.to_json()["ok"] is False


def test_a_plane_through_two_floor_points_and_three_frame_points_is_not_ok() -> None:
    # issue 22: RMS 19 mm, residuals 27-33 mm, `ok` without a warning although the page's
    # colour scale called them red. The floor points lie 10 cm in front of the wall.
    from tests.scenes import make_room_scene

    sc = make_room_scene()
    pts = [sc.frame[0], sc.frame[2], sc.frame[4], [110, 187], [210, 187]]
    f = _room_fit(pts)
    assert f.rms_m is not None and 0.015 < f.rms_m < 0.025  # 19.7 mm
    assert not f.ok
    assert _named(f) == [3, 4]  # the frame's ring outvotes the floor points
    assert f.residual_limits_m is not None
    assert np.any(np.abs(f.residuals_m) > f.residual_limits_m)  # red on the page too
    # 5 cm in front of the wall: the least-squares residuals (10-20 mm) stay under the
    # 24 mm the sensor explains at 2.9 m, but against the plane of the frame points the two
    # floor points are 5 cm off: named (and red on the page, which colours named points red)
    near = _room_fit([sc.frame[0], sc.frame[2], sc.frame[4], [110, 186], [210, 186]])
    assert _named(near) == [3, 4] and not near.ok
    assert all(w.value_m > w.limit_m for w in near.warnings if w.code == "point_off_plane")


@pytest.mark.slow
def test_generator_clicks_stay_ok_and_its_two_wrong_planes_do_not() -> None:
    # The demo's correct clicks stay ok; a pane of synthetic sample 11 whose generator clicks
    # give a plane 12 % off the true depth (RMS 46 mm at 4.5 m) is not ok.
    from glassrecon_core.synthetic import SceneConfig, generate_sample

    for seed in (0, 3, 11):
        syn = generate_sample(seed, config=SceneConfig())
        s = syn.sample
        assert s.annotation is not None
        gt = build_ground_truth(s.depth_m, s.mask, s.intrinsics, s.annotation)
        for f in gt.instances:
            region = s.mask == f.mask_id
            err = _absrel_on(region, gt.gt_depth_m, syn.true_depth_m)
            assert f.ok == (err < 0.01), (seed, f.mask_id, err, [w.message for w in f.warnings])
