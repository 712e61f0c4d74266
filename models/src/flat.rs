//! A neural free-boundary parametrization (thesis §3.3.2): a map h: Ω → ℝ² from a surface's domain,
//! trained so that Ψ = h ∘ f⁻¹ — the surface f: Ω → ℝ³ laid flat — has least distortion, with
//! J_Ψ = J_h · J_f⁺ (eq. 3.4 with the plane as the second surface). f is any [`Surface`]: the exact
//! piecewise-linear map of a mesh layout, or an analytic surface, so the training cost does not grow
//! with the mesh.
//!
//! With G = J_fᵀJ_f (f's first fundamental form), M = J_Ψᵀ J_Ψ has trace T = tr(J_h G⁻¹ J_hᵀ) and
//! determinant P = det(J_h)² / det G, which is all the energies need:
//! - iso, eq. 3.2: tr M + tr (M + εI)⁻¹ = T + (T + 2ε) / (P + εT + ε²), ε = 0.01 as in the thesis;
//! - conformal, eq. 3.3: ‖tr(M)/‖M‖² · M − I‖² = 2 − T² / (T² − 2P) (0 exactly when Ψ is
//!   conformal, bounded by 1, blind to scale);
//! - the fold term, eq. 3.6: exp(−det J_h) wherever det J_h < 0.

use tch::nn::{Module, OptimizerConfig};
use tch::{nn, Kind, Tensor};

use crate::surface::{uv_tensor, uv_vec, Surface};
use crate::{central_jacobian, Energy, ModelError, ResMlp};

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct FlatSettings {
    pub energy: Energy,
    pub steps: usize,
    pub lr: f64,
    /// Domain samples per step.
    pub batch: usize,
    pub width: i64,
    pub blocks: usize,
    /// Weight of the fold term (eq. 3.6's λ_inv).
    pub w_fold: f64,
    /// eq. 3.2's ε.
    pub epsilon: f64,
    pub seed: u64,
}

impl Default for FlatSettings {
    fn default() -> Self {
        FlatSettings {
            energy: Energy::Iso,
            // Measured on Enneper (64² mesh, 2 cores): 300 steps reach symmetric Dirichlet 4.158,
            // 800 4.143, 2000 4.140, against SLIM's 4.138 on the same mesh.
            steps: 800,
            lr: 3e-3,
            batch: 1024,
            width: 64,
            blocks: 1,
            w_fold: 100.0,
            epsilon: 0.01,
            seed: 0,
        }
    }
}

/// Points of the domain to train on: their UVs and (for a piecewise-linear surface) triangles.
pub struct FlatSamples<'a> {
    pub uv: &'a [[f32; 2]],
    pub tri: &'a [i64],
}

/// The trained map h(x) = x + MLP(x) (the MLP's last layer starts at zero: h starts as the identity).
pub struct FlatH {
    vs: nn::VarStore,
    mlp: ResMlp,
}

#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct FlatReport {
    pub steps: usize,
    /// The last step's distortion term (batch mean) and share of samples with det J_h ≤ 0.
    pub final_distortion: f64,
    pub final_folded_share: f64,
    pub seconds: f64,
}

impl FlatH {
    fn forward(&self, x: &Tensor) -> Tensor {
        x + self.mlp.forward(x)
    }

    /// h at `uv`.
    pub fn map(&self, uv: &[[f32; 2]]) -> Result<Vec<[f32; 2]>, ModelError> {
        let _g = tch::no_grad_guard();
        let mut out = Vec::with_capacity(uv.len());
        for chunk in uv.chunks(65_536) {
            out.extend(uv_vec(&self.forward(&uv_tensor(chunk, self.vs.device())))?);
        }
        Ok(out)
    }
}

