//! Your own rigged glTF model, spawned the way Bevy spawns any model
//! (`WorldAssetRoot` of its scene) with one more component,
//! [`AnatomySkin`]: every skinned mesh of it moved by the anatomy's skin,
//! its materials, its other nodes and its clips as they were. The clip
//! plays through an `AnimationGraph` this example builds, as a game would.
//!
//! ```sh
//! cargo run --release --example your_model -- PATH.glb [--clip NAME]
//! ```
//!
//! Flags: `--clip NAME` (default: the model's first clip), `--anatomy
//! SPEC` (part files of your own in place of the automatic fit, e.g. `fauna
//! import --skin model` of the model, edited; the path relative to the
//! model's directory), `--skinning
//! anatomy|lbs|dqs` (`lbs` gives the meshes back to Bevy's own GPU
//! skinning), `--size WxH`; headless: `--frames N` (frames after the
//! takeover), `--screenshot PNG` (saves the window then and exits),
//! `--report JSON` (writes what was taken over, then exits: `skinned_meshes`,
//! `taken_over`, `materials_unchanged`, `frames`, `nan_count`, `vertices`,
//! `clip`). The camera frames the model's bounds whatever its units, and
//! orbits; drag to turn, the wheel zooms.

mod common;

use bevy::animation::graph::{AnimationGraph, AnimationGraphHandle};
use bevy::camera::primitives::Aabb;
use bevy::gltf::Gltf;
use bevy::mesh::VertexAttributeValues;
use bevy::mesh::skinning::SkinnedMesh;
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy::world_serialization::WorldInstanceReady;
use bevy_fauna::prelude::*;
use bevy_fauna::scene::{AnatomySkinState, TakenOverMesh};
use common::{Capture, LoadFailures, Orbit, capture, keep_load_failure, orbit_camera, spawn_stage};
use std::collections::HashMap;

/// The command line.
#[derive(Resource, Clone, Debug)]
struct Options {
    file: String,
    clip: Option<String>,
    skinning: Skinning,
    frames: u32,
    screenshot: Option<String>,
    report: Option<String>,
    anatomy: Option<String>,
    size: (u32, u32),
}

fn options() -> Result<Options, String> {
    let mut args = std::env::args().skip(1);
    let mut o = Options {
        file: String::new(),
        clip: None,
        skinning: Skinning::Anatomy,
        frames: 60,
        screenshot: None,
        report: None,
        anatomy: None,
        size: (1280, 720),
    };
    let value = |flag: &str, args: &mut dyn Iterator<Item = String>| {
        args.next().ok_or_else(|| format!("{flag} needs a value"))
    };
    while let Some(a) = args.next() {
        match a.as_str() {
            "--clip" => o.clip = Some(value("--clip", &mut args)?),
            "--frames" => {
                let v = value("--frames", &mut args)?;
                o.frames = v
                    .parse()
                    .map_err(|_| format!("--frames {v}: not a count"))?;
            }
            "--screenshot" => o.screenshot = Some(value("--screenshot", &mut args)?),
            "--report" => o.report = Some(value("--report", &mut args)?),
            "--anatomy" => o.anatomy = Some(value("--anatomy", &mut args)?),
            "--skinning" => {
                o.skinning = match value("--skinning", &mut args)?.as_str() {
                    "anatomy" => Skinning::Anatomy,
                    "lbs" => Skinning::LinearBlend,
                    "dqs" => Skinning::DualQuaternion,
                    other => return Err(format!("--skinning {other}: anatomy, lbs or dqs")),
                }
            }
            "--size" => {
                let v = value("--size", &mut args)?;
                let parsed = v
                    .split_once('x')
                    .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)));
                o.size = parsed.ok_or_else(|| format!("--size {v}: WIDTHxHEIGHT"))?;
            }
            flag if flag.starts_with("--") => return Err(format!("unknown flag {flag}")),
            file if o.file.is_empty() => o.file = file.to_string(),
            extra => return Err(format!("one model at a time ({extra}?)")),
        }
    }
    if o.file.is_empty() {
        return Err("usage: your_model PATH.glb|PATH.gltf [--clip NAME] [--frames N] [--screenshot PNG] [--report JSON]".into());
    }
    Ok(o)
}

