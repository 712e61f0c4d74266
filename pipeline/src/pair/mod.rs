//! The pair pipeline as a library: two mesh files in, the map both ways out, every stage run in
//! order with a stage cache and a progress callback. `semmap A B` is a thin shell over [`run`] and
//! [`PairMap::write`]; registration, NCS and the chapter-3 toolkit call the same functions.
//!
//! ```no_run
//! use semmap::pair::{self, PairInputs, PairSettings};
//! let inputs = PairInputs::new("a.obj", "b.obj");
//! let settings = PairSettings::for_files(&inputs.a, &inputs.b);
//! let cache = semmap::cache::StageCache::new("out".as_ref(), true);
//! let mut map = pair::run(&inputs, &settings, &cache, &mut |_| {})?;
//! map.write("out".as_ref())?;
//! # Ok::<(), semmap::pair::PairError>(())
//! ```

mod outputs;
mod page;
pub mod report;
mod saved;

use std::path::{Path, PathBuf};
use std::time::Instant;

use semmap_models::distil::{DistilSettings, MapH};
use semmap_models::neural::{FitReport, NeuralSettings, NeuralSurface};

use crate::cache::{Key, Outcome, StageCache};
use crate::matching::{Correspondence, MatchError, MatchSet, MatchSettings};
use crate::mesh::{self, FacePoint, Mesh, MeshError, RepairSettings, Repaired, Topology};
use crate::orient::UpChoice;
use crate::param::{ConePick, ConeSettings, LayoutSettings, ParamError, SquareParam};

pub use report::PairReport;
pub use saved::SavedMap;

/// Errors of the pair pipeline, each naming the stage or file.
#[derive(Debug, thiserror::Error)]
pub enum PairError {
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error(transparent)]
    Onnx(#[from] semmap_onnx::OnnxError),
    #[error(transparent)]
    Matches(#[from] MatchError),
    #[error("picking cones: {0}")]
    Cones(ParamError),
    #[error("cut and layout: {0}")]
    Layout(ParamError),
    #[error(transparent)]
    Map(#[from] crate::map::MapError),
    #[error(transparent)]
    Model(#[from] semmap_models::ModelError),
    #[error("scoring against ground truth: {0}")]
    Geodesic(#[from] crate::geodesic::GeodesicError),
    #[error("{path}: {msg}")]
    File { path: PathBuf, msg: String },
    #[error("{what}: {source}")]
    Picture {
        what: &'static str,
        source: crate::picture::PictureError,
    },
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
    #[error(transparent)]
    Landmarks(#[from] crate::landmarks::LandmarkError),
    /// Settings that cannot go together or miss an input.
    #[error("{0}")]
    Usage(String),
}

/// The two meshes (closed genus-0 surfaces; .obj, .ply, .off) and, optionally, ground-truth
/// correspondences (`.vts`, 1-based, one list per shape) to score the map with, and landmarks
/// (corresponding points the user gives: [`crate::landmarks`]).
#[derive(Clone, Debug)]
pub struct PairInputs {
    pub a: PathBuf,
    pub b: PathBuf,
    pub gt: Option<(PathBuf, PathBuf)>,
    pub landmarks: Option<PathBuf>,
}

impl PairInputs {
    pub fn new(a: impl Into<PathBuf>, b: impl Into<PathBuf>) -> Self {
        PairInputs {
            a: a.into(),
            b: b.into(),
            gt: None,
            landmarks: None,
        }
    }
}

/// Everything the stages run with. [`PairSettings::for_files`] gives what `semmap A B` does with
/// no options.
#[derive(Clone, Debug)]
pub struct PairSettings {
    /// ViT ONNX model; `None`: the default DinoV2 ViT-S/14 prepared by scripts/setup.sh.
    pub model: Option<PathBuf>,
    /// Model spec JSON; `None`: `<model>.json` beside the model, or the built-in DinoV2 spec.
    pub model_spec: Option<PathBuf>,
    /// Descriptor output used for matching, overriding the spec's.
    pub match_output: Option<String>,
    /// The model of the matching views ([`MatchModel`]; by default the int8 copy of the default
    /// ViT): the orientation search keeps `model`, whose headings the copy's small changes can tip.
    pub match_model: MatchModel,
    /// Which up axes are fixed, estimated or searched ([`UpChoice::for_files`] by default).
    pub up: UpChoice,
    /// Renders, views, the orientation search and matching.
    pub matching: MatchSettings,
    pub cones: ConeSettings,
    pub layout: LayoutSettings,
    /// The distillation of h (iterations, seed, loss weights).
    pub distil: DistilSettings,
    /// B's surface in the map's match term: `None` for the exact piecewise-linear map, or a neural
    /// surface fitted to B's layout first (cached).
    pub neural_b: Option<NeuralSettings>,
    /// The geometric refinement after the semantic map (ZoomOut both ways, then a second, short
    /// distillation from its matches): `None` skips it ([`crate::refine`]).
    pub refine: Option<crate::refine::RefineSettings>,
    /// The landmark map (thesis §3.2.5): no renders and no ViT; h from the landmarks alone (three
    /// or more, which also give the cones, so h starts as the map the two cone-aligned layouts
    /// make), then the refinement as usual.
    pub landmarks_only: bool,
    /// Threads for ONNX Runtime (0: all cores). Rayon's and libtorch's pools are the caller's.
    pub threads: usize,
    /// How A's and B's ordinary defects are repaired on load ([`mesh::repair`]); `None` refuses
    /// any defect (`--no-repair`). Registration repairs the scan (A) with
    /// [`RepairSettings::for_scans`].
    pub repair: [Option<RepairSettings>; 2],
    /// A surface with more faces than this (after repair) is decimated to this many for the stages
    /// (meshoptimizer, [`mesh::repair::decimate`]); the tables are still made at every vertex of
    /// its file, through h from the vertex's closest point on the decimated surface. `None`: never.
    pub max_faces: Option<usize>,
    /// The vertex tables untangled where A's triangles laid onto B through them face against B
    /// ([`crate::untangle`]); `None`: the tables are h's own (`--no-untangle`).
    pub untangle: Option<crate::untangle::UntangleSettings>,
}

/// [`PairSettings::max_faces`] by default: the size the stages were tuned and measured at (the
/// benchmark shapes have 10K faces); larger meshes cost more in every stage and map no better
/// (docs/BENCHMARKS.md, "Cost with the mesh size").
pub const MAX_FACES: usize = 20_000;

impl PairSettings {
    /// The defaults for a pair of files: the orientation policy follows their formats
    /// ([`UpChoice::for_files`]), everything else the measured defaults.
    pub fn for_files(a: &Path, b: &Path) -> Self {
        PairSettings {
            model: None,
            model_spec: None,
            match_output: None,
            match_model: MatchModel::default(),
            up: UpChoice::for_files(a, b),
            matching: MatchSettings::default(),
            cones: ConeSettings::default(),
            layout: LayoutSettings::default(),
            distil: DistilSettings::default(),
            neural_b: None,
            refine: Some(crate::refine::RefineSettings::default()),
            landmarks_only: false,
            threads: 0,
            repair: [
                Some(RepairSettings::default()),
                Some(RepairSettings::default()),
            ],
            max_faces: Some(MAX_FACES),
            untangle: Some(crate::untangle::UntangleSettings::default()),
        }
    }
}

/// A stage of the pipeline, as progress events name it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Reading both files, validating and repairing them.
    Load,
    /// Decimating a shape above [`PairSettings::max_faces`] for the stages.
    Decimate,
    /// Orientation, renders, ViT features, patch matches lifted to the surfaces (steps: view pairs).
    Matches,
    Cones,
    /// Cut both shapes through the cones and lay them out on the square.
    Layouts,
    /// B's neural surface fit (steps: training iterations), when one is asked for.
    SurfaceB,
    /// The distillation of h (steps: training iterations), then the tables both ways.
    Map,
    /// The geometric refinement: ZoomOut both ways, then h distilled again from its matches
    /// (steps: training iterations).
    Refine,
    /// The tables at every vertex of a decimated shape's file.
    Tables,
}

/// How loud a message is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    /// What happened (e.g. a stage reused from the cache).
    Info,
    /// A decision taken for the user that they may want to override.
    Note,
    /// The result may be wrong.
    Warning,
}

/// What the pipeline tells its caller while it runs. A library caller may ignore every event;
/// the binary draws progress bars and prints the messages.
#[derive(Clone, Debug)]
pub enum Event<'a> {
    /// A stage starts; it will report `steps` steps (0: none).
    Start {
        stage: Stage,
        steps: usize,
    },
    /// `done` of the stage's steps are done; `loss` for training stages.
    Step {
        stage: Stage,
        done: usize,
        loss: Option<f64>,
    },
    /// The stage finished.
    Finish {
        stage: Stage,
    },
    Message {
        level: Level,
        text: &'a str,
    },
}

/// The model the 400 matching views go through (the orientation's renders always go through
/// [`PairSettings::model`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub enum MatchModel {
    /// The int8 copy of the default ViT that scripts/setup.sh makes beside it
    /// (`dinov2_vits14_int8.onnx`), where `model` is the default and the copy is there; `model`
    /// otherwise. Its matches are as good as the fp32 model's on all three benchmark datasets, the
    /// matching stage ~0.75× the time (docs/BENCHMARKS.md).
    #[default]
    Int8Copy,
    /// `model` for the matching views too.
    Same,
    /// This ONNX model (its spec `<model>.json` beside it, or the built-in DinoV2 spec).
    Path(PathBuf),
}

impl std::str::FromStr for MatchModel {
    type Err = std::convert::Infallible;
    /// `int8` (the default), `same`, or a path.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(match s {
            "int8" => MatchModel::Int8Copy,
            "same" => MatchModel::Same,
            p => MatchModel::Path(PathBuf::from(p)),
        })
    }
}

