//! Geodesic distances on triangle meshes.
//!
//! - [`HeatSolver`]: the heat method (Crane et al. 2013) with prefactored sparse Cholesky (faer): fast,
//!   smooth, approximate (a few percent, more near the source).
//! - [`SteinerGeodesics`]: near-exact distances for evaluation — Dijkstra over vertices plus `k` Steiner
//!   points per edge, joined by straight segments across each face (Lanthier et al.). The error falls
//!   with `k`; see the tests for the measured error against exact (MMP, `gdist`) distances.

mod heat;
pub(crate) mod laplacian;
mod steiner;

pub use heat::HeatSolver;
pub use laplacian::{cotan_laplacian, lumped_mass};
pub use steiner::SteinerGeodesics;

/// Errors of the geodesic solvers.
#[derive(Debug, thiserror::Error)]
pub enum GeodesicError {
    #[error("the mesh has no faces")]
    Empty,
    #[error(
        "sparse factorization failed ({0}): is the mesh connected and free of degenerate faces?"
    )]
    Factorization(String),
    #[error("source {0:?} is not on the mesh")]
    BadSource(crate::SurfacePoint),
}
