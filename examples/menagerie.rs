//! Every animal under `assets/animals/` in one scene, each moving by its
//! first clip, with the paper's display layers: on a grid at their real
//! sizes (smaller in front), each with its name.
//!
//! ```sh
//! cargo run --release --example menagerie
//! cargo run --example menagerie -- --only cat --layers anatomy --screenshot cat.png --frames 300
//! ```
//!
//! Options: `--only NAME` one animal; `--layers LIST` the layers shown at
//! start (`skin,wireframe,bones,muscles,stuffing,anchors`, `anatomy`, `all`);
//! `--screenshot PATH` save the window after `--frames N` frames and exit;
//! `--yaw DEGREES` camera angle; `--focus SEGMENT` the camera on that
//! segment's joint, `--zoom Z` that much nearer than the whole view; `--size WxH` window size; `--clip NAME` play
//! that clip instead of the first (`--clip rest`: hold the rest pose);
//! `--skin grown` grown skins for the husky and horse (default: their own
//! meshes, from `assets/models/<name>.animal.ron`); `--skinning lbs` (or
//! `dqs`) the same meshes by linear-blend (or dual-quaternion) skinning,
//! what a game engine does, instead of the anatomy; `--at SECONDS` hold the clip at that time; `--record N`
//! save N frames in a row from `--frames` on (`PATH`'s name with `_000`,
//! `_001`, ...); `--fps F` a fixed clock of F frames a second (for even
//! recordings whatever the render rate; a recording hides the key list);
//! `--contact`, `--tissue-floor` those settings on; `--mush N` Delta Mush
//! with N passes on the models' own meshes (`RelaxSettings::mush`).
//!
//! Keys: 1 skin, 2 wireframe, 3 bones and tendons, 4 muscles, 5 stuffing,
//! 6 anchor vectors; Up/Down relaxation iterations; C collision; K crease
//! contact; T the tissue floor; L the skinning (anatomy, linear-blend,
//! dual-quaternion); Tab a close-up of the next animal, Escape the whole
//! herd; Space pause. Drag with the left mouse button to orbit, wheel to zoom.

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_fauna::debug::DisplayLayers;

#[path = "common/mod.rs"]
mod common;
use bevy_fauna::prelude::*;
use common::{Capture, LoadFailures, Orbit, capture, keep_load_failure, orbit_camera, spawn_stage};
use std::path::Path;

/// The repository's assets, wherever the example is run from.
const ASSETS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets");

#[derive(Resource, Clone, Debug, Default)]
struct Options {
    only: Option<String>,
    screenshot: Option<String>,
    frames: u32,
    layers: Option<DisplayLayers>,
    yaw: Option<f32>,
    size: (u32, u32),
    clip: Option<String>,
    /// Grown skins for the animals made from models (default: their own
    /// meshes).
    grown: bool,
    /// The skinning at start: the anatomy, or a baseline (`--skinning`).
    skinning: Skinning,
    /// A segment the camera looks at (`--focus NAME`: a close-up of a
    /// joint), from the herd's distance divided by `zoom` (`--zoom Z`).
    focus: Option<String>,
    zoom: f32,
    /// Jiggle on from the start (`--jiggle`; key J toggles it).
    jiggle: bool,
    /// Crease contact on from the start (`--contact`; key K toggles it).
    contact: bool,
    /// The tissue floor on from the start (`--tissue-floor`; key T
    /// toggles it).
    tissue_floor: bool,
    /// Delta Mush passes (`--mush N`; 0 off).
    mush: u32,
    /// Where the skins move (`--backend cpu|gpu|auto`; by default `auto`:
    /// compute passes on a hardware GPU, else the CPU).
    backend: Backend,
    /// Hold the clip at this time (seconds).
    at: Option<f32>,
    /// Frames saved in a row from `--screenshot` on (`--record N`).
    record: u32,
    /// A fixed clock: every frame advances time by `1 / fps` (`--fps F`),
    /// so a recording's frames are evenly spaced whatever the render rate.
    fps: Option<f32>,
}

