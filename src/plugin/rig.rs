//! The rig, every frame ([`FaunaSystems::Rig`](super::FaunaSystems::Rig)):
//! joint pose → segment frames → muscle reshaping (eq. 1–3) → ellipsoid
//! matrices (§3.1).

use super::FaunaStep;
use super::components::*;
use crate::anatomy::SegmentId;
use crate::animation::MuscleActivation;
use bevy::app::{App, Plugin};
use bevy::ecs::intern::Interned;
use bevy::ecs::prelude::*;
use bevy::ecs::schedule::ScheduleLabel;
use bevy::math::Isometry3d;
use bevy::prelude::Transform;

/// The rig's systems, in the group's schedule.
pub struct FaunaRigPlugin {
    /// Where the systems run.
    pub schedule: Interned<dyn ScheduleLabel>,
}

impl Plugin for FaunaRigPlugin {
    fn build(&self, app: &mut App) {
        let s = self.schedule;
        app.add_systems(s, apply_pose.in_set(FaunaStep::Pose))
            .add_systems(s, segment_frames.in_set(FaunaStep::Frames))
            .add_systems(
                s,
                (gather_activations, reshape_muscles)
                    .chain()
                    .in_set(FaunaStep::Muscles),
            )
            .add_systems(
                s,
                (place_ellipsoids, present_ellipsoids)
                    .chain()
                    .in_set(FaunaStep::Ellipsoids),
            )
            .add_systems(s, announce_ready.in_set(super::FaunaSystems::Last));
    }
}

/// Writes a changed [`AnimalPose`] into the segment transforms (only the
/// ones that differ, so an unchanged joint trips no change detection).
fn apply_pose(
    animals: Query<(&AnimalPose, &AnimalRig, &RigSegments), Changed<AnimalPose>>,
    mut segments: Query<(&SegmentOf, &mut Transform)>,
) {
    for (pose, rig, rig_segments) in &animals {
        let tree = &rig.anatomy.tree;
        for seg in rig_segments.iter() {
            if let Ok((of, mut t)) = segments.get_mut(seg)
                && of.segment.index() < tree.len()
            {
                let want = Transform::from_isometry(tree.posed_local_frame(of.segment, &pose.0));
                if *t != want {
                    *t = want;
                }
            }
        }
    }
}

/// Each segment's frame in the animal frame: its transform (rest × joint
/// state, as the animation or [`apply_pose`] left it) composed with its
/// parent's frame, parents first.
fn segment_frames(
    mut rigs: Query<(&AnimalRig, &RigSegments, &mut RigState)>,
    segments: Query<(&SegmentOf, &Transform)>,
) {
    rigs.par_iter_mut()
        .for_each(|(rig, rig_segments, mut state)| {
            let tree = &rig.anatomy.tree;
            let frames = &mut state.present.frames;
            frames.clear();
            frames.extend(
                (0..tree.len()).map(|i| tree.local_frame(SegmentId(i as u32), Default::default())),
            );
            for seg in rig_segments.iter() {
                if let Ok((of, t)) = segments.get(seg)
                    && let Some(f) = frames.get_mut(of.segment.index())
                {
                    *f = Isometry3d::new(t.translation, t.rotation.normalize());
                }
            }
            for (i, s) in tree.segments().iter().enumerate() {
                if let Some(p) = s.parent {
                    frames[i] = frames[p.index()] * frames[i];
                }
            }
        });
}

/// Copies each muscle entity's [`MuscleActivation`] (set by a clip or by
/// the game) into its animal's state, where reshaping reads it: animal by
/// animal on every core, through its [`RigParts`] (a herd of cats has
/// some 20,000 muscles; one by one on one thread they were a serial
/// stretch of every frame).
fn gather_activations(
    muscles: Query<(&PartOf, &MuscleActivation), With<AuthoredMuscle>>,
    mut rigs: Query<(&AnimalRig, &RigParts, &mut RigState)>,
) {
    rigs.par_iter_mut().for_each(|(rig, parts, mut state)| {
        let anatomy = &rig.anatomy;
        let activations = &mut state.bypass_change_detection().present.activations;
        for part in parts.iter() {
            let Ok((part, a)) = muscles.get(part) else {
                continue;
            };
            // Muscles' ellipsoids follow the bones', three each.
            let Some(i) = (part.first as usize)
                .checked_sub(3 * anatomy.bones.len())
                .map(|f| f / 3)
                .filter(|&i| i < anatomy.muscles.len())
            else {
                continue;
            };
            if activations.len() != anatomy.muscles.len() {
                activations.resize(anatomy.muscles.len(), 0.0);
            }
            activations[i] = a.0;
        }
    });
}

/// Reshapes every muscle for the present frames (eq. 1–3), tensing those
/// that shorten where reflexes are on.
fn reshape_muscles(
    mut rigs: Query<(Entity, &AnimalRig, &mut RigState)>,
    overrides: Query<&AnimalReflex>,
    settings: Res<crate::FaunaSettings>,
    time: Res<bevy::time::Time>,
) {
    let dt = time.delta_secs();
    rigs.par_iter_mut().for_each(|(e, rig, mut state)| {
        let anatomy = &rig.anatomy;
        if overrides.get(e).map_or(settings.reflex, |r| r.0) {
            let state = &mut *state;
            let n = anatomy.muscles.len();
            state.present.activations.resize(n, 0.0);
            if state.reflex.len() != n {
                state.reflex = anatomy
                    .muscles
                    .iter()
                    .map(|m| (0.0, m.rest.length))
                    .collect();
            }
            for (i, m) in anatomy.muscles.iter().enumerate() {
                let now = (m.insertion_in_origin_frame(&state.present.frames) - m.origin).length();
                let (a, before) = state.reflex[i];
                let a = crate::anatomy::reflex_activation(a, before, now, m.rest.length, dt);
                state.reflex[i] = (a, now);
                let given = &mut state.present.activations[i];
                *given = given.max(a);
            }
        } else if !state.reflex.is_empty() {
            state.reflex.clear();
        }
        state.present.update_muscles(anatomy);
    });
}

/// Places every ellipsoid: its matrix in the animal frame and the inverse
/// (§3.1).
fn place_ellipsoids(mut rigs: Query<(&AnimalRig, &mut RigState)>) {
    rigs.par_iter_mut().for_each(|(rig, mut state)| {
        state.present.place_ellipsoids(&rig.anatomy);
    });
}

/// Copies each part's placed ellipsoids to its [`PresentEllipsoids`], for
/// inspection and drawing.
fn present_ellipsoids(mut parts: Query<(&PartOf, &mut PresentEllipsoids)>, rigs: Query<&RigState>) {
    parts.par_iter_mut().for_each(|(part, mut present)| {
        if let Ok(state) = rigs.get(part.animal) {
            let r = part.first as usize..(part.first + part.count) as usize;
            if let Some(src) = state.present.ellipsoids.get(r) {
                present.0.clear();
                present.0.extend_from_slice(src);
            }
        }
    });
}

/// Built animals not yet announced.
type NotAnnounced = (With<AnimalRig>, Without<ReadyAnnounced>);

/// Triggers [`AnimalReady`] once per animal, in the first frame its
/// ellipsoids are placed (the skin has moved with them by then).
fn announce_ready(mut commands: Commands, rigs: Query<(Entity, &RigState), NotAnnounced>) {
    for (e, state) in &rigs {
        if state.placed_ellipsoids().is_some() {
            commands.entity(e).insert(ReadyAnnounced);
            commands.trigger(AnimalReady { entity: e });
        }
    }
}
