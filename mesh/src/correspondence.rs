//! Points given as face + barycentrics ([`FacePoint`]: what a G-buffer pixel, a map table line and
//! a match end are), correspondences between two meshes ([`Correspondence`]: a point on each and a
//! weight), and the match file codec (docs/FILES.md).

use std::path::{Path, PathBuf};

use crate::{MeshError, SurfacePoint, Vec3};

/// A point in a face of a mesh: input face index and barycentric coordinates of its corners (sum 1);
/// [`SurfacePoint::Face`] as a plain struct.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FacePoint {
    pub face: u32,
    pub bary: [f64; 3],
}

impl FacePoint {
    pub fn new(face: u32, bary: [f64; 3]) -> Self {
        FacePoint { face, bary }
    }

    /// From single-precision barycentrics (exact: every f32 is an f64).
    pub fn from_f32(face: u32, bary: [f32; 3]) -> Self {
        FacePoint {
            face,
            bary: bary.map(f64::from),
        }
    }

    pub fn surface_point(&self) -> SurfacePoint {
        SurfacePoint::Face {
            f: self.face,
            bary: self.bary,
        }
    }

    /// 3D position on `mesh`.
    pub fn position(&self, mesh: &crate::Mesh) -> Vec3 {
        self.surface_point().position(mesh)
    }

    /// The value at this point of a quantity given per vertex of `mesh` ([`blend`] over its face's
    /// corners). The face must be one of `mesh`'s, as for [`FacePoint::position`].
    pub fn blend<const N: usize>(
        &self,
        mesh: &crate::Mesh,
        value: impl Fn(usize) -> [f64; N],
    ) -> [f64; N] {
        blend(mesh.faces[self.face as usize], self.bary, value)
    }

    /// The corner with the largest barycentric (the vertex the point is nearest in barycentrics).
    pub fn nearest_corner(&self) -> usize {
        (0..3)
            .max_by(|&x, &y| self.bary[x].total_cmp(&self.bary[y]))
            .unwrap_or(0)
    }
}

/// Σₖ `bary[k]` · `value(corners[k])`: a per-vertex quantity (a normal, a colour, a layout UV, a
/// column of a signature) at the point of barycentrics `bary` in the face of vertices `corners`.
pub fn blend<const N: usize>(
    corners: [u32; 3],
    bary: [f64; 3],
    value: impl Fn(usize) -> [f64; N],
) -> [f64; N] {
    let mut out = [0.0; N];
    for (&v, &w) in corners.iter().zip(&bary) {
        for (o, x) in out.iter_mut().zip(value(v as usize)) {
            *o += w * x;
        }
    }
    out
}

impl From<FacePoint> for SurfacePoint {
    fn from(p: FacePoint) -> Self {
        p.surface_point()
    }
}

/// One correspondence between meshes A and B: a point on each, the source it came from (the view
/// pair, for fuzzy matches) and its weight (the cosine similarity of the two patch descriptors).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Correspondence {
    pub a: FacePoint,
    pub b: FacePoint,
    pub view: u16,
    pub similarity: f32,
}

impl Correspondence {
    /// Vertex `va` of A onto vertex `vb` of B (each as a point of one of its faces), weight 1: a
    /// landmark pair. `None` for a vertex no face uses.
    pub fn of_vertices(
        (a, ta, va): (&crate::Mesh, &crate::Topology, u32),
        (b, tb, vb): (&crate::Mesh, &crate::Topology, u32),
    ) -> Option<Correspondence> {
        let at = |m, t, v| {
            SurfacePoint::Vertex(v)
                .in_face(m, t)
                .map(|(f, bary)| FacePoint::new(f, bary))
        };
        Some(Correspondence {
            a: at(a, ta, va)?,
            b: at(b, tb, vb)?,
            view: 0,
            similarity: 1.0,
        })
    }
}

/// Errors of the match file codec.
#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    #[error("not a semmap match file (bad magic)")]
    BadMagic,
    #[error("truncated: {bytes} bytes for {count} matches")]
    Truncated { bytes: usize, count: u64 },
    #[error("match {index}: barycentrics {bary:?} or similarity {similarity} are not finite numbers with barycentrics in [0, 1] (to 10⁻³)")]
    BadValues {
        index: usize,
        bary: [[f32; 3]; 2],
        similarity: f32,
    },
    #[error("{path}: {source}")]
    File {
        path: PathBuf,
        source: Box<CodecError>,
    },
    #[error(transparent)]
    Io(#[from] MeshError),
}

/// Magic bytes of the match file format.
pub const MATCH_MAGIC: &[u8; 8] = b"SEMMAPM1";

/// Bytes per correspondence in the file.
const RECORD: usize = 38;

