//! `fauna`: inspect, bake and animate bevy_fauna animals from the command
//! line. Build with `--features cli`.

use bevy_fauna::anatomy::{Anatomy, sweep_muscles};
use bevy_fauna::parts::load::AnimalParts;
use bevy_fauna::parts::{BonesFile, MusclesFile, save::write_atomic, to_ron};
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
          [--collide] [--sleep METRES] [--export-obj DIR] [--json]
      runs the motion headless at 60 frames per second (default clip: a sweep
      bending every joint ±60° about X, then Y) and reports on the skin;
      --sleep 0 relaxes every point every frame (default 1e-6: still skin
      sleeps)
  soak [spec.animal.ron ...] [--frames N] [--seed S] [--collide] [--json]
      animates every animal given (default: all under assets/animals) with
      random joint poses for N frames in total (default 1,000,000), checking
      every frame for NaN; reports the distance to the virtual anchors at
      the end and the resident memory at the start and the end
  import <model.gltf|glb> --out DIR [--name NAME] [--resolution N] [--scale S]
         [--json]
      makes an animal from a rigged glTF model: segments from its weighted
      joints, default bones and muscles, stuffing fitted to its mesh, and
      its clips; writes the spec and part files into DIR
  export <spec.animal.ron> --clip NAME [--gltf OUT.glb] [--obj-dir DIR]
         [--fps F] [--iterations K]
      bakes the relaxed skin over a clip into a glTF binary (one morph
      target per frame, played by a weights animation) and/or OBJ files
  explicit <spec.animal.ron> [--out DIR]
      writes the bones and muscles files with every default baked in as an
      explicit entry (into DIR, default: over the files the spec names)
";

/// `println!` that ends the program quietly when stdout is closed (`fauna
/// inspect x | head`) instead of panicking.
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = writeln!(std::io::stdout(), $($t)*)
            && e.kind() == std::io::ErrorKind::BrokenPipe
        {
            std::process::exit(0);
        }
    }};
}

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
            &["clip", "frames", "iterations", "sleep", "export-obj"],
            &["collide", "json"],
        )?),
        "import" => import(&Args::parse(
            rest,
            &["out", "name", "resolution", "scale"],
            &["json"],
        )?),
        "export" => export(&Args::parse(
            rest,
            &["clip", "gltf", "obj-dir", "fps", "iterations"],
            &[],
        )?),
        "soak" => soak(&Args::parse(
            rest,
            &["frames", "seed"],
            &["collide", "json"],
        )?),
        "help" | "--help" | "-h" => {
            out!("{}", USAGE.trim_end());
            Ok(())
        }
        other => Err(format!("unknown command {other:?}\n\n{USAGE}")),
    }
}

fn load(spec: &str) -> Result<(AnimalParts, Anatomy), String> {
    let parts = AnimalParts::load(spec).map_err(|e| e.to_string())?;
    let anatomy = Anatomy::try_from(&parts).map_err(|e| e.to_string())?;
    Ok((parts, anatomy))
}

