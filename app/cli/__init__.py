"""``glassrecon`` command line: one subcommand module per concern.

Each module in ``_COMMAND_MODULES`` defines ``register(subparsers)`` which adds its
subcommands and sets ``func(args) -> int`` on them. Errors of the GlassRecon family,
:class:`~app.cli.common.CliError`, the executor's
:class:`~app.executor.ExecutorError` and an ``OSError`` (a file that could not be read or
written: a full disk, a read-only folder) become a one-line message on stderr and exit
code 2.

Building the parser imports only the core: the web stack (the ``server`` extra) is imported
by the commands that need it (``serve``, ``users``, ``export``, ``demo``) when they run, and
when it is not installed they say so in one line naming the extra (exit code 2).
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import math
import sys
from collections.abc import Sequence

from app.executor import ExecutorError
from glassrecon_core.errors import GlassReconError

from .common import CliError

__all__ = ["SERVER_PACKAGES", "build_parser", "main"]

#: Import names of the packages the ``server`` extra brings (pyproject.toml).
SERVER_PACKAGES = frozenset({
    "fastapi", "starlette", "uvicorn", "sqlalchemy", "alembic", "pydantic", "pydantic_settings",
    "viser", "multipart", "python_multipart", "websockets", "msgspec", "swagger_ui_bundle",
})

_COMMAND_MODULES = (
    "app.cli.data",
    "app.cli.synth",
    "app.cli.alignment",
    "app.cli.prior",
    "app.cli.server",
    "app.cli.nav",
    "app.cli.demo",
    "app.cli.importers",
    "app.cli.masks",
    "app.cli.suggest",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="glassrecon",
        description="GlassRecon: glass-aware depth from RGB-D sensors and monocular depth priors.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in _COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    _remember_parsers(sub)
    return parser


def _remember_parsers(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Let each (sub)command's parser find itself in the parsed arguments (``_parser``), so
    that an unknown option is reported by the command it was given to."""
    for p in sub.choices.values():
        p.set_defaults(_parser=p)
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                _remember_parsers(action)


def _unknown_arguments(parser: argparse.ArgumentParser, extra: list[str]) -> str:
    """argparse's "unrecognized arguments" plus, for a mistyped option, the closest ones."""
    known = [o for a in parser._actions for o in a.option_strings if o.startswith("--")]
    hints = []
    for word in extra:
        if word.startswith("--"):
            close = difflib.get_close_matches(word.split("=", 1)[0], known, n=2, cutoff=0.6)
            if close:
                hints.append(f"{word.split('=', 1)[0]}: did you mean {' or '.join(close)}?")
    return f"unrecognized arguments: {' '.join(extra)}" + (f" ({'; '.join(hints)})" if hints else "")


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # "glassrecon CMD: error: ..." (exit 2), as for every other mistake in CMD's line
        getattr(args, "_parser", parser).error(_unknown_arguments(getattr(args, "_parser", parser),
                                                                  extra))
    try:
        _check_depth_scale(args)
        return int(args.func(args) or 0)
    except (GlassReconError, CliError, ExecutorError) as exc:
        print(f"glassrecon {args.command}: error: {exc}", file=sys.stderr)  # noqa: T201
        return 2
    except ModuleNotFoundError as exc:
        missing = (exc.name or "").split(".")[0]
        if missing not in SERVER_PACKAGES:
            raise
        print(f"glassrecon {args.command}: error: this command needs the web server's packages "  # noqa: T201
              f"({missing} is not installed): pip install 'glassrecon[server]'", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"glassrecon {args.command}: interrupted", file=sys.stderr)  # noqa: T201
        return 130
    except OSError as exc:  # a file the command could not read or write: full, read-only ...
        print(f"glassrecon {args.command}: error: {_os_error(exc)}", file=sys.stderr)  # noqa: T201
        return 2


def _check_depth_scale(args: argparse.Namespace) -> None:
    """``--depth-scale`` (every command that has it): a finite number > 0, checked once before
    the work (0 was read as "not given" by some commands, and a negative one skipped every
    sample one by one)."""
    value = getattr(args, "depth_scale", None)
    if value is not None and not (math.isfinite(value) and value > 0):
        raise CliError(f"--depth-scale must be positive, got {value:g}")


def _os_error(exc: OSError) -> str:
    """One line naming the file(s) and what the system said: ``PATH: Permission denied``."""
    what = exc.strerror or str(exc) or type(exc).__name__
    names = [str(n) for n in (exc.filename, exc.filename2) if n is not None]
    return f"{' -> '.join(names)}: {what}" if names else what


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
