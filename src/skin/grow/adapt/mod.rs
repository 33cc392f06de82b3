//! Adaptive density: the smoothed surface's points gathered where it
//! bends (tails, paws, ears, a muzzle) and thinned where it is flat (the
//! trunk), at about the marching cubes' count. A deviation from §3.5,
//! which keeps the cells' even triangles, and the paper's own wish there:
//! "it would be better if the generation program produced an adaptive
//! mesh that concentrated skin points in regions of high curvature ...
//! Perhaps a method of adaptively adjusting the extracted mesh would be a
//! good compromise."
//!
//! The adjustment works on the angle each edge bends the surface by (the
//! angle between its ends' normals), which is what a viewer sees as a
//! facet: cells of one size make a thin tail's edges bend by 20° and
//! more and the trunk's by 2°. Edges bending more than [`SPLIT_ANGLE`]
//! are split at the midpoint of the curve their ends' normals describe
//! (the cubic edge of Vlachos et al.'s PN triangles, 2001, so a tail's
//! cross-section gets rounder with its new points, not a finer polygon of
//! the same corners), at most [`MAX_SPLITS`] of the points; then up to
//! [`COLLAPSE_SHARE`] as many edges bending less than [`COLLAPSE_ANGLE`]
//! are collapsed onto the curve between their ends, flattest first,
//! where the surface around stays as it faces. Points the caller keeps (near a limb
//! joint's crease plane) are never split at nor collapsed: the cells'
//! triangles fold there as the crease contact was made for. A curved
//! split that pokes through a close sheet goes back to its straight
//! midpoint; a surface that then still crosses itself where it did not
//! is left as it was. A closed manifold stays one with the same pieces and
//! genus: a collapse needs the link condition, no split or collapse may
//! leave a point outside [`MIN_VALENCE`]..=[`MAX_VALENCE`] neighbours
//! (the relaxation pads its blocks to the largest), turn a triangle over
//! or make one thinner than [`MIN_QUALITY`] (unless the triangles it
//! replaces were thinner).

#[cfg(test)]
mod tests;

use super::flip::{MAX_VALENCE, MIN_QUALITY, MIN_VALENCE, corner, next, quality};
use super::isosurface::TriMesh;
use super::topology::{NO_TWIN, Rings};
use crate::skin::intersect::intersecting_pairs_on;
use crate::skin::{Serial, Workers};
use bevy::math::Vec3;
use std::f32::consts::PI;

/// Edges whose ends' normals differ by more than this (radians, 9°) are
/// split.
pub const SPLIT_ANGLE: f32 = 0.157;
/// Edges whose ends' normals differ by less than this (radians, 3.4°)
/// may be collapsed, as many as were split.
pub const COLLAPSE_ANGLE: f32 = 0.06;
/// Most points the splits add, as a fraction of the points there were.
pub const MAX_SPLITS: f32 = 0.2;
/// Collapses made for each split, at most. Not one for one: a collapse
/// takes a nearly flat edge out of the mean angle over all edges, which
/// then rises though no edge bends more, and the coarser trunk converges
/// slower under the relaxation (one for one, on the shipped skins: the
/// bird's mean 2.5 % higher, the toad's 3 %, and the toad's worst point
/// after the default sweeps 1.28× five Jacobi iterations' off the
/// converged skin, over the 1.25× the menagerie's test allows). Three
/// for four gives 5–8 % more points.
pub const COLLAPSE_SHARE: f32 = 0.75;
/// Split passes: each splits the bending edges whose triangles no other
/// split of the pass touched (one reaches the budget on every shipped
/// skin; a second is for a mesh where it does not).
const SPLIT_PASSES: u32 = 2;
/// Collapse passes at most: each collapses at most one edge in any
/// point's neighbourhood.
const COLLAPSE_PASSES: u32 = 6;
/// Smallest cosine between a triangle's normal before and after a
/// collapse moves its corner (about 8°): the surface around stays flat.
const COLLAPSE_TURN: f32 = 0.99;

