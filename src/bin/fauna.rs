//! `fauna`: inspect, bake and animate bevy_fauna animals from the command
//! line. Build with `--features cli`.

use bevy_fauna::anatomy::{Anatomy, sweep_muscles};
use bevy_fauna::parts::load::AnimalParts;
use bevy_fauna::parts::{save::write_atomic, to_ron};
use bevy_fauna::skin::bake::encode;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

const USAGE: &str = "\
usage: fauna <command> ...

commands:
  inspect <spec.animal.ron> [--json]
      counts, checks and the muscle sweep; --json prints one JSON object
  bake <spec.animal.ron>
      grows the skin and writes it beside the skin file (<name>.skin.bin),
      naming it in the skin file
  animate <spec.animal.ron> [--clip NAME|FILE] [--frames N] [--iterations K]
          [--collide] [--export-obj DIR] [--json]
      runs the motion headless at 60 frames per second (default clip: a sweep
      bending every joint ±60° about X, then Y) and reports on the skin
  explicit <spec.animal.ron> [--out DIR]
      writes the bones and muscles files with every default baked in as an
      explicit entry (into DIR, default: over the files the spec names)
";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("fauna: {message}");
            ExitCode::FAILURE
        }
    }
}

/// Splits arguments into positionals and `--flag [value]` options.
struct Args<'a> {
    positional: Vec<&'a str>,
    flags: Vec<(&'a str, Option<&'a str>)>,
}

impl<'a> Args<'a> {
    fn parse(args: &'a [String], with_value: &[&str], known: &[&str]) -> Result<Self, String> {
        let mut out = Args {
            positional: Vec::new(),
            flags: Vec::new(),
        };
        let mut it = args.iter();
        while let Some(a) = it.next() {
            if let Some(flag) = a.strip_prefix("--") {
                if with_value.contains(&flag) {
                    let v = it
                        .next()
                        .ok_or_else(|| format!("--{flag} needs a value\n\n{USAGE}"))?;
                    out.flags.push((flag, Some(v)));
                } else if known.contains(&flag) {
                    out.flags.push((flag, None));
                } else {
                    return Err(format!("unknown option --{flag}\n\n{USAGE}"));
                }
            } else {
                out.positional.push(a);
            }
        }
        Ok(out)
    }

    fn has(&self, flag: &str) -> bool {
        self.flags.iter().any(|(f, _)| *f == flag)
    }

    fn value(&self, flag: &str) -> Option<&'a str> {
        self.flags
            .iter()
            .find(|(f, _)| *f == flag)
            .and_then(|(_, v)| *v)
    }

    fn spec(&self) -> Result<&'a str, String> {
        match self.positional.as_slice() {
            [spec] => Ok(spec),
            _ => Err(format!("expected one spec file\n\n{USAGE}")),
        }
    }
}

fn run(args: &[String]) -> Result<(), String> {
    let Some((command, rest)) = args.split_first() else {
        return Err(USAGE.to_string());
    };
    match command.as_str() {
        "inspect" => inspect(&Args::parse(rest, &[], &["json"])?),
        "explicit" => explicit(&Args::parse(rest, &["out"], &[])?),
        "bake" => bake(&Args::parse(rest, &[], &[])?),
        "animate" => animate(&Args::parse(
            rest,
            &["clip", "frames", "iterations", "export-obj"],
            &["collide", "json"],
        )?),
        "help" | "--help" | "-h" => {
            print!("{USAGE}");
            Ok(())
        }
        other => Err(format!("unknown command {other:?}\n\n{USAGE}")),
    }
}

fn load(spec: &str) -> Result<(AnimalParts, Anatomy), String> {
    let parts = AnimalParts::load(spec).map_err(|e| e.to_string())?;
    let anatomy = Anatomy::build(&parts).map_err(|e| e.to_string())?;
    Ok((parts, anatomy))
}

