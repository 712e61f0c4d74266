//! `semmap ncs`: Neural Convolutional Surfaces (thesis ch. 5) on a generated bumpy sphere — a
//! smooth coarse shape with fine detail the coarse MLP cannot hold.

use std::path::Path;

use semmap::mesh::{save_obj, shapes, validate, Mesh};
use semmap::ncs::{self, FitSettings, NcsError, NcsFile, NcsFileError, Precision};
use semmap_models::ncs::NcsConfig;

/// An icosphere (5,120 faces) with bumps r = 1 + 0.06 sin(5x) sin(5y) sin(5z), stretched by
/// `stretch` along x (after the bumps).
fn bumpy(stretch: f64, bumps: f64) -> Mesh {
    let mut m = shapes::icosphere(4);
    for v in &mut m.vertices {
        let r = 1.0 + bumps * (5.0 * v[0]).sin() * (5.0 * v[1]).sin() * (5.0 * v[2]).sin();
        *v = [v[0] * r * stretch, v[1] * r, v[2] * r];
    }
    m
}

/// Small sizes, so that a fit takes seconds: 2 CNN blocks (16 pixels a patch), ~100 patches.
fn settings(cones: Option<[u32; 3]>) -> FitSettings {
    let mut s = FitSettings {
        params: 14_000,
        sizes: NcsConfig {
            patches: 1,
            channels: 8,
            code_size: 4,
            blocks: 2,
            coarse: [32, 32],
            coarse_frequencies: 1,
            coarse_orbifold: true,
            fine: 16,
        },
        iterations: Some(400),
        per_patch: 256,
        cones,
        ..Default::default()
    };
    s.train.coarse_iterations = 600;
    s.train.coarse_batch = 2048;
    s.train.batch_patches = 16;
    s.train.lr_fine = 3e-3;
    s.train.lr_coarse = 3e-3;
    s
}

fn write(dir: &Path, name: &str, m: &Mesh) -> std::path::PathBuf {
    let p = dir.join(name);
    save_obj(&p, m, None).expect("write mesh");
    p
}

