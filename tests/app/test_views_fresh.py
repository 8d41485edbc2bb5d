"""Every view reflects an annotation saved while the server runs, at once: the 3D view
(its scene and an open tab), compare, the review page's data and the export zip.

The sample starts without annotation and GT (as one annotated while the server runs);
every view is read once first, so whatever each caches holds the old state, then the
annotation is saved through the API, checked everywhere, edited, and checked again."""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.viewer.backend import ServicesBackend
from app.viewer.scene import SampleScene, build_sample_scene
from app.viewer.server import ViewerServer
from app.viewer.testing import ViserProbe
from glassrecon_core.alignment.request import AlignRequest
from glassrecon_core.annotation import annotation_to_json, load_annotation
from glassrecon_core.evaluation.pipeline import evaluate_sample
from glassrecon_core.groundtruth import build_ground_truth
from glassrecon_core.io import dataset
from tests.app.conftest import STEMS, Env, make_env

STEM = STEMS[0]  # three panes
PRIOR = "synthetic-depth"
REQUEST = AlignRequest("global")


@pytest.fixture
def fresh(dataset_dir: Path) -> Iterator[tuple[Env, list[dict[str, Any]]]]:
    """An app whose sample STEM has no annotation and no GT yet, and the clicks to save."""
    paths = dataset.sample_paths(dataset_dir, STEM)
    ann = load_annotation(paths.annotation)
    items = [{"mask_id": i.mask_id, "points": i.points.tolist()} for i in ann.instances]
    for p in (paths.annotation, paths.gt, paths.completed):
        p.unlink(missing_ok=True)
    env = make_env(dataset_dir)
    yield env, items
    env.client.close()
    env.services.db.dispose()


def _scene(env: Env) -> SampleScene:
    """What the 3D view builds for STEM (through the app's own backend)."""
    backend = ServicesBackend(env.services)
    return build_sample_scene(backend.load(STEM), prior=backend.load_prior(STEM, PRIOR),
                              request=REQUEST)


def _compare(env: Env) -> dict[str, Any]:
    r = env.client.post(f"/api/samples/{STEM}/align", headers=env.h("annotator"),
                        json={"prior": PRIOR, "methods": [REQUEST.method]})
    assert r.status_code == 200, r.text
    return dict(r.json())


def _save(env: Env, items: list[dict[str, Any]], version: int) -> dict[str, Any]:
    r = env.client.put(f"/api/samples/{STEM}/annotation", headers=env.h("annotator"),
                       json={"version": version, "instances": items, "submit": True})
    assert r.status_code == 200, r.text
    return dict(r.json())


def _export(env: Env) -> zipfile.ZipFile:
    r = env.client.get("/api/export?status=labeled", headers=env.h("admin"))
    assert r.status_code == 200, r.text
    return zipfile.ZipFile(io.BytesIO(r.content))


def _check_every_view(env: Env, saved: dict[str, Any], seen_etags: set[str]) -> None:
    """Every view shows exactly the annotation ``saved`` (the PUT answer) and its GT."""
    root = env.root
    paths = dataset.sample_paths(root, STEM)
    on_disk = load_annotation(paths.annotation)
    ids = [i["mask_id"] for i in saved["instances"]]
    assert [i.mask_id for i in on_disk.instances] == ids
    truth = dataset.load_sample(root, STEM)
    expect = build_ground_truth(truth.depth_m, truth.mask, truth.intrinsics, on_disk)
    gt_file = dataset.read_gt(paths.gt)
    np.testing.assert_array_equal(gt_file, expect.gt_depth_m)

    # 3D view: the saved panes on their fitted planes, and the GT layer
    sc = _scene(env)
    assert sorted(p.mask_id for p in sc.panes) == sorted(ids)
    planes = {f.mask_id: f.plane for f in expect.instances if f.ok}
    for pane in sc.panes:
        np.testing.assert_allclose(pane.plane.normal, planes[pane.mask_id].normal, atol=1e-9)
        assert pane.plane.offset == pytest.approx(planes[pane.mask_id].offset, abs=1e-9)
    assert sc.layer("gt") is not None
    assert not any("no ground truth" in n for n in sc.notes), sc.notes

    # compare: scored against the new GT, the numbers of eval, and the 3D view's
    cmp = _compare(env)
    assert cmp["has_gt"] is True
    m = cmp["methods"][0]
    ref = evaluate_sample(root, PRIOR, STEM, space="depth", requests=[REQUEST])
    assert m["image"]["absrel"] == ref.methods[REQUEST.method].all_m.absrel
    assert sc.prior_score is not None and sc.prior_score.image.absrel == m["image"]["absrel"]
    err = env.client.get(m["urls"]["error"], headers=env.h("annotator"))
    assert err.status_code == 200 and err.headers["etag"] not in seen_etags
    seen_etags.add(err.headers["etag"])

    # review page: the sample, its annotation and the GT image
    h = env.h("reviewer")
    detail = env.client.get(f"/api/samples/{STEM}", headers=h).json()
    assert detail["has_gt"] is True and detail["version"] == saved["version"]
    ann = env.client.get(f"/api/samples/{STEM}/annotation", headers=h).json()
    assert ann["version"] == saved["version"]
    assert [(i["mask_id"], i["points"]) for i in ann["instances"]] == [
        (i["mask_id"], i["points"]) for i in saved["instances"]]
    gt_png = env.client.get(f"/api/samples/{STEM}/depth/gt.png", headers=h)
    assert gt_png.status_code == 200 and gt_png.headers["etag"] not in seen_etags
    seen_etags.add(gt_png.headers["etag"])

    # export: the saved annotation and its GT
    zf = _export(env)
    assert json.loads(zf.read(f"annotations/{STEM}.json")) == annotation_to_json(on_disk)
    gt_zip = np.load(io.BytesIO(zf.read(f"{dataset.GT_DIR}/{STEM}.npy")), allow_pickle=False)
    np.testing.assert_array_equal(gt_zip, expect.gt_depth_m)
    manifest = json.loads(zf.read("export.json"))
    assert {"stem": STEM, "version": saved["version"]}.items() <= next(
        s for s in manifest["samples"] if s["stem"] == STEM).items()


