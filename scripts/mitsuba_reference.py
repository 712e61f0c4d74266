#!/usr/bin/env python3
"""Reference check of semmap's renderer against Mitsuba 3 (the reference implementation's renderer).

Renders the same mesh, views, camera and lights with Mitsuba's `direct` integrator (256 spp, diffuse
grey 0.5, five point lights of intensity 4 in the thesis' colours), tone-maps it like semmap (divide by
the image maximum — a noise-robust one for Mitsuba's Monte Carlo image — then gamma 1/2.2) and prints the mean absolute difference to `semmap render`'s PNGs, in
units of 0..255, per view and overall.

Usage (Mitsuba is not a product dependency; use a throw-away venv):
    python3 -m venv /tmp/mi && /tmp/mi/bin/pip install mitsuba numpy pillow
    /tmp/mi/bin/python scripts/mitsuba_reference.py examples/spot.obj [--size 256] [--lights colored|white]
"""
import argparse
import math
import pathlib
import subprocess
import tempfile

import mitsuba as mi
import numpy as np
from PIL import Image

ROOT = pathlib.Path(__file__).resolve().parents[1]
LIGHTS = [(-0.5, 3, 0.5), (0.5, -1, 0.5), (1, 1, 1), (-1, 1, 1), (0, 1.5, 0)]
COLORS = {"colored": [(1, 0, 0), (0, 0, 1), (0, 1, 0), (1, 1, 0), (1, 1, 1)], "white": [(1, 1, 1)] * 5}


def load_obj(path):
    v, f = [], []
    for line in open(path):
        t = line.split()
        if t and t[0] == "v":
            v.append([float(x) for x in t[1:4]])
        elif t and t[0] == "f":
            idx = [int(x.split("/")[0]) - 1 for x in t[1:]]
            f += [[idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1)]
    return np.array(v), np.array(f)


def write_ply(path, v, f):
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n")
    faces = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", 3)])
    faces["n"], faces["i"] = 3, f
    with open(path, "wb") as fh:
        fh.write(head.encode())
        fh.write(v.astype("<f4").tobytes())
        fh.write(faces.tobytes())


def rot(phi, theta):
    p, t = math.radians(phi), math.radians(theta)
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])
    return rz @ ry


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mesh")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--fov", type=float, default=6.0)
    ap.add_argument("--lights", default="colored")
    ap.add_argument("--spp", type=int, default=256, help="Mitsuba samples per pixel")
    ap.add_argument("--semmap", default=str(ROOT / "target/release/semmap"))
    a = ap.parse_args()
    mi.set_variant("scalar_rgb")
    out = pathlib.Path(tempfile.mkdtemp())
    subprocess.run([a.semmap, "render", a.mesh, "--views", "4x3", "--size", str(a.size), "--spp", "16",
                    "--fov", str(a.fov), "--lights", a.lights, "--out", str(out)], check=True)
    v, f = load_obj(a.mesh)
    lo, hi = v.min(0), v.max(0)
    v = (v - (lo + hi) / 2) / (hi - lo).max()
    views = [(360 * i / 4, -90 + 180 * j / 3) for i in range(4) for j in range(3)]
    diffs, flips = [], []
    for k, (phi, theta) in enumerate(views):
        w = v @ rot(phi, theta).T
        ply = out / f"mesh_{k}.ply"
        write_ply(ply, w, f)
        scene = {
            "type": "scene",
            "integrator": {"type": "direct"},
            "sensor": {
                "type": "perspective", "fov": a.fov, "fov_axis": "x",
                "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 15], target=[0, 0, 0], up=[0, 1, 0]),
                "film": {"type": "hdrfilm", "width": a.size, "height": a.size, "rfilter": {"type": "box"}},
                "sampler": {"type": "independent", "sample_count": a.spp},
            },
            "shape": {"type": "ply", "filename": str(ply),
                      "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}}},
        }
        for i, (p, c) in enumerate(zip(LIGHTS, COLORS[a.lights])):
            scene[f"light{i}"] = {"type": "point", "position": list(p), "intensity": {"type": "rgb", "value": [4 * x for x in c]}}
        img = np.array(mi.render(mi.load_dict(scene)))[..., :3]
        # Mitsuba's direct integrator picks one of the five lights per sample, so its image is noisy and
        # its single brightest pixel is an outlier: normalise by a noise-robust maximum (the 99.9th
        # percentile of the lit pixels) instead of the raw maximum that semmap uses on its clean image.
        lit = img[img.max(axis=2) > 0]
        img = np.clip(img / np.percentile(lit, 99.9), 0, 1) ** (1 / 2.2) * 255
        name = f"view_{k:03}_phi{phi:03.0f}_theta{theta:+03.0f}.png"
        ours = np.asarray(Image.open(out / name).convert("RGB"), dtype=np.float64)
        d, dflip = np.abs(img - ours).mean(), np.abs(img[:, ::-1] - ours).mean()
        diffs.append(d)
        flips.append(dflip)
        print(f"{name}: mean |mitsuba - semmap| = {d:.2f} / 255 (mirrored: {dflip:.2f})")
    print(f"overall: {np.mean(diffs):.2f} / 255 over {len(diffs)} views ({a.lights} lights, {a.size}², fov {a.fov}°)")


if __name__ == "__main__":
    main()
