"""The 3D view through the app's own port: the /viser page and websocket relay
(app.viewer.relay), on a real uvicorn server with the app's auth and database."""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from websockets.exceptions import InvalidStatus

from app.main import create_app
from app.services.users import add_user
from app.viewer import viewer_of
from app.viewer.scene import CAMERA_NODE, cloud_node
from app.viewer.server import ViewerServer
from app.viewer.testing import ViserProbe, serve_in_thread
from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

ROLES = {"rev": "reviewer", "ann": "annotator"}


@dataclass
class Site:
    app: Any
    viewer: ViewerServer
    base: str
    tokens: dict[str, str]

    @property
    def ws(self) -> str:
        return self.base.replace("http://", "ws://")

    def cookie(self, who: str) -> dict[str, str]:
        return {"Cookie": f"{self.app.state.services.settings.cookie_name}={self.tokens[who]}"}


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Site]:
    root: Path = tmp_path_factory.mktemp("viewer_relay") / "ds"
    write_synthetic_dataset(root, count=2, seed=0, config=SceneConfig(width=320, height=240))
    app = create_app(dataset=root, reindex_interval_s=0)
    viewer = viewer_of(app)  # create_app mounts the 3D view (viewer_enabled defaults to on)
    db = app.state.services.db
    tokens = {name: add_user(db, name, role)[1] for name, role in ROLES.items()}
    with serve_in_thread(app) as base:
        yield Site(app=app, viewer=viewer, base=base, tokens=tokens)
    assert not viewer.running  # the app's shutdown stopped viser
    db.dispose()


def _shown(p: ViserProbe) -> bool:
    return p.node(CAMERA_NODE) is not None


def test_page_needs_a_token_and_moves_it_into_the_login_cookie(site: Site) -> None:
    with httpx.Client(base_url=site.base, follow_redirects=False) as c:
        assert c.get("/viser/").status_code == 401
        assert c.get("/viser/?token=grt_not_a_token").status_code == 401
        r = c.get(f"/viser/sample/synth_0000/?token={site.tokens['rev']}&darkMode=1")
        assert r.status_code == 303
        assert r.headers["location"] == "/viser/sample/synth_0000/?darkMode=1"  # token gone
        cookie = r.headers["set-cookie"].lower()
        assert "httponly" in cookie and "samesite=strict" in cookie
        assert c.cookies.get(site.app.state.services.settings.cookie_name) == site.tokens["rev"]
        page = c.get("/viser/sample/synth_0000/", headers={"Accept-Encoding": "gzip"})
        assert page.status_code == 200
        assert page.headers["content-encoding"] == "gzip"
        assert page.headers["x-frame-options"] == "SAMEORIGIN"  # embeddable by the app's own pages
        import viser

        index = Path(viser.__file__).parent / "client" / "build" / "index.html"
        assert page.content == index.read_bytes()
        assert c.get("/viser", follow_redirects=False).headers["location"] == "/viser/"
        assert c.get("/viser/sample/no_such_sample/").status_code == 404
        assert c.get("/viser/sample/..%2Fimages/").status_code == 404


@pytest.mark.parametrize("case", ["no token", "bad cookie", "bad query token", "foreign origin",
                                  "not viser"])
def test_websocket_refused_before_anything_is_relayed(site: Site, case: str) -> None:
    url, headers, proto = f"{site.ws}/viser", {}, None
    if case == "bad cookie":
        headers = {"Cookie": f"{site.app.state.services.settings.cookie_name}=grt_wrong"}
    elif case == "bad query token":
        url += "?token=grt_wrong"
    elif case == "foreign origin":
        headers = {**site.cookie("rev"), "Origin": "http://evil.example"}
    elif case == "not viser":
        headers, proto = site.cookie("rev"), "chat"
    before = len(site.viewer.sessions())
    with pytest.raises(InvalidStatus) as err:
        ViserProbe(url, headers=headers, protocol=proto)
    assert err.value.response.status_code == 403
    assert len(site.viewer.sessions()) == before


def test_cookie_or_query_token_opens_the_sample_of_the_url(site: Site) -> None:
    with ViserProbe(f"{site.ws}/viser/sample/synth_0001", headers=site.cookie("ann")) as p:
        assert p.hello() and p.pump(_shown)
        assert p.pump(lambda q: any("**synth_0001**" in m for m in q.markdown()))
        assert "Accept" not in p.labels()  # annotator: no review buttons
    same_origin = {"Origin": site.base}
    with ViserProbe(f"{site.ws}/viser?token={site.tokens['rev']}", headers=same_origin) as p:
        assert p.hello() and p.pump(_shown)
        assert p.pump(lambda q: any("**synth_0000**" in m for m in q.markdown()))  # the first sample
        assert {"Accept", "Reject"} <= set(p.labels())


def _session_of(viewer: ViewerServer, name: str) -> Any:
    found = [s for s in viewer.sessions().values() if s.user.name == name and s.scene is not None]
    assert found, f"no session of {name}"
    return found[-1]


