//! Display layers as in the paper's figures: the texture-mapped skin, the
//! skin mesh as wireframe, bones and tendons (white), muscles (red),
//! stuffing (purple), and anchor vectors (blue: skin point → anchor on its
//! ellipsoid; red: skin point → virtual anchor).
//!
//! Ellipsoids are drawn as scaled sphere meshes (Bevy's sphere gizmo has no
//! non-uniform scale); wireframe and anchor vectors with gizmos.

use super::components::{AnimalRig, RigState, SkinMotion, SkinOf, SkinVertices};
use crate::anatomy::Tissue;
use bevy::color::Color;
use bevy::ecs::intern::Interned;
use bevy::ecs::prelude::*;
use bevy::ecs::schedule::ScheduleLabel;
use bevy::gizmos::gizmos::Gizmos;
use bevy::math::{Vec3, Vec3A};
use bevy::mesh::{Mesh, Mesh3d, Meshable};
use bevy::pbr::{MeshMaterial3d, StandardMaterial};
use bevy::prelude::{
    App, Assets, ChildOf, GlobalTransform, Handle, Plugin, PostUpdate, Sphere, Transform,
    Visibility,
};
use bevy::reflect::Reflect;

/// Which layers are shown.
#[derive(Resource, Reflect, Clone, Debug, PartialEq)]
#[reflect(Resource)]
pub struct DisplayLayers {
    /// The shaded skin.
    pub skin: bool,
    /// Skin edges as lines.
    pub wireframe: bool,
    /// Bones and tendons (white).
    pub bones: bool,
    /// Muscle bodies (red).
    pub muscles: bool,
    /// Stuffing (purple).
    pub stuffing: bool,
    /// Anchor vectors (blue to the anchor, red to the virtual anchor).
    pub anchors: bool,
}

impl Default for DisplayLayers {
    fn default() -> Self {
        Self {
            skin: true,
            wireframe: false,
            bones: false,
            muscles: false,
            stuffing: false,
            anchors: false,
        }
    }
}

impl DisplayLayers {
    /// Parses a comma-separated list of layer names (`skin`, `wireframe`,
    /// `bones`, `muscles`, `stuffing`, `anchors`, `anatomy` for the three
    /// tissue layers, `all`); also `list.parse::<DisplayLayers>()`.
    ///
    /// # Errors
    ///
    /// [`UnknownLayer`] naming the first name that is none of these.
    pub fn parse(list: &str) -> Result<Self, UnknownLayer> {
        let mut l = Self {
            skin: false,
            ..Default::default()
        };
        for name in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            match name {
                "skin" => l.skin = true,
                "wireframe" => l.wireframe = true,
                "bones" => l.bones = true,
                "muscles" => l.muscles = true,
                "stuffing" => l.stuffing = true,
                "anchors" => l.anchors = true,
                "anatomy" => (l.bones, l.muscles, l.stuffing) = (true, true, true),
                "all" => {
                    l = Self {
                        skin: true,
                        wireframe: true,
                        bones: true,
                        muscles: true,
                        stuffing: true,
                        anchors: true,
                    }
                }
                other => return Err(UnknownLayer(other.to_string())),
            }
        }
        Ok(l)
    }
}

impl std::str::FromStr for DisplayLayers {
    type Err = UnknownLayer;
    fn from_str(list: &str) -> Result<Self, UnknownLayer> {
        Self::parse(list)
    }
}

/// A display layer name [`DisplayLayers::parse`] does not know.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "unknown display layer {0:?} (skin, wireframe, bones, muscles, stuffing, anchors, anatomy, all)"
)]
pub struct UnknownLayer(pub String);

/// Draws the display layers, in [`FaunaSystems::Last`](crate::FaunaSystems::Last)
/// of the group's schedule. Needs a renderer (`DefaultPlugins`); added by
/// [`FaunaPlugins::with_debug_layers`](crate::FaunaPlugins::with_debug_layers).
pub struct FaunaDebugPlugin {
    /// Where the systems run (the group's schedule).
    pub schedule: Interned<dyn ScheduleLabel>,
}

impl Default for FaunaDebugPlugin {
    fn default() -> Self {
        Self {
            schedule: PostUpdate.intern(),
        }
    }
}

impl Plugin for FaunaDebugPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<DisplayLayers>()
            .register_type::<DisplayLayers>()
            .add_systems(
                self.schedule,
                (spawn_ellipsoid_meshes, update_ellipsoid_meshes, draw_lines)
                    .chain()
                    .in_set(crate::FaunaSystems::Last),
            );
    }
}

/// One drawn ellipsoid: which animal and which of its ellipsoids.
#[derive(Component, Clone, Copy, Debug)]
pub struct EllipsoidMesh {
    /// The animal.
    pub animal: Entity,
    /// Index in the animal's ellipsoid order.
    pub index: u32,
    /// Its tissue.
    pub tissue: Tissue,
}

/// Marks an animal whose ellipsoid meshes were made (for the rig it has).
#[derive(Component)]
struct EllipsoidMeshesFor(bevy::asset::AssetId<crate::asset::AnimalAsset>);

#[derive(Resource)]
struct DebugAssets {
    sphere: Handle<Mesh>,
    materials: [Handle<StandardMaterial>; 4],
}

