//! Neural surfaces (thesis ch. 3): a residual Softplus MLP u ↦ f(u), square → 3D, overfitted to a
//! square parametrization's inverse. Loss on positions, normals (from f's Jacobian by central
//! differences) and seam consistency (the two copies of a cut vertex map to one point).
//!
//! Smooth where the piecewise-linear map has kinks at every edge, so its Jacobian field is what the
//! map's smoothness term is meant for; a few hundred kilobytes instead of the mesh and its layout.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::nn::{Module, OptimizerConfig};
use tch::{nn, Device, Kind, Tensor};

use crate::surface::{uv_tensor, Surface};
use crate::{ModelError, ResMlp, ResMlpConfig};

/// Optimizer of the fit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum FitOptimizer {
    Adam,
    RmsProp,
}

/// Size and schedule of a neural surface fit.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NeuralSettings {
    pub width: i64,
    pub blocks: usize,
    /// Fourier features of the input: sin/cos of 2^k·π·u for k < `frequencies` (0: u itself). The plain
    /// MLP of the thesis needs ~10⁵ steps; a few octaves reach the same fidelity far sooner.
    pub frequencies: usize,
    pub iterations: usize,
    /// Peak learning rate (cosine decay to 0).
    pub lr: f64,
    pub optimizer: FitOptimizer,
    /// Surface samples per step (area-weighted).
    pub batch: i64,
    /// Weight of the normal term (1 − cos between f's normal and the triangle's) against the squared
    /// position error (positions in the unit box).
    pub w_normal: f64,
    /// Weight of the seam term ‖f(p) − f(p′)‖² over paired boundary copies.
    pub w_seam: f64,
    pub seed: u64,
}

impl Default for NeuralSettings {
    fn default() -> Self {
        NeuralSettings {
            // 64 × 3 beat 128 × 3 at 3,000 steps on spot and dog2, 2.4× faster (docs/BENCHMARKS.md).
            width: 64,
            blocks: 3,
            frequencies: 2,
            iterations: 3000,
            lr: 3e-3,
            optimizer: FitOptimizer::Adam,
            batch: 1024,
            w_normal: 0.1,
            w_seam: 1.0,
            seed: 0,
        }
    }
}

/// What a neural surface is fitted to, as plain arrays: the layout's triangles (UV corners, 3D
/// corners), the fraction of each inside the square [−1, 1]² (empty: all of each; triangles of an
/// orbifold layout's cover reach past the square, and points are then drawn inside it only) and the
/// seam pairs (two UVs of one surface point).
pub struct FitData {
    pub tri_uv: Vec<[[f32; 2]; 3]>,
    pub tri_pos: Vec<[[f32; 3]; 3]>,
    pub inside: Vec<f32>,
    pub seams: Vec<([f32; 2], [f32; 2])>,
}

/// How the fit went. Errors are |f(u) − f_PL(u)| over a fixed seeded sample of 20,000 area-weighted
/// points, ÷ the bounding-box diagonal of the 3D data.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct FitReport {
    pub iterations: usize,
    pub seconds: f64,
    pub mean_error: f64,
    pub max_error: f64,
    /// Mean angle (degrees) between f's normal and the triangle normal on the same sample.
    pub mean_normal_degrees: f64,
    /// Largest ‖f(p) − f(p′)‖ over all seam pairs, ÷ the diagonal.
    pub seam_error: f64,
    pub parameters: i64,
    /// (iteration, loss) every 250 iterations.
    pub losses: Vec<(usize, f64)>,
}

/// A fitted neural surface.
pub struct NeuralSurface {
    vs: nn::VarStore,
    mlp: ResMlp,
    settings: NeuralSettings,
}

/// A uniform draw in [0, 1) from the fit's seeded generator.
fn uniform(rng: &mut ChaCha8Rng) -> f64 {
    rng.random::<f64>()
}

/// Area-weighted samples: (UV, position, unit normal) per point.
struct Sampler<'a> {
    data: &'a FitData,
    cdf: Vec<f64>,
    normals: Vec<[f32; 3]>,
}

impl<'a> Sampler<'a> {
    fn new(data: &'a FitData) -> Self {
        let mut cdf = Vec::with_capacity(data.tri_pos.len());
        let mut normals = Vec::with_capacity(data.tri_pos.len());
        let mut acc = 0.0;
        for (t, p) in data.tri_pos.iter().enumerate() {
            let e1 = [0, 1, 2].map(|i| (p[1][i] - p[0][i]) as f64);
            let e2 = [0, 1, 2].map(|i| (p[2][i] - p[0][i]) as f64);
            let n = [
                e1[1] * e2[2] - e1[2] * e2[1],
                e1[2] * e2[0] - e1[0] * e2[2],
                e1[0] * e2[1] - e1[1] * e2[0],
            ];
            let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            acc += 0.5 * l * data.inside.get(t).map_or(1.0, |&x| x as f64);
            cdf.push(acc);
            normals.push(n.map(|x| (x / l.max(1e-30)) as f32));
        }
        Sampler { data, cdf, normals }
    }

