//! The skin (paper §3.4–3.8): grown from the anatomy as an isosurface of a
//! filtered density volume, anchored to the nearest ellipsoids. Plain data
//! and functions; no Bevy `App` needed.

pub mod anchor;
mod build;
pub mod grid;
pub mod isosurface;
pub mod topology;
pub mod volume;

pub use build::{Skin, SkinError, SkinParams, SkinStats, diagnose, grow};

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

impl crate::parts::SkinFile {
    /// The hash of everything the skin is made from: the anatomy, the
    /// parameters and the per-segment settings and moves.
    pub fn input_hash(&self, anatomy: &Anatomy) -> u64 {
        let mut h = bake::input_hash(anatomy, &self.params());
        for b in format!("{:?}{:?}", self.segments, self.moves).bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        h
    }

    /// Grows the skin and applies the per-segment settings and moves.
    /// `path` and `text` locate errors (an unknown segment name).
    pub fn grow(
        &self,
        anatomy: &Anatomy,
        file: &crate::parts::load::Part<crate::parts::SkinFile>,
    ) -> Result<(Skin, SkinStats), FaunaError> {
        let invalid = |message: String| FaunaError::Invalid {
            location: SourceLocation::file(&file.path),
            problem: Problem::Other(message),
        };
        let (mut skin, stats) = grow(anatomy, &self.params()).map_err(|e| match e {
            // The volume's size follows from the resolution.
            SkinError::Volume(_) => FaunaError::Invalid {
                location: SourceLocation::find(&file.path, &file.text, "resolution:"),
                problem: Problem::Other(e.to_string()),
            },
            e => parameter_error(file, e.to_string()),
        })?;
        for (name, s) in self.segments.iter() {
            let Some(seg) = anatomy.tree.find(name) else {
                return Err(file.invalid(name, Problem::UnknownSegment(name.to_string())));
            };
            let points = skin.points_of_segment(anatomy, seg);
            for (what, v) in [
                ("anchor_stiffness", s.anchor_stiffness),
                ("edge_stiffness", s.edge_stiffness),
                ("anchor_length_scale", s.anchor_length_scale),
            ] {
                if let Some(v) = v
                    && !(v.is_finite() && v >= 0.0)
                {
                    return Err(file.invalid(
                        name,
                        Problem::Other(format!(
                            "segment \"{name}\": {what} must be zero or positive, got {v}"
                        )),
                    ));
                }
            }
            if let Some(k) = s.anchor_stiffness {
                skin.set_anchor_stiffness(&points, k);
            }
            if let Some(k) = s.edge_stiffness {
                skin.set_edge_stiffness_among(&points, k);
            }
            if let Some(scale) = s.anchor_length_scale {
                for &p in &points {
                    let l = skin.anchor_length[p as usize] * scale;
                    skin.set_anchor_length(anatomy, &[p], l);
                }
            }
        }
        for m in &self.moves {
            let near = bevy::math::Vec3::new(m.near.0, m.near.1, m.near.2);
            let by = bevy::math::Vec3::new(m.by.0, m.by.1, m.by.2);
            if !(near.is_finite() && by.is_finite()) {
                return Err(invalid("moves must be finite".into()));
            }
            if let Some(p) = skin.nearest_point(near) {
                skin.offset_rest_points(anatomy, &[p], by);
            }
        }
        Ok((skin, stats))
    }
}

/// The axis-aligned box around `points`: `(min, max)`, or
/// `(Vec3::MAX, Vec3::MIN)` (not finite) when there are none.
pub fn point_bounds(points: &[bevy::math::Vec3]) -> (bevy::math::Vec3, bevy::math::Vec3) {
    use bevy::math::Vec3;
    points.iter().fold((Vec3::MAX, Vec3::MIN), |(lo, hi), p| {
        (lo.min(*p), hi.max(*p))
    })
}

/// A skin-parameter error, located at the parameter its message starts
/// with (`resolution must be ...` points at `resolution:`).
fn parameter_error(
    file: &crate::parts::load::Part<crate::parts::SkinFile>,
    message: String,
) -> FaunaError {
    let field = message.split_whitespace().next().unwrap_or_default();
    FaunaError::Invalid {
        location: SourceLocation::find(&file.path, &file.text, &format!("{field}:")),
        problem: Problem::Other(message),
    }
}

/// The skin of an animal: the baked one when it is current, otherwise grown
/// from the anatomy (with the skin file's settings applied). `None` when
/// the spec names no skin file.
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
    params
        .validate()
        .map_err(|e| parameter_error(file, e.to_string()))?;
    let hash = file.value.input_hash(anatomy);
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
    let (skin, stats) = file.value.grow(anatomy, file)?;
    Ok(Some((skin, SkinOrigin::Grown(stats))))
}

pub mod coat;
mod modify;
pub mod playback;
pub mod relax;

pub use relax::{RelaxSettings, SkinState, SpringSum};
