//! The map metrics of FORMATS.md, in one place: Inv and Bij of vertex tables (ours or another
//! tool's), and Acc against ground-truth landmarks. `semmap A B`'s report.json, `semmap map`,
//! `semmap eval` and the benchmarks all score a map through these functions, so they agree on the
//! same tables. Also the table codec (`f b0 b1 b2` per source vertex).

use std::path::Path;

use rayon::prelude::*;

use crate::mesh::{cross, dot, sub, Mesh, MeshError, SurfacePoint, Vec3};

pub use crate::mesh::FacePoint;

/// The table's text (FORMATS.md): one `f b0 b1 b2` line per point.
pub fn table_text(images: &[FacePoint]) -> String {
    use std::fmt::Write;
    let mut s = String::with_capacity(images.len() * 40);
    for im in images {
        let _ = writeln!(
            s,
            "{} {:.9} {:.9} {:.9}",
            im.face, im.bary[0], im.bary[1], im.bary[2]
        );
    }
    s
}

/// The point as a table holds it (barycentrics at the written precision), so that metrics computed in
/// memory are those of the file: `semmap eval` on the tables gives the numbers of report.json.
pub fn as_written(p: &FacePoint) -> FacePoint {
    FacePoint {
        face: p.face,
        bary: p.bary.map(|x| format!("{x:.9}").parse().unwrap_or(x)),
    }
}

/// `f b0 b1 b2` per line (FORMATS.md), written atomically.
pub fn write_table(path: &Path, images: &[FacePoint]) -> Result<(), MeshError> {
    crate::mesh::write_atomic(path, table_text(images).as_bytes())
}

/// Read a map table (`f b0 b1 b2` per line, one line per vertex of the source) onto `target`.
pub fn read_table(
    path: &Path,
    source_vertices: usize,
    target: &Mesh,
) -> Result<Vec<FacePoint>, MeshError> {
    let out = read_points(path, target)?;
    if out.len() != source_vertices {
        return Err(MeshError::Parse {
            path: path.to_path_buf(),
            line: out.len(),
            msg: format!("{} lines for {source_vertices} source vertices", out.len()),
        });
    }
    Ok(out)
}

/// Read surface points of `target` in the table format (`f b0 b1 b2` per line, any number of lines):
/// faces checked against the mesh, barycentrics ≥ 0 summing to 1.
pub fn read_points(path: &Path, target: &Mesh) -> Result<Vec<FacePoint>, MeshError> {
    let bad = |line: usize, msg: String| MeshError::Parse {
        path: path.to_path_buf(),
        line,
        msg,
    };
    let text = std::fs::read_to_string(path).map_err(|source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut out = Vec::new();
    for (i, l) in text.lines().enumerate() {
        if l.trim().is_empty() {
            continue;
        }
        let t: Vec<&str> = l.split_whitespace().collect();
        if t.len() != 4 {
            return Err(bad(
                i + 1,
                format!("expected `face b0 b1 b2`, found {} fields", t.len()),
            ));
        }
        let face: u32 = t[0].parse().map_err(|_| {
            bad(
                i + 1,
                format!("face index {:?} is not a non-negative integer", t[0]),
            )
        })?;
        if face as usize >= target.faces.len() {
            return Err(bad(
                i + 1,
                format!(
                    "face {face} out of range (the target has {} faces)",
                    target.faces.len()
                ),
            ));
        }
        let mut bary = [0.0f64; 3];
        for k in 0..3 {
            bary[k] = t[k + 1]
                .parse()
                .map_err(|_| bad(i + 1, format!("barycentric {:?} is not a number", t[k + 1])))?;
        }
        if bary.iter().any(|b| !b.is_finite() || *b < -1e-6)
            || (bary.iter().sum::<f64>() - 1.0).abs() > 1e-4
        {
            return Err(bad(
                i + 1,
                format!("barycentrics {bary:?} must be ≥ 0 and sum to 1"),
            ));
        }
        out.push(FacePoint { face, bary });
    }
    Ok(out)
}

/// FORMATS.md Inv of a table: percent of A's triangles whose mapped triangle (the images of its three
/// corners) faces against B's normals where its corners land. Triangles collapsed to a point or a
/// line (a vertex map sends neighbours to one vertex) are counted apart, in `collapsed`.
pub fn inv(a: &Mesh, b: &Mesh, a_to_b: &[FacePoint]) -> (f64, f64) {
    let normals = b.face_normals();
    let (inv, collapsed) = a
        .faces
        .par_iter()
        .map(|f| {
            let q = f.map(|v| a_to_b[v as usize].position(b));
            let (n, reference) =
                chord_and_reference(q, f.map(|v| a_to_b[v as usize].face), &normals);
            let d = dot(n, reference);
            if dot(n, n) < 1e-30 {
                (0, 1)
            } else {
                ((d < 0.0) as usize, 0)
            }
        })
        .reduce(|| (0, 0), |x, y| (x.0 + y.0, x.1 + y.1));
    let n = a.faces.len().max(1) as f64;
    (100.0 * inv as f64 / n, 100.0 * collapsed as f64 / n)
}

/// What [`inv`] compares for one triangle of A: the normal of its chord triangle (corner images
/// `q`, in the face's order, unnormalized) and the sum of B's unit normals `normals` at the faces
/// `landing` where its corners land.
pub(crate) fn chord_and_reference(
    q: [Vec3; 3],
    landing: [u32; 3],
    normals: &[Vec3],
) -> (Vec3, Vec3) {
    let n = cross(sub(q[1], q[0]), sub(q[2], q[0]));
    let reference = landing.iter().fold([0.0; 3], |acc, &f| {
        crate::mesh::add(acc, normals[f as usize])
    });
    (n, reference)
}

/// Local area distortion of a table: how unevenly A's triangles are stretched onto B. For each
/// triangle of A, `r` = (area of its chord triangle on B, the images of its corners, ÷ area(B)) ÷
/// (its area ÷ area(A)): 1 where the map keeps the share of area, 2 where it doubles it. Statistics
/// of log2 r weighted by A's areas (a triangle's share of the surface, not its count, so meshes of
/// different resolution compare), r clamped to [2^-10, 2^10] so a collapsed image counts as a
/// thousandfold shrink rather than −∞.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct AreaDistortion {
    /// Area-weighted standard deviation of log2 r: the spread (0 for a map that scales every
    /// triangle alike; 1 ≈ a factor of two either way is typical).
    pub log2_std: f64,
    /// Area-weighted mean of |log2 r|.
    pub log2_mean_abs: f64,
    /// Percent of A's area whose image keeps its share within a factor of two (|log2 r| ≤ 1).
    pub within_2x_percent: f64,
}

