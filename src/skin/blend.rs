//! Blend skinning, the baselines this crate is measured against: each
//! point carried by up to four segment frames, blended by weight, either
//! as matrices (linear-blend skinning, LBS: what a game engine's skinning
//! shader does) or as unit dual quaternions (dual-quaternion skinning,
//! DQS: Kavan, Collins, Žára and O'Sullivan, "Skinning with Dual
//! Quaternions", 2007, what engines offer beside LBS). Not the paper's
//! method; benchmarks and `fauna compare` run both on the same mesh and
//! clip as the skin.

use crate::anatomy::Anatomy;
use bevy::math::{Affine3A, Isometry3d, Quat, Vec3, Vec3A, Vec4};
use bevy::reflect::Reflect;

/// Up to four (segment index, weight) pairs per point; weights sum to 1.
pub type SegmentWeights = [(u32, f32); 4];

/// How [`BlendSkinning`] blends a point's segment transforms.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Reflect)]
#[non_exhaustive]
pub enum BlendMethod {
    /// The weighted sum of the skinning matrices (LBS): a bent joint's
    /// points fall towards the bone (the "candy wrapper" and the collapsed
    /// elbow).
    #[default]
    Linear,
    /// The normalised weighted sum of the skinning transforms as unit dual
    /// quaternions (DQS): a rigid transform per point, so a bend keeps the
    /// points' distance to the joint better than LBS (and bulges at its
    /// outer side).
    DualQuaternion,
}

/// A segment's skinning transform as a unit dual quaternion: `real` its
/// rotation, `dual` ½·t·real (t its translation as a pure quaternion).
#[derive(Clone, Copy, Debug)]
struct DualQuat {
    real: Vec4,
    dual: Vec4,
}

impl DualQuat {
    fn from_isometry(rotation: Quat, translation: Vec3) -> Self {
        let t = Quat::from_xyzw(translation.x, translation.y, translation.z, 0.0);
        Self {
            real: Vec4::from(rotation),
            dual: Vec4::from(t * rotation) * 0.5,
        }
    }
}

/// Blend skinning of fixed rest points, by [`BlendMethod`].
#[derive(Clone, Debug, Default)]
pub struct BlendSkinning {
    /// Linear (LBS) or dual-quaternion (DQS).
    pub method: BlendMethod,
    /// Per point: its segments and weights.
    pub weights: Vec<SegmentWeights>,
    /// Rest positions, in the animal frame.
    pub rest: Vec<Vec3>,
    /// Rest normals, when normals are skinned too ([`Self::with_normals`]).
    pub rest_normals: Vec<Vec3>,
    /// The normals of the last [`Self::pose`] (empty without rest normals).
    pub normals: Vec<Vec3>,
    /// Per segment: the inverse of its rest frame in the animal frame.
    rest_inv: Vec<Isometry3d>,
    /// Scratch: per segment, present frame × inverse rest frame (LBS only).
    skinning: Vec<Affine3A>,
    /// Scratch: the same as dual quaternions (DQS only).
    dual: Vec<DualQuat>,
}

impl BlendSkinning {
    /// LBS of `rest` with the given weights (normalised here; a point with
    /// no weight follows the root). [`Self::with_method`] makes it DQS.
    pub fn new(anatomy: &Anatomy, rest: &[Vec3], weights: &[SegmentWeights]) -> Self {
        let n = anatomy.tree.len() as u32;
        let weights = weights
            .iter()
            .map(|w| {
                let mut w = w.map(|(s, x)| {
                    if s < n && x.is_finite() && x > 0.0 {
                        (s, x)
                    } else {
                        (0, 0.0)
                    }
                });
                let sum: f32 = w.iter().map(|(_, x)| x).sum();
                if sum > 0.0 {
                    w.iter_mut().for_each(|(_, x)| *x /= sum);
                } else {
                    w = [(0, 1.0), (0, 0.0), (0, 0.0), (0, 0.0)];
                }
                w
            })
            .collect();
        Self {
            method: BlendMethod::Linear,
            weights,
            rest: rest.to_vec(),
            rest_inv: anatomy
                .tree
                .segments()
                .iter()
                .map(|s| s.rest_world.inverse())
                .collect(),
            skinning: Vec::new(),
            dual: Vec::new(),
            rest_normals: Vec::new(),
            normals: Vec::new(),
        }
    }

    /// The same points and weights blended by `method`.
    pub fn with_method(mut self, method: BlendMethod) -> Self {
        self.method = method;
        self
    }

    /// Skins `rest_normals` too, as a game's skinning shader does (LBS: the
    /// blended matrix applied to the normal, renormalised; DQS: the blended
    /// rotation), so a frame of blend skinning produces what a frame of the
    /// skin does: positions and normals.
    pub fn with_normals(mut self, rest_normals: &[Vec3]) -> Self {
        self.rest_normals = rest_normals.to_vec();
        self
    }

