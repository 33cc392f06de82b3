//! Sleeping skin points: a deviation from §3.8 for speed (see
//! [`super::RelaxSettings::sleep`]).
//!
//! Reprojection (step 4) already carries every point with its ellipsoid, so
//! where a patch of skin and its neighbours moved rigidly together since the
//! last frame, and every point in it had settled (its last step was
//! negligible), relaxing it again would move nothing. Such points keep their
//! reprojected positions. A point is a *seed* (must relax) when it had not
//! settled, when its ellipsoid changed shape, or when a neighbour's
//! ellipsoid moved differently from its own; Jacobi iterations carry a
//! change one spring per iteration, so every point within `iterations`
//! springs of a seed relaxes too, and one ring more evaluates its springs
//! (for its neighbours) without moving.

use crate::anatomy::{Anatomy, Tissue};
use crate::ellipsoid::PlacedEllipsoid;
use crate::skin::Skin;
use bevy::math::{Quat, Vec3, Vec3A};

/// Two motions closer than this (per quaternion component; metres for the
/// translation) are the same rigid motion, and axes closer than this
/// (relative) the same shape. Recomputing an unchanged frame differs by
/// rounding only (~1e-7).
const SAME_MOTION: f32 = 2e-6;

/// A rigid motion: rotation, then translation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Motion {
    rotation: Quat,
    translation: Vec3A,
}

impl Motion {
    fn same(&self, other: &Motion) -> bool {
        let (a, b) = (self.rotation, other.rotation);
        // q and −q are the same rotation.
        let rotation = (a - b).abs_diff_eq(Quat::from_xyzw(0.0, 0.0, 0.0, 0.0), SAME_MOTION)
            || (a + b).abs_diff_eq(Quat::from_xyzw(0.0, 0.0, 0.0, 0.0), SAME_MOTION);
        rotation && self.translation.abs_diff_eq(other.translation, SAME_MOTION)
    }
}

/// Beyond every seed's reach.
pub(super) const FAR: u32 = u32::MAX;

#[derive(Clone, Debug, Default, PartialEq)]
pub(super) struct Sleep {
    /// Per segment, its parent.
    segment_parent: Vec<Option<u32>>,
    /// Per segment, one of its rigid (bone or stuffing) ellipsoids.
    segment_ref: Vec<Option<u32>>,
    /// Per ellipsoid, its segment and whether it is rigid in it.
    ellipsoid_segment: Vec<u32>,
    rigid: Vec<bool>,
    /// `(point, ellipsoid)`: each point with a neighbour on another
    /// ellipsoid, once per such ellipsoid.
    border: Vec<[u32; 2]>,
    /// The ellipsoids whose motion is read: those points are anchored to,
    /// and each segment's reference (a model's anatomy has hundreds more).
    watched: Vec<u32>,
    /// Per watched ellipsoid, last frame's placement; per ellipsoid, the
    /// motion since (new · old⁻¹) and whether its axes changed (watched
    /// ones only).
    prev: Vec<PlacedEllipsoid>,
    motion: Vec<Motion>,
    reshaped: Vec<bool>,
    /// Whether `motion` is of this frame (there was a previous one).
    observed: bool,
    /// Per ellipsoid, the rigid body it moved with this frame, and whether
    /// it changed shape instead.
    body: Vec<u32>,
    deforming: Vec<bool>,
    /// Per point, whether its last step was below the threshold.
    pub(super) settled: Vec<bool>,
    /// Per point, springs to the nearest seed ([`FAR`]: none near).
    pub(super) reach: Vec<u32>,
    queue: Vec<u32>,
}

impl Sleep {
    pub(super) fn new(skin: &Skin, anatomy: &Anatomy) -> Self {
        let tags = anatomy.ellipsoid_tags();
        let tree = &anatomy.tree;
        let rigid: Vec<bool> = tags
            .iter()
            .map(|t| matches!(t.tissue, Tissue::Bone | Tissue::Stuffing))
            .collect();
        let segment_ref: Vec<Option<u32>> = (0..tree.len())
            .map(|s| {
                (0..tags.len())
                    .find(|&e| rigid[e] && tags[e].segment.index() == s)
                    .map(|e| e as u32)
            })
            .collect();
        let mut border = Vec::new();
        for i in 0..skin.len() {
            let own = skin.ellipsoid[i];
            let start = border.len();
            for h in skin.adjacency.range(i) {
                let e = skin.ellipsoid[skin.adjacency.neighbors[h] as usize];
                if e != own && !border[start..].contains(&[i as u32, e]) {
                    border.push([i as u32, e]);
                }
            }
        }
        let mut watched: Vec<u32> = skin.ellipsoid.clone();
        watched.extend(segment_ref.iter().flatten());
        watched.sort_unstable();
        watched.dedup();
        Self {
            watched,
            segment_parent: tree
                .segments()
                .iter()
                .map(|s| s.parent.map(|p| p.0))
                .collect(),
            segment_ref,
            ellipsoid_segment: tags.iter().map(|t| t.segment.0).collect(),
            rigid,
            border,
            settled: vec![false; skin.len()],
            reach: vec![0; skin.len()],
            ..Default::default()
        }
    }

