//! The map saved with a pair's outputs (docs/FILES.md): `DIR/map_h.pt` holds h's weights (libtorch),
//! `DIR/map_h.json` what it needs besides — the two input files (with their hashes), the cones and
//! the layout and distillation settings. Loading rebuilds both layouts from the cones (the layout is
//! deterministic) and evaluates the map at any surface point of A (`semmap apply`).

use std::path::{Path, PathBuf};

use semmap_models::distil::{DistilSettings, MapH};

use super::{PairError, PairMap};
use crate::mesh::FacePoint;
use crate::mesh::{self, Mesh, RepairSettings, Repaired, Topology};
use crate::param::{ConePick, LayoutSettings, SquareParam};

/// The weights file beside `map_h.json`.
pub const WEIGHTS: &str = "map_h.pt";
/// The descriptor file.
pub const DESCRIPTOR: &str = "map_h.json";

/// One input file as the map was made from it.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct SavedInput {
    /// As given.
    pub path: PathBuf,
    /// Absolute, when it could be resolved.
    pub absolute: Option<PathBuf>,
    /// Hash of the file's bytes (a changed file is refused).
    pub hash: String,
    pub vertices: usize,
    pub faces: usize,
}

/// `DIR/map_h.json`.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct SavedMap {
    pub format: u32,
    pub a: SavedInput,
    pub b: SavedInput,
    pub cones: ConePick,
    pub layout: LayoutSettings,
    /// h's architecture (width, blocks) and how it was trained.
    pub distil: DistilSettings,
    pub weights: String,
    /// How A and B were repaired on load (absent: refused any defect); the cones index the
    /// repaired surfaces.
    #[serde(default)]
    pub repair: [Option<RepairSettings>; 2],
    /// The face counts A and B were decimated to after repair (`semmap register` on a large scan).
    #[serde(default)]
    pub decimated: [Option<usize>; 2],
}

/// A saved map, loaded: both meshes (as repaired on load), their layouts and h.
pub struct LoadedMap {
    pub a: Mesh,
    pub b: Mesh,
    /// Each file as loaded, and the way between its indices and the repaired surface's.
    pub repaired: [Repaired; 2],
    pub layout_a: SquareParam,
    pub layout_b: SquareParam,
    pub h: MapH,
}

fn saved_input(path: &Path, hash: &str, m: &Mesh) -> SavedInput {
    SavedInput {
        path: path.to_path_buf(),
        absolute: std::fs::canonicalize(path).ok(),
        hash: hash.to_string(),
        vertices: m.vertices.len(),
        faces: m.faces.len(),
    }
}

impl SavedMap {
    pub(crate) fn of(p: &PairMap) -> SavedMap {
        SavedMap {
            format: 1,
            a: saved_input(&p.inputs.a, &p.input_hashes[0], &p.repaired[0].file),
            b: saved_input(&p.inputs.b, &p.input_hashes[1], &p.repaired[1].file),
            cones: p.cones.clone(),
            layout: p.report.settings.layout.clone(),
            distil: p.report.settings.map.clone(),
            weights: WEIGHTS.to_string(),
            repair: p.repair.clone(),
            decimated: p.decimated,
        }
    }

    /// Write `dir/map_h.pt` and `dir/map_h.json`, each atomically.
    pub fn save(&self, dir: &Path, h: &MapH) -> Result<(), PairError> {
        mesh::write_atomic(&dir.join(WEIGHTS), &h.to_bytes()?)?;
        mesh::write_atomic(
            &dir.join(DESCRIPTOR),
            serde_json::to_string_pretty(self)?.as_bytes(),
        )?;
        Ok(())
    }

    /// A descriptor from `text` (read from `path`, for the errors), with the values that need no
    /// mesh checked: the format, h's architecture and the layout's iteration settings (a file is
    /// input: a width of 2^40 must be refused before h is built, a NaN tolerance before SLIM never
    /// stops).
    pub fn parse(path: &Path, text: &str) -> Result<SavedMap, PairError> {
        let bad = |msg: String| PairError::File {
            path: path.to_path_buf(),
            msg,
        };
        let saved: SavedMap =
            serde_json::from_str(text).map_err(|e| bad(format!("not a saved map: {e}")))?;
        if saved.format != 1 {
            return Err(bad(format!(
                "saved map format {}, this build reads format 1",
                saved.format
            )));
        }
        let d = &saved.distil;
        if !(1..=4096).contains(&d.width) || d.blocks > 64 {
            return Err(bad(format!(
                "h's architecture (width {}, {} blocks) is out of range (width 1–4096, at most 64 blocks)",
                d.width, d.blocks
            )));
        }
        let l = &saved.layout;
        if l.slim_iterations > 100_000 || !(l.slim_tolerance.is_finite() && l.slim_tolerance >= 0.0)
        {
            return Err(bad(format!(
                "layout settings out of range: {} SLIM iterations (at most 100000), tolerance {}",
                l.slim_iterations, l.slim_tolerance
            )));
        }
        Ok(saved)
    }