/// File name of the int8 copy of the default ViT, beside it ([`MatchModel::Int8Copy`]).
pub const INT8_COPY: &str = "dinov2_vits14_int8.onnx";

/// Where scripts/setup.sh puts the int8 copy of the default model `default_model`.
pub fn int8_copy_path(default_model: &Path) -> PathBuf {
    default_model.with_file_name(INT8_COPY)
}

impl PairSettings {
    /// The model file the matching views go through where it is not the orientation's model
    /// (`None`: that model for both).
    pub fn matching_model_path(&self) -> Result<Option<PathBuf>, PairError> {
        let model = match &self.model {
            Some(p) => p.clone(),
            None => semmap_onnx::default_model_path()?,
        };
        Ok(match &self.match_model {
            MatchModel::Same => None,
            MatchModel::Path(p) => Some(p.clone()).filter(|p| *p != model),
            MatchModel::Int8Copy => self
                .model
                .is_none()
                .then(|| int8_copy_path(&model))
                .filter(|p| p.exists()),
        })
    }
}

/// A progress callback.
pub type Progress<'a> = &'a mut dyn FnMut(Event);

/// The matching stage's model and settings, and its cache key.
pub struct MatchPlan {
    pub model_path: PathBuf,
    pub spec: semmap_onnx::ModelSpec,
    /// The model of the matching views where it is not `model_path` ([`PairSettings::match_model`]).
    pub match_model: Option<(PathBuf, semmap_onnx::ModelSpec)>,
    pub settings: MatchSettings,
    pub up: UpChoice,
}

impl MatchPlan {
    pub fn new(s: &PairSettings) -> Result<Self, PairError> {
        let model_path = match &s.model {
            Some(p) => p.clone(),
            None => semmap_onnx::default_model_path()?,
        };
        let with_output = |mut spec: semmap_onnx::ModelSpec| {
            if let Some(m) = &s.match_output {
                spec.matching_output = m.clone();
            }
            spec
        };
        let spec = with_output(semmap_onnx::ModelSpec::for_model(
            &model_path,
            s.model_spec.as_deref(),
        )?);
        let match_model = match s.matching_model_path()? {
            Some(p) => {
                let spec = with_output(semmap_onnx::ModelSpec::for_model(&p, None)?);
                Some((p, spec))
            }
            None => None,
        };
        Ok(MatchPlan {
            model_path,
            spec,
            match_model,
            settings: s.matching.clone(),
            up: s.up.clone(),
        })
    }

    /// The model file and spec of the matching views.
    fn matching_model(&self) -> (&Path, &semmap_onnx::ModelSpec) {
        match &self.match_model {
            Some((p, spec)) => (p, spec),
            None => (&self.model_path, &self.spec),
        }
    }