/// Per point: kept (never split at nor collapsed), where it would be
/// without the curve (a split's straight midpoint; any other point's own
/// place), and its index before ([`NEW`] for a split's).
struct Marks {
    kept: Vec<bool>,
    straight: Vec<Vec3>,
    origin: Vec<u32>,
}

/// A point [`TriMesh::adapt_tracked`] added.
pub const NEW: u32 = u32::MAX;

/// What one adaptation did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Adapted {
    /// Edges split (each adds a point).
    pub splits: usize,
    /// Edges collapsed (each takes one away).
    pub collapses: usize,
    /// Edges flipped afterwards ([`TriMesh::flip_edges`]' rule).
    pub flips: usize,
}

fn face_normal(p: &[Vec3], t: [u32; 3]) -> Option<Vec3> {
    let [a, b, c] = t.map(|v| p[v as usize]);
    (b - a).cross(c - a).try_normalize()
}

/// The angle between two unit normals (π where either is missing: such
/// an edge is never collapsed, and split only if its ends are apart).
fn bend(a: Vec3, b: Vec3) -> f32 {
    if a == Vec3::ZERO || b == Vec3::ZERO {
        return PI;
    }
    // Half the chord's length is the sine of half the angle: accurate for
    // small angles, where the dot product's arc cosine is not.
    2.0 * (0.5 * (a - b).length()).min(1.0).asin()
}

/// The edges (as pairs of half-edges, the lower first) bending by more
/// than `above` and less than `below`, with their bends. The arc sine
/// only for edges whose normals' chord is near that range: most of a
/// surface is far from it.
fn bends(ring: &Rings, normals: &[Vec3], above: f32, below: f32) -> Vec<(f32, [u32; 2])> {
    // The chord between unit normals an angle apart, squared, loosened by
    // a percent so that rounding never keeps out an edge the exact test
    // takes.
    let chord2 = |x: f32| (2.0 * (0.5 * x.clamp(0.0, PI)).sin()).powi(2);
    let lo = 0.99 * chord2(above);
    let hi = if below < PI {
        1.01 * chord2(below)
    } else {
        f32::INFINITY
    };
    let mut out = Vec::new();
    for a in 0..ring.points() {
        for (&h, &b) in ring.out(a).iter().zip(ring.around(a)) {
            if b < a {
                continue;
            }
            let (na, nb) = (normals[a as usize], normals[b as usize]);
            let whole = na != Vec3::ZERO && nb != Vec3::ZERO;
            if whole && !(lo..=hi).contains(&(na - nb).length_squared()) {
                continue;
            }
            let x = bend(na, nb);
            if x > above && x < below {
                let g = ring.twin(a, b);
                out.push((x, if h < g { [h, g] } else { [g, h] }));
            }
        }
    }
    out
}

/// Items in the order `order` sorts them, sorted only as far as they are
/// taken: a chunk's smallest selected and sorted, the next chunk twice
/// as large (a pass on a fine surface takes a few thousand of its
/// hundred thousand flat edges). The same order as one sort when `order`
/// is a total order (no two items equal).
struct Sorted<T, F> {
    items: Vec<T>,
    taken: usize,
    sorted: usize,
    chunk: usize,
    order: F,
}

impl<T: Copy, F: Fn(&T, &T) -> std::cmp::Ordering> Sorted<T, F> {
    fn new(items: Vec<T>, first: usize, order: F) -> Self {
        Self {
            items,
            taken: 0,
            sorted: 0,
            chunk: first.max(64),
            order,
        }
    }
}

impl<T: Copy, F: Fn(&T, &T) -> std::cmp::Ordering> Iterator for Sorted<T, F> {
    type Item = T;

    fn next(&mut self) -> Option<T> {
        if self.taken == self.sorted {
            let rest = &mut self.items[self.taken..];
            if rest.is_empty() {
                return None;
            }
            let k = self.chunk.min(rest.len());
            if k < rest.len() {
                rest.select_nth_unstable_by(k, &self.order);
            }
            rest[..k].sort_unstable_by(&self.order);
            self.sorted += k;
            self.chunk *= 2;
        }
        self.taken += 1;
        Some(self.items[self.taken - 1])
    }
}

