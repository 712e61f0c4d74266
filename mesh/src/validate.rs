//! The validation report (`semmap check`) and the genus-0 requirement of the method.

use std::collections::HashMap;
use std::path::Path;

use super::topology::{Topology, UnionFind};
use super::{Mesh, MeshError};

/// Everything `semmap check` reports about a mesh. Counts, plus the first offender of each defect.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct ValidationReport {
    pub vertices: usize,
    pub faces: usize,
    pub edges: usize,
    pub unreferenced_vertices: usize,
    pub coincident_vertices: usize,
    /// Faces with a repeated vertex index or (numerically) zero area.
    pub degenerate_faces: usize,
    pub first_degenerate_face: Option<usize>,
    pub duplicate_faces: usize,
    /// (face, earlier face with the same vertex set)
    pub first_duplicate_face: Option<(usize, usize)>,
    pub boundary_edges: usize,
    pub boundary_loops: usize,
    pub first_boundary_vertex: Option<u32>,
    /// Edges shared by more than two faces.
    pub non_manifold_edges: usize,
    /// (a, b, number of faces, one face)
    pub first_non_manifold_edge: Option<(u32, u32, usize, usize)>,
    /// Vertices whose faces form several fans (pinched vertices).
    pub non_manifold_vertices: usize,
    /// (vertex, number of fans)
    pub first_non_manifold_vertex: Option<(u32, usize)>,
    /// Manifold edges whose two faces traverse them in the same direction.
    pub inconsistent_edges: usize,
    /// (face, other face, a, b)
    pub first_inconsistent_edge: Option<(usize, usize, u32, u32)>,
    pub components: usize,
    /// Face counts of the components, largest first.
    pub component_sizes: Vec<usize>,
    /// V_used − E + F.
    pub euler_characteristic: i64,
    /// Total genus, defined for a closed, manifold, consistently oriented mesh.
    pub genus: Option<i64>,
}

impl ValidationReport {
    /// True when the mesh is a closed, manifold, oriented, connected genus-0 surface without
    /// degenerate or duplicate faces: what the semantic map needs.
    pub fn is_genus0_surface(&self) -> bool {
        self.require_genus0(Path::new("")).is_ok()
    }

    /// The first defect of a surface whatever its topology: degenerate or duplicate faces, non-manifold
    /// edges or vertices, inconsistent orientation (what every layout needs, open or closed).
    pub fn require_manifold(&self, path: &Path) -> Result<(), MeshError> {
        let path = path.to_path_buf();
        if let Some(face) = self.first_degenerate_face {
            return Err(MeshError::DegenerateFace {
                path,
                face,
                what: format!(
                    "is degenerate (repeated vertex or zero area); {} such faces",
                    self.degenerate_faces
                ),
            });
        }
        if let Some((face, other)) = self.first_duplicate_face {
            return Err(MeshError::DuplicateFace { path, face, other });
        }
        if let Some((a, b, count, face)) = self.first_non_manifold_edge {
            return Err(MeshError::NonManifoldEdge {
                path,
                a,
                b,
                count,
                face,
                total: self.non_manifold_edges,
            });
        }
        if let Some((vertex, fans)) = self.first_non_manifold_vertex {
            return Err(MeshError::NonManifoldVertex {
                path,
                vertex,
                fans,
                total: self.non_manifold_vertices,
            });
        }
        if let Some((face, other, a, b)) = self.first_inconsistent_edge {
            return Err(MeshError::InconsistentOrientation {
                path,
                face,
                other,
                a,
                b,
                total: self.inconsistent_edges,
            });
        }
        Ok(())
    }

