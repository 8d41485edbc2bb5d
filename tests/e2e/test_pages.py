"""Login, queue, annotation and review pages in headless Chromium (real mouse clicks)."""

from __future__ import annotations

import re
from typing import Any

import pytest

from tests.e2e.conftest import FRESH, LiveServer, Session

pytestmark = pytest.mark.e2e


def wait_ready(page: Any) -> None:
    page.wait_for_selector("body[data-ready='true']")


def click_pixel(page: Any, u: float, v: float, **kwargs: Any) -> None:
    """A real mouse click at the screen position of image pixel (u, v)."""
    pt = page.evaluate("([u, v]) => window.glassrecon.view.clientPoint(u, v)", [u, v])
    page.mouse.click(pt["x"], pt["y"], **kwargs)


def test_login_and_queue(session: Any, live_server: LiveServer, screenshot_dir: Any) -> None:
    s: Session = session(None)
    page = s.page
    page.goto("/login")
    page.screenshot(path=str(screenshot_dir / "login.png"))
    page.fill("#token", "not-a-token")
    page.click("#sign-in")
    page.wait_for_selector("#message.error")
    assert "unknown" in page.inner_text("#message")
    page.fill("#token", live_server.tokens["ann"])
    page.click("#sign-in")
    page.wait_for_url(re.compile(r"/queue"))
    wait_ready(page)
    assert page.inner_text("#user-box .user-name") == "ann"
    page.goto("/")
    page.wait_for_url(re.compile(r"/queue$"))
    wait_ready(page)
    assert page.locator("#rows tr").count() == 3
    page.screenshot(path=str(screenshot_dir / "queue.png"))
    assert not s.js_errors()

    # the ready-to-click link of the demo: ?token= signs in and goes to ?next=
    other: Session = session(None)
    other.page.goto(f"/login?next=/review%3Fstem%3D{FRESH}&token={live_server.tokens['rev']}")
    other.page.wait_for_url(re.compile(r"/review\?stem="))
    wait_ready(other.page)
    assert other.page.inner_text("#user-box .user-name") == "rev"
    assert not other.js_errors()

    # the same link followed from another site only fills the field and asks (no login CSRF)
    third: Session = session(None)
    third.page.goto(f"/login?token={live_server.tokens['ann']}", referer="http://evil.example/")
    third.page.wait_for_selector("#message:has-text('came from http://evil.example')")
    assert third.page.url.endswith("/login") and third.page.input_value("#token")
    third.page.click("#sign-in")
    third.page.wait_for_url(re.compile(r"/queue$"))


# ---------------------------------------------------------------- helpers


def model_points(page: Any) -> dict[int, list[list[int]]]:
    inst = page.evaluate("() => window.glassrecon.state.model.toJSON()")
    return {i["mask_id"]: i["points"] for i in inst}


def total_points(page: Any) -> int:
    return sum(len(p) for p in model_points(page).values())


def selected_id(page: Any) -> int:
    return int(page.evaluate("() => window.glassrecon.state.selectedId"))


def wait_saved(page: Any) -> None:
    page.wait_for_selector("#save-state[data-state='saved']", timeout=15_000)


def glass_distances(server: LiveServer, stem: str) -> tuple[Any, Any, dict[int, Any]]:
    """(instance ids (H, W), sensor depth (H, W) m, {id: distance to that glass, px})."""
    import cv2
    import numpy as np

    from glassrecon_core.io.dataset import load_sample

    s = load_sample(server.dataset, stem)
    ids = [int(k) for k in np.unique(s.mask) if k]
    dist = {k: cv2.distanceTransform((s.mask != k).astype(np.uint8), cv2.DIST_L2, 5) for k in ids}
    return s.mask, s.depth_m, dist


def counts(server: LiveServer, user: str) -> dict[str, int]:
    status, body = server.api("GET", "/api/samples?limit=1", user=user)
    assert status == 200, body
    return dict(body["counts"])


def queue_counts(page: Any) -> dict[str, int]:
    out = {}
    for b in page.query_selector_all("#filters button[data-status]"):
        out[b.get_attribute("data-status") or "all"] = int(
            b.query_selector(".count").get_attribute("data-count"))
    return out