    fn sample(&self, n: usize, rng: &mut ChaCha8Rng) -> (Vec<[f32; 2]>, Vec<f32>, Vec<f32>) {
        let mut uv = Vec::with_capacity(n);
        let mut pos = Vec::with_capacity(3 * n);
        let mut nrm = Vec::with_capacity(3 * n);
        let total = *self.cdf.last().unwrap_or(&0.0);
        for _ in 0..n {
            let r = uniform(rng) * total;
            let t = self.cdf.partition_point(|&c| c < r).min(self.cdf.len() - 1);
            let (u, p) = (self.data.tri_uv[t], self.data.tri_pos[t]);
            let at = |b: [f64; 3]| {
                [0, 1].map(|i| (0..3).map(|k| b[k] * u[k][i] as f64).sum::<f64>() as f32)
            };
            let outside = |q: [f32; 2]| {
                !self.data.inside.is_empty() && (q[0].abs() > 1.0 + 1e-6 || q[1].abs() > 1.0 + 1e-6)
            };
            let mut b = [1.0 / 3.0; 3];
            for _ in 0..64 {
                let (mut x, mut y) = (uniform(rng), uniform(rng));
                if x + y > 1.0 {
                    (x, y) = (1.0 - x, 1.0 - y);
                }
                b = [1.0 - x - y, x, y];
                if !outside(at(b)) {
                    break;
                }
            }
            uv.push(at(b));
            for i in 0..3 {
                pos.push((0..3).map(|k| b[k] * p[k][i] as f64).sum::<f64>() as f32);
            }
            nrm.extend_from_slice(&self.normals[t]);
        }
        (uv, pos, nrm)
    }
}

impl NeuralSurface {
    /// An untrained surface with these settings (libtorch's global generator initialises it).
    pub fn new(s: &NeuralSettings, device: Device) -> Self {
        let vs = nn::VarStore::new(device);
        let input = if s.frequencies == 0 {
            2
        } else {
            2 + 4 * s.frequencies as i64
        };
        let mlp = ResMlp::new(
            &vs.root(),
            ResMlpConfig {
                input,
                output: 3,
                width: s.width,
                blocks: s.blocks,
                zero_last: false,
            },
        );
        NeuralSurface {
            vs,
            mlp,
            settings: s.clone(),
        }
    }

    pub fn settings(&self) -> &NeuralSettings {
        &self.settings
    }

    pub fn device(&self) -> Device {
        self.vs.device()
    }

    /// Trainable parameters.
    pub fn parameters(&self) -> i64 {
        crate::trainable_parameters(&self.vs)
    }

    fn encode(&self, u: &Tensor) -> Tensor {
        crate::fourier_features(u, self.settings.frequencies)
    }

    /// f at `u` `[N, 2]` → `[N, 3]`, differentiable in `u` and the weights.
    pub fn forward(&self, u: &Tensor) -> Tensor {
        self.mlp.forward(&self.encode(u))
    }

    /// J_f at `u` `[N, 3, 2]` by central differences (step 1e-3).
    pub fn jacobian_fd(&self, u: &Tensor) -> Tensor {
        crate::central_jacobian(|x| self.forward(x), u)
    }