    /// One connected component.
    pub fn require_connected(&self, path: &Path) -> Result<(), MeshError> {
        let path = path.to_path_buf();
        if self.components != 1 {
            let sizes: Vec<String> = self
                .component_sizes
                .iter()
                .take(8)
                .map(|s| s.to_string())
                .collect();
            let more = if self.component_sizes.len() > 8 {
                ", …"
            } else {
                ""
            };
            return Err(MeshError::Components {
                path,
                count: self.components,
                sizes: sizes.join(", ") + more,
            });
        }
        Ok(())
    }

    /// The first defect that keeps the method from running, as the error to show (naming `path`).
    /// Unreferenced and coincident vertices are not defects (unreferenced vertices are mapped to
    /// their nearest point on the surface).
    pub fn require_genus0(&self, path: &Path) -> Result<(), MeshError> {
        self.require_manifold(path)?;
        let path = path.to_path_buf();
        if self.boundary_edges > 0 {
            return Err(MeshError::OpenBoundary {
                path,
                loops: self.boundary_loops,
                edges: self.boundary_edges,
                vertex: self.first_boundary_vertex.unwrap_or(0),
            });
        }
        self.require_connected(&path)?;
        match self.genus {
            Some(0) => Ok(()),
            Some(genus) => Err(MeshError::Genus { path, genus }),
            // Closed, manifold and connected always has a genus; keep a clear error all the same.
            None => Err(MeshError::Genus {
                path,
                genus: (2 - self.euler_characteristic) / 2,
            }),
        }
    }
}

