//! The clips phase: each of the model's animations sampled through the
//! whole node hierarchy (motion reaching a joint through a dropped
//! controller is kept) and re-expressed as joint rotations of the new tree.

use super::joints::Joints;
use super::tree::BuiltTree;
use super::{ImportOptions, Model, degrees, quat_of, v3};
use crate::parts::NamedMap;
use crate::parts::clip::{ClipFile, KeyFrame};
use bevy::math::{Quat, Vec3};

/// Root offsets smaller than this (metres, every key) are no root motion.
const ROOT_MOTION: f32 = 1e-4;

/// One clip file per animation of `model`.
pub(super) fn sample(
    model: &Model,
    joints: &Joints,
    tree: &BuiltTree,
    options: &ImportOptions,
) -> Vec<ClipFile> {
    let (tree_joint, frames, rest_world) = (&tree.tree_joint, &tree.frames, &joints.rest_world);
    let tree = &tree.tree;
    let rest_rot: Vec<Quat> = tree_joint
        .iter()
        .map(|&j| quat_of(&rest_world[model.joints[j]]))
        .collect();
    let mut clip_files = Vec::new();
    for anim in &model.animations {
        let samples = ((anim.duration * options.fps).round() as usize).max(1);
        let mut keys: Vec<KeyFrame> = Vec::with_capacity(samples + 1);
        let mut last: Vec<Vec3> = vec![Vec3::ZERO; tree_joint.len()];
        // Root motion: where the root joint's motion from rest carries the
        // root segment's origin.
        let root = tree.root().index();
        let root_node = model.joints[tree_joint[root]];
        let root_rest = Vec3::from(frames[root].translation);
        let from_rest = rest_world[root_node].inverse();
        let mut offsets: Vec<Vec3> = Vec::with_capacity(samples + 1);
        for f in 0..=samples {
            let t = anim.duration * f as f32 / samples as f32;
            let world = model.world_transforms(&model.locals_at(anim, t));
            let offset = (world[root_node] * from_rest).transform_point3(root_rest) - root_rest;
            offsets.push(if offset.is_finite() {
                offset
            } else {
                Vec3::ZERO
            });
            // Desired world rotation of each segment frame: the joint's
            // motion from rest applied to the segment's rest frame.
            let desired: Vec<Quat> = tree_joint
                .iter()
                .enumerate()
                .map(|(i, &j)| {
                    (quat_of(&world[model.joints[j]]) * rest_rot[i].inverse() * frames[i].rotation)
                        .normalize()
                })
                .collect();
            let mut joints = NamedMap::default();
            for (i, s) in tree.segments().iter().enumerate() {
                let r = match s.parent {
                    None => s.rest.rotation.inverse() * desired[i],
                    Some(p) => {
                        s.rest.rotation.inverse() * desired[p.index()].inverse() * desired[i]
                    }
                };
                let mut e = degrees(r.normalize());
                // A malformed key (NaN in the file) holds the last good one.
                if !e.is_finite() {
                    e = last[i];
                }
                // Unwrapped against the previous key, so splines do not
                // swing the long way round at ±180°.
                if f > 0 {
                    for k in 0..3 {
                        while e[k] - last[i][k] > 180.0 {
                            e[k] -= 360.0;
                        }
                        while e[k] - last[i][k] < -180.0 {
                            e[k] += 360.0;
                        }
                    }
                }
                last[i] = e;
                joints.0.push((s.name.clone(), v3(e)));
            }
            keys.push(KeyFrame {
                time: (t * 1e4).round() / 1e4,
                joints,
                muscles: Default::default(),
                root: None,
            });
        }
        // Only clips that move the root say so (to a hundredth of a
        // millimetre).
        let moves = offsets.iter().any(|o| o.abs().max_element() > ROOT_MOTION);
        if moves {
            for (k, o) in keys.iter_mut().zip(&offsets) {
                k.root = Some(v3((*o * 1e5).round() / 1e5));
            }
        }
        let first_last = keys.first().zip(keys.last()).map_or(0.0f32, |(a, b)| {
            a.joints
                .iter()
                .zip(b.joints.iter())
                .map(|((_, x), (_, y))| (Vec3::from(*x) - Vec3::from(*y)).abs().max_element())
                .fold(0.0, f32::max)
        });
        // A loop returns to where it began: the joints within 2°, the root
        // within a centimetre.
        let root_back = offsets
            .first()
            .zip(offsets.last())
            .is_none_or(|(a, b)| a.distance(*b) < 0.01);
        clip_files.push(ClipFile {
            name: anim.name.clone(),
            looping: first_last < 2.0 && (!moves || root_back),
            keys,
        });
    }
    clip_files
}
