//! semmap-models: neural surfaces and surface maps on libtorch (through `tch`).
//!
//! Plain arrays in and out at the crate boundary; tensors inside. CPU by default,
//! CUDA when present (`Device::cuda_if_available`), never required.

// Tensor sums stay out of place (`loss = loss + term`): `+=` on a tch Tensor is an in-place op,
// which autograd can refuse where a term needs its input again (the fold term differentiates twice).
#![allow(clippy::assign_op_pattern)]

pub mod analytic;
pub mod distil;
pub mod flat;
pub mod ncs;
pub mod neural;
pub mod surface;

/// libtorch's device type, for callers that choose one.
pub use tch::Device;
use tch::{nn, nn::Module, Kind, Tensor};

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

/// Seed libtorch's generator and build a model's weights under one lock: the generator is global,
/// so models initialised side by side (tests, a collection, a surface fitted beside a map) each get
/// exactly the weights their seed gives. Training then draws from its own seeded generator.
pub(crate) fn seeded_init<T>(seed_value: u64, init: impl FnOnce() -> T) -> T {
    static INIT: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _lock = INIT.lock().unwrap_or_else(|e| e.into_inner());
    seed(seed_value);
    init()
}

/// One step of the seeded 64-bit LCG (Knuth's MMIX constants) that drives sampling; returns the new
/// state. Sampling does not touch libtorch's global generator, so training is reproducible per seed.
pub(crate) fn lcg_next(state: &mut u64) -> u64 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    *state
}

/// The fold term (thesis eq. 3.6): exp(−det J_h) where det J_h < 0, nothing elsewhere; the mean
/// over the samples `[]`.
pub(crate) fn fold_term(det: &Tensor) -> Tensor {
    (-det.sign() * (-det).exp())
        .clamp_min(0.0)
        .mean(Kind::Float)
}

/// Use `threads` intra-op threads (0 = all cores); the environment variable `SEMMAP_TORCH_THREADS`
/// overrides it (for measuring).
pub fn set_threads(threads: usize) {
    let threads = std::env::var("SEMMAP_TORCH_THREADS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(threads);
    let n = if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    };
    tch::set_num_threads(n as i32);
}

static DEVICE: std::sync::RwLock<Option<Device>> = std::sync::RwLock::new(None);

/// The compute device: the one [`set_device`] chose, else CUDA when available, else CPU.
pub fn device() -> Device {
    DEVICE
        .read()
        .ok()
        .and_then(|d| *d)
        .unwrap_or_else(Device::cuda_if_available)
}

/// CUDA devices libtorch sees (0 with a CPU build of libtorch or no GPU).
pub fn cuda_devices() -> usize {
    if tch::Cuda::is_available() {
        tch::Cuda::device_count().max(0) as usize
    } else {
        0
    }
}

/// Choose the device for everything after (`None`: CUDA when available). Fails when CUDA is asked
/// for and libtorch sees no GPU.
pub fn set_device(d: Option<Device>) -> Result<(), ModelError> {
    if let Some(Device::Cuda(_)) = d {
        if !tch::Cuda::is_available() {
            return Err(ModelError::Shape(
                "CUDA was asked for, but libtorch sees no CUDA device (a CPU-only libtorch, or no GPU)"
                    .into(),
            ));
        }
    }
    if let Ok(mut g) = DEVICE.write() {
        *g = d;
    }
    Ok(())
}

/// The distortion a map is trained on (a flat map's, a pair map's or a map onto an analytic surface).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Energy {
    /// Symmetric Dirichlet (isometric distortion, thesis eq. 3.2).
    #[default]
    Iso,
    /// The thesis' conformal distortion (eq. 3.3): ‖tr M / ‖M‖² · M − I‖² = 2 − T² / (T² − 2P) with
    /// T = σ₁² + σ₂², P = σ₁²σ₂² (0 exactly when the map is conformal, at most 1, blind to scale).
    /// Bounded: a triangle stretched far enough stops pulling (it saturates at 1).
    Conformal,
    /// MIPS, (σ₁/σ₂ + σ₂/σ₁)/2 − 1 = T / (2√P) − 1 (0 when conformal; unbounded, so the worst
    /// stretched places pull hardest; capped at 10 a sample): the measure SLIM's conformal energy
    /// and `semmap param` report.
    Mips,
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

