//! Taubin's λ|μ smoothing (uniform weights; Taubin 1995): a low-pass filter of the vertex positions
//! that removes noise without the shrinking of plain Laplacian smoothing. The connectivity is kept,
//! so a point given by face and barycentrics names the same place on both meshes.
//!
//! A scan can be rendered smoothed for the ViT (`semmap register --smooth-renders`): measurement
//! noise shows as speckled shading in the renders.

use rayon::prelude::*;

use crate::{Mesh, Topology, Vec3};

/// λ and μ of each step (pass band about 0.1 of the uniform Laplacian's spectrum).
const LAMBDA: f64 = 0.5;
const MU: f64 = -0.53;

/// `mesh` after `steps` Taubin steps (each a λ pass and a μ pass). Unreferenced vertices stay.
pub fn taubin(mesh: &Mesh, steps: usize) -> Mesh {
    if steps == 0 {
        return mesh.clone();
    }
    let topo = Topology::new(mesh);
    let mut pos: Vec<Vec3> = mesh.vertices.clone();
    let mut next: Vec<Vec3> = pos.clone();
    for _ in 0..steps {
        for w in [LAMBDA, MU] {
            next.par_iter_mut().enumerate().for_each(|(v, out)| {
                let p = pos[v];
                let (mut s, mut n) = ([0.0; 3], 0usize);
                for u in topo.vertex_neighbors(v) {
                    let q = pos[u as usize];
                    s = [s[0] + q[0], s[1] + q[1], s[2] + q[2]];
                    n += 1;
                }
                *out = if n == 0 {
                    p
                } else {
                    let k = 1.0 / n as f64;
                    [
                        p[0] + w * (s[0] * k - p[0]),
                        p[1] + w * (s[1] * k - p[1]),
                        p[2] + w * (s[2] * k - p[2]),
                    ]
                };
            });
            std::mem::swap(&mut pos, &mut next);
        }
    }
    Mesh {
        vertices: pos,
        faces: mesh.faces.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::defects::{scan, ScanDamage};
    use crate::{dist, shapes};

    /// On a noisy sphere, smoothing brings the vertices back towards the sphere without shrinking it.
    #[test]
    fn taubin_removes_noise_and_keeps_the_size() {
        let clean = shapes::icosphere(4);
        let noisy = scan(
            &clean,
            &ScanDamage {
                holes: 0,
                noise: 0.005,
                floater: false,
                ordinary: false,
                ..Default::default()
            },
        );
        let radius_error = |m: &Mesh| {
            let r: Vec<f64> = m.vertices.iter().map(|p| dist(*p, [0.0; 3])).collect();
            let mean = r.iter().sum::<f64>() / r.len() as f64;
            let sd = (r.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / r.len() as f64).sqrt();
            (mean, sd)
        };
        let (m0, sd0) = radius_error(&clean);
        let (_, sd_noisy) = radius_error(&noisy);
        let smooth = taubin(&noisy, 5);
        let (m1, sd1) = radius_error(&smooth);
        assert_eq!(smooth.faces, noisy.faces);
        assert!(sd_noisy > 10.0 * sd0.max(1e-6), "noise {sd_noisy}");
        assert!(sd1 < 0.5 * sd_noisy, "noise {sd_noisy} → {sd1}");
        assert!((m1 - m0).abs() < 0.01 * m0, "radius {m0} → {m1}");
        assert_eq!(taubin(&noisy, 0), noisy);
    }
}
