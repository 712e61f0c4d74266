//! Every defect of FORMATS.md gives its own error, naming the file and where.

use semmap::mesh::{load_mesh, validate};
use semmap::MeshError;
use semmap_tests::data;

fn load_err(name: &str) -> (MeshError, String) {
    let p = data(&format!("malformed/{name}"));
    let e = load_mesh(&p)
        .err()
        .unwrap_or_else(|| panic!("{name} should not load"));
    let msg = e.to_string();
    assert!(
        msg.contains(&*p.to_string_lossy()),
        "error does not name the file: {msg}"
    );
    (e, msg)
}

fn defect(name: &str) -> (MeshError, String) {
    let p = data(&format!("malformed/{name}"));
    let (m, _) = load_mesh(&p).unwrap_or_else(|e| panic!("{name} should parse: {e}"));
    let e = validate(&m)
        .require_genus0(&p)
        .err()
        .unwrap_or_else(|| panic!("{name} should be rejected"));
    let msg = e.to_string();
    assert!(
        msg.contains(&*p.to_string_lossy()),
        "error does not name the file: {msg}"
    );
    (e, msg)
}

#[test]
fn parse_level_errors() {
    assert!(matches!(
        load_err("empty.obj").0,
        MeshError::EmptyFile { .. }
    ));
    let (e, m) = load_err("garbage.obj");
    assert!(matches!(e, MeshError::Parse { line: 1, .. }), "{m}");
    let (e, m) = load_err("nan.obj");
    assert!(
        matches!(
            e,
            MeshError::NonFinite {
                line: 3,
                vertex: 2,
                ..
            }
        ),
        "{m}"
    );
    let (e, m) = load_err("index_out_of_range.off");
    assert!(
        matches!(
            e,
            MeshError::IndexOutOfRange {
                line: 9,
                face: 2,
                index: 4,
                vertices: 4,
                ..
            }
        ),
        "{m}"
    );
    let (e, m) = load_err("index_out_of_range.ply");
    assert!(
        matches!(
            e,
            MeshError::IndexOutOfRange {
                line: 17,
                face: 3,
                index: 9,
                ..
            }
        ),
        "{m}"
    );
    let (e, m) = load_err("truncated.ply");
    assert!(
        matches!(e, MeshError::Parse { .. }) && m.contains("ends inside element 'vertex'"),
        "{m}"
    );
    assert!(matches!(
        load_err("no_faces.obj").0,
        MeshError::NoFaces { .. }
    ));
    let missing = data("malformed/does_not_exist.obj");
    let e = load_mesh(&missing).expect_err("missing file");
    assert!(matches!(e, MeshError::Io { .. }) && e.to_string().contains("does_not_exist.obj"));
    let e = load_mesh(&data("blob.stl")).expect_err("unsupported");
    assert!(matches!(e, MeshError::UnsupportedFormat { .. }));
}

#[test]
fn topology_level_errors() {
    let (e, m) = defect("non_manifold_edge.obj");
    assert!(
        matches!(
            e,
            MeshError::NonManifoldEdge {
                a: 0,
                b: 1,
                count: 3,
                ..
            }
        ),
        "{m}"
    );
    let (e, m) = defect("non_manifold_vertex.obj");
    assert!(
        matches!(
            e,
            MeshError::NonManifoldVertex {
                vertex: 0,
                fans: 2,
                ..
            }
        ),
        "{m}"
    );
    let (e, m) = defect("open.obj");
    assert!(
        matches!(
            e,
            MeshError::OpenBoundary {
                loops: 1,
                edges: 3,
                ..
            }
        ),
        "{m}"
    );
    let (e, m) = defect("two_components.obj");
    assert!(matches!(e, MeshError::Components { count: 2, .. }), "{m}");
    let (e, m) = defect("torus_genus1.obj");
    assert!(matches!(e, MeshError::Genus { genus: 1, .. }), "{m}");
    let (e, m) = defect("inconsistent_orientation.obj");
    assert!(
        matches!(e, MeshError::InconsistentOrientation { .. }),
        "{m}"
    );
    let (e, m) = defect("degenerate_collinear.obj");
    assert!(
        matches!(e, MeshError::DegenerateFace { face: 4, .. }),
        "{m}"
    );
    let (e, m) = defect("duplicate_face.obj");
    assert!(
        matches!(
            e,
            MeshError::DuplicateFace {
                face: 4,
                other: 3,
                ..
            }
        ),
        "{m}"
    );
}

#[test]
fn quads_are_fan_triangulated_and_valid() {
    let (m, info) = load_mesh(&data("quads_cube.obj")).expect("load");
    assert_eq!(info.polygons_triangulated, 6);
    assert_eq!(m.faces.len(), 12);
    let r = validate(&m);
    assert!(r.is_genus0_surface(), "{r:?}");
    assert!((m.area() - 24.0).abs() < 1e-12);
}
