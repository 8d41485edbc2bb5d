"""Tests of the procedural synthetic dataset generator."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from glassrecon_core.camera import pixel_rays
from glassrecon_core.errors import GlassReconError
from glassrecon_core.io.dataset import list_stems, load_sample, read_prior, read_prior_info
from glassrecon_core.synthetic import (
    COVERAGE_BANDS,
    DEPTH_PRIOR_NAME,
    DISPARITY_PRIOR_NAME,
    SENSOR_MAX_RANGE_M,
    Pane,
    SceneConfig,
    SyntheticSample,
    generate_sample,
    kinect_sigma_m,
    load_truth,
    sample_seed,
    write_synthetic_dataset,
)

SMALL = SceneConfig(width=160, height=120)


def _plane_depth(s: SyntheticSample, pane: Pane) -> np.ndarray:
    rays = pixel_rays(s.sample.intrinsics)
    return -pane.offset / (rays @ pane.normal)


def _local(pane: Pane, p: np.ndarray) -> np.ndarray:
    """(N, 2) coordinates of points p (N, 3) in the pane's own axes, origin at the centre."""
    c = pane.corners_m
    centre = c.mean(axis=0)
    ex = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    ey = (c[3] - c[0]) / np.linalg.norm(c[3] - c[0])
    return np.stack([(p - centre) @ ex, (p - centre) @ ey], axis=1)


def _half_sizes(pane: Pane) -> tuple[float, float]:
    c = pane.corners_m
    return float(np.linalg.norm(c[1] - c[0]) / 2), float(np.linalg.norm(c[3] - c[0]) / 2)


@pytest.fixture(scope="module")
def samples() -> list[SyntheticSample]:
    return [generate_sample(s, config=SMALL) for s in range(6)]


def test_deterministic_same_seed_same_arrays() -> None:
    a = generate_sample(11, config=SMALL)
    b = generate_sample(11, config=SMALL)
    for name in ("rgb", "depth_m", "mask", "gt_depth_m"):
        np.testing.assert_array_equal(getattr(a.sample, name), getattr(b.sample, name))
    np.testing.assert_array_equal(a.prior_depth, b.prior_depth)
    np.testing.assert_array_equal(a.prior_disparity, b.prior_disparity)
    assert a.sample.intrinsics == b.sample.intrinsics
    assert a.prior_scale == b.prior_scale
    c = generate_sample(12, config=SMALL)
    assert not np.array_equal(a.sample.rgb, c.sample.rgb)
    assert not np.array_equal(a.true_depth_m, c.true_depth_m)


def test_shapes_and_dtypes(samples: list[SyntheticSample]) -> None:
    for s in samples:
        sm = s.sample
        assert sm.rgb.shape == (120, 160, 3) and sm.rgb.dtype == np.uint8
        for arr in (sm.depth_m, sm.gt_depth_m, s.true_depth_m, s.behind_depth_m, s.prior_depth,
                    s.prior_disparity):
            assert arr is not None
            assert arr.shape == (120, 160) and arr.dtype == np.float32
            assert np.isfinite(arr).all()
        assert sm.mask.dtype == np.int32
        assert sm.intrinsics.shape == (120, 160)
        assert sm.depth_scale == 4000.0
        assert sorted(p.mask_id for p in s.panes) == sm.instance_ids
        assert [p.mask_id for p in s.panes] == list(range(1, len(s.panes) + 1))
        assert 1 <= len(s.panes) <= 3
        assert (sm.depth_m < SENSOR_MAX_RANGE_M).all()
        assert (s.true_depth_m > 0).all()


def test_mask_ids_in_raster_order(samples: list[SyntheticSample]) -> None:
    for s in samples:
        flat = s.sample.mask.ravel()
        firsts = [int(np.flatnonzero(flat == i)[0]) for i in s.sample.instance_ids]
        assert firsts == sorted(firsts)


def test_pane_geometry_consistent(samples: list[SyntheticSample]) -> None:
    for s in samples:
        for p in s.panes:
            assert abs(np.linalg.norm(p.normal) - 1) < 1e-9
            assert p.offset > 0
            assert p.corners_m.shape == (4, 3)
            np.testing.assert_allclose(p.corners_m @ p.normal + p.offset, 0, atol=1e-9)
            assert (p.corners_m[:, 2] > 0).any()
            # normal faces the camera
            assert float(p.normal @ (-p.corners_m.mean(axis=0))) > 0


def test_gt_on_glass_is_the_pane_plane(samples: list[SyntheticSample]) -> None:
    for s in samples:
        gt = s.sample.gt_depth_m
        assert gt is not None
        for p in s.panes:
            g = s.sample.mask == p.mask_id
            want = _plane_depth(s, p)[g]
            np.testing.assert_allclose(gt[g], want, rtol=1e-5)
            np.testing.assert_allclose(s.true_depth_m[g], want, rtol=1e-5)
        off = s.sample.mask == 0
        np.testing.assert_array_equal(gt[off], s.sample.depth_m[off])


