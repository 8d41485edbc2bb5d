"""Tiny ONNX models built with ``onnx.helper`` at test time, one per preset signature.

Each real model computes a KNOWN function of its (already normalised) input so tests can
check normalisation, channel order, resizing and output handling:

    f(x) = WEIGHTS[0] * x_R + WEIGHTS[1] * x_G + WEIGHTS[2] * x_B + BIAS

where x_c is the network input's channel c. :func:`expected` computes f from an RGB
image the way the preset should have normalised it. Nothing is downloaded.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import onnx
from onnx import TensorProto, helper, numpy_helper

__all__ = [
    "BIAS",
    "DA3_VIEW_OFFSET",
    "MOGE_DEPTH_FACTOR",
    "WEIGHTS",
    "da3_4d",
    "da3_5d",
    "dav2_bad_output",
    "dav2_dynamic",
    "dav2_fixed",
    "dav2_heavy",
    "expected",
    "moge_points",
    "normalised",
    "wrong_rank",
    "write_corrupt",
]

OPSET = 17
#: Distinct weights per channel: swapping R and B changes f a lot.
WEIGHTS = (1.0, 10.0, 100.0)
BIAS = 0.5
#: The da3 5-D model adds this times the view index, so taking a later view shows.
DA3_VIEW_OFFSET = 1000.0
#: The MoGe model's extra "depth" output is this times the points' z.
MOGE_DEPTH_FACTOR = 2.0
_MEAN = np.array([0.485, 0.456, 0.406])
_STD = np.array([0.229, 0.224, 0.225])

Dim = int | str


def normalised(rgb: npt.NDArray[np.uint8], preset: str) -> npt.NDArray[np.float64]:
    """(H, W, 3) float64: what the preset should feed the network, per pixel."""
    x = rgb.astype(np.float64) / 255.0
    return x if preset == "moge" else (x - _MEAN) / _STD


def expected(rgb: npt.NDArray[np.uint8], preset: str) -> npt.NDArray[np.float64]:
    """(H, W) float64: f of the normalised image at the image's own resolution."""
    return normalised(rgb, preset) @ np.array(WEIGHTS) + BIAS


def _save(path: Path, nodes: list[Any], inputs: list[Any], outputs: list[Any],
          inits: Sequence[Any] = ()) -> Path:
    graph = helper.make_graph(nodes, "tiny", inputs, outputs, initializer=list(inits))
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                              producer_name="glassrecon-tests")
    model.ir_version = 8
    onnx.checker.check_model(model)
    path = Path(path)
    onnx.save(model, str(path))
    return path


def _f32(name: str, array: Any) -> Any:
    return numpy_helper.from_array(np.asarray(array, dtype=np.float32), name)


def _conv_weights() -> list[Any]:
    return [_f32("W", np.array(WEIGHTS).reshape(1, 3, 1, 1)), _f32("B", [BIAS])]


def _dav2(path: Path, h: Dim, w: Dim) -> Path:
    nodes = [
        helper.make_node("Conv", ["image", "W", "B"], ["conv"]),
        helper.make_node("Squeeze", ["conv", "axes1"], ["depth"]),
    ]
    inits = [*_conv_weights(), numpy_helper.from_array(np.array([1], np.int64), "axes1")]
    return _save(
        path, nodes,
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, h, w])],
        [helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, h, w])],
        inits,
    )


def dav2_fixed(path: Path, size: int = 518) -> Path:
    """Depth Anything V2, common export: image (1, 3, 518, 518) -> depth (1, 518, 518)."""
    return _dav2(path, size, size)


def dav2_dynamic(path: Path) -> Path:
    """Depth Anything V2, dynamic export: image (1, 3, height, width) -> (1, height, width)."""
    return _dav2(path, "height", "width")


