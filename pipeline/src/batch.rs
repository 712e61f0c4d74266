//! Batch runs: every pair of a list mapped into a folder of its own, resumable, one failing pair
//! reported and the rest carried on; at the end a table (batch.csv, batch.json), an overview
//! picture (overview.png) and an index page (index.html) linking every pair's report page.
//!
//! ```no_run
//! use semmap::{batch, pair::PairSettings};
//! let pairs = batch::read_pairs("pairs.txt".as_ref())?;
//! let settings = |i: &semmap::pair::PairInputs| Ok(PairSettings::for_files(&i.a, &i.b));
//! let rows = batch::run(&pairs, "out".as_ref(), &settings, &batch::BatchOptions::default(), &|_| {})?;
//! batch::write_summary("out".as_ref(), &rows)?;
//! # Ok::<(), semmap::batch::BatchError>(())
//! ```
//!
//! A pair's folder is finished when its report.json (written last, atomically) parses: a rerun skips
//! it and reads its row back from that report; a pair killed half-way has none and is redone, its
//! fuzzy matches and cones taken from the batch's shared stage cache (`OUT/cache`) when they were
//! finished. Every file is written under a temporary name and renamed, so concurrent writers never
//! see a torn file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use crate::cache::{absolute, StageCache};
use crate::pair::{self, PairError, PairInputs, PairSettings};

#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// The pair list (or dataset folder) is not usable: the file, the line, the cause.
    #[error("{path}: {msg}")]
    List { path: PathBuf, msg: String },
    #[error(transparent)]
    Mesh(#[from] crate::mesh::MeshError),
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
    #[error("overview picture: {0}")]
    Picture(#[from] image::ImageError),
}

/// One pair of a batch: a name (for its folder and the table) and the pipeline's inputs.
#[derive(Clone, Debug)]
pub struct BatchPair {
    pub name: String,
    pub inputs: PairInputs,
}

fn list_error(path: &Path, msg: impl Into<String>) -> BatchError {
    BatchError::List {
        path: path.to_path_buf(),
        msg: msg.into(),
    }
}

fn stem(p: &Path) -> String {
    p.file_stem()
        .map_or("shape".to_string(), |s| s.to_string_lossy().to_string())
}

/// The pairs of a list file or a dataset folder.
///
/// A file: one pair a line, `A B` or `A B GT_A GT_B` (mesh paths, then `.vts` ground truth),
/// relative paths taken from the list's folder, `#` starting a comment, blank lines skipped. A
/// folder: a dataset laid out as ../shared/data's are (`pairs.txt` of shape names, `shapes/NAME.*`,
/// and `corres/NAME.vts` when present). Every file named must exist; the first that does not is
/// the error, with its line.
pub fn read_pairs(path: &Path) -> Result<Vec<BatchPair>, BatchError> {
    let dataset = path.is_dir();
    let list = if dataset {
        path.join("pairs.txt")
    } else {
        path.to_path_buf()
    };
    let text = std::fs::read_to_string(&list)
        .map_err(|e| list_error(&list, format!("cannot read the pair list: {e}")))?;
    let base = if dataset {
        path.to_path_buf()
    } else {
        list.parent().map_or(PathBuf::from("."), Path::to_path_buf)
    };
    // A dataset's meshes, listed once (sorted: the first of two formats of one name wins).
    let meshes: Vec<PathBuf> = if dataset {
        let dir = base.join("shapes");
        let rd = std::fs::read_dir(&dir)
            .map_err(|e| list_error(&dir, format!("cannot read the dataset's shapes: {e}")))?;
        let mut m: Vec<PathBuf> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension()
                    .is_some_and(|x| ["obj", "off", "ply"].contains(&&*x.to_string_lossy()))
            })
            .collect();
        m.sort();
        m
    } else {
        Vec::new()
    };
    let shape = |name: &str, line: usize| -> Result<PathBuf, BatchError> {
        let found = meshes
            .iter()
            .find(|p| p.file_stem().is_some_and(|s| s == name));
        found.cloned().ok_or_else(|| {
            list_error(
                &list,
                format!(
                    "line {line}: no shapes/{name}.obj, .off or .ply in {}",
                    base.display()
                ),
            )
        })
    };
    let mut pairs = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let l = raw.split('#').next().unwrap_or("").trim();
        if l.is_empty() {
            continue;
        }
        let t: Vec<&str> = l.split_whitespace().collect();
        let inputs = if dataset {
            if t.len() != 2 {
                return Err(list_error(
                    &list,
                    format!(
                        "line {line}: two shape names were expected, got {}",
                        t.len()
                    ),
                ));
            }
            let mut inputs = PairInputs::new(shape(t[0], line)?, shape(t[1], line)?);
            let gt = |n: &str| base.join("corres").join(format!("{n}.vts"));
            if gt(t[0]).is_file() && gt(t[1]).is_file() {
                inputs.gt = Some((gt(t[0]), gt(t[1])));
            }
            inputs
        } else {
            if t.len() != 2 && t.len() != 4 {
                return Err(list_error(
                    &list,
                    format!(
                        "line {line}: `A B` or `A B GT_A GT_B` was expected, got {} fields",
                        t.len()
                    ),
                ));
            }
            let p = |s: &str| base.join(s);
            let mut inputs = PairInputs::new(p(t[0]), p(t[1]));
            if t.len() == 4 {
                inputs.gt = Some((p(t[2]), p(t[3])));
            }
            inputs
        };
        let mut files = vec![inputs.a.clone(), inputs.b.clone()];
        if let Some((ga, gb)) = &inputs.gt {
            files.extend([ga.clone(), gb.clone()]);
        }
        if let Some(missing) = files.iter().find(|f| !f.is_file()) {
            return Err(list_error(
                &list,
                format!("line {line}: {} does not exist", missing.display()),
            ));
        }
        let name = format!(
            "{:03}-{}-{}",
            pairs.len() + 1,
            safe(&stem(&inputs.a)),
            safe(&stem(&inputs.b))
        );
        pairs.push(BatchPair { name, inputs });
    }
    if pairs.is_empty() {
        return Err(list_error(&list, "no pairs in the list"));
    }
    Ok(pairs)
}

