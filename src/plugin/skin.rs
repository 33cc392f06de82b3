//! Skin motion, every frame ([`FaunaSystems::Skin`](super::FaunaSystems::Skin)
//! and [`FaunaSystems::Mesh`](super::FaunaSystems::Mesh)): reproject →
//! relax (eq. 16–17) or play a baked clip → store local → normals → mesh
//! (§3.8). Each system is a few lines over the engine-free
//! [`SkinState`](crate::skin::SkinState) stages.
//!
//! A relaxing skin's reprojection, relaxation, store and (without jiggle)
//! normals run in one pass per skin ([`FaunaStep::Relax`]), so its points
//! are still in cache from one stage to the next: as separate systems each
//! stage went over every animal in turn, and in a herd of a hundred cats
//! (100 MB of state against 32 MB of cache) each pulled every animal's
//! points from memory again.

use super::components::*;
use super::detail::{SkinDetail, choose_detail};
use super::{FaunaSettings, FaunaStep};
use crate::skin::mesh::write_state;
use bevy::app::{App, Plugin};
use bevy::asset::Assets;
use bevy::ecs::batching::BatchingStrategy;
use bevy::ecs::intern::Interned;
use bevy::ecs::prelude::*;
use bevy::ecs::schedule::ScheduleLabel;
use bevy::mesh::Mesh;
use bevy::tasks::{ComputeTaskPool, TaskPool};
use bevy::time::Time;

/// The skin's systems, in the group's schedule.
pub struct FaunaSkinPlugin {
    /// Where the systems run.
    pub schedule: Interned<dyn ScheduleLabel>,
}

impl Plugin for FaunaSkinPlugin {
    fn build(&self, app: &mut App) {
        let s = self.schedule;
        app.add_systems(
            s,
            (choose_skinning, choose_detail, choose_jiggle)
                .chain()
                .in_set(FaunaStep::Reproject),
        )
        .add_systems(
            s,
            (relax, play_baked, blend_skinning).in_set(FaunaStep::Relax),
        )
        .add_systems(s, jiggle.in_set(FaunaStep::Jiggle))
        .add_systems(s, compute_normals.in_set(FaunaStep::Normals))
        .add_systems(
            s,
            (gather_vertices, write_meshes)
                .chain()
                .in_set(FaunaStep::WriteMesh),
        );
        #[cfg(feature = "render")]
        app.add_systems(
            s,
            skin_bounds.after(write_meshes).in_set(FaunaStep::WriteMesh),
        )
        .add_plugins(super::gpu::FaunaGpuPlugin { schedule: s });
    }
}

/// How far a skin reaches beyond its anatomy's box, measured whenever it
/// moves (derived, on the skin entity): its bounds are the anatomy's
/// present box grown by this, so they follow the animal even while its
/// skin waits (unseen, or not its turn) and the box is never stale for
/// Bevy's culling of views and shadows.
#[cfg(feature = "render")]
#[derive(Component, Clone, Copy, Debug, Default)]
pub(crate) struct SkinReach(f32);

/// The margin a GPU skin's bounds get beyond the reach measured on the CPU
/// before it went over, as a share of its anatomy box's diagonal: the
/// relaxed skin stays within about 1 % of the diagonal of its anchors on
/// every shipped animal (`fauna animate`'s `max_dist_to_virtual_anchor`).
#[cfg(feature = "render")]
const GPU_REACH_MARGIN: f32 = 0.05;

/// A skin drawn in its own mesh, with its level of detail and reach.
#[cfg(feature = "render")]
type Bounded<'a> = (
    Entity,
    &'a SkinOf,
    &'a SkinMotion,
    Option<&'a SkinDetail>,
    Option<&'a mut SkinReach>,
    Has<super::gpu::SkinOnGpu>,
);