fn tissue_material(t: Tissue) -> usize {
    match t {
        Tissue::Bone => 0,
        Tissue::Tendon => 1,
        Tissue::Muscle => 2,
        Tissue::Stuffing => 3,
    }
}

fn spawn_ellipsoid_meshes(
    mut commands: Commands,
    rigs: Query<(Entity, &AnimalRig, Option<&EllipsoidMeshesFor>)>,
    existing: Query<(Entity, &EllipsoidMesh)>,
    assets: Option<Res<DebugAssets>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let assets = match assets {
        Some(a) => a.clone_handles(),
        None => {
            let a = DebugAssets {
                sphere: meshes.add(Sphere::new(1.0).mesh().uv(24, 12)),
                materials: [
                    Color::srgb(0.95, 0.93, 0.88),
                    Color::srgb(0.85, 0.85, 0.8),
                    Color::srgb(0.75, 0.12, 0.1),
                    Color::srgb(0.55, 0.25, 0.7),
                ]
                .map(|c| {
                    materials.add(StandardMaterial {
                        base_color: c,
                        perceptual_roughness: 0.6,
                        ..Default::default()
                    })
                }),
            };
            let h = a.clone_handles();
            commands.insert_resource(a);
            h
        }
    };
    for (animal, rig, made) in &rigs {
        if made.is_some_and(|m| m.0 == rig.asset) {
            continue;
        }
        for (e, m) in &existing {
            if m.animal == animal {
                commands.entity(e).despawn();
            }
        }
        for (i, tag) in rig.anatomy.ellipsoid_tags().iter().enumerate() {
            commands.spawn((
                EllipsoidMesh {
                    animal,
                    index: i as u32,
                    tissue: tag.tissue,
                },
                Mesh3d(assets.sphere.clone()),
                MeshMaterial3d(assets.materials[tissue_material(tag.tissue)].clone()),
                Transform::default(),
                Visibility::Hidden,
                ChildOf(animal),
            ));
        }
        commands
            .entity(animal)
            .insert(EllipsoidMeshesFor(rig.asset));
    }
}

impl DebugAssets {
    fn clone_handles(&self) -> DebugAssets {
        DebugAssets {
            sphere: self.sphere.clone(),
            materials: self.materials.clone(),
        }
    }
}

fn update_ellipsoid_meshes(
    layers: Res<DisplayLayers>,
    rigs: Query<&RigState>,
    mut drawn: Query<(&EllipsoidMesh, &mut Transform, &mut Visibility)>,
    mut skins: Query<&mut Visibility, (With<SkinVertices>, Without<EllipsoidMesh>)>,
) {
    for mut v in &mut skins {
        let want = if layers.skin {
            Visibility::Inherited
        } else {
            Visibility::Hidden
        };
        if *v != want {
            *v = want;
        }
    }
    drawn.par_iter_mut().for_each(|(m, mut t, mut v)| {
        let show = match m.tissue {
            Tissue::Bone | Tissue::Tendon => layers.bones,
            Tissue::Muscle => layers.muscles,
            Tissue::Stuffing => layers.stuffing,
        };
        let want = if show {
            Visibility::Inherited
        } else {
            Visibility::Hidden
        };
        if *v != want {
            *v = want;
        }
        if !show {
            return;
        }
        if let Some(e) = rigs
            .get(m.animal)
            .ok()
            .and_then(|r| r.present.ellipsoids.get(m.index as usize))
        {
            *t = Transform {
                translation: e.to_world.translation.into(),
                rotation: e.to_world.rotation,
                scale: e.axes,
            };
        }
    });
}

fn draw_lines(
    layers: Res<DisplayLayers>,
    mut gizmos: Gizmos,
    skins: Query<(&SkinOf, &SkinVertices, &SkinMotion)>,
    rigs: Query<(&RigState, &GlobalTransform)>,
) {
    if !(layers.wireframe || layers.anchors) {
        return;
    }
    for (of, v, m) in &skins {
        let Ok((rig, global)) = rigs.get(of.0) else {
            continue;
        };
        let to_world = |p: Vec3| global.transform_point(p);
        let p = &m.state.positions;
        if layers.wireframe {
            let color = Color::srgba(0.1, 0.1, 0.1, 0.6);
            for a in 0..p.len() {
                for &b in v.skin.adjacency.of(a) {
                    if (b as usize) > a {
                        gizmos.line(to_world(p[a]), to_world(p[b as usize]), color);
                    }
                }
            }
        }
        if layers.anchors
            && let Some(ellipsoids) = rig.placed_ellipsoids()
        {
            let virtual_anchors = m.state.virtual_anchors_world();
            for i in 0..p.len().min(virtual_anchors.len()) {
                let e = &ellipsoids[v.skin.ellipsoid[i] as usize];
                let anchor = Vec3::from(e.param_to_world(Vec3A::from(v.skin.anchor[i])));
                gizmos.line(to_world(p[i]), to_world(anchor), Color::srgb(0.1, 0.3, 1.0));
                gizmos.line(
                    to_world(p[i]),
                    to_world(virtual_anchors[i].into()),
                    Color::srgb(1.0, 0.1, 0.1),
                );
            }
        }
    }
}
