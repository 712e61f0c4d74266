//! Mesh files: `.obj`, `.ply` (ASCII, binary little- and big-endian) and `.off` in; PLY and OBJ out.
//!
//! Hand-written readers, on purpose: the contract (FORMATS.md) is that vertex and face order is the
//! file's order and that errors name the line. `tobj` renumbers vertices by first use (and drops
//! unreferenced ones) and reports no line numbers; the PLY crates report no element index. What is
//! read here is only what semmap uses — positions and polygon faces — everything else is skipped.
//! Polygons are fan-triangulated with a warning.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use super::{Mesh, MeshError};

/// What loading found besides the mesh itself.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct LoadInfo {
    pub format: &'static str,
    /// Faces with more than 3 corners that were fan-triangulated.
    pub polygons_triangulated: usize,
}

/// Load a triangle mesh, keeping the file's vertex and face order.
/// Checks parse-level validity (finite coordinates, indices in range, at least one face);
/// topology is checked by [`super::validate`].
pub fn load_mesh(path: &Path) -> Result<(Mesh, LoadInfo), MeshError> {
    let p = path.to_path_buf();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    let format = match ext.as_deref() {
        Some("obj") => "obj",
        Some("ply") => "ply",
        Some("off") => "off",
        _ => return Err(MeshError::UnsupportedFormat { path: p }),
    };
    let bytes = fs::read(path).map_err(|source| MeshError::Io {
        path: p.clone(),
        source,
    })?;
    if bytes.iter().all(|b| b.is_ascii_whitespace()) {
        return Err(MeshError::EmptyFile { path: p });
    }
    let raw = match format {
        "obj" => parse_obj(&p, &bytes)?,
        "ply" => parse_ply(&p, &bytes)?,
        _ => parse_off(&p, &bytes)?,
    };
    let (mesh, polygons) = raw.into_mesh(&p)?;
    if polygons > 0 {
        tracing::warn!(
            "{}: {polygons} polygon faces were fan-triangulated",
            path.display()
        );
    }
    Ok((
        mesh,
        LoadInfo {
            format,
            polygons_triangulated: polygons,
        },
    ))
}

/// Parsed file content before checks: vertices with their lines, polygons with theirs.
struct Raw {
    vertices: Vec<[f64; 3]>,
    vertex_lines: Vec<usize>,
    /// Polygon corner indices (0-based, possibly out of range), and the line of each polygon.
    polygons: Vec<(usize, Vec<i64>)>,
}

impl Raw {
    fn into_mesh(self, path: &Path) -> Result<(Mesh, usize), MeshError> {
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

fn parse_err(path: &Path, line: usize, msg: impl Into<String>) -> MeshError {
    MeshError::Parse {
        path: path.to_path_buf(),
        line,
        msg: msg.into(),
    }
}

fn text<'a>(path: &Path, bytes: &'a [u8]) -> Result<&'a str, MeshError> {
    std::str::from_utf8(bytes).map_err(|e| {
        let line = 1 + bytes[..e.valid_up_to()]
            .iter()
            .filter(|&&b| b == b'\n')
            .count();
        parse_err(path, line, "not a text file (invalid UTF-8)")
    })
}

fn parse_f64(path: &Path, line: usize, tok: Option<&str>, what: &str) -> Result<f64, MeshError> {
    let tok = tok.ok_or_else(|| parse_err(path, line, format!("missing {what}")))?;
    tok.parse::<f64>()
        .map_err(|_| parse_err(path, line, format!("{what} '{tok}' is not a number")))
}

fn parse_i64(path: &Path, line: usize, tok: &str, what: &str) -> Result<i64, MeshError> {
    tok.parse::<i64>()
        .map_err(|_| parse_err(path, line, format!("{what} '{tok}' is not an integer")))
}

