"""Issue 26 in headless Chromium, the annotator's side: items 1 (auto-advance to the next
sample that needs this person's work), 2 (a lost session keeps the edit), 7 (suggestion
labels and numbers explained, the status line) and the annotate parts of 9 (one date
format, plurals, Ctrl+Enter, hide and lock per instance, saves grouped by session).

Own server and browser (module scope) on a 7-sample 640x480 synthetic dataset; each test
uses its own samples (:data:`ROLE`). Screenshots at 1280x800 and 1920x1080 go to
``artifacts/screenshots/issue26/`` (git-ignored).
"""

from __future__ import annotations

import datetime as dt
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest

from tests.e2e import conftest
from tests.e2e.conftest import SCREENSHOTS, DatasetServer, Tab
from tests.e2e.helpers import click_pixel, drag_pixels, ready, select, shots_at, wait_saved

pytestmark = pytest.mark.e2e

SHOTS = SCREENSHOTS / "issue26"
SIZES = ((1280, 800), (1920, 1080))
#: what each sample is for; the unlabeled ones start without annotation or GT
ROLE = {
    "synth_0000": "unlabeled: submitted first (item 1)",
    "synth_0001": "labeled by the import: done, skipped (item 1)",
    "synth_0002": "unlabeled: opened from the queue (item 1)",
    "synth_0003": "in progress by ann2: not ann's work (item 1)",
    "synth_0004": "rejected back to ann (item 1)",
    "synth_0005": "the lost session, the conflict date, the history (items 2, 9)",
    "synth_0006": "unlabeled, suggestions and tools (items 7, 9)",
}
UNLABELED = ("synth_0000", "synth_0002", "synth_0006")
DATE_RE = r"[A-Z][a-z]{2} \d{1,2}, \d{4}, \d{1,2}:\d{2} [AP]M"


@dataclass
class Server(DatasetServer):
    frames: dict[str, list[dict[str, Any]]] = field(default_factory=dict)

    def annotation(self, stem: str) -> dict[str, Any]:
        status, ann = self.api("GET", f"/api/samples/{stem}/annotation", user="ann")
        assert status == 200, ann
        return ann

    def save(self, stem: str, *, user: str, submit: bool) -> dict[str, Any]:
        ann = self.annotation(stem)
        instances = [{"mask_id": i["mask_id"], "points": i["points"]} for i in ann["instances"]]
        status, res = self.api("PUT", f"/api/samples/{stem}/annotation", user=user, body={
            "version": ann["version"], "submit": submit, "instances": instances})
        assert status == 200, res
        return res


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    conftest.require_browser()
    from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

    root = tmp_path_factory.mktemp("issue26") / "dataset"
    write_synthetic_dataset(root, count=len(ROLE), seed=0, config=SceneConfig(width=640, height=480))
    frames = {}
    for stem in UNLABELED:
        frames[stem] = conftest.frame_clicks(root, stem)
        conftest.unlabel(root, stem)
    app = conftest.app_on(root, index_masks_at_startup=False)
    with conftest.served(app, {"ann": "annotator", "ann2": "annotator", "rev": "reviewer"}) as (url, tokens):
        yield Server(url, root, tokens, app, frames)


@pytest.fixture(scope="module")
def browser(server: Server) -> Iterator[Any]:
    yield from conftest.open_browser(SHOTS)


@pytest.fixture
def tab(browser: Any, server: Server, request: pytest.FixtureRequest) -> Iterator[Callable[[str], Tab]]:
    with conftest.evidence_tabs(request, SHOTS,
                                lambda user: Tab(browser, server, user, dialogs=True)) as make:
        yield make


def shots(page: Any, name: str) -> None:
    """Screenshots of the page at 1280x800 and 1920x1080 (then back to the test viewport)."""
    shots_at(page, SHOTS, name, SIZES)


