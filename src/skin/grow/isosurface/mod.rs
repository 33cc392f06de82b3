//! Isosurface extraction by marching cubes (Lorensen & Cline, the paper's
//! \[LC87\]) with shared vertices, watertight for every input field.
//!
//! The 256-case table is not typed in: it is derived once from a rule on
//! the cube faces. On each face, seen from outside the cube and walked
//! counter-clockwise, the surface crosses from every out→in edge crossing to
//! the next in→out crossing; on a face with two diagonal inside corners this
//! keeps the inside corners apart. The rule depends only on the face's four
//! corners, so the two cells sharing a face draw the same segments (in
//! opposite directions): no cracks, and every surface edge is shared by
//! exactly two triangles with opposite orientations. The segments of a cell
//! close into loops, each triangulated as a fan; the fan's apex is chosen to
//! maximise the smallest triangle, so no triangle is degenerate.
//!
//! Samples outside the grid count as air, so the surface is closed even
//! where the field touches the grid's border. Inside means `value > iso`.
//! Triangles wind counter-clockwise seen from the air side (outward normals).

#[cfg(test)]
mod tests;

use super::grid::Grid;
use bevy::math::{UVec3, Vec3};
use std::sync::OnceLock;

/// An indexed triangle mesh.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Counter-clockwise triangles (outward normals).
    pub triangles: Vec<[u32; 3]>,
}

/// Taubin's shrinking step λ and inflating step μ (pass-band about 0.1,
/// his recommended `k_PB = 1/λ + 1/μ`).
pub const TAUBIN_LAMBDA: f32 = 0.5;
/// See [`TAUBIN_LAMBDA`].
pub const TAUBIN_MU: f32 = -0.53;

/// Meshes with at least this many points share their smoothing passes
/// (and the flips' normals and angles) among the build's threads; below
/// it, starting threads for each pass costs more than it saves (a
/// 256-cell skin has about 50,000 points, the menagerie's 3,000 to
/// 18,000).
pub const SHARED_SMOOTH_POINTS: usize = 1 << 15;

/// Points a thread smooths at a time.
const SMOOTH_CHUNK: usize = 4096;

/// Corner `i` of a cell is at offset `(i & 1, (i >> 1) & 1, (i >> 2) & 1)`.
fn corner_offset(i: usize) -> UVec3 {
    UVec3::new((i & 1) as u32, ((i >> 1) & 1) as u32, ((i >> 2) & 1) as u32)
}

/// The 12 cell edges as `(corner, axis)`: from `corner` along +`axis`.
const fn cell_edges() -> [(usize, usize); 12] {
    let mut out = [(0, 0); 12];
    let mut n = 0;
    let mut axis = 0;
    while axis < 3 {
        let mut c = 0;
        while c < 8 {
            if c & (1 << axis) == 0 {
                out[n] = (c, axis);
                n += 1;
            }
            c += 1;
        }
        axis += 1;
    }
    out
}

const EDGES: [(usize, usize); 12] = cell_edges();

fn edge_between(a: usize, b: usize) -> usize {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    let axis = (hi ^ lo).trailing_zeros() as usize;
    EDGES
        .iter()
        .position(|&(c, ax)| c == lo && ax == axis)
        .expect("corners differ in one bit")
}

/// For each of the 256 inside-corner masks, the closed loops of cell edges
/// the surface passes through, oriented as described in the module docs.
fn loop_table() -> &'static [Vec<Vec<u8>>; 256] {
    static TABLE: OnceLock<[Vec<Vec<u8>>; 256]> = OnceLock::new();
    TABLE.get_or_init(|| std::array::from_fn(loops_for_case))
}