/// The distortion of Ψ per sample `[N]` and det J_h `[N]` at domain points `u` (triangles `tri`).
fn distortion(
    h: &FlatH,
    f: &dyn Surface,
    u: &Tensor,
    tri: &Tensor,
    s: &FlatSettings,
) -> (Tensor, Tensor) {
    let jf = {
        let _g = tch::no_grad_guard();
        f.jacobians(u, tri)
    }; // [N, 3, 2]
    let g = jf.transpose(1, 2).matmul(&jf); // [N, 2, 2]
    let (g00, g01, g11) = (
        g.select(1, 0).select(1, 0),
        g.select(1, 0).select(1, 1),
        g.select(1, 1).select(1, 1),
    );
    let det_g = (&g00 * &g11 - &g01 * &g01).clamp_min(1e-12);
    let jh = central_jacobian(|x| h.forward(x), u); // [N, 2, 2]
    let (a, b, c, d) = (
        jh.select(1, 0).select(1, 0),
        jh.select(1, 0).select(1, 1),
        jh.select(1, 1).select(1, 0),
        jh.select(1, 1).select(1, 1),
    );
    // tr(J_h G⁻¹ J_hᵀ) with G⁻¹ = [[g11, −g01], [−g01, g00]] / det G, row by row of J_h.
    let quad = |x: &Tensor, y: &Tensor| x * x * &g11 - x * y * &g01 * 2.0 + y * y * &g00;
    let t = (quad(&a, &b) + quad(&c, &d)) / &det_g;
    let det_h = &a * &d - &b * &c;
    let p = det_h.square() / &det_g;
    let e = s.epsilon;
    let energy = match s.energy {
        Energy::Iso => &t + (&t + 2.0 * e) / (&p + &t * e + e * e),
        Energy::Conformal => {
            let t2 = t.square();
            (t2.shallow_clone() / (t2 - &p * 2.0).clamp_min(1e-12)).neg() + 2.0
        }
        Energy::Mips => (&t / (p.clamp_min(1e-12).sqrt() * 2.0) - 1.0).clamp_max(10.0),
    };
    (energy, det_h)
}

/// Train h on `f` over the domain points `pool` (drawn `batch` at a time, seeded). `progress` sees
/// each step and its loss.
pub fn fit_flat(
    f: &dyn Surface,
    pool: &FlatSamples,
    s: &FlatSettings,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<(FlatH, FlatReport), ModelError> {
    let t0 = std::time::Instant::now();
    if pool.uv.is_empty() || pool.uv.len() != pool.tri.len() {
        return Err(ModelError::Shape(format!(
            "{} sample UVs for {} triangles",
            pool.uv.len(),
            pool.tri.len()
        )));
    }
    let dev = crate::device();
    let h = crate::seeded_init(s.seed, || {
        let (vs, mlp) = crate::residual_map_2d(s.width, s.blocks, dev);
        FlatH { vs, mlp }
    });
    let mut opt = nn::Adam::default().build(&h.vs, s.lr)?;
    let all_uv = uv_tensor(pool.uv, dev);
    let all_tri = Tensor::from_slice(pool.tri).to_device(dev);
    let n = pool.uv.len() as u64;
    let mut rng = s.seed ^ 0x9e37_79b9_7f4a_7c15;
    let mut report = FlatReport::default();
    let mut idx = vec![0i64; s.batch];
    for step in 0..s.steps {
        for i in idx.iter_mut() {
            *i = ((crate::lcg_next(&mut rng) >> 11) % n) as i64;
        }
        let pick = Tensor::from_slice(&idx).to_device(dev);
        let u = all_uv.index_select(0, &pick);
        let tri = all_tri.index_select(0, &pick);
        let (energy, det) = distortion(&h, f, &u, &tri, s);
        let d = energy.mean(Kind::Float);
        let loss = &d + crate::fold_term(&det) * s.w_fold;
        opt.zero_grad();
        loss.backward();
        opt.step();
        // A cosine decay of the learning rate over the last half.
        if step * 2 >= s.steps {
            let x = (step * 2 - s.steps) as f64 / s.steps.max(1) as f64;
            opt.set_lr(s.lr * (0.05 + 0.95 * 0.5 * (1.0 + (std::f64::consts::PI * x).cos())));
        }
        report.steps = step + 1;
        if step + 1 == s.steps || step % 50 == 0 {
            let dv = d.double_value(&[]);
            report.final_distortion = dv;
            report.final_folded_share = det
                .le(0.0)
                .to_kind(Kind::Float)
                .mean(Kind::Float)
                .double_value(&[]);
            progress(step + 1, dv);
        }
    }
    report.seconds = t0.elapsed().as_secs_f64();
    Ok((h, report))
}