def dav2_heavy(path: Path, size: int = 126, *, layers: int = 6, channels: int = 32,
               seed: int = 0) -> Path:
    """A Depth Anything V2-shaped model whose compute dominates (executor tests and
    benchmarks): image (1, 3, S, S) (S a multiple of 14) -> ``layers`` 3x3 convolutions of ``channels``
    channels with ReLU -> 1x1 convolution -> softplus -> depth (1, S, S), positive.
    About ``2 * 9 * S^2 * channels^2 * layers`` FLOPs; fixed random weights (``seed``)."""
    rng = np.random.default_rng(seed)
    nodes: list[Any] = []
    inits: list[Any] = []
    x, c_in = "image", 3
    for i in range(layers):
        w = rng.normal(0, (2.0 / (9 * c_in)) ** 0.5, (channels, c_in, 3, 3))
        inits += [_f32(f"w{i}", w), _f32(f"b{i}", rng.normal(0, 0.01, channels))]
        nodes += [helper.make_node("Conv", [x, f"w{i}", f"b{i}"], [f"c{i}"], pads=[1, 1, 1, 1]),
                  helper.make_node("Relu", [f"c{i}"], [f"r{i}"])]
        x, c_in = f"r{i}", channels
    inits += [_f32("wout", rng.normal(0, 0.1, (1, c_in, 1, 1))), _f32("bout", [0.5]),
              numpy_helper.from_array(np.array([1], np.int64), "axes1")]
    nodes += [helper.make_node("Conv", [x, "wout", "bout"], ["out"]),
              helper.make_node("Softplus", ["out"], ["pos"]),
              helper.make_node("Squeeze", ["pos", "axes1"], ["depth"])]
    return _save(
        path, nodes,
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, size, size])],
        [helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, size, size])],
        inits,
    )


def da3_5d(path: Path, views: Dim = 2, size: int = 504) -> Path:
    """Depth Anything 3: image (1, N, 3, S, S) -> depth (1, N, S, S), view n gets
    ``n * DA3_VIEW_OFFSET`` added (needs a fixed int ``views``; a str makes N dynamic and
    the offset is then only known per call, so it is left out)."""
    nodes = [
        helper.make_node("Mul", ["image", "W5"], ["weighted"]),
        helper.make_node("ReduceSum", ["weighted", "axis2"], ["summed"], keepdims=0),
        helper.make_node("Add", ["summed", "B"], ["biased"]),
    ]
    inits = [
        _f32("W5", np.array(WEIGHTS).reshape(1, 1, 3, 1, 1)),
        _f32("B", [BIAS]),
        numpy_helper.from_array(np.array([2], np.int64), "axis2"),
    ]
    if isinstance(views, int):
        nodes.append(helper.make_node("Add", ["biased", "offsets"], ["depth"]))
        inits.append(_f32("offsets", (np.arange(views) * DA3_VIEW_OFFSET).reshape(1, views, 1, 1)))
    else:
        nodes.append(helper.make_node("Identity", ["biased"], ["depth"]))
    return _save(
        path, nodes,
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, views, 3, size, size])],
        [helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, views, size, size])],
        inits,
    )


def da3_4d(path: Path, size: Dim = 504, batch: Dim = "batch") -> Path:
    """Depth Anything 3, single-image export: image (batch, 3, S, S) -> depth (batch, 1, S, S)
    (a str ``size``: a dynamic-size export)."""
    nodes = [helper.make_node("Conv", ["image", "W", "B"], ["depth"])]
    return _save(
        path, nodes,
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [batch, 3, size, size])],
        [helper.make_tensor_value_info("depth", TensorProto.FLOAT, [batch, 1, size, size])],
        _conv_weights(),
    )


