//! `semmap onto MESH --analytic NAME [--landmarks L.txt] --out DIR`: a map from a surface onto an
//! analytic surface (thesis §3.3.4, Fig. 3.6). MESH — a disk, or a closed genus-0 mesh cut to one
//! through three spread cones — is laid on the square by Tutte's embedding (its boundary on the
//! sides by arc length, four corners at the quarters of the loop); the analytic surface f_B is
//! itself a map from the square ([`semmap_models::analytic`]); h: square → square is trained so that
//! Ψ = f_B ∘ h ∘ f_A⁻¹ has least conformal distortion (MIPS by default; the thesis' eq. 3.3 or the
//! isometric energy on request), with the
//! corners fixed, the boundary sliding along the sides (exactly: [`semmap_models::distil::OntoH`]),
//! no folds, and the landmarks held (a vertex or surface point of MESH and a point (u, v) of the
//! analytic surface's square, a line).
//!
//! Writes DIR/a_to_b.txt (per vertex of MESH its image on DIR/target.obj, the analytic surface
//! meshed at `resolution`), DIR/b_to_a.txt (per vertex of target.obj its preimage on MESH), both as
//! FORMATS.md's tables; DIR/a_on_target.obj (MESH's triangles at their images, with the images'
//! (u, v) as texture coordinates); DIR/target.ply (target.obj coloured by MESH's normals carried
//! over, as the thesis' figure shows them); DIR/onto.json ([`OntoReport`]).
//!
//! ```no_run
//! use semmap_models::analytic::Analytic;
//! let m = semmap::onto::run("face.obj".as_ref(), Analytic::Enneper, None,
//!     &semmap::onto::OntoSettings::default(), |_, _| {})?;
//! semmap::onto::write(&m, "out".as_ref())?;
//! println!("conformal (MIPS) {:.3}", m.report.conformal_mean);
//! # Ok::<(), semmap::onto::OntoError>(())
//! ```

use std::path::{Path, PathBuf};

use semmap_models::analytic::{Analytic, AnalyticSurface};
use semmap_models::distil::{fit_onto, OntoProblem};
use semmap_models::surface::PlSurface;

use crate::flatten::{analytic_grid_uvs, analytic_mesh};
use crate::landmarks::LandmarkError;
use crate::mesh::correspondence::blend;
use crate::mesh::io::{save_obj, save_ply, write_atomic};
use crate::mesh::topology::NONE;
use crate::mesh::{ClosestPoint, FacePoint, Mesh, MeshError, SurfacePoint};
use crate::param::square::disk::square_start;
use crate::param::square::{pl_map_energies, signed_area};
use crate::param::{CutMesh, ParamError, Uv, UvLocator};

