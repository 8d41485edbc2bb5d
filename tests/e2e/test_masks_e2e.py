"""Mask tools of the annotate page in headless Chromium: a polygon drawn on a sample without
a mask (vertex drag, undo, save), a brushed hole erased again, a Segment Anything proposal
from tiny ONNX models kept as an instance, and the polygon redraw time at 1280x1024 with
10 panes (written to ``artifacts/mask_redraw_timing.json``).

Own server (module scope) on a dataset whose samples have no masks, so the shared browser
tests' dataset is untouched.
"""

from __future__ import annotations

import json
import statistics
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import cv2
import numpy as np
import pytest

from tests import sam_models
from tests.e2e.conftest import (
    REPO,
    SCREENSHOTS,
    VIEWPORT,
    DatasetServer,
    Tab,
    app_on,
    failure_evidence,
    open_browser,
    require_browser,
    served,
)
from tests.e2e.helpers import ready

pytestmark = pytest.mark.e2e

W, H = 640, 512
BIG = "synth_0001"  # upscaled to 1280x1024
TIMING = REPO / "artifacts" / "mask_redraw_timing.json"


@dataclass
class Server(DatasetServer):
    api_timeout_s: ClassVar[float] = 30.0

    def stored(self, stem: str) -> np.ndarray:
        return cv2.imread(str(self.root / "masks" / f"{stem}.png"), cv2.IMREAD_UNCHANGED)


def _upscale(root: Path, stem: str) -> None:
    """Sample ``stem`` at twice the size (1280x1024): nearest-neighbour RGB and depth."""
    from glassrecon_core.io import dataset

    p = dataset.sample_paths(root, stem)
    for path in (p.rgb, p.sensor_depth):
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        cv2.imwrite(str(path), cv2.resize(img, (2 * W, 2 * H), interpolation=cv2.INTER_NEAREST))
    intr = json.loads(p.intrinsics.read_text())
    intr.update(fx=intr["fx"] * 2, fy=intr["fy"] * 2, cx=intr["cx"] * 2 + 0.5, cy=intr["cy"] * 2 + 0.5,
                width=2 * W, height=2 * H)
    p.intrinsics.write_text(json.dumps(intr))
    for name in ("synthetic-depth", "synthetic-disparity"):
        (root / "priors" / name / f"{stem}.npy").unlink(missing_ok=True)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    require_browser()
    from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

    base = tmp_path_factory.mktemp("masks-e2e")
    root = base / "dataset"
    write_synthetic_dataset(root, count=2, seed=1, config=SceneConfig(width=W, height=H), unmasked=2)
    _upscale(root, BIG)
    enc = sam_models.encoder(base / "enc.onnx")
    dec = sam_models.decoder(base / "dec.onnx")
    app = app_on(root, index_masks_at_startup=False, sam_encoder=enc, sam_decoder=dec,
                 max_body_bytes=8 * 1_048_576)
    with served(app, {"ann": "annotator", "rev": "reviewer"}) as (url, tokens):
        yield Server(url, root, tokens, app)


@pytest.fixture(scope="module")
def browser(server: Server) -> Iterator[Any]:
    yield from open_browser(SCREENSHOTS)


def _new_page(browser: Any, server: Server, user: str, viewport: dict[str, int] = VIEWPORT) -> Any:
    """The page of a new :class:`Tab` signed in as ``user``; its JS errors in ``page.js_errors``."""
    t = Tab(browser, server, user, viewport=viewport)
    t.page.js_errors = t.errors
    return t.page


def ann_page(browser: Any, server: Server, request: pytest.FixtureRequest) -> Iterator[Any]:
    """For a module's ``page`` fixture (``yield from``): ann's page (:func:`_new_page`), saved
    on failure (:func:`failure_evidence`) and closed."""
    with failure_evidence(request, SCREENSHOTS) as made:
        pg = _new_page(browser, server, "ann")
        made.append((pg.context, pg.js_errors))
        yield pg


@pytest.fixture
def page(browser: Any, server: Server, request: pytest.FixtureRequest) -> Iterator[Any]:
    yield from ann_page(browser, server, request)


def _open(page: Any, stem: str) -> None:
    page.goto(f"/annotate/{stem}")
    ready(page)


def _screen(page: Any, u: float, v: float) -> tuple[float, float]:
    # after two frames: a layout change (and the view's refit) has happened by then
    pt = page.evaluate("""([u, v]) => new Promise((ok) => requestAnimationFrame(() => requestAnimationFrame(
      () => ok(window.glassrecon.view.clientPoint(u, v)))))""", [u, v])
    return pt["x"], pt["y"]


