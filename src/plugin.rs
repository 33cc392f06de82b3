//! [`FaunaPlugin`]: spawns animals from their assets and runs, every frame,
//! the pipeline from joint transforms to a relaxed skin mesh.

use crate::anatomy::{Anatomy, SegmentId};
use crate::animation::segment_target_ids;
use crate::asset::{AnimalAsset, AnimalAssetLoader};
use crate::components::*;
use crate::skin::{RelaxSettings, SkinState};
use bevy::animation::graph::AnimationGraphHandle;
use bevy::animation::{AnimatedBy, AnimationPlayer};
use bevy::app::{AnimationSystems, App, Plugin, PostUpdate, PreUpdate};
use bevy::asset::{AssetApp, AssetEvent, AssetId, AssetLoadFailedEvent, Assets, RenderAssetUsages};
use bevy::ecs::intern::Interned;
use bevy::ecs::prelude::*;
use bevy::ecs::schedule::ScheduleLabel;
use bevy::ecs::system::EntityCommands;
use bevy::math::Isometry3d;
use bevy::mesh::{Indices, Mesh, Mesh3d, PrimitiveTopology, VertexAttributeValues};
use bevy::prelude::{ChildOf, Name, Transform, Visibility};
use bevy::reflect::Reflect;
use bevy::time::Time;
use bevy::transform::TransformSystems;
use std::collections::HashSet;
use std::sync::Arc;

/// The bevy_fauna plugin.
///
/// Needs Bevy's `AssetPlugin` and `AnimationPlugin` (both in
/// `DefaultPlugins`). Runs its per-frame pipeline in `schedule` (default
/// `PostUpdate`, after transform propagation and before the mesh is
/// extracted for rendering).
pub struct FaunaPlugin {
    /// Where [`FaunaSystems`] run.
    pub schedule: Interned<dyn ScheduleLabel>,
}

impl Default for FaunaPlugin {
    fn default() -> Self {
        Self {
            schedule: PostUpdate.intern(),
        }
    }
}

impl FaunaPlugin {
    /// Runs the pipeline in another schedule.
    pub fn new(schedule: impl ScheduleLabel) -> Self {
        Self {
            schedule: schedule.intern(),
        }
    }
}

/// The plugin's system sets, in the order they run (chained):
///
/// 1. [`FaunaSystems::Pose`]: an [`AnimalPose`] that changed is written to
///    the segment transforms (before transform propagation, after Bevy's
///    animation, which writes the same transforms when a clip plays).
/// 2. [`FaunaSystems::Frames`]: each segment's frame in the animal frame,
///    from the segment transforms (rest × joint state, §3).
/// 3. [`FaunaSystems::Muscles`]: muscle reshaping (eq. 1–3).
/// 4. [`FaunaSystems::Ellipsoids`]: every ellipsoid's world matrix and its
///    inverse (§3.1), also copied to each part entity's
///    [`PresentEllipsoids`].
/// 5. [`FaunaSystems::Reproject`]: each skin point's last local position
///    mapped to the animal frame by its ellipsoid's new matrix (§3.8).
/// 6. [`FaunaSystems::Relax`]: spring relaxation, N iterations (eq. 16–17),
///    or baked playback.
/// 7. [`FaunaSystems::StoreLocal`]: new positions stored back in the
///    ellipsoid frames.
/// 8. [`FaunaSystems::Mesh`]: normals, and positions and normals written
///    into the skin mesh in place.
///
/// Sets 2–8 run after `TransformSystems::Propagate`. Animals are processed
/// in parallel on Bevy's compute task pool.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FaunaSystems {
    /// Apply [`AnimalPose`] to segment transforms.
    Pose,
    /// Segment frames.
    Frames,
    /// Muscle reshaping.
    Muscles,
    /// Ellipsoid matrices.
    Ellipsoids,
    /// Skin reprojection.
    Reproject,
    /// Skin relaxation.
    Relax,
    /// Store local positions.
    StoreLocal,
    /// Normals and mesh writing.
    Mesh,
}

