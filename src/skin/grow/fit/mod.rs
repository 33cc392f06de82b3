//! A grown skin fitted onto the surface of the model the anatomy was
//! imported from (a deviation from §3.5, which keeps the isosurface where
//! the filter put it). At resolution 64 a grid cell is about 1.2 % of a
//! model's diagonal and the filter of eq. 4 blurs over two more, so the
//! grown skin of an imported animal rounds its muzzle, ears and hooves
//! off (1.06 % of the diagonal from the husky's and horse's vertices on
//! average); the model's own surface knows them.
//!
//! The target is the model's surface welded and Loop-subdivided
//! [`SUBDIVISION`] times (a low-poly model's facets would show as
//! creases: the husky's own mesh has a mean dihedral angle of 20°, twice
//! subdivided 4.5°). Each skin point moves to the nearest point of it
//! within [`REACH`] grid cells ([`Nearest::find`]),
//! points with none by their neighbours' moves ([`SPREAD`]), the moves
//! smoothed coarse to fine over [`MOVE_SMOOTHING`]'s rounds (so where two
//! parts of the model are about equally near, the skin takes one of them
//! whole instead of wrinkling between), with a smoothing along the surface
//! between rounds, so points bunched on a ridge spread again. A move that
//! would turn a triangle over or collapse it is shortened
//! ([`MIN_AREA_RATIO`]).
//!
//! An imported anatomy is not inside its model everywhere: on the husky
//! 45 % of the fitted points lie inside some ellipsoid, mostly stuffing.
//! Pushing them all out, as anchoring does for a grown skin, puts the
//! ellipsoids' bumps back (mean dihedral angle 15–19°); so the skin is
//! moved out of bones only ([`TriMesh::clear_bones`], the moves smoothed,
//! so the skin drapes over a bone that shows through instead of tracing
//! it), and the points are anchored where they are, inside soft tissue
//! if the model puts them there: the bound model skin's deviation too.
//! The skin keeps its own triangles (closed, genus 0, the grown vertex
//! count), so relaxation and everything downstream are unchanged.

#[cfg(test)]
mod tests;

use super::anchor::{EllipsoidIndex, nearest_on};
use super::isosurface::TriMesh;
use super::topology::{Adjacency, Topology};
use crate::ellipsoid::{PlacedEllipsoid, surface_normal};
use bevy::math::{IVec3, Vec3, Vec3A};

/// How far a skin point may move onto the model, in grid cells.
pub const REACH: f32 = 3.0;
/// Levels of Loop subdivision of the model's surface before the fit.
pub const SUBDIVISION: u32 = 2;
/// Per round of [`TriMesh::fit`], the passes of smoothing of the moves
/// (measured on the husky and the horse: without them the mean dihedral
/// angle after the fit is 3° higher; the last round, unsmoothed, lands on
/// the model).
pub const MOVE_SMOOTHING: [u32; 6] = [16, 8, 4, 2, 1, 0];
/// Passes spreading the found points' moves to the points with none
/// within reach (each takes its neighbours' mean), so the skin bends
/// over to the model instead of stepping.
pub const SPREAD: u32 = 12;
/// A move that leaves a triangle with less than this fraction of its area
/// (seen along its old normal), or turned over, is shortened.
pub const MIN_AREA_RATIO: f32 = 0.05;
/// How far out of a bone [`TriMesh::clear_bones`] puts the skin, as a
/// fraction of the skin file's `min_anchor_distance` (measured: 1 puts
/// the horse's 95th-percentile dihedral angle 2.5° higher than 0.1).
pub const BONE_CLEARANCE: f32 = 0.1;
/// Rounds of [`TriMesh::clear_bones`], and the passes of smoothing of its
/// moves in each but the last (measured on the horse: 4 rounds of 2
/// passes leave its 95th percentile at 27.6°, 8 of 8 at 23.8°).
pub const CLEAR_ROUNDS: u32 = 8;
/// See [`CLEAR_ROUNDS`].
pub const CLEAR_SMOOTHING: u32 = 8;
/// Most cells along an axis of a [`Surface`]'s grid (the cell grows to
/// keep within it).
const MAX_DIM: f32 = 256.0;