    /// LBS weights from the four segments nearest each point (distance to
    /// the segment's axis, from its joint to its far end; weight 1/d²): the
    /// baseline for skins that have no weights of their own (grown skins).
    pub fn nearest_segments(anatomy: &Anatomy, rest: &[Vec3]) -> Self {
        let segs = anatomy.tree.segments();
        let weights: Vec<SegmentWeights> = rest
            .iter()
            .map(|p| {
                let mut d: Vec<(f32, u32)> = segs
                    .iter()
                    .enumerate()
                    .map(|(i, s)| {
                        let a = Vec3::from(s.rest_world.translation);
                        let b = Vec3::from(s.rest_world.transform_point(Vec3::Z * s.length));
                        let t = ((*p - a).dot(b - a) / (b - a).length_squared().max(1e-9))
                            .clamp(0.0, 1.0);
                        ((a + (b - a) * t - *p).length(), i as u32)
                    })
                    .collect();
                d.sort_by(|x, y| x.0.total_cmp(&y.0));
                let mut w = [(0u32, 0.0f32); 4];
                for (slot, (dist, s)) in w.iter_mut().zip(&d) {
                    *slot = (*s, 1.0 / (dist + 1e-3).powi(2));
                }
                w
            })
            .collect();
        Self::new(anatomy, rest, &weights)
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.rest.len()
    }

    /// Whether there is no point.
    pub fn is_empty(&self) -> bool {
        self.rest.is_empty()
    }

    /// The points for the segment `frames` (animal frame, by segment id),
    /// written into `out` (resized), and their normals into
    /// [`Self::normals`] when there are rest normals. LBS: each point's
    /// matrix is the weighted sum of its segments' skinning matrices, as
    /// on the GPU. DQS: each point's transform is the weighted sum of its
    /// segments' dual quaternions, each first put in the hemisphere of the
    /// point's heaviest one (so the blend takes the short way round), then
    /// normalised (Kavan et al. 2007, §3).
    pub fn pose(&mut self, frames: &[Isometry3d], out: &mut Vec<Vec3>) {
        let n = self.rest.len();
        out.resize(n, Vec3::ZERO);
        let with_normals = self.rest_normals.len() == n;
        self.normals
            .resize(if with_normals { n } else { 0 }, Vec3::Y);
        match self.method {
            BlendMethod::Linear => self.pose_linear(frames, out, with_normals),
            BlendMethod::DualQuaternion => self.pose_dual(frames, out, with_normals),
        }
    }

    fn pose_linear(&mut self, frames: &[Isometry3d], out: &mut [Vec3], with_normals: bool) {
        self.skinning.clear();
        self.skinning
            .extend(frames.iter().zip(&self.rest_inv).map(|(f, r)| {
                let m = *f * *r;
                Affine3A::from_rotation_translation(m.rotation, m.translation.into())
            }));
        let zero = Affine3A::from_cols(Vec3A::ZERO, Vec3A::ZERO, Vec3A::ZERO, Vec3A::ZERO);
        for (i, (o, w)) in out.iter_mut().zip(&self.weights).enumerate() {
            let mut m = zero;
            for &(s, x) in w {
                if x > 0.0
                    && let Some(k) = self.skinning.get(s as usize)
                {
                    m.matrix3 += k.matrix3 * x;
                    m.translation += k.translation * x;
                }
            }
            *o = m.transform_point3(self.rest[i]);
            if with_normals {
                let rest = Vec3A::from(self.rest_normals[i]);
                self.normals[i] = (m.matrix3 * rest).normalize_or(rest).into();
            }
        }
    }

