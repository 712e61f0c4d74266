//! The cut disk onto the square's orbifold. Two ways:
//! - fixed square: boundary by arc length (so that paired boundary points correspond under the ±90°
//!   rotations about the cones), interior by Tutte's embedding with mean-value weights (Floater 2003:
//!   a bijection for a convex boundary), then SLIM (Rabinovich et al. 2017) on the symmetric
//!   Dirichlet energy with the boundary fixed and a flip-free line search;
//! - orbifold (default): only the cones fixed at the corners, each seam pair's second copy bound to
//!   the quarter turn of its first (Aigerman & Lipman 2015, orbifold Tutte embeddings), the same
//!   SLIM with the boundary free under that binding. The layout is then another fundamental domain of
//!   the square's symmetry group; `tiles` turns it into a cover of the square. Flip-free steps from a
//!   bijective start keep it bijective on the sphere: the angle sum around every vertex, seam
//!   vertices' two halves together, is continuous and a multiple of 2π.
//!
//! Hand-written: no Rust crate does Tutte/SLIM; the sparse solves are faer's.

use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{Argsort, Pair, SparseColMat, SymbolicSparseColMat, Triplet};
use faer::{Mat, Side};
use rayon::prelude::*;

use super::cut::CutMesh;
use super::ParamError;
use crate::mesh::{cross, dist, dot, norm, scale3, sub, Mesh};

pub type Uv = [f64; 2];

/// The square's corners in boundary order: root, a, the root's second copy, c.
pub const CORNERS: [Uv; 4] = [[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]];

/// Layout method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Layout {
    /// The boundary on the square by arc length; Tutte's embedding with mean-value weights inside.
    Tutte,
    /// The same Tutte start, then SLIM iterations on the symmetric Dirichlet energy (boundary fixed).
    Slim,
    /// Orbifold Tutte (Aigerman & Lipman 2015): only the cones fixed at the corners; each seam pair
    /// is bound by its quarter turn, so the boundary finds its own place (symmetrised mean-value
    /// weights).
    OrbifoldTutte,
    /// Orbifold Tutte, then SLIM with the seam pairs bound the same way (free, seamless boundary).
    Orbifold,
}

impl Layout {
    /// The names the command line takes (kebab case), in declaration order.
    pub const NAMES: [&'static str; 4] = ["tutte", "slim", "orbifold-tutte", "orbifold"];
}

impl std::str::FromStr for Layout {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "tutte" => Ok(Layout::Tutte),
            "slim" => Ok(Layout::Slim),
            "orbifold-tutte" => Ok(Layout::OrbifoldTutte),
            "orbifold" => Ok(Layout::Orbifold),
            _ => Err(format!(
                "unknown layout {s:?}: expected one of {}",
                Layout::NAMES.join(", ")
            )),
        }
    }
}

impl Layout {
    /// Whether the boundary is free (bound only by the seam pairing) rather than on the square.
    pub fn is_orbifold(self) -> bool {
        matches!(self, Layout::OrbifoldTutte | Layout::Orbifold)
    }
}

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct LayoutSettings {
    pub layout: Layout,
    /// SLIM iterations at most.
    pub slim_iterations: usize,
    /// Stop when an iteration lowers the energy by less than this fraction.
    pub slim_tolerance: f64,
}

impl Default for LayoutSettings {
    fn default() -> Self {
        LayoutSettings {
            // Measured (`semmap bench param`, all 74 genus-0 shapes of ../shared/data): the orbifold
            // layout's symmetric Dirichlet mean is lower than the fixed square's on every shape
            // (medians FAUST 9.9 vs 11.5, SMAL 8.1 vs 9.8, TOSCA 11.1 vs 12.5), at about the same time.
            layout: Layout::Orbifold,
            slim_iterations: 300,
            slim_tolerance: 1e-3,
        }
    }
}

/// A pair of boundary copies of one input vertex: `second = rot(first − centre) + centre`, the
/// rotation by −90° (clockwise) about the corner `CORNERS[cone]`: cone `a` (1) or cone `c` (3).
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct SeamPair {
    pub first: u32,
    pub second: u32,
    pub cone: u8,
}

/// Clockwise quarter turn of `p` about `centre`.
pub fn rotate_cw(p: Uv, centre: Uv) -> Uv {
    let (x, y) = (p[0] - centre[0], p[1] - centre[1]);
    [centre[0] + y, centre[1] - x]
}

/// Counter-clockwise quarter turn of `p` about `centre` (the inverse of [`rotate_cw`]).
pub fn rotate_ccw(p: Uv, centre: Uv) -> Uv {
    let (x, y) = (p[0] - centre[0], p[1] - centre[1]);
    [centre[0] - y, centre[1] + x]
}

/// Layout quality: the guarantees, checked.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct LayoutReport {
    /// Triangles with non-positive signed UV area.
    pub flipped: usize,
    /// Smallest UV area over mean UV area.
    pub min_area_ratio: f64,
    /// Largest distance between a seam pair's rotated first copy and its second copy.
    pub seam_error: f64,
    /// Symmetric Dirichlet energy (area-weighted mean and max over triangles; 4 = isometric), with
    /// the 3D surface scaled to the square's area.
    pub sd_mean: f64,
    pub sd_max: f64,
    pub sd_tutte_mean: f64,
    pub slim_iterations: usize,
}

