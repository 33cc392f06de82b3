//! Baked skin animation as a glTF 2.0 binary.
//!
//! Layout: one mesh in the rest pose with one morph target per baked frame
//! (the frame's positions and normals as differences from rest), and one
//! animation whose `weights` channel steps through the targets, each frame
//! weighted one at its time and zero elsewhere, interpolated linearly. Any
//! glTF viewer plays it, Bevy's loader included, without knowing anything
//! of anatomy. Morph targets were chosen over a vertex-animation texture
//! because they need no custom shader; their cost is that a player blends
//! every target each frame, and that Bevy takes at most
//! [`MAX_FRAMES`] of them: longer clips are sampled at a lower rate.

use super::GltfError;
use crate::anatomy::Anatomy;
use crate::animation::JointClip;
use crate::skin::coat::Coat;
use crate::skin::motion::playback::{BakedClip, bake_clip};
use crate::skin::{RelaxSettings, Skin};
use bevy::math::Vec3;
use serde_json::json;

/// The most morph targets Bevy plays (`bevy::mesh::morph::MAX_MORPH_WEIGHTS`).
pub const MAX_FRAMES: usize = 256;

/// How to export.
#[derive(Clone, Debug)]
pub struct ExportOptions {
    /// Frames per second to bake at (lowered so a clip fits in
    /// [`MAX_FRAMES`]).
    pub fps: f32,
    /// Relaxation settings for the bake.
    pub relax: RelaxSettings,
}

impl Default for ExportOptions {
    fn default() -> Self {
        Self {
            fps: 30.0,
            relax: RelaxSettings::default(),
        }
    }
}

/// The frame rate a bake of `clip` uses: `fps`, or lower so the clip fits
/// in [`MAX_FRAMES`].
pub fn bake_rate(clip: &JointClip, fps: f32) -> f32 {
    let fps = if fps.is_finite() && fps > 0.0 {
        fps
    } else {
        30.0
    };
    if clip.duration * fps > MAX_FRAMES as f32 {
        (MAX_FRAMES as f32 - 0.5) / clip.duration
    } else {
        fps
    }
}

/// Little-endian binary chunk builder with 4-byte alignment.
#[derive(Default)]
struct Bin {
    data: Vec<u8>,
    views: Vec<serde_json::Value>,
    accessors: Vec<serde_json::Value>,
}