#[derive(Debug, thiserror::Error)]
pub enum OntoError {
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error("{path}: {source}")]
    Param { path: PathBuf, source: ParamError },
    #[error(transparent)]
    Landmarks(#[from] LandmarkError),
    #[error("the map h: {0}")]
    Model(#[from] semmap_models::ModelError),
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
}

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct OntoSettings {
    pub fit: semmap_models::distil::OntoSettings,
    /// Cells per side of the analytic surface's mesh (target.obj, the tables' target).
    pub resolution: usize,
}

impl Default for OntoSettings {
    fn default() -> Self {
        OntoSettings {
            fit: Default::default(),
            resolution: 64,
        }
    }
}

/// What the map is, measured on MESH's triangles carried to their images (a piecewise-linear map
/// between MESH and the analytic surface).
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct OntoReport {
    pub vertices: usize,
    pub faces: usize,
    /// Whether MESH was closed and cut to a disk.
    pub cut: bool,
    /// Triangles with all three corners on one side of the square (no area in either square: they
    /// are left out of the training and of the measures).
    pub ears: usize,
    /// MIPS (σ₁/σ₂ + σ₂/σ₁)/2 (1 = conformal) and symmetric Dirichlet (4 = isometric, B scaled to
    /// A's area), area-weighted means and maxima over MESH's triangles; `start_*`: the same with h
    /// the identity (MESH's Tutte layout composed with the analytic surface), what h improves on.
    pub conformal_mean: f64,
    pub conformal_max: f64,
    pub sd_mean: f64,
    pub start_conformal_mean: f64,
    pub start_sd_mean: f64,
    /// Image triangles of non-positive area in the analytic surface's square (0: the map does not
    /// fold), ears left out.
    pub flipped: usize,
    /// Landmarks held: their number and the distance of each image from its target in the analytic
    /// surface's square (mean, max; the square is 2 wide).
    pub landmarks: usize,
    pub landmark_error_mean: f64,
    pub landmark_error_max: f64,
    /// Vertices of target.obj that could not be located in the image of MESH (0 for a map onto).
    pub unlocated: usize,
    pub training: semmap_models::distil::OntoReport,
    pub seconds: f64,
}

/// The map and what it was computed from.
pub struct OntoMap {
    pub path: PathBuf,
    pub mesh: Mesh,
    pub target: Analytic,
    /// The analytic surface meshed over its square ([`analytic_mesh`]).
    pub target_mesh: Mesh,
    pub cut: CutMesh,
    /// MESH's layout on the square and h's image of it (the analytic surface's (u, v)), per
    /// cut-mesh vertex.
    pub uv_a: Vec<Uv>,
    pub image_uv: Vec<Uv>,
    /// Per vertex of MESH its image on `target_mesh`, and per vertex of `target_mesh` its preimage.
    pub a_to_b: Vec<FacePoint>,
    pub b_to_a: Vec<FacePoint>,
    pub settings: OntoSettings,
    pub report: OntoReport,
}

/// Load MESH (a clean disk or closed genus-0 surface, as `semmap param` takes), read the landmarks
/// (`va u v` or `fa a0 a1 a2 u v` a line), train h and carry the map to both meshes.
pub fn run(
    path: &Path,
    target: Analytic,
    landmarks: Option<&Path>,
    s: &OntoSettings,
    mut progress: impl FnMut(usize, f64),
) -> Result<OntoMap, OntoError> {
    let t0 = std::time::Instant::now();
    let mesh = crate::flatten::load_surface(path)?;
    let marks = match landmarks {
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|source| LandmarkError::Io {
                path: p.to_path_buf(),
                source,
            })?;
            crate::landmarks::parse_domain_points(p, &text, &mesh)?
        }
        None => Vec::new(),
    };
    let (cut, was_closed, uv_a, ears) = square_start(&mesh).map_err(|source| OntoError::Param {
        path: path.to_path_buf(),
        source,
    })?;
    let pos: Vec<[f64; 3]> = cut
        .to_input
        .iter()
        .map(|&v| mesh.vertices[v as usize])
        .collect();
    let dev = semmap_models::device();
    let surface_a = PlSurface::new(&uv_a, &pos, &cut.faces, dev)?;
    let areas = mesh.face_areas();
    let tri_uv: Vec<[[f32; 2]; 3]> = cut
        .faces
        .iter()
        .map(|f| f.map(|v| f32uv(uv_a[v as usize])))
        .collect();
    let tri_area: Vec<f64> = cut
        .faces
        .iter()
        .zip(&areas)
        .map(|(f, &a)| {
            if signed_area(f.map(|v| uv_a[v as usize])) > 0.0 {
                a
            } else {
                0.0
            }
        })
        .collect();
    let target_mesh = analytic_mesh(target, s.resolution);
    let keypoint_uv_a: Vec<[f32; 2]> = marks
        .iter()
        .map(|(p, _)| f32uv(in_face(&cut, &uv_a, p.face, p.bary)))
        .collect();
    let keypoint_uv_b: Vec<[f32; 2]> = marks.iter().map(|(_, q)| f32uv(*q)).collect();
    let f_b = AnalyticSurface(target);
    let problem = OntoProblem {
        target: &f_b,
        pinv_a: surface_a.all_jacobian_pinvs(),
        tri_uv_a: tri_uv,
        tri_area_a: tri_area,
        jacobian_scale: (mesh.area() / target_mesh.area()).sqrt(),
        keypoint_uv_a: keypoint_uv_a.clone(),
        keypoint_uv_b,
    };
    let (h, training) = fit_onto(&problem, &s.fit, &mut progress)?;
    let image_uv: Vec<Uv> = h
        .map(&uv_a.iter().map(|u| f32uv(*u)).collect::<Vec<_>>())?
        .into_iter()
        .map(|p| [p[0] as f64, p[1] as f64])
        .collect();

    // Measures on MESH's triangles carried over. A closed mesh cut open has two images per seam
    // vertex: measure on the cut mesh's faces.
    let cut_mesh = Mesh::new(pos, cut.faces.clone());
    let measure = |uv: &[Uv]| -> (f64, f64, f64) {
        let img: Vec<[f64; 3]> = uv.iter().map(|u| target.point(u[0], u[1])).collect();
        let e = pl_map_energies(&cut_mesh, &img);
        let (mut w, mut c, mut d, mut cmax) = (0.0, 0.0, 0.0, 0.0f64);
        for ((sd, mips), (&a, &keep)) in e.iter().zip(areas.iter().zip(&problem.tri_area_a)) {
            if keep <= 0.0 || !sd.is_finite() || !mips.is_finite() {
                continue;
            }
            w += a;
            c += a * mips;
            d += a * sd;
            cmax = cmax.max(*mips);
        }
        let w = w.max(1e-300);
        (c / w, cmax, d / w)
    };
    let (conformal_mean, conformal_max, sd_mean) = measure(&image_uv);
    let (start_conformal_mean, _, start_sd_mean) = measure(&uv_a);
    let flipped = cut
        .faces
        .iter()
        .zip(&problem.tri_area_a)
        .filter(|(f, &keep)| keep > 0.0 && signed_area(f.map(|v| image_uv[v as usize])) <= 0.0)
        .count();
    let kerr: Vec<f64> = if marks.is_empty() {
        Vec::new()
    } else {
        h.map(&keypoint_uv_a)?
            .iter()
            .zip(&marks)
            .map(|(p, (_, q))| ((p[0] as f64 - q[0]).powi(2) + (p[1] as f64 - q[1]).powi(2)).sqrt())
            .collect()
    };

    // The tables.
    let closest = ClosestPoint::new(&mesh);
    let a_to_b: Vec<FacePoint> = (0..mesh.vertices.len())
        .map(|v| {
            let u = match cut.from_input[v] {
                NONE => match closest.query(mesh.vertices[v]) {
                    Some((SurfacePoint::Face { f, bary }, _)) => in_face(&cut, &image_uv, f, bary),
                    _ => [0.0, 0.0],
                },
                c => image_uv[c as usize],
            };
            grid_point(s.resolution, u)
        })
        .collect();
    let locator = UvLocator::new(&image_uv, &cut.faces);
    let mut unlocated = 0;
    let b_to_a: Vec<FacePoint> = analytic_grid_uvs(s.resolution)
        .map(|g| {
            let shrunk = [g[0] * (1.0 - 1e-9), g[1] * (1.0 - 1e-9)];
            match locator.locate(g).or_else(|| locator.locate(shrunk)) {
                Some((f, bary)) => FacePoint::new(f, bary),
                None => {
                    unlocated += 1;
                    FacePoint::new(0, [1.0 / 3.0; 3])
                }
            }
        })
        .collect();
    let report = OntoReport {
        vertices: mesh.vertices.len(),
        faces: mesh.faces.len(),
        cut: was_closed,
        ears,
        conformal_mean,
        conformal_max,
        sd_mean,
        start_conformal_mean,
        start_sd_mean,
        flipped,
        landmarks: marks.len(),
        landmark_error_mean: if kerr.is_empty() {
            0.0
        } else {
            kerr.iter().sum::<f64>() / kerr.len() as f64
        },
        landmark_error_max: kerr.iter().copied().fold(0.0, f64::max),
        unlocated,
        training,
        seconds: t0.elapsed().as_secs_f64(),
    };
    Ok(OntoMap {
        path: path.to_path_buf(),
        mesh,
        target,
        target_mesh,
        cut,
        uv_a,
        image_uv,
        a_to_b,
        b_to_a,
        settings: s.clone(),
        report,
    })
}