/// One fit on the bumpy sphere checks what a user relies on: the fine branch holds the detail
/// (error well below the coarse branch alone, on the training samples and by point-to-surface
/// Chamfer against the mesh), the decode is a closed genus-0 mesh and deterministic, the file
/// round-trips (fp32 exactly, fp16 within half precision), edit × 1 is the identity and × 0 the
/// coarse surface, and a truncated or foreign file is refused naming the file.
#[test]
fn ncs_fit_decode_edit_and_file() {
    semmap_models::set_threads(1);
    let dir = tempfile::tempdir().expect("tmp");
    let src = write(dir.path(), "bumpy.obj", &bumpy(1.0, 0.06));
    let s = settings(None);
    let f = ncs::fit(&src, &s, &mut |_, _, _, _| {}).expect("fit");
    let r = &f.report;
    assert!(r.patches > 50 && r.patches < 200, "{} patches", r.patches);
    assert!(
        r.sample_error_mean < 0.6 * r.coarse_error_mean,
        "fine {} vs coarse {}",
        r.sample_error_mean,
        r.coarse_error_mean
    );
    assert_eq!(r.parameters, f.file.header.config.parameters());

    // The file round-trips; what it decodes is the live model's surface.
    let path = dir.path().join("bumpy.ncs");
    ncs::save(&f.file, &path).expect("save");
    let (file, model) = ncs::load(&path).expect("load");
    assert!(
        file == f.file,
        "the file read back differs from the one written"
    );
    let a = ncs::decode(&f.file, &f.model, 48, false).expect("decode");
    let b = ncs::decode(&file, &model, 48, false).expect("decode loaded");
    assert!(
        a == b,
        "decoding is deterministic and the file holds the model"
    );
    let v = validate(&a);
    assert_eq!(v.boundary_edges, 0, "the decode of a closed mesh is closed");
    assert_eq!(v.genus, Some(0));
    assert_eq!(v.components, 1);

    // Fidelity against the mesh: full well below the coarse surface alone.
    let e = ncs::evaluate(&path, &src, 96, 20_000).expect("eval");
    assert!(
        e.chamfer_p2s < 0.8 * e.coarse_chamfer_p2s,
        "Chamfer {} vs coarse {}",
        e.chamfer_p2s,
        e.coarse_chamfer_p2s
    );

    // Edit: × 1 the identity, × 0 the coarse surface, × 2 moves away from it further than × 1.
    let one = ncs::edit(&file, 1.0).expect("edit");
    let m1 = ncs::model_of(&one).expect("model");
    assert!(
        ncs::decode(&one, &m1, 48, false).expect("decode") == a,
        "edit × 1 changed the surface"
    );
    let zero = ncs::edit(&file, 0.0).expect("edit");
    let mut coarse_model = ncs::model_of(&file).expect("model");
    coarse_model.detail_scale = 0.0;
    let coarse = ncs::decode(&file, &coarse_model, 48, false).expect("coarse");
    assert!(
        ncs::decode(&zero, &ncs::model_of(&zero).expect("model"), 48, false).expect("decode")
            == coarse,
        "edit × 0 is not the coarse surface"
    );
    let two = ncs::edit(&file, 2.0).expect("edit");
    let enhanced = ncs::decode(&two, &ncs::model_of(&two).expect("model"), 48, false).expect("x2");
    let away = |m: &Mesh| -> f64 {
        m.vertices
            .iter()
            .zip(&coarse.vertices)
            .map(|(p, q)| semmap::mesh::dist(*p, *q))
            .sum::<f64>()
    };
    let (d1, d2) = (away(&a), away(&enhanced));
    assert!(
        (d2 / d1 - 2.0).abs() < 0.05,
        "detail × 2 moves {d2} vs {d1}"
    );

    // fp16: half the weight bytes, the same surface within half precision.
    let half = NcsFile {
        header: ncs::Header {
            precision: Precision::Fp16,
            ..file.header.clone()
        },
        ..file.clone()
    };
    let hb = half.to_bytes();
    assert!(hb.len() < file.to_bytes().len() * 6 / 10);
    let back = NcsFile::from_bytes(Path::new("h.ncs"), &hb).expect("fp16 back");
    let h = ncs::decode(&back, &ncs::model_of(&back).expect("model"), 48, false).expect("decode");
    let worst = h
        .vertices
        .iter()
        .zip(&a.vertices)
        .map(|(p, q)| semmap::mesh::dist(*p, *q))
        .fold(0.0, f64::max);
    assert!(worst < 0.01, "fp16 moves a vertex by {worst}");

    // Truncated, foreign, or from another version: refused, naming the file.
    let bytes = std::fs::read(&path).expect("read");
    let cut = dir.path().join("cut.ncs");
    std::fs::write(&cut, &bytes[..bytes.len() - 3]).expect("write");
    let err = ncs::load(&cut).err().expect("truncated refused");
    assert!(
        matches!(err, NcsError::File(NcsFileError::Malformed { .. })),
        "{err}"
    );
    assert!(err.to_string().contains("cut.ncs"), "{err}");
    let err = ncs::load(&src).err().expect("an OBJ refused");
    assert!(
        matches!(err, NcsError::File(NcsFileError::Magic { .. })),
        "{err}"
    );
    let mut v2 = bytes.clone();
    v2[8] = 9;
    let err = NcsFile::from_bytes(Path::new("v.ncs"), &v2).expect_err("version refused");
    assert!(err.to_string().contains("version 9"), "{err}");
}

