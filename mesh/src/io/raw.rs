//! What a reader gives: vertices and polygons as in the file, then checked and triangulated; the
//! parsing helpers every reader shares (errors name the file and line).

use std::path::Path;

use crate::{Mesh, MeshError};

/// Parsed file content before checks: vertices with their lines, polygons with theirs.
pub(super) struct Raw {
    pub(super) vertices: Vec<[f64; 3]>,
    pub(super) vertex_lines: Vec<usize>,
    /// Polygon corner indices (0-based, possibly out of range), and the line of each polygon.
    pub(super) polygons: Vec<(usize, Vec<i64>)>,
}

impl Raw {
    pub(super) fn into_mesh(self, path: &Path) -> Result<(Mesh, usize), MeshError> {
        let nv = self.vertices.len();
        for (i, v) in self.vertices.iter().enumerate() {
            if let Some(bad) = v.iter().find(|c| !c.is_finite()) {
                return Err(MeshError::NonFinite {
                    path: path.to_path_buf(),
                    line: self.vertex_lines[i],
                    vertex: i,
                    value: bad.to_string(),
                });
            }
        }
        let mut faces = Vec::with_capacity(self.polygons.len());
        let mut polygons = 0;
        for (line, poly) in &self.polygons {
            if poly.len() < 3 {
                return Err(MeshError::Parse {
                    path: path.to_path_buf(),
                    line: *line,
                    msg: format!("a face needs at least 3 vertices, found {}", poly.len()),
                });
            }
            for &i in poly {
                if i < 0 || i as usize >= nv {
                    return Err(MeshError::IndexOutOfRange {
                        path: path.to_path_buf(),
                        line: *line,
                        face: faces.len(),
                        index: i,
                        vertices: nv,
                    });
                }
            }
            if poly.len() > 3 {
                polygons += 1;
            }
            for k in 1..poly.len() - 1 {
                faces.push([poly[0] as u32, poly[k] as u32, poly[k + 1] as u32]);
            }
        }
        if faces.is_empty() {
            return Err(MeshError::NoFaces {
                path: path.to_path_buf(),
            });
        }
        Ok((Mesh::new(self.vertices, faces), polygons))
    }
}

pub(super) fn parse_err(path: &Path, line: usize, msg: impl Into<String>) -> MeshError {
    MeshError::Parse {
        path: path.to_path_buf(),
        line,
        msg: msg.into(),
    }
}

pub(super) fn text<'a>(path: &Path, bytes: &'a [u8]) -> Result<&'a str, MeshError> {
    std::str::from_utf8(bytes).map_err(|e| {
        let line = 1 + bytes[..e.valid_up_to()]
            .iter()
            .filter(|&&b| b == b'\n')
            .count();
        parse_err(path, line, "not a text file (invalid UTF-8)")
    })
}

pub(super) fn parse_f64(
    path: &Path,
    line: usize,
    tok: Option<&str>,
    what: &str,
) -> Result<f64, MeshError> {
    let tok = tok.ok_or_else(|| parse_err(path, line, format!("missing {what}")))?;
    tok.parse::<f64>()
        .map_err(|_| parse_err(path, line, format!("{what} '{tok}' is not a number")))
}

pub(super) fn parse_i64(path: &Path, line: usize, tok: &str, what: &str) -> Result<i64, MeshError> {
    tok.parse::<i64>()
        .map_err(|_| parse_err(path, line, format!("{what} '{tok}' is not an integer")))
}