/// The midpoint of the cubic curve from `p` to `q` whose tangents at the
/// ends lie in the planes of their normals `np`, `nq` (PN triangles' edge
/// curve at ½): `(p + q)/2 − (w_pq n_p + w_qp n_q)/8`, `w_pq = (q − p)·n_p`.
fn curved_midpoint(p: Vec3, q: Vec3, np: Vec3, nq: Vec3) -> Vec3 {
    let lift = -((q - p).dot(np) * np + (p - q).dot(nq) * nq) / 8.0;
    // Across a rim (a wing's edge, normals far apart) the curve bulges:
    // no further out than a round arc over the edge would be.
    0.5 * (p + q) + lift.clamp_length_max(0.25 * p.distance(q))
}

impl TriMesh {
    /// Gathers the points where the surface bends and thins them where it
    /// is flat, at about the same count (see the module); never
    /// splits at nor collapses a point `kept` marks (an empty slice keeps
    /// none). A mesh that is not a closed manifold (or names a point it
    /// does not have) is left as it is.
    pub fn adapt(&mut self, kept: &[bool]) -> Adapted {
        self.adapt_tracked(kept, &Serial).0
    }

    /// [`TriMesh::adapt`], with each point's index before it (`NEW` for
    /// a split's): a caller can keep what it knew of a point that is
    /// still where it was. The checks for a surface crossing itself are
    /// shared among `workers` (the same result).
    pub fn adapt_tracked(&mut self, kept: &[bool], workers: &dyn Workers) -> (Adapted, Vec<u32>) {
        let mut out = Adapted::default();
        let n = self.positions.len();
        let unchanged = (0..n as u32).collect();
        let outside = self.triangles.iter().flatten().any(|&v| v as usize >= n);
        if n == 0 || outside {
            return (out, unchanged);
        }
        let rings = Rings::of(n, &self.triangles);
        if rings.twins().contains(&NO_TWIN) {
            return (out, unchanged);
        }
        // The closed-manifold check's rings are the first split pass's.
        let mut rings = Some(rings);
        let mut marks = Marks {
            kept: (0..n).map(|v| kept.get(v) == Some(&true)).collect(),
            straight: self.positions.clone(),
            origin: unchanged,
        };
        let before = self.clone();
        let budget = (MAX_SPLITS * n as f32) as usize;
        for _ in 0..SPLIT_PASSES {
            let s = self.split_bends(&mut marks, budget - out.splits, rings.take());
            out.splits += s;
            if s == 0 || out.splits >= budget {
                break;
            }
        }
        let want = (COLLAPSE_SHARE * out.splits as f32) as usize;
        for _ in 0..COLLAPSE_PASSES {
            if out.collapses >= want {
                break;
            }
            let c = self.collapse_flats(&mut marks, want - out.collapses);
            out.collapses += c;
            if c == 0 {
                break;
            }
        }
        // The new points' fans as the splits and collapses left them:
        // flipped where the other diagonal bends less.
        let unflipped = (out.splits > 0).then(|| self.clone());
        if unflipped.is_some() {
            out.flips = self.flip_except(&marks.kept);
        }
        // Where two sheets lie close (a toad's leg folded against its
        // flank, a thin ear at coarse cells) a flip or a curved split can
        // poke through the other: without the flips, then with those
        // points back at their edges' straight midpoints, and else as it
        // was, whichever first crosses itself nowhere it did not.
        let crosses = |m: &TriMesh| intersecting_pairs_on(&m.positions, &m.triangles, workers);
        if let Some(unflipped) = unflipped {
            let mut crossing = crosses(self);
            if crossing.is_empty() {
                return (out, marks.origin);
            }
            let allowed = crosses(&before).len();
            if crossing.len() > allowed {
                *self = unflipped;
                out.flips = 0;
                crossing = crosses(self);
            }
            if crossing.len() > allowed {
                for [i, j] in crossing {
                    for t in [i, j] {
                        for v in self.triangles[t as usize] {
                            self.positions[v as usize] = marks.straight[v as usize];
                        }
                    }
                }
                if crosses(self).len() > allowed {
                    *self = before;
                    return (Adapted::default(), (0..n as u32).collect());
                }
            }
        }
        (out, marks.origin)
    }

