"""The model presets (Depth Anything V2 / 3, MoGe): what each expects and returns, and the
pure pre- and post-processing around a network run.

========  ==============================  ======================================  =========
preset    input                           output                                  space
========  ==============================  ======================================  =========
dav2      (1, 3, H, W); fixed: as given;  (1, H, W) or (1, 1, H, W)               disparity
          dynamic: keep aspect, short
          side >= 518, multiples of 14;
          RGB / 255, ImageNet mean/std
da3       (1, 3, H, W) or (1, N, 3, H, W); (1, H, W), (1, 1, H, W), (1, N, H, W):   depth
          fixed: as given; dynamic:       the first view
          504 x 504; ImageNet mean/std
moge      (1, 3, H, W) [+ num_tokens];    a depth output (1, H, W) if present,    depth
          fixed: as given; dynamic: the   else points (1, H, W, 3) -> z; a
          image's own size; RGB / 255     ``mask`` output < 0.5 -> NaN
========  ==============================  ======================================  =========

Pre- and post-processing are pure functions (:func:`model_input_hw`, :func:`preprocess`,
:func:`postprocess`, :func:`resize_map`) so they can be tested and timed alone. The output
is resized back to the image size with bilinear interpolation (``cv2.INTER_LINEAR``).
Non-finite model values stay non-finite (NaN): they mark "no prediction", which the
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal

import cv2
import numpy as np
import numpy.typing as npt

from glassrecon_core.conventions import Space
from glassrecon_core.errors import PriorError

from .base import check_rgb

__all__ = [
    "DA3_SIZE",
    "DAV2_SIZE",
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "MOGE_MASK_THRESHOLD",
    "MOGE_NUM_TOKENS",
    "OUTPUT_SHAPES",
    "PATCH_SIZE",
    "PRESETS",
    "OutputKind",
    "Preset",
    "check_preset",
    "fmt_shape",
    "model_input_hw",
    "output_shape_ok",
    "postprocess",
    "preprocess",
    "resize_map",
    "space_of",
]

Preset = Literal["dav2", "da3", "moge"]
#: What a model output holds: a depth / disparity ``map`` or MoGe's 3-D ``points``.
OutputKind = Literal["map", "points"]

PRESETS: tuple[Preset, ...] = ("dav2", "da3", "moge")
#: ViT patch size of the DINOv2 backbones (Depth Anything V2 / 3): input sides are multiples.
PATCH_SIZE = 14
#: Depth Anything V2: the short side of a dynamic-size input is at least this (pixels).
DAV2_SIZE = 518
#: Depth Anything 3: side of the square input of a dynamic-size export (pixels).
DA3_SIZE = 504
#: MoGe: ViT tokens fed to a ``num_tokens`` input (upstream ``infer`` default of MoGe v1 and
#: the top of the suggested 1200..2500 range).
MOGE_NUM_TOKENS = 2500
#: MoGe: pixels whose ``mask`` output is at or below this have no prediction (upstream infer).
MOGE_MASK_THRESHOLD = 0.5
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def space_of(preset: Preset, *, metric: bool = False) -> Space:
    """Space of a preset's output: Depth Anything V2's relative output is disparity; every
    other preset, and every metric model (meters), is depth."""
    check_preset(preset)
    return "disparity" if preset == "dav2" and not metric else "depth"


def check_preset(preset: str) -> None:
    """Raise PriorError unless ``preset`` is one of :data:`PRESETS`."""
    if preset not in PRESETS:
        raise PriorError(f"unknown prior preset {preset!r}: use one of {', '.join(PRESETS)}")


def _multiple_lower_bound(x: float, p: int, min_val: int) -> int:
    # Depth Anything V2's Resize(ensure_multiple_of=14, resize_method="lower_bound").
    y = int(np.round(x / p)) * p
    if y < min_val:
        y = math.ceil(x / p) * p
    return max(y, p)


def model_input_hw(
    image_hw: tuple[int, int],
    *,
    preset: Preset,
    model_hw: tuple[int | None, int | None] = (None, None),
    input_size: int | tuple[int, int] | None = None,
) -> tuple[int, int]:
    """(h, w) in pixels of the network input for an image of ``image_hw`` (H, W).

    model_hw: the model's fixed input height / width, None where it is dynamic. Fixed
    sides are always used as they are. For dynamic sides, ``input_size`` (an int, or an
    exact (h, w)) overrides the preset's rule:

    - dav2: keep aspect, short side >= ``input_size`` (default 518), each side a multiple
      of 14 (upstream ``lower_bound`` resize);
    - da3: a square ``input_size`` x ``input_size`` (default 504);
    - moge: the image's own size (MoGe resizes to its token grid inside the network), or,
      with an int ``input_size``, keep aspect with that short side.
    """
    check_preset(preset)
    H, W = int(image_hw[0]), int(image_hw[1])
    mh, mw = model_hw
    if mh is not None and mw is not None:
        return (int(mh), int(mw))
    if isinstance(input_size, tuple):
        h, w = int(input_size[0]), int(input_size[1])
    elif preset == "dav2":
        s = DAV2_SIZE if input_size is None else int(input_size)
        scale = max(s / H, s / W)
        h = _multiple_lower_bound(H * scale, PATCH_SIZE, s)
        w = _multiple_lower_bound(W * scale, PATCH_SIZE, s)
    elif preset == "da3":
        s = DA3_SIZE if input_size is None else int(input_size)
        h = w = s
    elif input_size is None:
        h, w = H, W
    else:
        scale = int(input_size) / min(H, W)
        h, w = max(1, round(H * scale)), max(1, round(W * scale))
    return (int(mh) if mh is not None else h, int(mw) if mw is not None else w)


def _norm_params(preset: Preset) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """Per-channel (scale, offset) with x_norm = uint8 * scale - offset."""
    if preset == "moge":  # MoGe normalises inside the network; it takes RGB in [0, 1]
        return np.full(3, 1 / 255, np.float32), np.zeros(3, np.float32)
    mean = np.asarray(IMAGENET_MEAN, np.float64)
    std = np.asarray(IMAGENET_STD, np.float64)
    return (1 / (255 * std)).astype(np.float32), (mean / std).astype(np.float32)


def preprocess(
    rgb: npt.NDArray[np.uint8], *, preset: Preset, input_hw: tuple[int, int]
) -> npt.NDArray[np.float32]:
    """Network input (1, 3, h, w) float32 from rgb (H, W, 3) uint8 RGB.

    Resized to ``input_hw`` = (h, w) (aspect as given: see :func:`model_input_hw`) with
    cubic interpolation for dav2 (upstream), for da3 / moge cubic when enlarging and area
    when shrinking (upstream DA3); then RGB / 255, and for dav2 / da3 the ImageNet
    normalisation (x - mean) / std per channel, channel order R, G, B.
    """
    check_preset(preset)
    img = check_rgb(rgb)
    h, w = int(input_hw[0]), int(input_hw[1])
    if h < 1 or w < 1:
        raise PriorError(f"network input size must be positive, got {w}x{h}")
    H, W = img.shape[:2]
    if (H, W) != (h, w):
        enlarge = h > H or w > W
        interp = cv2.INTER_CUBIC if preset == "dav2" or enlarge else cv2.INTER_AREA
        img = np.asarray(cv2.resize(img, (w, h), interpolation=interp), dtype=np.uint8)
    scale, offset = _norm_params(preset)
    out = np.empty((1, 3, h, w), np.float32)
    for c in range(3):
        dst = out[0, c]
        np.multiply(img[:, :, c], scale[c], out=dst)
        if offset[c]:
            np.subtract(dst, offset[c], out=dst)
    return out


#: The output shapes each (preset, output kind) accepts, as text for error messages.
OUTPUT_SHAPES = {
    ("dav2", "map"): "(1, H, W) or (1, 1, H, W)",
    ("da3", "map"): "(1, H, W), (1, 1, H, W) or (1, N, H, W)",
    ("moge", "map"): "(1, H, W) or (1, 1, H, W)",
    ("moge", "points"): "(1, H, W, 3)",
}


def fmt_shape(shape: Sequence[Any]) -> str:
    """A (possibly symbolic) tensor shape as text: ``(1, 3, ?, ?)``."""
    dims = [str(d) if isinstance(d, int) else (str(d) if d else "?") for d in shape]
    return "(" + ", ".join(dims) + ("," if len(dims) == 1 else "") + ")"


def output_shape_ok(shape: Sequence[Any], preset: Preset, kind: OutputKind) -> bool:
    """Whether a (possibly symbolic: str / None dims) output shape fits the preset."""

    def is_(d: Any, v: int) -> bool:
        return not isinstance(d, int) or d == v

    r = len(shape)
    if kind == "points":
        return r == 4 and is_(shape[0], 1) and is_(shape[3], 3)
    if r == 3:
        return is_(shape[0], 1)
    if r == 4:
        if shape[3] == 3 and shape[1] != 1:  # (1, H, W, 3) is a point map, not a depth map
            return False
        return is_(shape[0], 1) and (preset == "da3" or is_(shape[1], 1))
    return False


def _extract_map(
    output: npt.NDArray[Any], preset: Preset, kind: OutputKind
) -> npt.NDArray[np.float32]:
    a = np.asarray(output)
    if not output_shape_ok(a.shape, preset, kind) or a.shape[-1] < 1 or a.size == 0:
        raise PriorError(
            f"expected an output of shape {OUTPUT_SHAPES[(preset, kind)]}, "
            f"found {fmt_shape(a.shape)}"
        )
    if kind == "points":
        m = a[0, :, :, 2]
    elif a.ndim == 4:
        m = a[0, 0]  # first view (da3) or the single channel
    else:
        m = a[0]
    return np.asarray(m, dtype=np.float32)


def resize_map(
    values: npt.NDArray[np.floating[Any]], image_hw: tuple[int, int]
) -> npt.NDArray[np.float32]:
    """Resize a map (h, w) float to ``image_hw`` (H, W) float32, bilinear (cv2.INTER_LINEAR).

    Non-finite values do not bleed: they are left out of the interpolation, and an output
    pixel is NaN where its nearest source pixel is non-finite.
    """
    v = np.asarray(values, dtype=np.float32)
    H, W = int(image_hw[0]), int(image_hw[1])
    finite = np.isfinite(v)
    all_finite = bool(finite.all())
    if v.shape == (H, W):
        return v.copy() if all_finite else np.where(finite, v, np.float32(np.nan))
    if all_finite:
        return np.asarray(cv2.resize(v, (W, H), interpolation=cv2.INTER_LINEAR), np.float32)
    wgt = finite.astype(np.float32)
    num = cv2.resize(np.where(finite, v, np.float32(0)), (W, H), interpolation=cv2.INTER_LINEAR)
    den = cv2.resize(wgt, (W, H), interpolation=cv2.INTER_LINEAR)
    near = cv2.resize(finite.astype(np.uint8), (W, H), interpolation=cv2.INTER_NEAREST) > 0
    ok = near & (den > 0)
    out = np.full((H, W), np.nan, np.float32)
    np.divide(num, den, out=out, where=ok)
    return out


def postprocess(
    output: npt.NDArray[Any],
    *,
    preset: Preset,
    image_hw: tuple[int, int],
    kind: OutputKind = "map",
    mask: npt.NDArray[Any] | None = None,
) -> npt.NDArray[np.float32]:
    """The prior (H, W) float32 at the image's size ``image_hw`` from a raw model output.

    output: dav2 (1, h, w) or (1, 1, h, w); da3 (1, h, w) or (1, N, h, w) (view 0 is
    taken); moge ``kind="map"`` (1, h, w) / (1, 1, h, w) or ``kind="points"`` (1, h, w, 3)
    (z is taken). mask (moge): (1, h, w) probability; pixels <= MOGE_MASK_THRESHOLD
    become NaN. Then bilinear resize to (H, W) (:func:`resize_map`). Raises PriorError
    (expected vs found shape) for any other shape.
    """
    check_preset(preset)
    m = _extract_map(output, preset, kind)
    if mask is not None:
        mk = np.asarray(mask, dtype=np.float32)
        while mk.ndim > 2 and mk.shape[0] == 1:
            mk = mk[0]
        if mk.ndim != 2:
            raise PriorError(
                f"expected a mask output of shape (1, H, W), found {fmt_shape(np.shape(mask))}"
            )
        if mk.shape != m.shape:
            mk = np.asarray(
                cv2.resize(mk, (m.shape[1], m.shape[0]), interpolation=cv2.INTER_NEAREST),
                np.float32,
            )
        m = np.where(mk > MOGE_MASK_THRESHOLD, m, np.float32(np.nan))
    return resize_map(m, image_hw)