    /// The cache key of the matching stage: both meshes' files (by their [`file_hash`]es), the
    /// model file(s) and spec(s), the settings.
    pub fn key(&self, hash_a: &str, hash_b: &str) -> Result<Key, PairError> {
        let mut k = Key::new("matches");
        k.add(hash_a.as_bytes())
            .add(hash_b.as_bytes())
            .add_file_digest(&self.model_path)?;
        k.add(format!("{:?}", self.spec).as_bytes());
        if let Some((p, spec)) = &self.match_model {
            k.add_file_digest(p)?.add(format!("{spec:?}").as_bytes());
        }
        k.add(format!("{:?}", self.settings).as_bytes())
            .add(format!("{:?}", self.up).as_bytes());
        Ok(k)
    }

    /// Load the ViT and compute the fuzzy matches of two loaded meshes, reporting view pairs.
    pub fn run(
        self,
        a: &Mesh,
        b: &Mesh,
        threads: usize,
        progress: Progress,
    ) -> Result<MatchSet, PairError> {
        self.run_turned(a, b, None, None, threads, progress)
    }

    /// The key part of A's matching-view records that the matching stage does not name itself:
    /// the shape (`shape_a`, as [`MatchPlan::key`] takes it), the matching views' model file and
    /// spec.
    pub fn views_key(&self, shape_a: &str) -> Result<String, PairError> {
        let (path, spec) = self.matching_model();
        let mut k = Key::new("views");
        k.add(shape_a.as_bytes()).add_file_digest(path)?;
        k.add(format!("{spec:?}").as_bytes());
        Ok(k.hex())
    }

    /// [`MatchPlan::run`], with B turned against A by `turn_b` (from landmarks) instead of the
    /// orientation search where it is given.
    pub fn run_turned(
        self,
        a: &Mesh,
        b: &Mesh,
        turn_b: Option<&[[f64; 3]; 3]>,
        store_a: Option<&dyn crate::matching::ViewStore>,
        threads: usize,
        progress: Progress,
    ) -> Result<MatchSet, PairError> {
        let (p, t) = self.settings.views;
        let mut match_vit = match self.match_model {
            Some((p, spec)) => Some(semmap_onnx::Vit::load(&p, spec, threads)?),
            None => None,
        };
        // The orientation's model: opened where it orients or matches, not for views turned by
        // landmarks that all go through `--match-model`.
        let (path, spec) = (self.model_path, self.spec);
        let open = move || semmap_onnx::Vit::load(&path, spec, threads);
        progress(Event::Start {
            stage: Stage::Matches,
            steps: p * t,
        });
        let step = |_: &str, k: usize, _: usize| {
            progress(Event::Step {
                stage: Stage::Matches,
                done: k,
                loss: None,
            })
        };
        let set = match turn_b {
            None => crate::matching::fuzzy_matches_shared(
                &mut open()?,
                match_vit.as_mut(),
                a,
                b,
                &self.settings,
                &self.up,
                store_a,
                step,
            )?,
            Some(t) => crate::matching::fuzzy_matches_turned(
                &mut match match_vit {
                    Some(v) => v,
                    None => open()?,
                },
                a,
                b,
                &self.settings,
                &self.up,
                t,
                store_a,
                step,
            )?,
        };
        progress(Event::Finish {
            stage: Stage::Matches,
        });
        Ok(set)
    }
}

/// A's matching-view records in the stage cache (entries `views-<key>`), shared by the pairs of a
/// batch that have A in common: read whenever the cache is on, written only for a shape the cache
/// is told to share ([`StageCache::share`]: ~80 MB a shape at the default 200 views).
struct SharedViews<'a> {
    cache: &'a StageCache,
    base: String,
    write: bool,
    hits: std::cell::Cell<usize>,
    chunks: std::cell::Cell<usize>,
}

impl SharedViews<'_> {
    fn key(&self, what: &str, chunk: usize) -> Key {
        let mut k = Key::new("views");
        k.add(self.base.as_bytes())
            .add(what.as_bytes())
            .add(&(chunk as u64).to_le_bytes());
        k
    }
}

impl crate::matching::ViewStore for SharedViews<'_> {
    fn get(&self, what: &str, chunk: usize) -> Option<Vec<crate::matching::ViewRecord>> {
        self.chunks.set(self.chunks.get() + 1);
        let (bytes, ()) = self.cache.get::<()>("views", &self.key(what, chunk))?;
        let r = crate::matching::ViewRecord::decode(&bytes)?;
        self.hits.set(self.hits.get() + 1);
        Some(r)
    }

    fn put(&self, what: &str, chunk: usize, records: &[crate::matching::ViewRecord]) {
        if !self.write {
            return;
        }
        let bytes = crate::matching::ViewRecord::encode(records);
        if let Err(e) = self.cache.put("views", &self.key(what, chunk), &bytes, &()) {
            // Only the saving is lost.
            tracing::warn!("A's view records not kept: {e}");
        }
    }
}

/// A hash of a file's bytes (hex): what the stage cache keys and the saved map check inputs by.
pub fn file_hash(path: &Path) -> Result<String, PairError> {
    let mut k = Key::new("file");
    k.add_file(path)?;
    Ok(k.hex())
}

/// Load a mesh the method can use: a closed, manifold, genus-0 surface (file order kept).
pub fn load_genus0(path: &Path) -> Result<Mesh, MeshError> {
    let (m, _) = mesh::load_mesh(path)?;
    mesh::validate(&m).require_genus0(path)?;
    Ok(m)
}

/// Load a mesh and repair its ordinary defects with `repair` (a clean file comes back unchanged);
/// with `None`, any defect is refused as [`load_genus0`] refuses it.
pub fn load_surface(path: &Path, repair: Option<&RepairSettings>) -> Result<Repaired, MeshError> {
    let (m, _) = mesh::load_mesh(path)?;
    match repair {
        None => {
            mesh::validate(&m).require_genus0(path)?;
            Ok(Repaired::identity(m))
        }
        Some(s) => mesh::repair(&m, s).map_err(|reason| MeshError::Repair {
            path: path.to_path_buf(),
            reason,
        }),
    }
}

/// Matches between two repaired meshes in their files' faces; matches with an end in a filled hole
/// are left out.
pub fn matches_to_files(ms: &[Correspondence], a: &Repaired, b: &Repaired) -> Vec<Correspondence> {
    ms.iter()
        .filter_map(|m| {
            let (pa, ha) = a.to_file(m.a);
            let (pb, hb) = b.to_file(m.b);
            (!ha && !hb).then_some(Correspondence { a: pa, b: pb, ..*m })
        })
        .collect()
}

