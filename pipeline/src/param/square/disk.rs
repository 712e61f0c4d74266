//! Free-boundary parametrization of a disk (`semmap param`, thesis §3.3.2): a mesh with one boundary
//! loop — or a closed genus-0 mesh cut to one through three spread cones — laid flat with nothing but
//! one vertex held (the translation), minimising the symmetric Dirichlet (isometric) or the MIPS
//! conformal energy.
//!
//! The same machinery as the square layout: Tutte's embedding onto a circle by arc length (a
//! bijection, Floater 2003) as the start, then SLIM iterations whose line search never lets a
//! triangle flip. A locally injective map of a disk is globally injective exactly when its boundary
//! stays a simple curve; free-boundary SLIM does not enforce that (libigl's does not either), so the
//! report counts boundary self-intersections (and `semmap param` warns about any).

use rayon::prelude::*;
use rstar::{primitives::GeomWithData, primitives::Rectangle, RTree, AABB};

use super::energies::{energy_of, jacobian, rest_frames_scaled, signed_area, Distortion, Frame};
use super::slim::slim_iterations;
use super::solver::Dofs;
use super::tutte::{start_with_fallbacks, tutte, Weights};
use super::types::Uv;
use crate::mesh::topology::NONE;
use crate::mesh::{dist, Mesh, Topology};
use crate::param::cut::{cut_through, Cones, CutMesh};
use crate::param::ParamError;

/// The energy `semmap param` minimises.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DiskEnergy {
    /// Symmetric Dirichlet ‖J‖² + ‖J⁻¹‖²: as close to an isometry as the surface allows.
    Iso,
    /// MIPS (σ₁/σ₂ + σ₂/σ₁)/2: angles kept, areas free.
    Conformal,
}

impl DiskEnergy {
    fn distortion(self) -> Distortion {
        match self {
            DiskEnergy::Iso => Distortion::SymmetricDirichlet,
            DiskEnergy::Conformal => Distortion::Conformal,
        }
    }
}

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct DiskSettings {
    pub energy: DiskEnergy,
    /// SLIM iterations at most.
    pub iterations: usize,
    /// Stop when an iteration lowers the energy's excess over its least value by less than this
    /// fraction.
    pub tolerance: f64,
}

impl Default for DiskSettings {
    fn default() -> Self {
        DiskSettings {
            energy: DiskEnergy::Iso,
            iterations: 1000,
            tolerance: 1e-4,
        }
    }
}

/// What `semmap param` reports (param.json).
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct DiskReport {
    pub vertices: usize,
    pub faces: usize,
    /// Whether the input was closed and cut to a disk through `cones` (input vertices).
    pub cut: bool,
    pub cones: Option<[u32; 3]>,
    /// Vertices of the disk's boundary loop.
    pub boundary_vertices: usize,
    pub energy: Option<DiskEnergy>,
    pub slim_iterations: usize,
    /// Symmetric Dirichlet ‖J‖² + ‖J⁻¹‖² of the layout (area-weighted mean and max; 4 = isometric),
    /// with the layout scaled to the surface's area (so that a conformal layout is measured at its
    /// best scale too).
    pub sd_mean: f64,
    pub sd_max: f64,
    /// MIPS conformal distortion (σ₁/σ₂ + σ₂/σ₁)/2 (mean and max; 1 = conformal).
    pub conformal_mean: f64,
    pub conformal_max: f64,
    /// The Tutte start's symmetric Dirichlet mean (same scaling).
    pub sd_tutte_mean: f64,
    /// UV area over surface area (1 for a layout at scale).
    pub area_ratio: f64,
    /// Triangles with non-positive UV area (always 0 on success).
    pub flipped: usize,
    /// Pairs of boundary edges that cross in the layout (0: the layout is injective).
    pub boundary_overlaps: usize,
    pub seconds: f64,
}

/// A disk laid flat: UVs per cut-mesh vertex, in the surface's own units.
#[derive(Clone, Debug)]
pub struct DiskParam {
    pub cut: CutMesh,
    pub uv: Vec<Uv>,
    pub report: DiskReport,
}

