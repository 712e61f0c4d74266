//! The plane tiled by the layout's symmetry group, and a free (orbifold) layout turned into a cover
//! of the square.
//!
//! The sphere's seamless structure pairs the square's top side with its left side by the quarter
//! turn about cone a = (−1, 1), and the bottom side with the right side by the quarter turn about
//! cone c = (1, −1). These turns generate a wallpaper group (p4) whose images of the square tile the
//! plane with squares of side 2 centred at (2i, 2j). An orbifold layout is another fundamental domain
//! D of the same group; the square is covered by the images g(D) of the tiles that meet it, so the
//! rest of the pipeline (which works on the square) sees a triangulation of the square made of whole
//! turned copies of D's triangles.
//!
//! Hand-written: the group and the cover are specific to this domain; no crate has them.

use std::collections::HashMap;
use std::sync::OnceLock;

use super::square::{Uv, CORNERS};

/// A group element g(x) = Rᵏ x + t, R the counter-clockwise quarter turn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Turn {
    pub k: u8,
    pub t: Uv,
}

#[inline]
fn rot(k: u8, p: Uv) -> Uv {
    match k % 4 {
        0 => p,
        1 => [-p[1], p[0]],
        2 => [-p[0], -p[1]],
        _ => [p[1], -p[0]],
    }
}

impl Turn {
    pub const IDENTITY: Turn = Turn {
        k: 0,
        t: [0.0, 0.0],
    };

    /// The turn by `k` quarter turns (counter-clockwise) about `centre`.
    pub fn about(centre: Uv, k: u8) -> Turn {
        let r = rot(k, centre);
        Turn {
            k: k % 4,
            t: [centre[0] - r[0], centre[1] - r[1]],
        }
    }

    #[inline]
    pub fn apply(&self, p: Uv) -> Uv {
        let r = rot(self.k, p);
        [r[0] + self.t[0], r[1] + self.t[1]]
    }

    /// `self ∘ other` (other first).
    pub fn after(&self, other: &Turn) -> Turn {
        let t = self.apply(other.t);
        Turn {
            k: (self.k + other.k) % 4,
            t,
        }
    }
}

/// The element that brings a point just past one side of the square back in: past the top,
/// clockwise about a; past the left, counter-clockwise about a; past the bottom, clockwise about c;
/// past the right, counter-clockwise about c.
fn side_rule(p: Uv) -> Turn {
    if p[1] > 1.0 {
        Turn::about(CORNERS[1], 3)
    } else if p[0] < -1.0 {
        Turn::about(CORNERS[1], 1)
    } else if p[1] < -1.0 {
        Turn::about(CORNERS[3], 3)
    } else {
        Turn::about(CORNERS[3], 1)
    }
}

/// Tiles within this many steps of the square are tabulated.
const RADIUS: i32 = 8;

/// For each tile (i, j) (the square of side 2 centred at (2i, 2j)) the element mapping it onto the
/// square, found by walking out from the square: a tile's neighbour is mapped by the tile's element
/// next to the square, and [`side_rule`] brings it in.
fn table() -> &'static HashMap<(i32, i32), Turn> {
    static TABLE: OnceLock<HashMap<(i32, i32), Turn>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut map = HashMap::new();
        map.insert((0, 0), Turn::IDENTITY);
        let mut queue = std::collections::VecDeque::from([(0i32, 0i32)]);
        while let Some((i, j)) = queue.pop_front() {
            let g = map[&(i, j)];
            for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                let (ni, nj) = (i + di, j + dj);
                if ni.abs() > RADIUS || nj.abs() > RADIUS || map.contains_key(&(ni, nj)) {
                    continue;
                }
                let q = g.apply([2.0 * ni as f64, 2.0 * nj as f64]);
                let g2 = side_rule(q).after(&g);
                map.insert((ni, nj), g2);
                queue.push_back((ni, nj));
            }
        }
        map
    })
}

/// The tile of `p`: tiles are half-open, [2i − 1, 2i + 1) in each coordinate, except that the
/// closed square itself is tile (0, 0).
fn tile_of(p: Uv) -> (i32, i32) {
    if p[0].abs() <= 1.0 && p[1].abs() <= 1.0 {
        return (0, 0);
    }
    let f = |x: f64| ((x + 1.0) / 2.0).floor() as i32;
    (f(p[0]), f(p[1]))
}

