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

/// A deterministic stream of numbers in [0, 1) (a 64-bit LCG), for seeded test inputs.
pub struct Lcg(pub u64);

impl Lcg {
    // Not an Iterator: an endless stream the tests draw from by hand.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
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
