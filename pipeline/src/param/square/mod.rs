//! The cut disk onto the square's orbifold. Two ways:
//! - fixed square: boundary by arc length (so that paired boundary points correspond under the ±90°
//!   rotations about the cones), interior by Tutte's embedding with mean-value weights (Floater 2003:
//!   a bijection for a convex boundary), then SLIM (Rabinovich et al. 2017) on the symmetric
//!   Dirichlet energy with the boundary fixed and a flip-free line search;
//! - orbifold (default): only the cones fixed at the corners, each seam pair's second copy bound to
//!   the quarter turn of its first (Aigerman & Lipman 2015, orbifold Tutte embeddings), the same
//!   SLIM with the boundary free under that binding. The layout is then another fundamental domain of
//!   the square's symmetry group; `tiles` turns it into a cover of the square. Flip-free steps from a
//!   bijective start keep it bijective on the sphere: the angle sum around every vertex, seam
//!   vertices' two halves together, is continuous and a multiple of 2π.
//!
//! Hand-written: no Rust crate does Tutte/SLIM; the sparse solves are faer's.

mod boundary;
pub mod disk;
mod energies;
mod orbifold;
mod slim;
mod solver;
mod tutte;
mod types;

use boundary::boundary_layout;
use energies::{energy, rest_frames, Distortion};
use orbifold::orbifold_tutte;
use slim::slim_iterations;
use solver::Dofs;
use tutte::{start_with_fallbacks, tutte};

use super::cut::CutMesh;
use super::ParamError;
use crate::mesh::Mesh;

pub use energies::{pl_map_energies, signed_area, triangle_energies};
pub use types::{
    rotate_ccw, rotate_cw, Layout, LayoutReport, LayoutSettings, SeamPair, Uv, CORNERS,
};

/// Lay the cut mesh out on the square. Returns the UVs (per cut-mesh vertex), the seam pairs and the
/// checked report. Fails if the result is not a bijection.
pub fn layout(
    mesh: &Mesh,
    cut: &CutMesh,
    s: &LayoutSettings,
) -> Result<(Vec<Uv>, Vec<SeamPair>, LayoutReport), ParamError> {
    let n = cut.n_vertices();
    let (bnd, pairs) = boundary_layout(mesh, cut);
    let mut fixed = vec![None; n];
    for &(v, uv) in &bnd {
        fixed[v as usize] = Some(uv);
    }
    let mut system = None;
    let (dofs, mut uv) = if s.layout.is_orbifold() {
        let dofs = Dofs::orbifold(cut, &pairs);
        let uv = start_with_fallbacks(mesh, cut, "orbifold Tutte layout", |w| {
            orbifold_tutte(mesh, cut, &dofs, w, &mut system)
        })?;
        (dofs, uv)
    } else {
        let uv = start_with_fallbacks(mesh, cut, "Tutte layout", |w| tutte(mesh, cut, &fixed, w))?;
        (Dofs::fixed(&fixed), uv)
    };
    let frames = rest_frames(mesh);
    let (e, _) = energy(cut, &frames, &uv);
    let mut report = LayoutReport {
        sd_tutte_mean: e,
        ..Default::default()
    };
    if matches!(s.layout, Layout::Slim | Layout::Orbifold) && e.is_finite() {
        report.slim_iterations = slim_iterations(
            Distortion::SymmetricDirichlet,
            cut,
            &frames,
            &dofs,
            &mut uv,
            s.slim_iterations,
            s.slim_tolerance,
            &mut system,
            |_, _| {},
        )?;
    }
    let (mean, max) = energy(cut, &frames, &uv);
    report.sd_mean = mean;
    report.sd_max = max;
    let areas: Vec<f64> = cut
        .faces
        .iter()
        .map(|f| signed_area(f.map(|v| uv[v as usize])))
        .collect();
    report.flipped = areas.iter().filter(|&&a| a <= 0.0).count();
    report.min_area_ratio =
        areas.iter().copied().fold(f64::INFINITY, f64::min) / (4.0 / areas.len() as f64);
    report.seam_error = pairs
        .iter()
        .map(|p| {
            let c = CORNERS[p.cone as usize];
            let r = rotate_cw(uv[p.first as usize], c);
            let q = uv[p.second as usize];
            (r[0] - q[0]).hypot(r[1] - q[1])
        })
        .fold(0.0, f64::max);
    if report.flipped > 0 {
        return Err(ParamError::NotBijective {
            flipped: report.flipped,
        });
    }
    Ok((uv, pairs, report))
}

#[cfg(test)]
mod tests {
    use super::energies::svd2;
    use super::slim::smallest_positive_root;
    use super::*;

    #[test]
    fn svd2_reconstructs() {
        for j in [
            [[1.0, 0.3], [-0.2, 2.0]],
            [[0.5, -1.0], [1.5, 0.1]],
            [[2.0, 0.0], [0.0, 0.5]],
        ] {
            let (phi, s1, s2, theta) = svd2(&j);
            let rot = |a: f64| [[a.cos(), -a.sin()], [a.sin(), a.cos()]];
            let (u, vt) = (rot(phi), rot(theta));
            for r in 0..2 {
                for c in 0..2 {
                    let x = u[r][0] * s1 * vt[0][c] + u[r][1] * s2 * vt[1][c];
                    assert!((x - j[r][c]).abs() < 1e-12, "{j:?}");
                }
            }
            assert!(s1 >= s2.abs());
        }
    }

    #[test]
    fn quarter_turns_invert() {
        let p = rotate_cw([0.3, 1.0], CORNERS[1]);
        assert!((p[0] + 1.0).abs() < 1e-15 && (p[1] + 0.3).abs() < 1e-15);
        let q = rotate_ccw(p, CORNERS[1]);
        assert!((q[0] - 0.3).abs() < 1e-15 && (q[1] - 1.0).abs() < 1e-15);
    }

    #[test]
    fn positive_root() {
        assert!((smallest_positive_root(1.0, -3.0, 2.0) - 1.0).abs() < 1e-12);
        assert!((smallest_positive_root(0.0, -2.0, 1.0) - 0.5).abs() < 1e-12);
        assert!(smallest_positive_root(1.0, 1.0, 1.0).is_infinite());
    }
}
