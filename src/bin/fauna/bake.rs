//! `fauna bake`: grows the skin and writes it beside the skin file, naming
//! it there so the skin loads without growing.

use crate::CliError;
use crate::load;
use bevy_fauna::parts::save::write_atomic;
use bevy_fauna::skin::bake::encode;
use std::path::Path;

/// Grows the skin and writes it beside the skin file (`<name>.skin.bin`),
/// naming it in the skin file.
#[derive(clap::Args)]
pub struct Args {
    /// The animal's spec file.
    #[arg(value_name = "SPEC.animal.ron")]
    pub spec: String,
}

/// Runs the command.
pub fn run(args: &Args) -> crate::Result<()> {
    let spec = args.spec.as_str();
    let (parts, a) = load(spec)?;
    if parts.spec.value.model.is_some() {
        return Err(CliError::Input(format!(
            "{spec}: the skin is the model's own mesh: nothing to grow or bake"
        )));
    }
    if crate::model_spec_text(spec).is_some() {
        return Err(CliError::Input(format!(
            "{spec}: a spec naming a model is imported whenever it loads: bake the part files `fauna import --skin grown` writes"
        )));
    }
    let Some(file) = &parts.skin else {
        return Err(CliError::Input(format!(
            "{spec}: the spec names no skin file (add `skin: \"{}.skin.ron\"`)",
            a.name
        )));
    };
    let progress = crate::progress::spinner(&format!("growing the skin of {spec}"));
    let grown = file.value.grow(&a, file, parts.fit_target.as_ref());
    progress.finish_and_clear();
    let (skin, stats) = grown?;
    let rel = file
        .value
        .baked
        .clone()
        .unwrap_or_else(|| format!("{}.skin.bin", a.name));
    let bin = bevy_fauna::parts::load::resolve(&file.path, &rel);
    let bytes = encode(&skin, file.value.input_hash(&a));
    write_atomic(Path::new(&bin), &bytes).map_err(CliError::io(&bin))?;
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
            None => return Err(CliError::Input(format!("{}: not a RON struct", file.path))),
        }
        let check: Result<bevy_fauna::parts::SkinFile, _> =
            bevy_fauna::parts::parse(&file.path, &text);
        if !matches!(check, Ok(f) if f.baked.as_deref() == Some(rel.as_str())) {
            return Err(CliError::Input(format!(
                "{}: could not add `baked: \"{rel}\"` automatically; add it by hand",
                file.path
            )));
        }
        write_atomic(Path::new(&file.path), text.as_bytes()).map_err(CliError::io(&file.path))?;
        out!("named it in {}", file.path);
    }
    Ok(())
}