const OBJ_KEYWORDS: &[&str] = &[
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

fn parse_obj(path: &Path, bytes: &[u8]) -> Result<Raw, MeshError> {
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

fn parse_off(path: &Path, bytes: &[u8]) -> Result<Raw, MeshError> {
    let src = text(path, bytes)?;
    // Tokens with their line numbers, comments stripped.
    let mut lines = src
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.split('#').next().unwrap_or("").trim()))
        .filter(|(_, l)| !l.is_empty());
    let (ln, first) = lines.next().ok_or_else(|| MeshError::EmptyFile {
        path: path.to_path_buf(),
    })?;
    let counts_line = if first.ends_with("OFF") {
        let rest = first.trim_end_matches("OFF").trim();
        if !rest.is_empty() && !rest.chars().all(|c| c.is_ascii_alphabetic()) {
            return Err(parse_err(path, ln, format!("unexpected header '{first}'")));
        }
        lines
            .next()
            .ok_or_else(|| parse_err(path, ln, "missing vertex/face counts after OFF"))?
    } else if first.split_whitespace().all(|t| t.parse::<u64>().is_ok()) {
        (ln, first)
    } else {
        return Err(parse_err(
            path,
            ln,
            "not an OFF file (expected 'OFF' header)",
        ));
    };
    let (cl, counts) = counts_line;
    let c: Vec<&str> = counts.split_whitespace().collect();
    if c.len() < 2 {
        return Err(parse_err(
            path,
            cl,
            "expected 'vertices faces [edges]' counts",
        ));
    }
    let nv = parse_i64(path, cl, c[0], "vertex count")?;
    let nf = parse_i64(path, cl, c[1], "face count")?;
    if nv < 0 || nf < 0 {
        return Err(parse_err(path, cl, "negative count"));
    }
    let mut raw = Raw {
        vertices: Vec::new(),
        vertex_lines: Vec::new(),
        polygons: Vec::new(),
    };
    for _ in 0..nv {
        let (ln, l) = lines
            .next()
            .ok_or_else(|| parse_err(path, cl, format!("file ends before its {nv} vertices")))?;
        let mut t = l.split_whitespace();
        let x = parse_f64(path, ln, t.next(), "x coordinate")?;
        let y = parse_f64(path, ln, t.next(), "y coordinate")?;
        let z = parse_f64(path, ln, t.next(), "z coordinate")?;
        raw.vertices.push([x, y, z]);
        raw.vertex_lines.push(ln);
    }
    for _ in 0..nf {
        let (ln, l) = lines
            .next()
            .ok_or_else(|| parse_err(path, cl, format!("file ends before its {nf} faces")))?;
        let t: Vec<&str> = l.split_whitespace().collect();
        let k = parse_i64(path, ln, t[0], "corner count")?;
        if k < 0 || t.len() < 1 + k as usize {
            return Err(parse_err(
                path,
                ln,
                format!("face declares {k} corners but lists {}", t.len() - 1),
            ));
        }
        let poly = t[1..=k as usize]
            .iter()
            .map(|s| parse_i64(path, ln, s, "vertex index"))
            .collect::<Result<Vec<_>, _>>()?;
        raw.polygons.push((ln, poly));
    }
    Ok(raw)
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
    fn read(self, b: &[u8], big: bool) -> f64 {
        macro_rules! rd {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                (if big {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                }) as f64
            }};
        }
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => rd!(i16, 2),
            Scalar::U16 => rd!(u16, 2),
            Scalar::I32 => rd!(i32, 4),
            Scalar::U32 => rd!(u32, 4),
            Scalar::F32 => rd!(f32, 4),
            Scalar::F64 => rd!(f64, 8),
        }
    }
}

enum Prop {
    Scalar(String, Scalar),
    List(String, Scalar, Scalar),
}

struct Element {
    name: String,
    count: usize,
    props: Vec<Prop>,
}

