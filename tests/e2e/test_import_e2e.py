"""Browser test: recordings imported with ``glassrecon import rosbag``, ``import realsense``
(a file written by Intel's SDK) and ``import stray`` (a Stray Scanner folder), the app served on
each import, and its queue and annotation pages opened in headless Chromium.

An import has no glass masks yet: the queue lists its samples, and the annotation page opens
an imported frame (its image and sensor depth) so that the panes can be drawn there.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import pytest

from tests.e2e import conftest
from tests.e2e.conftest import LiveServer, Session, require_browser, serve_dataset

pytestmark = pytest.mark.e2e


def _import(kind: str, root: Path) -> Path:
    """Write a small recording of ``kind`` with its own tool and import it: the dataset."""
    from app.cli import main

    data = root / "dataset"
    if kind == "rosbag":
        pytest.importorskip("rosbags", reason="the 'bags' extra is not installed")
        from tests.bags import DEPTH, INFO, RGB, write_rgbd_bag

        rec = write_rgbd_bag(root / "robot.bag", "ros1", frames=3, rgb_encoding="jpeg")
        args = ["import", "rosbag", str(rec.path), str(data), "--rgb", RGB, "--depth", DEPTH,
                "--camera-info", INFO]
    elif kind == "realsense":
        pytest.importorskip("rosbags", reason="the 'bags' extra is not installed")
        pytest.importorskip("pyrealsense2", reason="the 'realsense' extra is not installed")
        from tests.realsense import write_sdk_db3

        args = ["import", "realsense", str(write_sdk_db3(root / "rec.db3", frames=3).path), str(data)]
    else:
        from tests.core.test_importers_phone import make_stray

        make_stray(root / "stray")
        args = ["import", "stray", str(root / "stray"), str(data), "--max-frames", "3"]
    assert main(args) == 0
    return data


@pytest.fixture(scope="module", params=["rosbag", "realsense", "stray"])
def import_server(request: pytest.FixtureRequest,
                  tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    require_browser()
    data = _import(request.param, tmp_path_factory.mktemp(f"e2e_import_{request.param}"))
    with serve_dataset(data, {"ann": "annotator"}) as server:
        yield server


@pytest.fixture(scope="module")
def chromium(import_server: LiveServer) -> Iterator[Any]:
    with conftest.chromium() as b:  # this fixture shadows the helper's name
        yield b


def test_imported_samples_in_the_queue_and_annotate_page(
    chromium: Any, import_server: LiveServer, screenshot_dir: Path, request: pytest.FixtureRequest
) -> None:
    from glassrecon_core.io.dataset import list_stems

    shots = screenshot_dir
    stems = list_stems(import_server.dataset)
    assert len(stems) == 3
    s = Session(chromium, import_server, "ann")
    try:
        page = s.page
        page.goto("/queue")
        page.wait_for_selector("body[data-ready='true']")
        rows = page.locator("#rows tr")
        assert rows.count() == 3
        text = page.inner_text("#rows")
        assert all(stem in text for stem in stems)
        kind = request.node.callspec.params["import_server"]
        page.screenshot(path=str(shots / f"import_queue_{kind}.png"))

        page.goto(f"/annotate?stem={stems[1]}")
        page.wait_for_function(
            "() => document.body.dataset.ready === 'true' || "
            "(document.getElementById('loading') || {}).textContent?.startsWith('Could not load')")
        loading = page.evaluate("() => (document.getElementById('loading') || {}).textContent || ''")
        page.screenshot(path=str(shots / f"import_annotate_{kind}.png"))
        pageerrors = [e for e in s.errors if e.startswith("pageerror")]
        assert not pageerrors, pageerrors
        # the imported frame opens: no glass marked yet, its image and depth are shown
        assert page.evaluate("() => document.body.dataset.ready === 'true'"), loading
        assert page.locator("#loading").is_hidden()
        size = page.evaluate("() => ['width', 'height'].map((k) => window.glassrecon.state.detail[k])")
        image = next((import_server.dataset / "images").glob(f"{stems[1]}.*"))
        assert size == list(cv2.imread(str(image), cv2.IMREAD_UNCHANGED).shape[1::-1])
    finally:
        s.close()
