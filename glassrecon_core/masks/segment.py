"""Interactive segmentation with a local Segment Anything (SAM) ONNX export.

Two models, both local files the user brought (nothing is downloaded; see
``docs/masks.md`` for the export):

- the **image encoder**: one float input ``(1, 3, S, S)`` (S = 1024 for SAM) holding the
  image resized so that its longest side is S (``ResizeLongestSide``: each side
  ``int(side * S / longest + 0.5)``, bilinear), normalised with the ImageNet mean and std
  of 0..255 pixels (SAM's ``pixel_mean`` / ``pixel_std``), zero-padded at the bottom and
  right; one output, the image embeddings ``(1, 256, 64, 64)``;
- the **prompt decoder** as written by the segment-anything repository's
  ``scripts/export_onnx_model.py``: inputs ``image_embeddings (1, 256, 64, 64)``,
  ``point_coords (1, N, 2)`` and ``point_labels (1, N)`` (float32; coordinates in the
  resized S-frame; labels 1 = foreground, 0 = background, 2 / 3 = box corners,
  -1 = padding point), ``mask_input (1, 1, 256, 256)``, ``has_mask_input (1,)`` and
  ``orig_im_size (2,)`` = (H, W); outputs ``masks (1, C, H, W)`` (logits at the image's
  size; C = 1 with ``--return-single-mask``, else 4), ``iou_predictions (1, C)`` and
  ``low_res_masks (1, C, 256, 256)``. The proposal is the mask with the highest predicted
  IoU, thresholded at logit 0 (SAM's ``mask_threshold``).

Image embeddings are cached per image like the depth priors
(:class:`~glassrecon_core.priors.PriorCache`): ``<cache>/<encoder sha256>-sam<S>/<image
sha256>.npy`` on disk, written atomically, plus the last few in memory, so clicks after the
first cost only the decoder. Execution providers are chosen as for the priors
(:func:`~glassrecon_core.priors.onnx_session`: CUDA when available, then CPU).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from glassrecon_core.errors import MaskError, SegmentationError
from glassrecon_core.io.dataset import write_npy
from glassrecon_core.priors import IMAGENET_MEAN, IMAGENET_STD, image_sha256, model_sha256, onnx_session

__all__ = [
    "CACHE_DIR",
    "DECODER_INPUTS",
    "MASK_INPUT_SIZE",
    "MASK_THRESHOLD",
    "MAX_PROMPT_POINTS",
    "SAM_INPUT_SIZE",
    "Proposal",
    "SamSegmenter",
    "check_prompt",
    "preprocess_image",
    "prompt_arrays",
    "resized_hw",
    "segment_cache_dir",
    "transform_coords",
]

#: Side of the SAM encoder's square input (pixels), when the model does not fix it.
SAM_INPUT_SIZE = 1024
#: Side of the decoder's ``mask_input`` (pixels of the low-resolution mask).
MASK_INPUT_SIZE = 256
#: Logits above this are inside the proposal (SAM's ``mask_threshold``).
MASK_THRESHOLD = 0.0
#: Most clicks in one prompt.
MAX_PROMPT_POINTS = 64
#: The names of the decoder inputs of ``scripts/export_onnx_model.py``, in its order.
DECODER_INPUTS = ("image_embeddings", "point_coords", "point_labels", "mask_input",
                  "has_mask_input", "orig_im_size")
#: The rank of each decoder input (all float32), as the export writes them.
_DECODER_RANKS = {"image_embeddings": 4, "point_coords": 3, "point_labels": 2, "mask_input": 4,
                  "has_mask_input": 1, "orig_im_size": 1}
#: Where the app keeps cached embeddings, relative to the dataset root.
CACHE_DIR = ".glassrecon/sam-cache"


def segment_cache_dir(root: str | Path) -> Path:
    """The embedding cache of dataset ``root``: ``root/.glassrecon/sam-cache``."""
    return Path(root) / CACHE_DIR


# ---------------------------------------------------------------- pure pre-processing


def resized_hw(image_hw: tuple[int, int], size: int = SAM_INPUT_SIZE) -> tuple[int, int]:
    """(h, w) of an (H, W) image resized so its longest side is ``size`` (SAM's
    ``ResizeLongestSide.get_preprocess_shape``: ``int(side * scale + 0.5)``)."""
    H, W = int(image_hw[0]), int(image_hw[1])
    scale = size / max(H, W)
    return int(H * scale + 0.5), int(W * scale + 0.5)


def preprocess_image(rgb: npt.NDArray[np.uint8], *, size: int = SAM_INPUT_SIZE
                     ) -> npt.NDArray[np.float32]:
    """Encoder input (1, 3, size, size) float32 from rgb (H, W, 3) uint8 RGB: resized to
    :func:`resized_hw` (bilinear), (x - 255 * mean) / (255 * std) per channel with the
    ImageNet mean / std, then zero-padded at the bottom and right."""
    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8 or min(img.shape[:2]) < 1:
        raise SegmentationError(f"image must be a (H, W, 3) uint8 RGB array, got {img.dtype} {img.shape}")
    h, w = resized_hw(img.shape[:2], size)
    if (h, w) != img.shape[:2]:
        img = np.asarray(cv2.resize(img, (w, h), interpolation=cv2.INTER_LINEAR), np.uint8)
    mean = np.asarray(IMAGENET_MEAN, np.float32) * 255
    std = np.asarray(IMAGENET_STD, np.float32) * 255
    out = np.zeros((1, 3, size, size), np.float32)
    for c in range(3):
        out[0, c, :h, :w] = (img[:, :, c].astype(np.float32) - mean[c]) / std[c]
    return out


def transform_coords(points_uv: npt.ArrayLike, image_hw: tuple[int, int],
                     size: int = SAM_INPUT_SIZE) -> npt.NDArray[np.float32]:
    """(N, 2) float32: [u, v] image pixels scaled into the resized ``size`` frame
    (``ResizeLongestSide.apply_coords``)."""
    pts = np.asarray(points_uv, dtype=np.float64).reshape(-1, 2).copy()
    H, W = int(image_hw[0]), int(image_hw[1])
    h, w = resized_hw((H, W), size)
    pts[:, 0] *= w / W
    pts[:, 1] *= h / H
    return pts.astype(np.float32)


def check_prompt(
    points: Sequence[Sequence[float]],
    labels: Sequence[int],
    box: Sequence[float] | None,
    shape: tuple[int, int],
    *,
    max_points: int = MAX_PROMPT_POINTS,
    size: int = SAM_INPUT_SIZE,
) -> None:
    """Validate a prompt for an image of ``shape`` (H, W); MaskError names the field.

    points: [[u, v], ...] pixels inside the image; labels: one per point, 1 (glass) or 0
    (not glass); box: [u0, v0, u1, v1] inside the image with u0 < u1, v0 < v1, or None.
    At least one point or a box; at most ``max_points`` points. An image whose short side
    SAM's resize to ``size`` (the encoder's input side) would round to 0 pixels is refused
    (MaskError without a field)."""
    h, w = int(shape[0]), int(shape[1])
    if min(resized_hw((h, w), size)) < 1:  # SAM's resize (and its decoder's crop): empty
        raise MaskError(f"the {w}x{h} image is too thin for Segment Anything: its short side "
                        f"resizes to 0 of {size} pixels")

    def inside(u: float, v: float) -> bool:
        return -0.5 <= u <= w - 0.5 and -0.5 <= v <= h - 0.5

    if len(points) > max_points:
        raise MaskError(f"at most {max_points} points", field="points")
    if len(labels) != len(points):
        raise MaskError(f"one label per point: {len(points)} points, {len(labels)} labels",
                        field="labels")
    if not points and box is None:
        raise MaskError("give at least one point or a box", field="points")
    for i, p in enumerate(points):
        if len(p) != 2 or not all(np.isfinite(float(c)) for c in p):
            raise MaskError("must be [u, v] finite numbers", field=f"points[{i}]")
        if not inside(float(p[0]), float(p[1])):
            raise MaskError(f"[{float(p[0]):g}, {float(p[1]):g}] lies outside the {w}x{h} image",
                            field=f"points[{i}]")
    for i, lab in enumerate(labels):
        if isinstance(lab, bool) or lab not in (0, 1):
            raise MaskError("must be 1 (glass) or 0 (not glass)", field=f"labels[{i}]")
    if box is not None:
        b = [float(x) for x in box]
        if len(b) != 4 or not all(np.isfinite(b)):
            raise MaskError("must be [u0, v0, u1, v1] finite numbers", field="box")
        if not (inside(b[0], b[1]) and inside(b[2], b[3])):
            raise MaskError(f"{b} lies outside the {w}x{h} image", field="box")
        if not (b[0] < b[2] and b[1] < b[3]):
            raise MaskError("needs u0 < u1 and v0 < v1", field="box")


def prompt_arrays(
    points: npt.ArrayLike,
    labels: npt.ArrayLike,
    box: Sequence[float] | None,
    image_hw: tuple[int, int],
    size: int = SAM_INPUT_SIZE,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """Decoder ``point_coords`` (1, M, 2) and ``point_labels`` (1, M) float32 of a prompt,
    as SAM's ONNX example builds them: the clicks, then the box as two corners (labels 2
    and 3), or without a box a padding point (0, 0) with label -1; coordinates in the
    resized frame (:func:`transform_coords`)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    labs = np.asarray(labels, dtype=np.float32).reshape(-1)
    if box is not None:
        b = np.asarray(box, dtype=np.float64).reshape(2, 2)
        pts = np.concatenate([pts, b], axis=0)
        labs = np.concatenate([labs, np.array([2, 3], np.float32)])
    else:
        pts = np.concatenate([pts, np.zeros((1, 2))], axis=0)
        labs = np.concatenate([labs, np.array([-1], np.float32)])
    coords = transform_coords(pts, image_hw, size)
    if box is None:
        coords[-1] = 0.0  # the padding point stays at the origin
    return coords[None].astype(np.float32), labs[None].astype(np.float32)