def test_every_view_shows_an_annotation_saved_while_the_server_runs(
        fresh: tuple[Env, list[dict[str, Any]]]) -> None:
    env, items = fresh
    # every view once before: the old state (no annotation, no GT) is what they cache
    before = _scene(env)
    assert before.panes == () and any("no ground truth" in n for n in before.notes)
    assert _compare(env)["has_gt"] is False
    assert env.client.get(f"/api/samples/{STEM}", headers=env.h("reviewer")).json()["has_gt"] is False
    assert f"annotations/{STEM}.json" not in _export(env).namelist()

    etags: set[str] = set()
    first = _save(env, items, version=0)
    assert len(first["instances"]) == 3
    _check_every_view(env, first, etags)

    # edit it again: one pane fewer, another pane's clicks moved
    edited = [items[0], {**items[1], "points": items[1]["points"][:-1]}]
    second = _save(env, edited, version=first["version"])
    _check_every_view(env, second, etags)
    assert len(_scene(env).panes) == 2


def test_an_open_3d_tab_follows_a_save(fresh: tuple[Env, list[dict[str, Any]]]) -> None:
    env, items = fresh
    viewer = ViewerServer(ServicesBackend(env.services), refresh_s=0.1)
    viewer.start()
    try:
        user = env.services.auth.resolve(env.tokens["reviewer"])
        assert user is not None
        with ViserProbe(viewer.upstream_url(viewer.issue_ticket(user, STEM))) as p:
            p.hello()

            def status(q: ViserProbe) -> str:
                return "\n".join(m for m in q.markdown() if f"**{STEM}**" in m)

            assert p.pump(lambda q: "panes: 0" in status(q)), status(p)
            assert "no ground truth" in status(p)
            first = _save(env, items, version=0)
            assert p.pump(lambda q: "panes: 3" in status(q), timeout_s=10.0), status(p)
            assert f"version {first['version']}" in status(p) and "no ground truth" not in status(p)
            _save(env, items[:1], version=first["version"])
            assert p.pump(lambda q: "panes: 1" in status(q), timeout_s=10.0), status(p)
            # the counts come before the clouds and planes (issue 26, item 10): wait for them
            assert p.pump(lambda q: q.node("/panes/pane_1/plane") is not None, timeout_s=10.0)
            assert p.node("/panes/pane_2/plane") is None
    finally:
        viewer.stop()


def test_the_store_follows_annotation_and_gt_files_even_within_one_clock_tick(
        dataset_dir: Path) -> None:
    import os

    from app.services.samples import SampleStore
    from glassrecon_core.annotation import Annotation, InstanceAnnotation
    from glassrecon_core.io.dataset import write_annotation

    store = SampleStore(dataset_dir)
    paths = dataset.sample_paths(dataset_dir, STEM)
    first = store.load(STEM)
    ann = first.sample.annotation
    assert ann is not None and first.sample.gt_depth_m is not None
    # a same-size rewrite stamped with the same mtime (two saves in one tick)
    st = paths.annotation.stat()
    moved = ann.instances[0].points.copy()
    moved[0] = moved[0][::-1]  # same digits, other order: same file size
    new = Annotation(instances=(InstanceAnnotation(ann.instances[0].mask_id, moved),
                                *ann.instances[1:]))
    write_annotation(paths.annotation, new)
    os.utime(paths.annotation, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert paths.annotation.stat().st_size == st.st_size
    second = store.load(STEM)
    assert second.sample.annotation is not None
    np.testing.assert_array_equal(second.sample.annotation.instances[0].points, moved)
    # only the labels were read again: the decoded images are the same objects
    assert second.sample.rgb is first.sample.rgb and second.sample.depth_m is first.sample.depth_m
    # the GT file too
    gt = first.sample.gt_depth_m.copy()
    gt[0, 0] += 1.0
    dataset.write_npy(paths.gt, gt)
    third = store.load(STEM)
    assert third.sample.gt_depth_m is not None and third.sample.gt_depth_m[0, 0] == gt[0, 0]
    assert store.load(STEM) is third  # unchanged files: a cache hit
    paths.gt.unlink()
    paths.annotation.unlink()
    gone = store.load(STEM).sample
    assert gone.annotation is None and gone.gt_depth_m is None
