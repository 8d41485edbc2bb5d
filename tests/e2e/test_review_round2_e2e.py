"""Issue 26 items 6, 8 and 9 (review, layout, small things) in headless Chromium.

Own server (module scope) on a 5-sample 640x480 synthetic dataset; each test sets the
workflow states it needs through the API or the database. The geometry checks run at
1280x800, the smallest screen the pages are made for.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import pytest

from tests.e2e.conftest import (
    SCREENSHOTS,
    DatasetServer,
    Tab,
    app_on,
    evidence_tabs,
    frame_clicks,
    open_browser,
    require_browser,
    served,
)
from tests.e2e.helpers import ready

pytestmark = pytest.mark.e2e

SHOTS = SCREENSHOTS / "issue26"
VIEWPORT = {"width": 1280, "height": 800}
STEMS = tuple(f"synth_000{i}" for i in range(5))


@dataclass
class Server(DatasetServer):
    #: the generator's frame clicks of every sample: {stem: [{"mask_id", "points"}]}
    frames: dict[str, list[dict[str, Any]]]

    def submit(self, stem: str) -> int:
        """Save ``stem`` with the generator's clicks and submit it (labeled); its version."""
        status, ann = self.api("GET", f"/api/samples/{stem}/annotation", user="ann")
        assert status == 200, ann
        if ann["status"] in ("accepted", "labeled"):
            self.set_status("in_progress", stem)
        status, res = self.api("PUT", f"/api/samples/{stem}/annotation", user="ann", body={
            "version": ann["version"], "submit": True, "instances": self.frames[stem]})
        assert status == 200 and res["status"] == "labeled", res
        return int(res["version"])

    def reject(self, stem: str, reason: str, comment: str | None = None) -> None:
        version = self.submit(stem)
        status, res = self.api("POST", f"/api/samples/{stem}/review", user="rev", body={
            "decision": "reject", "reason": reason, "comment": comment, "version": version})
        assert status == 200, res


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    require_browser()
    from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

    root = tmp_path_factory.mktemp("review26") / "dataset"
    write_synthetic_dataset(root, count=len(STEMS), seed=0, config=SceneConfig(width=640, height=480))
    frames = {stem: frame_clicks(root, stem) for stem in STEMS}
    app = app_on(root, index_masks_at_startup=False)
    with served(app, {"ann": "annotator", "rev": "reviewer", "boss": "admin"}) as (url, tokens):
        yield Server(url, root, tokens, app, frames)


@pytest.fixture(scope="module")
def browser(server: Server) -> Iterator[Any]:
    yield from open_browser(SHOTS)


@pytest.fixture
def tab(browser: Any, server: Server, request: pytest.FixtureRequest) -> Iterator[Callable[[str], Tab]]:
    with evidence_tabs(request, SHOTS, lambda user: Tab(browser, server, user, viewport=VIEWPORT)) as make:
        yield make


def open_review(page: Any, stem: str, *, auto_next: bool | None = None) -> None:
    """Open the review page of ``stem``; with ``auto_next`` set the remembered setting first."""
    if auto_next is not None:
        page.goto("/queue")
        page.evaluate("(v) => localStorage.setItem('glassrecon.review.autoNext', String(v))", auto_next)
    page.goto(f"/review?stem={stem}&status=labeled")
    ready(page)


def rect(page: Any, selector: str) -> dict[str, float]:
    box = page.eval_on_selector(selector, "el => { const r = el.getBoundingClientRect(); "
                                "return {top: r.top, bottom: r.bottom, left: r.left, right: r.right}; }")
    assert box is not None, selector
    return dict(box)


# ------------------------------------------------------------------------------ 6


def test_6_the_reason_toast_goes_once_the_reject_succeeded(tab: Any, server: Server) -> None:
    stem = "synth_0000"
    server.submit(stem)
    t = tab("rev")
    page = t.page
    open_review(page, stem, auto_next=False)
    page.click("#reject")  # no reason yet: the page asks for one
    hint = page.locator(".toast", has_text="Choose a reason to reject.")
    hint.wait_for()
    page.select_option("#reason", "mask is wrong")
    page.click("#reject")
    page.wait_for_selector("#sample-status .status-rejected")
    page.wait_for_function("() => /rejected/.test(document.querySelector('#reviews').textContent)")
    assert hint.count() == 0, "the 'choose a reason' hint outlived the rejection it asked for"
    assert not t.errors, t.errors


