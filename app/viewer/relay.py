"""The 3D view on the app's own port: viser's client page and an authenticated
websocket relay at ``/viser``.

Flow (one public port; viser listens on 127.0.0.1 only, see :mod:`app.viewer.server`):

1. ``GET /viser/?token=T`` (or ``/viser/sample/<stem>/?token=T``): the token in the query
   is checked like a Bearer token, stored in the app's login cookie (HttpOnly,
   SameSite=Strict, as ``POST /api/login`` does) and the browser is redirected to the
   same URL without it. With the cookie (or a Bearer header) the page is viser's own
   client, ``viser/client/build/index.html`` (self-contained: scripts, styles and
   WebAssembly are inlined; it loads nothing else).
2. The client derives its websocket URL from the page URL (``ws(s)://HOST/viser`` or
   ``.../viser/sample/<stem>``: query dropped, trailing slash removed) and offers the
   subprotocol ``viser-v<VERSION>``. The browser sends the login cookie with it.
3. ``WS /viser[/sample/<stem>]``: the app's auth middleware closes connections without a
   valid token (cookie, Bearer header or ``?token=``) before they are accepted; the relay
   checks the user again, refuses foreign ``Origin`` headers (cross-site websocket
   hijacking) and anything but viser's subprotocol, then gets a one-time ticket for
   (user, sample), connects upstream to ``ws://127.0.0.1:PORT/ticket/<ticket>`` with the
   same subprotocol and only then accepts the browser with the subprotocol viser chose.
   Not a byte is relayed before all of this has passed.
4. Messages are copied both ways unchanged and one at a time (viser's window of messages
   is one websocket message, several MB for a large point cloud; no size limit upstream,
   so large scenes pass; back-pressure is end to end). Browser -> viser share requests are
   dropped. Either side closing closes the other with the same code.
"""

from __future__ import annotations

import asyncio
import contextlib
import gzip
import logging
from collections.abc import Awaitable, Callable, MutableMapping
from functools import lru_cache
from pathlib import Path
from typing import Any
from urllib.parse import parse_qsl, quote, unquote_plus, urlencode, urlsplit

from fastapi import APIRouter, FastAPI, Request, WebSocket
from fastapi.responses import RedirectResponse, Response
from starlette.websockets import WebSocketDisconnect, WebSocketState

from app.auth import token_of
from app.services.users import UserInfo
from glassrecon_core.alignment.request import AlignRequest, AlignRequestError
from glassrecon_core.errors import DatasetError
from glassrecon_core.io.dataset import validate_stem

from .protocol import BLOCKED_CLIENT_MESSAGES, client_message_type
from .server import ViewerServer

__all__ = [
    "PREFIX",
    "TokenQueryMiddleware",
    "mount_viewer",
    "parse_deep_link",
    "router",
    "viewer_of",
]

log = logging.getLogger("glassrecon.viewer")

PREFIX = "/viser"
_TICKET_TIMEOUT_S = 15.0

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
ASGIApp = Callable[[Scope, Callable[[], Awaitable[Message]], Callable[[Message], Awaitable[None]]],
                   Awaitable[None]]

router = APIRouter(include_in_schema=False)


#: How often an open 3D view re-checks its token (seconds).
REVALIDATE_S = 5.0


def parse_deep_link(query: str) -> tuple[str | None, str | None, AlignRequest | None]:
    """(stem, prior, request) of a deep link's query ``stem=S&prior=P&method=M&seed=..``
    (the request only with a prior). AlignRequestError names a bad request field."""
    q = parse_qsl(query, keep_blank_values=True)
    d = dict(q)
    stem, prior = d.get("stem") or None, d.get("prior") or None
    request = AlignRequest.from_query(q) if prior is not None else None
    return stem, prior, request


def _is_viewer_path(path: str) -> bool:
    return path == PREFIX or path.startswith(PREFIX + "/")


