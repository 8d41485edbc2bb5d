"""Exception types of GlassRecon.

Every error raised on user input is a subclass of :class:`GlassReconError`, itself a
``ValueError``, so callers can catch the whole family with one ``except`` and the CLI
and the web layer can map it to a one-line message or an HTTP error.

Messages are in the library's words: a parameter of a library call is named as it is
spelled in Python, in backquotes (```max_dt_s` must be >= 0 seconds``), never as a
command-line flag. A front end says it in its own words with :func:`reword` (the CLI maps
parameters to its flags: ``app.cli.common.library_flags``).
"""

from __future__ import annotations

import re
from collections.abc import Mapping

__all__ = [
    "AlignmentError",
    "DatasetError",
    "DegenerateGeometryError",
    "GlassReconError",
    "IntrinsicsError",
    "MaskError",
    "MatchError",
    "PriorError",
    "SegmentationError",
    "reword",
]

#: A parameter named in a message: a Python identifier in backquotes.
_PARAM = re.compile(r"`([A-Za-z_][A-Za-z0-9_]*)`")


class GlassReconError(ValueError):
    """Base class of every error GlassRecon raises on bad input."""

    @property
    def params(self) -> tuple[str, ...]:
        """The parameters of the library call the message names (```max_dt_s```), in order,
        each once."""
        return tuple(dict.fromkeys(_PARAM.findall(str(self))))


def reword(message: BaseException | str, words: Mapping[str, str]) -> str:
    """The message (of an exception, or a report's line) with each parameter it names in
    backquotes (```max_dt_s```) that ``words`` has replaced by its word there (``--max-dt``);
    others stay as they are."""
    return _PARAM.sub(lambda m: words.get(m.group(1), m.group(0)), str(message))


class IntrinsicsError(GlassReconError):
    """Camera intrinsics are missing, malformed or inconsistent."""


class DegenerateGeometryError(GlassReconError):
    """Points do not define the requested geometry (too few, collinear, no depth)."""


class MatchError(GlassReconError):
    """Clicked points could not be matched to a glass instance."""


class DatasetError(GlassReconError):
    """A dataset file is missing, unreadable or inconsistent with its sample."""


class AlignmentError(GlassReconError):
    """A prior could not be aligned to the sensor depth."""


class PriorError(GlassReconError):
    """A depth-prior model or a precomputed prior is missing, corrupt or unusable."""


class MaskError(GlassReconError):
    """A glass mask given as polygons or a PNG is invalid; ``field`` names the offending
    part of the input (``instances[0].polygons[1][2]``, ``png``) when there is one."""

    def __init__(self, message: str, *, field: str | None = None) -> None:
        super().__init__(f"{field}: {message}" if field else message)
        self.field = field
        self.reason = message


class SegmentationError(GlassReconError):
    """A segmentation model (Segment Anything ONNX export) is missing, corrupt or unusable,
    or its prompt is invalid."""
