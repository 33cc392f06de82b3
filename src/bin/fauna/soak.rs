//! `fauna soak`: every animal animated through random poses, checked every
//! frame for NaN, with the memory at the start and the end.

use crate::CliError;
use crate::load_skinned;
use bevy_fauna::anatomy::Anatomy;
use serde_json::json;
use std::path::Path;

/// Animates every animal given (default: all under assets/animals) with
/// random joint poses for N frames in total, checking every frame for NaN;
/// reports the distance to the virtual anchors at the end and the resident
/// memory at the start and the end.
#[derive(clap::Args)]
pub struct Args {
    /// Spec files (default: every animal under assets/animals).
    #[arg(value_name = "SPEC.animal.ron")]
    pub specs: Vec<String>,
    /// Frames in total (default 1,000,000).
    #[arg(long, value_name = "N", default_value_t = 1_000_000)]
    pub frames: usize,
    /// Seed of the random poses.
    #[arg(long, value_name = "S", default_value_t = 0x5EED_F00D)]
    pub seed: u64,
    /// Skin–ellipsoid collision.
    #[arg(long)]
    pub collide: bool,
    /// Crease contact: skin at bent joints kept out of its own crease.
    #[arg(long)]
    pub contact: bool,
    /// Jiggle on (the displayed skin checked too).
    #[arg(long)]
    pub jiggle: bool,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Resident and peak resident memory of this process in KiB (Linux; zeros
/// elsewhere).
fn memory_kib() -> (u64, u64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.split_whitespace().next()?.parse().ok())
            .unwrap_or(0)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

/// Runs the command.
pub fn run(args: &Args) -> crate::Result<()> {
    use bevy::math::{EulerRot, Quat};
    use bevy_fauna::anatomy::AnatomyState;
    use bevy_fauna::skin::{RelaxSettings, SkinState};
    use std::time::Instant;

    let mut specs: Vec<String> = args.specs.clone();
    if specs.is_empty() {
        let root = Path::new("assets/animals");
        let dirs = std::fs::read_dir(root).map_err(|e| {
            CliError::Input(format!(
                "{}: {e} (give spec files, or run from the repository)",
                root.display()
            ))
        })?;
        for dir in dirs.flatten() {
            let name = dir.file_name().to_string_lossy().into_owned();
            let spec = dir.path().join(format!("{name}.animal.ron"));
            if spec.exists() {
                specs.push(spec.to_string_lossy().into_owned());
            }
        }
        specs.sort();
    }
    let total = args.frames;
    let mut rng = args.seed.max(1);
    let mut random = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 11) as f32 / (1u64 << 53) as f32
    };
    let settings = RelaxSettings {
        collide: args.collide,
        contact: args.contact,
        ..Default::default()
    };
    struct Run {
        name: String,
        anatomy: Anatomy,
        skin: bevy_fauna::skin::Skin,
        sim: SkinState,
        state: AnatomyState,
        diagonal: f32,
        jiggle: Option<bevy_fauna::skin::motion::jiggle::JiggleState>,
    }
    let mut runs = Vec::new();
    for spec in &specs {
        let (_, anatomy, skin) = load_skinned(spec)?;
        let (lo, hi) = bevy_fauna::skin::point_bounds(&skin.rest_positions);
        let sim = SkinState::new(&skin, &anatomy);
        runs.push(Run {
            name: anatomy.name.clone(),
            state: AnatomyState::new(&anatomy, &anatomy.rest_pose()),
            anatomy,
            sim,
            diagonal: (hi - lo).length().max(1e-9),
            jiggle: args
                .jiggle
                .then(|| bevy_fauna::skin::motion::jiggle::JiggleState::new(&skin)),
            skin,
        });
    }
    if runs.is_empty() {
        return Err(CliError::Input("no animals to soak".into()));
    }
    let (rss_start, _) = memory_kib();
    let start = Instant::now();
    let per_animal = total.div_ceil(runs.len());
    let mut frames = 0usize;
    let mut report = Vec::new();
    let progress = crate::progress::bar(total as u64, "soak");
    for run in &mut runs {
        progress.set_message(format!("soak {}", run.name));
        let joints: Vec<_> = run.anatomy.tree.joints().collect();
        let mut pose = run.anatomy.rest_pose();
        let (mut from, mut to) = (pose.clone(), pose.clone());
        // A new random target every 20 frames (±80° flexion, ±35° about
        // the other axes), reached by slerp: joint motion as fast as a
        // gallop, through poses no clip would hold.
        let hold = 20;
        for f in 0..per_animal.min(total - frames) {
            if f % hold == 0 {
                from = to.clone();
                for &j in &joints {
                    let r = |s: f32, random: &mut dyn FnMut() -> f32| {
                        (random() * 2.0 - 1.0) * s.to_radians()
                    };
                    let q = Quat::from_euler(
                        EulerRot::XYZ,
                        r(80.0, &mut random),
                        r(35.0, &mut random),
                        r(35.0, &mut random),
                    );
                    to.set(j, q);
                }
            }
            let t = (f % hold) as f32 / hold as f32;
            for &j in &joints {
                pose.set(j, from.get(j).slerp(to.get(j), t));
            }
            run.state.update(&run.anatomy, &pose);
            run.sim.step(&run.skin, &run.state.ellipsoids, &settings);
            if let Some(j) = &mut run.jiggle {
                j.step(&run.skin, &mut run.sim.positions, 1.0 / 60.0);
                run.sim.compute_normals(&run.skin);
            }
            let nan = run.sim.nan_count();
            if nan > 0 {
                return Err(CliError::Failed(format!(
                    "{}: {nan} non-finite coordinates at frame {f}",
                    run.name
                )));
            }
            frames += 1;
            if frames.is_multiple_of(256) {
                progress.set_position(frames as u64);
            }
        }
        let d = run.sim.max_distance_to_virtual_anchor() / run.diagonal;
        report.push(json!({"animal": run.name, "vertices": run.skin.len(), "max_dist_to_virtual_anchor": d}));
    }
    progress.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
    let (rss_end, rss_peak) = memory_kib();
    if args.json {
        out!(
            "{}",
            json!({
                "frames": frames,
                "seconds": seconds,
                // (A frame with any NaN ends the run with an error.)
                "nan_count": 0,
                "jiggle": args.jiggle,
                "contact": args.contact,
                "collide": args.collide,
                "rss_start_kib": rss_start,
                "rss_end_kib": rss_end,
                "rss_peak_kib": rss_peak,
                "animals": report,
            })
        );
    } else {
        out!(
            "soak: {frames} frames over {} animals in {seconds:.1} s, no NaN",
            runs.len()
        );
        for r in &report {
            out!(
                "  {:<10} {:>6} vertices, max distance to virtual anchor {:.4} of the diagonal",
                r["animal"].as_str().unwrap_or(""),
                r["vertices"],
                r["max_dist_to_virtual_anchor"].as_f64().unwrap_or(0.0)
            );
        }
        out!(
            "  resident memory: {rss_start} KiB at the start, {rss_end} KiB at the end, {rss_peak} KiB peak"
        );
    }
    Ok(())
}
