//! OFF (and COFF/NOFF headers): counts, vertices, polygon faces.

use std::path::Path;

use crate::MeshError;

use super::raw::*;

pub(super) fn parse_off(path: &Path, bytes: &[u8]) -> Result<Raw, MeshError> {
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