class TokenQueryMiddleware:
    """ASGI middleware, outside the app's auth middleware: on ``/viser`` paths, a
    ``?token=`` in the query counts as ``Authorization: Bearer`` (the viser client
    cannot set headers, and its websocket URL drops the query, so the page turns the
    token into the login cookie; scripts may pass it on the websocket URL)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        if scope["type"] in ("http", "websocket") and _is_viewer_path(scope.get("path", "")):
            token = _query_token(scope)
            headers = list(scope.get("headers", []))
            if token and not any(k == b"authorization" for k, _ in headers):
                scope = dict(scope)
                scope["headers"] = [*headers, (b"authorization", b"Bearer " + token.encode("latin-1"))]
                scope["viewer_token_in_query"] = True
        await self.app(scope, receive, send)


def _query_token(scope: Scope) -> str | None:
    qs = scope.get("query_string", b"").decode("latin-1")
    for part in qs.split("&"):
        # the key must be the literal "token" (not %74oken): what the log filter redacts
        key, _, raw = part.partition("=")
        if key != "token":
            continue
        v = unquote_plus(raw).strip()
        if v and len(v) <= 256 and v.isascii():
            return v
    return None


def viewer_of(app: Any) -> ViewerServer:
    """The app's :class:`ViewerServer` (built by create_app, mounted by :func:`mount_viewer`)."""
    viewer = getattr(app.state, "viewer", None)
    if not isinstance(viewer, ViewerServer):
        raise RuntimeError("the 3D view is not mounted: create_app mounts it when viewer_enabled")
    return viewer


def mount_viewer(app: FastAPI, viewer: ViewerServer) -> ViewerServer:
    """Add the 3D view ``viewer`` to an app made by ``app.main.create_app`` (which builds
    it over the app's services and calls this): the ``/viser`` routes, the ``?token=``
    middleware, and ``app.state.viewer``. The viser server starts on first use; the app's
    services stop it when the app shuts down (``Services.viewer``,
    :meth:`~app.services.Services.shutdown`). Call before the app starts serving."""
    app.state.viewer = viewer
    # First in line: the app's pages router has a catch-all ``/{name}`` that would
    # answer ``/viser`` itself.
    n = len(app.router.routes)
    app.include_router(router)
    mine = app.router.routes[n:]
    del app.router.routes[n:]
    app.router.routes[0:0] = mine
    app.add_middleware(TokenQueryMiddleware)
    return viewer


# ---------------------------------------------------------------------- the page


@lru_cache(maxsize=1)
def _client_page() -> tuple[bytes, bytes]:
    """viser's client page, plain and gzipped."""
    import viser

    path = Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"
    data = path.read_bytes()
    return data, gzip.compress(data, compresslevel=6)


def _page_response(request: Request) -> Response:
    if request.scope.get("viewer_token_in_query") and (
        request.headers.get("sec-fetch-site", "none") == "cross-site"
    ):
        # a link on another site must not sign this browser into the link's account
        # (login CSRF); opened directly (typed, pasted, from a terminal) it works
        return Response("Open this sign-in link directly (paste it into the address bar), "
                        "not from another site.", status_code=403, media_type="text/plain")
    if request.scope.get("viewer_token_in_query"):
        # The token worked (the auth middleware let us through): keep it in the login
        # cookie and take it out of the address bar.
        return _cookie_redirect(request)
    plain, packed = _client_page()
    use_gzip = "gzip" in request.headers.get("accept-encoding", "")
    headers = {"Cache-Control": "private, no-cache", "Vary": "Accept-Encoding"}
    if use_gzip:
        headers["Content-Encoding"] = "gzip"
    return Response(packed if use_gzip else plain, media_type="text/html; charset=utf-8",
                    headers=headers)


def _cookie_redirect(request: Request) -> Response:
    st = request.app.state.services.settings
    token = _query_token(request.scope) or ""
    rest = [(k, v) for k, v in parse_qsl(request.url.query, keep_blank_values=True) if k != "token"]
    target = request.url.path + (f"?{urlencode(rest)}" if rest else "")
    resp = RedirectResponse(target, status_code=303)
    resp.set_cookie(st.cookie_name, token, max_age=st.cookie_max_age_s, httponly=True,
                    samesite="strict", secure=st.cookie_secure, path="/")
    return resp


def _user(scope: Scope) -> UserInfo | None:
    user = scope.get("state", {}).get("user")
    return user if isinstance(user, UserInfo) else None


