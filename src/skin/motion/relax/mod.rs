//! Skin adjustment during motion (paper §3.8): reproject every skin point
//! from its ellipsoid's new frame, relax it against its neighbours and its
//! virtual anchor (eq. 16–17), store it back in the ellipsoid frame.

mod simd;
mod sleep;
#[cfg(test)]
mod tests;

use crate::anatomy::{Anatomy, SegmentId};
use crate::ellipsoid::{PlacedEllipsoid, closest_point};
use crate::skin::Skin;
use crate::skin::grow::parallel::fill_parts;
use bevy::math::{Affine3A, DVec3, Vec3, Vec3A};
use bevy::reflect::Reflect;

/// Threads a large skin's relaxation may share its sweeps with
/// ([`SkinState::relax_on`]): the plugin's are Bevy's compute task pool,
/// [`Threads`] the standard library's.
pub trait Workers: Sync {
    /// Runs `job` on each of the workers' threads, the calling one among
    /// them, and returns once every run has returned. Running it once on
    /// the calling thread is a valid (serial) run: each run takes whatever
    /// work no other run has taken.
    fn run(&self, job: &(dyn Fn() + Sync));
}

/// `n` threads of the standard library, started for every run (tens of
/// microseconds each): for tools, tests and apps without Bevy's task
/// pools.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Threads(pub usize);

impl Workers for Threads {
    fn run(&self, job: &(dyn Fn() + Sync)) {
        // One: no thread is started (none can be on wasm without them).
        if self.0 <= 1 {
            job();
            return;
        }
        std::thread::scope(|s| {
            for _ in 1..self.0 {
                s.spawn(job);
            }
            job();
        });
    }
}

/// From about this many points a skin's sweeps pay for being shared
/// among threads ([`SkinState::relax_on`]; the toad has 18,220): below it,
/// waiting for the other threads at every run of blocks costs about what
/// sharing saves. The plugin's default for
/// `FaunaSettings::shared_sweep_points`.
pub const SHARED_SWEEP_POINTS: usize = 8192;

/// Points a thread places at a time in [`SkinState::reproject_on`].
pub const PLACE_CHUNK: usize = 512;

/// How the per-edge displacements of eq. 16 are combined into a step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Reflect)]
#[non_exhaustive]
pub enum SpringSum {
    /// `P += Σ Dp_i / Σ k_i`: the literal sum divided by the total spring
    /// constant of the point's edges (virtual anchor included). Each step
    /// moves a point to a weighted mean of where each edge alone would put
    /// it, so it never overshoots. The default.
    #[default]
    Normalized,
    /// `P += Σ Dp_i` exactly as eq. 17 is written. With `k = 1` every
    /// stretched edge alone would fully correct the point, so several pulling
    /// together overshoot and oscillate; kept for comparison.
    Literal,
}

/// The order in which a sweep steps the points (§3.8 says each point moves
/// by the sum of its edges' displacements, eq. 17, not which positions of
/// its neighbours it reads).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Reflect)]
#[non_exhaustive]
pub enum SweepOrder {
    /// Jacobi: every point reads its neighbours' positions of the previous
    /// iteration. The form [`RelaxSettings::chebyshev`] accelerates.
    Jacobi,
    /// Gauss–Seidel (a deviation from the Jacobi reading, for speed; the
    /// default): points step in place, eight at a time, in the order of a
    /// greedy colouring of the skin's edges (no edge joins two points of a
    /// colour, so the eight of a block never read each other but where a
    /// block spans two colours; within a colour by valence, so a block's
    /// points have as many springs), each reading the neighbours already
    /// stepped in this sweep, and each step carried
    /// [`RelaxSettings::over_relaxation`] times as far (successive
    /// over-relaxation). Same fixed point and the same work per sweep as
    /// Jacobi; unaccelerated, a sweep does on these skins about what 1.2
    /// Jacobi sweeps do; over-relaxed by 1.5, three sweeps end closer to the
    /// converged skin than four Chebyshev-accelerated Jacobi ones or five
    /// plain ones (tested on every menagerie animal in extreme poses).
    /// Only with the normalised sum and without `collide` (the literal
    /// sum, eq. 17 as written, and collision take the Jacobi form).
    #[default]
    GaussSeidel,
}

/// Relaxation settings.
#[derive(Clone, Debug, PartialEq, Reflect)]
pub struct RelaxSettings {
    /// Iterations per frame. The paper found "movement ... is not visible
    /// ... after about five iterations" (§3.8) of plain Jacobi; three
    /// Gauss–Seidel sweeps ([`SweepOrder::GaussSeidel`], the default), or
    /// four Jacobi ones with [`Self::chebyshev`], end closer to the
    /// converged skin than five plain Jacobi ones (see
    /// [`CHEBYSHEV_MARGIN`]).
    pub iterations: u32,
    /// Which positions a point reads in a sweep (see [`SweepOrder`]).
    pub order: SweepOrder,
    /// Successive over-relaxation of the Gauss–Seidel sweeps (a deviation
    /// from eq. 17, for speed): `P_{t+1} = P_t + ω ΣDp / Σk`, each step
    /// carried `ω` times as far. 1 is plain Gauss–Seidel. The default 1.5
    /// makes three sweeps end closer to the converged skin than five plain
    /// Jacobi ones on every menagerie animal in extreme poses, with the
    /// residual falling in every sweep (tested; 1.4 falls short on the
    /// cat, and from 1.6 the human's skin overshoots at a few points).
    /// Only with [`SweepOrder::GaussSeidel`] (so never with the literal
    /// sum).
    pub over_relaxation: f32,
    /// How displacements combine (see [`SpringSum`]).
    pub sum: SpringSum,
    /// Let compressed skin–skin edges push (for wrinkles on fine meshes);
    /// off by default, as the paper found "visually desirable".
    pub wrinkles: bool,
    /// Push skin points out of the ellipsoids of their own and neighbouring
    /// segments after each iteration.
    pub collide: bool,
    /// Crease contact ([`super::contact`]): after relaxing, skin near a
    /// bent limb joint that crossed the joint's crease plane on the inner
    /// side is put back, so the inner skin of the two segments stays out
    /// of itself (but for a few pairs at the joint's sides; the module
    /// says what it does not cover). Off by default (the paper has no
    /// skin–skin contact).
    pub contact: bool,
    /// Sleeping (a deviation from §3.8, for speed; metres, 0 = off): a point
    /// whose last step was below this, on skin that moved rigidly with its
    /// neighbours since the last frame, and more than `iterations` springs
    /// from any point that did not, keeps its reprojected position instead
    /// of relaxing; relaxing it would move it by about as little. Idle
    /// parts of an animal then cost only their reprojection. Off while
    /// `collide` is on (a neighbouring segment may move into sleeping skin).
    pub sleep: f32,
    /// Run each sweep eight points at a time with AVX2 and FMA where the
    /// CPU has them (detected at run time; the same steps to rounding;
    /// sleeping points are masked and blocks of eight sleeping ones
    /// skipped). Off takes the portable loop everywhere, for comparison.
    pub simd: bool,
    /// Chebyshev semi-iterative acceleration of the Jacobi sweeps (Wang
    /// 2015, "A Chebyshev semi-iterative approach for accelerating
    /// projective and position-based dynamics"): a deviation from §3.8 like
    /// the normalised sum. Iterate `k + 1` is
    /// `ω_{k+1} (Jacobi(q_k) − q_{k−1}) + q_{k−1}` with `ω_1 = 1`,
    /// `ω_2 = 2 / (2 − ρ²)`, `ω_{k+1} = 4 / (4 − ρ² ω_k)`, `ρ` the bound of
    /// [`SpringTable`] on the iteration's spectral radius: the same fixed
    /// point, reached in fewer iterations. Where an extrapolation overshoots
    /// (the residual would rise; the springs are not linear) the sequence
    /// restarts from the plain step, so the residual falls within every
    /// frame. Only with the normalised sum, [`SweepOrder::Jacobi`] and
    /// without `collide`; off is the plain Jacobi form.
    pub chebyshev: bool,
    /// The tissue floor on a model's own mesh ([`super::floor`]): after
    /// relaxing, no point comes nearer to a bone of its segments than its
    /// floor, so a bent joint's inner side presses instead of folding onto
    /// the bone. Off by default: it holds the joints and the volume better
    /// than both blends, but the pressed patches still crease and cross
    /// (the module says by how much). Grown skins hold nothing (their
    /// tissue fills them).
    pub tissue_floor: bool,
    /// Delta Mush passes on a model's own mesh ([`super::mush`]; 0, the
    /// default, is off; 3 is what the module measured): the relaxed skin
    /// smoothed this many times and each point's rest offset from the
    /// smoothed rest skin put back, so the lumps neighbouring points make
    /// between them go and the artist's surface stays. A display filter
    /// after the state is stored, not in the paper. With
    /// [`Self::tissue_floor`] the two alternate
    /// ([`super::mush::FLOOR_ROUNDS`] times).
    pub mush: u32,
}

