//! Handles cut where the filter fused tissue of segments that are not
//! neighbours, so every piece of the skin is a sphere (a deviation from
//! §3.5, which keeps whatever the filter bridges).
//!
//! The filter of eq. 4 spreads every ellipsoid's density into the air around
//! it, so a hand resting on a thigh or two feet side by side are bridged by
//! air above the threshold, and the skin gets a handle (genus above 0) that
//! tears as soon as the limb moves; a toad's folded foot or a husky's front
//! legs touch outright. Every sample the filter reached takes the ellipsoid
//! of the nearest tissue (breadth first through the grid, [`labels`]).
//!
//! A skin with a handle has its inside grown again from each piece's densest
//! sample, adding samples in order of density only while they are simple
//! (they change no piece, handle or cavity; [`simple`], [`balls`]). What
//! is never added is where the growing fronts met around a loop, so every
//! handle is cut once, where the loop is weakest, and nothing else is
//! touched: the head's tissue meeting the thorax's around a short neck is
//! no loop and stays. Samples touching the region of a segment at least
//! [`SkinParams::separation`] joints away, or of its parent away from their
//! joint (a fold: a shin lying along its own thigh, [`Regions::off_joint`]),
//! are grown last, so a loop through such a contact is cut there — between
//! hand and thigh, between the feet — whether the filter bridged them or
//! their ellipsoids overlap; the cut then takes every contact of that pair
//! of segments, so the two surfaces come apart along all of it, not at one
//! membrane. A loop with no such contact (a muscle belly arching off its
//! bone) is cut where its tissue is thinnest. Cut samples are held below
//! the threshold; air enclosed by the inside is filled.
//!
//! A contact that makes no loop is kept: an arm hanging against the belly
//! grows into it from the shoulder down. [`Regions::free_limbs`] (the
//! skin file's `free_limbs`) cuts the filter's air between segments two
//! or more joints apart wherever they touch away from the joints between
//! them ([`Regions::at_junction`]), loop or none; it is off by default,
//! since a quadruped's upper limbs lie inside its trunk's skin (cut, the
//! toad lost 8 % of its volume and its creases doubled the mean dihedral
//! angle).
//!
//! [`SkinParams::separation`]: crate::skin::SkinParams::separation

pub mod simple;

#[cfg(test)]
mod tests;

use super::isosurface::{TriMesh, extract};
use super::topology::{Rings, Topology};
use super::volume::{MAX_DENSITY, UNCLAIMED, Volume};
use crate::anatomy::Anatomy;
use bevy::math::{UVec3, Vec3};

/// How far from a joint, as a fraction of the shorter of its two
/// segments, their tissue counts as the joint's own junction and is never
/// cut ([`Regions::off_joint`]).
pub const FOLD_JUNCTION: f32 = 0.5;

/// Which ellipsoids belong to segments far apart in the tree.
#[derive(Clone, Debug, PartialEq)]
pub struct Regions {
    /// Per ellipsoid, the segments it belongs to: a bone's or stuffing's
    /// twice, a muscle's origin and insertion segments (its tendons reach
    /// both).
    ends: Vec<[u32; 2]>,
    /// Joints between every two segments (row-major, saturating at 255).
    distance: Vec<u8>,
    segments: usize,
    separation: u32,
    /// Whether loose contacts are cut, loops or none
    /// ([`Regions::free_limbs`]).
    free: bool,
    /// Per segment its parent (`u32::MAX` for the root), its joint at
    /// rest in the animal frame, and how far from that joint its tissue
    /// and its parent's meet as one junction ([`Regions::off_joint`]).
    parent: Vec<u32>,
    /// Per segment its joints from the root ([`Regions::at_junction`]).
    depth: Vec<u32>,
    joint: Vec<Vec3>,
    junction: Vec<f32>,
}

