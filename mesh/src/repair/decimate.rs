//! Decimation of a large repaired surface for the expensive stages: meshoptimizer's edge-collapse
//! simplifier (the maintained `meshopt` crate), which keeps a subset of the vertices where they are.
//! The result is again a [`Repaired`] of the same file: a decimated face over a fill counts as fill,
//! any other converts to the file through the closest point of the real surface.

use std::collections::HashMap;

use super::{RepairAction, RepairKind, Repaired, FILL, SPLIT};
use crate::closest::ClosestPoint;
use crate::{add, scale3, Mesh, SurfacePoint};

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
    let d = Mesh::new(vertices, faces);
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
        let diag = {
            let (lo, hi) = clean.bounds();
            dist(lo, hi)
        };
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
