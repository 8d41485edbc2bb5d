"""The compare page's values under the cursor (POST /api/samples/{stem}/values)."""

from __future__ import annotations

import numpy as np

from app.services.compare import make_requests
from glassrecon_core.io import dataset
from tests.app.conftest import STEMS, Env

PRIOR = "synthetic-depth"


def test_values_are_the_maps_numbers_at_the_pixel(env: Env) -> None:
    stem = STEMS[1]
    h = env.h("annotator")
    body = {"prior": PRIOR, "methods": ["global", "robust"], "seed": 0}
    r = env.client.post(f"/api/samples/{stem}/align", json=body, headers=h)
    assert r.status_code == 200, r.text
    s = dataset.load_sample(env.root, stem)
    gt = dataset.read_gt(dataset.sample_paths(env.root, stem).gt)
    vv, uu = np.nonzero((s.mask > 0) & (gt > 0))
    u, v = int(uu[len(uu) // 2]), int(vv[len(vv) // 2])
    r = env.client.post(f"/api/samples/{stem}/values", json={**body, "u": u, "v": v}, headers=h)
    assert r.status_code == 200, r.text
    d = r.json()
    assert d["glass"] == int(s.mask[v, u]) and d["gt_m"] == float(gt[v, u])
    assert d["raw_m"] == (float(s.depth_m[v, u]) if s.depth_m[v, u] > 0 else None)
    prior = dataset.read_prior(env.root, PRIOR, stem)
    assert d["prior"] == {"value": float(prior[v, u]), "space": "depth"}
    svc = env.services.compare
    for m in ("global", "robust"):
        (req,) = make_requests([m])
        pred = float(svc.entry(stem, PRIOR, req).depth_m[v, u])
        assert d["methods"][m]["depth_m"] == pred
        assert d["methods"][m]["error"] == abs(pred - float(gt[v, u])) / float(gt[v, u])
    assert svc.computed == 2  # the hover read the cached alignments, it computed nothing


def test_values_refuse_a_pixel_outside_the_image(env: Env) -> None:
    h = env.h("annotator")
    body = {"prior": PRIOR, "methods": ["global"], "u": 160, "v": 0}
    r = env.client.post(f"/api/samples/{STEMS[0]}/values", json=body, headers=h)
    assert r.status_code == 422 and r.json()["field"] == "u", r.text
    r = env.client.post(f"/api/samples/{STEMS[0]}/values", json={**body, "u": 0, "v": 120}, headers=h)
    assert r.status_code == 422 and r.json()["field"] == "v"
    r = env.client.post(f"/api/samples/{STEMS[0]}/values", json={**body, "prior": "nope", "u": 0}, headers=h)
    assert r.status_code == 404
    assert env.client.post(f"/api/samples/{STEMS[0]}/values", json=body).status_code == 401
