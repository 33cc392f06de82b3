//! One Jacobi sweep of eq. 16–17 eight points at a time (AVX2 and FMA,
//! chosen at run time; every other CPU, ARM and wasm take the portable loop
//! in [`super::Sweep::run`]). A deviation in form only: each point gathers
//! its own springs (so every spring is evaluated from both ends) instead
//! of leaving a reaction at its other end, so eight points share every
//! instruction and nothing is scattered; the step, the virtual anchor and
//! the Chebyshev extrapolation happen in the same pass, while the points
//! are in registers.
//!
//! Per spring `f = max((l_p − l_r) / l_p, floor) · P` with `1 / l_p` from
//! the hardware's reciprocal square root refined by one Newton step, and
//! the coincident case (`l_p²` below `10⁻¹² l_r²`) replaced by the
//! spring's fixed push along its rest direction, as in the portable loop
//! (which differs only at exactly that length). That case is
//! rare, so a slot blends the pushes in only when one of its lanes has it
//! (a branch, not three loads and three blends on every slot); padding
//! lanes (`l_r = 0`, `l_p = 0`) never have it, and `1 / l_p` is clamped so
//! that their `l_p = 0` gives a finite nothing instead of a NaN.

use bevy::math::{Vec3, Vec3A};

/// A spring whose squared length is below this share of its squared rest
/// length has coincident ends (as in the portable loop).
pub(super) const COINCIDENT: f32 = 1e-12;

/// Every point's springs, eight points to a block (sliced ELLPACK): block
/// `b` holds points `8b..8b + 8`, and slot `s` of it the `s`-th spring of
/// each, padded with springs that exert nothing (the point itself, `k` 0).
#[derive(Clone, Debug, Default, PartialEq)]
pub(super) struct Blocks {
    /// Per block, its first slot; one more entry at the end.
    start: Vec<u32>,
    /// Per slot and lane: the spring's other end, its `k` (of this end's
    /// half-edge), rest length and coincident push (1 % of the rest length
    /// along the rest-pose direction from the other end, times `k`), per
    /// coordinate. (The push is read only where a lane is coincident.)
    other: Vec<i32>,
    k: Vec<f32>,
    rest: Vec<f32>,
    push: [Vec<f32>; 3],
    /// The points the springs join (every index is below this).
    points: usize,
}