/// A name safe as one folder name everywhere: letters, digits, `-`, `_`, `.`; at most 60 bytes.
fn safe(s: &str) -> String {
    let t: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    t.chars().take(60).collect()
}

/// How a batch runs.
#[derive(Clone, Debug)]
pub struct BatchOptions {
    /// Pairs run at once (each with its share of the cores for ONNX Runtime).
    pub jobs: usize,
    /// The shared stage cache under OUT/cache (`false`: every stage computed).
    pub cache: bool,
}

impl Default for BatchOptions {
    fn default() -> Self {
        BatchOptions {
            jobs: 1,
            cache: true,
        }
    }
}

/// How a pair of the batch ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Mapped by this run.
    Mapped,
    /// Finished by an earlier run (its report.json read back).
    Done,
    Failed,
    /// Not run yet (`collect` of a batch a scheduler is still running).
    Pending,
}

/// One row of the batch table.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BatchRow {
    pub index: usize,
    pub name: String,
    pub a: String,
    pub b: String,
    /// The pair's folder, relative to the batch's.
    pub dir: String,
    pub status: Status,
    /// The error of a failed pair, as `semmap A B` would print it.
    pub error: Option<String>,
    pub confidence: Option<f64>,
    pub inv_percent: Option<f64>,
    pub bij: Option<f64>,
    pub fuzzy_matches: Option<u64>,
    pub kept_matches: Option<u64>,
    /// Acc (×100/√area) against the ground truth, when given.
    pub acc_mean: Option<f64>,
    pub acc_median: Option<f64>,
    /// Per-stage seconds of the pair (report.json's `seconds`) and the whole.
    pub seconds: BTreeMap<String, f64>,
    pub seconds_total: Option<f64>,
    pub warnings: usize,
}

