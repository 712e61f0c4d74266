//! The fuzz targets' regression corpus (`fuzz/regressions/TARGET/*`: every input that made a reader
//! crash, hang or allocate without bound — found by a fuzzer run or by reading the code — kept once
//! fixed) replayed through the same entry point the targets call (`semmap::fuzz::run`), and the
//! same hostile headers checked for the refusal they must get before anything is allocated.

use std::path::PathBuf;

use semmap::fuzz::{run, Outcome, TARGETS};

fn regressions() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fuzz/regressions")
}

#[test]
fn every_regression_input_is_refused_or_accepted_without_a_crash() {
    let mut replayed = 0;
    for dir in std::fs::read_dir(regressions()).expect("fuzz/regressions") {
        let dir = dir.expect("entry").path();
        let target = dir
            .file_name()
            .expect("name")
            .to_string_lossy()
            .into_owned();
        assert!(
            TARGETS.iter().any(|(t, _)| *t == target),
            "fuzz/regressions/{target}: no such target ({TARGETS:?})"
        );
        for f in std::fs::read_dir(&dir).expect("target folder") {
            let f = f.expect("entry").path();
            let data = std::fs::read(&f).expect("read");
            if let Err(defect) = run(&target, &data) {
                panic!("{}: {defect}", f.display());
            }
            replayed += 1;
        }
    }
    assert!(replayed > 0, "the regression corpus is empty");
}

/// Refused, naming the file and saying `cause`.
fn refused(target: &str, data: &[u8], cause: &str) {
    match run(target, data) {
        Ok(Outcome::Refused(msg)) => assert!(msg.contains(cause), "{target}: {msg}"),
        other => panic!("{target}: expected a refusal saying {cause:?}, got {other:?}"),
    }
}

#[test]
fn headers_that_claim_huge_counts_are_refused_before_allocating() {
    // A PLY that claims 2^40 vertices, with 12 bytes of them.
    let mut ply = b"ply\nformat binary_little_endian 1.0\nelement vertex 1099511627776\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
    ply.extend_from_slice(&[0; 12]);
    refused("ply", &ply, "binary data ends inside vertex 1");
    // An element of no properties and 2^60 rows: nothing to read, and no 2^60 turns of a loop.
    let spin = b"ply\nformat binary_little_endian 1.0\nelement pad 1152921504606846976\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
    let mut spin = spin.to_vec();
    for v in [[0f32, 0., 0.], [1., 0., 0.], [0., 1., 0.]] {
        for c in v {
            spin.extend_from_slice(&c.to_le_bytes());
        }
    }
    spin.push(3);
    for i in [0i32, 1, 2] {
        spin.extend_from_slice(&i.to_le_bytes());
    }
    assert_eq!(run("ply", &spin), Ok(Outcome::Accepted));
    // OFF and a match file that claim 2^40 elements.
    refused("off", b"OFF\n1099511627776 1 0\n0 0 0\n", "fuzz.off");
    let mut m = b"SEMMAPM1".to_vec();
    m.extend_from_slice(&(1u64 << 40).to_le_bytes());
    refused("matches", &m, "truncated");
    // NCS headers whose model would take gigabytes (2^20 channels), or whose sizes do not account
    // for the file's weights, in files of a few hundred bytes.
    let ncs = |config: &str| {
        let header = format!(
            r#"{{"format":"semmap-ncs","config":{config},"precision":"fp32","detail_scale":1.0,"centre":[0,0,0],"scale":1.0,"cones":[0,1,2],"flip":false,"source":"x","source_vertices":3,"source_faces":1,"tensors":[]}}"#
        );
        let mut b = b"SEMMAPNC".to_vec();
        b.extend_from_slice(&1u32.to_le_bytes());
        b.extend_from_slice(&(header.len() as u32).to_le_bytes());
        b.extend_from_slice(header.as_bytes());
        b.extend_from_slice(&0u32.to_le_bytes());
        b
    };
    let huge = r#"{"patches":0,"channels":1048576,"code_size":4,"blocks":4,"coarse":[128,64],"coarse_frequencies":2,"fine":16}"#;
    refused("ncs", &ncs(huge), "NCS sizes out of range");
    let shift = r#"{"patches":0,"channels":8,"code_size":4,"blocks":70,"coarse":[128,64],"coarse_frequencies":2,"fine":16}"#;
    refused("ncs", &ncs(shift), "NCS sizes out of range");
    let none = r#"{"patches":0,"channels":8,"code_size":4,"blocks":4,"coarse":[128,64],"coarse_frequencies":2,"fine":16}"#;
    refused("ncs", &ncs(none), "the file holds 0 weights");
    // A model spec whose probe image would be 2^40 pixels a side.
    let spec = br#"{"input":"x","patch_size":14,"mean":[0,0,0],"std":[1,1,1],"prefix_tokens":1,"matching_output":"k","alignment_output":"k","fixed_size":1099511627776}"#;
    refused("model_spec", spec, "fixed_size");
    let spec = br#"{"input":"x","patch_size":1099511627776,"mean":[0,0,0],"std":[1,1,1],"prefix_tokens":1,"matching_output":"k","alignment_output":"k"}"#;
    refused("model_spec", spec, "patch_size");
    // A saved map whose h would be 2^40 wide.
    let saved = std::fs::read(regressions().join("saved_map/width-2e40")).expect("regression");
    refused("saved_map", &saved, "h's architecture");
    // Non-finite barycentrics in a match file.
    let mut m = b"SEMMAPM1".to_vec();
    m.extend_from_slice(&1u64.to_le_bytes());
    m.extend_from_slice(&[0; 4]);
    for b in [f32::NAN, 0.5, 0.5] {
        m.extend_from_slice(&b.to_le_bytes());
    }
    m.extend_from_slice(&[0; 4]);
    for b in [0.2f32, 0.3, 0.5] {
        m.extend_from_slice(&b.to_le_bytes());
    }
    m.extend_from_slice(&[0; 2]);
    m.extend_from_slice(&1f32.to_le_bytes());
    refused("matches", &m, "not finite");
}
