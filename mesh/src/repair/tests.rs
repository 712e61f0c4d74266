use super::*;
use crate::{dist, norm, shapes, validate};

fn kinds(r: &Repaired) -> Vec<RepairKind> {
    r.log.iter().map(|a| a.kind).collect()
}

/// Every repaired face with a file origin has the same corners (as positions) as its file face.
fn corners_agree(r: &Repaired) {
    for (f, face) in r.mesh.faces.iter().enumerate() {
        let o = r.face_origin[f];
        if o == FILL || r.face_corner[f] == SPLIT {
            continue;
        }
        let file_face = r.file.faces[o as usize];
        for k in 0..3 {
            let p = r.mesh.vertices[face[k] as usize];
            let q = r.file.vertices[file_face[r.face_corner[f][k] as usize] as usize];
            assert!(dist(p, q) < 1e-9, "face {f} corner {k}");
        }
    }
}

fn repaired(m: &Mesh) -> Repaired {
    let r = repair(m, &RepairSettings::default()).unwrap_or_else(|e| panic!("{e}"));
    assert!(validate(&r.mesh).is_genus0_surface());
    corners_agree(&r);
    r
}

#[test]
fn a_clean_mesh_is_unchanged() {
    let m = shapes::blob(2);
    let r = repaired(&m);
    assert_eq!(r.mesh, m);
    assert!(!r.changed());
    let p = FacePoint::new(7, [0.2, 0.3, 0.5]);
    assert_eq!(r.to_file(p), (p, false));
    assert_eq!(r.from_file(p), p);
}

#[test]
fn duplicate_and_repeated_faces_are_dropped() {
    let clean = shapes::icosphere(2);
    let mut m = clean.clone();
    m.faces.insert(10, m.faces[3]);
    m.faces.push([4, 4, 9]);
    let r = repaired(&m);
    assert_eq!(
        kinds(&r),
        vec![RepairKind::DegenerateFaces, RepairKind::DuplicateFaces]
    );
    assert_eq!(r.log[1].at, vec![10]);
    assert_eq!(r.mesh.faces.len(), clean.faces.len());
    assert_eq!(r.mesh.vertices, clean.vertices);
    // A point on file face 11 (clean face 10) is found on the repaired surface and back.
    let p = FacePoint::new(11, [0.1, 0.6, 0.3]);
    let q = r.from_file(p);
    assert_eq!(q.face, 10);
    assert_eq!(r.to_file(q), (p, false));
}

#[test]
fn a_fin_is_removed_and_its_vertex_takes_its_neighbours_map() {
    let clean = shapes::icosphere(2);
    let mut m = clean.clone();
    let [a, b, _] = m.faces[0];
    let tip = m.vertices.len() as u32;
    let pa = m.vertices[a as usize];
    m.vertices.push([pa[0] * 1.3, pa[1] * 1.3, pa[2] * 1.3]);
    m.faces.push([a, b, tip]);
    assert!(validate(&m).non_manifold_edges == 1);
    let r = repaired(&m);
    assert_eq!(kinds(&r), vec![RepairKind::NonManifoldEdges]);
    assert_eq!(r.log[0].at, vec![clean.faces.len()]);
    assert_eq!(r.mesh.faces, clean.faces);
    assert!(!r.kept[tip as usize]);
    assert!(r.kept[..tip as usize].iter().all(|&k| k));
    // The dropped tip takes the map of the nearest kept vertex, a.
    assert_eq!(r.vertex_of_file[tip as usize], a);
}

#[test]
fn a_pinched_vertex_is_split() {
    // Identify two far-apart vertices of a sphere: one vertex with two fans.
    let clean = shapes::icosphere(2);
    let mut m = clean.clone();
    let (i, j) = (0u32, 3u32);
    for f in &mut m.faces {
        for v in f.iter_mut() {
            if *v == j {
                *v = i;
            }
        }
    }
    assert_eq!(validate(&m).non_manifold_vertices, 1);
    let r = repaired(&m);
    assert_eq!(
        kinds(&r),
        vec![
            RepairKind::NonManifoldVertices,
            RepairKind::UnreferencedVertices
        ]
    );
    assert_eq!(r.log[0].at, vec![0]);
    assert_eq!(r.mesh.vertices.len(), clean.vertices.len());
    // Both copies come from file vertex 0.
    assert_eq!(r.vertex_origin.iter().filter(|&&o| o == 0).count(), 2);
}

