//! The skin's coat: a solid (3D) texture evaluated at each skin point's rest
//! position and stored as vertex colours. Because it is a function of the
//! rest position, it has no seams and no stretching, and it moves with the
//! skin (the paper's skins are texture-mapped, §4).

use bevy::math::Vec3;
use bevy::reflect::Reflect;
use serde::{Deserialize, Serialize};

/// How an animal's skin is coloured (in its skin file, `coat: (...)`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Reflect)]
#[serde(deny_unknown_fields)]
pub struct Coat {
    /// The pattern.
    pub pattern: Pattern,
    /// The ground colour (sRGB, 0–1).
    pub base: (f32, f32, f32),
    /// The colour of the marks.
    pub marks: (f32, f32, f32),
    /// The size of one mark, in metres.
    #[serde(default = "default_scale")]
    pub scale: f32,
    /// How much lighter the underside is (0: not at all; 0.3: a pale belly).
    #[serde(default)]
    pub countershade: f32,
}

fn default_scale() -> f32 {
    0.03
}

/// Coat patterns.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Reflect)]
#[non_exhaustive]
pub enum Pattern {
    /// The ground colour only.
    Plain,
    /// Wavy stripes across the body (a tabby cat).
    Tabby,
    /// Scattered round marks (a toad's warts, a leopard's spots).
    Spots,
    /// Small tiles (a lizard's scales).
    Scales,
    /// Soft mottling (feathers, skin).
    Mottled,
}

fn hash(p: [i32; 3]) -> f32 {
    let mut h = (p[0] as u32).wrapping_mul(0x8da6_b343)
        ^ (p[1] as u32).wrapping_mul(0xd816_3841)
        ^ (p[2] as u32).wrapping_mul(0xcb1a_b31f);
    h ^= h >> 13;
    h = h.wrapping_mul(0x5bd1_e995);
    h ^= h >> 15;
    (h & 0x00ff_ffff) as f32 / 0x0100_0000 as f32
}

/// Smooth value noise in [0, 1].
fn noise(p: Vec3) -> f32 {
    let i = p.floor();
    let f = p - i;
    let u = f * f * (Vec3::splat(3.0) - 2.0 * f);
    let c = |dx: i32, dy: i32, dz: i32| hash([i.x as i32 + dx, i.y as i32 + dy, i.z as i32 + dz]);
    let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
    let x00 = lerp(c(0, 0, 0), c(1, 0, 0), u.x);
    let x10 = lerp(c(0, 1, 0), c(1, 1, 0), u.x);
    let x01 = lerp(c(0, 0, 1), c(1, 0, 1), u.x);
    let x11 = lerp(c(0, 1, 1), c(1, 1, 1), u.x);
    lerp(lerp(x00, x10, u.y), lerp(x01, x11, u.y), u.z)
}

/// Distance to the nearest of jittered points on a unit lattice (Worley).
fn cells(p: Vec3) -> f32 {
    let i = p.floor();
    let mut best = f32::MAX;
    for dz in -1..=1 {
        for dy in -1..=1 {
            for dx in -1..=1 {
                let c = [i.x as i32 + dx, i.y as i32 + dy, i.z as i32 + dz];
                let jitter = Vec3::new(hash(c), hash([c[1], c[2], c[0]]), hash([c[2], c[0], c[1]]));
                let q = Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32) + jitter;
                best = best.min((q - p).length());
            }
        }
    }
    best
}

impl Coat {
    /// How much of the mark colour a rest position gets, in [0, 1].
    pub fn mark(&self, p: Vec3) -> f32 {
        let s = if self.scale.is_finite() && self.scale > 1e-6 {
            self.scale
        } else {
            default_scale()
        };
        let q = p / s;
        let smooth = |a: f32, b: f32, x: f32| {
            let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
            t * t * (3.0 - 2.0 * t)
        };
        match self.pattern {
            Pattern::Plain => 0.0,
            Pattern::Tabby => {
                // Stripes across the long (Z) axis, bent by noise.
                let w = (q.z * 0.9 + 2.2 * noise(q * 0.35)) * std::f32::consts::PI;
                smooth(0.35, 0.8, w.sin()) * (0.6 + 0.4 * noise(q * 1.7))
            }
            Pattern::Spots => 1.0 - smooth(0.25, 0.42, cells(q)),
            Pattern::Scales => smooth(0.55, 0.7, cells(q * 2.0)),
            Pattern::Mottled => smooth(0.4, 0.75, noise(q) * 0.7 + noise(q * 3.1) * 0.3),
        }
    }

    /// The colour of each skin point at its rest position, given the
    /// skin's vertical extent (for countershading).
    pub fn colors(&self, rest: &[Vec3]) -> Vec<[f32; 4]> {
        let (lo, hi) = rest.iter().fold((f32::MAX, f32::MIN), |(lo, hi), p| {
            (lo.min(p.y), hi.max(p.y))
        });
        let height = (hi - lo).max(1e-6);
        let base = Vec3::new(self.base.0, self.base.1, self.base.2);
        let marks = Vec3::new(self.marks.0, self.marks.1, self.marks.2);
        rest.iter()
            .map(|p| {
                let m = self.mark(*p);
                let mut c = base.lerp(marks, m);
                let below = 1.0 - ((p.y - lo) / height).clamp(0.0, 1.0);
                c = c.lerp(Vec3::ONE, self.countershade.clamp(0.0, 1.0) * below * below);
                // Colours are written as sRGB; vertex colours are linear.
                let c = c.clamp(Vec3::ZERO, Vec3::ONE).powf(2.2);
                [c.x, c.y, c.z, 1.0]
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patterns_vary_and_stay_in_range() {
        for pattern in [
            Pattern::Tabby,
            Pattern::Spots,
            Pattern::Scales,
            Pattern::Mottled,
        ] {
            let coat = Coat {
                pattern,
                base: (0.8, 0.6, 0.4),
                marks: (0.2, 0.1, 0.05),
                scale: 0.02,
                countershade: 0.3,
            };
            let points: Vec<Vec3> = (0..400)
                .map(|i| {
                    Vec3::new(
                        (i % 20) as f32 * 0.007,
                        (i / 20) as f32 * 0.011,
                        i as f32 * 0.003,
                    )
                })
                .collect();
            let marks: Vec<f32> = points.iter().map(|p| coat.mark(*p)).collect();
            assert!(
                marks
                    .iter()
                    .all(|m| (0.0..=1.0).contains(m) && m.is_finite())
            );
            let (lo, hi) = marks
                .iter()
                .fold((1f32, 0f32), |(a, b), m| (a.min(*m), b.max(*m)));
            assert!(hi - lo > 0.5, "{pattern:?} has contrast");
            let colors = coat.colors(&points);
            assert!(colors.iter().flatten().all(|c| (0.0..=1.0).contains(c)));
        }
        let plain = Coat {
            pattern: Pattern::Plain,
            base: (0.5, 0.5, 0.5),
            marks: (0.0, 0.0, 0.0),
            scale: 0.02,
            countershade: 0.0,
        };
        let linear = 0.5f32.powf(2.2);
        assert!(
            plain
                .colors(&[Vec3::ZERO, Vec3::ONE])
                .iter()
                .all(|c| (c[0] - linear).abs() < 1e-6)
        );
    }
}
