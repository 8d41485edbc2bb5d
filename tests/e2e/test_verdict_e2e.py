"""The plane verdict in the browser (issue 22, headless Chromium at 1280x800): the fit card
says "plane fits" only for a plausible plane and names a point off it; submitting a pane that
is not ok asks first (Keep editing returns, Submit anyway submits); the review page shows
the verdict per pane; the compare page marks ``planes`` against clicked GT (‡, no star)
and gives the sensor's coverage. Screenshots in artifacts/screenshots/issue22/."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from glassrecon_core.groundtruth import fit_instance
from glassrecon_core.io import dataset
from tests.e2e.conftest import LiveServer, Session

pytestmark = pytest.mark.e2e

STEM = "verdict_e2e"
PRIOR = "synthetic-depth"


@pytest.fixture(scope="module")
def verdict_stem(live_server: LiveServer) -> str:
    """A copy of FRESH's files (and its prior) under a new name, without annotation."""
    return live_server.copy_fresh(STEM, priors=(PRIOR,))


def _shots(screenshot_dir: Path) -> Path:
    d = screenshot_dir / "issue22"
    d.mkdir(parents=True, exist_ok=True)
    return d


def _points(live_server: LiveServer) -> tuple[dict[int, list[list[int]]], int, list[int]]:
    """The generator's frame points per pane, and one pane plus a pixel that, added to its
    points, lies far off their plane (on another surface) while the hull stays on the pane."""
    good = {int(i["mask_id"]): [[int(u), int(v)] for u, v in i["points"]] for i in live_server.fresh_points}
    s = dataset.load_sample(live_server.dataset, STEM)
    mid = max(good, key=lambda k: len(good[k]))
    pts = np.asarray(good[mid])
    u0, v0 = pts.min(axis=0)
    u1, v1 = pts.max(axis=0)
    for v in range(int(v0), int(v1), 7):
        for u in range(int(u0), int(u1), 7):
            if s.mask[v, u] or not 0.1 < s.depth_m[v, u] < 10:
                continue
            f = fit_instance(s.depth_m, s.mask, s.intrinsics, [*good[mid], [u, v]], mask_id=mid)
            named = [w.point_index for w in f.warnings if w.code == "point_off_plane"]
            if named == [len(good[mid])] and f.matched_id == mid:
                return good, mid, [u, v]
    raise AssertionError("no off-plane pixel found near the pane")


def _ensure_click_gt(live_server: LiveServer, stem: str, *, submit: bool) -> None:
    """When ``stem`` has no GT depth yet, save (``submit``: and submit) the generator's frame
    points as its first annotation version: the server writes the click GT."""
    if dataset.sample_paths(live_server.dataset, stem).gt.is_file():
        return
    good, _, _ = _points(live_server)
    body: dict[str, Any] = {"version": 1, **({"submit": True} if submit else {}),
                            "instances": [{"mask_id": k, "points": v} for k, v in good.items()]}
    status, _ = live_server.api("PUT", f"/api/samples/{stem}/annotation", user="ann", body=body)
    assert status == 200


def _set_points(page: Any, points: dict[int, list[list[int]]]) -> None:
    page.evaluate("(pts) => { const m = window.glassrecon.state.model;"
                  " for (const [id, list] of Object.entries(pts)) for (const [u, v] of list)"
                  " m.addPoint(Number(id), u, v); }", {str(k): v for k, v in points.items()})