fn main() {
    let options = match options() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("your_model: {e}");
            std::process::exit(2);
        }
    };
    // Bevy's asset folder is the model's own directory.
    let path = std::path::Path::new(&options.file);
    let path = std::fs::canonicalize(path).unwrap_or_else(|e| {
        eprintln!("your_model: {}: {e}", options.file);
        std::process::exit(2);
    });
    let dir = path.parent().map(|d| d.to_string_lossy().into_owned());
    let file = path
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default();
    let headless = options.screenshot.is_some() || options.report.is_some();
    let mut app = App::new();
    app.add_plugins((
        DefaultPlugins
            .set(WindowPlugin {
                primary_window: Some(Window {
                    title: format!("bevy_fauna: {file}"),
                    resolution: options.size.into(),
                    ..Default::default()
                }),
                ..Default::default()
            })
            .set(AssetPlugin {
                file_path: dir.unwrap_or_else(|| ".".into()),
                ..Default::default()
            }),
        FaunaPlugins::default(),
    ))
    .insert_resource(Model {
        file,
        want_clip: options.clip.clone(),
        ..Default::default()
    })
    .insert_resource(options.clone())
    .insert_resource(ClearColor(Color::srgb(0.62, 0.7, 0.78)))
    .init_resource::<LoadFailures>()
    .add_observer(keep_load_failure)
    .add_observer(record_meshes)
    .add_observer(start_clip)
    .add_systems(Startup, setup)
    .add_systems(
        Update,
        (
            start_count,
            frame_model,
            turn.before(orbit_camera),
            orbit_camera,
            report,
            capture.run_if(resource_exists::<Capture>),
        ),
    );
    if headless {
        // The same frames on any machine: a fixed step per frame.
        app.insert_resource(TimeUpdateStrategy::ManualDuration(
            std::time::Duration::from_secs_f32(1.0 / 30.0),
        ));
    }
    app.run();
}

/// The model: its file, root entity, glTF asset and what the report needs.
#[derive(Resource, Default)]
struct Model {
    file: String,
    root: Option<Entity>,
    gltf: Handle<Gltf>,
    /// Each mesh entity's material before the takeover.
    materials: HashMap<Entity, AssetId<StandardMaterial>>,
    /// Skinned mesh entities found when the scene spawned.
    skinned: usize,
    /// The clip asked for (`--clip`).
    want_clip: Option<String>,
    /// The clip playing.
    clip: Option<String>,
    /// Frames since the takeover (or the failure).
    frames: Option<u32>,
    framed: bool,
}

fn setup(
    mut commands: Commands,
    assets: Res<AssetServer>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    mut model: ResMut<Model>,
    options: Res<Options>,
) {
    let file = model.file.clone();
    model.gltf = assets.load(file.clone());
    // The standard way to spawn a model, plus `AnatomySkin`.
    let root = commands
        .spawn((
            WorldAssetRoot(assets.load(GltfAssetLabel::Scene(0).from_asset(file.clone()))),
            AnatomySkin,
            options.skinning,
            Name::new(file),
        ))
        .id();
    if let Some(spec) = &options.anatomy {
        commands
            .entity(root)
            .insert(SceneAnatomy(assets.load(spec.clone())));
    }
    model.root = Some(root);
    commands.spawn((
        Camera3d::default(),
        Orbit::new(Vec3::ZERO, 4.0, 0.6, MouseButton::Left),
        Transform::default(),
    ));
    spawn_stage(&mut commands, &mut meshes, &mut materials);
}

