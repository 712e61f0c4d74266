//! The distilled map h (libtorch) on shapes with a known answer.

use semmap::map::{map_pair, MapResult};
use semmap::matching::{Correspondence, FacePoint};
use semmap::mesh::{dist, load_mesh, Mesh, SurfacePoint, Topology};
use semmap::param::{param_pair, pick_cones, ConeSettings, LayoutSettings, SquareParam};
use semmap_models::distil::{DistilSettings, MapH};
use semmap_tests::{data, repo_root, TestRng};

/// Matches at the same (face, barycentrics) on two meshes of one connectivity; a fraction of them
/// replaced by random points of B (outliers).
fn same_point_matches(m: &Mesh, n: usize, outliers: f64, seed: u64) -> Vec<Correspondence> {
    let mut rng = TestRng::new(seed);
    (0..n)
        .map(|k| {
            let (fa, ba) = rng.point(m);
            let (fb, bb) = if rng.next() < outliers {
                rng.point(m)
            } else {
                (fa, ba)
            };
            // Single-precision barycentrics, as the matching stage gives them.
            let (ba, bb) = (ba.map(|x| x as f32), bb.map(|x| x as f32));
            Correspondence {
                a: FacePoint::from_f32(fa, ba),
                b: FacePoint::from_f32(fb, bb),
                view: (k % 100) as u16,
                similarity: 0.5,
            }
        })
        .collect()
}

fn layouts(a: &Mesh, b: &Mesh, ms: &[Correspondence]) -> (SquareParam, SquareParam) {
    let pick = pick_cones(a, b, ms, &ConeSettings::default()).expect("cones");
    let (ta, tb) = (Topology::new(a), Topology::new(b));
    param_pair(
        (a, &ta),
        (b, &tb),
        pick.a,
        pick.b,
        &LayoutSettings::default(),
    )
    .expect("layouts")
}

/// Mean and max distance (÷ √area(B)) of each vertex's image from the same vertex on B.
fn identity_error(b: &Mesh, images: &[FacePoint]) -> (f64, f64) {
    let s = b.area().sqrt();
    let e: Vec<f64> = images
        .iter()
        .enumerate()
        .map(|(v, im)| {
            dist(
                SurfacePoint::Face {
                    f: im.face,
                    bary: im.bary,
                }
                .position(b),
                b.vertices[v],
            ) / s
        })
        .collect();
    (
        e.iter().sum::<f64>() / e.len() as f64,
        e.iter().copied().fold(0.0, f64::max),
    )
}

fn run(
    a: &Mesh,
    b: &Mesh,
    ms: &[Correspondence],
    s: &DistilSettings,
) -> (SquareParam, SquareParam, MapH, MapResult) {
    // One libtorch thread: the suite runs tests side by side, and libtorch's spinning worker threads
    // slow everything down when the cores are oversubscribed (measured: 10× on 2 cores).
    semmap_models::set_threads(1);
    let (pa, pb) = layouts(a, b, ms);
    let (h, r) = map_pair(a, b, &pa, &pb, ms, &[], s, None, None, &mut |_, _| {}).expect("map");
    (pa, pb, h, r)
}

/// Largest 3D distance on B between the images of the two copies of A's seam vertices.
fn seam_gap(b: &Mesh, pa: &SquareParam, pb: &SquareParam, h: &MapH) -> f64 {
    let uv = |v: u32| {
        let u = pa.vertex_uv(v);
        [u[0] as f32, u[1] as f32]
    };
    let pts: Vec<[f32; 2]> = pa
        .seams
        .iter()
        .flat_map(|p| [uv(p.first), uv(p.second)])
        .collect();
    let img = h.map(&pts).expect("map");
    let on_b = |u: [f32; 2]| {
        let (f, bary) = pb
            .locate([u[0] as f64, u[1] as f64])
            .expect("in the square");
        SurfacePoint::Face { f, bary }.position(b)
    };
    img.chunks_exact(2)
        .map(|c| dist(on_b(c[0]), on_b(c[1])))
        .fold(0.0, f64::max)
}

