//! Patches to surface points through the G-buffer (face id + barycentrics per pixel).

use semmap_render::GBuffer;

use crate::mesh::FacePoint;

/// Centre pixel of patch `i` → the surface point under it.
pub fn lift_patch(g: &GBuffer, i: usize, grid: usize, patch: usize) -> Option<FacePoint> {
    let (px, py) = (
        (i % grid) * patch + patch / 2,
        (i / grid) * patch + patch / 2,
    );
    g.lift(px as u32, py as u32)
        .map(|(face, bary)| FacePoint::from_f32(face, bary))
}
