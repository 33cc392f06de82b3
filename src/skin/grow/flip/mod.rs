//! Edge flips that make the extracted surface's facets meet at smaller
//! angles (deviation from §3.5, which keeps the marching cubes'
//! triangulation): the data-dependent triangulation of Dyn, Levin and
//! Rippa (1990) with their "angle between normals" cost, on a surface in
//! space. Marching cubes cut every cell the same way whatever the surface
//! does inside it, so a diagonal often runs across a limb's curvature
//! where the other diagonal of the same four points would run along it;
//! flipping it takes off a facet without moving a point.
//!
//! A flip must lower the summed angles of the five edges it touches (the
//! flipped edge and the four around it), so the total falls with every
//! flip and the greedy loop ends. Flips that would leave a vertex too few
//! or too many neighbours (the relaxation's SIMD blocks are padded to the
//! largest valence), fold the two triangles over each other, or make a
//! triangle thinner than [`MIN_QUALITY`] (unless the pair it replaces was
//! already thinner) are refused, and so are flips at points the caller
//! keeps: the skin's growth keeps those within [`CREASE_BAND`] of a limb
//! joint's crease plane
//! ([`near_creases`](crate::skin::motion::contact::near_creases)).
//! [`TriMesh::smooth_and_flip`] runs the flips between runs of Taubin
//! smoothing, so each smooths what the other left.

#[cfg(test)]
mod tests;

use super::isosurface::{SHARED_SMOOTH_POINTS, TriMesh};
use super::topology::{Adjacency, NO_TWIN, Rings, Topology};
use crate::skin::parallel::map_chunks;
use crate::skin::{Serial, Workers};
use bevy::math::Vec3;
use std::collections::VecDeque;

/// Fewest neighbours a flip may leave a vertex with.
pub const MIN_VALENCE: u32 = 4;
/// Most neighbours a flip may give a vertex.
pub const MAX_VALENCE: u32 = 9;
/// The thinnest triangle a flip may make, as twice its area over its
/// longest side squared (0.87 equilateral; 0.2 is a smallest angle of
/// about 11°). Measured on the menagerie and both models' grown skins:
/// the smallest angle's first percentile 22° (the marching cubes' own
/// 26–29°), a thousandth at most under 10°; 0.3 keeps them at 28° but
/// leaves two animals short of the grown-skin issue's angle targets.
pub const MIN_QUALITY: f32 = 0.2;
/// Flip passes of [`TriMesh::smooth_and_flip`], between its runs of
/// smoothing (measured: 5 passes end within about 1 % of 10; 2 leave the
/// mean angle 4 % higher).
pub const ROUNDS: u32 = 5;
/// Points within this many grid cells of a limb joint's crease plane are
/// kept as the marching cubes cut them (see
/// [`near_creases`](crate::skin::motion::contact::near_creases)).
pub const CREASE_BAND: f32 = 0.5;
/// A flip must lower the five edges' summed angles by at least this
/// (radians), so rounding cannot flip an edge back and forth.
const MIN_GAIN: f32 = 1e-3;
/// No twin: the edge lies on a hole's border or on more than two triangles.
const NONE: u32 = NO_TWIN;
/// Triangles (or half-edges) a thread measures at a time.
const SHARED_CHUNK: usize = 8192;

/// The angle between two unit vectors: Abramowitz and Stegun's 4.4.45
/// for the arc cosine (about 1e-4 rad off in `f32`), as the criterion needs
/// no more and it runs ten times per edge looked at. `1 − |cos|` comes
/// from `|n ∓ m|² / 2`, not from the dot product, so nearly parallel
/// normals (a flat patch) give nearly 0, not rounding noise that could
/// add up to a gain.
#[inline(always)]
fn angle(n: Vec3, m: Vec3) -> f32 {
    let obtuse = n.dot(m) < 0.0;
    let gap = if obtuse { n + m } else { n - m };
    let s = (0.5 * gap.length_squared()).min(1.0);
    let a = 1.0 - s;
    let r = s.sqrt()
        * (std::f32::consts::FRAC_PI_2 + a * (-0.212_114_4 + a * (0.074_261_0 - a * 0.018_729_3)));
    if obtuse { std::f32::consts::PI - r } else { r }
}

