//! Orbifold Tutte (Aigerman & Lipman 2015): only the cones fixed, each seam pair bound by its
//! quarter turn, symmetrised mean-value weights.

use super::solver::{solve_quadratic, Dofs, SlimSystem};
use super::tutte::Weights;
use super::types::Uv;
use crate::mesh::{cross, dist, dot, norm, sub, Mesh};
use crate::param::cut::CutMesh;
use crate::param::ParamError;

/// Tutte's embedding on the orbifold: Σ w_ij |u_i − u_j|² minimised with the cones fixed and the
/// seam pairs bound by their quarter turns (`dofs`), weights symmetrised per face (mean-value:
/// (tan(α_i/2) + tan(α_j/2)) / 2l; a symmetric system, solved by the layout's Cholesky).
pub(super) fn orbifold_tutte(
    mesh: &Mesh,
    cut: &CutMesh,
    dofs: &Dofs,
    weights: &Weights,
    system: &mut Option<SlimSystem>,
) -> Result<Vec<Uv>, ParamError> {
    let per_face: Vec<([[f64; 6]; 6], [f64; 6])> = cut
        .faces
        .iter()
        .enumerate()
        .map(|(f, face)| {
            let p = mesh.faces[f].map(|v| mesh.vertices[v as usize]);
            let half_tan = |k: usize| {
                let (e1, e2) = (sub(p[(k + 1) % 3], p[k]), sub(p[(k + 2) % 3], p[k]));
                (0.5 * norm(cross(e1, e2)).atan2(dot(e1, e2))).tan()
            };
            let mut h = [[0.0; 6]; 6];
            for k in 0..3 {
                let k2 = (k + 1) % 3;
                let l = dist(p[k], p[k2]).max(1e-300);
                let w = weights.share(face[k] as usize, face[k2] as usize, l, || {
                    (half_tan(k) + half_tan(k2)) / (2.0 * l)
                });
                for m in 0..2 {
                    let (x, y) = (2 * k + m, 2 * k2 + m);
                    h[x][x] += w;
                    h[y][y] += w;
                    h[x][y] -= w;
                    h[y][x] -= w;
                }
            }
            (h, [0.0; 6])
        })
        .collect();
    let z = solve_quadratic(cut, dofs, &per_face, system)?;
    Ok(dofs.expand(&z))
}