def test_6_a_rejection_is_history_after_the_resubmit_and_its_advice_follows_the_reason(
        tab: Any, server: Server) -> None:
    stem = "synth_0001"
    server.reject(stem, "mask is wrong", "the left pane's mask misses its top")
    t = tab("ann")
    page = t.open(f"/annotate?stem={stem}")
    note = page.locator("#review-note")
    note.wait_for()
    assert note.get_attribute("data-decision") == "reject"
    text = note.inner_text()
    assert "mask" in text.split("Reason")[-1].lower().replace("mask is wrong", ""), text
    assert "Fix the points" not in text, text  # the advice follows the reason
    page.screenshot(path=str(SHOTS / "6-rejected-mask-advice.png"))

    server.submit(stem)  # the rework is submitted: the rejection is history now
    page.reload()
    ready(page)
    page.wait_for_selector("#sample-status .status-labeled")
    assert note.is_visible()
    assert note.get_attribute("data-decision") != "reject"  # no red box beside "Labeled"
    assert page.locator("#review-note .status-rejected").count() == 0
    assert "Rejected earlier" in note.inner_text()
    assert "misses its top" in note.inner_text()  # the comment stays readable
    page.screenshot(path=str(SHOTS / "6-rejected-earlier.png"))
    assert not t.errors, t.errors


def test_6_after_a_decision_the_reviewer_goes_on_to_the_next_sample(tab: Any, server: Server) -> None:
    first, second = "synth_0002", "synth_0003"
    server.set_status("accepted", *STEMS)  # nothing else waits for review
    for stem in (first, second):
        server.submit(stem)
    t = tab("rev")
    page = t.page
    page.goto("/queue")
    page.evaluate("() => localStorage.removeItem('glassrecon.review.autoNext')")
    page.goto(f"/review?stem={first}&status=labeled")
    ready(page)
    assert page.is_checked("#auto-next")  # on by default
    page.click("#accept")
    page.wait_for_selector("#sample-status .status-accepted")
    page.wait_for_url(re.compile(rf"/review\?stem={second}&status=labeled"), timeout=10_000)
    ready(page)
    # the page says what became of the sample left behind
    page.locator(".toast", has_text=f"{first} accepted").wait_for()
    # the setting is remembered: off, the page stays after the decision
    page.uncheck("#auto-next")
    page.reload()
    ready(page)
    assert not page.is_checked("#auto-next")
    page.select_option("#reason", "wrong instance")
    page.click("#reject")
    page.wait_for_selector("#sample-status .status-rejected")
    page.wait_for_timeout(3500)
    assert f"stem={second}" in page.url
    assert not t.errors, t.errors


# ------------------------------------------------------------------------------ 8


def test_8_the_review_sidebar_fits_1280x800(tab: Any, server: Server) -> None:
    stem = "synth_0004"
    server.set_status("accepted", *STEMS)
    server.reject(stem, "plane does not fit", "a long comment " * 8)
    server.submit(stem)  # labeled again, with an earlier review
    t = tab("rev")
    page = t.page
    open_review(page, stem, auto_next=False)
    page.wait_for_function("() => !/none/.test(document.querySelector('#reviews').textContent)")
    page.screenshot(path=str(SHOTS / "8-review-1280x800.png"))
    h = VIEWPORT["height"]
    # the page itself does not scroll
    assert page.evaluate("() => document.scrollingElement.scrollHeight") <= h
    nxt = rect(page, "#next-review")
    assert nxt["bottom"] <= h - 4, nxt  # fully visible, not on the bottom edge
    side = rect(page, "aside.sidebar")
    assert nxt["bottom"] <= side["bottom"] + 0.5, (nxt, side)
    center = page.evaluate("""() => {
        const r = document.querySelector('#next-review').getBoundingClientRect();
        const el = document.elementFromPoint((r.left + r.right) / 2, (r.top + r.bottom) / 2);
        return el && el.closest('#next-review') !== null; }""")
    assert center, "something covers 'Next in queue'"
    # "Earlier reviews" in view, or the sidebar scrolls on its own to it
    hist = rect(page, "#history-title")
    if hist["bottom"] > h:
        assert page.evaluate("() => { const s = document.querySelector('.review-side'); "
                             "return getComputedStyle(s).overflowY; }") in ("auto", "scroll")
        page.eval_on_selector("#history-title", "el => el.scrollIntoView()")
        assert page.evaluate("() => window.scrollY") == 0
        assert rect(page, "#history-title")["bottom"] <= h
    assert not t.errors, t.errors


