//! A rigged glTF model made into an animal: segment tree from the skin's
//! joints, default bones and muscles, stuffing fitted to the model's own
//! mesh, a skin grown over that anatomy, and the model's clips as keyframe
//! clips on the segments.
//!
//! Which joints become segments: a joint that carries skin weight. Joints
//! with none (armature roots, IK targets, pole targets) are dropped; a
//! weighted joint whose node ancestors are all dropped (a paw hanging off an
//! IK controller under the armature) is re-parented to the weighted joint
//! it shares the most skin with: the vertices skinned to both, then mesh
//! edges between their vertices, then, failing both, the nearest joint.
//! Clips are sampled from the full node hierarchy (so motion that reaches a
//! joint through a dropped controller is kept) and re-expressed as joint
//! rotations of the new tree. The skeleton's translations (root motion,
//! stretching bones) are not kept: segments only rotate at their joints.
//!
//! The phases, in order, one module each: `joints` (kept, re-parented,
//! ordered), `tree` (rest geometry, tree and geometry files), `stuffing`
//! (fitted per segment), `clips` (re-expressed), `coat` (from the material
//! colours); [`import`] then writes the part files' text.

mod clips;
mod coat;
mod joints;
mod stuffing;
mod tree;

#[cfg(test)]
mod tests;

use super::GltfError;
use super::model::Model;
use crate::parts::{
    BonesFile, Defaults, MusclesFile, SkinFile, SpecFile, StuffingFile, V3, save::write_atomic,
    to_ron,
};
use crate::skin::SkinParams;
use crate::skin::grow::fit::Surface;
use bevy::math::{EulerRot, Quat, Vec3};
use std::path::{Path, PathBuf};

/// How to import.
#[derive(Clone, Debug)]
pub struct ImportOptions {
    /// The animal's name (default: the file's stem, lowercased).
    pub name: Option<String>,
    /// Skin resolution (cells along the longest side).
    pub resolution: u32,
    /// Keyframes per second when sampling the model's clips.
    pub fps: f32,
    /// At most this many stuffing ellipsoids per segment (long segments get
    /// several along their length).
    pub max_stuffing_per_segment: usize,
    /// Uniform scale applied to the model first (its units to metres).
    pub scale: f32,
    /// Which skin the written animal wears: a skin grown over the imported
    /// anatomy, or the model's own mesh (the spec then names the model).
    pub skin: crate::parts::SkinSource,
    /// Levels of smooth subdivision of the model's own mesh (with
    /// `skin: Model`).
    pub subdivision: u32,
}

impl Default for ImportOptions {
    fn default() -> Self {
        Self {
            name: None,
            resolution: 64,
            fps: 30.0,
            max_stuffing_per_segment: 3,
            scale: 1.0,
            skin: crate::parts::SkinSource::Grown,
            subdivision: crate::parts::DEFAULT_SUBDIVISION,
        }
    }
}

/// What an import made.
#[derive(Clone, Debug, Default)]
pub struct ImportReport {
    /// The animal's name.
    pub name: String,
    /// Segments (weighted joints), in tree order.
    pub segments: Vec<String>,
    /// Joints dropped for carrying no skin weight.
    pub dropped: Vec<String>,
    /// Weighted joints whose ancestors were all dropped, and the segment
    /// each was re-parented to.
    pub reparented: Vec<(String, String)>,
    /// Clip names.
    pub clips: Vec<String>,
    /// Stuffing ellipsoids fitted.
    pub stuffings: usize,
    /// Every file written (the spec first).
    pub files: Vec<PathBuf>,
}

/// The part files of an imported animal, as (file name, RON text).
#[derive(Clone, Debug)]
pub struct ImportedAnimal {
    /// The report.
    pub report: ImportReport,
    /// File name → contents; the spec is `<name>.animal.ron`.
    pub files: Vec<(String, String)>,
    /// The spec, as written first in `files`.
    pub spec: SpecFile,
    /// The skin file, as written in `files`.
    pub skin: SkinFile,
}

/// A joint total weight below this is none (a few stray weights).
const MIN_TOTAL_WEIGHT: f32 = 0.5;

fn v3(v: Vec3) -> V3 {
    let r = |x: f32| (x as f64 * 1e5).round() as f32 / 1e5;
    (r(v.x), r(v.y), r(v.z))
}

fn degrees(q: Quat) -> Vec3 {
    let (x, y, z) = q.to_euler(EulerRot::XYZ);
    Vec3::new(x, y, z) * (180.0 / std::f32::consts::PI)
}