/// Twice the area over the longest side squared: 0 for a sliver, about
/// 0.87 for an equilateral triangle.
#[inline]
pub(super) fn quality([a, b, c]: [Vec3; 3]) -> f32 {
    let area2 = (b - a).cross(c - a).length();
    let longest = (b - a)
        .length_squared()
        .max((c - b).length_squared())
        .max((a - c).length_squared());
    if longest > 0.0 { area2 / longest } else { 0.0 }
}

/// Half-edge `3 t + k` runs from `triangles[t][k]` to the next corner.
pub(super) fn next(h: u32) -> u32 {
    if h % 3 == 2 { h - 2 } else { h + 1 }
}

/// Where half-edge `h` starts.
pub(super) fn corner(triangles: &[[u32; 3]], h: u32) -> u32 {
    triangles[h as usize / 3][h as usize % 3]
}

/// The half-edges of a mesh being flipped: each one's twin (the same edge
/// in the neighbouring triangle, wound the other way) and each vertex's
/// number of neighbours.
struct HalfEdges {
    twin: Vec<u32>,
    valence: Vec<u32>,
    /// Whether every edge has a twin (a closed manifold).
    closed: bool,
}

impl HalfEdges {
    fn new(vertices: usize, triangles: &[[u32; 3]]) -> Self {
        // Two triangles on each edge, wound oppositely.
        let twin = Rings::of(vertices, triangles).twins();
        let mut valence = vec![0u32; vertices];
        for (h, &g) in twin.iter().enumerate() {
            if g != NONE {
                valence[corner(triangles, h as u32) as usize] += 1;
            }
        }
        let closed = !twin.contains(&NONE);
        Self {
            twin,
            valence,
            closed,
        }
    }

    /// The mesh's neighbour lists, from the half-edges where it is closed.
    fn adjacency(&self, vertices: usize, triangles: &[[u32; 3]]) -> Adjacency {
        if !self.closed {
            return Adjacency::new(vertices, &Topology::of(triangles).edges);
        }
        let edges: Vec<[u32; 2]> = (0..self.twin.len() as u32)
            .filter(|&h| h < self.twin[h as usize])
            .map(|h| [corner(triangles, h), corner(triangles, next(h))])
            .collect();
        Adjacency::new(vertices, &edges)
    }

    /// Whether `start`'s origin already has an edge to `to`, walking its
    /// fan; a fan open at a border counts as yes.
    fn linked(&self, triangles: &[[u32; 3]], start: u32, to: u32) -> bool {
        let mut h = start;
        for _ in 0..64 {
            if corner(triangles, next(h)) == to {
                return true;
            }
            h = self.twin[next(next(h)) as usize];
            if h == NONE {
                return true;
            }
            if h == start {
                return false;
            }
        }
        true
    }

