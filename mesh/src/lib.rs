//! semmap's mesh core: triangle meshes as plain vertex / face arrays in the input file's order, and
//! what every stage asks of them (I/O, areas, normals, normalization, topology, validation, surface
//! points, closest points, geodesics, graph shortest paths, correspondences, up axes). It links none
//! of the engines (Embree, ONNX Runtime, libtorch).

pub mod closest;
pub mod correspondence;
pub mod defects;
pub mod fit;
pub mod geodesic;
pub mod graph;
pub mod io;
pub mod repair;
pub mod sample;
pub mod smooth;
pub mod spectral;
pub mod subdivide;
pub mod surface_point;
pub mod topology;
pub mod up;
pub mod validate;

use std::path::PathBuf;

pub use closest::ClosestPoint;
pub use correspondence::{Correspondence, FacePoint};
pub use io::{
    glb_bytes, load_mesh, parse_mesh, save_as, save_glb, save_obj, save_off, save_ply,
    write_atomic, LoadInfo,
};
pub use repair::{repair, Refusal, RepairAction, RepairKind, RepairSettings, Repaired};
pub use surface_point::SurfacePoint;
pub use topology::Topology;
pub use up::UpAxis;
pub use validate::{validate, ValidationReport};

pub type Vec3 = [f64; 3];

/// A triangle mesh. Vertex and face order is the input file's order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub vertices: Vec<Vec3>,
    pub faces: Vec<[u32; 3]>,
}

/// Errors about mesh files and meshes; every variant names the file (or `<memory>`).
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: unsupported mesh format (expected .obj, .ply or .off)")]
    UnsupportedFormat { path: PathBuf },
    #[error("{path}: the file is empty")]
    EmptyFile { path: PathBuf },
    #[error("{path}: no faces (a triangle mesh needs at least one face)")]
    NoFaces { path: PathBuf },
    #[error("{path}:{line}: {msg}")]
    Parse {
        path: PathBuf,
        line: usize,
        msg: String,
    },
    #[error("{path}:{line}: vertex {vertex} has a non-finite coordinate ({value})")]
    NonFinite {
        path: PathBuf,
        line: usize,
        vertex: usize,
        value: String,
    },
    #[error("{path}:{line}: face {face} uses vertex index {index}, but the file has {vertices} vertices")]
    IndexOutOfRange {
        path: PathBuf,
        line: usize,
        face: usize,
        index: i64,
        vertices: usize,
    },
    #[error("{path}: face {face} {what}")]
    DegenerateFace {
        path: PathBuf,
        face: usize,
        what: String,
    },
    #[error("{path}: face {face} duplicates face {other} (same vertices)")]
    DuplicateFace {
        path: PathBuf,
        face: usize,
        other: usize,
    },
    #[error("{path}: edge ({a}, {b}) is non-manifold: shared by {count} faces (e.g. face {face}); {total} such edges")]
    NonManifoldEdge {
        path: PathBuf,
        a: u32,
        b: u32,
        count: usize,
        face: usize,
        total: usize,
    },
    #[error("{path}: vertex {vertex} is non-manifold (its faces form {fans} separate fans); {total} such vertices")]
    NonManifoldVertex {
        path: PathBuf,
        vertex: u32,
        fans: usize,
        total: usize,
    },
    #[error("{path}: faces {face} and {other} traverse edge ({a}, {b}) in the same direction (inconsistent orientation); {total} such edges")]
    InconsistentOrientation {
        path: PathBuf,
        face: usize,
        other: usize,
        a: u32,
        b: u32,
        total: usize,
    },
    #[error("{path}: the surface is open: {loops} boundary loop(s), {edges} boundary edges (first at vertex {vertex}); a closed surface is needed")]
    OpenBoundary {
        path: PathBuf,
        loops: usize,
        edges: usize,
        vertex: u32,
    },
    #[error("{path}: the mesh has {count} connected components (sizes in faces: {sizes}); one is needed")]
    Components {
        path: PathBuf,
        count: usize,
        sizes: String,
    },
    #[error("{path}: the surface has genus {genus}; semmap needs genus 0 (a sphere-like surface)")]
    Genus { path: PathBuf, genus: i64 },
    #[error("{path}: cannot be repaired into a closed genus-0 surface: {reason}")]
    Repair {
        path: PathBuf,
        reason: repair::Refusal,
    },
}

impl Mesh {
    pub fn new(vertices: Vec<Vec3>, faces: Vec<[u32; 3]>) -> Self {
        Mesh { vertices, faces }
    }

    pub fn corners(&self, f: usize) -> [Vec3; 3] {
        let [a, b, c] = self.faces[f];
        [
            self.vertices[a as usize],
            self.vertices[b as usize],
            self.vertices[c as usize],
        ]
    }

    /// Area-weighted (unnormalised, length = 2·area) normal of face `f`.
    pub fn face_normal_scaled(&self, f: usize) -> Vec3 {
        let [a, b, c] = self.corners(f);
        cross(sub(b, a), sub(c, a))
    }

