//! `fauna animate`: the motion run headless at 60 frames per second, with a
//! report on the skin.

use crate::CliError;
use crate::{load_animal, write_obj};
use serde_json::json;
use std::path::PathBuf;

/// Runs the motion headless at 60 frames per second (default clip: a sweep
/// bending every joint ±60° about X, then Y) and reports on the skin.
#[derive(clap::Args)]
pub struct Args {
    /// The animal's spec file.
    #[arg(value_name = "SPEC.animal.ron")]
    pub spec: String,
    /// A clip of the animal by name, or a clip file.
    #[arg(long, value_name = "NAME|FILE")]
    pub clip: Option<String>,
    /// Frames to run (default: the clip's length).
    #[arg(long, value_name = "N")]
    pub frames: Option<usize>,
    /// How the skin relaxes.
    #[command(flatten)]
    pub relax: crate::flags::Relax,
    /// Skin–ellipsoid collision.
    #[arg(long)]
    pub collide: bool,
    /// Sleep threshold in metres (0 relaxes every point every frame;
    /// default 1e-6: still skin sleeps).
    #[arg(long, value_name = "METRES")]
    pub sleep: Option<f32>,
    /// Write one OBJ per frame into DIR.
    #[arg(long, value_name = "DIR")]
    pub export_obj: Option<String>,
    /// Also run N copies in a headless Bevy app on all cores and report
    /// its median frame (`herd_frame_ms_median`) and the crate's skin
    /// systems' share of it (`herd_skin`); with `--backend gpu` the app
    /// renders headless and the same herd runs on both backends.
    #[arg(long, value_name = "N")]
    pub herd: Option<usize>,
    /// With `--herd`: the herd spread from 3 to 100 m in front of one
    /// camera, level of detail on (`FaunaSettings::lod`, its defaults);
    /// reports how many animals were at each level.
    #[arg(long)]
    pub lod: bool,
    /// Jiggle: the displayed skin swings about the relaxed one (mass and
    /// damping from the skin file, the defaults elsewhere); reports
    /// `jiggle_max_offset`.
    #[arg(long)]
    pub jiggle: bool,
    /// Where the skin moves: `cpu`, or `gpu` (the compute passes of
    /// `skin::gpu` on a headless device of their own, run beside the CPU
    /// path on the same frames: reports `gpu_deviation_max`, the GPU's
    /// distance from the CPU's points over the diagonal, and its NaN;
    /// with `--herd`, the herd's skins move in the app's render world).
    #[arg(long, value_name = "cpu|gpu", default_value = "cpu")]
    pub backend: Backend,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// `--backend`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    /// The CPU path only.
    Cpu,
    /// The GPU passes beside the CPU path.
    Gpu,
}