/// Matches given in the files' faces, on the repaired meshes.
pub fn matches_from_files(
    ms: &[Correspondence],
    a: &Repaired,
    b: &Repaired,
) -> Vec<Correspondence> {
    ms.iter()
        .map(|m| Correspondence {
            a: a.from_file(m.a),
            b: b.from_file(m.b),
            ..*m
        })
        .collect()
}

/// Matches that land in a filled hole on either side are no evidence: dropped. Returns how many.
pub fn drop_matches_in_fills(ms: &mut Vec<Correspondence>, a: &Repaired, b: &Repaired) -> usize {
    let n = ms.len();
    ms.retain(|m| !a.is_fill(m.a.face) && !b.is_fill(m.b.face));
    n - ms.len()
}

/// Repair messages for the caller: one line per repair of each shape.
pub fn repair_messages(name: &str, path: &Path, r: &Repaired) -> Vec<(Level, String)> {
    r.log
        .iter()
        .map(|a| {
            let what = if a.kind == mesh::RepairKind::Decimated {
                ""
            } else {
                "repaired: "
            };
            (
                Level::Note,
                format!("{name} ({}): {what}{a}", path.display()),
            )
        })
        .collect()
}

/// A surface decimated for the stages: where each vertex of its file lies on the full-resolution
/// repaired surface, to be found again on the decimated one when the tables are made.
pub struct Decimation {
    anchors: Vec<mesh::Vec3>,
    from_faces: usize,
}

/// The face count `r` is decimated to for the stages: `max_faces` when it has more
/// ([`PairSettings::max_faces`]), else `None`.
pub fn decimation_target(r: &Repaired, max_faces: Option<usize>) -> Option<usize> {
    max_faces.filter(|&n| r.mesh.faces.len() > n)
}

/// `r` decimated to `target` faces ([`decimation_target`]; `None`: as it is); the decimated
/// surface and its [`Decimation`], or `r` as it is. A surface that does not decimate to a closed
/// genus-0 one stays at full resolution, with a warning.
pub fn decimate_for_stages(
    r: Repaired,
    target: Option<usize>,
    name: &str,
    path: &Path,
    progress: Progress,
) -> (Repaired, Option<Decimation>) {
    let Some(n) = target else {
        return (r, None);
    };
    let anchors = r
        .vertex_of_file
        .iter()
        .map(|&v| r.mesh.vertices[v as usize])
        .collect();
    let from_faces = r.mesh.faces.len();
    match mesh::repair::decimate::decimate(&r, n) {
        Some(d) => (
            d,
            Some(Decimation {
                anchors,
                from_faces,
            }),
        ),
        None => {
            let text = format!(
                "{name} ({}): {from_faces} faces could not be decimated to a closed genus-0 surface of {n}; the stages run at full resolution (slower)",
                path.display()
            );
            progress(Event::Message {
                level: Level::Warning,
                text: &text,
            });
            (r, None)
        }
    }
}

/// The closest points of a decimated surface `m` to its file's vertices, and how far they are
/// (as a share of the file's bounding-box diagonal).
fn anchor_points(
    m: &Mesh,
    d: &Decimation,
    diagonal: f64,
) -> (Vec<FacePoint>, report::DecimationReport) {
    use rayon::prelude::*;
    let cp = mesh::ClosestPoint::new(m);
    let (pts, dists): (Vec<FacePoint>, Vec<f64>) = d
        .anchors
        .par_iter()
        .map(|&q| match cp.query(q) {
            Some((mesh::SurfacePoint::Face { f, bary }, e)) => (FacePoint::new(f, bary), e),
            _ => (FacePoint::new(0, [1.0, 0.0, 0.0]), f64::INFINITY),
        })
        .unzip();
    let diag = diagonal.max(1e-300);
    let rep = report::DecimationReport {
        from_faces: d.from_faces,
        faces: m.faces.len(),
        vertex_distance_mean: dists.iter().sum::<f64>() / dists.len().max(1) as f64 / diag,
        vertex_distance_max: dists.iter().copied().fold(0.0, f64::max) / diag,
    };
    (pts, rep)
}

/// The file tables of a map: a side at full resolution as [`FileTables::new`] makes it, a decimated
/// side at every vertex of its file, through h (or h⁻¹ for B) from the vertex's closest point on
/// the decimated surface.
fn tables_for_files(
    stage: &MapStage,
    decimation: [Option<&Decimation>; 2],
    (a, b): (&Mesh, &Mesh),
    (ra, rb): (&Repaired, &Repaired),
) -> Result<(FileTables, [Option<report::DecimationReport>; 2]), PairError> {
    use rayon::prelude::*;
    let (h, pa, pb) = (&stage.h, &stage.pa, &stage.pb);
    let mut reports = [None, None];
    let (a_to_b, a_to_b_in_hole) = match decimation[0] {
        None => ra.file_table(&stage.map.a_to_b, rb),
        Some(d) => {
            let (pts, rep) = anchor_points(a, d, ra.file.diagonal());
            reports[0] = Some(rep);
            crate::map::apply(h, pa, pb, &pts)?
                .into_par_iter()
                .map(|p| rb.to_file(crate::metrics::as_written(&p)))
                .unzip()
        }
    };
    let (b_to_a, b_to_a_in_hole) = match decimation[1] {
        None => rb.file_table(&stage.map.b_to_a, ra),
        Some(d) => {
            let (pts, rep) = anchor_points(b, d, rb.file.diagonal());
            reports[1] = Some(rep);
            crate::map::apply_inverse(h, a, pa, pb, &pts)?
                .into_par_iter()
                .map(|p| ra.to_file(crate::metrics::as_written(&p)))
                .unzip()
        }
    };
    let tables = FileTables {
        a_to_b,
        b_to_a,
        a_to_b_in_hole,
        b_to_a_in_hole,
    };
    Ok((tables, reports))
}

