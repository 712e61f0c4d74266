//! The loss terms' pieces: B's surface at h(u), area-weighted samples of A (the training sampler's
//! seeded stream), J_h by central differences and Ψ's Jacobian for the smoothness term.

use tch::{Device, Kind, Tensor};

use crate::surface::{uv_tensor, uv_vec};
use crate::{batch_jacobian, ModelError};
pub(super) use crate::{fold_term, lcg_next};

use super::map_h::*;
use super::problem::*;

/// `n` seeded indices below `len`.
pub(super) fn pick_indices(n: usize, len: usize, rng: &mut u64) -> Vec<i64> {
    (0..n)
        .map(|_| ((lcg_next(rng) >> 33) as usize % len.max(1)) as i64)
        .collect()
}

/// Mean L1 distance between B at h(keypoints of A) and B's keypoints (eq. 3.7, as L1 like the
/// matches) `[]`.
pub(super) fn keypoint_error(
    h: &MapH,
    p: &MapProblem,
    ku: &Tensor,
    kq: &Tensor,
) -> Result<Tensor, ModelError> {
    Ok(mean_l1(&f_b_of_h(h, p, ku)?, kq))
}

/// The mean over rows of the L1 distance between points `a` and `b` `[N, 3]` `[]`.
pub(super) fn mean_l1(a: &Tensor, b: &Tensor) -> Tensor {
    (a - b)
        .abs()
        .sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
        .mean(Kind::Float)
}

/// A's boundary points on the top side (paired about a) and the bottom side (about c), as tensors.
pub(super) struct Seam {
    top: Vec<[f32; 2]>,
    bottom: Vec<[f32; 2]>,
    centre_a: Tensor,
    centre_c: Tensor,
    dev: Device,
}

impl Seam {
    pub(super) fn new(p: &MapProblem, dev: Device) -> Self {
        Seam {
            top: p.seam_a.iter().filter(|x| x.1 == 1).map(|x| x.0).collect(),
            bottom: p.seam_a.iter().filter(|x| x.1 == 3).map(|x| x.0).collect(),
            centre_a: Tensor::from_slice(&CORNERS[1]).to_device(dev),
            centre_c: Tensor::from_slice(&CORNERS[3]).to_device(dev),
            dev,
        }
    }
}

/// The seam points of one step in a [`OnePass`]: per side, the points and their quarter turns.
pub(super) struct SeamDraw {
    sides: Vec<(Part, Part, Tensor)>,
}

impl Seam {
    /// `n` seeded seam points of each side, and their quarter turns, added to `pass`.
    pub(super) fn draw(&self, n: usize, rng: &mut u64, pass: &mut OnePass) -> SeamDraw {
        let mut sides = Vec::with_capacity(2);
        for (pts, centre) in [(&self.top, &self.centre_a), (&self.bottom, &self.centre_c)] {
            if pts.is_empty() {
                continue;
            }
            let sel: Vec<[f32; 2]> = pick_indices(n, pts.len(), rng)
                .into_iter()
                .map(|i| pts[i as usize])
                .collect();
            let x = uv_tensor(&sel, self.dev);
            let turned = pass.add(rotate_cw(&x, centre));
            let plain = pass.add(x);
            sides.push((turned, plain, centre.shallow_clone()));
        }
        SeamDraw { sides }
    }

    /// Seam equivariance ‖h(R p) − R h(p)‖² for the quarter turns about a and c, over the points
    /// of `draw` `[]`.
    pub(super) fn loss(&self, draw: &SeamDraw, out: &Outputs) -> Tensor {
        let mut loss = Tensor::zeros([], (Kind::Float, self.dev));
        for (turned, plain, centre) in &draw.sides {
            let lhs = out.get(turned);
            let rhs = rotate_cw(out.get(plain), centre);
            loss = loss
                + (lhs - rhs)
                    .square()
                    .sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
                    .mean(Kind::Float);
        }
        loss
    }
}

/// A part of a [`OnePass`]: where its points are.
pub(super) enum Part {
    /// The `i`-th part with Jacobians.
    Jacobian(usize),
    /// The `i`-th part of values only.
    Plain(usize),
}

/// Points at which [`composed_from`] needs h and J_h, in a [`OnePass`].
pub(super) struct JacobianPart(usize);

/// The points of one training step that go through h, in one forward (and backward) pass. A step
/// needs h at up to seven small point sets (the matches, the fold term's samples with J_h there,
/// each seam side and its quarter turn); on CPU cores a step of h is bound by the number of
/// libtorch operations more than by their size, so the sets are concatenated, evaluated once
/// (those with Jacobians first, [`MapH::raw_with_jacobian`]) and split again.
#[derive(Default)]
pub(super) struct OnePass {
    with_jacobian: Vec<Tensor>,
    plain: Vec<Tensor>,
}

