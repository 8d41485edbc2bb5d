"""``glassrecon eval``: Table I, JSON, CSV, workers, space / metric priors, bad samples."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from glassrecon_core.evaluation.pipeline import evaluate_sample
from glassrecon_core.evaluation.table import CSV_FIELDS, summarize
from glassrecon_core.io import dataset as ds

STEMS = ["synth_0000", "synth_0001", "synth_0002"]  # tests/app/conftest.py
METRIC_KEYS = {"absrel", "delta1", "n"}
SAMPLE_KEYS = {"absrel", "delta1", "scale", "shift", "seconds", "mask_used", "independent"}


def _corrupt(root: Path, stem: str) -> None:
    (root / "sensor_depths" / f"{stem}.png").write_bytes(b"\x89PNG garbage")


def test_eval_table_json_csv_and_skipped_sample(dataset_dir: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    _corrupt(dataset_dir, STEMS[1])
    js, cs = tmp_path / "r.json", tmp_path / "r.csv"
    assert main(["eval", str(dataset_dir), "--prior", "synthetic-depth", "--json", str(js),
                 "--csv", str(cs)]) == 0
    cap = capsys.readouterr()
    assert f"skipped {STEMS[1]}:" in cap.err and "sensor depth" in cap.err
    out = cap.out
    assert "prior synthetic-depth (depth): 2 samples" in out and "1 skipped" in out
    assert "| Method | All (n=2) AbsRel | δ1 | Easy (n=" in out and "Glass only (n=" in out
    for m in ("global", "local", "robust"):
        assert f"| {m} |" in out

    rep = json.loads(js.read_text())
    assert set(rep) == {"methods", "samples", "skipped", "requests", "agreement", "agreement_note",
                        "split_pixels", "sensor_glass_coverage"}
    assert rep["requests"]["global"] == {"method": "global", "space": "auto", "seed": 0,
                                         "use_mask": False, "options": {}}
    assert set(rep["methods"]) == {"global", "local", "robust"}
    for groups in rep["methods"].values():
        assert set(groups) == {"all", "easy", "hard", "glass"}
        for g in groups.values():
            assert set(g) == METRIC_KEYS
        assert groups["all"]["n"] == 2
        assert groups["easy"]["n"] + groups["hard"]["n"] == 2
    assert [s["stem"] for s in rep["samples"]] == [STEMS[0], STEMS[2]]
    for s in rep["samples"]:
        assert set(s) == {"stem", "split", "global", "local", "robust", "gt_source", "sensor_absrel",
                          "sensor_pixels", "sensor_coverage", "sensor_glass_coverage"}
        assert s["split"] in ("easy", "hard")
        for m in ("global", "local", "robust"):
            assert set(s[m]) == SAMPLE_KEYS
            assert 0 <= s[m]["absrel"] < 1 and 0 <= s[m]["delta1"] <= 1
    assert rep["skipped"] == [{"stem": STEMS[1], "reason": rep["skipped"][0]["reason"]}]
    assert "sensor depth" in rep["skipped"][0]["reason"]
    # the table is the mean of the per-sample values
    for m in ("global", "local", "robust"):
        want = np.mean([s[m]["absrel"] for s in rep["samples"]])
        assert rep["methods"][m]["all"]["absrel"] == pytest.approx(want)

    rows = list(csv.DictReader(cs.open()))
    assert len(rows) == 2 * 3 and set(rows[0]) == set(CSV_FIELDS)
    assert {r["method"] for r in rows} == {"global", "local", "robust"}


def test_eval_matches_core_and_workers_agree(dataset_dir: Path, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    j1, j2 = tmp_path / "a.json", tmp_path / "b.json"
    assert main(["eval", str(dataset_dir), "--prior", "synthetic-disparity", "--methods",
                 "local,robust", "--json", str(j1)]) == 0
    assert "(disparity)" in capsys.readouterr().out  # --space auto read prior.json
    assert main(["eval", str(dataset_dir), "--prior", "synthetic-disparity", "--methods",
                 "local,robust", "--json", str(j2), "--workers", "2"]) == 0
    a, b = json.loads(j1.read_text()), json.loads(j2.read_text())
    assert a["methods"] == b["methods"]
    assert [s["stem"] for s in a["samples"]] == STEMS
    for sa, sb in zip(a["samples"], b["samples"], strict=True):
        for m in ("local", "robust"):
            assert (sa[m]["scale"], sa[m]["shift"]) == (sb[m]["scale"], sb[m]["shift"])
    # same numbers as the core function
    r = evaluate_sample(dataset_dir, "synthetic-disparity", STEMS[0], methods=("robust",),
                        space="disparity")
    assert r.methods["robust"].all_m.absrel == pytest.approx(a["samples"][0]["robust"]["absrel"])
    assert summarize([r], ["robust"]).methods["robust"]["all"].n == 1


def test_eval_metric_prior_allows_none(dataset_dir: Path, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    # a "metric" prior: the ground truth itself, marked metric in prior.json
    for stem in STEMS:
        gt = np.load(dataset_dir / "evaluation_depths" / "depths_npy" / f"{stem}.npy")
        ds.write_prior(dataset_dir, "oracle", stem, np.where(gt > 0, gt, 3.0))
    ds.write_prior_info(dataset_dir, ds.PriorInfo(name="oracle", space="depth", metric=True))
    js = tmp_path / "m.json"
    assert main(["eval", str(dataset_dir), "--prior", "oracle", "--json", str(js)]) == 0
    assert "| none |" in capsys.readouterr().out
    rep = json.loads(js.read_text())
    assert set(rep["methods"]) == {"global", "local", "robust", "none"}
    assert rep["methods"]["none"]["all"]["absrel"] == pytest.approx(0.0, abs=1e-6)
    assert rep["samples"][0]["none"]["scale"] == 1.0


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--prior", "synthetic-depth", "--methods", "none"], "metric"),
        (["--prior", "synthetic-depth", "--methods", "median"], "unknown method"),
        (["--prior", "nope"], "prior 'nope' not found"),
        (["--prior", "synthetic-depth", "--stems", "ghost"], "unknown sample"),
        (["--prior", "synthetic-depth", "--workers", "0"], "--workers"),
    ],
)
def test_eval_bad_arguments_are_one_line(dataset_dir: Path, capsys: pytest.CaptureFixture[str],
                                         extra: list[str], match: str) -> None:
    assert main(["eval", str(dataset_dir), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("glassrecon eval: error:") and len(err.splitlines()) == 1
    assert match in err


def test_eval_all_samples_bad_exits_2(dataset_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for stem in STEMS:
        _corrupt(dataset_dir, stem)
    assert main(["eval", str(dataset_dir), "--prior", "synthetic-depth"]) == 2
    err = capsys.readouterr().err
    assert err.count("skipped ") == 3 and "every sample was skipped" in err


def test_eval_wrong_prior_shape_is_skipped(dataset_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ds.write_prior(dataset_dir, "synthetic-depth", STEMS[2], np.ones((10, 10), np.float32))
    assert main(["eval", str(dataset_dir), "--prior", "synthetic-depth", "--methods",
                 "global", "--use-mask"]) == 0
    cap = capsys.readouterr()
    assert f"skipped {STEMS[2]}:" in cap.err and "prior is 10x10" in cap.err
    assert "2 samples" in cap.out


def test_core_helpers_parse_and_format() -> None:
    from glassrecon_core.errors import GlassReconError
    from glassrecon_core.evaluation.metrics import DepthMetrics
    from glassrecon_core.evaluation.table import EvalSummary, format_table, parse_methods

    assert parse_methods("global, robust,global") == ("global", "robust")
    assert parse_methods(["none", "local"], metric=True) == ("none", "local")
    with pytest.raises(GlassReconError, match="no method"):
        parse_methods(" , ")
    nan = DepthMetrics(float("nan"), float("nan"), 0)
    m = {"a": {"all": DepthMetrics(0.1, 0.9, 2), "easy": DepthMetrics(0.05, 1.0, 1),
               "hard": DepthMetrics(0.15, 0.8, 1), "glass": nan},
         "b": {"all": DepthMetrics(0.2, 0.95, 2), "easy": DepthMetrics(0.05, 1.0, 1),
               "hard": DepthMetrics(0.35, 0.9, 1), "glass": nan}}
    t = format_table(EvalSummary(methods=m, n_samples=2, n_easy=1, n_hard=1), title="T")
    lines = t.splitlines()
    assert lines[0] == "T" and lines[2].startswith("| Method | All (n=2) AbsRel")
    assert lines[4] == ("| a | **0.100** | 0.900 | **0.050** | **1.000** | **0.150** | 0.800 "
                        "| - | - |")
    assert lines[5].startswith("| b | 0.200 | **0.950** |")


def test_eval_takes_one_request_per_method_and_states_the_mask(
        dataset_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from glassrecon_core.alignment.request import AlignRequest

    js = tmp_path / "r.json"
    assert main(["eval", str(dataset_dir), "--prior", "synthetic-depth", "--methods", "robust,global",
                 "--seed", "3", "--use-mask", "--option", "robust.iterations=4", "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert "seed 3, glass mask used" in out
    rep = json.loads(js.read_text())
    want = AlignRequest("robust", seed=3, use_mask=True, options={"iterations": 4})
    assert AlignRequest.from_dict(rep["requests"]["robust"]) == want
    assert rep["requests"]["global"]["options"] == {} and rep["requests"]["global"]["use_mask"] is True
    ref = evaluate_sample(dataset_dir, "synthetic-depth", STEMS[0], space="depth", requests=[want])
    row = next(r for r in rep["samples"] if r["stem"] == STEMS[0])
    assert row["robust"]["absrel"] == ref.methods["robust"].all_m.absrel
    assert row["robust"]["mask_used"] is True

    assert main(["eval", str(dataset_dir), "--prior", "synthetic-depth"]) == 0
    assert "glass mask not used (blind, as published)" in capsys.readouterr().out
    for bad, match in ((["--option", "robust.bogus=1"], "options.bogus"),
                       (["--option", "robust.iterations=0"], "options.iterations"),
                       (["--option", "local.iterations=3", "--methods", "global"], "not evaluated"),
                       (["--option", "iterations"], "METHOD.NAME=VALUE")):
        assert main(["eval", str(dataset_dir), "--prior", "synthetic-depth", *bad]) == 2
        assert match in capsys.readouterr().err
