"""Every tool of the annotate page after the split into static/js/tools/, in headless Chromium:
points (add, move, delete, undo), polygon (draw, close, edit a vertex), brush, eraser, segment
(a Segment Anything proposal from the tiny ONNX models of tests/sam_models.py), switching
tools by key and by the tool bar (built from the registry), and the help table listing every
tool with its key. Screenshots of the page at 1280x800 and 1920x1080.

Own server (module scope): synth_0000 annotated, synth_0001 masked without points, synth_0002,
synth_0003 and synth_0004 without a mask (one per test that draws one).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from tests import sam_models
from tests.e2e.conftest import SCREENSHOTS, app_on, open_browser, require_browser, served
from tests.e2e.test_masks_e2e import Server, _click, _drag, _new_page, _open, _screen, ann_page

pytestmark = pytest.mark.e2e

W, H = 640, 512
TOOLS = [("points", "v"), ("polygon", "g"), ("brush", "d"), ("eraser", "e"), ("segment", "s")]


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    require_browser()
    from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

    base = tmp_path_factory.mktemp("tools-e2e")
    root = base / "dataset"
    write_synthetic_dataset(root, count=5, seed=1, config=SceneConfig(width=W, height=H),
                            unannotated=4, unmasked=3)
    app = app_on(root, index_masks_at_startup=False, sam_encoder=sam_models.encoder(base / "enc.onnx"),
                 sam_decoder=sam_models.decoder(base / "dec.onnx"))
    with served(app, {"ann": "annotator", "rev": "reviewer"}) as (url, tokens):
        yield Server(url, root, tokens, app)


@pytest.fixture(scope="module")
def browser(server: Server) -> Iterator[Any]:
    yield from open_browser(SCREENSHOTS)


@pytest.fixture
def page(browser: Any, server: Server, request: pytest.FixtureRequest) -> Iterator[Any]:
    yield from ann_page(browser, server, request)


def _points(page: Any, mask_id: int) -> list[list[int]]:
    return page.evaluate("(id) => window.glassrecon.state.model.get(id)", mask_id)


def _glass_px(page: Any, mask_id: int) -> int:
    return int(page.evaluate("(id) => (window.glassrecon.masks.model.stats().find((s) => s.mask_id === id)"
                             " || {pixel_count: 0}).pixel_count", mask_id))


def _frame_pixel(mask: np.ndarray, mask_id: int, dx: int) -> tuple[int, int]:
    """A pixel `dx` columns right of pane `mask_id`'s rightmost glass on its middle row (not glass)."""
    vv, uu = np.nonzero(mask == mask_id)
    v = int(np.median(vv))
    u = int(uu[vv == v].max()) + dx
    assert 0 <= u < mask.shape[1] and mask[v, u] == 0
    return u, v


def _pressed(page: Any) -> list[str]:
    return page.eval_on_selector_all("#mask-tools [data-tool][aria-pressed='true']",
                                     "bs => bs.map((b) => b.dataset.tool)")


#: the corners of synth_0002's pane 1 drawn by hand (any quadrilateral inside the image)
QUAD = [[120, 80], [118, 260], [330, 270], [335, 85]]


def test_points_add_move_delete_undo(page: Any, server: Server) -> None:
    stem = "synth_0001"
    _open(page, stem)
    mask = server.stored(stem)
    sel = page.evaluate("() => window.glassrecon.state.selectedId")
    assert sel == int(mask[mask > 0].min()) and _points(page, sel) == []
    u, v = _frame_pixel(mask, sel, 6)
    _click(page, u, v)
    pts = _points(page, sel)
    assert len(pts) == 1 and mask[pts[0][1], pts[0][0]] == 0
    assert page.inner_text(f".instance[data-mask-id='{sel}'] .count") == "1 point"
    # move it: drag the point 12 px up
    p0 = pts[0]
    _drag(page, (p0[0], p0[1]), (p0[0], p0[1] - 12))
    p1 = _points(page, sel)[0]
    assert p1 != p0 and abs(p1[1] - (p0[1] - 12)) <= 4 and abs(p1[0] - p0[0]) <= 4
    # undo the move, redo it
    page.keyboard.press("Control+z")
    assert _points(page, sel) == [p0]
    page.keyboard.press("Control+Shift+z")
    assert _points(page, sel) == [p1]
    # right-click deletes it, Ctrl+Z brings it back; Delete deletes the selected point
    page.mouse.click(*_screen(page, *p1), button="right")
    assert _points(page, sel) == []
    page.keyboard.press("Control+z")
    assert _points(page, sel) == [p1]
    _click(page, u, v - 40)
    assert len(_points(page, sel)) == 2
    assert page.evaluate("() => window.glassrecon.state.selectedPoint.index") == 1
    q = _points(page, sel)[1]
    page.keyboard.press("ArrowLeft")
    assert _points(page, sel)[1] == [q[0] - 1, q[1]]  # the arrow keys nudge the selected point
    page.keyboard.press("Delete")
    assert _points(page, sel) == [p1]
    assert not page.js_errors


