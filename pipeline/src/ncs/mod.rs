//! `semmap ncs`: Neural Convolutional Surfaces (thesis ch. 5) — fit, decode, edit, transfer, eval.
//!
//! The geometry beside the network (`semmap_models::ncs`):
//! - The global parametrization: the mesh (closed, genus 0, in its unit bounding box) cut through
//!   three spread cones and laid out on the square (`param::SquareParam`, the orbifold layout of the
//!   pair map): q ∈ [−1, 1]² ↦ s(q) on the mesh, exactly (piecewise linear).
//! - Patches: around seeds drawn among the surface samples no patch covers yet, each patch an affine
//!   chart of the global square, l(q) = M (q − c) with M = (JᵀJ)^{1/2} / ρ from the layout's
//!   Jacobian J at the seed: l is a local isometry there, so the patch [−1, 1]² is a piece of surface
//!   about ρ from its seed in every direction (a geodesic ball's square, in the chart's metric).
//!   Affine charts are free of flips by construction, and a patch is stored in six numbers, so the
//!   file needs no mesh to decode anywhere. Where the layout's scale changes so fast that a patch
//!   reaches more than 3ρ from its seed, ρ is halved for it (the thesis halves where a patch is not
//!   a disk). Seeds are drawn until every sample is inside some patch's |l|∞ ≤ 0.75, so that
//!   overlapping patches blend with weight ≥ 0.25 everywhere; ρ is set for the parameter budget
//!   (the patch count) by a few trial covers.
//! - Patches reach across the square's sides (`Header::wrap`): a chart is affine on the plane that
//!   the square's turned copies tile (`param::tiles`), where the layout continues (a point past a
//!   side is the surface point its fold back into the square is), and the coarse MLP is evaluated
//!   at the chart's own point there (`semmap_models::ncs`): a seam is inside patches as any other
//!   curve is, and a side point and its partner blend the same patch points (patches that stopped
//!   at the sides, as fits before this did, left a crease along every seam).
//! - Samples: per patch, points uniform in the patch's square with their true point s(q): the
//!   samples lie on the exact surface, so the thesis' subdivision of small meshes (to have dense
//!   vertices to sample) is not needed.
//! - Decoding: a regular grid of the global square, each point blended over the patches whose
//!   square holds it or one of its copies across the sides; the square's sides glued as the layout
//!   pairs them (top with left about a, bottom with right about c): a closed mesh for a closed
//!   input. Paired side points are decoded separately and merged to their mean.

pub mod align;
pub mod file;

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use semmap_models::ncs::{Ncs, NcsConfig, NcsData, NcsFitReport, NcsSettings, PatchHit};

use crate::mesh::topology::UnionFind;
use crate::mesh::{self, validate, Mesh, MeshError, SurfacePoint, Topology};
use crate::param::square::rotate_cw;
use crate::param::{Cones, LayoutSettings, ParamError, SquareParam, CORNERS};
pub use align::{Aligned, Alignment, Side};
pub use file::{Header, NcsFile, NcsFileError, Precision, TensorEntry};

#[derive(Debug, thiserror::Error)]
pub enum NcsError {
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error("{path}: {source}")]
    Param { path: PathBuf, source: ParamError },
    #[error("{path}: an NCS needs a closed genus-0 mesh; this one has {loops} boundary loop(s) (close the holes first, e.g. `semmap check --repair`)")]
    Open { path: PathBuf, loops: usize },
    #[error("{path}: cone vertex {cone} is not a vertex (the mesh has {vertices})")]
    Cone {
        path: PathBuf,
        cone: u32,
        vertices: usize,
    },
    #[error("the NCS model: {0}")]
    Model(#[from] semmap_models::ModelError),
    #[error(transparent)]
    File(#[from] NcsFileError),
    #[error("{0}")]
    Invalid(String),
}

/// An affine chart of the global square: l(q) = m (q − centre).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Patch {
    pub centre: [f64; 2],
    pub m: [[f64; 2]; 2],
}

impl Patch {
    pub fn local(&self, q: [f64; 2]) -> [f64; 2] {
        let d = [q[0] - self.centre[0], q[1] - self.centre[1]];
        [
            self.m[0][0] * d[0] + self.m[0][1] * d[1],
            self.m[1][0] * d[0] + self.m[1][1] * d[1],
        ]
    }

    pub fn global(&self, l: [f64; 2]) -> [f64; 2] {
        let [[a, b], [c, d]] = self.m;
        let det = a * d - b * c;
        [
            self.centre[0] + (d * l[0] - b * l[1]) / det,
            self.centre[1] + (-c * l[0] + a * l[1]) / det,
        ]
    }

    /// The bounding box in the global square of the patch's square [−1, 1]².
    fn bbox(&self) -> ([f64; 2], [f64; 2]) {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for l in [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]] {
            let q = self.global(l);
            for k in 0..2 {
                lo[k] = lo[k].min(q[k]);
                hi[k] = hi[k].max(q[k]);
            }
        }
        (lo, hi)
    }
}

/// Buckets of the plane around the global square, [−1 − m, 1 + m]² with m how far the patches'
/// squares reach past its sides, listing the patches whose square reaches them.
struct PatchIndex {
    n: usize,
    margin: f64,
    wrap: bool,
    cells: Vec<Vec<u32>>,
}

impl PatchIndex {
    fn new(patches: &[Patch], n: usize, wrap: bool) -> Self {
        let margin = if wrap {
            patches
                .iter()
                .map(|p| {
                    let (lo, hi) = p.bbox();
                    [-lo[0], -lo[1], hi[0], hi[1]]
                        .into_iter()
                        .fold(0.0f64, f64::max)
                        - 1.0
                })
                .fold(0.0f64, f64::max)
                .min(1.0)
        } else {
            0.0
        };
        let mut index = PatchIndex {
            n,
            margin,
            wrap,
            cells: vec![Vec::new(); n * n],
        };
        for (i, p) in patches.iter().enumerate() {
            let (lo, hi) = p.bbox();
            let (x0, y0) = (index.cell(lo[0]), index.cell(lo[1]));
            let (x1, y1) = (index.cell(hi[0]), index.cell(hi[1]));
            for y in y0..=y1 {
                for x in x0..=x1 {
                    index.cells[y * n + x].push(i as u32);
                }
            }
        }
        index
    }

    fn cell(&self, x: f64) -> usize {
        let span = 2.0 + 2.0 * self.margin;
        (((x + 1.0 + self.margin) / span * self.n as f64)
            .floor()
            .max(0.0) as usize)
            .min(self.n - 1)
    }

    /// Patches at square point `q` (at `q` itself, and where the patches wrap, at its copies
    /// across the square's sides within the margin) with the local UV, the blend weight
    /// 1 − max(|u|, |v|) > 0 and the copy of `q` in the patch's chart.
    fn hits(&self, patches: &[Patch], q: [f64; 2]) -> Vec<(u32, [f64; 2], f64, [f64; 2])> {
        let reach = 1.0 + self.margin;
        let mut out = Vec::new();
        let mut at = |c: [f64; 2]| {
            let cell = self.cell(c[1]) * self.n + self.cell(c[0]);
            for &i in &self.cells[cell] {
                let l = patches[i as usize].local(c);
                let w = 1.0 - l[0].abs().max(l[1].abs());
                if w > 0.0 {
                    out.push((i, l, w, c));
                }
            }
        };
        at(q);
        if self.wrap && q[0].abs().max(q[1].abs()) > 1.0 - self.margin {
            let mut seen: Vec<[f64; 2]> = vec![q];
            for c in crate::param::tiles::copies_near(q, q) {
                // Each copy once (not q itself, nor, at a cone, the copies that coincide).
                let same = |s: &[f64; 2]| (c[0] - s[0]).abs().max((c[1] - s[1]).abs()) <= 1e-12;
                if c[0].abs().max(c[1].abs()) < reach && !seen.iter().any(same) {
                    seen.push(c);
                    at(c);
                }
            }
        }
        out
    }
}

