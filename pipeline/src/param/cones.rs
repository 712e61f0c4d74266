//! Cones from fuzzy matches (thesis §4.2.6): count matches per (region of A, region of B), solve a
//! maximum-weight bipartite assignment on the strongest part of that sparse matrix, rank the assigned
//! pairs by count and take three greedily whose mutual geodesic distance — mean over both shapes,
//! ÷ √area — is at least τ. The most central of the three is the root.
//!
//! Regions: single faces as in the thesis (`patches = 0`), or geodesic Voronoi patches around
//! farthest-point seeds, which pool the sparse counts of 224² renders (measured in docs/BENCHMARKS.md).

use std::collections::HashMap;

use pathfinding::prelude::{kuhn_munkres, Matrix};

use super::cut::Cones;
use super::ParamError;
use crate::geodesic::SteinerGeodesics;
use crate::matching::{Correspondence, FacePoint};
use crate::mesh::graph::edge_dijkstra;
use crate::mesh::topology::{Topology, NONE};
use crate::mesh::{dist, Mesh, SurfacePoint, Vec3};

#[derive(Clone, Debug, serde::Serialize)]
pub struct ConeSettings {
    /// Least mean geodesic distance between cones, ÷ √area (thesis: 0.3).
    pub tau: f64,
    /// Regions per shape for counting (0 = faces, as the thesis).
    pub patches: usize,
    /// Strongest (region, region) entries kept for the assignment problem.
    pub candidates: usize,
}

impl Default for ConeSettings {
    fn default() -> Self {
        // 64 measured best on SMAL_r with real fuzzy matches (semmap bench cones; docs/BENCHMARKS.md).
        ConeSettings {
            tau: 0.3,
            patches: 64,
            candidates: 400,
        }
    }
}

/// Three corresponding cones on A and B.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct ConePick {
    pub a: Cones,
    pub b: Cones,
    /// Match counts of the chosen pairs (root, a, c).
    pub counts: [u32; 3],
    /// Mean normalized geodesic distances root–a, root–c, a–c.
    pub distances: [f64; 3],
    /// τ used (lowered from the setting, with a warning, when too few pairs were far enough apart).
    pub tau: f64,
    /// Assigned (region, region) pairs that were ranked (landmark triples, for landmark cones).
    pub ranked: usize,
    /// The cones are three of the user's landmarks ([`landmark_cone_options`]).
    #[serde(default)]
    pub landmarks: bool,
}

/// Region label per face: farthest-point Voronoi patches (`n` of them), or the face itself.
pub fn face_regions(mesh: &Mesh, topo: &Topology, n: usize) -> Vec<u32> {
    if n == 0 || n >= mesh.faces.len() {
        return (0..mesh.faces.len() as u32).collect();
    }
    let nv = mesh.vertices.len();
    let mut d = vec![f64::INFINITY; nv];
    let mut label = vec![NONE; nv];
    let mut seed = mesh.faces[0][0];
    for id in 0..n as u32 {
        label[seed as usize] = id;
        edge_dijkstra(
            mesh,
            topo,
            seed,
            &mut d,
            |_| true,
            None,
            |w, _| label[w as usize] = id,
        );
        let far = (0..nv)
            .filter(|&v| label[v] != NONE)
            .max_by(|&x, &y| d[x].total_cmp(&d[y]));
        match far {
            Some(v) if d[v] > 0.0 => seed = v as u32,
            _ => break,
        }
    }
    mesh.faces.iter().map(|f| label[f[0] as usize]).collect()
}

/// The vertex nearest the medoid of some surface points.
fn medoid_vertex(mesh: &Mesh, pts: &[FacePoint]) -> u32 {
    let pos: Vec<Vec3> = pts.iter().map(|p| p.position(mesh)).collect();
    let best = (0..pos.len())
        .min_by(|&i, &j| {
            let si: f64 = pos.iter().map(|q| dist(pos[i], *q)).sum();
            let sj: f64 = pos.iter().map(|q| dist(pos[j], *q)).sum();
            si.total_cmp(&sj)
        })
        .unwrap_or(0);
    let p = pts[best];
    mesh.faces[p.face as usize][p.nearest_corner()]
}

/// Index of the most central of three points given pairwise distances [01, 02, 12].
fn most_central(d: [f64; 3]) -> usize {
    let sums = [d[0] + d[1], d[0] + d[2], d[1] + d[2]];
    (0..3)
        .min_by(|&x, &y| sums[x].total_cmp(&sums[y]))
        .unwrap_or(0)
}

