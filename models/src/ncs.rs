//! Neural Convolutional Surfaces (thesis ch. 5): a surface as a coarse MLP on a global square
//! parametrization plus convolutional detail on overlapping patches.
//!
//! g(q) = g_c(q) + s · F(q) · Σ_i w_i(q) h(f_ν(Ω_i)|_{l_i(q)}) / Σ_i w_i(q)   (eqs. 5.1–5.3)
//!
//! - g_c: a Softplus MLP 2 → 128 → 64 → 3 on the global UV q (low capacity: the coarse shape).
//! - Ω_i: a code grid per patch (`channels × size × size`, zero at the start).
//! - f_ν: one CNN shared by every patch: blocks of ×2 bilinear upsampling, 3×3 conv, ReLU, 3×3 conv
//!   and a skip (`blocks` of them: size · 2^blocks pixels a side).
//! - h: a ReLU MLP `channels → width → (one residual block) → 3` on the features sampled bilinearly
//!   at the patch UV l_i(q) ∈ [−1, 1]²; its output is an offset in the frame F = [n, ∂u, n × ∂u] of
//!   the coarse surface (eq. 5.5, J by central differences), blended over the patches with
//!   w_i = 1 − max(|u|, |v|). What is blended is each patch's whole point g_c(x_i) + s F(x_i) h_i
//!   at the point's global UV x_i *in that patch's chart*: where charts reach across a side of the
//!   square, x_i is the point's copy on the far side (the plane the square's copies tile), where
//!   g_c continues smoothly, so each patch is one smooth function across a seam and the blend at
//!   a side point and at its partner is the same sum (the caller gives the copies: `PatchHit::at`).
//! - s: the detail scale (1 for a fit; `semmap ncs edit` changes it): 0 is the coarse surface.
//!
//! Training (eqs. 5.6, 5.7): squared error to the true point, each sample through the patch it was
//! drawn in; λ from 1 to 0 over the warm-up on a cosine, L = (1 − λ) L_joint + λ L_coarse; the
//! coarse learning rate falls to 0 over the warm-up on the same cosine while the fine one rises to
//! its peak, which then decays on a cosine to the end.
//!
//! Plain arrays in and out; the geometry (patches, samples, decoding grids) is the caller's.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::nn::{Module, OptimizerConfig};
use tch::{nn, Device, Kind, Tensor};

use crate::surface::uv_tensor;
use crate::ModelError;

/// Sizes of an NCS model.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NcsConfig {
    pub patches: i64,
    /// Channels of the code grids, the CNN and the fine MLP's input.
    pub channels: i64,
    /// Side of each patch's code grid.
    pub code_size: i64,
    /// CNN blocks (each doubles the side).
    pub blocks: usize,
    /// Widths of the coarse MLP's two hidden layers.
    pub coarse: [i64; 2],
    /// Fourier features of the coarse MLP's input: sin/cos(2^k π q) for k < this (0: q alone);
    /// with `coarse_orbifold`, the invariant features up to frequency 2^this · π/2.
    pub coarse_frequencies: usize,
    /// The coarse MLP's inputs are invariant under the quarter turns that pair the square's sides
    /// ([`orbifold_features`]): the coarse surface is one continuous function on the sphere the
    /// square's layout folds into, across the seams and past the sides. Files written before the
    /// key existed have plain Fourier features (false).
    #[serde(default)]
    pub coarse_orbifold: bool,
    /// Width of the fine MLP.
    pub fine: i64,
}

impl NcsConfig {
    /// The thesis' sizes (App. C) for `patches` patches: codes 8 × 4 × 4, five blocks (4 → 128
    /// pixels), coarse 2 → 128 → 64 → 3, fine 8 → 16 → 16 → 3.
    pub fn thesis(patches: i64) -> Self {
        NcsConfig {
            patches,
            channels: 8,
            code_size: 4,
            blocks: 5,
            coarse: [128, 64],
            // Two octaves of Fourier features: the plain 2 → 128 → 64 → 3 MLP of the thesis
            // fits a bumpy sphere's layout to 0.13 (unit box) in 2,000 steps, with them 0.037.
            coarse_frequencies: 2,
            // Inputs invariant under the seams' quarter turns (2026-12-22): on spot's transfer
            // case the coarse surface alone misses S by 7.8e-3 instead of 11.8e-3 in the same
            // steps, the full fit 0.34 instead of 0.48 (docs/BENCHMARKS.md).
            coarse_orbifold: true,
            fine: 16,
        }
    }

    /// Inputs of the coarse MLP.
    pub fn coarse_inputs(&self) -> i64 {
        if self.coarse_orbifold {
            let k = 1i64 << self.coarse_frequencies.min(32);
            k * (k + 1)
        } else {
            2 + 4 * self.coarse_frequencies as i64
        }
    }

