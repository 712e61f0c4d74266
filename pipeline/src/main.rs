//! The `semmap` command line.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use semmap::mesh::{self, shapes, validate, ValidationReport};

#[derive(Parser)]
#[command(
    name = "semmap",
    version,
    about = "Automatic semantic surface maps between 3D shapes",
    long_about = "Automatic semantic surface maps between 3D shapes.\n\n`semmap A B --out DIR` maps A onto B and back: fuzzy ViT matches, cones, cut, square layouts, the distilled map; it writes DIR/a_to_b.txt, DIR/b_to_a.txt, DIR/report.json and DIR/a.ply, DIR/b.ply (A's colours carried to B). The subcommands run single stages.",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    /// More log output (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    pair: PairArgs,
}

/// `semmap A B`: the whole map.
#[derive(clap::Args, Clone)]
struct PairArgs {
    /// Source mesh (.obj, .ply, .off; closed genus 0).
    a: Option<PathBuf>,
    /// Target mesh.
    b: Option<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "out/semmap")]
    out: PathBuf,
    /// Training iterations of the map h.
    #[arg(long, default_value_t = 2000)]
    iterations: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Only errors, warnings and the final summary line.
    #[arg(long)]
    quiet: bool,
    /// Recompute every stage instead of reusing DIR/cache (the fuzzy matches and the cone choice are
    /// cached under a hash of the input files, the model and the settings they depend on).
    #[arg(long)]
    no_cache: bool,
    #[command(flatten)]
    matching: MatchOpts,
    #[command(flatten)]
    cut: CutOpts,
    #[command(flatten)]
    surface: SurfaceOpts,
}

#[derive(Subcommand)]
enum Command {
    /// Validate meshes: counts, boundary, manifoldness, components, Euler characteristic, genus.
    /// Exits with status 1 when a mesh is not a closed genus-0 surface (what the map needs).
    Check {
        /// Mesh files (.obj, .ply, .off).
        #[arg(required = true)]
        meshes: Vec<PathBuf>,
        /// Print one JSON object per mesh instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Write a shape the project generates (redistributable test and demo meshes).
    Shape {
        #[arg(value_enum)]
        kind: ShapeKind,
        /// Output file (.obj or .ply).
        #[arg(long)]
        out: PathBuf,
        /// Subdivision level of sphere-based shapes.
        #[arg(long, default_value_t = 3)]
        subdivisions: u32,
    },
    /// Render a mesh from a set of views (coloured point lights, hard shadows) and write PNGs.
    Render {
        /// Mesh file (.obj, .ply, .off); must be a valid triangle mesh.
        mesh: PathBuf,
        /// View set: "alignment" (12 headings), "matching" (20 headings × 10 tilts), or "PxT".
        #[arg(long, default_value = "matching")]
        views: String,
        /// Image size in pixels (square).
        #[arg(long, default_value_t = 448)]
        size: u32,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Light colours.
        #[arg(long, value_enum, default_value_t = Lights::Colored)]
        lights: Lights,
        /// Samples per pixel (antialiasing).
        #[arg(long, default_value_t = 4)]
        spp: u32,
        /// Field of view in degrees, or "auto" to fit the shape's bounding sphere.
        #[arg(long, default_value = "auto")]
        fov: String,
        /// Camera distance from the origin (the shape fits a unit bounding box).
        #[arg(long, default_value_t = 15.0)]
        distance: f32,
        /// Ray-tracing backend: embree or obvhs.
        #[arg(long, default_value = "embree")]
        backend: String,
        /// No shadow rays.
        #[arg(long)]
        no_shadows: bool,
        /// Also write each view's G-buffer face ids as a false-colour PNG.
        #[arg(long)]
        gbuffer: bool,
    },
    /// Fuzzy matches between two shapes: align about the up axis, render both, match ViT patch
    /// descriptors, lift to the surfaces. Writes DIR/matches.bin and DIR/matches.json.
    Matches {
        a: PathBuf,
        b: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        opts: MatchOpts,
    },
    /// Cones, cut and square parametrization: with B and --matches, three corresponding cones from
    /// the fuzzy matches and both shapes cut through them; with A alone, cones spread by farthest
    /// points. Writes DIR/a_cut.obj (and b_cut.obj) with UVs, DIR/cones.json, DIR/layouts.png.
    Cut {
        a: PathBuf,
        b: Option<PathBuf>,
        /// Fuzzy matches from `semmap matches` (matches.bin), needed with B.
        #[arg(long)]
        matches: Option<PathBuf>,
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        opts: CutOpts,
    },
    /// The map from fuzzy matches: cones, cut, square layouts, then h distilled (libtorch) and the
    /// vertex tables both ways. Writes DIR/a_to_b.txt, DIR/b_to_a.txt and DIR/map.json (Inv, Bij,
    /// times; Acc with --gt-a/--gt-b).
    Map {
        a: PathBuf,
        b: PathBuf,
        #[arg(long)]
        matches: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        cut: CutOpts,
        #[command(flatten)]
        surface: SurfaceOpts,
        /// Training iterations of h.
        #[arg(long, default_value_t = 2000)]
        iterations: usize,
        /// No match filtering (for comparison).
        #[arg(long)]
        no_filter: bool,
        /// J_h by autograd (double backward) instead of central differences.
        #[arg(long)]
        autograd_jacobian: bool,
        /// Loss weights (defaults: the measured ones, see DistilSettings).
        #[arg(long)]
        w_smooth: Option<f64>,
        #[arg(long)]
        w_seam: Option<f64>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long)]
        gt_a: Option<PathBuf>,
        #[arg(long)]
        gt_b: Option<PathBuf>,
        /// Threads for libtorch and the rest (0 = all cores).
        #[arg(long, default_value_t = 0)]
        threads: usize,
    },
    /// Check that the engines are installed and load: Embree, ONNX Runtime + the default ViT, libtorch.
    Doctor,
    /// Metrics of a map given as tables (ours or another tool's, FORMATS.md format): Acc against
    /// ground truth, Inv, and Bij when both directions are given. Prints one JSON object.
    Eval {
        a: PathBuf,
        b: PathBuf,
        /// A → B table (`f b0 b1 b2` per vertex of A).
        #[arg(long)]
        a_to_b: PathBuf,
        /// B → A table, for Bij.
        #[arg(long)]
        b_to_a: Option<PathBuf>,
        #[arg(long, requires = "gt_b")]
        gt_a: Option<PathBuf>,
        #[arg(long, requires = "gt_a")]
        gt_b: Option<PathBuf>,
        /// Landmarks sampled for Acc (seeded, as `semmap A B` does).
        #[arg(long, default_value_t = 1000)]
        sample: usize,
    },
    /// The nearest-point / ICP baseline after our orientation stage: both shapes turned by the
    /// rotations in a `semmap A B` report.json, rigid-with-scale ICP of A onto B, then closest points
    /// both ways. Writes DIR/a_to_b.txt and DIR/b_to_a.txt.
    Icp {
        a: PathBuf,
        b: PathBuf,
        /// report.json of `semmap A B` on the same pair (its orientation is used).
        #[arg(long)]
        report: PathBuf,
        #[arg(long, default_value_t = 30)]
        iterations: usize,
        #[arg(long)]
        out: PathBuf,
    },
    /// Benchmarks (release build; medians of repeated runs).
    Bench {
        #[command(subcommand)]
        what: Bench,
    },
}

