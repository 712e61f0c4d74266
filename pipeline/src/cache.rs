//! The stage cache of `semmap A B`: results of the expensive stages (renders → features → fuzzy
//! matches; the cone choice) stored in the output folder under a key that hashes every input and
//! setting they depend on, so a re-run that changes only later settings skips them.
//!
//! An entry is trusted only when complete: its payload is written first (atomically), then a small
//! JSON record naming the payload's SHA-256 (atomically, last). A crash or Ctrl-C at any point leaves
//! either no record or a record whose payload checks out; a payload that does not match its record
//! is ignored and recomputed.

use std::path::{Path, PathBuf};

use serde::{de::DeserializeOwned, Serialize};
use sha2::{Digest, Sha256};

use crate::matching::MatchSet;
use crate::mesh::io::write_atomic;
use crate::mesh::MeshError;

/// A hash key over byte strings (each length-prefixed, so ("ab","c") ≠ ("a","bc")).
#[derive(Default)]
pub struct Key(Sha256);

impl Key {
    pub fn new(stage: &str) -> Self {
        let mut k = Key(Sha256::new());
        k.add(stage.as_bytes())
            .add(env!("CARGO_PKG_VERSION").as_bytes());
        k
    }
    pub fn add(&mut self, bytes: &[u8]) -> &mut Self {
        self.0.update((bytes.len() as u64).to_le_bytes());
        self.0.update(bytes);
        self
    }
    /// The file's contents (a changed file is a new key even with the same name and time). The
    /// saved map checks its input meshes by keys made so ([`crate::pair::file_hash`]): this must
    /// stay as it is for maps already written to load.
    pub fn add_file(&mut self, path: &Path) -> Result<&mut Self, MeshError> {
        let bytes = std::fs::read(path).map_err(|source| MeshError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(self.add(&bytes))
    }
    /// The file's contents by their SHA-256 ([`file_digest`]: a file is read once a process
    /// while its size and modification time stay the same), for the large files the stage keys
    /// name on every pair (the ViT's model). Another key than [`Key::add_file`]'s for the same
    /// file: only cache entries are keyed so.
    pub fn add_file_digest(&mut self, path: &Path) -> Result<&mut Self, MeshError> {
        let d = file_digest(path)?;
        Ok(self.add(&d))
    }
    pub fn hex(&self) -> String {
        hex(&self.0.clone().finalize()[..12])
    }
}

/// The SHA-256 of a file's bytes, remembered for the process by the file's absolute path, size and
/// modification time: the ViT's model file (88 MB, about half a second to hash on one core) is
/// hashed for the matching stage's key and for the shared views' key of every pair of a batch. A
/// file rewritten in place gets a new time (or size), so it is read again.
pub fn file_digest(path: &Path) -> Result<[u8; 32], MeshError> {
    use std::collections::HashMap;
    use std::sync::{Mutex, OnceLock};
    type Stamp = (u64, Option<std::time::SystemTime>);
    type Seen = HashMap<PathBuf, (Stamp, [u8; 32])>;
    static SEEN: OnceLock<Mutex<Seen>> = OnceLock::new();
    let io = |source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    let stamp: Stamp = (meta.len(), meta.modified().ok());
    let name = absolute(path);
    let seen = SEEN.get_or_init(Default::default);
    // A poisoned lock only means another thread panicked while holding it: the map is still whole.
    let known = |m: &Seen| m.get(&name).filter(|(s, _)| *s == stamp).map(|(_, d)| *d);
    if let Some(d) = known(&seen.lock().unwrap_or_else(|e| e.into_inner())) {
        return Ok(d);
    }
    let bytes = std::fs::read(path).map_err(io)?;
    let d: [u8; 32] = Sha256::digest(&bytes).into();
    // Remembered only where the file did not change while it was read.
    if std::fs::metadata(path)
        .map(|m| (m.len(), m.modified().ok()))
        .ok()
        == Some(stamp)
    {
        seen.lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(name, (stamp, d));
    }
    Ok(d)
}

/// `p` made absolute (as given where that fails): how the cache and a batch name a shared file.
pub(crate) fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn sha256_hex(b: &[u8]) -> String {
    hex(&Sha256::digest(b))
}

/// What happened to one stage's cache entry.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// Found and used.
    Hit,
    /// Not found (or not intact): computed and stored.
    Miss,
    /// Caching turned off (`--no-cache`).
    Off,
}

