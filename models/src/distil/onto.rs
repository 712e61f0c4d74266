//! A map from a disk onto an analytic surface (thesis §3.3.4): A laid on the square, B = f_B an
//! analytic surface over the square, and h: [−1, 1]² → [−1, 1]² trained so that Ψ = f_B ∘ h ∘ f_A⁻¹
//! has least distortion (eq. 3.4 with MIPS, eq. 3.2 or eq. 3.3), does not fold (eq. 3.6) and holds the
//! keypoints (eq. 3.7).
//!
//! The boundary term (eq. 3.5) is held exactly instead of as a penalty: h = x + (1 − x²) g_x,
//! y + (1 − y²) g_y for an MLP g, so each side of the square stays on its line (x = ±1 or y = ±1)
//! and the four corners are fixed, while points slide freely along the sides — the thesis' boundary
//! map with σ(h(p)) = 0 by construction. With det J_h > 0 (the fold term, on samples of the inside
//! and of the sides) such an h maps the square onto itself one-to-one.

use tch::nn::{Module, OptimizerConfig};
use tch::{nn, Device, Kind, Tensor};

use super::terms::{area_cdf, distortion_of, sample_a};
use crate::surface::{uv_tensor, uv_vec, Surface};
use crate::{central_jacobian, fold_term, lcg_next, Energy, ModelError, ResMlp};

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct OntoSettings {
    /// MIPS by default. The thesis maps onto analytic surfaces with its conformal energy (eq. 3.3,
    /// §3.3.4), but that energy is bounded: a triangle stretched far enough stops pulling. Measured
    /// on a 16 × 16 sheet onto the Möbius strip (400 steps): trained on eq. 3.3 the map's MIPS went
    /// from the identity's 1.42 to 1.54 (max 15.9: a few triangles given up), trained on MIPS to
    /// 1.23 (max 1.5). Iso asks for an isometry after scaling B to A's area.
    pub energy: Energy,
    pub iterations: usize,
    pub lr: f64,
    pub width: i64,
    pub blocks: usize,
    /// Inside samples per step (area-weighted on A), and side samples for the fold term.
    pub batch: usize,
    pub batch_sides: usize,
    pub w_fold: f64,
    /// Weight of the keypoints' squared distance in B's square (eq. 3.7).
    pub w_keypoint: f64,
    pub seed: u64,
}

impl Default for OntoSettings {
    fn default() -> Self {
        OntoSettings {
            energy: Energy::Mips,
            // On spot onto Enneper (trained on eq. 3.3, 2 cores, release): 300 steps reach MIPS 1.058,
            // 1,500 1.065 — the map levels off early; 600 leave room for landmarks.
            iterations: 600,
            lr: 1e-3,
            width: 64,
            blocks: 2,
            batch: 512,
            batch_sides: 128,
            w_fold: 1e3,
            w_keypoint: 1e3,
            seed: 0,
        }
    }
}

/// What the map is fitted to, as plain arrays (UVs in [−1, 1]²).
pub struct OntoProblem<'a> {
    /// B: the analytic surface (any [`Surface`] that needs no triangles).
    pub target: &'a dyn Surface,
    /// A's surface Jacobians' pseudo-inverses per A triangle `[F, 2, 3]`, A's UV triangles, and the
    /// sampling weight of each (its 3D area; 0 for a triangle of no UV area).
    pub pinv_a: Tensor,
    pub tri_uv_a: Vec<[[f32; 2]; 3]>,
    pub tri_area_a: Vec<f64>,
    /// √(area A / area B): Ψ's Jacobian times this is an isometry's where Ψ keeps lengths up to the
    /// two surfaces' overall scale (the iso energy needs it; the conformal one is blind to it).
    pub jacobian_scale: f64,
    /// Keypoints: UV on A's square, UV on B's.
    pub keypoint_uv_a: Vec<[f32; 2]>,
    pub keypoint_uv_b: Vec<[f32; 2]>,
}