fn options() -> Result<Options, String> {
    let mut o = Options {
        frames: 300,
        record: 1,
        size: (1280, 720),
        zoom: 1.0,
        ..Default::default()
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--only" => o.only = Some(value()?),
            "--clip" => o.clip = Some(value()?),
            "--skin" => {
                o.grown = match value()?.as_str() {
                    "grown" => true,
                    "model" => false,
                    other => return Err(format!("--skin takes model or grown, got {other:?}")),
                }
            }
            "--skinning" => {
                o.skinning = match value()?.as_str() {
                    "lbs" => Skinning::LinearBlend,
                    "dqs" => Skinning::DualQuaternion,
                    "anatomy" => Skinning::Anatomy,
                    other => {
                        return Err(format!(
                            "--skinning takes anatomy, lbs or dqs, got {other:?}"
                        ));
                    }
                }
            }
            "--backend" => {
                o.backend = match value()?.as_str() {
                    "gpu" => Backend::Gpu,
                    "cpu" => Backend::Cpu,
                    "auto" => Backend::Auto,
                    other => {
                        return Err(format!("--backend takes cpu, gpu or auto, got {other:?}"));
                    }
                }
            }
            "--jiggle" => o.jiggle = true,
            "--contact" => o.contact = true,
            "--tissue-floor" => o.tissue_floor = true,
            "--mush" => o.mush = value()?.parse().map_err(|_| "--mush takes a number")?,
            "--at" => o.at = Some(value()?.parse().map_err(|_| "--at takes seconds")?),
            "--screenshot" => o.screenshot = Some(value()?),
            "--record" => o.record = value()?.parse().map_err(|_| "--record takes a number")?,
            "--fps" => {
                let f: f32 = value()?
                    .parse()
                    .map_err(|_| "--fps takes frames a second")?;
                if !(f.is_finite() && f > 0.0) {
                    return Err("--fps takes a positive number".into());
                }
                o.fps = Some(f);
            }
            "--frames" => o.frames = value()?.parse().map_err(|_| "--frames takes a number")?,
            "--layers" => {
                o.layers = Some(DisplayLayers::parse(&value()?).map_err(|e| e.to_string())?)
            }
            "--yaw" => o.yaw = Some(value()?.parse().map_err(|_| "--yaw takes degrees")?),
            "--focus" => o.focus = Some(value()?),
            "--zoom" => {
                o.zoom = value()?
                    .parse()
                    .ok()
                    .filter(|z: &f32| z.is_finite() && *z > 0.0)
                    .ok_or("--zoom takes a positive factor")?
            }
            "--size" => {
                let v = value()?;
                let (w, h) = v.split_once('x').ok_or("--size takes WIDTHxHEIGHT")?;
                o.size = (
                    w.parse().map_err(|_| "--size takes WIDTHxHEIGHT")?,
                    h.parse().map_err(|_| "--size takes WIDTHxHEIGHT")?,
                );
            }
            other => return Err(format!("unknown argument {other}")),
        }
    }
    Ok(o)
}

fn main() {
    let options = match options() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("menagerie: {e}");
            std::process::exit(2);
        }
    };
    let layers = options.layers.clone().unwrap_or_default();
    let clock = match options.fps {
        Some(f) => TimeUpdateStrategy::ManualDuration(std::time::Duration::from_secs_f32(1.0 / f)),
        None => TimeUpdateStrategy::Automatic,
    };
    App::new()
        .add_plugins((
            DefaultPlugins
                // Two compute threads even on a 2-core machine, so the herd's
                // skins relax on both cores (see README, Performance).
                .set(TaskPoolPlugin {
                    task_pool_options: TaskPoolOptions::with_num_threads(4),
                })
                .set(WindowPlugin {
                    primary_window: Some(Window {
                        title: "bevy_fauna menagerie".into(),
                        resolution: options.size.into(),
                        ..Default::default()
                    }),
                    ..Default::default()
                })
                .set(AssetPlugin {
                    file_path: ASSETS.into(),
                    ..Default::default()
                }),
            FaunaPlugins::default().with_debug_layers(),
        ))
        .insert_resource(FaunaSettings {
            jiggle: options.jiggle,
            relax: RelaxSettings {
                contact: options.contact,
                tissue_floor: options.tissue_floor,
                mush: options.mush,
                ..Default::default()
            },
            backend: options.backend,
            ..Default::default()
        })
        .insert_resource(layers)
        .insert_resource(clock)
        .insert_resource(Capture {
            path: options.screenshot.clone(),
            frames: options.frames,
            count: options.record,
        })
        .insert_resource(options)
        .init_resource::<LoadFailures>()
        .add_observer(keep_load_failure)
        .insert_resource(ClearColor(Color::srgb(0.62, 0.7, 0.78)))
        .init_resource::<Relayout>()
        .init_resource::<View>()
        .add_observer(|_: On<AnimalReady>, mut relayout: ResMut<Relayout>| relayout.0 = true)
        .add_systems(Startup, setup)
        .add_systems(
            Update,
            (
                play_first_clip,
                keys,
                orbit_camera,
                frame_herd,
                close_ups,
                place_labels.after(orbit_camera),
                focus_segment.after(frame_herd).before(orbit_camera),
                overlay,
                capture,
            ),
        )
        .run();
}

