//! Per-triangle distortion: 2D rest frames, Jacobians, the symmetric Dirichlet energy, signed areas.

use rayon::prelude::*;

use super::types::Uv;
use crate::mesh::{cross, dot, norm, scale3, sub, Mesh};
use crate::param::cut::CutMesh;

/// A triangle's 2D rest frame: the inverse of its edge matrix, and its area.
pub(super) type Frame = ([[f64; 2]; 2], f64);

/// The 2D rest frame of every triangle (3D scaled to total area 4) as the inverse edge matrix and area.
pub(super) fn rest_frames(mesh: &Mesh) -> Vec<Frame> {
    rest_frames_scaled(mesh, (4.0 / mesh.area()).sqrt())
}

/// The rest frames with the 3D surface scaled by `s`.
pub(super) fn rest_frames_scaled(mesh: &Mesh, s: f64) -> Vec<Frame> {
    mesh.faces
        .iter()
        .map(|f| {
            let p = f.map(|v| scale3(mesh.vertices[v as usize], s));
            let e1 = sub(p[1], p[0]);
            let e2 = sub(p[2], p[0]);
            let l1 = norm(e1);
            let x2 = dot(e2, e1) / l1;
            let y2 = norm(cross(e1, e2)) / l1;
            // D = [[l1, x2], [0, y2]] (columns are the edges); D⁻¹:
            let det = l1 * y2;
            let inv = [[1.0 / l1, -x2 / det], [0.0, 1.0 / y2]];
            (inv, 0.5 * det)
        })
        .collect()
}

/// Per face of `a`: the symmetric Dirichlet energy (A scaled to the image's area) and the MIPS
/// energy of the piecewise-linear map that sends each triangle of `a` to the triangle of the same
/// vertices at `image` (one position per vertex of `a`) — a map between two surfaces, measured in
/// each triangle's own plane (orientation is not seen; a degenerate triangle gives infinity).
pub fn pl_map_energies(a: &Mesh, image: &[[f64; 3]]) -> Vec<(f64, f64)> {
    let image_area: f64 = a
        .faces
        .iter()
        .map(|f| {
            let p = f.map(|v| image[v as usize]);
            0.5 * norm(cross(sub(p[1], p[0]), sub(p[2], p[0])))
        })
        .sum();
    let frames = rest_frames_scaled(a, (image_area / a.area()).sqrt());
    a.faces
        .par_iter()
        .zip(frames.par_iter())
        .map(|(f, (inv, _))| {
            let p = f.map(|v| image[v as usize]);
            let (e1, e2) = (sub(p[1], p[0]), sub(p[2], p[0]));
            let l1 = norm(e1);
            if l1 <= 0.0 {
                return (f64::INFINITY, f64::INFINITY);
            }
            let flat = [
                [0.0, 0.0],
                [l1, 0.0],
                [dot(e2, e1) / l1, norm(cross(e1, e2)) / l1],
            ];
            let j = jacobian(flat, inv);
            (sym_dirichlet(&j), conformal(&j))
        })
        .collect()
}

/// Jacobian of the UV map on a triangle: [u1 − u0, u2 − u0] · D⁻¹ (rows u, v).
#[inline]
pub(super) fn jacobian(u: [Uv; 3], inv: &[[f64; 2]; 2]) -> [[f64; 2]; 2] {
    let e = [
        [u[1][0] - u[0][0], u[2][0] - u[0][0]],
        [u[1][1] - u[0][1], u[2][1] - u[0][1]],
    ];
    let mut j = [[0.0; 2]; 2];
    for r in 0..2 {
        for c in 0..2 {
            j[r][c] = e[r][0] * inv[0][c] + e[r][1] * inv[1][c];
        }
    }
    j
}

/// Symmetric Dirichlet ‖J‖² + ‖J⁻¹‖² (infinite for a flipped or degenerate triangle).
#[inline]
pub(super) fn sym_dirichlet(j: &[[f64; 2]; 2]) -> f64 {
    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
    if det <= 0.0 {
        return f64::INFINITY;
    }
    let f2 = j[0][0] * j[0][0] + j[0][1] * j[0][1] + j[1][0] * j[1][0] + j[1][1] * j[1][1];
    f2 + f2 / (det * det)
}

/// The MIPS conformal distortion ‖J‖² / (2 det J) = (σ₁/σ₂ + σ₂/σ₁) / 2: 1 for a similarity,
/// independent of scale (infinite for a flipped or degenerate triangle). libigl's SLIM calls this
/// energy CONFORMAL.
#[inline]
pub(super) fn conformal(j: &[[f64; 2]; 2]) -> f64 {
    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
    if det <= 0.0 {
        return f64::INFINITY;
    }
    let f2 = j[0][0] * j[0][0] + j[0][1] * j[0][1] + j[1][0] * j[1][0] + j[1][1] * j[1][1];
    0.5 * f2 / det
}

/// A distortion energy a SLIM iteration can lower: its value on a Jacobian and its SLIM proxy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Distortion {
    /// ‖J‖² + ‖J⁻¹‖² (4 at an isometry).
    SymmetricDirichlet,
    /// (σ₁/σ₂ + σ₂/σ₁) / 2 (1 at a similarity).
    Conformal,
}