    /// Points for plain arrays.
    pub fn points_of(&self, uv: &[[f32; 2]]) -> Result<Vec<[f32; 3]>, ModelError> {
        let _g = tch::no_grad_guard();
        let mut out = Vec::with_capacity(uv.len());
        for chunk in uv.chunks(65536) {
            let y = self
                .forward(&uv_tensor(chunk, self.device()))
                .to_device(Device::Cpu)
                .contiguous();
            let v = Vec::<f32>::try_from(y.reshape([-1]))?;
            out.extend(v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
        }
        Ok(out)
    }

    /// Fit to `data`. Deterministic per seed on CPU. `progress(iteration, loss)` every 50 steps.
    pub fn fit(
        data: &FitData,
        s: &NeuralSettings,
        device: Device,
        progress: &mut dyn FnMut(usize, f64),
    ) -> Result<(Self, FitReport), ModelError> {
        let t0 = std::time::Instant::now();
        if data.tri_uv.is_empty() || data.tri_uv.len() != data.tri_pos.len() {
            return Err(ModelError::Shape(format!(
                "{} UV triangles for {} 3D triangles",
                data.tri_uv.len(),
                data.tri_pos.len()
            )));
        }
        let mut f = crate::seeded_init(s.seed, || NeuralSurface::new(s, device));
        let mut opt = match s.optimizer {
            FitOptimizer::Adam => nn::Adam::default().build(&f.vs, s.lr)?,
            FitOptimizer::RmsProp => nn::RmsProp::default().build(&f.vs, s.lr)?,
        };
        let sampler = Sampler::new(data);
        let mut rng = ChaCha8Rng::seed_from_u64(s.seed);
        let seam_first: Vec<[f32; 2]> = data.seams.iter().map(|p| p.0).collect();
        let seam_second: Vec<[f32; 2]> = data.seams.iter().map(|p| p.1).collect();
        let mut report = FitReport {
            parameters: f.parameters(),
            ..Default::default()
        };
        for it in 0..s.iterations {
            let lr =
                s.lr * 0.5 * (1.0 + (std::f64::consts::PI * it as f64 / s.iterations as f64).cos());
            opt.set_lr(lr);
            let (uv, pos, nrm) = sampler.sample(s.batch as usize, &mut rng);
            let u = uv_tensor(&uv, device);
            let target = Tensor::from_slice(&pos).reshape([-1, 3]).to_device(device);
            let normal = Tensor::from_slice(&nrm).reshape([-1, 3]).to_device(device);
            let y = f.forward(&u);
            let mut loss = (&y - &target)
                .square()
                .sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
                .mean(Kind::Float);
            if s.w_normal > 0.0 {
                // Normals on a quarter of the batch: their central differences cost 4 evaluations.
                let k = (s.batch / 4).max(1);
                let j = f.jacobian_fd(&u.narrow(0, 0, k));
                let n = j.select(2, 0).cross(&j.select(2, 1), 1);
                let cos = (&n * normal.narrow(0, 0, k)).sum_dim_intlist(
                    [1i64].as_slice(),
                    false,
                    Kind::Float,
                ) / (n.norm_scalaropt_dim(2.0, [1], false) + 1e-12);
                loss += (-cos + 1.0).mean(Kind::Float) * s.w_normal;
            }
            if s.w_seam > 0.0 && !seam_first.is_empty() {
                let k = (s.batch as usize / 4).min(seam_first.len());
                let idx: Vec<usize> = (0..k)
                    .map(|_| {
                        (uniform(&mut rng) * seam_first.len() as f64) as usize % seam_first.len()
                    })
                    .collect();
                let a: Vec<[f32; 2]> = idx.iter().map(|&i| seam_first[i]).collect();
                let b: Vec<[f32; 2]> = idx.iter().map(|&i| seam_second[i]).collect();
                let d = f.forward(&uv_tensor(&a, device)) - f.forward(&uv_tensor(&b, device));
                loss = loss
                    + d.square()
                        .sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
                        .mean(Kind::Float)
                        * s.w_seam;
            }
            opt.zero_grad();
            loss.backward();
            opt.step();
            if it % 50 == 0 || it + 1 == s.iterations {
                let l = loss.double_value(&[]);
                if it % 250 == 0 || it + 1 == s.iterations {
                    report.losses.push((it, l));
                }
                progress(it, l);
            }
        }
        f.vs.freeze();
        report.iterations = s.iterations;
        report.seconds = t0.elapsed().as_secs_f64();
        f.evaluate(data, &mut report)?;
        Ok((f, report))
    }

    /// Fill the error fields of `report` against `data` (fixed seeded sample).
    pub fn evaluate(&self, data: &FitData, report: &mut FitReport) -> Result<(), ModelError> {
        let _g = tch::no_grad_guard();
        let dev = self.device();
        let sampler = Sampler::new(data);
        let mut rng = ChaCha8Rng::seed_from_u64(12345);
        let (uv, pos, nrm) = sampler.sample(20_000, &mut rng);
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for p in data.tri_pos.iter().flatten() {
            for i in 0..3 {
                lo[i] = lo[i].min(p[i]);
                hi[i] = hi[i].max(p[i]);
            }
        }
        let diag = (0..3)
            .map(|i| ((hi[i] - lo[i]) as f64).powi(2))
            .sum::<f64>()
            .sqrt()
            .max(1e-30);
        let u = uv_tensor(&uv, dev);
        let y = self.forward(&u).to_device(Device::Cpu).contiguous();
        let y = Vec::<f32>::try_from(y.reshape([-1]))?;
        let errs: Vec<f64> = y
            .chunks_exact(3)
            .zip(pos.chunks_exact(3))
            .map(|(a, b)| {
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
                    as f64
                    / diag
            })
            .collect();
        report.mean_error = errs.iter().sum::<f64>() / errs.len() as f64;
        report.max_error = errs.iter().copied().fold(0.0, f64::max);
        let j = self.jacobian_fd(&u);
        let n = j.select(2, 0).cross(&j.select(2, 1), 1);
        let normal = Tensor::from_slice(&nrm).reshape([-1, 3]).to_device(dev);
        let cos = ((&n * &normal).sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
            / (n.norm_scalaropt_dim(2.0, [1], false) + 1e-12))
            .clamp(-1.0, 1.0);
        report.mean_normal_degrees = cos.acos().mean(Kind::Float).double_value(&[]).to_degrees();
        if !data.seams.is_empty() {
            let a: Vec<[f32; 2]> = data.seams.iter().map(|p| p.0).collect();
            let b: Vec<[f32; 2]> = data.seams.iter().map(|p| p.1).collect();
            let d = (self.forward(&uv_tensor(&a, dev)) - self.forward(&uv_tensor(&b, dev)))
                .norm_scalaropt_dim(2.0, [1], false)
                .max()
                .double_value(&[]);
            report.seam_error = d / diag;
        }
        Ok(())
    }

    /// The weights as bytes (libtorch's format), for a cache entry.
    pub fn to_bytes(&self) -> Result<Vec<u8>, ModelError> {
        crate::weights_to_bytes(&self.vs)
    }

    /// A surface with these settings and the weights from [`Self::to_bytes`].
    pub fn from_bytes(
        bytes: &[u8],
        s: &NeuralSettings,
        device: Device,
    ) -> Result<Self, ModelError> {
        let mut f = NeuralSurface::new(s, device);
        crate::weights_from_bytes(&mut f.vs, bytes)?;
        f.vs.freeze();
        Ok(f)
    }
}

impl Surface for NeuralSurface {
    fn points(&self, u: &Tensor, _tri: &Tensor) -> Tensor {
        self.forward(u)
    }
    fn jacobians(&self, u: &Tensor, _tri: &Tensor) -> Tensor {
        self.jacobian_fd(u)
    }
    fn needs_triangles(&self) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A height field over the square, as a 16 × 16 grid of triangle pairs.
    fn height_field() -> FitData {
        let n = 16;
        let z = |u: f32, v: f32| 0.3 * (std::f32::consts::PI * u).sin() * (1.5 * v).cos();
        let at = |i: usize, j: usize| {
            let (u, v) = (
                -1.0 + 2.0 * i as f32 / n as f32,
                -1.0 + 2.0 * j as f32 / n as f32,
            );
            ([u, v], [u, v, z(u, v)])
        };
        let (mut tri_uv, mut tri_pos) = (Vec::new(), Vec::new());
        for i in 0..n {
            for j in 0..n {
                for t in [
                    [at(i, j), at(i + 1, j), at(i + 1, j + 1)],
                    [at(i, j), at(i + 1, j + 1), at(i, j + 1)],
                ] {
                    tri_uv.push(t.map(|c| c.0));
                    tri_pos.push(t.map(|c| c.1));
                }
            }
        }
        // No seams: a height field is a disk; the seam term is exercised by the CLI test on spot.
        FitData {
            tri_uv,
            tri_pos,
            inside: Vec::new(),
            seams: Vec::new(),
        }
    }