    fn pose_dual(&mut self, frames: &[Isometry3d], out: &mut [Vec3], with_normals: bool) {
        self.dual.clear();
        self.dual
            .extend(frames.iter().zip(&self.rest_inv).map(|(f, r)| {
                let m = *f * *r;
                DualQuat::from_isometry(m.rotation.normalize(), m.translation.into())
            }));
        for (i, (o, w)) in out.iter_mut().zip(&self.weights).enumerate() {
            let heaviest = w
                .iter()
                .filter(|(s, x)| *x > 0.0 && (*s as usize) < self.dual.len())
                .max_by(|a, b| a.1.total_cmp(&b.1));
            let Some(&(pivot, _)) = heaviest else {
                *o = self.rest[i];
                if with_normals {
                    self.normals[i] = self.rest_normals[i];
                }
                continue;
            };
            let pivot = self.dual[pivot as usize].real;
            let (mut real, mut dual) = (Vec4::ZERO, Vec4::ZERO);
            for &(s, x) in w {
                if x > 0.0
                    && let Some(q) = self.dual.get(s as usize)
                {
                    let x = if q.real.dot(pivot) < 0.0 { -x } else { x };
                    real += q.real * x;
                    dual += q.dual * x;
                }
            }
            // Opposite rotations of equal weight cancel to zero: the
            // pivot alone then (never a division by zero).
            let len = real.length();
            let (real, dual) = if len > 1e-6 {
                (real / len, dual / len)
            } else {
                let q = self.dual[w[0].0 as usize];
                (pivot, q.dual * pivot.dot(q.real).signum())
            };
            let r = Quat::from_vec4(real);
            // Translation 2·dual·conj(real); the dual part's component
            // along real (which normalising leaves) drops out of it.
            let t = Quat::from_vec4(dual * 2.0) * r.conjugate();
            *o = r * self.rest[i] + Vec3::new(t.x, t.y, t.z);
            if with_normals {
                let rest = self.rest_normals[i];
                self.normals[i] = (r * rest).normalize_or(rest);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points weighted wholly to one segment move rigidly with it, normals
    /// turning with it; a point split between two lands between them
    /// (LBS), or on the arc between them (DQS).
    #[test]
    fn blended_transforms_carry_points_and_normals() {
        let a = crate::test_util::two_armed();
        let arm = a.tree.find("l_lower_arm").unwrap();
        let root = a.tree.root();
        let rest = vec![Vec3::new(0.3, 0.2, 0.1); 3];
        let weights = [
            [(arm.0, 1.0), (0, 0.0), (0, 0.0), (0, 0.0)],
            [(root.0, 1.0), (0, 0.0), (0, 0.0), (0, 0.0)],
            [(arm.0, 0.5), (root.0, 0.5), (0, 0.0), (0, 0.0)],
        ];
        let mut pose = a.rest_pose();
        let turn = Quat::from_rotation_x(1.2);
        pose.set(arm, turn);
        let mut frames = Vec::new();
        a.tree.frames(&pose, &mut frames);
        let s = frames[arm.index()] * a.tree.get(arm).rest_world.inverse();
        let rigid = Vec3::from(s.transform_point(rest[0]));
        let turned = Vec3::from(s.rotation * Vec3A::Y);
        for method in [BlendMethod::Linear, BlendMethod::DualQuaternion] {
            let mut b = BlendSkinning::new(&a, &rest, &weights)
                .with_method(method)
                .with_normals(&[Vec3::Y; 3]);
            let mut out = Vec::new();
            b.pose(&frames, &mut out);
            assert!(
                out[0].distance(rigid) < 1e-5,
                "{method:?}: {} vs {rigid}",
                out[0]
            );
            assert!(
                out[1].distance(rest[1]) < 1e-5,
                "{method:?}: the root moved"
            );
            assert!(b.normals[0].distance(turned) < 1e-5, "{method:?}");
            assert!(b.normals[1].distance(Vec3::Y) < 1e-5, "{method:?}");
            assert!((b.normals[2].length() - 1.0).abs() < 1e-5, "renormalised");
            let mid = (rigid + rest[1]) / 2.0;
            match method {
                BlendMethod::Linear => assert!(out[2].distance(mid) < 1e-5),
                // Half the turn about the same axis through the same
                // centre: as far from the axis as the rest point, so off
                // the chord's midpoint (the segments here share no joint,
                // so the axis is the screw axis of `s`).
                BlendMethod::DualQuaternion => {
                    let half = {
                        let (axis, angle) = s.rotation.to_axis_angle();
                        Quat::from_axis_angle(axis, angle / 2.0)
                    };
                    let spun = half * Vec3::Y;
                    assert!(
                        b.normals[2].distance(spun) < 1e-4,
                        "{} vs {spun}",
                        b.normals[2]
                    );
                    assert!(
                        out[2].distance(mid) > 1e-3,
                        "DQS is not the chord's midpoint"
                    );
                }
            }
        }
    }

    /// The candy-wrapper case DQS exists for: a point half on a segment
    /// turned about the axis through the point's own joint keeps its
    /// distance to that axis under DQS and falls towards it under LBS.
    #[test]
    fn dual_quaternions_keep_the_distance_to_a_twisted_joint() {
        let a = crate::test_util::two_armed();
        let arm = a.tree.find("l_lower_arm").unwrap();
        let seg = a.tree.get(arm);
        let joint = Vec3::from(seg.rest_world.translation);
        // Beside the joint, off its X axis (the bend axis of the pose).
        let axis = Vec3::from(seg.rest_world.rotation * Vec3A::X);
        let side = axis.any_orthonormal_vector();
        let rest = vec![joint + side * 0.05];
        let parent = seg.parent.unwrap();
        let weights = [[(arm.0, 0.5), (parent.0, 0.5), (0, 0.0), (0, 0.0)]];
        let mut pose = a.rest_pose();
        pose.set(arm, Quat::from_rotation_x(2.6));
        let mut frames = Vec::new();
        a.tree.frames(&pose, &mut frames);
        let present_joint = Vec3::from(frames[arm.index()].translation);
        let dist = |m: BlendMethod| {
            let mut b = BlendSkinning::new(&a, &rest, &weights).with_method(m);
            let mut out = Vec::new();
            b.pose(&frames, &mut out);
            out[0].distance(present_joint)
        };
        let (l, d) = (dist(BlendMethod::Linear), dist(BlendMethod::DualQuaternion));
        assert!((d - 0.05).abs() < 1e-4, "DQS {d}");
        assert!(l < 0.05 * 0.5, "LBS {l}");
    }
}