fn f32uv(u: Uv) -> [f32; 2] {
    [u[0] as f32, u[1] as f32]
}

/// The point at `bary` in face `f` of `cut`, from per-cut-vertex `uv`.
fn in_face(cut: &CutMesh, uv: &[Uv], f: u32, bary: [f64; 3]) -> Uv {
    blend(cut.faces[f as usize], bary, |v| uv[v])
}

/// The face of [`analytic_mesh`] (`n` cells a side) that holds (u, v), and the point's barycentrics
/// in it (cell (i, j) has faces 2(jn + i): (i, j), (i+1, j), (i+1, j+1) and 2(jn + i) + 1: (i, j),
/// (i+1, j+1), (i, j+1)).
fn grid_point(n: usize, u: Uv) -> FacePoint {
    let n = n.max(1);
    let cell = |x: f64| {
        let t = (x.clamp(-1.0, 1.0) + 1.0) * 0.5 * n as f64;
        let i = (t.floor() as usize).min(n - 1);
        (i, t - i as f64)
    };
    let ((i, a), (j, b)) = (cell(u[0]), cell(u[1]));
    let k = (j * n + i) as u32;
    if a >= b {
        FacePoint::new(2 * k, [1.0 - a, a - b, b])
    } else {
        FacePoint::new(2 * k + 1, [1.0 - b, a, b - a])
    }
}

