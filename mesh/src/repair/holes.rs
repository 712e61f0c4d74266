//! Closing holes: each boundary loop is closed by ear clipping (the smallest angle first), the fill is
//! refined until its edges are about as long as the hole's boundary edges (long edges split, then
//! Delaunay flips), and faired: its new vertices solve the uniform bi-Laplace equation with the
//! surrounding surface fixed, so the fill continues the surface smoothly across the boundary.
//!
//! Written here because no maintained Rust crate fills holes in a triangle mesh; the sparse solve is
//! faer's Cholesky.

use std::collections::{HashMap, HashSet};

use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, Side};

use super::clean::Work;
use super::{Refusal, RepairKind, RepairSettings, FILL};
use crate::topology::Topology;
use crate::{add, cross, dist, dot, norm, scale3, sub, Mesh, Vec3};

/// The boundary loops of a mesh whose vertices lie on at most one loop each, in fill order: for
/// consecutive vertices `(p, q)` the mesh has the half-edge `q → p`, so a fill face `(p, q, r)`
/// agrees with its neighbours.
pub fn boundary_loops(mesh: &Mesh) -> Result<Vec<Vec<u32>>, Refusal> {
    let topo = Topology::new(mesh);
    let mut succ: HashMap<u32, u32> = HashMap::new();
    for (f, face) in mesh.faces.iter().enumerate() {
        for k in 0..3 {
            if topo.edge_faces(topo.face_edges[f][k] as usize).len() == 1 {
                let (a, b) = (face[k], face[(k + 1) % 3]);
                if succ.insert(b, a).is_some() {
                    return Err(Refusal::Remaining(format!(
                        "vertex {b} lies on two boundary loops"
                    )));
                }
            }
        }
    }
    let mut starts: Vec<u32> = succ.keys().copied().collect();
    starts.sort_unstable();
    let mut done: HashSet<u32> = HashSet::new();
    let mut loops = Vec::new();
    for s in starts {
        if done.contains(&s) {
            continue;
        }
        let mut lp = vec![s];
        done.insert(s);
        let mut v = s;
        loop {
            let Some(&n) = succ.get(&v) else {
                return Err(Refusal::Remaining(format!(
                    "the boundary through vertex {v} is not a closed loop"
                )));
            };
            if n == s {
                break;
            }
            if !done.insert(n) {
                return Err(Refusal::Remaining(format!(
                    "the boundary through vertex {n} is not a simple loop"
                )));
            }
            lp.push(n);
            v = n;
        }
        loops.push(lp);
    }
    Ok(loops)
}

/// The interior angle at `q` of the loop `p → q → r` about the loop normal `n`, in (0, 2π).
fn interior_angle(p: Vec3, q: Vec3, r: Vec3, n: Vec3) -> f64 {
    let (u, w) = (sub(p, q), sub(r, q));
    let a = norm(cross(u, w)).atan2(dot(u, w));
    if dot(cross(sub(q, p), sub(r, q)), n) >= 0.0 {
        a
    } else {
        std::f64::consts::TAU - a
    }
}

