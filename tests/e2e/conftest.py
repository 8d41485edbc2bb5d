"""Browser tests: the real app (uvicorn in a thread, 127.0.0.1, ephemeral port) on a small
synthetic dataset, driven by Debian's headless Chromium through Playwright.

Nothing is downloaded: the browser is ``/usr/bin/chromium`` (the tests skip, saying so,
when it is missing). Screenshots go to ``artifacts/screenshots/`` (git-ignored).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from tests.optional import import_or_skip

REPO = Path(__file__).resolve().parents[2]
CHROMIUM = os.environ.get("GLASSRECON_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    "--disable-sync",
]
SCREENSHOTS = REPO / "artifacts" / "screenshots"
VIEWPORT = {"width": 1280, "height": 800}
#: The sample the tests annotate from scratch (its annotation and GT files are removed).
FRESH = "synth_0000"


#: The pytest-xdist group of the tests on the shared :func:`live_server`: they change its
#: dataset and database as they go (a sample annotated by one file is reviewed by a later one), so
#: under ``--dist loadgroup`` they run on one worker, in file order, as they do serially.
LIVE_SERVER_GROUP = "e2e-live-server"


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if "tests/e2e/" in str(item.fspath).replace(os.sep, "/"):
            item.add_marker(pytest.mark.e2e)
            if "live_server" in getattr(item, "fixturenames", ()):
                item.add_marker(pytest.mark.xdist_group(LIVE_SERVER_GROUP))
            else:  # a file's own server and browser start once, on one worker
                item.add_marker(pytest.mark.xdist_group(f"e2e:{item.path.name}"))


@dataclass
class LiveServer:
    url: str
    dataset: Path
    tokens: dict[str, str]
    #: the generator's frame clicks of FRESH: [{"mask_id", "points"}]
    fresh_points: list[dict[str, Any]]
    app: Any = field(repr=False)

    def api(self, method: str, path: str, *, user: str, body: Any = None) -> tuple[int, Any]:
        """A plain HTTP call with the user's Bearer token: (status, JSON body)."""
        import urllib.error
        import urllib.request

        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(self.url + path, data=data, method=method, headers={
            "Authorization": f"Bearer {self.tokens[user]}", "Content-Type": "application/json",
        })
        try:
            with urllib.request.urlopen(req, timeout=30) as resp:
                return resp.status, json.loads(resp.read() or b"null")
        except urllib.error.HTTPError as exc:
            return exc.code, json.loads(exc.read() or b"null")

    def copy_fresh(self, stem: str, *, priors: tuple[str, ...] = ()) -> str:
        """A copy of FRESH's image, depth, mask and intrinsics (and the named priors' maps)
        under the new name ``stem``, without annotation: a sample of the test's own."""
        import shutil

        from glassrecon_core.io import dataset

        src, dst = dataset.sample_paths(self.dataset, FRESH), dataset.sample_paths(self.dataset, stem)
        for a, b in ((src.sensor_depth, dst.sensor_depth), (src.mask, dst.mask),
                     (src.intrinsics, dst.intrinsics)):
            shutil.copyfile(a, b)
        shutil.copyfile(src.rgb, dst.rgb.with_suffix(src.rgb.suffix))
        for prior in priors:
            folder = self.dataset / "priors" / prior
            shutil.copyfile(folder / f"{FRESH}.npy", folder / f"{stem}.npy")
        self.app.state.services.index.refresh()
        return stem



def require_browser() -> None:
    """Skip the calling test (or fixture) unless the browser tests can run here: the
    Python module ``playwright`` importable and Debian's Chromium at :data:`CHROMIUM`."""
    import_or_skip("playwright.sync_api")
    if not Path(CHROMIUM).exists():
        pytest.skip(f"browser tests need Debian's Chromium at {CHROMIUM} (apt-get install chromium); "
                    "no browser is ever downloaded")


def serve(app: Any) -> AbstractContextManager[str]:
    """Serve the ASGI ``app`` (lifespan off) on an ephemeral 127.0.0.1 port in a thread;
    the context yields its base URL and always stops it
    (:func:`app.viewer.testing.serve_in_thread`). The app's database is left open:
    callers that own it dispose of it themselves."""
    from app.viewer.testing import serve_in_thread

    return serve_in_thread(app, lifespan="off")