/// When the scene is spawned, before the takeover: each mesh entity's
/// material, and how many are skinned.
fn record_meshes(
    ready: On<WorldInstanceReady>,
    mut model: ResMut<Model>,
    children: Query<&Children>,
    meshes: Query<(&MeshMaterial3d<StandardMaterial>, Has<SkinnedMesh>)>,
) {
    if model.root != Some(ready.entity) {
        return;
    }
    for e in children.iter_descendants(ready.entity) {
        if let Ok((material, skinned)) = meshes.get(e) {
            model.materials.insert(e, material.0.id());
            model.skinned += usize::from(skinned);
        }
    }
}

/// When the scene is spawned: plays the clip through a graph of our own
/// on its `AnimationPlayer`, as a game would.
fn start_clip(
    ready: On<WorldInstanceReady>,
    mut commands: Commands,
    mut model: ResMut<Model>,
    gltfs: Res<Assets<Gltf>>,
    mut graphs: ResMut<Assets<AnimationGraph>>,
    children: Query<&Children>,
    mut players: Query<&mut AnimationPlayer>,
) {
    if model.root != Some(ready.entity) {
        return;
    }
    let Some(gltf) = gltfs.get(&model.gltf) else {
        warn!("{}: the glTF asset is not loaded: no clip", model.file);
        return;
    };
    let name_of = |h: &Handle<AnimationClip>| {
        gltf.named_animations
            .iter()
            .find(|(_, c)| *c == h)
            .map(|(n, _)| n.to_string())
    };
    let clip = match &model.want_clip {
        Some(want) => gltf
            .named_animations
            .get(want.as_str())
            .map(|h| (want.clone(), h.clone())),
        None => gltf
            .animations
            .first()
            .map(|h| (name_of(h).unwrap_or_else(|| "clip 0".into()), h.clone())),
    };
    let Some((name, handle)) = clip else {
        let names: Vec<String> = gltf
            .named_animations
            .keys()
            .map(|k| k.to_string())
            .collect();
        warn!(
            "{}: no clip {:?} (it has {names:?})",
            model.file, model.want_clip
        );
        return;
    };
    let Some(player) = children
        .iter_descendants(ready.entity)
        .find(|e| players.contains(*e))
    else {
        warn!("{}: no AnimationPlayer in the scene", model.file);
        return;
    };
    let (graph, node) = AnimationGraph::from_clip(handle);
    if let Ok(mut p) = players.get_mut(player) {
        p.play(node).repeat();
    }
    commands
        .entity(player)
        .insert(AnimationGraphHandle(graphs.add(graph)));
    model.clip = Some(name);
}

/// Starts the frame count once the fit is done: the anatomy took over
/// (or, with `--skinning lbs`, left the meshes to Bevy), or it failed (the
/// capture then exits with the error).
fn start_count(
    mut model: ResMut<Model>,
    states: Query<&AnatomySkinState>,
    options: Res<Options>,
    mut commands: Commands,
    mut waited: Local<u32>,
    mut exit: MessageWriter<AppExit>,
) {
    let Some(state) = model.root.and_then(|r| states.get(r).ok()) else {
        // The scene never spawned (not a model Bevy can load: its error is
        // in the log).
        *waited += 1;
        if *waited == 3000 {
            error!("{}: no scene after {} frames", model.file, *waited);
            exit.write(AppExit::error());
        }
        return;
    };
    if model.frames.is_none() && !matches!(state, AnatomySkinState::Fitting) {
        model.frames = Some(0);
        commands.insert_resource(Capture {
            path: options.screenshot.clone(),
            frames: options.frames,
            count: 1,
        });
    }
}

