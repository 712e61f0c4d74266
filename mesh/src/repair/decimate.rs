//! Decimation of a large repaired surface for the expensive stages: meshoptimizer's edge-collapse
//! simplifier (the maintained `meshopt` crate), which keeps a subset of the vertices where they are.
//! The result is again a [`Repaired`] of the same file: a decimated face over a fill counts as fill,
//! any other converts to the file through the closest point of the real surface.

use std::collections::HashMap;

use super::{RepairAction, RepairKind, Repaired, FILL, SPLIT};
use crate::closest::ClosestPoint;
use crate::{add, scale3, Mesh, SurfacePoint, Vec3};

/// `m` simplified to about `target_faces` faces, and each vertex's index in `m` ([`FILL`] for one
/// added by repairing the result); `None` when no closed genus-0 surface came out.
pub fn simplify(m: &Mesh, target_faces: usize) -> Option<(Mesh, Vec<u32>)> {
    let pos: Vec<[f32; 3]> = m.vertices_f32();
    let adapter = meshopt::VertexDataAdapter::new(meshopt::typed_to_bytes(&pos), 12, 0).ok()?;
    let indices: Vec<u32> = m.faces.iter().flatten().copied().collect();
    let out = meshopt::simplify(
        &indices,
        &adapter,
        3 * target_faces,
        1.0,
        meshopt::SimplifyOptions::None,
        None,
    );
    let mut index: HashMap<u32, u32> = HashMap::new();
    let mut source = Vec::new();
    let faces: Vec<[u32; 3]> = out
        .chunks_exact(3)
        .map(|t| {
            [0, 1, 2].map(|k| {
                *index.entry(t[k]).or_insert_with(|| {
                    source.push(t[k]);
                    (source.len() - 1) as u32
                })
            })
        })
        .collect();
    let vertices = source.iter().map(|&v| m.vertices[v as usize]).collect();
    let mut d = Mesh::new(vertices, faces);
    flip_to_delaunay(&mut d, FLAT_DEGREES);
    if crate::validate(&d).is_genus0_surface() {
        return Some((d, source));
    }
    // Collapses can pinch thin parts into duplicate faces and fins: repair those as on load (a
    // vertex the repair adds has no source).
    match super::repair(&d, &super::RepairSettings::default()) {
        Ok(r) => {
            let source = r
                .vertex_origin
                .iter()
                .map(|&o| if o == FILL { FILL } else { source[o as usize] })
                .collect();
            Some((r.mesh, source))
        }
        Err(e) => {
            tracing::warn!(
                "decimation to {target_faces} faces gave no closed genus-0 surface ({e})"
            );
            None
        }
    }
}

/// Edges flipped only where their two faces are this close to coplanar (degrees between normals).
pub const FLAT_DEGREES: f64 = 12.0;

