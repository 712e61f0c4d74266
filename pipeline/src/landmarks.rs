//! Landmarks: corresponding points a user gives (`semmap A B --landmarks L.txt`). They decide how
//! B is turned against A before matching (three or more, not on one line: the best rotation of B's
//! landmarks onto A's, by Kabsch's method) and enter h as keypoint terms beside the fuzzy matches,
//! never dropped by the match filter (thesis eq. 3.7).
//!
//! File format (docs/FILES.md): one pair a line, either two 0-based vertex indices of the files
//! (`va vb`, as the tables index them) or two surface points as face + barycentrics
//! (`fa a0 a1 a2 fb b0 b1 b2`); blank lines and `#` comments are skipped.

use std::path::{Path, PathBuf};

use crate::mesh::{Correspondence, FacePoint, Mesh, Repaired, SurfacePoint, Topology};

/// Errors reading a landmark file, each naming the file (and the line).
#[derive(Debug, thiserror::Error)]
pub enum LandmarkError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}, line {line}: {msg}")]
    Parse {
        path: PathBuf,
        line: usize,
        msg: String,
    },
    #[error("{path}: no landmark pairs in the file")]
    Empty { path: PathBuf },
}

/// Landmark pairs on the files' own faces (as given) and on the surfaces the stages work on.
#[derive(Clone, Debug)]
pub struct Landmarks {
    pub path: PathBuf,
    /// On the files' faces.
    pub file: Vec<Correspondence>,
    /// On the repaired surfaces (what the stages index).
    pub pairs: Vec<Correspondence>,
}

/// A surface point of `m` at vertex `v` (a face that uses it, barycentric 1 there).
fn at_vertex(m: &Mesh, t: &Topology, v: u32) -> Option<FacePoint> {
    SurfacePoint::Vertex(v)
        .in_face(m, t)
        .map(|(f, bary)| FacePoint::new(f, bary))
}

