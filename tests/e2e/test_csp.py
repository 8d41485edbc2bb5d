"""Every page works under the Content-Security-Policy: no violation reported in Chromium
(``securitypolicyviolation`` events and console messages), and each page still renders."""

from __future__ import annotations

from typing import Any

import pytest

from tests.e2e.conftest import FRESH, LiveServer, Session

pytestmark = pytest.mark.e2e

#: Reported by the page itself, before any of its scripts run.
_LISTEN = """
window.__csp = [];
document.addEventListener("securitypolicyviolation", (e) => {
  window.__csp.push(`${e.violatedDirective} blocked ${e.blockedURI || "inline"} `
    + `(${e.sourceFile || ""}:${e.lineNumber || 0})`);
}, true);
"""

#: (path, user, selector that shows the page rendered)
PAGES = [
    ("/login", None, "#login-form"),
    ("/", "ann", "body[data-ready='true']"),
    ("/queue", "ann", "body[data-ready='true']"),
    (f"/annotate/{FRESH}", "ann", "body[data-ready='true']"),
    ("/review/synth_0001", "rev", "body[data-ready='true']"),
    ("/compare/synth_0001", "ann", "#methods"),
    ("/benchmark", "ann", "#prior"),
    ("/nav", "ann", "main"),
    ("/docs", "ann", ".swagger-ui .info .title"),
    ("/docs#/samples/sample_detail_api_samples__stem__get", "ann", ".opblock-summary"),
]


def _violations(s: Session) -> list[str]:
    found = list(s.page.evaluate("() => window.__csp || []"))
    found += [e for e in s.errors if "Content Security Policy" in e or "Refused to" in e]
    return found


def _open(session: Any, user: str | None) -> Session:
    s: Session = session(user)
    s.context.add_init_script(_LISTEN)
    return s


@pytest.mark.parametrize(("path", "user", "ready"), PAGES)
def test_page_renders_without_csp_violations(session: Any, live_server: LiveServer, path: str,
                                             user: str | None, ready: str) -> None:
    s = _open(session, user)
    resp = s.page.goto(path)
    assert resp is not None and resp.ok, path
    assert "script-src 'self'" in resp.headers["content-security-policy"]
    s.page.wait_for_selector(ready, state="attached")
    s.page.wait_for_load_state("networkidle")
    assert not _violations(s), (path, _violations(s))
    assert not s.js_errors(), (path, s.js_errors())


def test_docs_lists_the_operations_and_loads_the_schema(session: Any, live_server: LiveServer) -> None:
    s = _open(session, "ann")
    s.page.goto("/docs")
    s.page.wait_for_selector(".opblock-tag-section")
    assert s.page.locator(".opblock").count() >= 30
    assert s.page.locator("text=ErrorOut").count() >= 1
    assert not _violations(s) and not s.js_errors()


def test_an_inline_script_would_be_reported(session: Any, live_server: LiveServer) -> None:
    """The listener works: a script injected into the page is blocked and reported."""
    s = _open(session, "ann")
    s.page.goto("/queue")
    s.page.wait_for_selector("body[data-ready='true']")
    s.page.evaluate("""() => { const e = document.createElement("script");
        e.textContent = "window.__ran = 1"; document.head.appendChild(e); }""")
    s.page.wait_for_function("() => window.__csp.length > 0")
    assert s.page.evaluate("() => window.__ran") is None
    assert "script-src" in _violations(s)[0]


def test_viewer_page_runs_its_inline_client_under_its_policy(session: Any,
                                                            live_server: LiveServer) -> None:
    s = _open(session, "ann")
    resp = s.page.goto(f"/viser/sample/{FRESH}/")
    assert resp is not None and resp.ok
    assert "'wasm-unsafe-eval'" in resp.headers["content-security-policy"]
    # viser's loader unpacks (WebAssembly) and injects its script: React fills #root
    s.page.wait_for_function("() => document.querySelector('#root').children.length > 0",
                             timeout=30_000)
    s.page.wait_for_timeout(1500)
    assert not _violations(s), _violations(s)


def test_built_in_login_page_runs_under_its_own_policy(browser: Any, live_server: LiveServer,
                                                       tmp_path: Any) -> None:
    """Without static pages the login placeholder is served; its inline script and style
    are allowed by hash, nothing else."""
    from app.main import create_app
    from app.services.users import add_user
    from app.viewer.testing import serve_in_thread

    empty = tmp_path / "no-pages"
    empty.mkdir()
    app = create_app(dataset=live_server.dataset, static_dir=empty, db_url=f"sqlite:///{tmp_path}/x.db",
                     viewer_enabled=False, index_masks_at_startup=False)
    token = add_user(app.state.services.db, "placeholder-user", "annotator")[1]
    ctx = browser.new_context()
    try:
        with serve_in_thread(app) as url:
            page = ctx.new_page()
            page.add_init_script(_LISTEN)
            resp = page.goto(f"{url}/login")
            assert resp is not None and "'sha256-" in resp.headers["content-security-policy"]
            page.fill("#t", token)
            page.click("button")
            page.wait_for_selector("#m a[href='/docs']")
            assert page.evaluate("() => window.__csp") == []
            assert page.evaluate("() => getComputedStyle(document.body).maxWidth") != "none"
    finally:
        ctx.close()
        app.state.services.db.dispose()
