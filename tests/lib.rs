//! Helpers for semmap's integration tests.

use std::path::{Path, PathBuf};

/// The repository root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// A file under `tests/data`.
pub fn data(rel: &str) -> PathBuf {
    repo_root().join("tests").join("data").join(rel)
}

/// The shared benchmark data (`SEMMAP_SHARED`, else `../shared` beside the repository). Its
/// absence fails the test, unless `SEMMAP_SKIP_DATA=1` says to skip: then the caller skips, and
/// this prints that it did.
pub fn shared() -> Option<PathBuf> {
    let p = std::env::var_os("SEMMAP_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("../shared"));
    if p.join("data").is_dir() {
        return Some(p);
    }
    assert!(
        std::env::var("SEMMAP_SKIP_DATA").as_deref() == Ok("1"),
        "no shared data at {}: set SEMMAP_SHARED to where it is, or SEMMAP_SKIP_DATA=1 to skip the tests that need it",
        p.display()
    );
    eprintln!(
        "SKIPPED: no shared data at {} and SEMMAP_SKIP_DATA=1",
        p.display()
    );
    None
}

/// Every shape file of the three benchmark datasets of the shared data at `root` (FAUST_5k, SMAL_r,
/// TOSCA non-isometric), in name order within each.
pub fn benchmark_shapes(root: &Path) -> Vec<PathBuf> {
    let mut all = Vec::new();
    for set in ["FAUST_5k", "SMAL_r", "TOSCA_nonIsometric_5k"] {
        let dir = root.join("data").join(set).join("shapes");
        let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .map(|e| e.expect("entry").path())
            .collect();
        files.sort();
        all.extend(files);
    }
    all
}

/// A deterministic stream of numbers in [0, 1), for seeded test inputs (the project's one seeded
/// generator, ChaCha8).
pub struct TestRng(rand_chacha::ChaCha8Rng);

impl TestRng {
    /// The stream for `seed`.
    pub fn new(seed: u64) -> Self {
        use rand::SeedableRng;
        TestRng(rand_chacha::ChaCha8Rng::seed_from_u64(seed))
    }

    // Not an Iterator: an endless stream the tests draw from by hand.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> f64 {
        use rand::Rng;
        self.0.random::<f64>()
    }

    /// A uniformly random face of `m` and a uniform point in it (barycentrics).
    pub fn point(&mut self, m: &semmap::Mesh) -> (u32, [f64; 3]) {
        let f = ((self.next() * m.faces.len() as f64) as usize).min(m.faces.len() - 1) as u32;
        let (x, y) = (self.next(), self.next());
        let (x, y) = if x + y > 1.0 {
            (1.0 - x, 1.0 - y)
        } else {
            (x, y)
        };
        (f, [1.0 - x - y, x, y])
    }
}

/// An n × m grid over [0, 1]² lifted by `f` (two triangles a cell): a disk.
pub fn grid(n: usize, m: usize, f: impl Fn(f64, f64) -> semmap::mesh::Vec3) -> semmap::mesh::Mesh {
    let mut v = Vec::new();
    for j in 0..=m {
        for i in 0..=n {
            v.push(f(i as f64 / n as f64, j as f64 / m as f64));
        }
    }
    let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    let mut faces = Vec::new();
    for j in 0..m {
        for i in 0..n {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    semmap::mesh::Mesh::new(v, faces)
}
