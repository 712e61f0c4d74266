//! The renderer against Mitsuba 3 (the reference implementation's renderer), same scene and views:
//! scripts/mitsuba_reference.py renders with Mitsuba's direct integrator and compares with
//! `semmap render`'s PNGs. Mitsuba comes from the project venv (scripts/setup.sh).

use std::path::Path;
use std::process::Command;

fn overall(lights: &str) -> (f64, f64) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("repo");
    let py = root.join(".venv/bin/python");
    let out = Command::new(&py)
        .arg(root.join("scripts/mitsuba_reference.py"))
        .arg(root.join("examples/spot.obj"))
        .args([
            "--size",
            "160",
            "--spp",
            "256",
            "--lights",
            lights,
            "--semmap",
            env!("CARGO_BIN_EXE_semmap"),
        ])
        .output()
        .expect("run the venv's python (scripts/setup.sh installs it)");
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let num = |s: &str| {
        s.trim()
            .split(' ')
            .next()
            .expect("n")
            .parse::<f64>()
            .expect("number")
    };
    let line = text
        .lines()
        .find(|l| l.starts_with("overall:"))
        .expect("overall line");
    let ours = num(line.trim_start_matches("overall:"));
    // Worst mirrored difference: a wrong image orientation would be caught here.
    let mirrored = text
        .lines()
        .filter_map(|l| l.split("(mirrored: ").nth(1))
        .map(|s| num(s.trim_end_matches(')')))
        .fold(f64::INFINITY, f64::min);
    (ours, mirrored)
}

#[test]
fn renders_match_mitsuba() {
    // Mitsuba's 256-spp Monte Carlo noise alone is about 1/255 here; a mirrored image, a wrong light
    // position or colour, or missing shadows each cost well over 5/255.
    for lights in ["colored", "white"] {
        let (d, mirrored) = overall(lights);
        eprintln!(
            "{lights}: mean |mitsuba − semmap| {d:.2}/255 (best mirrored view {mirrored:.2})"
        );
        assert!(d < 2.5, "{lights}: {d}");
        assert!(
            mirrored > 3.0 * d,
            "{lights}: orientation check {mirrored} vs {d}"
        );
    }
}
