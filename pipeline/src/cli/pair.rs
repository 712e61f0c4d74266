//! `semmap A B`: every stage, inputs checked first, outputs written only at the end.

use std::path::Path;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use semmap::mesh::{self, validate};

use super::*;

/// `semmap A B`: every stage, inputs checked first, outputs written only at the end (atomically).
pub(crate) fn pair_cmd(p: &PairArgs) -> Result<ExitCode> {
    let (a_path, b_path) = match (&p.a, &p.b) {
        (Some(a), Some(b)) => (a.as_path(), b.as_path()),
        _ => bail!("semmap A B: two mesh files are needed"),
    };
    let o = &for_pair(&p.matching, a_path, b_path);
    let t0 = std::time::Instant::now();
    let mut times = serde_json::Map::new();
    let lap = |times: &mut serde_json::Map<String, serde_json::Value>,
               name: &str,
               t: &mut std::time::Instant| {
        times.insert(
            name.to_string(),
            serde_json::json!(t.elapsed().as_secs_f64()),
        );
        *t = std::time::Instant::now();
    };
    let mut t = std::time::Instant::now();
    // Inputs first: both meshes (as given, and turned upright for the renders), ground truth.
    check_up(o)?;
    let a = load_genus0(a_path, None)?;
    let b = load_genus0(b_path, None)?;
    let gt = match (&o.gt_a, &o.gt_b) {
        (Some(ga), Some(gb)) => Some(load_gt(ga, gb, &a, &b)?),
        (None, None) => None,
        _ => bail!("--gt-a and --gt-b go together"),
    };
    if o.threads > 0 {
        rayon::ThreadPoolBuilder::new()
            .num_threads(o.threads)
            .build_global()
            .ok();
    }
    semmap_models::set_threads(o.threads);
    p.surface.apply_device()?;
    let plan = MatchPlan::new(o)?;
    let cache = semmap::cache::StageCache::new(&p.out, !p.no_cache);
    let mkey = plan.key(a_path, b_path)?;
    let ckey = {
        let mut k = semmap::cache::Key::new("cones");
        k.add(mkey.hex().as_bytes())
            .add(format!("{:?}", p.cut).as_bytes());
        k
    };
    lap(&mut times, "load", &mut t);
    use semmap::cache::Outcome;
    let off_or = |hit: bool| {
        if !cache.enabled() {
            Outcome::Off
        } else if hit {
            Outcome::Hit
        } else {
            Outcome::Miss
        }
    };
    let (set, matches_cache) = match cache.get_matches(&mkey) {
        Some(set) => {
            if !p.quiet {
                eprintln!(
                    "fuzzy matches: reused from {} ({} matches)",
                    p.out.join("cache").display(),
                    set.matches.len()
                );
            }
            warn_orientation(&set, o);
            (set, Outcome::Hit)
        }
        None => {
            let set = run_matches(&a, &b, o, plan, p.quiet)?;
            cache.put_matches(&mkey, &set)?;
            (set, off_or(false))
        }
    };
    lap(&mut times, "matches", &mut t);
    let (cs, ls) = p.cut.settings();
    let ds = semmap_models::distil::DistilSettings {
        iterations: p.iterations,
        seed: p.seed,
        ..Default::default()
    };
    let cached_cones: Option<semmap::param::ConePick> = cache.get_json("cones", &ckey);
    let cones_cache = off_or(cached_cones.is_some());
    let MapRun {
        pick,
        pa,
        pb,
        r,
        surface,
        seconds,
    } = {
        let ns = p.surface.settings()?;
        map_from_matches(
            &a,
            &b,
            &set.matches,
            &p.cut,
            &ds,
            p.quiet,
            cached_cones,
            ns.as_ref().map(|ns| (ns, &cache, &mkey)),
        )?
    };
    if cones_cache == Outcome::Miss {
        cache.put_json("cones", &ckey, &pick)?;
    }
    for (name, secs) in ["cones", "cut_and_layout", "surface", "map"]
        .into_iter()
        .zip(seconds)
    {
        times.insert(name.to_string(), serde_json::json!(secs));
    }
    t = std::time::Instant::now();
    let acc = match &gt {
        Some((ga, gb)) => Some(semmap::map::accuracy(&b, &r.a_to_b, ga, gb, 1000, 0)?),
        None => None,
    };
    if acc.is_some() {
        // Scoring against ground truth (Steiner geodesics on B) is not part of making the map.
        lap(&mut times, "evaluate", &mut t);
    }
    // Colours: A by position (its bounding box as RGB), carried to B through b_to_a.
    let (lo, hi) = a.bounds();
    let col_a: Vec<[f64; 3]> = a
        .vertices
        .iter()
        .map(|v| [0, 1, 2].map(|k| (v[k] - lo[k]) / (hi[k] - lo[k]).max(1e-12)))
        .collect();
    let col_b: Vec<[f64; 3]> = r
        .b_to_a
        .iter()
        .map(|im| {
            let f = a.faces[im.face as usize];
            [0, 1, 2].map(|k| {
                (0..3)
                    .map(|c| im.bary[c] * col_a[f[c] as usize][k])
                    .sum::<f64>()
            })
        })
        .collect();
    let to_u8 = |c: &[[f64; 3]]| -> Vec<[u8; 3]> {
        c.iter()
            .map(|x| x.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8))
            .collect()
    };
    std::fs::create_dir_all(&p.out)
        .with_context(|| format!("{}: cannot create the output folder", p.out.display()))?;
    semmap::matching::save_matches(&p.out.join("matches.bin"), &set.matches)?;
    semmap::map::write_table(&p.out.join("a_to_b.txt"), &r.a_to_b)?;
    semmap::map::write_table(&p.out.join("b_to_a.txt"), &r.b_to_a)?;
    mesh::save_ply(&p.out.join("a.ply"), &a, Some(&to_u8(&col_a)))?;
    mesh::save_ply(&p.out.join("b.ply"), &b, Some(&to_u8(&col_b)))?;
    let png = semmap::param::draw::layouts_png(&[(&a, &pa), (&b, &pb)], 768)
        .map_err(|e| anyhow::anyhow!("layout picture: {e}"))?;
    mesh::write_atomic(&p.out.join("layouts.png"), &png)?;
    let (rot_a, rot_b) = set
        .orientation
        .as_ref()
        .map_or((semmap_render::IDENTITY, semmap_render::IDENTITY), |o| {
            (o.rotation_a, o.rotation_b)
        });
    let name = |x: &Path| {
        x.file_name()
            .map_or(x.display().to_string(), |n| n.to_string_lossy().to_string())
    };
    let up_of = |k: usize| {
        set.orientation.as_ref().map_or("+y".to_string(), |o| {
            if k == 0 {
                o.up_a.clone()
            } else {
                o.up_b.clone()
            }
        })
    };
    let panels = [
        semmap::picture::Panel {
            mesh: &a,
            rotation: rot_a,
            colors: &col_a,
            cones: pick.a.as_array(),
            cuts: vec![&pa.cut.path_a, &pa.cut.path_c],
            label: format!("A {} (up {}): colours by position", name(a_path), up_of(0)),
        },
        semmap::picture::Panel {
            mesh: &b,
            rotation: rot_b,
            colors: &col_b,
            cones: pick.b.as_array(),
            cuts: vec![&pb.cut.path_a, &pb.cut.path_c],
            label: format!(
                "B {} (up {}): A's colours through the map",
                name(b_path),
                up_of(1)
            ),
        },
    ];
    let secs = |k: &str| times.get(k).and_then(|v| v.as_f64()).unwrap_or(0.0);
    let footer = vec![
        format!(
            "times: matches {:.1}s ({}), cones {:.1}s, cut+layout {:.1}s, map {:.1}s",
            secs("matches"),
            match matches_cache {
                Outcome::Hit => "cached",
                _ => "computed",
            },
            seconds[0],
            seconds[1],
            seconds[3]
        ),
        format!(
            "{} fuzzy matches, {} kept; Inv {:.2}%, Bij {:.4}{}",
            set.matches.len(),
            r.training.matches_kept,
            r.inv_percent,
            r.bij,
            acc.as_ref().map_or(String::new(), |x| format!(
                "; Acc {:.1} (x100/sqrt area)",
                x.mean
            ))
        ),
        "dots: cones (red root, green a, blue c); dark lines: the cut".to_string(),
    ];
    let png = semmap::picture::summary_png(&panels, 4, 256, &footer)
        .map_err(|e| anyhow::anyhow!("summary picture: {e}"))?;
    mesh::write_atomic(&p.out.join("summary.png"), &png)?;
    lap(&mut times, "write", &mut t);
    let input = |path: &Path, m: &mesh::Mesh| {
        let v = validate(m);
        serde_json::json!({ "path": path.display().to_string(), "vertices": m.vertices.len(), "faces": m.faces.len(), "genus": v.genus })
    };
    let report = serde_json::json!({
        "inputs": { "a": input(a_path, &a), "b": input(b_path, &b) },
        "settings": {
            "model": o.model.as_ref().map_or("default (DinoV2 ViT-S/14)".to_string(), |m| m.display().to_string()),
            "views": o.views, "size": o.size, "align_size": o.align_size, "up": up_choice(o),
            "cones": cs, "layout": ls, "map": ds, "seed": p.seed,
            "surface_b": p.surface.settings()?.map_or(serde_json::json!("pl"), |n| serde_json::json!({ "neural": n })),
        },
        "surface_b": surface.as_ref().map(|(rep, hit)| serde_json::json!({ "fit": rep, "cached": hit })),
        "seconds": times,
        "seconds_total": t0.elapsed().as_secs_f64(),
        "cache": { "matches": matches_cache, "cones": cones_cache, "key": mkey.hex() },
        "fuzzy_matches": set.matches.len(),
        "kept_matches": r.training.matches_kept,
        "alignment": set.alignment,
        "orientation": set.orientation,
        "cones": { "a": pick.a, "b": pick.b, "match_counts": pick.counts, "distances": pick.distances, "tau": pick.tau },
        "metrics": {
            "inv_percent": r.inv_percent,
            "inv_jacobian_percent": r.inv_jacobian_percent,
            "bij": r.bij,
            "inverse_failures": r.inverse_failures,
            "layout_sd_mean": [pa.report.sd_mean, pb.report.sd_mean],
            "acc_x100": acc,
        },
    });
    mesh::write_atomic(
        &p.out.join("report.json"),
        serde_json::to_string_pretty(&report)?.as_bytes(),
    )?;
    println!(
        "{} → {}: {}{} fuzzy matches, {} kept; Inv {:.2}% (continuous {:.2}%); Bij {:.4}{}; {:.0} s (matches {:.0} s, map {:.0} s); wrote {}",
        a_path.display(),
        b_path.display(),
        set.orientation.as_ref().map_or(String::new(), |o| format!("up A {} / B {}, B turned {:.0}°; ", o.up_a, o.up_b, o.alignment.degrees)),
        set.matches.len(),
        r.training.matches_kept,
        r.inv_percent,
        r.inv_jacobian_percent,
        r.bij,
        acc.map_or(String::new(), |x| format!("; Acc mean {:.1} (×100/√area)", x.mean)),
        t0.elapsed().as_secs_f64(),
        report["seconds"]["matches"].as_f64().unwrap_or(0.0),
        report["seconds"]["map"].as_f64().unwrap_or(0.0),
        p.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
