//! The spring tables relaxation reads (§3.8: the skin–skin and anchor
//! edges, eq. 16), in the Gauss–Seidel order, and one Jacobi sweep over
//! them (eq. 17).

use super::*;

/// What relaxation reads from a skin and never changes while it moves:
/// every skin–skin spring once (lower end first, in the order of the
/// adjacency, with both ends' constants and the rest length packed so the
/// loop reads them in order), each point's `1 / Σk`, and the ellipsoids the
/// points are anchored to. Built once per skin ([`Skin::changed`] drops it
/// after an edit) and shared by every animal wearing the skin.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SpringTable {
    /// Per point, where its springs (to higher points) start; `n + 1`.
    pub(super) first: Vec<u32>,
    pub(super) springs: Vec<Spring>,
    /// Per point, 1 / the total `k` of its springs and its virtual anchor
    /// (0 when that is 0): what [`SpringSum::Normalized`] multiplies by.
    pub(super) inv_ksum: Vec<f32>,
    /// The ellipsoids points are anchored to, ascending (a model's anatomy
    /// has hundreds no point uses; their frames are never built).
    pub(super) anchors: Vec<u32>,
    /// Per point, its ellipsoid's index in `anchors`.
    pub(super) slot: Vec<u32>,
    /// Every point's springs, eight points to a block (the SIMD sweep).
    pub(super) blocks: simd::Blocks,
    /// The same in the Gauss–Seidel order.
    pub(super) colored: Colored,
    /// Below this RMS step (4 f32 epsilons of the rest bounding-box
    /// diagonal) a residual is rounding noise.
    pub(super) noise: f32,
    /// Every triangle names points of the skin.
    pub(super) triangles_valid: bool,
    /// [`Skin::follow`] grouped by each point's number of terms.
    pub(super) follow: FollowGroups,
    /// Each point's triangles, eight points to a block (the SIMD normals).
    pub(super) corners: simd::Corners,
    /// A bound on the spectral radius of the (normalised) Jacobi
    /// iteration: the largest share of a point's total `k` held by its
    /// skin–skin springs, `max Σk_edges / (Σk_edges + k_anchor)`
    /// (Gershgorin: every eigenvalue of the linearised step lies within
    /// it). What the Chebyshev weights are made from.
    pub(super) rho: f32,
    /// The skin's vertex and half-edge counts it was made for.
    pub(super) made_for: (usize, usize),
}

/// The skin's points in the Gauss–Seidel order ([`SweepOrder::GaussSeidel`])
/// and what a sweep reads in that order.
#[derive(Clone, Debug, Default, PartialEq)]
pub(super) struct Colored {
    /// Per place in the order, the point there: by colour, and within a
    /// colour by index (neighbouring points of a mesh are near in index
    /// more often than not).
    pub(super) order: Vec<u32>,
    /// The springs, eight places to a block.
    pub(super) blocks: simd::Blocks,
    /// `1 / Σk` and the virtual anchors' `k`, by place.
    pub(super) inv_ksum: Vec<f32>,
    pub(super) anchor_k: Vec<f32>,
    /// Colours used.
    pub(super) colors: u32,
}

impl Colored {
    /// A greedy colouring of the skin's edges (each point the lowest colour
    /// none of its lower neighbours has) and the order it gives.
    pub(super) fn new(skin: &Skin, inv_ksum: &[f32]) -> Self {
        let n = skin.len();
        let adj = &skin.adjacency;
        if adj.offsets.len() != n + 1 {
            return Self::default();
        }
        let color = greedy_colors(skin);
        // Within a colour by valence: a block's eight points then have as
        // many springs each, so it pads few slots (the cat: 19 % of its
        // slots were padding, 0.6 % so). Points of a colour never read
        // each other, so only a block spanning two colours sees the
        // order within them.
        let mut order: Vec<u32> = (0..n as u32).collect();
        order.sort_by_key(|&i| (color[i as usize], adj.range(i as usize).len(), i));
        let by_place = |v: &[f32]| -> Vec<f32> {
            order
                .iter()
                .map(|&i| v.get(i as usize).copied().unwrap_or(0.0))
                .collect()
        };
        Self {
            blocks: simd::Blocks::new(
                &adj.offsets,
                &adj.neighbors,
                &skin.edge_stiffness,
                &skin.rest_length,
                &skin.rest_positions,
                Some(&order),
                simd::Fans::new(&adj.offsets, &adj.neighbors, &skin.triangles).as_ref(),
            ),
            inv_ksum: by_place(inv_ksum),
            anchor_k: by_place(&skin.anchor_stiffness),
            colors: color.iter().map(|&c| c + 1).max().unwrap_or(0),
            order,
        }
    }
}

