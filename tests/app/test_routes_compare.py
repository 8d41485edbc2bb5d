"""POST /api/samples/{stem}/align and its PNGs: methods, errors, caching, ETags."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from app.services import compare as compare_mod
from glassrecon_core.alignment import Method
from glassrecon_core.evaluation import errormap
from glassrecon_core.evaluation.pipeline import evaluate_sample
from glassrecon_core.io import dataset
from tests.app.conftest import STEMS, Env, H, W

STEM = STEMS[1]
PRIOR = "synthetic-depth"
URL = f"/api/samples/{STEM}/align"
ALL3: list[Method] = ["global", "local", "robust"]


def _align(env: Env, body: dict[str, Any], who: str = "annotator", stem: str = STEM) -> Any:
    return env.client.post(f"/api/samples/{stem}/align", json=body, headers=env.h(who))


def _png(content: bytes) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(content, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None
    return img[..., ::-1]


def test_align_every_method_matches_the_evaluation(env: Env) -> None:
    r = _align(env, {"prior": PRIOR, "methods": ALL3})
    assert r.status_code == 200, r.text
    d = r.json()
    assert d["stem"] == STEM and d["prior"] == PRIOR and d["space"] == "depth" and d["has_gt"]
    assert (d["width"], d["height"]) == (W, H)
    assert [m["method"] for m in d["methods"]] == ALL3
    ref = evaluate_sample(env.root, PRIOR, STEM, methods=ALL3, space="depth")
    assert d["split"] == ref.split
    for m in d["methods"]:
        want = ref.methods[m["method"]]
        assert m["scale"] == want.scale and m["shift"] == want.shift
        assert m["image"]["absrel"] == want.all_m.absrel and m["image"]["delta1"] == want.all_m.delta1
        assert m["glass"]["absrel"] == want.glass.absrel and m["glass"]["n"] == want.glass.n > 0
        assert m["seconds"] > 0 and m["cached"] is False
        assert m["urls"]["viewer"] == (f"/viser/?stem={STEM}&prior={PRIOR}&method={m['method']}"
                                       "&space=auto&seed=0&use_mask=false")
        assert m["request"] == {"method": m["method"], "space": "auto", "seed": 0, "use_mask": False,
                                "options": {}}
        assert m["use_mask"] is False and m["mask_used"] is False
        assert m["mask_statement"].startswith("glass mask not used")
        assert m["urls"]["depth"].startswith(f"{URL}/{PRIOR}/{m['method']}/depth.png?")
        assert f"max={d['error_range']['max']:g}" in m["urls"]["error"]
    assert 0 < d["error_range"]["max"] <= 1 and d["error_range"]["unit"] == "relative"
    assert d["depth_range"]["min"] < d["depth_range"]["max"]
    assert d["sensor"]["image"]["absrel"] > 0 and d["glass_pixels"] > 0


def test_align_disparity_prior_and_default_methods(env: Env) -> None:
    r = _align(env, {"prior": "synthetic-disparity"})
    assert r.status_code == 200, r.text
    d = r.json()
    assert d["space"] == "disparity" and [m["method"] for m in d["methods"]] == ALL3
    assert all(0 < m["image"]["absrel"] < 0.5 for m in d["methods"])


def test_bad_prior_is_404(env: Env) -> None:
    for name in ("no-such-prior", "../etc", ".hidden"):
        r = _align(env, {"prior": name, "methods": ["global"]})
        assert r.status_code == 404, (name, r.text)
        assert "no prior named" in r.json()["detail"]
    (env.root / "priors" / PRIOR / f"{STEM}.npy").unlink()
    r = _align(env, {"prior": PRIOR, "methods": ["global"]})
    assert r.status_code == 404 and "no values for sample" in r.json()["detail"]
    r = env.client.get(f"{URL}/nope/global/depth.png", headers=env.h("annotator"))
    assert r.status_code == 404


def test_bad_method_is_422(env: Env) -> None:
    r = _align(env, {"prior": PRIOR, "methods": ["global", "magic"]})
    assert r.status_code == 422 and r.json()["field"] == "methods[1]"
    r = _align(env, {"prior": PRIOR, "methods": ["none"]})  # the prior is not metric: its state
    assert r.status_code == 409 and r.json()["field"] == "methods" and "metric" in r.json()["detail"]
    r = _align(env, {"prior": PRIOR, "methods": []})
    assert r.status_code == 422 and r.json()["field"] == "methods"
    r = _align(env, {"prior": PRIOR, "methods": ["global"], "extra": 1})
    assert r.status_code == 422
    r = env.client.get(f"{URL}/{PRIOR}/magic/error.png", headers=env.h("annotator"))
    assert r.status_code == 422 and r.json()["field"] == "method"


def test_unknown_and_invalid_sample(env: Env) -> None:
    assert _align(env, {"prior": PRIOR}, stem="synth_9999").status_code == 404
    assert _align(env, {"prior": PRIOR}, stem="bad name!").status_code == 422


def test_second_call_is_a_cache_hit(env: Env) -> None:
    first = _align(env, {"prior": PRIOR, "methods": ALL3}).json()
    svc = env.services.compare
    assert (svc.computed, svc.hits) == (3, 0)
    second = _align(env, {"prior": PRIOR, "methods": ALL3}).json()
    assert [m["cached"] for m in second["methods"]] == [True, True, True]
    assert (svc.computed, svc.hits) == (3, 3)
    for a, b in zip(first["methods"], second["methods"], strict=True):
        assert {k: v for k, v in a.items() if k != "cached"} == {k: v for k, v in b.items() if k != "cached"}
    cache = env.root / ".glassrecon" / "align-cache" / PRIOR / STEM
    assert sorted(p.name.split("-")[0] for p in cache.glob("*.json")) == ALL3
    meta = json.loads(next(cache.glob("local-*.json")).read_text())
    assert meta["code_version"] == compare_mod.CODE_VERSION and meta["seed"] == 0
    # another seed is another entry; the same seed again a hit
    r = _align(env, {"prior": PRIOR, "methods": ["local"], "seed": 3}).json()
    assert r["methods"][0]["cached"] is False
    assert _align(env, {"prior": PRIOR, "methods": ["local"], "seed": 3}).json()["methods"][0]["cached"]


def test_cache_survives_a_new_app_and_follows_the_inputs(env_factory: Any, tmp_path: Path) -> None:
    e1 = env_factory()
    _align(e1, {"prior": PRIOR, "methods": ["global"]})
    e2 = env_factory(f"sqlite:///{tmp_path / 'other.db'}")  # a second app on the same folder
    d = _align(e2, {"prior": PRIOR, "methods": ["global"]}).json()
    assert d["methods"][0]["cached"] is True
    # new ground truth (a re-annotation): recomputed, with other metrics
    gt_path = e2.root / "evaluation_depths" / "depths_npy" / f"{STEM}.npy"
    gt = np.load(gt_path)
    dataset.write_npy(gt_path, gt * np.float32(1.01))
    st = gt_path.stat()
    os.utime(gt_path, ns=(st.st_atime_ns, st.st_mtime_ns + 10_000_000))
    d2 = _align(e2, {"prior": PRIOR, "methods": ["global"]}).json()
    assert d2["methods"][0]["cached"] is False
    assert d2["methods"][0]["image"]["absrel"] != d["methods"][0]["image"]["absrel"]
    assert d2["methods"][0]["scale"] == d["methods"][0]["scale"]  # the fit ignores GT


def test_code_version_change_invalidates(env: Env, monkeypatch: pytest.MonkeyPatch) -> None:
    assert _align(env, {"prior": PRIOR, "methods": ["robust"]}).json()["methods"][0]["cached"] is False
    monkeypatch.setattr(compare_mod, "CODE_VERSION", "9.9.9+other")
    assert _align(env, {"prior": PRIOR, "methods": ["robust"]}).json()["methods"][0]["cached"] is False


def test_metric_prior_allows_none(env: Env) -> None:
    root = env.root
    dataset.write_prior_info(root, dataset.PriorInfo(name="metric-gt", space="depth", metric=True))
    gt = dataset.read_gt(root / "evaluation_depths" / "depths_npy" / f"{STEM}.npy")
    dataset.write_prior(root, "metric-gt", STEM, gt)
    d = _align(env, {"prior": "metric-gt", "methods": ["none", "global"]}).json()
    none = d["methods"][0]
    assert d["metric"] is True and none["method"] == "none"
    assert (none["scale"], none["shift"]) == (1.0, 0.0) and none["image"]["absrel"] == 0.0
    # with use_mask, none still fits nothing: its statement must not blame too few pixels
    d = _align(env, {"prior": "metric-gt", "methods": ["none", "global"], "use_mask": True}).json()
    none, glob = d["methods"]
    assert none["mask_used"] is False and "too few" not in none["mask_statement"]
    assert none["mask_statement"].startswith("no fit")
    assert glob["mask_used"] is True and glob["mask_statement"].startswith("glass mask used")


def test_pngs_with_etag(env: Env) -> None:
    d = _align(env, {"prior": PRIOR, "methods": ALL3}).json()
    h = env.h("reviewer")
    for m in d["methods"]:
        r = env.client.get(m["urls"]["depth"], headers=h)
        assert r.status_code == 200 and r.headers["content-type"] == "image/png"
        assert _png(r.content).shape == (H, W, 3)
        assert r.headers["x-value-unit"] == "m"
        assert float(r.headers["x-value-max"]) == pytest.approx(d["depth_range"]["max"], rel=1e-5)
        tag = r.headers["etag"]
        again = env.client.get(m["urls"]["depth"], headers={**h, "If-None-Match": tag})
        assert again.status_code == 304 and again.headers["etag"] == tag and not again.content
        r = env.client.get(m["urls"]["error"], headers=h)
        assert r.status_code == 200
        img = _png(r.content)
        assert img.shape == (H, W, 3)
        assert r.headers["x-value-unit"] == "relative"
        assert float(r.headers["x-value-max"]) == d["error_range"]["max"]
        assert env.client.get(m["urls"]["error"], headers={**h, "If-None-Match": r.headers["etag"]}
                              ).status_code == 304
    # the glass outline is white; other tags for other parameters
    mask = dataset.read_mask(env.root / "masks" / f"{STEM}.png")
    line = errormap.outline_mask(mask)
    img = _png(env.client.get(d["methods"][0]["urls"]["error"], headers=h).content)
    assert (img[line] == 255).all()
    plain = _png(env.client.get(d["methods"][0]["urls"]["error"] + "&outline=false", headers=h).content)
    assert not (plain[line] == 255).all(axis=-1).all()
    u = d["methods"][1]["urls"]["error"]
    t1 = env.client.get(u, headers=h).headers["etag"]
    t2 = env.client.get(u.replace(f"max={d['error_range']['max']:g}", "max=0.5"), headers=h).headers["etag"]
    assert t1 != t2


def test_png_before_align_computes_it(env: Env) -> None:
    r = env.client.get(f"{URL}/{PRIOR}/local/error.png?max=0.1", headers=env.h("annotator"))
    assert r.status_code == 200 and _png(r.content).shape == (H, W, 3)
    assert env.services.compare.computed == 1
    assert env.client.get(f"{URL}/{PRIOR}/local/error.png?max=0", headers=env.h("annotator")
                          ).status_code == 422
    assert env.client.get(f"{URL}/{PRIOR}/local/depth.png?min=3", headers=env.h("annotator")
                          ).status_code == 422


def test_sample_without_gt(env: Env) -> None:
    (env.root / "evaluation_depths" / "depths_npy" / f"{STEM}.npy").unlink()
    d = _align(env, {"prior": PRIOR, "methods": ["global", "local"]}).json()
    assert d["has_gt"] is False and d["split"] is None and "gt" not in d["urls"]
    for m in d["methods"]:
        assert m["image"]["absrel"] is None and m["image"]["n"] == 0 and "error" not in m["urls"]
        assert math.isfinite(m["scale"])
    r = env.client.get(f"{URL}/{PRIOR}/global/error.png", headers=env.h("annotator"))
    assert r.status_code == 404 and "ground truth" in r.json()["detail"]
    assert env.client.get(d["methods"][0]["urls"]["depth"], headers=env.h("annotator")).status_code == 200


def test_a_method_that_cannot_align_reports_its_error(env: Env) -> None:
    # a constant prior: every method's least squares is undetermined
    dataset.write_prior(env.root, PRIOR, STEM, np.ones((H, W), np.float32))
    r = _align(env, {"prior": PRIOR, "methods": ["global", "robust"]})
    assert r.status_code == 200
    assert all("constant" in m["error"] for m in r.json()["methods"])
    r = env.client.get(f"{URL}/{PRIOR}/global/depth.png", headers=env.h("annotator"))
    assert r.status_code == 422 and "constant" in r.json()["detail"]


def test_401_without_token(env: Env) -> None:
    assert env.client.post(URL, json={"prior": PRIOR}).status_code == 401
    assert env.client.get(f"{URL}/{PRIOR}/global/depth.png").status_code == 401
    assert env.client.get(f"{URL}/{PRIOR}/global/error.png").status_code == 401
    r = env.client.post(URL, json={"prior": PRIOR}, headers={"Authorization": "Bearer wrong"})
    assert r.status_code == 401


def test_broken_cache_entry_is_recomputed(env: Env) -> None:
    _align(env, {"prior": PRIOR, "methods": ["global"]})
    cache: Path = env.root / ".glassrecon" / "align-cache" / PRIOR / STEM
    npy = next(cache.glob("global-*.npy"))
    npy.write_bytes(b"not a numpy file")
    d = _align(env, {"prior": PRIOR, "methods": ["global"]}).json()
    assert d["methods"][0]["cached"] is False and d["methods"][0]["image"]["absrel"] > 0


def test_the_request_travels_whole_and_states_the_mask(env: Env) -> None:
    from glassrecon_core.alignment.request import AlignRequest

    body = {"prior": PRIOR, "methods": ["robust", "global"], "seed": 5, "use_mask": True,
            "options": {"robust": {"iterations": 6, "inlier_threshold": 0.04}}}
    r = _align(env, body)
    assert r.status_code == 200, r.text
    d = r.json()
    assert d["seed"] == 5 and d["use_mask"] is True
    rob, glo = d["methods"]
    want = AlignRequest("robust", seed=5, use_mask=True, options={"iterations": 6, "inlier_threshold": 0.04})
    assert AlignRequest.from_dict(rob["request"]) == want
    assert glo["request"]["options"] == {} and glo["use_mask"] is True and glo["mask_used"] is True
    assert glo["mask_statement"].startswith("glass mask used")
    # the same numbers as eval for the same request
    ref = evaluate_sample(env.root, PRIOR, STEM, space="depth", requests=[want])
    assert rob["image"]["absrel"] == ref.methods["robust"].all_m.absrel
    # the PNGs and the 3D link carry the whole request
    assert "opt.iterations=6" in rob["urls"]["depth"] and "use_mask=true" in rob["urls"]["error"]
    assert rob["urls"]["viewer"].endswith(f"&{want.query_string()}")
    h = env.h("annotator")
    png = env.client.get(rob["urls"]["depth"], headers=h)
    assert png.status_code == 200
    plain = env.client.get(rob["urls"]["depth"].replace("&opt.iterations=6", ""), headers=h)
    assert plain.status_code == 200 and plain.headers["etag"] != png.headers["etag"]
    # a request that differs only in options is another cache entry
    other = _align(env, {**body, "options": {"robust": {"iterations": 7}}}).json()["methods"][0]
    assert other["cached"] is False and other["request"]["options"] == {"iterations": 7}


def test_a_bad_request_field_is_422_naming_it(env: Env) -> None:
    for body, field in (
        ({"prior": PRIOR, "methods": ["robust"], "options": {"robust": {"iterations": 0}}},
         "options.robust.iterations"),
        ({"prior": PRIOR, "methods": ["global"], "options": {"global": {"x": 1}}}, "options.global"),
        ({"prior": PRIOR, "methods": ["local"], "options": {"local": {"x": 1}}}, "options.local.x"),
        ({"prior": PRIOR, "methods": ["global"], "options": {"local": {"iterations": 5}}},
         "options.local"),
        ({"prior": PRIOR, "methods": ["robust"], "options": {"robust": {"use_mask": False}}},
         "options.robust.use_mask"),
        ({"prior": PRIOR, "methods": ["global"], "space": "sideways"}, "space"),
        # unbounded work: a 500 from numpy (iterations), hours of looping (rows)
        ({"prior": PRIOR, "methods": ["robust"], "options": {"robust": {"iterations": 10**20}}},
         "options.robust.iterations"),
        ({"prior": PRIOR, "methods": ["local"], "options": {"local": {"rows": 10**12}}},
         "options.local.rows"),
    ):
        r = _align(env, body)
        assert r.status_code == 422, (body, r.text)
        assert r.json().get("field") == field, r.json()
    h = env.h("annotator")
    r = env.client.get(f"{URL}/{PRIOR}/robust/depth.png?opt.iterations=abc", headers=h)
    assert r.status_code == 422 and r.json()["field"] == "options.iterations"
    r = env.client.get(f"{URL}/{PRIOR}/robust/depth.png?opt.iterations=100000000000000000000",
                       headers=h)
    assert r.status_code == 422 and r.json()["field"] == "options.iterations"


def test_the_code_version_covers_every_core_source(tmp_path: Path) -> None:
    import shutil

    import glassrecon_core

    src = Path(glassrecon_core.__file__).parent
    pkg = tmp_path / "glassrecon_core"
    shutil.copytree(src, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    base = compare_mod.code_version(pkg)
    assert base == compare_mod.code_version(pkg)  # deterministic
    assert compare_mod.code_version(src) == compare_mod.CODE_VERSION  # what this process uses
    files = sorted(pkg.rglob("*.py"))
    names = {p.name for p in files}
    assert {"tolerances.py", "dataset.py", "dispatch.py", "request.py", "metrics.py"} <= names
    for p in files:
        old = p.read_bytes()
        p.write_bytes(old + b"\n# changed\n")
        assert compare_mod.code_version(pkg) != base, f"a change to {p.name} keeps the code version"
        p.write_bytes(old)
    assert compare_mod.code_version(pkg) == base
    assert compare_mod.code_version(pkg, version="9.9.9") != base  # the package version counts
    (pkg / "new_module.py").write_text("X = 1\n")
    assert compare_mod.code_version(pkg) != base  # so does a new source file


def test_the_cache_key_follows_the_code_version(env: Env, monkeypatch: pytest.MonkeyPatch) -> None:
    from glassrecon_core.alignment.request import AlignRequest

    svc = env.services.compare
    inp = svc._inputs(STEM, PRIOR)
    req = AlignRequest("global")
    key = svc._key(inp, req)
    assert svc._key(inp, AlignRequest("global", space="depth")) == key  # auto is the prior's space
    assert svc._key(inp, AlignRequest("global", use_mask=True)) != key
    assert svc._key(inp, AlignRequest("global", seed=1)) != key
    monkeypatch.setattr(compare_mod, "CODE_VERSION",
                        compare_mod.code_version(version=glassrecon_core_version() + ".changed"))
    assert svc._key(inp, req) != key


def glassrecon_core_version() -> str:
    import glassrecon_core

    return glassrecon_core.__version__


def test_planes_against_clicked_gt_is_marked_and_the_sensor_carries_its_coverage(env: Env) -> None:
    # issue 22: against the synthetic writer's exact planes `planes` is scored normally;
    # once the GT is rebuilt from the annotators' clicks it only agrees with them
    from glassrecon_core.groundtruth import build_ground_truth, write_ground_truth

    body = {"prior": PRIOR, "methods": ["robust", "planes"]}
    res = _align(env, body, stem=STEMS[0]).json()
    assert res["gt_source"] == "exact" and res["agreement_note"] is None
    assert all(m["independent"] for m in res["methods"])
    s = dataset.load_sample(env.root, STEMS[0])
    assert s.annotation is not None
    write_ground_truth(env.root, STEMS[0], build_ground_truth(s.depth_m, s.mask, s.intrinsics, s.annotation))
    res = _align(env, body, stem=STEMS[0]).json()
    assert res["gt_source"] == "clicks"
    assert {m["method"]: m["independent"] for m in res["methods"]} == {"robust": True, "planes": False}
    assert res["agreement_note"].startswith("‡ agrees with the annotators' planes")
    sensor = res["sensor"]
    assert 0 <= sensor["glass_coverage"] <= 1 and 0 < sensor["coverage"] <= 1
    assert res["split_pixels"] == sensor["image"]["n"] > 0


def test_options_over_the_work_bound_are_422_everywhere(env: Env) -> None:
    """Issue 23: within the old per-option bounds, local 1 x 1 x 10^6 x 33 cost 23 s of CPU
    and robust top_k 1000 ... 7.8 s, for any role; /values and benchmark jobs took the same."""
    h = env.h("annotator")
    meta = env.client.get("/api/meta", headers=h).json()
    assert meta["limits"]["max_align_work"] == 500_000_000
    costly = [({"local": {"rows": 20, "cols": 20, "iterations": 600}}, "options.iterations"),
              ({"robust": {"top_k": 1000, "refine_pixels": 1_000_000}}, "options.top_k")]
    for options, field in costly:
        methods = list(options)
        body = {"prior": PRIOR, "methods": methods, "options": options}
        for url, extra in ((URL, {}), (f"/api/samples/{STEM}/values", {"u": 1, "v": 1}),
                           (f"/api/benchmark/{PRIOR}", None)):
            b = {k: v for k, v in body.items() if k != "prior"} if extra is None else {**body, **extra}
            r = env.client.post(url, json=b, headers=h)
            assert r.status_code == 422, (url, r.text)
            assert r.json()["field"] == field and "at most 5e+08 units" in r.json()["detail"], r.json()
    # a query string asks through the same bound
    q = "opt.rows=1&opt.cols=1&opt.iterations=1000000&opt.sample_size=33"
    r = env.client.get(f"{URL}/{PRIOR}/local/depth.png?{q}", headers=h)
    assert r.status_code == 422 and r.json()["field"] == "options.iterations"
    # the schema says the bound and each option's range
    schema = env.client.get("/openapi.json", headers=env.h("admin")).json()["components"]["schemas"]
    assert "5e+08 units" in schema["AlignIn"]["properties"]["options"]["description"]
    local = schema["LocalOptionsIn"]["properties"]
    it = next(s for s in local["iterations"]["anyOf"] if s.get("type") == "integer")
    assert it["minimum"] == 1 and 100 < it["maximum"] < 1_000_000
    assert schema["LocalOptionsIn"]["additionalProperties"] is False
    # within the bound: accepted
    r = _align(env, {"prior": PRIOR, "methods": ["local"],
                     "options": {"local": {"rows": 1, "cols": 1, "iterations": 2000}}})
    assert r.status_code == 200, r.text
