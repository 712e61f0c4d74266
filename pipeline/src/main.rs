//! The `semmap` command line.

use std::process::ExitCode;

use anyhow::Result;

mod cli;

use cli::*;

fn main() -> ExitCode {
    // Parsed in two steps so that `semmap batch --slurm` can hand its tasks the pair options
    // exactly as given (which of them came from the command line).
    let matches = <Cli as clap::CommandFactory>::command().get_matches();
    let cli =
        <Cli as clap::FromArgMatches>::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    let pair_options = matches
        .subcommand_matches("batch")
        .map(pair_options_given)
        .unwrap_or_default();
    let level = match cli.verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    let filter =
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| level.into());
    use std::io::IsTerminal;
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .init();
    let result = match cli.command {
        Some(c) => run(c, pair_options),
        None => match (&cli.pair.a, &cli.pair.b) {
            (Some(_), Some(_)) => pair_cmd(&cli.pair),
            _ => {
                use clap::CommandFactory;
                let _ = Cli::command().print_help();
                Ok(ExitCode::from(2))
            }
        },
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            // The context chain, without repeating a cause that a message already quotes.
            let mut msg = e.to_string();
            for cause in e.chain().skip(1) {
                let c = cause.to_string();
                if !msg.contains(&c) {
                    msg = format!("{msg}: {c}");
                }
            }
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
    }
}

fn run(cmd: Command, pair_options: Vec<String>) -> Result<ExitCode> {
    match cmd {
        Command::Check {
            meshes,
            json,
            repair,
        } => check(&meshes, json, repair.settings().as_ref()),
        Command::Shape {
            kind,
            out,
            subdivisions,
        } => shape_cmd(kind, &out, subdivisions),
        Command::Resize {
            mesh,
            faces,
            refine,
            out,
        } => resize_cmd(&mesh, faces, refine, &out),
        Command::Damage {
            mesh,
            out,
            kind,
            holes,
            seed,
        } => damage_cmd(&mesh, &out, kind, holes, seed),
        c @ Command::Render { .. } => render_cmd(c),
        Command::Matches {
            a,
            b,
            out,
            opts,
            repair,
        } => matches_cmd(&a, &b, &out, &opts, repair.settings().as_ref()),
        Command::Cut {
            a,
            b,
            matches,
            out,
            opts,
            repair,
        } => cut_cmd(
            &a,
            b.as_deref(),
            matches.as_deref(),
            &out,
            &opts,
            repair.settings().as_ref(),
        ),
        Command::Map {
            a,
            b,
            matches,
            out,
            cut,
            surface,
            refine,
            repair,
            iterations,
            no_filter,
            autograd_jacobian,
            w_smooth,
            w_seam,
            seed,
            gt_a,
            gt_b,
            threads,
        } => {
            let flags = (no_filter, autograd_jacobian, w_smooth, w_seam);
            map_cmd(
                &a,
                &b,
                &matches,
                &out,
                (&cut, &surface, &refine, repair.settings().as_ref()),
                iterations,
                flags,
                seed,
                gt_a.as_deref().zip(gt_b.as_deref()),
                threads,
            )
        }
        Command::Register {
            pair,
            smooth_renders,
        } => register_cmd(&pair, smooth_renders),
        Command::Batch {
            list,
            jobs,
            only,
            slurm,
            partition,
            time,
            cpus,
            wait,
            collect,
            pair,
        } => batch_cmd(
            &pair,
            BatchArgs {
                list,
                jobs,
                only,
                slurm: slurm.then_some(semmap::batch::SlurmOptions {
                    partition,
                    time,
                    cpus,
                }),
                wait,
                collect,
                pair_options,
            },
        ),
        Command::Param {
            mesh,
            analytic,
            resolution,
            method,
            steps,
            energy,
            iterations,
            out,
        } => param_cmd(
            mesh.as_deref(),
            analytic.map(|a| (a, resolution)),
            method,
            steps,
            energy,
            iterations,
            &out,
        ),
        Command::Onto {
            mesh,
            analytic,
            landmarks,
            energy,
            iterations,
            resolution,
            seed,
            out,
        } => onto_cmd(
            &mesh,
            analytic,
            landmarks.as_deref(),
            energy,
            iterations,
            resolution,
            seed,
            &out,
        ),
        Command::Collection {
            meshes,
            landmarks,
            out,
            iterations,
            w_pairs,
        } => collection_cmd(&meshes, &landmarks, &out, iterations, w_pairs),
        Command::Doctor => doctor(),
        Command::Apply { dir, points, out } => apply_cmd(&dir, &points, out.as_deref()),
        Command::Untangle {
            a,
            b,
            a_to_b,
            b_to_a,
            out,
            sweeps,
            rings,
            margin,
            reach,
        } => untangle_cmd(
            &a,
            &b,
            &a_to_b,
            b_to_a.as_deref(),
            &out,
            &semmap::untangle::UntangleSettings {
                sweeps,
                margin,
                rings,
                reach,
            },
        ),
        Command::Eval {
            a,
            b,
            a_to_b,
            b_to_a,
            gt_a,
            gt_b,
            sample,
        } => eval_cmd(
            &a,
            &b,
            &a_to_b,
            b_to_a.as_deref(),
            gt_a.as_deref().zip(gt_b.as_deref()),
            sample,
        ),
        Command::Icp {
            a,
            b,
            report,
            iterations,
            out,
        } => icp_cmd(&a, &b, &report, iterations, &out),
        Command::Ncs { what } => ncs_cmd(what),
        Command::Bench { what } => run_bench(what),
    }
}
