"""The on-disk result caches the services share (compare's alignments, suggestions).

:data:`CODE_VERSION` (:func:`code_version`) stamps what the code computed: the core's
version and a hash of every core source, so any change to the core invalidates it. An
entry is a JSON file (plus, for alignments, companion files beside it) under
``DATASET/.glassrecon/<cache>/...``, keyed by a hash of everything it depends on and
stamped with the code version that wrote it. :func:`read_json_entry` reads one (None when
it is missing, broken, or from other code), :func:`prune` keeps the newest few.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import glassrecon_core

__all__ = ["CODE_VERSION", "code_version", "prune", "read_json_entry"]

log = logging.getLogger("glassrecon.app")


def code_version(package_dir: Path | None = None, *, version: str | None = None) -> str:
    """``VERSION+HASH``: the core package's version and a SHA-1 over every ``.py`` file
    under ``package_dir`` (default: the installed glassrecon_core), sorted by relative
    path, each hashed with its path and length, so that any change to any core source
    (tolerances, dataset readers, metrics, alignment, suggestions) gives another value."""
    base = Path(package_dir) if package_dir is not None else Path(str(glassrecon_core.__file__)).parent
    ver = glassrecon_core.__version__ if version is None else version
    h = hashlib.sha1(ver.encode())
    for p in sorted(p for p in base.rglob("*.py") if "__pycache__" not in p.parts):
        try:
            data = p.read_bytes()
        except OSError:  # pragma: no cover - unreadable source: its name must do
            data = b"unreadable"
        h.update(p.relative_to(base).as_posix().encode() + b"\0")
        h.update(len(data).to_bytes(8, "little") + data)
    return f"{ver}+{h.hexdigest()[:12]}"


#: Version of the code that produces cached results (core version + hash of all core
#: sources), computed once per process.
CODE_VERSION = code_version()


def read_json_entry(path: Path, code_version: str, *, what: str = "cache") -> dict[str, Any] | None:
    """The JSON object cached at ``path``, or None when there is none, it cannot be read
    or parsed (logged as a warning naming ``what``), or another ``code_version`` wrote it."""
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        log.warning("ignoring a broken %s entry %s: %s", what, path, exc)
        return None
    if not isinstance(data, dict) or data.get("code_version") != code_version:
        return None
    return data


def _mtime(p: Path) -> int:
    try:
        return p.stat().st_mtime_ns
    except OSError:
        return 0


def prune(directory: Path, pattern: str, keep: int, *, companions: Sequence[str] = ()) -> None:
    """Delete all but the ``keep`` newest (by mtime) files of ``directory`` matching
    ``pattern``, and with each its ``companions`` (the same name with those suffixes)."""
    for old in sorted(directory.glob(pattern), key=_mtime, reverse=True)[keep:]:
        old.unlink(missing_ok=True)
        for suffix in companions:
            old.with_suffix(suffix).unlink(missing_ok=True)
