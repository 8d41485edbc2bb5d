"""A method registered in-process (the toy of tests/core/test_method_registry.py) is on the
compare page in Chromium: in its method picker with its label, run from there, its row in
the metrics table and its maps, and in the benchmark page's picker. No page keeps a method
list of its own: they read GET /api/meta. Screenshot: artifacts/screenshots/toy-compare.png."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.core.test_method_registry import TOY, toy_method
from tests.e2e.conftest import SCREENSHOTS, VIEWPORT, chromium, require_browser, serve

pytestmark = pytest.mark.e2e

PRIOR = "synthetic-depth"
STEM = "synth_0001"


@pytest.fixture(scope="module")
def page(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    require_browser()
    from app.main import create_app
    from app.services.users import add_user
    from app.settings import Settings
    from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

    root = tmp_path_factory.mktemp("toy-e2e") / "dataset"
    write_synthetic_dataset(root, count=2, seed=0, config=SceneConfig(width=160, height=120))
    repo = Path(__file__).resolve().parents[2]
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    with toy_method():  # registered before the app is created, as a plugin would be
        app = create_app(Settings(dataset=root, static_dir=repo / "static",
                                  index_masks_at_startup=False))
        token = add_user(app.state.services.db, "carol", "reviewer")[1]
        try:
            with serve(app) as url, chromium() as browser:
                ctx = browser.new_context(viewport=VIEWPORT, base_url=url)
                ctx.set_default_timeout(20_000)
                assert ctx.request.post(f"{url}/api/login", data={"token": token}).ok
                pg = ctx.new_page()
                errors: list[str] = []
                pg.on("pageerror", lambda exc: errors.append(f"pageerror: {exc}"))
                pg.on("response", lambda r: errors.append(f"HTTP {r.status} {r.url}")
                      if r.status >= 400 and "/api/" in r.url else None)
                pg.js_errors = errors  # type: ignore[attr-defined]
                yield pg
        finally:
            app.state.services.db.dispose()


def test_the_compare_page_offers_and_runs_a_registered_method(page: Any) -> None:
    page.goto(f"/compare?stem={STEM}&prior={PRIOR}&methods=global")
    page.wait_for_selector("body[data-ready='true']")
    box = page.locator(f"#methods input[value='{TOY}']")
    assert box.count() == 1 and not box.is_checked()
    assert TOY in page.inner_text("#methods")
    assert page.locator(f"#methods label:has(input[value='{TOY}'])").get_attribute("title") == "Toy quantile"
    # picked and run from the page
    page.evaluate("() => { document.body.dataset.ready = 'false'; }")
    box.check()
    page.click("#run")
    page.wait_for_selector("body[data-ready='true']")
    row = page.locator(f"#metrics-rows tr[data-method='{TOY}']")
    assert row.count() == 1
    assert row.locator("td").first.inner_text().startswith("Toy quantile")
    assert page.locator(f"#error-tiles figure.tile[data-method='{TOY}'] img[data-loaded='true']").count() == 1
    assert f"methods=global%2C{TOY}" in page.url or f"methods=global,{TOY}" in page.url
    page.screenshot(path=str(SCREENSHOTS / "toy-compare.png"), full_page=True)
    # its options travel in the page URL like any method's
    page.goto(f"/compare?stem={STEM}&prior={PRIOR}&methods={TOY}&opt.{TOY}.quantile=0.25")
    page.wait_for_selector("body[data-ready='true']")
    link = page.locator(f"#metrics-rows tr[data-method='{TOY}'] a.viewer-link").get_attribute("href")
    assert f"method={TOY}" in link and "opt.quantile=0.25" in link
    # the benchmark page's picker has it too
    page.goto(f"/benchmark?prior={PRIOR}")
    page.wait_for_selector("body[data-ready='true']")
    assert page.locator(f"#methods input[value='{TOY}']").count() == 1
    assert not page.js_errors, page.js_errors
