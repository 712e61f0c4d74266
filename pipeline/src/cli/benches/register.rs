//! `semmap bench register DATASET`: scans made from a dataset's A shapes, registered onto B.

use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use semmap::mesh::defects::{scan, ScanDamage};

use super::*;

pub(crate) fn bench_register(
    dataset: &Path,
    out: &Path,
    pairs: Option<usize>,
    only: &[usize],
    clean: bool,
) -> Result<ExitCode> {
    let ds = semmap::bench::Dataset::open(dataset)?;
    let mut rows = Vec::new();
    println!(
        "| pair | holes | fill % | Acc all | Acc real | clean Acc | ratio | Inv % | template vertices in holes | s |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for (i, (na, nb)) in ds.first(pairs).iter().enumerate() {
        if !only.is_empty() && !only.contains(&i) {
            continue;
        }
        let dir = out.join(i.to_string());
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
        let a = semmap::pair::load_genus0(&ds.shape(na))?;
        let damage = ScanDamage {
            holes: 3 + i % 4,
            seed: i as u64,
            ..Default::default()
        };
        let sc = scan(&a, &damage);
        let scan_path = dir.join("scan.obj");
        mesh::save_obj(&scan_path, &sc, None)?;
        let template = ds.shape(nb);
        let mut s = semmap::register::RegisterSettings::for_files(&scan_path, &template);
        // The clean pair's orientation policy (both files of one format): the scan is written as .obj.
        s.pair.up = semmap::orient::UpChoice::default_pair();
        let cache = semmap::cache::StageCache::new(&dir, true);
        let t = Instant::now();
        // A pair that fails is a row of the table, not the end of the benchmark.
        let mut map = match semmap::register::run(&scan_path, &template, &s, &cache, &mut |_| {}) {
            Ok(m) => m,
            Err(e) => {
                println!(
                    "| {na} → {nb} | {} | failed: {e} | | | | | | | |",
                    damage.holes
                );
                rows.push(
                    serde_json::json!({ "line": i, "a": na, "b": nb, "error": e.to_string() }),
                );
                continue;
            }
        };
        semmap::register::write(&mut map, &dir)?;
        let secs = t.elapsed().as_secs_f64();
        let [ra, rb] = &map.repaired;
        let va = semmap::eval::load_vts(&ds.corres(na), a.vertices.len())?;
        let vb = semmap::eval::load_vts(&ds.corres(nb), rb.file.vertices.len())?;
        let acc_all = map.tables.accuracy(&rb.file, &va, &vb)?;
        let (ra_ids, rb_ids): (Vec<u32>, Vec<u32>) = va
            .iter()
            .zip(&vb)
            .filter(|(x, _)| ra.kept[**x as usize])
            .map(|(x, y)| (*x, *y))
            .unzip();
        let acc_real = map.tables.accuracy(&rb.file, &ra_ids, &rb_ids)?;
        let fill = 100.0 * (ra.mesh.area() - ra.file.area()).max(0.0) / a.area();
        let in_holes = map.tables.b_to_a_in_hole.iter().filter(|&&h| h).count();
        // The clean pair, mapped as `semmap A B` maps it.
        let clean_acc = if clean {
            let inputs = semmap::pair::PairInputs::new(ds.shape(na), &template);
            let cs = semmap::pair::PairSettings::for_files(&ds.shape(na), &template);
            let cache = semmap::cache::StageCache::new(&dir.join("clean"), true);
            match semmap::pair::run(&inputs, &cs, &cache, &mut |_| {}) {
                Ok(m) => Some(m.tables.accuracy(&m.repaired[1].file, &va, &vb)?),
                Err(e) => {
                    println!("| {na} → {nb} (clean) | failed: {e} | | | | | | | | |");
                    None
                }
            }
        } else {
            None
        };
        let (clean_s, ratio_s) = clean_acc
            .as_ref()
            .map_or((String::new(), String::new()), |c| {
                (
                    format!("{:.1}", c.mean),
                    format!("{:.2}", acc_all.mean / c.mean),
                )
            });
        println!(
            "| {na} → {nb} | {} | {fill:.2} | {:.1} | {:.1} | {clean_s} | {ratio_s} | {:.2} | {in_holes} | {secs:.0} |",
            damage.holes, acc_all.mean, acc_real.mean, map.map.inv_percent
        );
        rows.push(serde_json::json!({
            "line": i, "a": na, "b": nb, "holes": damage.holes, "fill_percent": fill,
            "acc_all": acc_all, "acc_real": acc_real, "inv_percent": map.map.inv_percent,
            "template_vertices_in_holes": in_holes, "seconds": secs, "clean_acc": clean_acc,
            "repairs": ra.log,
        }));
        mesh::write_atomic(
            &out.join("register.json"),
            serde_json::to_string_pretty(&rows)?.as_bytes(),
        )?;
    }
    // Over the pairs that mapped ("–" where none did).
    let mean = |k: &str| {
        let mut v: Vec<f64> = rows.iter().filter_map(|r| r[k]["mean"].as_f64()).collect();
        if v.is_empty() {
            return "–".to_string();
        }
        let m = v.iter().sum::<f64>() / v.len() as f64;
        format!("{m:.1} / {:.1}", semmap::eval::median(&mut v))
    };
    let mapped = rows
        .iter()
        .filter(|r| r["acc_all"]["mean"].is_f64())
        .count();
    let clean_cell = if clean {
        mean("clean_acc")
    } else {
        String::new()
    };
    println!(
        "| **mean / median of pair means** ({mapped} of {} pairs mapped) | | | {} | {} | {clean_cell} | | | | |",
        rows.len(),
        mean("acc_all"),
        mean("acc_real")
    );
    Ok(ExitCode::SUCCESS)
}
