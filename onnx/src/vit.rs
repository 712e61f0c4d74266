//! A ViT behind a model spec: which input, which outputs are patch descriptors and attention, how to
//! normalise images. The spec is checked against the ONNX graph and a probe run before any work starts.

use std::path::{Path, PathBuf};

use ndarray::Array4;
use serde::{Deserialize, Serialize};

use crate::{OnnxError, OnnxModel, TensorInfo};

/// What a ViT ONNX model provides, and how to feed it. Stored as JSON beside the model
/// (`model.onnx` → `model.json`) or passed explicitly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    /// Name of the image input, `[batch, 3, H, W]` (NCHW, RGB, float32).
    pub input: String,
    /// Only "NCHW" is supported.
    #[serde(default = "nchw")]
    pub layout: String,
    /// Patch size in pixels (14 for DinoV2, 16 or 8 for DINO v1).
    pub patch_size: usize,
    pub mean: [f32; 3],
    pub std: [f32; 3],
    /// Tokens before the patch tokens (CLS, registers) to drop.
    pub prefix_tokens: usize,
    /// Descriptor output used for matching: `[batch, prefix + N, D]`.
    pub matching_output: String,
    /// Descriptor output used for the alignment about the up axis.
    pub alignment_output: String,
    /// Attention probabilities `[batch, heads, T, T]` whose CLS row gives the saliency (optional).
    #[serde(default)]
    pub attention_output: Option<String>,
    /// Heads averaged for the saliency (empty: all).
    #[serde(default)]
    pub saliency_heads: Vec<usize>,
    /// Fixed input side, or `None` when height and width are dynamic (any multiple of the patch size).
    #[serde(default)]
    pub fixed_size: Option<usize>,
}

fn nchw() -> String {
    "NCHW".into()
}

impl ModelSpec {
    /// The spec of the default model prepared by `scripts/setup.sh` (onnx/prepare_dinov2.py).
    pub fn dinov2_default() -> Self {
        ModelSpec {
            input: "input_image".into(),
            layout: nchw(),
            patch_size: 14,
            mean: crate::IMAGENET_MEAN,
            std: crate::IMAGENET_STD,
            prefix_tokens: 1,
            matching_output: "keys9".into(),
            alignment_output: "keys11".into(),
            attention_output: Some("attn11".into()),
            saliency_heads: vec![0, 2, 4, 5],
            fixed_size: None,
        }
    }

    /// Read a JSON spec.
    pub fn load(path: &Path) -> Result<Self, OnnxError> {
        let text = std::fs::read_to_string(path).map_err(|e| OnnxError::Spec {
            path: path.to_path_buf(),
            msg: format!("cannot read: {e}"),
        })?;
        Self::parse(path, &text)
    }

    /// A JSON spec from `text` (read from `path`, for the errors), its values checked.
    pub fn parse(path: &Path, text: &str) -> Result<Self, OnnxError> {
        let spec: ModelSpec = serde_json::from_str(text).map_err(|e| OnnxError::Spec {
            path: path.to_path_buf(),
            msg: e.to_string(),
        })?;
        spec.check(path)?;
        Ok(spec)
    }

    /// The values that need no graph to check: a supported layout, a patch of 1–256 pixels, a
    /// fixed size of at least one patch and at most 4096 pixels (the probe run allocates it), a
    /// finite mean and a finite non-zero std, and counts that fit a ViT (a spec is input: a
    /// patch of 2^40 pixels must be refused before the probe allocates its image).
    pub fn check(&self, path: &Path) -> Result<(), OnnxError> {
        let bad = |msg: String| {
            Err(OnnxError::Spec {
                path: path.to_path_buf(),
                msg,
            })
        };
        if self.layout != "NCHW" {
            return bad(format!(
                "layout '{}' is not supported (only NCHW)",
                self.layout
            ));
        }
        if !(1..=256).contains(&self.patch_size) {
            return bad(format!(
                "patch_size {} is not in 1–256 pixels",
                self.patch_size
            ));
        }
        if let Some(s) = self.fixed_size {
            if s < self.patch_size || s > 4096 {
                return bad(format!(
                    "fixed_size {s} is not between the patch size ({}) and 4096 pixels",
                    self.patch_size
                ));
            }
        }
        if !self.mean.iter().all(|m| m.is_finite())
            || !self.std.iter().all(|s| s.is_finite() && *s != 0.0)
        {
            return bad(format!(
                "mean {:?} and std {:?} must be finite, std not zero",
                self.mean, self.std
            ));
        }
        if self.prefix_tokens > 1024 || self.saliency_heads.iter().any(|&h| h > 1024) {
            return bad(format!(
                "prefix_tokens {} or a saliency head of {:?} is over 1024",
                self.prefix_tokens, self.saliency_heads
            ));
        }
        Ok(())
    }

