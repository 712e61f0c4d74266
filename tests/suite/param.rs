//! Cones, cut and square parametrization on real shapes: the guarantees are checked, not hoped for.

use rayon::prelude::*;
use semmap::geodesic::SteinerGeodesics;
use semmap::matching::Correspondence;
use semmap::mesh::{dist, load_mesh, shapes, validate, Mesh, SurfacePoint, Topology};
use semmap::param::cones::farthest_cones;
use semmap::param::{
    cut_through, pick_cones, ConeSettings, Cones, CutFault, Layout, LayoutSettings, ParamError,
    SquareParam,
};
use semmap_tests::{data, repo_root, shared, TestRng};

/// Every check the next stage relies on; returns the mean symmetric Dirichlet energy.
fn check_param(name: &str, m: &Mesh, p: &SquareParam) -> f64 {
    let cut = &p.cut;
    assert_eq!(
        cut.euler_characteristic(),
        1,
        "{name}: the cut is not a disk"
    );
    assert_eq!(cut.boundary_loops(), 1, "{name}: boundary loops");
    assert_eq!(p.report.flipped, 0, "{name}: flipped UV triangles");
    assert!(
        p.report.min_area_ratio > 0.0,
        "{name}: degenerate UV triangle"
    );
    assert!(
        p.report.seam_error < 1e-9,
        "{name}: seam pairing off by {:e}",
        p.report.seam_error
    );
    // Every referenced vertex has UVs; path vertices (not the ends) have two copies, the root two.
    let mut copies = vec![0u32; m.vertices.len()];
    for &v in &cut.to_input {
        copies[v as usize] += 1;
    }
    let mut used = vec![false; m.vertices.len()];
    m.faces
        .iter()
        .flatten()
        .for_each(|&v| used[v as usize] = true);
    let mut expect = used.iter().map(|&u| u as u32).collect::<Vec<_>>();
    for path in [&cut.path_a, &cut.path_c] {
        for &v in &path[1..path.len() - 1] {
            expect[v as usize] += 1;
        }
    }
    expect[cut.cones.root as usize] += 1;
    assert_eq!(copies, expect, "{name}: copies per input vertex");
    // Corners where they belong.
    let corner = |i: usize| p.uv[cut.boundary[cut.corners[i]] as usize];
    assert_eq!(
        [corner(0), corner(1), corner(2), corner(3)],
        semmap::param::CORNERS,
        "{name}: corners"
    );
    // UV → (face, barycentrics) → 3D and back, on seeded random points.
    let mut rng = TestRng::new(7);
    for _ in 0..300 {
        let (f, bary) = rng.point(m);
        let uv = p.uv_in_face(f, bary);
        let (g, b) = p
            .locate(uv)
            .unwrap_or_else(|| panic!("{name}: {uv:?} (face {f}) not located"));
        let p3 = SurfacePoint::Face { f, bary }.position(m);
        let q3 = SurfacePoint::Face { f: g, bary: b }.position(m);
        // Exact up to rounding: a UV in f64 (~1e-16) pins a point of a face to (3D size / UV size)
        // × 1e-16, which is large where a few SLIM steps leave faces squeezed to 1e-20 of the mean
        // area; allow 1e4 × that, plus 1e-9 of an edge.
        let diam = |pts: &[[f64; 3]; 3]| {
            (0..3)
                .map(|k| dist(pts[k], pts[(k + 1) % 3]))
                .fold(0.0, f64::max)
        };
        let g3 = m.corners(g as usize);
        let guv = p.cut.faces[g as usize].map(|v| [p.uv[v as usize][0], p.uv[v as usize][1], 0.0]);
        let tol = 1e-9 * m.mean_edge_length() + 1e-12 * diam(&g3) / diam(&guv);
        assert!(
            dist(p3, q3) < tol,
            "{name}: UV → 3D off by {} (allowed {tol})",
            dist(p3, q3)
        );
        let back = p.uv_in_face(g, b);
        assert!(
            (back[0] - uv[0]).hypot(back[1] - uv[1]) < 1e-9,
            "{name}: UV round trip"
        );
    }
    if p.orbifold {
        check_cover(name, m, p);
    }
    p.report.sd_mean
}