/// A triangle's 2D rest frame: the inverse of its edge matrix, and its area.
type Frame = ([[f64; 2]; 2], f64);

/// The 2D rest frame of every triangle (3D scaled to total area 4) as the inverse edge matrix and area.
fn rest_frames(mesh: &Mesh) -> Vec<Frame> {
    let s = (4.0 / mesh.area()).sqrt();
    mesh.faces
        .iter()
        .map(|f| {
            let p = f.map(|v| scale3(mesh.vertices[v as usize], s));
            let e1 = sub(p[1], p[0]);
            let e2 = sub(p[2], p[0]);
            let l1 = norm(e1);
            let x2 = dot(e2, e1) / l1;
            let y2 = norm(cross(e1, e2)) / l1;
            // D = [[l1, x2], [0, y2]] (columns are the edges); D⁻¹:
            let det = l1 * y2;
            let inv = [[1.0 / l1, -x2 / det], [0.0, 1.0 / y2]];
            (inv, 0.5 * det)
        })
        .collect()
}

/// Jacobian of the UV map on a triangle: [u1 − u0, u2 − u0] · D⁻¹ (rows u, v).
#[inline]
fn jacobian(u: [Uv; 3], inv: &[[f64; 2]; 2]) -> [[f64; 2]; 2] {
    let e = [
        [u[1][0] - u[0][0], u[2][0] - u[0][0]],
        [u[1][1] - u[0][1], u[2][1] - u[0][1]],
    ];
    let mut j = [[0.0; 2]; 2];
    for r in 0..2 {
        for c in 0..2 {
            j[r][c] = e[r][0] * inv[0][c] + e[r][1] * inv[1][c];
        }
    }
    j
}

/// Symmetric Dirichlet ‖J‖² + ‖J⁻¹‖² (infinite for a flipped or degenerate triangle).
#[inline]
fn sym_dirichlet(j: &[[f64; 2]; 2]) -> f64 {
    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
    if det <= 0.0 {
        return f64::INFINITY;
    }
    let f2 = j[0][0] * j[0][0] + j[0][1] * j[0][1] + j[1][0] * j[1][0] + j[1][1] * j[1][1];
    f2 + f2 / (det * det)
}

/// 2×2 SVD J = Rot(φ) · diag(s1, s2) · Rot(θ) in closed form; returns (φ, s1, s2, θ).
fn svd2(j: &[[f64; 2]; 2]) -> (f64, f64, f64, f64) {
    let (a, b, c, d) = (j[0][0], j[0][1], j[1][0], j[1][1]);
    let e = 0.5 * (a + d);
    let f = 0.5 * (a - d);
    let g = 0.5 * (c + b);
    let h = 0.5 * (c - b);
    let q = (e * e + h * h).sqrt();
    let r = (f * f + g * g).sqrt();
    let a1 = g.atan2(f);
    let a2 = h.atan2(e);
    (0.5 * (a2 + a1), q + r, q - r, 0.5 * (a2 - a1))
}

fn signed_area(u: [Uv; 3]) -> f64 {
    0.5 * ((u[1][0] - u[0][0]) * (u[2][1] - u[0][1]) - (u[2][0] - u[0][0]) * (u[1][1] - u[0][1]))
}

/// Boundary UVs by arc length on each side, and the seam pairs.
fn boundary_layout(mesh: &Mesh, cut: &CutMesh) -> (Vec<(u32, Uv)>, Vec<SeamPair>) {
    let b = &cut.boundary;
    let nb = b.len();
    let pos = |i: usize| mesh.vertices[cut.to_input[b[i % nb] as usize] as usize];
    let mut out = Vec::with_capacity(nb);
    for side in 0..4 {
        let (s, e) = (
            cut.corners[side],
            if side == 3 { nb } else { cut.corners[side + 1] },
        );
        let lens: Vec<f64> = (s..e).map(|i| dist(pos(i), pos(i + 1))).collect();
        let total: f64 = lens.iter().sum();
        let (p0, p1) = (CORNERS[side], CORNERS[(side + 1) % 4]);
        let mut acc = 0.0;
        for (k, i) in (s..e).enumerate() {
            let t = acc / total;
            out.push((
                b[i],
                [p0[0] + t * (p1[0] - p0[0]), p0[1] + t * (p1[1] - p0[1])],
            ));
            acc += lens[k];
        }
    }
    // Pairs: top side (root → a) with the left side (a → root²), by distance from a; bottom (root² → c)
    // with right (c → root), by distance from c.
    let mut pairs = Vec::new();
    let [_, ia, ir, ic] = cut.corners;
    for k in 1..=ia {
        pairs.push(SeamPair {
            first: b[ia - k],
            second: b[ia + k],
            cone: 1,
        });
    }
    for k in 1..=(ic - ir) {
        pairs.push(SeamPair {
            first: b[ic - k],
            second: b[(ic + k) % nb],
            cone: 3,
        });
    }
    (out, pairs)
}

