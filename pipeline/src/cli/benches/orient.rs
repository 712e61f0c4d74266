//! `semmap bench align | orient | up`: the heading alignment, the orientation search and the up
//! estimates against the datasets' known up axes and ground truth.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};

use semmap::mesh::UpAxis;
use semmap::orient::Up;

use super::super::*;

pub(crate) fn bench_align(
    dir: &Path,
    up: UpAxis,
    variants: &str,
    limit: Option<usize>,
) -> Result<ExitCode> {
    let variants_arg = variants;
    let ds = semmap::bench::Dataset::open(dir)?;
    // SIZE:pca|gbuffer[:refine][:mirror][:eE1/E2/…]
    let variants: Vec<(u32, bool, bool, Vec<f32>, bool)> = variants
        .split(',')
        .map(|v| {
            let t: Vec<&str> = v.split(':').collect();
            let bad = || {
                anyhow::anyhow!(
                    "variant {v}: expected SIZE:pca|gbuffer[:refine][:mirror][:eDEG/DEG…]"
                )
            };
            if t.len() < 2 || t.len() > 5 || !matches!(t[1], "pca" | "gbuffer") {
                return Err(bad());
            }
            let (mut refine, mut elev, mut mirror) = (false, vec![0.0f32], false);
            for x in &t[2..] {
                if *x == "refine" {
                    refine = true;
                } else if *x == "mirror" {
                    mirror = true;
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
                mirror,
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
        for (k, (size, gbuf, refine, elev, mirror)) in variants.iter().enumerate() {
            let (size, gbuf, refine) = (*size, *gbuf, *refine);
            let s = semmap::matching::MatchSettings {
                align_elevations: elev.clone(),
                align_size: size,
                align_gbuffer_mask: gbuf,
                refine_degrees: if refine { vec![-10.0, 10.0] } else { vec![] },
                align_mirror: *mirror,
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

/// The up axes `semmap bench orient --search` searches.
fn search_choice(search: &str) -> Result<semmap::orient::UpChoice> {
    use semmap::orient::UpChoice;
    Ok(match search {
        "both" => UpChoice::default(),
        "b" => UpChoice {
            a: Some(Up::Axis(UpAxis::PosY)),
            b: None,
            ..Default::default()
        },
        "auto" => UpChoice {
            a: Some(Up::Auto),
            b: None,
            ..Default::default()
        },
        "auto-both" => UpChoice {
            a: Some(Up::Auto),
            b: Some(Up::Auto),
            ..Default::default()
        },
        "shared" => UpChoice {
            a: Some(Up::Auto),
            b: Some(Up::Auto),
            pooled: true,
            weak: None,
            search_weak_b: false,
        },
        "default" => UpChoice::default_pair(),
        x => bail!("--search {x}: expected both, b, auto, auto-both, shared or default"),
    })
}

/// The orientation search's settings (matching views for the match comparison; the scoring rule
/// and verification count from SEMMAP_ORIENT_SCORE / SEMMAP_ORIENT_VERIFY, for experiments).
fn orient_settings(views: Option<(usize, usize)>) -> semmap::matching::MatchSettings {
    semmap::matching::MatchSettings {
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
    }
}

pub(crate) fn bench_orient(
    dir: &Path,
    up: UpAxis,
    limit: Option<usize>,
    views: &str,
    sample: usize,
    search: &str,
) -> Result<ExitCode> {
    let searched = search_choice(search)?;
    use semmap::matching::fuzzy_matches;
    use semmap::orient::UpChoice;
    use semmap_render::{matmul, rot_y, transpose};
    let ds = semmap::bench::Dataset::open(dir)?;
    let truth = up.rotation();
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
        let base = orient_settings(views);
        let hand = UpChoice {
            a: Some(Up::Axis(up)),
            b: Some(Up::Axis(up)),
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
    let ups: Vec<UpAxis> = ups
        .split(',')
        .map(|x| x.parse())
        .collect::<Result<_, _>>()?;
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
                        a: Some(Up::Axis(UpAxis::PosY)),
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
            dref += (by_ref == Some(*truth)) as usize;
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
                by_ref.map_or("-".to_string(), |a| a.to_string()),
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
            pooled_pairs(dir, &loaded, *truth)?;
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

/// Over a dataset's pairs: the pooled up estimate (`--up auto`), A's own (`--up-a auto`) and the
/// default's A against the dataset's up axis `truth`.
fn pooled_pairs(
    dir: &Path,
    loaded: &std::collections::HashMap<String, semmap::Mesh>,
    truth: UpAxis,
) -> Result<()> {
    use semmap::orient::UpChoice;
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
        pooled += (e.axis == truth) as usize;
        alone += (est[0].axis == truth) as usize;
        dflt += (choice.a == Some(Up::Axis(truth))) as usize;
        pn += 1;
        if e.axis != truth {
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
    Ok(())
}