#[test]
fn flipped_faces_are_turned_back_and_points_convert_both_ways() {
    let clean = shapes::blob(2);
    let mut m = clean.clone();
    let flipped: Vec<usize> = (0..m.faces.len())
        .filter(|&f| m.corners(f)[0][1] > 0.6)
        .collect();
    assert!(flipped.len() > 3);
    for &f in &flipped {
        m.faces[f].swap(0, 1);
    }
    let r = repaired(&m);
    assert_eq!(kinds(&r), vec![RepairKind::Orientation]);
    assert_eq!(r.log[0].count, flipped.len());
    for f in 0..m.faces.len() {
        assert!(crate::dot(r.mesh.face_normal_scaled(f), clean.face_normal_scaled(f)) > 0.0);
    }
    for &f in &flipped {
        let p = FacePoint::new(f as u32, [0.7, 0.2, 0.1]);
        let q = r.from_file(p);
        let x = SurfacePoint::Face {
            f: p.face,
            bary: p.bary,
        }
        .position(&r.file);
        let y = SurfacePoint::Face {
            f: q.face,
            bary: q.bary,
        }
        .position(&r.mesh);
        assert!(dist(x, y) < 1e-12);
        assert_eq!(r.to_file(q).0.face, p.face);
    }
}

#[test]
fn an_inside_out_file_with_a_defect_is_turned_outward() {
    let mut m = shapes::icosphere(2);
    for f in &mut m.faces {
        f.swap(1, 2);
    }
    m.faces.push(m.faces[0]);
    let r = repaired(&m);
    assert_eq!(
        kinds(&r),
        vec![RepairKind::DuplicateFaces, RepairKind::Orientation]
    );
    let n = r.mesh.face_normal_scaled(0);
    assert!(crate::dot(n, r.mesh.corners(0)[0]) > 0.0);
}

#[test]
fn a_zero_area_cap_is_split_away() {
    let clean = shapes::icosphere(2);
    let mut m = clean.clone();
    let [a, b, c] = m.faces[0];
    let mid = m.vertices.len() as u32;
    let (pa, pb) = (m.vertices[a as usize], m.vertices[b as usize]);
    m.vertices.push([0, 1, 2].map(|k| 0.5 * (pa[k] + pb[k])));
    m.faces[0] = [a, mid, c];
    m.faces.push([mid, b, c]);
    m.faces.push([a, b, mid]);
    assert_eq!(validate(&m).degenerate_faces, 1);
    let r = repaired(&m);
    assert_eq!(kinds(&r), vec![RepairKind::DegenerateFaces]);
    assert!((r.mesh.area() - m.area()).abs() < 1e-12);
    assert_eq!(r.mesh.faces.len(), clean.faces.len() + 2);
    assert_eq!(r.face_corner.iter().filter(|&&c| c == SPLIT).count(), 2);
}

#[test]
fn a_small_floater_is_dropped_and_a_large_second_part_refused() {
    let mut m = shapes::icosphere(3);
    let small = shapes::icosphere(1);
    let base = m.vertices.len() as u32;
    m.vertices.extend(
        small
            .vertices
            .iter()
            .map(|p| [p[0] * 0.1 + 3.0, p[1] * 0.1, p[2] * 0.1]),
    );
    m.faces
        .extend(small.faces.iter().map(|f| f.map(|v| v + base)));
    let r = repaired(&m);
    assert_eq!(kinds(&r), vec![RepairKind::Floaters]);
    assert_eq!(r.mesh.vertices.len(), base as usize);
    assert!(!r.kept[base as usize]);
    let mut two = shapes::icosphere(2);
    let nv = two.vertices.len() as u32;
    let copy = two.clone();
    two.vertices
        .extend(copy.vertices.iter().map(|p| [p[0] + 3.0, p[1], p[2]]));
    two.faces
        .extend(copy.faces.iter().map(|f| f.map(|v| v + nv)));
    let e = repair(&two, &RepairSettings::default()).expect_err("two spheres");
    assert!(matches!(e, Refusal::Components { count: 2, .. }), "{e}");
    assert!(e.to_string().contains("50.0, 50.0"), "{e}");
}

/// A sphere with the faces near `dir` within `radius` (chord) removed.
fn holed(subdiv: u32, holes: &[([f64; 3], f64)]) -> (Mesh, Mesh) {
    let clean = shapes::icosphere(subdiv);
    let mut m = clean.clone();
    m.faces.retain(|f| {
        let c = [0, 1, 2].map(|k| f.iter().map(|&v| m.vertices[v as usize][k]).sum::<f64>() / 3.0);
        holes.iter().all(|(d, r)| dist(c, *d) > *r)
    });
    (clean, m)
}

