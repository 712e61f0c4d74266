#!/usr/bin/env python3
"""NCS against what users store meshes as, at the same bytes (issue #21): for each MESH, an NCS fit
(`semmap ncs fit --minutes M --precision fp16`), then at that model's file size

- QEM: the mesh simplified (`semmap resize`, meshoptimizer's quadric edge collapses) to the face
  count whose compact form (f32 positions + u32 indices: 12 bytes a vertex and a face) fits the
  bytes, or the mesh itself where it already fits;
- Draco (PyPI DracoPy, compression level 10): the mesh at the finest position quantization (16 down
  to 8 bits) that fits the bytes; where none does, the simplified mesh that fits at 12 bits;

each scored by `semmap ncs eval` (a mesh in place of the model gets the same measures: point-to-surface
and point-to-point Chamfer ×10³ of the reference's unit box, normal error). `--detailed SRC` also makes
a detailed mesh first: SRC refined to `--detailed-faces` (`semmap resize --refine`) and displaced along
its normals by a fine pattern (amplitude 0.4 % of the box, 12 periods across it), and benchmarks it
too. Prints a markdown table, writes OUT/peers.json.

    .venv/bin/python benches/ncs_peers.py ../shared/data/meshes/nefertiti.obj --detailed examples/spot.obj --minutes 3 --out /tmp/peers
"""
import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def read_obj(path):
    v, f = [], []
    for line in Path(path).read_text().splitlines():
        if line.startswith("v "):
            v.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            f.append([int(x.split("/")[0]) - 1 for x in line.split()[1:4]])
    return np.array(v, dtype=np.float64), np.array(f, dtype=np.int64)


def write_obj(path, v, f):
    with open(path, "w") as out:
        out.write("".join(f"v {float(a)!r} {float(b)!r} {float(c)!r}\n" for a, b, c in v))
        out.write("".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in f))


def run(cmd):
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"{' '.join(map(str, cmd))}: {r.stderr.strip()[-600:]}")
    return r.stdout


def evaluate(semmap, cand, mesh, out):
    run([semmap, "ncs", "eval", cand, mesh, "--json", out])
    return json.loads(Path(out).read_text())


def detailed(semmap, src, faces, out):
    """SRC refined to `faces` and displaced along its normals by a fine pattern."""
    flat = out.with_name(out.stem + "_flat.obj")
    run([semmap, "resize", src, "--refine", "--faces", faces, "--out", flat])
    v, f = read_obj(flat)
    lo, hi = v.min(0), v.max(0)
    box = (hi - lo).max()
    n = np.zeros_like(v)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-30
    q = 2 * np.pi * 12 * (v - lo) / box
    d = 0.004 * box * np.sin(q[:, 0]) * np.sin(q[:, 1]) * np.sin(q[:, 2])
    write_obj(out, v + d[:, None] * n, f)
    return out


def compact_bytes(v, f):
    return 12 * len(v) + 12 * len(f)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("meshes", nargs="*", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--minutes", type=float, default=3)
    ap.add_argument("--detailed", type=Path, help="make a detailed mesh from this one too")
    ap.add_argument("--detailed-faces", type=int, default=200_000)
    ap.add_argument("--semmap", default=str(ROOT / "target/release/semmap"))
    a = ap.parse_args()
    import DracoPy  # .venv/bin/python -m pip install DracoPy

    a.out.mkdir(parents=True, exist_ok=True)
    meshes = list(a.meshes)
    if a.detailed:
        meshes.append(detailed(a.semmap, a.detailed, a.detailed_faces, a.out / f"{a.detailed.stem}_detailed.obj"))
    rows = []
    for mesh in meshes:
        d = a.out / mesh.stem
        d.mkdir(exist_ok=True)
        v, f = read_obj(mesh)
        model = d / "m.ncs"
        if not model.exists():
            run([a.semmap, "ncs", "fit", mesh, "--minutes", a.minutes, "--precision", "fp16", "--out", model])
        ncs = evaluate(a.semmap, model, mesh, d / "ncs.json")
        budget = model.stat().st_size
        row = dict(mesh=mesh.stem, faces=len(f), mesh_bytes=compact_bytes(v, f), budget=budget, ncs=ncs)
        # QEM at the budget.
        if compact_bytes(v, f) <= budget:
            qem_path, qv, qf = mesh, v, f
        else:
            target = budget // 18
            for _ in range(3):
                qem_path = d / f"qem_{target}.obj"
                run([a.semmap, "resize", mesh, "--faces", target, "--out", qem_path])
                qv, qf = read_obj(qem_path)
                b = compact_bytes(qv, qf)
                if b <= budget and b > 0.95 * budget:
                    break
                target = int(target * budget / b * 0.99)
        row["qem"] = dict(evaluate(a.semmap, qem_path, mesh, d / "qem.json"), compact_bytes=compact_bytes(qv, qf))
        # Draco at the budget: the finest quantization of the mesh that fits, else a simplified mesh at 12 bits.
        best = None
        for q in (16, 14, 12, 11, 10, 8):
            blob = DracoPy.encode(v, f.astype(np.uint32), quantization_bits=q, compression_level=10)
            if len(blob) <= budget:
                best = (q, len(f), blob)
                break
        target = len(f)
        while best is None and target > 100:
            target = int(target * 0.7)
            p = d / f"draco_src_{target}.obj"
            run([a.semmap, "resize", mesh, "--faces", target, "--out", p])
            sv, sf = read_obj(p)
            blob = DracoPy.encode(sv, sf.astype(np.uint32), quantization_bits=12, compression_level=10)
            if len(blob) <= budget:
                best = (12, len(sf), blob)
        q, nf, blob = best
        dm = DracoPy.decode(blob)
        dpath = d / "draco.obj"
        write_obj(dpath, np.asarray(dm.points, dtype=np.float64), np.asarray(dm.faces, dtype=np.int64).reshape(-1, 3))
        row["draco"] = dict(evaluate(a.semmap, dpath, mesh, d / "draco.json"), bits=q, draco_bytes=len(blob), source_faces=nf)
        rows.append(row)
        print(json.dumps({k: row[k] for k in ("mesh", "faces", "budget")}), flush=True)
    (a.out / "peers.json").write_text(json.dumps(rows, indent=1))
    print("| mesh (faces) | mesh bytes | NCS fp16 bytes | NCS p2s / normals ° | QEM at those bytes: faces, p2s / normals ° | Draco at those bytes: faces, bits, bytes, p2s / normals ° |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        n, qm, dr = r["ncs"], r["qem"], r["draco"]
        print(f"| {r['mesh']} ({r['faces']}) | {r['mesh_bytes'] / 1e3:.0f} KB | {r['budget'] / 1e3:.0f} KB | "
              f"{n['chamfer_p2s']:.3f} / {n['normal_degrees']:.1f} | {qm['faces']}, {qm['chamfer_p2s']:.3f} / {qm['normal_degrees']:.1f} | "
              f"{dr['source_faces']}, {dr['bits']}, {dr['draco_bytes'] / 1e3:.0f} KB, {dr['chamfer_p2s']:.3f} / {dr['normal_degrees']:.1f} |")


if __name__ == "__main__":
    main()
