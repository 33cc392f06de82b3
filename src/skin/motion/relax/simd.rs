//! One Jacobi sweep of eq. 16–17 eight points at a time (AVX2 and FMA,
//! chosen at run time; every other CPU, ARM and wasm take the portable loop
//! in [`super::Sweep::run`]). A deviation in form only: each point gathers
//! its own springs (so every spring is evaluated from both ends) instead
//! of leaving a reaction at its other end, so eight points share every
//! instruction and nothing is scattered; the step, the virtual anchor and
//! the Chebyshev extrapolation happen in the same pass, while the points
//! are in registers.
//!
//! Per spring `f = max(k − k l_r / l_p, floor) · P` with `1 / l_p` from
//! the hardware's reciprocal square root refined by one Newton step, and
//! the coincident case (`l_p²` below `10⁻¹² l_r²`) replaced by the
//! spring's fixed push along its rest direction, as in the portable loop
//! (which differs only at exactly that length). That case is
//! rare, so a slot blends the pushes in only when one of its lanes has it
//! (a branch, not three loads and three blends on every slot). Padding
//! lanes have `k = 0`: the point itself (`l_p = 0`, never coincident; the
//! NaN made of its factor is dropped by `max` against a finite floor), or,
//! in blocks made with [`Fans`], the point's last neighbour (coincident
//! only where its length² is below the normal range, with no push), so
//! they add a finite nothing.
//!
//! With fans the slots of a point follow its triangles, and the last
//! Gauss–Seidel sweep sums each point's area-weighted normal from the
//! same gathered neighbours ([`Sweep8::normals`]; see
//! [`super::SkinState::refresh_normals`]).

#![expect(
    unsafe_code,
    reason = "AVX2 and FMA intrinsics over raw pointers shared by the sweep's threads; each block says why it holds"
)]

use bevy::math::{Vec3, Vec3A};
use std::ops::Range;
use std::sync::atomic::{AtomicU32, AtomicUsize, Ordering};

use crate::skin::Workers;

/// A spring whose squared length is below this share of its squared rest
/// length has coincident ends (as in the portable loop).
pub(super) const COINCIDENT: f32 = 1e-12;

/// Every point's springs, eight points to a block (sliced ELLPACK): block
/// `b` holds the points at places `8b..8b + 8` (the points in index order,
/// or in a given order), and slot `s` of it the `s`-th spring of each,
/// padded with springs that exert nothing (the point itself, `k` 0).
#[derive(Clone, Debug, Default, PartialEq)]
pub(super) struct Blocks {
    /// Per block, its first slot; one more entry at the end.
    start: Vec<u32>,
    /// Per slot and lane: the spring's other end (as the offset of its x
    /// in floats, `4 j`: one address computation fewer a lane).
    other: Vec<i32>,
    /// Per slot, 24 floats read together: per lane the spring's `k` (of
    /// this end's half-edge), `k l_r / 2` (what the step multiplies), and
    /// the squared length below which its ends are coincident
    /// (`COINCIDENT l_r²`).
    coef: Vec<f32>,
    /// Per slot and lane, per coordinate: the coincident push (1 % of the
    /// rest length along the rest-pose direction from the other end, times
    /// `k`; read only where a lane is coincident).
    push: [Vec<f32>; 3],
    /// The points the springs join (every index is below this).
    points: usize,
    /// The most slots of any block.
    width: usize,
    /// Per place, the point there; empty: point `i` at place `i`.
    lanes: Vec<u32>,
    /// Each point's slots follow its fan of triangles ([`Fans`]), padded
    /// with its last neighbour (`k` 0), so a sweep can sum its normal.
    fans: bool,
    /// With `fans`, per place: all bits set where the point's fan closes
    /// (0 for an open one at a border, and past the last point).
    closed: Vec<u32>,
    /// With an order: per phase its first block, and the block count at
    /// the end ([`Blocks::phases`]).
    phases: Vec<u32>,
}

/// Each point's springs in the order of its fan of triangles: neighbour
/// `u` just before `w` where `(i, u, w)` is a triangle (counter-clockwise,
/// as the skin's), so `Σ (p_u − p_i) × (p_w − p_i)` over consecutive
/// slots is the area-weighted normal [`super::SkinState::compute_normals`]
/// sums from the triangles. `None` when a point's triangles do not make
/// one fan (a non-manifold point, a spring on no triangle).
#[derive(Clone, Debug, Default, PartialEq)]
pub(super) struct Fans {
    /// Per point (over the adjacency's offsets), its half-edges in fan
    /// order.
    order: Vec<u32>,
    /// Per point: the fan closes (its last neighbour's triangle leads back
    /// to the first).
    closed: Vec<bool>,
}

impl Fans {
    /// The fans of the points of `offsets` / `neighbors` (the adjacency's
    /// CSR) under `triangles`.
    pub(super) fn new(offsets: &[u32], neighbors: &[u32], triangles: &[[u32; 3]]) -> Option<Self> {
        let n = offsets.len().checked_sub(1)?;
        if neighbors.len() < offsets[n] as usize {
            return None;
        }
        // Per point its triangles' (u, w), CSR.
        let mut first = vec![0u32; n + 1];
        for &i in triangles.iter().flatten() {
            *first.get_mut(i as usize + 1)? += 1;
        }
        for i in 0..n {
            first[i + 1] += first[i];
        }
        let mut pairs = vec![(0u32, 0u32); first[n] as usize];
        let mut fill = first.clone();
        for &[a, b, c] in triangles {
            for (i, u, w) in [(a, b, c), (b, c, a), (c, a, b)] {
                pairs[fill[i as usize] as usize] = (u, w);
                fill[i as usize] += 1;
            }
        }
        let mut fans = Self {
            order: Vec::with_capacity(offsets[n] as usize),
            closed: Vec::with_capacity(n),
        };
        for i in 0..n {
            let (h0, h1) = (offsets[i] as usize, offsets[i + 1] as usize);
            let nb = &neighbors[h0..h1];
            let p = &pairs[first[i] as usize..first[i + 1] as usize];
            let at = |u: u32| nb.iter().position(|&v| v == u);
            // Where each neighbour leads (at most one) and whether one
            // leads to it (at most one).
            let mut next = vec![usize::MAX; nb.len()];
            let mut led = vec![false; nb.len()];
            for &(u, w) in p {
                let (u, w) = (at(u)?, at(w)?);
                if next[u] != usize::MAX || led[w] || u == w {
                    return None;
                }
                next[u] = w;
                led[w] = true;
            }
            let closed = !nb.is_empty() && p.len() == nb.len();
            if !closed && p.len() + 1 != nb.len() && !nb.is_empty() {
                return None;
            }
            // A chain starts where nothing leads; a cycle anywhere.
            let mut k = if closed {
                0
            } else {
                led.iter().position(|&l| !l).unwrap_or(0)
            };
            let mut seen = vec![false; nb.len()];
            for _ in 0..nb.len() {
                if k == usize::MAX || seen[k] {
                    return None;
                }
                seen[k] = true;
                fans.order.push((h0 + k) as u32);
                k = next[k];
            }
            // Each once, a cycle back where it began, a chain to its end.
            if (closed && k != 0) || (!closed && k != usize::MAX && !nb.is_empty()) {
                return None;
            }
            fans.closed.push(closed);
        }
        Some(fans)
    }
}

