//! A rigged model's own mesh as the skin of the animal imported from it:
//! the import's anatomy and clips, built in memory, and the model's
//! triangles bound to that anatomy by their own skin weights
//! ([`crate::skin::bind`]).

use super::GltfError;
use super::import::{ImportOptions, import};
use super::model::Model;
use crate::anatomy::Anatomy;
use crate::animation::JointClip;
use crate::parts::load::AnimalParts;
use crate::skin::bind::{BindMesh, BoundSkin, bind};
use crate::skin::blend::SegmentWeights;
use std::collections::HashMap;

/// The anchor springs of a model's own mesh are this many times the skin
/// file's `anchor_stiffness` (§3.7 lets the user set `k`). A model's few,
/// long edges carry a joint's bend far along the surface; stiffer anchors
/// keep it where the anatomy is. Measured on the husky (the deepest bends:
/// Gallop_Jump): 0.828 of the rest volume at worst with 1×, 0.849 with 3×,
/// against 0.837 under linear-blend skinning; the mean distance from LBS
/// stays 0.2 % of the diagonal.
pub const BOUND_ANCHOR_STIFFNESS: f32 = 3.0;

/// An animal imported from a model, with the model's mesh as its skin.
#[derive(Clone, Debug)]
pub struct BoundModel {
    /// The imported part files, parsed.
    pub parts: AnimalParts,
    /// The anatomy.
    pub anatomy: Anatomy,
    /// The model's mesh bound to it.
    pub bound: BoundSkin,
    /// The model's clips as joint clips.
    pub clips: Vec<JointClip>,
}

/// Imports `model` (already in metres) as `name` and binds its mesh,
/// subdivided `subdivision` times.
///
/// # Errors
///
/// [`GltfError`]: a model with no skinned mesh or no usable skeleton, or a
/// mesh that cannot be bound to the anatomy made from it.
pub fn bind_model(
    model: &Model,
    name: &str,
    options: &ImportOptions,
    subdivision: u32,
) -> Result<BoundModel, GltfError> {
    let imported = import(model, name, options)?;
    let files: HashMap<String, String> = imported.files.into_iter().collect();
    let spec = format!("{name}.animal.ron");
    let parts = AnimalParts::read_with(&spec, |p| {
        files
            .get(p)
            .map(|t| t.clone().into_bytes())
            .ok_or_else(|| format!("{p}: not among the imported files"))
    })?;
    let anatomy = Anatomy::try_from(&parts)?;
    let clips = parts.joint_clips(&anatomy)?;
    let bound = bind_parts(model, &parts, &anatomy, subdivision)?;
    Ok(BoundModel {
        parts,
        anatomy,
        bound,
        clips,
    })
}

/// `model`'s mesh (in metres) bound to the anatomy of `parts` (its
/// segments named like the model's joints, as `fauna import` names them),
/// with the stiffness of their skin file, subdivided `subdivision` times.
///
/// # Errors
///
/// [`GltfError`]: a mesh that cannot be bound to `anatomy` (a joint the
/// parts do not name, no triangles), or a skin file setting that names a
/// segment the anatomy lacks.
pub fn bind_parts(
    model: &Model,
    parts: &AnimalParts,
    anatomy: &Anatomy,
    subdivision: u32,
) -> Result<BoundSkin, GltfError> {
    let params = parts
        .skin
        .as_ref()
        .map(|s| s.value.params.clone())
        .unwrap_or_default();
    let mut bound = bind_with(model, anatomy, &params, subdivision)?;
    // The skin file's settings by segment, moves and brushes (§3.7), as
    // on a grown skin.
    if let Some(file) = &parts.skin {
        file.value.apply(anatomy, &mut bound.skin, file)?;
    }
    Ok(bound)
}

/// [`bind_parts`] with the skin parameters given.
///
/// # Errors
///
/// [`GltfError`]: as [`bind_parts`].
pub fn bind_with(
    model: &Model,
    anatomy: &Anatomy,
    params: &crate::skin::SkinParams,
    subdivision: u32,
) -> Result<BoundSkin, GltfError> {
    if !model
        .joints
        .iter()
        .any(|&n| anatomy.tree.find(&model.nodes[n].name).is_some())
    {
        return Err(GltfError::Invalid(format!(
            "none of the model's joints names a segment of {} (the segments must keep the joints' names)",
            anatomy.name
        )));
    }
    let weights = segment_weights(model, anatomy);
    let mesh = BindMesh {
        positions: model.positions.clone(),
        triangles: model.triangles.clone(),
        weights,
        rigid: model.rigid.clone(),
        uvs: model.uvs.clone(),
        colors: model.colors.iter().map(|c| [c.x, c.y, c.z, 1.0]).collect(),
        subdivision,
    };
    bind(
        anatomy,
        &mesh,
        params.edge_stiffness,
        params.anchor_stiffness * BOUND_ANCHOR_STIFFNESS,
    )
    .map_err(|e| GltfError::Invalid(format!("the mesh cannot be bound: {e}")))
}

