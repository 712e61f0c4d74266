#!/usr/bin/env python3
"""`semmap collection` on members of a dataset (../shared/data layout: shapes/, corres/*.vts, 1-based),
against independent pair maps (issue #22).

Landmarks: N of the ground-truth points, spread by farthest point sampling on the first member (as
benches/landmarks.py does), the same GT indices on every member. Runs the collection with the
all-pairs distortion (--w-pairs 1) and without (0: independent maps from the hub), scores every
ordered pair with `semmap eval` against the ground truth, and measures cycle consistency through the
written tables: for a triple (i, j, k), every vertex x of i is taken by T_ij to a face point of j,
that point by T_jk (its face's three corner images, blended by its barycentrics), against T_ik(x);
the mean and max distance ÷ √area(k). The same triple is measured on independent landmark pair
maps (`semmap A B --landmarks L --no-vit`) for comparison.

    .venv/bin/python benches/collection.py ../shared/data/FAUST_5k --members tr_reg_000,tr_reg_005,tr_reg_010,tr_reg_015 \
        --n 10 --out /tmp/colbench [--iterations 1000]
"""
import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from landmarks import fps, read_vertices  # noqa: E402


def read_table(path):
    rows = []
    for line in Path(path).read_text().split("\n"):
        t = line.split()
        if len(t) == 4:
            rows.append((int(t[0]), float(t[1]), float(t[2]), float(t[3])))
    return rows


def read_faces(path):
    text = Path(path).read_text().split("\n")
    lines = [l for l in text if l.strip() and not l.startswith("#")]
    head = lines[0].split()
    counts, rest = (lines[1].split(), lines[2:]) if head == ["OFF"] else (head[1:], lines[1:])
    nv, nf = int(counts[0]), int(counts[1])
    return [tuple(map(int, l.split()[1:4])) for l in rest[nv:nv + nf]]


def positions(table, V, F):
    out = np.zeros((len(table), 3))
    for k, (f, a, b, c) in enumerate(table):
        i, j, l = F[f]
        out[k] = a * V[i] + b * V[j] + c * V[l]
    return out


def cycle(tij, tjk, tik, Vk, Fj, Fk, area_k):
    """Mean and max of |T_jk(T_ij(x)) − T_ik(x)| ÷ √area(k) over the vertices x of i."""
    img_jk = positions(tjk, Vk, Fk)  # per vertex of j, its image on k
    errs = []
    direct = positions(tik, Vk, Fk)
    for x, (f, a, b, c) in enumerate(tij):
        i, j, l = Fj[f]
        p = a * img_jk[i] + b * img_jk[j] + c * img_jk[l]
        errs.append(np.linalg.norm(p - direct[x]))
    e = np.array(errs) / np.sqrt(area_k)
    return float(e.mean()), float(e.max())


