//! From renders to fuzzy 3D matches: ViT patch descriptors, PCA foreground, nearest-neighbour
//! matches across a view pair (thesis eq. 4.2), lifting through the G-buffers, and the alignment of
//! the two shapes about the up axis by best-buddy counts over cyclic view shifts.

use std::path::Path;

use faer::Mat;
use semmap_onnx::{OnnxError, PatchFeatures, Purpose, Vit};
use semmap_render::{rot_y, Fov, GBuffer, Mat3, RenderSettings, RenderedView, Renderer, View};

use crate::mesh::{Mesh, MeshError};
use crate::upright::UpEstimate;

pub use crate::mesh::correspondence::{Correspondence, FacePoint};

/// PCA foreground masks of two images' patches, fitted jointly (thesis §4.3.1).
///
/// The first principal component of both images' descriptors separates object from background; its
/// sign is chosen so that the salient patches (CLS attention ≥ `saliency_threshold`) score positive.
/// Without saliency the sign is chosen so the border patches (background in a centred render) score
/// negative.
pub fn pca_foreground(
    a: &PatchFeatures,
    b: &PatchFeatures,
    saliency_threshold: f32,
) -> (Vec<bool>, Vec<bool>) {
    let d = a.dim;
    let rows: Vec<&[f32]> = (0..a.n())
        .map(|i| a.row(i))
        .chain((0..b.n()).map(|i| b.row(i)))
        .collect();
    let n = rows.len();
    let mut mean = vec![0.0f64; d];
    for r in &rows {
        for (m, &v) in mean.iter_mut().zip(r.iter()) {
            *m += v as f64;
        }
    }
    mean.iter_mut().for_each(|m| *m /= n as f64);
    let x = Mat::<f64>::from_fn(n, d, |i, j| rows[i][j] as f64 - mean[j]);
    let cov = x.transpose() * &x;
    // Power iteration for the top eigenvector (deterministic start).
    let mut v: Vec<f64> = (0..d)
        .map(|j| 1.0 + (j as f64 * 0.618).sin() * 0.1)
        .collect();
    for _ in 0..200 {
        let mut w = vec![0.0; d];
        for i in 0..d {
            w[i] = (0..d).map(|j| cov[(i, j)] * v[j]).sum();
        }
        let nrm = w
            .iter()
            .map(|x| x * x)
            .sum::<f64>()
            .sqrt()
            .max(f64::MIN_POSITIVE);
        let next: Vec<f64> = w.iter().map(|x| x / nrm).collect();
        let delta: f64 = next.iter().zip(&v).map(|(p, q)| (p - q).abs()).sum();
        v = next;
        if delta < 1e-10 {
            break;
        }
    }
    let proj: Vec<f64> = (0..n)
        .map(|i| (0..d).map(|j| x[(i, j)] * v[j]).sum())
        .collect();
    // Orient the component.
    let sal: Option<Vec<f32>> = match (&a.saliency, &b.saliency) {
        (Some(sa), Some(sb)) => Some(sa.iter().chain(sb.iter()).copied().collect()),
        _ => None,
    };
    let score: f64 = match sal {
        Some(s) => {
            proj.iter()
                .zip(&s)
                .filter(|(_, &w)| w >= saliency_threshold)
                .map(|(p, _)| *p)
                .sum::<f64>()
                - proj
                    .iter()
                    .zip(&s)
                    .filter(|(_, &w)| w < saliency_threshold)
                    .map(|(p, _)| *p)
                    .sum::<f64>()
        }
        None => {
            let g = a.grid;
            let border = |i: usize| {
                let (x, y) = (i % g, (i / g) % g);
                x == 0 || y == 0 || x == g - 1 || y == g - 1
            };
            -proj
                .iter()
                .enumerate()
                .filter(|(i, _)| border(*i % (g * g)))
                .map(|(_, p)| *p)
                .sum::<f64>()
        }
    };
    let sign = if score >= 0.0 { 1.0 } else { -1.0 };
    let fg: Vec<bool> = proj.iter().map(|p| sign * p > 0.0).collect();
    (fg[..a.n()].to_vec(), fg[a.n()..].to_vec())
}

