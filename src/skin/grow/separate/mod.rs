//! Handles cut where the filter fused tissue of segments that are not
//! neighbours (a deviation from §3.5, which keeps whatever the filter
//! bridges).
//!
//! The filter of eq. 4 spreads every ellipsoid's density into the air around
//! it, so a hand resting on a thigh or two feet side by side are bridged by
//! air above the threshold, and the skin gets a handle (genus above 0) that
//! tears as soon as the limb moves. Every air sample the filter reached
//! takes the ellipsoid of the nearest tissue (breadth first through the
//! grid, [`labels`]); air of one segment within a sample of another
//! segment's region at least [`SkinParams::separation`] joints away is part
//! of a *bridge* ([`bridges`], connected pieces of such samples). Holding a
//! bridge's samples below the threshold leaves no marching cube with
//! above-threshold samples of both regions, so the two surfaces no longer
//! join through it. A segment and its parent are cut only where they meet
//! away from their joint (a fold: a shin lying along its own thigh,
//! [`Regions::off_joint`]).
//!
//! Not every bridge is a fault: the head's tissue meets the thorax's around
//! a short neck, the thigh's meets the lumbar's over the pelvis, and
//! cutting those would groove the body or open new tunnels. So a cut is
//! made only where it removes a handle: [`untangle`] runs only on a skin of
//! genus above 0 and keeps a bridge's cut only if it lowers the genus
//! without adding a piece, the farthest pairs (a hand against a thigh)
//! first, folds last. Tissue that touches (ellipsoids that overlap) is never
//! cut: that is the anatomy's own contact, not the filter's; nor is a loop
//! within one segment's tissue (a muscle belly arching off its bone).
//!
//! [`SkinParams::separation`]: crate::skin::SkinParams::separation

#[cfg(test)]
mod tests;

use super::grid::Grid;
use super::isosurface::{TriMesh, extract};
use super::topology::Topology;
use super::volume::{UNCLAIMED, Volume};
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
    /// Per segment its parent (`u32::MAX` for the root), its joint at
    /// rest in the animal frame, and how far from that joint its tissue
    /// and its parent's meet as one junction ([`Regions::off_joint`]).
    parent: Vec<u32>,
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
        let child = if self.parent[pair[1] as usize] == pair[0] {
            pair[1]
        } else if self.parent[pair[0] as usize] == pair[1] {
            pair[0]
        } else {
            return false;
        };
        let c = child as usize;
        p.distance(self.joint[c]) > self.junction[c]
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

/// A bridge: air samples the filter made dense, each with a sample of a
/// region far from its own (at least [`Regions`]' `separation` joints
/// apart, or a fold) among its 26 neighbours, connected to one another
/// (26-connected).
#[derive(Clone, Debug, PartialEq)]
pub struct Bridge {
    /// The samples, ascending.
    pub samples: Vec<u32>,
    /// The most joints between two segments it joins.
    pub joints: u32,
    /// The segment pair of that distance (lower first).
    pub segments: [u32; 2],
    /// Its bounding box in samples, inclusive.
    pub lo: UVec3,
    /// Upper corner.
    pub hi: UVec3,
}

