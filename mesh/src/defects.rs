//! Defects put into clean meshes on purpose: the ordinary defects of research files (a duplicated
//! face, a fin, an unreferenced vertex, a flipped face) and scan-like damage (holes, noise, a
//! floating part). Vertex `i` of the result is vertex `i` of the clean mesh for every `i` the clean
//! mesh has, so the map to the clean original is known through the vertex index — what the repair
//! and registration tests and benchmarks measure against. Seeded (ChaCha8): the same seed gives the
//! same mesh.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{add, dist, normalize, scale3, shapes, Mesh};

/// Scan-like damage.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ScanDamage {
    /// Number of holes, spread over the surface (farthest points from a random start); a hole that
    /// would cut a part off is made smaller or left out.
    pub holes: usize,
    /// Hole radii, as fractions of the bounding-box diagonal, drawn uniformly in this range.
    pub radius: (f64, f64),
    /// Standard deviation of the noise along the vertex normals, as a fraction of the diagonal.
    pub noise: f64,
    /// A small floating sphere beside the shape.
    pub floater: bool,
    /// One fin (an extra face on an existing edge) and one duplicated face.
    pub ordinary: bool,
    pub seed: u64,
}

impl Default for ScanDamage {
    /// The registration benchmark's scans (issue #19): 3–6 holes of 2–5 % of the diagonal in radius,
    /// noise 0.2 % of the diagonal, one floater, one fin and one duplicated face.
    fn default() -> Self {
        ScanDamage {
            holes: 4,
            radius: (0.02, 0.05),
            noise: 0.002,
            floater: true,
            ordinary: true,
            seed: 0,
        }
    }
}

/// `m` with one duplicated face, one fin (a new face on an existing edge, with a new vertex), one
/// unreferenced vertex and one flipped face: defects most research files carry.
pub fn ordinary(m: &Mesh, seed: u64) -> Mesh {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = m.clone();
    let nf = m.faces.len();
    let f = rng.random_range(0..nf);
    out.faces.push(m.faces[f]);
    let g = rng.random_range(0..nf);
    let [a, b, c] = m.faces[g];
    let tip = out.vertices.len() as u32;
    let n = normalize(m.face_normal_scaled(g));
    let mid = scale3(add(m.vertices[a as usize], m.vertices[b as usize]), 0.5);
    let h = 0.01 * m.diagonal();
    let away = normalize(crate::sub(mid, m.vertices[c as usize]));
    out.vertices
        .push(add(mid, add(scale3(n, h), scale3(away, h))));
    out.faces.push([b, a, tip]);
    out.vertices.push(m.vertices[0]);
    let k = rng.random_range(0..nf);
    out.faces[k].swap(0, 1);
    out
}