impl Default for RelaxSettings {
    fn default() -> Self {
        Self {
            iterations: 3,
            order: SweepOrder::GaussSeidel,
            over_relaxation: 1.5,
            sum: SpringSum::Normalized,
            wrinkles: false,
            collide: false,
            contact: false,
            sleep: 1e-6,
            simd: true,
            chebyshev: true,
            tissue_floor: false,
            mush: 0,
        }
    }
}

/// The Chebyshev weights are made from this share of the spectral-radius
/// bound ([`SpringTable`]). Springs pull only when stretched, so the
/// linearised bound overshoots: with all of it the cat's points strayed
/// further from the converged skin than under plain Jacobi, and at 0.9 the
/// first extrapolation made the residual rise in nearly every frame (the
/// safeguard then spends a sweep). At 0.7 it almost never rises, and four
/// accelerated iterations end closer to the converged skin than five plain
/// ones on average over every menagerie animal swept through extreme
/// poses (tested; 120 frames of the sweep in release: 5–20 % closer on
/// average and at the furthest point), for four fifths of the sweeps.
pub const CHEBYSHEV_MARGIN: f32 = 0.7;

/// What relaxation reads from a skin and never changes while it moves:
/// every skin–skin spring once (lower end first, in the order of the
/// adjacency, with both ends' constants and the rest length packed so the
/// loop reads them in order), each point's `1 / Σk`, and the ellipsoids the
/// points are anchored to. Built once per skin ([`Skin::changed`] drops it
/// after an edit) and shared by every animal wearing the skin.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SpringTable {
    /// Per point, where its springs (to higher points) start; `n + 1`.
    first: Vec<u32>,
    springs: Vec<Spring>,
    /// Per point, 1 / the total `k` of its springs and its virtual anchor
    /// (0 when that is 0): what [`SpringSum::Normalized`] multiplies by.
    inv_ksum: Vec<f32>,
    /// The ellipsoids points are anchored to, ascending (a model's anatomy
    /// has hundreds no point uses; their frames are never built).
    anchors: Vec<u32>,
    /// Per point, its ellipsoid's index in `anchors`.
    slot: Vec<u32>,
    /// Every point's springs, eight points to a block (the SIMD sweep).
    blocks: simd::Blocks,
    /// The same in the Gauss–Seidel order.
    colored: Colored,
    /// Below this RMS step (4 f32 epsilons of the rest bounding-box
    /// diagonal) a residual is rounding noise.
    noise: f32,
    /// Every triangle names points of the skin.
    triangles_valid: bool,
    /// [`Skin::follow`] grouped by each point's number of terms.
    follow: FollowGroups,
    /// Each point's triangles, eight points to a block (the SIMD normals).
    corners: simd::Corners,
    /// A bound on the spectral radius of the (normalised) Jacobi
    /// iteration: the largest share of a point's total `k` held by its
    /// skin–skin springs, `max Σk_edges / (Σk_edges + k_anchor)`
    /// (Gershgorin: every eigenvalue of the linearised step lies within
    /// it). What the Chebyshev weights are made from.
    rho: f32,
    /// The skin's vertex and half-edge counts it was made for.
    made_for: (usize, usize),
}

/// The skin's points in the Gauss–Seidel order ([`SweepOrder::GaussSeidel`])
/// and what a sweep reads in that order.
#[derive(Clone, Debug, Default, PartialEq)]
struct Colored {
    /// Per place in the order, the point there: by colour, and within a
    /// colour by index (neighbouring points of a mesh are near in index
    /// more often than not).
    order: Vec<u32>,
    /// The springs, eight places to a block.
    blocks: simd::Blocks,
    /// `1 / Σk` and the virtual anchors' `k`, by place.
    inv_ksum: Vec<f32>,
    anchor_k: Vec<f32>,
    /// Colours used.
    colors: u32,
}

impl Colored {
    /// A greedy colouring of the skin's edges (each point the lowest colour
    /// none of its lower neighbours has) and the order it gives.
    fn new(skin: &Skin, inv_ksum: &[f32]) -> Self {
        let n = skin.len();
        let adj = &skin.adjacency;
        if adj.offsets.len() != n + 1 {
            return Self::default();
        }
        let mut color = vec![u32::MAX; n];
        let mut taken = Vec::new();
        for i in 0..n {
            taken.clear();
            taken.resize(adj.range(i).len() + 1, false);
            for h in adj.range(i) {
                let c = color.get(adj.neighbors[h] as usize).copied();
                if let Some(c) = c.filter(|&c| (c as usize) < taken.len()) {
                    taken[c as usize] = true;
                }
            }
            color[i] = taken.iter().position(|t| !t).unwrap_or(taken.len()) as u32;
        }
        // Within a colour by valence: a block's eight points then have as
        // many springs each, so it pads few slots (the cat: 19 % of its
        // slots were padding, 0.6 % so). Points of a colour never read
        // each other, so only a block spanning two colours sees the
        // order within them.
        let mut order: Vec<u32> = (0..n as u32).collect();
        order.sort_by_key(|&i| (color[i as usize], adj.range(i as usize).len(), i));
        let by_place = |v: &[f32]| -> Vec<f32> {
            order
                .iter()
                .map(|&i| v.get(i as usize).copied().unwrap_or(0.0))
                .collect()
        };
        Self {
            blocks: simd::Blocks::new(
                &adj.offsets,
                &adj.neighbors,
                &skin.edge_stiffness,
                &skin.rest_length,
                &skin.rest_positions,
                Some(&order),
                simd::Fans::new(&adj.offsets, &adj.neighbors, &skin.triangles).as_ref(),
            ),
            inv_ksum: by_place(inv_ksum),
            anchor_k: by_place(&skin.anchor_stiffness),
            colors: color.iter().map(|&c| c + 1).max().unwrap_or(0),
            order,
        }
    }
}

/// The points with [`Skin::follow`] terms, grouped by how many they have
/// (one group per count up to [`FollowGroups::UNROLLED`], the rest
/// together), each point's terms and rest position beside it: every group
/// runs a loop of fixed length per point, so the CPU never mispredicts
/// where a point's terms end (a point's 0 to 6 terms in one loop cost
/// about as much again in branch misses as the terms themselves).
#[derive(Clone, Debug, Default, PartialEq)]
struct FollowGroups {
    groups: Vec<FollowGroup>,
    /// The points with no terms (their offset stays 0).
    bare: Vec<u32>,
}

/// The points of one [`FollowGroups`] group.
#[derive(Clone, Debug, Default, PartialEq)]
struct FollowGroup {
    /// Terms per point (`0`: as many as `first` says, the large ones).
    count: usize,
    points: Vec<u32>,
    rest: Vec<Vec3A>,
    /// `count` terms per point (or by `first`).
    terms: Vec<(u32, f32)>,
    /// Where each point's terms start, for the group of large counts.
    first: Vec<u32>,
}

