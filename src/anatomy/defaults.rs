//! Default muscles (paper §3.3); default bones are [`super::Bone::default_for`].

use super::muscle::{Muscle, MuscleShape};
use super::tree::{SegmentId, Tree};
use bevy::math::Vec3;

/// How far along a segment (from its proximal end) default muscles attach.
pub const ATTACH_FRACTION: f32 = 0.1;

/// How far off the longitudinal axis default attachments sit, as a fraction
/// of the segment length: the radius of the default bone shaft, so default
/// muscles lie on the bone surface.
pub const OFF_AXIS_FRACTION: f32 = 0.075;

/// The four default muscles of a joint and the side of the segment frames
/// they lie on. Flexion is a positive rotation of the distal segment about
/// its X axis, which swings its Z axis towards −Y, so the flexor lies on −Y
/// and the extensor on +Y; abduction is a positive rotation about Y, which
/// swings Z towards +X, so the abductor lies on +X and the adductor on −X.
pub const DEFAULT_MUSCLES: [(&str, Vec3); 4] = [
    ("abductor", Vec3::X),
    ("adductor", Vec3::NEG_X),
    ("flexor", Vec3::NEG_Y),
    ("extensor", Vec3::Y),
];

/// The four default muscles of the joint above segment `joint` (§3.3):
/// origin 10 % of the way along the proximal segment from its proximal end,
/// insertion 10 % along the distal segment, each pair displaced off the
/// axes to one side, named `<joint>_<role>`.
///
/// `None` for the root (it has no joint).
pub fn default_muscles(tree: &Tree, joint: SegmentId) -> Option<[Muscle; 4]> {
    let distal = tree.get(joint);
    let parent = distal.parent?;
    let proximal = tree.get(parent);
    Some(DEFAULT_MUSCLES.map(|(role, side)| {
        let origin = Vec3::new(0.0, 0.0, proximal.start + ATTACH_FRACTION * proximal.length)
            + side * (OFF_AXIS_FRACTION * proximal.length);
        let insertion = Vec3::new(0.0, 0.0, distal.start + ATTACH_FRACTION * distal.length)
            + side * (OFF_AXIS_FRACTION * distal.length);
        let mut m = Muscle::new(
            format!("{}_{role}", distal.name),
            tree,
            (parent, origin),
            (joint, insertion),
            MuscleShape::default(),
        );
        m.is_default = true;
        m
    }))
}