#[test]
fn holes_are_closed_smoothly() {
    let (clean, m) = holed(4, &[([0.0, 1.0, 0.0], 0.3), ([1.0, 0.0, 0.0], 0.2)]);
    let r = repaired(&m);
    assert_eq!(
        kinds(&r),
        vec![RepairKind::Holes, RepairKind::UnreferencedVertices]
    );
    assert_eq!(r.log[0].count, 2);
    // The fill restores the area removed to within 3 %, and it bulges like the sphere (faired):
    // its new vertices lie close to the unit sphere, far closer than the flat fill's centre.
    let rel = (r.mesh.area() - clean.area()).abs() / clean.area();
    assert!(rel < 0.03, "area off by {rel}");
    let fill: Vec<usize> = (0..r.mesh.vertices.len())
        .filter(|&v| r.vertex_origin[v] == FILL)
        .collect();
    assert!(fill.len() > 10, "{} fill vertices", fill.len());
    let worst = fill
        .iter()
        .map(|&v| (norm(r.mesh.vertices[v]) - 1.0).abs())
        .fold(0.0, f64::max);
    assert!(worst < 0.02, "fill vertex {worst} off the sphere");
    // Fill edges are about as long as the boundary's.
    let h = clean.mean_edge_length();
    let longest = (0..r.mesh.faces.len())
        .filter(|&f| r.is_fill(f as u32))
        .flat_map(|f| {
            let p = r.mesh.corners(f);
            [dist(p[0], p[1]), dist(p[1], p[2]), dist(p[2], p[0])]
        })
        .fold(0.0, f64::max);
    assert!(longest < 2.5 * h, "fill edge {longest} against {h}");
    // A point in a fill maps back onto the real surface, flagged.
    let f = (0..r.mesh.faces.len())
        .find(|&f| r.is_fill(f as u32))
        .expect("fill");
    let (p, in_hole) = r.to_file(FacePoint::new(f as u32, [1.0 / 3.0; 3]));
    assert!(in_hole && (p.face as usize) < m.faces.len());
}

#[test]
fn large_holes_and_handles_are_refused() {
    let (_, m) = holed(3, &[([0.0, 1.0, 0.0], 0.8)]);
    let e = repair(&m, &RepairSettings::default()).expect_err("large hole");
    assert!(matches!(e, Refusal::LargeHoles { holes: 1, .. }), "{e}");
    assert!(e.to_string().contains("semmap register"), "{e}");
    // The scan settings close it.
    let r = repair(&m, &RepairSettings::for_scans()).expect("scan settings");
    assert!(validate(&r.mesh).is_genus0_surface());
    let (_, half) = holed(3, &[([0.0, 1.0, 0.0], 1.45)]);
    let e = repair(&half, &RepairSettings::for_scans()).expect_err("half");
    assert!(matches!(e, Refusal::MostlyHoles { .. }), "{e}");
    let mut torus = shapes::torus(16, 8, 1.0, 0.3);
    torus.faces.push(torus.faces[0]);
    let e = repair(&torus, &RepairSettings::default()).expect_err("torus");
    assert_eq!(e, Refusal::Handle { genus: 1 });
}

#[test]
fn seams_are_welded() {
    // Split a sphere along its faces touching y > 0.5 into a separate copy of the shared vertices.
    let clean = shapes::icosphere(2);
    let mut m = clean.clone();
    let mut copy: std::collections::HashMap<u32, u32> = Default::default();
    for fi in 0..m.faces.len() {
        if m.corners(fi).iter().all(|p| p[1] > 0.3) {
            for k in 0..3 {
                let v = m.faces[fi][k];
                let c = *copy.entry(v).or_insert_with(|| {
                    m.vertices.push(m.vertices[v as usize]);
                    (m.vertices.len() - 1) as u32
                });
                m.faces[fi][k] = c;
            }
        }
    }
    assert!(validate(&m).boundary_edges > 0);
    let r = repaired(&m);
    assert_eq!(
        kinds(&r),
        vec![RepairKind::WeldedVertices, RepairKind::UnreferencedVertices]
    );
    assert_eq!(r.mesh.faces.len(), clean.faces.len());
    assert!((r.mesh.area() - clean.area()).abs() < 1e-12);
}
