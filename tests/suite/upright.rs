//! The up estimates (a shape's own for `--up-a auto`, both shapes pooled for `--up auto` and the
//! default): equivariant under the 24 axis-aligned rotations, and as often right on the benchmark
//! data as measured (docs/BENCHMARKS.md).

use semmap::mesh::load_mesh;
use semmap::mesh::UpAxis;
use semmap::orient::estimate::{estimate_shared_up, estimate_up};
use semmap::orient::{Up, UpChoice};
use semmap_tests::{repo_root, shared};

fn ax(s: &str) -> UpAxis {
    s.parse().expect("axis")
}

fn up(s: &str) -> Option<Up> {
    Some(Up::Axis(ax(s)))
}

fn axis_vector(axis: &str) -> [i32; 3] {
    let s = if axis.starts_with('-') { -1 } else { 1 };
    match &axis[1..] {
        "x" => [s, 0, 0],
        "y" => [0, s, 0],
        _ => [0, 0, s],
    }
}

fn axis_name(v: [i32; 3]) -> String {
    let k = (0..3).find(|&k| v[k] != 0).expect("a unit axis");
    format!("{}{}", if v[k] > 0 { '+' } else { '-' }, ["x", "y", "z"][k])
}

/// The 24 rotations of the cube as signed permutation matrices (exact in floating point).
fn cube_rotations() -> Vec<[[i32; 3]; 3]> {
    let perms = [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ];
    let mut out = Vec::new();
    for p in perms {
        for signs in 0..8 {
            let mut m = [[0i32; 3]; 3];
            for r in 0..3 {
                m[r][p[r]] = if signs >> r & 1 == 1 { -1 } else { 1 };
            }
            let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
            if det == 1 {
                out.push(m);
            }
        }
    }
    out
}

fn apply(m: &[[i32; 3]; 3], v: [i32; 3]) -> [i32; 3] {
    [0, 1, 2].map(|r| (0..3).map(|c| m[r][c] * v[c]).sum())
}

/// Turning the shape turns the estimate with it, for all 24 rotations, on a quadruped and a human
/// whose estimate is the dataset's up axis; `UpChoice::resolve` puts the estimate in place of
/// "auto" only.
#[test]
fn up_estimate_turns_with_the_shape() {
    let Some(root) = shared() else { return };
    let rotations = cube_rotations();
    assert_eq!(rotations.len(), 24);
    for (file, truth) in [
        ("data/SMAL_r/shapes/cow2.off", "-y"),
        ("data/FAUST_5k/shapes/tr_reg_000.off", "+y"),
    ] {
        let (m, _) = load_mesh(&root.join(file)).expect("shape");
        let e = estimate_up(&m);
        assert_eq!(e.axis, ax(truth), "{file}: {e:?}");
        assert!(!e.is_weak(), "{file}: decided by {}", e.decided_by.as_str());
        for r in &rotations {
            let mut t = m.clone();
            for p in &mut t.vertices {
                let q = *p;
                *p = [0, 1, 2].map(|i| (0..3).map(|j| r[i][j] as f64 * q[j]).sum());
            }
            let want = ax(&axis_name(apply(r, axis_vector(truth))));
            let got = estimate_up(&t);
            assert_eq!(got.axis, want, "{file} turned by {r:?}: {got:?}");
            let (choice, est) = UpChoice {
                a: Some(Up::Auto),
                b: up("+x"),
                ..Default::default()
            }
            .resolve(&t, &m);
            assert_eq!(choice.a, Some(Up::Axis(want)));
            assert_eq!(choice.b, up("+x"));
            assert_eq!(est[1].axis, ax(truth));
            // Pooled with a copy turned the same way: the shared estimate turns too.
            assert_eq!(estimate_shared_up(&t, &t).axis, want, "{file} pooled");
        }
    }
}

/// The default (`UpChoice::default_pair`): A's up from both shapes pooled where the ground
/// contacts decide; where they do not (spot's short legs: a tie), A is kept as given (+y) rather
/// than laid on its side. `--up auto` takes the pooled estimate even so.
#[test]
fn default_up_keeps_a_as_given_where_the_contacts_do_not_decide() {
    let (spot, _) = load_mesh(&repo_root().join("examples/spot.obj")).expect("spot");
    let pooled = estimate_shared_up(&spot, &spot);
    assert!(pooled.is_weak(), "spot pooled: {pooled:?}");
    let (choice, est) = UpChoice::default_pair().resolve(&spot, &spot);
    assert_eq!(choice.a, up("+y"));
    assert_eq!(choice.b, None, "B stays searched");
    assert_eq!(est.len(), 3);
    assert_eq!(est[2], pooled);
    let forced = UpChoice {
        a: Some(Up::Auto),
        b: Some(Up::Auto),
        pooled: true,
        weak: None,
        search_weak_b: false,
    };
    let (choice, _) = forced.resolve(&spot, &spot);
    assert_eq!(choice.a, Some(Up::Axis(pooled.axis)));
    assert_eq!(choice.b, choice.a);
    let Some(root) = shared() else { return };
    // A quadruped standing on four legs decides, even pooled with a B of another convention
    // (spot, +y up): SMAL_r's cow is −y up as given.
    let (cow, _) = load_mesh(&root.join("data/SMAL_r/shapes/cow2.off")).expect("cow2");
    let (choice, _) = UpChoice::default_pair().resolve(&cow, &spot);
    assert_eq!(choice.a, up("-y"));
}