/// Unknown index of each free (not fixed) vertex, `usize::MAX` for fixed ones, and the count.
fn free_index(fixed: &[Option<Uv>]) -> (Vec<usize>, usize) {
    let mut index = vec![usize::MAX; fixed.len()];
    let mut ni = 0;
    for (v, f) in fixed.iter().enumerate() {
        if f.is_none() {
            index[v] = ni;
            ni += 1;
        }
    }
    (index, ni)
}

/// How one cut-mesh vertex's UV depends on the unknowns of a layout solve.
#[derive(Clone, Copy, Debug)]
enum Dof {
    Fixed(Uv),
    /// Its own unknowns 2k, 2k + 1.
    Free(usize),
    /// The clockwise quarter turn about `centre` of vertex unknowns `of` (a seam pair's second copy).
    Turned {
        of: usize,
        centre: Uv,
    },
}

/// The unknowns of a layout: every cut-mesh vertex fixed, free, or bound to a free one.
struct Dofs {
    dof: Vec<Dof>,
    /// Unknown pairs.
    n: usize,
}

impl Dofs {
    /// The boundary fixed (the square's arc-length boundary), the interior free.
    fn fixed(fixed: &[Option<Uv>]) -> Self {
        let (index, n) = free_index(fixed);
        Dofs {
            dof: fixed
                .iter()
                .zip(&index)
                .map(|(f, &i)| f.map_or(Dof::Free(i), Dof::Fixed))
                .collect(),
            n,
        }
    }

    /// The orbifold's: cones fixed at their corners, each seam pair's second copy the quarter turn
    /// of its first, everything else free.
    fn orbifold(cut: &CutMesh, pairs: &[SeamPair]) -> Self {
        let nv = cut.n_vertices();
        let mut fixed = vec![None; nv];
        for (side, &c) in cut.corners.iter().enumerate() {
            fixed[cut.boundary[c] as usize] = Some(CORNERS[side]);
        }
        let mut bound = vec![None; nv];
        for p in pairs {
            if fixed[p.first as usize].is_none() {
                bound[p.second as usize] = Some((p.first as usize, CORNERS[p.cone as usize]));
            }
        }
        let mut index = vec![usize::MAX; nv];
        let mut n = 0;
        for v in 0..nv {
            if fixed[v].is_none() && bound[v].is_none() {
                index[v] = n;
                n += 1;
            }
        }
        let dof = (0..nv)
            .map(|v| match (fixed[v], bound[v]) {
                (Some(uv), _) => Dof::Fixed(uv),
                (None, Some((first, centre))) => Dof::Turned {
                    of: index[first],
                    centre,
                },
                (None, None) => Dof::Free(index[v]),
            })
            .collect();
        Dofs { dof, n }
    }

    /// Coordinate `m` of vertex `v`: `Ok((unknown, sign, offset))` with value sign·z + offset, or
    /// `Err(value)` when fixed.
    #[inline]
    fn coord(&self, v: usize, m: usize) -> Result<(usize, f64, f64), f64> {
        match self.dof[v] {
            Dof::Fixed(uv) => Err(uv[m]),
            Dof::Free(k) => Ok((2 * k + m, 1.0, 0.0)),
            // rotate_cw(z, c) = (c0 + z1 − c1, c1 − z0 + c0).
            Dof::Turned { of, centre: c } => Ok(if m == 0 {
                (2 * of + 1, 1.0, c[0] - c[1])
            } else {
                (2 * of, -1.0, c[1] + c[0])
            }),
        }
    }

    /// Every vertex's UV from the unknowns.
    fn expand(&self, z: &Mat<f64>) -> Vec<Uv> {
        (0..self.dof.len())
            .map(|v| {
                let c = |m| match self.coord(v, m) {
                    Ok((g, sign, off)) => sign * z[(g, 0)] + off,
                    Err(x) => x,
                };
                [c(0), c(1)]
            })
            .collect()
    }
}

/// Edge weights of a Tutte embedding. Any positive weights give a bijection for a convex boundary
/// (Floater 2003); they differ in how much they squeeze what lies far from the boundary.
enum Weights {
    /// Floater's mean-value weights.
    MeanValue,
    /// Tutte's own: 1 on every edge.
    Uniform,
    /// Uniform, times 1 + k·c² where c = |Δd| / length for d the edge-path distance from the cut:
    /// edges running away from the cut (along a limb) are stiffer by up to 1 + k. On a tube of m
    /// vertices around, a harmonic layout shrinks by e^(−2π/m) per ring; stiffening the rings' links
    /// by 1 + k slows that to e^(−2π/(m·√(1+k))), which keeps a long limb off the cut above f64's
    /// resolution.
    Stretched { from_cut: Vec<f64>, k: f64 },
}