def moge_points(
    path: Path,
    *,
    depth_output: bool = False,
    mask_output: bool = False,
    num_tokens_input: bool = False,
    size: int | None = None,
) -> Path:
    """MoGe-like: image (1, 3, H, W) in [0, 1] -> points (1, H, W, 3) with
    (x, y, z) = (z / 2, z / 4, f); optional outputs ``depth`` (1, H, W) =
    MOGE_DEPTH_FACTOR * z and ``mask`` (1, H, W) = 1 where x_R > 0.5 else 0; an optional
    int64 scalar input ``num_tokens`` (added to ``metric_scale``, which tests ignore)."""
    h: Dim = size if size else "height"
    w: Dim = size if size else "width"
    nodes = [
        helper.make_node("Conv", ["image", "W", "B"], ["z"]),
        helper.make_node("Mul", ["z", "half"], ["x"]),
        helper.make_node("Mul", ["z", "quarter"], ["y"]),
        helper.make_node("Concat", ["x", "y", "z"], ["xyz"], axis=1),
        helper.make_node("Transpose", ["xyz"], ["points"], perm=[0, 2, 3, 1]),
    ]
    inits = [*_conv_weights(), _f32("half", [0.5]), _f32("quarter", [0.25])]
    inputs = [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, h, w])]
    outputs = [helper.make_tensor_value_info("points", TensorProto.FLOAT, [1, h, w, 3])]
    axes1 = numpy_helper.from_array(np.array([1], np.int64), "axes1")
    if depth_output or mask_output:
        inits.append(axes1)
    if depth_output:
        nodes += [
            helper.make_node("Mul", ["z", "factor"], ["z2"]),
            helper.make_node("Squeeze", ["z2", "axes1"], ["depth"]),
        ]
        inits.append(_f32("factor", [MOGE_DEPTH_FACTOR]))
        outputs.append(helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, h, w]))
    if mask_output:
        nodes += [
            helper.make_node("Slice", ["image", "c0", "c1", "axes1"], ["red"]),
            helper.make_node("Greater", ["red", "thresh"], ["above"]),
            helper.make_node("Cast", ["above"], ["maskf"], to=TensorProto.FLOAT),
            helper.make_node("Squeeze", ["maskf", "axes1"], ["mask"]),
        ]
        inits += [
            numpy_helper.from_array(np.array([0], np.int64), "c0"),
            numpy_helper.from_array(np.array([1], np.int64), "c1"),
            _f32("thresh", [0.5]),
        ]
        outputs.append(helper.make_tensor_value_info("mask", TensorProto.FLOAT, [1, h, w]))
    if num_tokens_input:
        inputs.append(helper.make_tensor_value_info("num_tokens", TensorProto.INT64, []))
        nodes.append(helper.make_node("Cast", ["num_tokens"], ["metric_scale"],
                                      to=TensorProto.FLOAT))
        outputs.append(helper.make_tensor_value_info("metric_scale", TensorProto.FLOAT, []))
    return _save(path, nodes, inputs, outputs, inits)


def wrong_rank(path: Path) -> Path:
    """A model whose image input is rank 3: (1, 3, 518)."""
    nodes = [helper.make_node("Identity", ["image"], ["depth"])]
    return _save(
        path, nodes,
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, 518])],
        [helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, 3, 518])],
    )


def dav2_bad_output(path: Path, size: int = 518, *, symbolic_channels: bool = False) -> Path:
    """Image (1, 3, S, S) -> output (1, 2, S, S): two channels, not a depth map. With
    ``symbolic_channels`` the output is declared (1, "c", S, S), so only running shows it."""
    inits = [_f32("W2", np.ones((2, 3, 1, 1)))]
    if not symbolic_channels:
        nodes = [helper.make_node("Conv", ["image", "W2"], ["depth"])]
        out_shape: list[Dim] = [1, 2, size, size]
    else:  # reshape by a data-dependent (always zero) offset: no shape inference sees through
        nodes = [
            helper.make_node("Conv", ["image", "W2"], ["conv"]),
            helper.make_node("Shape", ["conv"], ["shape"]),
            helper.make_node("ReduceMin", ["image"], ["lo"], keepdims=0),
            helper.make_node("Mul", ["lo", "zero"], ["z"]),
            helper.make_node("Floor", ["z"], ["zf"]),
            helper.make_node("Cast", ["zf"], ["zi"], to=TensorProto.INT64),
            helper.make_node("Add", ["shape", "zi"], ["shape2"]),
            helper.make_node("Reshape", ["conv", "shape2"], ["depth"]),
        ]
        inits.append(_f32("zero", 0.0))
        out_shape = [1, "c", size, size]
    return _save(
        path, nodes,
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, size, size])],
        [helper.make_tensor_value_info("depth", TensorProto.FLOAT, out_shape)],
        inits,
    )


def write_corrupt(path: Path) -> Path:
    """Bytes that are not an ONNX model."""
    path = Path(path)
    path.write_bytes(b"\x08\x07this is not an onnx protobuf\xff\xfe" * 8)
    return path
