//! Untangling a vertex table (issue 20): where A's triangles, laid onto B through the table (the
//! straight triangle through its corners' images, FORMATS' Inv), face against B's normals, the
//! images of their corners are moved on B until they do not.
//!
//! The continuous map h never folds (det J_h > 0 everywhere), but its vertex table does: on 1–10 %
//! of A's triangles, in clusters where one triangle of A covers a curved part of B (a leg, an ear,
//! a finger) larger than itself, so its chord triangle cuts across B. The identity map between the
//! two square layouts already has most of them (cougar → grazing: 4.0 % at the first step of h,
//! 4.2 % at the end), and a chord term in h's loss did not remove them (weights 10³ and 10⁴:
//! 4.2 → 4.0 and 4.2 %, the count unchanged through training): h is one smooth MLP over the
//! square and cannot move single vertices. So the table is repaired where it is written.
//!
//! Each sweep visits the vertices of the inverted (or collapsed) triangles in order
//! (Gauss–Seidel) and tries, for each, points of B near its neighbours' images: the closest points
//! on B (within [`UntangleSettings::rings`] rings of the faces where the vertex and its neighbours
//! land) to the vertex's image moved toward its neighbours' mean by 1, ½ and ¼ of the way and
//! toward each neighbour's image by 0.3 and 0.6, and the centroids of those faces within
//! [`UntangleSettings::reach`] times the neighbours' spread of their mean. A candidate is taken
//! when it lowers the vertex's triangles' hinge energy Σ max(0, m − cos θ) (θ: a chord normal
//! against the sum of B's normals at its corners, as [`crate::metrics::inv`] compares them)
//! without inverting or collapsing more of them; the best candidate wins. Sweeps stop when nothing
//! moves. On the benchmark pairs Acc changes by −0.07 to +0.15 (×100/√area) and Bij grows by about
//! half (docs/BENCHMARKS.md, "Untangling the tables"); report.json lists how many vertices moved
//! and how far.
//!
//! Written by hand: no crate untangles a map between two surfaces; the pieces (closest point on a
//! triangle, the meshes' adjacency) are the mesh crate's.

use crate::mesh::topology::Topology;
use crate::mesh::{add, closest::closest_on_triangle, dist, dot, scale3, sub, FacePoint};
use crate::mesh::{Mesh, Vec3};

/// How the tables are untangled.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct UntangleSettings {
    /// Most sweeps over the inverted triangles' vertices.
    pub sweeps: usize,
    /// The hinge's margin m: triangles whose chord faces B at a cosine below it add to a vertex's
    /// energy (a little above 0, so that a triangle is not left on the edge of inverting).
    pub margin: f64,
    /// Rings of B's faces around where a vertex and its neighbours land that its new image may
    /// lie on (rings 2 and reach 1 → rings 3 and reach 2: TOSCA's mean Inv 0.32 → 0.27 %).
    pub rings: usize,
    /// Face centroids are candidates up to this many times the farthest neighbour's distance from
    /// the neighbours' mean.
    pub reach: f64,
}

impl Default for UntangleSettings {
    fn default() -> Self {
        UntangleSettings {
            sweeps: 30,
            margin: 0.2,
            rings: 3,
            reach: 2.0,
        }
    }
}

/// What untangling one table did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Untangled {
    /// Percent of the source's triangles inverted (FORMATS' Inv) before and after.
    pub inv_before: f64,
    pub inv_after: f64,
    /// Vertices whose image moved.
    pub moved: usize,
    /// How far they moved on the target (Euclidean), ÷ √area(target) ×100: mean over the moved
    /// vertices, and the largest.
    pub moved_mean_x100: f64,
    pub moved_max_x100: f64,
    /// Sweeps run (the last one moved nothing, unless the limit was reached).
    pub sweeps: usize,
    pub seconds: f64,
}

/// The table's images as points, the target's unit face normals, and the adjacency the sweeps
/// need.
struct Work<'a> {
    src: &'a Mesh,
    dst: &'a Mesh,
    normals: Vec<Vec3>,
    ts: Topology,
    td: Topology,
    pos: Vec<Vec3>,
    margin: f64,
}

