//! The `semmap` binary: `check` output and exit codes, `shape`, `cut`, errors that name the file.

use std::path::{Path, PathBuf};
use std::process::Command;

fn semmap() -> Command {
    Command::new(env!("CARGO_BIN_EXE_semmap"))
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("repo")
        .to_path_buf()
}

#[test]
fn check_reports_ok_and_defects_with_exit_codes() {
    let spot = repo().join("examples/spot.obj");
    let out = semmap().arg("check").arg(&spot).output().expect("run");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(
        text.contains("vertices 2930  faces 5856")
            && text.contains("genus 0")
            && text.contains("ok:"),
        "{text}"
    );

    let torus = repo().join("tests/data/malformed/torus_genus1.obj");
    let out = semmap()
        .args(["check", "--json"])
        .arg(&spot)
        .arg(&torus)
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(1));
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("json line"))
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[0]["ok"], true);
    assert_eq!(lines[0]["genus"], 0);
    assert_eq!(lines[1]["ok"], false);
    assert_eq!(lines[1]["genus"], 1);
    assert!(lines[1]["error"]
        .as_str()
        .expect("error")
        .contains("torus_genus1.obj"));
}

#[test]
fn check_of_unreadable_file_names_it() {
    let bad = repo().join("tests/data/malformed/nan.obj");
    let out = semmap().arg("check").arg(&bad).output().expect("run");
    assert_eq!(out.status.code(), Some(1));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("nan.obj:3") && text.contains("non-finite"),
        "{text}"
    );
}

#[test]
fn shape_writes_a_valid_mesh_and_refuses_unknown_extensions() {
    let dir = tempfile::tempdir().expect("tmp");
    let p = dir.path().join("blob.ply");
    let out = semmap()
        .args(["shape", "blob", "--subdivisions", "2", "--out"])
        .arg(&p)
        .output()
        .expect("run");
    assert!(out.status.success());
    let (m, _) = semmap::mesh::load_mesh(&p).expect("load");
    assert!(semmap::mesh::validate(&m).is_genus0_surface());
    let q = dir.path().join("blob.stl");
    let out = semmap()
        .args(["shape", "blob", "--out"])
        .arg(&q)
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("blob.stl"));
    assert!(!q.exists());
}

fn run(args: &[&str]) -> std::process::Output {
    semmap().args(args).output().expect("run semmap")
}

/// `semmap doctor` runs each engine once and says where the ViT and libtorch will run (on this
/// CPU-only machine: the CPU, with what would put them on a GPU).
#[test]
fn doctor_checks_the_engines_and_reports_the_devices() {
    let r = run(&["doctor"]);
    let out = String::from_utf8_lossy(&r.stdout);
    assert!(
        r.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&r.stderr)
    );
    for line in ["embree      ok", "default ViT ok", "libtorch    ok"] {
        assert!(out.contains(line), "{line}: {out}");
    }
    let providers = out
        .lines()
        .find(|l| l.starts_with("onnxruntime providers: CPU"))
        .expect("the ONNX Runtime providers line");
    let cuda = out
        .lines()
        .find(|l| l.starts_with("libtorch CUDA: "))
        .expect("the libtorch CUDA line");
    // scripts/setup.sh installs CPU builds (what CI has); a CUDA build is said as such.
    if providers.contains("CUDAExecutionProvider") {
        assert!(providers.contains("runs on CUDA"), "{providers}");
    } else {
        assert!(providers.contains("onnxruntime-gpu"), "{providers}");
    }
    assert!(
        cuda.contains("none") || cuda.contains("run on CUDA"),
        "{cuda}"
    );
}

#[test]
fn cut_one_shape_writes_uvs_cones_and_picture() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("cut");
    let spot = repo().join("examples/spot.obj");
    let r = run(&[
        "cut",
        spot.to_str().expect("path"),
        "--out",
        out.to_str().expect("path"),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let obj = std::fs::read_to_string(out.join("a_cut.obj")).expect("a_cut.obj");
    let (v, vt, f) = obj.lines().fold((0, 0, 0), |(v, vt, f), l| {
        match l.split_whitespace().next() {
            Some("v") => (v + 1, vt, f),
            Some("vt") => (v, vt + 1, f),
            Some("f") => (v, vt, f + 1),
            _ => (v, vt, f),
        }
    });
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("cones.json")).expect("json"))
            .expect("parse");
    let paths = j["a"]["path_to_a"].as_array().expect("path").len()
        + j["a"]["path_to_c"].as_array().expect("path").len();
    // Seam vertices have two UVs: every path vertex but the two ends, the root counted on both paths.
    assert_eq!(vt, v + paths - 3, "vt count");
    assert_eq!(j["a"]["cut_vertices"].as_u64(), Some(vt as u64));
    assert!(f > 5000 && j["a"]["layout"]["flipped"].as_u64() == Some(0));
    let png = std::fs::read(out.join("layouts.png")).expect("png");
    assert_eq!(&png[1..4], b"PNG");
}

