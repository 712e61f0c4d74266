//! semmap-models: neural surfaces and surface maps on libtorch (through `tch`).
//!
//! Plain arrays in and out at the crate boundary; tensors inside. CPU by default,
//! CUDA when present (`Device::cuda_if_available`), never required.

pub mod distil;
pub mod surface;

use tch::{nn, nn::Module, Device, Kind, Tensor};

/// Errors of the model layer.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    #[error("{0}")]
    Shape(String),
}

/// Seed libtorch's generators (CPU, and CUDA when present) for deterministic runs.
pub fn seed(seed: u64) {
    tch::manual_seed(seed as i64);
}

/// Use `threads` intra-op threads (0 = all cores).
pub fn set_threads(threads: usize) {
    let n = if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    };
    tch::set_num_threads(n as i32);
}

/// The compute device: CUDA when available, else CPU.
pub fn device() -> Device {
    Device::cuda_if_available()
}

/// A residual Softplus MLP `in → width → (blocks × residual) → out`, the building block of both the
/// neural surfaces (2 → 3) and the map h (2 → 2).
#[derive(Debug)]
pub struct ResMlp {
    first: nn::Linear,
    blocks: Vec<(nn::Linear, nn::Linear)>,
    last: nn::Linear,
}

/// Configuration of a [`ResMlp`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResMlpConfig {
    pub input: i64,
    pub output: i64,
    pub width: i64,
    pub blocks: usize,
    /// Zero-initialise the last layer (so a residual map starts as the identity).
    pub zero_last: bool,
}

impl ResMlp {
    pub fn new(vs: &nn::Path, c: ResMlpConfig) -> Self {
        let first = nn::linear(vs / "first", c.input, c.width, Default::default());
        let blocks = (0..c.blocks)
            .map(|i| {
                let p = vs / "blocks" / i;
                (
                    nn::linear(&p / "a", c.width, c.width, Default::default()),
                    nn::linear(&p / "b", c.width, c.width, Default::default()),
                )
            })
            .collect();
        let last_cfg = if c.zero_last {
            nn::LinearConfig {
                ws_init: nn::Init::Const(0.0),
                bs_init: Some(nn::Init::Const(0.0)),
                bias: true,
            }
        } else {
            Default::default()
        };
        let last = nn::linear(vs / "last", c.width, c.output, last_cfg);
        ResMlp {
            first,
            blocks,
            last,
        }
    }
}

impl Module for ResMlp {
    fn forward(&self, x: &Tensor) -> Tensor {
        let mut h = self.first.forward(x).softplus();
        for (a, b) in &self.blocks {
            let r = b.forward(&a.forward(&h).softplus());
            h = (r + &h).softplus();
        }
        self.last.forward(&h)
    }
}

/// Jacobian of `y = f(x)` (batch `[B, m]` from `[B, n]`) as `[B, m, n]`, built with `create_graph`
/// so that losses on it can be differentiated again. `x` must require grad.
pub fn batch_jacobian(y: &Tensor, x: &Tensor) -> Result<Tensor, ModelError> {
    let (_, m) = y.size2()?;
    let mut rows = Vec::with_capacity(m as usize);
    for i in 0..m {
        // Samples are independent, so the gradient of Σ_b y[b, i] is row i of each sample's Jacobian.
        let gi = Tensor::run_backward(&[y.narrow(1, i, 1).sum(Kind::Float)], &[x], true, true);
        rows.push(
            gi.into_iter()
                .next()
                .ok_or_else(|| ModelError::Shape("no gradient for x".into()))?,
        );
    }
    Ok(Tensor::stack(&rows, 1))
}

/// A tiny libtorch computation (trace of [[1, 2], [3, 4]]·I = 5) proving the library runs.
pub fn tch_version_probe() -> f64 {
    let a = Tensor::from_slice(&[1.0f32, 2.0, 3.0, 4.0]).reshape([2, 2]);
    a.matmul(&Tensor::eye(2, (Kind::Float, Device::Cpu)))
        .trace()
        .double_value(&[])
}
