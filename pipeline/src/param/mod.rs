//! Cones, the tree cut, and the square parametrization: the domain the inter-surface map lives on.
//!
//! - [`cones`]: three corresponding cone pairs from the fuzzy matches (thesis §4.2.6).
//! - [`cut`]: two shortest edge paths from the root cone, the mesh split along them into a disk.
//! - [`square`]: the disk onto [−1, 1]² (Tutte, then SLIM), the boundary paired by quarter turns about
//!   the cones, with the guarantees checked.
//! - [`locate`]: UV → (face, barycentrics) point location.

pub mod cones;
pub mod cut;
pub mod draw;
pub mod locate;
pub mod square;
pub mod tiles;

pub use cones::{landmark_cone_options, pick_cone_options, pick_cones, ConePick, ConeSettings};
pub use cut::{cut_through, Cones, CutMesh};
pub use locate::UvLocator;
pub use square::disk::{parametrize_disk, DiskEnergy, DiskParam, DiskReport, DiskSettings};
pub use square::{Layout, LayoutReport, LayoutSettings, SeamPair, Uv, CORNERS};

use crate::mesh::{Mesh, SurfacePoint, Topology, Vec3};

#[derive(Debug, thiserror::Error)]
pub enum ParamError {
    #[error("cones: cone vertex {0} is not a vertex of the surface")]
    ConeOffSurface(u32),
    #[error("cones: the cones are not distinct (root {root}, a {a}, c {c})")]
    ConesNotDistinct { root: u32, a: u32, c: u32 },
    #[error("cones: cones {0} and {1} are adjacent; cones must be apart")]
    ConesAdjacent(u32, u32),
    #[error("cones: match face {a} / {b} is not on the meshes")]
    MatchOffMesh { a: u32, b: u32 },
    #[error("cones: no fuzzy matches to pick cones from")]
    NoMatches,
    #[error("cones: only {found} of {candidates} matched region pairs are at least {tau:.2} apart: too few or too concentrated fuzzy matches")]
    ConesTooClose {
        found: usize,
        candidates: usize,
        tau: f64,
    },
    #[error("cones: no cone choice to try")]
    NoConeChoice,
    #[error("cut: {0}")]
    Cut(CutFault),
    #[error("sparse solve failed: {what}: {detail}")]
    Solve {
        what: &'static str,
        /// The solver's own message.
        detail: String,
    },
    #[error("not a disk: {0}")]
    NotDisk(String),
    #[error("the layout is not bijective: {flipped} flipped or degenerate UV triangles")]
    NotBijective { flipped: usize },
    #[error(transparent)]
    Geodesic(#[from] crate::geodesic::GeodesicError),
}

/// Why a cut through three cones failed.
#[derive(Debug, thiserror::Error)]
pub enum CutFault {
    #[error("no edge path from the root {root} to cone {to} avoiding {avoiding}")]
    NoPath {
        root: u32,
        to: u32,
        avoiding: &'static str,
    },
    #[error("cut path left the edges")]
    PathLeftEdges,
    #[error("edge ({0}, {1}) has {2} faces: the surface must be closed and manifold")]
    NotManifold(u32, u32, usize),
    #[error("the cut boundary is not a simple loop at vertex {0}")]
    NotSimple(u32),
    #[error("the root has no boundary copy facing the path to a")]
    RootCopy,
    #[error("the cut boundary is not one closed loop")]
    NotOneLoop,
    #[error("the boundary loop has {found} vertices, expected {expected}")]
    LoopLength { found: usize, expected: usize },
    #[error("the boundary loop does not pass root → a → root → c in order")]
    Order,
    #[error("the cut surface is not a disk (Euler characteristic {chi}, {loops} boundary loops): is the mesh genus 0?")]
    NotDisk { chi: i64, loops: usize },
}

/// The cones with each of the three as the root (the given one first); the same index in two lists
/// re-roots two corresponding cone triples alike.
pub fn rerootings(c: Cones) -> [Cones; 3] {
    [
        c,
        Cones {
            root: c.a,
            a: c.root,
            c: c.c,
        },
        Cones {
            root: c.c,
            a: c.a,
            c: c.root,
        },
    ]
}

/// Both shapes of a pair laid out with corresponding cones: the first root choice (see
/// [`rerootings`]) for which both layouts are bijective.
pub fn param_pair(
    a: (&Mesh, &Topology),
    b: (&Mesh, &Topology),
    cones_a: Cones,
    cones_b: Cones,
    s: &LayoutSettings,
) -> Result<(SquareParam, SquareParam), ParamError> {
    let mut last = None;
    for (ca, cb) in rerootings(cones_a).into_iter().zip(rerootings(cones_b)) {
        let pa = match SquareParam::new(a.0, a.1, ca, s) {
            Ok(p) => p,
            Err(e @ (ParamError::NotBijective { .. } | ParamError::Solve { .. })) => {
                last = Some(e);
                continue;
            }
            Err(e) => return Err(e),
        };
        match SquareParam::new(b.0, b.1, cb, s) {
            Ok(pb) => return Ok((pa, pb)),
            Err(e @ (ParamError::NotBijective { .. } | ParamError::Solve { .. })) => last = Some(e),
            Err(e) => return Err(e),
        }
        tracing::warn!(
            "layouts with roots {} / {} not bijective; trying another root",
            ca.root,
            cb.root
        );
    }
    Err(last.unwrap_or(ParamError::NotBijective { flipped: 0 }))
}

/// Layouts of a pair for the first of several cone choices (see [`pick_cone_options`]) that gives
/// bijective layouts with some root; returns the choice used.
pub fn param_pair_options(
    a: (&Mesh, &Topology),
    b: (&Mesh, &Topology),
    options: &[ConePick],
    s: &LayoutSettings,
) -> Result<(ConePick, SquareParam, SquareParam), ParamError> {
    let mut last = None;
    for (k, pick) in options.iter().enumerate() {
        match param_pair(a, b, pick.a, pick.b, s) {
            Ok((pa, pb)) => {
                if k > 0 {
                    tracing::warn!("layouts: cone choice {} of {} used (the earlier ones squeeze a part of a shape below f64's resolution)", k + 1, options.len());
                }
                return Ok((pick.clone(), pa, pb));
            }
            Err(e @ (ParamError::NotBijective { .. } | ParamError::Solve { .. })) => last = Some(e),
            Err(e) => return Err(e),
        }
    }
    Err(last.unwrap_or(ParamError::NoConeChoice))
}

/// A closed genus-0 mesh cut through three cones and laid out on the square (or, for an orbifold
/// layout, on another fundamental domain of the square's symmetry group, seen through its cover of
/// the square: [`tiles::Cover`]).
pub struct SquareParam {
    pub cut: CutMesh,
    /// UV per cut-mesh vertex (the layout; in the square unless `orbifold`).
    pub uv: Vec<Uv>,
    pub seams: Vec<SeamPair>,
    pub report: LayoutReport,
    /// Whether the boundary is free (bound by the seam pairing only).
    pub orbifold: bool,
    /// The square as triangles: the layout itself, or turned copies of an orbifold layout's.
    pub cover: tiles::Cover,
    /// Point location on `cover`.
    pub locator: UvLocator,
}

impl SquareParam {
    pub fn new(
        mesh: &Mesh,
        topo: &Topology,
        cones: Cones,
        s: &LayoutSettings,
    ) -> Result<Self, ParamError> {
        let cut = cut_through(mesh, topo, cones)?;
        let (uv, seams, report) = square::layout(mesh, &cut, s)?;
        let orbifold = s.layout.is_orbifold();
        let cover = if orbifold {
            tiles::Cover::of_layout(&uv, &cut.faces)
        } else {
            tiles::Cover::identity(&uv, &cut.faces)
        };
        let locator = UvLocator::new(&cover.uv, &cover.faces);
        Ok(SquareParam {
            cut,
            uv,
            seams,
            report,
            orbifold,
            cover,
            locator,
        })
    }

