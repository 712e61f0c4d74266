#!/usr/bin/env python3
"""Detail transfer between two shapes through the pair map (issue #21): `semmap ncs transfer`.

Made from SRC (e.g. examples/spot.obj), so that the right answer is known:
- S, the source: SRC refined to --faces and displaced along its normals by a pattern (--periods
  across the box, amplitude --amplitude of the box);
- T, the target: SRC bent, stretched and thinned by a smooth warp, then simplified by QEM to
  --target-faces (other connectivity, other proportions, no pattern);
- T*, the truth: the same warp applied to S (the pattern where it should land on T).
Then `semmap S T` (defaults), NCS fits of S and T aligned through that map (`--map DIR --side`), the
transfer of S's detail onto T's coarse shape, and as controls T's own NCS and the transfer between
unaligned fits (each with its own spread cones). Everything is scored against T* with `semmap ncs
eval`, and a picture is written: S, T, T's own NCS, the transfer, the unaligned transfer, T*.

    .venv/bin/python benches/ncs_transfer.py examples/spot.obj --minutes 3 --out /tmp/transfer
"""
import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ncs_peers import read_obj, write_obj, run  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def normals(v, f):
    n = np.zeros_like(v)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    return n / (np.linalg.norm(n, axis=1, keepdims=True) + 1e-30)


def warp(v, lo, hi):
    """A smooth non-rigid deformation in SRC's box: the longest axis stretched by 1.3, the up axis
    (y) bent by a parabola along it, the third axis thinned to 0.8."""
    box = (hi - lo).max()
    c = (lo + hi) / 2
    p = (v - c) / box
    ext = hi - lo
    ax = int(np.argmax([ext[0], ext[2]])) * 2  # x or z: the body's long axis
    other = 2 - ax
    q = p.copy()
    q[:, ax] = 1.3 * p[:, ax]
    q[:, 1] = p[:, 1] + 0.35 * p[:, ax] ** 2
    q[:, other] = 0.8 * p[:, other]
    return q * box + c