    /// The spec for `model`: `spec` if given, else `<model>.json` beside it, else the default
    /// DinoV2 spec when `model` is the default model.
    pub fn for_model(model: &Path, spec: Option<&Path>) -> Result<Self, OnnxError> {
        if let Some(s) = spec {
            return Self::load(s);
        }
        let beside = model.with_extension("json");
        if beside.exists() {
            return Self::load(&beside);
        }
        let default = crate::default_model_path().ok();
        if default.as_deref() == Some(model)
            || model.file_name().is_some_and(|n| n == "dinov2_vits14.onnx")
        {
            return Ok(Self::dinov2_default());
        }
        Err(OnnxError::Spec {
            path: beside,
            msg: format!(
                "no model spec for {}: write one (see onnx/README.md) or pass --model-spec",
                model.display()
            ),
        })
    }
}

/// Patch descriptors of one image.
#[derive(Clone, Debug, PartialEq)]
pub struct PatchFeatures {
    /// Patches per side (the grid is `grid × grid`, row-major, top row first).
    pub grid: usize,
    /// Descriptor dimension.
    pub dim: usize,
    /// `grid² × dim` descriptors, prefix tokens dropped.
    pub desc: Vec<f32>,
    /// Per-patch saliency in [0, 1] (CLS attention, min-max normalised), when the model has attention.
    pub saliency: Option<Vec<f32>>,
}

impl PatchFeatures {
    pub fn n(&self) -> usize {
        self.grid * self.grid
    }
    pub fn row(&self, i: usize) -> &[f32] {
        &self.desc[i * self.dim..(i + 1) * self.dim]
    }
}

/// Which descriptor output to take.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Purpose {
    Matching,
    Alignment,
}

/// A checked ViT: model + spec.
pub struct Vit {
    model: OnnxModel,
    spec: ModelSpec,
    path: PathBuf,
}

fn info<'a>(list: &'a [TensorInfo], name: &str) -> Option<&'a TensorInfo> {
    list.iter().find(|t| t.name == name)
}

impl Vit {
    /// Load `path` with `spec` and check that they fit: names, ranks, element types, and a probe run
    /// whose token count must match the patch grid.
    pub fn load(path: &Path, spec: ModelSpec, threads: usize) -> Result<Self, OnnxError> {
        spec.check(path)?;
        let model = OnnxModel::load(path, threads)?;
        let bad = |msg: String| OnnxError::Spec {
            path: path.to_path_buf(),
            msg,
        };
        let inp = info(model.inputs(), &spec.input).ok_or_else(|| {
            let have: Vec<&str> = model.inputs().iter().map(|t| t.name.as_str()).collect();
            bad(format!(
                "no input named '{}' (the model has {have:?})",
                spec.input
            ))
        })?;
        if inp.shape.len() != 4 || !inp.is_f32 {
            return Err(bad(format!(
                "input '{}' must be a float32 [batch, 3, H, W] tensor, found shape {:?}",
                inp.name, inp.shape
            )));
        }
        if inp.shape[1] != 3 && inp.shape[1] != -1 {
            return Err(bad(format!(
                "input '{}' has {} channels, expected 3 (RGB)",
                inp.name, inp.shape[1]
            )));
        }
        let (h, w) = (inp.shape[2], inp.shape[3]);
        match spec.fixed_size {
            Some(s) if (h != -1 && h != s as i64) || (w != -1 && w != s as i64) => {
                return Err(bad(format!(
                    "fixed_size {s} does not match the input's {h}×{w}"
                )));
            }
            None if h != -1 || w != -1 => {
                return Err(bad(format!(
                    "the input is fixed at {h}×{w}: set fixed_size in the spec"
                )));
            }
            _ => {}
        }
        let mut outs = vec![(&spec.matching_output, 3usize), (&spec.alignment_output, 3)];
        if let Some(a) = &spec.attention_output {
            outs.push((a, 4));
        }
        for (name, rank) in &outs {
            let o = info(model.outputs(), name).ok_or_else(|| {
                let have: Vec<&str> = model.outputs().iter().map(|t| t.name.as_str()).collect();
                bad(format!("no output named '{name}' (the model has {have:?})"))
            })?;
            if !o.is_f32 {
                return Err(bad(format!("output '{name}' is not float32")));
            }
            if o.shape.len() != *rank {
                return Err(bad(format!(
                    "output '{name}' has rank {} (shape {:?}), expected {rank}",
                    o.shape.len(),
                    o.shape
                )));
            }
        }
        let mut vit = Vit {
            model,
            spec,
            path: path.to_path_buf(),
        };
        // Probe: the smallest accepted size.
        let size = vit.spec.fixed_size.unwrap_or(16 * vit.spec.patch_size);
        let probe = vec![0u8; size * size * 3];
        let f = vit
            .extract(&[&probe], size, Purpose::Matching)
            .map_err(|e| bad(format!("probe run: {e}")))?;
        if f[0].grid != size / vit.spec.patch_size {
            return Err(bad("probe run returned the wrong patch grid".into()));
        }
        Ok(vit)
    }

    pub fn spec(&self) -> &ModelSpec {
        &self.spec
    }

