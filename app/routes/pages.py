"""Browser pages. ``/`` and ``/login`` are public (the login page); ``/NAME`` serves
``static/NAME.html`` to signed-in users, so a new page needs no new route. ``/static``
(the pages' scripts and styles, no data) is mounted by create_app.

Until ``static/login.html`` exists, a minimal built-in login page is served. The login
page reads a token from ``?token=`` or ``#token=``, posts it to ``/api/login`` (which
sets the cookie) and removes it from the address bar.
"""

from __future__ import annotations

import re
from pathlib import Path as FsPath
from typing import Annotated

from fastapi import APIRouter, Path, Request
from fastapi.responses import FileResponse, HTMLResponse, Response

from app.deps import ServicesDep
from app.errors import NotFound
from app.security import inline_policy
from glassrecon_core.io.dataset import validate_stem

__all__ = ["LOGIN_PLACEHOLDER", "router"]

router = APIRouter(include_in_schema=False)
_PAGE_RE = re.compile(r"[a-z][a-z0-9_-]{0,40}")  # fullmatch

LOGIN_PLACEHOLDER = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>GlassRecon: sign in</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>body{font:16px system-ui,sans-serif;max-width:36em;margin:4em auto;padding:0 1em}
input{width:100%;font:inherit;padding:.4em}button{font:inherit;margin-top:.6em}</style>
</head><body>
<h1>GlassRecon</h1>
<form id="f"><label for="t">API token</label><input id="t" autocomplete="off">
<button>Sign in</button></form><p id="m" role="status"></p>
<script type="module">
const m = document.getElementById("m");
async function signIn(token) {
  const r = await fetch("/api/login", {method: "POST",
    headers: {"Content-Type": "application/json"}, body: JSON.stringify({token})});
  const body = await r.json().catch(() => ({}));
  if (!r.ok) { m.textContent = body.detail || ("sign-in failed: " + r.status); return; }
  m.innerHTML = "";
  m.append(`Signed in as ${body.name} (${body.role}). `);
  const a = document.createElement("a"); a.href = "/docs"; a.textContent = "API documentation";
  m.append(a);
}
const url = new URL(location.href);
const token = url.searchParams.get("token") ||
  new URLSearchParams(url.hash.slice(1)).get("token");
if (token) { history.replaceState(null, "", "/login"); signIn(token); }
document.getElementById("f").addEventListener("submit", (e) => {
  e.preventDefault(); signIn(document.getElementById("t").value.trim()); });
</script></body></html>
"""


_PLACEHOLDER_CSP = inline_policy(LOGIN_PLACEHOLDER)  # its inline script and style, no others


def _page(services: ServicesDep, name: str) -> FsPath | None:
    static = services.settings.resolved_static_dir()
    if static is None:
        return None
    p = static / f"{name}.html"
    return p if p.is_file() else None


def _login(services: ServicesDep) -> Response:
    page = _page(services, "login")
    if page is not None:
        return FileResponse(page, media_type="text/html")
    return HTMLResponse(LOGIN_PLACEHOLDER, headers={"Content-Security-Policy": _PLACEHOLDER_CSP})


@router.get("/")
def index(request: Request, services: ServicesDep) -> Response:
    """The start page for signed-in users (``static/index.html``), else the login page."""
    page = _page(services, "index")
    if page is not None and getattr(request.state, "user", None) is not None:
        return FileResponse(page, media_type="text/html")
    return _login(services)


@router.get("/login")
def login_page(services: ServicesDep) -> Response:
    return _login(services)


def _sample_page(page: str, stem: str, services: ServicesDep) -> Response:
    p = _page(services, page)
    if p is None:
        raise NotFound(f"no page {page!r}")
    validate_stem(stem)
    return FileResponse(p, media_type="text/html")


StemSegment = Annotated[str, Path(max_length=200)]


@router.get("/annotate/{stem}")
def annotate_page(stem: StemSegment, services: ServicesDep) -> Response:
    """The annotation page of one sample (signed-in users only: the middleware checks)."""
    return _sample_page("annotate", stem, services)


@router.get("/review/{stem}")
def review_page(stem: StemSegment, services: ServicesDep) -> Response:
    """The review page of one sample."""
    return _sample_page("review", stem, services)


@router.get("/compare/{stem}")
def compare_page(stem: StemSegment, services: ServicesDep) -> Response:
    """The alignment comparison page of one sample."""
    return _sample_page("compare", stem, services)


@router.get("/{page}")
def page(page: Annotated[str, Path(max_length=64)], services: ServicesDep) -> Response:
    """``static/<page>.html`` (signed-in users only: the middleware checks)."""
    p = _page(services, page) if _PAGE_RE.fullmatch(page) else None
    if p is None:
        raise NotFound(f"no page {page!r}")
    return FileResponse(p, media_type="text/html")