/// One sweep's inputs and outputs.
pub(super) struct Sweep8<'a> {
    pub positions: &'a [Vec3A],
    pub virtual_world: &'a [Vec3A],
    /// Per point, `1 / Σk` (or 1 for the literal sum) and the virtual
    /// anchor's `k`.
    pub ksum: &'a [f32],
    pub anchor_k: &'a [f32],
    /// The plain Jacobi iterate.
    pub next: &'a mut [Vec3A],
    /// Chebyshev: the iterate before, overwritten with
    /// `ω (next − older) + older`.
    pub mix: Option<(&'a mut [Vec3A], f32)>,
    /// On the last iteration: the squared step below which a point settles.
    pub settle: Option<(&'a mut [bool], f32)>,
    pub floor: f32,
    /// Sleeping skin: per point its springs to the nearest point that
    /// moved, and the iterations. Only points within that many springs
    /// relax; the others keep their position (a step of nothing), and a
    /// block with none of them skips its springs.
    pub awake: Option<(&'a [u32], u32)>,
}

impl Blocks {
    /// The blocks of a skin's springs: per point `i`, its half-edges
    /// `range(i)` to `other[h]` with `k[h]` and `rest[h]`.
    pub(super) fn new(
        offsets: &[u32],
        other: &[u32],
        k: &[f32],
        rest: &[f32],
        rest_positions: &[Vec3],
    ) -> Self {
        let n = rest_positions.len();
        let mut b = Self {
            points: n,
            ..Default::default()
        };
        if offsets.len() != n + 1 || other.len() < offsets[n] as usize {
            return b;
        }
        let blocks = n.div_ceil(8);
        b.start.push(0);
        for block in 0..blocks {
            let lanes = block * 8..(block * 8 + 8).min(n);
            let width = lanes
                .clone()
                .map(|i| offsets[i + 1] - offsets[i])
                .max()
                .unwrap_or(0);
            for slot in 0..width {
                for lane in 0..8 {
                    let i = (block * 8 + lane).min(n - 1);
                    let h = offsets[i] + slot;
                    let real = lanes.contains(&(block * 8 + lane))
                        && h < offsets[i + 1]
                        && (other[h as usize] as usize) < n;
                    let (j, kk, r) = if real {
                        let h = h as usize;
                        (other[h] as usize, k[h], rest[h])
                    } else {
                        (i, 0.0, 0.0)
                    };
                    let push = if real && r > 0.0 {
                        (rest_positions[i] - rest_positions[j]).normalize_or(Vec3::X) * (0.01 * r)
                    } else {
                        Vec3::ZERO
                    };
                    b.other.push(j as i32);
                    b.k.push(kk);
                    b.rest.push(r);
                    for (c, v) in b.push.iter_mut().zip((kk * push).to_array()) {
                        c.push(v);
                    }
                }
            }
            b.start.push(b.start[block] + width);
        }
        b
    }

    /// Runs the sweep and returns its summed squared steps, when this CPU
    /// has AVX2 and FMA; `None` (nothing written) otherwise.
    pub(super) fn sweep(&self, s: &mut Sweep8) -> Option<f32> {
        let n = self.points;
        let fits = s.positions.len() == n
            && s.virtual_world.len() >= n
            && s.ksum.len() >= n
            && s.anchor_k.len() >= n
            && s.next.len() >= n
            && s.mix.as_ref().is_none_or(|(m, _)| m.len() >= n)
            && s.settle.as_ref().is_none_or(|(m, _)| m.len() >= n)
            && s.awake.as_ref().is_none_or(|(r, _)| r.len() >= n)
            && self.start.len() == n.div_ceil(8) + 1;
        if !fits || n == 0 {
            return None;
        }
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: AVX2 and FMA were detected; every slice holds the
            // points the blocks were made for (above), and every index in
            // the blocks is below that count.
            return Some(unsafe { sweep_avx2(self, s) });
        }
        None
    }

    /// The same sweep one point at a time in the blocks' order (the
    /// reference the SIMD path is tested against): the plain iterate and
    /// the summed squared steps.
    #[cfg(test)]
    pub(super) fn sweep_portable(
        &self,
        positions: &[Vec3A],
        virtual_world: &[Vec3A],
        ksum: &[f32],
        anchor_k: &[f32],
        floor: f32,
        awake: Option<(&[u32], u32)>,
    ) -> (Vec<Vec3A>, f32) {
        let n = self.points;
        let mut next = positions.to_vec();
        let mut sq = 0.0;
        for i in 0..n {
            if awake.is_some_and(|(reach, iterations)| reach[i] > iterations) {
                continue;
            }
            let (block, lane) = (i / 8, i % 8);
            let p = positions[i];
            let mut sum = Vec3A::ZERO;
            for slot in self.start[block]..self.start[block + 1] {
                let o = slot as usize * 8 + lane;
                if self.k[o] == 0.0 {
                    continue; // padding (or a spring that pulls nothing)
                }
                let d = positions[self.other[o] as usize] - p;
                let lp2 = d.length_squared();
                let rest = self.rest[o];
                sum += if lp2 < rest * rest * COINCIDENT {
                    Vec3A::new(self.push[0][o], self.push[1][o], self.push[2][o])
                } else if lp2 > 0.0 {
                    self.k[o] * (1.0 - rest / lp2.sqrt()).max(floor) * d
                } else {
                    Vec3A::ZERO
                };
            }
            sum += anchor_k[i] * (virtual_world[i] - p);
            let step = sum * ksum[i];
            let step = if step.is_finite() { step } else { Vec3A::ZERO };
            next[i] = p + step;
            sq += step.length_squared();
        }
        (next, sq)
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn sweep_avx2(b: &Blocks, s: &mut Sweep8) -> f32 {
    use std::arch::x86_64::*;
    let n = b.points;
    // Vec3A is four f32 lanes (x, y, z, padding): point i's x is float 4i.
    let base = s.positions.as_ptr() as *const f32;
    let vbase = s.virtual_world.as_ptr() as *const f32;
    let floor = _mm256_set1_ps(s.floor);
    let (one, half, three_halves) = (
        _mm256_set1_ps(1.0),
        _mm256_set1_ps(0.5),
        _mm256_set1_ps(1.5),
    );
    // Padding lanes have l_p = 0: 1 / l_p clamped to a finite value.
    let huge = _mm256_set1_ps(1e18);
    let tiny = _mm256_set1_ps(COINCIDENT);
    let zero = _mm256_setzero_ps();
    let (omega, mixing) = match &s.mix {
        Some((_, w)) => (_mm256_set1_ps(*w), *w != 1.0),
        None => (one, false),
    };
    let mut total = zero;
    let iterations = _mm256_set1_epi32(s.awake.map_or(0, |(_, k)| k.min(i32::MAX as u32) as i32));
    for block in 0..n.div_ceil(8) {
        let i0 = block * 8;
        let full = i0 + 8 <= n;
        // Lanes that relax (all but sleeping ones; lanes past the end step
        // by nothing anyway).
        let awake = match s.awake {
            None => _mm256_castsi256_ps(_mm256_set1_epi32(-1)),
            Some((reach, _)) => {
                let mut r = [u32::MAX; 8];
                let end = n.min(i0 + 8);
                r[..end - i0].copy_from_slice(&reach[i0..end]);
                // SAFETY: eight u32s. (Signed compare: a reach is a few
                // springs or `sleep::FAR`, u32::MAX like the padding,
                // which reads as −1 and is caught below.)
                let r = unsafe { _mm256_loadu_si256(r.as_ptr() as *const __m256i) };
                let far = _mm256_or_si256(
                    _mm256_cmpgt_epi32(r, iterations),
                    _mm256_cmpgt_epi32(_mm256_setzero_si256(), r),
                );
                _mm256_castsi256_ps(_mm256_xor_si256(far, _mm256_set1_epi32(-1)))
            }
        };
        let any_awake = _mm256_movemask_ps(awake) != 0;
        // SAFETY (whole block): every gathered index is below `n` (the
        // lane indices are clamped to the last point, the blocks' indices
        // were made so), the per-slot arrays hold `8 · start[last]` floats,
        // and the per-point arrays at least `n` (checked by the caller).
        unsafe {
            // The block's own points (the last repeated past the end).
            let own: [usize; 8] = std::array::from_fn(|l| (i0 + l).min(n - 1));
            let (px, py, pz) = load8(base, &own);
            let (mut sx, mut sy, mut sz) = (zero, zero, zero);
            let slots = if any_awake {
                b.start[block] as usize..b.start[block + 1] as usize
            } else {
                0..0
            };
            for slot in slots {
                let o = slot * 8;
                let io: [usize; 8] =
                    std::array::from_fn(|l| *b.other.get_unchecked(o + l) as usize);
                let (nx, ny, nz) = load8(base, &io);
                let dx = _mm256_sub_ps(nx, px);
                let dy = _mm256_sub_ps(ny, py);
                let dz = _mm256_sub_ps(nz, pz);
                let lp2 = _mm256_fmadd_ps(dx, dx, _mm256_fmadd_ps(dy, dy, _mm256_mul_ps(dz, dz)));
                let rest = _mm256_loadu_ps(b.rest.as_ptr().add(o));
                // 1 / l_p: estimate, one Newton step.
                let y = _mm256_rsqrt_ps(lp2);
                // (A NaN from l_p = 0 becomes `huge`: `min` returns its
                // second operand for a NaN.)
                let y = _mm256_min_ps(
                    _mm256_mul_ps(
                        y,
                        _mm256_fnmadd_ps(
                            _mm256_mul_ps(half, lp2),
                            _mm256_mul_ps(y, y),
                            three_halves,
                        ),
                    ),
                    huge,
                );
                // eq. 16: k (1 − l_r / l_p), the factor at least `floor`.
                let c = _mm256_max_ps(_mm256_fnmadd_ps(rest, y, one), floor);
                let kk = _mm256_loadu_ps(b.k.as_ptr().add(o));
                let kc = _mm256_mul_ps(kk, c);
                let (fx, fy, fz) = (
                    _mm256_mul_ps(kc, dx),
                    _mm256_mul_ps(kc, dy),
                    _mm256_mul_ps(kc, dz),
                );
                // Strictly below: padding (0 < 0) never is.
                let coincident = _mm256_cmp_ps::<_CMP_LT_OQ>(
                    lp2,
                    _mm256_mul_ps(_mm256_mul_ps(rest, rest), tiny),
                );
                if _mm256_movemask_ps(coincident) == 0 {
                    sx = _mm256_add_ps(sx, fx);
                    sy = _mm256_add_ps(sy, fy);
                    sz = _mm256_add_ps(sz, fz);
                } else {
                    let push = |c: usize| _mm256_loadu_ps(b.push[c].as_ptr().add(o));
                    sx = _mm256_add_ps(sx, _mm256_blendv_ps(fx, push(0), coincident));
                    sy = _mm256_add_ps(sy, _mm256_blendv_ps(fy, push(1), coincident));
                    sz = _mm256_add_ps(sz, _mm256_blendv_ps(fz, push(2), coincident));
                }
            }
            let per_point = |v: &[f32]| {
                if full {
                    _mm256_loadu_ps(v.as_ptr().add(i0))
                } else {
                    let mut t = [0.0f32; 8];
                    t[..n - i0].copy_from_slice(&v[i0..n]);
                    _mm256_loadu_ps(t.as_ptr())
                }
            };
            // Virtual anchor: l_r = 0, so Dp = k P.
            let ka = per_point(s.anchor_k);
            let (vx, vy, vz) = load8(vbase, &own);
            sx = _mm256_fmadd_ps(ka, _mm256_sub_ps(vx, px), sx);
            sy = _mm256_fmadd_ps(ka, _mm256_sub_ps(vy, py), sy);
            sz = _mm256_fmadd_ps(ka, _mm256_sub_ps(vz, pz), sz);
            let inv = per_point(s.ksum);
            let (mut tx, mut ty, mut tz) = (
                _mm256_mul_ps(sx, inv),
                _mm256_mul_ps(sy, inv),
                _mm256_mul_ps(sz, inv),
            );
            // A step that is not finite is no step (x · 0 = 0 only for
            // finite x).
            let finite = _mm256_and_ps(
                _mm256_and_ps(
                    _mm256_cmp_ps::<_CMP_EQ_OQ>(_mm256_mul_ps(tx, zero), zero),
                    _mm256_cmp_ps::<_CMP_EQ_OQ>(_mm256_mul_ps(ty, zero), zero),
                ),
                _mm256_cmp_ps::<_CMP_EQ_OQ>(_mm256_mul_ps(tz, zero), zero),
            );
            let keep = _mm256_and_ps(finite, awake);
            tx = _mm256_and_ps(tx, keep);
            ty = _mm256_and_ps(ty, keep);
            tz = _mm256_and_ps(tz, keep);
            let moved = _mm256_fmadd_ps(tx, tx, _mm256_fmadd_ps(ty, ty, _mm256_mul_ps(tz, tz)));
            // Lanes past the last point step by nothing (k 0): no mask.
            total = _mm256_add_ps(total, moved);
            // eq. 17.
            let (qx, qy, qz) = (
                _mm256_add_ps(px, tx),
                _mm256_add_ps(py, ty),
                _mm256_add_ps(pz, tz),
            );
            let put = |dst: &mut [Vec3A], x, y, z| {
                if full {
                    store_vec3a(dst.as_mut_ptr().add(i0) as *mut f32, x, y, z);
                } else {
                    let mut t = [Vec3A::ZERO; 8];
                    store_vec3a(t.as_mut_ptr() as *mut f32, x, y, z);
                    dst[i0..n].copy_from_slice(&t[..n - i0]);
                }
            };
            put(&mut *s.next, qx, qy, qz);
            if let Some((older, _)) = &mut s.mix {
                let older: &mut [Vec3A] = older;
                if mixing {
                    // q_{k+1} = ω (Jacobi(q_k) − q_{k−1}) + q_{k−1}.
                    let (ox, oy, oz) = load8(older.as_ptr() as *const f32, &own);
                    put(
                        older,
                        _mm256_fmadd_ps(omega, _mm256_sub_ps(qx, ox), ox),
                        _mm256_fmadd_ps(omega, _mm256_sub_ps(qy, oy), oy),
                        _mm256_fmadd_ps(omega, _mm256_sub_ps(qz, oz), oz),
                    );
                } else {
                    // ω = 1: the plain iterate itself.
                    put(older, qx, qy, qz);
                }
            }
            if let Some((settled, settle)) = &mut s.settle {
                let still =
                    _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(moved, _mm256_set1_ps(*settle)));
                // Only points that relaxed settle (or not).
                let relaxed = _mm256_movemask_ps(awake);
                for (l, flag) in settled[i0..n.min(i0 + 8)].iter_mut().enumerate() {
                    if relaxed & (1 << l) != 0 {
                        *flag = still & (1 << l) != 0;
                    }
                }
            }
        }
    }
    let mut lanes = [0.0f32; 8];
    // SAFETY: eight floats.
    unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), total) };
    lanes.iter().sum()
}

