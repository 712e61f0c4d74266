//! `semmap onto`: a surface mapped onto an analytic surface (thesis §3.3.4), checked on a flat
//! square sheet, whose Tutte layout is the sheet itself, so that h is the whole map.

use semmap::mesh::{save_obj, Mesh};
use semmap::onto::{self, OntoSettings};
use semmap_models::analytic::Analytic;
use semmap_models::Energy;
use semmap_tests::grid;

/// The flat square [−1, 1]² as an n × n grid (two triangles a cell), in the plane z = 0.
fn sheet(n: usize) -> Mesh {
    grid(n, n, |u, v| [2.0 * u - 1.0, 2.0 * v - 1.0, 0.0])
}

fn settings(energy: Energy, iterations: usize) -> OntoSettings {
    let mut s = OntoSettings {
        resolution: 32,
        ..Default::default()
    };
    s.fit.energy = energy;
    s.fit.iterations = iterations;
    s
}

/// The Möbius strip's own (u, v) is far from conformal: the map that h learns lowers the conformal
/// distortion well below the identity's, folds nowhere, keeps every boundary vertex on the side it
/// started on (the corners where they were) and writes tables that read back.
#[test]
fn a_sheet_maps_onto_the_mobius_strip_conformally_without_folds() {
    let dir = tempfile::tempdir().expect("tmp");
    let n = 16;
    let path = dir.path().join("sheet.obj");
    save_obj(&path, &sheet(n), None).expect("write sheet");
    let m = onto::run(
        &path,
        Analytic::Mobius,
        None,
        &settings(Energy::Mips, 400),
        |_, _| {},
    )
    .expect("onto");
    let r = &m.report;
    assert_eq!(
        (r.ears, r.flipped, r.unlocated, r.cut),
        (0, 0, 0, false),
        "{r:?}"
    );
    // The start (h = identity) is the strip's own parametrization.
    assert!(r.start_conformal_mean > 1.3, "{r:?}");
    assert!(
        r.conformal_mean < r.start_conformal_mean - 0.12 && r.conformal_max < 3.0,
        "{r:?}"
    );
    for (c, (&v, img)) in m.cut.to_input.iter().zip(&m.image_uv).enumerate() {
        let p = m.mesh.vertices[v as usize];
        let u = m.uv_a[c];
        assert!(
            (u[0] - p[0]).abs() < 1e-9 && (u[1] - p[1]).abs() < 1e-9,
            "layout {u:?} of {p:?}"
        );
        for k in 0..2 {
            if p[k].abs() == 1.0 {
                assert!(
                    (img[k] - p[k]).abs() < 1e-6,
                    "side vertex {p:?} left its side: {img:?}"
                );
            }
        }
    }
    onto::write(&m, dir.path()).expect("write");
    let (target, _) = semmap::mesh::load_mesh(&dir.path().join("target.obj")).expect("target");
    let ab = semmap::metrics::read_table(
        &dir.path().join("a_to_b.txt"),
        m.mesh.vertices.len(),
        &target,
    )
    .expect("a_to_b");
    let ba = semmap::metrics::read_table(
        &dir.path().join("b_to_a.txt"),
        target.vertices.len(),
        &m.mesh,
    )
    .expect("b_to_a");
    // The tables agree with h: a sheet vertex's image on target.obj is the analytic point of h's
    // image within the mesh's resolution, and b_to_a inverts a_to_b there.
    for (v, p) in ab.iter().enumerate().step_by(7) {
        let c = m.cut.from_input[v] as usize;
        let want = Analytic::Mobius.point(m.image_uv[c][0], m.image_uv[c][1]);
        let got = p.position(&target);
        assert!(
            semmap::mesh::dist(got, want) < 0.02,
            "vertex {v}: {got:?} vs {want:?}"
        );
    }
    let back: f64 = ba
        .iter()
        .enumerate()
        .map(|(g, p)| {
            let q = p.position(&m.mesh);
            let img = grid_point_of(&m, q);
            semmap::mesh::dist(img, target.vertices[g])
        })
        .fold(0.0, f64::max);
    assert!(back < 0.05, "b_to_a then h is off by {back}");
}

/// The analytic point that h sends a sheet point `q` (z = 0) to, through the sheet's layout (the
/// sheet itself) and h's images at the grid vertices (bilinear in the cell is enough here).
fn grid_point_of(m: &onto::OntoMap, q: [f64; 3]) -> [f64; 3] {
    // Locate q in the sheet's triangles and interpolate h's images.
    for f in &m.cut.faces {
        let t = f.map(|c| m.uv_a[c as usize]);
        let b = semmap::param::locate::barycentric(t, [q[0], q[1]]);
        if b.iter().all(|&x| x >= -1e-9) {
            let i = f.map(|c| m.image_uv[c as usize]);
            let u = [0, 1].map(|k| b[0] * i[0][k] + b[1] * i[1][k] + b[2] * i[2][k]);
            return Analytic::Mobius.point(u[0], u[1]);
        }
    }
    panic!("{q:?} is not on the sheet")
}

/// Landmarks move the map: the sheet's centre sent to (0.4, −0.3) of Enneper's square lands
/// there, and the map still does not fold; a landmark outside the square is refused, naming the file
/// and the line.
#[test]
fn a_landmark_moves_the_sheet_and_a_bad_one_is_refused() {
    let dir = tempfile::tempdir().expect("tmp");
    let n = 16;
    let path = dir.path().join("sheet.obj");
    save_obj(&path, &sheet(n), None).expect("write sheet");
    let centre = (n / 2) * (n + 1) + n / 2;
    let lm = dir.path().join("lm.txt");
    std::fs::write(&lm, format!("# centre\n{centre} 0.4 -0.3\n")).expect("lm");
    let m = onto::run(
        &path,
        Analytic::Enneper,
        Some(&lm),
        &settings(Energy::Mips, 400),
        |_, _| {},
    )
    .expect("onto");
    let r = &m.report;
    assert_eq!((r.landmarks, r.flipped, r.unlocated), (1, 0, 0), "{r:?}");
    assert!(r.landmark_error_max < 0.02, "{r:?}");
    let img = m.image_uv[m.cut.from_input[centre] as usize];
    assert!(
        (img[0] - 0.4).abs() < 0.02 && (img[1] + 0.3).abs() < 0.02,
        "{img:?}"
    );
    std::fs::write(&lm, format!("{centre} 0.4 -0.3\n0 1.5 0\n")).expect("lm");
    let e = onto::run(
        &path,
        Analytic::Enneper,
        Some(&lm),
        &settings(Energy::Mips, 10),
        |_, _| {},
    )
    .err()
    .expect("refused")
    .to_string();
    assert!(
        e.contains("lm.txt") && e.contains("line 2") && e.contains("[-1, 1]"),
        "{e}"
    );
}