/// Triangles closing `lp` (fill order) without new vertices: the ear at the smallest interior angle
/// first, never adding an edge in `taken`.
fn ear_clip(pos: &[Vec3], lp: &[u32], taken: &mut HashSet<(u32, u32)>) -> Vec<[u32; 3]> {
    let n = lp.len();
    let key = |a: u32, b: u32| (a.min(b), a.max(b));
    let p = |i: usize| pos[lp[i] as usize];
    let mut normal = [0.0; 3];
    for i in 0..n {
        normal = add(normal, cross(p(i), p((i + 1) % n)));
    }
    let mut prev: Vec<usize> = (0..n).map(|i| (i + n - 1) % n).collect();
    let mut next: Vec<usize> = (0..n).map(|i| (i + 1) % n).collect();
    let angle = |i: usize, prev: &[usize], next: &[usize]| {
        interior_angle(p(prev[i]), p(i), p(next[i]), normal)
    };
    let mut ang: Vec<f64> = (0..n).map(|i| angle(i, &prev, &next)).collect();
    let mut alive = vec![true; n];
    let mut left = n;
    let mut tris = Vec::with_capacity(n.saturating_sub(2));
    let mut i0 = 0;
    while left > 3 {
        let mut best: Option<(bool, f64, usize)> = None;
        for i in (0..n).filter(|&i| alive[i]) {
            let free = !taken.contains(&key(lp[prev[i]], lp[next[i]]));
            let cand = (free, ang[i], i);
            let better = match best {
                None => true,
                Some((bf, ba, _)) => (free && !bf) || (free == bf && ang[i] < ba),
            };
            if better {
                best = Some(cand);
            }
        }
        let Some((_, _, i)) = best else { break };
        let (a, c) = (prev[i], next[i]);
        tris.push([lp[a], lp[i], lp[c]]);
        taken.insert(key(lp[a], lp[c]));
        alive[i] = false;
        next[a] = c;
        prev[c] = a;
        left -= 1;
        ang[a] = angle(a, &prev, &next);
        ang[c] = angle(c, &prev, &next);
        i0 = a;
    }
    let a = prev[i0];
    tris.push([lp[a], lp[i0], lp[next[i0]]]);
    tris
}

/// Rotate `face` so that it starts at `v`.
fn starting_at(face: [u32; 3], v: u32) -> [u32; 3] {
    let k = face.iter().position(|&x| x == v).unwrap_or(0);
    [face[k], face[(k + 1) % 3], face[(k + 2) % 3]]
}

fn face_normal(pos: &[Vec3], f: [u32; 3]) -> Vec3 {
    let [a, b, c] = f.map(|v| pos[v as usize]);
    cross(sub(b, a), sub(c, a))
}

/// The fill as it stands (its faces and new vertices), to go back to.
struct Snapshot {
    faces: Vec<[u32; 3]>,
    fill: Vec<(usize, f64)>,
    vertices: Vec<Vec3>,
    first_face: usize,
    first_new: usize,
}

impl Snapshot {
    fn take(w: &Work, first_face: usize, first_new: usize, fill: &[(usize, f64)]) -> Self {
        Snapshot {
            faces: w.mesh.faces[first_face..].to_vec(),
            fill: fill.to_vec(),
            vertices: w.mesh.vertices[first_new..].to_vec(),
            first_face,
            first_new,
        }
    }

    /// The state before any of the fill (faces from `first_face`, vertices from `first_new`).
    fn before(first_face: usize, first_new: usize) -> Self {
        Snapshot {
            faces: Vec::new(),
            fill: Vec::new(),
            vertices: Vec::new(),
            first_face,
            first_new,
        }
    }

    /// Back to this state, from a shorter or a longer one (a hole's fan may have fewer faces and
    /// vertices than the ear clipping it gives way to): every fill face and vertex is `FILL`.
    fn restore(&self, w: &mut Work, fill: &mut Vec<(usize, f64)>) {
        let nf = self.first_face + self.faces.len();
        w.mesh.faces.truncate(self.first_face);
        w.mesh.faces.extend_from_slice(&self.faces);
        w.f_origin.truncate(self.first_face);
        w.f_origin.resize(nf, FILL);
        w.f_corner.truncate(self.first_face);
        w.f_corner.resize(nf, [0, 1, 2]);
        w.mesh.vertices.truncate(self.first_new);
        w.mesh.vertices.extend_from_slice(&self.vertices);
        w.v_origin.truncate(self.first_new);
        w.v_origin
            .resize(self.first_new + self.vertices.len(), FILL);
        *fill = self.fill.clone();
    }
}