/// The trained map (corners fixed and sides on their lines by construction).
pub struct OntoH {
    vs: nn::VarStore,
    mlp: ResMlp,
}

#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct OntoReport {
    pub iterations: usize,
    pub seconds: f64,
    /// The last step's distortion (batch mean), share of samples with det J_h ≤ 0, and keypoint
    /// error (mean distance in B's square).
    pub final_distortion: f64,
    pub final_folded_share: f64,
    pub final_keypoint_error: f64,
    /// (iteration, total loss) every 100 iterations.
    pub losses: Vec<(usize, f64)>,
}

impl OntoH {
    fn new(s: &OntoSettings, dev: Device) -> Self {
        crate::seeded_init(s.seed, || {
            let (vs, mlp) = crate::residual_map_2d(s.width, s.blocks, dev);
            OntoH { vs, mlp }
        })
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        let g = self.mlp.forward(x);
        // (1 − x²) per coordinate: 0 on the sides the coordinate is fixed on.
        let damp = x.square().neg() + 1.0;
        x + g * damp
    }

    /// h at `uv` (clamped into the square against rounding).
    pub fn map(&self, uv: &[[f32; 2]]) -> Result<Vec<[f32; 2]>, ModelError> {
        let _g = tch::no_grad_guard();
        let mut out = Vec::with_capacity(uv.len());
        for chunk in uv.chunks(65_536) {
            let y = self
                .forward(&uv_tensor(chunk, self.vs.device()))
                .clamp(-1.0, 1.0);
            out.extend(uv_vec(&y)?);
        }
        Ok(out)
    }

    /// det J_h at `uv` (by central differences), for checks.
    pub fn jacobian_determinants(&self, uv: &[[f32; 2]]) -> Result<Vec<f32>, ModelError> {
        let _g = tch::no_grad_guard();
        let j = central_jacobian(|x| self.forward(x), &uv_tensor(uv, self.vs.device()));
        let det = det2(&j);
        Ok(Vec::<f32>::try_from(
            det.to_device(Device::Cpu).contiguous(),
        )?)
    }
}

fn det2(j: &Tensor) -> Tensor {
    j.select(1, 0).select(1, 0) * j.select(1, 1).select(1, 1)
        - j.select(1, 0).select(1, 1) * j.select(1, 1).select(1, 0)
}

