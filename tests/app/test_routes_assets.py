"""rgb.png, mask.png, depth/{kind}.png, colorbar.png: content, ETag/304, 404/422."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from glassrecon_core.io.dataset import load_sample

from .conftest import STEMS, Env, H, W

STEM = STEMS[0]
BASE = f"/api/samples/{STEM}"


def _png(content: bytes) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(content, np.uint8), cv2.IMREAD_UNCHANGED)
    assert img is not None
    return img


def test_rgb_is_the_stored_file_with_etag(env: Env) -> None:
    r = env.client.get(f"{BASE}/rgb.png", headers=env.h("annotator"))
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    assert r.content == (env.root / "images" / f"{STEM}.png").read_bytes()
    etag = r.headers["etag"]
    r2 = env.client.get(f"{BASE}/rgb.png", headers={**env.h("annotator"), "If-None-Match": etag})
    assert r2.status_code == 304 and r2.headers["etag"] == etag and not r2.content
    r3 = env.client.get(f"{BASE}/rgb.png", headers={**env.h("annotator"),
                                                   "If-None-Match": '"other"'})
    assert r3.status_code == 200


def test_mask_ids_and_overlay(env: Env) -> None:
    mask = load_sample(env.root, STEM).mask
    ids = _png(env.client.get(f"{BASE}/mask.png", headers=env.h("annotator")).content)
    assert ids.shape == (H, W) and (ids == mask).all()
    ov = _png(env.client.get(f"{BASE}/mask.png?style=overlay&alpha=200",
                             headers=env.h("annotator")).content)
    assert ov.shape == (H, W, 4)
    assert (ov[..., 3][mask > 0] == 200).all() and (ov[..., 3][mask == 0] == 0).all()
    for q, field in (("style=rainbow", "style"), ("alpha=300", "alpha")):
        r = env.client.get(f"{BASE}/mask.png?{q}", headers=env.h("annotator"))
        assert r.status_code == 422 and r.json()["field"] == field


@pytest.mark.parametrize("kind", ["raw", "gt", "prior-synthetic-depth", "prior-synthetic-disparity"])
def test_depth_kinds(env: Env, kind: str) -> None:
    r = env.client.get(f"{BASE}/depth/{kind}.png", headers=env.h("reviewer"))
    assert r.status_code == 200, r.text
    img = _png(r.content)
    assert img.shape == (H, W, 3)
    lo, hi = float(r.headers["x-value-min"]), float(r.headers["x-value-max"])
    assert hi > lo
    assert r.headers["x-value-unit"] in ("m", "depth", "disparity")
    r2 = env.client.get(f"{BASE}/depth/{kind}.png",
                        headers={**env.h("reviewer"), "If-None-Match": r.headers["etag"]})
    assert r2.status_code == 304


def test_depth_black_where_invalid_and_range_param(env: Env) -> None:
    s = load_sample(env.root, STEM)
    img = _png(env.client.get(f"{BASE}/depth/raw.png?min=1&max=3",
                              headers=env.h("reviewer")).content)
    assert (img[s.depth_m == 0] == 0).all()
    r = env.client.get(f"{BASE}/depth/raw.png?min=1&max=3", headers=env.h("reviewer"))
    assert r.headers["x-value-min"] == "1" and r.headers["x-value-max"] == "3"
    assert r.headers["etag"] != env.client.get(f"{BASE}/depth/raw.png",
                                               headers=env.h("reviewer")).headers["etag"]


def test_depth_range_of_any_finite_size(env: Env) -> None:
    """min/max near the float limits: a right (flat, middle colour) image or a 422, never garbage."""
    from glassrecon_core.evaluation.colormap import _TURBO_RGB

    s = load_sample(env.root, STEM)
    h = env.h("reviewer")
    r = env.client.get(f"{BASE}/depth/raw.png?min=-1e300&max=1e300", headers=h)
    assert r.status_code == 200, r.text
    img = _png(r.content)[..., ::-1]  # BGR -> RGB
    assert (img[s.depth_m > 0] == _TURBO_RGB[128]).all() and (img[s.depth_m == 0] == 0).all()
    for path in ("/depth/raw.png", "/align/synthetic-depth/robust/depth.png"):
        r = env.client.get(f"{BASE}{path}?min=-1.7e308&max=1.7e308", headers=h)
        assert r.status_code == 422 and r.json()["field"] == "max", (path, r.text)
        assert "too wide" in r.json()["detail"]


def test_gt_etag_changes_when_the_annotation_is_saved(env: Env) -> None:
    before = env.client.get(f"{BASE}/depth/gt.png", headers=env.h("annotator")).headers["etag"]
    env.client.put(f"{BASE}/annotation", json={"version": 1, "instances": []},
                   headers=env.h("annotator"))
    r = env.client.get(f"{BASE}/depth/gt.png",
                       headers={**env.h("annotator"), "If-None-Match": before})
    assert r.status_code == 200 and r.headers["etag"] != before
    assert env.client.get(f"{BASE}/depth/completed.png",
                          headers=env.h("annotator")).status_code == 200


def test_depth_errors(env: Env) -> None:
    c, h = env.client, env.h("annotator")
    assert c.get(f"{BASE}/depth/completed.png", headers=h).status_code == 404  # not made yet
    assert c.get(f"{BASE}/depth/prior-nope.png", headers=h).status_code == 404
    assert c.get("/api/samples/zz/depth/raw.png", headers=h).status_code == 404
    assert c.get("/api/samples/zz/rgb.png", headers=h).status_code == 404
    assert c.get("/api/samples/zz/mask.png", headers=h).status_code == 404
    for q, field in (("/depth/heat.png", "kind"), ("/depth/prior-.png", "kind"),
                     ("/depth/raw.png?min=2", "max"), ("/depth/raw.png?min=3&max=1", "max"),
                     ("/depth/raw.png?min=nan&max=1", "min"), ("/depth/raw.png?min=a&max=1", "min")):
        r = c.get(f"{BASE}{q}", headers=h)
        assert r.status_code == 422 and r.json()["field"] == field, (q, r.text)


def test_colorbar(env: Env) -> None:
    r = env.client.get("/api/colorbar.png?length=100&thickness=8", headers=env.h("annotator"))
    assert r.status_code == 200 and _png(r.content).shape == (8, 100, 3)
    r = env.client.get("/api/colorbar.png?orientation=vertical&length=50",
                       headers=env.h("annotator"))
    assert _png(r.content).shape == (50, 16, 3)
    assert env.client.get("/api/colorbar.png?length=0",
                          headers=env.h("annotator")).status_code == 422


def test_sensor_depth_png_is_exact_millimetres(env: Env) -> None:
    depth = load_sample(env.root, STEM).depth_m
    r = env.client.get(f"{BASE}/sensor_depth.png", headers=env.h("annotator"))
    assert r.status_code == 200 and r.headers["x-depth-scale"] == "1000"
    mm = _png(r.content)
    assert mm.dtype == np.uint16 and mm.shape == (H, W)
    np.testing.assert_allclose(mm / 1000.0, np.where(depth > 0, depth, 0), atol=0.0005 + 1e-7)
    assert ((mm == 0) == (depth <= 0)).all()
    r2 = env.client.get(f"{BASE}/sensor_depth.png",
                        headers={**env.h("annotator"), "If-None-Match": r.headers["etag"]})
    assert r2.status_code == 304
    assert env.client.get(f"{BASE}/sensor_depth.png").status_code == 401
    assert env.client.get("/api/samples/nope/sensor_depth.png", headers=env.h("annotator")).status_code == 404
    detail = env.client.get(BASE, headers=env.h("annotator")).json()
    assert detail["urls"]["sensor_depth"] == f"{BASE}/sensor_depth.png"


def test_meta_has_review_thresholds(env: Env) -> None:
    meta = env.client.get("/api/meta", headers=env.h("reviewer")).json()
    assert meta["review_thresholds"] == {"rms_mm": 10.0, "border_jump_mm": 30.0, "hull_ratio_min": 0.5}


def test_sample_page_routes(env: Env) -> None:
    for page in ("annotate", "review"):
        r = env.client.get(f"/{page}/{STEM}", headers=env.h("annotator"))
        assert r.status_code == 200 and "text/html" in r.headers["content-type"]
        assert env.client.get(f"/{page}/{STEM}").status_code in (401, 303, 307)
    assert env.client.get(f"/nosuchpage/{STEM}", headers=env.h("annotator")).status_code == 404
    assert env.client.get("/annotate/..%2Fetc", headers=env.h("annotator")).status_code in (404, 422)


def test_mask_ids_above_255_say_which(env: Env) -> None:
    """A 16-bit mask made elsewhere with ids 1, 2 and 300: the ids PNG cannot hold 300 and
    says so (3 instances, not "more than 255"); the overlay still works."""
    m = np.zeros((H, W), np.uint16)
    m[2:10, 2:10], m[12:20, 2:10], m[2:10, 20:30] = 1, 2, 300
    assert cv2.imwrite(str(env.root / "masks" / f"{STEM}.png"), m)
    h = env.h("reviewer")
    r = env.client.get(f"{BASE}/mask.png?style=ids", headers=h)
    assert r.status_code == 422 and r.json()["field"] == "style", r.text
    assert "the largest is 300, 3 instance(s)" in r.json()["detail"]
    r = env.client.get(f"{BASE}/mask.png?style=overlay", headers=h)
    assert r.status_code == 200 and _png(r.content).shape == (H, W, 4)
