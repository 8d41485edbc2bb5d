"""Browser test (issue 24): the nav page shows the per-pixel uncertainty beside the corrected
depth (a frame picker, colour bars in meters with the map's cut), the grid's unknown-because-
uncertain cells with their legend, and the per-frame plot of ``correct --temporal``'s report.

The sequence is a corrected synth-seq walk whose glass is see-through in every frame, with the
uncertainty and temporal report that ``correct --temporal`` writes (tests/synth_uncertainty.py),
mapped and planned with the real commands. Screenshots at 1280x800 and 1920x1080:
``artifacts/screenshots/nav_uncertainty_*.png``.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

import pytest

from tests.e2e import conftest
from tests.e2e.conftest import LiveServer, Session, require_browser, serve_dataset
from tests.optional import import_or_skip

pytestmark = pytest.mark.e2e

EXT = ["--extent", "-0.5", "-0.5", "7.0", "8.5", "--voxel", "0.04"]


def _served(seq: Path) -> AbstractContextManager[LiveServer]:
    """The app serving sequence ``seq`` (its nav page) with one annotator, ann."""
    return serve_dataset(seq, {"ann": "annotator"})


@pytest.fixture(scope="module")
def nav_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    require_browser()
    import_or_skip("open3d")
    import_or_skip("skimage")
    from app.cli import main
    from tests.synth_uncertainty import write_see_through_uncertainty

    seq = tmp_path_factory.mktemp("e2e_nav_unc") / "lobby"
    assert main(["synth-seq", str(seq), "--frames", "16", "--seed", "0",
                 "--width", "160", "--height", "120"]) == 0
    assert main(["correct", str(seq), "--prior", "synthetic-depth"]) == 0
    write_see_through_uncertainty(seq)
    for depth in ("raw", "corrected"):
        assert main(["map", str(seq), "--depth", depth, *EXT]) == 0
    main(["plan", str(seq / "nav/raw/map.yaml"), str(seq / "nav/corrected/map.yaml"),
          "--scene", str(seq / "nav_scene.json"), "--compare", str(seq / "nav/compare.png")])
    with _served(seq) as server:
        yield server


@pytest.fixture(scope="module")
def chromium(nav_server: LiveServer) -> Iterator[Any]:
    with conftest.chromium() as b:
        yield b


def _img_ok(page: Any, sel: str) -> bool:
    return bool(page.evaluate(f"() => {{ const i = document.querySelector('{sel}'); "
                              "return i.complete && i.naturalWidth > 0; }"))


def test_nav_page_shows_uncertainty_unknown_cells_and_the_temporal_plot(
        chromium: Any, nav_server: LiveServer, screenshot_dir: Path) -> None:
    seq = nav_server.dataset
    report = json.loads((seq / "temporal_report.json").read_text())
    info = json.loads((seq / "nav/corrected/map_info.json").read_text())
    assert info["cells"]["unknown_uncertain"] > 0
    s = Session(chromium, nav_server, "ann")
    try:
        page = s.page
        page.goto("/nav")
        page.wait_for_selector("body[data-ready='true']")
        # the uncertainty panel: a frame picker and two colour maps, bars in meters with the cut
        assert page.locator("#uncertainty").is_visible()
        page.wait_for_function("() => ['#frame-depth', '#frame-sigma'].every((s) => { "
                               "const i = document.querySelector(s); "
                               "return i.complete && i.naturalWidth > 0; })")
        # it opens on the first frame the report re-fitted (frame 0 is corrected alone)
        assert page.get_attribute("#frame-sigma", "src") == "/api/nav/frames/frame_0001/uncertainty.png"
        assert "re-fitted" in page.inner_text("#frame-name")
        assert page.inner_text("#cut-label") == "map cut 0.10 m"
        assert page.inner_text("#sigma-max") == "≥ 0.20 m" and page.inner_text("#depth-max") == "5.0 m"
        cut_left = page.evaluate("() => document.getElementById('cut-mark').style.left")
        assert cut_left == "50%"  # 0.1 m of a 0.2 m bar
        # the unknown (uncertain) cells: counted on the corrected map's card, in the legend
        cards = page.locator(".nav-card")
        assert cards.count() == 2
        cor = cards.nth(1).inner_text()
        n_unc = info["cells"]["unknown_uncertain"]
        assert f"{n_unc} cells seen only by depth over the uncertainty cut" in cor
        assert "unknown (uncertain depth only)" in page.inner_text("main > .nav-legend")
        # the temporal plot: a point per frame and series, re-fitted frames shaded, bars of replaced pixels
        n = len(report["frames"])
        refit = sum(1 for f in report["frames"] if f["refit"])
        assert page.locator(".tplot circle.dot").count() == 3 * n
        assert page.locator(".tplot rect.refit").count() == refit
        replaced = sum(1 for f in report["frames"] if f["pixels_replaced"])
        assert page.locator(".tplot rect.replaced").count() == replaced
        assert page.locator(".tplot circle.dot-alone").count() == 3  # frame 0 corrected alone, in 3 panels
        assert f"{n} frames, {refit} re-fitted" in page.inner_text("#temporal-what")
        page.screenshot(path=str(screenshot_dir / "nav_uncertainty_1280.png"), full_page=True)
        # picking: the slider, the arrows, and a click on the plot all show that frame
        page.locator("#frame-prev").click()
        assert page.get_attribute("#frame-depth", "src") == "/api/nav/frames/frame_0000/depth.png"
        assert "re-fitted" not in page.inner_text("#frame-name")
        page.locator("#frame-next").click()
        assert page.get_attribute("#frame-depth", "src") == "/api/nav/frames/frame_0001/depth.png"
        page.locator(".tplot circle.dot[data-stem='frame_0004']").first.click()
        page.wait_for_function("() => document.getElementById('uncertainty').dataset.frame === 'frame_0004'")
        page.wait_for_function("() => { const i = document.getElementById('frame-sigma'); "
                               "return i.complete && i.naturalWidth > 0; }")
        assert page.locator(".tplot .sel").count() >= 3
        page.set_viewport_size({"width": 1920, "height": 1080})
        page.wait_for_timeout(200)
        page.screenshot(path=str(screenshot_dir / "nav_uncertainty_1920.png"), full_page=True)
        page.locator("#uncertainty").screenshot(path=str(screenshot_dir / "nav_uncertainty_frames.png"))
        assert _img_ok(page, "#frame-depth") and _img_ok(page, "#frame-sigma")
        assert not s.js_errors(), s.js_errors()
    finally:
        s.close()


def test_nav_page_without_uncertainty_hides_the_panels(chromium: Any, nav_server: LiveServer,
                                                       tmp_path: Path) -> None:
    import shutil

    seq = nav_server.dataset
    aside = tmp_path / "aside"
    aside.mkdir()
    shutil.move(str(seq / "uncertainty"), str(aside / "uncertainty"))
    shutil.move(str(seq / "temporal_report.json"), str(aside / "temporal_report.json"))
    s = Session(chromium, nav_server, "ann")
    try:
        page = s.page
        page.goto("/nav")
        page.wait_for_selector("body[data-ready='true']")
        assert page.locator("#uncertainty").is_hidden() and page.locator("#temporal").is_hidden()
        assert page.locator(".nav-card").count() == 2
        assert not s.js_errors(), s.js_errors()
    finally:
        s.close()
        shutil.move(str(aside / "uncertainty"), str(seq / "uncertainty"))
        shutil.move(str(aside / "temporal_report.json"), str(seq / "temporal_report.json"))


@pytest.fixture(scope="module")
def real_walk(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A walk made with the real commands only: synth-seq --prior-failures -> correct --temporal
    (its own uncertainty and report) -> map raw / corrected -> plan."""
    import_or_skip("open3d")
    import_or_skip("skimage")
    from app.cli import main

    seq = tmp_path_factory.mktemp("e2e_nav_real") / "lobby"
    assert main(["synth-seq", str(seq), "--frames", "24", "--seed", "3", "--width", "160", "--height", "120",
                 "--prior-failures", "3"]) == 0
    assert main(["correct", str(seq), "--prior", "synthetic-depth", "--temporal"]) == 0
    for depth in ("raw", "corrected"):
        assert main(["map", str(seq), "--depth", depth, *EXT]) == 0
    main(["plan", str(seq / "nav/raw/map.yaml"), str(seq / "nav/corrected/map.yaml"),
          "--scene", str(seq / "nav_scene.json"), "--compare", str(seq / "nav/compare.png")])
    return seq


