"""End-to-end tests of ``glassrecon synth``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from glassrecon_core.io.dataset import list_priors, list_stems, load_sample
from glassrecon_core.synthetic import load_truth


def _run(args: list[str]) -> int:
    return main(args)


def test_synth_writes_dataset(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ds"
    rc = _run(["synth", str(out), "--count", "2", "--seed", "5", "--width", "160", "--height",
               "120", "--coverage", "large", "--failure", "no_return"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "wrote 2 samples" in text and str(out) in text and "panes" in text
    stems = list_stems(out)
    assert stems == ["synth_0000", "synth_0001"]
    assert list_priors(out) == ["synthetic-depth", "synthetic-disparity"]
    for stem in stems:
        s = load_sample(out, stem)
        assert s.rgb.shape == (120, 160, 3)
        assert s.gt_depth_m is not None
        assert (s.mask > 0).mean() >= 0.35
        assert (s.depth_m[s.mask > 0] == 0).all()
        truth = load_truth(out, stem)
        assert all(p.failure == "no_return" for p in truth.panes)
        assert (out / "annotations" / f"{stem}.json").exists()


def test_synth_refuses_non_empty_out(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ds"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    rc = _run(["synth", str(out), "--count", "1", "--seed", "1", "--width", "160", "--height", "120"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "not empty" in err and "--overwrite" in err
    assert len(err.strip().splitlines()) == 1
    assert not (out / "images").exists()
    rc = _run(["synth", str(out), "--count", "1", "--seed", "1", "--width", "160", "--height", "120",
               "--overwrite"])
    assert rc == 0
    assert list_stems(out) == ["synth_0000"]
    assert (out / "keep.txt").exists()


def test_synth_same_seed_same_files(tmp_path: Path) -> None:
    args = ["--count", "1", "--seed", "9", "--width", "160", "--height", "120"]
    assert _run(["synth", str(tmp_path / "a"), *args]) == 0
    assert _run(["synth", str(tmp_path / "b"), *args]) == 0
    a = load_sample(tmp_path / "a", "synth_0000")
    b = load_sample(tmp_path / "b", "synth_0000")
    np.testing.assert_array_equal(a.depth_m, b.depth_m)
    np.testing.assert_array_equal(a.rgb, b.rgb)


@pytest.mark.parametrize(
    "args",
    [["--count", "0", "--seed", "1"], ["--count", "1", "--seed", "-3"],
     ["--count", "1", "--seed", "1", "--width", "8"]],
)
def test_synth_bad_arguments(tmp_path: Path, args: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    rc = _run(["synth", str(tmp_path / "x"), *args])
    assert rc == 2
    assert "error" in capsys.readouterr().err


def test_synth_out_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    assert _run(["synth", str(f), "--count", "1", "--seed", "1"]) == 2
    assert "not a folder" in capsys.readouterr().err


def test_unannotated_samples_have_no_annotation_or_gt(tmp_path: Path) -> None:
    out = tmp_path / "d"
    assert main(["synth", str(out), "--count", "3", "--seed", "1", "--width", "64", "--height", "48",
                 "--unannotated", "2"]) == 0
    assert sorted(p.name for p in (out / "annotations").iterdir()) == ["synth_0000.json"]
    assert sorted(p.name for p in (out / "evaluation_depths" / "depths_npy").iterdir()) == ["synth_0000.npy"]
    assert len(list((out / "priors" / "synthetic-depth").glob("*.npy"))) == 3
    assert main(["synth", str(tmp_path / "e"), "--count", "2", "--seed", "1", "--unannotated", "3"]) == 2
