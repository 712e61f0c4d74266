//! The tree cut through three cones: two shortest edge paths from the root, the second avoiding the
//! first, then the mesh split along them into a disk.
//!
//! Splitting works on face corners: the corners of a vertex stay one cut-mesh vertex when they are
//! joined across uncut edges (union-find), so a vertex on a path gets one copy per side, a path's end
//! one copy, and every other vertex stays whole. The cut mesh keeps the input's face order.

use super::{CutFault, ParamError};
use crate::mesh::graph::shortest_path;
use crate::mesh::topology::{Topology, UnionFind, NONE};
use crate::mesh::Mesh;

/// Three cone vertices of the input mesh: the root (both cut paths start there) and the two ends.
/// In the square layout `a` lands on (−1, 1), `c` on (1, −1) and the root's two copies on (1, 1) and
/// (−1, −1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Cones {
    pub root: u32,
    pub a: u32,
    pub c: u32,
}

impl Cones {
    pub fn as_array(&self) -> [u32; 3] {
        [self.root, self.a, self.c]
    }
}

/// A mesh cut into a disk. Cut-mesh vertices are numbered compactly; `faces[f]` is input face `f`
/// over cut-mesh vertices.
#[derive(Clone, Debug)]
pub struct CutMesh {
    pub cones: Cones,
    /// Cut-mesh vertex → input vertex.
    pub to_input: Vec<u32>,
    /// Input vertex → one of its cut-mesh copies (`NONE` for an unreferenced input vertex).
    pub from_input: Vec<u32>,
    pub faces: Vec<[u32; 3]>,
    /// The boundary loop in the faces' orientation, starting at the root copy whose next boundary
    /// vertex lies on the path to `a`.
    pub boundary: Vec<u32>,
    /// Positions in `boundary` of root (= 0), a, the root's second copy, c.
    pub corners: [usize; 4],
    /// The two cut paths as input vertices, from the root: to `a`, to `c`.
    pub path_a: Vec<u32>,
    pub path_c: Vec<u32>,
}

impl CutMesh {
    pub fn n_vertices(&self) -> usize {
        self.to_input.len()
    }

    /// Euler characteristic V − E + F of the cut mesh (1 for a disk).
    pub fn euler_characteristic(&self) -> i64 {
        let mut edges: Vec<(u32, u32)> = self
            .faces
            .iter()
            .flat_map(|f| (0..3).map(move |k| (f[k].min(f[(k + 1) % 3]), f[k].max(f[(k + 1) % 3]))))
            .collect();
        edges.sort_unstable();
        edges.dedup();
        self.n_vertices() as i64 - edges.len() as i64 + self.faces.len() as i64
    }

    /// The number of boundary loops (1 for a disk).
    pub fn boundary_loops(&self) -> usize {
        let mut half: std::collections::HashMap<(u32, u32), u32> = std::collections::HashMap::new();
        for f in &self.faces {
            for k in 0..3 {
                *half.entry((f[k], f[(k + 1) % 3])).or_default() += 1;
            }
        }
        let mut uf = UnionFind::new(self.n_vertices());
        let mut on_boundary = vec![false; self.n_vertices()];
        for &(a, b) in half.keys() {
            if !half.contains_key(&(b, a)) {
                uf.union(a, b);
                on_boundary[a as usize] = true;
                on_boundary[b as usize] = true;
            }
        }
        let mut roots: Vec<u32> = (0..self.n_vertices() as u32)
            .filter(|&v| on_boundary[v as usize])
            .map(|v| uf.find(v))
            .collect();
        roots.sort_unstable();
        roots.dedup();
        roots.len()
    }
}

fn edge_between(topo: &Topology, u: u32, v: u32) -> Option<u32> {
    topo.vertex_edges(u as usize)
        .iter()
        .copied()
        .find(|&e| topo.other(e as usize, u) == v)
}

