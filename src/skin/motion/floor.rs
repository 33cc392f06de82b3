//! The tissue floor: on a model's own mesh, no skin point sinks nearer
//! to a bone than its floor (its rest distance, or less). Beyond the paper, for bound meshes
//! ([`crate::skin::bind`]): §3.8 reprojects each point from one anchor
//! ellipsoid and relaxes it, and the points the artist shared between
//! segments follow the model's blend ([`crate::skin::Skin::follow`]), so
//! at a bent knee the inner side folds onto the bone as under linear-blend
//! skinning: nothing under the skin pushes back where the imported
//! anatomy's tissue does not fill the limb.
//!
//! Each bone (its segment's axis, from its joint to its far end, carried by
//! the segment's motion) has a core of flesh about it: a capsule whose
//! radius is the 20th percentile of the distances of the points anchored
//! on its segment to it. A point keeps clear of the bones of the segments
//! that carry it (its anchor's segment, a muscle's origin and insertion,
//! the segments of its follow terms) and of their parents and children:
//! from each, by its rest distance to it or that bone's core radius,
//! whichever is less (so at rest nothing moves); from the bones of the
//! limb segments carrying it (a chain: its parent has no other child, it
//! has at most one) by at least [`OWN_SHARE`] of its rest distance, so
//! the flesh of a bent knee keeps its thickness and not only the core's.
//! After relaxation (and
//! crease contact) a point inside floors is pushed out of each radially
//! from its bone by its depth, the pushes averaged, up to four times (a
//! point in a crease, inside two, goes out between them); half of each
//! push is carried to the neighbours not pushed themselves, so the
//! surface rises smoothly round a pressed patch; last, a point still
//! inside a floor goes out of the deepest, up to eight times. The inner
//! side of a bend then presses on the other limb's core instead of
//! collapsing onto the bone: the idea of implicit skinning (Vaillant et
//! al. 2013), with capsules about the bones for its fields. (The two
//! limbs' skins still cross where their cores differ: below.)
//!
//! Nothing moves at a straight joint or on the outer side of a bend (the
//! skin is further from the bones there), nor a rigid part (no springs).
//! Applied before the store, so the next frame starts from the held skin.
//!
//! Off by default ([`RelaxSettings::tissue_floor`]). Measured with
//! `fauna compare --tissue-floor` on the husky's `Gallop_Jump` (its own
//! mesh subdivided once, 2026-12-22; LBS / DQS / the skin, without the
//! floor → with it): smallest volume 0.846 / 0.885 / 0.852 → 0.894; the
//! inner side of the hind paws (`collapse_p5`) 0.50 / 0.61 / 0.33 →
//! 0.85, of the front knee bent 130° 0.48 / 0.58 / 0.47 → 0.58; but the
//! surface creases more (dihedral change p99 27° / 29° / 62° → 77°) and
//! the pressed patches cross (crossing triangle pairs on the worst frame
//! 338 / 263 / 552 → about 1,100, at the front knees and where the
//! folded front legs meet the chest), and a notch shows at the inner
//! knee. Cores that follow the limb's own shape (not one radius a bone)
//! and a contact surface shared by the two sheets are what it lacks.
//!
//! [`RelaxSettings::tissue_floor`]: crate::skin::RelaxSettings::tissue_floor

use crate::anatomy::{Anatomy, Tissue};
use crate::skin::Skin;
use bevy::math::{Isometry3d, Vec3, Vec3A};

/// Pushes closer than this share of its floor are left alone (rounding).
const SLACK: f32 = 1e-4;

/// Pushes per point and frame.
const PUSHES: usize = 4;

/// Points this near their floor (distance over floor) at a full pass are
/// the ones [`TissueFloor::apply_near`] holds again in the same frame.
const NEAR: f32 = 1.25;

/// A bone's core radius: this quantile of its own points' distances.
const CORE_QUANTILE: f32 = 0.2;

