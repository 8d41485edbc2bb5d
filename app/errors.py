"""Errors of the web layer and their HTTP form.

Services raise these (or a :class:`~glassrecon_core.errors.GlassReconError` from the core);
:func:`install_error_handlers` maps them to JSON responses ``{"detail": "...", ...}``:

=====================================  ======
InvalidInput, GlassReconError, bad body  422 (``field`` names the offending field)
Unauthorized                             401
Forbidden                                403
NotFound                                 404
Conflict (stale version, wrong state)    409 (with ``current_version`` and more)
PayloadTooLarge                          413
=====================================  ======

``detail`` is always one readable string (the pages show it as is). Anything else is a
bug: it is logged with its traceback and answered 500 without internals.
"""

from __future__ import annotations

import logging
import re
import sys
from collections.abc import Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import DataError
from starlette.exceptions import HTTPException as StarletteHTTPException

from glassrecon_core.errors import GlassReconError

__all__ = [
    "AppError",
    "allowed_methods",
    "Conflict",
    "Forbidden",
    "InvalidInput",
    "NotFound",
    "PayloadTooLarge",
    "Unauthorized",
    "format_loc",
    "install_error_handlers",
    "json_failure",
    "json_nesting_depth",
]

log = logging.getLogger("glassrecon.app")


class AppError(Exception):
    """An error with an HTTP status and a one-line ``detail``; ``extra`` joins the body."""

    status_code = 500

    def __init__(self, detail: str, **extra: Any) -> None:
        super().__init__(detail)
        self.detail = detail
        self.extra = extra

    def body(self) -> dict[str, Any]:
        return {"detail": self.detail, **self.extra}


class InvalidInput(AppError):
    """The request is well-formed JSON but a value is wrong; ``field`` says which
    (``instances[0].points[2]``)."""

    status_code = 422

    def __init__(self, field: str, message: str, **extra: Any) -> None:
        super().__init__(f"{field}: {message}", field=field, **extra)


class Unauthorized(AppError):
    status_code = 401


class Forbidden(AppError):
    status_code = 403


class NotFound(AppError):
    status_code = 404


class Conflict(AppError):
    status_code = 409


class PayloadTooLarge(AppError):
    status_code = 413


def format_loc(loc: Sequence[Any]) -> str:
    """``("body", "instances", 0, "points")`` -> ``instances[0].points``."""
    parts = [p for p in loc if p not in ("body", "query", "path", "header", "cookie")]
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += f".{p}" if out else str(p)
    return out or "body"


def json_nesting_depth(body: bytes) -> int:
    """The deepest nesting of arrays and objects in JSON text ``body`` (brackets inside
    strings do not count; 0 for a scalar). Linear time, no recursion."""
    import numpy as np

    stripped = _JSON_STRING.sub(b'""', body)
    brackets = np.frombuffer(stripped.translate(None, _NOT_BRACKETS), dtype=np.uint8)
    if brackets.size == 0:
        return 0
    steps = np.where((brackets == ord("[")) | (brackets == ord("{")), 1, -1)
    return int(np.cumsum(steps).max(initial=0))


def json_failure(cause: BaseException | None, body: bytes) -> str:
    """Why ``json.loads(body)`` raised ``cause`` (anything but a JSONDecodeError), in words:
    ``not UTF-8 text: byte 0xff at offset 7``, ``arrays and objects nested 100000 levels deep ...``,
    ``an integer with more than 4300 digits (it has 5000)``."""
    if isinstance(cause, UnicodeDecodeError):
        bad = cause.object[cause.start:cause.start + 1]
        return f"not UTF-8 text: byte 0x{bad.hex()} at offset {cause.start}" if bad else "not UTF-8 text"
    if isinstance(cause, RecursionError):
        depth = json_nesting_depth(body)
        return (f"arrays and objects nested {depth} levels deep: the JSON parser stops at "
                f"about {sys.getrecursionlimit()} levels")
    if isinstance(cause, ValueError) and "integer string conversion" in str(cause):
        digits = _DIGITS.search(str(cause))
        has = f" (it has {digits.group(1)})" if digits else ""
        return f"an integer with more than {sys.get_int_max_str_digits()} digits{has}"
    if cause is None:
        return "the body could not be parsed"
    return f"{type(cause).__name__}: {str(cause).splitlines()[0] if str(cause) else 'unreadable'}"


_JSON_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"', re.DOTALL)
_NOT_BRACKETS = bytes(b for b in range(256) if b not in b"[]{}")
_DIGITS = re.compile(r"value has (\d+) digits")