/// A triangle mesh indexed by a uniform grid for nearest-point queries.
#[derive(Clone, Debug, Default)]
pub struct Surface {
    triangles: Vec<[Vec3; 3]>,
    origin: Vec3,
    cell: f32,
    dims: IVec3,
    /// Per cell the start of its triangles in `items` (compressed rows).
    start: Vec<u32>,
    items: Vec<u32>,
}

impl Surface {
    /// Indexes the triangles of `positions` (indices out of range and
    /// triangles with a non-finite corner are left out) in cells of side
    /// about `cell`.
    pub fn new(positions: &[Vec3], triangles: &[[u32; 3]], cell: f32) -> Self {
        let n = positions.len();
        let triangles: Vec<[Vec3; 3]> = triangles
            .iter()
            .filter(|t| t.iter().all(|&v| (v as usize) < n))
            .map(|t| t.map(|v| positions[v as usize]))
            .filter(|t| t.iter().all(|p| p.is_finite()))
            .collect();
        let (lo, hi) = triangles.iter().flatten().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        );
        if triangles.is_empty() {
            return Self::default();
        }
        let span = hi - lo;
        let cell = if cell.is_finite() && cell > 0.0 {
            cell
        } else {
            span.max_element() / 64.0
        }
        .max(span.max_element() / MAX_DIM)
        .max(1e-9);
        let dims = ((span / cell).floor().as_ivec3() + 1).max(IVec3::ONE);
        let key = |p: Vec3| {
            ((p - lo) / cell)
                .floor()
                .as_ivec3()
                .clamp(IVec3::ZERO, dims - 1)
        };
        let index = |c: IVec3| (c.x + dims.x * (c.y + dims.y * c.z)) as usize;
        let cells = (dims.x * dims.y * dims.z) as usize;
        // Two passes over the boxes: count, then fill.
        let mut start = vec![0u32; cells + 1];
        let boxes: Vec<(IVec3, IVec3)> = triangles
            .iter()
            .map(|t| (key(t[0].min(t[1]).min(t[2])), key(t[0].max(t[1]).max(t[2]))))
            .collect();
        let each = |(a, b): (IVec3, IVec3), f: &mut dyn FnMut(usize)| {
            for z in a.z..=b.z {
                for y in a.y..=b.y {
                    for x in a.x..=b.x {
                        f(index(IVec3::new(x, y, z)));
                    }
                }
            }
        };
        for &b in &boxes {
            each(b, &mut |k| start[k + 1] += 1);
        }
        for k in 0..cells {
            start[k + 1] += start[k];
        }
        let mut fill = start.clone();
        let mut items = vec![0u32; start[cells] as usize];
        for (t, &b) in boxes.iter().enumerate() {
            each(b, &mut |k| {
                items[fill[k] as usize] = t as u32;
                fill[k] += 1;
            });
        }
        Self {
            triangles,
            origin: lo,
            cell,
            dims,
            start,
            items,
        }
    }

    /// Whether there is no triangle to find.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// A query with its own scratch, for many [`Nearest::find`] calls.
    pub fn query(&self) -> Nearest<'_> {
        Nearest {
            surface: self,
            stamp: vec![0; self.triangles.len()],
            tick: 0,
        }
    }
}

/// Nearest-point queries on one [`Surface`].
#[derive(Debug)]
pub struct Nearest<'a> {
    surface: &'a Surface,
    /// Per triangle the last query that looked at it.
    stamp: Vec<u32>,
    tick: u32,
}

