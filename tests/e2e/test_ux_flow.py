"""Issue 18 in headless Chromium: a day's work of an annotator and a reviewer without friction.

One test per point of the issue (test_1_... to test_10_...; 8 and the demo's parts of 9
and 10 are in test_demo_e2e.py). Own server and browser (module scope) on a 5-sample
640x480 synthetic dataset in which synth_0000, synth_0002 and synth_0003 start unlabeled.
Every test sets up the states it needs. Each test saves screenshots at 1280x720 and
1920x1080 to ``artifacts/screenshots/issue18/`` (git-ignored).
"""

from __future__ import annotations

import re
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import quote

import numpy as np
import pytest

from tests.e2e import conftest
from tests.e2e.conftest import REPO, SCREENSHOTS, DatasetServer, Tab
from tests.e2e.helpers import click_pixel, drag_pixels, ready, select, shots_at, wait_saved

pytestmark = pytest.mark.e2e

SHOTS = SCREENSHOTS / "issue18"
SIZES = ((1280, 720), (1920, 1080))
PRIOR = "synthetic-depth"
UNLABELED = ("synth_0000", "synth_0002", "synth_0003")


class Gate:
    """Stands in for the benchmark's per-sample evaluation: passes through, or (hold)
    waits until the test releases each sample."""

    def __init__(self, real: Callable[..., Any]) -> None:
        self.real = real
        self.hold = False
        self.started = threading.Semaphore(0)
        self.release = threading.Semaphore(0)

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if self.hold:
            self.started.release()
            assert self.release.acquire(timeout=60), "the test never released the sample"
        return self.real(*args, **kwargs)


@dataclass
class Server(DatasetServer):
    gate: Gate
    #: the generator's frame clicks of the unlabeled samples: {stem: [{"mask_id", "points"}]}
    frames: dict[str, list[dict[str, Any]]] = field(default_factory=dict)

    def labeled(self, stem: str) -> None:
        """Make ``stem`` labeled (submitted) through the API, with the generator's clicks
        when it has none."""
        status, ann = self.api("GET", f"/api/samples/{stem}/annotation", user="ann")
        assert status == 200, ann
        if ann["status"] == "labeled":
            return
        if ann["version"] > 0 and ann["status"] in ("accepted", "rejected"):
            self.set_status("labeled", stem)  # reviewed by an earlier test: open it again
            return
        instances = [{"mask_id": i["mask_id"], "points": i["points"]} for i in ann["instances"]] \
            or self.frames[stem]
        status, res = self.api("PUT", f"/api/samples/{stem}/annotation", user="ann", body={
            "version": ann["version"], "submit": True, "instances": instances})
        assert status == 200 and res["status"] == "labeled", res


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    conftest.require_browser()
    from app.services import jobs as jobs_mod
    from app.services.jobs import BenchmarkJobs
    from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

    root = tmp_path_factory.mktemp("ux-e2e") / "dataset"
    write_synthetic_dataset(root, count=5, seed=0, config=SceneConfig(width=640, height=480))
    frames = {}
    for stem in UNLABELED:
        frames[stem] = conftest.frame_clicks(root, stem)
        conftest.unlabel(root, stem)
    app = conftest.app_on(root, index_masks_at_startup=False)
    services = app.state.services
    from glassrecon_core.evaluation import pipeline

    gate = Gate(pipeline.evaluate_sample_safe)
    mp = pytest.MonkeyPatch()
    mp.setattr(pipeline, "evaluate_sample_safe", gate)  # the jobs' per-sample task
    db = services.db
    statuses = getattr(jobs_mod, "sample_statuses", None)  # None on code before issue 18: the
    extra = {"statuses_of": lambda: statuses(db)} if statuses else {}  # tests fail, not error
    services.jobs = BenchmarkJobs(root, services.settings.cache_dir, executor="thread",
                                  heartbeat_s=0.1, **extra)
    with conftest.served(app, {"ann": "annotator", "rev": "reviewer", "boss": "admin"}) as (url, tokens):
        try:
            yield Server(url, root, tokens, app, gate, frames)
        finally:
            gate.hold = False
            for _ in range(20):
                gate.release.release()
            services.jobs.shutdown()
            mp.undo()


@pytest.fixture(scope="module")
def browser(server: Server) -> Iterator[Any]:
    yield from conftest.open_browser(SHOTS)


