//! The inter-surface map h: square → square, distilled from fuzzy matches (thesis §4.2.7–4.2.9).
//!
//! h(x) = MLP(x) + x, a residual Softplus MLP with its last layer zero-initialised, so h starts as the
//! identity: both layouts put corresponding cones on the same corners (root (1,1) and (−1,−1), a at
//! (−1,1), c at (1,−1)), so the rotation R of the thesis is the identity here. Outputs that leave the
//! square are folded back by the quarter turns about a and c (the sphere's seamless structure).
//!
//! Loss (eq. 4.10, reference weights as defaults): L1 of f_B(h(u_A)) − q_B over a batch of matches;
//! fold penalty on det J_h; cones ‖h(corner) − corner‖²; seam equivariance ‖R h(p) − h(R p)‖² over
//! boundary points of A; smoothness ‖J_Ψ(p) − J_Ψ(p')‖² of Ψ = f_B ∘ h ∘ f_A⁻¹ between nearby points.
//! At fixed fractions of training the worst 20% of the remaining matches are dropped and the match
//! weight raised (×1.42).

use tch::nn::{Module, OptimizerConfig};
use tch::{nn, Device, Kind, Tensor};

use crate::surface::{uv_tensor, uv_vec, Surface};
use crate::{batch_jacobian, ModelError, ResMlp, ResMlpConfig};

/// Corners of the square: root, a, root's second copy, c.
pub const CORNERS: [[f32; 2]; 4] = [[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]];

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct DistilSettings {
    pub iterations: usize,
    pub lr: f64,
    pub width: i64,
    pub blocks: usize,
    /// Matches per step.
    pub batch_matches: i64,
    /// Points per step for the fold and smoothness terms.
    pub batch_samples: i64,
    /// Seam pairs per step.
    pub batch_seam: i64,
    pub w_match: f64,
    pub w_fold: f64,
    pub w_cone: f64,
    pub w_seam: f64,
    pub w_smooth: f64,
    /// J_h for the fold and smoothness terms by central differences (one backward pass) instead of
    /// autograd with `create_graph` (a double backward).
    pub jacobian_by_differences: bool,
    /// Barycentric perturbation (std) of the smoothness neighbours.
    pub smooth_eps: f64,
    /// Fractions of training at which the worst matches are dropped (empty: no filtering).
    pub filter_at: Vec<f64>,
    pub filter_drop: f64,
    pub filter_boost: f64,
    pub seed: u64,
}

impl Default for DistilSettings {
    fn default() -> Self {
        DistilSettings {
            iterations: 2000,
            lr: 1e-3,
            // The reference's 128×4 and 1,024 samples a step cost ~0.3 s a step on 2 CPU cores; 64×4 and
            // 256 samples (plus one neighbour each) are what fits ~2,000 steps in a minute.
            width: 64,
            blocks: 4,
            batch_matches: 128,
            batch_samples: 256,
            batch_seam: 128,
            w_match: 1e4,
            w_fold: 1e6,
            // Cones are exact by construction (see `MapH::raw`); the term stays as a check.
            w_cone: 0.0,
            // The reference's 1e6 stalls the match term (see `MapH::raw`); measured in the tests.
            w_seam: 1e4,
            // The thesis' 0.1 is for smooth (neural) surfaces; with exact PL surfaces J_Ψ jumps between
            // B's triangles and the term is noise: on SMAL_r pairs (500 steps) Acc 9.1 → 6.9, 17.1 → 12.5,
            // 36.6 → 23.0 with it off.
            w_smooth: 0.0,
            jacobian_by_differences: true,
            smooth_eps: 0.1,
            filter_at: vec![0.2, 0.4, 0.6, 0.8],
            filter_drop: 0.2,
            filter_boost: 1.42,
            seed: 0,
        }
    }
}

