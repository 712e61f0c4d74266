//! What the benchmark compares against, on the same footing as our map: the nearest-neighbour / ICP
//! baseline a user would try first (after our orientation stage). Its tables are scored by
//! [`crate::metrics`], as ours are.

use rayon::prelude::*;

use crate::mesh::closest::ClosestPoint;
use crate::mesh::FacePoint;
use crate::mesh::{dot, sub, Mesh, SurfacePoint, Vec3};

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
) -> (Vec<FacePoint>, Vec<FacePoint>) {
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
        Some((SurfacePoint::Face { f, bary }, _)) => FacePoint { face: f, bary },
        _ => FacePoint {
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

    #[test]
    fn icp_recovers_a_small_rotation_and_scale() {
        let a = shapes::blob(3);
        let mut b = a.clone();
        crate::rotate_mesh(&mut b, &semmap_render::rot_y(20.0));
        b.vertices
            .iter_mut()
            .for_each(|v| *v = v.map(|x| 1.7 * x + 0.3));
        let id = semmap_render::IDENTITY;
        let err = |t: &[FacePoint]| {
            t.iter()
                .enumerate()
                .map(|(v, im)| crate::mesh::dist(im.position(&b), b.vertices[v]))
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
}