/// One sweep's inputs and outputs. `ksum` and `anchor_k` are per place
/// (the blocks' order); everything else per point.
pub(super) struct Sweep8<'a> {
    /// The iterate read; with `next` `None` (Gauss–Seidel) also the one
    /// written, a block of eight at a time, each block reading the
    /// positions as the blocks before it left them.
    pub positions: &'a mut [Vec3A],
    pub virtual_world: &'a [Vec3A],
    /// Per point, `1 / Σk` (or 1 for the literal sum) and the virtual
    /// anchor's `k`.
    pub ksum: &'a [f32],
    pub anchor_k: &'a [f32],
    /// The plain Jacobi iterate (`None`: written over `positions`).
    pub next: Option<&'a mut [Vec3A]>,
    /// Each step times this (successive over-relaxation; 1 is none).
    pub gain: f32,
    /// Chebyshev: the iterate before, overwritten with
    /// `ω (next − older) + older`.
    pub mix: Option<(&'a mut [Vec3A], f32)>,
    /// On the last iteration: the squared step below which a point settles.
    pub settle: Option<(&'a mut [bool], f32)>,
    /// The least factor `1 − l_r / l_p`: 0 (compressed springs push
    /// nothing) or −∞ (they push), the two that hold the same of `k` times
    /// it for any `k ≥ 0`.
    pub floor: f32,
    /// Sleeping skin: per point its springs to the nearest point that
    /// moved, and the iterations. Only points within that many springs
    /// relax; the others keep their position (a step of nothing), and a
    /// block with none of them skips its springs.
    pub awake: Option<(&'a [u32], u32)>,
    /// Per point, the area-weighted normal of its fan as it steps (its new
    /// position, its neighbours as the sweep has left them), for blocks
    /// made with fans and no sleeping skin. A point whose fan has no area
    /// keeps its normal.
    pub normals: Option<&'a mut [Vec3]>,
}

/// A [`Sweep8`] as pointers, for the kernels: made only from a sweep that
/// fits the blocks ([`Blocks::fits`]), while its borrows are held, so that
/// blocks of one phase can step on several threads at once
/// ([`Blocks::sweeps_on`]).
#[derive(Clone, Copy)]
struct Raw {
    positions: *mut Vec3A,
    virtual_world: *const Vec3A,
    ksum: *const f32,
    anchor_k: *const f32,
    next: Option<*mut Vec3A>,
    gain: f32,
    mix: Option<(*mut Vec3A, f32)>,
    settle: Option<(*mut bool, f32)>,
    floor: f32,
    awake: Option<(*const u32, u32)>,
    normals: Option<*mut Vec3>,
}

// SAFETY: a `Raw` is shared only by `Blocks::sweeps_on`, whose threads
// step blocks of one phase at a time: no block of a phase reads or writes
// a point another block of it writes (`Blocks::phases`), and a phase
// starts only after the one before it has ended (acquire / release).
unsafe impl Send for Raw {}
// SAFETY: as for `Send`.
unsafe impl Sync for Raw {}

impl Raw {
    fn of(s: &mut Sweep8) -> Self {
        Self {
            positions: s.positions.as_mut_ptr(),
            virtual_world: s.virtual_world.as_ptr(),
            ksum: s.ksum.as_ptr(),
            anchor_k: s.anchor_k.as_ptr(),
            next: s.next.as_mut().map(|n| n.as_mut_ptr()),
            gain: s.gain,
            mix: s.mix.as_mut().map(|(m, w)| (m.as_mut_ptr(), *w)),
            settle: s.settle.as_mut().map(|(m, t)| (m.as_mut_ptr(), *t)),
            floor: s.floor,
            awake: s.awake.map(|(r, k)| (r.as_ptr(), k)),
            normals: s.normals.as_mut().map(|n| n.as_mut_ptr()),
        }
    }
}

/// Blocks a thread of [`Blocks::sweeps_on`] takes at a time (of eight
/// points each): about 3 µs of work, so a thread that finishes its share
/// of a phase early waits little for the other.
const CHUNK: usize = 32;

impl Blocks {
    /// The blocks of a skin's springs: per point `i`, its half-edges
    /// `range(i)` to `other[h]` with `k[h]` and `rest[h]`; the points at
    /// their places in `order` (a permutation of the points; `None`: in
    /// index order); with `fans` (made for the same adjacency), each
    /// point's slots in its fan's order.
    pub(super) fn new(
        offsets: &[u32],
        other: &[u32],
        k: &[f32],
        rest: &[f32],
        rest_positions: &[Vec3],
        order: Option<&[u32]>,
        fans: Option<&Fans>,
    ) -> Self {
        let n = rest_positions.len();
        let mut b = Self {
            points: n,
            ..Default::default()
        };
        if offsets.len() != n + 1
            || other.len() < offsets[n] as usize
            || order.is_some_and(|o| o.len() != n || o.iter().any(|&i| i as usize >= n))
        {
            return b;
        }
        b.lanes = order.map(<[u32]>::to_vec).unwrap_or_default();
        let at = |place: usize| order.map_or(place, |o| o[place] as usize);
        // Fans only where every spring is one (none to a point past `n`).
        let fans = fans.filter(|f| {
            f.closed.len() == n
                && f.order.len() == offsets[n] as usize
                && other[..offsets[n] as usize]
                    .iter()
                    .all(|&j| (j as usize) < n)
        });
        b.fans = fans.is_some();
        // The half-edge in slot `slot` of point `i`, and its last.
        let half_edge = |i: usize, slot: u32| {
            let h = offsets[i] + slot;
            fans.map_or(h, |f| f.order.get(h as usize).copied().unwrap_or(h))
        };
        let blocks = n.div_ceil(8);
        b.start.push(0);
        for block in 0..blocks {
            let lanes = block * 8..(block * 8 + 8).min(n);
            let width = lanes
                .clone()
                .map(|r| offsets[at(r) + 1] - offsets[at(r)])
                .max()
                .unwrap_or(0);
            for slot in 0..width {
                let mut coef = [0.0f32; 24];
                for lane in 0..8 {
                    let i = at((block * 8 + lane).min(n - 1));
                    let here = lanes.contains(&(block * 8 + lane));
                    let h = half_edge(i, slot);
                    let real = here
                        && offsets[i] + slot < offsets[i + 1]
                        && (other[h as usize] as usize) < n;
                    let (j, kk, r) = if real {
                        let h = h as usize;
                        (other[h] as usize, k[h], rest[h])
                    } else if b.fans && here && offsets[i + 1] > offsets[i] {
                        // The fan's last neighbour again: its triangle
                        // with itself has no area.
                        let last = half_edge(i, offsets[i + 1] - offsets[i] - 1);
                        (other[last as usize] as usize, 0.0, 0.0)
                    } else {
                        (i, 0.0, 0.0)
                    };
                    let push = if real && r > 0.0 {
                        (rest_positions[i] - rest_positions[j]).normalize_or(Vec3::X) * (0.01 * r)
                    } else {
                        Vec3::ZERO
                    };
                    b.other.push(4 * j as i32);
                    coef[lane] = kk;
                    coef[8 + lane] = 0.5 * kk * r;
                    // A fan's padding (another point, k 0) counts as
                    // coincident where its length² is 0 or subnormal: its
                    // push is 0 where the floor −∞ times a length that
                    // small need not be.
                    coef[16 + lane] = if !real && j != i {
                        f32::MIN_POSITIVE
                    } else {
                        r * r * COINCIDENT
                    };
                    for (c, v) in b.push.iter_mut().zip((kk * push).to_array()) {
                        c.push(v);
                    }
                }
                b.coef.extend_from_slice(&coef);
            }
            b.start.push(b.start[block] + width);
            b.width = b.width.max(width as usize);
        }
        if let Some(f) = fans {
            b.closed = (0..blocks * 8)
                .map(|place| {
                    let closed = place < n && f.closed[at(place)];
                    if closed { u32::MAX } else { 0 }
                })
                .collect();
        }
        if order.is_some() {
            b.phases = b.phases();
        }
        b
    }

    /// Runs of consecutive blocks none of which reads or writes a point
    /// another of the run writes, so that a run's blocks step to the same
    /// result in any order or at once as one after another (a greedy
    /// colouring's order gives a few runs a colour): per run its first
    /// block, and the block count at the end.
    fn phases(&self) -> Vec<u32> {
        let n = self.points;
        let blocks = n.div_ceil(8);
        // Per point, the run whose block writes it and the last run a
        // block read it in (not its own block).
        let (mut written, mut read) = (vec![u32::MAX; n], vec![u32::MAX; n]);
        let mut phases = vec![0];
        let mut run = 0u32;
        for block in 0..blocks {
            let own = self.own(block);
            let own = &own[..(n - block * 8).min(8)];
            let slots = self.start[block] as usize * 8..self.start[block + 1] as usize * 8;
            let reads = || {
                slots
                    .clone()
                    .map(|o| self.other[o] as usize / 4)
                    .filter(|j| !own.contains(j))
            };
            if own.iter().any(|&i| read[i] == run) || reads().any(|j| written[j] == run) {
                run += 1;
                phases.push(block as u32);
            }
            for &i in own {
                written[i] = run;
            }
            for j in reads() {
                read[j] = run;
            }
        }
        phases.push(blocks as u32);
        phases
    }

    /// How many runs of independent blocks a sweep in place steps through
    /// ([`Self::phases`]; 0 for blocks in index order).
    #[cfg(test)]
    pub(super) fn phase_count(&self) -> usize {
        self.phases.len().saturating_sub(1)
    }

    /// Each phase's blocks, first and end.
    #[cfg(test)]
    pub(super) fn phase_ranges(&self) -> Vec<(usize, usize)> {
        let p = &self.phases;
        p.windows(2)
            .map(|w| (w[0] as usize, w[1] as usize))
            .collect()
    }

    /// The points block `block` steps (writes).
    #[cfg(test)]
    pub(super) fn points_of(&self, block: usize) -> Vec<usize> {
        let valid = (self.points - block * 8).min(8);
        self.own(block)[..valid].to_vec()
    }

    /// Every point block `block` reads: its own and its springs' other
    /// ends.
    #[cfg(test)]
    pub(super) fn reads_of(&self, block: usize) -> Vec<usize> {
        let slots = self.start[block] as usize * 8..self.start[block + 1] as usize * 8;
        let mut r = self.points_of(block);
        r.extend(slots.map(|o| self.other[o] as usize / 4));
        r
    }

    /// How many slots the blocks hold (eight springs each, padding
    /// included).
    #[cfg(test)]
    pub(super) fn slots(&self) -> usize {
        self.start.last().map_or(0, |&s| s as usize)
    }

    /// Whether each point's slots follow its fan (a sweep can leave the
    /// normals, [`Sweep8::normals`]).
    pub(super) fn has_fans(&self) -> bool {
        self.fans
    }

    /// Whether every slice of `s` holds the points the blocks were made
    /// for.
    fn fits(&self, s: &Sweep8) -> bool {
        let n = self.points;
        s.positions.len() == n
            && s.virtual_world.len() >= n
            && s.ksum.len() >= n
            && s.anchor_k.len() >= n
            && s.next.as_ref().is_none_or(|m| m.len() >= n)
            && s.mix.as_ref().is_none_or(|(m, _)| m.len() >= n)
            && s.settle.as_ref().is_none_or(|(m, _)| m.len() >= n)
            && s.awake.as_ref().is_none_or(|(r, _)| r.len() >= n)
            && s.normals.as_ref().is_none_or(|m| {
                m.len() >= n && self.fans && self.closed.len() == n.div_ceil(8) * 8
            })
            && (s.normals.is_none() || s.awake.is_none())
            && self.start.len() == n.div_ceil(8) + 1
            // The Chebyshev mix is of the Jacobi sweep only.
            && (self.lanes.is_empty() || s.mix.is_none())
    }

    /// The point at each place of block `block` (the last one repeated
    /// past the end).
    #[inline(always)]
    fn own(&self, block: usize) -> [usize; 8] {
        let i0 = block * 8;
        let end = (i0 + 8).min(self.points);
        if self.lanes.is_empty() {
            return std::array::from_fn(|k| (i0 + k).min(end - 1));
        }
        let l = &self.lanes[i0..end];
        std::array::from_fn(|k| l[k.min(l.len() - 1)] as usize)
    }

    /// Runs the sweep and returns its summed squared steps, when this CPU
    /// has AVX2 and FMA; `None` (nothing written) otherwise.
    pub(super) fn sweep(&self, s: &mut Sweep8) -> Option<f32> {
        if !self.fits(s) || self.points == 0 {
            return None;
        }
        #[cfg(target_arch = "x86_64")]
        if available() {
            // SAFETY: AVX2 and FMA were detected; every slice holds the
            // points the blocks were made for (above), and every index in
            // the blocks is below that count.
            return Some(unsafe { avx2(self, &Raw::of(s), 0..self.points.div_ceil(8)) });
        }
        None
    }

    /// The same sweep one point at a time (every CPU; what the SIMD path
    /// is tested against): the summed squared steps, 0 with nothing
    /// written if `s` does not fit the blocks. Each block's eight points
    /// read the positions as they were when the block began, as in the
    /// SIMD path, so both write the same iterate in place too.
    pub(super) fn sweep_portable(&self, s: &mut Sweep8) -> f32 {
        if !self.fits(s) {
            return 0.0;
        }
        // SAFETY: `s` fits the blocks, and its borrows are held here.
        unsafe { portable(self, &Raw::of(s), 0..self.points.div_ceil(8)) }
    }
}

impl Blocks {
    /// `sweeps` sweeps in place, each phase's blocks ([`Self::phases`])
    /// shared out among `workers` [`CHUNK`] blocks at a time: per sweep its
    /// summed squared steps. `s.settle` and `s.normals` are for the last
    /// sweep only; `s` must step in place (no `next`, no `mix`). The
    /// positions, normals and settled points are bit for bit those of the
    /// same sweeps one after another ([`Self::sweep`], or
    /// [`Self::sweep_portable`] with `simd` off or without AVX2 and FMA);
    /// the sums may differ in their last bits (added in another order).
    /// `None`, nothing written, where `s` does not fit.
    pub(super) fn sweeps_on(
        &self,
        s: &mut Sweep8,
        sweeps: u32,
        simd: bool,
        workers: &dyn Workers,
    ) -> Option<Vec<f32>> {
        if !self.fits(s) || s.next.is_some() || s.mix.is_some() || self.phases.len() < 2 {
            return None;
        }
        let last = Raw::of(s);
        let before = Raw {
            settle: None,
            normals: None,
            ..last
        };
        #[cfg(target_arch = "x86_64")]
        let fast = simd && available();
        #[cfg(not(target_arch = "x86_64"))]
        let fast = {
            let _ = simd;
            false
        };
        // Per item: its sweep, its blocks, and the first item of its
        // phase (everything before it must have ended).
        let mut items: Vec<(u32, Range<usize>, usize)> = Vec::new();
        for sweep in 0..sweeps {
            for run in self.phases.windows(2) {
                let first = items.len();
                let (mut at, end) = (run[0] as usize, run[1] as usize);
                while at < end {
                    let to = (at + CHUNK).min(end);
                    items.push((sweep, at..to, first));
                    at = to;
                }
            }
        }
        let sums: Vec<AtomicU32> = items.iter().map(|_| AtomicU32::new(0)).collect();
        let (taken, done) = (AtomicUsize::new(0), AtomicUsize::new(0));
        let job = || {
            loop {
                let k = taken.fetch_add(1, Ordering::Relaxed);
                let Some((sweep, blocks, first)) = items.get(k) else {
                    break;
                };
                // Items end in order of phase (one of a later phase waits
                // for this count first), so the count reaches `first` only
                // once every item before this phase has ended; acquire:
                // their writes are seen.
                let mut spins = 0u32;
                while done.load(Ordering::Acquire) < *first {
                    spins += 1;
                    if spins < 1 << 10 {
                        std::hint::spin_loop();
                    } else {
                        std::thread::yield_now();
                    }
                }
                let r = if sweep + 1 == sweeps { &last } else { &before };
                // SAFETY: `s` fits the blocks (above) and its borrows are
                // held until this function returns, after every item has
                // ended; no other block of the phase reads or writes what
                // these write.
                let sq = unsafe { kernel(self, r, blocks.clone(), fast) };
                sums[k].store(sq.to_bits(), Ordering::Relaxed);
                done.fetch_add(1, Ordering::Release);
            }
        };
        workers.run(&job);
        // Whatever no run took (a `Workers` that never ran the job), then
        // every item ended before the borrows are given back.
        job();
        while done.load(Ordering::Acquire) < items.len() {
            std::thread::yield_now();
        }
        let mut out = vec![0.0; sweeps as usize];
        for ((sweep, _, _), sq) in items.iter().zip(&sums) {
            out[*sweep as usize] += f32::from_bits(sq.load(Ordering::Relaxed));
        }
        Some(out)
    }
}

/// Whether this CPU runs the AVX2 and FMA kernels (detected at run time;
/// never on other architectures).
#[cfg_attr(
    not(any(target_arch = "x86_64", test)),
    expect(dead_code, reason = "the kernels are x86_64's only")
)]
pub(crate) fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    return std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma");
    #[cfg(not(target_arch = "x86_64"))]
    false
}