    pub fn face_area(&self, f: usize) -> f64 {
        0.5 * norm(self.face_normal_scaled(f))
    }

    pub fn face_areas(&self) -> Vec<f64> {
        (0..self.faces.len()).map(|f| self.face_area(f)).collect()
    }

    pub fn area(&self) -> f64 {
        (0..self.faces.len()).map(|f| self.face_area(f)).sum()
    }

    /// Unit face normals (zero for a degenerate face).
    pub fn face_normals(&self) -> Vec<Vec3> {
        (0..self.faces.len())
            .map(|f| normalize(self.face_normal_scaled(f)))
            .collect()
    }

    /// Area-weighted unit vertex normals (zero for an unreferenced vertex).
    pub fn vertex_normals(&self) -> Vec<Vec3> {
        let mut n = vec![[0.0; 3]; self.vertices.len()];
        for (f, face) in self.faces.iter().enumerate() {
            let fn_ = self.face_normal_scaled(f);
            for &v in face {
                n[v as usize] = add(n[v as usize], fn_);
            }
        }
        n.into_iter().map(normalize).collect()
    }

    /// Length of the bounding box's diagonal.
    pub fn diagonal(&self) -> f64 {
        let (lo, hi) = self.bounds();
        dist(lo, hi)
    }

    /// Axis-aligned bounding box (min, max).
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for v in &self.vertices {
            for k in 0..3 {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
            }
        }
        (lo, hi)
    }

    /// Mean edge length over faces' edges (each interior edge counted twice; fine for scales).
    pub fn mean_edge_length(&self) -> f64 {
        let mut s = 0.0;
        for f in 0..self.faces.len() {
            let [a, b, c] = self.corners(f);
            s += dist(a, b) + dist(b, c) + dist(c, a);
        }
        s / (3 * self.faces.len()).max(1) as f64
    }

    /// Apply `x ↦ scale·(x − centre)` to every vertex; returns the transform applied.
    pub fn transform(&mut self, centre: Vec3, scale: f64) -> Normalization {
        for v in &mut self.vertices {
            *v = scale3(sub(*v, centre), scale);
        }
        Normalization { centre, scale }
    }

    /// Centre the bounding box at the origin and scale its largest side to 1 (the thesis' normalization).
    pub fn normalize_unit_box(&mut self) -> Normalization {
        let (lo, hi) = self.bounds();
        let centre = scale3(add(lo, hi), 0.5);
        let extent = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f64, f64::max);
        self.transform(centre, if extent > 0.0 { 1.0 / extent } else { 1.0 })
    }

    /// Centre the area-weighted centroid at the origin and scale to total area `target`.
    pub fn normalize_area(&mut self, target: f64) -> Normalization {
        let mut c = [0.0; 3];
        let mut total = 0.0;
        for f in 0..self.faces.len() {
            let a = self.face_area(f);
            let [p, q, r] = self.corners(f);
            c = add(c, scale3(add(add(p, q), r), a / 3.0));
            total += a;
        }
        let centre = if total > 0.0 {
            scale3(c, 1.0 / total)
        } else {
            c
        };
        let scale = if total > 0.0 {
            (target / total).sqrt()
        } else {
            1.0
        };
        self.transform(centre, scale)
    }

    /// Vertex positions as `f32`, for the renderer.
    pub fn vertices_f32(&self) -> Vec<[f32; 3]> {
        self.vertices
            .iter()
            .map(|v| [v[0] as f32, v[1] as f32, v[2] as f32])
            .collect()
    }
}

/// A similarity applied to a mesh: `x ↦ scale·(x − centre)`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Normalization {
    pub centre: Vec3,
    pub scale: f64,
}

impl Normalization {
    pub fn apply(&self, p: Vec3) -> Vec3 {
        scale3(sub(p, self.centre), self.scale)
    }
    pub fn invert(&self, p: Vec3) -> Vec3 {
        add(scale3(p, 1.0 / self.scale), self.centre)
    }
}

// Small vector helpers, used across the crate.
#[inline]
pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub fn scale3(a: Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
#[inline]
pub fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}
#[inline]
pub fn dist(a: Vec3, b: Vec3) -> f64 {
    norm(sub(a, b))
}
#[inline]
pub fn normalize(a: Vec3) -> Vec3 {
    let n = norm(a);
    if n > 0.0 {
        scale3(a, 1.0 / n)
    } else {
        [0.0; 3]
    }
}

/// Procedural meshes the project generates itself (redistributable test and demo shapes).
pub mod shapes {
    use super::{normalize, Mesh};
    use std::collections::HashMap;

