#!/usr/bin/env python3
"""Write tiny ONNX models that exercise semmap's model-spec checks (used by the tests).

Usage: make_test_models.py OUT_DIR
  patch16.onnx   a toy "ViT": 16×16 patch embedding (Conv stride 16) → [B, N, 8] descriptors named
                 keys9 and keys11, dynamic H/W. Accepted with patch_size 16; rejected with 14 (grid).
  rank2.onnx     output keys9 of rank 2 ([B, 3]): rejected (rank).
  int_output.onnx output keys9 of type int64: rejected (not float32).
  nan_output.onnx patch16's shapes, but every descriptor NaN (sqrt of a negative): rejected (probe).
"""
import pathlib
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper


def image_input():
    return helper.make_tensor_value_info("input_image", TensorProto.FLOAT, ["batch", 3, "height", "width"])


def save(model, path):
    model.opset_import[0].version = 17
    onnx.checker.check_model(model)
    onnx.save(model, path)


def patch16(out):
    rng = np.random.default_rng(0)
    w = numpy_helper.from_array(rng.standard_normal((8, 3, 16, 16)).astype(np.float32) * 0.05, "w")
    # [B, 8, gh, gw] -> Reshape [B, 8, N] -> Transpose [B, N, 8]
    shape = numpy_helper.from_array(np.array([0, 8, -1], dtype=np.int64), "shape")
    nodes = [
        helper.make_node("Conv", ["input_image", "w"], ["emb"], kernel_shape=[16, 16], strides=[16, 16]),
        helper.make_node("Reshape", ["emb", "shape"], ["r"]),
        helper.make_node("Transpose", ["r"], ["keys9"], perm=[0, 2, 1]),
        helper.make_node("Identity", ["keys9"], ["keys11"]),
    ]
    outs = [helper.make_tensor_value_info(n, TensorProto.FLOAT, ["batch", "tokens", 8]) for n in ["keys9", "keys11"]]
    g = helper.make_graph(nodes, "patch16", [image_input()], outs, [w, shape])
    save(helper.make_model(g), out / "patch16.onnx")


def rank2(out):
    nodes = [helper.make_node("ReduceMean", ["input_image"], ["keys9"], axes=[2, 3], keepdims=0),
             helper.make_node("Identity", ["keys9"], ["keys11"])]
    outs = [helper.make_tensor_value_info(n, TensorProto.FLOAT, ["batch", 3]) for n in ["keys9", "keys11"]]
    g = helper.make_graph(nodes, "rank2", [image_input()], outs)
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)])
    onnx.checker.check_model(m)
    onnx.save(m, out / "rank2.onnx")


def int_output(out):
    nodes = [helper.make_node("Cast", ["input_image"], ["c"], to=TensorProto.INT64),
             helper.make_node("ReduceMax", ["c"], ["keys9"], axes=[1], keepdims=0),
             helper.make_node("Identity", ["keys9"], ["keys11"])]
    outs = [helper.make_tensor_value_info(n, TensorProto.INT64, ["batch", "h", "w"]) for n in ["keys9", "keys11"]]
    g = helper.make_graph(nodes, "int_output", [image_input()], outs)
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)])
    onnx.checker.check_model(m)
    onnx.save(m, out / "int_output.onnx")


def nan_output(out):
    rng = np.random.default_rng(0)
    w = numpy_helper.from_array(rng.standard_normal((8, 3, 16, 16)).astype(np.float32) * 0.05, "w")
    shape = numpy_helper.from_array(np.array([0, 8, -1], dtype=np.int64), "shape")
    one = numpy_helper.from_array(np.array(1.0, dtype=np.float32), "one")
    nodes = [
        helper.make_node("Conv", ["input_image", "w"], ["emb"], kernel_shape=[16, 16], strides=[16, 16]),
        helper.make_node("Reshape", ["emb", "shape"], ["r"]),
        helper.make_node("Transpose", ["r"], ["t"], perm=[0, 2, 1]),
        helper.make_node("Abs", ["t"], ["a"]),
        helper.make_node("Neg", ["a"], ["n"]),
        helper.make_node("Sub", ["n", "one"], ["m"]),
        helper.make_node("Sqrt", ["m"], ["keys9"]),
        helper.make_node("Identity", ["keys9"], ["keys11"]),
    ]
    outs = [helper.make_tensor_value_info(n, TensorProto.FLOAT, ["batch", "tokens", 8]) for n in ["keys9", "keys11"]]
    g = helper.make_graph(nodes, "nan_output", [image_input()], outs, [w, shape, one])
    save(helper.make_model(g), out / "nan_output.onnx")


if __name__ == "__main__":
    out = pathlib.Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    patch16(out)
    rank2(out)
    int_output(out)
    nan_output(out)
    print(f"wrote test models to {out}", file=sys.stderr)
