//! Area-uniform random points on a mesh (seeded): the samples of the surface measures (Chamfer
//! distances, coverage) that must not depend on the mesh's vertex density.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::Mesh;

/// `n` points uniform in area: (face, barycentrics) each. Deterministic per `seed`. Empty when the
/// mesh has no area.
pub fn area_samples(mesh: &Mesh, n: usize, seed: u64) -> Vec<(u32, [f64; 3])> {
    let mut cdf = Vec::with_capacity(mesh.faces.len());
    let mut acc = 0.0;
    for f in 0..mesh.faces.len() {
        acc += mesh.face_area(f);
        cdf.push(acc);
    }
    if acc.is_nan() || acc <= 0.0 {
        return Vec::new();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let r = rng.random::<f64>() * acc;
            let f = cdf.partition_point(|&c| c < r).min(cdf.len() - 1);
            let (mut a, mut b) = (rng.random::<f64>(), rng.random::<f64>());
            if a + b > 1.0 {
                (a, b) = (1.0 - a, 1.0 - b);
            }
            (f as u32, [1.0 - a - b, a, b])
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_follow_area() {
        // Two triangles, the second three times the area of the first.
        let m = Mesh::new(
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [3.0, 0.0, 0.0],
                [0.0, 3.0, 0.0],
            ],
            vec![[0, 1, 2], [1, 3, 4]],
        );
        let a1 = m.face_area(1) / (m.face_area(0) + m.face_area(1));
        let s = area_samples(&m, 20_000, 7);
        let share = s.iter().filter(|(f, _)| *f == 1).count() as f64 / s.len() as f64;
        assert!((share - a1).abs() < 0.01, "{share} vs {a1}");
        assert!(s
            .iter()
            .all(|(_, b)| b.iter().all(|&x| (0.0..=1.0).contains(&x))));
        assert_eq!(s, area_samples(&m, 20_000, 7));
    }
}
