#!/usr/bin/env python3
"""The pair benchmark of issue #7: `semmap A B` on every pair of a dataset (../shared/data layout:
pairs.txt, shapes/, corres/*.vts, 1-based), side by side with the peers a user would reach for:

  icp      nearest points after rigid-with-scale ICP, both shapes turned by *our* orientation stage
           (`semmap icp`, reads our report.json);
  zoomout  ZoomOut from PyPI `pyfmaps` (WKS descriptors, the package's standard pipeline: 35×35
           functional map fitted with descriptor + Laplacian + descriptor-commutativity terms, then
           ZoomOut refinement to 110 eigenfunctions), vertex to vertex both ways.

Every map is scored by the same code (`semmap eval`: Acc ×100/√area on Steiner geodesics over 1,000
seeded landmarks, FORMATS.md Inv, Bij). Wall time and peak RSS are measured per pair and method
(os.wait4 of the child process; ZoomOut runs in a child too).

  .venv/bin/python benches/peers.py ../shared/data/SMAL_r --out out/bench [--pairs N] [--start K] [--only I,J] [-- semmap args]

Writes OUT/<dataset>/<line>/{ours,icp,zoomout}/ and OUT/<dataset>.json, and prints a Markdown table.
pyfmaps is installed into the running interpreter's environment on first use.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def run(cmd, log):
    """Run cmd as a child; return (returncode, wall seconds, peak RSS in MiB)."""
    t = time.time()
    with open(log, "w") as f:
        p = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT)
        _, status, ru = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    return p.returncode, time.time() - t, ru.ru_maxrss / 1024.0


def ensure_pyfm():
    try:
        import pyFM  # noqa: F401
    except ImportError:
        subprocess.check_call([sys.executable, "-m", "pip", "install", "-q", "pyfmaps==1.3.1"])


def zoomout_child(a, b, out):
    """ZoomOut both ways; writes out/a_to_b.txt and out/b_to_a.txt (vertex images as face + one-hot)."""
    import numpy as np
    from pyFM.mesh import TriMesh
    from pyFM.functional import FunctionalMapping

    ma = TriMesh.load(str(a), area_normalize=True, center=True)
    mb = TriMesh.load(str(b), area_normalize=True, center=True)

    def p2p(m1, m2):
        # FunctionalMapping(m1, m2).get_p2p(): for each vertex of m2, a vertex of m1.
        model = FunctionalMapping(m1, m2)
        model.preprocess(n_descr=100, descr_type="WKS", k_process=200, subsample_step=5)
        model.fit(K=(35, 35), w_descr=1e0, w_lap=1e-2, w_dcomm=1e-1, w_orient=0)
        model.zoomout_refine(nit=15, step=5)
        return model.get_p2p()

    def table(p, target):
        faces = np.asarray(target.faces)
        first = {}
        for f, tri in enumerate(faces):
            for k, v in enumerate(tri):
                first.setdefault(int(v), (f, k))
        lines = []
        for v in p:
            f, k = first[int(v)]
            bary = [0, 0, 0]
            bary[k] = 1
            lines.append(f"{f} {bary[0]} {bary[1]} {bary[2]}")
        return "\n".join(lines) + "\n"

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "a_to_b.txt").write_text(table(p2p(mb, ma), mb))
    (out / "b_to_a.txt").write_text(table(p2p(ma, mb), ma))


def main():
    if len(sys.argv) > 1 and sys.argv[1] == "--zoomout-child":
        zoomout_child(*sys.argv[2:5])
        return
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "bench")
    ap.add_argument("--pairs", type=int, help="only the first N pairs")
    ap.add_argument("--start", type=int, default=1, help="first pair (line of pairs.txt, 1-based); earlier rows are kept from OUT/<dataset>.json")
    ap.add_argument("--only", help="rerun only these pairs (comma-separated lines of pairs.txt); the other rows, and the other methods of these, are kept from OUT/<dataset>.json")
    ap.add_argument("--semmap", type=Path, default=ROOT / "target" / "release" / "semmap")
    ap.add_argument("--methods", default="ours,icp,zoomout")
    args, extra = ap.parse_known_args()
    args.semmap_args = [x for x in extra if x != "--"]  # passed on to `semmap A B`
    methods = args.methods.split(",")
    if "zoomout" in methods:
        ensure_pyfm()
    ds = args.dataset
    name = ds.name
    pairs = [l.split() for l in (ds / "pairs.txt").read_text().splitlines() if l.strip()]
    if args.pairs:
        pairs = pairs[: args.pairs]
    shape = lambda n: next((ds / "shapes").glob(n + ".*"))
    rows = []
    done = args.out / f"{name}.json"
    old = json.loads(done.read_text()) if done.exists() and (args.start > 1 or args.only) else []
    only = {int(x) for x in args.only.split(",")} if args.only else None
    for i, (na, nb) in enumerate(pairs, start=1):
        if i < args.start or (only is not None and i not in only):
            if i <= len(old):
                rows.append(old[i - 1])
            continue
        d = args.out / name / str(i)
        d.mkdir(parents=True, exist_ok=True)
        a, b = shape(na), shape(nb)
        ga, gb = ds / "corres" / f"{na}.vts", ds / "corres" / f"{nb}.vts"
        row = {"pair": f"{na} → {nb}"}
        if only is not None and i <= len(old):
            row = old[i - 1]
        for m in methods:
            md = d / m
            if m == "ours":
                cmd = [str(args.semmap), str(a), str(b), "--out", str(md), "--gt-a", str(ga), "--gt-b", str(gb), "--quiet", *args.semmap_args]
            elif m == "icp":
                cmd = [str(args.semmap), "icp", str(a), str(b), "--report", str(d / "ours" / "report.json"), "--out", str(md)]
            elif m == "zoomout":
                cmd = [sys.executable, __file__, "--zoomout-child", str(a), str(b), str(md)]
            else:
                sys.exit(f"unknown method {m}")
            md.mkdir(parents=True, exist_ok=True)
            rc, wall, rss = run(cmd, md / "log.txt")
            r = {"seconds": wall, "peak_rss_mib": rss, "ok": rc == 0}
            if rc == 0:
                ev = subprocess.run(
                    [str(args.semmap), "eval", str(a), str(b), "--a-to-b", str(md / "a_to_b.txt"), "--b-to-a", str(md / "b_to_a.txt"), "--gt-a", str(ga), "--gt-b", str(gb)],
                    capture_output=True, text=True,
                )
                if ev.returncode == 0:
                    e = json.loads(ev.stdout.strip().splitlines()[-1])
                    r.update(acc=e["acc_x100"]["mean"], inv=e["inv_percent"], collapsed=e["collapsed_percent"], bij=e["bij"],
                             area_log2_std=e["area_distortion"]["log2_std"], area_within_2x=e["area_distortion"]["within_2x_percent"])
                else:
                    r["ok"] = False
                    r["error"] = ev.stderr.strip()[-300:]
            else:
                r["error"] = (md / "log.txt").read_text()[-300:]
            if m == "ours" and rc == 0:
                rep = json.loads((md / "report.json").read_text())
                r["stage_seconds"] = rep["seconds"]
                o = rep.get("orientation") or {}
                r["up"] = [o.get("up_a"), o.get("up_b")]
                r["confidence"] = rep.get("confidence")
            row[m] = r
            print(f"{row['pair']:<44} {m:<8} " + (f"Acc {r['acc']:6.1f}  Inv {r['inv']:5.2f}%  Bij {r['bij']:.4f}  area sd log2 {r['area_log2_std']:.2f} within 2x {r['area_within_2x']:5.1f}%  {wall:6.1f} s  {rss:6.0f} MiB" if "acc" in r else f"failed: {r.get('error', '')[-120:]!r}"), flush=True)
        rows.append(row)
        (args.out / f"{name}.json").write_text(json.dumps(rows, indent=1, ensure_ascii=False))
    (args.out / f"{name}.json").write_text(json.dumps(rows, indent=1, ensure_ascii=False))
    # Summary table.
    print(f"\n| {name} | " + " | ".join(f"{m} Acc mean / median" for m in methods) + " | " + " | ".join(f"{m} Inv %" for m in methods) + " | " + " | ".join(f"{m} area sd log2 (median)" for m in methods) + " | ours s (median) | ours peak MiB (max) |")
    print("|---" * (3 * len(methods) + 3) + "|")
    cell = []
    for m in methods:
        acc = [r[m]["acc"] for r in rows if "acc" in r.get(m, {})]
        cell.append(f"{statistics.mean(acc):.1f} / {statistics.median(acc):.1f} ({len(acc)}/{len(rows)})" if acc else "-")
    for m in methods:
        inv = [r[m]["inv"] for r in rows if "inv" in r.get(m, {})]
        cell.append(f"{statistics.mean(inv):.2f}" if inv else "-")
    for m in methods:
        sd = [r[m]["area_log2_std"] for r in rows if "area_log2_std" in r.get(m, {})]
        cell.append(f"{statistics.median(sd):.2f}" if sd else "-")
    ours = [r["ours"] for r in rows if r.get("ours", {}).get("ok")]
    secs = statistics.median([o["seconds"] for o in ours]) if ours else float("nan")
    rss = max([o["peak_rss_mib"] for o in ours], default=float("nan"))
    print(f"| {len(rows)} pairs | " + " | ".join(cell) + f" | {secs:.0f} | {rss:.0f} |")
    # How well `confidence` separates the pairs mapped at chance (Acc > 30) from the others.
    scored = [(o["confidence"], o["acc"] > 30) for o in ours if o.get("confidence") is not None and "acc" in o]
    bad = [c for c, at_chance in scored if at_chance]
    good = [c for c, at_chance in scored if not at_chance]
    if scored:
        auroc = (sum((g > b) + 0.5 * (g == b) for g in good for b in bad) / (len(good) * len(bad))) if bad and good else float("nan")
        print(f"confidence: at chance (Acc > 30) flagged (< 0.5) {sum(c < 0.5 for c in bad)}/{len(bad)}, "
              f"others flagged {sum(c < 0.5 for c in good)}/{len(good)}, AUROC {auroc:.3f}")


if __name__ == "__main__":
    main()