impl Regions {
    /// The regions of `anatomy`'s ellipsoids (in [`Anatomy::ellipsoid_tags`]
    /// order); segments `separation` joints or more apart may be cut.
    pub fn new(anatomy: &Anatomy, separation: u32) -> Self {
        let tree = &anatomy.tree;
        let n = tree.len();
        let mut distance = vec![u8::MAX; n * n];
        let mut queue = Vec::with_capacity(n);
        for s in 0..n {
            let row = &mut distance[s * n..(s + 1) * n];
            row[s] = 0;
            queue.clear();
            queue.push(s);
            let mut head = 0;
            while head < queue.len() {
                let at = queue[head];
                head += 1;
                let seg = &tree.segments()[at];
                let d = row[at].saturating_add(1);
                for next in seg.parent.iter().chain(&seg.children) {
                    let i = next.index();
                    if row[i] == u8::MAX && i != s {
                        row[i] = d;
                        queue.push(i);
                    }
                }
            }
        }
        let ends = anatomy
            .ellipsoid_ends()
            .iter()
            .map(|e| e.map(|s| s.0))
            .collect();
        let parent: Vec<u32> = tree
            .segments()
            .iter()
            .map(|s| s.parent.map_or(u32::MAX, |p| p.0))
            .collect();
        let junction = tree
            .segments()
            .iter()
            .map(|s| {
                let up = s.parent.map_or(s.length, |p| tree.get(p).length);
                FOLD_JUNCTION * s.length.min(up)
            })
            .collect();
        Self {
            ends,
            distance,
            segments: n,
            separation,
            free: false,
            depth: (0..n)
                .map(|s| {
                    let (mut at, mut d) = (s as u32, 0);
                    while parent[at as usize] != u32::MAX {
                        at = parent[at as usize];
                        d += 1;
                    }
                    d
                })
                .collect(),
            parent,
            joint: tree
                .segments()
                .iter()
                .map(|s| Vec3::from(s.rest_world.translation))
                .collect(),
            junction,
        }
    }

    /// Whether `p` lies beyond the junction of a segment and its parent
    /// (`pair`, lower first): farther from their joint than
    /// [`FOLD_JUNCTION`] times the shorter one's length. A contact there is
    /// a fold (a shin lying along its own thigh), not the joint.
    pub fn off_joint(&self, pair: [u32; 2], p: Vec3) -> bool {
        let (a, b) = (pair[0] as usize, pair[1] as usize);
        let neighbours = self.parent[a] == pair[1] || self.parent[b] == pair[0];
        neighbours && !self.at_junction(pair, p)
    }

    /// With `on`, tissue of segments at least `separation` (and
    /// [`LOOSE_JOINTS`]) joints apart is cut wherever it touches away
    /// from every joint between them ([`Regions::at_junction`]), whether
    /// or not it makes a loop: a forearm against the hips, an upper arm
    /// against the belly. Without it such contacts are cut only where
    /// they close a handle.
    pub fn free_limbs(mut self, on: bool) -> Self {
        self.free = on;
        self
    }

    /// Whether `p` lies within the junction of a joint on the tree path
    /// between the two segments of `pair` ([`FOLD_JUNCTION`] times the
    /// shorter of that joint's two segments from it): where the thigh's
    /// tissue meets the belly's round the hip, say. A contact anywhere
    /// else is loose.
    pub fn at_junction(&self, pair: [u32; 2], p: Vec3) -> bool {
        let (mut a, mut b) = (pair[0], pair[1]);
        let (mut da, mut db) = (self.depth[a as usize], self.depth[b as usize]);
        let near = |c: u32| p.distance(self.joint[c as usize]) <= self.junction[c as usize];
        while a != b {
            // Step up from the deeper one: its joint is on the path.
            if da >= db {
                if near(a) {
                    return true;
                }
                a = self.parent[a as usize];
                da -= 1;
            } else {
                if near(b) {
                    return true;
                }
                b = self.parent[b as usize];
                db -= 1;
            }
            if a == u32::MAX || b == u32::MAX {
                return false;
            }
        }
        false
    }

    /// The nearest segments of ellipsoids `a` and `b` (the nearer ends of a
    /// muscle), lower first, and the joints between them.
    pub fn pair(&self, a: u32, b: u32) -> ([u32; 2], u32) {
        let (ea, eb) = (self.ends[a as usize], self.ends[b as usize]);
        let mut best = ([ea[0], eb[0]], u8::MAX);
        for &sa in &ea {
            for &sb in &eb {
                let d = self.distance[sa as usize * self.segments + sb as usize];
                if d < best.1 {
                    best = ([sa.min(sb), sa.max(sb)], d);
                }
            }
        }
        (best.0, best.1 as u32)
    }
}

