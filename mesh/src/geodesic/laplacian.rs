//! Cotangent Laplacian and lumped mass matrix.

use faer::sparse::{SparseColMat, Triplet};

use crate::{cross, dot, norm, sub, Mesh};

/// Cotangent of the angle at `o` in the triangle (o, p, q).
pub(crate) fn cot_at(o: [f64; 3], p: [f64; 3], q: [f64; 3]) -> f64 {
    let (u, v) = (sub(p, o), sub(q, o));
    let s = norm(cross(u, v));
    if s <= f64::MIN_POSITIVE {
        0.0
    } else {
        dot(u, v) / s
    }
}

/// Triplets of the positive semi-definite cotangent Laplacian `L` (`L·1 = 0`, `L_ij = −(cot α + cot β)/2`).
pub fn cotan_laplacian_triplets(mesh: &Mesh) -> Vec<Triplet<usize, usize, f64>> {
    let mut t = Vec::with_capacity(mesh.faces.len() * 12);
    for f in 0..mesh.faces.len() {
        let face = mesh.faces[f];
        let p = mesh.corners(f);
        for k in 0..3 {
            let (i, j, o) = (k, (k + 1) % 3, (k + 2) % 3);
            let w = 0.5 * cot_at(p[o], p[i], p[j]);
            let (vi, vj) = (face[i] as usize, face[j] as usize);
            t.push(Triplet::new(vi, vj, -w));
            t.push(Triplet::new(vj, vi, -w));
            t.push(Triplet::new(vi, vi, w));
            t.push(Triplet::new(vj, vj, w));
        }
    }
    t
}

/// The cotangent Laplacian as a sparse matrix (#V × #V).
pub fn cotan_laplacian(mesh: &Mesh) -> SparseColMat<usize, f64> {
    let n = mesh.vertices.len();
    SparseColMat::try_new_from_triplets(n, n, &cotan_laplacian_triplets(mesh))
        .expect("valid triplets")
}

/// Lumped (barycentric) vertex areas: a third of each incident face's area.
pub fn lumped_mass(mesh: &Mesh) -> Vec<f64> {
    let mut m = vec![0.0; mesh.vertices.len()];
    for (f, face) in mesh.faces.iter().enumerate() {
        let a = mesh.face_area(f) / 3.0;
        for &v in face {
            m[v as usize] += a;
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes;

    #[test]
    fn laplacian_kills_constants_and_is_symmetric() {
        for m in [
            shapes::icosphere(2),
            shapes::blob(2),
            shapes::cuboid(1.0, 2.0, 0.5),
        ] {
            let l = cotan_laplacian(&m);
            let n = m.vertices.len();
            let dense = l.to_dense();
            for i in 0..n {
                let row: f64 = (0..n).map(|j| dense[(i, j)]).sum();
                assert!(row.abs() < 1e-10, "row {i} sums to {row}");
                for j in 0..n {
                    assert!((dense[(i, j)] - dense[(j, i)]).abs() < 1e-12);
                }
            }
            let total: f64 = lumped_mass(&m).iter().sum();
            assert!((total - m.area()).abs() < 1e-10);
        }
    }
}
