"""``correct --temporal`` in the core: frames whose prior sees through the glass fixed from
the earlier frames, frames without a pose or with a jumping pose corrected alone (and said
so), causal mode never reading later frames, the uncertainty file contract, and
synth-seq's prior failures."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from glassrecon_core import tolerances as tol
from glassrecon_core.alignment import align
from glassrecon_core.camera import Intrinsics
from glassrecon_core.io.dataset import list_stems, load_sample, read_depth_png, write_prior
from glassrecon_core.nav import sequence as seqmod
from glassrecon_core.nav.sequence import correct_sequence, read_poses
from glassrecon_core.nav.temporal import TemporalCorrector, TemporalResult, temporal_report_path
from glassrecon_core.nav.uncertainty import read_uncertainty, uncertainty_dir
from glassrecon_core.synthetic.lobby import (
    SequenceConfig,
    failing_frames,
    generate_sequence,
    write_synthetic_sequence,
)

PRIOR = "synthetic-depth"


@pytest.fixture(scope="module")
def walk(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[str]]:
    """A 40-frame 160x120 lobby walk whose 3 frames with the most glass have priors that see
    through the glass; returns the folder and those frames."""
    root = tmp_path_factory.mktemp("temporal") / "walk"
    write_synthetic_sequence(root, frames=40, seed=3, config=SequenceConfig(prior_failures=3))
    info = json.loads((root / "priors" / PRIOR / "prior.json").read_text())
    return root, list(info["prior_failures"])


@pytest.fixture(scope="module")
def runs(walk: tuple[Path, list[str]], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The walk corrected with robust alone and with --temporal (causal), outside the walk."""
    root, _ = walk
    base = tmp_path_factory.mktemp("runs")
    out: dict[str, Any] = {}
    for name, mode in (("alone", None), ("causal", "causal")):
        d = base / name
        out[name] = (d, correct_sequence(root, prior=PRIOR, method="robust", out_dir=d, temporal=mode))
    return out


def _glass_absrel(root: Path, out: Path, stem: str) -> float:
    s = load_sample(root, stem)
    assert s.gt_depth_m is not None
    g = (s.mask > 0) & (s.gt_depth_m > 0)
    d = read_depth_png(out / f"{stem}.png", s.depth_scale)
    return float((np.abs(d[g] - s.gt_depth_m[g]) / s.gt_depth_m[g]).mean())


def test_temporal_fixes_the_frames_whose_prior_sees_through(walk: tuple[Path, list[str]],
                                                            runs: dict[str, Any]) -> None:
    root, failing = walk
    assert len(failing) == 3
    alone, causal = runs["alone"][0], runs["causal"][0]
    for stem in failing:  # robust alone keeps the see-through glass; temporal puts the pane back
        assert _glass_absrel(root, alone, stem) > 0.3, stem
        assert _glass_absrel(root, causal, stem) < 0.1, stem
    clean = [s for s in list_stems(root)
             if s not in failing and (load_sample(root, s).mask > 0).mean() > 0.02]
    worse = [s for s in clean if _glass_absrel(root, causal, s) > _glass_absrel(root, alone, s) + 0.02]
    assert not worse, worse
    report = json.loads(temporal_report_path(root, causal).read_text())
    assert temporal_report_path(root, causal) == causal / "temporal_report.json"  # --out outside
    assert report["mode"] == "causal" and report["method"] == "robust"
    frames = {f["stem"]: f for f in report["frames"]}
    assert list(frames) == list_stems(root)
    for stem in failing:
        f = frames[stem]
        assert f["pixels_replaced"] > 100 and not f["alone"] and f["reason"] is None
        assert 0.0 <= f["consistency"] < 0.9
    for f in frames.values():
        assert set(f) >= {"stem", "scale", "shift", "consistency", "refit", "pixels_replaced", "alone",
                          "reason"}
    assert report["summary"]["frames"] == 40 and report["summary"]["alone"] == 0