fn loops_for_case(mask: usize) -> Vec<Vec<u8>> {
    let inside = |c: usize| mask & (1 << c) != 0;
    let mut next = [u8::MAX; 12];
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        for side in 0..2 {
            // Counter-clockwise about +axis, reversed for the -axis face.
            let mut ring: Vec<usize> = [(0, 0), (1, 0), (1, 1), (0, 1)]
                .iter()
                .map(|&(a, b)| (side << axis) | (a << u) | (b << v))
                .collect();
            if side == 0 {
                ring.reverse();
            }
            for j in 0..4 {
                let (a, b) = (ring[j], ring[(j + 1) % 4]);
                if inside(a) || !inside(b) {
                    continue;
                }
                // Out→in on edge a–b: walk over inside corners to the exit.
                let mut k = (j + 1) % 4;
                while inside(ring[(k + 1) % 4]) {
                    k = (k + 1) % 4;
                }
                let exit = edge_between(ring[k], ring[(k + 1) % 4]);
                next[edge_between(a, b)] = exit as u8;
            }
        }
    }
    let mut loops = Vec::new();
    let mut seen = [false; 12];
    for start in 0..12 {
        if next[start] == u8::MAX || seen[start] {
            continue;
        }
        let mut l = Vec::new();
        let mut e = start;
        while !seen[e] {
            seen[e] = true;
            l.push(e as u8);
            e = next[e] as usize;
        }
        loops.push(l);
    }
    loops
}

/// Twice the area of a triangle.
fn area2(a: Vec3, b: Vec3, c: Vec3) -> f32 {
    (b - a).cross(c - a).length()
}

/// Extracts the surface `value = iso` of `grid`.
///
/// One vertex per crossed grid edge, shared by the cells around it (plus,
/// rarely, one at the centre of a loop that has no safe fan): edge
/// vertices are cached for two layers of samples at a time, so memory is
/// O(nx · ny) besides the output.
pub fn extract(grid: &Grid, iso: f32) -> TriMesh {
    let table = loop_table();
    let d = grid.dims.as_ivec3();
    let air = iso - 1.0;
    let value = |x: i32, y: i32, z: i32| -> f32 {
        if x < 0 || y < 0 || z < 0 || x >= d.x || y >= d.y || z >= d.z {
            air
        } else {
            grid.get(x as u32, y as u32, z as u32)
        }
    };
    // Cells run from -1 to n-1 on each axis (the outer ones touch air).
    let (cx, cy) = (d.x + 1, d.y + 1);
    let layer = ((cx + 1) * (cy + 1)) as usize;
    // Vertex ids of the x-, y- and z-edges starting at each sample of the
    // two sample layers a row of cells touches; u32::MAX = not made yet.
    let mut cache = [
        vec![u32::MAX; 3 * layer], // layer z
        vec![u32::MAX; 3 * layer], // layer z + 1
    ];
    let slot = |x: i32, y: i32| ((x + 1) + (y + 1) * (cx + 1)) as usize;
    // Per row of samples (y, z), whether any is inside: a row of cells
    // whose four rows of corners have none is all air, and is skipped
    // whole (most of the grid at fine resolutions; its cells make nothing).
    let nx = d.x.max(0) as usize;
    let rows: Vec<bool> = if nx == 0 {
        Vec::new()
    } else {
        grid.values
            .chunks_exact(nx)
            .map(|row| row.iter().any(|&v| v > iso))
            .collect()
    };
    let row_in =
        |y: i32, z: i32| y >= 0 && z >= 0 && y < d.y && z < d.z && rows[(y + d.y * z) as usize];
    let mut mesh = TriMesh::default();
    let mut lo = 0usize;
    for z in -1..d.z {
        let hi = 1 - lo;
        cache[hi].fill(u32::MAX);
        for y in -1..d.y {
            if !(row_in(y, z) || row_in(y + 1, z) || row_in(y, z + 1) || row_in(y + 1, z + 1)) {
                continue;
            }
            // A cell's four corners at x + 1 are the next one's at x.
            let face = |x: i32| {
                [0, 2, 4, 6].map(|i| {
                    let o = corner_offset(i).as_ivec3();
                    value(x, y + o.y, z + o.z)
                })
            };
            let mut left = face(-1);
            for x in -1..d.x {
                let right = face(x + 1);
                let mut v = [0.0f32; 8];
                let mut mask = 0usize;
                for (i, vi) in v.iter_mut().enumerate() {
                    // Corner i: x offset bit 0, the rest as the face's.
                    *vi = if i & 1 == 0 {
                        left[i / 2]
                    } else {
                        right[i / 2]
                    };
                    if *vi > iso {
                        mask |= 1 << i;
                    }
                }
                left = right;
                if mask == 0 || mask == 255 {
                    continue;
                }
                let mut ids = [u32::MAX; 12];
                for l in &table[mask] {
                    for &e in l {
                        let (c, axis) = EDGES[e as usize];
                        let o = corner_offset(c).as_ivec3();
                        let layer_ix = if o.z == 0 { lo } else { hi };
                        let key = 3 * slot(x + o.x, y + o.y) + axis;
                        let id = &mut cache[layer_ix][key];
                        if *id == u32::MAX {
                            let (a, b) = (c, c | (1 << axis));
                            let t = ((iso - v[a]) / (v[b] - v[a])).clamp(1e-3, 1.0 - 1e-3);
                            let pa = grid.origin
                                + grid.spacing
                                    * (Vec3::new(x as f32, y as f32, z as f32)
                                        + corner_offset(a).as_vec3());
                            let mut p = pa;
                            p[axis] += t * grid.spacing;
                            *id = mesh.positions.len() as u32;
                            mesh.positions.push(p);
                        }
                        ids[e as usize] = *id;
                    }
                }
                for l in &table[mask] {
                    fan(&mut mesh, l, &ids);
                }
            }
        }
        lo = hi;
    }
    mesh
}