/// h's raw values (before folding) at each part of a [`OnePass`], and J_h at the parts that asked.
pub(super) struct Outputs {
    values: Vec<Tensor>,
    jacobians: Vec<Tensor>,
}

impl OnePass {
    pub(super) fn add(&mut self, x: Tensor) -> Part {
        self.plain.push(x);
        Part::Plain(self.plain.len() - 1)
    }

    /// Points `u` `[N, 2]` where [`composed_from`] needs h and J_h.
    pub(super) fn add_jacobian(&mut self, u: &Tensor) -> JacobianPart {
        self.with_jacobian.push(u.shallow_clone());
        JacobianPart(self.with_jacobian.len() - 1)
    }

    pub(super) fn run(self, h: &MapH) -> Outputs {
        let parts: Vec<&Tensor> = self.with_jacobian.iter().chain(&self.plain).collect();
        if parts.is_empty() {
            return Outputs {
                values: Vec::new(),
                jacobians: Vec::new(),
            };
        }
        let sizes: Vec<i64> = parts.iter().map(|t| t.size()[0]).collect();
        let jac_sizes = &sizes[..self.with_jacobian.len()];
        let (y, j) = h.raw_with_jacobian(&Tensor::cat(&parts, 0), jac_sizes.iter().sum());
        Outputs {
            values: y.split_with_sizes(&sizes, 0),
            jacobians: if jac_sizes.is_empty() {
                Vec::new()
            } else {
                j.split_with_sizes(jac_sizes, 0)
            },
        }
    }
}

impl Outputs {
    pub(super) fn get(&self, p: &Part) -> &Tensor {
        match p {
            Part::Jacobian(i) => &self.values[*i],
            Part::Plain(i) => &self.values[self.jacobians.len() + i],
        }
    }
}

/// Map a batch through h, fold, and evaluate B there: points `[N, 3]`.
pub(super) fn f_b_of_h(h: &MapH, p: &MapProblem, u: &Tensor) -> Result<Tensor, ModelError> {
    f_b_at(p, &h.raw(u), h.device())
}

/// B at h's raw values `raw` `[N, 2]` (folded into the square first): points `[N, 3]`.
pub(super) fn f_b_at(p: &MapProblem, raw: &Tensor, dev: Device) -> Result<Tensor, ModelError> {
    let y = fold(raw);
    let tri = triangles_b(p, &y, dev)?;
    Ok(p.surface_b.points(&y, &tri))
}

/// B's triangles at UVs `y` when B's surface needs them (an empty tensor otherwise).
pub(super) fn triangles_b(p: &MapProblem, y: &Tensor, dev: Device) -> Result<Tensor, ModelError> {
    if !p.surface_b.needs_triangles() {
        return Ok(Tensor::zeros([0], (Kind::Int64, dev)));
    }
    let tri: Vec<i64> = (p.locate_b)(&uv_vec(y)?);
    Ok(Tensor::from_slice(&tri).to_device(dev))
}

/// The running sum of triangle weights (areas) that [`sample_a`] draws from.
pub(super) fn area_cdf(areas: &[f64]) -> Vec<f64> {
    areas
        .iter()
        .scan(0.0, |acc, &a| {
            *acc += a;
            Some(*acc)
        })
        .collect()
}