fn parse_ply(path: &Path, bytes: &[u8]) -> Result<Raw, MeshError> {
    // Header: ASCII lines up to "end_header\n".
    let marker = b"end_header";
    let end = bytes
        .windows(marker.len())
        .position(|w| w == marker)
        .ok_or_else(|| parse_err(path, 1, "not a PLY file (no end_header)"))?;
    let header_end = bytes[end..]
        .iter()
        .position(|&b| b == b'\n')
        .map_or(bytes.len(), |p| end + p + 1);
    let header = text(path, &bytes[..header_end])?;
    let mut lines = header.lines().enumerate().map(|(i, l)| (i + 1, l.trim()));
    match lines.next() {
        Some((_, "ply")) => {}
        _ => {
            return Err(parse_err(
                path,
                1,
                "not a PLY file (first line is not 'ply')",
            ))
        }
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for (ln, l) in lines {
        let t: Vec<&str> = l.split_whitespace().collect();
        match t.first().copied() {
            Some("format") => {
                format = Some(match t.get(1).copied() {
                    Some("ascii") => 0,
                    Some("binary_little_endian") => 1,
                    Some("binary_big_endian") => 2,
                    other => {
                        return Err(parse_err(path, ln, format!("unknown PLY format {other:?}")))
                    }
                })
            }
            Some("element") => {
                let (Some(name), Some(count)) = (t.get(1), t.get(2)) else {
                    return Err(parse_err(path, ln, "element needs a name and a count"));
                };
                let count = count
                    .parse()
                    .map_err(|_| parse_err(path, ln, format!("bad element count '{count}'")))?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            Some("property") => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| parse_err(path, ln, "property before any element"))?;
                let bad = || parse_err(path, ln, format!("bad property declaration '{l}'"));
                if t.get(1) == Some(&"list") {
                    let c = t.get(2).and_then(|s| Scalar::parse(s)).ok_or_else(bad)?;
                    let i = t.get(3).and_then(|s| Scalar::parse(s)).ok_or_else(bad)?;
                    el.props
                        .push(Prop::List(t.get(4).ok_or_else(bad)?.to_string(), c, i));
                } else {
                    let s = t.get(1).and_then(|s| Scalar::parse(s)).ok_or_else(bad)?;
                    el.props
                        .push(Prop::Scalar(t.get(2).ok_or_else(bad)?.to_string(), s));
                }
            }
            Some("comment") | Some("obj_info") | Some("end_header") | None => {}
            Some(other) => {
                return Err(parse_err(
                    path,
                    ln,
                    format!("unknown PLY header keyword '{other}'"),
                ))
            }
        }
    }
    let format = format.ok_or_else(|| parse_err(path, 2, "missing 'format' line"))?;
    let header_lines = header.lines().count();
    let mut raw = Raw {
        vertices: Vec::new(),
        vertex_lines: Vec::new(),
        polygons: Vec::new(),
    };
    let body = &bytes[header_end..];
    if format == 0 {
        let body = text(path, body)?;
        let mut rows = body
            .lines()
            .enumerate()
            .map(|(i, l)| (header_lines + i + 1, l))
            .filter(|(_, l)| !l.trim().is_empty());
        for el in &elements {
            for _ in 0..el.count {
                let (ln, row) = rows.next().ok_or_else(|| {
                    parse_err(
                        path,
                        header_lines,
                        format!("file ends inside element '{}'", el.name),
                    )
                })?;
                let mut tok = row.split_whitespace();
                let mut next = |what: &str| parse_f64(path, ln, tok.next(), what);
                read_element(path, ln, el, &mut raw, &mut next)?;
            }
        }
    } else {
        let big = format == 2;
        let mut pos = 0usize;
        for el in &elements {
            for item in 0..el.count {
                let mut next = |what: &str, s: Scalar| -> Result<f64, MeshError> {
                    if pos + s.size() > body.len() {
                        return Err(parse_err(
                            path,
                            header_lines,
                            format!("binary data ends inside {} {item} ({what})", el.name),
                        ));
                    }
                    let v = s.read(&body[pos..], big);
                    pos += s.size();
                    Ok(v)
                };
                // For binary files the "line" reported is the element index (1-based) after the header.
                read_element_typed(path, item + 1, el, &mut raw, &mut next)?;
            }
        }
    }
    Ok(raw)
}

/// Read one element row of an ASCII PLY (all values parsed as numbers).
fn read_element(
    path: &Path,
    ln: usize,
    el: &Element,
    raw: &mut Raw,
    next: &mut dyn FnMut(&str) -> Result<f64, MeshError>,
) -> Result<(), MeshError> {
    read_element_typed(path, ln, el, raw, &mut |what, _| next(what))
}