/// Whether two cell edges lie on a common face of the cell.
fn share_face(a: usize, b: usize) -> bool {
    let faces = |e: usize| {
        let (c, axis) = EDGES[e];
        [(axis + 1) % 3, (axis + 2) % 3].map(|f| (f, (c >> f) & 1))
    };
    let (fa, fb) = (faces(a), faces(b));
    fa.iter().any(|f| fb.contains(f))
}

/// Triangulates one loop of cell edges as a fan.
///
/// A fan diagonal between two vertices on the same cell face could also be
/// drawn by the neighbouring cell, giving an edge of four triangles; so the
/// apex is one whose diagonals all cross the cell's interior, and among
/// those the one that maximises the smallest triangle. Where there is none,
/// the loop is fanned from a new vertex at its centroid, which no other
/// cell can share.
fn fan(mesh: &mut TriMesh, edges: &[u8], ids: &[u32; 12]) {
    let n = edges.len();
    let l: Vec<u32> = edges.iter().map(|&e| ids[e as usize]).collect();
    let p = |i: usize| mesh.positions[l[i % n] as usize];
    let mut best: Option<(usize, f32)> = if n == 3 { Some((0, 0.0)) } else { None };
    if n > 3 {
        for apex in 0..n {
            let crosses = (2..n - 1)
                .all(|k| !share_face(edges[apex] as usize, edges[(apex + k) % n] as usize));
            if !crosses {
                continue;
            }
            let worst = (1..n - 1)
                .map(|k| area2(p(apex), p(apex + k), p(apex + k + 1)))
                .fold(f32::INFINITY, f32::min);
            if worst > 0.0 && best.is_none_or(|b| worst > b.1) {
                best = Some((apex, worst));
            }
        }
    }
    match best {
        Some((apex, _)) => {
            for k in 1..n - 1 {
                mesh.triangles
                    .push([l[apex], l[(apex + k) % n], l[(apex + k + 1) % n]]);
            }
        }
        None => {
            let c = (0..n).map(p).sum::<Vec3>() / n as f32;
            let centre = mesh.positions.len() as u32;
            mesh.positions.push(c);
            for k in 0..n {
                mesh.triangles.push([centre, l[k], l[(k + 1) % n]]);
            }
        }
    }
}

impl TriMesh {
    /// Taubin's λ|μ smoothing ("A signal processing approach to fair
    /// surface design", 1995), `pairs` times: each pass moves every vertex
    /// towards the mean of its edge neighbours by λ, then away by −μ, a
    /// low-pass filter that removes the marching-cubes facets without the
    /// shrinking plain Laplacian smoothing causes (tested: enclosed volume
    /// within 2 %). A deviation from §3.5, which extracts and anchors the
    /// isosurface as it is.
    pub fn smooth(&mut self, pairs: u32) {
        if pairs == 0 || self.positions.is_empty() {
            return;
        }
        let topology = super::topology::Topology::of(&self.triangles);
        let ring = super::topology::Adjacency::new(self.positions.len(), &topology.edges);
        self.smooth_over(&ring, pairs);
    }