/// [`AreaDistortion`] of the table `a_to_b` (faces checked by [`read_table`]).
pub fn area_distortion(a: &Mesh, b: &Mesh, a_to_b: &[FacePoint]) -> AreaDistortion {
    let (sa, sb) = (a.area().max(1e-300), b.area().max(1e-300));
    // (weight, log2 r) per face, in face order; sums below in that order: thread-count independent.
    let wl: Vec<(f64, f64)> = a
        .faces
        .par_iter()
        .enumerate()
        .map(|(f, tri)| {
            let q = tri.map(|v| a_to_b[v as usize].position(b));
            let n = cross(sub(q[1], q[0]), sub(q[2], q[0]));
            let image = 0.5 * dot(n, n).sqrt() / sb;
            let w = a.face_area(f) / sa;
            let r = if w > 0.0 { image / w } else { 1.0 };
            (w, r.clamp(2f64.powi(-10), 2f64.powi(10)).log2())
        })
        .collect();
    let total: f64 = wl.iter().map(|x| x.0).sum::<f64>().max(1e-300);
    let mean = wl.iter().map(|&(w, l)| w * l).sum::<f64>() / total;
    let var = wl
        .iter()
        .map(|&(w, l)| w * (l - mean) * (l - mean))
        .sum::<f64>()
        / total;
    AreaDistortion {
        log2_std: var.sqrt(),
        log2_mean_abs: wl.iter().map(|&(w, l)| w * l.abs()).sum::<f64>() / total,
        within_2x_percent: 100.0
            * wl.iter()
                .filter(|x| x.1.abs() <= 1.0)
                .map(|x| x.0)
                .sum::<f64>()
            / total,
    }
}

/// Bij of a pair of tables (faces checked by [`read_table`]): each vertex of A to B, back through the
/// barycentric blend of its B face's corner images, the distance to where it started ÷ √area(A),
/// mean (Euclidean, like the map's own Bij).
pub fn bij(a: &Mesh, b: &Mesh, a_to_b: &[FacePoint], b_to_a: &[FacePoint]) -> f64 {
    let sa = a.area().sqrt();
    // Distances in parallel, summed in vertex order: the same number whatever the thread count.
    let d: Vec<f64> = (0..a.vertices.len())
        .into_par_iter()
        .map(|v| {
            let im = a_to_b[v];
            // Back through the barycentric blend of the three corner vertices' images.
            let back = im.blend(b, |w| b_to_a[w].position(a));
            crate::mesh::dist(back, a.vertices[v]) / sa
        })
        .collect();
    d.iter().sum::<f64>() / a.vertices.len().max(1) as f64
}

