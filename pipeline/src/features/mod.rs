//! The ViT stages' building blocks: settings and errors, descriptors of rendered views in batches,
//! the foreground of each render (PCA or G-buffer), patch matches across a view pair (thesis eq.
//! 4.2) and lifting patches to surface points. Orientation ([`crate::orient`]) and matching
//! ([`crate::matching`]) are built on them; nothing here depends on either.

mod extract;
mod foreground;
mod lift;
mod patches;
mod settings;

pub(crate) use extract::{average_with_mirrors, best_buddies, describe, Described};
pub use extract::{features, mirror_averaged};
pub use foreground::{gbuffer_foreground, iou, pca_foreground};
pub use lift::lift_patch;
pub use patches::{match_patches, PatchMatches};
pub(crate) use patches::{nearest_both_ways, normalized};
pub(crate) use settings::pair_settings;
pub use settings::{MatchError, MatchSettings, OrientScore, ORIENT_SCORES};