/// Write the tables, target.obj, a_on_target.obj, target.ply and onto.json (last), each atomically.
pub fn write(m: &OntoMap, out: &Path) -> Result<(), OntoError> {
    std::fs::create_dir_all(out).map_err(|source| MeshError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    crate::metrics::write_table(&out.join("a_to_b.txt"), &m.a_to_b)?;
    crate::metrics::write_table(&out.join("b_to_a.txt"), &m.b_to_a)?;
    let grid: Vec<Uv> = analytic_grid_uvs(m.settings.resolution).collect();
    save_obj(&out.join("target.obj"), &m.target_mesh, Some(&grid))?;
    // MESH's triangles at their images, per cut-mesh vertex (a cut mesh's seam opens).
    let moved = Mesh::new(
        m.image_uv
            .iter()
            .map(|u| m.target.point(u[0], u[1]))
            .collect(),
        m.cut.faces.clone(),
    );
    save_obj(&out.join("a_on_target.obj"), &moved, Some(&m.image_uv))?;
    let normals = m.mesh.vertex_normals();
    let colours: Vec<[u8; 3]> = m
        .b_to_a
        .iter()
        .map(|p| {
            let n = p.blend(&m.mesh, |v| normals[v]);
            let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-12);
            n.map(|x| ((0.5 + 0.5 * x / l) * 255.0).round().clamp(0.0, 255.0) as u8)
        })
        .collect();
    save_ply(&out.join("target.ply"), &m.target_mesh, Some(&colours))?;
    let j = serde_json::json!({
        "input": m.path.display().to_string(),
        "target": Analytic::NAMES[m.target as usize],
        "settings": m.settings,
        "report": m.report,
    });
    write_atomic(
        &out.join("onto.json"),
        serde_json::to_string_pretty(&j)?.as_bytes(),
    )?;
    Ok(())
}
