//! Keyframe animation (paper §4: "simple key-framing with a Hermite
//! spline"): joint rotations at times (read from a clip file by
//! [`crate::parts::clip`]), interpolated per
//! joint and axis with a cubic Hermite spline, and turned into a Bevy
//! [`AnimationClip`] so Bevy's `AnimationPlayer` drives the segments.

#[cfg(test)]
mod tests;

use crate::anatomy::{Anatomy, Pose, SegmentId, Tree};
use crate::ellipsoid::rotation_from_degrees;
use bevy::animation::{AnimationClip, AnimationTargetId, animated_field, prelude::*};
use bevy::ecs::reflect::ReflectComponent;
use bevy::math::curve::SampleAutoCurve;
use bevy::math::{Quat, Vec3};
use bevy::prelude::{Name, Transform};
use bevy::reflect::Reflect;

/// The longest a clip may run, seconds (an hour): clip files and models
/// with a key beyond it are errors, so that no conversion sizes its samples
/// by an absurd duration.
pub const MAX_CLIP_SECONDS: f32 = 3600.0;

/// One joint's keys.
#[derive(Clone, Debug, PartialEq, Reflect)]
pub struct Channel {
    /// The joint's distal segment.
    pub segment: SegmentId,
    /// `(time, Euler degrees)` in increasing time.
    pub keys: Vec<(f32, Vec3)>,
}

/// One muscle's activation keys.
#[derive(Clone, Debug, PartialEq, Reflect)]
pub struct MuscleChannel {
    /// Index into the anatomy's muscles.
    pub muscle: u32,
    /// `(time, activation 0 … 1)` in increasing time.
    pub keys: Vec<(f32, f32)>,
}

/// A muscle's activation, 0 (relaxed) to 1: its belly shortens and bulges
/// at constant volume with the joint still
/// ([`crate::anatomy::Muscle::present_active`]). On each muscle entity;
/// clips key it ([`JointClip::muscles`]) and a game may set it.
#[derive(bevy::ecs::component::Component, Clone, Copy, Debug, Default, PartialEq, Reflect)]
#[reflect(Component)]
pub struct MuscleActivation(pub f32);

/// A clip ready to sample: channels per joint.
#[derive(Clone, Debug, PartialEq, Reflect)]
pub struct JointClip {
    /// Clip name.
    pub name: String,
    /// Length in seconds (the last key's time).
    pub duration: f32,
    /// Whether it repeats.
    pub looping: bool,
    /// One channel per animated joint.
    pub channels: Vec<Channel>,
    /// One channel per keyed muscle activation.
    pub muscles: Vec<MuscleChannel>,
    /// Root motion: (time, the root joint's translation from its rest
    /// place in the animal frame, metres), Hermite-interpolated like the
    /// joints; empty, the root stays where it rests.
    pub root: Vec<(f32, Vec3)>,
}

impl JointClip {
    /// A clip that bends every joint in turn through ±`degrees` about its
    /// X axis (flexion), then its Y axis (abduction), `seconds` per swing.
    pub fn sweep(anatomy: &Anatomy, degrees: f32, seconds: f32) -> JointClip {
        let joints: Vec<SegmentId> = anatomy.tree.joints().collect();
        let s = seconds;
        let duration = 4.0 * s * joints.len() as f32;
        let channels = joints
            .iter()
            .enumerate()
            .map(|(i, &segment)| {
                let w = 4.0 * s * i as f32;
                let mut keys = vec![(0.0, Vec3::ZERO)];
                for (offset, axis) in [(0.0, Vec3::X), (2.0 * s, Vec3::Y)] {
                    let t = w + offset;
                    keys.push((t, Vec3::ZERO));
                    keys.push((t + 0.5 * s, axis * degrees));
                    keys.push((t + 1.5 * s, -axis * degrees));
                }
                keys.push((w + 4.0 * s, Vec3::ZERO));
                keys.push((duration, Vec3::ZERO));
                keys.dedup_by(|b, a| b.0 <= a.0);
                Channel { segment, keys }
            })
            .collect();
        JointClip {
            name: "sweep".into(),
            duration,
            looping: true,
            channels,
            muscles: Vec::new(),
            root: Vec::new(),
        }
    }

