//! `semmap bench …`: benchmarks and measurements against the benchmark datasets (docs/BENCHMARKS.md).

mod heading;
mod matches;
mod orient;
mod param;
mod register;
mod scale;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use semmap::mesh::{self, shapes};

use super::*;
use heading::{bench_heading, Lift};
use matches::{bench_cones, bench_matches};
use orient::{bench_align, bench_orient, bench_up};
use param::bench_param;
use register::bench_register;
use scale::bench_scale;

/// `semmap bench …`: one benchmark.
pub(crate) fn run_bench(what: Bench) -> Result<ExitCode> {
    match what {
        Bench::Matches {
            dataset,
            up,
            variants,
            models,
            up_b,
            pairs,
            sample,
        } => bench_matches(&dataset, up, up_b, &variants, &models, pairs, sample),
        Bench::Register {
            dataset,
            out,
            pairs,
            only,
            clean,
        } => bench_register(&dataset, &out, pairs, &only, clean),
        Bench::Scale {
            a,
            b,
            out,
            faces,
            full_up_to,
            gt_a,
            gt_b,
            extra,
        } => bench_scale(
            &a,
            &b,
            &out,
            &faces,
            full_up_to,
            gt_a.as_deref().zip(gt_b.as_deref()),
            &extra,
        ),
        Bench::Vit {
            sizes,
            models,
            repeat,
        } => {
            let sizes: Vec<usize> = sizes
                .split(',')
                .map(|s| s.parse())
                .collect::<Result<_, _>>()?;
            for m in or_default_model(models)? {
                semmap::bench::vit(&m, &sizes, repeat)?;
            }
            Ok(ExitCode::SUCCESS)
        }
        Bench::Param {
            meshes,
            slim_iterations,
            json,
        } => bench_param(&meshes, slim_iterations, json.as_deref()),
        Bench::Cones {
            dataset,
            matches,
            patches,
        } => bench_cones(&dataset, &matches, &patches),
        Bench::Align {
            dataset,
            up,
            variants,
            pairs,
        } => bench_align(&dataset, up, &variants, pairs),
        Bench::Orient {
            dataset,
            up,
            pairs,
            views,
            sample,
            search,
        } => bench_orient(&dataset, up, pairs, &views, sample, &search),
        Bench::Heading {
            dataset,
            up,
            pairs,
            views,
            sample,
            out,
            pick_only,
            lift_elevations,
            lift_samples,
            lift_sigma,
            lift_matching_output,
        } => bench_heading(
            &dataset,
            up,
            pairs,
            &views,
            sample,
            out.as_deref(),
            pick_only,
            &Lift {
                elevations: lift_elevations,
                samples: lift_samples,
                sigma: lift_sigma,
                purpose: if lift_matching_output {
                    semmap_onnx::Purpose::Matching
                } else {
                    semmap_onnx::Purpose::Alignment
                },
            },
        ),
        Bench::Up {
            datasets,
            up,
            reference,
        } => bench_up(&datasets, &up, reference.as_deref()),
        Bench::Surface {
            meshes,
            variants,
            json,
        } => {
            let mut ms = Vec::new();
            for p in mesh_files(&meshes)? {
                let m = load_genus0(&p, None)?;
                let name = p
                    .file_stem()
                    .map_or(String::new(), |s| s.to_string_lossy().into_owned());
                ms.push((name, m));
            }
            let variants: Vec<String> = variants.split(',').map(str::to_owned).collect();
            let rows = semmap::surfaces::bench(&ms, &variants)?;
            if let Some(j) = json {
                mesh::write_atomic(&j, serde_json::to_string_pretty(&rows)?.as_bytes())?;
            }
            Ok(ExitCode::SUCCESS)
        }
        Bench::Render {
            mesh,
            size,
            views,
            repeat,
            spp,
        } => {
            let m = match &mesh {
                Some(p) => load_checked(p)?,
                None => shapes::blob(6),
            };
            let name = mesh
                .as_ref()
                .map_or("blob(6)".to_string(), |p| p.display().to_string());
            semmap::bench::render(&m, &name, size, views, repeat, spp)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// The models a benchmark runs: those given, else the default model.
pub(crate) fn or_default_model(models: Vec<PathBuf>) -> Result<Vec<PathBuf>> {
    Ok(if models.is_empty() {
        vec![semmap_onnx::default_model_path()?]
    } else {
        models
    })
}