#[derive(Component)]
struct Playing;

/// Spawn order, for the layout.
/// The animal's place in the spawn order.
#[derive(Component)]
struct Slot(usize);

/// An animal's name, drawn over it each frame (stroke-font gizmo text:
/// no font or UI stack to build).
#[derive(Component)]
struct NameLabel(String);

/// The camera's view of the whole herd (set by [`frame_herd`]) and the
/// close-up shown instead (Tab cycles through the animals, Escape goes
/// back to the herd).
#[derive(Resource, Default)]
struct View {
    herd: Option<(Vec3, f32)>,
    close_up: Option<usize>,
}

/// Every animal's spec, by name; an animal made from a model
/// (`models/<name>.animal.ron`) is loaded from the model with its own mesh
/// unless `grown`.
fn animal_specs(only: Option<&str>, grown: bool) -> Vec<String> {
    let mut out: Vec<(String, String)> = std::fs::read_dir(format!("{ASSETS}/animals"))
        .map(|d| {
            d.filter_map(|e| e.ok())
                .filter_map(|e| {
                    let name = e.file_name().to_string_lossy().into_owned();
                    let spec = e.path().join(format!("{name}.animal.ron"));
                    let model = format!("{ASSETS}/models/{name}.animal.ron");
                    let path = if !grown && Path::new(&model).exists() {
                        format!("models/{name}.animal.ron")
                    } else {
                        format!("animals/{name}/{name}.animal.ron")
                    };
                    spec.exists().then_some((name, path))
                })
                .collect()
        })
        .unwrap_or_default();
    out.sort();
    if let Some(only) = only {
        out.retain(|(name, _)| name == only);
    }
    out.into_iter().map(|(_, path)| path).collect()
}

fn setup(
    mut commands: Commands,
    assets: Res<AssetServer>,
    options: Res<Options>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let specs = animal_specs(options.only.as_deref(), options.grown);
    if specs.is_empty() {
        error!(
            "no animals found under assets/animals (only: {:?})",
            options.only
        );
    }
    let n = specs.len().max(1) as f32;
    for (i, spec) in specs.iter().enumerate() {
        let x = (i as f32 - (n - 1.0) / 2.0) * 2.2;
        let name = Path::new(spec)
            .file_name()
            .and_then(|f| f.to_str())
            .and_then(|f| f.strip_suffix(".animal.ron"))
            .unwrap_or(spec)
            .to_string();
        let animal = commands
            .spawn((
                Animal(assets.load(spec.clone())),
                Transform::from_xyz(x, 0.0, 0.0),
                Slot(i),
                options.skinning,
            ))
            .id();
        if specs.len() > 1 {
            commands.entity(animal).insert(NameLabel(name));
        }
    }
    // One animal: from the front quarter; the herd: head-on, so the two
    // rows do not hide each other.
    let yaw = options
        .yaw
        .unwrap_or(if specs.len() > 1 { 0.0 } else { 35.0 });
    commands.spawn((
        Camera3d::default(),
        Transform::default(),
        Orbit::new(
            Vec3::new(0.0, 0.5, 0.0),
            2.5 + 1.6 * n,
            yaw.to_radians(),
            MouseButton::Left,
        ),
    ));
    spawn_stage(&mut commands, &mut meshes, &mut materials);
}

type NotPlayingYet = (With<AnimalRig>, Without<Playing>);

/// Starts each animal's first clip (or the one `--clip` names; `--clip
/// rest` holds the rest pose) once it is built.
fn play_first_clip(
    mut commands: Commands,
    mut animals: Query<(Entity, &Animal, &mut AnimationPlayer), NotPlayingYet>,
    assets: Res<Assets<AnimalAsset>>,
    options: Res<Options>,
) {
    for (e, animal, mut player) in &mut animals {
        let clips = assets
            .get(&animal.0)
            .map(|a| a.clips.as_slice())
            .unwrap_or(&[]);
        let clip = match &options.clip {
            Some(name) => clips.iter().find(|c| &c.name == name),
            None => clips.first(),
        };
        if let Some(clip) = clip {
            let active = player.play(clip.node);
            match options.at {
                // Held at one moment (for a still).
                Some(t) => {
                    active.seek_to(t).pause();
                }
                None => {
                    active.repeat();
                }
            }
        }
        commands.entity(e).insert(Playing);
    }
}

