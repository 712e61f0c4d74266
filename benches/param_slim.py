#!/usr/bin/env python3
"""`semmap param` against libigl's SLIM on the same disks.

For every mesh given (files, or dataset folders with shapes/), and each energy (iso = symmetric
Dirichlet, conformal = MIPS, libigl's CONFORMAL): `semmap param MESH --energy E` writes the disk it
laid out (param.obj: a disk as given, or a closed mesh cut through three spread cones); libigl's SLIM
(PyPI `libigl`, the tutorial's recipe: harmonic start with the boundary on the unit circle by arc
length, one vertex held softly, flip-avoiding line search) then lays out that very disk, one
iteration at a time until an iteration lowers the energy's excess by less than 1e-4 (semmap's rule),
1000 at most. Both layouts are measured here by the same code: symmetric Dirichlet (area-weighted
mean and max, the layout scaled to the surface's area), MIPS mean and max, flipped triangles,
boundary self-intersections, and time (semmap's own figure for its layout; libigl's time is that of
its precompute and iterations, not of the start or of this script's energy evaluations).

    pip install libigl==2.6.3   # into the venv scripts/setup.sh makes
    .venv/bin/python benches/param_slim.py ../shared/data/FAUST_5k ../shared/data/SMAL_r \
        ../shared/data/TOSCA_nonIsometric_5k ../shared/data/meshes/spot.obj --out /tmp/ps
Writes OUT/param_slim.json (a row per mesh and energy) and prints a summary table.
"""

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

try:
    import igl
except ImportError:
    sys.exit("needs libigl: .venv/bin/pip install libigl==2.6.3")


def read_obj(path):
    v, vt, f = [], [], []
    with open(path) as fh:
        for line in fh:
            p = line.split()
            if not p:
                continue
            if p[0] == "v":
                v.append([float(x) for x in p[1:4]])
            elif p[0] == "vt":
                vt.append([float(x) for x in p[1:3]])
            elif p[0] == "f":
                f.append([int(x.split("/")[0]) - 1 for x in p[1:4]])
    return np.array(v), np.array(vt), np.array(f, dtype=np.int64)


def jacobian_svals(V, F, UV):
    """Singular values of every triangle's UV Jacobian (3D local frame → UV), and 3D areas."""
    p0, p1, p2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    e1, e2 = p1 - p0, p2 - p0
    l1 = np.linalg.norm(e1, axis=1)
    x2 = (e1 * e2).sum(1) / l1
    y2 = np.linalg.norm(np.cross(e1, e2), axis=1) / l1
    area = 0.5 * l1 * y2
    u0, u1, u2 = UV[F[:, 0]], UV[F[:, 1]], UV[F[:, 2]]
    d1, d2 = u1 - u0, u2 - u0
    # J · [[l1, x2], [0, y2]] = [d1 d2]
    j00 = d1[:, 0] / l1
    j10 = d1[:, 1] / l1
    j01 = (d2[:, 0] - j00 * x2) / y2
    j11 = (d2[:, 1] - j10 * x2) / y2
    det = j00 * j11 - j01 * j10
    fro2 = j00**2 + j01**2 + j10**2 + j11**2
    return fro2, det, area