/// The cell of `x` ∈ [−1, 1] among `n` (clamped).
fn square_cell(x: f64, n: usize) -> usize {
    (((x + 1.0) / 2.0 * n as f64).floor().max(0.0) as usize).min(n - 1)
}

/// The surface point at plane point `q` of a layout on the square: at `q` inside the square,
/// else (where `wrap`) at `q` folded back in.
fn position_wrapped(mesh: &Mesh, param: &SquareParam, q: [f64; 2], wrap: bool) -> Option<[f64; 3]> {
    if q[0].abs() <= 1.0 && q[1].abs() <= 1.0 {
        return param.position(mesh, q);
    }
    if !wrap {
        return None;
    }
    param.position(mesh, crate::param::tiles::fold(q).0)
}

/// Settings of `semmap ncs fit`.
#[derive(Clone, Debug, serde::Serialize)]
pub struct FitSettings {
    /// Parameter budget (the patch count follows from it and the sizes in `sizes`).
    pub params: i64,
    /// Sizes of the model (its `patches` is set from `params`).
    pub sizes: NcsConfig,
    /// Training iterations; `None`: as many as `minutes` allow (measured on the first steps).
    pub iterations: Option<usize>,
    pub minutes: f64,
    /// Training samples a patch.
    pub per_patch: usize,
    /// Cone vertices (root, a, c) of the global parametrization; `None`: spread by farthest points.
    pub cones: Option<[u32; 3]>,
    /// Lay the mesh out on A's square of a saved pair map (for `ncs transfer` between two shapes):
    /// [`align`].
    pub align: Option<Alignment>,
    pub precision: Precision,
    pub train: NcsSettings,
    /// No patches: the coarse MLP alone, widened to the parameter budget (a plain MLP surface of
    /// the same size, the baseline), trained for all the time.
    pub plain: bool,
    /// Patches reach across the square's sides ([`Header::wrap`]): no crease along the seams, but
    /// the coarse MLP must then hold the layout past the sides too (measured: docs/BENCHMARKS.md,
    /// "Where a fit misses, and patches across the seams"), so it is not the default.
    pub wrap: bool,
}

impl Default for FitSettings {
    fn default() -> Self {
        FitSettings {
            params: 100_000,
            // Four CNN blocks (64 pixels a patch), 16 patches a step: on spot at a 3-minute budget
            // (one libtorch thread) point-to-surface Chamfer 1.43 against 1.76 for the thesis' five
            // blocks and 10 patches a step, 3.65 for three blocks and 32 (docs/BENCHMARKS.md).
            sizes: NcsConfig {
                blocks: 4,
                ..NcsConfig::thesis(1)
            },
            iterations: None,
            minutes: 8.0,
            per_patch: 1024,
            cones: None,
            align: None,
            precision: Precision::Fp32,
            train: NcsSettings::default(),
            plain: false,
            wrap: false,
        }
    }
}

/// The parsed `--params` value: `100k`, `1m` or a number.
pub fn parse_params(s: &str) -> Result<i64, String> {
    let t = s.trim().to_ascii_lowercase();
    let (num, mul) = if let Some(n) = t.strip_suffix('k') {
        (n, 1_000.0)
    } else if let Some(n) = t.strip_suffix('m') {
        (n, 1_000_000.0)
    } else {
        (t.as_str(), 1.0)
    };
    let v: f64 = num
        .parse()
        .map_err(|_| format!("{s:?} is not a parameter count (e.g. 100k, 1m, 250000)"))?;
    let n = (v * mul).round();
    if !(1.0..=1e9).contains(&n) {
        return Err(format!("{s:?}: a parameter count between 1 and 10⁹"));
    }
    Ok(n as i64)
}

/// The surface prepared for a fit.
pub struct Prepared {
    pub path: PathBuf,
    /// The mesh in its unit bounding box.
    pub mesh: Mesh,
    pub norm: mesh::Normalization,
    pub param: SquareParam,
    pub patches: Vec<Patch>,
    /// The cover's radius ρ (unit box), and how many patches had it halved.
    pub radius: f64,
    pub halved: usize,
    pub data: NcsData,
    pub flip: bool,
    /// The map the layout was aligned through (`FitSettings::align`).
    pub aligned: Option<Aligned>,
    /// The patches reach across the square's sides ([`Header::wrap`]).
    pub wrap: bool,
}

/// Load, check, normalize and lay out MESH; cover it with patches for `config`'s budget; sample.
pub fn prepare(path: &Path, s: &FitSettings) -> Result<Prepared, NcsError> {
    let mut mesh = crate::flatten::load_surface(path)?;
    let v = validate(&mesh);
    if v.boundary_edges > 0 {
        return Err(NcsError::Open {
            path: path.to_path_buf(),
            loops: v.boundary_loops,
        });
    }
    // An aligned layout is found in file coordinates (closest points on the map's surface); a
    // layout is combinatorial, so it holds for the normalized copy too.
    let aligned = match &s.align {
        Some(al) => Some(align::aligned_param(path, &mesh, al)?),
        None => None,
    };
    let norm = mesh.normalize_unit_box();
    let topo = Topology::new(&mesh);
    let perr = |source| NcsError::Param {
        path: path.to_path_buf(),
        source,
    };
    let (param, aligned) = match aligned {
        Some((p, a)) => (p, Some(a)),
        None => (
            own_layout(path, &mesh, &topo, s.cones).map_err(|e| match e {
                Err(p) => perr(p),
                Ok(e) => e,
            })?,
            None,
        ),
    };
    // Orientation: whether the layout turns the mesh's faces clockwise.
    let neg = (0..mesh.faces.len())
        .filter(|&f| crate::param::square::signed_area(param.face_uvs(f as u32)) < 0.0)
        .count();
    let flip = 2 * neg > mesh.faces.len();

    let shared = s.sizes.shared_parameters();
    let code = s.sizes.code_parameters();
    let target = ((s.params - shared) / code).max(1) as usize;
    // Coverage samples: 40 a patch (at least 20,000), uniform in area, with their global UVs.
    let ns = (40 * target).max(20_000);
    let cover_pts: Vec<([f64; 2], [f64; 3])> = mesh::sample::area_samples(&mesh, ns, 11)
        .into_iter()
        .map(|(f, b)| {
            (
                param.uv_in_face(f, b),
                SurfacePoint::Face { f, bary: b }.position(&mesh),
            )
        })
        .collect();
    let area = mesh.area();
    // A patch covers a square of side 2 · 0.75 · ρ; random seeds overlap about 1.6×.
    let mut radius = (1.6 * area / (target as f64 * 2.25)).sqrt();
    let wrap = s.wrap && !s.plain;
    let mut best = cover(&mesh, &param, &cover_pts, radius, 5, wrap);
    for _ in 0..4 {
        let found = best.0.len();
        if (found as f64 - target as f64).abs() <= 0.03 * target as f64 {
            break;
        }
        radius *= (found as f64 / target as f64).sqrt();
        best = cover(&mesh, &param, &cover_pts, radius, 5, wrap);
    }
    let (mut patches, halved) = best;
    // The file stores the charts in f32: train on exactly those.
    for p in &mut patches {
        p.centre = p.centre.map(|x| x as f32 as f64);
        p.m = p.m.map(|r| r.map(|x| x as f32 as f64));
    }
    tracing::info!(
        "ncs: {} patches (target {target}) of radius {radius:.4}, {halved} halved",
        patches.len()
    );
    let defects = layout_defects(&mesh, &param, 512);
    tracing::info!("ncs: layout defects {defects:?}");
    let data = samples(&mesh, &param, &patches, s.per_patch, s.train.seed, wrap);
    Ok(Prepared {
        path: path.to_path_buf(),
        mesh,
        norm,
        param,
        patches,
        radius,
        halved,
        data,
        flip,
        aligned,
        wrap,
    })
}

