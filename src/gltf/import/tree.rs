//! The tree phase: each kept joint's rest geometry (joint, tip along its
//! chain or its own skin, up), written as tree and geometry files and
//! built into the model's [`Tree`].

use super::joints::Joints;
use super::{GltfError, Model, v3};
use crate::anatomy::Tree;
use crate::parts::load::Part;
use crate::parts::{GeometryFile, JointGeometry, NamedMap, TreeEntry, TreeFile, to_ron};
use bevy::math::{Isometry3d, Vec3};
use std::collections::HashMap;

/// The tree as files and as the model, indexed by the tree's segment ids.
pub(super) struct BuiltTree {
    /// The tree file's text.
    pub tree_text: String,
    /// The geometry file's text.
    pub geometry_text: String,
    /// The tree.
    pub tree: Tree,
    /// Each segment's joint (the tree orders segments its own way).
    pub tree_joint: Vec<usize>,
    /// Each segment's rest frame.
    pub frames: Vec<Isometry3d>,
    /// Each kept joint's own vertices (dominant joint), in the rest pose.
    pub own: HashMap<usize, Vec<Vec3>>,
}

/// Builds the tree of the kept joints.
pub(super) fn build(model: &Model, joints: &Joints, name: &str) -> Result<BuiltTree, GltfError> {
    let (order, parent, rest_world) = (&joints.order, &joints.parent, &joints.rest_world);
    let njoints = joints.njoints;
    let pos = |j: usize| joints.pos(model, j);
    let seg_name = |j: usize| joints.name(model, j);
    // Each kept joint's own vertices (dominant joint), in the rest pose.
    let mut own: HashMap<usize, Vec<Vec3>> = HashMap::new();
    for (v, &d) in joints.dominant.iter().enumerate() {
        if d < njoints {
            own.entry(d).or_default().push(model.positions[v]);
        }
    }
    let subtree = |j: usize| joints.descendants(j);
    let mut geometry = NamedMap::default();
    for &j in order {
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
    Ok(BuiltTree {
        tree_text,
        geometry_text,
        tree,
        tree_joint,
        frames,
        own,
    })
}
