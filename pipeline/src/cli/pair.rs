//! `semmap A B`: the arguments turned into [`semmap::pair::PairSettings`], the library's pipeline
//! run with progress bars, the outputs written, one summary line.

use std::process::ExitCode;

use anyhow::{bail, Result};
use semmap::pair::{self, Event, Level, PairInputs, PairSettings, Stage};

use super::*;

/// The pipeline's settings from the command line's options.
pub(crate) fn pair_settings(p: &PairArgs, inputs: &PairInputs) -> Result<PairSettings> {
    let (cones, layout) = p.cut.settings();
    Ok(PairSettings {
        cones,
        layout,
        distil: semmap_models::distil::DistilSettings {
            iterations: p.iterations,
            seed: p.seed,
            w_dirichlet: p.distortion.unwrap_or(0.0),
            distortion_energy: p.distortion_energy.energy(),
            ..Default::default()
        },
        neural_b: p.surface.settings()?,
        refine: p.refine.settings(p.seed),
        repair: p.repair.pair(),
        max_faces: (p.max_faces > 0).then_some(p.max_faces),
        untangle: (!p.no_untangle).then(semmap::untangle::UntangleSettings::default),
        landmarks_only: p.no_vit,
        ..matching_part(&p.matching, &inputs.a, &inputs.b)?
    })
}

/// The matching stage's part of the settings (model, up axes, renders and views, threads) from the
/// matching options, the rest as [`PairSettings::for_files`] has it; `semmap matches` runs on these.
pub(crate) fn matching_part(
    o: &MatchOpts,
    a: &std::path::Path,
    b: &std::path::Path,
) -> Result<PairSettings> {
    Ok(PairSettings {
        model: o.model.clone(),
        model_spec: o.model_spec.clone(),
        match_output: o.match_output.clone(),
        match_model: o.match_model.clone(),
        up: up_choice(o, a, b),
        matching: match_settings(o)?,
        threads: o.threads,
        ..PairSettings::for_files(a, b)
    })
}

/// Set the global thread pools (0: all cores) once, before any work.
pub(crate) fn set_threads(threads: usize) {
    if threads > 0 {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build_global()
            .ok();
    }
    semmap_models::set_threads(threads);
}

/// Progress bars for the pipeline's events (hidden when quiet), and its messages on stderr.
pub(crate) struct Bars {
    quiet: bool,
    bar: Option<indicatif::ProgressBar>,
}

impl Bars {
    pub(crate) fn new(quiet: bool) -> Self {
        Bars { quiet, bar: None }
    }

    pub(crate) fn event(&mut self, e: Event) {
        match e {
            Event::Start { stage, steps } if steps > 0 => {
                let (template, msg) = match stage {
                    Stage::Matches => (
                        "{msg} {bar:40} {pos}/{len} view pairs  {elapsed} (eta {eta})".to_string(),
                        "orienting, then matching",
                    ),
                    Stage::SurfaceB => (step_template("B's neural surface"), ""),
                    Stage::Refine => (step_template("refine"), ""),
                    _ => (step_template("map"), ""),
                };
                let bar = progress_bar(self.quiet, steps, &template);
                bar.set_message(msg);
                self.bar = Some(bar);
            }
            Event::Step { stage, done, loss } => {
                if let Some(bar) = &self.bar {
                    bar.set_position(done as u64);
                    match loss {
                        Some(l) => bar.set_message(format!("{l:.3e}")),
                        None if stage == Stage::Matches => bar.set_message("matching"),
                        None => {}
                    }
                }
            }
            Event::Finish { .. } => {
                if let Some(bar) = self.bar.take() {
                    bar.finish_and_clear();
                }
            }
            Event::Message { level, text } => match level {
                Level::Info if self.quiet => {}
                Level::Info => eprintln!("{text}"),
                Level::Note => eprintln!("note: {text}"),
                Level::Warning => eprintln!("warning: {text}"),
            },
            Event::Start { stage, .. } => {
                // A stage without steps: a spinner saying what runs.
                let what = match stage {
                    Stage::Load => "loading and checking both meshes",
                    Stage::Decimate => "decimating the large mesh(es) for the stages",
                    Stage::Cones => "picking cones",
                    Stage::Layouts => "cutting both shapes and laying them out on the square",
                    Stage::Tables => "the tables at every vertex of the large mesh(es)",
                    _ => "working",
                };
                let bar = if self.quiet {
                    indicatif::ProgressBar::hidden()
                } else {
                    indicatif::ProgressBar::new_spinner()
                };
                bar.set_style(
                    indicatif::ProgressStyle::with_template("{spinner} {msg} {elapsed}")
                        .expect("template"),
                );
                bar.set_message(what);
                bar.enable_steady_tick(std::time::Duration::from_millis(200));
                self.bar = Some(bar);
            }
        }
    }
}