/// The mesh's own global parametrization: through the given cones, or spread ones. `Err(Ok(_))`:
/// a cone that is not a vertex; `Err(Err(_))`: the layout failed.
fn own_layout(
    path: &Path,
    mesh: &Mesh,
    topo: &Topology,
    cones: Option<[u32; 3]>,
) -> Result<SquareParam, Result<NcsError, ParamError>> {
    match cones {
        Some([root, a, c]) => {
            for cone in [root, a, c] {
                if cone as usize >= mesh.vertices.len() {
                    return Err(Ok(NcsError::Cone {
                        path: path.to_path_buf(),
                        cone,
                        vertices: mesh.vertices.len(),
                    }));
                }
            }
            SquareParam::new_any_root(mesh, topo, Cones { root, a, c }, &LayoutSettings::default())
        }
        None => SquareParam::for_shape(mesh, topo, &LayoutSettings::default()),
    }
    .map_err(Err)
}

/// The layout's Jacobian metric JᵀJ at input face `f`, in the frame of `param.face_uvs(f)`.
fn metric(mesh: &Mesh, param: &SquareParam, f: u32) -> Option<[[f64; 2]; 2]> {
    let u = param.face_uvs(f);
    let p = mesh.corners(f as usize);
    let (du1, du2) = (
        [u[1][0] - u[0][0], u[1][1] - u[0][1]],
        [u[2][0] - u[0][0], u[2][1] - u[0][1]],
    );
    let det = du1[0] * du2[1] - du2[0] * du1[1];
    if det.abs() < 1e-300 {
        return None;
    }
    let (e1, e2) = (mesh::sub(p[1], p[0]), mesh::sub(p[2], p[0]));
    // J = [e1 e2] · [du1 du2]⁻¹.
    let inv = [[du2[1] / det, -du2[0] / det], [-du1[1] / det, du1[0] / det]];
    let ju = mesh::add(mesh::scale3(e1, inv[0][0]), mesh::scale3(e2, inv[1][0]));
    let jv = mesh::add(mesh::scale3(e1, inv[0][1]), mesh::scale3(e2, inv[1][1]));
    let g = [
        [mesh::dot(ju, ju), mesh::dot(ju, jv)],
        [mesh::dot(ju, jv), mesh::dot(jv, jv)],
    ];
    g.as_flattened().iter().all(|x| x.is_finite()).then_some(g)
}

/// The symmetric square root of a 2×2 SPD matrix, scaled by `1/r`.
fn sqrt_spd(g: [[f64; 2]; 2], r: f64) -> Option<[[f64; 2]; 2]> {
    let (a, b, d) = (g[0][0], g[0][1], g[1][1]);
    let det = a * d - b * b;
    if det.is_nan() || det <= 0.0 {
        return None;
    }
    let s = det.sqrt();
    let t = (a + d + 2.0 * s).sqrt();
    Some([
        [(a + s) / (t * r), b / (t * r)],
        [b / (t * r), (d + s) / (t * r)],
    ])
}

/// Patches covering every sample (|l|∞ ≤ 0.75) at radius `radius`, seeds drawn with `seed`; and
/// how many were halved.
fn cover(
    mesh: &Mesh,
    param: &SquareParam,
    pts: &[([f64; 2], [f64; 3])],
    radius: f64,
    seed: u64,
    wrap: bool,
) -> (Vec<Patch>, usize) {
    use rand::{Rng, SeedableRng};
    let n = 256usize;
    let mut buckets = vec![Vec::<u32>::new(); n * n];
    for (i, (q, _)) in pts.iter().enumerate() {
        buckets[square_cell(q[1], n) * n + square_cell(q[0], n)].push(i as u32);
    }
    let mut covered = vec![false; pts.len()];
    let mut left: Vec<u32> = (0..pts.len() as u32).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut patches = Vec::new();
    let mut halved = 0;
    while !left.is_empty() {
        let k = rng.random_range(0..left.len());
        let s = left[k] as usize;
        let (q, p3) = pts[s];
        let m = param
            .locate(q)
            .and_then(|(f, _)| metric(mesh, param, f))
            .and_then(|g| sqrt_spd(g, radius));
        let mut patch = match m {
            Some(m) => Patch { centre: q, m },
            // A degenerate spot of the layout: an isotropic chart of the global scale.
            None => Patch {
                centre: q,
                m: [[1.0 / radius, 0.0], [0.0, 1.0 / radius]],
            },
        };
        // Halve where the patch reaches far past ρ (the layout's scale changes fast there).
        let mut r = radius;
        for _ in 0..3 {
            let mut far = 0.0f64;
            for i in 0..5 {
                for j in 0..5 {
                    let l = [-1.0 + 0.5 * i as f64, -1.0 + 0.5 * j as f64];
                    if let Some(x) = position_wrapped(mesh, param, patch.global(l), wrap) {
                        far = far.max(mesh::dist(x, p3));
                    }
                }
            }
            if far <= 3.0 * r {
                break;
            }
            r *= 0.5;
            patch.m = patch.m.map(|row| row.map(|x| 2.0 * x));
            halved += 1;
        }
        let (lo, hi) = patch.bbox();
        let (x0, y0) = (square_cell(lo[0], n), square_cell(lo[1], n));
        let (x1, y1) = (square_cell(hi[0], n), square_cell(hi[1], n));
        for y in y0..=y1 {
            for x in x0..=x1 {
                for &i in &buckets[y * n + x] {
                    let l = patch.local(pts[i as usize].0);
                    if l[0].abs().max(l[1].abs()) <= 0.75 {
                        covered[i as usize] = true;
                    }
                }
            }
        }
        covered[s] = true;
        left.retain(|&i| !covered[i as usize]);
        patches.push(patch);
    }
    (patches, halved)
}

