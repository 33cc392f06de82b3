//! `fauna animate --herd N`: the animal's copies in a headless Bevy app,
//! the frame and the crate's share of it measured, on either backend.

use crate::CliError;
use crate::animate::Backend;
use bevy::prelude::*;
use bevy_fauna::animation::JointClip;
use bevy_fauna::components::{GpuSkinCost, SkinOnGpu};
use bevy_fauna::prelude::*;
use bevy_fauna::skin::RelaxSettings;
use bevy_fauna::skin::compare::median;
use serde_json::json;
use std::time::{Duration, Instant};

/// A herd's run.
pub struct HerdRun {
    /// The median frame (`App::update`), on the backend asked for.
    pub median: f64,
    /// With level of detail, how many skins were at each level in the last
    /// frame.
    pub levels: Option<Levels>,
    /// The crate's share of the frame.
    pub skin: HerdSkin,
}

/// Where a herd's skins moved and what they cost.
pub struct HerdSkin {
    backend: Backend,
    /// Median wall time per frame in the crate's skin systems: the main
    /// world's from the start of `FaunaSystems::Skin` to the end of
    /// `FaunaSystems::Mesh`, plus (GPU) the render world's span
    /// recording the herds' passes.
    cpu_skin: f64,
    /// The render world's part of `cpu_skin` (GPU backend).
    render_cpu: Option<f64>,
    /// The device's time running the passes (timestamp queries), where
    /// it has them.
    gpu_skin: Option<f64>,
    /// Skins that moved on the GPU in the last frame, and meshes the
    /// passes wrote.
    on_gpu: usize,
    written: usize,
    /// The same herd on the CPU backend in the same app first (GPU
    /// backend): its median frame and `cpu_skin`.
    cpu_backend: Option<(f64, f64)>,
    adapter: Option<String>,
}

impl HerdSkin {
    /// The JSON object `herd_skin`.
    pub fn to_json(&self) -> serde_json::Value {
        json!({
            "backend": format!("{:?}", self.backend).to_lowercase(),
            "cpu_skin_ms_median": self.cpu_skin,
            "render_world_cpu_ms_median": self.render_cpu,
            "gpu_skin_ms_median": self.gpu_skin,
            "on_gpu": self.on_gpu,
            "meshes_written": self.written,
            "adapter": self.adapter,
            "cpu_backend": self.cpu_backend.map(|(frame, skin)| json!({
                "herd_frame_ms_median": frame,
                "cpu_skin_ms_median": skin,
            })),
            "cpu_skin_ratio": self.cpu_backend.map(|(_, skin)| self.cpu_skin / skin.max(1e-9)),
        })
    }

    /// Lines for the text report.
    pub fn describe(&self) -> Vec<String> {
        let mut lines = vec![format!(
            "  herd's skin systems (CPU)     {:.3} ms a frame (median, {} backend)",
            self.cpu_skin,
            format!("{:?}", self.backend).to_lowercase()
        )];
        if let Some(a) = &self.adapter {
            lines.push(format!(
                "  on the GPU ({a})       {} skins{}",
                self.on_gpu,
                self.gpu_skin
                    .map_or(", no timestamp queries".into(), |g| format!(
                        ", {g:.3} ms of device time a frame (median)"
                    ))
            ));
        }
        if let Some((frame, skin)) = self.cpu_backend {
            lines.push(format!(
                "  same herd, CPU backend        {frame:.3} ms a frame, skin systems {skin:.3} ms ({:.2}x this)",
                skin / self.cpu_skin.max(1e-9)
            ));
        }
        lines
    }
}

/// Skins per level of detail: seen ones by their iterations, and the
/// unseen.
#[derive(Clone, Default)]
pub struct Levels {
    iterations: std::collections::BTreeMap<u32, usize>,
    intervals: std::collections::BTreeMap<u32, usize>,
    unseen: usize,
}

