"""``glassrecon demo``: the procedural demo dataset, its ground truth, the lobby sequence
with its navigation maps and paths, one user per role with sign-in links that survive
restarts, a short start-up summary, then the web app. Installs nothing (``scripts/demo``
installs, then runs this; the Docker image runs only this at start)."""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
from pathlib import Path
from typing import Any

from app.cli.common import CliError, add_public_url, public_url

__all__ = ["DEMO_ROLES", "IMAGE_UID", "LOBBY_EXTENT", "LOBBY_FRAMES", "check_writable", "dataset_line",
           "not_writable", "prepare_navigation", "register", "run_demo"]

#: One demo user per role, named ``demo-<role>``.
DEMO_ROLES = ("annotator", "reviewer", "admin")
#: Frames of the demo's lobby walk, and the map extent (x0 y0 x1 y1, meters) of the README.
LOBBY_FRAMES = 30
LOBBY_EXTENT = ("-0.5", "-0.5", "7.0", "8.5")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "demo",
        help="make the procedural demo dataset (once), its users, and serve it",
        description=(
            "Generate COUNT synthetic samples in DATASET unless it has images/ already (a third "
            "without annotations: work for the annotator), build their ground truth, generate the "
            "lobby sequence with its raw and corrected navigation maps and paths once (DATASET/nav, "
            "shown at /nav; needs the nav extra), make the users demo-annotator, demo-reviewer and "
            "demo-admin once (their tokens are kept in DATASET/.glassrecon/demo-tokens.json, mode "
            "0600, so the links stay valid across restarts), print a short summary with one "
            "sign-in link per role, and serve the web app. Installs and downloads nothing."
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
    p.add_argument("--no-nav", action="store_true",
                   help="do not generate the lobby sequence and its maps")
    p.add_argument("--no-serve", action="store_true", help="prepare and print the links, do not serve")
    add_public_url(p, what="the address the printed links name")
    p.set_defaults(func=run_demo)


def _run(argv: list[str]) -> str:
    """Run another glassrecon subcommand in this process, quietly: its standard output is
    returned (and printed only if it fails); a non-zero exit is an error."""
    from app.cli import build_parser

    args = build_parser().parse_args(argv)
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out):
            rc = int(args.func(args) or 0)
    except BaseException:
        sys.stdout.write(out.getvalue())
        raise
    if rc:
        sys.stdout.write(out.getvalue())
        raise CliError(f"'glassrecon {argv[0]}' failed (exit {rc})")
    return out.getvalue()


