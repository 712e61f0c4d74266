//! Closest point on a mesh, through an R*-tree of triangles (rstar).

use rstar::{PointDistance, RTree, RTreeObject, AABB};

use super::{add, dot, scale3, sub, Mesh, SurfacePoint, Vec3};

#[derive(Clone)]
struct Tri {
    f: u32,
    p: [Vec3; 3],
}

impl RTreeObject for Tri {
    type Envelope = AABB<[f64; 3]>;
    fn envelope(&self) -> Self::Envelope {
        let lo = [0, 1, 2].map(|k| self.p[0][k].min(self.p[1][k]).min(self.p[2][k]));
        let hi = [0, 1, 2].map(|k| self.p[0][k].max(self.p[1][k]).max(self.p[2][k]));
        AABB::from_corners(lo, hi)
    }
}

impl PointDistance for Tri {
    fn distance_2(&self, q: &[f64; 3]) -> f64 {
        let (c, _) = closest_on_triangle(*q, &self.p);
        let d = sub(c, *q);
        dot(d, d)
    }
}

/// Closest point of triangle `p` to `q`, and its barycentric coordinates
/// (Ericson, *Real-Time Collision Detection*, 5.1.5).
pub fn closest_on_triangle(q: Vec3, p: &[Vec3; 3]) -> (Vec3, [f64; 3]) {
    let [a, b, c] = *p;
    let ab = sub(b, a);
    let ac = sub(c, a);
    let ap = sub(q, a);
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, [1.0, 0.0, 0.0]);
    }
    let bp = sub(q, b);
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (b, [0.0, 1.0, 0.0]);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (add(a, scale3(ab, v)), [1.0 - v, v, 0.0]);
    }
    let cp = sub(q, c);
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (c, [0.0, 0.0, 1.0]);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (add(a, scale3(ac, w)), [1.0 - w, 0.0, w]);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (add(b, scale3(sub(c, b), w)), [0.0, 1.0 - w, w]);
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    (
        add(a, add(scale3(ab, v), scale3(ac, w))),
        [1.0 - v - w, v, w],
    )
}

/// A closest-point query structure over a mesh's faces.
#[derive(Clone)]
pub struct ClosestPoint {
    tree: RTree<Tri>,
}

impl std::fmt::Debug for ClosestPoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClosestPoint")
            .field("faces", &self.tree.size())
            .finish()
    }
}

impl ClosestPoint {
    pub fn new(mesh: &Mesh) -> Self {
        let tris = (0..mesh.faces.len())
            .map(|f| Tri {
                f: f as u32,
                p: mesh.corners(f),
            })
            .collect();
        ClosestPoint {
            tree: RTree::bulk_load(tris),
        }
    }

    /// The closest point of the mesh to `q` (as face + barycentrics) and its distance.
    pub fn query(&self, q: Vec3) -> Option<(SurfacePoint, f64)> {
        let t = self.tree.nearest_neighbor(q)?;
        let (c, bary) = closest_on_triangle(q, &t.p);
        Some((
            SurfacePoint::Face { f: t.f, bary },
            dot(sub(c, q), sub(c, q)).sqrt(),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes;

    #[test]
    fn closest_point_on_sphere_is_radial_and_lies_on_mesh() {
        let m = shapes::icosphere(3);
        let cp = ClosestPoint::new(&m);
        for q in [[2.0, 0.3, -0.1], [0.0, -0.2, 0.1], [-0.5, 0.5, 0.5]] {
            let (sp, d) = cp.query(q).expect("hit");
            let p = sp.position(&m);
            let r = dot(q, q).sqrt();
            assert!((d - (r - 1.0).abs()).abs() < 0.02, "d={d} r={r}");
            // Brute force agrees.
            let best = (0..m.faces.len())
                .map(|f| {
                    let (c, _) = closest_on_triangle(q, &m.corners(f));
                    dot(sub(c, q), sub(c, q)).sqrt()
                })
                .fold(f64::INFINITY, f64::min);
            assert!((best - d).abs() < 1e-12);
            assert!((dot(sub(p, q), sub(p, q)).sqrt() - d).abs() < 1e-12);
        }
    }
}
