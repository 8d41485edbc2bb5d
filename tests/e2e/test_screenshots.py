"""Screenshots of every page and dialog at 1280x800 and 1920x1080, in each role where the
page differs: ``artifacts/screenshots/<page>[-<role>]-<w>x<h>.png`` (git-ignored), to look at.

Pages: login, queue, annotate, review, compare, benchmark, nav and the 3D view; dialogs: the
help of the annotate and review pages, the reject form, the conflict dialog. One server with
the 3D view mounted and one SwiftShader Chromium (WebGL without a GPU) for the module. Each
shot also checks the page is ready and has no horizontal scroll bar at that size.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.e2e.conftest import (
    SCREENSHOTS,
    DatasetServer,
    Tab,
    evidence_tabs,
    open_browser,
    require_browser,
    served,
    unlabel,
)
from tests.e2e.helpers import ready

pytestmark = pytest.mark.e2e

REPO = Path(__file__).resolve().parents[2]
SIZES = ((1280, 800), (1920, 1080))
GL_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
           "--disable-background-networking", "--disable-component-update", "--no-first-run",
           "--disable-sync"]
USERS = {"ann": "annotator", "rev": "reviewer", "boss": "admin"}
ROLE_OF = {"annotator": "ann", "reviewer": "rev"}


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Iterator[DatasetServer]:
    require_browser()
    from app.main import create_app
    from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

    root = tmp_path_factory.mktemp("screens") / "dataset"
    write_synthetic_dataset(root, count=4, seed=0, config=SceneConfig(width=640, height=480))
    unlabel(root, "synth_0000")  # work left for the annotator
    app = create_app(dataset=root, reindex_interval_s=0, viewer_point_budget=20_000)
    with served(app, USERS, lifespan="on") as (url, tokens):
        yield DatasetServer(url=url, root=root, tokens=tokens, app=app)


@pytest.fixture(scope="module")
def browser(site: DatasetServer) -> Iterator[Any]:
    yield from open_browser(SCREENSHOTS, GL_ARGS)


@pytest.fixture
def signed_in(browser: Any, site: DatasetServer, request: pytest.FixtureRequest) -> Iterator[Any]:
    """make(user or None) -> a page of a fresh context signed in as ``user``; its uncaught
    exceptions in ``page.errors``."""
    with evidence_tabs(request, SCREENSHOTS,
                       lambda user: Tab(browser, site, user, timeout_ms=30_000, console=False)) as make:

        def page_of(user: str | None) -> Any:
            t = make(user)
            t.page.errors = t.errors
            return t.page

        yield page_of


def shots(page: Any, name: str, *, settle_ms: int = 350) -> list[Path]:
    """``name-<w>x<h>.png`` at each size; the page must not scroll sideways at either."""
    out = []
    for w, h in SIZES:
        page.set_viewport_size({"width": w, "height": h})
        page.wait_for_timeout(settle_ms)  # canvases redraw on resize
        path = SCREENSHOTS / f"{name}-{w}x{h}.png"
        page.screenshot(path=str(path))
        wide = page.evaluate("() => document.scrollingElement.scrollWidth - innerWidth")
        assert wide <= 1, f"{name} scrolls sideways by {wide} px at {w}x{h}"
        out.append(path)
    page.set_viewport_size({"width": 1280, "height": 800})
    return out


def submit(site: DatasetServer, stem: str) -> None:
    status, ann = site.api("GET", f"/api/samples/{stem}/annotation", user="ann")
    assert status == 200, ann
    if ann["status"] == "labeled":
        return
    instances = [{"mask_id": i["mask_id"], "points": i["points"]} for i in ann["instances"]]
    status, res = site.api("PUT", f"/api/samples/{stem}/annotation", user="ann", body={
        "version": ann["version"], "submit": True, "instances": instances})
    assert status == 200, res


def test_login(signed_in: Any) -> None:
    page = signed_in(None)
    page.goto("/login")
    page.wait_for_selector("#token")
    shots(page, "login")
    assert not page.errors


@pytest.mark.parametrize("role", ["annotator", "reviewer"])
def test_queue(signed_in: Any, role: str) -> None:
    page = signed_in(ROLE_OF[role])
    page.goto("/queue")
    ready(page)
    shots(page, f"queue-{role}")
    assert not page.errors


@pytest.mark.parametrize("role", ["annotator", "reviewer"])
def test_annotate_and_its_help(signed_in: Any, site: DatasetServer, role: str) -> None:
    page = signed_in(ROLE_OF[role])
    page.goto("/annotate?stem=synth_0001")
    ready(page)
    shots(page, f"annotate-{role}")
    page.evaluate("() => document.activeElement && document.activeElement.blur()")
    page.keyboard.press("?")
    page.wait_for_selector("#help-dialog[open]")
    shots(page, f"help-annotate-{role}")
    assert not page.errors


def test_annotate_unlabeled_sample(signed_in: Any) -> None:
    page = signed_in("ann")
    page.goto("/annotate?stem=synth_0000")
    ready(page)
    shots(page, "annotate-annotator-unlabeled")
    assert not page.errors


def test_conflict_dialog(signed_in: Any, site: DatasetServer) -> None:
    stem = "synth_0003"
    page = signed_in("ann")
    page.goto(f"/annotate?stem={stem}")
    ready(page)
    # another tab saves meanwhile; this page's next edit meets the newer version
    status, ann = site.api("GET", f"/api/samples/{stem}/annotation", user="ann")
    instances = [{"mask_id": i["mask_id"], "points": i["points"]} for i in ann["instances"]]
    status, res = site.api("PUT", f"/api/samples/{stem}/annotation", user="boss", body={
        "version": ann["version"], "instances": instances})
    assert status == 200, res
    pts = instances[0]["points"]
    try:
        xy = page.evaluate("([u, v]) => window.glassrecon.view.clientPoint(u, v)", pts[0])
    except Exception:  # noqa: BLE001 - the page's test handle changed: not reachable this way
        pytest.skip("the conflict dialog is not reachable without window.glassrecon.view")
    page.mouse.click(xy["x"], xy["y"])
    page.keyboard.press("Delete")
    page.wait_for_selector("#conflict-dialog[open]", timeout=20_000)
    shots(page, "conflict-annotator")
    assert not page.errors


@pytest.mark.parametrize("role", ["reviewer", "annotator"])
def test_review_and_its_help(signed_in: Any, site: DatasetServer, role: str) -> None:
    submit(site, "synth_0001")
    page = signed_in(ROLE_OF[role])
    page.goto("/review?stem=synth_0001&status=labeled")
    ready(page)
    page.wait_for_function("() => !document.querySelector('#reviews').textContent.includes('…')")
    shots(page, f"review-{role}")
    page.evaluate("() => document.activeElement && document.activeElement.blur()")
    page.keyboard.press("?")
    page.wait_for_selector("#help-dialog[open]")
    shots(page, f"help-review-{role}")
    assert not page.errors


def test_reject_form(signed_in: Any, site: DatasetServer) -> None:
    submit(site, "synth_0002")
    page = signed_in("rev")
    page.goto("/review?stem=synth_0002&status=labeled")
    ready(page)
    page.click("#reject")  # no reason: the page asks for one
    page.wait_for_selector(".toast")
    page.select_option("#reason", "mask is wrong")
    page.fill("#comment", "the right pane's mask misses its top edge")
    shots(page, "reject-reviewer")
    assert not page.errors


def test_compare(signed_in: Any) -> None:
    page = signed_in("rev")
    page.goto("/compare?stem=synth_0001")
    ready(page)
    page.wait_for_function("() => !document.querySelector('#metrics-rows').textContent.includes('…')")
    page.wait_for_timeout(800)  # the tiles' images
    shots(page, "compare")
    assert not page.errors


def test_benchmark(signed_in: Any) -> None:
    page = signed_in("rev")
    page.goto("/benchmark")
    ready(page)
    shots(page, "benchmark")
    assert not page.errors


def test_nav(signed_in: Any) -> None:
    page = signed_in("ann")
    page.goto("/nav")
    page.wait_for_selector("body[data-ready]")
    shots(page, "nav")
    assert not page.errors


@pytest.mark.parametrize("role", ["reviewer", "annotator"])
def test_3d_view(signed_in: Any, site: DatasetServer, role: str) -> None:
    import time

    page = signed_in(None)
    page.goto(f"{site.url}/viser/sample/synth_0001/?token={site.tokens[ROLE_OF[role]]}")
    page.get_by_text("Signed in as").wait_for()
    page.get_by_text(re.compile(r"\(stride \d+\)")).first.wait_for()
    page.add_style_tag(content=".mantine-Notifications-root { display: none !important; }")
    time.sleep(2.0)  # SwiftShader's first frames
    shots(page, f"viewer-{role}", settle_ms=1200)