def test_behind_depth(samples: list[SyntheticSample]) -> None:
    for s in samples:
        off = s.sample.mask == 0
        np.testing.assert_array_equal(s.behind_depth_m[off], s.true_depth_m[off])
        g = ~off
        assert (s.behind_depth_m[g] > s.true_depth_m[g]).all()


@pytest.mark.parametrize("noise", [False, True])
def test_see_through_sensor_reads_what_is_behind(noise: bool) -> None:
    cfg = dataclasses.replace(SMALL, failure="see_through", noise=noise, coverage="medium")
    near_total = near_valid = 0
    for seed in range(4):
        s = generate_sample(seed, config=cfg)
        g = s.sample.mask > 0
        d = s.sample.depth_m[g]
        true = s.true_depth_m[g]
        behind = s.behind_depth_m[g]
        v = d > 0
        tol = 5 * kinect_sigma_m(behind[v]) + 1e-3 if noise else 0.5 / 4000 + 1e-6
        assert (d[v] >= true[v] - tol).all()
        assert (np.abs(d[v] - behind[v]) <= tol).all()
        near = behind < SENSOR_MAX_RANGE_M - 0.5
        near_total += int(near.sum())
        near_valid += int((near & v).sum())
        assert all(p.failure == "see_through" for p in s.panes)
    assert near_total > 0
    assert near_valid / near_total > (0.75 if noise else 0.999)


def test_no_return_sensor_is_zero_on_glass() -> None:
    cfg = dataclasses.replace(SMALL, failure="no_return")
    for seed in range(3):
        s = generate_sample(seed, config=cfg)
        g = s.sample.mask > 0
        assert g.any() and s.sample.gt_depth_m is not None
        assert (s.sample.depth_m[g] == 0).all()
        assert (s.sample.gt_depth_m[g] > 0).all()


def test_mixed_has_both_behaviours() -> None:
    cfg = dataclasses.replace(SMALL, failure="mixed", coverage="large", noise=False)
    both = 0
    for seed in range(4):
        s = generate_sample(seed, config=cfg)
        for p in s.panes:
            g = s.sample.mask == p.mask_id
            reachable = s.behind_depth_m[g] < SENSOR_MAX_RANGE_M - 0.5
            d = s.sample.depth_m[g][reachable]
            if d.size >= 100:
                both += int((d == 0).mean() > 0.1 and (d > 0).mean() > 0.1)
    assert both >= 2


def test_annotation_points_on_frame_with_valid_depth(samples: list[SyntheticSample]) -> None:
    for s in samples:
        sm = s.sample
        assert sm.annotation is not None
        assert len(sm.annotation.instances) == len(s.panes)
        for p in s.panes:
            inst = sm.annotation.for_mask(p.mask_id)
            assert inst is not None
            pts = inst.points
            assert 4 <= len(pts) <= 8
            assert np.array_equal(pts, np.round(pts))
            u, v = pts[:, 0].astype(int), pts[:, 1].astype(int)
            assert ((u >= 0) & (u < 160) & (v >= 0) & (v < 120)).all()
            assert len({(a, b) for a, b in zip(u, v, strict=True)}) == len(u)
            assert (sm.mask[v, u] == 0).all()  # frame, not glass
            z = sm.depth_m[v, u]
            assert (z > 0).all()
            rays = pixel_rays(sm.intrinsics, u, v)
            # exactly on the pane plane (true depth), within noise (sensor depth)
            true_pts = rays * s.true_depth_m[v, u][:, None]
            np.testing.assert_allclose(true_pts @ p.normal + p.offset, 0, atol=1e-4)
            sensor_pts = rays * z[:, None].astype(np.float64)
            dist = np.abs(sensor_pts @ p.normal + p.offset)
            assert (dist <= 5 * kinect_sigma_m(z) + 1e-3).all()
            # in the frame band around the glass rectangle, on at least 3 sides
            xy = _local(p, true_pts)
            a, b = _half_sizes(p)
            outside = (np.abs(xy[:, 0]) >= a - 1e-6) | (np.abs(xy[:, 1]) >= b - 1e-6)
            assert outside.all()
            assert (np.abs(xy[:, 0]) <= a + 0.3).all() and (np.abs(xy[:, 1]) <= b + 0.3).all()
            sides = set()
            for x, y in xy:
                if abs(y) < b:
                    sides.add("left" if x < 0 else "right")
                if abs(x) < a:
                    sides.add("bottom" if y < 0 else "top")
            assert len(sides) >= 3