impl Distortion {
    #[inline]
    pub(super) fn of(self, j: &[[f64; 2]; 2]) -> f64 {
        match self {
            Distortion::SymmetricDirichlet => sym_dirichlet(j),
            Distortion::Conformal => conformal(j),
        }
    }

    /// Its least value (where the relative-decrease stopping rule measures from).
    pub(super) fn least(self) -> f64 {
        match self {
            Distortion::SymmetricDirichlet => 4.0,
            Distortion::Conformal => 1.0,
        }
    }

    /// SLIM's proxy at singular values s1 ≥ s2 > 0: per singular direction the weight w and the
    /// target t of the reweighted term w²(σ − t)², chosen so that the proxy's gradient is the
    /// energy's (w² = f′(σ) / (2(σ − t))). Symmetric Dirichlet: t = 1 (the closest rotation);
    /// conformal: t = (s1 + s2)/2 (the closest similarity), which gives w² = (s1 + s2)/(2 s1² s2)
    /// and (s1 + s2)/(2 s1 s2²) in closed form, finite at s1 = s2.
    #[inline]
    pub(super) fn slim_proxy(self, s1: f64, s2: f64) -> ([f64; 2], [f64; 2]) {
        match self {
            Distortion::SymmetricDirichlet => {
                let w = |s: f64| {
                    if (s - 1.0).abs() < 1e-8 {
                        2.0
                    } else {
                        ((s - s.powi(-3)) / (s - 1.0)).sqrt()
                    }
                };
                ([w(s1), w(s2)], [1.0, 1.0])
            }
            Distortion::Conformal => {
                let t = 0.5 * (s1 + s2);
                (
                    [
                        ((s1 + s2) / (2.0 * s1 * s1 * s2)).sqrt(),
                        ((s1 + s2) / (2.0 * s1 * s2 * s2)).sqrt(),
                    ],
                    [t, t],
                )
            }
        }
    }
}

/// 2×2 SVD J = Rot(φ) · diag(s1, s2) · Rot(θ) in closed form; returns (φ, s1, s2, θ).
pub(super) fn svd2(j: &[[f64; 2]; 2]) -> (f64, f64, f64, f64) {
    let (a, b, c, d) = (j[0][0], j[0][1], j[1][0], j[1][1]);
    let e = 0.5 * (a + d);
    let f = 0.5 * (a - d);
    let g = 0.5 * (c + b);
    let h = 0.5 * (c - b);
    let q = (e * e + h * h).sqrt();
    let r = (f * f + g * g).sqrt();
    let a1 = g.atan2(f);
    let a2 = h.atan2(e);
    (0.5 * (a2 + a1), q + r, q - r, 0.5 * (a2 - a1))
}

pub fn signed_area(u: [Uv; 3]) -> f64 {
    0.5 * ((u[1][0] - u[0][0]) * (u[2][1] - u[0][1]) - (u[2][0] - u[0][0]) * (u[1][1] - u[0][1]))
}

/// Symmetric Dirichlet energy of every triangle of a layout (3D scaled to the square's area).
pub fn triangle_energies(mesh: &Mesh, cut: &CutMesh, uv: &[Uv]) -> Vec<f64> {
    let frames = rest_frames(mesh);
    cut.faces
        .iter()
        .zip(&frames)
        .map(|(f, (inv, _))| sym_dirichlet(&jacobian(f.map(|v| uv[v as usize]), inv)))
        .collect()
}

/// Area-weighted mean and max symmetric Dirichlet energy.
pub(super) fn energy(cut: &CutMesh, frames: &[Frame], uv: &[Uv]) -> (f64, f64) {
    energy_of(Distortion::SymmetricDirichlet, cut, frames, uv)
}

/// Area-weighted mean and max of a distortion energy.
pub(super) fn energy_of(
    kind: Distortion,
    cut: &CutMesh,
    frames: &[Frame],
    uv: &[Uv],
) -> (f64, f64) {
    let (sum, area, max) = cut
        .faces
        .par_iter()
        .zip(frames)
        .map(|(f, (inv, a))| {
            let u = f.map(|v| uv[v as usize]);
            // A triangle whose area rounds to zero or below counts as flipped even where its
            // Jacobian's determinant (a different rounding) stays positive: the line search then
            // never accepts what the final flip check would refuse (conformal layouts shrink limbs
            // to the edge of f64's resolution).
            let e = if signed_area(u) > 0.0 {
                kind.of(&jacobian(u, inv))
            } else {
                f64::INFINITY
            };
            (a * e, *a, e)
        })
        .reduce(
            || (0.0, 0.0, 0.0),
            |x, y| (x.0 + y.0, x.1 + y.1, x.2.max(y.2)),
        );
    (sum / area, max)
}

pub(super) fn uv_flips(cut: &CutMesh, uv: &[Uv]) -> usize {
    cut.faces
        .iter()
        .filter(|f| signed_area(f.map(|v| uv[v as usize])) <= 0.0)
        .count()
}
