"""Browser tests: the real app (uvicorn in a thread, 127.0.0.1, ephemeral port) on a small
synthetic dataset, driven by Debian's headless Chromium through Playwright.

Nothing is downloaded: the browser is ``/usr/bin/chromium`` (the tests skip, saying so,
when it is missing). Screenshots go to ``artifacts/screenshots/`` (git-ignored).

Shared here: the servers (:class:`LiveServer`, :func:`served`, :class:`DatasetServer`), the
browser and its signed-in contexts (:class:`Tab`, :class:`Session`); the page actions
(ready, click a pixel, select, wait for the autosave, screenshots) are in
:mod:`tests.e2e.helpers`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator, Mapping
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal, Protocol, TypeVar

import pytest

from tests.e2e.helpers import VIEWPORT, ready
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


def http_json(url: str, method: str, *, token: str, body: Any = None,
              timeout: float = 60.0) -> tuple[int, Any]:
    """A plain HTTP call to ``url`` with the Bearer ``token`` and the JSON ``body`` (None: no
    body): (HTTP status, JSON answer; None for an empty one). Error statuses are returned,
    not raised; ``timeout`` in seconds."""
    import urllib.error
    import urllib.request

    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, method=method, headers={
        "Authorization": f"Bearer {token}", "Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as resp:
            return resp.status, json.loads(resp.read() or b"null")
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read() or b"null")


class ServedApp:
    """What every served app of these tests offers (:class:`LiveServer` and the modules'
    own servers, dataclasses with these fields): its base ``url``, the users' API ``tokens``
    ({name: token}) and the ASGI ``app``."""

    url: str
    tokens: dict[str, str]
    app: Any
    #: seconds :meth:`api` waits for an answer
    api_timeout_s: ClassVar[float] = 60.0

    def api(self, method: str, path: str, *, user: str, body: Any = None) -> tuple[int, Any]:
        """A plain HTTP call with the user's Bearer token: (status, JSON body)."""
        return http_json(self.url + path, method, token=self.tokens[user], body=body,
                         timeout=self.api_timeout_s)

    def set_status(self, status: str, *stems: str) -> None:
        """Give samples (all of them when no ``stems``) a workflow status directly in the
        database (test setup)."""
        import sqlalchemy as sa

        from app.models import Sample

        with self.app.state.services.db.write() as s:
            q = sa.update(Sample).values(status=status)
            if stems:
                q = q.where(Sample.stem.in_(stems))
            s.execute(q)


@dataclass
class DatasetServer(ServedApp):
    """A test module's own served app on its dataset folder ``root``."""

    url: str
    root: Path
    tokens: dict[str, str]
    app: Any


@dataclass
class LiveServer(ServedApp):
    url: str
    dataset: Path
    tokens: dict[str, str]
    #: the generator's frame clicks of FRESH: [{"mask_id", "points"}]
    fresh_points: list[dict[str, Any]]
    app: Any = field(repr=False)
    api_timeout_s: ClassVar[float] = 30.0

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


def frame_clicks(root: Path, stem: str) -> list[dict[str, Any]]:
    """The frame clicks of ``stem``'s annotation file in the dataset ``root``:
    [{"mask_id": int, "points": [[u, v] int pixels]}], one per instance."""
    ann = root / "annotations" / f"{stem}.json"
    return [{"mask_id": int(i["mask_id"]), "points": [[int(u), int(v)] for u, v in i["points"]]}
            for i in json.loads(ann.read_text())["instances"]]


def unlabel(root: Path, stem: str) -> None:
    """Remove ``stem``'s annotation file (it must exist) and its GT depth (if any) from the
    dataset ``root``: a sample left for the annotator."""
    (root / "annotations" / f"{stem}.json").unlink()
    (root / "evaluation_depths" / "depths_npy" / f"{stem}.npy").unlink(missing_ok=True)


def app_on(root: Path, **settings: Any) -> Any:
    """The app (``create_app``) on the dataset ``root`` with the repository's static folder
    and the other :class:`app.settings.Settings` fields given."""
    from app.main import create_app
    from app.settings import Settings

    return create_app(Settings(dataset=root, static_dir=REPO / "static", **settings))


@contextmanager
def served(app: Any, users: Mapping[str, str], *,
           lifespan: Literal["on", "off"] = "off") -> Iterator[tuple[str, dict[str, str]]]:
    """Add ``users`` ({name: role}) to the ``app``'s database and serve it in a thread
    (:func:`app.viewer.testing.serve_in_thread`, ``lifespan`` as given): yields (base URL,
    {name: API token}); then stops the server and disposes of the database."""
    from app.services.users import add_user
    from app.viewer.testing import serve_in_thread

    db = app.state.services.db
    try:
        tokens = {name: add_user(db, name, role)[1] for name, role in users.items()}
        with serve_in_thread(app, lifespan=lifespan) as url:
            yield url, tokens
    finally:
        db.dispose()


@contextmanager
def serve_dataset(root: Path, users: Mapping[str, str], *,
                  fresh_points: list[dict[str, Any]] | None = None) -> Iterator[LiveServer]:
    """The app with its pages on the dataset ``root``, served with ``users`` ({name: role})
    as a :class:`LiveServer` (``fresh_points``: FRESH's frame clicks, or none)."""
    app = app_on(root)
    _ensure_pages(app)
    with served(app, users) as (url, tokens):
        yield LiveServer(url=url, dataset=root, tokens=tokens, fresh_points=fresh_points or [], app=app)