/// Read a landmark file against the two files' meshes (`ra.file`, `rb.file`) and carry each pair
/// onto the repaired surfaces.
pub fn load(path: &Path, ra: &Repaired, rb: &Repaired) -> Result<Landmarks, LandmarkError> {
    let text = std::fs::read_to_string(path).map_err(|source| LandmarkError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let file = parse(path, &text, &ra.file, &rb.file)?;
    let pairs = file
        .iter()
        .map(|c| Correspondence {
            a: ra.from_file(c.a),
            b: rb.from_file(c.b),
            ..*c
        })
        .collect();
    Ok(Landmarks {
        path: path.to_path_buf(),
        file,
        pairs,
    })
}

/// One surface point of `m` from its fields: a vertex index, or face + three barycentrics. `side`
/// names the shape in errors ("A", "B", or "the mesh").
fn point(
    f: &[&str],
    m: &Mesh,
    t: &Topology,
    side: &str,
    bad: &dyn Fn(String) -> LandmarkError,
) -> Result<FacePoint, LandmarkError> {
    let index = |s: &str, what: &str, n: usize| -> Result<u32, LandmarkError> {
        let v: u64 = s
            .parse()
            .map_err(|_| bad(format!("{what} {s:?} is not a non-negative integer")))?;
        if v as usize >= n {
            return Err(bad(format!("{what} {v} out of range (the mesh has {n})")));
        }
        Ok(v as u32)
    };
    if f.len() == 1 {
        let v = index(f[0], &format!("{side}'s vertex"), m.vertices.len())?;
        return at_vertex(m, t, v).ok_or_else(|| bad(format!("{side}'s vertex {v} is on no face")));
    }
    let face = index(f[0], &format!("{side}'s face"), m.faces.len())?;
    let mut bary = [0.0f64; 3];
    for k in 0..3 {
        bary[k] = f[k + 1]
            .parse()
            .map_err(|_| bad(format!("barycentric {:?} is not a number", f[k + 1])))?;
    }
    if bary.iter().any(|x| !x.is_finite() || *x < -1e-6)
        || (bary.iter().sum::<f64>() - 1.0).abs() > 1e-4
    {
        return Err(bad(format!(
            "{side}'s barycentrics {bary:?} must be ≥ 0 and sum to 1"
        )));
    }
    Ok(FacePoint::new(face, bary))
}

/// The non-empty lines of a landmark file without comments: (1-based line number, fields).
fn fields(text: &str) -> impl Iterator<Item = (usize, Vec<&str>)> {
    text.lines().enumerate().filter_map(|(i, raw)| {
        let l = raw.split('#').next().unwrap_or("").trim();
        (!l.is_empty()).then(|| (i + 1, l.split_whitespace().collect()))
    })
}

/// Parse landmark pairs on meshes `a` and `b` (see the module's format).
pub fn parse(
    path: &Path,
    text: &str,
    a: &Mesh,
    b: &Mesh,
) -> Result<Vec<Correspondence>, LandmarkError> {
    let (ta, tb) = (Topology::new(a), Topology::new(b));
    parse_lines(path, text, |t, bad| {
        let (pa, pb) = match t.len() {
            2 => (
                point(&t[..1], a, &ta, "A", bad)?,
                point(&t[1..], b, &tb, "B", bad)?,
            ),
            8 => (
                point(&t[..4], a, &ta, "A", bad)?,
                point(&t[4..], b, &tb, "B", bad)?,
            ),
            n => {
                return Err(bad(format!(
                    "expected `va vb` (two vertex indices) or `fa a0 a1 a2 fb b0 b1 b2`, found {n} fields"
                )))
            }
        };
        Ok(Correspondence {
            a: pa,
            b: pb,
            view: 0,
            similarity: 1.0,
        })
    })
}

/// Parse a list of points on one mesh (a collection member's landmarks): a vertex index, or
/// `face b0 b1 b2`, a line.
pub fn parse_points(path: &Path, text: &str, m: &Mesh) -> Result<Vec<FacePoint>, LandmarkError> {
    let t = Topology::new(m);
    parse_lines(path, text, |f, bad| {
        if f.len() != 1 && f.len() != 4 {
            return Err(bad(format!(
                "expected a vertex index or `face b0 b1 b2`, found {} fields",
                f.len()
            )));
        }
        point(f, m, &t, "the mesh", bad)
    })
}

/// Parse landmarks from a mesh to an analytic surface: a point of the mesh (a vertex index, or
/// `face b0 b1 b2`) and a point (u, v) of the surface's square [−1, 1]², a line.
pub fn parse_domain_points(
    path: &Path,
    text: &str,
    m: &Mesh,
) -> Result<Vec<(FacePoint, [f64; 2])>, LandmarkError> {
    let t = Topology::new(m);
    parse_lines(path, text, |f, bad| {
        if f.len() != 3 && f.len() != 6 {
            return Err(bad(format!(
                "expected `va u v` or `fa a0 a1 a2 u v` (a point of the mesh, then one of the \
                 analytic surface's square), found {} fields",
                f.len()
            )));
        }
        let p = point(&f[..f.len() - 2], m, &t, "the mesh", bad)?;
        let mut q = [0.0; 2];
        for (k, s) in f[f.len() - 2..].iter().enumerate() {
            q[k] = s
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite() && x.abs() <= 1.0)
                .ok_or_else(|| {
                    bad(format!(
                        "{s:?} is not a number in [-1, 1] (the square's u, v)"
                    ))
                })?;
        }
        Ok((p, q))
    })
}

