//! The render stage: a validated mesh → normalized copy → multiview renders with G-buffers, and
//! writing them as PNGs for inspection.

use std::path::Path;

use semmap_render::{RenderSettings, RenderedView, Renderer, View, NO_FACE};

use crate::mesh::io::write_atomic;
use crate::mesh::{Mesh, MeshError, Normalization};

/// The mesh as the renderer sees it: centred unit bounding box, `f32` vertices, input face order.
pub fn render_geometry(mesh: &Mesh) -> (Vec<[f32; 3]>, Normalization) {
    let mut m = mesh.clone();
    let t = m.normalize_unit_box();
    (m.vertices_f32(), t)
}

/// Build a renderer for `mesh` (normalized to the unit box).
pub fn renderer(
    mesh: &Mesh,
    settings: RenderSettings,
) -> Result<Renderer, semmap_render::RenderError> {
    renderer_rotated(mesh, &semmap_render::IDENTITY, settings)
}

/// Build a renderer for `mesh` normalized to the unit box, then rotated by `rotation` about the origin.
pub fn renderer_rotated(
    mesh: &Mesh,
    rotation: &semmap_render::Mat3,
    settings: RenderSettings,
) -> Result<Renderer, semmap_render::RenderError> {
    let (v, _) = render_geometry(mesh);
    let v: Vec<[f32; 3]> = v
        .iter()
        .map(|&p| semmap_render::apply(rotation, p))
        .collect();
    Renderer::new(&v, &mesh.faces, settings)
}

fn png(size: u32, rgb: &[[u8; 3]]) -> Result<Vec<u8>, image::ImageError> {
    let flat: Vec<u8> = rgb.iter().flatten().copied().collect();
    let img = image::RgbImage::from_raw(size, size, flat).expect("buffer matches size");
    let mut out = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)?;
    Ok(out)
}

/// A false-colour picture of the G-buffer's face ids (background black).
pub fn face_id_colors(v: &RenderedView) -> Vec<[u8; 3]> {
    v.gbuffer
        .face
        .iter()
        .map(|&f| {
            if f == NO_FACE {
                [0, 0, 0]
            } else {
                let h = f.wrapping_mul(2654435761);
                [
                    (h >> 24) as u8 | 0x30,
                    (h >> 16) as u8 | 0x30,
                    (h >> 8) as u8 | 0x30,
                ]
            }
        })
        .collect()
}

/// File stem of view `i`.
pub fn view_name(i: usize, v: &View) -> String {
    format!("view_{i:03}_phi{:03.0}_theta{:+03.0}", v.phi, v.theta)
}

/// Write `views` as `DIR/<view>.png` (and `DIR/<view>_faces.png` when `gbuffer_png`), each file atomically.
pub fn write_views(dir: &Path, views: &[RenderedView], gbuffer_png: bool) -> Result<(), MeshError> {
    std::fs::create_dir_all(dir).map_err(|source| MeshError::Write {
        path: dir.to_path_buf(),
        source,
    })?;
    for (i, v) in views.iter().enumerate() {
        let name = view_name(i, &v.view);
        let size = v.gbuffer.size;
        let enc = |p: &Path, e: image::ImageError| MeshError::Write {
            path: p.to_path_buf(),
            source: std::io::Error::other(e.to_string()),
        };
        let p = dir.join(format!("{name}.png"));
        write_atomic(&p, &png(size, &v.rgb).map_err(|e| enc(&p, e))?)?;
        if gbuffer_png {
            let q = dir.join(format!("{name}_faces.png"));
            write_atomic(&q, &png(size, &face_id_colors(v)).map_err(|e| enc(&q, e))?)?;
        }
    }
    Ok(())
}