/// `per` samples a patch, uniform in its square (clipped to the global square unless `wrap`), on
/// the exact surface.
fn samples(
    mesh: &Mesh,
    param: &SquareParam,
    patches: &[Patch],
    per: usize,
    seed: u64,
    wrap: bool,
) -> NcsData {
    use rand::{Rng, SeedableRng};
    type Sample = ([f32; 2], [f32; 2], [f32; 3]);
    let per_patch: Vec<Vec<Sample>> = patches
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
                seed ^ (i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15),
            );
            let mut out = Vec::with_capacity(per);
            let mut tries = 0;
            while out.len() < per && tries < 50 * per {
                tries += 1;
                let l = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
                let q = p.global(l);
                if let Some(x) = position_wrapped(mesh, param, q, wrap) {
                    out.push((
                        [l[0] as f32, l[1] as f32],
                        [q[0] as f32, q[1] as f32],
                        x.map(|c| c as f32),
                    ));
                }
            }
            if out.is_empty() {
                // The seed itself is on the surface.
                if let Some(x) = param.position(mesh, p.centre) {
                    out.push(([0.0, 0.0], p.centre.map(|c| c as f32), x.map(|c| c as f32)));
                }
            }
            // Fill up by repeating (a patch mostly outside the square).
            let n = out.len().max(1);
            (0..per).map(|k| out[k % n]).collect()
        })
        .collect();
    let mut d = NcsData {
        per_patch: per,
        ..Default::default()
    };
    for v in per_patch {
        for (l, q, x) in v {
            d.patch_uv.push(l);
            d.global_uv.push(q);
            d.target.push(x);
        }
    }
    d
}

/// A fitted NCS: the file and the live model.
pub struct Fitted {
    pub file: NcsFile,
    pub model: Ncs,
    pub report: FitSummary,
}

/// What `ncs fit` reports (also the header's `fit`).
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct FitSummary {
    pub vertices: usize,
    pub faces: usize,
    pub patches: usize,
    pub radius: f64,
    pub halved: usize,
    pub parameters: i64,
    pub iterations: usize,
    pub prepare_seconds: f64,
    pub train: NcsFitReport,
    /// Mean and max |g(q) − s(q)| over the training samples (unit box), full and coarse only.
    pub sample_error_mean: f64,
    pub sample_error_max: f64,
    pub coarse_error_mean: f64,
}

/// Progress of a fit: the stage, the step, the number of steps, the loss.
pub type Progress<'a> = &'a mut dyn FnMut(&str, usize, usize, f64);

