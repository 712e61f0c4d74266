//! How consistent fuzzy matches are with one smooth map, and whether they are better explained by an orientation-preserving map than by an
//! orientation-reversing one (issue 20). A heading half a turn wrong pairs each view of A with the
//! view of B from the other side: the ViT still pairs head with head, but A's left flank with B's
//! right, so the matches then describe a mirror map. Near each match, the matches around it on A
//! and their partners on B fix a local linear map between the two tangent planes; the sign of its
//! determinant (outward normals on both meshes) says which.
//!
//! The measure per match is the signed conformality 2·det(C)/‖C‖²_F ∈ [−1, 1] of the local
//! cross-covariance C = Σ u·xᵀ (x: a neighbour's offset on A's tangent plane, u: its partner's on
//! B's): +1 for a similarity, −1 for a mirrored similarity, near 0 for noise or a collapse.

use rayon::prelude::*;
use rstar::{primitives::GeomWithData, RTree};

use crate::matching::Correspondence;
use crate::mesh::{cross, dot, normalize, sub, Mesh, Vec3};

/// Least neighbours (on both sides) for a match to vote.
const MIN_NEIGHBOURS: usize = 5;

/// How consistent a set of matches is with one smooth, orientation-preserving map
/// ([`consistency`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Consistency {
    /// Mean signed conformality over the matches that voted, in [−1, 1]: positive for an
    /// orientation-preserving map, negative for a mirror.
    pub handedness: f64,
    /// Share of the voting matches whose local map preserves orientation.
    pub preserving: f64,
    /// Matches that had enough neighbours on both shapes to vote.
    pub voted: usize,
    /// Mean share of a match's neighbours on A whose partners are neighbours of its partner on
    /// B (one smooth map explains the matches: near 1; a mixture of two, lower).
    pub coherence: f64,
    /// The same question asked of all matches at once: sign(det C)·σ₃/σ₁ of the cross-covariance
    /// C of the match ends' positions (the best rigid fit's gain from a rotation over a mirror).
    pub global_handedness: f64,
}

impl Consistency {
    /// Radius of the neighbourhood on A, × √area(A) (on B × √area(B)).
    pub const RADIUS: f64 = 0.08;
}

/// The volume a closed mesh encloses, negative when its faces are oriented inward.
fn signed_volume(m: &Mesh) -> f64 {
    (0..m.faces.len())
        .map(|f| {
            let [p, q, r] = m.corners(f);
            dot(p, cross(q, r)) / 6.0
        })
        .sum()
}

/// Interpolated unit vertex normal at a match end.
fn normal_at(normals: &[Vec3], m: &Mesh, p: &crate::matching::FacePoint) -> Vec3 {
    normalize(p.blend(m, |v| normals[v]))
}

