//! Jiggle: skin points with mass and damping that lag and overshoot the
//! quasi-static skin of §3.8 (secondary motion, beyond the paper).
//!
//! The paper's skin is quasi-static: each frame it relaxes to the
//! springs' equilibrium about the anatomy's new pose, so a belly stops the
//! instant the body does. Here each point's displayed position `y` is a
//! damped oscillator about its relaxed position `x` (what §3.8 computes,
//! still stored back into the ellipsoid frames as before, so relaxation is
//! unchanged): `ÿ = −ω² (y − x) − 2ζω (ẏ − ẋ)`, with `ω² = S k / m`
//! ([`JIGGLE_STIFFNESS`] `S`, the point's virtual-anchor `k` of §3.7, its
//! mass `m`) and damping ratio `ζ`. Damping acts on the velocity relative to
//! `x`, so skin carried at a steady speed does not trail behind: only
//! acceleration (a swing starting or stopping) sets it moving.
//!
//! Between two frames `x` is taken to move at a constant speed, so the
//! offset `e = y − x` obeys the homogeneous equation and is advanced by its
//! exact solution over the frame, whatever its length; at each frame the
//! change of `x`'s speed enters as a jump of `ė`. That makes the motion
//! independent of the frame rate up to how finely the relaxed skin is
//! sampled (tested at 30, 60 and 144 frames a second), unconditionally
//! stable for every `k`, `m` and `ζ ≥ 0`, and its energy never grows once
//! the body stops (tested). This stands in for the fixed timestep with
//! substeps the issue suggested: the same independence of the render rate,
//! with no substep count to tune and no error from one.

#[cfg(test)]
mod tests;

use crate::skin::Skin;
use bevy::math::Vec3;
use bevy::reflect::Reflect;

/// `S` of `ω² = S k / m`, in s⁻²: with `k = 1` and `m = 1` a point rings at
/// 16 Hz, skin close on the tissue, which lags a fast paw by millimetres; a
/// loose belly's (the cat's `k` 0.15, mass 3) at 3.6 Hz.
pub const JIGGLE_STIFFNESS: f32 = 10000.0;

/// A point's default mass (relative: 1 is the default skin; larger jiggles
/// slower and farther).
pub const DEFAULT_MASS: f32 = 1.0;

/// A point's default damping ratio `ζ` (0 rings for ever, 1 is critical):
/// a swing's overshoot dies within about half a second at 4 Hz.
pub const DEFAULT_DAMPING: f32 = 0.3;

/// The least `k / m` a point springs back with, so a point with no
/// virtual-anchor stiffness (`k = 0`) still returns to its skin.
pub const MIN_STIFFNESS_PER_MASS: f32 = 0.02;

/// In metres: a relaxed point that moves farther than this in one frame (a
/// teleport, a clip jumping back to its start), or an offset that grows
/// past it, puts the point back on the skin at rest.
pub const MAX_OFFSET: f32 = 0.5;

/// Per-point settings and state of a jiggling skin.
#[derive(Clone, Debug, Default, PartialEq, Reflect)]
pub struct JiggleState {
    /// Per point: `y − x`, its displayed offset from the relaxed skin.
    pub offset: Vec<Vec3>,
    /// Per point: `ė`, the offset's rate.
    pub rate: Vec<Vec3>,
    /// Per point: `x` at the last frame, and its speed then.
    relaxed: Vec<Vec3>,
    speed: Vec<Vec3>,
    /// Per point: the index of its `(ω, ζ)` in `kinds` (points share them
    /// segment by segment, so the frame's propagators are few).
    kind: Vec<u32>,
    kinds: Vec<(f32, f32)>,
    /// Per kind, the propagator of the last frame length.
    #[reflect(ignore)]
    steps: Vec<[f32; 4]>,
    step_dt: f32,
    primed: bool,
    #[reflect(ignore)]
    scratch: Vec<Vec3>,
}