@pytest.fixture(scope="session")
def live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    require_browser()
    from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

    root = tmp_path_factory.mktemp("e2e") / "dataset"
    write_synthetic_dataset(root, count=3, seed=0, config=SceneConfig(width=640, height=480))
    fresh = json.loads((root / "annotations" / f"{FRESH}.json").read_text())["instances"]
    unlabel(root, FRESH)
    users = {"ann": "annotator", "ann2": "annotator", "rev": "reviewer", "boss": "admin"}
    with serve_dataset(root, users, fresh_points=fresh) as server:
        yield server


def _ensure_pages(app: Any) -> None:
    """Include the page routes when the app factory does not (yet)."""
    paths = {getattr(r, "path", "") for r in app.routes}
    if "/queue" in paths or "/{page}" in paths:
        return
    from app.routes.pages import router

    app.include_router(router)


def open_browser(folder: Path, args: list[str] = CHROMIUM_ARGS) -> Iterator[Any]:
    """For a module's ``browser`` fixture (``yield from open_browser(...)``): makes the
    screenshot ``folder``, then yields a :func:`chromium` Browser launched with ``args``
    and closes it."""
    folder.mkdir(parents=True, exist_ok=True)
    with chromium(args) as b:
        yield b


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


class Tab:
    """A browser context of its own (its own cookies) on ``server`` at ``viewport`` (CSS px),
    signed in as ``user`` (None: signed out), with one page; actions time out after
    ``timeout_ms``. ``errors`` collects every page's uncaught exceptions and, with
    ``console``, its console errors except failed requests; with ``dialogs`` the native
    dialogs ("Leave site?" is a beforeunload one) are accepted and noted in ``dialogs``
    (without, Playwright dismisses them)."""

    def __init__(self, browser: Any, server: ServedApp, user: str | None, *,
                 viewport: dict[str, int] = VIEWPORT, timeout_ms: float = 20_000,
                 console: bool = True, dialogs: bool = False) -> None:
        self.context = browser.new_context(viewport=viewport, base_url=server.url, device_scale_factor=1)
        self.context.set_default_timeout(timeout_ms)
        if user is not None:
            login = self.context.request.post(f"{server.url}/api/login", data={"token": server.tokens[user]})
            assert login.ok, login.text()
        self.errors: list[str] = []
        self.dialogs: list[str] = []
        self._console, self._dialogs = console, dialogs
        self.page = self.new_page()

    def new_page(self) -> Any:
        """One more page of this context, its errors (and dialogs) collected as above."""
        page = self.context.new_page()
        page.on("pageerror", lambda exc: self.errors.append(f"pageerror: {exc}"))
        if self._console:
            page.on("console", lambda m: self.errors.append(f"console: {m.text}")
                    if m.type == "error" and "Failed to load resource" not in m.text else None)
        if self._dialogs:
            page.on("dialog", self._on_dialog)
        return page

    def open(self, path: str) -> Any:
        """Go to ``path`` (relative to the server) on the first page and wait until it is
        ready (:func:`ready`); that page."""
        self.page.goto(path)
        ready(self.page)
        return self.page

    def _on_dialog(self, d: Any) -> None:
        self.dialogs.append(f"{d.type}: {d.message}")
        d.accept()

    def close(self) -> None:
        self.context.close()


class Session(Tab):
    """A signed-in browser context (its own cookies) with one page on the :class:`LiveServer`;
    JS errors collected, failed requests among them (:meth:`js_errors` leaves those out)."""

    def __init__(self, browser: Any, server: LiveServer, user: str | None) -> None:
        self.server = server
        super().__init__(browser, server, user, timeout_ms=15_000, console=False)
        self.page.on("console", lambda msg: self.errors.append(f"console.{msg.type}: {msg.text}")
                     if msg.type == "error" else None)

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


class _Opened(Protocol):
    context: Any
    errors: list[str]


_TabT = TypeVar("_TabT", bound=_Opened)


@contextmanager
def evidence_tabs(request: pytest.FixtureRequest, folder: Path,
                  open_tab: Callable[[str | None], _TabT]) -> Iterator[Callable[[str | None], _TabT]]:
    """For a fixture: yields make(user) -> ``open_tab(user)`` (a :class:`Tab` or the like),
    each kept for :func:`failure_evidence` in ``folder`` (saved when the test failed) and
    closed at the end."""
    with failure_evidence(request, folder) as made:

        def make(user: str | None) -> _TabT:
            t = open_tab(user)
            made.append((t.context, t.errors))
            return t

        yield make


@pytest.fixture
def session(browser: Any, live_server: LiveServer, request: pytest.FixtureRequest
            ) -> Iterator[Callable[[str | None], Session]]:
    """make(user) -> a signed-in :class:`Session` (None: signed out). On failure each
    page is saved as ``artifacts/screenshots/FAILED-<test>-<n>-<k>.png`` with its JS log
    (:func:`failure_evidence`)."""
    with evidence_tabs(request, SCREENSHOTS, lambda user: Session(browser, live_server, user)) as make:
        yield make