/// `semmap A B`: every stage, inputs checked first, outputs written only at the end (atomically).
pub(crate) fn pair_cmd(p: &PairArgs) -> Result<ExitCode> {
    let (Some(a), Some(b)) = (&p.a, &p.b) else {
        bail!("semmap A B: two mesh files are needed");
    };
    let mut inputs = PairInputs::new(a, b);
    inputs.gt = match (&p.matching.gt_a, &p.matching.gt_b) {
        (Some(ga), Some(gb)) => Some((ga.clone(), gb.clone())),
        (None, None) => None,
        _ => bail!("--gt-a and --gt-b go together"),
    };
    inputs.landmarks = p.landmarks.clone();
    let settings = pair_settings(p, &inputs)?;
    set_threads(p.matching.threads);
    p.surface.apply_device()?;
    let cache = semmap::cache::StageCache::new(&p.out, !p.no_cache);
    let mut bars = Bars::new(p.quiet);
    let mut map = pair::run(&inputs, &settings, &cache, &mut |e| bars.event(e))?;
    map.write(&p.out)?;
    println!("{}", summary_line(&map, &p.out));
    Ok(ExitCode::SUCCESS)
}

/// `semmap register SCAN TEMPLATE`: the pair command with the scan repaired as a scan.
pub(crate) fn register_cmd(p: &PairArgs, smooth: usize) -> Result<ExitCode> {
    let (Some(scan), Some(template)) = (&p.a, &p.b) else {
        bail!("semmap register SCAN TEMPLATE: two mesh files are needed");
    };
    if p.matching.gt_a.is_some() || p.matching.gt_b.is_some() {
        bail!("semmap register takes no ground truth; score the tables with `semmap eval`");
    }
    let mut s = semmap::register::RegisterSettings::for_files(scan, template);
    let mut inputs = PairInputs::new(scan, template);
    inputs.landmarks = p.landmarks.clone();
    let given = pair_settings(p, &inputs)?;
    s.pair = PairSettings {
        repair: if p.repair.no_repair {
            [None, None]
        } else {
            s.pair.repair.clone()
        },
        ..given
    };
    s.pair.matching.smooth = [smooth, 0];
    set_threads(p.matching.threads);
    p.surface.apply_device()?;
    let cache = semmap::cache::StageCache::new(&p.out, !p.no_cache);
    let mut bars = Bars::new(p.quiet);
    let mut map = semmap::register::run(scan, template, &s, &cache, &mut |e| bars.event(e))?;
    semmap::register::write(&mut map, &p.out)?;
    let real = map.repaired[0].kept.iter().filter(|&&k| k).count();
    let in_holes = map.tables.b_to_a_in_hole.iter().filter(|&&h| h).count();
    println!(
        "{}; scan vertices real {real} of {}, template vertices mapped into filled holes {in_holes}",
        summary_line(&map, &p.out),
        map.repaired[0].kept.len()
    );
    Ok(ExitCode::SUCCESS)
}