/// Frames the camera on the model's bounds once its meshes have them.
fn frame_model(
    mut model: ResMut<Model>,
    boxes: Query<(&Aabb, &GlobalTransform), With<Mesh3d>>,
    children: Query<&Children>,
    mut cameras: Query<&mut Orbit>,
) {
    if let Some(f) = model.frames.as_mut() {
        *f += 1;
    }
    let Some(root) = model.root.filter(|_| !model.framed) else {
        return;
    };
    let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
    for e in children.iter_descendants(root) {
        if let Ok((aabb, g)) = boxes.get(e) {
            for corner in 0..8 {
                let pick = |bit: u32, axis: usize| {
                    if corner & bit == 0 {
                        aabb.min()[axis]
                    } else {
                        aabb.max()[axis]
                    }
                };
                let p = Vec3::new(pick(1, 0), pick(2, 1), pick(4, 2));
                let w = g.transform_point(p);
                lo = lo.min(w);
                hi = hi.max(w);
            }
        }
    }
    if !(lo.is_finite() && hi.is_finite()) {
        return;
    }
    model.framed = true;
    let size = (hi - lo).length().max(1e-3);
    for mut o in &mut cameras {
        o.focus = (lo + hi) * 0.5;
        o.distance = size * 1.3;
    }
}

/// The camera circles the model (a quarter turn every few seconds).
fn turn(mut cameras: Query<&mut Orbit>, time: Res<Time>) {
    for mut o in &mut cameras {
        o.yaw += time.delta_secs() * 0.25;
    }
}

/// `--report JSON`: after `--frames` frames since the takeover, what was
/// taken over, written as one JSON object; then exits (unless a
/// screenshot is still to be taken, which exits itself).
#[expect(clippy::too_many_arguments, reason = "one query per thing reported")]
fn report(
    model: Res<Model>,
    options: Res<Options>,
    taken: Query<(&TakenOverMesh, &Mesh3d)>,
    materials: Query<&MeshMaterial3d<StandardMaterial>>,
    states: Query<&AnatomySkinState>,
    meshes: Res<Assets<Mesh>>,
    failures: Res<LoadFailures>,
    mut done: Local<bool>,
    mut exit: MessageWriter<AppExit>,
) {
    let (Some(path), Some(frames)) = (&options.report, model.frames) else {
        return;
    };
    if *done || frames < options.frames {
        return;
    }
    *done = true;
    let (mut nan_count, mut vertices) = (0usize, 0usize);
    for (_, mesh) in &taken {
        let Some(mesh) = meshes.get(&mesh.0) else {
            continue;
        };
        for attribute in [Mesh::ATTRIBUTE_POSITION, Mesh::ATTRIBUTE_NORMAL] {
            if let Some(VertexAttributeValues::Float32x3(v)) = mesh.attribute(attribute) {
                nan_count += v.iter().flatten().filter(|x| !x.is_finite()).count();
                if attribute == Mesh::ATTRIBUTE_POSITION {
                    vertices += v.len();
                }
            }
        }
    }
    let materials_unchanged = !model.materials.is_empty()
        && model
            .materials
            .iter()
            .all(|(e, m)| materials.get(*e).is_ok_and(|now| now.0.id() == *m));
    let state = model
        .root
        .and_then(|r| states.get(r).ok())
        .map(|s| format!("{s:?}"));
    let json = format!(
        "{{\"model\": {:?}, \"skinned_meshes\": {}, \"taken_over\": {}, \"materials_unchanged\": {}, \"frames\": {}, \"nan_count\": {}, \"vertices\": {}, \"clip\": {}, \"state\": {}}}\n",
        model.file,
        model.skinned,
        taken.iter().count(),
        materials_unchanged,
        frames,
        nan_count,
        vertices,
        model
            .clip
            .as_ref()
            .map_or("null".into(), |c| format!("{c:?}")),
        state.map_or("null".into(), |s| format!("{s:?}")),
    );
    if let Err(e) = std::fs::write(path, &json) {
        error!("{path}: {e}");
        exit.write(AppExit::error());
        return;
    }
    info!("report: {}", json.trim());
    if !failures.0.is_empty() {
        error!("{}", failures.0.join("; "));
        exit.write(AppExit::error());
    } else if options.screenshot.is_none() {
        exit.write(AppExit::Success);
    }
}
