//! Baked playback (paper §4): the relaxed skin of every frame of a clip,
//! computed once and replayed by copying, with no relaxation.

use crate::anatomy::{Anatomy, AnatomyState};
use crate::animation::JointClip;
use crate::skin::{RelaxSettings, Skin, SkinState};
use bevy::math::Vec3;

/// A clip's skin, frame by frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BakedClip {
    /// Frames per second.
    pub fps: f32,
    /// Number of skin points.
    pub vertices: usize,
    /// Positions of every frame, frame after frame.
    pub positions: Vec<Vec3>,
    /// Normals of every frame.
    pub normals: Vec<Vec3>,
    /// Whether the clip loops.
    pub looping: bool,
}

impl BakedClip {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.positions.len().checked_div(self.vertices).unwrap_or(0)
    }

    /// The frame index shown at time `t`. A time within a thousandth of a
    /// frame below a frame's start is that frame: a clock summing f32 frame
    /// times lands just short of exact multiples (0.75 s read as 44.9999
    /// frames), and flooring would show the previous frame.
    pub fn frame_at(&self, t: f32) -> usize {
        let n = self.frames();
        if n == 0 {
            return 0;
        }
        let f = (t * self.fps + 1e-3).floor().max(0.0) as usize;
        if self.looping { f % n } else { f.min(n - 1) }
    }

    /// Positions and normals of frame `f`.
    pub fn frame(&self, f: usize) -> (&[Vec3], &[Vec3]) {
        let r = f * self.vertices..(f + 1) * self.vertices;
        (&self.positions[r.clone()], &self.normals[r])
    }
}

/// Runs `clip` at `fps` through the full per-frame update (muscles,
/// reprojection, relaxation) and records every frame.
pub fn bake_clip(
    anatomy: &Anatomy,
    skin: &Skin,
    clip: &JointClip,
    fps: f32,
    settings: &RelaxSettings,
) -> BakedClip {
    let fps = if fps.is_finite() && fps > 0.0 {
        fps
    } else {
        30.0
    };
    let frames = ((clip.duration * fps).round() as usize).max(1);
    let mut pose = anatomy.rest_pose();
    let mut state = AnatomyState::default();
    let mut sim = SkinState::new(skin, anatomy);
    let mut out = BakedClip {
        fps,
        vertices: skin.len(),
        positions: Vec::with_capacity(frames * skin.len()),
        normals: Vec::with_capacity(frames * skin.len()),
        looping: clip.looping,
    };
    for f in 0..frames {
        clip.sample(f as f32 / fps, &mut pose);
        state.activations.resize(anatomy.muscles.len(), 0.0);
        clip.sample_activations(f as f32 / fps, &mut state.activations);
        state.update(anatomy, &pose);
        sim.step(skin, &state.ellipsoids, settings);
        out.positions.extend_from_slice(&sim.positions);
        out.normals.extend_from_slice(&sim.normals);
    }
    out
}