/// True when no edge has more than two fill faces and no two fill faces share their vertices.
fn manifold(w: &Work, fill: &[(usize, f64)]) -> bool {
    let mut edges: HashMap<(u32, u32), u8> = HashMap::new();
    let mut faces: HashSet<[u32; 3]> = HashSet::new();
    for &(f, _) in fill {
        let face = w.mesh.faces[f];
        let mut k = face;
        k.sort_unstable();
        if !faces.insert(k) {
            return false;
        }
        for i in 0..3 {
            let (a, b) = (face[i], face[(i + 1) % 3]);
            let n = edges.entry((a.min(b), a.max(b))).or_default();
            *n += 1;
            if *n > 2 {
                return false;
            }
        }
    }
    true
}

/// Twice the area over the longest edge squared (0 for a degenerate triangle).
fn aspect(pos: &[Vec3], f: [u32; 3]) -> f64 {
    let [a, b, c] = f.map(|v| pos[v as usize]);
    let l = dist(a, b).max(dist(b, c)).max(dist(c, a));
    if l > 0.0 {
        norm(face_normal(pos, f)) / (l * l)
    } else {
        0.0
    }
}

/// The angle at `o` between `p` and `q`.
fn angle_at(o: Vec3, p: Vec3, q: Vec3) -> f64 {
    let (u, w) = (sub(p, o), sub(q, o));
    norm(cross(u, w)).atan2(dot(u, w))
}

/// Refine the fill faces `fill` (indices into `w.mesh.faces`), each with its hole's target edge
/// length: interior edges longer than 4/3 of it split at their midpoints, then Delaunay flips.
fn refine(w: &mut Work, fill: &mut Vec<(usize, f64)>, fixed_edges: &HashSet<(u32, u32)>) {
    let key = |a: u32, b: u32| (a.min(b), a.max(b));
    for _ in 0..16 {
        let mut edges: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
        for (i, &(f, _)) in fill.iter().enumerate() {
            let face = w.mesh.faces[f];
            for k in 0..3 {
                edges
                    .entry(key(face[k], face[(k + 1) % 3]))
                    .or_default()
                    .push(i);
            }
        }
        let mut long: Vec<(f64, (u32, u32))> = edges
            .iter()
            .filter(|(_, fs)| fs.len() == 2)
            .filter_map(|(&(a, b), fs)| {
                let l = dist(w.mesh.vertices[a as usize], w.mesh.vertices[b as usize]);
                let target = fill[fs[0]].1.min(fill[fs[1]].1);
                (l > 4.0 / 3.0 * target).then_some((l, (a, b)))
            })
            .collect();
        if long.is_empty() {
            break;
        }
        long.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
        let mut touched = vec![false; fill.len()];
        for (_, (a, b)) in long {
            let fs = &edges[&(a, b)];
            let (i1, i2) = (fs[0], fs[1]);
            if touched[i1] || touched[i2] {
                continue;
            }
            touched[i1] = true;
            touched[i2] = true;
            let (f1, t) = fill[i1];
            let f2 = fill[i2].0;
            // f1 = (x, y, u) with x → y, f2 = (y, x, w).
            let g1 = w.mesh.faces[f1];
            let k = (0..3)
                .find(|&k| key(g1[k], g1[(k + 1) % 3]) == (a, b))
                .unwrap_or(0);
            let (x, y, u) = (g1[k], g1[(k + 1) % 3], g1[(k + 2) % 3]);
            let ww = starting_at(w.mesh.faces[f2], x)[1];
            let m = w.mesh.vertices.len() as u32;
            let mid = scale3(
                add(w.mesh.vertices[x as usize], w.mesh.vertices[y as usize]),
                0.5,
            );
            w.mesh.vertices.push(mid);
            w.v_origin.push(FILL);
            w.mesh.faces[f1] = [x, m, u];
            w.mesh.faces[f2] = [y, m, ww];
            let n = w.mesh.faces.len();
            w.push_face([m, y, u], FILL, [0, 1, 2]);
            w.push_face([m, x, ww], FILL, [0, 1, 2]);
            fill.push((n, t));
            fill.push((n + 1, t));
            touched.extend([true, true]);
        }
        flips(w, fill, fixed_edges);
    }
}