    /// One greedy pass of flips over every edge, until none is left that
    /// lowers the angles; returns how many were flipped.
    fn flip(&mut self, mesh: &mut TriMesh, kept: &[bool], workers: &dyn Workers) -> usize {
        let p = &mesh.positions;
        let triangles = &mut mesh.triangles;
        let corners = |t: [u32; 3]| t.map(|v| p[v as usize]);
        let normal = |t: [u32; 3]| {
            let [a, b, c] = corners(t);
            (b - a).cross(c - a).try_normalize()
        };
        // The normals and angles before any flip are each their own
        // element's: shared out on a large mesh, the same bits.
        let chunk = if p.len() >= SHARED_SMOOTH_POINTS {
            SHARED_CHUNK
        } else {
            usize::MAX
        };
        let tris: &[[u32; 3]] = triangles;
        let mut normals: Vec<Option<Vec3>> = map_chunks(workers, tris.len(), chunk, |r| {
            tris[r].iter().map(|&t| normal(t)).collect()
        });
        // Each half-edge's angle between its triangle and its twin's
        // (infinite where either has no normal: never flipped), the lower
        // half-edge's triangle first (`angle` is symmetric to the bit).
        let twin = &self.twin;
        let normals_ref = &normals;
        // Measured from the lower half-edge only, then copied to the
        // higher (after it, so the copy reads a measured one).
        let mut bend: Vec<f32> = map_chunks(workers, twin.len(), chunk, |r| {
            r.map(|h| {
                let g = twin[h];
                if g == NONE || (g as usize) < h {
                    return f32::INFINITY;
                }
                match (normals_ref[h / 3], normals_ref[g as usize / 3]) {
                    (Some(n), Some(m)) => angle(n, m),
                    _ => f32::INFINITY,
                }
            })
            .collect()
        });
        for h in 0..bend.len() {
            let g = twin[h];
            if g != NONE && (g as usize) < h {
                bend[h] = bend[g as usize];
            }
        }
        let mut queue: VecDeque<u32> = (0..self.twin.len() as u32)
            .filter(|&h| h < self.twin[h as usize])
            .collect();
        let mut queued = vec![false; self.twin.len()];
        for &h in &queue {
            queued[h as usize] = true;
        }
        let budget = 20 * triangles.len();
        let mut flips = 0;
        while let Some(h) = queue.pop_front() {
            queued[h as usize] = false;
            let g = self.twin[h as usize];
            if g == NONE || flips >= budget {
                continue;
            }
            // h runs p→q in t1 = (p, q, c); g runs q→p in t2 = (q, p, d).
            let (t1, t2) = ((h / 3) as usize, (g / 3) as usize);
            let (pv, qv) = (corner(triangles, h), corner(triangles, g));
            let c = corner(triangles, next(next(h)));
            let d = corner(triangles, next(next(g)));
            let v = &self.valence;
            if c == d
                || v[pv as usize] <= MIN_VALENCE
                || v[qv as usize] <= MIN_VALENCE
                || v[c as usize] >= MAX_VALENCE
                || v[d as usize] >= MAX_VALENCE
                || [pv, qv, c, d]
                    .iter()
                    .any(|&x| kept.get(x as usize) == Some(&true))
            {
                continue;
            }
            // The four edges around the pair: (q, c) and (c, p) of t1,
            // (p, d) and (d, q) of t2; and the triangles beyond them.
            let around = [next(h), next(next(h)), next(g), next(next(g))];
            let beyond = around.map(|e| self.twin[e as usize]);
            if beyond.contains(&NONE) {
                continue;
            }
            let before = bend[h as usize] + around.iter().map(|&e| bend[e as usize]).sum::<f32>();
            if !before.is_finite() {
                continue;
            }
            let outer = beyond.map(|e| normals[e as usize / 3]);
            let [Some(o0), Some(o1), Some(o2), Some(o3)] = outer else {
                continue;
            };
            // After the flip (c, p) and (p, d) are the new t1's, (d, q)
            // and (q, c) the new t2's, so by the triangle inequality the
            // five angles are at least o1 to o2 (through the new t1's
            // normal) and o0 to o3 (through the new t2's): most edges stop
            // here, before their new triangles are made.
            if angle(o1, o2) + angle(o0, o3) >= before - MIN_GAIN {
                continue;
            }
            let new = [[c, pv, d], [d, qv, c]];
            let (Some(n1), Some(n2), Some(m1), Some(m2)) =
                (normals[t1], normals[t2], normal(new[0]), normal(new[1]))
            else {
                continue;
            };
            if m1.dot(m2) <= 0.0 || m1.dot(n1 + n2) <= 0.0 || m2.dot(n1 + n2) <= 0.0 {
                continue;
            }
            let diagonal = angle(m1, m2);
            let sides = [angle(m2, o0), angle(m1, o1), angle(m1, o2), angle(m2, o3)];
            if diagonal + sides.iter().sum::<f32>() >= before - MIN_GAIN {
                continue;
            }
            let worst =
                |pair: [[u32; 3]; 2]| quality(corners(pair[0])).min(quality(corners(pair[1])));
            let made = worst(new);
            if made < MIN_QUALITY && made < worst([triangles[t1], triangles[t2]])
                || self.linked(triangles, next(next(h)), d)
            {
                continue;
            }
            triangles[t1] = new[0];
            triangles[t2] = new[1];
            normals[t1] = Some(m1);
            normals[t2] = Some(m2);
            // New t1 = (c, p, d): c→p, p→d, d→c; new t2 = (d, q, c):
            // d→q, q→c, c→d.
            let (s1, s2) = (3 * t1 as u32, 3 * t2 as u32);
            for (s, o) in [
                (s1, beyond[1]),
                (s1 + 1, beyond[2]),
                (s2, beyond[3]),
                (s2 + 1, beyond[0]),
                (s1 + 2, s2 + 2),
            ] {
                self.twin[s as usize] = o;
                self.twin[o as usize] = s;
            }
            for (s, b) in [
                (s1, sides[1]),
                (s1 + 1, sides[2]),
                (s2, sides[3]),
                (s2 + 1, sides[0]),
                (s1 + 2, diagonal),
            ] {
                bend[s as usize] = b;
                bend[self.twin[s as usize] as usize] = b;
            }
            self.valence[pv as usize] -= 1;
            self.valence[qv as usize] -= 1;
            self.valence[c as usize] += 1;
            self.valence[d as usize] += 1;
            flips += 1;
            for s in [s1, s1 + 1, s2, s2 + 1] {
                if !queued[s as usize] && !queued[self.twin[s as usize] as usize] {
                    queued[s as usize] = true;
                    queue.push_back(s);
                }
            }
        }
        flips
    }
}