    /// Parameters outside the patch codes.
    pub fn shared_parameters(&self) -> i64 {
        let [a, b] = self.coarse;
        let coarse = (self.coarse_inputs() * a + a) + (a * b + b) + (b * 3 + 3);
        let c = self.channels;
        let cnn = self.blocks as i64 * 2 * (c * c * 9 + c);
        let f = self.fine;
        let fine = (c * f + f) + 2 * (f * f + f) + (f * 3 + 3);
        coarse + cnn + fine
    }

    /// Parameters of one patch's code grid.
    pub fn code_parameters(&self) -> i64 {
        self.channels * self.code_size * self.code_size
    }

    /// All trainable parameters.
    pub fn parameters(&self) -> i64 {
        self.shared_parameters() + self.patches * self.code_parameters()
    }

    /// Pixels a side of the CNN's output.
    pub fn resolution(&self) -> i64 {
        self.code_size << self.blocks
    }

    /// Sizes a model can be built from: every width at least 1, none absurd (a file's header is
    /// input: 2^40 channels must be refused before anything is allocated, and nothing below can
    /// overflow), the CNN's output per patch at most 2^25 values (the thesis': 8 × 128²).
    pub fn check(&self) -> Result<(), ModelError> {
        let within = |x: i64, lo: i64, hi: i64| (lo..=hi).contains(&x);
        let ok = within(self.patches, 0, 10_000_000)
            && within(self.channels, 1, 1024)
            && within(self.code_size, 1, 1024)
            && self.blocks <= 10
            && self.coarse.iter().all(|&w| within(w, 1, 65_536))
            && self.coarse_frequencies <= if self.coarse_orbifold { 6 } else { 32 }
            && within(self.fine, 1, 65_536)
            && self.resolution() <= 4096
            && self.channels * self.resolution() * self.resolution() <= 1 << 25;
        if ok {
            Ok(())
        } else {
            Err(ModelError::Shape(format!(
                "NCS sizes out of range: {self:?} (patches 0–10^7, channels and code side 1–1024, \
                 at most 10 blocks, MLP widths 1–65536, at most 32 frequencies, CNN output at most \
                 4096 pixels a side and 2^25 values a patch)"
            )))
        }
    }
}

/// Schedule of a fit.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NcsSettings {
    /// Steps of the coarse MLP alone first (cheap: no CNN), on `coarse_batch` samples each.
    pub coarse_iterations: usize,
    pub coarse_batch: i64,
    /// Joint steps (the hand-over and the fine fit).
    pub iterations: usize,
    /// Share of the iterations in the warm-up (λ: 1 → 0; coarse learning rate → 0).
    pub warmup: f64,
    /// Peak learning rates (Adam) of the coarse MLP and of the fine branch (codes, CNN, MLP).
    pub lr_coarse: f64,
    pub lr_fine: f64,
    /// Patches a step, and samples drawn in each.
    pub batch_patches: i64,
    pub batch_points: i64,
    pub seed: u64,
}

impl Default for NcsSettings {
    fn default() -> Self {
        NcsSettings {
            coarse_iterations: 3000,
            coarse_batch: 4096,
            iterations: 4000,
            warmup: 0.1,
            lr_coarse: 5e-4,
            lr_fine: 1e-3,
            batch_patches: 16,
            batch_points: 128,
            seed: 0,
        }
    }
}

/// Training samples as plain arrays, `per_patch` of them for each patch in patch order: the
/// patch's UV (in [−1, 1]²), the global UV in the patch's chart (past the square's sides where the
/// chart reaches across them) and the true 3D point.
#[derive(Clone, Debug, Default)]
pub struct NcsData {
    pub per_patch: usize,
    pub patch_uv: Vec<[f32; 2]>,
    pub global_uv: Vec<[f32; 2]>,
    pub target: Vec<[f32; 3]>,
}

/// How a fit went.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct NcsFitReport {
    pub iterations: usize,
    pub seconds: f64,
    pub parameters: i64,
    /// (iteration, joint squared error, coarse squared error) of the batch, every 100 iterations.
    pub losses: Vec<(usize, f64, f64)>,
}

/// Named weight arrays: (name, shape, values row major).
pub type NamedWeights = Vec<(String, Vec<i64>, Vec<f32>)>;

/// One point to decode through one patch: the point's index, the patch, the patch UV there, the
/// blend weight (1 − max(|u|, |v|)) and the point's global UV in the patch's chart (the point
/// itself, or its copy across a side of the square).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PatchHit {
    pub point: u32,
    pub patch: u32,
    pub uv: [f32; 2],
    pub weight: f32,
    pub at: [f32; 2],
}

#[derive(Debug)]
struct Coarse {
    l1: nn::Linear,
    l2: nn::Linear,
    l3: nn::Linear,
    frequencies: usize,
    /// [`orbifold_features`]' centre a and frequency matrix, when the inputs are invariant (made
    /// once, not at every forward pass).
    orbifold: Option<(Tensor, Tensor)>,
}

