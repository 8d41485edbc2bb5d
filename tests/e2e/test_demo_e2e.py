"""Issue 18, the demo's part (items 8, 9 and 10): ``glassrecon demo`` run twice, as a new
user starts it, then its dataset served and opened in headless Chromium.

- 8: the demo makes the lobby sequence with its raw and corrected maps and paths; /nav
  shows them, each with a metre scale bar.
- 9: the demo users and their links survive a restart (the tokens are stored once, in a
  0600 file beside the dataset's database); a link of the first start signs in after the
  second.
- 10: the start-up output is a short, clean summary: no progress bars, no installer noise.

Screenshots: ``artifacts/screenshots/issue18/8-demo-nav-*.png``.
"""

from __future__ import annotations

import os
import re
import stat
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from tests.e2e.conftest import VIEWPORT, chromium, require_browser, serve
from tests.e2e.test_ux_flow import SHOTS, shots

pytestmark = pytest.mark.e2e

REPO = Path(__file__).resolve().parents[2]
LINK = re.compile(r"^  (annotator|reviewer|admin): (\S+/login\?token=(\S+))$", re.M)


def _has_nav() -> bool:
    try:
        from glassrecon_core.nav.mapping import require_open3d

        require_open3d()
        import skimage  # noqa: F401
    except Exception:  # noqa: BLE001 - any reason: the nav extra is not usable here
        return False
    return True


@dataclass
class Demo:
    data: Path
    first: subprocess.CompletedProcess[str]
    second: subprocess.CompletedProcess[str]

    def links(self, run: subprocess.CompletedProcess[str]) -> dict[str, str]:
        return {role: url for role, url, _ in LINK.findall(run.stdout)}

    def tokens(self, run: subprocess.CompletedProcess[str]) -> dict[str, str]:
        return {role: tok for role, _, tok in LINK.findall(run.stdout)}


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> Demo:
    exe = Path(sys.executable).parent / "glassrecon"
    if not exe.exists():
        pytest.skip(f"no glassrecon console script next to {sys.executable}")
    data = tmp_path_factory.mktemp("demo") / "demo_data"
    env = {**os.environ, "PYTHONPATH": str(REPO), "GLASSRECON_INDEX_MASKS_AT_STARTUP": "false"}
    env.pop("GLASSRECON_NO_PROGRESS", None)
    argv = [str(exe), "demo", str(data), "--count", "3", "--port", "8765", "--no-serve"]
    runs = [subprocess.run(argv, capture_output=True, text=True, timeout=900, env=env, check=False)
            for _ in range(2)]
    for r in runs:
        assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return Demo(data, *runs)


@pytest.fixture(scope="module")
def site(demo: Demo) -> Iterator[str]:
    require_browser()
    from app.main import create_app
    from app.settings import Settings

    app = create_app(Settings(dataset=demo.data, static_dir=REPO / "static", index_masks_at_startup=False))
    try:
        with serve(app) as url:
            yield url
    finally:
        app.state.services.db.dispose()


@pytest.fixture(scope="module")
def browser(site: str) -> Iterator[Any]:
    SHOTS.mkdir(parents=True, exist_ok=True)
    with chromium() as b:
        yield b


def _page(browser: Any, site: str) -> tuple[Any, Any, list[str]]:
    ctx = browser.new_context(viewport=VIEWPORT, base_url=site, device_scale_factor=1)
    ctx.set_default_timeout(20_000)
    page = ctx.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.on("console", lambda m: errors.append(m.text)
            if m.type == "error" and "Failed to load resource" not in m.text else None)
    return ctx, page, errors


def _local(url: str, site: str) -> str:
    """The demo's printed link (for its --port) on the test's server."""
    return site + url[url.index("/login"):]


