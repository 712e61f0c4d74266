//! The typed report of one pair (written as DIR/report.json), and the orientation messages the
//! pipeline gives its caller.

use std::collections::BTreeMap;
use std::time::Instant;

use semmap_models::distil::DistilSettings;
use semmap_models::neural::{FitReport, NeuralSettings};

use super::{Level, MapStage, PairInputs, PairSettings};
use crate::cache::Outcome;
use crate::eval::ErrorStats;
use crate::matching::MatchSet;
use crate::mesh::{RepairAction, Repaired, UpAxis};
use crate::orient::estimate::Decided;
use crate::orient::{Alignment, Consistency, Orientation, UpChoice};
use crate::param::{ConeSettings, Cones, LayoutSettings};

/// Seconds per stage, by name (sorted, as report.json lists them).
pub type Seconds = BTreeMap<String, f64>;

/// Record the seconds since `t` under `name`, and restart `t`.
pub(crate) fn lap(times: &mut Seconds, name: &str, t: &mut Instant) {
    times.insert(name.to_string(), t.elapsed().as_secs_f64());
    *t = Instant::now();
}

/// report.json's `seconds` keys in the order the pipeline runs them (a run has those of the
/// stages it ran).
pub const STAGE_SECONDS: [&str; 11] = [
    "load",
    "decimate",
    "matches",
    "cones",
    "cut_and_layout",
    "surface",
    "map",
    "refine",
    "full_resolution_tables",
    "evaluate",
    "write",
];

/// report.json (FORMATS.md): inputs, settings, times, cache use, orientation, cones, metrics, and
/// the notes and warnings the run printed.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PairReport {
    /// How likely the map is right, in [0, 1] ([`confidence`]); under [`LOW_CONFIDENCE`] the run
    /// warns that the map is likely wrong and says what to try.
    pub confidence: f64,
    /// What the confidence is computed from: how consistent the fuzzy matches are with one smooth,
    /// orientation-preserving map.
    pub match_consistency: Consistency,
    pub inputs: InputsReport,
    pub settings: SettingsReport,
    /// B's neural surface fit, when one was used.
    pub surface_b: Option<SurfaceFit>,
    pub seconds: Seconds,
    /// Wall time from the start to the end of writing the outputs.
    pub seconds_total: f64,
    /// The process's peak resident memory (MiB) when report.json was written (Linux's VmHWM;
    /// `None` elsewhere). A library caller's own allocations count too.
    pub peak_rss_mib: Option<f64>,
    pub cache: CacheReport,
    pub fuzzy_matches: usize,
    pub kept_matches: usize,
    /// The semantic map's mean L1 distance (3D, B in its unit box) from h's image of each kept
    /// fuzzy match's A end to its B end, at the end of its training (before any refinement).
    pub kept_match_error: f64,
    pub alignment: Option<Alignment>,
    pub orientation: Option<Orientation>,
    pub cones: ConesReport,
    pub metrics: MetricsReport,
    /// The geometric refinement, when it ran: what it did and the semantic map's metrics before it.
    pub refine: Option<RefineReport>,
    /// The user's landmarks (`--landmarks`), when given.
    pub landmarks: Option<LandmarksReport>,
    pub notes: Vec<String>,
    pub warnings: Vec<String>,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct InputsReport {
    pub a: InputReport,
    pub b: InputReport,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct InputReport {
    pub path: String,
    /// The file's counts (what the tables index).
    pub vertices: usize,
    pub faces: usize,
    pub genus: Option<i64>,
    /// Every repair done on load, in order (empty for a clean file).
    pub repairs: Vec<RepairAction>,
    /// The repaired surface, when repairs changed it.
    pub repaired: Option<RepairedReport>,
    /// The decimated surface the stages ran on, when the shape had more faces than
    /// `PairSettings::max_faces`.
    pub decimated: Option<DecimationReport>,
}

/// A shape decimated for the stages: its size before and after, and how far its file's vertices
/// are from the decimated surface their table lines were evaluated from (shares of the file's
/// bounding-box diagonal).
#[derive(Clone, Debug, serde::Serialize)]
pub struct DecimationReport {
    /// Faces of the surface as loaded (and repaired), and of the decimated one.
    pub from_faces: usize,
    pub faces: usize,
    pub vertex_distance_mean: f64,
    pub vertex_distance_max: f64,
}

/// What repair made of a file.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RepairedReport {
    pub vertices: usize,
    pub faces: usize,
    /// Faces and vertices added to close holes.
    pub fill_faces: usize,
    pub fill_vertices: usize,
    /// File vertices repair dropped (unreferenced, on floaters or fins): each takes the map of its
    /// nearest kept vertex in the tables.
    pub dropped_vertices: Vec<u32>,
    /// Vertices of the other shape whose image fell into a hole of this one closed by repair: their
    /// table line gives the nearest point of this shape's real surface.
    pub images_in_holes: Vec<u32>,
}

