//! `semmap bench matches | cones`: fuzzy-match quality and cone picking against ground truth.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};

use semmap::mesh::UpAxis;
use semmap::orient::Up;

use super::super::*;
use semmap::mesh;

/// A match-benchmark variant: its name, settings, up axes and descriptor output.
struct V {
    name: String,
    settings: semmap::matching::MatchSettings,
    up: semmap::orient::UpChoice,
    output: String,
}

/// `--variants` of `semmap bench matches`: SIZE/PxT/OUTPUT/LIGHTS[/orient], comma-separated.
fn match_variants(variants: &str, up: UpAxis, up_b: Option<UpAxis>) -> Result<Vec<V>> {
    variants
        .split(',')
        .map(|v| {
            let t: Vec<&str> = v.split('/').collect();
            if t.len() != 4 && !(t.len() == 5 && t[4] == "orient") {
                bail!("variant {v}: expected SIZE/PxT/OUTPUT/LIGHTS[/orient]");
            }
            let lights = match t[3] {
                "colored" => semmap_render::LightColors::Colored,
                "white" => semmap_render::LightColors::White,
                o => bail!("variant {v}: lights {o}"),
            };
            Ok(V {
                name: v.to_string(),
                settings: semmap::matching::MatchSettings {
                    render: semmap_render::RenderSettings {
                        size: t[0].parse()?,
                        lights,
                        ..Default::default()
                    },
                    views: parse_grid(t[1])?,
                    ..Default::default()
                },
                up: semmap::orient::UpChoice {
                    a: Some(Up::Axis(up)),
                    b: (t.len() != 5).then(|| Up::Axis(up_b.unwrap_or(up))),
                    ..Default::default()
                },
                output: t[2].to_string(),
            })
        })
        .collect::<Result<_>>()
}

