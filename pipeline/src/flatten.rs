//! `semmap param MESH --energy iso|conformal --out DIR`: a free-boundary parametrization of one
//! surface (thesis §3.3.2) — a disk as given, or a closed genus-0 mesh cut to a disk through three
//! cones spread by farthest points. Writes DIR/param.obj (the disk with its UVs, in the surface's
//! units), DIR/param.json ([`DiskReport`]) and DIR/param.png (the layout shaded by its distortion).
//!
//! `semmap param --analytic NAME` does the same for an analytic surface of the thesis (App. A.2,
//! [`semmap_models::analytic`]), meshed over its square at `--resolution`: by SLIM on that mesh, or
//! (`--method neural`) by the thesis' neural map h trained on the analytic surface itself through
//! the [`semmap_models::surface::Surface`] trait ([`semmap_models::flat`]), then measured on the
//! same mesh.
//!
//! ```no_run
//! use semmap::param::DiskSettings;
//! let run = semmap::flatten::run("face.obj".as_ref(), &DiskSettings::default(), |_, _| {})?;
//! semmap::flatten::write(&run, "out".as_ref())?;
//! println!("symmetric Dirichlet {:.3}", run.param.report.sd_mean);
//! # Ok::<(), semmap::flatten::FlattenError>(())
//! ```

use std::path::{Path, PathBuf};

use semmap_models::analytic::{Analytic, AnalyticSurface};
use semmap_models::flat::{fit_flat, FlatReport, FlatSamples, FlatSettings};
use semmap_models::Energy;

use crate::mesh::{io::write_atomic, validate::validate, Mesh, MeshError};
use crate::param::square::disk::{disk_start, measure};
use crate::param::{parametrize_disk, DiskEnergy, DiskParam, DiskSettings, ParamError};

#[derive(Debug, thiserror::Error)]
pub enum FlattenError {
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error("{path}: {source}")]
    Param { path: PathBuf, source: ParamError },
    #[error("{path}: {source}")]
    Picture {
        path: PathBuf,
        source: crate::picture::PictureError,
    },
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
    #[error("the neural map h: {0}")]
    Model(#[from] semmap_models::ModelError),
}

/// One parametrized surface and what the user should hear about it.
pub struct Flattened {
    /// The input file, or `analytic:NAME`.
    pub path: PathBuf,
    pub mesh: Mesh,
    pub param: DiskParam,
    pub settings: DiskSettings,
    /// The neural map's settings and training report (`--method neural`).
    pub neural: Option<(FlatSettings, FlatReport)>,
    /// E.g. a boundary that crosses itself (the layout is then not injective).
    pub warnings: Vec<String>,
}

