"""Exception types of GlassRecon.

Every error raised on user input is a subclass of :class:`GlassReconError`, itself a
``ValueError``, so callers can catch the whole family with one ``except`` and the CLI
and the web layer can map it to a one-line message or an HTTP error.
"""

from __future__ import annotations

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
]


class GlassReconError(ValueError):
    """Base class of every error GlassRecon raises on bad input."""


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