    /// [`TriMesh::smooth`] with the neighbour lists given (they must be
    /// this mesh's edges).
    pub(in crate::skin::grow) fn smooth_over(
        &mut self,
        ring: &super::topology::Adjacency,
        pairs: u32,
    ) {
        self.smooth_on(ring, pairs, &crate::skin::Serial);
    }

    /// [`TriMesh::smooth_over`] with each pass shared among `workers`'
    /// threads on a mesh of [`SHARED_SMOOTH_POINTS`] or more (each point's
    /// move reads only the previous pass: the same points bit for bit).
    pub(in crate::skin::grow) fn smooth_on(
        &mut self,
        ring: &super::topology::Adjacency,
        pairs: u32,
        workers: &dyn crate::skin::Workers,
    ) {
        let n = self.positions.len();
        let chunk = if n >= SHARED_SMOOTH_POINTS {
            SMOOTH_CHUNK
        } else {
            n
        };
        let mut next = self.positions.clone();
        for _ in 0..pairs {
            for factor in [TAUBIN_LAMBDA, TAUBIN_MU] {
                let from = &self.positions;
                crate::skin::parallel::fill_chunks(workers, &mut next, chunk, |start, part| {
                    for (k, out) in part.iter_mut().enumerate() {
                        let i = start + k;
                        let around = ring.of(i);
                        let p = from[i];
                        if around.is_empty() {
                            *out = p;
                            continue;
                        }
                        let mean = around.iter().map(|&j| from[j as usize]).sum::<Vec3>()
                            / around.len() as f32;
                        let q = p + factor * (mean - p);
                        *out = if q.is_finite() { q } else { p };
                    }
                });
                std::mem::swap(&mut self.positions, &mut next);
            }
        }
    }

    /// The connected pieces: per vertex the smallest vertex of its piece,
    /// and how many pieces there are (a vertex in no triangle is a piece).
    pub fn pieces(&self) -> (Vec<u32>, usize) {
        let n = self.positions.len();
        let mut parent: Vec<u32> = (0..n as u32).collect();
        fn find(parent: &mut [u32], mut i: u32) -> u32 {
            while parent[i as usize] != i {
                parent[i as usize] = parent[parent[i as usize] as usize];
                i = parent[i as usize];
            }
            i
        }
        for t in &self.triangles {
            for e in 0..2 {
                let (a, b) = (find(&mut parent, t[e]), find(&mut parent, t[e + 1]));
                if a != b {
                    parent[a.max(b) as usize] = a.min(b);
                }
            }
        }
        let roots: Vec<u32> = (0..n as u32).map(|i| find(&mut parent, i)).collect();
        let count = roots
            .iter()
            .enumerate()
            .filter(|&(i, &r)| r == i as u32)
            .count();
        (roots, count)
    }

    /// Drops connected pieces with fewer than `fraction` of the largest
    /// piece's vertices, renumbering what is left; returns how many
    /// vertices went.
    ///
    /// A deviation from the paper's plain isosurface: where thin tissue
    /// (an ear tip) barely crosses the threshold, the isosurface leaves
    /// specks floating beside the body, which no skin should have.
    pub fn drop_specks(&mut self, fraction: f32) -> usize {
        let n = self.positions.len();
        let (roots, _) = self.pieces();
        let mut size = vec![0u32; n];
        for &r in &roots {
            size[r as usize] += 1;
        }
        let largest = size.iter().copied().max().unwrap_or(0);
        let keep = |r: u32| size[r as usize] as f32 >= fraction * largest as f32;
        let mut map = vec![u32::MAX; n];
        let mut positions = Vec::with_capacity(n);
        for i in 0..n {
            if keep(roots[i]) {
                map[i] = positions.len() as u32;
                positions.push(self.positions[i]);
            }
        }
        let dropped = n - positions.len();
        if dropped > 0 {
            self.triangles.retain(|t| keep(roots[t[0] as usize]));
            for t in &mut self.triangles {
                *t = t.map(|i| map[i as usize]);
            }
            self.positions = positions;
        }
        dropped
    }
}
