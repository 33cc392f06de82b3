//! A model as Bevy spawned it (its glTF scene's nodes, skinned meshes and
//! inverse bind matrices, read from the ECS by
//! [`AnatomySkin`](crate::scene::AnatomySkin)) made into an animal
//! whose skin is every skinned primitive of the scene, welded into one.
//!
//! The same import as `fauna import` ([`super::import`]: the joints that
//! carry weight become segments, stuffing fitted to each segment's
//! vertices, default bones and muscles) and the same binding as a spec's
//! `model:` ([`super::bind`]), fed from the arrays Bevy already holds:
//! the file is not read a second time. Unlike [`Model::from_slice`], every
//! skinned primitive counts, each with its own joints and inverse bind
//! matrices; rigid parts that are their own (unskinned) nodes stay Bevy's
//! (its hierarchy carries them).
//!
//! The rest pose is the nodes' transforms as the scene spawned them (the
//! file's), as `fauna import` reads it: the mesh in that pose is the
//! linear blend of each primitive's vertices by its joints' rest matrices
//! (rest world × inverse bind).

use super::GltfError;
use super::bind::bind_model;
use super::import::ImportOptions;
use super::model::{Model, Node};
use crate::anatomy::{Anatomy, AnatomyState};
use crate::skin::Skin;
use crate::skin::blend::SegmentWeights;
use bevy::math::{Affine3A, Isometry3d, Mat4, Quat, Vec3, Vec4};
use std::ops::Range;
use std::sync::Arc;

/// A node of the scene: a joint or an ancestor of one, below the entity
/// the skin is taken over on.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneNode {
    /// Its name (unique within the scene: a repeated name gets `#k`).
    pub name: String,
    /// Its parent among the nodes (`None`: a child of the scene root).
    pub parent: Option<usize>,
    /// Its rest transform relative to the parent.
    pub local: Affine3A,
}

/// One skinned primitive: its vertices, joints and inverse bind matrices.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ScenePrimitive {
    /// A name for messages (the mesh entity's).
    pub name: String,
    /// Vertex positions, in the mesh's bind space.
    pub positions: Vec<Vec3>,
    /// Vertex normals (empty when the mesh has none).
    pub normals: Vec<Vec3>,
    /// Vertex tangents, `w` the bitangent's sign (empty when none).
    pub tangents: Vec<Vec4>,
    /// Per vertex: four joint indices (into `joint_nodes`).
    pub joints: Vec<[u16; 4]>,
    /// Per vertex: four weights.
    pub weights: Vec<[f32; 4]>,
    /// Triangles over `positions`.
    pub triangles: Vec<[u32; 3]>,
    /// Per joint of this primitive: its node.
    pub joint_nodes: Vec<usize>,
    /// Per joint of this primitive: its inverse bind matrix.
    pub inverse_bind: Vec<Mat4>,
}

/// A scene's skeleton and skinned primitives.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneModel {
    /// Every joint and its ancestors below the root, parents first.
    pub nodes: Vec<SceneNode>,
    /// The skinned primitives.
    pub primitives: Vec<ScenePrimitive>,
}

/// A scene's skin bound to the anatomy made from it: shared by every
/// instance of the same scene.
#[derive(Clone, Debug)]
pub struct SceneBinding {
    /// The anatomy (in metres: `scale` × the scene's units).
    pub anatomy: Arc<Anatomy>,
    /// The skin: every primitive's vertices welded into points.
    pub skin: Arc<Skin>,
    /// The model's own skin weights per point, for the blend baselines.
    pub weights: Arc<Vec<SegmentWeights>>,
    /// Per vertex of the primitives, in order: its skin point.
    pub vertex_point: Arc<Vec<u32>>,
    /// Per vertex: its own normal and tangent at rest, in the root's frame
    /// (zero where the mesh has none), and per point the skin's normal at
    /// rest: each vertex's written normal and tangent are its own turned
    /// as its point's normal turned, so hard edges, flat shading and
    /// normal maps stay as authored.
    pub rest_normals: Arc<SceneNormals>,
    /// Each primitive's vertices within `vertex_point`.
    pub ranges: Vec<Range<usize>>,
    /// Per segment: the node whose motion carries it.
    pub segment_nodes: Vec<usize>,
    /// Per segment: its rest frame (animal frame).
    pub rest_frames: Vec<Isometry3d>,
    /// Per node: the inverse of its rest transform relative to the root.
    pub rest_inverse: Vec<Affine3A>,
    /// Anatomy units per scene unit: for the automatic fit 1 unless the
    /// scene's span says it is in centimetres or millimetres
    /// ([`super::likely_unit`]: the anatomy is in metres); for the user's
    /// part files, as [`SceneModel::bind_to`] reads it.
    pub scale: f32,
}

