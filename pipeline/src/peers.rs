//! What the benchmark compares against, on the same footing as our map: reading any vertex map in
//! the FORMATS.md table format, the table metrics (Inv, Bij) for maps that are only tables, and the
//! nearest-neighbour / ICP baseline a user would try first (after our orientation stage).

use std::path::Path;

use rayon::prelude::*;

use crate::map::Image;
use crate::mesh::closest::ClosestPoint;
use crate::mesh::{cross, dot, sub, Mesh, MeshError, SurfacePoint, Vec3};

/// Read a map table (`f b0 b1 b2` per line, one line per vertex of the source) onto `target`.
pub fn read_table(
    path: &Path,
    source_vertices: usize,
    target: &Mesh,
) -> Result<Vec<Image>, MeshError> {
    let bad = |line: usize, msg: String| MeshError::Parse {
        path: path.to_path_buf(),
        line,
        msg,
    };
    let text = std::fs::read_to_string(path).map_err(|source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut out = Vec::with_capacity(source_vertices);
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
        out.push(Image { face, bary });
    }
    if out.len() != source_vertices {
        return Err(bad(
            out.len(),
            format!("{} lines for {source_vertices} source vertices", out.len()),
        ));
    }
    Ok(out)
}

fn position(m: &Mesh, im: &Image) -> Vec3 {
    SurfacePoint::Face {
        f: im.face,
        bary: im.bary,
    }
    .position(m)
}