/// An orbifold layout's cover of the square: it covers the square once (area 4, every point
/// located), and the surface it defines is seamless: a point on the top (bottom) side and its
/// quarter turn about a (c) on the left (right) side are the same 3D point.
fn check_cover(name: &str, m: &Mesh, p: &SquareParam) {
    use semmap::param::square::rotate_cw;
    use semmap::param::CORNERS;
    let c = &p.cover;
    let area: f64 = c
        .faces
        .iter()
        .zip(&c.inside)
        .map(|(f, &inside)| {
            let t = f.map(|v| c.uv[v as usize]);
            let a = 0.5
                * ((t[1][0] - t[0][0]) * (t[2][1] - t[0][1])
                    - (t[2][0] - t[0][0]) * (t[1][1] - t[0][1]));
            a * inside
        })
        .sum();
    assert!(
        (area - 4.0).abs() < 1e-9,
        "{name}: the cover's area in the square is {area}"
    );
    let n = 60;
    for i in 0..=n {
        for j in 0..=n {
            let uv = [
                -1.0 + 2.0 * i as f64 / n as f64,
                -1.0 + 2.0 * j as f64 / n as f64,
            ];
            assert!(p.locate(uv).is_some(), "{name}: {uv:?} not covered");
        }
    }
    let tol = 1e-7 * m.mean_edge_length();
    for k in 1..n {
        let t = -1.0 + 2.0 * k as f64 / n as f64;
        for (side, cone) in [([t, 1.0], CORNERS[1]), ([t, -1.0], CORNERS[3])] {
            let (q1, q2) = (
                p.position(m, side).expect("side"),
                p.position(m, rotate_cw(side, cone)).expect("partner"),
            );
            assert!(
                dist(q1, q2) < tol,
                "{name}: the surface tears at {side:?}: {}",
                dist(q1, q2)
            );
        }
    }
}

fn genus0_shapes(root: &std::path::Path) -> Vec<(String, Mesh)> {
    let mut files = Vec::new();
    for d in [
        "FAUST_5k/shapes",
        "SMAL_r/shapes",
        "TOSCA_nonIsometric_5k/shapes",
        "meshes",
    ] {
        let mut v: Vec<_> = std::fs::read_dir(root.join("data").join(d))
            .expect("dataset folder")
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| matches!(p.extension().and_then(|e| e.to_str()), Some("off" | "obj")))
            .collect();
        v.sort();
        files.extend(v);
    }
    files
        .into_par_iter()
        .filter_map(|p| {
            let (m, _) = load_mesh(&p).expect("load");
            validate(&m).is_genus0_surface().then(|| {
                (
                    p.file_stem().expect("name").to_string_lossy().into_owned(),
                    m,
                )
            })
        })
        .collect()
}

/// On every genus-0 shape of the shared data, cones spread by farthest points: a disk, a bijective
/// layout (checked after Tutte and after SLIM steps), seams paired, point location exact, every vertex
/// with UVs, cones distinct and at least τ apart.
#[test]
fn every_shared_genus0_shape_cuts_into_a_bijective_square() {
    let Some(root) = shared() else { return };
    let shapes = genus0_shapes(&root);
    assert_eq!(shapes.len(), 20 + 25 + 24 + 5, "genus-0 shapes found");
    // A few SLIM steps (the guarantees hold after each); convergence is measured by `semmap bench param`.
    let runs: Vec<(&(String, Mesh), Layout)> = shapes
        .iter()
        .flat_map(|x| [(x, Layout::Slim), (x, Layout::Orbifold)])
        .collect();
    runs.par_iter().for_each(|((name, m), layout)| {
        let s = LayoutSettings {
            layout: *layout,
            slim_iterations: 4,
            ..Default::default()
        };
        let name = &format!("{name} ({layout:?})");
        let topo = Topology::new(m);
        let p = SquareParam::for_shape(m, &topo, &s).unwrap_or_else(|e| panic!("{name}: {e}"));
        let c = p.cut.cones.as_array();
        assert!(
            c[0] != c[1] && c[0] != c[2] && c[1] != c[2],
            "{name}: cones {c:?}"
        );
        let geo = SteinerGeodesics::new(m, 2).expect("geodesics");
        let d = geo.distance(&SurfacePoint::Vertex(c[0])).expect("distance");
        let sa = m.area().sqrt();
        assert!(
            d[c[1] as usize] / sa >= 0.3 && d[c[2] as usize] / sa >= 0.3,
            "{name}: cones too close: {} {}",
            d[c[1] as usize] / sa,
            d[c[2] as usize] / sa
        );
        check_param(name, m, &p);
    });
}

