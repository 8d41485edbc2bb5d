"""Shared pieces of the command-line interface: errors (and the library's parameter names said
as flags), progress bars, path checks, the ``--depth-scale`` flag."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from app.executor.progress import progress  # the executor's tasks share the bar
from glassrecon_core.errors import DatasetError, GlassReconError, reword
from glassrecon_core.io.dataset import (
    DEFAULT_DEPTH_SCALE,
    IMAGES,
    TEMP_GRACE_S,
    list_stems,
    remove_stale_temps,
    validate_stem,
)

__all__ = [
    "CliError",
    "ProgressCallback",
    "add_depth_scale",
    "add_public_url",
    "clean_temps",
    "existing_dir",
    "flag_of",
    "library_flags",
    "list_samples",
    "output_dir",
    "output_file",
    "output_folder",
    "progress",
    "public_url",
]

class CliError(Exception):
    """A user error the CLI reports as one line on stderr, exit code 2."""


def flag_of(parser: argparse.ArgumentParser, dest: str) -> str | None:
    """The long option string (``--max-dt``) of the argument whose argparse destination is
    ``dest`` (``max_dt``) in ``parser``; None when it has none."""
    for action in parser._actions:
        if action.dest == dest:
            return next((o for o in action.option_strings if o.startswith("--")), None)
    return None


@contextmanager
def library_flags(args: argparse.Namespace, **dests: str) -> Iterator[None]:
    """Say the library's errors of the block in the command's flags: a parameter the message
    names (```max_dt_s```, see :func:`glassrecon_core.errors.reword`) becomes the flag of its
    argparse destination, ``dests[param]`` (``max_dt_s="max_dt"``; a parameter spelled as a
    destination, ``hz``, needs no entry), in the command's own parser. The message is then a
    :class:`CliError` (one line, exit code 2), otherwise word for word the library's."""
    try:
        yield
    except GlassReconError as exc:
        if not exc.params:
            raise
        parser = getattr(args, "_parser", None)
        words = {}
        for param in exc.params:
            flag = flag_of(parser, dests.get(param, param)) if parser is not None else None
            words[param] = flag or "--" + dests.get(param, param).replace("_", "-")
        raise CliError(reword(exc, words)) from None


class ProgressCallback:
    """A progress bar advanced by the core's callbacks ``on_progress(done, total)`` (importers,
    export-bag): made on the first call, when the total is known; :meth:`close` (or the end of
    a ``with`` block) finishes it."""

    def __init__(self, desc: str) -> None:
        self.desc = desc
        self.bar: Iterator[int] | None = None
        self.done = 0

    def __call__(self, done: int, total: int) -> None:
        if self.bar is None:
            self.bar = iter(progress(range(max(total, done)), desc=self.desc, total=max(total, done)))
        while self.done < done:
            next(self.bar, None)
            self.done += 1

    def close(self) -> None:
        for _ in self.bar or ():
            pass

    def __enter__(self) -> ProgressCallback:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def add_depth_scale(parser: argparse.ArgumentParser, *, per: str | None = "sample",
                    source: str | None = None) -> None:
    """Add ``--depth-scale`` (sensor units per meter of uint16 depth PNGs) to ``parser``, its
    help built from :data:`~glassrecon_core.io.dataset.DEFAULT_DEPTH_SCALE`.

    per: what states its own ``depth_scale`` in its intrinsics JSON ("sample", "frame"): the
    flag defaults to None (that JSON's value, else the default) and overrides it when given.
    None: a bare PNG file with no JSON; the flag defaults to DEFAULT_DEPTH_SCALE.
    source: an importer's own default (the recording's units, ...): the flag defaults to None
    and its help names ``source``."""
    default = f"{DEFAULT_DEPTH_SCALE:g}"
    if source is not None:
        parser.add_argument("--depth-scale", type=float, default=None,
                            help=f"sensor units per meter of the source's depth (default: {source}); "
                                 "written as given, a warning when it is implausible")
    elif per is None:
        parser.add_argument("--depth-scale", type=float, default=DEFAULT_DEPTH_SCALE,
                            help=f"sensor units per meter of the PNG depth (default {default})")
    else:
        parser.add_argument("--depth-scale", type=float, default=None,
                            help=f"sensor units per meter for every {per} (default: the {per}'s "
                                 f"intrinsics JSON, else {default})")


def existing_dir(path: str | Path, what: str = "dataset") -> Path:
    """Return ``path`` as a Path, or raise CliError when it is not an existing folder."""
    p = Path(path)
    if not p.exists():
        raise CliError(f"{what} folder not found: {p}")
    if not p.is_dir():
        raise CliError(f"{what} is not a folder: {p}")
    return p