/// Per sample, the ellipsoid of its region: its claim, or for air the claim
/// of the nearest claimed sample in grid steps (6-connected, breadth first
/// through samples of positive density; ties go to the sample queued
/// first, so the result is deterministic). Air the filter never reached
/// keeps [`UNCLAIMED`].
pub fn labels(volume: &Volume) -> Vec<u32> {
    let d = volume.grid.dims;
    let (nx, ny, nz) = (d.x as usize, d.y as usize, d.z as usize);
    let mut label = volume.claims.clone();
    let mut queue: Vec<u32> = (0..label.len() as u32)
        .filter(|&i| label[i as usize] != UNCLAIMED)
        .collect();
    let mut head = 0;
    while head < queue.len() {
        let i = queue[head] as usize;
        head += 1;
        let (x, y, z) = (i % nx, (i / nx) % ny, i / (nx * ny));
        let l = label[i];
        let mut visit = |j: usize| {
            if label[j] == UNCLAIMED && volume.grid.values[j] > 0.0 {
                label[j] = l;
                queue.push(j as u32);
            }
        };
        if x > 0 {
            visit(i - 1);
        }
        if x + 1 < nx {
            visit(i + 1);
        }
        if y > 0 {
            visit(i - nx);
        }
        if y + 1 < ny {
            visit(i + nx);
        }
        if z > 0 {
            visit(i - nx * ny);
        }
        if z + 1 < nz {
            visit(i + nx * ny);
        }
    }
    label
}

/// A closed mesh's pieces and Euler characteristic: its genus summed over
/// pieces is `pieces − χ / 2`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shape {
    /// Connected pieces.
    pub pieces: usize,
    /// Euler characteristic `V − E + F`.
    pub euler: i64,
}

impl Shape {
    /// The shape of `mesh`.
    pub fn of(mesh: &TriMesh) -> Self {
        let n = mesh.positions.len();
        // The rings need every index in range; a mesh naming a point it
        // lacks is counted by the sorted edge list.
        let edges = if mesh.triangles.iter().flatten().all(|&v| (v as usize) < n) {
            Rings::of(n, &mesh.triangles).edge_count()
        } else {
            Topology::of(&mesh.triangles).edges.len()
        };
        Self {
            pieces: mesh.pieces().1,
            euler: mesh.positions.len() as i64 - edges as i64 + mesh.triangles.len() as i64,
        }
    }

    /// Handles summed over pieces.
    pub fn genus(&self) -> i64 {
        self.pieces as i64 - self.euler / 2
    }
}

/// What [`untangle_on`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Untangled {
    /// The segment pairs the cut lies between, the farthest apart first
    /// (lower segment first in each): segments at least
    /// [`Regions`]' `separation` joints apart, or a fold.
    pub pairs: Vec<[u32; 2]>,
    /// Samples held below the threshold (the cuts).
    pub held: usize,
    /// Samples of air enclosed by the inside, filled.
    pub filled: usize,
}

/// Density a filled cavity's samples get, as a multiple of the threshold
/// (anything above it: no surface passes through them).
pub const CAVITY: f32 = 2.0;

/// Added to the order of every sample not in contact with a far region, so
/// that the contacts of far regions are grown last and cut first.
const CONTACT_LAST: f32 = 2.0 * MAX_DENSITY;

/// With [`Regions::free_limbs`], segments at least this many joints apart
/// (and at least the `separation`) never share a surface where their
/// tissue touches away from every joint between them, loop or none.
pub const LOOSE_JOINTS: u32 = 2;

/// Samples a thread looks at a time for their contacts ([`untangle_on`]).
const FAR_CHUNK: usize = 1 << 14;

/// At most this many times [`untangle_on`] widens its cuts to whole contacts
/// and grows the inside again.
pub const MAX_ROUNDS: usize = 4;

/// A sample's 26 neighbours and itself, in `x + 3y + 9z` order (the bit
/// order of [`simple::numbers`]). Inlined into each caller, with the 27
/// index offsets precomputed for samples off the grid's border: the
/// separation asks for millions of neighbourhoods at 256 cells, each of
/// which was a `dyn` call per neighbour.
#[derive(Clone, Copy)]
struct Cube {
    n: [usize; 3],
    offsets: [isize; 27],
}

