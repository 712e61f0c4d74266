//! Benchmarks behind `semmap bench …` (never timed tests). Each prints medians of repeated runs
//! measured in the same process, so ratios between rows are meaningful on a noisy machine.

use std::time::Instant;

use semmap_render::{matching_views, Backend, Ray, RenderSettings};

use crate::mesh::Mesh;
use crate::renders::renderer;

fn median(mut xs: Vec<f64>) -> f64 {
    crate::eval::median(&mut xs)
}

/// Renderer benchmark: per backend, ms per view, rays per view (camera + shadow), effective Mrays/s,
/// the raw tracer rate on coherent pixel-centre camera rays, and the share of render time spent inside
/// the tracer (the renderer's overhead is the rest: ray generation, shading, tone mapping).
pub fn render(
    mesh: &Mesh,
    name: &str,
    size: u32,
    n_views: usize,
    repeat: usize,
    spp: u32,
) -> Result<(), semmap_render::RenderError> {
    let all = matching_views(20, 10);
    let step = (all.len() / n_views.max(1)).max(1);
    let views: Vec<_> = all.iter().step_by(step).take(n_views).copied().collect();
    println!(
        "render benchmark: {name} ({} faces), {size}², {spp} spp, {} views × {repeat} repetitions, {} threads",
        mesh.faces.len(),
        views.len(),
        rayon::current_num_threads()
    );
    println!(
        "{:<8} {:>8} {:>12} {:>14} {:>14} {:>9} {:>12}",
        "backend",
        "ms/view",
        "rays/view",
        "Mrays/s (eff)",
        "camera Mrays/s",
        "in tracer",
        "200 views s"
    );
    for backend in [Backend::Embree, Backend::Obvhs] {
        let settings = RenderSettings {
            size,
            spp,
            backend,
            ..Default::default()
        };
        let t = Instant::now();
        let ren = renderer(mesh, settings)?;
        let build_ms = t.elapsed().as_secs_f64() * 1e3;
        let mut scratch = semmap_render::Scratch::default();
        let mut per_view = Vec::with_capacity(repeat);
        let mut rays = 0usize;
        let mut trace_share = Vec::with_capacity(repeat);
        for _ in 0..repeat {
            let t = Instant::now();
            rays = 0;
            let mut traced = 0.0;
            for v in &views {
                std::hint::black_box(ren.render_with(v, &mut scratch));
                rays += scratch.rays_cast();
                traced += scratch.trace_secs();
            }
            let total = t.elapsed().as_secs_f64();
            per_view.push(total / views.len() as f64);
            trace_share.push(traced / total);
        }
        let trace_share = median(trace_share);
        let rays_per_view = rays as f64 / views.len() as f64;
        let ms = 1e3 * median(per_view);
        // Raw tracer rate on the camera rays of the first view (pixel centres, coherent).
        let rays: Vec<Ray> = (0..size * size)
            .map(|i| {
                let (x, y) = (i % size, i / size);
                Ray::new(ren.camera(), ren.ray_dir(x as f32 + 0.5, y as f32 + 0.5))
            })
            .collect();
        let mut hits = vec![None; rays.len()];
        let mut raw = Vec::with_capacity(repeat);
        for _ in 0..repeat.max(3) {
            let t = Instant::now();
            for _ in 0..8 {
                ren.tracer().intersect(&rays, &mut hits);
            }
            raw.push(8.0 * rays.len() as f64 / t.elapsed().as_secs_f64() / 1e6);
        }
        let raw = median(raw);
        let eff = rays_per_view / (ms / 1e3) / 1e6;
        println!(
            "{:<8} {:>8.1} {:>12.0} {:>14.1} {:>14.1} {:>8.0}% {:>12.1}   (BVH build {build_ms:.0} ms)",
            format!("{backend:?}"),
            ms,
            rays_per_view,
            eff,
            raw,
            100.0 * trace_share,
            200.0 * ms / 1e3
        );
    }
    Ok(())
}

/// A benchmark dataset in the layout of ../shared/data: `pairs.txt`, `shapes/`, `corres/*.vts`.
pub struct Dataset {
    pub dir: std::path::PathBuf,
    pub pairs: Vec<(String, String)>,
}

