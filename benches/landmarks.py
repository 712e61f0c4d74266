#!/usr/bin/env python3
"""Landmarks benchmark (issue #22): `semmap A B --landmarks L` with N ground-truth landmarks spread by
farthest point sampling, on chosen pairs of a dataset (../shared/data layout: pairs.txt, shapes/,
corres/*.vts, 1-based).

The landmarks are N of the dataset's ground-truth pairs: the first GT point of A, then each next the
GT point of A farthest (Euclidean, in A's file coordinates) from those taken. Acc is scored as
`semmap A B` always scores it (1,000 seeded GT landmarks, ×100/√area), so the N used are among them.

  .venv/bin/python benches/landmarks.py ../shared/data/SMAL_r --out out/lm --n 5 [--only I,J] [-- semmap args]

Writes OUT/<dataset>/<line>/{landmarks.txt, report.json, ...} and prints a Markdown table with the
automatic map's Acc from --baseline (a peers.py JSON of the same dataset) beside it when given.
"""
import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def read_vertices(path):
    """Vertex positions of an .off/.obj/.ply (ascii) file, enough for farthest point sampling."""
    text = Path(path).read_text().split("\n")
    if path.suffix == ".off":
        lines = [l for l in text if l.strip() and not l.startswith("#")]
        head = lines[0].split()
        if head[0] == "OFF" and len(head) == 1:
            counts, rest = lines[1].split(), lines[2:]
        else:
            counts, rest = head[1:] if head[0] == "OFF" else head, lines[1:]
        n = int(counts[0])
        return [tuple(map(float, l.split()[:3])) for l in rest[:n]]
    if path.suffix == ".obj":
        return [tuple(map(float, l.split()[1:4])) for l in text if l.startswith("v ")]
    raise SystemExit(f"{path}: only .off and .obj are read here")


def fps(points, idx, n):
    """n indices into idx, farthest point sampling from idx[0]."""
    take = [0]
    d = [float("inf")] * len(idx)
    while len(take) < n:
        p = points[idx[take[-1]]]
        for k, i in enumerate(idx):
            q = points[i]
            d[k] = min(d[k], sum((p[j] - q[j]) ** 2 for j in range(3)))
        take.append(max(range(len(idx)), key=lambda k: d[k]))
    return take


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--n", type=int, default=5)
    ap.add_argument("--only", default="", help="1-based pair lines, comma-separated")
    ap.add_argument("--semmap", default=str(ROOT / "target/release/semmap"))
    ap.add_argument("--baseline", type=Path, help="peers.py JSON of the same dataset")
    argv = sys.argv[1:]
    rest = argv[argv.index("--") + 1:] if "--" in argv else []
    a = ap.parse_args(argv[: argv.index("--")] if "--" in argv else argv)
    a.rest = rest
    ds = a.dataset
    pairs = [l.split() for l in (ds / "pairs.txt").read_text().splitlines() if l.strip()]
    only = [int(x) for x in a.only.split(",") if x] or list(range(1, len(pairs) + 1))
    shapes = {p.stem: p for p in (ds / "shapes").iterdir()}
    base = {}
    if a.baseline:
        for r in json.loads(a.baseline.read_text()):
            base[r.get("line")] = r
    rows = []
    for i in only:
        an, bn = pairs[i - 1]
        pa, pb = shapes[an], shapes[bn]
        ga, gb = ds / "corres" / f"{an}.vts", ds / "corres" / f"{bn}.vts"
        va = [int(x) - 1 for x in ga.read_text().split()]
        vb = [int(x) - 1 for x in gb.read_text().split()]
        take = fps(read_vertices(pa), va, a.n)
        out = a.out / ds.name / str(i)
        out.mkdir(parents=True, exist_ok=True)
        lm = out / "landmarks.txt"
        lm.write_text(
            f"# {a.n} ground-truth pairs of {an} -> {bn}, farthest point sampling on A\n"
            + "".join(f"{va[k]} {vb[k]}\n" for k in take)
        )
        cmd = [a.semmap, str(pa), str(pb), "--landmarks", str(lm), "--gt-a", str(ga), "--gt-b", str(gb),
               "--out", str(out), "--quiet", *a.rest]
        t = time.time()
        with open(out / "log.txt", "w") as f:
            rc = subprocess.call(cmd, stdout=f, stderr=subprocess.STDOUT)
        secs = time.time() - t
        if rc != 0:
            rows.append(dict(line=i, pair=f"{an} → {bn}", failed=rc))
            print(f"| {an} → {bn} | failed ({rc}) |", flush=True)
            continue
        rep = json.loads((out / "report.json").read_text())
        l = rep["landmarks"]
        row = dict(line=i, pair=f"{an} → {bn}", acc=rep["metrics"]["acc_x100"]["mean"],
                   acc_before=(rep.get("refine") or {}).get("before", {}).get("acc_x100", {}).get("mean"),
                   inv=rep["metrics"]["inv_percent"], confidence=rep["confidence"],
                   oriented=l["oriented"], rigid_rms=l["rigid_rms_x100"], lm_mean=l["error_x100_mean"],
                   lm_max=l["error_x100_max"], seconds=secs)
        rows.append(row)
        print(f"| {row['pair']} | {row['acc']:.1f} | {row['inv']:.2f} | {row['confidence']:.2f} | "
              f"{row['lm_mean']:.1f} / {row['lm_max']:.1f} | {row['rigid_rms'] or 0:.1f} | {secs:.0f} |", flush=True)
    (a.out / f"{ds.name}.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