    /// Check that images of side `size` are accepted.
    pub fn check_size(&self, size: usize) -> Result<(), OnnxError> {
        let bad = |msg: String| OnnxError::Spec {
            path: self.path.clone(),
            msg,
        };
        if let Some(s) = self.spec.fixed_size {
            if s != size {
                return Err(bad(format!(
                    "the model takes {s}×{s} images, not {size}×{size}"
                )));
            }
        }
        if !size.is_multiple_of(self.spec.patch_size) {
            return Err(bad(format!(
                "image size {size} is not a multiple of the patch size {}",
                self.spec.patch_size
            )));
        }
        Ok(())
    }

    /// Patch features of square RGB images (`size × size × 3` bytes each, row-major), one batch.
    pub fn extract(
        &mut self,
        images: &[&[u8]],
        size: usize,
        purpose: Purpose,
    ) -> Result<Vec<PatchFeatures>, OnnxError> {
        self.check_size(size)?;
        let b = images.len();
        let mut x = Array4::<f32>::zeros((b, 3, size, size));
        for (k, img) in images.iter().enumerate() {
            if img.len() != size * size * 3 {
                return Err(OnnxError::Run {
                    path: self.path.clone(),
                    msg: format!(
                        "image {k} has {} bytes, expected {}",
                        img.len(),
                        size * size * 3
                    ),
                });
            }
            for c in 0..3 {
                let (m, s) = (self.spec.mean[c], self.spec.std[c]);
                let mut plane = x.slice_mut(ndarray::s![k, c, .., ..]);
                for (i, v) in plane.iter_mut().enumerate() {
                    *v = (img[i * 3 + c] as f32 / 255.0 - m) / s;
                }
            }
        }
        let feat = match purpose {
            Purpose::Matching => self.spec.matching_output.clone(),
            Purpose::Alignment => self.spec.alignment_output.clone(),
        };
        let mut names = vec![feat.as_str()];
        let attn = self.spec.attention_output.clone();
        if let Some(a) = &attn {
            names.push(a.as_str());
        }
        let input = self.spec.input.clone();
        let outs = self.model.run(&input, x.view(), &names)?;
        let grid = size / self.spec.patch_size;
        let n = grid * grid;
        let pre = self.spec.prefix_tokens;
        let f = &outs[0];
        let bad = |msg: String| OnnxError::Spec {
            path: self.path.clone(),
            msg,
        };
        if f.shape()[0] != b || f.shape()[1] != pre + n {
            return Err(bad(format!(
                "output '{feat}' has shape {:?} for {b} images of {size}²: expected [{b}, {} (= {pre} prefix + {grid}×{grid} patches), D]",
                f.shape(),
                pre + n
            )));
        }
        let dim = f.shape()[2];
        let flat = f.as_standard_layout();
        let data = flat.as_slice().expect("standard layout");
        let mut result = Vec::with_capacity(b);
        for k in 0..b {
            let base = k * (pre + n) * dim;
            let desc = data[base + pre * dim..base + (pre + n) * dim].to_vec();
            if desc.iter().any(|v| !v.is_finite()) {
                return Err(bad(format!(
                    "output '{feat}' has NaN or infinite values for image {k}: a broken export, or \
                     inputs it does not expect (the spec's mean and std)"
                )));
            }
            let saliency = match attn.as_ref().map(|_| &outs[1]) {
                Some(a) => {
                    let sh = a.shape();
                    if sh.len() != 4 || sh[0] != b || sh[2] != pre + n || sh[3] != pre + n {
                        return Err(bad(format!(
                            "attention output has shape {sh:?}, expected [{b}, heads, {}, {}]",
                            pre + n,
                            pre + n
                        )));
                    }
                    let heads: Vec<usize> = if self.spec.saliency_heads.is_empty() {
                        (0..sh[1]).collect()
                    } else {
                        self.spec.saliency_heads.clone()
                    };
                    if let Some(&h) = heads.iter().find(|&&h| h >= sh[1]) {
                        return Err(bad(format!(
                            "saliency head {h} out of range (the model has {} heads)",
                            sh[1]
                        )));
                    }
                    let mut s = vec![0.0f32; n];
                    for &h in &heads {
                        for (j, v) in s.iter_mut().enumerate() {
                            *v += a[[k, h, 0, pre + j]];
                        }
                    }
                    if s.iter().any(|v| !v.is_finite()) {
                        return Err(bad(format!(
                            "attention output has NaN or infinite values for image {k}"
                        )));
                    }
                    let (lo, hi) = s
                        .iter()
                        .fold((f32::MAX, f32::MIN), |(l, h), &v| (l.min(v), h.max(v)));
                    let span = (hi - lo).max(f32::MIN_POSITIVE);
                    Some(s.iter().map(|v| (v - lo) / span).collect())
                }
                None => None,
            };
            result.push(PatchFeatures {
                grid,
                dim,
                desc,
                saliency,
            });
        }
        Ok(result)
    }
}
