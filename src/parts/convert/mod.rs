//! The one place where files and the model meet, both ways (as Bevy's
//! `SerializedAnimationGraph` ↔ `AnimationGraph`):
//!
//! - file → model: `Anatomy::try_from(&parts)` (the anatomy, from
//!   [`AnimalParts`](crate::parts::load::AnimalParts)), [`tree()`] (with the
//!   geometry file), [`load_or_grow`] (the skin) and
//!   [`crate::parts::clip::joint_clip`];
//! - model → file: [`save`] (`BonesFile::from(&anatomy)` and the like).
//!
//! Every file → model error is located in its file (`file:line:col: problem`).

mod anatomy;
pub mod save;
mod skin;
mod tree;

pub use skin::{SkinOrigin, load_or_grow};
pub use tree::tree;