    /// Icosphere of radius 1 with `subdivisions` Loop-style midpoint subdivisions (20·4^s faces).
    pub fn icosphere(subdivisions: u32) -> Mesh {
        let t = (1.0 + 5f64.sqrt()) / 2.0;
        let mut v: Vec<[f64; 3]> = [
            [-1.0, t, 0.0],
            [1.0, t, 0.0],
            [-1.0, -t, 0.0],
            [1.0, -t, 0.0],
            [0.0, -1.0, t],
            [0.0, 1.0, t],
            [0.0, -1.0, -t],
            [0.0, 1.0, -t],
            [t, 0.0, -1.0],
            [t, 0.0, 1.0],
            [-t, 0.0, -1.0],
            [-t, 0.0, 1.0],
        ]
        .iter()
        .map(|&p| normalize(p))
        .collect();
        let mut f: Vec<[u32; 3]> = vec![
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ];
        for _ in 0..subdivisions {
            let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
            let mut midpoint = |a: u32, b: u32, v: &mut Vec<[f64; 3]>| -> u32 {
                let key = (a.min(b), a.max(b));
                *mid.entry(key).or_insert_with(|| {
                    let (p, q) = (v[a as usize], v[b as usize]);
                    v.push(normalize([
                        (p[0] + q[0]) / 2.0,
                        (p[1] + q[1]) / 2.0,
                        (p[2] + q[2]) / 2.0,
                    ]));
                    (v.len() - 1) as u32
                })
            };
            let mut nf = Vec::with_capacity(f.len() * 4);
            for &[a, b, c] in &f {
                let ab = midpoint(a, b, &mut v);
                let bc = midpoint(b, c, &mut v);
                let ca = midpoint(c, a, &mut v);
                nf.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
            }
            f = nf;
        }
        Mesh::new(v, f)
    }

    /// A smooth, non-convex genus-0 "blob": an icosphere displaced radially by a few low harmonics.
    pub fn blob(subdivisions: u32) -> Mesh {
        let mut m = icosphere(subdivisions);
        for p in &mut m.vertices {
            let [x, y, z] = *p;
            let r = 1.0
                + 0.25 * (3.0 * x).sin() * (2.0 * y).cos()
                + 0.15 * (4.0 * z).cos() * x
                + 0.3 * y * y;
            *p = [x * r * 1.3, y * r, z * r * 0.8];
        }
        m
    }

    /// An axis-aligned box [-sx, sx]×[-sy, sy]×[-sz, sz] as 12 triangles (outward normals).
    pub fn cuboid(sx: f64, sy: f64, sz: f64) -> Mesh {
        let v = (0..8)
            .map(|i| {
                [
                    if i & 1 == 0 { -sx } else { sx },
                    if i & 2 == 0 { -sy } else { sy },
                    if i & 4 == 0 { -sz } else { sz },
                ]
            })
            .collect();
        let f = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        Mesh::new(v, f)
    }

    /// A torus (genus 1) with `n × m` quads split into triangles.
    pub fn torus(n: u32, m: u32, big: f64, small: f64) -> Mesh {
        let mut v = Vec::new();
        for i in 0..n {
            let a = i as f64 / n as f64 * std::f64::consts::TAU;
            for j in 0..m {
                let b = j as f64 / m as f64 * std::f64::consts::TAU;
                v.push([
                    (big + small * b.cos()) * a.cos(),
                    small * b.sin(),
                    (big + small * b.cos()) * a.sin(),
                ]);
            }
        }
        let id = |i: u32, j: u32| (i % n) * m + (j % m);
        let mut f = Vec::new();
        for i in 0..n {
            for j in 0..m {
                f.push([id(i, j), id(i, j + 1), id(i + 1, j)]);
                f.push([id(i + 1, j), id(i, j + 1), id(i + 1, j + 1)]);
            }
        }
        Mesh::new(v, f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn icosphere_area_and_normals() {
        let m = shapes::icosphere(4);
        assert_eq!(m.faces.len(), 20 * 256);
        let a = m.area();
        assert!(
            (a - 4.0 * std::f64::consts::PI).abs() < 0.02 * a,
            "area {a}"
        );
        // Vertex normals of the unit sphere are the positions.
        for (p, n) in m.vertices.iter().zip(m.vertex_normals()) {
            assert!(dot(*p, n) > 0.999);
        }
    }

    #[test]
    fn normalizations() {
        let mut m = shapes::cuboid(2.0, 1.0, 0.5);
        m.transform([-3.0, 1.0, 2.0], 1.0);
        let t = m.normalize_unit_box();
        let (lo, hi) = m.bounds();
        assert!((hi[0] - lo[0] - 1.0).abs() < 1e-12 && (hi[1] - lo[1] - 0.5).abs() < 1e-12);
        assert!(lo.iter().zip(hi).all(|(l, h)| (l + h).abs() < 1e-12));
        let p = [0.1, 0.2, 0.3];
        let back = t.apply(t.invert(p));
        assert!(dist(p, back) < 1e-12);
        m.normalize_area(std::f64::consts::PI);
        assert!((m.area() - std::f64::consts::PI).abs() < 1e-9);
    }
}
