//! PLY: ASCII, binary little- and big-endian; the vertex positions and the face lists, every
//! other element and property skipped by its declared type.

use std::path::Path;

use crate::MeshError;

use super::raw::*;

#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Scalar {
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
    pub(super) fn parse(s: &str) -> Option<Scalar> {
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
    pub(super) fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
    pub(super) fn read(self, b: &[u8], big: bool) -> f64 {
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

pub(super) fn parse_ply(path: &Path, bytes: &[u8]) -> Result<Raw, MeshError> {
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
            if el.props.is_empty() && el.name != "vertex" {
                // Nothing to read or keep: a count of 2^60 such rows must not spin.
                continue;
            }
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
