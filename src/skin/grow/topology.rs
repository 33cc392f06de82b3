//! Mesh topology: the edge list of each skin point (§3.5) and the checks
//! that a skin is closed.

/// Undirected edges and the counts that tell whether a mesh is a closed,
/// consistently oriented 2-manifold.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Topology {
    /// Each undirected edge once, `[low, high]`, sorted.
    pub edges: Vec<[u32; 2]>,
    /// Edges used by only one triangle (holes).
    pub boundary_edges: usize,
    /// Edges used by more than two triangles.
    pub nonmanifold_edges: usize,
    /// Directed edges used twice (two neighbours wound the same way).
    pub misoriented_edges: usize,
    /// Triangles with a repeated vertex.
    pub degenerate_triangles: usize,
}

impl Topology {
    /// Analyses `triangles`.
    pub fn of(triangles: &[[u32; 3]]) -> Self {
        let mut directed: Vec<u64> = Vec::with_capacity(3 * triangles.len());
        let mut degenerate = 0;
        for t in triangles {
            if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                degenerate += 1;
            }
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                directed.push(((a as u64) << 32) | b as u64);
            }
        }
        directed.sort_unstable();
        let misoriented = directed.windows(2).filter(|w| w[0] == w[1]).count();
        let mut undirected: Vec<u64> = directed
            .iter()
            .map(|&k| {
                let (a, b) = ((k >> 32) as u32, k as u32);
                ((a.min(b) as u64) << 32) | a.max(b) as u64
            })
            .collect();
        undirected.sort_unstable();
        let mut edges = Vec::new();
        let (mut boundary, mut nonmanifold) = (0, 0);
        let mut i = 0;
        while i < undirected.len() {
            let mut j = i;
            while j < undirected.len() && undirected[j] == undirected[i] {
                j += 1;
            }
            match j - i {
                1 => boundary += 1,
                2 => {}
                _ => nonmanifold += 1,
            }
            let k = undirected[i];
            edges.push([(k >> 32) as u32, k as u32]);
            i = j;
        }
        Self {
            edges,
            boundary_edges: boundary,
            nonmanifold_edges: nonmanifold,
            misoriented_edges: misoriented,
            degenerate_triangles: degenerate,
        }
    }

    /// Whether every edge has exactly two triangles, wound oppositely, and
    /// no triangle repeats a vertex.
    pub fn is_closed_manifold(&self) -> bool {
        self.boundary_edges == 0
            && self.nonmanifold_edges == 0
            && self.misoriented_edges == 0
            && self.degenerate_triangles == 0
    }

    /// Euler characteristic `V − E + F` (2 per sphere-like closed surface,
    /// 0 for a torus).
    pub fn euler(&self, vertices: usize, triangles: usize) -> i64 {
        vertices as i64 - self.edges.len() as i64 + triangles as i64
    }
}

/// Neighbour lists of every vertex in one flat array (CSR): the neighbours
/// of `v` are `neighbors[offsets[v]..offsets[v + 1]]`.
#[derive(Clone, Debug, Default, PartialEq, bevy::reflect::Reflect)]
pub struct Adjacency {
    /// Start of each vertex's run; `len() = vertices + 1`.
    pub offsets: Vec<u32>,
    /// Neighbour vertex ids.
    pub neighbors: Vec<u32>,
}

impl Adjacency {
    /// Builds both directions of every edge.
    pub fn new(vertices: usize, edges: &[[u32; 2]]) -> Self {
        let mut count = vec![0u32; vertices + 1];
        for &[a, b] in edges {
            count[a as usize + 1] += 1;
            count[b as usize + 1] += 1;
        }
        for i in 0..vertices {
            count[i + 1] += count[i];
        }
        let offsets = count.clone();
        let mut fill = count;
        let mut neighbors = vec![0u32; 2 * edges.len()];
        for &[a, b] in edges {
            neighbors[fill[a as usize] as usize] = b;
            fill[a as usize] += 1;
            neighbors[fill[b as usize] as usize] = a;
            fill[b as usize] += 1;
        }
        Self { offsets, neighbors }
    }

    /// Neighbours of `v`.
    pub fn of(&self, v: usize) -> &[u32] {
        &self.neighbors[self.offsets[v] as usize..self.offsets[v + 1] as usize]
    }

    /// The range of `v`'s neighbours in [`Adjacency::neighbors`] (for
    /// per-half-edge arrays laid out the same way).
    pub fn range(&self, v: usize) -> std::ops::Range<usize> {
        self.offsets[v] as usize..self.offsets[v + 1] as usize
    }
}

/// No twin ([`Rings::twins`]).
pub(super) const NO_TWIN: u32 = u32::MAX;

/// Each point's outgoing half-edges (half-edge `3 t + k` runs from
/// `triangles[t][k]` to the next corner), in triangle order, and beside
/// each the point it runs to: on a closed manifold those are the point's
/// neighbours, once each. Made in two linear passes, with no sort (the
/// flips and the adaptive density make them on every pass).
pub(super) struct Rings {
    start: Vec<u32>,
    outgoing: Vec<u32>,
    ends: Vec<u32>,
}

