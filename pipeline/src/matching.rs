//! The matching stage: both shapes oriented ([`crate::orient`]), rendered from the matching views,
//! ViT descriptors matched across every view pair and lifted through the G-buffers onto the input
//! meshes: fuzzy matches ([`Correspondence`]s, thesis §4.3).

use semmap_onnx::{PatchFeatures, Purpose, Vit};
use semmap_render::{RenderedView, View};

use crate::features::{features, iou, lift_patch, match_patches, pair_settings, pca_foreground};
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
    progress: impl FnMut(&str, usize, usize),
) -> Result<MatchSet, MatchError> {
    fuzzy_matches_shared(vit, None, a, b, s, up, None, progress)
}

/// [`fuzzy_matches`], the matching views through `match_vit` where it is given (e.g. an int8 copy
/// of `vit`; the orientation search stays with `vit`), A's matching-view records through
/// `store_a` ([`matches_oriented`]).
#[allow(clippy::too_many_arguments)]
pub fn fuzzy_matches_shared(
    vit: &mut Vit,
    match_vit: Option<&mut Vit>,
    a: &Mesh,
    b: &Mesh,
    s: &MatchSettings,
    up: &UpChoice,
    store_a: Option<&dyn ViewStore>,
    mut progress: impl FnMut(&str, usize, usize),
) -> Result<MatchSet, MatchError> {
    vit.check_size(s.align_size as usize)?;
    match_vit
        .as_deref()
        .unwrap_or(vit)
        .check_size(s.render.size as usize)?;
    // The copies that are oriented and rendered: same faces, so what is lifted names the shapes'
    // own surfaces.
    let (a, b) = (smoothed(a, s.smooth[0]), smoothed(b, s.smooth[1]));
    let (a, b) = (a.as_ref(), b.as_ref());
    let (alignment, orientation, rot_a, rot_b) = if s.skip_alignment {
        let (up, _) = up.resolve(a, b);
        let rot_b = semmap_render::matmul(&semmap_render::rot_y(s.turn_b), &fixed_up(&up.b)?);
        (None, None, fixed_up(&up.a)?, rot_b)
    } else {
        let o = orient(vit, a, b, s, up)?;
        (
            Some(o.alignment.clone()),
            Some(o.clone()),
            o.rotation_a,
            o.rotation_b,
        )
    };
    let match_vit = match_vit.unwrap_or(vit);
    let (matches, foreground_iou) =
        matches_oriented(match_vit, a, b, s, &rot_a, &rot_b, store_a, &mut progress)?;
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
#[allow(clippy::too_many_arguments)]
pub fn fuzzy_matches_turned(
    vit: &mut Vit,
    a: &Mesh,
    b: &Mesh,
    s: &MatchSettings,
    up: &UpChoice,
    turn_b: &[[f64; 3]; 3],
    store_a: Option<&dyn ViewStore>,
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
        matches_oriented(vit, &a, &b, s, &rot_a, &rot_b, store_a, &mut progress)?;
    Ok(MatchSet {
        matches,
        alignment: None,
        orientation: None,
        foreground_iou,
        views: semmap_render::matching_views(s.views.0, s.views.1).len(),
    })
}

/// All the matching stage needs of one render of one shape: the ViT's patch descriptors and the
/// surface point under each patch centre (G-buffer; `None` off the shape). What depends on that
/// shape alone, so a batch keeps A's records and shares them across pairs ([`ViewStore`]).
#[derive(Clone, Debug, PartialEq)]
pub struct ViewRecord {
    pub features: PatchFeatures,
    pub lifted: Vec<Option<FacePoint>>,
}

/// Where one shape's [`ViewRecord`]s are kept between pairs, in chunks of the view list (one ONNX
/// run each). `what` names everything the records depend on besides the shape and the model (the
/// rotation, render settings, view set, chunking, smoothing), and the store adds those two.
pub trait ViewStore {
    /// The records of chunk `chunk` of the views `what` describes, when stored intact.
    fn get(&self, what: &str, chunk: usize) -> Option<Vec<ViewRecord>>;
    /// Keep them (a store may decline; a failed write only costs the saving).
    fn put(&self, what: &str, chunk: usize, records: &[ViewRecord]);
}

const RECORD_MAGIC: &[u8; 8] = b"SMVIEWS2";

impl ViewRecord {
    /// Which patches the shape covers (the G-buffer foreground).
    pub fn covered(&self) -> Vec<bool> {
        self.lifted.iter().map(Option::is_some).collect()
    }

    /// Little-endian bytes of `records` (read back by [`ViewRecord::decode`]).
    pub fn encode(records: &[ViewRecord]) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(RECORD_MAGIC);
        b.extend_from_slice(&(records.len() as u32).to_le_bytes());
        for r in records {
            let f = &r.features;
            for x in [f.grid, f.dim, usize::from(f.saliency.is_some())] {
                b.extend_from_slice(&(x as u32).to_le_bytes());
            }
            f.desc
                .iter()
                .for_each(|x| b.extend_from_slice(&x.to_le_bytes()));
            if let Some(sal) = &f.saliency {
                sal.iter()
                    .for_each(|x| b.extend_from_slice(&x.to_le_bytes()));
            }
            for l in &r.lifted {
                match l {
                    None => b.extend_from_slice(&u32::MAX.to_le_bytes()),
                    Some(p) => {
                        b.extend_from_slice(&p.face.to_le_bytes());
                        p.bary
                            .iter()
                            .for_each(|x| b.extend_from_slice(&x.to_le_bytes()));
                    }
                }
            }
        }
        b
    }

    /// Records from [`ViewRecord::encode`]'s bytes; `None` for anything else (a foreign or
    /// truncated payload, sizes that do not add up).
    pub fn decode(bytes: &[u8]) -> Option<Vec<ViewRecord>> {
        struct R<'a>(&'a [u8]);
        impl R<'_> {
            fn take(&mut self, n: usize) -> Option<&[u8]> {
                if self.0.len() < n {
                    return None;
                }
                let (x, rest) = self.0.split_at(n);
                self.0 = rest;
                Some(x)
            }
            fn u32(&mut self) -> Option<u32> {
                Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
            }
            fn f32s(&mut self, n: usize) -> Option<Vec<f32>> {
                let x = self.take(n.checked_mul(4)?)?;
                Some(
                    x.chunks_exact(4)
                        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                        .collect(),
                )
            }
        }
        let mut r = R(bytes);
        if r.take(8)? != RECORD_MAGIC {
            return None;
        }
        let n = r.u32()? as usize;
        let mut out = Vec::with_capacity(n.min(4096));
        for _ in 0..n {
            let (grid, dim, sal) = (r.u32()? as usize, r.u32()? as usize, r.u32()?);
            let np = grid.checked_mul(grid)?;
            let desc = r.f32s(np.checked_mul(dim)?)?;
            let saliency = match sal {
                0 => None,
                1 => Some(r.f32s(np)?),
                _ => return None,
            };
            let mut lifted = Vec::with_capacity(np);
            for _ in 0..np {
                let face = r.u32()?;
                lifted.push(if face == u32::MAX {
                    None
                } else {
                    let mut bary = [0.0f64; 3];
                    for x in &mut bary {
                        *x = f64::from_le_bytes(r.take(8)?.try_into().ok()?);
                    }
                    Some(FacePoint { face, bary })
                });
            }
            out.push(ViewRecord {
                features: PatchFeatures {
                    grid,
                    dim,
                    desc,
                    saliency,
                },
                lifted,
            });
        }
        r.0.is_empty().then_some(out)
    }
}

