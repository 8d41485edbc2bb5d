"""One eval pipeline (issue 25): the align-and-score entry is its own core module,
``evaluation.pipeline``, not the Table I module; ``glassrecon eval`` and the server's
benchmark jobs both run it (plan, per-sample task, finish) and assemble nothing of their own."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import pytest

from glassrecon_core.alignment.request import requests_for
from glassrecon_core.errors import GlassReconError
from glassrecon_core.evaluation import pipeline, table
from glassrecon_core.evaluation.pipeline import EvalRun, evaluate_sample, plan_eval
from glassrecon_core.evaluation.table import (
    SampleResult,
    SkippedSample,
    csv_rows,
    format_table,
    report_json,
    summarize,
)
from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

REPO = Path(__file__).resolve().parents[2]
PRIOR = "synthetic-depth"
CFG = SceneConfig(width=64, height=48)
#: The steps of an evaluation that only the pipeline may put together.
ASSEMBLY = {"evaluate_sample", "evaluate_sample_safe", "summarize", "report_json", "csv_rows",
            "format_table"}


def _dataset(tmp_path: Path, count: int = 3) -> Path:
    root = tmp_path / "ds"
    write_synthetic_dataset(root, count=count, seed=4, config=CFG)
    return root


def _numbers(r: SampleResult) -> tuple[object, ...]:
    return (r.stem, r.split, r.sensor_absrel, r.gt_source,
            {m: (x.scale, x.shift, x.all_m, x.glass, x.request) for m, x in r.methods.items()})


def test_the_pipeline_gives_what_its_pieces_give(tmp_path: Path) -> None:
    root = _dataset(tmp_path)
    (root / "evaluation_depths" / "depths_npy" / "synth_0002.npy").unlink()  # lacks GT
    plan = plan_eval(root, PRIOR)
    assert plan.root.is_absolute() and plan.space == "depth" and not plan.metric
    assert plan.stems == ("synth_0000", "synth_0001") and plan.lacking == ("synth_0002",)
    reqs = requests_for(["global", "robust"], seed=1, use_mask=True)
    task = plan.task(reqs)
    outcomes = [task(s) for s in reversed(plan.stems)] + [SkippedSample("synth_0009", "gone")]
    run = plan.finish(reqs, outcomes)
    assert isinstance(run, EvalRun) and [r.stem for r in run.results] == list(plan.stems)
    want = [evaluate_sample(root, PRIOR, s, requests=reqs, space="depth") for s in plan.stems]
    assert [_numbers(r) for r in run.results] == [_numbers(r) for r in want]  # all but the timings
    summary = summarize(run.results, ["global", "robust"])
    assert run.summary == summary and run.lacking == 1
    assert summary.methods == summarize(want, ["global", "robust"]).methods
    assert run.report() == report_json(summary, run.results, [SkippedSample("synth_0009", "gone")],
                                       requests=reqs)
    assert run.rows() == csv_rows(run.results)
    assert run.title(which="accepted: ") == (
        "prior synthetic-depth (depth): accepted: 2 samples (easy "
        f"{summary.n_easy}, hard {summary.n_hard}), 1 skipped, 1 without GT or prior")
    assert run.table("T") == format_table(summary, title="T")
    one = dataclasses.replace(run, results=run.results[:1], skipped=())
    s = one.summary
    assert one.title(suffix="; seed 1").endswith(
        f"1 sample (easy {s.n_easy}, hard {s.n_hard}), 0 skipped, 1 without GT or prior; seed 1")


def test_a_bad_sample_is_skipped_and_bad_requests_fail_before_any_work(tmp_path: Path) -> None:
    root = _dataset(tmp_path, count=1)
    plan = plan_eval(root, PRIOR)
    (root / "priors" / PRIOR / "synth_0000.npy").write_bytes(b"not an array")
    out = plan.task(requests_for(["global"]))("synth_0000")
    assert isinstance(out, SkippedSample) and out.stem == "synth_0000" and out.reason
    with pytest.raises(GlassReconError, match="requested twice"):
        plan.task([*requests_for(["global"]), *requests_for(["global"])])
    with pytest.raises(GlassReconError, match="unknown space"):
        plan_eval(root, PRIOR, space="metres")


def _defined(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return {n.name for n in tree.body if isinstance(n, ast.FunctionDef | ast.ClassDef)}


def _called(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Call):
            f = node.func
            names.add(f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else "")
        elif isinstance(node, ast.Attribute | ast.Name) and isinstance(node.ctx, ast.Load):
            names.add(node.attr if isinstance(node, ast.Attribute) else node.id)
    return names


def test_the_align_and_score_entry_is_not_in_the_table_module() -> None:
    entry = {"evaluate_arrays", "evaluate_method", "evaluate_sample", "evaluate_sample_safe",
             "resolve_space", "eligible_stems", "request_list", "sensor_facts"}
    assert entry <= _defined(Path(pipeline.__file__)), "the entry lives in evaluation/pipeline.py"
    assert not entry & _defined(Path(table.__file__)), "the Table I module only aggregates"


@pytest.mark.parametrize("consumer", ["app/cli/alignment.py", "app/services/jobs.py"])
def test_the_cli_and_the_jobs_run_the_pipeline_and_assemble_nothing(consumer: str) -> None:
    used = _called(REPO / consumer)
    assert {"plan_eval", "task", "finish"} <= used, f"{consumer} runs evaluation.pipeline"
    assert not used & ASSEMBLY, f"{consumer} assembles an evaluation itself: {sorted(used & ASSEMBLY)}"