/// Global settings.
#[derive(Resource, Reflect, Clone, Debug, Default)]
#[reflect(Resource)]
pub struct FaunaSettings {
    /// Relaxation settings for animals without an [`AnimalRelax`].
    pub relax: RelaxSettings,
}

impl Plugin for FaunaPlugin {
    fn build(&self, app: &mut App) {
        if !app.world().contains_resource::<Assets<Mesh>>() {
            app.init_asset::<Mesh>();
        }
        app.init_asset::<AnimalAsset>()
            .init_asset_loader::<AnimalAssetLoader>()
            .init_resource::<FaunaSettings>()
            .register_type::<FaunaSettings>()
            .register_type::<Animal>()
            .register_type::<AnimalPose>()
            .register_type::<AnimalRelax>()
            .register_type::<AnimalRig>()
            .register_type::<SegmentOf>()
            .register_type::<PartOf>()
            .register_type::<PresentEllipsoids>()
            .register_type::<SkinVertices>()
            .register_type::<SkinMotion>()
            .register_type::<AnimalLoadError>()
            .add_systems(PreUpdate, (record_load_errors, spawn_animals).chain());
        // Clips are labeled assets of the animal: without Bevy's animation
        // plugin their asset types still have to exist.
        Self::ensure_assets(app);
        let s = self.schedule;
        app.configure_sets(
            s,
            FaunaSystems::Pose
                .after(AnimationSystems)
                .before(TransformSystems::Propagate),
        );
        app.configure_sets(
            s,
            (
                FaunaSystems::Frames,
                FaunaSystems::Muscles,
                FaunaSystems::Ellipsoids,
                FaunaSystems::Reproject,
                FaunaSystems::Relax,
                FaunaSystems::StoreLocal,
                FaunaSystems::Mesh,
            )
                .chain()
                .after(FaunaSystems::Pose)
                .after(TransformSystems::Propagate),
        );
        app.add_systems(s, apply_pose.in_set(FaunaSystems::Pose))
            .add_systems(s, segment_frames.in_set(FaunaSystems::Frames))
            .add_systems(s, reshape_muscles.in_set(FaunaSystems::Muscles))
            .add_systems(
                s,
                (place_ellipsoids, present_ellipsoids)
                    .chain()
                    .in_set(FaunaSystems::Ellipsoids),
            )
            .add_systems(s, reproject.in_set(FaunaSystems::Reproject))
            .add_systems(s, (relax, play_baked).in_set(FaunaSystems::Relax))
            .add_systems(s, store_local.in_set(FaunaSystems::StoreLocal))
            .add_systems(
                s,
                (compute_normals, write_meshes)
                    .chain()
                    .in_set(FaunaSystems::Mesh),
            );
    }
}

impl FaunaPlugin {
    fn ensure_assets(app: &mut App) {
        use bevy::animation::{AnimationClip, graph::AnimationGraph};
        if !app.world().contains_resource::<Assets<AnimationClip>>() {
            app.init_asset::<AnimationClip>();
        }
        if !app.world().contains_resource::<Assets<AnimationGraph>>() {
            app.init_asset::<AnimationGraph>();
        }
    }
}

fn transform_of(iso: Isometry3d) -> Transform {
    Transform::from_isometry(iso)
}

/// Marks animals whose asset failed to load with [`AnimalLoadError`].
fn record_load_errors(
    mut commands: Commands,
    mut failures: MessageReader<AssetLoadFailedEvent<AnimalAsset>>,
    animals: Query<(Entity, &Animal)>,
) {
    for failure in failures.read() {
        for (e, animal) in &animals {
            if animal.0.id() == failure.id {
                commands
                    .entity(e)
                    .insert(AnimalLoadError(failure.error.to_string()));
            }
        }
    }
}

