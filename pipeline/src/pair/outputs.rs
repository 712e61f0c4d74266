//! Writing a pair's outputs (FORMATS.md): the tables both ways, the matches, the coloured meshes
//! (PLY and glb), the pictures, the saved map h, the report page, and report.json last.

use std::path::Path;

use super::{PairError, PairMap};
use crate::mesh::{self, Mesh};

/// Colours of A by position (its bounding box as RGB), and B's carried through `b_to_a`.
pub fn transfer_colors(
    a: &Mesh,
    b_to_a: &[crate::mesh::FacePoint],
) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
    let (lo, hi) = a.bounds();
    let col_a: Vec<[f64; 3]> = a
        .vertices
        .iter()
        .map(|v| [0, 1, 2].map(|k| (v[k] - lo[k]) / (hi[k] - lo[k]).max(1e-12)))
        .collect();
    let col_b = b_to_a.iter().map(|im| im.blend(a, |v| col_a[v])).collect();
    (col_a, col_b)
}

pub(super) fn to_u8(c: &[[f64; 3]]) -> Vec<[u8; 3]> {
    c.iter()
        .map(|x| x.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8))
        .collect()
}

pub(super) fn file_name(x: &Path) -> String {
    x.file_name()
        .map_or(x.display().to_string(), |n| n.to_string_lossy().to_string())
}

impl PairMap {
    /// Write every output into `dir` (created if need be), each file atomically, report.json last.
    pub fn write(&mut self, dir: &Path) -> Result<(), PairError> {
        let t = std::time::Instant::now();
        std::fs::create_dir_all(dir).map_err(|e| PairError::File {
            path: dir.to_path_buf(),
            msg: format!("cannot create the output folder: {e}"),
        })?;
        let (a, b, tables) = (&self.a, &self.b, &self.tables);
        let [ra, rb] = &self.repaired;
        // Every file written indexes the input files' own vertices and faces.
        let matches = super::matches_to_files(&self.matches.matches, ra, rb);
        crate::mesh::correspondence::save(&dir.join("matches.bin"), &matches)?;
        crate::metrics::write_table(&dir.join("a_to_b.txt"), &tables.a_to_b)?;
        crate::metrics::write_table(&dir.join("b_to_a.txt"), &tables.b_to_a)?;
        let (file_a, file_b) = (&ra.file, &rb.file);
        let (fcol_a, fcol_b) = transfer_colors(file_a, &tables.b_to_a);
        let (u8_a, u8_b) = (to_u8(&fcol_a), to_u8(&fcol_b));
        mesh::save_ply(&dir.join("a.ply"), file_a, Some(&u8_a))?;
        mesh::save_ply(&dir.join("b.ply"), file_b, Some(&u8_b))?;
        mesh::save_glb(&dir.join("a.glb"), file_a, Some(&u8_a))?;
        mesh::save_glb(&dir.join("b.glb"), file_b, Some(&u8_b))?;
        // The pictures show the surfaces mapped (repaired, with their cuts).
        let (col_a, col_b) = if ra.changed() || rb.changed() {
            transfer_colors(a, &self.map.b_to_a)
        } else {
            (fcol_a, fcol_b)
        };
        super::SavedMap::of(self).save(dir, &self.h)?;
        let png = crate::param::draw::layouts_png(&[(a, &self.layout_a), (b, &self.layout_b)], 768)
            .map_err(|source| PairError::Picture {
                what: "layout picture",
                source,
            })?;
        mesh::write_atomic(&dir.join("layouts.png"), &png)?;
        let png = self.summary_png(&col_a, &col_b)?;
        mesh::write_atomic(&dir.join("summary.png"), &png)?;
        self.write_masks(dir, [false, false])?;
        self.report
            .seconds
            .insert("write".to_string(), t.elapsed().as_secs_f64());
        self.report.seconds_total = self.started.elapsed().as_secs_f64();
        self.report.peak_rss_mib = super::report::peak_rss_mib();
        let page = self.report_page(&u8_a, &u8_b, &serde_json::to_value(&self.report)?);
        mesh::write_atomic(&dir.join("report.html"), page.as_bytes())?;
        mesh::write_atomic(
            &dir.join("report.json"),
            serde_json::to_string_pretty(&self.report)?.as_bytes(),
        )?;
        Ok(())
    }

