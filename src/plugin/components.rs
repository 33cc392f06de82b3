//! The ECS face of an animal. Users spawn [`Animal`]; the plugin builds the
//! rest: segment entities in a transform hierarchy ([`SegmentOf`] →
//! [`RigSegments`]), one entity per bone, muscle and stuffing ([`PartOf`] →
//! [`RigParts`]), and one skin entity with its mesh ([`SkinOf`] →
//! [`RigSkin`]).
//!
//! Authored data (what the part files say) and derived data (what the
//! systems compute each frame) live in separate components, so the
//! systems' own writes never look like user edits to change detection.

use crate::anatomy::{Anatomy, AnatomyState, Bone, Muscle, Pose, SegmentId, Stuffing};
use crate::asset::AnimalAsset;
use crate::ellipsoid::PlacedEllipsoid;
use crate::skin::{RelaxSettings, Skin, SkinState};
use bevy::asset::{AssetId, Handle};
use bevy::ecs::prelude::*;
use bevy::mesh::Mesh;
use bevy::prelude::{Transform, Visibility};
use bevy::reflect::Reflect;
use std::sync::Arc;

/// An animal: spawn this with a handle to its `.animal.ron` spec.
///
/// ```no_run
/// # use bevy::prelude::*;
/// # use bevy_fauna::prelude::*;
/// fn spawn(mut commands: Commands, assets: Res<AssetServer>) {
///     commands.spawn(Animal(assets.load("animals/two_armed/two_armed.animal.ron")));
/// }
/// ```
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
#[require(Transform, Visibility)]
pub struct Animal(pub Handle<AnimalAsset>);

/// Why the animal's asset last failed to load (or to reload): the error
/// with its file, line and column. While an animal has this, it keeps what
/// it had before the failed load; the next good load removes it. Bevy's
/// asset server also logs the error.
#[derive(Component, Reflect, Clone, Debug, PartialEq, Eq)]
#[reflect(Component)]
pub struct AnimalLoadError(pub String);

/// Joint rotations set from code (gameplay, the editor). Whenever this
/// changes, the segment entities' transforms are set from it; an animal
/// animated by an `AnimationPlayer` need not have it.
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
pub struct AnimalPose(pub Pose);

#[cfg(feature = "render")]
pub use super::gpu::{AnimalBackend, Backend, GpuSkinCost, GpuSkinFrame, SkinOnGpu};

/// Relaxation settings for one animal, overriding
/// [`crate::FaunaSettings::relax`].
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
pub struct AnimalRelax(pub RelaxSettings);

/// Muscle reflexes on or off for one animal, overriding
/// [`crate::FaunaSettings::reflex`].
#[derive(Component, Reflect, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[reflect(Component)]
pub struct AnimalReflex(pub bool);

/// Jiggle on or off for one animal, overriding
/// [`crate::FaunaSettings::jiggle`] ([`crate::skin::motion::jiggle`]).
#[derive(Component, Reflect, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[reflect(Component)]
pub struct AnimalJiggle(pub bool);

/// A jiggling skin's oscillators (derived state on the skin entity, made
/// when its animal's jiggle is on, removed when off).
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
pub struct SkinJiggle(pub crate::skin::motion::jiggle::JiggleState);

/// On an animal whose skin wears the user's own material (required by
/// `SkinMaterial<M>`, feature `render`): the plugin adds no material of
/// its own to the skin.
#[derive(Component, Reflect, Clone, Copy, Debug, Default)]
#[reflect(Component)]
pub struct CustomSkinMaterial;

/// How an animal's skin follows its anatomy. Put it on the [`Animal`] (it
/// may change at any time). `LinearBlend` and `DualQuaternion` are the
/// comparisons a game developer wants on screen: the same mesh skinned the
/// way their engine already can, by the model's own joint weights (a grown
/// skin: the four nearest segments, as `fauna compare` does), with no
/// anatomy under it.
#[derive(Component, Reflect, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[reflect(Component)]
#[non_exhaustive]
pub enum Skinning {
    /// Reprojected from the ellipsoids and relaxed (§3.8): the paper's way.
    #[default]
    Anatomy,
    /// Linear-blend skinning of the same points (the first baseline).
    LinearBlend,
    /// Dual-quaternion skinning of the same points (the second baseline:
    /// Kavan et al. 2007).
    DualQuaternion,
}