/// Rest normals and tangents ([`SceneBinding::rest_normals`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneNormals {
    /// Per vertex: its normal (zero: none).
    pub vertex: Vec<Vec3>,
    /// Per vertex: its tangent (zero: none).
    pub tangent: Vec<Vec4>,
    /// Per skin point: the skin's normal at rest.
    pub point: Vec<Vec3>,
}

impl SceneNormals {
    /// Vertex `v`'s normal and tangent now, given its point's normal now
    /// (`point_now`, point `p`): its own, turned as the point's turned;
    /// the point's where the vertex has none.
    pub fn turned(&self, v: usize, p: usize, point_now: Vec3) -> (Vec3, Vec4) {
        let (Some(&own), Some(&rest)) = (self.vertex.get(v), self.point.get(p)) else {
            return (point_now, Vec4::ZERO);
        };
        let tangent = self.tangent.get(v).copied().unwrap_or(Vec4::ZERO);
        if own == Vec3::ZERO || rest == Vec3::ZERO || point_now == Vec3::ZERO {
            return (point_now, tangent);
        }
        let turn = Quat::from_rotation_arc(rest, point_now);
        let t = (turn * tangent.truncate()).extend(tangent.w);
        (turn * own, t)
    }
}

impl SceneModel {
    /// Each node's rest transform relative to the root.
    pub fn rest_world(&self) -> Vec<Affine3A> {
        let mut world: Vec<Affine3A> = Vec::with_capacity(self.nodes.len());
        for n in &self.nodes {
            let parent = n.parent.map_or(Affine3A::IDENTITY, |p| world[p]);
            world.push(parent * n.local);
        }
        world
    }