/// Set when an animal said it is ready: the herd is laid out again.
#[derive(Resource, Default)]
struct Relayout(bool);

/// Whenever an animal is built, lays the herd out on a grid at their real
/// sizes: the smaller half in a front row, the larger behind, each row
/// sorted by size with gaps, nothing overlapping; then frames the camera on
/// all of them (or on the close-up shown).
fn frame_herd(
    mut animals: Query<(&Slot, &RigState, &mut Transform)>,
    mut orbit: Query<&mut Orbit>,
    mut relayout: ResMut<Relayout>,
    mut view: ResMut<View>,
) {
    // Again whenever one more animal is ready (`AnimalReady`: its bounds
    // are known).
    if !std::mem::take(&mut relayout.0) {
        return;
    }
    let mut all: Vec<(usize, Vec3, Vec3, Mut<Transform>)> = animals
        .iter_mut()
        .filter_map(|(slot, rig, t)| {
            let (lo, hi) = rig.present.bounds();
            (lo.is_finite() && hi.is_finite()).then_some((slot.0, lo, hi, t))
        })
        .collect();
    // By size (the longest side), ties by spawn order.
    let size = |a: &Vec3, b: &Vec3| (*b - *a).max_element();
    all.sort_by(|x, y| {
        size(&x.1, &x.2)
            .total_cmp(&size(&y.1, &y.2))
            .then(x.0.cmp(&y.0))
    });
    let rows: Vec<Vec<usize>> = if all.len() > 3 {
        let front = all.len() / 2;
        vec![(0..front).collect(), (front..all.len()).collect()]
    } else {
        vec![(0..all.len()).collect()]
    };
    let gap = 0.45;
    let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
    let mut z = 0.0f32;
    for (r, row) in rows.iter().enumerate() {
        let depth = row
            .iter()
            .map(|&i| all[i].2.z - all[i].1.z)
            .fold(0.0, f32::max);
        if r > 0 {
            z -= depth / 2.0 + gap;
        }
        let width: f32 = row
            .iter()
            .map(|&i| all[i].2.x - all[i].1.x + gap)
            .sum::<f32>()
            - gap;
        let mut x = -width / 2.0;
        for &i in row {
            let (a, b) = (all[i].1, all[i].2);
            let offset = Vec3::new(x - a.x, 0.0, z - (a.z + b.z) / 2.0);
            all[i].3.translation = offset;
            lo = lo.min(a + offset);
            hi = hi.max(b + offset);
            x += b.x - a.x + gap;
        }
        z -= depth / 2.0;
    }
    if !lo.is_finite() {
        return;
    }
    // Bevy's default vertical field of view (45°) at 16:9, with a margin.
    let (half_v, aspect) = (std::f32::consts::FRAC_PI_8, 16.0 / 9.0);
    let half_h = (half_v.tan() * aspect).atan();
    let extent = hi - lo;
    let distance =
        (extent.x / 2.0 / half_h.tan()).max(extent.y / 2.0 / half_v.tan()) * 1.1 + extent.z / 2.0;
    view.herd = Some(((lo + hi) / 2.0, distance.max(0.5)));
    if view.close_up.is_none()
        && let Ok(mut o) = orbit.single_mut()
    {
        o.focus = (lo + hi) / 2.0;
        o.distance = distance.max(0.5);
    }
}

/// `--focus NAME [--zoom Z]`: the camera on that segment's joint (of the
/// first animal that has one), nearer by the zoom factor.
fn focus_segment(
    options: Res<Options>,
    view: Res<View>,
    segments: Query<(&Name, &GlobalTransform), With<SegmentOf>>,
    mut orbit: Query<&mut Orbit>,
) {
    let (Some(name), Some((_, distance))) = (&options.focus, view.herd) else {
        return;
    };
    if let (Some((_, at)), Ok(mut o)) = (
        segments.iter().find(|(n, _)| n.as_str() == name),
        orbit.single_mut(),
    ) {
        o.focus = at.translation();
        o.distance = distance / options.zoom.max(1e-3);
    }
}