/// Builds (or, after a hot reload, rebuilds) the entities of every animal
/// whose asset is ready.
#[allow(clippy::too_many_arguments)]
fn spawn_animals(
    mut commands: Commands,
    mut events: MessageReader<AssetEvent<AnimalAsset>>,
    assets: Res<Assets<AnimalAsset>>,
    mut meshes: ResMut<Assets<Mesh>>,
    new: Query<(Entity, &Animal, Option<&AnimalPose>), Without<AnimalRig>>,
    built: Query<(Entity, &Animal, &AnimalRig, Option<&AnimalPose>)>,
    players: Query<(), With<AnimationPlayer>>,
    #[cfg(feature = "render")] mut materials: Option<ResMut<Assets<bevy::pbr::StandardMaterial>>>,
) {
    let modified: HashSet<AssetId<AnimalAsset>> = events
        .read()
        .filter_map(|e| match e {
            AssetEvent::Modified { id } => Some(*id),
            _ => None,
        })
        .collect();
    let mut todo = Vec::new();
    for (e, animal, pose) in &new {
        if let Some(asset) = assets.get(&animal.0) {
            todo.push((e, animal.0.id(), asset, pose));
        }
    }
    for (e, animal, rig, pose) in &built {
        let id = animal.0.id();
        if (rig.asset != id || modified.contains(&id))
            && let Some(asset) = assets.get(id)
        {
            // Tear down what was built; keep the animal entity and its pose.
            if let Some(&root) = rig.segments.first() {
                commands.entity(root).despawn();
            }
            if let Some(skin) = rig.skin {
                commands.entity(skin).despawn();
            }
            todo.push((e, id, asset, pose));
        }
    }
    for (e, id, asset, pose) in todo {
        let anatomy = asset.anatomy.clone();
        let tree = &anatomy.tree;
        let mut rest = anatomy.rest_pose();
        if let Some(p) = pose.filter(|p| p.0.rotations.len() == tree.len()) {
            rest = p.0.clone();
        }
        let targets = segment_target_ids(tree);
        let mut segments: Vec<Entity> = Vec::with_capacity(tree.len());
        for (i, s) in tree.segments().iter().enumerate() {
            let sid = SegmentId(i as u32);
            let parent = s.parent.map_or(e, |p| segments[p.index()]);
            let seg = commands
                .spawn((
                    Name::new(s.name.clone()),
                    SegmentOf {
                        animal: e,
                        segment: sid,
                    },
                    transform_of(tree.local_frame(sid, rest.get(sid))),
                    Visibility::default(),
                    targets[i],
                    AnimatedBy(e),
                    ChildOf(parent),
                ))
                .id();
            segments.push(seg);
        }
        let parts = spawn_parts(&mut commands, e, &anatomy, &segments);
        let skin = asset.skin.as_ref().map(|skin| {
            let state = SkinState::new(skin, &anatomy);
            let mesh = meshes.add(skin_mesh(skin, &state, asset.coat.as_ref()));
            #[cfg_attr(not(feature = "render"), allow(unused_mut))]
            let mut entity = commands.spawn((
                Name::new("skin"),
                SkinVertices {
                    animal: e,
                    skin: skin.clone(),
                },
                SkinMotion {
                    state,
                    mesh: mesh.clone(),
                },
                Mesh3d(mesh),
                Transform::default(),
                Visibility::default(),
                ChildOf(e),
            ));
            #[cfg(feature = "render")]
            if let Some(materials) = materials.as_deref_mut() {
                entity.insert(bevy::pbr::MeshMaterial3d(materials.add(
                    bevy::pbr::StandardMaterial {
                        // Vertex colours (the coat) multiply the base colour.
                        base_color: if asset.coat.is_some() {
                            bevy::color::Color::WHITE
                        } else {
                            bevy::color::Color::srgb(0.78, 0.62, 0.48)
                        },
                        perceptual_roughness: 0.8,
                        ..Default::default()
                    },
                )));
            }
            entity.id()
        });
        let state = crate::anatomy::AnatomyState::new(&anatomy, &rest);
        let mut root = commands.entity(e);
        root.remove::<AnimalLoadError>();
        root.insert(AnimalRig {
            asset: id,
            anatomy,
            segments,
            parts,
            skin,
            state,
        });
        if players.get(e).is_err() {
            root.insert((
                AnimationPlayer::default(),
                AnimationGraphHandle(asset.graph.clone()),
            ));
        }
    }
}

