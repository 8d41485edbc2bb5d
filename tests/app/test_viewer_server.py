"""The viser server of the 3D view, driven without a browser (app.viewer.server).

A scripted viser client (app.viewer.testing.ViserProbe) connects to viser itself with a
ticket, as the relay does, and the tests check what it is sent: node names, float32
point counts within the budget, pane polygons on their fitted planes, per-client GUIs,
the reviewer-only buttons and their server-side role check, tickets and sharing off.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.services.users import UserInfo
from app.viewer.backend import SampleInfo
from app.viewer.scene import (
    CAMERA_NODE,
    PriorInput,
    build_sample_scene,
    click_node,
    cloud_node,
    outline_node,
    plane_node,
)
from app.viewer.server import ViewerServer
from app.viewer.testing import ViserProbe
from glassrecon_core.alignment.request import AlignRequest
from glassrecon_core.groundtruth import build_ground_truth
from glassrecon_core.io import dataset
from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

REVIEWER = UserInfo(id=1, name="rita", role="reviewer", active=True)
ANNOTATOR = UserInfo(id=2, name="anna", role="annotator", active=True)


class FakeBackend:
    """The viewer's backend over a dataset folder, with users and reviews in memory."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.status = dict.fromkeys(dataset.list_stems(root), "labeled")
        self.roles = {REVIEWER.name: REVIEWER, ANNOTATOR.name: ANNOTATOR}
        self.reviews: list[tuple[str, str, str]] = []

    def samples(self) -> list[SampleInfo]:
        return [SampleInfo(s, st, 1) for s, st in sorted(self.status.items())]

    def sample_info(self, stem: str) -> SampleInfo | None:
        return SampleInfo(stem, self.status[stem], 1) if stem in self.status else None

    def load(self, stem: str) -> dataset.Sample:
        return dataset.load_sample(self.root, stem)

    def priors(self) -> list[str]:
        return dataset.list_priors(self.root)

    def load_prior(self, stem: str, name: str) -> PriorInput | None:
        info = dataset.read_prior_info(self.root, name)
        return PriorInput(name, dataset.read_prior(self.root, name, stem), info.space)

    def current_user(self, user: UserInfo) -> UserInfo | None:
        return self.roles.get(user.name)

    def review(self, stem: str, *, decision: str, reason: Any, comment: Any, version: Any,
               user: UserInfo) -> dict[str, Any]:
        self.reviews.append((stem, decision, user.name))
        self.status[stem] = "accepted" if decision == "accept" else "rejected"
        return {"stem": stem, "status": self.status[stem]}


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    r = tmp_path_factory.mktemp("viewer_server") / "ds"
    write_synthetic_dataset(r, count=2, seed=0, config=SceneConfig(width=320, height=240))
    return r


@pytest.fixture
def backend(root: Path) -> FakeBackend:
    return FakeBackend(root)


@pytest.fixture
def viewer(backend: FakeBackend) -> Iterator[ViewerServer]:
    v = ViewerServer(backend)
    v.start()
    yield v
    v.stop()


def connect(viewer: ViewerServer, user: UserInfo, stem: str | None = "synth_0000") -> ViserProbe:
    probe = ViserProbe(viewer.upstream_url(viewer.issue_ticket(user, stem)))
    probe.hello()
    return probe


def _scene_shown(p: ViserProbe) -> bool:
    return p.node(CAMERA_NODE) is not None


def _points(node: dict[str, Any]) -> np.ndarray:
    pts = node["props"]["points"]
    assert pts.dtype == np.float32, "positions must travel as float32, not viser's float16 default"
    return pts.reshape(-1, 3)