fn read_element_typed(
    path: &Path,
    ln: usize,
    el: &Element,
    raw: &mut Raw,
    next: &mut dyn FnMut(&str, Scalar) -> Result<f64, MeshError>,
) -> Result<(), MeshError> {
    let is_vertex = el.name == "vertex";
    let is_face = el.name == "face";
    let mut xyz = [f64::NAN; 3];
    let mut seen = [false; 3];
    for p in &el.props {
        match p {
            Prop::Scalar(name, s) => {
                let v = next(name, *s)?;
                if is_vertex {
                    if let Some(k) = ["x", "y", "z"].iter().position(|c| c == name) {
                        xyz[k] = v;
                        seen[k] = true;
                    }
                }
            }
            Prop::List(name, c, i) => {
                let n = next(name, *c)?;
                if !(0.0..=1e6).contains(&n) || n.fract() != 0.0 {
                    return Err(parse_err(
                        path,
                        ln,
                        format!("bad list length {n} in '{name}'"),
                    ));
                }
                let mut poly = Vec::with_capacity(n as usize);
                for _ in 0..n as usize {
                    let v = next(name, *i)?;
                    if v.fract() != 0.0 {
                        return Err(parse_err(
                            path,
                            ln,
                            format!("vertex index {v} is not an integer"),
                        ));
                    }
                    poly.push(v as i64);
                }
                if is_face && (name == "vertex_indices" || name == "vertex_index") {
                    raw.polygons.push((ln, poly));
                }
            }
        }
    }
    if is_vertex {
        if !seen.iter().all(|&s| s) {
            return Err(parse_err(path, ln, "vertex element lacks x, y or z"));
        }
        raw.vertices.push(xyz);
        raw.vertex_lines.push(ln);
    }
    Ok(())
}

/// Write `bytes` to `path` atomically: a temporary file in the same folder, then a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), MeshError> {
    let werr = |source| MeshError::Write {
        path: path.to_path_buf(),
        source,
    };
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let tmp: PathBuf = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let res = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if res.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    res.map_err(werr)
}

