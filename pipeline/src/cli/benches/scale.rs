//! `semmap bench scale A B`: the cost of `semmap A B` as A grows. A is refined by longest-edge
//! bisection to each face count asked for ([`semmap::mesh::subdivide::refine_to`]: the surface does
//! not move and every vertex keeps its index, so A's ground truth holds at every size), written in
//! A's own format (the orientation policy follows the formats), and mapped onto B by this binary in
//! a child process per size, every stage recomputed. Stage seconds, peak resident memory and Acc
//! come from each run's report.json; the growth exponent of each stage is the least-squares slope
//! of log seconds against log faces. Sizes up to `--full-up-to` are also run at full resolution
//! (`--max-faces 0`), to compare the decimated stages with the full ones.

use std::path::Path;
use std::process::{Command, ExitCode, Stdio};

use anyhow::{Context, Result};
use semmap::mesh;

/// One run of the table.
struct Row {
    faces: usize,
    full: bool,
    report: Option<serde_json::Value>,
    error: Option<String>,
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn bench_scale(
    a: &Path,
    b: &Path,
    out: &Path,
    faces: &[usize],
    full_up_to: usize,
    gt: Option<(&Path, &Path)>,
    extra: &[String],
) -> Result<ExitCode> {
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let base = semmap::pair::load_genus0(a)?;
    let ext = a
        .extension()
        .map_or("obj".to_string(), |e| e.to_string_lossy().to_lowercase());
    let exe = std::env::current_exe().context("cannot find this binary to run the pairs")?;
    let mut rows = Vec::new();
    for &n in faces {
        let (path, nf) = if n <= base.faces.len() {
            (a.to_path_buf(), base.faces.len())
        } else {
            let m = mesh::subdivide::refine_to(&base, n);
            let p = out.join(format!("a_{n}.{ext}"));
            mesh::save_as(&p, &m)?;
            (p, m.faces.len())
        };
        let runs: &[bool] = if nf > semmap::pair::MAX_FACES && nf <= full_up_to {
            &[false, true]
        } else {
            &[false]
        };
        for &full in runs {
            let dir = out.join(format!("{nf}{}", if full { "_full" } else { "" }));
            let mut cmd = Command::new(&exe);
            cmd.arg(&path)
                .arg(b)
                .arg("--out")
                .arg(&dir)
                .args(["--no-cache", "--quiet"]);
            if let Some((ga, gb)) = gt {
                cmd.arg("--gt-a").arg(ga).arg("--gt-b").arg(gb);
            }
            if full {
                cmd.args(["--max-faces", "0"]);
            }
            cmd.args(extra).stdout(Stdio::null()).stderr(Stdio::piped());
            eprintln!(
                "[scale] {nf} faces{}",
                if full { ", full resolution" } else { "" }
            );
            let o = cmd
                .output()
                .with_context(|| format!("cannot run {}", exe.display()))?;
            let report = std::fs::read_to_string(dir.join("report.json"))
                .ok()
                .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
            let error = (!o.status.success() || report.is_none()).then(|| {
                let e = String::from_utf8_lossy(&o.stderr);
                e.lines().last().unwrap_or("failed").to_string()
            });
            rows.push(Row {
                faces: nf,
                full,
                report,
                error,
            });
        }
    }
    print_table(&rows);
    let json: Vec<serde_json::Value> = rows
        .iter()
        .map(|r| {
            serde_json::json!({
                "faces": r.faces,
                "full_resolution": r.full,
                "error": r.error,
                "seconds": r.report.as_ref().map(|j| j["seconds"].clone()),
                "seconds_total": r.report.as_ref().map(|j| j["seconds_total"].clone()),
                "peak_rss_mib": r.report.as_ref().map(|j| j["peak_rss_mib"].clone()),
                "acc_x100": r.report.as_ref().map(|j| j["metrics"]["acc_x100"].clone()),
                "decimated": r.report.as_ref().map(|j| j["inputs"]["a"]["decimated"].clone()),
            })
        })
        .collect();
    mesh::write_atomic(
        &out.join("scale.json"),
        serde_json::to_string_pretty(&json)?.as_bytes(),
    )?;
    Ok(ExitCode::SUCCESS)
}

/// The stages in the order they run (report.json's `seconds` keys).
const STAGES: [&str; 9] = [
    "load",
    "decimate",
    "matches",
    "cones",
    "cut_and_layout",
    "map",
    "refine",
    "full_resolution_tables",
    "write",
];

fn print_table(rows: &[Row]) {
    println!(
        "| A faces | stages on | {} | total s | peak RSS MiB | Acc mean / median |",
        STAGES.join(" | ")
    );
    println!("|---|---|{}---|---|---|", "---|".repeat(STAGES.len()));
    for r in rows {
        let on = if r.full { "full" } else { "default" };
        let Some(j) = &r.report else {
            println!(
                "| {} | {on} | failed: {} |",
                r.faces,
                r.error.as_deref().unwrap_or("")
            );
            continue;
        };
        let secs: Vec<String> = STAGES
            .iter()
            .map(|s| {
                j["seconds"][s]
                    .as_f64()
                    .map_or("–".into(), |x| format!("{x:.1}"))
            })
            .collect();
        let acc = &j["metrics"]["acc_x100"];
        let acc = match (acc["mean"].as_f64(), acc["median"].as_f64()) {
            (Some(m), Some(d)) => format!("{m:.2} / {d:.2}"),
            _ => "–".into(),
        };
        let on = match j["inputs"]["a"]["decimated"]["faces"].as_u64() {
            Some(f) => format!("{f} (decimated)"),
            None => on.to_string(),
        };
        println!(
            "| {} | {on} | {} | {:.0} | {:.0} | {acc} |",
            r.faces,
            secs.join(" | "),
            j["seconds_total"].as_f64().unwrap_or(f64::NAN),
            j["peak_rss_mib"].as_f64().unwrap_or(f64::NAN),
        );
    }
    // Growth of each stage over the default runs: the slope of log s against log faces.
    let default: Vec<&Row> = rows
        .iter()
        .filter(|r| !r.full && r.report.is_some())
        .collect();
    let slopes: Vec<String> = STAGES
        .iter()
        .filter_map(|s| {
            let pts: Vec<(f64, f64)> = default
                .iter()
                .filter_map(|r| {
                    let x = r.report.as_ref()?["seconds"][s].as_f64()?;
                    (x > 0.0).then(|| ((r.faces as f64).ln(), x.ln()))
                })
                .collect();
            growth(&pts).map(|k| format!("{s} {k:.2}"))
        })
        .collect();
    println!(
        "\ngrowth exponent (seconds ∝ faces^k, default runs): {}",
        slopes.join(", ")
    );
}

/// Least-squares slope of `y` against `x`; `None` with fewer than two distinct `x`.
fn growth(pts: &[(f64, f64)]) -> Option<f64> {
    let n = pts.len() as f64;
    let (mx, my) = pts
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let sxx: f64 = pts.iter().map(|(x, _)| (x - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|(x, y)| (x - mx) * (y - my)).sum();
    (pts.len() >= 2 && sxx > 1e-9).then(|| sxy / sxx)
}