#[test]
fn param_lays_spot_flat_and_refuses_a_torus() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("param");
    let spot = repo().join("examples/spot.obj");
    let r = run(&[
        "param",
        spot.to_str().expect("path"),
        "--energy",
        "conformal",
        "--out",
        out.to_str().expect("path"),
    ]);
    let text = String::from_utf8_lossy(&r.stdout);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(
        text.contains("cut to a disk") && text.contains("0 flipped, 0 boundary overlaps"),
        "{text}"
    );
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("param.json")).expect("json"))
            .expect("parse");
    assert_eq!(j["settings"]["energy"], "conformal");
    let mips = j["report"]["conformal_mean"].as_f64().expect("mips");
    assert!((1.0..1.02).contains(&mips), "conformal distortion {mips}");
    assert_eq!(
        &std::fs::read(out.join("param.png")).expect("png")[1..4],
        b"PNG"
    );

    let torus = repo().join("tests/data/malformed/torus_genus1.obj");
    let bad = dir.path().join("torus");
    let r = run(&[
        "param",
        torus.to_str().expect("path"),
        "--out",
        bad.to_str().expect("path"),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(
        err.contains("torus_genus1.obj") && err.contains("genus 1"),
        "{err}"
    );
    assert!(!bad.exists(), "nothing is written for a refused mesh");
}

#[test]
fn onto_maps_spot_onto_the_catenoid_and_refuses_a_missing_landmark_file() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("onto");
    let spot = repo().join("examples/spot.obj");
    let lm = dir.path().join("lm.txt");
    std::fs::write(
        &lm,
        "# spot's vertex 100 at the catenoid's (0.3, 0.2)\n100 0.3 0.2\n",
    )
    .expect("lm");
    let r = run(&[
        "onto",
        spot.to_str().expect("path"),
        "--analytic",
        "catenoid",
        "--landmarks",
        lm.to_str().expect("path"),
        "--iterations",
        "200",
        "--resolution",
        "24",
        "--out",
        out.to_str().expect("path"),
    ]);
    let text = String::from_utf8_lossy(&r.stdout);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(
        text.contains("cut to a disk") && text.contains("0 flipped"),
        "{text}"
    );
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("onto.json")).expect("json"))
            .expect("parse");
    assert_eq!(j["target"], "catenoid");
    let rep = &j["report"];
    assert_eq!(rep["landmarks"], 1);
    assert!(
        rep["landmark_error_max"].as_f64().expect("err") < 0.03,
        "{rep}"
    );
    // A landmark far from where the layout puts it costs distortion (the suite's sheet tests show h
    // lowering it); here the map must just be measured.
    let mips = rep["conformal_mean"].as_f64().expect("mips");
    assert!((1.0..3.0).contains(&mips), "{rep}");
    let lines = |f: &str| {
        std::fs::read_to_string(out.join(f))
            .expect(f)
            .lines()
            .count()
    };
    let (spot_mesh, _) = semmap::mesh::load_mesh(&spot).expect("spot");
    assert_eq!(lines("a_to_b.txt"), spot_mesh.vertices.len());
    assert_eq!(lines("b_to_a.txt"), 25 * 25);
    for f in ["target.obj", "target.ply", "a_on_target.obj"] {
        assert!(out.join(f).exists(), "{f}");
    }

    let missing = dir.path().join("nope.txt");
    let bad = dir.path().join("bad");
    let r = run(&[
        "onto",
        spot.to_str().expect("path"),
        "--analytic",
        "enneper",
        "--landmarks",
        missing.to_str().expect("path"),
        "--out",
        bad.to_str().expect("path"),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(err.contains("nope.txt"), "{err}");
    assert!(
        !bad.exists(),
        "nothing is written when the landmarks cannot be read"
    );
}

/// `semmap ncs`: fit spot small and fast, then decode (a closed mesh), edit, transfer onto itself,
/// eval; a mesh with a hole and a file that is not an NCS are refused naming the file, and nothing
/// is written.
#[test]
fn ncs_fits_decodes_edits_transfers_and_evaluates_spot() {
    let dir = tempfile::tempdir().expect("tmp");
    let p = |n: &str| dir.path().join(n).to_str().expect("path").to_string();
    let spot = repo().join("examples/spot.obj");
    let spot = spot.to_str().expect("path");
    let r = run(&[
        "ncs",
        "fit",
        spot,
        "--params",
        "25k",
        "--iterations",
        "30",
        "--coarse-iterations",
        "200",
        "--blocks",
        "2",
        "--precision",
        "fp16",
        "--device",
        "cpu",
        "--out",
        &p("spot.ncs"),
    ]);
    let text = String::from_utf8_lossy(&r.stdout);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(text.contains("patches") && text.contains("Fp16"), "{text}");
    let r = run(&[
        "ncs",
        "decode",
        &p("spot.ncs"),
        "--resolution",
        "32",
        "--out",
        &p("spot.ply"),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let r = run(&["check", &p("spot.ply"), "--no-repair"]);
    assert!(
        r.status.success() && String::from_utf8_lossy(&r.stdout).contains("closed genus-0"),
        "{}",
        String::from_utf8_lossy(&r.stdout)
    );
    let r = run(&[
        "ncs",
        "edit",
        &p("spot.ncs"),
        "--detail-scale",
        "2",
        "--out",
        &p("x2.ncs"),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(String::from_utf8_lossy(&r.stdout).contains("1 → 2"));
    let r = run(&[
        "ncs",
        "transfer",
        &p("x2.ncs"),
        "--onto",
        &p("spot.ncs"),
        "--keep-size",
        "--out",
        &p("t.ncs"),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(
        String::from_utf8_lossy(&r.stderr).is_empty(),
        "same cones, no warning"
    );
    // Onto the same mesh the kept size is the edited one.
    assert!(
        String::from_utf8_lossy(&r.stdout).contains("detail scale 2.000, its size"),
        "{}",
        String::from_utf8_lossy(&r.stdout)
    );
    let r = run(&[
        "ncs",
        "eval",
        &p("spot.ncs"),
        spot,
        "--resolution",
        "48",
        "--samples",
        "5000",
        "--json",
        &p("e.json"),
        "--error-map",
        &p("err.png"),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(String::from_utf8_lossy(&r.stdout).contains("error map:"));
    // The error map: the square twice (distance, normals), 512² each, side by side.
    let png = image::open(p("err.png")).expect("error map png");
    assert_eq!((png.width(), png.height()), (2 * 512 + 8, 512));
    // A mesh in place of a model has no square to paint: refused, naming it, nothing written.
    let r = run(&["ncs", "eval", spot, spot, "--error-map", &p("no.png")]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("spot.obj") && err.contains("--error-map"),
        "{err}"
    );
    assert!(!dir.path().join("no.png").exists());
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p("e.json")).expect("json")).expect("parse");
    let (full, coarse) = (
        j["chamfer_p2s"].as_f64().expect("p2s"),
        j["coarse_chamfer_p2s"].as_f64().expect("coarse"),
    );
    assert!(full > 0.0 && full.is_finite() && coarse.is_finite(), "{j}");
    // Refusals.
    let open = dir.path().join("open.obj");
    let mut m = semmap::mesh::shapes::icosphere(2);
    m.faces.pop();
    semmap::mesh::save_obj(&open, &m, None).expect("write");
    let r = run(&[
        "ncs",
        "fit",
        open.to_str().expect("path"),
        "--iterations",
        "5",
        "--out",
        &p("open.ncs"),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("open.obj") && err.contains("boundary"),
        "{err}"
    );
    assert!(!dir.path().join("open.ncs").exists());
    let r = run(&["ncs", "decode", spot, "--out", &p("no.ply")]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("spot.obj") && err.contains("not an NCS file"),
        "{err}"
    );
    assert!(!dir.path().join("no.ply").exists());
}

#[test]
fn cut_rejects_matches_of_other_shapes_and_writes_nothing() {
    let dir = tempfile::tempdir().expect("tmp");
    // A match file naming face 1,000,000: not of these meshes.
    let bin = dir.path().join("m.bin");
    let mut bytes = b"SEMMAPM1".to_vec();
    bytes.extend_from_slice(&1u64.to_le_bytes());
    bytes.extend_from_slice(&1_000_000u32.to_le_bytes());
    bytes.extend_from_slice(&[0u8; 12]);
    bytes.extend_from_slice(&0u32.to_le_bytes());
    bytes.extend_from_slice(&[0u8; 12]);
    bytes.extend_from_slice(&0u16.to_le_bytes());
    bytes.extend_from_slice(&0f32.to_le_bytes());
    std::fs::write(&bin, &bytes).expect("write");
    let out = dir.path().join("cut");
    let spot = repo().join("examples/spot.obj");
    let s = spot.to_str().expect("path");
    let r = run(&[
        "cut",
        s,
        s,
        "--matches",
        bin.to_str().expect("path"),
        "--out",
        out.to_str().expect("path"),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("m.bin") && err.contains("other shapes"),
        "{err}"
    );
    assert!(!out.exists(), "nothing may be written");
    let r = run(&["cut", s, s, "--out", out.to_str().expect("path")]);
    assert!(!r.status.success() && String::from_utf8_lossy(&r.stderr).contains("--matches"));
    // A genus-1 input names the file and the genus.
    let torus = repo().join("tests/data/malformed/torus_genus1.obj");
    let r = run(&[
        "cut",
        torus.to_str().expect("path"),
        "--out",
        out.to_str().expect("path"),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("torus_genus1.obj") && err.contains("genus 1"),
        "{err}"
    );
    assert!(!out.exists());
}

/// `semmap A B` end to end on the bundled example with seconds-scale settings: every output file,
/// every vertex mapped with valid barycentrics, nothing inverted; a bad input fails before any heavy
/// work and writes nothing.
#[test]
fn pair_end_to_end_on_spot_and_bad_input_first() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("map");
    let spot = repo().join("examples/spot.obj");
    let s = spot.to_str().expect("path");
    let o = out.to_str().expect("path");
    // Upright as given (the orientation search has its own tests; here it would only add time).
    let args = |its: &'static str| {
        vec![
            s,
            s,
            "--views",
            "2x1",
            "--iterations",
            its,
            "--refine-iterations",
            "40",
            "--refine-k",
            "30",
            "--threads",
            "1",
            "--up=+y",
            "--quiet",
            "--out",
            o,
        ]
    };
    let r = run(&args("60"));
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let (nv, nf) = (2930, 5856);
    for (name, rows, faces) in [("a_to_b.txt", nv, nf), ("b_to_a.txt", nv, nf)] {
        let text = std::fs::read_to_string(out.join(name)).expect("table");
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), rows, "{name}: one line per vertex");
        for l in lines {
            let t: Vec<f64> = l
                .split_whitespace()
                .map(|x| x.parse().expect("number"))
                .collect();
            assert_eq!(t.len(), 4, "{name}: {l}");
            assert!(
                t[0] >= 0.0 && (t[0] as usize) < faces && t[0].fract() == 0.0,
                "{name}: face {l}"
            );
            assert!(
                t[1..].iter().all(|&b| (-1e-6..=1.0 + 1e-6).contains(&b))
                    && (t[1] + t[2] + t[3] - 1.0).abs() < 1e-6,
                "{name}: {l}"
            );
        }
    }
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report"))
            .expect("json");
    assert_eq!(
        rep["metrics"]["inv_jacobian_percent"].as_f64(),
        Some(0.0),
        "{rep}"
    );
    assert_eq!(rep["inputs"]["a"]["vertices"].as_u64(), Some(nv as u64));
    assert!(rep["fuzzy_matches"].as_u64().unwrap_or(0) > 50, "{rep}");
    // The confidence and what it is made of; the summary line repeats it.
    let conf = rep["confidence"].as_f64().expect("confidence");
    assert!((0.0..=1.0).contains(&conf), "{rep}");
    assert!(rep["match_consistency"]["coherence"].is_f64(), "{rep}");
    // The matching views went through the int8 copy set-up made (the default), the orientation
    // through the default model.
    assert!(
        rep["settings"]["match_model"]
            .as_str()
            .is_some_and(|m| m.ends_with(semmap::pair::INT8_COPY)),
        "{rep}"
    );
    // The geometric refinement ran (ZoomOut's vertex pairs both ways: one per vertex of each
    // shape) and kept the semantic map's metrics beside its own.
    assert_eq!(
        rep["refine"]["matches"].as_u64(),
        Some(2 * nv as u64),
        "{rep}"
    );
    assert!(rep["refine"]["before"]["inv_percent"].is_f64(), "{rep}");
    assert_eq!(
        rep["refine"]["settings"]["k_end"].as_u64(),
        Some(30),
        "{rep}"
    );
    assert!(
        String::from_utf8_lossy(&r.stdout).contains(&format!("confidence {conf:.2}")),
        "{}",
        String::from_utf8_lossy(&r.stdout)
    );
    for f in [
        "a.ply",
        "b.ply",
        "layouts.png",
        "summary.png",
        "matches.bin",
        "map_h.json",
        "map_h.pt",
        "a.glb",
        "b.glb",
        "report.html",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    check_report_page(&out, &spot);
    // `semmap eval` on the tables written gives report.json's Inv, Bij and area distortion (one implementation).
    let table = |n: &str| out.join(n).to_str().expect("path").to_string();
    let (ab, ba) = (table("a_to_b.txt"), table("b_to_a.txt"));
    let r = run(&["eval", s, s, "--a-to-b", &ab, "--b-to-a", &ba]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let ev: serde_json::Value = serde_json::from_slice(&r.stdout).expect("eval json");
    for k in ["inv_percent", "collapsed_percent", "bij", "area_distortion"] {
        assert_eq!(
            ev[k], rep["metrics"][k],
            "{k}: eval {ev} vs report {}",
            rep["metrics"]
        );
    }
    // The saved map evaluated at points of A (`semmap apply`): at vertices (corner 0 of faces) it
    // gives the table's images; a point off the mesh is refused with the line named.
    let a = semmap::mesh::load_mesh(&spot).expect("spot").0;
    let pts = dir.path().join("points.txt");
    let faces: Vec<usize> = (0..a.faces.len()).step_by(97).collect();
    let text: String = faces.iter().map(|f| format!("{f} 1 0 0\n")).collect();
    std::fs::write(&pts, text).expect("points");
    let images = dir.path().join("images.txt");
    let (p, im) = (pts.to_str().expect("path"), images.to_str().expect("path"));
    let r = run(&["apply", o, "--points", p, "--out", im]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let got = semmap::metrics::read_points(&images, &a).expect("images");
    let table_ab = semmap::metrics::read_table(&out.join("a_to_b.txt"), nv, &a).expect("table");
    assert_eq!(got.len(), faces.len());
    let mut d: Vec<f64> = got
        .iter()
        .zip(&faces)
        .map(|(g, &f)| {
            let v = a.faces[f][0] as usize;
            semmap::mesh::dist(g.position(&a), table_ab[v].position(&a))
        })
        .collect();
    d.sort_by(f64::total_cmp);
    // Off the cut both evaluate h at the same UV; on it, at another copy of the vertex.
    assert!(d[d.len() * 9 / 10] < 1e-6, "apply vs table distances {d:?}");
    std::fs::write(&pts, "0 1 0 0\n99999999 1 0 0\n").expect("points");
    let r = run(&["apply", o, "--points", p]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("points.txt:2") && err.contains("out of range"),
        "{err}"
    );
    // NCS fits aligned through the saved map (`ncs fit --map`): both laid out on A's square, A's at
    // its own vertices (nothing moves, nothing flips), B's through h⁻¹ (the pull-back flips no more
    // than a table does); the transfer between them is not warned about, and decodes closed. Here A
    // and B are one file, so the side must be given.
    let tiny = |side: &'static str, out_ncs: &str| -> std::process::Output {
        run(&[
            "ncs",
            "fit",
            s,
            "--map",
            o,
            "--side",
            side,
            "--params",
            "25k",
            "--iterations",
            "20",
            "--coarse-iterations",
            "100",
            "--blocks",
            "2",
            "--device",
            "cpu",
            "--out",
            out_ncs,
        ])
    };
    let ncs_a = dir.path().join("a.ncs");
    let ncs_b = dir.path().join("b.ncs");
    let (na, nb) = (ncs_a.to_str().expect("path"), ncs_b.to_str().expect("path"));
    for (side, path) in [("a", na), ("b", nb)] {
        let r = tiny(side, path);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        assert!(
            String::from_utf8_lossy(&r.stdout).contains("aligned on A's square"),
            "{}",
            String::from_utf8_lossy(&r.stdout)
        );
    }
    let aligned = |p: &std::path::Path| {
        semmap::ncs::NcsFile::read(p)
            .expect("ncs")
            .header
            .aligned
            .expect("aligned")
    };
    let (al_a, al_b) = (aligned(&ncs_a), aligned(&ncs_b));
    assert_eq!(
        (al_a.side, al_b.side),
        (semmap::ncs::Side::A, semmap::ncs::Side::B)
    );
    assert_eq!(al_a.map, al_b.map, "one map, one hash");
    assert!(
        al_a.distance < 1e-9 && al_a.flipped_percent == 0.0,
        "{al_a:?}"
    );
    assert!(
        al_b.distance < 1e-9 && al_b.flipped_percent < 1.0,
        "{al_b:?}"
    );
    let r = run(&[
        "ncs",
        "fit",
        s,
        "--map",
        o,
        "--iterations",
        "5",
        "--out",
        na,
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("both A and B") && err.contains("--side"),
        "{err}"
    );
    let moved = dir.path().join("moved.ncs");
    let mv = moved.to_str().expect("path");
    let r = run(&["ncs", "transfer", na, "--onto", nb, "--out", mv]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(
        r.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let decoded = dir.path().join("moved.ply");
    let r = run(&[
        "ncs",
        "decode",
        mv,
        "--resolution",
        "24",
        "--out",
        decoded.to_str().expect("path"),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let r = run(&["check", decoded.to_str().expect("path"), "--no-repair"]);
    assert!(
        r.status.success() && String::from_utf8_lossy(&r.stdout).contains("closed genus-0"),
        "{}",
        String::from_utf8_lossy(&r.stdout)
    );
    // Stage cache: the first run computed and stored; a run with another distillation setting reuses
    // matches and cones (same matches, same cones); a damaged entry is not trusted.
    let report = || -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report"))
            .expect("json")
    };
    assert_eq!(rep["cache"]["matches"], "miss", "{rep}");
    let r = run(&args("30"));
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let rep2 = report();
    assert_eq!(
        (
            rep2["cache"]["matches"].as_str(),
            rep2["cache"]["cones"].as_str()
        ),
        (Some("hit"), Some("hit")),
        "{rep2}"
    );
    assert_eq!(rep2["fuzzy_matches"], rep["fuzzy_matches"]);
    assert_eq!(rep2["cones"], rep["cones"]);
    assert_eq!(rep2["settings"]["map"]["iterations"].as_u64(), Some(30));
    let bin = std::fs::read_dir(out.join("cache"))
        .expect("cache dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("matches-"))
                && p.extension().is_some_and(|x| x == "bin")
        })
        .expect("matches entry");
    let mut bytes = std::fs::read(&bin).expect("entry");
    let last = bytes.len() - 1;
    bytes[last] ^= 0x55;
    std::fs::write(&bin, &bytes).expect("damage");
    let r = run(&args("30"));
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(
        report()["cache"]["matches"],
        "miss",
        "a damaged entry was trusted"
    );
    assert_eq!(
        report()["fuzzy_matches"],
        rep["fuzzy_matches"],
        "recomputed matches differ"
    );
    // B's neural surface in the match term: fitted and cached on the first run, reused on the second;
    // the tables stay valid and the continuous map inverts nothing.
    let mut neural = args("30");
    neural.extend(["--surface", "neural", "--neural", "32x2/f2/150"]);
    for cached in [false, true] {
        let r = run(&neural);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let rep = report();
        assert_eq!(rep["surface_b"]["cached"], cached, "{}", rep["surface_b"]);
        let err = rep["surface_b"]["fit"]["mean_error"]
            .as_f64()
            .unwrap_or(1.0);
        // A plumbing check at a tiny budget (an untrained surface is off by more than the diagonal);
        // fidelity is measured by `semmap bench surface` and the models crate's fit test.
        assert!(err < 0.3, "neural surface error {err} of the diagonal");
        assert_eq!(rep["metrics"]["inv_jacobian_percent"].as_f64(), Some(0.0));
        assert_eq!(
            std::fs::read_to_string(out.join("a_to_b.txt"))
                .expect("table")
                .lines()
                .count(),
            nv
        );
    }
    // Bad second input: reported before the model is even opened (a missing model would be the
    // error otherwise), and nothing is written.
    let out2 = dir.path().join("bad");
    let torus = repo().join("tests/data/malformed/torus_genus1.obj");
    let r = run(&[
        s,
        torus.to_str().expect("path"),
        "--model",
        "/nonexistent/model.onnx",
        "--out",
        out2.to_str().expect("path"),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("torus_genus1.obj") && err.contains("genus 1"),
        "{err}"
    );
    assert!(!out2.exists());
}

/// A malformed neural-surface variant is refused before any work, naming the part that is wrong.
#[test]
fn bad_surface_variant_is_refused_first() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("map");
    let spot = repo().join("examples/spot.obj");
    let s = spot.to_str().expect("path");
    let r = run(&[
        s,
        s,
        "--surface",
        "neural",
        "--neural",
        "64y3/f2",
        "--out",
        out.to_str().expect("path"),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("\"64y3\"") && err.contains("WIDTHxBLOCKS"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written");
}

/// Lines of a 0/1 mask file.
fn mask(path: &Path) -> Vec<bool> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .map(|l| l == "1")
        .collect()
}

/// Lines of a table file: (face, barycentrics).
fn table(path: &Path) -> Vec<(usize, [f64; 3])> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .map(|l| {
            let t: Vec<f64> = l
                .split_whitespace()
                .map(|x| x.parse().expect("number"))
                .collect();
            (t[0] as usize, [t[1], t[2], t[3]])
        })
        .collect()
}

/// A file with ordinary defects (a duplicated face, a fin, a flipped face, an unreferenced vertex, a
/// small hole and a floater) is repaired on load, each repair listed, and the outputs index the file
/// as given; `--no-repair` refuses it, naming the file, and writes nothing; `semmap check` says
/// what would be repaired.
#[test]
fn defective_files_are_repaired_and_listed() {
    use semmap::mesh::defects::{scan, ScanDamage};
    let dir = tempfile::tempdir().expect("tmp");
    let spot_path = repo().join("examples/spot.obj");
    let spot = semmap::mesh::load_mesh(&spot_path).expect("spot").0;
    let damage = ScanDamage {
        holes: 1,
        radius: (0.02, 0.02),
        noise: 0.0,
        ..Default::default()
    };
    let bad = scan(&spot, &damage);
    let bad_path = dir.path().join("bad_spot.obj");
    semmap::mesh::save_obj(&bad_path, &bad, None).expect("write");
    let (s, b) = (
        spot_path.to_str().expect("path"),
        bad_path.to_str().expect("path"),
    );
    let r = run(&["check", b]);
    let text = String::from_utf8_lossy(&r.stdout);
    assert!(r.status.success(), "{text}");
    for what in [
        "ok after repair",
        "would repair: dropped 1 duplicate face",
        "fins",
        "closed 1 hole",
        "floating component",
    ] {
        assert!(text.contains(what), "{what}: {text}");
    }
    let r = run(&["check", "--no-repair", b]);
    assert_eq!(r.status.code(), Some(1));

    let out = dir.path().join("map");
    let o = out.to_str().expect("path");
    let args = [
        "--views",
        "2x1",
        "--iterations",
        "60",
        "--no-refine",
        "--threads",
        "1",
        "--up=+y",
        "--out",
        o,
    ];
    let strict: Vec<&str> = [s, b, "--no-repair"].iter().chain(&args).copied().collect();
    let r = run(&strict);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("bad_spot.obj"), "{err}");
    assert!(!out.exists(), "a refused run wrote {}", out.display());
    let all: Vec<&str> = [s, b].iter().chain(&args).copied().collect();
    let r = run(&all);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    assert!(
        err.contains("B (") && err.contains("repaired: closed 1 hole"),
        "{err}"
    );
    // Tables in the files' indices: one line per vertex of each file, faces of the other file.
    let ab = table(&out.join("a_to_b.txt"));
    let ba = table(&out.join("b_to_a.txt"));
    assert_eq!(
        (ab.len(), ba.len()),
        (spot.vertices.len(), bad.vertices.len())
    );
    assert!(ab.iter().all(|(f, _)| *f < bad.faces.len()));
    assert!(ba.iter().all(|(f, _)| *f < spot.faces.len()));
    // No image lands on a face the repair dropped: the holed spot's faces come first, then the
    // duplicate, the fin and the floater's 320 faces.
    let n0 = bad.faces.len() - 2 - 320;
    assert!(n0 < spot.faces.len());
    assert!(ab.iter().all(|(f, _)| *f < n0));
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report"))
            .expect("json");
    let kinds: Vec<&str> = rep["inputs"]["b"]["repairs"]
        .as_array()
        .expect("repairs")
        .iter()
        .map(|a| a["kind"].as_str().expect("kind"))
        .collect();
    assert_eq!(
        kinds,
        [
            "duplicate_faces",
            "non_manifold_edges",
            "floaters",
            "orientation",
            "holes",
            "unreferenced_vertices"
        ],
        "{}",
        rep["inputs"]["b"]
    );
    assert_eq!(
        rep["inputs"]["a"]["repairs"].as_array().map(Vec::len),
        Some(0)
    );
    assert_eq!(
        rep["inputs"]["b"]["vertices"].as_u64(),
        Some(bad.vertices.len() as u64)
    );
    // B's mask: the floater's 162 vertices, the fin's tip, the unreferenced vertex and the vertices
    // inside the hole are dropped; everything else is real.
    let real = mask(&out.join("b_real.txt"));
    assert_eq!(real.len(), bad.vertices.len());
    let dropped_vertices = real.iter().filter(|&&k| !k).count();
    assert!(
        (162 + 2..162 + 2 + 40).contains(&dropped_vertices),
        "{dropped_vertices}"
    );
    assert!(real[..spot.vertices.len()].iter().filter(|&&k| k).count() > spot.vertices.len() - 40);
    assert_eq!(
        mask(&out.join("a_to_b_in_hole.txt")).len(),
        spot.vertices.len()
    );
    assert!(!out.join("a_real.txt").exists(), "A needed no repair");
}

/// `semmap register`: a scan made from spot (4 holes of 2–5 % of the diagonal, noise, a floater, a
/// fin, a duplicated face) registered onto the clean spot. Scan vertex i is spot's vertex i, so the
/// registration error is known; the template vertices that fell into the scan's holes are flagged.
#[test]
fn register_a_holed_noisy_scan_onto_its_template() {
    use semmap::mesh::defects::{scan, ScanDamage};
    let dir = tempfile::tempdir().expect("tmp");
    let spot_path = repo().join("examples/spot.obj");
    let spot = semmap::mesh::load_mesh(&spot_path).expect("spot").0;
    let damage = ScanDamage::default();
    let sc = scan(&spot, &damage);
    let scan_path = dir.path().join("scan.obj");
    semmap::mesh::save_obj(&scan_path, &sc, None).expect("write");
    // At full resolution, and decimated to 3,000 faces for the stages (the tables still for every
    // scan vertex).
    for max_faces in ["20000", "3000"] {
        check_registration(
            &dir.path().join(max_faces),
            &scan_path,
            &spot_path,
            &sc,
            &spot,
            &damage,
            max_faces,
        );
    }
}

fn check_registration(
    out: &Path,
    scan_path: &Path,
    spot_path: &Path,
    sc: &semmap::Mesh,
    spot: &semmap::Mesh,
    damage: &semmap::mesh::defects::ScanDamage,
    max_faces: &str,
) {
    let r = run(&[
        "register",
        scan_path.to_str().expect("path"),
        spot_path.to_str().expect("path"),
        "--views",
        "4x2",
        "--iterations",
        "300",
        "--refine-iterations",
        "150",
        "--refine-k",
        "60",
        "--up=+y",
        "--max-faces",
        max_faces,
        "--out",
        out.to_str().expect("path"),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    assert_eq!(err.contains("decimated from"), max_faces == "3000", "{err}");
    let ab = table(&out.join("a_to_b.txt"));
    let real = mask(&out.join("a_real.txt"));
    let in_hole = mask(&out.join("b_to_a_in_hole.txt"));
    assert_eq!(
        (ab.len(), real.len()),
        (sc.vertices.len(), sc.vertices.len())
    );
    assert_eq!(in_hole.len(), spot.vertices.len());
    // The error of every real scan vertex against its own vertex on spot, ÷ √area.
    let pos = |(f, b): (usize, [f64; 3])| {
        let c = spot.corners(f);
        [0, 1, 2].map(|k| b[0] * c[0][k] + b[1] * c[1][k] + b[2] * c[2][k])
    };
    let scale = spot.area().sqrt();
    let mut e: Vec<f64> = (0..spot.vertices.len())
        .filter(|&v| real[v])
        .map(|v| semmap::mesh::dist(pos(ab[v]), spot.vertices[v]) / scale)
        .collect();
    e.sort_by(f64::total_cmp);
    let median = e[e.len() / 2];
    eprintln!(
        "max faces {max_faces}: registration error ÷ √area: median {median:.4}, 90th {:.4}",
        e[e.len() * 9 / 10]
    );
    assert!(median < 0.05, "median registration error {median}");
    // Spot vertices the scan lost to its holes map into the fills, and are flagged; real ones are not.
    let lost: Vec<usize> = (0..spot.vertices.len()).filter(|&v| !real[v]).collect();
    assert!(lost.len() > 20, "{} vertices in holes", lost.len());
    let flagged = lost.iter().filter(|&&v| in_hole[v]).count();
    assert!(
        2 * flagged > lost.len(),
        "{flagged} of {} lost vertices flagged",
        lost.len()
    );
    let false_flags = (0..spot.vertices.len())
        .filter(|&v| real[v] && in_hole[v])
        .count();
    assert!(
        false_flags * 20 < spot.vertices.len(),
        "{false_flags} real vertices flagged"
    );
    // The saved map (`semmap apply`) at scan vertices gives their table lines (the surfaces rebuilt
    // as registration made them, decimated or not).
    let faces: Vec<usize> = (0..sc.faces.len())
        .step_by(53)
        .filter(|&f| real[sc.faces[f][0] as usize])
        .collect();
    let pts = out.join("points.txt");
    let text: String = faces.iter().map(|f| format!("{f} 1 0 0\n")).collect();
    std::fs::write(&pts, text).expect("points");
    let images = out.join("images.txt");
    let r = run(&[
        "apply",
        out.to_str().expect("path"),
        "--points",
        pts.to_str().expect("path"),
        "--out",
        images.to_str().expect("path"),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let got = table(&images);
    let same = got
        .iter()
        .zip(&faces)
        .filter(|(g, &f)| semmap::mesh::dist(pos(**g), pos(ab[sc.faces[f][0] as usize])) < 1e-6)
        .count();
    assert!(
        10 * same >= 8 * faces.len(),
        "{same} of {} apply images agree with the table",
        faces.len()
    );
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report"))
            .expect("json");
    let holes = rep["inputs"]["a"]["repairs"]
        .as_array()
        .expect("repairs")
        .iter()
        .find(|a| a["kind"] == "holes")
        .expect("holes repaired");
    assert_eq!(holes["count"].as_u64(), Some(damage.holes as u64));
}

/// `--landmarks`: spot against a copy turned by a rotation no up-axis search can find (about a
/// tilted axis): five landmark pairs turn B back (Kabsch), the orientation search is skipped, the
/// map holds the landmarks and is accurate against the identity; a bad landmark file fails first,
/// naming the file and the line, and writes nothing.
#[test]
fn landmarks_turn_b_and_hold_in_the_map() {
    let dir = tempfile::tempdir().expect("tmp");
    let spot = repo().join("examples/spot.obj");
    let mut m = semmap::mesh::load_mesh(&spot).expect("spot").0;
    let nv = m.vertices.len();
    // 100° about the unit axis (1, 2, 2)/3 (Rodrigues).
    let (k, t) = ([1.0 / 3.0, 2.0 / 3.0, 2.0 / 3.0], 100f64.to_radians());
    let (c, s) = (t.cos(), t.sin());
    let rot = |p: [f64; 3]| {
        let kxp = [
            k[1] * p[2] - k[2] * p[1],
            k[2] * p[0] - k[0] * p[2],
            k[0] * p[1] - k[1] * p[0],
        ];
        let kdp = k[0] * p[0] + k[1] * p[1] + k[2] * p[2];
        [0, 1, 2].map(|i| p[i] * c + kxp[i] * s + k[i] * kdp * (1.0 - c))
    };
    for v in &mut m.vertices {
        *v = rot(*v);
    }
    let turned = dir.path().join("spot_turned.obj");
    let mut obj = String::new();
    for v in &m.vertices {
        obj += &format!("v {} {} {}\n", v[0], v[1], v[2]);
    }
    for f in &m.faces {
        obj += &format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1);
    }
    std::fs::write(&turned, obj).expect("obj");
    // Ground truth: the identity, every vertex.
    let vts = dir.path().join("id.vts");
    let ids: String = (1..=nv).map(|i| format!("{i}\n")).collect();
    std::fs::write(&vts, ids).expect("vts");
    let lm = dir.path().join("landmarks.txt");
    std::fs::write(
        &lm,
        "# spot: five vertices\n12 12\n700 700\n1500 1500\n2200 2200\n2900 2900\n",
    )
    .expect("landmarks");
    let out = dir.path().join("map");
    let p = |x: &Path| x.to_str().expect("path").to_string();
    let (s, t, v, l, o) = (p(&spot), p(&turned), p(&vts), p(&lm), p(&out));
    let args = |landmarks: &str| {
        vec![
            s.clone(),
            t.clone(),
            "--landmarks".into(),
            landmarks.to_string(),
            "--views".into(),
            "2x1".into(),
            "--iterations".into(),
            "300".into(),
            "--no-refine".into(),
            "--threads".into(),
            "1".into(),
            "--up=+y".into(),
            "--gt-a".into(),
            v.clone(),
            "--gt-b".into(),
            v.clone(),
            "--quiet".into(),
            "--out".into(),
            o.clone(),
        ]
    };
    let r = semmap().args(args(&l)).output().expect("run");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report"))
            .expect("json");
    let lr = &rep["landmarks"];
    assert_eq!(lr["count"].as_u64(), Some(5), "{lr}");
    assert_eq!(lr["oriented"].as_bool(), Some(true), "{lr}");
    assert!(lr["rigid_rms_x100"].as_f64().unwrap_or(1.0) < 1e-3, "{lr}");
    assert!(
        rep["orientation"].is_null(),
        "the search ran: {}",
        rep["orientation"]
    );
    assert!(lr["error_x100_max"].as_f64().unwrap_or(100.0) < 3.0, "{lr}");
    let acc = rep["metrics"]["acc_x100"]["mean"].as_f64().unwrap_or(100.0);
    assert!(acc < 6.0, "Acc {acc}: {}", rep["metrics"]);
    assert!(
        String::from_utf8_lossy(&r.stdout).contains("5 landmarks (B turned by them)"),
        "{}",
        String::from_utf8_lossy(&r.stdout)
    );
    // The cones are three of the landmarks (spread far enough apart).
    assert_eq!(
        rep["cones"]["from_landmarks"].as_bool(),
        Some(true),
        "{}",
        rep["cones"]
    );
    // The landmark map (--no-vit): no model, no matches; the landmarks give the cones and the map,
    // and the confidence is the share of them held.
    let mut no_vit = args(&l);
    no_vit.push("--no-vit".into());
    no_vit.extend(["--model".into(), "/nonexistent/model.onnx".into()]);
    let r = semmap().args(&no_vit).output().expect("run");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report"))
            .expect("json");
    assert_eq!(rep["fuzzy_matches"].as_u64(), Some(0), "{rep}");
    assert_eq!(rep["cones"]["from_landmarks"].as_bool(), Some(true));
    let lm_ids = [12u64, 700, 1500, 2200, 2900];
    for k in ["root", "a", "c"] {
        let v = rep["cones"]["a"][k].as_u64().expect("cone");
        assert!(lm_ids.contains(&v), "cone {k} = {v} is not a landmark");
        assert_eq!(rep["cones"]["b"][k], rep["cones"]["a"][k]);
    }
    assert_eq!(
        rep["confidence"].as_f64(),
        rep["landmarks"]["held_share"].as_f64(),
        "{rep}"
    );
    let acc = rep["metrics"]["acc_x100"]["mean"].as_f64().unwrap_or(100.0);
    assert!(acc < 3.0, "landmark map Acc {acc}");
    // A landmark past B's last vertex: refused with the file and line before any work.
    let bad = dir.path().join("bad.txt");
    std::fs::write(&bad, format!("0 0\n1 {nv}\n")).expect("bad");
    let out2 = dir.path().join("bad_out");
    let mut a2 = args(&p(&bad));
    let last = a2.len() - 1;
    a2[last] = p(&out2);
    let r = semmap().args(a2).output().expect("run");
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("bad.txt, line 2") && err.contains("out of range"),
        "{err}"
    );
    assert!(!out2.exists());
}

/// `semmap A B` on two meshes above `--max-faces`: both are decimated for the stages, said on
/// stderr and in report.json, and the tables still hold a line for every vertex of each file,
/// made through h from its closest point on the decimated surface. Both files are spot refined by
/// longest-edge bisection (the surface unchanged, spot's vertices first with their indices), A
/// and B differently, so the map should send spot's vertex i on A to spot's vertex i on B.
#[test]
fn a_pair_above_max_faces_is_decimated_and_tabled_at_every_vertex() {
    let dir = tempfile::tempdir().expect("tmp");
    let spot = semmap::mesh::load_mesh(&repo().join("examples/spot.obj"))
        .expect("spot")
        .0;
    let n0 = spot.vertices.len();
    let (ma, mb) = (
        semmap::mesh::subdivide::refine_to(&spot, 3 * spot.faces.len()),
        semmap::mesh::subdivide::refine_to(&spot, 2 * spot.faces.len()),
    );
    let (pa, pb) = (dir.path().join("a.obj"), dir.path().join("b.obj"));
    semmap::mesh::save_obj(&pa, &ma, None).expect("write");
    semmap::mesh::save_obj(&pb, &mb, None).expect("write");
    // Six landmarks at spot's extremes, the same vertex on both.
    let lm: String = (0..6)
        .map(|k| {
            let key = |v: &usize| spot.vertices[*v][k / 2] * if k % 2 == 0 { 1.0 } else { -1.0 };
            let v = (0..n0)
                .max_by(|x, y| key(x).total_cmp(&key(y)))
                .expect("vertex");
            format!("{v} {v}\n")
        })
        .collect();
    let lm_path = dir.path().join("landmarks.txt");
    std::fs::write(&lm_path, lm).expect("write");
    let out = dir.path().join("out");
    let r = run(&[
        pa.to_str().expect("path"),
        pb.to_str().expect("path"),
        "--landmarks",
        lm_path.to_str().expect("path"),
        "--no-vit",
        "--iterations",
        "300",
        "--refine-iterations",
        "150",
        "--refine-k",
        "60",
        "--max-faces",
        "6000",
        "--out",
        out.to_str().expect("path"),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    assert_eq!(err.matches("decimated from").count(), 2, "{err}");
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report"))
            .expect("json");
    for (side, m) in [("a", &ma), ("b", &mb)] {
        let d = &rep["inputs"][side]["decimated"];
        assert_eq!(d["from_faces"].as_u64(), Some(m.faces.len() as u64), "{d}");
        let faces = d["faces"].as_u64().expect("faces");
        assert!((4500..=6600).contains(&faces), "{d}");
        // The file's vertices lie close to the decimated surface (spot's diagonal is ~2).
        assert!(
            d["vertex_distance_max"].as_f64().expect("max") < 0.02,
            "{d}"
        );
    }
    assert!(
        rep["seconds"]["decimate"].as_f64().is_some(),
        "{}",
        rep["seconds"]
    );
    assert!(rep["peak_rss_mib"].as_f64().expect("rss") > 10.0);
    // The report page shows the decimated surfaces (a large scan's would be ~100 MB), and loads.
    let html = std::fs::read_to_string(out.join("report.html")).expect("report.html");
    assert!(
        html.contains("\"shown\":\"stages\""),
        "the page shows the stages' surfaces"
    );
    if let Some(browser) = chromium() {
        let page = out.join("report.html");
        let r = browse(
            &browser,
            &format!("file://{}#pick=b:0", page.display()),
            &["--dump-dom"],
        );
        let dom = String::from_utf8_lossy(&r.stdout);
        assert!(
            dom.contains("data-ready=\"1\""),
            "{}",
            pre_text(&dom, "errors").unwrap_or_default()
        );
        let errors = pre_text(&dom, "errors").expect("errors element");
        assert!(errors.trim().is_empty(), "script errors: {errors}");
        let pick: serde_json::Value =
            serde_json::from_str(&pre_text(&dom, "pick").expect("pick")).expect("pick json");
        assert_eq!(pick["side"], "b", "{pick}");
    }
    // Every vertex of each file has its line, and spot's vertices land on themselves.
    let (ab, ba) = (
        table(&out.join("a_to_b.txt")),
        table(&out.join("b_to_a.txt")),
    );
    assert_eq!((ab.len(), ba.len()), (ma.vertices.len(), mb.vertices.len()));
    let scale = spot.area().sqrt();
    let median_error = |t: &[(usize, [f64; 3])], target: &semmap::Mesh| {
        let mut e: Vec<f64> = (0..n0)
            .map(|v| {
                let (f, b) = t[v];
                let c = target.corners(f);
                let p = [0, 1, 2].map(|k| b[0] * c[0][k] + b[1] * c[1][k] + b[2] * c[2][k]);
                semmap::mesh::dist(p, spot.vertices[v]) / scale
            })
            .collect();
        e.sort_by(f64::total_cmp);
        e[e.len() / 2]
    };
    let (eab, eba) = (median_error(&ab, &mb), median_error(&ba, &ma));
    eprintln!("decimated pair: median error ÷ √area A → B {eab:.4}, B → A {eba:.4}");
    assert!(eab < 0.03 && eba < 0.03, "{eab} {eba}");
}

/// `semmap resize` both ways, scored by `semmap ncs eval` with a mesh in place of a model: the
/// refined copy is the same surface (Chamfer ~0, every vertex of spot kept at its index), the
/// simplified one is farther the fewer faces it keeps.
#[test]
fn resize_simplifies_and_refines_and_eval_scores_meshes() {
    let dir = tempfile::tempdir().expect("tmp");
    let spot_path = repo().join("examples/spot.obj");
    let spot = semmap::mesh::load_mesh(&spot_path).expect("spot").0;
    let p2s = |path: &Path| -> (f64, u64) {
        let json = dir.path().join("eval.json");
        let r = run(&[
            "ncs",
            "eval",
            path.to_str().expect("path"),
            spot_path.to_str().expect("path"),
            "--samples",
            "20000",
            "--json",
            json.to_str().expect("path"),
        ]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let j: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("json");
        (
            j["chamfer_p2s"].as_f64().expect("p2s"),
            j["faces"].as_u64().expect("faces"),
        )
    };
    let resize = |faces: &str, refine: bool, name: &str| {
        let out = dir.path().join(name);
        let mut args = vec![
            "resize",
            spot_path.to_str().expect("path"),
            "--faces",
            faces,
            "--out",
            out.to_str().expect("path"),
        ];
        if refine {
            args.push("--refine");
        }
        let r = run(&args);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        out
    };
    let fine = resize("20000", true, "fine.off");
    let m = semmap::mesh::load_mesh(&fine).expect("fine").0;
    assert_eq!(&m.vertices[..spot.vertices.len()], &spot.vertices[..]);
    let (e_fine, f_fine) = p2s(&fine);
    let (e_2k, f_2k) = p2s(&resize("2000", false, "s2000.ply"));
    let (e_500, f_500) = p2s(&resize("500", false, "s500.obj"));
    eprintln!(
        "p2s ×10³: refined {e_fine:.4} ({f_fine} faces), {e_2k:.3} ({f_2k}), {e_500:.3} ({f_500})"
    );
    assert!(f_fine >= 20000 && (1500..=2100).contains(&f_2k) && (350..=520).contains(&f_500));
    assert!(
        e_fine < 0.05 && e_fine < e_2k && e_2k < e_500,
        "{e_fine} {e_2k} {e_500}"
    );
}

/// `report.json` without what may differ between two runs of one map: the times and the peak
/// memory (measurements of the run, not results).
/// A short schedule for pair runs whose maps only need to be made, not to be good: two views,
/// 60 + 40 steps of h, one thread, upright as given, quiet.
const QUICK_PAIR: [&str; 12] = [
    "--views",
    "2x1",
    "--iterations",
    "60",
    "--refine-iterations",
    "40",
    "--refine-k",
    "20",
    "--threads",
    "1",
    "--up=+y",
    "--quiet",
];

fn report_without_times(dir: &Path) -> serde_json::Value {
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(m) => {
                m.retain(|k, _| !k.contains("seconds") && k != "times" && !k.contains("rss"));
                m.values_mut().for_each(strip);
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).expect("report"))
            .expect("report json");
    strip(&mut v);
    v
}

/// Every file in `dir` (and its cache) but the temporaries is whole: every JSON file parses and
/// every table has one line per vertex.
fn all_whole(dir: &Path, nv: usize) {
    let mut files = Vec::new();
    for d in [dir.to_path_buf(), dir.join("cache")] {
        if let Ok(rd) = std::fs::read_dir(&d) {
            files.extend(rd.map(|e| e.expect("entry").path()).filter(|p| p.is_file()));
        }
    }
    for f in files {
        let name = f.file_name().expect("name").to_string_lossy().into_owned();
        if name.starts_with('.') && name.ends_with(".tmp") {
            // The temporary of a write the kill cut short: never read, never an output.
            continue;
        }
        if name.ends_with(".json") {
            let text = std::fs::read_to_string(&f).expect("read");
            serde_json::from_str::<serde_json::Value>(&text)
                .unwrap_or_else(|e| panic!("{name} is torn: {e}"));
        }
        if name.ends_with("_to_b.txt") || name.ends_with("_to_a.txt") {
            let text = std::fs::read_to_string(&f).expect("read");
            assert_eq!(text.lines().count(), nv, "{name} is torn");
            assert!(text.ends_with('\n'), "{name} is torn");
        }
    }
}

#[test]
fn a_pair_killed_at_points_over_its_run_resumes_whole_and_two_runs_are_byte_identical() {
    let dir = tempfile::tempdir().expect("tmp");
    let blob = repo().join("tests/data/blob.obj");
    let nv = semmap::mesh::load_mesh(&blob)
        .expect("blob")
        .0
        .vertices
        .len();
    let b = blob.to_str().expect("path");
    let args = |out: &Path| -> Vec<String> {
        let mut a = vec![b, b];
        a.extend(QUICK_PAIR);
        a.extend(["--out", out.to_str().expect("path")]);
        a.into_iter().map(String::from).collect()
    };
    // Two uninterrupted runs into two folders: byte-identical tables, equal reports but for times.
    let (one, two) = (dir.path().join("one"), dir.path().join("two"));
    let t0 = std::time::Instant::now();
    let r = semmap().args(args(&one)).output().expect("run");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let whole = t0.elapsed();
    let r = semmap().args(args(&two)).output().expect("run");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    for t in [
        "a_to_b.txt",
        "b_to_a.txt",
        "matches.bin",
        "map_h.json",
        "map_h.pt",
        "a.glb",
        "b.glb",
    ] {
        assert!(
            std::fs::read(one.join(t)).expect("one") == std::fs::read(two.join(t)).expect("two"),
            "{t} differs between two runs"
        );
    }
    assert_eq!(report_without_times(&one), report_without_times(&two));
    // A third folder, SIGKILLed (Child::kill) at points spread over the run — the loading,
    // matching, layout, distillation, refinement and writing stages — each time rerun into the
    // same folder; after every kill everything there is whole, and the last run's outputs are
    // those of the uninterrupted runs.
    let three = dir.path().join("three");
    for k in 1..=6 {
        let mut child = semmap()
            .args(args(&three))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("spawn");
        std::thread::sleep(whole.mul_f64(k as f64 / 7.0));
        let _ = child.kill();
        let _ = child.wait();
        all_whole(&three, nv);
    }
    let r = semmap().args(args(&three)).output().expect("run");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    all_whole(&three, nv);
    for t in ["a_to_b.txt", "b_to_a.txt", "matches.bin", "map_h.pt"] {
        assert!(
            std::fs::read(one.join(t)).expect("one")
                == std::fs::read(three.join(t)).expect("three"),
            "{t} differs after the kills"
        );
    }
    // The same report, but for what the cache says: the last run took the stages the killed runs
    // had finished from it.
    let (mut r1, mut r3) = (report_without_times(&one), report_without_times(&three));
    assert_eq!(r3["cache"]["matches"], "hit", "{}", r3["cache"]);
    for r in [&mut r1, &mut r3] {
        r.as_object_mut().expect("object").remove("cache");
    }
    assert_eq!(r1, r3);
}

/// The browser the report page's test drives: `SEMMAP_CHROMIUM`, else Chromium on the path.
fn chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("SEMMAP_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    ["chromium", "chromium-browser", "google-chrome"]
        .into_iter()
        .find_map(|name| {
            std::env::var_os("PATH").and_then(|paths| {
                std::env::split_paths(&paths)
                    .map(|d| d.join(name))
                    .find(|p| p.is_file())
            })
        })
}

/// Headless Chromium on `url` with `extra` flags (a fixed window, time to run the page's scripts).
fn browse(browser: &Path, url: &str, extra: &[&str]) -> std::process::Output {
    let profile = tempfile::tempdir().expect("profile");
    Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--hide-scrollbars",
            "--disable-dev-shm-usage",
            "--window-size=1400,900",
            "--virtual-time-budget=30000",
            "--no-first-run",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .args(extra)
        .arg(url)
        .output()
        .expect("run chromium")
}

/// The element `<pre id="ID">…</pre>`'s text in a dumped DOM (the JSON written there has no `<`).
fn pre_text(dom: &str, id: &str) -> Option<String> {
    let open = dom.find(&format!("<pre id=\"{id}\""))?;
    let start = open + dom[open..].find('>')? + 1;
    let end = start + dom[start..].find("</pre>")?;
    Some(
        dom[start..end]
            .replace("&quot;", "\"")
            .replace("&gt;", ">")
            .replace("&lt;", "<")
            .replace("&amp;", "&"),
    )
}

/// report.html in a real browser: it loads without script errors; a click (the page's own pointer
/// path, at the screen point of A's vertex farthest from A's centroid, which nothing hides once
/// the camera looks at it from outside) picks that vertex and shows the image the A → B table
/// gives; in the screenshot both canvases show coloured shapes and the magenta marks sit where the
/// page says it drew them. a.glb and b.glb read back with the gltf crate's reader.
fn check_report_page(out: &Path, a_file: &Path) {
    let (a, _) = semmap::mesh::load_mesh(a_file).expect("A");
    for (name, nv) in [("a.glb", a.vertices.len()), ("b.glb", a.vertices.len())] {
        let bytes = std::fs::read(out.join(name)).expect("glb");
        let g = gltf::Gltf::from_slice(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
        let blob = g.blob.as_deref().expect("binary chunk");
        let prim = g
            .meshes()
            .next()
            .expect("mesh")
            .primitives()
            .next()
            .expect("primitive");
        let r = prim.reader(|_| Some(blob));
        assert_eq!(r.read_positions().expect("positions").count(), nv, "{name}");
        assert_eq!(
            r.read_colors(0).expect("colours").into_rgb_u8().count(),
            nv,
            "{name}"
        );
    }
    let page = out.join("report.html");
    let html = std::fs::read_to_string(&page).expect("report.html");
    assert!(html.contains("<canvas id=\"canvas-a\"") && !html.contains("SEMMAP_DATA"));
    assert!(
        html.contains("\"shown\":\"files\""),
        "the files' own meshes and tables"
    );
    let Some(browser) = chromium() else {
        eprintln!(
            "SKIPPED the report page's browser test: no Chromium (scripts/test.sh installs Debian's chromium; SEMMAP_CHROMIUM names another)"
        );
        return;
    };
    let n = a.vertices.len() as f64;
    let c = [0, 1, 2].map(|k| a.vertices.iter().map(|v| v[k]).sum::<f64>() / n);
    let v = (0..a.vertices.len())
        .max_by(|&i, &j| {
            semmap::mesh::dist(a.vertices[i], c).total_cmp(&semmap::mesh::dist(a.vertices[j], c))
        })
        .expect("vertex");
    let url = format!("file://{}#pick=a:{v}", page.display());
    let r = browse(&browser, &url, &["--dump-dom"]);
    let dom = String::from_utf8_lossy(&r.stdout);
    assert!(
        dom.contains("data-ready=\"1\""),
        "the page did not finish loading: {}\n{}",
        pre_text(&dom, "errors").unwrap_or_default(),
        String::from_utf8_lossy(&r.stderr)
    );
    let errors = pre_text(&dom, "errors").expect("errors element");
    assert!(errors.trim().is_empty(), "script errors: {errors}");
    let pick: serde_json::Value =
        serde_json::from_str(&pre_text(&dom, "pick").expect("pick element")).expect("pick json");
    assert_eq!(pick["requested"].as_u64(), Some(v as u64), "{pick}");
    assert_eq!(
        pick["vertex"].as_u64(),
        Some(v as u64),
        "the click picked another vertex: {pick}"
    );
    let (face, bary) = table(&out.join("a_to_b.txt"))[v];
    assert_eq!(pick["image"]["face"].as_u64(), Some(face as u64), "{pick}");
    for k in 0..3 {
        let b = pick["image"]["bary"][k].as_f64().expect("bary");
        assert!(
            (b - bary[k]).abs() < 1e-5,
            "bary {k}: page {b} vs table {}",
            bary[k]
        );
    }
    // The screenshot: both canvases drawn, in colour, and the marks where the page put them.
    let shot_dir = tempfile::tempdir().expect("tmp");
    let shot = shot_dir.path().join("page.png");
    let r = browse(
        &browser,
        &url,
        &[&format!("--screenshot={}", shot.display())],
    );
    let img = image::open(&shot)
        .unwrap_or_else(|e| {
            panic!(
                "no screenshot ({e}): {}",
                String::from_utf8_lossy(&r.stderr)
            )
        })
        .to_rgb8();
    let xy = |v: &serde_json::Value| [0, 1].map(|k| v[k].as_f64().expect("xy").round() as u32);
    for side in ["a", "b"] {
        let b = &pick["canvases"][side];
        let [l, t, w, h] = [0, 1, 2, 3].map(|k| b[k].as_f64().expect("rect") as u32);
        let (mut drawn, mut coloured, mut total) = (0, 0, 0);
        let mut hues = std::collections::BTreeSet::new();
        for y in t + 2..t + h - 2 {
            for x in l + 2..l + w - 2 {
                let p = img.get_pixel(x, y).0.map(|c| c as i32);
                total += 1;
                if p.iter().any(|&c| c < 245) {
                    drawn += 1;
                }
                let (mx, mn) = (*p.iter().max().expect("rgb"), *p.iter().min().expect("rgb"));
                if mx - mn > 40 {
                    coloured += 1;
                    hues.insert(p.map(|c| c / 32));
                }
            }
        }
        assert!(
            drawn * 10 > total,
            "canvas {side}: {drawn} of {total} pixels drawn"
        );
        assert!(
            coloured * 20 > total,
            "canvas {side}: {coloured} of {total} pixels in colour"
        );
        assert!(hues.len() > 20, "canvas {side}: {} colours", hues.len());
    }
    for key in ["page_xy", "image_page_xy"] {
        let [x, y] = xy(&pick[key]);
        let p = img.get_pixel(x, y).0;
        assert!(
            p[0] > 200 && p[1] < 80 && p[2] > 200,
            "{key}: ({x}, {y}) is {p:?}, not the magenta mark"
        );
    }
}

/// `semmap batch`: a list of three pairs, one of which cannot be mapped (a torus): the other two
/// are mapped (the third, the first again, takes its fuzzy matches from the batch's shared
/// cache), the failure is a row with its error and the exit code says so; the table, the overview
/// and the index page are written. Killed half-way and rerun, it skips what was finished, redoes
/// the pair cut short, and ends with every pair whole.
#[test]
fn batch_maps_a_list_carries_on_past_a_failing_pair_and_resumes_after_a_kill() {
    let dir = tempfile::tempdir().expect("tmp");
    std::fs::copy(
        repo().join("tests/data/blob.obj"),
        dir.path().join("blob.obj"),
    )
    .expect("blob");
    let torus = repo().join("tests/data/malformed/torus_genus1.obj");
    let list = dir.path().join("pairs.txt");
    std::fs::write(
        &list,
        format!(
            "# two pairs and one that cannot be mapped\nblob.obj blob.obj\n{} blob.obj\n\nblob.obj blob.obj  # again\n",
            torus.display()
        ),
    )
    .expect("list");
    let nv = semmap::mesh::load_mesh(&dir.path().join("blob.obj"))
        .expect("blob")
        .0
        .vertices
        .len();
    let args = |out: &Path| -> Vec<String> {
        let mut a = vec!["batch", list.to_str().expect("path")];
        a.extend(QUICK_PAIR);
        a.extend(["--out", out.to_str().expect("path")]);
        a.into_iter().map(String::from).collect()
    };
    let one = dir.path().join("one");
    let t0 = std::time::Instant::now();
    let r = semmap().args(args(&one)).output().expect("run");
    let whole = t0.elapsed();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(
        r.status.code(),
        Some(1),
        "a failed pair makes exit code 1: {err}"
    );
    assert!(
        err.contains("002-torus_genus1-blob: failed") && err.contains("torus_genus1.obj"),
        "{err}"
    );
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(one.join("batch.json")).expect("json"))
            .expect("batch.json");
    let status: Vec<&str> = (0..3)
        .map(|i| rows[i]["status"].as_str().expect("status"))
        .collect();
    assert_eq!(status, ["mapped", "failed", "mapped"], "{rows}");
    assert!(
        rows[1]["error"].as_str().expect("error").contains("genus"),
        "{rows}"
    );
    for i in [0, 2] {
        assert!(
            rows[i]["confidence"].is_f64() && rows[i]["seconds"]["map"].is_f64(),
            "{rows}"
        );
        let d = one.join(rows[i]["dir"].as_str().expect("dir"));
        for f in ["a_to_b.txt", "report.html", "summary.png", "a.glb"] {
            assert!(d.join(f).is_file(), "{}: {f}", d.display());
        }
        all_whole(&d, nv);
    }
    let rep3: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(one.join("003-blob-blob/report.json")).expect("report"),
    )
    .expect("json");
    assert_eq!(
        rep3["cache"]["matches"], "hit",
        "the batch's cache is shared"
    );
    assert!(
        std::fs::read(one.join("001-blob-blob/a_to_b.txt")).expect("1")
            == std::fs::read(one.join("003-blob-blob/a_to_b.txt")).expect("3"),
        "one pair twice, one map"
    );
    let csv = std::fs::read_to_string(one.join("batch.csv")).expect("csv");
    assert_eq!(csv.lines().count(), 4, "{csv}");
    assert!(csv
        .lines()
        .next()
        .expect("header")
        .contains("seconds_matches"));
    let index = std::fs::read_to_string(one.join("index.html")).expect("index");
    assert!(
        index.contains("href=\"001-blob-blob/report.html\"")
            && index.contains("href=\"003-blob-blob/report.html\"")
            && !index.contains("href=\"002-torus_genus1-blob/report.html\""),
        "{index}"
    );
    let overview = image::open(one.join("overview.png")).expect("overview");
    assert_eq!(overview.width(), 3 * 384);
    // Killed half-way into a fresh folder, then rerun: finished pairs skipped, the rest redone.
    let two = dir.path().join("two");
    let mut child = semmap()
        .args(args(&two))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn");
    std::thread::sleep(whole.mul_f64(0.5));
    let _ = child.kill();
    let _ = child.wait();
    let r = semmap().args(args(&two)).output().expect("rerun");
    assert_eq!(
        r.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(two.join("batch.json")).expect("json"))
            .expect("batch.json");
    for i in [0, 2] {
        let s = rows[i]["status"].as_str().expect("status");
        assert!(s == "mapped" || s == "done", "{rows}");
        let d = two.join(rows[i]["dir"].as_str().expect("dir"));
        all_whole(&d, nv);
        assert!(
            std::fs::read(d.join("a_to_b.txt")).expect("two")
                == std::fs::read(one.join("001-blob-blob/a_to_b.txt")).expect("one"),
            "{}: the map after the kill is the uninterrupted one",
            d.display()
        );
    }
    // A third run has nothing left to map.
    let r = semmap().args(args(&two)).output().expect("rerun");
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(two.join("batch.json")).expect("json"))
            .expect("batch.json");
    assert_eq!(rows[0]["status"], "done", "{rows}");
    assert_eq!(rows[2]["status"], "done", "{rows}");
    assert!(String::from_utf8_lossy(&r.stdout).contains("0 mapped, 2 done earlier, 1 failed"));
    // A list naming a missing file is refused before anything runs, with the line.
    std::fs::write(&list, "blob.obj blob.obj\nblob.obj nowhere.obj\n").expect("list");
    let r = semmap()
        .args(args(&dir.path().join("three")))
        .output()
        .expect("run");
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("pairs.txt: line 2") && err.contains("nowhere.obj"),
        "{err}"
    );
    assert!(
        !dir.path().join("three").exists(),
        "nothing written for a bad list"
    );
}

/// Whether a Slurm controller answers here (scripts/test.sh starts a single-node one).
fn slurm_up() -> bool {
    Command::new("sinfo")
        .args(["-h", "-o", "%t"])
        .output()
        .is_ok_and(|o| {
            o.status.success()
                && String::from_utf8_lossy(&o.stdout)
                    .lines()
                    .any(|l| ["idle", "mix", "alloc"].contains(&l.trim()))
        })
}

/// `semmap batch --slurm --wait` on a real single-node Slurm: a job array of one task per pair
/// (the job script and the resolved pair list in OUT/slurm/), each task `semmap batch --only N`;
/// then the table: the pair mapped as a local batch maps it, the torus failed with its error;
/// `semmap batch --collect OUT` gathers the same table again.
#[test]
fn batch_runs_as_a_slurm_job_array_and_collects() {
    if !slurm_up() {
        eprintln!(
            "SKIPPED the Slurm batch test: no Slurm controller answers (scripts/slurm_local.sh start runs one; scripts/test.sh does)"
        );
        return;
    }
    let dir = tempfile::tempdir().expect("tmp");
    std::fs::copy(
        repo().join("tests/data/blob.obj"),
        dir.path().join("blob.obj"),
    )
    .expect("blob");
    // blob2: blob twice as large (the same shape once normalized, another file): blob is A in two
    // pairs, so its views are computed by the first array and read back by the second.
    let blob = std::fs::read_to_string(dir.path().join("blob.obj")).expect("blob");
    let scaled: String = blob
        .lines()
        .map(|l| match l.strip_prefix("v ") {
            Some(xyz) => {
                let v: Vec<String> = xyz
                    .split_whitespace()
                    .map(|x| format!("{}", 2.0 * x.parse::<f64>().expect("coordinate")))
                    .collect();
                format!("v {}\n", v.join(" "))
            }
            None => format!("{l}\n"),
        })
        .collect();
    std::fs::write(dir.path().join("blob2.obj"), scaled).expect("blob2");
    let torus = repo().join("tests/data/malformed/torus_genus1.obj");
    let list = dir.path().join("pairs.txt");
    std::fs::write(
        &list,
        format!(
            "blob.obj blob.obj\nblob.obj blob2.obj\n{} blob.obj\n",
            torus.display()
        ),
    )
    .expect("list");
    let out = dir.path().join("out");
    let o = out.to_str().expect("path");
    let opts = [
        "--views",
        "2x1",
        "--iterations",
        "60",
        "--refine-iterations",
        "40",
        "--refine-k",
        "20",
        "--up=+y",
    ];
    let mut args = vec!["batch", list.to_str().expect("path"), "--slurm", "--wait"];
    args.extend(["--cpus", "1", "--out", o]);
    args.extend(opts);
    let r = run(&args);
    let (stdout, stderr) = (
        String::from_utf8_lossy(&r.stdout),
        String::from_utf8_lossy(&r.stderr),
    );
    assert_eq!(
        r.status.code(),
        Some(1),
        "the torus fails: {stdout}\n{stderr}"
    );
    assert!(stdout.contains("as Slurm job array"), "{stdout}");
    // The first pair with blob as A runs first (its own array); the other two wait for it.
    let script = std::fs::read_to_string(out.join("slurm/job.sh")).expect("job script");
    let first = std::fs::read_to_string(out.join("slurm/first.sh")).expect("first script");
    assert!(
        first.contains("#SBATCH --array=1-1")
            && script.contains("#SBATCH --array=1-2")
            && script.contains("--only \"$pair\""),
        "{first}\n{script}"
    );
    let idx = |f: &str| std::fs::read_to_string(out.join("slurm").join(f)).expect("indices");
    assert_eq!(
        (idx("first.txt"), idx("job.txt")),
        ("1\n".into(), "2\n3\n".into())
    );
    let exec = script
        .lines()
        .find(|l| l.starts_with("exec "))
        .expect("exec line");
    assert!(
        exec.contains("--refine-k=20")
            && exec.contains("--up=+y")
            && !exec.contains("--slurm")
            && !exec.contains("--wait"),
        "{exec}"
    );
    let logs = std::fs::read_dir(out.join("slurm"))
        .expect("slurm folder")
        .filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.file_name().to_string_lossy().starts_with("task-"))
        })
        .count();
    assert_eq!(logs, 3, "one log per task");
    let table = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("batch.json")).expect("json"))
            .expect("batch.json")
    };
    let rows = table(&out);
    assert_eq!(rows[0]["status"], "done", "{rows}");
    assert_eq!(rows[1]["status"], "done", "{rows}");
    assert_eq!(rows[2]["status"], "failed", "{rows}");
    assert!(
        rows[2]["error"].as_str().expect("error").contains("genus"),
        "{rows}"
    );
    let d = out.join(rows[0]["dir"].as_str().expect("dir"));
    for f in ["a_to_b.txt", "report.html", "report.json"] {
        assert!(d.join(f).is_file(), "{f}");
    }
    let d2 = out.join(rows[1]["dir"].as_str().expect("dir"));
    let report = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("report.json")).expect("report"))
            .expect("report.json")
    };
    let (s1, s2) = (
        &report(&d)["cache"]["shared_views"],
        &report(&d2)["cache"]["shared_views"],
    );
    assert!(
        s1["stored"] == true && s1["reused"] == 0 && s1["runs"].as_u64() > Some(0),
        "the first pair computes blob's views and keeps them: {s1}"
    );
    assert!(
        s2["reused"] == s1["runs"],
        "the second reads every one back: {s2}"
    );
    // The same pairs as a local batch with nothing cached (so nothing shared): the same maps.
    let local = dir.path().join("local");
    let mut args = vec!["batch", list.to_str().expect("path"), "--threads", "1"];
    args.extend([
        "--quiet",
        "--no-cache",
        "--out",
        local.to_str().expect("path"),
    ]);
    args.extend(opts);
    let r = run(&args);
    assert_eq!(
        r.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(
        std::fs::read(d.join("a_to_b.txt")).expect("slurm")
            == std::fs::read(local.join("001-blob-blob/a_to_b.txt")).expect("local"),
        "a Slurm task maps a pair as a local batch does"
    );
    assert!(
        std::fs::read(d2.join("a_to_b.txt")).expect("slurm")
            == std::fs::read(local.join("002-blob-blob2/a_to_b.txt")).expect("local"),
        "A's views read back give the map that computing them gives"
    );
    // --collect gathers the table again from the folders.
    std::fs::remove_file(out.join("batch.json")).expect("rm");
    let r = run(&["batch", "--collect", o]);
    assert_eq!(r.status.code(), Some(1));
    let again = table(&out);
    assert_eq!(again[0]["status"], "done");
    assert_eq!(again[2]["status"], "failed");
    assert_eq!(again[0]["confidence"], rows[0]["confidence"]);
}

/// `semmap untangle` on a twisted table of a bumpy sphere onto a finer copy: the tables written
/// fold far fewer of the source's triangles (by `semmap eval`, FORMATS' Inv) and collapse none; a
/// table of the wrong length is refused with its file named, nothing written.
#[test]
fn untangle_unfolds_a_twisted_table() {
    use semmap::mesh::{shapes, ClosestPoint, SurfacePoint};
    let dir = tempfile::tempdir().expect("tmp");
    let (src, dst) = (shapes::blob(3), shapes::blob(4));
    let (pa, pb) = (dir.path().join("a.obj"), dir.path().join("b.obj"));
    semmap::mesh::save_obj(&pa, &src, None).expect("a");
    semmap::mesh::save_obj(&pb, &dst, None).expect("b");
    // Each vertex turned about z by an angle that swings with its height: a shear that folds.
    let closest = ClosestPoint::new(&dst);
    let table: Vec<semmap::mesh::FacePoint> = src
        .vertices
        .iter()
        .map(|&[x, y, z]| {
            let t = 0.25 * (25.0 * z).sin();
            let q = [x * t.cos() - y * t.sin(), x * t.sin() + y * t.cos(), z];
            match closest.query(q) {
                Some((SurfacePoint::Face { f, bary }, _)) => {
                    semmap::mesh::FacePoint { face: f, bary }
                }
                other => panic!("closest {other:?}"),
            }
        })
        .collect();
    let ab = dir.path().join("twisted.txt");
    semmap::metrics::write_table(&ab, &table).expect("table");
    let s = |p: &Path| p.to_str().expect("path").to_string();
    let out = dir.path().join("out");
    let r = run(&[
        "untangle",
        &s(&pa),
        &s(&pb),
        "--a-to-b",
        &s(&ab),
        "--out",
        &s(&out),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let rec: serde_json::Value = serde_json::from_slice(&r.stdout).expect("json");
    let eval = |t: &Path| -> serde_json::Value {
        let r = run(&["eval", &s(&pa), &s(&pb), "--a-to-b", &s(t)]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        serde_json::from_slice(&r.stdout).expect("eval json")
    };
    let (before, after) = (eval(&ab), eval(&out.join("a_to_b.txt")));
    let inv = |j: &serde_json::Value| j["inv_percent"].as_f64().expect("inv");
    assert!(inv(&before) > 2.0, "{before}");
    assert!(inv(&after) < inv(&before) / 5.0, "{before} -> {after}");
    assert_eq!(after["collapsed_percent"].as_f64(), Some(0.0), "{after}");
    assert_eq!(rec[0]["inv_after"].as_f64(), Some(inv(&after)), "{rec}");
    // A table with a line missing.
    let short = dir.path().join("short.txt");
    let text = std::fs::read_to_string(&ab).expect("read");
    std::fs::write(&short, text.lines().skip(1).collect::<Vec<_>>().join("\n")).expect("write");
    let out2 = dir.path().join("out2");
    let r = run(&[
        "untangle",
        &s(&pa),
        &s(&pb),
        "--a-to-b",
        &s(&short),
        "--out",
        &s(&out2),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("short.txt"), "{err}");
    assert!(!out2.exists());
}
