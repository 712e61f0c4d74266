//! Fits whose global parametrizations are aligned through a saved map of `semmap A B`, so that
//! `semmap ncs transfer` moves detail between two different shapes (thesis ch. 5, detail transfer).
//!
//! Both fits are laid out on A's square: a mesh fitted as side A takes A's layout (each vertex at
//! the UV of its closest point on A's surface as the map was made on it); a mesh fitted as side B
//! takes, at each vertex, the UV on A's square of its preimage h⁻¹ — the same inverse as the pair's
//! B → A table. The same UV then means corresponding points on the two shapes, so SRC's patches
//! (charts of the square) sit on the corresponding part of TGT's coarse surface.
//!
//! The pulled-back layout is a triangle soup: each face keeps its own three corner UVs, unfolded
//! next to each other across the square's seams ([`crate::param::tiles::unfold_near`]), and folded
//! back into the square where it is sampled, as an orbifold layout is.

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use crate::mesh::{self, closest::ClosestPoint, FacePoint, Mesh, SurfacePoint};
use crate::pair::SavedMap;
use crate::param::square::{Uv, CORNERS};
use crate::param::{tiles, Cones, CutMesh, SquareParam, UvLocator};

use super::NcsError;

/// Which shape of the map a mesh is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    A,
    B,
}

impl std::str::FromStr for Side {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "a" => Ok(Side::A),
            "b" => Ok(Side::B),
            _ => Err(format!("{s:?}: the side is a or b")),
        }
    }
}

/// `semmap ncs fit --map DIR [--side a|b]`.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Alignment {
    /// The output folder of `semmap A B` (its `map_h.json` and `map_h.pt`).
    pub map: PathBuf,
    /// `None`: the side whose file has the mesh's bytes.
    pub side: Option<Side>,
}

/// What a fit was aligned through (in the file's header).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Aligned {
    /// Hash of the map's weights (`map_h.pt`): two fits through one map have the same.
    pub map: String,
    pub side: Side,
    /// Mean distance of the mesh's vertices to the map's side (share of its diagonal): 0 for the
    /// very file, small for a refined or remeshed copy.
    pub distance: f64,
    /// Faces whose pulled-back corners turn the other way (the share, %).
    pub flipped_percent: f64,
}

/// Vertices lying further than this from the map's surface (mean, share of its diagonal) are not
/// that surface.
const MAX_DISTANCE: f64 = 0.02;

