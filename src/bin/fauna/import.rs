//! `fauna import`: an animal made from a rigged glTF model.

use crate::CliError;
use crate::load_skinned;
use serde_json::json;
use std::path::Path;

/// Makes an animal from a rigged glTF model: segments from its weighted
/// joints, default bones and muscles, stuffing fitted to its mesh, and its
/// clips; writes the spec and part files into DIR.
#[derive(clap::Args)]
pub struct Args {
    /// The model (.gltf or .glb).
    #[arg(value_name = "MODEL")]
    pub spec: String,
    /// Where to write the animal's files.
    #[arg(long, value_name = "DIR")]
    pub out: String,
    /// The animal's name (default: the model's file name).
    #[arg(long)]
    pub name: Option<String>,
    /// Skin resolution (cells along the longest side).
    #[arg(long, value_name = "N")]
    pub resolution: Option<u32>,
    /// How the model is read.
    #[command(flatten)]
    pub model: crate::flags::Model,
    /// Which skin the animal wears: `model` (the model's own mesh, named
    /// by the spec; the default) or `grown` (grown over the anatomy).
    #[arg(long, value_name = "model|grown", default_value = "model")]
    pub skin: String,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Runs the command.
pub fn run(args: &Args) -> crate::Result<()> {
    use bevy_fauna::gltf::{ImportOptions, import_gltf};
    let model = args.spec.as_str();
    let out = args.out.as_str();
    let options = ImportOptions {
        name: args.name.as_deref().map(str::to_string),
        resolution: args
            .resolution
            .unwrap_or(ImportOptions::default().resolution),
        scale: args.model.scale,
        skin: match args.skin.as_str() {
            "model" => bevy_fauna::parts::SkinSource::Model,
            "grown" => bevy_fauna::parts::SkinSource::Grown,
            other => {
                return Err(CliError::Usage(format!(
                    "--skin takes model or grown, got {other:?}"
                )));
            }
        },
        subdivision: args.model.subdivision,
        ..Default::default()
    };
    args.model.check()?;
    let progress = crate::progress::spinner(&format!("importing {model}"));
    let report =
        import_gltf(Path::new(model), Path::new(out), &options).map_err(CliError::model(model))?;
    let spec = report
        .files
        .first()
        .map(|p| p.display().to_string())
        .unwrap_or_default();
    // Load the skin as the spec makes it (grown, or the model's mesh
    // bound) to report how close it comes to the model.
    progress.set_message(match options.skin {
        bevy_fauna::parts::SkinSource::Model => "binding the model's mesh",
        bevy_fauna::parts::SkinSource::Grown => "growing the skin",
    });
    let (_, _, skin) = load_skinned(&spec)?;
    progress.finish_and_clear();
    let topology = bevy_fauna::skin::topology::Topology::of(&skin.triangles);
    let mut source =
        bevy_fauna::gltf::Model::read(Path::new(model)).map_err(CliError::model(model))?;
    source.scale(options.scale);
    let (lo, hi) = bevy_fauna::skin::point_bounds(&source.positions);
    let span = (hi - lo).max_element();
    let warning = bevy_fauna::gltf::likely_unit(span).map(|unit| {
        format!(
            "{model}: the model spans {span:.0} units after scale {}: it is probably in {unit}; pass --scale to convert to metres",
            options.scale
        )
    });
    if let Some(w) = &warning {
        eprintln!("fauna: warning: {w}");
    }
    let silhouette = bevy_fauna::gltf::silhouette_error(
        &source.positions,
        &skin.rest_positions,
        &skin.triangles,
    );
    let (tissue_median, tissue_p95) = skin.tissue_distance();
    if args.json {
        out!(
            "{}",
            json!({
                "name": report.name,
                "spec": spec,
                "skin": args.skin,
                "segments": report.segments.len(),
                "dropped": report.dropped,
                "reparented": report.reparented,
                "clips": report.clips,
                "stuffings": report.stuffings,
                "vertices": skin.len(),
                "closed": topology.is_closed_manifold(),
                "euler": topology.euler(skin.len(), skin.triangles.len()),
                "silhouette_error": silhouette,
                // The name the grown-skin issue measures it by.
                "mean_model_distance": silhouette,
                // How far the skin rests from its tissue (anchor lengths
                // over the diagonal).
                "tissue_distance_median": tissue_median,
                "tissue_distance_p95": tissue_p95,
                "warning": warning,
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
        out!(
            "  tissue: the skin rests {tissue_median:.4} (median) and {tissue_p95:.4} (p95) of the diagonal from it"
        );
        out!("  wrote {spec} and its part files");
    }
    Ok(())
}
