//! Pictures of square layouts (tiny-skia): triangles shaded by their distortion, the paired boundary
//! sides coloured (the two sides of the cut to `a` in red, to `c` in blue), the cones as dots.

use tiny_skia::{Color, FillRule, Paint, PathBuilder, Pixmap, Stroke, Transform};

use super::square::{triangle_energies, Uv, CORNERS};
use super::SquareParam;
use crate::mesh::Mesh;
use crate::picture::PictureError;

fn to_px(p: Uv, size: f32, x0: f32) -> (f32, f32) {
    let m = 0.04 * size;
    let s = (size - 2.0 * m) / 2.0;
    (
        x0 + m + (p[0] as f32 + 1.0) * s,
        m + (1.0 - p[1] as f32) * s,
    )
}

/// The polyline through `points` (UVs) in pixels, closed when asked.
fn polyline(
    points: impl IntoIterator<Item = Uv>,
    close: bool,
    size: f32,
    x0: f32,
) -> Option<tiny_skia::Path> {
    let mut pb = PathBuilder::new();
    for (k, p) in points.into_iter().enumerate() {
        let (x, y) = to_px(p, size, x0);
        if k == 0 {
            pb.move_to(x, y)
        } else {
            pb.line_to(x, y)
        }
    }
    if close {
        pb.close();
    }
    pb.finish()
}

/// One UV triangle filled by its distortion `ratio` (its energy over the least: 1 → white, ≥ 10 →
/// full red) and outlined thinly; a triangle under a hundredth of a pixel is skipped (it does not
/// show, and tiny-skia warns on each).
fn shaded_triangle(
    pix: &mut Pixmap,
    paint: &mut Paint,
    ratio: f64,
    uv: [Uv; 3],
    size: f32,
    x0: f32,
) {
    let t = (ratio.ln() / 10f64.ln()).clamp(0.0, 1.0) as f32;
    paint.set_color(
        Color::from_rgba(1.0, 1.0 - 0.8 * t, 1.0 - 0.8 * t, 1.0).unwrap_or(Color::WHITE),
    );
    let [a, b, c] = uv.map(|q| to_px(q, size, x0));
    if ((b.0 - a.0) * (c.1 - a.1) - (c.0 - a.0) * (b.1 - a.1)).abs() < 0.02 {
        return;
    }
    if let Some(path) = polyline(uv, true, size, x0) {
        pix.fill_path(&path, paint, FillRule::Winding, Transform::identity(), None);
        paint.set_color_rgba8(90, 90, 90, 60);
        let thin = Stroke {
            width: 0.4,
            ..Default::default()
        };
        pix.stroke_path(&path, paint, &thin, Transform::identity(), None);
    }
}

/// Draw one layout into `pix` at horizontal offset `x0`, in a `size`² square.
/// An orbifold layout is drawn through its cover of the square (turned copies of its triangles) and
/// its boundary under each of the cover's turns, with the square outlined.
fn draw_layout(pix: &mut Pixmap, mesh: &Mesh, p: &SquareParam, size: f32, x0: f32) {
    let energies = triangle_energies(mesh, &p.cut, &p.uv);
    let mut paint = Paint {
        anti_alias: true,
        ..Default::default()
    };
    for (t, face) in p.cover.faces.iter().enumerate() {
        // Symmetric Dirichlet 4 (isometric) → white; ≥ 40 → full red.
        let f = p.cover.face[t] as usize;
        shaded_triangle(
            pix,
            &mut paint,
            energies[f] / 4.0,
            face.map(|v| p.cover.uv[v as usize]),
            size,
            x0,
        );
    }
    let b = &p.cut.boundary;
    let side_colour = [(200, 30, 30), (200, 30, 30), (30, 60, 200), (30, 60, 200)];
    if p.orbifold {
        paint.set_color_rgba8(60, 60, 60, 255);
        if let Some(path) = polyline(CORNERS, true, size, x0) {
            pix.stroke_path(
                &path,
                &paint,
                &Stroke {
                    width: 1.0,
                    ..Default::default()
                },
                Transform::identity(),
                None,
            );
        }
    }
    for (turn, side) in p
        .cover
        .turns
        .iter()
        .flat_map(|g| (0..4).map(move |side| (g, side)))
    {
        let (s, e) = (
            p.cut.corners[side],
            if side == 3 {
                b.len()
            } else {
                p.cut.corners[side + 1]
            },
        );
        let (r, g, bl) = side_colour[side];
        paint.set_color_rgba8(r, g, bl, 255);
        let points = (s..=e).map(|i| turn.apply(p.uv[b[i % b.len()] as usize]));
        if let Some(path) = polyline(points, false, size, x0) {
            pix.stroke_path(
                &path,
                &paint,
                &Stroke {
                    width: 3.0,
                    ..Default::default()
                },
                Transform::identity(),
                None,
            );
        }
    }
    for (corner, (r, g, bl)) in [
        (0usize, (20, 160, 40)),
        (1, (200, 30, 30)),
        (2, (20, 160, 40)),
        (3, (30, 60, 200)),
    ] {
        let (x, y) = to_px(p.uv[b[p.cut.corners[corner]] as usize], size, x0);
        paint.set_color_rgba8(r, g, bl, 255);
        if let Some(c) = PathBuilder::from_circle(x, y, 0.012 * size) {
            pix.fill_path(&c, &paint, FillRule::Winding, Transform::identity(), None);
        }
    }
}

