"""What a depth prior is: a :class:`PriorMap` (the dense map at the image's size, its
:data:`~glassrecon_core.conventions.Space` and whether it is metric) and the
:class:`DepthPrior` protocol every runner implements."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from glassrecon_core.conventions import SPACES, Space
from glassrecon_core.errors import PriorError

__all__ = ["DepthPrior", "PriorMap", "check_rgb"]


@dataclass(frozen=True, eq=False)
class PriorMap:
    """A dense prior at the image's size.

    values: (H, W) float32; relative disparity or depth (unitless, up to scale and shift)
    or, when ``metric``, depth in meters. NaN = no prediction at that pixel.
    space: "depth" or "disparity". metric: True when values are metric depth (meters).
    """

    values: npt.NDArray[np.float32]
    space: Space
    metric: bool = False

    def __post_init__(self) -> None:
        v = self.values
        if not isinstance(v, np.ndarray) or v.ndim != 2 or v.dtype != np.float32:
            desc = f"{v.dtype} {v.shape}" if isinstance(v, np.ndarray) else type(v).__name__
            raise PriorError(f"prior values must be a (H, W) float32 array, got {desc}")
        if self.space not in SPACES:
            raise PriorError(f"prior space must be 'depth' or 'disparity', got {self.space!r}")
        if self.metric and self.space != "depth":
            raise PriorError("a metric prior must be in depth space (meters)")

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W)."""
        return (int(self.values.shape[0]), int(self.values.shape[1]))


@runtime_checkable
class DepthPrior(Protocol):
    """Anything that turns an RGB image into a :class:`PriorMap`.

    ``space`` and ``metric`` describe every map it returns; ``cache_key`` is a file-name-safe
    string (letters, digits, ``._-``) that changes whenever the model or a setting that
    changes its output changes (used by :class:`PriorCache`).
    """

    @property
    def space(self) -> Space: ...

    @property
    def metric(self) -> bool: ...

    @property
    def cache_key(self) -> str: ...

    def predict(self, rgb: npt.NDArray[np.uint8], /) -> PriorMap:
        """rgb: (H, W, 3) uint8, RGB order. Returns a PriorMap of shape (H, W)."""
        ...


def check_rgb(rgb: Any) -> npt.NDArray[np.uint8]:
    """``rgb`` if it is an image a prior takes: (H, W, 3) uint8 RGB, H, W >= 1; else PriorError."""
    if (
        not isinstance(rgb, np.ndarray)
        or rgb.dtype != np.uint8
        or rgb.ndim != 3
        or rgb.shape[2] != 3
        or rgb.shape[0] < 1
        or rgb.shape[1] < 1
    ):
        desc = f"{rgb.dtype} {rgb.shape}" if isinstance(rgb, np.ndarray) else type(rgb).__name__
        raise PriorError(f"image must be a (H, W, 3) uint8 RGB array, got {desc}")
    return rgb