impl FollowGroups {
    /// Counts with a loop of their own.
    const UNROLLED: usize = 8;

    fn new(skin: &Skin) -> Self {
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
    fn is_empty(&self) -> bool {
        self.groups.is_empty()
    }

    /// Per point, `Σ β S_k r` into `offset` (left as it is for points
    /// without terms; zero where the sum is not finite).
    fn apply(&self, motion: &[Affine3A], offset: &mut [Vec3A], fma: bool) {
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
fn put_offset(offset: &mut [Vec3A], i: u32, c: Vec3A) {
    if let Some(o) = offset.get_mut(i as usize) {
        *o = if c.is_finite() { c } else { Vec3A::ZERO };
    }
}

/// One follow term `β S_k r` (nothing for a segment without a motion).
#[inline(always)]
fn term(motion: &[Affine3A], (k, beta): (u32, f32), r: Vec3A) -> Vec3A {
    match motion.get(k as usize) {
        Some(s) => beta * s.transform_point3a(r),
        None => Vec3A::ZERO,
    }
}

impl FollowGroup {
    /// The group's points, `C` terms each.
    fn run<const C: usize>(&self, motion: &[Affine3A], offset: &mut [Vec3A]) {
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
struct Placing<'a> {
    to_world: &'a [Affine3A],
    slot: &'a [u32],
    carry: &'a [Affine3A],
    carried: &'a [Vec3A],
    initial: &'a [Vec3],
    virtual_anchor: &'a [Vec3],
    offset: &'a [Vec3A],
}

/// `s` from `start` on (empty where `s` is shorter).
fn tail<T>(s: &[T], start: usize) -> &[T] {
    s.get(start..).unwrap_or(&[])
}

impl Placing<'_> {
    /// The same reads for the points from `start` on.
    fn from(&self, start: usize) -> Placing<'_> {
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
    fn place_as(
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
    fn place<const CARRIED: bool, const FOLLOWS: bool>(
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
    fn run<const CARRIED: bool, const FOLLOWS: bool>(
        &self,
        positions: &mut [Vec3],
        virtual_world: &mut [Vec3A],
    ) {
        self.run_with::<CARRIED, FOLLOWS>(positions, virtual_world, |m, p| m.transform_point3a(p));
    }

    /// [`Self::run`]'s loop with `transform` for `m · p` (the SIMD path
    /// passes its fused one; inlined into each).
    #[inline(always)]
    fn run_with<const CARRIED: bool, const FOLLOWS: bool>(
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

/// One spring as the loop reads it, from its lower end.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Spring {
    other: u32,
    rest: f32,
    /// `k` of the lower end's half-edge, and of the other's.
    k: f32,
    k_other: f32,
}

impl SpringTable {
    /// The table of `skin` as it is now.
    pub fn new(skin: &Skin) -> Self {
        let n = skin.len();
        let (k, rest) = (&skin.edge_stiffness, &skin.rest_length);
        let mut t = Self {
            made_for: (n, skin.adjacency.neighbors.len()),
            ..Default::default()
        };
        let mut ksum: Vec<f32> = (0..n)
            .map(|i| skin.anchor_stiffness.get(i).copied().unwrap_or(0.0))
            .collect();
        for i in 0..n {
            t.first.push(t.springs.len() as u32);
            for h in skin.adjacency.range(i) {
                let j = skin.adjacency.neighbors[h];
                if (j as usize) > i {
                    let back = skin.reverse[h] as usize;
                    let s = Spring {
                        other: j,
                        rest: rest[h],
                        k: k[h],
                        k_other: k[back],
                    };
                    ksum[i] += s.k;
                    ksum[j as usize] += s.k_other;
                    t.springs.push(s);
                }
            }
        }
        t.first.push(t.springs.len() as u32);
        t.inv_ksum = ksum
            .iter()
            .map(|&k| if k > 0.0 { 1.0 / k } else { 0.0 })
            .collect();
        t.rho = ksum
            .iter()
            .zip(&skin.anchor_stiffness)
            .map(|(&total, &anchor)| {
                if total > 0.0 {
                    ((total - anchor) / total).clamp(0.0, 1.0)
                } else {
                    0.0
                }
            })
            .fold(0.0, f32::max);
        t.anchors = skin.ellipsoid.clone();
        t.anchors.sort_unstable();
        t.anchors.dedup();
        t.slot = skin
            .ellipsoid
            .iter()
            .map(|e| t.anchors.binary_search(e).unwrap_or(0) as u32)
            .collect();
        t.blocks = simd::Blocks::new(
            &skin.adjacency.offsets,
            &skin.adjacency.neighbors,
            k,
            rest,
            &skin.rest_positions,
            None,
            None,
        );
        t.colored = Colored::new(skin, &t.inv_ksum);
        let (lo, hi) = crate::skin::point_bounds(&skin.rest_positions);
        t.noise = if n > 0 {
            4.0 * f32::EPSILON * (hi - lo).length()
        } else {
            0.0
        };
        t.triangles_valid = skin.triangles.iter().flatten().all(|&v| (v as usize) < n);
        t.follow = FollowGroups::new(skin);
        t.corners = simd::Corners::new(n, &skin.triangles);
        t
    }

    /// Whether it was made for a skin of this shape (an edit that forgot
    /// [`Skin::changed`] and changed the counts is caught here).
    pub fn fits(&self, skin: &Skin) -> bool {
        self.made_for == (skin.len(), skin.adjacency.neighbors.len())
            && self.slot.len() == skin.ellipsoid.len()
    }

    /// The skin's own table, or (after an edit that changed the counts and
    /// forgot [`Skin::changed`]) a fresh one.
    fn of(skin: &Skin) -> std::borrow::Cow<'_, SpringTable> {
        match skin.spring_table() {
            t if t.fits(skin) => std::borrow::Cow::Borrowed(t),
            _ => std::borrow::Cow::Owned(SpringTable::new(skin)),
        }
    }

    /// The ellipsoids the skin's points are anchored to, ascending.
    pub fn anchor_ellipsoids(&self) -> &[u32] {
        &self.anchors
    }

    /// Colours of the Gauss–Seidel order ([`SweepOrder::GaussSeidel`]): no
    /// edge joins two points of one colour.
    pub fn colors(&self) -> u32 {
        self.colored.colors
    }
}

/// `1 / sqrt(x)` for `x > 0`: the hardware estimate refined by one Newton
/// step where there is one (relative error about 2e-7 against the exact
/// form, tested), else the exact form. Saves a square root and a divide on
/// every spring.
#[inline(always)]
fn inv_sqrt(x: f32) -> f32 {
    #[cfg(any(
        target_arch = "x86_64",
        all(target_arch = "x86", target_feature = "sse")
    ))]
    {
        #[cfg(target_arch = "x86")]
        use std::arch::x86::{_mm_cvtss_f32, _mm_rsqrt_ss, _mm_set_ss};
        #[cfg(target_arch = "x86_64")]
        use std::arch::x86_64::{_mm_cvtss_f32, _mm_rsqrt_ss, _mm_set_ss};
        // SAFETY: SSE is part of every x86_64 target (and required above
        // for x86).
        #[expect(unsafe_code, reason = "the SSE reciprocal square root")]
        let y = unsafe { _mm_cvtss_f32(_mm_rsqrt_ss(_mm_set_ss(x))) };
        y * (1.5 - 0.5 * x * y * y)
    }
    #[cfg(not(any(
        target_arch = "x86_64",
        all(target_arch = "x86", target_feature = "sse")
    )))]
    {
        1.0 / x.sqrt()
    }
}