/// Each skin's bounds for Bevy's visibility (its `Aabb`, in the animal's
/// frame like the mesh): the anatomy's present box grown by the skin's
/// [`SkinReach`], itself measured from the points whenever the skin moved
/// this frame. Written before Bevy's bounds calculation, which leaves it
/// (`NoAutoAabb`). A skin moving on the GPU keeps the reach last measured
/// on the CPU, grown by [`GPU_REACH_MARGIN`] of the anatomy's box (its
/// points are never read back; its CPU state is frozen at the switch).
#[cfg(feature = "render")]
fn skin_bounds(
    mut skins: Query<Bounded, OwnMesh>,
    rigs: Query<&RigState>,
    mut boxes: Query<&mut bevy::camera::primitives::Aabb>,
    mut commands: Commands,
) {
    for (e, of, m, d, reach, on_gpu) in &mut skins {
        let Ok(rig) = rigs.get(of.0) else { continue };
        let (alo, ahi) = rig.present.bounds();
        if !(alo.is_finite() && ahi.is_finite()) {
            continue;
        }
        if on_gpu && let Some(have) = &reach {
            let r = have.0 + GPU_REACH_MARGIN * (ahi - alo).length();
            let aabb = bevy::camera::primitives::Aabb::from_min_max(alo - r, ahi + r);
            if let Ok(mut b) = boxes.get_mut(e)
                && *b != aabb
            {
                *b = aabb;
            }
            continue;
        }
        let measured = if SkinDetail::waits(d) {
            None
        } else {
            let (lo, hi) = crate::skin::point_bounds(&m.state.positions);
            let r = (alo - lo).max(hi - ahi).max_element().max(0.0);
            r.is_finite().then_some(r)
        };
        let r = match (reach, measured) {
            (Some(mut have), Some(r)) => {
                have.0 = r;
                r
            }
            (Some(have), None) => have.0,
            (None, r) => {
                let r = r.unwrap_or(0.0);
                commands.entity(e).try_insert(SkinReach(r));
                r
            }
        };
        let aabb = bevy::camera::primitives::Aabb::from_min_max(alo - r, ahi + r);
        match boxes.get_mut(e) {
            Ok(mut b) => {
                if *b != aabb {
                    *b = aabb;
                }
            }
            Err(_) => {
                commands
                    .entity(e)
                    .try_insert((aabb, bevy::camera::visibility::NoAutoAabb));
            }
        }
    }
}

/// How a skin system spreads skins over the compute threads: in small
/// batches, so that threads that finish early take more. (Bevy's default
/// gives each thread one batch of equal count; under level of detail the
/// near skins, which relax fully every frame, come together in the
/// query's order and one thread got them all.)
fn per_skin() -> BatchingStrategy {
    BatchingStrategy::new().batches_per_thread(16)
}

/// Skins the anatomy moves.
type Anatomical = (Without<BakedPlayback>, Without<BlendedSkin>);

/// Skins moved on the CPU (not by the GPU passes, which write their own
/// meshes).
#[cfg(feature = "render")]
type OnCpu = Without<SkinOnGpu>;
#[cfg(not(feature = "render"))]
type OnCpu = ();

/// Gives a skin its [`BlendedSkin`] when its animal's [`Skinning`] asks
/// for a blend (or another blend than the one it has), and takes it off
/// when not.
fn choose_skinning(
    skins: Query<(Entity, &SkinOf, &SkinVertices, Option<&BlendedSkin>)>,
    animals: Query<(&AnimalRig, Option<&Skinning>)>,
    mut commands: Commands,
) {
    for (e, of, v, blended) in &skins {
        let Ok((rig, mode)) = animals.get(of.0) else {
            continue;
        };
        let want = mode.and_then(|m| m.blend());
        let have = blended.map(|b| b.0.method);
        if want == have {
            continue;
        }
        if let Some(method) = want {
            use crate::skin::blend::BlendSkinning;
            let rest = &v.skin.rest_positions;
            let blend = match &v.weights {
                Some(w) => BlendSkinning::new(&rig.anatomy, rest, w),
                None => BlendSkinning::nearest_segments(&rig.anatomy, rest),
            };
            let normals = crate::skin::SkinState::new(&v.skin, &rig.anatomy).normals;
            commands.entity(e).try_insert(BlendedSkin(
                blend.with_method(method).with_normals(&normals),
            ));
        } else {
            commands.entity(e).try_remove::<BlendedSkin>();
        }
    }
}

/// Blend skinning of the same points by the segment frames
/// ([`Skinning::LinearBlend`], [`Skinning::DualQuaternion`]): positions
/// and normals, no relaxation.
fn blend_skinning(
    mut skins: Query<(&SkinOf, &mut BlendedSkin, &mut SkinMotion), Without<BakedPlayback>>,
    rigs: Query<&RigState>,
) {
    skins
        .par_iter_mut()
        .batching_strategy(per_skin())
        .for_each(|(of, mut blend, mut m)| {
            let Ok(rig) = rigs.get(of.0) else {
                return;
            };
            let (blend, m) = (&mut blend.0, &mut m.state);
            if rig.present.frames.is_empty() || blend.len() != m.positions.len() {
                return;
            }
            blend.pose(&rig.present.frames, &mut m.positions);
            if blend.normals.len() == m.normals.len() {
                m.normals.copy_from_slice(&blend.normals);
            }
        });
}