/// What a batch reports as it goes.
pub enum BatchEvent<'a> {
    /// A pair starts (`index` from 1 of `total`).
    Start {
        index: usize,
        total: usize,
        name: &'a str,
    },
    /// A pair ended: its row.
    Finish { row: &'a BatchRow },
}

/// The row of a finished pair folder, from its report.json.
fn row_of(
    index: usize,
    p: &BatchPair,
    dir: &str,
    report: &serde_json::Value,
    status: Status,
) -> BatchRow {
    let f = |v: &serde_json::Value| v.as_f64();
    let seconds = report["seconds"]
        .as_object()
        .map(|m| {
            m.iter()
                .filter_map(|(k, v)| v.as_f64().map(|x| (k.clone(), x)))
                .collect()
        })
        .unwrap_or_default();
    BatchRow {
        index,
        name: p.name.clone(),
        a: p.inputs.a.display().to_string(),
        b: p.inputs.b.display().to_string(),
        dir: dir.to_string(),
        status,
        error: None,
        confidence: f(&report["confidence"]),
        inv_percent: f(&report["metrics"]["inv_percent"]),
        bij: f(&report["metrics"]["bij"]),
        fuzzy_matches: report["fuzzy_matches"].as_u64(),
        kept_matches: report["kept_matches"].as_u64(),
        acc_mean: f(&report["metrics"]["acc_x100"]["mean"]),
        acc_median: f(&report["metrics"]["acc_x100"]["median"]),
        seconds,
        seconds_total: f(&report["seconds_total"]),
        warnings: report["warnings"].as_array().map_or(0, Vec::len),
    }
}

/// report.json of a finished pair folder, if it has one that parses.
fn finished(dir: &Path) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(dir.join("report.json")).ok()?;
    serde_json::from_str(&text).ok()
}

/// A row with nothing but the pair and its status (a failure's error, a pending pair).
fn bare_row(index: usize, p: &BatchPair, status: Status, error: Option<String>) -> BatchRow {
    BatchRow {
        index,
        name: p.name.clone(),
        a: p.inputs.a.display().to_string(),
        b: p.inputs.b.display().to_string(),
        dir: p.name.clone(),
        status,
        error,
        confidence: None,
        inv_percent: None,
        bij: None,
        fuzzy_matches: None,
        kept_matches: None,
        acc_mean: None,
        acc_median: None,
        seconds: BTreeMap::new(),
        seconds_total: None,
        warnings: 0,
    }
}

/// Where a failed pair's error is kept (so that `collect` finds it after a scheduler ran it).
const ERROR_FILE: &str = "error.txt";

/// The shapes whose per-shape stages a batch keeps for its other pairs: every file that is A in
/// more than one pair (a template mapped onto scans, a dataset's shape in several pairs). Its
/// renders and ViT descriptors for the matching views depend on it alone (given its up axis and
/// the field of view); B's are turned by the heading found against A, so they are not shared.
pub fn shared_shapes(pairs: &[BatchPair]) -> Vec<PathBuf> {
    let mut count: BTreeMap<PathBuf, usize> = BTreeMap::new();
    for p in pairs {
        *count.entry(absolute(&p.inputs.a)).or_default() += 1;
    }
    count
        .into_iter()
        .filter(|(_, n)| *n > 1)
        .map(|(p, _)| p)
        .collect()
}

/// The pairs (1-based indices) that compute a shared shape's stages first — the first pair of
/// each shape in [`shared_shapes`] — and the rest, which reuse them: the two job arrays of
/// `--slurm`, the second waiting for the first.
pub fn leaders(pairs: &[BatchPair]) -> (Vec<usize>, Vec<usize>) {
    let shared = shared_shapes(pairs);
    let mut seen = std::collections::HashSet::new();
    let (mut first, mut rest) = (Vec::new(), Vec::new());
    for (i, p) in pairs.iter().enumerate() {
        let a = absolute(&p.inputs.a);
        if shared.contains(&a) && seen.insert(a) {
            first.push(i + 1);
        } else {
            rest.push(i + 1);
        }
    }
    (first, rest)
}

