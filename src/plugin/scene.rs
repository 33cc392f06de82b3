//! Your own glTF scene, spawned the Bevy way, taken over (feature `gltf`):
//! [`AnatomySkin`] on a `WorldAssetRoot` (or on any entity with skinned
//! meshes below it) gives every [`SkinnedMesh`] below it the anatomy's
//! skin, driven by whatever moves the joints: the model's own clips through
//! your `AnimationGraph`, root motion, your systems.
//!
//! What happens, in order:
//! 1. **Found** (`PostUpdate`, before Bevy's animation): once every skinned
//!    mesh below the root has its `Mesh` and inverse bind matrices loaded,
//!    the scene is read from the ECS ([`SceneModel`]: the joints and their
//!    ancestors with their transforms as spawned, which are the rest pose,
//!    and each primitive's vertices, joints and weights). No file is read.
//! 2. **Fitted** on Bevy's async compute pool ([`SceneModel::bind`]: the
//!    importer's anatomy, every primitive welded into one skin). Instances
//!    of the same scene (same meshes, joints and rest) share one fit: a
//!    herd fits once. Until it is ready the model shows Bevy's own skinning.
//! 3. **Taken over**: the root gets [`AnimalRig`] and [`RigState`] (so
//!    [`AnimalReady`], the display layers,
//!    [`Skinning`], [`AnimalRelax`] and the
//!    rest work on it as on an [`Animal`]), a
//!    skin entity ([`SkinOf`]) moves the points, and each primitive gets
//!    its own copy of its mesh, without joint attributes, with
//!    `SkinnedMesh` removed so the GPU does not skin it again. Materials,
//!    unskinned meshes and every other node stay as Bevy made them.
//! 4. **Every frame**, in [`FaunaStep::Frames`](super::FaunaStep::Frames)
//!    (after Bevy's animation): each segment follows its joint entity's
//!    transform relative to the root; the rig and skin run as for any
//!    animal; in [`FaunaStep::WriteMesh`](super::FaunaStep::WriteMesh) each
//!    primitive's positions and normals are written in its own frame.
//!
//! Removing [`AnatomySkin`], or [`Skinning::LinearBlend`] on the root,
//! gives the meshes back to Bevy's GPU skinning (their own mesh, their
//! `SkinnedMesh`). What goes wrong (no skinned mesh in a spawned scene, a
//! mesh without joint weights, an anatomy that cannot be fitted) triggers
//! [`AnimalLoadFailed`] on the root, with an [`AnimalLoadError`]; the scene
//! stays as Bevy made it.
//!
//! Add the component when the scene is spawned: the joints' transforms at
//! that moment are read as the rest pose (a root given the component after
//! its clip has played a while is fitted in that pose).

use super::components::*;
use super::detail::SkinDetail;
use crate::gltf::scene::{SceneBinding, SceneModel, SceneNode, ScenePrimitive};
use crate::skin::SkinState;
use bevy::app::{AnimationSystems, App, Plugin, PostUpdate};
use bevy::asset::{AssetApp, AssetId, Assets, Handle};
use bevy::ecs::intern::Interned;
use bevy::ecs::prelude::*;
use bevy::ecs::schedule::ScheduleLabel;
use bevy::math::{Affine3A, Vec3, Vec4};
use bevy::mesh::skinning::{SkinnedMesh, SkinnedMeshInverseBindposes};
use bevy::mesh::{Mesh, Mesh3d, PrimitiveTopology, VertexAttributeValues};
use bevy::prelude::{ChildOf, Children, GlobalTransform, Name, Transform};
use bevy::reflect::Reflect;
use bevy::tasks::{AsyncComputeTaskPool, Task};
use std::collections::HashMap;
use std::sync::Arc;

/// Put on the entity of a glTF scene (`WorldAssetRoot`), or any entity with
/// skinned meshes below it: the crate takes over every skinned mesh below
/// it with the anatomy's skin (see [the module](self)).
///
/// ```no_run
/// # use bevy::prelude::*;
/// # use bevy::world_serialization::WorldAssetRoot;
/// # use bevy_fauna::prelude::*;
/// fn spawn(mut commands: Commands, assets: Res<AssetServer>) {
///     let scene = assets.load(GltfAssetLabel::Scene(0).from_asset("Husky.glb"));
///     commands.spawn((WorldAssetRoot(scene), AnatomySkin));
/// }
/// ```
#[derive(Component, Reflect, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[reflect(Component)]
pub struct AnatomySkin;