/// Runs the command.
pub fn run(args: &Args) -> crate::Result<()> {
    use bevy_fauna::anatomy::AnatomyState;
    use bevy_fauna::parts::load::Part;
    use bevy_fauna::skin::{RelaxSettings, SkinState};
    use bevy_fauna::{animation::JointClip, parts::clip::ClipFile};
    use std::time::Instant;

    let spec = args.spec.as_str();
    let loaded = load_animal(spec)?;
    let herd = args.herd.unwrap_or(0);
    let (parts, a, skin) = (loaded.parts, loaded.anatomy, loaded.skin);
    let clip = match args.clip.as_deref() {
        None => JointClip::sweep(&a, 60.0, 0.5),
        Some(name) => {
            let clips = parts.joint_clips(&a)?;
            match clips.into_iter().find(|c| c.name == name) {
                Some(c) => c,
                None => {
                    let text = std::fs::read_to_string(name).map_err(|e| {
                        CliError::Input(format!(
                            "{name}: no such clip in the spec, and cannot read it as a file: {e}"
                        ))
                    })?;
                    let part: Part<ClipFile> = Part::parse(name, text)?;
                    bevy_fauna::parts::clip::clip_for(&part, &a)?
                }
            }
        }
    };
    let fps = 60.0;
    let default_frames = ((clip.duration * fps).round() as usize).max(1);
    let frames = args.frames.unwrap_or(default_frames);
    let relaxed = args.relax.settings();
    let settings = RelaxSettings {
        collide: args.collide,
        sleep: args.sleep.unwrap_or(relaxed.sleep),
        ..relaxed
    };
    let export = args.export_obj.as_deref().map(PathBuf::from);
    if let Some(dir) = &export {
        std::fs::create_dir_all(dir).map_err(CliError::io(dir.display()))?;
    }
    let (lo, hi) = bevy_fauna::skin::point_bounds(&skin.rest_positions);
    let diagonal = (hi - lo).length().max(1e-9);
    let rest_volume = skin.enclosed_volume(&skin.rest_positions);
    let mut pose = a.rest_pose();
    let mut state = AnatomyState::default();
    let mut sim = SkinState::new(&skin, &a);
    let mut times = Vec::with_capacity(frames);
    // The baseline in the same run: LBS of the same points, positions and
    // normals (a model's own weights; a grown skin's four nearest
    // segments).
    let mut lbs = match &loaded.weights {
        Some(w) => bevy_fauna::skin::blend::BlendSkinning::new(&a, &skin.rest_positions, w),
        None => bevy_fauna::skin::blend::BlendSkinning::nearest_segments(&a, &skin.rest_positions),
    }
    .with_normals(&sim.normals);
    let mut jiggle = args
        .jiggle
        .then(|| bevy_fauna::skin::motion::jiggle::JiggleState::new(&skin));
    let mut gpu = match args.backend {
        Backend::Cpu => None,
        Backend::Gpu => Some(GpuRun::new(&skin, &sim, &settings, args.jiggle)?),
    };
    let (mut gpu_deviation, mut gpu_nan, mut cpu_skin) = (0.0f32, 0usize, Vec::new());
    let mut gpu_side = Vec::new();
    let mut jiggle_max = 0.0f32;
    let mut crossings_max = 0usize;
    let mut lbs_points = Vec::with_capacity(skin.len());
    let mut lbs_times = Vec::with_capacity(frames);
    let (mut max_dist, mut nan, mut vmin, mut vmax, mut residual) =
        (0.0f32, 0usize, f32::INFINITY, f32::NEG_INFINITY, 0.0f32);
    for f in 0..frames {
        clip.sample(f as f32 / fps, &mut pose);
        state.activations.resize(a.muscles.len(), 0.0);
        clip.sample_activations(f as f32 / fps, &mut state.activations);
        let t = Instant::now();
        state.update(&a, &pose);
        let t_skin = Instant::now();
        residual = sim.step(&skin, &state.ellipsoids, &settings);
        cpu_skin.push(t_skin.elapsed().as_secs_f64() * 1e3);
        if let Some(j) = &mut jiggle {
            j.step(&skin, &mut sim.positions, 1.0 / fps);
            sim.compute_normals(&skin);
            jiggle_max = jiggle_max.max(j.max_offset() / diagonal);
        }
        times.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        lbs.pose(&state.frames, &mut lbs_points);
        lbs_times.push(t.elapsed().as_secs_f64() * 1e3);
        if let Some(g) = &mut gpu {
            let (ms, positions) = g.frame(&sim, &state.ellipsoids)?;
            gpu_side.push(ms);
            gpu_nan += positions.iter().filter(|p| !p.is_finite()).count();
            for (p, c) in positions.iter().zip(&sim.positions) {
                gpu_deviation = gpu_deviation.max(p.distance(*c) / diagonal);
            }
        }
        max_dist = max_dist.max(sim.max_distance_to_virtual_anchor() / diagonal);
        crossings_max = crossings_max.max(bevy_fauna::skin::intersect::self_intersections(
            &sim.positions,
            &skin.triangles,
        ));
        nan += sim.nan_count();
        let ratio = skin.enclosed_volume(&sim.positions) / rest_volume;
        vmin = vmin.min(ratio);
        vmax = vmax.max(ratio);
        if let Some(dir) = &export {
            let path = dir.join(format!("{}_{f:05}.obj", a.name));
            write_obj(&path, &sim.positions, &sim.normals, &skin.triangles)
                .map_err(CliError::io(path.display()))?;
        }
    }
    use bevy_fauna::skin::compare::median;
    let (median, lbs_median) = (median(times), median(lbs_times));
    let cpu_skin_median = bevy_fauna::skin::compare::median(match args.backend {
        Backend::Cpu => cpu_skin,
        Backend::Gpu => gpu_side,
    });
    let gpu_json = gpu.as_ref().map(|g| {
        json!({
            "adapter": g.adapter,
            "gpu_deviation_max": gpu_deviation,
            "nan_count": gpu_nan,
        })
    });
    if args.lod && herd == 0 {
        return Err(CliError::Usage("--lod needs --herd N".into()));
    }
    let herd_run = if herd > 0 {
        Some(crate::herd::run(
            spec,
            herd,
            args.lod,
            &clip,
            frames,
            &settings,
            args.backend,
        )?)
    } else {
        None
    };
    let herd_median = herd_run.as_ref().map(|h| h.median);
    let herd_levels = herd_run.as_ref().and_then(|h| h.levels.clone());
    if args.json {
        out!(
            "{}",
            json!({
                "clip": clip.name,
                "frames": frames,
                "vertices": skin.len(),
                "iterations": settings.iterations,
                "sweep_order": format!("{:?}", settings.order),
                "collide": settings.collide,
                "contact": settings.contact,
                "frame_ms_median": median,
                "backend": format!("{:?}", args.backend).to_lowercase(),
                "cpu_skin_ms_median": cpu_skin_median,
                "gpu": gpu_json,
                "lbs_frame_ms_median": lbs_median,
                "herd": herd,
                "herd_frame_ms_median": herd_median,
                "herd_lod": args.lod,
                "herd_levels": herd_levels.as_ref().map(|l| l.to_json()),
                "herd_skin": herd_run.as_ref().map(|h| h.skin.to_json()),
                "max_dist_to_virtual_anchor": max_dist,
                "nan_count": nan,
                "volume_ratio_min": vmin,
                "volume_ratio_max": vmax,
                "relax_residual_last": residual,
                "awake_last": sim.awake_count(),
                "jiggle": args.jiggle,
                "self_intersections_max": crossings_max,
                "jiggle_max_offset": jiggle_max,
            })
        );
    } else {
        out!(
            "{}: clip {:?}, {frames} frames, {} vertices, {} iterations{}",
            a.name,
            clip.name,
            skin.len(),
            settings.iterations,
            match (settings.collide, settings.contact) {
                (true, true) => ", collision, crease contact",
                (true, false) => ", collision",
                (false, true) => ", crease contact",
                (false, false) => "",
            }
        );
        out!(
            "  frame time (median)           {median:.3} ms (LBS of the same points {lbs_median:.3} ms)"
        );
        out!("  CPU time in the skin (median)  {cpu_skin_median:.3} ms a frame");
        if let Some(g) = &gpu {
            out!(
                "  GPU ({}) from the CPU's points {gpu_deviation:.2e} of the diagonal at most, {gpu_nan} NaN",
                g.adapter
            );
        }
        if let Some(h) = herd_median {
            out!("  herd of {herd} (headless app)  {h:.3} ms a frame (median)");
        }
        if let Some(l) = &herd_levels {
            out!("  levels of detail, last frame  {}", l.describe());
        }
        if let Some(h) = &herd_run {
            for line in h.skin.describe() {
                out!("{line}");
            }
        }
        out!("  max distance to virtual anchor {max_dist:.4} of the diagonal");
        out!("  enclosed volume / rest         {vmin:.3} .. {vmax:.3}");
        out!("  last relaxation residual       {residual:.2e}");
        if args.jiggle {
            out!("  jiggle, largest offset         {jiggle_max:.4} of the diagonal");
        }
        out!("  self-intersections, worst      {crossings_max} triangle pairs");
        out!("  NaN                            {nan}");
    }
    if nan + gpu_nan > 0 {
        return Err(CliError::Failed(format!(
            "{} non-finite coordinates",
            nan + gpu_nan
        )));
    }
    Ok(())
}

