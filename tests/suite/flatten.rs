//! `semmap param`: free-boundary parametrization of disks (and closed shapes cut to disks), checked
//! against what the energies promise on surfaces whose optimum is known.

use semmap::flatten;
use semmap::mesh::{dist, load_mesh, shapes, Mesh, Vec3};
use semmap::param::{parametrize_disk, DiskEnergy, DiskParam, DiskSettings, ParamError};
use semmap_tests::{grid, repo_root};

/// The faces of a unit icosphere whose centroid satisfies `keep`.
fn sphere_part(keep: impl Fn(Vec3) -> bool) -> Mesh {
    let s = shapes::icosphere(4);
    let faces = s
        .faces
        .iter()
        .copied()
        .filter(|f| {
            let c = f.map(|v| s.vertices[v as usize]);
            keep([
                (c[0][0] + c[1][0] + c[2][0]) / 3.0,
                (c[0][1] + c[1][1] + c[2][1]) / 3.0,
                (c[0][2] + c[1][2] + c[2][2]) / 3.0,
            ])
        })
        .collect();
    Mesh::new(s.vertices.clone(), faces)
}

fn flat(m: &Mesh, energy: DiskEnergy) -> DiskParam {
    let s = DiskSettings {
        energy,
        ..Default::default()
    };
    parametrize_disk(m, &s, |_, _| {}).expect("parametrize")
}

#[test]
fn a_developable_sheet_unrolls_isometrically() {
    // Half a cylinder of radius 1 and height 2: it unrolls onto a π × 2 rectangle, which the Tutte
    // start (boundary on a circle) is far from.
    let sheet = grid(40, 20, |u, v| {
        let a = std::f64::consts::PI * u;
        [a.cos(), a.sin(), 2.0 * v]
    });
    let p = flat(&sheet, DiskEnergy::Iso);
    let r = &p.report;
    assert!(!r.cut && r.cones.is_none());
    assert_eq!((r.flipped, r.boundary_overlaps), (0, 0));
    assert!(
        r.sd_tutte_mean > 4.3,
        "the start is not already isometric: {r:?}"
    );
    assert!(r.sd_mean < 4.01, "not isometric: {r:?}");
    assert!(
        (r.area_ratio - 1.0).abs() < 0.01,
        "UV area {}",
        r.area_ratio
    );
    // UV lengths are the surface's own (the layout is in the surface's units).
    let mut worst: f64 = 0.0;
    for f in &p.cut.faces {
        for k in 0..3 {
            let (a, b) = (f[k] as usize, f[(k + 1) % 3] as usize);
            let l3 = dist(
                sheet.vertices[p.cut.to_input[a] as usize],
                sheet.vertices[p.cut.to_input[b] as usize],
            );
            let l2 = (p.uv[a][0] - p.uv[b][0]).hypot(p.uv[a][1] - p.uv[b][1]);
            worst = worst.max((l2 / l3 - 1.0).abs());
        }
    }
    assert!(worst < 0.05, "an edge changes length by {worst:.3}");
}

#[test]
fn each_energy_wins_its_own_measure_on_a_cap() {
    // A sphere cap (three quarters of the sphere's height): no flat layout is isometric; a conformal
    // one exists (stereographic projection).
    let cap = sphere_part(|c| c[2] > -0.5);
    let iso = flat(&cap, DiskEnergy::Iso);
    let conf = flat(&cap, DiskEnergy::Conformal);
    for p in [&iso, &conf] {
        assert_eq!((p.report.flipped, p.report.boundary_overlaps), (0, 0));
        assert_eq!(p.report.faces, cap.faces.len());
    }
    let (i, c) = (&iso.report, &conf.report);
    assert!(c.conformal_mean < 1.01, "conformal layout: {c:?}");
    assert!(c.conformal_mean < i.conformal_mean, "{c:?} vs {i:?}");
    assert!(i.sd_mean < c.sd_mean, "{i:?} vs {c:?}");
    assert!(i.sd_mean < 0.9 * i.sd_tutte_mean, "SLIM did little: {i:?}");
}