/// Pair `index` (from 1) of a batch into `out/<name>/`: skipped when finished, else mapped; a
/// failure's error is written to `<name>/error.txt` (removed again once the pair maps).
pub fn run_pair(
    index: usize,
    p: &BatchPair,
    out: &Path,
    settings_for: &(dyn Fn(&PairInputs) -> Result<PairSettings, PairError> + Sync),
    cache: &StageCache,
    threads: usize,
) -> BatchRow {
    let dir = out.join(&p.name);
    if let Some(rep) = finished(&dir) {
        return row_of(index, p, &p.name, &rep, Status::Done);
    }
    match map_one(p, &dir, settings_for, cache, threads) {
        Ok(rep) => {
            let _ = std::fs::remove_file(dir.join(ERROR_FILE));
            row_of(index, p, &p.name, &rep, Status::Mapped)
        }
        Err(e) => {
            let msg = e.to_string();
            // Best effort: the row carries the error either way.
            if std::fs::create_dir_all(&dir).is_ok() {
                let _ = crate::mesh::write_atomic(&dir.join(ERROR_FILE), msg.as_bytes());
            }
            bare_row(index, p, Status::Failed, Some(msg))
        }
    }
}

/// The rows of a batch as its folders stand (after a scheduler ran it): finished pairs from their
/// report.json, failed ones from their error.txt, the rest pending.
pub fn collect(pairs: &[BatchPair], out: &Path) -> Vec<BatchRow> {
    pairs
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let dir = out.join(&p.name);
            match (
                finished(&dir),
                std::fs::read_to_string(dir.join(ERROR_FILE)),
            ) {
                (Some(rep), _) => row_of(i + 1, p, &p.name, &rep, Status::Done),
                (None, Ok(e)) => bare_row(i + 1, p, Status::Failed, Some(e)),
                (None, Err(_)) => bare_row(i + 1, p, Status::Pending, None),
            }
        })
        .collect()
}

/// Map every pair into `out/<name>/` (skipping finished ones), `jobs` at a time; a pair that fails
/// is a row with its error, and the others go on. `settings_for` gives each pair's settings (the
/// orientation policy depends on the files). The rows come back in list order.
pub fn run(
    pairs: &[BatchPair],
    out: &Path,
    settings_for: &(dyn Fn(&PairInputs) -> Result<PairSettings, PairError> + Sync),
    o: &BatchOptions,
    progress: &(dyn Fn(BatchEvent) + Sync),
) -> Result<Vec<BatchRow>, BatchError> {
    std::fs::create_dir_all(out)
        .map_err(|e| list_error(out, format!("cannot create the batch folder: {e}")))?;
    let cache = StageCache::new(out, o.cache).share(shared_shapes(pairs));
    let next = AtomicUsize::new(0);
    let rows: Mutex<Vec<Option<BatchRow>>> = Mutex::new(vec![None; pairs.len()]);
    let jobs = o.jobs.clamp(1, pairs.len().max(1));
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let work = || loop {
        let i = next.fetch_add(1, Ordering::SeqCst);
        let Some(p) = pairs.get(i) else { break };
        progress(BatchEvent::Start {
            index: i + 1,
            total: pairs.len(),
            name: &p.name,
        });
        let row = run_pair(i + 1, p, out, settings_for, &cache, (cores / jobs).max(1));
        progress(BatchEvent::Finish { row: &row });
        if let Ok(mut r) = rows.lock() {
            r[i] = Some(row);
        }
    };
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(work);
        }
    });
    let rows = rows.into_inner().unwrap_or_default();
    Ok(rows.into_iter().flatten().collect())
}