#[derive(Subcommand)]
enum Bench {
    /// Cone picking against ground truth: for each pair of a dataset with saved fuzzy matches
    /// (DIR/<line number>/matches.bin from `semmap matches`), the geodesic error (×100 / √area) of
    /// each of the three cone pairs under the GT map, for several region counts (0 = faces).
    Cones {
        dataset: PathBuf,
        #[arg(long)]
        matches: PathBuf,
        #[arg(long, default_value = "0,64,256,1024")]
        patches: String,
    },
    /// Cut and square parametrization of genus-0 meshes (files, or dataset folders with shapes/):
    /// time, symmetric Dirichlet energy of the Tutte and SLIM layouts, flips, seam error.
    Param {
        #[arg(required = true)]
        meshes: Vec<PathBuf>,
        #[arg(long, default_value_t = 300)]
        slim_iterations: usize,
        /// Write the rows as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// ViT inference time through ort (median ms per image at each size, batch 1 and 4); compare with
    /// scripts/bench_onnxruntime.py, which times Python onnxruntime on the same model and inputs.
    Vit {
        #[arg(long, default_value = "224,448")]
        sizes: String,
        #[arg(long, default_value_t = 10)]
        repeat: usize,
    },
    /// Fuzzy-match quality against ground truth on a dataset's pairs, for several settings:
    /// median / mean geodesic error (×100 / √area) of the lifted matches, counts and times.
    Matches {
        dataset: PathBuf,
        #[arg(long, allow_hyphen_values = true, default_value = "+y")]
        up: String,
        /// Settings, comma-separated, each SIZE/PxT/OUTPUT/LIGHTS[/orient] (e.g. 224/8x4/keys9/colored;
        /// "/orient" searches B's up axis instead of taking --up-b).
        #[arg(long, default_value = "224/8x4/keys9/colored")]
        variants: String,
        /// Up axis of the B shapes, when it differs from --up (e.g. to test the orientation search).
        #[arg(long, allow_hyphen_values = true)]
        up_b: Option<String>,
        #[arg(long)]
        pairs: Option<usize>,
        /// Matches sampled per pair for the error statistics.
        #[arg(long, default_value_t = 2000)]
        sample: usize,
    },
    /// Alignment about the up axis against the ground-truth heading (2D Procrustes on the GT
    /// landmarks) on every pair of a dataset, for several settings.
    Align {
        /// Dataset folder (pairs.txt, shapes/, corres/).
        dataset: PathBuf,
        /// Up axis of the dataset's shapes.
        #[arg(long, allow_hyphen_values = true, default_value = "+y")]
        up: String,
        /// Settings to compare: SIZE:MASK[:refine][:eDEG/DEG…], MASK = pca or gbuffer, e = ring
        /// elevations (e.g. 224:pca,224:gbuffer:refine,224:gbuffer:refine:e0/25).
        #[arg(long, default_value = "224:pca,224:gbuffer,224:gbuffer:refine")]
        variants: String,
        /// Only the first N pairs.
        #[arg(long)]
        pairs: Option<usize>,
    },
    /// The orientation search against a dataset's known up axis and the ground-truth heading: both
    /// shapes' up axes found, the error of B's rotation relative to A (degrees), the search time, and
    /// the fuzzy-match error (×100/√area) with the found orientation vs the hand-fixed one.
    Orient {
        /// Dataset folder (pairs.txt, shapes/, corres/).
        dataset: PathBuf,
        /// The dataset's up axis (the hand-fixed truth).
        #[arg(long, allow_hyphen_values = true)]
        up: String,
        /// Only the first N pairs.
        #[arg(long)]
        pairs: Option<usize>,
        /// Matching views (headings x tilts) for the match comparison; "0" skips it.
        #[arg(long, default_value = "8x4")]
        views: String,
        #[arg(long, default_value_t = 2000)]
        sample: usize,
        /// Which up axes are searched: both, only B's (A taken as given, +y), auto (A's estimated
        /// from its ground supports, B's searched), auto-both (each estimated alone, only the
        /// heading searched), shared (`--up auto`: one up for both, estimated from both shapes
        /// pooled, only the heading searched) or default (what `semmap A B` does without --up: A's
        /// from both shapes pooled where the ground contacts decide, else +y; B's searched).
        #[arg(long, default_value = "both")]
        search: String,
    },
    /// Up-axis estimates (`--up-a auto`, `--up auto`): every shape of the datasets, the estimated
    /// up axis against the dataset's; then, over each dataset's pairs, the estimate both shapes
    /// share (pooled).
    Up {
        /// Dataset folders (shapes/).
        #[arg(required = true)]
        datasets: Vec<PathBuf>,
        /// Each dataset's up axis (the truth), comma-separated in the order of the datasets.
        #[arg(long, allow_hyphen_values = true)]
        up: String,
        /// Also search each shape's up with the ViT against this upright (+y) reference mesh
        /// (e.g. examples/spot.obj): the alternative that was measured and not kept.
        #[arg(long)]
        reference: Option<PathBuf>,
    },
    /// Neural surface fits (unit box, cones spread by farthest points): fidelity against time for
    /// several sizes and schedules. Errors in ‰ of the bounding-box diagonal: |f(u) − f_PL(u)| over
    /// area-weighted samples, and the distance from f to the mesh over a 200² grid of the square.
    Surface {
        #[arg(required = true)]
        meshes: Vec<PathBuf>,
        /// Comma-separated WIDTHxBLOCKS/fFREQUENCIES/ITERATIONS/OPTIMIZER/LR/BATCH/WNORMAL (adam or rmsprop; a
        /// missing tail keeps the defaults).
        #[arg(long, default_value = "64x3/f2/3000")]
        variants: String,
        /// Write the rows as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Renderer: ms per view and rays per second on both backends, against the raw Embree ray rate.
    Render {
        /// Mesh to render (default: a generated 81,920-face sphere-like blob).
        mesh: Option<PathBuf>,
        #[arg(long, default_value_t = 448)]
        size: u32,
        /// Views rendered per repetition (taken from the 200-view matching set).
        #[arg(long, default_value_t = 20)]
        views: usize,
        #[arg(long, default_value_t = 5)]
        repeat: usize,
        #[arg(long, default_value_t = 4)]
        spp: u32,
    },
}

/// B's surface in the map's match term.
#[derive(clap::Args, Clone, Debug)]
struct SurfaceOpts {
    /// The exact piecewise-linear map of B's layout, or a neural surface fitted to it first (cached).
    #[arg(long, value_enum, default_value_t = SurfaceKind::Pl)]
    surface: SurfaceKind,
    /// The neural surface's size and schedule, WIDTHxBLOCKS/fFREQUENCIES/ITERATIONS/OPTIMIZER/LR/BATCH/WNORMAL
    /// (see `semmap bench surface`; a missing tail keeps the defaults).
    #[arg(long, default_value = "64x3/f2/3000")]
    neural: String,
    /// Where libtorch runs the map h and neural surfaces: CUDA when present (auto), or forced.
    #[arg(long, value_enum, default_value_t = TorchDevice::Auto)]
    device: TorchDevice,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum TorchDevice {
    Auto,
    Cpu,
    Cuda,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum SurfaceKind {
    Pl,
    Neural,
}

impl SurfaceOpts {
    /// Apply `--device` (before any libtorch work).
    fn apply_device(&self) -> Result<()> {
        semmap_models::set_device(match self.device {
            TorchDevice::Auto => None,
            TorchDevice::Cpu => Some(semmap_models::Device::Cpu),
            TorchDevice::Cuda => Some(semmap_models::Device::Cuda(0)),
        })?;
        Ok(())
    }

    fn settings(&self) -> Result<Option<semmap_models::neural::NeuralSettings>> {
        match self.surface {
            SurfaceKind::Pl => Ok(None),
            SurfaceKind::Neural => Ok(Some(
                semmap::surfaces::parse_variant(&self.neural).map_err(|e| anyhow::anyhow!(e))?,
            )),
        }
    }
}

#[derive(clap::Args, Clone, Debug)]
struct CutOpts {
    /// Least mean geodesic distance between cones, ÷ √area (thesis: 0.3).
    #[arg(long, default_value_t = 0.3)]
    tau: f64,
    /// Regions per shape for counting matches (0 = single faces, as the thesis; 64 measured best).
    #[arg(long, default_value_t = 64)]
    patches: usize,
    /// Layout: orbifold (the boundary free, bound only by the seam pairing; SLIM after an orbifold
    /// Tutte start) distorts least; slim keeps the boundary on the square; tutte and orbifold-tutte
    /// stop after the start.
    #[arg(long, value_enum, default_value_t = semmap::param::Layout::Orbifold)]
    layout: semmap::param::Layout,
    #[arg(long, default_value_t = 300)]
    slim_iterations: usize,
}

impl CutOpts {
    fn settings(&self) -> (semmap::param::ConeSettings, semmap::param::LayoutSettings) {
        (
            semmap::param::ConeSettings {
                tau: self.tau,
                patches: self.patches,
                ..Default::default()
            },
            semmap::param::LayoutSettings {
                layout: self.layout,
                slim_iterations: self.slim_iterations,
                ..Default::default()
            },
        )
    }
}

#[derive(clap::Args, Clone)]
struct MatchOpts {
    /// ViT ONNX model (default: the DinoV2-S/14 prepared by scripts/setup.sh).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Model spec JSON (default: <model>.json beside the model, or the built-in DinoV2 spec).
    #[arg(long)]
    model_spec: Option<PathBuf>,
    /// Descriptor output used for matching (overrides the spec), e.g. keys9 or keys11.
    #[arg(long)]
    match_output: Option<String>,
    /// Matching views: headings x tilts.
    #[arg(long, default_value = "20x10")]
    views: String,
    /// Matching render size (a multiple of the patch size). 224 is the measured default: the same
    /// per-match error as 448 at a quarter of the ViT time (docs/BENCHMARKS.md).
    #[arg(long, default_value_t = 224)]
    size: u32,
    /// Alignment render size.
    #[arg(long, default_value_t = 224)]
    align_size: u32,
    #[arg(long, value_enum, default_value_t = Lights::Colored)]
    lights: Lights,
    /// Up axis of both shapes (+y, -y, +z, -z, +x, -x, or auto: one axis for both, estimated from
    /// both shapes' ground supports pooled); --up-a / --up-b set one shape's (auto: from that shape
    /// alone). Without them A's up is the pooled estimate where the ground contacts decide it, else
    /// A is taken as given (+y up), and B's up axis and heading are searched against A (the 24
    /// axis-aligned rotations × 12 headings, refined ±10°). docs/BENCHMARKS.md: how often each is
    /// right.
    #[arg(long, allow_hyphen_values = true)]
    up: Option<String>,
    #[arg(long, allow_hyphen_values = true)]
    up_a: Option<String>,
    #[arg(long, allow_hyphen_values = true)]
    up_b: Option<String>,
    /// The shapes are already aligned about the up axis: skip the alignment search.
    #[arg(long)]
    no_align: bool,
    /// No up-axis search: B is taken as +y up too, unless --up-b (the heading about the up axis is
    /// still searched, unless --no-align).
    #[arg(long, conflicts_with = "orient_both")]
    no_orient: bool,
    /// Search A's up axis too (6 × 6 up pairs). Measured less reliable than taking A as given
    /// (docs/BENCHMARKS.md: on SMAL_r and TOSCA it picks sideways pairs), so off by default.
    #[arg(long)]
    orient_both: bool,
    /// Foreground from the renderer's coverage instead of the PCA mask, for matching.
    #[arg(long)]
    gbuffer_mask: bool,
    /// Use the PCA mask (instead of the renderer's coverage) in the alignment search too.
    #[arg(long)]
    align_pca_mask: bool,
    /// Ground-truth correspondences (.vts, 1-based) to measure the matches against.
    #[arg(long, requires = "gt_b")]
    gt_a: Option<PathBuf>,
    #[arg(long, requires = "gt_a")]
    gt_b: Option<PathBuf>,
    /// Threads for ONNX Runtime and rendering (0 = all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

#[derive(Clone, Copy, ValueEnum)]
enum Lights {
    Colored,
    White,
}

#[derive(Clone, Copy, ValueEnum)]
enum ShapeKind {
    Sphere,
    Blob,
    Box,
    Torus,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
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
        Some(c) => run(c),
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

fn run(cmd: Command) -> Result<ExitCode> {
    match cmd {
        Command::Check { meshes, json } => check(&meshes, json),
        Command::Shape {
            kind,
            out,
            subdivisions,
        } => {
            let m = match kind {
                ShapeKind::Sphere => shapes::icosphere(subdivisions),
                ShapeKind::Blob => shapes::blob(subdivisions),
                ShapeKind::Box => shapes::cuboid(1.0, 0.6, 0.4),
                ShapeKind::Torus => shapes::torus(48, 24, 1.0, 0.35),
            };
            save_mesh(&out, &m)?;
            println!(
                "wrote {} ({} vertices, {} faces)",
                out.display(),
                m.vertices.len(),
                m.faces.len()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Render {
            mesh,
            views,
            size,
            out,
            lights,
            spp,
            fov,
            distance,
            backend,
            no_shadows,
            gbuffer,
        } => {
            let views = parse_views(&views)?;
            let fov = if fov == "auto" {
                semmap_render::Fov::FitSphere { margin: 0.05 }
            } else {
                semmap_render::Fov::Degrees(
                    fov.parse()
                        .with_context(|| format!("--fov {fov}: not a number or 'auto'"))?,
                )
            };
            let settings = semmap_render::RenderSettings {
                size,
                distance,
                fov,
                lights: match lights {
                    Lights::Colored => semmap_render::LightColors::Colored,
                    Lights::White => semmap_render::LightColors::White,
                },
                shadows: !no_shadows,
                spp,
                backend: backend.parse()?,
                ..Default::default()
            };
            render(&mesh, &views, settings, &out, gbuffer)
        }
        Command::Matches { a, b, out, opts } => matches_cmd(&a, &b, &out, &opts),
        Command::Cut {
            a,
            b,
            matches,
            out,
            opts,
        } => cut_cmd(&a, b.as_deref(), matches.as_deref(), &out, &opts),
        Command::Map {
            a,
            b,
            matches,
            out,
            cut,
            surface,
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
                (&cut, &surface),
                iterations,
                flags,
                seed,
                gt_a.as_deref().zip(gt_b.as_deref()),
                threads,
            )
        }
        Command::Doctor => doctor(),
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
        Command::Bench {
            what:
                Bench::Matches {
                    dataset,
                    up,
                    variants,
                    up_b,
                    pairs,
                    sample,
                },
        } => bench_matches(&dataset, &up, up_b.as_deref(), &variants, pairs, sample),
        Command::Bench {
            what: Bench::Vit { sizes, repeat },
        } => {
            let sizes: Vec<usize> = sizes
                .split(',')
                .map(|s| s.parse())
                .collect::<Result<_, _>>()?;
            semmap::bench::vit(&semmap_onnx::default_model_path()?, &sizes, repeat)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench {
            what:
                Bench::Param {
                    meshes,
                    slim_iterations,
                    json,
                },
        } => bench_param(&meshes, slim_iterations, json.as_deref()),
        Command::Bench {
            what:
                Bench::Cones {
                    dataset,
                    matches,
                    patches,
                },
        } => bench_cones(&dataset, &matches, &patches),
        Command::Bench {
            what:
                Bench::Align {
                    dataset,
                    up,
                    variants,
                    pairs,
                },
        } => bench_align(&dataset, &up, &variants, pairs),
        Command::Bench {
            what:
                Bench::Orient {
                    dataset,
                    up,
                    pairs,
                    views,
                    sample,
                    search,
                },
        } => bench_orient(&dataset, &up, pairs, &views, sample, &search),
        Command::Bench {
            what:
                Bench::Up {
                    datasets,
                    up,
                    reference,
                },
        } => bench_up(&datasets, &up, reference.as_deref()),
        Command::Bench {
            what:
                Bench::Surface {
                    meshes,
                    variants,
                    json,
                },
        } => {
            let mut ms = Vec::new();
            for p in mesh_files(&meshes)? {
                let (m, _) = mesh::load_mesh(&p)?;
                mesh::validate::validate(&m).require_genus0(&p)?;
                let name = p
                    .file_stem()
                    .map_or(String::new(), |s| s.to_string_lossy().into_owned());
                ms.push((name, m));
            }
            let variants: Vec<String> = variants.split(',').map(str::to_owned).collect();
            let rows = semmap::surfaces::bench(&ms, &variants).map_err(|e| anyhow::anyhow!(e))?;
            if let Some(j) = json {
                mesh::write_atomic(&j, serde_json::to_string_pretty(&rows)?.as_bytes())?;
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench {
            what:
                Bench::Render {
                    mesh,
                    size,
                    views,
                    repeat,
                    spp,
                },
        } => {
            let m = match &mesh {
                Some(p) => load_checked(p)?,
                None => shapes::blob(6),
            };
            let name = mesh
                .as_ref()
                .map_or("blob(6)".to_string(), |p| p.display().to_string());
            semmap::bench::render(&m, &name, size, views, repeat, spp)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn parse_views(s: &str) -> Result<Vec<semmap_render::View>> {
    Ok(match s {
        "alignment" => semmap_render::alignment_views(12),
        "matching" => semmap_render::matching_views(20, 10),
        other => {
            let (p, t) = other.split_once('x').with_context(|| {
                format!("--views {other}: expected alignment, matching or PxT (e.g. 8x4)")
            })?;
            let p: usize = p
                .parse()
                .with_context(|| format!("--views {other}: bad heading count"))?;
            let t: usize = t
                .parse()
                .with_context(|| format!("--views {other}: bad tilt count"))?;
            if p == 0 || t == 0 {
                bail!("--views {other}: counts must be positive");
            }
            if t == 1 {
                semmap_render::alignment_views(p)
            } else {
                semmap_render::matching_views(p, t)
            }
        }
    })
}

/// Load a mesh and check it is a usable triangle mesh for rendering (any genus; no NaN, no bad index).
fn load_checked(path: &Path) -> Result<mesh::Mesh> {
    let (m, _) = mesh::load_mesh(path)?;
    Ok(m)
}

fn render(
    path: &Path,
    views: &[semmap_render::View],
    settings: semmap_render::RenderSettings,
    out: &Path,
    gbuffer: bool,
) -> Result<ExitCode> {
    let m = load_checked(path)?;
    let t0 = std::time::Instant::now();
    let ren =
        semmap::renders::renderer(&m, settings).with_context(|| format!("{}", path.display()))?;
    let bar = indicatif::ProgressBar::new(views.len() as u64).with_style(
        indicatif::ProgressStyle::with_template(
            "render {bar:40} {pos}/{len} views  {elapsed} (eta {eta})",
        )
        .expect("template"),
    );
    let rendered = ren.render_all(views, |i| bar.set_position(i as u64));
    bar.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    semmap::renders::write_views(out, &rendered, gbuffer)?;
    let cover: f64 =
        rendered.iter().map(|r| r.gbuffer.coverage()).sum::<f64>() / rendered.len() as f64;
    println!(
        "rendered {} views of {} at {}² ({} spp, fov {:.2}°) in {:.2} s ({:.0} ms/view); mean coverage {:.1}%; wrote {}",
        rendered.len(),
        path.display(),
        settings.size,
        settings.spp,
        ren.fov_degrees(),
        secs,
        1000.0 * secs / rendered.len() as f64,
        100.0 * cover,
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

fn save_mesh(path: &Path, m: &mesh::Mesh) -> Result<()> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("obj") => mesh::save_obj(path, m, None)?,
        Some("ply") => mesh::save_ply(path, m, None)?,
        _ => bail!("{}: output must end in .obj or .ply", path.display()),
    }
    Ok(())
}

fn check(meshes: &[PathBuf], json: bool) -> Result<ExitCode> {
    let mut all_ok = true;
    for path in meshes {
        let (m, info) = match mesh::load_mesh(path) {
            Ok(x) => x,
            Err(e) => {
                all_ok = false;
                if json {
                    println!(
                        "{}",
                        serde_json::json!({ "path": path, "ok": false, "error": e.to_string() })
                    );
                } else {
                    println!("{}\n  error: {e}", path.display());
                }
                continue;
            }
        };
        let r = validate(&m);
        let verdict = r.require_genus0(path);
        all_ok &= verdict.is_ok();
        if json {
            let mut v = serde_json::to_value(&r)?;
            v["path"] = serde_json::json!(path);
            v["format"] = serde_json::json!(info.format);
            v["polygons_triangulated"] = serde_json::json!(info.polygons_triangulated);
            v["ok"] = serde_json::json!(verdict.is_ok());
            if let Err(e) = &verdict {
                v["error"] = serde_json::json!(e.to_string());
            }
            println!("{}", serde_json::to_string(&v)?);
        } else {
            print_report(path, &r, info.polygons_triangulated);
            match &verdict {
                Ok(()) => println!("  ok: closed genus-0 surface"),
                Err(e) => println!("  not usable: {e}"),
            }
        }
    }
    Ok(if all_ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

fn print_report(path: &Path, r: &ValidationReport, polygons: usize) {
    println!("{}", path.display());
    println!(
        "  vertices {}  faces {}  edges {}",
        r.vertices, r.faces, r.edges
    );
    if polygons > 0 {
        println!("  polygons fan-triangulated {polygons}");
    }
    let genus = r.genus.map_or("-".to_string(), |g| g.to_string());
    println!(
        "  components {}  euler {}  genus {}",
        r.components, r.euler_characteristic, genus
    );
    let rows = [
        ("boundary edges", r.boundary_edges),
        ("boundary loops", r.boundary_loops),
        ("non-manifold edges", r.non_manifold_edges),
        ("non-manifold vertices", r.non_manifold_vertices),
        ("inconsistently oriented edges", r.inconsistent_edges),
        ("degenerate faces", r.degenerate_faces),
        ("duplicate faces", r.duplicate_faces),
        ("unreferenced vertices", r.unreferenced_vertices),
        ("coincident vertices", r.coincident_vertices),
    ];
    for (name, n) in rows {
        if n > 0 {
            println!("  {name} {n}");
        }
    }
}

fn doctor() -> Result<ExitCode> {
    // Embree: one ray against one triangle.
    let tracer = semmap_render::build_tracer(
        semmap_render::Backend::Embree,
        &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        &[[0, 1, 2]],
    )?;
    let mut hit = [None];
    tracer.intersect(
        &[semmap_render::Ray::new([0.2, 0.2, 1.0], [0.0, 0.0, -1.0])],
        &mut hit,
    );
    if hit[0].is_none() {
        bail!("Embree: a ray through a triangle missed it");
    }
    println!("embree      ok");
    // ONNX Runtime and the default ViT.
    let lib = semmap_onnx::runtime_library()
        .context("ONNX Runtime library not configured (run scripts/setup.sh)")?;
    let model_path = semmap_onnx::default_model_path()?;
    let model = semmap_onnx::OnnxModel::load(&model_path, 0)?;
    let outs: Vec<&str> = model.outputs().iter().map(|o| o.name.as_str()).collect();
    println!("onnxruntime ok  {}", lib.display());
    println!(
        "default ViT ok  {} (outputs {})",
        model_path.display(),
        outs.join(", ")
    );
    // libtorch.
    semmap_models::seed(0);
    let t = semmap_models::tch_version_probe();
    if (t - 5.0).abs() > 1e-6 {
        bail!("libtorch computed trace {t}, expected 5");
    }
    println!("libtorch    ok");
    Ok(ExitCode::SUCCESS)
}

/// Load a mesh that the method can use (closed, manifold, genus 0), rotated so `up` is +y.
fn load_genus0(path: &Path, up: Option<&str>) -> Result<mesh::Mesh> {
    let (m, _) = mesh::load_mesh(path)?;
    validate(&m).require_genus0(path)?;
    upright(m, up)
}

/// The mesh rotated so that its `up` axis becomes +y (unchanged without one).
fn upright(mut m: mesh::Mesh, up: Option<&str>) -> Result<mesh::Mesh> {
    if let Some(axis) = up {
        let r = semmap::up_rotation(axis)
            .with_context(|| format!("--up {axis}: expected +y, -y, +z, -z, +x or -x"))?;
        semmap::rotate_mesh(&mut m, &r);
    }
    Ok(m)
}

/// Ground-truth correspondences of a pair (`.vts`, 1-based), checked against the meshes and each other.
fn load_gt(ga: &Path, gb: &Path, a: &mesh::Mesh, b: &mesh::Mesh) -> Result<(Vec<u32>, Vec<u32>)> {
    let va = semmap::eval::load_vts(ga, a.vertices.len())?;
    let vb = semmap::eval::load_vts(gb, b.vertices.len())?;
    if va.len() != vb.len() {
        bail!(
            "{} and {} list {} and {} vertices: they must pair up",
            ga.display(),
            gb.display(),
            va.len(),
            vb.len()
        );
    }
    Ok((va, vb))
}

/// Fuzzy matches from `semmap matches`, checked to name faces of these two meshes.
fn load_pair_matches(
    path: &Path,
    a: &mesh::Mesh,
    b: &mesh::Mesh,
) -> Result<Vec<semmap::matching::FuzzyMatch>> {
    let ms = semmap::matching::load_matches(path)?;
    if let Some(x) = ms
        .iter()
        .find(|x| x.face_a as usize >= a.faces.len() || x.face_b as usize >= b.faces.len())
    {
        bail!(
            "{}: a match names face {} of A / {} of B, but the meshes have {} / {} faces: matches of other shapes?",
            path.display(),
            x.face_a,
            x.face_b,
            a.faces.len(),
            b.faces.len()
        );
    }
    Ok(ms)
}

fn parse_grid(s: &str) -> Result<(usize, usize)> {
    let (p, t) = s
        .split_once('x')
        .with_context(|| format!("--views {s}: expected PxT, e.g. 20x10"))?;
    let p: usize = p.parse().with_context(|| format!("--views {s}"))?;
    let t: usize = t.parse().with_context(|| format!("--views {s}"))?;
    if p == 0 || t == 0 {
        bail!("--views {s}: counts must be positive");
    }
    Ok((p, t))
}

fn matches_cmd(a_path: &Path, b_path: &Path, out: &Path, o: &MatchOpts) -> Result<ExitCode> {
    let t0 = std::time::Instant::now();
    // Every input is checked before any heavy work.
    check_up(o)?;
    let a = load_genus0(a_path, None)?;
    let b = load_genus0(b_path, None)?;
    let gt = match (&o.gt_a, &o.gt_b) {
        (Some(ga), Some(gb)) => Some(load_gt(ga, gb, &a, &b)?),
        _ => None,
    };
    let set = compute_matches(&a, &b, o)?;
    let secs = t0.elapsed().as_secs_f64();
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let errors = match &gt {
        Some((va, vb)) => Some(semmap::eval::stats(semmap::eval::match_errors(
            &set.matches,
            &a,
            &b,
            va,
            vb,
            2000,
            0,
        )?)),
        None => None,
    };
    let summary = serde_json::json!({
        "a": a_path, "b": b_path,
        "matches": set.matches.len(),
        "views": set.views,
        "size": o.size,
        "alignment": set.alignment,
        "orientation": set.orientation,
        "foreground_iou": set.foreground_iou,
        "seconds": secs,
        "gt_error_x100_sqrt_area": errors,
    });
    semmap::matching::save_matches(&out.join("matches.bin"), &set.matches)?;
    semmap::mesh::io::write_atomic(
        &out.join("matches.json"),
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    println!("{}", serde_json::to_string(&summary)?);
    Ok(ExitCode::SUCCESS)
}

fn bench_align(dir: &Path, up: &str, variants: &str, limit: Option<usize>) -> Result<ExitCode> {
    let variants_arg = variants;
    let ds = semmap::bench::Dataset::open(dir)?;
    // SIZE:pca|gbuffer[:refine][:eE1/E2/…]
    let variants: Vec<(u32, bool, bool, Vec<f32>)> = variants
        .split(',')
        .map(|v| {
            let t: Vec<&str> = v.split(':').collect();
            let bad =
                || anyhow::anyhow!("variant {v}: expected SIZE:pca|gbuffer[:refine][:eDEG/DEG…]");
            if t.len() < 2 || t.len() > 4 || !matches!(t[1], "pca" | "gbuffer") {
                return Err(bad());
            }
            let (mut refine, mut elev) = (false, vec![0.0f32]);
            for x in &t[2..] {
                if *x == "refine" {
                    refine = true;
                } else if let Some(e) = x.strip_prefix('e') {
                    elev = e
                        .split('/')
                        .map(|d| d.parse::<f32>().map_err(|_| bad()))
                        .collect::<Result<_>>()?;
                } else {
                    return Err(bad());
                }
            }
            Ok((
                t[0].parse().with_context(|| format!("variant {v}"))?,
                t[1] == "gbuffer",
                refine,
                elev,
            ))
        })
        .collect::<Result<_>>()?;
    let names: Vec<&str> = variants_arg.split(',').collect();
    let mut vit = default_vit()?;
    let pairs = ds.first(limit);
    let mut header = format!("{:<44} {:>7}", "pair", "GT°");
    for name in &names {
        header += &format!(" {name:>22}");
    }
    println!("{header}");
    let mut errs = vec![Vec::new(); variants.len()];
    for (na, nb) in &pairs {
        let mut a = load_genus0(&ds.shape(na), Some(up))?;
        let mut b = load_genus0(&ds.shape(nb), Some(up))?;
        a.normalize_unit_box();
        b.normalize_unit_box();
        let ga = semmap::eval::load_vts(&ds.corres(na), a.vertices.len())?;
        let gb = semmap::eval::load_vts(&ds.corres(nb), b.vertices.len())?;
        let gt = semmap::bench::gt_heading(&a, &b, &ga, &gb);
        let mut row = format!("{:<44} {:>7.0}", format!("{na} → {nb}"), gt);
        for (k, (size, gbuf, refine, elev)) in variants.iter().enumerate() {
            let (size, gbuf, refine) = (*size, *gbuf, *refine);
            let s = semmap::matching::MatchSettings {
                align_elevations: elev.clone(),
                align_size: size,
                align_gbuffer_mask: gbuf,
                refine_degrees: if refine { vec![-10.0, 10.0] } else { vec![] },
                ..Default::default()
            };
            let al = semmap::matching::align(&mut vit, &a, &b, &s)?;
            let e = semmap::bench::angle_diff(al.degrees as f64, gt);
            errs[k].push(e);
            row += &format!(" {:>15.0}° ({:>3.0})", al.degrees, e);
        }
        println!("{row}");
    }
    let mut foot = format!("{:<44} {:>7}", "within 30° of GT (mean error)", "");
    for e in &errs {
        let ok = e.iter().filter(|&&x| x <= 30.0).count();
        let mean = e.iter().sum::<f64>() / e.len().max(1) as f64;
        foot += &format!(" {:>22}", format!("{ok}/{} (mean {mean:.0}°)", e.len()));
    }
    println!("{foot}");
    Ok(ExitCode::SUCCESS)
}

fn eval_cmd(
    a_path: &Path,
    b_path: &Path,
    ab: &Path,
    ba: Option<&Path>,
    gt: Option<(&Path, &Path)>,
    sample: usize,
) -> Result<ExitCode> {
    let a = load_checked(a_path)?;
    let b = load_checked(b_path)?;
    let gt = match gt {
        Some((ga, gb)) => Some(load_gt(ga, gb, &a, &b)?),
        None => None,
    };
    let a_to_b = semmap::peers::read_table(ab, a.vertices.len(), &b)?;
    let b_to_a = match ba {
        Some(p) => Some(semmap::peers::read_table(p, b.vertices.len(), &a)?),
        None => None,
    };
    let acc = match &gt {
        Some((ga, gb)) => Some(semmap::map::accuracy(&b, &a_to_b, ga, gb, sample, 0)?),
        None => None,
    };
    let (inv, collapsed) = semmap::peers::table_inv(&a, &b, &a_to_b);
    let bij = b_to_a
        .as_ref()
        .map(|t| semmap::peers::table_bij(&a, &b, &a_to_b, t));
    println!(
        "{}",
        serde_json::json!({ "acc_x100": acc, "inv_percent": inv, "collapsed_percent": collapsed, "bij": bij })
    );
    Ok(ExitCode::SUCCESS)
}

fn icp_cmd(
    a_path: &Path,
    b_path: &Path,
    report: &Path,
    iterations: usize,
    out: &Path,
) -> Result<ExitCode> {
    let a = load_genus0(a_path, None)?;
    let b = load_genus0(b_path, None)?;
    let rep: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(report)
            .with_context(|| format!("{}: cannot read", report.display()))?,
    )
    .with_context(|| format!("{}: not JSON", report.display()))?;
    let rot = |k: &str| -> Result<semmap_render::Mat3> {
        match rep["orientation"].get(k) {
            Some(v) => serde_json::from_value(v.clone())
                .with_context(|| format!("{}: orientation.{k}", report.display())),
            None => Ok(semmap_render::IDENTITY),
        }
    };
    let (ra, rb) = (rot("rotation_a")?, rot("rotation_b")?);
    let (ab, ba) = semmap::peers::icp_baseline(&a, &b, &ra, &rb, iterations);
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    semmap::map::write_table(&out.join("a_to_b.txt"), &ab)?;
    semmap::map::write_table(&out.join("b_to_a.txt"), &ba)?;
    Ok(ExitCode::SUCCESS)
}

/// The default model with its built-in spec, as the benchmarks use it.
fn default_vit() -> Result<semmap_onnx::Vit> {
    Ok(semmap_onnx::Vit::load(
        &semmap_onnx::default_model_path()?,
        semmap_onnx::ModelSpec::dinov2_default(),
        0,
    )?)
}

fn bench_orient(
    dir: &Path,
    up: &str,
    limit: Option<usize>,
    views: &str,
    sample: usize,
    search: &str,
) -> Result<ExitCode> {
    let searched = match search {
        "both" => UpChoice::default(),
        "b" => UpChoice {
            a: Some("+y".into()),
            b: None,
            ..Default::default()
        },
        "auto" => UpChoice {
            a: Some("auto".into()),
            b: None,
            ..Default::default()
        },
        "auto-both" => UpChoice {
            a: Some("auto".into()),
            b: Some("auto".into()),
            ..Default::default()
        },
        "shared" => UpChoice {
            a: Some("auto".into()),
            b: Some("auto".into()),
            pooled: true,
            weak: None,
        },
        "default" => UpChoice::default_pair(),
        x => bail!("--search {x}: expected both, b, auto, auto-both, shared or default"),
    };
    use semmap::matching::{fuzzy_matches, MatchSettings, UpChoice};
    use semmap_render::{matmul, rot_y, transpose};
    let ds = semmap::bench::Dataset::open(dir)?;
    let truth = semmap::up_rotation(up).with_context(|| format!("--up {up}"))?;
    let views = if views == "0" {
        None
    } else {
        Some(parse_grid(views)?)
    };
    let mut vit = default_vit()?;
    let pairs = ds.first(limit);
    println!(
        "{:<44} {:>4} {:>4} {:>7} {:>7} {:>6} {:>6} {:>8} {:>8} {:>6}",
        "pair", "upA", "upB", "margin", "rel.m", "rot°", "s", "hand", "auto", "ratio"
    );
    let (mut ok_a, mut ok_b, mut ok_rot, mut ok_match, mut n) = (0, 0, 0, 0, 0);
    let mut secs = Vec::new();
    let mut shapes_ok = std::collections::BTreeMap::<String, bool>::new();
    for (na, nb) in &pairs {
        let a = load_genus0(&ds.shape(na), None)?;
        let b = load_genus0(&ds.shape(nb), None)?;
        let ga = semmap::eval::load_vts(&ds.corres(na), a.vertices.len())?;
        let gb = semmap::eval::load_vts(&ds.corres(nb), b.vertices.len())?;
        let (ua, ub) = (upright(a.clone(), Some(up))?, upright(b.clone(), Some(up))?);
        let gt = semmap::bench::gt_heading(&ua, &ub, &ga, &gb) as f32;
        let true_rel = matmul(&matmul(&transpose(&truth), &rot_y(gt)), &truth);
        let base = MatchSettings {
            views: views.unwrap_or((1, 1)),
            orient_score: match std::env::var("SEMMAP_ORIENT_SCORE").as_deref() {
                Ok("fraction") => semmap::matching::OrientScore::Fraction,
                _ => semmap::matching::OrientScore::Count,
            },
            orient_verify: std::env::var("SEMMAP_ORIENT_VERIFY")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(1),
            ..Default::default()
        };
        let auto = MatchSettings {
            up: searched.clone(),
            ..base.clone()
        };
        let hand = MatchSettings {
            up: UpChoice {
                a: Some(up.to_string()),
                b: Some(up.to_string()),
                ..Default::default()
            },
            ..base
        };
        let (o, e_auto, e_hand) = if views.is_some() {
            let sa = fuzzy_matches(&mut vit, &a, &b, &auto, |_, _, _| {})?;
            let sh = fuzzy_matches(&mut vit, &a, &b, &hand, |_, _, _| {})?;
            let e =
                |m: &[semmap::matching::FuzzyMatch]| -> Result<f64> {
                    Ok(semmap::eval::stats(semmap::eval::match_errors(
                        m, &a, &b, &ga, &gb, sample, 0,
                    )?)
                    .median)
                };
            (
                sa.orientation.context("orientation")?,
                Some(e(&sa.matches)?),
                Some(e(&sh.matches)?),
            )
        } else {
            (
                semmap::matching::orient(&mut vit, &a, &b, &auto, &searched)?,
                None,
                None,
            )
        };
        tracing::info!(scores = ?o.scores, verify = ?o.verify, "orientation scores (rows: A's +y -y +z -z +x -x)");
        let found_rel = matmul(&transpose(&o.rotation_a), &o.rotation_b);
        let rot_err = semmap::bench::rotation_angle(&found_rel, &true_rel);
        for alt in &o.alternatives {
            let e = semmap::bench::rotation_angle(
                &matmul(&transpose(&alt.rotation_a), &alt.rotation_b),
                &true_rel,
            );
            println!(
                "    rule {:?}: A {} B {}, relative rotation error {e:.0}°",
                alt.score, alt.up_a, alt.up_b
            );
        }
        n += 1;
        ok_a += (o.up_a == up) as usize;
        ok_b += (o.up_b == up) as usize;
        ok_rot += (rot_err <= 30.0) as usize;
        *shapes_ok.entry(na.clone()).or_insert(true) &= o.up_a == up;
        *shapes_ok.entry(nb.clone()).or_insert(true) &= o.up_b == up;
        secs.push(o.seconds);
        let ratio = e_auto.zip(e_hand).map(|(x, y)| x / y.max(1e-9));
        ok_match += ratio.is_some_and(|r| r <= 1.1) as usize;
        let f = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.1}"));
        println!(
            "{:<44} {:>4} {:>4} {:>7.3} {:>7.3} {:>6.0} {:>6.1} {:>8} {:>8} {:>6}",
            format!("{na} → {nb}"),
            o.up_a,
            o.up_b,
            o.margin.unwrap_or(f64::NAN),
            o.relative_margin,
            rot_err,
            o.seconds,
            f(e_hand),
            f(e_auto),
            ratio.map_or("-".to_string(), |r| format!("{r:.2}"))
        );
    }
    let shapes_right = shapes_ok.values().filter(|&&x| x).count();
    println!(
        "up right: A {ok_a}/{n}, B {ok_b}/{n}, shapes {shapes_right}/{} (every pair they are in); relative rotation within 30°: {ok_rot}/{n}; \
         matches within 10% of hand-fixed: {ok_match}/{n}; search median {:.1} s",
        shapes_ok.len(),
        semmap::eval::median(&mut secs)
    );
    Ok(ExitCode::SUCCESS)
}

fn bench_up(datasets: &[PathBuf], ups: &str, reference: Option<&Path>) -> Result<ExitCode> {
    use semmap::matching::{orient, MatchSettings, UpChoice};
    let ups: Vec<&str> = ups.split(',').collect();
    if ups.len() != datasets.len() {
        bail!(
            "--up: one axis per dataset ({} given for {})",
            ups.len(),
            datasets.len()
        );
    }
    // The ViT alternative: the shape's up searched against an upright reference's ring.
    let mut vit_ref = match reference {
        Some(p) => Some((default_vit()?, load_genus0(p, None)?)),
        None => None,
    };
    println!(
        "{:<36} {:>5} {:>5} {:>9}  {:>4}  supports/top pieces/extent per candidate (+y -y +z -z +x -x)",
        "shape", "truth", "found", "decided", "ref"
    );
    let (mut ok, mut ok_ref, mut n) = (0, 0, 0);
    for (dir, truth) in datasets.iter().zip(&ups) {
        let names = mesh_files(std::slice::from_ref(dir))?;
        let (mut dok, mut dref, mut dn, mut weak) = (0, 0, 0, 0);
        // The shapes by file stem, for the pairs below (each loaded once).
        let mut loaded = std::collections::HashMap::new();
        for p in &names {
            let x = load_genus0(p, None)?;
            let e = semmap::upright::estimate_up(&x);
            let by_ref = match &mut vit_ref {
                Some((vit, r)) => {
                    let choice = UpChoice {
                        a: Some("+y".into()),
                        b: None,
                        ..Default::default()
                    };
                    let s = MatchSettings {
                        views: (1, 1),
                        ..Default::default()
                    };
                    Some(orient(vit, r, &x, &s, &choice)?.up_b)
                }
                None => None,
            };
            dok += (e.axis == *truth) as usize;
            dref += by_ref.as_ref().is_some_and(|a| a == truth) as usize;
            weak += e.is_weak() as usize;
            dn += 1;
            let cells: Vec<String> = e
                .candidates
                .iter()
                .map(|c| format!("{}/{}/{:.2}", c.supports, c.top_pieces, c.extent))
                .collect();
            println!(
                "{:<36} {:>5} {:>5} {:>9}  {:>4}  {}",
                p.file_stem()
                    .map_or(String::new(), |s| s.to_string_lossy().into_owned()),
                truth,
                e.axis,
                e.decided_by.as_str(),
                by_ref.unwrap_or_else(|| "-".into()),
                cells.join(" ")
            );
            if let Some(stem) = p.file_stem() {
                loaded.insert(stem.to_string_lossy().into_owned(), x);
            }
        }
        println!(
            "{}: up right on {dok}/{dn} ({weak} decided by the extent alone or tied){}",
            dir.display(),
            if vit_ref.is_some() {
                format!("; against the reference: {dref}/{dn}")
            } else {
                String::new()
            }
        );
        ok += dok;
        ok_ref += dref;
        n += dn;
        // Pairs: the estimate both shapes share (`--up auto`) against A's alone (`--up-a auto`).
        if dir.join("pairs.txt").is_file() {
            let ds = semmap::bench::Dataset::open(dir)?;
            let (mut pooled, mut alone, mut dflt, mut pn) = (0, 0, 0, 0);
            for (na, nb) in ds.first(None) {
                let (Some(a), Some(b)) = (loaded.get(&na), loaded.get(&nb)) else {
                    bail!(
                        "{}: pairs.txt names {na} or {nb}, not in shapes/",
                        dir.display()
                    );
                };
                let (choice, est) = UpChoice::default_pair().resolve(a, b);
                let e = &est[2];
                pooled += (e.axis == *truth) as usize;
                alone += (est[0].axis == *truth) as usize;
                dflt += (choice.a.as_deref() == Some(*truth)) as usize;
                pn += 1;
                if e.axis != *truth {
                    println!(
                        "    pair {na} → {nb}: pooled {} ({})",
                        e.axis,
                        e.decided_by.as_str()
                    );
                }
            }
            println!(
                "{}: pairs: pooled up right on {pooled}/{pn} (`--up auto`); A's own estimate {alone}/{pn} (`--up-a auto`); \
                 A's up by default (pooled where the contacts decide, else +y) {dflt}/{pn}",
                dir.display()
            );
        }
    }
    println!(
        "all: up right on {ok}/{n}{}",
        if vit_ref.is_some() {
            format!("; against the reference: {ok_ref}/{n}")
        } else {
            String::new()
        }
    );
    Ok(ExitCode::SUCCESS)
}

fn bench_matches(
    dir: &Path,
    up: &str,
    up_b: Option<&str>,
    variants: &str,
    limit: Option<usize>,
    sample: usize,
) -> Result<ExitCode> {
    let ds = semmap::bench::Dataset::open(dir)?;
    struct V {
        name: String,
        settings: semmap::matching::MatchSettings,
        output: String,
    }
    let vs: Vec<V> = variants
        .split(',')
        .map(|v| {
            let t: Vec<&str> = v.split('/').collect();
            if t.len() != 4 && !(t.len() == 5 && t[4] == "orient") {
                bail!("variant {v}: expected SIZE/PxT/OUTPUT/LIGHTS[/orient]");
            }
            let lights = match t[3] {
                "colored" => semmap_render::LightColors::Colored,
                "white" => semmap_render::LightColors::White,
                o => bail!("variant {v}: lights {o}"),
            };
            Ok(V {
                name: v.to_string(),
                settings: semmap::matching::MatchSettings {
                    render: semmap_render::RenderSettings {
                        size: t[0].parse()?,
                        lights,
                        ..Default::default()
                    },
                    views: parse_grid(t[1])?,
                    up: if t.len() == 5 {
                        semmap::matching::UpChoice {
                            a: Some(up.to_string()),
                            b: None,
                            ..Default::default()
                        }
                    } else {
                        semmap::matching::UpChoice {
                            a: Some(up.to_string()),
                            b: Some(up_b.unwrap_or(up).to_string()),
                            ..Default::default()
                        }
                    },
                    ..Default::default()
                },
                output: t[2].to_string(),
            })
        })
        .collect::<Result<_>>()?;
    let model_path = semmap_onnx::default_model_path()?;
    let pairs = ds.first(limit);
    println!(
        "{:<28} {:<44} {:>8} {:>7} {:>7} {:>6} {:>5} {:>7} {:>7}",
        "variant", "pair", "matches", "median", "mean", "<10", "IoU", "align°", "s"
    );
    println!(
        "{:>28} (then 'face': unique face pairs at face centroids, the thesis' Table 4.2 measure)",
        ""
    );
    for v in &vs {
        let spec = semmap_onnx::ModelSpec {
            matching_output: v.output.clone(),
            ..semmap_onnx::ModelSpec::dinov2_default()
        };
        let mut vit = semmap_onnx::Vit::load(&model_path, spec, 0)?;
        let (mut med, mut mean, mut face_mean, mut secs) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (na, nb) in &pairs {
            let a = load_genus0(&ds.shape(na), None)?;
            let b = load_genus0(&ds.shape(nb), None)?;
            let ga = semmap::eval::load_vts(&ds.corres(na), a.vertices.len())?;
            let gb = semmap::eval::load_vts(&ds.corres(nb), b.vertices.len())?;
            let t = std::time::Instant::now();
            let set = semmap::matching::fuzzy_matches(&mut vit, &a, &b, &v.settings, |_, _, _| {})?;
            let dt = t.elapsed().as_secs_f64();
            let st = semmap::eval::stats(semmap::eval::match_errors(
                &set.matches,
                &a,
                &b,
                &ga,
                &gb,
                sample,
                0,
            )?);
            let faces = semmap::eval::face_pairs(&set.matches);
            let sf = semmap::eval::stats(semmap::eval::match_errors(
                &faces, &a, &b, &ga, &gb, sample, 0,
            )?);
            println!(
                "{:<28} {:<44} {:>8} {:>7.1} {:>7.1} {:>5.0}% {:>5.2} {:>7.0} {:>7.1}",
                v.name,
                format!("{na} → {nb}"),
                set.matches.len(),
                st.median,
                st.mean,
                100.0 * st.under_10,
                set.foreground_iou,
                set.alignment.as_ref().map_or(0.0, |a| a.degrees),
                dt
            );
            if let Some(o) = &set.orientation {
                println!(
                    "{:<28} ups found: A {} B {} (margin {:.3}, relative {:.3})",
                    "  orient",
                    o.up_a,
                    o.up_b,
                    o.margin.unwrap_or(f64::NAN),
                    o.relative_margin
                );
            }
            println!(
                "{:<28} {:<44} {:>8} {:>7.1} {:>7.1} {:>5.0}%",
                "  face",
                "",
                faces.len(),
                sf.median,
                sf.mean,
                100.0 * sf.under_10
            );
            med.push(st.median);
            mean.push(st.mean);
            face_mean.push(sf.mean);
            secs.push(dt);
        }
        let avg = |x: &[f64]| x.iter().sum::<f64>() / x.len().max(1) as f64;
        println!(
            "{:<28} {:<44} {:>8} {:>7.1} {:>7.1} {:>6} {:>5} {:>7} {:>7.1}   face mean {:.1}",
            v.name,
            "MEAN over pairs",
            "",
            avg(&med),
            avg(&mean),
            "",
            "",
            "",
            avg(&secs),
            avg(&face_mean)
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Mesh files named directly, or every mesh in a folder's `shapes/` (or the folder itself).
fn mesh_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let d = if p.join("shapes").is_dir() {
                p.join("shapes")
            } else {
                p.clone()
            };
            let mut v: Vec<PathBuf> = std::fs::read_dir(&d)
                .with_context(|| format!("{}", d.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    matches!(
                        p.extension().and_then(|e| e.to_str()),
                        Some("obj" | "ply" | "off")
                    )
                })
                .collect();
            v.sort();
            out.extend(v);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

fn bench_param(paths: &[PathBuf], slim_iterations: usize, json: Option<&Path>) -> Result<ExitCode> {
    let mut meshes = Vec::new();
    for p in mesh_files(paths)? {
        let (m, _) = mesh::load_mesh(&p)?;
        if mesh::validate::validate(&m).require_genus0(&p).is_err() {
            println!("skip {} (not a closed genus-0 surface)", p.display());
            continue;
        }
        meshes.push((
            p.file_stem()
                .map_or(String::new(), |s| s.to_string_lossy().into_owned()),
            m,
        ));
    }
    let rows = semmap::bench::param(&meshes, slim_iterations);
    let mut ok = Vec::new();
    for (r, (name, _)) in rows.into_iter().zip(&meshes) {
        match r {
            Ok(r) => ok.push(r),
            Err(e) => println!("{name}: FAILED: {e}"),
        }
    }
    let med = |f: &dyn Fn(&semmap::bench::ParamRow) -> f64| {
        semmap::eval::median(&mut ok.iter().map(f).collect::<Vec<_>>())
    };
    if !ok.is_empty() {
        println!(
            "median over {} shapes: cut {:.1} ms, Tutte {:.1} ms SD {:.2}, SLIM {:.1} ms SD {:.2} (max SD median: Tutte {:.1}, SLIM {:.1}); flipped total {}, seam error max {:.1e}",
            ok.len(),
            med(&|r| r.cut_ms),
            med(&|r| r.tutte_ms),
            med(&|r| r.tutte.sd_mean),
            med(&|r| r.slim_ms),
            med(&|r| r.slim.sd_mean),
            med(&|r| r.tutte.sd_max),
            med(&|r| r.slim.sd_max),
            ok.iter().map(|r| r.slim.flipped + r.tutte.flipped).sum::<usize>(),
            ok.iter().map(|r| r.slim.seam_error.max(r.tutte.seam_error)).fold(0.0, f64::max)
        );
    }
    if let Some(j) = json {
        mesh::write_atomic(j, serde_json::to_string_pretty(&ok)?.as_bytes())?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The stages after the matches: cones, cut and layouts, the distilled map.
struct MapRun {
    pick: semmap::param::ConePick,
    pa: semmap::param::SquareParam,
    pb: semmap::param::SquareParam,
    r: semmap::map::MapResult,
    /// B's neural surface fit, when one was used, and whether it came from the cache.
    surface: Option<(semmap_models::neural::FitReport, bool)>,
    /// Seconds for cones, cut + layouts, surface fit, map.
    seconds: [f64; 4],
}

fn map_from_matches(
    a: &mesh::Mesh,
    b: &mesh::Mesh,
    ms: &[semmap::matching::FuzzyMatch],
    cut: &CutOpts,
    ds: &semmap_models::distil::DistilSettings,
    quiet: bool,
    cached_cones: Option<semmap::param::ConePick>,
    neural: Option<(
        &semmap_models::neural::NeuralSettings,
        &semmap::cache::StageCache,
        &semmap::cache::Key,
    )>,
) -> Result<MapRun> {
    let (cs, ls) = cut.settings();
    let t = std::time::Instant::now();
    let options = match cached_cones {
        Some(pick) => vec![pick],
        None => semmap::param::pick_cone_options(a, b, ms, &cs, CONE_OPTIONS)
            .context("picking cones")?,
    };
    let t_cones = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let (ta, tb) = (mesh::Topology::new(a), mesh::Topology::new(b));
    let (pick, pa, pb) = semmap::param::param_pair_options((a, &ta), (b, &tb), &options, &ls)
        .context("cut and layout")?;
    let t_param = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let surface = match neural {
        None => None,
        Some((ns, cache, key)) => {
            let mut k = semmap::cache::Key::new("surface_b");
            k.add(key.hex().as_bytes())
                .add(serde_json::to_string(&pick.b)?.as_bytes())
                .add(format!("{cut:?}").as_bytes())
                .add(serde_json::to_string(ns)?.as_bytes());
            let cached = cache
                .get::<semmap_models::neural::FitReport>("surface_b", &k)
                .and_then(|(bytes, rep)| {
                    semmap_models::neural::NeuralSurface::from_bytes(
                        &bytes,
                        ns,
                        semmap_models::device(),
                    )
                    .ok()
                    .map(|f| (f, rep))
                });
            match cached {
                Some((f, rep)) => Some((f, rep, true)),
                None => {
                    let bar = step_bar(quiet, ns.iterations, "B's neural surface");
                    let (f, rep) = semmap::surfaces::fit_for_map(b, &pb, ns, &mut |it, loss| {
                        bar.set_position(it as u64);
                        bar.set_message(format!("{loss:.3e}"));
                    })?;
                    bar.finish_and_clear();
                    cache.put("surface_b", &k, &f.to_bytes()?, &rep)?;
                    Some((f, rep, false))
                }
            }
        }
    };
    if let Some((_, rep, hit)) = &surface {
        tracing::info!(
            "B's neural surface ({}): mean error {:.2}‰ of the diagonal, max {:.1}‰, seam {:.2}‰",
            if *hit { "cached" } else { "fitted" },
            1e3 * rep.mean_error,
            1e3 * rep.max_error,
            1e3 * rep.seam_error
        );
    }
    let t_surface = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(ds.iterations as u64)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "map {bar:40} {pos}/{len} steps, loss {msg} (eta {eta})",
        )
        .expect("template"),
    );
    let (_, r) = semmap::map::map_pair(
        a,
        b,
        &pa,
        &pb,
        ms,
        ds,
        surface.as_ref().map(|s| &s.0),
        &mut |it, loss| {
            bar.set_position(it as u64);
            bar.set_message(format!("{loss:.3e}"));
        },
    )?;
    bar.finish_and_clear();
    Ok(MapRun {
        pick,
        pa,
        pb,
        r,
        surface: surface.map(|(_, rep, hit)| (rep, hit)),
        seconds: [t_cones, t_param, t_surface, t.elapsed().as_secs_f64()],
    })
}

/// A progress bar over training steps (hidden when quiet).
fn step_bar(quiet: bool, steps: usize, what: &str) -> indicatif::ProgressBar {
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(steps as u64)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{what} {{bar:40}} {{pos}}/{{len}} steps, loss {{msg}} (eta {{eta}})"
        ))
        .expect("template"),
    );
    bar
}

/// Cone choices tried, in rank order, until both layouts are bijective (each failure costs ~50 ms).
const CONE_OPTIONS: usize = 10;

fn cut_cmd(
    a_path: &Path,
    b_path: Option<&Path>,
    matches: Option<&Path>,
    out: &Path,
    o: &CutOpts,
) -> Result<ExitCode> {
    use semmap::param::SquareParam;
    let t0 = std::time::Instant::now();
    let a = load_genus0(a_path, None)?;
    let b = match b_path {
        Some(p) => Some(load_genus0(p, None)?),
        None => None,
    };
    let fuzzy = match (&b, matches) {
        (Some(b), Some(m)) => Some(load_pair_matches(m, &a, b)?),
        (Some(_), None) => bail!("semmap cut A B needs --matches FILE (from semmap matches)"),
        (None, Some(_)) => bail!("--matches needs both shapes: semmap cut A B --matches FILE"),
        (None, None) => None,
    };
    let (cs, ls) = o.settings();
    // With matches: cone choices for the pair; alone: SquareParam::for_shape spreads its own.
    let options = match (&b, &fuzzy) {
        (Some(b), Some(ms)) => Some(
            semmap::param::pick_cone_options(&a, b, ms, &cs, CONE_OPTIONS)
                .context("picking cones")?,
        ),
        _ => None,
    };
    let t_cones = t0.elapsed().as_secs_f64();
    let t1 = std::time::Instant::now();
    let ta = mesh::Topology::new(&a);
    let mut pick = None;
    let (pa, pb) = match (&b, &options) {
        (Some(b), Some(options)) => {
            let (p, pa, pb) = semmap::param::param_pair_options(
                (&a, &ta),
                (b, &mesh::Topology::new(b)),
                options,
                &ls,
            )
            .context("cut and layout of the pair")?;
            pick = Some(p);
            (pa, Some(pb))
        }
        _ => (
            SquareParam::for_shape(&a, &ta, &ls)
                .with_context(|| format!("{}", a_path.display()))?,
            None,
        ),
    };
    let t_param = t1.elapsed().as_secs_f64();
    std::fs::create_dir_all(out)
        .with_context(|| format!("{}: cannot create the output folder", out.display()))?;
    mesh::write_atomic(&out.join("a_cut.obj"), pa.obj_with_uv(&a).as_bytes())?;
    let mut items = vec![(&a, &pa)];
    if let (Some(b), Some(pb)) = (&b, &pb) {
        mesh::write_atomic(&out.join("b_cut.obj"), pb.obj_with_uv(b).as_bytes())?;
        items.push((b, pb));
    }
    let png = semmap::param::draw::layouts_png(&items, 768)
        .map_err(|e| anyhow::anyhow!("layout picture: {e}"))?;
    mesh::write_atomic(&out.join("layouts.png"), &png)?;
    let shape_json = |p: &SquareParam, path: &Path| {
        serde_json::json!({
            "path": path.display().to_string(),
            "cones": p.cut.cones,
            "path_to_a": p.cut.path_a,
            "path_to_c": p.cut.path_c,
            "cut_vertices": p.cut.n_vertices(),
            "layout": p.report,
        })
    };
    let mut j = serde_json::json!({
        "a": shape_json(&pa, a_path),
        "settings": { "cones": cs, "layout": ls },
        "seconds": { "cones": t_cones, "cut_and_layout": t_param },
    });
    if let (Some(pb), Some(bp)) = (&pb, b_path) {
        j["b"] = shape_json(pb, bp);
    }
    if let Some(p) = &pick {
        j["pick"] = serde_json::to_value(p)?;
    }
    mesh::write_atomic(
        &out.join("cones.json"),
        serde_json::to_string_pretty(&j)?.as_bytes(),
    )?;
    for (name, p) in [("A", Some(&pa)), ("B", pb.as_ref())] {
        if let Some(p) = p {
            let r = &p.report;
            println!(
                "{name}: cones root {} a {} c {}; symmetric Dirichlet mean {:.2} (Tutte {:.2}), max {:.1}; {} SLIM iterations; flipped {}; seam error {:.1e}",
                p.cut.cones.root, p.cut.cones.a, p.cut.cones.c, r.sd_mean, r.sd_tutte_mean, r.sd_max, r.slim_iterations, r.flipped, r.seam_error
            );
        }
    }
    if let Some(p) = &pick {
        println!(
            "cone pairs: match counts {:?}, distances {:.2?} (÷ √area; τ = {:.2})",
            p.counts, p.distances, p.tau
        );
    }
    println!(
        "cones {t_cones:.2} s, cut + layout {t_param:.2} s; wrote {}",
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

fn bench_cones(dir: &Path, matches_dir: &Path, patches: &str) -> Result<ExitCode> {
    use semmap::matching::FuzzyMatch;
    use semmap::param::{pick_cones, ConeSettings};
    let ds = semmap::bench::Dataset::open(dir)?;
    let variants: Vec<usize> = patches
        .split(',')
        .map(|s| s.trim().parse())
        .collect::<Result<_, _>>()?;
    let mut errs: Vec<Vec<f64>> = vec![Vec::new(); variants.len()];
    let mut all_ok = vec![0usize; variants.len()];
    let mut n_pairs = 0;
    println!(
        "{:<50} {}",
        "pair",
        variants
            .iter()
            .map(|p| format!("{:>24}", format!("patches {p}")))
            .collect::<String>()
    );
    for (i, (na, nb)) in ds.pairs.iter().enumerate() {
        let mf = matches_dir.join(format!("{}", i + 1)).join("matches.bin");
        if !mf.exists() {
            continue;
        }
        let ms = semmap::matching::load_matches(&mf)?;
        let (a, _) = mesh::load_mesh(&ds.shape(na))?;
        let (b, _) = mesh::load_mesh(&ds.shape(nb))?;
        let ga = semmap::eval::load_vts(&ds.corres(na), a.vertices.len())?;
        let gb = semmap::eval::load_vts(&ds.corres(nb), b.vertices.len())?;
        let (ta, tb) = (mesh::Topology::new(&a), mesh::Topology::new(&b));
        let at = |m: &mesh::Mesh, t: &mesh::Topology, v: u32| {
            mesh::SurfacePoint::Vertex(v)
                .in_face(m, t)
                .map(|(f, b)| (f, b.map(|x| x as f32)))
                .context("vertex without faces")
        };
        let mut row = format!("{:<50}", format!("{na} → {nb} ({} matches)", ms.len()));
        for (k, &p) in variants.iter().enumerate() {
            let pick = pick_cones(
                &a,
                &b,
                &ms,
                &ConeSettings {
                    patches: p,
                    ..Default::default()
                },
            )?;
            let mut cm = Vec::new();
            for (va, vb) in [
                (pick.a.root, pick.b.root),
                (pick.a.a, pick.b.a),
                (pick.a.c, pick.b.c),
            ] {
                let ((fa, ba), (fb, bb)) = (at(&a, &ta, va)?, at(&b, &tb, vb)?);
                cm.push(FuzzyMatch {
                    face_a: fa,
                    bary_a: ba,
                    face_b: fb,
                    bary_b: bb,
                    view: 0,
                    similarity: 1.0,
                });
            }
            let e = semmap::eval::match_errors(&cm, &a, &b, &ga, &gb, 3, 0)?;
            if e.iter().all(|&x| x < 10.0) {
                all_ok[k] += 1;
            }
            row += &format!(
                "{:>24}",
                format!("{:.0} {:.0} {:.0} (τ {:.2})", e[0], e[1], e[2], pick.tau)
            );
            errs[k].extend(e);
        }
        println!("{row}");
        n_pairs += 1;
    }
    for (k, &p) in variants.iter().enumerate() {
        let e = &errs[k];
        let under = e.iter().filter(|&&x| x < 10.0).count();
        println!(
            "patches {p}: cone error median {:.1}, mean {:.1} (×100/√area); {under}/{} cones under 10; {}/{n_pairs} pairs with all three under 10",
            semmap::eval::median(&mut e.clone()),
            e.iter().sum::<f64>() / e.len().max(1) as f64,
            e.len(),
            all_ok[k]
        );
    }
    Ok(ExitCode::SUCCESS)
}

#[allow(clippy::too_many_arguments)]
fn map_cmd(
    a_path: &Path,
    b_path: &Path,
    matches: &Path,
    out: &Path,
    (o, so): (&CutOpts, &SurfaceOpts),
    iterations: usize,
    (no_filter, autograd_jacobian, w_smooth, w_seam): (bool, bool, Option<f64>, Option<f64>),
    seed: u64,
    gt: Option<(&Path, &Path)>,
    threads: usize,
) -> Result<ExitCode> {
    let t0 = std::time::Instant::now();
    if threads > 0 {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build_global()
            .ok();
    }
    semmap_models::set_threads(threads);
    so.apply_device()?;
    let a = load_genus0(a_path, None)?;
    let b = load_genus0(b_path, None)?;
    let ms = load_pair_matches(matches, &a, &b)?;
    let gt = match gt {
        Some((ga, gb)) => Some(load_gt(ga, gb, &a, &b)?),
        None => None,
    };
    let mut ds = semmap_models::distil::DistilSettings {
        iterations,
        seed,
        jacobian_by_differences: !autograd_jacobian,
        ..Default::default()
    };
    if no_filter {
        ds.filter_at.clear();
    }
    if let Some(w) = w_smooth {
        ds.w_smooth = w;
    }
    if let Some(w) = w_seam {
        ds.w_seam = w;
    }
    let MapRun {
        pick,
        pa,
        pb,
        r,
        surface,
        seconds: [t_cones, t_param, t_surface, t_map],
    } = {
        let ns = so.settings()?;
        let cache = semmap::cache::StageCache::new(out, true);
        let mut key = semmap::cache::Key::new("mesh");
        key.add_file(b_path)?;
        map_from_matches(
            &a,
            &b,
            &ms,
            o,
            &ds,
            false,
            None,
            ns.as_ref().map(|ns| (ns, &cache, &key)),
        )?
    };
    let acc = match &gt {
        Some((ga, gb)) => Some(semmap::map::accuracy(&b, &r.a_to_b, ga, gb, 1000, 0)?),
        None => None,
    };
    std::fs::create_dir_all(out)
        .with_context(|| format!("{}: cannot create the output folder", out.display()))?;
    semmap::map::write_table(&out.join("a_to_b.txt"), &r.a_to_b)?;
    semmap::map::write_table(&out.join("b_to_a.txt"), &r.b_to_a)?;
    let j = serde_json::json!({
        "a": a_path.display().to_string(), "b": b_path.display().to_string(),
        "cones": pick, "layout_a": pa.report, "layout_b": pb.report,
        "inv_percent": r.inv_percent, "inv_jacobian_percent": r.inv_jacobian_percent, "bij": r.bij, "inverse_residual_max": r.inverse_residual_max,
        "inverse_failures": r.inverse_failures,
        "acc_x100": acc, "training": r.training, "settings": ds,
        "surface_b": surface.as_ref().map(|(rep, hit)| serde_json::json!({ "fit": rep, "cached": hit })),
        "seconds": { "cones": t_cones, "cut_and_layout": t_param, "surface": t_surface, "map": t_map, "total": t0.elapsed().as_secs_f64() },
    });
    mesh::write_atomic(
        &out.join("map.json"),
        serde_json::to_string_pretty(&j)?.as_bytes(),
    )?;
    println!(
        "matches {} → kept {}; Inv {:.2}% (continuous map: {:.2}%); Bij {:.4}; inverse residual max {:.1e} ({} over 1e-4){}; cones {t_cones:.1} s, layouts {t_param:.1} s, map {t_map:.1} s",
        r.training.matches_in,
        r.training.matches_kept,
        r.inv_percent,
        r.inv_jacobian_percent,
        r.bij,
        r.inverse_residual_max,
        r.inverse_failures,
        acc.map_or(String::new(), |a| format!("; Acc median {:.1} mean {:.1} (×100/√area)", a.median, a.mean)),
    );
    Ok(ExitCode::SUCCESS)
}

/// Fuzzy matches of two loaded (and oriented) meshes with the given options: the ViT is loaded and
/// checked first, then renders, features and matches run with a progress bar.
fn compute_matches(
    a: &mesh::Mesh,
    b: &mesh::Mesh,
    o: &MatchOpts,
) -> Result<semmap::matching::MatchSet> {
    let plan = MatchPlan::new(o)?;
    run_matches(a, b, o, plan, false)
}

/// What the matching stage will run with: the model, its spec and the stage settings.
struct MatchPlan {
    model_path: PathBuf,
    spec: semmap_onnx::ModelSpec,
    settings: semmap::matching::MatchSettings,
}

impl MatchPlan {
    fn new(o: &MatchOpts) -> Result<Self> {
        let model_path = match &o.model {
            Some(p) => p.clone(),
            None => semmap_onnx::default_model_path()?,
        };
        let mut spec = semmap_onnx::ModelSpec::for_model(&model_path, o.model_spec.as_deref())?;
        if let Some(m) = &o.match_output {
            spec.matching_output = m.clone();
        }
        Ok(MatchPlan {
            model_path,
            spec,
            settings: match_settings(o)?,
        })
    }

    /// The cache key of the matching stage: both meshes' files, the model file and spec, the settings.
    fn key(&self, a: &Path, b: &Path) -> Result<semmap::cache::Key> {
        let mut k = semmap::cache::Key::new("matches");
        k.add_file(a)?.add_file(b)?.add_file(&self.model_path)?;
        k.add(format!("{:?}", self.spec).as_bytes())
            .add(format!("{:?}", self.settings).as_bytes());
        Ok(k)
    }
}

fn run_matches(
    a: &mesh::Mesh,
    b: &mesh::Mesh,
    o: &MatchOpts,
    plan: MatchPlan,
    quiet: bool,
) -> Result<semmap::matching::MatchSet> {
    if o.threads > 0 {
        rayon::ThreadPoolBuilder::new()
            .num_threads(o.threads)
            .build_global()
            .ok();
    }
    let MatchPlan {
        model_path,
        spec,
        settings,
    } = plan;
    let views = settings.views;
    let mut vit = semmap_onnx::Vit::load(&model_path, spec, o.threads)?;
    let bar = indicatif::ProgressBar::new((views.0 * views.1) as u64).with_style(
        indicatif::ProgressStyle::with_template(
            "{msg} {bar:40} {pos}/{len} view pairs  {elapsed} (eta {eta})",
        )
        .expect("template"),
    );
    if quiet {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    bar.set_message("orienting, then matching");
    let set = semmap::matching::fuzzy_matches(&mut vit, a, b, &settings, |_, k, _| {
        bar.set_message("matching");
        bar.set_position(k as u64)
    })?;
    bar.finish_and_clear();
    warn_orientation(&set, o);
    Ok(set)
}

fn match_settings(o: &MatchOpts) -> Result<semmap::matching::MatchSettings> {
    let views = parse_grid(&o.views)?;
    let settings = semmap::matching::MatchSettings {
        render: semmap_render::RenderSettings {
            size: o.size,
            lights: match o.lights {
                Lights::Colored => semmap_render::LightColors::Colored,
                Lights::White => semmap_render::LightColors::White,
            },
            ..Default::default()
        },
        views,
        align_size: o.align_size,
        gbuffer_mask: o.gbuffer_mask,
        align_gbuffer_mask: !o.align_pca_mask,
        skip_alignment: o.no_align,
        up: up_choice(o),
        ..Default::default()
    };
    Ok(settings)
}

/// Warn about an uncertain orientation (the user sees it; report.json has the numbers); by default,
/// say when A was turned by the pooled up estimate, or taken as given (+y) while its own ground
/// supports clearly point elsewhere.
fn warn_orientation(set: &semmap::matching::MatchSet, o: &MatchOpts) {
    use semmap::upright::Decided;
    if let Some(or) = &set.orientation {
        if let (true, Some(own), Some(pooled)) =
            (up_by_default(o), or.estimates.first(), or.estimates.get(2))
        {
            if or.up_a != "+y" {
                eprintln!(
                    "note: A's up axis taken as {} from both shapes' ground supports (decided by {}); --up-a +y keeps A as given",
                    or.up_a,
                    pooled.decided_by.as_str()
                );
            } else if pooled.is_weak() && own.decided_by == Decided::Supports && own.axis != "+y" {
                eprintln!(
                    "note: A is taken as given (+y up): the two shapes' ground supports do not decide, but A's alone say it stands on {}: if the map looks wrong, try --up-a auto",
                    own.axis
                );
            }
        }
        tracing::info!(up_a = %or.up_a, up_b = %or.up_b, margin = ?or.margin, relative_margin = or.relative_margin, "orientation");
        let low = semmap::matching::Orientation::LOW_MARGIN;
        if let Some(m) = or.margin.filter(|&m| m < low) {
            let est = |k: usize| or.estimates.get(k).map_or("?", |e| e.axis.as_str());
            eprintln!(
                "warning: near tie between up axes (A {}, B {}; score margin {m:.3} < {low}): if the map looks wrong, give --up-a/--up-b (the ground-support estimate says A {}, B {})",
                or.up_a, or.up_b, est(0), est(1)
            );
        }
    }
}

/// The up axes from `--up`, `--up-a`, `--up-b`. Without any: A's estimated from both shapes'
/// ground supports where they decide, else taken as given (+y), unless `--orient-both` (searched)
/// or `--no-orient` / `--no-align` (as given); B's searched unless `--no-orient` (+y). `--up` alone says both
/// shapes share one up axis (`--up auto`: estimated from both shapes pooled, weak or not).
fn up_choice(o: &MatchOpts) -> semmap::matching::UpChoice {
    use semmap::matching::UpChoice;
    if up_by_default(o) {
        return UpChoice::default_pair();
    }
    let given = |x: &Option<String>| x.clone().or_else(|| o.up.clone());
    UpChoice {
        a: given(&o.up_a).or_else(|| (!o.orient_both).then(|| "+y".to_string())),
        b: given(&o.up_b).or_else(|| o.no_orient.then(|| "+y".to_string())),
        pooled: o.up.is_some() && o.up_a.is_none() && o.up_b.is_none(),
        weak: None,
    }
}

/// No option about up axes or the search: `UpChoice::default_pair` applies. (With --no-align both
/// shapes are taken as aligned already, so A stays as given then.)
fn up_by_default(o: &MatchOpts) -> bool {
    o.up.is_none()
        && o.up_a.is_none()
        && o.up_b.is_none()
        && !o.orient_both
        && !o.no_orient
        && !o.no_align
}

/// Every given up axis names one of the six (checked before any heavy work).
fn check_up(o: &MatchOpts) -> Result<()> {
    for x in [&o.up, &o.up_a, &o.up_b].into_iter().flatten() {
        if x != "auto" && semmap::up_rotation(x).is_none() {
            bail!("--up {x}: expected +y, -y, +z, -z, +x, -x or auto");
        }
    }
    Ok(())
}

/// `semmap A B`: every stage, inputs checked first, outputs written only at the end (atomically).
fn pair_cmd(p: &PairArgs) -> Result<ExitCode> {
    let (a_path, b_path) = match (&p.a, &p.b) {
        (Some(a), Some(b)) => (a.as_path(), b.as_path()),
        _ => bail!("semmap A B: two mesh files are needed"),
    };
    let o = &p.matching;
    let t0 = std::time::Instant::now();
    let mut times = serde_json::Map::new();
    let lap = |times: &mut serde_json::Map<String, serde_json::Value>,
               name: &str,
               t: &mut std::time::Instant| {
        times.insert(
            name.to_string(),
            serde_json::json!(t.elapsed().as_secs_f64()),
        );
        *t = std::time::Instant::now();
    };
    let mut t = std::time::Instant::now();
    // Inputs first: both meshes (as given, and turned upright for the renders), ground truth.
    check_up(o)?;
    let a = load_genus0(a_path, None)?;
    let b = load_genus0(b_path, None)?;
    let gt = match (&o.gt_a, &o.gt_b) {
        (Some(ga), Some(gb)) => Some(load_gt(ga, gb, &a, &b)?),
        (None, None) => None,
        _ => bail!("--gt-a and --gt-b go together"),
    };
    if o.threads > 0 {
        rayon::ThreadPoolBuilder::new()
            .num_threads(o.threads)
            .build_global()
            .ok();
    }
    semmap_models::set_threads(o.threads);
    p.surface.apply_device()?;
    let plan = MatchPlan::new(o)?;
    let cache = semmap::cache::StageCache::new(&p.out, !p.no_cache);
    let mkey = plan.key(a_path, b_path)?;
    let ckey = {
        let mut k = semmap::cache::Key::new("cones");
        k.add(mkey.hex().as_bytes())
            .add(format!("{:?}", p.cut).as_bytes());
        k
    };
    lap(&mut times, "load", &mut t);
    use semmap::cache::Outcome;
    let off_or = |hit: bool| {
        if !cache.enabled() {
            Outcome::Off
        } else if hit {
            Outcome::Hit
        } else {
            Outcome::Miss
        }
    };
    let (set, matches_cache) = match cache.get_matches(&mkey) {
        Some(set) => {
            if !p.quiet {
                eprintln!(
                    "fuzzy matches: reused from {} ({} matches)",
                    p.out.join("cache").display(),
                    set.matches.len()
                );
            }
            warn_orientation(&set, o);
            (set, Outcome::Hit)
        }
        None => {
            let set = run_matches(&a, &b, o, plan, p.quiet)?;
            cache.put_matches(&mkey, &set)?;
            (set, off_or(false))
        }
    };
    lap(&mut times, "matches", &mut t);
    let (cs, ls) = p.cut.settings();
    let ds = semmap_models::distil::DistilSettings {
        iterations: p.iterations,
        seed: p.seed,
        ..Default::default()
    };
    let cached_cones: Option<semmap::param::ConePick> = cache.get_json("cones", &ckey);
    let cones_cache = off_or(cached_cones.is_some());
    let MapRun {
        pick,
        pa,
        pb,
        r,
        surface,
        seconds,
    } = {
        let ns = p.surface.settings()?;
        map_from_matches(
            &a,
            &b,
            &set.matches,
            &p.cut,
            &ds,
            p.quiet,
            cached_cones,
            ns.as_ref().map(|ns| (ns, &cache, &mkey)),
        )?
    };
    if cones_cache == Outcome::Miss {
        cache.put_json("cones", &ckey, &pick)?;
    }
    for (name, secs) in ["cones", "cut_and_layout", "surface", "map"]
        .into_iter()
        .zip(seconds)
    {
        times.insert(name.to_string(), serde_json::json!(secs));
    }
    t = std::time::Instant::now();
    let acc = match &gt {
        Some((ga, gb)) => Some(semmap::map::accuracy(&b, &r.a_to_b, ga, gb, 1000, 0)?),
        None => None,
    };
    if acc.is_some() {
        // Scoring against ground truth (Steiner geodesics on B) is not part of making the map.
        lap(&mut times, "evaluate", &mut t);
    }
    // Colours: A by position (its bounding box as RGB), carried to B through b_to_a.
    let (lo, hi) = a.bounds();
    let col_a: Vec<[f64; 3]> = a
        .vertices
        .iter()
        .map(|v| [0, 1, 2].map(|k| (v[k] - lo[k]) / (hi[k] - lo[k]).max(1e-12)))
        .collect();
    let col_b: Vec<[f64; 3]> = r
        .b_to_a
        .iter()
        .map(|im| {
            let f = a.faces[im.face as usize];
            [0, 1, 2].map(|k| {
                (0..3)
                    .map(|c| im.bary[c] * col_a[f[c] as usize][k])
                    .sum::<f64>()
            })
        })
        .collect();
    let to_u8 = |c: &[[f64; 3]]| -> Vec<[u8; 3]> {
        c.iter()
            .map(|x| x.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8))
            .collect()
    };
    std::fs::create_dir_all(&p.out)
        .with_context(|| format!("{}: cannot create the output folder", p.out.display()))?;
    semmap::matching::save_matches(&p.out.join("matches.bin"), &set.matches)?;
    semmap::map::write_table(&p.out.join("a_to_b.txt"), &r.a_to_b)?;
    semmap::map::write_table(&p.out.join("b_to_a.txt"), &r.b_to_a)?;
    mesh::save_ply(&p.out.join("a.ply"), &a, Some(&to_u8(&col_a)))?;
    mesh::save_ply(&p.out.join("b.ply"), &b, Some(&to_u8(&col_b)))?;
    let png = semmap::param::draw::layouts_png(&[(&a, &pa), (&b, &pb)], 768)
        .map_err(|e| anyhow::anyhow!("layout picture: {e}"))?;
    mesh::write_atomic(&p.out.join("layouts.png"), &png)?;
    let (rot_a, rot_b) = set
        .orientation
        .as_ref()
        .map_or((semmap_render::IDENTITY, semmap_render::IDENTITY), |o| {
            (o.rotation_a, o.rotation_b)
        });
    let name = |x: &Path| {
        x.file_name()
            .map_or(x.display().to_string(), |n| n.to_string_lossy().to_string())
    };
    let up_of = |k: usize| {
        set.orientation.as_ref().map_or("+y".to_string(), |o| {
            if k == 0 {
                o.up_a.clone()
            } else {
                o.up_b.clone()
            }
        })
    };
    let panels = [
        semmap::picture::Panel {
            mesh: &a,
            rotation: rot_a,
            colors: &col_a,
            cones: pick.a.as_array(),
            cuts: vec![&pa.cut.path_a, &pa.cut.path_c],
            label: format!("A {} (up {}): colours by position", name(a_path), up_of(0)),
        },
        semmap::picture::Panel {
            mesh: &b,
            rotation: rot_b,
            colors: &col_b,
            cones: pick.b.as_array(),
            cuts: vec![&pb.cut.path_a, &pb.cut.path_c],
            label: format!(
                "B {} (up {}): A's colours through the map",
                name(b_path),
                up_of(1)
            ),
        },
    ];
    let secs = |k: &str| times.get(k).and_then(|v| v.as_f64()).unwrap_or(0.0);
    let footer = vec![
        format!(
            "times: matches {:.1}s ({}), cones {:.1}s, cut+layout {:.1}s, map {:.1}s",
            secs("matches"),
            match matches_cache {
                Outcome::Hit => "cached",
                _ => "computed",
            },
            seconds[0],
            seconds[1],
            seconds[3]
        ),
        format!(
            "{} fuzzy matches, {} kept; Inv {:.2}%, Bij {:.4}{}",
            set.matches.len(),
            r.training.matches_kept,
            r.inv_percent,
            r.bij,
            acc.as_ref().map_or(String::new(), |x| format!(
                "; Acc {:.1} (x100/sqrt area)",
                x.mean
            ))
        ),
        "dots: cones (red root, green a, blue c); dark lines: the cut".to_string(),
    ];
    let png = semmap::picture::summary_png(&panels, 4, 256, &footer)
        .map_err(|e| anyhow::anyhow!("summary picture: {e}"))?;
    mesh::write_atomic(&p.out.join("summary.png"), &png)?;
    lap(&mut times, "write", &mut t);
    let input = |path: &Path, m: &mesh::Mesh| {
        let v = validate(m);
        serde_json::json!({ "path": path.display().to_string(), "vertices": m.vertices.len(), "faces": m.faces.len(), "genus": v.genus })
    };
    let report = serde_json::json!({
        "inputs": { "a": input(a_path, &a), "b": input(b_path, &b) },
        "settings": {
            "model": o.model.as_ref().map_or("default (DinoV2 ViT-S/14)".to_string(), |m| m.display().to_string()),
            "views": o.views, "size": o.size, "align_size": o.align_size, "up": up_choice(o),
            "cones": cs, "layout": ls, "map": ds, "seed": p.seed,
            "surface_b": p.surface.settings()?.map_or(serde_json::json!("pl"), |n| serde_json::json!({ "neural": n })),
        },
        "surface_b": surface.as_ref().map(|(rep, hit)| serde_json::json!({ "fit": rep, "cached": hit })),
        "seconds": times,
        "seconds_total": t0.elapsed().as_secs_f64(),
        "cache": { "matches": matches_cache, "cones": cones_cache, "key": mkey.hex() },
        "fuzzy_matches": set.matches.len(),
        "kept_matches": r.training.matches_kept,
        "alignment": set.alignment,
        "orientation": set.orientation,
        "cones": { "a": pick.a, "b": pick.b, "match_counts": pick.counts, "distances": pick.distances, "tau": pick.tau },
        "metrics": {
            "inv_percent": r.inv_percent,
            "inv_jacobian_percent": r.inv_jacobian_percent,
            "bij": r.bij,
            "inverse_failures": r.inverse_failures,
            "layout_sd_mean": [pa.report.sd_mean, pb.report.sd_mean],
            "acc_x100": acc,
        },
    });
    mesh::write_atomic(
        &p.out.join("report.json"),
        serde_json::to_string_pretty(&report)?.as_bytes(),
    )?;
    println!(
        "{} → {}: {}{} fuzzy matches, {} kept; Inv {:.2}% (continuous {:.2}%); Bij {:.4}{}; {:.0} s (matches {:.0} s, map {:.0} s); wrote {}",
        a_path.display(),
        b_path.display(),
        set.orientation.as_ref().map_or(String::new(), |o| format!("up A {} / B {}, B turned {:.0}°; ", o.up_a, o.up_b, o.alignment.degrees)),
        set.matches.len(),
        r.training.matches_kept,
        r.inv_percent,
        r.inv_jacobian_percent,
        r.bij,
        acc.map_or(String::new(), |x| format!("; Acc mean {:.1} (×100/√area)", x.mean)),
        t0.elapsed().as_secs_f64(),
        report["seconds"]["matches"].as_f64().unwrap_or(0.0),
        report["seconds"]["map"].as_f64().unwrap_or(0.0),
        p.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