/// A PNG with the layouts side by side (`size` pixels each; each drawn into its own panel, which
/// clips what an orbifold cover has past the square's margin).
pub fn layouts_png(items: &[(&Mesh, &SquareParam)], size: u32) -> Result<Vec<u8>, PictureError> {
    let width = size * items.len() as u32;
    let mut pix = Pixmap::new(width, size).ok_or(PictureError::Size(width, size))?;
    for (i, (m, p)) in items.iter().enumerate() {
        let mut panel = Pixmap::new(size, size).ok_or(PictureError::Size(size, size))?;
        panel.fill(Color::from_rgba8(245, 245, 245, 255));
        draw_layout(&mut panel, m, p, size as f32, 0.0);
        pix.draw_pixmap(
            (i as u32 * size) as i32,
            0,
            panel.as_ref(),
            &tiny_skia::PixmapPaint::default(),
            Transform::identity(),
            None,
        );
    }
    pix.encode_png()
        .map_err(|e| PictureError::Encode(Box::new(e)))
}

/// A free-boundary layout (`semmap param`) as a PNG, fitted to `size`²: triangles shaded by the
/// distortion the layout minimised (its least value white, ten times that full red), the boundary
/// in black.
pub fn disk_png(mesh: &Mesh, p: &super::DiskParam, size: u32) -> Result<Vec<u8>, PictureError> {
    let mut pix = Pixmap::new(size, size).ok_or(PictureError::Size(size, size))?;
    pix.fill(Color::from_rgba8(245, 245, 245, 255));
    let (lo, hi) = p.uv.iter().fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), q| {
            (
                [lo[0].min(q[0]), lo[1].min(q[1])],
                [hi[0].max(q[0]), hi[1].max(q[1])],
            )
        },
    );
    let span = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-300);
    let centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
    // Into the [−1, 1]² frame `to_px` draws.
    let fit = |q: Uv| {
        [
            2.0 * (q[0] - centre[0]) / span,
            2.0 * (q[1] - centre[1]) / span,
        ]
    };
    let (energies, least) = p.triangle_distortion(mesh);
    let size_f = size as f32;
    let mut paint = Paint {
        anti_alias: true,
        ..Default::default()
    };
    for (f, face) in p.cut.faces.iter().enumerate() {
        let corners = face.map(|v| fit(p.uv[v as usize]));
        shaded_triangle(
            &mut pix,
            &mut paint,
            energies[f] / least,
            corners,
            size_f,
            0.0,
        );
    }
    paint.set_color_rgba8(20, 20, 20, 255);
    let boundary = p.cut.boundary.iter().map(|&v| fit(p.uv[v as usize]));
    if let Some(path) = polyline(boundary, true, size_f, 0.0) {
        let thick = Stroke {
            width: 1.5,
            ..Default::default()
        };
        pix.stroke_path(&path, &paint, &thick, Transform::identity(), None);
    }
    pix.encode_png()
        .map_err(|e| PictureError::Encode(Box::new(e)))
}