def test_nav_page_shows_a_real_walks_uncertainty_and_temporal_plot(
        chromium: Any, nav_server: LiveServer, real_walk: Path, screenshot_dir: Path) -> None:
    """The page on what correct --temporal really wrote (not tests/synth_uncertainty.py): every
    frame's uncertainty, the plot of its report, and the flagged frame it opens on."""
    import numpy as np

    seq = real_walk
    report = json.loads((seq / "temporal_report.json").read_text())
    info = json.loads((seq / "nav/corrected/map_info.json").read_text())
    assert info["uncertainty"]["dir"] == str((seq / "uncertainty").resolve())
    flagged = next(f for f in report["frames"] if f["refit"] or f["pixels_replaced"])
    with _served(seq) as server:
        s = Session(chromium, server, "ann")
        try:
            page = s.page
            page.goto("/nav")
            page.wait_for_selector("body[data-ready='true']")
            page.wait_for_function("() => ['#frame-depth', '#frame-sigma'].every((s) => { "
                                   "const i = document.querySelector(s); "
                                   "return i.complete && i.naturalWidth > 0; })")
            stem = flagged["stem"]
            assert page.get_attribute("#frame-sigma", "src") == f"/api/nav/frames/{stem}/uncertainty.png"
            assert f"{flagged['pixels_replaced']} px replaced" in page.inner_text("#frame-name")
            n = len(report["frames"])
            assert page.get_attribute("#frame-slider", "max") == str(n - 1)
            # a point per frame and series with a value (no consistency without a confident cell)
            points = sum(f[k] is not None for f in report["frames"]
                         for k in ("scale", "shift", "consistency"))
            assert page.locator(".tplot circle.dot").count() == points
            replaced = sum(1 for f in report["frames"] if f["pixels_replaced"])
            assert page.locator(".tplot rect.replaced").count() == replaced
            assert f"{n} frames, " in page.inner_text("#temporal-what")
            # the picture is the frame's real sigma: TURBO's top (red) where it is over 2 x the cut
            sigma = np.load(seq / "uncertainty" / f"{stem}.npy")
            assert (sigma > 0.2).any()
            cards = page.locator(".nav-card")
            assert cards.count() == 2
            n_unc = info["cells"]["unknown_uncertain"]
            card = cards.nth(1).inner_text()
            assert f"{n_unc} cells seen only by depth over the uncertainty cut" in card
            page.set_viewport_size({"width": 1280, "height": 800})
            page.wait_for_timeout(200)
            page.screenshot(path=str(screenshot_dir / "nav_real_walk_1280.png"), full_page=True)
            page.set_viewport_size({"width": 1920, "height": 1080})
            page.wait_for_timeout(200)
            page.screenshot(path=str(screenshot_dir / "nav_real_walk_1920.png"), full_page=True)
            assert _img_ok(page, "#frame-depth") and _img_ok(page, "#frame-sigma")
            assert not s.js_errors(), s.js_errors()
        finally:
            s.close()