/// Flip edges of a closed mesh whose opposite angles add up to more than π (not Delaunay) where
/// the two faces are within `flat_degrees` of coplanar and the flip keeps both faces facing the
/// same way and the mesh manifold: the edge collapses leave slivers, which the layout and the
/// map's fold measures handle badly. The vertices do not move; a few passes, each over every edge.
pub fn flip_to_delaunay(m: &mut Mesh, flat_degrees: f64) -> usize {
    use crate::{cross, dot, normalize, sub};
    let cos_flat = flat_degrees.to_radians().cos();
    // The unit normal of a triangle, `None` for a degenerate one.
    let unit_normal = |a, b, c| {
        let n = normalize(cross(sub(b, a), sub(c, a)));
        (n != [0.0; 3]).then_some(n)
    };
    let mut owner: HashMap<(u32, u32), u32> = HashMap::with_capacity(3 * m.faces.len());
    for (f, t) in m.faces.iter().enumerate() {
        for k in 0..3 {
            owner.insert((t[k], t[(k + 1) % 3]), f as u32);
        }
    }
    let mut flips = 0;
    for _pass in 0..8 {
        let mut changed = 0;
        for f1 in 0..m.faces.len() {
            for k in 0..3 {
                let t1 = m.faces[f1];
                let (u, v, a) = (t1[k], t1[(k + 1) % 3], t1[(k + 2) % 3]);
                let Some(&f2) = owner.get(&(v, u)) else {
                    continue;
                };
                let t2 = m.faces[f2 as usize];
                let Some(j) = (0..3).find(|&j| t2[j] == v && t2[(j + 1) % 3] == u) else {
                    continue;
                };
                let b = t2[(j + 2) % 3];
                if a == b || owner.contains_key(&(a, b)) || owner.contains_key(&(b, a)) {
                    continue;
                }
                let p = |i: u32| m.vertices[i as usize];
                if corner_angle(p(a), p(u), p(v)) + corner_angle(p(b), p(v), p(u))
                    <= std::f64::consts::PI + 1e-9
                {
                    continue;
                }
                let (Some(n1), Some(n2)) =
                    (unit_normal(p(u), p(v), p(a)), unit_normal(p(v), p(u), p(b)))
                else {
                    continue;
                };
                if dot(n1, n2) < cos_flat {
                    continue;
                }
                // The new faces (a, b, v) and (b, a, u) must face as the old ones did.
                let (Some(m1), Some(m2)) =
                    (unit_normal(p(a), p(b), p(v)), unit_normal(p(b), p(a), p(u)))
                else {
                    continue;
                };
                if dot(m1, n1) < cos_flat || dot(m2, n1) < cos_flat {
                    continue;
                }
                m.faces[f1] = [a, b, v];
                m.faces[f2 as usize] = [b, a, u];
                owner.remove(&(u, v));
                owner.remove(&(v, u));
                for (e, f) in [
                    ((a, b), f1 as u32),
                    ((b, v), f1 as u32),
                    ((v, a), f1 as u32),
                    ((b, a), f2),
                    ((a, u), f2),
                    ((u, b), f2),
                ] {
                    owner.insert(e, f);
                }
                changed += 1;
            }
        }
        flips += changed;
        if changed == 0 {
            break;
        }
    }
    flips
}

/// The angle (radians) at corner `p` of the triangle (p, a, b).
fn corner_angle(p: Vec3, a: Vec3, b: Vec3) -> f64 {
    let (u, v) = (crate::sub(a, p), crate::sub(b, p));
    crate::norm(crate::cross(u, v)).atan2(crate::dot(u, v))
}

