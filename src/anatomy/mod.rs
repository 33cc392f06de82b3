//! The anatomical model (paper §3–3.3): a segment tree with bones, muscles
//! and stuffing made of ellipsoids. Plain data and functions; no Bevy `App`
//! is needed to build, pose or test it.

#[cfg(test)]
mod tests;

mod bone;
pub mod defaults;
mod muscle;
mod stuffing;
mod tree;

pub use bone::{Bone, END_DIAMETER, SHAFT_WIDTH};
pub use muscle::{MAX_CONTRACTION, MIN_STRETCH, MUSCLE_PARTS, Muscle, MuscleShape, MuscleState};
pub use muscle::{REFLEX_GAIN, REFLEX_TIME, reflex_activation};
pub use stuffing::Stuffing;
pub use tree::{Pose, Segment, SegmentId, Tree};

use crate::ellipsoid::{Ellipsoid, PlacedEllipsoid};
use bevy::math::{Isometry3d, Quat, Vec3};
use bevy::reflect::Reflect;

/// The kind of tissue an ellipsoid is made of; its density in the skin
/// volume decreases in this order (§3.5).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Reflect)]
pub enum Tissue {
    /// A bone ellipsoid.
    Bone,
    /// A muscle body.
    Muscle,
    /// A tendon (the two ends of a muscle).
    Tendon,
    /// Stuffing.
    Stuffing,
}

/// Which component and segment an ellipsoid belongs to (§3.1: "the
/// ellipsoid data type also keeps track of the body component and segment
/// to which it belongs").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Reflect)]
pub struct EllipsoidTag {
    /// Tissue type.
    pub tissue: Tissue,
    /// Index into [`Anatomy::bones`], [`Anatomy::muscles`] or
    /// [`Anatomy::stuffings`], by tissue (muscle and tendon: muscles).
    pub component: u32,
    /// Which of the component's ellipsoids (0–2; 0 for stuffing).
    pub slot: u8,
    /// The segment whose frame the ellipsoid moves with (a muscle's origin
    /// segment).
    pub segment: SegmentId,
}

/// A whole animal's anatomy in its rest state.
#[derive(Clone, Debug, Default, PartialEq, Reflect)]
pub struct Anatomy {
    /// The animal's name.
    pub name: String,
    /// Segments and rest geometry.
    pub tree: Tree,
    /// Bones, default ones first in tree order, then explicit ones.
    pub bones: Vec<Bone>,
    /// Muscles, default ones first, then explicit ones.
    pub muscles: Vec<Muscle>,
    /// Stuffing.
    pub stuffings: Vec<Stuffing>,
}

impl Anatomy {
    /// Number of ellipsoids: three per bone and muscle, one per stuffing.
    pub fn ellipsoid_count(&self) -> usize {
        3 * (self.bones.len() + self.muscles.len()) + self.stuffings.len()
    }

    /// Tags of every ellipsoid, in the order [`AnatomyState::ellipsoids`]
    /// lists them: bones, then muscles, then stuffing.
    pub fn ellipsoid_tags(&self) -> Vec<EllipsoidTag> {
        let mut out = Vec::with_capacity(self.ellipsoid_count());
        for (i, b) in self.bones.iter().enumerate() {
            for slot in 0..3 {
                out.push(EllipsoidTag {
                    tissue: Tissue::Bone,
                    component: i as u32,
                    slot,
                    segment: b.segment,
                });
            }
        }
        for (i, m) in self.muscles.iter().enumerate() {
            for slot in 0..3u8 {
                out.push(EllipsoidTag {
                    tissue: if slot == 1 {
                        Tissue::Muscle
                    } else {
                        Tissue::Tendon
                    },
                    component: i as u32,
                    slot,
                    segment: m.origin_segment,
                });
            }
        }
        for (i, s) in self.stuffings.iter().enumerate() {
            out.push(EllipsoidTag {
                tissue: Tissue::Stuffing,
                component: i as u32,
                slot: 0,
                segment: s.segment,
            });
        }
        out
    }

    /// Per ellipsoid (in [`Self::ellipsoid_tags`] order), the segments its
    /// tissue belongs to: a bone's or stuffing's segment twice, a muscle's
    /// (and its tendons') origin and insertion segments, which it spans.
    pub fn ellipsoid_ends(&self) -> Vec<[SegmentId; 2]> {
        self.ellipsoid_tags()
            .iter()
            .map(|t| match t.tissue {
                Tissue::Muscle | Tissue::Tendon => [
                    t.segment,
                    self.muscles
                        .get(t.component as usize)
                        .map_or(t.segment, |m| m.insertion_segment),
                ],
                Tissue::Bone | Tissue::Stuffing => [t.segment, t.segment],
            })
            .collect()
    }

    /// A human-readable name of the ellipsoid with this tag.
    pub fn describe(&self, tag: &EllipsoidTag) -> String {
        let i = tag.component as usize;
        match tag.tissue {
            Tissue::Bone => format!("bone \"{}\" ellipsoid {}", self.bones[i].name, tag.slot),
            Tissue::Muscle | Tissue::Tendon => format!(
                "muscle \"{}\" {}",
                self.muscles[i].name, MUSCLE_PARTS[tag.slot as usize]
            ),
            Tissue::Stuffing => format!("stuffing \"{}\"", self.stuffings[i].name),
        }
    }