def test_uncertainty_file_contract(walk: tuple[Path, list[str]], runs: dict[str, Any]) -> None:
    root, failing = walk
    for name in ("alone", "causal"):
        out = runs[name][0]
        assert uncertainty_dir(root, out) == out / "uncertainty"
        through, clean = [], []
        for stem in list_stems(root):
            s = load_sample(root, stem)
            u = np.load(out / "uncertainty" / f"{stem}.npy")
            d = read_depth_png(out / f"{stem}.png", s.depth_scale)
            assert u.dtype == np.float32 and u.shape == s.shape and np.isfinite(u).all()
            assert ((u == 0) == (d == 0)).all(), stem  # 0 exactly where there is no depth
            assert (u >= 0).all()
            np.testing.assert_array_equal(read_uncertainty(root, stem, out_dir=out, shape=s.shape), u)
            assert s.gt_depth_m is not None
            g = (s.mask > 0) & (s.gt_depth_m > 0) & (s.depth_m > 1.1 * s.gt_depth_m)
            if name == "causal" or stem not in failing:
                through.append(u[g])
            clean.append(u[(s.mask == 0) & (s.depth_m > 0) & (d > 0)])
        ratio = np.concatenate(through).mean() / np.concatenate(clean).mean()
        assert ratio >= 2.0, (name, ratio)
        # with --temporal the failing frames' glass is uncertain too (frames disagreed there)
    f = failing[0]
    s = load_sample(root, f)
    g = (s.mask > 0) & (s.depth_m > 0)
    u_alone = np.load(runs["alone"][0] / "uncertainty" / f"{f}.npy")
    u_temp = np.load(runs["causal"][0] / "uncertainty" / f"{f}.npy")
    assert u_temp[g].mean() > 2 * u_alone[g].mean()


def test_uncertainty_dir_rule(tmp_path: Path) -> None:
    root = tmp_path / "seq"
    assert uncertainty_dir(root, None) == root.absolute() / "uncertainty"
    assert uncertainty_dir(root, root / "corrected_depths") == root.absolute() / "uncertainty"
    assert uncertainty_dir(root, root / "a" / "b") == root.absolute() / "a" / "uncertainty"
    other = tmp_path / "elsewhere"
    assert uncertainty_dir(root, other) == other.absolute() / "uncertainty"
    assert temporal_report_path(root, None) == root.absolute() / "temporal_report.json"


def _copy(walk: tuple[Path, list[str]], dst: Path) -> Path:
    shutil.copytree(walk[0], dst)
    return dst


def test_no_pose_and_pose_jump_are_corrected_alone_and_said(walk: tuple[Path, list[str]],
                                                            tmp_path: Path) -> None:
    root = _copy(walk, tmp_path / "walk")
    stems = list_stems(root)[:10]
    poses = read_poses(root, stems)
    gt = root / "groundtruth.txt"  # frame 4 loses its pose
    t4 = [ln for ln in (root / "rgb.txt").read_text().splitlines() if stems[4] in ln][0].split()[0]
    gt.write_text("\n".join(ln for ln in gt.read_text().splitlines() if not ln.startswith(t4[:10])) + "\n")
    jumped = poses[stems[7]].copy()
    jumped[:3, 3] += [2.5, -1.0, 0.0]  # frame 7's pose jumps 2.7 m off the walk
    (root / "poses").mkdir()
    (root / "poses" / f"{stems[7]}.txt").write_text(
        "\n".join(" ".join(f"{v:.9g}" for v in r) for r in jumped))
    assert stems[4] not in read_poses(root, stems)
    rep = correct_sequence(root, prior=PRIOR, stems=stems, temporal="causal")
    assert dict(rep.alone) == {stems[4]: "no pose", stems[7]: rep.alone[1][1]}
    assert rep.alone[1][1].startswith("pose jump ") and "limit" in rep.alone[1][1]
    frames = {f["stem"]: f for f in json.loads((root / "temporal_report.json").read_text())["frames"]}
    assert frames[stems[4]]["alone"] and frames[stems[4]]["reason"] == "no pose"
    assert frames[stems[7]]["alone"] and frames[stems[7]]["reason"].startswith("pose jump")
    assert frames[stems[4]]["consistency"] is None and frames[stems[4]]["pixels_replaced"] == 0
    assert not frames[stems[8]]["alone"]  # the walk goes on after one bad pose
    assert rep.written == tuple(stems)
    # corrected alone: the same depth as without --temporal
    plain = correct_sequence(root, prior=PRIOR, stems=[stems[4], stems[7]], out_dir=tmp_path / "plain")
    for st in (stems[4], stems[7]):
        got = (root / "corrected_depths" / f"{st}.png").read_bytes()
        assert got == (plain.out_dir / f"{st}.png").read_bytes()