def test_a_sample_produces_its_clouds_panes_clicks_and_frustum(
    viewer: ViewerServer, backend: FakeBackend
) -> None:
    with connect(viewer, REVIEWER) as p:
        assert p.pump(_scene_shown)
        sample = backend.load("synth_0000")
        assert sample.annotation is not None
        gt = build_ground_truth(sample.depth_m, sample.mask, sample.intrinsics, sample.annotation)
        expected = build_sample_scene(sample, prior=backend.load_prior("synth_0000", "synthetic-depth"))
        fits = {f.mask_id: f for f in gt.instances if f.ok}
        names = set(p.nodes)
        want = {cloud_node(x) for x in ("raw", "gt", "prior")} | {CAMERA_NODE}
        want |= {plane_node(m) for m in fits} | {outline_node(m) for m in fits}
        want |= {click_node(pane.mask_id, k) for pane in expected.panes for k in range(len(pane.clicks_m))}
        assert want <= names
        assert p.nodes[CAMERA_NODE]["type"] == "CameraFrustumMessage"
        for layer in expected.clouds:
            node = p.node(cloud_node(layer.name))
            assert node is not None and node["type"] == "PointCloudMessage"
            pts = _points(node)
            assert pts.shape[0] == layer.cloud.size <= 500_000
            np.testing.assert_array_equal(pts, layer.cloud.points_m)  # bit-exact, float32
        for mask_id, fit in fits.items():
            mesh = p.node(plane_node(mask_id))
            assert mesh is not None and mesh["type"] == "MeshMessage"
            vertices = mesh["props"]["vertices"].reshape(-1, 3)
            assert vertices.shape[0] >= 3
            assert fit.plane is not None
            np.testing.assert_allclose(fit.plane.signed_distance(vertices), 0.0, atol=1e-5)
            assert 0.0 < mesh["props"]["opacity"] < 1.0  # semi-transparent
            outline = p.nodes[outline_node(mask_id)]["props"]["points"].reshape(-1, 3)
            np.testing.assert_allclose(fit.plane.signed_distance(outline), 0.0, atol=1e-5)
        # the prior layer starts hidden; raw and GT are shown
        vis = {m["name"]: m["visible"] for f in p.frames for m in f.of_type("SetSceneNodeVisibilityMessage")}
        assert vis[cloud_node("prior")] is False and vis[cloud_node("raw")] is True
        session = viewer.wait_session(next(iter(viewer.sessions())))
        assert session is not None and session.stem == "synth_0000"


def test_point_budget_slider_and_layer_toggle(viewer: ViewerServer) -> None:
    with connect(viewer, ANNOTATOR) as p:
        assert p.pump(_scene_shown)
        p.set_value("Point budget", 10_000)
        assert p.pump(lambda q: all(
            (n := q.node(cloud_node(x))) is not None and _points(n).shape[0] <= 10_000
            for x in ("raw", "gt", "prior")))
        p.pump(quiet_s=0.3, timeout_s=3.0)  # the rest of the rebuilt scene
        seen = len(p.frames)
        p.set_value("Raw sensor", False)

        def hidden(q: ViserProbe) -> bool:
            return any(m["name"] == cloud_node("raw") and m["visible"] is False
                       for f in q.frames[seen:] for m in f.of_type("SetSceneNodeVisibilityMessage"))

        assert p.pump(hidden)
        # a toggle resends no points
        assert not any(f.of_type("PointCloudMessage") for f in p.frames[seen:])


def test_two_browsers_have_their_own_scenes(viewer: ViewerServer) -> None:
    with connect(viewer, REVIEWER, "synth_0000") as a, connect(viewer, ANNOTATOR, "synth_0001") as b:
        assert a.pump(_scene_shown) and b.pump(_scene_shown)
        assert not np.array_equal(_points(a.nodes[cloud_node("raw")]), _points(b.nodes[cloud_node("raw")]))
        seen_b = len(b.frames)
        a.set_value("Sample", "synth_0001")
        assert a.pump(lambda q: any("synth_0001" in m for m in q.markdown()))
        b.pump(quiet_s=0.5, timeout_s=2.0)
        assert not any(f.of_type("PointCloudMessage") for f in b.frames[seen_b:])
        sessions = {s.user.name: s.stem for s in viewer.sessions().values()}
        assert sessions == {"rita": "synth_0001", "anna": "synth_0001"}


def test_review_buttons_only_for_reviewers_and_checked_on_the_server(
    viewer: ViewerServer, backend: FakeBackend
) -> None:
    with connect(viewer, REVIEWER) as rev, connect(viewer, ANNOTATOR) as ann:
        assert rev.pump(_scene_shown) and ann.pump(_scene_shown)
        assert {"Accept", "Reject"} <= set(rev.labels())
        assert "Accept" not in ann.labels() and "Reject" not in ann.labels()
        # the annotator forges a press of the reviewer's button: another client's GUI, ignored
        from viser import _messages

        ann.send(_messages.GuiUpdateMessage(uuid=rev.labels()["Accept"]["uuid"], updates={"value": True}))
        ann.pump(quiet_s=0.5, timeout_s=2.0)
        assert backend.reviews == []
        # the reviewer is demoted while the tab is open: the press is refused on the server
        backend.roles["rita"] = UserInfo(id=1, name="rita", role="annotator", active=True)
        rev.press("Accept")
        assert rev.pump(lambda q: any(n["title"] == "Refused" for n in q.notifications))
        assert backend.reviews == [] and backend.status["synth_0000"] == "labeled"
        # restored: the press is recorded
        backend.roles["rita"] = REVIEWER
        rev.press("Accept")
        assert rev.pump(lambda q: any(n["title"] == "Review recorded" for n in q.notifications))
        assert backend.reviews == [("synth_0000", "accept", "rita")]