def click_frames(page: Any, server: Server, stem: str) -> None:
    """Click the generator's first four frame points of every pane of ``stem``."""
    for inst in server.frames[stem]:
        select(page, inst["mask_id"])
        for p in inst["points"][:4]:
            click_pixel(page, *p)


# ------------------------------------------------------------------------------ 1


def test_1_submit_opens_the_next_sample_that_needs_my_work_whatever_the_way_in(
        tab: Callable[[str], Tab], server: Server) -> None:
    server.save("synth_0003", user="ann2", submit=False)         # ann2's, in progress
    done = server.save("synth_0004", user="ann", submit=True)     # ann's, then rejected
    status, res = server.api("POST", "/api/samples/synth_0004/review", user="rev", body={
        "decision": "reject", "reason": "points are off the frame", "comment": "redo",
        "version": done["version"]})
    assert status == 200, res
    assert server.annotation("synth_0001")["status"] == "labeled"

    t = tab("ann")
    page = t.page
    # a direct link, in the path form: the address bar names the sample in one form
    page.goto("/annotate/synth_0000")
    ready(page)
    assert page.url.endswith("/annotate?stem=synth_0000")
    assert page.is_checked("#submit-next")
    click_frames(page, server, "synth_0000")
    page.keyboard.press("Control+Enter")  # Label Studio's submit key
    # synth_0001 is labeled (done): the next that needs ann's work is synth_0002
    page.wait_for_url(re.compile(r"/annotate\?stem=synth_0002$"))
    ready(page)
    assert server.annotation("synth_0000")["status"] == "labeled"

    # from the queue's row (the "All" list): synth_0002 again, submitted with the button
    page.goto("/queue")
    page.click("a[href*='stem=synth_0002']:has-text('Annotate')")
    page.wait_for_url(re.compile(r"stem=synth_0002"))
    ready(page)
    click_frames(page, server, "synth_0002")
    page.click("#submit")
    # synth_0003 is ann2's work in progress: next is synth_0004, rejected back to ann
    page.wait_for_url(re.compile(r"/annotate\?stem=synth_0004"))
    ready(page)
    assert page.inner_text("#sample-stem") == "synth_0004"
    page.keyboard.press("Shift+Enter")
    # synth_0005 was imported as labeled; synth_0006 is unlabeled: it is next
    page.wait_for_url(re.compile(r"/annotate\?stem=synth_0006"))
    ready(page)
    # "That was the last" only when nothing is left (synth_0006 labeled behind its back)
    server.set_status("labeled", "synth_0006")
    page.goto("/annotate?stem=synth_0004")
    ready(page)
    page.keyboard.press("Control+Enter")
    page.wait_for_selector(".toast:has-text('That was the last sample that needs your work')")
    assert page.url.endswith("/annotate?stem=synth_0004")
    shots(page, "1-last-sample")
    server.set_status("unlabeled", "synth_0006")
    help_keys = page.eval_on_selector_all("#help-dialog th", "ths => ths.map((th) => th.textContent)")
    assert any("Ctrl+Enter" in k for k in help_keys), help_keys
    assert not t.errors, t.errors


# ------------------------------------------------------------------------------ 2