def test_polygon_draw_close_and_edit_a_vertex(page: Any) -> None:
    _open(page, "synth_0002")
    assert page.evaluate("() => window.glassrecon.masks.model.ids()") == []
    page.keyboard.press("g")
    assert _pressed(page) == ["polygon"]
    for u, v in QUAD:
        _click(page, u, v)
    page.keyboard.press("Enter")  # closes it
    assert page.evaluate("() => window.glassrecon.masks.model.ids()") == [1]
    assert page.evaluate("() => window.glassrecon.masks.model.get(1).polygons") == [QUAD]
    assert page.evaluate("() => window.glassrecon.state.selectedId") == 1
    # drag vertex 3 (index 2), undo it, redo it
    _drag(page, (330, 270), (350, 290))
    assert page.evaluate("() => window.glassrecon.masks.model.get(1).polygons")[0][2] == [350, 290]
    page.keyboard.press("Control+z")
    assert page.evaluate("() => window.glassrecon.masks.model.get(1).polygons") == [QUAD]
    page.keyboard.press("Control+y")
    assert page.evaluate("() => window.glassrecon.masks.model.get(1).polygons")[0][2] == [350, 290]
    # a click selects a vertex, Delete removes it
    _click(page, 120, 80)
    page.keyboard.press("Delete")
    assert len(page.evaluate("() => window.glassrecon.masks.model.get(1).polygons")[0]) == 3
    page.screenshot(path=str(SCREENSHOTS / "tools-polygon.png"))
    assert not page.js_errors


def test_brush_paints_and_the_eraser_erases(page: Any, server: Server) -> None:
    _open(page, "synth_0003")
    assert page.evaluate("() => window.glassrecon.masks.model.ids()") == []
    page.keyboard.press("d")
    assert _pressed(page) == ["brush"] and page.is_visible("#brush-size-box")
    page.keyboard.press(".")  # 8 -> 10 px
    assert page.inner_text("#brush-size-value") == "10 px"
    _drag(page, (200, 200), (300, 200), steps=12)
    ids = page.evaluate("() => window.glassrecon.masks.model.ids()")
    assert len(ids) == 1
    k = ids[0]
    page.wait_for_function("() => (window.glassrecon.masks.model.stats()[0] || {}).pixel_count > 0")
    painted = _glass_px(page, k)
    assert 100 * 8 < painted < 112 * 12  # a 100 px long, 10 px wide stroke with round ends
    page.keyboard.press("e")
    assert _pressed(page) == ["eraser"] and page.is_visible("#brush-size-box")
    _drag(page, (250, 180), (250, 220), steps=8)
    page.wait_for_function(f"() => window.glassrecon.masks.model.stats()[0].pixel_count < {painted}")
    erased = _glass_px(page, k)
    assert painted - 12 * 12 < erased < painted - 5 * 8
    page.keyboard.press("Control+z")  # the erase undone
    page.wait_for_function(f"() => window.glassrecon.masks.model.stats()[0].pixel_count === {painted}")
    page.keyboard.press("v")
    assert not page.is_visible("#brush-size-box")
    assert not page.js_errors


def test_segment_proposal_kept_as_an_instance(page: Any) -> None:
    _open(page, "synth_0001")
    n0 = len(page.evaluate("() => window.glassrecon.masks.model.ids()"))
    page.click("#mask-tools [data-tool='segment']")
    assert _pressed(page) == ["segment"] and page.is_visible("#segment-box")
    _click(page, 560, 440)
    page.wait_for_selector("#segment-state:has-text('score')")
    assert f"{sam_models.IOU:.2f}" in page.inner_text("#segment-state")
    page.keyboard.press("Enter")
    ids = page.evaluate("() => window.glassrecon.masks.model.ids()")
    assert len(ids) == n0 + 1
    assert page.evaluate("() => window.glassrecon.state.selectedId") == ids[-1]
    page.keyboard.press("Control+z")
    assert len(page.evaluate("() => window.glassrecon.masks.model.ids()")) == n0
    assert not page.js_errors