fn cube(d: UVec3) -> Cube {
    let n = [d.x as usize, d.y as usize, d.z as usize];
    let mut offsets = [0isize; 27];
    for (bit, o) in offsets.iter_mut().enumerate() {
        let (dx, dy, dz) = (bit % 3, (bit / 3) % 3, bit / 9);
        *o = (dx as isize - 1)
            + n[0] as isize * ((dy as isize - 1) + n[1] as isize * (dz as isize - 1));
    }
    Cube { n, offsets }
}

impl Cube {
    /// Calls `f(bit, j)` for each neighbour `j` of `i` inside the grid,
    /// `i` itself included (bit 13).
    #[inline(always)]
    fn each(&self, i: usize, mut f: impl FnMut(u32, usize)) {
        let [nx, ny, nz] = self.n;
        let (x, y, z) = (i % nx, (i / nx) % ny, i / (nx * ny));
        if x > 0 && y > 0 && z > 0 && x + 1 < nx && y + 1 < ny && z + 1 < nz {
            for (bit, &o) in self.offsets.iter().enumerate() {
                f(bit as u32, i.wrapping_add_signed(o));
            }
            return;
        }
        for dz in 0..3 {
            if z + dz < 1 || z + dz > nz {
                continue;
            }
            for dy in 0..3 {
                if y + dy < 1 || y + dy > ny {
                    continue;
                }
                for dx in 0..3 {
                    if x + dx < 1 || x + dx > nx {
                        continue;
                    }
                    let j = (x + dx - 1) + nx * ((y + dy - 1) + ny * (z + dz - 1));
                    f((dx + 3 * dy + 9 * dz) as u32, j);
                }
            }
        }
    }

    /// Visits the 6-connected piece around `start`: each face neighbour
    /// `take` takes (it marks what it takes) is visited in turn; `stack`
    /// is a spare, left empty.
    fn flood(&self, start: usize, stack: &mut Vec<usize>, mut take: impl FnMut(usize) -> bool) {
        stack.push(start);
        while let Some(i) = stack.pop() {
            self.each(i, |bit, j| {
                if matches!(bit, 4 | 10 | 12 | 14 | 16 | 22) && take(j) {
                    stack.push(j);
                }
            });
        }
    }
}

/// Marks as inside the air the outside of the grid cannot reach through
/// air (18-connected, as the surface connects it); returns how many.
///
/// A flood by runs of air along X: a run reached anywhere is reached
/// whole (its samples are face neighbours), and from it the runs of the
/// four rows beside it overlapping it widened by one (face and edge
/// neighbours), and of the four rows diagonal to it in Y and Z
/// overlapping it exactly (edge neighbours; the corners are not
/// 18-neighbours). Most of a grid is air around the animal, a run or two
/// a row: a sample at a time, the flood was a sixth of a fine build.
fn fill_cavities(inside: &mut [bool], d: UVec3) -> usize {
    let (nx, ny, nz) = (d.x as usize, d.y as usize, d.z as usize);
    let mut open = vec![false; inside.len()];
    // Runs reached, to spread from: (row, first, last).
    let mut runs: Vec<(usize, usize, usize)> = Vec::new();
    // Opens the air run of `row` through `x` (closed air, not yet open).
    let reach = |row: usize, x: usize, open: &mut [bool], runs: &mut Vec<_>| {
        let base = row * nx;
        let air = |x: usize| !inside[base + x];
        let (mut a, mut b) = (x, x);
        while a > 0 && air(a - 1) {
            a -= 1;
        }
        while b + 1 < nx && air(b + 1) {
            b += 1;
        }
        open[base + a..=base + b].fill(true);
        runs.push((row, a, b));
    };
    for z in 0..nz {
        for y in 0..ny {
            let row = y + ny * z;
            let border = y == 0 || z == 0 || y + 1 == ny || z + 1 == nz;
            let xs: &[usize] = if border { &[] } else { &[0, nx - 1] };
            let mut visit = |x: usize| {
                let i = row * nx + x;
                if !inside[i] && !open[i] {
                    reach(row, x, &mut open, &mut runs);
                }
            };
            if border {
                (0..nx).for_each(&mut visit);
            } else {
                xs.iter().for_each(|&x| visit(x));
            }
        }
    }
    while let Some((row, a, b)) = runs.pop() {
        let (y, z) = ((row % ny) as isize, (row / ny) as isize);
        for (dy, dz) in [
            (-1, 0),
            (1, 0),
            (0, -1),
            (0, 1),
            (-1, -1),
            (-1, 1),
            (1, -1),
            (1, 1),
        ] {
            let (y2, z2) = (y + dy, z + dz);
            if y2 < 0 || z2 < 0 || y2 >= ny as isize || z2 >= nz as isize {
                continue;
            }
            let next = y2 as usize + ny * z2 as usize;
            // Face rows: one further either way along X.
            let (lo, hi) = if dy == 0 || dz == 0 {
                (a.saturating_sub(1), (b + 1).min(nx - 1))
            } else {
                (a, b)
            };
            let mut x = lo;
            while x <= hi {
                let i = next * nx + x;
                if !inside[i] && !open[i] {
                    reach(next, x, &mut open, &mut runs);
                }
                // Past this sample's run (or this sample): runs are opened
                // whole, so the rest of it needs no look.
                while x <= hi && !inside[next * nx + x] {
                    x += 1;
                }
                x += 1;
            }
        }
    }
    let mut filled = 0;
    for (v, o) in inside.iter_mut().zip(&open) {
        if !*v && !*o {
            *v = true;
            filled += 1;
        }
    }
    filled
}

