#!/usr/bin/env python3
"""`semmap onto` benchmark (issue #22): meshes mapped onto the thesis' analytic surfaces (App. A.2),
by each training energy. Prints a Markdown table of the map's measured distortion (MIPS, 1 =
conformal; symmetric Dirichlet, 4 = isometric) against the identity start (the mesh's Tutte square
composed with the surface's own parametrization), flips and time.

  .venv/bin/python benches/onto.py MESH... --out DIR [--targets enneper,mobius] [--energies mips,conformal]
      [--semmap BIN] [-- semmap onto args]
"""
import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("meshes", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--targets", default="enneper")
    ap.add_argument("--energies", default="mips")
    ap.add_argument("--semmap", default=str(ROOT / "target/release/semmap"))
    argv = sys.argv[1:]
    rest = argv[argv.index("--") + 1:] if "--" in argv else []
    a = ap.parse_args(argv[: argv.index("--")] if "--" in argv else argv)
    rows = []
    print("| mesh | faces | target | energy | MIPS mean / max | start MIPS | SD mean (start) | flipped | s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for m in a.meshes:
        for t in a.targets.split(","):
            for e in a.energies.split(","):
                out = a.out / m.stem / t / e
                out.mkdir(parents=True, exist_ok=True)
                cmd = [a.semmap, "onto", str(m), "--analytic", t, "--energy", e, "--out", str(out), *rest]
                t0 = time.time()
                with open(out / "log.txt", "w") as f:
                    rc = subprocess.call(cmd, stdout=f, stderr=subprocess.STDOUT)
                secs = time.time() - t0
                if rc != 0:
                    print(f"| {m.stem} | | {t} | {e} | failed ({rc}) |", flush=True)
                    rows.append(dict(mesh=m.stem, target=t, energy=e, failed=rc))
                    continue
                r = json.loads((out / "onto.json").read_text())["report"]
                r.update(mesh=m.stem, target=t, energy=e, wall=secs)
                rows.append(r)
                print(f"| {m.stem} | {r['faces']} | {t} | {e} | {r['conformal_mean']:.3f} / {r['conformal_max']:.1f} | "
                      f"{r['start_conformal_mean']:.3f} | {r['sd_mean']:.2f} ({r['start_sd_mean']:.2f}) | {r['flipped']} | {secs:.0f} |",
                      flush=True)
    (a.out / "onto.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
