//! Reprojection (§3.8 step 4): every point placed from its anchor
//! ellipsoid's new frame, plus its [`Skin::follow`] offset.

use super::*;

/// Points a thread places at a time in [`SkinState::reproject_on`].
pub const PLACE_CHUNK: usize = 512;

/// The points with [`Skin::follow`] terms, grouped by how many they have
/// (one group per count up to [`FollowGroups::UNROLLED`], the rest
/// together), each point's terms and rest position beside it: every group
/// runs a loop of fixed length per point, so the CPU never mispredicts
/// where a point's terms end (a point's 0 to 6 terms in one loop cost
/// about as much again in branch misses as the terms themselves).
#[derive(Clone, Debug, Default, PartialEq)]
pub(super) struct FollowGroups {
    pub(super) groups: Vec<FollowGroup>,
    /// The points with no terms (their offset stays 0).
    pub(super) bare: Vec<u32>,
}

/// The points of one [`FollowGroups`] group.
#[derive(Clone, Debug, Default, PartialEq)]
pub(super) struct FollowGroup {
    /// Terms per point (`0`: as many as `first` says, the large ones).
    pub(super) count: usize,
    pub(super) points: Vec<u32>,
    pub(super) rest: Vec<Vec3A>,
    /// `count` terms per point (or by `first`).
    pub(super) terms: Vec<(u32, f32)>,
    /// Where each point's terms start, for the group of large counts.
    pub(super) first: Vec<u32>,
}

impl FollowGroups {
    /// Counts with a loop of their own.
    const UNROLLED: usize = 8;

    pub(super) fn new(skin: &Skin) -> Self {
        let n = skin.len();
        if skin.follow_first.len() != n + 1 {
            return Self::default();
        }
        let mut groups: Vec<FollowGroup> = (0..=Self::UNROLLED)
            .map(|count| FollowGroup {
                count,
                first: if count == 0 { vec![0] } else { Vec::new() },
                ..Default::default()
            })
            .collect();
        let mut bare = Vec::new();
        for i in 0..n {
            let span = skin.follow_first[i] as usize..skin.follow_first[i + 1] as usize;
            let Some(terms) = skin.follow.get(span).filter(|t| !t.is_empty()) else {
                bare.push(i as u32);
                continue;
            };
            let g = &mut groups[if terms.len() <= Self::UNROLLED {
                terms.len()
            } else {
                0
            }];
            g.points.push(i as u32);
            g.rest.push(skin.rest_positions[i].into());
            g.terms.extend_from_slice(terms);
            if g.count == 0 {
                g.first.push(g.terms.len() as u32);
            }
        }
        groups.retain(|g| !g.points.is_empty());
        Self { groups, bare }
    }

    /// Whether any point follows.
    pub(super) fn is_empty(&self) -> bool {
        self.groups.is_empty()
    }

    /// Per point, `Σ β S_k r` into `offset` (left as it is for points
    /// without terms; zero where the sum is not finite).
    pub(super) fn apply(&self, motion: &[Affine3A], offset: &mut [Vec3A], fma: bool) {
        for g in &self.groups {
            if fma && g.run_fma(motion, offset) {
                continue;
            }
            match g.count {
                1 => g.run::<1>(motion, offset),
                2 => g.run::<2>(motion, offset),
                3 => g.run::<3>(motion, offset),
                4 => g.run::<4>(motion, offset),
                5 => g.run::<5>(motion, offset),
                6 => g.run::<6>(motion, offset),
                7 => g.run::<7>(motion, offset),
                8 => g.run::<8>(motion, offset),
                _ => {
                    for (k, (&i, r)) in g.points.iter().zip(&g.rest).enumerate() {
                        let span = g.first[k] as usize..g.first[k + 1] as usize;
                        let c = g.terms[span]
                            .iter()
                            .fold(Vec3A::ZERO, |c, &t| c + term(motion, t, *r));
                        put_offset(offset, i, c);
                    }
                }
            }
        }
    }
}

/// Point `i`'s follow offset `c` (zero where not finite).
#[inline(always)]
pub(super) fn put_offset(offset: &mut [Vec3A], i: u32, c: Vec3A) {
    if let Some(o) = offset.get_mut(i as usize) {
        *o = if c.is_finite() { c } else { Vec3A::ZERO };
    }
}

/// One follow term `β S_k r` (nothing for a segment without a motion).
#[inline(always)]
pub(super) fn term(motion: &[Affine3A], (k, beta): (u32, f32), r: Vec3A) -> Vec3A {
    match motion.get(k as usize) {
        Some(s) => beta * s.transform_point3a(r),
        None => Vec3A::ZERO,
    }
}