    /// One pass of splits of the edges bending more than [`SPLIT_ANGLE`],
    /// most bent first, at most `budget`; `ring` the mesh's rings if made
    /// already.
    fn split_bends(&mut self, marks: &mut Marks, budget: usize, ring: Option<Rings>) -> usize {
        let normals = crate::skin::vertex_normals(&self.positions, &self.triangles);
        let ring = ring.unwrap_or_else(|| Rings::of(self.positions.len(), &self.triangles));
        let mut valence: Vec<u32> = (0..self.positions.len() as u32)
            .map(|v| ring.around(v).len() as u32)
            .collect();
        let bent = bends(&ring, &normals, SPLIT_ANGLE, f32::INFINITY);
        let bent = Sorted::new(bent, 4 * budget, |a, b| {
            b.0.total_cmp(&a.0).then(a.1.cmp(&b.1))
        });
        let mut touched = vec![false; self.triangles.len()];
        let mut splits = 0;
        for (_, [h, g]) in bent {
            if splits >= budget {
                break;
            }
            let (t1, t2) = (h as usize / 3, g as usize / 3);
            if touched[t1] || touched[t2] {
                continue;
            }
            let tri = &self.triangles;
            let (p, q) = (corner(tri, h), corner(tri, g));
            let c = corner(tri, next(next(h)));
            let d = corner(tri, next(next(g)));
            if c == d
                || valence[c as usize] >= MAX_VALENCE
                || valence[d as usize] >= MAX_VALENCE
                || marks.kept[p as usize]
                || marks.kept[q as usize]
            {
                continue;
            }
            let (pp, qp) = (self.positions[p as usize], self.positions[q as usize]);
            let (np, nq) = (normals[p as usize], normals[q as usize]);
            let m = self.positions.len() as u32;
            let made = [[p, m, c], [m, q, c], [q, m, d], [m, p, d]];
            let before = [t1, t1, t2, t2].map(|t| face_normal(&self.positions, self.triangles[t]));
            // On the curve if that keeps the four triangles facing as
            // before; at the straight midpoint (in the old planes) if not.
            let curved = curved_midpoint(pp, qp, np, nq);
            self.positions.push(if curved.is_finite() {
                curved
            } else {
                0.5 * (pp + qp)
            });
            let faces = made.iter().zip(&before).all(|(&t, old)| {
                match (face_normal(&self.positions, t), old) {
                    (Some(a), Some(b)) => a.dot(*b) > 0.5,
                    _ => false,
                }
            });
            if !faces {
                self.positions[m as usize] = 0.5 * (pp + qp);
            }
            marks.kept.push(false);
            marks.straight.push(0.5 * (pp + qp));
            marks.origin.push(NEW);
            valence.push(4);
            valence[c as usize] += 1;
            valence[d as usize] += 1;
            self.triangles[t1] = made[0];
            self.triangles[t2] = made[2];
            self.triangles.push(made[1]);
            self.triangles.push(made[3]);
            touched[t1] = true;
            touched[t2] = true;
            touched.extend([true, true]);
            splits += 1;
        }
        splits
    }