def test_2_a_lost_session_asks_to_sign_in_on_the_page_and_keeps_the_edit(
        tab: Callable[[str], Tab], server: Server) -> None:
    stem = "synth_0005"
    t = tab("ann")
    page = t.open(f"/annotate?stem={stem}")
    before = server.annotation(stem)
    k = before["instances"][0]["mask_id"]
    n0 = len(before["instances"][0]["points"])
    select(page, k)
    page.click(f".instance[data-mask-id='{k}'] table.residuals tbody tr >> nth=0")  # point 1
    page.focus("#view")
    t.context.clear_cookies()  # the session is gone (expired, removed)
    page.keyboard.press("Delete")
    page.wait_for_selector("#signin-dialog[open]")  # the fit and the autosave met a 401
    assert "/annotate?stem=" in page.url and not t.dialogs, (page.url, t.dialogs)
    shots(page, "2-signin-dialog")
    # not now: the page stays, the save state says why it failed
    page.click("#signin-later")
    page.wait_for_selector("#save-state[data-state='error']")
    text = page.inner_text("#save-state")
    assert text.startswith("Save failed: ") and "signed out" in text, text
    assert page.evaluate(f"() => window.glassrecon.state.model.count({k})") == n0 - 1

    page.keyboard.press("Enter")  # save now: asks again
    page.wait_for_selector("#signin-dialog[open]")
    page.fill("#signin-token", "grt_not-a-token")
    page.click("#signin-submit")
    page.wait_for_selector("#signin-error:not([hidden])")
    assert "not accepted" in page.inner_text("#signin-error")
    shots(page, "2-signin-wrong-token")
    # the sign-in link works as well as the bare token
    page.fill("#signin-token", f"{server.url}/login?token={server.tokens['ann']}")
    page.click("#signin-submit")
    wait_saved(page)  # the save that failed with 401 went through
    after = server.annotation(stem)
    assert after["version"] == before["version"] + 1
    assert len(after["instances"][0]["points"]) == n0 - 1
    assert after["updated_by"] == "ann"
    assert not t.dialogs and "/annotate?stem=" in page.url, (t.dialogs, page.url)
    assert page.locator("#signin-dialog[open]").count() == 0
    assert not t.errors, t.errors


# ------------------------------------------------------------------------------ 9


def test_9_the_conflict_dialog_writes_dates_as_every_page_does(
        tab: Callable[[str], Tab], server: Server) -> None:
    stem = "synth_0005"
    t = tab("ann")
    page = t.open(f"/annotate?stem={stem}")
    server.save(stem, user="ann2", submit=False)  # someone else saves meanwhile
    ann = page.evaluate("() => window.glassrecon.state.model.toJSON()")
    k, pts = ann[0]["mask_id"], ann[0]["points"]
    select(page, k)
    click_pixel(page, *pts[0])
    page.keyboard.press("Delete")
    page.wait_for_selector("#conflict-dialog[open]")
    text = page.inner_text("#conflict-text")
    assert re.search(rf"at {DATE_RE} ", text), text
    assert not re.search(r"\d+/\d+/\d{4}", text), text
    shots(page, "9-conflict-date")
    page.click("#conflict-theirs")
    wait_saved(page)
    assert not t.errors, t.errors


def test_9_format_module_writes_one_date_format(tab: Callable[[str], Tab], server: Server) -> None:
    t = tab("ann")
    page = t.page
    page.goto("/queue")
    page.wait_for_selector("#samples tr, table tr")
    out = page.evaluate("""async () => {
      const f = await import('/static/js/format.js');
      const api = await import('/static/js/api.js');
      const text = await import('/static/js/text.js');
      const iso = '2026-12-24T09:45:00';
      return [f.formatDateTime(iso), api.formatTime(iso), f.formatDateTime(null),
              f.formatDateTime('not a date'), text.shortTime(iso, new Date('2027-01-02T10:00:00')),
              text.shortTime(iso, new Date('2026-12-24T18:00:00'))];
    }""")
    assert out == ["Dec 24, 2026, 9:45 AM", "Dec 24, 2026, 9:45 AM", "—", "not a date",
                   "Dec 24, 2026, 9:45 AM", "9:45 AM"], out
    dates = page.eval_on_selector_all("td", "tds => tds.map((td) => td.textContent)")
    assert not [d for d in dates if re.search(r"\d+/\d+/\d{4}", d)], dates
    assert not t.errors, t.errors


# ------------------------------------------------------------------------------ 7