impl Work<'_> {
    /// (cos θ, inverted, collapsed) of source face `f` under the current images: θ between its
    /// chord triangle's normal and the sum of the target's normals where its corners land; a chord
    /// triangle collapsed to a point or a line (which Inv counts apart) has cos −1 here, so that
    /// the hinge pushes it open.
    fn face(&self, table: &[FacePoint], f: usize) -> (f64, bool, bool) {
        let c = self.src.faces[f];
        let q = c.map(|v| self.pos[v as usize]);
        let (n, r) = crate::metrics::chord_and_reference(
            q,
            c.map(|v| table[v as usize].face),
            &self.normals,
        );
        let len = (dot(n, n) * dot(r, r)).sqrt();
        // Collapsed, or so nearly (sine of the corner angle under 1e-6) that rounding the table
        // could collapse it.
        let (e1, e2) = (sub(q[1], q[0]), sub(q[2], q[0]));
        if dot(n, n) < 1e-30 || dot(n, n) < 1e-12 * dot(e1, e1) * dot(e2, e2) || len <= 0.0 {
            return (-1.0, false, true);
        }
        let cos = dot(n, r) / len;
        (cos, cos < 0.0, false)
    }

    /// Hinge energy, inverted and collapsed counts of vertex `v`'s faces.
    fn energy(&self, table: &[FacePoint], v: usize) -> (f64, usize, usize) {
        self.ts
            .vertex_faces(v)
            .iter()
            .fold((0.0, 0, 0), |(e, n, z), &f| {
                let (c, inv, collapsed) = self.face(table, f as usize);
                (
                    e + (self.margin - c).max(0.0),
                    n + inv as usize,
                    z + collapsed as usize,
                )
            })
    }

    /// Target faces within `rings` rings (by shared vertices) of `seeds`, sorted.
    fn rings(&self, seeds: &mut Vec<u32>, rings: usize) {
        seeds.sort_unstable();
        seeds.dedup();
        for _ in 0..rings {
            let mut next = seeds.clone();
            for &f in seeds.iter() {
                for &v in &self.dst.faces[f as usize] {
                    next.extend_from_slice(self.td.vertex_faces(v as usize));
                }
            }
            next.sort_unstable();
            next.dedup();
            *seeds = next;
        }
    }
}

/// A candidate image as the table file will hold it ([`crate::metrics::as_written`]), with its
/// position: candidates are judged as written, so that rounding cannot collapse a triangle.
fn rounded(p: FacePoint, dst: &Mesh) -> (Vec3, FacePoint) {
    let p = crate::metrics::as_written(&p);
    (p.position(dst), p)
}

/// Untangle `table` (an image on `dst` for every vertex of `src`) in place; see the module doc.
/// Moved entries are rounded as the table files hold them ([`crate::metrics::as_written`]).
pub fn untangle(
    src: &Mesh,
    dst: &Mesh,
    table: &mut [FacePoint],
    s: &UntangleSettings,
) -> Untangled {
    let t0 = std::time::Instant::now();
    let mut w = Work {
        src,
        dst,
        normals: dst.face_normals(),
        ts: Topology::new(src),
        td: Topology::new(dst),
        pos: table.iter().map(|p| p.position(dst)).collect(),
        margin: s.margin,
    };
    let start = w.pos.clone();
    let bad_faces = |w: &Work, table: &[FacePoint]| -> Vec<usize> {
        (0..src.faces.len())
            .filter(|&f| {
                let (_, inv, collapsed) = w.face(table, f);
                inv || collapsed
            })
            .collect()
    };
    let mut out = Untangled {
        inv_before: crate::metrics::inv(src, dst, table).0,
        ..Default::default()
    };
    let mut candidates: Vec<(Vec3, FacePoint)> = Vec::new();
    let mut near: Vec<u32> = Vec::new();
    let mut nbrs: Vec<u32> = Vec::new();
    for sweep in 0..s.sweeps {
        out.sweeps = sweep + 1;
        let mut visit: Vec<u32> = bad_faces(&w, table)
            .into_iter()
            .flat_map(|f| src.faces[f])
            .collect();
        visit.sort_unstable();
        visit.dedup();
        let mut moved = 0;
        for &v in &visit {
            let v = v as usize;
            let (e0, inv0, col0) = w.energy(table, v);
            if e0 <= 0.0 {
                continue;
            }
            nbrs.clear();
            nbrs.extend(w.ts.vertex_neighbors(v));
            if nbrs.is_empty() {
                continue;
            }
            let mean = scale3(
                nbrs.iter()
                    .fold([0.0; 3], |acc, &n| add(acc, w.pos[n as usize])),
                1.0 / nbrs.len() as f64,
            );
            let reach = nbrs
                .iter()
                .map(|&n| dist(w.pos[n as usize], mean))
                .fold(0.0, f64::max);
            near.clear();
            near.push(table[v].face);
            near.extend(nbrs.iter().map(|&n| table[n as usize].face));
            w.rings(&mut near, s.rings);
            candidates.clear();
            let toward_mean = [1.0, 0.5, 0.25].map(|alpha| (mean, alpha));
            let toward_nbrs = nbrs
                .iter()
                .flat_map(|&n| [0.3, 0.6].map(|alpha| (w.pos[n as usize], alpha)));
            for (goal, alpha) in toward_mean.into_iter().chain(toward_nbrs) {
                let x = add(w.pos[v], scale3(sub(goal, w.pos[v]), alpha));
                let best = near
                    .iter()
                    .map(|&f| {
                        let (q, bary) = closest_on_triangle(x, &dst.corners(f as usize));
                        (dist(q, x), q, FacePoint { face: f, bary })
                    })
                    .min_by(|a, b| a.0.total_cmp(&b.0));
                if let Some((_, _, p)) = best {
                    candidates.push(rounded(p, dst));
                }
            }
            for &f in &near {
                let c = dst.corners(f as usize);
                let centroid = scale3(add(add(c[0], c[1]), c[2]), 1.0 / 3.0);
                if dist(centroid, mean) <= reach * s.reach {
                    let bary = [1.0 / 3.0; 3];
                    candidates.push(rounded(FacePoint { face: f, bary }, dst));
                }
            }
            let (keep_pos, keep_point) = (w.pos[v], table[v]);
            let mut best: Option<(f64, Vec3, FacePoint)> = None;
            for &(q, p) in &candidates {
                w.pos[v] = q;
                table[v] = p;
                let (e, inv, col) = w.energy(table, v);
                if inv <= inv0 && col <= col0 && e < e0 - 1e-12 && best.is_none_or(|b| e < b.0) {
                    best = Some((e, q, p));
                }
            }
            match best {
                Some((_, q, p)) => {
                    w.pos[v] = q;
                    table[v] = p;
                    moved += 1;
                }
                None => {
                    w.pos[v] = keep_pos;
                    table[v] = keep_point;
                }
            }
        }
        if moved == 0 {
            break;
        }
    }
    out.inv_after = crate::metrics::inv(src, dst, table).0;
    let scale = 100.0 / dst.area().sqrt().max(1e-300);
    let moves: Vec<f64> = w
        .pos
        .iter()
        .zip(&start)
        .map(|(p, q)| dist(*p, *q))
        .filter(|&d| d > 0.0)
        .collect();
    out.moved = moves.len();
    if !moves.is_empty() {
        out.moved_mean_x100 = scale * moves.iter().sum::<f64>() / moves.len() as f64;
        out.moved_max_x100 = scale * moves.iter().copied().fold(0.0, f64::max);
    }
    out.seconds = t0.elapsed().as_secs_f64();
    out
}