@pytest.fixture
def tab(browser: Any, server: Server,
        request: pytest.FixtureRequest) -> Iterator[Callable[[str | None], Tab]]:
    with conftest.evidence_tabs(request, SHOTS, lambda user: Tab(browser, server, user)) as make:
        yield make


def shots(page: Any, name: str, *, full_page: bool = False) -> None:
    """Screenshots of the page at 1280x720 and 1920x1080 (then back to the test viewport)."""
    shots_at(page, SHOTS, name, SIZES, full_page=full_page)


def points_of(page: Any) -> dict[int, list[list[int]]]:
    return {i["mask_id"]: i["points"] for i in page.evaluate("() => window.glassrecon.state.model.toJSON()")}


def frame_pixel(mask: Any, depth: Any, mask_id: int, avoid: list[list[int]]) -> tuple[int, int]:
    """A pixel on the frame of ``mask_id`` (4-8 px outside its glass, valid depth around
    it, no other glass near) at least 25 px from every point in ``avoid``."""
    import cv2

    d = cv2.distanceTransform((mask != mask_id).astype(np.uint8), cv2.DIST_L2, 5)
    vv, uu = np.nonzero((d >= 4) & (d <= 8))
    for u, v in zip(uu.tolist(), vv.tolist(), strict=True):
        if _on_frame(mask, depth, u, v) and all(np.hypot(u - a, v - b) > 25 for a, b in avoid):
            return u, v
    raise AssertionError(f"no frame pixel around instance {mask_id}")