@pytest.mark.parametrize("coverage", ["small", "medium", "large"])
def test_coverage_bands(coverage: str) -> None:
    cfg = dataclasses.replace(SMALL, coverage=coverage)  # type: ignore[arg-type]
    lo, hi = COVERAGE_BANDS[coverage]
    covs = [float((generate_sample(seed, config=cfg).sample.mask > 0).mean()) for seed in range(8)]
    assert all(lo <= c <= hi for c in covs), covs
    if coverage == "large":
        assert min(covs) >= 0.35
    if coverage == "small":
        assert max(covs) < 0.15


def _ls_absrel(prior: np.ndarray, target: np.ndarray) -> float:
    a = np.stack([prior, np.ones_like(prior)], axis=1)
    coef, *_ = np.linalg.lstsq(a, target, rcond=None)
    pred = a @ coef
    return float(np.mean(np.abs(pred - target) / target))


def test_priors_bend_but_correlate(samples: list[SyntheticSample]) -> None:
    absrels, corrs = [], []
    for s in samples:
        off = (s.sample.mask == 0) & (s.true_depth_m < SENSOR_MAX_RANGE_M)
        true = s.true_depth_m[off].astype(np.float64)
        pd = s.prior_depth[off].astype(np.float64)
        pv = s.prior_disparity[off].astype(np.float64)
        assert (s.prior_depth > 0).all() and (s.prior_disparity > 0).all()
        corrs += [np.corrcoef(pd, true)[0, 1], np.corrcoef(pv, 1.0 / true)[0, 1]]
        absrels.append(_ls_absrel(pd, true))
        assert absrels[-1] < 0.1
        assert _ls_absrel(pd, true) > 0.003  # not exactly affine
        assert _ls_absrel(pv, 1.0 / true) > 0.003
        assert 0.05 <= s.prior_scale <= 20 and 0.05 <= s.prior_disparity_scale <= 20
    assert 0.01 <= float(np.median(absrels)) <= 0.08, absrels
    # a near-flat view (one wall) has little depth variance, so its correlation is lower
    assert min(corrs) > 0.7 and float(np.median(corrs)) > 0.93, corrs


def test_prior_quality_orders_error() -> None:
    med = {}
    for q in ("good", "typical", "poor"):
        cfg = dataclasses.replace(SMALL, prior_quality=q)
        errs = []
        for seed in range(5):
            s = generate_sample(seed, config=cfg)
            off = (s.sample.mask == 0) & (s.true_depth_m < SENSOR_MAX_RANGE_M)
            errs.append(_ls_absrel(s.prior_depth[off].astype(np.float64),
                                   s.true_depth_m[off].astype(np.float64)))
        med[q] = float(np.median(errs))
    assert med["good"] < med["typical"] < med["poor"], med


def test_sensor_noise_and_holes() -> None:
    cfg = dataclasses.replace(SMALL, failure="no_return")
    s = generate_sample(5, config=cfg)
    off = s.sample.mask == 0
    d = s.sample.depth_m
    t = s.true_depth_m
    v = off & (d > 0)
    assert 0.0 < float(np.mean(off & (d == 0) & (t < 9))) < 0.2  # some holes, not many
    err = (d[v] - t[v]) / kinect_sigma_m(t[v])
    assert 0.6 < float(np.std(err)) < 1.5
    units = d[v] * 4000.0
    np.testing.assert_allclose(units, np.round(units), atol=1e-3)
    clean = generate_sample(5, config=dataclasses.replace(cfg, noise=False))
    vc = (clean.sample.mask == 0) & (clean.true_depth_m < SENSOR_MAX_RANGE_M - 0.01)
    np.testing.assert_allclose(clean.sample.depth_m[vc], clean.true_depth_m[vc], atol=1.3e-4)


def test_exact_pane_count_and_failure() -> None:
    cfg = dataclasses.replace(SMALL, n_panes=2, failure="see_through")
    s = generate_sample(4, config=cfg)
    assert len(s.panes) == 2
    assert {p.failure for p in s.panes} == {"see_through"}


def test_tiny_image_works() -> None:
    s = generate_sample(1, config=SceneConfig(width=48, height=48, n_panes=3))
    assert len(s.panes) == 3 and s.sample.rgb.shape == (48, 48, 3)


@pytest.mark.slow
def test_large_image_works() -> None:
    s = generate_sample(2, config=SceneConfig(width=1280, height=1024, n_panes=1))
    assert s.sample.rgb.shape == (1024, 1280, 3)
    assert (s.sample.mask > 0).any()


