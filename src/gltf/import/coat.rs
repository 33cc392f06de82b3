//! The coat phase: the model's most common material colour as the skin's
//! base, the second as its marks (a mottled solid texture), sized to the
//! model.

use super::Model;
use crate::skin::coat::{Coat, Pattern};
use bevy::math::Vec3;

/// The coat, and the model's largest extent (metres) it was sized by.
pub(super) fn from_model(model: &Model) -> (Coat, f32) {
    let mut colors: Vec<(Vec3, usize)> = Vec::new();
    for c in &model.colors {
        match colors.iter_mut().find(|(k, _)| k.distance(*c) < 1e-3) {
            Some(e) => e.1 += 1,
            None => colors.push((*c, 1)),
        }
    }
    colors.sort_by_key(|c| std::cmp::Reverse(c.1));
    let srgb = |c: Vec3| {
        let f = |x: f32| {
            let x = x.clamp(0.0, 1.0);
            if x <= 0.003_130_8 {
                12.92 * x
            } else {
                1.055 * x.powf(1.0 / 2.4) - 0.055
            }
        };
        let r = |x: f32| (f(x) * 1000.0).round() / 1000.0;
        (r(c.x), r(c.y), r(c.z))
    };
    let base = colors.first().map_or(Vec3::splat(0.6), |c| c.0);
    let marks = colors.get(1).map_or(base * 0.7, |c| c.0);
    let (lo, hi) = crate::skin::point_bounds(&model.positions);
    let size = (hi - lo).max_element().max(1e-3);
    let coat = Coat {
        pattern: Pattern::Mottled,
        base: srgb(base),
        marks: srgb(marks),
        scale: (size * 0.05 * 1e4).round() / 1e4,
        countershade: 0.2,
    };
    (coat, size)
}
