//! The fixed square's boundary: the cut loop laid along [−1, 1]² by arc length, and its seam pairs.

use super::types::{SeamPair, Uv, CORNERS};
use crate::mesh::{dist, Mesh};
use crate::param::cut::CutMesh;

/// Boundary UVs by arc length on each side, and the seam pairs.
pub(super) fn boundary_layout(mesh: &Mesh, cut: &CutMesh) -> (Vec<(u32, Uv)>, Vec<SeamPair>) {
    let b = &cut.boundary;
    let nb = b.len();
    let pos = |i: usize| mesh.vertices[cut.to_input[b[i % nb] as usize] as usize];
    let mut out = Vec::with_capacity(nb);
    for side in 0..4 {
        let (s, e) = (
            cut.corners[side],
            if side == 3 { nb } else { cut.corners[side + 1] },
        );
        let lens: Vec<f64> = (s..e).map(|i| dist(pos(i), pos(i + 1))).collect();
        let total: f64 = lens.iter().sum();
        let (p0, p1) = (CORNERS[side], CORNERS[(side + 1) % 4]);
        let mut acc = 0.0;
        for (k, i) in (s..e).enumerate() {
            let t = acc / total;
            out.push((
                b[i],
                [p0[0] + t * (p1[0] - p0[0]), p0[1] + t * (p1[1] - p0[1])],
            ));
            acc += lens[k];
        }
    }
    // Pairs: top side (root → a) with the left side (a → root²), by distance from a; bottom (root² → c)
    // with right (c → root), by distance from c.
    let mut pairs = Vec::new();
    let [_, ia, ir, ic] = cut.corners;
    for k in 1..=ia {
        pairs.push(SeamPair {
            first: b[ia - k],
            second: b[ia + k],
            cone: 1,
        });
    }
    for k in 1..=(ic - ir) {
        pairs.push(SeamPair {
            first: b[ic - k],
            second: b[(ic + k) % nb],
            cone: 3,
        });
    }
    (out, pairs)
}