/// The frequency matrix of [`orbifold_features`] up to `k`: `[2, 2F]`, F = k (k + 1), the columns
/// m and R m for every m = (i, j), 1 ≤ i ≤ k, 0 ≤ j ≤ k (one m of each orbit of the quarter turn R).
fn orbifold_frequencies(k: i64) -> Tensor {
    let mut cols: Vec<[f32; 2]> = Vec::new();
    for i in 1..=k {
        for j in 0..=k {
            cols.push([i as f32, j as f32]);
            cols.push([-(j as f32), i as f32]);
        }
    }
    let f = cols.len() as i64;
    Tensor::from_slice(cols.as_flattened())
        .reshape([f, 2])
        .transpose(0, 1)
        .contiguous()
}

/// The centre a = (−1, 1) of [`orbifold_features`]' turn, as a tensor on `device`.
fn orbifold_centre(device: Device) -> Tensor {
    Tensor::from_slice(&[-1.0f32, 1.0]).to_device(device)
}

/// Features of q invariant under the group the square's seams generate (the quarter turn R about
/// a = (−1, 1) and the translations by 4ℤ², which give the turn about c = (1, −1) and the half
/// turn about the root): half the sum over the four turns of cos(π/2 · Rᵏm · (q − a)), that is
/// cos(π/2 m·u) + cos(π/2 (Rm)·u), u = q − a (the sines cancel: R² = −1), for the frequencies of
/// [`orbifold_frequencies`]; `a` from [`orbifold_centre`].
fn orbifold_features(q: &Tensor, a: &Tensor, freq: &Tensor) -> Tensor {
    let ang = (q - a).matmul(freq) * std::f64::consts::FRAC_PI_2;
    let n = q.size()[0];
    ang.cos()
        .reshape([n, -1, 2])
        .sum_dim_intlist(2, false, Kind::Float)
}

impl Module for Coarse {
    fn forward(&self, q: &Tensor) -> Tensor {
        let x = match &self.orbifold {
            Some((a, freq)) => orbifold_features(q, a, freq),
            None => crate::fourier_features(q, self.frequencies),
        };
        self.l3
            .forward(&self.l2.forward(&self.l1.forward(&x).softplus()).softplus())
    }
}

#[derive(Debug)]
struct Block {
    a: nn::Conv2D,
    b: nn::Conv2D,
}

#[derive(Debug)]
struct Fine {
    first: nn::Linear,
    ra: nn::Linear,
    rb: nn::Linear,
    last: nn::Linear,
}

impl Module for Fine {
    fn forward(&self, x: &Tensor) -> Tensor {
        let h = self.first.forward(x).relu();
        let r = self.rb.forward(&self.ra.forward(&h).relu());
        self.last.forward(&(h + r).relu())
    }
}

/// A Neural Convolutional Surface.
pub struct Ncs {
    vs: nn::VarStore,
    coarse: Coarse,
    codes: Tensor,
    cnn: Vec<Block>,
    fine: Fine,
    config: NcsConfig,
    /// Scale of the fine offsets at decoding (1: as fitted; 0: the coarse surface).
    pub detail_scale: f64,
}

impl Ncs {
    /// A fresh model: libtorch's generator seeded with `seed` under the crate's init lock.
    pub fn new(config: NcsConfig, seed: u64, device: Device) -> Result<Self, ModelError> {
        config.check()?;
        Ok(crate::seeded_init(seed, || Self::build(config, device)))
    }

    fn build(config: NcsConfig, device: Device) -> Self {
        let vs = nn::VarStore::new(device);
        let root = vs.root();
        let cp = root.set_group(0);
        // The last coarse layer starts small: the surface starts near the origin (the centre of
        // the unit box) instead of a few units away.
        let small = nn::LinearConfig {
            ws_init: nn::Init::Uniform {
                lo: -1e-3,
                up: 1e-3,
            },
            bs_init: Some(nn::Init::Const(0.0)),
            bias: true,
        };
        let c = &cp / "coarse";
        let [a, b] = config.coarse;
        let coarse = Coarse {
            l1: nn::linear(&c / "l1", config.coarse_inputs(), a, Default::default()),
            l2: nn::linear(&c / "l2", a, b, Default::default()),
            l3: nn::linear(&c / "l3", b, 3, small),
            frequencies: config.coarse_frequencies,
            orbifold: config.coarse_orbifold.then(|| {
                (
                    orbifold_centre(device),
                    orbifold_frequencies(1 << config.coarse_frequencies).to_device(device),
                )
            }),
        };
        let fp = root.set_group(1);
        let ch = config.channels;
        let codes = (&fp / "codes").zeros(
            "grid",
            &[config.patches, ch, config.code_size, config.code_size],
        );
        let conv = nn::ConvConfig {
            padding: 1,
            ..Default::default()
        };
        let cnn = (0..config.blocks)
            .map(|i| {
                let p = &fp / "cnn" / i;
                Block {
                    a: nn::conv2d(&p / "a", ch, ch, 3, conv),
                    b: nn::conv2d(&p / "b", ch, ch, 3, conv),
                }
            })
            .collect();
        let f = &fp / "fine";
        let w = config.fine;
        let zero = nn::LinearConfig {
            ws_init: nn::Init::Const(0.0),
            bs_init: Some(nn::Init::Const(0.0)),
            bias: true,
        };
        let fine = Fine {
            first: nn::linear(&f / "first", ch, w, Default::default()),
            ra: nn::linear(&f / "ra", w, w, Default::default()),
            rb: nn::linear(&f / "rb", w, w, Default::default()),
            // The offsets start at zero: the fit starts from the coarse surface alone.
            last: nn::linear(&f / "last", w, 3, zero),
        };
        Ncs {
            vs,
            coarse,
            codes,
            cnn,
            fine,
            config,
            detail_scale: 1.0,
        }
    }