/// The inside grown again as balls: from each 6-connected piece's sample
/// of highest `rank` (the lowest index of equals), adding samples of
/// `inside` in order of rank while they are simple (a lone air sample
/// enclosed by grown ones is filled). Every piece of the result is a
/// sphere's inside with no cavity; what of `inside` it leaves out cuts
/// each handle where the ranks around the loop are lowest.
#[cfg(test)]
pub fn balls(inside: &[bool], rank: &[u32], d: UVec3) -> Vec<bool> {
    balls_in(inside, &Growth::new(inside, |i| rank[i]), d)
}

/// The order [`balls`] grows samples in: highest rank first, the lowest
/// index of equals, as positions in one sorted list, so its queue is a
/// set of positions whose least is taken next ([`Queue`]) instead of a
/// binary heap of millions of entries. Made once for the rounds of
/// [`untangle_on`] (their insides are subsets of the first).
struct Growth {
    /// The samples, in growth order.
    order: Vec<u32>,
    /// Per sample, its place in `order` (`u32::MAX`: not in it).
    place: Vec<u32>,
}

impl Growth {
    fn new(inside: &[bool], rank: impl Fn(usize) -> u32) -> Self {
        let samples: Vec<u32> = (0..inside.len() as u32)
            .filter(|&i| inside[i as usize])
            .collect();
        let rank: Vec<u32> = samples.iter().map(|&i| rank(i as usize)).collect();
        // Stable radix sort of the samples' places in `samples` by
        // descending rank, a byte at a time from the lowest: equals keep
        // their index order.
        let mut order: Vec<u32> = (0..samples.len() as u32).collect();
        let mut spare = vec![0u32; order.len()];
        for shift in [0u32, 8, 16, 24] {
            let key = |k: u32| 255 - ((rank[k as usize] >> shift) & 255) as usize;
            let mut count = [0usize; 257];
            for &k in &order {
                count[key(k) + 1] += 1;
            }
            if count.contains(&order.len()) {
                continue;
            }
            for b in 1..257 {
                count[b] += count[b - 1];
            }
            for &k in &order {
                let b = key(k);
                spare[count[b]] = k;
                count[b] += 1;
            }
            std::mem::swap(&mut order, &mut spare);
        }
        for k in &mut order {
            *k = samples[*k as usize];
        }
        let mut place = vec![u32::MAX; inside.len()];
        for (p, &i) in order.iter().enumerate() {
            place[i as usize] = p as u32;
        }
        Self { order, place }
    }
}

/// A set of positions below `n`, the least taken first: bits in three
/// levels of 64-bit words, each bit of a level saying whether its word
/// below has any.
struct Queue {
    levels: [Vec<u64>; 3],
}