/// Foreground masks from the renderer's G-buffer: a patch is foreground when its centre pixel hits.
pub fn gbuffer_foreground(g: &GBuffer, grid: usize, patch: usize) -> Vec<bool> {
    (0..grid * grid)
        .map(|i| lift_patch(g, i, grid, patch).is_some())
        .collect()
}

/// IoU of two masks.
pub fn iou(a: &[bool], b: &[bool]) -> f64 {
    let inter = a.iter().zip(b).filter(|(x, y)| **x && **y).count();
    let union = a.iter().zip(b).filter(|(x, y)| **x || **y).count();
    if union == 0 {
        1.0
    } else {
        inter as f64 / union as f64
    }
}

/// Centre pixel of patch `i` → the surface point under it.
pub fn lift_patch(g: &GBuffer, i: usize, grid: usize, patch: usize) -> Option<(u32, [f32; 3])> {
    let (px, py) = (
        (i % grid) * patch + patch / 2,
        (i / grid) * patch + patch / 2,
    );
    g.lift(px as u32, py as u32)
}

/// L2-normalised descriptors of the masked patches, as a matrix, with their patch indices.
fn normalized(f: &PatchFeatures, mask: &[bool]) -> (Mat<f32>, Vec<usize>) {
    let idx: Vec<usize> = (0..f.n()).filter(|&i| mask[i]).collect();
    let m = Mat::<f32>::from_fn(idx.len(), f.dim, |r, c| f.row(idx[r])[c]);
    let mut m = m;
    for r in 0..m.nrows() {
        let n = (0..m.ncols())
            .map(|c| m[(r, c)] * m[(r, c)])
            .sum::<f32>()
            .sqrt()
            .max(f32::MIN_POSITIVE);
        for c in 0..m.ncols() {
            m[(r, c)] /= n;
        }
    }
    (m, idx)
}

/// Nearest-neighbour matches between two images' foreground patches.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PatchMatches {
    /// (patch in A, patch in B, cosine similarity): j is i's best or i is j's best (eq. 4.2), each
    /// pair once.
    pub pairs: Vec<(usize, usize, f32)>,
    /// Best buddies: j is i's best and i is j's best.
    pub mutual: Vec<(usize, usize, f32)>,
}

pub fn match_patches(
    a: &PatchFeatures,
    b: &PatchFeatures,
    mask_a: &[bool],
    mask_b: &[bool],
) -> PatchMatches {
    let (ma, ia) = normalized(a, mask_a);
    let (mb, ib) = normalized(b, mask_b);
    if ia.is_empty() || ib.is_empty() {
        return PatchMatches::default();
    }
    let s = &ma * mb.transpose();
    let (best_row, best_col) = nearest_both_ways(&s);
    let mut out = PatchMatches::default();
    for (r, &c) in best_row.iter().enumerate() {
        let m = (ia[r], ib[c], s[(r, c)]);
        out.pairs.push(m);
        if best_col[c] == r {
            out.mutual.push(m);
        }
    }
    for (c, &r) in best_col.iter().enumerate() {
        if best_row[r] != c {
            out.pairs.push((ia[r], ib[c], s[(r, c)]));
        }
    }
    out
}

/// For a similarity matrix: each row's most similar column and each column's most similar row.
fn nearest_both_ways(s: &Mat<f32>) -> (Vec<usize>, Vec<usize>) {
    let best_row = (0..s.nrows())
        .map(|r| {
            (0..s.ncols())
                .max_by(|&x, &y| s[(r, x)].total_cmp(&s[(r, y)]))
                .unwrap_or(0)
        })
        .collect();
    let best_col = (0..s.ncols())
        .map(|c| {
            (0..s.nrows())
                .max_by(|&x, &y| s[(x, c)].total_cmp(&s[(y, c)]))
                .unwrap_or(0)
        })
        .collect();
    (best_row, best_col)
}

