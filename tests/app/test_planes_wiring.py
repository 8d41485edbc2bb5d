"""The ``planes`` method where methods are offered: compare (and its PNGs), benchmark jobs,
``eval``, ``correct`` and the 3D view; and the source of each pane in the 3D view."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.cli import main
from app.viewer.scene import PriorInput, SceneView, build_sample_scene, label_node
from app.viewer.server import ALIGN_METHODS
from glassrecon_core.alignment import MASK_NOTE
from glassrecon_core.alignment.request import AlignRequest
from glassrecon_core.annotation import Annotation
from glassrecon_core.errors import AlignmentError
from glassrecon_core.evaluation.pipeline import evaluate_sample
from glassrecon_core.io import dataset
from glassrecon_core.nav.sequence import correct_frame
from tests.app.conftest import STEMS, Env

STEM = STEMS[1]
PRIOR = "synthetic-depth"


def test_compare_offers_planes_and_matches_the_evaluation(env: Env) -> None:
    r = env.client.post(f"/api/samples/{STEM}/align", headers=env.h("reviewer"),
                        json={"prior": PRIOR, "methods": ["robust", "planes"]})
    assert r.status_code == 200, r.text
    d = r.json()
    assert [m["method"] for m in d["methods"]] == ["robust", "planes"]
    ref = evaluate_sample(env.root, PRIOR, STEM, methods=("robust", "planes"), space="depth")
    planes = d["methods"][1]
    assert "error" not in planes, planes
    assert planes["glass"]["absrel"] == ref.methods["planes"].glass.absrel
    assert planes["scale"] == d["methods"][0]["scale"]  # the robust fit
    png = env.client.get(planes["urls"]["depth"], headers=env.h("reviewer"))
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"


def test_benchmark_job_runs_planes(env: Env) -> None:
    import sqlalchemy as sa

    from app.models import Sample

    with env.services.db.write() as s:  # the benchmark counts accepted samples by default
        s.execute(sa.update(Sample).values(status="accepted"))
    r = env.client.post(f"/api/benchmark/{PRIOR}", headers=env.h("annotator"),
                        json={"methods": ["robust", "planes"],
                              "options": {"planes": {"min_confidence": 0.5}}})
    assert r.status_code == 202, r.text
    jobs = env.services.jobs
    jobs.wait(PRIOR, timeout=120)
    res = env.client.get(f"/api/benchmark/{PRIOR}/result.json", headers=env.h("annotator")).json()
    assert set(res["methods"]) == {"robust", "planes"}
    # the job ran the planes request it recorded, and every statement marks the mask use
    assert res["requests"]["planes"] == AlignRequest(
        "planes", space="depth", options={"min_confidence": 0.5}).to_dict()
    assert MASK_NOTE in res["job"]["mask_statement"] and "| planes † |" in res["table_markdown"]
    ref = evaluate_sample(env.root, PRIOR, STEM, space="depth", requests=[
        AlignRequest("planes", options={"min_confidence": 0.5})])
    row = next(x for x in res["rows"] if x["stem"] == STEM and x["method"] == "planes")
    assert row["absrel"] == ref.methods["planes"].all_m.absrel
    bad = env.client.post(f"/api/benchmark/{PRIOR}", headers=env.h("annotator"),
                          json={"methods": ["planes"], "options": {"planes": {"min_confidence": 2}}})
    assert bad.status_code == 422 and bad.json()["field"] == "options.planes.min_confidence"  # the schema


def test_eval_table_marks_planes(dataset_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["eval", str(dataset_dir), "--prior", PRIOR, "--methods", "robust,planes"]) == 0
    out = capsys.readouterr().out
    assert "| planes † |" in out and "| robust |" in out and MASK_NOTE in out
    # its options go through the request like the others'
    assert main(["eval", str(dataset_dir), "--prior", PRIOR, "--methods", "planes",
                 "--option", "planes.min_confidence=0.5", "--json", str(dataset_dir / "e.json")]) == 0
    rep = json.loads((dataset_dir / "e.json").read_text())
    assert rep["requests"]["planes"]["options"] == {"min_confidence": 0.5}
    assert main(["eval", str(dataset_dir), "--prior", PRIOR, "--methods", "planes",
                 "--option", "planes.min_confidence=7"]) == 2
    assert "options.min_confidence" in capsys.readouterr().err


def test_correct_with_planes(dataset_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    s = dataset.load_sample(dataset_dir, STEM)
    prior = dataset.read_prior(dataset_dir, PRIOR, STEM)
    req = AlignRequest("planes", space="depth")  # blind robust fit; the planes use the mask
    c = correct_frame(prior, s.depth_m, mask=s.mask, intrinsics=s.intrinsics, request=req)
    r = correct_frame(prior, s.depth_m, method="robust")
    with pytest.raises(AlignmentError, match="glass mask and the camera intrinsics"):
        correct_frame(prior, s.depth_m, mask=s.mask, request=req)
    assert c.alignment.method == "planes" and (c.alignment.scale, c.alignment.shift) == (
        r.alignment.scale, r.alignment.shift)
    np.testing.assert_array_equal(c.depth_m[s.mask == 0], r.depth_m[s.mask == 0])
    assert main(["correct", str(dataset_dir), "--prior", PRIOR, "--method", "planes",
                 "--option", "min_confidence=0.5"]) == 0
    out = capsys.readouterr().out
    assert "corrected 3 of 3 frames" in out and "† glass mask used by the pane planes" in out
    rec = json.loads((dataset_dir / "corrected_depths" / "correction.json").read_text())
    assert rec["request"] == AlignRequest("planes", space="depth",
                                          options={"min_confidence": 0.5}).to_dict()


class _Handle:
    def __init__(self, name: str, kind: str, kwargs: dict[str, Any]) -> None:
        self.name, self.kind, self.kwargs = name, kind, kwargs
        self.visible = kwargs.get("visible", True)
        self.point_size = kwargs.get("point_size", 0.0)
        self.position = (0.0, 0.0, 0.0)

    def remove(self) -> None:
        pass


class _FakeScene:
    """Records what SceneView adds (a stand-in for viser's SceneApi)."""

    def __init__(self) -> None:
        self.handles: dict[str, _Handle] = {}

    def __getattr__(self, kind: str) -> Any:
        def add(name: str, *args: Any, **kwargs: Any) -> _Handle:
            h = _Handle(name, kind, {**kwargs, "args": args})
            self.handles[name] = h
            return h
        return add


def test_3d_view_offers_planes_and_labels_each_pane_with_its_source(dataset_dir: Path) -> None:
    assert "planes" in ALIGN_METHODS
    sample = dataset.load_sample(dataset_dir, STEM)
    assert sample.annotation is not None
    insts = sample.annotation.instances
    marked = dataclasses.replace(sample, annotation=Annotation(tuple(
        dataclasses.replace(inst, source=("suggested", "edited", "manual")[i % 3])
        for i, inst in enumerate(insts))))
    info = dataset.read_prior_info(dataset_dir, PRIOR)
    prior = PriorInput(PRIOR, dataset.read_prior(dataset_dir, PRIOR, STEM), info.space)
    sc = build_sample_scene(marked, prior=prior, request=AlignRequest("planes"))
    robust = build_sample_scene(marked, prior=prior, request=AlignRequest("robust"))
    assert not any("prior" in n for n in sc.notes)
    assert sc.layer("prior") is not None and robust.layer("prior") is not None
    assert [p.source for p in sc.panes] == [
        ("suggested", "edited", "manual")[i % 3] for i, f in enumerate(insts)
        if any(p.mask_id == f.mask_id for p in sc.panes)]
    fake = _FakeScene()
    SceneView(fake).show(sc)  # type: ignore[arg-type]
    for pane in sc.panes:
        h = fake.handles[label_node(pane.mask_id)]
        assert h.kind == "add_label" and h.kwargs["args"][0] == f"pane {pane.mask_id}: {pane.source}"
