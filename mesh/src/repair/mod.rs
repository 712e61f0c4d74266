//! Repair on load: the ordinary defects of real files (FORMATS.md) fixed, every repair listed, and the
//! way back from the repaired mesh to the file's own vertex and face indices.
//!
//! [`repair`] runs, in order: faces with a repeated vertex dropped; zero-length edges collapsed and
//! coincident vertices on open boundaries welded; zero-area "caps" removed by splitting their
//! neighbour; duplicate faces dropped; the extra faces of non-manifold edges (fins) removed, those of
//! the smallest sheets first; pinched vertices split into one copy per fan; small floating components
//! dropped; the orientation made consistent (the file's majority kept); holes closed (ear clipping,
//! refinement to the boundary's edge length, bi-Laplacian fairing; [`holes`]); the surface turned
//! outward; unreferenced vertices dropped. What repair would change materially is refused with the
//! reason ([`Refusal`]): a handle, holes larger than the settings allow, several large components.
//!
//! A clean closed genus-0 mesh comes back unchanged (same arrays, no repairs listed).

mod clean;
pub mod decimate;
pub mod holes;

use std::sync::OnceLock;

use crate::closest::ClosestPoint;
use crate::correspondence::FacePoint;
use crate::{Mesh, SurfacePoint};

/// `face_origin` of a face added to close a hole; `vertex_origin` of a vertex added there.
pub const FILL: u32 = u32::MAX;
/// `face_corner` of a piece of a file face split by repair (real surface, but its corners are not
/// the file face's).
pub const SPLIT: [u8; 3] = [u8::MAX; 3];

/// How far repair may go.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RepairSettings {
    /// Components holding less than this fraction of the total area are dropped as floaters; a
    /// second component larger than that is refused.
    pub max_floater_area: f64,
    /// Holes are closed when all their fills together add at most this fraction of the surface's
    /// area; larger holes are refused.
    pub max_fill_area: f64,
}

impl Default for RepairSettings {
    /// What `semmap A B` repairs: floaters under 5 % of the area, holes adding up to 5 %.
    fn default() -> Self {
        RepairSettings {
            max_floater_area: 0.05,
            max_fill_area: 0.05,
        }
    }
}

impl RepairSettings {
    /// For raw scans (`semmap register`): holes adding up to 20 % of the area are filled.
    pub fn for_scans() -> Self {
        RepairSettings {
            max_floater_area: 0.05,
            max_fill_area: 0.20,
        }
    }
}

/// What a repair step did.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RepairKind {
    DegenerateFaces,
    WeldedVertices,
    DuplicateFaces,
    NonManifoldEdges,
    NonManifoldVertices,
    Floaters,
    Orientation,
    Holes,
    UnreferencedVertices,
    /// Not a repair: the surface simplified for the stages (`semmap register` on large scans).
    Decimated,
}

/// One repair: what, how many, and where (the first offenders, in the file's indices).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RepairAction {
    pub kind: RepairKind,
    pub count: usize,
    /// In words, e.g. "dropped 2 duplicate faces".
    pub what: String,
    /// Up to eight file faces or vertices (as `what` says) where it was done.
    pub at: Vec<usize>,
}

impl std::fmt::Display for RepairAction {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.what)?;
        if !self.at.is_empty() {
            let at: Vec<String> = self.at.iter().map(|x| x.to_string()).collect();
            write!(f, " (at {}", at.join(", "))?;
            if self.count > self.at.len() {
                write!(f, ", …")?;
            }
            write!(f, ")")?;
        }
        Ok(())
    }
}

/// Why a mesh cannot be repaired into a closed genus-0 surface without changing it materially.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Refusal {
    #[error("after repair the surface has genus {genus} ({genus} handle(s)); semmap needs genus 0 — cut or fill the handle in a mesh editor")]
    Handle { genus: i64 },
    #[error("its {holes} hole(s) are too large to close: filling them would add {percent:.1}% of the surface area (the largest has {largest} boundary edges), more than the {limit:.0}% allowed; {hint}")]
    LargeHoles {
        holes: usize,
        percent: f64,
        largest: usize,
        limit: f64,
        hint: &'static str,
    },
    #[error("it is mostly holes: closing its {holes} hole(s) would add {percent:.0}% of the surface area; a large part of the shape is missing")]
    MostlyHoles { holes: usize, percent: f64 },
    #[error("it has {count} large components (percent of the area: {percents}); one surface is needed — split the file and map each part")]
    Components { count: usize, percents: String },
    #[error("the surface cannot be oriented consistently (a one-sided, Möbius-like band through face {face})")]
    NonOrientable { face: usize },
    #[error("nothing is left after dropping its degenerate and duplicate faces")]
    Empty,
    #[error("still not a closed genus-0 surface after repair: {0}")]
    Remaining(String),
}

/// A repaired mesh and the way back to the file it came from.
#[derive(Clone, Debug)]
pub struct Repaired {
    /// The closed genus-0 surface the stages work on.
    pub mesh: Mesh,
    /// The mesh as the file gave it.
    pub file: Mesh,
    /// Per repaired vertex: its file vertex (a split copy names the vertex it came from), or [`FILL`].
    pub vertex_origin: Vec<u32>,
    /// Per file vertex: the repaired vertex whose map it takes (itself where kept; a dropped vertex
    /// takes its nearest kept vertex).
    pub vertex_of_file: Vec<u32>,
    /// Per file vertex: true where it is kept on the repaired surface (not dropped).
    pub kept: Vec<bool>,
    /// Per repaired face: its file face, or [`FILL`] where it closes a hole.
    pub face_origin: Vec<u32>,
    /// Per repaired face with a file origin: corner k of the repaired face is corner
    /// `face_corner[f][k]` of the file face ([`SPLIT`] for a piece of a split file face).
    pub face_corner: Vec<[u8; 3]>,
    /// Every repair done, in order; empty when the file was clean.
    pub log: Vec<RepairAction>,
    /// The file faces on the repaired surface (what a point converts to), sorted.
    pub real_file_faces: Vec<u32>,
    file_faces: OnceLock<(ClosestPoint, Vec<u32>)>,
    repaired_faces: OnceLock<ClosestPoint>,
    face_of_file: OnceLock<Vec<u32>>,
}

