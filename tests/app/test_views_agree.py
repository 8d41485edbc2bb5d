"""The 3D view and the compare page report the same AbsRel for the same alignment
request, with and without the glass mask; the compare page's "Show in 3D" link carries
the whole request (link -> parsed request is the identity).

The scene is the issue's: one large see-through pane, where giving the aligners the
glass mask or not changes ``global`` several-fold (0.126 vs 0.032 in the report)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlsplit

import pytest

from app.viewer.backend import ServicesBackend
from app.viewer.relay import parse_deep_link
from app.viewer.scene import build_sample_scene
from app.viewer.server import ViewerServer
from app.viewer.testing import ViserProbe
from glassrecon_core.alignment.request import AlignRequest
from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset
from tests.app.conftest import Env, make_env

STEM = "synth_0000"
PRIOR = "synthetic-depth"


@pytest.fixture(scope="module")
def pane_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("pane") / "dataset"
    write_synthetic_dataset(root, count=1, seed=3, config=SceneConfig(
        width=192, height=144, n_panes=1, coverage="large", failure="see_through"))
    return root


@pytest.fixture
def env(pane_template: Path, tmp_path: Path) -> Iterator[Env]:
    import shutil

    root = tmp_path / "dataset"
    shutil.copytree(pane_template, root)
    e = make_env(root)
    yield e
    e.client.close()
    e.services.db.dispose()


def _compare(env: Env, req: AlignRequest) -> dict[str, Any]:
    body = {"prior": PRIOR, "methods": [req.method], "seed": req.seed, "use_mask": req.use_mask,
            "options": {req.method: dict(req.options)} if req.options else {}}
    r = env.client.post(f"/api/samples/{STEM}/align", json=body, headers=env.h("annotator"))
    assert r.status_code == 200, r.text
    m = r.json()["methods"][0]
    assert "error" not in m, m
    return dict(m)


def _link_request(env: Env, link: str) -> AlignRequest:
    """The request the 3D view gets from a link: parsed from its query, then through the
    relay's redirect to the path form the viewer's websocket keeps."""
    stem, prior, req = parse_deep_link(urlsplit(link).query)
    assert (stem, prior) == (STEM, PRIOR) and req is not None
    r = env.client.get(link, headers=env.h("reviewer"), follow_redirects=False)
    assert r.status_code == 303, r.text
    path = urlsplit(r.headers["location"]).path
    assert path.startswith(f"/viser/sample/{STEM}/{PRIOR}/")
    from_path = AlignRequest.from_path(unquote(path.rstrip("/").rsplit("/", 1)[1]))
    assert from_path == req
    return req


CASES = [AlignRequest(m, seed=s, use_mask=u) for m in ("global", "local", "robust")
         for u in (False, True) for s in (0, 7)]


@pytest.mark.slow
@pytest.mark.parametrize("req", CASES, ids=lambda r: r.query_string())
def test_3d_view_and_compare_report_the_same_absrel(env: Env, req: AlignRequest) -> None:
    m = _compare(env, req)
    assert m["use_mask"] is req.use_mask and m["mask_statement"].startswith(
        "glass mask used" if req.use_mask else "glass mask not used")
    linked = _link_request(env, m["urls"]["viewer"])
    assert linked == req  # round trip: the link carries the whole request
    backend = ServicesBackend(env.services)
    sc = build_sample_scene(backend.load(STEM), prior=backend.load_prior(STEM, PRIOR), request=linked)
    score = sc.prior_score
    assert score is not None and score.gt_source == "GT file"
    assert score.request == req.with_space("depth") and score.mask_used is m["mask_used"]
    assert score.image.absrel == m["image"]["absrel"]
    assert score.glass.absrel == m["glass"]["absrel"]
    assert (score.scale, score.shift) == (m["scale"], m["shift"])


def test_the_mask_matters_on_this_scene(env: Env) -> None:
    blind = _compare(env, AlignRequest("global"))["image"]["absrel"]
    masked = _compare(env, AlignRequest("global", use_mask=True))["image"]["absrel"]
    assert blind > 2.5 * masked  # a view that silently used the other would be far off


def test_options_travel_through_the_link(env: Env) -> None:
    req = AlignRequest("robust", seed=3, use_mask=True,
                       options={"iterations": 5, "inlier_threshold": 0.04, "polish": "ls"})
    m = _compare(env, req)
    assert _link_request(env, m["urls"]["viewer"]) == req
    backend = ServicesBackend(env.services)
    sc = build_sample_scene(backend.load(STEM), prior=backend.load_prior(STEM, PRIOR), request=req)
    assert sc.prior_score is not None and sc.prior_score.image.absrel == m["image"]["absrel"]


def test_an_open_3d_tab_states_the_request_and_the_compare_absrel(env: Env) -> None:
    req = AlignRequest("global", seed=0, use_mask=False)
    m = _compare(env, req)
    linked = _link_request(env, m["urls"]["viewer"])
    viewer = ViewerServer(ServicesBackend(env.services), refresh_s=None)
    viewer.start()
    try:
        user = env.services.auth.resolve(env.tokens["reviewer"])
        assert user is not None
        with ViserProbe(viewer.upstream_url(viewer.issue_ticket(user, STEM, prior=PRIOR,
                                                                request=linked))) as p:
            p.hello()
            want = f"AbsRel {m['image']['absrel']:.4f}"

            def panel(q: ViserProbe) -> str:
                return "\n".join(q.markdown())

            assert p.pump(lambda q: want in panel(q)), panel(p)
            text = panel(p)
            assert "aligned by **global**" in text and "glass mask not used" in text
            # switching the glass mask on in the tab is another request: compare's numbers again
            p.set_value("Use glass mask", True)
            masked = _compare(env, AlignRequest("global", use_mask=True))
            want_masked = f"AbsRel {masked['image']['absrel']:.4f}"
            assert p.pump(lambda q: want_masked in panel(q)), panel(p)
            assert "glass mask used" in panel(p)
    finally:
        viewer.stop()


PLANES_CASES = [AlignRequest("planes", use_mask=u, seed=s) for u in (False, True) for s in (0, 7)] + [
    AlignRequest("planes", options={"min_confidence": 0.5, "iterations": 8})]


@pytest.mark.slow
@pytest.mark.parametrize("req", PLANES_CASES, ids=lambda r: r.query_string())
def test_planes_agrees_between_compare_and_3d_view_and_states_its_mask_use(
        env: Env, req: AlignRequest) -> None:
    """planes is a method of the request like the others: the same numbers in compare and
    the 3D view, and every statement says it uses the glass mask (its use_mask: the fit)."""
    m = _compare(env, req)
    assert m["mask_statement"].startswith("† glass mask used by the pane planes")
    assert ("robust fit blind" in m["mask_statement"]) is (not req.use_mask)
    linked = _link_request(env, m["urls"]["viewer"])
    assert linked == req
    backend = ServicesBackend(env.services)
    sc = build_sample_scene(backend.load(STEM), prior=backend.load_prior(STEM, PRIOR), request=linked)
    score = sc.prior_score
    assert score is not None and score.request == req.with_space("depth")
    assert score.image.absrel == m["image"]["absrel"] and score.glass.absrel == m["glass"]["absrel"]
    assert (score.scale, score.shift) == (m["scale"], m["shift"])
    assert "† glass mask used by the pane planes" in score.text()
    robust = _compare(env, AlignRequest("robust", seed=req.seed, use_mask=req.use_mask,
                                        options={k: v for k, v in req.options.items()
                                                 if k != "min_confidence"}))
    assert (m["scale"], m["shift"]) == (robust["scale"], robust["shift"])  # its robust fit