    /// The rest pose.
    pub fn rest_pose(&self) -> Pose {
        Pose::rest(&self.tree)
    }
}

/// Everything that depends on the pose: segment frames, present muscle
/// states and every ellipsoid placed in the animal frame. Reused from frame
/// to frame without allocating.
#[derive(Clone, Debug, Default, PartialEq, Reflect)]
pub struct AnatomyState {
    /// Each segment's frame in the animal frame.
    pub frames: Vec<Isometry3d>,
    /// Each muscle's present state (§3.3).
    pub muscles: Vec<MuscleState>,
    /// Every ellipsoid, in [`Anatomy::ellipsoid_tags`] order.
    pub ellipsoids: Vec<PlacedEllipsoid>,
    /// Per muscle, its activation (0 … 1, [`Muscle::present_active`]): an
    /// input, kept across updates; missing ones are relaxed.
    pub activations: Vec<f32>,
}

impl AnatomyState {
    /// The state of `anatomy` in `pose`.
    pub fn new(anatomy: &Anatomy, pose: &Pose) -> Self {
        let mut s = Self::default();
        s.update(anatomy, pose);
        s
    }

    /// Recomputes the state for `pose`: frames (§3), muscle reshaping
    /// (eq. 1–3), and each ellipsoid's world and inverse matrices (§3.1).
    pub fn update(&mut self, anatomy: &Anatomy, pose: &Pose) {
        anatomy.tree.frames(pose, &mut self.frames);
        self.update_from_frames(anatomy);
    }

    /// As [`AnatomyState::update`], with [`AnatomyState::frames`] already set
    /// (e.g. from the segment entities' transforms).
    pub fn update_from_frames(&mut self, anatomy: &Anatomy) {
        self.update_muscles(anatomy);
        self.place_ellipsoids(anatomy);
    }

    /// Each muscle's present state from the frames (eq. 1–3).
    pub fn update_muscles(&mut self, anatomy: &Anatomy) {
        self.muscles.clear();
        let (frames, activations) = (&self.frames, &self.activations);
        self.muscles.extend(
            anatomy
                .muscles
                .iter()
                .enumerate()
                .map(|(i, m)| m.present_active(frames, activations.get(i).copied().unwrap_or(0.0))),
        );
    }

    /// Every ellipsoid's placement in the animal frame, with its inverse,
    /// from the frames and the present muscles.
    pub fn place_ellipsoids(&mut self, anatomy: &Anatomy) {
        self.ellipsoids.clear();
        if self.muscles.len() != anatomy.muscles.len() {
            self.update_muscles(anatomy);
        }
        let frames = &self.frames;
        let place =
            |owner: Isometry3d, e: &Ellipsoid| PlacedEllipsoid::new(e.axes, owner * e.frame);
        for b in &anatomy.bones {
            let owner = frames[b.segment.index()] * b.frame;
            self.ellipsoids
                .extend(b.ellipsoids.iter().map(|e| place(owner, e)));
        }
        for (m, s) in anatomy.muscles.iter().zip(&self.muscles) {
            let owner = frames[m.origin_segment.index()] * s.frame;
            self.ellipsoids
                .extend(s.ellipsoids.iter().map(|e| place(owner, e)));
        }
        for s in &anatomy.stuffings {
            self.ellipsoids
                .push(place(frames[s.segment.index()], &s.ellipsoid));
        }
    }

    /// Axis-aligned bounds of every ellipsoid, in the animal frame.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        self.ellipsoids.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), e| {
                let (a, b) = e.world_bounds();
                (lo.min(a), hi.max(b))
            },
        )
    }
}

/// Measures the muscle model over a sweep of every joint through ±90° about
/// each of its axes (in 10° steps), one joint at a time.
///
/// Returns `(volume_drift, span_error)`: the largest relative change of any
/// muscle ellipsoid's volume from its rest volume, and the largest
/// [`Muscle::span_error`].
pub fn sweep_muscles(anatomy: &Anatomy) -> (f32, f32) {
    let mut pose = anatomy.rest_pose();
    let mut state = AnatomyState::default();
    let (mut drift, mut span) = (0.0f32, 0.0f32);
    for joint in anatomy.tree.joints() {
        for axis in [Vec3::X, Vec3::Y, Vec3::Z] {
            for step in -9..=9 {
                let angle = (step as f32 * 10.0).to_radians();
                pose.set(joint, Quat::from_axis_angle(axis, angle));
                state.update(anatomy, &pose);
                for (m, s) in anatomy.muscles.iter().zip(&state.muscles) {
                    for (e, r) in s.ellipsoids.iter().zip(&m.rest.ellipsoids) {
                        drift = drift.max((e.volume() / r.volume() - 1.0).abs());
                    }
                    span = span.max(m.span_error(s, &state.frames));
                }
            }
        }
        pose.set(joint, Quat::IDENTITY);
    }
    (drift, span)
}
