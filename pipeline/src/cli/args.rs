//! The command-line arguments (clap): the pair command, the subcommands and their option groups.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Parser, Subcommand, ValueEnum};

#[derive(Parser)]
#[command(
    name = "semmap",
    version,
    about = "Automatic semantic surface maps between 3D shapes",
    long_about = "Automatic semantic surface maps between 3D shapes.\n\n`semmap A B --out DIR` maps A onto B and back: fuzzy ViT matches, cones, cut, square layouts, the distilled map; it writes DIR/a_to_b.txt, DIR/b_to_a.txt, DIR/report.json and DIR/a.ply, DIR/b.ply (A's colours carried to B). The subcommands run single stages.",
    args_conflicts_with_subcommands = true
)]
pub(crate) struct Cli {
    /// More log output (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub(crate) verbose: u8,
    #[command(subcommand)]
    pub(crate) command: Option<Command>,
    #[command(flatten)]
    pub(crate) pair: PairArgs,
}

/// `semmap A B`: the whole map.
#[derive(clap::Args, Clone)]
pub(crate) struct PairArgs {
    /// Source mesh (.obj, .ply, .off; closed genus 0).
    pub(crate) a: Option<PathBuf>,
    /// Target mesh.
    pub(crate) b: Option<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "out/semmap")]
    pub(crate) out: PathBuf,
    /// Training iterations of the map h.
    #[arg(long, default_value_t = 2000)]
    pub(crate) iterations: usize,
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Only errors, warnings and the final summary line.
    #[arg(long)]
    pub(crate) quiet: bool,
    /// Recompute every stage instead of reusing DIR/cache (the fuzzy matches and the cone choice are
    /// cached under a hash of the input files, the model and the settings they depend on).
    #[arg(long)]
    pub(crate) no_cache: bool,
    /// Corresponding points, one pair a line: `va vb` (0-based vertex indices of the files) or
    /// `fa a0 a1 a2 fb b0 b1 b2` (face + barycentrics). Three or more turn B against A instead of
    /// the orientation search; all hold in the map (docs/FILES.md).
    #[arg(long, value_name = "FILE")]
    pub(crate) landmarks: Option<PathBuf>,
    /// The landmark map: no renders and no ViT; the map from the landmarks alone (three or more,
    /// which also give the cones), then the refinement.
    #[arg(long, requires = "landmarks")]
    pub(crate) no_vit: bool,
    /// Write the vertex tables as h gives them, without untangling them where A's triangles laid
    /// onto B through the table face against B (FORMATS' Inv; semmap::untangle).
    #[arg(long)]
    pub(crate) no_untangle: bool,
    /// Weight of h's isometric distortion term (symmetric Dirichlet of the composed map, each
    /// sample capped at 10; default 0).
    #[arg(long, value_name = "W")]
    pub(crate) distortion: Option<f64>,
    /// Which distortion --distortion weighs: iso (symmetric Dirichlet, eq. 3.2) or conformal
    /// (eq. 3.3).
    #[arg(long, value_enum, default_value_t = EnergyArg::Iso, requires = "distortion")]
    pub(crate) distortion_energy: EnergyArg,
    #[command(flatten)]
    pub(crate) matching: MatchOpts,
    #[command(flatten)]
    pub(crate) cut: CutOpts,
    #[command(flatten)]
    pub(crate) surface: SurfaceOpts,
    #[command(flatten)]
    pub(crate) refine: RefineOpts,
    #[command(flatten)]
    pub(crate) repair: RepairOpts,
    /// A shape with more faces (after repair) is decimated to this many for the stages
    /// (meshoptimizer); the tables are still written for every vertex of its file, through the map
    /// from the vertex's closest point on the decimated surface. 0: never decimate.
    #[arg(long, default_value_t = semmap::pair::MAX_FACES)]
    pub(crate) max_faces: usize,
}

/// The geometric refinement after the semantic map (ZoomOut both ways, then h distilled again from
/// its matches; docs/ARCHITECTURE.md).
#[derive(clap::Args, Clone, Debug)]
pub(crate) struct RefineOpts {
    /// Skip the geometric refinement: the semantic map as distilled from the fuzzy matches.
    #[arg(long)]
    pub(crate) no_refine: bool,
    /// Training iterations of the second distillation.
    #[arg(long, default_value_t = semmap::refine::RefineSettings::default().distil.iterations)]
    pub(crate) refine_iterations: usize,
    /// Eigenfunctions ZoomOut ends with.
    #[arg(long, default_value_t = semmap::refine::RefineSettings::default().k_end)]
    pub(crate) refine_k: usize,
}