    pub fn config(&self) -> &NcsConfig {
        &self.config
    }

    pub fn device(&self) -> Device {
        self.vs.device()
    }

    /// Trainable parameters (counted from the tensors).
    pub fn parameters(&self) -> i64 {
        crate::trainable_parameters(&self.vs)
    }

    /// The coarse point and the unit frame [n, t, n × t] at `q` `[N, 2]`: `[N, 3]`, `[N, 3, 3]`
    /// (columns n, t, b).
    fn coarse_frame(&self, q: &Tensor) -> (Tensor, Tensor) {
        let p = self.coarse.forward(q);
        let j = crate::central_jacobian(|x| self.coarse.forward(x), q);
        let ju = j.select(2, 0);
        let jv = j.select(2, 1);
        let unit = |v: Tensor| {
            let l = v
                .norm_scalaropt_dim(2.0, [1].as_slice(), true)
                .clamp_min(1e-9);
            v / l
        };
        let n = unit(ju.cross(&jv, 1));
        let t = unit(ju);
        let b = n.cross(&t, 1);
        (p, Tensor::stack(&[n, t, b], 2))
    }

    /// The CNN's output for patches `idx` `[B]`: `[B, C, R, R]`.
    fn features(&self, idx: &Tensor) -> Tensor {
        let mut x = self.codes.index_select(0, idx);
        for blk in &self.cnn {
            let s = x.size();
            let up = x.upsample_bilinear2d([s[2] * 2, s[3] * 2], false, None, None);
            let r = blk.b.forward(&blk.a.forward(&up).relu());
            x = up + r;
        }
        x
    }

    /// Fine offsets (frame coordinates) `[B, K, 3]` at patch UVs `[B, K, 2]` of the feature maps
    /// `[B, C, R, R]`.
    fn offsets(&self, feat: &Tensor, uv: &Tensor) -> Tensor {
        let (b, k) = (uv.size()[0], uv.size()[1]);
        // grid_sample: x along the width (u), y along the height (v); bilinear, border, pixel
        // centres (align_corners false) as the upsampling uses.
        let s = feat.grid_sampler(&uv.unsqueeze(1), 0, 1, false); // [B, C, 1, K]
        let x = s.squeeze_dim(2).permute([0, 2, 1]).reshape([b * k, -1]);
        self.fine.forward(&x).reshape([b, k, 3])
    }

