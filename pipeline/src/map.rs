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
    /// How unevenly the table A → B stretches A's triangles onto B
    /// ([`crate::metrics::area_distortion`], as `semmap eval` computes it).
    pub area_distortion: crate::metrics::AreaDistortion,
    /// Largest residual of the inverse map on B's vertices (UV units), and how many exceed 1e-4.
    pub inverse_residual_max: f64,
    pub inverse_failures: usize,
    pub training: DistilReport,
    /// The tables untangled ([`crate::untangle`]; A → B, B → A): the metrics above are those of
    /// the tables as untangled. `None`: the tables are h's own.
    pub untangled: Option<[crate::untangle::Untangled; 2]>,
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

/// A's side of a map problem: its surface over the square cover, the pseudo-inverses of its
/// Jacobians, its UV triangles with their 3D areas inside the square, and its seam points.
pub(crate) struct SideA {
    pub(crate) surface: PlSurface,
    tri_uv: Vec<[[f32; 2]; 3]>,
    tri_area: Vec<f64>,
    seam: Vec<([f32; 2], u8)>,
}

/// The positions of a layout's cover vertices on `m`.
fn cover_positions(p: &SquareParam, m: &Mesh) -> Vec<[f64; 3]> {
    p.cover
        .vertex
        .iter()
        .map(|&c| m.vertices[p.cut.to_input[c as usize] as usize])
        .collect()
}

impl SideA {
    pub(crate) fn new(a: &Mesh, pa: &SquareParam) -> Result<Self, MapError> {
        let dev = semmap_models::device();
        let surface = PlSurface::new(&pa.cover.uv, &cover_positions(pa, a), &pa.cover.faces, dev)?;
        let tri_uv = pa
            .cover
            .faces
            .iter()
            .map(|f| f.map(|v| f32uv(pa.cover.uv[v as usize])))
            .collect();
        let areas_a = a.face_areas();
        let tri_area = pa
            .cover
            .face
            .iter()
            .zip(&pa.cover.inside)
            .map(|(&f, &inside)| areas_a[f as usize] * inside)
            .collect();
        let b_ = &pa.cut.boundary;
        let [_, ia, ir, ic] = pa.cut.corners;
        let seam = if pa.orbifold {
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
        Ok(SideA {
            surface,
            tri_uv,
            tri_area,
            seam,
        })
    }

    /// The map problem from A to a B (`surface_b` with its locator), given matches and keypoints as
    /// (UVs on A, points on B).
    pub(crate) fn problem<'a>(
        &self,
        surface_b: &'a dyn Surface,
        locate_b: &'a (dyn Fn(&[[f32; 2]]) -> Vec<i64> + Sync),
        jacobian_scale: f64,
        matches: (Vec<[f32; 2]>, Vec<[f32; 3]>),
        keypoints: (Vec<[f32; 2]>, Vec<[f32; 3]>),
    ) -> MapProblem<'a> {
        MapProblem {
            surface_b,
            locate_b,
            pinv_a: self.surface.all_jacobian_pinvs(),
            tri_uv_a: self.tri_uv.clone(),
            tri_area_a: self.tri_area.clone(),
            match_uv_a: matches.0,
            match_q_b: matches.1,
            jacobian_scale,
            keypoint_uv_a: keypoints.0,
            keypoint_q_b: keypoints.1,
            seam_a: self.seam.clone(),
        }
    }
}

/// B's side: the mesh normalized to the unit box (as the reference does) and its exact surface over
/// the square cover.
pub(crate) struct SideB {
    pub(crate) normalized: Mesh,
    pub(crate) surface: PlSurface,
}

impl SideB {
    pub(crate) fn new(b: &Mesh, pb: &SquareParam) -> Result<Self, MapError> {
        let mut normalized = b.clone();
        normalized.normalize_unit_box();
        let surface = PlSurface::new(
            &pb.cover.uv,
            &cover_positions(pb, &normalized),
            &pb.cover.faces,
            semmap_models::device(),
        )?;
        Ok(SideB {
            normalized,
            surface,
        })
    }
}