def test_8_the_demo_shows_the_lobby_maps_with_a_scale_bar(demo: Demo, browser: Any, site: str) -> None:
    if not _has_nav():
        assert "navigation: not generated" in demo.first.stdout
        pytest.skip("the nav extra (Open3D, scikit-image) is not usable here")
    nav = demo.data / "nav"
    for name in ("raw", "corrected"):
        for f in ("map.yaml", "map.png", "path.png", "path.json"):
            assert (nav / name / f).is_file(), (name, f)
    assert (nav / "compare.png").is_file() and (nav / "lobby" / "nav_scene.json").is_file()
    assert re.search(r"navigation: lobby sequence, paths \d+\.\d\d m \(raw depth\) and \d+\.\d\d m "
                     r"\(corrected depth\): http://\S+/nav$", demo.first.stdout, re.M), demo.first.stdout
    ctx, page, errors = _page(browser, site)
    try:
        page.goto(_local(demo.links(demo.second)["annotator"], site))
        page.wait_for_url(re.compile(r"/queue"))
        page.click("#appbar a[data-page='nav']")
        page.wait_for_url(re.compile(r"/nav$"))
        page.wait_for_selector("body[data-ready='true']")
        cards = page.locator(".nav-card")
        assert cards.count() == 2 and page.locator("#empty").is_hidden()
        assert page.inner_text("#sequence-name") == "lobby"
        page.wait_for_function("() => [...document.querySelectorAll('.nav-card img')].every((i) => i.complete"
                               " && i.naturalWidth > 0)")
        for i in range(2):
            card = cards.nth(i)
            assert re.fullmatch(r"path \d+\.\d\d m", card.locator(".length").inner_text())
            bar = card.locator(".scale-bar")
            page.wait_for_function("(el) => el.dataset.meters", arg=bar.element_handle())
            meters = float(bar.get_attribute("data-meters"))
            px_per_m = float(bar.get_attribute("data-px-per-meter"))
            info = page.evaluate("async (i) => (await (await fetch('/api/nav')).json()).maps[i]", i)
            width_m = info["size"][0] * info["resolution_m"]
            img_w = card.locator("img").evaluate("(img) => img.clientWidth")
            assert px_per_m == pytest.approx(img_w / width_m, rel=1e-3)
            line_w = card.locator(".scale-line").evaluate("(el) => el.getBoundingClientRect().width")
            assert line_w == pytest.approx(meters * px_per_m, abs=1.0)
            assert 40 <= line_w <= 260 and card.locator(".scale-label").inner_text() == (
                f"{meters:.0f} m" if meters >= 1 else f"{meters:.1f} m")
        shots(page, "8-demo-nav-maps", full_page=True)
        assert not errors, errors
    finally:
        ctx.close()


def test_9_the_demo_keeps_its_users_and_links_across_restarts(demo: Demo, browser: Any, site: str) -> None:
    from app.db import open_database
    from app.services.demo_users import tokens_path
    from app.services.users import list_users
    from app.settings import default_db_url

    first, second = demo.tokens(demo.first), demo.tokens(demo.second)
    assert set(first) == {"annotator", "reviewer", "admin"} and first == second
    path = tokens_path(demo.data)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert f"tokens in {path}" in demo.second.stdout
    db = open_database(default_db_url(demo.data))
    try:
        names = sorted((u.name, u.role) for u in list_users(db))
    finally:
        db.dispose()
    assert names == [("demo-admin", "admin"), ("demo-annotator", "annotator"), ("demo-reviewer", "reviewer")]
    ctx, page, errors = _page(browser, site)
    try:  # the link printed at the first start still signs in after the second
        page.goto(_local(demo.links(demo.first)["reviewer"], site))
        page.wait_for_url(re.compile(r"/queue"))
        page.wait_for_selector("body[data-ready='true']")
        assert page.inner_text("#user-box .user-name") == "demo-reviewer"
        assert not errors, errors
    finally:
        ctx.close()


def test_10_the_demo_prints_a_short_clean_summary(demo: Demo) -> None:
    for run, most in ((demo.first, 8), (demo.second, 7)):
        lines = run.stdout.splitlines()
        assert len(lines) <= most, run.stdout
        for noise in ("\r", "it/s", "sample/s", "%|", "Traceback", "INFO"):
            assert noise not in run.stdout + run.stderr, (noise, run.stdout, run.stderr)
        assert run.stderr.strip() == "", run.stderr
        assert "sign in with one of these links" in run.stdout
        assert re.search(r"^  dataset: +3 samples: 2 annotated, 2 with ground truth, 1 left to annotate$",
                         run.stdout, re.M), run.stdout
    assert demo.first.stdout.startswith("GlassRecon demo: making the demo dataset")
    assert "existing dataset" in demo.second.stdout and "making" not in demo.second.stdout