def _click(page: Any, u: float, v: float, **kw: Any) -> None:
    page.mouse.click(*_screen(page, u, v), **kw)


def _drag(page: Any, a: tuple[float, float], b: tuple[float, float], steps: int = 8) -> None:
    page.mouse.move(*_screen(page, *a))
    page.mouse.down()
    page.mouse.move(*_screen(page, *b), steps=steps)
    page.mouse.up()


def _polygons(page: Any, mask_id: int) -> list[list[list[float]]]:
    return page.evaluate("(id) => window.glassrecon.masks.model.get(id).polygons", mask_id)


def _save(page: Any) -> None:
    page.click("#save")
    page.wait_for_selector("#save-state[data-state='saved']", timeout=15_000)


def _fill(polygon: list[list[float]], shape: tuple[int, int], value: int = 1) -> np.ndarray:
    m = np.zeros(shape, np.uint8)
    cv2.fillPoly(m, [np.round(np.array(polygon) * 256).astype(np.int32)], value, shift=8)
    return m


#: the corners of synth_0000's glass pane (seed 1; its mask file is not written)
PANE = [[171, 75], [170, 230], [397, 242], [405, 77]]
MID = (285, 155)


def test_polygon_on_a_sample_without_mask_drag_undo_save(page: Any, server: Server) -> None:
    stem = "synth_0000"
    _open(page, stem)
    assert page.is_visible("#mask-hint") and "No glass marked" in page.inner_text("#mask-hint")
    assert page.evaluate("() => window.glassrecon.masks.model.ids()") == []
    # no mask: no suggestion, and the reason says why
    page.wait_for_selector("body[data-suggestions='none']")
    assert "no glass mask" in page.evaluate("() => window.glassrecon.suggestions.reason")
    page.keyboard.press("g")
    assert page.get_attribute("#mask-tools [data-tool='polygon']", "aria-pressed") == "true"
    for u, v in PANE:
        _click(page, u, v)
    _click(page, *PANE[0])  # close on the first vertex
    assert page.evaluate("() => window.glassrecon.masks.model.ids()") == [1]
    assert page.evaluate("() => window.glassrecon.state.selectedId") == 1
    assert _polygons(page, 1) == [PANE]
    assert page.locator("#instances li.instance").count() == 1
    assert not page.is_visible("#mask-hint")
    # drag a vertex, then undo it
    _drag(page, (397, 242), (420, 270))
    moved = _polygons(page, 1)[0]
    assert moved[2] == [420, 270] and moved[0] == PANE[0]
    page.keyboard.press("Control+z")
    assert _polygons(page, 1) == [PANE]
    page.keyboard.press("Control+Shift+z")
    assert _polygons(page, 1)[0][2] == [420, 270]
    page.keyboard.press("Control+z")
    # insert a vertex on an edge and remove it with Alt-click
    _click(page, 401, 160)
    assert len(_polygons(page, 1)[0]) == 5
    page.keyboard.down("Alt")
    _click(page, 401, 160)
    page.keyboard.up("Alt")
    assert _polygons(page, 1) == [PANE]
    _save(page)
    status, got = server.api("GET", f"/api/samples/{stem}/mask", user="ann")
    assert status == 200 and [i["id"] for i in got["instances"]] == [1]
    assert np.array_equal(server.stored(stem), _fill(PANE, (H, W)))
    # the saved mask brings the new pane's suggestion (ghost points, one key to accept)
    page.wait_for_selector("body[data-suggestions='ready']")
    page.wait_for_selector(".instance[data-mask-id='1'] .suggestion")
    status, sug = server.api("POST", f"/api/samples/{stem}/suggest", user="ann")
    assert status == 200 and sug["cached"] is True  # the page's request computed it
    assert page.evaluate("() => window.glassrecon.suggestions.byId.get(1).points") == \
        sug["instances"][0]["points"]
    # the outline gives the pane's frame points (pushed outward onto valid depth)
    page.keyboard.press("f")
    pts = page.evaluate("() => window.glassrecon.state.model.get(1)")
    assert len(pts) >= 3
    mask = server.stored(stem)
    assert all(mask[v, u] == 0 for u, v in pts)  # on the frame, outside the glass
    page.wait_for_selector("#instances li.instance .metric-rms:not(:has-text('…'))")
    _save(page)
    status, ann = server.api("GET", f"/api/samples/{stem}/annotation", user="ann")
    assert status == 200 and ann["instances"][0]["mask_id"] == 1
    assert len(ann["instances"][0]["points"]) == len(pts)
    page.screenshot(path=str(SCREENSHOTS / "masks-polygon.png"))
    assert not page.js_errors


