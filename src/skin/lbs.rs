//! Linear-blend skinning (LBS), the baseline this crate is measured
//! against: each point carried by up to four segment frames, blended by
//! weight. Not the paper's method; it is what a game's rigged mesh already
//! does, so benchmarks and `fauna compare` run it on the same mesh and clip.

use crate::anatomy::Anatomy;
use bevy::math::{Affine3A, Isometry3d, Vec3, Vec3A};

/// Up to four (segment index, weight) pairs per point; weights sum to 1.
pub type SegmentWeights = [(u32, f32); 4];

/// Linear-blend skinning of fixed rest points.
#[derive(Clone, Debug, Default)]
pub struct LinearBlend {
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
    /// Scratch: per segment, present frame × inverse rest frame.
    skinning: Vec<Affine3A>,
}

impl LinearBlend {
    /// LBS of `rest` with the given weights (normalised here; a point with
    /// no weight follows the root).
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
            weights,
            rest: rest.to_vec(),
            rest_inv: anatomy
                .tree
                .segments()
                .iter()
                .map(|s| s.rest_world.inverse())
                .collect(),
            skinning: Vec::new(),
            rest_normals: Vec::new(),
            normals: Vec::new(),
        }
    }

    /// Skins `rest_normals` too, as a game's skinning shader does (the
    /// blended matrix applied to the normal, renormalised), so a frame of
    /// LBS produces what a frame of the skin does: positions and normals.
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
    /// [`Self::normals`] when there are rest normals. Each point's matrix
    /// is the weighted sum of its segments' skinning matrices, as on the
    /// GPU.
    pub fn pose(&mut self, frames: &[Isometry3d], out: &mut Vec<Vec3>) {
        self.skinning.clear();
        self.skinning
            .extend(frames.iter().zip(&self.rest_inv).map(|(f, r)| {
                let m = *f * *r;
                Affine3A::from_rotation_translation(m.rotation, m.translation.into())
            }));
        let n = self.rest.len();
        out.resize(n, Vec3::ZERO);
        let with_normals = self.rest_normals.len() == n;
        self.normals
            .resize(if with_normals { n } else { 0 }, Vec3::Y);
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::math::Quat;

    /// Points weighted wholly to one segment move rigidly with it, normals
    /// turning with it; a point split between two lands between them.
    #[test]
    fn blended_matrices_carry_points_and_normals() {
        let a = crate::test_util::two_armed();
        let arm = a.tree.find("l_lower_arm").unwrap();
        let root = a.tree.root();
        let rest = vec![Vec3::new(0.3, 0.2, 0.1); 3];
        let weights = [
            [(arm.0, 1.0), (0, 0.0), (0, 0.0), (0, 0.0)],
            [(root.0, 1.0), (0, 0.0), (0, 0.0), (0, 0.0)],
            [(arm.0, 0.5), (root.0, 0.5), (0, 0.0), (0, 0.0)],
        ];
        let mut lbs = LinearBlend::new(&a, &rest, &weights).with_normals(&[Vec3::Y; 3]);
        let mut pose = a.rest_pose();
        let turn = Quat::from_rotation_x(1.2);
        pose.set(arm, turn);
        let mut frames = Vec::new();
        a.tree.frames(&pose, &mut frames);
        let mut out = Vec::new();
        lbs.pose(&frames, &mut out);
        let s = frames[arm.index()] * a.tree.get(arm).rest_world.inverse();
        let rigid = Vec3::from(s.transform_point(rest[0]));
        assert!(out[0].distance(rigid) < 1e-5, "{} vs {rigid}", out[0]);
        assert!(out[1].distance(rest[1]) < 1e-5, "the root did not move");
        assert!(out[2].distance((rigid + rest[1]) / 2.0) < 1e-5);
        let turned = Vec3::from(s.rotation * bevy::math::Vec3A::Y);
        assert!(lbs.normals[0].distance(turned) < 1e-5);
        assert!(lbs.normals[1].distance(Vec3::Y) < 1e-5);
        assert!((lbs.normals[2].length() - 1.0).abs() < 1e-5, "renormalised");
    }
}
