//! The low end of the Laplace–Beltrami spectrum: the first `k` eigenpairs of `L φ = λ M φ` (cotangent
//! stiffness, lumped mass), the basis functional maps and ZoomOut work in.
//!
//! Solved by block subspace iteration with Rayleigh–Ritz on the shifted pencil: `Y = (L + σM)⁻¹ M X`
//! (one sparse Cholesky, faer, serves every iteration), then the projected problem solved densely
//! (faer's Cholesky and self-adjoint eigensolver). Written here rather than taken from faer's
//! Krylov–Schur (`matrix_free::eigen`): started from one vector, a Krylov method finds one vector of
//! each repeated eigenvalue, and symmetric shapes have them (on the icosphere it returned 6 of the 7
//! l = 3 harmonics); a block of `k + k/2 + 8` vectors holds every copy.

use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, Side};

use crate::geodesic::laplacian::{cotan_laplacian_triplets, lumped_mass};
use crate::geodesic::GeodesicError;
use crate::Mesh;

/// The first `k` Laplace–Beltrami eigenpairs of a mesh, `M`-orthonormal (`Φᵀ M Φ = I`).
#[derive(Clone, Debug)]
pub struct SpectralBasis {
    /// Eigenvalues, ascending (the first ≈ 0), for the mesh scaled to unit area.
    pub values: Vec<f64>,
    /// `#V × k`, column `j` the eigenfunction of `values[j]`.
    pub vectors: Mat<f64>,
    /// Lumped vertex areas (of the mesh scaled to unit area), the inner product's weights.
    pub mass: Vec<f64>,
}

/// The first `k` eigenpairs (fewer when the mesh has fewer vertices). The mesh is scaled to unit area
/// first, so eigenvalues of different meshes compare. Unreferenced vertices get no mass and sit at the
/// top of the spectrum, out of the way.
pub fn laplace_basis(mesh: &Mesh, k: usize) -> Result<SpectralBasis, GeodesicError> {
    if mesh.faces.is_empty() {
        return Err(GeodesicError::Empty);
    }
    let n = mesh.vertices.len();
    let k = k.min(n);
    let area = mesh.area();
    if area <= 0.0 {
        return Err(GeodesicError::Factorization("the mesh has no area".into()));
    }
    // Scaled to unit area: the cotangent stiffness is scale-free, the masses divide by the area.
    let mut mass: Vec<f64> = lumped_mass(mesh).iter().map(|m| m / area).collect();
    let floor = 1e-9 / n as f64;
    let mut trip = cotan_laplacian_triplets(mesh);
    for (i, m) in mass.iter_mut().enumerate() {
        if *m <= floor {
            *m = floor;
            trip.push(Triplet::new(i, i, 1.0));
        }
    }
    // σ below the first non-zero eigenvalue of a unit-area surface (8π for the sphere, a few for long
    // thin shapes); it only has to make L + σM definite.
    let sigma = 0.1;
    let stiff = trip.clone();
    let mut shifted = trip;
    shifted.extend(
        mass.iter()
            .enumerate()
            .map(|(i, &m)| Triplet::new(i, i, sigma * m)),
    );
    let fact = |e: String| GeodesicError::Factorization(e);
    let a =
        SparseColMat::try_new_from_triplets(n, n, &shifted).map_err(|e| fact(format!("{e:?}")))?;
    let llt = a
        .sp_cholesky(Side::Lower)
        .map_err(|e| fact(format!("{e:?}")))?;
    let l =
        SparseColMat::try_new_from_triplets(n, n, &stiff).map_err(|e| fact(format!("{e:?}")))?;
    let m = (k + k / 2 + 8).min(n);
    // A deterministic start with a component along every low eigenvector: smooth and rough
    // functions of the vertex index (golden-ratio hashes), M-orthonormalized by the first step.
    let mut x = Mat::<f64>::from_fn(n, m, |i, j| {
        ((i as f64 + 1.0) * (j as f64 + 1.0) * 0.618_033_988_75).fract() - 0.5
    });
    let mut values = vec![0.0f64; m];
    let mut converged = false;
    for _ in 0..MAX_ITERATIONS {
        // Y = (L + σM)⁻¹ M X, each column scaled by its last Ritz value + σ so that the columns
        // stay of one size (the Gram matrix well conditioned).
        let mx = Mat::from_fn(n, m, |i, j| mass[i] * x[(i, j)]);
        let mut y = llt.solve(&mx);
        for (j, v) in values.iter().enumerate() {
            let s = v.max(0.0) + sigma;
            y.col_mut(j).iter_mut().for_each(|e| *e *= s);
        }
        // M-orthonormalize twice (the second pass mops up the round-off of the first).
        let q = m_orthonormal(&m_orthonormal(&y, &mass)?, &mass)?;
        // Rayleigh–Ritz: eig(Qᵀ L Q), X = Q U.
        let lq = &l * &q;
        let kr = q.transpose() * &lq;
        let e = kr
            .self_adjoint_eigen(Side::Lower)
            .map_err(|e| fact(format!("Rayleigh–Ritz: {e:?}")))?;
        x = &q * e.U();
        let new: Vec<f64> = (0..m).map(|j| e.S()[j]).collect();
        let change = (0..k)
            .map(|j| (new[j] - values[j]).abs() / (new[j].abs() + 1.0))
            .fold(0.0f64, f64::max);
        values = new;
        if change < TOLERANCE {
            converged = true;
            break;
        }
    }
    if !converged {
        tracing::debug!(
            "Laplace basis: not converged to {TOLERANCE:e} in {MAX_ITERATIONS} iterations"
        );
    }
    values.truncate(k);
    let vectors = x.subcols(0, k).to_owned();
    Ok(SpectralBasis {
        values,
        vectors,
        mass,
    })
}