def test_verdict_card_confirmation_and_review(session: Any, live_server: LiveServer, verdict_stem: str,
                                              screenshot_dir: Path) -> None:
    shots = _shots(screenshot_dir)
    good, bad_id, off = _points(live_server)
    s: Session = session("ann")
    page = s.page
    page.goto(f"/annotate?stem={verdict_stem}")
    page.wait_for_selector("body[data-ready='true']")
    points = {**good, bad_id: [*good[bad_id], off]}
    _set_points(page, points)
    ok_id = next(k for k in good if k != bad_id)
    page.wait_for_selector(f".instance[data-mask-id='{ok_id}'] .fit-ok")
    assert page.locator(f".instance[data-mask-id='{ok_id}'] .fit-ok").inner_text() == "plane fits"
    n = len(good[bad_id]) + 1
    warn = page.locator(f".instance[data-mask-id='{bad_id}'] .warnings li[data-code='point_off_plane']")
    warn.wait_for()
    text = warn.inner_text()
    assert text.startswith(f"Point {n} is ") and "off the plane of the other points" in text
    assert "floor or furniture" in text
    assert page.locator(f".instance[data-mask-id='{bad_id}'] .fit-ok").count() == 0
    # the selected pane's residual table colours the named point red (the verdict's own scale)
    key = page.evaluate("(id) => window.glassrecon.state.model.ids.indexOf(id) + 1", bad_id)
    page.locator("#view").focus()
    page.keyboard.press(str(key))
    row = page.locator(".residuals tbody tr").nth(n - 1)
    row.wait_for()
    assert "res-bad" in (row.locator("td.residual").get_attribute("class") or "")
    page.screenshot(path=str(shots / "annotate-verdict.png"))

    # Submit: a dialog names the pane and why; Keep editing returns without submitting
    page.click("#submit")
    dlg = page.locator("#submit-confirm")
    dlg.wait_for(state="visible")
    assert page.locator(f"#submit-confirm li[data-mask-id='{bad_id}']").count() == 1
    assert page.locator("#submit-confirm li").count() == 1
    assert "off the plane" in page.locator(f"#submit-confirm li[data-mask-id='{bad_id}']").inner_text()
    page.screenshot(path=str(shots / "annotate-submit-confirm.png"))
    page.click("#submit-confirm-cancel")
    dlg.wait_for(state="hidden")
    page.wait_for_timeout(300)
    _, ann = live_server.api("GET", f"/api/samples/{verdict_stem}/annotation", user="ann")
    assert ann["status"] != "labeled"
    # Submit anyway submits
    page.click("#submit")
    dlg.wait_for(state="visible")
    page.click("#submit-confirm-ok")
    dlg.wait_for(state="hidden")
    for _ in range(50):
        _, ann = live_server.api("GET", f"/api/samples/{verdict_stem}/annotation", user="ann")
        if ann["status"] == "labeled":
            break
        page.wait_for_timeout(100)
    assert ann["status"] == "labeled"
    by_id = {i["mask_id"]: i for i in ann["instances"]}
    assert by_id[bad_id]["ok"] is False and by_id[ok_id]["ok"] is True

    # the review page shows the verdict per pane
    r: Session = session("rev")
    rp = r.page
    rp.goto(f"/review?stem={verdict_stem}")
    rp.wait_for_selector(f"#verdict-list li[data-verdict-for='{bad_id}'] .verdict")
    bad_cell = rp.locator(f"#verdict-list li[data-verdict-for='{bad_id}'] .verdict")
    assert bad_cell.inner_text().startswith("not ok: point off plane")
    assert "verdict-bad" in (bad_cell.get_attribute("class") or "")
    assert rp.locator(f"#verdict-list li[data-verdict-for='{ok_id}'] .verdict").inner_text() == "plane fits"
    assert rp.locator("#diagnostics tbody tr").count() == 3  # one row per pane, as before
    listed = rp.locator("#warn-list li").all_inner_texts()
    assert any("off the plane of the other points" in t for t in listed)
    rp.screenshot(path=str(shots / "review-verdict.png"))
    assert not s.js_errors() and not r.js_errors()


def test_compare_marks_planes_against_clicked_gt_and_gives_the_sensor_coverage(
        session: Any, live_server: LiveServer, verdict_stem: str, screenshot_dir: Path) -> None:
    shots = _shots(screenshot_dir)
    # the annotation of the test above wrote click GT; make sure it exists (run alone too)
    _ensure_click_gt(live_server, verdict_stem, submit=False)
    s: Session = session("ann")
    page = s.page
    page.goto(f"/compare?stem={verdict_stem}&prior={PRIOR}&methods=global,robust,planes")
    page.wait_for_selector("#metrics-rows tr[data-method='planes'] .agreement-mark")
    planes = page.locator("#metrics-rows tr[data-method='planes']")
    assert planes.locator("td.best").count() == 0
    assert "agreement" in (planes.get_attribute("class") or "")
    assert page.locator("#metrics-rows td.best").count() > 0  # the independent methods keep stars
    note = page.locator("#agreement-note")
    assert note.inner_text().startswith("‡ agrees with the annotators' planes; not an independent accuracy")
    sensor = page.locator("#metrics-rows tr.sensor")
    assert "of the glass" in sensor.inner_text() and "of the image" in sensor.inner_text()
    badge = page.locator("#sample-split").inner_text()
    assert " px" in badge and "% of the glass read" in badge
    page.screenshot(path=str(shots / "compare-agreement.png"), full_page=True)
    assert not s.js_errors()


def test_benchmark_marks_planes_against_clicked_gt(
        session: Any, live_server: LiveServer, verdict_stem: str, screenshot_dir: Path) -> None:
    shots = _shots(screenshot_dir)
    _ensure_click_gt(live_server, verdict_stem, submit=True)
    # only this sample (labeled, GT from clicks): robust and planes
    status, _ = live_server.api("POST", f"/api/benchmark/{PRIOR}", user="ann",
                                body={"methods": ["global", "robust", "planes"], "statuses": ["labeled"]})
    assert status == 202
    s: Session = session("ann")
    page = s.page
    page.goto(f"/benchmark?prior={PRIOR}")
    page.wait_for_selector("body[data-ready='true']")
    page.wait_for_selector("body[data-job-status='done']", timeout=120_000)
    page.wait_for_selector("#table-rows tr[data-method='planes']")
    planes = page.locator("#table-rows tr[data-method='planes']")
    assert planes.locator("td").first.inner_text().endswith("‡")
    assert planes.locator("td.best").count() == 0
    assert page.locator("#table-rows td.best").count() > 0
    caption = page.inner_text("#table-caption")
    assert "‡ agrees with the annotators' planes; not an independent accuracy" in caption
    assert "Easy / hard decided on the pixels with both a sensor reading and GT" in caption
    page.screenshot(path=str(shots / "benchmark-agreement.png"), full_page=True)
    assert not s.js_errors()