/// Save as binary little-endian PLY, with optional per-vertex RGB colours.
pub fn save_ply(path: &Path, mesh: &Mesh, colors: Option<&[[u8; 3]]>) -> Result<(), MeshError> {
    let mut out = Vec::with_capacity(64 + mesh.vertices.len() * 15 + mesh.faces.len() * 13);
    let mut h = format!(
        "ply\nformat binary_little_endian 1.0\ncomment written by semmap\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\n",
        mesh.vertices.len()
    );
    if colors.is_some() {
        h.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    h.push_str(&format!(
        "element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.faces.len()
    ));
    out.extend_from_slice(h.as_bytes());
    for (i, v) in mesh.vertices.iter().enumerate() {
        for c in v {
            out.extend_from_slice(&c.to_le_bytes());
        }
        if let Some(col) = colors {
            out.extend_from_slice(&col.get(i).copied().unwrap_or([0, 0, 0]));
        }
    }
    for f in &mesh.faces {
        out.push(3);
        for &i in f {
            out.extend_from_slice(&(i as i32).to_le_bytes());
        }
    }
    write_atomic(path, &out)
}

/// Save as OBJ (full `f64` precision), with optional per-vertex UVs (`vt`, referenced as `v/vt`).
pub fn save_obj(path: &Path, mesh: &Mesh, uvs: Option<&[[f64; 2]]>) -> Result<(), MeshError> {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(mesh.vertices.len() * 60 + mesh.faces.len() * 30);
    s.push_str("# written by semmap\n");
    for v in &mesh.vertices {
        let _ = writeln!(s, "v {:?} {:?} {:?}", v[0], v[1], v[2]);
    }
    if let Some(uv) = uvs {
        for t in uv {
            let _ = writeln!(s, "vt {:?} {:?}", t[0], t[1]);
        }
    }
    for f in &mesh.faces {
        let [a, b, c] = [f[0] + 1, f[1] + 1, f[2] + 1];
        if uvs.is_some() {
            let _ = writeln!(s, "f {a}/{a} {b}/{b} {c}/{c}");
        } else {
            let _ = writeln!(s, "f {a} {b} {c}");
        }
    }
    write_atomic(path, s.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes;

    fn write(dir: &Path, name: &str, content: &[u8]) -> PathBuf {
        let p = dir.join(name);
        fs::write(&p, content).expect("write");
        p
    }

    #[test]
    fn obj_keeps_file_order_including_unreferenced_and_late_vertices() {
        let d = tempfile::tempdir().expect("tmp");
        // Vertex 1 (0-based) is referenced last; vertex 4 is unreferenced.
        let p = write(
            d.path(),
            "a.obj",
            b"v 0 0 0\nv 9 9 9\nv 1 0 0\nv 0 1 0\nv 5 5 5\nf 1 3 4\nf 1/1/1 4//2 2\n",
        );
        let (m, info) = load_mesh(&p).expect("load");
        assert_eq!(m.vertices.len(), 5);
        assert_eq!(m.vertices[1], [9.0, 9.0, 9.0]);
        assert_eq!(m.faces, vec![[0, 2, 3], [0, 3, 1]]);
        assert_eq!(info.polygons_triangulated, 0);
    }

    #[test]
    fn obj_negative_indices_and_quads() {
        let d = tempfile::tempdir().expect("tmp");
        let p = write(
            d.path(),
            "q.obj",
            b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf -4 -3 -2 -1\n",
        );
        let (m, info) = load_mesh(&p).expect("load");
        assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(info.polygons_triangulated, 1);
    }

    #[test]
    fn round_trips_ply_obj_and_all_ply_encodings() {
        let d = tempfile::tempdir().expect("tmp");
        let m = shapes::blob(2);
        let ply = d.path().join("m.ply");
        let colors: Vec<[u8; 3]> = (0..m.vertices.len()).map(|i| [i as u8, 0, 255]).collect();
        save_ply(&ply, &m, Some(&colors)).expect("save ply");
        assert_eq!(load_mesh(&ply).expect("load ply").0, m);
        let obj = d.path().join("m.obj");
        let uvs: Vec<[f64; 2]> = m.vertices.iter().map(|v| [v[0], v[1]]).collect();
        save_obj(&obj, &m, Some(&uvs)).expect("save obj");
        assert_eq!(load_mesh(&obj).expect("load obj").0, m);
        // ASCII PLY and big-endian PLY with float coordinates and uint indices.
        let mut ascii = format!(
            "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar uint vertex_indices\nend_header\n",
            m.vertices.len(),
            m.faces.len()
        );
        let mut be = ascii.replace("ascii", "binary_big_endian").into_bytes();
        for v in &m.vertices {
            ascii.push_str(&format!(
                "{} {} {}\n",
                v[0] as f32, v[1] as f32, v[2] as f32
            ));
            for c in v {
                be.extend_from_slice(&(*c as f32).to_be_bytes());
            }
        }
        for f in &m.faces {
            ascii.push_str(&format!("3 {} {} {}\n", f[0], f[1], f[2]));
            be.push(3);
            for i in f {
                be.extend_from_slice(&i.to_be_bytes());
            }
        }
        for (name, bytes) in [("a.ply", ascii.into_bytes()), ("b.ply", be)] {
            let (l, _) = load_mesh(&write(d.path(), name, &bytes)).expect(name);
            assert_eq!(l.faces, m.faces, "{name}");
            for (p, q) in l.vertices.iter().zip(&m.vertices) {
                assert!((0..3).all(|k| (p[k] - q[k]).abs() < 1e-6), "{name}");
            }
        }
        // OFF.
        let mut off = format!("OFF\n# comment\n{} {} 0\n", m.vertices.len(), m.faces.len());
        for v in &m.vertices {
            off.push_str(&format!("{:?} {:?} {:?}\n", v[0], v[1], v[2]));
        }
        for f in &m.faces {
            off.push_str(&format!("3 {} {} {}\n", f[0], f[1], f[2]));
        }
        assert_eq!(
            load_mesh(&write(d.path(), "m.off", off.as_bytes()))
                .expect("off")
                .0,
            m
        );
    }

    #[test]
    fn atomic_write_leaves_no_temporary() {
        let d = tempfile::tempdir().expect("tmp");
        let p = d.path().join("x.ply");
        save_ply(&p, &shapes::cuboid(1.0, 1.0, 1.0), None).expect("save");
        let names: Vec<_> = fs::read_dir(d.path())
            .expect("ls")
            .map(|e| e.expect("e").file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
        // Writing into a missing folder fails and names the file.
        let err = save_ply(
            &d.path().join("no/such/dir/x.ply"),
            &shapes::cuboid(1.0, 1.0, 1.0),
            None,
        )
        .err();
        assert!(err
            .expect("error")
            .to_string()
            .contains("no/such/dir/x.ply"));
    }
}