/// Which spectral point signature [`signature`] computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Signature {
    /// Heat kernel signature (Sun et al. 2009): `Σ_i exp(−λ_i t) φ_i(x)²` at times log-spaced from
    /// `4 ln 10 / λ_k` to `4 ln 10 / λ_1`, each divided by its mass-weighted mean over the surface
    /// (the heat trace's share), so that it reads as "more or less than the average point".
    Heat,
    /// Wave kernel signature (Aubry et al. 2011): `Σ_i φ_i(x)² g_e(λ_i) / Σ_i g_e(λ_i)`, `g_e` a
    /// Gaussian in log λ about energies evenly spread over `[log λ_1, log λ_k]`, width 7 steps.
    Wave,
}

/// A point signature per vertex (`#V × scales`) from the basis: intrinsic, so unchanged by how the
/// shape is posed, and comparable between shapes of unit area. The first (constant) eigenpair is
/// left out.
pub fn signature(basis: &SpectralBasis, kind: Signature, scales: usize) -> Mat<f64> {
    let n = basis.vectors.nrows();
    let k = basis.values.len();
    let scales = scales.max(1);
    if k < 3 || n == 0 {
        return Mat::zeros(n, scales);
    }
    let lam: Vec<f64> = basis.values[1..].iter().map(|v| v.max(1e-12)).collect();
    let (lo, hi) = (lam[0], lam[lam.len() - 1]);
    let at = |s: usize| {
        if scales == 1 {
            0.5
        } else {
            s as f64 / (scales - 1) as f64
        }
    };
    // Weights of each eigenfunction at each scale.
    let weights: Vec<Vec<f64>> = (0..scales)
        .map(|s| match kind {
            Signature::Heat => {
                let (t0, t1) = ((4.0 * 10f64.ln() / hi).ln(), (4.0 * 10f64.ln() / lo).ln());
                let t = (t0 + (t1 - t0) * at(s)).exp();
                lam.iter().map(|l| (-l * t).exp()).collect()
            }
            Signature::Wave => {
                let (e0, e1) = (lo.ln(), hi.ln());
                let step = (e1 - e0) / scales as f64;
                let sigma = 7.0 * step;
                let e = e0 + (e1 - e0) * at(s);
                let g: Vec<f64> = lam
                    .iter()
                    .map(|l| (-(e - l.ln()).powi(2) / (2.0 * sigma * sigma)).exp())
                    .collect();
                let total: f64 = g.iter().sum::<f64>().max(f64::MIN_POSITIVE);
                g.into_iter().map(|w| w / total).collect()
            }
        })
        .collect();
    let mut out = Mat::from_fn(n, scales, |i, s| {
        weights[s]
            .iter()
            .enumerate()
            .map(|(j, w)| w * basis.vectors[(i, j + 1)].powi(2))
            .sum::<f64>()
    });
    if kind == Signature::Heat {
        let total: f64 = basis.mass.iter().sum::<f64>().max(f64::MIN_POSITIVE);
        for s in 0..scales {
            let mean = (0..n).map(|i| basis.mass[i] * out[(i, s)]).sum::<f64>() / total;
            if mean > 0.0 {
                out.col_mut(s).iter_mut().for_each(|v| *v /= mean);
            }
        }
    }
    out
}

