//! What the distillation is given (the problem: B's surface, A's triangles, the matches, the seam)
//! and how it runs (settings), and what it reports.

use tch::Tensor;

use crate::surface::Surface;

/// Corners of the square: root, a, root's second copy, c.
pub const CORNERS: [[f32; 2]; 4] = [[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]];

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct DistilSettings {
    pub iterations: usize,
    pub lr: f64,
    pub width: i64,
    pub blocks: usize,
    /// Matches per step.
    pub batch_matches: i64,
    /// Points per step for the fold and smoothness terms.
    pub batch_samples: i64,
    /// Seam pairs per step.
    pub batch_seam: i64,
    pub w_match: f64,
    pub w_fold: f64,
    pub w_cone: f64,
    pub w_seam: f64,
    pub w_smooth: f64,
    /// Weight of the symmetric Dirichlet energy of Ψ (isometric distortion, thesis eq. 3.2:
    /// σ₁² + σ₂² + σ₁⁻² + σ₂⁻² − 4 over area-sampled points, with B scaled to A's area, each capped
    /// at 10).
    /// Off by default: on the landmark map of a FAUST pair weights 1 and 10 changed nothing
    /// (docs/BENCHMARKS.md, "Landmarks").
    #[serde(default)]
    pub w_dirichlet: f64,
    /// Which distortion `w_dirichlet` weighs: symmetric Dirichlet (capped) or conformal (eq. 3.3).
    #[serde(default)]
    pub distortion_energy: crate::Energy,
    /// Weight of the keypoint term (user landmarks: every keypoint every step, never filtered).
    #[serde(default = "default_w_keypoint")]
    pub w_keypoint: f64,
    /// J_h for the fold and smoothness terms in forward mode, in the step's one pass of h (one
    /// backward pass; [`crate::ResMlp::forward_with_jacobian`]) instead of autograd with
    /// `create_graph` (a double backward). Maps saved before 2026-12-22 name it
    /// `jacobian_by_differences` (central differences then: the same Jacobian to ~1e-4).
    #[serde(alias = "jacobian_by_differences")]
    pub jacobian_forward_mode: bool,
    /// Barycentric perturbation (std) of the smoothness neighbours.
    pub smooth_eps: f64,
    /// Fractions of training at which the worst matches are dropped (empty: no filtering).
    pub filter_at: Vec<f64>,
    pub filter_drop: f64,
    pub filter_boost: f64,
    pub seed: u64,
}

impl Default for DistilSettings {
    fn default() -> Self {
        DistilSettings {
            iterations: 2000,
            lr: 1e-3,
            // The reference's 128×4 and 1,024 samples a step cost ~0.3 s a step on 2 CPU cores; 64×4 and
            // 256 samples (plus one neighbour each) are what fits ~2,000 steps in a minute.
            width: 64,
            blocks: 4,
            batch_matches: 128,
            batch_samples: 256,
            batch_seam: 128,
            w_match: 1e4,
            w_fold: 1e6,
            // Cones are exact by construction (see `MapH::raw`); the term stays as a check.
            w_cone: 0.0,
            // The reference's 1e6 stalls the match term (see `MapH::raw`); measured in the tests.
            w_seam: 1e4,
            // The thesis' 0.1 is for smooth (neural) surfaces; with exact PL surfaces J_Ψ jumps between
            // B's triangles and the term is noise: on SMAL_r pairs (500 steps) Acc 9.1 → 6.9, 17.1 → 12.5,
            // 36.6 → 23.0 with it off.
            w_smooth: 0.0,
            w_dirichlet: 0.0,
            distortion_energy: crate::Energy::Iso,
            w_keypoint: default_w_keypoint(),
            jacobian_forward_mode: true,
            smooth_eps: 0.1,
            filter_at: vec![0.2, 0.4, 0.6, 0.8],
            filter_drop: 0.2,
            filter_boost: 1.42,
            seed: 0,
        }
    }
}

/// Ten times the match term's starting weight: a landmark outweighs the fuzzy matches near it even
/// after the filter has raised their weight four times (×1.42 at each of four filters).
fn default_w_keypoint() -> f64 {
    1e5
}

/// What the map is fitted to, as plain arrays. All UVs in [−1, 1]²; 3D in B's units.
pub struct MapProblem<'a> {
    /// B's surface over its square, and its point location: UV → triangle (clamped into the square).
    pub surface_b: &'a dyn Surface,
    pub locate_b: &'a (dyn Fn(&[[f32; 2]]) -> Vec<i64> + Sync),
    /// The pseudo-inverses (JᵀJ)⁻¹Jᵀ of A's surface Jacobians per A triangle `[F_A, 2, 3]` (for Ψ's
    /// Jacobian; `PlSurface::all_jacobian_pinvs`, in double precision), and A's UV triangles
    /// (corner UVs) with their 3D areas inside the square, for sampling (triangles may reach past the
    /// square: points are drawn inside only).
    pub pinv_a: Tensor,
    pub tri_uv_a: Vec<[[f32; 2]; 3]>,
    pub tri_area_a: Vec<f64>,
    /// Matches: UV on A, 3D point on B.
    pub match_uv_a: Vec<[f32; 2]>,
    pub match_q_b: Vec<[f32; 3]>,
    /// √(area(A) / area(B)) in the units of `pinv_a` and `surface_b`: Ψ's Jacobian times this is
    /// an isometry's where Ψ preserves distances up to the two shapes' overall scale.
    pub jacobian_scale: f64,
    /// Keypoints (user landmarks): UV on A, 3D point on B; in the loss every step, never dropped.
    pub keypoint_uv_a: Vec<[f32; 2]>,
    pub keypoint_q_b: Vec<[f32; 3]>,
    /// Boundary points of A on the top side (paired with the left side by the clockwise quarter turn
    /// about a) and on the bottom side (paired with the right side about c): (UV, corner index 1 or 3).
    pub seam_a: Vec<([f32; 2], u8)>,
}

/// Training record.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct DistilReport {
    pub iterations: usize,
    pub seconds: f64,
    pub matches_in: usize,
    pub matches_kept: usize,
    /// The indices of the matches kept at the end (of `match_uv_a`), ascending.
    #[serde(skip)]
    pub kept: Vec<u32>,
    /// Mean L1 match error (3D) over the kept matches at the end.
    pub final_match_error: f64,
    /// Mean L1 keypoint error (3D, B's units in the map) at the end; 0 without keypoints.
    pub final_keypoint_error: f64,
    /// (iteration, total loss) every 100 iterations.
    pub losses: Vec<(usize, f64)>,
}