/// The input as a disk: itself when it has one boundary loop (unreferenced vertices left out), or
/// cut through three cones spread by farthest points when it is closed.
fn as_disk(mesh: &Mesh) -> Result<(CutMesh, bool), ParamError> {
    let topo = Topology::new(mesh);
    let mut next = vec![NONE; mesh.vertices.len()];
    let mut boundary_edges = 0usize;
    for (f, face) in mesh.faces.iter().enumerate() {
        for k in 0..3 {
            let e = topo.face_edges[f][k] as usize;
            match topo.edge_faces(e).len() {
                1 => {
                    let (a, b) = (face[k], face[(k + 1) % 3]);
                    if next[a as usize] != NONE {
                        return Err(ParamError::NotDisk(format!(
                            "vertex {a} is on the boundary twice (a pinched boundary)"
                        )));
                    }
                    next[a as usize] = b;
                    boundary_edges += 1;
                }
                2 => {}
                n => {
                    let [a, b] = topo.edges[e];
                    return Err(ParamError::NotDisk(format!(
                        "edge {a}–{b} has {n} faces (not manifold)"
                    )));
                }
            }
        }
    }
    if boundary_edges == 0 {
        let cones = crate::param::cones::farthest_cones(mesh)?;
        return Ok((cut_through(mesh, &topo, cones)?, true));
    }
    let start = next.iter().position(|&x| x != NONE).unwrap_or(0) as u32;
    let mut loop_ = vec![start];
    let mut x = next[start as usize];
    while x != start && loop_.len() <= boundary_edges {
        loop_.push(x);
        x = next[x as usize];
    }
    if loop_.len() != boundary_edges {
        let loops = crate::mesh::validate(mesh).boundary_loops;
        return Err(ParamError::NotDisk(format!(
            "it has {loops} boundary loops; one (a disk) or none (closed genus 0, cut to a disk) is needed"
        )));
    }
    // Compact numbering over the referenced vertices.
    let mut from_input = vec![NONE; mesh.vertices.len()];
    let mut to_input = Vec::with_capacity(mesh.vertices.len());
    for face in &mesh.faces {
        for &v in face {
            if from_input[v as usize] == NONE {
                from_input[v as usize] = to_input.len() as u32;
                to_input.push(v);
            }
        }
    }
    let faces = mesh
        .faces
        .iter()
        .map(|f| f.map(|v| from_input[v as usize]))
        .collect();
    let boundary: Vec<u32> = loop_.iter().map(|&v| from_input[v as usize]).collect();
    let cut = CutMesh {
        cones: Cones {
            root: start,
            a: start,
            c: start,
        },
        to_input,
        from_input,
        faces,
        boundary,
        corners: [0; 4],
        path_a: Vec::new(),
        path_c: Vec::new(),
    };
    let chi = cut.euler_characteristic();
    if chi != 1 {
        return Err(ParamError::NotDisk(format!(
            "one boundary loop but Euler characteristic {chi} (a disk has 1): {} handle(s) or several components",
            if chi < 1 { (1 - chi) / 2 } else { 0 }
        )));
    }
    Ok((cut, false))
}

/// Pairs of non-adjacent boundary edges of the layout that intersect (R-tree over their boxes, then
/// exact orientation tests).
pub fn boundary_overlaps(boundary: &[u32], uv: &[Uv]) -> usize {
    let nb = boundary.len();
    let seg = |i: usize| {
        (
            uv[boundary[i] as usize],
            uv[boundary[(i + 1) % nb] as usize],
        )
    };
    let boxes: Vec<GeomWithData<Rectangle<[f64; 2]>, usize>> = (0..nb)
        .map(|i| {
            let (p, q) = seg(i);
            GeomWithData::new(Rectangle::from_corners(p, q), i)
        })
        .collect();
    let tree = RTree::bulk_load(boxes);
    let orient = |a: Uv, b: Uv, c: Uv| {
        let d = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        if d > 0.0 {
            1
        } else if d < 0.0 {
            -1
        } else {
            0
        }
    };
    (0..nb)
        .into_par_iter()
        .map(|i| {
            let (p, q) = seg(i);
            let env = AABB::from_corners(
                [p[0].min(q[0]), p[1].min(q[1])],
                [p[0].max(q[0]), p[1].max(q[1])],
            );
            tree.locate_in_envelope_intersecting(env)
                .filter(|o| {
                    let j = o.data;
                    // Each pair once; neighbours share a vertex.
                    if j <= i || j == i + 1 || (i == 0 && j == nb - 1) {
                        return false;
                    }
                    let (r, s) = seg(j);
                    let (o1, o2) = (orient(p, q, r), orient(p, q, s));
                    let (o3, o4) = (orient(r, s, p), orient(r, s, q));
                    o1 != o2 && o3 != o4 && o1 * o2 <= 0 && o3 * o4 <= 0
                })
                .count()
        })
        .sum()
}