def _check_ancestors(path: Path, what: str) -> None:
    """Raise CliError when the nearest existing ancestor of ``path`` is not a folder (the
    command could not create ``path`` there)."""
    for parent in path.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise CliError(f"{what} cannot be made: {parent} is a file, not a folder "
                               f"(for {path})")
            return


def add_public_url(parser: argparse.ArgumentParser, *, what: str = "the address printed links "
                   "name") -> None:
    """``--public-url URL``: the address users open when it is not the one the server
    listens on (``docker run -p 9000:8000``, a reverse proxy); default $GLASSRECON_PUBLIC_URL."""
    parser.add_argument("--public-url", metavar="URL", default=None,
                        help=f"{what}, e.g. http://localhost:9000 behind docker run -p 9000:8000 "
                        "or https://glass.example behind a proxy (default $GLASSRECON_PUBLIC_URL)")


def public_url(flag: str | None) -> str | None:
    """``--public-url`` or else $GLASSRECON_PUBLIC_URL, checked (CliError, one line), or None."""
    from app.settings import ENV_PUBLIC_URL, check_public_url

    try:
        return check_public_url(flag if flag else os.environ.get(ENV_PUBLIC_URL))
    except ValueError as exc:
        raise CliError(str(exc)) from None


def output_folder(path: str | Path, what: str = "output") -> Path:
    """``path`` as a Path for a command to write files into (created when missing): raises
    CliError when it, or the nearest existing folder above it, is not a folder. Checked
    before any work, so a wrong path fails at once, in one line."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise CliError(f"{what} is not a folder: {out}")
    _check_ancestors(out, what)
    return out


def output_file(path: str | Path, what: str = "output") -> Path:
    """``path`` as a Path for a command to write one file to (its folders created when
    missing): raises CliError when it is a folder, or a file stands where one of its folders
    would be. Checked before any work, so a wrong path fails at once, in one line.

    ``-`` is standard output (``/dev/stdout``). A device, FIFO or descriptor path
    (``/dev/null``, ``/dev/stdout``, ``>(...)``) is written in place, never replaced
    (:func:`glassrecon_core.io.special.is_special_file`; the atomic write does it)."""
    out = Path("/dev/stdout") if str(path) == "-" else Path(path)
    if out.is_dir():
        raise CliError(f"{what} is a folder, not a file: {out}")
    _check_ancestors(out, what)
    return out


def output_dir(path: str | Path, *, overwrite: bool) -> Path:
    """``path`` as a Path for a command to write into: it must be a folder or not exist yet,
    and be empty unless ``overwrite`` (raises CliError otherwise)."""
    out = output_folder(path)
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise CliError(f"output folder is not empty: {out} (use --overwrite to write into it)")
    return out


def clean_temps(folder: str | Path) -> list[Path]:
    """Remove the temporary files that interrupted writes left under ``folder`` (the
    project's own ``.NAME.RANDOM.tmp`` files older than ``TEMP_GRACE_S``; younger ones may
    belong to a running server or command) and say so on stderr. Returns them."""
    p = Path(folder)
    if not p.is_dir():
        return []
    removed = remove_stale_temps(p, older_than_s=TEMP_GRACE_S)
    for f in removed:
        print(f"removed a temporary file left by an interrupted write: {f}",  # noqa: T201
              file=sys.stderr)
    return removed


_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


def list_samples(root: str | Path, *, command: str) -> list[str]:
    """The sample stems of the dataset ``root`` (:func:`~glassrecon_core.io.dataset.list_stems`),
    saying on stderr which images no command will see: a file name that is not a valid sample
    name (a space, a non-ASCII letter ...), or a second image of one stem (``a.png`` and
    ``a.jpg``). They used to be left out without a word."""
    stems = list_stems(root)
    by_stem: dict[str, list[str]] = {}
    for f in sorted((Path(root) / IMAGES).iterdir()):
        if f.suffix.lower() not in _IMAGE_SUFFIXES or not f.is_file():
            continue
        try:
            validate_stem(f.stem)
        except DatasetError:
            print(f"glassrecon {command}: warning: {f} is left out: sample names use letters, "  # noqa: T201
                  "digits, '.', '_', '-' (rename it)", file=sys.stderr)
            continue
        by_stem.setdefault(f.stem, []).append(f.name)
    for stem, names in by_stem.items():
        if len(names) > 1:
            print(f"glassrecon {command}: warning: sample {stem} has {len(names)} images "  # noqa: T201
                  f"({', '.join(names)}); only one is used: keep one", file=sys.stderr)
    return stems
