"""``glassrecon demo``: the procedural demo dataset, its ground truth, one user per role, the
sign-in links, then the web app. Installs nothing (``scripts/demo`` installs, then runs this;
the Docker image runs only this at start)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from app.cli.common import CliError

__all__ = ["DEMO_ROLES", "register", "run_demo"]

#: One demo user per role, named ``demo-<role>``.
DEMO_ROLES = ("annotator", "reviewer", "admin")
_WILDCARD_HOSTS = ("0.0.0.0", "::", "")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "demo",
        help="make the procedural demo dataset (once), its users, and serve it",
        description=(
            "Generate COUNT synthetic samples in DATASET unless it has images/ already (a third "
            "without annotations: work for the annotator), build their ground truth, give the "
            "users demo-annotator, demo-reviewer and demo-admin new tokens (created when missing; "
            "the links of an earlier run stop working), print one sign-in link per role, and "
            "serve the web app. Installs and downloads nothing."
        ),
    )
    p.add_argument("dataset", metavar="DATASET", help="demo dataset folder (made when missing)")
    p.add_argument("--count", type=int, default=12, help="samples to generate (default 12)")
    p.add_argument("--host", default=None,
                   help="address to bind (default $GLASSRECON_HOST, else 127.0.0.1)")
    p.add_argument("--port", type=int, default=None,
                   help="port (default $GLASSRECON_PORT, else 8000)")
    p.add_argument("--db", metavar="URL", default=None,
                   help="database URL (default $GLASSRECON_DB_URL, else sqlite in DATASET)")
    p.add_argument("--no-serve", action="store_true", help="prepare and print the links, do not serve")
    p.set_defaults(func=run_demo)


def _run(argv: list[str]) -> None:
    """Run another glassrecon subcommand in this process; a non-zero exit is an error."""
    from app.cli import build_parser

    args = build_parser().parse_args(argv)
    rc = int(args.func(args) or 0)
    if rc:
        raise CliError(f"'glassrecon {argv[0]}' failed (exit {rc})")


def run_demo(args: argparse.Namespace) -> int:
    from app.db import open_database
    from app.errors import AppError
    from app.services import users
    from app.settings import default_db_url

    if args.count < 3:
        raise CliError(f"--count must be at least 3, got {args.count}")
    host = args.host or os.environ.get("GLASSRECON_HOST") or "127.0.0.1"
    try:
        port = args.port if args.port is not None else int(os.environ.get("GLASSRECON_PORT") or 8000)
    except ValueError:
        bad = os.environ["GLASSRECON_PORT"]
        raise CliError(f"GLASSRECON_PORT must be a port number, got {bad!r}") from None
    if not 1 <= port <= 65535:
        raise CliError(f"--port must be 1..65535 (the links name it), got {port}")
    data = Path(args.dataset).expanduser()
    if not (data / "images").is_dir():
        # a third of the samples come without annotations, and the last two of those without
        # glass masks too: work for the demo annotator (click frames; draw the glass)
        unannotated = args.count // 3
        _run(["synth", str(data), "--count", str(args.count), "--seed", "0",
              "--unannotated", str(unannotated), "--unmasked", str(min(unannotated, 2))])
    _run(["groundtruth", str(data)])
    print(f"[glassrecon] demo dataset ready in {data}", flush=True)  # noqa: T201

    db_url = args.db or os.environ.get("GLASSRECON_DB_URL") or default_db_url(data)
    db = open_database(db_url)
    try:
        existing = {u.name for u in users.list_users(db)}
        tokens = {}
        for role in DEMO_ROLES:
            name = f"demo-{role}"
            _, tokens[role] = (users.rotate_token(db, name) if name in existing
                               else users.add_user(db, name, role))
    except AppError as exc:
        raise CliError(exc.detail) from None
    finally:
        db.dispose()
    shown = "localhost" if host in _WILDCARD_HOSTS else (f"[{host}]" if ":" in host else host)
    base = f"http://{shown}:{port}"
    lines = ["[glassrecon] sign in with one of these links (one per role):"]
    lines += [f"  {role}: {base}/login?token={tokens[role]}   (3D view: {base}/viser/?token={tokens[role]})"
              for role in DEMO_ROLES]
    print("\n".join(lines), flush=True)  # noqa: T201
    if args.no_serve:
        return 0
    _run(["serve", str(data), "--host", host, "--port", str(port), "--db", db_url])
    return 0