/// What the map is fitted to, as plain arrays. All UVs in [−1, 1]²; 3D in B's units.
pub struct MapProblem<'a> {
    /// B's surface over its square, and its point location: UV → triangle (clamped into the square).
    pub surface_b: &'a dyn Surface,
    pub locate_b: &'a (dyn Fn(&[[f32; 2]]) -> Vec<i64> + Sync),
    /// A's surface Jacobians per A triangle `[F_A, 3, 2]` (for Ψ's Jacobian), and A's UV triangles
    /// (corner UVs) with their 3D areas inside the square, for sampling (triangles may reach past the
    /// square: points are drawn inside only).
    pub jac_a: Tensor,
    pub tri_uv_a: Vec<[[f32; 2]; 3]>,
    pub tri_area_a: Vec<f64>,
    /// Matches: UV on A, 3D point on B.
    pub match_uv_a: Vec<[f32; 2]>,
    pub match_q_b: Vec<[f32; 3]>,
    /// Boundary points of A on the top side (paired with the left side by the clockwise quarter turn
    /// about a) and on the bottom side (paired with the right side about c): (UV, corner index 1 or 3).
    pub seam_a: Vec<([f32; 2], u8)>,
}

/// Training record.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct DistilReport {
    pub iterations: usize,
    pub seconds: f64,
    pub matches_in: usize,
    pub matches_kept: usize,
    /// Mean L1 match error (3D) over the kept matches at the end.
    pub final_match_error: f64,
    /// (iteration, total loss) every 100 iterations.
    pub losses: Vec<(usize, f64)>,
}

/// The fitted map.
pub struct MapH {
    vs: nn::VarStore,
    mlp: ResMlp,
}

/// Quarter turns that bring points outside the square back in (vectorised; differentiable).
pub fn fold(y: &Tensor) -> Tensor {
    let mut y = y.shallow_clone();
    for _ in 0..4 {
        let x0 = y.select(1, 0);
        let x1 = y.select(1, 1);
        // Top (y > 1): clockwise about a = (−1, 1): (x, y) → (y − 2, −x).
        let top = Tensor::stack(&[&x1 - 2.0, -&x0], 1);
        let y_top = y.where_self(&x1.le(1.0).unsqueeze(1), &top);
        let (x0, x1) = (y_top.select(1, 0), y_top.select(1, 1));
        // Left (x < −1): counter-clockwise about a: (x, y) → (−y, x + 2).
        let left = Tensor::stack(&[-&x1, &x0 + 2.0], 1);
        let y_left = y_top.where_self(&x0.ge(-1.0).unsqueeze(1), &left);
        let (x0, x1) = (y_left.select(1, 0), y_left.select(1, 1));
        // Bottom (y < −1): clockwise about c = (1, −1): (x, y) → (y + 2, −x).
        let bottom = Tensor::stack(&[&x1 + 2.0, -&x0], 1);
        let y_bottom = y_left.where_self(&x1.ge(-1.0).unsqueeze(1), &bottom);
        let (x0, x1) = (y_bottom.select(1, 0), y_bottom.select(1, 1));
        // Right (x > 1): counter-clockwise about c: (x, y) → (−y, x − 2).
        let right = Tensor::stack(&[-&x1, &x0 - 2.0], 1);
        y = y_bottom.where_self(&x0.le(1.0).unsqueeze(1), &right);
    }
    y.clamp(-1.0, 1.0)
}

/// The clockwise quarter turn about corner `c` (1 = a, 3 = c) of points `[N, 2]`.
fn rotate_cw(p: &Tensor, centre: &Tensor) -> Tensor {
    let d = p - centre;
    Tensor::stack(&[d.select(1, 1), -d.select(1, 0)], 1) + centre
}

impl MapH {
    pub fn new(s: &DistilSettings, device: Device) -> Self {
        let vs = nn::VarStore::new(device);
        let mlp = ResMlp::new(
            &vs.root(),
            ResMlpConfig {
                input: 2,
                output: 2,
                width: s.width,
                blocks: s.blocks,
                zero_last: true,
            },
        );
        MapH { vs, mlp }
    }

    pub fn device(&self) -> Device {
        self.vs.device()
    }

    /// h before folding: x + φ(x)·MLP(x), where φ = Π_k |x − c_k|² / 16 vanishes at the four corners,
    /// so the cones map to the cones exactly (a penalty at the reference's weight 1e6 dominates Adam's
    /// step sizes and all but stops the match term: measured on a bent blob, mean error 0.070 vs 0.025).
    pub fn raw(&self, x: &Tensor) -> Tensor {
        let mut phi = Tensor::ones([x.size()[0]], (Kind::Float, x.device()));
        for c in CORNERS {
            let d =
                (x.select(1, 0) - c[0] as f64).square() + (x.select(1, 1) - c[1] as f64).square();
            phi = phi * d;
        }
        self.mlp.forward(x) * (phi / 16.0).unsqueeze(1) + x
    }

