"""Storage faults and leftovers: how a failed write of a dataset file or of the database
is told to the client, and the removal of temporary files that crashes left behind.

A write that fails before anything was committed is answered 507 when the disk is full
(``ENOSPC``, ``EDQUOT``, SQLite "database or disk is full", PostgreSQL class 53) and 503
otherwise (read-only file system, permission, a file where a folder should be, I/O
error), with a ``detail`` that names what could not be written and says nothing changed.
"""

from __future__ import annotations

import errno
import logging
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from sqlalchemy.exc import OperationalError, ProgrammingError

from app.errors import AppError, InsufficientStorage, StorageUnavailable
from glassrecon_core.io import dataset

__all__ = ["clean_temp_files", "database_write_error", "guard_database_write",
           "write_error"]

log = logging.getLogger("glassrecon.app")

_FULL_ERRNOS = {errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC)}


def _shown(path: Path, root: Path | None) -> str:
    if root is not None:
        try:
            return path.resolve().relative_to(root.resolve()).as_posix()
        except ValueError:
            pass
    return str(path)


def write_error(exc: OSError, *, root: Path | None = None, unchanged: str) -> AppError:
    """The answer to a failed file write: 507 when the disk is full, else 503. ``detail``:
    which file (relative to ``root``), why, and ``unchanged`` (what the client can rely
    on, e.g. "nothing was saved; 'x' is still at version 3")."""
    filename = getattr(exc, "filename", None)
    target = _shown(Path(str(filename)), root) if filename else "a file"
    name = errno.errorcode.get(exc.errno or 0, "")
    why = exc.strerror or str(exc) or "I/O error"
    detail = f"could not write {target}: {why}{f' ({name})' if name else ''}; {unchanged}"
    cls = InsufficientStorage if exc.errno in _FULL_ERRNOS else StorageUnavailable
    return cls(detail, path=target, errno=name or None)


def database_write_error(
    exc: OperationalError | ProgrammingError, *, unchanged: str
) -> AppError | None:
    """The answer to a database write that the storage refused (full, read-only, I/O
    error), or None when ``exc`` is some other database error (a bug: let it be a 500)."""
    orig = exc.orig
    sqlite_name = str(getattr(orig, "sqlite_errorname", "") or "")
    sqlstate = str(getattr(orig, "sqlstate", "") or "")
    reason = str(orig or exc).strip().splitlines()[0] if (orig or str(exc)) else "error"
    if sqlite_name == "SQLITE_FULL" or sqlstate.startswith("53"):
        return InsufficientStorage(f"could not write the database: {reason}; {unchanged}")
    if sqlite_name.startswith(("SQLITE_READONLY", "SQLITE_IOERR", "SQLITE_CANTOPEN")) \
            or sqlstate in ("25006", "58030"):
        return StorageUnavailable(f"could not write the database: {reason}; {unchanged}")
    return None


@contextmanager
def guard_database_write(*, unchanged: str) -> Iterator[None]:
    """Turn a database write refused by the storage into 507/503 (see the module
    docstring); every other error passes unchanged."""
    try:
        yield
    except (OperationalError, ProgrammingError) as exc:
        err = database_write_error(exc, unchanged=unchanged)
        if err is None:
            raise
        raise err from exc


def clean_temp_files(root: Path, *, older_than_s: float = dataset.TEMP_GRACE_S) -> list[Path]:
    """Remove the temporary files of interrupted writes under the dataset ``root``
    (:func:`glassrecon_core.io.dataset.remove_stale_temps`: only the project's own
    ``.NAME.RANDOM.tmp`` files, older than ``older_than_s``) and log each one removed."""
    try:
        removed = dataset.remove_stale_temps(root, older_than_s=older_than_s)
    except OSError as exc:  # pragma: no cover - an unreadable dataset fails elsewhere
        log.warning("could not look for stale temporary files in %s: %s", root, exc)
        return []
    for p in removed:
        log.warning("removed a temporary file left by an interrupted write: %s",
                    _shown(p, root))
    return removed
