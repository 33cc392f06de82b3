//! What the examples share: the stage (sun, sky light, ground) and an
//! orbiting camera.

use bevy::input::mouse::{AccumulatedMouseMotion, AccumulatedMouseScroll};
use bevy::prelude::*;

/// A camera circling `focus`: drag with `button` to turn, the wheel zooms
/// (unless `blocked`, e.g. while the pointer is over a panel). `shift`
/// moves the view sideways by that fraction of the distance, to leave room
/// for a panel.
#[derive(Component, Clone, Debug)]
pub struct Orbit {
    pub focus: Vec3,
    pub distance: f32,
    pub yaw: f32,
    pub pitch: f32,
    pub button: MouseButton,
    pub shift: f32,
    pub blocked: bool,
}

impl Orbit {
    pub fn new(focus: Vec3, distance: f32, yaw: f32, button: MouseButton) -> Self {
        Self {
            focus,
            distance,
            yaw,
            pitch: -0.3,
            button,
            shift: 0.0,
            blocked: false,
        }
    }
}

pub fn orbit_camera(
    mut cameras: Query<(&mut Transform, &mut Orbit)>,
    buttons: Res<ButtonInput<MouseButton>>,
    motion: Res<AccumulatedMouseMotion>,
    scroll: Res<AccumulatedMouseScroll>,
) {
    for (mut t, mut o) in &mut cameras {
        if buttons.pressed(o.button) && !o.blocked {
            o.yaw -= motion.delta.x * 0.005;
            o.pitch = (o.pitch - motion.delta.y * 0.005).clamp(-1.5, 1.5);
        }
        if !o.blocked {
            o.distance = (o.distance * (1.0 - scroll.delta.y * 0.1)).clamp(0.1, 100.0);
        }
        let rot = Quat::from_euler(EulerRot::YXZ, o.yaw, o.pitch, 0.0);
        let aim = o.focus - rot * Vec3::X * (o.distance * o.shift);
        *t = Transform::from_translation(aim + rot * Vec3::Z * o.distance).looking_at(aim, Vec3::Y);
    }
}

/// The sun (with shadows), sky light and a ground plane.
pub fn spawn_stage(
    commands: &mut Commands,
    meshes: &mut Assets<Mesh>,
    materials: &mut Assets<StandardMaterial>,
) {
    commands.spawn((
        DirectionalLight {
            illuminance: 9000.0,
            shadow_maps_enabled: true,
            ..Default::default()
        },
        Transform::from_xyz(3.0, 6.0, 4.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.insert_resource(GlobalAmbientLight {
        brightness: 400.0,
        ..Default::default()
    });
    commands.spawn((
        Mesh3d(meshes.add(Plane3d::default().mesh().size(60.0, 60.0).build())),
        MeshMaterial3d(materials.add(StandardMaterial {
            base_color: Color::srgb(0.45, 0.5, 0.38),
            perceptual_roughness: 1.0,
            ..Default::default()
        })),
        Transform::from_xyz(0.0, -0.002, 0.0),
    ));
}

/// `--screenshot PATH --frames N`: what [`capture`] does.
#[derive(Resource, Clone, Debug)]
pub struct Capture {
    pub path: Option<String>,
    pub frames: u32,
    /// Consecutive frames to save (`--record N`; 1: one screenshot at
    /// `path`, more: `NAME_000.png`, `NAME_001.png`, ... beside it).
    pub count: u32,
}

impl Capture {
    /// Where frame `i` of the recording goes.
    fn path_of(&self, path: &str, i: u32) -> String {
        if self.count <= 1 {
            return path.to_string();
        }
        let p = std::path::Path::new(path);
        let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or("frame");
        p.with_file_name(format!("{stem}_{i:03}.png"))
            .to_string_lossy()
            .into_owned()
    }
}

/// The messages of animals whose asset failed to load: a headless capture
/// ([`capture`]) exits with an error when there is one, so CI fails on an
/// animal that does not show (not only on a missing file).
#[derive(Resource, Default, Debug)]
pub struct LoadFailures(pub Vec<String>);

/// Keeps each [`AnimalLoadFailed`](bevy_fauna::prelude::AnimalLoadFailed)
/// in [`LoadFailures`] (add it with `init_resource::<LoadFailures>()`).
pub fn keep_load_failure(
    failed: On<bevy_fauna::prelude::AnimalLoadFailed>,
    mut failures: ResMut<LoadFailures>,
) {
    failures.0.push(failed.message.clone());
}

/// Screenshots whose save observer has run (written or failed, logged).
#[derive(Default)]
pub struct Saved(std::sync::Arc<std::sync::atomic::AtomicU32>);

/// Saves the window after `frames` frames (and the `count - 1` frames
/// after it) and exits as soon as the last save has run: with success if
/// every file is on disk and no animal failed to load ([`LoadFailures`]),
/// with an error if one is not, if one failed, or if the renderer never
/// delivers the frames. (Under Mesa's software renderer a frame
/// takes seconds, so waiting a fixed number of frames beyond the save was
/// most of a CI step.)
pub fn capture(
    mut commands: Commands,
    capture: Res<Capture>,
    mut frame: Local<u32>,
    saved: Local<Saved>,
    failures: Option<Res<LoadFailures>>,
    mut exit: MessageWriter<AppExit>,
) {
    use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured, save_to_disk};
    use std::sync::atomic::Ordering;
    let Some(path) = &capture.path else {
        return;
    };
    *frame += 1;
    let count = capture.count.max(1);
    if (capture.frames..capture.frames + count).contains(&*frame) {
        let mut save = save_to_disk(capture.path_of(path, *frame - capture.frames));
        let done = saved.0.clone();
        commands.spawn(Screenshot::primary_window()).observe(
            move |captured: On<ScreenshotCaptured>| {
                save(captured);
                done.fetch_add(1, Ordering::Release);
            },
        );
    }
    let end = capture.frames + count;
    if saved.0.load(Ordering::Acquire) >= count {
        let missing: Vec<String> = (0..count)
            .map(|i| capture.path_of(path, i))
            .filter(|p| !std::path::Path::new(p).exists())
            .collect();
        let failed = failures.as_ref().map_or(&[][..], |f| &f.0[..]);
        if !failed.is_empty() {
            error!(
                "{} animal(s) failed to load: {}",
                failed.len(),
                failed.join("; ")
            );
            exit.write(AppExit::error());
        } else if missing.is_empty() {
            exit.write(AppExit::Success);
        } else {
            error!("screenshot {} was not written", missing.join(", "));
            exit.write(AppExit::error());
        }
    } else if *frame > end + 600 {
        error!("the renderer delivered no screenshot in 600 frames");
        exit.write(AppExit::error());
    }
}