fn file_stem(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect();
    let s = s.trim_matches('_').to_string();
    if s.is_empty() { "clip".into() } else { s }
}

/// Imports `model` as the animal `name`: its part files as text, not yet
/// written (see [`import_gltf`], which reads and writes them).
///
/// # Errors
///
/// [`GltfError`]: a model with no skinned mesh, a skeleton that does not
/// make a segment tree (named), or numbers out of range.
pub fn import(
    model: &Model,
    name: &str,
    options: &ImportOptions,
) -> Result<ImportedAnimal, GltfError> {
    // Which joints become segments, their parents and tree order.
    let joints = joints::select(model)?;
    // The tree and its rest geometry, as part files and as the model.
    let tree = tree::build(model, &joints, name)?;
    // Stuffing fitted to each segment's own vertices, in its frame.
    let stuffings = stuffing::fit(&tree.tree_joint, &tree.frames, &tree.own, options, &|j| {
        joints.name(model, j)
    });
    // Clips: sampled through the whole node hierarchy, re-expressed as
    // joint rotations in the new tree.
    let mut clip_files = clips::sample(model, &joints, &tree, options);

    // The coat: the base colour covering most of the mesh.
    let (coat, size) = coat::from_model(model);
    let skin_file = SkinFile {
        params: SkinParams {
            resolution: options.resolution,
            filter_iterations: 5,
            min_anchor_distance: (size * 0.005 * 1e5).round() / 1e5,
            ..SkinParams::default()
        },
        coat: Some(coat),
        ..SkinFile::default()
    };

    // A walk first: the clip a viewer (the menagerie) plays by default.
    if let Some(i) = clip_files
        .iter()
        .position(|c| c.name.eq_ignore_ascii_case("walk"))
    {
        let walk = clip_files.remove(i);
        clip_files.insert(0, walk);
    }
    let stem = |kind: &str| format!("{name}.{kind}.ron");
    let clip_names: Vec<String> = clip_files
        .iter()
        .map(|c| format!("{name}.{}.clip.ron", file_stem(&c.name)))
        .collect();
    let spec = SpecFile {
        name: name.to_string(),
        tree: stem("tree"),
        geometry: stem("geometry"),
        bones: Some(stem("bones")),
        muscles: Some(stem("muscles")),
        stuffing: Some(stem("stuffing")),
        skin: Some(stem("skin")),
        clips: clip_names.clone(),
        model: None,
    };
    let header = HEADER;
    let mut files = vec![
        (
            format!("{name}.animal.ron"),
            format!("{header}{}", to_ron(&spec)),
        ),
        (stem("tree"), format!("{header}{}", tree.tree_text)),
        (stem("geometry"), format!("{header}{}", tree.geometry_text)),
        (
            stem("bones"),
            format!(
                "{header}{}",
                to_ron(&BonesFile {
                    base: None,
                    remove: Vec::new(),
                    defaults: Defaults::All,
                    bones: Vec::new()
                })
            ),
        ),
        (
            stem("muscles"),
            format!(
                "{header}{}",
                to_ron(&MusclesFile {
                    base: None,
                    remove: Vec::new(),
                    defaults: Defaults::All,
                    muscles: Vec::new()
                })
            ),
        ),
        (
            stem("stuffing"),
            format!(
                "{header}// Fitted to the model's vertices, by segment (principal axes).\n{}",
                to_ron(&StuffingFile {
                    base: None,
                    remove: Vec::new(),
                    stuffings: stuffings.clone()
                })
            ),
        ),
        (stem("skin"), format!("{header}{}", to_ron(&skin_file))),
    ];
    for (file, clip) in clip_names.iter().zip(&clip_files) {
        files.push((file.clone(), format!("{header}{}", to_ron(clip))));
    }
    Ok(ImportedAnimal {
        report: ImportReport {
            name: name.to_string(),
            segments: joints.names,
            dropped: joints.dropped,
            reparented: joints.reparented,
            clips: clip_files.iter().map(|c| c.name.clone()).collect(),
            stuffings: stuffings.len(),
            files: Vec::new(),
        },
        files,
        spec,
        skin: skin_file,
    })
}

fn quat_of(a: &bevy::math::Affine3A) -> Quat {
    let (_, r, _) = a.to_scale_rotation_translation();
    r.normalize()
}