/// The disk of `mesh` (itself, or a closed genus-0 mesh cut through three spread cones), whether it
/// was cut, and Tutte's embedding of it onto the circle of the surface's area (in the surface's
/// units): bijective, the start of every free-boundary layout.
pub fn disk_start(mesh: &Mesh) -> Result<(CutMesh, bool, Vec<Uv>), ParamError> {
    let (cut, was_closed) = as_disk(mesh)?;
    let n = cut.n_vertices();
    let radius = (mesh.area() / std::f64::consts::PI).sqrt();
    let mut fixed = vec![None; n];
    for (&v, t) in cut.boundary.iter().zip(boundary_arclength(mesh, &cut)) {
        let a = std::f64::consts::TAU * t;
        fixed[v as usize] = Some([radius * a.cos(), radius * a.sin()]);
    }
    let uv = start_with_fallbacks(mesh, &cut, "Tutte layout on the circle", |w| {
        tutte(mesh, &cut, &fixed, w)
    })?;
    Ok((cut, was_closed, uv))
}

/// The boundary loop's arc length from its first vertex, per boundary vertex, as a share of the
/// loop's length (0 first, below 1 last).
fn boundary_arclength(mesh: &Mesh, cut: &CutMesh) -> Vec<f64> {
    let b = &cut.boundary;
    let nb = b.len();
    let pos = |i: usize| mesh.vertices[cut.to_input[b[i % nb] as usize] as usize];
    let lens: Vec<f64> = (0..nb).map(|i| dist(pos(i), pos(i + 1))).collect();
    let total: f64 = lens.iter().sum::<f64>().max(1e-300);
    let mut acc = 0.0;
    lens.iter()
        .map(|l| {
            let t = acc / total;
            acc += l;
            t
        })
        .collect()
}

/// A disk of `mesh` on the square [−1, 1]²: the disk as given, or a closed genus-0 mesh cut through
/// three farthest-point cones; the boundary on the square's sides by arc length, with the four
/// corners at the boundary vertices nearest to each quarter of the loop (`cut.corners`, in
/// `cut.boundary`: at (−1, −1), (1, −1), (1, 1), (−1, 1), counter-clockwise), and the inside by
/// Tutte's embedding (mean-value weights, else uniform): bijective apart from the triangles whose
/// three corners lie on one side of the square, which have no area (returned as `ears`, the
/// number of them). Errors: not a disk, fewer than four boundary vertices, a failed solve, a
/// triangle with an inside vertex that is degenerate in floating point.
pub fn square_start(mesh: &Mesh) -> Result<(CutMesh, bool, Vec<Uv>, usize), ParamError> {
    let (mut cut, was_closed) = as_disk(mesh)?;
    let nb = cut.boundary.len();
    if nb < 4 {
        return Err(ParamError::NotDisk(format!(
            "its boundary has {nb} vertices; four are needed for the square's corners"
        )));
    }
    let t = boundary_arclength(mesh, &cut);
    let mut corners = [0usize; 4];
    for c in 1..4 {
        let want = c as f64 / 4.0;
        let near = (0..nb)
            .min_by(|&i, &j| (t[i] - want).abs().total_cmp(&(t[j] - want).abs()))
            .unwrap_or(0);
        corners[c] = near.max(corners[c - 1] + 1).min(nb - (4 - c));
    }
    const SQUARE: [Uv; 5] = [
        [-1.0, -1.0],
        [1.0, -1.0],
        [1.0, 1.0],
        [-1.0, 1.0],
        [-1.0, -1.0],
    ];
    let mut fixed = vec![None; cut.n_vertices()];
    for c in 0..4 {
        let (i0, i1) = (corners[c], if c == 3 { nb } else { corners[c + 1] });
        let (t0, t1) = (t[i0], if c == 3 { 1.0 } else { t[i1] });
        for i in i0..i1 {
            let s = ((t[i] - t0) / (t1 - t0).max(1e-300)).clamp(0.0, 1.0);
            let (p, q) = (SQUARE[c], SQUARE[c + 1]);
            fixed[cut.boundary[i] as usize] =
                Some([p[0] + s * (q[0] - p[0]), p[1] + s * (q[1] - p[1])]);
        }
    }
    cut.corners = corners;
    let on_boundary: Vec<bool> = fixed.iter().map(Option::is_some).collect();
    let ear = |f: &[u32; 3]| f.iter().all(|&v| on_boundary[v as usize]);
    let mut last = None;
    for w in [Weights::MeanValue, Weights::Uniform] {
        let uv = tutte(mesh, &cut, &fixed, &w)?;
        let bad = cut
            .faces
            .iter()
            .filter(|f| {
                let a = signed_area(f.map(|v| uv[v as usize]));
                a < 0.0 || (a <= 0.0 && !ear(f))
            })
            .count();
        if bad == 0 {
            let ears = cut
                .faces
                .iter()
                .filter(|f| ear(f) && signed_area(f.map(|v| uv[v as usize])) <= 0.0)
                .count();
            return Ok((cut, was_closed, uv, ears));
        }
        tracing::debug!(
            "Tutte layout on the square ({}): {bad} degenerate triangles",
            w.name()
        );
        last = Some(bad);
    }
    Err(ParamError::NotBijective {
        flipped: last.unwrap_or(0),
    })
}

