//! Many animals at once, with level of detail: a hundred two-armed
//! structures waving in a field, the far ones relaxing with fewer
//! iterations (or none), the ones behind the camera skipping their skin's
//! work. The window title shows how many relax at each level.
//!
//! ```sh
//! cargo run --release --example herd
//! ```

use bevy::prelude::*;
use bevy_fauna::detail::{LevelOfDetail, SkinDetail};
use bevy_fauna::prelude::*;

fn main() {
    App::new()
        .add_plugins((
            DefaultPlugins.set(AssetPlugin {
                file_path: concat!(env!("CARGO_MANIFEST_DIR"), "/assets").into(),
                ..Default::default()
            }),
            FaunaPlugins::default(),
        ))
        .insert_resource(FaunaSettings {
            lod: Some(LevelOfDetail::default()),
            ..Default::default()
        })
        .add_systems(Startup, setup)
        .add_systems(Update, (wave, title))
        .run();
}

fn setup(mut commands: Commands, assets: Res<AssetServer>) {
    let spec = assets.load("animals/two_armed/two_armed.animal.ron");
    for i in 0..100 {
        let (x, z) = ((i % 10) as f32 - 4.5, (i / 10) as f32);
        commands.spawn((
            Animal(spec.clone()),
            Transform::from_xyz(x * 2.5, 0.0, -z * 6.0),
        ));
    }
    commands.spawn((
        Camera3d::default(),
        Transform::from_xyz(0.0, 2.0, 6.0).looking_at(Vec3::new(0.0, 1.0, -20.0), Vec3::Y),
    ));
    commands.spawn((
        DirectionalLight::default(),
        Transform::from_xyz(2.0, 6.0, 3.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
}

/// Each animal waves once built, a little after the last.
fn wave(
    mut animals: Query<(&Animal, &mut AnimationPlayer), Added<AnimalRig>>,
    assets: Res<Assets<AnimalAsset>>,
    mut started: Local<u32>,
) {
    for (animal, mut player) in &mut animals {
        if let Some(clip) = assets.get(&animal.0).and_then(|a| a.clips.first()) {
            player
                .play(clip.node)
                .repeat()
                .seek_to(*started as f32 * 0.05);
            *started += 1;
        }
    }
}

/// How many skins relax at each level, and how many are unseen.
fn title(details: Query<&SkinDetail>, mut windows: Query<&mut Window>) {
    let mut count = std::collections::BTreeMap::new();
    let mut unseen = 0;
    for d in &details {
        if d.seen {
            *count.entry(d.iterations).or_insert(0) += 1;
        } else {
            unseen += 1;
        }
    }
    if let Ok(mut w) = windows.single_mut() {
        let levels: Vec<String> = count
            .iter()
            .rev()
            .map(|(it, n)| format!("{n} at {it} it."))
            .collect();
        w.title = format!("herd: {}, {unseen} unseen", levels.join(", "));
    }
}