/// [`load`], and the animal's skin (baked or grown).
fn load_skinned(spec: &str) -> Result<(AnimalParts, Anatomy, bevy_fauna::skin::Skin), String> {
    let (parts, anatomy) = load(spec)?;
    let (skin, _) = bevy_fauna::parts::convert::load_or_grow(&anatomy, &parts)
        .map_err(|e| e.to_string())?
        .ok_or_else(|| format!("{spec}: the spec names no skin file"))?;
    Ok((parts, anatomy, skin))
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
                "filter_iterations": parts.skin.as_ref().map(|f| f.value.params.filter_iterations),
                "build_ms": st.build_ms,
                "voxelize_ms": st.voxelize_ms,
                "filter_ms": st.filter_ms,
                "extract_ms": st.extract_ms,
                "anchor_ms": st.anchor_ms,
                "max_closest_point_error": st.max_closest_point_error,
                "pushed_points": st.pushed_points,
                "inside_points": st.inside_points,
                "dropped_specks": st.dropped_specks,
            })),
        });
        out!("{out}");
    } else {
        out!("{} ({spec})", a.name);
        out!(
            "  segments    {:>5}  ({} joints)",
            a.tree.len(),
            a.tree.joints().count()
        );
        out!(
            "  bones       {:>5}  ({default_bones} default)",
            a.bones.len()
        );
        out!(
            "  muscles     {:>5}  ({default_muscles} default)",
            a.muscles.len()
        );
        out!("  stuffings   {:>5}", a.stuffings.len());
        out!("  ellipsoids  {:>5}", a.ellipsoid_count());
        let ok = |x: f32| if x < 1e-5 { "ok" } else { "TOO LARGE" };
        out!("  muscle sweep, every joint through ±90° about each axis:");
        out!("    volume drift {drift:.2e} ({})", ok(drift));
        out!("    span error   {span:.2e} ({})", ok(span));
        if let Some((skin, st)) = &skin {
            let t = &st.topology;
            let closed = if t.is_closed_manifold() {
                "closed"
            } else {
                "NOT CLOSED"
            };
            out!(
                "  skin        {:>5} vertices, {} triangles, {} edges, euler {} ({closed})",
                skin.len(),
                skin.triangles.len(),
                t.edges.len(),
                t.euler(skin.len(), skin.triangles.len())
            );
            let r = st.resolution;
            out!(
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
            out!(
                "    anchors: closest-point error {:.1e}, {} pushed out, {} left inside",
                st.max_closest_point_error,
                st.pushed_points,
                st.inside_points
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
            to_ron(&BonesFile::from(&a)),
        ),
        (
            target(parts.muscles.as_ref().map(|p| p.path.as_str()), "muscles"),
            to_ron(&MusclesFile::from(&a)),
        ),
    ];
    for (path, text) in files {
        write_atomic(&path, text.as_bytes()).map_err(|e| format!("{}: {e}", path.display()))?;
        out!("wrote {}", path.display());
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
    out!(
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
        out!("named it in {}", file.path);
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
    use bevy_fauna::parts::load::Part;
    use bevy_fauna::skin::{RelaxSettings, SkinState};
    use bevy_fauna::{animation::JointClip, parts::clip::ClipFile};
    use std::time::Instant;

    let spec = args.spec()?;
    let (parts, a, skin) = load_skinned(spec)?;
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
                    bevy_fauna::parts::clip::joint_clip(&part, &a.tree)
                        .map_err(|e| e.to_string())?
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
        sleep: number(args, "sleep", RelaxSettings::default().sleep)?,
        ..Default::default()
    };
    let export = args.value("export-obj").map(PathBuf::from);
    if let Some(dir) = &export {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    let (lo, hi) = bevy_fauna::skin::point_bounds(&skin.rest_positions);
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
        out!(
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
        out!(
            "{}: clip {:?}, {frames} frames, {} vertices, {} iterations{}",
            a.name,
            clip.name,
            skin.len(),
            settings.iterations,
            if settings.collide { ", collision" } else { "" }
        );
        out!("  frame time (median)           {median:.3} ms");
        out!("  max distance to virtual anchor {max_dist:.4} of the diagonal");
        out!("  enclosed volume / rest         {vmin:.3} .. {vmax:.3}");
        out!("  last relaxation residual       {residual:.2e}");
        out!("  NaN                            {nan}");
    }
    if nan > 0 {
        return Err(format!("{nan} non-finite coordinates"));
    }
    Ok(())
}

fn import(args: &Args) -> Result<(), String> {
    use bevy_fauna::gltf::{ImportOptions, import_gltf};
    let model = args.spec()?;
    let out = args
        .value("out")
        .ok_or_else(|| format!("import needs --out DIR\n\n{USAGE}"))?;
    let options = ImportOptions {
        name: args.value("name").map(str::to_string),
        resolution: number(args, "resolution", ImportOptions::default().resolution)?,
        scale: number(args, "scale", 1.0)?,
        ..Default::default()
    };
    let report = import_gltf(Path::new(model), Path::new(out), &options)
        .map_err(|e| format!("{model}: {e}"))?;
    let spec = report
        .files
        .first()
        .map(|p| p.display().to_string())
        .unwrap_or_default();
    // Grow the skin to report how close it comes to the model.
    let (_, _, skin) = load_skinned(&spec)?;
    let topology = bevy_fauna::skin::grow::topology::Topology::of(&skin.triangles);
    let mut source =
        bevy_fauna::gltf::Model::read(Path::new(model)).map_err(|e| format!("{model}: {e}"))?;
    source.scale(options.scale);
    let silhouette = bevy_fauna::gltf::import::silhouette_error(&source, &skin.rest_positions);
    if args.has("json") {
        out!(
            "{}",
            json!({
                "name": report.name,
                "spec": spec,
                "segments": report.segments.len(),
                "dropped": report.dropped,
                "reparented": report.reparented,
                "clips": report.clips,
                "stuffings": report.stuffings,
                "vertices": skin.len(),
                "closed": topology.is_closed_manifold(),
                "euler": topology.euler(skin.len(), skin.triangles.len()),
                "silhouette_error": silhouette,
            })
        );
    } else {
        out!(
            "{}: {} segments, {} stuffings, {} clips",
            report.name,
            report.segments.len(),
            report.stuffings,
            report.clips.len()
        );
        out!("  dropped (no skin weight): {}", report.dropped.join(", "));
        for (j, p) in &report.reparented {
            out!("  re-parented {j} to {p}");
        }
        out!("  clips: {}", report.clips.join(", "));
        out!(
            "  skin: {} vertices, euler {}, mean distance from the model's vertices {:.4} of the diagonal",
            skin.len(),
            topology.euler(skin.len(), skin.triangles.len()),
            silhouette
        );
        out!("  wrote {spec} and its part files");
    }
    Ok(())
}

fn export(args: &Args) -> Result<(), String> {
    use bevy_fauna::gltf::export::{ExportOptions, export_glb};
    use bevy_fauna::skin::RelaxSettings;
    let spec = args.spec()?;
    let (parts, a, skin) = load_skinned(spec)?;
    let name = args
        .value("clip")
        .ok_or_else(|| format!("export needs --clip NAME\n\n{USAGE}"))?;
    let clips = parts.joint_clips(&a).map_err(|e| e.to_string())?;
    let clip = clips.iter().find(|c| c.name == name).ok_or_else(|| {
        let names: Vec<&str> = clips.iter().map(|c| c.name.as_str()).collect();
        format!("{spec}: no clip {name:?} (it has {})", names.join(", "))
    })?;
    let (glb, obj) = (args.value("gltf"), args.value("obj-dir"));
    if glb.is_none() && obj.is_none() {
        return Err(format!(
            "export needs --gltf OUT.glb or --obj-dir DIR\n\n{USAGE}"
        ));
    }
    let options = ExportOptions {
        fps: number(args, "fps", 30.0)?,
        relax: RelaxSettings {
            iterations: number(args, "iterations", RelaxSettings::default().iterations)?,
            ..Default::default()
        },
    };
    let coat = parts.skin.as_ref().and_then(|s| s.value.coat.clone());
    let (bytes, baked) =
        export_glb(&a, &skin, coat.as_ref(), clip, &options).map_err(|e| format!("{spec}: {e}"))?;
    if let Some(out) = glb {
        write_atomic(Path::new(out), &bytes).map_err(|e| format!("{out}: {e}"))?;
        out!(
            "{out}: {} frames at {:.2} fps, {} vertices",
            baked.frames(),
            baked.fps,
            baked.vertices
        );
    }
    if let Some(dir) = obj {
        std::fs::create_dir_all(dir).map_err(|e| format!("{dir}: {e}"))?;
        for f in 0..baked.frames() {
            let (p, n) = baked.frame(f);
            let path = Path::new(dir).join(format!("{}_{f:05}.obj", a.name));
            write_obj(&path, p, n, &skin.triangles)
                .map_err(|e| format!("{}: {e}", path.display()))?;
        }
        out!("{dir}: {} OBJ files", baked.frames());
    }
    Ok(())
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

fn soak(args: &Args) -> Result<(), String> {
    use bevy::math::{EulerRot, Quat};
    use bevy_fauna::anatomy::AnatomyState;
    use bevy_fauna::skin::{RelaxSettings, SkinState};
    use std::time::Instant;

    let mut specs: Vec<String> = args.positional.iter().map(|s| s.to_string()).collect();
    if specs.is_empty() {
        let root = Path::new("assets/animals");
        let dirs = std::fs::read_dir(root).map_err(|e| {
            format!(
                "{}: {e} (give spec files, or run from the repository)",
                root.display()
            )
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
    let total: usize = number(args, "frames", 1_000_000)?;
    let mut rng: u64 = number(args, "seed", 0x5EED_F00Du64)?.max(1);
    let mut random = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 11) as f32 / (1u64 << 53) as f32
    };
    let settings = RelaxSettings {
        collide: args.has("collide"),
        ..Default::default()
    };
    struct Run {
        name: String,
        anatomy: Anatomy,
        skin: bevy_fauna::skin::Skin,
        sim: SkinState,
        state: AnatomyState,
        diagonal: f32,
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
            skin,
            sim,
            diagonal: (hi - lo).length().max(1e-9),
        });
    }
    if runs.is_empty() {
        return Err("no animals to soak".into());
    }
    let (rss_start, _) = memory_kib();
    let start = Instant::now();
    let per_animal = total.div_ceil(runs.len());
    let mut frames = 0usize;
    let mut report = Vec::new();
    for run in &mut runs {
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
            let nan = run.sim.nan_count();
            if nan > 0 {
                return Err(format!(
                    "{}: {nan} non-finite coordinates at frame {f}",
                    run.name
                ));
            }
            frames += 1;
        }
        let d = run.sim.max_distance_to_virtual_anchor() / run.diagonal;
        report.push(json!({"animal": run.name, "vertices": run.skin.len(), "max_dist_to_virtual_anchor": d}));
    }
    let seconds = start.elapsed().as_secs_f64();
    let (rss_end, rss_peak) = memory_kib();
    if args.has("json") {
        out!(
            "{}",
            json!({
                "frames": frames,
                "seconds": seconds,
                "nan_count": 0,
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