    /// det J_h at each point (central differences), for plain arrays.
    pub fn jacobian_dets(&self, uv: &[[f32; 2]]) -> Result<Vec<f32>, ModelError> {
        let _g = tch::no_grad_guard();
        let mut out = Vec::with_capacity(uv.len());
        for chunk in uv.chunks(65536) {
            let j = jacobian_fd(self, &uv_tensor(chunk, self.device()));
            let det = j.select(1, 0).select(1, 0) * j.select(1, 1).select(1, 1)
                - j.select(1, 0).select(1, 1) * j.select(1, 1).select(1, 0);
            out.extend(Vec::<f32>::try_from(
                det.to_device(Device::Cpu).contiguous(),
            )?);
        }
        Ok(out)
    }

    /// h unfolded, for plain arrays.
    pub fn map_raw(&self, uv: &[[f32; 2]]) -> Result<Vec<[f32; 2]>, ModelError> {
        let _g = tch::no_grad_guard();
        uv_vec(&self.raw(&uv_tensor(uv, self.device())))
    }

    /// h folded into the square, for plain arrays.
    pub fn map(&self, uv: &[[f32; 2]]) -> Result<Vec<[f32; 2]>, ModelError> {
        let _g = tch::no_grad_guard();
        let mut out = Vec::with_capacity(uv.len());
        for chunk in uv.chunks(65536) {
            out.extend(uv_vec(&fold(&self.raw(&uv_tensor(chunk, self.device()))))?);
        }
        Ok(out)
    }

    /// h's inverse at `targets` (UVs of B) by Newton's method, started from `start` (UVs of A).
    /// Newton runs on the unfolded h: the target is first moved by the symmetry (quarter and half
    /// turns about a and c) that brings it nearest to h(start), so points across a seam converge too.
    /// Returns the UVs on A and the residual |fold(h(x)) − target| per point.
    pub fn invert(
        &self,
        targets: &[[f32; 2]],
        start: &[[f32; 2]],
        iterations: usize,
    ) -> Result<(Vec<[f32; 2]>, Vec<f32>), ModelError> {
        let dev = self.device();
        let t = uv_tensor(targets, dev);
        let mut x = uv_tensor(start, dev);
        let goal = {
            let _g = tch::no_grad_guard();
            let r0 = self.raw(&x);
            let ca = Tensor::from_slice(&CORNERS[1]).to_device(dev);
            let cc = Tensor::from_slice(&CORNERS[3]).to_device(dev);
            let mut cands = vec![t.shallow_clone()];
            for c in [&ca, &cc] {
                let mut q = t.shallow_clone();
                for _ in 0..3 {
                    q = rotate_cw(&q, c);
                    cands.push(q.shallow_clone());
                }
            }
            let stack = Tensor::stack(&cands, 0); // [K, N, 2]
            let d = (&stack - r0.unsqueeze(0)).square().sum_dim_intlist(
                [2i64].as_slice(),
                false,
                Kind::Float,
            ); // [K, N]
            let best = d.argmin(0, false); // [N]
            stack
                .gather(0, &best.view([1, -1, 1]).expand([1, -1, 2], false), false)
                .squeeze_dim(0)
        };
        for _ in 0..iterations {
            let xg = x.detach().set_requires_grad(true);
            let y = self.raw(&xg);
            let j = batch_jacobian(&y, &xg)?.detach(); // [N, 2, 2]
            let r = y.detach() - &goal;
            let (a, b, c, d) = (
                j.select(1, 0).select(1, 0),
                j.select(1, 0).select(1, 1),
                j.select(1, 1).select(1, 0),
                j.select(1, 1).select(1, 1),
            );
            let det = &a * &d - &b * &c;
            let det = det.where_self(&det.abs().ge(1e-8), &Tensor::full_like(&det, 1e-8));
            let (r0, r1) = (r.select(1, 0), r.select(1, 1));
            let dx0 = (&d * &r0 - &b * &r1) / &det;
            let dx1 = (-&c * &r0 + &a * &r1) / &det;
            x = (xg.detach() - Tensor::stack(&[dx0, dx1], 1)).clamp(-1.0, 1.0);
        }
        let _g = tch::no_grad_guard();
        let res = (fold(&self.raw(&x)) - &t).norm_scalaropt_dim(2.0, [1], false);
        let res: Vec<f32> = Vec::<f32>::try_from(res.to_device(Device::Cpu).contiguous())?;
        Ok((uv_vec(&x)?, res))
    }

