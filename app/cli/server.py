"""``glassrecon serve``, ``glassrecon users ...`` and ``glassrecon export``.

These need the web stack (the ``server`` extra: FastAPI, SQLAlchemy, pydantic, viser ...); it
is imported when a command runs, never when the parser is built, so the core-only commands
work without it."""

from __future__ import annotations

import argparse
import ipaddress
import logging
import re
import socket
import sys
from pathlib import Path
from typing import Any

from app.cli.common import (
    CliError,
    add_depth_scale,
    add_public_url,
    clean_temps,
    existing_dir,
    output_folder,
    public_url,
)

__all__ = ["register"]

log = logging.getLogger("glassrecon.app")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "serve", help="serve the annotation web app for a dataset",
        description="Serve the annotation web app (REST API under /api, docs at /docs).",
    )
    p.add_argument("dataset", metavar="DATASET", help="dataset folder (with images/)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8000, help="port (default 8000; 0 = any free)")
    p.add_argument("--db", metavar="URL", default=None,
                   help="database URL (default sqlite at DATASET/.glassrecon/annotations.db; "
                   "or postgresql+psycopg://USER:PASSWORD@HOST/DB)")
    add_depth_scale(p)
    p.add_argument("--sam-encoder", metavar="ENC.onnx", default=None,
                   help="Segment Anything image encoder (ONNX) for the segment tool (docs/masks.md)")
    p.add_argument("--sam-decoder", metavar="DEC.onnx", default=None,
                   help="Segment Anything prompt decoder, as written by segment-anything's "
                   "scripts/export_onnx_model.py")
    p.add_argument("--log-level", default="info",
                   choices=["critical", "error", "warning", "info", "debug"])
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run the benchmark page's jobs on this Dask scheduler (default "
                   "$GLASSRECON_DASK_SCHEDULER; else worker processes here; docs/scale.md)")
    add_public_url(p)
    p.set_defaults(func=_serve)

    u = sub.add_parser("users", help="manage the web app's users and tokens")
    usub = u.add_subparsers(dest="users_command", metavar="ACTION")
    usub.required = True
    ua = usub.add_parser("add", help="create a user; prints their token once, on the last line")
    ua.add_argument("name", metavar="NAME")
    ua.add_argument("--role", required=True, choices=["annotator", "reviewer", "admin"])
    _db_args(ua)
    add_public_url(ua, what="also print the user's sign-in link at this address")
    ua.set_defaults(func=_users_add)
    ul = usub.add_parser("list", help="list users (name, role, active)")
    _db_args(ul)
    ul.set_defaults(func=_users_list)
    ut = usub.add_parser("token", help="issue a new token for a user (the old one stops working)")
    ut.add_argument("name", metavar="NAME")
    _db_args(ut)
    add_public_url(ut, what="also print the user's sign-in link at this address")
    ut.set_defaults(func=_users_token)
    for action, active in (("disable", False), ("enable", True)):
        ud = usub.add_parser(action, help=f"{action} a user")
        ud.add_argument("name", metavar="NAME")
        _db_args(ud)
        ud.set_defaults(func=_users_set_active, active=active)

    e = sub.add_parser(
        "export", help="write the accepted samples to a folder in the dataset layout",
    )
    e.add_argument("dataset", metavar="DATASET")
    e.add_argument("out", metavar="OUT", help="output folder")
    e.add_argument("--db", metavar="URL", default=None, help="database URL (see serve)")
    e.add_argument("--status", action="append", default=None,
                   choices=["unlabeled", "in_progress", "labeled", "accepted", "rejected"],
                   help="export samples with this status (repeatable; default accepted)")
    e.add_argument("--priors", action="store_true", help="include precomputed priors")
    e.add_argument("--overwrite", action="store_true",
                   help="write into an OUT that has files (those of the same names are replaced, "
                   "the others kept)")
    e.set_defaults(func=_export)


