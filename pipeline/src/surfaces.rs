//! Neural surfaces of a square parametrization (`semmap_models::neural`): the data they are fitted
//! to, their distance to the mesh, and the fit benchmark.

use rayon::prelude::*;
use semmap_models::neural::{FitData, FitOptimizer, FitReport, NeuralSettings, NeuralSurface};

use crate::mesh::{ClosestPoint, Mesh};
use crate::param::square::rotate_cw;
use crate::param::{SquareParam, Uv, CORNERS};

/// The layout's triangles (UV and 3D corners, `m` as given: pass the mesh in the units the surface
/// should have) and its seam pairs, as the fit wants them.
pub fn fit_data(m: &Mesh, p: &SquareParam) -> FitData {
    let f32uv = |u: Uv| [u[0] as f32, u[1] as f32];
    let seams = if p.orbifold {
        // The square's sides are not cut edges here: pairs of points spread along them, a top and a
        // bottom one in turn.
        let n = p.seams.len().max(2) / 2;
        let sides = crate::param::tiles::side_points(n, n);
        let (top, bottom) = sides.split_at(n);
        top.iter()
            .zip(bottom)
            .flat_map(|(t, b)| [t, b])
            .map(|&(u, cone)| (f32uv(u), f32uv(rotate_cw(u, CORNERS[cone as usize]))))
            .collect()
    } else {
        p.seams
            .iter()
            .map(|s| {
                (
                    f32uv(p.uv[s.first as usize]),
                    f32uv(p.uv[s.second as usize]),
                )
            })
            .collect()
    };
    FitData {
        tri_uv: p
            .cover
            .faces
            .iter()
            .map(|f| f.map(|v| f32uv(p.cover.uv[v as usize])))
            .collect(),
        tri_pos: p
            .cover
            .face
            .iter()
            .map(|&f| m.faces[f as usize].map(|v| m.vertices[v as usize].map(|x| x as f32)))
            .collect(),
        inside: p.cover.inside.iter().map(|&x| x as f32).collect(),
        seams,
    }
}