    /// [`Self::new`], and when the layout is not bijective in floating point (a Tutte start squeezes
    /// long protrusions off the cut by 1e-30 and more), again with each other cone as the root: the
    /// cut paths change and so does what is squeezed. Returns the cones used.
    pub fn new_any_root(
        mesh: &Mesh,
        topo: &Topology,
        cones: Cones,
        s: &LayoutSettings,
    ) -> Result<Self, ParamError> {
        let mut first = None;
        for c in rerootings(cones) {
            match SquareParam::new(mesh, topo, c, s) {
                Ok(p) => return Ok(p),
                Err(e @ (ParamError::NotBijective { .. } | ParamError::Solve { .. })) => {
                    tracing::warn!("layout with root {}: {e}; trying another root", c.root);
                    first.get_or_insert(e);
                }
                Err(e) => return Err(e),
            }
        }
        Err(first.unwrap_or(ParamError::NotBijective { flipped: 0 }))
    }

    /// One shape without matches: cones spread by farthest points ([`cones::spread_cone_triples`]
    /// of 5 samples), the most spread triple whose layout is bijective (any root).
    pub fn for_shape(mesh: &Mesh, topo: &Topology, s: &LayoutSettings) -> Result<Self, ParamError> {
        let mut first = None;
        for c in cones::spread_cone_triples(mesh, 5)? {
            match SquareParam::new_any_root(mesh, topo, c, s) {
                Ok(p) => return Ok(p),
                Err(e @ (ParamError::NotBijective { .. } | ParamError::Solve { .. })) => {
                    first.get_or_insert(e);
                }
                Err(e) => return Err(e),
            }
        }
        Err(first.unwrap_or(ParamError::NotBijective { flipped: 0 }))
    }