/// One pair: the pipeline, its outputs, and its report.json read back.
fn map_one(
    p: &BatchPair,
    dir: &Path,
    settings_for: &(dyn Fn(&PairInputs) -> Result<PairSettings, PairError> + Sync),
    cache: &StageCache,
    threads: usize,
) -> Result<serde_json::Value, PairError> {
    let mut s = settings_for(&p.inputs)?;
    if s.threads == 0 {
        s.threads = threads;
    }
    let mut map = pair::run(&p.inputs, &s, cache, &mut |_| {})?;
    map.write(dir)?;
    Ok(serde_json::to_value(&map.report)?)
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// batch.csv, batch.json, overview.png and index.html in `out`, from the rows of [`run`].
pub fn write_summary(out: &Path, rows: &[BatchRow]) -> Result<(), BatchError> {
    use std::fmt::Write as _;
    crate::mesh::write_atomic(
        &out.join("batch.json"),
        serde_json::to_string_pretty(rows)?.as_bytes(),
    )?;
    let opt = |x: Option<f64>, d: usize| x.map_or(String::new(), |v| format!("{v:.d$}"));
    let mut csv = String::from(
        "index,name,a,b,status,error,confidence,inv_percent,bij,fuzzy_matches,kept_matches,acc_mean,acc_median,seconds_total",
    );
    for s in crate::pair::report::STAGE_SECONDS {
        let _ = write!(csv, ",seconds_{s}");
    }
    csv.push('\n');
    for r in rows {
        let _ = write!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.index,
            csv_field(&r.name),
            csv_field(&r.a),
            csv_field(&r.b),
            serde_json::to_value(r.status)?.as_str().unwrap_or(""),
            csv_field(r.error.as_deref().unwrap_or("")),
            opt(r.confidence, 4),
            opt(r.inv_percent, 4),
            opt(r.bij, 6),
            r.fuzzy_matches.map_or(String::new(), |x| x.to_string()),
            r.kept_matches.map_or(String::new(), |x| x.to_string()),
            opt(r.acc_mean, 3),
            opt(r.acc_median, 3),
            opt(r.seconds_total, 2),
        );
        for s in crate::pair::report::STAGE_SECONDS {
            let _ = write!(csv, ",{}", opt(r.seconds.get(s).copied(), 2));
        }
        csv.push('\n');
    }
    crate::mesh::write_atomic(&out.join("batch.csv"), csv.as_bytes())?;
    let png = overview_png(out, rows)?;
    crate::mesh::write_atomic(&out.join("overview.png"), &png)?;
    crate::mesh::write_atomic(&out.join("index.html"), index_html(rows).as_bytes())?;
    Ok(())
}

/// Under this confidence a pair is flagged (as `semmap A B` warns).
fn flagged(r: &BatchRow) -> bool {
    r.status == Status::Failed
        || r.confidence
            .is_some_and(|c| c < crate::pair::report::LOW_CONFIDENCE)
}