/// One Jacobi iteration's inputs and outputs, as slices held locally: the
/// compiler cannot tell that writes through one vector leave the others'
/// pointers alone, and would reload them on every spring.
struct Sweep<'a> {
    positions: &'a [Vec3A],
    next: &'a mut [Vec3A],
    acc: &'a mut [Vec3A],
    ksum: &'a [f32],
    virtual_world: &'a [Vec3A],
    springs: &'a SpringTable,
    anchor_k: &'a [f32],
    rest_positions: &'a [Vec3],
    reach: &'a [u32],
    settled: &'a mut [bool],
    floor: f32,
    iterations: u32,
    /// On the last iteration, the squared step below which a point settles.
    settle: Option<f32>,
}

impl Sweep<'_> {
    /// One pass: a point's springs to higher points are summed here and
    /// their reactions left at those points; by the time the pass reaches a
    /// point, every spring to a lower point has left its share, so the point
    /// steps at once (eq. 17). Returns the summed squared steps.
    fn run<const REACH: bool, const SETTLE: bool>(&mut self) -> f32 {
        let (positions, acc, next) = (self.positions, &mut *self.acc, &mut *self.next);
        let (packed, first) = (&self.springs.springs[..], &self.springs.first[..]);
        let floor = self.floor;
        let mut sq = 0.0f32;
        for i in 0..positions.len() {
            let p = positions[i];
            let r = if REACH { self.reach[i] } else { 0 };
            if REACH && r > self.iterations + 1 {
                acc[i] = Vec3A::ZERO;
                next[i] = p;
                continue;
            }
            let mut sum = std::mem::take(&mut acc[i]);
            let range = first[i] as usize..first[i + 1] as usize;
            for s in &packed[range] {
                let b = s.other as usize;
                let d = positions[b] - p;
                let lp2 = d.length_squared();
                let f = if lp2 > s.rest * s.rest * simd::COINCIDENT {
                    // eq. 16 without k: (l_p − l_r) / l_p.
                    let c = 1.0 - s.rest * inv_sqrt(lp2);
                    // `max` without its NaN case: lp > 0 here.
                    (if c > floor { c } else { floor }) * d
                } else if s.rest > 0.0 {
                    // Coincident: apart by 1 % of the rest length along the
                    // rest-pose direction ("a small amount in a set
                    // direction").
                    Vec3A::from(
                        (self.rest_positions[i] - self.rest_positions[b]).normalize_or(Vec3::X),
                    ) * (0.01 * s.rest)
                } else {
                    continue;
                };
                sum += s.k * f;
                acc[b] -= s.k_other * f;
            }
            if REACH && r > self.iterations {
                // Its springs counted for its neighbours; it stays.
                next[i] = p;
                continue;
            }
            // Virtual anchor: l_r = 0, so Dp = k P (zero when l_p = 0).
            sum += self.anchor_k[i] * (self.virtual_world[i] - p);
            let step = sum * self.ksum[i];
            let step = if step.is_finite() { step } else { Vec3A::ZERO };
            next[i] = p + step; // eq. 17
            let moved = step.length_squared();
            sq += moved;
            if SETTLE && let Some(settle) = self.settle {
                self.settled[i] = moved <= settle;
            }
        }
        sq
    }
}

/// What every sweep of one frame's relaxation shares.
struct Pass<'a> {
    table: &'a SpringTable,
    floor: f32,
    sleeping: bool,
    all_awake: bool,
    iterations: u32,
}

/// The moving state of one skin: where every point is now, in the animal
/// frame and in its anchor ellipsoid's frame (parameterised by the axes).
/// Buffers are reused from frame to frame: stepping allocates nothing.
#[derive(Clone, Debug, Default, PartialEq, Reflect)]
pub struct SkinState {
    /// Present positions, animal frame.
    pub positions: Vec<Vec3>,
    /// Before the first [`Self::store_local`]: each point's position in
    /// its anchor ellipsoid's frame divided by its axes (§3.8), the virtual
    /// anchors. After it the state is carried as `carried` (see
    /// [`Self::local`]).
    #[reflect(ignore)]
    initial: Vec<Vec3>,
    /// Per point, its position at the last [`Self::store_local`] less that
    /// frame's follow offset, in the animal frame; with `stored`, the
    /// anchor frames it was in: §3.8's local positions are
    /// `stored[slot] · carried` ([`Self::local`]). Kept so, reprojection
    /// maps a point with one matrix per ellipsoid made from both frames
    /// (`to_world · stored`), and storing is a subtraction.
    #[reflect(ignore)]
    carried: Vec<Vec3A>,
    /// Per anchor ellipsoid at the last store (`stored_anchors`), animal
    /// frame → parameterised.
    #[reflect(ignore)]
    stored: Vec<Affine3A>,
    #[reflect(ignore)]
    stored_anchors: Vec<u32>,
    /// Per anchor ellipsoid, `to_world · stored` (this frame).
    #[reflect(ignore)]
    carry: Vec<Affine3A>,
    /// Present vertex normals.
    pub normals: Vec<Vec3>,
    /// Root-mean-square displacement of each relaxation iteration of the
    /// last frame.
    pub residuals: Vec<f32>,
    /// Virtual anchors in the animal frame for the present pose.
    #[reflect(ignore)]
    virtual_world: Vec<Vec3A>,
    /// Positions while relaxing (16-byte lanes), and the next iterate.
    #[reflect(ignore)]
    work: Vec<Vec3A>,
    #[reflect(ignore)]
    next: Vec<Vec3A>,
    /// Per segment, the ellipsoids of it and its neighbours (collision).
    nearby: Vec<Vec<u32>>,
    /// Per ellipsoid, the segment it moves with.
    ellipsoid_segment: Vec<SegmentId>,
    /// Which points sleep this frame.
    #[reflect(ignore)]
    sleep: sleep::Sleep,
    /// Per point, 1 (the literal sum's factor).
    #[reflect(ignore)]
    ones: Vec<f32>,
    /// The iterate before the present one, and the plain Jacobi step that
    /// the present one was extrapolated from (Chebyshev).
    #[reflect(ignore)]
    older: Vec<Vec3A>,
    #[reflect(ignore)]
    plain: Vec<Vec3A>,
    /// Points relaxed in the last frame.
    awake: usize,
    /// Per point, the summed spring displacements of one iteration.
    #[reflect(ignore)]
    acc: Vec<Vec3A>,
    /// Per anchor ellipsoid ([`SpringTable::anchor_ellipsoids`]),
    /// parameterised → animal frame (this frame).
    #[reflect(ignore)]
    to_world: Vec<Affine3A>,
    /// Per segment, an ellipsoid rigid with it (a bone or stuffing) and its
    /// rest animal → ellipsoid map: the segment's motion from rest, read
    /// from the placed ellipsoids ([`Skin::follow`]).
    #[reflect(ignore)]
    follow_ref: Vec<Option<(u32, bevy::math::Isometry3d)>>,
    /// Per segment, its motion from rest (this frame).
    #[reflect(ignore)]
    segment_motion: Vec<Affine3A>,
    /// Per point, the [`Skin::follow`] offset of this frame (empty without).
    #[reflect(ignore)]
    offset: Vec<Vec3A>,
    /// The crease planes held by [`RelaxSettings::contact`].
    #[reflect(ignore)]
    creases: super::contact::Creases,
    /// Per segment, its rigid motion from rest (this frame), where known.
    #[reflect(ignore)]
    motion: Vec<Option<bevy::math::Isometry3d>>,
    /// Points put back by crease contact in the last frame.
    held: usize,
    /// The bones each point of a model's own mesh keeps its distance from
    /// ([`RelaxSettings::tissue_floor`]).
    #[reflect(ignore)]
    floor: super::floor::TissueFloor,
    /// Points put back on their tissue floor in the last frame.
    floored: usize,
    /// The rest offsets of Delta Mush ([`RelaxSettings::mush`]), made on
    /// first use.
    #[reflect(ignore)]
    mush: Option<super::mush::DeltaMush>,
    #[reflect(ignore)]
    mush_scratch: super::mush::MushScratch,
    /// Per triangle, its area-weighted normal (the SIMD normals' scratch).
    #[reflect(ignore)]
    faces: Vec<Vec3A>,
    /// The portable loops of reprojection and normals even where the CPU
    /// has the SIMD ones: the last relaxation's [`RelaxSettings::simd`]
    /// was off.
    portable: bool,
    /// The last relaxation's final sweep left every normal, and nothing
    /// has moved since (see [`Self::refresh_normals`]).
    normals_fresh: bool,
}