/// Ground-truth correspondences of a pair (`.vts`, 1-based), checked against the meshes and each other.
pub fn load_gt(
    ga: &Path,
    gb: &Path,
    a: &Mesh,
    b: &Mesh,
) -> Result<(Vec<u32>, Vec<u32>), PairError> {
    let va = crate::eval::load_vts(ga, a.vertices.len())?;
    let vb = crate::eval::load_vts(gb, b.vertices.len())?;
    if va.len() != vb.len() {
        return Err(PairError::File {
            path: gb.to_path_buf(),
            msg: format!(
                "lists {} vertices and {} lists {}: they must pair up",
                vb.len(),
                ga.display(),
                va.len()
            ),
        });
    }
    Ok((va, vb))
}

/// The map of two shapes and everything that made it.
pub struct PairMap {
    pub inputs: PairInputs,
    /// The surfaces the stages worked on: the meshes as loaded, repaired where they had ordinary
    /// defects (not rotated: the orientation turns only the renders). Cones, layouts and
    /// `map` index these; `tables` and every file written index the files' own vertices and faces.
    pub a: Mesh,
    pub b: Mesh,
    /// Each shape's repair: the file as loaded and the way back to its indices.
    pub repaired: [Repaired; 2],
    /// The vertex tables in the files' indices (what a_to_b.txt and b_to_a.txt hold).
    pub tables: FileTables,
    /// The face count each repaired surface was decimated to for the stages (registration of large
    /// scans), so a saved map rebuilds the same surfaces.
    pub decimated: [Option<usize>; 2],
    pub matches: MatchSet,
    /// The indices in `matches.matches` of the fuzzy matches the semantic distillation kept to the
    /// end (the rest it filtered as the worst explained), ascending.
    pub kept_matches: Vec<u32>,
    pub cones: ConePick,
    pub layout_a: SquareParam,
    pub layout_b: SquareParam,
    /// The distilled map between the squares; [`crate::map::apply`] evaluates it anywhere on A.
    pub h: MapH,
    /// The vertex tables both ways and their metrics.
    pub map: crate::map::MapResult,
    pub report: PairReport,
    /// [`file_hash`] of A's and B's files, read once at the start.
    input_hashes: [String; 2],
    /// The repair settings A and B were loaded with.
    repair: [Option<RepairSettings>; 2],
    started: Instant,
}

/// The map's vertex tables in the files' own indices: one image per vertex of A's file on B's file
/// (and back), and per line whether the image fell into a hole repair closed (then it is the
/// nearest point of the real surface).
#[derive(Clone, Debug)]
pub struct FileTables {
    pub a_to_b: Vec<FacePoint>,
    pub b_to_a: Vec<FacePoint>,
    pub a_to_b_in_hole: Vec<bool>,
    pub b_to_a_in_hole: Vec<bool>,
}

impl FileTables {
    /// The tables of `map` (over the repaired meshes) as tables over the files.
    pub fn new(map: &crate::map::MapResult, a: &Repaired, b: &Repaired) -> Self {
        let (a_to_b, a_to_b_in_hole) = a.file_table(&map.a_to_b, b);
        let (b_to_a, b_to_a_in_hole) = b.file_table(&map.b_to_a, a);
        FileTables {
            a_to_b,
            b_to_a,
            a_to_b_in_hole,
            b_to_a_in_hole,
        }
    }

    /// Acc of the A → B table against ground-truth landmarks of the files (`gt_a[i]` on A's file
    /// corresponds to `gt_b[i]` on `b_file`), by FORMATS' measure on 1,000 sampled landmarks.
    pub fn accuracy(
        &self,
        b_file: &Mesh,
        gt_a: &[u32],
        gt_b: &[u32],
    ) -> Result<crate::eval::ErrorStats, crate::geodesic::GeodesicError> {
        crate::metrics::accuracy(b_file, &self.a_to_b, gt_a, gt_b, 1000, 0)
    }
}

/// Cone choices tried, in rank order, until both layouts are bijective (each failure costs ~50 ms).
pub const CONE_OPTIONS: usize = 10;

/// The stages after the matches: cones, cut and layouts, B's neural surface (when asked for), h.
pub struct MapStage {
    pub pick: ConePick,
    pub pa: SquareParam,
    pub pb: SquareParam,
    pub h: MapH,
    pub map: crate::map::MapResult,
    /// B's neural surface fit, when one was used, and whether it came from the cache.
    pub surface: Option<(FitReport, bool)>,
    /// The refinement, when it ran: the semantic map before it and what it did.
    pub refined: Option<Refined>,
    /// Seconds for cones, cut + layouts, surface fit, map, refinement.
    pub seconds: [f64; 5],
}

/// The geometric refinement's record: the map it started from, and the refinement.
pub struct Refined {
    pub before: crate::map::MapResult,
    pub refinement: crate::refine::Refinement,
}

/// Where B's neural surface is cached: the stage cache and the key of what it depends on upstream.
pub type NeuralCache<'a> = (&'a StageCache, &'a Key);