/// Cut a closed genus-0 mesh into a disk through `cones`.
pub fn cut_through(mesh: &Mesh, topo: &Topology, cones: Cones) -> Result<CutMesh, ParamError> {
    let [r, a, c] = cones.as_array();
    let n = mesh.vertices.len();
    for v in [r, a, c] {
        if v as usize >= n || topo.vertex_faces(v as usize).is_empty() {
            return Err(ParamError::ConeOffSurface(v));
        }
    }
    if r == a || r == c || a == c {
        return Err(ParamError::ConesNotDistinct { root: r, a, c });
    }
    for (x, y) in [(r, a), (r, c), (a, c)] {
        if edge_between(topo, x, y).is_some() {
            return Err(ParamError::ConesAdjacent(x, y));
        }
    }
    let mut blocked = vec![false; n];
    blocked[c as usize] = true;
    let path_a =
        shortest_path(mesh, topo, r, a, &blocked).ok_or(ParamError::Cut(CutFault::NoPath {
            root: r,
            to: a,
            avoiding: "cone c",
        }))?;
    blocked[c as usize] = false;
    for &v in &path_a[1..] {
        blocked[v as usize] = true;
    }
    let path_c =
        shortest_path(mesh, topo, r, c, &blocked).ok_or(ParamError::Cut(CutFault::NoPath {
            root: r,
            to: c,
            avoiding: "the path to cone a",
        }))?;

    let mut is_cut = vec![false; topo.edges.len()];
    for p in [&path_a, &path_c] {
        for w in p.windows(2) {
            let e =
                edge_between(topo, w[0], w[1]).ok_or(ParamError::Cut(CutFault::PathLeftEdges))?;
            is_cut[e as usize] = true;
        }
    }
    // Corner classes: corner 3f+k is vertex faces[f][k] seen from face f.
    let corner = |f: u32, v: u32| -> u32 {
        let k = mesh.faces[f as usize]
            .iter()
            .position(|&x| x == v)
            .expect("vertex of its face");
        3 * f + k as u32
    };
    let mut uf = UnionFind::new(3 * mesh.faces.len());
    for (e, &[u, v]) in topo.edges.iter().enumerate() {
        let fs = topo.edge_faces(e);
        if fs.len() != 2 {
            return Err(ParamError::Cut(CutFault::NotManifold(u, v, fs.len())));
        }
        if !is_cut[e] {
            uf.union(corner(fs[0], u), corner(fs[1], u));
            uf.union(corner(fs[0], v), corner(fs[1], v));
        }
    }
    let mut class_id = vec![NONE; 3 * mesh.faces.len()];
    let mut to_input = Vec::with_capacity(n + path_a.len() + path_c.len());
    let mut from_input = vec![NONE; n];
    let mut faces = Vec::with_capacity(mesh.faces.len());
    for (f, face) in mesh.faces.iter().enumerate() {
        let mut out = [0u32; 3];
        for k in 0..3 {
            let root = uf.find((3 * f + k) as u32) as usize;
            if class_id[root] == NONE {
                class_id[root] = to_input.len() as u32;
                to_input.push(face[k]);
                if from_input[face[k] as usize] == NONE {
                    from_input[face[k] as usize] = class_id[root];
                }
            }
            out[k] = class_id[root];
        }
        faces.push(out);
    }

    // Boundary: half-edges of cut edges, in face orientation.
    let nc = to_input.len();
    let mut next = vec![NONE; nc];
    for (f, face) in faces.iter().enumerate() {
        for k in 0..3 {
            if is_cut[topo.face_edges[f][k] as usize] {
                let (x, y) = (face[k], face[(k + 1) % 3]);
                if next[x as usize] != NONE {
                    return Err(ParamError::Cut(CutFault::NotSimple(to_input[x as usize])));
                }
                next[x as usize] = y;
            }
        }
    }
    let first_a = path_a[1];
    let start = (0..nc as u32)
        .find(|&x| {
            to_input[x as usize] == r
                && next[x as usize] != NONE
                && to_input[next[x as usize] as usize] == first_a
        })
        .ok_or(ParamError::Cut(CutFault::RootCopy))?;
    let mut boundary = vec![start];
    let mut x = next[start as usize];
    while x != start {
        if x == NONE || boundary.len() > nc {
            return Err(ParamError::Cut(CutFault::NotOneLoop));
        }
        boundary.push(x);
        x = next[x as usize];
    }
    let expected = 2 * (path_a.len() - 1) + 2 * (path_c.len() - 1);
    if boundary.len() != expected {
        return Err(ParamError::Cut(CutFault::LoopLength {
            found: boundary.len(),
            expected,
        }));
    }
    let ia = path_a.len() - 1;
    let ir = 2 * ia;
    let ic = ir + path_c.len() - 1;
    let inp = |i: usize| to_input[boundary[i] as usize];
    if inp(ia) != a || inp(ir) != r || inp(ic) != c {
        return Err(ParamError::Cut(CutFault::Order));
    }
    let cut = CutMesh {
        cones,
        to_input,
        from_input,
        faces,
        boundary,
        corners: [0, ia, ir, ic],
        path_a,
        path_c,
    };
    let chi = cut.euler_characteristic();
    if chi != 1 || cut.boundary_loops() != 1 {
        return Err(ParamError::Cut(CutFault::NotDisk {
            chi: chi as i64,
            loops: cut.boundary_loops(),
        }));
    }
    Ok(cut)
}