def test_jump_threshold_follows_the_walk() -> None:
    tc = TemporalCorrector()
    k = Intrinsics(fx=50.0, fy=50.0, cx=15.5, cy=11.5, width=32, height=24)
    depth = np.full((24, 32), 2.0, np.float32)

    def pose(x: float) -> np.ndarray:
        m = np.eye(4)
        m[0, 3] = x
        return m

    assert not tc.check_pose(0, pose(0.0)).alone
    tc.add(0, depth, k, pose(0.0))
    assert not tc.check_pose(1, pose(3.0)).alone  # the first step: no motion to judge it by
    tc = TemporalCorrector()
    for i in range(6):  # steps of 0.02 m: the limit is max(5 x 0.02, TEMPORAL_JUMP_MIN_M)
        assert not tc.check_pose(i, pose(0.02 * i)).alone
        tc.add(i, depth, k, pose(0.02 * i))
    assert not tc.check_pose(6, pose(0.1 + tol.TEMPORAL_JUMP_MIN_M * 0.9)).alone
    c = tc.check_pose(6, pose(0.1 + tol.TEMPORAL_JUMP_MIN_M * 1.5))
    assert c.alone and c.reason is not None and c.reason.startswith("pose jump")
    assert tc.check_pose(6, None).reason == "no pose"
    fast = TemporalCorrector()  # a fast walk (0.2 m a frame) allows 1 m steps, per frame gap
    for i in range(6):
        fast.add(i, depth, k, pose(0.2 * i))
    assert not fast.check_pose(6, pose(1.0 + 0.9)).alone
    assert not fast.check_pose(8, pose(1.0 + 2.5)).alone  # 3 frames later: 0.83 m per frame
    assert fast.check_pose(6, pose(1.0 + 1.5)).alone


