"""The 3D view in headless Chromium (SwiftShader WebGL): loaded through /viser with a
token, rendered, refused without a token, and a reviewer-only button refused on the
server for an annotator.

The app runs in a thread (uvicorn, 127.0.0.1, ephemeral port) with the 3D view mounted;
viser runs inside it on its own 127.0.0.1 port, never opened by the browser. Screenshots go
to ``artifacts/screenshots/viewer-*.png`` (git-ignored).
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.e2e.conftest import chromium, require_browser

pytestmark = pytest.mark.e2e

REPO = Path(__file__).resolve().parents[2]
SCREENSHOTS = REPO / "artifacts" / "screenshots"
#: SwiftShader gives WebGL without a GPU; nothing else may reach the network.
GL_ARGS = [
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    "--disable-sync",
]
VIEWPORT = {"width": 1280, "height": 800}
USERS = {"rev": "reviewer", "ann": "annotator", "rev2": "reviewer"}
#: Points per cloud: a quarter of the 320x240 pixels (stride 2) keeps SwiftShader quick.
BUDGET = 20_000


@dataclass
class Site:
    url: str
    app: Any
    tokens: dict[str, str]

    def status(self, stem: str) -> str:
        from app.services.catalog import list_samples

        items = list_samples(self.app.state.services.db)["items"]
        return str(next(i["status"] for i in items if i["stem"] == stem))


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Site]:
    require_browser()
    from app.main import create_app
    from app.services.users import add_user
    from app.viewer.testing import serve_in_thread
    from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

    root = tmp_path_factory.mktemp("viewer_e2e") / "ds"
    write_synthetic_dataset(root, count=2, seed=0, config=SceneConfig(width=320, height=240))
    app = create_app(dataset=root, reindex_interval_s=0, viewer_point_budget=BUDGET)
    db = app.state.services.db
    tokens = {name: add_user(db, name, role)[1] for name, role in USERS.items()}
    with serve_in_thread(app) as url:
        yield Site(url=url, app=app, tokens=tokens)
    db.dispose()


@pytest.fixture(scope="module")
def gl_browser(site: Site) -> Iterator[Any]:
    with chromium(GL_ARGS) as b:
        yield b


@pytest.fixture
def context(gl_browser: Any, site: Site) -> Iterator[Any]:
    """A fresh browser context (no cookies) whose requests may only go to the app."""
    ctx = gl_browser.new_context(viewport=VIEWPORT, device_scale_factor=1)
    ctx.set_default_timeout(30_000)
    foreign: list[str] = []

    def guard(route: Any) -> None:
        url = route.request.url
        if url.startswith((site.url, "blob:", "data:")):
            route.continue_()
        else:
            foreign.append(url)
            route.abort()

    ctx.route("**/*", guard)
    ctx.foreign = foreign  # type: ignore[attr-defined]
    yield ctx
    ctx.close()
    assert foreign == [], f"the 3D view tried to reach the network: {foreign}"


def open_view(ctx: Any, site: Site, who: str, stem: str) -> Any:
    page = ctx.new_page()
    sockets: list[str] = []
    page.on("websocket", lambda ws: sockets.append(ws.url))
    page.sockets = sockets
    page.goto(f"{site.url}/viser/sample/{stem}/?token={site.tokens[who]}")
    page.get_by_text("Signed in as").wait_for()
    page.get_by_text(f"{stem}: ").first.wait_for()  # the status line: the scene was built
    return page


def hide_notifications(page: Any) -> None:
    """Hide viser's notices (e.g. 'Software WebGL rendering detected') for screenshots."""
    page.add_style_tag(content=".mantine-Notifications-root { display: none !important; }")


def view_pixels(page: Any, path: Path) -> np.ndarray:
    """Screenshot of the page saved at ``path``; returns the 3D area left of the GUI panel
    as (H, W, 3) uint8 RGB."""
    import cv2

    page.screenshot(path=str(path))
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert img is not None
    return np.asarray(img[:, :900, ::-1])


def background_colour(img: np.ndarray) -> np.ndarray:
    """The most common colour of ``img`` (H, W, 3) uint8: the 3D view's background."""
    colours, counts = np.unique(img.reshape(-1, 3), axis=0, return_counts=True)
    return np.asarray(colours[int(np.argmax(counts))])


def drawn_fraction(img: np.ndarray) -> float:
    """Fraction of the 3D area that is not the background (its most common colour: dark
    in the app's theme, near-white before)."""
    diff = np.abs(img.astype(np.int16) - background_colour(img).astype(np.int16)).max(axis=2)
    return float((diff > 20).mean())


def luminance(rgb: np.ndarray) -> float:
    r, g, b = (float(x) for x in rgb[:3])
    return 0.2126 * r + 0.7152 * g + 0.0722 * b