/// Every bridge of `volume` (air samples denser than `level`), the farthest
/// apart first, then the largest: between segments at least `separation`
/// joints apart (bridges of different pairs that touch are one), or with
/// `folds`, between a segment and its parent away from their joint (one
/// pair a bridge).
pub fn bridges(
    volume: &Volume,
    label: &[u32],
    regions: &Regions,
    level: f32,
    folds: bool,
) -> Vec<Bridge> {
    if regions.separation == 0 {
        return Vec::new();
    }
    let d = volume.grid.dims.as_ivec3();
    let (sy, sz) = (d.x as isize, (d.x * d.y) as isize);
    let neighbours = |i: usize, f: &mut dyn FnMut(usize)| {
        let (x, y, z) = (
            (i % d.x as usize) as i32,
            ((i / d.x as usize) % d.y as usize) as i32,
            (i / (d.x * d.y) as usize) as i32,
        );
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (px, py, pz) = (x + dx, y + dy, z + dz);
                    if (dx, dy, dz) == (0, 0, 0)
                        || px < 0
                        || py < 0
                        || pz < 0
                        || px >= d.x
                        || py >= d.y
                        || pz >= d.z
                    {
                        continue;
                    }
                    f((i as isize + dx as isize + dy as isize * sy + dz as isize * sz) as usize);
                }
            }
        }
    };
    // Per contact sample, the farthest pair it touches.
    let mut found: Vec<(u32, u32, [u32; 2])> = Vec::new();
    for i in 0..label.len() {
        let own = label[i];
        if volume.claims[i] != UNCLAIMED || own == UNCLAIMED || volume.grid.values[i] <= level {
            continue;
        }
        let mut far = (0, [0, 0]);
        neighbours(i, &mut |j| {
            let other = label[j];
            if other != own && other != UNCLAIMED {
                let (pair, joints) = regions.pair(own, other);
                let wanted = if folds {
                    joints == 1 && regions.off_joint(pair, volume.grid.position_at(i))
                } else {
                    joints >= regions.separation
                };
                if wanted && joints > far.0 {
                    far = (joints, pair);
                }
            }
        });
        if far.0 > 0 {
            found.push((i as u32, far.0, far.1));
        }
    }
    // Connected pieces of the contact samples (union–find over a dense
    // index of them).
    let mut index = vec![u32::MAX; label.len()];
    for (k, f) in found.iter().enumerate() {
        index[f.0 as usize] = k as u32;
    }
    let mut parent: Vec<u32> = (0..found.len() as u32).collect();
    fn find(parent: &mut [u32], mut i: u32) -> u32 {
        while parent[i as usize] != i {
            parent[i as usize] = parent[parent[i as usize] as usize];
            i = parent[i as usize];
        }
        i
    }
    for k in 0..found.len() {
        neighbours(found[k].0 as usize, &mut |j| {
            let m = index[j];
            if m != u32::MAX && (!folds || found[m as usize].2 == found[k].2) {
                let (a, b) = (find(&mut parent, k as u32), find(&mut parent, m));
                if a != b {
                    parent[a.max(b) as usize] = a.min(b);
                }
            }
        });
    }
    let mut by_root: Vec<Option<usize>> = vec![None; found.len()];
    let mut out: Vec<Bridge> = Vec::new();
    for (k, &(i, joints, pair)) in found.iter().enumerate() {
        let r = find(&mut parent, k as u32) as usize;
        let p = UVec3::new(
            i % d.x as u32,
            (i / d.x as u32) % d.y as u32,
            i / (d.x * d.y) as u32,
        );
        let b = match by_root[r] {
            Some(b) => &mut out[b],
            None => {
                by_root[r] = Some(out.len());
                out.push(Bridge {
                    samples: Vec::new(),
                    joints: 0,
                    segments: pair,
                    lo: p,
                    hi: p,
                });
                out.last_mut().expect("just pushed")
            }
        };
        b.samples.push(i);
        if joints > b.joints {
            b.joints = joints;
            b.segments = pair;
        }
        b.lo = b.lo.min(p);
        b.hi = b.hi.max(p);
    }
    out.sort_by(|a, b| {
        (b.joints, b.samples.len(), a.samples[0]).cmp(&(a.joints, a.samples.len(), b.samples[0]))
    });
    out
}

/// Holds the bridge's samples at `level`; returns how many were denser.
fn hold(values: &mut [f32], bridge: &Bridge, level: f32) -> usize {
    let mut n = 0;
    for &i in &bridge.samples {
        let v = &mut values[i as usize];
        if *v > level {
            *v = level;
            n += 1;
        }
    }
    n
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
        Self {
            pieces: mesh.pieces().1,
            euler: euler(mesh),
        }
    }

    /// Handles summed over pieces.
    pub fn genus(&self) -> i64 {
        self.pieces as i64 - self.euler / 2
    }
}

