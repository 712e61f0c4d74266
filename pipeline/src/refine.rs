//! The geometric refinement after the semantic map: ZoomOut (Melzi et al. 2019) started from the
//! distilled map's vertex tables, both ways, in the Laplace–Beltrami bases of A and B
//! ([`crate::mesh::spectral`]). Its vertex-to-vertex correspondences are locally accurate where the
//! semantic map is only roughly right, but they are neither continuous nor bijective; they become the
//! matches of a second, short distillation of h (started from the first), which is.
//!
//! One ZoomOut step at size k: the functional map C = Φ_Aᵀ M_A Φ_B[T] (k × k, functions on B to
//! functions on A, in M_A's inner product), then T(i) = the vertex j of B whose row of Φ_B Cᵀ is
//! nearest to row i of Φ_A; k grows from `k_start` to `k_end` by `step`.

use rayon::prelude::*;
use semmap_models::distil::DistilSettings;

use crate::matching::Correspondence;
use crate::mesh::geodesic::GeodesicError;
use crate::mesh::spectral::{laplace_basis, SpectralBasis};
use crate::mesh::{FacePoint, Mesh, Topology};

/// How the refinement runs.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct RefineSettings {
    /// Spectral sizes: ZoomOut from `k_start` eigenfunctions to `k_end` by `step`.
    pub k_start: usize,
    pub k_end: usize,
    pub step: usize,
    /// Vertices of each shape taken part (evenly spread by index) when a shape has more: the nearest
    /// search costs (queries × targets × k).
    pub max_points: usize,
    /// The second distillation, started from the first map.
    pub distil: DistilSettings,
}

impl Default for RefineSettings {
    fn default() -> Self {
        RefineSettings {
            k_start: 20,
            k_end: 100,
            step: 5,
            max_points: 6000,
            distil: DistilSettings {
                iterations: 600,
                lr: 3e-4,
                filter_at: vec![0.5],
                ..Default::default()
            },
        }
    }
}

/// The refinement's matches and what it did.
#[derive(Clone, Debug)]
pub struct Refinement {
    /// Vertex of A → vertex of B from the A → B ZoomOut, and the B → A ones turned round.
    pub matches: Vec<Correspondence>,
    /// Share of the sampled vertices of A (of B) whose image vertex ZoomOut moved.
    pub moved: [f64; 2],
    /// Seconds for the two bases, for the two ZoomOuts.
    pub seconds: [f64; 2],
}

/// The vertices taken part: all, or every ⌈n/max⌉-th.
fn sample(n: usize, max: usize) -> Vec<usize> {
    let stride = n.div_ceil(max.max(1)).max(1);
    (0..n).step_by(stride).collect()
}

/// The vertex of `m` a table entry is nearest to (its largest barycentric's corner).
fn nearest_vertex(m: &Mesh, p: &FacePoint) -> usize {
    m.faces
        .get(p.face as usize)
        .map_or(0, |f| f[p.nearest_corner()] as usize)
}

/// ZoomOut from A to B: `init[q]` is the vertex of B that the query vertex `queries[q]` of A maps to;
/// the result is the refined one, from `targets` (vertices of B) only.
pub fn zoomout(
    a: &SpectralBasis,
    b: &SpectralBasis,
    queries: &[usize],
    targets: &[usize],
    init: &[usize],
    s: &RefineSettings,
) -> Vec<usize> {
    let k_max = s.k_end.min(a.vectors.ncols()).min(b.vectors.ncols());
    let mut t: Vec<usize> = init.to_vec();
    // Each query stands for n_A / |queries| vertices of A: its mass, scaled up.
    let scale = a.mass.len() as f64 / queries.len().max(1) as f64;
    let mut k = s.k_start.min(k_max);
    loop {
        // C = Σ_q m_q Φ_A[q, :k]ᵀ Φ_B[T(q), :k]  (k × k).
        let fa = faer::Mat::from_fn(queries.len(), k, |r, c| {
            a.mass[queries[r]] * scale * a.vectors[(queries[r], c)]
        });
        let fb = faer::Mat::from_fn(queries.len(), k, |r, c| b.vectors[(t[r], c)]);
        let cmat = fa.transpose() * &fb;
        let emb_b = faer::Mat::from_fn(targets.len(), k, |r, c| b.vectors[(targets[r], c)])
            * cmat.transpose();
        let qa = faer::Mat::from_fn(queries.len(), k, |r, c| a.vectors[(queries[r], c)]);
        t = nearest_rows(&qa, &emb_b)
            .into_iter()
            .map(|j| targets[j])
            .collect();
        if k >= k_max {
            break;
        }
        k = (k + s.step.max(1)).min(k_max);
    }
    t
}

/// For each row of `q`, the index of the nearest row of `e` (Euclidean), by blocks of a matrix product:
/// ‖q − e‖² = ‖e‖² − 2 q·e + const.
fn nearest_rows(q: &faer::Mat<f64>, e: &faer::Mat<f64>) -> Vec<usize> {
    const BLOCK: usize = 256;
    let norms: Vec<f64> = (0..e.nrows())
        .map(|j| (0..e.ncols()).map(|c| e[(j, c)] * e[(j, c)]).sum())
        .collect();
    let starts: Vec<usize> = (0..q.nrows()).step_by(BLOCK).collect();
    starts
        .par_iter()
        .flat_map_iter(|&s0| {
            let len = BLOCK.min(q.nrows() - s0);
            let g = q.subrows(s0, len) * e.transpose();
            (0..len)
                .map(|r| {
                    let mut best = (f64::INFINITY, 0usize);
                    for (j, nj) in norms.iter().enumerate() {
                        let d = nj - 2.0 * g[(r, j)];
                        if d < best.0 {
                            best = (d, j);
                        }
                    }
                    best.1
                })
                .collect::<Vec<_>>()
        })
        .collect()
}

