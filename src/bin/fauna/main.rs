//! `fauna`: inspect, bake, animate, soak, import and export bevy_fauna
//! animals from the command line. Build with `--features cli`; one file per
//! subcommand, `fauna <command> --help` for each.

// The inspect report is one `json!` literal deeper than the default 128.
#![recursion_limit = "256"]

#[macro_use]
mod out;

mod animate;
mod bake;
mod compare;
mod error;
mod explicit;
mod export;
mod flags;
mod herd;
mod import;
mod inspect;
mod progress;
mod soak;

use bevy_fauna::anatomy::Anatomy;
use bevy_fauna::parts::load::AnimalParts;
use bevy_fauna::parts::save::write_atomic;
use bevy_fauna::skin::Skin;
use bevy_fauna::skin::blend::SegmentWeights;
use clap::{Parser, Subcommand};
pub(crate) use error::{CliError, Result};
use std::path::Path;
use std::process::ExitCode;

/// Inspect, bake, animate, soak, import and export bevy_fauna animals.
#[derive(Parser)]
#[command(name = "fauna", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// No progress on stderr (it is drawn only when stderr is a terminal,
    /// never on stdout).
    #[arg(long, global = true)]
    quiet: bool,
}

#[derive(Subcommand)]
enum Command {
    /// Counts, checks and the muscle sweep; --json prints one JSON object.
    Inspect(inspect::Args),
    /// Grows the skin and writes it beside the skin file, naming it there.
    Bake(bake::Args),
    /// Runs the motion headless and reports on the skin.
    Animate(animate::Args),
    /// Random poses over every animal, checked every frame for NaN.
    Soak(soak::Args),
    /// The skin against linear-blend skinning, same mesh, same clip.
    Compare(compare::Args),
    /// Makes an animal from a rigged glTF model.
    Import(import::Args),
    /// Bakes the relaxed skin over a clip into glTF and/or OBJ files.
    Export(export::Args),
    /// Writes the bones and muscles with every default as an explicit entry.
    Explicit(explicit::Args),
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        // Help and version print and succeed; usage errors name the flag.
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    progress::set_quiet(cli.quiet);
    let result = match &cli.command {
        Command::Inspect(a) => inspect::run(a),
        Command::Bake(a) => bake::run(a),
        Command::Animate(a) => animate::run(a),
        Command::Soak(a) => soak::run(a),
        Command::Compare(a) => compare::run(a),
        Command::Import(a) => import::run(a),
        Command::Export(a) => export::run(a),
        Command::Explicit(a) => explicit::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fauna: {e}");
            e.exit_code()
        }
    }
}

/// The parts and anatomy of the animal at `spec` (a part-file spec, or one
/// naming a model).
pub(crate) fn load(spec: &str) -> crate::Result<(AnimalParts, Anatomy)> {
    if let Some(text) = model_spec_text(spec) {
        let loaded = load_model_spec(spec, text)?;
        return Ok((loaded.parts, loaded.anatomy));
    }
    let mut parts = AnimalParts::load(spec)?;
    bevy_fauna::gltf::read_fit_target(&mut parts)?;
    let anatomy = Anatomy::try_from(&parts)?;
    Ok((parts, anatomy))
}

/// An animal with its skin, as the asset loader would make it.
pub(crate) struct Loaded {
    pub parts: AnimalParts,
    pub anatomy: Anatomy,
    pub skin: Skin,
    /// A model's own skin weights per skin point (its own mesh as the
    /// skin); `None` for a grown skin.
    pub weights: Option<Vec<SegmentWeights>>,
    /// The model whose mesh is the skin (scaled to metres), for what reads
    /// its own animation; `None` for a grown skin.
    pub model: Option<bevy_fauna::gltf::Model>,
}

/// The text of `spec` when it is a spec naming a model.
fn model_spec_text(spec: &str) -> Option<String> {
    let text = std::fs::read_to_string(spec).ok()?;
    bevy_fauna::parts::ModelSpecFile::is_model_spec(&text).then_some(text)
}

/// A spec naming a model: the model read beside it, imported, and its mesh
/// bound as the skin (or a skin grown, with `skin: Grown`).
fn load_model_spec(spec: &str, text: String) -> crate::Result<Loaded> {
    use bevy_fauna::gltf::{Model, bind::bind_spec};
    use bevy_fauna::parts::{ModelSpecFile, SkinSource, load::Part, load::resolve};
    let part: Part<ModelSpecFile> = Part::parse(spec, text)?;
    bevy_fauna::parts::check_model_numbers_in(&part, part.value.scale, part.value.subdivision)?;
    let path = resolve(spec, &part.value.model);
    let model = Model::read(Path::new(&path)).map_err(CliError::model(&path))?;
    let (model, b, warning) = bind_spec(&part.value, model).map_err(CliError::model(&path))?;
    if let Some(w) = warning {
        eprintln!("fauna: warning: {spec}: {w}");
    }
    match part.value.skin {
        SkinSource::Model => Ok(Loaded {
            parts: b.parts,
            anatomy: b.anatomy,
            skin: b.bound.skin,
            weights: Some(b.bound.point_weights),
            model: Some(model),
        }),
        SkinSource::Grown => {
            let (skin, _) = bevy_fauna::parts::convert::load_or_grow(&b.anatomy, &b.parts)?
                .ok_or_else(|| CliError::Input(format!("{spec}: the import names no skin file")))?;
            Ok(Loaded {
                parts: b.parts,
                anatomy: b.anatomy,
                skin,
                weights: None,
                model: None,
            })
        }
    }
}

/// The animal at `spec` and its skin (baked, grown, or a model's own mesh).
pub(crate) fn load_animal(spec: &str) -> crate::Result<Loaded> {
    if let Some(text) = model_spec_text(spec) {
        return load_model_spec(spec, text);
    }
    let (parts, anatomy) = load(spec)?;
    if let Some(m) = parts.spec.value.model.clone() {
        // Part files whose skin is a model's own mesh.
        use bevy_fauna::gltf::{Model, bind::bind_parts};
        use bevy_fauna::parts::load::resolve;
        bevy_fauna::parts::check_model_numbers_in(&parts.spec, m.scale, m.subdivision)?;
        let path = resolve(spec, &m.path);
        let mut model = Model::read(Path::new(&path)).map_err(CliError::model(&path))?;
        model.scale(m.scale);
        let bound =
            bind_parts(&model, &parts, &anatomy, m.subdivision).map_err(CliError::model(&path))?;
        return Ok(Loaded {
            parts,
            anatomy,
            skin: bound.skin,
            weights: Some(bound.point_weights),
            model: Some(model),
        });
    }
    let (skin, _) = bevy_fauna::parts::convert::load_or_grow(&anatomy, &parts)?
        .ok_or_else(|| CliError::Input(format!("{spec}: the spec names no skin file")))?;
    Ok(Loaded {
        parts,
        anatomy,
        skin,
        weights: None,
        model: None,
    })
}

/// [`load_animal`] without the weights.
pub(crate) fn load_skinned(spec: &str) -> crate::Result<(AnimalParts, Anatomy, Skin)> {
    let l = load_animal(spec)?;
    Ok((l.parts, l.anatomy, l.skin))
}

/// One OBJ file: positions, normals and triangles.
pub(crate) fn write_obj(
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

#[cfg(test)]
mod tests {
    /// Clap's own checks of the definition (duplicate flags, bad defaults).
    #[test]
    fn the_command_line_is_well_formed() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }
}