impl SkinState {
    /// The rest state of `skin` on `anatomy` (the anatomy it was grown or
    /// bound on). Each frame then: [`Self::reproject`] (or
    /// [`Self::reproject_on`]), [`Self::relax`], [`Self::store_local`],
    /// [`Self::mush`] and [`Self::refresh_normals`], or [`Self::step`] for
    /// all of them.
    pub fn new(skin: &Skin, anatomy: &Anatomy) -> Self {
        let n = skin.len();
        let tags = anatomy.ellipsoid_tags();
        let tree = &anatomy.tree;
        let nearby = (0..tree.len())
            .map(|s| {
                let s = SegmentId(s as u32);
                let seg = tree.get(s);
                tags.iter()
                    .enumerate()
                    .filter(|(_, t)| {
                        t.segment == s
                            || Some(t.segment) == seg.parent
                            || seg.children.contains(&t.segment)
                    })
                    .map(|(i, _)| i as u32)
                    .collect()
            })
            .collect();
        let rest = crate::anatomy::AnatomyState::new(anatomy, &anatomy.rest_pose());
        let follow_ref = (0..tree.len())
            .map(|s| {
                tags.iter()
                    .position(|t| {
                        t.segment.index() == s
                            && matches!(
                                t.tissue,
                                crate::anatomy::Tissue::Bone | crate::anatomy::Tissue::Stuffing
                            )
                    })
                    .and_then(|e| rest.ellipsoids.get(e).map(|r| (e as u32, r.to_local)))
            })
            .collect();
        let mut state = Self {
            creases: super::contact::Creases::new(skin, anatomy),
            motion: Vec::new(),
            held: 0,
            floor: super::floor::TissueFloor::new(skin, anatomy),
            floored: 0,
            mush: None,
            mush_scratch: Default::default(),
            follow_ref,
            segment_motion: Vec::new(),
            offset: Vec::new(),
            positions: skin.rest_positions.clone(),
            initial: skin.virtual_anchor.clone(),
            normals: vec![Vec3::Y; n],
            residuals: Vec::new(),
            virtual_world: vec![Vec3A::ZERO; n],
            sleep: sleep::Sleep::new(skin, anatomy),
            work: Vec::new(),
            next: Vec::new(),
            nearby,
            ellipsoid_segment: tags.iter().map(|t| t.segment).collect(),
            to_world: Vec::new(),
            carried: Vec::new(),
            stored: Vec::new(),
            stored_anchors: Vec::new(),
            carry: Vec::new(),
            faces: Vec::new(),
            portable: false,
            normals_fresh: false,
            ones: Vec::new(),
            older: Vec::new(),
            plain: Vec::new(),
            awake: n,
            acc: Vec::new(),
        };
        state.compute_normals(skin);
        state
    }

    /// Step 4 (§3.8): each point's last local position mapped to the animal
    /// frame with its ellipsoid's new matrix; virtual anchors likewise.
    pub fn reproject(&mut self, skin: &Skin, ellipsoids: &[PlacedEllipsoid]) {
        self.reproject_with(skin, ellipsoids, None);
    }

    /// [`Self::reproject`] with the points shared among `workers` in runs
    /// of [`PLACE_CHUNK`]: for one large animal alone, as
    /// [`Self::relax_on`]. The same positions bit for bit.
    pub fn reproject_on(
        &mut self,
        skin: &Skin,
        ellipsoids: &[PlacedEllipsoid],
        workers: &dyn Workers,
    ) {
        self.reproject_with(skin, ellipsoids, Some(workers));
    }

    /// [`Self::reproject`], the points placed by `workers` if any.
    fn reproject_with(
        &mut self,
        skin: &Skin,
        ellipsoids: &[PlacedEllipsoid],
        workers: Option<&dyn Workers>,
    ) {
        self.normals_fresh = false;
        let table = SpringTable::of(skin);
        let table = &*table;
        // One affine map per anchor ellipsoid (axes folded in): 9
        // multiply-adds a point instead of a scale and a quaternion
        // rotation, and no map for ellipsoids no point uses.
        self.to_world.clear();
        self.to_world.extend(table.anchors.iter().map(|&e| {
            let e = &ellipsoids[e as usize];
            Affine3A::from_scale_rotation_translation(
                e.axes,
                e.to_world.rotation,
                e.to_world.translation.into(),
            )
        }));
        let n = skin.len();
        self.virtual_world.resize(n, Vec3A::ZERO);
        // The model's own share of its segments' motion ([`Skin::follow`]),
        // first: `Σ β S_k r`, added to the point and its virtual anchor
        // below and kept to be taken off again in `store_local`.
        let follows = !table.follow.is_empty() && skin.follow_first.len() == n + 1;
        self.segment_motion.clear();
        if !follows {
            self.offset.clear();
        } else if self.offset.len() != n {
            self.offset.clear();
            self.offset.resize(n, Vec3A::ZERO);
        } else {
            // The points without terms (the others are all written below).
            for &i in &table.follow.bare {
                self.offset[i as usize] = Vec3A::ZERO;
            }
        }
        if follows {
            self.observe_segments(ellipsoids);
            self.segment_motion
                .extend(self.motion.iter().map(|m| match m {
                    Some(m) => {
                        Affine3A::from_rotation_translation(m.rotation, m.translation.into())
                    }
                    None => Affine3A::IDENTITY,
                }));
            table
                .follow
                .apply(&self.segment_motion, &mut self.offset, !self.portable);
        }
        // Points carried from the last store: one matrix per ellipsoid
        // from the frame they were stored in to this one.
        let carried = self.carried.len() == n && self.stored.len() == self.stored_anchors.len();
        if carried {
            self.carry.clear();
            let (old, stored) = (&self.stored_anchors, &self.stored);
            if *old == table.anchors {
                // (As always but after an edit: no search.)
                self.carry
                    .extend(self.to_world.iter().zip(stored).map(|(w, s)| *w * *s));
            } else {
                self.carry
                    .extend(table.anchors.iter().zip(&self.to_world).map(|(e, w)| {
                        // An anchor new since the store (an edit): the point
                        // stays where it was stored.
                        match old.binary_search(e) {
                            Ok(k) => *w * stored[k],
                            Err(_) => Affine3A::IDENTITY,
                        }
                    }));
            }
        }
        let placing = Placing {
            to_world: &self.to_world,
            slot: &table.slot,
            carry: &self.carry,
            carried: &self.carried,
            initial: &self.initial,
            virtual_anchor: &skin.virtual_anchor[..n],
            offset: &self.offset,
        };
        let (virtual_world, positions) = (&mut self.virtual_world[..n], &mut self.positions[..n]);
        // Fused multiply-adds where the CPU has them (the portable loop
        // otherwise, or with `RelaxSettings::simd` off last frame).
        let (fma, form) = (!self.portable, (carried, follows));
        match workers {
            // Each point alone: runs of points shared out, the same bits.
            Some(w) if n > PLACE_CHUNK => {
                let parts = (positions.chunks_mut(PLACE_CHUNK))
                    .zip(virtual_world.chunks_mut(PLACE_CHUNK))
                    .enumerate()
                    .map(|(k, (p, v))| (k * PLACE_CHUNK, p, v))
                    .collect();
                fill_parts(w, parts, |(start, p, v)| {
                    placing.from(start).place_as(form, fma, p, v);
                });
            }
            _ => placing.place_as(form, fma, positions, virtual_world),
        }
        self.sleep.observe(ellipsoids);
    }