@pytest.mark.parametrize(
    "kwargs",
    [{"width": 10}, {"height": 47}, {"width": 9000}, {"n_panes": 0}, {"n_panes": 9},
     {"n_panes": (3, 1)}, {"coverage": "huge"}, {"failure": "foo"}, {"prior_quality": "bad"},
     {"depth_scale": 0.0}, {"depth_scale": 1e5}],
)
def test_config_validation(kwargs: dict[str, object]) -> None:
    with pytest.raises(GlassReconError):
        SceneConfig(**kwargs)  # type: ignore[arg-type]


def test_bad_seed() -> None:
    with pytest.raises(GlassReconError):
        generate_sample(-1)


def test_sample_seed_deterministic_and_distinct() -> None:
    assert sample_seed(3, 0) == sample_seed(3, 0)
    assert len({sample_seed(3, i) for i in range(50)}) == 50
    assert sample_seed(3, 0) != sample_seed(4, 0)


def _tree_bytes(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_dataset_round_trip_and_byte_identical(tmp_path: Path) -> None:
    cfg = dataclasses.replace(SMALL, n_panes=(1, 2))
    seen: list[tuple[int, int]] = []
    stems = write_synthetic_dataset(tmp_path / "a", count=3, seed=7, config=cfg,
                                    on_progress=lambda i, n: seen.append((i, n)))
    assert stems == ["synth_0000", "synth_0001", "synth_0002"]
    assert seen == [(1, 3), (2, 3), (3, 3)]
    root = tmp_path / "a"
    assert list_stems(root) == stems
    assert read_prior_info(root, DEPTH_PRIOR_NAME).space == "depth"
    assert read_prior_info(root, DISPARITY_PRIOR_NAME).space == "disparity"
    for i, stem in enumerate(stems):
        want = generate_sample(sample_seed(7, i), config=cfg, stem=stem)
        got = load_sample(root, stem)
        np.testing.assert_array_equal(got.rgb, want.sample.rgb)
        np.testing.assert_array_equal(got.depth_m, want.sample.depth_m)
        np.testing.assert_array_equal(got.mask, want.sample.mask)
        np.testing.assert_array_equal(got.gt_depth_m, want.sample.gt_depth_m)
        assert got.depth_scale == 4000.0
        assert got.intrinsics.fx == pytest.approx(want.sample.intrinsics.fx)
        assert got.annotation is not None and want.sample.annotation is not None
        for a, b in zip(got.annotation.instances, want.sample.annotation.instances, strict=True):
            assert a.mask_id == b.mask_id
            np.testing.assert_array_equal(a.points, b.points)
        np.testing.assert_array_equal(read_prior(root, DEPTH_PRIOR_NAME, stem), want.prior_depth)
        np.testing.assert_array_equal(read_prior(root, DISPARITY_PRIOR_NAME, stem),
                                      want.prior_disparity)
        truth = load_truth(root, stem)
        np.testing.assert_array_equal(truth.true_depth_m, want.true_depth_m)
        np.testing.assert_array_equal(truth.behind_depth_m, want.behind_depth_m)
        assert truth.prior_scale == want.prior_scale
        assert truth.prior_disparity_shift == want.prior_disparity_shift
        for pa, pb in zip(truth.panes, want.panes, strict=True):
            assert (pa.mask_id, pa.kind, pa.failure, pa.offset) == (
                pb.mask_id, pb.kind, pb.failure, pb.offset)
            np.testing.assert_array_equal(pa.normal, pb.normal)
            np.testing.assert_array_equal(pa.corners_m, pb.corners_m)
    write_synthetic_dataset(tmp_path / "b", count=3, seed=7, config=cfg)
    assert _tree_bytes(tmp_path / "a") == _tree_bytes(tmp_path / "b")


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), coverage=st.sampled_from([None, "small", "medium", "large"]))
def test_invariants_hold_for_any_seed(seed: int, coverage: str | None) -> None:
    cfg = SceneConfig(width=128, height=96, coverage=coverage)  # type: ignore[arg-type]
    s = generate_sample(seed, config=cfg)
    gt = s.sample.gt_depth_m
    assert gt is not None and np.isfinite(gt).all() and (gt >= 0).all()
    assert np.isfinite(s.prior_depth).all() and np.isfinite(s.prior_disparity).all()
    for p in s.panes:
        g = s.sample.mask == p.mask_id
        assert g.sum() > 0
        np.testing.assert_allclose(gt[g], _plane_depth(s, p)[g], rtol=1e-5)
        inst = s.sample.annotation.for_mask(p.mask_id) if s.sample.annotation else None
        assert inst is not None and len(inst.points) >= 4
        u, v = inst.points[:, 0].astype(int), inst.points[:, 1].astype(int)
        assert (s.sample.depth_m[v, u] > 0).all()
        assert (s.sample.mask[v, u] == 0).all()
