//! Helpers for semmap's integration tests.

use std::path::{Path, PathBuf};

/// The repository root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ has a parent").to_path_buf()
}

/// A file under `tests/data`.
pub fn data(rel: &str) -> PathBuf {
    repo_root().join("tests").join("data").join(rel)
}

/// The shared benchmark data (`SEMMAP_SHARED`, else `../shared` beside the repository).
/// In CI (`CI` set) its absence is a failure; elsewhere the caller skips with a message.
pub fn shared() -> Option<PathBuf> {
    let p = std::env::var_os("SEMMAP_SHARED").map(PathBuf::from).unwrap_or_else(|| repo_root().join("../shared"));
    if p.join("data").is_dir() {
        return Some(p);
    }
    assert!(std::env::var_os("CI").is_none(), "CI must have the shared data at {}", p.display());
    eprintln!("skipping: no shared data at {} (set SEMMAP_SHARED)", p.display());
    None
}