    /// The scene as a [`Model`]: its nodes, the union of the primitives'
    /// joints (the first inverse bind matrix given for a joint is its
    /// bind), and the primitives' vertices in the rest pose, one after
    /// another (their ranges are the second value).
    ///
    /// # Errors
    /// A node whose parent comes after it, a primitive naming a joint or
    /// vertex it does not have, a coordinate that is not finite, or no
    /// triangles at all.
    pub fn to_model(&self) -> Result<(Model, Vec<Range<usize>>, SceneNormals), GltfError> {
        for (i, n) in self.nodes.iter().enumerate() {
            if n.parent.is_some_and(|p| p >= i) {
                return Err(GltfError::Invalid(format!(
                    "node {:?} comes before its parent",
                    n.name
                )));
            }
        }
        let world = self.rest_world();
        let nodes = self
            .nodes
            .iter()
            .map(|n| {
                let (s, r, t) = n.local.to_scale_rotation_translation();
                Node {
                    name: n.name.clone(),
                    parent: n.parent,
                    trs: (t, r.normalize(), s),
                }
            })
            .collect();
        let mut model = Model::skeleton(nodes, Vec::new(), Vec::new());
        let mut ranges = Vec::with_capacity(self.primitives.len());
        let mut normals = SceneNormals::default();
        for p in &self.primitives {
            let bad = |what: String| GltfError::Invalid(format!("mesh {:?}: {what}", p.name));
            let n = p.positions.len();
            if p.joints.len() != n || p.weights.len() != n {
                return Err(bad(format!(
                    "{n} positions but {} joint indices and {} weights",
                    p.joints.len(),
                    p.weights.len()
                )));
            }
            if p.inverse_bind.len() < p.joint_nodes.len() {
                return Err(bad(format!(
                    "{} joints but {} inverse bind matrices",
                    p.joint_nodes.len(),
                    p.inverse_bind.len()
                )));
            }
            // This primitive's joints among the model's.
            let mut local_joint = Vec::with_capacity(p.joint_nodes.len());
            for (k, &node) in p.joint_nodes.iter().enumerate() {
                if node >= self.nodes.len() {
                    return Err(bad(format!("joint {k} is not a node of the scene")));
                }
                let j = match model.joints.iter().position(|&x| x == node) {
                    Some(j) => j,
                    None => {
                        model.joints.push(node);
                        model.inverse_bind.push(p.inverse_bind[k]);
                        model.joints.len() - 1
                    }
                };
                local_joint.push(j);
            }
            let mats: Vec<Mat4> = p
                .joint_nodes
                .iter()
                .zip(&p.inverse_bind)
                .map(|(&node, ib)| Mat4::from(world[node]) * *ib)
                .collect();
            let base = model.positions.len();
            for (k, ((v, js), ws)) in p
                .positions
                .iter()
                .zip(&p.joints)
                .zip(&p.weights)
                .enumerate()
            {
                let (m, entry, total) =
                    super::model::rest_blend(&mats, js, ws, |j| local_joint[j] as u16);
                let q = m.transform_point3(*v);
                let turn = |d: Vec3| m.transform_vector3(d).normalize_or_zero();
                let n = p.normals.get(k).map_or(Vec3::ZERO, |&n| turn(n));
                normals
                    .vertex
                    .push(if n.is_finite() { n } else { Vec3::ZERO });
                let t = p
                    .tangents
                    .get(k)
                    .map_or(Vec4::ZERO, |t| turn(t.truncate()).extend(t.w));
                normals
                    .tangent
                    .push(if t.is_finite() { t } else { Vec4::ZERO });
                super::validate::coordinate(q, || {
                    format!(
                        "mesh {:?}: vertex {} in the rest pose",
                        p.name,
                        model.positions.len() - base
                    )
                })?;
                model.positions.push(q);
                model.weights.push(entry);
                model.rigid.push(total <= 0.0);
                model.colors.push(Vec3::ONE);
            }
            for t in &p.triangles {
                if let Some(&v) = t.iter().find(|&&v| v as usize >= n) {
                    return Err(bad(format!("a triangle names vertex {v} of {n}")));
                }
                model.triangles.push(t.map(|v| v + base as u32));
            }
            ranges.push(base..model.positions.len());
        }
        if model.triangles.is_empty() {
            return Err(GltfError::Invalid(
                "the skinned meshes have no triangles".into(),
            ));
        }
        Ok((model, ranges, normals))
    }

    /// The animal made from the scene, named `name`, with the scene's
    /// primitives bound to it as its skin ([`bind_model`], subdivision 0:
    /// each primitive keeps its own vertices).
    ///
    /// # Errors
    /// What [`Self::to_model`] finds, and an anatomy that cannot be made
    /// or bound (no joint carries weight, no ellipsoid, ...).
    pub fn bind(&self, name: &str) -> Result<SceneBinding, GltfError> {
        let (mut model, ranges, normals) = self.to_model()?;
        let (lo, hi) = crate::skin::point_bounds(&model.positions);
        let scale = match super::likely_unit((hi - lo).max_element()) {
            Some("millimetres") => 0.001,
            Some("centimetres") => 0.01,
            _ => 1.0,
        };
        model.scale(scale);
        let options = ImportOptions {
            skin: crate::parts::SkinSource::Model,
            subdivision: 0,
            ..Default::default()
        };
        let bound = bind_model(&model, name, &options, 0)?;
        self.finish(
            &model,
            ranges,
            normals,
            scale,
            Arc::new(bound.anatomy),
            bound.bound,
        )
    }

