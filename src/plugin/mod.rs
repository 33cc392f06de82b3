//! The Bevy face of the crate: [`FaunaPlugins`], a plugin group whose
//! members all run in one schedule, and its public system sets.
//!
//! - [`spawn::FaunaAssetPlugin`]: the `.animal.ron` asset, and the entities
//!   built for each [`Animal`](components::Animal) once its asset is ready.
//! - [`rig::FaunaRigPlugin`]: every frame, joint pose → segment frames →
//!   muscle reshaping (eq. 1–3) → ellipsoid matrices (§3.1).
//! - [`skin::FaunaSkinPlugin`]: every frame, reproject → relax (eq. 16–17)
//!   → store local → normals → mesh (§3.8).
//! - [`scene::FaunaScenePlugin`] (feature `gltf`): a glTF scene spawned
//!   the Bevy way, taken over by [`scene::AnatomySkin`].
//! - [`debug::FaunaDebugPlugin`] (feature `render`, opt in): the paper's
//!   display layers.

pub mod components;
#[cfg(feature = "render")]
pub mod debug;
pub mod detail;
#[cfg(feature = "render")]
mod gpu;
#[cfg(feature = "render")]
pub mod material;
pub mod rig;
#[cfg(feature = "gltf")]
pub mod scene;
pub mod skin;
pub mod spawn;

use crate::skin::RelaxSettings;
use bevy::app::{AnimationSystems, App, Plugin, PluginGroup, PluginGroupBuilder, PostUpdate};
use bevy::ecs::intern::Interned;
use bevy::ecs::prelude::*;
use bevy::ecs::schedule::ScheduleLabel;
use bevy::reflect::Reflect;
use bevy::transform::TransformSystems;
use components::AnimalRelax;

/// Every bevy_fauna plugin, all running their per-frame work in one
/// schedule (default `PostUpdate`: after Bevy's animation, around
/// transform propagation, before the mesh is extracted for rendering).
///
/// Needs Bevy's `AssetPlugin` and, to play clips, `AnimationPlugin` (both
/// in `DefaultPlugins`).
///
/// # Example
///
/// An animal from its spec, and a rigged glTF scene spawned the Bevy way
/// and taken over (feature `gltf`):
///
/// ```no_run
/// # use bevy::prelude::*;
/// # use bevy::world_serialization::WorldAssetRoot;
/// # use bevy_fauna::prelude::*;
/// App::new()
///     .add_plugins((DefaultPlugins, FaunaPlugins::default()))
///     .add_systems(Startup, |mut commands: Commands, assets: Res<AssetServer>| {
///         commands.spawn(Animal(assets.load("models/husky.animal.ron")));
///         commands.spawn((
///             WorldAssetRoot(assets.load(GltfAssetLabel::Scene(0).from_asset("models/Husky.gltf"))),
///             AnatomySkin,
///             Transform::from_xyz(2.0, 0.0, 0.0),
///         ));
///     })
///     .run();
/// ```

#[derive(Clone, Copy, Debug)]
pub struct FaunaPlugins {
    schedule: Interned<dyn ScheduleLabel>,
    #[cfg_attr(
        not(feature = "render"),
        expect(dead_code, reason = "the debug layers need feature `render`")
    )]
    debug: bool,
}

impl Default for FaunaPlugins {
    fn default() -> Self {
        Self::new(PostUpdate)
    }
}

impl FaunaPlugins {
    /// The plugins, with their per-frame systems in `schedule`.
    pub fn new(schedule: impl ScheduleLabel) -> Self {
        Self {
            schedule: schedule.intern(),
            debug: false,
        }
    }

    /// Also adds [`debug::FaunaDebugPlugin`] (the display layers; needs a
    /// renderer) in the same schedule.
    #[cfg(feature = "render")]
    pub fn with_debug_layers(mut self) -> Self {
        self.debug = true;
        self
    }
}