/// Every non-empty line's fields through `one` (given a maker of errors that name the file and the
/// line); a file with no lines is refused.
fn parse_lines<T>(
    path: &Path,
    text: &str,
    mut one: impl FnMut(&[&str], &dyn Fn(String) -> LandmarkError) -> Result<T, LandmarkError>,
) -> Result<Vec<T>, LandmarkError> {
    let mut out = Vec::new();
    for (line, f) in fields(text) {
        let bad = |msg: String| LandmarkError::Parse {
            path: path.to_path_buf(),
            line,
            msg,
        };
        out.push(one(&f, &bad)?);
    }
    if out.is_empty() {
        return Err(LandmarkError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(out)
}

/// The rotation that turns B's landmarks onto A's (row-major, applied as `R · p` about the points'
/// centroids), by Kabsch's method (Umeyama's fit, [`crate::mesh::fit`]), with the RMS residual
/// after the best uniform scale and translation, ÷ √area(A).
/// `None` with fewer than three landmarks or landmarks too close to one line to fix a rotation.
pub fn rotation_b_onto_a(
    a: &Mesh,
    b: &Mesh,
    pairs: &[Correspondence],
) -> Option<([[f64; 3]; 3], f64)> {
    if pairs.len() < 3 {
        return None;
    }
    let pa: Vec<[f64; 3]> = pairs.iter().map(|c| c.a.position(a)).collect();
    let pb: Vec<[f64; 3]> = pairs.iter().map(|c| c.b.position(b)).collect();
    let fit = crate::mesh::fit::similarity(&pb, &pa);
    // Collinear (or coincident) landmarks: the rotation about their line is not fixed.
    let s = fit.singular_values;
    if s[0] <= 0.0 || s[1] < 1e-3 * s[0] {
        return None;
    }
    let rss: f64 = pa
        .iter()
        .zip(&pb)
        .map(|(x, y)| crate::mesh::dist(fit.apply(*y), *x).powi(2))
        .sum();
    let area: f64 = a.face_areas().iter().sum();
    Some((
        fit.rotation,
        (rss / pairs.len() as f64).sqrt() / area.sqrt().max(1e-300),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mesh(text: &str) -> Mesh {
        let dir = tempfile::tempdir().expect("dir");
        let p = dir.path().join("m.obj");
        std::fs::write(&p, text).expect("write");
        crate::mesh::load_mesh(&p).expect("load").0
    }

    fn tetra() -> Mesh {
        mesh("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    }

    /// A rotated copy's landmarks give back the rotation; bad lines are refused with the line.
    #[test]
    fn kabsch_recovers_a_rotation_and_bad_lines_name_the_line() {
        let a = tetra();
        // B: A turned a half turn about y then a quarter turn about x, scaled 2.
        let rot = |p: [f64; 3]| {
            let q = [-p[0], p[1], -p[2]];
            [2.0 * q[0], -2.0 * q[2], 2.0 * q[1]]
        };
        let mut b = a.clone();
        for v in &mut b.vertices {
            *v = rot(*v);
        }
        let path = Path::new("l.txt");
        let pairs = parse(path, "0 0\n1 1 # a comment\n\n2 2\n3 3\n", &a, &b).expect("parse");
        assert_eq!(pairs.len(), 4);
        let (r, rms) = rotation_b_onto_a(&a, &b, &pairs).expect("rotation");
        assert!(rms < 1e-6, "rms {rms}");
        for p in &a.vertices {
            let q = rot(*p);
            let back: Vec<f64> = (0..3)
                .map(|i| (0..3).map(|j| r[i][j] * q[j]).sum::<f64>() / 2.0)
                .collect();
            for k in 0..3 {
                assert!((back[k] - p[k]).abs() < 1e-9, "{p:?} → {back:?}");
            }
        }
        // Face + barycentrics lines, and two landmarks fix no rotation.
        let fb = parse(path, "0 1 0 0 0 0 1 0\n1 0.2 0.3 0.5 2 0 0 1\n", &a, &b).expect("parse");
        assert_eq!(fb[1].a.bary, [0.2, 0.3, 0.5]);
        assert!(rotation_b_onto_a(&a, &b, &fb).is_none());
        for (text, want) in [
            ("0 0\n0 9\n", "line 2: B's vertex 9 out of range"),
            ("0 x\n", "line 1: B's vertex \"x\" is not"),
            ("0 0 0\n", "line 1: expected `va vb`"),
            ("0 0.5 0.5 0.5 0 1 0 0\n", "line 1: A's barycentrics"),
            ("# nothing\n", "no landmark pairs"),
        ] {
            let e = parse(path, text, &a, &b).expect_err(text).to_string();
            assert!(e.starts_with("l.txt") && e.contains(want), "{text:?}: {e}");
        }
        // One mesh's points (a collection member's file): the same fields, one point a line.
        let pts = parse_points(path, "2\n# skip\n1 0.2 0.3 0.5\n", &a).expect("points");
        assert_eq!(pts.len(), 2);
        assert_eq!(pts[1], FacePoint::new(1, [0.2, 0.3, 0.5]));
        assert!((pts[0].position(&a)[0] - a.vertices[2][0]).abs() < 1e-12);
        for (text, want) in [
            ("0\n7\n", "line 2: the mesh's vertex 7 out of range"),
            (
                "0 1\n",
                "line 1: expected a vertex index or `face b0 b1 b2`",
            ),
            ("\n", "no landmark"),
        ] {
            let e = parse_points(path, text, &a).expect_err(text).to_string();
            assert!(e.starts_with("l.txt") && e.contains(want), "{text:?}: {e}");
        }
    }
}