/// Imports the glTF model at `path` and writes its part files into
/// `out_dir` (created if needed; each file written atomically).
///
/// # Errors
///
/// [`GltfError`]: a model that cannot be read ([`Model::read`]) or imported
/// ([`import()`]), or an output file that cannot be written (naming it).
pub fn import_gltf(
    path: &Path,
    out_dir: &Path,
    options: &ImportOptions,
) -> Result<ImportReport, GltfError> {
    let mut model = Model::read(path)?;
    if !(options.scale.is_finite() && options.scale > 0.0) {
        return Err(GltfError::Invalid(format!(
            "scale must be positive, got {}",
            options.scale
        )));
    }
    model.scale(options.scale);
    let name = options.name.clone().unwrap_or_else(|| {
        file_stem(
            &path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default(),
        )
    });
    let mut imported = import(&model, &name, options)?;
    std::fs::create_dir_all(out_dir).map_err(|source| GltfError::Io {
        path: out_dir.to_path_buf(),
        source,
    })?;
    if options.skin == crate::parts::SkinSource::Model {
        // The spec names the model where it is, relative to itself.
        let model_skin = crate::parts::ModelSkin {
            path: relative_path(out_dir, path)
                .to_string_lossy()
                .replace('\\', "/"),
            scale: options.scale,
            subdivision: options.subdivision,
        };
        imported.spec.model = Some(model_skin);
        imported.files[0].1 = format!("{HEADER}{}", to_ron(&imported.spec));
    }
    if options.skin == crate::parts::SkinSource::Grown {
        // The skin file names the model, so the grown skin is fitted onto
        // its surface (`skin::grow::fit`).
        let file = imported.spec.skin.clone().unwrap_or_default();
        if let Some(entry) = imported.files.iter_mut().find(|(f, _)| *f == file) {
            let skin = &mut imported.skin;
            skin.fit = Some(crate::parts::SkinFit {
                model: relative_path(out_dir, path)
                    .to_string_lossy()
                    .replace('\\', "/"),
                scale: options.scale,
            });
            entry.1 = format!("{HEADER}{}", to_ron(skin));
        }
    }
    let mut report = imported.report;
    for (file, text) in &imported.files {
        let p = out_dir.join(file);
        write_atomic(&p, text.as_bytes()).map_err(|source| GltfError::Io {
            path: p.clone(),
            source,
        })?;
        report.files.push(p);
    }
    Ok(report)
}

/// The first line of every file `fauna import` writes.
const HEADER: &str = "// Imported from a rigged glTF model by `fauna import`; edit freely.\n";

/// `to` relative to the directory `from` (both made absolute first), or
/// `to` absolute when they share no root.
fn relative_path(from: &Path, to: &Path) -> PathBuf {
    let absolute = |p: &Path| {
        std::fs::canonicalize(p).unwrap_or_else(|_| {
            std::env::current_dir()
                .map(|d| d.join(p))
                .unwrap_or_else(|_| p.to_path_buf())
        })
    };
    let (from, to) = (absolute(from), absolute(to));
    let (a, b): (Vec<_>, Vec<_>) = (from.components().collect(), to.components().collect());
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    if common == 0 {
        return to;
    }
    let mut out = PathBuf::new();
    for _ in common..a.len() {
        out.push("..");
    }
    for c in &b[common..] {
        out.push(c.as_os_str());
    }
    out
}

/// How close a skin is to the model it was imported from: the mean
/// distance from the model's rest vertices (`model`) to the nearest point of the
/// skin's surface (its triangles; its points alone where it has none),
/// relative to the model's bounding-box diagonal.
pub fn silhouette_error(model: &[Vec3], skin_points: &[Vec3], skin_triangles: &[[u32; 3]]) -> f32 {
    let (lo, hi) = crate::skin::point_bounds(model);
    let diagonal = (hi - lo).length().max(1e-9);
    let n = skin_points.len();
    let points: Vec<[u32; 3]>;
    let triangles = if skin_triangles.is_empty() {
        points = (0..n as u32).map(|v| [v; 3]).collect();
        &points
    } else {
        skin_triangles
    };
    let surface = Surface::new(skin_points, triangles, diagonal / 64.0);
    if surface.is_empty() {
        return f32::INFINITY;
    }
    let mut query = surface.query();
    let sum: f64 = model
        .iter()
        .map(|&p| query.find(p, f32::INFINITY).map_or(0.0, |(_, d)| d as f64))
        .sum();
    (sum / model.len().max(1) as f64) as f32 / diagonal
}

pub use crate::skin::grow::fit::closest_on_triangle;