fn spawn_parts(
    commands: &mut Commands,
    animal: Entity,
    anatomy: &Anatomy,
    segments: &[Entity],
) -> Vec<Entity> {
    let mut out = Vec::new();
    let mut first = 0u32;
    let mut spawn =
        |name: String, count: u32, segment: SegmentId, authored: &dyn Fn(&mut EntityCommands)| {
            let mut e = commands.spawn((
                Name::new(name),
                PartOf {
                    animal,
                    first,
                    count,
                },
                PresentEllipsoids::default(),
                Transform::default(),
                Visibility::default(),
                ChildOf(segments[segment.index()]),
            ));
            authored(&mut e);
            out.push(e.id());
            first += count;
        };
    for b in &anatomy.bones {
        spawn(format!("bone {}", b.name), 3, b.segment, &|e| {
            e.insert(AuthoredBone(b.clone()));
        });
    }
    for m in &anatomy.muscles {
        spawn(format!("muscle {}", m.name), 3, m.origin_segment, &|e| {
            e.insert(AuthoredMuscle(m.clone()));
        });
    }
    for s in &anatomy.stuffings {
        spawn(format!("stuffing {}", s.name), 1, s.segment, &|e| {
            e.insert(AuthoredStuffing(s.clone()));
        });
    }
    out
}

/// The skin mesh at its present state: positions, normals, UVs from the
/// anchor parameterisation, the coat as vertex colours, and the triangles.
pub fn skin_mesh(
    skin: &crate::skin::Skin,
    state: &SkinState,
    coat: Option<&crate::skin::coat::Coat>,
) -> Mesh {
    let uv: Vec<[f32; 2]> = skin
        .anchor
        .iter()
        .map(|a| {
            let u = a.y.atan2(a.x) / std::f32::consts::TAU + 0.5;
            let v = a.z.clamp(-1.0, 1.0).acos() / std::f32::consts::PI;
            [u, v]
        })
        .collect();
    let mut mesh = Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::default(),
    )
    .with_inserted_attribute(
        Mesh::ATTRIBUTE_POSITION,
        state
            .positions
            .iter()
            .map(|p| p.to_array())
            .collect::<Vec<_>>(),
    )
    .with_inserted_attribute(
        Mesh::ATTRIBUTE_NORMAL,
        state
            .normals
            .iter()
            .map(|p| p.to_array())
            .collect::<Vec<_>>(),
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_UV_0, uv)
    .with_inserted_indices(Indices::U32(
        skin.triangles.iter().flatten().copied().collect(),
    ));
    if let Some(coat) = coat {
        mesh.insert_attribute(Mesh::ATTRIBUTE_COLOR, coat.colors(&skin.rest_positions));
    }
    mesh
}

/// Set 1.
fn apply_pose(
    animals: Query<(&AnimalPose, &AnimalRig), Changed<AnimalPose>>,
    mut transforms: Query<&mut Transform, With<SegmentOf>>,
) {
    for (pose, rig) in &animals {
        let tree = &rig.anatomy.tree;
        for (i, &seg) in rig.segments.iter().enumerate() {
            let id = SegmentId(i as u32);
            if let Ok(mut t) = transforms.get_mut(seg) {
                let want = transform_of(tree.local_frame(id, pose.0.get(id)));
                if *t != want {
                    *t = want;
                }
            }
        }
    }
}

/// Set 2.
fn segment_frames(mut rigs: Query<&mut AnimalRig>, segments: Query<&Transform, With<SegmentOf>>) {
    rigs.par_iter_mut().for_each(|mut rig| {
        let rig = &mut *rig;
        let tree = &rig.anatomy.tree;
        rig.state.frames.clear();
        for (i, s) in tree.segments().iter().enumerate() {
            let local = segments.get(rig.segments[i]).map_or_else(
                |_| tree.local_frame(SegmentId(i as u32), Default::default()),
                |t| Isometry3d::new(t.translation, t.rotation.normalize()),
            );
            let frame = match s.parent {
                Some(p) => rig.state.frames[p.index()] * local,
                None => local,
            };
            rig.state.frames.push(frame);
        }
    });
}

/// Set 3.
fn reshape_muscles(mut rigs: Query<&mut AnimalRig>) {
    rigs.par_iter_mut().for_each(|mut rig| {
        let rig = &mut *rig;
        rig.state.update_muscles(&rig.anatomy);
    });
}