#[cfg(test)]
thread_local! {
    /// Runs of the AVX2 sweep on this thread (tests: that the fast path
    /// was taken, not the portable loop twice).
    pub(super) static AVX2_SWEEPS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// [`sweep_avx2`] (with `fast`) or [`portable`] over `blocks`.
///
/// # Safety
/// As [`portable`]; with `fast`, AVX2 and FMA must be available.
unsafe fn kernel(b: &Blocks, s: &Raw, blocks: Range<usize>, fast: bool) -> f32 {
    #[cfg(target_arch = "x86_64")]
    if fast {
        // SAFETY: the caller's.
        return unsafe { avx2(b, s, blocks) };
    }
    let _ = fast;
    // SAFETY: the caller's.
    unsafe { portable(b, s, blocks) }
}

/// [`sweep_avx2`] over `blocks`, leaving the normals where `s` asks for
/// them.
///
/// # Safety
/// As [`portable`], and AVX2 and FMA must be available.
#[cfg(target_arch = "x86_64")]
unsafe fn avx2(b: &Blocks, s: &Raw, blocks: Range<usize>) -> f32 {
    #[cfg(test)]
    AVX2_SWEEPS.with(|c| c.set(c.get() + 1));
    // SAFETY: the caller's.
    unsafe {
        if s.normals.is_some() {
            sweep_avx2::<true>(b, s, blocks)
        } else {
            sweep_avx2::<false>(b, s, blocks)
        }
    }
}

/// [`Blocks::sweep_portable`] over blocks `blocks`.
///
/// # Safety
/// `s` must fit `b` ([`Blocks::fits`]) and nothing else may touch what
/// these blocks write or read while they run ([`Blocks::phases`]).
unsafe fn portable(b: &Blocks, s: &Raw, blocks: Range<usize>) -> f32 {
    let n = b.points;
    let mut sq = 0.0;
    let mut new = [Vec3A::ZERO; 8];
    // SAFETY: (the whole loop) every index is below `n`, and every per-point
    // or per-place pointer is valid for `n` (the caller's).
    unsafe {
        let at = |i: usize| *s.positions.add(i);
        for block in blocks {
            let lanes = block * 8..(block * 8 + 8).min(n);
            let own = b.own(block);
            for place in lanes.clone() {
                let lane = place % 8;
                let i = own[lane];
                let p = at(i);
                new[lane] = p;
                if s.awake.is_some_and(|(reach, k)| *reach.add(i) > k) {
                    continue;
                }
                let mut sum = Vec3A::ZERO;
                // The fan's normal: its sum, first and last `d`.
                let (mut fan, mut first, mut last) = (Vec3A::ZERO, Vec3A::ZERO, Vec3A::ZERO);
                let s0 = b.start[block] as usize;
                for slot in s0..b.start[block + 1] as usize {
                    let o = slot * 8 + lane;
                    let c = &b.coef[slot * 24..slot * 24 + 24];
                    // (k, k l_r, the coincident length²).
                    let (k, k_rest, near) = (c[lane], 2.0 * c[8 + lane], c[16 + lane]);
                    let d = at(b.other[o] as usize / 4) - p;
                    if s.normals.is_some() {
                        fan += last.cross(d);
                        if slot == s0 {
                            first = d;
                        }
                        last = d;
                    }
                    if k == 0.0 {
                        continue; // padding (or a spring that pulls nothing)
                    }
                    let lp2 = d.length_squared();
                    sum += if lp2 < near {
                        Vec3A::new(b.push[0][o], b.push[1][o], b.push[2][o])
                    } else if lp2 > 0.0 {
                        (k - k_rest / lp2.sqrt()).max(s.floor) * d
                    } else {
                        Vec3A::ZERO
                    };
                }
                // Virtual anchor: l_r = 0, so Dp = k P.
                sum += *s.anchor_k.add(place) * (*s.virtual_world.add(i) - p);
                let step = sum * (*s.ksum.add(place) * s.gain);
                let step = if step.is_finite() { step } else { Vec3A::ZERO };
                let moved = step.length_squared();
                sq += moved;
                new[lane] = p + step; // eq. 17
                if let Some(normals) = s.normals {
                    // As the SIMD path: a closed fan's last triangle, an
                    // open one's sum about the new position.
                    fan += if b.closed[place] != 0 {
                        last.cross(first)
                    } else {
                        step.cross(first - last)
                    };
                    let l2 = fan.length_squared();
                    if l2 >= f32::MIN_POSITIVE && l2.is_finite() {
                        *normals.add(i) = (fan * super::inv_sqrt(l2)).into();
                    }
                }
                if let Some((settled, settle)) = s.settle {
                    *settled.add(i) = moved <= settle;
                }
            }
            for place in lanes {
                let i = own[place % 8];
                let q = new[place % 8];
                if let Some((older, w)) = s.mix {
                    let o = older.add(i);
                    *o = w * (q - *o) + *o;
                }
                *s.next.unwrap_or(s.positions).add(i) = q;
            }
        }
    }
    sq
}

/// One sweep of `blocks` eight points at a time (with `NORMALS`, the
/// normals of the points it steps too).
///
/// # Safety
/// As [`portable`], and AVX2 and FMA must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn sweep_avx2<const NORMALS: bool>(b: &Blocks, s: &Raw, blocks: Range<usize>) -> f32 {
    use std::arch::x86_64::*;
    let n = b.points;
    // Vec3A is four f32 lanes (x, y, z, padding): point i's x is float 4i.
    // (One pointer for reading and, in place, writing.)
    let here = s.positions;
    let base = here as *const f32;
    let dst: *mut Vec3A = s.next.unwrap_or(here);
    let vbase = s.virtual_world as *const f32;
    // Finite: `max` gives it for the NaN of padding lanes (l_p = 0, the
    // lane's own point), times their P = 0 it must be 0. (The wrinkles'
    // floor, −∞, never binds: a spring shorter than 10⁻⁶ l_r is
    // coincident, so its k (1 − l_r / l_p) is above −10⁶ k.)
    let floor = _mm256_set1_ps(s.floor.max(-1e30));
    let (one, three) = (_mm256_set1_ps(1.0), _mm256_set1_ps(3.0));
    let gain = _mm256_set1_ps(s.gain);
    let zero = _mm256_setzero_ps();
    let (omega, mixing) = match s.mix {
        Some((_, w)) => (_mm256_set1_ps(w), w != 1.0),
        None => (one, false),
    };
    let mut total = zero;
    let iterations = _mm256_set1_epi32(s.awake.map_or(0, |(_, k)| k.min(i32::MAX as u32) as i32));
    // With NORMALS, a block's `d` per slot (x, y, z).
    let mut fan = vec![zero; if NORMALS { 3 * b.width } else { 0 }];
    for block in blocks {
        let i0 = block * 8;
        let full = i0 + 8 <= n;
        // In index order, the block's points are contiguous.
        let contiguous = b.lanes.is_empty() && full;
        let valid = n.min(i0 + 8) - i0;
        // The block's own points (the last repeated past the end).
        let own = b.own(block);
        // Lanes that relax (all but sleeping ones; lanes past the end step
        // by nothing anyway).
        let awake = match s.awake {
            None => _mm256_castsi256_ps(_mm256_set1_epi32(-1)),
            Some((reach, _)) => {
                let mut r = [u32::MAX; 8];
                for (r, &i) in r.iter_mut().zip(&own[..valid]) {
                    // SAFETY: `i` is below `n`, and `reach` holds `n`.
                    *r = unsafe { *reach.add(i) };
                }
                // SAFETY: eight u32s. (Signed compare: a reach is a few
                // springs or `sleep::FAR`, u32::MAX like the padding,
                // which reads as −1 and is caught below.)
                let r = unsafe { _mm256_loadu_si256(r.as_ptr() as *const __m256i) };
                let far = _mm256_or_si256(
                    _mm256_cmpgt_epi32(r, iterations),
                    _mm256_cmpgt_epi32(_mm256_setzero_si256(), r),
                );
                _mm256_castsi256_ps(_mm256_xor_si256(far, _mm256_set1_epi32(-1)))
            }
        };
        let any_awake = _mm256_movemask_ps(awake) != 0;
        // SAFETY: (the whole block) every gathered index is below `n` (the
        // lane indices are clamped to the last point, the blocks' indices
        // were made so), the per-slot arrays hold `8 · start[last]` floats,
        // and the per-point arrays at least `n` (checked by the caller).
        unsafe {
            let (px, py, pz) = load8(base, &own);
            let (mut sx, mut sy, mut sz) = (zero, zero, zero);
            let slots = if any_awake {
                b.start[block] as usize..b.start[block + 1] as usize
            } else {
                0..0
            };
            let s0 = slots.start;
            let width = slots.len();
            for slot in slots {
                let o = slot * 8;
                let (nx, ny, nz) = load8_at(base, b.other.as_ptr().add(o));
                let dx = _mm256_sub_ps(nx, px);
                let dy = _mm256_sub_ps(ny, py);
                let dz = _mm256_sub_ps(nz, pz);
                if NORMALS {
                    // Kept for the fan's normal below (summed there: in
                    // this loop its sums would not fit the registers).
                    let d = fan.as_mut_ptr().add(3 * (slot - s0));
                    *d = dx;
                    *d.add(1) = dy;
                    *d.add(2) = dz;
                }
                let lp2 = _mm256_fmadd_ps(dx, dx, _mm256_fmadd_ps(dy, dy, _mm256_mul_ps(dz, dz)));
                let coef = b.coef.as_ptr().add(slot * 24);
                // eq. 16: k (1 − l_r / l_p) = k − k l_r / l_p, with 1 / l_p
                // the estimate y refined by one Newton step,
                // y (3 − l_p² y²) / 2, so k l_r / l_p = (k l_r / 2) y (3 − l_p² y²).
                let y = _mm256_rsqrt_ps(lp2);
                let newton = _mm256_fnmadd_ps(lp2, _mm256_mul_ps(y, y), three);
                let scaled = _mm256_mul_ps(_mm256_loadu_ps(coef.add(8)), y);
                // At least `floor` (0 or −∞: with k ≥ 0 the same as the
                // factor's floor); a NaN (l_p = 0) gives `floor` (`max`
                // returns its second operand for a NaN).
                let kc = _mm256_max_ps(
                    _mm256_fnmadd_ps(scaled, newton, _mm256_loadu_ps(coef)),
                    floor,
                );
                // Strictly below: padding (0 < 0) never is.
                let coincident = _mm256_cmp_ps::<_CMP_LT_OQ>(lp2, _mm256_loadu_ps(coef.add(16)));
                if _mm256_movemask_ps(coincident) == 0 {
                    sx = _mm256_fmadd_ps(kc, dx, sx);
                    sy = _mm256_fmadd_ps(kc, dy, sy);
                    sz = _mm256_fmadd_ps(kc, dz, sz);
                } else {
                    let push = |c: usize| _mm256_loadu_ps(b.push[c].as_ptr().add(o));
                    let blend = |d, c| _mm256_blendv_ps(_mm256_mul_ps(kc, d), push(c), coincident);
                    sx = _mm256_add_ps(sx, blend(dx, 0));
                    sy = _mm256_add_ps(sy, blend(dy, 1));
                    sz = _mm256_add_ps(sz, blend(dz, 2));
                }
            }
            let per_place = |v: *const f32| {
                if full {
                    _mm256_loadu_ps(v.add(i0))
                } else {
                    let mut t = [0.0f32; 8];
                    std::ptr::copy_nonoverlapping(v.add(i0), t.as_mut_ptr(), n - i0);
                    _mm256_loadu_ps(t.as_ptr())
                }
            };
            // Virtual anchor: l_r = 0, so Dp = k P.
            let ka = per_place(s.anchor_k);
            let (vx, vy, vz) = load8(vbase, &own);
            sx = _mm256_fmadd_ps(ka, _mm256_sub_ps(vx, px), sx);
            sy = _mm256_fmadd_ps(ka, _mm256_sub_ps(vy, py), sy);
            sz = _mm256_fmadd_ps(ka, _mm256_sub_ps(vz, pz), sz);
            let inv = _mm256_mul_ps(per_place(s.ksum), gain);
            let (mut tx, mut ty, mut tz) = (
                _mm256_mul_ps(sx, inv),
                _mm256_mul_ps(sy, inv),
                _mm256_mul_ps(sz, inv),
            );
            // A step that is not finite is no step (x · 0 = 0 only for
            // finite x).
            let finite = _mm256_and_ps(
                _mm256_and_ps(
                    _mm256_cmp_ps::<_CMP_EQ_OQ>(_mm256_mul_ps(tx, zero), zero),
                    _mm256_cmp_ps::<_CMP_EQ_OQ>(_mm256_mul_ps(ty, zero), zero),
                ),
                _mm256_cmp_ps::<_CMP_EQ_OQ>(_mm256_mul_ps(tz, zero), zero),
            );
            let keep = _mm256_and_ps(finite, awake);
            tx = _mm256_and_ps(tx, keep);
            ty = _mm256_and_ps(ty, keep);
            tz = _mm256_and_ps(tz, keep);
            let moved = _mm256_fmadd_ps(tx, tx, _mm256_fmadd_ps(ty, ty, _mm256_mul_ps(tz, tz)));
            // Lanes past the last point step by nothing (k 0): no mask.
            total = _mm256_add_ps(total, moved);
            // eq. 17.
            let (qx, qy, qz) = (
                _mm256_add_ps(px, tx),
                _mm256_add_ps(py, ty),
                _mm256_add_ps(pz, tz),
            );
            let put = |dst: *mut Vec3A, x, y, z| {
                if contiguous {
                    store_vec3a(dst.add(i0) as *mut f32, x, y, z);
                } else {
                    scatter_vec3a(dst, &own, valid, x, y, z);
                }
            };
            if let Some((older, _)) = s.mix {
                if mixing {
                    // q_{k+1} = ω (Jacobi(q_k) − q_{k−1}) + q_{k−1}.
                    let (ox, oy, oz) = load8(older as *const f32, &own);
                    put(
                        older,
                        _mm256_fmadd_ps(omega, _mm256_sub_ps(qx, ox), ox),
                        _mm256_fmadd_ps(omega, _mm256_sub_ps(qy, oy), oy),
                        _mm256_fmadd_ps(omega, _mm256_sub_ps(qz, oz), oz),
                    );
                } else {
                    // ω = 1: the plain iterate itself.
                    put(older, qx, qy, qz);
                }
            }
            // After every read of this block's points (in place, the next
            // block reads what this one wrote).
            put(dst, qx, qy, qz);
            if NORMALS
                && width > 0
                && let Some(normals) = s.normals
            {
                // The fan's `Σ d_u × d_w` over consecutive slots (padding
                // repeats the last: no area).
                let d = |k: usize| {
                    let d = fan.as_ptr().add(3 * k);
                    (*d, *d.add(1), *d.add(2))
                };
                let (mut ax, mut ay, mut az) = (zero, zero, zero);
                let (mut ux, mut uy, mut uz) = d(0);
                let (fx, fy, fz) = (ux, uy, uz);
                for k in 1..width {
                    let (dx, dy, dz) = d(k);
                    // (Each cross apart, then one add: the sums' chains
                    // stay one add long a slot.)
                    let (cx, cy, cz) = cross(ux, uy, uz, dx, dy, dz);
                    ax = _mm256_add_ps(ax, cx);
                    ay = _mm256_add_ps(ay, cy);
                    az = _mm256_add_ps(az, cz);
                    (ux, uy, uz) = (dx, dy, dz);
                }
                // A closed fan's last triangle, (i, last, first); an open
                // one's sum taken about q = p + t instead of p adds
                // t × (d_first − d_last) (the closed one's cancels).
                let closed = _mm256_loadu_ps(b.closed.as_ptr().add(i0) as *const f32);
                let (ex, ey, ez) = (
                    _mm256_sub_ps(fx, ux),
                    _mm256_sub_ps(fy, uy),
                    _mm256_sub_ps(fz, uz),
                );
                let pick = |c, o| _mm256_blendv_ps(o, c, closed);
                let (cx, cy, cz) = cross(ux, uy, uz, fx, fy, fz);
                let (ox, oy, oz) = cross(tx, ty, tz, ex, ey, ez);
                let (x, y, z) = (
                    _mm256_add_ps(ax, pick(cx, ox)),
                    _mm256_add_ps(ay, pick(cy, oy)),
                    _mm256_add_ps(az, pick(cz, oz)),
                );
                let (t, ok) = unit(x, y, z);
                for (k, &i) in own[..valid].iter().enumerate() {
                    if ok & (1 << k) != 0 {
                        *normals.add(i) = Vec3::from(t[k]);
                    }
                }
            }
            if let Some((settled, settle)) = s.settle {
                let still =
                    _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(moved, _mm256_set1_ps(settle)));
                // Only points that relaxed settle (or not).
                let relaxed = _mm256_movemask_ps(awake);
                for (l, &i) in own[..valid].iter().enumerate() {
                    if relaxed & (1 << l) != 0 {
                        *settled.add(i) = still & (1 << l) != 0;
                    }
                }
            }
        }
    }
    let mut lanes = [0.0f32; 8];
    // SAFETY: eight floats.
    unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), total) };
    lanes.iter().sum()
}

