""":class:`PriorCache`: predictions stored as ``.npy`` files keyed by the prior's
``cache_key`` (for an ONNX model: its file's SHA-256 plus the preset settings) and the
image's SHA-256, so the app computes a prior once per image."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from glassrecon_core.errors import PriorError
from glassrecon_core.io.dataset import write_npy

from .base import DepthPrior, PriorMap, check_rgb

__all__ = ["CACHE_DIR", "PriorCache", "image_sha256", "prior_cache_dir"]

#: Where the app keeps cached predictions, relative to the dataset root.
CACHE_DIR = ".glassrecon/prior-cache"

_CACHE_KEY_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,159}")  # fullmatch


def image_sha256(rgb: npt.NDArray[Any]) -> str:
    """SHA-256 (hex) of an image's shape, dtype and pixel bytes (rgb: (H, W, 3) uint8)."""
    a = np.ascontiguousarray(rgb)
    h = hashlib.sha256(f"{a.dtype.str}:{'x'.join(map(str, a.shape))}:".encode())
    h.update(a.data)
    return h.hexdigest()


def prior_cache_dir(root: str | Path) -> Path:
    """The app's prediction cache of dataset ``root``: ``root/.glassrecon/prior-cache``."""
    return Path(root) / CACHE_DIR


class PriorCache:
    """Predictions on disk: ``<directory>/<prior.cache_key>/<image sha256>.npy`` (float32
    (H, W), written atomically, so a crash never leaves a half file that reads as valid).

    A file that is unreadable or of the wrong shape counts as a miss and is recomputed.
    ``hits`` and ``misses`` count :meth:`get_or_compute` lookups since construction.
    """

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        self.hits = 0
        self.misses = 0

    def path_for(self, prior: DepthPrior, rgb: npt.NDArray[np.uint8]) -> Path:
        """Where the prediction of ``prior`` for ``rgb`` (H, W, 3) uint8 is stored."""
        key = prior.cache_key
        if not isinstance(key, str) or not _CACHE_KEY_RE.fullmatch(key) or ".." in key:
            raise PriorError(f"prior cache key {key!r} is not a safe folder name")
        return self.directory / key / f"{image_sha256(check_rgb(rgb))}.npy"

    def _load(self, path: Path, shape: tuple[int, int]) -> npt.NDArray[np.float32] | None:
        try:
            arr = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError):
            return None
        if arr.shape != shape or arr.dtype != np.float32:
            return None
        return arr

    def get(self, prior: DepthPrior, rgb: npt.NDArray[np.uint8]) -> PriorMap | None:
        """The cached PriorMap (H, W) of ``rgb``, or None."""
        path = self.path_for(prior, rgb)
        arr = self._load(path, (int(rgb.shape[0]), int(rgb.shape[1])))
        if arr is None:
            return None
        return PriorMap(values=arr, space=prior.space, metric=prior.metric)

    def get_or_compute(self, prior: DepthPrior, rgb: npt.NDArray[np.uint8]) -> PriorMap:
        """The cached prediction of ``prior`` for ``rgb`` (H, W, 3) uint8, else
        ``prior.predict(rgb)``, stored before it is returned."""
        path = self.path_for(prior, rgb)
        arr = self._load(path, (int(rgb.shape[0]), int(rgb.shape[1]))) if path.exists() else None
        if arr is not None:
            self.hits += 1
            return PriorMap(values=arr, space=prior.space, metric=prior.metric)
        self.misses += 1
        result = prior.predict(rgb)
        if result.shape != (int(rgb.shape[0]), int(rgb.shape[1])):
            raise PriorError(
                f"prior returned a {result.shape[1]}x{result.shape[0]} map for a "
                f"{rgb.shape[1]}x{rgb.shape[0]} image"
            )
        try:
            write_npy(path, result.values)
        except OSError as exc:
            raise PriorError(f"{path}: could not write the prior cache ({exc})") from None
        return result