impl RefineOpts {
    pub(crate) fn settings(&self, seed: u64) -> Option<semmap::refine::RefineSettings> {
        if self.no_refine {
            return None;
        }
        let mut r = semmap::refine::RefineSettings::default();
        r.distil.iterations = self.refine_iterations;
        r.distil.seed = seed;
        r.k_end = self.refine_k.max(r.k_start);
        Some(r)
    }
}

/// Repair on load (FORMATS.md): what every command that needs a closed genus-0 surface does with
/// ordinary defects.
#[derive(clap::Args, Clone, Debug)]
pub(crate) struct RepairOpts {
    /// Refuse defective meshes instead of repairing them (duplicate, degenerate or fin faces,
    /// pinched vertices, inconsistent orientation, floaters, small holes are repaired by default and
    /// each repair listed).
    #[arg(long)]
    pub(crate) no_repair: bool,
}

impl RepairOpts {
    pub(crate) fn settings(&self) -> Option<semmap::mesh::RepairSettings> {
        (!self.no_repair).then(semmap::mesh::RepairSettings::default)
    }

    /// The same for both shapes of a pair.
    pub(crate) fn pair(&self) -> [Option<semmap::mesh::RepairSettings>; 2] {
        [self.settings(), self.settings()]
    }
}

#[derive(Subcommand)]
pub(crate) enum Command {
    /// Validate meshes: counts, boundary, manifoldness, components, Euler characteristic, genus,
    /// and what repair on load would do. Exits with status 1 when a mesh cannot be used (not a
    /// closed genus-0 surface, even after repair; with --no-repair, not as given).
    Check {
        /// Mesh files (.obj, .ply, .off).
        #[arg(required = true)]
        meshes: Vec<PathBuf>,
        /// Print one JSON object per mesh instead of text.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        repair: RepairOpts,
    },
    /// Change a mesh's resolution: simplify to about --faces (meshoptimizer's quadric edge
    /// collapses, repaired as on load where a collapse pinched it) or, with --refine, split its
    /// longest edges until it has --faces (the surface unchanged, every vertex keeping its index).
    /// Writes the format OUT's extension names (.obj, .off, .ply).
    Resize {
        mesh: PathBuf,
        #[arg(long)]
        faces: usize,
        #[arg(long)]
        refine: bool,
        #[arg(long)]
        out: PathBuf,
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
    /// Damage a mesh on purpose (seeded), keeping vertex i of the input as vertex i: `scan` cuts
    /// holes of 2–5 % of the diagonal in radius, adds noise along the normals (0.2 % of the
    /// diagonal), a floater, a fin and a duplicated face; `ordinary` adds only the defects research
    /// files carry (a duplicated face, a fin, a flipped face, an unreferenced vertex). For trying
    /// repair and `semmap register` on meshes whose map to the original is known.
    Damage {
        mesh: PathBuf,
        /// Output file (.obj or .ply).
        #[arg(long)]
        out: PathBuf,
        #[arg(long, value_enum, default_value_t = DamageKind::Scan)]
        kind: DamageKind,
        /// Number of holes (scan).
        #[arg(long, default_value_t = 4)]
        holes: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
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
    /// Register a scan onto a template: `semmap A B` with the scan as A, repaired as a scan (holes
    /// up to 20 % of the area closed and faired, floaters and non-manifold bits dropped; matches on
    /// the fills not used). Writes what `semmap A B` writes, in the scan file's own indices, and
    /// DIR/a_real.txt (which scan vertices are real surface) and DIR/b_to_a_in_hole.txt (template
    /// vertices whose image fell into a filled hole).
    Register {
        #[command(flatten)]
        pair: PairArgs,
        /// Taubin smoothing steps of the scan's copy that is oriented and rendered for the ViT
        /// (noise shows as speckled shading); the matches land on the scan itself. 0: as it is.
        #[arg(long, default_value_t = semmap::register::SMOOTH_SCAN)]
        smooth_renders: usize,
    },
    /// Map every pair of a list: `semmap A B` per pair into OUT/<NNN-A-B>/ (each with its report
    /// page), resumable (a finished pair is skipped, a half-written one redone), a failing pair
    /// reported and the rest carried on; then OUT/batch.csv, batch.json, overview.png and
    /// index.html. Every option of `semmap A B` applies to every pair.
    Batch {
        /// A pair list (`A B` or `A B GT_A GT_B` a line, paths relative to the list's folder, `#`
        /// comments) or a dataset folder (pairs.txt of names, shapes/, corres/*.vts).
        #[arg(required_unless_present = "collect")]
        list: Option<PathBuf>,
        /// Pairs mapped at once (each with its share of the cores).
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// Map only pair N of the list (1-based; what each task of a Slurm array runs); no table.
        #[arg(long, value_name = "N")]
        only: Option<usize>,
        /// Submit the pairs as a Slurm job array (`sbatch`, one task a pair) instead of running
        /// them here; OUT/slurm/ gets the job script, the resolved pair list and the task logs.
        #[arg(long)]
        slurm: bool,
        /// Slurm partition of the array (the cluster's default if not given).
        #[arg(long, requires = "slurm")]
        partition: Option<String>,
        /// Slurm time limit of one task (e.g. `30:00`).
        #[arg(long, requires = "slurm")]
        time: Option<String>,
        /// CPUs of one Slurm task.
        #[arg(long, default_value_t = 2, requires = "slurm")]
        cpus: usize,
        /// With --slurm: wait until every task has ended, then collect the table.
        #[arg(long, requires = "slurm")]
        wait: bool,
        /// Gather the table, overview and index page of a batch in DIR (a Slurm run's, or one cut
        /// short): finished pairs, failed ones with their error, the rest pending.
        #[arg(long, value_name = "DIR", conflicts_with_all = ["list", "slurm", "only"])]
        collect: Option<PathBuf>,
        #[command(flatten)]
        pair: PairArgs,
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
        #[command(flatten)]
        repair: RepairOpts,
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
        #[command(flatten)]
        repair: RepairOpts,
    },
    /// A free-boundary parametrization of one surface (a disk as given, or a closed genus-0 mesh cut
    /// to a disk through three spread cones): Tutte on a circle, then SLIM with only one vertex
    /// held, flip-free. Writes DIR/param.obj (the disk with UVs, in the surface's units),
    /// DIR/param.json (distortion, flips, boundary overlaps, time) and DIR/param.png. With
    /// --analytic, an analytic surface of the thesis (App. A.2) meshed over its square, laid out by
    /// SLIM or (--method neural) by the neural map h trained on the surface itself.
    Param {
        /// Mesh file (.obj, .ply, .off): one boundary loop, or closed genus 0.
        #[arg(required_unless_present = "analytic", conflicts_with = "analytic")]
        mesh: Option<PathBuf>,
        /// An analytic surface instead of a file: figure8, enneper, catenoid, mobius.
        #[arg(long)]
        analytic: Option<semmap_models::analytic::Analytic>,
        /// Cells per side of the analytic surface's mesh.
        #[arg(long, default_value_t = 64, requires = "analytic")]
        resolution: usize,
        /// slim, or neural (the thesis' map h; analytic surfaces only).
        #[arg(long, value_enum, default_value_t = ParamMethod::Slim)]
        method: ParamMethod,
        /// Training steps of the neural map.
        #[arg(long, default_value_t = semmap_models::flat::FlatSettings::default().steps)]
        steps: usize,
        /// Energy: iso (symmetric Dirichlet) or conformal (MIPS for SLIM; the thesis' eq. 3.3 for
        /// the neural map), or mips (MIPS for both).
        #[arg(long, value_enum, default_value_t = EnergyArg::Iso)]
        energy: EnergyArg,
        /// SLIM iterations at most.
        #[arg(long, default_value_t = semmap::param::DiskSettings::default().iterations)]
        iterations: usize,
        #[arg(long, default_value = "out/param")]
        out: PathBuf,
    },
    /// A map from a surface onto an analytic surface of the thesis (App. A.2, §3.3.4): MESH (a
    /// disk, or closed genus 0 cut to one) on the square by Tutte, then the map h of the square onto
    /// the analytic surface's square trained for least distortion of the composed map, corners fixed,
    /// the boundary sliding along the sides, no folds, landmarks held. Landmarks: `va u v` (or
    /// `fa a0 a1 a2 u v`) a line, a point of MESH and a point of the analytic surface's square
    /// [-1,1]². Writes DIR/a_to_b.txt, DIR/b_to_a.txt (tables onto and from DIR/target.obj, the
    /// analytic surface meshed), DIR/a_on_target.obj, DIR/target.ply (coloured by MESH's normals)
    /// and DIR/onto.json.
    Onto {
        mesh: PathBuf,
        /// figure8, enneper, catenoid, mobius.
        #[arg(long)]
        analytic: semmap_models::analytic::Analytic,
        #[arg(long, value_name = "FILE")]
        landmarks: Option<PathBuf>,
        /// Energy of the composed map: mips (conformal, (σ₁/σ₂ + σ₂/σ₁)/2), conformal (the thesis'
        /// eq. 3.3, bounded, which gives up on badly stretched triangles) or iso (symmetric
        /// Dirichlet, eq. 3.2, the analytic surface scaled to MESH's area).
        #[arg(long, value_enum, default_value_t = EnergyArg::Mips)]
        energy: EnergyArg,
        #[arg(long, default_value_t = semmap_models::distil::OntoSettings::default().iterations)]
        iterations: usize,
        /// Cells per side of target.obj.
        #[arg(long, default_value_t = 64)]
        resolution: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long, default_value = "out/onto")]
        out: PathBuf,
    },
    /// Cycle-consistent maps of a collection (thesis §3.2.5.5): one map from the first member (the
    /// hub) to every other, trained together with every pair's distortion; the map between any two
    /// members is a composition through the hub. Landmarks: DIR/<file stem>.txt per member, a
    /// vertex index (or `face b0 b1 b2`) a line, line k the same landmark on every member. Writes
    /// OUT/<i>_to_<j>.txt for every ordered pair and OUT/collection.json.
    Collection {
        /// Member meshes (closed genus 0); the first is the hub.
        #[arg(required = true, num_args = 2..)]
        meshes: Vec<PathBuf>,
        /// Folder with one landmark file per member.
        #[arg(long)]
        landmarks: PathBuf,
        #[arg(long, default_value = "out/collection")]
        out: PathBuf,
        /// Training iterations.
        #[arg(long, default_value_t = 2000)]
        iterations: usize,
        /// Weight of the all-pairs symmetric Dirichlet energy (0: independent maps from the hub).
        #[arg(long, default_value_t = 1.0)]
        w_pairs: f64,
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
        #[command(flatten)]
        refine: RefineOpts,
        #[command(flatten)]
        repair: RepairOpts,
        /// Training iterations of h.
        #[arg(long, default_value_t = 2000)]
        iterations: usize,
        /// No match filtering (for comparison).
        #[arg(long)]
        no_filter: bool,
        /// J_h by autograd (double backward) instead of in forward mode.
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
    /// Evaluate a saved map (the output folder of `semmap A B`: map_h.json, map_h.pt) at any points
    /// of A, given as `face b0 b1 b2` lines (input face, barycentrics): their images on B, in the
    /// same format, one line per point.
    Apply {
        /// Output folder of `semmap A B`.
        dir: PathBuf,
        /// Points of A, `face b0 b1 b2` per line.
        #[arg(long)]
        points: PathBuf,
        /// Write the images here instead of standard output.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Untangle map tables (ours with --no-untangle, or another tool's, FORMATS.md format): where
    /// A's triangles laid onto B through the table face against B (FORMATS' Inv), their corners'
    /// images are moved on B (semmap::untangle, as `semmap A B` does by default). Writes
    /// DIR/a_to_b.txt (and DIR/b_to_a.txt, B's triangles onto A) and prints the records as JSON.
    Untangle {
        a: PathBuf,
        b: PathBuf,
        /// A → B table (`f b0 b1 b2` per vertex of A).
        #[arg(long)]
        a_to_b: PathBuf,
        /// B → A table.
        #[arg(long)]
        b_to_a: Option<PathBuf>,
        #[arg(long)]
        out: PathBuf,
        /// Most sweeps.
        #[arg(long, default_value_t = semmap::untangle::UntangleSettings::default().sweeps)]
        sweeps: usize,
        /// Rings of B's faces a vertex's new image may lie on.
        #[arg(long, default_value_t = semmap::untangle::UntangleSettings::default().rings)]
        rings: usize,
        /// Hinge margin on the chord triangles' cosines.
        #[arg(long, default_value_t = semmap::untangle::UntangleSettings::default().margin)]
        margin: f64,
        /// Face centroids within this many times the neighbours' spread are candidates.
        #[arg(long, default_value_t = semmap::untangle::UntangleSettings::default().reach)]
        reach: f64,
    },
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
    /// Neural Convolutional Surfaces (thesis ch. 5): a closed genus-0 mesh as a coarse MLP on its
    /// global square parametrization plus convolutional detail on overlapping patches; decoded at
    /// any resolution, detail scaled or moved onto another shape. docs/FILES.md has the file format.
    Ncs {
        #[command(subcommand)]
        what: NcsCommand,
    },
    /// Benchmarks (release build; medians of repeated runs).
    Bench {
        #[command(subcommand)]
        what: Bench,
    },
}

/// What the coarse MLP of an NCS takes as input.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub(crate) enum CoarseFeatures {
    Orbifold,
    Fourier,
}

#[derive(Subcommand)]
pub(crate) enum NcsCommand {
    /// Fit an NCS to MESH (closed, genus 0) and write it to OUT (.ncs).
    Fit {
        mesh: PathBuf,
        /// Parameter budget: 100k (the thesis' size), 1m, or a number; the patch count follows.
        #[arg(long, default_value = "100k", value_parser = semmap::ncs::parse_params)]
        params: i64,
        /// Training time (minutes of the step loop; the preparation comes on top). The step count
        /// is set from the first steps' speed.
        #[arg(long, default_value_t = 8.0)]
        minutes: f64,
        /// A fixed step count instead of --minutes (deterministic).
        #[arg(long)]
        iterations: Option<usize>,
        /// Steps of the coarse MLP alone before the joint fit.
        #[arg(long, default_value_t = semmap_models::ncs::NcsSettings::default().coarse_iterations)]
        coarse_iterations: usize,
        /// CNN blocks (each doubles the side: code size · 2^blocks pixels a patch).
        #[arg(long, default_value_t = semmap::ncs::FitSettings::default().sizes.blocks)]
        blocks: usize,
        /// Side of each patch's code grid.
        #[arg(long, default_value_t = semmap_models::ncs::NcsConfig::thesis(1).code_size)]
        code_size: i64,
        /// Fourier octaves of the coarse MLP's input (0: the global UV alone).
        #[arg(long, default_value_t = semmap_models::ncs::NcsConfig::thesis(1).coarse_frequencies)]
        coarse_frequencies: usize,
        /// Patches a step.
        #[arg(long, default_value_t = semmap_models::ncs::NcsSettings::default().batch_patches)]
        batch_patches: i64,
        /// Peak learning rate of the coarse MLP (Adam).
        #[arg(long, default_value_t = semmap_models::ncs::NcsSettings::default().lr_coarse)]
        lr_coarse: f64,
        /// Peak learning rate of the fine branch (Adam).
        #[arg(long, default_value_t = semmap_models::ncs::NcsSettings::default().lr_fine)]
        lr_fine: f64,
        /// Cone vertices `root,a,c` of the global parametrization (for aligned fits, e.g. meshes of one
        /// connectivity for `ncs transfer`); default: spread by farthest points.
        #[arg(long, value_delimiter = ',', num_args = 3, conflicts_with = "map")]
        cones: Option<Vec<u32>>,
        /// Lay MESH out on A's square of this saved map (the output folder of `semmap A B`), for
        /// `ncs transfer` between the map's two shapes: side A at its closest points on A, side B
        /// through h⁻¹. MESH may be a refined or remeshed copy of its side.
        #[arg(long)]
        map: Option<PathBuf>,
        /// Which shape of --map MESH is (a or b); default: the side whose file has MESH's bytes.
        #[arg(long, requires = "map")]
        side: Option<semmap::ncs::Side>,
        /// No patches: a plain MLP surface (the coarse MLP widened to the same parameter budget,
        /// trained for all the time) — the baseline NCS is measured against.
        #[arg(long)]
        plain: bool,
        /// Patches reach across the square's sides (the seams): no crease along a seam, but the
        /// coarse MLP must hold the layout past the sides too (docs/BENCHMARKS.md).
        #[arg(long)]
        wrap: bool,
        /// The coarse MLP's inputs: `orbifold`, features invariant under the quarter turns that
        /// pair the square's sides (a coarse surface continuous across the seams); `fourier`,
        /// sin/cos of the global UV (the fits before 2026-12-22).
        #[arg(long, value_enum, default_value_t = CoarseFeatures::Orbifold)]
        coarse_features: CoarseFeatures,
        /// Weights in the file: fp32 or fp16.
        #[arg(long, value_enum, default_value_t = PrecisionArg::Fp32)]
        precision: PrecisionArg,
        /// auto (CUDA when libtorch sees a GPU), cpu or cuda.
        #[arg(long, value_enum, default_value_t = TorchDevice::Auto)]
        device: TorchDevice,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long)]
        out: PathBuf,
    },
    /// Decode M.ncs on a grid of RESOLUTION cells a side of its square: a closed mesh (PLY or OBJ).
    Decode {
        model: PathBuf,
        #[arg(long, default_value_t = 256)]
        resolution: usize,
        /// The coarse surface alone.
        #[arg(long)]
        coarse: bool,
        #[arg(long)]
        out: PathBuf,
    },
    /// Scale the detail: S > 1 enhances, S < 1 smooths, 0 is the coarse surface, 1 the identity.
    Edit {
        model: PathBuf,
        #[arg(long)]
        detail_scale: f64,
        #[arg(long)]
        out: PathBuf,
    },
    /// SRC's detail on TGT's coarse shape (aligned global parametrizations: fit both with the same
    /// --cones on meshes of one connectivity).
    Transfer {
        src: PathBuf,
        #[arg(long)]
        onto: PathBuf,
        /// Keep the detail's size in the meshes' own units (for two meshes in the same units)
        /// instead of its size against the bounding box.
        #[arg(long)]
        keep_size: bool,
        #[arg(long)]
        out: PathBuf,
    },
    /// Fidelity of M.ncs against MESH: point-to-surface Chamfer, the thesis' point-to-point
    /// Chamfer (×10³, unit bounding box) and the normal error, of the full and the coarse surface.
    /// A mesh file in place of M.ncs (a simplified or decompressed copy) gets the same measures.
    Eval {
        model: PathBuf,
        mesh: PathBuf,
        #[arg(long, default_value_t = 512)]
        resolution: usize,
        #[arg(long, default_value_t = 100_000)]
        samples: usize,
        /// Also write the measures as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Also write a picture of the global square (PNG), each pixel coloured by how far the
        /// decoded surface there lies from MESH: where on the square a fit misses.
        #[arg(long)]
        error_map: Option<PathBuf>,
    },
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub(crate) enum PrecisionArg {
    Fp32,
    Fp16,
}

