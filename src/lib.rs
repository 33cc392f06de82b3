#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod anatomy;
pub mod animation;
pub mod asset;
pub mod components;
#[cfg(feature = "render")]
pub mod debug;
pub mod edit;
#[cfg(feature = "editor")]
pub mod editor;
pub mod ellipsoid;
#[cfg(feature = "gltf")]
pub mod gltf;
pub mod parts;
mod plugin;
pub mod skin;

pub use plugin::{FaunaPlugin, FaunaSettings, FaunaSystems, skin_mesh, skin_mut};

/// The types most users need.
pub mod prelude {
    pub use crate::anatomy::{Anatomy, AnatomyState, Pose, SegmentId, Tissue};
    pub use crate::asset::AnimalAsset;
    pub use crate::components::{
        Animal, AnimalLoadError, AnimalPose, AnimalRelax, AnimalRig, BakedPlayback, SegmentOf,
        SkinMotion, SkinVertices,
    };
    pub use crate::ellipsoid::{Ellipsoid, PlacedEllipsoid};
    pub use crate::parts::FaunaError;
    pub use crate::parts::load::AnimalParts;
    pub use crate::skin::{RelaxSettings, SpringSum};
    pub use crate::{FaunaPlugin, FaunaSettings, FaunaSystems};
}

#[cfg(test)]
pub(crate) mod test_util {
    /// A small deterministic generator (SplitMix64) for randomized tests.
    pub struct Rng(pub u64);

    impl Rng {
        /// Next 64 random bits.
        pub fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }

        /// Uniform in `[lo, hi)`.
        pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
        }
    }
}