LABEL_GEOMETRY = """() => {
  const g = window.glassrecon, s = g.suggestions, view = g.view;
  const box = s.drawnLabel;
  const pts = [];
  for (const id of g.state.model.ids) {
    const sug = s.ghost(id);
    if (sug) for (const p of sug.points) pts.push({ ...view.toScreen(p[0], p[1]), r: 6, id });
    for (const p of g.state.model.get(id)) pts.push({ ...view.toScreen(p[0], p[1]), r: 5, id });
  }
  const covered = box ? pts.filter((c) => {
    const dx = Math.max(box.x - c.x, 0, c.x - (box.x + box.w));
    const dy = Math.max(box.y - c.y, 0, c.y - (box.y + box.h));
    return dx * dx + dy * dy < c.r * c.r;
  }) : [];
  return { box, covered, n: pts.length, selected: g.state.selectedId,
           ghosted: !!s.ghost(g.state.selectedId) };
}"""


def test_7_suggestion_labels_cover_no_point_and_the_numbers_are_explained(
        tab: Callable[[str], Tab], server: Server) -> None:
    stem = "synth_0006"
    t = tab("ann")
    page = t.open(f"/annotate?stem={stem}")
    page.wait_for_selector("body[data-suggestions='ready']")
    ids = page.evaluate("() => window.glassrecon.state.model.ids")
    checked = 0
    for zoom in ("0", "+", "+", "-", "-", "-"):
        page.keyboard.press(zoom)
        for k in ids:
            select(page, k)
            page.wait_for_timeout(80)  # one frame
            g = page.evaluate(LABEL_GEOMETRY)
            if not g["ghosted"]:
                continue
            assert g["box"] is not None, g
            assert not g["covered"], f"the label of instance {k} covers points at zoom {zoom!r}: {g}"
            checked += 1
    assert checked >= len(ids), checked
    page.keyboard.press("0")
    select(page, ids[0])
    shots(page, "7-suggestion-label-clear")

    # "confidence 0.00" beside a small RMS: one sentence (what it measures, what to do) and a tooltip
    advice = page.evaluate("""async () => {
      const m = await import('/static/js/suggestions.js');
      return [m.confidenceAdvice({ confidence: 0, fit: { rms_mm: 4.2 } }, 0.8),
              m.confidenceAdvice({ confidence: 0.93, fit: { rms_mm: 1.1 } }, 0.8)];
    }""")
    assert advice[0].startswith("Confidence 0.00 is below 0.8, although RMS 4.2 mm is small"), advice
    assert "Check the points" in advice[0] and "one plane" in advice[0], advice
    assert "press A" in advice[1], advice
    box = page.locator(f".instance[data-mask-id='{ids[0]}'] .suggestion .confidence-explained")
    text = box.inner_text()
    conf = page.evaluate("(k) => window.glassrecon.suggestions.byId.get(k).confidence", ids[0])
    assert f"Confidence {conf:.2f}" in text, text
    assert "0.8" in (box.get_attribute("title") or "")

    # the status line says what the last action did, and goes when new work starts
    page.keyboard.press("a")  # accept the suggestion: ordinary points
    page.wait_for_function("(k) => window.glassrecon.state.model.count(k) > 0", arg=ids[0])
    first = page.evaluate("(k) => window.glassrecon.state.model.get(k)[0]", ids[0])
    click_pixel(page, *first, button="right")  # deletes the point: the status line says so
    page.wait_for_function(
        "() => document.querySelector('#snap-info').textContent.startsWith('deleted point')")
    page.keyboard.press("d")  # the brush
    assert page.inner_text("#snap-info") == ""
    page.keyboard.press("v")
    page.keyboard.press("g")  # polygon: a long message, never cut at 1280 px
    page.evaluate("""() => { document.querySelector('#snap-info').textContent =
      'polygon closed: instance 12 (F: use its outline as frame points) and some more words to be long'; }""")
    fits = page.evaluate("""() => { const el = document.querySelector('#snap-info');
      return [el.scrollWidth <= el.clientWidth + 1,
              el.getBoundingClientRect().right <= window.innerWidth]; }""")
    assert fits == [True, True], fits
    shots(page, "7-status-line")
    page.evaluate("() => { document.querySelector('#snap-info').textContent = ''; }")
    # a brush stroke starts: the status line goes too
    page.keyboard.press("d")
    page.evaluate("() => { document.querySelector('#snap-info').textContent = 'snapped 2.0 px to (1, 2)'; }")
    mid = page.evaluate("() => window.glassrecon.view.clientPoint(40, 40)")
    page.mouse.move(mid["x"], mid["y"])
    page.mouse.down()
    assert page.inner_text("#snap-info") == ""
    page.mouse.up()
    page.keyboard.press("Control+z")
    page.keyboard.press("v")
    assert not t.errors, t.errors