impl PluginGroup for FaunaPlugins {
    fn build(self) -> PluginGroupBuilder {
        let s = self.schedule;
        let group = PluginGroupBuilder::start::<Self>()
            .add(FaunaSetsPlugin { schedule: s })
            .add(spawn::FaunaAssetPlugin)
            .add(rig::FaunaRigPlugin { schedule: s })
            .add(skin::FaunaSkinPlugin { schedule: s });
        #[cfg(feature = "gltf")]
        let group = group.add(scene::FaunaScenePlugin { schedule: s });
        #[cfg(feature = "render")]
        let group = if self.debug {
            group.add(debug::FaunaDebugPlugin { schedule: s })
        } else {
            group
        };
        group
    }
}

/// The plugin's coarse system sets, chained in this order in the group's
/// schedule; each holds its fine steps ([`FaunaStep`]), chained too:
///
/// 1. [`FaunaSystems::First`] — nothing of the crate's; for user systems
///    that must see the pose before the rig does.
/// 2. [`FaunaSystems::Rig`] — [`FaunaStep::Pose`], [`FaunaStep::Frames`],
///    [`FaunaStep::Muscles`], [`FaunaStep::Ellipsoids`]. After Bevy's
///    animation (which writes the segment transforms), before transform
///    propagation.
/// 3. [`FaunaSystems::Skin`] — [`FaunaStep::Reproject`],
///    [`FaunaStep::Relax`], [`FaunaStep::StoreLocal`], [`FaunaStep::Jiggle`].
/// 4. [`FaunaSystems::Mesh`] — [`FaunaStep::Normals`],
///    [`FaunaStep::WriteMesh`].
/// 5. [`FaunaSystems::Last`] — the debug layers; user systems that read the
///    finished skin.
///
/// Sets 3–5 run after transform propagation. Animals are processed in
/// parallel on Bevy's compute task pool.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FaunaSystems {
    /// Before the rig.
    First,
    /// Pose, frames, muscles, ellipsoids.
    Rig,
    /// Skin motion.
    Skin,
    /// Normals and the mesh.
    Mesh,
    /// After everything.
    Last,
}

/// The fine steps inside [`FaunaSystems`], in the order they run.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum FaunaStep {
    /// An [`AnimalPose`](components::AnimalPose) that changed is written to
    /// the segment transforms.
    Pose,
    /// Each segment's frame in the animal frame, from the segment
    /// transforms (rest × joint state, §3).
    Frames,
    /// Muscle reshaping (eq. 1–3).
    Muscles,
    /// Every ellipsoid's world matrix and its inverse (§3.1), also copied to
    /// each part entity's
    /// [`PresentEllipsoids`](components::PresentEllipsoids).
    Ellipsoids,
    /// Before the skin moves: how each skin is moved this frame (relaxed,
    /// linear-blend skinned, its level of detail, whether it jiggles).
    Reproject,
    /// A relaxing skin's whole step in one pass per skin, so its points stay
    /// in cache: each point's last local position mapped to the animal
    /// frame by its ellipsoid's new matrix (§3.8), spring relaxation, N
    /// iterations (eq. 16–17), the new positions stored back in the
    /// ellipsoid frames, and (without jiggle) the normals. Or baked
    /// playback, or linear-blend skinning.
    Relax,
    /// After the skin moved and its state was stored for the next frame
    /// (nothing of the crate's: stored within [`FaunaStep::Relax`]'s pass).
    StoreLocal,
    /// The displayed skin set swinging about the relaxed one, where jiggle
    /// is on ([`crate::skin::motion::jiggle`]).
    Jiggle,
    /// Vertex normals of skins that jiggle (the others' came with
    /// [`FaunaStep::Relax`]'s pass).
    Normals,
    /// Positions and normals written into the skin mesh in place.
    WriteMesh,
}

