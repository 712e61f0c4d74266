//! glTF 2.0 binary (`.glb`): one triangle mesh with per-vertex colours, for Blender and web tools.
//!
//! Written by hand rather than through the `gltf-json` crate: one mesh with three accessors is a
//! 30-line JSON document, and the tests read every file back with the `gltf` crate's own reader.

use std::path::Path;

use crate::{Mesh, MeshError};

/// sRGB (as the PLY colours and the pictures hold) to linear, as glTF's `COLOR_0` is.
fn linear(c: u8) -> u8 {
    let s = c as f64 / 255.0;
    let l = if s <= 0.04045 {
        s / 12.92
    } else {
        ((s + 0.055) / 1.055).powf(2.4)
    };
    (l * 255.0).round() as u8
}

/// The bytes of a `.glb` holding `mesh` (positions as `f32`, indices as `u32`) with optional
/// per-vertex sRGB colours (stored as linear RGBA8, normalized, as glTF asks).
pub fn glb_bytes(mesh: &Mesh, colors: Option<&[[u8; 3]]>) -> Vec<u8> {
    let nv = mesh.vertices.len();
    let nf = mesh.faces.len();
    let mut bin: Vec<u8> = Vec::with_capacity(nv * 16 + nf * 12);
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for v in &mesh.vertices {
        for k in 0..3 {
            let x = v[k] as f32;
            lo[k] = lo[k].min(x);
            hi[k] = hi[k].max(x);
            bin.extend_from_slice(&x.to_le_bytes());
        }
    }
    if nv == 0 {
        (lo, hi) = ([0.0; 3], [0.0; 3]);
    }
    let pos_len = bin.len();
    for f in &mesh.faces {
        for &i in f {
            bin.extend_from_slice(&i.to_le_bytes());
        }
    }
    let idx_len = bin.len() - pos_len;
    let col_off = bin.len();
    if let Some(c) = colors {
        for i in 0..nv {
            let rgb = c.get(i).copied().unwrap_or([0, 0, 0]);
            bin.extend_from_slice(&[linear(rgb[0]), linear(rgb[1]), linear(rgb[2]), 255]);
        }
    }
    let col_len = bin.len() - col_off;
    let f = |x: [f32; 3]| format!("[{:?},{:?},{:?}]", x[0], x[1], x[2]);
    let (color_attr, color_view, color_acc) = if colors.is_some() {
        (
            r#","COLOR_0":2"#.to_string(),
            format!(
                r#",{{"buffer":0,"byteOffset":{col_off},"byteLength":{col_len},"target":34962}}"#
            ),
            format!(
                r#",{{"bufferView":2,"componentType":5121,"normalized":true,"count":{nv},"type":"VEC4"}}"#
            ),
        )
    } else {
        Default::default()
    };
    let json = format!(
        concat!(
            r#"{{"asset":{{"version":"2.0","generator":"semmap"}},"scene":0,"scenes":[{{"nodes":[0]}}],"#,
            r#""nodes":[{{"mesh":0}}],"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0{ca}}},"indices":1,"mode":4}}]}}],"#,
            r#""buffers":[{{"byteLength":{bl}}}],"#,
            r#""bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":{pl},"target":34962}},"#,
            r#"{{"buffer":0,"byteOffset":{pl},"byteLength":{il},"target":34963}}{cv}],"#,
            r#""accessors":[{{"bufferView":0,"componentType":5126,"count":{nv},"type":"VEC3","min":{lo},"max":{hi}}},"#,
            r#"{{"bufferView":1,"componentType":5125,"count":{ni},"type":"SCALAR"}}{cc}]}}"#
        ),
        ca = color_attr,
        bl = bin.len(),
        pl = pos_len,
        il = idx_len,
        cv = color_view,
        nv = nv,
        lo = f(lo),
        hi = f(hi),
        ni = nf * 3,
        cc = color_acc,
    );
    let mut json = json.into_bytes();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

/// Save `mesh` as a `.glb` (atomically) with optional per-vertex colours.
pub fn save_glb(path: &Path, mesh: &Mesh, colors: Option<&[[u8; 3]]>) -> Result<(), MeshError> {
    super::write_atomic(path, &glb_bytes(mesh, colors))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The gltf crate's reader (which validates the document) gets back the positions, the
    /// triangles and the colours (as linear RGBA8) of an icosphere.
    #[test]
    fn glb_reads_back_with_the_gltf_crate() {
        let m = crate::shapes::icosphere(1);
        let colors: Vec<[u8; 3]> = (0..m.vertices.len())
            .map(|i| [(i * 40) as u8, 255 - (i * 30) as u8, 128])
            .collect();
        let bytes = glb_bytes(&m, Some(&colors));
        let g = gltf::Gltf::from_slice(&bytes).expect("valid glb");
        let blob = g.blob.as_deref().expect("binary chunk");
        let mesh = g.meshes().next().expect("mesh");
        let prim = mesh.primitives().next().expect("primitive");
        let r = prim.reader(|_| Some(blob));
        let pos: Vec<[f32; 3]> = r.read_positions().expect("positions").collect();
        assert_eq!(pos.len(), m.vertices.len());
        for (p, v) in pos.iter().zip(&m.vertices) {
            assert!((0..3).all(|k| (p[k] as f64 - v[k]).abs() < 1e-6));
        }
        let idx: Vec<u32> = r.read_indices().expect("indices").into_u32().collect();
        let faces: Vec<u32> = m.faces.iter().flatten().copied().collect();
        assert_eq!(idx, faces);
        let col: Vec<[u8; 4]> = r.read_colors(0).expect("colours").into_rgba_u8().collect();
        for (c, s) in col.iter().zip(&colors) {
            assert_eq!(c[..3], s.map(linear));
            assert_eq!(c[3], 255);
        }
        assert_eq!(linear(255), 255);
        assert_eq!(linear(0), 0);
        assert!(linear(128) < 64, "mid grey is darker in linear light");
    }
}