def test_9_the_history_groups_autosaves_by_editing_session(
        tab: Callable[[str], Tab], server: Server) -> None:
    import sqlalchemy as sa

    from app.models import AuditEntry, Sample

    stem = "synth_0001"
    for _ in range(15):
        server.save(stem, user="ann", submit=False)
    t0 = dt.datetime(2026, 12, 24, 9, 0, tzinfo=dt.UTC)
    minutes = [0, 1, 2, 3, 4, 64, 65, 66, 67, 68, 69, 900, 901, 902, 903]
    with server.app.state.services.db.write() as s:
        sid = s.scalar(sa.select(Sample.id).where(Sample.stem == stem))
        rows = list(s.scalars(sa.select(AuditEntry).where(
            AuditEntry.sample_id == sid, AuditEntry.action == "annotation.save").order_by(AuditEntry.id)))
        for row, m in zip(rows, minutes, strict=True):
            row.at = t0 + dt.timedelta(minutes=m)
    t = tab("ann")
    page = t.open(f"/annotate?stem={stem}")
    page.wait_for_selector("#edit-history:not([hidden])")
    assert page.inner_text("#edit-history summary") == \
        "History: 3 editing sessions, 15 autosaves, not submitted yet"
    page.click("#edit-history summary")
    lines = page.eval_on_selector_all("#edit-history li", "lis => lis.map((li) => li.textContent)")
    assert len(lines) == 3, lines
    session = rf"ann · {DATE_RE} – \d{{1,2}}:\d{{2}} [AP]M · 4 saves \(v\d+ → v\d+\)"
    assert re.fullmatch(session, lines[0]), lines
    assert "5 saves" in lines[2], lines
    shots(page, "9-history-sessions")
    # one more save (a submit) shows at once
    page.uncheck("#submit-next")  # stay on this sample
    page.focus("#view")  # keys go to the page, not the checkbox
    page.keyboard.press("Shift+Enter")
    page.wait_for_function("() => document.querySelector('#edit-history summary').textContent"
                           ".endsWith('16 autosaves, submitted once')")
    assert not t.errors, t.errors


# ------------------------------------------------------------------------------ 9: hide and lock

PIXEL = """([x, y]) => { const c = document.querySelector('#view');
  const r = c.getBoundingClientRect(); const d = c.getContext('2d').getImageData(
    Math.round((x - r.left) * devicePixelRatio), Math.round((y - r.top) * devicePixelRatio), 1, 1).data;
  return [d[0], d[1], d[2]]; }"""