    /// One joint bent `degrees` about its X axis over a second from rest,
    /// then held for a second (not looping).
    pub fn bend(segment: SegmentId, degrees: f32) -> JointClip {
        JointClip {
            name: format!("bend {degrees}"),
            duration: 2.0,
            looping: false,
            channels: vec![Channel {
                segment,
                keys: vec![
                    (0.0, Vec3::ZERO),
                    (1.0, Vec3::X * degrees),
                    (2.0, Vec3::X * degrees),
                ],
            }],
            muscles: Vec::new(),
            root: Vec::new(),
        }
    }

    /// The joint state at time `t` into `pose` (joints without a channel
    /// are left alone). Looping clips wrap `t`; others clamp it.
    pub fn sample(&self, t: f32, pose: &mut Pose) {
        let t = if self.looping && self.duration > 0.0 {
            t.rem_euclid(self.duration)
        } else {
            t.clamp(0.0, self.duration)
        };
        for ch in &self.channels {
            pose.set(
                ch.segment,
                degrees_to_quat(hermite(&ch.keys, t, self.looping)),
            );
        }
        if !self.root.is_empty() {
            pose.root_offset = hermite(&self.root, t, self.looping);
        }
    }

    /// The keyed muscles' activations at time `t` into `activations` (one
    /// per muscle of the anatomy; others are left alone), wrapped or
    /// clamped like [`JointClip::sample`].
    pub fn sample_activations(&self, t: f32, activations: &mut [f32]) {
        let t = if self.looping && self.duration > 0.0 {
            t.rem_euclid(self.duration)
        } else {
            t.clamp(0.0, self.duration)
        };
        for ch in &self.muscles {
            if let Some(a) = activations.get_mut(ch.muscle as usize) {
                *a = hermite(&ch.keys, t, self.looping).clamp(0.0, 1.0);
            }
        }
    }

    /// A Bevy [`AnimationClip`] animating each segment's `Transform` rotation
    /// (rest rotation × state, so it composes with the rest geometry the way
    /// the segment entities do), sampled at `fps` and interpolated between
    /// samples by Bevy (slerp), the root's `Transform` translation where
    /// the clip has root motion, and each keyed muscle's
    /// [`MuscleActivation`]. `targets[i]` is segment `i`'s target id,
    /// `muscle_targets[m]` muscle `m`'s.
    pub fn to_animation_clip(
        &self,
        tree: &Tree,
        targets: &[AnimationTargetId],
        muscle_targets: &[AnimationTargetId],
        fps: f32,
    ) -> AnimationClip {
        let mut clip = AnimationClip::default();
        let frames = ((self.duration * fps).ceil() as usize).max(1);
        for ch in &self.channels {
            let rest = tree.get(ch.segment).rest.rotation;
            let samples: Vec<Quat> = (0..=frames)
                .map(|f| {
                    let t = self.duration * f as f32 / frames as f32;
                    rest * degrees_to_quat(hermite(&ch.keys, t, self.looping))
                })
                .collect();
            let interval = bevy::math::curve::Interval::new(0.0, self.duration.max(1e-3))
                .expect("a positive duration");
            if let Ok(curve) = SampleAutoCurve::new(interval, samples) {
                clip.add_curve_to_target(
                    targets[ch.segment.index()],
                    AnimatableCurve::new(animated_field!(Transform::rotation), curve),
                );
            }
        }
        if !self.root.is_empty() {
            let root = tree.root();
            let rest = Vec3::from(tree.get(root).rest.translation);
            let samples: Vec<Vec3> = (0..=frames)
                .map(|f| {
                    let t = self.duration * f as f32 / frames as f32;
                    rest + hermite(&self.root, t, self.looping)
                })
                .collect();
            let interval = bevy::math::curve::Interval::new(0.0, self.duration.max(1e-3))
                .expect("a positive duration");
            if let Ok(curve) = SampleAutoCurve::new(interval, samples) {
                clip.add_curve_to_target(
                    targets[root.index()],
                    AnimatableCurve::new(animated_field!(Transform::translation), curve),
                );
            }
        }
        for ch in &self.muscles {
            let Some(&target) = muscle_targets.get(ch.muscle as usize) else {
                continue;
            };
            let samples: Vec<f32> = (0..=frames)
                .map(|f| {
                    let t = self.duration * f as f32 / frames as f32;
                    hermite(&ch.keys, t, self.looping).clamp(0.0, 1.0)
                })
                .collect();
            let interval = bevy::math::curve::Interval::new(0.0, self.duration.max(1e-3))
                .expect("a positive duration");
            if let Ok(curve) = SampleAutoCurve::new(interval, samples) {
                clip.add_curve_to_target(
                    target,
                    AnimatableCurve::new(animated_field!(MuscleActivation::0), curve),
                );
            }
        }
        clip.set_duration(self.duration);
        clip
    }
}