    /// Read `dir/map_h.json`, load both meshes (refused if they changed), rebuild the layouts and h.
    pub fn load(dir: &Path) -> Result<LoadedMap, PairError> {
        let path = dir.join(DESCRIPTOR);
        let text = std::fs::read_to_string(&path).map_err(|e| PairError::File {
            path: path.clone(),
            msg: format!("cannot read ({e}): is this the output folder of `semmap A B`?"),
        })?;
        let saved = SavedMap::parse(&path, &text)?;
        let [qa, qb] = &saved.repair;
        let (mut ra, mut rb) = (
            saved.a.load(&path, qa.as_ref())?,
            saved.b.load(&path, qb.as_ref())?,
        );
        for (r, n) in [(&mut ra, saved.decimated[0]), (&mut rb, saved.decimated[1])] {
            if let Some(n) = n {
                *r = mesh::repair::decimate::decimate(r, n).ok_or_else(|| PairError::File {
                    path: path.clone(),
                    msg: "the decimation the map was made on could not be repeated".to_string(),
                })?;
            }
        }
        let (a, b) = (ra.mesh.clone(), rb.mesh.clone());
        for (side, m, k) in [("A", &a, saved.cones.a), ("B", &b, saved.cones.b)] {
            let n = m.vertices.len();
            let ks = k.as_array();
            if ks.iter().any(|&v| v as usize >= n)
                || ks[0] == ks[1]
                || ks[0] == ks[2]
                || ks[1] == ks[2]
            {
                return Err(PairError::File {
                    path: path.clone(),
                    msg: format!(
                        "{side}'s cones {ks:?} are not three distinct vertices of its {n}"
                    ),
                });
            }
        }
        let (ta, tb) = (Topology::new(&a), Topology::new(&b));
        let (_, layout_a, layout_b) = crate::param::param_pair_options(
            (&a, &ta),
            (&b, &tb),
            std::slice::from_ref(&saved.cones),
            &saved.layout,
        )
        .map_err(PairError::Layout)?;
        let weights = dir.join(&saved.weights);
        let bytes = std::fs::read(&weights).map_err(|e| PairError::File {
            path: weights.clone(),
            msg: format!("cannot read: {e}"),
        })?;
        let h = MapH::from_bytes(&bytes, &saved.distil, semmap_models::device()).map_err(|e| {
            PairError::File {
                path: weights,
                msg: format!("not the weights of this map: {e}"),
            }
        })?;
        Ok(LoadedMap {
            a,
            b,
            repaired: [ra, rb],
            layout_a,
            layout_b,
            h,
        })
    }
}

impl SavedInput {
    /// The mesh, from the path as given or else its absolute form, checked against the hash.
    fn load(
        &self,
        descriptor: &Path,
        repair: Option<&RepairSettings>,
    ) -> Result<Repaired, PairError> {
        let path = [Some(&self.path), self.absolute.as_ref()]
            .into_iter()
            .flatten()
            .find(|p| p.is_file())
            .ok_or_else(|| PairError::File {
                path: self.path.clone(),
                msg: format!("not found (named by {})", descriptor.display()),
            })?;
        if super::file_hash(path)? != self.hash {
            return Err(PairError::File {
                path: path.clone(),
                msg: format!(
                    "changed since the map in {} was made from it",
                    descriptor.display()
                ),
            });
        }
        Ok(super::load_surface(path, repair)?)
    }
}

impl LoadedMap {
    /// Images on B's file of points of A's file (face + barycentrics), through h. An image in a hole
    /// that repair closed on B is the nearest point of B's real surface.
    pub fn apply(&self, points: &[FacePoint]) -> Result<Vec<FacePoint>, PairError> {
        let [ra, rb] = &self.repaired;
        for (i, p) in points.iter().enumerate() {
            if p.face as usize >= ra.file.faces.len() {
                return Err(PairError::File {
                    path: PathBuf::from(format!("point {}", i + 1)),
                    msg: format!(
                        "face {} out of range (A has {} faces)",
                        p.face,
                        ra.file.faces.len()
                    ),
                });
            }
        }
        let on_a: Vec<FacePoint> = points.iter().map(|&p| ra.from_file(p)).collect();
        let images = crate::map::apply(&self.h, &self.layout_a, &self.layout_b, &on_a)?;
        Ok(images.into_iter().map(|p| rb.to_file(p).0).collect())
    }
}