def test_9_hide_and_lock_per_instance(tab: Callable[[str], Tab], server: Server) -> None:
    import cv2
    import numpy as np

    from glassrecon_core.io.dataset import load_sample
    from tests.e2e.test_ux_flow import frame_pixel

    stem = "synth_0004"  # imported with its points
    t = tab("ann")
    page = t.open(f"/annotate?stem={stem}")
    page.uncheck("#submit-next")
    k = page.evaluate("() => window.glassrecon.state.model.ids[0]")
    n0 = page.evaluate(f"() => window.glassrecon.state.model.count({k})")
    assert n0 > 0
    glass_px = f"() => window.glassrecon.masks.model.stats().find((s) => s.mask_id === {k}).pixel_count"
    px0 = page.evaluate(glass_px)
    smp = load_sample(server.root, stem)
    mask = smp.mask
    inside = cv2.distanceTransform((mask == k).astype(np.uint8), cv2.DIST_L2, 5)
    vv, uu = np.nonzero(inside > 10)
    glass = (int(uu[len(uu) // 2]), int(vv[len(vv) // 2]))
    row = page.locator(f".instance[data-mask-id='{k}']")

    # lock: no tool or key changes instance k
    row.locator(".flag-lock").click()
    assert row.locator(".flag-lock").get_attribute("aria-pressed") == "true"
    shots(page, "9-instance-locked")
    select(page, k)
    first = page.evaluate(f"() => window.glassrecon.state.model.get({k})[0]")
    frame = frame_pixel(mask, smp.depth_m, k, page.evaluate(f"() => window.glassrecon.state.model.get({k})"))
    click_pixel(page, *frame)  # would add a point
    page.wait_for_selector(f".toast:has-text('Instance {k} is locked')")
    at = "([u, v, d]) => Object.values(window.glassrecon.view.clientPoint(u + d, v + d))"
    page.mouse.move(*page.evaluate(at, [*first, 0]))
    page.mouse.down()  # a locked point cannot be dragged either
    page.mouse.move(*page.evaluate(at, [*first, 30]))
    page.mouse.up()
    assert page.evaluate(f"() => window.glassrecon.state.model.get({k})[0]") == first
    page.keyboard.press("a")  # accept a suggestion: refused too (or nothing to accept)
    for tool in ("d", "e"):   # brush and eraser through the pane
        page.keyboard.press(tool)
        drag_pixels(page, (glass[0] - 8, glass[1]), (glass[0] + 8, glass[1]), steps=5)
    page.keyboard.press("v")
    page.keyboard.press("Shift+Delete")  # delete the instance: refused
    assert page.evaluate(f"() => window.glassrecon.state.model.count({k})") == n0
    assert page.evaluate(glass_px) == px0
    assert page.evaluate("() => window.glassrecon.state.model.ids").count(k) == 1
    # unlocked, the same click adds a point
    row.locator(".flag-lock").click()
    click_pixel(page, *frame)
    assert page.evaluate(f"() => window.glassrecon.state.model.count({k})") == n0 + 1
    page.keyboard.press("Control+z")
    assert page.evaluate(f"() => window.glassrecon.state.model.count({k})") == n0

    # hide: the pane's glass and points are not drawn; shown again, they are
    page.keyboard.press("Escape")
    pt = page.evaluate("([u, v]) => Object.values(window.glassrecon.view.clientPoint(u, v))", first)
    gl = page.evaluate("([u, v]) => Object.values(window.glassrecon.view.clientPoint(u, v))", list(glass))
    page.mouse.move(5, 5)
    page.wait_for_timeout(100)
    shown = (page.evaluate(PIXEL, pt), page.evaluate(PIXEL, gl))
    row.locator(".flag-hide").click()
    page.wait_for_timeout(150)
    hidden = (page.evaluate(PIXEL, pt), page.evaluate(PIXEL, gl))
    assert hidden[0] != shown[0] and hidden[1] != shown[1], (shown, hidden)
    shots(page, "9-instance-hidden")
    row.locator(".flag-hide").click()
    page.wait_for_timeout(150)
    assert (page.evaluate(PIXEL, pt), page.evaluate(PIXEL, gl)) == shown

    # proper plurals, not "point(s)": deleting the pane says how many points went with it
    select(page, k)
    page.keyboard.press("Shift+Delete")
    page.wait_for_function(
        "() => document.querySelector('#snap-info').textContent.startsWith('deleted instance')")
    assert page.inner_text("#snap-info") == f"deleted instance {k} and its {n0} points (Ctrl+Z undoes)"
    page.keyboard.press("Control+z")
    assert page.evaluate(f"() => window.glassrecon.state.model.count({k})") == n0
    assert not t.errors, t.errors