    /// Fit to `data`. Deterministic per seed on CPU with a fixed thread count. `progress(iteration,
    /// joint error)` every 25 steps.
    pub fn fit(
        &mut self,
        data: &NcsData,
        s: &NcsSettings,
        progress: &mut dyn FnMut(usize, f64),
    ) -> Result<NcsFitReport, ModelError> {
        let t0 = std::time::Instant::now();
        let k = data.per_patch;
        let p = self.config.patches as usize;
        // Without patches (the plain MLP surface) the samples are any number, drawn anywhere.
        let n_samples = if p == 0 { data.global_uv.len() } else { p * k };
        if k == 0
            || n_samples == 0
            || data.patch_uv.len() != n_samples
            || data.global_uv.len() != n_samples
            || data.target.len() != n_samples
        {
            return Err(ModelError::Shape(format!(
                "NCS data: {} patch UVs, {} global UVs, {} targets for {p} patches × {k}",
                data.patch_uv.len(),
                data.global_uv.len(),
                data.target.len()
            )));
        }
        let dev = self.device();
        let patch_uv = uv_tensor(&data.patch_uv, dev);
        let global_uv = uv_tensor(&data.global_uv, dev);
        let target = Tensor::from_slice(data.target.as_flattened())
            .reshape([-1, 3])
            .to_device(dev);
        let mut rng = ChaCha8Rng::seed_from_u64(s.seed);
        let mut losses = Vec::new();
        // The coarse MLP alone: the thesis' long warm-up, at the cost of an MLP step.
        if s.coarse_iterations > 0 {
            let mut opt = nn::Adam::default().build(&self.vs, s.lr_coarse)?;
            opt.set_lr_group(1, 0.0);
            let n = n_samples as i64;
            let cb = s.coarse_batch.max(1);
            let mut rows = vec![0i64; cb as usize];
            for it in 0..s.coarse_iterations {
                let t = it as f64 / s.coarse_iterations as f64;
                opt.set_lr_group(
                    0,
                    s.lr_coarse * 0.5 * (1.0 + (std::f64::consts::PI * t).cos()).max(0.02),
                );
                for r in rows.iter_mut() {
                    *r = rng.random_range(0..n);
                }
                let r = Tensor::from_slice(&rows).to_device(dev);
                let loss = (self.coarse.forward(&global_uv.index_select(0, &r))
                    - target.index_select(0, &r))
                .square()
                .sum_dim_intlist(1, false, Kind::Float)
                .mean(Kind::Float);
                opt.backward_step(&loss);
                if it % 100 == 0 {
                    let l = loss.double_value(&[]);
                    losses.push((it, l, l));
                    progress(it, l);
                }
            }
        }
        if p == 0 {
            return Ok(NcsFitReport {
                iterations: s.coarse_iterations,
                seconds: t0.elapsed().as_secs_f64(),
                parameters: self.parameters(),
                losses,
            });
        }
        let mut opt = nn::Adam::default().build(&self.vs, s.lr_fine)?;
        let bp = s.batch_patches.clamp(1, p as i64);
        let bk = s.batch_points.max(1);
        let warm = ((s.iterations as f64 * s.warmup).round() as usize).max(1);
        let mut pick = vec![0i64; bp as usize];
        let mut rows = vec![0i64; (bp * bk) as usize];
        for it in 0..s.iterations {
            // Schedule: c falls 1 → 0 over the warm-up on a cosine.
            let c = if it < warm {
                0.5 * (1.0 + (std::f64::consts::PI * it as f64 / warm as f64).cos())
            } else {
                0.0
            };
            let lambda = c;
            // The coarse MLP comes pretrained: it moves at a tenth of its rate, down to 0.
            let lr_c = 0.1 * s.lr_coarse * c;
            let lr_f = if it < warm {
                s.lr_fine * (1.0 - c)
            } else {
                let t = (it - warm) as f64 / (s.iterations - warm).max(1) as f64;
                s.lr_fine * 0.5 * (1.0 + (std::f64::consts::PI * t).cos())
            };
            opt.set_lr_group(0, lr_c);
            opt.set_lr_group(1, lr_f);
            for (i, slot) in pick.iter_mut().enumerate() {
                // Distinct patches where there are enough (a shuffled window), else with repeats.
                *slot = if (bp as usize) < p {
                    rng.random_range(0..p) as i64
                } else {
                    i as i64
                };
            }
            for (i, &pt) in pick.iter().enumerate() {
                for j in 0..bk as usize {
                    rows[i * bk as usize + j] = pt * k as i64 + rng.random_range(0..k) as i64;
                }
            }
            let idx = Tensor::from_slice(&pick).to_device(dev);
            let r = Tensor::from_slice(&rows).to_device(dev);
            let puv = patch_uv.index_select(0, &r).reshape([bp, bk, 2]);
            let guv = global_uv.index_select(0, &r);
            let tgt = target.index_select(0, &r);
            let (pc, frame) = self.coarse_frame(&guv);
            let coarse_err = (&pc - &tgt).square().sum_dim_intlist(1, false, Kind::Float);
            let loss_c = coarse_err.mean(Kind::Float);
            let (joint, loss_j) = if lambda < 1.0 {
                let feat = self.features(&idx);
                let off = self.offsets(&feat, &puv).reshape([-1, 3, 1]);
                let pred = &pc + frame.matmul(&off).squeeze_dim(2);
                let l = (&pred - &tgt)
                    .square()
                    .sum_dim_intlist(1, false, Kind::Float)
                    .mean(Kind::Float);
                (true, l)
            } else {
                (false, loss_c.shallow_clone())
            };
            let loss = if joint {
                &loss_j * (1.0 - lambda) + &loss_c * lambda
            } else {
                loss_c.shallow_clone()
            };
            opt.backward_step(&loss);
            if it % 25 == 0 || it + 1 == s.iterations {
                let lj = loss_j.double_value(&[]);
                if !lj.is_finite() {
                    return Err(ModelError::Shape(format!(
                        "the NCS fit diverged at iteration {it} (loss {lj})"
                    )));
                }
                if it % 100 == 0 || it + 1 == s.iterations {
                    losses.push((s.coarse_iterations + it, lj, loss_c.double_value(&[])));
                }
                progress(s.coarse_iterations + it, lj);
            }
        }
        Ok(NcsFitReport {
            iterations: s.coarse_iterations + s.iterations,
            seconds: t0.elapsed().as_secs_f64(),
            parameters: self.parameters(),
            losses,
        })
    }

