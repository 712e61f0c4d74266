//! Connectivity: unique edges, edge ↔ face incidence, vertex → faces and vertex → vertex adjacency.
//! Works on any triangle soup (non-manifold edges keep all their faces), so validation can use it.

use super::Mesh;

pub const NONE: u32 = u32::MAX;

/// Connectivity of a triangle mesh.
#[derive(Clone, Debug)]
pub struct Topology {
    /// Unique undirected edges, `[a, b]` with `a < b`.
    pub edges: Vec<[u32; 2]>,
    /// `face_edges[f][k]` is the edge between corners `k` and `k + 1` of face `f`.
    pub face_edges: Vec<[u32; 3]>,
    /// Faces of each edge, CSR: faces of edge `e` are `edge_face_list[edge_face_start[e]..edge_face_start[e+1]]`.
    pub edge_face_start: Vec<u32>,
    pub edge_face_list: Vec<u32>,
    /// Faces around each vertex, CSR.
    pub vertex_face_start: Vec<u32>,
    pub vertex_face_list: Vec<u32>,
    /// Edges around each vertex, CSR.
    pub vertex_edge_start: Vec<u32>,
    pub vertex_edge_list: Vec<u32>,
}

impl Topology {
    pub fn new(mesh: &Mesh) -> Self {
        let nv = mesh.vertices.len();
        let nf = mesh.faces.len();
        // Half-edges keyed by their undirected edge.
        let mut half: Vec<(u32, u32, u32)> = Vec::with_capacity(3 * nf); // (min, max, face*3+k)
        for (f, face) in mesh.faces.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (face[k], face[(k + 1) % 3]);
                half.push((a.min(b), a.max(b), (3 * f + k) as u32));
            }
        }
        half.sort_unstable();
        let mut edges = Vec::with_capacity(3 * nf / 2 + 1);
        let mut face_edges = vec![[NONE; 3]; nf];
        let mut edge_face_start = Vec::with_capacity(3 * nf / 2 + 2);
        let mut edge_face_list = Vec::with_capacity(3 * nf);
        for (i, &(a, b, fk)) in half.iter().enumerate() {
            if i == 0 || (half[i - 1].0, half[i - 1].1) != (a, b) {
                edge_face_start.push(edge_face_list.len() as u32);
                edges.push([a, b]);
            }
            let e = (edges.len() - 1) as u32;
            face_edges[(fk / 3) as usize][(fk % 3) as usize] = e;
            edge_face_list.push(fk / 3);
        }
        edge_face_start.push(edge_face_list.len() as u32);

        let csr = |n: usize, items: &mut dyn Iterator<Item = (u32, u32)>| {
            let pairs: Vec<(u32, u32)> = items.collect();
            let mut start = vec![0u32; n + 1];
            for &(v, _) in &pairs {
                start[v as usize + 1] += 1;
            }
            for i in 0..n {
                start[i + 1] += start[i];
            }
            let mut fill = start.clone();
            let mut list = vec![0u32; pairs.len()];
            for &(v, x) in &pairs {
                list[fill[v as usize] as usize] = x;
                fill[v as usize] += 1;
            }
            (start, list)
        };
        let (vertex_face_start, vertex_face_list) = csr(
            nv,
            &mut mesh
                .faces
                .iter()
                .enumerate()
                .flat_map(|(f, face)| face.iter().map(move |&v| (v, f as u32))),
        );
        let (vertex_edge_start, vertex_edge_list) = csr(
            nv,
            &mut edges
                .iter()
                .enumerate()
                .flat_map(|(e, &[a, b])| [(a, e as u32), (b, e as u32)]),
        );
        Topology {
            edges,
            face_edges,
            edge_face_start,
            edge_face_list,
            vertex_face_start,
            vertex_face_list,
            vertex_edge_start,
            vertex_edge_list,
        }
    }

    pub fn edge_faces(&self, e: usize) -> &[u32] {
        &self.edge_face_list[self.edge_face_start[e] as usize..self.edge_face_start[e + 1] as usize]
    }

    pub fn vertex_faces(&self, v: usize) -> &[u32] {
        &self.vertex_face_list
            [self.vertex_face_start[v] as usize..self.vertex_face_start[v + 1] as usize]
    }

    pub fn vertex_edges(&self, v: usize) -> &[u32] {
        &self.vertex_edge_list
            [self.vertex_edge_start[v] as usize..self.vertex_edge_start[v + 1] as usize]
    }

    /// The vertex at the other end of edge `e` from `v`.
    pub fn other(&self, e: usize, v: u32) -> u32 {
        let [a, b] = self.edges[e];
        if a == v {
            b
        } else {
            a
        }
    }

    /// Neighbouring vertices of `v`.
    pub fn vertex_neighbors(&self, v: usize) -> impl Iterator<Item = u32> + '_ {
        self.vertex_edges(v)
            .iter()
            .map(move |&e| self.other(e as usize, v as u32))
    }

    /// The fans of faces around vertex `v`: faces joined across the manifold edges (two faces) that
    /// contain `v`. `fan[i]` is the fan of `vertex_faces(v)[i]`, numbered from 0; returns the count.
    /// A manifold vertex has one fan; a pinched vertex several.
    pub fn vertex_fans(&self, v: usize, fan: &mut Vec<u32>) -> usize {
        let faces = self.vertex_faces(v);
        fan.clear();
        fan.extend(0..faces.len() as u32);
        let mut uf = UnionFind::new(faces.len());
        for &e in self.vertex_edges(v) {
            let ef = self.edge_faces(e as usize);
            if ef.len() == 2 {
                let i = faces.iter().position(|&f| f == ef[0]);
                let j = faces.iter().position(|&f| f == ef[1]);
                if let (Some(i), Some(j)) = (i, j) {
                    uf.union(i as u32, j as u32);
                }
            }
        }
        let mut label = vec![u32::MAX; faces.len()];
        let mut count = 0;
        for i in 0..faces.len() {
            let r = uf.find(i as u32) as usize;
            if label[r] == u32::MAX {
                label[r] = count;
                count += 1;
            }
            fan[i] = label[r];
        }
        count as usize
    }

    /// Faces across each edge of face `f` (`NONE` on a boundary; the first other face on a non-manifold edge).
    pub fn face_neighbors(&self, f: usize) -> [u32; 3] {
        self.face_edges[f].map(|e| {
            self.edge_faces(e as usize)
                .iter()
                .copied()
                .find(|&g| g as usize != f)
                .unwrap_or(NONE)
        })
    }
}

/// Union-find with path halving.
pub struct UnionFind {
    parent: Vec<u32>,
}

impl UnionFind {
    pub fn new(n: usize) -> Self {
        UnionFind {
            parent: (0..n as u32).collect(),
        }
    }
    pub fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let p = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = p;
            x = p;
        }
        x
    }
    pub fn union(&mut self, a: u32, b: u32) -> bool {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.parent[ra.max(rb) as usize] = ra.min(rb);
        }
        ra != rb
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes;

    #[test]
    fn closed_sphere_incidence() {
        let m = shapes::icosphere(2);
        let t = Topology::new(&m);
        assert_eq!(t.edges.len(), 3 * m.faces.len() / 2);
        assert!((0..t.edges.len()).all(|e| t.edge_faces(e).len() == 2));
        for v in 0..m.vertices.len() {
            assert_eq!(t.vertex_faces(v).len(), t.vertex_edges(v).len());
            assert!(t.vertex_neighbors(v).all(|w| w as usize != v));
        }
        for f in 0..m.faces.len() {
            assert!(t
                .face_neighbors(f)
                .iter()
                .all(|&g| g != NONE && g as usize != f));
        }
    }
}