/// `n` seeded points on the square's sides (for the fold term there).
fn side_points(n: usize, rng: &mut u64) -> Vec<[f32; 2]> {
    (0..n)
        .map(|_| {
            let r = lcg_next(rng);
            let t = ((r >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) as f32;
            match r & 3 {
                0 => [1.0, t],
                1 => [-1.0, t],
                2 => [t, 1.0],
                _ => [t, -1.0],
            }
        })
        .collect()
}

/// Train h on `p`; `progress` sees the step and the loss every 50 steps.
pub fn fit_onto(
    p: &OntoProblem,
    s: &OntoSettings,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<(OntoH, OntoReport), ModelError> {
    let t0 = std::time::Instant::now();
    if p.tri_uv_a.len() != p.tri_area_a.len() || p.tri_uv_a.is_empty() {
        return Err(ModelError::Shape(format!(
            "{} UV triangles with {} weights",
            p.tri_uv_a.len(),
            p.tri_area_a.len()
        )));
    }
    if p.keypoint_uv_a.len() != p.keypoint_uv_b.len() {
        return Err(ModelError::Shape(format!(
            "{} keypoints on A, {} on B",
            p.keypoint_uv_a.len(),
            p.keypoint_uv_b.len()
        )));
    }
    if p.target.needs_triangles() {
        return Err(ModelError::Shape(
            "the target surface must need no point location (an analytic surface)".into(),
        ));
    }
    let dev = crate::device();
    let h = OntoH::new(s, dev);
    let mut opt = nn::Adam::default().build(&h.vs, s.lr)?;
    let cdf = area_cdf(&p.tri_area_a);
    let keypoints = (!p.keypoint_uv_a.is_empty()).then(|| {
        (
            uv_tensor(&p.keypoint_uv_a, dev),
            uv_tensor(&p.keypoint_uv_b, dev),
        )
    });
    let no_tri = Tensor::zeros([0], (Kind::Int64, dev));
    let mut rng = s.seed ^ 0x5851_f42d_4c95_7f2d;
    let mut report = OntoReport::default();
    for it in 0..s.iterations {
        let lr =
            s.lr * 0.5 * (1.0 + (std::f64::consts::PI * it as f64 / s.iterations as f64).cos());
        opt.set_lr(lr);
        let (u, _, tri) = sample_a(&p.tri_uv_a, &cdf, s.batch, 0.0, &mut rng, dev);
        let jh = central_jacobian(|x| h.forward(x), &u); // [N, 2, 2]
        let det = det2(&jh);
        let jb = p.target.jacobians(&h.forward(&u), &no_tri); // [N, 3, 2]
        let psi = jb.matmul(&jh).matmul(&p.pinv_a.index_select(0, &tri)) * p.jacobian_scale;
        let d = distortion_of(s.energy, &psi).mean(Kind::Float);
        let sides = uv_tensor(&side_points(s.batch_sides, &mut rng), dev);
        let det_sides = det2(&central_jacobian(|x| h.forward(x), &sides));
        let mut loss = &d + (fold_term(&det) + fold_term(&det_sides)) * s.w_fold;
        let mut kerr = None;
        if let Some((ka, kb)) = &keypoints {
            let e = (h.forward(ka) - kb).square().sum_dim_intlist(
                [1i64].as_slice(),
                false,
                Kind::Float,
            );
            loss = loss + e.mean(Kind::Float) * s.w_keypoint;
            kerr = Some(e);
        }
        opt.zero_grad();
        loss.backward();
        opt.step();
        report.iterations = it + 1;
        if it % 50 == 0 || it + 1 == s.iterations {
            let l = loss.double_value(&[]);
            if it % 100 == 0 {
                report.losses.push((it, l));
            }
            report.final_distortion = d.double_value(&[]);
            report.final_folded_share = det
                .le(0.0)
                .to_kind(Kind::Float)
                .mean(Kind::Float)
                .double_value(&[]);
            report.final_keypoint_error = kerr
                .map(|e| e.sqrt().mean(Kind::Float).double_value(&[]))
                .unwrap_or(0.0);
            progress(it + 1, l);
        }
    }
    report.seconds = t0.elapsed().as_secs_f64();
    Ok((h, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whatever the weights, h keeps the corners and each side on its line.
    #[test]
    fn sides_and_corners_hold_by_construction() {
        let h = OntoH::new(
            &OntoSettings {
                width: 8,
                blocks: 1,
                ..Default::default()
            },
            Device::Cpu,
        );
        tch::no_grad(|| {
            for (k, (_, mut t)) in h.vs.variables().into_iter().enumerate() {
                let n = t.numel() as i64;
                let w = ((Tensor::arange(n, (Kind::Float, Device::Cpu)) * 1.3 + k as f64).sin()
                    * 0.5)
                    .reshape(t.size());
                t.copy_(&w);
            }
        });
        let pts = [
            [1.0f32, 1.0],
            [-1.0, 1.0],
            [-1.0, -1.0],
            [1.0, -1.0],
            [1.0, 0.3],
            [-1.0, -0.6],
            [0.2, 1.0],
            [-0.7, -1.0],
            [0.1, 0.2],
        ];
        let y = h.map(&pts).expect("map");
        for (p, q) in pts.iter().zip(&y) {
            for i in 0..2 {
                if p[i].abs() == 1.0 {
                    assert_eq!(q[i], p[i], "{p:?} → {q:?}");
                }
            }
        }
        // The weights are not trivial: the inside point moved.
        assert!(
            (y[8][0] - 0.1).abs() + (y[8][1] - 0.2).abs() > 1e-3,
            "{:?}",
            y[8]
        );
    }
}
