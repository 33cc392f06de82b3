//! The skin in a material of your own: `SkinMaterial<M>` on the animal and
//! `FaunaMaterialPlugin::<M>` for its type. Any Bevy `Material` works (an
//! `ExtendedMaterial` toon shader, say); this one is a plain
//! `StandardMaterial`, glossy and blue, which the skin keeps through hot
//! reloads of the animal's files.
//!
//! ```sh
//! cargo run --example custom_material
//! ```

use bevy::prelude::*;
use bevy_fauna::prelude::*;

fn main() {
    App::new()
        .add_plugins((
            DefaultPlugins.set(AssetPlugin {
                file_path: concat!(env!("CARGO_MANIFEST_DIR"), "/assets").into(),
                ..Default::default()
            }),
            FaunaPlugins::default(),
            FaunaMaterialPlugin::<StandardMaterial>::default(),
        ))
        .add_systems(Startup, setup)
        .run();
}

fn setup(
    mut commands: Commands,
    assets: Res<AssetServer>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let glossy = materials.add(StandardMaterial {
        base_color: Color::srgb(0.2, 0.35, 0.8),
        perceptual_roughness: 0.15,
        metallic: 0.0,
        ..Default::default()
    });
    commands.spawn((
        Animal(assets.load("animals/cat/cat.animal.ron")),
        SkinMaterial(glossy),
    ));
    commands.spawn((
        Camera3d::default(),
        Transform::from_xyz(1.2, 0.6, 1.4).looking_at(Vec3::new(0.0, 0.25, 0.0), Vec3::Y),
    ));
    commands.spawn((
        DirectionalLight::default(),
        Transform::from_xyz(2.0, 4.0, 3.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
}