fn euler(mesh: &TriMesh) -> i64 {
    let edges = Topology::of(&mesh.triangles).edges.len();
    mesh.positions.len() as i64 - edges as i64 + mesh.triangles.len() as i64
}

/// What [`untangle`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Untangled {
    /// The segment pairs whose bridges were cut (the farthest pair of each).
    pub pairs: Vec<[u32; 2]>,
    /// Air samples held below the threshold.
    pub held: usize,
    /// Bridges tried, and how many of those needed the whole surface.
    pub tries: (usize, usize),
}

/// The samples of `grid` in the box `lo..=hi` grown by two samples (cut to
/// the grid), as a grid of their own.
fn sub_grid(grid: &Grid, lo: UVec3, hi: UVec3) -> Grid {
    let lo = lo.saturating_sub(UVec3::splat(2));
    let hi = (hi + 2).min(grid.dims - 1);
    let dims = hi - lo + 1;
    let mut values = Vec::with_capacity((dims.x * dims.y * dims.z) as usize);
    for z in lo.z..=hi.z {
        for y in lo.y..=hi.y {
            let row = grid.index(lo.x, y, z);
            values.extend_from_slice(&grid.values[row..row + dims.x as usize]);
        }
    }
    Grid {
        dims,
        origin: grid.position(lo.x, lo.y, lo.z),
        spacing: grid.spacing,
        values,
    }
}

/// Cuts the filter's bridges between far segments where that removes a
/// handle of `mesh` (extracted from `volume` at `threshold`), the bridges
/// tried farthest apart first. A cut is kept if the skin's genus falls and
/// no piece is added: the change of the Euler characteristic is found on
/// the bridge's own box (marching cubes is local, so it equals the change
/// of the whole surface's), and only a cut that raises it is checked on the
/// whole surface. `volume` and `mesh` are left as the cuts kept make them.
pub fn untangle(
    volume: &mut Volume,
    regions: &Regions,
    threshold: f32,
    level: f32,
    mesh: &mut TriMesh,
) -> Untangled {
    let mut done = Untangled::default();
    let mut best = Shape::of(mesh);
    if best.genus() <= 0 || regions.separation == 0 {
        return done;
    }
    let label = labels(volume);
    let far = bridges(volume, &label, regions, level, false);
    let folds = bridges(volume, &label, regions, level, true);
    for bridge in far.into_iter().chain(folds) {
        if best.genus() <= 0 {
            break;
        }
        done.tries.0 += 1;
        let before = sub_grid(&volume.grid, bridge.lo, bridge.hi);
        let saved: Vec<f32> = bridge
            .samples
            .iter()
            .map(|&i| volume.grid.values[i as usize])
            .collect();
        let held = hold(&mut volume.grid.values, &bridge, level);
        let kept = held > 0 && {
            let after = sub_grid(&volume.grid, bridge.lo, bridge.hi);
            let change = euler(&extract(&after, threshold)) - euler(&extract(&before, threshold));
            change >= 2 && {
                done.tries.1 += 1;
                let whole = extract(&volume.grid, threshold);
                // The change is exact: only the pieces need the whole.
                let shape = Shape {
                    pieces: whole.pieces().1,
                    euler: best.euler + change,
                };
                let better = shape.pieces <= best.pieces && shape.genus() < best.genus();
                if better {
                    best = shape;
                    *mesh = whole;
                }
                better
            }
        };
        if kept {
            done.held += held;
            done.pairs.push(bridge.segments);
        } else {
            for (&i, &v) in bridge.samples.iter().zip(&saved) {
                volume.grid.values[i as usize] = v;
            }
        }
    }
    done
}
