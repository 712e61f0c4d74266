//! `semmap collection`: three copies of spot (as given, turned and scaled, bent) share their vertex
//! order, so the true map between any two is vertex i → vertex i; the collection's maps must find
//! it from a few landmarks and close every cycle.

use std::path::PathBuf;

use semmap::collection::{self, CollectionError, CollectionSettings};
use semmap::mesh::{dist, load_mesh, Mesh};
use semmap_tests::repo_root;

/// `n` vertices of `m` spread by farthest points (Euclidean), from vertex 0.
fn spread(m: &Mesh, n: usize) -> Vec<usize> {
    let mut take = vec![0usize];
    let mut d = vec![f64::INFINITY; m.vertices.len()];
    while take.len() < n {
        let p = m.vertices[*take.last().expect("one")];
        for (v, q) in m.vertices.iter().enumerate() {
            d[v] = d[v].min(dist(p, *q));
        }
        let far = (0..d.len())
            .max_by(|&x, &y| d[x].total_cmp(&d[y]))
            .expect("vertices");
        take.push(far);
    }
    take
}

#[test]
fn a_collection_finds_the_shared_vertex_order_and_closes_every_cycle() {
    let d = tempfile::tempdir().expect("tmp");
    let (spot, _) = load_mesh(&repo_root().join("examples/spot.obj")).expect("spot");
    let mut turned = spot.clone();
    for v in &mut turned.vertices {
        // 40° about z, then twice the size.
        let (c, s) = (40f64.to_radians().cos(), 40f64.to_radians().sin());
        *v = [
            2.0 * (c * v[0] - s * v[1]),
            2.0 * (s * v[0] + c * v[1]),
            2.0 * v[2],
        ];
    }
    let mut bent = spot.clone();
    for v in &mut bent.vertices {
        v[1] += 0.15 * (2.0 * v[0]).sin();
    }
    let lm_dir = d.path().join("landmarks");
    std::fs::create_dir_all(&lm_dir).expect("dir");
    let marks = spread(&spot, 6);
    let mut paths: Vec<PathBuf> = Vec::new();
    for (name, m) in [("spot", &spot), ("turned", &turned), ("bent", &bent)] {
        let p = d.path().join(format!("{name}.obj"));
        semmap::mesh::io::save_obj(&p, m, None).expect("write");
        let lines: Vec<String> = marks.iter().map(|v| v.to_string()).collect();
        std::fs::write(lm_dir.join(format!("{name}.txt")), lines.join("\n")).expect("landmarks");
        paths.push(p);
    }
    let mut s = CollectionSettings::default();
    s.distil.iterations = 300;
    let c = collection::run(&paths, &lm_dir, &s, &mut |_, _| {}).expect("collection");
    let r = &c.report;
    assert!(
        r.cycle_error_max < 1e-4,
        "cycles do not close: {}",
        r.cycle_error_max
    );
    for &(i, j, e) in &r.landmark_error {
        assert!(e < 0.01, "landmarks {i} → {j} off by {e}");
    }
    // Every ordered pair close to vertex i → vertex i.
    for i in 0..3 {
        for j in 0..3 {
            if i == j {
                continue;
            }
            let m = &c.members[j].mesh;
            let err: f64 = c.tables[i][j]
                .iter()
                .enumerate()
                .map(|(v, p)| dist(p.position(m), m.vertices[v]))
                .sum::<f64>()
                / m.vertices.len() as f64
                / m.area().sqrt();
            assert!(err < 0.03, "{i} → {j}: mean error {err:.4} ÷ √area");
        }
    }
    let out = d.path().join("out");
    collection::write(&c, &out).expect("write");
    for (a, b) in [("spot", "turned"), ("bent", "spot"), ("turned", "bent")] {
        let t = std::fs::read_to_string(out.join(format!("{a}_to_{b}.txt"))).expect("table");
        assert_eq!(t.lines().count(), spot.vertices.len());
    }
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("collection.json")).expect("json"))
            .expect("parse");
    assert_eq!(j["landmarks"], 6);

    // A member whose landmark file has another count is refused, naming both files.
    std::fs::write(lm_dir.join("bent.txt"), "0\n1\n2\n").expect("write");
    match collection::run(&paths, &lm_dir, &s, &mut |_, _| {}) {
        Err(CollectionError::Usage(msg)) => {
            assert!(
                msg.contains("bent.txt") && msg.contains("spot.txt"),
                "{msg}"
            )
        }
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("mismatched landmark files must fail"),
    }
}