# ---------------------------------------------------------------- the runner


@dataclass(frozen=True, eq=False)
class Proposal:
    """A mask proposal: mask (H, W) bool (True = glass), score = the model's predicted IoU
    of it (unitless, 0..1 for SAM), index = which of the decoder's C masks it is."""

    mask: npt.NDArray[np.bool_]
    score: float
    index: int = 0


def _dim(d: Any) -> int | None:
    return d if isinstance(d, int) and d > 0 else None


def _shape(dims: Sequence[int | None]) -> str:
    return "(" + ", ".join("?" if d is None else str(d) for d in dims) + ")"


class SamSegmenter:
    """Segment Anything from two local ONNX files (see the module docstring).

    encoder_path / decoder_path: the ``.onnx`` files. cache_dir: where embeddings are kept
    on disk (None: in memory only). memory_cache: embeddings kept in memory (LRU).
    providers / threads: as :func:`~glassrecon_core.priors.onnx_session`.

    Raises SegmentationError, naming the file and what was expected vs found, for a missing
    or corrupt file or inputs / outputs of another signature.
    """

    def __init__(
        self,
        encoder_path: str | Path,
        decoder_path: str | Path,
        *,
        cache_dir: str | Path | None = None,
        memory_cache: int = 4,
        providers: Sequence[str] | None = None,
        threads: int | None = None,
    ) -> None:
        self.encoder_path = Path(encoder_path)
        self.decoder_path = Path(decoder_path)
        for p in (self.encoder_path, self.decoder_path):
            if not p.is_file():
                raise SegmentationError(f"{p}: model file not found")
        self.cache_dir = Path(cache_dir) if cache_dir is not None else None
        self.memory_cache = max(0, int(memory_cache))
        self._encoder = onnx_session(self.encoder_path, providers=providers, threads=threads,
                                     error=SegmentationError)
        self._decoder = onnx_session(self.decoder_path, providers=providers, threads=threads,
                                     error=SegmentationError)
        self.providers: tuple[str, ...] = tuple(self._encoder.get_providers())
        self._inspect()
        self._lock = threading.Lock()
        self._memory: OrderedDict[str, npt.NDArray[np.float32]] = OrderedDict()
        self.hits = 0
        self.misses = 0

    # ----------------------------------------------------------- inspection

    def _inspect(self) -> None:
        enc_in = list(self._encoder.get_inputs())
        enc_out = list(self._encoder.get_outputs())
        found = ", ".join(f"'{i.name}' {list(i.shape)}" for i in enc_in) or "none"
        if len(enc_in) != 1 or enc_in[0].type != "tensor(float)" or len(enc_in[0].shape) != 4:
            raise SegmentationError(
                f"{self.encoder_path}: the encoder needs one float32 input (1, 3, S, S), "
                f"found {found}")
        shape = enc_in[0].shape
        if (_dim(shape[0]) not in (None, 1) or _dim(shape[1]) not in (None, 3)
                or _dim(shape[2]) != _dim(shape[3])):
            raise SegmentationError(
                f"{self.encoder_path}: the encoder needs a square RGB input (1, 3, S, S), found {found}")
        self.encoder_input = enc_in[0].name
        self.input_size = _dim(shape[2]) or SAM_INPUT_SIZE
        if len(enc_out) < 1 or len(enc_out[0].shape) != 4:
            listed = ", ".join(f"'{o.name}' {list(o.shape)}" for o in enc_out) or "none"
            raise SegmentationError(
                f"{self.encoder_path}: the encoder needs an output (1, 256, 64, 64), found {listed}")
        self.encoder_output = enc_out[0].name
        names: dict[str, Any] = {i.name: i for i in self._decoder.get_inputs()}
        missing = [n for n in DECODER_INPUTS if n not in names]
        extra = [n for n in names if n not in DECODER_INPUTS]
        if missing or extra:
            have = ", ".join(f"'{n}'" for n in names) or "none"
            raise SegmentationError(
                f"{self.decoder_path}: the decoder needs the inputs of segment-anything's "
                f"scripts/export_onnx_model.py ({', '.join(DECODER_INPUTS)}); found {have}")
        for n, rank in _DECODER_RANKS.items():
            inp = names[n]
            if inp.type != "tensor(float)" or len(inp.shape) != rank:
                raise SegmentationError(
                    f"{self.decoder_path}: the decoder input '{n}' must be float32 of rank "
                    f"{rank} (as segment-anything's scripts/export_onnx_model.py writes it), "
                    f"found {inp.type} {list(inp.shape)}")
        if _dim(names["orig_im_size"].shape[0]) not in (None, 2):
            raise SegmentationError(f"{self.decoder_path}: the decoder input 'orig_im_size' "
                                    f"must hold (H, W), found {list(names['orig_im_size'].shape)}")
        emb = names["image_embeddings"].shape
        self.embedding_shape = tuple(_dim(d) for d in emb)
        enc_shape = tuple(_dim(d) for d in enc_out[0].shape)
        if any(a is not None and b is not None and a != b
               for a, b in zip(enc_shape, self.embedding_shape, strict=True)):
            raise SegmentationError(
                f"{self.encoder_path} and {self.decoder_path} do not fit together: the encoder "
                f"writes embeddings {_shape(enc_shape)}, the decoder reads image_embeddings "
                f"{_shape(self.embedding_shape)} (export both from the same SAM model)")
        mask_in = names["mask_input"].shape
        self.mask_input_size = (_dim(mask_in[2]) or MASK_INPUT_SIZE,
                                _dim(mask_in[3]) or MASK_INPUT_SIZE) if len(mask_in) == 4 \
            else (MASK_INPUT_SIZE, MASK_INPUT_SIZE)
        outs: dict[str, Any] = {o.name: o for o in self._decoder.get_outputs()}
        if "masks" in outs and "iou_predictions" in outs:
            self.decoder_outputs = ["masks", "iou_predictions"]
        elif len(outs) >= 2:
            self.decoder_outputs = [o.name for o in self._decoder.get_outputs()][:2]
        else:
            raise SegmentationError(
                f"{self.decoder_path}: the decoder needs the outputs masks and iou_predictions, "
                f"found {', '.join(outs) or 'none'}")

    @property
    def cache_key(self) -> str:
        """``<encoder sha256>-sam<S>``: changes with the encoder file and its input size."""
        return f"{model_sha256(self.encoder_path)}-sam{self.input_size}"

    def describe(self) -> dict[str, Any]:
        """What was read from the models (for logs and /api/meta)."""
        return {"encoder": self.encoder_path.name, "decoder": self.decoder_path.name,
                "input_size": self.input_size, "providers": list(self.providers)}

    # ----------------------------------------------------------- embeddings

    def _cache_path(self, digest: str) -> Path | None:
        if self.cache_dir is None:
            return None
        return self.cache_dir / self.cache_key / f"{digest}.npy"

    def _check_embedding(self, arr: Any) -> bool:
        if not isinstance(arr, np.ndarray) or arr.dtype != np.float32 or arr.ndim != 4:
            return False
        return all(want is None or got == want
                   for got, want in zip(arr.shape, self.embedding_shape, strict=True))

    def embedding(self, rgb: npt.NDArray[np.uint8]) -> npt.NDArray[np.float32]:
        """Image embeddings (1, 256, 64, 64) float32 of ``rgb`` (H, W, 3) uint8: from memory,
        else the disk cache, else the encoder (then stored in both)."""
        digest = image_sha256(rgb)
        with self._lock:
            hit = self._memory.get(digest)
            if hit is not None:
                self._memory.move_to_end(digest)
                self.hits += 1
                return hit
        path = self._cache_path(digest)
        arr: Any = None
        if path is not None and path.is_file():
            try:
                arr = np.load(path, allow_pickle=False)
            except (OSError, ValueError, EOFError):
                arr = None
        if arr is not None and self._check_embedding(arr):
            self.hits += 1
        else:
            self.misses += 1
            x = preprocess_image(rgb, size=self.input_size)
            try:
                arr = np.asarray(self._encoder.run([self.encoder_output], {self.encoder_input: x})[0],
                                 dtype=np.float32)
            except Exception as exc:  # onnxruntime's own exception types
                raise SegmentationError(f"{self.encoder_path}: inference failed ({exc})") from None
            if not self._check_embedding(arr):
                raise SegmentationError(
                    f"{self.encoder_path}: the encoder output {arr.shape} does not fit the "
                    f"decoder's image_embeddings {self.embedding_shape}")
            if path is not None:
                try:
                    write_npy(path, arr)
                except OSError as exc:
                    raise SegmentationError(f"{path}: could not write the embedding cache ({exc})") from None
        if self.memory_cache:
            with self._lock:
                self._memory[digest] = arr
                self._memory.move_to_end(digest)
                while len(self._memory) > self.memory_cache:
                    self._memory.popitem(last=False)
        return arr

    # ----------------------------------------------------------- prompts

    def segment(
        self,
        rgb: npt.NDArray[np.uint8],
        *,
        points: npt.ArrayLike = (),
        labels: npt.ArrayLike = (),
        box: Sequence[float] | None = None,
    ) -> Proposal:
        """The best mask proposal for a prompt on ``rgb`` (H, W, 3) uint8.

        points: (N, 2) [u, v] pixels; labels: (N,) 1 = glass, 0 = not glass; box:
        [u0, v0, u1, v1] pixels or None (see :func:`check_prompt`)."""
        img = np.asarray(rgb)
        H, W = int(img.shape[0]), int(img.shape[1])
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        labs = np.asarray(labels, dtype=np.int64).reshape(-1)
        check_prompt(pts.tolist(), labs.tolist(), box, (H, W), size=self.input_size)
        emb = self.embedding(img)
        coords, plabels = prompt_arrays(pts, labs, box, (H, W), self.input_size)
        feeds = {
            "image_embeddings": emb,
            "point_coords": coords,
            "point_labels": plabels,
            "mask_input": np.zeros((1, 1, *self.mask_input_size), np.float32),
            "has_mask_input": np.zeros((1,), np.float32),
            "orig_im_size": np.array([H, W], np.float32),
        }
        try:
            masks, scores = self._decoder.run(self.decoder_outputs, feeds)
        except Exception as exc:  # onnxruntime's own exception types
            raise SegmentationError(f"{self.decoder_path}: inference failed ({exc})") from None
        m = np.asarray(masks, dtype=np.float32)
        s = np.asarray(scores, dtype=np.float32).reshape(-1)
        if m.ndim != 4 or m.shape[0] != 1 or s.size != m.shape[1]:
            raise SegmentationError(
                f"{self.decoder_path}: expected masks (1, C, H, W) and iou_predictions (1, C), "
                f"found {m.shape} and {np.shape(scores)}")
        best = int(np.argmax(np.where(np.isfinite(s), s, -np.inf))) if s.size > 1 else 0
        logits = m[0, best]
        if logits.shape != (H, W):
            logits = np.asarray(cv2.resize(logits, (W, H), interpolation=cv2.INTER_LINEAR), np.float32)
        score = float(s[best]) if np.isfinite(s[best]) else 0.0
        return Proposal(mask=logits > MASK_THRESHOLD, score=score, index=best)

    def __repr__(self) -> str:
        return (f"SamSegmenter({str(self.encoder_path)!r}, {str(self.decoder_path)!r}, "
                f"providers={list(self.providers)})")
