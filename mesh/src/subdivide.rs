//! Flat refinement of a closed surface to a face count: the longest edge is split at its midpoint,
//! again and again, until the mesh has the faces asked for. Every vertex keeps its index (the new
//! ones come after), so ground truth given by vertex index holds on the refined mesh, and the
//! surface itself does not move: what the scaling benchmark needs to ask whether a pipeline's map
//! on a 1M-face mesh is as good as on its 10K-face original.
//!
//! Written by hand: the simplifier crates coarsen, and the subdivision crates multiply the face
//! count by fixed factors (4 per Loop level); splitting the globally longest edge first is Rivara's
//! longest-edge bisection (angles stay bounded below) and reaches any even face count.

use std::collections::{BinaryHeap, HashMap};

use crate::{dist, Mesh};

/// `m` (closed: every edge between two faces) refined by longest-edge bisection to at least
/// `target_faces` faces (two more per split). A mesh with an open edge is refined everywhere else
/// and its open edges are left alone.
pub fn refine_to(m: &Mesh, target_faces: usize) -> Mesh {
    let mut vertices = m.vertices.clone();
    let mut faces = m.faces.clone();
    // The face holding each directed edge.
    let mut owner: HashMap<(u32, u32), u32> =
        HashMap::with_capacity(3 * target_faces.max(faces.len()));
    for (f, t) in faces.iter().enumerate() {
        for k in 0..3 {
            owner.insert((t[k], t[(k + 1) % 3]), f as u32);
        }
    }
    // Lengths are positive, so their bit patterns order as the numbers do.
    let key = |vs: &[[f64; 3]], a: u32, b: u32| dist(vs[a as usize], vs[b as usize]).to_bits();
    let mut heap: BinaryHeap<(u64, u32, u32)> = owner
        .keys()
        .filter(|(a, b)| a < b)
        .map(|&(a, b)| (key(&vertices, a, b), a, b))
        .collect();
    while faces.len() < target_faces {
        let Some((_, u, v)) = heap.pop() else { break };
        // An edge split before, or open, is skipped.
        let (Some(&f1), Some(&f2)) = (owner.get(&(u, v)), owner.get(&(v, u))) else {
            continue;
        };
        let a = third(faces[f1 as usize], u, v);
        let b = third(faces[f2 as usize], v, u);
        let mid = vertices.len() as u32;
        let (pu, pv) = (vertices[u as usize], vertices[v as usize]);
        vertices.push([0, 1, 2].map(|k| 0.5 * (pu[k] + pv[k])));
        let (f3, f4) = (faces.len() as u32, faces.len() as u32 + 1);
        faces[f1 as usize] = [u, mid, a];
        faces[f2 as usize] = [v, mid, b];
        faces.push([mid, v, a]);
        faces.push([mid, u, b]);
        owner.remove(&(u, v));
        owner.remove(&(v, u));
        for (e, f) in [
            ((u, mid), f1),
            ((mid, a), f1),
            ((mid, v), f3),
            ((v, a), f3),
            ((a, mid), f3),
            ((v, mid), f2),
            ((mid, b), f2),
            ((mid, u), f4),
            ((u, b), f4),
            ((b, mid), f4),
        ] {
            owner.insert(e, f);
        }
        for (x, y) in [(u, mid), (mid, v), (mid, a), (mid, b)] {
            heap.push((key(&vertices, x, y), x.min(y), x.max(y)));
        }
    }
    Mesh::new(vertices, faces)
}

/// The corner of `t` that is neither `u` nor `v`, where `t` runs u → v.
fn third(t: [u32; 3], u: u32, v: u32) -> u32 {
    let k = (0..3)
        .find(|&k| t[k] == u && t[(k + 1) % 3] == v)
        .unwrap_or(0);
    t[(k + 2) % 3]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{shapes, validate};

    #[test]
    fn refinement_keeps_the_surface_and_the_vertex_indices() {
        let m = shapes::blob(2);
        let r = refine_to(&m, 5 * m.faces.len() + 1);
        assert!(r.faces.len() > 5 * m.faces.len() && r.faces.len() <= 5 * m.faces.len() + 2);
        assert!(validate(&r).is_genus0_surface());
        assert_eq!(&r.vertices[..m.vertices.len()], &m.vertices[..]);
        // Flat: the area is the same, and every new vertex lies on the original surface.
        assert!((r.area() - m.area()).abs() < 1e-9 * m.area());
        let cp = crate::ClosestPoint::new(&m);
        for p in &r.vertices[m.vertices.len()..] {
            let (_, d) = cp.query(*p).expect("a closest point");
            assert!(d < 1e-9, "{d}");
        }
        // Longest edge first: the longest edge left is no longer than the original shortest
        // longest-edge scale allows (every edge at most the original longest / √2 after ×5).
        let longest = |m: &Mesh| {
            (0..m.faces.len())
                .flat_map(|f| {
                    let c = m.corners(f);
                    [dist(c[0], c[1]), dist(c[1], c[2]), dist(c[2], c[0])]
                })
                .fold(0.0f64, f64::max)
        };
        assert!(longest(&r) < 0.75 * longest(&m));
    }
}