/// Beside [`AnatomySkin`]: the anatomy from part files of your own in place
/// of the automatic fit: `fauna import` of the same model (`--skin model`
/// keeps its loading light), edited in the editor. Its segments must keep
/// the model's joint names; its scale against the scene's is read from
/// the segments' places ([`SceneModel::bind_to`]). Only its anatomy is
/// used: the skin is the scene's own meshes.
///
/// ```no_run
/// # use bevy::prelude::*;
/// # use bevy_fauna::prelude::*;
/// fn spawn(mut commands: Commands, assets: Res<AssetServer>) {
///     commands.spawn((
///         WorldAssetRoot(assets.load(GltfAssetLabel::Scene(0).from_asset("Husky.glb"))),
///         AnatomySkin,
///         SceneAnatomy(assets.load("husky/husky.animal.ron")),
///     ));
/// }
/// ```
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
pub struct SceneAnatomy(pub Handle<crate::asset::AnimalAsset>);

/// Where a root with [`AnatomySkin`] stands (derived).
#[derive(Component, Clone, Debug)]
#[non_exhaustive]
pub enum AnatomySkinState {
    /// Its anatomy is being fitted (on the async compute pool).
    Fitting,
    /// Its meshes are moved by the anatomy's skin.
    Active,
    /// Its meshes are Bevy's again (the root's [`Skinning`] is
    /// `LinearBlend`).
    GivenBack,
    /// It could not be taken over (its [`AnimalLoadError`] says why).
    Failed,
}

/// What a taken-over root holds: its scene as found and the fit (derived).
#[derive(Component, Clone, Debug)]
pub struct SceneSkin {
    key: Arc<SceneKey>,
    /// The joints and their ancestors, parents first ([`SceneModel::nodes`]).
    nodes: Vec<Entity>,
    /// Each node's parent among them (`None`: a child of the root).
    parents: Vec<Option<usize>>,
    /// The skinned primitives, in [`SceneModel::primitives`] order.
    primitives: Vec<Entity>,
    /// The fit, once ready.
    binding: Option<Arc<SceneBinding>>,
    /// The skin entity while taken over.
    skin: Option<Entity>,
}

impl SceneSkin {
    /// The skinned mesh entities found below the root.
    pub fn primitives(&self) -> &[Entity] {
        &self.primitives
    }

    /// The fit (anatomy, welded skin), once ready: shared by every
    /// instance of the scene.
    pub fn binding(&self) -> Option<&Arc<SceneBinding>> {
        self.binding.as_ref()
    }

    /// The skin entity, while the anatomy moves the meshes.
    pub fn skin(&self) -> Option<Entity> {
        self.skin
    }
}

/// On a skinned mesh entity the crate moves (derived): what it had before,
/// given back when the takeover ends.
#[derive(Component, Clone, Debug)]
pub struct TakenOverMesh {
    /// The root it belongs to.
    pub root: Entity,
    /// The mesh it had (Bevy's, shared by every instance).
    pub original: Handle<Mesh>,
    /// Its `SkinnedMesh`.
    pub skinned: SkinnedMesh,
    /// Which primitive of the root's fit it is.
    index: usize,
    /// Whether it had Bevy's dynamic skinned bounds.
    #[cfg(feature = "render")]
    dynamic_bounds: bool,
}

/// A skin entity whose points are drawn through the taken-over meshes, not
/// a mesh of its own.
#[derive(Component, Clone, Copy, Debug, Default)]
pub(crate) struct DrawnByScene;

/// Identifies a scene: its primitives' meshes and bind matrices, and its
/// nodes with their rest transforms (bit for bit).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
struct SceneKey {
    /// The user's part files ([`SceneAnatomy`]), if any.
    anatomy: Option<AssetId<crate::asset::AnimalAsset>>,
    primitives: Vec<(
        AssetId<Mesh>,
        AssetId<SkinnedMeshInverseBindposes>,
        Vec<usize>,
    )>,
    nodes: Vec<(String, Option<usize>, [u32; 12])>,
}

/// Fits done and in flight, by scene.
#[derive(Resource, Default)]
struct SceneFits {
    done: HashMap<Arc<SceneKey>, Result<Arc<SceneBinding>, String>>,
    pending: HashMap<Arc<SceneKey>, Task<Result<SceneBinding, String>>>,
}

/// The takeover's systems.
pub struct FaunaScenePlugin {
    /// The group's schedule (frames and mesh writes run there).
    pub schedule: Interned<dyn ScheduleLabel>,
}

