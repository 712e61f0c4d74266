#!/usr/bin/env python3
"""An int8 copy of semmap's default ViT, and its model spec beside it.

Usage: quantize_int8.py SRC.onnx DST.onnx

ONNX Runtime's dynamic quantization (onnxruntime.quantization.quantize_dynamic) of the MatMul nodes:
weights int8 per tensor, activations quantized per run; every output of SRC (keys9, keys11, attn11,
tokens) kept under its name. Writes DST and DST with the extension .json: the model spec semmap reads
beside a model (`semmap A B --model DST`), the default model's spec, since the inputs and outputs
are the same. docs/BENCHMARKS.md ("An int8 copy of the ViT") measures its speed and matches.
"""
import json
import os
import sys

from onnxruntime.quantization import QuantType, quantize_dynamic

SPEC = {
    "input": "input_image",
    "layout": "NCHW",
    "patch_size": 14,
    "mean": [0.485, 0.456, 0.406],
    "std": [0.229, 0.224, 0.225],
    "prefix_tokens": 1,
    "matching_output": "keys9",
    "alignment_output": "keys11",
    "attention_output": "attn11",
    "saliency_heads": [0, 2, 4, 5],
    "fixed_size": None,
}


def main() -> None:
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    src, dst = sys.argv[1], sys.argv[2]
    tmp = dst + ".tmp.onnx"
    quantize_dynamic(src, tmp, weight_type=QuantType.QInt8, op_types_to_quantize=["MatMul"])
    spec = os.path.splitext(dst)[0] + ".json"
    with open(spec + ".tmp", "w") as f:
        json.dump(SPEC, f, indent=2)
        f.write("\n")
    os.replace(spec + ".tmp", spec)
    os.replace(tmp, dst)


if __name__ == "__main__":
    main()