/// The `Vec3A`s at `base` (four floats each) with indices `at`, as (x, y,
/// z) lanes: eight 16-byte loads and a transpose, cheaper than three
/// gathers of eight.
///
/// # Safety
/// AVX must be available and every `base + 4 · at[l]` valid for 4 floats.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn load8(
    base: *const f32,
    at: &[usize; 8],
) -> (
    std::arch::x86_64::__m256,
    std::arch::x86_64::__m256,
    std::arch::x86_64::__m256,
) {
    use std::arch::x86_64::*;
    // SAFETY: the caller's.
    unsafe {
        let row = |l: usize| _mm_loadu_ps(base.add(4 * at[l]));
        let a0 = _mm256_insertf128_ps::<1>(_mm256_castps128_ps256(row(0)), row(4)); // p0 | p4
        let a1 = _mm256_insertf128_ps::<1>(_mm256_castps128_ps256(row(1)), row(5));
        let a2 = _mm256_insertf128_ps::<1>(_mm256_castps128_ps256(row(2)), row(6));
        let a3 = _mm256_insertf128_ps::<1>(_mm256_castps128_ps256(row(3)), row(7));
        let t0 = _mm256_unpacklo_ps(a0, a1); // x0 x1 y0 y1 | x4 x5 y4 y5
        let t1 = _mm256_unpacklo_ps(a2, a3); // x2 x3 y2 y3 | x6 x7 y6 y7
        let t2 = _mm256_unpackhi_ps(a0, a1); // z0 z1 w0 w1 | z4 z5 w4 w5
        let t3 = _mm256_unpackhi_ps(a2, a3);
        (
            _mm256_shuffle_ps::<0x44>(t0, t1),
            _mm256_shuffle_ps::<0xEE>(t0, t1),
            _mm256_shuffle_ps::<0x44>(t2, t3),
        )
    }
}