    /// UV of the point at `bary` in input face `f`.
    pub fn uv_in_face(&self, f: u32, bary: [f64; 3]) -> Uv {
        let p =
            crate::mesh::correspondence::blend(self.cut.faces[f as usize], bary, |v| self.uv[v]);
        self.into_square(p)
    }

    /// A layout UV brought into the square (the identity for a layout on the square).
    pub fn into_square(&self, p: Uv) -> Uv {
        if self.orbifold {
            tiles::fold(p).0
        } else {
            p
        }
    }

    /// UV in the square of cut-mesh vertex `c`.
    pub fn vertex_uv(&self, c: u32) -> Uv {
        self.into_square(self.uv[c as usize])
    }

    /// The corner UVs of input face `f`, kept together: the triangle turned by the element that
    /// brings its centroid into the square (so it may reach a little past the square's sides).
    pub fn face_uvs(&self, f: u32) -> [Uv; 3] {
        let t = self.cut.faces[f as usize].map(|v| self.uv[v as usize]);
        if !self.orbifold {
            return t;
        }
        let c = [0, 1].map(|i| (t[0][i] + t[1][i] + t[2][i]) / 3.0);
        let (_, g) = tiles::fold(c);
        t.map(|p| g.apply(p))
    }

    /// The input face and barycentrics at `uv` (`None` outside the square).
    pub fn locate(&self, uv: Uv) -> Option<(u32, [f64; 3])> {
        let (t, b) = self.locator.locate(uv)?;
        Some((self.cover.face[t as usize], b))
    }

    /// The cover triangle and barycentrics at `uv` (`None` outside the cover).
    pub fn locate_cover(&self, uv: Uv) -> Option<(u32, [f64; 3])> {
        self.locator.locate(uv)
    }

    /// The input mesh as OBJ text with these UVs: `v` lines in input order, one `vt` per cut-mesh
    /// vertex (seam vertices have two), faces `v/vt` in input order.
    pub fn obj_with_uv(&self, mesh: &Mesh) -> String {
        use std::fmt::Write;
        let mut s =
            String::with_capacity(64 * (mesh.vertices.len() + self.uv.len() + mesh.faces.len()));
        s.push_str(if self.orbifold {
            "# semmap cut: orbifold parametrization (cones at (-1,1), (1,-1) and the root at (1,1) ~ (-1,-1); \
             the layout tiles the plane under the quarter turns about (-1,1) and (1,-1)); seam vertices have one vt per side\n"
        } else {
            "# semmap cut: square parametrization ([-1,1]^2); seam vertices have one vt per side\n"
        });
        for v in &mesh.vertices {
            let _ = writeln!(s, "v {} {} {}", v[0], v[1], v[2]);
        }
        for t in &self.uv {
            let _ = writeln!(s, "vt {} {}", t[0], t[1]);
        }
        for (f, c) in mesh.faces.iter().zip(&self.cut.faces) {
            let _ = writeln!(
                s,
                "f {}/{} {}/{} {}/{}",
                f[0] + 1,
                c[0] + 1,
                f[1] + 1,
                c[1] + 1,
                f[2] + 1,
                c[2] + 1
            );
        }
        s
    }

    /// The 3D point at `uv` on the input mesh (the exact piecewise-linear map).
    pub fn position(&self, mesh: &Mesh, uv: Uv) -> Option<Vec3> {
        let (f, b) = self.locate(uv)?;
        Some(SurfacePoint::Face { f, bary: b }.position(mesh))
    }
}