def test_tools_switch_by_key_and_tool_bar_and_the_help_lists_them(page: Any) -> None:
    _open(page, "synth_0000")
    # the tool bar is the registry's: one button per tool, in order, each naming its key
    bar = page.eval_on_selector_all("#mask-tools [data-tool]",
                                    "bs => bs.map((b) => [b.dataset.tool, b.title])")
    assert [b[0] for b in bar] == [name for name, _ in TOOLS]
    assert all(f"({key.upper()})" in title for (_, title), (_, key) in zip(bar, TOOLS, strict=True))
    assert page.evaluate("() => window.glassrecon.tools.list.map((t) => t.name)") == [n for n, _ in TOOLS]
    assert _pressed(page) == ["points"]
    for name, key in TOOLS[1:] + TOOLS[:1]:
        page.keyboard.press(key)
        assert _pressed(page) == [name]
        assert page.evaluate("() => document.body.dataset.tool") == name
    for name, _ in reversed(TOOLS):
        page.click(f"#mask-tools [data-tool='{name}']")
        assert _pressed(page) == [name] and page.evaluate("() => window.glassrecon.state.tool") == name
    page.keyboard.press("v")
    page.keyboard.press("?")
    page.wait_for_selector("#help-dialog[open]")
    rows = page.eval_on_selector_all("#tool-help tr", "trs => trs.map((tr) => [tr.cells[0].textContent,"
                                     " tr.cells[1].textContent])")
    for name, key in TOOLS:
        assert [key.upper(), f"{name} tool"] in [[k, t.split(":")[0]] for k, t in rows], rows
    page.keyboard.press("Escape")
    assert page.locator("#help-dialog[open]").count() == 0
    assert not page.js_errors


@pytest.mark.parametrize("size", [(1280, 800), (1920, 1080)])
def test_annotate_page_screenshots(browser: Any, server: Server, size: tuple[int, int]) -> None:
    w, h = size
    pg = _new_page(browser, server, "ann", {"width": w, "height": h})
    try:
        _open(pg, "synth_0000")
        pg.keyboard.press("g")
        # the tool bar fits on one row at both sizes
        tops = pg.eval_on_selector_all("#mask-tools [data-tool]",
                                       "bs => bs.map((b) => b.getBoundingClientRect().top)")
        assert max(tops) - min(tops) < 4, tops
        pg.screenshot(path=str(SCREENSHOTS / f"annotate-tools-{w}x{h}.png"))
        pg.keyboard.press("?")
        pg.wait_for_selector("#help-dialog[open]")
        pg.screenshot(path=str(SCREENSHOTS / f"annotate-help-{w}x{h}.png"))
        assert not pg.js_errors
    finally:
        pg.context.close()


# ---------------------------------------------------------------- issue 26, items 3, 4 and 5


def _tool_state(page: Any, tool: str, field: str) -> Any:
    """A tool's own state (`masks` held it before the split: the same test runs on the old page)."""
    return page.evaluate("([t, f]) => { const g = window.glassrecon;"
                         " return (g.tools ? g.tools.get(t) : g.masks)[f]; }", [tool, field])


def _toasts(page: Any) -> list[str]:
    return page.eval_on_selector_all(".toast", "ts => ts.map((t) => t.textContent)")


def test_outline_to_points_replaces_the_panes_points_spaced_along_the_outline(page: Any) -> None:
    """Issue 26 item 3: F replaces the pane's points (one undo step), spaced along the outline,
    no duplicates, none within 10 px of another."""
    _open(page, "synth_0000")  # an annotated pane: its mask traced back as a polygon
    page.keyboard.press("1")
    before = _points(page, 1)
    assert len(before) >= 3
    assert page.evaluate("() => window.glassrecon.masks.model.get(1).kind") == "poly"
    page.keyboard.press("f")
    after = _points(page, 1)
    page.keyboard.press("f")  # again: the same points (it replaces the pane's points, never adds)
    assert _points(page, 1) == after
    page.keyboard.press("Control+z")  # one step undoes the replacement
    assert _points(page, 1) == before
    page.keyboard.press("Control+Shift+z")
    assert _points(page, 1) == after
    assert 4 <= len(after) <= 12, after
    assert len({tuple(p) for p in after}) == len(after)  # no duplicates
    gaps = [float(np.hypot(p[0] - q[0], p[1] - q[1])) for i, p in enumerate(after) for q in after[i + 1:]]
    assert min(gaps) >= 10, min(gaps)
    # on the frame next to the outline, all around it (not bunched at one side)
    outline = np.array(page.evaluate("() => window.glassrecon.masks.model.get(1).polygons[0]"), float)
    centre = outline.mean(axis=0)
    angles = sorted(float(np.arctan2(p[1] - centre[1], p[0] - centre[0])) for p in after)
    assert max(np.diff(angles + [angles[0] + 2 * np.pi])) < np.pi / 2
    assert not page.js_errors