    /// The coarse surface at `q`.
    pub fn coarse_points(&self, q: &[[f32; 2]]) -> Result<Vec<[f32; 3]>, ModelError> {
        let _g = tch::no_grad_guard();
        let mut out = Vec::with_capacity(q.len());
        for chunk in q.chunks(65536) {
            out.extend(to_points(
                &self.coarse.forward(&uv_tensor(chunk, self.device())),
            )?);
        }
        Ok(out)
    }

    /// The surface at `q` (global UVs): over `hits`, the blend of each patch's point
    /// g_c(at) + s F(at) h(uv) with s = `detail_scale` (a point without hits gets the coarse
    /// surface at q). Hits at the point itself (`at` = q) share its coarse point and frame, so
    /// that only the hits across a side pay for a coarse evaluation of their own.
    pub fn decode(&self, q: &[[f32; 2]], hits: &[PatchHit]) -> Result<Vec<[f32; 3]>, ModelError> {
        let _g = tch::no_grad_guard();
        let dev = self.device();
        let n = q.len();
        let p = self.config.patches as usize;
        let mut by_patch: Vec<Vec<usize>> = vec![Vec::new(); p];
        for (h, hit) in hits.iter().enumerate() {
            let (pt, pa) = (hit.point as usize, hit.patch as usize);
            if pt >= n || pa >= p {
                return Err(ModelError::Shape(format!(
                    "patch hit {h}: point {pt} of {n}, patch {pa} of {p}"
                )));
            }
            by_patch[pa].push(h);
        }
        // Each hit's fine offset (frame coordinates).
        let mut off = vec![[0f32; 3]; hits.len()];
        if self.detail_scale != 0.0 {
            for chunk in (0..p).collect::<Vec<_>>().chunks(32) {
                let ids: Vec<i64> = chunk.iter().map(|&i| i as i64).collect();
                let feat = self.features(&Tensor::from_slice(&ids).to_device(dev));
                for (j, &pa) in chunk.iter().enumerate() {
                    let list = &by_patch[pa];
                    if list.is_empty() {
                        continue;
                    }
                    let uv: Vec<[f32; 2]> = list.iter().map(|&h| hits[h].uv).collect();
                    let o = self.offsets(
                        &feat.narrow(0, j as i64, 1),
                        &uv_tensor(&uv, dev).unsqueeze(0),
                    );
                    for (&h, o) in list.iter().zip(to_points(&o.reshape([-1, 3]))?) {
                        off[h] = o;
                    }
                }
            }
        }
        let s = self.detail_scale;
        // Per point: the weighted offsets of its own hits (frame coordinates) and their weight;
        // the weighted whole points of the hits across a side, and all the weight.
        let mut own = vec![([0f64; 3], 0f64); n];
        let mut across = vec![[0f64; 3]; n];
        let mut wsum = vec![0f64; n];
        let mut far: Vec<usize> = Vec::new();
        for (h, hit) in hits.iter().enumerate() {
            let (pt, w) = (hit.point as usize, hit.weight.max(0.0) as f64);
            wsum[pt] += w;
            if hit.at == q[pt] {
                let a = &mut own[pt];
                for c in 0..3 {
                    a.0[c] += w * off[h][c] as f64;
                }
                a.1 += w;
            } else {
                far.push(h);
            }
        }
        for chunk in far.chunks(65536) {
            let at: Vec<[f32; 2]> = chunk.iter().map(|&h| hits[h].at).collect();
            let o: Vec<f32> = chunk
                .iter()
                .flat_map(|&h| off[h].map(|x| (x as f64 * s) as f32))
                .collect();
            let (pc, frame) = self.coarse_frame(&uv_tensor(&at, dev));
            let o = Tensor::from_slice(&o).reshape([-1, 3, 1]).to_device(dev);
            let pts = to_points(&(pc + frame.matmul(&o).squeeze_dim(2)))?;
            for (&h, x) in chunk.iter().zip(pts) {
                let hit = hits[h];
                let w = hit.weight.max(0.0) as f64;
                let a = &mut across[hit.point as usize];
                for c in 0..3 {
                    a[c] += w * x[c] as f64;
                }
            }
        }
        let own_off: Vec<f32> = own
            .iter()
            .flat_map(|(a, w)| {
                let k = if *w > 0.0 { s / w } else { 0.0 };
                a.map(|x| (x * k) as f32)
            })
            .collect();
        let mut out = Vec::with_capacity(n);
        for (qc, oc) in q.chunks(65536).zip(own_off.chunks(65536 * 3)) {
            let t = uv_tensor(qc, dev);
            let o = Tensor::from_slice(oc).reshape([-1, 3, 1]).to_device(dev);
            let (pc, frame) = self.coarse_frame(&t);
            out.extend(to_points(&(pc + frame.matmul(&o).squeeze_dim(2)))?);
        }
        // Blend in the hits across a side: (W_own · own point + Σ w · far point) / W.
        for (i, x) in out.iter_mut().enumerate() {
            let (wo, w) = (own[i].1, wsum[i]);
            if w > wo && w > 0.0 {
                for c in 0..3 {
                    x[c] = ((wo * x[c] as f64 + across[i][c]) / w) as f32;
                }
            }
        }
        Ok(out)
    }

