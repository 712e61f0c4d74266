//! `semmap bench …`: benchmarks and measurements against the benchmark datasets (docs/BENCHMARKS.md).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use semmap::mesh::{self, shapes};

use super::*;

/// `semmap bench …`: one benchmark.
pub(crate) fn run_bench(what: Bench) -> Result<ExitCode> {
    match what {
        Bench::Matches {
            dataset,
            up,
            variants,
            up_b,
            pairs,
            sample,
        } => bench_matches(&dataset, &up, up_b.as_deref(), &variants, pairs, sample),
        Bench::Vit { sizes, repeat } => {
            let sizes: Vec<usize> = sizes
                .split(',')
                .map(|s| s.parse())
                .collect::<Result<_, _>>()?;
            semmap::bench::vit(&semmap_onnx::default_model_path()?, &sizes, repeat)?;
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
        } => bench_align(&dataset, &up, &variants, pairs),
        Bench::Orient {
            dataset,
            up,
            pairs,
            views,
            sample,
            search,
        } => bench_orient(&dataset, &up, pairs, &views, sample, &search),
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
                let (m, _) = mesh::load_mesh(&p)?;
                mesh::validate::validate(&m).require_genus0(&p)?;
                let name = p
                    .file_stem()
                    .map_or(String::new(), |s| s.to_string_lossy().into_owned());
                ms.push((name, m));
            }
            let variants: Vec<String> = variants.split(',').map(str::to_owned).collect();
            let rows = semmap::surfaces::bench(&ms, &variants).map_err(|e| anyhow::anyhow!(e))?;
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

pub(crate) fn bench_align(
    dir: &Path,
    up: &str,
    variants: &str,
    limit: Option<usize>,
) -> Result<ExitCode> {
    let variants_arg = variants;
    let ds = semmap::bench::Dataset::open(dir)?;
    // SIZE:pca|gbuffer[:refine][:eE1/E2/…]
    let variants: Vec<(u32, bool, bool, Vec<f32>)> = variants
        .split(',')
        .map(|v| {
            let t: Vec<&str> = v.split(':').collect();
            let bad =
                || anyhow::anyhow!("variant {v}: expected SIZE:pca|gbuffer[:refine][:eDEG/DEG…]");
            if t.len() < 2 || t.len() > 4 || !matches!(t[1], "pca" | "gbuffer") {
                return Err(bad());
            }
            let (mut refine, mut elev) = (false, vec![0.0f32]);
            for x in &t[2..] {
                if *x == "refine" {
                    refine = true;
                } else if let Some(e) = x.strip_prefix('e') {
                    elev = e
                        .split('/')
                        .map(|d| d.parse::<f32>().map_err(|_| bad()))
                        .collect::<Result<_>>()?;
                } else {
                    return Err(bad());
                }
            }
            Ok((
                t[0].parse().with_context(|| format!("variant {v}"))?,
                t[1] == "gbuffer",
                refine,
                elev,
            ))
        })
        .collect::<Result<_>>()?;
    let names: Vec<&str> = variants_arg.split(',').collect();
    let mut vit = default_vit()?;
    let pairs = ds.first(limit);
    let mut header = format!("{:<44} {:>7}", "pair", "GT°");
    for name in &names {
        header += &format!(" {name:>22}");
    }
    println!("{header}");
    let mut errs = vec![Vec::new(); variants.len()];
    for (na, nb) in &pairs {
        let mut a = load_genus0(&ds.shape(na), Some(up))?;
        let mut b = load_genus0(&ds.shape(nb), Some(up))?;
        a.normalize_unit_box();
        b.normalize_unit_box();
        let ga = semmap::eval::load_vts(&ds.corres(na), a.vertices.len())?;
        let gb = semmap::eval::load_vts(&ds.corres(nb), b.vertices.len())?;
        let gt = semmap::bench::gt_heading(&a, &b, &ga, &gb);
        let mut row = format!("{:<44} {:>7.0}", format!("{na} → {nb}"), gt);
        for (k, (size, gbuf, refine, elev)) in variants.iter().enumerate() {
            let (size, gbuf, refine) = (*size, *gbuf, *refine);
            let s = semmap::matching::MatchSettings {
                align_elevations: elev.clone(),
                align_size: size,
                align_gbuffer_mask: gbuf,
                refine_degrees: if refine { vec![-10.0, 10.0] } else { vec![] },
                ..Default::default()
            };
            let al = semmap::orient::align(&mut vit, &a, &b, &s)?;
            let e = semmap::bench::angle_diff(al.degrees as f64, gt);
            errs[k].push(e);
            row += &format!(" {:>15.0}° ({:>3.0})", al.degrees, e);
        }
        println!("{row}");
    }
    let mut foot = format!("{:<44} {:>7}", "within 30° of GT (mean error)", "");
    for e in &errs {
        let ok = e.iter().filter(|&&x| x <= 30.0).count();
        let mean = e.iter().sum::<f64>() / e.len().max(1) as f64;
        foot += &format!(" {:>22}", format!("{ok}/{} (mean {mean:.0}°)", e.len()));
    }
    println!("{foot}");
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn bench_orient(
    dir: &Path,
    up: &str,
    limit: Option<usize>,
    views: &str,
    sample: usize,
    search: &str,
) -> Result<ExitCode> {
    let searched = match search {
        "both" => UpChoice::default(),
        "b" => UpChoice {
            a: Some("+y".into()),
            b: None,
            ..Default::default()
        },
        "auto" => UpChoice {
            a: Some("auto".into()),
            b: None,
            ..Default::default()
        },
        "auto-both" => UpChoice {
            a: Some("auto".into()),
            b: Some("auto".into()),
            ..Default::default()
        },
        "shared" => UpChoice {
            a: Some("auto".into()),
            b: Some("auto".into()),
            pooled: true,
            weak: None,
            search_weak_b: false,
        },
        "default" => UpChoice::default_pair(),
        x => bail!("--search {x}: expected both, b, auto, auto-both, shared or default"),
    };
    use semmap::matching::{fuzzy_matches, MatchSettings};
    use semmap::orient::UpChoice;
    use semmap_render::{matmul, rot_y, transpose};
    let ds = semmap::bench::Dataset::open(dir)?;
    let truth = semmap::up_rotation(up).with_context(|| format!("--up {up}"))?;
    let views = if views == "0" {
        None
    } else {
        Some(parse_grid(views)?)
    };
    let mut vit = default_vit()?;
    let pairs = ds.first(limit);
    println!(
        "{:<44} {:>4} {:>4} {:>7} {:>7} {:>6} {:>6} {:>8} {:>8} {:>6}",
        "pair", "upA", "upB", "margin", "rel.m", "rot°", "s", "hand", "auto", "ratio"
    );
    let (mut ok_a, mut ok_b, mut ok_rot, mut ok_match, mut n) = (0, 0, 0, 0, 0);
    let mut secs = Vec::new();
    let mut shapes_ok = std::collections::BTreeMap::<String, bool>::new();
    for (na, nb) in &pairs {
        let a = load_genus0(&ds.shape(na), None)?;
        let b = load_genus0(&ds.shape(nb), None)?;
        let ga = semmap::eval::load_vts(&ds.corres(na), a.vertices.len())?;
        let gb = semmap::eval::load_vts(&ds.corres(nb), b.vertices.len())?;
        let (ua, ub) = (upright(a.clone(), Some(up))?, upright(b.clone(), Some(up))?);
        let gt = semmap::bench::gt_heading(&ua, &ub, &ga, &gb) as f32;
        let true_rel = matmul(&matmul(&transpose(&truth), &rot_y(gt)), &truth);
        let base = MatchSettings {
            views: views.unwrap_or((1, 1)),
            orient_score: match std::env::var("SEMMAP_ORIENT_SCORE").as_deref() {
                Ok("fraction") => semmap::features::OrientScore::Fraction,
                _ => semmap::features::OrientScore::Count,
            },
            orient_verify: std::env::var("SEMMAP_ORIENT_VERIFY")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(1),
            ..Default::default()
        };
        let hand = UpChoice {
            a: Some(up.to_string()),
            b: Some(up.to_string()),
            ..Default::default()
        };
        let (o, e_auto, e_hand) = if views.is_some() {
            let sa = fuzzy_matches(&mut vit, &a, &b, &base, &searched, |_, _, _| {})?;
            let sh = fuzzy_matches(&mut vit, &a, &b, &base, &hand, |_, _, _| {})?;
            let e =
                |m: &[semmap::matching::Correspondence]| -> Result<f64> {
                    Ok(semmap::eval::stats(semmap::eval::match_errors(
                        m, &a, &b, &ga, &gb, sample, 0,
                    )?)
                    .median)
                };
            (
                sa.orientation.context("orientation")?,
                Some(e(&sa.matches)?),
                Some(e(&sh.matches)?),
            )
        } else {
            (
                semmap::orient::orient(&mut vit, &a, &b, &base, &searched)?,
                None,
                None,
            )
        };
        tracing::info!(scores = ?o.scores, verify = ?o.verify, "orientation scores (rows: A's +y -y +z -z +x -x)");
        let found_rel = matmul(&transpose(&o.rotation_a), &o.rotation_b);
        let rot_err = semmap::orient::rotation_angle(&found_rel, &true_rel);
        for alt in &o.alternatives {
            let e = semmap::orient::rotation_angle(
                &matmul(&transpose(&alt.rotation_a), &alt.rotation_b),
                &true_rel,
            );
            println!(
                "    rule {:?}: A {} B {}, relative rotation error {e:.0}°",
                alt.score, alt.up_a, alt.up_b
            );
        }
        n += 1;
        ok_a += (o.up_a == up) as usize;
        ok_b += (o.up_b == up) as usize;
        ok_rot += (rot_err <= 30.0) as usize;
        *shapes_ok.entry(na.clone()).or_insert(true) &= o.up_a == up;
        *shapes_ok.entry(nb.clone()).or_insert(true) &= o.up_b == up;
        secs.push(o.seconds);
        let ratio = e_auto.zip(e_hand).map(|(x, y)| x / y.max(1e-9));
        ok_match += ratio.is_some_and(|r| r <= 1.1) as usize;
        let f = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.1}"));
        println!(
            "{:<44} {:>4} {:>4} {:>7.3} {:>7.3} {:>6.0} {:>6.1} {:>8} {:>8} {:>6}",
            format!("{na} → {nb}"),
            o.up_a,
            o.up_b,
            o.margin.unwrap_or(f64::NAN),
            o.relative_margin,
            rot_err,
            o.seconds,
            f(e_hand),
            f(e_auto),
            ratio.map_or("-".to_string(), |r| format!("{r:.2}"))
        );
    }
    let shapes_right = shapes_ok.values().filter(|&&x| x).count();
    println!(
        "up right: A {ok_a}/{n}, B {ok_b}/{n}, shapes {shapes_right}/{} (every pair they are in); relative rotation within 30°: {ok_rot}/{n}; \
         matches within 10% of hand-fixed: {ok_match}/{n}; search median {:.1} s",
        shapes_ok.len(),
        semmap::eval::median(&mut secs)
    );
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn bench_up(
    datasets: &[PathBuf],
    ups: &str,
    reference: Option<&Path>,
) -> Result<ExitCode> {
    use semmap::matching::MatchSettings;
    use semmap::orient::{orient, UpChoice};
    let ups: Vec<&str> = ups.split(',').collect();
    if ups.len() != datasets.len() {
        bail!(
            "--up: one axis per dataset ({} given for {})",
            ups.len(),
            datasets.len()
        );
    }
    // The ViT alternative: the shape's up searched against an upright reference's ring.
    let mut vit_ref = match reference {
        Some(p) => Some((default_vit()?, load_genus0(p, None)?)),
        None => None,
    };
    println!(
        "{:<36} {:>5} {:>5} {:>9}  {:>4}  supports/top pieces/extent per candidate (+y -y +z -z +x -x)",
        "shape", "truth", "found", "decided", "ref"
    );
    let (mut ok, mut ok_ref, mut n) = (0, 0, 0);
    for (dir, truth) in datasets.iter().zip(&ups) {
        let names = mesh_files(std::slice::from_ref(dir))?;
        let (mut dok, mut dref, mut dn, mut weak) = (0, 0, 0, 0);
        // The shapes by file stem, for the pairs below (each loaded once).
        let mut loaded = std::collections::HashMap::new();
        for p in &names {
            let x = load_genus0(p, None)?;
            let e = semmap::orient::estimate::estimate_up(&x);
            let by_ref = match &mut vit_ref {
                Some((vit, r)) => {
                    let choice = UpChoice {
                        a: Some("+y".into()),
                        b: None,
                        ..Default::default()
                    };
                    let s = MatchSettings {
                        views: (1, 1),
                        ..Default::default()
                    };
                    Some(orient(vit, r, &x, &s, &choice)?.up_b)
                }
                None => None,
            };
            dok += (e.axis == *truth) as usize;
            dref += by_ref.as_ref().is_some_and(|a| a == truth) as usize;
            weak += e.is_weak() as usize;
            dn += 1;
            let cells: Vec<String> = e
                .candidates
                .iter()
                .map(|c| format!("{}/{}/{:.2}", c.supports, c.top_pieces, c.extent))
                .collect();
            println!(
                "{:<36} {:>5} {:>5} {:>9}  {:>4}  {}",
                p.file_stem()
                    .map_or(String::new(), |s| s.to_string_lossy().into_owned()),
                truth,
                e.axis,
                e.decided_by.as_str(),
                by_ref.unwrap_or_else(|| "-".into()),
                cells.join(" ")
            );
            if let Some(stem) = p.file_stem() {
                loaded.insert(stem.to_string_lossy().into_owned(), x);
            }
        }
        println!(
            "{}: up right on {dok}/{dn} ({weak} decided by the extent alone or tied){}",
            dir.display(),
            if vit_ref.is_some() {
                format!("; against the reference: {dref}/{dn}")
            } else {
                String::new()
            }
        );
        ok += dok;
        ok_ref += dref;
        n += dn;
        // Pairs: the estimate both shapes share (`--up auto`) against A's alone (`--up-a auto`).
        if dir.join("pairs.txt").is_file() {
            let ds = semmap::bench::Dataset::open(dir)?;
            let (mut pooled, mut alone, mut dflt, mut pn) = (0, 0, 0, 0);
            for (na, nb) in ds.first(None) {
                let (Some(a), Some(b)) = (loaded.get(&na), loaded.get(&nb)) else {
                    bail!(
                        "{}: pairs.txt names {na} or {nb}, not in shapes/",
                        dir.display()
                    );
                };
                let (choice, est) = UpChoice::default_pair().resolve(a, b);
                let e = &est[2];
                pooled += (e.axis == *truth) as usize;
                alone += (est[0].axis == *truth) as usize;
                dflt += (choice.a.as_deref() == Some(*truth)) as usize;
                pn += 1;
                if e.axis != *truth {
                    println!(
                        "    pair {na} → {nb}: pooled {} ({})",
                        e.axis,
                        e.decided_by.as_str()
                    );
                }
            }
            println!(
                "{}: pairs: pooled up right on {pooled}/{pn} (`--up auto`); A's own estimate {alone}/{pn} (`--up-a auto`); \
                 A's up by default (pooled where the contacts decide, else +y) {dflt}/{pn}",
                dir.display()
            );
        }
    }
    println!(
        "all: up right on {ok}/{n}{}",
        if vit_ref.is_some() {
            format!("; against the reference: {ok_ref}/{n}")
        } else {
            String::new()
        }
    );
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn bench_matches(
    dir: &Path,
    up: &str,
    up_b: Option<&str>,
    variants: &str,
    limit: Option<usize>,
    sample: usize,
) -> Result<ExitCode> {
    let ds = semmap::bench::Dataset::open(dir)?;
    struct V {
        name: String,
        settings: semmap::matching::MatchSettings,
        up: semmap::orient::UpChoice,
        output: String,
    }
    let vs: Vec<V> = variants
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
                    a: Some(up.to_string()),
                    b: (t.len() != 5).then(|| up_b.unwrap_or(up).to_string()),
                    ..Default::default()
                },
                output: t[2].to_string(),
            })
        })
        .collect::<Result<_>>()?;
    let model_path = semmap_onnx::default_model_path()?;
    let pairs = ds.first(limit);
    println!(
        "{:<28} {:<44} {:>8} {:>7} {:>7} {:>6} {:>5} {:>7} {:>7}",
        "variant", "pair", "matches", "median", "mean", "<10", "IoU", "align°", "s"
    );
    println!(
        "{:>28} (then 'face': unique face pairs at face centroids, the thesis' Table 4.2 measure)",
        ""
    );
    for v in &vs {
        let spec = semmap_onnx::ModelSpec {
            matching_output: v.output.clone(),
            ..semmap_onnx::ModelSpec::dinov2_default()
        };
        let mut vit = semmap_onnx::Vit::load(&model_path, spec, 0)?;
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