/// A relaxing skin, and whether it jiggles (its normals wait for the
/// jiggle).
type Relaxing<'a> = (
    &'a SkinOf,
    &'a SkinVertices,
    &'a mut SkinMotion,
    Option<&'a SkinDetail>,
    Has<SkinJiggle>,
);

/// Per skin, in one pass: each point's last local position mapped to the
/// animal frame by its ellipsoid's new matrix, the springs relaxed (eq.
/// 16–17) with the animal's settings, the result stored back in the
/// ellipsoid frames for the next frame, and, unless it jiggles, its
/// normals. A herd shares out whole skins among the compute pool's
/// threads; fewer skins than threads (one large animal alone) go one after
/// another, each large one's reprojection and sweeps shared by the threads
/// ([`SkinState::reproject_on`](crate::skin::SkinState::reproject_on),
/// [`SkinState::relax_on`](crate::skin::SkinState::relax_on)).
fn relax(
    mut skins: Query<Relaxing, (Anatomical, OnCpu)>,
    rigs: Query<&RigState>,
    overrides: Query<&AnimalRelax>,
    settings: Res<FaunaSettings>,
) {
    let step = |(of, v, mut m, d, jiggles): RelaxingItem, workers: Option<&TaskPool>| {
        if SkinDetail::waits(d) {
            return;
        }
        let Some(ellipsoids) = rigs.get(of.0).ok().and_then(|r| r.placed_ellipsoids()) else {
            return;
        };
        let s = settings.relax_for(of.0, &overrides);
        let fewer;
        let s = match d {
            // Fewer iterations at this level of detail.
            Some(d) if d.iterations < s.iterations => {
                fewer = crate::skin::RelaxSettings {
                    iterations: d.iterations,
                    ..s.clone()
                };
                &fewer
            }
            _ => s,
        };
        let state = &mut m.state;
        match workers.filter(|_| v.skin.len() >= settings.shared_sweep_points) {
            Some(w) => {
                state.reproject_on(&v.skin, ellipsoids, w);
                state.relax_on(&v.skin, ellipsoids, s, w)
            }
            None => {
                state.reproject(&v.skin, ellipsoids);
                state.relax(&v.skin, ellipsoids, s)
            }
        };
        state.store_local(&v.skin, ellipsoids);
        state.mush(&v.skin, s);
        if !jiggles {
            state.refresh_normals(&v.skin);
        }
    };
    // (Without Bevy's task pools, as in an app without `TaskPoolPlugin`,
    // one skin after another on this thread.)
    let pool = ComputeTaskPool::try_get();
    let threads = pool.map_or(1, |p| p.thread_num());
    match pool {
        Some(p) if threads > 1 && skins.iter().count() < threads => {
            let workers: &TaskPool = p;
            for item in &mut skins {
                step(item, Some(workers));
            }
        }
        Some(_) => skins
            .par_iter_mut()
            .batching_strategy(per_skin())
            .for_each(|item| step(item, None)),
        None => {
            for item in &mut skins {
                step(item, None);
            }
        }
    }
}

type RelaxingItem<'a> = <Relaxing<'a> as bevy::ecs::query::QueryData>::Item<'a, 'a>;

/// Copies the baked frame for the playback time (skins with a
/// [`BakedPlayback`]).
fn play_baked(mut skins: Query<(&mut SkinMotion, &mut BakedPlayback)>, time: Res<Time>) {
    for (mut m, mut b) in &mut skins {
        b.time += time.delta_secs() * b.speed;
        let f = b.clip.frame_at(b.time);
        if b.clip.vertices != m.state.positions.len() || b.clip.frames() == 0 {
            continue;
        }
        let (p, n) = b.clip.frame(f);
        m.state.positions.copy_from_slice(p);
        m.state.normals.copy_from_slice(n);
    }
}