impl Nearest<'_> {
    /// The point of the surface nearest to `p` and its distance, if one
    /// lies within `max` (unbounded with `f32::INFINITY`).
    ///
    /// Searches the grid in shells of cells around `p`'s: once shell `r`
    /// is done, every triangle within `r` cells of `p` has been seen, so
    /// the search stops when the best is that close, or `max` is passed.
    pub fn find(&mut self, p: Vec3, max: f32) -> Option<(Vec3, f32)> {
        let s = self.surface;
        if s.triangles.is_empty() || !p.is_finite() {
            return None;
        }
        self.tick = self.tick.wrapping_add(1);
        if self.tick == 0 {
            self.stamp.fill(0);
            self.tick = 1;
        }
        let c = ((p - s.origin) / s.cell).floor().as_ivec3();
        // Past this shell no cell of the grid is left.
        let last = (c.abs().max((s.dims - 1 - c).abs())).max_element();
        let mut best: Option<(Vec3, f32)> = None;
        for r in 0..=last {
            let lo = (c - r).max(IVec3::ZERO);
            let hi = (c + r).min(s.dims - 1);
            for z in lo.z..=hi.z {
                for y in lo.y..=hi.y {
                    let edge = (z - c.z).abs() == r || (y - c.y).abs() == r;
                    let mut x = lo.x;
                    while x <= hi.x {
                        if !edge && (x - c.x).abs() < r {
                            // Inside the shell: only its two faces in x.
                            x = c.x + r;
                            continue;
                        }
                        let k = (x + s.dims.x * (y + s.dims.y * z)) as usize;
                        for &t in &s.items[s.start[k] as usize..s.start[k + 1] as usize] {
                            let seen = &mut self.stamp[t as usize];
                            if *seen == self.tick {
                                continue;
                            }
                            *seen = self.tick;
                            let [a, b, c] = s.triangles[t as usize];
                            let q = closest_on_triangle(p, a, b, c);
                            let d = p.distance(q);
                            if best.is_none_or(|(_, e)| d < e) {
                                best = Some((q, d));
                            }
                        }
                        x += 1;
                    }
                }
            }
            let done = r as f32 * s.cell;
            if best.is_some_and(|(_, d)| d <= done) || done > max {
                break;
            }
        }
        best.filter(|&(_, d)| d <= max)
    }
}

/// The point of triangle `abc` nearest to `p` (Ericson, "Real-Time
/// Collision Detection", 5.1.5: by the Voronoi region of `p`); a
/// degenerate triangle gives a point of its edges.
pub fn closest_on_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let sum = va + vb + vc;
    if sum.abs() <= 1e-30 || sum.is_nan() {
        // No area: the nearest of the three edges' points.
        return [(a, b), (b, c), (c, a)]
            .into_iter()
            .map(|(u, w)| {
                let e = w - u;
                let t = ((p - u).dot(e) / e.length_squared().max(1e-30)).clamp(0.0, 1.0);
                u + e * t
            })
            .min_by(|x, y| x.distance_squared(p).total_cmp(&y.distance_squared(p)))
            .unwrap_or(a);
    }
    let (v, w) = (vb / sum, vc / sum);
    a + ab * v + ac * w
}

/// What [`TriMesh::fit`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Fit {
    /// Points that ended on the model's surface.
    pub fitted: usize,
    /// Points whose last move was shortened so no triangle turned over.
    pub shortened: usize,
}

/// `model` welded (its seams closed) and Loop-subdivided `levels` times.
pub fn subdivided(model: &TriMesh, levels: u32) -> TriMesh {
    let (points, map) = crate::skin::bind::weld(&model.positions, weld_tolerance(model));
    let n = points.len();
    let mut surface = crate::skin::bind::subdivide::Surface {
        weights: vec![Default::default(); n],
        rigid: vec![false; n],
        vertex_point: (0..n as u32).collect(),
        triangles: model
            .triangles
            .iter()
            .filter(|t| t.iter().all(|&v| (v as usize) < map.len()))
            .map(|t| t.map(|v| map[v as usize]))
            .collect(),
        points,
        ..Default::default()
    };
    for _ in 0..levels {
        surface = surface.subdivide();
    }
    TriMesh {
        positions: surface.points,
        triangles: surface.triangles,
    }
}

