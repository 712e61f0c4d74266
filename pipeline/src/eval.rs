//! Evaluation against ground-truth correspondences (`.vts`, 1-based vertex lists).

use std::path::Path;

use rand::seq::SliceRandom;
use rand::SeedableRng;

use crate::geodesic::HeatSolver;
use crate::matching::{Correspondence, FacePoint};
use crate::mesh::{dist, Mesh, MeshError, SurfacePoint};

/// Read a `.vts` file: one 1-based vertex index per line → 0-based indices, checked against `n_vertices`.
pub fn load_vts(path: &Path, n_vertices: usize) -> Result<Vec<u32>, MeshError> {
    let text = std::fs::read_to_string(path).map_err(|source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_vts(path, &text, n_vertices)
}

/// [`load_vts`] on text already read (from `path`, for the errors).
pub fn parse_vts(path: &Path, text: &str, n_vertices: usize) -> Result<Vec<u32>, MeshError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.is_empty() {
            continue;
        }
        let v: i64 = t.parse().map_err(|_| MeshError::Parse {
            path: path.to_path_buf(),
            line: i + 1,
            msg: format!("'{t}' is not a vertex index"),
        })?;
        if v < 1 || v as usize > n_vertices {
            return Err(MeshError::Parse {
                path: path.to_path_buf(),
                line: i + 1,
                msg: format!("vertex index {v} is out of range: the mesh has {n_vertices} vertices (1-based)"),
            });
        }
        out.push((v - 1) as u32);
    }
    Ok(out)
}

/// Error statistics in units of 100 × geodesic distance / √area(B).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct ErrorStats {
    pub n: usize,
    pub median: f64,
    pub mean: f64,
    /// Fraction under 10 (×100 / √area).
    pub under_10: f64,
}

/// Median of a non-empty sample (mean of the two middle values for an even count); sorts `xs`.
pub fn median(xs: &mut [f64]) -> f64 {
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    if n % 2 == 1 {
        xs[n / 2]
    } else {
        0.5 * (xs[n / 2 - 1] + xs[n / 2])
    }
}

pub fn stats(mut e: Vec<f64>) -> ErrorStats {
    if e.is_empty() {
        return ErrorStats::default();
    }
    let n = e.len();
    ErrorStats {
        n,
        median: median(&mut e),
        mean: e.iter().sum::<f64>() / n as f64,
        under_10: e.iter().filter(|&&x| x < 10.0).count() as f64 / n as f64,
    }
}

/// The thesis' Table 4.2 form of the matches: unique (face on A, face on B) pairs, each at its two face
/// centroids.
pub fn face_pairs(matches: &[Correspondence]) -> Vec<Correspondence> {
    let mut seen = std::collections::HashSet::with_capacity(matches.len());
    // The centroid in single precision, as the match files store barycentrics.
    let c = [f64::from(1.0f32 / 3.0); 3];
    matches
        .iter()
        .filter(|m| seen.insert((m.a.face, m.b.face)))
        .map(|m| Correspondence {
            a: FacePoint::new(m.a.face, c),
            b: FacePoint::new(m.b.face, c),
            ..*m
        })
        .collect()
}

/// Geodesic error of fuzzy matches against a ground-truth correspondence: for a sample of up to
/// `sample` matches (seeded), the point on A is assigned to the nearest ground-truth landmark on A
/// (Euclidean, normally a vertex of its face); the error is the heat-method geodesic distance on B
/// from that landmark's partner to the match's point on B, ×100 / √area(B).
pub fn match_errors(
    matches: &[Correspondence],
    a: &Mesh,
    b: &Mesh,
    gt_a: &[u32],
    gt_b: &[u32],
    sample: usize,
    seed: u64,
) -> Result<Vec<f64>, crate::geodesic::GeodesicError> {
    let mut idx: Vec<usize> = (0..matches.len()).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    idx.shuffle(&mut rng);
    idx.truncate(sample);
    // Landmark lookup on A: R-tree of landmark positions.
    let tree = rstar::RTree::bulk_load(
        gt_a.iter()
            .enumerate()
            .map(|(k, &v)| rstar::primitives::GeomWithData::new(a.vertices[v as usize], k))
            .collect(),
    );
    let heat = HeatSolver::new(b, 1.0)?;
    let scale = 100.0 / b.area().sqrt();
    // Group by target landmark to reuse heat solves.
    let mut jobs: Vec<(u32, SurfacePoint)> = idx
        .iter()
        .filter_map(|&i| {
            let m = &matches[i];
            let k = tree.nearest_neighbor(m.a.position(a))?.data;
            Some((gt_b[k], m.b.surface_point()))
        })
        .collect();
    jobs.sort_by_key(|j| j.0);
    let mut out = Vec::with_capacity(jobs.len());
    let mut i = 0;
    while i < jobs.len() {
        let t = jobs[i].0;
        let d = heat.distance(&[SurfacePoint::Vertex(t)])?;
        while i < jobs.len() && jobs[i].0 == t {
            let q = jobs[i].1;
            let g: f64 = q.weights(b).iter().map(|&(v, w)| w * d[v as usize]).sum();
            // The heat method is not exact near the source; never report less than the straight line.
            out.push(scale * g.max(dist(q.position(b), b.vertices[t as usize])));
            i += 1;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vts_is_one_based_and_checked() {
        let d = tempfile::tempdir().expect("tmp");
        let p = d.path().join("a.vts");
        std::fs::write(&p, "1\n3\n\n2\n").expect("write");
        assert_eq!(load_vts(&p, 3).expect("load"), vec![0, 2, 1]);
        std::fs::write(&p, "1\n4\n").expect("write");
        let e = load_vts(&p, 3).expect_err("out of range").to_string();
        assert!(
            e.contains("a.vts:2") && e.contains("index 4") && e.contains("3 vertices"),
            "{e}"
        );
    }

    #[test]
    fn median_of_odd_and_even_samples() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(stats(vec![1.0, 20.0, 3.0]).median, 3.0);
    }
}
