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
//! The phases, in order: joints kept and re-parented, the tree and its
//! geometry (here), [`stuffing`] fitted per segment, the clips (here), the
//! [`coat`] from the material colours, then the part files.

mod coat;
mod stuffing;

use super::GltfError;
use super::model::Model;
use crate::parts::clip::{ClipFile, KeyFrame};
use crate::parts::load::Part;
use crate::parts::{
    BonesFile, Defaults, GeometryFile, JointGeometry, MusclesFile, NamedMap, SkinFile, SpecFile,
    StuffingFile, TreeEntry, TreeFile, V3, save::write_atomic, to_ron,
};
use crate::skin::SkinParams;
use bevy::math::{EulerRot, Quat, Vec3};
use std::collections::HashMap;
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
}

impl Default for ImportOptions {
    fn default() -> Self {
        Self {
            name: None,
            resolution: 64,
            fps: 30.0,
            max_stuffing_per_segment: 3,
            scale: 1.0,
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
#[derive(Clone, Debug, Default)]
pub struct ImportedAnimal {
    /// The report.
    pub report: ImportReport,
    /// File name → contents; the spec is `<name>.animal.ron`.
    pub files: Vec<(String, String)>,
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

/// Imports the model at `path` into part files (not yet written).
pub fn import(
    model: &Model,
    name: &str,
    options: &ImportOptions,
) -> Result<ImportedAnimal, GltfError> {
    let njoints = model.joints.len();
    if njoints == 0 {
        return Err(GltfError::Invalid("the skin has no joints".into()));
    }
    // Skin weight per joint, and each vertex's dominant joint.
    let mut total = vec![0.0f32; njoints];
    for w in &model.weights {
        for &(j, x) in w {
            if (j as usize) < njoints {
                total[j as usize] += x;
            }
        }
    }
    let kept: Vec<bool> = total.iter().map(|&t| t >= MIN_TOTAL_WEIGHT).collect();
    if !kept.iter().any(|&k| k) {
        return Err(GltfError::Invalid("no joint carries skin weight".into()));
    }
    let joint_of_node: HashMap<usize, usize> = model
        .joints
        .iter()
        .enumerate()
        .map(|(j, &n)| (n, j))
        .collect();
    let rest_world = model.world_transforms(&model.rest_locals());
    let pos = |j: usize| Vec3::from(rest_world[model.joints[j]].translation);

    // Nearest kept ancestor in the node hierarchy.
    let kept_ancestor = |j: usize| {
        let mut at = model.nodes[model.joints[j]].parent;
        while let Some(n) = at {
            if let Some(&a) = joint_of_node.get(&n)
                && kept[a]
            {
                return Some(a);
            }
            at = model.nodes[n].parent;
        }
        None
    };
    let mut parent: Vec<Option<usize>> = (0..njoints)
        .map(|j| if kept[j] { kept_ancestor(j) } else { None })
        .collect();
    let orphans: Vec<usize> = (0..njoints)
        .filter(|&j| kept[j] && parent[j].is_none())
        .collect();
    // Descendant counts decide the root among the orphans.
    let descendants = |j: usize, parent: &[Option<usize>]| {
        (0..njoints)
            .filter(|&k| {
                let mut at = parent[k];
                while let Some(p) = at {
                    if p == j {
                        return true;
                    }
                    at = parent[p];
                }
                false
            })
            .count()
    };
    let root = *orphans
        .iter()
        .max_by(|&&a, &&b| {
            descendants(a, &parent)
                .cmp(&descendants(b, &parent))
                .then(total[a].total_cmp(&total[b]))
        })
        .unwrap();
    // Shared skin: vertices weighted to both joints, and mesh edges between
    // vertices dominated by each.
    let dominant: Vec<usize> = model
        .weights
        .iter()
        .map(|w| {
            w.iter()
                .filter(|(j, x)| (*j as usize) < njoints && kept[*j as usize] && *x > 0.0)
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .map_or(usize::MAX, |(j, _)| *j as usize)
        })
        .collect();
    let mut reparented = Vec::new();
    for &o in orphans.iter().filter(|&&o| o != root) {
        let is_descendant = |k: usize, parent: &[Option<usize>]| {
            let mut at = Some(k);
            while let Some(p) = at {
                if p == o {
                    return true;
                }
                at = parent[p];
            }
            false
        };
        let mut score = vec![0.0f32; njoints];
        for w in &model.weights {
            if let Some(wo) = w.iter().find(|(j, _)| *j as usize == o).map(|(_, x)| *x) {
                for &(k, x) in w {
                    let k = k as usize;
                    if k < njoints && k != o && kept[k] {
                        score[k] += wo.min(x);
                    }
                }
            }
        }
        if score.iter().all(|&s| s <= 0.0) {
            for t in &model.triangles {
                for e in 0..3 {
                    let (a, b) = (dominant[t[e] as usize], dominant[t[(e + 1) % 3] as usize]);
                    if a == o && b < njoints && b != o {
                        score[b] += 1.0;
                    } else if b == o && a < njoints && a != o {
                        score[a] += 1.0;
                    }
                }
            }
        }
        let candidates: Vec<usize> = (0..njoints)
            .filter(|&k| kept[k] && k != o && !is_descendant(k, &parent))
            .collect();
        let best = if candidates.iter().any(|&k| score[k] > 0.0) {
            candidates
                .iter()
                .copied()
                .max_by(|&a, &b| score[a].total_cmp(&score[b]))
        } else {
            candidates
                .iter()
                .copied()
                .min_by(|&a, &b| pos(a).distance(pos(o)).total_cmp(&pos(b).distance(pos(o))))
        };
        if let Some(b) = best {
            parent[o] = Some(b);
            reparented.push((
                model.nodes[model.joints[o]].name.clone(),
                model.nodes[model.joints[b]].name.clone(),
            ));
        }
    }

    // Tree order: depth first from the root, children in joint order.
    let mut order = Vec::new();
    let mut stack = vec![root];
    while let Some(j) = stack.pop() {
        order.push(j);
        let children: Vec<usize> = (0..njoints)
            .rev()
            .filter(|&k| parent[k] == Some(j))
            .collect();
        stack.extend(children);
    }
    let seg_name = |j: usize| model.nodes[model.joints[j]].name.clone();
    let names: Vec<String> = order.iter().map(|&j| seg_name(j)).collect();
    {
        let mut seen = std::collections::HashSet::new();
        for n in &names {
            if !seen.insert(n) {
                return Err(GltfError::Invalid(format!(
                    "two weighted joints are both named \"{n}\""
                )));
            }
        }
    }
    let dropped: Vec<String> = (0..njoints)
        .filter(|&j| !order.contains(&j))
        .map(seg_name)
        .collect();

    // Each kept joint's own vertices (dominant joint), in the rest pose.
    let mut own: HashMap<usize, Vec<Vec3>> = HashMap::new();
    for (v, &d) in dominant.iter().enumerate() {
        if d < njoints {
            own.entry(d).or_default().push(model.positions[v]);
        }
    }
    let subtree = |j: usize| descendants(j, &parent);
    let mut geometry = NamedMap::default();
    for &j in &order {
        let p = pos(j);
        let children: Vec<usize> = order
            .iter()
            .copied()
            .filter(|&k| parent[k] == Some(j))
            .collect();
        // Along the chain: the child the joint's own axis points at (the
        // glTF/Blender convention of bones along local +Y), else a lone
        // child; otherwise the segment's own skin decides.
        let along = |k: usize| {
            let d = pos(k) - p;
            let y = Vec3::from(rest_world[model.joints[j]].matrix3.y_axis).normalize_or_zero();
            if d.length() > 1e-6 {
                d.normalize().dot(y)
            } else {
                -1.0
            }
        };
        let chain = children
            .iter()
            .copied()
            .filter(|&k| along(k) > 0.95)
            .max_by_key(|&k| subtree(k))
            .or(if children.len() == 1 {
                Some(children[0])
            } else {
                None
            });
        let tip = match chain {
            Some(k) if pos(k).distance(p) > 1e-4 => Some(pos(k)),
            _ => {
                let pts = own.get(&j).map(Vec::as_slice).unwrap_or(&[]);
                let centroid = if pts.is_empty() {
                    p
                } else {
                    pts.iter().copied().sum::<Vec3>() / pts.len() as f32
                };
                let mut dir = (centroid - p).normalize_or_zero();
                if dir == Vec3::ZERO {
                    dir = parent[j].map_or(Vec3::Y, |q| (p - pos(q)).normalize_or(Vec3::Y));
                }
                let reach = pts.iter().map(|v| (*v - p).dot(dir)).fold(0.0f32, f32::max);
                let fallback = parent[j].map_or(0.1, |q| 0.5 * pos(q).distance(p));
                Some(p + dir * reach.max(fallback.max(1e-3)))
            }
        };
        let z = (tip.unwrap() - p).normalize_or(Vec3::Y);
        // Near-vertical segments take the model's forward (+Z) as up.
        let up = (z.dot(Vec3::Y).abs() > 0.85).then(|| v3(Vec3::Z));
        geometry.0.push((
            seg_name(j),
            JointGeometry {
                joint: v3(p),
                tip: tip.map(v3),
                up,
            },
        ));
    }
    let tree_file = TreeFile {
        base: None,
        remove: Vec::new(),
        segments: order
            .iter()
            .map(|&j| TreeEntry {
                name: seg_name(j),
                parent: parent[j].map(seg_name),
            })
            .collect(),
    };
    let geometry_file = GeometryFile {
        base: None,
        remove: Vec::new(),
        segments: geometry,
    };
    let tree_text = to_ron(&tree_file);
    let geometry_text = to_ron(&geometry_file);
    let tree = crate::parts::convert::tree(
        &Part::parse(format!("{name}.tree.ron"), tree_text.clone())
            .map_err(|e| GltfError::Invalid(e.to_string()))?,
        &Part::parse(format!("{name}.geometry.ron"), geometry_text.clone())
            .map_err(|e| GltfError::Invalid(e.to_string()))?,
    )
    .map_err(|e| GltfError::Invalid(format!("the joints make no valid tree: {e}")))?;
    // The tree orders segments its own way (parents first, breadth first):
    // from here on, everything is indexed by the tree's segment ids.
    let joint_by_name: HashMap<&str, usize> = order
        .iter()
        .map(|&j| (model.nodes[model.joints[j]].name.as_str(), j))
        .collect();
    let tree_joint: Vec<usize> = tree
        .segments()
        .iter()
        .map(|s| joint_by_name[s.name.as_str()])
        .collect();
    let frames: Vec<bevy::math::Isometry3d> =
        tree.segments().iter().map(|s| s.rest_world).collect();

    // Stuffing fitted to each segment's own vertices, in its frame.
    let stuffings = stuffing::fit(&tree_joint, &frames, &own, options, &seg_name);

    // Clips: sampled through the whole node hierarchy, re-expressed as
    // joint rotations in the new tree.
    let rest_rot: Vec<Quat> = tree_joint
        .iter()
        .map(|&j| quat_of(&rest_world[model.joints[j]]))
        .collect();
    let mut clip_files = Vec::new();
    for anim in &model.animations {
        let samples = ((anim.duration * options.fps).round() as usize).max(1);
        let mut keys: Vec<KeyFrame> = Vec::with_capacity(samples + 1);
        let mut last: Vec<Vec3> = vec![Vec3::ZERO; tree_joint.len()];
        for f in 0..=samples {
            let t = anim.duration * f as f32 / samples as f32;
            let world = model.world_transforms(&model.locals_at(anim, t));
            // Desired world rotation of each segment frame: the joint's
            // motion from rest applied to the segment's rest frame.
            let desired: Vec<Quat> = tree_joint
                .iter()
                .enumerate()
                .map(|(i, &j)| {
                    (quat_of(&world[model.joints[j]]) * rest_rot[i].inverse() * frames[i].rotation)
                        .normalize()
                })
                .collect();
            let mut joints = NamedMap::default();
            for (i, s) in tree.segments().iter().enumerate() {
                let r = match s.parent {
                    None => s.rest.rotation.inverse() * desired[i],
                    Some(p) => {
                        s.rest.rotation.inverse() * desired[p.index()].inverse() * desired[i]
                    }
                };
                let mut e = degrees(r.normalize());
                // A malformed key (NaN in the file) holds the last good one.
                if !e.is_finite() {
                    e = last[i];
                }
                // Unwrapped against the previous key, so splines do not
                // swing the long way round at ±180°.
                if f > 0 {
                    for k in 0..3 {
                        while e[k] - last[i][k] > 180.0 {
                            e[k] -= 360.0;
                        }
                        while e[k] - last[i][k] < -180.0 {
                            e[k] += 360.0;
                        }
                    }
                }
                last[i] = e;
                joints.0.push((s.name.clone(), v3(e)));
            }
            keys.push(KeyFrame {
                time: (t * 1e4).round() / 1e4,
                joints,
            });
        }
        let first_last = keys.first().zip(keys.last()).map_or(0.0f32, |(a, b)| {
            a.joints
                .iter()
                .zip(b.joints.iter())
                .map(|((_, x), (_, y))| (Vec3::from(*x) - Vec3::from(*y)).abs().max_element())
                .fold(0.0, f32::max)
        });
        clip_files.push(ClipFile {
            name: anim.name.clone(),
            looping: first_last < 2.0,
            keys,
        });
    }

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
    };
    let header = "// Imported from a rigged glTF model by `fauna import`; edit freely.\n";
    let mut files = vec![
        (
            format!("{name}.animal.ron"),
            format!("{header}{}", to_ron(&spec)),
        ),
        (stem("tree"), format!("{header}{tree_text}")),
        (stem("geometry"), format!("{header}{geometry_text}")),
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
            segments: names,
            dropped,
            reparented,
            clips: clip_files.iter().map(|c| c.name.clone()).collect(),
            stuffings: stuffings.len(),
            files: Vec::new(),
        },
        files,
    })
}

fn quat_of(a: &bevy::math::Affine3A) -> Quat {
    let (_, r, _) = a.to_scale_rotation_translation();
    r.normalize()
}

/// Imports the glTF model at `path` and writes its part files into
/// `out_dir` (created if needed; each file written atomically).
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
    let imported = import(&model, &name, options)?;
    std::fs::create_dir_all(out_dir)
        .map_err(|e| GltfError::Io(format!("{}: {e}", out_dir.display())))?;
    let mut report = imported.report;
    for (file, text) in &imported.files {
        let p = out_dir.join(file);
        write_atomic(&p, text.as_bytes())
            .map_err(|e| GltfError::Io(format!("{}: {e}", p.display())))?;
        report.files.push(p);
    }
    Ok(report)
}

