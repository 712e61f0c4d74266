//! A heading judge that reads the ViT's keys with their place in the image averaged out (issue 20,
//! item 1). The ring's best-buddy count compares one view of A with one view of B, and DinoV2's
//! keys carry where in the image a patch sits: a heading half a turn wrong draws B's head where A's
//! tail is and still pairs many patches by place. Here each shape's keys are first spread onto its
//! own surface from a ring of views ([`surface_descriptors`]): a point is seen at many places in
//! the images as the ring turns, so its mean descriptor keeps what it owes to the content. Mutual
//! nearest descriptors of the two surfaces are then a set of 3D point pairs that does not depend on
//! any heading, and a heading is scored by how close it brings them ([`heading_agreement`]).

use faer::Mat;
use semmap_onnx::{Purpose, Vit};
use semmap_render::{Mat3, RenderSettings, RenderedView, View, NO_FACE};

use crate::features::{features, nearest_both_ways, MatchError};
use crate::renders::{render_geometry, renderer_rotated};
use crate::Mesh;

/// ViT descriptors spread onto the vertices of a shape.
#[derive(Clone, Debug)]
pub struct SurfaceDescriptors {
    /// Positions of the kept vertices (the renders' frame: unit box, then the rotation).
    pub points: Vec<[f32; 3]>,
    /// `points.len() × dim` unit-length descriptors, row-major.
    pub desc: Vec<f32>,
    pub dim: usize,
}

/// Each view's patch descriptors (unit length; the model's output for `purpose`) spread onto the vertices of the faces its pixels
/// show, weighted by the pixel's barycentrics; the vertices whose weight is at least a fifth of a
/// patch's pixels kept, at most `samples` of them (every k-th, so the choice is deterministic).
#[allow(clippy::too_many_arguments)]
pub fn surface_descriptors(
    vit: &mut Vit,
    mesh: &Mesh,
    rotation: &Mat3,
    rs: RenderSettings,
    views: &[View],
    purpose: Purpose,
    batch: usize,
    samples: usize,
) -> Result<SurfaceDescriptors, MatchError> {
    let patch = vit.spec().patch_size;
    let rendered = renderer_rotated(mesh, rotation, rs)?.render_all(views, |_| {});
    let refs: Vec<&RenderedView> = rendered.iter().collect();
    let feats = features(vit, &refs, purpose, batch)?;
    let nv = mesh.vertices.len();
    let dim = feats.first().map_or(0, |f| f.dim);
    let mut sum = vec![0f32; nv * dim];
    let mut weight = vec![0f32; nv];
    for (v, f) in rendered.iter().zip(&feats) {
        let g = &v.gbuffer;
        let size = g.size as usize;
        // Unit descriptors of this view's patches.
        let unit: Vec<f32> = f
            .desc
            .chunks(f.dim)
            .flat_map(|d| {
                let n = d.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-12);
                d.iter().map(move |x| x / n)
            })
            .collect();
        for (px, (&face, bary)) in g.face.iter().zip(&g.bary).enumerate() {
            if face == NO_FACE {
                continue;
            }
            let (x, y) = (px % size / patch, px / size / patch);
            if x >= f.grid || y >= f.grid {
                continue;
            }
            let d = &unit[(y * f.grid + x) * dim..][..dim];
            let Some(corners) = mesh.faces.get(face as usize) else {
                continue;
            };
            for (&c, &w) in corners.iter().zip(bary) {
                let c = c as usize;
                weight[c] += w;
                for (s, &x) in sum[c * dim..][..dim].iter_mut().zip(d) {
                    *s += w * x;
                }
            }
        }
    }
    let min_weight = (patch * patch) as f32 / 5.0;
    let seen: Vec<usize> = (0..nv).filter(|&v| weight[v] >= min_weight).collect();
    let step = seen.len().div_ceil(samples.max(1)).max(1);
    let (geometry, _) = render_geometry(mesh);
    let mut points = Vec::new();
    let mut desc = Vec::new();
    for &v in seen.iter().step_by(step) {
        let d = &sum[v * dim..][..dim];
        let n = d.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-12);
        desc.extend(d.iter().map(|x| x / n));
        points.push(semmap_render::apply(rotation, geometry[v]));
    }
    Ok(SurfaceDescriptors { points, desc, dim })
}