impl FollowGroup {
    /// The group's points, `C` terms each.
    pub(super) fn run<const C: usize>(&self, motion: &[Affine3A], offset: &mut [Vec3A]) {
        let terms = self.terms.chunks_exact(C);
        for ((&i, r), t) in self.points.iter().zip(&self.rest).zip(terms) {
            let mut c = Vec3A::ZERO;
            for &t in t {
                c += term(motion, t, *r);
            }
            put_offset(offset, i, c);
        }
    }
}

/// What reprojection reads (§3.8 step 4), as slices held locally.
pub(super) struct Placing<'a> {
    pub(super) to_world: &'a [Affine3A],
    pub(super) slot: &'a [u32],
    pub(super) carry: &'a [Affine3A],
    pub(super) carried: &'a [Vec3A],
    pub(super) initial: &'a [Vec3],
    pub(super) virtual_anchor: &'a [Vec3],
    pub(super) offset: &'a [Vec3A],
}

/// `s` from `start` on (empty where `s` is shorter).
pub(super) fn tail<T>(s: &[T], start: usize) -> &[T] {
    s.get(start..).unwrap_or(&[])
}

impl Placing<'_> {
    /// The same reads for the points from `start` on.
    pub(super) fn from(&self, start: usize) -> Placing<'_> {
        Placing {
            to_world: self.to_world,
            slot: tail(self.slot, start),
            carry: self.carry,
            carried: tail(self.carried, start),
            initial: tail(self.initial, start),
            virtual_anchor: tail(self.virtual_anchor, start),
            offset: tail(self.offset, start),
        }
    }

    /// [`Self::place`] with `CARRIED` and `FOLLOWS` chosen at run time.
    pub(super) fn place_as(
        &self,
        (carried, follows): (bool, bool),
        fma: bool,
        positions: &mut [Vec3],
        virtual_world: &mut [Vec3A],
    ) {
        match (carried, follows) {
            (true, true) => self.place::<true, true>(fma, positions, virtual_world),
            (true, false) => self.place::<true, false>(fma, positions, virtual_world),
            (false, true) => self.place::<false, true>(fma, positions, virtual_world),
            (false, false) => self.place::<false, false>(fma, positions, virtual_world),
        }
    }

    /// [`Self::run`], in fused multiply-adds where `fma` and the CPU has
    /// them.
    pub(super) fn place<const CARRIED: bool, const FOLLOWS: bool>(
        &self,
        fma: bool,
        positions: &mut [Vec3],
        virtual_world: &mut [Vec3A],
    ) {
        if !(fma && self.run_fma::<CARRIED, FOLLOWS>(positions, virtual_world)) {
            self.run::<CARRIED, FOLLOWS>(positions, virtual_world);
        }
    }

    /// Every point and virtual anchor placed; `CARRIED`: from the last
    /// store (else from the initial local positions), `FOLLOWS`: plus the
    /// follow offsets. (Copies of the loop without the tests they do not
    /// need.) A point whose map is not finite lands on its virtual anchor.
    pub(super) fn run<const CARRIED: bool, const FOLLOWS: bool>(
        &self,
        positions: &mut [Vec3],
        virtual_world: &mut [Vec3A],
    ) {
        self.run_with::<CARRIED, FOLLOWS>(positions, virtual_world, |m, p| m.transform_point3a(p));
    }

    /// [`Self::run`]'s loop with `transform` for `m · p` (the SIMD path
    /// passes its fused one; inlined into each).
    #[inline(always)]
    pub(super) fn run_with<const CARRIED: bool, const FOLLOWS: bool>(
        &self,
        positions: &mut [Vec3],
        virtual_world: &mut [Vec3A],
        transform: impl Fn(&Affine3A, Vec3A) -> Vec3A,
    ) {
        let n = positions.len().min(virtual_world.len());
        let (slot, va) = (&self.slot[..n], &self.virtual_anchor[..n]);
        let (carried, initial) = if CARRIED {
            (&self.carried[..n], &[][..])
        } else {
            (&[][..], &self.initial[..n])
        };
        let offset = if FOLLOWS { &self.offset[..n] } else { &[][..] };
        for i in 0..n {
            let s = slot[i] as usize;
            let w = &self.to_world[s];
            let mut v = transform(w, va[i].into());
            let mut p = if CARRIED {
                transform(&self.carry[s], carried[i])
            } else {
                transform(w, initial[i].into())
            };
            if FOLLOWS {
                p += offset[i];
                v += offset[i];
            }
            positions[i] = if p.is_finite() { p } else { v }.into();
            virtual_world[i] = v;
        }
    }
}