/// Subspace iterations at most, and the relative change of the `k` Ritz values that stops them.
const MAX_ITERATIONS: usize = 100;
const TOLERANCE: f64 = 1e-9;

/// `Y W` with `(YW)ᵀ M (YW) = I`: W = V D^-½ from the eigendecomposition of the Gram matrix YᵀMY
/// (directions with no weight are dropped to zero rather than blown up).
fn m_orthonormal(y: &Mat<f64>, mass: &[f64]) -> Result<Mat<f64>, GeodesicError> {
    let my = Mat::from_fn(y.nrows(), y.ncols(), |i, j| mass[i] * y[(i, j)]);
    let gram = y.transpose() * &my;
    let e = gram
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| GeodesicError::Factorization(format!("subspace Gram matrix: {e:?}")))?;
    let top = e.S()[y.ncols() - 1].max(f64::MIN_POSITIVE);
    let w = Mat::from_fn(y.ncols(), y.ncols(), |i, j| {
        let d = e.S()[j];
        if d > 1e-14 * top {
            e.U()[(i, j)] / d.sqrt()
        } else {
            0.0
        }
    });
    Ok(y * &w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes;

    /// On the unit sphere scaled to unit area the spectrum is l(l+1)·4π with multiplicity 2l+1:
    /// 0, then three at 8π, five at 24π, …; the basis is M-orthonormal and solves the pencil.
    #[test]
    fn sphere_spectrum_and_orthonormality() {
        let m = shapes::icosphere(4);
        let b = laplace_basis(&m, 16).expect("basis");
        assert_eq!(b.vectors.ncols(), 16);
        assert!(b.values[0].abs() < 1e-6, "λ0 = {}", b.values[0]);
        let pi = std::f64::consts::PI;
        for (j, want) in [
            (1, 8.0 * pi),
            (3, 8.0 * pi),
            (4, 24.0 * pi),
            (8, 24.0 * pi),
            (9, 48.0 * pi),
            (15, 48.0 * pi),
        ] {
            let got = b.values[j];
            assert!(
                (got - want).abs() < 0.02 * want,
                "λ{j} = {got}, expected ≈ {want}"
            );
        }
        for p in 0..16 {
            for q in 0..16 {
                let d: f64 = (0..m.vertices.len())
                    .map(|i| b.mass[i] * b.vectors[(i, p)] * b.vectors[(i, q)])
                    .sum();
                let want = if p == q { 1.0 } else { 0.0 };
                assert!((d - want).abs() < 1e-8, "<φ{p}, φ{q}>_M = {d}");
            }
        }
    }

    /// On the sphere with whole eigenspaces in the basis every point has the same signature (the
    /// sum of φ² over an eigenspace is constant); on a cigar the tips are hotter than the waist
    /// (heat stays where there is less surface around) at every time, and the two ends alike.
    #[test]
    fn signatures_see_the_shape_not_the_point() {
        let m = shapes::icosphere(4);
        let b = laplace_basis(&m, 16).expect("basis");
        for kind in [Signature::Heat, Signature::Wave] {
            let s = signature(&b, kind, 8);
            for c in 0..8 {
                let col: Vec<f64> = (0..m.vertices.len()).map(|i| s[(i, c)]).collect();
                let (lo, hi) = col
                    .iter()
                    .fold((f64::MAX, f64::MIN), |(l, h), &v| (l.min(v), h.max(v)));
                assert!(
                    lo > 0.0 && (hi - lo) < 0.05 * hi,
                    "{kind:?} scale {c}: {lo}..{hi}"
                );
            }
        }
        let mut cigar = shapes::icosphere(4);
        for v in &mut cigar.vertices {
            v[0] *= 4.0;
        }
        let b = laplace_basis(&cigar, 30).expect("basis");
        let s = signature(&b, Signature::Heat, 6);
        let pick = |x: f64| {
            (0..cigar.vertices.len())
                .min_by(|&i, &j| {
                    let d =
                        |k: usize| (cigar.vertices[k][0] - x).abs() + cigar.vertices[k][1].abs();
                    d(i).total_cmp(&d(j))
                })
                .expect("vertices")
        };
        let (tip, other, waist) = (pick(4.0), pick(-4.0), pick(0.0));
        for c in 0..6 {
            assert!(
                s[(tip, c)] > 1.5 * s[(waist, c)],
                "scale {c}: tip {} waist {}",
                s[(tip, c)],
                s[(waist, c)]
            );
            assert!(
                (s[(tip, c)] - s[(other, c)]).abs() < 0.05 * s[(tip, c)],
                "scale {c}"
            );
        }
    }
}