def _db_args(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--dataset", metavar="DATASET", help="use DATASET/.glassrecon/annotations.db")
    g.add_argument("--db", metavar="URL", help="database URL")


def _db_url(args: argparse.Namespace) -> str:
    from app.settings import default_db_url

    if getattr(args, "db", None):
        return str(args.db)
    return default_db_url(existing_dir(args.dataset))


def _open(args: argparse.Namespace, *, create: bool = False) -> Any:
    """The command's database. Only ``create`` (``users add``) may make a new SQLite file:
    the other actions on a file that is not there (a mistyped --db or --dataset) say so
    instead of making an empty database and finding nobody in it."""
    from app.db import open_database

    url = _db_url(args)
    if not create:
        missing = _missing_sqlite_file(url)
        if missing is not None:
            raise CliError(f"no database at {missing} (check --db / --dataset; 'glassrecon "
                           "users add' or 'glassrecon serve' creates it)")
    return open_database(url)


def _missing_sqlite_file(url: str) -> Path | None:
    """The file of a SQLite ``url`` when it does not exist, else None (other backends);
    DatabaseError (one line) for an invalid or in-memory URL."""
    from app.db import sqlite_file

    path = sqlite_file(url)
    return None if path is None or path.exists() else path


def _settings(**kwargs: Any) -> Any:
    from pydantic import ValidationError

    from app.settings import Settings

    try:
        return Settings(**{k: v for k, v in kwargs.items() if v is not None})
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(x) for x in err.get("loc", ())) or "settings"
        raise CliError(f"{where}: {str(err.get('msg', '')).removeprefix('Value error, ')}") from None


class _RedactTokens(logging.Filter):
    """Keep tokens of login links (``?token=...``) out of the access log."""

    _re = re.compile(r"(token=)[^&\s\"]+")

    def filter(self, record: logging.LogRecord) -> bool:
        if record.args and isinstance(record.args, tuple):
            record.args = tuple(
                self._re.sub(r"\1REDACTED", a) if isinstance(a, str) else a for a in record.args
            )
        return True


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from app.errors import AppError
    from app.main import create_app

    if not 0 <= args.port <= 65535:
        raise CliError(f"--port must be 0..65535, got {args.port}")
    settings = _settings(dataset=existing_dir(args.dataset), db_url=args.db, host=args.host,
                         port=args.port, depth_scale=args.depth_scale,
                         sam_encoder=args.sam_encoder, sam_decoder=args.sam_decoder,
                         dask_scheduler=args.scheduler, public_url=args.public_url)
    if settings.dask_scheduler:  # a wrong address is a one-line error now, not a failed job later
        from app.executor import check_scheduler

        n = check_scheduler(settings.dask_scheduler)
        print(f"glassrecon serve: benchmark jobs on the Dask scheduler at "  # noqa: T201
              f"{settings.dask_scheduler} ({n} workers now)", flush=True)
    logging.basicConfig(level=args.log_level.upper(), format="%(levelname)s: %(message)s")
    try:
        app = create_app(settings)
    except AppError as exc:
        raise CliError(exc.detail) from None
    except PermissionError as exc:  # its database and files live in the dataset folder
        from app.cli.demo import not_writable

        raise CliError(not_writable(Path(exc.filename or settings.dataset),
                                    "the server writes its database and annotations")) from None
    family = socket.AF_INET6 if ":" in settings.host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    # accepted connections inherit it: small answers are not held back by Nagle's algorithm
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    try:
        sock.bind((settings.host, settings.port))
    except OSError as exc:
        sock.close()
        raise CliError(f"cannot listen on {settings.host}:{settings.port}: {exc.strerror}") from None
    sock.listen(128)
    sock.set_inheritable(True)
    port = sock.getsockname()[1]
    if not _is_loopback(settings.host):
        print(f"glassrecon serve: warning: listening on {settings.host}, "  # noqa: T201
              "reachable from other machines; use https in front of it", file=sys.stderr)
    print(serve_banner(settings, port, app.state.services.db.url), flush=True)  # noqa: T201
    for logger in ("uvicorn.access", "uvicorn.error"):  # the error log records websocket URLs
        logging.getLogger(logger).addFilter(_RedactTokens())
    config = uvicorn.Config(app, log_level=args.log_level, access_log=True,
                            timeout_graceful_shutdown=5, lifespan="on")
    server = uvicorn.Server(config)
    try:
        server.run(sockets=[sock])
    finally:
        sock.close()
    return 0


