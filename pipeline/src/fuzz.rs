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

/// The targets, by name (the fuzz binaries and the regression folders are named alike), each with
/// the file name its bytes are read as.
pub const TARGETS: &[(&str, &str)] = &[
    ("obj", "fuzz.obj"),
    ("ply", "fuzz.ply"),
    ("off", "fuzz.off"),
    ("matches", "fuzz.matches"),
    ("ncs", "fuzz.ncs"),
    ("model_spec", "fuzz.json"),
    ("vts", "fuzz.vts"),
    ("landmarks", "fuzz.txt"),
    ("saved_map", "map_h.json"),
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
    let Some(&(_, file)) = TARGETS.iter().find(|(t, _)| *t == target) else {
        let names: Vec<&str> = TARGETS.iter().map(|(t, _)| *t).collect();
        return Err(format!(
            "no fuzz target {target:?} (the targets: {names:?})"
        ));
    };
    let path = Path::new(file);
    // Accepted, or refused with an error that must name the file.
    let outcome = |r: Result<(), String>| match r {
        Ok(()) => Ok(Outcome::Accepted),
        Err(msg) if msg.contains(file) => Ok(Outcome::Refused(msg)),
        Err(msg) => Err(format!("a refusal that does not name {file}: {msg}")),
    };
    let text_target = matches!(target, "model_spec" | "vts" | "landmarks" | "saved_map");
    let text = match std::str::from_utf8(data) {
        Ok(t) => t,
        Err(_) if text_target => return Ok(Outcome::Refused("not UTF-8".into())),
        Err(_) => "",
    };
    outcome(match target {
        "obj" | "ply" | "off" => mesh::parse_mesh(path, data)
            .map(|(m, _)| after_load(&m))
            .map_err(|e| e.to_string()),
        "matches" => mesh::correspondence::parse(path, data)
            .map(drop)
            .map_err(|e| e.to_string()),
        "ncs" => crate::ncs::file::NcsFile::from_bytes(path, data)
            .map_err(crate::ncs::NcsError::from)
            .and_then(|f| {
                let model = crate::ncs::model_named(path, &f)?;
                // A small decode: the model runs on what the file holds.
                crate::ncs::decode(&f, &model, 4, true)
                    .map(drop)
                    .map_err(|e| crate::ncs::NcsError::Invalid(format!("{file}: {e}")))
            })
            .map_err(|e| e.to_string()),
        "model_spec" => semmap_onnx::ModelSpec::parse(path, text)
            .map(drop)
            .map_err(|e| e.to_string()),
        "vts" => crate::eval::parse_vts(path, text, 162)
            .map(drop)
            .map_err(|e| e.to_string()),
        "landmarks" => {
            let m = shapes::blob(1);
            match crate::landmarks::parse_points(path, text, &m) {
                Ok(_) => Ok(()),
                Err(e) => crate::landmarks::parse_domain_points(path, text, &m)
                    .map(drop)
                    .map_err(|_| e.to_string()),
            }
        }
        // The descriptor of a saved map (`semmap apply DIR`, `ncs fit --map DIR`) up to where the
        // meshes it names would be read.
        "saved_map" => crate::pair::SavedMap::parse(path, text)
            .map(drop)
            .map_err(|e| e.to_string()),
        _ => unreachable!("every target of TARGETS is matched"),
    })
}

/// What the product does with a loaded mesh before any stage: validate it, and repair it (kept
/// to small meshes, so that an input of a few KB cannot make the fuzzer slow).
fn after_load(m: &Mesh) {
    let _ = mesh::validate(m);
    if m.faces.len() <= 4000 {
        let _ = mesh::repair(m, &RepairSettings::default());
    }
}
