//! Orientation: each shape's up axis (estimated from its ground supports, [`estimate`], or searched)
//! and B's heading about it, found by matching ViT features of cheap renders ([`search`]); which
//! axes are fixed, estimated or searched is the policy ([`UpChoice`]). Built on [`crate::features`];
//! [`crate::matching`] runs it first.

mod consistency;
pub mod estimate;
pub mod lifted;
mod policy;
mod search;

pub use consistency::{consistency, signature_agreement, Consistency};
pub use estimate::UpEstimate;
pub use policy::{Up, UpChoice};
pub(crate) use search::fixed_up;
pub use search::{
    align, align_settings, orient, ring_views, rotation_angle, Alignment, Alternative, Orientation,
    SAME_UP_MARGIN,
};
