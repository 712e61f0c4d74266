//! What each fuzz target (`fuzz/fuzz_targets/*.rs`, cargo-fuzz) feeds its bytes to, shared with the
//! replay of the regression corpus (`fuzz/regressions/TARGET/*`, tests/suite/fuzz.rs) so that both
//! run the same code: every reader semmap has for a file a user hands it or that it reads back,
//! on bytes as if read from `fuzz.EXT`, and what follows the reader in the product where it is
//! cheap (a mesh is validated and repaired, an NCS file's model is built and decoded).
//!
//! A target may accept or refuse its input; a panic, an abort, a hang or an allocation far beyond
//! the input's size is a defect, and so is a refusal that does not name the file.

use std::path::Path;

use crate::mesh::{self, shapes, Mesh, RepairSettings};

/// The targets, by name (the fuzz binaries and the regression folders are named alike).
pub const TARGETS: &[&str] = &[
    "obj",
    "ply",
    "off",
    "matches",
    "ncs",
    "model_spec",
    "vts",
    "landmarks",
    "saved_map",
];

/// What a target did with its input.
#[derive(Debug, PartialEq)]
pub enum Outcome {
    Accepted,
    /// Refused, with the error a user would see.
    Refused(String),
}

/// Feed `data` to `target`. `Err` is a defect other than a crash: a refusal that does not name
/// the file, or an unknown target.
pub fn run(target: &str, data: &[u8]) -> Result<Outcome, String> {
    let file = match target {
        "obj" | "ply" | "off" => format!("fuzz.{target}"),
        "matches" => "fuzz.matches".into(),
        "ncs" => "fuzz.ncs".into(),
        "model_spec" => "fuzz.json".into(),
        "vts" => "fuzz.vts".into(),
        "landmarks" => "fuzz.txt".into(),
        "saved_map" => "map_h.json".into(),
        _ => {
            return Err(format!(
                "no fuzz target {target:?} (the targets: {TARGETS:?})"
            ))
        }
    };
    let path = Path::new(&file);
    let refused = |msg: String| -> Result<Outcome, String> {
        if msg.contains(&file) {
            Ok(Outcome::Refused(msg))
        } else {
            Err(format!("a refusal that does not name {file}: {msg}"))
        }
    };
    let text = || std::str::from_utf8(data).ok();
    match target {
        "obj" | "ply" | "off" => match mesh::parse_mesh(path, data) {
            Ok((m, _)) => {
                after_load(&m);
                Ok(Outcome::Accepted)
            }
            Err(e) => refused(e.to_string()),
        },
        "matches" => match mesh::correspondence::parse(path, data) {
            Ok(_) => Ok(Outcome::Accepted),
            Err(e) => refused(e.to_string()),
        },
        "ncs" => match crate::ncs::file::NcsFile::from_bytes(path, data) {
            Ok(f) => match crate::ncs::model_of(&f) {
                // A small decode: the model runs on what the file holds.
                Ok(model) => match crate::ncs::decode(&f, &model, 4, true) {
                    Ok(_) => Ok(Outcome::Accepted),
                    Err(e) => refused(format!("{file}: {e}")),
                },
                // `ncs::load` names the file around model_of's errors.
                Err(e) => refused(format!("{file}: {e}")),
            },
            Err(e) => refused(e.to_string()),
        },
        "model_spec" => match text() {
            None => Ok(Outcome::Refused("not UTF-8".into())),
            Some(t) => match semmap_onnx::ModelSpec::parse(path, t) {
                Ok(_) => Ok(Outcome::Accepted),
                Err(e) => refused(e.to_string()),
            },
        },
        "vts" => match text() {
            None => Ok(Outcome::Refused("not UTF-8".into())),
            Some(t) => match crate::eval::parse_vts(path, t, 162) {
                Ok(_) => Ok(Outcome::Accepted),
                Err(e) => refused(e.to_string()),
            },
        },
        "landmarks" => match text() {
            None => Ok(Outcome::Refused("not UTF-8".into())),
            Some(t) => {
                let m = shapes::blob(1);
                let a = crate::landmarks::parse_points(path, t, &m);
                let b = crate::landmarks::parse_domain_points(path, t, &m);
                match (a, b) {
                    (Ok(_), _) | (_, Ok(_)) => Ok(Outcome::Accepted),
                    (Err(e), _) => refused(e.to_string()),
                }
            }
        },
        // The descriptor of a saved map (`semmap apply DIR`, `ncs fit --map DIR`) up to where the
        // meshes it names would be read.
        "saved_map" => match text() {
            None => Ok(Outcome::Refused("not UTF-8".into())),
            Some(t) => match crate::pair::SavedMap::parse(path, t) {
                Ok(_) => Ok(Outcome::Accepted),
                Err(e) => refused(e.to_string()),
            },
        },
        _ => unreachable!("checked above"),
    }
}

/// What the product does with a loaded mesh before any stage: validate it, and repair it (kept
/// to small meshes, so that an input of a few KB cannot make the fuzzer slow).
fn after_load(m: &Mesh) {
    let _ = mesh::validate(m);
    if m.faces.len() <= 4000 {
        let _ = mesh::repair(m, &RepairSettings::default());
    }
}
