"""The ONNX runner: :class:`OnnxDepthPrior` reads the image input and the output(s) of a
local ``.onnx`` export (names, ranks, fixed or symbolic sizes), checks them against its
preset (:mod:`~glassrecon_core.priors.presets`) and runs it with ONNX Runtime.

The code never downloads anything: models are local files the user brought (see
``docs/priors.md``). ``onnxruntime`` is imported only when a runner is built.
"""

from __future__ import annotations

import hashlib
import json
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from glassrecon_core.conventions import Space
from glassrecon_core.errors import GlassReconError, PriorError

from .base import PriorMap, check_rgb
from .presets import (
    MOGE_NUM_TOKENS,
    OUTPUT_SHAPES,
    PATCH_SIZE,
    OutputKind,
    Preset,
    check_preset,
    fmt_shape,
    model_input_hw,
    output_shape_ok,
    postprocess,
    preprocess,
    space_of,
)

__all__ = ["OnnxDepthPrior", "model_sha256", "onnx_session"]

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

    model_path: the ``.onnx`` file. preset: "dav2" | "da3" | "moge" (see
    :mod:`~glassrecon_core.priors.presets` for what each expects). metric: the model
    outputs metric depth in meters (e.g. a Depth Anything V2 metric export); its space is
    then "depth". threads:
    onnxruntime intra-op threads (None: onnxruntime's default). providers: execution
    providers (None: CUDA when onnxruntime offers it, then CPU). input_size: for
    dynamic-size inputs only, see :func:`model_input_hw` (da3: a multiple of PATCH_SIZE).
    num_tokens: value fed to a MoGe ``num_tokens`` input (default MOGE_NUM_TOKENS); given
    for a model without that input it is an error.

    Raises PriorError, one line naming the model file and what was expected vs found,
    for a missing or corrupt file, an image input of the wrong rank / channels / type,
    extra inputs, outputs of a shape the preset cannot use, or settings the model cannot
    take (an input size of a fixed-size model, num_tokens without its input).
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
        check_preset(preset)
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
        if num_tokens is not None and self._tokens_input is None:
            # it would change nothing, yet be recorded as a setting of the run's output
            raise PriorError(
                f"{path}: num_tokens={num_tokens} given, but the model has no num_tokens input "
                "(only MoGe exports with one take it)"
            )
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
        # da3 uses an int as the square's side as it is (dav2 rounds its sides to multiples)
        if isinstance(input_size, int) and self.preset == "da3" and input_size % PATCH_SIZE:
            lo = max(PATCH_SIZE, input_size // PATCH_SIZE * PATCH_SIZE)
            raise PriorError(
                f"{self.model_path}: preset 'da3' needs an input size that is a multiple of "
                f"{PATCH_SIZE} (the ViT patch), got {input_size}; try {lo} or {lo + PATCH_SIZE}"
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
            found = ", ".join(f"'{i.name}' {i.type} {fmt_shape(i.shape)}" for i in inputs)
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
        found = f"'{inp.name}' with shape {fmt_shape(shape)} (rank {len(shape)})"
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
            return ", ".join(f"'{o.name}' {fmt_shape(o.shape)}" for o in outputs) or "none"

        chosen: Any = None
        kind: OutputKind = "map"
        self.mask_name: str | None = None
        if self.preset == "moge":
            depth = [o for o in outputs if depthish(o) and output_shape_ok(o.shape, "moge", "map")]
            points = [o for o in outputs if output_shape_ok(o.shape, "moge", "points")]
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
            if chosen is None or not output_shape_ok(chosen.shape, self.preset, "map"):
                raise self._err(
                    f"expects an output of shape {OUTPUT_SHAPES[(self.preset, 'map')]}, "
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
        img = check_rgb(rgb)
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