/// The `Vec3A`s at `base` (four floats each) with indices `at`, as (x, y,
/// z) lanes: eight 16-byte loads and a transpose, cheaper than three
/// gathers of eight.
///
/// # Safety
/// AVX must be available and every `base + 4 · at[l]` valid for 4 floats.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn load8(
    base: *const f32,
    at: &[usize; 8],
) -> (
    std::arch::x86_64::__m256,
    std::arch::x86_64::__m256,
    std::arch::x86_64::__m256,
) {
    let offsets: [i32; 8] = std::array::from_fn(|l| 4 * at[l] as i32);
    // SAFETY: the caller's, in float offsets.
    unsafe { load8_at(base, offsets.as_ptr()) }
}

/// The `Vec3A`s at float offsets `at[0..8]` from `base`, as (x, y, z)
/// lanes (as [`load8`]).
///
/// # Safety
/// AVX must be available, `at` valid for 8 `i32`s, and every
/// `base + at[l]` valid for 4 floats.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn load8_at(
    base: *const f32,
    at: *const i32,
) -> (
    std::arch::x86_64::__m256,
    std::arch::x86_64::__m256,
    std::arch::x86_64::__m256,
) {
    use std::arch::x86_64::*;
    // SAFETY: the caller's.
    unsafe {
        let row = |l: usize| _mm_loadu_ps(base.add(*at.add(l) as usize));
        transpose(
            row(0),
            row(1),
            row(2),
            row(3),
            row(4),
            row(5),
            row(6),
            row(7),
        )
    }
}

