//! The orientation search (thesis §4.3.2, extended to up axes): each shape's alignment ring for
//! every candidate up axis, best-buddy counts over cyclic heading shifts for every pairing, the
//! shared-up preference, refinement and optional verification; the heading alignment alone with
//! both up axes fixed ([`align`]).

use faer::Mat;
use semmap_onnx::Vit;
use semmap_render::{rot_y, Mat3, RenderSettings, View};

use super::estimate::UpEstimate;
use super::policy::{Up, UpChoice};
use crate::features::{
    average_with_mirrors, best_buddies, describe, nearest_both_ways, normalized, pair_settings,
    Described, MatchError, MatchSettings, OrientScore, ORIENT_SCORES,
};
use crate::mesh::UpAxis;
use crate::renders::renderer_rotated;
use crate::Mesh;

/// The result of the alignment about the up axis.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Alignment {
    /// Best cyclic shift of B's views against A's.
    pub shift: usize,
    /// B is rotated by `degrees = shift · 360° / views + offset` (+ [`MatchSettings::turn_b`])
    /// about y before matching.
    pub degrees: f32,
    /// Refinement finer than the view step (one of `MatchSettings::refine_degrees`, or 0).
    pub offset: f32,
    /// Best-buddy count of every cyclic shift.
    pub scores: Vec<usize>,
    /// Best score over the second best (≥ 1; near 1 means an uncertain alignment).
    pub margin: f64,
}

/// The alignment renders' settings with one field of view for both shapes (and any rotation of B).
pub fn align_settings(a: &Mesh, b: &Mesh, s: &MatchSettings) -> Result<RenderSettings, MatchError> {
    Ok(pair_settings(
        a,
        b,
        RenderSettings {
            size: s.align_size,
            ..s.render
        },
        false,
    )?)
}

/// Pick the best shift of `scores`, refine it with B turned by the offsets in `s`, return the alignment.
#[allow(clippy::too_many_arguments)]
fn finish_alignment(
    vit: &mut Vit,
    da: &Described,
    scores: Vec<usize>,
    b: &Mesh,
    rot_b: &Mat3,
    rs: RenderSettings,
    views: &[View],
    s: &MatchSettings,
) -> Result<Alignment, MatchError> {
    let n = s.align_views;
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&x, &y| scores[y].cmp(&scores[x]).then(x.cmp(&y)));
    let shift = order[0];
    let margin =
        scores[order[0]] as f64 / (scores[order.get(1).copied().unwrap_or(shift)] as f64).max(1.0);
    // Refine: B turned by a few degrees more, scored at the winning shift.
    let (mut best, mut offset) = (scores[shift], 0.0f32);
    for &delta in &s.refine_degrees {
        let rb = renderer_rotated(b, &semmap_render::matmul(&rot_y(delta), rot_b), rs)?;
        let d2 = describe(vit, &rb, views, s)?;
        let sc: usize = (0..views.len())
            .map(|i| best_buddies(&da[i], &d2[ring_partner(i, shift, n)]))
            .sum();
        if sc > best {
            best = sc;
            offset = delta;
        }
    }
    let degrees = (360.0 * shift as f32 / n as f32 + offset).rem_euclid(360.0);
    Ok(Alignment {
        shift,
        degrees,
        offset,
        scores,
        margin,
    })
}

/// Count best buddies for every cyclic shift of B's alignment views against A's (both as given,
/// +y up): [`orient`] with both up axes fixed.
pub fn align(
    vit: &mut Vit,
    a: &Mesh,
    b: &Mesh,
    s: &MatchSettings,
) -> Result<Alignment, MatchError> {
    let up = UpChoice {
        a: Some(Up::Axis(UpAxis::PosY)),
        b: Some(Up::Axis(UpAxis::PosY)),
        ..Default::default()
    };
    Ok(orient(vit, a, b, s, &up)?.alignment)
}

