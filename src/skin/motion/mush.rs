//! Delta Mush on the displayed skin (Mancewicz et al. 2014, "Delta Mush:
//! smoothing deformations while preserving detail"): not in the paper. A
//! deviation for a model's own low-poly mesh, whose few long edges let the
//! relaxed surface go lumpy where neighbouring points ride different
//! ellipsoids (issue 42, item 3): springs keep edge lengths, not the
//! artist's surface.
//!
//! At rest, each point's offset from the rest skin smoothed `k` times is
//! stored in a frame of the smoothed surface (its normal, and the
//! direction to its first neighbour in the tangent plane). Each frame the
//! relaxed skin is smoothed the same `k` times and every offset put back
//! in the smoothed surface's frame there: what the relaxation moved
//! smoothly stays, the lumps between neighbouring points go, and the
//! artist's detail (its offsets) rides on top.
//!
//! A display filter: it runs after the frame's state is stored in the
//! ellipsoid frames ([`SkinState::store_local`](crate::skin::SkinState::store_local)),
//! so the next frame relaxes from the unsmoothed skin, as the paper's
//! loop has it.

use crate::skin::Skin;
use bevy::math::Vec3;

/// How much of the neighbours' mean each smoothing pass takes.
const LAMBDA: f32 = 0.5;

/// With the tissue floor, smoothing and the floor alternate this many
/// times: smoothing alone pulls a bent joint's inner side in again (the
/// husky's front knee in `Gallop_Jump`: collapse 0.42 of its rest distance
/// with 5 passes, against 0.58 with the floor alone), the floor alone
/// pushes out patches that crease (its surface p99 62°); three rounds of
/// 3 passes end at 0.63 and 29°.
pub const FLOOR_ROUNDS: u32 = 3;

/// The rest offsets of a skin's points, for `iterations` smoothing passes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DeltaMush {
    iterations: u32,
    /// Per point: its rest offset in its smoothed frame (tangent,
    /// bitangent, normal).
    deltas: Vec<Vec3>,
    /// How many points it was made for.
    points: usize,
}

impl DeltaMush {
    /// The rest offsets of `skin` under `iterations` passes.
    pub fn new(skin: &Skin, iterations: u32) -> Self {
        let rest = &skin.rest_positions;
        let mut smooth = rest.clone();
        let mut scratch = Vec::new();
        smooth_in_place(skin, &mut smooth, &mut scratch, iterations);
        let normals = crate::skin::vertex_normals(&smooth, &skin.triangles);
        let deltas = (0..rest.len())
            .map(|i| match frame(skin, &smooth, &normals, i) {
                Some((t, b, n)) => {
                    let d = rest[i] - smooth[i];
                    Vec3::new(d.dot(t), d.dot(b), d.dot(n))
                }
                None => Vec3::ZERO,
            })
            .collect();
        Self {
            iterations,
            deltas,
            points: rest.len(),
        }
    }

    /// Whether it was made for `skin` with `iterations` passes.
    pub fn fits(&self, skin: &Skin, iterations: u32) -> bool {
        self.points == skin.len() && self.iterations == iterations
    }

    /// `positions` (the relaxed skin) smoothed and given back their rest
    /// offsets; a point whose frame is degenerate, or whose result is not
    /// finite, keeps its position.
    pub fn apply(&self, skin: &Skin, positions: &mut [Vec3], scratch: &mut MushScratch) {
        if positions.len() != self.points || self.iterations == 0 {
            return;
        }
        let smooth = &mut scratch.smooth;
        smooth.clear();
        smooth.extend_from_slice(positions);
        smooth_in_place(skin, smooth, &mut scratch.next, self.iterations);
        let normals = crate::skin::vertex_normals(smooth, &skin.triangles);
        for (i, p) in positions.iter_mut().enumerate() {
            if let Some((t, b, n)) = frame(skin, smooth, &normals, i) {
                let d = self.deltas[i];
                let q = smooth[i] + t * d.x + b * d.y + n * d.z;
                if q.is_finite() {
                    *p = q;
                }
            }
        }
    }
}

/// Buffers [`DeltaMush::apply`] reuses from frame to frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MushScratch {
    smooth: Vec<Vec3>,
    next: Vec<Vec3>,
}

/// `iterations` Laplacian passes over the skin's own edges (uniform
/// weights, [`LAMBDA`]).
fn smooth_in_place(skin: &Skin, p: &mut Vec<Vec3>, next: &mut Vec<Vec3>, iterations: u32) {
    let adjacency = &skin.adjacency;
    for _ in 0..iterations {
        next.clear();
        next.extend((0..p.len()).map(|i| {
            let around = adjacency.of(i);
            if around.is_empty() {
                return p[i];
            }
            let mean = around.iter().map(|&j| p[j as usize]).sum::<Vec3>() / around.len() as f32;
            p[i] + (mean - p[i]) * LAMBDA
        }));
        std::mem::swap(p, next);
    }
}

/// Point `i`'s frame on the smoothed surface: its normal, the direction to
/// its first neighbour in the tangent plane, and their cross product.
fn frame(skin: &Skin, p: &[Vec3], normals: &[Vec3], i: usize) -> Option<(Vec3, Vec3, Vec3)> {
    let n = normals[i].try_normalize()?;
    let &first = skin.adjacency.of(i).first()?;
    let to = p[first as usize] - p[i];
    let t = (to - n * to.dot(n)).try_normalize()?;
    Some((t, n.cross(t), n))
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::math::Quat;

    fn mean_distance(a: &[Vec3], b: &[Vec3]) -> f32 {
        a.iter().zip(b).map(|(x, y)| x.distance(*y)).sum::<f32>() / a.len() as f32
    }

    #[test]
    fn the_rest_and_rigid_motions_come_back_and_lumps_go() {
        let (_, skin) = crate::test_util::two_armed_skin();
        let mush = DeltaMush::new(&skin, 3);
        assert!(mush.fits(&skin, 3) && !mush.fits(&skin, 4));
        let rest = skin.rest_positions.clone();
        let mut scratch = MushScratch::default();
        // At rest: the offsets rebuild the rest skin.
        let mut p = rest.clone();
        mush.apply(&skin, &mut p, &mut scratch);
        assert!(
            mean_distance(&p, &rest) < 1e-5,
            "{}",
            mean_distance(&p, &rest)
        );
        // Moved rigidly: moved the same way, nothing smoothed off.
        let (turn, shift) = (Quat::from_rotation_y(0.7), Vec3::new(0.3, -0.2, 1.0));
        let moved: Vec<Vec3> = rest.iter().map(|&r| turn * r + shift).collect();
        let mut p = moved.clone();
        mush.apply(&skin, &mut p, &mut scratch);
        assert!(
            mean_distance(&p, &moved) < 1e-4,
            "{}",
            mean_distance(&p, &moved)
        );
        // Lumps between neighbours (each point off by up to 1 cm): mostly
        // smoothed away.
        let lumpy: Vec<Vec3> = rest
            .iter()
            .enumerate()
            .map(|(i, &r)| {
                let h = (i as u32).wrapping_mul(2_654_435_761);
                let f = |k: u32| ((h >> k) & 0xff) as f32 / 255.0 - 0.5;
                r + Vec3::new(f(0), f(8), f(16)) * 0.02
            })
            .collect();
        let mut p = lumpy.clone();
        mush.apply(&skin, &mut p, &mut scratch);
        let (before, after) = (mean_distance(&lumpy, &rest), mean_distance(&p, &rest));
        assert!(after < before * 0.5, "lumps {before} -> {after}");
        assert!(p.iter().all(|q| q.is_finite()));
    }
}
