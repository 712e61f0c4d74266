#!/usr/bin/env python3
"""`semmap ncs` against a plain MLP surface of the same size (issue #21).

For each MESH: `semmap ncs fit` (the defaults, `--minutes M`) and `semmap ncs fit --plain` (the coarse
MLP widened to the same parameter budget, trained for the same minutes), each scored by `semmap ncs
eval` (point-to-surface and point-to-point Chamfer ×10³ in the unit box, normal error). With several
--minutes values, the NCS fidelity-against-time curve. Prints a markdown table and writes OUT/ncs.json.

    .venv/bin/python benches/ncs.py ../shared/data/meshes/{spot,homer}.obj --minutes 3 --out /tmp/ncsb [--no-plain] [-- fit args]
"""
import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def fit_eval(semmap, mesh, out, minutes, extra, resolution, samples):
    t = time.time()
    r = subprocess.run([semmap, "ncs", "fit", str(mesh), "--minutes", str(minutes), "--out", str(out), *extra],
                       capture_output=True, text=True)
    wall = time.time() - t
    if r.returncode != 0:
        return {"error": r.stderr.strip()[-400:]}
    j = out.with_suffix(".json")
    r2 = subprocess.run([semmap, "ncs", "eval", str(out), str(mesh), "--resolution", str(resolution),
                         "--samples", str(samples), "--json", str(j)], capture_output=True, text=True)
    if r2.returncode != 0:
        return {"error": r2.stderr.strip()[-400:]}
    e = json.loads(j.read_text())
    e["fit_wall_seconds"] = wall
    e["fit_line"] = r.stdout.strip()
    return e


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("meshes", nargs="+", type=Path)
    ap.add_argument("--minutes", default="3")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--semmap", default=str(ROOT / "target/release/semmap"))
    ap.add_argument("--resolution", type=int, default=512)
    ap.add_argument("--samples", type=int, default=100000)
    ap.add_argument("--no-plain", action="store_true")
    args, extra = ap.parse_known_args()
    extra = [a for a in extra if a != "--"]
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for mesh in args.meshes:
        for m in [float(x) for x in args.minutes.split(",")]:
            kinds = [("ncs", [])] + ([] if args.no_plain else [("plain", ["--plain"])])
            for kind, flags in kinds:
                out = args.out / f"{mesh.stem}_{kind}_{m:g}.ncs"
                e = fit_eval(args.semmap, mesh, out, m, flags + extra, args.resolution, args.samples)
                e.update({"mesh": mesh.stem, "kind": kind, "minutes": m})
                rows.append(e)
                print(json.dumps({k: e.get(k) for k in ["mesh", "kind", "minutes", "chamfer_p2s", "coarse_chamfer_p2s",
                                                         "chamfer_p2p", "normal_degrees", "parameters", "bytes",
                                                         "fit_wall_seconds", "error"]}), flush=True)
                (args.out / "ncs.json").write_text(json.dumps(rows, indent=1))
    print("\n| mesh | kind | minutes | parameters | bytes | Chamfer p2s ×10³ | coarse alone | p2p ×10³ | normals ° | fit s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for e in rows:
        if "error" in e:
            print(f"| {e['mesh']} | {e['kind']} | {e['minutes']:g} | error: {e['error'][:80]} |")
            continue
        print(f"| {e['mesh']} | {e['kind']} | {e['minutes']:g} | {e['parameters']} | {e['bytes']} | {e['chamfer_p2s']:.3f} | "
              f"{e['coarse_chamfer_p2s']:.3f} | {e['chamfer_p2p']:.3f} | {e['normal_degrees']:.2f} | {e['fit_wall_seconds']:.0f} |")


if __name__ == "__main__":
    sys.exit(main())