    /// The weights as named f32 arrays (names sorted), for a file.
    pub fn export(&self) -> Result<NamedWeights, ModelError> {
        let mut vars: Vec<(String, Tensor)> = self.vs.variables().into_iter().collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        vars.into_iter()
            .map(|(name, t)| {
                let shape = t.size();
                let v = Vec::<f32>::try_from(
                    t.to_device(Device::Cpu)
                        .to_kind(Kind::Float)
                        .contiguous()
                        .reshape([-1]),
                )?;
                Ok((name, shape, v))
            })
            .collect()
    }

    /// A model of `config` with these weights (every variable exactly once, shapes checked).
    pub fn import(
        config: NcsConfig,
        weights: &[(String, Vec<i64>, Vec<f32>)],
        device: Device,
    ) -> Result<Self, ModelError> {
        let mut m = Self::new(config, 0, device)?;
        m.load_weights(weights, |_| true)?;
        Ok(m)
    }

    /// Copy the named weights that `take(name)` accepts into this model; every accepted name of
    /// this model must be present with its shape.
    fn load_weights(
        &mut self,
        weights: &[(String, Vec<i64>, Vec<f32>)],
        take: impl Fn(&str) -> bool,
    ) -> Result<(), ModelError> {
        let vars = self.vs.variables();
        let mut seen = 0;
        for (name, shape, data) in weights {
            if !take(name) {
                continue;
            }
            let Some(v) = vars.get(name) else {
                return Err(ModelError::Shape(format!("unknown weight {name:?}")));
            };
            if v.size() != *shape || shape.iter().product::<i64>() != data.len() as i64 {
                return Err(ModelError::Shape(format!(
                    "weight {name:?}: shape {shape:?} with {} values, the model has {:?}",
                    data.len(),
                    v.size()
                )));
            }
            let src = Tensor::from_slice(data)
                .reshape(shape.as_slice())
                .to_device(self.device());
            let _g = tch::no_grad_guard();
            let mut v = v.shallow_clone();
            v.copy_(&src);
            seen += 1;
        }
        let want = vars.keys().filter(|n| take(n)).count();
        if seen != want {
            return Err(ModelError::Shape(format!(
                "{seen} of the model's {want} weights given"
            )));
        }
        Ok(())
    }

    /// Detail transfer (thesis §5.3.5): this model's coarse MLP replaced by `other`'s, so that
    /// this model's detail rides on `other`'s coarse shape.
    pub fn take_coarse_from(&mut self, other: &Ncs) -> Result<(), ModelError> {
        let w: Vec<_> = other
            .export()?
            .into_iter()
            .filter(|(n, _, _)| n.starts_with("coarse."))
            .collect();
        self.load_weights(&w, |n| n.starts_with("coarse."))
    }
}