/// Eight (x, y, z, _) rows as (x, y, z) lanes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
#[expect(
    clippy::too_many_arguments,
    reason = "the kernel's pointers and lane masks, kept in registers"
)]
fn transpose(
    r0: std::arch::x86_64::__m128,
    r1: std::arch::x86_64::__m128,
    r2: std::arch::x86_64::__m128,
    r3: std::arch::x86_64::__m128,
    r4: std::arch::x86_64::__m128,
    r5: std::arch::x86_64::__m128,
    r6: std::arch::x86_64::__m128,
    r7: std::arch::x86_64::__m128,
) -> (
    std::arch::x86_64::__m256,
    std::arch::x86_64::__m256,
    std::arch::x86_64::__m256,
) {
    use std::arch::x86_64::*;
    let a0 = _mm256_insertf128_ps::<1>(_mm256_castps128_ps256(r0), r4); // p0 | p4
    let a1 = _mm256_insertf128_ps::<1>(_mm256_castps128_ps256(r1), r5);
    let a2 = _mm256_insertf128_ps::<1>(_mm256_castps128_ps256(r2), r6);
    let a3 = _mm256_insertf128_ps::<1>(_mm256_castps128_ps256(r3), r7);
    let t0 = _mm256_unpacklo_ps(a0, a1); // x0 x1 y0 y1 | x4 x5 y4 y5
    let t1 = _mm256_unpacklo_ps(a2, a3); // x2 x3 y2 y3 | x6 x7 y6 y7
    let t2 = _mm256_unpackhi_ps(a0, a1); // z0 z1 w0 w1 | z4 z5 w4 w5
    let t3 = _mm256_unpackhi_ps(a2, a3);
    (
        _mm256_shuffle_ps::<0x44>(t0, t1),
        _mm256_shuffle_ps::<0xEE>(t0, t1),
        _mm256_shuffle_ps::<0x44>(t2, t3),
    )
}

