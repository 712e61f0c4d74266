//! Helpers the commands share: loading and checking meshes, parsing view and grid options, the default ViT.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use semmap::mesh;

pub(crate) fn parse_views(s: &str) -> Result<Vec<semmap_render::View>> {
    Ok(match s {
        "alignment" => semmap_render::alignment_views(12),
        "matching" => semmap_render::matching_views(20, 10),
        other => {
            let (p, t) = other.split_once('x').with_context(|| {
                format!("--views {other}: expected alignment, matching or PxT (e.g. 8x4)")
            })?;
            let p: usize = p
                .parse()
                .with_context(|| format!("--views {other}: bad heading count"))?;
            let t: usize = t
                .parse()
                .with_context(|| format!("--views {other}: bad tilt count"))?;
            if p == 0 || t == 0 {
                bail!("--views {other}: counts must be positive");
            }
            if t == 1 {
                semmap_render::alignment_views(p)
            } else {
                semmap_render::matching_views(p, t)
            }
        }
    })
}

/// Load a mesh and check it is a usable triangle mesh for rendering (any genus; no NaN, no bad index).
pub(crate) fn load_checked(path: &Path) -> Result<mesh::Mesh> {
    let (m, _) = mesh::load_mesh(path)?;
    Ok(m)
}

pub(crate) fn save_mesh(path: &Path, m: &mesh::Mesh) -> Result<()> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("obj") => mesh::save_obj(path, m, None)?,
        Some("ply") => mesh::save_ply(path, m, None)?,
        _ => bail!("{}: output must end in .obj or .ply", path.display()),
    }
    Ok(())
}

/// Load a mesh that the method can use (closed, manifold, genus 0), rotated so `up` is +y.
pub(crate) fn load_genus0(path: &Path, up: Option<mesh::UpAxis>) -> Result<mesh::Mesh> {
    upright(semmap::pair::load_genus0(path)?, up)
}

/// The mesh rotated so that its `up` axis becomes +y (unchanged without one).
pub(crate) fn upright(mut m: mesh::Mesh, up: Option<mesh::UpAxis>) -> Result<mesh::Mesh> {
    if let Some(axis) = up {
        semmap::rotate_mesh(&mut m, &axis.rotation());
    }
    Ok(m)
}

/// Fuzzy matches from `semmap matches`, checked to name faces of these two meshes.
pub(crate) fn load_pair_matches(
    path: &Path,
    a: &mesh::Mesh,
    b: &mesh::Mesh,
) -> Result<Vec<semmap::matching::Correspondence>> {
    let ms = semmap::mesh::correspondence::load(path)?;
    if let Some(x) = ms
        .iter()
        .find(|x| x.a.face as usize >= a.faces.len() || x.b.face as usize >= b.faces.len())
    {
        bail!(
            "{}: a match names face {} of A / {} of B, but the meshes have {} / {} faces: matches of other shapes?",
            path.display(),
            x.a.face,
            x.b.face,
            a.faces.len(),
            b.faces.len()
        );
    }
    Ok(ms)
}

pub(crate) fn parse_grid(s: &str) -> Result<(usize, usize)> {
    let (p, t) = s
        .split_once('x')
        .with_context(|| format!("--views {s}: expected PxT, e.g. 20x10"))?;
    let p: usize = p.parse().with_context(|| format!("--views {s}"))?;
    let t: usize = t.parse().with_context(|| format!("--views {s}"))?;
    if p == 0 || t == 0 {
        bail!("--views {s}: counts must be positive");
    }
    Ok((p, t))
}

/// The default model with its built-in spec, as the benchmarks use it.
pub(crate) fn default_vit() -> Result<semmap_onnx::Vit> {
    Ok(semmap_onnx::Vit::load(
        &semmap_onnx::default_model_path()?,
        semmap_onnx::ModelSpec::dinov2_default(),
        0,
    )?)
}

/// Mesh files named directly, or every mesh in a folder's `shapes/` (or the folder itself).
pub(crate) fn mesh_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let d = if p.join("shapes").is_dir() {
                p.join("shapes")
            } else {
                p.clone()
            };
            let mut v: Vec<PathBuf> = std::fs::read_dir(&d)
                .with_context(|| format!("{}", d.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    matches!(
                        p.extension().and_then(|e| e.to_str()),
                        Some("obj" | "ply" | "off")
                    )
                })
                .collect();
            v.sort();
            out.extend(v);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

/// The progress-bar template of a training stage.
pub(crate) fn step_template(what: &str) -> String {
    format!("{what} {{bar:40}} {{pos}}/{{len}} steps, loss {{msg}} (eta {{eta}})")
}

/// A progress bar of `len` steps drawn with `template` (hidden when quiet).
pub(crate) fn progress_bar(quiet: bool, len: usize, template: &str) -> indicatif::ProgressBar {
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(len as u64)
    };
    bar.set_style(indicatif::ProgressStyle::with_template(template).expect("template"));
    bar
}