impl Weights {
    /// One face's share of the weight of edge (i, j) of length `l` (an interior edge gets a share
    /// from each of its two faces); `mean_value` gives the share for mean-value weights, which the
    /// fixed and the orbifold solve take differently (directed, symmetrised).
    fn share(&self, i: usize, j: usize, l: f64, mean_value: impl FnOnce() -> f64) -> f64 {
        match self {
            Weights::MeanValue => mean_value(),
            // Uniform: 1 in all.
            Weights::Uniform => 0.5,
            Weights::Stretched { from_cut, k } => {
                let c = (from_cut[i] - from_cut[j]).abs() / l.max(1e-300);
                0.5 * (1.0 + k * c.min(1.0).powi(2))
            }
        }
    }

    fn name(&self) -> String {
        match self {
            Weights::MeanValue => "mean-value".into(),
            Weights::Uniform => "uniform".into(),
            Weights::Stretched { k, .. } => format!("stretched, k = {k}"),
        }
    }
}

/// Edge-path distance of every cut-mesh vertex from the boundary (the cut).
fn distance_from_cut(mesh: &Mesh, cut: &CutMesh) -> Vec<f64> {
    let n = cut.n_vertices();
    let mut adj: Vec<Vec<u32>> = vec![Vec::new(); n];
    for f in &cut.faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            adj[a as usize].push(b);
            adj[b as usize].push(a);
        }
    }
    let pos = |v: u32| mesh.vertices[cut.to_input[v as usize] as usize];
    let mut d = vec![f64::INFINITY; n];
    super::cut::dijkstra(
        cut.boundary.iter().copied(),
        &mut d,
        |v| adj[v as usize].iter().copied(),
        |v, w| dist(pos(v), pos(w)),
        None,
        |_, _| {},
    );
    d
}

/// Tutte embedding with the boundary fixed.
fn tutte(
    mesh: &Mesh,
    cut: &CutMesh,
    fixed: &[Option<Uv>],
    weights: &Weights,
) -> Result<Vec<Uv>, ParamError> {
    let n = cut.n_vertices();
    let (index, ni) = free_index(fixed);
    let mut trip = Vec::with_capacity(7 * ni);
    let mut rhs = Mat::<f64>::zeros(ni, 2);
    for (f, face) in cut.faces.iter().enumerate() {
        let p = mesh.faces[f].map(|v| mesh.vertices[v as usize]);
        for k in 0..3 {
            let i = face[k] as usize;
            if index[i] == usize::MAX {
                continue;
            }
            let (j1, j2) = ((k + 1) % 3, (k + 2) % 3);
            let (e1, e2) = (sub(p[j1], p[k]), sub(p[j2], p[k]));
            let (l1, l2) = (norm(e1), norm(e2));
            let angle = norm(cross(e1, e2)).atan2(dot(e1, e2));
            let t = (0.5 * angle).tan();
            for (j, l) in [(face[j1] as usize, l1), (face[j2] as usize, l2)] {
                let w = weights.share(i, j, l, || t / l);
                trip.push(Triplet::new(index[i], index[i], w));
                match fixed[j] {
                    Some(uv) => {
                        rhs[(index[i], 0)] += w * uv[0];
                        rhs[(index[i], 1)] += w * uv[1];
                    }
                    None => trip.push(Triplet::new(index[i], index[j], -w)),
                }
            }
        }
    }
    let mut uv: Vec<Uv> = fixed.iter().map(|x| x.unwrap_or([0.0, 0.0])).collect();
    if ni == 0 {
        return Ok(uv);
    }
    let m = SparseColMat::try_new_from_triplets(ni, ni, &trip)
        .map_err(|e| ParamError::Solve {
            what: "Tutte system",
            detail: format!("{e:?}"),
        })?;
    let lu = m.sp_lu().map_err(|e| ParamError::Solve {
        what: "Tutte system",
        detail: format!("{e:?}"),
    })?;
    let x = lu.solve(&rhs);
    for v in 0..n {
        if index[v] != usize::MAX {
            uv[v] = [x[(index[v], 0)], x[(index[v], 1)]];
        }
    }
    Ok(uv)
}

/// Tutte's embedding on the orbifold: Σ w_ij |u_i − u_j|² minimised with the cones fixed and the
/// seam pairs bound by their quarter turns (`dofs`), weights symmetrised per face (mean-value:
/// (tan(α_i/2) + tan(α_j/2)) / 2l; a symmetric system, solved by the layout's Cholesky).
fn orbifold_tutte(
    mesh: &Mesh,
    cut: &CutMesh,
    dofs: &Dofs,
    weights: &Weights,
    system: &mut Option<SlimSystem>,
) -> Result<Vec<Uv>, ParamError> {
    let per_face: Vec<([[f64; 6]; 6], [f64; 6])> = cut
        .faces
        .iter()
        .enumerate()
        .map(|(f, face)| {
            let p = mesh.faces[f].map(|v| mesh.vertices[v as usize]);
            let half_tan = |k: usize| {
                let (e1, e2) = (sub(p[(k + 1) % 3], p[k]), sub(p[(k + 2) % 3], p[k]));
                (0.5 * norm(cross(e1, e2)).atan2(dot(e1, e2))).tan()
            };
            let mut h = [[0.0; 6]; 6];
            for k in 0..3 {
                let k2 = (k + 1) % 3;
                let l = dist(p[k], p[k2]).max(1e-300);
                let w = weights.share(face[k] as usize, face[k2] as usize, l, || {
                    (half_tan(k) + half_tan(k2)) / (2.0 * l)
                });
                for m in 0..2 {
                    let (x, y) = (2 * k + m, 2 * k2 + m);
                    h[x][x] += w;
                    h[y][y] += w;
                    h[x][y] -= w;
                    h[y][x] -= w;
                }
            }
            (h, [0.0; 6])
        })
        .collect();
    let z = solve_quadratic(cut, dofs, &per_face, system)?;
    Ok(dofs.expand(&z))
}

