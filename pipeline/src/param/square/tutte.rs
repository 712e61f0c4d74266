//! Tutte's embedding with the boundary fixed on the square, its edge weights (mean-value, uniform,
//! stretched away from the cut) and the fallback chain of starts.

use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};
use faer::Mat;

use super::energies::uv_flips;
use super::solver::free_index;
use super::types::Uv;
use crate::mesh::{cross, dist, dot, norm, sub, Mesh};
use crate::param::cut::CutMesh;
use crate::param::ParamError;

/// Edge weights of a Tutte embedding. Any positive weights give a bijection for a convex boundary
/// (Floater 2003); they differ in how much they squeeze what lies far from the boundary.
pub(super) enum Weights {
    /// Floater's mean-value weights.
    MeanValue,
    /// Tutte's own: 1 on every edge.
    Uniform,
    /// Uniform, times 1 + k·c² where c = |Δd| / length for d the edge-path distance from the cut:
    /// edges running away from the cut (along a limb) are stiffer by up to 1 + k. On a tube of m
    /// vertices around, a harmonic layout shrinks by e^(−2π/m) per ring; stiffening the rings' links
    /// by 1 + k slows that to e^(−2π/(m·√(1+k))), which keeps a long limb off the cut above f64's
    /// resolution.
    Stretched { from_cut: Vec<f64>, k: f64 },
}

impl Weights {
    /// One face's share of the weight of edge (i, j) of length `l` (an interior edge gets a share
    /// from each of its two faces); `mean_value` gives the share for mean-value weights, which the
    /// fixed and the orbifold solve take differently (directed, symmetrised).
    pub(super) fn share(
        &self,
        i: usize,
        j: usize,
        l: f64,
        mean_value: impl FnOnce() -> f64,
    ) -> f64 {
        match self {
            Weights::MeanValue => mean_value(),
            // Uniform: 1 in all.
            Weights::Uniform => 0.5,
            Weights::Stretched { from_cut, k } => {
                let c = (from_cut[i] - from_cut[j]).abs() / l.max(1e-300);
                0.5 * (1.0 + k * c.min(1.0).powi(2))
            }
        }
    }

    pub(super) fn name(&self) -> String {
        match self {
            Weights::MeanValue => "mean-value".into(),
            Weights::Uniform => "uniform".into(),
            Weights::Stretched { k, .. } => format!("stretched, k = {k}"),
        }
    }
}

/// Edge-path distance of every cut-mesh vertex from the boundary (the cut).
pub(super) fn distance_from_cut(mesh: &Mesh, cut: &CutMesh) -> Vec<f64> {
    let n = cut.n_vertices();
    let mut adj: Vec<Vec<u32>> = vec![Vec::new(); n];
    for f in &cut.faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            adj[a as usize].push(b);
            adj[b as usize].push(a);
        }
    }
    let pos = |v: u32| mesh.vertices[cut.to_input[v as usize] as usize];
    let mut d = vec![f64::INFINITY; n];
    crate::mesh::graph::dijkstra(
        cut.boundary.iter().copied(),
        &mut d,
        |v| adj[v as usize].iter().copied(),
        |v, w| dist(pos(v), pos(w)),
        None,
        |_, _| {},
    );
    d
}

/// Tutte embedding with the boundary fixed.
pub(super) fn tutte(
    mesh: &Mesh,
    cut: &CutMesh,
    fixed: &[Option<Uv>],
    weights: &Weights,
) -> Result<Vec<Uv>, ParamError> {
    let n = cut.n_vertices();
    let (index, ni) = free_index(fixed);
    let mut trip = Vec::with_capacity(7 * ni);
    let mut rhs = Mat::<f64>::zeros(ni, 2);
    for (f, face) in cut.faces.iter().enumerate() {
        let p = mesh.faces[f].map(|v| mesh.vertices[v as usize]);
        for k in 0..3 {
            let i = face[k] as usize;
            if index[i] == usize::MAX {
                continue;
            }
            let (j1, j2) = ((k + 1) % 3, (k + 2) % 3);
            let (e1, e2) = (sub(p[j1], p[k]), sub(p[j2], p[k]));
            let (l1, l2) = (norm(e1), norm(e2));
            let angle = norm(cross(e1, e2)).atan2(dot(e1, e2));
            let t = (0.5 * angle).tan();
            for (j, l) in [(face[j1] as usize, l1), (face[j2] as usize, l2)] {
                let w = weights.share(i, j, l, || t / l);
                trip.push(Triplet::new(index[i], index[i], w));
                match fixed[j] {
                    Some(uv) => {
                        rhs[(index[i], 0)] += w * uv[0];
                        rhs[(index[i], 1)] += w * uv[1];
                    }
                    None => trip.push(Triplet::new(index[i], index[j], -w)),
                }
            }
        }
    }
    let mut uv: Vec<Uv> = fixed.iter().map(|x| x.unwrap_or([0.0, 0.0])).collect();
    if ni == 0 {
        return Ok(uv);
    }
    let m = SparseColMat::try_new_from_triplets(ni, ni, &trip).map_err(|e| ParamError::Solve {
        what: "Tutte system",
        detail: format!("{e:?}"),
    })?;
    let lu = m.sp_lu().map_err(|e| ParamError::Solve {
        what: "Tutte system",
        detail: format!("{e:?}"),
    })?;
    let x = lu.solve(&rhs);
    for v in 0..n {
        if index[v] != usize::MAX {
            uv[v] = [x[(index[v], 0)], x[(index[v], 1)]];
        }
    }
    Ok(uv)
}

/// A Tutte-type start through the weight fallbacks: mean-value weights; when those are degenerate
/// in floating point, uniform ones (mean-value weights can squeeze long protrusions below f64's
/// resolution; Tutte's own squeeze them less on the FAUST shape where that happens); then uniform
/// ones stretched away from the cut ([`Weights::Stretched`], k = 10², 10⁴). Returns the first layout
/// without degenerate triangles, else the last one tried. `solve` lays out with the given weights:
/// the fixed square's or the orbifold's Tutte.
pub(super) fn start_with_fallbacks(
    mesh: &Mesh,
    cut: &CutMesh,
    what: &'static str,
    mut solve: impl FnMut(&Weights) -> Result<Vec<Uv>, ParamError>,
) -> Result<Vec<Uv>, ParamError> {
    let mut from_cut: Option<Vec<f64>> = None;
    let mut last = None;
    for step in 0..4 {
        let weights = match step {
            0 => Weights::MeanValue,
            1 => Weights::Uniform,
            _ => Weights::Stretched {
                from_cut: from_cut
                    .get_or_insert_with(|| distance_from_cut(mesh, cut))
                    .clone(),
                k: if step == 2 { 1e2 } else { 1e4 },
            },
        };
        let uv = solve(&weights)?;
        let flips = uv_flips(cut, &uv);
        if flips == 0 {
            return Ok(uv);
        }
        tracing::debug!(
            "{what} ({}): {flips} degenerate triangles in floating point",
            weights.name()
        );
        last = Some(uv);
    }
    last.ok_or(ParamError::Solve {
        what,
        detail: "no start".to_string(),
    })
}