/// The animal a model spec names, from the model as read: scaled to
/// metres, imported and bound. Also the warning to give when the scaled
/// model's span says it is in another unit ([`super::likely_unit`]).
///
/// # Errors
///
/// [`GltfError`]: as [`bind_model`] (the spec's `scale` and `subdivision`
/// are checked where it is read, [`check_model_numbers_in`](crate::parts::check_model_numbers_in)).
pub fn bind_spec(
    spec: &crate::parts::ModelSpecFile,
    mut model: Model,
) -> Result<(Model, BoundModel, Option<String>), GltfError> {
    let scale = spec.scale;
    model.scale(scale);
    let (lo, hi) = crate::skin::point_bounds(&model.positions);
    let span = (hi - lo).max_element();
    let warning = super::likely_unit(span).map(|unit| {
        format!(
            "the model spans {span:.0} units after scale {scale}: it is probably in {unit}; set `scale:` to convert to metres"
        )
    });
    let bound = bind_model(
        &model,
        &spec.name,
        &ImportOptions {
            scale,
            ..Default::default()
        },
        spec.subdivision,
    )?;
    Ok((model, bound, warning))
}

/// The model's skin weights by segment: a joint is the segment of its name;
/// a dropped joint's weight goes to its nearest ancestor that is one.
pub fn segment_weights(model: &Model, anatomy: &Anatomy) -> Vec<SegmentWeights> {
    let segment_of_joint: Vec<u32> = model
        .joints
        .iter()
        .map(|&node| {
            let mut at = Some(node);
            while let Some(n) = at {
                if let Some(s) = anatomy.tree.find(&model.nodes[n].name) {
                    return s.0;
                }
                at = model.nodes[n].parent;
            }
            anatomy.tree.root().0
        })
        .collect();
    model
        .weights
        .iter()
        .map(|w| {
            w.map(|(j, x)| match segment_of_joint.get(j as usize) {
                Some(&s) => (s, x),
                None => (0, 0.0),
            })
        })
        .collect()
}

/// Least share of a point's skin weight on one segment for it to count as
/// riding that joint ([`authored`]).
pub const RIDING_WEIGHT: f32 = 0.95;

/// Where `model`'s own animation `clip` puts the points of `skin` that
/// ride one joint (at least [`RIDING_WEIGHT`] of their `weights` on one
/// segment named like a model node): each carried by that node's motion
/// from rest, as the glTF plays it (translations, scales and the nodes
/// the imported tree dropped included). The reference of `fauna
/// compare`'s `pose_deviation`. `None` when the model has no such clip or
/// no point rides one joint.
pub fn authored<'a>(
    model: &'a Model,
    clip: &str,
    anatomy: &Anatomy,
    skin: &crate::skin::Skin,
    weights: &[SegmentWeights],
) -> Option<crate::skin::compare::Authored<'a>> {
    let animation = model.animations.iter().find(|a| a.name == clip)?;
    let node_of: HashMap<&str, usize> = model
        .nodes
        .iter()
        .enumerate()
        .map(|(i, n)| (n.name.as_str(), i))
        .collect();
    let (mut points, mut nodes, mut rest) = (Vec::new(), Vec::new(), Vec::new());
    for (i, (w, p)) in weights.iter().zip(&skin.rest_positions).enumerate() {
        let Some(&(s, x)) = w.iter().max_by(|a, b| a.1.total_cmp(&b.1)) else {
            continue;
        };
        let segment = anatomy.tree.segments().get(s as usize);
        let node = segment.and_then(|seg| node_of.get(seg.name.as_str()));
        if let Some(&node) = node
            && x >= RIDING_WEIGHT
        {
            points.push(i as u32);
            nodes.push(node);
            rest.push(*p);
        }
    }
    if points.is_empty() {
        return None;
    }
    let rest_world = model.world_transforms(&model.rest_locals());
    let from_rest: Vec<bevy::math::Affine3A> = rest_world.iter().map(|m| m.inverse()).collect();
    Some(crate::skin::compare::Authored {
        points,
        at: Box::new(move |t, out| {
            let world = model.world_transforms(&model.locals_at(animation, t));
            for ((o, &n), p) in out.iter_mut().zip(&nodes).zip(&rest) {
                *o = (world[n] * from_rest[n]).transform_point3(*p);
            }
        }),
    })
}