/// The records of `views` rendered by `ren`, their images through the ViT in one run.
fn records(
    vit: &mut Vit,
    ren: &semmap_render::Renderer,
    views: &[View],
    scratch: &mut semmap_render::Scratch,
) -> Result<Vec<ViewRecord>, MatchError> {
    let p = vit.spec().patch_size;
    let rendered: Vec<RenderedView> = views.iter().map(|v| ren.render_with(v, scratch)).collect();
    let refs: Vec<&RenderedView> = rendered.iter().collect();
    let f = features(vit, &refs, Purpose::Matching, refs.len())?;
    Ok(rendered
        .iter()
        .zip(f)
        .map(|(v, features)| {
            let g = features.grid;
            ViewRecord {
                lifted: (0..g * g)
                    .map(|i| lift_patch(&v.gbuffer, i, g, p))
                    .collect(),
                features,
            }
        })
        .collect())
}

/// Render both shapes turned by `rot_a` and `rot_b` (row-major rotations applied before the
/// matching views) from the matching views of `s`, match every view pair and lift the matches onto
/// the meshes; also the mean IoU of the PCA foreground against the G-buffer coverage. What
/// [`fuzzy_matches`] runs after the orientation, and what a heading hypothesis is tested with.
/// A's records come from `store_a` where it has them (and go into it where not); the result is the
/// same either way.
#[allow(clippy::too_many_arguments)]
pub fn matches_oriented(
    vit: &mut Vit,
    a: &Mesh,
    b: &Mesh,
    s: &MatchSettings,
    rot_a: &semmap_render::Mat3,
    rot_b: &semmap_render::Mat3,
    store_a: Option<&dyn ViewStore>,
    mut progress: impl FnMut(&str, usize, usize),
) -> Result<(Vec<Correspondence>, f64), MatchError> {
    vit.check_size(s.render.size as usize)?;
    let rs = pair_settings(a, b, s.render, true)?;
    let (ra, rb) = (
        renderer_rotated(a, rot_a, rs)?,
        renderer_rotated(b, rot_b, rs)?,
    );
    let views: Vec<View> = semmap_render::matching_views(s.views.0, s.views.1);
    let n = views.len();
    let mut matches = Vec::new();
    let mut iou_sum = 0.0;
    let mut scratch = semmap_render::Scratch::default();
    // Each shape's views go through the ViT `2·batch` images a run, A's apart from B's so that
    // A's records do not depend on B (and can be shared).
    let per_run = 2 * s.batch.max(1);
    let what = format!(
        "matching views {:?} of {n}, rotation {rot_a:?}, render {rs:?}, {per_run} a run, smoothed {}",
        s.views, s.smooth[0]
    );
    for (c, chunk) in views.chunks(per_run).enumerate() {
        let xa = match store_a.and_then(|st| st.get(&what, c)) {
            Some(r) if r.len() == chunk.len() => r,
            _ => {
                let r = records(vit, &ra, chunk, &mut scratch)?;
                if let Some(st) = store_a {
                    st.put(&what, c, &r);
                }
                r
            }
        };
        let xb = records(vit, &rb, chunk, &mut scratch)?;
        for (t, (va, vb)) in xa.iter().zip(&xb).enumerate() {
            let k = c * per_run + t;
            let (fa, fb) = (&va.features, &vb.features);
            let (ga, gb) = (va.covered(), vb.covered());
            let (ma, mb) = if s.gbuffer_mask {
                (ga.clone(), gb.clone())
            } else {
                pca_foreground(fa, fb, s.saliency_threshold)
            };
            iou_sum += 0.5 * (iou(&ma, &ga) + iou(&mb, &gb));
            for (i, j, sim) in match_patches(fa, fb, &ma, &mb).pairs {
                if let (Some(pa), Some(pb)) = (va.lifted[i], vb.lifted[j]) {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn view_records_round_trip_and_refuse_foreign_bytes() {
        let rec = |sal: bool| ViewRecord {
            features: PatchFeatures {
                grid: 2,
                dim: 3,
                desc: (0..12).map(|i| i as f32 * 0.25 - 1.0).collect(),
                saliency: sal.then(|| vec![0.0, 0.5, 1.0, 0.25]),
            },
            lifted: vec![
                Some(FacePoint::new(7, [0.2, 0.3, 0.5])),
                None,
                Some(FacePoint::new(0, [1.0, 0.0, 0.0])),
                Some(FacePoint::new(u32::MAX - 1, [0.1, 0.1, 0.8])),
            ],
        };
        let records = vec![rec(true), rec(false)];
        let bytes = ViewRecord::encode(&records);
        assert_eq!(ViewRecord::decode(&bytes), Some(records));
        for cut in [0, 7, 12, bytes.len() / 2, bytes.len() - 1] {
            assert_eq!(ViewRecord::decode(&bytes[..cut]), None, "cut at {cut}");
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert_eq!(ViewRecord::decode(&longer), None);
        let mut foreign = bytes;
        foreign[0] = b'X';
        assert_eq!(ViewRecord::decode(&foreign), None);
    }
}