impl Repaired {
    /// A clean mesh as its own repair (nothing changed).
    pub fn identity(mesh: Mesh) -> Self {
        let nv = mesh.vertices.len();
        let nf = mesh.faces.len();
        let mut used = vec![false; nv];
        for f in &mesh.faces {
            for &v in f {
                used[v as usize] = true;
            }
        }
        Repaired {
            file: mesh.clone(),
            mesh,
            vertex_origin: (0..nv as u32).collect(),
            vertex_of_file: (0..nv as u32).collect(),
            kept: used,
            face_origin: (0..nf as u32).collect(),
            face_corner: vec![[0, 1, 2]; nf],
            log: Vec::new(),
            real_file_faces: (0..nf as u32).collect(),
            file_faces: OnceLock::new(),
            repaired_faces: OnceLock::new(),
            face_of_file: OnceLock::new(),
        }
    }

    /// True when something was repaired.
    pub fn changed(&self) -> bool {
        !self.log.is_empty()
    }

    /// True when repaired face `f` closes a hole.
    pub fn is_fill(&self, f: u32) -> bool {
        self.face_origin[f as usize] == FILL
    }

    /// Number of faces added to close holes.
    pub fn fill_faces(&self) -> usize {
        self.face_origin.iter().filter(|&&o| o == FILL).count()
    }

    /// A point of the repaired mesh in the file's faces, and whether it lay in a filled hole (then it
    /// is the nearest point of the file's real surface).
    pub fn to_file(&self, p: FacePoint) -> (FacePoint, bool) {
        let o = self.face_origin[p.face as usize];
        let c = self.face_corner[p.face as usize];
        if o != FILL && c != SPLIT {
            let mut bary = [0.0; 3];
            for k in 0..3 {
                bary[c[k] as usize] = p.bary[k];
            }
            return (FacePoint::new(o, bary), false);
        }
        let (tree, faces) = self.file_faces.get_or_init(|| {
            let faces = self.real_file_faces.clone();
            let sub = Mesh::new(
                self.file.vertices.clone(),
                faces.iter().map(|&f| self.file.faces[f as usize]).collect(),
            );
            (ClosestPoint::new(&sub), faces)
        });
        let q = SurfacePoint::Face {
            f: p.face,
            bary: p.bary,
        }
        .position(&self.mesh);
        let fp = match tree.query(q) {
            Some((SurfacePoint::Face { f, bary }, _)) => FacePoint::new(faces[f as usize], bary),
            _ => FacePoint::new(0, [1.0, 0.0, 0.0]),
        };
        (fp, o == FILL)
    }

    /// A point on the file's faces as a point of the repaired mesh.
    pub fn from_file(&self, p: FacePoint) -> FacePoint {
        let map = self.face_of_file.get_or_init(|| {
            let mut m = vec![FILL; self.file.faces.len()];
            for (r, &o) in self.face_origin.iter().enumerate() {
                if o != FILL && self.face_corner[r] != SPLIT {
                    m[o as usize] = r as u32;
                }
            }
            m
        });
        let r = map.get(p.face as usize).copied().unwrap_or(FILL);
        if r != FILL {
            let c = self.face_corner[r as usize];
            return FacePoint::new(r, [0, 1, 2].map(|k| p.bary[c[k] as usize]));
        }
        let tree = self
            .repaired_faces
            .get_or_init(|| ClosestPoint::new(&self.mesh));
        let q = SurfacePoint::Face {
            f: p.face,
            bary: p.bary,
        }
        .position(&self.file);
        match tree.query(q) {
            Some((SurfacePoint::Face { f, bary }, _)) => FacePoint::new(f, bary),
            _ => FacePoint::new(0, [1.0, 0.0, 0.0]),
        }
    }

    /// A table over the repaired mesh's vertices (images on `target`'s repaired mesh) as a table
    /// over this file's vertices (images on `target`'s file), with, per line, whether the image fell
    /// into one of `target`'s filled holes.
    pub fn file_table(
        &self,
        table: &[FacePoint],
        target: &Repaired,
    ) -> (Vec<FacePoint>, Vec<bool>) {
        self.vertex_of_file
            .iter()
            .map(|&r| target.to_file(table[r as usize]))
            .unzip()
    }
}

/// Repair `mesh` into a closed, oriented, connected genus-0 surface, or say why that would change it
/// materially. A clean mesh comes back unchanged.
pub fn repair(mesh: &Mesh, s: &RepairSettings) -> Result<Repaired, Refusal> {
    if crate::validate(mesh).is_genus0_surface() {
        return Ok(Repaired::identity(mesh.clone()));
    }
    let mut w = clean::Work::new(mesh);
    w.drop_repeated();
    w.weld();
    w.split_caps();
    w.drop_duplicates();
    w.remove_fins();
    w.split_pinches();
    w.drop_floaters(s)?;
    w.orient()?;
    holes::fill(&mut w, s)?;
    w.outward();
    w.finish()
}

#[cfg(test)]
mod tests;