/// The element bringing `p` into the square, and its image there.
pub fn fold(p: Uv) -> (Uv, Turn) {
    let (i, j) = tile_of(p);
    if let Some(g) = table().get(&(i, j)) {
        return (g.apply(p), *g);
    }
    // Far out (not from a layout): walk in side by side.
    let mut g = Turn::IDENTITY;
    let mut q = p;
    for _ in 0..10_000 {
        if q[0].abs() <= 1.0 && q[1].abs() <= 1.0 {
            break;
        }
        let (i, j) = tile_of(q);
        if let Some(h) = table().get(&(i, j)) {
            return (h.apply(q), h.after(&g));
        }
        let r = side_rule(q);
        g = r.after(&g);
        q = r.apply(q);
    }
    (q, g)
}

/// The copies of square point `p` (under the group the square's seams generate) in the tiles
/// around `near`'s, nearest first: where a triangle whose corners were each folded into the square
/// lies again in one piece.
pub fn copies_near(p: Uv, near: Uv) -> Vec<Uv> {
    let (i0, j0) = tile_of(near);
    let mut out: Vec<(f64, Uv)> = Vec::with_capacity(9);
    for i in i0 - 1..=i0 + 1 {
        for j in j0 - 1..=j0 + 1 {
            let Some(g) = table().get(&(i, j)) else {
                continue;
            };
            // g maps tile (i, j) onto the square: the copy of p in that tile is g⁻¹(p).
            let q = rot((4 - g.k) % 4, [p[0] - g.t[0], p[1] - g.t[1]]);
            out.push(((q[0] - near[0]).powi(2) + (q[1] - near[1]).powi(2), q));
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out.into_iter().map(|(_, q)| q).collect()
}

/// The copy of square point `p` nearest `near` ([`copies_near`]).
pub fn unfold_near(p: Uv, near: Uv) -> Uv {
    copies_near(p, near).first().copied().unwrap_or(p)
}

/// A triangle whose corners were each folded into the square, in one piece again: corner `r` as
/// given, the other two at nearby copies. Around a cone the copies of a point are equally far from
/// it, and a face spanning most of the cone's angle has a turned-over copy with a smaller perimeter,
/// so the orientation (`sign` > 0: counter-clockwise) decides among the small candidates.
pub fn unfold_triangle(t: [Uv; 3], r: usize, sign: f64) -> [Uv; 3] {
    let (n1, n2) = ((r + 1) % 3, (r + 2) % 3);
    let c1 = copies_near(t[n1], t[r]);
    let c2 = copies_near(t[n2], t[r]);
    let d = |a: Uv, b: Uv| (a[0] - b[0]).hypot(a[1] - b[1]);
    let mut best: Option<(f64, bool, [Uv; 3])> = None;
    let mut cands = Vec::with_capacity(c1.len() * c2.len());
    for &p1 in &c1 {
        for &p2 in &c2 {
            let mut u = [t[r]; 3];
            u[n1] = p1;
            u[n2] = p2;
            let per = d(u[0], u[1]) + d(u[1], u[2]) + d(u[2], u[0]);
            let area = 0.5
                * ((u[1][0] - u[0][0]) * (u[2][1] - u[0][1])
                    - (u[2][0] - u[0][0]) * (u[1][1] - u[0][1]));
            cands.push((per, area * sign > 0.0, u));
        }
    }
    // Among the copies no more than twice the least perimeter (away from a cone only the right
    // ones; at a cone the triangle and its turned copies), the right orientation first, then the
    // least perimeter. A face the pull-back really turns over keeps its least-perimeter copy.
    let least = cands.iter().map(|c| c.0).fold(f64::INFINITY, f64::min);
    for c in cands {
        if c.0 > 2.0 * least + 1e-12 {
            continue;
        }
        let better = match &best {
            None => true,
            Some(b) => (c.1 && !b.1) || (c.1 == b.1 && c.0 < b.0),
        };
        if better {
            best = Some(c);
        }
    }
    best.map(|b| b.2).unwrap_or(t)
}

/// Points spread evenly along the square's top side (`n_top`, paired with the left side by the
/// quarter turn about a: corner index 1) and its bottom side (`n_bottom`, paired with the right side
/// about c: 3), from the root's corner on: where an orbifold layout's seam conditions are asked on
/// the square (its sides are not cut edges there).
pub fn side_points(n_top: usize, n_bottom: usize) -> Vec<(Uv, u8)> {
    let along = |n: usize, y: f64, cone: u8| {
        (0..n).map(move |i| ([1.0 - 2.0 * (i as f64 + 0.5) / n as f64, y], cone))
    };
    along(n_top, 1.0, 1)
        .chain(along(n_bottom, -1.0, 3))
        .collect()
}

/// The square covered by turned copies of a layout's triangles.
#[derive(Clone, Debug, Default)]
pub struct Cover {
    /// UV of every cover vertex (in or near the square) and the layout vertex it copies.
    pub uv: Vec<Uv>,
    pub vertex: Vec<u32>,
    /// Triangles over the cover vertices and the layout triangle (= input face) each copies.
    pub faces: Vec<[u32; 3]>,
    pub face: Vec<u32>,
    /// Fraction of each triangle's area inside the square.
    pub inside: Vec<f64>,
    /// The group elements whose copies of the layout make up the cover.
    pub turns: Vec<Turn>,
}

impl Cover {
    /// A layout already on the square: itself.
    pub fn identity(uv: &[Uv], faces: &[[u32; 3]]) -> Cover {
        Cover {
            uv: uv.to_vec(),
            vertex: (0..uv.len() as u32).collect(),
            faces: faces.to_vec(),
            face: (0..faces.len() as u32).collect(),
            inside: vec![1.0; faces.len()],
            turns: vec![Turn::IDENTITY],
        }
    }

    /// The turned copies of the layout's triangles that meet the square.
    pub fn of_layout(uv: &[Uv], faces: &[[u32; 3]]) -> Cover {
        let mut out = Cover::default();
        let mut index: HashMap<((i32, i32), u32), u32> = HashMap::new();
        for (f, face) in faces.iter().enumerate() {
            let t = face.map(|v| uv[v as usize]);
            let lo = [0, 1].map(|d| t[0][d].min(t[1][d]).min(t[2][d]));
            let hi = [0, 1].map(|d| t[0][d].max(t[1][d]).max(t[2][d]));
            let (i0, j0) = tile_of(lo);
            let (i1, j1) = tile_of(hi);
            for i in i0.min(i1)..=i0.max(i1) {
                for j in j0.min(j1)..=j0.max(j1) {
                    let Some(g) = table().get(&(i, j)) else {
                        continue;
                    };
                    if !out.turns.contains(g) {
                        out.turns.push(*g);
                    }
                    let c = t.map(|p| g.apply(p));
                    let inside = clipped_fraction(c);
                    if inside <= 0.0 {
                        continue;
                    }
                    let mut tri = [0u32; 3];
                    for k in 0..3 {
                        tri[k] = *index.entry(((i, j), face[k])).or_insert_with(|| {
                            out.uv.push(c[k]);
                            out.vertex.push(face[k]);
                            (out.uv.len() - 1) as u32
                        });
                    }
                    out.faces.push(tri);
                    out.face.push(f as u32);
                    out.inside.push(inside);
                }
            }
        }
        out
    }
}

/// Fraction of a triangle's area inside [−1, 1]² (Sutherland–Hodgman clipping).
fn clipped_fraction(t: [Uv; 3]) -> f64 {
    let inside = |p: &Uv| p[0].abs() <= 1.0 && p[1].abs() <= 1.0;
    if t.iter().all(inside) {
        return 1.0;
    }
    // Shoelace relative to the first corner: a squeezed triangle (area 1e-20 and less) has no area
    // left in absolute coordinates.
    let o = t[0];
    let area = |p: &[Uv]| {
        let n = p.len();
        0.5 * (0..n)
            .map(|i| {
                let (a, b) = (p[i], p[(i + 1) % n]);
                (a[0] - o[0]) * (b[1] - o[1]) - (b[0] - o[0]) * (a[1] - o[1])
            })
            .sum::<f64>()
    };
    let full = area(&t);
    if full <= 0.0 {
        return 0.0;
    }
    let mut poly: Vec<Uv> = t.to_vec();
    // Half-planes s·x[d] ≤ 1.
    for (d, s) in [(0usize, 1.0f64), (0, -1.0), (1, 1.0), (1, -1.0)] {
        if poly.is_empty() {
            break;
        }
        let inside = |p: &Uv| s * p[d] <= 1.0;
        let mut next = Vec::with_capacity(poly.len() + 2);
        for i in 0..poly.len() {
            let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
            let (ip, iq) = (inside(&p), inside(&q));
            if ip {
                next.push(p);
            }
            if ip != iq {
                let w = (1.0 - s * p[d]) / (s * q[d] - s * p[d]);
                next.push([p[0] + w * (q[0] - p[0]), p[1] + w * (q[1] - p[1])]);
            }
        }
        poly = next;
    }
    if poly.len() < 3 {
        return 0.0;
    }
    (area(&poly) / full).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(p: Uv, q: Uv) -> bool {
        (p[0] - q[0]).abs() < 1e-12 && (p[1] - q[1]).abs() < 1e-12
    }

    #[test]
    fn side_rules_are_the_seam_pairing() {
        // A point just above the top side is its partner just right of the left side.
        let (q, _) = fold([0.5, 1.0 + 1e-3]);
        assert!(close(
            q,
            super::super::square::rotate_cw([0.5, 1.0 + 1e-3], CORNERS[1])
        ));
        let (q, _) = fold([0.5, -1.0 - 1e-3]);
        assert!(close(
            q,
            super::super::square::rotate_cw([0.5, -1.0 - 1e-3], CORNERS[3])
        ));
        // The cones are fixed by their turns.
        for k in 1..4 {
            assert!(close(
                Turn::about(CORNERS[1], k).apply(CORNERS[1]),
                CORNERS[1]
            ));
        }
    }

    #[test]
    fn fold_lands_in_the_square_and_tiles_consistently() {
        // Every tabulated element maps its tile's centre to the origin, and points of one tile stay
        // together (an isometry, not a per-point choice).
        for (&(i, j), g) in table() {
            assert!(
                close(g.apply([2.0 * i as f64, 2.0 * j as f64]), [0.0, 0.0]),
                "{i},{j}"
            );
        }
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut next = || rng.random_range(-12.0..12.0);
        for _ in 0..2000 {
            let p = [next(), next()];
            let (q, g) = fold(p);
            assert!(
                q[0].abs() <= 1.0 + 1e-12 && q[1].abs() <= 1.0 + 1e-12,
                "{p:?} → {q:?}"
            );
            assert!(close(g.apply(p), q));
        }
    }

    #[test]
    fn unfold_near_undoes_the_fold_of_a_small_triangle() {
        // A small triangle anywhere near the square: its corners folded one by one land on
        // different sides of a seam; unfolded next to the first corner they are the triangle again,
        // up to the one group element that folds the first corner.
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..2000 {
            let c = [rng.random_range(-1.3..1.3), rng.random_range(-1.3..1.3)];
            // Around a corner (a cone) the copies of a point close in on each other.
            if CORNERS
                .iter()
                .any(|k| (c[0] - k[0]).hypot(c[1] - k[1]) < 0.25)
            {
                continue;
            }
            let t = [0, 1, 2].map(|_| {
                [
                    c[0] + rng.random_range(-0.05..0.05),
                    c[1] + rng.random_range(-0.05..0.05),
                ]
            });
            let (f0, g) = fold(t[0]);
            for p in &t[1..] {
                let q = unfold_near(fold(*p).0, f0);
                assert!(close(q, g.apply(*p)), "{t:?}: {q:?} vs {:?}", g.apply(*p));
            }
        }
    }

    #[test]
    fn unfold_triangle_at_a_cone_keeps_the_orientation() {
        // Triangles with a corner on cone a (the square's corner (-1, 1), 90° around it): the other
        // two corners' copies are all equally far from the cone, so only the orientation tells the
        // triangle's own copies from its mirror's.
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for _ in 0..500 {
            let r = rng.random_range(0.01..0.1);
            let th = rng.random_range(0.0..std::f64::consts::TAU);
            let dth = rng.random_range(0.3..1.5);
            let at = |a: f64| [CORNERS[1][0] + r * a.cos(), CORNERS[1][1] + r * a.sin()];
            let t = [CORNERS[1], at(th), at(th + dth)];
            let folded = t.map(|p| fold(p).0);
            let (_, g) = fold(t[1]);
            let u = unfold_triangle(folded, 1, 1.0);
            for k in 0..3 {
                let want = g.apply(t[k]);
                assert!(
                    (u[k][0] - want[0]).abs() < 1e-9 && (u[k][1] - want[1]).abs() < 1e-9,
                    "{t:?} → {u:?}"
                );
            }
        }
    }

    #[test]
    fn clipping_measures_the_inside() {
        assert!((clipped_fraction([[0.0, 0.0], [0.5, 0.0], [0.0, 0.5]]) - 1.0).abs() < 1e-12);
        assert_eq!(clipped_fraction([[2.0, 2.0], [3.0, 2.0], [2.0, 3.0]]), 0.0);
        // Half of this triangle lies right of x = 1.
        let f = clipped_fraction([[0.0, 0.0], [2.0, 0.0], [2.0, 0.5]]);
        assert!((f - 0.25).abs() < 1e-12, "{f}");
    }
}