/// Encode correspondences: magic, u64 count, then per match `u32 face_a, 3×f32 bary_a, u32 face_b,
/// 3×f32 bary_b, u16 view, f32 similarity`, all little-endian (barycentrics stored in single
/// precision, as the G-buffer gives them).
pub fn encode(m: &[Correspondence]) -> Vec<u8> {
    let mut out = Vec::with_capacity(16 + m.len() * RECORD);
    out.extend_from_slice(MATCH_MAGIC);
    out.extend_from_slice(&(m.len() as u64).to_le_bytes());
    for x in m {
        for p in [x.a, x.b] {
            out.extend_from_slice(&p.face.to_le_bytes());
            p.bary
                .iter()
                .for_each(|&v| out.extend_from_slice(&(v as f32).to_le_bytes()));
        }
        out.extend_from_slice(&x.view.to_le_bytes());
        out.extend_from_slice(&x.similarity.to_le_bytes());
    }
    out
}

/// Decode [`encode`]'s bytes.
pub fn decode(bytes: &[u8]) -> Result<Vec<Correspondence>, CodecError> {
    if bytes.len() < 16 || &bytes[..8] != MATCH_MAGIC {
        return Err(CodecError::BadMagic);
    }
    let mut n8 = [0u8; 8];
    n8.copy_from_slice(&bytes[8..16]);
    let count = u64::from_le_bytes(n8);
    if bytes.len() as u128 != 16 + count as u128 * RECORD as u128 {
        return Err(CodecError::Truncated {
            bytes: bytes.len(),
            count,
        });
    }
    let word = |o: usize| [bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]];
    let f32at = |o: usize| f32::from_le_bytes(word(o));
    let u32at = |o: usize| u32::from_le_bytes(word(o));
    let point =
        |o: usize| FacePoint::from_f32(u32at(o), [f32at(o + 4), f32at(o + 8), f32at(o + 12)]);
    (0..count as usize)
        .map(|k| {
            let o = 16 + k * RECORD;
            let bary = [o, o + 16].map(|p| [f32at(p + 4), f32at(p + 8), f32at(p + 12)]);
            let similarity = f32at(o + 34);
            if !(bary
                .as_flattened()
                .iter()
                .all(|b| (-1e-3..=1.0 + 1e-3).contains(b))
                && similarity.is_finite())
            {
                return Err(CodecError::BadValues {
                    index: k,
                    bary,
                    similarity,
                });
            }
            Ok(Correspondence {
                a: point(o),
                b: point(o + 16),
                view: u16::from_le_bytes([bytes[o + 32], bytes[o + 33]]),
                similarity,
            })
        })
        .collect()
}

/// Write correspondences ([`encode`]'s format), atomically.
pub fn save(path: &Path, m: &[Correspondence]) -> Result<(), MeshError> {
    crate::write_atomic(path, &encode(m))
}

/// Read a file written by [`save`]; the error names the file.
pub fn load(path: &Path) -> Result<Vec<Correspondence>, CodecError> {
    let bytes = std::fs::read(path).map_err(|source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse(path, &bytes)
}

/// [`decode`] with the error naming `path` (what [`load`] does after reading).
pub fn parse(path: &Path, bytes: &[u8]) -> Result<Vec<Correspondence>, CodecError> {
    decode(bytes).map_err(|e| CodecError::File {
        path: path.to_path_buf(),
        source: Box::new(e),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_bad_files() {
        let m = vec![Correspondence {
            a: FacePoint::from_f32(3, [0.25, 0.5, 0.25]),
            b: FacePoint::from_f32(7, [0.1, 0.2, 0.7]),
            view: 9,
            similarity: 0.75,
        }];
        let bytes = encode(&m);
        assert_eq!(bytes.len(), 16 + RECORD);
        assert_eq!(decode(&bytes).expect("decodes"), m);
        assert!(matches!(
            decode(&bytes[..bytes.len() - 1]),
            Err(CodecError::Truncated { count: 1, .. })
        ));
        assert!(matches!(
            decode(b"SEMMAPM0xxxxxxxx"),
            Err(CodecError::BadMagic)
        ));
    }

    #[test]
    fn blend_of_vertex_positions_is_the_position() {
        let m = crate::shapes::icosphere(1);
        let p = FacePoint::new(5, [0.2, 0.3, 0.5]);
        let q = p.blend(&m, |v| m.vertices[v]);
        let r = p.position(&m);
        assert!(
            (0..3).all(|k| (q[k] - r[k]).abs() < 1e-12),
            "{q:?} vs {r:?}"
        );
        // One corner's weight alone gives that corner's value.
        let f = m.faces[5];
        let uv = blend(f, [0.0, 1.0, 0.0], |v| [v as f64, -(v as f64)]);
        assert_eq!(uv, [f[1] as f64, -(f[1] as f64)]);
    }
}