/// Load `path`, check it is a clean surface (one component; no degenerate, duplicate, non-manifold
/// or inconsistently oriented faces — each refused with the first offender), and lay it flat.
pub fn run(
    path: &Path,
    s: &DiskSettings,
    progress: impl FnMut(usize, f64),
) -> Result<Flattened, FlattenError> {
    let mesh = load_surface(path)?;
    let param = parametrize_disk(&mesh, s, progress).map_err(|source| FlattenError::Param {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(finish(path.to_path_buf(), mesh, param, s, None))
}

/// Load `path` and check it is a clean surface (one component; no degenerate, duplicate,
/// non-manifold or inconsistently oriented faces — each refused with the first offender; genus 0
/// where it is closed).
pub(crate) fn load_surface(path: &Path) -> Result<Mesh, MeshError> {
    let (mesh, _) = crate::mesh::io::load_mesh(path)?;
    let v = validate(&mesh);
    v.require_manifold(path)?;
    v.require_connected(path)?;
    if v.boundary_edges == 0 {
        if let Some(g) = v.genus.filter(|&g| g != 0) {
            return Err(MeshError::Genus {
                path: path.to_path_buf(),
                genus: g,
            });
        }
    }
    Ok(mesh)
}

fn finish(
    path: PathBuf,
    mesh: Mesh,
    param: DiskParam,
    s: &DiskSettings,
    neural: Option<(FlatSettings, FlatReport)>,
) -> Flattened {
    let mut warnings = Vec::new();
    if param.report.flipped > 0 {
        warnings.push(format!(
            "{} triangles of the layout are flipped (the neural map folds there)",
            param.report.flipped
        ));
    }
    if param.report.boundary_overlaps > 0 {
        warnings.push(format!(
            "the layout's boundary crosses itself at {} place(s): not injective there \
             (a free boundary is not kept from overlapping itself)",
            param.report.boundary_overlaps
        ));
    }
    Flattened {
        path,
        mesh,
        param,
        settings: s.clone(),
        neural,
        warnings,
    }
}

/// An analytic surface meshed over its square [−1, 1]²: `n` × `n` cells, two triangles each
/// (counter-clockwise in (u, v)), vertex (i, j) at `kind.point(−1 + 2i/n, −1 + 2j/n)`.
pub fn analytic_mesh(kind: Analytic, n: usize) -> Mesh {
    let n = n.max(1);
    let v = analytic_grid_uvs(n)
        .map(|u| kind.point(u[0], u[1]))
        .collect();
    let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    let mut faces = Vec::with_capacity(2 * n * n);
    for j in 0..n {
        for i in 0..n {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    Mesh::new(v, faces)
}

/// The (u, v) of [`analytic_mesh`]'s vertices at `n` cells a side, in its order (row-major:
/// vertex j·(n+1) + i at (−1 + 2i/n, −1 + 2j/n)).
pub(crate) fn analytic_grid_uvs(n: usize) -> impl Iterator<Item = [f64; 2]> {
    let n = n.max(1);
    (0..(n + 1) * (n + 1)).map(move |k| {
        let (i, j) = (k % (n + 1), k / (n + 1));
        [
            -1.0 + 2.0 * i as f64 / n as f64,
            -1.0 + 2.0 * j as f64 / n as f64,
        ]
    })
}

/// How `run_analytic` lays the surface out.
#[derive(Clone, Debug)]
pub enum AnalyticMethod {
    /// SLIM on the meshed surface (as for a mesh file).
    Slim,
    /// The neural map h trained on the analytic surface (its energy follows `DiskSettings::energy`).
    Neural(FlatSettings),
}

/// Lay an analytic surface flat: meshed at `resolution` (the result's vertices and the measures'
/// triangles), by SLIM or by the neural map h.
pub fn run_analytic(
    kind: Analytic,
    resolution: usize,
    method: &AnalyticMethod,
    s: &DiskSettings,
    mut progress: impl FnMut(usize, f64),
) -> Result<Flattened, FlattenError> {
    let t0 = std::time::Instant::now();
    let name = format!("analytic:{}", Analytic::NAMES[kind as usize]);
    let path = PathBuf::from(&name);
    let mesh = analytic_mesh(kind, resolution);
    let err = |source| FlattenError::Param {
        path: path.clone(),
        source,
    };
    match method {
        AnalyticMethod::Slim => {
            let param = parametrize_disk(&mesh, s, progress).map_err(err)?;
            Ok(finish(path, mesh, param, s, None))
        }
        AnalyticMethod::Neural(fs) => {
            let mut fs = fs.clone();
            // The layout's energy, unless the neural map was asked for MIPS (SLIM's conformal).
            fs.energy = match (s.energy, fs.energy) {
                (_, Energy::Mips) => Energy::Mips,
                (DiskEnergy::Iso, _) => Energy::Iso,
                (DiskEnergy::Conformal, _) => Energy::Conformal,
            };
            // The domain is the square itself; samples spread by surface area (so that the loss is
            // the surface's mean distortion, as SLIM's energy is), seeded.
            let (cut, _, _) = disk_start(&mesh).map_err(err)?;
            let n = resolution.max(1);
            let domain: Vec<[f32; 2]> = analytic_grid_uvs(n)
                .map(|u| [u[0] as f32, u[1] as f32])
                .collect();
            let (uv, tri) = area_samples(&mesh, &domain, 200_000, fs.seed);
            let (h, report) = fit_flat(
                &AnalyticSurface(kind),
                &FlatSamples { uv: &uv, tri: &tri },
                &fs,
                &mut progress,
            )?;
            // Per disk vertex (the grid has no cut: disk vertex k is grid vertex to_input[k]).
            let at: Vec<[f32; 2]> = cut.to_input.iter().map(|&v| domain[v as usize]).collect();
            let uv: Vec<[f64; 2]> = h
                .map(&at)?
                .into_iter()
                .map(|p| [p[0] as f64, p[1] as f64])
                .collect();
            let mut r = measure(&mesh, &cut, &uv);
            r.energy = Some(s.energy);
            r.seconds = t0.elapsed().as_secs_f64();
            let param = DiskParam { cut, uv, report: r };
            Ok(finish(path, mesh, param, s, Some((fs, report))))
        }
    }
}

/// `n` domain points drawn by surface area: a triangle of `mesh` with probability ∝ its area, a
/// uniform point in it, mapped to the domain through `domain` (per mesh vertex).
fn area_samples(
    mesh: &Mesh,
    domain: &[[f32; 2]],
    n: usize,
    seed: u64,
) -> (Vec<[f32; 2]>, Vec<i64>) {
    let areas = mesh.face_areas();
    let mut cdf = Vec::with_capacity(areas.len());
    let mut acc = 0.0;
    for a in &areas {
        acc += a;
        cdf.push(acc);
    }
    let mut rng = seed.wrapping_add(0x51_7cc1_b727_220a);
    let mut next = || {
        rng = rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (rng >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut uv = Vec::with_capacity(n);
    let mut tri = Vec::with_capacity(n);
    for _ in 0..n {
        let r = next() * acc;
        let t = cdf.partition_point(|&c| c < r).min(areas.len() - 1);
        let (mut a, mut b) = (next(), next());
        if a + b > 1.0 {
            (a, b) = (1.0 - a, 1.0 - b);
        }
        let f = mesh.faces[t].map(|v| domain[v as usize]);
        let w = [1.0 - a - b, a, b];
        uv.push([0, 1].map(|c| (0..3).map(|k| w[k] as f32 * f[k][c]).sum::<f32>()));
        tri.push(t as i64);
    }
    (uv, tri)
}

/// Write DIR/param.obj, DIR/param.png and DIR/param.json (last), each atomically.
pub fn write(f: &Flattened, out: &Path) -> Result<(), FlattenError> {
    std::fs::create_dir_all(out).map_err(|source| MeshError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    write_atomic(&out.join("param.obj"), f.param.obj(&f.mesh).as_bytes())?;
    let png_path = out.join("param.png");
    let png = crate::param::draw::disk_png(&f.mesh, &f.param, 768).map_err(|source| {
        FlattenError::Picture {
            path: png_path.clone(),
            source,
        }
    })?;
    write_atomic(&png_path, &png)?;
    let mut j = serde_json::json!({
        "input": f.path.display().to_string(),
        "settings": f.settings,
        "report": f.param.report,
        "warnings": f.warnings,
    });
    if let Some((s, r)) = &f.neural {
        j["neural"] = serde_json::json!({ "settings": s, "training": r });
    }
    write_atomic(
        &out.join("param.json"),
        serde_json::to_string_pretty(&j)?.as_bytes(),
    )?;
    Ok(())
}