fn inspect(args: &Args) -> Result<(), String> {
    let spec = args.spec()?;
    let (parts, a) = load(spec)?;
    let (drift, span) = sweep_muscles(&a);
    // Grown afresh (not read from the baked file) so the timings are real.
    let skin = match &parts.skin {
        Some(file) => {
            let (skin, mut stats) = file.value.grow(&a, file).map_err(|e| e.to_string())?;
            bevy_fauna::skin::diagnose(&a, &skin, &mut stats);
            Some((skin, stats))
        }
        None => None,
    };
    let default_bones = a.bones.iter().filter(|b| b.is_default).count();
    let default_muscles = a.muscles.iter().filter(|m| m.is_default).count();
    if args.has("json") {
        let out = json!({
            "name": a.name,
            "segments": a.tree.len(),
            "joints": a.tree.joints().count(),
            "bones": a.bones.len(),
            "muscles": a.muscles.len(),
            "stuffings": a.stuffings.len(),
            "ellipsoids": a.ellipsoid_count(),
            "default_bones": default_bones,
            "default_muscles": default_muscles,
            "muscle_volume_drift": drift,
            "muscle_span_error": span,
            "skin": skin.as_ref().map(|(skin, st)| json!({
                "vertices": skin.len(),
                "triangles": skin.triangles.len(),
                "edges": st.topology.edges.len(),
                "boundary_edges": st.topology.boundary_edges,
                "nonmanifold_edges": st.topology.nonmanifold_edges,
                "misoriented_edges": st.topology.misoriented_edges,
                "degenerate_triangles": st.topology.degenerate_triangles,
                "euler": st.topology.euler(skin.len(), skin.triangles.len()),
                "resolution": st.resolution.to_array(),
                "filter_iterations": parts.skin.as_ref().map(|f| f.value.filter_iterations),
                "build_ms": st.build_ms,
                "voxelize_ms": st.voxelize_ms,
                "filter_ms": st.filter_ms,
                "extract_ms": st.extract_ms,
                "anchor_ms": st.anchor_ms,
                "max_closest_point_error": st.max_closest_point_error,
                "pushed_points": st.pushed_points,
                "inside_points": st.inside_points,
            })),
        });
        println!("{out}");
    } else {
        println!("{} ({spec})", a.name);
        println!(
            "  segments    {:>5}  ({} joints)",
            a.tree.len(),
            a.tree.joints().count()
        );
        println!(
            "  bones       {:>5}  ({default_bones} default)",
            a.bones.len()
        );
        println!(
            "  muscles     {:>5}  ({default_muscles} default)",
            a.muscles.len()
        );
        println!("  stuffings   {:>5}", a.stuffings.len());
        println!("  ellipsoids  {:>5}", a.ellipsoid_count());
        let ok = |x: f32| if x < 1e-5 { "ok" } else { "TOO LARGE" };
        println!("  muscle sweep, every joint through ±90° about each axis:");
        println!("    volume drift {drift:.2e} ({})", ok(drift));
        println!("    span error   {span:.2e} ({})", ok(span));
        if let Some((skin, st)) = &skin {
            let t = &st.topology;
            let closed = if t.is_closed_manifold() {
                "closed"
            } else {
                "NOT CLOSED"
            };
            println!(
                "  skin        {:>5} vertices, {} triangles, {} edges, euler {} ({closed})",
                skin.len(),
                skin.triangles.len(),
                t.edges.len(),
                t.euler(skin.len(), skin.triangles.len())
            );
            let r = st.resolution;
            println!(
                "    volume {}×{}×{}; built in {:.1} ms (voxelize {:.1}, filter {:.1}, extract {:.1}, anchor {:.1})",
                r.x,
                r.y,
                r.z,
                st.build_ms,
                st.voxelize_ms,
                st.filter_ms,
                st.extract_ms,
                st.anchor_ms
            );
            println!(
                "    anchors: closest-point error {:.1e}, {} pushed out, {} left inside",
                st.max_closest_point_error, st.pushed_points, st.inside_points
            );
        }
    }
    Ok(())
}