/// The GPU passes of one animal on a headless device, beside the CPU run.
struct GpuRun {
    device: wgpu::Device,
    queue: wgpu::Queue,
    relax: bevy_fauna::skin::gpu::GpuRelax,
    data: bevy_fauna::skin::gpu::GpuSkinData,
    buffers: bevy_fauna::skin::gpu::GpuSkinBuffers,
    adapter: String,
}

impl GpuRun {
    fn new(
        skin: &bevy_fauna::skin::Skin,
        sim: &bevy_fauna::skin::SkinState,
        settings: &bevy_fauna::skin::RelaxSettings,
        jiggle: bool,
    ) -> crate::Result<Self> {
        use bevy_fauna::skin::gpu::{GpuRelax, GpuSkinBuffers, GpuSkinData, request_device};
        if jiggle {
            return Err(CliError::Usage("--backend gpu does not jiggle".into()));
        }
        let gpu =
            |e: bevy_fauna::skin::gpu::GpuError| CliError::Input(format!("--backend gpu: {e}"));
        GpuSkinData::supports(settings).map_err(gpu)?;
        let data = GpuSkinData::new(skin).map_err(gpu)?;
        let (device, queue, info) = request_device().map_err(gpu)?;
        let relax = GpuRelax::new(&device);
        let buffers = GpuSkinBuffers::new(&device, &relax, &data, skin, &[sim], settings);
        Ok(Self {
            adapter: format!("{} ({:?})", info.name, info.device_type),
            device,
            queue,
            relax,
            data,
            buffers,
        })
    }

    /// One frame: the CPU's time to send it (matrices up, passes recorded
    /// and submitted), and the positions read back.
    fn frame(
        &mut self,
        state: &bevy_fauna::skin::SkinState,
        ellipsoids: &[bevy_fauna::ellipsoid::PlacedEllipsoid],
    ) -> crate::Result<(f64, Vec<bevy::math::Vec3>)> {
        let t = std::time::Instant::now();
        self.buffers
            .write_frames(&self.queue, &self.data.frames(state, ellipsoids));
        let mut encoder = self.device.create_command_encoder(&Default::default());
        self.buffers.encode(&self.relax, &mut encoder);
        self.queue.submit([encoder.finish()]);
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let (positions, _) = self
            .buffers
            .read_back(&self.device, &self.queue, 0)
            .map_err(|e| CliError::Failed(format!("--backend gpu: {e}")))?;
        Ok((ms, positions))
    }
}