@contextmanager
def chromium(args: list[str] = CHROMIUM_ARGS) -> Iterator[Any]:
    """Headless Chromium (Debian's, at :data:`CHROMIUM`; never downloaded) launched through
    Playwright's sync API with the command-line ``args``; yields the Browser and closes it.

    Playwright's sync API allows one running instance per thread: keep one open at a time."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=args)
        try:
            yield browser
        finally:
            browser.close()


@pytest.fixture(scope="session")
def live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    require_browser()
    from app.main import create_app
    from app.services.users import add_user
    from app.settings import Settings
    from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

    root = tmp_path_factory.mktemp("e2e") / "dataset"
    write_synthetic_dataset(root, count=3, seed=0, config=SceneConfig(width=640, height=480))
    ann_file = root / "annotations" / f"{FRESH}.json"
    fresh = json.loads(ann_file.read_text())["instances"]
    ann_file.unlink()
    (root / "evaluation_depths" / "depths_npy" / f"{FRESH}.npy").unlink(missing_ok=True)

    app = create_app(Settings(dataset=root, static_dir=REPO / "static"))
    _ensure_pages(app)
    db = app.state.services.db
    tokens = {}
    for name, role in [("ann", "annotator"), ("ann2", "annotator"), ("rev", "reviewer"),
                       ("boss", "admin")]:
        tokens[name] = add_user(db, name, role)[1]

    try:
        with serve(app) as url:
            yield LiveServer(url=url, dataset=root, tokens=tokens, fresh_points=fresh, app=app)
    finally:
        db.dispose()


def _ensure_pages(app: Any) -> None:
    """Include the page routes when the app factory does not (yet)."""
    paths = {getattr(r, "path", "") for r in app.routes}
    if "/queue" in paths or "/{page}" in paths:
        return
    from app.routes.pages import router

    app.include_router(router)


@pytest.fixture(scope="module")
def browser(live_server: LiveServer) -> Iterator[Any]:
    """Chromium for one test module (module scope: Playwright's sync API allows one
    running instance per thread, and other modules here start their own)."""
    with chromium() as b:
        yield b


@pytest.fixture(scope="session")
def screenshot_dir() -> Path:
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    return SCREENSHOTS


class Session:
    """A signed-in browser context (its own cookies) with one page; JS errors collected."""

    def __init__(self, browser: Any, server: LiveServer, user: str | None) -> None:
        self.server = server
        self.context = browser.new_context(viewport=VIEWPORT, base_url=server.url,
                                           device_scale_factor=1)
        self.context.set_default_timeout(15_000)
        if user is not None:
            resp = self.context.request.post(f"{server.url}/api/login",
                                             data={"token": server.tokens[user]})
            assert resp.ok, resp.text()
        self.page = self.context.new_page()
        self.errors: list[str] = []
        self.page.on("pageerror", lambda exc: self.errors.append(f"pageerror: {exc}"))
        self.page.on("console", lambda msg: self.errors.append(f"console.{msg.type}: {msg.text}")
                     if msg.type == "error" else None)

    def close(self) -> None:
        self.context.close()

    def js_errors(self, *, allow: tuple[str, ...] = ()) -> list[str]:
        """Uncaught exceptions and console errors, except failed requests (the tests
        provoke 401, 403, 404 and 409 answers on purpose) and ``allow``ed texts."""
        allowed = ("Failed to load resource", *allow)
        return [e for e in self.errors if not any(a in e for a in allowed)]


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: Any) -> Iterator[Any]:
    outcome: Any = yield
    report = outcome.get_result()
    setattr(item, f"rep_{report.when}", report)


@contextmanager
def failure_evidence(request: pytest.FixtureRequest, folder: Path) -> Iterator[list[tuple[Any, list[str]]]]:
    """For a fixture that makes browser contexts: yields a list to append ``(context, JS
    error log)`` pairs to. On exit, when the test failed, every page of each context is saved
    as ``folder/FAILED-<test>-<n>-<k>.png`` with its log ``FAILED-<test>-<n>.log``; then the
    contexts are closed. The test's old FAILED files are removed first."""
    name = request.node.name
    for old in folder.glob(f"FAILED-{name}-*"):
        old.unlink(missing_ok=True)
    made: list[tuple[Any, list[str]]] = []
    try:
        yield made
    finally:
        rep = getattr(request.node, "rep_call", None)
        failed = rep is not None and rep.failed
        for n, (context, errors) in enumerate(made):
            if failed:
                folder.mkdir(parents=True, exist_ok=True)
                for k, page in enumerate(context.pages):
                    try:
                        page.screenshot(path=str(folder / f"FAILED-{name}-{n}-{k}.png"))
                    except Exception:  # noqa: BLE001 - best effort
                        pass
                (folder / f"FAILED-{name}-{n}.log").write_text("\n".join(errors))
            context.close()


@pytest.fixture
def session(browser: Any, live_server: LiveServer, request: pytest.FixtureRequest
            ) -> Iterator[Callable[[str | None], Session]]:
    """make(user) -> a signed-in :class:`Session` (None: signed out). On failure each
    page is saved as ``artifacts/screenshots/FAILED-<test>-<n>-<k>.png`` with its JS log
    (:func:`failure_evidence`)."""
    with failure_evidence(request, SCREENSHOTS) as made:

        def make(user: str | None) -> Session:
            s = Session(browser, live_server, user)
            made.append((s.context, s.errors))
            return s

        yield make
