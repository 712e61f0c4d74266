//! Wavefront OBJ: `v` and `f` lines (any index form, negative indices relative), the rest skipped.

use std::path::Path;

use crate::MeshError;

use super::raw::*;

pub(super) const OBJ_KEYWORDS: &[&str] = &[
    "vt",
    "vn",
    "vp",
    "l",
    "p",
    "o",
    "g",
    "s",
    "mg",
    "usemtl",
    "mtllib",
    "usemap",
    "maplib",
    "cstype",
    "deg",
    "bmat",
    "step",
    "curv",
    "curv2",
    "surf",
    "parm",
    "trim",
    "hole",
    "scrv",
    "sp",
    "end",
    "con",
    "bevel",
    "c_interp",
    "d_interp",
    "lod",
    "shadow_obj",
    "trace_obj",
    "ctech",
    "stech",
    "call",
    "csh",
];

pub(super) fn parse_obj(path: &Path, bytes: &[u8]) -> Result<Raw, MeshError> {
    let src = text(path, bytes)?;
    let mut raw = Raw {
        vertices: Vec::new(),
        vertex_lines: Vec::new(),
        polygons: Vec::new(),
    };
    for (i, line) in src.lines().enumerate() {
        let ln = i + 1;
        let line = line.split('#').next().unwrap_or("");
        let mut tok = line.split_whitespace();
        let Some(kw) = tok.next() else { continue };
        match kw {
            "v" => {
                let x = parse_f64(path, ln, tok.next(), "x coordinate")?;
                let y = parse_f64(path, ln, tok.next(), "y coordinate")?;
                let z = parse_f64(path, ln, tok.next(), "z coordinate")?;
                raw.vertices.push([x, y, z]);
                raw.vertex_lines.push(ln);
            }
            "f" => {
                let mut poly = Vec::with_capacity(4);
                for t in tok {
                    let idx = t.split('/').next().unwrap_or("");
                    let k = parse_i64(path, ln, idx, "vertex index")?;
                    // OBJ is 1-based; negative indices count back from the last vertex read so far.
                    let zero_based = match k {
                        0 => {
                            return Err(MeshError::IndexOutOfRange {
                                path: path.to_path_buf(),
                                line: ln,
                                face: raw.polygons.len(),
                                index: 0,
                                vertices: raw.vertices.len(),
                            })
                        }
                        k if k < 0 => raw.vertices.len() as i64 + k,
                        k => k - 1,
                    };
                    poly.push(zero_based);
                }
                raw.polygons.push((ln, poly));
            }
            kw if OBJ_KEYWORDS.contains(&kw) => {}
            kw => {
                let shown: String = kw.chars().take(20).collect();
                return Err(parse_err(
                    path,
                    ln,
                    format!("unknown OBJ statement '{shown}'"),
                ));
            }
        }
    }
    Ok(raw)
}