/// The orientation of both shapes found by [`orient`]: each shape's up axis and B's heading about it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Orientation {
    /// A's axis taken as up.
    pub up_a: UpAxis,
    /// B's axis taken as up.
    pub up_b: UpAxis,
    /// Whether each up axis was searched (false: given by the user).
    pub searched: [bool; 2],
    /// The alignment about the up axis for that choice.
    pub alignment: Alignment,
    /// The rotation applied to A before rendering (its up axis to +y), row-major.
    pub rotation_a: Mat3,
    /// The rotation applied to B (its up axis to +y, then the heading), row-major.
    pub rotation_b: Mat3,
    /// Candidate up axes of A and B (rows and columns of `scores`).
    pub candidates: [Vec<UpAxis>; 2],
    /// Best alignment score (best-buddy count, or fraction sum, over the heading shifts) per
    /// (A up, B up) candidate.
    pub scores: Vec<Vec<f64>>,
    /// What each scoring rule alone picks (A up, B up, rotations with the coarse heading).
    pub alternatives: Vec<Alternative>,
    /// The shortlisted candidates (A up, B up) and their verification scores (best buddies over
    /// views from all around), when more than one was verified.
    pub verify: Vec<(UpAxis, UpAxis, usize)>,
    /// The chosen up pair's score over the best score of any other up pair (near 1 is uncertain;
    /// under 1 where the shared-up preference of [`UpChoice::pooled`] kept a lower score); `None`
    /// when both up axes were given.
    pub margin: Option<f64>,
    /// How sure the relative rotation of B against A is: the best verification score over the
    /// second (when candidates were verified), else the best ring score over the best with another
    /// B up for A's chosen up or another heading.
    pub relative_margin: f64,
    /// Seconds the search took.
    pub seconds: f64,
    /// The up estimates of A and B and third the pooled one (both shapes' evidence: what the
    /// default and `--up auto` use), whichever an "auto" up axis used.
    #[serde(default)]
    pub estimates: Vec<UpEstimate>,
}

impl Orientation {
    /// A margin under this is a near tie between up candidates, reported as a warning. Measured on
    /// SMAL_r with A as given (docs/BENCHMARKS.md): 2 of 15 pairs fall under it, one of them a
    /// wrong pick; the other wrong pick had 1.16 — a hint, not a test.
    pub const LOW_MARGIN: f64 = 1.05;
}

/// One scoring rule's pick (see [`Orientation::alternatives`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Alternative {
    pub score: OrientScore,
    pub up_a: UpAxis,
    pub up_b: UpAxis,
    pub rotation_a: Mat3,
    pub rotation_b: Mat3,
}

/// With [`UpChoice::pooled`], B's up axis equal to A's is kept unless another pairing's best-buddy
/// score is this much higher. Measured (docs/BENCHMARKS.md): where the search's own pick of B's up
/// matched worse than the equal pairing, that pairing scored 0.91–0.99 of the best (SMAL_r lion3 →
/// dog2, TOSCA gorilla_05 → woman_03); a B truly turned otherwise (the 24 rotations of spot and of a
/// FAUST human) leaves the equal pairing at most 0.69 of the true one.
pub const SAME_UP_MARGIN: f64 = 0.25;

/// A shape's alignment ring (views about the up axis) for one up candidate.
struct Ring {
    axis: UpAxis,
    rotation: Mat3,
    views: Described,
    /// L2-normalised foreground descriptors per view, computed once for all pairings.
    unit: Vec<Mat<f32>>,
}

/// The rotation of a fixed up axis (identity when none is given).
pub(crate) fn fixed_up(axis: &Option<Up>) -> Result<Mat3, MatchError> {
    match axis {
        None => Ok(semmap_render::IDENTITY),
        Some(Up::Axis(x)) => Ok(x.rotation()),
        Some(Up::Auto) => Err(MatchError::UnresolvedUp),
    }
}

fn ring(
    vit: &mut Vit,
    m: &Mesh,
    axis: UpAxis,
    rs: RenderSettings,
    views: &[View],
    s: &MatchSettings,
) -> Result<Ring, MatchError> {
    let rotation = axis.rotation();
    let d = describe(vit, &renderer_rotated(m, &rotation, rs)?, views, s)?;
    let unit = d.iter().map(|(f, mask)| normalized(f, mask).0).collect();
    Ok(Ring {
        axis,
        rotation,
        views: d,
        unit,
    })
}