impl Skinning {
    /// The blend this mode skins by; `None` for the anatomy.
    pub fn blend(self) -> Option<crate::skin::blend::BlendMethod> {
        use crate::skin::blend::BlendMethod;
        match self {
            Skinning::Anatomy => None,
            Skinning::LinearBlend => Some(BlendMethod::Linear),
            Skinning::DualQuaternion => Some(BlendMethod::DualQuaternion),
        }
    }

    /// The next mode in the order anatomy → LBS → DQS → anatomy (the
    /// menagerie's `L` key).
    pub fn next(self) -> Self {
        match self {
            Skinning::Anatomy => Skinning::LinearBlend,
            Skinning::LinearBlend => Skinning::DualQuaternion,
            Skinning::DualQuaternion => Skinning::Anatomy,
        }
    }
}

/// Built by the plugin on an [`Animal`] once its asset is ready (and again
/// after a hot reload): the asset and its anatomy. Written only when the
/// animal is (re)built, so `Changed<AnimalRig>` means "rebuilt"; the state
/// that changes every frame is in [`RigState`].
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(Component)]
#[require(RigState)]
pub struct AnimalRig {
    /// The asset this rig was built from.
    #[reflect(ignore)]
    pub asset: AssetId<AnimalAsset>,
    /// The anatomy (shared with the asset).
    #[reflect(ignore)]
    pub anatomy: Arc<Anatomy>,
}

/// The rig's present state (derived, rewritten every frame): segment
/// frames, present muscles and placed ellipsoids.
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
pub struct RigState {
    /// Segment frames, muscles and ellipsoids for the present pose.
    pub present: AnatomyState,
    /// Per muscle, its reflex activation and its length last frame (where
    /// reflexes are on, [`crate::FaunaSettings::reflex`]).
    pub reflex: Vec<(f32, f32)>,
    /// How many ellipsoids the anatomy has.
    ellipsoids: usize,
}

impl RigState {
    /// The state of `anatomy` in `pose`.
    pub fn new(anatomy: &Anatomy, pose: &Pose) -> Self {
        Self {
            present: AnatomyState::new(anatomy, pose),
            reflex: Vec::new(),
            ellipsoids: anatomy.ellipsoid_count(),
        }
    }

    /// Every ellipsoid placed for the present pose, once all of them are
    /// (not before the first frame's placement has run).
    pub fn placed_ellipsoids(&self) -> Option<&[PlacedEllipsoid]> {
        (self.ellipsoids > 0 && self.present.ellipsoids.len() == self.ellipsoids)
            .then_some(&self.present.ellipsoids[..])
    }
}

/// A segment entity (a relationship: the animal holds [`RigSegments`]).
/// Its `Transform` is the segment's rest transform times its joint state
/// (§3); Bevy's hierarchy composes them.
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq, Eq)]
#[reflect(Component)]
#[relationship(relationship_target = RigSegments)]
pub struct SegmentOf {
    /// The animal.
    #[relationship]
    pub animal: Entity,
    /// Which segment.
    pub segment: SegmentId,
}

/// The segment entities of an animal, in [`SegmentId`] order (they are
/// spawned in that order).
#[derive(Component, Reflect, Clone, Debug, Default, PartialEq, Eq)]
#[reflect(Component)]
#[relationship_target(relationship = SegmentOf)]
pub struct RigSegments(Vec<Entity>);

impl std::ops::Deref for RigSegments {
    type Target = [Entity];

    fn deref(&self) -> &[Entity] {
        &self.0
    }
}

/// An entity standing for a bone, muscle or stuffing (a relationship: the
/// animal holds [`RigParts`]), and its ellipsoids in the animal's ellipsoid
/// order.
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq, Eq)]
#[reflect(Component)]
#[relationship(relationship_target = RigParts)]
pub struct PartOf {
    /// The animal.
    #[relationship]
    pub animal: Entity,
    /// First ellipsoid index.
    pub first: u32,
    /// Number of ellipsoids (3, or 1 for stuffing).
    pub count: u32,
}

/// The bone, muscle and stuffing entities of an animal.
#[derive(Component, Reflect, Clone, Debug, Default, PartialEq, Eq)]
#[reflect(Component)]
#[relationship_target(relationship = PartOf)]
pub struct RigParts(Vec<Entity>);

impl std::ops::Deref for RigParts {
    type Target = [Entity];

    fn deref(&self) -> &[Entity] {
        &self.0
    }
}

/// The skin entity of an animal (a one-to-one relationship: the animal
/// holds [`RigSkin`]).
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq, Eq)]
#[reflect(Component)]
#[relationship(relationship_target = RigSkin)]
pub struct SkinOf(pub Entity);

