//! Repair on load on real files: the single test meshes of ../shared/data repair or are refused for
//! the right reason, every benchmark shape with ordinary defects injected repairs back to itself, and
//! every benchmark shape made into a scan (holes, noise, a floater) closes every hole and fairs it.

use semmap::mesh::defects::{self, ScanDamage};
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

/// The registration benchmark's scans of every benchmark shape (3–6 holes of 2–5 % of the diagonal,
/// noise, a floater, a fin, a duplicated face): each repairs for registration to a closed genus-0
/// surface with every hole closed and faired (not left flat), the real surface's vertices kept, and
/// no fill triangle degenerate. FAUST tr_reg_030's sixth hole once left every fill of its scan flat,
/// with a degenerate ear, and the scan refused.
#[test]
fn benchmark_shapes_made_scans_close_and_fair_every_hole() {
    let Some(root) = shared() else { return };
    let shapes = benchmark_shapes(&root);
    for (i, p) in shapes.iter().enumerate() {
        let (clean, _) = load_mesh(p).unwrap_or_else(|e| panic!("{e}"));
        let damage = ScanDamage {
            holes: 3 + i % 4,
            seed: i as u64,
            ..Default::default()
        };
        let sc = defects::scan(&clean, &damage);
        let r = repair(&sc, &RepairSettings::for_scans())
            .unwrap_or_else(|e| panic!("{} as a scan: {e}", p.display()));
        assert!(validate(&r.mesh).is_genus0_surface(), "{}", p.display());
        let holes = r
            .log
            .iter()
            .find(|a| a.kind == RepairKind::Holes)
            .unwrap_or_else(|| panic!("{}: no hole closed", p.display()));
        assert!(holes.count >= 1, "{}", p.display());
        assert!(
            holes.what.contains(", faired;"),
            "{}: {}",
            p.display(),
            holes.what
        );
        // Fill triangles are proper triangles (twice the area over the longest edge squared).
        for f in (0..r.mesh.faces.len()).filter(|&f| r.is_fill(f as u32)) {
            let [a, b, c] = r.mesh.faces[f].map(|v| r.mesh.vertices[v as usize]);
            let e = |x: [f64; 3], y: [f64; 3]| {
                ((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2) + (x[2] - y[2]).powi(2)).sqrt()
            };
            let (u, v) = (
                [b[0] - a[0], b[1] - a[1], b[2] - a[2]],
                [c[0] - a[0], c[1] - a[1], c[2] - a[2]],
            );
            let n = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            let l = e(a, b).max(e(b, c)).max(e(c, a));
            let aspect = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt() / (l * l);
            assert!(
                aspect > 1e-4,
                "{}: fill face {f} aspect {aspect}",
                p.display()
            );
        }
        // The shape's vertices that the damage left on the surface are all kept.
        let kept = (0..clean.vertices.len()).filter(|&v| r.kept[v]).count();
        assert!(
            kept as f64 > 0.85 * clean.vertices.len() as f64,
            "{}: {kept} of {} vertices kept",
            p.display(),
            clean.vertices.len()
        );
    }
}
