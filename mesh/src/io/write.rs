//! Writing: atomically (temporary name in the same folder, then rename); PLY with optional vertex
//! colours, OBJ with optional UVs.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::{Mesh, MeshError};

/// Write `bytes` to `path` atomically: a temporary file in the same folder, then a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), MeshError> {
    let werr = |source| MeshError::Write {
        path: path.to_path_buf(),
        source,
    };
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    // Unique per process and per write, so that concurrent writers (threads of one batch, or
    // processes on a shared file system) never share a temporary.
    static WRITES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = WRITES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp: PathBuf = dir.join(format!(".{name}.{}.{n}.tmp", std::process::id()));
    let res = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if res.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    res.map_err(werr)
}

/// Save as binary little-endian PLY, with optional per-vertex RGB colours.
pub fn save_ply(path: &Path, mesh: &Mesh, colors: Option<&[[u8; 3]]>) -> Result<(), MeshError> {
    let mut out = Vec::with_capacity(64 + mesh.vertices.len() * 15 + mesh.faces.len() * 13);
    let mut h = format!(
        "ply\nformat binary_little_endian 1.0\ncomment written by semmap\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\n",
        mesh.vertices.len()
    );
    if colors.is_some() {
        h.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    h.push_str(&format!(
        "element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.faces.len()
    ));
    out.extend_from_slice(h.as_bytes());
    for (i, v) in mesh.vertices.iter().enumerate() {
        for c in v {
            out.extend_from_slice(&c.to_le_bytes());
        }
        if let Some(col) = colors {
            out.extend_from_slice(&col.get(i).copied().unwrap_or([0, 0, 0]));
        }
    }
    for f in &mesh.faces {
        out.push(3);
        for &i in f {
            out.extend_from_slice(&(i as i32).to_le_bytes());
        }
    }
    write_atomic(path, &out)
}

/// Save as OBJ (full `f64` precision), with optional per-vertex UVs (`vt`, referenced as `v/vt`).
pub fn save_obj(path: &Path, mesh: &Mesh, uvs: Option<&[[f64; 2]]>) -> Result<(), MeshError> {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(mesh.vertices.len() * 60 + mesh.faces.len() * 30);
    s.push_str("# written by semmap\n");
    for v in &mesh.vertices {
        let _ = writeln!(s, "v {:?} {:?} {:?}", v[0], v[1], v[2]);
    }
    if let Some(uv) = uvs {
        for t in uv {
            let _ = writeln!(s, "vt {:?} {:?}", t[0], t[1]);
        }
    }
    for f in &mesh.faces {
        let [a, b, c] = [f[0] + 1, f[1] + 1, f[2] + 1];
        if uvs.is_some() {
            let _ = writeln!(s, "f {a}/{a} {b}/{b} {c}/{c}");
        } else {
            let _ = writeln!(s, "f {a} {b} {c}");
        }
    }
    write_atomic(path, s.as_bytes())
}

/// Save as OFF (full `f64` precision).
pub fn save_off(path: &Path, mesh: &Mesh) -> Result<(), MeshError> {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(mesh.vertices.len() * 60 + mesh.faces.len() * 24);
    let _ = writeln!(s, "OFF\n{} {} 0", mesh.vertices.len(), mesh.faces.len());
    for v in &mesh.vertices {
        let _ = writeln!(s, "{:?} {:?} {:?}", v[0], v[1], v[2]);
    }
    for f in &mesh.faces {
        let _ = writeln!(s, "3 {} {} {}", f[0], f[1], f[2]);
    }
    write_atomic(path, s.as_bytes())
}

/// Save in the format `path`'s extension names (.obj, .off, .ply), so a derived mesh keeps its
/// source's format (and with it the orientation convention the pipeline assumes of a format).
pub fn save_as(path: &Path, mesh: &Mesh) -> Result<(), MeshError> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("off") => save_off(path, mesh),
        Some("ply") => save_ply(path, mesh, None),
        _ => save_obj(path, mesh, None),
    }
}