/// Acc: geodesic error on B (Steiner geodesics, ×100 / √area(B)) of the images of A's ground-truth
/// landmarks, on a seeded sample of up to `sample` landmarks.
pub fn accuracy(
    b: &Mesh,
    a_to_b: &[FacePoint],
    gt_a: &[u32],
    gt_b: &[u32],
    sample: usize,
    seed: u64,
) -> Result<crate::eval::ErrorStats, crate::geodesic::GeodesicError> {
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    let mut idx: Vec<usize> = (0..gt_a.len().min(gt_b.len())).collect();
    idx.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
    idx.truncate(sample);
    let geo = crate::geodesic::SteinerGeodesics::new(b, 2)?;
    let scale = 100.0 / b.area().sqrt();
    let errs = idx
        .par_iter()
        .map(|&k| {
            let im = a_to_b[gt_a[k] as usize];
            let d = geo.distance_to(
                &SurfacePoint::Vertex(gt_b[k]),
                &[SurfacePoint::Face {
                    f: im.face,
                    bary: im.bary,
                }],
            )?;
            Ok(scale * d[0])
        })
        .collect::<Result<Vec<f64>, crate::geodesic::GeodesicError>>()?;
    Ok(crate::eval::stats(errs))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes;

    /// Every vertex of `m` as a point of one of its faces (the identity table).
    fn vertex_images(m: &Mesh) -> Vec<FacePoint> {
        let topo = crate::mesh::Topology::new(m);
        (0..m.vertices.len() as u32)
            .map(|v| {
                let (face, bary) = crate::mesh::SurfacePoint::Vertex(v)
                    .in_face(m, &topo)
                    .expect("used vertex");
                FacePoint { face, bary }
            })
            .collect()
    }

    #[test]
    fn identity_tables_have_no_inversions_and_no_round_trip_error() {
        let m = shapes::blob(3);
        let id = vertex_images(&m);
        assert_eq!(inv(&m, &m, &id), (0.0, 0.0));
        assert!(bij(&m, &m, &id, &id) < 1e-12);
        // Onto the same surface with every face turned over, every mapped triangle faces against it.
        let mut flipped = m.clone();
        flipped.faces.iter_mut().for_each(|f| f.swap(1, 2));
        let id_flipped = vertex_images(&flipped);
        assert!(inv(&m, &flipped, &id_flipped).0 > 99.0);
    }

    #[test]
    fn area_distortion_is_zero_for_similarities_and_large_for_collapse_or_stretch() {
        let m = shapes::blob(3);
        let id = vertex_images(&m);
        let d = area_distortion(&m, &m, &id);
        assert!(d.log2_std < 1e-9 && d.log2_mean_abs < 1e-9, "{d:?}");
        assert!((d.within_2x_percent - 100.0).abs() < 1e-9);
        // Onto a copy scaled by 5: each triangle keeps its share of the area.
        let mut big = m.clone();
        big.vertices
            .iter_mut()
            .for_each(|v| *v = crate::mesh::scale3(*v, 5.0));
        let d = area_distortion(&m, &big, &id);
        assert!(d.log2_std < 1e-9 && d.log2_mean_abs < 1e-9, "{d:?}");
        // Onto a copy stretched 4x along x: triangles facing x keep their area, the others grow,
        // so the shares spread.
        let mut stretched = m.clone();
        stretched.vertices.iter_mut().for_each(|v| v[0] *= 4.0);
        let d = area_distortion(&m, &stretched, &id);
        assert!(d.log2_std > 0.3 && d.within_2x_percent < 100.0, "{d:?}");
        // Every vertex to one point: every image collapsed, a thousandfold shrink, none within 2x.
        let one = vec![id[0]; id.len()];
        let d = area_distortion(&m, &m, &one);
        assert!(
            (d.log2_mean_abs - 10.0).abs() < 1e-9 && d.within_2x_percent == 0.0,
            "{d:?}"
        );
    }

    #[test]
    fn bad_tables_name_file_and_line() {
        let m = shapes::blob(2);
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("t.txt");
        for (text, needle) in [
            ("0 1 0 0\n9999999 1 0 0\n", "out of range"),
            ("0 0.5 0.2 0.2\n", "sum to 1"),
            ("0 1 0\n", "found 3 fields"),
            ("x 1 0 0\n", "non-negative"),
        ] {
            std::fs::write(&p, text).expect("write");
            let e = read_table(&p, 2, &m).expect_err(text).to_string();
            assert!(e.contains("t.txt") && e.contains(needle), "{e}");
        }
        std::fs::write(&p, "0 1 0 0\n").expect("write");
        assert!(read_table(&p, 2, &m)
            .expect_err("short")
            .to_string()
            .contains("1 lines for 2"));
    }
}
