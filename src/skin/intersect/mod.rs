//! Where the skin passes through itself: an exact count of intersecting
//! triangle pairs in a posed mesh (the measure of creases at bent joints,
//! where the inner skin of two segments meets; the paper's relaxation has
//! no skin–skin contact).
//!
//! Broad phase: each triangle's bounding box into a uniform hash grid of
//! cells about two mean edges wide; a pair is tested once, in the cell
//! holding the low corner of the overlap of their boxes. Narrow phase: two
//! triangles that share no vertex intersect when an edge of either crosses
//! the other (Möller–Trumbore, both ways); coplanar pairs, which a skin in
//! motion never holds exactly, count as apart. Triangles that share a
//! vertex (neighbours round a point or an edge) are never counted.

#[cfg(test)]
mod tests;

use bevy::math::{IVec3, Vec3};
use std::collections::HashMap;

/// The number of pairs of triangles of `triangles` (over `positions`) that
/// intersect and share no vertex.
pub fn self_intersections(positions: &[Vec3], triangles: &[[u32; 3]]) -> usize {
    intersecting_pairs(positions, triangles).len()
}

/// The pairs of triangles (indices into `triangles`, lower first, in no
/// particular order) that intersect and share no vertex: where the skin
/// passes through itself.
pub fn intersecting_pairs(positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<[u32; 2]> {
    let n = positions.len();
    // (index, triangle) of those that can be tested.
    let (index, tris): (Vec<u32>, Vec<[u32; 3]>) = triangles
        .iter()
        .enumerate()
        .filter(|(_, t)| {
            t.iter()
                .all(|&v| (v as usize) < n && positions[v as usize].is_finite())
        })
        .map(|(i, t)| (i as u32, *t))
        .unzip();
    if tris.len() < 2 {
        return Vec::new();
    }
    let mut total = 0.0f32;
    for t in &tris {
        let [a, b, c] = t.map(|v| positions[v as usize]);
        total += (b - a).length() + (c - b).length() + (a - c).length();
    }
    let cell = (2.0 * total / (3 * tris.len()) as f32).max(1e-6);
    let boxes: Vec<(Vec3, Vec3)> = tris
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| positions[v as usize]);
            (a.min(b).min(c), a.max(b).max(c))
        })
        .collect();
    let key = |p: Vec3| (p / cell).floor().as_ivec3();
    let mut grid: HashMap<IVec3, Vec<u32>> = HashMap::new();
    for (i, (lo, hi)) in boxes.iter().enumerate() {
        let (l, h) = (key(*lo), key(*hi));
        for z in l.z..=h.z {
            for y in l.y..=h.y {
                for x in l.x..=h.x {
                    grid.entry(IVec3::new(x, y, z)).or_default().push(i as u32);
                }
            }
        }
    }
    let mut pairs = Vec::new();
    for (&at, list) in &grid {
        for (k, &i) in list.iter().enumerate() {
            for &j in &list[k + 1..] {
                let (ti, tj) = (tris[i as usize], tris[j as usize]);
                if ti.iter().any(|v| tj.contains(v)) {
                    continue;
                }
                let (bi, bj) = (boxes[i as usize], boxes[j as usize]);
                let lo = bi.0.max(bj.0);
                if lo.cmpgt(bi.1.min(bj.1)).any() || key(lo) != at {
                    continue;
                }
                let p = ti.map(|v| positions[v as usize]);
                let q = tj.map(|v| positions[v as usize]);
                if triangles_intersect(p, q) {
                    let (a, b) = (index[i as usize], index[j as usize]);
                    pairs.push([a.min(b), a.max(b)]);
                }
            }
        }
    }
    pairs
}

/// Whether two triangles intersect (an edge of either crosses the other).
pub fn triangles_intersect(p: [Vec3; 3], q: [Vec3; 3]) -> bool {
    (0..3).any(|k| segment_crosses(p[k], p[(k + 1) % 3], q))
        || (0..3).any(|k| segment_crosses(q[k], q[(k + 1) % 3], p))
}

/// Möller–Trumbore: whether the segment `a`–`b` meets triangle `t` (ends
/// and borders included, parallel segments excluded).
fn segment_crosses(a: Vec3, b: Vec3, t: [Vec3; 3]) -> bool {
    let d = b - a;
    let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
    let p = d.cross(e2);
    let det = e1.dot(p);
    let scale = e1.length() * e2.length() * d.length();
    if det.abs() <= 1e-7 * scale || scale == 0.0 {
        return false;
    }
    let inv = 1.0 / det;
    let s = a - t[0];
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return false;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return false;
    }
    let w = e2.dot(q) * inv;
    (0.0..=1.0).contains(&w)
}