fn weld_tolerance(model: &TriMesh) -> f32 {
    let (lo, hi) = crate::skin::point_bounds(&model.positions);
    crate::skin::bind::WELD_TOLERANCE * (hi - lo).length()
}

impl TriMesh {
    /// Moves the points onto `surface` (see `fit`): each within
    /// `reach` of it to its nearest point there, the others by their
    /// neighbours' moves, over the rounds of `MOVE_SMOOTHING`.
    pub fn fit(&mut self, surface: &Surface, reach: f32) -> Fit {
        let n = self.positions.len();
        if surface.is_empty() || n == 0 || reach.is_nan() || reach <= 0.0 {
            return Fit::default();
        }
        let ring = Adjacency::new(n, &Topology::of(&self.triangles).edges);
        let mut query = surface.query();
        let mut fit = Fit::default();
        let mut moves = vec![Vec3::ZERO; n];
        let mut found = vec![false; n];
        for (round, &passes) in MOVE_SMOOTHING.iter().enumerate() {
            if round > 0 {
                self.slide(&ring);
            }
            for (i, p) in self.positions.iter().enumerate() {
                let q = query.find(*p, reach);
                found[i] = q.is_some();
                moves[i] = q.map_or(Vec3::ZERO, |(q, _)| q - *p);
            }
            if !found.contains(&true) {
                // Nothing within reach: the skin is left as it is.
                return fit;
            }
            spread(&ring, &found, &mut moves);
            smooth_moves(&ring, passes, &mut moves);
            fit.shortened = self.move_unfolded(&moves);
            fit.fitted = found.iter().filter(|&&f| f).count();
        }
        fit
    }

    /// Moves the points out of every one of `bones` they are inside or
    /// nearer than `clearance` to, onto `clearance` outside it, over
    /// `CLEAR_ROUNDS` rounds whose moves (all but the last's) are
    /// smoothed `CLEAR_SMOOTHING` times, so the skin drapes over a bone
    /// instead of taking its shape. Returns the points moved in the last
    /// round.
    pub fn clear_bones(&mut self, bones: &[PlacedEllipsoid], clearance: f32) -> usize {
        let n = self.positions.len();
        if bones.is_empty() || n == 0 {
            return 0;
        }
        let ring = Adjacency::new(n, &Topology::of(&self.triangles).edges);
        let cell = bones
            .iter()
            .map(|e| e.axes.max_element())
            .fold(0.0f32, f32::max);
        let index = EllipsoidIndex::new(bones, cell.max(clearance));
        let mut near = Vec::new();
        let mut moved = 0;
        for round in 0..CLEAR_ROUNDS {
            let before = self.positions.clone();
            for p in &mut self.positions {
                // Out of one bone may be into the next: a few times.
                for _ in 0..3 {
                    near.clear();
                    index.near(bones, *p, clearance, &mut near);
                    let deepest = near
                        .iter()
                        .map(|&i| (nearest_on(&bones[i as usize], *p), i))
                        .filter(|((d, _), _)| *d < clearance)
                        .min_by(|a, b| a.0.0.total_cmp(&b.0.0));
                    let Some(((_, at), i)) = deepest else {
                        break;
                    };
                    let e = &bones[i as usize];
                    let out = at + surface_normal(e.axes.as_dvec3(), at) * clearance as f64;
                    let q = Vec3::from(e.to_world.transform_point(Vec3A::from(out.as_vec3())));
                    if !q.is_finite() {
                        break;
                    }
                    *p = q;
                }
            }
            moved = self
                .positions
                .iter()
                .zip(&before)
                .filter(|(a, b)| a != b)
                .count();
            if round + 1 < CLEAR_ROUNDS {
                let mut moves: Vec<Vec3> = self
                    .positions
                    .iter()
                    .zip(&before)
                    .map(|(a, b)| *a - *b)
                    .collect();
                smooth_moves(&ring, CLEAR_SMOOTHING, &mut moves);
                for (p, (b, m)) in self.positions.iter_mut().zip(before.iter().zip(&moves)) {
                    *p = *b + *m;
                }
            }
        }
        moved
    }

