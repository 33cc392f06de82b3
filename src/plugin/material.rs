//! The user's own material on an animal's skin (feature `render`): a toon
//! shader, an `ExtendedMaterial`, any Bevy [`Material`]. Given on the
//! animal, it is put on the skin entity whenever the skin is built, so it
//! survives hot reload and regrowth (each rebuild spawns a new skin
//! entity).

use super::components::{CustomSkinMaterial, RigSkin};
use bevy::app::{App, Plugin, PostUpdate};
use bevy::asset::Handle;
use bevy::ecs::prelude::*;
use bevy::pbr::{Material, MeshMaterial3d, StandardMaterial};
use std::marker::PhantomData;

/// The skin of this animal wears `M` instead of the plugin's default
/// material (or the model's own). Needs [`FaunaMaterialPlugin::<M>`].
#[derive(Component, Clone, Debug)]
#[require(CustomSkinMaterial)]
pub struct SkinMaterial<M: Material>(pub Handle<M>);

/// Puts each animal's [`SkinMaterial<M>`] on its skin entity, in
/// `PostUpdate` (the skin entity is spawned in `PreUpdate`, so the first
/// frame it is drawn it already wears it). Add one per material type.
pub struct FaunaMaterialPlugin<M: Material>(PhantomData<M>);

impl<M: Material> Default for FaunaMaterialPlugin<M> {
    fn default() -> Self {
        Self(PhantomData)
    }
}

impl<M: Material> Plugin for FaunaMaterialPlugin<M> {
    fn build(&self, app: &mut App) {
        app.add_systems(PostUpdate, wear::<M>);
    }
}

/// Animals whose skin entity or material changed.
type Rewear<M> = Or<(Changed<SkinMaterial<M>>, Changed<RigSkin>)>;

/// Whenever an animal's skin entity or its material changes: the material
/// onto the skin, in place of the default one.
fn wear<M: Material>(
    animals: Query<(&SkinMaterial<M>, &RigSkin), Rewear<M>>,
    mut commands: Commands,
) {
    for (material, skin) in &animals {
        if let Ok(mut e) = commands.get_entity(skin.entity()) {
            e.remove::<MeshMaterial3d<StandardMaterial>>()
                .insert(MeshMaterial3d(material.0.clone()));
        }
    }
}
