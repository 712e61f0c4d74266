//! Mesh files: `.obj`, `.ply` (ASCII, binary little- and big-endian) and `.off` in; PLY and OBJ out.
//!
//! Hand-written readers, on purpose: the contract (FORMATS.md) is that vertex and face order is the
//! file's order and that errors name the line. `tobj` renumbers vertices by first use (and drops
//! unreferenced ones) and reports no line numbers; the PLY crates report no element index. What is
//! read here is only what semmap uses — positions and polygon faces — everything else is skipped.
//! Polygons are fan-triangulated with a warning.

mod glb;
mod obj;
mod off;
mod ply;
mod raw;
mod write;

pub use glb::{glb_bytes, save_glb};
use obj::parse_obj;
use off::parse_off;
use ply::parse_ply;
pub use write::{save_as, save_obj, save_off, save_ply, write_atomic};

use std::fs;
use std::path::Path;

use crate::{Mesh, MeshError};

/// What loading found besides the mesh itself.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct LoadInfo {
    pub format: &'static str,
    /// Faces with more than 3 corners that were fan-triangulated.
    pub polygons_triangulated: usize,
}

/// Load a triangle mesh, keeping the file's vertex and face order.
/// Checks parse-level validity (finite coordinates, indices in range, at least one face);
/// topology is checked by [`super::validate`].
pub fn load_mesh(path: &Path) -> Result<(Mesh, LoadInfo), MeshError> {
    // An unsupported format is said before the file is read (a `.stl` that does not exist is
    // refused as a format, not as a missing file).
    format_of(path)?;
    let bytes = fs::read(path).map_err(|source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_mesh(path, &bytes)
}

/// [`load_mesh`] on bytes already read: the format from `path`'s extension, the errors naming
/// `path` (what the fuzz targets call).
pub fn parse_mesh(path: &Path, bytes: &[u8]) -> Result<(Mesh, LoadInfo), MeshError> {
    let p = path.to_path_buf();
    let format = format_of(path)?;
    if bytes.iter().all(|b| b.is_ascii_whitespace()) {
        return Err(MeshError::EmptyFile { path: p });
    }
    let raw = match format {
        "obj" => parse_obj(&p, bytes)?,
        "ply" => parse_ply(&p, bytes)?,
        _ => parse_off(&p, bytes)?,
    };
    let (mesh, polygons) = raw.into_mesh(&p)?;
    if polygons > 0 {
        tracing::warn!(
            "{}: {polygons} polygon faces were fan-triangulated",
            path.display()
        );
    }
    Ok((
        mesh,
        LoadInfo {
            format,
            polygons_triangulated: polygons,
        },
    ))
}

/// The format `path`'s extension names.
fn format_of(path: &Path) -> Result<&'static str, MeshError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("obj") => Ok("obj"),
        Some("ply") => Ok("ply"),
        Some("off") => Ok("off"),
        _ => Err(MeshError::UnsupportedFormat {
            path: path.to_path_buf(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;
    use crate::shapes;

    fn write(dir: &Path, name: &str, content: &[u8]) -> PathBuf {
        let p = dir.join(name);
        fs::write(&p, content).expect("write");
        p
    }

    #[test]
    fn obj_keeps_file_order_including_unreferenced_and_late_vertices() {
        let d = tempfile::tempdir().expect("tmp");
        // Vertex 1 (0-based) is referenced last; vertex 4 is unreferenced.
        let p = write(
            d.path(),
            "a.obj",
            b"v 0 0 0\nv 9 9 9\nv 1 0 0\nv 0 1 0\nv 5 5 5\nf 1 3 4\nf 1/1/1 4//2 2\n",
        );
        let (m, info) = load_mesh(&p).expect("load");
        assert_eq!(m.vertices.len(), 5);
        assert_eq!(m.vertices[1], [9.0, 9.0, 9.0]);
        assert_eq!(m.faces, vec![[0, 2, 3], [0, 3, 1]]);
        assert_eq!(info.polygons_triangulated, 0);
    }

    #[test]
    fn obj_negative_indices_and_quads() {
        let d = tempfile::tempdir().expect("tmp");
        let p = write(
            d.path(),
            "q.obj",
            b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf -4 -3 -2 -1\n",
        );
        let (m, info) = load_mesh(&p).expect("load");
        assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(info.polygons_triangulated, 1);
    }

    #[test]
    fn round_trips_ply_obj_and_all_ply_encodings() {
        let d = tempfile::tempdir().expect("tmp");
        let m = shapes::blob(2);
        let ply = d.path().join("m.ply");
        let colors: Vec<[u8; 3]> = (0..m.vertices.len()).map(|i| [i as u8, 0, 255]).collect();
        save_ply(&ply, &m, Some(&colors)).expect("save ply");
        assert_eq!(load_mesh(&ply).expect("load ply").0, m);
        let obj = d.path().join("m.obj");
        let uvs: Vec<[f64; 2]> = m.vertices.iter().map(|v| [v[0], v[1]]).collect();
        save_obj(&obj, &m, Some(&uvs)).expect("save obj");
        assert_eq!(load_mesh(&obj).expect("load obj").0, m);
        // ASCII PLY and big-endian PLY with float coordinates and uint indices.
        let mut ascii = format!(
            "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar uint vertex_indices\nend_header\n",
            m.vertices.len(),
            m.faces.len()
        );
        let mut be = ascii.replace("ascii", "binary_big_endian").into_bytes();
        for v in &m.vertices {
            ascii.push_str(&format!(
                "{} {} {}\n",
                v[0] as f32, v[1] as f32, v[2] as f32
            ));
            for c in v {
                be.extend_from_slice(&(*c as f32).to_be_bytes());
            }
        }
        for f in &m.faces {
            ascii.push_str(&format!("3 {} {} {}\n", f[0], f[1], f[2]));
            be.push(3);
            for i in f {
                be.extend_from_slice(&i.to_be_bytes());
            }
        }
        for (name, bytes) in [("a.ply", ascii.into_bytes()), ("b.ply", be)] {
            let (l, _) = load_mesh(&write(d.path(), name, &bytes)).expect(name);
            assert_eq!(l.faces, m.faces, "{name}");
            for (p, q) in l.vertices.iter().zip(&m.vertices) {
                assert!((0..3).all(|k| (p[k] - q[k]).abs() < 1e-6), "{name}");
            }
        }
        // OFF.
        let mut off = format!("OFF\n# comment\n{} {} 0\n", m.vertices.len(), m.faces.len());
        for v in &m.vertices {
            off.push_str(&format!("{:?} {:?} {:?}\n", v[0], v[1], v[2]));
        }
        for f in &m.faces {
            off.push_str(&format!("3 {} {} {}\n", f[0], f[1], f[2]));
        }
        assert_eq!(
            load_mesh(&write(d.path(), "m.off", off.as_bytes()))
                .expect("off")
                .0,
            m
        );
    }

    #[test]
    fn save_as_writes_the_format_its_extension_names_and_reads_back_exactly() {
        let d = tempfile::tempdir().expect("tmp");
        let m = shapes::blob(1);
        for ext in ["off", "obj", "ply"] {
            let p = d.path().join(format!("m.{ext}"));
            save_as(&p, &m).expect("save");
            let head = fs::read(&p).expect("read");
            let magic = match ext {
                "off" => &b"OFF"[..],
                "ply" => &b"ply"[..],
                _ => &b"# written"[..],
            };
            assert!(head.starts_with(magic), "{ext}");
            assert_eq!(load_mesh(&p).expect(ext).0, m, "{ext}");
        }
    }

    #[test]
    fn atomic_write_leaves_no_temporary() {
        let d = tempfile::tempdir().expect("tmp");
        let p = d.path().join("x.ply");
        save_ply(&p, &shapes::cuboid(1.0, 1.0, 1.0), None).expect("save");
        let names: Vec<_> = fs::read_dir(d.path())
            .expect("ls")
            .map(|e| e.expect("e").file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
        // Writing into a missing folder fails and names the file.
        let err = save_ply(
            &d.path().join("no/such/dir/x.ply"),
            &shapes::cuboid(1.0, 1.0, 1.0),
            None,
        )
        .err();
        assert!(err
            .expect("error")
            .to_string()
            .contains("no/such/dir/x.ply"));
    }
}
