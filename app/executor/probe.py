"""The shared-storage probe a Dask run starts with: a file with a random token in each
folder the tasks read or write, which every worker must read back (and write beside, in
the folders the tasks write). :mod:`app.executor` writes the files and asks the workers
now; :class:`app.executor.dask_storage.SharedStorageGate` asks the workers that join later.

Standard library only: a worker imports it to answer.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path

__all__ = ["PROBE_PREFIX", "read_probe"]

#: The probe files' name prefix (then 12 hex digits of the run's token).
PROBE_PREFIX = ".glassrecon-probe-"


def read_probe(folders: list[tuple[str, str, str, bool]]) -> list[str]:
    """On a worker: read each folder's probe file, compare its token, and for writable
    folders create and remove a file; one line per problem.

    folders: ``[(folder, probe file name, token, writable)]``."""
    problems = []
    for folder, name, token, writable in folders:
        path = Path(folder) / name
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            problems.append(f"cannot read {path} ({exc.strerror or type(exc).__name__})")
            continue
        if text != token:
            problems.append(f"{path} is another file than the one written here")
            continue
        if writable:
            mine = path.with_name(f"{name}.{os.getpid()}.{threading.get_ident()}")
            try:
                mine.write_text(token, encoding="utf-8")
                mine.unlink()
            except OSError as exc:
                problems.append(f"cannot write in {folder} ({exc.strerror or type(exc).__name__})")
    return problems