def render(semmap, mesh, out_png, size):
    """The side view (heading 90°)."""
    d = out_png.with_suffix("")
    run([semmap, "render", mesh, "--views", "4x1", "--size", size, "--lights", "white", "--out", d])
    pngs = sorted(d.glob("*.png"))
    return pngs[1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("src", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--semmap", default=str(ROOT / "target/release/semmap"))
    ap.add_argument("--faces", type=int, default=40_000)
    ap.add_argument("--target-faces", type=int, default=4_000)
    ap.add_argument("--periods", type=float, default=5)
    ap.add_argument("--amplitude", type=float, default=0.01)
    ap.add_argument("--minutes", default="3")
    ap.add_argument("--size", default="320")
    ap.add_argument("--picture", type=Path, help="also copy the picture here")
    ap.add_argument("--reuse-pair", action="store_true", help="keep OUT/pair when it holds a map")
    args, extra = ap.parse_known_args()
    extra = [a for a in extra if a != "--"]
    o = args.out
    o.mkdir(parents=True, exist_ok=True)
    sm = args.semmap

    # S, T, T*.
    flat = o / "src_flat.obj"
    run([sm, "resize", args.src, "--refine", "--faces", args.faces, "--out", flat])
    v, f = read_obj(flat)
    lo, hi = v.min(0), v.max(0)
    box = (hi - lo).max()
    q = 2 * np.pi * args.periods * (v - lo) / box
    d = args.amplitude * box * np.sin(q[:, 0]) * np.sin(q[:, 1]) * np.sin(q[:, 2])
    s_v = v + d[:, None] * normals(v, f)
    S, T, Tstar = o / "S.obj", o / "T.obj", o / "T_truth.obj"
    write_obj(S, s_v, f)
    write_obj(Tstar, warp(s_v, lo, hi), f)
    sv, sf = read_obj(args.src)
    write_obj(o / "T_full.obj", warp(sv, lo, hi), sf)
    run([sm, "resize", o / "T_full.obj", "--faces", args.target_faces, "--out", T])

    t0 = time.time()
    pair = o / "pair"
    if not (args.reuse_pair and (pair / "map_h.json").is_file()):
        r = subprocess.run([sm, str(S), str(T), "--out", str(pair), *extra], capture_output=True, text=True)
        if r.returncode != 0:
            sys.exit(r.stderr[-800:])
    pair_s = time.time() - t0
    rep = json.loads((pair / "report.json").read_text())

    fits = {}
    for name, mesh, flags in [
        ("s", S, ["--map", pair, "--side", "a"]),
        ("t", T, ["--map", pair, "--side", "b"]),
        ("s_own", S, []),
        ("t_own", T, []),
    ]:
        t = time.time()
        line = run([sm, "ncs", "fit", mesh, "--minutes", args.minutes, "--out", o / f"{name}.ncs", *flags])
        fits[name] = {"seconds": time.time() - t, "line": line.strip()}
    # T* carries S's pattern at its size in S's units (the warp moves it, it does not scale it),
    # so the transfers keep the detail's size (`--keep-size`; T's box is 1.3× S's).
    r1 = subprocess.run([sm, "ncs", "transfer", str(o / "s.ncs"), "--onto", str(o / "t.ncs"), "--keep-size",
                         "--out", str(o / "transfer.ncs")], capture_output=True, text=True)
    r0 = subprocess.run([sm, "ncs", "transfer", str(o / "s_own.ncs"), "--onto", str(o / "t_own.ncs"),
                         "--keep-size", "--out", str(o / "unaligned.ncs")], capture_output=True, text=True)
    if r1.returncode or r0.returncode:
        sys.exit(r1.stderr + r0.stderr)

    rows = {}
    for name in ["t", "transfer", "unaligned"]:
        j = o / f"{name}_vs_truth.json"
        run([sm, "ncs", "eval", o / f"{name}.ncs", Tstar, "--json", j])
        rows[name] = json.loads(j.read_text())
    for name in ["T", "S"]:
        j = o / f"{name}_vs_truth.json"
        run([sm, "ncs", "eval", o / f"{name}.obj", Tstar, "--json", j])
        rows[name] = json.loads(j.read_text())
    j = o / "s_vs_S.json"
    run([sm, "ncs", "eval", o / "s.ncs", S, "--json", j])
    rows["s_vs_S"] = json.loads(j.read_text())

    # The picture.
    for name in ["t", "transfer", "unaligned"]:
        run([sm, "ncs", "decode", o / f"{name}.ncs", "--resolution", "384", "--out", o / f"{name}.ply"])
    from PIL import Image, ImageDraw

    tiles = [("S (source)", S), ("T (target)", T), ("T's own NCS", o / "t.ply"),
             ("S's detail on T", o / "transfer.ply"), ("unaligned fits", o / "unaligned.ply"),
             ("T* (truth)", Tstar)]
    imgs = []
    for label, mesh in tiles:
        png = render(sm, mesh, o / f"render_{mesh.stem}.png", args.size)
        im = Image.open(png).convert("RGB")
        ImageDraw.Draw(im).text((8, 8), label, fill=(255, 255, 255))
        imgs.append(im)
    w, h = imgs[0].size
    sheet = Image.new("RGB", (w * len(imgs), h), "white")
    for i, im in enumerate(imgs):
        sheet.paste(im, (i * w, 0))
    sheet.save(o / "transfer.png")
    if args.picture:
        sheet.save(args.picture)

    summary = {"pair_seconds": pair_s, "pair_confidence": rep.get("confidence"), "fits": fits,
               "transfer_warnings": r1.stderr.strip(), "unaligned_warnings": r0.stderr.strip(), "eval": rows}
    (o / "transfer.json").write_text(json.dumps(summary, indent=1))
    print(f"pair {pair_s:.0f} s, confidence {rep.get('confidence')}")
    print("\n| against T* | Chamfer p2s ×10³ | normals ° |")
    print("|---|---|---|")
    for name, label in [("T", "T, the target mesh (no pattern)"), ("t", "T's own NCS (aligned fit)"),
                        ("transfer", "S's detail on T's coarse (aligned through the map)"),
                        ("unaligned", "transfer between unaligned fits (own cones)")]:
        e = rows[name]
        print(f"| {label} | {e['chamfer_p2s']:.3f} | {e['normal_degrees']:.1f} |")
    print(f"\nS's own aligned fit against S: {rows['s_vs_S']['chamfer_p2s']:.3f} / {rows['s_vs_S']['normal_degrees']:.1f}°")


if __name__ == "__main__":
    sys.exit(main())