impl Levels {
    /// The JSON object `herd_levels`.
    pub fn to_json(&self) -> serde_json::Value {
        let mut m = serde_json::Map::new();
        for (it, n) in &self.iterations {
            m.insert(format!("iterations_{it}"), json!(n));
        }
        for (every, n) in &self.intervals {
            m.insert(format!("every_{every}_frames"), json!(n));
        }
        m.insert("unseen".into(), json!(self.unseen));
        serde_json::Value::Object(m)
    }

    /// One line for the text report.
    pub fn describe(&self) -> String {
        let mut parts: Vec<String> = self
            .iterations
            .iter()
            .rev()
            .map(|(it, n)| format!("{n} at {it} iterations"))
            .collect();
        parts.extend(
            self.intervals
                .iter()
                .map(|(every, n)| format!("{n} every {every} frames")),
        );
        parts.push(format!("{} unseen", self.unseen));
        parts.join(", ")
    }
}

/// The main world's skin clock: when this frame's skin systems began, and
/// how long they took, frame by frame.
#[derive(Resource, Default)]
struct SkinClock {
    start: Option<Instant>,
    ms: Vec<f64>,
}

fn clock_start(mut clock: ResMut<SkinClock>) {
    clock.start = Some(Instant::now());
}

fn clock_stop(mut clock: ResMut<SkinClock>) {
    if let Some(t) = clock.start.take() {
        clock.ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
}

/// A headless Bevy app (all cores) running `n` copies of the animal at
/// `spec`, each posed by `clip` (offset in time a little from the last)
/// with `settings`; with `lod`, spread from 3 to 100 m in front of one
/// camera under the default level of detail. With the GPU backend the app
/// renders (no window): the herd runs `frames` frames on the CPU backend,
/// then as many on the GPU's, with the GPU skins' cost read each frame
/// ([`GpuSkinCost`]).
pub fn run(
    spec: &str,
    n: usize,
    lod: bool,
    clip: &JointClip,
    frames: usize,
    settings: &RelaxSettings,
    backend: Backend,
) -> crate::Result<HerdRun> {
    use bevy_fauna::detail::{LevelOfDetail, SkinDetail};
    let path = std::path::Path::new(spec);
    let root = std::fs::canonicalize(path.parent().unwrap_or(std::path::Path::new(".")))
        .map_err(CliError::io(spec))?;
    let file = path
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .ok_or_else(|| CliError::Input(format!("{spec}: not a file")))?;
    let mut app = App::new();
    // Bevy's default split gives the compute pool one thread on two
    // cores; ask for enough that the herd uses every core.
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
    app.add_plugins((
        MinimalPlugins.set(bevy::app::TaskPoolPlugin {
            task_pool_options: bevy::app::TaskPoolOptions::with_num_threads(2 * threads),
        }),
        bevy::asset::AssetPlugin {
            file_path: root.to_string_lossy().into_owned(),
            ..Default::default()
        },
        bevy::transform::TransformPlugin,
    ));
    if backend == Backend::Gpu {
        add_headless_render(&mut app);
    }
    app.add_plugins((bevy::animation::AnimationPlugin, FaunaPlugins::default()))
        .insert_resource(bevy::time::TimeUpdateStrategy::ManualDuration(
            Duration::from_secs_f32(1.0 / 60.0),
        ))
        .init_resource::<SkinClock>()
        .add_systems(
            PostUpdate,
            (
                clock_start
                    .after(bevy::transform::TransformSystems::Propagate)
                    .before(FaunaSystems::Skin),
                clock_stop
                    .after(FaunaSystems::Mesh)
                    .before(FaunaSystems::Last),
            ),
        );
    // The plugins' `finish` once the render device is there (as
    // `App::run` does).
    let start = Instant::now();
    while app.plugins_state() == bevy::app::PluginsState::Adding {
        if start.elapsed() > Duration::from_secs(120) {
            return Err(CliError::Failed("--herd: no render device in 120 s".into()));
        }
        bevy::tasks::tick_global_task_pools_on_main_thread();
    }
    app.finish();
    app.cleanup();
    {
        let mut s = app.world_mut().resource_mut::<FaunaSettings>();
        s.relax = settings.clone();
        // The first run is the CPU backend's whatever the device (the
        // default, `Auto`, would take a hardware GPU).
        s.backend = bevy_fauna::prelude::Backend::Cpu;
    }
    let handle: Handle<AnimalAsset> = app.world().resource::<AssetServer>().load(file);
    let animals: Vec<Entity> = (0..n)
        .map(|i| {
            let at = if lod {
                // A few near, most far: rows of five widening with depth.
                let depth = 97.0 * i as f32 / n.max(2).saturating_sub(1) as f32;
                let x = ((i % 5) as f32 - 2.0) * 2.0 * (1.0 + depth / 20.0);
                Vec3::new(x, 0.0, -3.0 - depth)
            } else {
                Vec3::new((i % 10) as f32 * 3.0, 0.0, (i / 10) as f32 * 3.0)
            };
            app.world_mut()
                .spawn((Animal(handle.clone()), Transform::from_translation(at)))
                .id()
        })
        .collect();
    if lod {
        use bevy::camera::{PerspectiveProjection, Projection};
        app.world_mut().spawn((
            Transform::from_xyz(0.0, 1.5, 0.0).looking_at(Vec3::new(0.0, 0.5, -50.0), Vec3::Y),
            Projection::Perspective(PerspectiveProjection::default()),
        ));
        app.world_mut().resource_mut::<FaunaSettings>().lod = Some(LevelOfDetail::default());
    }
    let start = Instant::now();
    while animals
        .iter()
        .any(|e| app.world().get::<AnimalRig>(*e).is_none())
    {
        if let Some(err) = app.world().get::<AnimalLoadError>(animals[0]) {
            return Err(CliError::Input(err.0.clone()));
        }
        if start.elapsed() > Duration::from_secs(300) {
            return Err(CliError::Failed(format!(
                "{spec}: the herd did not load in 300 s"
            )));
        }
        app.update();
    }
    let rig = app.world().get::<AnimalRig>(animals[0]).unwrap().clone();
    let mut pose = rig.anatomy.rest_pose();
    let mut step = |app: &mut App, f: usize| {
        for (i, e) in animals.iter().enumerate() {
            clip.sample(f as f32 / 60.0 + i as f32 * 0.02, &mut pose);
            app.world_mut()
                .entity_mut(*e)
                .insert(AnimalPose(pose.clone()));
        }
        let t = Instant::now();
        app.update();
        t.elapsed().as_secs_f64() * 1e3
    };
    // The CPU backend (the whole run, or the first half with the GPU's).
    app.world_mut().resource_mut::<SkinClock>().ms.clear();
    let times: Vec<f64> = (0..frames).map(|f| step(&mut app, f)).collect();
    let cpu_skin = median(std::mem::take(
        &mut app.world_mut().resource_mut::<SkinClock>().ms,
    ));
    let mut skin = HerdSkin {
        backend,
        cpu_skin,
        render_cpu: None,
        gpu_skin: None,
        on_gpu: 0,
        written: 0,
        cpu_backend: None,
        adapter: None,
    };
    let mut frame = median(times);
    if backend == Backend::Gpu {
        let on_gpu = |app: &mut App| {
            let mut q = app.world_mut().query::<&SkinOnGpu>();
            q.iter(app.world()).count()
        };
        app.world_mut().resource_mut::<FaunaSettings>().backend = bevy_fauna::prelude::Backend::Gpu;
        // Over to the GPU: its herds made and their first frame done.
        let mut warm = 0;
        while on_gpu(&mut app) < n && warm < 60 {
            step(&mut app, frames + warm);
            warm += 1;
        }
        for k in 0..3 {
            step(&mut app, frames + warm + k);
        }
        let on = on_gpu(&mut app);
        if on < n {
            return Err(CliError::Failed(format!(
                "{spec}: {on} of {n} skins went over to the GPU (settings or skin the passes do \
                 not cover: run with RUST_LOG=bevy_fauna=debug to see why)"
            )));
        }
        app.world_mut().resource_mut::<SkinClock>().ms.clear();
        let mut render = Recorded::default();
        render.read(&app);
        render.cpu.clear();
        render.gpu.clear();
        let mut times = Vec::with_capacity(frames);
        for f in 0..frames {
            times.push(step(&mut app, f));
            render.read(&app);
        }
        // The render world's last figures arrive a frame or two late.
        for f in 0..4 {
            step(&mut app, frames + f);
            render.read(&app);
        }
        let main = median(std::mem::take(
            &mut app.world_mut().resource_mut::<SkinClock>().ms,
        ));
        let render_cpu = median(render.cpu);
        skin.cpu_backend = Some((frame, cpu_skin));
        frame = median(times);
        skin.cpu_skin = main + render_cpu;
        skin.render_cpu = Some(render_cpu);
        skin.gpu_skin = (!render.gpu.is_empty()).then(|| median(render.gpu));
        skin.on_gpu = on;
        skin.written = render.written;
        skin.adapter = app
            .get_sub_app(bevy::render::RenderApp)
            .and_then(|r| {
                r.world()
                    .get_resource::<bevy::render::renderer::RenderAdapterInfo>()
            })
            .map(|i| format!("{} ({:?})", i.name, i.device_type));
    }
    let levels = lod.then(|| {
        let mut levels = Levels::default();
        for e in &animals {
            let detail = app
                .world()
                .get::<RigSkin>(*e)
                .and_then(|s| app.world().get::<SkinDetail>(s.entity()));
            match detail {
                Some(d) if !d.seen => levels.unseen += 1,
                Some(d) => {
                    *levels.iterations.entry(d.iterations).or_default() += 1;
                    *levels.intervals.entry(d.interval).or_default() += 1;
                }
                None => {}
            }
        }
        levels
    });
    Ok(HerdRun {
        median: frame,
        levels,
        skin,
    })
}

/// Rendering without a window: Bevy's render, image, mesh, camera and
/// core pipeline plugins (the mesh slabs the passes write; no materials
/// or lights: nothing is drawn), its pipelined rendering left out (the render world runs inside
/// `App::update`, so a frame's time is all of it). Spelled out rather than
/// `DefaultPlugins` without winit: whether the build has winit to leave
/// out depends on Bevy's features elsewhere in the build.
fn add_headless_render(app: &mut App) {
    app.add_plugins((
        bevy::diagnostic::DiagnosticsPlugin,
        bevy::input::InputPlugin,
        bevy::window::WindowPlugin {
            primary_window: None,
            exit_condition: bevy::window::ExitCondition::DontExit,
            ..Default::default()
        },
        bevy::a11y::AccessibilityPlugin,
        bevy::render::RenderPlugin::default(),
        bevy::image::ImagePlugin::default(),
        bevy::mesh::MeshPlugin,
        bevy::camera::CameraPlugin,
        bevy::core_pipeline::CorePipelinePlugin,
    ));
}

/// The GPU skins' cost ([`GpuSkinCost`]), each frame's figures once.
#[derive(Default)]
struct Recorded {
    cpu: Vec<f64>,
    gpu: Vec<f64>,
    last: Option<u64>,
    written: usize,
}

impl Recorded {
    fn read(&mut self, app: &App) {
        // Without a window nothing else polls the device, and the timer's
        // read-back waits on its map.
        if let Some(device) = app.get_sub_app(bevy::render::RenderApp).and_then(|r| {
            r.world()
                .get_resource::<bevy::render::renderer::RenderDevice>()
        }) {
            let _ = device.poll(wgpu::PollType::Poll);
        }
        let Some(last) = app
            .world()
            .get_resource::<GpuSkinCost>()
            .and_then(GpuSkinCost::last)
        else {
            return;
        };
        if self.last != Some(last.frame) {
            self.last = Some(last.frame);
            self.cpu.push(last.render_cpu_ms);
            self.written = last.written;
            self.gpu.extend(last.gpu_ms);
        }
    }
}