/// The animation target id of each segment: from the names of the segments
/// from the root down to it.
pub fn segment_target_ids(tree: &Tree) -> Vec<AnimationTargetId> {
    (0..tree.len())
        .map(|i| target_id(tree, SegmentId(i as u32), None))
        .collect()
}

/// The animation target id of each muscle's entity: its origin segment's
/// path, then the muscle entity's name (`muscle <name>`).
pub fn muscle_target_ids(anatomy: &Anatomy) -> Vec<AnimationTargetId> {
    anatomy
        .muscles
        .iter()
        .map(|m| {
            let name = Name::new(format!("muscle {}", m.name));
            target_id(&anatomy.tree, m.origin_segment, Some(name))
        })
        .collect()
}

/// The names from the root down to `segment`, then `leaf` if given, as an
/// animation target id.
fn target_id(tree: &Tree, segment: SegmentId, leaf: Option<Name>) -> AnimationTargetId {
    let mut names: Vec<Name> = leaf.into_iter().collect();
    let mut at = Some(segment);
    while let Some(s) = at {
        names.push(Name::new(tree.get(s).name.clone()));
        at = tree.get(s).parent;
    }
    names.reverse();
    AnimationTargetId::from_names(names.iter())
}

fn degrees_to_quat(d: Vec3) -> Quat {
    rotation_from_degrees(d)
}

/// Cubic Hermite interpolation of `keys` at `t`, with Catmull–Rom tangents
/// (one-sided at the ends of a non-looping clip; wrapped for a looping one).
pub fn hermite<T>(keys: &[(f32, T)], t: f32, looping: bool) -> T
where
    T: Copy
        + Default
        + std::ops::Add<Output = T>
        + std::ops::Sub<Output = T>
        + std::ops::Mul<f32, Output = T>
        + std::ops::Div<f32, Output = T>,
{
    match keys {
        [] => T::default(),
        [(_, v)] => *v,
        _ => {
            let n = keys.len();
            if t <= keys[0].0 {
                return keys[0].1;
            }
            if t >= keys[n - 1].0 {
                return keys[n - 1].1;
            }
            let k = keys.partition_point(|(kt, _)| *kt <= t) - 1;
            let (t0, v0) = keys[k];
            let (t1, v1) = keys[k + 1];
            let h = t1 - t0;
            let tangent = |i: usize| -> T {
                if i > 0 && i + 1 < n {
                    (keys[i + 1].1 - keys[i - 1].1) / (keys[i + 1].0 - keys[i - 1].0)
                } else if looping && n > 2 {
                    // Wrap: the last key is the first one again.
                    let span = (keys[1].0 - keys[0].0) + (keys[n - 1].0 - keys[n - 2].0);
                    (keys[1].1 - keys[n - 2].1) / span
                } else if i == 0 {
                    (keys[1].1 - keys[0].1) / (keys[1].0 - keys[0].0)
                } else {
                    (keys[n - 1].1 - keys[n - 2].1) / (keys[n - 1].0 - keys[n - 2].0)
                }
            };
            let (m0, m1) = (tangent(k), tangent(k + 1));
            let s = (t - t0) / h;
            let (s2, s3) = (s * s, s * s * s);
            let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
            let h10 = s3 - 2.0 * s2 + s;
            let h01 = -2.0 * s3 + 3.0 * s2;
            let h11 = s3 - s2;
            v0 * h00 + m0 * (h10 * h) + v1 * h01 + m1 * (h11 * h)
        }
    }
}