impl Rings {
    /// The rings of `vertices` points under `triangles` (every index below
    /// `vertices`).
    pub(super) fn of(vertices: usize, triangles: &[[u32; 3]]) -> Self {
        let mut start = vec![0u32; vertices + 1];
        for t in triangles {
            for &v in t {
                start[v as usize + 1] += 1;
            }
        }
        for i in 0..vertices {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut outgoing = vec![0u32; 3 * triangles.len()];
        let mut ends = vec![0u32; 3 * triangles.len()];
        for (t, &[a, b, c]) in triangles.iter().enumerate() {
            for (k, (v, w)) in [(a, b), (b, c), (c, a)].into_iter().enumerate() {
                let at = &mut fill[v as usize];
                outgoing[*at as usize] = (3 * t + k) as u32;
                ends[*at as usize] = w;
                *at += 1;
            }
        }
        Self {
            start,
            outgoing,
            ends,
        }
    }

    /// How many points.
    pub(super) fn points(&self) -> u32 {
        self.start.len() as u32 - 1
    }

    fn range(&self, v: u32) -> std::ops::Range<usize> {
        self.start[v as usize] as usize..self.start[v as usize + 1] as usize
    }

    /// `v`'s outgoing half-edges.
    pub(super) fn out(&self, v: u32) -> &[u32] {
        &self.outgoing[self.range(v)]
    }

    /// Where each of `v`'s outgoing half-edges runs: its neighbours.
    pub(super) fn around(&self, v: u32) -> &[u32] {
        &self.ends[self.range(v)]
    }

    /// The half-edge `b → a`, twin of `a → b` on a closed manifold (or
    /// [`NO_TWIN`]).
    pub(super) fn twin(&self, a: u32, b: u32) -> u32 {
        let r = self.range(b);
        match self.ends[r.clone()].iter().position(|&e| e == a) {
            Some(i) => self.outgoing[r.start + i],
            None => NO_TWIN,
        }
    }

    /// Each half-edge's twin, where its edge has exactly two half-edges
    /// wound oppositely (the pairs [`edge_pairs`] finds, less those wound
    /// the same way), else [`NO_TWIN`]; the same array however it is made.
    /// None is [`NO_TWIN`] exactly when the mesh is a closed manifold with
    /// no triangle repeating a vertex ([`Topology::is_closed_manifold`]).
    pub(super) fn twins(&self) -> Vec<u32> {
        let mut twin = vec![NO_TWIN; self.outgoing.len()];
        for a in 0..self.points() {
            let (ends, r) = (self.around(a), self.range(a));
            for (i, &b) in ends.iter().enumerate() {
                // The rule is symmetric in a and b, so each pair once,
                // from its lower point: a → b once along a's ring, b → a
                // once along b's.
                if b <= a || ends.iter().filter(|&&e| e == b).count() != 1 {
                    continue;
                }
                let back = self.range(b);
                let mut found = (0, NO_TWIN);
                for (j, &e) in self.ends[back.clone()].iter().enumerate() {
                    if e == a {
                        found = (found.0 + 1, self.outgoing[back.start + j]);
                    }
                }
                if found.0 == 1 {
                    let h = self.outgoing[r.start + i];
                    twin[h as usize] = found.1;
                    twin[found.1 as usize] = h;
                }
            }
        }
        twin
    }

    /// How many undirected edges (an edge's half-edges counted once,
    /// whichever way and however often they run; a triangle repeating a
    /// point gives that point an edge to itself): the `edges` of
    /// [`Topology::of`] counted in a pass over the rings, with no sort.
    pub(super) fn edge_count(&self) -> usize {
        let mut count = 0;
        for a in 0..self.points() {
            let ends = self.around(a);
            for (i, &b) in ends.iter().enumerate() {
                // Each end once, from the lower point, or from the higher
                // where the lower has no half-edge back.
                let first = !ends[..i].contains(&b);
                if first && (a <= b || !self.around(b).contains(&a)) {
                    count += 1;
                }
            }
        }
        count
    }
}

/// The pairs of half-edges on the edges that exactly two triangles share
/// (half-edge `3 t + k` runs from `triangles[t][k]` to the next corner),
/// however they are wound.
pub fn edge_pairs(triangles: &[[u32; 3]]) -> Vec<[u32; 2]> {
    let mut sides: Vec<(u64, u32)> = Vec::with_capacity(3 * triangles.len());
    for (t, tri) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k] as u64, tri[(k + 1) % 3] as u64);
            sides.push(((a.min(b) << 32) | a.max(b), (3 * t + k) as u32));
        }
    }
    sides.sort_unstable();
    let mut pairs = Vec::with_capacity(sides.len() / 2);
    let mut i = 0;
    while i < sides.len() {
        let mut j = i + 1;
        while j < sides.len() && sides[j].0 == sides[i].0 {
            j += 1;
        }
        if j - i == 2 {
            pairs.push([sides[i].1, sides[i + 1].1]);
        }
        i = j;
    }
    pairs
}

/// The angles between the normals of triangles sharing an edge, in
/// degrees: their mean and 95th percentile (how faceted a surface looks;
/// 0 for a plane). Edges with other than two triangles, and triangles with
/// no area, are left out.
pub fn dihedral_angles(positions: &[bevy::math::Vec3], triangles: &[[u32; 3]]) -> (f32, f32) {
    let n = positions.len();
    let normal = |t: &[u32; 3]| {
        if t.iter().any(|&v| v as usize >= n) {
            return None;
        }
        let [a, b, c] = t.map(|v| positions[v as usize]);
        (b - a).cross(c - a).try_normalize()
    };
    let normals: Vec<_> = triangles.iter().map(normal).collect();
    let mut angles: Vec<f32> = edge_pairs(triangles)
        .into_iter()
        .filter_map(|[h, g]| {
            let (p, q) = (normals[h as usize / 3]?, normals[g as usize / 3]?);
            Some(p.dot(q).clamp(-1.0, 1.0).acos().to_degrees())
        })
        .collect();
    if angles.is_empty() {
        return (0.0, 0.0);
    }
    let mean = angles.iter().sum::<f32>() / angles.len() as f32;
    angles.sort_unstable_by(f32::total_cmp);
    let p95 = angles[((angles.len() - 1) as f32 * 0.95).round() as usize];
    (mean, p95)
}
