//! What the benchmark compares against, on the same footing as our map: the nearest-neighbour / ICP
//! baseline a user would try first (after our orientation stage). Its tables are scored by
//! [`crate::metrics`], as ours are.

use rayon::prelude::*;

use crate::mesh::closest::ClosestPoint;
use crate::mesh::FacePoint;
use crate::mesh::{Mesh, SurfacePoint, Vec3};

/// A copy of `m` normalized to the unit box and turned by `r` (the orientation stage's rotation).
fn placed(m: &Mesh, r: &semmap_render::Mat3) -> Mesh {
    let mut c = m.clone();
    c.normalize_unit_box();
    crate::rotate_mesh(&mut c, r);
    c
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
        let fit = crate::mesh::fit::similarity(&p, &q);
        for v in &mut pa.vertices {
            *v = fit.apply(*v);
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
