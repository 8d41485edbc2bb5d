"""Ground-truth provenance and the honest tables (issue 22): ``planes`` against GT built
from clicked frame points is agreement, marked and out of the best values; against exact
synthetic planes it is scored normally; sensor numbers carry their coverage."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from glassrecon_core.evaluation.metrics import sensor_coverage, sensor_pixels
from glassrecon_core.evaluation.pipeline import evaluate_sample
from glassrecon_core.evaluation.provenance import (
    AGREEMENT_NOTE,
    gt_source,
    provenance_path,
    write_gt_provenance,
)
from glassrecon_core.evaluation.table import format_table, report_json, summarize
from glassrecon_core.groundtruth import build_ground_truth, write_ground_truth
from glassrecon_core.io.dataset import load_sample
from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

CFG = SceneConfig(width=160, height=120)


def _dataset(tmp_path: Path) -> Path:
    root = tmp_path / "ds"
    write_synthetic_dataset(root, count=1, seed=0, config=CFG)
    return root


def test_the_synthetic_writer_records_exact_and_a_click_rebuild_records_clicks(tmp_path: Path) -> None:
    root = _dataset(tmp_path)
    assert provenance_path(root, "synth_0000").is_file()
    assert gt_source(root, "synth_0000") == "exact"
    s = load_sample(root, "synth_0000")
    assert s.annotation is not None
    write_ground_truth(root, "synth_0000", build_ground_truth(s.depth_m, s.mask, s.intrinsics, s.annotation))
    assert gt_source(root, "synth_0000") == "clicks"


def test_a_gt_rewritten_since_falls_back_to_clicks(tmp_path: Path) -> None:
    root = _dataset(tmp_path)
    gt = root / "evaluation_depths" / "depths_npy" / "synth_0000.npy"
    np.save(gt, np.load(gt) * 1.0001)  # e.g. the web app saved the annotation again
    assert gt_source(root, "synth_0000") == "clicks"
    write_gt_provenance(root, "synth_0000", "dataset", by="test")
    assert gt_source(root, "synth_0000") == "dataset"
    (root / "annotations" / "synth_0000.json").unlink()
    provenance_path(root, "synth_0000").unlink()
    assert gt_source(root, "synth_0000") == "unknown"


def _table(root: Path) -> tuple[str, dict]:  # type: ignore[type-arg]
    r = evaluate_sample(root, "synthetic-depth", "synth_0000", methods=("robust", "planes"),
                        space="depth")
    summary = summarize([r], ["robust", "planes"])
    return format_table(summary), report_json(summary, [r], [])


def test_planes_is_marked_against_click_gt_and_scored_against_exact_gt(tmp_path: Path) -> None:
    root = _dataset(tmp_path)
    table, rep = _table(root)  # exact synthetic planes: an independent truth
    assert "‡" not in table and AGREEMENT_NOTE not in table and rep["agreement"] == []
    assert rep["samples"][0]["planes"]["independent"] is True
    s = load_sample(root, "synth_0000")
    assert s.annotation is not None
    write_ground_truth(root, "synth_0000", build_ground_truth(s.depth_m, s.mask, s.intrinsics, s.annotation))
    table, rep = _table(root)  # GT from the annotators' clicks: planes only agrees with it
    row = next(line for line in table.splitlines() if line.startswith("| planes"))
    assert row.startswith("| planes † ‡ |") and "**" not in row
    assert AGREEMENT_NOTE in table
    assert rep["agreement"] == ["planes"] and rep["agreement_note"] == AGREEMENT_NOTE
    assert rep["samples"][0]["planes"]["independent"] is False
    assert rep["samples"][0]["robust"]["independent"] is True
    assert rep["samples"][0]["gt_source"] == "clicks"


def test_sensor_numbers_carry_their_coverage() -> None:
    gt = np.full((4, 5), 2.0)
    raw = gt.copy()
    glass = np.zeros((4, 5), bool)
    glass[:, :4] = True
    raw[glass] = 0.0
    raw[0, 0] = 2.0  # one reading on the glass
    assert sensor_coverage(raw, gt, glass) == 1 / 16
    assert sensor_pixels(raw, gt) == 5
    assert np.isnan(sensor_coverage(raw, np.zeros_like(gt), glass))


def test_the_table_says_what_the_split_was_decided_on(tmp_path: Path) -> None:
    table, rep = _table(_dataset(tmp_path))
    assert "easy / hard: by the sensor's AbsRel over the pixels with both a reading and GT" in table
    assert rep["split_pixels"]["min"] > 0 and 0 <= rep["sensor_glass_coverage"] <= 1
    assert "% of the glass" in table