/// `semmap ncs fit`: prepare MESH, fit the model, build the file.
pub fn fit(path: &Path, s: &FitSettings, progress: Progress) -> Result<Fitted, NcsError> {
    let t0 = std::time::Instant::now();
    progress("prepare", 0, 1, 0.0);
    let prep = prepare(path, s)?;
    let prepare_seconds = t0.elapsed().as_secs_f64();
    let config = if s.plain {
        // No CNN; two hidden layers of width w: (inputs + 1) w + (w + 1) w + 3 w + 3 and the
        // (unused) fine MLP's parameters ≈ the budget.
        // The plain peer is the surface stage's network: Fourier features of the UV.
        let base = NcsConfig {
            patches: 0,
            blocks: 0,
            coarse: [0, 0],
            coarse_orbifold: false,
            ..s.sizes
        };
        let left = (s.params - base.shared_parameters()) as f64;
        let b = base.coarse_inputs() as f64 + 5.0;
        let w = ((-b + (b * b + 4.0 * (left - 3.0).max(0.0)).sqrt()) / 2.0).max(4.0) as i64;
        NcsConfig {
            coarse: [w, w],
            ..base
        }
    } else {
        NcsConfig {
            patches: prep.patches.len() as i64,
            ..s.sizes
        }
    };
    let dev = semmap_models::device();
    // Step times, measured on a throwaway model of the same size: (coarse steps, joint steps) →
    // seconds.
    let timed = |coarse: usize, joint: usize| -> Result<f64, NcsError> {
        let mut probe = Ncs::new(config, s.train.seed, dev)?;
        let t = std::time::Instant::now();
        probe.fit(
            &prep.data,
            &NcsSettings {
                coarse_iterations: coarse,
                iterations: joint,
                ..s.train.clone()
            },
            &mut |_, _| {},
        )?;
        Ok(t.elapsed().as_secs_f64())
    };
    let budget = s.minutes * 60.0;
    let mut train = s.train.clone();
    let iterations = if s.plain {
        // All the time to the MLP: --iterations counts its steps.
        train.coarse_iterations = match s.iterations {
            Some(n) => n,
            None => ((budget / (timed(50, 0)? / 50.0)) as usize).max(100),
        };
        0
    } else {
        match s.iterations {
            Some(n) => n,
            None => {
                let joint = timed(0, 12)? / 12.0;
                let coarse = (timed(50, 1)? - joint) / 50.0;
                let left = budget - coarse * s.train.coarse_iterations as f64;
                ((left / joint) as usize).max(100)
            }
        }
    };
    let mut model = Ncs::new(config, s.train.seed, dev)?;
    let train = NcsSettings {
        iterations,
        ..train
    };
    let total = train.coarse_iterations + iterations;
    let rep = model.fit(&prep.data, &train, &mut |i, l| progress("fit", i, total, l))?;
    // Errors on the training samples (every patch's own).
    let hits: Vec<PatchHit> = if s.plain {
        Vec::new()
    } else {
        (0..prep.data.global_uv.len())
            .map(|i| PatchHit {
                point: i as u32,
                patch: (i / prep.data.per_patch) as u32,
                uv: prep.data.patch_uv[i],
                weight: 1.0,
                at: prep.data.global_uv[i],
            })
            .collect()
    };
    let full = model.decode(&prep.data.global_uv, &hits)?;
    let coarse = model.coarse_points(&prep.data.global_uv)?;
    let err = |pts: &[[f32; 3]]| -> (f64, f64) {
        let e: Vec<f64> = pts
            .iter()
            .zip(&prep.data.target)
            .map(|(a, b)| {
                (0..3)
                    .map(|c| ((a[c] - b[c]) as f64).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .collect();
        (
            e.iter().sum::<f64>() / e.len().max(1) as f64,
            e.iter().cloned().fold(0.0, f64::max),
        )
    };
    let (em, ex) = err(&full);
    let (cm, _) = err(&coarse);
    let summary = FitSummary {
        vertices: prep.mesh.vertices.len(),
        faces: prep.mesh.faces.len(),
        patches: config.patches as usize,
        radius: prep.radius,
        halved: prep.halved,
        parameters: model.parameters(),
        iterations,
        prepare_seconds,
        train: rep,
        sample_error_mean: em,
        sample_error_max: ex,
        coarse_error_mean: cm,
    };
    let weights = model.export()?;
    let header = Header {
        format: "semmap-ncs".into(),
        config,
        precision: s.precision,
        detail_scale: 1.0,
        centre: prep.norm.centre,
        scale: prep.norm.scale,
        cones: prep.param.cut.cones.as_array(),
        flip: prep.flip,
        wrap: prep.wrap,
        aligned: prep.aligned.clone(),
        source: path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        source_vertices: prep.mesh.vertices.len(),
        source_faces: prep.mesh.faces.len(),
        tensors: weights
            .iter()
            .map(|(name, shape, _)| TensorEntry {
                name: name.clone(),
                shape: shape.clone(),
            })
            .collect(),
        fit: serde_json::to_value(&summary).unwrap_or_default(),
    };
    let mut file = NcsFile {
        header,
        patches: if s.plain { Vec::new() } else { prep.patches },
        weights: weights.into_iter().map(|(_, _, v)| v).collect(),
    };
    if s.precision == Precision::Fp16 {
        // What the file holds, so that the live model is the file's.
        file = NcsFile::from_bytes(Path::new("<memory>"), &file.to_bytes())?;
        model = model_of(&file)?;
    }
    Ok(Fitted {
        file,
        model,
        report: summary,
    })
}

/// The model a file describes (weights checked against the header's sizes).
pub fn model_of(file: &NcsFile) -> Result<Ncs, NcsError> {
    let h = &file.header;
    // The header's sizes are checked, and must account for the file's weights, before a model
    // of those sizes is built: a few bytes cannot claim a model of gigabytes.
    h.config.check()?;
    let held: usize = file.weights.iter().map(Vec::len).sum();
    if h.config.parameters() != held as i64 {
        return Err(NcsError::Invalid(format!(
            "the header's model has {} parameters, the file holds {held} weights",
            h.config.parameters()
        )));
    }
    let w: Vec<(String, Vec<i64>, Vec<f32>)> = h
        .tensors
        .iter()
        .zip(&file.weights)
        .map(|(t, v)| (t.name.clone(), t.shape.clone(), v.clone()))
        .collect();
    let mut m = Ncs::import(h.config, &w, semmap_models::device())?;
    if !h.detail_scale.is_finite() {
        return Err(NcsError::Invalid(format!(
            "detail scale {} is not finite",
            h.detail_scale
        )));
    }
    m.detail_scale = h.detail_scale;
    Ok(m)
}

/// Read an NCS file and build its model.
pub fn load(path: &Path) -> Result<(NcsFile, Ncs), NcsError> {
    let file = NcsFile::read(path)?;
    let model = model_named(path, &file)?;
    Ok((file, model))
}

/// [`model_of`] for a file read from `path`, every error naming it (the header's sizes and
/// weights are what a refusal is about).
pub fn model_named(path: &Path, file: &NcsFile) -> Result<Ncs, NcsError> {
    model_of(file).map_err(|e| match e {
        NcsError::Model(m) => NcsError::Invalid(format!("{}: {m}", path.display())),
        NcsError::Invalid(m) => NcsError::Invalid(format!("{}: {m}", path.display())),
        e => e,
    })
}

/// Write the file atomically.
pub fn save(file: &NcsFile, path: &Path) -> Result<(), NcsError> {
    mesh::io::write_atomic(path, &file.to_bytes())?;
    Ok(())
}

/// The surface decoded on a regular grid of `resolution` cells a side of the global square, sides
/// glued as the layout pairs them: a closed mesh, in the source's coordinates (`normalized`: in its
/// unit box).
pub fn decode(
    file: &NcsFile,
    model: &Ncs,
    resolution: usize,
    normalized: bool,
) -> Result<Mesh, NcsError> {
    let r = resolution.max(2);
    let side = r + 1;
    let grid = |i: usize| -1.0 + 2.0 * i as f64 / r as f64;
    let q: Vec<[f64; 2]> = (0..side * side)
        .map(|k| [grid(k % side), grid(k / side)])
        .collect();
    let pts = decode_points(file, model, &q)?;
    // The glued side points, one class each.
    let mut uf = UnionFind::new(q.len());
    let index = |p: [f64; 2]| -> usize {
        let i = ((p[0] + 1.0) / 2.0 * r as f64).round() as usize;
        let j = ((p[1] + 1.0) / 2.0 * r as f64).round() as usize;
        j.min(r) * side + i.min(r)
    };
    for i in 0..side {
        // Top (x, 1) with the left side about a; bottom (x, −1) with the right side about c.
        for (y, corner) in [(1.0, CORNERS[1]), (-1.0, CORNERS[3])] {
            let p = [grid(i), y];
            uf.union(index(p) as u32, index(rotate_cw(p, corner)) as u32);
        }
    }
    let mut sum: Vec<([f64; 3], usize)> = vec![([0.0; 3], 0); q.len()];
    for k in 0..q.len() {
        let rt = uf.find(k as u32) as usize;
        for c in 0..3 {
            sum[rt].0[c] += pts[k][c] as f64;
        }
        sum[rt].1 += 1;
    }
    let mut new_index = vec![u32::MAX; q.len()];
    let mut vertices = Vec::new();
    for k in 0..q.len() {
        if uf.find(k as u32) as usize == k {
            new_index[k] = vertices.len() as u32;
            let (s, n) = sum[k];
            let p = s.map(|x| x / n as f64);
            vertices.push(if normalized {
                p
            } else {
                mesh::Normalization {
                    centre: file.header.centre,
                    scale: file.header.scale,
                }
                .invert(p)
            });
        }
    }
    let mut faces = Vec::with_capacity(2 * r * r);
    for j in 0..r {
        for i in 0..r {
            let (bl, br, tl, tr) = (
                j * side + i,
                j * side + i + 1,
                (j + 1) * side + i,
                (j + 1) * side + i + 1,
            );
            for t in [[bl, br, tr], [bl, tr, tl]] {
                let mut f = t.map(|k| new_index[uf.find(k as u32) as usize]);
                if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
                    continue;
                }
                if file.header.flip {
                    f.swap(1, 2);
                }
                faces.push(f);
            }
        }
    }
    // Near the quarter-turn cones a and c the glued grid folds: the triangles beside the corner
    // cell meet their partners across the seam as one triangle twice, with opposite orientations.
    // Both go, and the cone's tip moves one cell in (the vertex left without faces is dropped).
    let mut count = std::collections::HashMap::<[u32; 3], u32>::new();
    let key = |f: &[u32; 3]| {
        let mut k = *f;
        k.sort_unstable();
        k
    };
    for f in &faces {
        *count.entry(key(f)).or_default() += 1;
    }
    faces.retain(|f| count[&key(f)] == 1);
    let mut used = vec![u32::MAX; vertices.len()];
    let mut kept = Vec::with_capacity(vertices.len());
    for f in &mut faces {
        for v in f.iter_mut() {
            if used[*v as usize] == u32::MAX {
                used[*v as usize] = kept.len() as u32;
                kept.push(vertices[*v as usize]);
            }
            *v = used[*v as usize];
        }
    }
    Ok(Mesh::new(kept, faces))
}

/// The surface at global UVs `q` (unit box of the source).
pub fn decode_points(
    file: &NcsFile,
    model: &Ncs,
    q: &[[f64; 2]],
) -> Result<Vec<[f32; 3]>, NcsError> {
    let index = PatchIndex::new(&file.patches, 128, file.header.wrap);
    let qf: Vec<[f32; 2]> = q.iter().map(|p| [p[0] as f32, p[1] as f32]).collect();
    let qf = &qf;
    let hits: Vec<PatchHit> = q
        .par_iter()
        .enumerate()
        .flat_map_iter(|(k, &p)| {
            index
                .hits(&file.patches, p)
                .into_iter()
                .map(move |(i, l, w, at)| PatchHit {
                    point: k as u32,
                    patch: i,
                    uv: [l[0] as f32, l[1] as f32],
                    weight: w as f32,
                    at: if at == p {
                        qf[k]
                    } else {
                        [at[0] as f32, at[1] as f32]
                    },
                })
        })
        .collect();
    Ok(model.decode(qf, &hits)?)
}

/// `semmap ncs edit`: the detail scaled by `scale` (> 1 enhances, < 1 smooths, 1 is the identity).
pub fn edit(file: &NcsFile, scale: f64) -> Result<NcsFile, NcsError> {
    if !scale.is_finite() {
        return Err(NcsError::Invalid(format!(
            "detail scale {scale} is not finite"
        )));
    }
    let mut out = file.clone();
    out.header.detail_scale *= scale;
    Ok(out)
}

/// What speaks against two unaligned fits sharing a layout: other cones, another mesh size.
fn same_layout_warnings(src: &NcsFile, tgt: &NcsFile, warnings: &mut Vec<String>) {
    if src.header.cones != tgt.header.cones {
        warnings.push(format!(
            "the cones differ (source {:?}, target {:?}): the global parametrizations are aligned only if they are corresponding points",
            src.header.cones, tgt.header.cones
        ));
    }
    if src.header.source_vertices != tgt.header.source_vertices {
        warnings.push(format!(
            "the meshes differ in size ({} and {} vertices): same cone indices do not mean corresponding points",
            src.header.source_vertices, tgt.header.source_vertices
        ));
    }
}

/// How large the transferred detail is on the target.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DetailSize {
    /// As large against TGT's bounding box as against SRC's (the thesis; whatever the meshes'
    /// units).
    #[default]
    Box,
    /// As large in the meshes' own units as on SRC: the detail scale times the ratio of the two
    /// unit-box normalizations (for meshes in the same units, e.g. a pattern moved onto a
    /// stretched copy).
    Keep,
}

/// `semmap ncs transfer`: SRC's detail (patches, codes, CNN, fine MLP) on TGT's coarse shape, in
/// TGT's coordinates, its size as `size` says. The global parametrizations must be aligned: both
/// fitted through one pair map (`FitSettings::align`, the way between two shapes), or the same
/// cones on meshes of one connectivity; what speaks against it is returned as warnings.
pub fn transfer(
    src: &NcsFile,
    tgt: &NcsFile,
    size: DetailSize,
) -> Result<(NcsFile, Vec<String>), NcsError> {
    let mut warnings = Vec::new();
    match (&src.header.aligned, &tgt.header.aligned) {
        (Some(a), Some(b)) if a.map == b.map => {
            if a.side == b.side {
                warnings.push(format!(
                    "both were fitted as side {:?} of one map: the same shape's layout, not two shapes aligned",
                    a.side
                ));
            }
        }
        (Some(_), Some(_)) => warnings.push(
            "the two were aligned through different maps: their squares do not correspond".into(),
        ),
        (Some(_), None) | (None, Some(_)) => warnings.push(
            "only one of the two was fitted through a map (`ncs fit --map DIR`): fit both through it".into(),
        ),
        (None, None) => same_layout_warnings(src, tgt, &mut warnings),
    }
    let mut out = src.clone();
    for (t, w) in out.header.tensors.iter().zip(out.weights.iter_mut()) {
        if t.name.starts_with("coarse.") {
            let k = tgt
                .header
                .tensors
                .iter()
                .position(|x| x.name == t.name && x.shape == t.shape)
                .ok_or_else(|| {
                    NcsError::Invalid(format!(
                        "the target has no coarse weight {:?} of shape {:?}",
                        t.name, t.shape
                    ))
                })?;
            *w = tgt.weights[k].clone();
        }
    }
    out.header.centre = tgt.header.centre;
    out.header.scale = tgt.header.scale;
    if size == DetailSize::Keep {
        // SRC's offsets are in SRC's unit box (its units × src.scale); in TGT's they are that
        // length times tgt.scale / src.scale.
        let k = tgt.header.scale / src.header.scale;
        if !(k.is_finite() && k > 0.0) {
            return Err(NcsError::Invalid(format!(
                "the normalizations ({} and {}) give no size ratio",
                src.header.scale, tgt.header.scale
            )));
        }
        out.header.detail_scale *= k;
    }
    out.header.flip = tgt.header.flip;
    out.header.source = format!("{} detail on {}", src.header.source, tgt.header.source);
    out.header.aligned = tgt.header.aligned.clone();
    Ok((out, warnings))
}

/// The measures of `semmap ncs eval` (both surfaces in the source's unit box; distances ×10³).
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct EvalReport {
    pub resolution: usize,
    pub samples: usize,
    /// Point-to-surface Chamfer: mean of both directions' mean distances from one surface's samples
    /// to the other surface.
    pub chamfer_p2s: f64,
    /// The thesis' protocol: sample to nearest sample, both directions averaged.
    pub chamfer_p2p: f64,
    /// Mean angle between the decoded and the true normals (degrees), both directions.
    pub normal_degrees: f64,
    /// The same measures for the coarse surface alone.
    pub coarse_chamfer_p2s: f64,
    pub coarse_normal_degrees: f64,
    pub parameters: i64,
    pub bytes: usize,
}

/// One side of a surface comparison: `n` area samples of a mesh (seeded), their points, the face
/// normals and the closest-point and nearest-sample trees, built once however many surfaces it is
/// compared with.
pub struct Sampled {
    faces: Vec<u32>,
    points: Vec<[f64; 3]>,
    normals: Vec<[f64; 3]>,
    closest: mesh::closest::ClosestPoint,
    tree: rstar::RTree<[f64; 3]>,
}

impl Sampled {
    pub fn new(mesh: &Mesh, n: usize, seed: u64) -> Self {
        let s = mesh::sample::area_samples(mesh, n, seed);
        let points: Vec<[f64; 3]> = s
            .iter()
            .map(|&(f, bary)| SurfacePoint::Face { f, bary }.position(mesh))
            .collect();
        Sampled {
            faces: s.iter().map(|&(f, _)| f).collect(),
            tree: rstar::RTree::bulk_load(points.clone()),
            points,
            normals: mesh.face_normals(),
            closest: mesh::closest::ClosestPoint::new(mesh),
        }
    }

    /// Mean distance from these samples to `to`'s surface, and the mean angle (degrees) between the
    /// normals at a sample and at its closest point.
    fn to_surface(&self, to: &Sampled) -> (f64, f64) {
        let r: Vec<(f64, f64)> = self
            .points
            .par_iter()
            .zip(&self.faces)
            .map(|(&p, &f)| match to.closest.query(p) {
                Some((SurfacePoint::Face { f: g, .. }, d)) => {
                    let c = mesh::dot(self.normals[f as usize], to.normals[g as usize])
                        .clamp(-1.0, 1.0);
                    (d, c.acos().to_degrees())
                }
                Some((_, d)) => (d, 0.0),
                None => (f64::INFINITY, 180.0),
            })
            .collect();
        let k = r.len().max(1) as f64;
        (
            r.iter().map(|x| x.0).sum::<f64>() / k,
            r.iter().map(|x| x.1).sum::<f64>() / k,
        )
    }

    /// Mean distance from these samples to the nearest of `to`'s.
    fn to_samples(&self, to: &Sampled) -> f64 {
        self.points
            .par_iter()
            .map(|p| {
                to.tree
                    .nearest_neighbor(*p)
                    .map_or(f64::INFINITY, |q| mesh::dist(*p, *q))
            })
            .sum::<f64>()
            / self.points.len().max(1) as f64
    }
}

/// Point-to-surface Chamfer, point-to-point Chamfer and normal error of `a` against `b` (×10³,
/// degrees).
pub fn surface_distance(a: &Sampled, b: &Sampled) -> (f64, f64, f64) {
    let (dab, nab) = a.to_surface(b);
    let (dba, nba) = b.to_surface(a);
    let p2p = 0.5 * (a.to_samples(b) + b.to_samples(a));
    (500.0 * (dab + dba), 1000.0 * p2p, 0.5 * (nab + nba))
}

/// A mesh compared with a reference mesh by [`evaluate`]'s measures (what `semmap ncs eval` gives for
/// a mesh in place of a model: a simplified or compressed copy set beside an NCS of the same bytes).
#[derive(Clone, Debug, serde::Serialize)]
pub struct MeshCompareReport {
    pub samples: usize,
    pub chamfer_p2s: f64,
    pub chamfer_p2p: f64,
    pub normal_degrees: f64,
    pub vertices: usize,
    pub faces: usize,
    /// The candidate file's size.
    pub bytes: u64,
}

/// `candidate` against `reference`, both in the reference's unit box (as a model is fitted).
pub fn compare_meshes(
    candidate: &Path,
    reference: &Path,
    samples: usize,
) -> Result<MeshCompareReport, NcsError> {
    let (mut truth, _) = mesh::io::load_mesh(reference)?;
    let norm = truth.normalize_unit_box();
    let (mut m, _) = mesh::io::load_mesh(candidate)?;
    m.transform(norm.centre, norm.scale);
    let bytes = std::fs::metadata(candidate).map(|md| md.len()).unwrap_or(0);
    let (p2s, p2p, nd) = surface_distance(
        &Sampled::new(&m, samples, 1),
        &Sampled::new(&truth, samples, 2),
    );
    Ok(MeshCompareReport {
        samples,
        chamfer_p2s: p2s,
        chamfer_p2p: p2p,
        normal_degrees: nd,
        vertices: m.vertices.len(),
        faces: m.faces.len(),
        bytes,
    })
}

/// `semmap ncs eval`: the decoded surface at `resolution` against MESH (normalized by the model's
/// unit box), and the coarse surface alone.
pub fn evaluate(
    path: &Path,
    mesh_path: &Path,
    resolution: usize,
    samples: usize,
) -> Result<EvalReport, NcsError> {
    let (file, mut model) = load(path)?;
    let (mut truth, _) = mesh::io::load_mesh(mesh_path)?;
    truth.transform(file.header.centre, file.header.scale);
    let truth = Sampled::new(&truth, samples, 2);
    let full = decode(&file, &model, resolution, true)?;
    let (p2s, p2p, nd) = surface_distance(&Sampled::new(&full, samples, 1), &truth);
    model.detail_scale = 0.0;
    let coarse = decode(&file, &model, resolution, true)?;
    let (cp2s, _, cnd) = surface_distance(&Sampled::new(&coarse, samples, 1), &truth);
    Ok(EvalReport {
        resolution,
        samples,
        chamfer_p2s: p2s,
        chamfer_p2p: p2p,
        normal_degrees: nd,
        coarse_chamfer_p2s: cp2s,
        coarse_normal_degrees: cnd,
        parameters: model.parameters(),
        bytes: file.to_bytes().len(),
    })
}

/// Where a global parametrization is not a continuous map of the square onto the surface, on an
/// `n × n` grid of the square: grid points no triangle holds, and neighbouring grid points whose
/// surface points lie far apart (a tear: the layout's triangles there are not neighbours on the
/// mesh), each also counted near the cones' corners.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LayoutDefects {
    pub grid: usize,
    /// Grid points outside every triangle (the surface there is unknown).
    pub uncovered: usize,
    /// Neighbouring grid points (both covered) more than `JUMP` of the unit box apart.
    pub jumps: usize,
    /// Of those, within 0.15 of a corner of the square (in UV).
    pub uncovered_at_corners: usize,
    pub jumps_at_corners: usize,
}

