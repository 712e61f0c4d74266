//! Scan-to-template registration (`semmap register SCAN TEMPLATE`): the pair pipeline with the scan as
//! A, prepared for what raw scans carry. The scan is repaired with [`RepairSettings::for_scans`]:
//! floaters and non-manifold bits go, holes up to 20 % of the area are closed (ear clipping,
//! refinement, bi-Laplacian fairing) so the renders see a closed surface, and matches that land on a
//! fill are not used as evidence. The outputs index every vertex of the scan file as given, say which
//! scan vertices are real surface (`a_real.txt`) and which template vertices map into a filled hole
//! (`b_to_a_in_hole.txt`; their line in `b_to_a.txt` is the nearest point of the real scan). A scan
//! with more faces than [`PairSettings::max_faces`] is decimated for the stages, as in every pair
//! ([`crate::pair::decimate_for_stages`]); its table is then evaluated through h at every vertex of
//! the scan file, not only at the kept ones.
//!
//! ```no_run
//! use semmap::register::{self, RegisterSettings};
//! let s = RegisterSettings::for_files("scan.ply".as_ref(), "template.obj".as_ref());
//! let cache = semmap::cache::StageCache::new("out".as_ref(), true);
//! let mut map = register::run("scan.ply".as_ref(), "template.obj".as_ref(), &s, &cache, &mut |_| {})?;
//! register::write(&mut map, "out".as_ref())?;
//! # Ok::<(), semmap::pair::PairError>(())
//! ```

use std::path::Path;
use std::time::Instant;

use crate::cache::StageCache;
use crate::mesh::RepairSettings;
use crate::pair::{self, PairError, PairInputs, PairMap, PairSettings, Progress};

/// Taubin steps of the scan's rendered copy ([`crate::matching::MatchSettings::smooth`]) by
/// default: none. Five steps were measured no better on SMAL_r's generated scans (noise 0.2 % of
/// the diagonal; Acc mean of the first 5 pairs 29.8 smoothed against 29.6 as scanned,
/// docs/BENCHMARKS.md); `--smooth-renders` is there for noisier scans.
pub const SMOOTH_SCAN: usize = 0;

/// What registration runs with: the pair settings, with the scan's repair for scans. A scan with
/// more faces than `pair.max_faces` is decimated for the stages, as in every pair.
#[derive(Clone, Debug)]
pub struct RegisterSettings {
    pub pair: PairSettings,
}

impl RegisterSettings {
    /// `semmap register`'s defaults: `semmap A B`'s for the two files, the scan repaired as a scan.
    pub fn for_files(scan: &Path, template: &Path) -> Self {
        let mut pair = PairSettings::for_files(scan, template);
        pair.repair = [
            Some(RepairSettings::for_scans()),
            Some(RepairSettings::default()),
        ];
        pair.matching.smooth = [SMOOTH_SCAN, 0];
        RegisterSettings { pair }
    }
}

/// Register `scan` onto `template`: the map both ways, in the files' indices.
pub fn run(
    scan: &Path,
    template: &Path,
    s: &RegisterSettings,
    cache: &StageCache,
    progress: Progress,
) -> Result<PairMap, PairError> {
    let started = Instant::now();
    let inputs = PairInputs::new(scan, template);
    let (ra, rb) = pair::load_pair(&inputs, &s.pair, progress)?;
    pair::run_loaded(&inputs, ra, rb, &s.pair, cache, progress, started)
}

/// Write the pair outputs, and the scan's masks even when the scan needed no repair.
pub fn write(map: &mut PairMap, dir: &Path) -> Result<(), PairError> {
    std::fs::create_dir_all(dir).map_err(|e| PairError::File {
        path: dir.to_path_buf(),
        msg: format!("cannot create the output folder: {e}"),
    })?;
    map.write_masks(dir, [true, false])?;
    map.write(dir)
}