impl Queue {
    fn new(n: usize) -> Self {
        let words = |n: usize| n.div_ceil(64).max(1);
        let l0 = words(n);
        let l1 = words(l0);
        Self {
            levels: [vec![0; l0], vec![0; l1], vec![0; words(l1)]],
        }
    }

    fn insert(&mut self, p: u32) {
        let mut at = p as usize;
        for level in &mut self.levels {
            level[at / 64] |= 1 << (at % 64);
            at /= 64;
        }
    }

    fn pop(&mut self) -> Option<u32> {
        let [l0, l1, l2] = &mut self.levels;
        let w2 = l2.iter().position(|&w| w != 0)?;
        let w1 = 64 * w2 + l2[w2].trailing_zeros() as usize;
        let w0 = 64 * w1 + l1[w1].trailing_zeros() as usize;
        let p = 64 * w0 + l0[w0].trailing_zeros() as usize;
        l0[w0] &= l0[w0] - 1;
        if l0[w0] == 0 {
            l1[w1] &= l1[w1] - 1;
            if l1[w1] == 0 {
                l2[w2] &= l2[w2] - 1;
            }
        }
        Some(p as u32)
    }
}

/// [`balls`] over `inside` (a subset of the samples `growth` orders).
fn balls_in(inside: &[bool], growth: &Growth, d: UVec3) -> Vec<bool> {
    let around = cube(d);
    // Per sample whether it is inside, grown or queued (one byte, one
    // look per neighbour); per sample in growth order its grown
    // neighbours' bits, kept as they grow, so a pop reads one word.
    const INSIDE: u8 = 1;
    const GROWN: u8 = 2;
    const QUEUED: u8 = 4;
    const SEEN: u8 = 8;
    let mut state: Vec<u8> = inside.iter().map(|&i| u8::from(i)).collect();
    // One seed per 6-connected piece of the inside: its highest rank (the
    // lowest sample of equals), the first of its samples in growth order;
    // grown in the order of each piece's lowest sample.
    let mut seeds: Vec<(usize, usize)> = Vec::new();
    let mut stack = Vec::new();
    for &start in &growth.order {
        let start = start as usize;
        if state[start] & (INSIDE | SEEN) != INSIDE {
            continue;
        }
        state[start] |= SEEN;
        let mut lowest = start;
        around.flood(start, &mut stack, |j| {
            let take = state[j] & (INSIDE | SEEN) == INSIDE;
            if take {
                state[j] |= SEEN;
                lowest = lowest.min(j);
            }
            take
        });
        seeds.push((lowest, start));
    }
    seeds.sort_unstable();
    let mut near = vec![0u32; growth.order.len()];
    let mut queue = Queue::new(growth.order.len());
    let grow = |i: usize, state: &mut [u8], near: &mut [u32], queue: &mut Queue| {
        state[i] |= GROWN;
        around.each(i, |bit, j| {
            let s = state[j];
            if s & INSIDE != 0 {
                let at = growth.place[j];
                // `i` seen from `j`: the opposite bit.
                near[at as usize] |= 1 << (26 - bit);
                if s & (GROWN | QUEUED) == 0 {
                    state[j] = s | QUEUED;
                    queue.insert(at);
                }
            }
        });
    };
    for &(_, s) in &seeds {
        grow(s, &mut state, &mut near, &mut queue);
    }
    let mut verdicts = simple::Remembered::new();
    while let Some(p) = queue.pop() {
        let i = growth.order[p as usize] as usize;
        state[i] &= !QUEUED;
        // A lone air sample enclosed by grown samples (T18 = 0) is inside
        // air of the animal's own: filled.
        if verdicts.grows(near[p as usize]) {
            grow(i, &mut state, &mut near, &mut queue);
        }
    }
    state.iter().map(|&s| s & GROWN != 0).collect()
}

/// The 6-connected pieces of `inside`: per sample its piece
/// (`u32::MAX` outside), numbered in order of their lowest sample, and how
/// many there are.
fn pieces(inside: &[bool], d: UVec3) -> (Vec<u32>, usize) {
    let around = cube(d);
    let mut piece_of = vec![u32::MAX; inside.len()];
    let mut stack = Vec::new();
    let mut count = 0;
    for start in 0..inside.len() {
        if !inside[start] || piece_of[start] != u32::MAX {
            continue;
        }
        let id = count as u32;
        count += 1;
        piece_of[start] = id;
        around.flood(start, &mut stack, |j| {
            let take = inside[j] && piece_of[j] == u32::MAX;
            if take {
                piece_of[j] = id;
            }
            take
        });
    }
    (piece_of, count)
}