/// A step between neighbouring grid points longer than this (unit box) is a tear.
const JUMP: f64 = 0.05;

/// The centre of cell `i` of `n` across [−1, 1]: the grids of [`layout_defects`] and
/// [`error_map`].
fn grid_centre(i: usize, n: usize) -> f64 {
    -1.0 + (i as f64 + 0.5) * 2.0 / n as f64
}

/// Within 0.15 of a corner of the square (a cone), in UV.
fn near_corner(q: [f64; 2]) -> bool {
    CORNERS
        .iter()
        .any(|c| (q[0] - c[0]).abs().max((q[1] - c[1]).abs()) < 0.15)
}

pub fn layout_defects(mesh: &Mesh, param: &SquareParam, n: usize) -> LayoutDefects {
    let uv = |k: usize| [grid_centre(k % n, n), grid_centre(k / n, n)];
    let pts: Vec<Option<[f64; 3]>> = (0..n * n)
        .into_par_iter()
        .map(|k| param.position(mesh, uv(k)))
        .collect();
    let mut d = LayoutDefects {
        grid: n,
        ..Default::default()
    };
    for k in 0..n * n {
        let Some(p) = pts[k] else {
            d.uncovered += 1;
            d.uncovered_at_corners += near_corner(uv(k)) as usize;
            continue;
        };
        let (x, y) = (k % n, k / n);
        for nb in [(x + 1 < n).then(|| k + 1), (y + 1 < n).then(|| k + n)]
            .into_iter()
            .flatten()
        {
            if let Some(q) = pts[nb] {
                if mesh::dist(p, q) > JUMP {
                    d.jumps += 1;
                    d.jumps_at_corners += near_corner(uv(k)) as usize;
                }
            }
        }
    }
    d
}