/// The first `valid` of eight (x, y, z) lanes stored as the `Vec3A`s at
/// `d + at[l]`: each row straight from its half of a register (no copy
/// through memory).
///
/// # Safety
/// AVX must be available and every `d + at[l]`, `l < valid`, valid.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn scatter_vec3a(
    d: *mut Vec3A,
    at: &[usize; 8],
    valid: usize,
    x: std::arch::x86_64::__m256,
    y: std::arch::x86_64::__m256,
    z: std::arch::x86_64::__m256,
) {
    use std::arch::x86_64::*;
    let rows = rows(x, y, z);
    // SAFETY: the caller's.
    unsafe {
        let put = |l: usize| {
            let r = rows[l % 4];
            let half = if l < 4 {
                _mm256_castps256_ps128(r)
            } else {
                _mm256_extractf128_ps::<1>(r)
            };
            _mm_storeu_ps(d.add(at[l]) as *mut f32, half);
        };
        if valid == 8 {
            for l in 0..8 {
                put(l);
            }
        } else {
            for l in 0..valid.min(8) {
                put(l);
            }
        }
    }
}

/// Eight (x, y, z) lanes as four registers of two rows each: points 0 | 4,
/// 1 | 5, 2 | 6, 3 | 7, each (x, y, z, 0).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn rows(
    x: std::arch::x86_64::__m256,
    y: std::arch::x86_64::__m256,
    z: std::arch::x86_64::__m256,
) -> [std::arch::x86_64::__m256; 4] {
    use std::arch::x86_64::*;
    let zero = _mm256_setzero_ps();
    let t0 = _mm256_unpacklo_ps(x, y); // x0 y0 x1 y1 | x4 y4 x5 y5
    let t1 = _mm256_unpackhi_ps(x, y); // x2 y2 x3 y3 | x6 y6 x7 y7
    let t2 = _mm256_unpacklo_ps(z, zero); // z0 0 z1 0 | z4 0 z5 0
    let t3 = _mm256_unpackhi_ps(z, zero);
    [
        _mm256_shuffle_ps::<0x44>(t0, t2),
        _mm256_shuffle_ps::<0xEE>(t0, t2),
        _mm256_shuffle_ps::<0x44>(t1, t3),
        _mm256_shuffle_ps::<0xEE>(t1, t3),
    ]
}

