//! Linear-blend skinning (LBS), the baseline this crate is measured
//! against: each point carried by up to four segment frames, blended by
//! weight. Not the paper's method; it is what a game's rigged mesh already
//! does, so benchmarks and `fauna compare` run it on the same mesh and clip.

use crate::anatomy::Anatomy;
use bevy::math::{Isometry3d, Vec3};

/// Up to four (segment index, weight) pairs per point; weights sum to 1.
pub type SegmentWeights = [(u32, f32); 4];

/// Linear-blend skinning of fixed rest points.
#[derive(Clone, Debug, Default)]
pub struct LinearBlend {
    /// Per point: its segments and weights.
    pub weights: Vec<SegmentWeights>,
    /// Rest positions, in the animal frame.
    pub rest: Vec<Vec3>,
    /// Per segment: the inverse of its rest frame in the animal frame.
    rest_inv: Vec<Isometry3d>,
    /// Scratch: per segment, present frame × inverse rest frame.
    skinning: Vec<Isometry3d>,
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
        }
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
    /// written into `out` (resized).
    pub fn pose(&mut self, frames: &[Isometry3d], out: &mut Vec<Vec3>) {
        self.skinning.clear();
        self.skinning
            .extend(frames.iter().zip(&self.rest_inv).map(|(f, r)| *f * *r));
        out.resize(self.rest.len(), Vec3::ZERO);
        for ((o, rest), w) in out.iter_mut().zip(&self.rest).zip(&self.weights) {
            let mut p = Vec3::ZERO;
            for &(s, x) in w {
                if x > 0.0
                    && let Some(m) = self.skinning.get(s as usize)
                {
                    p += x * Vec3::from(m.transform_point(*rest));
                }
            }
            *o = p;
        }
    }
}