/// Cones (unless `cached_cones`), cut, layouts, B's neural surface (with `neural`), then h and the
/// tables both ways; `keypoints` (user landmarks) hold in both distillations.
#[allow(clippy::too_many_arguments)]
pub fn map_stage(
    a: &Mesh,
    b: &Mesh,
    ms: &[Correspondence],
    keypoints: &[Correspondence],
    s: &PairSettings,
    cached_cones: Option<ConePick>,
    neural_cache: NeuralCache,
    progress: Progress,
) -> Result<MapStage, PairError> {
    let t = Instant::now();
    progress(Event::Start {
        stage: Stage::Cones,
        steps: 0,
    });
    let options = match cached_cones {
        Some(pick) => vec![pick],
        None => cone_options(a, b, ms, keypoints, s)?,
    };
    progress(Event::Finish {
        stage: Stage::Cones,
    });
    let t_cones = t.elapsed().as_secs_f64();
    let t = Instant::now();
    progress(Event::Start {
        stage: Stage::Layouts,
        steps: 0,
    });
    let (ta, tb) = (Topology::new(a), Topology::new(b));
    let (pick, pa, pb) = crate::param::param_pair_options((a, &ta), (b, &tb), &options, &s.layout)
        .map_err(PairError::Layout)?;
    progress(Event::Finish {
        stage: Stage::Layouts,
    });
    let t_param = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let surface = match &s.neural_b {
        None => None,
        Some(ns) => Some(neural_surface(
            b,
            &pb,
            &pick,
            s,
            ns,
            neural_cache,
            progress,
        )?),
    };
    let t_surface = t.elapsed().as_secs_f64();
    let t = Instant::now();
    progress(Event::Start {
        stage: Stage::Map,
        steps: s.distil.iterations,
    });
    let neural = surface.as_ref().map(|x| &x.0);
    let (h, map) = crate::map::map_pair(
        a,
        b,
        &pa,
        &pb,
        ms,
        keypoints,
        &s.distil,
        neural,
        None,
        &mut |it, loss| {
            progress(Event::Step {
                stage: Stage::Map,
                done: it,
                loss: Some(loss),
            })
        },
    )?;
    progress(Event::Finish { stage: Stage::Map });
    let t_map = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let (h, mut map, refined) = match &s.refine {
        None => (h, map, None),
        Some(rs) => {
            progress(Event::Start {
                stage: Stage::Refine,
                steps: rs.distil.iterations,
            });
            let r = crate::refine::refine_matches(a, b, &map.a_to_b, &map.b_to_a, rs)?;
            let (h2, map2) = crate::map::map_pair(
                a,
                b,
                &pa,
                &pb,
                &r.matches,
                keypoints,
                &rs.distil,
                neural,
                Some(&h),
                &mut |it, loss| {
                    progress(Event::Step {
                        stage: Stage::Refine,
                        done: it,
                        loss: Some(loss),
                    })
                },
            )?;
            progress(Event::Finish {
                stage: Stage::Refine,
            });
            (
                h2,
                map2,
                Some(Refined {
                    before: map,
                    refinement: r,
                }),
            )
        }
    };
    if let Some(us) = &s.untangle {
        crate::untangle::untangle_map(a, b, &mut map, us);
    }
    Ok(MapStage {
        pick,
        pa,
        pb,
        h,
        map,
        surface: surface.map(|(_, rep, hit)| (rep, hit)),
        refined,
        seconds: [
            t_cones,
            t_param,
            t_surface,
            t_map,
            t.elapsed().as_secs_f64(),
        ],
    })
}

/// The cone choices to try: three of the landmarks where they are spread at least as far apart as
/// the cone setting's τ asks (exact correspondences, where the fuzzy matches' cones are estimates),
/// or where there are no fuzzy matches (the landmark map); else the fuzzy matches' choices.
fn cone_options(
    a: &Mesh,
    b: &Mesh,
    ms: &[Correspondence],
    keypoints: &[Correspondence],
    s: &PairSettings,
) -> Result<Vec<ConePick>, PairError> {
    let from_landmarks = crate::param::landmark_cone_options(a, b, keypoints, CONE_OPTIONS)
        .map_err(PairError::Cones)?;
    if ms.is_empty() {
        if from_landmarks.is_empty() {
            return Err(PairError::Cones(ParamError::NoMatches));
        }
        return Ok(from_landmarks);
    }
    let spread: Vec<ConePick> = from_landmarks
        .into_iter()
        .filter(|p| p.tau >= s.cones.tau)
        .collect();
    if !spread.is_empty() {
        return Ok(spread);
    }
    crate::param::pick_cone_options(a, b, ms, &s.cones, CONE_OPTIONS).map_err(PairError::Cones)
}

/// B's neural surface, from the cache or fitted (and stored).
fn neural_surface(
    b: &Mesh,
    pb: &SquareParam,
    pick: &ConePick,
    s: &PairSettings,
    ns: &NeuralSettings,
    (cache, key): NeuralCache,
    progress: Progress,
) -> Result<(NeuralSurface, FitReport, bool), PairError> {
    let mut k = Key::new("surface_b");
    k.add(key.hex().as_bytes())
        .add(serde_json::to_string(&pick.b)?.as_bytes())
        .add(format!("{:?}{:?}", s.cones, s.layout).as_bytes())
        .add(serde_json::to_string(ns)?.as_bytes());
    let cached = cache
        .get::<FitReport>("surface_b", &k)
        .and_then(|(bytes, rep)| {
            NeuralSurface::from_bytes(&bytes, ns, semmap_models::device())
                .ok()
                .map(|f| (f, rep))
        });
    let (f, rep, hit) = match cached {
        Some((f, rep)) => (f, rep, true),
        None => {
            progress(Event::Start {
                stage: Stage::SurfaceB,
                steps: ns.iterations,
            });
            let (f, rep) = crate::surfaces::fit_for_map(b, pb, ns, &mut |it, loss| {
                progress(Event::Step {
                    stage: Stage::SurfaceB,
                    done: it,
                    loss: Some(loss),
                })
            })?;
            progress(Event::Finish {
                stage: Stage::SurfaceB,
            });
            cache.put("surface_b", &k, &f.to_bytes()?, &rep)?;
            (f, rep, false)
        }
    };
    tracing::info!(
        "B's neural surface ({}): mean error {:.2}‰ of the diagonal, max {:.1}‰, seam {:.2}‰",
        if hit { "cached" } else { "fitted" },
        1e3 * rep.mean_error,
        1e3 * rep.max_error,
        1e3 * rep.seam_error
    );
    Ok((f, rep, hit))
}

/// Map A onto B and back: every stage, inputs checked first, the expensive stages through `cache`.
/// Nothing is written; [`PairMap::write`] writes the outputs.
pub fn run(
    inputs: &PairInputs,
    s: &PairSettings,
    cache: &StageCache,
    progress: Progress,
) -> Result<PairMap, PairError> {
    let started = Instant::now();
    // Inputs first: both meshes (repaired where they have ordinary defects), ground truth, the
    // settings, the model.
    let (ra, rb) = load_pair(inputs, s, progress)?;
    run_loaded(inputs, ra, rb, s, cache, progress, started)
}

/// Both files of `inputs` loaded and repaired as `s.repair` says, as progress stage
/// [`Stage::Load`].
pub fn load_pair(
    inputs: &PairInputs,
    s: &PairSettings,
    progress: Progress,
) -> Result<(Repaired, Repaired), PairError> {
    progress(Event::Start {
        stage: Stage::Load,
        steps: 0,
    });
    let ra = load_surface(&inputs.a, s.repair[0].as_ref());
    let rb = load_surface(&inputs.b, s.repair[1].as_ref());
    progress(Event::Finish { stage: Stage::Load });
    Ok((ra?, rb?))
}

