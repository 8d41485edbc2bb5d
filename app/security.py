"""Security headers on every answer: a Content-Security-Policy, nosniff, no referrer, no
framing by other sites.

The pages (``static/*.html``, ``/docs``) load scripts and styles only from this origin:
``script-src 'self'`` (no inline script, no eval), ``style-src 'self'`` (no ``<style>``
element), ``connect-src 'self'`` (fetch only to this server, so an injected script could
not send data elsewhere), ``frame-ancestors 'self'``. Style *attributes* are allowed
(``style-src-attr 'unsafe-inline'``): the pages colour swatches and bars with them; they
can neither run script nor load anything from elsewhere (``img-src``).

The 3D view (``/viser``) is viser's own client: one self-contained HTML file whose loader
unpacks its script and styles into inline ``<script>``/``<style>`` elements and compiles
WebAssembly, whose Emscripten bindings build functions with ``Function(...)``. Its policy
allows inline script and style, ``'unsafe-eval'`` and ``'wasm-unsafe-eval'``, and still
nothing from another origin (``connect-src 'self'`` covers its websocket): a script that
got in could not send anything elsewhere. The page takes nothing from the request.
"""

from __future__ import annotations

import base64
import hashlib
import re
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

__all__ = ["PAGE_POLICY", "VIEWER_POLICY", "SecurityHeadersMiddleware", "inline_policy", "policy_for"]

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

#: The policy of the app's pages and API answers.
PAGE_POLICY = "; ".join([
    "default-src 'self'",
    "script-src 'self'",
    "style-src 'self'",
    "style-src-attr 'unsafe-inline'",
    "img-src 'self' data: blob:",
    "font-src 'self' data:",
    "connect-src 'self'",
    "worker-src 'self'",
    "object-src 'none'",
    "base-uri 'none'",
    "form-action 'self'",
    "frame-ancestors 'self'",
])

#: The policy of the 3D view's page (viser's client; see the module docstring).
VIEWER_POLICY = "; ".join([
    "default-src 'self'",
    "script-src 'self' 'unsafe-inline' 'unsafe-eval' 'wasm-unsafe-eval' blob:",
    "style-src 'self' 'unsafe-inline'",
    "img-src 'self' data: blob:",
    "font-src 'self' data:",
    "connect-src 'self' data: blob:",
    "worker-src 'self' blob:",
    "object-src 'none'",
    "base-uri 'none'",
    "form-action 'none'",
    "frame-ancestors 'self'",
])

_OTHER_HEADERS = [
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
    (b"x-frame-options", b"SAMEORIGIN"),
]


def policy_for(path: str) -> str:
    """The Content-Security-Policy of the answer to ``path``."""
    return VIEWER_POLICY if path == "/viser" or path.startswith("/viser/") else PAGE_POLICY


_INLINE = re.compile(r"<(script|style)(?:\s[^>]*)?>(.*?)</\1>", re.S | re.I)


def inline_policy(html: str) -> str:
    """:data:`PAGE_POLICY` that also allows exactly the inline ``<script>`` and ``<style>``
    elements of the fixed page ``html`` (by their SHA-256), for a built-in page that cannot
    load files (the login placeholder). Send it as the page's own header: the middleware
    keeps a policy that is already there."""
    hashes: dict[str, list[str]] = {"script": [], "style": []}
    for kind, body in _INLINE.findall(html):
        digest = base64.b64encode(hashlib.sha256(body.encode()).digest()).decode()
        hashes[kind.lower()].append(f"'sha256-{digest}'")
    out = []
    for part in PAGE_POLICY.split("; "):
        name = part.split()[0]
        if name == "script-src" and hashes["script"]:
            part = " ".join([part, *hashes["script"]])
        elif name == "style-src" and hashes["style"]:
            part = " ".join([part, *hashes["style"]])
        out.append(part)
    return "; ".join(out)


class SecurityHeadersMiddleware:
    """ASGI middleware adding the headers above to every HTTP answer that lacks them
    (outermost, so the auth middleware's own 401 and 413 answers get them too)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        csp = policy_for(scope.get("path", "")).encode()

        async def wrapped(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                have = {k.lower() for k, _ in headers}
                for name, value in [(b"content-security-policy", csp), *_OTHER_HEADERS]:
                    if name not in have:
                        headers.append((name, value))
                message["headers"] = headers
            await send(message)

        await self.app(scope, receive, wrapped)
