//! The skin against linear-blend skinning on the same points and the same
//! clip, in one run: volume kept, how far the skin strays from LBS, NaN, and
//! the cost of a frame of each (what `fauna compare` prints).

use super::lbs::LinearBlend;
use super::{RelaxSettings, Skin, SkinState};
use crate::anatomy::{Anatomy, AnatomyState};
use crate::animation::JointClip;
use bevy::math::Vec3;
use bevy::platform::time::Instant;

/// Figures of one comparison.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Comparison {
    /// Frames run.
    pub frames: usize,
    /// Skin points.
    pub vertices: usize,
    /// Enclosed volume over rest volume under LBS, smallest and largest.
    pub lbs_volume_ratio: (f32, f32),
    /// The same for the skin (reprojected and relaxed).
    pub fauna_volume_ratio: (f32, f32),
    /// Per point and frame, the skin's distance from LBS's point, over the
    /// rest bounding-box diagonal: mean and largest.
    pub deviation: (f32, f32),
    /// Non-finite coordinates seen (skin and LBS).
    pub nan_count: usize,
    /// Median milliseconds per frame of the LBS pass (positions and
    /// normals, matrices blended per point as a skinning shader does).
    pub lbs_frame_ms: f64,
    /// Median milliseconds per frame of the skin (reproject, relax, store,
    /// normals).
    pub fauna_frame_ms: f64,
    /// Median milliseconds per frame of the anatomy both read: segment
    /// frames (all LBS needs), muscles reshaped and every ellipsoid placed.
    pub anatomy_frame_ms: f64,
    /// With a joint to watch ([`compare_at_joint`]): the smallest local
    /// volume at it over its rest value, under LBS and for the skin.
    pub joint_volume_ratio: Option<(f32, f32)>,
}

/// The skin's local volume at a joint: the signed volume of the cones from
/// the joint's present position to the triangles that lay within `radius`
/// of it at rest. Where the skin folds in at a bent joint, that surface
/// comes nearer the joint and the volume falls.
#[derive(Clone, Debug, PartialEq)]
pub struct JointVolume {
    /// The segment whose joint (its origin) is watched.
    pub segment: crate::anatomy::SegmentId,
    /// Triangles within the radius at rest.
    pub triangles: Vec<[u32; 3]>,
}

impl JointVolume {
    /// The triangles of `skin` within one segment length of `segment`'s
    /// joint at rest (all three corners).
    pub fn new(anatomy: &Anatomy, skin: &Skin, segment: crate::anatomy::SegmentId) -> Self {
        let s = anatomy.tree.get(segment);
        let center = Vec3::from(s.rest_world.translation);
        let radius = s.length.max(1e-6);
        let near = |v: u32| skin.rest_positions[v as usize].distance(center) <= radius;
        Self {
            segment,
            triangles: skin
                .triangles
                .iter()
                .filter(|t| t.iter().all(|&v| near(v)))
                .copied()
                .collect(),
        }
    }

    /// The local volume of `positions` with the joint at `apex`.
    pub fn volume(&self, positions: &[Vec3], apex: Vec3) -> f32 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|v| positions[v as usize] - apex);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }
}

/// The median of `v` (the upper one of an even count; 0 when empty).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// Runs `clip` for `frames` frames at `fps` through both.
pub fn compare(
    anatomy: &Anatomy,
    skin: &Skin,
    lbs: &mut LinearBlend,
    clip: &JointClip,
    frames: usize,
    fps: f32,
    settings: &RelaxSettings,
) -> Comparison {
    compare_at_joint(anatomy, skin, lbs, clip, frames, fps, settings, None)
}