    /// The masks of repaired shapes (docs/FILES.md): `a_real.txt` (per vertex of A's file: 1 real
    /// surface, 0 dropped by repair and mapped as its nearest kept vertex) and `b_to_a_in_hole.txt`
    /// (per vertex of B: 1 when its image fell into a hole of A that repair closed), and the same
    /// for B. Written for a shape that repair changed, or where `force` says.
    pub fn write_masks(&self, dir: &Path, force: [bool; 2]) -> Result<(), PairError> {
        let lines = |bits: &[bool]| -> String {
            bits.iter()
                .map(|&b| if b { "1\n" } else { "0\n" })
                .collect()
        };
        let t = &self.tables;
        for (k, (name, in_hole, other)) in [
            ("a_real.txt", &t.b_to_a_in_hole, "b_to_a_in_hole.txt"),
            ("b_real.txt", &t.a_to_b_in_hole, "a_to_b_in_hole.txt"),
        ]
        .into_iter()
        .enumerate()
        {
            let r = &self.repaired[k];
            if r.changed() || force[k] {
                mesh::write_atomic(&dir.join(name), lines(&r.kept).as_bytes())?;
                mesh::write_atomic(&dir.join(other), lines(in_hole).as_bytes())?;
            }
        }
        Ok(())
    }

    /// The rotations that stand A and B upright and turn B to A's heading (the orientation
    /// stage's; none without it), as the pictures and the report page show them.
    pub(super) fn display_rotations(&self) -> (semmap_render::Mat3, semmap_render::Mat3) {
        self.matches
            .orientation
            .as_ref()
            .map_or((semmap_render::IDENTITY, semmap_render::IDENTITY), |o| {
                (o.rotation_a, o.rotation_b)
            })
    }

    /// Both shapes upright from four headings, A's colours on B, cones and cut, numbers below.
    fn summary_png(&self, col_a: &[[f64; 3]], col_b: &[[f64; 3]]) -> Result<Vec<u8>, PairError> {
        let (rot_a, rot_b) = self.display_rotations();
        let up = |k: usize| {
            self.matches
                .orientation
                .as_ref()
                .map_or(crate::mesh::UpAxis::PosY, |o| {
                    if k == 0 {
                        o.up_a
                    } else {
                        o.up_b
                    }
                })
        };
        let (pa, pb) = (&self.layout_a, &self.layout_b);
        let panels = [
            crate::picture::Panel {
                mesh: &self.a,
                rotation: rot_a,
                colors: col_a,
                cones: self.cones.a.as_array(),
                cuts: vec![&pa.cut.path_a, &pa.cut.path_c],
                label: format!(
                    "A {} (up {}): colours by position",
                    file_name(&self.inputs.a),
                    up(0)
                ),
            },
            crate::picture::Panel {
                mesh: &self.b,
                rotation: rot_b,
                colors: col_b,
                cones: self.cones.b.as_array(),
                cuts: vec![&pb.cut.path_a, &pb.cut.path_c],
                label: format!(
                    "B {} (up {}): A's colours through the map",
                    file_name(&self.inputs.b),
                    up(1)
                ),
            },
        ];
        let rep = &self.report;
        let r = &self.map;
        let footer = vec![
            format!(
                "times: matches {:.1}s ({}), cones {:.1}s, cut+layout {:.1}s, map {:.1}s",
                rep.secs("matches"),
                match rep.cache.matches {
                    crate::cache::Outcome::Hit => "cached",
                    _ => "computed",
                },
                rep.secs("cones"),
                rep.secs("cut_and_layout"),
                rep.secs("map")
            ),
            format!(
                "{} fuzzy matches, {} kept; Inv {:.2}%, Bij {:.4}{}",
                self.matches.matches.len(),
                r.training.matches_kept,
                r.inv_percent,
                r.bij,
                rep.metrics
                    .acc_x100
                    .as_ref()
                    .map_or(String::new(), |x| format!(
                        "; Acc {:.1} (x100/sqrt area)",
                        x.mean
                    ))
            ),
            "dots: cones (red root, green a, blue c); dark lines: the cut".to_string(),
        ];
        crate::picture::summary_png(&panels, 4, 256, &footer).map_err(|source| PairError::Picture {
            what: "summary picture",
            source,
        })
    }
}
