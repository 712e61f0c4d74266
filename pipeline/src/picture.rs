//! The summary picture of `semmap A B`: both shapes, upright, from a few headings, with A's colour
//! field carried to B by the map, the three cones as dots (root red, a green, c blue) and the cut
//! paths dark; a text strip with the numbers. Rendered through the G-buffer of our own ray tracer
//! (face + barycentrics per pixel), so colours are the map's, not a texture's.
//!
//! Text: the public-domain 8×8 bitmap glyphs of `font8x8`, scaled 2× (no font files to ship).

use font8x8::UnicodeFonts;
use rstar::{primitives::GeomWithData, RTree};
use semmap_render::{apply, Mat3, RenderSettings, View};

use crate::mesh::Mesh;

/// One shape's row of the picture.
pub struct Panel<'a> {
    pub mesh: &'a Mesh,
    /// Rotation that stands the shape upright (the orientation stage's).
    pub rotation: Mat3,
    /// Per-vertex colour in [0, 1].
    pub colors: &'a [[f64; 3]],
    /// Cone vertices: root, a, c.
    pub cones: [u32; 3],
    /// Cut paths as vertex sequences.
    pub cuts: Vec<&'a [u32]>,
    pub label: String,
}

const CONE_COLORS: [[f32; 3]; 3] = [[0.9, 0.1, 0.1], [0.1, 0.75, 0.1], [0.15, 0.3, 0.95]];
const GLYPH: u32 = 2; // scale of the 8-pixel glyphs

/// Why a picture could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PictureError {
    #[error("picture size {0}×{1} is not drawable")]
    Size(u32, u32),
    #[error(transparent)]
    Render(#[from] semmap_render::RenderError),
    #[error("PNG encoding: {0}")]
    Png(#[from] image::ImageError),
    /// tiny-skia's encoder (its error type is from a png crate semmap does not depend on).
    #[error("PNG encoding: {0}")]
    Encode(Box<dyn std::error::Error + Send + Sync>),
}

/// The picture as PNG bytes: one row per panel, `headings` views of `cell`² pixels each, then the
/// `footer` lines.
pub fn summary_png(
    panels: &[Panel],
    headings: usize,
    cell: u32,
    footer: &[String],
) -> Result<Vec<u8>, PictureError> {
    let line_h = 10 * GLYPH;
    let label_h = line_h + 4;
    let width = cell * headings as u32;
    let footer = wrap(footer, ((width - 8) / (8 * GLYPH)) as usize);
    let height = panels.len() as u32 * (cell + label_h) + footer.len() as u32 * line_h + 8;
    let mut img = image::RgbImage::from_pixel(width, height, image::Rgb([255, 255, 255]));
    let settings = RenderSettings {
        size: cell,
        shadows: false,
        spp: 1,
        ..Default::default()
    };
    for (row, p) in panels.iter().enumerate() {
        let y0 = row as u32 * (cell + label_h);
        text(&mut img, 4, y0 + 2, &p.label, [0, 0, 0]);
        let ren = crate::renders::renderer_rotated(p.mesh, &p.rotation, settings)?;
        // Marks in the renderer's (normalized, rotated) coordinates.
        let verts = ren.vertices();
        let mut marks = Vec::new();
        let step = 0.004f32;
        for path in &p.cuts {
            for w in path.windows(2) {
                let (a, b) = (verts[w[0] as usize], verts[w[1] as usize]);
                let len = (0..3).map(|k| (b[k] - a[k]).powi(2)).sum::<f32>().sqrt();
                let n = (len / step).ceil().max(1.0) as usize;
                for i in 0..=n {
                    let t = i as f32 / n as f32;
                    marks.push(GeomWithData::new(
                        [0, 1, 2].map(|k| a[k] + t * (b[k] - a[k])),
                        3u8,
                    ));
                }
            }
        }
        for (k, &c) in p.cones.iter().enumerate() {
            marks.push(GeomWithData::new(verts[c as usize], k as u8));
        }
        let tree = RTree::bulk_load(marks);
        for h in 0..headings {
            let view = View::from_angles(360.0 * h as f32 / headings as f32 + 30.0, -15.0);
            let g = ren.gbuffer(&view);
            let x0 = h as u32 * cell;
            for py in 0..cell {
                for px in 0..cell {
                    let i = (py * cell + px) as usize;
                    let f = g.face[i];
                    if f == u32::MAX || f as usize >= p.mesh.faces.len() {
                        continue;
                    }
                    let face = p.mesh.faces[f as usize];
                    let b = g.bary[i];
                    let mut c = [0.0f32; 3];
                    let mut q = [0.0f32; 3];
                    for (k, &v) in face.iter().enumerate() {
                        for d in 0..3 {
                            c[d] += b[k] * p.colors[v as usize][d] as f32;
                            q[d] += b[k] * verts[v as usize][d];
                        }
                    }
                    if let Some(m) = tree.nearest_neighbor(q) {
                        let d2: f32 = (0..3).map(|k| (m.geom()[k] - q[k]).powi(2)).sum();
                        if m.data < 3 && d2 < 0.045f32.powi(2) {
                            c = if d2 < 0.035f32.powi(2) {
                                CONE_COLORS[m.data as usize]
                            } else {
                                [0.0; 3]
                            };
                        } else if m.data == 3 && d2 < 0.006f32.powi(2) {
                            c = [0.1, 0.1, 0.1];
                        }
                    }
                    // Headlight shading from the world-space normal.
                    let n = apply(&view.rotation, g.normal[i]);
                    let shade = 0.45 + 0.55 * n[2].abs();
                    let px_rgb = c.map(|x| ((x * shade).clamp(0.0, 1.0) * 255.0).round() as u8);
                    img.put_pixel(x0 + px, y0 + label_h + py, image::Rgb(px_rgb));
                }
            }
        }
    }
    let fy = panels.len() as u32 * (cell + label_h) + 4;
    for (k, l) in footer.iter().enumerate() {
        text(&mut img, 4, fy + k as u32 * line_h, l, [0, 0, 0]);
    }
    let mut out = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)?;
    Ok(out)
}

