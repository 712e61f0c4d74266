//! The repair steps short of hole filling, on a working copy that remembers where every vertex and
//! face came from.

use std::collections::HashMap;

use super::{Refusal, RepairAction, RepairKind, RepairSettings, Repaired, FILL, SPLIT};
use crate::topology::{Topology, UnionFind};
use crate::{dist, Mesh};

/// The mesh being repaired, with each vertex's and face's origin in the file.
pub(crate) struct Work {
    pub mesh: Mesh,
    pub v_origin: Vec<u32>,
    pub f_origin: Vec<u32>,
    pub f_corner: Vec<[u8; 3]>,
    pub log: Vec<RepairAction>,
    file: Mesh,
    diag: f64,
}

/// True when the face's three corners are distinct vertices.
fn distinct(f: &[u32; 3]) -> bool {
    f[0] != f[1] && f[1] != f[2] && f[0] != f[2]
}

/// The first eight of `items`, for a repair's `at`.
fn first8(items: impl IntoIterator<Item = usize>) -> Vec<usize> {
    let mut v: Vec<usize> = items.into_iter().collect();
    v.sort_unstable();
    v.dedup();
    v.truncate(8);
    v
}

fn plural(n: usize, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

impl Work {
    pub fn new(file: &Mesh) -> Self {
        let diag = file.diagonal();
        Work {
            mesh: file.clone(),
            v_origin: (0..file.vertices.len() as u32).collect(),
            f_origin: (0..file.faces.len() as u32).collect(),
            f_corner: vec![[0, 1, 2]; file.faces.len()],
            log: Vec::new(),
            file: file.clone(),
            diag: if diag > 0.0 { diag } else { 1.0 },
        }
    }

    pub fn note(&mut self, kind: RepairKind, count: usize, what: String, at: Vec<usize>) {
        tracing::info!("repair: {what}");
        self.log.push(RepairAction {
            kind,
            count,
            what,
            at,
        });
    }

    /// Keep the faces where `keep` is true.
    fn keep_faces(&mut self, keep: &[bool]) {
        let mut k = 0;
        for f in 0..self.mesh.faces.len() {
            if keep[f] {
                self.mesh.faces[k] = self.mesh.faces[f];
                self.f_origin[k] = self.f_origin[f];
                self.f_corner[k] = self.f_corner[f];
                k += 1;
            }
        }
        self.mesh.faces.truncate(k);
        self.f_origin.truncate(k);
        self.f_corner.truncate(k);
    }

    /// Face `f`'s origin in the file (for a repair's `at`; a fill face has none).
    fn origin(&self, f: usize) -> Option<usize> {
        let o = self.f_origin[f];
        (o != FILL).then_some(o as usize)
    }

    pub fn push_face(&mut self, face: [u32; 3], origin: u32, corner: [u8; 3]) {
        self.mesh.faces.push(face);
        self.f_origin.push(origin);
        self.f_corner.push(corner);
    }

    /// Reverse face `f` (corners 1 and 2 swapped).
    pub fn flip(&mut self, f: usize) {
        self.mesh.faces[f].swap(1, 2);
        if self.f_corner[f] != SPLIT {
            self.f_corner[f].swap(1, 2);
        }
    }

    fn area_eps(&self) -> f64 {
        1e-14 * self.diag * self.diag
    }

    /// Faces with a repeated vertex index carry no surface: dropped.
    pub fn drop_repeated(&mut self) {
        let keep: Vec<bool> = self.mesh.faces.iter().map(distinct).collect();
        let bad: Vec<usize> = (0..keep.len()).filter(|&f| !keep[f]).collect();
        if bad.is_empty() {
            return;
        }
        let at = first8(bad.iter().filter_map(|&f| self.origin(f)));
        self.keep_faces(&keep);
        self.note(
            RepairKind::DegenerateFaces,
            bad.len(),
            format!(
                "dropped {} with a repeated vertex",
                plural(bad.len(), "face", "faces")
            ),
            at,
        );
    }

    /// Weld the ends of zero-length edges, and coincident vertices that both lie on an open boundary
    /// (a file split along texture seams); faces that collapse are dropped.
    pub fn weld(&mut self) {
        let n = self.mesh.vertices.len();
        let topo = Topology::new(&self.mesh);
        let mut uf = UnionFind::new(n);
        let tiny = 1e-10 * self.diag;
        let mut short = 0;
        for &[a, b] in &topo.edges {
            if dist(
                self.mesh.vertices[a as usize],
                self.mesh.vertices[b as usize],
            ) <= tiny
                && uf.union(a, b)
            {
                short += 1;
            }
        }
        let mut on_boundary = vec![false; n];
        for (e, &[a, b]) in topo.edges.iter().enumerate() {
            if topo.edge_faces(e).len() == 1 {
                on_boundary[a as usize] = true;
                on_boundary[b as usize] = true;
            }
        }
        let mut seen: HashMap<[u64; 3], u32> = HashMap::new();
        let mut seams = 0;
        for v in 0..n {
            if !on_boundary[v] {
                continue;
            }
            let key = self.mesh.vertices[v].map(|c| (c + 0.0).to_bits());
            match seen.get(&key) {
                Some(&w) => {
                    if uf.union(w, v as u32) {
                        seams += 1;
                    }
                }
                None => {
                    seen.insert(key, v as u32);
                }
            }
        }
        if short + seams == 0 {
            return;
        }
        let mut at = Vec::new();
        for v in 0..n as u32 {
            let r = uf.find(v);
            if r != v {
                at.push(v as usize);
            }
        }
        for f in &mut self.mesh.faces {
            for v in f.iter_mut() {
                *v = uf.find(*v);
            }
        }
        let keep: Vec<bool> = self.mesh.faces.iter().map(distinct).collect();
        let collapsed = keep.iter().filter(|&&k| !k).count();
        self.keep_faces(&keep);
        self.note(
            RepairKind::WeldedVertices,
            short + seams,
            format!(
                "welded {} ({seams} coincident on open boundaries, {short} ends of zero-length edges){}",
                plural(short + seams, "vertex", "vertices"),
                if collapsed > 0 {
                    format!(", dropping {}", plural(collapsed, "collapsed face", "collapsed faces"))
                } else {
                    String::new()
                }
            ),
            first8(at),
        );
    }

    /// Zero-area faces with three distinct corners (a corner on the opposite edge): the neighbour
    /// across the long edge is split at that corner and the cap dropped, which changes no geometry.
    /// A cap whose long edge has no single neighbour is dropped (its sliver of a hole is closed later).
    pub fn split_caps(&mut self) {
        let eps = self.area_eps();
        let caps: Vec<usize> = (0..self.mesh.faces.len())
            .filter(|&f| self.mesh.face_area(f) <= eps)
            .collect();
        if caps.is_empty() {
            return;
        }
        let topo = Topology::new(&self.mesh);
        let mut keep = vec![true; self.mesh.faces.len()];
        let mut touched = vec![false; self.mesh.faces.len()];
        let mut split = 0;
        let mut at = Vec::new();
        for &f in &caps {
            at.extend(self.origin(f));
            keep[f] = false;
            let face = self.mesh.faces[f];
            let p = self.mesh.corners(f);
            // The long edge is opposite the corner k that lies between the other two.
            let k = (0..3)
                .max_by(|&i, &j| {
                    let li = dist(p[(i + 1) % 3], p[(i + 2) % 3]);
                    let lj = dist(p[(j + 1) % 3], p[(j + 2) % 3]);
                    li.total_cmp(&lj)
                })
                .unwrap_or(0);
            let c = face[k];
            let e = topo.face_edges[f][(k + 1) % 3] as usize;
            let others: Vec<u32> = topo
                .edge_faces(e)
                .iter()
                .copied()
                .filter(|&g| g as usize != f)
                .collect();
            let [g] = others[..] else { continue };
            let g = g as usize;
            if touched[g] || !keep[g] || self.mesh.face_area(g) <= eps {
                continue;
            }
            // Rotate g to (x, y, d) with {x, y} the long edge, then (x, c, d) and (c, y, d).
            let gf = self.mesh.faces[g];
            let Some(r) = (0..3).find(|&r| {
                gf[(r + 2) % 3] != face[(k + 1) % 3] && gf[(r + 2) % 3] != face[(k + 2) % 3]
            }) else {
                continue;
            };
            let (x, y, d) = (gf[r], gf[(r + 1) % 3], gf[(r + 2) % 3]);
            touched[g] = true;
            keep[g] = false;
            let o = self.f_origin[g];
            self.push_face([x, c, d], o, SPLIT);
            self.push_face([c, y, d], o, SPLIT);
            keep.extend([true, true]);
            touched.extend([true, true]);
            split += 1;
        }
        self.keep_faces(&keep);
        self.note(
            RepairKind::DegenerateFaces,
            caps.len(),
            format!(
                "removed {} ({split} by splitting the neighbour at the middle corner)",
                plural(caps.len(), "zero-area face", "zero-area faces")
            ),
            first8(at),
        );
    }

    /// Faces with the same three vertices as an earlier face: dropped.
    pub fn drop_duplicates(&mut self) {
        let mut seen: HashMap<[u32; 3], usize> = HashMap::with_capacity(self.mesh.faces.len());
        let mut keep = vec![true; self.mesh.faces.len()];
        let mut at = Vec::new();
        for (f, face) in self.mesh.faces.iter().enumerate() {
            let mut k = *face;
            k.sort_unstable();
            if seen.insert(k, f).is_some() {
                keep[f] = false;
                at.extend(self.origin(f));
            }
        }
        let n = keep.iter().filter(|&&k| !k).count();
        if n == 0 {
            return;
        }
        self.keep_faces(&keep);
        self.note(
            RepairKind::DuplicateFaces,
            n,
            format!("dropped {}", plural(n, "duplicate face", "duplicate faces")),
            first8(at),
        );
    }

    /// Edges shared by more than two faces: the two faces of the largest sheets (sheets joined across
    /// manifold edges), traversing the edge in opposite directions where possible, stay; the others go.
    pub fn remove_fins(&mut self) {
        let mut removed = 0;
        let mut edges = 0;
        let mut at = Vec::new();
        for _ in 0..4 {
            let topo = Topology::new(&self.mesh);
            let nm: Vec<usize> = (0..topo.edges.len())
                .filter(|&e| topo.edge_faces(e).len() > 2)
                .collect();
            if nm.is_empty() {
                break;
            }
            // Sheets: faces joined across manifold edges, with their areas.
            let nf = self.mesh.faces.len();
            let mut uf = UnionFind::new(nf);
            for e in 0..topo.edges.len() {
                if let [f, g] = topo.edge_faces(e) {
                    uf.union(*f, *g);
                }
            }
            let mut sheet_area = vec![0.0; nf];
            let roots: Vec<u32> = (0..nf as u32).map(|f| uf.find(f)).collect();
            for f in 0..nf {
                sheet_area[roots[f] as usize] += self.mesh.face_area(f);
            }
            let mut keep = vec![true; nf];
            for &e in &nm {
                let [a, b] = topo.edges[e];
                let mut faces: Vec<u32> = topo
                    .edge_faces(e)
                    .iter()
                    .copied()
                    .filter(|&f| keep[f as usize])
                    .collect();
                if faces.len() <= 2 {
                    continue;
                }
                faces.sort_by(|&f, &g| {
                    sheet_area[roots[g as usize] as usize]
                        .total_cmp(&sheet_area[roots[f as usize] as usize])
                        .then(f.cmp(&g))
                });
                let forward = |f: u32| {
                    let face = self.mesh.faces[f as usize];
                    (0..3).any(|k| face[k] == a && face[(k + 1) % 3] == b)
                };
                let first = faces[0];
                let second = faces[1..]
                    .iter()
                    .copied()
                    .find(|&g| forward(g) != forward(first))
                    .unwrap_or(faces[1]);
                for &f in &faces {
                    if f != first && f != second {
                        keep[f as usize] = false;
                        removed += 1;
                        at.extend(self.origin(f as usize));
                    }
                }
                edges += 1;
            }
            self.keep_faces(&keep);
        }
        if removed > 0 {
            self.note(
                RepairKind::NonManifoldEdges,
                removed,
                format!(
                    "removed {} on {} (fins)",
                    plural(removed, "face", "faces"),
                    plural(edges, "non-manifold edge", "non-manifold edges")
                ),
                first8(at),
            );
        }
    }

    /// Vertices whose faces form several fans: the largest fan keeps the vertex, each other fan gets
    /// its own copy (same position, same file vertex).
    pub fn split_pinches(&mut self) {
        let topo = Topology::new(&self.mesh);
        let mut fan = Vec::new();
        let mut split = 0;
        let mut at = Vec::new();
        for v in 0..self.mesh.vertices.len() {
            let fans = topo.vertex_fans(v, &mut fan);
            if fans < 2 {
                continue;
            }
            let faces = topo.vertex_faces(v);
            let mut size = vec![0usize; fans];
            for &x in &fan {
                size[x as usize] += 1;
            }
            let biggest = (0..fans)
                .max_by_key(|&i| (size[i], usize::MAX - i))
                .unwrap_or(0);
            for k in 0..fans {
                if k == biggest {
                    continue;
                }
                let copy = self.mesh.vertices.len() as u32;
                self.mesh.vertices.push(self.mesh.vertices[v]);
                self.v_origin.push(self.v_origin[v]);
                for (i, &f) in faces.iter().enumerate() {
                    if fan[i] as usize == k {
                        for c in self.mesh.faces[f as usize].iter_mut() {
                            if *c == v as u32 {
                                *c = copy;
                            }
                        }
                    }
                }
            }
            split += 1;
            at.push(self.v_origin[v] as usize);
        }
        if split > 0 {
            self.note(
                RepairKind::NonManifoldVertices,
                split,
                format!(
                    "split {} into one copy per fan",
                    plural(split, "pinched vertex", "pinched vertices")
                ),
                first8(at),
            );
        }
    }

    /// Components (faces joined across edges) with less than `max_floater_area` of the area are
    /// dropped; a second large component is refused.
    pub fn drop_floaters(&mut self, s: &RepairSettings) -> Result<(), Refusal> {
        let nf = self.mesh.faces.len();
        if nf == 0 {
            return Err(Refusal::Empty);
        }
        let topo = Topology::new(&self.mesh);
        let mut uf = UnionFind::new(nf);
        for e in 0..topo.edges.len() {
            for w in topo.edge_faces(e).windows(2) {
                uf.union(w[0], w[1]);
            }
        }
        let roots: Vec<u32> = (0..nf as u32).map(|f| uf.find(f)).collect();
        let mut area: HashMap<u32, f64> = HashMap::new();
        for f in 0..nf {
            *area.entry(roots[f]).or_default() += self.mesh.face_area(f);
        }
        if area.len() < 2 {
            return Ok(());
        }
        let total: f64 = area.values().sum::<f64>().max(f64::MIN_POSITIVE);
        let mut comps: Vec<(u32, f64)> = area.into_iter().collect();
        comps.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
        let large: Vec<f64> = comps
            .iter()
            .filter(|c| c.1 >= s.max_floater_area * total)
            .map(|c| 100.0 * c.1 / total)
            .collect();
        if large.len() > 1 {
            let p: Vec<String> = large.iter().take(8).map(|p| format!("{p:.1}")).collect();
            return Err(Refusal::Components {
                count: large.len(),
                percents: p.join(", "),
            });
        }
        let main = comps[0].0;
        let keep: Vec<bool> = roots.iter().map(|&r| r == main).collect();
        let dropped = nf - keep.iter().filter(|&&k| k).count();
        let at = first8((0..nf).filter(|&f| !keep[f]).filter_map(|f| self.origin(f)));
        let share = 100.0 * comps[1..].iter().map(|c| c.1).sum::<f64>() / total;
        self.keep_faces(&keep);
        self.note(
            RepairKind::Floaters,
            comps.len() - 1,
            format!(
                "dropped {} ({}, {share:.2}% of the area)",
                plural(comps.len() - 1, "floating component", "floating components"),
                plural(dropped, "face", "faces")
            ),
            at,
        );
        Ok(())
    }

    /// Make neighbouring faces agree (across manifold edges), keeping the orientation most of the
    /// file's area has.
    pub fn orient(&mut self) -> Result<(), Refusal> {
        let nf = self.mesh.faces.len();
        let topo = Topology::new(&self.mesh);
        // flip[f]: whether f must be reversed to agree with the seed of its component.
        let mut flip = vec![false; nf];
        let mut seen = vec![false; nf];
        let mut stack = Vec::new();
        let mut any = false;
        for seed in 0..nf {
            if seen[seed] {
                continue;
            }
            seen[seed] = true;
            stack.push(seed);
            let mut members = Vec::new();
            while let Some(f) = stack.pop() {
                members.push(f);
                for k in 0..3 {
                    let e = topo.face_edges[f][k] as usize;
                    let [g] = topo
                        .edge_faces(e)
                        .iter()
                        .copied()
                        .filter(|&g| g as usize != f)
                        .collect::<Vec<_>>()[..]
                    else {
                        continue;
                    };
                    let g = g as usize;
                    let (a, b) = (self.mesh.faces[f][k], self.mesh.faces[f][(k + 1) % 3]);
                    let gf = self.mesh.faces[g];
                    let same = (0..3).any(|j| gf[j] == a && gf[(j + 1) % 3] == b);
                    // Agreeing faces traverse the edge in opposite directions.
                    let want = flip[f] ^ same;
                    if seen[g] {
                        if flip[g] != want {
                            return Err(Refusal::NonOrientable {
                                face: self.origin(g).unwrap_or(g),
                            });
                        }
                    } else {
                        seen[g] = true;
                        flip[g] = want;
                        stack.push(g);
                    }
                }
            }
            let flipped: f64 = members
                .iter()
                .filter(|&&f| flip[f])
                .map(|&f| self.mesh.face_area(f))
                .sum();
            let all: f64 = members.iter().map(|&f| self.mesh.face_area(f)).sum();
            if flipped > 0.5 * all {
                for &f in &members {
                    flip[f] = !flip[f];
                }
            }
            any |= members.iter().any(|&f| flip[f]);
        }
        if !any {
            return Ok(());
        }
        let faces: Vec<usize> = (0..nf).filter(|&f| flip[f]).collect();
        let at = first8(faces.iter().filter_map(|&f| self.origin(f)));
        for &f in &faces {
            self.flip(f);
        }
        self.note(
            RepairKind::Orientation,
            faces.len(),
            format!(
                "flipped {} to agree with their neighbours",
                plural(faces.len(), "face", "faces")
            ),
            at,
        );
        Ok(())
    }

    /// A closed surface whose faces all point inward is turned outward.
    pub fn outward(&mut self) {
        let mut vol = 0.0;
        for f in 0..self.mesh.faces.len() {
            let [a, b, c] = self.mesh.corners(f);
            vol += crate::dot(a, crate::cross(b, c));
        }
        if vol >= 0.0 {
            return;
        }
        for f in 0..self.mesh.faces.len() {
            self.flip(f);
        }
        let n = self.mesh.faces.len();
        self.note(
            RepairKind::Orientation,
            n,
            "turned the surface outward (every face was inward; all flipped)".to_string(),
            Vec::new(),
        );
    }

    /// Drop unreferenced vertices, check the result, and build the way back to the file.
    pub fn finish(mut self) -> Result<Repaired, Refusal> {
        let file_nv = self.file.vertices.len();
        let mut file_used = vec![false; file_nv];
        for f in &self.file.faces {
            for &v in f {
                file_used[v as usize] = true;
            }
        }
        let n = self.mesh.vertices.len();
        let mut used = vec![false; n];
        for f in &self.mesh.faces {
            for &v in f {
                used[v as usize] = true;
            }
        }
        let mut new_index = vec![u32::MAX; n];
        let mut vertices = Vec::with_capacity(n);
        let mut origin = Vec::with_capacity(n);
        for v in 0..n {
            if used[v] {
                new_index[v] = vertices.len() as u32;
                vertices.push(self.mesh.vertices[v]);
                origin.push(self.v_origin[v]);
            }
        }
        for f in &mut self.mesh.faces {
            for v in f.iter_mut() {
                *v = new_index[*v as usize];
            }
        }
        self.mesh.vertices = vertices;
        let unreferenced: Vec<usize> = (0..file_nv).filter(|&v| !file_used[v]).collect();
        if !unreferenced.is_empty() {
            self.note(
                RepairKind::UnreferencedVertices,
                unreferenced.len(),
                format!(
                    "dropped {} no face uses (each mapped as its nearest kept vertex)",
                    plural(unreferenced.len(), "vertex", "vertices")
                ),
                first8(unreferenced.iter().copied()),
            );
        }
        let report = crate::validate(&self.mesh);
        if let Err(e) = report.require_genus0(std::path::Path::new("")) {
            // A genus is only defined for a closed, manifold, oriented mesh.
            if let Some(g) = report.genus.filter(|&g| g > 0 && report.components == 1) {
                return Err(Refusal::Handle { genus: g });
            }
            let text = e.to_string();
            return Err(Refusal::Remaining(
                text.trim_start_matches(": ").to_string(),
            ));
        }
        // Per file vertex: its first kept copy, else the nearest kept vertex.
        let mut of_file = vec![u32::MAX; file_nv];
        for (r, &o) in origin.iter().enumerate() {
            if o != FILL && of_file[o as usize] == u32::MAX {
                of_file[o as usize] = r as u32;
            }
        }
        let kept: Vec<bool> = of_file.iter().map(|&r| r != u32::MAX).collect();
        if kept.iter().any(|&k| !k) {
            let pts: Vec<rstar::primitives::GeomWithData<[f64; 3], u32>> = origin
                .iter()
                .enumerate()
                .filter(|(_, &o)| o != FILL)
                .map(|(r, _)| rstar::primitives::GeomWithData::new(self.mesh.vertices[r], r as u32))
                .collect();
            let tree = rstar::RTree::bulk_load(pts);
            for v in 0..file_nv {
                if !kept[v] {
                    if let Some(p) = tree.nearest_neighbor(self.file.vertices[v]) {
                        of_file[v] = p.data;
                    }
                }
            }
        }
        let mut real_file_faces: Vec<u32> = self
            .f_origin
            .iter()
            .copied()
            .filter(|&o| o != FILL)
            .collect();
        real_file_faces.sort_unstable();
        real_file_faces.dedup();
        Ok(Repaired {
            real_file_faces,
            mesh: self.mesh,
            file: self.file,
            vertex_origin: origin,
            vertex_of_file: of_file,
            kept,
            face_origin: self.f_origin,
            face_corner: self.f_corner,
            log: self.log,
            file_faces: Default::default(),
            repaired_faces: Default::default(),
            face_of_file: Default::default(),
        })
    }
}