impl Bin {
    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while !self.data.len().is_multiple_of(4) {
            self.data.push(0);
        }
        let mut v = json!({"buffer": 0, "byteOffset": self.data.len(), "byteLength": bytes.len()});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.data.extend_from_slice(bytes);
        self.views.push(v);
        self.views.len() - 1
    }

    fn vec3s(&mut self, values: &[Vec3], bounds: bool) -> usize {
        let bytes: Vec<u8> = values
            .iter()
            .flat_map(|v| v.to_array())
            .flat_map(f32::to_le_bytes)
            .collect();
        let view = self.view(&bytes, Some(34962));
        let mut a = json!({"bufferView": view, "componentType": 5126, "count": values.len(), "type": "VEC3"});
        if bounds {
            let (lo, hi) = crate::skin::point_bounds(values);
            let (lo, hi) = if values.is_empty() {
                (Vec3::ZERO, Vec3::ZERO)
            } else {
                (lo, hi)
            };
            a["min"] = json!(lo.to_array());
            a["max"] = json!(hi.to_array());
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    fn floats(&mut self, values: &[f32], kind: &str, count: usize, bounds: bool) -> usize {
        let bytes: Vec<u8> = values.iter().copied().flat_map(f32::to_le_bytes).collect();
        let view = self.view(&bytes, None);
        let mut a =
            json!({"bufferView": view, "componentType": 5126, "count": count, "type": kind});
        if bounds {
            let lo = values.iter().copied().fold(f32::MAX, f32::min);
            let hi = values.iter().copied().fold(f32::MIN, f32::max);
            a["min"] = json!([lo]);
            a["max"] = json!([hi]);
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }
}

/// Bakes `clip` over the animal's relaxed skin and returns the `.glb`
/// bytes and the bake (for comparison, or for OBJ export).
///
/// # Errors
///
/// [`GltfError::Invalid`]: a skin with no points, or a bake with a
/// non-finite point (naming its frame).
pub fn export_glb(
    anatomy: &Anatomy,
    skin: &Skin,
    coat: Option<&Coat>,
    clip: &JointClip,
    options: &ExportOptions,
) -> Result<(Vec<u8>, BakedClip), GltfError> {
    if skin.is_empty() {
        return Err(GltfError::Invalid("the skin has no points".into()));
    }
    let fps = bake_rate(clip, options.fps);
    let baked = bake_clip(anatomy, skin, clip, fps, &options.relax);
    let frames = baked.frames();
    let v = skin.len();
    if let Some(bad) = baked
        .positions
        .iter()
        .chain(&baked.normals)
        .position(|p| !p.is_finite())
    {
        return Err(GltfError::Invalid(format!(
            "frame {} of the bake is not finite",
            bad / v
        )));
    }
    let rest = &skin.rest_positions;
    let rest_normals = {
        let mut s = crate::skin::SkinState::new(skin, anatomy);
        s.compute_normals(skin);
        s.normals
    };
    let mut bin = Bin::default();
    let position = bin.vec3s(rest, true);
    let normal = bin.vec3s(&rest_normals, false);
    let mut attributes = json!({"POSITION": position, "NORMAL": normal});
    if let Some(coat) = coat {
        let colors: Vec<f32> = coat.colors(rest).into_iter().flatten().collect();
        let view = bin.view(
            &colors
                .iter()
                .copied()
                .flat_map(f32::to_le_bytes)
                .collect::<Vec<u8>>(),
            Some(34962),
        );
        bin.accessors
            .push(json!({"bufferView": view, "componentType": 5126, "count": v, "type": "VEC4"}));
        attributes["COLOR_0"] = json!(bin.accessors.len() - 1);
    }
    let indices: Vec<u8> = skin
        .triangles
        .iter()
        .flatten()
        .flat_map(|i| i.to_le_bytes())
        .collect();
    let index_view = bin.view(&indices, Some(34963));
    bin.accessors.push(json!({"bufferView": index_view, "componentType": 5125, "count": skin.triangles.len() * 3, "type": "SCALAR"}));
    let index_accessor = bin.accessors.len() - 1;
    let mut targets = Vec::with_capacity(frames);
    for f in 0..frames {
        let (p, n) = baked.frame(f);
        let dp: Vec<Vec3> = p.iter().zip(rest).map(|(a, b)| *a - *b).collect();
        let dn: Vec<Vec3> = n.iter().zip(&rest_normals).map(|(a, b)| *a - *b).collect();
        let tp = bin.vec3s(&dp, true);
        let tn = bin.vec3s(&dn, false);
        targets.push(json!({"POSITION": tp, "NORMAL": tn}));
    }
    // Frame f at f / fps: weight 1 on target f, 0 on the others.
    let times: Vec<f32> = (0..frames).map(|f| f as f32 / fps).collect();
    let mut weights = vec![0.0f32; frames * frames];
    for f in 0..frames {
        weights[f * frames + f] = 1.0;
    }
    let input = bin.floats(&times, "SCALAR", frames, true);
    let output = bin.floats(&weights, "SCALAR", frames * frames, false);
    let names: Vec<String> = (0..frames).map(|f| format!("frame{f:03}")).collect();
    let doc = json!({
        "asset": {"version": "2.0", "generator": "bevy_fauna"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": anatomy.name, "mesh": 0}],
        "meshes": [{
            "name": format!("{}_skin", anatomy.name),
            "primitives": [{"attributes": attributes, "indices": index_accessor, "material": 0, "targets": targets}],
            "weights": vec![0.0f32; frames],
            "extras": {"targetNames": names},
        }],
        "materials": [{
            "name": "skin",
            "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.8},
        }],
        "animations": [{
            "name": clip.name,
            "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}],
            "samplers": [{"input": input, "output": output, "interpolation": "LINEAR"}],
        }],
        "buffers": [{"byteLength": bin.data.len()}],
        "bufferViews": bin.views,
        "accessors": bin.accessors,
    });
    let mut json_bytes = serde_json::to_vec(&doc).map_err(|e| GltfError::Invalid(e.to_string()))?;
    while !json_bytes.len().is_multiple_of(4) {
        json_bytes.push(b' ');
    }
    let mut data = bin.data;
    while !data.len().is_multiple_of(4) {
        data.push(0);
    }
    let total = 12 + 8 + json_bytes.len() + 8 + data.len();
    // A GLB states its lengths in 32 bits: a larger file is an error, not
    // a truncated length.
    let length = |n: usize| {
        u32::try_from(n).map_err(|_| {
            GltfError::Invalid(format!(
                "the baked clip needs {total} bytes, more than a GLB file can hold (4 GiB): export fewer frames"
            ))
        })
    };
    let (total_len, json_len, data_len) = (
        length(total)?,
        length(json_bytes.len())?,
        length(data.len())?,
    );
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&total_len.to_le_bytes());
    out.extend_from_slice(&json_len.to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json_bytes);
    out.extend_from_slice(&data_len.to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&data);
    Ok((out, baked))
}