/// B's neural surface as the map stage uses it: fitted to B's layout with B in the unit box.
pub fn fit_for_map(
    b: &Mesh,
    pb: &SquareParam,
    s: &NeuralSettings,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<(NeuralSurface, FitReport), semmap_models::ModelError> {
    let mut bn = b.clone();
    bn.normalize_unit_box();
    NeuralSurface::fit(&fit_data(&bn, pb), s, semmap_models::device(), progress)
}

/// Distance from the neural surface to the mesh, ÷ the mesh's bounding-box diagonal: mean and max
/// over an n × n grid of the square (closest points on the mesh).
pub fn distance_to_mesh(
    m: &Mesh,
    f: &NeuralSurface,
    n: usize,
) -> Result<(f64, f64), semmap_models::ModelError> {
    let uv: Vec<[f32; 2]> = (0..n * n)
        .map(|k| {
            let (i, j) = (k % n, k / n);
            [
                -1.0 + 2.0 * (i as f32 + 0.5) / n as f32,
                -1.0 + 2.0 * (j as f32 + 0.5) / n as f32,
            ]
        })
        .collect();
    let pts = f.points_of(&uv)?;
    let closest = ClosestPoint::new(m);
    let d: Vec<f64> = pts
        .par_iter()
        .map(|p| {
            let q = p.map(|x| x as f64);
            closest.query(q).map_or(f64::INFINITY, |(_, d)| d)
        })
        .collect();
    let diag = m.diagonal().max(1e-30);
    Ok((
        d.iter().sum::<f64>() / d.len().max(1) as f64 / diag,
        d.iter().copied().fold(0.0, f64::max) / diag,
    ))
}

/// Errors of the neural-surface helpers.
#[derive(Debug, thiserror::Error)]
pub enum SurfaceError {
    #[error("surface variant {variant:?}: bad part {part:?} (expected WIDTHxBLOCKS/fFREQ/ITERATIONS/adam|rmsprop/LR/BATCH/WNORMAL)")]
    Variant { variant: String, part: String },
    #[error(transparent)]
    Param(#[from] crate::param::ParamError),
    #[error(transparent)]
    Model(#[from] semmap_models::ModelError),
}

/// Settings from `WIDTHxBLOCKS/fFREQ/ITERATIONS/OPTIMIZER/LR/BATCH/WNORMAL` (e.g.
/// `64x3/f2/3000/adam/3e-3/1024/0.1`, the defaults); missing parts keep the defaults.
pub fn parse_variant(v: &str) -> Result<NeuralSettings, SurfaceError> {
    let mut s = NeuralSettings::default();
    for (k, part) in v.split('/').enumerate() {
        let bad = || SurfaceError::Variant {
            variant: v.to_string(),
            part: part.to_string(),
        };
        match k {
            0 => {
                let (w, b) = part.split_once('x').ok_or_else(bad)?;
                s.width = w.parse().map_err(|_| bad())?;
                s.blocks = b.parse().map_err(|_| bad())?;
            }
            1 => s.frequencies = part.trim_start_matches('f').parse().map_err(|_| bad())?,
            2 => s.iterations = part.parse().map_err(|_| bad())?,
            3 => {
                s.optimizer = match part {
                    "adam" => FitOptimizer::Adam,
                    "rmsprop" => FitOptimizer::RmsProp,
                    _ => return Err(bad()),
                }
            }
            4 => s.lr = part.parse().map_err(|_| bad())?,
            5 => s.batch = part.parse().map_err(|_| bad())?,
            6 => s.w_normal = part.parse().map_err(|_| bad())?,
            _ => return Err(bad()),
        }
    }
    Ok(s)
}

/// One row of `semmap bench surface`.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SurfaceRow {
    pub shape: String,
    pub variant: String,
    pub fit: FitReport,
    pub mesh_mean: f64,
    pub mesh_max: f64,
}

/// Fit every variant to every mesh (unit box; cones spread by farthest points) and print fidelity
/// against time.
pub fn bench(
    meshes: &[(String, Mesh)],
    variants: &[String],
) -> Result<Vec<SurfaceRow>, SurfaceError> {
    let settings: Vec<NeuralSettings> = variants
        .iter()
        .map(|v| parse_variant(v))
        .collect::<Result<_, _>>()?;
    println!(
        "{:<28} {:<24} {:>8} {:>7} {:>10} {:>10} {:>9} {:>10} {:>10} {:>9}",
        "shape",
        "variant",
        "params",
        "s",
        "mean ‰",
        "max ‰",
        "normal °",
        "mesh mean ‰",
        "mesh max ‰",
        "seam ‰"
    );
    let mut rows = Vec::new();
    for (name, m) in meshes {
        let mut m = m.clone();
        m.normalize_unit_box();
        let topo = crate::mesh::Topology::new(&m);
        let p = SquareParam::for_shape(&m, &topo, &Default::default())?;
        let data = fit_data(&m, &p);
        for (v, s) in variants.iter().zip(&settings) {
            let (f, fit) = NeuralSurface::fit(&data, s, semmap_models::device(), &mut |_, _| {})?;
            let (mesh_mean, mesh_max) = distance_to_mesh(&m, &f, 200)?;
            println!(
                "{:<28} {:<24} {:>8} {:>7.1} {:>10.3} {:>10.2} {:>9.2} {:>10.3} {:>10.2} {:>9.3}",
                name,
                v,
                fit.parameters,
                fit.seconds,
                1e3 * fit.mean_error,
                1e3 * fit.max_error,
                fit.mean_normal_degrees,
                1e3 * mesh_mean,
                1e3 * mesh_max,
                1e3 * fit.seam_error
            );
            rows.push(SurfaceRow {
                shape: name.clone(),
                variant: v.clone(),
                fit,
                mesh_mean,
                mesh_max,
            });
        }
    }
    Ok(rows)
}