/// `r` with mirror-averaged descriptors ([`crate::features::mirror_averaged`]): the views rendered
/// again, only their mirror images through the ViT.
fn mirrored_ring(
    vit: &mut Vit,
    m: &Mesh,
    r: &Ring,
    rs: RenderSettings,
    views: &[View],
    s: &MatchSettings,
) -> Result<Ring, MatchError> {
    let rendered = renderer_rotated(m, &r.rotation, rs)?.render_all(views, |_| {});
    let mut d = r.views.clone();
    average_with_mirrors(
        vit,
        &rendered.iter().collect::<Vec<_>>(),
        d.iter_mut().map(|(f, _)| f),
        semmap_onnx::Purpose::Alignment,
        s.batch,
    )?;
    let unit = d.iter().map(|(f, mask)| normalized(f, mask).0).collect();
    Ok(Ring {
        axis: r.axis,
        rotation: r.rotation,
        views: d,
        unit,
    })
}

/// Best-buddy count between two images' normalised foreground descriptors.
fn mutual_count(a: &Mat<f32>, b: &Mat<f32>) -> usize {
    if a.nrows() == 0 || b.nrows() == 0 {
        return 0;
    }
    let (best_row, best_col) = nearest_both_ways(&(a * b.transpose()));
    best_row
        .iter()
        .enumerate()
        .filter(|&(r, &c)| best_col[c] == r)
        .count()
}

/// Per heading shift k, the scores of pairing A_i with B_{i+k} (B turned by k·360°/n), in the order
/// of [`ORIENT_SCORES`].
fn ring_shift_scores(a: &Ring, b: &Ring, n: usize) -> [Vec<f64>; 2] {
    let total = a.unit.len();
    // cross[i][k]: view i of A against the view of B in the same ring, k headings on.
    let cross: Vec<Vec<usize>> = (0..total)
        .map(|i| {
            (0..n)
                .map(|k| mutual_count(&a.unit[i], &b.unit[ring_partner(i, k, n)]))
                .collect()
        })
        .collect();
    let frac = |i: usize, k: usize| {
        cross[i][k] as f64
            / (a.unit[i]
                .nrows()
                .min(b.unit[ring_partner(i, k, n)].nrows())
                .max(1)) as f64
    };
    [
        (0..n)
            .map(|k| (0..total).map(|i| cross[i][k] as f64).sum())
            .collect(),
        (0..n)
            .map(|k| (0..total).map(|i| frac(i, k)).sum())
            .collect(),
    ]
}

/// View `i` of a ring set (rings of `n` headings, one per elevation) turned on by `k` headings.
fn ring_partner(i: usize, k: usize, n: usize) -> usize {
    (i / n) * n + (i % n + k) % n
}

/// The alignment views: `n` headings about the up axis at each elevation (degrees; positive looks
/// from above).
pub fn ring_views(n: usize, elevations: &[f32]) -> Vec<View> {
    elevations
        .iter()
        .flat_map(|&e| {
            (0..n).map(move |i| {
                let phi = 360.0 * i as f32 / n as f32;
                View {
                    rotation: semmap_render::matmul(&semmap_render::rot_x(e), &rot_y(phi)),
                    phi,
                    theta: e,
                }
            })
        })
        .collect()
}

