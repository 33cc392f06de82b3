//! Spawning: the `.animal.ron` asset and, for each [`Animal`] whose asset is
//! ready (or was reloaded), its segment, part and skin entities.

use super::components::*;
use crate::anatomy::{Anatomy, SegmentId};
use crate::animation::MuscleActivation;
use crate::animation::segment_target_ids;
use crate::asset::{AnimalAsset, AnimalAssetLoader};
use crate::skin::SkinState;
use crate::skin::mesh::{drawn_mesh, skin_mesh};
use bevy::animation::graph::AnimationGraphHandle;
use bevy::animation::{AnimatedBy, AnimationPlayer};
use bevy::app::{App, Plugin, PreUpdate};
use bevy::asset::{AssetApp, AssetEvent, AssetId, AssetLoadFailedEvent, Assets};
use bevy::ecs::prelude::*;
use bevy::ecs::system::{EntityCommands, SystemParam};
use bevy::mesh::{Mesh, Mesh3d};
use bevy::prelude::{ChildOf, Name, Transform, Visibility};
use std::collections::HashSet;

/// The animal asset and spawning. Spawning runs in `PreUpdate` whatever
/// the group's schedule: the entities must exist before the frame's
/// animation and rig run.
pub struct FaunaAssetPlugin;

impl Plugin for FaunaAssetPlugin {
    fn build(&self, app: &mut App) {
        if !app.world().contains_resource::<Assets<Mesh>>() {
            app.init_asset::<Mesh>();
        }
        // Clips are labeled assets of the animal: without Bevy's animation
        // plugin their asset types still have to exist.
        {
            use bevy::animation::{AnimationClip, graph::AnimationGraph};
            if !app.world().contains_resource::<Assets<AnimationClip>>() {
                app.init_asset::<AnimationClip>();
            }
            if !app.world().contains_resource::<Assets<AnimationGraph>>() {
                app.init_asset::<AnimationGraph>();
            }
        }
        let loader = AnimalAssetLoader::default();
        app.insert_resource(LookTypes(loader.look.clone()));
        LookTypes::update(app);
        app.init_asset::<AnimalAsset>()
            .register_asset_loader(loader)
            .register_type::<Animal>()
            .register_type::<AnimalPose>()
            .register_type::<AnimalRelax>()
            .register_type::<AnimalJiggle>()
            .register_type::<AnimalReflex>()
            .register_type::<MuscleActivation>()
            .register_type::<SkinJiggle>()
            .register_type::<Skinning>()
            .register_type::<CustomSkinMaterial>()
            .register_type::<AnimalRig>()
            .register_type::<RigState>()
            .register_type::<SegmentOf>()
            .register_type::<RigSegments>()
            .register_type::<PartOf>()
            .register_type::<RigParts>()
            .register_type::<SkinOf>()
            .register_type::<RigSkin>()
            .register_type::<AuthoredBone>()
            .register_type::<AuthoredMuscle>()
            .register_type::<AuthoredStuffing>()
            .register_type::<PresentEllipsoids>()
            .register_type::<SkinVertices>()
            .register_type::<SkinMotion>()
            .register_type::<BakedPlayback>()
            .register_type::<AnimalLoadError>()
            .add_systems(PreUpdate, (record_load_errors, spawn_animals).chain());
    }

    /// A model's own material and textures are labeled assets of the
    /// animal, made only when the app has their asset types (Bevy's image
    /// and PBR plugins, or `init_asset::<Image>()` and
    /// `init_asset::<StandardMaterial>()` in a headless app): checked when
    /// this plugin is built and again once every plugin is.
    fn finish(&self, app: &mut App) {
        LookTypes::update(app);
    }
}

/// The loader's switch for a model's own look (see
/// [`FaunaAssetPlugin::finish`]).
#[derive(Resource)]
struct LookTypes(std::sync::Arc<std::sync::atomic::AtomicBool>);