    /// Takes this frame's ellipsoids: how each moved since the last frame,
    /// and which moved together.
    pub(super) fn observe(&mut self, ellipsoids: &[PlacedEllipsoid]) {
        let e_count = self.ellipsoid_segment.len();
        self.observed = self.prev.len() == self.watched.len() && ellipsoids.len() == e_count;
        if self.observed {
            self.motion.resize(e_count, Motion::default());
            self.reshaped.resize(e_count, false);
            for (&e, old) in self.watched.iter().zip(&self.prev) {
                let new = &ellipsoids[e as usize];
                let rotation = new.to_world.rotation * old.to_world.rotation.inverse();
                self.motion[e as usize] = Motion {
                    rotation,
                    translation: new.to_world.translation - rotation * old.to_world.translation,
                };
                let change = (new.axes - old.axes).abs() / old.axes.max(Vec3::splat(1e-9));
                self.reshaped[e as usize] = change.max_element() > SAME_MOTION;
            }
            let same = |a: &Motion, b: &Motion| a.same(b);
            // Segments moving as their parent join its body (parents come
            // first in the tree).
            let n_seg = self.segment_parent.len();
            let mut seg_body: Vec<u32> = (0..n_seg as u32).collect();
            for s in 0..n_seg {
                if let (Some(p), Some(r)) = (self.segment_parent[s], self.segment_ref[s])
                    && let Some(pr) = self.segment_ref[p as usize]
                    && same(&self.motion[r as usize], &self.motion[pr as usize])
                {
                    seg_body[s] = seg_body[p as usize];
                }
            }
            self.body.resize(e_count, 0);
            self.deforming.resize(e_count, false);
            for &e in &self.watched {
                let e = e as usize;
                let s = self.ellipsoid_segment[e] as usize;
                let with_segment = self.rigid[e]
                    || (!self.reshaped[e]
                        && self.segment_ref[s]
                            .is_some_and(|r| same(&self.motion[e], &self.motion[r as usize])));
                self.body[e] = if with_segment {
                    seg_body[s]
                } else {
                    (n_seg + e) as u32
                };
                // Not with its segment: a muscle reshaping as its joint moves.
                self.deforming[e] = !with_segment;
            }
        }
        self.prev.clear();
        if ellipsoids.len() == e_count {
            self.prev
                .extend(self.watched.iter().map(|&e| ellipsoids[e as usize]));
        }
    }

    /// Finds the seeds and every point's reach from them, up to
    /// `iterations + 1` springs. Without a previous frame every point is a
    /// seed. True when every point is awake (reach 0).
    pub(super) fn wake(&mut self, skin: &Skin, iterations: u32) -> bool {
        let n = skin.len();
        self.settled.resize(n, false);
        self.reach.clear();
        if !self.observed {
            self.reach.resize(n, 0);
            return true;
        }
        // Seeds past a quarter of the points reach nearly everything within
        // a few springs: waking all is cheaper than the search, so stop
        // looking.
        let limit = n / 4;
        // Most of the skin unsettled (a clip where everything moves): all
        // awake, known from one count instead of the queue below.
        if self.settled.iter().filter(|&&s| !s).count() > limit {
            return true;
        }
        self.queue.clear();
        for i in 0..n {
            if !self.settled[i] || self.deforming[skin.ellipsoid[i] as usize] {
                self.queue.push(i as u32);
                if self.queue.len() > limit {
                    return true;
                }
            }
        }
        let mut last = u32::MAX;
        for &[p, e] in &self.border {
            let own = skin.ellipsoid[p as usize] as usize;
            let seed = !self.settled[p as usize] || self.deforming[own];
            if !seed && p != last && self.body[own] != self.body[e as usize] {
                last = p;
                self.queue.push(p);
                if self.queue.len() > limit {
                    return true;
                }
            }
        }
        self.reach.resize(n, FAR);
        for &q in &self.queue {
            self.reach[q as usize] = 0;
        }
        // Breadth first: seeds first, so each reach is the shortest.
        let mut head = 0;
        while head < self.queue.len() {
            let i = self.queue[head] as usize;
            head += 1;
            let r = self.reach[i];
            if r > iterations {
                continue;
            }
            for h in skin.adjacency.range(i) {
                let j = skin.adjacency.neighbors[h] as usize;
                if self.reach[j] == FAR {
                    self.reach[j] = r + 1;
                    self.queue.push(j as u32);
                }
            }
        }
        false
    }

    /// Forgets what settled (sleeping off, or a new skin): the next frame
    /// with sleeping relaxes every point.
    pub(super) fn wake_all(&mut self) {
        self.settled.iter_mut().for_each(|s| *s = false);
    }
}
