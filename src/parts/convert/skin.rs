//! The skin file → the model's [`Skin`]: the baked skin when it is current,
//! otherwise grown (§3.5–3.6) and with the file's §3.7 settings applied;
//! every error located in the skin file.

use crate::anatomy::Anatomy;
use crate::parts::load::{AnimalParts, Part};
use crate::parts::{
    FaunaError, MAX_COORDINATE, Problem, SkinFile, SourceLocation, find_nth_position,
};
use crate::skin::grow::isosurface::TriMesh;
use crate::skin::{Skin, SkinError, SkinStats, bake, grow_onto};
use bevy::math::Vec3;

/// Where a loaded skin came from.
#[derive(Clone, Debug, PartialEq)]
#[expect(
    clippy::large_enum_variant,
    reason = "returned once per load, never held in bulk: boxing the stats would buy nothing"
)]
pub enum SkinOrigin {
    /// Read from the baked file, which matched the anatomy and parameters.
    Baked,
    /// Grown now: there was no baked file, or it was stale (its anatomy or
    /// parameters have changed since).
    Grown(SkinStats),
}

impl SkinFile {
    /// The hash of everything the skin is made from: the anatomy, the
    /// parameters and the per-segment settings, moves and brushes.
    pub fn input_hash(&self, anatomy: &Anatomy) -> u64 {
        let mut h = bake::input_hash(anatomy, &self.params);
        let fit = &self.fit;
        for b in format!(
            "{:?}{:?}{:?}{fit:?}",
            self.segments, self.moves, self.brushes
        )
        .bytes()
        {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        h
    }

    /// Grows the skin (fitted onto `fit_target`, the surface
    /// [`AnimalParts::fit_target`] read, if any) and applies the
    /// per-segment settings, moves and brushes. `file` locates errors (an
    /// unknown segment name).
    ///
    /// # Errors
    ///
    /// [`FaunaError`] located in the skin file: a parameter out of range, a
    /// skin that cannot be grown ([`SkinError`]), or a
    /// setting naming a segment the anatomy lacks.
    pub fn grow(
        &self,
        anatomy: &Anatomy,
        file: &Part<SkinFile>,
        fit_target: Option<&TriMesh>,
    ) -> Result<(Skin, SkinStats), FaunaError> {
        let grown = grow_onto(anatomy, &self.params, fit_target);
        let (mut skin, stats) = grown.map_err(|e| match e {
            // The volume's size follows from the resolution.
            SkinError::Volume(_) => FaunaError::Invalid {
                location: SourceLocation::find(&file.path, &file.text, "resolution:"),
                problem: Problem::Skin(e),
            },
            e => parameter_error(file, e),
        })?;
        self.apply(anatomy, &mut skin, file)?;
        Ok((skin, stats))
    }

    /// Sets the jiggle mass and damping the per-segment settings and the
    /// brushes give, in file order: what a baked skin does not hold (the
    /// other settings are baked in). Errors as [`SkinFile::apply`]'s.
    ///
    /// # Errors
    ///
    /// As [`SkinFile::apply`].
    pub fn apply_jiggle(
        &self,
        anatomy: &Anatomy,
        skin: &mut Skin,
        file: &Part<SkinFile>,
    ) -> Result<(), FaunaError> {
        for (name, s) in self.segments.iter() {
            let Some(seg) = anatomy.tree.find(name) else {
                return Err(file.invalid(name, Problem::UnknownSegment(name.to_string())));
            };
            if s.mass.is_some() || s.damping.is_some() {
                let points = skin.points_of_segment(anatomy, seg);
                skin.set_jiggle(&points, s.mass, s.damping);
            }
        }
        for b in &self.brushes {
            if b.mass.is_some() || b.damping.is_some() {
                let points = skin.brush_points(Vec3::from(b.center), b.radius);
                skin.set_jiggle(&points, b.mass, b.damping);
            }
        }
        Ok(())
    }

    /// Applies the settings that come after growing (§3.7), in order: the
    /// per-segment settings, the point moves, then the brushes. The editor
    /// calls this on a copy of the grown skin so these edits show at once,
    /// without growing again.
    ///
    /// # Errors
    ///
    /// [`FaunaError`] located in the skin file: a segment name the anatomy
    /// lacks, or a value that is negative, past the largest coordinate or
    /// not finite (a setting, a move, a brush).
    pub fn apply(
        &self,
        anatomy: &Anatomy,
        skin: &mut Skin,
        file: &Part<SkinFile>,
    ) -> Result<(), FaunaError> {
        let located = |needle: &str, n: usize, message: String| FaunaError::Invalid {
            location: SourceLocation {
                path: file.path.clone(),
                position: find_nth_position(&file.text, needle, n),
            },
            problem: Problem::Other(message),
        };
        let check = |what: &str, v: Option<f32>| -> Result<(), String> {
            match v {
                Some(v) if !(v.is_finite() && v >= 0.0) => {
                    Err(format!("{what} must be zero or positive, got {v}"))
                }
                Some(v) if v > MAX_COORDINATE => Err(format!(
                    "{what} must be at most {:e}, got {v:e}",
                    MAX_COORDINATE
                )),
                _ => Ok(()),
            }
        };
        for (name, s) in self.segments.iter() {
            let Some(seg) = anatomy.tree.find(name) else {
                return Err(file.invalid(name, Problem::UnknownSegment(name.to_string())));
            };
            for (what, v) in [
                ("anchor_stiffness", s.anchor_stiffness),
                ("edge_stiffness", s.edge_stiffness),
                ("anchor_length_scale", s.anchor_length_scale),
                ("mass", s.mass),
                ("damping", s.damping),
            ] {
                check(what, v)
                    .and_then(|()| positive_mass(s.mass))
                    .map_err(|m| {
                        file.invalid(name, Problem::Other(format!("segment \"{name}\": {m}")))
                    })?;
            }
            let points = skin.points_of_segment(anatomy, seg);
            if let Some(k) = s.anchor_stiffness {
                skin.set_anchor_stiffness(&points, k);
            }
            if let Some(k) = s.edge_stiffness {
                skin.set_edge_stiffness_among(&points, k);
            }
            if let Some(scale) = s.anchor_length_scale {
                skin.set_anchor_length_with(anatomy, &points, |l| l * scale);
            }
            skin.set_jiggle(&points, s.mass, s.damping);
        }
        for (n, m) in self.moves.iter().enumerate() {
            let near = Vec3::from(m.near);
            let by = Vec3::from(m.by);
            if !(near.is_finite() && by.is_finite()) {
                return Err(located(
                    "near:",
                    n,
                    format!("move {}: must be finite", n + 1),
                ));
            }
            if let Some(p) = skin.nearest_point(near) {
                skin.offset_rest_points(anatomy, &[p], by);
            }
        }
        for (n, b) in self.brushes.iter().enumerate() {
            let center = Vec3::from(b.center);
            let offset = b.offset.map(Vec3::from);
            let problem = if !center.is_finite() || !offset.is_none_or(|o| o.is_finite()) {
                Some("center and offset must be finite".to_string())
            } else {
                [
                    ("radius", Some(b.radius)),
                    ("anchor_stiffness", b.anchor_stiffness),
                    ("edge_stiffness", b.edge_stiffness),
                    ("anchor_length", b.anchor_length),
                    ("mass", b.mass),
                    ("damping", b.damping),
                ]
                .into_iter()
                .find_map(|(what, v)| check(what, v).err())
                .or_else(|| positive_mass(b.mass).err())
            };
            if let Some(problem) = problem {
                return Err(located("center:", n, format!("brush {}: {problem}", n + 1)));
            }
            skin.paint(anatomy, b);
        }
        Ok(())
    }
}

/// A mass of zero would make a point's jiggle infinitely fast.
fn positive_mass(mass: Option<f32>) -> Result<(), String> {
    match mass {
        Some(m) if m <= 0.0 => Err(format!("mass must be positive, got {m}")),
        _ => Ok(()),
    }
}

/// A skin-parameter error, located at the parameter its message starts
/// with (`resolution must be ...` points at `resolution:`).
fn parameter_error(file: &Part<SkinFile>, e: SkinError) -> FaunaError {
    let message = e.to_string();
    let field = message.split_whitespace().next().unwrap_or_default();
    FaunaError::Invalid {
        location: SourceLocation::find(&file.path, &file.text, &format!("{field}:")),
        problem: Problem::Skin(e),
    }
}

/// The skin of an animal: the baked one when it is current, otherwise grown
/// from the anatomy (with the skin file's settings applied). `None` when
/// the spec names no skin file.
///
/// A baked file that cannot be decoded is an error (naming it), not silently
/// replaced: it may hold edits the user saved.
///
/// # Errors
///
/// [`FaunaError`]: a baked file that cannot be decoded (naming it), or the
/// errors of [`SkinFile::grow`] and [`SkinFile::apply`].
pub fn load_or_grow(
    anatomy: &Anatomy,
    parts: &AnimalParts,
) -> Result<Option<(Skin, SkinOrigin)>, FaunaError> {
    let Some(file) = &parts.skin else {
        return Ok(None);
    };
    file.value
        .params
        .validate()
        .map_err(|e| parameter_error(file, e))?;
    let hash = file.value.input_hash(anatomy);
    if let Some((path, bytes)) = &parts.baked_skin {
        let (skin, baked_hash) =
            bake::decode(bytes, anatomy.ellipsoid_count()).map_err(|e| FaunaError::Invalid {
                location: SourceLocation::file(path),
                problem: Problem::Baked(e),
            })?;
        if baked_hash == hash {
            let mut skin = skin;
            file.value.apply_jiggle(anatomy, &mut skin, file)?;
            return Ok(Some((skin, SkinOrigin::Baked)));
        }
    }
    if file.value.fit.is_some() && parts.fit_target.is_none() {
        bevy::log::warn!(
            "{}: the skin is grown unfitted: its `fit:` model was not read (bevy_fauna needs the `gltf` feature)",
            file.path
        );
    }
    let (skin, stats) = file.value.grow(anatomy, file, parts.fit_target.as_ref())?;
    Ok(Some((skin, SkinOrigin::Grown(stats))))
}