/// `m` damaged like a raw scan (see [`ScanDamage`]).
pub fn scan(m: &Mesh, d: &ScanDamage) -> Mesh {
    let mut rng = ChaCha8Rng::seed_from_u64(d.seed);
    let diag = m.diagonal();
    let nv = m.vertices.len();
    // Hole centres: farthest points from a random vertex.
    let mut centres: Vec<usize> = Vec::new();
    if d.holes > 0 {
        centres.push(rng.random_range(0..nv));
        let mut far = vec![f64::INFINITY; nv];
        while centres.len() < d.holes {
            let last = m.vertices[*centres.last().unwrap_or(&0)];
            for (v, p) in m.vertices.iter().enumerate() {
                far[v] = far[v].min(dist(*p, last));
            }
            let next = (0..nv)
                .max_by(|&i, &j| far[i].total_cmp(&far[j]))
                .unwrap_or(0);
            centres.push(next);
        }
    }
    let radii: Vec<f64> = centres
        .iter()
        .map(|_| diag * rng.random_range(d.radius.0..=d.radius.1))
        .collect();
    // Holes cut one at a time; a hole that would cut a part off (a hand at the wrist), join another
    // hole or leave a band is made smaller (three quarters, up to six times) or left out: a scan
    // misses patches of its surface, it does not come in pieces.
    let centroid = |f: &[u32; 3]| {
        scale3(
            add(
                add(m.vertices[f[0] as usize], m.vertices[f[1] as usize]),
                m.vertices[f[2] as usize],
            ),
            1.0 / 3.0,
        )
    };
    let mut out = m.clone();
    let mut cut = 0;
    for (&v, &r0) in centres.iter().zip(&radii) {
        let mut r = r0;
        for _ in 0..7 {
            let kept: Vec<[u32; 3]> = out
                .faces
                .iter()
                .filter(|f| dist(centroid(f), m.vertices[v]) > r)
                .copied()
                .collect();
            if kept.len() == out.faces.len() {
                break;
            }
            let trial = Mesh {
                vertices: out.vertices.clone(),
                faces: kept,
            };
            let rep = crate::validate(&trial);
            if rep.components == 1
                && rep.boundary_loops == cut + 1
                && rep.non_manifold_vertices == 0
            {
                out = trial;
                cut += 1;
                break;
            }
            r *= 0.75;
        }
    }
    // Noise along the normals (Box–Muller normal deviates).
    if d.noise > 0.0 {
        let normals = m.vertex_normals();
        for (v, n) in normals.iter().enumerate() {
            let (u1, u2): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
            let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
            out.vertices[v] = add(out.vertices[v], scale3(*n, z * d.noise * diag));
        }
    }
    if d.ordinary {
        out = ordinary(&out, d.seed ^ 0x5eed);
    }
    if d.floater {
        let (lo, hi) = m.bounds();
        let ball = shapes::icosphere(2);
        let base = out.vertices.len() as u32;
        let r = 0.02 * diag;
        let at = [
            hi[0] + 0.05 * diag,
            0.5 * (lo[1] + hi[1]),
            0.5 * (lo[2] + hi[2]),
        ];
        out.vertices
            .extend(ball.vertices.iter().map(|p| add(at, scale3(*p, r))));
        out.faces
            .extend(ball.faces.iter().map(|f| f.map(|v| v + base)));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::repair::{repair, RepairKind, RepairSettings};
    use crate::validate;

    #[test]
    fn ordinary_defects_are_repaired_back_to_the_clean_mesh() {
        let clean = shapes::blob(3);
        let bad = ordinary(&clean, 3);
        assert!(!validate(&bad).is_genus0_surface());
        let r = repair(&bad, &RepairSettings::default()).expect("repairable");
        let kinds: Vec<RepairKind> = r.log.iter().map(|a| a.kind).collect();
        assert_eq!(
            kinds,
            [
                RepairKind::DuplicateFaces,
                RepairKind::NonManifoldEdges,
                RepairKind::Orientation,
                RepairKind::UnreferencedVertices
            ]
        );
        assert_eq!(r.mesh.faces.len(), clean.faces.len());
        assert_eq!(&r.mesh.vertices[..], &clean.vertices[..]);
        // Same triangles with the same orientation (a flipped-back face may start at another corner).
        for (f, g) in r.mesh.faces.iter().zip(&clean.faces) {
            let rot = |x: [u32; 3]| (0..3).map(move |k| [x[k], x[(k + 1) % 3], x[(k + 2) % 3]]);
            assert!(rot(*f).any(|x| x == *g), "{f:?} vs {g:?}");
        }
    }

    #[test]
    fn scans_are_seeded_and_repairable_with_the_scan_settings() {
        let clean = shapes::blob(4);
        let d = ScanDamage::default();
        let s = scan(&clean, &d);
        assert_eq!(s, scan(&clean, &d));
        assert_ne!(
            s,
            scan(
                &clean,
                &ScanDamage {
                    seed: 1,
                    ..d.clone()
                }
            )
        );
        let r = repair(&s, &RepairSettings::for_scans()).expect("repairable scan");
        let holes = r
            .log
            .iter()
            .find(|a| a.kind == RepairKind::Holes)
            .expect("holes");
        assert_eq!(holes.count, d.holes);
        assert!(r.log.iter().any(|a| a.kind == RepairKind::Floaters));
        assert!(validate(&r.mesh).is_genus0_surface());
    }
}