fn repaired_report(r: &Repaired, images_in_holes: &[bool]) -> Option<RepairedReport> {
    r.changed().then(|| RepairedReport {
        vertices: r.mesh.vertices.len(),
        faces: r.mesh.faces.len(),
        fill_faces: r.fill_faces(),
        fill_vertices: r
            .vertex_origin
            .iter()
            .filter(|&&o| o == crate::mesh::repair::FILL)
            .count(),
        dropped_vertices: (0..r.kept.len() as u32)
            .filter(|&v| !r.kept[v as usize])
            .collect(),
        images_in_holes: (0..images_in_holes.len() as u32)
            .filter(|&v| images_in_holes[v as usize])
            .collect(),
    })
}

/// Cone vertices in the file's indices (`None` for a cone on a vertex added to close a hole).
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct FileCones {
    pub root: Option<u32>,
    pub a: Option<u32>,
    pub c: Option<u32>,
}

impl FileCones {
    pub fn new(c: &Cones, r: &Repaired) -> Self {
        let f = |v: u32| {
            let o = r.vertex_origin[v as usize];
            (o != crate::mesh::repair::FILL).then_some(o)
        };
        FileCones {
            root: f(c.root),
            a: f(c.a),
            c: f(c.c),
        }
    }
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct SettingsReport {
    pub model: String,
    /// The matching views' model where it is not `model` (by default the int8 copy of the default
    /// model; `--match-model`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub match_model: Option<String>,
    /// Matching views, headings x tilts.
    pub views: String,
    pub size: u32,
    pub align_size: u32,
    /// Whether B's heading was decided on mirror-averaged descriptors (`--align-mirror`).
    pub align_mirror: bool,
    /// Degrees B was turned beyond the heading the alignment found (`--turn-b`).
    pub turn_b: f32,
    pub up: UpChoice,
    pub cones: ConeSettings,
    pub layout: LayoutSettings,
    pub map: DistilSettings,
    pub seed: u64,
    pub surface_b: SurfaceChoice,
}

/// B's surface in the match term: "pl", or {"neural": settings}.
#[derive(Clone, Debug, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SurfaceChoice {
    Pl,
    Neural(NeuralSettings),
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct SurfaceFit {
    pub fit: FitReport,
    pub cached: bool,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct CacheReport {
    pub matches: Outcome,
    pub cones: Outcome,
    /// A's matching-view records (renders through the ViT) in the shared per-shape cache, when
    /// the matching stage ran with the cache on.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shared_views: Option<SharedViewsReport>,
    /// The matching stage's key (its cache entries are named by it).
    pub key: String,
}

/// How much of A's matching-view work came from the per-shape cache.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct SharedViewsReport {
    /// ONNX runs of A's views read back instead of computed.
    pub reused: usize,
    /// A's ONNX runs in all.
    pub runs: usize,
    /// Whether A's records were kept for later pairs (A shared by the batch).
    pub stored: bool,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct ConesReport {
    /// The cones in the files' vertex indices.
    pub a: FileCones,
    pub b: FileCones,
    pub match_counts: [u32; 3],
    pub distances: [f64; 3],
    pub tau: f64,
    /// The cones are three of the user's landmarks (spread at least τ apart, or the landmark map).
    pub from_landmarks: bool,
}

/// The metrics of FORMATS.md that need no ground truth, computed on the tables written
/// ([`crate::metrics`], as `semmap eval` computes them), and Acc with ground truth.
#[derive(Clone, Debug, serde::Serialize)]
pub struct MetricsReport {
    pub inv_percent: f64,
    pub collapsed_percent: f64,
    /// Percent of A's triangles where the continuous map reverses orientation (det J_h ≤ 0).
    pub inv_jacobian_percent: f64,
    pub bij: f64,
    /// Local area distortion of the table A → B ([`crate::metrics::area_distortion`]).
    pub area_distortion: crate::metrics::AreaDistortion,
    pub inverse_failures: usize,
    pub layout_sd_mean: [f64; 2],
    pub acc_x100: Option<ErrorStats>,
    /// What untangling the tables did, A → B then B → A ([`crate::untangle`]); absent with
    /// `--no-untangle`. The metrics above are those of the tables written.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub untangled: Option<[crate::untangle::Untangled; 2]>,
}

/// The geometric refinement ([`crate::refine`]) in the report.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RefineReport {
    pub settings: crate::refine::RefineSettings,
    /// Matches the second distillation was given (ZoomOut's vertex pairs, both ways) and kept.
    pub matches: usize,
    pub kept_matches: usize,
    /// Share of A's (B's) vertices whose image vertex ZoomOut moved.
    pub moved: [f64; 2],
    /// Seconds for the two Laplace bases, the two ZoomOuts, the second distillation.
    pub seconds_basis: f64,
    pub seconds_zoomout: f64,
    pub seconds_distil: f64,
    /// The semantic map's metrics before the refinement (Acc with ground truth).
    pub before: BeforeReport,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct BeforeReport {
    pub inv_percent: f64,
    pub bij: f64,
    pub kept_matches: usize,
    pub acc_x100: Option<ErrorStats>,
}

/// The landmarks in the report: how many, whether they turned B, and how closely the map holds them.
#[derive(Clone, Debug, serde::Serialize)]
pub struct LandmarksReport {
    pub path: String,
    pub count: usize,
    /// B was turned against A by the landmarks (Kabsch) instead of the orientation search.
    pub oriented: bool,
    /// RMS distance of A's landmarks to B's after the best rotation and scale, ÷ √area(A) ×100
    /// (how far the pair is from one rigid pose; large for different poses).
    pub rigid_rms_x100: Option<f64>,
    /// Distance on B (3D) from h's image of each A landmark to its B landmark, ÷ √area(B) ×100.
    pub error_x100_mean: f64,
    pub error_x100_max: f64,
    /// Share of landmarks held within [`LANDMARK_HELD`] (the landmark map's confidence).
    pub held_share: f64,
}

/// A landmark is held when h's image lies within this distance (×100/√area(B)) of its partner.
pub const LANDMARK_HELD: f64 = 5.0;

impl LandmarksReport {
    pub(crate) fn new(
        l: &crate::landmarks::Landmarks,
        turn: Option<&([[f64; 3]; 3], f64)>,
        stage: &MapStage,
        b: &crate::mesh::Mesh,
    ) -> Result<Self, super::PairError> {
        let pts: Vec<_> = l.pairs.iter().map(|c| c.a).collect();
        let img = crate::map::apply(&stage.h, &stage.pa, &stage.pb, &pts)?;
        let area: f64 = b.face_areas().iter().sum();
        let err: Vec<f64> = img
            .iter()
            .zip(&l.pairs)
            .map(|(p, c)| {
                100.0 * crate::mesh::dist(p.position(b), c.b.position(b)) / area.sqrt().max(1e-300)
            })
            .collect();
        Ok(LandmarksReport {
            path: l.path.display().to_string(),
            count: l.pairs.len(),
            oriented: turn.is_some(),
            rigid_rms_x100: turn.map(|t| 100.0 * t.1),
            error_x100_mean: err.iter().sum::<f64>() / err.len().max(1) as f64,
            error_x100_max: err.iter().copied().fold(0.0, f64::max),
            held_share: err.iter().filter(|&&e| e <= LANDMARK_HELD).count() as f64
                / err.len().max(1) as f64,
        })
    }
}

/// What [`PairReport::new`] is built from.
pub(crate) struct Parts<'a> {
    pub inputs: &'a PairInputs,
    pub repaired: [&'a Repaired; 2],
    pub tables: &'a super::FileTables,
    pub s: &'a PairSettings,
    pub set: &'a MatchSet,
    pub stage: &'a MapStage,
    pub consistency: Consistency,
    pub times: Seconds,
    pub cache: CacheReport,
    pub acc: Option<ErrorStats>,
    pub acc_before: Option<ErrorStats>,
    pub landmarks: Option<LandmarksReport>,
    pub messages: Vec<(Level, String)>,
}

impl PairReport {
    pub(crate) fn new(p: Parts) -> Self {
        let input = |path: &std::path::Path, r: &Repaired, in_holes: &[bool]| InputReport {
            path: path.display().to_string(),
            vertices: r.file.vertices.len(),
            faces: r.file.faces.len(),
            // Both surfaces are closed and of genus 0 on load (validated, or repaired and validated).
            genus: Some(0),
            repairs: r.log.clone(),
            repaired: repaired_report(r, in_holes),
            decimated: None,
        };
        let [ra, rb] = p.repaired;
        let (s, r, pick) = (p.s, &p.stage.map, &p.stage.pick);
        // The semantic map's training (before any refinement).
        let semantic = p
            .stage
            .refined
            .as_ref()
            .map_or(&r.training, |x| &x.before.training);
        let said = |level: Level| {
            p.messages
                .iter()
                .filter(|(l, _)| *l == level)
                .map(|(_, t)| t.clone())
                .collect()
        };
        PairReport {
            confidence: confidence(&p.consistency),
            match_consistency: p.consistency,
            inputs: InputsReport {
                a: input(&p.inputs.a, ra, &p.tables.b_to_a_in_hole),
                b: input(&p.inputs.b, rb, &p.tables.a_to_b_in_hole),
            },
            settings: SettingsReport {
                model: s
                    .model
                    .as_ref()
                    .map_or("default (DinoV2 ViT-S/14)".to_string(), |m| {
                        m.display().to_string()
                    }),
                match_model: s
                    .matching_model_path()
                    .ok()
                    .flatten()
                    .map(|m| m.display().to_string()),
                views: format!("{}x{}", s.matching.views.0, s.matching.views.1),
                size: s.matching.render.size,
                align_size: s.matching.align_size,
                align_mirror: s.matching.align_mirror,
                turn_b: s.matching.turn_b,
                up: s.up.clone(),
                cones: s.cones.clone(),
                layout: s.layout.clone(),
                map: s.distil.clone(),
                seed: s.distil.seed,
                surface_b: s
                    .neural_b
                    .clone()
                    .map_or(SurfaceChoice::Pl, SurfaceChoice::Neural),
            },
            surface_b: p
                .stage
                .surface
                .clone()
                .map(|(fit, cached)| SurfaceFit { fit, cached }),
            seconds: p.times,
            seconds_total: 0.0,
            peak_rss_mib: None,
            cache: p.cache,
            fuzzy_matches: p.set.matches.len(),
            // The fuzzy matches the semantic map kept (before any refinement).
            kept_matches: semantic.matches_kept,
            kept_match_error: semantic.final_match_error,
            alignment: p.set.alignment.clone(),
            orientation: p.set.orientation.clone(),
            cones: ConesReport {
                a: FileCones::new(&pick.a, ra),
                b: FileCones::new(&pick.b, rb),
                match_counts: pick.counts,
                distances: pick.distances,
                tau: pick.tau,
                from_landmarks: pick.landmarks,
            },
            metrics: MetricsReport {
                inv_percent: r.inv_percent,
                collapsed_percent: r.collapsed_percent,
                inv_jacobian_percent: r.inv_jacobian_percent,
                bij: r.bij,
                area_distortion: r.area_distortion,
                inverse_failures: r.inverse_failures,
                layout_sd_mean: [p.stage.pa.report.sd_mean, p.stage.pb.report.sd_mean],
                acc_x100: p.acc,
                untangled: r.untangled.clone(),
            },
            refine: p.stage.refined.as_ref().map(|x| RefineReport {
                settings: p.s.refine.clone().unwrap_or_default(),
                matches: x.refinement.matches.len(),
                kept_matches: r.training.matches_kept,
                moved: x.refinement.moved,
                seconds_basis: x.refinement.seconds[0],
                seconds_zoomout: x.refinement.seconds[1],
                seconds_distil: r.training.seconds,
                before: BeforeReport {
                    inv_percent: x.before.inv_percent,
                    bij: x.before.bij,
                    kept_matches: x.before.training.matches_kept,
                    acc_x100: p.acc_before,
                },
            }),
            landmarks: p.landmarks,
            notes: said(Level::Note),
            warnings: said(Level::Warning),
        }
    }

    /// A stage's seconds (0 when it did not run).
    pub fn secs(&self, stage: &str) -> f64 {
        self.seconds.get(stage).copied().unwrap_or(0.0)
    }
}

/// What the user should read about the orientation found: by default, when each shape kept its
/// own estimate (files of different formats), when A was turned by the pooled up estimate, or when
/// it was taken as given (+y) while its own ground supports clearly point elsewhere; and a near tie
/// between up axes, whatever the choice (report.json has the numbers).
pub fn orientation_messages(set: &MatchSet, up: &UpChoice) -> Vec<(Level, String)> {
    let mut out = Vec::new();
    let Some(or) = &set.orientation else {
        return out;
    };
    if *up == UpChoice::default_separate() {
        out.push((Level::Note, format!(
            "A and B are files of different formats, so each shape's up axis comes from its own ground supports where they decide (A {}, B {}); give --up AXIS if both share one",
            or.up_a, or.up_b
        )));
    } else if let (true, Some(own), Some(pooled)) = (
        *up == UpChoice::default_pair(),
        or.estimates.first(),
        or.estimates.get(2),
    ) {
        if or.up_a != UpAxis::PosY {
            out.push((Level::Note, format!(
                "A's up axis taken as {} from both shapes' ground supports (decided by {}); --up-a +y keeps A as given",
                or.up_a,
                pooled.decided_by.as_str()
            )));
        } else if pooled.is_weak()
            && own.decided_by == Decided::Supports
            && own.axis != UpAxis::PosY
        {
            out.push((Level::Note, format!(
                "A is taken as given (+y up): the two shapes' ground supports do not decide, but A's alone say it stands on {}: if the map looks wrong, try --up-a auto",
                own.axis
            )));
        }
    }
    tracing::info!(up_a = %or.up_a, up_b = %or.up_b, margin = ?or.margin, relative_margin = or.relative_margin, "orientation");
    let low = Orientation::LOW_MARGIN;
    if let Some(m) = or.margin.filter(|&m| m < low) {
        let est = |k: usize| or.estimates.get(k).map_or("?", |e| e.axis.name());
        out.push((Level::Warning, format!(
            "near tie between up axes (A {}, B {}; score margin {m:.3} < {low}): if the map looks wrong, give --up-a/--up-b (the ground-support estimate says A {}, B {})",
            or.up_a, or.up_b, est(0), est(1)
        )));
    }
    out
}

/// Under this confidence the map is reported as likely wrong.
pub const LOW_CONFIDENCE: f64 = 0.5;

/// The confidence of a pair from its fuzzy matches' consistency: a logistic function of their
/// coherence (the share of a match's neighbours on A whose partners stay neighbours on B), 0.5 at
/// [`COHERENCE_AT_HALF`]. Of the single measures tried it separates the pairs mapped at chance
/// best (AUROC 0.93 over the 54 benchmark pairs; docs/BENCHMARKS.md, "Confidence").
pub fn confidence(c: &Consistency) -> f64 {
    1.0 / (1.0 + (-(c.coherence - COHERENCE_AT_HALF) / COHERENCE_SCALE).exp())
}

/// The coherence at which [`confidence`] is 0.5: the threshold chosen with SMAL_r held out and with
/// FAUST_5k held out (on the other two datasets each time; with TOSCA held out it is 0.215).
pub const COHERENCE_AT_HALF: f64 = 0.16;
/// How fast [`confidence`] rises with the coherence.
pub const COHERENCE_SCALE: f64 = 0.02;

/// The warning for a likely wrong map, with what to try.
pub fn low_confidence_message(
    confidence: f64,
    set: &MatchSet,
    landmarks_given: bool,
) -> Option<String> {
    (confidence < LOW_CONFIDENCE).then(|| {
        let turned = set.orientation.as_ref().map_or(String::new(), |o| {
            format!(
                " (B was turned {:.0}° about its up axis {}, A's up {})",
                o.alignment.degrees, o.up_b, o.up_a
            )
        });
        if landmarks_given {
            return format!(
                "the map may be wrong (confidence {confidence:.2} < {LOW_CONFIDENCE}): the fuzzy matches do not agree on one map{turned}; report.json's landmarks say how closely the map holds yours: where it does not, more landmarks (or --no-vit, the landmark map alone) may help"
            );
        }
        format!(
            "the map is likely wrong (confidence {confidence:.2} < {LOW_CONFIDENCE}): the fuzzy matches do not agree on one map{turned}; try --landmarks with four or five corresponding points (they fix the orientation and hold in the map), or the up axes (--up-a, --up-b); where summary.png shows B facing the other way, --turn-b 180 (B half a turn from the heading found)"
        )
    })
}

/// This process's peak resident memory in MiB (VmHWM of /proc/self/status), where the system says.
pub fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}
