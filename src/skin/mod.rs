//! The skin (paper §3.4–3.8): grown from the anatomy as an isosurface of a
//! filtered density volume, anchored to the nearest ellipsoids. Plain data
//! and functions; no Bevy `App` needed.

pub mod anchor;
mod build;
pub mod grid;
pub mod isosurface;
pub mod topology;
pub mod volume;

pub use build::{Skin, SkinError, SkinParams, SkinStats, grow};

#[cfg(test)]
mod tests;
