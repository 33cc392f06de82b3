//! The joints phase: which joints become segments (those carrying skin
//! weight), who their parents are (the nearest kept ancestor; orphans
//! re-parented by shared skin, then mesh edges, then distance), and the
//! tree order.

use super::{GltfError, MIN_TOTAL_WEIGHT, Model};
use bevy::math::{Affine3A, Vec3};
use std::collections::HashMap;

/// The kept joints and how they hang together. Joint indices are the
/// model's (`model.joints`).
pub(super) struct Joints {
    /// Number of the model's joints.
    pub njoints: usize,
    /// Parent of each kept joint (`None`: the root, or dropped).
    pub parent: Vec<Option<usize>>,
    /// Each vertex's strongest kept joint (`usize::MAX`: none).
    pub dominant: Vec<usize>,
    /// Kept joints, depth first from the root.
    pub order: Vec<usize>,
    /// Segment names, in `order`.
    pub names: Vec<String>,
    /// Names of the joints dropped for carrying no weight.
    pub dropped: Vec<String>,
    /// Re-parented orphans: (joint, new parent).
    pub reparented: Vec<(String, String)>,
    /// Every node's world transform at rest.
    pub rest_world: Vec<Affine3A>,
}

impl Joints {
    /// The joint's name (its segment's).
    pub fn name(&self, model: &Model, j: usize) -> String {
        model.nodes[model.joints[j]].name.clone()
    }

    /// The joint's rest position.
    pub fn pos(&self, model: &Model, j: usize) -> Vec3 {
        Vec3::from(self.rest_world[model.joints[j]].translation)
    }

    /// How many kept joints hang below `j`.
    pub fn descendants(&self, j: usize) -> usize {
        descendants(j, &self.parent, self.njoints)
    }
}

fn descendants(j: usize, parent: &[Option<usize>], njoints: usize) -> usize {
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
}

/// Selects and orders the joints of `model`.
pub(super) fn select(model: &Model) -> Result<Joints, GltfError> {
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
    let descendants = |j: usize, parent: &[Option<usize>]| descendants(j, parent, njoints);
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
    Ok(Joints {
        njoints,
        parent,
        dominant,
        order,
        names,
        dropped,
        reparented,
        rest_world,
    })
}