/// Settings of the matching stage.
#[derive(Clone, Debug, PartialEq)]
pub struct MatchSettings {
    /// Renders for matching (image side = model input side).
    pub render: RenderSettings,
    /// Headings × tilts of the matching view set.
    pub views: (usize, usize),
    /// Renders for the alignment about the up axis.
    pub align_size: u32,
    pub align_views: usize,
    /// Elevations (degrees) of the alignment rings, `align_views` headings each (default: one ring at
    /// 0°; adding a ring at 25° was measured slightly better on SMAL_r, 13/15 vs 12/15 headings within
    /// 30°, and the same on TOSCA, 8/19, at twice the ViT time — docs/BENCHMARKS.md).
    pub align_elevations: Vec<f32>,
    /// Saliency threshold orienting the PCA foreground (reference: 0.05).
    pub saliency_threshold: f32,
    /// Use the G-buffer's coverage as the foreground instead of the PCA mask (matching).
    pub gbuffer_mask: bool,
    /// The same for the alignment renders. Default on: measured on SMAL_r (`semmap bench align`),
    /// it finds the heading within 30° on 13 of 15 pairs against 12 with the PCA mask.
    pub align_gbuffer_mask: bool,
    /// Offsets (degrees) tried around the winning heading; kept when they raise the best-buddy count.
    pub refine_degrees: Vec<f32>,
    /// Up axes: fixed ones are used as given, "auto" ones estimated ([`crate::upright`]), the
    /// others searched by [`orient`] (default [`UpChoice::default_pair`]: A's from both shapes'
    /// ground supports where they decide, else as given; B searched against A — measured more
    /// reliable than searching both; both fixed reduces the search to the heading alignment).
    pub up: UpChoice,
    /// How ring pairings are scored in the orientation search.
    pub orient_score: OrientScore,
    /// Candidates (distinct relative rotations, best first) re-scored over views from all around;
    /// 1 = the ring score alone decides (default: re-scoring 3 was measured no better on SMAL_r,
    /// docs/BENCHMARKS.md).
    pub orient_verify: usize,
    /// Headings × tilts of the verification views.
    pub orient_verify_views: (usize, usize),
    /// Skip the alignment (the shapes are already aligned about the up axis).
    pub skip_alignment: bool,
    /// Views per ONNX run (alignment: images per run; matching: this many views of both shapes).
    /// 2 (4 images of 224²) runs about 20% faster per image than 1 (`semmap bench vit`).
    pub batch: usize,
}

impl Default for MatchSettings {
    fn default() -> Self {
        MatchSettings {
            // 224²: the same per-match error as 448² at a quarter of the ViT time (docs/BENCHMARKS.md).
            render: RenderSettings {
                size: 224,
                ..Default::default()
            },
            views: (20, 10),
            align_size: 224,
            align_views: 12,
            align_elevations: vec![0.0],
            saliency_threshold: 0.05,
            gbuffer_mask: false,
            align_gbuffer_mask: true,
            refine_degrees: vec![-10.0, 10.0],
            up: UpChoice::default_pair(),
            orient_score: OrientScore::Count,
            orient_verify: 1,
            orient_verify_views: (4, 3),
            skip_alignment: false,
            batch: 2,
        }
    }
}

/// The result of the alignment about the up axis.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Alignment {
    /// Best cyclic shift of B's views against A's.
    pub shift: usize,
    /// B is rotated by `degrees = shift · 360° / views + offset` about y before matching.
    pub degrees: f32,
    /// Refinement finer than the view step (one of `MatchSettings::refine_degrees`, or 0).
    pub offset: f32,
    /// Best-buddy count of every cyclic shift.
    pub scores: Vec<usize>,
    /// Best score over the second best (≥ 1; near 1 means an uncertain alignment).
    pub margin: f64,
}

/// The matching stage's output.
#[derive(Clone, Debug)]
pub struct MatchSet {
    pub matches: Vec<Correspondence>,
    pub alignment: Option<Alignment>,
    /// Both shapes' orientation (up axes, B's heading), unless the alignment was skipped.
    pub orientation: Option<Orientation>,
    /// Mean IoU of the PCA foreground against the G-buffer coverage.
    pub foreground_iou: f64,
    pub views: usize,
}

pub use crate::renders::renderer_rotated;

