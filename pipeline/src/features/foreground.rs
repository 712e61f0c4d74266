//! Which patches of a render show the shape: the PCA foreground of the thesis (§4.3.1) or the
//! G-buffer's coverage, and their agreement (IoU).

use faer::Mat;
use semmap_onnx::PatchFeatures;
use semmap_render::GBuffer;

use super::lift::lift_patch;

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
    // The top eigenvector of the covariance (faer's self-adjoint eigensolver; eigenvalues ascend).
    let v: Vec<f64> = match cov.self_adjoint_eigen(faer::Side::Lower) {
        Ok(e) => (0..d).map(|j| e.U()[(j, d - 1)]).collect(),
        Err(err) => {
            tracing::warn!(
                "PCA foreground: eigensolver failed ({err:?}); using the mean direction"
            );
            vec![1.0 / (d as f64).sqrt(); d]
        }
    };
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