/// Delaunay flips of the fill's interior edges (never onto an edge the mesh already has, never
/// folding a face).
fn flips(w: &mut Work, fill: &[(usize, f64)], fixed_edges: &HashSet<(u32, u32)>) {
    let key = |a: u32, b: u32| (a.min(b), a.max(b));
    for _ in 0..10 {
        let mut edges: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
        for &(f, _) in fill {
            let face = w.mesh.faces[f];
            for k in 0..3 {
                edges
                    .entry(key(face[k], face[(k + 1) % 3]))
                    .or_default()
                    .push(f);
            }
        }
        let mut list: Vec<(u32, u32)> = edges
            .iter()
            .filter(|(_, fs)| fs.len() == 2)
            .map(|(&e, _)| e)
            .collect();
        list.sort_unstable();
        let mut changed = false;
        let mut touched: HashSet<usize> = HashSet::new();
        let mut made: HashSet<(u32, u32)> = HashSet::new();
        for (a, b) in list {
            let fs = &edges[&(a, b)];
            let (f1, f2) = (fs[0], fs[1]);
            if touched.contains(&f1) || touched.contains(&f2) {
                continue;
            }
            let g1 = w.mesh.faces[f1];
            let k = (0..3)
                .find(|&k| key(g1[k], g1[(k + 1) % 3]) == (a, b))
                .unwrap_or(0);
            let (x, y, u) = (g1[k], g1[(k + 1) % 3], g1[(k + 2) % 3]);
            let v = starting_at(w.mesh.faces[f2], x)[1];
            if u == v
                || fixed_edges.contains(&key(u, v))
                || edges.contains_key(&key(u, v))
                || made.contains(&key(u, v))
            {
                continue;
            }
            let pos = &w.mesh.vertices;
            let p = |i: u32| pos[i as usize];
            let opposite = angle_at(p(u), p(x), p(y)) + angle_at(p(v), p(y), p(x));
            if opposite <= std::f64::consts::PI + 1e-9 {
                continue;
            }
            let (n1, n2) = ([x, v, u], [v, y, u]);
            let before = add(face_normal(pos, g1), face_normal(pos, w.mesh.faces[f2]));
            if dot(face_normal(pos, n1), before) <= 0.0 || dot(face_normal(pos, n2), before) <= 0.0
            {
                continue;
            }
            w.mesh.faces[f1] = n1;
            w.mesh.faces[f2] = n2;
            // Two flips of one pass must not make the same edge.
            made.insert(key(u, v));
            touched.insert(f1);
            touched.insert(f2);
            changed = true;
        }
        if !changed {
            break;
        }
    }
}

