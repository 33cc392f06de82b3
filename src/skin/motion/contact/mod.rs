//! Crease contact: at a bent joint the inner skin of its two segments
//! must not pass through itself. Beyond the paper: §3.8 relaxes the skin
//! against its springs and anchors only, so at an elbow bent past about
//! 120° the skin of the upper and lower arm, each reprojected with its own
//! ellipsoids, runs through the other's.
//!
//! Each limb joint (its proximal segment has no other child: hips and
//! shoulders on a branching pelvis or chest are not covered yet) has a
//! *crease plane*: through the joint, bisecting the angle
//! between its segments (its normal is `u_p − u_d`, the unit directions
//! from the joint to the middles of the proximal and distal segments, in
//! the present pose). Two segments folding about a hinge meet on that
//! plane, so the plane is where their inner skins press together. Every
//! skin point near the joint and anchored to tissue of one of its two
//! segments (a muscle counts for its origin's and its insertion's) keeps
//! the side of the plane it had at rest: on the inner side of the bend a
//! point that crossed is put back on the plane, a little off it (at most
//! [`CREASE_MARGIN`] of the skin's mean edge, less where the point lay
//! nearer at rest), pushed along the plane's normal. The two sheets then
//! lie flat against each other in the crease, as skin does: sheets on the
//! two sides of one plane do not cross (at the sides of the joint, where
//! they meet edge-on through triangles spanning the plane, a few still do;
//! skin of segments that meet away from their joint, a hand folded onto
//! the chest, is not handled).
//!
//! This replaces the suggested hash grid of skin–skin point pairs:
//! one dot product a point near a bent joint, nothing else (no search, and
//! nothing at a straight joint or on the outer side of a bend, where the
//! skin stretches and must stay free). It is applied after the last
//! relaxation iteration (so the shown skin is the held one) and stored
//! with it, so the next frame's relaxation starts from the crease.

#[cfg(test)]
mod tests;

use crate::anatomy::{Anatomy, SegmentId};
use crate::skin::Skin;
use bevy::math::{Isometry3d, Vec3, Vec3A};

/// How far off the crease plane a point is put back, as a share of the
/// skin's mean edge length (never further than it lay at rest): the two
/// sheets keep this gap, so rounding never lets them touch.
pub const CREASE_MARGIN: f32 = 0.1;

/// A joint has a crease only while `|u_p + u_d|` is at least this:
/// `|u_p + u_d| = 2 cos(θ/2)`, `θ` the angle between the segments, so
/// 0.17 is `θ` ≈ 170°, a bend of 10° from straight. A straighter joint
/// has no inner side for its skin to press against. (At 40° the
/// two-armed skin was already crossing at 20–35° of a quick bend.)
pub const MIN_BEND: f32 = 0.17;

/// Points held: those whose direction from the joint has at least this
/// cosine with the inner side of the bend.
pub const INNER: f32 = -0.5;

/// The crease planes of one skin over one anatomy: per joint, the skin
/// points it holds to their side. Built once per skin and anatomy.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Creases {
    creases: Vec<Crease>,
}

#[derive(Clone, Debug, Default, PartialEq)]
struct Crease {
    /// The joint's plane at rest.
    rest: RestCrease,
    /// The points held, and per point its signed floor: a point on the
    /// proximal side (positive) keeps its height over the plane at least
    /// its floor, one on the distal side (negative) at most.
    points: Vec<u32>,
    floor: Vec<f32>,
}

/// A bent joint's crease plane in the present pose.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Plane {
    /// The joint, animal frame.
    joint: Vec3A,
    /// Unit, towards the proximal segment.
    normal: Vec3A,
    /// Unit, into the bend (`u_p + u_d`).
    inner: Vec3A,
}

impl Crease {
    /// Its plane in the pose of `motion` (segments' rigid motions from
    /// rest), if both segments' motions are known and the joint is bent at
    /// least [`MIN_BEND`].
    fn plane(&self, motion: &[Option<Isometry3d>]) -> Option<Plane> {
        let (Some(Some(mp)), Some(Some(md))) = (
            motion.get(self.rest.proximal as usize),
            motion.get(self.rest.distal as usize),
        ) else {
            return None;
        };
        let u_p = mp.rotation * self.rest.to_proximal;
        let u_d = md.rotation * self.rest.to_distal;
        let inward = u_p + u_d;
        if inward.length() < MIN_BEND {
            return None;
        }
        Some(Plane {
            // The joint is fixed in both segments: their mean, against drift.
            joint: 0.5
                * (mp.transform_point(self.rest.joint) + md.transform_point(self.rest.joint)),
            normal: (u_p - u_d).try_normalize()?,
            inner: inward.try_normalize()?,
        })
    }
}

/// A limb joint's crease plane at rest.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct RestCrease {
    proximal: u32,
    distal: u32,
    /// The joint, animal frame.
    joint: Vec3A,
    /// Unit directions from the joint to the middles of the proximal and
    /// distal segments.
    to_proximal: Vec3A,
    to_distal: Vec3A,
    /// Unit, towards the proximal segment.
    normal: Vec3A,
    /// How far from the joint points are held, on the proximal and the
    /// distal side: the length of the segment on that side.
    reach: [f32; 2],
}