/// The global parametrization of `mesh` (file `path`, in its file coordinates) on A's square of
/// the saved map `al.map`.
pub fn aligned_param(
    path: &Path,
    mesh: &Mesh,
    al: &Alignment,
) -> Result<(SquareParam, Aligned), NcsError> {
    let err = |what: String| NcsError::Invalid(format!("{}: {what}", al.map.display()));
    let descriptor = al.map.join("map_h.json");
    let text = std::fs::read_to_string(&descriptor).map_err(|e| {
        err(format!(
            "cannot read map_h.json ({e}): is this the output folder of `semmap A B`?"
        ))
    })?;
    let saved: SavedMap =
        serde_json::from_str(&text).map_err(|e| err(format!("not a saved map: {e}")))?;
    let side = match al.side {
        Some(s) => s,
        None => {
            let h = crate::pair::file_hash(path).map_err(|e| err(e.to_string()))?;
            match (h == saved.a.hash, h == saved.b.hash) {
                (true, false) => Side::A,
                (false, true) => Side::B,
                (true, true) => {
                    return Err(err(format!(
                        "{} is both A and B of this map: give --side a or b",
                        path.display()
                    )))
                }
                (false, false) => {
                    return Err(err(format!(
                        "{} is neither A nor B of this map: give --side a or b to fit it through its closest points on that shape",
                        path.display()
                    )))
                }
            }
        }
    };
    let loaded = SavedMap::load(&al.map).map_err(|e| err(e.to_string()))?;
    let weights =
        crate::pair::file_hash(&al.map.join(&saved.weights)).map_err(|e| err(e.to_string()))?;
    let (on, layout) = match side {
        Side::A => (&loaded.a, &loaded.layout_a),
        Side::B => (&loaded.b, &loaded.layout_b),
    };
    // Each vertex's closest point on the side's surface.
    let cp = ClosestPoint::new(on);
    let found: Vec<Option<(FacePoint, f64)>> = mesh
        .vertices
        .par_iter()
        .map(|&v| match cp.query(v)? {
            (SurfacePoint::Face { f, bary }, d) => Some((FacePoint::new(f, bary), d)),
            _ => None,
        })
        .collect();
    let mut points = Vec::with_capacity(found.len());
    let mut dsum = 0.0;
    for x in found {
        let (p, d) = x.ok_or_else(|| err("the map's surface has no faces".into()))?;
        points.push(p);
        dsum += d;
    }
    let distance = dsum / mesh.vertices.len().max(1) as f64 / on.diagonal().max(1e-300);
    if distance > MAX_DISTANCE {
        return Err(err(format!(
            "{} is not side {:?} of this map: its vertices lie {:.1} % of the diagonal from that surface on average",
            path.display(),
            side,
            100.0 * distance
        )));
    }
    let on_a = match side {
        Side::A => points,
        Side::B => crate::map::apply_inverse(
            &loaded.h,
            &loaded.a,
            &loaded.layout_a,
            &loaded.layout_b,
            &points,
        )
        .map_err(|e| err(e.to_string()))?,
    };
    let mut uv: Vec<Uv> = on_a
        .iter()
        .map(|p| loaded.layout_a.uv_in_face(p.face, p.bary))
        .collect();
    // The side's cones, as the mesh's nearest vertices, sit exactly on their corners of the square
    // (root (1, 1), a (−1, 1), c (1, −1)): h⁻¹ is least sure there, and a fan around a cone closes
    // only about the corner itself.
    let nearest = |x: u32| -> u32 {
        let p = on.vertices[x as usize];
        (0..mesh.vertices.len())
            .min_by(|&i, &j| {
                mesh::dist(mesh.vertices[i], p).total_cmp(&mesh::dist(mesh.vertices[j], p))
            })
            .unwrap_or(0) as u32
    };
    let k = layout.cut.cones;
    let cones = Cones {
        root: nearest(k.root),
        a: nearest(k.a),
        c: nearest(k.c),
    };
    for (v, corner) in [(cones.root, 0), (cones.a, 1), (cones.c, 3)] {
        uv[v as usize] = CORNERS[corner];
    }
    // The soup: per face, the corner farthest from every cone (where copies of a point are far
    // apart) first, the others unfolded next to it.
    let from_cones = |p: Uv| {
        CORNERS
            .iter()
            .map(|k| (p[0] - k[0]).hypot(p[1] - k[1]))
            .fold(f64::INFINITY, f64::min)
    };
    // The way A's layout turns its faces (the pull-back keeps it): what breaks ties at cones.
    let sign = {
        let a = &loaded.layout_a;
        let s: f64 = (0..loaded.a.faces.len() as u32)
            .map(|f| crate::param::square::signed_area(a.face_uvs(f)).signum())
            .sum();
        if s >= 0.0 {
            1.0
        } else {
            -1.0
        }
    };
    let mut soup_uv = Vec::with_capacity(3 * mesh.faces.len());
    let mut to_input = Vec::with_capacity(3 * mesh.faces.len());
    let mut faces = Vec::with_capacity(mesh.faces.len());
    let mut flipped = 0usize;
    let mut worst = 0.0f64;
    for face in &mesh.faces {
        let c = face.map(|v| uv[v as usize]);
        let r = (0..3)
            .max_by(|&i, &j| from_cones(c[i]).total_cmp(&from_cones(c[j])))
            .unwrap_or(0);
        let t = tiles::unfold_triangle(c, r, sign);
        // Turned over, beyond the rounding of a sliver's area when it is turned into the square.
        let area = crate::param::square::signed_area(t);
        worst = worst.min(area * sign);
        if area * sign < -1e-12 {
            flipped += 1;
        }
        let base = soup_uv.len() as u32;
        for k in 0..3 {
            soup_uv.push(t[k]);
            to_input.push(face[k]);
        }
        faces.push([base, base + 1, base + 2]);
    }
    let mut from_input = vec![crate::mesh::topology::NONE; mesh.vertices.len()];
    for (c, &v) in to_input.iter().enumerate().rev() {
        from_input[v as usize] = c as u32;
    }
    let cut = CutMesh {
        cones,
        to_input,
        from_input,
        faces,
        boundary: Vec::new(),
        corners: [0; 4],
        path_a: Vec::new(),
        path_c: Vec::new(),
    };
    let cover = tiles::Cover::of_layout(&soup_uv, &cut.faces);
    let locator = UvLocator::new(&cover.uv, &cover.faces);
    let flipped_percent = 100.0 * flipped as f64 / mesh.faces.len().max(1) as f64;
    tracing::info!(
        "ncs: aligned on A's square of {} as side {side:?} ({flipped_percent:.2} % of faces flipped, most negative area {worst:.2e}; vertices {:.2e} of the diagonal off)",
        al.map.display(),
        distance
    );
    Ok((
        SquareParam {
            cut,
            uv: soup_uv,
            seams: Vec::new(),
            report: loaded.layout_a.report.clone(),
            orbifold: true,
            cover,
            locator,
        },
        Aligned {
            map: weights,
            side,
            distance,
            flipped_percent,
        },
    ))
}
