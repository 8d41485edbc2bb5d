"""Sequences: poses (TUM, per-frame files), correction, and the synthetic lobby walk."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glassrecon_core.camera import backproject
from glassrecon_core.errors import DatasetError, GlassReconError
from glassrecon_core.io.dataset import list_stems, load_sample, read_depth_png
from glassrecon_core.nav.sequence import (
    CORRECTED_DIR,
    correct_frame,
    correct_sequence,
    format_tum_trajectory,
    load_frame,
    load_sequence,
    matrix_to_quaternion,
    parse_tum_trajectory,
    quaternion_to_matrix,
    read_poses,
    write_poses,
)
from glassrecon_core.synthetic.lobby import (
    SequenceConfig,
    generate_sequence,
    load_layout,
    write_synthetic_sequence,
)

SMALL = SequenceConfig(width=64, height=48)


def _pose(rng: np.random.Generator) -> np.ndarray:
    q = rng.standard_normal(4)
    t = np.eye(4)
    t[:3, :3] = quaternion_to_matrix(q)
    t[:3, 3] = rng.uniform(-5, 5, 3)
    return t


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(
    lambda q: float(np.linalg.norm(q)) > 0.1))
def test_quaternion_round_trip(q: list[float]) -> None:
    r = quaternion_to_matrix(q)
    assert np.allclose(r.T @ r, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(r), 1.0)
    q2 = matrix_to_quaternion(r)
    qn = np.asarray(q) / np.linalg.norm(q)
    assert np.allclose(q2, qn, atol=1e-9) or np.allclose(q2, -qn, atol=1e-9)
    assert q2[3] >= 0
    assert np.allclose(quaternion_to_matrix(q2), r, atol=1e-12)


def test_quaternion_convention_is_hamilton_xyzw() -> None:
    # 90 degrees about z: x -> y
    r = quaternion_to_matrix([0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)])
    assert np.allclose(r @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    with pytest.raises(GlassReconError):
        quaternion_to_matrix([0, 0, 0, 0])


def test_tum_text_round_trip_and_errors() -> None:
    rng = np.random.default_rng(0)
    poses = np.stack([_pose(rng) for _ in range(5)])
    ts = np.array([0.3, 0.1, 0.2, 0.5, 0.4])
    text = format_tum_trajectory(ts, poses)
    t2, p2 = parse_tum_trajectory(text)
    order = np.argsort(ts)
    assert np.allclose(t2, ts[order])
    assert np.allclose(p2, poses[order], atol=2e-6)
    with pytest.raises(DatasetError, match=r"gt.txt:2: expected 8 numbers"):
        parse_tum_trajectory("# c\n0.1 1 2 3 0 0 0\n", where="gt.txt")
    with pytest.raises(DatasetError, match=r"gt.txt:1:.*not all 0"):
        parse_tum_trajectory("0.1 1 2 3 0 0 0 0\n", where="gt.txt")


@pytest.fixture(scope="module")
def small_seq(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("seq") / "seq"
    write_synthetic_sequence(root, frames=4, seed=3, config=SMALL)
    return root


def test_written_sequence_loads_with_tum_poses(small_seq: Path) -> None:
    seq = load_sequence(small_seq)
    gen = generate_sequence(3, frames=4, config=SMALL)
    assert seq.stems == tuple(f.sample.stem for f in gen.frames) and seq.unposed == ()
    for t, f in zip(seq.T_world_camera, gen.frames, strict=True):
        assert np.allclose(t, f.T_world_camera, atol=1e-5)
    header = (small_seq / "groundtruth.txt").read_text().splitlines()[1]
    assert header.startswith("# timestamp tx ty tz qx qy qz qw")
    lay = load_layout(small_seq)
    assert lay.glass[0].name == "door" and lay.openings[0].kind == "opening"


def test_per_frame_pose_files_win_and_tum_matching(tmp_path: Path, small_seq: Path) -> None:
    stems = list_stems(small_seq)
    rng = np.random.default_rng(1)
    mats = np.stack([_pose(rng) for _ in stems])
    root = tmp_path / "s"
    root.mkdir()
    (root / "images").mkdir()
    for s in stems:
        (root / "images" / f"{s}.png").write_bytes((small_seq / "images" / f"{s}.png").read_bytes())
    write_poses(root, stems[:2], mats[:2], fmt="txt")
    write_poses(root, stems[2:3], mats[2:3], fmt="json")
    got = read_poses(root)
    assert set(got) == set(stems[:3])
    for s, m in zip(stems[:3], mats[:3], strict=True):
        assert np.allclose(got[s], m, atol=1e-8)
    # TUM for the rest, by rgb.txt timestamps; 0.03 s away is beyond max_dt 0.02
    (root / "groundtruth.txt").write_text(format_tum_trajectory([1.0, 2.0], mats[:2]))
    (root / "rgb.txt").write_text(f"1.005 images/{stems[3]}.png\n")
    got = read_poses(root)
    assert np.allclose(got[stems[3]], mats[0], atol=1e-6)
    (root / "rgb.txt").write_text(f"1.03 images/{stems[3]}.png\n")
    seq = load_sequence(root)
    assert seq.unposed == (stems[3],) and len(seq) == 3


def test_bad_pose_file_is_named(tmp_path: Path) -> None:
    (tmp_path / "images").mkdir()
    (tmp_path / "images" / "a.png").write_bytes(b"")
    (tmp_path / "poses").mkdir()
    bad = np.eye(4)
    bad[0, 0] = 2.0
    (tmp_path / "poses" / "a.txt").write_text(" ".join(map(str, bad.ravel())))
    with pytest.raises(DatasetError, match=r"a\.txt: pose rotation is not a rotation"):
        read_poses(tmp_path, ["a"])
    (tmp_path / "poses" / "a.txt").write_text("1 2 3")
    with pytest.raises(DatasetError, match=r"a\.txt: a pose must be 4x4"):
        read_poses(tmp_path, ["a"])
    (tmp_path / "poses" / "a.txt").unlink()
    (tmp_path / "groundtruth.txt").write_text("0.0 0 0 0 0 0 0 1\n")
    with pytest.raises(DatasetError, match="frames need timestamps"):
        read_poses(tmp_path, ["a"])


def test_synthetic_poses_put_true_depth_inside_the_lobby() -> None:
    seq = generate_sequence(5, frames=6, config=SequenceConfig(width=80, height=60, noise=False))
    x0, y0, x1, y1 = seq.layout.bounds_xy
    for f in seq.frames:
        t = f.T_world_camera
        assert np.allclose(t[:3, :3].T @ t[:3, :3], np.eye(3), atol=1e-9) and np.linalg.det(t[:3, :3]) > 0
        assert abs(t[2, 3] - 1.2) < 0.05  # camera height
        pts, ok = backproject(f.true_depth_m, f.sample.intrinsics)
        w = pts[ok].astype(np.float64) @ t[:3, :3].T + t[:3, 3]
        assert w[:, 0].min() > x0 - 0.01 and w[:, 0].max() < x1 + 0.01
        assert w[:, 1].min() > y0 - 0.01 and w[:, 1].max() < y1 + 0.01
        assert w[:, 2].min() > -0.01  # nothing below the floor
        # the camera looks 8 +- 2 degrees down: its optical axis has a negative z
        assert -0.18 < t[2, 2] < -0.1


def test_synthetic_sequence_is_deterministic_and_glass_reads_through() -> None:
    a = generate_sequence(7, frames=3, config=SMALL)
    b = generate_sequence(7, frames=3, config=SMALL)
    c = generate_sequence(8, frames=3, config=SMALL)
    for fa, fb in zip(a.frames, b.frames, strict=True):
        assert np.array_equal(fa.sample.depth_m, fb.sample.depth_m)
        assert np.array_equal(fa.prior_depth, fb.prior_depth)
    assert not np.array_equal(a.frames[0].sample.depth_m, c.frames[0].sample.depth_m)
    f = a.frames[-1]
    g = f.sample.mask > 0
    assert g.mean() > 0.1  # the walk ends looking back at the glass door
    seen = g & (f.sample.depth_m > 0)
    # see-through: the sensor reads what is behind the glass, farther than the glass itself
    assert np.median(f.sample.depth_m[seen] / f.true_depth_m[seen]) > 1.3
    assert f.sample.gt_depth_m is not None and np.allclose(f.sample.gt_depth_m[g], f.true_depth_m[g])


def test_correct_frame_keep_raw() -> None:
    rng = np.random.default_rng(0)
    true = rng.uniform(1.0, 4.0, (48, 64)).astype(np.float32)
    prior = (0.5 * true + 0.2).astype(np.float32)
    raw = true.copy()
    raw[10:20, 10:30] = true[10:20, 10:30] * 2.0  # glass: reads through, behind the surface
    raw[30:34, 40:50] = 0.0  # no return
    raw[40:44, 0:10] *= 0.9  # a surface the prior puts too far: the sensor is kept there
    c = correct_frame(prior, raw, method="global", space="depth")
    a = c.alignment
    assert not c.kept_raw.any() and np.allclose(c.depth_m, a.scale * prior + a.shift, atol=1e-5)
    k = correct_frame(prior, raw, method="robust", space="depth", keep_raw=True, seed=0)
    assert np.allclose(k.depth_m[10:20, 10:30], true[10:20, 10:30], rtol=0.02)
    assert np.allclose(k.depth_m[30:34, 40:50], true[30:34, 40:50], rtol=0.02)
    assert k.kept_raw[40:44, 0:10].all() and np.array_equal(k.depth_m[40:44, 0:10], raw[40:44, 0:10])
    assert not k.kept_raw[10:20, 10:30].any()


def test_correct_sequence_writes_uint16_in_sensor_units(small_seq: Path, tmp_path: Path) -> None:
    out = tmp_path / "corr"
    rep = correct_sequence(small_seq, prior="synthetic-disparity", method="robust", out_dir=out)
    assert rep.space == "disparity" and rep.failed == () and len(rep.written) == 4
    assert (out / "correction.json").exists()
    for stem in rep.written:
        s = load_sample(small_seq, stem)
        d = read_depth_png(out / f"{stem}.png", s.depth_scale)
        png = cv2.imread(str(out / f"{stem}.png"), cv2.IMREAD_UNCHANGED)
        assert png is not None and png.dtype == np.uint16
        ok = (s.mask == 0) & (s.depth_m > 0) & (d > 0)
        assert abs(float(np.median(d[ok] / s.depth_m[ok])) - 1.0) < 0.05
        gt = s.gt_depth_m
        assert gt is not None
        g = (s.mask > 0) & (d > 0)
        if g.any():  # on glass the corrected depth is near the glass, not behind it
            assert float(np.median(np.abs(d[g] - gt[g]) / gt[g])) < 0.15
    rep2 = correct_sequence(small_seq, prior="synthetic-depth")
    assert rep2.out_dir == small_seq / CORRECTED_DIR
    f = load_frame(small_seq, rep2.written[0], depth="corrected")
    assert f.depth_m.shape == (48, 64)
    with pytest.raises(DatasetError, match="no corrected depth"):
        load_frame(small_seq, rep2.written[0], depth="corrected", corrected_dir=tmp_path / "nothing")


def test_one_bad_frame_is_reported_and_the_rest_corrected(small_seq: Path, tmp_path: Path) -> None:
    import shutil

    seq = tmp_path / "seq"
    shutil.copytree(small_seq, seq)
    stems = load_sequence(seq).stems
    (seq / "priors" / "synthetic-depth" / f"{stems[1]}.npy").unlink()
    rep = correct_sequence(seq, prior="synthetic-depth", out_dir=tmp_path / "corr")
    assert [s for s, _ in rep.failed] == [stems[1]] and "no values for sample" in rep.failed[0][1]
    assert len(rep.written) == len(stems) - 1 and (tmp_path / "corr" / "correction.json").exists()


def test_correct_sequence_takes_one_align_request(small_seq: Path, tmp_path: Path) -> None:
    import json

    from glassrecon_core.alignment.request import AlignRequest, align_request

    req = AlignRequest("robust", seed=3, use_mask=True, options={"iterations": 6})
    rep = correct_sequence(small_seq, prior="synthetic-depth", out_dir=tmp_path / "c", request=req)
    assert rep.method == "robust" and rep.failed == ()
    info = json.loads((tmp_path / "c" / "correction.json").read_text())
    assert AlignRequest.from_dict(info["request"]) == req.with_space("depth")
    assert info["use_mask"] is True and info["seed"] == 3
    stem = rep.written[0]
    s = load_sample(small_seq, stem)
    from glassrecon_core.io.dataset import read_prior

    a = align_request(read_prior(small_seq, "synthetic-depth", stem), s.depth_m, req,
                      glass_mask=s.mask, prior_space="depth")
    assert rep.fits[stem]["scale"] == a.scale and rep.fits[stem]["mask_used"] == 1.0
    blind = correct_sequence(small_seq, prior="synthetic-depth", out_dir=tmp_path / "b",
                             request=AlignRequest("robust", seed=3, options={"iterations": 6}))
    assert blind.fits[stem]["mask_used"] == 0.0
    # the old keywords make the same request
    old = correct_sequence(small_seq, prior="synthetic-depth", out_dir=tmp_path / "o",
                           method="robust", seed=3, use_mask=True)
    assert old.fits[stem]["scale"] == correct_sequence(
        small_seq, prior="synthetic-depth", out_dir=tmp_path / "r",
        request=AlignRequest("robust", seed=3, use_mask=True)).fits[stem]["scale"]
