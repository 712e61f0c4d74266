//! The map stage: from two square parametrizations and fuzzy matches to the distilled map h
//! (`semmap_models::distil`, libtorch), then the vertex-to-surface tables both ways and the metrics the
//! tool computes without ground truth (Inv, Bij) — and Acc when ground truth is given.

use rayon::prelude::*;
use rstar::primitives::GeomWithData;
use rstar::RTree;
use semmap_models::distil::{distil, DistilReport, DistilSettings, MapH, MapProblem};
use semmap_models::neural::NeuralSurface;
use semmap_models::surface::{PlSurface, Surface};

use crate::matching::FuzzyMatch;
use crate::mesh::{cross, dot, sub, ClosestPoint, Mesh, SurfacePoint};
use crate::param::{SquareParam, Uv};

#[derive(Debug, thiserror::Error)]
pub enum MapError {
    #[error(transparent)]
    Model(#[from] semmap_models::ModelError),
    #[error(transparent)]
    Geodesic(#[from] crate::geodesic::GeodesicError),
    #[error("{0}")]
    Other(String),
}

/// A point of one mesh as the image of a vertex of the other: input face and barycentrics.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Image {
    pub face: u32,
    pub bary: [f64; 3],
}

/// The map both ways and its self-checks.
#[derive(Clone, Debug, serde::Serialize)]
pub struct MapResult {
    pub a_to_b: Vec<Image>,
    pub b_to_a: Vec<Image>,
    /// Percent of A's triangles whose image on B is inverted (FORMATS.md: the triangle through the
    /// images of its corners against B's normal where its centroid lands).
    pub inv_percent: f64,
    /// Percent of A's triangles where the continuous map reverses orientation (det J_h ≤ 0 at the
    /// centroid). The discrete measure above also counts triangles whose corner images are far apart
    /// on a curved part of B, where the chord triangle's normal says little.
    pub inv_jacobian_percent: f64,
    /// Mean distance, ÷ √area(A), from each vertex of A to its round trip A → B → A (Euclidean; the
    /// geodesic is the same at these distances).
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
fn locate_clamped(p: &SquareParam, uv: Uv) -> Image {
    match locate_in_square(p, uv) {
        Some((t, bary)) => Image {
            face: p.cover.face[t as usize],
            bary,
        },
        // The square is covered by the layout, so this only happens on a bad locator; keep the
        // nearest corner's face rather than fail the whole map.
        None => Image {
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
fn locate32(p: &SquareParam, u: &[f32; 2]) -> Image {
    locate_clamped(p, [u[0] as f64, u[1] as f64])
}

/// Distil the map from A to B and evaluate it. `a` and `b` are the meshes as parametrized (any
/// scale: B is normalized to the unit box inside, as the reference does). B's surface in the match
/// term is the exact piecewise-linear map, or `neural_b` (fitted to B in the unit box:
/// [`crate::surfaces::fit_for_map`]); the tables are located on B's layout either way.
#[allow(clippy::too_many_arguments)]
pub fn map_pair(
    a: &Mesh,
    b: &Mesh,
    pa: &SquareParam,
    pb: &SquareParam,
    matches: &[FuzzyMatch],
    s: &DistilSettings,
    neural_b: Option<&NeuralSurface>,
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
    let jac_a = surface_a.all_jacobians();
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
    let match_uv_a: Vec<[f32; 2]> = matches
        .iter()
        .map(|m| f32uv(pa.uv_in_face(m.face_a, m.bary_a.map(|x| x as f64))))
        .collect();
    let match_q_b: Vec<[f32; 3]> = matches
        .iter()
        .map(|m| {
            SurfacePoint::Face {
                f: m.face_b,
                bary: m.bary_b.map(|x| x as f64),
            }
            .position(&bn)
            .map(|x| x as f32)
        })
        .collect();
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
        jac_a,
        tri_uv_a,
        tri_area_a,
        match_uv_a,
        match_q_b,
        seam_a,
    };
    let (h, training) = distil(&problem, s, progress)?;

    // A → B: every vertex of A.
    let uv_a: Vec<[f32; 2]> = vertex_uvs(a, pa).into_iter().map(f32uv).collect();
    let img_uv = h.map(&uv_a)?;
    let a_to_b: Vec<Image> = img_uv.par_iter().map(|u| locate32(pb, u)).collect();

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
    let b_to_a: Vec<Image> = pre
        .par_iter()
        .zip(&res)
        .zip(&start)
        .map(|((u, &r), s)| locate32(pa, if r > 1e-4 { s } else { u }))
        .collect();

    // Inv: the image of each A triangle (its own corner UVs, so seam triangles stay whole) against
    // B's normal where its centroid lands.
    let corners: Vec<[f32; 2]> = (0..a.faces.len() as u32)
        .flat_map(|f| pa.face_uvs(f).map(f32uv))
        .collect();
    let corner_img = h.map(&corners)?;
    let centroids: Vec<[f32; 2]> = (0..a.faces.len())
        .map(|f| f32uv(pa.uv_in_face(f as u32, [1.0 / 3.0; 3])))
        .collect();
    let centroid_img = h.map(&centroids)?;
    let pos_on_b = |u: &[f32; 2]| {
        let im = locate32(pb, u);
        SurfacePoint::Face {
            f: im.face,
            bary: im.bary,
        }
        .position(b)
    };
    let inverted = (0..a.faces.len())
        .into_par_iter()
        .filter(|&f| {
            let q = [0, 1, 2].map(|k| pos_on_b(&corner_img[3 * f + k]));
            let n = cross(sub(q[1], q[0]), sub(q[2], q[0]));
            let face_b = locate32(pb, &centroid_img[f]).face;
            dot(n, b.face_normal_scaled(face_b as usize)) < 0.0
        })
        .count();
    // The same question asked of the continuous map: det J_h < 0 at the triangle's centroid (both
    // layouts preserve orientation, so this is the sign of Ψ's Jacobian).
    let inverted_jacobian = h
        .jacobian_dets(&centroids)?
        .iter()
        .filter(|&&d| d <= 0.0)
        .count();
    // Bij: A → B → A round trip of every vertex.
    let back_targets: Vec<[f32; 2]> = a_to_b
        .iter()
        .map(|im| f32uv(pb.uv_in_face(im.face, im.bary)))
        .collect();
    let (back, _) = h.invert(&back_targets, &uv_a, 12)?;
    let sa = a.area().sqrt();
    let bij = back
        .par_iter()
        .enumerate()
        .map(|(v, u)| {
            let im = locate32(pa, u);
            crate::mesh::dist(
                SurfacePoint::Face {
                    f: im.face,
                    bary: im.bary,
                }
                .position(a),
                a.vertices[v],
            ) / sa
        })
        .sum::<f64>()
        / a.vertices.len().max(1) as f64;
    Ok((
        h,
        MapResult {
            a_to_b,
            b_to_a,
            inv_percent: 100.0 * inverted as f64 / a.faces.len().max(1) as f64,
            inv_jacobian_percent: 100.0 * inverted_jacobian as f64 / a.faces.len().max(1) as f64,
            bij,
            inverse_residual_max: res.iter().copied().fold(0.0f32, f32::max) as f64,
            inverse_failures: res.iter().filter(|&&r| r > 1e-4).count(),
            training,
        },
    ))
}

/// `f b0 b1 b2` per line (FORMATS.md), written atomically.
pub fn write_table(path: &std::path::Path, images: &[Image]) -> Result<(), crate::mesh::MeshError> {
    use std::fmt::Write;
    let mut s = String::with_capacity(images.len() * 40);
    for im in images {
        let _ = writeln!(
            s,
            "{} {:.9} {:.9} {:.9}",
            im.face, im.bary[0], im.bary[1], im.bary[2]
        );
    }
    crate::mesh::write_atomic(path, s.as_bytes())
}

/// Acc: geodesic error on B (Steiner geodesics, ×100 / √area(B)) of the images of A's ground-truth
/// landmarks, on a seeded sample of up to `sample` landmarks.
pub fn accuracy(
    b: &Mesh,
    a_to_b: &[Image],
    gt_a: &[u32],
    gt_b: &[u32],
    sample: usize,
    seed: u64,
) -> Result<crate::eval::ErrorStats, MapError> {
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    let mut idx: Vec<usize> = (0..gt_a.len().min(gt_b.len())).collect();
    idx.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
    idx.truncate(sample);
    let geo = crate::geodesic::SteinerGeodesics::new(b, 2)?;
    let scale = 100.0 / b.area().sqrt();
    let errs = idx
        .par_iter()
        .map(|&k| {
            let im = a_to_b[gt_a[k] as usize];
            let d = geo.distance_to(
                &SurfacePoint::Vertex(gt_b[k]),
                &[SurfacePoint::Face {
                    f: im.face,
                    bary: im.bary,
                }],
            )?;
            Ok(scale * d[0])
        })
        .collect::<Result<Vec<f64>, crate::geodesic::GeodesicError>>()?;
    Ok(crate::eval::stats(errs))
}
