//! Near-exact geodesic distances: Dijkstra on vertices plus Steiner points on edges, with straight
//! segments across faces. Used for evaluation (Acc, Bij), where accuracy matters more than speed.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use super::GeodesicError;
use crate::{add, dist, scale3, Mesh, SurfacePoint, Topology, Vec3};

/// Geodesic distances by the Steiner-point graph, `k` points per edge.
pub struct SteinerGeodesics {
    mesh: Mesh,
    topo: Topology,
    k: usize,
}

#[derive(PartialEq)]
struct Item(f64, u32);
impl Eq for Item {}
impl PartialOrd for Item {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Item {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}

impl SteinerGeodesics {
    /// `k` Steiner points per edge (0 = plain edge-graph Dijkstra). 8 is a good default for evaluation.
    pub fn new(mesh: &Mesh, k: usize) -> Result<Self, GeodesicError> {
        if mesh.faces.is_empty() {
            return Err(GeodesicError::Empty);
        }
        Ok(SteinerGeodesics {
            mesh: mesh.clone(),
            topo: Topology::new(mesh),
            k,
        })
    }

    fn n_nodes(&self) -> usize {
        self.mesh.vertices.len() + self.topo.edges.len() * self.k
    }

    fn node_pos(&self, node: u32) -> Vec3 {
        let nv = self.mesh.vertices.len();
        let node = node as usize;
        if node < nv {
            return self.mesh.vertices[node];
        }
        let (e, j) = ((node - nv) / self.k, (node - nv) % self.k);
        let [a, b] = self.topo.edges[e];
        let s = (j + 1) as f64 / (self.k + 1) as f64;
        add(
            scale3(self.mesh.vertices[a as usize], 1.0 - s),
            scale3(self.mesh.vertices[b as usize], s),
        )
    }

    /// Calls `visit` with every node on the boundary of face `f`.
    fn face_nodes(&self, f: usize, mut visit: impl FnMut(u32)) {
        let nv = self.mesh.vertices.len() as u32;
        for &v in &self.mesh.faces[f] {
            visit(v);
        }
        for &e in &self.topo.face_edges[f] {
            for j in 0..self.k as u32 {
                visit(nv + e * self.k as u32 + j);
            }
        }
    }

    fn node_faces(&self, node: u32) -> &[u32] {
        let nv = self.mesh.vertices.len();
        if (node as usize) < nv {
            self.topo.vertex_faces(node as usize)
        } else {
            self.topo.edge_faces((node as usize - nv) / self.k)
        }
    }

    /// The faces that contain `source`.
    fn source_faces(&self, source: &SurfacePoint) -> Vec<u32> {
        match *source {
            SurfacePoint::Vertex(v) => self.topo.vertex_faces(v as usize).to_vec(),
            SurfacePoint::Edge { a, b, .. } => self
                .topo
                .vertex_faces(a as usize)
                .iter()
                .copied()
                .filter(|&f| self.mesh.faces[f as usize].contains(&b))
                .collect(),
            SurfacePoint::Face { f, .. } => vec![f],
        }
    }

    /// Distances from `source` to every graph node (vertices first).
    fn run(&self, source: &SurfacePoint) -> Result<Vec<f64>, GeodesicError> {
        let mut d = vec![f64::INFINITY; self.n_nodes()];
        let mut heap = BinaryHeap::with_capacity(1024);
        let nf = self.mesh.faces.len();
        let nv = self.mesh.vertices.len();
        let p = match *source {
            SurfacePoint::Vertex(v) if (v as usize) < nv => source.position(&self.mesh),
            SurfacePoint::Edge { a, b, .. } if (a as usize) < nv && (b as usize) < nv => {
                source.position(&self.mesh)
            }
            SurfacePoint::Face { f, .. } if (f as usize) < nf => source.position(&self.mesh),
            _ => return Err(GeodesicError::BadSource(*source)),
        };
        // Seed: every node on a face that contains the source, at straight-line distance.
        let seed_faces = self.source_faces(source);
        for f in seed_faces {
            self.face_nodes(f as usize, |n| {
                let dn = dist(p, self.node_pos(n));
                if dn < d[n as usize] {
                    d[n as usize] = dn;
                    heap.push(Item(dn, n));
                }
            });
        }
        let mut done = vec![false; d.len()];
        while let Some(Item(du, u)) = heap.pop() {
            if done[u as usize] {
                continue;
            }
            done[u as usize] = true;
            let pu = self.node_pos(u);
            for &f in self.node_faces(u) {
                self.face_nodes(f as usize, |n| {
                    if !done[n as usize] {
                        let dn = du + dist(pu, self.node_pos(n));
                        if dn < d[n as usize] {
                            d[n as usize] = dn;
                            heap.push(Item(dn, n));
                        }
                    }
                });
            }
        }
        Ok(d)
    }

    /// Distance from `source` to every vertex.
    pub fn distance(&self, source: &SurfacePoint) -> Result<Vec<f64>, GeodesicError> {
        let mut d = self.run(source)?;
        d.truncate(self.mesh.vertices.len());
        Ok(d)
    }

    /// Distances from `source` to each of `targets` (any surface points): graph distance to the nodes
    /// of the target's face, then a straight segment inside it.
    pub fn distance_to(
        &self,
        source: &SurfacePoint,
        targets: &[SurfacePoint],
    ) -> Result<Vec<f64>, GeodesicError> {
        let faces_of = targets
            .iter()
            .map(|t| {
                t.in_face(&self.mesh, &self.topo)
                    .map(|(f, _)| f)
                    .ok_or(GeodesicError::BadSource(*t))
            })
            .collect::<Result<Vec<u32>, _>>()?;
        let d = self.run(source)?;
        let sp = source.position(&self.mesh);
        let src_faces = self.source_faces(source);
        Ok(targets
            .iter()
            .zip(faces_of)
            .map(|(t, f)| {
                let q = t.position(&self.mesh);
                let mut best = if src_faces.contains(&f) {
                    dist(sp, q)
                } else {
                    f64::INFINITY
                };
                self.face_nodes(f as usize, |n| {
                    best = best.min(d[n as usize] + dist(self.node_pos(n), q))
                });
                best
            })
            .collect())
    }
}