/// The cache folder of one output folder.
pub struct StageCache {
    dir: Option<PathBuf>,
    /// Input files whose per-shape stages are kept for other pairs (absolute paths).
    shared: std::collections::HashSet<PathBuf>,
}

#[derive(Serialize, serde::Deserialize)]
struct Record<T> {
    payload_sha256: String,
    meta: T,
}

impl StageCache {
    /// `out/cache`, or a cache that never hits nor writes when `enabled` is false.
    pub fn new(out: &Path, enabled: bool) -> Self {
        StageCache {
            dir: enabled.then(|| out.join("cache")),
            shared: Default::default(),
        }
    }

    /// Keep the per-shape stages of these input files (as A) for the other pairs that have them:
    /// what a batch asks for the shapes it maps more than once. Entries are read whenever the
    /// cache is on; only the shared shapes' are written (a pair run once gains nothing by them).
    pub fn share(mut self, files: impl IntoIterator<Item = PathBuf>) -> Self {
        self.shared = files.into_iter().map(|p| absolute(&p)).collect();
        self
    }

    /// Whether `file`'s per-shape stages are kept ([`StageCache::share`]).
    pub fn shares(&self, file: &Path) -> bool {
        self.dir.is_some() && self.shared.contains(&absolute(file))
    }

    pub fn enabled(&self) -> bool {
        self.dir.is_some()
    }

    /// The cache folder, when enabled.
    pub fn dir(&self) -> Option<&Path> {
        self.dir.as_deref()
    }

    fn paths(&self, stage: &str, key: &Key) -> Option<(PathBuf, PathBuf)> {
        let d = self.dir.as_ref()?;
        let h = key.hex();
        Some((
            d.join(format!("{stage}-{h}.bin")),
            d.join(format!("{stage}-{h}.json")),
        ))
    }

    /// The payload and metadata stored under `key`, when the entry is intact.
    pub fn get<T: DeserializeOwned>(&self, stage: &str, key: &Key) -> Option<(Vec<u8>, T)> {
        let (bin, rec) = self.paths(stage, key)?;
        let record: Record<T> = serde_json::from_slice(&std::fs::read(&rec).ok()?).ok()?;
        let payload = std::fs::read(&bin).ok()?;
        if sha256_hex(&payload) != record.payload_sha256 {
            tracing::warn!("{}: does not match its record; recomputing", bin.display());
            return None;
        }
        Some((payload, record.meta))
    }

    /// Store an entry: payload first, the record naming its hash last.
    pub fn put<T: Serialize>(
        &self,
        stage: &str,
        key: &Key,
        payload: &[u8],
        meta: &T,
    ) -> Result<(), MeshError> {
        let Some((bin, rec)) = self.paths(stage, key) else {
            return Ok(());
        };
        let dir = bin.parent().expect("cache dir");
        std::fs::create_dir_all(dir).map_err(|source| MeshError::Write {
            path: dir.to_path_buf(),
            source,
        })?;
        write_atomic(&bin, payload)?;
        let record = Record {
            payload_sha256: sha256_hex(payload),
            meta,
        };
        let json = serde_json::to_vec_pretty(&record).map_err(|e| MeshError::Write {
            path: rec.clone(),
            source: std::io::Error::other(e),
        })?;
        write_atomic(&rec, &json)
    }

    /// A JSON-only entry (the payload is the JSON itself).
    pub fn get_json<T: DeserializeOwned>(&self, stage: &str, key: &Key) -> Option<T> {
        let (payload, ()) = self.get::<()>(stage, key)?;
        serde_json::from_slice(&payload).ok()
    }

    pub fn put_json<T: Serialize>(
        &self,
        stage: &str,
        key: &Key,
        value: &T,
    ) -> Result<(), MeshError> {
        let (_, rec) = match self.paths(stage, key) {
            Some(p) => p,
            None => return Ok(()),
        };
        let json = serde_json::to_vec_pretty(value).map_err(|e| MeshError::Write {
            path: rec,
            source: std::io::Error::other(e),
        })?;
        self.put(stage, key, &json, &())
    }

    /// A match set stored under `key`.
    pub fn get_matches(&self, key: &Key) -> Option<MatchSet> {
        let (payload, meta): (Vec<u8>, MatchMeta) = self.get("matches", key)?;
        let matches = crate::mesh::correspondence::decode(&payload).ok()?;
        Some(MatchSet {
            matches,
            alignment: meta.alignment,
            orientation: meta.orientation,
            foreground_iou: meta.foreground_iou,
            views: meta.views,
        })
    }