def _say(line: str) -> None:
    print(line, flush=True)  # noqa: T201


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _paths_of(nav: Path) -> dict[str, dict[str, Any]]:
    plans = {}
    for name in ("raw", "corrected"):
        try:
            plans[name] = json.loads((nav / name / "path.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
    return plans


def _statuses(db: Any) -> dict[str, str]:
    """stem -> workflow status of the samples the database knows (none at the first start)."""
    import sqlalchemy as sa

    from app.models import Sample

    with db.read() as s:
        return {str(stem): str(st) for stem, st in s.execute(sa.select(Sample.stem, Sample.status))}


def dataset_line(data: Path, stems: list[str], statuses: dict[str, str], *, with_gt: int) -> str:
    """The summary's dataset line: "12 samples: 7 annotated, 8 with ground truth, 1 in
    progress, 5 left to annotate". A sample is annotated when its annotation file exists
    and the database does not say it is still in progress (an autosaved, unsubmitted
    sample is work left to do, and is counted in the samples left to annotate)."""
    from glassrecon_core.io import dataset

    in_progress = sum(statuses.get(s) == "in_progress" for s in stems)
    annotated = sum(dataset.sample_paths(data, s).annotation.is_file() and statuses.get(s) != "in_progress"
                    for s in stems)
    busy = f"{in_progress} in progress, " if in_progress else ""
    return (f"{_plural(len(stems), 'sample')}: {annotated} annotated, {with_gt} with ground truth, "
            f"{busy}{len(stems) - annotated} left to annotate")


def prepare_navigation(data: Path, *, frames: int = LOBBY_FRAMES) -> str:
    """Make the lobby sequence (``DATA/nav/lobby``), its raw and corrected maps
    (``DATA/nav/raw``, ``DATA/nav/corrected``, the folders /nav lists), their paths and
    ``DATA/nav/compare.png``, unless both paths exist. Returns one line for the summary
    (what /nav shows, or why it shows nothing)."""
    from glassrecon_core.nav.sequence import NAV_DIR

    nav = data / NAV_DIR
    if len(_paths_of(nav)) < 2:
        try:
            from glassrecon_core.nav.mapping import require_open3d

            require_open3d()
            from glassrecon_core.nav.planning import require_scikit_image

            require_scikit_image()
        except Exception as exc:  # noqa: BLE001 - any reason the nav extra cannot load
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            return f"not generated ({first}; install the nav extra: pip install -e '.[nav]')"
        seq = nav / "lobby"
        if not (seq / "nav_scene.json").is_file():
            # 320x240, as docs/navigation.md: at the generator's 160x120 the aligned prior's
            # uncertainty is over the map's cut on most far pixels, and the corrected map's
            # unknown cells close in on the goal
            _run(["synth-seq", str(seq), "--frames", str(frames), "--seed", "0", "--width", "320",
                  "--height", "240", "--overwrite"])
        _run(["correct", str(seq), "--prior", "synthetic-depth", "--method", "robust"])
        for depth in ("raw", "corrected"):
            _run(["map", str(seq), "--depth", depth, "--extent", *LOBBY_EXTENT,
                  "--out", str(nav / depth)])
        try:
            _run(["plan", str(nav / "raw" / "map.yaml"), str(nav / "corrected" / "map.yaml"),
                  "--scene", str(seq / "nav_scene.json"), "--compare", str(nav / "compare.png")])
        except CliError:
            pass  # "no path" on a map is a result the page shows, not a failure
    plans = _paths_of(nav)
    parts = [(f"{float(p['length_m']):.2f} m" if p.get("found") else "no path") + f" ({k} depth)"
             for k, p in plans.items()]
    return "lobby sequence, paths " + " and ".join(parts)


def run_demo(args: argparse.Namespace) -> int:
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
    public = public_url(args.public_url)  # checked before any work
    os.environ["GLASSRECON_NO_PROGRESS"] = "1"  # one summary, no redrawn bars in a log
    data = Path(args.dataset).expanduser()
    check_writable(data)
    try:
        return _demo(args, data, host, port, public)
    except PermissionError as exc:  # a file or folder of the dataset this user cannot write
        raise CliError(not_writable(Path(exc.filename or data))) from None


#: The uid the Docker image runs as (Dockerfile: useradd --uid 1000).
IMAGE_UID = 1000


def not_writable(path: Path, who: str = "the demo writes its dataset") -> str:
    """One line: ``path`` cannot be written by this user, and what to do (the usual cause:
    a host folder bind-mounted into the container, owned by root)."""
    uid = os.getuid() if hasattr(os, "getuid") else IMAGE_UID
    return (f"{path}: Permission denied ({who} there as uid {uid}): make the "
            f"folder writable by uid {uid} (for a bind-mounted host folder: sudo chown -R {uid} "
            "HOSTDIR) or use a named volume instead (docker run -v glassrecon-demo:/data ...)")


def check_writable(data: Path) -> None:
    """CliError (:func:`not_writable`) unless this user can create files in ``data``, or
    in the nearest existing folder above it when ``data`` is still to be made. Checked
    first, so a read-only dataset fails at once instead of half-way through making it."""
    from glassrecon_core.io.dataset import create_temp

    folder = data
    while not folder.exists() and folder.parent != folder:
        folder = folder.parent
    if not folder.is_dir():
        return  # a file in the way: the command's own check names it
    try:
        fd, tmp = create_temp(folder / "write-check")
    except PermissionError:
        raise CliError(not_writable(folder)) from None
    except OSError:
        return  # full, read-only file system, ...: the work says what it is
    os.close(fd)
    tmp.unlink(missing_ok=True)


def _demo(args: argparse.Namespace, data: Path, host: str, port: int, public: str | None) -> int:
    from app.db import open_database
    from app.errors import AppError
    from app.services.demo_users import demo_tokens, tokens_path
    from app.settings import default_db_url, link_base
    from glassrecon_core.io import dataset

    made = not (data / "images").is_dir()
    if made:
        _say(f"GlassRecon demo: making the demo dataset in {data} (first start, about a minute)…")
        # a third of the samples come without annotations, and the last two of those without
        # glass masks too: work for the demo annotator (click frames; draw the glass)
        unannotated = args.count // 3
        _run(["synth", str(data), "--count", str(args.count), "--seed", "0",
              "--unannotated", str(unannotated), "--unmasked", str(min(unannotated, 2))])
    _run(["groundtruth", str(data)])
    stems = dataset.list_stems(data)
    with_gt = sum(dataset.sample_paths(data, s).gt.is_file() for s in stems)
    nav_line = "skipped (--no-nav)" if args.no_nav else prepare_navigation(data)

    db_url = args.db or os.environ.get("GLASSRECON_DB_URL") or default_db_url(data)
    db = open_database(db_url)
    try:
        tokens = demo_tokens(db, data, DEMO_ROLES)
        statuses = _statuses(db)
    except AppError as exc:
        raise CliError(exc.detail) from None
    finally:
        db.dispose()
    base = link_base(public, host, port)  # --public-url, else where it listens (0.0.0.0: localhost)
    _say("\n".join([
        f"GlassRecon demo ({'new' if made else 'existing'} dataset {data})",
        f"  dataset:    {dataset_line(data, stems, statuses, with_gt=with_gt)}",
        f"  navigation: {nav_line}: {base}/nav",
        f"sign in with one of these links (one per role; they stay valid across restarts, "
        f"tokens in {tokens_path(data)}):",
        *(f"  {role}: {base}/login?token={tokens[role]}" for role in DEMO_ROLES),
    ]))
    if args.no_serve:
        return 0
    _run_serve(["serve", str(data), "--host", host, "--port", str(port), "--db", db_url,
                "--log-level", "warning", *(["--public-url", public] if public else [])])
    return 0


def _run_serve(argv: list[str]) -> None:
    """``glassrecon serve`` in this process, its output shown (it runs until Ctrl-C)."""
    from app.cli import build_parser

    args = build_parser().parse_args(argv)
    rc = int(args.func(args) or 0)
    if rc:
        raise CliError(f"'glassrecon serve' failed (exit {rc})")
