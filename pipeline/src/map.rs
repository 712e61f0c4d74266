//! The map stage: from two square parametrizations and fuzzy matches to the distilled map h
//! (`semmap_models::distil`, libtorch), then the vertex-to-surface tables both ways, scored by
//! [`crate::metrics`] (Inv, Bij), and the map evaluated at any surface point of A ([`apply`]).

use rayon::prelude::*;
use rstar::primitives::GeomWithData;
use rstar::RTree;
use semmap_models::distil::{distil_from, DistilReport, DistilSettings, MapH, MapProblem};
use semmap_models::neural::NeuralSurface;
use semmap_models::surface::{PlSurface, Surface};

use crate::matching::Correspondence;
use crate::mesh::{ClosestPoint, FacePoint, Mesh, SurfacePoint};
use crate::param::{SquareParam, Uv};

#[derive(Debug, thiserror::Error)]
pub enum MapError {
    #[error(transparent)]
    Model(#[from] semmap_models::ModelError),
}

/// The map both ways and its self-checks.
#[derive(Clone, Debug, serde::Serialize)]
pub struct MapResult {
    pub a_to_b: Vec<FacePoint>,
    pub b_to_a: Vec<FacePoint>,
    /// Percent of A's triangles whose image on B is inverted, from the tables
    /// ([`crate::metrics::inv`], as `semmap eval` computes it).
    pub inv_percent: f64,
    /// Percent of A's triangles whose corner images collapse to a point or a line (counted apart).
    pub collapsed_percent: f64,
    /// Percent of A's triangles where the continuous map reverses orientation (det J_h ≤ 0 at the
    /// centroid). The discrete measure above also counts triangles whose corner images are far apart
    /// on a curved part of B, where the chord triangle's normal says little.
    pub inv_jacobian_percent: f64,
    /// Mean distance, ÷ √area(A), from each vertex of A to its round trip A → B → A through the
    /// tables ([`crate::metrics::bij`], as `semmap eval` computes it).
    pub bij: f64,
    /// Largest residual of the inverse map on B's vertices (UV units), and how many exceed 1e-4.
    pub inverse_residual_max: f64,
    pub inverse_failures: usize,
    pub training: DistilReport,
}

/// The cover triangle and barycentrics at `uv`, pulling points a hair outside the square
/// (rounding) back in.
fn locate_in_square(p: &SquareParam, uv: Uv) -> Option<(u32, [f64; 3])> {
    let q = [uv[0].clamp(-1.0, 1.0), uv[1].clamp(-1.0, 1.0)];
    p.locate_cover(q)
        .or_else(|| p.locate_cover([q[0] * (1.0 - 1e-9), q[1] * (1.0 - 1e-9)]))
}

/// Locate `uv` on a layout (input face and barycentrics), as [`locate_in_square`].
fn locate_clamped(p: &SquareParam, uv: Uv) -> FacePoint {
    match locate_in_square(p, uv) {
        Some((t, bary)) => FacePoint {
            face: p.cover.face[t as usize],
            bary,
        },
        // The square is covered by the layout, so this only happens on a bad locator; keep the
        // nearest corner's face rather than fail the whole map.
        None => FacePoint {
            face: 0,
            bary: [1.0 / 3.0; 3],
        },
    }
}

/// UV of every input vertex (its first copy; an unreferenced vertex takes its closest surface point).
fn vertex_uvs(m: &Mesh, p: &SquareParam) -> Vec<Uv> {
    let closest = ClosestPoint::new(m);
    (0..m.vertices.len())
        .map(|v| {
            let c = p.cut.from_input[v];
            if c != crate::mesh::topology::NONE {
                p.vertex_uv(c)
            } else {
                match closest.query(m.vertices[v]) {
                    Some((SurfacePoint::Face { f, bary }, _)) => p.uv_in_face(f, bary),
                    _ => [0.0, 0.0],
                }
            }
        })
        .collect()
}

fn f32uv(u: Uv) -> [f32; 2] {
    [u[0] as f32, u[1] as f32]
}

/// [`locate_clamped`] for an `f32` UV (the map's output).
fn locate32(p: &SquareParam, u: &[f32; 2]) -> FacePoint {
    locate_clamped(p, [u[0] as f64, u[1] as f64])
}

/// Distil the map from A to B and evaluate it. `a` and `b` are the meshes as parametrized (any
/// scale: B is normalized to the unit box inside, as the reference does). B's surface in the match
/// term is the exact piecewise-linear map, or `neural_b` (fitted to B in the unit box:
/// [`crate::surfaces::fit_for_map`]); the tables are located on B's layout either way. `start`: a map
/// to start the distillation from (the refinement's second pass), else the identity. `keypoints`:
/// user landmarks, held every step and never filtered ([`crate::landmarks`]).
#[allow(clippy::too_many_arguments)]
pub fn map_pair(
    a: &Mesh,
    b: &Mesh,
    pa: &SquareParam,
    pb: &SquareParam,
    matches: &[Correspondence],
    keypoints: &[Correspondence],
    s: &DistilSettings,
    neural_b: Option<&NeuralSurface>,
    start: Option<&MapH>,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<(MapH, MapResult), MapError> {
    let dev = semmap_models::device();
    let mut bn = b.clone();
    bn.normalize_unit_box();
    // Both surfaces over their square covers (the layouts themselves unless orbifold).
    let cover_positions = |p: &SquareParam, m: &Mesh| -> Vec<[f64; 3]> {
        p.cover
            .vertex
            .iter()
            .map(|&c| m.vertices[p.cut.to_input[c as usize] as usize])
            .collect()
    };
    let surface_b = PlSurface::new(
        &pb.cover.uv,
        &cover_positions(pb, &bn),
        &pb.cover.faces,
        dev,
    )?;
    let surface_a = PlSurface::new(&pa.cover.uv, &cover_positions(pa, a), &pa.cover.faces, dev)?;
    let pinv_a = surface_a.all_jacobian_pinvs();
    let locate_b = |uv: &[[f32; 2]]| -> Vec<i64> {
        uv.par_iter()
            .map(|u| locate_in_square(pb, [u[0] as f64, u[1] as f64]).map_or(0, |x| x.0) as i64)
            .collect()
    };
    let tri_uv_a: Vec<[[f32; 2]; 3]> = pa
        .cover
        .faces
        .iter()
        .map(|f| f.map(|v| f32uv(pa.cover.uv[v as usize])))
        .collect();
    let areas_a = a.face_areas();
    let tri_area_a: Vec<f64> = pa
        .cover
        .face
        .iter()
        .zip(&pa.cover.inside)
        .map(|(&f, &inside)| areas_a[f as usize] * inside)
        .collect();
    let uv_a = |ms: &[Correspondence]| -> Vec<[f32; 2]> {
        ms.iter()
            .map(|m| f32uv(pa.uv_in_face(m.a.face, m.a.bary)))
            .collect()
    };
    let q_b = |ms: &[Correspondence]| -> Vec<[f32; 3]> {
        ms.iter()
            .map(|m| m.b.position(&bn).map(|x| x as f32))
            .collect()
    };
    let (match_uv_a, match_q_b) = (uv_a(matches), q_b(matches));
    let (keypoint_uv_a, keypoint_q_b) = (uv_a(keypoints), q_b(keypoints));
    let b_ = &pa.cut.boundary;
    let [_, ia, ir, ic] = pa.cut.corners;
    let seam_a: Vec<([f32; 2], u8)> = if pa.orbifold {
        crate::param::tiles::side_points(ia, ic - ir)
            .into_iter()
            .map(|(u, cone)| (f32uv(u), cone))
            .collect()
    } else {
        (0..ia)
            .map(|i| (f32uv(pa.uv[b_[i] as usize]), 1u8))
            .chain((ir..ic).map(|i| (f32uv(pa.uv[b_[i] as usize]), 3u8)))
            .collect()
    };
    let surface: &dyn Surface = match neural_b {
        Some(n) => n,
        None => &surface_b,
    };
    let problem = MapProblem {
        surface_b: surface,
        locate_b: &locate_b,
        pinv_a,
        tri_uv_a,
        tri_area_a,
        match_uv_a,
        match_q_b,
        jacobian_scale: (a.area() / bn.area()).sqrt(),
        keypoint_uv_a,
        keypoint_q_b,
        seam_a,
    };
    let (h, training) = distil_from(&problem, s, start, progress)?;

    // A → B: every vertex of A.
    let uv_a: Vec<[f32; 2]> = vertex_uvs(a, pa).into_iter().map(f32uv).collect();
    let img_uv = h.map(&uv_a)?;
    let a_to_b: Vec<FacePoint> = img_uv
        .par_iter()
        .map(|u| crate::metrics::as_written(&locate32(pb, u)))
        .collect();

    // B → A: invert h at B's vertex UVs, starting from the A vertex whose image is nearest.
    let tree = RTree::bulk_load(
        img_uv
            .iter()
            .enumerate()
            .map(|(i, u)| GeomWithData::new([u[0] as f64, u[1] as f64], i))
            .collect(),
    );
    let uv_b = vertex_uvs(b, pb);
    let start: Vec<[f32; 2]> = uv_b
        .iter()
        .map(|u| {
            tree.nearest_neighbor(*u)
                .map_or([0.0, 0.0], |n| uv_a[n.data])
        })
        .collect();
    let targets: Vec<[f32; 2]> = uv_b.into_iter().map(f32uv).collect();
    let (pre, res) = h.invert(&targets, &start, 12)?;
    // Where Newton does not reach the target (h need not cover every point of B's square), take the
    // A point whose image is nearest.
    let b_to_a: Vec<FacePoint> = pre
        .par_iter()
        .zip(&res)
        .zip(&start)
        .map(|((u, &r), s)| crate::metrics::as_written(&locate32(pa, if r > 1e-4 { s } else { u })))
        .collect();

    let centroids: Vec<[f32; 2]> = (0..a.faces.len())
        .map(|f| f32uv(pa.uv_in_face(f as u32, [1.0 / 3.0; 3])))
        .collect();
    // The same question asked of the continuous map: det J_h < 0 at the triangle's centroid (both
    // layouts preserve orientation, so this is the sign of Ψ's Jacobian).
    let inverted_jacobian = h
        .jacobian_dets(&centroids)?
        .iter()
        .filter(|&&d| d <= 0.0)
        .count();
    let (inv_percent, collapsed_percent) = crate::metrics::inv(a, b, &a_to_b);
    let bij = crate::metrics::bij(a, b, &a_to_b, &b_to_a);
    Ok((
        h,
        MapResult {
            a_to_b,
            b_to_a,
            inv_percent,
            collapsed_percent,
            inv_jacobian_percent: 100.0 * inverted_jacobian as f64 / a.faces.len().max(1) as f64,
            bij,
            inverse_residual_max: res.iter().copied().fold(0.0f32, f32::max) as f64,
            inverse_failures: res.iter().filter(|&&r| r > 1e-4).count(),
            training,
        },
    ))
}

/// The map h evaluated at points of A given as input face + barycentrics (any surface point, not
/// only vertices): their images on B, as input face + barycentrics. `pa`, `pb` are the layouts the
/// map was distilled on (rebuilt from the saved cones: [`crate::pair::SavedMap`]).
pub fn apply(
    h: &MapH,
    pa: &SquareParam,
    pb: &SquareParam,
    points: &[FacePoint],
) -> Result<Vec<FacePoint>, MapError> {
    let uv: Vec<[f32; 2]> = points
        .iter()
        .map(|p| f32uv(pa.uv_in_face(p.face, p.bary)))
        .collect();
    Ok(h.map(&uv)?.par_iter().map(|u| locate32(pb, u)).collect())
}