/// Two unit tangent vectors (t1, t2) with t1 × t2 = n.
fn frame(n: Vec3) -> (Vec3, Vec3) {
    let helper = if n[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let t1 = normalize(cross(helper, n));
    (t1, cross(n, t1))
}

/// The consistency of `matches` from `a` to `b` (each mesh consistently oriented; inward ones are
/// turned outward by the sign of their enclosed volume): each match
/// with at least [`MIN_NEIGHBOURS`] other matches within [`Consistency::RADIUS`] on A whose partners
/// also lie within the radius on B votes with the signed conformality of the local linear map.
pub fn consistency(a: &Mesh, b: &Mesh, matches: &[Correspondence]) -> Consistency {
    // Normals turned outward where a mesh encloses negative volume (a consistently inward file).
    let outward = |m: &Mesh| {
        let sign = signed_volume(m).signum();
        m.vertex_normals()
            .into_iter()
            .map(|n| n.map(|x| sign * x))
            .collect::<Vec<_>>()
    };
    let (na, nb) = (outward(a), outward(b));
    let (ra, rb) = (
        Consistency::RADIUS * a.area().sqrt(),
        Consistency::RADIUS * b.area().sqrt(),
    );
    let ends: Vec<(Vec3, Vec3, Vec3, Vec3)> = matches
        .iter()
        .map(|m| {
            (
                m.a.position(a),
                normal_at(&na, a, &m.a),
                m.b.position(b),
                normal_at(&nb, b, &m.b),
            )
        })
        .collect();
    let tree = RTree::bulk_load(
        ends.iter()
            .enumerate()
            .map(|(i, e)| GeomWithData::new(e.0, i))
            .collect(),
    );
    let votes: Vec<(Option<f64>, f64)> = ends
        .par_iter()
        .enumerate()
        .map(|(i, &(pa, nai, pb, nbi))| {
            let (ta, tb) = (frame(nai), frame(nbi));
            let mut c = [[0.0f64; 2]; 2];
            let (mut count, mut near_a) = (0usize, 0usize);
            for nbr in tree.locate_within_distance(pa, ra * ra) {
                let j = nbr.data;
                if j == i {
                    continue;
                }
                near_a += 1;
                let (da, db) = (sub(ends[j].0, pa), sub(ends[j].2, pb));
                if dot(db, db) > rb * rb {
                    continue;
                }
                let x = [dot(da, ta.0) / ra, dot(da, ta.1) / ra];
                let u = [dot(db, tb.0) / rb, dot(db, tb.1) / rb];
                for (r, cr) in c.iter_mut().enumerate() {
                    for (s, crs) in cr.iter_mut().enumerate() {
                        *crs += u[r] * x[s];
                    }
                }
                count += 1;
            }
            let frob = c.iter().flatten().map(|v| v * v).sum::<f64>();
            let vote = (count >= MIN_NEIGHBOURS && frob > 0.0)
                .then(|| 2.0 * (c[0][0] * c[1][1] - c[0][1] * c[1][0]) / frob);
            (vote, count as f64 / near_a.max(1) as f64)
        })
        .collect();
    let coherence = votes.iter().map(|v| v.1).sum::<f64>() / votes.len().max(1) as f64;
    let votes: Vec<f64> = votes.iter().filter_map(|v| v.0).collect();
    let voted = votes.len();
    let global = global_handedness(&ends);
    if voted == 0 {
        return Consistency {
            global_handedness: global,
            coherence,
            ..Default::default()
        };
    }
    Consistency {
        handedness: votes.iter().sum::<f64>() / voted as f64,
        preserving: votes.iter().filter(|&&v| v > 0.0).count() as f64 / voted as f64,
        voted,
        global_handedness: global,
        coherence,
    }
}

/// How well the matches agree with an intrinsic point signature ([`crate::mesh::spectral::signature`]
/// of each shape, `#V × scales`): per scale, the rank correlation (Spearman) over the matches of
/// the signature at the A end with the one at the B end, averaged over the scales. In [−1, 1]: near
/// 1 where matched points are alike in how the surface lies around them (tip with tip, waist with
/// waist), near 0 for matches at random. Issue 20's question of a half-turned heading: it pairs
/// A's head with B's rump, which the ViT may find alike in image position but the geometry does
/// not.
pub fn signature_agreement(
    a: &Mesh,
    sig_a: &faer::Mat<f64>,
    b: &Mesh,
    sig_b: &faer::Mat<f64>,
    matches: &[Correspondence],
) -> f64 {
    let scales = sig_a.ncols().min(sig_b.ncols());
    if matches.len() < 3 || scales == 0 {
        return 0.0;
    }
    let at = |m: &Mesh, s: &faer::Mat<f64>, p: &crate::matching::FacePoint, c: usize| {
        m.faces.get(p.face as usize).map_or(0.0, |&f| {
            crate::mesh::correspondence::blend(f, p.bary, |v| [s[(v, c)]])[0]
        })
    };
    let per_scale: Vec<f64> = (0..scales)
        .into_par_iter()
        .map(|c| {
            let xa: Vec<f64> = matches.iter().map(|m| at(a, sig_a, &m.a, c)).collect();
            let xb: Vec<f64> = matches.iter().map(|m| at(b, sig_b, &m.b, c)).collect();
            pearson(&ranks(&xa), &ranks(&xb))
        })
        .collect();
    per_scale.iter().sum::<f64>() / scales as f64
}

/// Ranks 0..n of the values (ties in input order; the signatures are continuous).
fn ranks(x: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..x.len()).collect();
    order.sort_by(|&i, &j| x[i].total_cmp(&x[j]));
    let mut r = vec![0.0; x.len()];
    for (k, &i) in order.iter().enumerate() {
        r[i] = k as f64;
    }
    r
}

fn pearson(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len().max(1) as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    if sxx > 0.0 && syy > 0.0 {
        sxy / (sxx * syy).sqrt()
    } else {
        0.0
    }
}