impl Plugin for FaunaScenePlugin {
    fn build(&self, app: &mut App) {
        use super::FaunaStep;
        let s = self.schedule;
        if !app
            .world()
            .contains_resource::<Assets<SkinnedMeshInverseBindposes>>()
        {
            app.init_asset::<SkinnedMeshInverseBindposes>();
        }
        app.init_resource::<SceneFits>()
            .register_type::<AnatomySkin>()
            .register_type::<SceneAnatomy>()
            .add_systems(
                PostUpdate,
                (find_scenes, finish_fits, follow_skinning)
                    .chain()
                    .before(AnimationSystems),
            )
            .add_systems(s, follow_joints.in_set(FaunaStep::Frames))
            .add_systems(s, write_primitives.in_set(FaunaStep::WriteMesh))
            .add_observer(give_back_on_remove);
        app.add_observer(mark_spawned);
    }
}

/// Marks a root whose scene instance Bevy spawned: from then on, finding
/// no skinned mesh below it is an error.
#[derive(Component, Clone, Copy, Debug, Default)]
struct InstanceSpawned;

fn mark_spawned(
    ready: On<bevy::world_serialization::WorldInstanceReady>,
    roots: Query<(), With<AnatomySkin>>,
    mut commands: Commands,
) {
    if roots.contains(ready.entity) {
        commands.entity(ready.entity).try_insert(InstanceSpawned);
    }
}

/// The scene's name for messages: its asset path, else its `Name`.
fn scene_name(
    e: Entity,
    names: &Query<&Name>,
    roots: &Query<&bevy::world_serialization::WorldAssetRoot>,
) -> String {
    if let Some(path) = roots.get(e).ok().and_then(|r| r.0.path()) {
        return format!("scene {path}");
    }
    match names.get(e) {
        Ok(n) => format!("scene {:?}", n.as_str()),
        Err(_) => format!("scene entity {e}"),
    }
}

/// What finding reads.
#[derive(bevy::ecs::system::SystemParam)]
struct Finder<'w, 's> {
    children: Query<'w, 's, &'static Children>,
    parents: Query<'w, 's, &'static ChildOf>,
    skinned: Query<'w, 's, (&'static SkinnedMesh, &'static Mesh3d)>,
    transforms: Query<'w, 's, &'static Transform>,
    names: Query<'w, 's, &'static Name>,
    scene_roots: Query<'w, 's, &'static bevy::world_serialization::WorldAssetRoot>,
    meshes: Res<'w, Assets<Mesh>>,
    bindposes: Res<'w, Assets<SkinnedMeshInverseBindposes>>,
}

/// Why a scene is not read yet, or cannot be.
enum NotYet {
    /// Wait (nothing spawned, or assets still loading).
    Wait,
    /// An error naming what is wrong.
    Fail(String),
}

impl Finder<'_, '_> {
    /// Every entity below `root`, depth first, parents before children.
    fn descendants(&self, root: Entity) -> Vec<Entity> {
        let mut out = Vec::new();
        let mut stack = vec![root];
        while let Some(e) = stack.pop() {
            if e != root {
                out.push(e);
            }
            if let Ok(c) = self.children.get(e) {
                stack.extend(c.iter().rev());
            }
        }
        out
    }

