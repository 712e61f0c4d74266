//! Descriptors of rendered views through the ViT, in batches, and each alignment view's foreground.

use semmap_onnx::{OnnxError, PatchFeatures, Purpose, Vit};
use semmap_render::{RenderedView, Renderer, View};

use super::foreground::{gbuffer_foreground, pca_foreground};
use super::patches::match_patches;
use super::settings::{MatchError, MatchSettings};

/// Features of rendered views, in batches.
pub fn features(
    vit: &mut Vit,
    views: &[&RenderedView],
    purpose: Purpose,
    batch: usize,
) -> Result<Vec<PatchFeatures>, OnnxError> {
    features_of(vit, views, purpose, batch, false)
}

/// [`features`] of the views' pixels as they are, or (`mirrored`) of their left–right mirror
/// images (each row read backwards).
fn features_of(
    vit: &mut Vit,
    views: &[&RenderedView],
    purpose: Purpose,
    batch: usize,
    mirrored: bool,
) -> Result<Vec<PatchFeatures>, OnnxError> {
    let mut out = Vec::with_capacity(views.len());
    for chunk in views.chunks(batch.max(1)) {
        let bytes: Vec<Vec<u8>> = chunk
            .iter()
            .map(|v| {
                if mirrored {
                    let n = (v.gbuffer.size as usize).max(1);
                    v.rgb
                        .chunks(n)
                        .flat_map(|row| row.iter().rev())
                        .flatten()
                        .copied()
                        .collect()
                } else {
                    v.rgb.iter().flatten().copied().collect()
                }
            })
            .collect();
        let refs: Vec<&[u8]> = bytes.iter().map(|b| b.as_slice()).collect();
        let size = chunk[0].gbuffer.size as usize;
        out.extend(vit.extract(&refs, size, purpose)?);
    }
    Ok(out)
}

/// Features and foreground masks of one shape's alignment views.
pub(crate) type Described = Vec<(PatchFeatures, Vec<bool>)>;

pub(crate) fn describe(
    vit: &mut Vit,
    ren: &Renderer,
    views: &[View],
    s: &MatchSettings,
) -> Result<Described, MatchError> {
    let p = vit.spec().patch_size;
    let rendered = ren.render_all(views, |_| {});
    let refs: Vec<&RenderedView> = rendered.iter().collect();
    let f = if s.align_mirror {
        mirror_averaged(vit, &refs, Purpose::Alignment, s.batch)?
    } else {
        features(vit, &refs, Purpose::Alignment, s.batch)?
    };
    Ok(rendered
        .iter()
        .zip(f)
        .map(|(v, f)| {
            let m = mask_single(v, &f, s, p);
            (f, m)
        })
        .collect())
}

/// Features of rendered views, each patch's descriptor (and saliency) the mean of its own and of
/// the mirrored patch's in the view's left–right mirror image. Whatever a descriptor owes to the
/// patch's horizontal place in the image is then the same at x and at the mirrored x (DinoV2's keys
/// carry their position: a heading half a turn wrong, which draws B's head where A's tail is, pairs
/// patches by place — docs/BENCHMARKS.md); what it owes to the content stays. The features of a
/// view's mirror image are these, mirrored.
pub fn mirror_averaged(
    vit: &mut Vit,
    views: &[&RenderedView],
    purpose: Purpose,
    batch: usize,
) -> Result<Vec<PatchFeatures>, OnnxError> {
    let mut f = features(vit, views, purpose, batch)?;
    average_with_mirrors(vit, views, &mut f, purpose, batch)?;
    Ok(f)
}

/// `own` (the views' own features, one per view) become [`mirror_averaged`]'s: only the mirror
/// images go through the ViT.
pub(crate) fn average_with_mirrors<'a>(
    vit: &mut Vit,
    views: &[&RenderedView],
    own: impl IntoIterator<Item = &'a mut PatchFeatures>,
    purpose: Purpose,
    batch: usize,
) -> Result<(), OnnxError> {
    let g = features_of(vit, views, purpose, batch, true)?;
    for (x, y) in own.into_iter().zip(&g) {
        average_mirrored(x, y);
    }
    Ok(())
}

/// `x` becomes the mean of itself and `y` (the mirror image's features) at the mirrored patch.
fn average_mirrored(x: &mut PatchFeatures, y: &PatchFeatures) {
    let (g, d) = (x.grid, x.dim);
    let mirror = |i: usize| (i / g) * g + (g - 1 - i % g);
    for i in 0..g * g {
        let j = mirror(i);
        for k in 0..d {
            x.desc[i * d + k] = 0.5 * (x.desc[i * d + k] + y.desc[j * d + k]);
        }
    }
    if let (Some(sx), Some(sy)) = (x.saliency.as_mut(), y.saliency.as_ref()) {
        for i in 0..g * g {
            sx[i] = 0.5 * (sx[i] + sy[mirror(i)]);
        }
    }
}

pub(crate) fn best_buddies(
    x: &(PatchFeatures, Vec<bool>),
    y: &(PatchFeatures, Vec<bool>),
) -> usize {
    match_patches(&x.0, &y.0, &x.1, &y.1).mutual.len()
}

fn mask_single(v: &RenderedView, f: &PatchFeatures, s: &MatchSettings, patch: usize) -> Vec<bool> {
    if s.align_gbuffer_mask {
        gbuffer_foreground(&v.gbuffer, f.grid, patch)
    } else {
        pca_foreground(f, f, s.saliency_threshold).0
    }
}