    /// Each segment's motion from rest, read from a rigid ellipsoid of it
    /// (`None` for a segment with neither bone nor stuffing).
    fn observe_segments(&mut self, ellipsoids: &[PlacedEllipsoid]) {
        self.motion.clear();
        self.motion.extend(self.follow_ref.iter().map(|r| {
            let (e, rest_local) = r.as_ref()?;
            Some(ellipsoids.get(*e as usize)?.to_world * *rest_local)
        }));
    }

    /// Crease contact ([`RelaxSettings::contact`]) on the present
    /// positions.
    fn hold_creases(&mut self, ellipsoids: &[PlacedEllipsoid]) {
        self.observe_segments(ellipsoids);
        self.held = self.creases.apply(&self.motion, &mut self.positions);
    }

    /// How many points crease contact put back in the last frame
    /// ([`RelaxSettings::contact`]).
    pub fn held_count(&self) -> usize {
        self.held
    }

    /// What follows the sweeps: crease contact and the tissue floor, as
    /// `settings` ask.
    fn hold(&mut self, skin: &Skin, ellipsoids: &[PlacedEllipsoid], settings: &RelaxSettings) {
        self.hold_floor(skin, ellipsoids, settings);
        if settings.contact {
            self.hold_creases(ellipsoids);
            self.normals_fresh = false;
        }
    }

    /// The tissue floor ([`RelaxSettings::tissue_floor`]) on the present
    /// positions.
    fn hold_floor(
        &mut self,
        skin: &Skin,
        ellipsoids: &[PlacedEllipsoid],
        settings: &RelaxSettings,
    ) {
        self.floored = 0;
        if settings.tissue_floor && !self.floor.is_empty() {
            self.observe_segments(ellipsoids);
            self.floored = self.floor.apply(skin, &self.motion, &mut self.positions);
            if self.floored > 0 {
                self.normals_fresh = false;
            }
        }
    }

    /// How many points the tissue floor put back in the last frame
    /// ([`RelaxSettings::tissue_floor`]).
    pub fn floored_count(&self) -> usize {
        self.floored
    }

    /// How many points relaxed in the last frame (the rest slept; see
    /// [`RelaxSettings::sleep`]).
    pub fn awake_count(&self) -> usize {
        self.awake
    }

    /// Step 5 (§3.8): `settings.iterations` Jacobi sweeps of eq. 16–17 (each
    /// point reads its neighbours' previous positions). Returns the last
    /// iteration's RMS displacement.
    ///
    /// Per edge, `Dp = k (l_p − l_r)/l_p · P` (eq. 16), with `P` the vector
    /// to the other end. The edge to the virtual anchor has `l_r = 0`, and
    /// no displacement when `l_p = 0`. A compressed skin–skin edge pushes
    /// nothing unless [`RelaxSettings::wrinkles`]. Two coincident skin
    /// points push apart by 1 % of their rest length along their rest-pose
    /// direction (the paper's "small amount in a set direction").
    pub fn relax(
        &mut self,
        skin: &Skin,
        ellipsoids: &[PlacedEllipsoid],
        settings: &RelaxSettings,
    ) -> f32 {
        self.relax_with(skin, ellipsoids, settings, None)
    }

    /// [`Self::relax`] with each Gauss–Seidel sweep shared among
    /// `workers`: blocks of eight points that read nothing another writes
    /// step at once, a run of them at a time. The same positions and
    /// normals bit for bit, on as many cores as `workers` has: for one large
    /// animal alone (a herd shares out whole skins instead, and below
    /// about [`SHARED_SWEEP_POINTS`] waiting for the other threads at every
    /// run costs more than it saves). The residuals may differ in their
    /// last bits (summed in another order). The Jacobi forms (literal sum,
    /// collision) run on this thread.
    pub fn relax_on(
        &mut self,
        skin: &Skin,
        ellipsoids: &[PlacedEllipsoid],
        settings: &RelaxSettings,
        workers: &dyn Workers,
    ) -> f32 {
        self.relax_with(skin, ellipsoids, settings, Some(workers))
    }

    /// [`Self::relax`], with `workers` sharing the sweeps in place.
    fn relax_with(
        &mut self,
        skin: &Skin,
        ellipsoids: &[PlacedEllipsoid],
        settings: &RelaxSettings,
        workers: Option<&dyn Workers>,
    ) -> f32 {
        self.residuals.clear();
        self.held = 0;
        self.portable = !settings.simd;
        self.normals_fresh = false;
        let n = skin.len();
        let iterations = settings.iterations;
        let sleeping = settings.sleep > 0.0 && !settings.collide && iterations > 0;
        let all_awake = if sleeping {
            self.sleep.wake(skin, iterations)
        } else {
            self.sleep.wake_all();
            true
        };
        // Relaxed: within `iterations` springs of a seed; one ring more
        // evaluates its springs (for those inside) without moving.
        self.awake = if all_awake {
            n
        } else {
            self.sleep
                .reach
                .iter()
                .filter(|&&r| r <= iterations)
                .count()
        };
        if self.awake == 0 {
            // All asleep: the reprojected positions stand.
            self.residuals.resize(iterations as usize, 0.0);
            self.hold(skin, ellipsoids, settings);
            return 0.0;
        }
        let table = SpringTable::of(skin);
        let table = &*table;
        if settings.sum == SpringSum::Literal {
            self.ones.clear();
            self.ones.resize(n, 1.0);
        }
        // Compressed springs push nothing: their factor is clamped at 0.
        let floor = if settings.wrinkles || skin.compressed_edges_push {
            f32::NEG_INFINITY
        } else {
            0.0
        };
        let settle = settings.sleep * settings.sleep;
        if settings.order == SweepOrder::GaussSeidel
            && settings.sum == SpringSum::Normalized
            && !settings.collide
            && table.colored.order.len() == n
        {
            let last = self.relax_in_place(
                settings,
                table,
                floor,
                sleeping.then_some(settle),
                all_awake,
                workers,
            );
            self.hold(skin, ellipsoids, settings);
            return last;
        }
        self.work.clear();
        self.work
            .extend(self.positions.iter().map(|&p| Vec3A::from(p)));
        self.next.resize(n, Vec3A::ZERO);
        // (The normals leave their sums in it.)
        self.acc.clear();
        self.acc.resize(n, Vec3A::ZERO);
        let mut last = 0.0;
        let rho = table.rho * CHEBYSHEV_MARGIN;
        let chebyshev = settings.chebyshev
            && settings.sum == SpringSum::Normalized
            && !settings.collide
            && rho > 0.0
            && rho < 0.999;
        let mut omega = 1.0f32;
        // Place in the Chebyshev sequence (0: a plain step next).
        let mut order = 0;
        if chebyshev {
            // Only read after a step has written them (the first, with
            // ω = 1, copies its iterate): sized, not copied.
            self.older.resize(n, Vec3A::ZERO);
            self.plain.resize(n, Vec3A::ZERO);
        }
        let pass = Pass {
            table,
            floor,
            sleeping,
            all_awake,
            iterations,
        };
        // ω_{k+1} from ω_k and the place in the sequence.
        let weight = |order: u32, omega: f32| match order {
            0 => 1.0,
            1 => 2.0 / (2.0 - rho * rho),
            _ => 4.0 / (4.0 - rho * rho * omega),
        };
        for iteration in 0..iterations {
            let settle = (iteration + 1 == iterations).then_some(settle);
            let mix = chebyshev.then(|| weight(order, omega));
            let (mut sq, mut mixed) = self.sweep(skin, settings, &pass, settle, mix);
            let r = (sq / n.max(1) as f32).sqrt();
            // Any rise above rounding noise: falls within every frame.
            if chebyshev && order > 1 && r > last + table.noise {
                // The last extrapolation overshot (the springs are not
                // linear): step from its plain Jacobi iterate instead and
                // restart the sequence, so the residual never rises.
                // (`older` may hold this sweep's mix: a restart overwrites
                // it with the plain iterate.)
                std::mem::swap(&mut self.work, &mut self.plain);
                order = 0;
                (sq, mixed) = self.sweep(skin, settings, &pass, settle, Some(1.0));
            }
            if chebyshev {
                // q_{k+1} = ω (Jacobi(q_k) − q_{k−1}) + q_{k−1}, written
                // over q_{k−1}.
                omega = weight(order, omega);
                order += 1;
                if mixed {
                    // The sweep wrote it.
                } else if omega == 1.0 {
                    self.older.copy_from_slice(&self.next);
                } else {
                    for (old, q) in self.older.iter_mut().zip(&self.next) {
                        *old = omega * (*q - *old) + *old;
                    }
                }
                // work: q_{k+1}; older: q_k; plain: Jacobi(q_k).
                std::mem::swap(&mut self.older, &mut self.work);
                std::mem::swap(&mut self.plain, &mut self.next);
            } else {
                std::mem::swap(&mut self.work, &mut self.next);
            }
            if settings.collide {
                self.collide(skin, ellipsoids);
            }
            last = (sq / n.max(1) as f32).sqrt();
            self.residuals.push(last);
        }
        for (p, w) in self.positions.iter_mut().zip(&self.work) {
            *p = Vec3::from(*w);
        }
        self.hold(skin, ellipsoids, settings);
        last
    }