/// Eight (x, y, z) lanes stored as eight `Vec3A` from `d` on.
///
/// # Safety
/// AVX must be available and `d` valid for 32 floats.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn store_vec3a(
    d: *mut f32,
    x: std::arch::x86_64::__m256,
    y: std::arch::x86_64::__m256,
    z: std::arch::x86_64::__m256,
) {
    use std::arch::x86_64::*;
    let [v0, v1, v2, v3] = rows(x, y, z);
    // SAFETY: the caller's.
    unsafe {
        _mm256_storeu_ps(d, _mm256_permute2f128_ps::<0x20>(v0, v1));
        _mm256_storeu_ps(d.add(8), _mm256_permute2f128_ps::<0x20>(v2, v3));
        _mm256_storeu_ps(d.add(16), _mm256_permute2f128_ps::<0x31>(v0, v1));
        _mm256_storeu_ps(d.add(24), _mm256_permute2f128_ps::<0x31>(v2, v3));
    }
}

/// `a × b`, eight at a time.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn cross(
    ax: std::arch::x86_64::__m256,
    ay: std::arch::x86_64::__m256,
    az: std::arch::x86_64::__m256,
    bx: std::arch::x86_64::__m256,
    by: std::arch::x86_64::__m256,
    bz: std::arch::x86_64::__m256,
) -> (
    std::arch::x86_64::__m256,
    std::arch::x86_64::__m256,
    std::arch::x86_64::__m256,
) {
    use std::arch::x86_64::*;
    (
        _mm256_fmsub_ps(ay, bz, _mm256_mul_ps(az, by)),
        _mm256_fmsub_ps(az, bx, _mm256_mul_ps(ax, bz)),
        _mm256_fmsub_ps(ax, by, _mm256_mul_ps(ay, bx)),
    )
}

/// Eight vectors made unit, as rows, and the mask of those that could be:
/// a squared length in the normal range only (the estimate of a subnormal
/// is infinite; NaN fails too). One Newton step on the estimate, as
/// `inv_sqrt`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn unit(
    x: std::arch::x86_64::__m256,
    y: std::arch::x86_64::__m256,
    z: std::arch::x86_64::__m256,
) -> ([Vec3A; 8], i32) {
    use std::arch::x86_64::*;
    let l2 = _mm256_fmadd_ps(x, x, _mm256_fmadd_ps(y, y, _mm256_mul_ps(z, z)));
    let ok = _mm256_movemask_ps(_mm256_and_ps(
        _mm256_cmp_ps::<_CMP_GE_OQ>(l2, _mm256_set1_ps(f32::MIN_POSITIVE)),
        _mm256_cmp_ps::<_CMP_LT_OQ>(l2, _mm256_set1_ps(f32::INFINITY)),
    ));
    let e = _mm256_rsqrt_ps(l2);
    let s = _mm256_mul_ps(
        e,
        _mm256_fnmadd_ps(
            _mm256_mul_ps(_mm256_set1_ps(0.5), l2),
            _mm256_mul_ps(e, e),
            _mm256_set1_ps(1.5),
        ),
    );
    let mut t = [Vec3A::ZERO; 8];
    // SAFETY: eight Vec3A, 32 floats.
    unsafe {
        store_vec3a(
            t.as_mut_ptr() as *mut f32,
            _mm256_mul_ps(x, s),
            _mm256_mul_ps(y, s),
            _mm256_mul_ps(z, s),
        )
    };
    (t, ok)
}

/// Each point's triangles, eight points to a block (sliced ELLPACK, as
/// [`Blocks`]): what the SIMD normals gather instead of scattering each
/// triangle's normal to its corners.
#[derive(Clone, Debug, Default, PartialEq)]
pub(super) struct Corners {
    /// Per block, its first slot; one more entry at the end.
    start: Vec<u32>,
    /// Per slot and lane: a triangle of the lane's point, as the offset of
    /// its normal's x in floats (`4 t`); padding names a zero normal past
    /// the last triangle.
    face: Vec<i32>,
    /// The points and triangles they were made for.
    points: usize,
    triangles: usize,
}

impl Corners {
    /// The blocks of `triangles` over `points` points (empty if a triangle
    /// names a point past them).
    pub(super) fn new(points: usize, triangles: &[[u32; 3]]) -> Self {
        let m = triangles.len();
        let mut c = Self {
            points,
            triangles: m,
            ..Default::default()
        };
        if triangles.iter().flatten().any(|&i| i as usize >= points) || m >= i32::MAX as usize / 4 {
            return Self::default();
        }
        let mut count = vec![0u32; points + 1];
        for &i in triangles.iter().flatten() {
            count[i as usize + 1] += 1;
        }
        for i in 0..points {
            count[i + 1] += count[i];
        }
        let mut of = vec![0u32; triangles.len() * 3];
        let mut fill = count.clone();
        for (t, tri) in triangles.iter().enumerate() {
            for &i in tri {
                of[fill[i as usize] as usize] = t as u32;
                fill[i as usize] += 1;
            }
        }
        c.start.push(0);
        for block in 0..points.div_ceil(8) {
            let lanes = block * 8..(block * 8 + 8).min(points);
            let width = lanes
                .clone()
                .map(|i| count[i + 1] - count[i])
                .max()
                .unwrap_or(0);
            for slot in 0..width {
                for lane in 0..8 {
                    let i = block * 8 + lane;
                    let t = if lanes.contains(&i) && count[i] + slot < count[i + 1] {
                        of[(count[i] + slot) as usize] as usize
                    } else {
                        m
                    };
                    c.face.push(4 * t as i32);
                }
            }
            c.start.push(c.start[block] + width);
        }
        c
    }

    /// Whether made for this many points and triangles.
    pub(super) fn fits(&self, points: usize, triangles: usize) -> bool {
        self.points == points
            && self.triangles == triangles
            && self.start.len() == points.div_ceil(8) + 1
    }

    /// Area-weighted vertex normals, when this CPU has AVX2 and FMA
    /// (`false`, nothing written, otherwise): each triangle's
    /// `(b − a) × (c − a)` eight triangles at a time, then each point's sum
    /// of its triangles' gathered and normalised eight points at a time
    /// (no scatter: a sum at a corner never waits for another's store). A
    /// point whose triangles have no area (a sum below the normal range,
    /// or not finite) keeps its normal. The portable form is
    /// [`super::SkinState::compute_normals`]'s loop, which this is tested
    /// against. `faces` is scratch.
    pub(super) fn normals(
        &self,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        faces: &mut Vec<Vec3A>,
        normals: &mut [Vec3],
    ) -> bool {
        let n = positions.len();
        if !self.fits(n, triangles.len()) || normals.len() != n {
            return false;
        }
        #[cfg(target_arch = "x86_64")]
        if available() {
            // Whole blocks of eight, and the zero normal padding names.
            faces.resize((triangles.len() + 1).div_ceil(8) * 8, Vec3A::ZERO);
            // SAFETY: AVX2 and FMA were detected; the blocks were made for
            // these triangles over `n` points (so every index is below
            // `n`, every face offset within `faces`), `normals` holds `n`.
            unsafe { normals_avx2(self, positions, triangles, faces, normals) };
            return true;
        }
        let _ = (faces, triangles);
        false
    }
}