def _validation_response(exc: RequestValidationError) -> JSONResponse:
    errors = []
    for err in exc.errors():
        loc = tuple(err.get("loc", ()))
        msg = str(err.get("msg", "invalid value"))
        if err.get("type") == "json_invalid":
            field, msg = "body", f"invalid JSON ({err.get('ctx', {}).get('error', msg)})"
        else:
            field = format_loc(loc)
            if err.get("type") == "missing":
                msg = "required"
            elif field == "body" and err.get("type") == "model_attributes_type":
                msg = "expected a JSON object (send Content-Type: application/json)"
        errors.append({"field": field, "message": msg, "type": err.get("type")})
    first = errors[0] if errors else {"field": "body", "message": "invalid request"}
    detail = f"{first['field']}: {first['message']}"
    if len(errors) > 1:
        detail += f" (and {len(errors) - 1} more)"
    return JSONResponse(
        status_code=422, content={"detail": detail, "field": first["field"], "errors": errors}
    )


def install_error_handlers(app: FastAPI) -> None:
    """Register the mapping of the module docstring on ``app``."""

    @app.exception_handler(AppError)
    async def _app_error(_request: Request, exc: AppError) -> JSONResponse:
        headers = {"WWW-Authenticate": "Bearer"} if exc.status_code == 401 else None
        return JSONResponse(status_code=exc.status_code, content=exc.body(), headers=headers)

    @app.exception_handler(GlassReconError)
    async def _core_error(_request: Request, exc: GlassReconError) -> JSONResponse:
        return JSONResponse(status_code=422, content={"detail": str(exc)})

    @app.exception_handler(RequestValidationError)
    async def _validation(_request: Request, exc: RequestValidationError) -> JSONResponse:
        return _validation_response(exc)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        if exc.status_code == 400 and detail == "There was an error parsing the body":
            # FastAPI's answer to a body that json.loads refused other than by a
            # JSONDecodeError (the cause says why): malformed JSON, like any other
            try:
                body = await request.body()  # read (and kept) by FastAPI before it failed
            except Exception:  # noqa: BLE001 - only for the message
                body = b""
            return JSONResponse(status_code=422, content={
                "detail": f"body: invalid JSON ({json_failure(exc.__cause__, body)})",
                "field": "body"})
        headers = exc.headers
        if exc.status_code == 405:  # every method of the path, not the first route's only
            allow = allowed_methods(request.app, request.url.path)
            if allow is not None:
                headers = {**(headers or {}), "Allow": allow}
        return JSONResponse(
            status_code=exc.status_code, content={"detail": detail}, headers=headers
        )

    @app.exception_handler(DataError)
    async def _data(_request: Request, exc: DataError) -> JSONResponse:
        # the database refused a value the request carried (e.g. a NUL byte in text on
        # PostgreSQL): bad input, not a server error
        reason = str(getattr(exc, "orig", exc)).splitlines()[0]
        return JSONResponse(status_code=422, content={
            "detail": f"the database cannot store a value of this request: {reason}"})

    @app.exception_handler(Exception)
    async def _bug(request: Request, exc: Exception) -> JSONResponse:
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return JSONResponse(status_code=500, content={"detail": "internal server error"})


class StorageUnavailable(AppError):
    """A file or the database could not be written (read-only file system, permission,
    a file where a folder should be, I/O error): 503. Raised before anything was
    committed; ``detail`` names what could not be written and says that nothing changed."""

    status_code = 503


class InsufficientStorage(AppError):
    """As :class:`StorageUnavailable`, because the disk is full (ENOSPC, database full): 507."""

    status_code = 507


__all__ += ["InsufficientStorage", "StorageUnavailable"]


def allowed_methods(app: Any, path: str) -> str | None:
    """The ``Allow`` header of a 405 for ``path``: every method the OpenAPI schema gives
    the paths that match it (Starlette names only the first matching route's methods, so
    a path served by two routes, ``GET`` and ``PUT /api/samples/{stem}/annotation``, said
    ``GET``); None when no documented path matches (the route's own header stands)."""
    methods: set[str] = set()
    for template, ops in app.openapi().get("paths", {}).items():
        pattern = re.sub(r"\\\{[^/{}]+\\\}", "[^/]+", re.escape(template))
        if re.fullmatch(pattern, path):
            methods |= {m.upper() for m in ops if m.upper() in _ORDER}
    if not methods:
        return None
    if "GET" in methods:
        methods.add("HEAD")
    return ", ".join(sorted(methods, key=_ORDER.index))


_ORDER = ["GET", "HEAD", "POST", "PUT", "PATCH", "DELETE"]
