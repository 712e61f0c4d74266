//! The interactive report page (`report.html`): both shapes side by side in WebGL with one camera,
//! A's colours and a grid through A's layout carried to B, the cones, the cut, the fuzzy matches
//! (kept and filtered), picking through the vertex tables, and report.json beside them.
//!
//! Where a shape was decimated for the stages (a large scan), both are shown as the stages saw
//! them (`shown: "stages"`), with the map's tables on those surfaces, so that the page stays a
//! few MB.
//!
//! One self-contained file: the viewer (page.html, hand-written WebGL2, no library) with the data
//! inlined as JSON whose arrays are little-endian binary in base64. What it holds, per shape (the
//! file's own vertices and faces, so that the tables index them):
//! - `positions` f32 ×3 per vertex, turned upright and to the common heading (the orientation's
//!   rotations), centred on the vertex centroid and scaled to a unit radius;
//! - `faces` u16 ×3 where the vertices fit (`index_bytes` 2), else u32 ×3; `colors` u8 ×3 per vertex (A by position, B A's through the map);
//! - `uv` u16 ×2 per face corner: the point's place in A's layout (through the map on B), over
//!   `uv_range`; 65535 where a face of B straddles A's cut (its corners' images lie on both sides);
//! - `table_face` u32 and `table_bary` f32 ×2 per vertex: its image on the other file (the third
//!   barycentric is 1 − the two);
//! - `cones` (root, a, c) and `cut` (segments, f32 ×6 each) on the surface the stages used.
//!
//! and up to [`MAX_MATCHES_SHOWN`] fuzzy matches (every k-th), f32 ×3 on each side and a kept flag.

use base64::Engine as _;
use serde_json::{json, Value};

use super::outputs::file_name;
use super::PairMap;
use crate::mesh::{FacePoint, Mesh};
use crate::param::SquareParam;

/// Fuzzy matches drawn at most (a pair has 5K–60K); every k-th is shown.
pub const MAX_MATCHES_SHOWN: usize = 4000;

const VIEWER: &str = include_str!("page.html");
const DATA_MARK: &str = "<!--SEMMAP_DATA-->";
/// The u16 of a corner without a place in A's layout.
const NO_UV: u16 = u16::MAX;

