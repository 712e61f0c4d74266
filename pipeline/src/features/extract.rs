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
