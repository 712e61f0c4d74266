//! The matching stage: both shapes oriented ([`crate::orient`]), rendered from the matching views,
//! ViT descriptors matched across every view pair and lifted through the G-buffers onto the input
//! meshes: fuzzy matches ([`Correspondence`]s, thesis §4.3).

use semmap_onnx::{Purpose, Vit};
use semmap_render::{RenderedView, View};

use crate::features::{
    features, gbuffer_foreground, iou, lift_patch, match_patches, pair_settings, pca_foreground,
};
use crate::orient::{fixed_up, orient, Alignment, Orientation, UpChoice};
use crate::renders::renderer_rotated;
use crate::Mesh;

pub use crate::features::{MatchError, MatchSettings};
pub use crate::mesh::correspondence::{Correspondence, FacePoint};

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

/// The copy of a shape that is oriented and rendered (Taubin-smoothed by `steps`; the same faces).
fn smoothed(m: &Mesh, steps: usize) -> std::borrow::Cow<'_, Mesh> {
    if steps == 0 {
        std::borrow::Cow::Borrowed(m)
    } else {
        std::borrow::Cow::Owned(crate::mesh::smooth::taubin(m, steps))
    }
}

/// The matching stage: align (unless skipped), render the matching views of both shapes, extract
/// features, match every view pair, lift the matches onto the input meshes.
pub fn fuzzy_matches(
    vit: &mut Vit,
    a: &Mesh,
    b: &Mesh,
    s: &MatchSettings,
    up: &UpChoice,
    mut progress: impl FnMut(&str, usize, usize),
) -> Result<MatchSet, MatchError> {
    vit.check_size(s.render.size as usize)?;
    vit.check_size(s.align_size as usize)?;
    // The copies that are oriented and rendered: same faces, so what is lifted names the shapes'
    // own surfaces.
    let (a, b) = (smoothed(a, s.smooth[0]), smoothed(b, s.smooth[1]));
    let (a, b) = (a.as_ref(), b.as_ref());
    let (alignment, orientation, rot_a, rot_b) = if s.skip_alignment {
        let (up, _) = up.resolve(a, b);
        (None, None, fixed_up(&up.a)?, fixed_up(&up.b)?)
    } else {
        let o = orient(vit, a, b, s, up)?;
        (
            Some(o.alignment.clone()),
            Some(o.clone()),
            o.rotation_a,
            o.rotation_b,
        )
    };
    let (matches, foreground_iou) = matches_oriented(vit, a, b, s, &rot_a, &rot_b, &mut progress)?;
    Ok(MatchSet {
        matches,
        alignment,
        orientation,
        foreground_iou,
        views: semmap_render::matching_views(s.views.0, s.views.1).len(),
    })
}

/// [`fuzzy_matches`] with B turned against A by `turn_b` (row-major, applied as `turn_b · p`: B's
/// coordinates onto A's, e.g. from landmarks) instead of the orientation search: A's up as `up`
/// resolves it (identity where A's up is searched), B turned with A. No alignment or orientation is
/// recorded.
pub fn fuzzy_matches_turned(
    vit: &mut Vit,
    a: &Mesh,
    b: &Mesh,
    s: &MatchSettings,
    up: &UpChoice,
    turn_b: &[[f64; 3]; 3],
    mut progress: impl FnMut(&str, usize, usize),
) -> Result<MatchSet, MatchError> {
    vit.check_size(s.render.size as usize)?;
    let (resolved, _) = up.resolve(a, b);
    let rot_a = fixed_up(&resolved.a)?;
    let mut rot_b = [[0.0f32; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            rot_b[i][j] = (0..3)
                .map(|k| rot_a[i][k] as f64 * turn_b[k][j])
                .sum::<f64>() as f32;
        }
    }
    let (a, b) = (smoothed(a, s.smooth[0]), smoothed(b, s.smooth[1]));
    let (matches, foreground_iou) =
        matches_oriented(vit, &a, &b, s, &rot_a, &rot_b, &mut progress)?;
    Ok(MatchSet {
        matches,
        alignment: None,
        orientation: None,
        foreground_iou,
        views: semmap_render::matching_views(s.views.0, s.views.1).len(),
    })
}

/// Render both shapes turned by `rot_a` and `rot_b` (row-major rotations applied before the
/// matching views) from the matching views of `s`, match every view pair and lift the matches onto
/// the meshes; also the mean IoU of the PCA foreground against the G-buffer coverage. What
/// [`fuzzy_matches`] runs after the orientation, and what a heading hypothesis is tested with.
pub fn matches_oriented(
    vit: &mut Vit,
    a: &Mesh,
    b: &Mesh,
    s: &MatchSettings,
    rot_a: &semmap_render::Mat3,
    rot_b: &semmap_render::Mat3,
    mut progress: impl FnMut(&str, usize, usize),
) -> Result<(Vec<Correspondence>, f64), MatchError> {
    vit.check_size(s.render.size as usize)?;
    let rs = pair_settings(a, b, s.render)?;
    let (ra, rb) = (
        renderer_rotated(a, rot_a, rs)?,
        renderer_rotated(b, rot_b, rs)?,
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
                if let (Some(pa), Some(pb)) = (
                    lift_patch(&va.gbuffer, i, fa.grid, p),
                    lift_patch(&vb.gbuffer, j, fb.grid, p),
                ) {
                    matches.push(Correspondence {
                        a: pa,
                        b: pb,
                        view: k as u16,
                        similarity: sim,
                    });
                }
            }
            progress("match", k + 1, n);
        }
    }
    Ok((matches, iou_sum / n as f64))
}