/// How close a skin is to the model it was imported from: the mean
/// distance from the model's rest vertices to the nearest skin point,
/// relative to the model's bounding-box diagonal.
pub fn silhouette_error(model: &Model, skin_points: &[Vec3]) -> f32 {
    let (lo, hi) = crate::skin::point_bounds(&model.positions);
    let diagonal = (hi - lo).length().max(1e-9);
    if skin_points.is_empty() {
        return f32::INFINITY;
    }
    // A uniform hash grid over the skin points.
    let cell = diagonal / 64.0;
    let key = |p: Vec3| ((p / cell).floor()).as_ivec3();
    let mut grid: HashMap<bevy::math::IVec3, Vec<Vec3>> = HashMap::new();
    for p in skin_points {
        grid.entry(key(*p)).or_default().push(*p);
    }
    let mut sum = 0.0f64;
    for p in &model.positions {
        let k = key(*p);
        let mut best = f32::INFINITY;
        let mut r: i32 = 0;
        // Grow the search shell until a point is found and the shell is
        // beyond the best distance.
        while r < 64 && (best.is_infinite() || (r as f32 - 1.0) * cell < best) {
            for dx in -r..=r {
                for dy in -r..=r {
                    for dz in -r..=r {
                        if dx.abs().max(dy.abs()).max(dz.abs()) != r {
                            continue;
                        }
                        if let Some(pts) = grid.get(&(k + bevy::math::IVec3::new(dx, dy, dz))) {
                            for q in pts {
                                best = best.min(p.distance(*q));
                            }
                        }
                    }
                }
            }
            r += 1;
        }
        sum += best as f64;
    }
    (sum / model.positions.len() as f64) as f32 / diagonal
}