/// An animal's skin entity, when it has a skin.
#[derive(Component, Reflect, Clone, Debug, PartialEq, Eq)]
#[reflect(Component)]
#[relationship_target(relationship = SkinOf)]
pub struct RigSkin(Entity);

impl RigSkin {
    /// The skin entity.
    pub fn entity(&self) -> Entity {
        self.0
    }
}

/// A bone as authored (rest state, in its segment).
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(Component)]
pub struct AuthoredBone(pub Bone);

/// A muscle as authored (attachments and rest state).
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(Component)]
pub struct AuthoredMuscle(pub Muscle);

/// A stuffing as authored.
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(Component)]
pub struct AuthoredStuffing(pub Stuffing);

/// The present shape of a part's ellipsoids in the animal frame (derived,
/// written every frame).
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component)]
pub struct PresentEllipsoids(pub Vec<PlacedEllipsoid>);

/// The skin entity's vertex data, as grown or baked: per vertex its
/// ellipsoid, anchor, virtual anchor and spring constants, and the edges
/// with their rest lengths, as contiguous arrays (authored).
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(Component)]
pub struct SkinVertices {
    /// The skin (shared with the asset until edited).
    #[reflect(ignore)]
    pub skin: Arc<Skin>,
    /// How it is drawn through a model's own vertices (a bound skin); `None`
    /// draws one vertex per point.
    #[reflect(ignore)]
    pub drawing: Option<Arc<crate::skin::mesh::Drawing>>,
    /// The model's own skin weights per point (a bound skin), for
    /// [`Skinning::LinearBlend`] and [`Skinning::DualQuaternion`].
    #[reflect(ignore)]
    pub weights: Option<Arc<Vec<crate::skin::blend::SegmentWeights>>>,
}

/// On a skin entity while its animal has [`Skinning::LinearBlend`] or
/// [`Skinning::DualQuaternion`]: the blend over its rest points (derived,
/// made when the mode is chosen).
#[derive(Component, Clone, Debug)]
pub struct BlendedSkin(pub crate::skin::blend::BlendSkinning);

/// The skin's moving state (derived): present positions, local positions in
/// the anchor ellipsoids, normals; and the mesh it writes.
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(Component)]
pub struct SkinMotion {
    /// Relaxation state.
    pub state: SkinState,
    /// The mesh written each frame.
    pub mesh: Handle<Mesh>,
    /// Its next positions and normals, gathered in
    /// [`FaunaStep::WriteMesh`](crate::FaunaStep::WriteMesh) and swapped
    /// into the mesh.
    #[reflect(ignore)]
    pub vertices: crate::skin::mesh::MeshVertices,
}

/// Plays a precomputed skin animation instead of relaxing (§4: "save the
/// skin and animate it by simply redrawing it"). Put it on the skin entity.
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(Component)]
pub struct BakedPlayback {
    /// The frames.
    #[reflect(ignore)]
    pub clip: Arc<crate::skin::motion::playback::BakedClip>,
    /// Playback time in seconds.
    pub time: f32,
    /// Playback speed (1 = real time).
    pub speed: f32,
}

impl BakedPlayback {
    /// Plays `clip` from the start at real-time speed.
    pub fn new(clip: Arc<crate::skin::motion::playback::BakedClip>) -> Self {
        Self {
            clip,
            time: 0.0,
            speed: 1.0,
        }
    }
}

/// Triggered on an animal once it is ready: built, and its ellipsoids and
/// skin placed for the first time (its bounds are known). Observe it with
/// `commands.entity(animal).observe(...)` or `app.add_observer(...)`.
#[derive(EntityEvent, Clone, Debug, PartialEq, Eq)]
pub struct AnimalReady {
    /// The animal.
    pub entity: Entity,
}

/// Triggered on an animal rebuilt after its asset was reloaded (an edited
/// part file, spec or model).
#[derive(EntityEvent, Clone, Debug, PartialEq, Eq)]
pub struct AnimalReloaded {
    /// The animal.
    pub entity: Entity,
}

/// Triggered on an animal whose asset failed to load or reload, with the
/// located message (also kept in its [`AnimalLoadError`]).
#[derive(EntityEvent, Clone, Debug, PartialEq, Eq)]
pub struct AnimalLoadFailed {
    /// The animal.
    pub entity: Entity,
    /// `file:line:col: problem`.
    pub message: String,
}

/// Marks an animal whose [`AnimalReady`] was triggered.
#[derive(Component, Clone, Copy, Debug, Default)]
pub(crate) struct ReadyAnnounced;