    /// Step 5 in the Gauss–Seidel order ([`SweepOrder::GaussSeidel`]):
    /// `settings.iterations` sweeps in place (eq. 16–17). `settle`:
    /// sleeping's threshold (squared), for the last sweep to mark settled
    /// points. Returns the last sweep's RMS step.
    fn relax_in_place(
        &mut self,
        settings: &RelaxSettings,
        table: &SpringTable,
        floor: f32,
        settle: Option<f32>,
        all_awake: bool,
        workers: Option<&dyn Workers>,
    ) -> f32 {
        let c = &table.colored;
        let n = c.order.len();
        self.work.clear();
        self.work
            .extend(self.positions.iter().map(|&p| Vec3A::from(p)));
        let mut last = 0.0;
        // The last sweep leaves the normals where every point steps (no
        // sleeping skin) and nothing moves the points after it.
        let fused =
            all_awake && !settings.contact && c.blocks.has_fans() && self.normals.len() == n;
        // Every sweep in one go where workers share them (settling and the
        // normals are the last one's), else one after another.
        let shared = workers.filter(|_| settings.iterations > 0).and_then(|w| {
            let mut sweep = self.sweep8(c, settings, floor, settle, all_awake, fused);
            c.blocks
                .sweeps_on(&mut sweep, settings.iterations, settings.simd, w)
        });
        if let Some(sums) = shared {
            for sq in sums {
                last = (sq / n.max(1) as f32).sqrt();
                self.residuals.push(last);
            }
            self.normals_fresh = fused;
        } else {
            for iteration in 0..settings.iterations {
                let final_sweep = iteration + 1 == settings.iterations;
                let leave_normals = fused && final_sweep;
                let settle = settle.filter(|_| final_sweep);
                let mut sweep = self.sweep8(c, settings, floor, settle, all_awake, leave_normals);
                let fast = if settings.simd {
                    c.blocks.sweep(&mut sweep)
                } else {
                    None
                };
                let sq = fast.unwrap_or_else(|| c.blocks.sweep_portable(&mut sweep));
                last = (sq / n.max(1) as f32).sqrt();
                self.residuals.push(last);
                self.normals_fresh = leave_normals;
            }
        }
        for (p, w) in self.positions.iter_mut().zip(&self.work) {
            *p = Vec3::from(*w);
        }
        last
    }

