//! A shape's up axis among ±x, ±y, ±z from where it stands on the ground (alone, or pooled with
//! the shape it is mapped to).
//!
//! The ViT does not tell upright renders from others (docs/BENCHMARKS.md: its patch descriptors
//! match by position in the image, so an upside-down shape agrees with an upright one about as well
//! as another upright one does), so the estimate is geometric: a creature standing on the ground
//! touches it with several separate supports (feet), while its top and its sides show one piece.
//! For each candidate up direction `d`, with heights `h = d · p` over the shape's extent `E` along
//! `d`:
//! - `supports`: the connected pieces of the bottom slab (`h < min + SLAB · E`) that reach the
//!   ground (some vertex with `h < min + TOUCH · E`), at most one where `E` is under `FLAT` of the
//!   largest extent (a shape that flat along `d` would be lying on its side, with no room for legs);
//! - `top_pieces`: the pieces of the top slab (`h > max − SLAB · E`);
//! - `extent`: `E` over the largest extent (a tall shape stands on its long axis).
//!
//! The candidate with the most supports wins, ties go to fewer top pieces, then the larger extent.
//! Two shapes known to share an up axis (files from one source) pool their measures
//! ([`estimate_shared_up`]: what `--up auto` and, where the contacts decide, the default use). The
//! slab and touch fractions were chosen among 18 settings on ../shared/data, `FLAT` among 0.2–0.5
//! (docs/BENCHMARKS.md, where the accuracy and the failures are listed); there is no held-out set.

use crate::mesh::topology::UnionFind;
use crate::mesh::UpAxis;
use crate::Mesh;

/// Bottom (and top) slab, as a fraction of the extent along the candidate up direction.
pub const SLAB: f64 = 0.2;
/// A slab piece touches the ground when it reaches this fraction of the extent above the minimum.
pub const TOUCH: f64 = 0.05;
/// Along a candidate up direction where the shape is flatter than this fraction of its largest
/// extent there is no room for legs: the shape would be lying on its flattest side (a standing
/// human taken as lying on its back touches the ground with head, shoulders, seat and heels), so
/// it counts as one support at most.
pub const FLAT: f64 = 0.3;

/// One candidate up axis and its ground-support measures.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct UpCandidate {
    pub axis: UpAxis,
    pub supports: usize,
    pub top_pieces: usize,
    pub extent: f64,
}

/// The estimated up axis with every candidate's measures.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct UpEstimate {
    /// The chosen axis.
    pub axis: UpAxis,
    /// What separated the winner from the runner-up.
    pub decided_by: Decided,
    pub candidates: Vec<UpCandidate>,
}

/// Which measure separated the winning candidate from the runner-up (report.json: lowercase).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Decided {
    /// More ground supports.
    Supports,
    /// As many supports, fewer top pieces.
    Top,
    /// Only the extent along the axis (weak).
    Extent,
    /// Nothing: the earlier axis of the candidate order won (weak).
    Tie,
}

impl Decided {
    pub fn as_str(self) -> &'static str {
        match self {
            Decided::Supports => "supports",
            Decided::Top => "top",
            Decided::Extent => "extent",
            Decided::Tie => "tie",
        }
    }
}

impl UpEstimate {
    /// Whether the estimate does not rest on the ground-contact measures (extent or tie order only).
    pub fn is_weak(&self) -> bool {
        matches!(self.decided_by, Decided::Extent | Decided::Tie)
    }
}

/// Join the vertices with `inside[v]` along the mesh edges between them, in `uf`.
fn join(mesh: &Mesh, inside: &[bool], uf: &mut UnionFind) {
    for f in &mesh.faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            if inside[a as usize] && inside[b as usize] {
                uf.union(a, b);
            }
        }
    }
}

/// How many pieces of `uf` the vertices `vs` fall in.
fn distinct(uf: &mut UnionFind, vs: impl Iterator<Item = u32>) -> usize {
    let mut roots: Vec<u32> = vs.map(|v| uf.find(v)).collect();
    roots.sort_unstable();
    roots.dedup();
    roots.len()
}

