//! semmap-onnx: run a ViT exported to ONNX through ONNX Runtime (`ort`, loaded dynamically).
//!
//! Plain arrays in (NCHW `f32` images), plain arrays out (`ndarray::ArrayD<f32>` per output name).
//! The ONNX Runtime library is the one shipped in the PyPI `onnxruntime` wheel that `scripts/setup.sh`
//! installs into the project venv; its path is found, in order, from `ORT_DYLIB_PATH`, then from the
//! path compiled in from the set-up (`SEMMAP_ORT_DYLIB`).

mod vit;

pub use vit::{ModelSpec, PatchFeatures, Purpose, Vit};

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ndarray::{ArrayD, ArrayView4};
use ort::session::Session;
use ort::value::{TensorRef, ValueType};

/// Errors of the ONNX layer.
#[derive(Debug, thiserror::Error)]
pub enum OnnxError {
    #[error(
        "ONNX Runtime library not found: set ORT_DYLIB_PATH to libonnxruntime.so.* (run scripts/setup.sh)"
    )]
    NoRuntime,
    #[error("cannot load ONNX Runtime from {path}: {msg}")]
    LoadRuntime { path: PathBuf, msg: String },
    #[error("model file {0} does not exist")]
    NoModel(PathBuf),
    #[error("{path}: {msg}")]
    Model { path: PathBuf, msg: String },
    #[error("{path}: inference failed: {msg}")]
    Run { path: PathBuf, msg: String },
    #[error("{path}: model spec: {msg}")]
    Spec { path: PathBuf, msg: String },
    #[error("no default ViT model: set SEMMAP_MODEL or pass --model (scripts/setup.sh prepares the default)")]
    NoDefaultModel,
    #[error("{0}")]
    Device(String),
}

/// Where ONNX Runtime runs the models.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Device {
    /// CUDA where this ONNX Runtime library has its provider (a CUDA build of onnxruntime), else
    /// the CPU; the default.
    Auto,
    Cpu,
    /// CUDA, or an error where this ONNX Runtime has no CUDA provider.
    Cuda,
}

static DEVICE: std::sync::Mutex<Device> = std::sync::Mutex::new(Device::Auto);

/// Set the device of every model loaded from now on.
pub fn set_device(d: Device) -> Result<(), OnnxError> {
    if d == Device::Cuda && !cuda_available()? {
        return Err(OnnxError::Device(format!(
            "--device cuda: the ONNX Runtime library {} has no CUDA provider (install a CUDA build of onnxruntime, e.g. the onnxruntime-gpu wheel, and point ORT_DYLIB_PATH at its libonnxruntime.so)",
            runtime_library().map_or("(none)".into(), |p| p.display().to_string())
        )));
    }
    if let Ok(mut g) = DEVICE.lock() {
        *g = d;
    }
    Ok(())
}

/// Whether this ONNX Runtime library was built with the CUDA provider (it may still fail to start
/// on a machine without a GPU or drivers; a model then runs on the CPU, with a warning).
pub fn cuda_available() -> Result<bool, OnnxError> {
    use ort::ep::ExecutionProvider;
    environment()?;
    ort::ep::CUDA::is_available().map_err(|e| OnnxError::Device(e.to_string()))
}

/// The accelerated execution providers this ONNX Runtime library has that semmap uses, by ONNX
/// Runtime's names (the CPU provider is always there): what `semmap doctor` reports.
pub fn accelerated_providers() -> Result<Vec<&'static str>, OnnxError> {
    Ok(if cuda_available()? {
        vec!["CUDAExecutionProvider"]
    } else {
        Vec::new()
    })
}

/// Whether models now load onto CUDA ([`set_device`], and the library's providers).
fn use_cuda() -> Result<bool, OnnxError> {
    let d = DEVICE.lock().map_or(Device::Auto, |g| *g);
    Ok(match d {
        Device::Cpu => false,
        Device::Cuda => true,
        Device::Auto => cuda_available()?,
    })
}

/// A path from the environment; a variable set to the empty string counts as unset (as a shell's
/// `VAR= cmd` or an unexpanded `$X` leaves it).
fn env_path(name: &str) -> Option<PathBuf> {
    std::env::var_os(name)
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
}

/// Path of the ONNX Runtime shared library, if one is configured.
pub fn runtime_library() -> Option<PathBuf> {
    env_path("ORT_DYLIB_PATH").or_else(|| option_env!("SEMMAP_ORT_DYLIB").map(PathBuf::from))
}

/// Path of the default ViT (the DinoV2-S/14 backbone prepared by `scripts/setup.sh`), if configured.
pub fn default_model_path() -> Result<PathBuf, OnnxError> {
    env_path("SEMMAP_MODEL")
        .or_else(|| option_env!("SEMMAP_DEFAULT_MODEL").map(PathBuf::from))
        .ok_or(OnnxError::NoDefaultModel)
}

static ENV: OnceLock<Result<ort::environment::Environment, String>> = OnceLock::new();