def test_connections_without_a_valid_ticket_get_nothing(viewer: ViewerServer) -> None:
    base = f"ws://127.0.0.1:{viewer.port}"
    used = viewer.issue_ticket(REVIEWER, None)
    with ViserProbe(viewer.upstream_url(used)) as ok:
        ok.hello()
        assert ok.pump(_scene_shown)
    for url in (f"{base}/", f"{base}/ticket/forged", viewer.upstream_url(used)):  # none, forged, reused
        with ViserProbe(url) as p:
            p.hello()
            assert not p.pump(_scene_shown, timeout_s=2.0)
            assert p.closed_code == 1008
            assert p.labels() == {}
    viewer.ticket_ttl_s = -1.0  # expired at once
    with ViserProbe(viewer.upstream_url(viewer.issue_ticket(REVIEWER, None))) as late:
        late.hello()
        assert not late.pump(_scene_shown, timeout_s=2.0) and late.closed_code == 1008


def test_sharing_is_off(viewer: ViewerServer, monkeypatch: pytest.MonkeyPatch) -> None:
    import viser._viser as viser_module
    from viser import _messages

    made: list[Any] = []
    monkeypatch.setattr(viser_module, "ViserTunnel", lambda *a, **k: made.append(a))
    with connect(viewer, REVIEWER) as p:
        assert p.pump(_scene_shown)
        themes = [m for f in p.frames for m in f.of_type("ThemeConfigurationMessage")]
        assert themes and themes[-1]["show_share_button"] is False
        p.send(_messages.ShareUrlRequest())  # straight to viser, around the relay
        p.pump(quiet_s=0.5, timeout_s=2.0)
    assert made == []
    assert viewer.viser.request_share_url() is None


def test_a_broken_sample_is_a_note_not_a_dead_tab(viewer: ViewerServer, backend: FakeBackend,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    from glassrecon_core.errors import DatasetError

    def broken(stem: str) -> dataset.Sample:
        raise DatasetError(f"{stem}: sensor depth unreadable")

    monkeypatch.setattr(backend, "load", broken)
    with connect(viewer, ANNOTATOR) as p:
        assert p.pump(lambda q: any("sensor depth unreadable" in m for m in q.markdown()))
        assert "Sample" in p.labels() and p.node(CAMERA_NODE) is None
        monkeypatch.undo()
        p.set_value("Sample", "synth_0001")  # the tab still works
        assert p.pump(_scene_shown)


def test_a_deep_link_ticket_opens_the_aligned_prior(viewer: ViewerServer) -> None:
    req = AlignRequest(method="local", seed=4, use_mask=True, options={"iterations": 20})
    ticket = viewer.issue_ticket(REVIEWER, "synth_0000", prior="synthetic-depth", request=req)
    with ViserProbe(viewer.upstream_url(ticket)) as p:
        p.hello()
        assert p.pump(_scene_shown)
        p.pump(quiet_s=0.3, timeout_s=3.0)
        session = viewer.wait_session(next(iter(viewer.sessions())))
        assert session is not None
        assert session.prior == "synthetic-depth" and session.request == req
        assert session.scene is not None and session.scene.prior_score is not None
        assert session.scene.prior_score.request == req.with_space("depth")
        text = "\n".join(p.markdown())
        assert "aligned by **local**" in text and "glass mask used" in text and "iterations=20" in text
        vis = {m["name"]: m["visible"] for f in p.frames for m in f.of_type("SetSceneNodeVisibilityMessage")}
        assert vis[cloud_node("prior")] is True


def test_the_review_panel_preselects_no_reject_reason(viewer: ViewerServer, backend: FakeBackend) -> None:
    from app.viewer.server import NO_REASON

    with connect(viewer, REVIEWER) as rev:
        assert rev.pump(_scene_shown)
        reason = rev.labels()["Reject reason"]
        assert reason["value"] == NO_REASON and reason["props"]["options"][0] == NO_REASON
        rev.press("Reject")  # no reason chosen: nothing is recorded, the panel asks for one
        assert rev.pump(lambda q: any(n["title"] == "Choose a reason" for n in q.notifications))
        assert backend.reviews == [] and backend.status["synth_0000"] == "labeled"


def test_the_status_words_are_the_pages_words() -> None:
    """One mapping of status to words: app.models.STATUS_LABELS (the 3D view, the demo)
    says what static/js/api.js STATUS_LABELS says (the pages)."""
    import re
    from pathlib import Path

    from app.models import STATUS_LABELS, STATUSES

    js = (Path(__file__).resolve().parents[2] / "static" / "js" / "api.js").read_text(encoding="utf-8")
    block = js[js.index("export const STATUS_LABELS"):]
    block = block[:block.index("};")]
    pages = dict(re.findall(r'(\w+): "([^"]+)"', block))
    assert pages == STATUS_LABELS
    assert set(STATUS_LABELS) == set(STATUSES)
