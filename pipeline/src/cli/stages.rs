//! The single-stage subcommands (`check`, `render`, `doctor`, `matches`, `cut`, `map`, `eval`, `icp`) and the
//! matching options they share with `semmap A B`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use semmap::mesh::{self, validate, ValidationReport};

use super::*;

/// `semmap resize`: a mesh simplified or refined to a face count.
pub(crate) fn resize_cmd(path: &Path, faces: usize, refine: bool, out: &Path) -> Result<ExitCode> {
    let m = semmap::pair::load_genus0(path)?;
    let r = if refine {
        semmap::mesh::subdivide::refine_to(&m, faces)
    } else {
        semmap::mesh::repair::decimate::simplify(&m, faces)
            .map(|(r, _)| r)
            .with_context(|| {
                format!(
                    "{}: simplifying to {faces} faces gave no closed genus-0 surface",
                    path.display()
                )
            })?
    };
    semmap::mesh::save_as(out, &r)?;
    println!(
        "{}: {} faces → {} faces, written to {}",
        path.display(),
        m.faces.len(),
        r.faces.len(),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// `semmap shape KIND --out FILE`.
pub(crate) fn shape_cmd(kind: ShapeKind, out: &Path, subdivisions: u32) -> Result<ExitCode> {
    use semmap::mesh::shapes;

    let m = match kind {
        ShapeKind::Sphere => shapes::icosphere(subdivisions),
        ShapeKind::Blob => shapes::blob(subdivisions),
        ShapeKind::Box => shapes::cuboid(1.0, 0.6, 0.4),
        ShapeKind::Torus => shapes::torus(48, 24, 1.0, 0.35),
    };
    save_mesh(out, &m)?;
    println!(
        "wrote {} ({} vertices, {} faces)",
        out.display(),
        m.vertices.len(),
        m.faces.len()
    );
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn damage_cmd(
    input: &Path,
    out: &Path,
    kind: DamageKind,
    holes: usize,
    seed: u64,
) -> Result<ExitCode> {
    use semmap::mesh::defects;
    let (m, _) = mesh::load_mesh(input)?;
    let d = match kind {
        DamageKind::Scan => defects::scan(
            &m,
            &defects::ScanDamage {
                holes,
                seed,
                ..Default::default()
            },
        ),
        DamageKind::Ordinary => defects::ordinary(&m, seed),
    };
    save_mesh(out, &d)?;
    println!(
        "wrote {} ({} vertices, {} faces; vertex i < {} is vertex i of {})",
        out.display(),
        d.vertices.len(),
        d.faces.len(),
        m.vertices.len(),
        input.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// `semmap render MESH …`: the settings from the options, then [`render`].
pub(crate) fn render_cmd(c: Command) -> Result<ExitCode> {
    let Command::Render {
        mesh,
        views,
        size,
        out,
        lights,
        spp,
        fov,
        distance,
        backend,
        no_shadows,
        gbuffer,
    } = c
    else {
        bail!("render_cmd: not a render command");
    };

    let views = parse_views(&views)?;
    let fov = if fov == "auto" {
        semmap_render::Fov::FitSphere { margin: 0.05 }
    } else {
        semmap_render::Fov::Degrees(
            fov.parse()
                .with_context(|| format!("--fov {fov}: not a number or 'auto'"))?,
        )
    };
    let settings = semmap_render::RenderSettings {
        size,
        distance,
        fov,
        lights: match lights {
            Lights::Colored => semmap_render::LightColors::Colored,
            Lights::White => semmap_render::LightColors::White,
        },
        shadows: !no_shadows,
        spp,
        backend: backend.parse()?,
        ..Default::default()
    };
    render(&mesh, &views, settings, &out, gbuffer)
}

pub(crate) fn render(
    path: &Path,
    views: &[semmap_render::View],
    settings: semmap_render::RenderSettings,
    out: &Path,
    gbuffer: bool,
) -> Result<ExitCode> {
    let m = load_checked(path)?;
    let t0 = std::time::Instant::now();
    let ren =
        semmap::renders::renderer(&m, settings).with_context(|| format!("{}", path.display()))?;
    let bar = progress_bar(
        false,
        views.len(),
        "render {bar:40} {pos}/{len} views  {elapsed} (eta {eta})",
    );
    let rendered = ren.render_all(views, |i| bar.set_position(i as u64));
    bar.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    semmap::renders::write_views(out, &rendered, gbuffer)?;
    let cover: f64 =
        rendered.iter().map(|r| r.gbuffer.coverage()).sum::<f64>() / rendered.len() as f64;
    println!(
        "rendered {} views of {} at {}² ({} spp, fov {:.2}°) in {:.2} s ({:.0} ms/view); mean coverage {:.1}%; wrote {}",
        rendered.len(),
        path.display(),
        settings.size,
        settings.spp,
        ren.fov_degrees(),
        secs,
        1000.0 * secs / rendered.len() as f64,
        100.0 * cover,
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn check(
    meshes: &[PathBuf],
    json: bool,
    repair: Option<&mesh::RepairSettings>,
) -> Result<ExitCode> {
    let mut all_ok = true;
    for path in meshes {
        let (m, info) = match mesh::load_mesh(path) {
            Ok(x) => x,
            Err(e) => {
                all_ok = false;
                if json {
                    println!(
                        "{}",
                        serde_json::json!({ "path": path, "ok": false, "error": e.to_string() })
                    );
                } else {
                    println!("{}\n  error: {e}", path.display());
                }
                continue;
            }
        };
        let r = validate(&m);
        let strict = r.require_genus0(path);
        // What repair on load would do (the same function `semmap A B` runs).
        let repaired = match (&strict, repair) {
            (Err(_), Some(s)) => {
                Some(
                    mesh::repair(&m, s).map_err(|reason| semmap::MeshError::Repair {
                        path: path.clone(),
                        reason,
                    }),
                )
            }
            _ => None,
        };
        let ok = strict.is_ok() || matches!(repaired, Some(Ok(_)));
        all_ok &= ok;
        let repairs: Vec<mesh::RepairAction> = match &repaired {
            Some(Ok(x)) => x.log.clone(),
            _ => Vec::new(),
        };
        let error = match (&strict, &repaired) {
            (Ok(()), _) | (_, Some(Ok(_))) => None,
            (_, Some(Err(e))) => Some(e.to_string()),
            (Err(e), None) => Some(e.to_string()),
        };
        if json {
            let mut v = serde_json::to_value(&r)?;
            v["path"] = serde_json::json!(path);
            v["format"] = serde_json::json!(info.format);
            v["polygons_triangulated"] = serde_json::json!(info.polygons_triangulated);
            v["ok"] = serde_json::json!(ok);
            v["ok_as_given"] = serde_json::json!(strict.is_ok());
            v["repairs"] = serde_json::to_value(&repairs)?;
            if let Some(e) = &error {
                v["error"] = serde_json::json!(e);
            }
            println!("{}", serde_json::to_string(&v)?);
        } else {
            print_report(path, &r, info.polygons_triangulated);
            if strict.is_ok() {
                println!("  ok: closed genus-0 surface");
            } else if let Some(Ok(x)) = &repaired {
                println!(
                    "  ok after repair (on load; --no-repair refuses it): {} vertices, {} faces",
                    x.mesh.vertices.len(),
                    x.mesh.faces.len()
                );
                for a in &x.log {
                    println!("    would repair: {a}");
                }
            }
            if let Some(e) = &error {
                println!("  not usable: {e}");
            }
        }
    }
    Ok(if all_ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

pub(crate) fn print_report(path: &Path, r: &ValidationReport, polygons: usize) {
    println!("{}", path.display());
    println!(
        "  vertices {}  faces {}  edges {}",
        r.vertices, r.faces, r.edges
    );
    if polygons > 0 {
        println!("  polygons fan-triangulated {polygons}");
    }
    let genus = r.genus.map_or("-".to_string(), |g| g.to_string());
    println!(
        "  components {}  euler {}  genus {}",
        r.components, r.euler_characteristic, genus
    );
    let rows = [
        ("boundary edges", r.boundary_edges),
        ("boundary loops", r.boundary_loops),
        ("non-manifold edges", r.non_manifold_edges),
        ("non-manifold vertices", r.non_manifold_vertices),
        ("inconsistently oriented edges", r.inconsistent_edges),
        ("degenerate faces", r.degenerate_faces),
        ("duplicate faces", r.duplicate_faces),
        ("unreferenced vertices", r.unreferenced_vertices),
        ("coincident vertices", r.coincident_vertices),
    ];
    for (name, n) in rows {
        if n > 0 {
            println!("  {name} {n}");
        }
    }
}

pub(crate) fn doctor() -> Result<ExitCode> {
    // Embree: one ray against one triangle.
    let tracer = semmap_render::build_tracer(
        semmap_render::Backend::Embree,
        &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        &[[0, 1, 2]],
    )?;
    let mut hit = [None];
    tracer.intersect(
        &[semmap_render::Ray::new([0.2, 0.2, 1.0], [0.0, 0.0, -1.0])],
        &mut hit,
    );
    if hit[0].is_none() {
        bail!("Embree: a ray through a triangle missed it");
    }
    println!("embree      ok");
    // ONNX Runtime and the default ViT.
    let lib = semmap_onnx::runtime_library()
        .context("ONNX Runtime library not configured (run scripts/setup.sh)")?;
    let model_path = semmap_onnx::default_model_path()?;
    let model = semmap_onnx::OnnxModel::load(&model_path, 0)?;
    let outs: Vec<&str> = model.outputs().iter().map(|o| o.name.as_str()).collect();
    println!("onnxruntime ok  {}", lib.display());
    println!(
        "default ViT ok  {} (outputs {})",
        model_path.display(),
        outs.join(", ")
    );
    let int8 = semmap::pair::int8_copy_path(&model_path);
    if int8.exists() {
        semmap_onnx::OnnxModel::load(&int8, 0)?;
        println!(
            "int8 ViT    ok  {} (the matching views' default)",
            int8.display()
        );
    } else {
        println!(
            "int8 ViT    missing: {} (scripts/setup.sh makes it; the matching views go through the default ViT instead, ~1.3x slower)",
            int8.display()
        );
    }
    let gpu = semmap_onnx::accelerated_providers()?;
    println!(
        "onnxruntime providers: CPU{} ({})",
        gpu.iter().map(|p| format!(", {p}")).collect::<String>(),
        if gpu.contains(&"CUDAExecutionProvider") {
            "the ViT runs on CUDA by default; --device cpu keeps it on the CPU"
        } else {
            "a CPU build: the ViT runs on the CPU; a CUDA build of onnxruntime (the onnxruntime-gpu wheel) through ORT_DYLIB_PATH puts it on the GPU"
        }
    );
    // libtorch.
    semmap_models::seed(0);
    let t = semmap_models::tch_version_probe();
    if (t - 5.0).abs() > 1e-6 {
        bail!("libtorch computed trace {t}, expected 5");
    }
    println!("libtorch    ok");
    let n = semmap_models::cuda_devices();
    println!(
        "libtorch CUDA: {}",
        if n > 0 {
            format!("{n} device(s): h, the neural surfaces and NCS run on CUDA by default")
        } else {
            "none (a CPU build of libtorch, or no GPU): h, the surfaces and NCS run on the CPU"
                .into()
        }
    );
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn matches_cmd(
    a_path: &Path,
    b_path: &Path,
    out: &Path,
    o: &MatchOpts,
    repair: Option<&mesh::RepairSettings>,
) -> Result<ExitCode> {
    let t0 = std::time::Instant::now();
    // Every input is checked (and repaired) before any heavy work.
    let ra = semmap::pair::load_surface(a_path, repair)?;
    let rb = semmap::pair::load_surface(b_path, repair)?;
    let gt = match (&o.gt_a, &o.gt_b) {
        (Some(ga), Some(gb)) => Some(semmap::pair::load_gt(ga, gb, &ra.file, &rb.file)?),
        _ => None,
    };
    let (a, b) = (&ra.mesh, &rb.mesh);
    set_threads(o.threads);
    let settings = matching_part(o, a_path, b_path)?;
    let plan = semmap::pair::MatchPlan::new(&settings)?;
    let mut bars = Bars::new(false);
    for (level, text) in semmap::pair::repair_messages("A", a_path, &ra)
        .into_iter()
        .chain(semmap::pair::repair_messages("B", b_path, &rb))
    {
        bars.event(semmap::pair::Event::Message { level, text: &text });
    }
    let mut set = plan.run(a, b, o.threads, &mut |e| bars.event(e))?;
    for (level, text) in semmap::pair::report::orientation_messages(&set, &settings.up) {
        bars.event(semmap::pair::Event::Message { level, text: &text });
    }
    // The matches as written: in the files' faces, none in a filled hole.
    set.matches = semmap::pair::matches_to_files(&set.matches, &ra, &rb);
    let (a, b) = (&ra.file, &rb.file);
    let secs = t0.elapsed().as_secs_f64();
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let errors = match &gt {
        Some((va, vb)) => Some(semmap::eval::stats(semmap::eval::match_errors(
            &set.matches,
            a,
            b,
            va,
            vb,
            2000,
            0,
        )?)),
        None => None,
    };
    let summary = serde_json::json!({
        "a": a_path, "b": b_path,
        "matches": set.matches.len(),
        "views": set.views,
        "size": o.size,
        "alignment": set.alignment,
        "orientation": set.orientation,
        "foreground_iou": set.foreground_iou,
        "repairs": { "a": ra.log, "b": rb.log },
        "seconds": secs,
        "gt_error_x100_sqrt_area": errors,
    });
    semmap::mesh::correspondence::save(&out.join("matches.bin"), &set.matches)?;
    semmap::mesh::io::write_atomic(
        &out.join("matches.json"),
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    println!("{}", serde_json::to_string(&summary)?);
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn eval_cmd(
    a_path: &Path,
    b_path: &Path,
    ab: &Path,
    ba: Option<&Path>,
    gt: Option<(&Path, &Path)>,
    sample: usize,
) -> Result<ExitCode> {
    let a = load_checked(a_path)?;
    let b = load_checked(b_path)?;
    let gt = match gt {
        Some((ga, gb)) => Some(semmap::pair::load_gt(ga, gb, &a, &b)?),
        None => None,
    };
    let a_to_b = semmap::metrics::read_table(ab, a.vertices.len(), &b)?;
    let b_to_a = match ba {
        Some(p) => Some(semmap::metrics::read_table(p, b.vertices.len(), &a)?),
        None => None,
    };
    let acc = match &gt {
        Some((ga, gb)) => Some(semmap::metrics::accuracy(&b, &a_to_b, ga, gb, sample, 0)?),
        None => None,
    };
    let (inv, collapsed) = semmap::metrics::inv(&a, &b, &a_to_b);
    let bij = b_to_a
        .as_ref()
        .map(|t| semmap::metrics::bij(&a, &b, &a_to_b, t));
    let area = semmap::metrics::area_distortion(&a, &b, &a_to_b);
    println!(
        "{}",
        serde_json::json!({ "acc_x100": acc, "inv_percent": inv, "collapsed_percent": collapsed, "bij": bij, "area_distortion": area })
    );
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn untangle_cmd(
    a_path: &Path,
    b_path: &Path,
    ab: &Path,
    ba: Option<&Path>,
    out: &Path,
    s: &semmap::untangle::UntangleSettings,
) -> Result<ExitCode> {
    let a = load_checked(a_path)?;
    let b = load_checked(b_path)?;
    // Both tables read (and checked) before anything is written.
    let mut a_to_b = semmap::metrics::read_table(ab, a.vertices.len(), &b)?;
    let mut b_to_a = match ba {
        Some(p) => Some(semmap::metrics::read_table(p, b.vertices.len(), &a)?),
        None => None,
    };
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let mut records = vec![semmap::untangle::untangle(&a, &b, &mut a_to_b, s)];
    semmap::metrics::write_table(&out.join("a_to_b.txt"), &a_to_b)?;
    if let Some(t) = &mut b_to_a {
        records.push(semmap::untangle::untangle(&b, &a, t, s));
        semmap::metrics::write_table(&out.join("b_to_a.txt"), t)?;
    }
    println!("{}", serde_json::to_string(&records)?);
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn apply_cmd(dir: &Path, points: &Path, out: Option<&Path>) -> Result<ExitCode> {
    let map = semmap::pair::SavedMap::load(dir)?;
    let pts = semmap::metrics::read_points(points, &map.repaired[0].file)?;
    let images = map.apply(&pts)?;
    match out {
        Some(path) => {
            semmap::metrics::write_table(path, &images)?;
            eprintln!("{} points mapped; wrote {}", images.len(), path.display());
        }
        None => print!("{}", semmap::metrics::table_text(&images)),
    }
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn icp_cmd(
    a_path: &Path,
    b_path: &Path,
    report: &Path,
    iterations: usize,
    out: &Path,
) -> Result<ExitCode> {
    let a = semmap::pair::load_genus0(a_path)?;
    let b = semmap::pair::load_genus0(b_path)?;
    let rep: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(report)
            .with_context(|| format!("{}: cannot read", report.display()))?,
    )
    .with_context(|| format!("{}: not JSON", report.display()))?;
    let rot = |k: &str| -> Result<semmap_render::Mat3> {
        match rep["orientation"].get(k) {
            Some(v) => serde_json::from_value(v.clone())
                .with_context(|| format!("{}: orientation.{k}", report.display())),
            None => Ok(semmap_render::IDENTITY),
        }
    };
    let (ra, rb) = (rot("rotation_a")?, rot("rotation_b")?);
    let (ab, ba) = semmap::peers::icp_baseline(&a, &b, &ra, &rb, iterations);
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    semmap::metrics::write_table(&out.join("a_to_b.txt"), &ab)?;
    semmap::metrics::write_table(&out.join("b_to_a.txt"), &ba)?;
    Ok(ExitCode::SUCCESS)
}

/// `semmap param`: lay one surface (a file, or an analytic surface) flat with a free boundary.
pub(crate) fn param_cmd(
    path: Option<&Path>,
    analytic: Option<(semmap_models::analytic::Analytic, usize)>,
    method: ParamMethod,
    steps: usize,
    energy: EnergyArg,
    iterations: usize,
    out: &Path,
) -> Result<ExitCode> {
    use semmap::flatten::{self, AnalyticMethod};
    use semmap::param::{DiskEnergy, DiskSettings};
    let s = DiskSettings {
        energy: match energy {
            EnergyArg::Iso => DiskEnergy::Iso,
            // SLIM's conformal energy is MIPS.
            EnergyArg::Conformal | EnergyArg::Mips => DiskEnergy::Conformal,
        },
        iterations,
        ..Default::default()
    };
    let (len, template) = match method {
        ParamMethod::Slim => (
            iterations,
            "SLIM {bar:40} {pos}/{len} iterations, energy {msg} (stops when it levels off)",
        ),
        ParamMethod::Neural => (
            steps,
            "h {bar:40} {pos}/{len} steps, distortion {msg} (eta {eta})",
        ),
    };
    let bar = progress_bar(false, len, template);
    let tick = |i: usize, e: f64| {
        bar.set_position(i as u64);
        bar.set_message(format!("{e:.4}"));
    };
    let f = match (path, analytic) {
        (Some(p), _) => {
            if method == ParamMethod::Neural {
                bail!("--method neural is for analytic surfaces (--analytic NAME); a mesh is laid out by SLIM");
            }
            flatten::run(p, &s, tick)?
        }
        (None, Some((kind, resolution))) => {
            let m = match method {
                ParamMethod::Slim => AnalyticMethod::Slim,
                ParamMethod::Neural => AnalyticMethod::Neural(semmap_models::flat::FlatSettings {
                    steps,
                    energy: energy.energy(),
                    ..Default::default()
                }),
            };
            flatten::run_analytic(kind, resolution, &m, &s, tick)?
        }
        (None, None) => bail!("semmap param needs a MESH or --analytic NAME"),
    };
    bar.finish_and_clear();
    flatten::write(&f, out)?;
    for w in &f.warnings {
        eprintln!("warning: {w}");
    }
    let r = &f.param.report;
    println!(
        "{}: {} faces{}; symmetric Dirichlet mean {:.3} max {:.1}{}, conformal mean {:.4} max {:.2}; {}; {} flipped, {} boundary overlaps; {:.2} s; wrote {}",
        f.path.display(),
        r.faces,
        if r.cut { ", closed: cut to a disk through three spread cones" } else { "" },
        r.sd_mean,
        r.sd_max,
        if r.sd_tutte_mean > 0.0 { format!(" (Tutte start {:.2})", r.sd_tutte_mean) } else { String::new() },
        r.conformal_mean,
        r.conformal_max,
        match &f.neural {
            Some((_, t)) => format!("neural h, {} steps", t.steps),
            None => format!("{} SLIM iterations", r.slim_iterations),
        },
        r.flipped,
        r.boundary_overlaps,
        r.seconds,
        out.join("param.obj").display()
    );
    Ok(ExitCode::SUCCESS)
}

/// `semmap onto`: a surface mapped onto an analytic surface.
#[allow(clippy::too_many_arguments)]
pub(crate) fn onto_cmd(
    mesh: &Path,
    target: semmap_models::analytic::Analytic,
    landmarks: Option<&Path>,
    energy: EnergyArg,
    iterations: usize,
    resolution: usize,
    seed: u64,
    out: &Path,
) -> Result<ExitCode> {
    let mut s = semmap::onto::OntoSettings {
        resolution,
        ..Default::default()
    };
    s.fit.energy = energy.energy();
    s.fit.iterations = iterations;
    s.fit.seed = seed;
    let bar = progress_bar(false, iterations, &step_template("h"));
    let m = semmap::onto::run(mesh, target, landmarks, &s, |i, l| {
        bar.set_position(i as u64);
        bar.set_message(format!("{l:.4}"));
    })?;
    bar.finish_and_clear();
    semmap::onto::write(&m, out)?;
    let r = &m.report;
    if r.flipped > 0 || r.unlocated > 0 {
        eprintln!(
            "warning: the map folds: {} of MESH's triangles flipped in the analytic square, {} target vertices without a preimage",
            r.flipped, r.unlocated
        );
    }
    println!(
        "{} → {}: {} faces{}; conformal (MIPS) mean {:.3} max {:.1} (identity start {:.3}), symmetric Dirichlet mean {:.2} (start {:.2}); {} flipped; {} landmarks, error max {:.4}; {:.1} s; wrote {}",
        m.path.display(),
        semmap_models::analytic::Analytic::NAMES[target as usize],
        r.faces,
        if r.cut { ", closed: cut to a disk through three spread cones" } else { "" },
        r.conformal_mean,
        r.conformal_max,
        r.start_conformal_mean,
        r.sd_mean,
        r.start_sd_mean,
        r.flipped,
        r.landmarks,
        r.landmark_error_max,
        r.seconds,
        out.join("onto.json").display()
    );
    Ok(ExitCode::SUCCESS)
}

/// `semmap collection`: every member onto every other through the hub.
pub(crate) fn collection_cmd(
    meshes: &[PathBuf],
    landmarks: &Path,
    out: &Path,
    iterations: usize,
    w_pairs: f64,
) -> Result<ExitCode> {
    let mut s = semmap::collection::CollectionSettings {
        w_pairs,
        ..Default::default()
    };
    s.distil.iterations = iterations;
    let bar = progress_bar(false, iterations, &step_template("maps"));
    let c = semmap::collection::run(meshes, landmarks, &s, &mut |i, l| {
        bar.set_position(i as u64);
        bar.set_message(format!("{l:.4}"));
    })?;
    bar.finish_and_clear();
    semmap::collection::write(&c, out)?;
    let r = &c.report;
    let worst = |v: &[(usize, usize, f64)]| v.iter().map(|x| x.2).fold(0.0, f64::max);
    println!(
        "{} members, {} landmarks (cones: landmarks {:?}); landmark error max {:.4} (÷ √area), Inv max {:.2} %, cycle error max {:.1e}; {:.1} s; wrote {}",
        c.members.len(),
        r.landmarks,
        r.cone_landmarks,
        worst(&r.landmark_error),
        worst(&r.inv_percent),
        r.cycle_error_max,
        r.seconds,
        out.join("collection.json").display()
    );
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn cut_cmd(
    a_path: &Path,
    b_path: Option<&Path>,
    matches: Option<&Path>,
    out: &Path,
    o: &CutOpts,
    repair: Option<&mesh::RepairSettings>,
) -> Result<ExitCode> {
    use semmap::param::SquareParam;
    let t0 = std::time::Instant::now();
    let ra = semmap::pair::load_surface(a_path, repair)?;
    let rb = match b_path {
        Some(p) => Some(semmap::pair::load_surface(p, repair)?),
        None => None,
    };
    for a in ra.log.iter().chain(rb.iter().flat_map(|r| &r.log)) {
        eprintln!("repaired: {a}");
    }
    let a = ra.mesh.clone();
    let b = rb.as_ref().map(|r| r.mesh.clone());
    let fuzzy = match (&rb, matches) {
        (Some(rb), Some(m)) => Some(semmap::pair::matches_from_files(
            &load_pair_matches(m, &ra.file, &rb.file)?,
            &ra,
            rb,
        )),
        (Some(_), None) => bail!("semmap cut A B needs --matches FILE (from semmap matches)"),
        (None, Some(_)) => bail!("--matches needs both shapes: semmap cut A B --matches FILE"),
        (None, None) => None,
    };
    let (cs, ls) = o.settings();
    // With matches: cone choices for the pair; alone: SquareParam::for_shape spreads its own.
    let options = match (&b, &fuzzy) {
        (Some(b), Some(ms)) => Some(
            semmap::param::pick_cone_options(&a, b, ms, &cs, semmap::pair::CONE_OPTIONS)
                .context("picking cones")?,
        ),
        _ => None,
    };
    let t_cones = t0.elapsed().as_secs_f64();
    let t1 = std::time::Instant::now();
    let ta = mesh::Topology::new(&a);
    let mut pick = None;
    let (pa, pb) = match (&b, &options) {
        (Some(b), Some(options)) => {
            let (p, pa, pb) = semmap::param::param_pair_options(
                (&a, &ta),
                (b, &mesh::Topology::new(b)),
                options,
                &ls,
            )
            .context("cut and layout of the pair")?;
            pick = Some(p);
            (pa, Some(pb))
        }
        _ => (
            SquareParam::for_shape(&a, &ta, &ls)
                .with_context(|| format!("{}", a_path.display()))?,
            None,
        ),
    };
    let t_param = t1.elapsed().as_secs_f64();
    std::fs::create_dir_all(out)
        .with_context(|| format!("{}: cannot create the output folder", out.display()))?;
    mesh::write_atomic(&out.join("a_cut.obj"), pa.obj_with_uv(&a).as_bytes())?;
    let mut items = vec![(&a, &pa)];
    if let (Some(b), Some(pb)) = (&b, &pb) {
        mesh::write_atomic(&out.join("b_cut.obj"), pb.obj_with_uv(b).as_bytes())?;
        items.push((b, pb));
    }
    let png = semmap::param::draw::layouts_png(&items, 768).context("layout picture")?;
    mesh::write_atomic(&out.join("layouts.png"), &png)?;
    // Cones in the files' vertex indices; the cut paths and UVs are the repaired surface's.
    let shape_json = |p: &SquareParam, path: &Path, r: &mesh::Repaired| {
        serde_json::json!({
            "path": path.display().to_string(),
            "cones": semmap::pair::report::FileCones::new(&p.cut.cones, r),
            "repairs": r.log,
            "path_to_a": p.cut.path_a,
            "path_to_c": p.cut.path_c,
            "cut_vertices": p.cut.n_vertices(),
            "layout": p.report,
        })
    };
    let mut j = serde_json::json!({
        "a": shape_json(&pa, a_path, &ra),
        "settings": { "cones": cs, "layout": ls },
        "seconds": { "cones": t_cones, "cut_and_layout": t_param },
    });
    if let (Some(pb), Some(bp), Some(rb)) = (&pb, b_path, &rb) {
        j["b"] = shape_json(pb, bp, rb);
    }
    if let Some(p) = &pick {
        j["pick"] = serde_json::to_value(p)?;
    }
    mesh::write_atomic(
        &out.join("cones.json"),
        serde_json::to_string_pretty(&j)?.as_bytes(),
    )?;
    for (name, p) in [("A", Some(&pa)), ("B", pb.as_ref())] {
        if let Some(p) = p {
            let r = &p.report;
            println!(
                "{name}: cones root {} a {} c {}; symmetric Dirichlet mean {:.2} (Tutte {:.2}), max {:.1}; {} SLIM iterations; flipped {}; seam error {:.1e}",
                p.cut.cones.root, p.cut.cones.a, p.cut.cones.c, r.sd_mean, r.sd_tutte_mean, r.sd_max, r.slim_iterations, r.flipped, r.seam_error
            );
        }
    }
    if let Some(p) = &pick {
        println!(
            "cone pairs: match counts {:?}, distances {:.2?} (÷ √area; τ = {:.2})",
            p.counts, p.distances, p.tau
        );
    }
    println!(
        "cones {t_cones:.2} s, cut + layout {t_param:.2} s; wrote {}",
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn map_cmd(
    a_path: &Path,
    b_path: &Path,
    matches: &Path,
    out: &Path,
    (o, so, refine, repair): (
        &CutOpts,
        &SurfaceOpts,
        &RefineOpts,
        Option<&mesh::RepairSettings>,
    ),
    iterations: usize,
    (no_filter, autograd_jacobian, w_smooth, w_seam): (bool, bool, Option<f64>, Option<f64>),
    seed: u64,
    gt: Option<(&Path, &Path)>,
    threads: usize,
) -> Result<ExitCode> {
    let t0 = std::time::Instant::now();
    set_threads(threads);
    so.apply_device()?;
    let ra = semmap::pair::load_surface(a_path, repair)?;
    let rb = semmap::pair::load_surface(b_path, repair)?;
    for a in ra.log.iter().chain(&rb.log) {
        eprintln!("repaired: {a}");
    }
    let ms = semmap::pair::matches_from_files(
        &load_pair_matches(matches, &ra.file, &rb.file)?,
        &ra,
        &rb,
    );
    let gt = match gt {
        Some((ga, gb)) => Some(semmap::pair::load_gt(ga, gb, &ra.file, &rb.file)?),
        None => None,
    };
    let (a, b) = (&ra.mesh, &rb.mesh);
    let mut s = semmap::pair::PairSettings::for_files(a_path, b_path);
    (s.cones, s.layout) = o.settings();
    s.neural_b = so.settings()?;
    s.refine = refine.settings(seed);
    s.distil = semmap_models::distil::DistilSettings {
        iterations,
        seed,
        jacobian_forward_mode: !autograd_jacobian,
        ..Default::default()
    };
    if no_filter {
        s.distil.filter_at.clear();
    }
    if let Some(w) = w_smooth {
        s.distil.w_smooth = w;
    }
    if let Some(w) = w_seam {
        s.distil.w_seam = w;
    }
    let cache = semmap::cache::StageCache::new(out, true);
    let mut key = semmap::cache::Key::new("mesh");
    key.add_file(b_path)?;
    let mut bars = Bars::new(false);
    let semmap::pair::MapStage {
        pick,
        pa,
        pb,
        map: r,
        surface,
        seconds: [t_cones, t_param, t_surface, t_map, t_refine],
        ..
    } = semmap::pair::map_stage(a, b, &ms, &[], &s, None, (&cache, &key), &mut |e| {
        bars.event(e)
    })?;
    let tables = semmap::pair::FileTables::new(&r, &ra, &rb);
    let acc = match &gt {
        Some((ga, gb)) => Some(tables.accuracy(&rb.file, ga, gb)?),
        None => None,
    };
    std::fs::create_dir_all(out)
        .with_context(|| format!("{}: cannot create the output folder", out.display()))?;
    semmap::metrics::write_table(&out.join("a_to_b.txt"), &tables.a_to_b)?;
    semmap::metrics::write_table(&out.join("b_to_a.txt"), &tables.b_to_a)?;
    let j = serde_json::json!({
        "a": a_path.display().to_string(), "b": b_path.display().to_string(),
        "cones": pick, "layout_a": pa.report, "layout_b": pb.report,
        "inv_percent": r.inv_percent, "collapsed_percent": r.collapsed_percent, "inv_jacobian_percent": r.inv_jacobian_percent, "bij": r.bij, "inverse_residual_max": r.inverse_residual_max,
        "inverse_failures": r.inverse_failures,
        "acc_x100": acc, "training": r.training, "settings": s.distil,
        "surface_b": surface.as_ref().map(|(rep, hit)| serde_json::json!({ "fit": rep, "cached": hit })),
        "seconds": { "cones": t_cones, "cut_and_layout": t_param, "surface": t_surface, "map": t_map, "refine": t_refine, "total": t0.elapsed().as_secs_f64() },
    });
    mesh::write_atomic(
        &out.join("map.json"),
        serde_json::to_string_pretty(&j)?.as_bytes(),
    )?;
    println!(
        "matches {} → kept {}; Inv {:.2}% (continuous map: {:.2}%); Bij {:.4}; inverse residual max {:.1e} ({} over 1e-4){}; cones {t_cones:.1} s, layouts {t_param:.1} s, map {t_map:.1} s, refine {t_refine:.1} s",
        r.training.matches_in,
        r.training.matches_kept,
        r.inv_percent,
        r.inv_jacobian_percent,
        r.bij,
        r.inverse_residual_max,
        r.inverse_failures,
        acc.map_or(String::new(), |a| format!("; Acc median {:.1} mean {:.1} (×100/√area)", a.median, a.mean)),
    );
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn match_settings(o: &MatchOpts) -> Result<semmap::matching::MatchSettings> {
    let views = parse_grid(&o.views)?;
    anyhow::ensure!(
        o.turn_b.is_finite(),
        "--turn-b {}: give B's extra turn in degrees, e.g. 180",
        o.turn_b
    );
    let settings = semmap::matching::MatchSettings {
        render: semmap_render::RenderSettings {
            size: o.size,
            lights: match o.lights {
                Lights::Colored => semmap_render::LightColors::Colored,
                Lights::White => semmap_render::LightColors::White,
            },
            ..Default::default()
        },
        views,
        align_size: o.align_size,
        gbuffer_mask: o.gbuffer_mask,
        align_gbuffer_mask: !o.align_pca_mask,
        align_mirror: o.align_mirror,
        skip_alignment: o.no_align,
        turn_b: o.turn_b,
        ..Default::default()
    };
    Ok(settings)
}

/// The up axes from `--up`, `--up-a`, `--up-b`. Without any: A's estimated from both shapes'
/// ground supports where they decide, else taken as given (+y) — each shape's own instead for
/// files of different formats (`UpChoice::default_separate`) — unless `--orient-both` (searched)
/// or `--no-orient` / `--no-align` (as given); B's searched unless `--no-orient` (+y). `--up` alone says both
/// shapes share one up axis (`--up auto`: estimated from both shapes pooled, weak or not).
pub(crate) fn up_choice(o: &MatchOpts, a: &Path, b: &Path) -> semmap::orient::UpChoice {
    use semmap::mesh::UpAxis;
    use semmap::orient::{Up, UpChoice};
    if up_by_default(o) {
        return UpChoice::for_files(a, b);
    }
    let given = |x: &Option<Up>| x.or(o.up);
    UpChoice {
        a: given(&o.up_a).or_else(|| (!o.orient_both).then_some(Up::Axis(UpAxis::PosY))),
        b: given(&o.up_b).or_else(|| o.no_orient.then_some(Up::Axis(UpAxis::PosY))),
        pooled: o.up.is_some() && o.up_a.is_none() && o.up_b.is_none(),
        weak: None,
        search_weak_b: false,
    }
}

/// No option about up axes or the search: `UpChoice::default_pair` applies, or
/// `UpChoice::default_separate` for files of different formats. (With --no-align both
/// shapes are taken as aligned already, so A stays as given then.)
pub(crate) fn up_by_default(o: &MatchOpts) -> bool {
    o.up.is_none()
        && o.up_a.is_none()
        && o.up_b.is_none()
        && !o.orient_both
        && !o.no_orient
        && !o.no_align
}