def frame_line(mask: Any, depth: Any, mask_id: int) -> tuple[tuple[int, int], ...]:
    """Three frame pixels of ``mask_id`` on one straight line (the third half way between
    the first two, which are at least 60 px apart)."""
    import cv2

    d = cv2.distanceTransform((mask != mask_id).astype(np.uint8), cv2.DIST_L2, 5)
    vv, uu = np.nonzero((d >= 3) & (d <= 9))
    ok = [(u, v) for u, v in zip(uu.tolist(), vv.tolist(), strict=True) if _on_frame(mask, depth, u, v)]
    on = set(ok)
    rng = np.random.default_rng(0)
    for _ in range(20000):
        (a, b) = (ok[i] for i in rng.choice(len(ok), 2, replace=False))
        if np.hypot(a[0] - b[0], a[1] - b[1]) < 60 or (a[0] + b[0]) % 2 or (a[1] + b[1]) % 2:
            continue
        m = ((a[0] + b[0]) // 2, (a[1] + b[1]) // 2)
        if m in on:
            return a, b, m
    raise AssertionError(f"no straight line of frame pixels around instance {mask_id}")


def total(page: Any) -> int:
    return sum(len(p) for p in points_of(page).values())


def sample_arrays(server: Server, stem: str) -> tuple[Any, Any, Any]:
    """(instance ids, sensor depth m, GT m or None) of ``stem`` as stored now."""
    from glassrecon_core.io.dataset import load_sample, read_gt, sample_paths

    s = load_sample(server.root, stem)
    p = sample_paths(server.root, stem).gt
    return s.mask, s.depth_m, (read_gt(p) if p.is_file() else None)


# ------------------------------------------------------------------------------ 1


def test_1_the_annotator_sees_why_a_sample_was_rejected(tab: Any, server: Server) -> None:
    stem = "synth_0001"
    server.set_status("labeled", stem)
    status, res = server.api("POST", f"/api/samples/{stem}/review", user="rev", body={
        "decision": "reject", "reason": "points not on the glass frame",
        "comment": "the left frame point of pane 1 is on the wall"})
    assert status == 200, res
    t = tab("ann")
    page = t.open(f"/annotate?stem={stem}")
    note = page.locator("#review-note")
    assert note.is_visible()
    text = note.inner_text()
    assert "Rejected" in text and "by rev" in text and f"version {res['version']}" in text
    assert "Reason: points not on the glass frame" in text
    assert "the left frame point of pane 1 is on the wall" in text
    when = page.get_attribute("#review-note .review-by", "title")
    assert when and re.search(r"\d", when)  # the full date and time
    # next to the work it concerns: at the top of the instance list
    assert page.evaluate("() => document.querySelector('.sidebar').firstElementChild.id") == "review-note"
    shots(page, "1-annotate-rejection-note")
    # a sample never reviewed shows no note
    page.goto("/annotate?stem=synth_0004")
    ready(page)
    assert page.locator("#review-note").is_hidden()
    assert not t.errors, t.errors


# ------------------------------------------------------------------------------ 2


def _on_frame(mask: Any, depth: Any, u: int, v: int) -> bool:
    win = depth[max(v - 2, 0):v + 3, max(u - 2, 0):u + 3]
    return bool(mask[v, u] == 0 and depth[v, u] > 0 and (win > 0).sum() >= 13
                and (mask[max(v - 2, 0):v + 3, max(u - 2, 0):u + 3] == 0).all())


def test_2_the_fit_speaks_the_annotators_language(tab: Any, server: Server) -> None:
    stem = "synth_0000"
    t = tab("ann")
    page = t.open(f"/annotate?stem={stem}&status=unlabeled")
    mask, depth, _ = sample_arrays(server, stem)
    pane = server.frames[stem][0]
    k, pts = pane["mask_id"], pane["points"]
    p0, p1, mid = frame_line(mask, depth, k)
    select(page, k)
    page.uncheck("#snap")  # the clicks land exactly where the test puts them
    card = f".instance[data-mask-id='{k}']"

    click_pixel(page, *p0)
    page.wait_for_selector(f"{card} .fit-hint")
    page.wait_for_timeout(700)  # the fit has answered: still no warning, no metrics
    assert "Add 2 more points" in page.inner_text(f"{card} .fit-hint")
    assert page.locator(f"{card} .warnings li").count() == 0
    assert page.locator(f"{card} .metrics").count() == 0
    click_pixel(page, *p1)
    page.wait_for_function("(sel) => /1 more point/.test(document.querySelector(sel)?.textContent || '')",
                           arg=f"{card} .fit-hint")
    page.wait_for_timeout(700)
    assert page.locator(f"{card} .warnings li").count() == 0
    shots(page, "2-annotate-two-points-hint")

    # a third point on the line of the first two: the warning says what to do, in words
    click_pixel(page, *mid)
    page.wait_for_selector(f"{card} .warnings li[data-code='collinear']")
    warn = page.inner_text(f"{card} .warnings li[data-code='collinear']")
    assert "add a point away from the line of the others" in warn
    assert "sigma" not in warn and "<" not in warn and "e-0" not in warn
    assert page.locator(f"{card} .warnings li").count() == 1  # nothing else cries wolf
    shots(page, "2-annotate-collinear")

    # away from the line: a plane; residuals coloured by the documented scale
    page.keyboard.press("Control+z")
    far = sorted(pts, key=lambda q: -abs((p1[0] - p0[0]) * (q[1] - p0[1]) - (p1[1] - p0[1]) * (q[0] - p0[0])))
    for p in far[:2]:  # the generator's clicks farthest from that line
        click_pixel(page, *p)
    page.wait_for_function(
        "(sel) => [...document.querySelectorAll(sel)].length === 4"
        " && [...document.querySelectorAll(sel)].every((td) => /mm/.test(td.textContent))",
        arg=f"{card} td.residual")
    page.wait_for_timeout(400)
    assert page.locator(f"{card} .warnings li").count() == 0
    res = page.evaluate("(k) => window.glassrecon.state.fits.get(k).residuals_mm", k)
    # issue 22: the colours are the verdict's: against what the sensor's noise explains at
    # each point's depth (residual_limits_mm: 3 sigma(z) + 3 mm)
    lims = page.evaluate("(k) => window.glassrecon.state.fits.get(k).residual_limits_mm", k)
    classes = page.eval_on_selector_all(f"{card} td.residual", "tds => tds.map((td) => td.className)")
    wants = []
    for r, lim, cls in zip(res, lims, classes, strict=True):
        want = "res-good" if abs(r) < lim / 2 else "res-check" if abs(r) < lim else "res-bad"
        wants.append(want)
        assert want in cls, (r, lim, cls)
    worst = max(range(len(res)), key=lambda i: abs(res[i]))
    marked = page.locator(f"{card} tr.worst").count()
    assert marked == (0 if wants[worst] == "res-good" else 1), (res, lims, marked)  # no alarm at 1.8 mm
    assert "fine" in page.inner_text(f"{card} .residual-legend")
    wait_saved(page)
    page.mouse.move(10, 10)
    shots(page, "2-annotate-fitted-pane")
    assert not t.errors, t.errors


# ------------------------------------------------------------------------------ 3

PAGES = {
    "queue": "/queue",
    "annotate": "/annotate?stem=synth_0004",
    "review": "/review?stem=synth_0004",
    "compare": f"/compare?stem=synth_0004&prior={PRIOR}&methods=global",
    "benchmark": f"/benchmark?prior={PRIOR}",
    "nav": "/nav",
}


def test_3_one_top_bar_on_every_page_shows_what_the_role_may_do(tab: Any, server: Server) -> None:
    server.labeled("synth_0004")
    server.set_status("labeled", "synth_0004")
    for user, role, pages in (("ann", "annotator", list(PAGES)),
                              ("rev", "reviewer", ["queue", "annotate", "review"]),
                              ("boss", "admin", ["queue"])):
        t = tab(user)
        page = t.page
        for name in pages:
            page.goto(PAGES[name])
            ready(page)
            bar = page.locator("#appbar")
            assert bar.count() == 1 and page.locator("#user-box").count() == 1, (user, name)
            links = bar.locator(".app-links a").all_inner_texts()
            want = ["Queue", "Review", "Compare", "Benchmark", "Navigation"]
            if role == "annotator":
                want.remove("Review")
            assert links == want, (user, name)
            assert page.inner_text("#user-box .user-name") == user
            assert page.inner_text("#user-box .user-role") == role
            current = bar.locator(".app-links a[aria-current='page']")
            in_bar = name != "annotate" and (name != "review" or role != "annotator")
            if in_bar:
                assert current.get_attribute("data-page") == name, (user, name)
            if name == "annotate":
                assert page.locator("#review-link").is_visible() == (role != "annotator")
                assert page.locator("#submit").is_visible() == (role != "reviewer")
            if name == "queue":
                rows = page.locator("#rows a.button-link", has_text="Review")
                assert (rows.count() > 0) == (role != "annotator"), (user, rows.count())
            if user == "ann" and name == "annotate":
                shots(page, "3-topbar-annotator-annotate")
            if user == "rev" and name == "review":
                shots(page, "3-topbar-reviewer-review")
        # the bar's Compare keeps the sample of the page
        if user == "ann":
            page.goto(PAGES["annotate"])
            ready(page)
            page.click("#appbar a[data-page='compare']")
            page.wait_for_url(re.compile(r"/compare\?stem=synth_0004"))
            ready(page)
        assert not t.errors, (user, t.errors)
    # sign out from the bar: back to the login page, and the pages ask to sign in again
    t = tab("ann")
    t.page.goto("/queue")
    ready(t.page)
    shots(t.page, "3-topbar-annotator-queue")
    t.page.click("#user-box .sign-out")
    t.page.wait_for_url(re.compile(r"/login$"))
    t.page.goto("/queue")
    t.page.wait_for_url(re.compile(r"/login\?next=%2Fqueue$"))


# ------------------------------------------------------------------------------ 4


def test_4_submit_opens_the_next_sample_and_reviewers_have_shortcuts(tab: Any, server: Server) -> None:
    first, second = "synth_0002", "synth_0003"
    server.set_status("unlabeled", first, second)
    t = tab("ann")
    page = t.open(f"/annotate?stem={first}&status=unlabeled")
    assert page.is_checked("#submit-next")
    for inst in server.frames[first]:
        select(page, inst["mask_id"])
        for p in inst["points"][:4]:
            click_pixel(page, *p)
    page.click("#submit")  # saves with submit, then the next sample of the list (unlabeled)
    page.wait_for_url(re.compile(rf"/annotate\?stem={second}&status=unlabeled"))
    ready(page)
    assert server.api("GET", f"/api/samples/{first}/annotation", user="ann")[1]["status"] == "labeled"
    # the setting to stay
    page.uncheck("#submit-next")
    for inst in server.frames[second]:
        select(page, inst["mask_id"])
        for p in inst["points"][:4]:
            click_pixel(page, *p)
    page.keyboard.press("Shift+Enter")
    page.wait_for_selector("#sample-status .status-labeled")
    page.wait_for_timeout(800)
    assert f"stem={second}" in page.url
    page.reload()
    ready(page)
    assert not page.is_checked("#submit-next")  # remembered
    page.check("#submit-next")
    assert not t.errors, t.errors

    # the reviewer: ? lists the keys; N / P move through the review list; R goes to the
    # reason (none is pre-selected); A accepts
    r = tab("rev")
    pg = r.open(f"/review?stem={first}&status=labeled")
    assert pg.input_value("#reason") == ""
    pg.keyboard.press("?")
    pg.wait_for_selector("#help-dialog[open]")
    keys = pg.eval_on_selector_all("#help-dialog th", "ths => ths.map((th) => th.textContent)")
    assert {"A", "R", "N, P", "?"} <= set(keys), keys
    shots(pg, "4-review-shortcuts")
    pg.keyboard.press("Escape")
    assert pg.locator("#help-dialog[open]").count() == 0
    pg.keyboard.press("n")
    pg.wait_for_url(re.compile(rf"/review\?stem={second}&status=labeled"))
    ready(pg)
    pg.keyboard.press("p")
    pg.wait_for_url(re.compile(rf"/review\?stem={first}&status=labeled"))
    ready(pg)
    pg.keyboard.press("r")
    assert pg.evaluate("() => document.activeElement.id") == "reason"
    pg.keyboard.press("Escape")
    assert pg.evaluate("() => document.activeElement.id") != "reason"
    pg.keyboard.press("a")
    pg.wait_for_selector("#sample-status .status-accepted")
    pg.wait_for_function("() => /^Accepted by you at \\d/"
                         ".test(document.querySelector('#decision-note').textContent)")
    shots(pg, "4-review-accepted-by-you")
    assert not r.errors, r.errors


# ------------------------------------------------------------------------------ 5


def test_5_the_review_depth_scale_follows_the_sample(tab: Any, server: Server) -> None:
    from glassrecon_core.evaluation import colormap

    stem = "synth_0004"
    server.labeled(stem)
    _, depth, gt = sample_arrays(server, stem)
    lo, hi = colormap.value_range(depth)
    t = tab("rev")
    page = t.page
    asked: list[str] = []
    page.on("request", lambda q: asked.append(q.url) if "/depth/gt.png" in q.url else None)
    page.goto(f"/review?stem={stem}")
    ready(page)
    label = page.locator("#colorbar-unit")
    assert label.get_attribute("data-scale") == "sample"
    assert label.inner_text() == f"GT depth, m · this sample: {lo:.2f}–{hi:.2f} m"
    assert "percentile" in (label.get_attribute("title") or "")
    assert asked and "min=" not in asked[-1]
    shots(page, "5-review-scale-of-the-sample")
    page.check("#fixed-range")
    page.wait_for_function("() => document.querySelector('#colorbar-unit').dataset.scale === 'fixed'")
    assert label.inner_text() == "GT depth, m · fixed 0–10 m"
    assert "min=0&max=10" in asked[-1]
    shots(page, "5-review-fixed-scale")
    page.reload()
    ready(page)
    assert page.is_checked("#fixed-range") and label.get_attribute("data-scale") == "fixed"
    page.uncheck("#fixed-range")
    page.wait_for_function("() => document.querySelector('#colorbar-unit').dataset.scale === 'sample'")
    assert not t.errors, t.errors


# ------------------------------------------------------------------------------ 6


def test_6_the_benchmark_evaluates_accepted_samples_and_says_so(tab: Any, server: Server) -> None:
    for stem in ("synth_0001", "synth_0004"):
        server.labeled(stem)
    server.set_status("labeled")  # every sample: none accepted
    t = tab("rev")
    page = t.open(f"/benchmark?prior={PRIOR}")
    assert page.is_checked("#statuses input[value='accepted']")
    assert not page.is_checked("#statuses input[value='labeled']")
    note = page.locator("#filter-note")
    assert note.is_visible() and "No accepted sample has ground truth" in note.inner_text()
    shots(page, "6-benchmark-none-accepted")
    page.click("#run")  # the server refuses too, saying what there is
    page.wait_for_function("() => /labeled/.test(document.querySelector('#filter-note').textContent)")
    assert page.locator("body[data-job-status='running']").count() == 0
    server.set_status("accepted", "synth_0001", "synth_0004")
    page.reload()
    ready(page)
    assert note.is_hidden()
    assert "accepted (2)" in page.inner_text("#statuses")
    page.click("#run")
    page.wait_for_selector("body[data-job-status='done']", timeout=120_000)
    page.wait_for_function("() => document.querySelector('#table-filter').textContent.length > 0")
    caption = page.inner_text("#table-filter")
    assert caption.startswith("accepted: 2 samples"), caption
    assert "left out:" in caption and "labeled" in caption
    res = server.api("GET", f"/api/benchmark/{PRIOR}/result.json", user="rev")[1]
    assert sorted(s["stem"] for s in res["samples"]) == ["synth_0001", "synth_0004"]
    shots(page, "6-benchmark-accepted-only", full_page=True)
    assert not t.errors, t.errors


# ------------------------------------------------------------------------------ 7


def test_7_compare_has_one_sensor_absrel_and_values_under_the_cursor(tab: Any, server: Server) -> None:
    stem = "synth_0004"
    server.labeled(stem)
    mask, depth, gt = sample_arrays(server, stem)
    t = tab("rev")
    page = t.open(f"/compare?stem={stem}&prior={PRIOR}&methods=global,local,robust")
    badge = page.inner_text("#sample-split")
    (badge_value,) = re.findall(r"sensor AbsRel (\d\.\d{3})", badge)
    row = page.inner_text("#metrics-rows tr.sensor td:nth-child(4)")
    tile = page.inner_text("#input-tiles figure[data-kind='raw'] figcaption .num")
    # issue 22: the sensor's number carries its coverage ("0.011 on 82 % of the image")
    assert row.startswith(badge_value) and "% of the image" in row, (badge, row, tile)
    assert f"sensor AbsRel {badge_value}" in tile and " px" in badge, (badge, row, tile)
    for sel in ("#sample-split", "#metrics-rows tr.sensor td:nth-child(4)",
                "#input-tiles figure[data-kind='raw'] figcaption .num"):
        assert "both the sensor and the ground truth" in (page.get_attribute(sel, "title") or ""), sel
    from glassrecon_core.evaluation.metrics import sensor_absrel

    assert badge_value == f"{sensor_absrel(depth, gt):.3f}"
    # three maps in three columns, four inputs in four
    cols = page.evaluate("() => Object.fromEntries(['input-tiles', 'aligned-tiles', 'error-tiles']"
                         ".map((id) => [id, getComputedStyle(document.getElementById(id))"
                         ".gridTemplateColumns.split(' ').length]))")
    assert cols == {"input-tiles": 4, "aligned-tiles": 3, "error-tiles": 3}

    # the value under the cursor, on every map, the same pixel on all of them (a pixel in the
    # middle of glass with GT and a reading: a CSS pixel covers about two image pixels here)
    import cv2

    good = ((mask > 0) & (gt > 0) & (depth > 0)).astype(np.uint8)
    vv, uu = np.nonzero(cv2.erode(good, np.ones((9, 9), np.uint8)))
    u0, v0 = int(uu[len(uu) // 2]), int(vv[len(vv) // 2])

    def hover(selector: str, u: int, v: int) -> tuple[int, int]:
        """Move the mouse onto pixel (u, v) of a map; the pixel the page shows."""
        page.locator(selector).scroll_into_view_if_needed()
        box = page.locator(selector).bounding_box()
        page.mouse.move(box["x"] + (u + 0.5) / 640 * box["width"], box["y"] + (v + 0.5) / 480 * box["height"])
        page.wait_for_selector("main[data-probe]", state="attached")
        got = tuple(int(x) for x in page.get_attribute("main", "data-probe").split(","))
        assert abs(got[0] - u) <= 3 and abs(got[1] - v) <= 3, (got, u, v)
        return got  # type: ignore[return-value]

    u, v = hover("#input-tiles figure[data-kind='rgb'] .img-wrap", u0, v0)
    texts = page.eval_on_selector_all("figure.tile", "figs => figs.map((f) => [f.dataset.kind,"
                                      " f.dataset.method"
                                      " || '', f.querySelector('.probe-value').textContent])")
    assert len(texts) == 4 + 3 + 3
    by = {(k, m): x for k, m, x in texts}
    assert by[("rgb", "")] == f"u {u}, v {v} · glass {int(mask[v, u])}"
    assert by[("raw", "")] == f"{depth[v, u]:.3f} m"
    assert by[("gt", "")] == f"{gt[v, u]:.3f} m"
    assert "relative depth" in by[("prior", "")]
    status, d = server.api("POST", f"/api/samples/{stem}/values", user="rev", body={
        "prior": PRIOR, "methods": ["global", "local", "robust"], "u": u, "v": v})
    assert status == 200, d
    for m in ("global", "local", "robust"):
        got = d["methods"][m]
        assert by[("aligned", m)] == f"{got['depth_m']:.3f} m"
        assert by[("error", m)].startswith(f"{100 * got['error']:.1f} %") and "vs GT" in by[("error", m)]
    marks = page.eval_on_selector_all(".probe-mark",
                                      "ms => ms.map((m) => [m.style.left, m.style.top, m.hidden])")
    assert len(marks) == 10 and len({(a, b) for a, b, _ in marks}) == 1 and not any(h for *_, h in marks)
    shots(page, "7-compare-values-under-the-cursor", full_page=True)
    # hovering another map moves every mark with it
    u2, v2 = hover("#error-tiles figure[data-method='robust'] .img-wrap", u0 + 40, v0)
    assert u2 != u
    assert page.inner_text("#input-tiles figure[data-kind='rgb'] .probe-value").startswith(f"u {u2}, v {v2}")
    assert not t.errors, t.errors


# ------------------------------------------------------------------------------ 8 (page part)


def test_8_the_nav_hint_uses_the_readmes_commands(tab: Any, server: Server) -> None:
    t = tab("ann")
    page = t.page
    page.goto("/nav")
    page.wait_for_selector("#empty:not([hidden])")
    hint = [ln.strip() for ln in page.inner_text("#nav-commands").splitlines() if ln.strip()]
    readme = (REPO / "README.md").read_text()
    block = readme[readme.index("## Navigation: glass doors in the map"):]
    block = block[block.index("```bash") + 7:]
    block = block[:block.index("```")]
    want = [re.sub(r"\s+#.*$", "", ln).replace("/tmp/lobby", "SEQUENCE").strip()
            for ln in block.splitlines() if ln.strip().startswith("glassrecon ")]
    want = [re.sub(r"\s+", " ", w) for w in want]
    assert [re.sub(r"\s+", " ", h) for h in hint[:len(want)]] == want
    assert hint[len(want):] == ["glassrecon serve SEQUENCE"]
    shots(page, "8-nav-without-maps")
    assert not t.errors, t.errors


# ------------------------------------------------------------------------------ 9 (page part)


def test_9_a_page_without_a_session_goes_to_the_login_and_back(tab: Any, server: Server) -> None:
    server.labeled("synth_0004")
    target = "/review?stem=synth_0004&status=labeled"
    t = tab(None)
    page = t.page
    r = t.context.request.get(target, headers={"Accept": "text/html"}, max_redirects=0)
    assert r.status == 303 and r.headers["location"] == "/login?next=" + quote(target, safe="/")
    page.goto(target)
    page.wait_for_url(re.compile(r"/login\?next="))
    assert page.url.endswith("/login?next=" + quote(target, safe="/"))
    page.wait_for_selector("#token")  # the real login page, not a bare one
    shots(page, "9-login-with-next")
    page.fill("#token", server.tokens["rev"])
    page.click("#sign-in")
    page.wait_for_url(re.compile(re.escape(target) + "$"))
    ready(page)
    assert not t.errors, t.errors


# ------------------------------------------------------------------------------ 10


def test_10_conflict_with_your_own_other_tab_and_the_refused_click(tab: Any, server: Server) -> None:
    stem = "synth_0004"
    server.labeled(stem)
    t = tab("ann")
    one, two = t.page, t.new_page()  # one user, two tabs
    for pg in (one, two):
        pg.goto(f"/annotate?stem={stem}")
        ready(pg)
    k, pts = next(iter(points_of(one).items()))
    click_pixel(one, *pts[0])
    one.keyboard.press("ArrowDown")
    one.keyboard.press("Enter")
    wait_saved(one)
    two.bring_to_front()
    click_pixel(two, *pts[1])
    two.keyboard.press("Delete")
    two.wait_for_selector("#conflict-dialog[open]")
    assert two.inner_text("#conflict-title") == "This sample was saved elsewhere (another tab or user: ann)"
    assert two.inner_text("#conflict-text").startswith("You (ann), in another tab or window, saved")
    shots(two, "10-conflict-your-other-tab")
    two.click("#conflict-theirs")
    wait_saved(two)
    two.close()

    # a refused click (inside the glass) is no undo step, and its message takes no keys
    page = one
    page.reload()
    ready(page)
    mask, depth, _ = sample_arrays(server, stem)
    import cv2

    inside = cv2.distanceTransform((mask == k).astype(np.uint8), cv2.DIST_L2, 5)
    vv, uu = np.nonzero(inside > 12)
    glass = (int(uu[len(uu) // 2]), int(vv[len(vv) // 2]))
    n0 = total(page)
    select(page, k)
    frame = frame_pixel(mask, depth, k, [p for ps in points_of(page).values() for p in ps])
    click_pixel(page, *frame)  # a real point
    assert total(page) == n0 + 1
    click_pixel(page, *glass)  # refused
    page.wait_for_selector(".toast:has-text('inside glass instance')")
    assert total(page) == n0 + 1
    assert page.evaluate("() => document.activeElement.id") == "view"
    page.keyboard.press("Control+z")
    assert total(page) == n0 + 1, "the first Ctrl+Z after a refused click removed a real point"
    assert "nothing undone" in page.inner_text("#snap-info")
    shots(page, "10-refused-click-undo")
    page.keyboard.press("Control+z")
    assert total(page) == n0
    # one history for points and masks: a mask edit after a refused click is a real edit,
    # which the first Ctrl+Z undoes (the refused click is not a step of either)
    glass_px = f"() => window.glassrecon.masks.model.stats().find((s) => s.mask_id === {k}).pixel_count"
    px0 = page.evaluate(glass_px)
    click_pixel(page, *glass)  # refused
    page.keyboard.press("e")  # the eraser, through the middle of the pane
    drag_pixels(page, (glass[0] - 6, glass[1]), (glass[0] + 6, glass[1]), steps=6)
    page.keyboard.press("v")  # back to the points tool
    assert page.evaluate(glass_px) < px0
    page.keyboard.press("Control+z")
    assert page.evaluate(glass_px) == px0, "Ctrl+Z after a refused click did not undo the mask edit"
    assert "nothing undone" not in page.inner_text("#snap-info")
    assert total(page) == n0
    assert not t.errors, t.errors


def test_10_benchmark_cancel_and_counts_read_right(tab: Any, server: Server) -> None:
    for stem in ("synth_0001", "synth_0004"):
        server.labeled(stem)
    server.set_status("labeled")
    server.set_status("accepted", "synth_0001", "synth_0004")
    t = tab("rev")
    page = t.open(f"/benchmark?prior={PRIOR}")
    server.gate.hold = True
    try:
        page.click("#run")
        assert server.gate.started.acquire(timeout=30)  # one sample in flight
        page.wait_for_selector("body[data-job-status='running']")
        page.click("#cancel")
        page.wait_for_function("() => /^Cancelling/"
                               ".test(document.querySelector('#progress-text').textContent)")
        assert "Running" not in page.inner_text("#progress-text")
        assert page.locator("#cancel").is_hidden()
        page.wait_for_timeout(1500)  # the page keeps polling: still cancelling, not running
        assert page.inner_text("#progress-text").startswith("Cancelling")
        shots(page, "10-benchmark-cancelling")
        server.gate.release.release()
    finally:
        server.gate.hold = False
        for _ in range(4):
            server.gate.release.release()
    page.wait_for_selector("body[data-job-status='cancelled']", timeout=60_000)
    text = page.inner_text("#progress-text")
    assert text.startswith("Cancelled after 1 of 2 samples") and "Running" not in text, text
    shots(page, "10-benchmark-cancelled")
    # one accepted sample: "1 sample", never "1 samples"
    server.set_status("labeled", "synth_0001")
    page.reload()
    ready(page)
    page.click("#run")
    page.wait_for_selector("body[data-job-status='done']", timeout=120_000)
    page.wait_for_function("() => document.querySelector('#table-filter').textContent.length > 0")
    text = page.inner_text("#progress-text")
    assert text.startswith("Done: 1 sample ") and "1 samples" not in text, text
    assert page.inner_text("#table-filter").startswith("accepted: 1 sample ")
    assert "1 samples" not in page.inner_text("main")
    assert not t.errors, t.errors