def test_brush_a_hole_and_erase_it(page: Any, server: Server) -> None:
    stem = "synth_0000"
    _open(page, stem)
    before = server.stored(stem)
    assert before is not None and (before == 1).any()
    page.keyboard.press("1")  # select instance 1
    page.keyboard.press("e")
    a, b = (MID[0] - 60, MID[1] - 10), (MID[0] + 60, MID[1] + 10)
    _drag(page, a, b, steps=10)
    _save(page)
    holed = server.stored(stem)
    assert holed[MID[1], MID[0]] == 0 and holed[a[1], a[0]] == 0
    assert int((before != holed).sum()) > 100 and not (holed & ~before).any()
    page.keyboard.press("d")
    _drag(page, a, b, steps=10)  # the same stroke paints it back
    _save(page)
    assert np.array_equal(server.stored(stem), before)
    page.keyboard.press("Control+z")  # undo the brush: the hole again, saved as a PNG
    _save(page)
    assert np.array_equal(server.stored(stem), holed)
    page.screenshot(path=str(SCREENSHOTS / "masks-brush.png"))
    assert not page.js_errors


def test_segment_click_gives_a_proposal_kept_as_an_instance(page: Any, server: Server) -> None:
    stem = "synth_0000"
    _open(page, stem)
    n0 = len(page.evaluate("() => window.glassrecon.masks.model.ids()"))
    page.keyboard.press("s")
    _click(page, 520, 400)
    page.wait_for_selector("#segment-state:has-text('score')")
    assert f"{sam_models.IOU:.2f}" in page.inner_text("#segment-state")
    page.screenshot(path=str(SCREENSHOTS / "masks-segment.png"))
    page.keyboard.press("Enter")
    ids = page.evaluate("() => window.glassrecon.masks.model.ids()")
    assert len(ids) == n0 + 1
    new = ids[-1]
    assert page.evaluate("() => window.glassrecon.state.selectedId") == new
    _save(page)
    stored = server.stored(stem)
    vv, uu = np.nonzero(stored == new)
    assert abs(uu.mean() - 520) < 2 and abs(vv.mean() - 400) < 2  # the disk around the click
    assert not page.js_errors