/// A greedy colouring of the skin's edges: each point the lowest colour
/// none of its lower neighbours has (no edge joins two points of one
/// colour). The Gauss–Seidel order's, on the CPU and the GPU.
pub(crate) fn greedy_colors(skin: &Skin) -> Vec<u32> {
    let n = skin.len();
    let adj = &skin.adjacency;
    let mut color = vec![u32::MAX; n];
    if adj.offsets.len() != n + 1 {
        return color;
    }
    let mut taken = Vec::new();
    for i in 0..n {
        taken.clear();
        taken.resize(adj.range(i).len() + 1, false);
        for h in adj.range(i) {
            let c = color.get(adj.neighbors[h] as usize).copied();
            if let Some(c) = c.filter(|&c| (c as usize) < taken.len()) {
                taken[c as usize] = true;
            }
        }
        color[i] = taken.iter().position(|t| !t).unwrap_or(taken.len()) as u32;
    }
    color
}

/// One spring as the loop reads it, from its lower end.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct Spring {
    pub(super) other: u32,
    pub(super) rest: f32,
    /// `k` of the lower end's half-edge, and of the other's.
    pub(super) k: f32,
    pub(super) k_other: f32,
}

impl SpringTable {
    /// The table of `skin` as it is now.
    pub fn new(skin: &Skin) -> Self {
        let n = skin.len();
        let (k, rest) = (&skin.edge_stiffness, &skin.rest_length);
        let mut t = Self {
            made_for: (n, skin.adjacency.neighbors.len()),
            ..Default::default()
        };
        let mut ksum: Vec<f32> = (0..n)
            .map(|i| skin.anchor_stiffness.get(i).copied().unwrap_or(0.0))
            .collect();
        for i in 0..n {
            t.first.push(t.springs.len() as u32);
            for h in skin.adjacency.range(i) {
                let j = skin.adjacency.neighbors[h];
                if (j as usize) > i {
                    let back = skin.reverse[h] as usize;
                    let s = Spring {
                        other: j,
                        rest: rest[h],
                        k: k[h],
                        k_other: k[back],
                    };
                    ksum[i] += s.k;
                    ksum[j as usize] += s.k_other;
                    t.springs.push(s);
                }
            }
        }
        t.first.push(t.springs.len() as u32);
        t.inv_ksum = ksum
            .iter()
            .map(|&k| if k > 0.0 { 1.0 / k } else { 0.0 })
            .collect();
        t.rho = ksum
            .iter()
            .zip(&skin.anchor_stiffness)
            .map(|(&total, &anchor)| {
                if total > 0.0 {
                    ((total - anchor) / total).clamp(0.0, 1.0)
                } else {
                    0.0
                }
            })
            .fold(0.0, f32::max);
        t.anchors = skin.ellipsoid.clone();
        t.anchors.sort_unstable();
        t.anchors.dedup();
        t.slot = skin
            .ellipsoid
            .iter()
            .map(|e| t.anchors.binary_search(e).unwrap_or(0) as u32)
            .collect();
        t.blocks = simd::Blocks::new(
            &skin.adjacency.offsets,
            &skin.adjacency.neighbors,
            k,
            rest,
            &skin.rest_positions,
            None,
            None,
        );
        t.colored = Colored::new(skin, &t.inv_ksum);
        let (lo, hi) = crate::skin::point_bounds(&skin.rest_positions);
        t.noise = if n > 0 {
            4.0 * f32::EPSILON * (hi - lo).length()
        } else {
            0.0
        };
        t.triangles_valid = skin.triangles.iter().flatten().all(|&v| (v as usize) < n);
        t.follow = FollowGroups::new(skin);
        t.corners = simd::Corners::new(n, &skin.triangles);
        t
    }

    /// Whether it was made for a skin of this shape (an edit that forgot
    /// [`Skin::changed`] and changed the counts is caught here).
    pub fn fits(&self, skin: &Skin) -> bool {
        self.made_for == (skin.len(), skin.adjacency.neighbors.len())
            && self.slot.len() == skin.ellipsoid.len()
    }

    /// The skin's own table, or (after an edit that changed the counts and
    /// forgot [`Skin::changed`]) a fresh one.
    pub(super) fn of(skin: &Skin) -> std::borrow::Cow<'_, SpringTable> {
        match skin.spring_table() {
            t if t.fits(skin) => std::borrow::Cow::Borrowed(t),
            _ => std::borrow::Cow::Owned(SpringTable::new(skin)),
        }
    }

    /// The ellipsoids the skin's points are anchored to, ascending.
    pub fn anchor_ellipsoids(&self) -> &[u32] {
        &self.anchors
    }

    /// Per point, its anchor ellipsoid's place in
    /// [`Self::anchor_ellipsoids`].
    pub fn slots(&self) -> &[u32] {
        &self.slot
    }

    /// Per point, `1 / Σk` over its springs and virtual anchor (0 when that
    /// is 0): what the normalised sum multiplies by.
    pub fn inv_ksum(&self) -> &[f32] {
        &self.inv_ksum
    }

    /// Colours of the Gauss–Seidel order ([`SweepOrder::GaussSeidel`]): no
    /// edge joins two points of one colour.
    pub fn colors(&self) -> u32 {
        self.colored.colors
    }
}