/// From the bone of a limb segment carrying it, a point keeps at least
/// this share of its rest distance. Measured with Delta Mush on every
/// clip of the husky and horse (`fauna compare --mush 3 --tissue-floor`,
/// 2026-12-23, against none): the husky's front knees in `Gallop_Jump`
/// 0.63 / 0.66 → 0.73 / 0.74 of their distance (DQS 0.58 / 0.67), its
/// crossing pairs 759 → 660, the horse's in `Gallop` 161 → 65, its volume
/// at most 1.046 (DQS's 1.050); 0.75 held the knees at 0.75 but inflated the
/// husky to 1.10 and creased it beyond LBS's p99 + 5°. Torso and
/// branching segments keep the core alone: held so, the belly of a
/// bending spine inflates.
pub const OWN_SHARE: f32 = 0.68;

/// Per point, the bones it keeps its rest distance from.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TissueFloor {
    /// Per segment, its bone at rest (joint, far end; animal frame), where
    /// it has a length.
    bones: Vec<Option<[Vec3A; 2]>>,
    /// The points held.
    points: Vec<u32>,
    /// Per held point (CSR over `segments`): where its bones start.
    first: Vec<u32>,
    /// The segments whose bones each held point keeps clear of, with its
    /// floor: how near to that bone it may come.
    segments: Vec<(u32, f32)>,
    /// Scratch: per segment, its bone this frame.
    present: Vec<Option<Bone>>,
    /// The held points (indices into `points`) within [`NEAR`] of a floor
    /// at the last [`Self::apply`].
    near: Vec<u32>,
    /// Scratch: the points pushed this frame and their pushes.
    pushes: Vec<(u32, Vec3A)>,
    /// Scratch: per point, the pushes of its pushed neighbours and their
    /// count (`u32::MAX`: pushed itself).
    carried: Vec<(Vec3A, u32)>,
}

/// A bone this frame, ready for nearest points: its joint, its axis and
/// the axis's inverse squared length.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Bone {
    a: Vec3A,
    ab: Vec3A,
    inverse: f32,
}

impl Bone {
    fn new([a, b]: [Vec3A; 2]) -> Self {
        let ab = b - a;
        Self {
            a,
            ab,
            inverse: 1.0 / ab.length_squared().max(1e-12),
        }
    }

    /// The nearest point to `p` on the bone.
    #[inline]
    fn nearest(&self, p: Vec3A) -> Vec3A {
        let t = ((p - self.a).dot(self.ab) * self.inverse).clamp(0.0, 1.0);
        self.a + self.ab * t
    }
}