    /// The scene below `root` as the fit reads it, with its key and the
    /// node and primitive entities.
    fn read(
        &self,
        root: Entity,
        spawned: bool,
    ) -> Result<(SceneModel, SceneKey, Vec<Entity>, Vec<Entity>), NotYet> {
        let below = self.descendants(root);
        let primitives: Vec<Entity> = below
            .iter()
            .copied()
            .filter(|&e| self.skinned.contains(e))
            .collect();
        if primitives.is_empty() {
            return Err(if spawned {
                NotYet::Fail("no skinned mesh below it (no entity with a SkinnedMesh)".into())
            } else {
                NotYet::Wait
            });
        }
        // Nodes: every joint and its ancestors below the root, in the
        // depth-first order (parents first).
        let mut wanted: std::collections::HashSet<Entity> = Default::default();
        for &p in &primitives {
            let (skinned, _) = self.skinned.get(p).map_err(|_| NotYet::Wait)?;
            for &j in &skinned.joints {
                let mut at = j;
                let mut steps = 0;
                while at != root {
                    if !wanted.insert(at) {
                        break;
                    }
                    match self.parents.get(at) {
                        Ok(c) => at = c.parent(),
                        Err(_) => {
                            return Err(NotYet::Fail(format!(
                                "joint {} of mesh {} is not below the root",
                                self.label(j),
                                self.label(p)
                            )));
                        }
                    }
                    steps += 1;
                    if steps > below.len() + 1 {
                        return Err(NotYet::Fail("the hierarchy loops".into()));
                    }
                }
            }
        }
        let nodes: Vec<Entity> = below
            .iter()
            .copied()
            .filter(|e| wanted.contains(e))
            .collect();
        let index: HashMap<Entity, usize> =
            nodes.iter().enumerate().map(|(i, &e)| (e, i)).collect();
        let mut seen_names: HashMap<String, usize> = HashMap::new();
        let mut model = SceneModel::default();
        for &e in &nodes {
            let base = self
                .names
                .get(e)
                .map_or_else(|_| format!("node{}", model.nodes.len()), |n| n.to_string());
            let count = seen_names.entry(base.clone()).or_default();
            *count += 1;
            let name = if *count == 1 {
                base
            } else {
                format!("{base}#{count}")
            };
            let parent = self
                .parents
                .get(e)
                .ok()
                .and_then(|c| index.get(&c.parent()).copied());
            let local = self
                .transforms
                .get(e)
                .map_or(Affine3A::IDENTITY, |t| t.compute_affine());
            model.nodes.push(SceneNode {
                name,
                parent,
                local,
            });
        }
        let mut key = SceneKey {
            anatomy: None,
            primitives: Vec::new(),
            nodes: model
                .nodes
                .iter()
                .map(|n| {
                    let m = n.local.to_cols_array();
                    (n.name.clone(), n.parent, m.map(f32::to_bits))
                })
                .collect(),
        };
        // Every mesh and its bind matrices loaded before any is copied.
        let loaded = |p: Entity| {
            self.skinned.get(p).is_ok_and(|(skinned, mesh3d)| {
                self.meshes.contains(&mesh3d.0)
                    && self.bindposes.contains(&skinned.inverse_bindposes)
            })
        };
        if !primitives.iter().all(|&p| loaded(p)) {
            return Err(NotYet::Wait);
        }
        for &p in &primitives {
            let (skinned, mesh3d) = self.skinned.get(p).map_err(|_| NotYet::Wait)?;
            let Some(mesh) = self.meshes.get(&mesh3d.0) else {
                return Err(NotYet::Wait);
            };
            let Some(ibm) = self.bindposes.get(&skinned.inverse_bindposes) else {
                return Err(NotYet::Wait);
            };
            let joint_nodes: Vec<usize> = skinned.joints.iter().map(|j| index[j]).collect();
            let prim =
                read_primitive(mesh, &self.label(p), &joint_nodes, ibm).map_err(NotYet::Fail)?;
            key.primitives
                .push((mesh3d.0.id(), skinned.inverse_bindposes.id(), joint_nodes));
            model.primitives.push(prim);
        }
        Ok((model, key, nodes, primitives))
    }

    fn label(&self, e: Entity) -> String {
        self.names
            .get(e)
            .map_or_else(|_| format!("{e}"), |n| format!("{:?}", n.as_str()))
    }
}