impl LookTypes {
    fn update(app: &App) {
        #[cfg(feature = "render")]
        let present = app
            .world()
            .contains_resource::<Assets<bevy::image::Image>>()
            && app
                .world()
                .contains_resource::<Assets<bevy::pbr::StandardMaterial>>();
        #[cfg(not(feature = "render"))]
        let present = false;
        if let Some(l) = app.world().get_resource::<LookTypes>() {
            l.0.store(present, std::sync::atomic::Ordering::Relaxed);
        }
    }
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
                let message = failure.error.to_string();
                commands.entity(e).insert(AnimalLoadError(message.clone()));
                commands.trigger(AnimalLoadFailed { entity: e, message });
            }
        }
    }
}

/// What spawning writes to: entities, meshes and (with `render`) the
/// default skin material.
#[derive(SystemParam)]
struct Spawner<'w, 's> {
    commands: Commands<'w, 's>,
    meshes: ResMut<'w, Assets<Mesh>>,
    #[cfg_attr(
        not(feature = "render"),
        expect(dead_code, reason = "read by the default material, feature `render`")
    )]
    settings: Res<'w, super::FaunaSettings>,
    #[cfg(feature = "render")]
    materials: Option<ResMut<'w, Assets<bevy::pbr::StandardMaterial>>>,
}

/// An animal not built yet.
type Unbuilt<'a> = (
    Entity,
    &'a Animal,
    Option<&'a AnimalPose>,
    Has<CustomSkinMaterial>,
);

/// An animal already built, with what a rebuild tears down.
type Built<'a> = (
    Entity,
    &'a Animal,
    &'a AnimalRig,
    Option<&'a AnimalPose>,
    Option<&'a RigSegments>,
    Option<&'a RigSkin>,
    Has<CustomSkinMaterial>,
);

/// Builds (or, after a hot reload, rebuilds) the entities of every animal
/// whose asset is ready.
fn spawn_animals(
    mut spawner: Spawner,
    mut events: MessageReader<AssetEvent<AnimalAsset>>,
    assets: Res<Assets<AnimalAsset>>,
    new: Query<Unbuilt, Without<AnimalRig>>,
    built: Query<Built>,
    players: Query<(), With<AnimationPlayer>>,
) {
    let modified: HashSet<AssetId<AnimalAsset>> = events
        .read()
        .filter_map(|e| match e {
            AssetEvent::Modified { id } => Some(*id),
            _ => None,
        })
        .collect();
    for (e, animal, pose, custom) in &new {
        if let Some(asset) = assets.get(&animal.0) {
            spawner.build(e, animal.0.id(), asset, pose, players.contains(e), custom);
        }
    }
    for (e, animal, rig, pose, segments, skin, custom) in &built {
        let id = animal.0.id();
        if (rig.asset != id || modified.contains(&id))
            && let Some(asset) = assets.get(id)
        {
            // Tear down what was built; keep the animal entity and its pose.
            // The root segment takes the others with it (hierarchy).
            if let Some(&root) = segments.and_then(|s| s.first()) {
                spawner.commands.entity(root).despawn();
            }
            if let Some(skin) = skin {
                spawner.commands.entity(skin.entity()).despawn();
            }
            spawner.build(e, id, asset, pose, players.contains(e), custom);
            spawner.commands.trigger(AnimalReloaded { entity: e });
        }
    }
}