/// How far the decoded surface lies from a mesh over the global square ([`error_map`]).
#[derive(Clone, Debug, serde::Serialize)]
pub struct ErrorMap {
    /// Grid side: `distance` is row-major over the centres of an `n × n` grid of [−1, 1]², from
    /// (−1, −1), in units of the model's unit box.
    pub n: usize,
    #[serde(skip)]
    pub distance: Vec<f64>,
    /// The angle (degrees, 0–90) between the decoded surface's normal (from the grid) and the
    /// mesh's at the closest point: creases and craters that stay near the surface.
    #[serde(skip)]
    pub normal_degrees: Vec<f64>,
    /// Share of the square (%) where that angle is over `CREASE` degrees, and of that share the
    /// part near a corner and along a side (as for the misses).
    pub creased_percent: f64,
    pub creased_at_corners_percent: f64,
    pub creased_at_sides_percent: f64,
    /// Share of the square (%) where the surface is more than `MISS` off, and of that share the
    /// part within 0.15 of a corner (the cones) and within 0.02 of a side (the seams).
    pub missed_percent: f64,
    pub missed_at_corners_percent: f64,
    pub missed_at_sides_percent: f64,
    /// The largest distance, and where on the square.
    pub max: f64,
    pub max_at: [f64; 2],
}

/// Off by more than this (unit box) is a miss of the error map.
const MISS: f64 = 0.01;
/// A normal off by more than this (degrees) is a crease of the error map.
const CREASE: f64 = 30.0;