fn explicit(args: &Args) -> Result<(), String> {
    let spec = args.spec()?;
    let (parts, a) = load(spec)?;
    let target = |named: Option<&str>, suffix: &str| -> PathBuf {
        match args.value("out") {
            Some(dir) => Path::new(dir).join(format!("{}.{suffix}.ron", a.name)),
            None => PathBuf::from(named.map_or_else(
                || bevy_fauna::parts::load::resolve(spec, &format!("{}.{suffix}.ron", a.name)),
                |p| p.to_string(),
            )),
        }
    };
    let files = [
        (
            target(parts.bones.as_ref().map(|p| p.path.as_str()), "bones"),
            to_ron(&a.bones_file()),
        ),
        (
            target(parts.muscles.as_ref().map(|p| p.path.as_str()), "muscles"),
            to_ron(&a.muscles_file()),
        ),
    ];
    for (path, text) in files {
        write_atomic(&path, text.as_bytes()).map_err(|e| format!("{}: {e}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn bake(args: &Args) -> Result<(), String> {
    let spec = args.spec()?;
    let (parts, a) = load(spec)?;
    let Some(file) = &parts.skin else {
        return Err(format!(
            "{spec}: the spec names no skin file (add `skin: \"{}.skin.ron\"`)",
            a.name
        ));
    };
    let (skin, stats) = file.value.grow(&a, file).map_err(|e| e.to_string())?;
    let rel = file
        .value
        .baked
        .clone()
        .unwrap_or_else(|| format!("{}.skin.bin", a.name));
    let bin = bevy_fauna::parts::load::resolve(&file.path, &rel);
    let bytes = encode(&skin, file.value.input_hash(&a));
    write_atomic(Path::new(&bin), &bytes).map_err(|e| format!("{bin}: {e}"))?;
    println!(
        "wrote {bin}: {} vertices, {} triangles in {:.1} ms",
        skin.len(),
        skin.triangles.len(),
        stats.build_ms
    );
    if file.value.baked.is_none() {
        // Name the baked file in the skin file, keeping its text otherwise.
        let mut text = file.text.trim_end().to_string();
        match text.rfind(')') {
            Some(close) => {
                let before = text[..close].trim_end();
                let comma = if before.ends_with(',') || before.ends_with('(') {
                    ""
                } else {
                    ","
                };
                text = format!("{before}{comma}\n    baked: \"{rel}\",\n)\n");
            }
            None => return Err(format!("{}: not a RON struct", file.path)),
        }
        let check: Result<bevy_fauna::parts::SkinFile, _> =
            bevy_fauna::parts::parse(&file.path, &text);
        if !matches!(check, Ok(f) if f.baked.as_deref() == Some(rel.as_str())) {
            return Err(format!(
                "{}: could not add `baked: \"{rel}\"` automatically; add it by hand",
                file.path
            ));
        }
        write_atomic(Path::new(&file.path), text.as_bytes())
            .map_err(|e| format!("{}: {e}", file.path))?;
        println!("named it in {}", file.path);
    }
    Ok(())
}

fn number<T: std::str::FromStr>(args: &Args, flag: &str, default: T) -> Result<T, String> {
    match args.value(flag) {
        Some(v) => v
            .parse()
            .map_err(|_| format!("--{flag} takes a number, got {v:?}")),
        None => Ok(default),
    }
}

fn animate(args: &Args) -> Result<(), String> {
    use bevy_fauna::anatomy::AnatomyState;
    use bevy_fauna::animation::{ClipFile, JointClip};
    use bevy_fauna::parts::load::Part;
    use bevy_fauna::skin::{RelaxSettings, SkinState, load_or_grow};
    use std::time::Instant;

    let spec = args.spec()?;
    let (parts, a) = load(spec)?;
    let (skin, _) = load_or_grow(&a, &parts)
        .map_err(|e| e.to_string())?
        .ok_or_else(|| format!("{spec}: the spec names no skin file"))?;
    let clip = match args.value("clip") {
        None => JointClip::sweep(&a, 60.0, 0.5),
        Some(name) => {
            let clips = parts.joint_clips(&a).map_err(|e| e.to_string())?;
            match clips.into_iter().find(|c| c.name == name) {
                Some(c) => c,
                None => {
                    let text = std::fs::read_to_string(name).map_err(|e| {
                        format!(
                            "{name}: no such clip in the spec, and cannot read it as a file: {e}"
                        )
                    })?;
                    let part: Part<ClipFile> =
                        Part::parse(name, text).map_err(|e| e.to_string())?;
                    JointClip::from_file(&part, &a.tree).map_err(|e| e.to_string())?
                }
            }
        }
    };
    let fps = 60.0;
    let default_frames = ((clip.duration * fps).round() as usize).max(1);
    let frames: usize = number(args, "frames", default_frames)?;
    let settings = RelaxSettings {
        iterations: number(args, "iterations", RelaxSettings::default().iterations)?,
        collide: args.has("collide"),
        ..Default::default()
    };
    let export = args.value("export-obj").map(PathBuf::from);
    if let Some(dir) = &export {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    let (lo, hi) = skin.rest_positions.iter().fold(
        (
            bevy::math::Vec3::splat(f32::MAX),
            bevy::math::Vec3::splat(f32::MIN),
        ),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let diagonal = (hi - lo).length().max(1e-9);
    let rest_volume = skin.enclosed_volume(&skin.rest_positions);
    let mut pose = a.rest_pose();
    let mut state = AnatomyState::default();
    let mut sim = SkinState::new(&skin, &a);
    let mut times = Vec::with_capacity(frames);
    let (mut max_dist, mut nan, mut vmin, mut vmax, mut residual) =
        (0.0f32, 0usize, f32::INFINITY, f32::NEG_INFINITY, 0.0f32);
    for f in 0..frames {
        clip.sample(f as f32 / fps, &mut pose);
        let t = Instant::now();
        state.update(&a, &pose);
        residual = sim.step(&skin, &state.ellipsoids, &settings);
        times.push(t.elapsed().as_secs_f64() * 1e3);
        max_dist = max_dist.max(sim.max_distance_to_virtual_anchor() / diagonal);
        nan += sim.nan_count();
        let ratio = skin.enclosed_volume(&sim.positions) / rest_volume;
        vmin = vmin.min(ratio);
        vmax = vmax.max(ratio);
        if let Some(dir) = &export {
            let path = dir.join(format!("{}_{f:05}.obj", a.name));
            write_obj(&path, &sim.positions, &sim.normals, &skin.triangles)
                .map_err(|e| format!("{}: {e}", path.display()))?;
        }
    }
    times.sort_by(f64::total_cmp);
    let median = times.get(times.len() / 2).copied().unwrap_or(0.0);
    if args.has("json") {
        println!(
            "{}",
            json!({
                "clip": clip.name,
                "frames": frames,
                "vertices": skin.len(),
                "iterations": settings.iterations,
                "collide": settings.collide,
                "frame_ms_median": median,
                "max_dist_to_virtual_anchor": max_dist,
                "nan_count": nan,
                "volume_ratio_min": vmin,
                "volume_ratio_max": vmax,
                "relax_residual_last": residual,
            })
        );
    } else {
        println!(
            "{}: clip {:?}, {frames} frames, {} vertices, {} iterations{}",
            a.name,
            clip.name,
            skin.len(),
            settings.iterations,
            if settings.collide { ", collision" } else { "" }
        );
        println!("  frame time (median)           {median:.3} ms");
        println!("  max distance to virtual anchor {max_dist:.4} of the diagonal");
        println!("  enclosed volume / rest         {vmin:.3} .. {vmax:.3}");
        println!("  last relaxation residual       {residual:.2e}");
        println!("  NaN                            {nan}");
    }
    if nan > 0 {
        return Err(format!("{nan} non-finite coordinates"));
    }
    Ok(())
}

fn write_obj(
    path: &Path,
    positions: &[bevy::math::Vec3],
    normals: &[bevy::math::Vec3],
    triangles: &[[u32; 3]],
) -> std::io::Result<()> {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(positions.len() * 64 + triangles.len() * 32);
    for p in positions {
        let _ = writeln!(s, "v {} {} {}", p.x, p.y, p.z);
    }
    for n in normals {
        let _ = writeln!(s, "vn {} {} {}", n.x, n.y, n.z);
    }
    for t in triangles {
        let [a, b, c] = t.map(|i| i + 1);
        let _ = writeln!(s, "f {a}//{a} {b}//{b} {c}//{c}");
    }
    write_atomic(path, s.as_bytes())
}