def test_clicks_just_outside_the_image_clamp_to_its_border_in_every_tool(page: Any) -> None:
    """Issue 26 item 4: a click within a few screen pixels outside the image lands on the border
    (a polygon vertex on the border, a point, a brush stroke, a segment prompt); a polygon with
    fewer than 3 vertices and Enter says that 3 are needed."""
    _open(page, "synth_0004")
    page.keyboard.press("-")  # zoomed out: the canvas shows a margin on every side
    page.wait_for_function("() => window.glassrecon.view.fitted === false")
    scale = page.evaluate("() => window.glassrecon.view.scale")
    out = 5 / scale  # 5 screen pixels outside the image's outer edge (at -0.5 and W - 0.5)
    lo_u, hi_u, lo_v, hi_v = -0.5 - out, W - 0.5 + out, -0.5 - out, H - 0.5 + out
    page.keyboard.press("g")
    _click(page, lo_u, lo_v)
    assert _tool_state(page, "polygon", "draft") == [[-0.5, -0.5]]
    page.keyboard.press("Enter")  # one vertex: not closed, and the page says why
    page.wait_for_selector(".toast:has-text('3 vertices')")
    _click(page, 300, lo_v)
    _click(page, 300, 200)
    _click(page, lo_u, 200)
    page.keyboard.press("Enter")
    assert page.evaluate("() => window.glassrecon.masks.model.get(1).polygons") == [
        [[-0.5, -0.5], [300, -0.5], [300, 200], [-0.5, 200]]]
    # the other corner: a vertex on the right and bottom edges
    _drag(page, (300, 200), (hi_u, hi_v))
    assert page.evaluate("() => window.glassrecon.masks.model.get(1).polygons")[0][2] == [W - 0.5, H - 0.5]
    page.keyboard.press("Control+z")
    # segment: a prompt on the border
    page.keyboard.press("s")
    _click(page, hi_u, 400)
    assert _tool_state(page, "segment", "prompt")["points"] == [[W - 1, 400]]
    page.keyboard.press("Escape")
    # brush: a press just outside paints the border pixels (into a new, empty instance)
    page.keyboard.press("d")
    page.keyboard.press("i")
    new = page.evaluate("() => window.glassrecon.state.selectedId")
    assert page.evaluate("() => window.glassrecon.masks.model.ids()") == [1, new]
    _drag(page, (450, hi_v), (520, hi_v), steps=6)
    bottom = (H - 1) * W + 485  # pixel (485, H - 1): the image's last row
    page.wait_for_function(f"() => window.glassrecon.masks.model.composite().ids[{bottom}] === {new}")
    page.keyboard.press("Escape")
    # points: a click just left of the image puts the point on column 0
    page.keyboard.press("v")
    page.keyboard.press("1")
    _click(page, lo_u, 300)
    pts = _points(page, 1)
    assert len(pts) == 1 and pts[0][0] >= 0 and abs(pts[0][1] - 300) <= 4
    # farther out (20 screen px) is still not the image
    _click(page, -0.5 - 20 / scale, 320)
    assert len(_points(page, 1)) == 1
    assert not page.js_errors


def test_a_reviewers_annotate_page_is_read_only(browser: Any, server: Server) -> None:
    """Issue 26 item 5: the editing tools are disabled with a tooltip saying why, and no edit is
    attempted (no request, no refusal toast)."""
    pg = _new_page(browser, server, "rev")
    writes: list[str] = []
    pg.on("request", lambda r: writes.append(f"{r.method} {r.url}")
          if r.method in ("PUT", "DELETE") else None)
    try:
        _open(pg, "synth_0000")
        assert pg.inner_text("#save-state") == "Read-only"
        for name in ("polygon", "brush", "eraser", "segment"):
            b = pg.locator(f"#mask-tools [data-tool='{name}']")
            assert b.is_disabled(), name
            assert "Read-only" in (b.get_attribute("title") or ""), name
        assert not pg.is_visible("#new-instance") and not pg.is_visible("#outline-points")
        before = _points(pg, 1)
        for key in ("g", "d", "e", "s", "i", "f"):
            pg.keyboard.press(key)
            assert _pressed(pg) == ["points"], key
        pg.keyboard.press("1")
        mask = server.stored("synth_0000")
        u, v = _frame_pixel(mask, 1, 8)
        _click(pg, u, v)  # a click is not an edit here
        p = before[0]
        _drag(pg, (p[0], p[1]), (p[0] + 20, p[1] + 20))
        pg.mouse.click(*_screen(pg, p[0], p[1]), button="right")
        pg.keyboard.press("Delete")
        pg.keyboard.press("Control+z")
        pg.wait_for_timeout(300)
        assert _points(pg, 1) == before
        assert _toasts(pg) == [], _toasts(pg)
        assert writes == [], writes
        pg.screenshot(path=str(SCREENSHOTS / "annotate-reviewer-read-only.png"))
        assert not pg.js_errors
    finally:
        pg.context.close()