fn measure(mesh: &Mesh, used: &[bool], axis: UpAxis, largest: f64) -> UpCandidate {
    let d = axis.direction();
    let h: Vec<f64> = mesh
        .vertices
        .iter()
        .map(|p| p[0] * d[0] + p[1] * d[1] + p[2] * d[2])
        .collect();
    let (lo, hi) = (0..h.len())
        .filter(|&v| used[v])
        .fold((f64::MAX, f64::MIN), |(l, u), v| (l.min(h[v]), u.max(h[v])));
    let e = (hi - lo).max(f64::MIN_POSITIVE);
    let n = mesh.vertices.len();
    let below = |t: f64| -> Vec<bool> { (0..n).map(|v| used[v] && h[v] < lo + t * e).collect() };
    let (bottom, ground) = (below(SLAB), below(TOUCH));
    let top: Vec<bool> = (0..n).map(|v| used[v] && h[v] > hi - SLAB * e).collect();
    let mut uf = UnionFind::new(n);
    join(mesh, &bottom, &mut uf);
    let mut supports = distinct(&mut uf, (0..n as u32).filter(|&v| ground[v as usize]));
    let extent = e / largest.max(f64::MIN_POSITIVE);
    if extent < FLAT {
        supports = supports.min(1);
    }
    let mut uf = UnionFind::new(n);
    join(mesh, &top, &mut uf);
    let top_pieces = distinct(&mut uf, (0..n as u32).filter(|&v| top[v as usize]));
    UpCandidate {
        axis,
        supports,
        top_pieces,
        extent,
    }
}

/// Every candidate up axis's measures for `mesh`, in the order of [`UpAxis::ALL`].
fn candidates(mesh: &Mesh) -> Vec<UpCandidate> {
    let (lo, hi) = mesh.bounds();
    let largest = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f64, f64::max);
    // Vertices no face uses would count as pieces of their own.
    let mut used = vec![false; mesh.vertices.len()];
    for f in &mesh.faces {
        for &v in f {
            used[v as usize] = true;
        }
    }
    UpAxis::ALL
        .iter()
        .map(|&a| measure(mesh, &used, a, largest))
        .collect()
}

/// The winner among `candidates` (most supports, then fewer top pieces, then larger extent; among
/// exact ties the earlier axis of [`UpAxis::ALL`], +y first).
fn choose(candidates: Vec<UpCandidate>) -> UpEstimate {
    let mut order: Vec<usize> = (0..candidates.len()).collect();
    // Stable sort: exact ties keep the candidate order.
    order.sort_by(|&i, &j| {
        let (a, b) = (&candidates[i], &candidates[j]);
        b.supports
            .cmp(&a.supports)
            .then(a.top_pieces.cmp(&b.top_pieces))
            .then(b.extent.total_cmp(&a.extent))
    });
    let (w, r) = (&candidates[order[0]], &candidates[order[1]]);
    let decided_by = if w.supports != r.supports {
        Decided::Supports
    } else if w.top_pieces != r.top_pieces {
        Decided::Top
    } else if (w.extent - r.extent).abs() > 1e-9 {
        Decided::Extent
    } else {
        Decided::Tie
    };
    UpEstimate {
        axis: w.axis,
        decided_by,
        candidates,
    }
}

/// The up axis of `mesh` among the six axis directions (see the module notes).
pub fn estimate_up(mesh: &Mesh) -> UpEstimate {
    choose(candidates(mesh))
}

/// One up axis for two shapes known to share it (files from the same source: `--up auto`): the
/// same rule on both shapes' evidence pooled — supports and top pieces added, extents averaged.
/// Right more often than either shape alone (docs/BENCHMARKS.md: on all 15 SMAL_r pairs, where
/// each shape alone is right on 21 of 25 shapes), since a pose that hides the feet of one shape
/// rarely hides the other's.
pub fn estimate_shared_up(a: &Mesh, b: &Mesh) -> UpEstimate {
    pool(&estimate_up(a), &estimate_up(b))
}

/// [`estimate_shared_up`] from the two shapes' own estimates (their candidates' measures pooled).
pub fn pool(a: &UpEstimate, b: &UpEstimate) -> UpEstimate {
    let pooled = a
        .candidates
        .iter()
        .zip(&b.candidates)
        .map(|(x, y)| UpCandidate {
            axis: x.axis,
            supports: x.supports + y.supports,
            top_pieces: x.top_pieces + y.top_pieces,
            extent: 0.5 * (x.extent + y.extent),
        })
        .collect();
    choose(pooled)
}