fn to_points(t: &Tensor) -> Result<Vec<[f32; 3]>, ModelError> {
    let v = Vec::<f32>::try_from(t.to_device(Device::Cpu).contiguous().reshape([-1]))?;
    Ok(v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toy() -> (NcsConfig, NcsData) {
        // Two patches side by side on a bumpy height field z = 0.05 sin(12x) sin(12y) over the square.
        let config = NcsConfig {
            patches: 2,
            channels: 4,
            code_size: 4,
            blocks: 3,
            coarse: [32, 16],
            coarse_frequencies: 1,
            coarse_orbifold: false,
            fine: 16,
        };
        let mut d = NcsData {
            per_patch: 400,
            ..Default::default()
        };
        for p in 0..2 {
            for i in 0..20 {
                for j in 0..20 {
                    let (u, v) = (
                        -1.0 + 2.0 * (i as f32 + 0.5) / 20.0,
                        -1.0 + 2.0 * (j as f32 + 0.5) / 20.0,
                    );
                    // Patch p covers x in [p − 1, p] of the global square.
                    let x = (u + 1.0) / 2.0 + p as f32 - 1.0;
                    let y = v;
                    d.patch_uv.push([u, v]);
                    d.global_uv.push([x, y]);
                    d.target
                        .push([x, y, 0.05 * (12.0 * x).sin() * (12.0 * y).sin()]);
                }
            }
        }
        (config, d)
    }

    /// The orbifold features are the same at every copy of a point: turned about a or c by
    /// quarter turns, about the root (1, 1) by a half turn, moved by (4, 0) or (0, 4).
    #[test]
    fn orbifold_features_are_invariant_under_the_seams_group() {
        let freq = orbifold_frequencies(4);
        assert_eq!(freq.size(), [2, 40]);
        let pts = [[0.3f32, -0.7], [0.95, 0.99], [-0.2, 0.1], [-1.0, 0.4]];
        let turn = |p: [f32; 2], c: [f32; 2], k: u8| -> [f32; 2] {
            let mut d = [p[0] - c[0], p[1] - c[1]];
            for _ in 0..k {
                d = [-d[1], d[0]];
            }
            [d[0] + c[0], d[1] + c[1]]
        };
        let f = |p: [f32; 2]| -> Vec<f32> {
            let t = Tensor::from_slice(&p).reshape([1, 2]);
            let a = orbifold_centre(Device::Cpu);
            Vec::<f32>::try_from(orbifold_features(&t, &a, &freq).reshape([-1])).expect("features")
        };
        for p in pts {
            let base = f(p);
            assert_eq!(base.len(), 20);
            let copies = [
                turn(p, [-1.0, 1.0], 1),
                turn(p, [-1.0, 1.0], 3),
                turn(p, [1.0, -1.0], 1),
                turn(p, [1.0, -1.0], 2),
                turn(p, [1.0, 1.0], 2),
                [p[0] + 4.0, p[1]],
                [p[0], p[1] - 4.0],
            ];
            for c in copies {
                let g = f(c);
                let d = base
                    .iter()
                    .zip(&g)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f32::max);
                assert!(d < 1e-4, "{p:?} and its copy {c:?} differ by {d}");
            }
            // And not constant: another point differs.
            let other = f([p[0] * 0.5, p[1] + 0.3]);
            assert!(base.iter().zip(&other).any(|(a, b)| (a - b).abs() > 1e-2));
        }
    }

    #[test]
    fn counts_match_the_tensors() {
        let m = Ncs::new(NcsConfig::thesis(10), 0, Device::Cpu).expect("model");
        assert_eq!(m.parameters(), NcsConfig::thesis(10).parameters());
        assert_eq!(NcsConfig::thesis(1).resolution(), 128);
    }

    #[test]
    fn fine_branch_beats_the_coarse_alone_and_weights_round_trip() {
        tch::set_num_threads(1);
        let (config, d) = toy();
        let mut m = Ncs::new(config, 1, Device::Cpu).expect("model");
        let s = NcsSettings {
            coarse_iterations: 300,
            coarse_batch: 512,
            iterations: 600,
            warmup: 0.2,
            lr_coarse: 3e-3,
            lr_fine: 3e-3,
            batch_patches: 2,
            batch_points: 128,
            seed: 3,
        };
        m.fit(&d, &s, &mut |_, _| {}).expect("fit");
        let hits: Vec<PatchHit> = (0..d.global_uv.len())
            .map(|i| PatchHit {
                point: i as u32,
                patch: (i / d.per_patch) as u32,
                uv: d.patch_uv[i],
                weight: 1.0,
                at: d.global_uv[i],
            })
            .collect();
        let err = |pts: &[[f32; 3]]| {
            pts.iter()
                .zip(&d.target)
                .map(|(a, b)| (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f32>().sqrt() as f64)
                .sum::<f64>()
                / pts.len() as f64
        };
        let full = m.decode(&d.global_uv, &hits).expect("decode");
        let coarse = m.coarse_points(&d.global_uv).expect("coarse");
        let (ef, ec) = (err(&full), err(&coarse));
        assert!(ef < 0.7 * ec, "full {ef} vs coarse {ec}");
        // Decoding is deterministic; scale 0 is the coarse surface.
        assert_eq!(full, m.decode(&d.global_uv, &hits).expect("again"));
        m.detail_scale = 0.0;
        let zero = m.decode(&d.global_uv, &hits).expect("zero");
        assert!(err(&zero) > 0.99 * ec && err(&zero) < 1.01 * ec);
        m.detail_scale = 1.0;
        // Export and import give the same surface.
        let w = m.export().expect("export");
        let back = Ncs::import(config, &w, Device::Cpu).expect("import");
        assert_eq!(full, back.decode(&d.global_uv, &hits).expect("decode back"));
        // A weight of the wrong shape is refused.
        let mut bad = w.clone();
        bad[0].1 = vec![1];
        assert!(Ncs::import(config, &bad, Device::Cpu).is_err());
    }
}
