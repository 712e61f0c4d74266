//! `semmap bench param`: cut and square layouts of genus-0 meshes.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Result;

use super::super::*;
use semmap::mesh;

pub(crate) fn bench_param(
    paths: &[PathBuf],
    slim_iterations: usize,
    json: Option<&Path>,
) -> Result<ExitCode> {
    let mut meshes = Vec::new();
    for p in mesh_files(paths)? {
        let (m, _) = mesh::load_mesh(&p)?;
        if mesh::validate::validate(&m).require_genus0(&p).is_err() {
            println!("skip {} (not a closed genus-0 surface)", p.display());
            continue;
        }
        meshes.push((
            p.file_stem()
                .map_or(String::new(), |s| s.to_string_lossy().into_owned()),
            m,
        ));
    }
    let rows = semmap::bench::param(&meshes, slim_iterations);
    let mut ok = Vec::new();
    for (r, (name, _)) in rows.into_iter().zip(&meshes) {
        match r {
            Ok(r) => ok.push(r),
            Err(e) => println!("{name}: FAILED: {e}"),
        }
    }
    let med = |f: &dyn Fn(&semmap::bench::ParamRow) -> f64| {
        semmap::eval::median(&mut ok.iter().map(f).collect::<Vec<_>>())
    };
    if !ok.is_empty() {
        println!(
            "median over {} shapes: cut {:.1} ms, Tutte {:.1} ms SD {:.2}, SLIM {:.1} ms SD {:.2} (max SD median: Tutte {:.1}, SLIM {:.1}); flipped total {}, seam error max {:.1e}",
            ok.len(),
            med(&|r| r.cut_ms),
            med(&|r| r.tutte_ms),
            med(&|r| r.tutte.sd_mean),
            med(&|r| r.slim_ms),
            med(&|r| r.slim.sd_mean),
            med(&|r| r.tutte.sd_max),
            med(&|r| r.slim.sd_max),
            ok.iter().map(|r| r.slim.flipped + r.tutte.flipped).sum::<usize>(),
            ok.iter().map(|r| r.slim.seam_error.max(r.tutte.seam_error)).fold(0.0, f64::max)
        );
    }
    if let Some(j) = json {
        mesh::write_atomic(j, serde_json::to_string_pretty(&ok)?.as_bytes())?;
    }
    Ok(ExitCode::SUCCESS)
}