impl Dataset {
    pub fn open(dir: &std::path::Path) -> Result<Self, crate::mesh::MeshError> {
        let p = dir.join("pairs.txt");
        let text = std::fs::read_to_string(&p).map_err(|source| crate::mesh::MeshError::Io {
            path: p.clone(),
            source,
        })?;
        let pairs = text
            .lines()
            .filter_map(|l| {
                let mut t = l.split_whitespace();
                Some((t.next()?.to_string(), t.next()?.to_string()))
            })
            .collect();
        Ok(Dataset {
            dir: dir.to_path_buf(),
            pairs,
        })
    }

    /// The shape file of `name` (first of .off, .obj, .ply that exists).
    /// The first `limit` pairs (all without a limit).
    pub fn first(&self, limit: Option<usize>) -> Vec<(String, String)> {
        self.pairs
            .iter()
            .take(limit.unwrap_or(usize::MAX))
            .cloned()
            .collect()
    }

    pub fn shape(&self, name: &str) -> std::path::PathBuf {
        for ext in ["off", "obj", "ply"] {
            let p = self.dir.join("shapes").join(format!("{name}.{ext}"));
            if p.exists() {
                return p;
            }
        }
        self.dir.join("shapes").join(format!("{name}.off"))
    }

    pub fn corres(&self, name: &str) -> std::path::PathBuf {
        self.dir.join("corres").join(format!("{name}.vts"))
    }
}

/// The heading (degrees, about +y) that best rotates B's landmarks onto A's (2D Procrustes in x–z),
/// i.e. the rotation the alignment stage should find. Meshes as the renderer sees them (unit box).
pub fn gt_heading(a: &Mesh, b: &Mesh, gt_a: &[u32], gt_b: &[u32]) -> f64 {
    let centre = |m: &Mesh, ids: &[u32]| {
        let mut c = [0.0; 3];
        for &i in ids {
            for k in 0..3 {
                c[k] += m.vertices[i as usize][k] / ids.len() as f64;
            }
        }
        c
    };
    let (ca, cb) = (centre(a, gt_a), centre(b, gt_b));
    let (mut sx, mut sy) = (0.0, 0.0);
    for (&i, &j) in gt_a.iter().zip(gt_b) {
        let pa = a.vertices[i as usize];
        let pb = b.vertices[j as usize];
        let (ax, az) = (pa[0] - ca[0], pa[2] - ca[2]);
        let (bx, bz) = (pb[0] - cb[0], pb[2] - cb[2]);
        sy += ax * bz - az * bx;
        sx += ax * bx + az * bz;
    }
    sy.atan2(sx).to_degrees().rem_euclid(360.0)
}

/// Circular difference of two headings in degrees, in [0, 180].
pub fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

/// The deterministic test image the ViT benchmarks use (same bytes in scripts/bench_onnxruntime.py).
pub fn bench_image(size: usize) -> Vec<u8> {
    (0..size * size * 3)
        .map(|i| ((i * 7919) % 251) as u8)
        .collect()
}

/// ViT inference through ort: median ms per image, batch 1 and 4, all outputs of the matching purpose.
pub fn vit(
    model: &std::path::Path,
    sizes: &[usize],
    repeat: usize,
) -> Result<(), semmap_onnx::OnnxError> {
    use semmap_onnx::{ModelSpec, Purpose, Vit};
    let mut vit = Vit::load(model, ModelSpec::for_model(model, None)?, 0)?;
    println!(
        "ViT benchmark (ort, {} threads): {}",
        rayon::current_num_threads(),
        model.display()
    );
    for &size in sizes {
        let img = bench_image(size);
        for batch in [1usize, 4] {
            let imgs: Vec<&[u8]> = (0..batch).map(|_| img.as_slice()).collect();
            vit.extract(&imgs, size, Purpose::Matching)?; // warm-up
            let mut t = Vec::with_capacity(repeat);
            for _ in 0..repeat {
                let s = Instant::now();
                std::hint::black_box(vit.extract(&imgs, size, Purpose::Matching)?);
                t.push(s.elapsed().as_secs_f64() * 1e3 / batch as f64);
            }
            println!(
                "  {size}², batch {batch}: {:.1} ms/image (median of {repeat})",
                median(t)
            );
        }
    }
    Ok(())
}