    pub fn save(&self, path: &std::path::Path) -> Result<(), ModelError> {
        Ok(self.vs.save(path)?)
    }

    pub fn load(&mut self, path: &std::path::Path) -> Result<(), ModelError> {
        Ok(self.vs.load(path)?)
    }
}

/// Map a batch through h, fold, and evaluate B there: points `[N, 3]`.
fn f_b_of_h(h: &MapH, p: &MapProblem, u: &Tensor) -> Result<Tensor, ModelError> {
    let y = fold(&h.raw(u));
    let tri = triangles_b(p, &y, h.device())?;
    Ok(p.surface_b.points(&y, &tri))
}

/// B's triangles at UVs `y` when B's surface needs them (an empty tensor otherwise).
fn triangles_b(p: &MapProblem, y: &Tensor, dev: Device) -> Result<Tensor, ModelError> {
    if !p.surface_b.needs_triangles() {
        return Ok(Tensor::zeros([0], (Kind::Int64, dev)));
    }
    let tri: Vec<i64> = (p.locate_b)(&uv_vec(y)?);
    Ok(Tensor::from_slice(&tri).to_device(dev))
}

/// One step of the seeded 64-bit LCG (Knuth's MMIX constants) that drives sampling; returns the new
/// state. Sampling does not touch libtorch's global generator, so training is reproducible per seed.
fn lcg_next(state: &mut u64) -> u64 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    *state
}