/// Move the fill vertices (`first..`) to the solution of the uniform bi-Laplace equation with every
/// other vertex fixed. `ring` are the faces of the mesh around the hole's boundary (with the fill
/// faces, all the bi-Laplacian of the new vertices reads), so the cost is the hole's, not the mesh's.
/// Returns false when the system could not be solved (the fill is then flat).
fn fair(w: &mut Work, first: usize, fill: &[(usize, f64)], ring: &[usize]) -> bool {
    if first >= w.mesh.vertices.len() {
        return true;
    }
    // The hole's neighbourhood as a small mesh: local index → vertex of `w`.
    let mut local: HashMap<u32, u32> = HashMap::new();
    let mut global: Vec<u32> = Vec::new();
    let faces: Vec<[u32; 3]> = fill
        .iter()
        .map(|&(f, _)| f)
        .chain(ring.iter().copied())
        .map(|f| {
            w.mesh.faces[f].map(|v| {
                *local.entry(v).or_insert_with(|| {
                    global.push(v);
                    global.len() as u32 - 1
                })
            })
        })
        .collect();
    let part = Mesh {
        vertices: global
            .iter()
            .map(|&v| w.mesh.vertices[v as usize])
            .collect(),
        faces,
    };
    let topo = Topology::new(&part);
    // Unknowns: the new vertices, numbered in vertex order.
    let mut row = vec![usize::MAX; global.len()];
    let mut unknowns: Vec<usize> = (0..global.len())
        .filter(|&l| global[l] as usize >= first)
        .collect();
    unknowns.sort_by_key(|&l| global[l]);
    for (i, &l) in unknowns.iter().enumerate() {
        row[l] = i;
    }
    let m = unknowns.len();
    let neighbors = |v: usize| topo.vertex_neighbors(v).map(|x| x as usize);
    let deg = |v: usize| topo.vertex_edges(v).len() as f64;
    let mut trip: Vec<Triplet<usize, usize, f64>> = Vec::new();
    let mut rhs = Mat::<f64>::zeros(m, 3);
    // Row u of L² with L = D − A: deg(u)·L_u· − Σ_{v ~ u} L_v·.
    let add_row = |u: usize, v: usize, scale: f64, trip: &mut Vec<_>, rhs: &mut Mat<f64>| {
        let mut put = |col: usize, c: f64| {
            if row[col] != usize::MAX {
                trip.push(Triplet::new(row[u], row[col], c));
            } else {
                let x = part.vertices[col];
                for k in 0..3 {
                    rhs[(row[u], k)] -= c * x[k];
                }
            }
        };
        put(v, scale * deg(v));
        for nb in neighbors(v) {
            put(nb, -scale);
        }
    };
    for &u in &unknowns {
        add_row(u, u, deg(u), &mut trip, &mut rhs);
        for v in neighbors(u) {
            add_row(u, v, -1.0, &mut trip, &mut rhs);
        }
    }
    let Ok(a) = SparseColMat::try_new_from_triplets(m, m, &trip) else {
        return false;
    };
    let Ok(llt) = a.sp_cholesky(Side::Lower) else {
        return false;
    };
    let x = llt.solve(&rhs);
    if (0..m).any(|i| (0..3).any(|k| !x[(i, k)].is_finite())) {
        return false;
    }
    for (i, &l) in unknowns.iter().enumerate() {
        w.mesh.vertices[global[l] as usize] = [x[(i, 0)], x[(i, 1)], x[(i, 2)]];
    }
    true
}

/// Whether a fill (its faces with their target edge lengths) is good enough to keep.
type Usable<'a> = dyn Fn(&Work, &[(usize, f64)]) -> bool + 'a;

/// How far one hole's fill got.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Closed {
    Faired,
    Flat,
    Unrefined,
}

/// Refine and fair the fill `fill` of one hole (its faces from `first_face`, its new vertices from
/// `first_new`), each step kept only while the fill stays usable (and, for the second flip-and-fair
/// pass, where the worst triangle gets better); else the step before it. `None` when not even the
/// starting triangulation is usable.
fn close(
    w: &mut Work,
    fill: &mut Vec<(usize, f64)>,
    (first_face, first_new): (usize, usize),
    fixed: &HashSet<(u32, u32)>,
    ring: &[usize],
    usable: &Usable<'_>,
) -> Option<Closed> {
    let clipped = Snapshot::take(w, first_face, first_new, fill);
    refine(w, fill, fixed);
    let flat = Snapshot::take(w, first_face, first_new, fill);
    // Fair, flip once more on the faired shape (fairing can thin triangles the flat fill had not),
    // and fair the new connectivity.
    if fair(w, first_new, fill, ring) && usable(w, fill) {
        let faired = Snapshot::take(w, first_face, first_new, fill);
        let worst = |w: &Work, fill: &[(usize, f64)]| {
            fill.iter()
                .map(|&(f, _)| aspect(&w.mesh.vertices, w.mesh.faces[f]))
                .fold(f64::INFINITY, f64::min)
        };
        let before = worst(w, fill);
        flips(w, fill, fixed);
        if !fair(w, first_new, fill, ring) || worst(w, fill) <= before || !usable(w, fill) {
            faired.restore(w, fill);
        }
        return Some(Closed::Faired);
    }
    flat.restore(w, fill);
    if usable(w, fill) {
        return Some(Closed::Flat);
    }
    clipped.restore(w, fill);
    usable(w, fill).then_some(Closed::Unrefined)
}

