"""The links in the answers come from the routes' names (app.urls) and all work: each one
of a sample's detail, the compare answer, a benchmark status and the navigation overview
is followed and answers; the builders give exactly the app's own ``url_path_for``."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from starlette.routing import NoMatchFound

from app import urls
from app.services.jobs import BenchmarkJobs
from glassrecon_core.alignment.request import AlignRequest

from .conftest import STEMS, Env

PRIOR = "synthetic-depth"
STEM = STEMS[0]


def _follow(env: Env, link: str, who: str = "admin") -> int:
    """The status of GET ``link`` (redirects followed), as a signed-in user."""
    assert link.startswith("/") and "//" not in link, link
    r = env.client.get(link, headers=env.h(who), follow_redirects=True)
    return r.status_code


def test_builders_give_the_apps_own_paths(env: Env) -> None:
    app = env.app
    req = AlignRequest("robust", seed=3, use_mask=True, options={"iterations": 4})
    assert urls.sample_link("sample_detail", STEM) == app.url_path_for("sample_detail", stem=STEM)
    assert urls.sample_link("get_annotation", STEM) == f"/api/samples/{STEM}/annotation"
    assert urls.depth_png(STEM, "raw") == app.url_path_for("depth", stem=STEM, kind="raw")
    assert urls.aligned_png(STEM, PRIOR, "local", "error") == app.url_path_for(
        "error_map_png", stem=STEM, prior=PRIOR, method="local")
    assert urls.benchmark_result(PRIOR, "csv") == app.url_path_for("benchmark_csv", prior=PRIOR)
    assert urls.nav_file("raw", "map.png") == app.url_path_for("nav_file", name="raw", file="map.png")
    assert urls.nav_compare() == app.url_path_for("nav_compare")
    assert urls.viewer_link(STEM, PRIOR, req) == (
        f"{app.url_path_for('viewer_page')}?stem={STEM}&prior={PRIOR}&{req.query_string()}")
    with pytest.raises(NoMatchFound):
        urls.path_for("no_such_route")
    with pytest.raises(NoMatchFound):  # a route's parameters are checked too
        urls.path_for("depth", stem=STEM)


def test_query_values_are_escaped() -> None:
    link = urls.depth_png(STEM, "raw", query=[("min", "1e+20"), ("max", "a b&c")])
    assert link.endswith("/depth/raw.png?min=1e%2B20&max=a%20b%26c")
    assert urls.sample_link("rgb", STEM, query=[]) == f"/api/samples/{STEM}/rgb.png"


def test_every_link_of_a_sample_detail_works(env: Env) -> None:
    detail = env.client.get(f"/api/samples/{STEM}", headers=env.h("admin")).json()
    links = detail["urls"]
    assert {"rgb", "mask", "depth_raw", "depth_gt", "sensor_depth", "annotation", "fit",
            "review", f"depth_prior-{PRIOR}"} <= set(links)
    for key, link in links.items():
        if key == "fit":
            r = env.client.post(link, json={"instances": []}, headers=env.h("admin"))
            assert r.status_code == 200, (key, link)
        elif key == "review":  # POST only: the path exists (405 for a GET, not 404)
            assert env.client.get(link, headers=env.h("admin")).status_code == 405
        else:
            assert _follow(env, link) == 200, (key, link)


def test_every_link_of_the_compare_answer_works(env: Env) -> None:
    r = env.client.post(f"/api/samples/{STEM}/align", headers=env.h("annotator"),
                        json={"prior": PRIOR, "methods": ["global", "robust"], "seed": 2,
                              "use_mask": True, "options": {"robust": {"iterations": 4}}})
    assert r.status_code == 200, r.text
    res = r.json()
    links = [*res["urls"].values(), *(u for m in res["methods"] for u in m["urls"].values())]
    assert len(links) == 5 + 2 * 3
    for link in links:
        assert _follow(env, link, "annotator") == 200, link
    robust = res["methods"][1]
    # the 3D link lands on the path form carrying the same request
    landed = env.client.get(robust["urls"]["viewer"], headers=env.h("annotator"),
                            follow_redirects=False)
    assert landed.status_code == 303
    assert landed.headers["location"] == (
        f"/viser/sample/{STEM}/{PRIOR}/"
        f"{AlignRequest('robust', seed=2, use_mask=True, options={'iterations': 4}).query_string()}/")


def test_benchmark_result_links_work(env: Env) -> None:
    env.services.jobs = BenchmarkJobs(env.root, env.services.settings.cache_dir, executor="thread",
                                      statuses_of=lambda: dict.fromkeys(STEMS, "accepted"))
    h = env.h("annotator")
    assert env.client.post(f"/api/benchmark/{PRIOR}", json={"methods": ["global"]},
                           headers=h).status_code == 202
    env.services.jobs.wait(PRIOR, timeout=60)
    st = env.client.get(f"/api/benchmark/{PRIOR}", headers=h).json()
    assert st["job"]["status"] == "done", st
    assert set(st["result"]["urls"]) == {"json", "csv"}
    for link in st["result"]["urls"].values():
        assert _follow(env, link, "annotator") == 200, link


def _png(path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.zeros((4, 6, 3), np.uint8))


def _nav_folder(root: Path) -> None:
    raw = root / "nav" / "raw"
    _png(raw / "map.png")
    _png(raw / "path.png")
    (raw / "map.yaml").write_text("image: map.pgm\nresolution: 0.05\n")
    (raw / "map_info.json").write_text(json.dumps({
        "depth": "raw", "resolution_m": 0.05, "size": [6, 4], "origin": [0.0, 0.0, 0.0],
        "band_m": [0.1, 1.5], "frames": 20, "cells": {"occupied": 3, "free": 20, "unknown": 1}}))
    (raw / "path.json").write_text(json.dumps({
        "found": True, "length_m": 2.5, "start_xy": [0, 0], "goal_xy": [1, 2], "radius_m": 0.2,
        "unknown": "blocked", "reason": None, "n_cells": 40, "waypoints_xy": [[0, 0]]}))
    odd = root / "nav" / "odd"  # hand-edited facts of the wrong kind, a plan that is no object
    _png(odd / "map.png")
    (odd / "map.yaml").write_text("image: map.pgm\n")
    (odd / "map_info.json").write_text(json.dumps({"resolution_m": "fine", "frames": "many"}))
    (odd / "path.json").write_text("[1, 2]")
    _png(root / "nav" / "compare.png")


def test_every_link_of_the_nav_overview_works(env: Env) -> None:
    _nav_folder(env.root)
    r = env.client.get("/api/nav", headers=env.h("annotator"))
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["compare"] == "/api/nav/compare.png"
    raw, odd = body["maps"]
    assert raw["name"] == "raw" and raw["plan"]["length_m"] == 2.5 and raw["frames"] == 20
    assert raw["image"] == "/api/nav/raw/path.png"
    assert set(raw["files"]) == {"map.png", "path.png", "map.yaml", "map_info.json", "path.json"}
    # facts that are not what map_info.json should hold are left out, not passed on
    assert odd["name"] == "odd" and odd["resolution_m"] is None and odd["frames"] is None
    assert odd["plan"] is None and odd["depth"] == "odd"
    links: list[Any] = [body["compare"], *(u for m in body["maps"] for u in m["files"].values())]
    for link in links:
        assert _follow(env, link, "annotator") == 200, link


def test_an_unreadable_job_state_is_ignored(env: Env) -> None:
    state = env.root / ".glassrecon" / "benchmark" / PRIOR
    state.mkdir(parents=True)
    (state / "job.json").write_text(json.dumps({"id": 7, "status": "exploded", "heartbeat": time.time()}))
    st = env.client.get(f"/api/benchmark/{PRIOR}", headers=env.h("annotator"))
    assert st.status_code == 200 and st.json()["job"] is None
    (state / "result.json").write_text(json.dumps({"job": {"id": "x"}, "methods": "none"}))
    r = env.client.get(f"/api/benchmark/{PRIOR}/result.json", headers=env.h("annotator"))
    assert r.status_code == 404 and "unreadable" in r.json()["detail"]