/// Mutual nearest neighbours of the two descriptor sets (cosine): `(i in a, j in b, similarity)`.
pub fn surface_buddies(a: &SurfaceDescriptors, b: &SurfaceDescriptors) -> Vec<(usize, usize, f32)> {
    let (na, nb, d) = (a.points.len(), b.points.len(), a.dim);
    if na == 0 || nb == 0 || d != b.dim {
        return Vec::new();
    }
    let ma = Mat::<f32>::from_fn(na, d, |i, k| a.desc[i * d + k]);
    let mb = Mat::<f32>::from_fn(nb, d, |j, k| b.desc[j * d + k]);
    let s = &ma * mb.transpose();
    let (best_of_a, best_of_b) = nearest_both_ways(&s);
    (0..na)
        .filter(|&i| best_of_b[best_of_a[i]] == i)
        .map(|i| (i, best_of_a[i], s[(i, best_of_a[i])]))
        .collect()
}

/// How close B turned by `degrees` about y brings the buddies' two ends: the mean of
/// exp(−d² / 2σ²) over the buddies (d the distance of A's end from B's turned end, in the renders'
/// unit-box frame), in [0, 1].
pub fn heading_agreement(
    a: &SurfaceDescriptors,
    b: &SurfaceDescriptors,
    buddies: &[(usize, usize, f32)],
    degrees: f64,
    sigma: f64,
) -> f64 {
    if buddies.is_empty() {
        return 0.0;
    }
    let r = semmap_render::rot_y(degrees as f32);
    let s2 = 2.0 * sigma * sigma;
    buddies
        .iter()
        .map(|&(i, j, _)| {
            let p = a.points[i];
            let q = semmap_render::apply(&r, b.points[j]);
            let d2: f64 = (0..3).map(|k| ((p[k] - q[k]) as f64).powi(2)).sum();
            (-d2 / s2).exp()
        })
        .sum::<f64>()
        / buddies.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(points: Vec<[f32; 3]>, desc: Vec<f32>, dim: usize) -> SurfaceDescriptors {
        SurfaceDescriptors { points, desc, dim }
    }

    #[test]
    fn buddies_and_agreement_find_the_turn() {
        // Three labelled points on A; B is A turned by -90° about y (so +90° brings it back).
        let pa = vec![[0.4, 0.0, 0.0], [0.0, 0.3, 0.1], [-0.2, -0.1, 0.3]];
        let back = semmap_render::rot_y(-90.0);
        let pb: Vec<[f32; 3]> = pa.iter().map(|&p| semmap_render::apply(&back, p)).collect();
        let desc = vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        // B's descriptors in another order: buddies must follow the descriptors, not the index.
        let order = [2, 0, 1];
        let b = set(
            order.iter().map(|&i| pb[i]).collect(),
            order
                .iter()
                .flat_map(|&i| desc[i * 3..][..3].to_vec())
                .collect(),
            3,
        );
        let a = set(pa, desc, 3);
        let bud = surface_buddies(&a, &b);
        assert_eq!(bud.len(), 3);
        assert!(bud
            .iter()
            .all(|&(i, j, s)| order[j] == i && (s - 1.0).abs() < 1e-6));
        let at = |deg| heading_agreement(&a, &b, &bud, deg, 0.1);
        assert!((at(90.0) - 1.0).abs() < 1e-5, "{}", at(90.0));
        assert!(
            at(270.0) < 0.2 && at(0.0) < 0.5,
            "{} {}",
            at(270.0),
            at(0.0)
        );
    }
}