/// The orbifold layout (free boundary bound by the seam pairing) distorts less than SLIM with the
/// boundary on the square: the bundled example, and the SMAL dog whose limbs the square squeezes.
#[test]
fn orbifold_layout_distorts_less_than_the_fixed_square() {
    let mut shapes = vec![(
        "spot".to_string(),
        load_mesh(&repo_root().join("examples/spot.obj"))
            .expect("spot")
            .0,
    )];
    if let Some(root) = shared() {
        let (m, _) = load_mesh(&root.join("data/SMAL_r/shapes/dog2.off")).expect("dog2");
        shapes.push(("dog2".into(), m));
    }
    for (name, m) in &shapes {
        let topo = Topology::new(m);
        let cones = farthest_cones(m).expect("cones");
        let layout = |layout| {
            SquareParam::new(
                m,
                &topo,
                cones,
                &LayoutSettings {
                    layout,
                    ..Default::default()
                },
            )
            .unwrap_or_else(|e| panic!("{name} {layout:?}: {e}"))
        };
        let (fixed, orbifold) = (layout(Layout::Slim), layout(Layout::Orbifold));
        let (e0, e1) = (
            check_param(&format!("{name} slim"), m, &fixed),
            check_param(&format!("{name} orbifold"), m, &orbifold),
        );
        assert!(
            e1 < 0.95 * e0 && e1 >= 4.0,
            "{name}: symmetric Dirichlet, square {e0}, orbifold {e1}"
        );
        assert!(orbifold.report.seam_error < 1e-12, "{name}: seams");
    }
}

/// SLIM lowers the distortion of the Tutte start and keeps it bijective; the bundled example.
#[test]
fn slim_lowers_distortion_on_spot() {
    let (m, _) = load_mesh(&repo_root().join("examples/spot.obj")).expect("spot");
    let topo = Topology::new(&m);
    let cones = farthest_cones(&m).expect("cones");
    let tutte = SquareParam::new(
        &m,
        &topo,
        cones,
        &LayoutSettings {
            layout: Layout::Tutte,
            ..Default::default()
        },
    )
    .expect("tutte");
    let slim = SquareParam::new(
        &m,
        &topo,
        cones,
        &LayoutSettings {
            layout: Layout::Slim,
            ..Default::default()
        },
    )
    .expect("slim");
    let (e0, e1) = (
        check_param("spot tutte", &m, &tutte),
        check_param("spot slim", &m, &slim),
    );
    assert!(
        e0 > 10.0 && (4.0..6.0).contains(&e1),
        "symmetric Dirichlet: Tutte {e0}, SLIM {e1}"
    );
    assert!(
        slim.report.sd_max < tutte.report.sd_max / 5.0,
        "max: {} vs {}",
        slim.report.sd_max,
        tutte.report.sd_max
    );
}

/// The lying lion of SMAL_r with the cones its fuzzy matches to dog2 pick: a leg far from the cut is
/// squeezed below f64's resolution by mean-value and uniform Tutte weights alike (every root: 79–123
/// degenerate triangles before); weights stiffened away from the cut give a bijective start. And a
/// SLIM system whose Cholesky meets a non-positive pivot is regularised, not given up on.
#[test]
fn squeezed_limb_still_lays_out_bijectively() {
    let Some(root) = shared() else { return };
    let (m, _) = load_mesh(&root.join("data/SMAL_r/shapes/lion3.off")).expect("lion3");
    let topo = Topology::new(&m);
    let cones = Cones {
        root: 1003,
        a: 3662,
        c: 38,
    };
    for layout in [Layout::Tutte, Layout::Slim, Layout::Orbifold] {
        let s = LayoutSettings {
            layout,
            slim_iterations: 4,
            ..Default::default()
        };
        let p = SquareParam::new(&m, &topo, cones, &s)
            .unwrap_or_else(|e| panic!("lion3 {layout:?}: {e}"));
        check_param("lion3", &m, &p);
    }
    // dog2 with the cones the automatic orientation's lion3 → dog2 matches pick: SLIM's Cholesky met
    // a non-positive pivot (nearly collapsed triangles, weights over many orders of magnitude) before
    // the system was regularised on failure.
    let (m, _) = load_mesh(&root.join("data/SMAL_r/shapes/dog2.off")).expect("dog2");
    let topo = Topology::new(&m);
    let cones = Cones {
        root: 3263,
        a: 986,
        c: 1211,
    };
    let p = SquareParam::new(&m, &topo, cones, &LayoutSettings::default())
        .unwrap_or_else(|e| panic!("dog2: {e}"));
    check_param("dog2", &m, &p);
}