impl RestCrease {
    /// A rest point's height over the plane (positive on the proximal
    /// side), if the plane holds it: within reach of the joint and off the
    /// plane.
    fn height(&self, p: Vec3) -> Option<f32> {
        let d = Vec3A::from(p) - self.joint;
        let h = d.dot(self.normal);
        let reach = if h > 0.0 {
            self.reach[0]
        } else {
            self.reach[1]
        };
        (h != 0.0 && h.is_finite() && d.length() <= reach).then_some(h)
    }
}

/// Every limb joint whose two segments' middles are apart from the joint
/// (where the proximal segment branches, a pelvis or a chest, its middle
/// is no direction of the joint's).
pub(crate) fn rest_creases(anatomy: &Anatomy) -> Vec<RestCrease> {
    let tree = &anatomy.tree;
    let middle = |s: SegmentId| {
        let seg = tree.get(s);
        seg.rest_world
            .transform_point(Vec3::Z * (seg.start + 0.5 * seg.length))
    };
    tree.joints()
        .filter_map(|distal| {
            let proximal = tree.get(distal).parent?;
            if tree.get(proximal).children.len() != 1 {
                return None;
            }
            let joint = tree.get(distal).rest_world.translation;
            let to_proximal = (middle(proximal) - joint).try_normalize()?;
            let to_distal = (middle(distal) - joint).try_normalize()?;
            let reach = |s: SegmentId| tree.get(s).length.max(0.0);
            Some(RestCrease {
                proximal: proximal.0,
                distal: distal.0,
                joint,
                to_proximal,
                to_distal,
                normal: (to_proximal - to_distal).try_normalize()?,
                reach: [reach(proximal), reach(distal)],
            })
        })
        .collect()
}

/// Which rest points lie within `band` of a limb joint's crease plane
/// (and within its reach). The skin's growth keeps the marching cubes'
/// triangles there ([`crate::skin::grow::flip`]): flipped along a limb
/// they reach further across the plane, and where the two sheets meet
/// edge-on in a folded crease those long triangles cross (the two-armed
/// elbows at 150° with contact: 80 crossing pairs with flips everywhere,
/// 8 with this band of half a cell, 12 with no flips; tested in
/// `crease_contact_keeps_most_of_a_150_degree_elbow_from_crossing`).
pub fn near_creases(anatomy: &Anatomy, positions: &[Vec3], band: f32) -> Vec<bool> {
    let creases = rest_creases(anatomy);
    positions
        .iter()
        .map(|&p| {
            creases
                .iter()
                .any(|c| c.height(p).is_some_and(|h| h.abs() < band))
        })
        .collect()
}

impl Creases {
    /// The creases of `skin` over `anatomy`: every limb joint whose two
    /// segments' middles are apart from the joint, with the points within
    /// a segment's length of the joint (the length of the segment on the
    /// point's side) anchored to tissue of either segment.
    pub fn new(skin: &Skin, anatomy: &Anatomy) -> Self {
        let ends = anatomy.ellipsoid_ends();
        let margin = CREASE_MARGIN * skin.mean_edge_length();
        let mut creases = Vec::new();
        for rest in rest_creases(anatomy) {
            let (proximal, distal) = (SegmentId(rest.proximal), SegmentId(rest.distal));
            let mut crease = Crease {
                rest,
                points: Vec::new(),
                floor: Vec::new(),
            };
            for (i, (&p, &e)) in skin.rest_positions.iter().zip(&skin.ellipsoid).enumerate() {
                let Some(&[a, b]) = ends.get(e as usize) else {
                    continue;
                };
                if ![a, b].iter().any(|&s| s == proximal || s == distal) {
                    continue;
                }
                let Some(h) = rest.height(p) else {
                    continue;
                };
                crease.points.push(i as u32);
                crease.floor.push(h.signum() * h.abs().min(margin));
            }
            if !crease.points.is_empty() {
                creases.push(crease);
            }
        }
        Self { creases }
    }

    /// Whether no joint holds a point.
    #[cfg(test)]
    pub fn is_empty(&self) -> bool {
        self.creases.is_empty()
    }

    /// Puts back every point of `positions` (animal frame) that crossed
    /// the crease plane of a bent joint on the inner side of the bend.
    /// `motion` is each segment's rigid motion from rest (`None`: unknown,
    /// its joints are skipped). Returns the number of points moved.
    pub fn apply(&self, motion: &[Option<Isometry3d>], positions: &mut [Vec3]) -> usize {
        let mut moved = 0;
        for c in &self.creases {
            let Some(Plane {
                joint,
                normal,
                inner,
            }) = c.plane(motion)
            else {
                continue;
            };
            for (&i, &floor) in c.points.iter().zip(&c.floor) {
                let Some(p) = positions.get_mut(i as usize) else {
                    continue;
                };
                let d = Vec3A::from(*p) - joint;
                let h = d.dot(normal);
                // Crossed (or nearer than its floor), on the inner side.
                if (h - floor) * floor < 0.0 && d.dot(inner) > INNER * d.length() {
                    *p += Vec3::from((floor - h) * normal);
                    moved += 1;
                }
            }
        }
        moved
    }
}