    /// The scene's primitives bound to an anatomy of the user's (part
    /// files made by `fauna import` from the same model and edited: their
    /// segments keep the joints' names), in place of the automatic fit.
    /// Its scale against the scene's units is read from the segments'
    /// places: the spread of the segment origins over the spread of their
    /// joints at rest (so part files imported with `--scale` fit).
    ///
    /// # Errors
    /// What [`Self::to_model`] finds; no segment named like a joint; a
    /// mesh that cannot be bound to the anatomy.
    pub fn bind_to(&self, anatomy: Arc<Anatomy>) -> Result<SceneBinding, GltfError> {
        let (mut model, ranges, normals) = self.to_model()?;
        let world = self.rest_world();
        let rest = AnatomyState::new(&anatomy, &anatomy.rest_pose()).frames;
        let pairs: Vec<(Vec3, Vec3)> = anatomy
            .tree
            .segments()
            .iter()
            .zip(&rest)
            .filter_map(|(s, f)| {
                let n = self.nodes.iter().position(|n| n.name == s.name)?;
                Some((Vec3::from(f.translation), world[n].translation.into()))
            })
            .collect();
        if pairs.is_empty() {
            return Err(GltfError::Invalid(format!(
                "none of {}'s segments names a joint of the scene (the part files must keep the joints' names)",
                anatomy.name
            )));
        }
        let n = pairs.len() as f32;
        let (ca, cm) = pairs
            .iter()
            .fold((Vec3::ZERO, Vec3::ZERO), |(a, m), (pa, pm)| {
                (a + *pa / n, m + *pm / n)
            });
        let spread_a: f32 = pairs.iter().map(|(a, _)| a.distance(ca)).sum();
        let spread_m: f32 = pairs.iter().map(|(_, m)| m.distance(cm)).sum();
        let scale = if spread_a > 0.0 && spread_m > 0.0 {
            spread_a / spread_m
        } else {
            1.0
        };
        model.scale(scale);
        let bound =
            super::bind::bind_with(&model, &anatomy, &crate::skin::SkinParams::default(), 0)?;
        self.finish(&model, ranges, normals, scale, anatomy, bound)
    }

    /// The binding from the bound skin: each segment's node, rest frames,
    /// the points' rest normals.
    fn finish(
        &self,
        model: &Model,
        ranges: Vec<Range<usize>>,
        mut normals: SceneNormals,
        scale: f32,
        anatomy: Arc<Anatomy>,
        bound: crate::skin::bind::BoundSkin,
    ) -> Result<SceneBinding, GltfError> {
        let node_of = |segment: &str| model.nodes.iter().position(|n| n.name == segment);
        let mut segment_nodes = Vec::with_capacity(anatomy.tree.len());
        for s in anatomy.tree.segments() {
            let node = node_of(&s.name)
                .or_else(|| s.parent.map(|p| segment_nodes[p.index()]))
                .ok_or_else(|| {
                    GltfError::Invalid(format!("segment {:?} names no node of the scene", s.name))
                })?;
            segment_nodes.push(node);
        }
        let rest_frames = AnatomyState::new(&anatomy, &anatomy.rest_pose()).frames;
        let rest_inverse = self.rest_world().iter().map(|w| w.inverse()).collect();
        let mut vertex_point = bound.vertex_point;
        vertex_point.truncate(model.positions.len());
        normals.point = crate::skin::SkinState::new(&bound.skin, &anatomy).normals;
        Ok(SceneBinding {
            weights: Arc::new(bound.point_weights),
            skin: Arc::new(bound.skin),
            anatomy,
            vertex_point: Arc::new(vertex_point),
            rest_normals: Arc::new(normals),
            ranges,
            segment_nodes,
            rest_frames,
            rest_inverse,
            scale,
        })
    }
}

impl SceneBinding {
    /// The segment frames (animal frame) for the nodes' present transforms
    /// relative to the root, `world` (scene units): each segment moved as
    /// its node moved from rest, its origin carried exactly, its axes
    /// turned by the motion's rotation (a scaled joint moves the
    /// segment's place, not its size: segments are rigid).
    pub fn frames(&self, world: &[Affine3A], out: &mut Vec<Isometry3d>) {
        out.clear();
        let k = self.scale;
        for (rest, &node) in self.rest_frames.iter().zip(&self.segment_nodes) {
            let (Some(now), Some(from)) = (world.get(node), self.rest_inverse.get(node)) else {
                out.push(*rest);
                continue;
            };
            let motion = *now * *from;
            let origin = Vec3::from(rest.translation) / k;
            let at = motion.transform_point3(origin) * k;
            let (_, turn, _) = motion.to_scale_rotation_translation();
            let rotation = (turn.normalize() * rest.rotation).normalize();
            if at.is_finite() && rotation.is_finite() {
                out.push(Isometry3d::new(at, rotation));
            } else {
                out.push(*rest);
            }
        }
    }
}