/// `r` decimated to about `target_faces` faces (see the module); `None` when simplifying gives no
/// closed genus-0 surface.
pub fn decimate(r: &Repaired, target_faces: usize) -> Option<Repaired> {
    let (mesh, source) = simplify(&r.mesh, target_faces)?;
    let tree = ClosestPoint::new(&r.mesh);
    let mut face_origin = Vec::with_capacity(mesh.faces.len());
    for f in 0..mesh.faces.len() {
        let [a, b, c] = mesh.corners(f);
        let centroid = scale3(add(add(a, b), c), 1.0 / 3.0);
        let o = match tree.query(centroid) {
            Some((SurfacePoint::Face { f: g, .. }, _)) => r.face_origin[g as usize],
            _ => FILL,
        };
        face_origin.push(o);
    }
    let vertex_origin: Vec<u32> = source
        .iter()
        .map(|&v| {
            if v == FILL {
                FILL
            } else {
                r.vertex_origin[v as usize]
            }
        })
        .collect();
    // Each file vertex takes the decimated vertex nearest its place on the repaired surface.
    let pts: Vec<rstar::primitives::GeomWithData<[f64; 3], u32>> = mesh
        .vertices
        .iter()
        .enumerate()
        .map(|(i, p)| rstar::primitives::GeomWithData::new(*p, i as u32))
        .collect();
    let near = rstar::RTree::bulk_load(pts);
    let vertex_of_file = r
        .vertex_of_file
        .iter()
        .map(|&v| {
            near.nearest_neighbor(r.mesh.vertices[v as usize])
                .map_or(0, |p| p.data)
        })
        .collect();
    let mut log = r.log.clone();
    log.push(RepairAction {
        kind: RepairKind::Decimated,
        count: mesh.faces.len(),
        what: format!(
            "decimated from {} to {} faces for the stages (meshoptimizer); the tables are evaluated at every vertex of the file",
            r.mesh.faces.len(),
            mesh.faces.len()
        ),
        at: Vec::new(),
    });
    let nf = mesh.faces.len();
    Some(Repaired {
        mesh,
        file: r.file.clone(),
        vertex_origin,
        vertex_of_file,
        kept: r.kept.clone(),
        face_origin,
        face_corner: vec![SPLIT; nf],
        log,
        real_file_faces: r.real_file_faces.clone(),
        file_faces: Default::default(),
        repaired_faces: Default::default(),
        face_of_file: Default::default(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::correspondence::FacePoint;
    use crate::repair::{repair, RepairSettings};
    use crate::{defects, dist, shapes, validate};

    /// The worst angle of each face (degrees, the largest of its three).
    fn largest_angles(m: &Mesh) -> Vec<f64> {
        (0..m.faces.len())
            .map(|f| {
                let c = m.corners(f);
                (0..3)
                    .map(|k| corner_angle(c[k], c[(k + 1) % 3], c[(k + 2) % 3]).to_degrees())
                    .fold(0.0, f64::max)
            })
            .collect()
    }

    #[test]
    fn flips_remove_slivers_of_a_decimated_mesh_and_keep_it_closed() {
        let m = shapes::blob(5);
        let (pos, idx): (Vec<[f32; 3]>, Vec<u32>) = (
            m.vertices_f32(),
            m.faces.iter().flatten().copied().collect(),
        );
        let adapter =
            meshopt::VertexDataAdapter::new(meshopt::typed_to_bytes(&pos), 12, 0).expect("adapter");
        let out = meshopt::simplify(
            &idx,
            &adapter,
            3 * 2000,
            1.0,
            meshopt::SimplifyOptions::None,
            None,
        );
        let raw = Mesh::new(
            m.vertices.clone(),
            out.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect(),
        );
        let obtuse = |m: &Mesh| largest_angles(m).iter().filter(|&&a| a > 120.0).count();
        let mut flipped = raw.clone();
        let n = flip_to_delaunay(&mut flipped, FLAT_DEGREES);
        eprintln!(
            "{n} flips; faces over 120°: {} → {}",
            obtuse(&raw),
            obtuse(&flipped)
        );
        assert!(n > 0 && 2 * obtuse(&flipped) < obtuse(&raw));
        // Converged, still closed and of genus 0 on the used vertices, the area nearly the same.
        assert_eq!(flip_to_delaunay(&mut flipped, FLAT_DEGREES), 0);
        let (used, _) = simplify(&m, 2000).expect("simplify");
        assert!(validate(&used).is_genus0_surface());
        assert!((flipped.area() - raw.area()).abs() < 0.01 * raw.area());
    }

    #[test]
    fn a_holed_scan_decimates_to_a_closed_surface_that_maps_back_to_the_file() {
        let clean = shapes::blob(5);
        let scan = defects::scan(&clean, &defects::ScanDamage::default());
        let r = repair(&scan, &RepairSettings::for_scans()).expect("repair");
        let fills = r.fill_faces();
        let Some(d) = decimate(&r, 2000) else {
            panic!("decimation failed")
        };
        assert!(validate(&d.mesh).is_genus0_surface());
        assert!(
            (1500..=2100).contains(&d.mesh.faces.len()),
            "{}",
            d.mesh.faces.len()
        );
        assert_eq!(d.log.last().map(|a| a.kind), Some(RepairKind::Decimated));
        // Some decimated faces lie over fills, most over real surface.
        let over_fill = d.face_origin.iter().filter(|&&o| o == FILL).count();
        assert!(fills > 0 && over_fill > 0 && over_fill * 10 < d.mesh.faces.len());
        // A point of the decimated surface lands on the file's real surface nearby.
        let diag = clean.diagonal();
        for f in (0..d.mesh.faces.len()).step_by(97) {
            let p = FacePoint::new(f as u32, [0.2, 0.3, 0.5]);
            let (q, in_hole) = d.to_file(p);
            assert_eq!(in_hole, d.is_fill(f as u32));
            let x = SurfacePoint::Face {
                f: p.face,
                bary: p.bary,
            }
            .position(&d.mesh);
            let y = SurfacePoint::Face {
                f: q.face,
                bary: q.bary,
            }
            .position(&d.file);
            if !in_hole {
                assert!(dist(x, y) < 0.02 * diag, "{}", dist(x, y) / diag);
            }
        }
    }
}