#[derive(Subcommand)]
pub(crate) enum Bench {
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
        /// ViT models, comma-separated (default: the default model), each timed in turn.
        #[arg(long, value_delimiter = ',')]
        models: Vec<PathBuf>,
        #[arg(long, default_value_t = 10)]
        repeat: usize,
    },
    /// The cost of `semmap A B` as A grows: A refined (longest-edge bisection: the surface and
    /// its vertex indices kept) to each face count, mapped onto B in a child process each, every
    /// stage recomputed; stage seconds, peak RSS, Acc (with --gt-a/--gt-b: A's ground truth holds
    /// at every size) and each stage's growth exponent. Writes OUT/scale.json.
    Scale {
        a: PathBuf,
        b: PathBuf,
        #[arg(long, default_value = "out/bench_scale")]
        out: PathBuf,
        /// A's face counts (comma-separated); a count at or below A's own runs A as it is.
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "10000,50000,200000,500000,1000000"
        )]
        faces: Vec<usize>,
        /// Sizes above the decimation threshold and up to this are also run at full resolution
        /// (--max-faces 0).
        #[arg(long, default_value_t = 50_000)]
        full_up_to: usize,
        #[arg(long, requires = "gt_b")]
        gt_a: Option<PathBuf>,
        #[arg(long, requires = "gt_a")]
        gt_b: Option<PathBuf>,
        /// Further options for every `semmap A B` run (after --).
        #[arg(last = true)]
        extra: Vec<String>,
    },
    /// Scan registration: for every pair of a dataset, A damaged like a raw scan (3–6 holes of 2–5 %
    /// of the diagonal in radius, noise 0.2 % of the diagonal, a floater, a fin, a duplicated face;
    /// seeded by the pair's line) and registered onto B with `semmap register`'s defaults; Acc
    /// against the dataset's ground truth (scan vertex i is A's vertex i), over all landmarks and
    /// over those on real scan surface. Writes OUT/<line>/ and OUT/register.json.
    Register {
        dataset: PathBuf,
        #[arg(long, default_value = "out/bench_register")]
        out: PathBuf,
        #[arg(long)]
        pairs: Option<usize>,
        /// Only these pair lines (0-based, comma-separated).
        #[arg(long, value_delimiter = ',')]
        only: Vec<usize>,
        /// Also map each clean pair with `semmap A B`'s defaults, in the same run, and report its Acc
        /// and the ratio (the goal: the scan within 1.2× of the clean pair).
        #[arg(long)]
        clean: bool,
    },
    /// Fuzzy-match quality against ground truth on a dataset's pairs, for several settings:
    /// median / mean geodesic error (×100 / √area) of the lifted matches, counts and times.
    Matches {
        dataset: PathBuf,
        #[arg(long, allow_hyphen_values = true, default_value = "+y")]
        up: semmap::mesh::UpAxis,
        /// Settings, comma-separated, each SIZE/PxT/OUTPUT/LIGHTS[/orient] (e.g. 224/8x4/keys9/colored;
        /// "/orient" searches B's up axis instead of taking --up-b).
        #[arg(long, default_value = "224/8x4/keys9/colored")]
        variants: String,
        /// ViT models, comma-separated (each with its spec beside it; default: the default model),
        /// every variant run with each (e.g. the int8 copy made by scripts/setup.sh).
        #[arg(long, value_delimiter = ',')]
        models: Vec<PathBuf>,
        /// Up axis of the B shapes, when it differs from --up (e.g. to test the orientation search).
        #[arg(long, allow_hyphen_values = true)]
        up_b: Option<semmap::mesh::UpAxis>,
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
        up: semmap::mesh::UpAxis,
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
        up: semmap::mesh::UpAxis,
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
    /// The heading hypotheses of the alignment against the ground truth: the ring's pick, its
    /// half-turn and the best other heading (≥ 60° from both), each tested with a cheap set of
    /// fuzzy matches (their handedness: positive for an orientation-preserving map, negative for a
    /// mirror; and their error ×100/√area). Both shapes turned by the dataset's up axis.
    Heading {
        /// Dataset folder (pairs.txt, shapes/, corres/).
        dataset: PathBuf,
        /// The dataset's up axis.
        #[arg(long, allow_hyphen_values = true, default_value = "+y")]
        up: semmap::mesh::UpAxis,
        /// Only the first N pairs.
        #[arg(long)]
        pairs: Option<usize>,
        /// Matching views (headings x tilts) of each hypothesis' cheap match set.
        #[arg(long, default_value = "8x4")]
        views: String,
        #[arg(long, default_value_t = 1000)]
        sample: usize,
        /// Also write OUT/heading.json (every hypothesis' numbers) and keep each hypothesis'
        /// matches there (OUT/<pair>_<kind>.bin, reused by a later run with the same OUT).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Only the alignment's pick (its matches' consistency, for the confidence).
        #[arg(long)]
        pick_only: bool,
        /// Elevations (degrees) of the rings whose descriptors are spread onto each surface for
        /// the lifted judge (`semmap::orient::lifted`), 12 headings each.
        #[arg(
            long,
            value_delimiter = ',',
            allow_hyphen_values = true,
            default_value = "0,30"
        )]
        lift_elevations: Vec<f32>,
        /// Surface points kept per shape for the lifted judge.
        #[arg(long, default_value_t = 2000)]
        lift_samples: usize,
        /// Distance scale of the lifted judge's agreement (unit box).
        #[arg(long, default_value_t = 0.1)]
        lift_sigma: f64,
        /// The lifted judge reads the model's matching output (e.g. keys9) instead of its
        /// alignment output (keys11).
        #[arg(long)]
        lift_matching_output: bool,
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
pub(crate) struct SurfaceOpts {
    /// The exact piecewise-linear map of B's layout, or a neural surface fitted to it first (cached).
    #[arg(long, value_enum, default_value_t = SurfaceKind::Pl)]
    pub(crate) surface: SurfaceKind,
    /// The neural surface's size and schedule, WIDTHxBLOCKS/fFREQUENCIES/ITERATIONS/OPTIMIZER/LR/BATCH/WNORMAL
    /// (see `semmap bench surface`; a missing tail keeps the defaults).
    #[arg(long, default_value = "64x3/f2/3000")]
    pub(crate) neural: String,
    /// Where libtorch runs the map h and neural surfaces, and ONNX Runtime the ViT: CUDA when
    /// present (auto: for the ViT, when the ONNX Runtime library is a CUDA build), or forced
    /// (`cpu` for both; `cuda` for libtorch, the ViT on CUDA where its library can).
    #[arg(long, value_enum, default_value_t = TorchDevice::Auto)]
    pub(crate) device: TorchDevice,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum TorchDevice {
    Auto,
    Cpu,
    Cuda,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum SurfaceKind {
    Pl,
    Neural,
}

impl SurfaceOpts {
    /// Apply `--device` (before any libtorch work).
    pub(crate) fn apply_device(&self) -> Result<()> {
        semmap_onnx::set_device(match self.device {
            TorchDevice::Cpu => semmap_onnx::Device::Cpu,
            _ => semmap_onnx::Device::Auto,
        })?;
        semmap_models::set_device(match self.device {
            TorchDevice::Auto => None,
            TorchDevice::Cpu => Some(semmap_models::Device::Cpu),
            TorchDevice::Cuda => Some(semmap_models::Device::Cuda(0)),
        })?;
        Ok(())
    }

    pub(crate) fn settings(&self) -> Result<Option<semmap_models::neural::NeuralSettings>> {
        match self.surface {
            SurfaceKind::Pl => Ok(None),
            SurfaceKind::Neural => Ok(Some(semmap::surfaces::parse_variant(&self.neural)?)),
        }
    }
}

#[derive(clap::Args, Clone, Debug)]
pub(crate) struct CutOpts {
    /// Least mean geodesic distance between cones, ÷ √area (thesis: 0.3).
    #[arg(long, default_value_t = 0.3)]
    pub(crate) tau: f64,
    /// Regions per shape for counting matches (0 = single faces, as the thesis; 64 measured best).
    #[arg(long, default_value_t = 64)]
    pub(crate) patches: usize,
    /// Layout: orbifold (the boundary free, bound only by the seam pairing; SLIM after an orbifold
    /// Tutte start) distorts least; slim keeps the boundary on the square; tutte and orbifold-tutte
    /// stop after the start (tutte, slim, orbifold-tutte, orbifold).
    #[arg(long, default_value = "orbifold")]
    pub(crate) layout: semmap::param::Layout,
    #[arg(long, default_value_t = 300)]
    pub(crate) slim_iterations: usize,
}

impl CutOpts {
    pub(crate) fn settings(&self) -> (semmap::param::ConeSettings, semmap::param::LayoutSettings) {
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
pub(crate) struct MatchOpts {
    /// ViT ONNX model (default: the DinoV2-S/14 prepared by scripts/setup.sh).
    #[arg(long)]
    pub(crate) model: Option<PathBuf>,
    /// Model spec JSON (default: <model>.json beside the model, or the built-in DinoV2 spec).
    #[arg(long)]
    pub(crate) model_spec: Option<PathBuf>,
    /// Descriptor output used for matching (overrides the spec), e.g. keys9 or keys11.
    #[arg(long)]
    pub(crate) match_output: Option<String>,
    /// The ViT of the 400 matching views (the orientation search keeps --model): `int8`, the int8
    /// copy of the default model that scripts/setup.sh makes (where --model is not given and the
    /// copy is there; else --model); `same`, --model; or an ONNX file (its spec: <model>.json
    /// beside it).
    #[arg(long, default_value = "int8")]
    pub(crate) match_model: semmap::pair::MatchModel,
    /// Matching views: headings x tilts.
    #[arg(long, default_value = "20x10")]
    pub(crate) views: String,
    /// Matching render size (a multiple of the patch size). 224 is the measured default: the same
    /// per-match error as 448 at a quarter of the ViT time (docs/BENCHMARKS.md).
    #[arg(long, default_value_t = 224)]
    pub(crate) size: u32,
    /// Alignment render size.
    #[arg(long, default_value_t = 224)]
    pub(crate) align_size: u32,
    /// Decide B's heading on mirror-averaged descriptors: each alignment render's patch
    /// descriptors averaged with its left–right mirror image's at the mirrored patch, so that a
    /// heading half a turn wrong gains nothing from where the ViT's keys encode a patch's place in
    /// the image. Measured (docs/BENCHMARKS.md): it fixes some front/back confusions and makes
    /// others, so not the default; try it where a map comes out front to back.
    #[arg(long)]
    pub(crate) align_mirror: bool,
    /// Turn B about its up axis by DEG beyond the heading the alignment finds (with --no-align:
    /// beyond B as given), e.g. 180 where a map comes out front to back (summary.png shows both
    /// shapes at the heading used; report.json's orientation.alignment.degrees is it).
    #[arg(
        long,
        value_name = "DEG",
        default_value_t = 0.0,
        allow_hyphen_values = true
    )]
    pub(crate) turn_b: f32,
    #[arg(long, value_enum, default_value_t = Lights::Colored)]
    pub(crate) lights: Lights,
    /// Up axis of both shapes (+y, -y, +z, -z, +x, -x, or auto: one axis for both, estimated from
    /// both shapes' ground supports pooled); --up-a / --up-b set one shape's (auto: from that shape
    /// alone). Without them A's up is the pooled estimate where the ground contacts decide it, else
    /// A is taken as given (+y up), and B's up axis and heading are searched against A (the 24
    /// axis-aligned rotations × 12 headings, refined ±10°). docs/BENCHMARKS.md: how often each is
    /// right.
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) up: Option<semmap::orient::Up>,
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) up_a: Option<semmap::orient::Up>,
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) up_b: Option<semmap::orient::Up>,
    /// The shapes are already aligned about the up axis: skip the alignment search.
    #[arg(long)]
    pub(crate) no_align: bool,
    /// No up-axis search: B is taken as +y up too, unless --up-b (the heading about the up axis is
    /// still searched, unless --no-align).
    #[arg(long, conflicts_with = "orient_both")]
    pub(crate) no_orient: bool,
    /// Search A's up axis too (6 × 6 up pairs). Measured less reliable than taking A as given
    /// (docs/BENCHMARKS.md: on SMAL_r and TOSCA it picks sideways pairs), so off by default.
    #[arg(long)]
    pub(crate) orient_both: bool,
    /// Foreground from the renderer's coverage instead of the PCA mask, for matching.
    #[arg(long)]
    pub(crate) gbuffer_mask: bool,
    /// Use the PCA mask (instead of the renderer's coverage) in the alignment search too.
    #[arg(long)]
    pub(crate) align_pca_mask: bool,
    /// Ground-truth correspondences (.vts, 1-based) to measure the matches against.
    #[arg(long, requires = "gt_b")]
    pub(crate) gt_a: Option<PathBuf>,
    #[arg(long, requires = "gt_a")]
    pub(crate) gt_b: Option<PathBuf>,
    /// Threads for ONNX Runtime and rendering (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub(crate) threads: usize,
}

#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum Lights {
    Colored,
    White,
}

#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum DamageKind {
    Scan,
    Ordinary,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum ParamMethod {
    Slim,
    Neural,
}

#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum EnergyArg {
    Iso,
    Conformal,
    Mips,
}

impl EnergyArg {
    pub(crate) fn energy(self) -> semmap_models::Energy {
        match self {
            EnergyArg::Iso => semmap_models::Energy::Iso,
            EnergyArg::Conformal => semmap_models::Energy::Conformal,
            EnergyArg::Mips => semmap_models::Energy::Mips,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum ShapeKind {
    Sphere,
    Blob,
    Box,
    Torus,
}