/// Build the validation report of `mesh`.
pub fn validate(mesh: &Mesh) -> ValidationReport {
    let topo = Topology::new(mesh);
    let nv = mesh.vertices.len();
    let nf = mesh.faces.len();
    let mut r = ValidationReport {
        vertices: nv,
        faces: nf,
        edges: topo.edges.len(),
        ..Default::default()
    };

    // Vertices.
    let mut used = vec![false; nv];
    for f in &mesh.faces {
        for &v in f {
            used[v as usize] = true;
        }
    }
    let n_used = used.iter().filter(|&&u| u).count();
    r.unreferenced_vertices = nv - n_used;
    let mut seen: HashMap<[u64; 3], u32> = HashMap::with_capacity(nv);
    for v in &mesh.vertices {
        if seen.insert(v.map(|c| (c + 0.0).to_bits()), 0).is_some() {
            r.coincident_vertices += 1;
        }
    }

    // Faces: degenerate and duplicate.
    let (lo, hi) = mesh.bounds();
    let diag2: f64 = (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum();
    let area_eps = 1e-14 * diag2.max(f64::MIN_POSITIVE);
    let mut keys: HashMap<[u32; 3], usize> = HashMap::with_capacity(nf);
    for (fi, f) in mesh.faces.iter().enumerate() {
        let repeated = f[0] == f[1] || f[1] == f[2] || f[0] == f[2];
        if repeated || mesh.face_area(fi) <= area_eps {
            r.degenerate_faces += 1;
            r.first_degenerate_face.get_or_insert(fi);
        }
        let mut k = *f;
        k.sort_unstable();
        if let Some(&other) = keys.get(&k) {
            r.duplicate_faces += 1;
            r.first_duplicate_face.get_or_insert((fi, other));
        } else {
            keys.insert(k, fi);
        }
    }

    // Edges: boundary, non-manifold, orientation.
    let mut boundary_uf = UnionFind::new(nv);
    let mut on_boundary = vec![false; nv];
    for (e, &[a, b]) in topo.edges.iter().enumerate() {
        let faces = topo.edge_faces(e);
        match faces.len() {
            1 => {
                r.boundary_edges += 1;
                r.first_boundary_vertex.get_or_insert(a);
                boundary_uf.union(a, b);
                on_boundary[a as usize] = true;
                on_boundary[b as usize] = true;
            }
            2 => {
                let dir = |f: u32| {
                    let face = mesh.faces[f as usize];
                    (0..3).any(|k| face[k] == a && face[(k + 1) % 3] == b)
                };
                if dir(faces[0]) == dir(faces[1]) {
                    r.inconsistent_edges += 1;
                    r.first_inconsistent_edge.get_or_insert((
                        faces[0] as usize,
                        faces[1] as usize,
                        a,
                        b,
                    ));
                }
            }
            n => {
                r.non_manifold_edges += 1;
                r.first_non_manifold_edge
                    .get_or_insert((a, b, n, faces[0] as usize));
            }
        }
    }
    r.boundary_loops = (0..nv as u32)
        .filter(|&v| on_boundary[v as usize] && boundary_uf.find(v) == v)
        .count();

    // Vertices: fans around each vertex, joined across manifold edges containing it.
    let mut fan: Vec<u32> = Vec::new();
    for v in 0..nv {
        if topo.vertex_faces(v).len() < 2 {
            continue;
        }
        let fans = topo.vertex_fans(v, &mut fan);
        // A vertex on a non-manifold edge is already reported through that edge.
        let on_nm_edge = topo
            .vertex_edges(v)
            .iter()
            .any(|&e| topo.edge_faces(e as usize).len() > 2);
        if fans > 1 && !on_nm_edge {
            r.non_manifold_vertices += 1;
            r.first_non_manifold_vertex.get_or_insert((v as u32, fans));
        }
    }

    // Components of the face graph.
    let mut uf = UnionFind::new(nf);
    for e in 0..topo.edges.len() {
        let faces = topo.edge_faces(e);
        for w in faces.windows(2) {
            uf.union(w[0], w[1]);
        }
    }
    // Faces sharing only a vertex are in the same component too.
    for v in 0..nv {
        let faces = topo.vertex_faces(v);
        for w in faces.windows(2) {
            uf.union(w[0], w[1]);
        }
    }
    let mut sizes: HashMap<u32, usize> = HashMap::new();
    for f in 0..nf as u32 {
        *sizes.entry(uf.find(f)).or_default() += 1;
    }
    let mut sizes: Vec<usize> = sizes.into_values().collect();
    sizes.sort_unstable_by(|a, b| b.cmp(a));
    r.components = sizes.len();
    r.component_sizes = sizes;

    r.euler_characteristic = n_used as i64 - topo.edges.len() as i64 + nf as i64;
    let closed_manifold = r.boundary_edges == 0
        && r.non_manifold_edges == 0
        && r.non_manifold_vertices == 0
        && r.inconsistent_edges == 0;
    if closed_manifold {
        let twice = 2 * r.components as i64 - r.euler_characteristic;
        if twice % 2 == 0 {
            r.genus = Some(twice / 2);
        }
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes;

    #[test]
    fn sphere_box_torus() {
        let s = validate(&shapes::icosphere(3));
        assert_eq!(
            (
                s.genus,
                s.components,
                s.boundary_edges,
                s.euler_characteristic
            ),
            (Some(0), 1, 0, 2)
        );
        assert!(s.is_genus0_surface());
        assert!(validate(&shapes::cuboid(1.0, 2.0, 3.0)).is_genus0_surface());
        let t = validate(&shapes::torus(12, 8, 1.0, 0.3));
        assert_eq!(t.genus, Some(1));
        let err = t
            .require_genus0(Path::new("t.off"))
            .expect_err("genus error")
            .to_string();
        assert!(err.contains("t.off") && err.contains("genus 1"), "{err}");
    }

    #[test]
    fn open_and_inconsistent() {
        let mut m = shapes::icosphere(1);
        m.faces.remove(0);
        let r = validate(&m);
        assert_eq!((r.boundary_edges, r.boundary_loops, r.genus), (3, 1, None));
        let mut m = shapes::icosphere(1);
        m.faces[0].swap(0, 1);
        let r = validate(&m);
        assert_eq!(r.inconsistent_edges, 3);
        assert!(matches!(
            r.require_genus0(Path::new("x")),
            Err(MeshError::InconsistentOrientation { .. })
        ));
    }
}
