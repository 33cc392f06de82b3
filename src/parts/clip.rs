//! Clip files `<name>.clip.ron` (paper §4: keyframes of joint rotations),
//! and their conversion to the model's [`JointClip`].

use super::load::{AnimalParts, Part};
use super::{NamedMap, Problem, Result, V3};
use crate::anatomy::{Anatomy, Tree};
use crate::animation::{Channel, JointClip, MuscleChannel};
use bevy::math::Vec3;
use serde::{Deserialize, Serialize};

/// A clip file `<name>.clip.ron`.
///
/// ```ron
/// (name: "wave", keys: [
///     (time: 0.0, joints: {"l_lower_arm": (0.0, 0.0, 0.0)}),
///     (time: 1.0, joints: {"l_lower_arm": (90.0, 0.0, 0.0)}),
///     (time: 2.0, joints: {"l_lower_arm": (0.0, 0.0, 0.0)}),
/// ])
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClipFile {
    /// Clip name (unique per animal).
    pub name: String,
    /// Whether the clip repeats; then a joint's first and last keys should
    /// agree, and the spline's tangents wrap around.
    #[serde(default = "yes")]
    pub looping: bool,
    /// Keyframes, in increasing time.
    pub keys: Vec<KeyFrame>,
}

fn yes() -> bool {
    true
}

/// One keyframe: the state rotation of some joints at a time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeyFrame {
    /// Seconds from the start.
    pub time: f32,
    /// Joint (by distal segment name; the root turns the whole animal) →
    /// rotation from rest, Euler degrees X, then Y, then Z, in the segment's
    /// rest frame. A joint left out of a
    /// key is interpolated between the keys that name it.
    pub joints: NamedMap<V3>,
    /// Muscle (by name) → activation, 0 (relaxed) to 1: a muscle that
    /// bulges with its joint still (a flexed biceps). Left out of a key, it
    /// is interpolated between the keys that name it.
    #[serde(default, skip_serializing_if = "NamedMap::is_empty")]
    pub muscles: NamedMap<f32>,
    /// Root motion: the root joint's translation from its rest place,
    /// metres in the animal frame (`fauna import` writes the model's own).
    /// Left out of a key, it is interpolated between the keys that have
    /// it; left out of every key, the root stays where it rests.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub root: Option<V3>,
}

/// Checks a clip file against `tree`: joints exist, times are finite and
/// increasing, angles finite. A clip that keys muscles needs the anatomy
/// ([`clip_for`]).
///
/// # Errors
///
/// [`FaunaError`](crate::parts::FaunaError) located in the clip file: an unknown joint, a key time
/// that is not finite, not increasing or past the longest clip, a
/// non-finite angle, or a muscle key (which needs [`clip_for`]).
pub fn joint_clip(file: &Part<ClipFile>, tree: &Tree) -> Result<JointClip> {
    checked(file, tree, None)
}

/// [`joint_clip`] with muscle activations: muscles exist, activations are
/// finite and within 0 … 1.
///
/// # Errors
///
/// As [`joint_clip`], and an unknown muscle or an activation outside
/// 0 … 1.
pub fn clip_for(file: &Part<ClipFile>, anatomy: &Anatomy) -> Result<JointClip> {
    checked(file, &anatomy.tree, Some(&anatomy.muscles))
}

fn checked(
    file: &Part<ClipFile>,
    tree: &Tree,
    muscles: Option<&[crate::anatomy::Muscle]>,
) -> Result<JointClip> {
    let c = &file.value;
    let mut keyed: Vec<MuscleChannel> = Vec::new();
    let mut channels: Vec<Channel> = Vec::new();
    let mut last = f32::NEG_INFINITY;
    let mut root: Vec<(f32, Vec3)> = Vec::new();
    for k in &c.keys {
        if !k.time.is_finite() || k.time < 0.0 || k.time <= last {
            return Err(file.invalid(
                &c.name,
                Problem::KeyTime {
                    clip: c.name.clone(),
                    time: k.time,
                    after: last,
                },
            ));
        }
        if k.time > crate::animation::MAX_CLIP_SECONDS {
            return Err(file.invalid(
                &c.name,
                Problem::KeyTooLate {
                    clip: c.name.clone(),
                    time: k.time,
                    max: crate::animation::MAX_CLIP_SECONDS,
                },
            ));
        }
        last = k.time;
        if let Some(offset) = k.root {
            let v = Vec3::new(offset.0, offset.1, offset.2);
            if let Some(bad) = crate::parts::bad_component(offset) {
                return Err(file.invalid(
                    &c.name,
                    Problem::NotFinite {
                        what: format!("clip \"{}\" root offset at {} s", c.name, k.time),
                        value: bad,
                    },
                ));
            }
            root.push((k.time, v));
        }
        for (joint, angles) in k.joints.iter() {
            // The root may be keyed too: its rotation turns the whole
            // animal about the root joint.
            let Some(id) = tree.find(joint) else {
                return Err(file.invalid(joint, Problem::UnknownJoint(joint.to_string())));
            };
            let v = Vec3::new(angles.0, angles.1, angles.2);
            if let Some(bad) = crate::parts::bad_component(*angles) {
                return Err(file.invalid(
                    joint,
                    Problem::NotFinite {
                        what: format!("clip \"{}\" joint \"{joint}\" angle", c.name),
                        value: bad,
                    },
                ));
            }
            match channels.iter_mut().find(|ch| ch.segment == id) {
                Some(ch) => ch.keys.push((k.time, v)),
                None => channels.push(Channel {
                    segment: id,
                    keys: vec![(k.time, v)],
                }),
            }
        }
        for (name, &a) in k.muscles.iter() {
            let found = muscles.and_then(|ms| ms.iter().position(|m| m.name == name));
            let Some(m) = found else {
                let why = Problem::UnknownMuscle {
                    clip: c.name.clone(),
                    muscle: name.to_string(),
                    anatomy: muscles.is_some(),
                };
                return Err(file.invalid(name, why));
            };
            if !(a.is_finite() && (0.0..=1.0).contains(&a)) {
                return Err(file.invalid(
                    name,
                    Problem::Activation {
                        clip: c.name.clone(),
                        muscle: name.to_string(),
                        value: a,
                    },
                ));
            }
            match keyed.iter_mut().find(|ch| ch.muscle == m as u32) {
                Some(ch) => ch.keys.push((k.time, a)),
                None => keyed.push(MuscleChannel {
                    muscle: m as u32,
                    keys: vec![(k.time, a)],
                }),
            }
        }
    }
    if c.keys.is_empty() {
        return Err(file.invalid(&c.name, Problem::NoKeys(c.name.clone())));
    }
    Ok(JointClip {
        name: c.name.clone(),
        duration: last.max(0.0),
        looping: c.looping,
        channels,
        muscles: keyed,
        root,
    })
}

impl AnimalParts {
    /// The clips, checked against the anatomy's tree; names must be unique.
    ///
    /// # Errors
    ///
    /// As [`clip_for`], and a clip name used twice.
    pub fn joint_clips(&self, anatomy: &Anatomy) -> Result<Vec<JointClip>> {
        let mut out: Vec<JointClip> = Vec::new();
        for part in &self.clips {
            let clip = clip_for(part, anatomy)?;
            if out.iter().any(|c| c.name == clip.name) {
                return Err(part.invalid(
                    &clip.name,
                    Problem::Duplicate {
                        kind: "clip",
                        name: clip.name.clone(),
                    },
                ));
            }
            out.push(clip);
        }
        Ok(out)
    }
}
