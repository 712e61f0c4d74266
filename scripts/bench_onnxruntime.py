#!/usr/bin/env python3
"""Time Python onnxruntime on the default ViT with the same inputs as `semmap bench vit`.

Usage: .venv/bin/python scripts/bench_onnxruntime.py [.models/dinov2_vits14.onnx]
Same model, same preprocessing (ImageNet mean/std on the same deterministic bytes), same outputs
(keys9 + attn11), all cores, batch 1 and 4; median ms per image.
"""
import os
import statistics
import sys
import time

import numpy as np
import onnxruntime as ort

model = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..", ".models", "dinov2_vits14.onnx")
opts = ort.SessionOptions()
opts.intra_op_num_threads = os.cpu_count()
sess = ort.InferenceSession(model, opts, providers=["CPUExecutionProvider"])
mean = np.array([0.485, 0.456, 0.406], dtype=np.float32)[:, None, None]
std = np.array([0.229, 0.224, 0.225], dtype=np.float32)[:, None, None]
print(f"ViT benchmark (Python onnxruntime {ort.__version__}, {os.cpu_count()} threads): {model}")
for size in (224, 448):
    raw = (np.arange(size * size * 3, dtype=np.int64) * 7919 % 251).astype(np.uint8).reshape(size, size, 3)
    x = ((raw.transpose(2, 0, 1).astype(np.float32) / 255.0) - mean) / std
    for batch in (1, 4):
        xb = np.repeat(x[None], batch, axis=0)
        sess.run(["keys9", "attn11"], {"input_image": xb})
        t = []
        for _ in range(10):
            s = time.perf_counter()
            sess.run(["keys9", "attn11"], {"input_image": xb})
            t.append((time.perf_counter() - s) * 1e3 / batch)
        print(f"  {size}², batch {batch}: {statistics.median(t):.1f} ms/image (median of 10)")