/// Untangle both tables of `map` (A's triangles onto B, and B's onto A) and refresh its Inv,
/// collapsed share and Bij from the tables as they now are; the tables as h gave them are
/// described by the returned records' `inv_before`.
pub fn untangle_map(a: &Mesh, b: &Mesh, map: &mut crate::map::MapResult, s: &UntangleSettings) {
    let ab = untangle(a, b, &mut map.a_to_b, s);
    let ba = untangle(b, a, &mut map.b_to_a, s);
    let (inv, collapsed) = crate::metrics::inv(a, b, &map.a_to_b);
    map.inv_percent = inv;
    map.collapsed_percent = collapsed;
    map.bij = crate::metrics::bij(a, b, &map.a_to_b, &map.b_to_a);
    map.area_distortion = crate::metrics::area_distortion(a, b, &map.a_to_b);
    map.untangled = Some([ab, ba]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{shapes, ClosestPoint, SurfacePoint};

    /// A table from `src` to `dst`: each vertex of `src` moved by `jitter` × the mean edge length
    /// in a seeded random direction, then to its closest point on `dst`.
    fn jittered_table(src: &Mesh, dst: &Mesh, jitter: f64) -> Vec<FacePoint> {
        let closest = ClosestPoint::new(dst);
        let step = jitter * src.mean_edge_length();
        let mut rng = 7u64;
        let mut next = || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (rng >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        src.vertices
            .iter()
            .map(|&p| {
                let q = add(p, [next() * step, next() * step, next() * step]);
                match closest.query(q) {
                    Some((SurfacePoint::Face { f, bary }, _)) => FacePoint { face: f, bary },
                    other => panic!("closest point {other:?}"),
                }
            })
            .collect()
    }

    /// A noisy map of a bumpy sphere onto a finer copy folds A's triangles as the tables lay
    /// them; untangling removes nearly all of those folds without collapsing any triangle, moving
    /// each image by no more than a few edges, and leaves a clean table as it is.
    #[test]
    fn untangles_a_noisy_table_and_leaves_a_clean_one() {
        let src = shapes::blob(3);
        let dst = shapes::blob(4);
        let mut table = jittered_table(&src, &dst, 0.6);
        let s = UntangleSettings::default();
        let r = untangle(&src, &dst, &mut table, &s);
        assert!(r.inv_before > 3.0, "{r:?}");
        assert!(r.inv_after < r.inv_before / 5.0, "{r:?}");
        assert_eq!(r.inv_after, crate::metrics::inv(&src, &dst, &table).0);
        assert_eq!(crate::metrics::inv(&src, &dst, &table).1, 0.0, "collapsed");
        let edge_x100 = 100.0 * src.mean_edge_length() / dst.area().sqrt();
        assert!(
            r.moved > 0 && r.moved_max_x100 < 4.0 * edge_x100,
            "{r:?} edge {edge_x100}"
        );
        for p in &table {
            assert!(
                (p.bary.iter().sum::<f64>() - 1.0).abs() < 1e-6 && p.bary.iter().all(|&b| b >= 0.0)
            );
        }

        let mut clean = jittered_table(&src, &dst, 0.0);
        let before = clean.clone();
        let r = untangle(&src, &dst, &mut clean, &s);
        assert_eq!((r.inv_before, r.moved), (0.0, 0), "{r:?}");
        assert_eq!(clean, before);
    }
}