# ---------------------------------------------------------------- annotation


def test_annotate_a_fresh_sample_end_to_end(session: Any, live_server: LiveServer,
                                            screenshot_dir: Any) -> None:
    import numpy as np

    from app.routes.annotations import router  # noqa: F401  (the API under test exists)
    from tests.e2e.conftest import FRESH as stem

    s: Session = session("ann")
    page = s.page
    page.goto(f"/annotate/{stem}")  # the path form of the page URL
    wait_ready(page)
    assert total_points(page) == 0
    assert page.inner_text("#save-state") == "Saved"
    assert page.get_attribute("#viser-link", "href") == f"/viser/?stem={stem}"
    mask, depth, dist = glass_distances(live_server, stem)
    RING = page.evaluate("() => window.glassrecon.RING_PX")

    panes = [(int(i["mask_id"]), [[int(u), int(v)] for u, v in i["points"][:4]])
             for i in live_server.fresh_points]
    assert len(panes) >= 2 and all(len(p) >= 3 for _, p in panes)

    # one pane is selected by clicking next to it (no key): its first point must be in
    # its own ring and outside every other instance's ring
    def auto_ok(mask_id: int, u: int, v: int) -> bool:
        return dist[mask_id][v, u] <= RING and all(
            d[v, u] > RING for k, d in dist.items() if k != mask_id)

    auto = next(k for k, pts in panes if auto_ok(k, *pts[0]))
    for pos, (mask_id, pts) in enumerate(panes):
        if mask_id == auto:
            other = next(k for k, _ in panes if k != mask_id)
            page.keyboard.press(str(other))
            assert selected_id(page) == other
        else:
            page.keyboard.press(str(mask_id))
            assert selected_id(page) == mask_id
        if pos == len(panes) - 1:
            # the last pane is clicked zoomed in (wheel about the cursor) and panned
            # (Space + drag): clicks still land on the right pixels
            scale0 = page.evaluate("() => window.glassrecon.view.scale")
            cu, cv = np.mean(pts, axis=0)
            page.mouse.move(*xy(page, float(cu), float(cv)))
            for _ in range(2):
                page.mouse.wheel(0, -240)
            page.wait_for_function(f"() => window.glassrecon.view.scale > {scale0} * 1.5")
            x, y = xy(page, *pts[0])
            page.keyboard.down("Space")
            page.mouse.move(x, y)
            page.mouse.down()
            page.mouse.move(x - 30, y - 20, steps=4)
            page.mouse.up()
            page.keyboard.up("Space")
            assert abs(xy(page, *pts[0])[0] - (x - 30)) < 1.0
            box = page.locator("#view").bounding_box()
            for u, v in pts:
                px, py = xy(page, u, v)
                assert box["x"] < px < box["x"] + box["width"] and box["y"] < py < box["y"] + box["height"]
            page.screenshot(path=str(screenshot_dir / "annotate-zoomed.png"))
        for i, (u, v) in enumerate(pts):
            click_pixel(page, u, v)
            if pos == 0 and i == 1:  # two points: no warning yet, a hint says what is missing
                page.wait_for_selector(f".instance[data-mask-id='{mask_id}'] .fit-hint")
                assert "1 more point" in page.inner_text(f".instance[data-mask-id='{mask_id}'] .fit-hint")
                assert page.locator(f".instance[data-mask-id='{mask_id}'] .warnings li").count() == 0
                page.screenshot(path=str(screenshot_dir / "annotate-warnings.png"))
        assert selected_id(page) == mask_id, f"pane {pos}: instance {mask_id} not selected"
        # the residuals appear (debounced POST /fit)
        page.wait_for_function(
            "(sel) => /\\d+\\.\\d mm/.test(document.querySelector(sel)?.textContent || '')",
            arg=f".instance[data-mask-id='{mask_id}'] .metric-rms")
        residuals = page.locator(".instance.selected table.residuals td.residual")
        assert residuals.count() == len(pts)
        page.wait_for_function(
            "() => [...document.querySelectorAll('.instance.selected td.residual')]"
            ".every((td) => /mm/.test(td.textContent))")
    # frame clicks have valid depth outside the glass: nothing moved when snapping
    assert model_points(page) == {k: pts for k, pts in panes}
    page.keyboard.press("0")  # fit the view again
    worst = page.locator(".instance.selected tr.worst")
    res = page.evaluate("(id) => window.glassrecon.state.fits.get(id).residuals_mm", selected_id(page))
    if max(abs(r) for r in res if r is not None) >= 5.0:  # only a point worth a look is marked
        assert worst.count() == 1, "the worst point of a 4-point plane is highlighted"
        assert "worst" in worst.inner_text()
    else:
        assert worst.count() == 0, "a plane whose points are all within 5 mm marks none"

    # a click just inside the glass snaps to the nearest valid pixel outside it
    k0, pts0 = panes[0]
    page.keyboard.press(str(k0))
    glass = np.argwhere((mask == k0) & (dist[k0] == 0))
    edge = cv2_edge_pixel(mask, depth, k0)
    click_pixel(page, *edge)
    snapped = model_points(page)[k0][-1]
    assert len(model_points(page)[k0]) == len(pts0) + 1
    assert mask[snapped[1], snapped[0]] == 0 and depth[snapped[1], snapped[0]] > 0
    assert snapped != list(edge) and "snapped" in page.inner_text("#snap-info")
    assert glass.size
    page.screenshot(path=str(screenshot_dir / "annotate-snap.png"))

    # undo and redo (keyboard), every edit
    n = total_points(page)
    page.keyboard.press("Control+z")
    assert total_points(page) == n - 1
    page.keyboard.press("Control+Shift+z")
    assert total_points(page) == n
    page.keyboard.press("Control+z")
    assert model_points(page) == {k: pts for k, pts in panes}

    # drag a point, undo the move; right-click deletes, undo brings it back
    u, v = pts0[0]
    a = page.evaluate("([u, v]) => window.glassrecon.view.clientPoint(u, v)", [u, v])
    b = page.evaluate("([u, v]) => window.glassrecon.view.clientPoint(u, v)", [u, v + 12])
    page.mouse.move(a["x"], a["y"])
    page.mouse.down()
    page.mouse.move((a["x"] + b["x"]) / 2, (a["y"] + b["y"]) / 2, steps=3)
    page.mouse.move(b["x"], b["y"], steps=3)
    page.mouse.up()
    moved = model_points(page)[k0][0]
    assert moved != [u, v] and abs(moved[1] - (v + 12)) <= 4
    page.keyboard.press("ArrowLeft")
    assert model_points(page)[k0][0] == [moved[0] - 1, moved[1]]
    page.keyboard.press("Control+z")  # the nudge
    page.keyboard.press("Control+z")  # the drag
    assert model_points(page)[k0][0] == [u, v]
    click_pixel(page, u, v, button="right")
    assert len(model_points(page)[k0]) == len(pts0) - 1
    page.keyboard.press("Control+z")
    assert model_points(page) == {k: pts for k, pts in panes}

    # autosave, then the points survive a reload
    wait_saved(page)
    page.mouse.move(*xy(page, *pts0[1]))
    page.screenshot(path=str(screenshot_dir / "annotate.png"))
    page.reload()
    wait_ready(page)
    assert model_points(page) == {k: pts for k, pts in panes}
    status, ann = live_server.api("GET", f"/api/samples/{stem}/annotation", user="ann")
    assert status == 200 and ann["status"] == "in_progress"
    assert {i["mask_id"]: [[int(x) for x in p] for p in i["points"]] for i in ann["instances"]} \
        == {k: pts for k, pts in panes}

    # the GT depth background exists now, with its colour bar in meters
    page.select_option("#background", "gt")
    page.wait_for_selector("#colorbar-box:not([hidden])")
    assert page.inner_text("#colorbar-unit") == "Ground-truth depth, m"
    page.screenshot(path=str(screenshot_dir / "annotate-gt.png"))

    # submit for review: the next sample that still needs ann's work opens (issue 26: not a
    # labeled one); synth_0001 is ann's work in progress (saved, not submitted)
    status, other = live_server.api("GET", "/api/samples/synth_0001/annotation", user="ann")
    status, res = live_server.api("PUT", "/api/samples/synth_0001/annotation", user="ann", body={
        "version": other["version"], "submit": False,
        "instances": [{"mask_id": i["mask_id"], "points": i["points"]} for i in other["instances"]]})
    assert status == 200 and res["status"] == "in_progress", res
    page.click("#submit")
    page.wait_for_url(re.compile(r"stem=synth_0001"))
    wait_ready(page)
    status, ann = live_server.api("GET", f"/api/samples/{stem}/annotation", user="ann")
    assert ann["status"] == "labeled"
    page.keyboard.press("?")
    page.wait_for_selector("#help-dialog[open]")
    page.screenshot(path=str(screenshot_dir / "annotate-help.png"))
    page.keyboard.press("Escape")

    # N opens the next sample
    page.keyboard.press("n")
    page.wait_for_url(re.compile(r"stem=synth_0002"))
    wait_ready(page)
    assert not s.js_errors()