/// The decoded surface's distance to `mesh_path`'s surface (normalized by the model's unit box)
/// at the centres of an `n × n` grid of the global square.
pub fn error_map(path: &Path, mesh_path: &Path, n: usize) -> Result<ErrorMap, NcsError> {
    let (file, model) = load(path)?;
    let (mut truth, _) = mesh::io::load_mesh(mesh_path)?;
    truth.transform(file.header.centre, file.header.scale);
    let n = n.max(2);
    let q: Vec<[f64; 2]> = (0..n * n)
        .map(|k| [grid_centre(k % n, n), grid_centre(k / n, n)])
        .collect();
    let pts = decode_points(&file, &model, &q)?;
    let cp = mesh::closest::ClosestPoint::new(&truth);
    let normals = truth.face_normals();
    let pd: Vec<[f64; 3]> = pts.iter().map(|p| p.map(|c| c as f64)).collect();
    let (distance, normal_degrees): (Vec<f64>, Vec<f64>) = (0..n * n)
        .into_par_iter()
        .map(|k| {
            let Some((sp, d)) = cp.query(pd[k]) else {
                return (f64::INFINITY, 90.0);
            };
            // The decoded normal from the grid neighbours (one-sided at the square's sides); the
            // angle to the mesh's at the closest point, either way round.
            let (x, y) = (k % n, k / n);
            let du = mesh::sub(
                pd[y * n + (x + 1).min(n - 1)],
                pd[y * n + x.saturating_sub(1)],
            );
            let dv = mesh::sub(
                pd[(y + 1).min(n - 1) * n + x],
                pd[y.saturating_sub(1) * n + x],
            );
            let c = mesh::cross(du, dv);
            let len = mesh::dot(c, c).sqrt();
            let angle = match sp {
                SurfacePoint::Face { f, .. } if len > 0.0 => {
                    (mesh::dot(c, normals[f as usize]).abs() / len)
                        .clamp(0.0, 1.0)
                        .acos()
                        .to_degrees()
                }
                _ => 0.0,
            };
            (d, angle)
        })
        .unzip();
    // 0: inside, 1: near a corner, 2: along a side.
    let region = |p: [f64; 2]| {
        if near_corner(p) {
            1
        } else if p[0].abs().max(p[1].abs()) > 0.98 {
            2
        } else {
            0
        }
    };
    let (mut missed, mut creased) = ([0usize; 3], [0usize; 3]);
    let (mut max, mut max_at) = (0.0f64, [0.0; 2]);
    for (k, (&d, &a)) in distance.iter().zip(&normal_degrees).enumerate() {
        if d > max {
            (max, max_at) = (d, q[k]);
        }
        let r = region(q[k]);
        missed[r] += (d > MISS) as usize;
        creased[r] += (a > CREASE) as usize;
    }
    let pc = |x: usize| 100.0 * x as f64 / (n * n) as f64;
    let all = |c: [usize; 3]| pc(c[0] + c[1] + c[2]);
    Ok(ErrorMap {
        n,
        distance,
        normal_degrees,
        creased_percent: all(creased),
        creased_at_corners_percent: pc(creased[1]),
        creased_at_sides_percent: pc(creased[2]),
        missed_percent: all(missed),
        missed_at_corners_percent: pc(missed[1]),
        missed_at_sides_percent: pc(missed[2]),
        max,
        max_at,
    })
}

impl ErrorMap {
    /// The map as a picture, the square twice side by side (v up): left the distance, log colour
    /// from 10⁻⁴ (dark blue) to 10⁻² (yellow) of the unit box, misses red; right the normal's
    /// angle from 0 (dark blue) to `CREASE` (yellow), creases red.
    pub fn write_png(&self, path: &Path) -> Result<(), NcsError> {
        let n = self.n as u32;
        let ramp = |t: f64| {
            let t = t.clamp(0.0, 1.0) as f32;
            let c = |a: f32, b: f32| (255.0 * (a + (b - a) * t)) as u8;
            image::Rgb([c(0.05, 0.95), c(0.05, 0.85), c(0.35, 0.1)])
        };
        let img = image::RgbImage::from_fn(2 * n + 8, n, |x, y| {
            let row = ((n - 1 - y) * n) as usize;
            if x < n {
                let d = self.distance[row + x as usize];
                if d > MISS {
                    return image::Rgb([220, 30, 30]);
                }
                ramp((d.max(1e-4).log10() + 4.0) / 2.0)
            } else if x >= n + 8 {
                let a = self.normal_degrees[row + (x - n - 8) as usize];
                if a > CREASE {
                    return image::Rgb([220, 30, 30]);
                }
                ramp(a / CREASE)
            } else {
                image::Rgb([255, 255, 255])
            }
        });
        img.save(path).map_err(|e| {
            NcsError::Invalid(format!(
                "{}: cannot write the error map: {e}",
                path.display()
            ))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::param::square::rotate_cw;

    /// Patches wrap across the seams: a point on the square's top side and its partner on the
    /// left side (one surface point) are decoded through the same patches at the same patch UVs,
    /// and so are a bottom-side point and its partner on the right; patches stopping at the sides
    /// give the two different sets. Random charts of a fixed seed, some reaching past the sides.
    #[test]
    fn paired_side_points_share_their_patches() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let patches: Vec<Patch> = (0..1500)
            .map(|_| {
                let centre = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
                let (a, s) = (rng.random_range(0.0..6.3f64), rng.random_range(4.0..12.0));
                let e = rng.random_range(0.7..1.4);
                Patch {
                    centre,
                    m: [
                        [s * a.cos(), -s * a.sin()],
                        [e * s * a.sin(), e * s * a.cos()],
                    ],
                }
            })
            .collect();
        let key = |h: &[(u32, [f64; 2], f64, [f64; 2])]| {
            let mut k: Vec<(u32, i64, i64)> = h
                .iter()
                .map(|&(i, l, _, _)| (i, (l[0] * 1e9).round() as i64, (l[1] * 1e9).round() as i64))
                .collect();
            k.sort_unstable();
            k
        };
        for wrap in [true, false] {
            let index = PatchIndex::new(&patches, 64, wrap);
            let (mut same, mut pairs) = (0, 0);
            for i in 0..=40 {
                let x = -1.0 + 2.0 * i as f64 / 40.0;
                for (p, corner) in [([x, 1.0], CORNERS[1]), ([x, -1.0], CORNERS[3])] {
                    let partner = rotate_cw(p, corner);
                    let (a, b) = (index.hits(&patches, p), index.hits(&patches, partner));
                    if a.is_empty() && b.is_empty() {
                        continue;
                    }
                    pairs += 1;
                    same += (key(&a) == key(&b)) as usize;
                    // And through the same point of each chart (so the same patch point).
                    if wrap {
                        for &(i, l, _, at) in &a {
                            let other = b.iter().find(|h| {
                                h.0 == i && (h.1[0] - l[0]).abs().max((h.1[1] - l[1]).abs()) < 1e-9
                            });
                            let d =
                                other.map(|h| (h.3[0] - at[0]).abs().max((h.3[1] - at[1]).abs()));
                            assert!(d.is_some_and(|d| d < 1e-9), "patch {i} at {p:?}: {d:?}");
                        }
                    }
                }
            }
            assert!(pairs > 70, "{pairs} of 82 side points have patches");
            if wrap {
                assert_eq!(same, pairs, "wrapped: partners share their patches");
            } else {
                assert!(same < pairs / 2, "unwrapped: {same} of {pairs} pairs alike");
            }
        }
    }
}