/// Every pair's summary picture, small, in a grid, under a line with its number, name,
/// confidence and Acc; a failed pair is a grey cell with its error; flagged pairs in red.
fn overview_png(out: &Path, rows: &[BatchRow]) -> Result<Vec<u8>, BatchError> {
    const CELL_W: u32 = 384;
    const CELL_H: u32 = 200;
    const LABEL: u32 = 22;
    let cols = rows.len().clamp(1, 4) as u32;
    let nrows = (rows.len() as u32).div_ceil(cols).max(1);
    let mut img = image::RgbImage::from_pixel(
        cols * CELL_W,
        nrows * (CELL_H + LABEL),
        image::Rgb([255, 255, 255]),
    );
    for (k, r) in rows.iter().enumerate() {
        let (x0, y0) = (
            (k as u32 % cols) * CELL_W,
            (k as u32 / cols) * (CELL_H + LABEL),
        );
        let red = flagged(r);
        let label = match r.status {
            Status::Failed => format!("{} failed", r.index),
            Status::Pending => format!("{} pending", r.index),
            _ => format!(
                "{} conf {}{}",
                r.index,
                opt_fmt(r.confidence, 2),
                r.acc_mean.map_or(String::new(), |a| format!(" Acc {a:.1}"))
            ),
        };
        crate::picture::text_small(
            &mut img,
            x0 + 4,
            y0 + 3,
            &label,
            if red { [200, 0, 0] } else { [20, 20, 20] },
        );
        let pic = out.join(&r.dir).join("summary.png");
        match (r.status, image::open(&pic)) {
            (Status::Failed, _) | (_, Err(_)) => {
                for y in y0 + LABEL..y0 + LABEL + CELL_H - 4 {
                    for x in x0 + 2..x0 + CELL_W - 2 {
                        img.put_pixel(x, y, image::Rgb([225, 225, 225]));
                    }
                }
                let msg = r.error.as_deref().unwrap_or(match r.status {
                    Status::Pending => "not run yet",
                    _ => "no summary.png",
                });
                for (i, chunk) in msg
                    .chars()
                    .collect::<Vec<_>>()
                    .chunks(44)
                    .take(8)
                    .enumerate()
                {
                    let line: String = chunk.iter().collect();
                    crate::picture::text_small(
                        &mut img,
                        x0 + 6,
                        y0 + LABEL + 6 + i as u32 * 12,
                        &line,
                        [120, 0, 0],
                    );
                }
            }
            (_, Ok(p)) => {
                // The two shapes' rows of the summary, without its text strip.
                let p = p.to_rgb8();
                let (w, h) = p.dimensions();
                let top = image::imageops::crop_imm(&p, 0, 0, w, (w / 2).min(h)).to_image();
                let small = image::imageops::resize(
                    &top,
                    CELL_W - 4,
                    CELL_H - 4,
                    image::imageops::FilterType::Triangle,
                );
                image::imageops::overlay(&mut img, &small, (x0 + 2) as i64, (y0 + LABEL) as i64);
            }
        }
    }
    let mut png = Vec::new();
    image::DynamicImage::ImageRgb8(img)
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)?;
    Ok(png)
}

fn opt_fmt(x: Option<f64>, d: usize) -> String {
    x.map_or("-".to_string(), |v| format!("{v:.d$}"))
}

