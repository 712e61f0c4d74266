//! The least-squares similarity (rotation, uniform scale, translation) of one point set onto
//! another, by Umeyama's method: what ICP iterates and what landmarks turn B by.

use crate::{add, dot, scale3, sub, Vec3};

/// The similarity x ↦ s·R·x + t minimizing Σ |s R p_i + t − q_i|², and the singular values of the
/// cross-covariance (descending): the second one near 0 means the points lie near one line and
/// the rotation about it is not fixed.
#[derive(Clone, Copy, Debug)]
pub struct Similarity {
    pub scale: f64,
    /// Row-major, proper (det +1).
    pub rotation: [[f64; 3]; 3],
    pub translation: Vec3,
    pub singular_values: [f64; 3],
}

impl Similarity {
    pub fn apply(&self, x: Vec3) -> Vec3 {
        let r = self.rotation;
        let rx = [0, 1, 2].map(|i| (0..3).map(|j| r[i][j] * x[j]).sum::<f64>());
        add(scale3(rx, self.scale), self.translation)
    }
}

/// Umeyama's fit of points `p` onto `q` (paired by index). Without a usable SVD: the identity
/// rotation and scale, the translation between the means, singular values 0.
pub fn similarity(p: &[Vec3], q: &[Vec3]) -> Similarity {
    let n = p.len().max(1) as f64;
    let mean = |x: &[Vec3]| x.iter().fold([0.0; 3], |a, v| add(a, *v)).map(|c| c / n);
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
        return Similarity {
            scale: 1.0,
            rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            translation: sub(mq, mp),
            singular_values: [0.0; 3],
        };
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
    Similarity {
        scale: s,
        rotation: r,
        translation: sub(mq, scale3(rp, s)),
        singular_values: [sdiag[0], sdiag[1], sdiag[2]],
    }
}
