//! `semmap bench heading`: the heading hypotheses of the alignment (its pick, the half-turn, the
//! best other heading) against the ground truth, each tested with a cheap set of fuzzy matches:
//! their consistency ([`semmap::orient::consistency`]) and their error.

use std::path::Path;
use std::process::ExitCode;

use anyhow::Result;

use semmap::mesh::UpAxis;

use super::super::*;

/// One heading hypothesis of one pair, as measured.
#[derive(serde::Serialize)]
struct Hypothesis {
    /// "pick", "half-turn" or "rival".
    kind: &'static str,
    degrees: f64,
    /// Error against the ground-truth heading (degrees).
    error: f64,
    /// The ring's best-buddy score at this heading (the nearest shift).
    ring_score: usize,
    matches: usize,
    /// Mean cosine similarity of the matched descriptors.
    similarity: f64,
    consistency: semmap::orient::Consistency,
    /// Rank agreement of the matches with each shape's heat / wave kernel signature
    /// ([`semmap::orient::signature_agreement`]).
    heat: f64,
    wave: f64,
    /// [`semmap::orient::lifted::heading_agreement`] of the surfaces' descriptor buddies.
    lifted: f64,
    /// Median and mean match error (×100/√area(B)).
    median: f64,
    mean: f64,
}

#[derive(serde::Serialize)]
struct Row {
    pair: String,
    gt_degrees: f64,
    margin: f64,
    scores: Vec<usize>,
    /// The heading the lifted descriptors' agreement is highest at (5° steps) and its error.
    lifted_degrees: f64,
    lifted_error: f64,
    lifted_buddies: usize,
    /// The agreement at every 5°.
    lifted_curve: Vec<f64>,
    hypotheses: Vec<Hypothesis>,
}