impl TriMesh {
    /// Flips edges while a flip lowers the angles between the normals of
    /// neighbouring triangles (see `flip`); returns how many were
    /// flipped. Edges on a border or shared by more than two triangles
    /// are left alone, and the fans of vertices on a border; a closed,
    /// consistently wound manifold stays one, with the same vertices.
    pub fn flip_edges(&mut self) -> usize {
        self.flip_except(&[])
    }

    /// [`TriMesh::flip_edges`], never at a vertex `kept` marks.
    pub(in crate::skin::grow) fn flip_except(&mut self, kept: &[bool]) -> usize {
        HalfEdges::new(self.positions.len(), &self.triangles).flip(self, kept, &Serial)
    }

    /// `pairs` of Taubin's passes ([`TriMesh::smooth`]) in up to
    /// `ROUNDS`` + 1` runs, the edges flipped as by
    /// [`TriMesh::flip_edges`] between them, never at a vertex `kept`
    /// marks (an empty slice keeps none); returns the flips. No pairs, no
    /// flips: the surface as extracted (one pair: smoothed, no flips).
    pub fn smooth_and_flip(&mut self, pairs: u32, kept: &[bool]) -> usize {
        self.smooth_and_flip_on(pairs, kept, &Serial)
    }

    /// [`TriMesh::smooth_and_flip`] with the smoothing passes and the
    /// flips' measuring shared among `workers`' threads on a large mesh
    /// (`SHARED_SMOOTH_POINTS`); the same mesh bit for bit (the flips
    /// themselves stay in one thread's order).
    pub fn smooth_and_flip_on(
        &mut self,
        pairs: u32,
        kept: &[bool],
        workers: &dyn Workers,
    ) -> usize {
        if pairs == 0 || self.positions.is_empty() {
            return 0;
        }
        let n = self.positions.len();
        let mut half = HalfEdges::new(n, &self.triangles);
        let runs = pairs.min(ROUNDS + 1);
        let mut flips = 0;
        for run in 0..runs {
            let share = pairs / runs + u32::from(run < pairs % runs);
            self.smooth_on(&half.adjacency(n, &self.triangles), share, workers);
            if run + 1 < runs {
                flips += half.flip(self, kept, workers);
            }
        }
        flips
    }
}