/// `1 / sqrt(x)` for `x > 0`: the hardware estimate refined by one Newton
/// step where there is one (relative error about 2e-7 against the exact
/// form, tested), else the exact form. Saves a square root and a divide on
/// every spring.
#[inline(always)]
pub(super) fn inv_sqrt(x: f32) -> f32 {
    #[cfg(any(
        target_arch = "x86_64",
        all(target_arch = "x86", target_feature = "sse")
    ))]
    {
        #[cfg(target_arch = "x86")]
        use std::arch::x86::{_mm_cvtss_f32, _mm_rsqrt_ss, _mm_set_ss};
        #[cfg(target_arch = "x86_64")]
        use std::arch::x86_64::{_mm_cvtss_f32, _mm_rsqrt_ss, _mm_set_ss};
        // SAFETY: SSE is part of every x86_64 target (and required above
        // for x86).
        #[expect(unsafe_code, reason = "the SSE reciprocal square root")]
        let y = unsafe { _mm_cvtss_f32(_mm_rsqrt_ss(_mm_set_ss(x))) };
        y * (1.5 - 0.5 * x * y * y)
    }
    #[cfg(not(any(
        target_arch = "x86_64",
        all(target_arch = "x86", target_feature = "sse")
    )))]
    {
        1.0 / x.sqrt()
    }
}

/// One Jacobi iteration's inputs and outputs, as slices held locally: the
/// compiler cannot tell that writes through one vector leave the others'
/// pointers alone, and would reload them on every spring.
pub(super) struct Sweep<'a> {
    pub(super) positions: &'a [Vec3A],
    pub(super) next: &'a mut [Vec3A],
    pub(super) acc: &'a mut [Vec3A],
    pub(super) ksum: &'a [f32],
    pub(super) virtual_world: &'a [Vec3A],
    pub(super) springs: &'a SpringTable,
    pub(super) anchor_k: &'a [f32],
    pub(super) rest_positions: &'a [Vec3],
    pub(super) reach: &'a [u32],
    pub(super) settled: &'a mut [bool],
    pub(super) floor: f32,
    pub(super) iterations: u32,
    /// On the last iteration, the squared step below which a point settles.
    pub(super) settle: Option<f32>,
}

impl Sweep<'_> {
    /// One pass: a point's springs to higher points are summed here and
    /// their reactions left at those points; by the time the pass reaches a
    /// point, every spring to a lower point has left its share, so the point
    /// steps at once (eq. 17). Returns the summed squared steps.
    pub(super) fn run<const REACH: bool, const SETTLE: bool>(&mut self) -> f32 {
        let (positions, acc, next) = (self.positions, &mut *self.acc, &mut *self.next);
        let (packed, first) = (&self.springs.springs[..], &self.springs.first[..]);
        let floor = self.floor;
        let mut sq = 0.0f32;
        for i in 0..positions.len() {
            let p = positions[i];
            let r = if REACH { self.reach[i] } else { 0 };
            if REACH && r > self.iterations + 1 {
                acc[i] = Vec3A::ZERO;
                next[i] = p;
                continue;
            }
            let mut sum = std::mem::take(&mut acc[i]);
            let range = first[i] as usize..first[i + 1] as usize;
            for s in &packed[range] {
                let b = s.other as usize;
                let d = positions[b] - p;
                let lp2 = d.length_squared();
                let f = if lp2 > s.rest * s.rest * simd::COINCIDENT {
                    // eq. 16 without k: (l_p − l_r) / l_p.
                    let c = 1.0 - s.rest * inv_sqrt(lp2);
                    // `max` without its NaN case: lp > 0 here.
                    (if c > floor { c } else { floor }) * d
                } else if s.rest > 0.0 {
                    // Coincident: apart by 1 % of the rest length along the
                    // rest-pose direction ("a small amount in a set
                    // direction").
                    Vec3A::from(
                        (self.rest_positions[i] - self.rest_positions[b]).normalize_or(Vec3::X),
                    ) * (0.01 * s.rest)
                } else {
                    continue;
                };
                sum += s.k * f;
                acc[b] -= s.k_other * f;
            }
            if REACH && r > self.iterations {
                // Its springs counted for its neighbours; it stays.
                next[i] = p;
                continue;
            }
            // Virtual anchor: l_r = 0, so Dp = k P (zero when l_p = 0).
            sum += self.anchor_k[i] * (self.virtual_world[i] - p);
            let step = sum * self.ksum[i];
            let step = if step.is_finite() { step } else { Vec3A::ZERO };
            next[i] = p + step; // eq. 17
            let moved = step.length_squared();
            sq += moved;
            if SETTLE && let Some(settle) = self.settle {
                self.settled[i] = moved <= settle;
            }
        }
        sq
    }
}

/// What every sweep of one frame's relaxation shares.
pub(super) struct Pass<'a> {
    pub(super) table: &'a SpringTable,
    pub(super) floor: f32,
    pub(super) sleeping: bool,
    pub(super) all_awake: bool,
    pub(super) iterations: u32,
}