/// The lifted judge's settings (`semmap::orient::lifted`).
pub(crate) struct Lift {
    pub(crate) elevations: Vec<f32>,
    pub(crate) samples: usize,
    pub(crate) sigma: f64,
    pub(crate) purpose: semmap_onnx::Purpose,
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn bench_heading(
    dir: &Path,
    up: UpAxis,
    limit: Option<usize>,
    views: &str,
    sample: usize,
    out: Option<&Path>,
    pick_only: bool,
    lift: &Lift,
) -> Result<ExitCode> {
    let ds = semmap::bench::Dataset::open(dir)?;
    let grid = parse_grid(views)?;
    if let Some(o) = out {
        std::fs::create_dir_all(o)?;
    }
    let mut vit = default_vit()?;
    let align = semmap::matching::MatchSettings::default();
    let cheap = semmap::matching::MatchSettings {
        views: grid,
        ..Default::default()
    };
    println!(
        "{:<44} {:>5} {:>6} {:>9} | {:>54} {:>54} {:>54}",
        "pair",
        "GT°",
        "margin",
        "lift° err",
        "pick: err° local coh heat wave lift n sim med",
        "half-turn",
        "rival"
    );
    let mut rows = Vec::new();
    for (na, nb) in ds.first(limit) {
        let mut a = load_genus0(&ds.shape(&na), Some(up))?;
        let mut b = load_genus0(&ds.shape(&nb), Some(up))?;
        a.normalize_unit_box();
        b.normalize_unit_box();
        let ga = semmap::eval::load_vts(&ds.corres(&na), a.vertices.len())?;
        let gb = semmap::eval::load_vts(&ds.corres(&nb), b.vertices.len())?;
        let gt = semmap::bench::gt_heading(&a, &b, &ga, &gb);
        let signatures = |m: &semmap::Mesh| -> Result<[faer::Mat<f64>; 2]> {
            let basis = semmap::mesh::spectral::laplace_basis(m, 100)?;
            Ok([
                semmap::mesh::spectral::signature(
                    &basis,
                    semmap::mesh::spectral::Signature::Heat,
                    16,
                ),
                semmap::mesh::spectral::signature(
                    &basis,
                    semmap::mesh::spectral::Signature::Wave,
                    16,
                ),
            ])
        };
        let (sig_a, sig_b) = (signatures(&a)?, signatures(&b)?);
        let al = semmap::orient::align(&mut vit, &a, &b, &align)?;
        let (sa, sb) = {
            let rs = semmap::orient::align_settings(&a, &b, &align)?;
            let views = semmap::orient::ring_views(align.align_views, &lift.elevations);
            let mut describe = |m: &semmap::Mesh| {
                semmap::orient::lifted::surface_descriptors(
                    &mut vit,
                    m,
                    &semmap_render::IDENTITY,
                    rs,
                    &views,
                    lift.purpose,
                    align.batch,
                    lift.samples,
                )
            };
            (describe(&a)?, describe(&b)?)
        };
        let buddies = semmap::orient::lifted::surface_buddies(&sa, &sb);
        let lifted_at = |deg: f64| {
            semmap::orient::lifted::heading_agreement(&sa, &sb, &buddies, deg, lift.sigma)
        };
        // The agreement every 5°, and the heading it is highest at.
        let lifted_curve: Vec<f64> = (0..72).map(|k| lifted_at(k as f64 * 5.0)).collect();
        let lifted_degrees = (0..lifted_curve.len())
            .max_by(|&x, &y| lifted_curve[x].total_cmp(&lifted_curve[y]))
            .map_or(0.0, |k| k as f64 * 5.0);
        let n = al.scores.len();
        let step = 360.0 / n as f64;
        let shift_of = |deg: f64| ((deg / step).round() as usize) % n;
        // The best heading at least 60° from the pick and from its half-turn.
        let far = |k: usize, from: usize| {
            let d = (k as i64 - from as i64).rem_euclid(n as i64) as usize;
            d.min(n - d) as f64 * step >= 60.0
        };
        let half = (al.shift + n / 2) % n;
        let rival = (0..n)
            .filter(|&k| far(k, al.shift) && far(k, half))
            .max_by(|&x, &y| al.scores[x].cmp(&al.scores[y]).then(y.cmp(&x)));
        let mut kinds = vec![
            ("pick", al.degrees as f64),
            ("half-turn", (al.degrees as f64 + 180.0).rem_euclid(360.0)),
        ];
        if let Some(k) = rival {
            kinds.push(("rival", k as f64 * step));
        }
        if pick_only {
            kinds.truncate(1);
        }
        let mut hyps = Vec::new();
        for (kind, degrees) in kinds {
            let rot_b = semmap_render::rot_y(degrees as f32);
            // The match sets are kept under OUT (and reused by a later run with the same OUT).
            let saved = out.map(|o| o.join(format!("{}_{kind}.bin", rows.len())));
            let m = match saved.as_deref().filter(|p| p.exists()) {
                Some(p) => semmap::mesh::correspondence::load(p)?,
                None => {
                    let (m, _) = semmap::matching::matches_oriented(
                        &mut vit,
                        &a,
                        &b,
                        &cheap,
                        &semmap_render::IDENTITY,
                        &rot_b,
                        None,
                        |_, _, _| {},
                    )?;
                    if let Some(p) = &saved {
                        semmap::mesh::correspondence::save(p, &m)?;
                    }
                    m
                }
            };
            let hand = semmap::orient::consistency(&a, &b, &m);
            let st =
                semmap::eval::stats(semmap::eval::match_errors(&m, &a, &b, &ga, &gb, sample, 0)?);
            hyps.push(Hypothesis {
                kind,
                degrees,
                error: semmap::bench::angle_diff(degrees, gt),
                ring_score: al.scores[shift_of(degrees)],
                matches: m.len(),
                similarity: m.iter().map(|c| c.similarity as f64).sum::<f64>()
                    / m.len().max(1) as f64,
                consistency: hand,
                heat: semmap::orient::signature_agreement(&a, &sig_a[0], &b, &sig_b[0], &m),
                wave: semmap::orient::signature_agreement(&a, &sig_a[1], &b, &sig_b[1], &m),
                lifted: lifted_at(degrees),
                median: st.median,
                mean: st.mean,
            });
        }
        let cell = |h: &Hypothesis| {
            format!(
                "{:>4.0} {:>+6.3} {:>5.3} {:>+5.2} {:>+5.2} {:>5.3} {:>5} {:>5.3} {:>5.1}",
                h.error,
                h.consistency.handedness,
                h.consistency.coherence,
                h.heat,
                h.wave,
                h.lifted,
                h.matches,
                h.similarity,
                h.median
            )
        };
        println!(
            "{:<44} {:>5.0} {:>6.3} {:>4.0} {:>4.0} | {:>54} {:>54} {:>54}",
            format!("{na} → {nb}"),
            gt,
            al.margin,
            lifted_degrees,
            semmap::bench::angle_diff(lifted_degrees, gt),
            cell(&hyps[0]),
            hyps.get(1).map_or(String::new(), cell),
            hyps.get(2).map_or(String::new(), cell)
        );
        rows.push(Row {
            pair: format!("{na} → {nb}"),
            gt_degrees: gt,
            margin: al.margin,
            scores: al.scores.clone(),
            lifted_degrees,
            lifted_error: semmap::bench::angle_diff(lifted_degrees, gt),
            lifted_buddies: buddies.len(),
            lifted_curve,
            hypotheses: hyps,
        });
    }
    if let Some(out) = out {
        std::fs::create_dir_all(out)?;
        std::fs::write(
            out.join("heading.json"),
            serde_json::to_string_pretty(&rows)?,
        )?;
    }
    if pick_only {
        return Ok(ExitCode::SUCCESS);
    }
    // How often the coherence ranks the hypotheses as their match errors do.
    let better = |r: &Row, x: usize, y: usize| r.hypotheses[x].median < r.hypotheses[y].median;
    let most = |f: fn(&Hypothesis) -> f64| {
        move |r: &Row| {
            (0..r.hypotheses.len())
                .max_by(|&x, &y| f(&r.hypotheses[x]).total_cmp(&f(&r.hypotheses[y])))
                .unwrap_or(0)
        }
    };
    let total = rows.len();
    let pick_best = rows.iter().filter(|r| !better(r, 1, 0)).count();
    let hand_pick_flip = rows
        .iter()
        .filter(|r| {
            (r.hypotheses[1].consistency.coherence > r.hypotheses[0].consistency.coherence)
                == better(r, 1, 0)
        })
        .count();
    let within = |pick: &dyn Fn(&Row) -> usize| {
        rows.iter()
            .filter(|r| r.hypotheses[pick(r)].error <= 30.0)
            .count()
    };
    println!(
        "pick within 30°: {}/{total}; most coherent hypothesis within 30°: {}/{total}; \
         highest heat agreement: {}/{total}; highest wave agreement: {}/{total}; \
         highest lifted agreement: {}/{total}; the lifted judge's own heading: {}/{total}; \
         pick's matches better than the half-turn's: {pick_best}/{total}; coherence orders pick and half-turn as their errors do: {hand_pick_flip}/{total}",
        within(&|_| 0),
        within(&most(|h| h.consistency.coherence)),
        within(&most(|h| h.heat)),
        within(&most(|h| h.wave)),
        within(&most(|h| h.lifted)),
        rows.iter().filter(|r| r.lifted_error <= 30.0).count(),
    );
    Ok(ExitCode::SUCCESS)
}
