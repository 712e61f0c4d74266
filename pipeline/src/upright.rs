//! A single shape's up axis among ±x, ±y, ±z from where it stands on the ground.
//!
//! The ViT does not tell upright renders from others (docs/BENCHMARKS.md: its patch descriptors
//! match by position in the image, so an upside-down shape agrees with an upright one about as well
//! as another upright one does), so the estimate is geometric: a creature standing on the ground
//! touches it with several separate supports (feet), while its top and its sides show one piece.
//! For each candidate up direction `d`, with heights `h = d · p` over the shape's extent `E` along
//! `d`:
//! - `supports`: the connected pieces of the bottom slab (`h < min + SLAB · E`) that reach the
//!   ground (some vertex with `h < min + TOUCH · E`);
//! - `top_pieces`: the pieces of the top slab (`h > max − SLAB · E`);
//! - `extent`: `E` over the largest extent (a tall shape stands on its long axis).
//!
//! The candidate with the most supports wins, ties go to fewer top pieces, then the larger extent. The
//! slab and touch fractions were chosen among 18 settings on ../shared/data (docs/BENCHMARKS.md,
//! where the accuracy and the failures are listed); there is no held-out set.

use crate::mesh::topology::UnionFind;
use crate::Mesh;

/// Bottom (and top) slab, as a fraction of the extent along the candidate up direction.
pub const SLAB: f64 = 0.2;
/// A slab piece touches the ground when it reaches this fraction of the extent above the minimum.
pub const TOUCH: f64 = 0.05;

/// One candidate up axis and its ground-support measures.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct UpCandidate {
    pub axis: String,
    pub supports: usize,
    pub top_pieces: usize,
    pub extent: f64,
}

/// The estimated up axis with every candidate's measures.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct UpEstimate {
    /// The chosen axis ("+y", "-y", "+z", "-z", "+x", "-x").
    pub axis: String,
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

/// The unit direction of an axis name.
fn direction(axis: &str) -> [f64; 3] {
    let s = if axis.starts_with('-') { -1.0 } else { 1.0 };
    match axis.trim_start_matches(['+', '-']) {
        "x" => [s, 0.0, 0.0],
        "z" => [0.0, 0.0, s],
        _ => [0.0, s, 0.0],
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

fn measure(mesh: &Mesh, used: &[bool], axis: &str, largest: f64) -> UpCandidate {
    let d = direction(axis);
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
    let supports = distinct(&mut uf, (0..n as u32).filter(|&v| ground[v as usize]));
    let mut uf = UnionFind::new(n);
    join(mesh, &top, &mut uf);
    let top_pieces = distinct(&mut uf, (0..n as u32).filter(|&v| top[v as usize]));
    UpCandidate {
        axis: axis.to_string(),
        supports,
        top_pieces,
        extent: e / largest.max(f64::MIN_POSITIVE),
    }
}

/// The up axis of `mesh` among the six axis directions (see the module notes).
pub fn estimate_up(mesh: &Mesh) -> UpEstimate {
    let (lo, hi) = mesh.bounds();
    let largest = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f64, f64::max);
    // Vertices no face uses would count as pieces of their own.
    let mut used = vec![false; mesh.vertices.len()];
    for f in &mesh.faces {
        for &v in f {
            used[v as usize] = true;
        }
    }
    let candidates: Vec<UpCandidate> = crate::matching::UP_AXES
        .iter()
        .map(|a| measure(mesh, &used, a, largest))
        .collect();
    let mut order: Vec<usize> = (0..candidates.len()).collect();
    // Stable: among exact ties the earlier axis of UP_AXES (+y first) wins.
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
        axis: w.axis.clone(),
        decided_by,
        candidates,
    }
}
