"""Tiny Segment Anything ONNX models built with ``onnx.helper``, with the signatures of
segment-anything's ``scripts/export_onnx_model.py`` (nothing is downloaded).

- encoder: ``x (1, 3, 1024, 1024)`` -> ``image_embeddings (1, 256, 64, 64)``: the mean
  of each 16x16 block of the normalised input, channel c of the output = ENCODER_WEIGHTS
  row c (only the first three rows are non-zero: R, G, B means).
- decoder: the six inputs of the export -> ``masks (1, C, H, W)``, ``iou_predictions
  (1, C)``, ``low_res_masks (1, C, 256, 256)``. Its low-resolution logits are
  ``RADIUS**2 - d**2 + EMBED_GAIN * e0`` with d the distance (1024-frame pixels) from
  the first prompt point and e0 the embedding's channel 0 upsampled; then SAM's
  post-processing (bilinear to 1024, crop the padding, bilinear to (H, W)). With
  ``multimask`` C = 4 and only mask 2 (the best IoU) is the disk.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

__all__ = ["BEST_INDEX", "IOU", "RADIUS", "SAM_DECODER_INPUTS", "decoder", "encoder", "signature_decoder",
           "wrong_decoder"]

OPSET = 17
#: Radius of the proposal disk around the first point, pixels of the 1024 frame.
RADIUS = 100.0
#: The proposal's predicted IoU (single mask) / per mask (multimask).
IOU = 0.875
MULTI_IOU = (0.1, 0.3, 0.9, 0.2)
BEST_INDEX = 2
EMBED_GAIN = 0.0


def _f32(name: str, a: Any) -> Any:
    return numpy_helper.from_array(np.asarray(a, dtype=np.float32), name)


def _i64(name: str, a: Any) -> Any:
    return numpy_helper.from_array(np.asarray(a, dtype=np.int64), name)


def _save(path: Path, nodes: list[Any], inputs: list[Any], outputs: list[Any], inits: list[Any]
          ) -> Path:
    graph = helper.make_graph(nodes, "tiny-sam", inputs, outputs, initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                              producer_name="glassrecon-tests")
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return Path(path)


def encoder(path: Path, size: int = 1024) -> Path:
    w = np.zeros((256, 3, 1, 1), np.float32)
    w[0, 0] = w[1, 1] = w[2, 2] = 1.0
    nodes = [
        helper.make_node("AveragePool", ["x"], ["pooled"], kernel_shape=[16, 16], strides=[16, 16]),
        helper.make_node("Conv", ["pooled", "W"], ["image_embeddings"]),
    ]
    side = size // 16
    return _save(path, nodes,
                 [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3, size, size])],
                 [helper.make_tensor_value_info("image_embeddings", TensorProto.FLOAT,
                                                [1, 256, side, side])],
                 [_f32("W", w)])


def decoder(path: Path, *, multimask: bool = False) -> Path:
    grid = (np.arange(256, dtype=np.float32) * 4 + 1.5)
    gx = np.broadcast_to(grid[None, :], (256, 256)).reshape(1, 1, 256, 256)
    gy = np.broadcast_to(grid[:, None], (256, 256)).reshape(1, 1, 256, 256)
    inits = [
        _f32("GX", gx), _f32("GY", gy), _f32("R2", [RADIUS ** 2]), _f32("GAIN", [EMBED_GAIN]),
        _i64("i0", [0]), _i64("i1", [1]), _i64("axis1", [1]), _i64("ax23", [2, 3]),
        _i64("zeros2", [0, 0]), _i64("ones2", [1, 1]), _f32("side", [1024.0]),
        _f32("half", [0.5]), _f32("scale4", [1.0, 1.0, 4.0, 4.0]), _f32("zero", [0.0]),
    ]
    nodes = [
        # first prompt point (u, v) in the 1024 frame
        helper.make_node("Gather", ["point_coords", "i0"], ["p0"], axis=1),  # (1, 1, 2)
        helper.make_node("Slice", ["p0", "i0", "i1", "axis2"], ["pu"]),
        helper.make_node("Slice", ["p0", "i1", "two", "axis2"], ["pv"]),
        helper.make_node("Reshape", ["pu", "shape1111"], ["pu4"]),
        helper.make_node("Reshape", ["pv", "shape1111"], ["pv4"]),
        helper.make_node("Sub", ["GX", "pu4"], ["dx"]),
        helper.make_node("Sub", ["GY", "pv4"], ["dy"]),
        helper.make_node("Mul", ["dx", "dx"], ["dx2"]),
        helper.make_node("Mul", ["dy", "dy"], ["dy2"]),
        helper.make_node("Add", ["dx2", "dy2"], ["d2"]),
        helper.make_node("Sub", ["R2", "d2"], ["disk"]),
        # embedding channel 0, upsampled to 256 (x GAIN)
        helper.make_node("Slice", ["image_embeddings", "i0", "i1", "axis1"], ["e0"]),
        helper.make_node("Resize", ["e0", "", "scale4"], ["e0up"], mode="nearest"),
        helper.make_node("Mul", ["e0up", "GAIN"], ["e0g"]),
        helper.make_node("Add", ["disk", "e0g"], ["low1"]),
        # mask_input * has_mask_input * 0 and the labels: read, never change the result
        helper.make_node("ReduceSum", ["mask_input"], ["msum"], keepdims=0),
        helper.make_node("ReduceSum", ["point_labels"], ["lsum"], keepdims=0),
        helper.make_node("ReduceSum", ["has_mask_input"], ["hsum"], keepdims=0),
        helper.make_node("Add", ["msum", "lsum"], ["ml"]),
        helper.make_node("Add", ["ml", "hsum"], ["mlh"]),
        helper.make_node("Mul", ["mlh", "zero"], ["nothing"]),
        helper.make_node("Add", ["low1", "nothing"], ["low"]),
    ]
    inits += [_i64("axis2", [2]), _i64("two", [2]), _i64("shape1111", [1, 1, 1, 1])]
    if multimask:
        inits += [_f32("offsets", np.array([-5e5, -2e5, 0.0, -1e6]).reshape(1, 4, 1, 1)),
                  _f32("iou", [list(MULTI_IOU)])]
        nodes += [helper.make_node("Add", ["low", "offsets"], ["low_res_masks"])]
        channels = 4
    else:
        inits += [_f32("iou", [[IOU]])]
        nodes += [helper.make_node("Identity", ["low"], ["low_res_masks"])]
        channels = 1
    nodes += [
        helper.make_node("Identity", ["iou"], ["iou_predictions"]),
        # SAM's mask_postprocessing: bilinear to 1024, crop the padding, bilinear to (H, W)
        helper.make_node("Resize", ["low_res_masks", "", "scale4"], ["up"], mode="linear",
                         coordinate_transformation_mode="half_pixel"),
        helper.make_node("ReduceMax", ["orig_im_size"], ["longest"], keepdims=1),
        helper.make_node("Div", ["side", "longest"], ["scale"]),
        helper.make_node("Mul", ["orig_im_size", "scale"], ["scaled"]),
        helper.make_node("Add", ["scaled", "half"], ["scaled_h"]),
        helper.make_node("Floor", ["scaled_h"], ["pre_f"]),
        helper.make_node("Cast", ["pre_f"], ["pre"], to=TensorProto.INT64),
        helper.make_node("Slice", ["up", "zeros2", "pre", "ax23"], ["cropped"]),
        helper.make_node("Cast", ["orig_im_size"], ["hw"], to=TensorProto.INT64),
        helper.make_node("Concat", ["ones2", "hw"], ["sizes0"], axis=0),
        helper.make_node("Mul", ["sizes0", "chan_mask"], ["sizes1"]),
        helper.make_node("Add", ["sizes1", "chan_add"], ["sizes"]),
        helper.make_node("Resize", ["cropped", "", "", "sizes"], ["masks"], mode="linear",
                         coordinate_transformation_mode="half_pixel"),
    ]
    inits += [_i64("chan_mask", [1, 0, 1, 1]), _i64("chan_add", [0, channels, 0, 0])]
    inputs = [
        helper.make_tensor_value_info("image_embeddings", TensorProto.FLOAT, [1, 256, 64, 64]),
        helper.make_tensor_value_info("point_coords", TensorProto.FLOAT, [1, "num_points", 2]),
        helper.make_tensor_value_info("point_labels", TensorProto.FLOAT, [1, "num_points"]),
        helper.make_tensor_value_info("mask_input", TensorProto.FLOAT, [1, 1, 256, 256]),
        helper.make_tensor_value_info("has_mask_input", TensorProto.FLOAT, [1]),
        helper.make_tensor_value_info("orig_im_size", TensorProto.FLOAT, [2]),
    ]
    outputs = [
        helper.make_tensor_value_info("masks", TensorProto.FLOAT, [1, channels, "H", "W"]),
        helper.make_tensor_value_info("iou_predictions", TensorProto.FLOAT, [1, channels]),
        helper.make_tensor_value_info("low_res_masks", TensorProto.FLOAT, [1, channels, 256, 256]),
    ]
    return _save(path, nodes, inputs, outputs, inits)


def wrong_decoder(path: Path) -> Path:
    """A model with one input 'image' (not a SAM decoder)."""
    nodes = [helper.make_node("Identity", ["image"], ["masks"])]
    return _save(path, nodes,
                 [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, 8, 8])],
                 [helper.make_tensor_value_info("masks", TensorProto.FLOAT, [1, 3, 8, 8])], [])


SAM_DECODER_INPUTS: dict[str, tuple[int, list[Any]]] = {
    "image_embeddings": (TensorProto.FLOAT, [1, 256, 64, 64]),
    "point_coords": (TensorProto.FLOAT, [1, "num_points", 2]),
    "point_labels": (TensorProto.FLOAT, [1, "num_points"]),
    "mask_input": (TensorProto.FLOAT, [1, 1, 256, 256]),
    "has_mask_input": (TensorProto.FLOAT, [1]),
    "orig_im_size": (TensorProto.FLOAT, [2]),
}


def signature_decoder(path: Path, **changed: tuple[int, list[Any]]) -> Path:
    """A model with the decoder's six inputs (``changed``: name -> (onnx element type,
    shape) instead of SAM's) that only loads: masks = mask_input, iou_predictions =
    has_mask_input (for signature checks, not for segmenting)."""
    sig = {**SAM_DECODER_INPUTS, **changed}
    nodes = [helper.make_node("Identity", ["mask_input"], ["masks"]),
             helper.make_node("Identity", ["has_mask_input"], ["iou_predictions"])]
    mt, ms = sig["mask_input"]
    ht, hs = sig["has_mask_input"]
    return _save(path, nodes,
                 [helper.make_tensor_value_info(n, t, s) for n, (t, s) in sig.items()],
                 [helper.make_tensor_value_info("masks", mt, ms),
                  helper.make_tensor_value_info("iou_predictions", ht, hs)], [])