/// The area-weighted normals of `triangles` over `positions`, eight
/// triangles at a time, into `normals` (through `faces`).
///
/// # Safety
/// AVX2 and FMA must be available; every index of `triangles` must be
/// below the point count of `b`, which `positions` and `normals` hold, and
/// `faces` must hold the corner offsets `b` was made with.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn normals_avx2(
    c: &Corners,
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    faces: &mut [Vec3A],
    normals: &mut [Vec3],
) {
    use std::arch::x86_64::*;
    let (n, m) = (positions.len(), triangles.len());
    let base = positions.as_ptr() as *const f32;
    // A `Vec3` is three floats: load those, never the fourth (past the
    // last point).
    let xyz = _mm_setr_epi32(-1, -1, -1, 0);
    // SAFETY: (the whole function) every triangle index is below `n`, so
    // `base + 3 i` is valid for the three floats the masked load reads;
    // `faces` holds `8 · ceil((m + 1) / 8)` entries, every face offset in
    // the blocks is at most `4 m`, `normals` holds `n`.
    unsafe {
        let corner = |i: u32| _mm_maskload_ps(base.add(3 * i as usize), xyz);
        let corners = |t: &[[u32; 3]; 8], k: usize| {
            transpose(
                corner(t[0][k]),
                corner(t[1][k]),
                corner(t[2][k]),
                corner(t[3][k]),
                corner(t[4][k]),
                corner(t[5][k]),
                corner(t[6][k]),
                corner(t[7][k]),
            )
        };
        for block in 0..m.div_ceil(8) {
            let t0 = block * 8;
            let t: [[u32; 3]; 8] = std::array::from_fn(|l| triangles[(t0 + l).min(m - 1)]);
            let (ax, ay, az) = corners(&t, 0);
            let (bx, by, bz) = corners(&t, 1);
            let (cx, cy, cz) = corners(&t, 2);
            let (ux, uy, uz) = (
                _mm256_sub_ps(bx, ax),
                _mm256_sub_ps(by, ay),
                _mm256_sub_ps(bz, az),
            );
            let (vx, vy, vz) = (
                _mm256_sub_ps(cx, ax),
                _mm256_sub_ps(cy, ay),
                _mm256_sub_ps(cz, az),
            );
            let (x, y, z) = cross(ux, uy, uz, vx, vy, vz);
            store_vec3a(faces.as_mut_ptr().add(t0) as *mut f32, x, y, z);
        }
        // Past the last triangle (the last block repeated it): zero.
        for f in faces.iter_mut().skip(m) {
            *f = Vec3A::ZERO;
        }
        let zero = _mm256_setzero_ps();
        let fbase = faces.as_ptr() as *const f32;
        for block in 0..n.div_ceil(8) {
            let (mut x, mut y, mut z) = (zero, zero, zero);
            for slot in c.start[block] as usize..c.start[block + 1] as usize {
                let (fx, fy, fz) = load8_at(fbase, c.face.as_ptr().add(slot * 8));
                x = _mm256_add_ps(x, fx);
                y = _mm256_add_ps(y, fy);
                z = _mm256_add_ps(z, fz);
            }
            let (t, ok) = unit(x, y, z);
            let i0 = block * 8;
            for (k, t) in t.iter().enumerate().take(n - i0) {
                if ok & (1 << k) != 0 {
                    *normals.get_unchecked_mut(i0 + k) = Vec3::from(*t);
                }
            }
        }
    }
}

/// `m · p` for a point (w ignored), with fused multiply-adds.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn transform_fma(m: &bevy::math::Affine3A, p: Vec3A) -> Vec3A {
    use std::arch::x86_64::*;
    let p: __m128 = p.into();
    let c = |v: Vec3A| -> __m128 { v.into() };
    let x = _mm_shuffle_ps::<0x00>(p, p);
    let y = _mm_shuffle_ps::<0x55>(p, p);
    let z = _mm_shuffle_ps::<0xAA>(p, p);
    let m3 = &m.matrix3;
    let r = _mm_fmadd_ps(
        c(m3.x_axis),
        x,
        _mm_fmadd_ps(
            c(m3.y_axis),
            y,
            _mm_fmadd_ps(c(m3.z_axis), z, c(m.translation)),
        ),
    );
    r.into()
}

impl super::FollowGroup {
    /// [`Self::run`] with each point's segment matrices blended first,
    /// `(Σ β S_k) r` (the same sum, rounded differently), in fused
    /// multiply-adds, when the CPU has AVX2 and FMA; `false` (nothing
    /// written) otherwise.
    pub(super) fn run_fma(&self, motion: &[bevy::math::Affine3A], offset: &mut [Vec3A]) -> bool {
        #[cfg(target_arch = "x86_64")]
        if available() {
            // SAFETY: AVX2 and FMA were detected.
            unsafe {
                match self.count {
                    1 => self.blend::<1>(motion, offset),
                    2 => self.blend::<2>(motion, offset),
                    3 => self.blend::<3>(motion, offset),
                    4 => self.blend::<4>(motion, offset),
                    5 => self.blend::<5>(motion, offset),
                    6 => self.blend::<6>(motion, offset),
                    7 => self.blend::<7>(motion, offset),
                    8 => self.blend::<8>(motion, offset),
                    _ => return false,
                }
            }
            return true;
        }
        let _ = (motion, offset);
        false
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn blend<const C: usize>(&self, motion: &[bevy::math::Affine3A], offset: &mut [Vec3A]) {
        use std::arch::x86_64::*;
        let terms = self.terms.chunks_exact(C);
        for ((&i, r), t) in self.points.iter().zip(&self.rest).zip(terms) {
            let zero = _mm_setzero_ps();
            let (mut x, mut y, mut z, mut w) = (zero, zero, zero, zero);
            for &(k, beta) in t {
                // (Nothing for a segment without a motion, as `term`.)
                if let Some(s) = motion.get(k as usize) {
                    let b = _mm_set1_ps(beta);
                    x = _mm_fmadd_ps(b, s.matrix3.x_axis.into(), x);
                    y = _mm_fmadd_ps(b, s.matrix3.y_axis.into(), y);
                    z = _mm_fmadd_ps(b, s.matrix3.z_axis.into(), z);
                    w = _mm_fmadd_ps(b, s.translation.into(), w);
                }
            }
            let m = bevy::math::Affine3A::from_cols(x.into(), y.into(), z.into(), w.into());
            super::put_offset(offset, i, transform_fma(&m, *r));
        }
    }
}

impl super::Placing<'_> {
    /// [`Self::run`] in fused multiply-adds when the CPU has AVX2 and FMA;
    /// `false` (nothing written) otherwise.
    pub(super) fn run_fma<const CARRIED: bool, const FOLLOWS: bool>(
        &self,
        positions: &mut [Vec3],
        virtual_world: &mut [Vec3A],
    ) -> bool {
        #[cfg(target_arch = "x86_64")]
        if available() {
            // SAFETY: AVX2 and FMA were detected.
            unsafe { self.place_fma::<CARRIED, FOLLOWS>(positions, virtual_world) };
            return true;
        }
        let _ = (positions, virtual_world);
        false
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn place_fma<const CARRIED: bool, const FOLLOWS: bool>(
        &self,
        positions: &mut [Vec3],
        virtual_world: &mut [Vec3A],
    ) {
        self.run_with::<CARRIED, FOLLOWS>(positions, virtual_world, |m, p| transform_fma(m, p));
    }
}
