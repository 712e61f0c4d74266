//! SLIM (Rabinovich et al. 2017) on the symmetric Dirichlet energy with progressive reference
//! frames (Liu et al. 2018) and a flip-free line search.

use rayon::prelude::*;

use super::energies::{energy_of, jacobian, svd2, Distortion, Frame};
use super::solver::{solve_quadratic, Dofs, SlimSystem};
use super::types::Uv;
use crate::param::cut::CutMesh;
use crate::param::ParamError;

/// Reference frames for one step (progressive parametrization, Liu et al. 2018): a Tutte start can
/// hold triangles shrunk by 1e-20 or more (long protrusions), whose exact SLIM weights (~σ⁻²) make
/// the system numerically indefinite and whose flip-free step is ~0. Each triangle's target is
/// rescaled along its singular directions so that the current map distorts it by at most `K` —
/// the rest shape itself wherever the distortion is already within `K` (then this is plain SLIM).
/// Returns the frames and whether any triangle needed rescaling.
pub(super) fn reference_frames(
    cut: &CutMesh,
    rest: &[Frame],
    uv: &[Uv],
    scales: &mut [f64],
) -> (Vec<Frame>, bool) {
    // Measured (bench param, 400 iterations at most): K = 16 needs 301 iterations on SMAL's dog2 and
    // 266 on TOSCA's 8_man_01, K = 64 187 and 239 at the same energy; K = 1000 breaks the Cholesky.
    const K: f64 = 64.0;
    let out: Vec<(Frame, bool)> = cut
        .faces
        .par_iter()
        .zip(rest)
        .zip(scales.par_iter_mut())
        .map(|((f, &(inv, area)), prev)| {
            let j = jacobian(f.map(|v| uv[v as usize]), &inv);
            // Isotropic rescaling by the area change beyond K: the compression of a Tutte start is
            // nearly conformal, so this bounds the distortion while the reference keeps the rest
            // triangle's shape (an anisotropic reference would make the system ill-conditioned).
            let scale = (j[0][0] * j[1][1] - j[0][1] * j[1][0]).max(0.0).sqrt();
            let mut m = scale / scale.clamp(1.0 / K, K);
            if !m.is_finite() || m == 0.0 {
                m = 1.0;
            }
            // A ratchet: references only move toward the rest shape, so a triangle that shrinks
            // further is pushed harder instead of being followed down.
            if prev.is_finite() {
                m = if *prev < 1.0 {
                    m.max(*prev).min(1.0)
                } else {
                    m.min(*prev).max(1.0)
                };
            }
            *prev = m;
            if m == 1.0 {
                return ((inv, area), false);
            }
            let ri = [
                [inv[0][0] / m, inv[0][1] / m],
                [inv[1][0] / m, inv[1][1] / m],
            ];
            ((ri, area * m * m), true)
        })
        .collect();
    let any = out.iter().any(|x| x.1);
    (out.into_iter().map(|x| x.0).collect(), any)
}