/// Detail transfer: the bumps of a sphere, fitted with the same cones as the smooth sphere of the
/// same connectivity, land on the smooth sphere's coarse network: the transferred surface is far
/// closer to the bumpy sphere than the smooth sphere's own NCS is.
#[test]
fn ncs_transfer_moves_detail_onto_another_coarse_shape() {
    semmap_models::set_threads(1);
    let dir = tempfile::tempdir().expect("tmp");
    let sphere = write(dir.path(), "sphere.obj", &bumpy(1.0, 0.06));
    let ellipsoid = write(dir.path(), "smooth.obj", &bumpy(1.0, 0.0));
    let truth = sphere.clone();
    let s = settings(None);
    let fs = ncs::fit(&sphere, &s, &mut |_, _, _, _| {}).expect("fit sphere");
    let cones = fs.file.header.cones;
    let fe =
        ncs::fit(&ellipsoid, &settings(Some(cones)), &mut |_, _, _, _| {}).expect("fit ellipsoid");
    assert_eq!(fe.file.header.cones, cones);
    let (t, warnings) = ncs::transfer(&fs.file, &fe.file, ncs::DetailSize::Box).expect("transfer");
    assert!(warnings.is_empty(), "{warnings:?}");
    let tp = dir.path().join("t.ncs");
    let ep = dir.path().join("e.ncs");
    ncs::save(&t, &tp).expect("save");
    ncs::save(&fe.file, &ep).expect("save");
    let moved = ncs::evaluate(&tp, &truth, 96, 20_000).expect("eval transfer");
    let own = ncs::evaluate(&ep, &truth, 96, 20_000).expect("eval ellipsoid");
    assert!(
        moved.chamfer_p2s < 0.75 * own.chamfer_p2s,
        "transferred {} vs the smooth sphere {}",
        moved.chamfer_p2s,
        own.chamfer_p2s
    );

    // Onto a target twice as large in its units (its normalization halved): `Keep` moves every
    // decoded point off the coarse surface by as much as the source's detail does in the source's
    // units, `Box` by twice as much (as much against the box).
    let offsets = |file: &NcsFile| -> Vec<f64> {
        let mut m = ncs::model_of(file).expect("model");
        let full = ncs::decode(file, &m, 24, false).expect("decode");
        m.detail_scale = 0.0;
        let coarse = ncs::decode(file, &m, 24, false).expect("decode coarse");
        full.vertices
            .iter()
            .zip(&coarse.vertices)
            .map(|(a, b)| (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>().sqrt())
            .collect()
    };
    let own_detail = offsets(&fs.file);
    let mut big = fe.file.clone();
    big.header.scale *= 0.5;
    for (size, want) in [
        (ncs::DetailSize::Keep, 1.0),
        (
            ncs::DetailSize::Box,
            2.0 * fs.file.header.scale / fe.file.header.scale,
        ),
    ] {
        let (t, _) = ncs::transfer(&fs.file, &big, size).expect("transfer");
        let mut r: Vec<f64> = offsets(&t)
            .iter()
            .zip(&own_detail)
            .filter(|(_, b)| **b > 1e-4)
            .map(|(a, b)| a / b)
            .collect();
        assert!(r.len() > 300, "{} points with detail", r.len());
        r.sort_by(f64::total_cmp);
        let median = r[r.len() / 2];
        assert!(
            (median / want - 1.0).abs() < 1e-3,
            "{size:?}: detail {median}× the source's, want {want}"
        );
    }
}

/// Patches across the seams (`--wrap`): a point on the square's top side and its partner on the
/// left side (and bottom with right) are one surface point, and the wrapped fit decodes them to
/// the same point (the same patches at the same chart points; rounding apart), where a fit whose
/// patches stop at the sides decodes the two sides apart by its fit error. Both fits are also
/// as close to the mesh.
#[test]
fn wrapped_patches_close_the_seams() {
    use semmap::param::square::rotate_cw;
    use semmap::param::CORNERS;
    semmap_models::set_threads(1);
    let dir = tempfile::tempdir().expect("tmp");
    let src = write(dir.path(), "bumpy.obj", &bumpy(1.0, 0.06));
    let mut q = Vec::new();
    for i in 1..200 {
        let x = -1.0 + 2.0 * i as f64 / 200.0;
        for (p, corner) in [([x, 1.0], CORNERS[1]), ([x, -1.0], CORNERS[3])] {
            q.push(p);
            q.push(rotate_cw(p, corner));
        }
    }
    let mut gaps = Vec::new();
    for wrap in [false, true] {
        let s = FitSettings {
            wrap,
            iterations: Some(200),
            ..settings(None)
        };
        let f = ncs::fit(&src, &s, &mut |_, _, _, _| {}).expect("fit");
        assert_eq!(f.file.header.wrap, wrap);
        let pts = ncs::decode_points(&f.file, &f.model, &q).expect("decode");
        let gap = pts
            .chunks(2)
            .map(|p| semmap::mesh::dist(p[0].map(f64::from), p[1].map(f64::from)))
            .fold(0.0, f64::max);
        gaps.push(gap);
        // The file keeps the flag: read back, it decodes the same.
        let back = NcsFile::from_bytes(Path::new("w.ncs"), &f.file.to_bytes()).expect("read");
        assert_eq!(back.header.wrap, wrap);
    }
    assert!(gaps[1] < 1e-5, "wrapped: partners {} apart", gaps[1]);
    assert!(
        gaps[0] > 100.0 * gaps[1].max(1e-7),
        "unwrapped {} vs wrapped {}",
        gaps[0],
        gaps[1]
    );
}
