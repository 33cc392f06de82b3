//! The skin in motion (paper §3.8), every frame: each point reprojected
//! from its anchor ellipsoid's new frame, then relaxed with the edge and
//! virtual-anchor springs (eq. 16–17); points that moved rigidly and settled
//! sleep. A baked clip replays relaxed frames instead (§4). Optionally the
//! displayed skin jiggles about the relaxed one ([`jiggle`]), and skin at
//! bent joints keeps out of its own crease (`contact`); on a model's own
//! mesh no point sinks nearer a bone than it lay at rest (`floor`).

pub(crate) mod contact;
pub(crate) mod floor;
pub mod jiggle;
pub(crate) mod mush;
pub mod playback;
pub(crate) mod relax;

pub use contact::{CREASE_MARGIN, INNER, MIN_BEND};
pub use floor::OWN_SHARE;
pub use mush::FLOOR_ROUNDS;
