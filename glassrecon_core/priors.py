"""Monocular depth priors: ONNX runners for Depth Anything V2 / 3 and MoGe exports, and a cache.

A prior is a dense map the alignment step fits to the sensor depth. Every runner here
implements :class:`DepthPrior`: ``predict(rgb)`` takes an RGB image (H, W, 3) uint8 and
returns a :class:`PriorMap` at the image's size, tagged with its ``space`` ("disparity"
for Depth Anything V2, "depth" otherwise, or for any metric model) and whether it is
metric (meters, usable unaligned).

:class:`OnnxDepthPrior` reads the image input and the output(s) of an ``.onnx`` file
(names, ranks, fixed or symbolic sizes) and picks the input size, normalisation and
output handling from a preset:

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
alignment treats as invalid, exactly like a precomputed prior's NaN.

The code never downloads anything: models are local files the user brought (see
``docs/priors.md``). ``onnxruntime`` is imported only when a runner is built.

:class:`PriorCache` stores predictions as ``.npy`` files keyed by the model file's
SHA-256 (plus the preset settings) and the image's SHA-256, so the app computes a prior
once per image.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol, runtime_checkable

import cv2
import numpy as np
import numpy.typing as npt

from .dataset import write_npy
from .errors import GlassReconError, PriorError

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
    "Space",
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

Preset = Literal["dav2", "da3", "moge"]
Space = Literal["depth", "disparity"]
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
#: Where the app keeps cached predictions, relative to the dataset root.
CACHE_DIR = ".glassrecon/prior-cache"

_CACHE_KEY_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,159}")  # fullmatch


def space_of(preset: Preset, *, metric: bool = False) -> Space:
    """Space of a preset's output: Depth Anything V2's relative output is disparity; every
    other preset, and every metric model (meters), is depth."""
    _check_preset(preset)
    return "disparity" if preset == "dav2" and not metric else "depth"


def _check_preset(preset: str) -> None:
    if preset not in PRESETS:
        raise PriorError(f"unknown prior preset {preset!r}: use one of {', '.join(PRESETS)}")


# ---------------------------------------------------------------- results and protocol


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
        if self.space not in ("depth", "disparity"):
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


# ---------------------------------------------------------------- hashing

_MODEL_HASHES: dict[tuple[str, int, int], str] = {}
_MODEL_HASH_LOCK = threading.Lock()


def model_sha256(path: str | Path) -> str:
    """SHA-256 (hex) of a model file's bytes, computed once per (path, mtime, size)."""
    p = Path(path)
    try:
        st = p.stat()
        key = (str(p.resolve()), st.st_mtime_ns, st.st_size)
    except OSError as exc:
        raise PriorError(f"{p}: model file not readable ({exc.strerror or exc})") from None
    with _MODEL_HASH_LOCK:
        cached = _MODEL_HASHES.get(key)
    if cached is not None:
        return cached
    h = hashlib.sha256()
    try:
        with open(p, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except OSError as exc:
        raise PriorError(f"{p}: model file not readable ({exc.strerror or exc})") from None
    digest = h.hexdigest()
    with _MODEL_HASH_LOCK:
        _MODEL_HASHES[key] = digest
    return digest


def image_sha256(rgb: npt.NDArray[Any]) -> str:
    """SHA-256 (hex) of an image's shape, dtype and pixel bytes (rgb: (H, W, 3) uint8)."""
    a = np.ascontiguousarray(rgb)
    h = hashlib.sha256(f"{a.dtype.str}:{'x'.join(map(str, a.shape))}:".encode())
    h.update(a.data)
    return h.hexdigest()


# ---------------------------------------------------------------- pure pre/post-processing


def _check_rgb(rgb: Any) -> npt.NDArray[np.uint8]:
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
    _check_preset(preset)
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
    _check_preset(preset)
    img = _check_rgb(rgb)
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


_ALLOWED_SHAPES = {
    ("dav2", "map"): "(1, H, W) or (1, 1, H, W)",
    ("da3", "map"): "(1, H, W), (1, 1, H, W) or (1, N, H, W)",
    ("moge", "map"): "(1, H, W) or (1, 1, H, W)",
    ("moge", "points"): "(1, H, W, 3)",
}


def _fmt_shape(shape: Sequence[Any]) -> str:
    dims = [str(d) if isinstance(d, int) else (str(d) if d else "?") for d in shape]
    return "(" + ", ".join(dims) + ("," if len(dims) == 1 else "") + ")"


def _shape_ok(shape: Sequence[Any], preset: Preset, kind: OutputKind) -> bool:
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
    if not _shape_ok(a.shape, preset, kind) or a.shape[-1] < 1 or a.size == 0:
        raise PriorError(
            f"expected an output of shape {_ALLOWED_SHAPES[(preset, kind)]}, "
            f"found {_fmt_shape(a.shape)}"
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
    _check_preset(preset)
    m = _extract_map(output, preset, kind)
    if mask is not None:
        mk = np.asarray(mask, dtype=np.float32)
        while mk.ndim > 2 and mk.shape[0] == 1:
            mk = mk[0]
        if mk.ndim != 2:
            raise PriorError(
                f"expected a mask output of shape (1, H, W), found {_fmt_shape(np.shape(mask))}"
            )
        if mk.shape != m.shape:
            mk = np.asarray(
                cv2.resize(mk, (m.shape[1], m.shape[0]), interpolation=cv2.INTER_NEAREST),
                np.float32,
            )
        m = np.where(mk > MOGE_MASK_THRESHOLD, m, np.float32(np.nan))
    return resize_map(m, image_hw)


# ---------------------------------------------------------------- the ONNX runner


def _one_line(exc: BaseException, limit: int = 240) -> str:
    msg = " ".join(str(exc).split()) or type(exc).__name__
    return msg if len(msg) <= limit else msg[: limit - 3] + "..."


def _dim(d: Any) -> int | None:
    return d if isinstance(d, int) and d > 0 else None


_FLOAT_TYPES = {"tensor(float)": np.float32, "tensor(float16)": np.float16}
_INT_TYPES = {"tensor(int64)": np.int64, "tensor(int32)": np.int32}


def onnx_session(
    path: str | Path,
    *,
    providers: Sequence[str] | None = None,
    threads: int | None = None,
    error: type[GlassReconError] = PriorError,
) -> Any:
    """An ``onnxruntime.InferenceSession`` of the model file ``path``.

    providers: execution providers (None: CUDA when onnxruntime offers it, then CPU).
    threads: intra-op threads (None: onnxruntime's default). A missing onnxruntime, an
    unavailable provider or a file that is not a loadable model raise ``error`` (one line
    naming the file)."""
    try:
        import onnxruntime as ort
    except ImportError:  # pragma: no cover - onnxruntime is a dependency
        raise error(
            f"{path}: onnxruntime is not installed (pip install onnxruntime, or "
            "onnxruntime-gpu for CUDA)"
        ) from None
    available = list(ort.get_available_providers())
    if providers is None:
        chosen = [p for p in ("CUDAExecutionProvider", "CPUExecutionProvider") if p in available]
    else:
        chosen = list(providers)
        missing = [p for p in chosen if p not in available]
        if missing or not chosen:
            raise error(
                f"{path}: execution provider(s) {', '.join(missing) or '(none)'} not "
                f"available; onnxruntime offers {', '.join(available)}"
            )
    opts = ort.SessionOptions()
    opts.log_severity_level = 3
    if threads is not None:
        opts.intra_op_num_threads = int(threads)
        opts.inter_op_num_threads = 1
    try:
        return ort.InferenceSession(str(path), sess_options=opts, providers=chosen)
    except Exception as exc:  # onnxruntime raises its own (pybind) exception types
        raise error(f"{path}: not a loadable ONNX model ({_one_line(exc)})") from None


class OnnxDepthPrior:
    """A depth prior from a local ONNX export, run with onnxruntime.

    model_path: the ``.onnx`` file. preset: "dav2" | "da3" | "moge" (see the module
    docstring for what each expects). metric: the model outputs metric depth in meters
    (e.g. a Depth Anything V2 metric export); its space is then "depth". threads:
    onnxruntime intra-op threads (None: onnxruntime's default). providers: execution
    providers (None: CUDA when onnxruntime offers it, then CPU). input_size: for
    dynamic-size inputs only, see :func:`model_input_hw`. num_tokens: value fed to a MoGe
    ``num_tokens`` input (default MOGE_NUM_TOKENS).

    Raises PriorError, one line naming the model file and what was expected vs found,
    for a missing or corrupt file, an image input of the wrong rank / channels / type,
    extra inputs, or outputs of a shape the preset cannot use.
    """

    def __init__(
        self,
        model_path: str | Path,
        *,
        preset: Preset,
        metric: bool = False,
        threads: int | None = None,
        providers: Sequence[str] | None = None,
        input_size: int | tuple[int, int] | None = None,
        num_tokens: int | None = None,
    ) -> None:
        _check_preset(preset)
        path = Path(model_path)
        self.model_path = path
        self.preset: Preset = preset
        self._metric = bool(metric)
        self.input_size = input_size
        self.num_tokens = MOGE_NUM_TOKENS if num_tokens is None else int(num_tokens)
        if not path.exists():
            raise PriorError(f"{path}: model file not found")
        if not path.is_file():
            raise PriorError(f"{path}: model path is not a file")
        if threads is not None and int(threads) < 1:
            raise PriorError(f"{path}: threads must be >= 1, got {threads}")
        if self.num_tokens < 1:
            raise PriorError(f"{path}: num_tokens must be >= 1, got {num_tokens}")
        self._check_input_size(input_size)

        self._session = onnx_session(path, providers=providers, threads=threads)
        self.providers: tuple[str, ...] = tuple(self._session.get_providers())
        self._inspect_inputs()
        self._inspect_outputs()
        self._cache_key: str | None = None

    # ----------------------------------------------------------- properties

    @property
    def space(self) -> Space:
        """"disparity" for a relative dav2 model, else "depth"."""
        return space_of(self.preset, metric=self._metric)

    @property
    def metric(self) -> bool:
        """True when the model outputs metric depth (meters)."""
        return self._metric

    @property
    def model_sha256(self) -> str:
        """SHA-256 (hex) of the model file (computed once per path, mtime and size)."""
        return model_sha256(self.model_path)

    @property
    def cache_key(self) -> str:
        """``<model sha256>-<preset>-<settings digest>``: changes with the model file, the
        preset and any setting that changes the output (input size, num_tokens)."""
        if self._cache_key is None:
            settings = json.dumps(
                {"preset": self.preset, "input_size": self.input_size,
                 "num_tokens": self.num_tokens if self._tokens_input else None},
                sort_keys=True,
            )
            digest = hashlib.sha256(settings.encode()).hexdigest()[:12]
            self._cache_key = f"{self.model_sha256}-{self.preset}-{digest}"
        return self._cache_key

    def describe(self) -> dict[str, Any]:
        """What was read from the model: input / output names and shapes, chosen output."""
        return {
            "model": self.model_path.name,
            "preset": self.preset,
            "input": {"name": self.input_name, "shape": list(self.input_shape)},
            "output": {"name": self.output_name, "kind": self.output_kind},
            "mask_output": self.mask_name,
            "providers": list(self.providers),
        }

    # ----------------------------------------------------------- inspection

    def _err(self, what: str) -> PriorError:
        return PriorError(f"{self.model_path}: preset '{self.preset}' {what}")

    def _check_input_size(self, input_size: int | tuple[int, int] | None) -> None:
        if input_size is None:
            return
        sides = input_size if isinstance(input_size, tuple) else (input_size,)
        if len(sides) not in (1, 2) or any(not isinstance(s, int) or s < 1 for s in sides):
            raise PriorError(
                f"{self.model_path}: input_size must be a positive int or (h, w), got {input_size!r}"
            )
        if isinstance(input_size, tuple) and self.preset != "moge":
            if any(s % PATCH_SIZE for s in input_size):
                raise PriorError(
                    f"{self.model_path}: preset '{self.preset}' needs input sides that are "
                    f"multiples of {PATCH_SIZE}, got {input_size[0]}x{input_size[1]} (h x w)"
                )

    def _inspect_inputs(self) -> None:
        inputs = list(self._session.get_inputs())
        images = [i for i in inputs if i.type in _FLOAT_TYPES]
        tokens = [
            i for i in inputs
            if self.preset == "moge" and i.type in _INT_TYPES and "token" in i.name.lower()
        ]
        others = [i for i in inputs if i not in images and i not in tokens]
        if len(images) != 1 or others or len(tokens) > 1:
            found = ", ".join(f"'{i.name}' {i.type} {_fmt_shape(i.shape)}" for i in inputs)
            want = "one float32 image input" + (
                " (and optionally an int64 'num_tokens')" if self.preset == "moge" else ""
            )
            raise self._err(f"expects {want}, found {len(inputs)} input(s): {found or 'none'}")
        inp = images[0]
        shape = list(inp.shape)
        self.input_name: str = inp.name
        self.input_shape: tuple[int | str | None, ...] = tuple(shape)
        self._input_dtype = _FLOAT_TYPES[inp.type]
        self._tokens_input: str | None = tokens[0].name if tokens else None
        self._tokens_dtype = _INT_TYPES[tokens[0].type] if tokens else np.int64
        self._tokens_rank = len(tokens[0].shape) if tokens else 0
        if self.preset == "da3":
            expected = "(1, 3, H, W) or (1, N, 3, H, W)"
            ranks: tuple[int, ...] = (4, 5)
        else:
            expected = "(1, 3, H, W)"
            ranks = (4,)
        found = f"'{inp.name}' with shape {_fmt_shape(shape)} (rank {len(shape)})"
        if len(shape) not in ranks:
            raise self._err(f"expects an image input of shape {expected}, found {found}")
        batch, chan = _dim(shape[0]), _dim(shape[-3])
        if (batch not in (None, 1)) or (chan not in (None, 3)):
            raise self._err(f"expects an image input of shape {expected}, found {found}")
        self.num_views = 1
        if len(shape) == 5:
            self.num_views = _dim(shape[1]) or 1
        self.model_hw: tuple[int | None, int | None] = (_dim(shape[-2]), _dim(shape[-1]))
        fixed = [d for d in self.model_hw if d is not None]
        if self.preset != "moge" and any(d % PATCH_SIZE for d in fixed):
            raise self._err(
                f"expects input sides that are multiples of {PATCH_SIZE}, found {found}"
            )
        if self.input_size is not None and len(fixed) == 2:
            want_hw = self.input_size if isinstance(self.input_size, tuple) else None
            if want_hw is None or tuple(want_hw) != tuple(fixed):
                raise PriorError(
                    f"{self.model_path}: the model's input size is fixed at "
                    f"{fixed[1]}x{fixed[0]}; input_size={self.input_size!r} cannot change it"
                )

    def _inspect_outputs(self) -> None:
        outputs = list(self._session.get_outputs())
        by_name = {o.name.lower(): o for o in outputs}

        def depthish(o: Any) -> bool:
            n = o.name.lower()
            return "depth" in n and "conf" not in n

        def desc() -> str:
            return ", ".join(f"'{o.name}' {_fmt_shape(o.shape)}" for o in outputs) or "none"

        chosen: Any = None
        kind: OutputKind = "map"
        self.mask_name: str | None = None
        if self.preset == "moge":
            depth = [o for o in outputs if depthish(o) and _shape_ok(o.shape, "moge", "map")]
            points = [o for o in outputs if _shape_ok(o.shape, "moge", "points")]
            named = [o for o in points if "point" in o.name.lower()]
            if depth:
                chosen = depth[0]
            elif named or points:
                chosen, kind = (named or points)[0], "points"
            else:
                raise self._err(
                    "expects a points output of shape (1, H, W, 3) or a depth output of shape "
                    f"(1, H, W), found {desc()}"
                )
            mask = by_name.get("mask")
            if mask is not None and len(mask.shape) == 3:
                self.mask_name = mask.name
        else:
            if len(outputs) == 1:
                chosen = outputs[0]
            else:
                chosen = by_name.get("depth") or next(
                    (o for o in outputs if depthish(o)), outputs[0] if outputs else None
                )
            if chosen is None or not _shape_ok(chosen.shape, self.preset, "map"):
                raise self._err(
                    f"expects an output of shape {_ALLOWED_SHAPES[(self.preset, 'map')]}, "
                    f"found {desc()}"
                )
        self.output_name: str = chosen.name
        self.output_kind: OutputKind = kind

    # ----------------------------------------------------------- inference

    def input_hw(self, image_hw: tuple[int, int]) -> tuple[int, int]:
        """(h, w) of the network input for an image of (H, W) pixels."""
        return model_input_hw(
            image_hw, preset=self.preset, model_hw=self.model_hw, input_size=self.input_size
        )

    def predict(self, rgb: npt.NDArray[np.uint8], /) -> PriorMap:
        """Prior of ``rgb`` (H, W, 3) uint8 RGB: a PriorMap (H, W) float32 in
        :attr:`space` (relative, or meters when :attr:`metric`); NaN = no prediction."""
        img = _check_rgb(rgb)
        image_hw = (int(img.shape[0]), int(img.shape[1]))
        hw = self.input_hw(image_hw)
        x = preprocess(img, preset=self.preset, input_hw=hw)
        if len(self.input_shape) == 5:
            x = np.repeat(x[:, None], self.num_views, axis=1)
        if self._input_dtype != np.float32:
            x = x.astype(self._input_dtype)
        feeds: dict[str, Any] = {self.input_name: x}
        if self._tokens_input is not None:
            tok = np.asarray(self.num_tokens, dtype=self._tokens_dtype)
            feeds[self._tokens_input] = tok.reshape((1,) * self._tokens_rank)
        names = [self.output_name] + ([self.mask_name] if self.mask_name else [])
        try:
            outs = self._session.run(names, feeds)
        except Exception as exc:  # onnxruntime's own exception types
            raise PriorError(
                f"{self.model_path}: inference failed on a {hw[1]}x{hw[0]} input "
                f"({_one_line(exc)})"
            ) from None
        try:
            values = postprocess(
                outs[0], preset=self.preset, image_hw=image_hw, kind=self.output_kind,
                mask=outs[1] if self.mask_name else None,
            )
        except PriorError as exc:
            raise self._err(f"output '{self.output_name}': {exc}") from None
        return PriorMap(values=values, space=self.space, metric=self._metric)

    def __repr__(self) -> str:
        return (
            f"OnnxDepthPrior({str(self.model_path)!r}, preset={self.preset!r}, "
            f"metric={self._metric}, providers={list(self.providers)})"
        )


# ---------------------------------------------------------------- cache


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
        return self.directory / key / f"{image_sha256(_check_rgb(rgb))}.npy"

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