def area(V, F):
    V = np.asarray(V)
    F = np.asarray(F)
    return float(0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1).sum())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--members", required=True)
    ap.add_argument("--n", type=int, default=10)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--iterations", type=int, default=1000)
    ap.add_argument("--semmap", default="target/release/semmap")
    ap.add_argument("--no-pairs", action="store_true", help="skip the independent pair maps")
    args = ap.parse_args()
    names = args.members.split(",")
    D = args.dataset
    shapes = {n: D / "shapes" / f"{n}.off" for n in names}
    gts = {n: [int(x) - 1 for x in (D / "corres" / f"{n}.vts").read_text().split()] for n in names}
    pts = read_vertices(shapes[names[0]])
    take = fps(pts, gts[names[0]], args.n)
    lm = args.out / "landmarks"
    lm.mkdir(parents=True, exist_ok=True)
    for n in names:
        (lm / f"{n}.txt").write_text("\n".join(str(gts[n][k]) for k in take) + "\n")
    V = {n: np.array(read_vertices(shapes[n])) for n in names}
    F = {n: read_faces(shapes[n]) for n in names}
    A = {n: area(V[n], F[n]) for n in names}
    triple = names[:3]
    result = {"members": names, "landmarks": args.n, "runs": {}}

    def evaluate(dir_, a, b):
        r = subprocess.run([args.semmap, "eval", str(shapes[a]), str(shapes[b]), "--a-to-b", str(dir_ / f"{a}_to_{b}.txt"),
                            "--gt-a", str(D / "corres" / f"{a}.vts"), "--gt-b", str(D / "corres" / f"{b}.vts")],
                           capture_output=True, text=True, check=True)
        return json.loads(r.stdout)

    for w in ["1", "0"]:
        d = args.out / f"w{w}"
        t0 = time.time()
        subprocess.run([args.semmap, "collection", *map(str, shapes.values()), "--landmarks", str(lm), "--out", str(d),
                        "--iterations", str(args.iterations), "--w-pairs", w], check=True, capture_output=True)
        secs = time.time() - t0
        accs, invs = [], []
        for a in names:
            for b in names:
                if a != b:
                    e = evaluate(d, a, b)
                    accs.append(e["acc_x100"]["mean"])
                    invs.append(e["inv_percent"])
        i, j, k = triple
        cyc = cycle(read_table(d / f"{i}_to_{j}.txt"), read_table(d / f"{j}_to_{k}.txt"), read_table(d / f"{i}_to_{k}.txt"),
                    V[k], F[j], F[k], A[k])
        rep = json.loads((d / "collection.json").read_text())
        result["runs"][f"w_pairs={w}"] = {"acc_mean": float(np.mean(accs)), "acc_max": float(np.max(accs)),
                                          "inv_mean": float(np.mean(invs)), "cycle_tables": cyc,
                                          "cycle_exact_max": rep["cycle_error_max"], "seconds": secs,
                                          "pairs": len(accs)}
        print(f"collection w_pairs={w}: Acc mean {np.mean(accs):.2f} max {np.max(accs):.2f} over {len(accs)} ordered pairs, "
              f"Inv mean {np.mean(invs):.2f} %, cycle through tables {cyc[0]:.4f} / {cyc[1]:.4f}, exact {rep['cycle_error_max']:.1e}, {secs:.0f} s", flush=True)
    if not args.no_pairs:
        i, j, k = triple
        d = args.out / "pairs"
        tabs = {}
        accs = []
        secs = 0.0
        for a, b in [(i, j), (j, k), (i, k)]:
            o = d / f"{a}_{b}"
            o.mkdir(parents=True, exist_ok=True)
            ga, gb = gts[a], gts[b]
            (o / "lm.txt").write_text("\n".join(f"{ga[t]} {gb[t]}" for t in take) + "\n")
            t0 = time.time()
            subprocess.run([args.semmap, str(shapes[a]), str(shapes[b]), "--landmarks", str(o / "lm.txt"), "--no-vit",
                            "--iterations", str(args.iterations), "--out", str(o)], check=True, capture_output=True)
            secs += time.time() - t0
            tabs[(a, b)] = read_table(o / "a_to_b.txt")
            (o / f"{a}_to_{b}.txt").write_bytes((o / "a_to_b.txt").read_bytes())
            accs.append(evaluate(o, a, b)["acc_x100"]["mean"])
        cyc = cycle(tabs[(i, j)], tabs[(j, k)], tabs[(i, k)], V[k], F[j], F[k], A[k])
        result["runs"]["independent pairs"] = {"acc_mean": float(np.mean(accs)), "cycle_tables": cyc, "seconds": secs, "pairs": 3}
        print(f"independent pair maps ({i}→{j}, {j}→{k}, {i}→{k}): Acc mean {np.mean(accs):.2f}, cycle through tables {cyc[0]:.4f} / {cyc[1]:.4f}, {secs:.0f} s")
    (args.out / "collection_bench.json").write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