    /// One pass of collapses of the edges bending less than
    /// [`COLLAPSE_ANGLE`], flattest first, at most `budget`, at most one
    /// in any point's neighbourhood.
    fn collapse_flats(&mut self, marks: &mut Marks, budget: usize) -> usize {
        let n = self.positions.len();
        let normals = crate::skin::vertex_normals(&self.positions, &self.triangles);
        let ring = Rings::of(n, &self.triangles);
        // Each point's triangles: those of its outgoing half-edges.
        let fan = |v: u32| ring.out(v).iter().map(|&h| h as usize / 3);
        let flat = bends(&ring, &normals, f32::NEG_INFINITY, COLLAPSE_ANGLE);
        let flat = Sorted::new(flat, 4 * budget, |a, b| {
            a.0.total_cmp(&b.0).then(a.1.cmp(&b.1))
        });
        let mut locked = vec![false; n];
        let mut gone = vec![false; n];
        let mut dead = vec![false; self.triangles.len()];
        let mut collapses = 0;
        for (_, [h, g]) in flat {
            if collapses >= budget {
                break;
            }
            let tri = &self.triangles;
            let (p, q) = (corner(tri, h), corner(tri, g));
            let (t1, t2) = (h as usize / 3, g as usize / 3);
            let c = corner(tri, next(next(h)));
            let d = corner(tri, next(next(g)));
            let (pu, qu) = (p as usize, q as usize);
            if locked[pu] || locked[qu] || marks.kept[pu] || marks.kept[qu] || c == d {
                continue;
            }
            let val = |v: u32| ring.around(v).len() as u32;
            if val(c) <= MIN_VALENCE
                || val(d) <= MIN_VALENCE
                || val(p) + val(q) < 4 + MIN_VALENCE
                || val(p) + val(q) - 4 > MAX_VALENCE
            {
                continue;
            }
            // The link condition: p and q share exactly c and d.
            let shared = (ring.around(p).iter())
                .filter(|v| ring.around(q).contains(v))
                .count();
            if shared != 2 {
                continue;
            }
            // On the curve between them, not the chord (which lies inside
            // the surface, and so inside tissue the skin lies on).
            let (pp, qp) = (self.positions[pu], self.positions[qu]);
            let m = curved_midpoint(pp, qp, normals[pu], normals[qu]);
            let m = if m.is_finite() { m } else { 0.5 * (pp + qp) };
            let ok = fan(p).chain(fan(q)).all(|t| {
                if t == t1 || t == t2 {
                    return true;
                }
                let old = self.triangles[t].map(|v| self.positions[v as usize]);
                let new = self.triangles[t].map(|v| {
                    if v == p || v == q {
                        m
                    } else {
                        self.positions[v as usize]
                    }
                });
                let (Some(a), Some(b)) = (
                    (old[1] - old[0]).cross(old[2] - old[0]).try_normalize(),
                    (new[1] - new[0]).cross(new[2] - new[0]).try_normalize(),
                ) else {
                    return false;
                };
                let qn = quality(new);
                a.dot(b) >= COLLAPSE_TURN && (qn >= MIN_QUALITY || qn >= quality(old))
            });
            if !ok {
                continue;
            }
            self.positions[pu] = m;
            marks.straight[pu] = m;
            for t in fan(q) {
                for v in &mut self.triangles[t] {
                    if *v == q {
                        *v = p;
                    }
                }
            }
            dead[t1] = true;
            dead[t2] = true;
            gone[qu] = true;
            for &w in ring.around(p).iter().chain(ring.around(q)) {
                locked[w as usize] = true;
            }
            locked[pu] = true;
            locked[qu] = true;
            collapses += 1;
        }
        if collapses > 0 {
            let mut map = vec![u32::MAX; n];
            let mut k = 0usize;
            for v in 0..n {
                if !gone[v] {
                    map[v] = k as u32;
                    self.positions[k] = self.positions[v];
                    marks.kept[k] = marks.kept[v];
                    marks.straight[k] = marks.straight[v];
                    marks.origin[k] = marks.origin[v];
                    k += 1;
                }
            }
            self.positions.truncate(k);
            marks.kept.truncate(k);
            marks.straight.truncate(k);
            marks.origin.truncate(k);
            let mut t = 0;
            self.triangles.retain(|_| {
                t += 1;
                !dead[t - 1]
            });
            for tri in &mut self.triangles {
                *tri = tri.map(|v| map[v as usize]);
            }
        }
        collapses
    }
}
