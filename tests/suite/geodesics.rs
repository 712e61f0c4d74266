//! Geodesic distances against independent oracles (golden numbers from tests/golden/make_geodesics.py:
//! exact = gdist's MMP, heat = potpourri3d) and against invariants.

use semmap::geodesic::{HeatSolver, SteinerGeodesics};
use semmap::mesh::{dist, load_mesh, Mesh, SurfacePoint, Topology};
use semmap_tests::repo_root;

struct Golden {
    source: u32,
    exact: Vec<f64>,
    heat: Vec<f64>,
}

fn golden(name: &str) -> Vec<Golden> {
    let p = repo_root().join(format!("tests/golden/{name}.geodesics.txt"));
    let text = std::fs::read_to_string(&p).expect("golden file");
    let mut out = Vec::new();
    let nums = |l: &str| {
        l.split_whitespace()
            .skip(1)
            .map(|x| x.parse::<f64>().expect("number"))
            .collect::<Vec<_>>()
    };
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    while let Some(src) = lines.next() {
        let source = src.trim_start_matches("source ").parse().expect("source");
        let exact = nums(lines.next().expect("exact"));
        let heat = nums(lines.next().expect("heat"));
        out.push(Golden {
            source,
            exact,
            heat,
        });
    }
    out
}

fn mesh(rel: &str) -> Mesh {
    load_mesh(&repo_root().join(rel)).expect("mesh").0
}

/// Mean relative error over vertices farther than 5% of the max distance from the source.
fn mean_rel(ours: &[f64], truth: &[f64]) -> f64 {
    let far = truth.iter().cloned().fold(0.0, f64::max) * 0.05;
    let (s, n) = ours
        .iter()
        .zip(truth)
        .filter(|(_, &t)| t > far)
        .fold((0.0, 0usize), |(s, n), (o, t)| {
            (s + (o - t).abs() / t, n + 1)
        });
    s / n as f64
}

#[test]
fn steiner_geodesics_match_exact_oracle() {
    for (name, rel) in [
        ("spot", "examples/spot.obj"),
        ("blob", "tests/data/blob.obj"),
    ] {
        let m = mesh(rel);
        let g = SteinerGeodesics::new(&m, 8).expect("solver");
        for gold in golden(name) {
            let d = g
                .distance(&SurfacePoint::Vertex(gold.source))
                .expect("distance");
            let err = mean_rel(&d, &gold.exact);
            eprintln!(
                "{name} source {}: Steiner(8) mean relative error {:.4}%",
                gold.source,
                100.0 * err
            );
            assert!(err < 0.005, "{name}: Steiner error {err}");
            // Graph paths are never shorter than the geodesic (up to the oracle's rounding).
            assert!(d.iter().zip(&gold.exact).all(|(o, t)| *o >= t - 1e-6));
        }
    }
}

#[test]
fn heat_method_matches_oracle_within_known_error() {
    for (name, rel) in [
        ("spot", "examples/spot.obj"),
        ("blob", "tests/data/blob.obj"),
    ] {
        let m = mesh(rel);
        let h = HeatSolver::new(&m, 1.0).expect("factor");
        for gold in golden(name) {
            let d = h
                .distance(&[SurfacePoint::Vertex(gold.source)])
                .expect("distance");
            let err_exact = mean_rel(&d, &gold.exact);
            let err_pp3d = mean_rel(&d, &gold.heat);
            eprintln!(
                "{name} source {}: heat vs exact {:.3}%, vs potpourri3d heat {:.3}%",
                gold.source,
                100.0 * err_exact,
                100.0 * err_pp3d
            );
            // The heat method with t = h² is known to be a few percent off the exact distance.
            assert!(err_exact < 0.05, "{name}: heat vs exact {err_exact}");
            // Same method, same discretisation: should agree closely with geometry-central's.
            assert!(err_pp3d < 0.01, "{name}: heat vs potpourri3d {err_pp3d}");
            assert!(d[gold.source as usize].abs() < 1e-9);
        }
    }
}

#[test]
fn invariants_symmetry_triangle_inequality_euclidean_bound() {
    let m = mesh("examples/spot.obj");
    let g = SteinerGeodesics::new(&m, 4).expect("solver");
    let picks = [0u32, 100, 1000, 2000, 2900];
    let rows: Vec<Vec<f64>> = picks
        .iter()
        .map(|&s| g.distance(&SurfacePoint::Vertex(s)).expect("d"))
        .collect();
    for (i, &a) in picks.iter().enumerate() {
        for (j, &b) in picks.iter().enumerate() {
            let (dab, dba) = (rows[i][b as usize], rows[j][a as usize]);
            assert!(
                (dab - dba).abs() < 1e-9 * (1.0 + dab),
                "symmetry {a} {b}: {dab} {dba}"
            );
            assert!(dab + 1e-12 >= dist(m.vertices[a as usize], m.vertices[b as usize]));
            for (k, &c) in picks.iter().enumerate() {
                assert!(
                    rows[i][c as usize] <= dab + rows[j][c as usize] + 1e-9,
                    "triangle {a} {b} {c} {k}"
                );
            }
        }
    }
}

#[test]
fn distances_from_surface_points() {
    let m = mesh("tests/data/blob.obj");
    let topo = Topology::new(&m);
    let g = SteinerGeodesics::new(&m, 8).expect("solver");
    let h = HeatSolver::new(&m, 1.0).expect("heat");
    // A face point at a vertex equals the vertex source.
    let v = 17u32;
    let (f, bary) = SurfacePoint::Vertex(v).in_face(&m, &topo).expect("face");
    let dv = g.distance(&SurfacePoint::Vertex(v)).expect("d");
    let df = g.distance(&SurfacePoint::Face { f, bary }).expect("d");
    assert!(dv.iter().zip(&df).all(|(a, b)| (a - b).abs() < 1e-9));
    // A face centroid: distances to its own corners are straight segments; far away it is between
    // the corners' distances (± the in-face offset).
    let f = 400u32;
    let c = SurfacePoint::Face {
        f,
        bary: [1.0 / 3.0; 3],
    };
    let dc = g.distance(&c).expect("d");
    let p = c.position(&m);
    for &k in &m.faces[f as usize] {
        assert!((dc[k as usize] - dist(p, m.vertices[k as usize])).abs() < 1e-12);
    }
    let corners: Vec<Vec<f64>> = m.faces[f as usize]
        .iter()
        .map(|&k| g.distance(&SurfacePoint::Vertex(k)).expect("d"))
        .collect();
    let edge = m.mean_edge_length() * 2.0;
    for t in (0..m.vertices.len()).step_by(37) {
        let lo = corners.iter().map(|d| d[t]).fold(f64::INFINITY, f64::min);
        assert!(dc[t] <= lo + edge && dc[t] >= lo - edge, "vertex {t}");
    }
    // distance_to a surface point agrees with the per-vertex result at vertices.
    let targets = [SurfacePoint::Vertex(5), SurfacePoint::Vertex(300)];
    let dt = g.distance_to(&c, &targets).expect("d");
    assert!((dt[0] - dc[5]).abs() < 1e-9 && (dt[1] - dc[300]).abs() < 1e-9);
    // Heat from a face point: zero there, close to Steiner elsewhere.
    let hc = h.distance(&[c]).expect("heat");
    let at_c: f64 = c.weights(&m).iter().map(|&(k, w)| w * hc[k as usize]).sum();
    assert!(at_c.abs() < 1e-9);
    let err = mean_rel(&hc, &dc);
    assert!(err < 0.06, "heat vs Steiner from a face point: {err}");
}