/// Global settings.
#[derive(Resource, Reflect, Clone, Debug)]
#[reflect(Resource)]
pub struct FaunaSettings {
    /// Relaxation settings for animals without an [`AnimalRelax`].
    pub relax: RelaxSettings,
    /// Level of detail by screen size for animals without an
    /// [`detail::AnimalLod`] (`None`, the default: every animal relaxes
    /// fully, seen or not).
    pub lod: Option<detail::LevelOfDetail>,
    /// Whether a skin with no material of its own (the model's, or the
    /// user's `SkinMaterial`) gets the plugin's default `StandardMaterial`
    /// (feature `render`; default true). Off, the skin has only its
    /// `Mesh3d`, for a material the app adds itself.
    pub default_material: bool,
    /// Jiggle (secondary motion, [`crate::skin::motion::jiggle`]) for
    /// animals without an [`AnimalJiggle`](components::AnimalJiggle); off by
    /// default, the paper's quasi-static skin.
    pub jiggle: bool,
    /// Muscle reflexes for animals without an
    /// [`AnimalReflex`](components::AnimalReflex): each muscle tenses while
    /// it shortens ([`crate::anatomy::reflex_activation`]), on top of its
    /// [`MuscleActivation`](crate::animation::MuscleActivation); off by default.
    pub reflex: bool,
    /// With fewer relaxing skins than the compute pool has threads (one
    /// large animal alone), a skin of at least this many points shares each
    /// of its sweeps among the threads
    /// ([`SkinState::relax_on`](crate::skin::SkinState::relax_on); the
    /// same skin bit for bit). Default
    /// [`SHARED_SWEEP_POINTS`](crate::skin::SHARED_SWEEP_POINTS); `usize::MAX`
    /// never shares. (Bevy's default pools give a 2-core machine's compute
    /// pool one thread: nothing is shared there.)
    pub shared_sweep_points: usize,
    /// Where skins without an
    /// [`AnimalBackend`](components::AnimalBackend) move (feature
    /// `render`): on the CPU, or in compute passes on the render device,
    /// writing the mesh in place ([`Backend`](components::Backend); by
    /// default [`Backend::Auto`](components::Backend::Auto): the GPU on a
    /// hardware GPU, else the CPU).
    #[cfg(feature = "render")]
    pub backend: components::Backend,
}

impl Default for FaunaSettings {
    fn default() -> Self {
        Self {
            relax: RelaxSettings::default(),
            lod: None,
            default_material: true,
            jiggle: false,
            reflex: false,
            shared_sweep_points: crate::skin::SHARED_SWEEP_POINTS,
            #[cfg(feature = "render")]
            backend: components::Backend::Auto,
        }
    }
}

impl FaunaSettings {
    /// The relaxation settings of `animal`: its [`AnimalRelax`], or these.
    pub(crate) fn relax_for<'a>(
        &'a self,
        animal: Entity,
        overrides: &'a Query<&AnimalRelax>,
    ) -> &'a RelaxSettings {
        overrides.get(animal).map_or(&self.relax, |r| &r.0)
    }
}

/// Orders the sets in the group's schedule.
struct FaunaSetsPlugin {
    schedule: Interned<dyn ScheduleLabel>,
}

impl Plugin for FaunaSetsPlugin {
    fn build(&self, app: &mut App) {
        use FaunaStep::*;
        let s = self.schedule;
        app.init_resource::<FaunaSettings>()
            .register_type::<FaunaSettings>()
            .register_type::<detail::AnimalLod>()
            .register_type::<detail::SkinDetail>();
        app.configure_sets(
            s,
            (
                FaunaSystems::First,
                FaunaSystems::Rig,
                FaunaSystems::Skin,
                FaunaSystems::Mesh,
                FaunaSystems::Last,
            )
                .chain()
                .after(AnimationSystems),
        )
        .configure_sets(s, FaunaSystems::Rig.before(TransformSystems::Propagate))
        .configure_sets(
            s,
            (FaunaSystems::Skin, FaunaSystems::Mesh, FaunaSystems::Last)
                .after(TransformSystems::Propagate),
        )
        .configure_sets(
            s,
            (Pose, Frames, Muscles, Ellipsoids)
                .chain()
                .in_set(FaunaSystems::Rig),
        )
        .configure_sets(
            s,
            (Reproject, Relax, StoreLocal, Jiggle)
                .chain()
                .in_set(FaunaSystems::Skin),
        )
        .configure_sets(s, (Normals, WriteMesh).chain().in_set(FaunaSystems::Mesh));
        // The skins' meshes and bounds are written before Bevy computes
        // bounds and visibility from them (same frame).
        #[cfg(feature = "render")]
        app.configure_sets(
            s,
            FaunaSystems::Mesh.before(bevy::camera::visibility::VisibilitySystems::CalculateBounds),
        );
    }
}