def serve_banner(settings: Any, port: int, db_url: str) -> str:
    """The first line of ``serve``: where it is (the public URL when one is set, with the
    address it listens on beside it) and its database."""
    host = settings.host
    where = f"http://{f'[{host}]' if ':' in host else host}:{port}/"
    if settings.public_url:
        where = f"{settings.public_url}/ (listening on {where})"
    return f"glassrecon serve: {settings.dataset} at {where} (database {db_url})"


def _with_db(args: argparse.Namespace, action: Any, *, create: bool = False) -> Any:
    """Run ``action(db)`` on the command's database (made when missing only if ``create``);
    app errors become one-line CLI errors."""
    from app.errors import AppError

    db = _open(args, create=create)
    try:
        return action(db)
    except AppError as exc:
        raise CliError(exc.detail) from None
    finally:
        db.dispose()


def _users_add(args: argparse.Namespace) -> int:
    from app.services import users

    base = public_url(args.public_url)  # before the user is made: a bad URL changes nothing
    info, token = _with_db(args, lambda db: users.add_user(db, args.name, args.role), create=True)
    print(f"created {info.role} {info.name!r}; their token (shown only now):")  # noqa: T201
    _print_token(token, base)
    return 0


def _print_token(token: str, base: str | None) -> None:
    """The sign-in link when a public URL is known, then the token alone on the last line."""
    if base:
        print(f"sign-in link: {base}/login?token={token}")  # noqa: T201
    print(token)  # noqa: T201


def _users_token(args: argparse.Namespace) -> int:
    from app.services import users

    base = public_url(args.public_url)
    info, token = _with_db(args, lambda db: users.rotate_token(db, args.name))
    print(f"new token for {info.role} {info.name!r} (the old one no longer works):")  # noqa: T201
    _print_token(token, base)
    return 0


def _users_set_active(args: argparse.Namespace) -> int:
    from app.services import users

    info = _with_db(args, lambda db: users.update_user(db, args.name, active=args.active))
    print(f"{info.name}: {'enabled' if info.active else 'disabled'}")  # noqa: T201
    return 0


def _users_list(args: argparse.Namespace) -> int:
    from app.services import users

    found = _with_db(args, users.list_users)
    for u in found:
        print(f"{u.name}\t{u.role}\t{'active' if u.active else 'disabled'}")  # noqa: T201
    if not found:
        print("no users yet ('glassrecon users add NAME --role ROLE' makes one)",  # noqa: T201
              file=sys.stderr)
    return 0


def _export(args: argparse.Namespace) -> int:
    from app.errors import AppError
    from app.main import build_services
    from app.services import export

    root = existing_dir(args.dataset)
    out = output_folder(args.out, "OUT")
    settings = _settings(dataset=root, db_url=args.db)
    clean_temps(settings.dataset)
    clean_temps(out)
    if not args.overwrite and out.is_dir() and out.resolve() != root.resolve():
        held = next((p for p in sorted(out.rglob("*")) if not p.is_dir()), None)
        if held is not None:  # another dataset, or an earlier export: never mixed silently
            raise CliError(f"OUT is not empty: {out} holds {held.relative_to(out)} (use "
                           "--overwrite to write into it, or choose a new folder)")
    services = build_services(settings)
    try:
        services.index.refresh()
        items = export.collect(services.db, settings.dataset, statuses=args.status or ["accepted"],
                               include_priors=args.priors, annotations=services.annotations)
        n = export.export_to_folder(items, settings.dataset, Path(args.out))
    except AppError as exc:
        raise CliError(exc.detail) from None
    except OSError as exc:  # the output folder: full, read-only, not writable
        raise CliError(f"could not write {exc.filename or args.out}: {exc.strerror or exc}; "
                       "the export is incomplete (export.json is written last)") from None
    finally:
        services.db.dispose()
    print(f"exported {n} sample(s) to {args.out}")  # noqa: T201
    if not n:
        wanted = ", ".join(args.status or ["accepted"])
        print(f"glassrecon export: warning: no sample has status {wanted}: nothing but "  # noqa: T201
              "export.json was written (accept samples in the web app, or choose --status)",
              file=sys.stderr)
    return 0