pub(crate) fn bench_matches(
    dir: &Path,
    up: UpAxis,
    up_b: Option<UpAxis>,
    variants: &str,
    models: &[PathBuf],
    limit: Option<usize>,
    sample: usize,
) -> Result<ExitCode> {
    let ds = semmap::bench::Dataset::open(dir)?;
    let vs = match_variants(variants, up, up_b)?;
    let models = super::or_default_model(models.to_vec())?;
    let pairs = ds.first(limit);
    println!(
        "{:<28} {:<44} {:>8} {:>7} {:>7} {:>6} {:>5} {:>7} {:>7}",
        "variant", "pair", "matches", "median", "mean", "<10", "IoU", "align°", "s"
    );
    println!(
        "{:>28} (then 'face': unique face pairs at face centroids, the thesis' Table 4.2 measure)",
        ""
    );
    let runs = models.iter().flat_map(|m| vs.iter().map(move |v| (m, v)));
    for (model_path, v) in runs {
        let spec = semmap_onnx::ModelSpec {
            matching_output: v.output.clone(),
            ..semmap_onnx::ModelSpec::for_model(model_path, None)?
        };
        if models.len() > 1 {
            println!("model {}", model_path.display());
        }
        let mut vit = semmap_onnx::Vit::load(model_path, spec, 0)?;
        let (mut med, mut mean, mut face_mean, mut secs) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (na, nb) in &pairs {
            let a = load_genus0(&ds.shape(na), None)?;
            let b = load_genus0(&ds.shape(nb), None)?;
            let ga = semmap::eval::load_vts(&ds.corres(na), a.vertices.len())?;
            let gb = semmap::eval::load_vts(&ds.corres(nb), b.vertices.len())?;
            let t = std::time::Instant::now();
            let set = semmap::matching::fuzzy_matches(
                &mut vit,
                &a,
                &b,
                &v.settings,
                &v.up,
                |_, _, _| {},
            )?;
            let dt = t.elapsed().as_secs_f64();
            let st = semmap::eval::stats(semmap::eval::match_errors(
                &set.matches,
                &a,
                &b,
                &ga,
                &gb,
                sample,
                0,
            )?);
            let faces = semmap::eval::face_pairs(&set.matches);
            let sf = semmap::eval::stats(semmap::eval::match_errors(
                &faces, &a, &b, &ga, &gb, sample, 0,
            )?);
            println!(
                "{:<28} {:<44} {:>8} {:>7.1} {:>7.1} {:>5.0}% {:>5.2} {:>7.0} {:>7.1}",
                v.name,
                format!("{na} → {nb}"),
                set.matches.len(),
                st.median,
                st.mean,
                100.0 * st.under_10,
                set.foreground_iou,
                set.alignment.as_ref().map_or(0.0, |a| a.degrees),
                dt
            );
            if let Some(o) = &set.orientation {
                println!(
                    "{:<28} ups found: A {} B {} (margin {:.3}, relative {:.3})",
                    "  orient",
                    o.up_a,
                    o.up_b,
                    o.margin.unwrap_or(f64::NAN),
                    o.relative_margin
                );
            }
            println!(
                "{:<28} {:<44} {:>8} {:>7.1} {:>7.1} {:>5.0}%",
                "  face",
                "",
                faces.len(),
                sf.median,
                sf.mean,
                100.0 * sf.under_10
            );
            med.push(st.median);
            mean.push(st.mean);
            face_mean.push(sf.mean);
            secs.push(dt);
        }
        let avg = |x: &[f64]| x.iter().sum::<f64>() / x.len().max(1) as f64;
        println!(
            "{:<28} {:<44} {:>8} {:>7.1} {:>7.1} {:>6} {:>5} {:>7} {:>7.1}   face mean {:.1}",
            v.name,
            "MEAN over pairs",
            "",
            avg(&med),
            avg(&mean),
            "",
            "",
            "",
            avg(&secs),
            avg(&face_mean)
        );
    }
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn bench_cones(dir: &Path, matches_dir: &Path, patches: &str) -> Result<ExitCode> {
    use semmap::matching::Correspondence;
    use semmap::param::{pick_cones, ConeSettings};
    let ds = semmap::bench::Dataset::open(dir)?;
    let variants: Vec<usize> = patches
        .split(',')
        .map(|s| s.trim().parse())
        .collect::<Result<_, _>>()?;
    let mut errs: Vec<Vec<f64>> = vec![Vec::new(); variants.len()];
    let mut all_ok = vec![0usize; variants.len()];
    let mut n_pairs = 0;
    println!(
        "{:<50} {}",
        "pair",
        variants
            .iter()
            .map(|p| format!("{:>24}", format!("patches {p}")))
            .collect::<String>()
    );
    for (i, (na, nb)) in ds.pairs.iter().enumerate() {
        let mf = matches_dir.join(format!("{}", i + 1)).join("matches.bin");
        if !mf.exists() {
            continue;
        }
        let ms = semmap::mesh::correspondence::load(&mf)?;
        let (a, _) = mesh::load_mesh(&ds.shape(na))?;
        let (b, _) = mesh::load_mesh(&ds.shape(nb))?;
        let ga = semmap::eval::load_vts(&ds.corres(na), a.vertices.len())?;
        let gb = semmap::eval::load_vts(&ds.corres(nb), b.vertices.len())?;
        let (ta, tb) = (mesh::Topology::new(&a), mesh::Topology::new(&b));
        let mut row = format!("{:<50}", format!("{na} → {nb} ({} matches)", ms.len()));
        for (k, &p) in variants.iter().enumerate() {
            let pick = pick_cones(
                &a,
                &b,
                &ms,
                &ConeSettings {
                    patches: p,
                    ..Default::default()
                },
            )?;
            let mut cm = Vec::new();
            for (va, vb) in [
                (pick.a.root, pick.b.root),
                (pick.a.a, pick.b.a),
                (pick.a.c, pick.b.c),
            ] {
                cm.push(
                    Correspondence::of_vertices((&a, &ta, va), (&b, &tb, vb))
                        .context("cone vertex without faces")?,
                );
            }
            let e = semmap::eval::match_errors(&cm, &a, &b, &ga, &gb, 3, 0)?;
            if e.iter().all(|&x| x < 10.0) {
                all_ok[k] += 1;
            }
            row += &format!(
                "{:>24}",
                format!("{:.0} {:.0} {:.0} (τ {:.2})", e[0], e[1], e[2], pick.tau)
            );
            errs[k].extend(e);
        }
        println!("{row}");
        n_pairs += 1;
    }
    for (k, &p) in variants.iter().enumerate() {
        let e = &errs[k];
        let under = e.iter().filter(|&&x| x < 10.0).count();
        println!(
            "patches {p}: cone error median {:.1}, mean {:.1} (×100/√area); {under}/{} cones under 10; {}/{n_pairs} pairs with all three under 10",
            semmap::eval::median(&mut e.clone()),
            e.iter().sum::<f64>() / e.len().max(1) as f64,
            e.len(),
            all_ok[k]
        );
    }
    Ok(ExitCode::SUCCESS)
}