/// Eight (x, y, z) lanes stored as eight `Vec3A` from `d` on.
///
/// # Safety
/// AVX must be available and `d` valid for 32 floats.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn store_vec3a(
    d: *mut f32,
    x: std::arch::x86_64::__m256,
    y: std::arch::x86_64::__m256,
    z: std::arch::x86_64::__m256,
) {
    use std::arch::x86_64::*;
    let zero = _mm256_setzero_ps();
    let t0 = _mm256_unpacklo_ps(x, y); // x0 y0 x1 y1 | x4 y4 x5 y5
    let t1 = _mm256_unpackhi_ps(x, y); // x2 y2 x3 y3 | x6 y6 x7 y7
    let t2 = _mm256_unpacklo_ps(z, zero); // z0 0 z1 0 | z4 0 z5 0
    let t3 = _mm256_unpackhi_ps(z, zero);
    let v0 = _mm256_shuffle_ps::<0x44>(t0, t2); // p0 | p4
    let v1 = _mm256_shuffle_ps::<0xEE>(t0, t2); // p1 | p5
    let v2 = _mm256_shuffle_ps::<0x44>(t1, t3); // p2 | p6
    let v3 = _mm256_shuffle_ps::<0xEE>(t1, t3); // p3 | p7
    // SAFETY: the caller's.
    unsafe {
        _mm256_storeu_ps(d, _mm256_permute2f128_ps::<0x20>(v0, v1));
        _mm256_storeu_ps(d.add(8), _mm256_permute2f128_ps::<0x20>(v2, v3));
        _mm256_storeu_ps(d.add(16), _mm256_permute2f128_ps::<0x31>(v0, v1));
        _mm256_storeu_ps(d.add(24), _mm256_permute2f128_ps::<0x31>(v2, v3));
    }
}