    pub fn put_matches(&self, key: &Key, set: &MatchSet) -> Result<(), MeshError> {
        let meta = MatchMeta {
            alignment: set.alignment.clone(),
            orientation: set.orientation.clone(),
            foreground_iou: set.foreground_iou,
            views: set.views,
        };
        self.put(
            "matches",
            key,
            &crate::mesh::correspondence::encode(&set.matches),
            &meta,
        )
    }
}

#[derive(Serialize, serde::Deserialize)]
struct MatchMeta {
    alignment: Option<crate::orient::Alignment>,
    orientation: Option<crate::orient::Orientation>,
    foreground_iou: f64,
    views: usize,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_separate_inputs_and_entries_must_be_intact() {
        let key = |parts: &[&str]| {
            let mut k = Key::new("t");
            parts.iter().for_each(|p| {
                k.add(p.as_bytes());
            });
            k.hex()
        };
        assert_eq!(key(&["a", "bc"]), key(&["a", "bc"]));
        assert_ne!(key(&["a", "bc"]), key(&["ab", "c"]));
        assert_ne!(key(&["a", "bc"]), key(&["a", "bd"]));
        assert_ne!(Key::new("matches").hex(), Key::new("cones").hex());

        let dir = tempfile::tempdir().expect("tmp");
        let off = StageCache::new(dir.path(), false);
        let mut k = Key::new("t");
        k.add(b"x");
        off.put_json("s", &k, &[1, 2, 3]).expect("no-op");
        assert!(off.get_json::<Vec<i32>>("s", &k).is_none() && !dir.path().join("cache").exists());

        let c = StageCache::new(dir.path(), true);
        assert!(c.get_json::<Vec<i32>>("s", &k).is_none());
        c.put_json("s", &k, &[1, 2, 3]).expect("put");
        assert_eq!(c.get_json::<Vec<i32>>("s", &k), Some(vec![1, 2, 3]));
        let mut other = Key::new("t");
        other.add(b"y");
        assert!(c.get_json::<Vec<i32>>("s", &other).is_none());
        // A payload that no longer matches its record (a torn or edited write) is not trusted.
        let bin = dir.path().join("cache").join(format!("s-{}.bin", k.hex()));
        std::fs::write(&bin, b"[1, 2, 4]").expect("edit");
        assert!(c.get_json::<Vec<i32>>("s", &k).is_none());
        // Without its record (a crash before the record was written) neither.
        c.put_json("s", &k, &[5]).expect("put");
        std::fs::remove_file(dir.path().join("cache").join(format!("s-{}.json", k.hex())))
            .expect("rm");
        assert!(c.get_json::<Vec<i32>>("s", &k).is_none());
    }

    /// A file's digest key follows its contents though the digest is remembered: rewritten in
    /// place with the same size (and a later time) it is read again; unchanged it keys the same.
    #[test]
    fn a_rewritten_file_is_a_new_key() {
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("model.onnx");
        let key = |p: &Path| {
            let mut k = Key::new("t");
            k.add_file_digest(p).expect("readable");
            k.hex()
        };
        std::fs::write(&p, b"weights-1").expect("write");
        let first = key(&p);
        assert_eq!(first, key(&p));
        let t = std::fs::metadata(&p)
            .and_then(|m| m.modified())
            .expect("time");
        std::fs::write(&p, b"weights-2").expect("rewrite");
        let f = std::fs::File::options().write(true).open(&p).expect("open");
        f.set_modified(t + std::time::Duration::from_secs(2))
            .expect("touch");
        drop(f);
        let second = key(&p);
        assert_ne!(first, second);
        // The same bytes under another name key the same (the key is the contents, not the name).
        let q = dir.path().join("copy.onnx");
        std::fs::write(&q, b"weights-2").expect("copy");
        assert_eq!(second, key(&q));
        assert!(matches!(
            Key::new("t").add_file_digest(&dir.path().join("gone.onnx")),
            Err(MeshError::Io { .. })
        ));
        // The contents key is another one, and stays what saved maps were checked by.
        let mut k = Key::new("t");
        k.add_file(&q).expect("readable");
        let mut by_bytes = Key::new("t");
        by_bytes.add(b"weights-2");
        assert_eq!(k.hex(), by_bytes.hex());
        assert_ne!(k.hex(), second);
    }
}