/// `inside` without its `loose` samples, pair by pair (of `far_of`), a
/// pair's left in where taking them would cut a piece off (a short
/// segment held on only by such a contact).
fn free_loose_contacts(
    inside: &[bool],
    loose: &[bool],
    far_of: &dyn Fn(usize) -> Option<([u32; 2], u32)>,
    d: UVec3,
) -> Vec<bool> {
    let mut kept: Vec<bool> = inside.iter().zip(loose).map(|(&i, &l)| i && !l).collect();
    if !loose.contains(&true) {
        return kept;
    }
    let whole = pieces(inside, d).1;
    if pieces(&kept, d).1 <= whole {
        return kept;
    }
    let mut pairs: Vec<[u32; 2]> = Vec::new();
    for i in (0..loose.len()).filter(|&i| loose[i]) {
        if let Some((pair, _)) = far_of(i)
            && !pairs.contains(&pair)
        {
            pairs.push(pair);
        }
    }
    kept = inside.to_vec();
    for pair in pairs {
        let mut trial = kept.clone();
        for i in 0..trial.len() {
            if loose[i] && far_of(i).is_some_and(|(p, _)| p == pair) {
                trial[i] = false;
            }
        }
        if pieces(&trial, d).1 <= whole {
            kept = trial;
        }
    }
    kept
}