/// Symmetric Dirichlet energy of every triangle of a layout (3D scaled to the square's area).
pub fn triangle_energies(mesh: &Mesh, cut: &CutMesh, uv: &[Uv]) -> Vec<f64> {
    let frames = rest_frames(mesh);
    cut.faces
        .iter()
        .zip(&frames)
        .map(|(f, (inv, _))| sym_dirichlet(&jacobian(f.map(|v| uv[v as usize]), inv)))
        .collect()
}

/// Area-weighted mean and max symmetric Dirichlet energy.
fn energy(cut: &CutMesh, frames: &[Frame], uv: &[Uv]) -> (f64, f64) {
    let (sum, area, max) = cut
        .faces
        .par_iter()
        .zip(frames)
        .map(|(f, (inv, a))| {
            let e = sym_dirichlet(&jacobian(f.map(|v| uv[v as usize]), inv));
            (a * e, *a, e)
        })
        .reduce(
            || (0.0, 0.0, 0.0),
            |x, y| (x.0 + y.0, x.1 + y.1, x.2.max(y.2)),
        );
    (sum / area, max)
}

/// The SLIM system's pattern, value order and symbolic Cholesky, shared by a layout's iterations.
type SlimSystem = (
    SymbolicSparseColMat<usize>,
    Argsort<usize>,
    SymbolicLlt<usize>,
);

/// Reference frames for one step (progressive parametrization, Liu et al. 2018): a Tutte start can
/// hold triangles shrunk by 1e-20 or more (long protrusions), whose exact SLIM weights (~σ⁻²) make
/// the system numerically indefinite and whose flip-free step is ~0. Each triangle's target is
/// rescaled along its singular directions so that the current map distorts it by at most `K` —
/// the rest shape itself wherever the distortion is already within `K` (then this is plain SLIM).
/// Returns the frames and whether any triangle needed rescaling.
fn reference_frames(
    cut: &CutMesh,
    rest: &[Frame],
    uv: &[Uv],
    scales: &mut [f64],
) -> (Vec<Frame>, bool) {
    // Measured (bench param, 400 iterations at most): K = 16 needs 301 iterations on SMAL's dog2 and
    // 266 on TOSCA's 8_man_01, K = 64 187 and 239 at the same energy; K = 1000 breaks the Cholesky.
    const K: f64 = 64.0;
    let out: Vec<(Frame, bool)> = cut
        .faces
        .par_iter()
        .zip(rest)
        .zip(scales.par_iter_mut())
        .map(|((f, &(inv, area)), prev)| {
            let j = jacobian(f.map(|v| uv[v as usize]), &inv);
            // Isotropic rescaling by the area change beyond K: the compression of a Tutte start is
            // nearly conformal, so this bounds the distortion while the reference keeps the rest
            // triangle's shape (an anisotropic reference would make the system ill-conditioned).
            let scale = (j[0][0] * j[1][1] - j[0][1] * j[1][0]).max(0.0).sqrt();
            let mut m = scale / scale.clamp(1.0 / K, K);
            if !m.is_finite() || m == 0.0 {
                m = 1.0;
            }
            // A ratchet: references only move toward the rest shape, so a triangle that shrinks
            // further is pushed harder instead of being followed down.
            if prev.is_finite() {
                m = if *prev < 1.0 {
                    m.max(*prev).min(1.0)
                } else {
                    m.min(*prev).max(1.0)
                };
            }
            *prev = m;
            if m == 1.0 {
                return ((inv, area), false);
            }
            let ri = [
                [inv[0][0] / m, inv[0][1] / m],
                [inv[1][0] / m, inv[1][1] / m],
            ];
            ((ri, area * m * m), true)
        })
        .collect();
    let any = out.iter().any(|x| x.1);
    (out.into_iter().map(|x| x.0).collect(), any)
}

