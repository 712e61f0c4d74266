//! semmap-render: ray tracing and (multiview) rendering of one triangle mesh.
//!
//! The crate knows nothing of the rest of semmap: plain `&[[f32; 3]]` / `&[[u32; 3]]` arrays in,
//! hits, images and G-buffers out. Backends: Embree 3 (default) and obvhs (pure Rust).

mod render;
mod trace;

pub use render::{
    alignment_views, apply, fitted_fov_degrees, fov_for_radius, matching_views, matmul, rot_x,
    rot_y, rot_z, transpose, Fov, GBuffer, LightColors, Mat3, RenderSettings, RenderedView,
    Renderer, Scratch, View, IDENTITY, LIGHT_INTENSITY, LIGHT_POSITIONS, NO_FACE,
};
pub use trace::{build_tracer, Backend, Hit, Ray, Tracer};

/// Errors of the renderer.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("cannot trace an empty mesh (no faces)")]
    EmptyMesh,
    #[error("face {face} has vertex index {index}, but the mesh has {vertices} vertices")]
    IndexOutOfRange {
        face: usize,
        index: u32,
        vertices: usize,
    },
    #[error("Embree: {0}")]
    Embree(String),
    #[error("render settings: {0}")]
    Settings(String),
    #[error("unknown ray-tracing backend '{0}' (expected 'embree' or 'obvhs')")]
    UnknownBackend(String),
}