#[test]
fn bad_cones_and_genus_one_fail_clearly() {
    let m = shapes::icosphere(3);
    let topo = Topology::new(&m);
    let far = farthest_cones(&m).expect("cones");
    let same = Cones {
        root: far.root,
        a: far.root,
        c: far.c,
    };
    let e = cut_through(&m, &topo, same)
        .expect_err("same vertex")
        .to_string();
    assert!(e.contains("not distinct"), "{e}");
    let nb = topo
        .vertex_neighbors(far.root as usize)
        .next()
        .expect("neighbour");
    let e = cut_through(
        &m,
        &topo,
        Cones {
            root: far.root,
            a: nb,
            c: far.c,
        },
    )
    .expect_err("adjacent")
    .to_string();
    assert!(e.contains("adjacent"), "{e}");
    let e = cut_through(
        &m,
        &topo,
        Cones {
            root: far.root,
            a: far.a,
            c: m.vertices.len() as u32 + 5,
        },
    )
    .expect_err("range")
    .to_string();
    assert!(e.contains("not a vertex"), "{e}");
    // A torus: the tree cut cannot make a disk.
    let (t, _) = load_mesh(&data("malformed/torus_genus1.obj")).expect("torus");
    let tt = Topology::new(&t);
    let cones = farthest_cones(&t).expect("cones on a torus");
    match cut_through(&t, &tt, cones) {
        Err(ParamError::Cut(CutFault::NotDisk { chi, loops })) => {
            assert!(chi != 1 || loops != 1, "chi {chi}, {loops} loops")
        }
        other => panic!(
            "a torus must not cut into a disk: {:?}",
            other.map(|c| c.euler_characteristic())
        ),
    }
}

/// Cones from ground-truth matches plus 30% outliers on a FAUST pair: the three pairs are far apart
/// and correspond under the ground truth.
#[test]
fn cones_from_noisy_ground_truth_correspond() {
    let Some(root) = shared() else { return };
    let d = root.join("data/FAUST_5k");
    let pairs = std::fs::read_to_string(d.join("pairs.txt")).expect("pairs");
    let (na, nb) = pairs
        .lines()
        .next()
        .and_then(|l| l.split_once(' '))
        .expect("a pair");
    let (a, _) = load_mesh(&d.join(format!("shapes/{na}.off"))).expect("a");
    let (b, _) = load_mesh(&d.join(format!("shapes/{nb}.off"))).expect("b");
    let ga =
        semmap::eval::load_vts(&d.join(format!("corres/{na}.vts")), a.vertices.len()).expect("vts");
    let gb =
        semmap::eval::load_vts(&d.join(format!("corres/{nb}.vts")), b.vertices.len()).expect("vts");
    let (ta, tb) = (Topology::new(&a), Topology::new(&b));
    let mut rng = TestRng::new(11);
    let mut matches = Vec::new();
    for (k, (&va, &vb)) in ga.iter().zip(&gb).enumerate() {
        let vb = if rng.next() < 0.3 {
            gb[(rng.next() * gb.len() as f64) as usize % gb.len()]
        } else {
            vb
        };
        matches.push(Correspondence {
            view: (k % 200) as u16,
            similarity: 0.5,
            ..Correspondence::of_vertices((&a, &ta, va), (&b, &tb, vb)).expect("vertices in faces")
        });
    }
    let pick = pick_cones(&a, &b, &matches, &ConeSettings::default()).expect("cones");
    assert!(
        (pick.tau - 0.3).abs() < 1e-12,
        "τ was lowered to {}",
        pick.tau
    );
    assert!(
        pick.distances.iter().all(|&x| x >= 0.3),
        "distances {:?}",
        pick.distances
    );
    let cone_matches: Vec<Correspondence> = [
        (pick.a.root, pick.b.root),
        (pick.a.a, pick.b.a),
        (pick.a.c, pick.b.c),
    ]
    .iter()
    .map(|&(va, vb)| {
        Correspondence::of_vertices((&a, &ta, va), (&b, &tb, vb)).expect("vertices in faces")
    })
    .collect();
    let err = semmap::eval::match_errors(&cone_matches, &a, &b, &ga, &gb, 3, 0).expect("errors");
    assert!(
        err.iter().all(|&e| e < 5.0),
        "cone errors ×100/√area: {err:?} ({pick:?})"
    );
}