impl TissueFloor {
    /// The floor of `skin` on `anatomy`: empty (nothing held) for a skin
    /// with no follow terms (a grown skin, whose tissue fills it).
    pub fn new(skin: &Skin, anatomy: &Anatomy) -> Self {
        let n = skin.len();
        let tree = &anatomy.tree;
        if skin.follow_first.len() != n + 1 {
            return Self::default();
        }
        let bones: Vec<Option<[Vec3A; 2]>> = tree
            .segments()
            .iter()
            .map(|s| {
                (s.length > 1e-6).then(|| {
                    [
                        s.rest_world.translation,
                        s.rest_world.transform_point(Vec3::Z * s.length),
                    ]
                })
            })
            .collect();
        let tags = anatomy.ellipsoid_tags();
        let owner = |i: usize| {
            skin.ellipsoid
                .get(i)
                .and_then(|&e| tags.get(e as usize))
                .map(|t| t.segment.index())
        };
        let distance = |i: usize, s: usize| {
            let p = Vec3A::from(skin.rest_positions[i]);
            bones[s].map(|b| p.distance(Bone::new(b).nearest(p)))
        };
        // Each bone's core: a low quantile of its own points' distances.
        let mut own_distances: Vec<Vec<f32>> = vec![Vec::new(); tree.len()];
        for i in 0..n {
            if let Some(s) = owner(i)
                && let Some(d) = distance(i, s)
            {
                own_distances[s].push(d);
            }
        }
        let core: Vec<f32> = own_distances
            .into_iter()
            .map(|mut d| {
                if d.is_empty() {
                    return 0.0;
                }
                let k = ((d.len() - 1) as f32 * CORE_QUANTILE) as usize;
                *d.select_nth_unstable_by(k, f32::total_cmp).1
            })
            .collect();
        // Limb segments: a chain, its own parent with no other child and
        // itself with at most one.
        let limb: Vec<bool> = tree
            .segments()
            .iter()
            .map(|seg| {
                seg.children.len() <= 1
                    && seg.parent.is_some_and(|p| tree.get(p).children.len() == 1)
            })
            .collect();
        let mut out = Self {
            first: vec![0],
            ..Default::default()
        };
        let mut own: Vec<u32> = Vec::new();
        let mut near: Vec<u32> = Vec::new();
        for i in 0..n {
            // A rigid part (no springs) rides its segment as it is.
            let springs = skin.adjacency.range(i);
            if springs.is_empty() || springs.clone().all(|h| skin.edge_stiffness[h] <= 0.0) {
                continue;
            }
            own.clear();
            if let Some(t) = skin.ellipsoid.get(i).and_then(|&e| tags.get(e as usize)) {
                own.push(t.segment.0);
                if matches!(t.tissue, Tissue::Muscle | Tissue::Tendon)
                    && let Some(m) = anatomy.muscles.get(t.component as usize)
                {
                    own.push(m.insertion_segment.0);
                }
            }
            let terms = skin.follow_first[i] as usize..skin.follow_first[i + 1] as usize;
            own.extend(skin.follow[terms].iter().map(|(s, _)| *s));
            near.clear();
            for &s in &own {
                let Some(seg) = tree.segments().get(s as usize) else {
                    continue;
                };
                near.push(s);
                near.extend(seg.parent.map(|p| p.0));
                near.extend(seg.children.iter().map(|c| c.0));
            }
            near.sort_unstable();
            near.dedup();
            let start = out.segments.len();
            out.segments.extend(near.iter().filter_map(|&s| {
                let rest = distance(i, s as usize)?;
                let floor = if own.contains(&s) && limb[s as usize] {
                    rest.min(core[s as usize]).max(rest * OWN_SHARE)
                } else {
                    rest.min(core[s as usize])
                };
                (floor.is_finite() && floor > 0.0).then_some((s, floor))
            }));
            if out.segments.len() > start {
                out.points.push(i as u32);
                out.first.push(out.segments.len() as u32);
            }
        }
        out.bones = bones;
        out
    }

    /// Points held (those with a floor).
    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether no point is held.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Puts back every held point of `positions` that sank below its floor,
    /// with the segments' `motion` from rest (a segment without one holds
    /// nothing this frame), and carries half of each push to the pushed
    /// points' neighbours on `skin` that were not pushed, so the surface
    /// rises smoothly round a pressed patch. Returns how many points were
    /// pushed.
    pub fn apply(
        &mut self,
        skin: &Skin,
        motion: &[Option<Isometry3d>],
        positions: &mut [Vec3],
    ) -> usize {
        self.hold(skin, motion, positions, false)
    }

    /// [`Self::apply`] again within a frame, to the points that were near
    /// their floor at its last full pass (within [`NEAR`] of it): what
    /// smoothing moved since (a few millimetres) cannot bring the others
    /// to theirs. Between the smoothing rounds of Delta Mush
    /// ([`crate::skin::RelaxSettings::mush`]).
    pub fn apply_near(
        &mut self,
        skin: &Skin,
        motion: &[Option<Isometry3d>],
        positions: &mut [Vec3],
    ) -> usize {
        self.hold(skin, motion, positions, true)
    }