/// Lay a disk (or a closed genus-0 mesh, cut to one) flat with a free boundary; `progress` sees each
/// SLIM iteration and its energy. Errors: not a disk or closed genus 0, a failed solve. The mesh is
/// expected valid apart from its boundary (no degenerate faces, manifold, oriented:
/// [`crate::mesh::ValidationReport::require_manifold`]).
pub fn parametrize_disk(
    mesh: &Mesh,
    s: &DiskSettings,
    mut progress: impl FnMut(usize, f64),
) -> Result<DiskParam, ParamError> {
    let t0 = std::time::Instant::now();
    let (cut, was_closed, mut uv) = disk_start(mesh)?;
    let n = cut.n_vertices();
    let kind = s.energy.distortion();
    let b = &cut.boundary;
    // Only the first boundary vertex stays: SLIM's targets fix rotation and scale.
    let mut hold = vec![None; n];
    hold[b[0] as usize] = Some(uv[b[0] as usize]);
    let dofs = Dofs::fixed(&hold);
    // In the surface's own units throughout: the layout is never rescaled after the line search
    // (rescaling can turn the sign of a conformal layout's 1e-30 triangles).
    let frames = rest_frames_scaled(mesh, 1.0);
    let sd_tutte_mean = scaled_measures(&cut, &frames, &uv).0;
    let iterations = slim_iterations(
        kind,
        &cut,
        &frames,
        &dofs,
        &mut uv,
        s.iterations,
        s.tolerance,
        &mut None,
        &mut progress,
    )?;
    let mut report = measure(mesh, &cut, &uv);
    report.cut = was_closed;
    report.cones = was_closed.then(|| cut.cones.as_array());
    report.energy = Some(s.energy);
    report.slim_iterations = iterations;
    report.sd_tutte_mean = sd_tutte_mean;
    report.seconds = t0.elapsed().as_secs_f64();
    if report.flipped > 0 {
        return Err(ParamError::NotBijective {
            flipped: report.flipped,
        });
    }
    Ok(DiskParam { cut, uv, report })
}

/// The measures of any layout `uv` of `cut` (a disk of `mesh`, UVs in the surface's units or any
/// scale): distortion at the layout's best scale, flips, boundary overlaps, the area ratio. The
/// fields about how it was made are left at their defaults.
pub fn measure(mesh: &Mesh, cut: &CutMesh, uv: &[Uv]) -> DiskReport {
    let frames = rest_frames_scaled(mesh, 1.0);
    let (sd_mean, sd_max, conformal_mean, conformal_max, area_ratio) =
        scaled_measures(cut, &frames, uv);
    DiskReport {
        vertices: cut.n_vertices(),
        faces: cut.faces.len(),
        boundary_vertices: cut.boundary.len(),
        sd_mean,
        sd_max,
        conformal_mean,
        conformal_max,
        area_ratio,
        flipped: cut
            .faces
            .iter()
            .filter(|f| signed_area(f.map(|v| uv[v as usize])) <= 0.0)
            .count(),
        boundary_overlaps: boundary_overlaps(&cut.boundary, uv),
        ..Default::default()
    }
}

