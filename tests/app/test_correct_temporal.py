"""``glassrecon correct --temporal`` end to end: the flag's forms and messages, frames
corrected alone said on stderr, and an imported TUM RGB-D recording (with poses) corrected
with --temporal and then mapped."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.cli import main
from glassrecon_core.io.dataset import (
    PriorInfo,
    list_stems,
    load_sample,
    read_depth_png,
    write_prior,
    write_prior_info,
)
from glassrecon_core.nav.sequence import format_tum_trajectory
from glassrecon_core.synthetic.lobby import SequenceConfig, SyntheticSequence, generate_sequence

PRIOR = "synthetic-depth"


@pytest.fixture(scope="module")
def synthetic() -> SyntheticSequence:
    return generate_sequence(3, frames=40, config=SequenceConfig(prior_failures=3))


def _tum_folder(seq: SyntheticSequence, src: Path) -> list[str]:
    """The walk as a TUM RGB-D folder (rgb/, depth/ at 5000 units per meter, rgb.txt,
    depth.txt, groundtruth.txt) plus a camera file; returns the colour stamps' text."""
    (src / "rgb").mkdir(parents=True)
    (src / "depth").mkdir()
    t0 = 1305031102.0
    rgb, dep, stamps = ["# color images"], ["# depth maps"], []
    for i, f in enumerate(seq.frames):
        t = f"{t0 + i / 10:.6f}"
        cv2.imwrite(str(src / "rgb" / f"{t}.png"), f.sample.rgb[..., ::-1])
        units = np.round(f.sample.depth_m.astype(np.float64) * 5000)
        cv2.imwrite(str(src / "depth" / f"{t}.png"), np.where(units <= 65535, units, 0).astype(np.uint16))
        rgb.append(f"{t} rgb/{t}.png")
        dep.append(f"{t} depth/{t}.png")
        stamps.append(t)
    (src / "rgb.txt").write_text("\n".join(rgb) + "\n")
    (src / "depth.txt").write_text("\n".join(dep) + "\n")
    poses = np.stack([f.T_world_camera for f in seq.frames])
    (src / "groundtruth.txt").write_text(
        format_tum_trajectory([t0 + i / 10 for i in range(len(seq.frames))], poses))
    k = seq.frames[0].sample.intrinsics
    (src.parent / "camera.json").write_text(json.dumps(
        {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": k.width, "height": k.height}))
    return stamps


def test_imported_tum_recording_corrected_with_temporal_then_mapped(
        synthetic: SyntheticSequence, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "recording"
    stamps = _tum_folder(synthetic, src)
    seq = tmp_path / "imported"
    assert main(["import", "tum", str(src), str(seq), "--intrinsics", str(tmp_path / "camera.json")]) == 0
    stems = list_stems(seq)
    assert len(stems) == len(stamps)
    write_prior_info(seq, PriorInfo(name=PRIOR, space="depth", model="synthetic"))
    for stem, f in zip(stems, synthetic.frames, strict=True):
        write_prior(seq, PRIOR, stem, f.prior_depth)
    capsys.readouterr()
    assert main(["correct", str(seq), "--prior", PRIOR, "--temporal"]) == 0  # bare: causal
    out = capsys.readouterr().out
    assert "temporal (causal): " in out and "0 corrected alone" in out
    assert f"uncertainty (one sigma, meters) per frame in {seq.absolute() / 'uncertainty'}" in out
    report = json.loads((seq / "temporal_report.json").read_text())
    assert report["mode"] == "causal" and report["summary"]["alone"] == 0
    assert json.loads((seq / "corrected_depths" / "correction.json").read_text())["temporal"] == "causal"
    failing = [i for i, f in enumerate(synthetic.frames) if f.prior_failure]
    for i in failing:  # the imported frames whose prior sees through get the pane back
        f = synthetic.frames[i]
        gt = f.sample.gt_depth_m
        assert gt is not None
        g = (f.sample.mask > 0) & (gt > 0)
        scale = load_sample(seq, stems[i], require_mask=False).depth_scale
        d = read_depth_png(seq / "corrected_depths" / f"{stems[i]}.png", scale)
        assert float((np.abs(d[g] - gt[g]) / gt[g]).mean()) < 0.1, stems[i]
        u = np.load(seq / "uncertainty" / f"{stems[i]}.npy")
        assert u.shape == d.shape and u.dtype == np.float32 and ((u == 0) == (d == 0)).all()
    pytest.importorskip("open3d")
    assert main(["map", str(seq), "--depth", "corrected", "--voxel", "0.05"]) == 0
    info = json.loads((seq / "nav" / "corrected" / "map_info.json").read_text())
    assert info["cells"]["occupied"] > 0 and info["unposed_frames"] == []


def test_correct_temporal_forms_and_alone_warnings(synthetic: SyntheticSequence, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    seq = tmp_path / "seq"
    assert main(["synth-seq", str(seq), "--frames", "16", "--seed", "1", "--width", "64", "--height", "48",
                 "--prior-failures", "2"]) == 0
    out = capsys.readouterr().out
    assert "priors that see through the glass: " in out and "--temporal" in out
    info = json.loads((seq / "priors" / PRIOR / "prior.json").read_text())
    assert len(info["prior_failures"]) == 2
    stems = list_stems(seq)
    gt = seq / "groundtruth.txt"  # the third frame loses its pose
    gt.write_text("\n".join(ln for ln in gt.read_text().splitlines() if not ln.startswith("0.200000")) + "\n")
    out_dir = tmp_path / "elsewhere"
    assert main(["correct", str(seq), "--prior", PRIOR, "--temporal=both", "--out", str(out_dir)]) == 0
    cap = capsys.readouterr()
    assert "temporal (both): " in cap.out and "1 corrected alone" in cap.out
    assert f"glassrecon correct: warning: {stems[2]}: corrected alone (no pose)" in cap.err
    report = json.loads((out_dir / "temporal_report.json").read_text())
    assert report["mode"] == "both" and [f["stem"] for f in report["frames"] if f["alone"]] == [stems[2]]
    assert sorted(p.stem for p in (out_dir / "uncertainty").iterdir()) == stems
    assert main(["correct", str(seq), "--prior", PRIOR]) == 0  # without --temporal: uncertainty, no report
    assert sorted(p.stem for p in (seq / "uncertainty").iterdir()) == stems
    assert not (seq / "temporal_report.json").exists()
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["correct", str(seq), "--prior", PRIOR, "--temporal=sideways"])
    assert exc.value.code == 2
    assert main(["synth-seq", str(tmp_path / "x"), "--frames", "3", "--seed", "0",
                 "--prior-failures", "4"]) == 2
    err = capsys.readouterr().err
    assert "--prior-failures must be in [0, --frames 3], got 4" in err and not (tmp_path / "x").exists()