#[test]
fn closed_spot_is_cut_and_laid_out_without_flips() {
    let path = repo_root().join("examples/spot.obj");
    let out = tempfile::tempdir().expect("tmp");
    let f = flatten::run(&path, &DiskSettings::default(), |_, _| {}).expect("spot");
    let r = &f.param.report;
    assert!(r.cut && r.cones.is_some(), "{r:?}");
    assert_eq!((r.flipped, r.boundary_overlaps), (0, 0));
    assert!(r.sd_mean < r.sd_tutte_mean && r.sd_mean < 5.5, "{r:?}");
    flatten::write(&f, out.path()).expect("write");
    // The written disk reads back: as many vertices as UVs, the input's faces.
    let obj = std::fs::read_to_string(out.path().join("param.obj")).expect("obj");
    let nv = obj.lines().filter(|l| l.starts_with("v ")).count();
    let nt = obj.lines().filter(|l| l.starts_with("vt ")).count();
    assert_eq!(nv, nt);
    assert_eq!(nv, f.param.cut.n_vertices());
    let (disk, _) = load_mesh(&out.path().join("param.obj")).expect("reload");
    assert_eq!(disk.faces.len(), f.mesh.faces.len());
    let v = semmap::mesh::validate::validate(&disk);
    assert_eq!((v.boundary_loops, v.euler_characteristic), (1, 1));
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.path().join("param.json")).expect("json"))
            .expect("parse");
    assert_eq!(j["report"]["flipped"], 0);
    assert_eq!(j["settings"]["energy"], "iso");
    assert!(out.path().join("param.png").exists());
}

#[test]
fn what_is_not_a_disk_is_refused_clearly() {
    let d = tempfile::tempdir().expect("tmp");
    // A band (two boundary loops).
    let band = sphere_part(|c| c[2].abs() < 0.5);
    match parametrize_disk(&band, &DiskSettings::default(), |_, _| {}) {
        Err(ParamError::NotDisk(msg)) => assert!(msg.contains("2 boundary loops"), "{msg}"),
        other => panic!("band: {:?}", other.map(|p| p.report)),
    }
    // A torus file: refused with the file named, before any work.
    let torus = d.path().join("torus.obj");
    semmap::mesh::io::save_obj(&torus, &shapes::torus(24, 12, 1.0, 0.3), None).expect("write");
    let err = flatten::run(&torus, &DiskSettings::default(), |_, _| {})
        .err()
        .expect("torus must fail")
        .to_string();
    assert!(
        err.contains("torus.obj") && err.contains("genus 1"),
        "{err}"
    );
}

#[test]
fn analytic_surfaces_flatten_by_slim_and_by_the_neural_map() {
    use semmap::flatten::{analytic_mesh, run_analytic, AnalyticMethod};
    use semmap_models::analytic::Analytic;
    use semmap_models::flat::FlatSettings;
    // Every analytic surface meshes into a valid disk that SLIM lays out without flips.
    for kind in [
        Analytic::Figure8,
        Analytic::Enneper,
        Analytic::Catenoid,
        Analytic::Mobius,
    ] {
        let m = analytic_mesh(kind, 24);
        let v = semmap::mesh::validate::validate(&m);
        assert!(v.require_manifold("x".as_ref()).is_ok(), "{kind:?}");
        assert_eq!(
            (v.boundary_loops, v.euler_characteristic),
            (1, 1),
            "{kind:?}"
        );
        let f = run_analytic(
            kind,
            24,
            &AnalyticMethod::Slim,
            &DiskSettings::default(),
            |_, _| {},
        )
        .expect("slim");
        assert_eq!(
            (f.param.report.flipped, f.param.report.boundary_overlaps),
            (0, 0)
        );
    }
    // The neural map h, trained on Enneper's analytic Jacobians, comes within 1 % of SLIM's
    // distortion on the same mesh, with no fold; its conformal version is nearly conformal.
    let neural = AnalyticMethod::Neural(FlatSettings {
        steps: 300,
        ..Default::default()
    });
    let slim = run_analytic(
        Analytic::Enneper,
        24,
        &AnalyticMethod::Slim,
        &DiskSettings::default(),
        |_, _| {},
    )
    .expect("slim");
    let h = run_analytic(
        Analytic::Enneper,
        24,
        &neural,
        &DiskSettings::default(),
        |_, _| {},
    )
    .expect("neural");
    let (rs, rh) = (&slim.param.report, &h.param.report);
    assert_eq!((rh.flipped, rh.boundary_overlaps), (0, 0), "{rh:?}");
    assert!(
        rh.sd_mean < 1.01 * rs.sd_mean,
        "neural {rh:?} vs SLIM {rs:?}"
    );
    assert!(h.neural.as_ref().is_some_and(|(_, t)| t.steps == 300));
    // On the Möbius strip each trained energy wins its own measure.
    let conformal = DiskSettings {
        energy: DiskEnergy::Conformal,
        ..Default::default()
    };
    let iso = run_analytic(
        Analytic::Mobius,
        24,
        &neural,
        &DiskSettings::default(),
        |_, _| {},
    )
    .expect("iso");
    let conf =
        run_analytic(Analytic::Mobius, 24, &neural, &conformal, |_, _| {}).expect("conformal");
    let (ri, rc) = (&iso.param.report, &conf.param.report);
    assert_eq!((ri.flipped, rc.flipped), (0, 0));
    assert!(rc.conformal_mean < ri.conformal_mean, "{rc:?} vs {ri:?}");
    assert!(ri.sd_mean < rc.sd_mean, "{ri:?} vs {rc:?}");
}