fn order(tri: [u32; 3], root: usize) -> Cones {
    let others: Vec<u32> = (0..3).filter(|&i| i != root).map(|i| tri[i]).collect();
    Cones {
        root: tri[root],
        a: others[0],
        c: others[1],
    }
}

/// Pick three corresponding cones on A and B from fuzzy matches.
pub fn pick_cones(
    a: &Mesh,
    b: &Mesh,
    matches: &[Correspondence],
    s: &ConeSettings,
) -> Result<ConePick, ParamError> {
    let mut options = pick_cone_options(a, b, matches, s, 1)?;
    Ok(options.remove(0))
}

/// Up to `n` cone choices: the greedy pick, then the greedy pick that skips the best-ranked pair,
/// the two best, and so on (for when a pick's layouts fail). The first is [`pick_cones`]' choice.
pub fn pick_cone_options(
    a: &Mesh,
    b: &Mesh,
    matches: &[Correspondence],
    s: &ConeSettings,
    n: usize,
) -> Result<Vec<ConePick>, ParamError> {
    let (ta, tb) = (Topology::new(a), Topology::new(b));
    let (ra, rb) = (
        face_regions(a, &ta, s.patches),
        face_regions(b, &tb, s.patches),
    );
    let mut counts: HashMap<(u32, u32), (u32, f64)> = HashMap::new();
    for m in matches {
        let (Some(&x), Some(&y)) = (ra.get(m.a.face as usize), rb.get(m.b.face as usize)) else {
            return Err(ParamError::MatchOffMesh {
                a: m.a.face,
                b: m.b.face,
            });
        };
        let e = counts.entry((x, y)).or_default();
        e.0 += 1;
        e.1 += m.similarity as f64;
    }
    let mut entries: Vec<((u32, u32), (u32, f64))> = counts.iter().map(|(&k, &v)| (k, v)).collect();
    entries.sort_by(|x, y| {
        y.1 .0
            .cmp(&x.1 .0)
            .then(y.1 .1.total_cmp(&x.1 .1))
            .then(x.0.cmp(&y.0))
    });
    entries.truncate(s.candidates);
    let mut rows: Vec<u32> = entries.iter().map(|e| e.0 .0).collect();
    let mut cols: Vec<u32> = entries.iter().map(|e| e.0 .1).collect();
    rows.sort_unstable();
    rows.dedup();
    cols.sort_unstable();
    cols.dedup();
    if rows.is_empty() {
        return Err(ParamError::NoMatches);
    }
    // Maximum-weight assignment (kuhn_munkres wants rows ≤ columns).
    let transpose = rows.len() > cols.len();
    let (r, c) = if transpose {
        (&cols, &rows)
    } else {
        (&rows, &cols)
    };
    let weight = |i: u32, j: u32| -> i64 {
        let key = if transpose { (j, i) } else { (i, j) };
        counts.get(&key).map_or(0, |v| v.0 as i64)
    };
    let mut w = Matrix::new(r.len(), c.len(), 0i64);
    for (i, &x) in r.iter().enumerate() {
        for (j, &y) in c.iter().enumerate() {
            w[(i, j)] = weight(x, y);
        }
    }
    let (_, assign) = kuhn_munkres(&w);
    let mut pairs: Vec<((u32, u32), (u32, f64))> = assign
        .iter()
        .enumerate()
        .map(|(i, &j)| {
            if transpose {
                (c[j], r[i])
            } else {
                (r[i], c[j])
            }
        })
        .filter_map(|k| counts.get(&k).map(|&v| (k, v)))
        .collect();
    pairs.sort_by(|x, y| {
        y.1 .0
            .cmp(&x.1 .0)
            .then(y.1 .1.total_cmp(&x.1 .1))
            .then(x.0.cmp(&y.0))
    });

    // Candidate cone vertices per ranked pair.
    let mut members: HashMap<(u32, u32), Vec<usize>> =
        pairs.iter().map(|p| (p.0, Vec::new())).collect();
    for (i, m) in matches.iter().enumerate() {
        if let Some(list) = members.get_mut(&(ra[m.a.face as usize], rb[m.b.face as usize])) {
            list.push(i);
        }
    }
    let cands: Vec<(u32, u32, u32)> = pairs
        .iter()
        .map(|(k, (n, _))| {
            let ms = &members[k];
            let step = ms.len().div_ceil(200).max(1);
            let pa: Vec<FacePoint> = ms.iter().step_by(step).map(|&i| matches[i].a).collect();
            let pb: Vec<FacePoint> = ms.iter().step_by(step).map(|&i| matches[i].b).collect();
            (medoid_vertex(a, &pa), medoid_vertex(b, &pb), *n)
        })
        .collect();

    // Steiner-point geodesics (< 1% off exact), not the heat method: on TOSCA's meshes heat
    // distances far from the source are off by up to 47% (mean 10%) at t = h².
    let (ha, hb) = (SteinerGeodesics::new(a, 2)?, SteinerGeodesics::new(b, 2)?);
    let (sa, sb) = (a.area().sqrt(), b.area().sqrt());
    let greedy = |skip: usize, tau: f64| -> Result<Result<ConePick, usize>, ParamError> {
        // Greedy in rank order; a distance field (both shapes) per accepted cone.
        let mut chosen: Vec<usize> = Vec::new();
        let mut fields: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
        for (ci, &(va, vb, _)) in cands.iter().enumerate().skip(skip) {
            if chosen.len() == 3 {
                break;
            }
            let far = fields
                .iter()
                .all(|(da, db)| 0.5 * (da[va as usize] / sa + db[vb as usize] / sb) >= tau);
            if far {
                chosen.push(ci);
                fields.push((
                    ha.distance(&SurfacePoint::Vertex(va))?,
                    hb.distance(&SurfacePoint::Vertex(vb))?,
                ));
            }
        }
        if chosen.len() < 3 {
            return Ok(Err(chosen.len()));
        }
        let dm = |i: usize, j: usize| {
            let (va, vb, _) = cands[chosen[j]];
            0.5 * (fields[i].0[va as usize] / sa + fields[i].1[vb as usize] / sb)
        };
        let d = [dm(0, 1), dm(0, 2), dm(1, 2)];
        let root = most_central(d);
        let tri = |f: &dyn Fn(&(u32, u32, u32)) -> u32| [0, 1, 2].map(|i| f(&cands[chosen[i]]));
        let (cone_a, cone_b, n) = (tri(&|c| c.0), tri(&|c| c.1), tri(&|c| c.2));
        let pd = |x: usize, y: usize| match (x.min(y), x.max(y)) {
            (0, 1) => d[0],
            (0, 2) => d[1],
            _ => d[2],
        };
        let o: Vec<usize> = (0..3).filter(|&i| i != root).collect();
        Ok(Ok(ConePick {
            a: order(cone_a, root),
            b: order(cone_b, root),
            counts: [n[root], n[o[0]], n[o[1]]],
            distances: [pd(root, o[0]), pd(root, o[1]), pd(o[0], o[1])],
            tau,
            ranked: cands.len(),
            landmarks: false,
        }))
    };
    let mut tau = s.tau;
    let first = loop {
        match greedy(0, tau)? {
            Ok(p) => break p,
            Err(found) => {
                if tau < 0.1 {
                    return Err(ParamError::ConesTooClose {
                        found,
                        candidates: cands.len(),
                        tau,
                    });
                }
                tau *= 0.7;
                tracing::warn!(
                    "cones: fewer than 3 matched pairs at least τ apart; lowering τ to {tau:.3}"
                );
            }
        }
    };
    let mut out = vec![first];
    let mut skip = 1;
    while out.len() < n && skip < cands.len() {
        if let Ok(p) = greedy(skip, tau)? {
            if !out.iter().any(|q| q.a == p.a && q.b == p.b) {
                out.push(p);
            }
        }
        skip += 1;
    }
    Ok(out)
}

