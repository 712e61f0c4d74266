//! `SurfacePoint`: *the* type for a point on a mesh — a vertex, a point on an edge, or a point in a face.

use super::{add, scale3, Mesh, Vec3};

/// A point on a triangle mesh, in the mesh's own (input) indices.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum SurfacePoint {
    /// Exactly at vertex `v`.
    Vertex(u32),
    /// On the segment from vertex `a` to `b`, at `(1 − t)·a + t·b`.
    Edge { a: u32, b: u32, t: f64 },
    /// In face `f` at barycentric coordinates `bary` (sum 1) of its corners in order.
    Face { f: u32, bary: [f64; 3] },
}

impl SurfacePoint {
    /// 3D position on `mesh`.
    pub fn position(&self, mesh: &Mesh) -> Vec3 {
        match *self {
            SurfacePoint::Vertex(v) => mesh.vertices[v as usize],
            SurfacePoint::Edge { a, b, t } => add(
                scale3(mesh.vertices[a as usize], 1.0 - t),
                scale3(mesh.vertices[b as usize], t),
            ),
            SurfacePoint::Face { f, bary } => {
                let c = mesh.corners(f as usize);
                add(
                    add(scale3(c[0], bary[0]), scale3(c[1], bary[1])),
                    scale3(c[2], bary[2]),
                )
            }
        }
    }

    /// The vertices this point depends on with their weights (sum 1).
    pub fn weights(&self, mesh: &Mesh) -> Vec<(u32, f64)> {
        match *self {
            SurfacePoint::Vertex(v) => vec![(v, 1.0)],
            SurfacePoint::Edge { a, b, t } => vec![(a, 1.0 - t), (b, t)],
            SurfacePoint::Face { f, bary } => {
                let face = mesh.faces[f as usize];
                (0..3).map(|k| (face[k], bary[k])).collect()
            }
        }
    }

    /// The same point as face + barycentrics (a vertex or edge point picks one incident face).
    pub fn in_face(&self, mesh: &Mesh, topo: &super::Topology) -> Option<(u32, [f64; 3])> {
        match *self {
            SurfacePoint::Face { f, bary } => Some((f, bary)),
            SurfacePoint::Vertex(v) => {
                let f = *topo.vertex_faces(v as usize).first()?;
                let face = mesh.faces[f as usize];
                let k = face.iter().position(|&x| x == v)?;
                let mut bary = [0.0; 3];
                bary[k] = 1.0;
                Some((f, bary))
            }
            SurfacePoint::Edge { a, b, t } => {
                let f = *topo
                    .vertex_faces(a as usize)
                    .iter()
                    .find(|&&f| mesh.faces[f as usize].contains(&b))?;
                let face = mesh.faces[f as usize];
                let mut bary = [0.0; 3];
                bary[face.iter().position(|&x| x == a)?] = 1.0 - t;
                bary[face.iter().position(|&x| x == b)?] = t;
                Some((f, bary))
            }
        }
    }
}
