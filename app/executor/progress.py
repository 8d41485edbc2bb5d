"""The progress bar of the batch work (the CLI's commands and the executor's tasks)."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

from tqdm import tqdm

__all__ = ["progress"]

T = TypeVar("T")


def progress(items: Iterable[T], *, desc: str, total: int | None = None) -> Iterator[T]:
    """Wrap ``items`` in a progress bar on stderr: none when GLASSRECON_NO_PROGRESS is set
    (non-empty), nor when stderr is not a terminal (a log file or ``docker logs`` would
    get the redrawn bars squashed onto one line)."""
    off = True if os.environ.get("GLASSRECON_NO_PROGRESS") else None  # None: tty only
    yield from tqdm(items, desc=desc, total=total, unit="sample", file=sys.stderr, leave=False,
                    dynamic_ncols=True, mininterval=0.5, disable=off)
