//! The settings and errors of the ViT stages (orientation and matching).

use semmap_onnx::OnnxError;
use semmap_render::{Fov, RenderSettings};

use crate::mesh::{Mesh, MeshError};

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
    /// Decide B's heading (within the chosen up pair) on mirror-averaged descriptors
    /// ([`crate::features::mirror_averaged`]): each alignment view's patch descriptors averaged
    /// with its left–right mirror image's at the mirrored patch, so that a heading half a turn
    /// wrong, which draws B's head where A's tail is, gains nothing from where DinoV2's keys encode
    /// a patch's place in the image. The up search keeps the renders' own descriptors; 48 ViT
    /// images more. Off by default: measured (docs/BENCHMARKS.md, "Mirror-averaged descriptors for
    /// the heading"), it changes which half-turn ties are lost more than how many.
    pub align_mirror: bool,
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
    /// Degrees B is turned about its up axis beyond the heading the alignment found (or beyond its
    /// up rotation where the alignment is skipped): 180 for a map that came out front to back,
    /// whose heading search took the half-turn of two near-tied peaks. 0 by default.
    pub turn_b: f32,
    /// Views per ONNX run (alignment: images per run; matching: this many views of both shapes).
    /// 2 (4 images of 224²) runs about 20% faster per image than 1 (`semmap bench vit`).
    pub batch: usize,
    /// Taubin smoothing steps of the copy of A and of B that is oriented and rendered (0: the shape
    /// as it is). The matches are lifted onto the same faces of the shape itself. For noisy scans,
    /// whose noise shows as speckled shading (`semmap register --smooth-renders`; measured no better
    /// at 0.2 % noise, docs/BENCHMARKS.md).
    pub smooth: [usize; 2],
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
            align_mirror: false,
            orient_score: OrientScore::Count,
            orient_verify: 1,
            orient_verify_views: (4, 3),
            skip_alignment: false,
            turn_b: 0.0,
            batch: 2,
            smooth: [0, 0],
        }
    }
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
    #[error("an up axis set to auto was used before it was estimated")]
    UnresolvedUp,
}

/// The bounding radius the matching views' shared field of view is fitted to is rounded up to a
/// multiple of this (in units of the normalized shape's longest box side: radii are 0.5–0.87).
/// Shapes of similar extent then get the same matching renders whatever they are paired with, so
/// a batch can share one shape's renders and ViT descriptors across its pairs (FAUST's humans,
/// radii 0.509–0.544, all render at 0.55); a shape is drawn at most ~9 % smaller than a fit to the
/// pair would draw it. The orientation's renders keep the exact fit: their heading scores can be
/// near ties that a few per cent of scale tip (SMAL_r cougar → grazing, docs/BENCHMARKS.md).
pub const FOV_RADIUS_STEP: f32 = 0.05;

/// The radius of the shape as rendered: its unit-box copy's farthest vertex from the origin.
fn render_radius(m: &Mesh) -> f32 {
    crate::renders::render_geometry(m)
        .0
        .iter()
        .map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
        .fold(0.0f32, f32::max)
}

/// Render settings with one field of view for two shapes, fitted to the larger of their bounding
/// radii (or the fixed one); with `rounded`, that radius rounded up to [`FOV_RADIUS_STEP`] (the
/// matching views). Rotations about the origin do not change a shape's bounding sphere, so the
/// result holds for any rotation of either shape.
pub(crate) fn pair_settings(
    a: &Mesh,
    b: &Mesh,
    settings: RenderSettings,
    rounded: bool,
) -> Result<RenderSettings, semmap_render::RenderError> {
    Ok(match settings.fov {
        Fov::FitSphere { margin } => {
            let mut r = render_radius(a).max(render_radius(b));
            if rounded {
                // Rounded up (a radius on the grid, up to f32 noise, stays).
                r = ((r / FOV_RADIUS_STEP) - 1e-4).ceil().max(1.0) * FOV_RADIUS_STEP;
            }
            RenderSettings {
                fov: Fov::Degrees(semmap_render::fov_for_radius(r, settings.distance, margin)?),
                ..settings
            }
        }
        Fov::Degrees(_) => settings,
    })
}