/// Symmetric Dirichlet (mean, max) of the layout scaled to the surface's area, MIPS (mean, max), and
/// the UV-to-surface area ratio before scaling.
fn scaled_measures(cut: &CutMesh, frames: &[Frame], uv: &[Uv]) -> (f64, f64, f64, f64, f64) {
    let (scaled, area_ratio) = at_surface_area(cut, frames, uv);
    let (sd_mean, sd_max) = energy_of(Distortion::SymmetricDirichlet, cut, frames, &scaled);
    let (c_mean, c_max) = energy_of(Distortion::Conformal, cut, frames, uv);
    (sd_mean, sd_max, c_mean, c_max, area_ratio)
}

/// The layout scaled to the area of the surface `frames` describe (its best scale for the
/// symmetric Dirichlet energy), and its UV area over that area before scaling.
fn at_surface_area(cut: &CutMesh, frames: &[Frame], uv: &[Uv]) -> (Vec<Uv>, f64) {
    let uv_area: f64 = cut
        .faces
        .iter()
        .map(|f| signed_area(f.map(|v| uv[v as usize])))
        .sum();
    let area: f64 = frames.iter().map(|f| f.1).sum();
    let k = (area / uv_area.max(1e-300)).sqrt();
    (
        uv.iter().map(|p| [p[0] * k, p[1] * k]).collect(),
        uv_area / area,
    )
}

impl DiskParam {
    /// The disk as OBJ text: one `v` and one `vt` per disk vertex (a closed input's cut vertices
    /// appear once per side), faces in input order.
    pub fn obj(&self, mesh: &Mesh) -> String {
        use std::fmt::Write;
        let mut s = String::with_capacity(64 * (2 * self.uv.len() + self.cut.faces.len()));
        let _ = writeln!(
            s,
            "# semmap param: free-boundary {} parametrization, UVs in the surface's units{}",
            match self.report.energy {
                Some(DiskEnergy::Conformal) => "conformal",
                _ => "isometric",
            },
            if self.report.cut {
                "; the closed input cut to a disk (cut vertices once per side)"
            } else {
                ""
            }
        );
        for &v in &self.cut.to_input {
            let p = mesh.vertices[v as usize];
            let _ = writeln!(s, "v {} {} {}", p[0], p[1], p[2]);
        }
        for t in &self.uv {
            let _ = writeln!(s, "vt {} {}", t[0], t[1]);
        }
        for c in &self.cut.faces {
            let _ = writeln!(
                s,
                "f {}/{} {}/{} {}/{}",
                c[0] + 1,
                c[0] + 1,
                c[1] + 1,
                c[1] + 1,
                c[2] + 1,
                c[2] + 1
            );
        }
        s
    }

    /// Per triangle, the distortion the layout minimised — symmetric Dirichlet at the layout's best
    /// scale (UV area = surface area) for `iso`, MIPS for `conformal` — and that energy's least value.
    pub fn triangle_distortion(&self, mesh: &Mesh) -> (Vec<f64>, f64) {
        let frames = rest_frames_scaled(mesh, 1.0);
        let (scaled, _) = at_surface_area(&self.cut, &frames, &self.uv);
        let kind = self.report.energy.unwrap_or(DiskEnergy::Iso).distortion();
        let e = self
            .cut
            .faces
            .par_iter()
            .zip(&frames)
            .map(|(f, (inv, _))| kind.of(&jacobian(f.map(|v| scaled[v as usize]), inv)))
            .collect();
        (e, kind.least())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boundary_overlaps_finds_a_crossing_and_only_that() {
        // A square's boundary (four edges, eight vertices along it): simple.
        let square: Vec<Uv> = vec![
            [0.0, 0.0],
            [1.0, 0.0],
            [2.0, 0.0],
            [2.0, 1.0],
            [2.0, 2.0],
            [1.0, 2.0],
            [0.0, 2.0],
            [0.0, 1.0],
        ];
        let loop_: Vec<u32> = (0..square.len() as u32).collect();
        assert_eq!(boundary_overlaps(&loop_, &square), 0);
        // A figure eight: its two lobes cross once.
        let eight: Vec<Uv> = vec![[0.0, 0.0], [2.0, 2.0], [2.0, 0.0], [0.0, 2.0]];
        assert_eq!(boundary_overlaps(&[0, 1, 2, 3], &eight), 1);
        // A corner pulled out through the opposite side: its two edges each cross one.
        let mut folded = square.clone();
        folded[2] = [-1.0, 1.5];
        assert_eq!(boundary_overlaps(&loop_, &folded), 2);
    }
}