/// One SLIM step on the energy measured against `frames`: the proxy (reweighted) global solve, then
/// a flip-free backtracking line search. Returns the new energy, or `None` when no step lowers it.
fn slim_step(
    cut: &CutMesh,
    frames: &[Frame],
    dofs: &Dofs,
    uv: &mut [Uv],
    e0: f64,
    system: &mut Option<SlimSystem>,
) -> Result<Option<f64>, ParamError> {
    let per_face: Vec<([[f64; 6]; 6], [f64; 6])> = cut
        .faces
        .par_iter()
        .zip(frames)
        .map(|(f, (inv, area))| {
            let j = jacobian(f.map(|v| uv[v as usize]), inv);
            let (phi, s1, s2, theta) = svd2(&j);
            // SLIM weights for the symmetric Dirichlet energy: w = sqrt(f'(s) / (2 (s − 1))).
            let w = |s: f64| {
                if (s - 1.0).abs() < 1e-8 {
                    2.0
                } else {
                    ((s - s.powi(-3)) / (s - 1.0)).sqrt()
                }
            };
            let (w1, w2) = (w(s1), w(s2));
            let (cp, sp) = (phi.cos(), phi.sin());
            // W = U diag(w) Uᵀ, U = Rot(φ); R = U Vᵀ = Rot(φ + θ).
            let wm = [
                [w1 * cp * cp + w2 * sp * sp, (w1 - w2) * cp * sp],
                [(w1 - w2) * cp * sp, w1 * sp * sp + w2 * cp * cp],
            ];
            let (cr, sr) = ((phi + theta).cos(), (phi + theta).sin());
            let rot = [[cr, -sr], [sr, cr]];
            let mut wr = [[0.0; 2]; 2];
            for r in 0..2 {
                for c in 0..2 {
                    wr[r][c] = wm[r][0] * rot[0][c] + wm[r][1] * rot[1][c];
                }
            }
            // Basis gradients: J = Σ_k u_k g_kᵀ, g1 = row 0 of D⁻¹, g2 = row 1, g0 = −g1 − g2.
            let g = [
                [-inv[0][0] - inv[1][0], -inv[0][1] - inv[1][1]],
                inv[0],
                inv[1],
            ];
            // Residual rows (r, c): Σ_{k,m} W[r][m] g_k[c] x_{k,m} − (WR)[r][c]; unknown (k, m) → 2k + m.
            let mut h = [[0.0; 6]; 6];
            let mut b = [0.0; 6];
            for r in 0..2 {
                for c in 0..2 {
                    let mut row = [0.0; 6];
                    for k in 0..3 {
                        for m in 0..2 {
                            row[2 * k + m] = wm[r][m] * g[k][c];
                        }
                    }
                    for x in 0..6 {
                        b[x] += area * row[x] * wr[r][c];
                        for y in 0..6 {
                            h[x][y] += area * row[x] * row[y];
                        }
                    }
                }
            }
            (h, b)
        })
        .collect();
    let x = solve_quadratic(cut, dofs, &per_face, system)?;
    let target = dofs.expand(&x);
    let dir: Vec<Uv> = target
        .iter()
        .zip(uv.iter())
        .map(|(t, u)| [t[0] - u[0], t[1] - u[1]])
        .collect();
    // Largest step keeping every triangle's signed area positive (smallest positive root of a quadratic).
    let max_step = cut
        .faces
        .par_iter()
        .map(|f| {
            let u = f.map(|v| uv[v as usize]);
            let d = f.map(|v| dir[v as usize]);
            let (a0, a1) = (
                [u[1][0] - u[0][0], u[1][1] - u[0][1]],
                [u[2][0] - u[0][0], u[2][1] - u[0][1]],
            );
            let (b0, b1) = (
                [d[1][0] - d[0][0], d[1][1] - d[0][1]],
                [d[2][0] - d[0][0], d[2][1] - d[0][1]],
            );
            let cr = |p: [f64; 2], q: [f64; 2]| p[0] * q[1] - p[1] * q[0];
            let (qa, qb, qc) = (cr(b0, b1), cr(a0, b1) + cr(b0, a1), cr(a0, a1));
            smallest_positive_root(qa, qb, qc)
        })
        .reduce(|| f64::INFINITY, f64::min);
    let mut step = (0.8 * max_step).min(1.0);
    let start: Vec<Uv> = uv.to_vec();
    while step > 1e-10 {
        for v in 0..uv.len() {
            uv[v] = [
                start[v][0] + step * dir[v][0],
                start[v][1] + step * dir[v][1],
            ];
        }
        let (e, _) = energy(cut, frames, uv);
        if e < e0 {
            return Ok(Some(e));
        }
        step *= 0.5;
    }
    uv.copy_from_slice(&start);
    Ok(None)
}