def xy(page: Any, u: float, v: float) -> tuple[float, float]:
    pt = page.evaluate("([u, v]) => window.glassrecon.view.clientPoint(u, v)", [u, v])
    return pt["x"], pt["y"]


def cv2_edge_pixel(mask: Any, depth: Any, mask_id: int) -> tuple[int, int]:
    """A glass pixel of ``mask_id`` 1-2 px inside its border with a valid non-glass pixel
    within 3 px (so a click there snaps out of the glass)."""
    import cv2
    import numpy as np

    glass = (mask == mask_id).astype(np.uint8)
    ok = ((mask == 0) & (depth > 0)).astype(np.uint8)
    d_in = cv2.distanceTransform(glass, cv2.DIST_L2, 5)
    d_ok = cv2.distanceTransform(1 - ok, cv2.DIST_L2, 5)
    cand = np.argwhere((d_in >= 1.5) & (d_in <= 2.5) & (d_ok <= 3.0))
    assert cand.size, "no glass pixel near valid depth"
    v, u = cand[len(cand) // 2]
    return int(u), int(v)


# ---------------------------------------------------------------- review


def ensure_labeled(server: LiveServer, stem: str) -> None:
    """Make ``stem`` labeled through the API when an earlier test did not (run alone)."""
    status, ann = server.api("GET", f"/api/samples/{stem}/annotation", user="ann")
    assert status == 200, ann
    if ann["status"] == "labeled":
        return
    instances = ann["instances"] or [
        {"mask_id": i["mask_id"], "points": i["points"]} for i in server.fresh_points]
    body = {"version": ann["version"], "submit": True,
            "instances": [{"mask_id": i["mask_id"], "points": i["points"]} for i in instances]}
    status, res = server.api("PUT", f"/api/samples/{stem}/annotation", user="ann", body=body)
    assert status == 200 and res["status"] == "labeled", res


def test_reviewer_accepts_and_queue_counts_change(session: Any, live_server: LiveServer,
                                                  screenshot_dir: Any) -> None:
    ensure_labeled(live_server, FRESH)
    s: Session = session("rev")
    page = s.page
    page.goto("/queue")
    wait_ready(page)
    before = queue_counts(page)
    assert before == {"all": 3, **counts(live_server, "rev")}
    assert page.locator("#next-unlabeled").is_hidden()  # reviewers do not annotate
    page.click("#next-review")
    page.wait_for_url(re.compile(r"/review\?stem="))
    if FRESH not in page.url:
        page.goto(f"/review?stem={FRESH}")
    wait_ready(page)
    rows = page.locator("#diagnostics tbody tr")
    status, detail = live_server.api("GET", f"/api/samples/{FRESH}", user="rev")
    assert rows.count() == len(detail["instances"])
    assert page.locator("#diagnostics tbody tr td").first.is_visible()
    assert page.get_attribute("#viser-link", "href") == f"/viser/?stem={FRESH}"
    assert page.locator("#reason option").count() > 2  # reasons from the server
    page.screenshot(path=str(screenshot_dir / "review.png"))
    page.click("#accept")
    page.wait_for_selector("#sample-status .status-accepted")
    assert page.locator("#accept").is_hidden()
    page.click("#queue-link")
    page.wait_for_url(re.compile(r"/queue"))
    wait_ready(page)
    after = queue_counts(page)
    assert after["accepted"] == before["accepted"] + 1
    assert after["labeled"] == before["labeled"] - 1
    page.click("#filters button[data-status='']")  # the link kept the 'labeled' filter
    row = page.locator(f"#rows tr[data-stem='{FRESH}']")
    assert "Accepted" in row.inner_text() and "accepted by rev" in row.inner_text()
    page.screenshot(path=str(screenshot_dir / "queue-after-accept.png"))
    assert not s.js_errors()


def test_reviewer_rejects_with_a_reason(session: Any, live_server: LiveServer,
                                       screenshot_dir: Any) -> None:
    import numpy as np

    stem = "synth_0001"
    # an annotator adds a point on the far wall to one pane: its plane is suspicious
    mask, depth, dist = glass_distances(live_server, stem)
    status, ann = live_server.api("GET", f"/api/samples/{stem}/annotation", user="ann")
    far = np.where((mask == 0) & (depth > 0) & (dist[1] > 40), depth, 0)
    v, u = np.unravel_index(int(np.argmax(far)), far.shape)
    instances = [{"mask_id": i["mask_id"], "points": i["points"]} for i in ann["instances"]]
    instances[0]["points"].append([int(u), int(v)])
    status, res = live_server.api("PUT", f"/api/samples/{stem}/annotation", user="ann", body={
        "version": ann["version"], "instances": instances, "submit": True})
    assert status == 200 and res["status"] == "labeled", res

    s: Session = session("rev")
    page = s.page
    page.goto(f"/review?stem={stem}")
    wait_ready(page)
    flagged = page.locator(f"#diagnostics tr[data-mask-id='{instances[0]['mask_id']}'] td.flag")
    assert flagged.count() >= 1
    assert "suspicious" in page.inner_text("#flag-summary")
    page.click("#reject")  # no reason yet: refused in the page
    page.wait_for_selector(".toast")
    assert page.locator("#sample-status .status-labeled").count() == 1
    reasons = page.eval_on_selector_all("#reason option", "els => els.map(e => e.value)")
    page.select_option("#reason", reasons[2])
    page.fill("#comment", "the left frame point is on the wall")
    page.screenshot(path=str(screenshot_dir / "review-reject.png"))
    page.click("#reject")
    page.wait_for_selector("#sample-status .status-rejected")
    page.wait_for_function("() => /rejected/.test(document.querySelector('#reviews').textContent)")
    assert "the left frame point is on the wall" in page.inner_text("#reviews")
    status, reviews = live_server.api("GET", f"/api/samples/{stem}/reviews", user="rev")
    assert status == 200 and reviews[0]["reason"] == reasons[2]
    assert not s.js_errors()


def test_annotator_sees_no_accept_button_and_the_api_refuses(session: Any, live_server: LiveServer,
                                                            screenshot_dir: Any) -> None:
    stem = "synth_0002"
    s: Session = session("ann")
    page = s.page
    page.goto(f"/review?stem={stem}")
    wait_ready(page)
    assert page.locator("#accept").is_hidden()
    assert page.locator("#reject").is_hidden()
    assert "cannot accept or reject" in page.inner_text("#decision-note")
    page.screenshot(path=str(screenshot_dir / "review-as-annotator.png"))
    resp = page.request.post(f"/api/samples/{stem}/review", data={"decision": "accept"})
    assert resp.status == 403, resp.text()
    status, ann = live_server.api("GET", f"/api/samples/{stem}/annotation", user="ann")
    assert ann["status"] == "labeled"
    assert not s.js_errors()


# ---------------------------------------------------------------- conflicts



def test_conflict_when_another_session_saved_first(session: Any, live_server: LiveServer,
                                                  screenshot_dir: Any) -> None:
    stem = "synth_0002"
    mine: Session = session("ann")
    theirs: Session = session("ann2")
    for sess in (mine, theirs):
        sess.page.goto(f"/annotate?stem={stem}")
        wait_ready(sess.page)
    start = model_points(mine.page)
    (mask_id, pts), = [(k, p) for k, p in start.items()][:1]

    # they move the first point one pixel and save at once (Enter)
    click_pixel(theirs.page, *pts[0])  # a click on a point selects it
    assert theirs.page.evaluate("() => window.glassrecon.state.selectedPoint.index") == 0
    theirs.page.keyboard.press("ArrowDown")
    theirs.page.keyboard.press("Enter")
    wait_saved(theirs.page)

    # I delete my first point: the autosave meets a 409
    click_pixel(mine.page, *pts[0])
    mine.page.keyboard.press("Delete")
    mine.page.wait_for_selector("#conflict-dialog[open]")
    text = mine.page.inner_text("#conflict-text")
    assert "ann2" in text
    assert mine.page.get_attribute("#save-state", "data-state") == "conflict"
    mine.page.screenshot(path=str(screenshot_dir / "annotate-conflict.png"))
    assert len(model_points(mine.page)[mask_id]) == len(pts) - 1  # my edit is kept

    # decide later: nothing is saved, the edit stays; then overwrite with mine
    mine.page.click("#conflict-later")
    assert mine.page.get_attribute("#save-state", "data-state") == "conflict"
    mine.page.keyboard.press("Enter")
    mine.page.wait_for_selector("#conflict-dialog[open]")
    mine.page.click("#conflict-mine")
    wait_saved(mine.page)
    status, ann = live_server.api("GET", f"/api/samples/{stem}/annotation", user="ann")
    saved = {i["mask_id"]: [[int(x) for x in p] for p in i["points"]] for i in ann["instances"]}
    assert saved == model_points(mine.page)
    assert ann["updated_by"] == "ann"

    # the other session is stale now: its next save conflicts, and it reloads theirs
    theirs.page.keyboard.press("ArrowUp")
    theirs.page.wait_for_selector("#conflict-dialog[open]")
    assert "ann" in theirs.page.inner_text("#conflict-text")
    theirs.page.click("#conflict-theirs")
    wait_saved(theirs.page)
    assert model_points(theirs.page) == saved
    assert not mine.js_errors() and not theirs.js_errors()


def test_reviewer_sees_the_annotation_read_only(session: Any, live_server: LiveServer) -> None:
    s: Session = session("rev")
    page = s.page
    page.goto("/annotate?stem=synth_0002")
    wait_ready(page)
    assert page.locator("#readonly-banner").is_visible()
    assert "cannot edit" in page.inner_text("#readonly-banner")
    assert page.inner_text("#save-state") == "Read-only"
    n = total_points(page)
    click_pixel(page, 320, 240)
    page.keyboard.press("Delete")
    assert total_points(page) == n
    assert page.locator("#submit").is_disabled()
    resp = page.request.put("/api/samples/synth_0002/annotation",
                            data={"version": 0, "instances": []})
    assert resp.status == 403
    assert not s.js_errors()


def test_saved_points_matching_no_instance_are_kept(session: Any, live_server: LiveServer) -> None:
    stem = "synth_0002"
    status, ann = live_server.api("GET", f"/api/samples/{stem}/annotation", user="ann")
    instances = [{"mask_id": i["mask_id"], "points": i["points"]} for i in ann["instances"]]
    stray = {"mask_id": None, "points": [[5.0, 5.0], [30.0, 5.0], [5.0, 30.0]]}
    status, res = live_server.api("PUT", f"/api/samples/{stem}/annotation", user="ann", body={
        "version": ann["version"], "instances": [*instances, stray]})
    assert status == 200 and res["instances"][-1]["mask_id"] is None, res

    s: Session = session("ann")
    page = s.page
    page.goto(f"/annotate?stem={stem}")
    wait_ready(page)
    assert "1 saved instance matches no glass instance (3 points)" in page.inner_text("#toasts")
    first = model_points(page)
    mask_id = next(iter(first))
    click_pixel(page, *first[mask_id][0])
    page.keyboard.press("ArrowRight")
    page.keyboard.press("Enter")
    wait_saved(page)
    status, after = live_server.api("GET", f"/api/samples/{stem}/annotation", user="ann")
    assert after["version"] == res["version"] + 1
    assert [[5.0, 5.0], [30.0, 5.0], [5.0, 30.0]] in [i["points"] for i in after["instances"]]
    assert not s.js_errors()
