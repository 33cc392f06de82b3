//! One animal, the README's quick start: the two-armed structure of the
//! paper's §4.1 waving under a light.
//!
//! ```sh
//! cargo run --example hello_animal
//! ```

use bevy::prelude::*;
use bevy_fauna::prelude::*;

fn main() {
    App::new()
        .add_plugins((
            DefaultPlugins.set(AssetPlugin {
                // The repository's assets, wherever the example runs from.
                file_path: concat!(env!("CARGO_MANIFEST_DIR"), "/assets").into(),
                ..Default::default()
            }),
            FaunaPlugins::default(),
        ))
        .add_systems(Startup, setup)
        .add_systems(Update, wave)
        .run();
}

fn setup(mut commands: Commands, assets: Res<AssetServer>) {
    commands.spawn(Animal(
        assets.load("animals/two_armed/two_armed.animal.ron"),
    ));
    commands.spawn((
        Camera3d::default(),
        Transform::from_xyz(0.0, 1.4, 3.5).looking_at(Vec3::new(0.0, 1.0, 0.0), Vec3::Y),
    ));
    commands.spawn((
        DirectionalLight::default(),
        Transform::from_xyz(2.0, 4.0, 3.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
}

/// Once the animal is built, plays its first clip on the `AnimationPlayer`
/// the plugin gave it.
fn wave(
    mut animals: Query<(&Animal, &mut AnimationPlayer), Added<AnimalRig>>,
    assets: Res<Assets<AnimalAsset>>,
) {
    for (animal, mut player) in &mut animals {
        if let Some(clip) = assets.get(&animal.0).and_then(|a| a.clips.first()) {
            player.play(clip.node).repeat();
        }
    }
}