/// Close every hole of `w` (see the module), or refuse when the fills would add more than
/// `s.max_fill_area` of the surface's area.
pub(crate) fn fill(w: &mut Work, s: &RepairSettings) -> Result<(), Refusal> {
    let loops = boundary_loops(&w.mesh)?;
    if loops.is_empty() {
        return Ok(());
    }
    let total = w.mesh.area().max(f64::MIN_POSITIVE);
    let key = |a: u32, b: u32| (a.min(b), a.max(b));
    // Edges the mesh has among boundary vertices: a fill must not add them again.
    let on_loop: HashSet<u32> = loops.iter().flatten().copied().collect();
    let mut fixed: HashSet<(u32, u32)> = HashSet::new();
    for face in &w.mesh.faces {
        for k in 0..3 {
            let (a, b) = (face[k], face[(k + 1) % 3]);
            if on_loop.contains(&a) && on_loop.contains(&b) {
                fixed.insert(key(a, b));
            }
        }
    }
    let mut taken = fixed.clone();
    let mut tris: Vec<(Vec<[u32; 3]>, f64)> = Vec::with_capacity(loops.len());
    let mut added = 0.0;
    for lp in &loops {
        let t = ear_clip(&w.mesh.vertices, lp, &mut taken);
        added += t
            .iter()
            .map(|&f| 0.5 * norm(face_normal(&w.mesh.vertices, f)))
            .sum::<f64>();
        let n = lp.len();
        let target = (0..n)
            .map(|i| {
                dist(
                    w.mesh.vertices[lp[i] as usize],
                    w.mesh.vertices[lp[(i + 1) % n] as usize],
                )
            })
            .sum::<f64>()
            / n as f64;
        tris.push((t, target));
    }
    let percent = 100.0 * added / total;
    let largest = loops.iter().map(Vec::len).max().unwrap_or(0);
    if added > 0.5 * total {
        return Err(Refusal::MostlyHoles {
            holes: loops.len(),
            percent,
        });
    }
    if added > s.max_fill_area * total {
        let scans = RepairSettings::for_scans().max_fill_area;
        return Err(Refusal::LargeHoles {
            holes: loops.len(),
            percent,
            largest,
            limit: 100.0 * s.max_fill_area,
            hint: if s.max_fill_area < scans {
                "for a scan, `semmap register` closes holes up to 20% of the area; or fill them in a mesh editor"
            } else {
                "fill the largest holes in a mesh editor first"
            },
        });
    }
    let first_new = w.mesh.vertices.len();
    let min_area = 1e-12
        * w.mesh
            .bounds()
            .0
            .iter()
            .zip(w.mesh.bounds().1)
            .map(|(l, h)| (h - l).powi(2))
            .sum::<f64>();
    // A fill is usable when it is manifold and no triangle is (nearly) degenerate.
    let usable = |w: &Work, fill: &[(usize, f64)]| {
        manifold(w, fill)
            && fill.iter().all(|&(f, _)| {
                0.5 * norm(face_normal(&w.mesh.vertices, w.mesh.faces[f])) > min_area
                    && aspect(&w.mesh.vertices, w.mesh.faces[f]) > 1e-4
            })
    };
    // The mesh's faces around each loop, for fairing each hole on its own.
    let mut ring: Vec<Vec<usize>> = vec![Vec::new(); loops.len()];
    {
        let mut loop_of: HashMap<u32, usize> = HashMap::new();
        for (i, lp) in loops.iter().enumerate() {
            loop_of.extend(lp.iter().map(|&v| (v, i)));
        }
        for (f, face) in w.mesh.faces.iter().enumerate() {
            let mut ls: Vec<usize> = face
                .iter()
                .filter_map(|v| loop_of.get(v).copied())
                .collect();
            ls.dedup();
            for l in ls {
                if ring[l].last() != Some(&f) {
                    ring[l].push(f);
                }
            }
        }
    }
    // Each hole on its own: the ear clipping refined and faired; where even the ear clipping has a
    // degenerate triangle (a loop with nearly collinear runs), a fan about the loop's centroid,
    // refined and faired.
    let mut fill: Vec<(usize, f64)> = Vec::new();
    let mut closed: Vec<Closed> = Vec::with_capacity(loops.len());
    for ((t, target), (lp, ring)) in tris.into_iter().zip(loops.iter().zip(&ring)) {
        let start = (w.mesh.faces.len(), w.mesh.vertices.len());
        let mut one: Vec<(usize, f64)> = Vec::with_capacity(4 * t.len());
        for f in t {
            one.push((w.mesh.faces.len(), target));
            w.push_face(f, FILL, [0, 1, 2]);
        }
        let mut how = close(w, &mut one, start, &fixed, ring, &usable);
        if how != Some(Closed::Faired) {
            let clipped = Snapshot::take(w, start.0, start.1, &one);
            Snapshot::before(start.0, start.1).restore(w, &mut one);
            let c = scale3(
                lp.iter()
                    .fold([0.0; 3], |s, &v| add(s, w.mesh.vertices[v as usize])),
                1.0 / lp.len() as f64,
            );
            let m = w.mesh.vertices.len() as u32;
            w.mesh.vertices.push(c);
            w.v_origin.push(FILL);
            for i in 0..lp.len() {
                one.push((w.mesh.faces.len(), target));
                w.push_face([lp[i], lp[(i + 1) % lp.len()], m], FILL, [0, 1, 2]);
            }
            let fan = close(w, &mut one, start, &fixed, ring, &usable);
            // `None` ranks last: keep the fan only where it got further.
            let rank = |c: Option<Closed>| c.map_or(3, |c| c as u8);
            if rank(fan) < rank(how) {
                how = fan;
            } else {
                clipped.restore(w, &mut one);
            }
        }
        let Some(how) = how else {
            return Err(Refusal::Remaining(format!(
                "the hole at vertex {} of the file ({} boundary edges) could not be closed without degenerate triangles; fill it in a mesh editor",
                w.v_origin[lp[0] as usize],
                lp.len()
            )));
        };
        closed.push(how);
        fill.extend(one);
    }
    let count = |c: Closed| closed.iter().filter(|&&x| x == c).count();
    let how = match (count(Closed::Flat), count(Closed::Unrefined)) {
        (0, 0) => "faired".to_string(),
        (flat, unrefined) => {
            let mut parts = Vec::new();
            if flat > 0 {
                parts.push(format!("{flat} left flat"));
            }
            if unrefined > 0 {
                parts.push(format!("{unrefined} left flat and unrefined"));
            }
            tracing::warn!(
                "repair: {} hole fill(s) could not be faired ({})",
                flat + unrefined,
                parts.join(", ")
            );
            format!("{} faired, {}", count(Closed::Faired), parts.join(", "))
        }
    };
    let new_vertices = w.mesh.vertices.len() - first_new;
    let at: Vec<usize> = loops
        .iter()
        .take(8)
        .map(|lp| w.v_origin[lp[0] as usize] as usize)
        .collect();
    w.note(
        RepairKind::Holes,
        loops.len(),
        format!(
            "closed {} ({} faces, {} new vertices, {:.2}% of the area added, {how}; the largest had {} boundary edges)",
            if loops.len() == 1 { "1 hole".to_string() } else { format!("{} holes", loops.len()) },
            fill.len(),
            new_vertices,
            percent,
            largest
        ),
        at,
    );
    Ok(())
}