/// Set 4.
fn place_ellipsoids(mut rigs: Query<&mut AnimalRig>) {
    rigs.par_iter_mut().for_each(|mut rig| {
        let rig = &mut *rig;
        rig.state.place_ellipsoids(&rig.anatomy);
    });
}

/// Set 4, for inspection and drawing.
fn present_ellipsoids(
    mut parts: Query<(&PartOf, &mut PresentEllipsoids)>,
    rigs: Query<&AnimalRig>,
) {
    parts.par_iter_mut().for_each(|(part, mut present)| {
        if let Ok(rig) = rigs.get(part.animal) {
            let r = part.first as usize..(part.first + part.count) as usize;
            if let Some(src) = rig.state.ellipsoids.get(r) {
                present.0.clear();
                present.0.extend_from_slice(src);
            }
        }
    });
}

fn settings_for<'a>(
    animal: Entity,
    overrides: &'a Query<&AnimalRelax>,
    global: &'a FaunaSettings,
) -> &'a RelaxSettings {
    overrides.get(animal).map_or(&global.relax, |r| &r.0)
}

/// Set 5.
fn reproject(
    mut skins: Query<(&SkinVertices, &mut SkinMotion), Without<BakedPlayback>>,
    rigs: Query<&AnimalRig>,
) {
    skins.par_iter_mut().for_each(|(v, mut m)| {
        if let Some(ellipsoids) = rigs.get(v.animal).ok().and_then(|r| r.placed_ellipsoids()) {
            m.state.reproject(&v.skin, ellipsoids);
        }
    });
}

/// Set 6.
fn relax(
    mut skins: Query<(&SkinVertices, &mut SkinMotion), Without<BakedPlayback>>,
    rigs: Query<&AnimalRig>,
    overrides: Query<&AnimalRelax>,
    settings: Res<FaunaSettings>,
) {
    skins.par_iter_mut().for_each(|(v, mut m)| {
        if let Some(ellipsoids) = rigs.get(v.animal).ok().and_then(|r| r.placed_ellipsoids()) {
            let s = settings_for(v.animal, &overrides, &settings);
            m.state.relax(&v.skin, ellipsoids, s);
        }
    });
}

/// Set 6, for skins with a [`BakedPlayback`].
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

/// Set 7.
fn store_local(
    mut skins: Query<(&SkinVertices, &mut SkinMotion), Without<BakedPlayback>>,
    rigs: Query<&AnimalRig>,
) {
    skins.par_iter_mut().for_each(|(v, mut m)| {
        if let Some(ellipsoids) = rigs.get(v.animal).ok().and_then(|r| r.placed_ellipsoids()) {
            m.state.store_local(&v.skin, ellipsoids);
        }
    });
}

/// Set 8.
fn compute_normals(mut skins: Query<(&SkinVertices, &mut SkinMotion), Without<BakedPlayback>>) {
    skins.par_iter_mut().for_each(|(v, mut m)| {
        m.state.compute_normals(&v.skin);
    });
}

/// Set 8: positions and normals copied into the mesh's own buffers.
fn write_meshes(skins: Query<&SkinMotion>, mut meshes: ResMut<Assets<Mesh>>) {
    for m in &skins {
        let Some(mut mesh) = meshes.get_mut(&m.mesh) else {
            continue;
        };
        for (attribute, src) in [
            (Mesh::ATTRIBUTE_POSITION, &m.state.positions),
            (Mesh::ATTRIBUTE_NORMAL, &m.state.normals),
        ] {
            if let Some(VertexAttributeValues::Float32x3(dst)) = mesh.attribute_mut(attribute)
                && dst.len() == src.len()
            {
                for (d, s) in dst.iter_mut().zip(src) {
                    *d = s.to_array();
                }
            }
        }
    }
}

/// Shared-ownership helper for code that edits an animal's skin: the
/// asset's copy is shared, so the first edit clones it.
pub fn skin_mut(v: &mut SkinVertices) -> &mut crate::skin::Skin {
    Arc::make_mut(&mut v.skin)
}