    /// A Gauss–Seidel sweep in place over `work`, in the order of `c`:
    /// settling points below `settle` (squared), leaving the normals with
    /// `normals`.
    fn sweep8<'a>(
        &'a mut self,
        c: &'a Colored,
        settings: &RelaxSettings,
        floor: f32,
        settle: Option<f32>,
        all_awake: bool,
        normals: bool,
    ) -> simd::Sweep8<'a> {
        simd::Sweep8 {
            positions: &mut self.work,
            virtual_world: &self.virtual_world,
            ksum: &c.inv_ksum,
            anchor_k: &c.anchor_k,
            next: None,
            gain: settings.over_relaxation,
            mix: None,
            settle: settle.map(|t| (&mut self.sleep.settled[..], t)),
            floor,
            awake: (!all_awake).then_some((&self.sleep.reach[..], settings.iterations)),
            normals: normals.then_some(&mut self.normals[..]),
        }
    }

    /// One Jacobi sweep from `work` into `next`: the summed squared steps,
    /// and whether `older` was overwritten with the Chebyshev iterate
    /// `mix · (next − older) + older` (the SIMD sweep does it in the same
    /// pass; otherwise the caller does).
    fn sweep(
        &mut self,
        skin: &Skin,
        settings: &RelaxSettings,
        pass: &Pass,
        settle: Option<f32>,
        mix: Option<f32>,
    ) -> (f32, bool) {
        let table = pass.table;
        let ksum = match settings.sum {
            SpringSum::Normalized => &table.inv_ksum[..],
            SpringSum::Literal => &self.ones[..],
        };
        // Eight points at a time where the CPU can (with sleeping skin
        // masked, and blocks of it skipped).
        if settings.simd {
            let mut eight = simd::Sweep8 {
                positions: &mut self.work,
                virtual_world: &self.virtual_world,
                ksum,
                anchor_k: &skin.anchor_stiffness,
                next: Some(&mut self.next),
                gain: 1.0,
                mix: mix.map(|w| (&mut self.older[..], w)),
                settle: match settle {
                    Some(s) if pass.sleeping => Some((&mut self.sleep.settled[..], s)),
                    _ => None,
                },
                floor: pass.floor,
                awake: (!pass.all_awake).then_some((&self.sleep.reach[..], pass.iterations)),
                normals: None,
            };
            if let Some(sq) = table.blocks.sweep(&mut eight) {
                return (sq, mix.is_some());
            }
        }
        let mut sweep = Sweep {
            positions: &self.work,
            next: &mut self.next,
            acc: &mut self.acc,
            ksum,
            virtual_world: &self.virtual_world,
            springs: table,
            anchor_k: &skin.anchor_stiffness,
            rest_positions: &skin.rest_positions,
            reach: &self.sleep.reach,
            settled: &mut self.sleep.settled,
            floor: pass.floor,
            iterations: pass.iterations,
            settle,
        };
        // Copies of the loop without the tests they do not need.
        let sq = match (pass.sleeping, pass.all_awake) {
            (true, false) => sweep.run::<true, true>(),
            (true, true) => sweep.run::<false, true>(),
            (false, _) => sweep.run::<false, false>(),
        };
        (sq, false)
    }

    /// Pushes points out of the ellipsoids of their anchor's segment and its
    /// neighbours, onto the nearest surface point.
    fn collide(&mut self, skin: &Skin, ellipsoids: &[PlacedEllipsoid]) {
        for i in 0..skin.len() {
            let seg = self.ellipsoid_segment[skin.ellipsoid[i] as usize];
            for &e in &self.nearby[seg.index()] {
                let e = &ellipsoids[e as usize];
                let q = e.world_to_param(self.work[i]);
                if q.length_squared() < 1.0 {
                    let axes = e.axes.as_dvec3();
                    let local = DVec3::from(Vec3::from(q)) * axes;
                    let near = closest_point(axes, local).as_vec3();
                    self.work[i] = e.to_world.transform_point(Vec3A::from(near));
                }
            }
        }
    }

    /// Step 6 (§3.8): each point's new position stored back in its ellipsoid
    /// frame, parameterised. Kept in an equivalent form (a deviation in form
    /// only): the position less its follow offset in the animal frame, and
    /// each anchor ellipsoid's animal → parameterised map of this frame;
    /// [`Self::local`] gives the paper's form, and the next reprojection
    /// maps the point with both frames folded into one matrix. Storing is
    /// then a subtraction a point instead of a transform (a frame of the
    /// husky's own mesh: 13 µs → about 4).
    pub fn store_local(&mut self, skin: &Skin, ellipsoids: &[PlacedEllipsoid]) {
        let table = SpringTable::of(skin);
        let table = &*table;
        self.stored.clear();
        self.stored.extend(table.anchors.iter().map(|&e| {
            let e = &ellipsoids[e as usize];
            // diag(1/axes) · (the isometry's inverse).
            let inv = e.to_local;
            let r = bevy::math::Mat3A::from_quat(inv.rotation);
            let s = Vec3A::ONE / Vec3A::from(e.axes);
            let m = bevy::math::Mat3A::from_cols(r.x_axis * s, r.y_axis * s, r.z_axis * s);
            Affine3A::from_mat3_translation(m.into(), (inv.translation * s).into())
        }));
        self.stored_anchors.clone_from(&table.anchors);
        let n = skin.len();
        self.carried.resize(n, Vec3A::ZERO);
        let (carried, positions) = (&mut self.carried[..n], &self.positions[..n]);
        // Without this frame's follow offset: re-added next frame.
        match self.offset.get(..n) {
            Some(offset) => {
                for ((c, p), o) in carried.iter_mut().zip(positions).zip(offset) {
                    *c = Vec3A::from(*p) - *o;
                }
            }
            None => {
                for (c, p) in carried.iter_mut().zip(positions) {
                    *c = Vec3A::from(*p);
                }
            }
        }
    }

    /// §3.8's stored state: each point's position at the last
    /// [`Self::store_local`] in its anchor ellipsoid's frame, divided by
    /// its axes (before any store, the virtual anchors). Computed from what
    /// the state carries, which is the same in the animal frame.
    pub fn local(&self, skin: &Skin) -> Vec<Vec3> {
        let n = skin.len();
        if self.carried.len() != n || self.stored.len() != self.stored_anchors.len() {
            return self.initial.clone();
        }
        (0..n)
            .map(|i| {
                let e = skin.ellipsoid.get(i).copied().unwrap_or(0);
                match self.stored_anchors.binary_search(&e) {
                    Ok(k) => self.stored[k].transform_point3a(self.carried[i]).into(),
                    Err(_) => self.initial.get(i).copied().unwrap_or_default(),
                }
            })
            .collect()
    }

    /// Step 7 where the relaxation has not done it: [`Self::compute_normals`]
    /// unless the last [`Self::relax`] left every normal and nothing has
    /// moved the points since (it cannot know of writes to `positions`
    /// after it: call [`Self::compute_normals`] after those).
    ///
    /// A deviation in order only: the SIMD Gauss–Seidel sweep sums each
    /// point's normal from its fan as it steps, with the neighbours as the
    /// sweep has left them, so the neighbours that step after it in that
    /// last sweep (later colours) move by that sweep's small step
    /// afterwards. It saves a pass that gathers every triangle again (a
    /// sixth of a frame); the normals differ from [`Self::compute_normals`]
    /// by a fraction of a degree (tested over a clip).
    pub fn refresh_normals(&mut self, skin: &Skin) {
        if !self.normals_fresh {
            self.compute_normals(skin);
        }
    }

    /// Step 7: area-weighted vertex normals. A vertex whose triangles have
    /// no area keeps its previous normal.
    pub fn compute_normals(&mut self, skin: &Skin) {
        let n = skin.len();
        let table = skin.spring_table();
        let valid = table.fits(skin) && table.triangles_valid && self.normals.len() == n;
        if valid
            && !self.portable
            && table.corners.normals(
                &self.positions[..n.min(self.positions.len())],
                &skin.triangles,
                &mut self.faces,
                &mut self.normals,
            )
        {
            return;
        }
        // Aligned 16-byte lanes: one load a corner instead of three.
        self.work.clear();
        self.work
            .extend(self.positions.iter().map(|&p| Vec3A::from(p)));
        self.acc.clear();
        self.acc.resize(n, Vec3A::ZERO);
        let (acc, positions) = (&mut self.acc[..], &self.work[..]);
        if valid {
            for t in &skin.triangles {
                let [a, b, c] = t.map(|i| i as usize);
                #[expect(
                    unsafe_code,
                    reason = "unchecked indices in the portable normals' loop, checked once per skin"
                )]
                // SAFETY: every index is below `n` (checked once per skin,
                // `triangles_valid`), and both slices hold `n` points.
                unsafe {
                    let pa = *positions.get_unchecked(a);
                    let e =
                        (*positions.get_unchecked(b) - pa).cross(*positions.get_unchecked(c) - pa);
                    *acc.get_unchecked_mut(a) += e;
                    *acc.get_unchecked_mut(b) += e;
                    *acc.get_unchecked_mut(c) += e;
                }
            }
        } else {
            for t in &skin.triangles {
                let [a, b, c] = t.map(|i| i as usize);
                if a.max(b).max(c) >= n {
                    continue;
                }
                let pa = positions[a];
                let e = (positions[b] - pa).cross(positions[c] - pa);
                acc[a] += e;
                acc[b] += e;
                acc[c] += e;
            }
        }
        for (n, acc) in self.normals.iter_mut().zip(acc.iter()) {
            let l2 = acc.length_squared();
            // Normal range only: the estimate of a subnormal is infinite.
            if l2 >= f32::MIN_POSITIVE && l2.is_finite() {
                *n = (*acc * inv_sqrt(l2)).into();
            }
        }
    }

    /// Steps 4–7 for ellipsoids already placed in the present pose.
    pub fn step(
        &mut self,
        skin: &Skin,
        ellipsoids: &[PlacedEllipsoid],
        settings: &RelaxSettings,
    ) -> f32 {
        self.reproject(skin, ellipsoids);
        let r = self.relax(skin, ellipsoids, settings);
        self.store_local(skin, ellipsoids);
        self.mush(skin, settings);
        self.refresh_normals(skin);
        r
    }

    /// Delta Mush on the displayed positions ([`RelaxSettings::mush`]),
    /// after [`Self::store_local`] (the next frame relaxes from the skin as
    /// relaxed). Nothing when `settings.mush` is 0.
    pub fn mush(&mut self, skin: &Skin, settings: &RelaxSettings) {
        // A model's own mesh only: a grown skin is a smooth isosurface.
        if settings.mush == 0 || !skin.is_bound() {
            return;
        }
        if !self
            .mush
            .as_ref()
            .is_some_and(|m| m.fits(skin, settings.mush))
        {
            self.mush = Some(super::mush::DeltaMush::new(skin, settings.mush));
        }
        // Smoothing pulls a bent joint's inner side in again, the floor
        // pushes it out in patches: alternated, the displayed skin is both
        // smooth and held.
        let floor = settings.tissue_floor && !self.floor.is_empty() && !self.motion.is_empty();
        let rounds = if floor { super::mush::FLOOR_ROUNDS } else { 1 };
        for _ in 0..rounds {
            if let Some(m) = &self.mush {
                m.apply(skin, &mut self.positions, &mut self.mush_scratch);
                self.normals_fresh = false;
            }
            if floor {
                self.floored += self.floor.apply(skin, &self.motion, &mut self.positions);
            }
        }
    }

    /// Largest distance of any point from its virtual anchor.
    pub fn max_distance_to_virtual_anchor(&self) -> f32 {
        self.positions
            .iter()
            .zip(&self.virtual_world)
            .map(|(p, v)| (Vec3A::from(*p) - *v).length())
            .fold(0.0, f32::max)
    }

    /// Virtual anchors in the animal frame, as of the last reprojection.
    pub fn virtual_anchors_world(&self) -> &[Vec3A] {
        &self.virtual_world
    }

    /// Number of non-finite coordinates in positions and normals (0 always;
    /// reported by tests and the CLI).
    pub fn nan_count(&self) -> usize {
        self.positions
            .iter()
            .chain(&self.normals)
            .filter(|v| !v.is_finite())
            .count()
    }
}