/// Render settings with one field of view for two shapes: the larger of their fitted fovs (or the
/// fixed one). Rotations about the origin do not change a shape's bounding sphere, so the result holds
/// for any rotation of either shape.
fn pair_settings(
    a: &Mesh,
    b: &Mesh,
    settings: RenderSettings,
) -> Result<RenderSettings, semmap_render::RenderError> {
    Ok(match settings.fov {
        Fov::FitSphere { margin } => {
            let fa = semmap_render::fitted_fov_degrees(
                &crate::renders::render_geometry(a).0,
                settings.distance,
                margin,
            )?;
            let fb = semmap_render::fitted_fov_degrees(
                &crate::renders::render_geometry(b).0,
                settings.distance,
                margin,
            )?;
            RenderSettings {
                fov: Fov::Degrees(fa.max(fb)),
                ..settings
            }
        }
        Fov::Degrees(_) => settings,
    })
}

/// Features of rendered views, in batches.
pub fn features(
    vit: &mut Vit,
    views: &[&RenderedView],
    purpose: Purpose,
    batch: usize,
) -> Result<Vec<PatchFeatures>, OnnxError> {
    let mut out = Vec::with_capacity(views.len());
    for chunk in views.chunks(batch.max(1)) {
        let bytes: Vec<Vec<u8>> = chunk
            .iter()
            .map(|v| v.rgb.iter().flatten().copied().collect())
            .collect();
        let refs: Vec<&[u8]> = bytes.iter().map(|b| b.as_slice()).collect();
        let size = chunk[0].gbuffer.size as usize;
        out.extend(vit.extract(&refs, size, purpose)?);
    }
    Ok(out)
}

