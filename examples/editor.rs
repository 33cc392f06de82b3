//! The anatomy editor on one animal (default: the cat).
//!
//! ```sh
//! cargo run --release --features editor --example editor -- assets/animals/toad/toad.animal.ron
//! ```
//!
//! Left click selects a part (or pick it in the tree); right drag orbits,
//! the wheel zooms. Ctrl+Z / Ctrl+Y undo and redo, Ctrl+S saves (the part
//! files are rewritten atomically, the previous versions kept as `.bak`).
//! `--select NAME` starts with a part selected; `--layers LIST` the layers
//! shown (as the menagerie's); `--brush X,Y,Z,R` starts with the skin
//! brush placed at that rest-pose point with radius R (with the brush on,
//! left click places it on the skin); `--screenshot PATH --frames N` saves
//! the window after N frames and exits.

use bevy::prelude::*;
use bevy_egui::EguiContexts;
use bevy_fauna::debug::DisplayLayers;
use bevy_fauna::edit::{Editor, Selection};
use bevy_fauna::editor::FaunaEditorPlugin;
use bevy_fauna::prelude::*;

#[path = "common/mod.rs"]
mod common;
use common::{Capture, LoadFailures, Orbit, capture, keep_load_failure, orbit_camera, spawn_stage};
use std::path::PathBuf;

#[derive(Resource, Clone, Debug)]
struct Options {
    spec: PathBuf,
    select: Option<String>,
    brush: Option<[f32; 4]>,
    screenshot: Option<String>,
    frames: u32,
    layers: DisplayLayers,
}

fn options() -> Result<Options, String> {
    let mut o = Options {
        spec: PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/assets/animals/cat/cat.animal.ron"
        )),
        select: None,
        brush: None,
        screenshot: None,
        frames: 240,
        layers: DisplayLayers {
            skin: true,
            wireframe: false,
            bones: true,
            muscles: true,
            stuffing: false,
            anchors: false,
        },
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--select" => o.select = Some(value()?),
            "--brush" => {
                let v: Vec<f32> = value()?
                    .split(',')
                    .map(|x| x.trim().parse::<f32>())
                    .collect::<Result<_, _>>()
                    .map_err(|_| "--brush takes X,Y,Z,R")?;
                o.brush = Some(v.try_into().map_err(|_| "--brush takes X,Y,Z,R")?);
            }
            "--layers" => o.layers = DisplayLayers::parse(&value()?).map_err(|e| e.to_string())?,
            "--screenshot" => o.screenshot = Some(value()?),
            "--frames" => o.frames = value()?.parse().map_err(|_| "--frames takes a number")?,
            other if other.starts_with("--") => return Err(format!("unknown option {other}")),
            spec => o.spec = PathBuf::from(spec),
        }
    }
    o.spec = o
        .spec
        .canonicalize()
        .map_err(|e| format!("{}: {e}", o.spec.display()))?;
    Ok(o)
}

fn main() {
    let options = match options() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("editor: {e}");
            std::process::exit(2);
        }
    };
    // Assets are read from the directory holding the animal's folder, so
    // part files that reach into a sibling animal (`../cat/...`) resolve.
    let animal_dir = options.spec.parent().expect("a spec in a folder");
    let root = animal_dir.parent().unwrap_or(animal_dir).to_path_buf();
    App::new()
        .add_plugins((
            DefaultPlugins
                .set(AssetPlugin {
                    file_path: root.to_string_lossy().into_owned(),
                    ..Default::default()
                })
                .set(WindowPlugin {
                    primary_window: Some(Window {
                        title: "bevy_fauna editor".into(),
                        resolution: (1280, 720).into(),
                        ..Default::default()
                    }),
                    ..Default::default()
                }),
            FaunaPlugins::default().with_debug_layers(),
            FaunaEditorPlugin,
        ))
        .insert_resource(options.layers.clone())
        .insert_resource(Capture {
            path: options.screenshot.clone(),
            frames: options.frames,
            count: 1,
        })
        .insert_resource(options)
        .init_resource::<LoadFailures>()
        .add_observer(keep_load_failure)
        .add_systems(Startup, setup)
        .add_systems(
            Update,
            (block_orbit, orbit_camera, frame_animal, capture).chain(),
        )
        .run();
}

fn setup(
    mut commands: Commands,
    assets: Res<AssetServer>,
    options: Res<Options>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let dir = options.spec.parent().unwrap();
    let rel = format!(
        "{}/{}",
        dir.file_name().unwrap().to_string_lossy(),
        options.spec.file_name().unwrap().to_string_lossy()
    );
    let animal = commands.spawn(Animal(assets.load(rel))).id();
    let mut editor = Editor::new(options.spec.to_string_lossy(), animal);
    if let Some(s) = &options.select {
        editor.selection = Selection::Part(s.clone());
    }
    if let Some([x, y, z, r]) = options.brush {
        editor.brush.on = true;
        editor.brush.placed = true;
        editor.brush.stroke.center = (x, y, z);
        editor.brush.stroke.radius = r;
        editor.brush.stroke.anchor_stiffness = Some(0.2);
    }
    commands.insert_resource(editor);
    commands.spawn((
        Camera3d::default(),
        Transform::default(),
        Orbit {
            shift: 0.2,
            ..Orbit::new(Vec3::new(0.0, 0.3, 0.0), 2.0, 0.6, MouseButton::Right)
        },
    ));
    spawn_stage(&mut commands, &mut meshes, &mut materials);
}

/// Once the animal is built, aims the camera at it, standing on the ground.
fn frame_animal(
    mut added: Query<(&AnimalRig, &mut Transform), Added<AnimalRig>>,
    mut orbit: Query<&mut Orbit, Without<AnimalRig>>,
    mut framed: Local<bool>,
) {
    for (rig, mut t) in &mut added {
        let rest = AnatomyState::new(&rig.anatomy, &rig.anatomy.rest_pose());
        let (lo, hi) = rest
            .ellipsoids
            .iter()
            .fold((Vec3::MAX, Vec3::MIN), |(lo, hi), e| {
                let c = Vec3::from(e.to_world.translation);
                (
                    lo.min(c - e.axes.max_element()),
                    hi.max(c + e.axes.max_element()),
                )
            });
        if *framed || !lo.is_finite() {
            continue;
        }
        *framed = true;
        t.translation.y = -lo.y;
        if let Ok(mut o) = orbit.single_mut() {
            o.focus = Vec3::new(
                (lo.x + hi.x) / 2.0,
                (hi.y - lo.y) / 2.0,
                (lo.z + hi.z) / 2.0,
            );
            // Room on the left for the panel.
            o.distance = (hi - lo).length() * 1.6;
        }
    }
}

/// The wheel zooms only when the pointer is not over the editor window.
fn block_orbit(mut contexts: EguiContexts, mut cameras: Query<&mut Orbit>) {
    let over_ui = contexts.ctx_mut().is_ok_and(|c| c.is_pointer_over_egui());
    for mut o in &mut cameras {
        o.blocked = over_ui;
    }
}