/// The process-wide ONNX Runtime environment (loads the library on first use).
fn environment() -> Result<&'static ort::environment::Environment, OnnxError> {
    let lib = runtime_library().ok_or(OnnxError::NoRuntime)?;
    let env = ENV.get_or_init(|| {
        if !lib.exists() {
            return Err(format!("{} does not exist", lib.display()));
        }
        let builder = ort::init_from(&lib).map_err(|e| e.to_string())?;
        builder
            .with_name("semmap")
            .build()
            .map_err(|e| e.to_string())
    });
    env.as_ref().map_err(|msg| OnnxError::LoadRuntime {
        path: lib,
        msg: msg.clone(),
    })
}

/// Shape and element type of one model input or output, as declared in the ONNX graph
/// (`-1` for a dynamic dimension).
#[derive(Clone, Debug, PartialEq)]
pub struct TensorInfo {
    pub name: String,
    pub shape: Vec<i64>,
    pub is_f32: bool,
}

fn tensor_info(name: &str, ty: &ValueType) -> TensorInfo {
    match ty {
        ValueType::Tensor { ty, shape, .. } => TensorInfo {
            name: name.to_string(),
            shape: shape.iter().copied().collect(),
            is_f32: *ty == ort::value::TensorElementType::Float32,
        },
        _ => TensorInfo {
            name: name.to_string(),
            shape: vec![],
            is_f32: false,
        },
    }
}

/// Seconds of loading after which a model is reported as slow.
pub const SLOW_LOAD_SECONDS: f64 = 20.0;

/// An ONNX model session with its declared inputs and outputs.
pub struct OnnxModel {
    path: PathBuf,
    session: Session,
    inputs: Vec<TensorInfo>,
    outputs: Vec<TensorInfo>,
}

impl OnnxModel {
    /// Load `path` with `threads` intra-op threads (0 = all cores).
    pub fn load(path: &Path, threads: usize) -> Result<Self, OnnxError> {
        if !path.exists() {
            return Err(OnnxError::NoModel(path.to_path_buf()));
        }
        let env = environment()?;
        let threads = if threads == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            threads
        };
        let err = |msg: String| OnnxError::Model {
            path: path.to_path_buf(),
            msg,
        };
        let t0 = std::time::Instant::now();
        let mut builder = Session::builder(env)
            .map_err(|e| err(e.to_string()))?
            .with_intra_threads(threads)
            .map_err(|e| err(e.to_string()))?;
        let cuda = use_cuda()?;
        if cuda {
            // Falls back to the CPU (with ONNX Runtime's warning) where CUDA cannot start.
            builder = builder
                .with_execution_providers([ort::ep::CUDA::default().build()])
                .map_err(|e| err(e.to_string()))?;
        }
        let session = builder
            .commit_from_file(path)
            .map_err(|e| err(e.to_string()))?;
        let inputs = session
            .inputs()
            .iter()
            .map(|o| tensor_info(o.name(), o.dtype()))
            .collect();
        let outputs = session
            .outputs()
            .iter()
            .map(|o| tensor_info(o.name(), o.dtype()))
            .collect();
        let secs = t0.elapsed().as_secs_f64();
        if secs > SLOW_LOAD_SECONDS {
            // The default ViT loads in about a second; a model that takes far longer (a huge graph,
            // a slow disk) is said before the renders wait on it.
            tracing::warn!(
                "{}: the model took {secs:.0} s to load (the default ViT takes about 1 s)",
                path.display()
            );
        }
        tracing::debug!(path = %path.display(), threads, secs, cuda, "loaded ONNX model");
        Ok(OnnxModel {
            path: path.to_path_buf(),
            session,
            inputs,
            outputs,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn inputs(&self) -> &[TensorInfo] {
        &self.inputs
    }

    pub fn outputs(&self) -> &[TensorInfo] {
        &self.outputs
    }

    /// Run the model on one NCHW batch fed to `input`; returns the requested outputs, in order.
    pub fn run(
        &mut self,
        input: &str,
        images: ArrayView4<'_, f32>,
        outputs: &[&str],
    ) -> Result<Vec<ArrayD<f32>>, OnnxError> {
        let err = |msg: String| OnnxError::Run {
            path: self.path.clone(),
            msg,
        };
        for name in outputs {
            if !self.outputs.iter().any(|o| o.name == *name) {
                let have: Vec<&str> = self.outputs.iter().map(|o| o.name.as_str()).collect();
                return Err(err(format!(
                    "no output named '{name}' (the model has {have:?})"
                )));
            }
        }
        let tensor = TensorRef::from_array_view(images).map_err(|e| err(e.to_string()))?;
        let result = self
            .session
            .run(ort::inputs![input => tensor])
            .map_err(|e| err(e.to_string()))?;
        let mut out = Vec::with_capacity(outputs.len());
        for name in outputs {
            let arr = result[*name]
                .try_extract_array::<f32>()
                .map_err(|e| err(format!("output '{name}': {e}")))?;
            out.push(arr.to_owned());
        }
        Ok(out)
    }
}

/// ImageNet normalisation constants, used by DinoV2.
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];
