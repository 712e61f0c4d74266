//! The square's corners and quarter turns, the layout methods and settings, the layout report.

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