/// [`run`] on the surfaces of `inputs`' files already loaded (repaired, or prepared further, as
/// registration decimates a large scan); `started` is when the caller began loading them.
pub fn run_loaded(
    inputs: &PairInputs,
    ra: Repaired,
    rb: Repaired,
    s: &PairSettings,
    cache: &StageCache,
    progress: Progress,
    started: Instant,
) -> Result<PairMap, PairError> {
    let mut times = report::Seconds::new();
    let mut t = started;
    let t_decimate = Instant::now();
    let targets = [
        decimation_target(&ra, s.max_faces),
        decimation_target(&rb, s.max_faces),
    ];
    let decimating = targets.iter().any(Option::is_some);
    if decimating {
        progress(Event::Start {
            stage: Stage::Decimate,
            steps: 0,
        });
    }
    let (ra, dec_a) = decimate_for_stages(ra, targets[0], "A", &inputs.a, progress);
    let (rb, dec_b) = decimate_for_stages(rb, targets[1], "B", &inputs.b, progress);
    if decimating {
        progress(Event::Finish {
            stage: Stage::Decimate,
        });
    }
    let decimate_secs =
        (dec_a.is_some() || dec_b.is_some()).then(|| t_decimate.elapsed().as_secs_f64());
    let gt = match &inputs.gt {
        Some((ga, gb)) => Some(load_gt(ga, gb, &ra.file, &rb.file)?),
        None => None,
    };
    let landmarks = match &inputs.landmarks {
        Some(p) => Some(crate::landmarks::load(p, &ra, &rb)?),
        None => None,
    };
    let mut messages = repair_messages("A", &inputs.a, &ra);
    messages.extend(repair_messages("B", &inputs.b, &rb));
    for (level, text) in &messages {
        progress(Event::Message {
            level: *level,
            text,
        });
    }
    let (a, b) = (ra.mesh.clone(), rb.mesh.clone());
    if s.landmarks_only && landmarks.as_ref().is_none_or(|l| l.pairs.len() < 3) {
        return Err(PairError::Usage(
            "the landmark map (--no-vit) needs --landmarks with three or more pairs".into(),
        ));
    }
    // The landmark map opens no model.
    let plan = (!s.landmarks_only).then(|| MatchPlan::new(s)).transpose()?;
    let input_hashes = [file_hash(&inputs.a)?, file_hash(&inputs.b)?];
    // A repaired shape's renders depend on the repair too.
    let shape_key = |hash: &str, r: &Repaired, rs: &Option<RepairSettings>| {
        if !r.changed() {
            return Ok::<_, PairError>(hash.to_string());
        }
        let mut k = Key::new("repaired");
        k.add(hash.as_bytes())
            .add(serde_json::to_string(rs)?.as_bytes())
            .add(serde_json::to_string(&r.log)?.as_bytes());
        Ok(k.hex())
    };
    // Three or more landmarks off one line turn B against A instead of the orientation search.
    let turn = landmarks
        .as_ref()
        .and_then(|l| crate::landmarks::rotation_b_onto_a(&ra.mesh, &rb.mesh, &l.pairs));
    if let (Some(l), None) = (&landmarks, &turn) {
        messages.push((
            Level::Note,
            format!(
                "{} landmark(s) from {} do not fix a rotation (three or more, not on one line, are needed): the orientation is searched; they still hold in the map",
                l.pairs.len(),
                l.path.display()
            ),
        ));
    }
    let (ka, kb) = (
        shape_key(&input_hashes[0], &ra, &s.repair[0])?,
        shape_key(&input_hashes[1], &rb, &s.repair[1])?,
    );
    let mut mkey = match &plan {
        Some(plan) => plan.key(&ka, &kb)?,
        None => {
            let mut k = Key::new("landmarks-only");
            k.add(ka.as_bytes()).add(kb.as_bytes());
            k
        }
    };
    if let Some((r, _)) = &turn {
        mkey.add(format!("turned by landmarks {r:?}").as_bytes());
    }
    let mut ckey = Key::new("cones");
    ckey.add(mkey.hex().as_bytes())
        .add(format!("{:?}{:?}", s.cones, s.layout).as_bytes());
    if let Some(l) = &landmarks {
        // Landmarks spread far enough apart are the cones.
        ckey.add(format!("landmarks {:?}", l.pairs).as_bytes());
    }
    report::lap(&mut times, "load", &mut t);
    if let Some(d) = decimate_secs {
        if let Some(l) = times.get_mut("load") {
            *l -= d;
        }
        times.insert("decimate".to_string(), d);
    }
    let outcome = |hit: bool| match (cache.enabled(), hit) {
        (false, _) => Outcome::Off,
        (true, true) => Outcome::Hit,
        (true, false) => Outcome::Miss,
    };
    let mut shared_views = None;
    let (set, matches_cache) = match (plan, cache.get_matches(&mkey)) {
        (None, _) => (
            MatchSet {
                matches: Vec::new(),
                alignment: None,
                orientation: None,
                foreground_iou: 0.0,
                views: 0,
            },
            Outcome::Off,
        ),
        (Some(_), Some(set)) => {
            let text = format!(
                "fuzzy matches: reused from {} ({} matches)",
                cache
                    .dir()
                    .map_or(String::new(), |d| d.display().to_string()),
                set.matches.len()
            );
            progress(Event::Message {
                level: Level::Info,
                text: &text,
            });
            (set, Outcome::Hit)
        }
        (Some(plan), None) => {
            let store = SharedViews {
                cache,
                base: plan.views_key(&ka)?,
                write: cache.shares(&inputs.a),
                hits: Default::default(),
                chunks: Default::default(),
            };
            let store_a = cache
                .enabled()
                .then_some(&store as &dyn crate::matching::ViewStore);
            let set = plan.run_turned(
                &a,
                &b,
                turn.as_ref().map(|t| &t.0),
                store_a,
                s.threads,
                progress,
            )?;
            cache.put_matches(&mkey, &set)?;
            let (hits, chunks) = (store.hits.get(), store.chunks.get());
            if hits > 0 {
                let text = format!(
                    "A's renders and ViT descriptors: {hits} of {chunks} runs reused from {} (shared across the batch's pairs)",
                    cache.dir().map_or(String::new(), |d| d.display().to_string())
                );
                progress(Event::Message {
                    level: Level::Info,
                    text: &text,
                });
            }
            shared_views = store_a.is_some().then_some(report::SharedViewsReport {
                reused: hits,
                runs: chunks,
                stored: store.write,
            });
            (set, outcome(false))
        }
    };
    let mut set = set;
    let in_fills = drop_matches_in_fills(&mut set.matches, &ra, &rb);
    let mut said = report::orientation_messages(&set, &s.up);
    let consistency = crate::orient::consistency(&a, &b, &set.matches);
    let confidence = report::confidence(&consistency);
    if s.landmarks_only {
        said.push((
            Level::Note,
            "the landmark map: no renders, no ViT; the confidence is the share of landmarks the map holds".into(),
        ));
    } else if let Some(text) = report::low_confidence_message(confidence, &set, landmarks.is_some())
    {
        said.push((Level::Warning, text));
    }
    if in_fills > 0 {
        said.push((
            Level::Note,
            format!("{in_fills} fuzzy matches landed in filled holes and are not used"),
        ));
    }
    for (level, text) in &said {
        progress(Event::Message {
            level: *level,
            text,
        });
    }
    messages.extend(said);
    report::lap(&mut times, "matches", &mut t);
    let cached_cones: Option<ConePick> = cache.get_json("cones", &ckey);
    let cones_cache = outcome(cached_cones.is_some());
    let keypoints: &[Correspondence] = landmarks.as_ref().map_or(&[], |l| &l.pairs);
    let stage = map_stage(
        &a,
        &b,
        &set.matches,
        keypoints,
        s,
        cached_cones,
        (cache, &mkey),
        progress,
    )?;
    if cones_cache == Outcome::Miss {
        cache.put_json("cones", &ckey, &stage.pick)?;
    }
    for (name, secs) in ["cones", "cut_and_layout", "surface", "map", "refine"]
        .into_iter()
        .zip(stage.seconds)
    {
        times.insert(name.to_string(), secs);
    }
    t = Instant::now();
    let decimated = dec_a.is_some() || dec_b.is_some();
    if decimated {
        progress(Event::Start {
            stage: Stage::Tables,
            steps: 0,
        });
    }
    let (tables, decimation) = tables_for_files(
        &stage,
        [dec_a.as_ref(), dec_b.as_ref()],
        (&a, &b),
        (&ra, &rb),
    )?;
    if decimated {
        progress(Event::Finish {
            stage: Stage::Tables,
        });
        report::lap(&mut times, "full_resolution_tables", &mut t);
    }
    let landmarks_report = match &landmarks {
        Some(l) => Some(report::LandmarksReport::new(
            l,
            // The landmark map renders nothing: no shape is turned.
            turn.as_ref().filter(|_| !s.landmarks_only),
            &stage,
            &b,
        )?),
        None => None,
    };
    let acc = match &gt {
        Some((ga, gb)) => Some(tables.accuracy(&rb.file, ga, gb)?),
        None => None,
    };
    // Acc of the semantic map before the refinement, to show what the refinement did.
    let acc_before = match (&gt, &stage.refined) {
        (Some((ga, gb)), Some(r)) => {
            Some(FileTables::new(&r.before, &ra, &rb).accuracy(&rb.file, ga, gb)?)
        }
        _ => None,
    };
    if acc.is_some() {
        // Scoring against ground truth (Steiner geodesics on B) is not part of making the map.
        report::lap(&mut times, "evaluate", &mut t);
    }
    let mut report = PairReport::new(report::Parts {
        inputs,
        repaired: [&ra, &rb],
        tables: &tables,
        s,
        set: &set,
        stage: &stage,
        consistency,
        times,
        cache: report::CacheReport {
            matches: matches_cache,
            cones: cones_cache,
            shared_views,
            key: mkey.hex(),
        },
        acc,
        acc_before,
        landmarks: landmarks_report,
        messages,
    });
    [report.inputs.a.decimated, report.inputs.b.decimated] = decimation;
    if s.landmarks_only {
        // No fuzzy matches to judge: the share of landmarks the map holds within
        // LANDMARK_HELD ×100/√area.
        if let Some(l) = &report.landmarks {
            report.confidence = l.held_share;
            if l.held_share < report::LOW_CONFIDENCE {
                let text = format!(
                    "the landmark map holds only {:.0} % of the landmarks within {} (×100/√area): the landmarks may not correspond, or too few for the shapes' differences",
                    100.0 * l.held_share,
                    report::LANDMARK_HELD
                );
                progress(Event::Message {
                    level: Level::Warning,
                    text: &text,
                });
                report.warnings.push(text);
            }
        }
    }
    let kept_matches = stage
        .refined
        .as_ref()
        .map_or(&stage.map.training.kept, |r| &r.before.training.kept)
        .clone();
    let MapStage {
        pick,
        pa,
        pb,
        h,
        map,
        ..
    } = stage;
    Ok(PairMap {
        inputs: inputs.clone(),
        a,
        b,
        repaired: [ra, rb],
        tables,
        decimated: [
            dec_a.as_ref().and(s.max_faces),
            dec_b.as_ref().and(s.max_faces),
        ],
        matches: set,
        kept_matches,
        cones: pick,
        layout_a: pa,
        layout_b: pb,
        h,
        map,
        report,
        input_hashes,
        repair: s.repair.clone(),
        started,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_matching_model_by_default_is_the_int8_copy_of_the_default_model_only() {
        let a = Path::new("a.obj");
        let mut s = PairSettings::for_files(a, a);
        assert_eq!(s.match_model, MatchModel::Int8Copy);
        assert_eq!("int8".parse(), Ok(MatchModel::Int8Copy));
        assert_eq!("same".parse(), Ok(MatchModel::Same));
        assert_eq!("m.onnx".parse(), Ok(MatchModel::Path("m.onnx".into())));
        // With the default model: the copy beside it where it is there (scripts/setup.sh makes it).
        let default = semmap_onnx::default_model_path().expect("default model configured");
        let copy = int8_copy_path(&default);
        assert_eq!(
            s.matching_model_path().expect("resolves"),
            copy.exists().then_some(copy.clone())
        );
        // A model of the user's own: the matching views go through it too.
        s.model = Some("mine.onnx".into());
        assert_eq!(s.matching_model_path().expect("resolves"), None);
        s.match_model = MatchModel::Path("mine.onnx".into());
        assert_eq!(s.matching_model_path().expect("resolves"), None);
        s.match_model = MatchModel::Path(copy.clone());
        assert_eq!(s.matching_model_path().expect("resolves"), Some(copy));
        s.model = None;
        s.match_model = MatchModel::Same;
        assert_eq!(s.matching_model_path().expect("resolves"), None);
    }
}