def _checked_stem(stem: str) -> str | None:
    try:
        return validate_stem(stem)
    except DatasetError:
        return None


_REQUEST_PARAMS = ("method", "space", "seed", "use_mask")


def _deep_link(request: Request) -> Response | None:
    """``/viser/?stem=S[&prior=P&method=M&space=..&seed=..&use_mask=..&opt.NAME=..]`` ->
    the path form ``/viser/sample/S/[P/REQUEST/]`` with the whole alignment request in
    one segment (viser's client drops the query when it opens its websocket; the path
    survives). Other parameters (``token``) stay in the query."""
    try:
        stem, prior, req = parse_deep_link(request.url.query)
    except AlignRequestError as exc:
        return Response(f"invalid alignment request in this link: {exc}", status_code=422,
                        media_type="text/plain")
    if not stem:
        return None
    path = f"{PREFIX}/sample/{quote(stem, safe='')}/"
    if prior is not None and req is not None:
        path += f"{quote(prior, safe='')}/{req.query_string()}/"
    rest = [(k, v) for k, v in parse_qsl(request.url.query, keep_blank_values=True)
            if k not in ("stem", "prior", *_REQUEST_PARAMS) and not k.startswith("opt.")]
    return RedirectResponse(path + (f"?{urlencode(rest)}" if rest else ""), status_code=303)


def _path_request(segment: str) -> AlignRequest | str:
    """The request of a path segment, or why it is not one."""
    try:
        return AlignRequest.from_path(segment)
    except AlignRequestError as exc:
        return str(exc)


@router.get(PREFIX)
def viewer_root(request: Request) -> Response:
    query = request.url.query
    return RedirectResponse(f"{PREFIX}/" + (f"?{query}" if query else ""), status_code=307)


@router.get(PREFIX + "/")
def viewer_page(request: Request) -> Response:
    """viser's client page (the first sample); ``?stem=&prior=&method=&seed=&use_mask=``
    deep links."""
    return _deep_link(request) or _page_response(request)


@router.get(PREFIX + "/sample/{stem}")
@router.get(PREFIX + "/sample/{stem}/")
def viewer_sample_page(request: Request, stem: str) -> Response:
    """viser's client page opening sample ``stem``."""
    ok = _checked_stem(stem)
    if ok is None or viewer_of(request.app).backend.sample_info(ok) is None:
        return Response(f"no sample named {stem!r}", status_code=404, media_type="text/plain")
    return _page_response(request)


@router.get(PREFIX + "/sample/{stem}/{prior}/{align}")
@router.get(PREFIX + "/sample/{stem}/{prior}/{align}/")
def viewer_aligned_page(request: Request, stem: str, prior: str, align: str) -> Response:
    """viser's client page opening sample ``stem`` with prior ``prior`` switched on,
    aligned as the request in segment ``align`` says (or a bare method name)."""
    req = _path_request(align)
    if isinstance(req, str):
        return Response(f"invalid alignment request: {req}", status_code=404,
                        media_type="text/plain")
    return viewer_sample_page(request, stem)


# ------------------------------------------------------------------------- relay


def _origin_ok(websocket: WebSocket) -> bool:
    """No Origin (not a browser), or the Origin's host:port is the Host we answer on."""
    origin = websocket.headers.get("origin")
    if origin is None:
        return True
    host = websocket.headers.get("host", "")
    try:
        parts = urlsplit(origin)
    except ValueError:
        return False
    return parts.scheme in ("http", "https") and parts.netloc.lower() == host.lower()


@router.websocket(PREFIX)
async def relay_root(websocket: WebSocket) -> None:
    await relay(websocket, None)


@router.websocket(PREFIX + "/sample/{stem}")
async def relay_sample(websocket: WebSocket, stem: str) -> None:
    ok = _checked_stem(stem)
    if ok is None:
        await websocket.close(code=1008, reason="invalid sample name")
        return
    await relay(websocket, ok)


@router.websocket(PREFIX + "/sample/{stem}/{prior}/{align}")
async def relay_aligned(websocket: WebSocket, stem: str, prior: str, align: str) -> None:
    ok = _checked_stem(stem)
    req = _path_request(align)
    if ok is None or isinstance(req, str):
        await websocket.close(code=1008, reason="invalid sample or alignment request")
        return
    await relay(websocket, ok, prior=prior, request=req)