/// One shape's parametrization measured: cones by farthest points, cut, Tutte and SLIM layouts.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ParamRow {
    pub name: String,
    pub faces: usize,
    pub cut_ms: f64,
    pub tutte_ms: f64,
    pub slim_ms: f64,
    pub tutte: crate::param::LayoutReport,
    pub slim: crate::param::LayoutReport,
    pub orbifold_tutte_ms: f64,
    pub orbifold_ms: f64,
    /// Orbifold Tutte alone and orbifold Tutte + seam-bound SLIM (free boundary); the error when
    /// the layout failed.
    pub orbifold_tutte: Result<crate::param::LayoutReport, String>,
    pub orbifold: Result<crate::param::LayoutReport, String>,
}

/// Parametrization benchmark on a list of genus-0 meshes (cones spread by farthest points).
pub fn param(
    meshes: &[(String, Mesh)],
    slim_iterations: usize,
) -> Vec<Result<ParamRow, crate::param::ParamError>> {
    use crate::param::{cut_through, square::layout, Layout, LayoutSettings};
    println!(
        "{:<40} {:>7} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>6} {:>9} | {:>9} {:>9} {:>9} {:>9} {:>6} {:>9} {:>8}",
        "shape",
        "faces",
        "cut ms",
        "Tutte ms",
        "SD mean",
        "SD max",
        "SLIM ms",
        "SD mean",
        "iters",
        "SD max",
        "oTutte ms",
        "SD mean",
        "oSLIM ms",
        "SD mean",
        "iters",
        "SD max",
        "seam err"
    );
    meshes
        .iter()
        .map(|(name, m)| {
            let topo = crate::mesh::Topology::new(m);
            // Spread cones for which Tutte is bijective in floating point (see SquareParam::for_shape).
            let cones = crate::param::SquareParam::for_shape(
                m,
                &topo,
                &LayoutSettings {
                    layout: Layout::Tutte,
                    ..Default::default()
                },
            )?
            .cut
            .cones;
            let t = Instant::now();
            let cut = cut_through(m, &topo, cones)?;
            let cut_ms = t.elapsed().as_secs_f64() * 1e3;
            let t = Instant::now();
            let (_, _, tutte) = layout(
                m,
                &cut,
                &LayoutSettings {
                    layout: Layout::Tutte,
                    ..Default::default()
                },
            )?;
            let tutte_ms = t.elapsed().as_secs_f64() * 1e3;
            let t = Instant::now();
            let (_, _, slim) = layout(
                m,
                &cut,
                &LayoutSettings {
                    layout: Layout::Slim,
                    slim_iterations,
                    ..Default::default()
                },
            )?;
            let slim_ms = t.elapsed().as_secs_f64() * 1e3;
            let run = |layout| {
                let t = Instant::now();
                let r = crate::param::square::layout(
                    m,
                    &cut,
                    &LayoutSettings {
                        layout,
                        slim_iterations,
                        ..Default::default()
                    },
                )
                .map(|x| x.2)
                .map_err(|e| e.to_string());
                (r, t.elapsed().as_secs_f64() * 1e3)
            };
            let (orbifold_tutte, orbifold_tutte_ms) = run(Layout::OrbifoldTutte);
            let (orbifold, orbifold_ms) = run(Layout::Orbifold);
            let f = |r: &Result<crate::param::LayoutReport, String>, k: u8| match r {
                Ok(x) => match k {
                    0 => format!("{:.2}", x.sd_mean),
                    1 => format!("{:.1}", x.sd_max),
                    2 => format!("{}", x.slim_iterations),
                    _ => format!("{:.0e}", x.seam_error),
                },
                Err(_) => "fail".into(),
            };
            println!(
                "{:<40} {:>7} {:>8.1} {:>9.1} {:>9.2} {:>9.1} {:>9.1} {:>9.2} {:>6} {:>9.1} | {:>9.1} {:>9} {:>9.1} {:>9} {:>6} {:>9} {:>8}",
                name,
                m.faces.len(),
                cut_ms,
                tutte_ms,
                tutte.sd_mean,
                tutte.sd_max,
                slim_ms,
                slim.sd_mean,
                slim.slim_iterations,
                slim.sd_max,
                orbifold_tutte_ms,
                f(&orbifold_tutte, 0),
                orbifold_ms,
                f(&orbifold, 0),
                f(&orbifold, 2),
                f(&orbifold, 1),
                f(&orbifold, 3),
            );
            Ok(ParamRow {
                name: name.clone(),
                faces: m.faces.len(),
                cut_ms,
                tutte_ms,
                slim_ms,
                tutte,
                slim,
                orbifold_tutte_ms,
                orbifold_ms,
                orbifold_tutte,
                orbifold,
            })
        })
        .collect()
}