def test_causal_never_reads_later_frames(walk: tuple[Path, list[str]], tmp_path: Path,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    root, failing = walk
    stems = list_stems(root)
    k = stems.index(failing[0])  # a failing frame, and its later neighbour corrupted
    use = stems[:k + 4]
    a = correct_sequence(root, prior=PRIOR, stems=use, out_dir=tmp_path / "a", temporal="causal")
    bad = _copy(walk, tmp_path / "bad")
    rng = np.random.default_rng(0)
    for st in use[k + 1:]:
        write_prior(bad, PRIOR, st, rng.uniform(0.1, 50.0, load_sample(bad, st).shape).astype(np.float32))
    read: list[int] = []
    real_load = seqmod.load_sample
    real_write = seqmod.write_depth_png

    def spy_load(r: Any, stem: str, **kw: Any) -> Any:
        read.append(use.index(stem))
        return real_load(r, stem, **kw)

    def spy_write(path: Any, depth: Any, scale: float) -> None:
        i = use.index(Path(path).stem)
        assert max(read) <= i, f"frame {i} written after reading frame {max(read)}"
        real_write(path, depth, scale)

    monkeypatch.setattr(seqmod, "load_sample", spy_load)
    monkeypatch.setattr(seqmod, "write_depth_png", spy_write)
    b = correct_sequence(bad, prior=PRIOR, stems=use, out_dir=tmp_path / "b", temporal="causal")
    for st in use[:k + 1]:  # everything up to the corrupted neighbour is the same, byte for byte
        assert (a.out_dir / f"{st}.png").read_bytes() == (b.out_dir / f"{st}.png").read_bytes(), st
        np.testing.assert_array_equal(np.load(tmp_path / "a" / "uncertainty" / f"{st}.npy"),
                                      np.load(tmp_path / "b" / "uncertainty" / f"{st}.npy"))
    assert (a.out_dir / f"{use[k + 1]}.png").read_bytes() != (b.out_dir / f"{use[k + 1]}.png").read_bytes()
    monkeypatch.undo()
    both = correct_sequence(bad, prior=PRIOR, stems=use, out_dir=tmp_path / "both", temporal="both")
    assert json.loads((tmp_path / "both" / "temporal_report.json").read_text())["mode"] == "both"
    assert both.written == tuple(use)


def test_synth_prior_failures_see_through_the_most_glass() -> None:
    cfg = SequenceConfig(width=64, height=48, prior_quality="good", noise=False)
    plain = generate_sequence(1, frames=12, config=cfg)
    fail = generate_sequence(1, frames=12, config=replace(cfg, prior_failures=2))
    flagged = [i for i, f in enumerate(fail.frames) if f.prior_failure]
    assert len(flagged) == 2
    # the frames with the most glass (counted on a quarter-size render: near the full-size count)
    counts = np.array([(f.sample.mask > 0).sum() for f in plain.frames])
    assert set(flagged) <= set(np.argsort(-counts, kind="stable")[:4].tolist())
    assert failing_frames([5, 9, 9, 0, 1], 2).tolist() == [1, 2]
    assert failing_frames([0, 0, 3], 2).tolist() == [2]  # never a frame without glass
    for i, (p, f) in enumerate(zip(plain.frames, fail.frames, strict=True)):
        np.testing.assert_array_equal(p.sample.depth_m, f.sample.depth_m)  # the sensor is the same
        g = p.sample.mask > 0
        if i not in flagged:
            np.testing.assert_array_equal(p.prior_depth, f.prior_depth)
            continue
        # aligned off the glass, the failing prior reads the surface behind the pane (the
        # see-through sensor's depth); the plain prior reads the pane
        off = (~g) & (p.sample.depth_m > 0)

        def on_glass(prior: np.ndarray, s: Any = p.sample, g: Any = g, off: Any = off) -> float:
            a = align(prior, np.where(off, s.depth_m, 0).astype(np.float32), method="global")
            return float(np.median(np.abs(a.depth[g] - s.depth_m[g]) / s.depth_m[g]))

        assert on_glass(f.prior_depth) < 0.1 < on_glass(p.prior_depth)
    with pytest.raises(ValueError, match="prior_failures"):
        SequenceConfig(prior_failures=-1)


def test_frame_uncertainty_terms() -> None:
    from glassrecon_core.nav.uncertainty import frame_uncertainty

    rng = np.random.default_rng(0)
    raw = rng.uniform(1.0, 3.0, (40, 50)).astype(np.float32)
    depth = raw * np.float32(1.01)
    depth[:5] = 0.0
    depth[5, 5] = np.nan
    u = frame_uncertainty(depth, raw)
    assert u.dtype == np.float32 and u.shape == raw.shape and np.isfinite(u).all()
    assert (u[:5] == 0).all() and u[5, 5] == 0 and (u[6:] > 0).all()
    see = depth.copy()
    see[20:30, 20:30] *= 0.5  # the prior puts a pane at half the sensor's (see-through) depth
    u2 = frame_uncertainty(see, raw)
    assert u2[22:28, 22:28].mean() > 5 * u[22:28, 22:28].mean()
    holes = raw.copy()
    holes[10:40, 30:50] = 0  # no sensor reading to check the prior: 5 % of the depth
    u3 = frame_uncertainty(depth, holes)
    np.testing.assert_allclose(u3[25, 40], np.hypot(tol.UNC_NO_SENSOR_REL, tol.UNC_MIN_REL) * depth[25, 40],
                               rtol=0.35)
    glass = np.zeros(raw.shape, np.uint8)
    glass[6:, :10] = 1
    u4 = frame_uncertainty(depth, raw, glass_mask=glass, temporal_m=np.full(raw.shape, 0.2, np.float32))
    assert (u4[6:, :10] > u4[6:, 20:30].mean()).all() and (u4[6:] >= 0.2).all() and (u4[:5] == 0).all()


def test_kept_world_plane_serves_a_region_without_its_own_plane() -> None:
    tc = TemporalCorrector()
    n_w = np.array([0.0, 1.0, 0.0])  # the pane y = 4 in world coordinates
    tc._keep_plane(n_w, -4.0, 3, 0.002)
    tc._keep_plane(-n_w, 4.01, 5, 0.001)  # the same pane, seen again, fits better: replaced
    assert len(tc.planes) == 1 and tc.planes[0].frame == 5
    pose = np.eye(4)
    pose[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]  # camera z (forward) = world y
    pose[:3, 3] = [0.5, 1.0, 1.2]
    rays = np.column_stack([np.linspace(-0.3, 0.3, 40), np.zeros(40), np.ones(40)])
    z = np.full(40, 3.0)  # 3 m ahead of a camera at y = 1: on the pane
    got = tc._known_plane(rays, z, pose)
    assert got is not None
    n_c, off_c, _ = got
    np.testing.assert_allclose(-off_c / (rays @ n_c), 3.01, rtol=1e-6)
    assert tc._known_plane(rays, z * 1.5, pose) is None  # those points lie on no kept plane


def test_uncertainty_counts_the_alignment_error_once() -> None:
    """The frame-wide residual and the local disagreement are two estimates of the same
    aligned-vs-sensor error: where they agree the sigma is that error, not sqrt(2) times it."""
    from glassrecon_core.nav.uncertainty import frame_uncertainty

    raw = np.full((40, 50), 2.0, np.float32)
    depth = raw * np.float32(1.02)  # 2 % off everywhere: residual sigma 1.4826 x 2 %, local 2 %
    u = frame_uncertainty(depth, raw)
    np.testing.assert_allclose(u, 1.4826 * 0.02 * depth, rtol=1e-3)  # the larger; not their hypot


def _made_wrong(root: Path, alone: Path, temporal: Path, stems: list[str], *,
                both_depth: bool = False) -> tuple[int, int]:
    """(non-glass pixels the temporal run puts >10 % off the ground truth where the run alone
    was within 10 %, valid non-glass pixels) over ``stems``; both_depth: only pixels both
    runs give a depth."""
    worse = total = 0
    for stem in stems:
        s = load_sample(root, stem)
        gt = s.gt_depth_m
        assert gt is not None
        a, b = (read_depth_png(d / f"{stem}.png", s.depth_scale) for d in (alone, temporal))
        c = (s.mask == 0) & (gt > 0)
        if both_depth:
            c &= (a > 0) & (b > 0)
        ea, eb = np.abs(a[c] - gt[c]) / gt[c], np.abs(b[c] - gt[c]) / gt[c]
        worse += int(((eb > 0.1) & (ea <= 0.1)).sum())
        total += int(c.sum())
    return worse, total


def test_replaced_pixels_do_not_feed_the_fused_scene(tmp_path: Path) -> None:
    """A walk through the real opening (seed 1, 80 frames, 160x120): the pixels a frame took
    from the fused scene (a kept plane) are not stored as that frame's evidence, so one wrong
    replacement cannot seed the next frame's and spread down the walk; temporal then leaves
    the non-glass surfaces as the per-frame fit had them. Share of non-glass pixels temporal
    made >10 % wrong: 0.98 % when replaced pixels were stored, 0.38 % once they were not,
    0.00 % with the sensor the judge off the glass (at 320x240: 14.6 %, 0.24 % and 0.00 %,
    seed 1 with 8 failing frames)."""
    root = tmp_path / "walk"
    write_synthetic_sequence(root, frames=80, seed=1, config=SequenceConfig(prior_failures=8))
    alone, causal = tmp_path / "alone", tmp_path / "causal"
    correct_sequence(root, prior=PRIOR, method="robust", out_dir=alone)
    correct_sequence(root, prior=PRIOR, method="robust", out_dir=causal, temporal="causal")
    worse, total = _made_wrong(root, alone, causal, list_stems(root), both_depth=True)
    assert worse < 0.006 * total, worse / total
    d = np.full((8, 8), 2.0, np.float32)
    mask = np.zeros((8, 8), bool)
    mask[2:4, 2:4] = True
    res = TemporalResult(d, np.zeros_like(d), None, None, False, 4, False, None, 0, mask)
    ev = res.evidence_m()
    assert (ev[mask] == 0).all() and (ev[~mask] == 2.0).all() and (res.depth_m[mask] == 2.0).all()


def _pane_scene(pane_m: float, frame_m: float, *, sensor_pane_m: float = 5.0) -> tuple[Any, ...]:
    """Two stored frames and a frame, all at the identity pose (96x80, a wall at 2 m with a
    pane in the middle on its plane, the room 5 m behind it): both stored frames read the wall
    (the scene is confident there), only one the pane, at ``pane_m`` (the other has no depth
    on it); the frame reads the pane at ``frame_m``, its sensor through it at
    ``sensor_pane_m``. Returns (corrector, depth, raw, intrinsics, pose, pane mask)."""
    k = Intrinsics(fx=80.0, fy=80.0, cx=47.5, cy=39.5, width=96, height=80)
    pane = np.zeros((80, 96), bool)
    pane[20:60, 24:72] = True
    wall = np.full((80, 96), 2.0, np.float32)
    pose = np.eye(4)
    tc = TemporalCorrector()
    tc.add(0, np.where(pane, np.float32(pane_m), wall), k, pose)
    tc.add(1, np.where(pane, np.float32(0.0), wall), k, pose)
    depth = np.where(pane, np.float32(frame_m), wall)
    raw = np.where(pane, np.float32(sensor_pane_m), wall)
    return tc, depth, raw, k, pose, pane


def test_one_wrong_stored_frame_does_not_overwrite_a_frame_that_reads_the_pane() -> None:
    """Seed 0's frame_0076: a clean frame reads its pane right (2.0 m, its see-through sensor
    5 m behind it), the one stored frame that saw the pane read it 25 % too near (1.5 m). The
    frame reads behind that scene, but it does not read through the pane as its sensor does:
    it reads a surface in front of its sensor, nearer the scene than the sensor. The old rule
    replaced 2688 pixels with the wrong 1.5 m plane (the pane's 1920 and a ring of the wall
    around it); now none."""
    tc, depth, raw, k, pose, pane = _pane_scene(1.5, 2.0)
    res = tc.step(2, depth, raw, k, pose)
    assert res.pixels_replaced == 0
    np.testing.assert_array_equal(res.depth_m, depth)


def test_one_good_stored_frame_still_fixes_a_frame_that_sees_through() -> None:
    """The fix the rule must keep (seed 1: failing frames often seen by one good stored frame
    only): the frame's prior reads through the pane as its sensor does (5 m, agreeing), the
    one stored frame saw the pane at 2 m; the pane's pixels get the pane's plane."""
    tc, depth, raw, k, pose, pane = _pane_scene(2.0, 5.0)
    res = tc.step(2, depth, raw, k, pose)
    assert res.pixels_replaced >= 0.9 * pane.sum()
    np.testing.assert_allclose(res.depth_m[pane & res.replaced_mask], 2.0, rtol=1e-3)
    assert (res.depth_m[~pane] == 2.0).all()
    # a sensor that reads the pane itself (a return on the glass) does not make the frame's
    # far reading its own surface either: replaced as well
    tc, depth, raw, k, pose, pane = _pane_scene(2.0, 5.0, sensor_pane_m=2.0)
    assert tc.step(2, depth, raw, k, pose).pixels_replaced >= 0.9 * pane.sum()


def test_one_wrong_stored_frame_does_not_overwrite_an_opening_the_frame_sees() -> None:
    """Seed 2's walk through the real opening (frames 28 to 42, no glass in view): one stored
    frame whose own fit was off (frame_0034, robust alone non-glass AbsRel 0.167) put a
    surface 2 m away where the opening shows the room 5 m behind; the frame reads the room
    as its own sensor does, off the glass (its mask). Before the rule its opening got the
    stored frame's plane (all 1920 pixels of it, AbsRel 0.6 on them); off the glass a
    reading the frame's prior and sensor agree on is never replaced.
    The same frame with the region in its glass mask (a prior that sees through a pane, as
    its sensor does) is still fixed from the one stored frame."""
    tc, depth, raw, k, pose, opening = _pane_scene(2.0, 5.0)
    no_glass = np.zeros(opening.shape, bool)
    res = tc.step(2, depth, raw, k, pose, glass_mask=no_glass)
    assert res.pixels_replaced == 0
    np.testing.assert_array_equal(res.depth_m, depth)
    tc, depth, raw, k, pose, pane = _pane_scene(2.0, 5.0)
    res = tc.step(2, depth, raw, k, pose, glass_mask=pane)
    assert res.pixels_replaced >= 0.9 * pane.sum()
    np.testing.assert_allclose(res.depth_m[pane & res.replaced_mask], 2.0, rtol=1e-3)


@pytest.mark.slow
def test_the_walk_through_the_opening_keeps_its_walls(tmp_path: Path) -> None:
    """Seed 2 (80 frames at 320x240, 8 failing frames), frames 30 to 43: the walk through the
    real opening, no glass in view. One stored frame whose own fit was off (frame_0034)
    seeded planes that replaced 20 000 to 43 000 of 76 800 pixels in the frames after it;
    10.3 % of these frames' non-glass pixels were made more than 10 % wrong (the whole walk:
    6.9 %). With the sensor the judge off the glass (the frames' masks), none."""
    root = tmp_path / "walk"
    write_synthetic_sequence(root, frames=80, seed=2,
                             config=SequenceConfig(width=320, height=240, prior_failures=8))
    stems = list_stems(root)[30:44]
    alone, causal = tmp_path / "alone", tmp_path / "causal"
    correct_sequence(root, prior=PRIOR, method="robust", out_dir=alone, stems=stems)
    rep = correct_sequence(root, prior=PRIOR, method="robust", out_dir=causal, stems=stems, temporal="causal")
    worse, total = _made_wrong(root, alone, causal, stems)
    assert worse <= 0.001 * total, worse / total
    assert sum(f["pixels_replaced"] for f in rep.temporal) < 1000


def test_sensor_refutes_only_off_the_glass_and_only_a_move_away_from_it() -> None:
    """The rule itself: off the glass the sensor refutes a scene depth that is off it by more
    than TEMPORAL_AGREE_REL and more than the frame's own depth is; on the glass (a see-through
    sensor) and without a mask it refutes nothing."""
    from glassrecon_core.nav.temporal import _sensor_refutes

    raw = np.array([5.0, 5.0, 5.0, 5.0, 0.0, 5.0], np.float32)
    depth = np.array([5.0, 5.0, 4.0, 5.0, 5.0, 5.0], np.float32)
    scene = np.array([2.0, 4.8, 4.5, 2.0, 2.0, 2.0], np.float32)
    glass = np.array([False, False, False, False, False, True])
    # refuted: 2 m against a 5 m sensor; not: within 8 %, nearer the sensor than the frame
    # (4.5 against 4.0), no sensor reading, glass
    np.testing.assert_array_equal(_sensor_refutes(depth, raw, scene, glass),
                                  [True, False, False, True, False, False])
    assert not _sensor_refutes(depth, raw, scene, None).any()