def test_view_loads_through_viser_with_a_token_and_renders(context: Any, site: Site) -> None:
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    page = open_view(context, site, "rev", "synth_0000")
    # the token left the address bar (viser itself adds ?websocket=<its URL>)
    assert page.url.startswith(f"{site.url}/viser/sample/synth_0000/") and "token" not in page.url
    ws_url = site.url.replace("http://", "ws://") + "/viser/sample/synth_0000"
    assert page.sockets == [ws_url]  # the app's port, never viser's own
    page.get_by_text("(stride 2)").first.wait_for()  # the point budget was applied
    page.get_by_role("button", name="Accept").wait_for()
    # the review panel pre-selects no reject reason (issue 18)
    reason = page.get_by_label("Reject reason").first
    reason.wait_for(state="attached")
    assert reason.input_value() == "(choose a reason)"
    hide_notifications(page)
    deadline = time.monotonic() + 30
    while True:  # SwiftShader needs a moment for the first frames (and viser fades in)
        time.sleep(1.0)
        img = view_pixels(page, SCREENSHOTS / "viewer-rgb.png")
        if drawn_fraction(img) > 0.15 or time.monotonic() > deadline:
            break
    assert drawn_fraction(img) > 0.15, "the point clouds were not rendered"
    assert len(np.unique(img.reshape(-1, 3) // 16, axis=0)) > 50  # RGB colours, not one flat blob
    # colour by error, side by side, through the GUI: the view changes and stays connected
    page.get_by_label("Colour by").first.click()
    page.get_by_role("option", name="error vs GT").click()
    page.get_by_label("Layout").first.click()
    page.get_by_role("option", name="side by side").click()
    deadline = time.monotonic() + 30
    while True:  # poll: a loaded machine may take more than a second to draw the new view
        time.sleep(0.5)
        after = view_pixels(page, SCREENSHOTS / "viewer-error-side-by-side.png")
        changed = float(np.abs(after.astype(np.int16) - img.astype(np.int16)).mean())
        if (drawn_fraction(after) > 0.08 and changed > 5) or time.monotonic() > deadline:
            break
    assert drawn_fraction(after) > 0.08
    assert changed > 5, "colour by error / side by side did not change the view"


def test_without_a_token_nothing_is_served_or_relayed(context: Any, site: Site) -> None:
    page = context.new_page()
    # the page request is sent to the login page (303), which then comes back to the view
    r = context.request.get(f"{site.url}/viser/sample/synth_0000/", headers={"Accept": "text/html"},
                            max_redirects=0)
    assert r.status == 303 and r.headers["location"] == "/login?next=/viser/sample/synth_0000/"
    resp = page.goto(f"{site.url}/viser/sample/synth_0000/")
    assert resp is not None and resp.url == f"{site.url}/login?next=/viser/sample/synth_0000/"
    assert "viser" not in (page.title() or "").lower()  # none of the 3D view was served
    result = page.evaluate(
        """([url, proto]) => new Promise((resolve) => {
            const ws = new WebSocket(url, [proto]);
            let opened = false;
            ws.onopen = () => { opened = true; };
            ws.onclose = (e) => resolve({opened, code: e.code});
        })""",
        [site.url.replace("http://", "ws://") + "/viser", _subprotocol()],
    )
    assert result == {"opened": False, "code": 1006}  # the handshake was refused


def test_annotator_has_no_review_buttons_and_a_press_without_the_role_is_refused(
    context: Any, gl_browser: Any, site: Site
) -> None:
    from app.services.users import update_user

    page = open_view(context, site, "ann", "synth_0001")
    assert page.get_by_text("Signed in as ann (annotator)").count() == 1
    assert page.get_by_role("button", name="Accept").count() == 0
    assert page.get_by_role("button", name="Reject").count() == 0
    page.close()  # two SwiftShader pages at once crawl on a small machine
    # a reviewer's tab is open; the account is made an annotator; the press is refused
    other = gl_browser.new_context(viewport={"width": 960, "height": 640})
    other.set_default_timeout(30_000)
    try:
        rev = open_view(other, site, "rev2", "synth_0001")
        accept = rev.get_by_role("button", name="Accept")
        accept.wait_for()
        update_user(site.app.state.services.db, "rev2", role="annotator")
        # a real mouse click; force: SwiftShader frames are too slow for the "stable" check
        accept.click(force=True)
        rev.get_by_text("refused: your role (annotator) may not review").first.wait_for()
        rev.get_by_text("Refused", exact=True).wait_for()  # the notification
        rev.screenshot(path=str(SCREENSHOTS / "viewer-refused.png"))
        assert site.status("synth_0001") == "labeled"
    finally:
        other.close()


def _subprotocol() -> str:
    from app.viewer.protocol import subprotocol

    return subprotocol()


def test_a_compare_link_opens_the_same_request_with_the_compare_absrel(context: Any, site: Site) -> None:
    import httpx

    from glassrecon_core.alignment.request import AlignRequest

    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    h = {"Authorization": f"Bearer {site.tokens['rev']}"}
    body = {"prior": "synthetic-depth", "methods": ["global"], "seed": 2, "use_mask": True}
    res = httpx.post(f"{site.url}/api/samples/synth_0000/align", json=body, headers=h, timeout=60).json()
    m = res["methods"][0]
    link = m["urls"]["viewer"]  # what "Show in 3D" opens
    req = AlignRequest("global", seed=2, use_mask=True)
    page = context.new_page()
    sockets: list[str] = []
    page.on("websocket", lambda ws: sockets.append(ws.url))
    page.goto(f"{site.url}{link}&token={site.tokens['rev']}")
    page.get_by_text("Signed in as").wait_for()
    # the whole request reached the viewer through the path its websocket keeps
    assert page.url.startswith(f"{site.url}/viser/sample/synth_0000/synthetic-depth/{req.query_string()}/")
    assert sockets == [site.url.replace("http://", "ws://")
                       + f"/viser/sample/synth_0000/synthetic-depth/{req.query_string()}"]
    page.get_by_text(f"AbsRel {m['image']['absrel']:.4f}").first.wait_for()
    assert page.get_by_text("glass mask used").count() >= 1
    page.get_by_text("Use glass mask").first.wait_for()  # the Prior folder is open: a prior was linked
    hide_notifications(page)
    time.sleep(1.0)
    page.screenshot(path=str(SCREENSHOTS / "viewer-request.png"))
    page.close()


def test_the_3d_view_wears_the_apps_dark_theme_and_words(context: Any, site: Site) -> None:
    """Issue 26 items 9 and 10: dark like the app (not viser's light default), the app's
    accent, and the statuses in the words of the other pages ("In progress")."""
    import sqlalchemy as sa

    from app.models import Sample

    stem = "synth_0001"
    with site.app.state.services.db.write() as s:
        s.execute(sa.update(Sample).where(Sample.stem == stem).values(status="in_progress"))
    try:
        page = open_view(context, site, "rev", stem)
        page.get_by_text(f"{stem}: In progress").first.wait_for()
        assert page.get_by_text("in_progress").count() == 0
        hide_notifications(page)
        time.sleep(1.0)
        page.screenshot(path=str(SCREENSHOTS / "viewer-dark.png"))
        import cv2

        img = cv2.imread(str(SCREENSHOTS / "viewer-dark.png"), cv2.IMREAD_COLOR)[:, :, ::-1]
        assert luminance(background_colour(img[:, :900])) < 60, "the 3D view's background is not dark"
        panel = page.evaluate("""() => { const el = document.elementFromPoint(innerWidth - 60, 60);
            const clear = (c) => /rgba\\(0, 0, 0, 0\\)|transparent/.test(c);
            let e = el;
            while (e && clear(getComputedStyle(e).backgroundColor)) e = e.parentElement;
            return e ? getComputedStyle(e).backgroundColor : null; }""")
        nums = [int(x) for x in panel[panel.index("(") + 1:panel.index(")")].split(",")[:3]]
        assert luminance(np.asarray(nums)) < 80, f"the GUI panel is light: {panel}"
    finally:
        with site.app.state.services.db.write() as s:
            s.execute(sa.update(Sample).where(Sample.stem == stem).values(status="labeled"))


def test_while_it_loads_the_view_says_so_then_shows_the_counts(context: Any, site: Site) -> None:
    """Issue 26 item 10: a slow load shows "Loading ..." (status line and a notification),
    then the point counts; never a blank panel."""
    backend = site.app.state.services.viewer.backend
    real = backend.load

    def slow(stem: str) -> Any:
        time.sleep(8.0)  # long enough for a loaded machine to draw the panel first
        return real(stem)

    backend.load = slow
    try:
        page = context.new_page()
        page.goto(f"{site.url}/viser/sample/synth_0000/?token={site.tokens['rev']}")
        page.get_by_text("Signed in as").wait_for()
        page.get_by_text("Loading synth_0000").first.wait_for(timeout=7000)
        assert page.get_by_text("(stride").count() == 0  # not loaded yet: it said so
        page.screenshot(path=str(SCREENSHOTS / "viewer-loading.png"))
        page.get_by_text("(stride 2)").first.wait_for(timeout=30_000)
        assert page.get_by_text(re.compile(r"raw [\d,]+")).count() >= 1  # the point counts
        page.get_by_text("Loading synth_0000").first.wait_for(state="hidden", timeout=10_000)
    finally:
        backend.load = real