    /// One pass of smoothing along the surface only: every point halfway
    /// towards its neighbours' mean, less the part along its normal, so
    /// points bunched by a projection spread without leaving the model.
    fn slide(&mut self, ring: &Adjacency) {
        let normals = crate::skin::vertex_normals(&self.positions, &self.triangles);
        let next: Vec<Vec3> = (0..self.positions.len())
            .map(|i| {
                let p = self.positions[i];
                let around = ring.of(i);
                if around.is_empty() {
                    return p;
                }
                let d = mean(around, &self.positions) - p;
                let q = p + 0.5 * (d - normals[i] * normals[i].dot(d));
                if q.is_finite() { q } else { p }
            })
            .collect();
        self.positions = next;
    }

    /// Adds `moves` to the points, halving the moves at the corners of
    /// any triangle they would turn over or shrink below
    /// [`MIN_AREA_RATIO`] (four times, then dropping them); returns how
    /// many points moved less than asked.
    fn move_unfolded(&mut self, moves: &[Vec3]) -> usize {
        let old = self.positions.clone();
        let mut scale = vec![1.0f32; old.len()];
        let normal = |p: &[Vec3], [a, b, c]: [u32; 3]| {
            let (a, b, c) = (p[a as usize], p[b as usize], p[c as usize]);
            (b - a).cross(c - a)
        };
        for attempt in 0..6 {
            for (i, p) in self.positions.iter_mut().enumerate() {
                let q = old[i] + moves[i] * scale[i];
                *p = if q.is_finite() { q } else { old[i] };
            }
            let mut any = false;
            for &t in &self.triangles {
                let (was, now) = (normal(&old, t), normal(&self.positions, t));
                if now.dot(was) > MIN_AREA_RATIO * was.length_squared() {
                    continue;
                }
                for v in t {
                    let s = &mut scale[v as usize];
                    if *s > 0.0 {
                        *s = if attempt < 4 { *s * 0.5 } else { 0.0 };
                        any = true;
                    }
                }
            }
            if !any {
                break;
            }
        }
        scale.iter().filter(|&&s| s < 1.0).count()
    }
}

fn mean(around: &[u32], values: &[Vec3]) -> Vec3 {
    around.iter().map(|&j| values[j as usize]).sum::<Vec3>() / around.len() as f32
}

/// Gives every point not `found` the mean move of its neighbours,
/// [`SPREAD`] times (Jacobi), the found points' moves held.
fn spread(ring: &Adjacency, found: &[bool], moves: &mut [Vec3]) {
    if found.iter().all(|&f| f) {
        return;
    }
    let mut next = moves.to_vec();
    for _ in 0..SPREAD {
        for (i, out) in next.iter_mut().enumerate() {
            let around = ring.of(i);
            if !found[i] && !around.is_empty() {
                *out = mean(around, moves);
            }
        }
        moves.copy_from_slice(&next);
    }
}

/// Each move halfway to its neighbours' mean move, `passes` times.
fn smooth_moves(ring: &Adjacency, passes: u32, moves: &mut [Vec3]) {
    let mut next = moves.to_vec();
    for _ in 0..passes {
        for (i, out) in next.iter_mut().enumerate() {
            let around = ring.of(i);
            if !around.is_empty() {
                *out = 0.5 * (moves[i] + mean(around, moves));
            }
        }
        moves.copy_from_slice(&next);
    }
}