/// A skinned primitive read from its Bevy mesh.
fn read_primitive(
    mesh: &Mesh,
    name: &str,
    joint_nodes: &[usize],
    ibm: &SkinnedMeshInverseBindposes,
) -> Result<ScenePrimitive, String> {
    let bad = |what: &str| format!("mesh {name}: {what}");
    if mesh.primitive_topology() != PrimitiveTopology::TriangleList {
        return Err(bad("not a triangle list (only triangles can be a skin)"));
    }
    let extracted =
        || bad("its data is only in the render world (load it with RenderAssetUsages::MAIN_WORLD)");
    let positions = match mesh.try_attribute_option(Mesh::ATTRIBUTE_POSITION) {
        Ok(Some(VertexAttributeValues::Float32x3(p))) => {
            p.iter().map(|&v| Vec3::from(v)).collect::<Vec<_>>()
        }
        Ok(_) => return Err(bad("no Float32x3 positions")),
        Err(_) => return Err(extracted()),
    };
    let joints: Vec<[u16; 4]> = match mesh.try_attribute_option(Mesh::ATTRIBUTE_JOINT_INDEX) {
        Ok(Some(VertexAttributeValues::Uint16x4(j))) => j.clone(),
        Ok(Some(VertexAttributeValues::Uint8x4(j))) => j.iter().map(|j| j.map(u16::from)).collect(),
        Ok(_) => return Err(bad("no joint indices (ATTRIBUTE_JOINT_INDEX)")),
        Err(_) => return Err(extracted()),
    };
    let weights: Vec<[f32; 4]> = match mesh.try_attribute_option(Mesh::ATTRIBUTE_JOINT_WEIGHT) {
        Ok(Some(VertexAttributeValues::Float32x4(w))) => w.clone(),
        // Quantized weights (KHR_mesh_quantization), should a loader keep
        // them so.
        Ok(Some(VertexAttributeValues::Unorm16x4(w))) => w
            .iter()
            .map(|w| w.map(|x| f32::from(x) / 65535.0))
            .collect(),
        Ok(Some(VertexAttributeValues::Unorm8x4(w))) => {
            w.iter().map(|w| w.map(|x| f32::from(x) / 255.0)).collect()
        }
        Ok(_) => return Err(bad("no joint weights (ATTRIBUTE_JOINT_WEIGHT)")),
        Err(_) => return Err(extracted()),
    };
    let n = positions.len();
    let normals = match mesh.try_attribute_option(Mesh::ATTRIBUTE_NORMAL) {
        Ok(Some(VertexAttributeValues::Float32x3(v))) if v.len() == n => {
            v.iter().map(|&v| Vec3::from(v)).collect()
        }
        _ => Vec::new(),
    };
    let tangents = match mesh.try_attribute_option(Mesh::ATTRIBUTE_TANGENT) {
        Ok(Some(VertexAttributeValues::Float32x4(v))) if v.len() == n => {
            v.iter().map(|&v| Vec4::from(v)).collect()
        }
        _ => Vec::new(),
    };
    let indices: Vec<u32> = match mesh.try_indices_option() {
        Ok(Some(i)) => i.iter().map(|i| i as u32).collect(),
        Ok(None) => (0..n as u32).collect(),
        Err(_) => return Err(extracted()),
    };
    let triangles = indices
        .chunks_exact(3)
        .map(|t| [t[0], t[1], t[2]])
        .collect();
    if ibm.len() < joint_nodes.len() {
        return Err(bad(&format!(
            "{} joints but {} inverse bind matrices",
            joint_nodes.len(),
            ibm.len()
        )));
    }
    if let Some(k) = joints.iter().zip(&weights).position(|(j, w)| {
        j.iter()
            .zip(w)
            .any(|(&j, &w)| w > 0.0 && j as usize >= joint_nodes.len())
    }) {
        return Err(bad(&format!(
            "vertex {k} names a joint the skin does not have"
        )));
    }
    Ok(ScenePrimitive {
        name: name.to_string(),
        positions,
        normals,
        tangents,
        joints,
        weights,
        triangles,
        joint_nodes: joint_nodes.to_vec(),
        inverse_bind: ibm.to_vec(),
    })
}

/// Roots with [`AnatomySkin`] not yet found.
type Unfound = (With<AnatomySkin>, Without<AnatomySkinState>);

/// The user's part files of a root ([`SceneAnatomy`]), once loaded.
#[derive(bevy::ecs::system::SystemParam)]
struct Parts<'w, 's> {
    wanted: Query<'w, 's, &'static SceneAnatomy>,
    assets: Res<'w, Assets<crate::asset::AnimalAsset>>,
    server: Option<Res<'w, bevy::asset::AssetServer>>,
}

impl Parts<'_, '_> {
    /// `Ok(None)`: no part files named; `Err(None)`: still loading;
    /// `Err(Some(why))`: they failed to load.
    #[expect(clippy::type_complexity, reason = "three outcomes, one caller")]
    fn of(
        &self,
        root: Entity,
    ) -> Result<
        Option<(
            AssetId<crate::asset::AnimalAsset>,
            Arc<crate::anatomy::Anatomy>,
        )>,
        Option<String>,
    > {
        let Ok(wanted) = self.wanted.get(root) else {
            return Ok(None);
        };
        if let Some(asset) = self.assets.get(&wanted.0) {
            return Ok(Some((wanted.0.id(), asset.anatomy.clone())));
        }
        let failed = self
            .server
            .as_ref()
            .and_then(|s| s.get_load_state(&wanted.0))
            .and_then(|state| match state {
                bevy::asset::LoadState::Failed(e) => Some(e.to_string()),
                _ => None,
            });
        Err(failed.map(|e| format!("its part files (SceneAnatomy) failed to load: {e}")))
    }
}