/// UV → cover triangle on a layout (the locator a map problem's B needs).
pub(crate) fn locator(pb: &SquareParam) -> impl Fn(&[[f32; 2]]) -> Vec<i64> + Sync + '_ {
    move |uv: &[[f32; 2]]| -> Vec<i64> {
        uv.par_iter()
            .map(|u| locate_in_square(pb, [u[0] as f64, u[1] as f64]).map_or(0, |x| x.0) as i64)
            .collect()
    }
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
    let side_a = SideA::new(a, pa)?;
    let side_b = SideB::new(b, pb)?;
    let locate_b = locator(pb);
    let uv_a = |ms: &[Correspondence]| -> Vec<[f32; 2]> {
        ms.iter()
            .map(|m| f32uv(pa.uv_in_face(m.a.face, m.a.bary)))
            .collect()
    };
    let q_b = |ms: &[Correspondence]| -> Vec<[f32; 3]> {
        ms.iter()
            .map(|m| m.b.position(&side_b.normalized).map(|x| x as f32))
            .collect()
    };
    let surface: &dyn Surface = match neural_b {
        Some(n) => n,
        None => &side_b.surface,
    };
    let problem = side_a.problem(
        surface,
        &locate_b,
        (a.area() / side_b.normalized.area()).sqrt(),
        (uv_a(matches), q_b(matches)),
        (uv_a(keypoints), q_b(keypoints)),
    );
    let (h, training) = distil_from(&problem, s, start, progress)?;

    // A → B: every vertex of A.
    let uv_a: Vec<[f32; 2]> = vertex_uvs(a, pa).into_iter().map(f32uv).collect();
    let img_uv = h.map(&uv_a)?;
    let a_to_b: Vec<FacePoint> = img_uv
        .par_iter()
        .map(|u| crate::metrics::as_written(&locate32(pb, u)))
        .collect();

    // B → A: invert h at B's vertex UVs.
    let targets: Vec<[f32; 2]> = vertex_uvs(b, pb).into_iter().map(f32uv).collect();
    let (pre, res) = invert_at(&h, pa, &uv_a, &img_uv, &targets)?;
    let b_to_a: Vec<FacePoint> = pre.iter().map(crate::metrics::as_written).collect();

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
    let area_distortion = crate::metrics::area_distortion(a, b, &a_to_b);
    Ok((
        h,
        MapResult {
            a_to_b,
            b_to_a,
            inv_percent,
            collapsed_percent,
            inv_jacobian_percent: 100.0 * inverted_jacobian as f64 / a.faces.len().max(1) as f64,
            bij,
            area_distortion,
            inverse_residual_max: res.iter().copied().fold(0.0f32, f32::max) as f64,
            inverse_failures: res.iter().filter(|&&r| r > 1e-4).count(),
            training,
            untangled: None,
        },
    ))
}

/// h⁻¹ at `targets` (UVs of B's square): where each lands on A, and Newton's residual there. Newton
/// starts from the A point (of `uv_a`, whose images are `img_uv`) whose image is nearest; where it
/// does not reach the target (h need not cover every point of B's square) that A point is taken.
fn invert_at(
    h: &MapH,
    pa: &SquareParam,
    uv_a: &[[f32; 2]],
    img_uv: &[[f32; 2]],
    targets: &[[f32; 2]],
) -> Result<(Vec<FacePoint>, Vec<f32>), MapError> {
    let tree = RTree::bulk_load(
        img_uv
            .iter()
            .enumerate()
            .map(|(i, u)| GeomWithData::new([u[0] as f64, u[1] as f64], i))
            .collect(),
    );
    let start: Vec<[f32; 2]> = targets
        .iter()
        .map(|u| {
            tree.nearest_neighbor([u[0] as f64, u[1] as f64])
                .map_or([0.0, 0.0], |n| uv_a[n.data])
        })
        .collect();
    let (pre, res) = h.invert(targets, &start, 12)?;
    let points = pre
        .par_iter()
        .zip(&res)
        .zip(&start)
        .map(|((u, &r), s)| locate32(pa, if r > 1e-4 { s } else { u }))
        .collect();
    Ok((points, res))
}

/// The inverse of [`apply`]: h⁻¹ at points of B given as face + barycentrics of B's mesh `b` as laid
/// out in `pb`, their preimages on A (`a`, laid out in `pa`), as `semmap A B`'s B → A table is made
/// at B's vertices.
pub fn apply_inverse(
    h: &MapH,
    a: &Mesh,
    pa: &SquareParam,
    pb: &SquareParam,
    points: &[FacePoint],
) -> Result<Vec<FacePoint>, MapError> {
    let uv_a: Vec<[f32; 2]> = vertex_uvs(a, pa).into_iter().map(f32uv).collect();
    let img_uv = h.map(&uv_a)?;
    let targets: Vec<[f32; 2]> = points
        .iter()
        .map(|p| f32uv(pb.uv_in_face(p.face, p.bary)))
        .collect();
    Ok(invert_at(h, pa, &uv_a, &img_uv, &targets)?.0)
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