/// [`compare`], also watching the local volume at one joint.
#[allow(clippy::too_many_arguments)]
pub fn compare_at_joint(
    anatomy: &Anatomy,
    skin: &Skin,
    lbs: &mut LinearBlend,
    clip: &JointClip,
    frames: usize,
    fps: f32,
    settings: &RelaxSettings,
    joint: Option<&JointVolume>,
) -> Comparison {
    let (lo, hi) = super::point_bounds(&skin.rest_positions);
    let joint_rest = joint.map(|j| {
        let apex = Vec3::from(anatomy.tree.get(j.segment).rest_world.translation);
        j.volume(&skin.rest_positions, apex)
    });
    let mut joint_ratio = (f32::INFINITY, f32::INFINITY);
    let diagonal = (hi - lo).length().max(1e-9);
    let rest_volume = skin.enclosed_volume(&skin.rest_positions);
    let ratio = |p: &[Vec3]| {
        if rest_volume.abs() > 0.0 {
            skin.enclosed_volume(p) / rest_volume
        } else {
            1.0
        }
    };
    let mut out = Comparison {
        frames,
        vertices: skin.len(),
        lbs_volume_ratio: (f32::INFINITY, f32::NEG_INFINITY),
        fauna_volume_ratio: (f32::INFINITY, f32::NEG_INFINITY),
        ..Default::default()
    };
    let mut pose = anatomy.rest_pose();
    let mut state = AnatomyState::default();
    let mut sim = SkinState::new(skin, anatomy);
    // Both produce positions and normals.
    if lbs.rest_normals.len() != skin.len() {
        lbs.rest_normals = sim.normals.clone();
    }
    let mut lbs_points = Vec::with_capacity(skin.len());
    let (mut lbs_ms, mut fauna_ms, mut anatomy_ms) = (Vec::new(), Vec::new(), Vec::new());
    let mut sum = 0.0f64;
    for f in 0..frames {
        clip.sample(f as f32 / fps, &mut pose);
        state.activations.resize(anatomy.muscles.len(), 0.0);
        clip.sample_activations(f as f32 / fps, &mut state.activations);
        let t = Instant::now();
        state.update(anatomy, &pose);
        anatomy_ms.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        lbs.pose(&state.frames, &mut lbs_points);
        lbs_ms.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        sim.step(skin, &state.ellipsoids, settings);
        fauna_ms.push(t.elapsed().as_secs_f64() * 1e3);
        out.nan_count += sim.nan_count()
            + lbs_points
                .iter()
                .chain(&lbs.normals)
                .filter(|p| !p.is_finite())
                .count();
        let (l, s) = (ratio(&lbs_points), ratio(&sim.positions));
        out.lbs_volume_ratio = (out.lbs_volume_ratio.0.min(l), out.lbs_volume_ratio.1.max(l));
        out.fauna_volume_ratio = (
            out.fauna_volume_ratio.0.min(s),
            out.fauna_volume_ratio.1.max(s),
        );
        if let (Some(j), Some(rest)) = (joint, joint_rest)
            && rest.abs() > 0.0
        {
            let apex = Vec3::from(state.frames[j.segment.index()].translation);
            joint_ratio.0 = joint_ratio.0.min(j.volume(&lbs_points, apex) / rest);
            joint_ratio.1 = joint_ratio.1.min(j.volume(&sim.positions, apex) / rest);
        }
        for (p, q) in sim.positions.iter().zip(&lbs_points) {
            let d = p.distance(*q) / diagonal;
            sum += d as f64;
            out.deviation.1 = out.deviation.1.max(d);
        }
    }
    out.deviation.0 = (sum / (frames * skin.len()).max(1) as f64) as f32;
    out.lbs_frame_ms = median(lbs_ms);
    out.fauna_frame_ms = median(fauna_ms);
    out.anatomy_frame_ms = median(anatomy_ms);
    out.joint_volume_ratio = joint.map(|_| joint_ratio);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The joint-collapse figure: the two-armed elbow bent 120°, LBS folds
    /// in (its local volume falls by half) and the skin keeps most of it.
    #[test]
    fn a_bent_elbow_keeps_more_local_volume_than_lbs() {
        let a = crate::test_util::two_armed();
        let params = crate::skin::SkinParams {
            resolution: 40,
            min_anchor_distance: 0.01,
            ..Default::default()
        };
        let (skin, _) = crate::skin::grow(&a, &params).unwrap();
        let elbow = a.tree.find("l_lower_arm").unwrap();
        let watched = JointVolume::new(&a, &skin, elbow);
        assert!(watched.triangles.len() > 20, "{}", watched.triangles.len());
        let apex = Vec3::from(a.tree.get(elbow).rest_world.translation);
        assert!(watched.volume(&skin.rest_positions, apex) > 0.0);
        let mut lbs = LinearBlend::nearest_segments(&a, &skin.rest_positions);
        let clip = JointClip::bend(elbow, 120.0);
        let settings = RelaxSettings::default();
        let c = compare_at_joint(
            &a,
            &skin,
            &mut lbs,
            &clip,
            90,
            60.0,
            &settings,
            Some(&watched),
        );
        let (l, f) = c.joint_volume_ratio.unwrap();
        assert!(l < 0.8 && f > l + 0.1, "LBS {l}, fauna {f}");
        assert_eq!(c.nan_count, 0);
    }
}