/// Lines broken at spaces to at most `cols` characters (longer words are cut).
fn wrap(lines: &[String], cols: usize) -> Vec<String> {
    let mut out = Vec::new();
    for l in lines {
        let mut cur = String::new();
        for w in l.split(' ') {
            if !cur.is_empty() && cur.chars().count() + 1 + w.chars().count() > cols {
                out.push(std::mem::take(&mut cur));
                cur.push_str("  ");
            } else if !cur.is_empty() {
                cur.push(' ');
            }
            cur.push_str(w);
        }
        out.push(cur);
    }
    out
}

/// Draw `s` with its top-left corner at (x, y); characters without a glyph become '?'; clipped.
fn text(img: &mut image::RgbImage, x: u32, y: u32, s: &str, rgb: [u8; 3]) {
    text_scaled(img, x, y, s, rgb, GLYPH);
}

/// [`text`] at the glyphs' own 8 pixels (labels of small pictures).
pub(crate) fn text_small(img: &mut image::RgbImage, x: u32, y: u32, s: &str, rgb: [u8; 3]) {
    text_scaled(img, x, y, s, rgb, 1);
}

fn text_scaled(img: &mut image::RgbImage, x: u32, y: u32, s: &str, rgb: [u8; 3], scale: u32) {
    let (w, h) = img.dimensions();
    for (i, ch) in s.chars().enumerate() {
        let glyph = font8x8::BASIC_FONTS
            .get(ch)
            .or_else(|| font8x8::LATIN_FONTS.get(ch))
            .or_else(|| font8x8::GREEK_FONTS.get(ch))
            .or_else(|| font8x8::BASIC_FONTS.get('?'))
            .unwrap_or([0; 8]);
        let gx = x + i as u32 * 8 * scale;
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits & (1 << col) != 0 {
                    for dy in 0..scale {
                        for dx in 0..scale {
                            let (px, py) = (gx + col * scale + dx, y + row as u32 * scale + dy);
                            if px < w && py < h {
                                img.put_pixel(px, py, image::Rgb(rgb));
                            }
                        }
                    }
                }
            }
        }
    }
}