/// Area-weighted random points on A's UV triangles: (UV `[N, 2]`, A triangle `[N]`, and a neighbour
/// in the same triangle moved by `eps` in barycentric coordinates).
fn sample_a(
    p: &MapProblem,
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
        let c = p.tri_uv_a[t];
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

/// J_h at `u` `[N, 2, 2]` by central differences of h (step 1e-3): differentiable in the weights with
/// one backward pass, where the autograd Jacobian (`create_graph`) needs a double backward — measured
/// 1.5× faster per training step (300 steps on a SMAL pair, 2 cores: 5.0 s vs 7.6 s).
fn jacobian_fd(h: &MapH, u: &Tensor) -> Tensor {
    crate::central_jacobian(|x| h.raw(x), u) // [N, 2 (output), 2 (input)]
}

/// Ψ's Jacobian J_{f_B}(h(u)) · R · J_h(u) · J_{f_A}(u)⁺ `[N, 3, 3]` (R: the fold's rotation where it
/// acts), and det J_h `[N]`.
fn psi_jacobian(
    h: &MapH,
    p: &MapProblem,
    pinv_a: &Tensor,
    u: &Tensor,
    tri_a: &Tensor,
    fd: bool,
) -> Result<(Tensor, Tensor), ModelError> {
    let jh = if fd {
        jacobian_fd(h, u)
    } else {
        let ug = u.detach().set_requires_grad(true);
        batch_jacobian(&h.raw(&ug), &ug)?
    };
    let det = jh.select(1, 0).select(1, 0) * jh.select(1, 1).select(1, 1)
        - jh.select(1, 0).select(1, 1) * jh.select(1, 1).select(1, 0);
    let (y, rot) = {
        let _g = tch::no_grad_guard();
        let raw = h.raw(u);
        let y = fold(&raw);
        // Folding is a rotation where it acts: its first column from a small step.
        let e = 1e-3;
        let yx = fold(&(&raw + Tensor::from_slice(&[e as f32, 0.0]).to_device(h.device())));
        let rx = (&yx - &y) / e;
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
    let tri_b = triangles_b(p, &y, h.device())?;
    let jb = p.surface_b.jacobians(&y, &tri_b).matmul(&rot); // [N, 3, 2]
    Ok((jb.matmul(&jh).matmul(&pinv_a.index_select(0, tri_a)), det))
}

/// Distil h. `progress(iteration, loss)` is called every 50 iterations.
pub fn distil(
    p: &MapProblem,
    s: &DistilSettings,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<(MapH, DistilReport), ModelError> {
    let t0 = std::time::Instant::now();
    let dev = crate::device();
    // libtorch's generator is global: seed and initialise under a lock, so that maps trained side by
    // side (tests, a collection) each get exactly the weights their seed gives. Training itself draws
    // from its own seeded generator.
    let h = {
        static INIT: std::sync::Mutex<()> = std::sync::Mutex::new(());
        let _lock = INIT.lock().unwrap_or_else(|e| e.into_inner());
        crate::seed(s.seed);
        MapH::new(s, dev)
    };
    let mut opt = nn::Adam::default().build(&h.vs, s.lr)?;
    let n_matches = p.match_uv_a.len();
    if n_matches == 0 {
        return Err(ModelError::Shape(
            "no matches to distil the map from".into(),
        ));
    }
    let all_uv = uv_tensor(&p.match_uv_a, dev);
    let q_flat: Vec<f32> = p.match_q_b.iter().flatten().copied().collect();
    let all_q = Tensor::from_slice(&q_flat)
        .reshape([n_matches as i64, 3])
        .to_device(dev);
    let mut active: Vec<i64> = (0..n_matches as i64).collect();
    let mut w_match = s.w_match;
    let mut cdf = Vec::with_capacity(p.tri_area_a.len());
    let mut acc = 0.0;
    for &a in &p.tri_area_a {
        acc += a;
        cdf.push(acc);
    }
    let corners = uv_tensor(&CORNERS, dev);
    // Pseudo-inverses (JᵀJ)⁻¹Jᵀ of A's constant per-triangle Jacobians, once.
    let pinv_a = {
        let jt = p.jac_a.transpose(1, 2);
        jt.matmul(&p.jac_a).inverse().matmul(&jt)
    };
    let centre_a = Tensor::from_slice(&CORNERS[1]).to_device(dev);
    let centre_c = Tensor::from_slice(&CORNERS[3]).to_device(dev);
    let seam_top: Vec<[f32; 2]> = p.seam_a.iter().filter(|x| x.1 == 1).map(|x| x.0).collect();
    let seam_bottom: Vec<[f32; 2]> = p.seam_a.iter().filter(|x| x.1 == 3).map(|x| x.0).collect();
    let mut filter_steps: Vec<usize> = s
        .filter_at
        .iter()
        .map(|f| (f * s.iterations as f64) as usize)
        .collect();
    filter_steps.sort_unstable();
    let mut rng = s.seed.wrapping_add(0x9E3779B97F4A7C15);
    let mut report = DistilReport {
        matches_in: n_matches,
        ..Default::default()
    };
    let pick = |n: usize, len: usize, rng: &mut u64| -> Vec<i64> {
        (0..n)
            .map(|_| ((lcg_next(rng) >> 33) as usize % len.max(1)) as i64)
            .collect()
    };
    for it in 0..s.iterations {
        if filter_steps.first() == Some(&it) {
            filter_steps.remove(0);
            let _g = tch::no_grad_guard();
            let idx = Tensor::from_slice(&active).to_device(dev);
            let fb = f_b_of_h(&h, p, &all_uv.index_select(0, &idx))?;
            let err = (fb - all_q.index_select(0, &idx)).abs().sum_dim_intlist(
                [1i64].as_slice(),
                false,
                Kind::Float,
            );
            let err: Vec<f32> = Vec::<f32>::try_from(err.to_device(Device::Cpu).contiguous())?;
            let mut order: Vec<usize> = (0..active.len()).collect();
            order.sort_by(|&x, &y| err[x].total_cmp(&err[y]));
            let keep = ((1.0 - s.filter_drop) * active.len() as f64).ceil() as usize;
            let mut kept: Vec<i64> = order[..keep.max(1)].iter().map(|&i| active[i]).collect();
            kept.sort_unstable();
            active = kept;
            w_match *= s.filter_boost;
        }
        // Cosine learning-rate schedule.
        let lr =
            s.lr * 0.5 * (1.0 + (std::f64::consts::PI * it as f64 / s.iterations as f64).cos());
        opt.set_lr(lr);
        // Matches.
        let sel: Vec<i64> = pick(s.batch_matches as usize, active.len(), &mut rng)
            .into_iter()
            .map(|i| active[i as usize])
            .collect();
        let idx = Tensor::from_slice(&sel).to_device(dev);
        let fb = f_b_of_h(&h, p, &all_uv.index_select(0, &idx))?;
        let l_match = (fb - all_q.index_select(0, &idx))
            .abs()
            .sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
            .mean(Kind::Float);
        // Fold and smoothness on area-sampled points of A.
        let (u, u_nb, tri_a) = sample_a(
            p,
            &cdf,
            s.batch_samples as usize,
            s.smooth_eps,
            &mut rng,
            dev,
        );
        let (jp, det) = psi_jacobian(&h, p, &pinv_a, &u, &tri_a, s.jacobian_by_differences)?;
        let l_fold = (-det.sign() * (-&det).exp())
            .clamp_min(0.0)
            .mean(Kind::Float);
        let mut loss = &l_match * w_match + &l_fold * s.w_fold;
        if s.w_smooth > 0.0 {
            let (jq, _) = psi_jacobian(&h, p, &pinv_a, &u_nb, &tri_a, s.jacobian_by_differences)?;
            let l_smooth = (jp - jq)
                .square()
                .sum_dim_intlist([1i64, 2].as_slice(), false, Kind::Float)
                .mean(Kind::Float);
            loss = loss + l_smooth * s.w_smooth;
        }
        // Cones: corners stay corners.
        let l_cone = (h.raw(&corners) - &corners).square().sum(Kind::Float);
        loss = loss + l_cone * s.w_cone;
        // Seam equivariance: h(R p) = R h(p) for the quarter turns about a and c.
        for (pts, centre) in [(&seam_top, &centre_a), (&seam_bottom, &centre_c)] {
            if pts.is_empty() {
                continue;
            }
            let sel: Vec<[f32; 2]> = pick(s.batch_seam as usize, pts.len(), &mut rng)
                .into_iter()
                .map(|i| pts[i as usize])
                .collect();
            let x = uv_tensor(&sel, dev);
            let lhs = h.raw(&rotate_cw(&x, centre));
            let rhs = rotate_cw(&h.raw(&x), centre);
            loss = loss
                + (lhs - rhs)
                    .square()
                    .sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
                    .mean(Kind::Float)
                    * s.w_seam;
        }
        opt.zero_grad();
        loss.backward();
        opt.step();
        if it % 50 == 0 || it + 1 == s.iterations {
            let l = loss.double_value(&[]);
            if it % 100 == 0 {
                report.losses.push((it, l));
            }
            progress(it, l);
        }
    }
    {
        let _g = tch::no_grad_guard();
        let idx = Tensor::from_slice(&active).to_device(dev);
        let fb = f_b_of_h(&h, p, &all_uv.index_select(0, &idx))?;
        report.final_match_error = (fb - all_q.index_select(0, &idx))
            .abs()
            .sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
            .mean(Kind::Float)
            .double_value(&[]);
    }
    report.iterations = s.iterations;
    report.matches_kept = active.len();
    report.seconds = t0.elapsed().as_secs_f64();
    Ok((h, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(t: &Tensor) -> Vec<f32> {
        Vec::<f32>::try_from(t.reshape([-1])).expect("vec")
    }

    /// Folding: a point just past each side comes back next to the paired side, and the fold is a
    /// rotation (distances between nearby points are kept).
    #[test]
    fn fold_pairs_the_sides_by_quarter_turns() {
        let e = 0.01f32;
        let cases = [
            ([0.3, 1.0 + e], [-1.0 + e, -0.3]), // top → left (about a)
            ([-1.0 - e, 0.4], [-0.4, 1.0 - e]), // left → top
            ([0.2, -1.0 - e], [1.0 - e, -0.2]), // bottom → right (about c)
            ([1.0 + e, -0.5], [0.5, -1.0 + e]), // right → bottom
            ([0.1, 0.2], [0.1, 0.2]),           // inside: unchanged
        ];
        for (p, q) in cases {
            let got = v(&fold(&uv_tensor(&[p], Device::Cpu)));
            assert!(
                (got[0] - q[0]).abs() < 1e-6 && (got[1] - q[1]).abs() < 1e-6,
                "{p:?} → {got:?}, expected {q:?}"
            );
        }
    }

    /// Central-difference Jacobian of h against autograd.
    #[test]
    fn finite_difference_jacobian_matches_autograd() {
        let h = MapH::new(
            &DistilSettings {
                width: 16,
                blocks: 2,
                ..Default::default()
            },
            Device::Cpu,
        );
        // Deterministic, non-trivial weights (no global RNG: tests run side by side).
        tch::no_grad(|| {
            let mut vars: Vec<(String, Tensor)> = h.vs.variables().into_iter().collect();
            vars.sort_by(|a, b| a.0.cmp(&b.0));
            for (k, (_, mut t)) in vars.into_iter().enumerate() {
                let n = t.numel() as i64;
                let w = ((Tensor::arange(n, (Kind::Float, Device::Cpu)) * 0.7 + k as f64).sin()
                    * 0.3)
                    .reshape(t.size());
                t.copy_(&w);
            }
        });
        let u = uv_tensor(&[[0.1, -0.4], [0.7, 0.2]], Device::Cpu).set_requires_grad(true);
        let exact = v(&batch_jacobian(&h.raw(&u), &u).expect("jacobian"));
        let fd = v(&jacobian_fd(&h, &u.detach()));
        // Central differences at step 1e-3 in f32: round-off ~1e-4, truncation ~1e-6 times the third derivative.
        for (a, b) in exact.iter().zip(&fd) {
            assert!(
                (a - b).abs() < 2e-3 * a.abs().max(1.0),
                "autograd {exact:?} vs differences {fd:?}"
            );
        }
    }
}

#[cfg(test)]
mod fit_tests {
    use super::*;
    use crate::surface::PlSurface;

    /// On the flat square (f_B(u) = (u, 0)), matches that ask for a smooth displacement are fitted.
    #[test]
    fn fits_a_smooth_displacement_on_the_flat_square() {
        let uv = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];
        let pos = uv.map(|u| [u[0], u[1], 0.0]);
        let faces = [[0u32, 1, 2], [0, 2, 3]];
        let surf = PlSurface::new(&uv, &pos, &faces, Device::Cpu).expect("surface");
        let locate = |u: &[[f32; 2]]| -> Vec<i64> {
            u.iter().map(|p| if p[0] >= p[1] { 0 } else { 1 }).collect()
        };
        let mut rng = 1u64;
        let mut next =
            || ((lcg_next(&mut rng) >> 11) as f64 / (1u64 << 53) as f64) as f32 * 1.6 - 0.8;
        let pts: Vec<[f32; 2]> = (0..2000).map(|_| [next(), next()]).collect();
        let target = |p: [f32; 2]| {
            [
                p[0] + 0.1 * (1.0 - p[0] * p[0]) * (1.0 - p[1] * p[1]),
                p[1],
                0.0,
            ]
        };
        let problem = MapProblem {
            surface_b: &surf,
            locate_b: &locate,
            jac_a: surf.all_jacobians(),
            tri_uv_a: faces
                .iter()
                .map(|f| f.map(|v| [uv[v as usize][0] as f32, uv[v as usize][1] as f32]))
                .collect(),
            tri_area_a: vec![2.0, 2.0],
            match_uv_a: pts.clone(),
            match_q_b: pts.iter().map(|&p| target(p)).collect(),
            seam_a: vec![],
        };
        let s = DistilSettings {
            iterations: 400,
            filter_at: vec![],
            ..Default::default()
        };
        let (h, r) = distil(&problem, &s, &mut |_, _| {}).expect("distil");
        let start: f64 = pts
            .iter()
            .map(|&p| (target(p)[0] - p[0]).abs() as f64)
            .sum::<f64>()
            / pts.len() as f64;
        assert!(
            r.final_match_error < start / 5.0,
            "match error {} from {start}",
            r.final_match_error
        );
        let m = h.map(&[[0.0, 0.0]]).expect("map");
        assert!(
            (m[0][0] - 0.1).abs() < 0.02 && m[0][1].abs() < 0.02,
            "h(0) = {:?}",
            m[0]
        );
    }
}