def measures(V, F, UV):
    d1, d2 = UV[F[:, 1]] - UV[F[:, 0]], UV[F[:, 2]] - UV[F[:, 0]]
    uv_area = 0.5 * (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    flipped = int((uv_area <= 0).sum())
    fro2, det, area = jacobian_svals(V, F, UV)
    k = np.sqrt(area.sum() / max(uv_area.sum(), 1e-300))
    with np.errstate(divide="ignore", invalid="ignore"):
        sd = np.where(det > 0, k * k * fro2 + fro2 / (k * k * det * det), np.inf)
        mips = np.where(det > 0, 0.5 * fro2 / det, np.inf)
    w = area / area.sum()
    return {
        "sd_mean": float((w * sd).sum()),
        "sd_max": float(sd.max()),
        "conformal_mean": float((w * mips).sum()),
        "conformal_max": float(mips.max()),
        "flipped": flipped,
    }


def energy(V, F, UV, kind):
    fro2, det, area = jacobian_svals(V, F, UV)
    w = area / area.sum()
    with np.errstate(divide="ignore", invalid="ignore"):
        if kind == "iso":
            e = np.where(det > 0, fro2 + fro2 / (det * det), np.inf)
        else:
            e = np.where(det > 0, 0.5 * fro2 / det, np.inf)
    return float((w * e).sum())


def boundary_overlaps(F, UV):
    bnd = igl.boundary_loop(F)
    a = UV[bnd]
    b = UV[np.roll(bnd, -1)]
    n = len(bnd)

    def orient(p, q, r):
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))

    count = 0
    for i in range(n):
        j = np.arange(i + 2, n)
        if i == 0:
            j = j[j != n - 1]
        if len(j) == 0:
            continue
        p, q = a[i][None, :], b[i][None, :]
        r, s = a[j], b[j]
        o1, o2 = orient(p, q, r), orient(p, q, s)
        o3, o4 = orient(r, s, p), orient(r, s, q)
        count += int(((o1 * o2 <= 0) & (o3 * o4 <= 0) & (o1 != o2) & (o3 != o4)).sum())
    return count


def uniform_tutte(V, F, bnd, bnd_uv):
    """Tutte's embedding with uniform weights (a bijection for the convex circle boundary)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as sla
    n = len(V)
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    E = np.unique(np.sort(E, axis=1), axis=0)
    A = sp.coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(n, n))
    A = ((A + A.T) > 0).astype(float).tocsr()
    L = sp.diags(np.asarray(A.sum(1)).ravel()) - A
    free = np.setdiff1d(np.arange(n), bnd)
    uv = np.zeros((n, 2))
    uv[bnd] = bnd_uv
    rhs = -L[free][:, bnd] @ bnd_uv
    lu = sla.splu(L[free][:, free].tocsc())
    uv[free] = np.column_stack([lu.solve(rhs[:, 0]), lu.solve(rhs[:, 1])])
    return uv


def libigl_slim(V, F, kind, max_iter=1000, tol=1e-4):
    """libigl's SLIM from the tutorial's harmonic (cotangent) start; where that start has flipped
    triangles (obtuse meshes: SLIM cannot recover from a flipped start) from a uniform Tutte start
    instead, so that libigl is compared from a bijective start like semmap's."""
    bnd = igl.boundary_loop(F)
    bnd_uv = igl.map_vertices_to_circle(np.asfortranarray(V), bnd.astype(np.int32))
    uv0 = igl.harmonic(V, F, bnd, bnd_uv, 1)
    start_flips = measures(V, F, uv0)["flipped"]
    if start_flips > 0:
        uv0 = uniform_tutte(V, F, bnd, bnd_uv)
    e_type = igl.MappingEnergyType.SYMMETRIC_DIRICHLET if kind == "iso" else igl.MappingEnergyType.CONFORMAL
    least = 4.0 if kind == "iso" else 1.0
    b = np.array([bnd[0]], dtype=np.int32)
    bc = np.asfortranarray(uv0[b])
    t0 = time.perf_counter()
    data = igl.slim_precompute(np.asfortranarray(V), np.asfortranarray(F.astype(np.int32)), np.asfortranarray(uv0), e_type, b, bc, 1e5)
    seconds = time.perf_counter() - t0
    uv = uv0
    e = energy(V, F, uv, kind)
    iters = 0
    for _ in range(max_iter):
        t = time.perf_counter()
        uv = np.array(igl.slim_solve(data, 1))
        seconds += time.perf_counter() - t
        iters += 1
        e1 = energy(V, F, uv, kind)
        # A transient flip (a harmonic start can hold triangles of area 1e-29) reads as an infinite
        # energy: go on while either side is not finite.
        done = np.isfinite(e) and np.isfinite(e1) and (e - e1) < tol * max(e - least, 1e-12)
        e = e1
        if done:
            break
    return uv, iters, seconds, start_flips