@pytest.mark.parametrize("where", ["review", "annotate"])
def test_8_the_help_dialog_opens_at_its_title(tab: Any, server: Server, where: str) -> None:
    t = tab("boss")
    page = t.open(f"/{where}?stem=synth_0004")
    page.evaluate("() => document.activeElement && document.activeElement.blur()")
    page.keyboard.press("?")
    page.wait_for_selector("#help-dialog[open]")
    page.wait_for_timeout(200)
    assert page.eval_on_selector("#help-dialog", "el => el.scrollTop") == 0
    title = rect(page, "#help-title")
    dialog = rect(page, "#help-dialog")
    assert title["top"] >= max(dialog["top"], 0) - 0.5, (title, dialog)
    assert title["bottom"] <= VIEWPORT["height"], (title, dialog)
    page.screenshot(path=str(SHOTS / f"8-help-{where}-1280x800.png"))
    assert not t.errors, t.errors


def test_8_compare_shows_its_four_column_titles_uncut(tab: Any, server: Server) -> None:
    t = tab("rev")
    page = t.open("/compare?stem=synth_0004")
    page.wait_for_selector("#aligned-tiles .tile figcaption")
    page.wait_for_function("() => !document.querySelector('#metrics-rows').textContent.includes('…')")
    page.wait_for_timeout(500)
    titles = page.evaluate("""() => [...document.querySelectorAll('.tile figcaption')]
        .filter((el) => el.offsetParent !== null)
        .map((el) => { const r = el.getBoundingClientRect();
          const cut = [el, ...el.querySelectorAll('*')].some((c) => c.scrollWidth > c.clientWidth + 1);
          return {text: el.textContent.trim(), cut,
                  right: r.right, left: r.left}; })""")
    page.screenshot(path=str(SHOTS / "8-compare-1280x800.png"))
    assert len(titles) >= 4, titles
    for tt in titles:
        assert not tt["cut"] and tt["left"] >= 0 and tt["right"] <= VIEWPORT["width"], tt
    assert not t.errors, t.errors


# ------------------------------------------------------------------------------ 9


def test_9_the_compare_breadcrumb_follows_how_it_was_opened(tab: Any, server: Server) -> None:
    t = tab("rev")
    page = t.open("/queue")
    page.click("#appbar a[data-page='compare']")  # the top bar
    page.wait_for_url(re.compile(r"/compare"))
    ready(page)
    crumbs = page.inner_text(".topbar .crumbs")
    assert "Queue" not in crumbs and "Benchmark" not in crumbs, crumbs
    assert crumbs.strip().startswith("Compare"), crumbs
    # from the benchmark (a dot of its plot): Benchmark > Compare
    page.goto("/compare?stem=synth_0004&from=benchmark")
    ready(page)
    crumbs = page.inner_text(".topbar .crumbs")
    assert re.match(r"^Benchmark\s*›\s*Compare", crumbs.strip()), crumbs
    assert page.get_attribute("#benchmark-link", "href").startswith("/benchmark")
    assert not t.errors, t.errors


def test_9_the_benchmark_filter_says_what_each_choice_would_take(tab: Any, server: Server) -> None:
    server.set_status("labeled", *STEMS)
    server.set_status("accepted", "synth_0004")
    t = tab("rev")
    page = t.open("/benchmark")
    page.wait_for_selector("#statuses label")
    labels = page.eval_on_selector_all("#statuses label", "els => els.map((e) => e.textContent.trim())")
    assert "accepted (1)" in labels and "labeled (4)" in labels, labels
    summary = page.inner_text("#filter-counts")
    assert re.search(r"accepted \(1\) · labeled \(4\)", summary) and "all (5)" in summary, summary
    # the default takes few: the others are offered, one click ticks them
    offer = page.locator("#filter-counts button", has_text="labeled")
    offer.wait_for()
    page.screenshot(path=str(SHOTS / "9-benchmark-filter-1280x800.png"))
    offer.click()
    assert page.is_checked("#statuses input[value='labeled']")
    assert page.is_checked("#statuses input[value='accepted']")
    assert not t.errors, t.errors
