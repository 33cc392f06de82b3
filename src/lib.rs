//! Animals for [Bevy](https://bevyengine.org) built from anatomy: bones,
//! muscles and soft tissue ("stuffing") made of ellipsoids on a tree of
//! body segments, covered by a skin that is grown automatically (or a rigged
//! model's own mesh) and follows the anatomy as the joints move, bulging
//! where muscles shorten and keeping its volume where linear-blend skinning
//! collapses.
//!
//! The method is Jane Wilhelms' *Modeling Animals with Bones, Muscles, and
//! Skin* (UCSC-CRL-95-01, 1995); its equations are implemented as written,
//! with the equation number beside each, and every deviation is documented
//! where it is made.
//!
//! # Quick start
//!
//! ```toml
//! [dependencies]
//! bevy = "0.19"
//! bevy_fauna = { version = "0.1", features = ["gltf"] }
//! ```
//!
//! ```no_run
//! use bevy::prelude::*;
//! use bevy_fauna::prelude::*;
//!
//! fn main() {
//!     App::new()
//!         .add_plugins((DefaultPlugins, FaunaPlugins::default()))
//!         .add_systems(Startup, |mut commands: Commands, assets: Res<AssetServer>| {
//!             // RON part files, or (feature `gltf`) a spec naming a rigged model.
//!             commands.spawn(Animal(assets.load("animals/two_armed/two_armed.animal.ron")));
//!         })
//!         .run();
//! }
//! ```
//!
//! The animal appears skinned, with an `AnimationPlayer` playing the clips
//! its [`AnimalAsset`](asset::AnimalAsset) lists, or posed by an
//! [`AnimalPose`](components::AnimalPose). Hot reload of any part file
//! updates it live; a broken file gives an
//! [`AnimalLoadError`](components::AnimalLoadError) naming the file, line
//! and column, and the animal stays as it was. Observe
//! [`AnimalReady`](components::AnimalReady),
//! [`AnimalReloaded`](components::AnimalReloaded) and
//! [`AnimalLoadFailed`](components::AnimalLoadFailed) on the animal entity.
//!
//! | bevy_fauna | Bevy | Rust |
//! | --- | --- | --- |
//! | 0.1 | 0.19 | 1.95 or newer |
//!
//! # Features
//!
//! | feature | default | what it adds |
//! | --- | --- | --- |
//! | `render` | yes | a PBR material on the skin, the display layers (`debug`), a model's own material and textures, `material::SkinMaterial` for a material of your own |
//! | `gltf` | no | specs that name a rigged glTF model (its mesh as the skin), glTF import and export (module `gltf`) |
//! | `cli` | no | the `fauna` command-line tool (with `gltf`) |
//! | `editor` | no | the interactive anatomy editor on bevy_egui (module `editor`) |
//!
//! # Where things are
//!
//! From the paper's model up to the plugins, each module using only those
//! before it:
//!
//! - [`ellipsoid`]: the closest point on an ellipsoid (§3.6, eq. 5–15).
//! - [`anatomy`]: the segment tree, bones, muscles (eq. 1–4) and stuffing.
//! - [`animation`]: keyframed joint clips (Hermite).
//! - [`skin`]: the skin grown (§3.5), anchored (§3.6) and moved (§3.8).
//! - [`parts`]: the RON part files, their located errors and saving.
//! - [`asset`]: the `.animal.ron` asset and its loader.
//! - the plugins: [`FaunaPlugins`] (its members [`FaunaAssetPlugin`],
//!   [`FaunaRigPlugin`], [`FaunaSkinPlugin`], `scene::FaunaScenePlugin`),
//!   its schedule sets ([`FaunaSystems`], [`FaunaStep`]), [`components`],
//!   level of [`detail`], and with feature `gltf` a glTF scene taken over
//!   (`scene`).
//! - [`edit`]: an editing session over part files (what the editor and the
//!   CLI use).
//!
//! The repository's README has the menagerie, the editor, the CLI, the
//! file formats and the measured performance.
#![warn(missing_docs)]
// docs.rs (nightly, `--cfg docsrs`): feature-gated items say which feature.
#![cfg_attr(docsrs, feature(doc_cfg))]

// Layers, bottom-up (README, "Layout"); a module uses only those above it
// in this list, and `tests/layers.rs` checks it:
// math, the model, the formats, the asset, the plugins, the tools.
pub mod ellipsoid;

pub mod anatomy;
pub mod animation;
pub mod skin;

pub mod parts;

#[cfg(feature = "gltf")]
pub mod gltf;

pub mod asset;

mod plugin;

pub mod edit;
#[cfg(feature = "editor")]
pub mod editor;

// The plugin's members have one path each: their modules and plugins
// at the root (the `plugin` module itself is private).
#[cfg(feature = "render")]
pub use plugin::debug;
#[cfg(feature = "render")]
pub use plugin::material;
pub use plugin::rig::FaunaRigPlugin;
#[cfg(feature = "gltf")]
pub use plugin::scene;
pub use plugin::skin::{FaunaSkinPlugin, skin_mut};
pub use plugin::spawn::FaunaAssetPlugin;
pub use plugin::{FaunaPlugins, FaunaSettings, FaunaStep, FaunaSystems, components, detail};

/// The README's code blocks, compiled as doctests (the README is the
/// repository's page; the crate docs above are docs.rs's).
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;

/// The types most users need.
pub mod prelude {
    pub use crate::anatomy::{Anatomy, AnatomyState, Pose, SegmentId, Tissue};
    pub use crate::animation::MuscleActivation;
    pub use crate::asset::AnimalAsset;
    pub use crate::components::{
        Animal, AnimalJiggle, AnimalLoadError, AnimalLoadFailed, AnimalPose, AnimalReady,
        AnimalReflex, AnimalRelax, AnimalReloaded, AnimalRig, BakedPlayback, PartOf, RigParts,
        RigSegments, RigSkin, RigState, SegmentOf, SkinJiggle, SkinMotion, SkinOf, SkinVertices,
        Skinning,
    };
    #[cfg(feature = "render")]
    pub use crate::components::{AnimalBackend, Backend};
    pub use crate::ellipsoid::{Ellipsoid, PlacedEllipsoid};
    #[cfg(feature = "render")]
    pub use crate::material::{FaunaMaterialPlugin, SkinMaterial};
    pub use crate::parts::FaunaError;
    pub use crate::parts::load::AnimalParts;
    #[cfg(feature = "gltf")]
    pub use crate::scene::{AnatomySkin, SceneAnatomy};
    pub use crate::skin::{RelaxSettings, SpringSum, SweepOrder};
    pub use crate::{FaunaPlugins, FaunaSettings, FaunaStep, FaunaSystems};
}

#[cfg(test)]
mod test_util;