impl JiggleState {
    /// The state of `skin`, at rest: its points' masses and damping
    /// ([`Skin::mass`], [`Skin::damping`]) and anchor `k`.
    pub fn new(skin: &Skin) -> Self {
        let n = skin.len();
        let mut omega: Vec<f32> = (0..n)
            .map(|v| {
                let m = skin.mass_of(v).max(1e-6);
                let k = skin
                    .anchor_stiffness
                    .get(v)
                    .copied()
                    .unwrap_or(1.0)
                    .max(0.0);
                (JIGGLE_STIFFNESS * (k / m).max(MIN_STIFFNESS_PER_MASS)).sqrt()
            })
            .collect();
        let mut zeta: Vec<f32> = (0..n).map(|v| skin.damping_of(v).max(0.0)).collect();
        // Where settings change from one segment to the next (a heavy belly
        // beside a light neck), neighbours ringing at different rates would
        // shear the skin into a crease: the settings fade over a few edges
        // instead, then are rounded (5 % steps of ω, 0.02 of ζ) so that
        // points still share few propagators.
        for field in [&mut omega, &mut zeta] {
            smooth(skin, field, SETTING_FADE);
        }
        let mut kinds: Vec<(f32, f32)> = Vec::new();
        let mut kind = Vec::with_capacity(n);
        for v in 0..n {
            let w = 1.05f32.powf((omega[v].ln() / 1.05f32.ln()).round());
            let key = (w, (zeta[v] * 50.0).round() / 50.0);
            let i = match kinds.iter().position(|&c| c == key) {
                Some(i) => i,
                None => {
                    kinds.push(key);
                    kinds.len() - 1
                }
            };
            kind.push(i as u32);
        }
        Self {
            offset: vec![Vec3::ZERO; n],
            rate: vec![Vec3::ZERO; n],
            relaxed: Vec::new(),
            speed: vec![Vec3::ZERO; n],
            kind,
            kinds,
            steps: Vec::new(),
            step_dt: f32::NAN,
            primed: false,
            scratch: Vec::new(),
        }
    }

    /// Forgets the motion: the next [`JiggleState::step`] only records the
    /// relaxed skin, as the first one does.
    pub fn reset(&mut self) {
        self.primed = false;
    }

    /// Whether this state belongs to a skin of `n` points.
    pub fn fits(&self, n: usize) -> bool {
        self.kind.len() == n
    }

    /// Advances the offsets by `dt` seconds, `positions` being the relaxed
    /// skin of this frame, and writes the displayed skin over them. The
    /// first frame (and any frame with `dt` not positive and finite) only
    /// records the relaxed skin; a point that jumped, or whose offset went
    /// past [`MAX_OFFSET`] or is not finite, is reset to rest.
    pub fn step(&mut self, skin: &Skin, positions: &mut [Vec3], dt: f32) {
        if !self.fits(positions.len()) {
            return;
        }
        if !self.primed || self.relaxed.len() != positions.len() {
            self.relaxed = positions.to_vec();
            self.offset.iter_mut().for_each(|e| *e = Vec3::ZERO);
            self.rate.iter_mut().for_each(|e| *e = Vec3::ZERO);
            self.speed.iter_mut().for_each(|e| *e = Vec3::ZERO);
            self.primed = true;
            return;
        }
        if !(dt.is_finite() && dt > 0.0) {
            for (p, e) in positions.iter_mut().zip(&self.offset) {
                *p += *e;
            }
            return;
        }
        if dt != self.step_dt {
            self.steps = self
                .kinds
                .iter()
                .map(|&(w, z)| propagator(w, z, dt))
                .collect();
            self.step_dt = dt;
        }
        let inv = 1.0 / dt;
        for (i, p) in positions.iter_mut().enumerate() {
            let x = *p;
            let speed = (x - self.relaxed[i]) * inv;
            // ẏ is continuous: a change of ẋ is the opposite change of ė.
            let rate = self.rate[i] - (speed - self.speed[i]);
            let [a, b, c, d] = self.steps[self.kind[i] as usize];
            let e0 = self.offset[i];
            let mut e = a * e0 + b * rate;
            let mut r = c * e0 + d * rate;
            let mut speed = speed;
            let jump = (x - self.relaxed[i]).length_squared() > MAX_OFFSET * MAX_OFFSET;
            if jump
                || !(e.is_finite() && r.is_finite())
                || e.length_squared() > MAX_OFFSET * MAX_OFFSET
            {
                // A jump, not a swing: back on the skin, at rest.
                (e, r, speed) = (Vec3::ZERO, Vec3::ZERO, Vec3::ZERO);
            }
            self.offset[i] = e;
            self.rate[i] = r;
            self.relaxed[i] = x;
            self.speed[i] = if speed.is_finite() { speed } else { Vec3::ZERO };
        }
        // The skin's own springs resist neighbours swinging apart: offsets
        // and their rates diffuse over the edges, at a rate per second (so
        // the same at any frame rate), which keeps a fast swing from
        // shearing the skin into creases.
        let alpha = 1.0 - (-dt / OFFSET_FADE_TIME).exp();
        diffuse(skin, &mut self.offset, &mut self.scratch, alpha);
        diffuse(skin, &mut self.rate, &mut self.scratch, alpha);
        for ((p, e), x) in positions.iter_mut().zip(&self.offset).zip(&self.relaxed) {
            *p = *x + *e;
        }
    }