/// The one line `semmap A B` and `semmap register` end with.
fn summary_line(map: &pair::PairMap, out: &std::path::Path) -> String {
    let (r, rep) = (&map.map, &map.report);
    format!(
        "{} → {}: {}{}{} fuzzy matches, {} kept; confidence {:.2}{}; Inv {:.2}% (continuous {:.2}%); Bij {:.4}{}{}; {:.0} s (matches {:.0} s, map {:.0} s{}); wrote {} (open report.html there to look)",
        map.inputs.a.display(),
        map.inputs.b.display(),
        map.matches.orientation.as_ref().map_or(String::new(), |o| format!("up A {} / B {}, B turned {:.0}°; ", o.up_a, o.up_b, o.alignment.degrees)),
        rep.landmarks.as_ref().map_or(String::new(), |l| format!(
            "{} landmarks{}, held to {:.1} mean / {:.1} max (×100/√area); ",
            l.count,
            if l.oriented { " (B turned by them)" } else { "" },
            l.error_x100_mean,
            l.error_x100_max
        )),
        map.matches.matches.len(),
        rep.kept_matches,
        rep.confidence,
        if rep.confidence < semmap::pair::report::LOW_CONFIDENCE {
            " (likely wrong: see the warning)"
        } else {
            ""
        },
        r.inv_percent,
        r.inv_jacobian_percent,
        r.bij,
        rep.metrics.acc_x100.as_ref().map_or(String::new(), |x| format!("; Acc mean {:.1} (×100/√area)", x.mean)),
        rep.refine.as_ref().and_then(|f| f.before.acc_x100.as_ref()).map_or(String::new(), |x| format!(", {:.1} before refinement", x.mean)),
        rep.seconds_total,
        rep.secs("matches"),
        rep.secs("map"),
        if rep.refine.is_some() { format!(", refine {:.0} s", rep.secs("refine")) } else { String::new() },
        out.display()
    )
}

/// `semmap batch`'s own arguments (the pair options are a [`PairArgs`]).
pub(crate) struct BatchArgs {
    pub(crate) list: Option<std::path::PathBuf>,
    pub(crate) jobs: usize,
    pub(crate) only: Option<usize>,
    pub(crate) slurm: Option<semmap::batch::SlurmOptions>,
    pub(crate) wait: bool,
    pub(crate) collect: Option<std::path::PathBuf>,
    /// The pair options as given, for the Slurm tasks ([`pair_options_given`]).
    pub(crate) pair_options: Vec<String>,
}

/// The pair options given on a `semmap batch` command line (`batch`, the batch subcommand's
/// matches), as arguments for `semmap batch LIST --only N` (what a Slurm task is given): every
/// option of [`PairArgs`] whose value came from the command line, as clap parsed it, but the ones
/// the task sets itself (`--out`, `--threads`, `--quiet`) and the positional A and B. One value is
/// written `--name=value`, so a value that starts with `-` (`--up=-y`) stays a value; several
/// joined by the option's delimiter where it has one.
pub(crate) fn pair_options_given(batch: &clap::ArgMatches) -> Vec<String> {
    use clap::{parser::ValueSource, ArgAction, Args};
    let own = ["out", "threads", "quiet"];
    let mut cmd = PairArgs::augment_args(clap::Command::new("pair"));
    cmd.build();
    let mut out = Vec::new();
    for arg in cmd.get_arguments() {
        let id = arg.get_id().as_str();
        if arg.is_positional()
            || own.contains(&id)
            || batch.value_source(id) != Some(ValueSource::CommandLine)
        {
            continue;
        }
        let name = match (arg.get_long(), arg.get_short()) {
            (Some(l), _) => format!("--{l}"),
            (None, Some(c)) => format!("-{c}"),
            (None, None) => continue,
        };
        match arg.get_action() {
            ArgAction::Count => {
                out.extend(std::iter::repeat_n(name, usize::from(batch.get_count(id))))
            }
            a if !a.takes_values() => out.push(name),
            _ => {
                for occurrence in batch.get_raw_occurrences(id).into_iter().flatten() {
                    let values: Vec<String> = occurrence
                        .map(|v| v.to_string_lossy().into_owned())
                        .collect();
                    match (values.as_slice(), arg.get_value_delimiter()) {
                        ([v], _) => out.push(format!("{name}={v}")),
                        (_, Some(d)) => out.push(format!("{name}={}", values.join(&d.to_string()))),
                        _ => {
                            out.push(name.clone());
                            out.extend(values);
                        }
                    }
                }
            }
        }
    }
    out
}