/// Minimise Σ_faces ½ xᵀ h x − bᵀ x over the layout's unknowns (x: a face's six UV coordinates,
/// each fixed, free or bound through `dofs`) by a sparse Cholesky whose
/// pattern and symbolic factorization are computed once per layout (`system`). Returns the unknowns.
fn solve_quadratic(
    cut: &CutMesh,
    dofs: &Dofs,
    per_face: &[([[f64; 6]; 6], [f64; 6])],
    system: &mut Option<SlimSystem>,
) -> Result<Mat<f64>, ParamError> {
    let ni = dofs.n;
    // Lower triangle only (the Cholesky reads that side), in a fixed order, so the sparsity pattern
    // and its symbolic factorization are computed once per layout.
    let mut vals = Vec::with_capacity(cut.faces.len() * 21);
    let mut idx = if system.is_none() {
        Vec::with_capacity(cut.faces.len() * 21)
    } else {
        Vec::new()
    };
    let mut rhs = Mat::<f64>::zeros(2 * ni, 1);
    let mut diag = Vec::with_capacity(cut.faces.len() * 6);
    for (f, (h, b)) in cut.faces.iter().zip(per_face) {
        for x in 0..6 {
            let Ok((gx, sx, _)) = dofs.coord(f[x / 2] as usize, x % 2) else {
                continue;
            };
            rhs[(gx, 0)] += sx * b[x];
            for y in 0..6 {
                match dofs.coord(f[y / 2] as usize, y % 2) {
                    Err(value) => rhs[(gx, 0)] -= sx * h[x][y] * value,
                    Ok((gy, sy, oy)) => {
                        rhs[(gx, 0)] -= sx * h[x][y] * oy;
                        if gx >= gy {
                            if gx == gy {
                                diag.push(vals.len());
                            }
                            vals.push(sx * sy * h[x][y]);
                            if system.is_none() {
                                idx.push(Pair::new(gx, gy));
                            }
                        }
                    }
                }
            }
        }
    }
    let err = |detail: String| ParamError::Solve {
        what: "layout system",
        detail,
    };
    if system.is_none() {
        let (sym, order) = SymbolicSparseColMat::try_new_from_indices(2 * ni, 2 * ni, &idx)
            .map_err(|e| err(format!("{e:?}")))?;
        let llt =
            SymbolicLlt::try_new(sym.as_ref(), Side::Lower).map_err(|e| err(format!("{e:?}")))?;
        *system = Some((sym, order, llt));
    }
    let (sym, order, sllt) = system.as_ref().ok_or_else(|| err("no system".into()))?;
    // The weights of nearly collapsed triangles span many orders of magnitude, and the Cholesky can
    // meet a non-positive pivot by cancellation. For SLIM the solve only gives a step direction (the
    // line search keeps every triangle positive), and an orbifold Tutte start is checked for
    // degenerate triangles after it, so a slightly regularised system serves as well: retry with the
    // diagonal raised by 1e-10, 1e-8, 1e-6 of its mean.
    let mean_diag = diag.iter().map(|&i| vals[i].abs()).sum::<f64>() / diag.len().max(1) as f64;
    let mut last = None;
    let mut applied = 0.0;
    for eps in [0.0, 1e-10, 1e-8, 1e-6] {
        // Raise the diagonal from the previous try's to this one's (in place: no copy of the system).
        for &i in &diag {
            vals[i] += (eps - applied) * mean_diag;
        }
        applied = eps;
        let m = SparseColMat::new_from_argsort(sym.clone(), order, &vals)
            .map_err(|e| err(format!("{e:?}")))?;
        match Llt::try_new_with_symbolic(sllt.clone(), m.as_ref(), Side::Lower) {
            Ok(llt) => {
                if eps > 0.0 {
                    tracing::debug!("layout system regularised by {eps:e} of its mean diagonal");
                }
                return Ok(llt.solve(&rhs));
            }
            Err(e) => last = Some(format!("{e:?}")),
        }
    }
    Err(err(last.unwrap_or_default()))
}

fn smallest_positive_root(a: f64, b: f64, c: f64) -> f64 {
    let eps = 1e-14;
    if a.abs() < eps * (b.abs() + c.abs()).max(1e-300) {
        if b.abs() < 1e-300 {
            return f64::INFINITY;
        }
        let t = -c / b;
        return if t > 0.0 { t } else { f64::INFINITY };
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return f64::INFINITY;
    }
    let sq = disc.sqrt();
    // Numerically stable roots.
    let q = -0.5 * (b + b.signum() * sq);
    let mut best = f64::INFINITY;
    for t in [q / a, if q != 0.0 { c / q } else { f64::INFINITY }] {
        if t > 0.0 && t < best {
            best = t;
        }
    }
    best
}

fn uv_flips(cut: &CutMesh, uv: &[Uv]) -> usize {
    cut.faces
        .iter()
        .filter(|f| signed_area(f.map(|v| uv[v as usize])) <= 0.0)
        .count()
}

/// A Tutte-type start through the weight fallbacks: mean-value weights; when those are degenerate
/// in floating point, uniform ones (mean-value weights can squeeze long protrusions below f64's
/// resolution; Tutte's own squeeze them less on the FAUST shape where that happens); then uniform
/// ones stretched away from the cut ([`Weights::Stretched`], k = 10², 10⁴). Returns the first layout
/// without degenerate triangles, else the last one tried. `solve` lays out with the given weights:
/// the fixed square's or the orbifold's Tutte.
fn start_with_fallbacks(
    mesh: &Mesh,
    cut: &CutMesh,
    what: &'static str,
    mut solve: impl FnMut(&Weights) -> Result<Vec<Uv>, ParamError>,
) -> Result<Vec<Uv>, ParamError> {
    let mut from_cut: Option<Vec<f64>> = None;
    let mut last = None;
    for step in 0..4 {
        let weights = match step {
            0 => Weights::MeanValue,
            1 => Weights::Uniform,
            _ => Weights::Stretched {
                from_cut: from_cut
                    .get_or_insert_with(|| distance_from_cut(mesh, cut))
                    .clone(),
                k: if step == 2 { 1e2 } else { 1e4 },
            },
        };
        let uv = solve(&weights)?;
        let flips = uv_flips(cut, &uv);
        if flips == 0 {
            return Ok(uv);
        }
        tracing::debug!(
            "{what} ({}): {flips} degenerate triangles in floating point",
            weights.name()
        );
        last = Some(uv);
    }
    last.ok_or(ParamError::Solve {
        what,
        detail: "no start".to_string(),
    })
}