impl Spawner<'_, '_> {
    /// Spawns the segments, parts and skin of the animal `e`.
    fn build(
        &mut self,
        e: Entity,
        id: AssetId<AnimalAsset>,
        asset: &AnimalAsset,
        pose: Option<&AnimalPose>,
        has_player: bool,
        #[cfg_attr(
            not(feature = "render"),
            expect(unused_variables, reason = "read for `render`")
        )]
        custom_material: bool,
    ) {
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
            let seg = self
                .commands
                .spawn((
                    Name::new(s.name.clone()),
                    SegmentOf {
                        animal: e,
                        segment: sid,
                    },
                    Transform::from_isometry(tree.local_frame(sid, rest.get(sid))),
                    Visibility::default(),
                    targets[i],
                    AnimatedBy(e),
                    ChildOf(parent),
                ))
                .id();
            segments.push(seg);
        }
        spawn_parts(&mut self.commands, e, &anatomy, &segments);
        if let Some(skin) = asset.skin.as_ref() {
            let state = SkinState::new(skin, &anatomy);
            // A drawing made for another skin (the editor regrew it) is
            // dropped: the grown skin draws itself.
            let drawing = asset.drawing.clone().filter(|d| d.fits(skin));
            let mesh = self.meshes.add(match &drawing {
                Some(d) => drawn_mesh(d, &state),
                None => skin_mesh(skin, &state, asset.coat.as_ref()),
            });
            #[cfg(feature = "render")]
            let coated =
                asset.coat.is_some() || drawing.as_ref().is_some_and(|d| !d.colors.is_empty());
            #[cfg(feature = "render")]
            let own_material = asset.material.clone().filter(|_| drawing.is_some());
            #[cfg_attr(
                not(feature = "render"),
                expect(unused_mut, unused_variables, reason = "only `render` adds to it")
            )]
            let mut entity = self.commands.spawn((
                Name::new("skin"),
                SkinOf(e),
                SkinVertices {
                    skin: skin.clone(),
                    weights: asset.weights.clone().filter(|w| w.len() == skin.len()),
                    drawing,
                },
                SkinMotion {
                    state,
                    mesh: mesh.clone(),
                    vertices: Default::default(),
                },
                Mesh3d(mesh),
                Transform::default(),
                Visibility::default(),
                ChildOf(e),
            ));
            #[cfg(feature = "render")]
            if custom_material {
                // The user's own, put on by `FaunaMaterialPlugin`.
            } else if let Some(own) = own_material {
                // The model's own material, shared by every animal of it.
                entity.insert(bevy::pbr::MeshMaterial3d(own));
            } else if !self.settings.default_material {
                // The app adds its own.
            } else if let Some(materials) = self.materials.as_deref_mut() {
                entity.insert(bevy::pbr::MeshMaterial3d(
                    materials.add(default_material(coated)),
                ));
            }
        }
        let state = RigState::new(&anatomy, &rest);
        let mut root = self.commands.entity(e);
        root.remove::<AnimalLoadError>();
        root.insert((AnimalRig { asset: id, anatomy }, state));
        if !has_player {
            root.insert((
                AnimationPlayer::default(),
                AnimationGraphHandle(asset.graph.clone()),
            ));
        }
    }
}

/// The skin's default material: the coat's vertex colours multiply the
/// base colour, so a coated skin starts from white.
#[cfg(feature = "render")]
fn default_material(coated: bool) -> bevy::pbr::StandardMaterial {
    bevy::pbr::StandardMaterial {
        base_color: if coated {
            bevy::color::Color::WHITE
        } else {
            bevy::color::Color::srgb(0.78, 0.62, 0.48)
        },
        perceptual_roughness: 0.8,
        ..Default::default()
    }
}

/// One entity per bone, muscle and stuffing, child of its segment; no
/// `Transform` (its present shape is its [`PresentEllipsoids`], in the
/// animal frame), so transform propagation skips the parts: a herd of a
/// hundred cats has 17,500 of them.
fn spawn_parts(commands: &mut Commands, animal: Entity, anatomy: &Anatomy, segments: &[Entity]) {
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
                ChildOf(segments[segment.index()]),
            ));
            authored(&mut e);
            first += count;
        };
    for b in &anatomy.bones {
        spawn(format!("bone {}", b.name), 3, b.segment, &|e| {
            e.insert(AuthoredBone(b.clone()));
        });
    }
    let muscle_targets = crate::animation::muscle_target_ids(anatomy);
    for (m, target) in anatomy.muscles.iter().zip(muscle_targets) {
        spawn(format!("muscle {}", m.name), 3, m.origin_segment, &|e| {
            // Clips key its activation (the animal's player drives it).
            e.insert((
                AuthoredMuscle(m.clone()),
                MuscleActivation::default(),
                target,
                AnimatedBy(animal),
            ));
        });
    }
    for s in &anatomy.stuffings {
        spawn(format!("stuffing {}", s.name), 1, s.segment, &|e| {
            e.insert(AuthoredStuffing(s.clone()));
        });
    }
}
