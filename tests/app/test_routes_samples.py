"""GET /api/samples and /api/samples/{stem}: list, filters, paging, details, reindexing."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

from .conftest import STEMS, Env, H, W


def test_list_samples(env: Env) -> None:
    r = env.client.get("/api/samples", headers=env.h("annotator"))
    assert r.status_code == 200
    out = r.json()
    assert out["total"] == 3 and [i["stem"] for i in out["items"]] == STEMS
    assert out["counts"]["labeled"] == 3 and out["counts"]["unlabeled"] == 0
    page = env.client.get("/api/samples?offset=1&limit=1", headers=env.h("annotator")).json()
    assert page["total"] == 3 and [i["stem"] for i in page["items"]] == [STEMS[1]]
    assert env.client.get("/api/samples?status=accepted",
                          headers=env.h("annotator")).json()["total"] == 0
    assert env.client.get("/api/samples?q=0002", headers=env.h("annotator")).json()["total"] == 1
    assert env.client.get("/api/samples?q=%25", headers=env.h("annotator")).json()["total"] == 0


def test_list_bad_query_is_422(env: Env) -> None:
    for q, field in (("status=done", "status"), ("offset=-1", "offset"), ("limit=0", "limit"),
                     ("limit=abc", "limit"), ("limit=100000", "limit")):
        r = env.client.get(f"/api/samples?{q}", headers=env.h("annotator"))
        assert r.status_code == 422 and r.json()["field"] == field, (q, r.text)


def test_sample_detail(env: Env) -> None:
    r = env.client.get(f"/api/samples/{STEMS[0]}", headers=env.h("reviewer"))
    assert r.status_code == 200, r.text
    d = r.json()
    assert (d["width"], d["height"]) == (W, H)
    assert d["intrinsics"]["fx"] > 0 and d["depth_scale"] == 4000.0
    assert d["instances"] and all(i["pixel_count"] > 0 and len(i["bbox"]) == 4
                                  for i in d["instances"])
    assert [i["mask_id"] for i in d["instances"]] == sorted(i["mask_id"] for i in d["instances"])
    assert d["status"] == "labeled" and d["version"] == 1 and d["has_gt"]
    assert set(d["priors"]) == {"synthetic-depth", "synthetic-disparity"}
    assert d["urls"]["rgb"] == f"/api/samples/{STEMS[0]}/rgb.png"
    # the list now knows the size and instance count
    item = env.client.get("/api/samples?limit=1", headers=env.h("reviewer")).json()["items"][0]
    assert item["width"] == W and item["instance_count"] == len(d["instances"])


def test_detail_404_and_422(env: Env) -> None:
    assert env.client.get("/api/samples/nope", headers=env.h("annotator")).status_code == 404
    r = env.client.get("/api/samples/-x", headers=env.h("annotator"))
    assert r.status_code == 422 and r.json()["field"] == "stem"
    assert env.client.get("/api/samples/" + "a" * 300, headers=env.h("annotator")).status_code == 422


def test_new_files_are_indexed(env: Env) -> None:
    root = env.root
    for sub, ext in (("images", ".png"), ("sensor_depths", ".png"), ("masks", ".png"),
                     ("intrinsics", ".json")):
        shutil.copy(root / sub / f"{STEMS[0]}{ext}", root / sub / f"zz_new{ext}")
    out = env.client.get("/api/samples", headers=env.h("annotator")).json()
    assert out["total"] == 4 and out["items"][-1]["stem"] == "zz_new"
    assert out["items"][-1]["status"] == "unlabeled"
    assert env.client.get("/api/samples/zz_new/annotation",
                          headers=env.h("annotator")).json()["version"] == 0
    (root / "images" / "zz_new.png").unlink()
    assert env.client.get("/api/samples", headers=env.h("annotator")).json()["total"] == 3
    assert env.client.get("/api/samples/zz_new", headers=env.h("annotator")).status_code == 404


def test_broken_sample_file_is_422_not_500(env: Env) -> None:
    (env.root / "masks" / f"{STEMS[2]}.png").write_bytes(b"not a png")
    r = env.client.get(f"/api/samples/{STEMS[2]}", headers=env.h("annotator"))
    assert r.status_code == 422 and "mask" in r.json()["detail"]
    r = env.client.post(f"/api/samples/{STEMS[2]}/fit", json={"instances": []},
                        headers=env.h("annotator"))
    assert r.status_code == 422


def test_meta(env: Env) -> None:
    m = env.client.get("/api/meta", headers=env.h("annotator")).json()
    assert m["statuses"][0] == "unlabeled" and "prior-synthetic-depth" in m["depth_kinds"]
    assert m["limits"]["max_body_bytes"] > 0 and m["reject_reasons"]


def test_masks_are_read_in_the_background_at_startup(dataset_dir: Path) -> None:
    from fastapi.testclient import TestClient

    from app.main import create_app
    from app.services.users import add_user

    app = create_app(dataset=dataset_dir)
    token = add_user(app.state.services.db, "u", "annotator")[1]
    with TestClient(app) as client:  # runs the lifespan (startup, shutdown)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            items = client.get("/api/samples", headers={"Authorization": f"Bearer {token}"}
                               ).json()["items"]
            if all(i["instance_count"] is not None for i in items):
                break
            time.sleep(0.05)
        assert all(i["width"] == W and i["instance_count"] >= 1 for i in items)
