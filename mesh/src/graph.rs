//! Shortest paths over a mesh's edges, or any graph given by a neighbour function: the cut's
//! paths, the cone picker's Voronoi patches, the layout's distance from the cut.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::topology::{Topology, NONE};
use crate::{dist, Mesh};

/// Dijkstra on edge lengths from `seed` (distance 0), lowering `d` where the seed is nearer and
/// calling `reached(w, v)` each time vertex `w` gets a shorter distance through `v`. A vertex for
/// which `enter` is false is never reached; the search stops once `stop` is settled.
/// Serves both the cut's blocked paths and the Voronoi patches of the cone picker (which grow seed
/// by seed in one shared `d`).
pub fn edge_dijkstra(
    mesh: &Mesh,
    topo: &Topology,
    seed: u32,
    d: &mut [f64],
    enter: impl Fn(u32) -> bool,
    stop: Option<u32>,
    reached: impl FnMut(u32, u32),
) {
    dijkstra(
        [seed],
        d,
        |v| topo.vertex_neighbors(v as usize).filter(|&w| enter(w)),
        |v, w| dist(mesh.vertices[v as usize], mesh.vertices[w as usize]),
        stop,
        reached,
    );
}

/// Multi-source Dijkstra over any graph: the `sources` at distance 0, `neighbors(v)` the vertices
/// next to `v`, `length(v, w)` the (non-negative) edge length; lowers `d` (which may already hold
/// distances from earlier searches) and calls `reached(w, v)` each time `w` gets a shorter distance
/// through `v`; stops once `stop` is settled. Hand-written (~20 lines): the crates (petgraph,
/// pathfinding) want their own graph types or return maps, and the cone picker needs the shared
/// `d` across seeds and the predecessor callback.
pub fn dijkstra<N: Iterator<Item = u32>>(
    sources: impl IntoIterator<Item = u32>,
    d: &mut [f64],
    neighbors: impl Fn(u32) -> N,
    length: impl Fn(u32, u32) -> f64,
    stop: Option<u32>,
    mut reached: impl FnMut(u32, u32),
) {
    let mut heap = BinaryHeap::new();
    for s in sources {
        d[s as usize] = 0.0;
        // Non-negative f64 bit patterns order like the values.
        heap.push(Reverse((0u64, s)));
    }
    while let Some(Reverse((bits, v))) = heap.pop() {
        if f64::from_bits(bits) > d[v as usize] {
            continue;
        }
        if Some(v) == stop {
            break;
        }
        for w in neighbors(v) {
            let nd = d[v as usize] + length(v, w);
            if nd < d[w as usize] {
                d[w as usize] = nd;
                reached(w, v);
                heap.push(Reverse((nd.to_bits(), w)));
            }
        }
    }
}

/// Shortest edge path (Dijkstra on edge lengths) from `from` to `to`, never entering a `blocked`
/// vertex.
pub fn shortest_path(
    mesh: &Mesh,
    topo: &Topology,
    from: u32,
    to: u32,
    blocked: &[bool],
) -> Option<Vec<u32>> {
    let n = mesh.vertices.len();
    let mut d = vec![f64::INFINITY; n];
    let mut prev = vec![NONE; n];
    edge_dijkstra(
        mesh,
        topo,
        from,
        &mut d,
        |w| !blocked[w as usize] || w == to,
        Some(to),
        |w, v| prev[w as usize] = v,
    );
    if !d[to as usize].is_finite() {
        return None;
    }
    let mut path = vec![to];
    while *path.last()? != from {
        path.push(prev[*path.last()? as usize]);
    }
    path.reverse();
    Some(path)
}