/// One SLIM step on the energy measured against `frames`: the proxy (reweighted) global solve, then
/// a flip-free backtracking line search. Returns the new energy, or `None` when no step lowers it.
pub(super) fn slim_step(
    kind: Distortion,
    cut: &CutMesh,
    frames: &[Frame],
    dofs: &Dofs,
    uv: &mut [Uv],
    e0: f64,
    system: &mut Option<SlimSystem>,
) -> Result<Option<f64>, ParamError> {
    let per_face: Vec<([[f64; 6]; 6], [f64; 6])> = cut
        .faces
        .par_iter()
        .zip(frames)
        .map(|(f, (inv, area))| {
            let j = jacobian(f.map(|v| uv[v as usize]), inv);
            let (phi, s1, s2, theta) = svd2(&j);
            let ([w1, w2], [t1, t2]) = kind.slim_proxy(s1, s2);
            let (cp, sp) = (phi.cos(), phi.sin());
            // W = U diag(w) Uᵀ, U = Rot(φ); the target T = U diag(t) Vᵀ, Vᵀ = Rot(θ).
            let wm = [
                [w1 * cp * cp + w2 * sp * sp, (w1 - w2) * cp * sp],
                [(w1 - w2) * cp * sp, w1 * sp * sp + w2 * cp * cp],
            ];
            let (ct, st) = (theta.cos(), theta.sin());
            let ut = [[cp * t1, -sp * t2], [sp * t1, cp * t2]];
            let vt = [[ct, -st], [st, ct]];
            let mut target = [[0.0; 2]; 2];
            for r in 0..2 {
                for c in 0..2 {
                    target[r][c] = ut[r][0] * vt[0][c] + ut[r][1] * vt[1][c];
                }
            }
            let mut wr = [[0.0; 2]; 2];
            for r in 0..2 {
                for c in 0..2 {
                    wr[r][c] = wm[r][0] * target[0][c] + wm[r][1] * target[1][c];
                }
            }
            // Basis gradients: J = Σ_k u_k g_kᵀ, g1 = row 0 of D⁻¹, g2 = row 1, g0 = −g1 − g2.
            let g = [
                [-inv[0][0] - inv[1][0], -inv[0][1] - inv[1][1]],
                inv[0],
                inv[1],
            ];
            // Residual rows (r, c): Σ_{k,m} W[r][m] g_k[c] x_{k,m} − (WR)[r][c]; unknown (k, m) → 2k + m.
            let mut h = [[0.0; 6]; 6];
            let mut b = [0.0; 6];
            for r in 0..2 {
                for c in 0..2 {
                    let mut row = [0.0; 6];
                    for k in 0..3 {
                        for m in 0..2 {
                            row[2 * k + m] = wm[r][m] * g[k][c];
                        }
                    }
                    for x in 0..6 {
                        b[x] += area * row[x] * wr[r][c];
                        for y in 0..6 {
                            h[x][y] += area * row[x] * row[y];
                        }
                    }
                }
            }
            (h, b)
        })
        .collect();
    let x = solve_quadratic(cut, dofs, &per_face, system)?;
    let target = dofs.expand(&x);
    let dir: Vec<Uv> = target
        .iter()
        .zip(uv.iter())
        .map(|(t, u)| [t[0] - u[0], t[1] - u[1]])
        .collect();
    // Largest step keeping every triangle's signed area positive (smallest positive root of a quadratic).
    let max_step = cut
        .faces
        .par_iter()
        .map(|f| {
            let u = f.map(|v| uv[v as usize]);
            let d = f.map(|v| dir[v as usize]);
            let (a0, a1) = (
                [u[1][0] - u[0][0], u[1][1] - u[0][1]],
                [u[2][0] - u[0][0], u[2][1] - u[0][1]],
            );
            let (b0, b1) = (
                [d[1][0] - d[0][0], d[1][1] - d[0][1]],
                [d[2][0] - d[0][0], d[2][1] - d[0][1]],
            );
            let cr = |p: [f64; 2], q: [f64; 2]| p[0] * q[1] - p[1] * q[0];
            let (qa, qb, qc) = (cr(b0, b1), cr(a0, b1) + cr(b0, a1), cr(a0, a1));
            smallest_positive_root(qa, qb, qc)
        })
        .reduce(|| f64::INFINITY, f64::min);
    let mut step = (0.8 * max_step).min(1.0);
    let start: Vec<Uv> = uv.to_vec();
    while step > 1e-10 {
        for v in 0..uv.len() {
            uv[v] = [
                start[v][0] + step * dir[v][0],
                start[v][1] + step * dir[v][1],
            ];
        }
        let (e, _) = energy_of(kind, cut, frames, uv);
        if e < e0 {
            return Ok(Some(e));
        }
        step *= 0.5;
    }
    uv.copy_from_slice(&start);
    Ok(None)
}

/// SLIM iterations from `uv` (at most `max`), each on progressive reference frames: stop when no
/// step lowers the energy, or when an iteration lowers its excess over the least value by less than
/// `tolerance` — for the symmetric Dirichlet energy only once the references are the rest shape
/// again (until then the energy lowered is a proxy's); the conformal energy does not see their
/// isotropic rescaling, so for it they only condition the proxy. `progress` sees each iteration
/// and the energy. Returns the iterations run.
#[allow(clippy::too_many_arguments)]
pub(super) fn slim_iterations(
    kind: Distortion,
    cut: &CutMesh,
    frames: &[Frame],
    dofs: &Dofs,
    uv: &mut [Uv],
    max: usize,
    tolerance: f64,
    system: &mut Option<SlimSystem>,
    mut progress: impl FnMut(usize, f64),
) -> Result<usize, ParamError> {
    let mut scales = vec![f64::NAN; cut.faces.len()];
    let (mut e, _) = energy_of(kind, cut, frames, uv);
    let mut done = 0;
    for it in 0..max {
        let (refs, progressive) = reference_frames(cut, frames, uv, &mut scales);
        let (e_ref, _) = energy_of(kind, cut, &refs, uv);
        if slim_step(kind, cut, &refs, dofs, uv, e_ref, system)?.is_none() {
            break;
        }
        done = it + 1;
        let (e1, _) = energy_of(kind, cut, frames, uv);
        let exact = !progressive || kind == Distortion::Conformal;
        let level = exact && (e - e1) < tolerance * (e - kind.least()).max(1e-12);
        e = e1;
        progress(done, e);
        if level {
            break;
        }
    }
    Ok(done)
}

pub(super) fn smallest_positive_root(a: f64, b: f64, c: f64) -> f64 {
    let eps = 1e-14;
    if a.abs() < eps * (b.abs() + c.abs()).max(1e-300) {
        if b.abs() < 1e-300 {
            return f64::INFINITY;
        }
        let t = -c / b;
        return if t > 0.0 { t } else { f64::INFINITY };
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return f64::INFINITY;
    }
    let sq = disc.sqrt();
    // Numerically stable roots.
    let q = -0.5 * (b + b.signum() * sq);
    let mut best = f64::INFINITY;
    for t in [q / a, if q != 0.0 { c / q } else { f64::INFINITY }] {
        if t > 0.0 && t < best {
            best = t;
        }
    }
    best
}