/// Makes every piece of the surface of `volume` (extracted as `mesh` at
/// `threshold`) a sphere: no handle, no cavity. Does nothing where `mesh`
/// has no handle (and [`Regions::free_limbs`] is off), or with a
/// `separation` of 0.
///
/// The inside is grown again from each piece's densest sample, one sample
/// at a time in order of density, adding only samples that are simple
/// ([`simple`]: they change no piece, handle or cavity), so the grown set
/// is a ball wherever the inside is one. Where two fronts meet around a
/// handle, the samples that would close it are never added: the cut lies
/// where the loop is thinnest. Samples touching the region of a segment
/// `separation` joints away or more (or of a parent away from the joint,
/// a fold) are grown after all others, so a loop through such a contact —
/// a hand resting on the thigh, feet side by side, a folded foot against
/// its thigh — is cut there, whether the filter bridged the two or their
/// ellipsoids overlap; a loop with no such contact (a muscle belly arching
/// off its bone) is cut where its tissue is thinnest. A pair of segments
/// cut anywhere is cut along all its contacts (never at a joint's own
/// junction, whatever the `separation`), and the inside grown again
/// (up to [`MAX_ROUNDS`] times) until no new pair is cut. With
/// [`Regions::free_limbs`], the filter's air between far segments touching
/// away from their joints is left out first, handle or none (a piece it
/// would cut off keeps its contact). The samples left out are held at
/// `level`; air enclosed by the inside is filled first.
///
/// Each sample's farthest contact is found on `workers`' threads (in
/// chunks of the grid): the same cut to the bit, whatever the threads.
pub fn untangle_on(
    volume: &mut Volume,
    regions: &Regions,
    threshold: f32,
    level: f32,
    mesh: &mut TriMesh,
    workers: &dyn crate::skin::Workers,
) -> Untangled {
    let mut done = Untangled::default();
    if regions.separation == 0 {
        return done;
    }
    let handles = Shape::of(mesh).genus() > 0;
    if !handles && !regions.free {
        return done;
    }
    let d = volume.grid.dims;
    let around = cube(d);
    let n = volume.grid.len();
    let mut inside: Vec<bool> = volume.grid.values.iter().map(|&v| v > threshold).collect();
    done.filled = fill_cavities(&mut inside, d);
    for (v, &i) in volume.grid.values.iter_mut().zip(&inside) {
        if i && *v <= threshold {
            *v = CAVITY * threshold;
        }
    }
    let label = labels(volume);
    // The farthest region a sample touches (26 neighbours): a pair of
    // segments at least `separation` joints apart, or a fold. Kept as
    // that neighbour's region (`UNCLAIMED`: none), from which the pair
    // and its joints are had again at four looks: a grid of pairs was
    // 16 bytes a sample, most of a fine build's separation in page
    // faults.
    let far = |i: usize| {
        let own = label[i];
        let mut best: Option<(u32, u32)> = None;
        if own == UNCLAIMED {
            return UNCLAIMED;
        }
        // Neighbours mostly share a region: each one's answer is the
        // last's where its region is the last's.
        let mut last = own;
        around.each(i, |_, j| {
            let other = label[j];
            if other != last && other != UNCLAIMED {
                last = other;
                let (pair, joints) = regions.pair(own, other);
                let wanted = joints >= regions.separation
                    || (joints == 1 && regions.off_joint(pair, volume.grid.position_at(i)));
                if wanted && best.is_none_or(|b| joints > b.1) {
                    best = Some((other, joints));
                }
            }
        });
        best.map_or(UNCLAIMED, |b| b.0)
    };
    let mut far_region = vec![UNCLAIMED; n];
    crate::skin::parallel::fill_chunks(workers, &mut far_region, FAR_CHUNK, |start, part| {
        for (k, f) in part.iter_mut().enumerate() {
            if inside[start + k] {
                *f = far(start + k);
            }
        }
    });
    let far_of = |i: usize| {
        let other = far_region[i];
        (other != UNCLAIMED).then(|| regions.pair(label[i], other))
    };
    // Tissue of segments far apart in the tree touching away from every
    // joint between them (an arm hanging against the belly): cut whether
    // or not it makes a loop.
    let loose: Vec<bool> = (0..n)
        .map(|i| {
            regions.free
                && far_of(i).is_some_and(|(pair, joints)| {
                    joints >= LOOSE_JOINTS.max(regions.separation)
                        // Air the filter spread between them, not tissue.
                        && volume.claims[i] == UNCLAIMED
                        && !regions.at_junction(pair, volume.grid.position_at(i))
                })
        })
        .collect();
    if !handles && done.filled == 0 && !loose.contains(&true) {
        return done;
    }
    let rank = |i: usize| {
        let v = volume.grid.values[i].max(0.0);
        let order = if far_region[i] != UNCLAIMED {
            v
        } else {
            v + CONTACT_LAST
        };
        order.to_bits()
    };
    // A cut through a contact takes every contact of that pair: one
    // membrane where the fronts met would leave the rest of two legs side
    // by side webbed. Grown again until no new pair is cut (the whole
    // contact of the shins cut, the feet's is the next loop's).
    let mut kept = free_loose_contacts(&inside, &loose, &far_of, d);
    let growth = Growth::new(&inside, rank);
    let mut grown = balls_in(&kept, &growth, d);
    let mut cut_pairs: Vec<[u32; 2]> = Vec::new();
    for _ in 0..MAX_ROUNDS {
        let before = cut_pairs.len();
        for i in 0..n {
            if kept[i]
                && !grown[i]
                && let Some((pair, _)) = far_of(i)
                && !cut_pairs.contains(&pair)
            {
                cut_pairs.push(pair);
            }
        }
        if cut_pairs.len() == before {
            break;
        }
        // Never a joint's own junction (a `separation` of 1 makes a parent
        // and its child far): cutting that would take a limb off.
        for (i, k) in kept.iter_mut().enumerate() {
            if *k
                && let Some((pair, joints)) = far_of(i)
                && cut_pairs.contains(&pair)
                && (joints >= 2 || regions.off_joint(pair, volume.grid.position_at(i)))
            {
                *k = false;
            }
        }
        grown = balls_in(&kept, &growth, d);
    }
    let cut: Vec<usize> = (0..n).filter(|&i| inside[i] && !grown[i]).collect();
    let mut pairs: Vec<([u32; 2], u32)> = Vec::new();
    for p in cut.iter().filter_map(|&i| far_of(i)) {
        if !pairs.contains(&p) {
            pairs.push(p);
        }
    }
    for &i in &cut {
        let v = &mut volume.grid.values[i];
        *v = v.min(level);
    }
    done.held = cut.len();
    pairs.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    done.pairs = pairs.into_iter().map(|p| p.0).collect();
    if done.held + done.filled > 0 {
        *mesh = extract(&volume.grid, threshold);
    }
    done
}