/// Gives a relaxing skin its [`SkinJiggle`] when its animal's jiggle is on
/// ([`AnimalJiggle`], else [`FaunaSettings::jiggle`]), a fresh one when the
/// skin changed size, and takes it off when off.
fn choose_jiggle(
    skins: Query<(Entity, &SkinOf, &SkinVertices, Option<&SkinJiggle>), Anatomical>,
    overrides: Query<&AnimalJiggle>,
    settings: Res<FaunaSettings>,
    mut commands: Commands,
) {
    for (e, of, v, j) in &skins {
        let on = overrides.get(of.0).map_or(settings.jiggle, |j| j.0);
        match j {
            Some(j) if on && j.0.fits(v.skin.len()) => {}
            _ if on => {
                let state = crate::skin::motion::jiggle::JiggleState::new(&v.skin);
                commands.entity(e).insert(SkinJiggle(state));
            }
            Some(_) => {
                commands.entity(e).remove::<SkinJiggle>();
            }
            None => {}
        }
    }
}

/// Advances the jiggle by the frame's time: the displayed skin swings about
/// the relaxed one (already stored for the next frame).
fn jiggle(
    mut skins: Query<
        (
            &SkinVertices,
            &mut SkinMotion,
            &mut SkinJiggle,
            Option<&SkinDetail>,
        ),
        Anatomical,
    >,
    time: Res<Time>,
) {
    let dt = time.delta_secs();
    skins
        .par_iter_mut()
        .batching_strategy(per_skin())
        .for_each(|(v, mut m, mut j, d)| {
            match d {
                // Its skin is not moved while unseen: swinging from where it
                // was last seen would kick it. Start at rest when seen again.
                Some(d) if !d.seen => j.0.reset(),
                // Not its turn: the swing waits, and steps by the whole wait
                // on its turn (the step is exact for any time).
                Some(d) if !d.moves => {}
                Some(d) => j.0.step(&v.skin, &mut m.state.positions, d.elapsed),
                None => j.0.step(&v.skin, &mut m.state.positions, dt),
            }
        });
}

/// Skins drawn in a mesh of their own (not a taken-over scene's meshes,
/// which [`crate::scene`] writes).
#[cfg(feature = "gltf")]
type OwnMesh = Without<super::scene::DrawnByScene>;
#[cfg(not(feature = "gltf"))]
type OwnMesh = ();

/// A skin's points and state, and its level of detail.
type Drawn<'a> = (&'a SkinVertices, &'a mut SkinMotion, Option<&'a SkinDetail>);

/// Vertex normals of the skins that jiggle, after the jiggle moved them
/// (the others got theirs in [`relax`]'s pass).
fn compute_normals(mut skins: Query<Drawn, (Anatomical, With<SkinJiggle>)>) {
    skins
        .par_iter_mut()
        .batching_strategy(per_skin())
        .for_each(|(v, mut m, d)| {
            if !SkinDetail::waits(d) {
                m.state.compute_normals(&v.skin);
            }
        });
}

/// Each moving skin's mesh positions and normals gathered, on every core,
/// for [`write_meshes`] to swap in.
fn gather_vertices(mut skins: Query<Drawn, (OwnMesh, OnCpu)>) {
    skins
        .par_iter_mut()
        .batching_strategy(per_skin())
        .for_each(|(v, mut m, d)| {
            if !SkinDetail::waits(d) {
                let m = &mut *m;
                m.vertices.fill(&m.state, v.drawing.as_deref());
            }
        });
}

/// Positions and normals into the mesh's own buffers: the gathered ones
/// swapped in, else copied.
fn write_meshes(mut skins: Query<Drawn, (OwnMesh, OnCpu)>, mut meshes: ResMut<Assets<Mesh>>) {
    for (v, mut m, d) in &mut skins {
        if SkinDetail::waits(d) {
            continue;
        }
        let m = &mut *m;
        if let Some(mut mesh) = meshes.get_mut(&m.mesh)
            && !m.vertices.swap_into(&mut mesh)
        {
            write_state(&mut mesh, &m.state, v.drawing.as_deref());
        }
    }
}

/// Shared-ownership helper for code that edits an animal's skin: the
/// asset's copy is shared, so the first edit clones it.
pub fn skin_mut(v: &mut SkinVertices) -> &mut crate::skin::Skin {
    let skin = std::sync::Arc::make_mut(&mut v.skin);
    // The caller edits it: what relaxation derived from it is stale.
    skin.changed();
    skin
}
