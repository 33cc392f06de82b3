//! Where the skin passes through itself: an exact count of intersecting
//! triangle pairs in a posed mesh (the measure of creases at bent joints,
//! where the inner skin of two segments meets; the paper's relaxation has
//! no skin–skin contact).
//!
//! Broad phase: each triangle's bounding box into a uniform grid over
//! the mesh's box, of cells about one mean edge wide; a pair is tested
//! once, in the cell holding the low corner of the overlap of their boxes. Narrow phase: two
//! triangles that share no vertex intersect when an edge of either crosses
//! the other (Möller–Trumbore, both ways); coplanar pairs, which a skin in
//! motion never holds exactly, count as apart. Triangles that share a
//! vertex (neighbours round a point or an edge) are never counted.

#[cfg(test)]
mod tests;

use crate::skin::parallel::map_chunks;
use crate::skin::{Serial, Workers};
use bevy::math::{UVec3, Vec3};

/// Fewest cells a thread looks through at a time
/// ([`intersecting_pairs_on`]; else a 32nd of them).
const SHARED_CELLS: usize = 512;

/// The number of pairs of triangles of `triangles` (over `positions`) that
/// intersect and share no vertex.
pub fn self_intersections(positions: &[Vec3], triangles: &[[u32; 3]]) -> usize {
    intersecting_pairs(positions, triangles).len()
}

/// The pairs of triangles (indices into `triangles`, lower first, in the
/// grid's order) that intersect and share no vertex: where the skin
/// passes through itself.
pub fn intersecting_pairs(positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<[u32; 2]> {
    intersecting_pairs_on(positions, triangles, &Serial)
}

/// [`intersecting_pairs`] with the grid's cells shared among `workers`'
/// threads in runs: the same pairs in the same order.
pub fn intersecting_pairs_on(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    workers: &dyn Workers,
) -> Vec<[u32; 2]> {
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
    let boxes: Vec<(Vec3, Vec3)> = tris
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| positions[v as usize]);
            (a.min(b).min(c), a.max(b).max(c))
        })
        .collect();
    let (lo, hi) = boxes
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), b| {
            (lo.min(b.0), hi.max(b.1))
        });
    // Cells about one mean edge wide, fewer than eight for each triangle
    // (a stray far point would make a dense grid of mostly empty cells:
    // wider cells then, the same pairs).
    let extent = (hi - lo).max(Vec3::splat(1e-6));
    let mut cell = (total / (3 * tris.len()) as f32).max(1e-6);
    let dims = |cell: f32| (extent / cell).floor().as_uvec3() + 1;
    let most = 8 * tris.len() as u64;
    while dims(cell).as_u64vec3().element_product() > most {
        cell *= 1.25;
    }
    let d = dims(cell);
    let per = 1.0 / cell;
    let key = |p: Vec3| ((p - lo) * per).floor().as_uvec3().min(d - 1);
    let flat = |k: UVec3| (k.x + d.x * (k.y + d.y * k.z)) as usize;
    // Each cell's triangles, in one array (counted, then filled).
    let mut start = vec![0u32; flat(d - 1) + 2];
    let cells = |b: &(Vec3, Vec3)| {
        let (l, h) = (key(b.0), key(b.1));
        (l.z..=h.z).flat_map(move |z| {
            (l.y..=h.y).flat_map(move |y| (l.x..=h.x).map(move |x| flat(UVec3::new(x, y, z))))
        })
    };
    for b in &boxes {
        for c in cells(b) {
            start[c + 1] += 1;
        }
    }
    for c in 1..start.len() {
        start[c] += start[c - 1];
    }
    let mut fill = start.clone();
    let mut members = vec![0u32; start[start.len() - 1] as usize];
    for (i, b) in boxes.iter().enumerate() {
        for c in cells(b) {
            members[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
    }
    let cells_in = |run: std::ops::Range<usize>| {
        let mut pairs = Vec::new();
        for at in run {
            let list = &members[start[at] as usize..start[at + 1] as usize];
            for (k, &i) in list.iter().enumerate() {
                let (bi, ti) = (boxes[i as usize], tris[i as usize]);
                for &j in &list[k + 1..] {
                    let bj = boxes[j as usize];
                    let low = bi.0.max(bj.0);
                    if low.cmpgt(bi.1.min(bj.1)).any() {
                        continue;
                    }
                    let tj = tris[j as usize];
                    // Without branches: most pairs whose boxes overlap are
                    // neighbours, not a pattern a branch predicts.
                    let shares = ti.iter().fold(false, |s, &v| {
                        s | (v == tj[0]) | (v == tj[1]) | (v == tj[2])
                    });
                    if shares || flat(key(low)) != at {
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
    };
    let cells = start.len() - 1;
    map_chunks(
        workers,
        cells,
        cells.div_ceil(32).max(SHARED_CELLS),
        cells_in,
    )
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