/// Area-weighted random points on A's UV triangles: (UV `[N, 2]`, A triangle `[N]`, and a neighbour
/// in the same triangle moved by `eps` in barycentric coordinates).
pub(super) fn sample_a(
    tri_uv_a: &[[[f32; 2]; 3]],
    cdf: &[f64],
    n: usize,
    eps: f64,
    rng: &mut u64,
    dev: Device,
) -> (Tensor, Tensor, Tensor) {
    let mut next = || (lcg_next(rng) >> 11) as f64 / (1u64 << 53) as f64;
    let mut uv = Vec::with_capacity(n);
    let mut nb = Vec::with_capacity(n);
    let mut tri = Vec::with_capacity(n);
    for _ in 0..n {
        let r = next() * cdf[cdf.len() - 1];
        let t = cdf.partition_point(|&c| c < r).min(cdf.len() - 1);
        let c = tri_uv_a[t];
        let at = |x: f64, y: f64| {
            let b = [1.0 - x - y, x, y];
            [0, 1].map(|i| {
                (b[0] * c[0][i] as f64 + b[1] * c[1][i] as f64 + b[2] * c[2][i] as f64) as f32
            })
        };
        // A's triangles may reach past the square (an orbifold layout's cover: their weights are
        // the part inside); draw again until the point is inside, so the density is uniform there.
        let outside = |u: [f32; 2]| u[0].abs() > 1.0 + 1e-6 || u[1].abs() > 1.0 + 1e-6;
        let (mut x, mut y) = (0.0, 0.0);
        for _ in 0..64 {
            (x, y) = (next(), next());
            if x + y > 1.0 {
                (x, y) = (1.0 - x, 1.0 - y);
            }
            if !outside(at(x, y)) {
                break;
            }
        }
        uv.push(at(x, y).map(|v| v.clamp(-1.0, 1.0)));
        // Gaussian-ish perturbation (sum of uniforms), clamped to the triangle.
        let mut g = |v: f64| v + eps * ((next() + next() + next()) - 1.5) * 2.0;
        let (mut x2, mut y2) = (g(x).clamp(0.0, 1.0), g(y).clamp(0.0, 1.0));
        if x2 + y2 > 1.0 {
            let s = x2 + y2;
            (x2, y2) = (x2 / s, y2 / s);
        }
        nb.push(at(x2, y2));
        tri.push(t as i64);
    }
    (
        uv_tensor(&uv, dev),
        uv_tensor(&nb, dev),
        Tensor::from_slice(&tri).to_device(dev),
    )
}

/// Ψ's Jacobian J_{f_B}(h(u)) · R · J_h(u) · J_{f_A}(u)⁺ `[N, 3, 3]` (R: the fold's rotation where it
/// acts) from a composed Jacobian `[N, 3, 2]` and A's triangles at the points.
pub(super) fn psi_of(composed: &Tensor, pinv_a: &Tensor, tri_a: &Tensor) -> Tensor {
    composed.matmul(&pinv_a.index_select(0, tri_a))
}

/// The Jacobian of f_B ∘ fold ∘ h on A's square, J_{f_B}(h(u)) · R · J_h(u) `[N, 3, 2]`, and
/// det J_h `[N]`, at points `u`, with J_h by autograd (a double backward in training; the
/// steps' default is [`composed_from`] a [`OnePass`], in forward mode).
pub(super) fn composed_jacobian_autograd(
    h: &MapH,
    p: &MapProblem,
    u: &Tensor,
) -> Result<(Tensor, Tensor), ModelError> {
    let ug = u.detach().set_requires_grad(true);
    let jh = batch_jacobian(&h.raw(&ug), &ug)?;
    let raw = {
        let _g = tch::no_grad_guard();
        h.raw(u)
    };
    compose(p, jh, &raw, h.device())
}

/// The composed Jacobian and det J_h (as [`composed_jacobian_autograd`]) from h and J_h at `part`
/// of a [`OnePass`].
pub(super) fn composed_from(
    p: &MapProblem,
    out: &Outputs,
    part: &JacobianPart,
    dev: Device,
) -> Result<(Tensor, Tensor), ModelError> {
    let raw = out.get(&Part::Jacobian(part.0)).detach();
    compose(p, out.jacobians[part.0].shallow_clone(), &raw, dev)
}

/// J_{f_B}(h(u)) · R · J_h and det J_h from J_h `[N, 2, 2]` and h's raw values at u (no gradient).
fn compose(
    p: &MapProblem,
    jh: Tensor,
    raw: &Tensor,
    dev: Device,
) -> Result<(Tensor, Tensor), ModelError> {
    let det = jh.select(1, 0).select(1, 0) * jh.select(1, 1).select(1, 1)
        - jh.select(1, 0).select(1, 1) * jh.select(1, 1).select(1, 0);
    let (y, rot) = {
        let _g = tch::no_grad_guard();
        // Folding is a rotation where it acts: its first column from a small step (the points and
        // their steps folded together).
        let e = 1e-3;
        let n = raw.size()[0];
        let both = fold(&Tensor::cat(
            &[
                raw,
                &(raw + Tensor::from_slice(&[e as f32, 0.0]).to_device(dev)),
            ],
            0,
        ));
        let y = both.narrow(0, 0, n);
        let rx = (both.narrow(0, n, n) - &y) / e;
        let rot = Tensor::stack(
            &[
                rx.select(1, 0),
                -rx.select(1, 1),
                rx.select(1, 1),
                rx.select(1, 0),
            ],
            1,
        )
        .reshape([-1, 2, 2]);
        (y, rot)
    };
    let tri_b = triangles_b(p, &y, dev)?;
    let jb = p.surface_b.jacobians(&y, &tri_b).matmul(&rot); // [N, 3, 2]
    Ok((jb.matmul(&jh), det))
}