/// Reads each new root's scene once it is there (and its part files, if
/// it names them), and starts its fit (or takes it over at once with a
/// fit already made for the same scene).
fn find_scenes(
    roots: Query<(Entity, Has<InstanceSpawned>), Unfound>,
    finder: Finder,
    parts: Parts,
    mut fits: ResMut<SceneFits>,
    mut commands: Commands,
) {
    for (root, spawned) in &roots {
        let name = || scene_name(root, &finder.names, &finder.scene_roots);
        let anatomy = match parts.of(root) {
            Ok(a) => a,
            Err(None) => continue,
            Err(Some(why)) => {
                fail(&mut commands, root, &name(), &why);
                continue;
            }
        };
        let (model, mut key, nodes, primitives) = match finder.read(root, spawned) {
            Ok(found) => found,
            Err(NotYet::Wait) => continue,
            Err(NotYet::Fail(why)) => {
                fail(&mut commands, root, &name(), &why);
                continue;
            }
        };
        key.anatomy = anatomy.as_ref().map(|(id, _)| *id);
        let parents = model.nodes.iter().map(|n| n.parent).collect();
        let key = Arc::new(key);
        if !fits.done.contains_key(&key) && !fits.pending.contains_key(&key) {
            let fit = move || {
                match anatomy {
                    Some((_, anatomy)) => model.bind_to(anatomy),
                    None => model.bind("scene"),
                }
                .map_err(|e| e.to_string())
            };
            match AsyncComputeTaskPool::try_get() {
                Some(pool) => {
                    let task = pool.spawn(async move { fit() });
                    fits.pending.insert(key.clone(), task);
                }
                None => {
                    let done = fit().map(Arc::new);
                    fits.done.insert(key.clone(), done);
                }
            }
        }
        commands.entity(root).insert((
            AnatomySkinState::Fitting,
            SceneSkin {
                key,
                nodes,
                parents,
                primitives,
                binding: None,
                skin: None,
            },
        ));
    }
}

/// Triggers [`AnimalLoadFailed`] on `root` and records the error.
fn fail(commands: &mut Commands, root: Entity, scene: &str, why: &str) {
    let message = format!("{scene}: {why}");
    bevy::log::error!("bevy_fauna: {message}");
    commands
        .entity(root)
        .try_insert((AnatomySkinState::Failed, AnimalLoadError(message.clone())));
    commands.trigger(AnimalLoadFailed {
        entity: root,
        message,
    });
}

/// What taking over writes.
#[derive(bevy::ecs::system::SystemParam)]
struct Takeover<'w, 's> {
    commands: Commands<'w, 's>,
    meshes: ResMut<'w, Assets<Mesh>>,
    skinned: Query<'w, 's, (&'static SkinnedMesh, &'static Mesh3d)>,
    #[cfg(feature = "render")]
    dynamic: Query<'w, 's, (), With<bevy::camera::visibility::DynamicSkinnedMeshBounds>>,
}

impl Takeover<'_, '_> {
    /// Gives the root's meshes the anatomy's skin.
    fn take(&mut self, root: Entity, scene: &mut SceneSkin, binding: &Arc<SceneBinding>) {
        let anatomy = binding.anatomy.clone();
        let skin = &binding.skin;
        let state = SkinState::new(skin, &anatomy);
        let skin_entity = self
            .commands
            .spawn((
                Name::new("anatomy skin"),
                SkinOf(root),
                DrawnByScene,
                SkinVertices {
                    skin: skin.clone(),
                    drawing: None,
                    weights: Some(binding.weights.clone()),
                },
                SkinMotion {
                    state,
                    mesh: Handle::default(),
                    vertices: Default::default(),
                },
                ChildOf(root),
            ))
            .id();
        for (index, &p) in scene.primitives.iter().enumerate() {
            let Ok((skinned, mesh3d)) = self.skinned.get(p) else {
                continue;
            };
            let Some(mut copy) = self.meshes.get(&mesh3d.0).cloned() else {
                continue;
            };
            copy.remove_attribute(Mesh::ATTRIBUTE_JOINT_INDEX);
            copy.remove_attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT);
            let taken = TakenOverMesh {
                root,
                original: mesh3d.0.clone(),
                skinned: skinned.clone(),
                index,
                #[cfg(feature = "render")]
                dynamic_bounds: self.dynamic.contains(p),
            };
            let copy = self.meshes.add(copy);
            let mut e = self.commands.entity(p);
            e.remove::<SkinnedMesh>().insert((Mesh3d(copy), taken));
            #[cfg(feature = "render")]
            e.remove::<bevy::camera::visibility::DynamicSkinnedMeshBounds>()
                .insert(bevy::camera::visibility::NoAutoAabb);
        }
        let rest = anatomy.rest_pose();
        self.commands.entity(root).insert((
            RigState::new(&anatomy, &rest),
            AnimalRig {
                asset: AssetId::default(),
                anatomy,
            },
            AnatomySkinState::Active,
        ));
        scene.binding = Some(binding.clone());
        scene.skin = Some(skin_entity);
    }
}