def meshes(items):
    for it in items:
        if os.path.isdir(it):
            d = os.path.join(it, "shapes")
            for f in sorted(os.listdir(d)):
                yield os.path.join(os.path.basename(it.rstrip("/")), f), os.path.join(d, f)
        else:
            yield os.path.basename(it), it


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("inputs", nargs="+")
    ap.add_argument("--out", required=True)
    ap.add_argument("--semmap", default="target/release/semmap")
    ap.add_argument("--energies", default="iso,conformal")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    rows = []
    for name, path in meshes(args.inputs):
        for kind in args.energies.split(","):
            d = os.path.join(args.out, name.replace("/", "_") + "-" + kind)
            r = subprocess.run([args.semmap, "param", path, "--energy", kind, "--out", d], capture_output=True, text=True)
            if r.returncode != 0:
                print(f"{name} {kind}: semmap failed: {r.stderr.strip()[-300:]}", flush=True)
                rows.append({"mesh": name, "energy": kind, "semmap_error": r.stderr.strip()[-300:]})
                continue
            rep = json.load(open(os.path.join(d, "param.json")))["report"]
            V, UV, F = read_obj(os.path.join(d, "param.obj"))
            ours = measures(V, F, UV)
            ours.update(seconds=rep["seconds"], iterations=rep["slim_iterations"], overlaps=boundary_overlaps(F, UV))
            uv, iters, secs, start_flips = libigl_slim(V, F, kind)
            theirs = measures(V, F, uv)
            theirs.update(seconds=secs, iterations=iters, overlaps=boundary_overlaps(F, uv), start_flips=start_flips)
            row = {"mesh": name, "energy": kind, "faces": int(len(F)), "semmap": ours, "libigl": theirs}
            rows.append(row)
            print(f"{name:40s} {kind:9s} F {len(F):6d} | semmap SD {ours['sd_mean']:.3f}/{ours['sd_max']:.1f} MIPS {ours['conformal_mean']:.4f} "
                  f"flips {ours['flipped']} ov {ours['overlaps']} {ours['seconds']:.2f}s it {ours['iterations']} | libigl SD {theirs['sd_mean']:.3f}/{theirs['sd_max']:.1f} "
                  f"MIPS {theirs['conformal_mean']:.4f} flips {theirs['flipped']} ov {theirs['overlaps']} {theirs['seconds']:.2f}s it {iters} (start flips {start_flips})", flush=True)
            json.dump(rows, open(os.path.join(args.out, "param_slim.json"), "w"), indent=1)
    ok = [r for r in rows if "semmap" in r]
    for kind in args.energies.split(","):
        ks = [r for r in ok if r["energy"] == kind]
        if not ks:
            continue
        key = "sd_mean" if kind == "iso" else "conformal_mean"
        med = lambda who, k: float(np.median([r[who][k] for r in ks]))
        lower = sum(r["semmap"][key] <= r["libigl"][key] * (1 + 1e-4) for r in ks)
        print(f"{kind}: {len(ks)} disks; {key} median semmap {med('semmap', key):.4f} libigl {med('libigl', key):.4f} "
              f"(semmap lower or equal on {lower}); time median semmap {med('semmap', 'seconds'):.2f}s libigl {med('libigl', 'seconds'):.2f}s; "
              f"flips semmap {sum(r['semmap']['flipped'] for r in ks)} libigl {sum(r['libigl']['flipped'] for r in ks)}; "
              f"overlaps semmap {sum(r['semmap']['overlaps'] > 0 for r in ks)} libigl {sum(r['libigl']['overlaps'] > 0 for r in ks)} disks")


if __name__ == "__main__":
    main()