    /// The oscillators' energy per unit mass, summed: `½ Σ (|ė|² + ω² |e|²)`
    /// (relative to the relaxed skin; it never grows while that is still).
    pub fn energy(&self) -> f32 {
        self.offset
            .iter()
            .zip(&self.rate)
            .zip(&self.kind)
            .map(|((e, r), &k)| {
                let w = self.kinds[k as usize].0;
                0.5 * (r.length_squared() + w * w * e.length_squared())
            })
            .sum()
    }

    /// The largest displayed offset from the relaxed skin (metres).
    pub fn max_offset(&self) -> f32 {
        self.offset.iter().map(|e| e.length()).fold(0.0, f32::max)
    }
}

/// Passes over the skin's edges that fade jiggle settings from one segment
/// into the next ([`JiggleState::new`]).
pub const SETTING_FADE: u32 = 8;

/// The time over which neighbouring offsets even out ([`JiggleState::step`]).
pub const OFFSET_FADE_TIME: f32 = 0.02;

/// Each value moved by `alpha` towards the mean of its neighbours'.
fn diffuse(skin: &Skin, values: &mut [Vec3], scratch: &mut Vec<Vec3>, alpha: f32) {
    let adj = &skin.adjacency;
    if adj.offsets.len() != values.len() + 1 || alpha.is_nan() || alpha <= 0.0 {
        return;
    }
    scratch.clear();
    scratch.extend_from_slice(values);
    for (v, out) in values.iter_mut().enumerate() {
        let r = adj.range(v);
        if r.is_empty() {
            continue;
        }
        let len = r.len() as f32;
        let mean = adj.neighbors[r]
            .iter()
            .map(|&u| scratch[u as usize])
            .sum::<Vec3>()
            / len;
        *out += alpha * (mean - *out);
    }
}

/// `passes` of each value halfway to the mean of its neighbours'.
fn smooth(skin: &Skin, values: &mut [f32], passes: u32) {
    let adj = &skin.adjacency;
    if adj.offsets.len() != values.len() + 1 {
        return;
    }
    let mut next = values.to_vec();
    for _ in 0..passes {
        for (v, out) in next.iter_mut().enumerate() {
            let r = adj.range(v);
            if r.is_empty() {
                continue;
            }
            let len = r.len() as f32;
            let mean: f32 = adj.neighbors[r]
                .iter()
                .map(|&u| values[u as usize])
                .sum::<f32>()
                / len;
            *out = 0.5 * (values[v] + mean);
        }
        values.copy_from_slice(&next);
    }
}

/// The exact propagator of `ë = −ω² e − 2ζω ė` over `t`: `[a, b, c, d]`
/// with `e(t) = a e₀ + b ė₀`, `ė(t) = c e₀ + d ė₀` (under-, critically and
/// over-damped).
pub fn propagator(omega: f32, zeta: f32, t: f32) -> [f32; 4] {
    let (w, z, t) = (omega as f64, zeta.max(0.0) as f64, t as f64);
    let out = if (z - 1.0).abs() < 1e-4 {
        let k = (-w * t).exp();
        [k * (1.0 + w * t), k * t, -k * w * w * t, k * (1.0 - w * t)]
    } else if z < 1.0 {
        let wd = w * (1.0 - z * z).sqrt();
        let k = (-z * w * t).exp();
        let (s, c) = (wd * t).sin_cos();
        [
            k * (c + z * w / wd * s),
            k * s / wd,
            -k * w * w / wd * s,
            k * (c - z * w / wd * s),
        ]
    } else {
        let q = w * (z * z - 1.0).sqrt();
        let (r1, r2) = (-z * w + q, -z * w - q);
        let (e1, e2) = ((r1 * t).exp(), (r2 * t).exp());
        let dr = r1 - r2;
        // e = c₁ e^{r₁t} + c₂ e^{r₂t}, c₁ = (ė₀ − r₂ e₀)/(r₁ − r₂), c₂ = e₀ − c₁.
        [
            (-r2 * e1 + r1 * e2) / dr,
            (e1 - e2) / dr,
            (-r2 * r1 * e1 + r1 * r2 * e2) / dr,
            (r1 * e1 - r2 * e2) / dr,
        ]
    };
    out.map(|v| if v.is_finite() { v as f32 } else { 0.0 })
}
