//! semmap: automatic semantic surface maps between 3D shapes.
//!
//! This crate holds the mesh core every stage uses (I/O, validation, topology, surface points,
//! closest points, geodesics) and the pipeline stages; the `semmap` binary is its command line.
//! Rendering (`semmap-render`), ONNX inference (`semmap-onnx`) and libtorch models (`semmap-models`)
//! are separate crates that exchange plain arrays with this one.

pub mod bench;
pub mod geodesic;
pub mod mesh;
pub mod renders;

pub use mesh::{Mesh, MeshError, SurfacePoint};