/// ZoomOut both ways from the map's vertex tables (`a_to_b` per vertex of A, `b_to_a` per vertex of
/// B, over the meshes as given), returned as matches for [`crate::map::map_pair`].
pub fn refine_matches(
    a: &Mesh,
    b: &Mesh,
    a_to_b: &[FacePoint],
    b_to_a: &[FacePoint],
    s: &RefineSettings,
) -> Result<Refinement, GeodesicError> {
    let t0 = std::time::Instant::now();
    let (ba, bb) = rayon::join(|| laplace_basis(a, s.k_end), || laplace_basis(b, s.k_end));
    let (ba, bb) = (ba?, bb?);
    let t_basis = t0.elapsed().as_secs_f64();
    let t1 = std::time::Instant::now();
    let used = |m: &Mesh| {
        let mut u = vec![false; m.vertices.len()];
        m.faces.iter().flatten().for_each(|&v| u[v as usize] = true);
        u
    };
    let (used_a, used_b) = (used(a), used(b));
    let sa: Vec<usize> = sample(a.vertices.len(), s.max_points)
        .into_iter()
        .filter(|&v| used_a[v])
        .collect();
    let sb: Vec<usize> = sample(b.vertices.len(), s.max_points)
        .into_iter()
        .filter(|&v| used_b[v])
        .collect();
    let init_ab: Vec<usize> = sa.iter().map(|&v| nearest_vertex(b, &a_to_b[v])).collect();
    let init_ba: Vec<usize> = sb.iter().map(|&v| nearest_vertex(a, &b_to_a[v])).collect();
    let ab = zoomout(&ba, &bb, &sa, &sb, &init_ab, s);
    let ba_ = zoomout(&bb, &ba, &sb, &sa, &init_ba, s);
    let moved = |x: &[usize], y: &[usize]| {
        x.iter().zip(y).filter(|(p, q)| p != q).count() as f64 / x.len().max(1) as f64
    };
    let (ta, tb) = (Topology::new(a), Topology::new(b));
    let matches: Vec<Correspondence> = sa
        .iter()
        .zip(&ab)
        .filter_map(|(&va, &vb)| {
            Correspondence::of_vertices((a, &ta, va as u32), (b, &tb, vb as u32))
        })
        .chain(sb.iter().zip(&ba_).filter_map(|(&vb, &va)| {
            Correspondence::of_vertices((a, &ta, va as u32), (b, &tb, vb as u32))
        }))
        .collect();
    Ok(Refinement {
        matches,
        moved: [moved(&init_ab, &ab), moved(&init_ba, &ba_)],
        seconds: [t_basis, t1.elapsed().as_secs_f64()],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes;

    /// A seeded LCG (tests only).
    fn next(state: &mut u64) -> u64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        *state >> 33
    }

    /// ZoomOut repairs a noisy map between a blob and a stretched, renumbered copy of it: starting
    /// from the true map with half the vertices walked three edges off, it lands most vertices back on
    /// their true image and cuts the mean error to a fraction.
    #[test]
    fn zoomout_repairs_a_noisy_map_of_a_stretched_renumbered_copy() {
        let a = shapes::blob(4);
        let n = a.vertices.len();
        // B: A stretched by 1.2 along x, vertex i of A is vertex n-1-i of B.
        let perm = |i: usize| n - 1 - i;
        let mut bv = vec![[0.0; 3]; n];
        for (i, p) in a.vertices.iter().enumerate() {
            bv[perm(i)] = [1.2 * p[0], p[1], p[2]];
        }
        let bf = a
            .faces
            .iter()
            .map(|f| f.map(|v| perm(v as usize) as u32))
            .collect();
        let b = Mesh::new(bv, bf);
        let mut nb: Vec<Vec<usize>> = vec![Vec::new(); n];
        for f in &b.faces {
            for k in 0..3 {
                nb[f[k] as usize].push(f[(k + 1) % 3] as usize);
            }
        }
        let mut rng = 7u64;
        let truth: Vec<usize> = (0..n).map(perm).collect();
        let init: Vec<usize> = truth
            .iter()
            .map(|&t| {
                let mut v = t;
                if next(&mut rng).is_multiple_of(2) {
                    for _ in 0..3 {
                        v = nb[v][next(&mut rng) as usize % nb[v].len()];
                    }
                }
                v
            })
            .collect();
        let s = RefineSettings {
            k_end: 60,
            ..Default::default()
        };
        let (ba, bb) = (
            laplace_basis(&a, s.k_end).expect("basis A"),
            laplace_basis(&b, s.k_end).expect("basis B"),
        );
        let all: Vec<usize> = (0..n).collect();
        let out = zoomout(&ba, &bb, &all, &all, &init, &s);
        let scale = b.area().sqrt();
        let err = |t: &[usize]| {
            t.iter()
                .zip(&truth)
                .map(|(&x, &y)| crate::mesh::dist(b.vertices[x], b.vertices[y]) / scale)
                .sum::<f64>()
                / n as f64
        };
        let exact =
            |t: &[usize]| t.iter().zip(&truth).filter(|(x, y)| x == y).count() as f64 / n as f64;
        let (e0, e1) = (err(&init), err(&out));
        assert!(
            e1 < 0.3 * e0 && exact(&out) > 0.8,
            "mean error {e0:.4} → {e1:.4}, exact {:.2} → {:.2}",
            exact(&init),
            exact(&out)
        );
    }
}