/// Orientation of both shapes: every candidate up axis of A (six, or the one given) against every
/// candidate of B, each pairing scored by the best heading of the 12-view best-buddy alignment; the
/// highest count wins, then the heading is refined. With both shapes' up axes searched this covers
/// the 24 axis-aligned rotations of each (with the headings between them) — ViT features agree best
/// between two renders when both shapes stand as in the images the model was trained on.
pub fn orient(
    vit: &mut Vit,
    a: &Mesh,
    b: &Mesh,
    s: &MatchSettings,
    up: &UpChoice,
) -> Result<Orientation, MatchError> {
    use rayon::prelude::*;
    let t0 = std::time::Instant::now();
    let (up, estimates) = up.resolve(a, b);
    let up = &up;
    let rs = align_settings(a, b, s)?;
    // The up search and its verification on the renders' own descriptors; the mirror-averaged
    // ones (`align_mirror`) decide the heading within the chosen up pair.
    let full = s;
    let plain = MatchSettings {
        align_mirror: false,
        ..s.clone()
    };
    let s = &plain;
    let views = ring_views(s.align_views, &s.align_elevations);
    let cands = |fixed: &Option<Up>| -> Result<Vec<UpAxis>, MatchError> {
        match fixed {
            Some(Up::Axis(x)) => Ok(vec![*x]),
            None => Ok(UpAxis::ALL.to_vec()),
            Some(Up::Auto) => Err(MatchError::UnresolvedUp),
        }
    };
    let (ca, cb) = (cands(&up.a)?, cands(&up.b)?);
    let mut rings_a = Vec::with_capacity(ca.len());
    for axis in &ca {
        rings_a.push(ring(vit, a, *axis, rs, &views, s)?);
    }
    let mut rings_b = Vec::with_capacity(cb.len());
    for axis in &cb {
        rings_b.push(ring(vit, b, *axis, rs, &views, s)?);
    }
    let pairs: Vec<(usize, usize)> = (0..ca.len())
        .flat_map(|i| (0..cb.len()).map(move |j| (i, j)))
        .collect();
    let all: Vec<[Vec<f64>; 2]> = pairs
        .par_iter()
        .map(|&(i, j)| ring_shift_scores(&rings_a[i], &rings_b[j], s.align_views))
        .collect();
    let rule = ORIENT_SCORES
        .iter()
        .position(|&r| r == s.orient_score)
        .unwrap_or(0);
    let n_views = s.align_views;
    // What each rule alone would pick (diagnostics in the report).
    let alternatives: Vec<Alternative> = ORIENT_SCORES
        .iter()
        .enumerate()
        .map(|(r, &score)| {
            let best = |x: usize| all[x][r].iter().copied().fold(f64::MIN, f64::max);
            let x = (0..pairs.len())
                .max_by(|&p, &q| best(p).total_cmp(&best(q)).then(q.cmp(&p)))
                .unwrap_or(0);
            let k = (0..n_views)
                .max_by(|&p, &q| all[x][r][p].total_cmp(&all[x][r][q]).then(q.cmp(&p)))
                .unwrap_or(0);
            let (i, j) = pairs[x];
            Alternative {
                score,
                up_a: ca[i],
                up_b: cb[j],
                rotation_a: rings_a[i].rotation,
                rotation_b: semmap_render::matmul(
                    &rot_y(360.0 * k as f32 / n_views as f32),
                    &rings_b[j].rotation,
                ),
            }
        })
        .collect();
    let shift: Vec<Vec<f64>> = all.iter().map(|x| x[rule].clone()).collect();
    let counts: Vec<Vec<usize>> = all
        .iter()
        .map(|x| x[0].iter().map(|&c| c as usize).collect())
        .collect();
    let best = |k: usize| shift[k].iter().copied().fold(0.0f64, f64::max);
    let argbest = |k: usize| {
        (0..shift[k].len())
            .max_by(|&x, &y| shift[k][x].total_cmp(&shift[k][y]).then(y.cmp(&x)))
            .unwrap_or(0)
    };
    let mut ranked: Vec<usize> = (0..pairs.len()).collect();
    ranked.sort_by(|&x, &y| best(y).total_cmp(&best(x)).then(x.cmp(&y)));
    // Shapes taken to share an up axis (`pooled`): the best pairing of equal axes wins unless
    // another scores SAME_UP_MARGIN more (the ViT hardly tells a B turned upside down from an
    // upright one: docs/BENCHMARKS.md).
    if up.pooled {
        if let Some(x) = ranked
            .iter()
            .position(|&x| ca[pairs[x].0] == cb[pairs[x].1])
        {
            if best(ranked[x]) * (1.0 + SAME_UP_MARGIN) >= best(ranked[0]) {
                let same = ranked.remove(x);
                ranked.insert(0, same);
            }
        }
    }
    // The rotation of B into A's frame that candidate x stands for (A's up, B's up and best heading).
    let relative = |x: usize| {
        let (i, j) = pairs[x];
        let heading = rot_y(360.0 * argbest(x) as f32 / n_views as f32);
        semmap_render::matmul(
            &semmap_render::transpose(&rings_a[i].rotation),
            &semmap_render::matmul(&heading, &rings_b[j].rotation),
        )
    };
    // Shortlist: the best candidates standing for different relative rotations (≥ 30° apart).
    let mut shortlist: Vec<usize> = Vec::new();
    for &x in &ranked {
        if shortlist.len() >= s.orient_verify.max(1) {
            break;
        }
        if shortlist
            .iter()
            .all(|&y| rotation_angle(&relative(x), &relative(y)) > 30.0)
        {
            shortlist.push(x);
        }
    }
    let mut verify_scores = Vec::new();
    let k = if shortlist.len() > 1 {
        // Verification over views from all around (the matching stage's kind of view set): the
        // relative rotation under which the two shapes' renders agree most.
        let vviews =
            semmap_render::matching_views(s.orient_verify_views.0, s.orient_verify_views.1);
        for &x in &shortlist {
            let (i, j) = pairs[x];
            let heading = rot_y(360.0 * argbest(x) as f32 / n_views as f32);
            let da = describe(
                vit,
                &renderer_rotated(a, &rings_a[i].rotation, rs)?,
                &vviews,
                s,
            )?;
            let db = describe(
                vit,
                &renderer_rotated(
                    b,
                    &semmap_render::matmul(&heading, &rings_b[j].rotation),
                    rs,
                )?,
                &vviews,
                s,
            )?;
            let sc: usize = da.iter().zip(&db).map(|(p, q)| best_buddies(p, q)).sum();
            verify_scores.push(sc);
        }
        let w = (0..shortlist.len())
            .max_by(|&x, &y| verify_scores[x].cmp(&verify_scores[y]).then(y.cmp(&x)))
            .unwrap_or(0);
        shortlist[w]
    } else {
        ranked[0]
    };
    let (ia, ib) = pairs[k];
    let top = best(k);
    let other_pair = (0..pairs.len())
        .filter(|&x| x != k)
        .map(best)
        .fold(0.0f64, f64::max);
    // Other relative rotations: the other B ups under A's chosen up, and the other headings.
    let other_heading = {
        let mut sc = shift[k].clone();
        sc.sort_unstable_by(|x, y| y.total_cmp(x));
        sc.get(1).copied().unwrap_or(0.0)
    };
    let other_b = (0..pairs.len())
        .filter(|&x| x != k && pairs[x].0 == ia)
        .map(best)
        .fold(0.0f64, f64::max);
    let mut scores = vec![vec![0.0f64; cb.len()]; ca.len()];
    for (x, &(i, j)) in pairs.iter().enumerate() {
        scores[i][j] = best(x);
    }
    let (ra, rb) = (&rings_a[ia], &rings_b[ib]);
    // The heading within the chosen up pair is decided (and refined) on best-buddy counts, of the
    // mirror-averaged descriptors where set.
    let (heading_views, heading_counts) = if full.align_mirror {
        let ma = mirrored_ring(vit, a, ra, rs, &views, full)?;
        let mb = mirrored_ring(vit, b, rb, rs, &views, full)?;
        let c = ring_shift_scores(&ma, &mb, n_views)[0]
            .iter()
            .map(|&c| c as usize)
            .collect();
        (ma.views, c)
    } else {
        (ra.views.clone(), counts[k].clone())
    };
    let mut alignment = finish_alignment(
        vit,
        &heading_views,
        heading_counts,
        b,
        &rb.rotation,
        rs,
        &views,
        full,
    )?;
    // The user's turn beyond the heading found (`MatchSettings::turn_b`) is part of the heading used.
    alignment.degrees = (alignment.degrees + full.turn_b).rem_euclid(360.0);
    let rotation_b = semmap_render::matmul(&rot_y(alignment.degrees), &rb.rotation);
    let verify = shortlist
        .iter()
        .zip(&verify_scores)
        .map(|(&x, &sc)| (ca[pairs[x].0], cb[pairs[x].1], sc))
        .collect();
    Ok(Orientation {
        alternatives,
        verify,
        up_a: ra.axis,
        up_b: rb.axis,
        searched: [up.a.is_none(), up.b.is_none()],
        rotation_a: ra.rotation,
        rotation_b,
        alignment,
        candidates: [ca, cb],
        scores,
        margin: (pairs.len() > 1).then(|| top / other_pair.max(1e-9)),
        relative_margin: if verify_scores.len() > 1 {
            let mut v = verify_scores.clone();
            v.sort_unstable_by(|x, y| y.cmp(x));
            v[0] as f64 / v[1].max(1) as f64
        } else {
            top / other_heading.max(other_b).max(1e-9)
        },
        seconds: t0.elapsed().as_secs_f64(),
        estimates,
    })
}

/// The angle (degrees) of the rotation taking `r` to `s` (both rotations, row-major).
pub fn rotation_angle(r: &semmap_render::Mat3, s: &semmap_render::Mat3) -> f64 {
    // trace(rᵀ s) = 1 + 2 cos θ.
    let tr: f64 = (0..3)
        .map(|i| (0..3).map(|k| r[k][i] as f64 * s[k][i] as f64).sum::<f64>())
        .sum();
    ((tr - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees()
}