/// FORMATS.md Inv of a table: percent of A's triangles whose mapped triangle (the images of its three
/// corners) faces against B's normals where its corners land. Triangles collapsed to a point or a
/// line (a vertex map sends neighbours to one vertex) are counted apart, in `collapsed`.
pub fn table_inv(a: &Mesh, b: &Mesh, a_to_b: &[Image]) -> (f64, f64) {
    let normals = b.face_normals();
    let (inv, collapsed) = a
        .faces
        .par_iter()
        .map(|f| {
            let q = f.map(|v| position(b, &a_to_b[v as usize]));
            let n = cross(sub(q[1], q[0]), sub(q[2], q[0]));
            let reference = f.iter().fold([0.0; 3], |acc, &v| {
                crate::mesh::add(acc, normals[a_to_b[v as usize].face as usize])
            });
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

/// Bij of a pair of tables (faces checked by [`read_table`]): each vertex of A to B, back through the
/// barycentric blend of its B face's corner images, the distance to where it started ÷ √area(A),
/// mean (Euclidean, like the map's own Bij).
pub fn table_bij(a: &Mesh, b: &Mesh, a_to_b: &[Image], b_to_a: &[Image]) -> f64 {
    let sa = a.area().sqrt();
    let total: f64 = (0..a.vertices.len())
        .into_par_iter()
        .map(|v| {
            let im = a_to_b[v];
            // Back through the barycentric blend of the three corner vertices' images.
            let f = b.faces[im.face as usize];
            let back = (0..3).fold([0.0; 3], |acc, k| {
                crate::mesh::add(
                    acc,
                    crate::mesh::scale3(position(a, &b_to_a[f[k] as usize]), im.bary[k]),
                )
            });
            crate::mesh::dist(back, a.vertices[v]) / sa
        })
        .sum();
    total / a.vertices.len().max(1) as f64
}

/// A copy of `m` normalized to the unit box and turned by `r` (the orientation stage's rotation).
fn placed(m: &Mesh, r: &semmap_render::Mat3) -> Mesh {
    let mut c = m.clone();
    c.normalize_unit_box();
    crate::rotate_mesh(&mut c, r);
    c
}

/// Rigid-with-scale fit (Umeyama) of points `p` onto `q`: (s, R, t) minimizing Σ |s R p + t − q|².
fn umeyama(p: &[Vec3], q: &[Vec3]) -> (f64, [[f64; 3]; 3], Vec3) {
    let n = p.len().max(1) as f64;
    let mean = |x: &[Vec3]| {
        x.iter()
            .fold([0.0; 3], |a, v| crate::mesh::add(a, *v))
            .map(|c| c / n)
    };
    let (mp, mq) = (mean(p), mean(q));
    let mut cov = faer::Mat::<f64>::zeros(3, 3);
    let mut var = 0.0;
    for (x, y) in p.iter().zip(q) {
        let (dx, dy) = (sub(*x, mp), sub(*y, mq));
        var += dot(dx, dx);
        for i in 0..3 {
            for j in 0..3 {
                cov[(i, j)] += dy[i] * dx[j] / n;
            }
        }
    }
    var /= n;
    let Ok(svd) = cov.svd() else {
        return (
            1.0,
            [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            sub(mq, mp),
        );
    };
    let (u, v) = (svd.U(), svd.V());
    let sdiag = svd.S().column_vector();
    let det = |m: faer::MatRef<f64>| {
        m[(0, 0)] * (m[(1, 1)] * m[(2, 2)] - m[(1, 2)] * m[(2, 1)])
            - m[(0, 1)] * (m[(1, 0)] * m[(2, 2)] - m[(1, 2)] * m[(2, 0)])
            + m[(0, 2)] * (m[(1, 0)] * m[(2, 1)] - m[(1, 1)] * m[(2, 0)])
    };
    let d = if det(u) * det(v) < 0.0 { -1.0 } else { 1.0 };
    let e = [1.0, 1.0, d];
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = (0..3).map(|k| u[(i, k)] * e[k] * v[(j, k)]).sum();
        }
    }
    let trace: f64 = (0..3).map(|k| sdiag[k] * e[k]).sum();
    let s = if var > 0.0 { trace / var } else { 1.0 };
    let rp = [0, 1, 2].map(|i| (0..3).map(|j| r[i][j] * mp[j]).sum::<f64>());
    (s, r, sub(mq, crate::mesh::scale3(rp, s)))
}

/// The ICP baseline: both shapes in the unit box, turned by the orientation stage's rotations, then
/// `iterations` rounds of rigid-with-scale ICP of A onto B (closest points on B's surface, from a
/// fixed subsample of A's vertices); each vertex then maps to the closest point of the other shape
/// (A → B, and B → A against the fitted copy of A). With 0 iterations: plain nearest points.
pub fn icp_baseline(
    a: &Mesh,
    b: &Mesh,
    rot_a: &semmap_render::Mat3,
    rot_b: &semmap_render::Mat3,
    iterations: usize,
) -> (Vec<Image>, Vec<Image>) {
    let mut pa = placed(a, rot_a);
    let pb = placed(b, rot_b);
    let cp_b = ClosestPoint::new(&pb);
    let step = (pa.vertices.len() / 2000).max(1);
    let sample: Vec<usize> = (0..pa.vertices.len()).step_by(step).collect();
    for _ in 0..iterations {
        let p: Vec<Vec3> = sample.iter().map(|&i| pa.vertices[i]).collect();
        let q: Vec<Vec3> = p
            .par_iter()
            .map(|&x| cp_b.query(x).map_or(x, |(sp, _)| sp.position(&pb)))
            .collect();
        let (s, r, t) = umeyama(&p, &q);
        for v in &mut pa.vertices {
            let rv = [0, 1, 2].map(|i| (0..3).map(|j| r[i][j] * v[j]).sum::<f64>());
            *v = crate::mesh::add(crate::mesh::scale3(rv, s), t);
        }
    }
    // `ClosestPoint::query` answers with a face point on any non-empty mesh.
    let closest = |cp: &ClosestPoint, x: Vec3| match cp.query(x) {
        Some((SurfacePoint::Face { f, bary }, _)) => Image { face: f, bary },
        _ => Image {
            face: 0,
            bary: [1.0, 0.0, 0.0],
        },
    };
    let a_to_b = pa.vertices.par_iter().map(|&x| closest(&cp_b, x)).collect();
    let cp_a = ClosestPoint::new(&pa);
    let b_to_a = pb.vertices.par_iter().map(|&x| closest(&cp_a, x)).collect();
    (a_to_b, b_to_a)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes;

    fn vertex_image(m: &Mesh, v: usize) -> Image {
        let (f, k) = m
            .faces
            .iter()
            .enumerate()
            .find_map(|(f, t)| t.iter().position(|&x| x as usize == v).map(|k| (f, k)))
            .expect("used vertex");
        let mut bary = [0.0; 3];
        bary[k] = 1.0;
        Image {
            face: f as u32,
            bary,
        }
    }

    #[test]
    fn identity_tables_have_no_inversions_and_no_round_trip_error() {
        let m = shapes::blob(3);
        let id: Vec<Image> = (0..m.vertices.len()).map(|v| vertex_image(&m, v)).collect();
        assert_eq!(table_inv(&m, &m, &id), (0.0, 0.0));
        assert!(table_bij(&m, &m, &id, &id) < 1e-12);
        // Onto the same surface with every face turned over, every mapped triangle faces against it.
        let mut flipped = m.clone();
        flipped.faces.iter_mut().for_each(|f| f.swap(1, 2));
        let id_flipped: Vec<Image> = (0..m.vertices.len())
            .map(|v| vertex_image(&flipped, v))
            .collect();
        assert!(table_inv(&m, &flipped, &id_flipped).0 > 99.0);
    }

    #[test]
    fn icp_recovers_a_small_rotation_and_scale() {
        let a = shapes::blob(3);
        let mut b = a.clone();
        crate::rotate_mesh(&mut b, &semmap_render::rot_y(20.0));
        b.vertices
            .iter_mut()
            .for_each(|v| *v = v.map(|x| 1.7 * x + 0.3));
        let id = semmap_render::IDENTITY;
        let err = |t: &[Image]| {
            t.iter()
                .enumerate()
                .map(|(v, im)| crate::mesh::dist(position(&b, im), b.vertices[v]))
                .sum::<f64>()
                / t.len() as f64
        };
        let (none, _) = icp_baseline(&a, &b, &id, &id, 0);
        let (fitted, back) = icp_baseline(&a, &b, &id, &id, 30);
        let (e0, e1) = (err(&none), err(&fitted));
        assert!(
            e1 < 0.1 * e0 && e1 < 0.02,
            "ICP error {e1} vs nearest points without it {e0}"
        );
        assert_eq!(back.len(), b.vertices.len());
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
