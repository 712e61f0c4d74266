//! `semmap ncs …`: Neural Convolutional Surfaces (library: `semmap::ncs`).

use std::path::Path;
use std::process::ExitCode;

use anyhow::{Context, Result};
use semmap::ncs;

use super::*;

pub(crate) fn ncs_cmd(what: NcsCommand) -> Result<ExitCode> {
    match what {
        NcsCommand::Fit {
            mesh,
            params,
            minutes,
            iterations,
            coarse_iterations,
            blocks,
            code_size,
            coarse_frequencies,
            batch_patches,
            lr_coarse,
            lr_fine,
            cones,
            map,
            side,
            plain,
            wrap,
            coarse_features,
            precision,
            device,
            seed,
            out,
        } => {
            semmap_models::set_device(match device {
                TorchDevice::Auto => None,
                TorchDevice::Cpu => Some(semmap_models::Device::Cpu),
                TorchDevice::Cuda => Some(semmap_models::Device::Cuda(0)),
            })?;
            let mut s = ncs::FitSettings {
                params,
                iterations,
                minutes,
                cones: cones.map(|c| [c[0], c[1], c[2]]),
                align: map.map(|map| ncs::Alignment { map, side }),
                precision: match precision {
                    PrecisionArg::Fp32 => ncs::Precision::Fp32,
                    PrecisionArg::Fp16 => ncs::Precision::Fp16,
                },
                plain,
                wrap,
                ..Default::default()
            };
            s.train.seed = seed;
            s.train.coarse_iterations = coarse_iterations;
            s.train.batch_patches = batch_patches;
            s.train.lr_fine = lr_fine;
            s.train.lr_coarse = lr_coarse;
            s.sizes.blocks = blocks;
            s.sizes.code_size = code_size;
            s.sizes.coarse_frequencies = coarse_frequencies;
            s.sizes.coarse_orbifold = coarse_features == CoarseFeatures::Orbifold;
            let bar = progress_bar(false, 1, &step_template("ncs"));
            let mut stage = String::new();
            let f = ncs::fit(&mesh, &s, &mut |what, i, n, loss| {
                if what != stage {
                    stage = what.to_string();
                    bar.set_length(n as u64);
                    bar.set_prefix(stage.clone());
                }
                bar.set_position(i as u64);
                bar.set_message(format!("{loss:.3e}"));
            })?;
            bar.finish_and_clear();
            ncs::save(&f.file, &out)?;
            let r = &f.report;
            println!(
                "{}: {} faces → {} patches (ρ {:.4}, {} halved), {} parameters, {} bytes ({:?}); {} steps in {:.0} s (+{:.0} s preparation); sample error mean {:.2e} (coarse alone {:.2e}), max {:.2e}; wrote {}",
                mesh.display(),
                r.faces,
                r.patches,
                r.radius,
                r.halved,
                r.parameters,
                f.file.to_bytes().len(),
                s.precision,
                r.train.iterations,
                r.train.seconds,
                r.prepare_seconds,
                r.sample_error_mean,
                r.coarse_error_mean,
                r.sample_error_max,
                out.display()
            );
            if let Some(a) = &f.file.header.aligned {
                println!(
                    "aligned on A's square of {} as side {:?} ({:.2} % of faces flipped by the pull-back)",
                    s.align.as_ref().map(|x| x.map.display().to_string()).unwrap_or_default(),
                    a.side,
                    a.flipped_percent
                );
            }
        }
        NcsCommand::Decode {
            model,
            resolution,
            coarse,
            out,
        } => {
            let (file, mut m) = ncs::load(&model)?;
            if coarse {
                m.detail_scale = 0.0;
            }
            let mesh = ncs::decode(&file, &m, resolution, false)?;
            save_mesh(&out, &mesh)?;
            println!(
                "{}: decoded at {resolution}² ({} vertices, {} faces{}); wrote {}",
                model.display(),
                mesh.vertices.len(),
                mesh.faces.len(),
                if coarse { ", coarse surface" } else { "" },
                out.display()
            );
        }
        NcsCommand::Edit {
            model,
            detail_scale,
            out,
        } => {
            let file = ncs::NcsFile::read(&model)?;
            let e = ncs::edit(&file, detail_scale)?;
            ncs::save(&e, &out)?;
            println!(
                "{}: detail scale {} → {}; wrote {}",
                model.display(),
                file.header.detail_scale,
                e.header.detail_scale,
                out.display()
            );
        }
        NcsCommand::Transfer {
            src,
            onto,
            keep_size,
            out,
        } => {
            let s = ncs::NcsFile::read(&src)?;
            let t = ncs::NcsFile::read(&onto)?;
            let size = if keep_size {
                ncs::DetailSize::Keep
            } else {
                ncs::DetailSize::Box
            };
            let (m, warnings) = ncs::transfer(&s, &t, size)?;
            for w in &warnings {
                eprintln!("warning: {w}");
            }
            // The result must load as a model.
            ncs::model_of(&m).context("the transferred model")?;
            ncs::save(&m, &out)?;
            println!(
                "{}'s detail on {}'s coarse shape (detail scale {:.3}{}); wrote {}",
                src.display(),
                onto.display(),
                m.header.detail_scale,
                if keep_size {
                    ", its size in the meshes' units kept"
                } else {
                    ""
                },
                out.display()
            );
        }
        NcsCommand::Eval {
            model,
            mesh,
            resolution,
            samples,
            json,
            error_map,
        } => {
            let is_model = model
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("ncs"));
            let text = if is_model {
                let r = ncs::evaluate(&model, &mesh, resolution, samples)?;
                print_eval(&model, &mesh, &r);
                if let Some(png) = &error_map {
                    let e = ncs::error_map(&model, &mesh, 512)?;
                    e.write_png(png)?;
                    println!(
                        "error map: {:.2} % of the square more than 1 % of the box off ({:.2} % within 0.15 of a corner, {:.2} % along a side), at most {:.4} at ({:.3}, {:.3}); normals off by over 30° on {:.2} % ({:.2} % within 0.15 of a corner, {:.2} % along a side); wrote {}",
                        e.missed_percent,
                        e.missed_at_corners_percent,
                        e.missed_at_sides_percent,
                        e.max,
                        e.max_at[0],
                        e.max_at[1],
                        e.creased_percent,
                        e.creased_at_corners_percent,
                        e.creased_at_sides_percent,
                        png.display()
                    );
                }
                serde_json::to_string_pretty(&r)?
            } else {
                // A mesh in place of a model: the same measures, for a simplified or compressed copy.
                if error_map.is_some() {
                    anyhow::bail!(
                        "{}: --error-map needs an .ncs model (a mesh has no global square)",
                        model.display()
                    );
                }
                let r = ncs::compare_meshes(&model, &mesh, samples)?;
                println!(
                    "{} against {} ({} samples, ×10³ of the unit box): point-to-surface Chamfer {:.3}, point-to-point {:.3}, normals {:.2}°; {} faces, {} bytes",
                    model.display(),
                    mesh.display(),
                    r.samples,
                    r.chamfer_p2s,
                    r.chamfer_p2p,
                    r.normal_degrees,
                    r.faces,
                    r.bytes
                );
                serde_json::to_string_pretty(&r)?
            };
            if let Some(j) = json {
                semmap::mesh::io::write_atomic(&j, text.as_bytes())?;
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn print_eval(model: &Path, mesh: &Path, r: &ncs::EvalReport) {
    println!(
        "{} against {} (decoded at {}², {} samples, ×10³ of the unit box): point-to-surface Chamfer {:.3} (coarse alone {:.3}), point-to-point {:.3}, normals {:.2}° (coarse {:.2}°); {} parameters, {} bytes",
        model.display(),
        mesh.display(),
        r.resolution,
        r.samples,
        r.chamfer_p2s,
        r.coarse_chamfer_p2s,
        r.chamfer_p2p,
        r.normal_degrees,
        r.coarse_normal_degrees,
        r.parameters,
        r.bytes
    );
}
