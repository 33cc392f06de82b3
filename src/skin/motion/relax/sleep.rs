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
    /// Frames left that wake every point without a search (after a frame
    /// whose search woke all).
    skip: u32,
}

/// Frames after one that woke every point in which every point wakes
/// without a search: the search costs a tenth of a frame, and skin that
/// moved enough to wake all moves the next few frames too. (Falling
/// asleep waits as long at most.)
const SKIP_AFTER_WAKING: u32 = 3;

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
    /// seed. True when every point is awake (then `reach` is left unfilled:
    /// nothing reads it).
    pub(super) fn wake(&mut self, skin: &Skin, iterations: u32) -> bool {
        let n = skin.len();
        self.settled.resize(n, false);
        self.reach.clear();
        if !self.observed {
            self.reach.resize(n, 0);
            return true;
        }
        // Sleeping pays only where most of the skin sleeps: a masked sweep
        // still does each block's bookkeeping, and the normals are then a
        // pass of their own (the last sweep cannot leave them with skin
        // asleep). Measured (release, 2026-12-18): the two-armed skin with
        // a fifth of it awake costs 0.88 of a frame with all awake, the
        // horse's with 37 % awake 1.4 of one. So seeds or points within
        // reach past a quarter of the points wake all.
        let (seed_limit, awake_limit) = (n / 4, n / 4);
        // The unsettled counted first (a clip where everything moves ends
        // here, in a few vector instructions).
        if self.settled.iter().filter(|&&s| !s).count() > seed_limit {
            self.skip = SKIP_AFTER_WAKING;
            return true;
        }
        if self.skip > 0 {
            self.skip -= 1;
            return true;
        }
        // (The queue a local, so the search's loops keep it in registers.)
        let mut queue = std::mem::take(&mut self.queue);
        let woke = self.search(skin, iterations, &mut queue, seed_limit, awake_limit);
        self.queue = queue;
        if woke {
            // Searched in vain: most of the skin moves, and will a few
            // frames more (an idle clip's breathing); wake all without
            // searching for those.
            self.skip = SKIP_AFTER_WAKING;
        }
        woke
    }

    /// [`Self::wake`]'s search from the seeds: true (all awake) where the
    /// seeds pass `seed_limit` or the points within reach `awake_limit`.
    fn search(
        &mut self,
        skin: &Skin,
        iterations: u32,
        queue: &mut Vec<u32>,
        seed_limit: usize,
        awake_limit: usize,
    ) -> bool {
        let n = skin.len();
        let (settled, deforming, ellipsoid) =
            (&self.settled[..n], &self.deforming, &skin.ellipsoid);
        // Every point written, the count moved on by the seeds only: no
        // branch to mispredict.
        queue.clear();
        queue.resize(n + 1, 0);
        let mut len = 0;
        for i in 0..n {
            queue[len] = i as u32;
            len += (!settled[i] | deforming[ellipsoid[i] as usize]) as usize;
        }
        if len > seed_limit {
            return true;
        }
        // Points on another body's border seed too (once each: a point's
        // entries are together).
        let mut last = u32::MAX;
        queue.resize(len + self.border.len() + 1, 0);
        for &[p, e] in &self.border {
            let own = ellipsoid[p as usize] as usize;
            let seed = !settled[p as usize] | deforming[own];
            let push = !seed & (p != last) & (self.body[own] != self.body[e as usize]);
            queue[len] = p;
            len += push as usize;
            last = if push { p } else { last };
        }
        if len > seed_limit {
            return true;
        }
        self.reach.resize(n, FAR);
        let reach = &mut self.reach[..n];
        for &q in &queue[..len] {
            reach[q as usize] = 0;
        }
        // Each point enters once: room for all, and one write past the
        // last.
        queue.resize(n.max(len) + 1, 0);
        let (offsets, neighbors) = (&skin.adjacency.offsets, &skin.adjacency.neighbors);
        // Breadth first: seeds first, so each reach is the shortest. (No
        // branch on whether a neighbour is new: half are, at random.)
        let mut head = 0;
        let mut awake = len;
        while head < len {
            let i = queue[head] as usize;
            head += 1;
            let r = reach[i];
            if r > iterations {
                continue;
            }
            for &j in &neighbors[offsets[i] as usize..offsets[i + 1] as usize] {
                let new = reach[j as usize] == FAR;
                reach[j as usize] = if new { r + 1 } else { reach[j as usize] };
                queue[len] = j;
                len += new as usize;
                awake += (new & (r < iterations)) as usize;
            }
            if awake > awake_limit {
                return true;
            }
        }
        false
    }

    /// Forgets what settled (sleeping off, or a new skin): the next frame
    /// with sleeping relaxes every point.
    pub(super) fn wake_all(&mut self) {
        self.skip = 0;
        self.settled.iter_mut().for_each(|s| *s = false);
    }
}