/// Gives `root`'s meshes back to Bevy's skinning.
fn give_back(
    commands: &mut Commands,
    root: Entity,
    scene: &mut SceneSkin,
    taken: &Query<&TakenOverMesh>,
) {
    for &p in &scene.primitives {
        let Ok(t) = taken.get(p) else { continue };
        let mut e = commands.entity(p);
        e.try_insert((Mesh3d(t.original.clone()), t.skinned.clone()))
            .try_remove::<TakenOverMesh>();
        #[cfg(feature = "render")]
        {
            e.try_remove::<bevy::camera::visibility::NoAutoAabb>();
            if t.dynamic_bounds {
                e.try_insert(bevy::camera::visibility::DynamicSkinnedMeshBounds);
            }
        }
    }
    if let Some(skin) = scene.skin.take() {
        commands.entity(skin).try_despawn();
    }
    commands
        .entity(root)
        .try_remove::<(AnimalRig, RigState, ReadyAnnounced)>();
}

/// Takes over each root whose fit is ready, or records why it failed.
fn finish_fits(
    mut roots: Query<(Entity, &mut SceneSkin, &AnatomySkinState, Option<&Skinning>)>,
    mut fits: ResMut<SceneFits>,
    mut takeover: Takeover,
    names: Query<&Name>,
    scene_roots: Query<&bevy::world_serialization::WorldAssetRoot>,
) {
    let fits = &mut *fits;
    fits.pending
        .retain(|key, task| match bevy::tasks::futures::check_ready(task) {
            Some(done) => {
                fits.done.insert(key.clone(), done.map(Arc::new));
                false
            }
            None => true,
        });
    for (root, mut scene, state, mode) in &mut roots {
        if !matches!(state, AnatomySkinState::Fitting) {
            continue;
        }
        match fits.done.get(&scene.key) {
            Some(Ok(binding)) => {
                let binding = binding.clone();
                if mode == Some(&Skinning::LinearBlend) {
                    scene.binding = Some(binding);
                    takeover
                        .commands
                        .entity(root)
                        .insert(AnatomySkinState::GivenBack);
                } else {
                    takeover.take(root, &mut scene, &binding);
                }
            }
            Some(Err(why)) => {
                let why = format!("its anatomy cannot be fitted: {why}");
                fail(
                    &mut takeover.commands,
                    root,
                    &scene_name(root, &names, &scene_roots),
                    &why,
                );
            }
            None => {}
        }
    }
}

/// [`Skinning::LinearBlend`] on a root gives its meshes back to Bevy's GPU
/// skinning; any other mode takes them over again.
fn follow_skinning(
    mut roots: Query<
        (Entity, &mut SceneSkin, &AnatomySkinState, Option<&Skinning>),
        Changed<Skinning>,
    >,
    taken: Query<&TakenOverMesh>,
    mut takeover: Takeover,
) {
    for (root, mut scene, state, mode) in &mut roots {
        let lbs = mode == Some(&Skinning::LinearBlend);
        match state {
            AnatomySkinState::Active if lbs => {
                give_back(&mut takeover.commands, root, &mut scene, &taken);
                takeover
                    .commands
                    .entity(root)
                    .insert(AnatomySkinState::GivenBack);
            }
            AnatomySkinState::GivenBack if !lbs => {
                if let Some(binding) = scene.binding.clone() {
                    takeover.take(root, &mut scene, &binding);
                }
            }
            _ => {}
        }
    }
}

/// Removing [`AnatomySkin`] (or despawning its root) gives the meshes
/// back and removes what the crate added.
fn give_back_on_remove(
    removed: On<Remove, AnatomySkin>,
    mut roots: Query<&mut SceneSkin>,
    taken: Query<&TakenOverMesh>,
    mut commands: Commands,
) {
    let root = removed.entity;
    if let Ok(mut scene) = roots.get_mut(root) {
        give_back(&mut commands, root, &mut scene, &taken);
    }
    commands
        .entity(root)
        .try_remove::<(SceneSkin, AnatomySkinState, InstanceSpawned)>();
}

