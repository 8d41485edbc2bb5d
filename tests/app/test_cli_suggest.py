"""``glassrecon suggest``: files, resuming, --overwrite, workers, no mask, bad input."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from app.cli import main
from glassrecon_core.annotation import load_annotation
from glassrecon_core.io.dataset import load_sample
from glassrecon_core.suggest import suggest_sample, suggestion_path

from .conftest import STEMS


def _files(root: Path) -> dict[str, str]:
    return {p.name: p.read_text() for p in sorted((root / "suggestions").glob("*"))}


def test_suggest_writes_resumes_and_overwrites(dataset_dir: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    (dataset_dir / "masks" / f"{STEMS[2]}.png").unlink()
    assert main(["suggest", str(dataset_dir)]) == 0
    out = capsys.readouterr().out
    assert "in 2 samples" in out and "1 without a glass mask" in out and "0 failed" in out
    files = _files(dataset_dir)
    assert sorted(files) == [f"{STEMS[0]}.json", f"{STEMS[1]}.json"]  # no temp files left
    for stem in STEMS[:2]:
        data = json.loads(suggestion_path(dataset_dir, stem).read_text())
        assert data["stem"] == stem and data["generator"] == "glassrecon suggest"
        ann = load_annotation(suggestion_path(dataset_dir, stem))  # the annotation format
        assert all(i.source == "suggested" for i in ann.instances)
        s = load_sample(dataset_dir, stem)
        want = suggest_sample(s.depth_m, s.mask, s.intrinsics).to_json()["instances"]
        assert data["instances"] == json.loads(json.dumps(want))
        for inst in data["instances"]:
            assert {"plane", "rms_mm", "confidence", "warnings"} <= set(inst)
    # resumable: done samples are kept as they are
    marker = suggestion_path(dataset_dir, STEMS[0])
    marker.write_text(marker.read_text().replace('"glassrecon suggest"', '"kept"'))
    assert main(["suggest", str(dataset_dir)]) == 0
    assert "2 already done" in capsys.readouterr().out
    assert '"kept"' in marker.read_text()
    assert main(["suggest", str(dataset_dir), "--overwrite", "--workers", "2"]) == 0
    assert "in 2 samples" in capsys.readouterr().out
    assert _files(dataset_dir) == files  # workers give the same files


def test_suggest_reports_a_broken_sample_and_goes_on(dataset_dir: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    (dataset_dir / "sensor_depths" / f"{STEMS[1]}.png").write_bytes(b"\x89PNG garbage")
    assert main(["suggest", str(dataset_dir)]) == 0
    cap = capsys.readouterr()
    skipped = re.findall(r"skipped (\S+): ([^\r\n]*)", cap.err)  # after tqdm's bar, one line each
    assert len(skipped) == 1 and skipped[0][0] == STEMS[1] and "sensor depth" in skipped[0][1]
    assert "in 2 samples" in cap.out and "1 failed" in cap.out


@pytest.mark.parametrize(("args", "msg"), [
    (["--workers", "0"], "--workers must be at least 1"),
    (["--ring-px", "0"], "--ring-px must be an integer >= 1"),
    (["--stems", "nope"], "unknown sample(s): nope"),
    (["--depth-scale", "-1"], "--depth-scale must be positive"),
])
def test_suggest_bad_arguments_are_one_line(dataset_dir: Path, capsys: pytest.CaptureFixture[str],
                                            args: list[str], msg: str) -> None:
    assert main(["suggest", str(dataset_dir), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("glassrecon suggest: error:") and msg in err and "\n" not in err


def test_suggest_missing_dataset_and_all_failed(tmp_path: Path, dataset_dir: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["suggest", str(tmp_path / "nope")]) == 2
    assert "dataset folder not found" in capsys.readouterr().err
    for stem in STEMS:
        (dataset_dir / "intrinsics" / f"{stem}.json").write_text("{")
    assert main(["suggest", str(dataset_dir)]) == 2
    assert "every sample failed" in capsys.readouterr().err


@pytest.mark.slow  # a real LocalCluster
def test_suggest_on_a_local_dask_cluster_writes_the_same_files(
        dataset_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The executor layer (docs/scale.md): `--executor dask` on a real LocalCluster of 2
    worker processes gives the local run's files byte for byte."""
    from tests.optional import import_or_skip

    import_or_skip("distributed")
    assert main(["suggest", str(dataset_dir)]) == 0
    files = _files(dataset_dir)
    local = capsys.readouterr().out
    assert main(["suggest", str(dataset_dir), "--overwrite", "--executor", "dask",
                 "--workers", "2"]) == 0
    assert capsys.readouterr().out == local  # same counts, same summary
    assert _files(dataset_dir) == files