/// The pseudo-inverses (AᵀA)⁻¹Aᵀ `[N, 2, 3]` of rank-2 maps `a` `[N, 3, 2]` (closed-form 2×2
/// inverse; the determinant floored at 1e-12).
pub(super) fn pinv32(a: &Tensor) -> Tensor {
    let g = a.transpose(1, 2).matmul(a); // [N, 2, 2]
    let (g00, g01, g11) = (
        g.select(1, 0).select(1, 0),
        g.select(1, 0).select(1, 1),
        g.select(1, 1).select(1, 1),
    );
    let det = (&g00 * &g11 - &g01 * &g01).clamp_min(1e-12);
    let inv = Tensor::stack(&[&g11 / &det, -&g01 / &det, -&g01 / &det, &g00 / &det], 1)
        .reshape([-1, 2, 2]);
    inv.matmul(&a.transpose(1, 2))
}

/// The symmetric Dirichlet energy σ₁² + σ₂² + σ₁⁻² + σ₂⁻² − 4 (0 for an isometry) of maps `m`
/// `[N, 3, 3]` of rank ≤ 2 between tangent planes (Ψ's Jacobian): σ₁² + σ₂² = ‖m‖²_F and
/// σ₁²σ₂² = ‖cof m‖²_F (the sum of squared 2×2 minors), so σ₁⁻² + σ₂⁻² = ‖m‖²_F / ‖cof m‖²_F.
/// `[N]`; the product is floored at 1e-8, and each energy capped at [`DIRICHLET_CAP`].
pub(super) fn symmetric_dirichlet(m: &Tensor) -> Tensor {
    let (fro, cof) = invariants(m);
    (&fro + &fro / cof.clamp_min(1e-8) - 4.0).clamp_max(DIRICHLET_CAP)
}

/// The conformal distortion (eq. 3.3) 2 − T² / (T² − 2P) of maps `m` `[N, 3, 3]` of rank ≤ 2 between
/// tangent planes, T = σ₁² + σ₂², P = σ₁²σ₂² `[N]`: in [0, 1], 0 for a similarity, 1 for a collapse,
/// so it needs no cap.
pub(super) fn conformal_distortion(m: &Tensor) -> Tensor {
    let (t, p) = invariants(m);
    let t2 = t.square();
    (&t2 / (&t2 - p * 2.0).clamp_min(1e-12)).neg() + 2.0
}

/// MIPS T / (2√P) − 1 of maps `m` `[N, 3, 3]` of rank ≤ 2 `[N]` (P floored at 1e-12, capped at
/// [`DIRICHLET_CAP`]).
pub(super) fn mips_distortion(m: &Tensor) -> Tensor {
    let (t, p) = invariants(m);
    (t / (p.clamp_min(1e-12).sqrt() * 2.0) - 1.0).clamp_max(DIRICHLET_CAP)
}

/// `energy` of the maps `m` `[N, 3, 3]` (Ψ's Jacobians) `[N]`.
pub(super) fn distortion_of(energy: crate::Energy, m: &Tensor) -> Tensor {
    match energy {
        crate::Energy::Iso => symmetric_dirichlet(m),
        crate::Energy::Conformal => conformal_distortion(m),
        crate::Energy::Mips => mips_distortion(m),
    }
}

/// ‖m‖²_F = σ₁² + σ₂² and ‖cof m‖²_F = σ₁²σ₂² of maps `m` `[N, 3, 3]` of rank ≤ 2 `([N], [N])`.
fn invariants(m: &Tensor) -> (Tensor, Tensor) {
    let fro = m
        .square()
        .sum_dim_intlist([1i64, 2].as_slice(), false, Kind::Float);
    let r = |i: i64| m.select(1, i);
    let sq = |t: Tensor| {
        t.square()
            .sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
    };
    let cof = sq(r(1).linalg_cross(&r(2), 1))
        + sq(r(2).linalg_cross(&r(0), 1))
        + sq(r(0).linalg_cross(&r(1), 1));
    (fro, cof)
}

/// Per-sample cap of the symmetric Dirichlet energy: past it a sample adds no gradient (the fold
/// term handles folds). Uncapped, the few samples where Ψ nearly collapses (energies of 10⁵ and
/// more) drive Adam off even the exact identity of a shape onto itself (measured on spot: Acc 0.0
/// → 45.6 in 1,000 steps at weight 10; capped at 10 it stays 0.0).
pub(super) const DIRICHLET_CAP: f64 = 10.0;
