from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from app.cli import main
from glassrecon_core.io import dataset as ds
from tests.scenes import write_foreign_dataset


def test_groundtruth_on_a_dataset_written_by_another_tool(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenes = write_foreign_dataset(tmp_path)
    assert main(["groundtruth", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "ground truth for 2/2 samples (4 planes" in out
    for stem, sc in scenes.items():
        gt = np.load(tmp_path / "evaluation_depths" / "depths_npy" / f"{stem}.npy")
        assert gt.dtype == np.float32
        glass = sc.mask > 0
        absrel = np.mean(np.abs(gt[glass] - sc.true_glass_m[glass]) / sc.true_glass_m[glass])
        assert absrel < 0.01, (stem, absrel)
        assert (tmp_path / "completed_depths" / f"{stem}.npy").exists()
    report = json.loads((tmp_path / "groundtruth_report.json").read_text())
    assert set(report["samples"]) == {"room_a", "room_b"}
    inst = report["samples"]["room_b"]["instances"]
    assert [i["mask_id"] for i in inst] == [1, 2]  # matched by hull (no mask_id in the file)
    assert all(i["rms_m"] < 0.01 for i in inst)


def test_groundtruth_out_dir_and_bad_sample_is_skipped(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = tmp_path / "data"
    write_foreign_dataset(data)
    (data / "sensor_depths" / "room_b.png").write_bytes(b"garbage")
    out = tmp_path / "gt"
    assert main(["groundtruth", str(data), "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert "skipped room_b:" in cap.err and "sensor_depths/room_b.png: unreadable" in cap.err
    assert (out / "evaluation_depths" / "depths_npy" / "room_a.npy").exists()
    assert not (data / "evaluation_depths").exists()
    report = json.loads((out / "groundtruth_report.json").read_text())
    assert "room_b" in report["failed"]


def test_errors_are_one_line_without_traceback(tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "app", "groundtruth", str(tmp_path / "nope")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f"glassrecon groundtruth: error: dataset folder not found: {tmp_path / 'nope'}"
    ]
    (tmp_path / "images").mkdir()
    r = subprocess.run(
        [sys.executable, "-m", "app", "groundtruth", str(tmp_path)], capture_output=True, text=True
    )
    assert r.returncode == 2 and "no sample" in r.stderr and "Traceback" not in r.stderr


def test_export_ply(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write_foreign_dataset(tmp_path)
    out = tmp_path / "raw.ply"
    assert (
        main(["export-ply", str(tmp_path), "room_a", "--depth", "raw", "--out", str(out), "--stride", "2"])
        == 0
    )
    cloud = trimesh.load(out)
    assert 0 < len(cloud.vertices) <= 160 * 120
    assert main(["export-ply", str(tmp_path), "room_a", "--depth", "gt", "--out", str(out)]) == 2
    assert "run 'glassrecon groundtruth' first" in capsys.readouterr().err
    assert main(["groundtruth", str(tmp_path)]) == 0
    assert main(["export-ply", str(tmp_path), "room_a", "--depth", "gt", "--out", str(out)]) == 0
    gt = ds.read_gt(tmp_path / "evaluation_depths" / "depths_npy" / "room_a.npy")
    assert len(trimesh.load(out).vertices) == int((gt > 0).sum())


def test_every_command_has_help() -> None:
    r = subprocess.run([sys.executable, "-m", "app", "--help"], capture_output=True, text=True)
    assert r.returncode == 0
    for cmd in ("groundtruth", "export-ply"):
        h = subprocess.run([sys.executable, "-m", "app", cmd, "--help"], capture_output=True, text=True)
        assert h.returncode == 0 and "usage: glassrecon " + cmd in h.stdout
