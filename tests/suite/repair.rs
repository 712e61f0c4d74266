//! Repair on load on real files: the single test meshes of ../shared/data repair or are refused for
//! the right reason, and every benchmark shape with ordinary defects injected repairs back to itself.

use semmap::mesh::defects;
use semmap::mesh::{load_mesh, repair, validate, Refusal, RepairKind, RepairSettings};
use semmap_tests::{benchmark_shapes, shared};

#[test]
fn single_meshes_repair_or_are_refused_with_the_reason() {
    let Some(root) = shared() else { return };
    let dir = root.join("data/meshes");
    use RepairKind::*;
    // (file, Ok(the repairs, in order) or Err(what the refusal says))
    let expect: [(&str, Result<&[RepairKind], &str>); 16] = [
        ("alligator.obj", Err("mostly holes")),
        ("beast.obj", Ok(&[DuplicateFaces, NonManifoldEdges])),
        ("beetle-alt.obj", Err("mostly holes")),
        ("beetle.obj", Err("mostly holes")),
        ("cheburashka.obj", Ok(&[])),
        ("cow.obj", Ok(&[NonManifoldVertices])),
        ("fandisk.obj", Ok(&[])),
        ("homer.obj", Ok(&[])),
        ("nefertiti.obj", Ok(&[])),
        ("ogre.obj", Err("large components")),
        ("rocker-arm.obj", Err("genus 1")),
        ("spot.obj", Ok(&[])),
        ("stanford-bunny.obj", Ok(&[Holes, UnreferencedVertices])),
        (
            "suzanne.obj",
            Ok(&[DuplicateFaces, NonManifoldEdges, Floaters, Holes]),
        ),
        ("teapot.obj", Err("4 large components")),
        ("woody.obj", Err("mostly holes")),
    ];
    for (name, want) in expect {
        let (m, _) = load_mesh(&dir.join(name)).unwrap_or_else(|e| panic!("{e}"));
        match (repair(&m, &RepairSettings::default()), want) {
            (Ok(r), Ok(kinds)) => {
                let got: Vec<RepairKind> = r.log.iter().map(|a| a.kind).collect();
                assert_eq!(got, kinds, "{name}: {:?}", r.log);
                assert!(validate(&r.mesh).is_genus0_surface(), "{name}");
                assert_eq!(r.vertex_of_file.len(), m.vertices.len(), "{name}");
            }
            (Err(e), Err(text)) => assert!(e.to_string().contains(text), "{name}: {e}"),
            (got, want) => panic!("{name}: got {:?}, want {want:?}", got.map(|r| r.log)),
        }
    }
    // The bunny's five holes in its base add under 2 % of its area, and every file vertex has a
    // place on the repaired surface (1113 unreferenced ones take their nearest kept vertex).
    let (m, _) = load_mesh(&dir.join("stanford-bunny.obj")).expect("bunny");
    let r = repair(&m, &RepairSettings::default()).expect("bunny");
    let holes = &r.log[0];
    assert_eq!(holes.count, 5, "{holes}");
    let added = (r.mesh.area() - m.area()) / m.area();
    assert!((0.0..0.02).contains(&added), "bunny fill adds {added}");
    assert_eq!(r.kept.iter().filter(|&&k| !k).count(), 1113);
    let e = repair(
        &load_mesh(&dir.join("rocker-arm.obj")).expect("rocker").0,
        &RepairSettings::default(),
    )
    .expect_err("handle");
    assert_eq!(e, Refusal::Handle { genus: 1 });
}

#[test]
fn benchmark_shapes_with_ordinary_defects_repair_back_to_themselves() {
    let Some(root) = shared() else { return };
    let mut n = 0;
    for (i, p) in benchmark_shapes(&root).iter().enumerate() {
        let (clean, _) = load_mesh(p).unwrap_or_else(|e| panic!("{e}"));
        // A clean benchmark shape is its own repair.
        let same = repair(&clean, &RepairSettings::default()).expect("clean");
        assert!(!same.changed() && same.mesh == clean, "{}", p.display());
        let bad = defects::ordinary(&clean, i as u64);
        let r = repair(&bad, &RepairSettings::default())
            .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert_eq!(r.mesh.vertices, clean.vertices, "{}", p.display());
        assert_eq!(r.mesh.faces.len(), clean.faces.len(), "{}", p.display());
        for (f, g) in r.mesh.faces.iter().zip(&clean.faces) {
            let rotations = [0, 1, 2].map(|k| [f[k], f[(k + 1) % 3], f[(k + 2) % 3]]);
            assert!(rotations.contains(g), "{}: {f:?} vs {g:?}", p.display());
        }
        // The file's vertices are where they were; the fin's tip is dropped and marked.
        assert_eq!(
            &r.vertex_of_file[..clean.vertices.len()],
            &(0..clean.vertices.len() as u32).collect::<Vec<_>>()[..]
        );
        assert!(!r.kept[clean.vertices.len()]);
        n += 1;
    }
    assert_eq!(n, 69);
}