/// Tab: a close-up of the next animal (smallest first); Escape: the herd.
fn close_ups(
    input: Res<ButtonInput<KeyCode>>,
    animals: Query<(&Slot, &RigState, &GlobalTransform)>,
    mut orbit: Query<&mut Orbit>,
    mut view: ResMut<View>,
) {
    let count = animals.iter().count();
    if input.just_pressed(KeyCode::Escape) {
        view.close_up = None;
        if let (Some((focus, distance)), Ok(mut o)) = (view.herd, orbit.single_mut()) {
            o.focus = focus;
            o.distance = distance;
        }
        return;
    }
    if !input.just_pressed(KeyCode::Tab) || count == 0 {
        return;
    }
    let next = view.close_up.map_or(0, |i| (i + 1) % count);
    view.close_up = Some(next);
    let mut sorted: Vec<_> = animals.iter().collect();
    let size = |r: &RigState| {
        let (lo, hi) = r.present.bounds();
        (hi - lo).max_element()
    };
    sorted.sort_by(|x, y| size(x.1).total_cmp(&size(y.1)).then(x.0.0.cmp(&y.0.0)));
    let (_, rig, at) = sorted[next];
    let (lo, hi) = rig.present.bounds();
    if let Ok(mut o) = orbit.single_mut()
        && lo.is_finite()
    {
        o.focus = at.transform_point((lo + hi) / 2.0);
        o.distance = ((hi - lo).length() * 1.4).max(0.3);
    }
}

/// Text `size` pixels high with its top-left corner at viewport pixel
/// `at`, drawn as gizmo lines just in front of the camera's near plane (so
/// nothing hides it), facing the camera.
fn screen_text(
    gizmos: &mut Gizmos,
    (camera, eye): (&Camera, &GlobalTransform),
    at: Vec2,
    text: &str,
    size: f32,
    color: Color,
) {
    text_at_depth(
        gizmos,
        (camera, eye),
        at,
        0.2,
        text,
        size,
        Vec2::new(-0.5, 0.5),
        color,
    );
}

/// Text `size` pixels high anchored (`anchor` as in [`Gizmos::text`]) at
/// viewport pixel `at`, `depth` metres along the view ray.
#[expect(
    clippy::too_many_arguments,
    reason = "the text, its place and its look, as `Gizmos::text` takes them"
)]
fn text_at_depth(
    gizmos: &mut Gizmos,
    (camera, eye): (&Camera, &GlobalTransform),
    at: Vec2,
    depth: f32,
    text: &str,
    size: f32,
    anchor: Vec2,
    color: Color,
) {
    let (Ok(top), Ok(bottom)) = (
        camera.viewport_to_world(eye, at),
        camera.viewport_to_world(eye, at + Vec2::Y * size),
    ) else {
        return;
    };
    let forward = eye.forward();
    // Both rays to the plane `depth` in front of the eye.
    let on_plane = |r: Ray3d| {
        let along = r.direction.dot(*forward).max(1e-3);
        r.origin + r.direction * ((depth - (r.origin - eye.translation()).dot(*forward)) / along)
    };
    let (p, q) = (on_plane(top), on_plane(bottom));
    let world_size = p.distance(q);
    if !(world_size.is_finite() && world_size > 0.0) {
        return;
    }
    let (_, rotation, _) = eye.to_scale_rotation_translation();
    gizmos.text(
        Isometry3d::new(p, rotation),
        text,
        world_size,
        anchor,
        color,
    );
}

/// Each animal's name over it (none when the animal is behind the camera
/// or off screen, or in a recording, which shows the animal alone).
fn place_labels(
    cameras: Query<(&Camera, &GlobalTransform)>,
    animals: Query<(&NameLabel, &RigState, &GlobalTransform)>,
    options: Res<Options>,
    mut gizmos: Gizmos,
) {
    let Ok(view) = cameras.single() else {
        return;
    };
    if options.record > 1 {
        return;
    }
    for (label, rig, at) in &animals {
        let (lo, hi) = rig.present.bounds();
        if !(lo.is_finite() && hi.is_finite()) {
            continue;
        }
        let top = at.transform_point(Vec3::new((lo.x + hi.x) / 2.0, hi.y, (lo.z + hi.z) / 2.0))
            + Vec3::Y * 0.05;
        if let Ok(p) = view.0.world_to_viewport(view.1, top) {
            let depth = (top - view.1.translation()).dot(*view.1.forward());
            text_at_depth(
                &mut gizmos,
                view,
                p,
                depth,
                &label.0,
                14.0,
                Vec2::new(0.0, -0.5),
                Color::srgb(0.1, 0.1, 0.12),
            );
        }
    }
}