/// Files of different formats (`semmap A B` then uses `UpChoice::default_separate`): spot.obj (+y
/// up, legs too short to decide) onto SMAL_r's cow2.off (−y up, four feet). Pooled, the cow's feet
/// would turn spot upside down; alone, each keeps its own: spot as given, the cow by its feet — and
/// the other way round the cow by its feet while spot, undecided, is searched (no preference for
/// A's axis).
#[test]
fn files_of_other_formats_keep_their_own_up() {
    let Some(root) = shared() else { return };
    let (spot, _) = load_mesh(&repo_root().join("examples/spot.obj")).expect("spot");
    let (cow, _) = load_mesh(&root.join("data/SMAL_r/shapes/cow2.off")).expect("cow2");
    let (pooled, _) = UpChoice::default_pair().resolve(&spot, &cow);
    assert_eq!(pooled.a, up("-y"), "the hazard pooling has here");
    let (choice, est) = UpChoice::default_separate().resolve(&spot, &cow);
    assert!(est[0].is_weak(), "spot alone: {:?}", est[0]);
    assert_eq!(choice.a, up("+y"));
    assert_eq!(choice.b, up("-y"));
    assert!(!choice.pooled, "no preference for A's axis in B's search");
    let (choice, _) = UpChoice::default_separate().resolve(&cow, &spot);
    assert_eq!(choice.a, up("-y"));
    assert_eq!(choice.b, None, "spot undecided: searched");
}

/// On every shape of SMAL_r (−y up), FAUST_5k (+y) and TOSCA (+z) the estimate is right at least as
/// often as measured when it was made (21/25, 16/20, 17/24; docs/BENCHMARKS.md lists the failures),
/// and right on at least 3 in 4 of the shapes where the ground-contact measures decide it. Over
/// each dataset's pairs, the pooled estimate is right at least as often as measured (15/15, 20/20,
/// 11/19) and never less often than A's own.
#[test]
fn up_estimate_accuracy_on_the_benchmark_data() {
    let Some(root) = shared() else { return };
    let (mut strong, mut strong_ok) = (0, 0);
    for (dir, truth, floor, pair_floor) in [
        ("SMAL_r", "-y", 21, 15),
        ("FAUST_5k", "+y", 16, 20),
        ("TOSCA_nonIsometric_5k", "+z", 17, 11),
    ] {
        let dir = root.join("data").join(dir);
        let mut files: Vec<_> = std::fs::read_dir(dir.join("shapes"))
            .expect("shapes/")
            .map(|e| e.expect("entry").path())
            .collect();
        files.sort();
        let mut ok = 0;
        let mut shapes = std::collections::HashMap::new();
        for f in &files {
            let (m, _) = load_mesh(f).expect("shape");
            let e = estimate_up(&m);
            ok += (e.axis == ax(truth)) as usize;
            if !e.is_weak() {
                strong += 1;
                strong_ok += (e.axis == ax(truth)) as usize;
            }
            let stem = f.file_stem().expect("stem").to_string_lossy().into_owned();
            shapes.insert(stem, (m, e.axis == ax(truth)));
        }
        assert!(
            ok >= floor,
            "{}: up right on {ok}/{}",
            dir.display(),
            files.len()
        );
        let (mut pooled, mut alone, mut n) = (0, 0, 0);
        for (a, b) in semmap::bench::Dataset::open(&dir)
            .expect("pairs.txt")
            .first(None)
        {
            let (ma, a_ok) = &shapes[&a];
            let (mb, _) = &shapes[&b];
            pooled += (estimate_shared_up(ma, mb).axis == ax(truth)) as usize;
            alone += *a_ok as usize;
            n += 1;
        }
        assert!(
            pooled >= pair_floor && pooled >= alone,
            "{}: pooled up right on {pooled}/{n} pairs (A's own {alone})",
            dir.display()
        );
    }
    assert!(
        4 * strong_ok >= 3 * strong,
        "strong estimates right on {strong_ok}/{strong}"
    );
}