    fn hold(
        &mut self,
        skin: &Skin,
        motion: &[Option<Isometry3d>],
        positions: &mut [Vec3],
        near_only: bool,
    ) -> usize {
        if self.points.is_empty() {
            return 0;
        }
        self.present.clear();
        self.present
            .extend(self.bones.iter().enumerate().map(|(s, b)| {
                let (b, m) = ((*b)?, (*motion.get(s)?)?);
                Some(Bone::new([
                    m.transform_point(b[0]),
                    m.transform_point(b[1]),
                ]))
            }));
        self.pushes.clear();
        let mut near = std::mem::take(&mut self.near);
        let held = if near_only {
            near.len()
        } else {
            near.clear();
            self.points.len()
        };
        for index in 0..held {
            let k = if near_only {
                near[index] as usize
            } else {
                index
            };
            let i = self.points[k];
            let Some(&start) = positions.get(i as usize) else {
                continue;
            };
            let bones = &self.segments[self.first[k] as usize..self.first[k + 1] as usize];
            let mut p = Vec3A::from(start);
            for push in 0..PUSHES {
                // Each floor the point is inside pushes it out radially
                // from its bone by its depth; the pushes are averaged (a
                // point in a crease, inside two, goes out between them).
                let (mut sum, mut count) = (Vec3A::ZERO, 0u32);
                let mut near_one = false;
                for &(s, floor) in bones {
                    let Some(bone) = &self.present[s as usize] else {
                        continue;
                    };
                    let q = bone.nearest(p);
                    // Squared distances first: most points are outside
                    // every floor and need no root.
                    let d2 = p.distance_squared(q);
                    near_one |= d2 < (NEAR * floor) * (NEAR * floor);
                    let inside = floor * (1.0 - SLACK);
                    if d2 < inside * inside {
                        let d = d2.sqrt();
                        // On the bone's axis itself no direction is known.
                        if d > 1e-9 * floor {
                            sum += (p - q) * ((floor - d) / d);
                            count += 1;
                        }
                    }
                }
                if push == 0 && !near_only && near_one {
                    near.push(k as u32);
                }
                if count == 0 {
                    break;
                }
                p += sum / count as f32;
            }

            let push = p - Vec3A::from(start);
            if push != Vec3A::ZERO && push.is_finite() {
                self.pushes.push((i, push));
            }
        }
        self.near = near;
        // Half of the mean push of its pushed neighbours to each point
        // next to the pushed ones (marked first, so a pushed point takes
        // nothing).
        self.carried.clear();
        self.carried.resize(positions.len(), (Vec3A::ZERO, 0));
        for &(i, _) in &self.pushes {
            self.carried[i as usize].1 = u32::MAX;
        }
        for &(i, push) in &self.pushes {
            for h in skin.adjacency.range(i as usize) {
                let j = skin.adjacency.neighbors[h] as usize;
                if let Some(c) = self.carried.get_mut(j)
                    && c.1 != u32::MAX
                {
                    c.0 += push;
                    c.1 += 1;
                }
            }
        }
        for (j, &(sum, count)) in self.carried.iter().enumerate() {
            if count > 0 && count != u32::MAX {
                positions[j] += Vec3::from(sum * (0.5 / count as f32));
            }
        }
        for &(i, push) in &self.pushes {
            positions[i as usize] += Vec3::from(push);
        }
        // What averaging (or a neighbour's carried push) left inside a
        // floor: out of the deepest, up to eight times (in a crease, a push
        // out of one may end inside the other).
        for (k, &i) in self.points.iter().enumerate() {
            // A point neither pushed nor carried has not moved since the
            // first pass found it outside every floor.
            if self.carried.get(i as usize).is_none_or(|c| c.1 == 0) {
                continue;
            }
            let bones = &self.segments[self.first[k] as usize..self.first[k + 1] as usize];
            let Some(slot) = positions.get_mut(i as usize) else {
                continue;
            };
            let mut p = Vec3A::from(*slot);
            for _ in 0..2 * PUSHES {
                let deepest = bones
                    .iter()
                    .filter_map(|&(s, floor)| {
                        let q = self.present[s as usize]?.nearest(p);
                        let d = p.distance(q);
                        Some((1.0 - d / floor, d, floor, q))
                    })
                    .max_by(|a, b| a.0.total_cmp(&b.0));
                match deepest {
                    Some((depth, d, floor, q)) if depth > SLACK && d > 1e-9 * floor => {
                        p = q + (p - q) * (floor / d);
                    }
                    _ => break,
                }
            }
            if p.is_finite() {
                *slot = p.into();
            }
        }
        self.pushes.len()
    }

    /// The bones point `i` keeps clear of, each with its floor (tests).
    #[cfg(test)]
    pub(crate) fn of(&self, i: u32) -> Option<&[(u32, f32)]> {
        let k = self.points.iter().position(|p| *p == i)?;
        Some(&self.segments[self.first[k] as usize..self.first[k + 1] as usize])
    }
}
