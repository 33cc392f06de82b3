//! The segment tree from the tree and geometry files (paper §3, figure 1),
//! checking names, the single root, cycles and every number.

use crate::anatomy::{Segment, SegmentId, Tree};
use crate::parts::load::Part;
use crate::parts::{FaunaError, GeometryFile, Problem, Result, TreeFile, V3};
use bevy::math::{Isometry3d, Mat3, Quat, Vec3};

fn v3(v: V3) -> Vec3 {
    Vec3::new(v.0, v.1, v.2)
}

/// Builds the tree from the tree and geometry files, checking names,
/// the single root, cycles and every number.
///
/// # Errors
///
/// [`FaunaError`] located in the tree or geometry file: a name used twice,
/// no root or two, a cycle, a parent or segment that does not exist, or a
/// number that is not finite or out of range.
pub fn tree(tree: &Part<TreeFile>, geometry: &Part<GeometryFile>) -> Result<Tree> {
    let entries = &tree.value.segments;
    for (i, e) in entries.iter().enumerate() {
        if entries[..i].iter().any(|o| o.name == e.name) {
            return Err(tree.duplicate("segment", &e.name));
        }
    }
    let index = |name: &str| entries.iter().position(|e| e.name == name);
    let mut parent = Vec::with_capacity(entries.len());
    let mut root: Option<usize> = None;
    for e in entries {
        match &e.parent {
            Some(p) => match index(p) {
                Some(i) => parent.push(Some(i)),
                None => {
                    return Err(tree.invalid(p, Problem::UnknownSegment(p.clone())));
                }
            },
            None => {
                if let Some(first) = root {
                    let first = entries[first].name.as_str();
                    return Err(tree.invalid(
                        &e.name,
                        Problem::SecondRoot {
                            first: first.to_string(),
                            second: e.name.clone(),
                        },
                    ));
                }
                root = Some(parent.len());
                parent.push(None);
            }
        }
    }
    let Some(root) = root else {
        return Err(match entries.first() {
            Some(e) => {
                // Every segment has a parent, so following parents loops.
                tree.invalid(&e.name, Problem::Cycle(e.name.clone()))
            }
            None => FaunaError::Invalid {
                location: crate::parts::SourceLocation::file(&tree.path),
                problem: Problem::NoRoot,
            },
        });
    };
    // Order parents before children (breadth first from the root, in
    // file order); anything not reached is on a cycle.
    let mut order = vec![root];
    let mut k = 0;
    while k < order.len() {
        let p = order[k];
        order.extend((0..entries.len()).filter(|&c| parent[c] == Some(p)));
        k += 1;
    }
    if order.len() < entries.len() {
        let lost = (0..entries.len()).find(|i| !order.contains(i)).unwrap_or(0);
        let name = &entries[lost].name;
        return Err(tree.invalid(name, Problem::Cycle(name.clone())));
    }
    // Geometry: every segment has one entry, every entry names a segment.
    for (name, _) in geometry.value.segments.iter() {
        // An inherited entry for a segment this tree removed is dropped.
        if index(name).is_none() && !geometry.is_inherited(name) {
            return Err(geometry.invalid(name, Problem::UnknownSegment(name.to_string())));
        }
    }
    let mut joint = vec![Vec3::ZERO; entries.len()];
    let mut tip = vec![None; entries.len()];
    let mut up = vec![None; entries.len()];
    for (i, e) in entries.iter().enumerate() {
        let Some(g) = geometry.value.segments.get(&e.name) else {
            return Err(tree.invalid(&e.name, Problem::MissingGeometry(e.name.clone())));
        };
        let check = |what: &str, v: V3| -> Result<Vec3> {
            if let Some(bad) = crate::parts::bad_component(v) {
                return Err(geometry.invalid(
                    &e.name,
                    Problem::NotFinite {
                        what: format!("segment \"{}\" {what}", e.name),
                        value: bad,
                    },
                ));
            }
            Ok(v3(v))
        };
        joint[i] = check("joint", g.joint)?;
        tip[i] = g.tip.map(|t| check("tip", t)).transpose()?;
        up[i] = g.up.map(|t| check("up", t)).transpose()?;
    }
    // Rest frames, parents first.
    let mut new_index = vec![0u32; entries.len()];
    for (n, &old) in order.iter().enumerate() {
        new_index[old] = n as u32;
    }
    let mut segments: Vec<Segment> = Vec::with_capacity(entries.len());
    for &old in &order {
        let children: Vec<usize> = (0..entries.len())
            .filter(|&c| parent[c] == Some(old))
            .collect();
        let parent_frame = parent[old].map(|p| segments[new_index[p] as usize].rest_world);
        let target = tip[old].or_else(|| {
            (!children.is_empty())
                .then(|| children.iter().map(|&c| joint[c]).sum::<Vec3>() / children.len() as f32)
        });
        let parent_z = parent_frame.map_or(Vec3::Z, |f| f.rotation * Vec3::Z);
        let parent_y = parent_frame.map_or(Vec3::Y, |f| f.rotation * Vec3::Y);
        let z = target
            .map(|t| t - joint[old])
            .filter(|d| d.length() > 1e-6)
            .map_or(parent_z, Vec3::normalize);
        let y = [up[old].unwrap_or(Vec3::Y), parent_y, Vec3::Z, Vec3::X]
            .into_iter()
            .map(|u| u - z * u.dot(z))
            .find(|u| u.length() > 1e-3)
            .unwrap_or(Vec3::X)
            .normalize();
        let x = y.cross(z);
        let rotation = Quat::from_mat3(&Mat3::from_cols(x, y, z)).normalize();
        let rest_world = Isometry3d::new(joint[old], rotation);
        let rest = parent_frame.map_or(rest_world, |p| p.inverse() * rest_world);
        // Neighbouring joints (and the tip) along the longitudinal axis.
        let zs = std::iter::once(0.0)
            .chain(
                children
                    .iter()
                    .map(|&c| rest_world.inverse_transform_point(joint[c]).z),
            )
            .chain(tip[old].map(|t| rest_world.inverse_transform_point(t).z));
        let (lo, hi) = zs.fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), z| {
            (lo.min(z), hi.max(z))
        });
        segments.push(Segment {
            name: entries[old].name.clone(),
            parent: parent[old].map(|p| SegmentId(new_index[p])),
            children: children.iter().map(|&c| SegmentId(new_index[c])).collect(),
            rest,
            rest_world,
            length: hi - lo,
            start: lo,
        });
    }
    Ok(Tree::from_segments(segments).expect("ordered parents before children, one root"))
}