/// Three cones spread over one surface by farthest-point sampling on geodesic distance (for a shape
/// without matches, e.g. a single-shape parametrization): the root is the most central.
pub fn farthest_cones(mesh: &Mesh) -> Result<Cones, ParamError> {
    Ok(spread_cone_triples(mesh, 3)?[0])
}

/// Cone triples from the first `k` farthest-point samples (the first sample is the farthest from an
/// arbitrary vertex), every triple of them ordered by its smallest pairwise geodesic distance, most
/// spread first; the root of each is its most central point.
pub fn spread_cone_triples(mesh: &Mesh, k: usize) -> Result<Vec<Cones>, ParamError> {
    let geo = SteinerGeodesics::new(mesh, 2)?;
    let used = used_vertices(mesh);
    let argmax = |d: &[f64]| -> u32 {
        (0..d.len())
            .filter(|&v| used[v])
            .max_by(|&x, &y| d[x].total_cmp(&d[y]))
            .unwrap_or(0) as u32
    };
    let d0 = geo.distance(&SurfacePoint::Vertex(mesh.faces[0][0]))?;
    let mut pts = vec![argmax(&d0)];
    let mut fields = vec![geo.distance(&SurfacePoint::Vertex(pts[0]))?];
    let mut dmin = fields[0].clone();
    while pts.len() < k.max(3) {
        let p = argmax(&dmin);
        let d = geo.distance(&SurfacePoint::Vertex(p))?;
        dmin.iter_mut().zip(&d).for_each(|(m, x)| *m = m.min(*x));
        pts.push(p);
        fields.push(d);
    }
    let mut triples = Vec::new();
    for i in 0..pts.len() {
        for j in i + 1..pts.len() {
            for l in j + 1..pts.len() {
                let d = [
                    fields[i][pts[j] as usize],
                    fields[i][pts[l] as usize],
                    fields[j][pts[l] as usize],
                ];
                let spread = d[0].min(d[1]).min(d[2]);
                triples.push((spread, order([pts[i], pts[j], pts[l]], most_central(d))));
            }
        }
    }
    triples.sort_by(|x, y| y.0.total_cmp(&x.0));
    Ok(triples.into_iter().map(|t| t.1).collect())
}