/// One line per pair of a batch.
fn batch_line(row: &semmap::batch::BatchRow) -> String {
    use semmap::batch::Status;
    match row.status {
        Status::Failed => format!(
            "{}: failed: {}",
            row.name,
            row.error.as_deref().unwrap_or("")
        ),
        Status::Pending => format!("{}: pending", row.name),
        s => format!(
            "{}: {}confidence {:.2}, Inv {:.2}%{}, {:.0} s",
            row.name,
            if s == Status::Done {
                "done earlier; "
            } else {
                ""
            },
            row.confidence.unwrap_or(f64::NAN),
            row.inv_percent.unwrap_or(f64::NAN),
            row.acc_mean
                .map_or(String::new(), |a| format!(", Acc {a:.1}")),
            row.seconds_total.unwrap_or(f64::NAN)
        ),
    }
}

/// The table, overview and index of `rows` in `out`, the closing line, and the exit code (1 when
/// a pair failed or is still pending).
fn batch_summary(out: &std::path::Path, rows: &[semmap::batch::BatchRow]) -> Result<ExitCode> {
    use semmap::batch::{self, Status};
    batch::write_summary(out, rows)?;
    let count = |s: Status| rows.iter().filter(|r| r.status == s).count();
    let (failed, pending) = (count(Status::Failed), count(Status::Pending));
    println!(
        "{} pairs: {} mapped, {} done earlier, {failed} failed{}; wrote {d}/batch.csv, {d}/batch.json, {d}/overview.png, {d}/index.html",
        rows.len(),
        count(Status::Mapped),
        count(Status::Done),
        if pending > 0 { format!(", {pending} pending") } else { String::new() },
        d = out.display()
    );
    Ok(if failed + pending > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// `semmap batch`: every pair of the list through the library's batch runner (one progress bar over
/// the pairs and a line per pair, then the table, the overview and the index page); `--only N`
/// one pair; `--slurm` a job array instead; `--collect DIR` the table of a batch as it stands.
pub(crate) fn batch_cmd(p: &PairArgs, b: BatchArgs) -> Result<ExitCode> {
    use semmap::batch::{self, BatchEvent, BatchOptions, Status};
    if let Some(dir) = &b.collect {
        let list = dir.join("slurm").join("pairs.txt");
        let pairs = if list.is_file() {
            batch::read_pairs(&list)?
        } else {
            bail!(
                "{}: no slurm/pairs.txt: --collect gathers a batch submitted with --slurm (a local batch writes its table itself)",
                dir.display()
            );
        };
        return batch_summary(dir, &batch::collect(&pairs, dir));
    }
    let Some(list) = &b.list else {
        bail!("semmap batch LIST: a pair list or a dataset folder is needed");
    };
    if let Some(extra) = &p.a {
        bail!(
            "semmap batch LIST: the pairs come from the list; {} is one argument too many",
            extra.display()
        );
    }
    if p.landmarks.is_some() || p.matching.gt_a.is_some() || p.matching.gt_b.is_some() {
        bail!("semmap batch: ground truth goes in the list (`A B GT_A GT_B`); --landmarks is per pair, not for a batch");
    }
    if b.jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    let pairs = batch::read_pairs(list)?;
    // Every pair's settings are checked before the first runs.
    for bp in &pairs {
        pair_settings(p, &bp.inputs)?;
    }
    if let Some(o) = &b.slurm {
        let exe = std::env::current_exe()?;
        let id = batch::submit_slurm(&pairs, &exe, &p.out, &b.pair_options, o, b.wait)?;
        println!(
            "submitted {} pairs as Slurm job array {id} (script {d}/slurm/job.sh, logs {d}/slurm/)",
            pairs.len(),
            d = p.out.display()
        );
        if !b.wait {
            println!(
                "when it has run: semmap batch --collect {}",
                p.out.display()
            );
            return Ok(ExitCode::SUCCESS);
        }
        let rows = batch::collect(&pairs, &p.out);
        for r in &rows {
            println!("{}", batch_line(r));
        }
        return batch_summary(&p.out, &rows);
    }
    set_threads(p.matching.threads);
    p.surface.apply_device()?;
    let settings_for = |i: &PairInputs| {
        pair_settings(p, i).map_err(|e| semmap::pair::PairError::Usage(e.to_string()))
    };
    if let Some(n) = b.only {
        let Some(bp) = pairs.get(n.wrapping_sub(1)) else {
            bail!(
                "--only {n}: {} has pairs 1 to {}",
                list.display(),
                pairs.len()
            );
        };
        std::fs::create_dir_all(&p.out)?;
        let cache =
            semmap::cache::StageCache::new(&p.out, !p.no_cache).share(batch::shared_shapes(&pairs));
        let row = batch::run_pair(n, bp, &p.out, &settings_for, &cache, 0);
        println!("{}", batch_line(&row));
        return Ok(if row.status == Status::Failed {
            ExitCode::from(1)
        } else {
            ExitCode::SUCCESS
        });
    }
    let bar = progress_bar(
        p.quiet,
        pairs.len(),
        "{msg} {bar:40} {pos}/{len} pairs  {elapsed} (eta {eta})",
    );
    let progress = |e: BatchEvent| match e {
        BatchEvent::Start { name, .. } => bar.set_message(name.to_string()),
        BatchEvent::Finish { row } => {
            bar.inc(1);
            if !p.quiet {
                // A bar that does not draw (stderr not a terminal) would swallow its println.
                if bar.is_hidden() {
                    eprintln!("{}", batch_line(row));
                } else {
                    bar.println(batch_line(row));
                }
            } else if row.status == Status::Failed {
                eprintln!("{}", batch_line(row));
            }
        }
    };
    let rows = batch::run(
        &pairs,
        &p.out,
        &settings_for,
        &BatchOptions {
            jobs: b.jobs,
            cache: !p.no_cache,
        },
        &progress,
    )?;
    bar.finish_and_clear();
    batch_summary(&p.out, &rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    fn forwarded(argv: &[&str]) -> Vec<String> {
        let m = Cli::command().try_get_matches_from(argv).expect("parses");
        pair_options_given(m.subcommand_matches("batch").expect("batch"))
    }

    /// A Slurm task gets the pair options as clap read them, none of batch's own, and parses them
    /// back to the same options (the `--only N` command line a task runs forwards the same again).
    #[test]
    fn slurm_tasks_get_the_pair_options_as_given() {
        let given = forwarded(&[
            "semmap",
            "batch",
            "list.txt",
            "--slurm",
            "--cpus",
            "1",
            "--wait",
            "--out",
            "o",
            "--iterations",
            "40",
            "--up=-y",
            "--no-cache",
            "--quiet",
            "--threads",
            "3",
            "--partition",
            "p",
            "--time=30:00",
            "--seed",
            "7",
            "-v",
        ]);
        let mut sorted = given.clone();
        sorted.sort();
        assert_eq!(
            sorted,
            ["--iterations=40", "--no-cache", "--seed=7", "--up=-y"],
            "only the pair options given, none of batch's own: {given:?}"
        );
        // The task's own command line: the same options again.
        let mut task = vec![
            "semmap",
            "batch",
            "list.txt",
            "--only",
            "2",
            "--out",
            "o",
            "--threads",
            "1",
            "--quiet",
        ];
        task.extend(given.iter().map(String::as_str));
        assert_eq!(forwarded(&task), given);
        // Defaults are not forwarded: a task's defaults are the same binary's.
        assert!(forwarded(&["semmap", "batch", "list.txt", "--slurm"]).is_empty());
    }
}