    /// The fit brings a random network onto the surface (error ÷ diagonal far below the start), is
    /// deterministic per seed, and survives the byte round trip exactly.
    #[test]
    fn fits_a_height_field_and_round_trips() {
        tch::set_num_threads(1);
        let data = height_field();
        let s = NeuralSettings {
            width: 64,
            blocks: 2,
            iterations: 600,
            batch: 512,
            ..Default::default()
        };
        let (f, rep) = NeuralSurface::fit(&data, &s, Device::Cpu, &mut |_, _| {}).expect("fit");
        let mut start = FitReport::default();
        NeuralSurface::new(&s, Device::Cpu)
            .evaluate(&data, &mut start)
            .expect("evaluate");
        assert!(
            rep.mean_error < 0.02 && rep.mean_error < start.mean_error / 20.0,
            "mean error {} (untrained {})",
            rep.mean_error,
            start.mean_error
        );
        assert!(
            rep.mean_normal_degrees < 10.0,
            "normals {}°",
            rep.mean_normal_degrees
        );
        let probe = [[0.1f32, -0.3], [0.9, 0.9], [-1.0, 0.0]];
        let g = NeuralSurface::from_bytes(&f.to_bytes().expect("bytes"), &s, Device::Cpu)
            .expect("load");
        assert_eq!(
            f.points_of(&probe).expect("f"),
            g.points_of(&probe).expect("g")
        );
        let (f2, rep2) = NeuralSurface::fit(&data, &s, Device::Cpu, &mut |_, _| {}).expect("fit");
        assert_eq!(rep.losses, rep2.losses, "same seed, same run");
        assert_eq!(
            f.points_of(&probe).expect("f"),
            f2.points_of(&probe).expect("f2")
        );
    }
}
