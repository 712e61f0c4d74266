//! The single-stage subcommands (`check`, `render`, `doctor`, `matches`, `cut`, `map`, `eval`, `icp`) and the
//! matching options they share with `semmap A B`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use semmap::mesh::{self, validate, ValidationReport};

use super::*;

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
    let bar = indicatif::ProgressBar::new(views.len() as u64).with_style(
        indicatif::ProgressStyle::with_template(
            "render {bar:40} {pos}/{len} views  {elapsed} (eta {eta})",
        )
        .expect("template"),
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

pub(crate) fn check(meshes: &[PathBuf], json: bool) -> Result<ExitCode> {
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
        let verdict = r.require_genus0(path);
        all_ok &= verdict.is_ok();
        if json {
            let mut v = serde_json::to_value(&r)?;
            v["path"] = serde_json::json!(path);
            v["format"] = serde_json::json!(info.format);
            v["polygons_triangulated"] = serde_json::json!(info.polygons_triangulated);
            v["ok"] = serde_json::json!(verdict.is_ok());
            if let Err(e) = &verdict {
                v["error"] = serde_json::json!(e.to_string());
            }
            println!("{}", serde_json::to_string(&v)?);
        } else {
            print_report(path, &r, info.polygons_triangulated);
            match &verdict {
                Ok(()) => println!("  ok: closed genus-0 surface"),
                Err(e) => println!("  not usable: {e}"),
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
    // libtorch.
    semmap_models::seed(0);
    let t = semmap_models::tch_version_probe();
    if (t - 5.0).abs() > 1e-6 {
        bail!("libtorch computed trace {t}, expected 5");
    }
    println!("libtorch    ok");
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn matches_cmd(
    a_path: &Path,
    b_path: &Path,
    out: &Path,
    o: &MatchOpts,
) -> Result<ExitCode> {
    let t0 = std::time::Instant::now();
    let o = &for_pair(o, a_path, b_path);
    // Every input is checked before any heavy work.
    check_up(o)?;
    let a = load_genus0(a_path, None)?;
    let b = load_genus0(b_path, None)?;
    let gt = match (&o.gt_a, &o.gt_b) {
        (Some(ga), Some(gb)) => Some(load_gt(ga, gb, &a, &b)?),
        _ => None,
    };
    let set = compute_matches(&a, &b, o)?;
    let secs = t0.elapsed().as_secs_f64();
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let errors = match &gt {
        Some((va, vb)) => Some(semmap::eval::stats(semmap::eval::match_errors(
            &set.matches,
            &a,
            &b,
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
        "seconds": secs,
        "gt_error_x100_sqrt_area": errors,
    });
    semmap::matching::save_matches(&out.join("matches.bin"), &set.matches)?;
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
        Some((ga, gb)) => Some(load_gt(ga, gb, &a, &b)?),
        None => None,
    };
    let a_to_b = semmap::peers::read_table(ab, a.vertices.len(), &b)?;
    let b_to_a = match ba {
        Some(p) => Some(semmap::peers::read_table(p, b.vertices.len(), &a)?),
        None => None,
    };
    let acc = match &gt {
        Some((ga, gb)) => Some(semmap::map::accuracy(&b, &a_to_b, ga, gb, sample, 0)?),
        None => None,
    };
    let (inv, collapsed) = semmap::peers::table_inv(&a, &b, &a_to_b);
    let bij = b_to_a
        .as_ref()
        .map(|t| semmap::peers::table_bij(&a, &b, &a_to_b, t));
    println!(
        "{}",
        serde_json::json!({ "acc_x100": acc, "inv_percent": inv, "collapsed_percent": collapsed, "bij": bij })
    );
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn icp_cmd(
    a_path: &Path,
    b_path: &Path,
    report: &Path,
    iterations: usize,
    out: &Path,
) -> Result<ExitCode> {
    let a = load_genus0(a_path, None)?;
    let b = load_genus0(b_path, None)?;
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
    semmap::map::write_table(&out.join("a_to_b.txt"), &ab)?;
    semmap::map::write_table(&out.join("b_to_a.txt"), &ba)?;
    Ok(ExitCode::SUCCESS)
}

/// The stages after the matches: cones, cut and layouts, the distilled map.
pub(crate) struct MapRun {
    pub(crate) pick: semmap::param::ConePick,
    pub(crate) pa: semmap::param::SquareParam,
    pub(crate) pb: semmap::param::SquareParam,
    pub(crate) r: semmap::map::MapResult,
    /// B's neural surface fit, when one was used, and whether it came from the cache.
    pub(crate) surface: Option<(semmap_models::neural::FitReport, bool)>,
    /// Seconds for cones, cut + layouts, surface fit, map.
    pub(crate) seconds: [f64; 4],
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn map_from_matches(
    a: &mesh::Mesh,
    b: &mesh::Mesh,
    ms: &[semmap::matching::FuzzyMatch],
    cut: &CutOpts,
    ds: &semmap_models::distil::DistilSettings,
    quiet: bool,
    cached_cones: Option<semmap::param::ConePick>,
    neural: Option<(
        &semmap_models::neural::NeuralSettings,
        &semmap::cache::StageCache,
        &semmap::cache::Key,
    )>,
) -> Result<MapRun> {
    let (cs, ls) = cut.settings();
    let t = std::time::Instant::now();
    let options = match cached_cones {
        Some(pick) => vec![pick],
        None => semmap::param::pick_cone_options(a, b, ms, &cs, CONE_OPTIONS)
            .context("picking cones")?,
    };
    let t_cones = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let (ta, tb) = (mesh::Topology::new(a), mesh::Topology::new(b));
    let (pick, pa, pb) = semmap::param::param_pair_options((a, &ta), (b, &tb), &options, &ls)
        .context("cut and layout")?;
    let t_param = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let surface = match neural {
        None => None,
        Some((ns, cache, key)) => {
            let mut k = semmap::cache::Key::new("surface_b");
            k.add(key.hex().as_bytes())
                .add(serde_json::to_string(&pick.b)?.as_bytes())
                .add(format!("{cut:?}").as_bytes())
                .add(serde_json::to_string(ns)?.as_bytes());
            let cached = cache
                .get::<semmap_models::neural::FitReport>("surface_b", &k)
                .and_then(|(bytes, rep)| {
                    semmap_models::neural::NeuralSurface::from_bytes(
                        &bytes,
                        ns,
                        semmap_models::device(),
                    )
                    .ok()
                    .map(|f| (f, rep))
                });
            match cached {
                Some((f, rep)) => Some((f, rep, true)),
                None => {
                    let bar = step_bar(quiet, ns.iterations, "B's neural surface");
                    let (f, rep) = semmap::surfaces::fit_for_map(b, &pb, ns, &mut |it, loss| {
                        bar.set_position(it as u64);
                        bar.set_message(format!("{loss:.3e}"));
                    })?;
                    bar.finish_and_clear();
                    cache.put("surface_b", &k, &f.to_bytes()?, &rep)?;
                    Some((f, rep, false))
                }
            }
        }
    };
    if let Some((_, rep, hit)) = &surface {
        tracing::info!(
            "B's neural surface ({}): mean error {:.2}‰ of the diagonal, max {:.1}‰, seam {:.2}‰",
            if *hit { "cached" } else { "fitted" },
            1e3 * rep.mean_error,
            1e3 * rep.max_error,
            1e3 * rep.seam_error
        );
    }
    let t_surface = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(ds.iterations as u64)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "map {bar:40} {pos}/{len} steps, loss {msg} (eta {eta})",
        )
        .expect("template"),
    );
    let (_, r) = semmap::map::map_pair(
        a,
        b,
        &pa,
        &pb,
        ms,
        ds,
        surface.as_ref().map(|s| &s.0),
        &mut |it, loss| {
            bar.set_position(it as u64);
            bar.set_message(format!("{loss:.3e}"));
        },
    )?;
    bar.finish_and_clear();
    Ok(MapRun {
        pick,
        pa,
        pb,
        r,
        surface: surface.map(|(_, rep, hit)| (rep, hit)),
        seconds: [t_cones, t_param, t_surface, t.elapsed().as_secs_f64()],
    })
}

/// Cone choices tried, in rank order, until both layouts are bijective (each failure costs ~50 ms).
pub(crate) const CONE_OPTIONS: usize = 10;

pub(crate) fn cut_cmd(
    a_path: &Path,
    b_path: Option<&Path>,
    matches: Option<&Path>,
    out: &Path,
    o: &CutOpts,
) -> Result<ExitCode> {
    use semmap::param::SquareParam;
    let t0 = std::time::Instant::now();
    let a = load_genus0(a_path, None)?;
    let b = match b_path {
        Some(p) => Some(load_genus0(p, None)?),
        None => None,
    };
    let fuzzy = match (&b, matches) {
        (Some(b), Some(m)) => Some(load_pair_matches(m, &a, b)?),
        (Some(_), None) => bail!("semmap cut A B needs --matches FILE (from semmap matches)"),
        (None, Some(_)) => bail!("--matches needs both shapes: semmap cut A B --matches FILE"),
        (None, None) => None,
    };
    let (cs, ls) = o.settings();
    // With matches: cone choices for the pair; alone: SquareParam::for_shape spreads its own.
    let options = match (&b, &fuzzy) {
        (Some(b), Some(ms)) => Some(
            semmap::param::pick_cone_options(&a, b, ms, &cs, CONE_OPTIONS)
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
    let png = semmap::param::draw::layouts_png(&items, 768)
        .map_err(|e| anyhow::anyhow!("layout picture: {e}"))?;
    mesh::write_atomic(&out.join("layouts.png"), &png)?;
    let shape_json = |p: &SquareParam, path: &Path| {
        serde_json::json!({
            "path": path.display().to_string(),
            "cones": p.cut.cones,
            "path_to_a": p.cut.path_a,
            "path_to_c": p.cut.path_c,
            "cut_vertices": p.cut.n_vertices(),
            "layout": p.report,
        })
    };
    let mut j = serde_json::json!({
        "a": shape_json(&pa, a_path),
        "settings": { "cones": cs, "layout": ls },
        "seconds": { "cones": t_cones, "cut_and_layout": t_param },
    });
    if let (Some(pb), Some(bp)) = (&pb, b_path) {
        j["b"] = shape_json(pb, bp);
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
    (o, so): (&CutOpts, &SurfaceOpts),
    iterations: usize,
    (no_filter, autograd_jacobian, w_smooth, w_seam): (bool, bool, Option<f64>, Option<f64>),
    seed: u64,
    gt: Option<(&Path, &Path)>,
    threads: usize,
) -> Result<ExitCode> {
    let t0 = std::time::Instant::now();
    if threads > 0 {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build_global()
            .ok();
    }
    semmap_models::set_threads(threads);
    so.apply_device()?;
    let a = load_genus0(a_path, None)?;
    let b = load_genus0(b_path, None)?;
    let ms = load_pair_matches(matches, &a, &b)?;
    let gt = match gt {
        Some((ga, gb)) => Some(load_gt(ga, gb, &a, &b)?),
        None => None,
    };
    let mut ds = semmap_models::distil::DistilSettings {
        iterations,
        seed,
        jacobian_by_differences: !autograd_jacobian,
        ..Default::default()
    };
    if no_filter {
        ds.filter_at.clear();
    }
    if let Some(w) = w_smooth {
        ds.w_smooth = w;
    }
    if let Some(w) = w_seam {
        ds.w_seam = w;
    }
    let MapRun {
        pick,
        pa,
        pb,
        r,
        surface,
        seconds: [t_cones, t_param, t_surface, t_map],
    } = {
        let ns = so.settings()?;
        let cache = semmap::cache::StageCache::new(out, true);
        let mut key = semmap::cache::Key::new("mesh");
        key.add_file(b_path)?;
        map_from_matches(
            &a,
            &b,
            &ms,
            o,
            &ds,
            false,
            None,
            ns.as_ref().map(|ns| (ns, &cache, &key)),
        )?
    };
    let acc = match &gt {
        Some((ga, gb)) => Some(semmap::map::accuracy(&b, &r.a_to_b, ga, gb, 1000, 0)?),
        None => None,
    };
    std::fs::create_dir_all(out)
        .with_context(|| format!("{}: cannot create the output folder", out.display()))?;
    semmap::map::write_table(&out.join("a_to_b.txt"), &r.a_to_b)?;
    semmap::map::write_table(&out.join("b_to_a.txt"), &r.b_to_a)?;
    let j = serde_json::json!({
        "a": a_path.display().to_string(), "b": b_path.display().to_string(),
        "cones": pick, "layout_a": pa.report, "layout_b": pb.report,
        "inv_percent": r.inv_percent, "inv_jacobian_percent": r.inv_jacobian_percent, "bij": r.bij, "inverse_residual_max": r.inverse_residual_max,
        "inverse_failures": r.inverse_failures,
        "acc_x100": acc, "training": r.training, "settings": ds,
        "surface_b": surface.as_ref().map(|(rep, hit)| serde_json::json!({ "fit": rep, "cached": hit })),
        "seconds": { "cones": t_cones, "cut_and_layout": t_param, "surface": t_surface, "map": t_map, "total": t0.elapsed().as_secs_f64() },
    });
    mesh::write_atomic(
        &out.join("map.json"),
        serde_json::to_string_pretty(&j)?.as_bytes(),
    )?;
    println!(
        "matches {} → kept {}; Inv {:.2}% (continuous map: {:.2}%); Bij {:.4}; inverse residual max {:.1e} ({} over 1e-4){}; cones {t_cones:.1} s, layouts {t_param:.1} s, map {t_map:.1} s",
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

/// Fuzzy matches of two loaded (and oriented) meshes with the given options: the ViT is loaded and
/// checked first, then renders, features and matches run with a progress bar.
pub(crate) fn compute_matches(
    a: &mesh::Mesh,
    b: &mesh::Mesh,
    o: &MatchOpts,
) -> Result<semmap::matching::MatchSet> {
    let plan = MatchPlan::new(o)?;
    run_matches(a, b, o, plan, false)
}

/// What the matching stage will run with: the model, its spec and the stage settings.
pub(crate) struct MatchPlan {
    pub(crate) model_path: PathBuf,
    pub(crate) spec: semmap_onnx::ModelSpec,
    pub(crate) settings: semmap::matching::MatchSettings,
}

impl MatchPlan {
    pub(crate) fn new(o: &MatchOpts) -> Result<Self> {
        let model_path = match &o.model {
            Some(p) => p.clone(),
            None => semmap_onnx::default_model_path()?,
        };
        let mut spec = semmap_onnx::ModelSpec::for_model(&model_path, o.model_spec.as_deref())?;
        if let Some(m) = &o.match_output {
            spec.matching_output = m.clone();
        }
        Ok(MatchPlan {
            model_path,
            spec,
            settings: match_settings(o)?,
        })
    }

    /// The cache key of the matching stage: both meshes' files, the model file and spec, the settings.
    pub(crate) fn key(&self, a: &Path, b: &Path) -> Result<semmap::cache::Key> {
        let mut k = semmap::cache::Key::new("matches");
        k.add_file(a)?.add_file(b)?.add_file(&self.model_path)?;
        k.add(format!("{:?}", self.spec).as_bytes())
            .add(format!("{:?}", self.settings).as_bytes());
        Ok(k)
    }
}

pub(crate) fn run_matches(
    a: &mesh::Mesh,
    b: &mesh::Mesh,
    o: &MatchOpts,
    plan: MatchPlan,
    quiet: bool,
) -> Result<semmap::matching::MatchSet> {
    if o.threads > 0 {
        rayon::ThreadPoolBuilder::new()
            .num_threads(o.threads)
            .build_global()
            .ok();
    }
    let MatchPlan {
        model_path,
        spec,
        settings,
    } = plan;
    let views = settings.views;
    let mut vit = semmap_onnx::Vit::load(&model_path, spec, o.threads)?;
    let bar = indicatif::ProgressBar::new((views.0 * views.1) as u64).with_style(
        indicatif::ProgressStyle::with_template(
            "{msg} {bar:40} {pos}/{len} view pairs  {elapsed} (eta {eta})",
        )
        .expect("template"),
    );
    if quiet {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    bar.set_message("orienting, then matching");
    let set = semmap::matching::fuzzy_matches(&mut vit, a, b, &settings, |_, k, _| {
        bar.set_message("matching");
        bar.set_position(k as u64)
    })?;
    bar.finish_and_clear();
    warn_orientation(&set, o);
    Ok(set)
}

pub(crate) fn match_settings(o: &MatchOpts) -> Result<semmap::matching::MatchSettings> {
    let views = parse_grid(&o.views)?;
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
        skip_alignment: o.no_align,
        up: up_choice(o),
        ..Default::default()
    };
    Ok(settings)
}

/// Warn about an uncertain orientation (the user sees it; report.json has the numbers); by default,
/// say when each shape kept its own estimate (files of different formats), when A was turned by
/// the pooled up estimate, or when it was taken as given (+y) while its own ground supports clearly
/// point elsewhere.
pub(crate) fn warn_orientation(set: &semmap::matching::MatchSet, o: &MatchOpts) {
    use semmap::upright::Decided;
    if let Some(or) = &set.orientation {
        if up_by_default(o) && o.separate_sources {
            eprintln!(
                "note: A and B are files of different formats, so each shape's up axis comes from its own ground supports where they decide (A {}, B {}); give --up AXIS if both share one",
                or.up_a, or.up_b
            );
        } else if let (true, Some(own), Some(pooled)) =
            (up_by_default(o), or.estimates.first(), or.estimates.get(2))
        {
            if or.up_a != "+y" {
                eprintln!(
                    "note: A's up axis taken as {} from both shapes' ground supports (decided by {}); --up-a +y keeps A as given",
                    or.up_a,
                    pooled.decided_by.as_str()
                );
            } else if pooled.is_weak() && own.decided_by == Decided::Supports && own.axis != "+y" {
                eprintln!(
                    "note: A is taken as given (+y up): the two shapes' ground supports do not decide, but A's alone say it stands on {}: if the map looks wrong, try --up-a auto",
                    own.axis
                );
            }
        }
        tracing::info!(up_a = %or.up_a, up_b = %or.up_b, margin = ?or.margin, relative_margin = or.relative_margin, "orientation");
        let low = semmap::matching::Orientation::LOW_MARGIN;
        if let Some(m) = or.margin.filter(|&m| m < low) {
            let est = |k: usize| or.estimates.get(k).map_or("?", |e| e.axis.as_str());
            eprintln!(
                "warning: near tie between up axes (A {}, B {}; score margin {m:.3} < {low}): if the map looks wrong, give --up-a/--up-b (the ground-support estimate says A {}, B {})",
                or.up_a, or.up_b, est(0), est(1)
            );
        }
    }
}

/// The up axes from `--up`, `--up-a`, `--up-b`. Without any: A's estimated from both shapes'
/// ground supports where they decide, else taken as given (+y) — each shape's own instead for
/// files of different formats (`UpChoice::default_separate`) — unless `--orient-both` (searched)
/// or `--no-orient` / `--no-align` (as given); B's searched unless `--no-orient` (+y). `--up` alone says both
/// shapes share one up axis (`--up auto`: estimated from both shapes pooled, weak or not).
pub(crate) fn up_choice(o: &MatchOpts) -> semmap::matching::UpChoice {
    use semmap::matching::UpChoice;
    if up_by_default(o) {
        return if o.separate_sources {
            UpChoice::default_separate()
        } else {
            UpChoice::default_pair()
        };
    }
    let given = |x: &Option<String>| x.clone().or_else(|| o.up.clone());
    UpChoice {
        a: given(&o.up_a).or_else(|| (!o.orient_both).then(|| "+y".to_string())),
        b: given(&o.up_b).or_else(|| o.no_orient.then(|| "+y".to_string())),
        pooled: o.up.is_some() && o.up_a.is_none() && o.up_b.is_none(),
        weak: None,
        search_weak_b: false,
    }
}

/// Whether two mesh files look like one source, whose files share an up axis (what the default
/// orientation's pooling assumes): the same format (file extension, case aside). A file of another
/// format was made by another tool (spot.obj onto a SMAL_r .off: +y up against −y up).
pub(crate) fn same_source(a: &Path, b: &Path) -> bool {
    let ext = |p: &Path| {
        p.extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
    };
    ext(a) == ext(b)
}

/// `o` for the pair of files `a`, `b` (the default orientation pools nothing when they do not look
/// like one source).
pub(crate) fn for_pair(o: &MatchOpts, a: &Path, b: &Path) -> MatchOpts {
    let mut o = o.clone();
    o.separate_sources = !same_source(a, b);
    o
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

/// Every given up axis names one of the six (checked before any heavy work).
pub(crate) fn check_up(o: &MatchOpts) -> Result<()> {
    for x in [&o.up, &o.up_a, &o.up_b].into_iter().flatten() {
        if x != "auto" && semmap::up_rotation(x).is_none() {
            bail!("--up {x}: expected +y, -y, +z, -z, +x, -x or auto");
        }
    }
    Ok(())
}