fn check_tables(a: &Mesh, b: &Mesh, r: &MapResult) {
    assert_eq!(r.a_to_b.len(), a.vertices.len());
    assert_eq!(r.b_to_a.len(), b.vertices.len());
    for im in r.a_to_b.iter().chain(&r.b_to_a) {
        assert!(
            im.bary.iter().all(|&x| (-1e-9..=1.0 + 1e-9).contains(&x))
                && (im.bary.iter().sum::<f64>() - 1.0).abs() < 1e-6,
            "{im:?}"
        );
    }
}

/// A surface onto itself with exact matches: the map is the identity, nothing inverted.
#[test]
fn exact_self_matches_give_the_identity() {
    let (m, _) = load_mesh(&repo_root().join("examples/spot.obj")).expect("spot");
    let ms = same_point_matches(&m, 3000, 0.0, 5);
    let s = DistilSettings {
        iterations: 150,
        ..Default::default()
    };
    let (_, _, _, r) = run(&m, &m, &ms, &s);
    check_tables(&m, &m, &r);
    let (mean, max) = identity_error(&m, &r.a_to_b);
    assert!(
        mean < 0.005 && max < 0.05,
        "identity error mean {mean} max {max} (÷ √area)"
    );
    let (mean_back, _) = identity_error(&m, &r.b_to_a);
    assert!(mean_back < 0.005, "inverse: {mean_back}");
    assert_eq!(r.inv_percent, 0.0);
    assert!(r.bij < 1e-3, "Bij {}", r.bij);
}

/// A mesh and a bent, stretched copy (same connectivity: the truth is the vertex identity). Fuzzy
/// matches = true matches + 30% outliers. The distilled map lands far closer than the outliers would,
/// inverts no triangle, keeps paired seam points together on B, and filtering is what helps.
#[test]
fn non_isometric_pair_with_outliers_is_recovered() {
    let (a, _) = load_mesh(&data("blob.obj")).expect("blob");
    let mut b = a.clone();
    for v in &mut b.vertices {
        let (x, y, z) = (v[0], v[1], v[2]);
        *v = [1.6 * x, y + 0.5 * x * x, 0.8 * z + 0.2 * y * y];
    }
    let ms = same_point_matches(&a, 3000, 0.3, 9);
    let s = DistilSettings {
        iterations: 1000,
        ..Default::default()
    };
    let (pa, pb, h, r) = run(&a, &b, &ms, &s);
    check_tables(&a, &b, &r);
    let (mean, _) = identity_error(&b, &r.a_to_b);
    // The outliers' own error: random point pairs.
    let outlier = {
        let mut rng = TestRng::new(1);
        let sb = b.area().sqrt();
        (0..500)
            .map(|_| {
                let (f, x) = rng.point(&b);
                let (g, y) = rng.point(&b);
                dist(
                    SurfacePoint::Face { f, bary: x }.position(&b),
                    SurfacePoint::Face { f: g, bary: y }.position(&b),
                ) / sb
            })
            .sum::<f64>()
            / 500.0
    };
    assert!(
        mean < outlier / 20.0,
        "map error {mean} vs outliers {outlier}"
    );
    assert_eq!(r.inv_percent, 0.0, "inverted triangles");
    assert!(
        r.training.matches_kept < r.training.matches_in,
        "filtering dropped nothing"
    );
    // Seams: the two copies of each seam vertex of A land on the same point of B.
    let seam = seam_gap(&b, &pa, &pb, &h) / b.area().sqrt();
    assert!(seam < 0.04, "seam copies land {seam} (÷ √area) apart");
    // Without filtering the outliers pull the map off.
    let (_, _, _, r0) = run(
        &a,
        &b,
        &ms,
        &DistilSettings {
            filter_at: vec![],
            ..s.clone()
        },
    );
    let (mean0, _) = identity_error(&b, &r0.a_to_b);
    assert!(
        mean < mean0,
        "filtering must help: {mean} with vs {mean0} without"
    );
}