/// A fresh var store holding a 2 → 2 [`ResMlp`] whose last layer is zero (x + MLP(x) starts as
/// the identity): the body of every map h (pair, collection, flat, onto).
pub(crate) fn residual_map_2d(width: i64, blocks: usize, device: Device) -> (nn::VarStore, ResMlp) {
    let vs = nn::VarStore::new(device);
    let mlp = ResMlp::new(
        &vs.root(),
        ResMlpConfig {
            input: 2,
            output: 2,
            width,
            blocks,
            zero_last: true,
        },
    );
    (vs, mlp)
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

impl ResMlp {
    /// The features the last layer sees `[N, width]`.
    pub fn hidden(&self, x: &Tensor) -> Tensor {
        let mut h = self.first.forward(x).softplus();
        for (a, b) in &self.blocks {
            let r = b.forward(&a.forward(&h).softplus());
            h = (r + &h).softplus();
        }
        h
    }
}

impl ResMlp {
    /// The values at `x` `[N, in]` and, at its first `nj` rows, the Jacobians `[nj, out, in]`, by
    /// forward-mode propagation of the input's unit directions beside the values: through each
    /// layer's weights, scaled by Softplus' derivative (the logistic function) at the values'
    /// pre-activations. Exact, and differentiable in the weights with one backward pass; where
    /// central differences evaluate four shifted copies of each point, this is two matrix products
    /// a layer and no Softplus.
    pub fn forward_with_jacobian(&self, x: &Tensor, nj: i64) -> (Tensor, Tensor) {
        let din = x.size()[1];
        let act = |z: Tensor, t: Tensor| {
            let slope = z.narrow(0, 0, nj).sigmoid().unsqueeze(0);
            (z.softplus(), t * slope)
        };
        // The directions after the first layer: its weights' columns, [in, nj, width].
        let w = self.first.ws.tr();
        let width = w.size()[1];
        let t = w.unsqueeze(1).expand([din, nj, width], false);
        let (mut h, mut t) = act(self.first.forward(x), t);
        for (a, b) in &self.blocks {
            let (ha, ta) = act(a.forward(&h), t.matmul(&a.ws.tr()));
            let r = b.forward(&ha);
            let tr = ta.matmul(&b.ws.tr());
            (h, t) = act(r + &h, tr + &t);
        }
        let y = self.last.forward(&h);
        let jt = t.matmul(&self.last.ws.tr()); // [in, nj, out]
        (y, jt.permute([1, 2, 0]))
    }
}

impl Module for ResMlp {
    fn forward(&self, x: &Tensor) -> Tensor {
        self.last.forward(&self.hidden(x))
    }
}

/// Jacobian `[N, m, 2]` of a batch map `f: [N, 2] → [N, m]` at `u` by central differences (step
/// 1e-3, all four shifted batches in one evaluation). Differentiable in `f`'s weights with one backward
/// pass, where the autograd Jacobian (`create_graph`) needs a double backward.
pub fn central_jacobian(f: impl Fn(&Tensor) -> Tensor, u: &Tensor) -> Tensor {
    let e = 1e-3f32;
    let dev = u.device();
    let ex = Tensor::from_slice(&[e, 0.0]).to_device(dev);
    let ey = Tensor::from_slice(&[0.0, e]).to_device(dev);
    let n = u.size()[0];
    let y = f(&Tensor::cat(&[u + &ex, u - &ex, u + &ey, u - &ey], 0));
    let dx = (y.narrow(0, 0, n) - y.narrow(0, n, n)) / (2.0 * e as f64);
    let dy = (y.narrow(0, 2 * n, n) - y.narrow(0, 3 * n, n)) / (2.0 * e as f64);
    Tensor::stack(&[dx, dy], 2)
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

/// `u` `[N, d]` with sin/cos(2^k π u) for k < `octaves` appended (`u` itself for 0): the Fourier
/// features of the neural surfaces' and the NCS coarse MLP's input.
pub(crate) fn fourier_features(u: &Tensor, octaves: usize) -> Tensor {
    if octaves == 0 {
        return u.shallow_clone();
    }
    let mut parts = vec![u.shallow_clone()];
    for k in 0..octaves {
        let x = u * (std::f64::consts::PI * (1u64 << k) as f64);
        parts.push(x.sin());
        parts.push(x.cos());
    }
    Tensor::cat(&parts, 1)
}

/// Trainable parameters of a var store.
pub(crate) fn trainable_parameters(vs: &nn::VarStore) -> i64 {
    vs.trainable_variables()
        .iter()
        .map(|t| t.numel() as i64)
        .sum()
}

/// A tiny libtorch computation (trace of [[1, 2], [3, 4]]·I = 5) proving the library runs.
pub fn tch_version_probe() -> f64 {
    let a = Tensor::from_slice(&[1.0f32, 2.0, 3.0, 4.0]).reshape([2, 2]);
    a.matmul(&Tensor::eye(2, (Kind::Float, Device::Cpu)))
        .trace()
        .double_value(&[])
}

/// A var store's weights as bytes (libtorch's stream format): a cache entry, `DIR/map_h.pt`.
pub(crate) fn weights_to_bytes(vs: &tch::nn::VarStore) -> Result<Vec<u8>, ModelError> {
    // In name order: `VarStore::save_to_stream` writes its hash map's order, which changes from
    // run to run, so two runs of one seed gave different bytes for the same weights.
    let mut named: Vec<(String, tch::Tensor)> = vs.variables().into_iter().collect();
    named.sort_by(|a, b| a.0.cmp(&b.0));
    let mut out = Vec::new();
    tch::Tensor::save_multi_to_stream(&named, &mut out)?;
    Ok(out)
}

/// Load [`weights_to_bytes`]'s bytes into a var store of the same architecture.
pub(crate) fn weights_from_bytes(
    vs: &mut tch::nn::VarStore,
    bytes: &[u8],
) -> Result<(), ModelError> {
    vs.load_from_stream(std::io::Cursor::new(bytes))?;
    Ok(())
}
