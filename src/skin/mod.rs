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

pub mod bake;

use crate::anatomy::Anatomy;
use crate::parts::load::AnimalParts;
use crate::parts::{FaunaError, Problem, SourceLocation};

/// Where a loaded skin came from.
#[derive(Clone, Debug, PartialEq)]
pub enum SkinOrigin {
    /// Read from the baked file, which matched the anatomy and parameters.
    Baked,
    /// Grown now: there was no baked file, or it was stale (its anatomy or
    /// parameters have changed since).
    Grown(SkinStats),
}

/// The skin of an animal: the baked one when it is current, otherwise grown
/// from the anatomy. `None` when the spec names no skin file.
///
/// A baked file that cannot be decoded is an error (naming it), not silently
/// replaced: it may hold edits the user saved.
pub fn load_or_grow(
    anatomy: &Anatomy,
    parts: &AnimalParts,
) -> Result<Option<(Skin, SkinOrigin)>, FaunaError> {
    let Some(file) = &parts.skin else {
        return Ok(None);
    };
    let params = file.value.params();
    let invalid = |message: String| FaunaError::Invalid {
        location: SourceLocation::file(&file.path),
        problem: Problem::Other(message),
    };
    params.validate().map_err(|e| invalid(e.to_string()))?;
    let hash = bake::input_hash(anatomy, &params);
    if let Some((path, bytes)) = &parts.baked_skin {
        let (skin, baked_hash) =
            bake::decode(bytes, anatomy.ellipsoid_count()).map_err(|message| {
                FaunaError::Invalid {
                    location: SourceLocation::file(path),
                    problem: Problem::Other(message),
                }
            })?;
        if baked_hash == hash {
            return Ok(Some((skin, SkinOrigin::Baked)));
        }
    }
    let (skin, stats) = grow(anatomy, &params).map_err(|e| invalid(e.to_string()))?;
    Ok(Some((skin, SkinOrigin::Grown(stats))))
}
mod modify;
pub mod relax;

pub use relax::{RelaxSettings, SkinState, SpringSum};
pub mod playback;