async def relay(websocket: WebSocket, stem: str | None, *, prior: str | None = None,
                request: AlignRequest | None = None) -> None:
    """Relay one browser websocket to viser (module docstring, steps 3 and 4)."""
    user = _user(websocket.scope)
    if user is None:  # the auth middleware closes these first; never relay without a user
        await websocket.close(code=1008, reason="not signed in")
        return
    if not _origin_ok(websocket):
        log.warning("3D view: refused websocket of %s from origin %s", user.name,
                    websocket.headers.get("origin"))
        await websocket.close(code=1008, reason="cross-origin websocket refused")
        return
    offered = [p for p in websocket.scope.get("subprotocols", []) if p.startswith("viser-v")]
    if not offered:
        await websocket.close(code=1002, reason="viser subprotocol required")
        return
    viewer = viewer_of(websocket.app)
    await asyncio.to_thread(viewer.start)
    ticket = viewer.issue_ticket(user, stem, prior=prior, request=request)

    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed, InvalidHandshake

    try:
        upstream = await connect(
            viewer.upstream_url(ticket), subprotocols=[offered[0]],  # type: ignore[list-item]
            max_size=None, compression=None, open_timeout=_TICKET_TIMEOUT_S,
            ping_interval=None, proxy=None,
        )
    except (OSError, InvalidHandshake, TimeoutError) as exc:
        log.error("3D view: viser is not reachable: %s", exc)
        await websocket.close(code=1011, reason="3D view unavailable")
        return
    auth = websocket.app.state.services.auth
    token = token_of(list(websocket.scope.get("headers", [])), auth.cookie_name)

    async def still_signed_in() -> bool:
        """The token still names an active user (disabled users and rotated tokens end
        an open 3D view within REVALIDATE_S, not at its next review press)."""
        return token is not None and await asyncio.to_thread(auth.resolve, token) is not None

    revoked = False
    try:
        await websocket.accept(subprotocol=upstream.subprotocol)
        revoked = await _pump(websocket, upstream, ConnectionClosed, still_signed_in)
    finally:
        await upstream.close()
        if (websocket.client_state == WebSocketState.CONNECTED
                and websocket.application_state == WebSocketState.CONNECTED):
            with contextlib.suppress(Exception):
                if revoked:
                    log.info("3D view: closed the view of %s (signed out or disabled)", user.name)
                    await websocket.close(code=1008, reason="signed out")
                else:
                    code = upstream.close_code or 1000
                    await websocket.close(code=code if code != 1006 else 1011,
                                          reason=(upstream.close_reason or "")[:120])


async def _pump(websocket: WebSocket, upstream: Any, closed: type[Exception],
                still_signed_in: Callable[[], Awaitable[bool]] | None = None) -> bool:
    """Copy messages both ways until either side closes. Returns True when it stopped
    because ``still_signed_in`` said no (checked every REVALIDATE_S seconds)."""
    revoked = False

    async def watch() -> None:
        nonlocal revoked
        while True:
            await asyncio.sleep(REVALIDATE_S)
            if still_signed_in is not None and not await still_signed_in():
                revoked = True
                return

    async def down_to_up() -> None:
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                return
            data = message.get("bytes")
            if data is not None:
                if client_message_type(data) in BLOCKED_CLIENT_MESSAGES:
                    log.warning("3D view: dropped a share request (sharing is off)")
                    continue
                await upstream.send(data)
            elif message.get("text") is not None:
                await upstream.send(message["text"])

    async def up_to_down() -> None:
        with contextlib.suppress(closed):
            async for data in upstream:
                if isinstance(data, bytes):
                    await websocket.send_bytes(data)
                else:
                    await websocket.send_text(data)

    tasks = [asyncio.create_task(down_to_up()), asyncio.create_task(up_to_down())]
    if still_signed_in is not None:
        tasks.append(asyncio.create_task(watch()))
    try:
        done, pending = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        for t in done:
            exc = t.exception()
            if exc is not None and not isinstance(exc, WebSocketDisconnect | closed):
                raise exc
    finally:
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
    return revoked
