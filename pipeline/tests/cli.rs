//! The `semmap` binary: `check` output and exit codes, `shape`, errors that name the file.

use std::path::{Path, PathBuf};
use std::process::Command;

fn semmap() -> Command {
    Command::new(env!("CARGO_BIN_EXE_semmap"))
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("repo").to_path_buf()
}

#[test]
fn check_reports_ok_and_defects_with_exit_codes() {
    let spot = repo().join("examples/spot.obj");
    let out = semmap().arg("check").arg(&spot).output().expect("run");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(text.contains("vertices 2930  faces 5856") && text.contains("genus 0") && text.contains("ok:"), "{text}");

    let torus = repo().join("tests/data/malformed/torus_genus1.obj");
    let out = semmap().args(["check", "--json"]).arg(&spot).arg(&torus).output().expect("run");
    assert_eq!(out.status.code(), Some(1));
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("json line"))
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[0]["ok"], true);
    assert_eq!(lines[0]["genus"], 0);
    assert_eq!(lines[1]["ok"], false);
    assert_eq!(lines[1]["genus"], 1);
    assert!(lines[1]["error"].as_str().expect("error").contains("torus_genus1.obj"));
}

#[test]
fn check_of_unreadable_file_names_it() {
    let bad = repo().join("tests/data/malformed/nan.obj");
    let out = semmap().arg("check").arg(&bad).output().expect("run");
    assert_eq!(out.status.code(), Some(1));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("nan.obj:3") && text.contains("non-finite"), "{text}");
}

#[test]
fn shape_writes_a_valid_mesh_and_refuses_unknown_extensions() {
    let dir = tempfile::tempdir().expect("tmp");
    let p = dir.path().join("blob.ply");
    let out = semmap().args(["shape", "blob", "--subdivisions", "2", "--out"]).arg(&p).output().expect("run");
    assert!(out.status.success());
    let (m, _) = semmap::mesh::load_mesh(&p).expect("load");
    assert!(semmap::mesh::validate(&m).is_genus0_surface());
    let q = dir.path().join("blob.stl");
    let out = semmap().args(["shape", "blob", "--out"]).arg(&q).output().expect("run");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("blob.stl"));
    assert!(!q.exists());
}