def test_polygon_redraw_at_1280x1024_with_10_panes(page: Any, server: Server) -> None:
    shape = [(0, 0), (100, -10), (200, 0), (210, 200), (200, 400), (100, 410), (0, 400), (-10, 200)]
    panes = []
    for k in range(10):  # two rows of five 8-sided panes over the whole image
        x0, y0 = 40 + (k % 5) * 245, 60 + (k // 5) * 470
        panes.append({"id": k + 1, "polygons": [[[x0 + dx, y0 + dy] for dx, dy in shape]]})
    status, ann = server.api("GET", f"/api/samples/{BIG}/annotation", user="ann")
    status, out = server.api("PUT", f"/api/samples/{BIG}/mask", user="ann",
                             body={"version": ann["version"], "instances": panes})
    assert status == 200, out
    # the stored mask before the page edits it (read now: autosave may store the drag before the
    # explicit save below, and a baseline read after it would already hold the edit)
    before = server.stored(BIG)
    _open(page, BIG)
    size = page.evaluate("() => [\"width\", \"height\"].map((k) => window.glassrecon.state.detail[k])")
    assert size == [1280, 1024]
    assert len(page.evaluate("() => window.glassrecon.masks.model.ids()")) == 10
    page.keyboard.press("1")
    page.keyboard.press("g")
    # time every redraw during a real drag of a vertex
    page.evaluate("""() => {
      const v = window.glassrecon.view; const orig = v.render.bind(v);
      window.__redraws = [];
      v.render = () => { const t = performance.now(); orig(); window.__redraws.push(performance.now() - t); };
    }""")
    x0, y0 = _polygons(page, 1)[0][2]  # as traced back from the stored mask
    _drag(page, (x0, y0), (x0 + 60, y0 + 40), steps=30)
    drag_ms = page.evaluate("() => window.__redraws")
    assert _polygons(page, 1)[0][2] == [x0 + 60, y0 + 40]
    # and a synchronous loop: vertex edit + full redraw
    # (reading one pixel back makes the canvas rasterise now: the figure includes the pixels,
    # not only the recording of the drawing commands)
    loop_ms = page.evaluate("""([n]) => {
      const g = window.glassrecon, m = g.masks.model, v = g.view; const out = [];
      for (let i = 0; i < n; i++) {
        const t = performance.now();
        const e = m.get(1); const verts = e.polygons[0].slice(); verts[3] = [verts[3][0] + 1, verts[3][1]];
        m.setPolygonLive(1, 0, verts); v.render(); v.ctx.getImageData(0, 0, 1, 1);
        out.push(performance.now() - t);
      }
      return out;
    }""", [40])
    result = {
        "image": "1280x1024", "panes": 10, "viewport": f"{VIEWPORT['width']}x{VIEWPORT['height']}",
        "browser": "Debian Chromium headless, --disable-gpu",
        "drag_redraw_ms (recording only)": {"n": len(drag_ms), "median": statistics.median(drag_ms),
                                            "max": max(drag_ms)},
        "edit_and_redraw_rasterised_ms": {"n": len(loop_ms), "median": statistics.median(loop_ms),
                                          "max": max(loop_ms),
                                          "p90": sorted(loop_ms)[int(0.9 * len(loop_ms))]},
    }
    TIMING.parent.mkdir(parents=True, exist_ok=True)
    TIMING.write_text(json.dumps(result, indent=2))
    print("polygon redraw timing:", json.dumps(result))  # noqa: T201
    page.screenshot(path=str(SCREENSHOTS / "masks-10-panes.png"))
    # saved: the nine panes not touched keep their stored pixels exactly ("keep")
    _save(page)
    after = server.stored(BIG)
    assert np.array_equal(after >= 2, before >= 2) and np.array_equal(after[after >= 2], before[before >= 2])
    assert not np.array_equal(after == 1, before == 1)
    assert len(drag_ms) >= 10
    assert result["edit_and_redraw_rasterised_ms"]["median"] < 1000 / 60  # under one animation frame
    assert not page.js_errors


def test_mask_modules_history_png_and_raster(page: Any) -> None:
    page.goto("/login")
    out = page.evaluate("""async () => {
      const { History } = await import('/static/js/history.js');
      const { AnnotationModel } = await import('/static/js/editor.js');
      const { MaskModel, encodeGreyPng, rasterizePolygons } = await import('/static/js/mask_layer.js');
      const { decodePng } = await import('/static/js/png.js');
      const h = new History();
      const pts = new AnnotationModel([1]); pts.useHistory(h);
      const mask = new MaskModel(40, 30); mask.useHistory(h);
      mask.addInstance(1, [[[2, 2], [20, 2], [20, 20]]]);
      pts.addPoint(1, 5, 5);
      h.group(() => { mask.removeInstance(1); pts.removeInstance(1); });
      const afterDelete = [mask.ids(), pts.ids];
      h.undo();  // the deletion, both models at once
      const undone = [mask.ids(), pts.ids, pts.count(1)];
      h.undo(); h.undo();
      const empty = [mask.ids(), pts.total()];
      h.redo(); h.redo();
      const redone = [mask.ids(), pts.count(1)];
      const data = new Uint8Array(40 * 30); data[7] = 3; data[40 * 29 + 39] = 200;
      const png = await decodePng(await encodeGreyPng(40, 30, data));
      const quad = [[10.2, 5], [60, 8], [40, 50], [5, 45]];
      const ras = rasterizePolygons([quad], 80, 60, new Uint8Array(80 * 60));
      return { afterDelete, undone, empty, redone,
               png: [png.width, png.height, png.channels, Array.from(png.data)], raster: Array.from(ras) };
    }""")
    assert out["afterDelete"] == [[], []]
    assert out["undone"] == [[1], [1], 1]
    assert out["empty"] == [[], 0]
    assert out["redone"] == [[1], 1]
    w, h, ch, data = out["png"]
    assert (w, h, ch) == (40, 30, 1) and data[7] == 3 and data[-1] == 200 and sum(data) == 203
    # the browser's polygon raster differs from cv2.fillPoly only along the outline
    ref = _fill([[10.2, 5], [60, 8], [40, 50], [5, 45]], (60, 80))
    ras = np.array(out["raster"], np.uint8).reshape(60, 80)
    diff = ras != ref
    edge = cv2.dilate(ref, np.ones((3, 3), np.uint8)) != cv2.erode(ref, np.ones((3, 3), np.uint8))
    assert not (diff & ~edge).any() and diff.sum() < 0.05 * ref.sum()
    assert not page.js_errors