/// The batch's index page: one row per pair linking its report page and summary picture.
fn index_html(rows: &[BatchRow]) -> String {
    use std::fmt::Write as _;
    let mapped = rows
        .iter()
        .filter(|r| matches!(r.status, Status::Mapped | Status::Done))
        .count();
    let failed = rows.iter().filter(|r| r.status == Status::Failed).count();
    let accs: Vec<f64> = rows.iter().filter_map(|r| r.acc_mean).collect();
    let mut s = String::from(
        r#"<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>semmap batch</title>
<style>body{font:13px system-ui,sans-serif;margin:12px;background:#f4f4f2}table{border-collapse:collapse;background:#fff}
td,th{border:1px solid #ccc;padding:3px 6px;text-align:left;vertical-align:top}.flag{color:#b00}img{width:320px;display:block}</style>
</head><body>"#,
    );
    let _ = write!(
        s,
        "<h1>semmap batch: {} pairs, {} mapped, {} failed, {} pending</h1>",
        rows.len(),
        mapped,
        failed,
        rows.len() - mapped - failed
    );
    if !accs.is_empty() {
        let _ = write!(
            s,
            "<p>Acc (×100/√area), mean of pair means: {:.2} over {} pairs with ground truth.</p>",
            accs.iter().sum::<f64>() / accs.len() as f64,
            accs.len()
        );
    }
    s.push_str("<p>Red: failed, or confidence under 0.5 (the map is likely wrong). Each report page opens offline.</p>");
    s.push_str("<table><tr><th>#</th><th>pair</th><th>status</th><th>confidence</th><th>Inv %</th><th>Bij</th><th>Acc</th><th>seconds</th><th>summary</th></tr>");
    for r in rows {
        let dir = html_escape(&r.dir);
        let _ = write!(
            s,
            "<tr{}><td>{}</td><td>{}<br>{} → {}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>",
            if flagged(r) { " class=\"flag\"" } else { "" },
            r.index,
            if !matches!(r.status, Status::Mapped | Status::Done) {
                html_escape(&r.name)
            } else {
                format!("<a href=\"{dir}/report.html\">{}</a>", html_escape(&r.name))
            },
            html_escape(&r.a),
            html_escape(&r.b),
            match r.status {
                Status::Mapped => "mapped".to_string(),
                Status::Done => "done earlier".to_string(),
                Status::Failed => format!("failed: {}", html_escape(r.error.as_deref().unwrap_or(""))),
                Status::Pending => "pending".to_string(),
            },
            opt_fmt(r.confidence, 2),
            opt_fmt(r.inv_percent, 2),
            opt_fmt(r.bij, 4),
            opt_fmt(r.acc_mean, 2),
            opt_fmt(r.seconds_total, 0),
        );
        if matches!(r.status, Status::Mapped | Status::Done) {
            let _ = write!(
                s,
                "<a href=\"{dir}/report.html\"><img src=\"{dir}/summary.png\" alt=\"summary of {dir}\"></a>"
            );
        }
        s.push_str("</td></tr>");
    }
    s.push_str("</table></body></html>\n");
    s
}

/// How `semmap batch --slurm` asks for its job array.
#[derive(Clone, Debug, Default)]
pub struct SlurmOptions {
    pub partition: Option<String>,
    /// Time limit of one task (Slurm's format, e.g. `30:00`).
    pub time: Option<String>,
    /// CPUs of one task (each task maps one pair with that many threads).
    pub cpus: usize,
}

/// A word as one POSIX shell word (single quotes).
fn sh_quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:+,@%".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// The pair list a job array runs from: every pair with absolute paths (ground truth too), one a
/// line, so that every task (and `collect`) reads the same pairs under the same names.
pub fn resolved_list(pairs: &[BatchPair]) -> Result<String, BatchError> {
    let abs = |p: &Path| -> Result<String, BatchError> {
        let a = std::path::absolute(p)
            .map_err(|e| list_error(p, format!("cannot make the path absolute: {e}")))?;
        let s = a.to_string_lossy().to_string();
        if s.contains(char::is_whitespace) || s.contains('#') {
            return Err(list_error(
                p,
                "a path with white space or `#` cannot go in a pair list",
            ));
        }
        Ok(s)
    };
    let mut text =
        String::from("# written by semmap batch --slurm: the pairs of the batch, absolute paths\n");
    for p in pairs {
        let mut l = format!("{} {}", abs(&p.inputs.a)?, abs(&p.inputs.b)?);
        if let Some((ga, gb)) = &p.inputs.gt {
            l.push_str(&format!(" {} {}", abs(ga)?, abs(gb)?));
        }
        text.push_str(&l);
        text.push('\n');
    }
    Ok(text)
}

/// A job-array script: task i (1-based, Slurm's `SLURM_ARRAY_TASK_ID`) runs pair number line i of
/// `indices` as `EXE batch LIST --only N --out OUT --threads CPUS ARGS…`, with its log in
/// OUT/slurm/.
pub fn slurm_script(
    exe: &Path,
    list: &Path,
    out: &Path,
    args: &[String],
    (indices, n): (&Path, usize),
    o: &SlurmOptions,
) -> String {
    let q = |p: &Path| sh_quote(&p.to_string_lossy());
    let mut s = String::from("#!/bin/bash\n# written by semmap batch --slurm\n");
    s.push_str("#SBATCH --job-name=semmap-batch\n");
    s.push_str(&format!("#SBATCH --array=1-{n}\n"));
    s.push_str(&format!("#SBATCH --cpus-per-task={}\n", o.cpus.max(1)));
    s.push_str(&format!(
        "#SBATCH --output={}\n",
        q(&out.join("slurm").join("task-%A_%a.log"))
    ));
    if let Some(p) = &o.partition {
        s.push_str(&format!("#SBATCH --partition={}\n", sh_quote(p)));
    }
    if let Some(t) = &o.time {
        s.push_str(&format!("#SBATCH --time={}\n", sh_quote(t)));
    }
    s.push_str("set -euo pipefail\n");
    s.push_str(&format!(
        "pair=$(sed -n \"${{SLURM_ARRAY_TASK_ID}}p\" {})\n",
        q(indices)
    ));
    let rest: Vec<String> = args.iter().map(|a| sh_quote(a)).collect();
    s.push_str(&format!(
        "exec {} batch {} --only \"$pair\" --out {} --threads {} --quiet {}\n",
        q(exe),
        q(list),
        q(out),
        o.cpus.max(1),
        rest.join(" ")
    ));
    s
}

/// Write OUT/slurm/pairs.txt and the job scripts and submit them with `sbatch` (`wait`: until
/// every task has ended, as `sbatch --wait`). Where shapes are shared ([`leaders`]), the first pair
/// of each is an array of its own (OUT/slurm/first.sh), and the other pairs (OUT/slurm/job.sh)
/// wait for it, so that they read the shared shapes' stages instead of computing them all at once.
/// Returns the job id of the array that ends last.
pub fn submit_slurm(
    pairs: &[BatchPair],
    exe: &Path,
    out: &Path,
    args: &[String],
    o: &SlurmOptions,
    wait: bool,
) -> Result<String, BatchError> {
    let dir = out.join("slurm");
    std::fs::create_dir_all(&dir)
        .map_err(|e| list_error(&dir, format!("cannot create the folder: {e}")))?;
    let out_abs = std::path::absolute(out)
        .map_err(|e| list_error(out, format!("cannot make the path absolute: {e}")))?;
    let list = out_abs.join("slurm").join("pairs.txt");
    crate::mesh::write_atomic(&list, resolved_list(pairs)?.as_bytes())?;
    let (first, rest) = leaders(pairs);
    let mut after: Option<String> = None;
    let mut id = String::new();
    for (name, idx) in [("first", first), ("job", rest)] {
        if idx.is_empty() {
            continue;
        }
        let indices = out_abs.join("slurm").join(format!("{name}.txt"));
        let text: String = idx.iter().map(|i| format!("{i}\n")).collect();
        crate::mesh::write_atomic(&indices, text.as_bytes())?;
        let script = dir.join(format!("{name}.sh"));
        crate::mesh::write_atomic(
            &script,
            slurm_script(exe, &list, &out_abs, args, (&indices, idx.len()), o).as_bytes(),
        )?;
        let last = name == "job";
        id = sbatch(&script, after.as_deref(), wait && last)?;
        after = Some(id.clone());
    }
    Ok(id)
}

/// `sbatch --parsable SCRIPT` (after job `after` has ended, where given); its job id.
fn sbatch(script: &Path, after: Option<&str>, wait: bool) -> Result<String, BatchError> {
    let mut cmd = std::process::Command::new("sbatch");
    cmd.arg("--parsable");
    if let Some(a) = after {
        cmd.arg(format!("--dependency=afterany:{a}"));
    }
    if wait {
        cmd.arg("--wait");
    }
    let r = cmd.arg(script).output().map_err(|e| {
        list_error(
            script,
            format!("cannot run sbatch ({e}): is Slurm installed here? (scripts/slurm_local.sh starts a single-node one)"),
        )
    })?;
    let id = String::from_utf8_lossy(&r.stdout)
        .trim()
        .split(';')
        .next()
        .unwrap_or("")
        .to_string();
    if !r.status.success() && (id.is_empty() || !wait) {
        return Err(list_error(
            script,
            format!(
                "sbatch failed: {}",
                String::from_utf8_lossy(&r.stderr).trim()
            ),
        ));
    }
    Ok(id)
}