/// sign(det M)·σ₃/σ₁ of the least-squares affine map M from A's match ends to B's
/// (M = C·Σ⁻¹: C the cross-covariance, Σ the covariance of A's ends).
fn global_handedness(ends: &[(Vec3, Vec3, Vec3, Vec3)]) -> f64 {
    let n = ends.len().max(1) as f64;
    let mut ma = [0.0; 3];
    let mut mb = [0.0; 3];
    for e in ends {
        for d in 0..3 {
            ma[d] += e.0[d] / n;
            mb[d] += e.2[d] / n;
        }
    }
    let (mut c, mut sigma) = (faer::Mat::<f64>::zeros(3, 3), faer::Mat::<f64>::zeros(3, 3));
    for e in ends {
        let (x, u) = (sub(e.0, ma), sub(e.2, mb));
        for i in 0..3 {
            for j in 0..3 {
                c[(i, j)] += u[i] * x[j] / n;
                sigma[(i, j)] += x[i] * x[j] / n;
            }
        }
    }
    if sigma.determinant().abs() < 1e-300 {
        return 0.0;
    }
    use faer::linalg::solvers::Solve;
    // Mᵀ = Σ⁻¹·Cᵀ (Σ symmetric): the same determinant and singular values as M.
    let mt = sigma.partial_piv_lu().solve(c.transpose());
    let Ok(sv) = mt.singular_values() else {
        return 0.0;
    };
    let (hi, lo) = (sv[0].max(sv[2]), sv[0].min(sv[2]));
    if hi > 0.0 {
        mt.determinant().signum() * lo / hi
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::matching::FacePoint;

    fn matches_by(m: &Mesh, f: impl Fn(Vec3) -> Vec3) -> Vec<Correspondence> {
        // Every vertex of m matched to the vertex nearest f(vertex) (on the same sphere).
        let tree = RTree::bulk_load(
            m.vertices
                .iter()
                .enumerate()
                .map(|(i, &v)| GeomWithData::new(v, i))
                .collect(),
        );
        let topo = crate::mesh::Topology::new(m);
        let corner = |v: usize| {
            let (f, bary) = crate::mesh::SurfacePoint::Vertex(v as u32)
                .in_face(m, &topo)
                .expect("every vertex is in a face");
            FacePoint::new(f, bary)
        };
        (0..m.vertices.len())
            .map(|v| {
                let target = tree
                    .nearest_neighbor(f(m.vertices[v]))
                    .expect("nonempty")
                    .data;
                Correspondence {
                    a: corner(v),
                    b: corner(target),
                    view: 0,
                    similarity: 1.0,
                }
            })
            .collect()
    }

    #[test]
    fn a_rotation_preserves_and_a_mirror_reverses() {
        let m = crate::mesh::shapes::icosphere(4);
        let turn = |p: Vec3| [-p[0], p[1], -p[2]]; // half a turn about y
        let mirror = |p: Vec3| [-p[0], p[1], p[2]]; // left for right
        let rot = consistency(&m, &m, &matches_by(&m, turn));
        let mir = consistency(&m, &m, &matches_by(&m, mirror));
        assert!(rot.voted > m.vertices.len() / 2, "{rot:?}");
        // Snapping to the nearest vertex is the noise here; the sign is what must hold.
        assert!(rot.handedness > 0.5 && rot.preserving > 0.97, "{rot:?}");
        assert!(mir.handedness < -0.5 && mir.preserving < 0.03, "{mir:?}");
        // The affine fit of all matches: a rotation (σ₃/σ₁ = 1) against a mirror.
        assert!(
            rot.global_handedness > 0.95 && mir.global_handedness < -0.95,
            "{rot:?} {mir:?}"
        );
        // An inward-oriented copy of B says the same.
        let mut inward = m.clone();
        for f in &mut inward.faces {
            f.swap(1, 2);
        }
        let rot_in = consistency(&m, &inward, &matches_by(&m, turn));
        assert!(rot_in.handedness > 0.5, "{rot_in:?}");
    }

    /// An egg with a long end and a short one: matched to itself point for point its signatures
    /// agree; matched half a turn round (long end onto short end, as a half-turned heading pairs
    /// head with rump) much less.
    #[test]
    fn signatures_tell_a_half_turn_from_the_right_map() {
        let sphere = crate::mesh::shapes::icosphere(4);
        let same = matches_by(&sphere, |p| p);
        let turned = matches_by(&sphere, |p| [-p[0], p[1], -p[2]]);
        let mut egg = sphere.clone();
        for v in &mut egg.vertices {
            v[0] *= if v[0] > 0.0 { 4.0 } else { 1.5 };
        }
        let basis = crate::mesh::spectral::laplace_basis(&egg, 40).expect("basis");
        for kind in [
            crate::mesh::spectral::Signature::Heat,
            crate::mesh::spectral::Signature::Wave,
        ] {
            let sig = crate::mesh::spectral::signature(&basis, kind, 12);
            let right = signature_agreement(&egg, &sig, &egg, &sig, &same);
            let half = signature_agreement(&egg, &sig, &egg, &sig, &turned);
            eprintln!("{kind:?}: right {right:.3}, half-turn {half:.3}");
            // Both ends are hotter than the waist, so the half-turn keeps some rank agreement.
            assert!(
                right > 0.95 && half < right - 0.3,
                "{kind:?}: {right} {half}"
            );
        }
    }
}
