//! `fauna explicit`: the bones and muscles files with every default baked in
//! as an explicit entry.

use crate::CliError;
use crate::load;
use bevy_fauna::parts::{BonesFile, MusclesFile, save::write_atomic, to_ron};
use std::path::{Path, PathBuf};

/// Writes the bones and muscles with every default as an explicit entry.
#[derive(clap::Args)]
pub struct Args {
    /// The animal's spec file.
    #[arg(value_name = "SPEC.animal.ron")]
    pub spec: String,
    /// Write into DIR (default: over the files the spec names).
    #[arg(long, value_name = "DIR")]
    pub out: Option<String>,
}

/// Runs the command.
pub fn run(args: &Args) -> crate::Result<()> {
    let spec = args.spec.as_str();
    let (parts, a) = load(spec)?;
    let target = |named: Option<&str>, suffix: &str| -> PathBuf {
        match args.out.as_deref() {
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
        write_atomic(&path, text.as_bytes()).map_err(CliError::io(path.display()))?;
        out!("wrote {}", path.display());
    }
    Ok(())
}