fn b64(bytes: &[u8]) -> String {
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

fn f32s(x: impl IntoIterator<Item = f32>) -> String {
    b64(&x
        .into_iter()
        .flat_map(f32::to_le_bytes)
        .collect::<Vec<u8>>())
}

fn u32s(x: impl IntoIterator<Item = u32>) -> String {
    b64(&x
        .into_iter()
        .flat_map(u32::to_le_bytes)
        .collect::<Vec<u8>>())
}

/// How a shape is shown: turned by `rotation`, then centred and scaled to unit radius.
struct Frame {
    rotation: semmap_render::Mat3,
    centre: [f64; 3],
    scale: f64,
}

impl Frame {
    fn new(m: &Mesh, rotation: semmap_render::Mat3) -> Self {
        let n = m.vertices.len().max(1) as f64;
        let mut c = [0.0; 3];
        for v in &m.vertices {
            for k in 0..3 {
                c[k] += v[k] / n;
            }
        }
        let r = m
            .vertices
            .iter()
            .map(|v| crate::mesh::dist(*v, c))
            .fold(0.0, f64::max);
        Frame {
            rotation,
            centre: c,
            scale: 1.0 / r.max(1e-12),
        }
    }

    fn apply(&self, p: [f64; 3]) -> [f32; 3] {
        let q = [0, 1, 2].map(|k| (p[k] - self.centre[k]) * self.scale);
        let r = &self.rotation;
        [0, 1, 2]
            .map(|i| (r[i][0] as f64 * q[0] + r[i][1] as f64 * q[1] + r[i][2] as f64 * q[2]) as f32)
    }
}

/// The place in the layout (not folded into the square) of a point of the stages' surface.
fn layout_uv(p: &SquareParam, fp: FacePoint) -> [f64; 2] {
    crate::mesh::correspondence::blend(p.cut.faces[fp.face as usize], fp.bary, |v| p.uv[v])
}

/// A triangle's longest side in the layout.
fn span(c: [[f64; 2]; 3]) -> f64 {
    (0..3)
        .map(|k| {
            let (p, r) = (c[k], c[(k + 1) % 3]);
            (p[0] - r[0]).hypot(p[1] - r[1])
        })
        .fold(0.0, f64::max)
}

/// Per face corner of `file`'s faces, a place in A's layout, quantized over `range`; a face whose
/// corners lie further apart than `max_span` in the layout (on both sides of A's cut) gets none.
fn corner_uvs(
    faces: &[[u32; 3]],
    uv: impl Fn(usize, usize) -> [f64; 2],
    range: ([f64; 2], [f64; 2]),
    max_span: f64,
) -> Vec<u16> {
    let (lo, hi) = range;
    let q = |x: f64, k: usize| {
        (((x - lo[k]) / (hi[k] - lo[k]).max(1e-12)).clamp(0.0, 1.0) * 65534.0).round() as u16
    };
    let mut out = Vec::with_capacity(faces.len() * 6);
    for f in 0..faces.len() {
        let c = [0, 1, 2].map(|k| uv(f, k));
        let span = span(c);
        for p in c {
            if span > max_span {
                out.extend([NO_UV, NO_UV]);
            } else {
                out.extend([q(p[0], 0), q(p[1], 1)]);
            }
        }
    }
    out
}

#[allow(clippy::too_many_arguments)]
fn shape_json(
    name: &str,
    file: &Mesh,
    stage: &Mesh,
    frame: &Frame,
    colors: &[[u8; 3]],
    (uv, uv_range): (Vec<u16>, ([f64; 2], [f64; 2])),
    table: &[FacePoint],
    cones: [u32; 3],
    cut: [&[u32]; 2],
) -> Value {
    let mut cut_xyz = Vec::new();
    for path in cut {
        for w in path.windows(2) {
            for &v in w {
                cut_xyz.extend(frame.apply(stage.vertices[v as usize]));
            }
        }
    }
    json!({
        "name": name,
        "vertices": file.vertices.len(),
        "faces_count": file.faces.len(),
        "positions": f32s(file.vertices.iter().flat_map(|&v| frame.apply(v))),
        // u16 indices where they fit (a 50K-face mesh has ~25K vertices), else u32.
        "index_bytes": if file.vertices.len() <= u16::MAX as usize { 2 } else { 4 },
        "faces": if file.vertices.len() <= u16::MAX as usize {
            b64(&file.faces.iter().flatten().flat_map(|&i| (i as u16).to_le_bytes()).collect::<Vec<u8>>())
        } else {
            u32s(file.faces.iter().flatten().copied())
        },
        "colors": b64(&colors.iter().flatten().copied().collect::<Vec<u8>>()),
        "uv": b64(&uv.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>()),
        "uv_range": [uv_range.0, uv_range.1],
        "table_face": u32s(table.iter().map(|t| t.face)),
        "table_bary": f32s(table.iter().flat_map(|t| [t.bary[1] as f32, t.bary[2] as f32])),
        "cones": cones.map(|v| frame.apply(stage.vertices[v as usize])),
        "cut": f32s(cut_xyz),
    })
}

impl PairMap {
    /// The report page's HTML: the viewer with this map's data and `report` (report.json's value).
    pub fn report_page(&self, col_a: &[[u8; 3]], col_b: &[[u8; 3]], report: &Value) -> String {
        let (rot_a, rot_b) = self.display_rotations();
        let [ra, rb] = &self.repaired;
        // A shape decimated for the stages (a scan of a million faces) would make a page of
        // ~100 MB: then both shapes are shown as the stages saw them, picking through the
        // map's tables on those surfaces (the files' tables are what a_to_b.txt holds).
        let stages = self.decimated.iter().any(Option::is_some);
        let t = &self.tables;
        let (ma, mb, ab, ba) = if stages {
            (&self.a, &self.b, &self.map.a_to_b, &self.map.b_to_a)
        } else {
            (&ra.file, &rb.file, &t.a_to_b, &t.b_to_a)
        };
        let stage_colours;
        let (col_a, col_b) = if stages {
            let (x, y) = super::outputs::transfer_colors(ma, ba);
            stage_colours = (super::outputs::to_u8(&x), super::outputs::to_u8(&y));
            (&stage_colours.0[..], &stage_colours.1[..])
        } else {
            (col_a, col_b)
        };
        let (fa, fb) = (Frame::new(ma, rot_a), Frame::new(mb, rot_b));
        let pa = &self.layout_a;
        // A's layout: its extent, and the spans of its own faces (a face of B whose images span
        // far more straddles the cut).
        let mut range = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in &pa.uv {
            for k in 0..2 {
                range.0[k] = range.0[k].min(p[k]);
                range.1[k] = range.1[k].max(p[k]);
            }
        }
        let mut spans: Vec<f64> = pa
            .cut
            .faces
            .iter()
            .map(|f| span(f.map(|v| pa.uv[v as usize])))
            .collect();
        spans.sort_by(f64::total_cmp);
        let median = spans.get(spans.len() / 2).copied().unwrap_or(0.1);
        let max_span = (10.0 * median).max(0.05);
        let uv_of_file_a =
            |fp: FacePoint| layout_uv(pa, if stages { fp } else { ra.from_file(fp) });
        let uv_a = corner_uvs(
            &ma.faces,
            |f, k| {
                let mut bary = [0.0; 3];
                bary[k] = 1.0;
                uv_of_file_a(FacePoint::new(f as u32, bary))
            },
            range,
            // A's own faces keep their place (a repaired or decimated A's corners are found by
            // closest point and may straddle the cut like B's).
            max_span,
        );
        let uv_b = corner_uvs(
            &mb.faces,
            |f, k| uv_of_file_a(ba[mb.faces[f][k] as usize]),
            range,
            max_span,
        );
        let (ca, cb) = (&self.cones.a, &self.cones.b);
        let a = shape_json(
            &file_name(&self.inputs.a),
            ma,
            &self.a,
            &fa,
            col_a,
            (uv_a, range),
            ab,
            ca.as_array(),
            [&pa.cut.path_a, &pa.cut.path_c],
        );
        let pb = &self.layout_b;
        let b = shape_json(
            &file_name(&self.inputs.b),
            mb,
            &self.b,
            &fb,
            col_b,
            (uv_b, range),
            ba,
            cb.as_array(),
            [&pb.cut.path_a, &pb.cut.path_c],
        );
        let ms = &self.matches.matches;
        let step = ms.len().div_ceil(MAX_MATCHES_SHOWN).max(1);
        let mut kept = vec![false; ms.len()];
        for &i in &self.kept_matches {
            if let Some(k) = kept.get_mut(i as usize) {
                *k = true;
            }
        }
        let shown: Vec<usize> = (0..ms.len()).step_by(step).collect();
        // A's colour by position (as a.ply's) at each match's point on A.
        let (lo, hi) = ma.bounds();
        let colour = |p: [f64; 3]| {
            [0, 1, 2].map(|k| {
                ((p[k] - lo[k]) / (hi[k] - lo[k]).max(1e-12) * 255.0).clamp(0.0, 255.0) as u8
            })
        };
        let matches = json!({
            "total": ms.len(),
            "kept_total": self.kept_matches.len(),
            "shown": shown.len(),
            "a": f32s(shown.iter().flat_map(|&i| fa.apply(ms[i].a.position(&self.a)))),
            "b": f32s(shown.iter().flat_map(|&i| fb.apply(ms[i].b.position(&self.b)))),
            "kept": b64(&shown.iter().map(|&i| kept[i] as u8).collect::<Vec<u8>>()),
            "colors": b64(&shown
                .iter()
                .flat_map(|&i| colour(ms[i].a.position(&self.a)))
                .collect::<Vec<u8>>()),
        });
        let data = json!({
            "format": "semmap report page 1",
            // "files": the files' own meshes and tables; "stages": the decimated surfaces the
            // stages ran on, with the map's tables there.
            "shown": if stages { "stages" } else { "files" },
            "file_faces": [ra.file.faces.len(), rb.file.faces.len()],
            "a": a,
            "b": b,
            "matches": matches,
            "report": report,
        });
        // Inside <script>, "</" would end the element: JSON allows "<\/" for it.
        let text = data.to_string().replace("</", "<\\/");
        VIEWER.replacen(DATA_MARK, &text, 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Corners keep their place in the layout, quantized over the range; a face whose corners lie
    /// on both sides of the cut (far apart in the layout) gets none.
    #[test]
    fn corner_uvs_quantize_and_mark_faces_across_the_cut() {
        let uv = [[-1.0, -1.0], [1.0, 1.0], [-0.9, -1.0], [-1.0, -0.9]];
        let faces = [[0, 2, 3], [0, 1, 2]];
        let q = corner_uvs(
            &faces,
            |f, k| uv[faces[f][k] as usize],
            ([-1.0; 2], [1.0; 2]),
            0.5,
        );
        assert_eq!(q.len(), 12);
        assert_eq!(&q[..2], &[0, 0]);
        let back = |x: u16| -1.0 + 2.0 * x as f64 / 65534.0;
        assert!((back(q[2]) + 0.9).abs() < 1e-4 && (back(q[3]) + 1.0).abs() < 1e-4);
        assert!(q[6..].iter().all(|&x| x == NO_UV), "{q:?}");
    }
}
