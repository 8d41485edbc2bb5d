"""Monocular depth priors: what a prior is (:mod:`.base`), the model presets and their pure
pre- and post-processing (:mod:`.presets`), the ONNX runner (:mod:`.onnx`) and the
prediction cache (:mod:`.cache`).

A prior is a dense map the alignment step fits to the sensor depth. Every runner
implements :class:`DepthPrior`: ``predict(rgb)`` takes an RGB image (H, W, 3) uint8 and
returns a :class:`PriorMap` at the image's size, tagged with its ``space`` ("disparity" for
Depth Anything V2, "depth" otherwise, or for any metric model) and whether it is metric
(meters, usable unaligned). ``onnxruntime`` is imported only when a runner is built.
"""

from .base import DepthPrior, PriorMap
from .cache import CACHE_DIR, PriorCache, image_sha256, prior_cache_dir
from .onnx import OnnxDepthPrior, model_sha256, onnx_session
from .presets import (
    DA3_SIZE,
    DAV2_SIZE,
    IMAGENET_MEAN,
    IMAGENET_STD,
    MOGE_MASK_THRESHOLD,
    MOGE_NUM_TOKENS,
    PATCH_SIZE,
    PRESETS,
    Preset,
    model_input_hw,
    postprocess,
    preprocess,
    resize_map,
    space_of,
)

__all__ = [
    "CACHE_DIR",
    "DA3_SIZE",
    "DAV2_SIZE",
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "MOGE_MASK_THRESHOLD",
    "MOGE_NUM_TOKENS",
    "PATCH_SIZE",
    "PRESETS",
    "DepthPrior",
    "OnnxDepthPrior",
    "Preset",
    "PriorCache",
    "PriorMap",
    "image_sha256",
    "model_input_hw",
    "model_sha256",
    "onnx_session",
    "postprocess",
    "preprocess",
    "prior_cache_dir",
    "resize_map",
    "space_of",
]
