//! `fauna compare`: the skin against linear-blend and dual-quaternion
//! skinning on the same mesh and the same clip, in one run.

use crate::CliError;
use crate::load_animal;
use bevy_fauna::animation::JointClip;
use bevy_fauna::skin::blend::BlendSkinning;
use bevy_fauna::skin::compare::{BySkinning, CompareRun, compare};
use serde_json::json;
use std::path::Path;

/// Runs a clip through the skin and through linear-blend (LBS) and
/// dual-quaternion (DQS) skinning of the same points: volume, the most
/// bent joints, the surface's creasing, deviation, NaN and frame cost of
/// each. A glTF model
/// is imported and its own mesh bound as the skin, with its own weights for
/// LBS (likewise a spec naming a model); a grown skin gets LBS weights from
/// the four nearest segments.
#[derive(clap::Args)]
pub struct Args {
    /// The animal's spec file, or a rigged glTF model (.gltf, .glb).
    #[arg(value_name = "SPEC.animal.ron|MODEL")]
    pub spec: String,
    /// The clip (default: the animal's first; a sweep when it has none).
    #[arg(long, value_name = "NAME")]
    pub clip: Option<String>,
    /// Frames to run at 60 per second (default: the clip's length).
    #[arg(long, value_name = "N")]
    pub frames: Option<usize>,
    /// How a glTF model is read (a spec says its own).
    #[command(flatten)]
    pub model: crate::flags::Model,
    /// Also measure the joint at this segment's origin (besides the clip's
    /// four most bent), whatever its bend.
    #[arg(long, value_name = "SEGMENT")]
    pub joint: Option<String>,
    /// Instead of a clip: bend the `--joint` this many degrees about its X
    /// axis over a second, then hold it.
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub bend: Option<f32>,
    /// How the skin relaxes.
    #[command(flatten)]
    pub relax: crate::flags::Relax,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Runs the command.
pub fn run(args: &Args) -> crate::Result<()> {
    let spec = args.spec.as_str();
    let is_model = [".glb", ".gltf"]
        .iter()
        .any(|e| spec.to_ascii_lowercase().ends_with(e));
    let (anatomy, skin, lbs, clips, kind, model) = if is_model {
        use bevy_fauna::gltf::{ImportOptions, Model, bind::bind_model};
        args.model.check()?;
        let scale = args.model.scale;
        let mut model = Model::read(Path::new(spec)).map_err(CliError::model(spec))?;
        model.scale(scale);
        let name = Path::new(spec)
            .file_stem()
            .map_or("model".into(), |s| s.to_string_lossy().to_lowercase());
        let subdivision = args.model.subdivision;
        let b = bind_model(
            &model,
            &name,
            &ImportOptions {
                scale,
                ..Default::default()
            },
            subdivision,
        )
        .map_err(CliError::model(spec))?;
        let lbs = BlendSkinning::new(
            &b.anatomy,
            &b.bound.skin.rest_positions,
            &b.bound.point_weights,
        );
        (b.anatomy, b.bound.skin, lbs, b.clips, "model", Some(model))
    } else {
        let l = load_animal(spec)?;
        let clips = l.parts.joint_clips(&l.anatomy)?;
        let (lbs, kind) = match &l.weights {
            Some(w) => (
                BlendSkinning::new(&l.anatomy, &l.skin.rest_positions, w),
                "model",
            ),
            None => (
                BlendSkinning::nearest_segments(&l.anatomy, &l.skin.rest_positions),
                "grown",
            ),
        };
        (l.anatomy, l.skin, lbs, clips, kind, l.model)
    };
    let joint = match &args.joint {
        Some(name) => Some(anatomy.tree.find(name).ok_or_else(|| {
            CliError::Input(format!(
                "{spec}: no segment {name:?} (--joint names a segment)"
            ))
        })?),
        None => None,
    };
    let bend = args.bend;
    let clip = match (&args.clip, bend) {
        (Some(_), Some(_)) => {
            return Err(CliError::Usage(
                "--clip and --bend exclude each other".into(),
            ));
        }
        (None, Some(degrees)) => JointClip::bend(
            joint.ok_or_else(|| CliError::Usage("--bend needs --joint".into()))?,
            degrees,
        ),
        (clip, None) => match clip {
            Some(name) => clips
                .iter()
                .find(|c| &c.name == name)
                .cloned()
                .ok_or_else(|| {
                    let names: Vec<&str> = clips.iter().map(|c| c.name.as_str()).collect();
                    CliError::Input(format!(
                        "{spec}: no clip {name:?} (it has {})",
                        names.join(", ")
                    ))
                })?,
            None if clips.is_empty() && kind == "model" => {
                return Err(CliError::Input(format!(
                    "{spec}: the model has no animation to compare on (bend a joint instead: --joint SEGMENT --bend DEGREES)"
                )));
            }
            None => clips
                .first()
                .cloned()
                .unwrap_or_else(|| JointClip::sweep(&anatomy, 60.0, 0.5)),
        },
    };
    let fps = 60.0;
    let frames = args
        .frames
        .unwrap_or(((clip.duration * fps).round() as usize).max(1));
    let settings = args.relax.settings();
    // Where the model's own animation of the clip puts the points riding
    // one joint (a model's own mesh only).
    let authored = model.as_ref().and_then(|m| {
        bevy_fauna::gltf::bind::authored(m, &clip.name, &anatomy, &skin, &lbs.weights)
    });
    let c = compare(
        &anatomy,
        &skin,
        &lbs,
        &CompareRun {
            clip: &clip,
            frames,
            fps,
            settings: &settings,
            joint,
            authored: authored.as_ref(),
        },
    );
    let each = |b: BySkinning<f32>| json!({"lbs": b.lbs, "dqs": b.dqs, "fauna": b.fauna});
    let name = |s: bevy_fauna::anatomy::SegmentId| anatomy.tree.get(s).name.clone();
    if args.json {
        let joints: Vec<_> = c
            .joints
            .iter()
            .map(|j| {
                json!({
                    "joint": name(j.segment),
                    "bend_deg": j.bend_deg,
                    "points": j.points,
                    "collapse_p5": each(j.collapse_p5),
                    "bulge_p95": each(j.bulge_p95),
                })
            })
            .collect();
        out!(
            "{}",
            json!({
                "animal": anatomy.name,
                "skin": kind,
                "clip": clip.name,
                "frames": c.frames,
                "vertices": c.vertices,
                "iterations": settings.iterations,
                "sweep_order": format!("{:?}", settings.order),
                "tissue_floor": settings.tissue_floor,
                "contact": settings.contact,
                "mush": settings.mush,
                "lbs_volume_ratio_min": c.volume_ratio.lbs.0,
                "lbs_volume_ratio_max": c.volume_ratio.lbs.1,
                "dqs_volume_ratio_min": c.volume_ratio.dqs.0,
                "dqs_volume_ratio_max": c.volume_ratio.dqs.1,
                "fauna_volume_ratio_min": c.volume_ratio.fauna.0,
                "fauna_volume_ratio_max": c.volume_ratio.fauna.1,
                "joints": joints,
                "surface_change_p95_deg": each(c.surface_change_deg.map(|s| s.0)),
                "surface_change_p99_deg": each(c.surface_change_deg.map(|s| s.1)),
                "pose_deviation": c.pose_deviation.map(|d| d.fauna),
                "pose_deviation_by": c.pose_deviation.map(each),
                "crossings_max": {
                    "lbs": c.crossings_max.lbs,
                    "dqs": c.crossings_max.dqs,
                    "fauna": c.crossings_max.fauna,
                },
                "crossings_at": c.crossings_at.iter().take(8).map(|(a, b, n)| json!({"segments": [a, b], "pairs": n})).collect::<Vec<_>>(),
                "deviation_mean": c.deviation.0,
                "deviation_max": c.deviation.1,
                "nan_count": c.nan_count,
                "lbs_frame_ms": c.frame_ms.lbs,
                "dqs_frame_ms": c.frame_ms.dqs,
                "fauna_frame_ms": c.frame_ms.fauna,
                "anatomy_frame_ms": c.anatomy_frame_ms,
            })
        );
    } else {
        out!(
            "{} ({kind} skin, {} points): clip {:?}, {} frames, {} iterations",
            anatomy.name,
            c.vertices,
            clip.name,
            c.frames,
            settings.iterations
        );
        let v = c.volume_ratio;
        out!(
            "  volume / rest     LBS {:.3} .. {:.3}   DQS {:.3} .. {:.3}   fauna {:.3} .. {:.3}",
            v.lbs.0,
            v.lbs.1,
            v.dqs.0,
            v.dqs.1,
            v.fauna.0,
            v.fauna.1
        );
        out!("  joints            collapse p5 (LBS / DQS / fauna), bulge p95 (the same)");
        for j in &c.joints {
            let (k, b) = (j.collapse_p5, j.bulge_p95);
            out!(
                "    {:<16} {:>5.1}° {:>5} points   {:.3} / {:.3} / {:.3}   {:.3} / {:.3} / {:.3}",
                name(j.segment),
                j.bend_deg,
                j.points,
                k.lbs,
                k.dqs,
                k.fauna,
                b.lbs,
                b.dqs,
                b.fauna
            );
        }
        let s = c.surface_change_deg;
        out!(
            "  creasing p95/p99  LBS {:.1}° / {:.1}°   DQS {:.1}° / {:.1}°   fauna {:.1}° / {:.1}°",
            s.lbs.0,
            s.lbs.1,
            s.dqs.0,
            s.dqs.1,
            s.fauna.0,
            s.fauna.1
        );
        if let Some(d) = c.pose_deviation {
            out!(
                "  pose deviation    LBS {:.4}   DQS {:.4}   fauna {:.4} of the diagonal (median, points on one joint, from the model's own animation)",
                d.lbs,
                d.dqs,
                d.fauna
            );
        }
        let x = c.crossings_max;
        out!(
            "  crossing pairs    LBS {}   DQS {}   fauna {} (most on a frame)",
            x.lbs,
            x.dqs,
            x.fauna
        );
        out!(
            "  fauna from LBS    mean {:.4}, max {:.4} of the diagonal",
            c.deviation.0,
            c.deviation.1
        );
        let ms = c.frame_ms;
        out!(
            "  frame (median)    LBS {:.3} ms, DQS {:.3} ms, fauna {:.3} ms ({:.1}x LBS); anatomy {:.3} ms",
            ms.lbs,
            ms.dqs,
            ms.fauna,
            ms.fauna / ms.lbs.max(1e-9),
            c.anatomy_frame_ms
        );
        out!("  NaN               {}", c.nan_count);
    }
    if c.nan_count > 0 {
        return Err(CliError::Failed(format!(
            "{} non-finite coordinates",
            c.nan_count
        )));
    }
    Ok(())
}
