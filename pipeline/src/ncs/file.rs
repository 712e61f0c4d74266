//! The `.ncs` file (docs/FILES.md, "NCS files"): magic, version, a JSON header, the patch table and
//! the weights, little-endian; fp32 or fp16 weights. Read back with every length checked against
//! the file's size before anything is allocated.

use std::path::{Path, PathBuf};

use semmap_models::ncs::NcsConfig;

use super::Patch;

/// The first eight bytes of every NCS file.
pub const MAGIC: &[u8; 8] = b"SEMMAPNC";
/// The file version this build writes and reads.
pub const VERSION: u32 = 1;

#[derive(Debug, thiserror::Error)]
pub enum NcsFileError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not an NCS file (no SEMMAPNC magic)")]
    Magic { path: PathBuf },
    #[error("{path}: NCS file version {found}, this build reads version {VERSION}")]
    Version { path: PathBuf, found: u32 },
    #[error("{path}: truncated or malformed NCS file: {what}")]
    Malformed { path: PathBuf, what: String },
    #[error("{path}: the header: {source}")]
    Header {
        path: PathBuf,
        source: serde_json::Error,
    },
}

/// Weight precision in the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    Fp32,
    Fp16,
}

impl Precision {
    fn bytes(self) -> usize {
        match self {
            Precision::Fp32 => 4,
            Precision::Fp16 => 2,
        }
    }
}

/// One weight tensor's name and shape, in file order.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TensorEntry {
    pub name: String,
    pub shape: Vec<i64>,
}

/// The JSON header.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Header {
    pub format: String,
    pub config: NcsConfig,
    pub precision: Precision,
    /// Scale of the fine offsets at decoding (1 as fitted).
    pub detail_scale: f64,
    /// Input coordinates = normalized / scale + centre (the unit bounding box of the source).
    pub centre: [f64; 3],
    pub scale: f64,
    /// Cone vertices (root, a, c) of the source mesh's global parametrization.
    pub cones: [u32; 3],
    /// Whether decoding grid triangles are flipped to keep the source's orientation.
    pub flip: bool,
    /// Whether the patches reach across the square's sides (fits from 2026-12-22 on; files without
    /// the key were fitted with patches stopping at the sides, and decode so).
    #[serde(default)]
    pub wrap: bool,
    /// The pair map the global parametrization was aligned through (`ncs fit --map`): fits
    /// through one map share A's square, whatever their cones.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub aligned: Option<super::Aligned>,
    /// The source mesh: file name, vertex and face counts (for `transfer`'s alignment check).
    pub source: String,
    pub source_vertices: usize,
    pub source_faces: usize,
    pub tensors: Vec<TensorEntry>,
    /// How the fit went (free-form: the fit report).
    #[serde(default)]
    pub fit: serde_json::Value,
}

/// A whole file in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct NcsFile {
    pub header: Header,
    pub patches: Vec<Patch>,
    /// Values per tensor of `header.tensors`, as f32 (rounded to fp16 if written so).
    pub weights: Vec<Vec<f32>>,
}

