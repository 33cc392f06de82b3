//! The spring forces of eq. 16 eight at a time (AVX2 and FMA, chosen at run
//! time; every other CPU, ARM and wasm take the portable loop in
//! [`super::Sweep::run`]). A deviation in form only: the same force per
//! spring, computed for all springs before the points step instead of
//! inside the points' pass, so eight springs share each instruction.
//!
//! Per spring `f = max((l_p − l_r) / l_p, floor) · P` with `1 / l_p` from
//! the hardware's reciprocal square root refined by one Newton step, and
//! the coincident case (`l_p² ≤ 10⁻¹² l_r²`) replaced by the spring's fixed
//! push along its rest direction, as in the portable loop.

use super::Spring;
use bevy::math::{Vec3, Vec3A};

/// The springs as structure-of-arrays, padded to a multiple of eight with
/// springs that exert nothing (both ends point 0, rest 0).
#[derive(Clone, Debug, Default, PartialEq)]
pub(super) struct Lanes {
    a: Vec<i32>,
    b: Vec<i32>,
    rest: Vec<f32>,
    /// The coincident push (1 % of the rest length along the rest-pose
    /// direction from the other end), per coordinate.
    push: [Vec<f32>; 3],
    /// Real springs (the rest is padding).
    pub(super) len: usize,
    /// The points the springs join (every index is below this).
    points: usize,
}

impl Lanes {
    /// The lanes of `springs` (`first`: per point, its springs' start).
    pub(super) fn new(first: &[u32], springs: &[Spring], rest_positions: &[Vec3]) -> Self {
        let mut l = Self {
            len: springs.len(),
            points: rest_positions.len(),
            ..Default::default()
        };
        for i in 0..first.len().saturating_sub(1) {
            for s in &springs[first[i] as usize..first[i + 1] as usize] {
                l.a.push(i as i32);
                l.b.push(s.other as i32);
                l.rest.push(s.rest);
                let push = if s.rest > 0.0 {
                    (rest_positions[i] - rest_positions[s.other as usize]).normalize_or(Vec3::X)
                        * (0.01 * s.rest)
                } else {
                    Vec3::ZERO
                };
                for (c, v) in l.push.iter_mut().zip(push.to_array()) {
                    c.push(v);
                }
            }
        }
        let padded = l.a.len().div_ceil(8) * 8;
        l.a.resize(padded, 0);
        l.b.resize(padded, 0);
        l.rest.resize(padded, 0.0);
        for c in &mut l.push {
            c.resize(padded, 0.0);
        }
        l
    }

    /// Writes every spring's force (without `k`) into `out` (resized to
    /// the padded count) and returns true, when this CPU has AVX2 and FMA;
    /// false (nothing written) otherwise.
    pub(super) fn forces(&self, positions: &[Vec3A], floor: f32, out: &mut Vec<Vec3A>) -> bool {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // Every index is below `points` (the springs were made from a
            // skin of that many points).
            if positions.len() >= self.points {
                out.resize(self.a.len(), Vec3A::ZERO);
                // SAFETY: AVX2 and FMA were detected; indices are in
                // bounds (above) and `out` holds the padded count.
                unsafe { forces_avx2(self, positions, floor, out) };
                return true;
            }
        }
        let _ = (positions, floor, out);
        false
    }

    /// The same forces one at a time (the reference the SIMD path is
    /// tested against).
    #[cfg(test)]
    pub(super) fn forces_portable(&self, positions: &[Vec3A], floor: f32) -> Vec<Vec3A> {
        (0..self.a.len())
            .map(|s| {
                let d = positions[self.b[s] as usize] - positions[self.a[s] as usize];
                let lp2 = d.length_squared();
                let rest = self.rest[s];
                if lp2 > rest * rest * 1e-12 {
                    let c = 1.0 - rest / lp2.sqrt();
                    c.max(floor) * d
                } else {
                    Vec3A::new(self.push[0][s], self.push[1][s], self.push[2][s])
                }
            })
            .collect()
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn forces_avx2(l: &Lanes, positions: &[Vec3A], floor: f32, out: &mut [Vec3A]) {
    use std::arch::x86_64::*;
    // Vec3A is four f32 lanes (x, y, z, padding): point i's x is float 4i.
    let base = positions.as_ptr() as *const f32;
    let floor = _mm256_set1_ps(floor);
    let (one, half, three_halves) = (
        _mm256_set1_ps(1.0),
        _mm256_set1_ps(0.5),
        _mm256_set1_ps(1.5),
    );
    let tiny = _mm256_set1_ps(1e-12);
    let dst = out.as_mut_ptr() as *mut f32;
    let mut s = 0;
    while s < l.a.len() {
        // SAFETY (whole block): `s + 8 <= padded length` of every lane
        // array and of `out`; gathered indices were checked by the caller.
        unsafe {
            let ia = _mm256_slli_epi32::<2>(_mm256_loadu_si256(l.a.as_ptr().add(s) as *const _));
            let ib = _mm256_slli_epi32::<2>(_mm256_loadu_si256(l.b.as_ptr().add(s) as *const _));
            let dx = _mm256_sub_ps(
                _mm256_i32gather_ps::<4>(base, ib),
                _mm256_i32gather_ps::<4>(base, ia),
            );
            let dy = _mm256_sub_ps(
                _mm256_i32gather_ps::<4>(base.add(1), ib),
                _mm256_i32gather_ps::<4>(base.add(1), ia),
            );
            let dz = _mm256_sub_ps(
                _mm256_i32gather_ps::<4>(base.add(2), ib),
                _mm256_i32gather_ps::<4>(base.add(2), ia),
            );
            let lp2 = _mm256_fmadd_ps(dx, dx, _mm256_fmadd_ps(dy, dy, _mm256_mul_ps(dz, dz)));
            let rest = _mm256_loadu_ps(l.rest.as_ptr().add(s));
            // 1 / l_p: estimate, one Newton step.
            let y = _mm256_rsqrt_ps(lp2);
            let y = _mm256_mul_ps(
                y,
                _mm256_fnmadd_ps(_mm256_mul_ps(half, lp2), _mm256_mul_ps(y, y), three_halves),
            );
            // eq. 16 without k: c = 1 − l_r / l_p, at least `floor`.
            let c = _mm256_max_ps(_mm256_fnmadd_ps(rest, y, one), floor);
            let coincident =
                _mm256_cmp_ps::<_CMP_LE_OQ>(lp2, _mm256_mul_ps(_mm256_mul_ps(rest, rest), tiny));
            let fx = _mm256_blendv_ps(
                _mm256_mul_ps(c, dx),
                _mm256_loadu_ps(l.push[0].as_ptr().add(s)),
                coincident,
            );
            let fy = _mm256_blendv_ps(
                _mm256_mul_ps(c, dy),
                _mm256_loadu_ps(l.push[1].as_ptr().add(s)),
                coincident,
            );
            let fz = _mm256_blendv_ps(
                _mm256_mul_ps(c, dz),
                _mm256_loadu_ps(l.push[2].as_ptr().add(s)),
                coincident,
            );
            store_vec3a(dst.add(4 * s), fx, fy, fz);
        }
        s += 8;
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
