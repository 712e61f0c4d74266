//! semmap: automatic semantic surface maps between 3D shapes.
//!
//! This crate holds the mesh core every stage uses (I/O, validation, topology, surface points,
//! closest points, geodesics) and the pipeline stages; the `semmap` binary is its command line.
//! Rendering (`semmap-render`), ONNX inference (`semmap-onnx`) and libtorch models (`semmap-models`)
//! are separate crates that exchange plain arrays with this one.

pub mod batch;
pub mod bench;
pub mod cache;
pub mod collection;
pub mod eval;
pub mod features;
pub mod flatten;
pub mod fuzz;
pub mod landmarks;
pub mod map;
pub mod matching;
pub mod metrics;
pub mod ncs;
pub mod onto;
pub mod orient;
pub mod pair;
pub mod param;
pub mod peers;
pub mod picture;
pub mod refine;
pub mod register;
pub mod renders;
pub mod surfaces;
pub mod untangle;

pub use semmap_mesh as mesh;
pub use semmap_mesh::geodesic;
pub use semmap_mesh::{Mesh, MeshError, SurfacePoint};

/// Rotate a mesh's vertices in place.
pub fn rotate_mesh(mesh: &mut Mesh, r: &semmap_render::Mat3) {
    for v in &mut mesh.vertices {
        let p = *v;
        *v = [0, 1, 2]
            .map(|i| r[i][0] as f64 * p[0] + r[i][1] as f64 * p[1] + r[i][2] as f64 * p[2]);
    }
}