impl NcsFile {
    /// The bytes of the file.
    pub fn to_bytes(&self) -> Vec<u8> {
        let head = serde_json::to_vec(&self.header).unwrap_or_default();
        let n: usize = self.weights.iter().map(Vec::len).sum();
        let mut out = Vec::with_capacity(
            16 + head.len() + 24 * self.patches.len() + n * self.header.precision.bytes(),
        );
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&VERSION.to_le_bytes());
        out.extend_from_slice(&(head.len() as u32).to_le_bytes());
        out.extend_from_slice(&head);
        out.extend_from_slice(&(self.patches.len() as u32).to_le_bytes());
        for p in &self.patches {
            for x in [
                p.centre[0],
                p.centre[1],
                p.m[0][0],
                p.m[0][1],
                p.m[1][0],
                p.m[1][1],
            ] {
                out.extend_from_slice(&(x as f32).to_le_bytes());
            }
        }
        for w in &self.weights {
            for &x in w {
                match self.header.precision {
                    Precision::Fp32 => out.extend_from_slice(&x.to_le_bytes()),
                    Precision::Fp16 => out.extend_from_slice(&half::f16::from_f32(x).to_le_bytes()),
                }
            }
        }
        out
    }

    /// Parse `bytes` (from `path`, for the errors).
    pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<Self, NcsFileError> {
        let bad = |what: String| NcsFileError::Malformed {
            path: path.to_path_buf(),
            what,
        };
        if bytes.len() < 8 || &bytes[..8] != MAGIC {
            return Err(NcsFileError::Magic {
                path: path.to_path_buf(),
            });
        }
        let mut at = 8usize;
        let mut u32_at = |what: &str| -> Result<u32, NcsFileError> {
            let b = bytes
                .get(at..at + 4)
                .ok_or_else(|| bad(format!("ends before the {what}")))?;
            at += 4;
            Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        };
        let version = u32_at("version")?;
        if version != VERSION {
            return Err(NcsFileError::Version {
                path: path.to_path_buf(),
                found: version,
            });
        }
        let hl = u32_at("header length")? as usize;
        let head = bytes
            .get(at..at.saturating_add(hl))
            .ok_or_else(|| bad(format!("header of {hl} bytes, {} left", bytes.len() - at)))?;
        at += hl;
        let header: Header =
            serde_json::from_slice(head).map_err(|source| NcsFileError::Header {
                path: path.to_path_buf(),
                source,
            })?;
        if header.format != "semmap-ncs" {
            return Err(bad(format!(
                "format {:?}, expected \"semmap-ncs\"",
                header.format
            )));
        }
        let np = {
            let b = bytes
                .get(at..at + 4)
                .ok_or_else(|| bad("ends before the patch count".into()))?;
            at += 4;
            u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize
        };
        if np as i64 != header.config.patches {
            return Err(bad(format!(
                "{np} patches in the table, the header's model has {}",
                header.config.patches
            )));
        }
        let need = np
            .checked_mul(24)
            .filter(|&n| n <= bytes.len() - at)
            .ok_or_else(|| bad(format!("a table of {np} patches does not fit the file")))?;
        let f = |i: usize| {
            let b = &bytes[i..i + 4];
            f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64
        };
        let patches: Vec<Patch> = (0..np)
            .map(|k| {
                let o = at + 24 * k;
                Patch {
                    centre: [f(o), f(o + 4)],
                    m: [[f(o + 8), f(o + 12)], [f(o + 16), f(o + 20)]],
                }
            })
            .collect();
        at += need;
        if patches.iter().any(|p| {
            !(p.centre
                .iter()
                .chain(p.m.as_flattened())
                .all(|x| x.is_finite()))
        }) {
            return Err(bad("a patch map that is not finite".into()));
        }
        let eb = header.precision.bytes();
        let mut weights = Vec::with_capacity(header.tensors.len());
        for t in &header.tensors {
            let n = t
                .shape
                .iter()
                .try_fold(1usize, |acc, &d| {
                    usize::try_from(d).ok().and_then(|d| acc.checked_mul(d))
                })
                .filter(|&n| n.checked_mul(eb).is_some_and(|b| b <= bytes.len() - at))
                .ok_or_else(|| {
                    bad(format!(
                        "tensor {:?} of shape {:?} does not fit the {} bytes left",
                        t.name,
                        t.shape,
                        bytes.len() - at
                    ))
                })?;
            let raw = &bytes[at..at + n * eb];
            at += n * eb;
            let v: Vec<f32> = match header.precision {
                Precision::Fp32 => raw
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                    .collect(),
                Precision::Fp16 => raw
                    .chunks_exact(2)
                    .map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32())
                    .collect(),
            };
            if v.iter().any(|x| !x.is_finite()) {
                return Err(bad(format!(
                    "tensor {:?} has values that are not finite",
                    t.name
                )));
            }
            weights.push(v);
        }
        if at != bytes.len() {
            return Err(bad(format!(
                "{} bytes after the last tensor",
                bytes.len() - at
            )));
        }
        Ok(NcsFile {
            header,
            patches,
            weights,
        })
    }

    pub fn read(path: &Path) -> Result<Self, NcsFileError> {
        let bytes = std::fs::read(path).map_err(|source| NcsFileError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(path, &bytes)
    }
}