/// Errors of the matching stage.
#[derive(Debug, thiserror::Error)]
pub enum MatchError {
    #[error(transparent)]
    Onnx(#[from] OnnxError),
    #[error(transparent)]
    Render(#[from] semmap_render::RenderError),
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error(transparent)]
    Codec(#[from] crate::mesh::correspondence::CodecError),
    #[error("{path}: {msg}")]
    File {
        path: std::path::PathBuf,
        msg: String,
    },
    #[error("up axis {0:?}: expected +y, -y, +z, -z, +x, -x or auto")]
    UpAxis(String),
}

/// Features and foreground masks of one shape's alignment views.
type Described = Vec<(PatchFeatures, Vec<bool>)>;

fn describe(
    vit: &mut Vit,
    ren: &Renderer,
    views: &[View],
    s: &MatchSettings,
) -> Result<Described, MatchError> {
    let p = vit.spec().patch_size;
    let rendered = ren.render_all(views, |_| {});
    let f = features(
        vit,
        &rendered.iter().collect::<Vec<_>>(),
        Purpose::Alignment,
        s.batch,
    )?;
    Ok(rendered
        .iter()
        .zip(f)
        .map(|(v, f)| {
            let m = mask_single(v, &f, s, p);
            (f, m)
        })
        .collect())
}

fn best_buddies(x: &(PatchFeatures, Vec<bool>), y: &(PatchFeatures, Vec<bool>)) -> usize {
    match_patches(&x.0, &y.0, &x.1, &y.1).mutual.len()
}

/// The alignment settings with one field of view for both shapes (and any rotation of B).
fn align_settings(a: &Mesh, b: &Mesh, s: &MatchSettings) -> Result<RenderSettings, MatchError> {
    Ok(pair_settings(
        a,
        b,
        RenderSettings {
            size: s.align_size,
            ..s.render
        },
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
        a: Some("+y".into()),
        b: Some("+y".into()),
        ..Default::default()
    };
    Ok(orient(vit, a, b, s, &up)?.alignment)
}

fn mask_single(v: &RenderedView, f: &PatchFeatures, s: &MatchSettings, patch: usize) -> Vec<bool> {
    if s.align_gbuffer_mask {
        gbuffer_foreground(&v.gbuffer, f.grid, patch)
    } else {
        pca_foreground(f, f, s.saliency_threshold).0
    }
}

/// The matching stage: align (unless skipped), render the matching views of both shapes, extract
/// features, match every view pair, lift the matches onto the input meshes.
pub fn fuzzy_matches(
    vit: &mut Vit,
    a: &Mesh,
    b: &Mesh,
    s: &MatchSettings,
    mut progress: impl FnMut(&str, usize, usize),
) -> Result<MatchSet, MatchError> {
    vit.check_size(s.render.size as usize)?;
    vit.check_size(s.align_size as usize)?;
    let (alignment, orientation, rot_a, rot_b) = if s.skip_alignment {
        let (up, _) = s.up.resolve(a, b);
        (None, None, fixed_up(&up.a)?, fixed_up(&up.b)?)
    } else {
        let o = orient(vit, a, b, s, &s.up)?;
        (
            Some(o.alignment.clone()),
            Some(o.clone()),
            o.rotation_a,
            o.rotation_b,
        )
    };
    let rs = pair_settings(a, b, s.render)?;
    let (ra, rb) = (
        renderer_rotated(a, &rot_a, rs)?,
        renderer_rotated(b, &rot_b, rs)?,
    );
    let views: Vec<View> = semmap_render::matching_views(s.views.0, s.views.1);
    let n = views.len();
    let p = vit.spec().patch_size;
    let mut matches = Vec::new();
    let mut iou_sum = 0.0;
    let mut scratch = semmap_render::Scratch::default();
    // `s.batch` views of both shapes go through the ViT together (2·batch images a run).
    let per_run = s.batch.max(1);
    for (c, chunk) in views.chunks(per_run).enumerate() {
        let rendered: Vec<(RenderedView, RenderedView)> = chunk
            .iter()
            .map(|v| {
                (
                    ra.render_with(v, &mut scratch),
                    rb.render_with(v, &mut scratch),
                )
            })
            .collect();
        let refs: Vec<&RenderedView> = rendered.iter().flat_map(|(x, y)| [x, y]).collect();
        let f = features(vit, &refs, Purpose::Matching, refs.len())?;
        for (t, (va, vb)) in rendered.iter().enumerate() {
            let k = c * per_run + t;
            let (fa, fb) = (&f[2 * t], &f[2 * t + 1]);
            let (ga, gb) = (
                gbuffer_foreground(&va.gbuffer, fa.grid, p),
                gbuffer_foreground(&vb.gbuffer, fb.grid, p),
            );
            let (ma, mb) = if s.gbuffer_mask {
                (ga.clone(), gb.clone())
            } else {
                pca_foreground(fa, fb, s.saliency_threshold)
            };
            iou_sum += 0.5 * (iou(&ma, &ga) + iou(&mb, &gb));
            for (i, j, sim) in match_patches(fa, fb, &ma, &mb).pairs {
                if let (Some((fa_, ba)), Some((fb_, bb))) = (
                    lift_patch(&va.gbuffer, i, fa.grid, p),
                    lift_patch(&vb.gbuffer, j, fb.grid, p),
                ) {
                    matches.push(Correspondence {
                        a: FacePoint::from_f32(fa_, ba),
                        b: FacePoint::from_f32(fb_, bb),
                        view: k as u16,
                        similarity: sim,
                    });
                }
            }
            progress("match", k + 1, n);
        }
    }
    Ok(MatchSet {
        matches,
        alignment,
        orientation,
        foreground_iou: iou_sum / n as f64,
        views: n,
    })
}

/// Which up axes the orientation search may choose for each shape.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct UpChoice {
    /// A's up axis, fixed (one of [`UP_AXES`], or "auto": estimated from the shapes' ground
    /// supports, [`crate::upright`]); `None`: searched.
    pub a: Option<String>,
    /// B's up axis, fixed or "auto"; `None`: searched.
    pub b: Option<String>,
    /// The shapes are taken to share an up axis, as files from one source do: "auto" pools both
    /// shapes' evidence ([`crate::upright::estimate_shared_up`]) instead of each shape's own, and
    /// where B's up is searched, B's axis equal to A's wins unless another scores
    /// [`SAME_UP_MARGIN`] more.
    pub pooled: bool,
    /// Where an "auto" estimate rests on the extent or the tie order alone (weak), take this axis
    /// instead (the default: "+y", the file as given); `None`: the estimate even so.
    pub weak: Option<String>,
    /// Where B's "auto" estimate is weak, search B's up instead of taking `weak`.
    #[serde(default)]
    pub search_weak_b: bool,
}

impl UpChoice {
    /// What `semmap A B` does without `--up`: A's up estimated from both shapes pooled where
    /// their ground contacts decide, else A as given (+y); B's searched against A.
    pub fn default_pair() -> UpChoice {
        UpChoice {
            a: Some("auto".into()),
            b: None,
            pooled: true,
            weak: Some("+y".into()),
            search_weak_b: false,
        }
    }

    /// The default for two files that do not look like one source (`semmap A B` with files of
    /// different formats, e.g. spot.obj onto a SMAL_r .off): nothing pooled, since one shape's
    /// convention says nothing of the other's. Each shape's up from its own ground supports where
    /// they decide; else A as given (+y) and B searched against A, with no preference for A's axis.
    pub fn default_separate() -> UpChoice {
        UpChoice {
            a: Some("auto".into()),
            b: Some("auto".into()),
            pooled: false,
            weak: Some("+y".into()),
            search_weak_b: true,
        }
    }

    /// The default for a pair of files: [`UpChoice::default_pair`] when they look like one source
    /// (the same format, case aside: files from one source share an up axis, which the pooled
    /// estimate assumes), else [`UpChoice::default_separate`] (spot.obj onto a SMAL_r .off: +y up
    /// against −y up).
    pub fn for_files(a: &Path, b: &Path) -> UpChoice {
        let ext = |p: &Path| {
            p.extension()
                .map(|e| e.to_string_lossy().to_ascii_lowercase())
        };
        if ext(a) == ext(b) {
            UpChoice::default_pair()
        } else {
            UpChoice::default_separate()
        }
    }

    /// Every fixed axis names one of [`UP_AXES`] or "auto".
    pub fn check(&self) -> Result<(), MatchError> {
        for x in [&self.a, &self.b, &self.weak].into_iter().flatten() {
            if x != "auto" && crate::up_rotation(x).is_none() {
                return Err(MatchError::UpAxis(x.clone()));
            }
        }
        Ok(())
    }

    /// "auto" replaced by the estimated up axis (see the fields). The estimates of A and B, and
    /// third the pooled one, are computed whether or not they are used (they take milliseconds
    /// and go into the report).
    pub fn resolve(&self, a: &Mesh, b: &Mesh) -> (UpChoice, Vec<UpEstimate>) {
        let (ea, eb) = (
            crate::upright::estimate_up(a),
            crate::upright::estimate_up(b),
        );
        let shared = crate::upright::pool(&ea, &eb);
        let est = vec![ea, eb, shared];
        // A weak "auto" estimate gives way: to a search (`search_if_weak`), else to `weak`.
        let pick = |x: &Option<String>, own: &UpEstimate, search_if_weak: bool| {
            if x.as_deref() != Some("auto") {
                return x.clone();
            }
            let e = if self.pooled { &est[2] } else { own };
            if !e.is_weak() {
                Some(e.axis.clone())
            } else if search_if_weak {
                None
            } else {
                Some(self.weak.clone().unwrap_or_else(|| e.axis.clone()))
            }
        };
        let choice = UpChoice {
            a: pick(&self.a, &est[0], false),
            b: pick(&self.b, &est[1], self.search_weak_b),
            pooled: self.pooled,
            weak: self.weak.clone(),
            search_weak_b: self.search_weak_b,
        };
        (choice, est)
    }
}

/// The orientation of both shapes found by [`orient`]: each shape's up axis and B's heading about it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Orientation {
    /// A's axis taken as up ("+y", "-y", "+z", "-z", "+x", "-x").
    pub up_a: String,
    /// B's axis taken as up.
    pub up_b: String,
    /// Whether each up axis was searched (false: given by the user).
    pub searched: [bool; 2],
    /// The alignment about the up axis for that choice.
    pub alignment: Alignment,
    /// The rotation applied to A before rendering (its up axis to +y), row-major.
    pub rotation_a: Mat3,
    /// The rotation applied to B (its up axis to +y, then the heading), row-major.
    pub rotation_b: Mat3,
    /// Candidate up axes of A and B (rows and columns of `scores`).
    pub candidates: [Vec<String>; 2],
    /// Best alignment score (best-buddy count, or fraction sum, over the heading shifts) per
    /// (A up, B up) candidate.
    pub scores: Vec<Vec<f64>>,
    /// What each scoring rule alone picks (A up, B up, rotations with the coarse heading).
    pub alternatives: Vec<Alternative>,
    /// The shortlisted candidates (A up, B up) and their verification scores (best buddies over
    /// views from all around), when more than one was verified.
    pub verify: Vec<(String, String, usize)>,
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
    pub up_a: String,
    pub up_b: String,
    pub rotation_a: Mat3,
    pub rotation_b: Mat3,
}

/// The six candidate up axes.
pub const UP_AXES: [&str; 6] = ["+y", "-y", "+z", "-z", "+x", "-x"];

/// With [`UpChoice::pooled`], B's up axis equal to A's is kept unless another pairing's best-buddy
/// score is this much higher. Measured (docs/BENCHMARKS.md): where the search's own pick of B's up
/// matched worse than the equal pairing, that pairing scored 0.91–0.99 of the best (SMAL_r lion3 →
/// dog2, TOSCA gorilla_05 → woman_03); a B truly turned otherwise (the 24 rotations of spot and of a
/// FAUST human) leaves the equal pairing at most 0.69 of the true one.
pub const SAME_UP_MARGIN: f64 = 0.25;

/// A shape's alignment ring (views about the up axis) for one up candidate.
struct Ring {
    axis: String,
    rotation: Mat3,
    views: Described,
    /// L2-normalised foreground descriptors per view, computed once for all pairings.
    unit: Vec<Mat<f32>>,
}

/// The rotation of a fixed up axis (identity when none is given).
fn fixed_up(axis: &Option<String>) -> Result<Mat3, MatchError> {
    match axis {
        None => Ok(semmap_render::IDENTITY),
        Some(x) => up_rotation_checked(x),
    }
}

fn up_rotation_checked(axis: &str) -> Result<Mat3, MatchError> {
    crate::up_rotation(axis).ok_or_else(|| MatchError::File {
        path: "--up".into(),
        msg: format!(
            "unknown axis {axis}: expected one of {}",
            UP_AXES.join(", ")
        ),
    })
}

fn ring(
    vit: &mut Vit,
    m: &Mesh,
    axis: &str,
    rs: RenderSettings,
    views: &[View],
    s: &MatchSettings,
) -> Result<Ring, MatchError> {
    let rotation = up_rotation_checked(axis)?;
    let d = describe(vit, &renderer_rotated(m, &rotation, rs)?, views, s)?;
    let unit = d.iter().map(|(f, mask)| normalized(f, mask).0).collect();
    Ok(Ring {
        axis: axis.to_string(),
        rotation,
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

/// How the orientation search scores a pairing of two rings at one heading shift.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum OrientScore {
    /// Σ best-buddy counts over the paired views.
    Count,
    /// Σ best-buddy counts ÷ the smaller foreground of each view pair.
    Fraction,
}

pub const ORIENT_SCORES: [OrientScore; 2] = [OrientScore::Count, OrientScore::Fraction];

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
    let views = ring_views(s.align_views, &s.align_elevations);
    let cands = |fixed: &Option<String>| -> Vec<String> {
        match fixed {
            Some(x) => vec![x.clone()],
            None => UP_AXES.iter().map(|x| x.to_string()).collect(),
        }
    };
    let (ca, cb) = (cands(&up.a), cands(&up.b));
    let mut rings_a = Vec::with_capacity(ca.len());
    for axis in &ca {
        rings_a.push(ring(vit, a, axis, rs, &views, s)?);
    }
    let mut rings_b = Vec::with_capacity(cb.len());
    for axis in &cb {
        rings_b.push(ring(vit, b, axis, rs, &views, s)?);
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
                up_a: ca[i].clone(),
                up_b: cb[j].clone(),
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
            .all(|&y| crate::bench::rotation_angle(&relative(x), &relative(y)) > 30.0)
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
    // The heading within the chosen up pair is decided (and refined) on best-buddy counts.
    let alignment = finish_alignment(
        vit,
        &ra.views,
        counts[k].clone(),
        b,
        &rb.rotation,
        rs,
        &views,
        s,
    )?;
    let rotation_b = semmap_render::matmul(&rot_y(alignment.degrees), &rb.rotation);
    let verify = shortlist
        .iter()
        .zip(&verify_scores)
        .map(|(&x, &sc)| (ca[pairs[x].0].clone(), cb[pairs[x].1].clone(), sc))
        .collect();
    Ok(Orientation {
        alternatives,
        verify,
        up_a: ra.axis.clone(),
        up_b: rb.axis.clone(),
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