/// Each taken-over root's segment frames from its joint entities'
/// transforms relative to the root (composed here from their `Transform`s:
/// this runs after Bevy's animation, before transform propagation).
fn follow_joints(mut roots: Query<(&SceneSkin, &mut RigState)>, transforms: Query<&Transform>) {
    roots.par_iter_mut().for_each(|(scene, mut state)| {
        let Some(binding) = &scene.binding else {
            return;
        };
        if scene.skin.is_none() {
            return;
        }
        let mut world: Vec<Affine3A> = Vec::with_capacity(scene.nodes.len());
        for (&e, parent) in scene.nodes.iter().zip(&scene.parents) {
            let local = transforms
                .get(e)
                .map_or(Affine3A::IDENTITY, |t| t.compute_affine());
            let parent = parent.map_or(Affine3A::IDENTITY, |p| world[p]);
            world.push(parent * local);
        }
        binding.frames(&world, &mut state.present.frames);
    });
}

/// Each taken-over primitive's positions and normals from its root's skin,
/// in the primitive's own frame (its `GlobalTransform` against the
/// root's), with its bounds.
fn write_primitives(
    primitives: Query<(Entity, &TakenOverMesh, &Mesh3d, &GlobalTransform)>,
    roots: Query<(&SceneSkin, &GlobalTransform)>,
    skins: Query<(&SkinMotion, Option<&SkinDetail>)>,
    mut meshes: ResMut<Assets<Mesh>>,
    #[cfg(feature = "render")] mut bounds: Query<&mut bevy::camera::primitives::Aabb>,
    #[cfg(feature = "render")] mut commands: Commands,
) {
    for (entity, taken, mesh3d, global) in &primitives {
        let Ok((scene, root_global)) = roots.get(taken.root) else {
            continue;
        };
        let (Some(binding), Some(skin)) = (&scene.binding, scene.skin) else {
            continue;
        };
        let Ok((motion, detail)) = skins.get(skin) else {
            continue;
        };
        if SkinDetail::waits(detail) {
            continue;
        }
        let Some(range) = binding.ranges.get(taken.index) else {
            continue;
        };
        let Some(points) = binding.vertex_point.get(range.clone()) else {
            continue;
        };
        let to_local = global.affine().inverse()
            * root_global.affine()
            * Affine3A::from_scale(Vec3::splat(1.0 / binding.scale));
        let Some(mut mesh) = meshes.get_mut(&mesh3d.0) else {
            continue;
        };
        let state = &motion.state;
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        if let Ok(Some(VertexAttributeValues::Float32x3(out))) =
            mesh.try_attribute_mut_option(Mesh::ATTRIBUTE_POSITION)
            && out.len() == points.len()
        {
            for (o, &p) in out.iter_mut().zip(points) {
                let q = state
                    .positions
                    .get(p as usize)
                    .map(|&x| to_local.transform_point3(x));
                if let Some(q) = q.filter(|q| q.is_finite()) {
                    *o = q.into();
                }
                lo = lo.min(Vec3::from(*o));
                hi = hi.max(Vec3::from(*o));
            }
        }
        // Each vertex's own normal and tangent, turned as its point's
        // normal turned (hard edges and normal maps as authored).
        let normals = &binding.rest_normals;
        let local = |d: Vec3| to_local.transform_vector3(d).normalize_or_zero();
        // Once per vertex, for both attributes.
        let turned: Vec<(Vec3, Vec4)> = points
            .iter()
            .enumerate()
            .map(|(k, &p)| {
                let now = state.normals.get(p as usize).copied().unwrap_or(Vec3::ZERO);
                let (n, t) = normals.turned(range.start + k, p as usize, now);
                (local(n), local(t.truncate()).extend(t.w))
            })
            .collect();
        let usable = |d: Vec3| d != Vec3::ZERO && d.is_finite();
        if let Ok(Some(VertexAttributeValues::Float32x3(out))) =
            mesh.try_attribute_mut_option(Mesh::ATTRIBUTE_NORMAL)
            && out.len() == points.len()
        {
            for (o, (n, _)) in out.iter_mut().zip(&turned) {
                if usable(*n) {
                    *o = (*n).into();
                }
            }
        }
        if let Ok(Some(VertexAttributeValues::Float32x4(out))) =
            mesh.try_attribute_mut_option(Mesh::ATTRIBUTE_TANGENT)
            && out.len() == points.len()
        {
            for (o, (_, t)) in out.iter_mut().zip(&turned) {
                if usable(t.truncate()) {
                    *o = (*t).into();
                }
            }
        }
        #[cfg(feature = "render")]
        if lo.cmple(hi).all() {
            let aabb = bevy::camera::primitives::Aabb::from_min_max(lo, hi);
            match bounds.get_mut(entity) {
                Ok(mut b) => *b = aabb,
                Err(_) => {
                    commands.entity(entity).try_insert(aabb);
                }
            }
        }
    }
}