def test_relay_passes_a_500k_point_cloud_and_keeps_the_connection(site: Site) -> None:
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(500_000, 3)).astype(np.float32) * np.float32(3.0)
    cols = rng.integers(0, 256, (500_000, 3), dtype=np.uint8)
    with ViserProbe(f"{site.ws}/viser/sample/synth_0000", headers=site.cookie("ann")) as p:
        assert p.hello() and p.pump(_shown)
        session = _session_of(site.viewer, "ann")
        for k in range(2):  # twice: the relay keeps going after a large message
            session.client.scene.add_point_cloud(f"/big/{k}", pts, cols, precision="float32")
            assert p.pump(lambda q, k=k: q.node(f"/big/{k}") is not None)
            node = p.nodes[f"/big/{k}"]
            np.testing.assert_array_equal(node["props"]["points"].reshape(-1, 3), pts)
            np.testing.assert_array_equal(node["props"]["colors"].reshape(-1, 3), cols)
            assert max(f.size for f in p.frames) > 7_000_000
        seen = len(p.frames)
        p.set_value("Raw sensor", False)  # browser -> server still works, and back
        assert p.pump(lambda q: any(m["name"] == cloud_node("raw") and m["visible"] is False
                                    for f in q.frames[seen:]
                                    for m in f.of_type("SetSceneNodeVisibilityMessage")))
        assert p.closed_code is None
    # the browser left: the relay closed its upstream and viser dropped the session
    deadline = time.monotonic() + 10
    while session.client.client_id in site.viewer.sessions() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert session.client.client_id not in site.viewer.sessions()


def test_relay_drops_share_requests(site: Site, monkeypatch: pytest.MonkeyPatch,
                                    caplog: pytest.LogCaptureFixture) -> None:
    import viser._viser as viser_module
    from viser import _messages

    made: list[Any] = []
    monkeypatch.setattr(viser_module, "ViserTunnel", lambda *a, **k: made.append(a))
    with caplog.at_level(logging.WARNING, logger="glassrecon.viewer"):
        with ViserProbe(f"{site.ws}/viser", headers=site.cookie("ann")) as p:
            assert p.hello() and p.pump(_shown)
            assert p.send(_messages.ShareUrlRequest())
            p.pump(lambda _q: "dropped a share request" in caplog.text, timeout_s=5.0)
    assert "dropped a share request" in caplog.text
    assert made == []


def test_accept_in_the_3d_view_goes_through_the_review_service(site: Site) -> None:
    from app.services.catalog import list_samples

    def status(stem: str) -> str:
        items = list_samples(site.app.state.services.db)["items"]
        return next(i["status"] for i in items if i["stem"] == stem)

    assert status("synth_0001") == "labeled"
    with ViserProbe(f"{site.ws}/viser/sample/synth_0001", headers=site.cookie("rev")) as p:
        assert p.hello() and p.pump(_shown)
        p.set_value("Comment", "planes look right")
        p.press("Accept")
        assert p.pump(lambda q: any(n["title"] == "Review recorded" for n in q.notifications))
    assert status("synth_0001") == "accepted"
    with httpx.Client(base_url=site.base) as c:
        reviews = c.get("/api/samples/synth_0001", headers={"Authorization": f"Bearer {site.tokens['rev']}"})
        assert reviews.status_code == 200


def test_query_deep_links_become_paths(site: Site) -> None:
    with httpx.Client(base_url=site.base, follow_redirects=False, cookies=None) as c:
        h = site.cookie("rev")
        r = c.get("/viser/?stem=synth_0001&prior=synthetic-depth&method=global", headers=h)
        assert r.status_code == 303
        assert r.headers["location"] == ("/viser/sample/synth_0001/synthetic-depth/"
                                         "method=global&space=auto&seed=0&use_mask=false/")
        assert c.get(r.headers["location"], headers=h).status_code == 200
        # the whole request travels: seed, glass mask, options
        r = c.get("/viser/?stem=synth_0001&prior=synthetic-depth&method=robust&seed=7&use_mask=true"
                  "&opt.iterations=32", headers=h)
        assert r.headers["location"] == ("/viser/sample/synth_0001/synthetic-depth/method=robust&space=auto"
                                         "&seed=7&use_mask=true&opt.iterations=32/")
        assert c.get(r.headers["location"], headers=h).status_code == 200
        assert c.get("/viser/sample/synth_0001/synthetic-depth/global/", headers=h).status_code == 200
        assert c.get("/viser/?stem=synth_0001", headers=h).headers["location"] == "/viser/sample/synth_0001/"
        assert c.get("/viser/sample/synth_0001/synthetic-depth/bogus/", headers=h).status_code == 404
        bad = c.get("/viser/sample/synth_0001/synthetic-depth/method=global&seed=x/", headers=h)
        assert bad.status_code == 404 and "seed" in bad.text
        bad = c.get("/viser/?stem=synth_0001&prior=synthetic-depth&method=global&opt.iterations=5",
                    headers=h)
        assert bad.status_code == 422 and "options.iterations" in bad.text


def test_an_open_view_closes_when_its_user_is_disabled(site: Site, monkeypatch: pytest.MonkeyPatch) -> None:
    from app.services.users import update_user
    from app.viewer import relay

    monkeypatch.setattr(relay, "REVALIDATE_S", 0.2)
    services = site.app.state.services
    _, token = add_user(services.db, "leaver", "annotator")
    cookie = {"Cookie": f"{services.settings.cookie_name}={token}"}
    with ViserProbe(f"{site.ws}/viser/sample/synth_0000", headers=cookie) as p:
        assert p.hello() and p.pump(_shown)
        update_user(services.db, "leaver", active=False)
        services.auth.forget_all()
        assert p.pump(lambda q: q.closed_code is not None, timeout_s=10)
        assert p.closed_code == 1008
