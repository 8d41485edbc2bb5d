"""The toy method of tests/core/test_method_registry.py, registered in-process, in the
CLI's ``--method`` choices and runs (``glassrecon align`` / ``eval`` through ``app.cli.main``),
in the OpenAPI schema of a freshly created app, in ``GET /api/meta``, in the align route
and in a benchmark job run to completion by the jobs API."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from glassrecon_core.alignment import MethodSpec, method_names
from tests.core.test_method_registry import TOY, _images, toy_method


@pytest.fixture
def toy() -> Iterator[MethodSpec]:
    with toy_method() as spec:
        yield spec


# ----------------------------------------------------------------------------- CLI


def test_the_cli_offers_and_runs_the_toy(toy: MethodSpec, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    from app.cli import build_parser, main
    from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

    align_parser = build_parser()._subparsers._group_actions[0].choices["align"]  # type: ignore[union-attr]
    method = next(a for a in align_parser._actions if a.dest == "method")
    assert TOY in method.choices  # type: ignore[operator]
    prior, raw = _images()
    np.save(tmp_path / "prior.npy", prior)
    np.save(tmp_path / "raw.npy", raw)
    out = tmp_path / "out.npy"
    assert main(["align", "--raw", str(tmp_path / "raw.npy"), "--prior", str(tmp_path / "prior.npy"),
                 "--out", str(out), "--method", TOY]) == 0
    assert "method toy" in capsys.readouterr().out
    np.testing.assert_allclose(np.load(out), raw, rtol=1e-5)

    root = tmp_path / "ds"
    write_synthetic_dataset(root, count=2, seed=0, config=SceneConfig(width=96, height=72))
    report = tmp_path / "report.json"
    assert main(["eval", str(root), "--prior", "synthetic-depth", "--methods", f"global,{TOY}",
                 "--option", f"{TOY}.quantile=0.4", "--json", str(report)]) == 0
    data = json.loads(report.read_text())
    assert set(data["methods"]) == {"global", TOY}, data["methods"].keys()
    assert data["methods"][TOY]["all"]["absrel"] is not None
    assert main(["eval", str(root), "--prior", "synthetic-depth", "--methods", TOY,
                 "--option", f"{TOY}.quantile=2"]) == 2
    assert "options.quantile" in capsys.readouterr().err


# ----------------------------------------------------------------------------- web app


def _wait_done(client: Any, h: dict[str, str], prior: str, timeout: float = 60) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while True:
        st = client.get(f"/api/benchmark/{prior}", headers=h).json()
        if st["job"] and st["job"]["status"] not in ("queued", "running"):
            return st
        assert time.monotonic() < deadline, st
        time.sleep(0.1)


def test_a_fresh_app_serves_the_toy(toy: MethodSpec, dataset_dir: Path) -> None:
    import sqlalchemy as sa

    from app.models import Sample
    from app.services.jobs import BenchmarkJobs, sample_statuses
    from tests.app.conftest import STEMS, make_env

    env = make_env(dataset_dir)
    try:
        h = env.h("annotator")
        # the API schema: the request models list the toy and its options
        schemas = env.client.get("/openapi.json", headers=env.h("admin")).json()["components"]["schemas"]
        assert TOY in schemas["AlignIn"]["properties"]["methods"]["items"]["enum"]
        toy_in = schemas["ToyOptionsIn"]
        assert set(toy_in["properties"]) == {"quantile", "steps"} and toy_in["additionalProperties"] is False
        q = next(s for s in toy_in["properties"]["quantile"]["anyOf"] if s.get("type") == "number")
        assert q["minimum"] == 0.0 and q["maximum"] == 1.0
        assert "toy" in schemas["MethodOptions"]["properties"]
        assert any(p["name"] == "method" and TOY in p["schema"].get("enum", ())
                   for p in env.app.openapi()["paths"][
                       "/api/samples/{stem}/align/{prior}/{method}/depth.png"]["get"]["parameters"])
        # GET /api/meta: the pages' method list
        meta = env.client.get("/api/meta", headers=h).json()
        names = [m["name"] for m in meta["methods"]]
        assert names == list(method_names()) and names[-1] == TOY
        entry = meta["methods"][-1]
        assert entry["options"]["properties"]["quantile"]["maximum"] == 1.0
        assert entry["mask_statements"]["blind"] == "glass mask not used (blind, as published)"
        # the align route runs it, with its options, and refuses others' options for it
        body = {"prior": "synthetic-depth", "methods": ["global", TOY],
                "options": {TOY: {"quantile": 0.3}}}
        r = env.client.post(f"/api/samples/{STEMS[0]}/align", json=body, headers=h)
        assert r.status_code == 200, r.text
        got = {m["method"]: m for m in r.json()["methods"]}
        assert got[TOY]["request"]["options"] == {"quantile": 0.3} and got[TOY]["scale"] > 0
        png = env.client.get(got[TOY]["urls"]["depth"], headers=h)
        assert png.status_code == 200 and png.headers["content-type"] == "image/png"
        bad = env.client.post(f"/api/samples/{STEMS[0]}/align", headers=h,
                              json={**body, "options": {TOY: {"iterations": 3}}})
        assert bad.status_code == 422, bad.text
        # a benchmark job runs it to completion (in threads: the toy lives in this process;
        # worker processes get plugin methods from the glassrecon.methods entry points)
        with env.services.db.write() as s:
            s.execute(sa.update(Sample).values(status="accepted"))
        db = env.services.db
        env.services.jobs = BenchmarkJobs(env.root, env.services.settings.cache_dir,
                                          executor="thread", statuses_of=lambda: sample_statuses(db))
        r = env.client.post("/api/benchmark/synthetic-depth", headers=h,
                            json={"methods": [TOY], "options": {TOY: {"steps": 2}}})
        assert r.status_code == 202, r.text
        st = _wait_done(env.client, h, "synthetic-depth")
        assert st["job"]["status"] == "done", st
        res = env.client.get("/api/benchmark/synthetic-depth/result.json", headers=h).json()
        assert list(res["methods"]) == [TOY] and res["methods"][TOY]["all"]["absrel"] is not None
    finally:
        env.services.jobs.shutdown()
        env.client.close()
        env.services.db.dispose()


def test_one_default_method_for_the_core_the_cli_and_the_pages(dataset_dir: Path) -> None:
    """``DEFAULT_METHOD`` is the one place the default is written: a request without a
    method, ``align --method`` and ``correct --method`` default to it, and ``GET /api/meta``
    tells the pages (static/js/request.js reads ``default_method``)."""
    from app.cli import build_parser
    from glassrecon_core.alignment import DEFAULT_METHOD, AlignRequest
    from tests.app.conftest import make_env

    assert AlignRequest().method == DEFAULT_METHOD and DEFAULT_METHOD in method_names()
    subs = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    for cmd in ("align", "correct"):
        action = next(a for a in subs[cmd]._actions if a.dest == "method")
        assert action.default == DEFAULT_METHOD, cmd
        assert f"default {DEFAULT_METHOD}" in (action.help or ""), cmd
    env = make_env(dataset_dir)
    try:
        meta = env.client.get("/api/meta", headers=env.h("annotator")).json()
        assert meta["default_method"] == DEFAULT_METHOD
    finally:
        env.services.jobs.shutdown()
        env.client.close()
        env.services.db.dispose()
    js = (Path(__file__).resolve().parents[2] / "static/js/request.js").read_text()
    assert '"robust"' not in js and "META.default_method" in js