fn keys(
    input: Res<ButtonInput<KeyCode>>,
    mut layers: ResMut<DisplayLayers>,
    mut settings: ResMut<FaunaSettings>,
    mut time: ResMut<Time<Virtual>>,
    mut skinning: Query<&mut Skinning>,
    mut muscles: Query<&mut MuscleActivation>,
) {
    if input.just_pressed(KeyCode::KeyF) {
        // Flex: every muscle fully tense, or all relaxed again.
        let tense = muscles.iter().any(|a| a.0 < 0.5);
        for mut a in &mut muscles {
            a.0 = if tense { 1.0 } else { 0.0 };
        }
    }
    if input.just_pressed(KeyCode::KeyL) {
        for mut s in &mut skinning {
            *s = s.next();
        }
    }
    let l = &mut *layers;
    for (key, flag) in [
        (KeyCode::Digit1, &mut l.skin),
        (KeyCode::Digit2, &mut l.wireframe),
        (KeyCode::Digit3, &mut l.bones),
        (KeyCode::Digit4, &mut l.muscles),
        (KeyCode::Digit5, &mut l.stuffing),
        (KeyCode::Digit6, &mut l.anchors),
    ] {
        if input.just_pressed(key) {
            *flag = !*flag;
        }
    }
    let r = &mut settings.relax;
    if input.just_pressed(KeyCode::ArrowUp) {
        r.iterations = (r.iterations + 1).min(50);
    }
    if input.just_pressed(KeyCode::ArrowDown) {
        r.iterations = r.iterations.saturating_sub(1);
    }
    if input.just_pressed(KeyCode::KeyC) {
        r.collide = !r.collide;
    }
    if input.just_pressed(KeyCode::KeyK) {
        r.contact = !r.contact;
    }
    if input.just_pressed(KeyCode::KeyT) {
        r.tissue_floor = !r.tissue_floor;
    }
    if input.just_pressed(KeyCode::KeyJ) {
        settings.jiggle = !settings.jiggle;
    }
    if input.just_pressed(KeyCode::KeyR) {
        settings.reflex = !settings.reflex;
    }
    if input.just_pressed(KeyCode::Space) {
        if time.is_paused() {
            time.unpause();
        } else {
            time.pause();
        }
    }
}

/// The key list and frame rate at the top left (not in a recording).
#[expect(
    clippy::too_many_arguments,
    reason = "a Bevy system: each argument is one query or resource"
)]
fn overlay(
    cameras: Query<(&Camera, &GlobalTransform)>,
    time: Res<Time<Real>>,
    layers: Res<DisplayLayers>,
    settings: Res<FaunaSettings>,
    skinning: Query<&Skinning>,
    options: Res<Options>,
    mut gizmos: Gizmos,
    mut fps: Local<f32>,
) {
    let dt = time.delta_secs();
    if dt > 0.0 {
        *fps = if *fps == 0.0 {
            1.0 / dt
        } else {
            *fps * 0.95 + 0.05 / dt
        };
    }
    let Ok(view) = cameras.single() else {
        return;
    };
    if options.record > 1 {
        return;
    }
    let on = |b: bool| if b { "on" } else { "off" };
    let lines = [
        format!(
            "{:.0} fps | [Tab] close-up [Esc] herd | [Space] pause",
            *fps
        ),
        format!(
            "[1] skin {} [2] wireframe {} [3] bones {}",
            on(layers.skin),
            on(layers.wireframe),
            on(layers.bones),
        ),
        format!(
            "[4] muscles {} [5] stuffing {} [6] anchors {}",
            on(layers.muscles),
            on(layers.stuffing),
            on(layers.anchors),
        ),
        format!(
            "[up/down] iterations {} | [C] collision {} | [K] crease contact {} | [T] tissue floor {}",
            settings.relax.iterations,
            on(settings.relax.collide),
            on(settings.relax.contact),
            on(settings.relax.tissue_floor),
        ),
        format!(
            "[J] jiggle {} | [R] reflexes {} | [F] flex | [L] skinning: {}",
            on(settings.jiggle),
            on(settings.reflex),
            match skinning.iter().next() {
                Some(Skinning::LinearBlend) => "linear blend",
                Some(Skinning::DualQuaternion) => "dual quaternion",
                _ => "anatomy",
            },
        ),
    ];
    let colour = Color::srgb(0.08, 0.08, 0.1);
    for (k, line) in lines.iter().enumerate() {
        screen_text(
            &mut gizmos,
            view,
            Vec2::new(8.0, 6.0 + 13.0 * k as f32),
            line,
            8.0,
            colour,
        );
    }
}
