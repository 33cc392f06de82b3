//! `fauna export`: the relaxed skin over a clip, baked into a glTF binary
//! and/or OBJ files.

use crate::CliError;
use crate::{load_skinned, write_obj};
use bevy_fauna::parts::save::write_atomic;
use std::path::Path;

/// Bakes the relaxed skin over a clip into a glTF binary (one morph target
/// per frame, played by a weights animation) and/or OBJ files.
#[derive(clap::Args)]
pub struct Args {
    /// The animal's spec file.
    #[arg(value_name = "SPEC.animal.ron")]
    pub spec: String,
    /// The clip to bake.
    #[arg(long, value_name = "NAME")]
    pub clip: String,
    /// Write a glTF binary.
    #[arg(long, value_name = "OUT.glb")]
    pub gltf: Option<String>,
    /// Write one OBJ per frame into DIR.
    #[arg(long, value_name = "DIR")]
    pub obj_dir: Option<String>,
    /// Frames per second of the bake.
    #[arg(long, value_name = "F", default_value_t = 30.0)]
    pub fps: f32,
    /// How the skin relaxes.
    #[command(flatten)]
    pub relax: crate::flags::Relax,
}

/// Runs the command.
pub fn run(args: &Args) -> crate::Result<()> {
    use bevy_fauna::gltf::export::{ExportOptions, export_glb};
    let spec = args.spec.as_str();
    let (parts, a, skin) = load_skinned(spec)?;
    let name = args.clip.as_str();
    let clips = parts.joint_clips(&a)?;
    let clip = clips.iter().find(|c| c.name == name).ok_or_else(|| {
        let names: Vec<&str> = clips.iter().map(|c| c.name.as_str()).collect();
        CliError::Input(format!(
            "{spec}: no clip {name:?} (it has {})",
            names.join(", ")
        ))
    })?;
    let (glb, obj) = (args.gltf.as_deref(), args.obj_dir.as_deref());
    if glb.is_none() && obj.is_none() {
        return Err(CliError::Usage(
            "export needs --gltf OUT.glb or --obj-dir DIR".into(),
        ));
    }
    let options = ExportOptions {
        fps: args.fps,
        relax: args.relax.settings(),
    };
    let coat = parts.skin.as_ref().and_then(|s| s.value.coat.clone());
    let progress = crate::progress::spinner(&format!("baking {name}"));
    let exported = export_glb(&a, &skin, coat.as_ref(), clip, &options);
    progress.finish_and_clear();
    let (bytes, baked) = exported.map_err(CliError::model(spec))?;
    if let Some(out) = glb {
        write_atomic(Path::new(out), &bytes).map_err(CliError::io(out))?;
        out!(
            "{out}: {} frames at {:.2} fps, {} vertices",
            baked.frames(),
            baked.fps,
            baked.vertices
        );
    }
    if let Some(dir) = obj {
        std::fs::create_dir_all(dir).map_err(CliError::io(dir))?;
        let progress = crate::progress::bar(baked.frames() as u64, "writing OBJ files");
        for f in 0..baked.frames() {
            progress.inc(1);
            let (p, n) = baked.frame(f);
            let path = Path::new(dir).join(format!("{}_{f:05}.obj", a.name));
            write_obj(&path, p, n, &skin.triangles).map_err(CliError::io(path.display()))?;
        }
        progress.finish_and_clear();
        out!("{dir}: {} OBJ files", baked.frames());
    }
    Ok(())
}
