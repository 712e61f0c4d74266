//! The `semmap` command line.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use semmap::mesh::{self, shapes, validate, ValidationReport};

#[derive(Parser)]
#[command(name = "semmap", version, about = "Automatic semantic surface maps between 3D shapes")]
struct Cli {
    /// More log output (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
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
    /// Check that the engines are installed and load: Embree, ONNX Runtime + the default ViT, libtorch.
    Doctor,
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
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| level.into());
    use std::io::IsTerminal;
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .init();
    match run(cli.command) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(cmd: Command) -> Result<ExitCode> {
    match cmd {
        Command::Check { meshes, json } => check(&meshes, json),
        Command::Shape { kind, out, subdivisions } => {
            let m = match kind {
                ShapeKind::Sphere => shapes::icosphere(subdivisions),
                ShapeKind::Blob => shapes::blob(subdivisions),
                ShapeKind::Box => shapes::cuboid(1.0, 0.6, 0.4),
                ShapeKind::Torus => shapes::torus(48, 24, 1.0, 0.35),
            };
            save_mesh(&out, &m)?;
            println!("wrote {} ({} vertices, {} faces)", out.display(), m.vertices.len(), m.faces.len());
            Ok(ExitCode::SUCCESS)
        }
        Command::Doctor => doctor(),
    }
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
                    println!("{}", serde_json::json!({ "path": path, "ok": false, "error": e.to_string() }));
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
    Ok(if all_ok { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

fn print_report(path: &Path, r: &ValidationReport, polygons: usize) {
    println!("{}", path.display());
    println!("  vertices {}  faces {}  edges {}", r.vertices, r.faces, r.edges);
    if polygons > 0 {
        println!("  polygons fan-triangulated {polygons}");
    }
    let genus = r.genus.map_or("-".to_string(), |g| g.to_string());
    println!("  components {}  euler {}  genus {}", r.components, r.euler_characteristic, genus);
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
    tracer.intersect(&[semmap_render::Ray::new([0.2, 0.2, 1.0], [0.0, 0.0, -1.0])], &mut hit);
    if hit[0].is_none() {
        bail!("Embree: a ray through a triangle missed it");
    }
    println!("embree      ok");
    // ONNX Runtime and the default ViT.
    let lib = semmap_onnx::runtime_library().context("ONNX Runtime library not configured (run scripts/setup.sh)")?;
    let model_path = semmap_onnx::default_model_path()?;
    let model = semmap_onnx::OnnxModel::load(&model_path, 0)?;
    let outs: Vec<&str> = model.outputs().iter().map(|o| o.name.as_str()).collect();
    println!("onnxruntime ok  {}", lib.display());
    println!("default ViT ok  {} (outputs {})", model_path.display(), outs.join(", "));
    // libtorch.
    semmap_models::seed(0);
    let t = semmap_models::tch_version_probe();
    if (t - 5.0).abs() > 1e-6 {
        bail!("libtorch computed trace {t}, expected 5");
    }
    println!("libtorch    ok");
    Ok(ExitCode::SUCCESS)
}