fn used_vertices(mesh: &Mesh) -> Vec<bool> {
    let mut used = vec![false; mesh.vertices.len()];
    for f in &mesh.faces {
        for &v in f {
            used[v as usize] = true;
        }
    }
    used
}

/// Cone choices from landmark pairs (user correspondences, exact where the fuzzy matches are not):
/// every triple of landmarks, ranked by its smallest pairwise distance (the mean of both shapes'
/// Steiner geodesics ÷ √area), most spread first, each cone the landmark's nearest vertex; the root
/// of each triple its most central point. At most `n`; empty with fewer than three landmarks on
/// distinct vertices. `tau` of each pick is its smallest distance (compare with
/// [`ConeSettings::tau`] to judge whether the landmarks are spread enough to serve as cones).
pub fn landmark_cone_options(
    a: &Mesh,
    b: &Mesh,
    landmarks: &[Correspondence],
    n: usize,
) -> Result<Vec<ConePick>, ParamError> {
    let corner = |m: &Mesh, p: &FacePoint| m.faces[p.face as usize][p.nearest_corner()];
    let mut verts: Vec<(u32, u32)> = Vec::new();
    for l in landmarks {
        let v = (corner(a, &l.a), corner(b, &l.b));
        if !verts.iter().any(|w| w.0 == v.0 || w.1 == v.1) {
            verts.push(v);
        }
    }
    // The cost is one distance field per landmark and shape: a dozen spread ones are plenty.
    verts.truncate(12);
    if verts.len() < 3 {
        return Ok(Vec::new());
    }
    let (ha, hb) = (SteinerGeodesics::new(a, 2)?, SteinerGeodesics::new(b, 2)?);
    let (sa, sb) = (a.area().sqrt(), b.area().sqrt());
    let mut fields = Vec::with_capacity(verts.len());
    for &(va, vb) in &verts {
        fields.push((
            ha.distance(&SurfacePoint::Vertex(va))?,
            hb.distance(&SurfacePoint::Vertex(vb))?,
        ));
    }
    let dm = |i: usize, j: usize| {
        let (va, vb) = verts[j];
        0.5 * (fields[i].0[va as usize] / sa + fields[i].1[vb as usize] / sb)
    };
    let mut triples = Vec::new();
    for i in 0..verts.len() {
        for j in i + 1..verts.len() {
            for k in j + 1..verts.len() {
                let d = [dm(i, j), dm(i, k), dm(j, k)];
                triples.push(([i, j, k], d));
            }
        }
    }
    triples.sort_by(|x, y| {
        let m = |d: &[f64; 3]| d.iter().copied().fold(f64::INFINITY, f64::min);
        m(&y.1).total_cmp(&m(&x.1)).then(x.0.cmp(&y.0))
    });
    let ranked = triples.len();
    Ok(triples
        .into_iter()
        .take(n)
        .map(|(t, d)| {
            let root = most_central(d);
            let pd = |x: usize, y: usize| match (x.min(y), x.max(y)) {
                (0, 1) => d[0],
                (0, 2) => d[1],
                _ => d[2],
            };
            let o: Vec<usize> = (0..3).filter(|&i| i != root).collect();
            ConePick {
                a: order(t.map(|i| verts[i].0), root),
                b: order(t.map(|i| verts[i].1), root),
                counts: [1, 1, 1],
                distances: [pd(root, o[0]), pd(root, o[1]), pd(o[0], o[1])],
                tau: d.iter().copied().fold(f64::INFINITY, f64::min),
                ranked,
                landmarks: true,
            }
        })
        .collect())
}
