"""Browser smoke test: a small ROS bag imported with ``glassrecon import rosbag``, the app
served on the import, and its queue and annotation pages opened in headless Chromium.

An import has no glass masks yet; the pages must show its samples and not crash on them.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.e2e import conftest
from tests.e2e.conftest import REPO, LiveServer, Session, _ensure_pages, require_browser, serve

pytestmark = pytest.mark.e2e


@pytest.fixture(scope="module")
def import_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    require_browser()
    pytest.importorskip("rosbags", reason="the 'bags' extra is not installed")
    from app.cli import main
    from app.main import create_app
    from app.services.users import add_user
    from app.settings import Settings
    from tests.bags import DEPTH, INFO, RGB, write_rgbd_bag

    root = tmp_path_factory.mktemp("e2e_import")
    rec = write_rgbd_bag(root / "robot.bag", "ros1", frames=3, rgb_encoding="jpeg")
    data = root / "dataset"
    assert main(["import", "rosbag", str(rec.path), str(data), "--rgb", RGB, "--depth", DEPTH,
                 "--camera-info", INFO]) == 0
    app = create_app(Settings(dataset=data, static_dir=REPO / "static"))
    _ensure_pages(app)
    db = app.state.services.db
    tokens = {"ann": add_user(db, "ann", "annotator")[1]}
    try:
        with serve(app) as url:
            yield LiveServer(url=url, dataset=data, tokens=tokens, fresh_points=[], app=app)
    finally:
        db.dispose()


@pytest.fixture(scope="module")
def chromium(import_server: LiveServer) -> Iterator[Any]:
    with conftest.chromium() as b:  # this fixture shadows the helper's name
        yield b


def test_imported_samples_in_the_queue_and_annotate_page(chromium: Any, import_server: LiveServer,
                                                         screenshot_dir: Path) -> None:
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
        page.screenshot(path=str(shots / "import_queue.png"))

        page.goto(f"/annotate?stem={stems[1]}")
        page.wait_for_function(
            "() => document.body.dataset.ready === 'true' || "
            "(document.getElementById('loading') || {}).textContent?.startsWith('Could not load')")
        ready = page.evaluate("() => document.body.dataset.ready === 'true'")
        loading = page.evaluate("() => (document.getElementById('loading') || {}).textContent || ''")
        # what the page does today with a sample that has no glass mask: it says in words that
        # it cannot load it (the API answers 422 "glass mask not found"); once masks can be
        # drawn it loads. Either way it never throws.
        page.screenshot(path=str(shots / "import_annotate.png"))
        pageerrors = [e for e in s.errors if e.startswith("pageerror")]
        assert not pageerrors, pageerrors
        assert ready or loading.startswith("Could not load"), loading
        if ready:
            assert page.locator("#loading").is_hidden()
    finally:
        s.close()