/// Lay the cut mesh out on the square. Returns the UVs (per cut-mesh vertex), the seam pairs and the
/// checked report. Fails if the result is not a bijection.
pub fn layout(
    mesh: &Mesh,
    cut: &CutMesh,
    s: &LayoutSettings,
) -> Result<(Vec<Uv>, Vec<SeamPair>, LayoutReport), ParamError> {
    let n = cut.n_vertices();
    let (bnd, pairs) = boundary_layout(mesh, cut);
    let mut fixed = vec![None; n];
    for &(v, uv) in &bnd {
        fixed[v as usize] = Some(uv);
    }
    let mut system = None;
    let (dofs, mut uv) = if s.layout.is_orbifold() {
        let dofs = Dofs::orbifold(cut, &pairs);
        let uv = start_with_fallbacks(mesh, cut, "orbifold Tutte layout", |w| {
            orbifold_tutte(mesh, cut, &dofs, w, &mut system)
        })?;
        (dofs, uv)
    } else {
        let uv = start_with_fallbacks(mesh, cut, "Tutte layout", |w| tutte(mesh, cut, &fixed, w))?;
        (Dofs::fixed(&fixed), uv)
    };
    let frames = rest_frames(mesh);
    let (mut e, _) = energy(cut, &frames, &uv);
    let mut report = LayoutReport {
        sd_tutte_mean: e,
        ..Default::default()
    };
    if matches!(s.layout, Layout::Slim | Layout::Orbifold) && e.is_finite() {
        let mut scales = vec![f64::NAN; cut.faces.len()];
        for _ in 0..s.slim_iterations {
            let (refs, progressive) = reference_frames(cut, &frames, &uv, &mut scales);
            let (e_ref, _) = energy(cut, &refs, &uv);
            if slim_step(cut, &refs, &dofs, &mut uv, e_ref, &mut system)?.is_none() {
                break;
            }
            report.slim_iterations += 1;
            let (e1, _) = energy(cut, &frames, &uv);
            let done = !progressive && (e - e1) < s.slim_tolerance * (e - 4.0).max(1e-12);
            e = e1;
            if done {
                break;
            }
        }
    }
    let (mean, max) = energy(cut, &frames, &uv);
    report.sd_mean = mean;
    report.sd_max = max;
    let areas: Vec<f64> = cut
        .faces
        .iter()
        .map(|f| signed_area(f.map(|v| uv[v as usize])))
        .collect();
    report.flipped = areas.iter().filter(|&&a| a <= 0.0).count();
    report.min_area_ratio =
        areas.iter().copied().fold(f64::INFINITY, f64::min) / (4.0 / areas.len() as f64);
    report.seam_error = pairs
        .iter()
        .map(|p| {
            let c = CORNERS[p.cone as usize];
            let r = rotate_cw(uv[p.first as usize], c);
            let q = uv[p.second as usize];
            (r[0] - q[0]).hypot(r[1] - q[1])
        })
        .fold(0.0, f64::max);
    if report.flipped > 0 {
        return Err(ParamError::NotBijective {
            flipped: report.flipped,
        });
    }
    Ok((uv, pairs, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn svd2_reconstructs() {
        for j in [
            [[1.0, 0.3], [-0.2, 2.0]],
            [[0.5, -1.0], [1.5, 0.1]],
            [[2.0, 0.0], [0.0, 0.5]],
        ] {
            let (phi, s1, s2, theta) = svd2(&j);
            let rot = |a: f64| [[a.cos(), -a.sin()], [a.sin(), a.cos()]];
            let (u, vt) = (rot(phi), rot(theta));
            for r in 0..2 {
                for c in 0..2 {
                    let x = u[r][0] * s1 * vt[0][c] + u[r][1] * s2 * vt[1][c];
                    assert!((x - j[r][c]).abs() < 1e-12, "{j:?}");
                }
            }
            assert!(s1 >= s2.abs());
        }
    }

    #[test]
    fn quarter_turns_invert() {
        let p = rotate_cw([0.3, 1.0], CORNERS[1]);
        assert!((p[0] + 1.0).abs() < 1e-15 && (p[1] + 0.3).abs() < 1e-15);
        let q = rotate_ccw(p, CORNERS[1]);
        assert!((q[0] - 0.3).abs() < 1e-15 && (q[1] - 1.0).abs() < 1e-15);
    }

    #[test]
    fn positive_root() {
        assert!((smallest_positive_root(1.0, -3.0, 2.0) - 1.0).abs() < 1e-12);
        assert!((smallest_positive_root(0.0, -2.0, 1.0) - 0.5).abs() < 1e-12);
        assert!(smallest_positive_root(1.0, 1.0, 1.0).is_infinite());
    }
}
