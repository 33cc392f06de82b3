//! The skin on the GPU in an app (feature `render`): which skins move in
//! [`skin::gpu`](crate::skin::gpu)'s compute passes ([`Backend`]), and the
//! render-world systems that step them and write each one's mesh in place.
//!
//! Per frame only the anchor ellipsoids' matrices cross to the GPU; the
//! passes write positions and normals straight into the mesh's vertex
//! buffer (Bevy's mesh slab, given `STORAGE` usage), so the mesh asset is
//! not touched on the CPU. Its bounds come from the anatomy as for every
//! skin (the box of the present ellipsoids grown by the skin's reach).
//!
//! A skin stays on the CPU (and says why, once, at debug level) where the
//! passes do not cover it: jiggle, a baked or blended skin, a drawing map
//! (a model's mesh whose vertices are not the skin's points), a skin
//! following its model's blend, and the settings
//! [`GpuSkinData::supports`] refuses. While on the GPU the skin's
//! [`SkinMotion`] state is not moved (it holds where the skin was when it
//! went over): what reads it (the editor's brush, the debug layers'
//! anchors) sees that, and an animal switched back to [`Backend::Cpu`]
//! goes on from there. Level of detail does not slow a GPU skin (it moves
//! every frame).

use super::components::*;
use super::{FaunaSettings, FaunaStep};
use crate::skin::gpu::{GpuRelax, GpuSkinBuffers, GpuSkinData, MeshLayout};
use bevy::app::{App, Plugin};
use bevy::asset::{AssetId, Assets};
use bevy::ecs::intern::Interned;
use bevy::ecs::prelude::*;
use bevy::ecs::schedule::ScheduleLabel;
use bevy::mesh::Mesh;
use bevy::platform::collections::HashMap;
use bevy::prelude::{Deref, DerefMut};
use bevy::reflect::Reflect;
use bevy::render::mesh::allocator::{MeshAllocator, MeshAllocatorSettings};
use bevy::render::render_resource::BufferUsages;
use bevy::render::renderer::{RenderContext, RenderDevice, RenderGraph, RenderQueue};
use bevy::render::{Extract, ExtractSchedule, RenderApp};
use std::sync::Arc;

/// Where a skin's per-frame work runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Reflect)]
#[non_exhaustive]
pub enum Backend {
    /// On the CPU (the default): every setting, jiggle, level of detail,
    /// and the state readable every frame.
    #[default]
    Cpu,
    /// In compute passes on the render device, where the skin and its
    /// settings allow (else on the CPU).
    Gpu,
    /// The GPU where the app renders (a render device) and the skin allows,
    /// else the CPU. For now the same as [`Backend::Gpu`].
    Auto,
}

/// The backend for one animal, overriding [`FaunaSettings::backend`].
#[derive(Component, Reflect, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[reflect(Component)]
pub struct AnimalBackend(pub Backend);

/// On a skin entity whose per-frame work runs on the GPU (derived: put on
/// and taken off by the plugin): its packed tables and where it starts.
#[derive(Component, Clone, Debug)]
pub struct SkinOnGpu {
    data: Arc<GpuSkinData>,
    /// The state it started from (the CPU's at the switch).
    start: Arc<crate::skin::SkinState>,
    skin: Arc<crate::skin::Skin>,
    settings: crate::skin::RelaxSettings,
    layout: MeshLayout,
}

/// Decides each frame which skins run on the GPU.
pub(super) struct FaunaGpuPlugin {
    pub(super) schedule: Interned<dyn ScheduleLabel>,
}

/// Whether the app has a render world to run the passes in.
#[derive(Resource)]
struct GpuAvailable;

impl Plugin for FaunaGpuPlugin {
    fn build(&self, app: &mut App) {
        app.register_type::<AnimalBackend>()
            .register_type::<Backend>()
            .add_systems(self.schedule, choose_backend.in_set(FaunaStep::Reproject));
        let Some(render_app) = app.get_sub_app_mut(RenderApp) else {
            return;
        };
        render_app
            .init_resource::<GpuSkins>()
            .add_systems(ExtractSchedule, extract_gpu_skins)
            .add_systems(
                RenderGraph,
                run_gpu_skins.before(bevy::core_pipeline::schedule::camera_driver),
            );
        app.insert_resource(GpuAvailable);
    }

    fn finish(&self, app: &mut App) {
        if let Some(render_app) = app.get_sub_app_mut(RenderApp)
            && let Some(mut s) = render_app
                .world_mut()
                .get_resource_mut::<MeshAllocatorSettings>()
        {
            // The passes write the skin's vertices in the mesh slab.
            s.extra_buffer_usages |= BufferUsages::STORAGE;
        }
    }
}

/// A skin that could run on the GPU.
type Candidate<'a> = (
    Entity,
    &'a SkinOf,
    &'a SkinVertices,
    &'a SkinMotion,
    Option<&'a SkinOnGpu>,
    Has<SkinJiggle>,
    Has<BakedPlayback>,
    Has<BlendedSkin>,
);

/// Puts [`SkinOnGpu`] on the skins whose backend is the GPU and that the
/// passes cover, and takes it off the others.
#[expect(clippy::too_many_arguments, reason = "a system's parameters")]
fn choose_backend(
    skins: Query<Candidate>,
    animals: Query<Option<&AnimalBackend>>,
    overrides: Query<&AnimalRelax>,
    settings: Res<FaunaSettings>,
    meshes: Res<Assets<Mesh>>,
    available: Option<Res<GpuAvailable>>,
    mut packed: Local<Packed>,
    mut commands: Commands,
) {
    packed.retain(|_, (skin, _)| skin.strong_count() > 0);
    for (e, of, v, m, on, jiggles, baked, blended) in &skins {
        let backend = animals
            .get(of.0)
            .ok()
            .flatten()
            .map_or(settings.backend, |b| b.0);
        let relax = settings.relax_for(of.0, &overrides);
        let wanted = available.is_some()
            && backend != Backend::Cpu
            && !(jiggles || baked || blended)
            && v.drawing.is_none()
            && GpuSkinData::supports(relax).is_ok();
        match (wanted, on) {
            (true, Some(g)) if Arc::ptr_eq(&g.skin, &v.skin) && g.settings == *relax => {}
            (true, _) => {
                let layout = meshes
                    .get(&m.mesh)
                    .and_then(|mesh| layout_of(mesh, v.skin.len()));
                match (packed.of(&v.skin), layout) {
                    (Ok(data), Some(layout)) => {
                        bevy::log::debug!("skin {e} moves on the GPU ({} points)", data.len());
                        commands.entity(e).try_insert(SkinOnGpu {
                            data,
                            start: Arc::new(m.state.clone()),
                            skin: v.skin.clone(),
                            settings: relax.clone(),
                            layout,
                        });
                    }
                    (Err(_), _) => {
                        // (Said once per skin, when it was packed.)
                        if on.is_some() {
                            commands.entity(e).try_remove::<SkinOnGpu>();
                        }
                    }
                    (_, None) => {
                        if on.is_some() {
                            commands.entity(e).try_remove::<SkinOnGpu>();
                        }
                    }
                }
            }
            (false, Some(_)) => {
                commands.entity(e).try_remove::<SkinOnGpu>();
            }
            (false, None) => {}
        }
    }
}

/// A skin's packed tables, or why the passes cannot move it.
type PackedSkin = Result<Arc<GpuSkinData>, crate::skin::gpu::GpuError>;

/// Each skin's packed tables, made once and shared by every animal
/// wearing it (so they move in one herd), or why it stays on the CPU
/// (said once, at debug level): by the skin's address, with a weak
/// reference to tell a freed skin's reused address.
#[derive(Default, Deref, DerefMut)]
struct Packed(HashMap<usize, (std::sync::Weak<crate::skin::Skin>, PackedSkin)>);

impl Packed {
    fn of(&mut self, skin: &Arc<crate::skin::Skin>) -> PackedSkin {
        let key = Arc::as_ptr(skin) as usize;
        if let Some((weak, data)) = self.get(&key)
            && weak.upgrade().is_some_and(|s| Arc::ptr_eq(&s, skin))
        {
            return data.clone();
        }
        let data = GpuSkinData::new(skin).map(Arc::new);
        if let Err(why) = &data {
            bevy::log::debug!("a skin of {} points stays on the CPU: {why}", skin.len());
        }
        self.insert(key, (Arc::downgrade(skin), data.clone()));
        data
    }
}

/// Where a mesh of `points` vertices keeps its positions and normals in
/// the slab (its attributes interleaved in id order), in floats; `None`
/// for a mesh the passes cannot write (another vertex count, no normals).
fn layout_of(mesh: &Mesh, points: usize) -> Option<MeshLayout> {
    if mesh.count_vertices() != points {
        return None;
    }
    let (mut at, mut position, mut normal) = (0u64, None, None);
    for (attribute, _) in mesh.attributes() {
        if attribute.id == Mesh::ATTRIBUTE_POSITION.id {
            position = Some(at);
        } else if attribute.id == Mesh::ATTRIBUTE_NORMAL.id {
            normal = Some(at);
        }
        at += attribute.format.size();
    }
    let f = |bytes: u64| bytes.is_multiple_of(4).then_some((bytes / 4) as u32);
    Some(MeshLayout {
        stride: f(at)?,
        position: f(position?)?,
        normal: f(normal?)?,
    })
}

/// One GPU skin as the render world gets it each frame.
struct Extracted {
    on: SkinOnGpu,
    mesh: AssetId<Mesh>,
    frames: Vec<[f32; 4]>,
}

/// Skins that move in one herd: the same packed skin and the same
/// settings (what the passes read per herd).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
struct HerdKey {
    skin: usize,
    iterations: u32,
    gauss_seidel: bool,
    over_relaxation: u32,
    wrinkles: bool,
}

impl HerdKey {
    fn of(on: &SkinOnGpu) -> Self {
        let s = &on.settings;
        Self {
            skin: Arc::as_ptr(&on.data) as usize,
            iterations: s.iterations,
            gauss_seidel: s.order == crate::skin::SweepOrder::GaussSeidel,
            over_relaxation: s.over_relaxation.to_bits(),
            wrinkles: s.wrinkles,
        }
    }
}

/// One herd's buffers and who is in it, in order (each with the state it
/// started from on the GPU).
struct Herd {
    members: Vec<(Entity, Arc<crate::skin::SkinState>)>,
    buffers: GpuSkinBuffers,
}

/// The render world's GPU skins: the pipelines, this frame's skins (by
/// skin entity of the main world) and the herds they move in.
#[derive(Resource, Default)]
struct GpuSkins {
    relax: Option<GpuRelax>,
    frame: HashMap<Entity, Extracted>,
    herds: HashMap<HerdKey, Herd>,
}

/// Each GPU skin's matrices for this frame, from its animal's placed
/// ellipsoids.
fn extract_gpu_skins(
    skins: Extract<Query<(Entity, &SkinOnGpu, &SkinOf, &SkinMotion)>>,
    rigs: Extract<Query<&RigState>>,
    mut gpu: ResMut<GpuSkins>,
) {
    gpu.frame.clear();
    for (e, on, of, m) in &skins {
        let Some(ellipsoids) = rigs.get(of.0).ok().and_then(|r| r.placed_ellipsoids()) else {
            continue;
        };
        gpu.frame.insert(
            e,
            Extracted {
                on: on.clone(),
                mesh: m.mesh.id(),
                frames: on.data.frames(ellipsoids),
            },
        );
    }
}

/// Steps every herd of GPU skins (one dispatch per pass for all of a
/// herd) and writes each skin's mesh, before the cameras draw. A herd
/// whose members changed is made again, each animal that stays keeping
/// its state.
fn run_gpu_skins(
    mut ctx: RenderContext,
    mut gpu: ResMut<GpuSkins>,
    allocator: Res<MeshAllocator>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
) {
    let gpu = &mut *gpu;
    let device = device.wgpu_device();
    let relax = gpu.relax.get_or_insert_with(|| GpuRelax::new(device));
    // This frame's herds, members in entity order.
    let mut wanted: HashMap<HerdKey, Vec<Entity>> = HashMap::default();
    for (e, x) in &gpu.frame {
        wanted.entry(HerdKey::of(&x.on)).or_default().push(*e);
    }
    gpu.herds.retain(|k, _| wanted.contains_key(k));
    let encoder = ctx.command_encoder();
    for (key, mut members) in wanted {
        members.sort_unstable();
        let frame = &gpu.frame;
        let same = gpu.herds.get(&key).is_some_and(|h| {
            h.members.len() == members.len()
                && h.members
                    .iter()
                    .zip(&members)
                    .all(|((e, start), m)| e == m && Arc::ptr_eq(start, &frame[m].on.start))
        });
        if !same {
            let first = &frame[&members[0]].on;
            let starts: Vec<&crate::skin::SkinState> =
                members.iter().map(|m| &*frame[m].on.start).collect();
            let buffers = GpuSkinBuffers::new(
                device,
                relax,
                &first.data,
                &first.skin,
                &starts,
                &first.settings,
            );
            // Who was in the old herd goes on from where it was.
            if let Some(old) = gpu.herds.get(&key) {
                for (to, m) in members.iter().enumerate() {
                    let from = old
                        .members
                        .iter()
                        .position(|(e, start)| e == m && Arc::ptr_eq(start, &frame[m].on.start));
                    if let Some(from) = from {
                        buffers.copy_animal(encoder, &old.buffers, from as u32, to as u32);
                    }
                }
            }
            let members = members
                .iter()
                .map(|m| (*m, frame[m].on.start.clone()))
                .collect();
            gpu.herds.insert(key, Herd { members, buffers });
        }
        let Some(herd) = gpu.herds.get_mut(&key) else {
            continue;
        };
        let frames: Vec<[f32; 4]> = herd
            .members
            .iter()
            .flat_map(|(e, _)| frame[e].frames.iter().copied())
            .collect();
        herd.buffers.write_frames(&queue, &frames);
        herd.buffers.encode(relax, encoder);
        for (animal, (e, _)) in herd.members.iter().enumerate() {
            let x = &frame[e];
            let Some(slice) = allocator.mesh_vertex_slice(&x.mesh) else {
                continue;
            };
            herd.buffers.encode_mesh_write(
                device,
                relax,
                encoder,
                animal as u32,
                slice.buffer,
                slice.range.start,
                x.on.layout,
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::asset::RenderAssetUsages;
    use bevy::mesh::PrimitiveTopology;

    /// The slab layout read from a mesh's attributes: position, normal,
    /// then the others, interleaved in id order (a coat's colours after
    /// the UVs).
    #[test]
    fn the_layout_follows_the_attributes_in_id_order() {
        let mesh = |color: bool| {
            let mut m = Mesh::new(PrimitiveTopology::TriangleList, RenderAssetUsages::all())
                .with_inserted_attribute(Mesh::ATTRIBUTE_UV_0, vec![[0.0f32; 2]; 3])
                .with_inserted_attribute(Mesh::ATTRIBUTE_NORMAL, vec![[0.0f32; 3]; 3])
                .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, vec![[0.0f32; 3]; 3]);
            if color {
                m.insert_attribute(Mesh::ATTRIBUTE_COLOR, vec![[0.0f32; 4]; 3]);
            }
            m
        };
        let plain = layout_of(&mesh(false), 3).unwrap();
        assert_eq!((plain.stride, plain.position, plain.normal), (8, 0, 3));
        let coat = layout_of(&mesh(true), 3).unwrap();
        assert_eq!((coat.stride, coat.position, coat.normal), (12, 0, 3));
        // Another vertex count than the skin's points: not writable.
        assert!(layout_of(&mesh(false), 4).is_none());
        let no_normals = Mesh::new(PrimitiveTopology::TriangleList, RenderAssetUsages::all())
            .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, vec![[0.0f32; 3]; 3]);
        assert!(layout_of(&no_normals, 3).is_none());
    }

    /// A skin is packed once and shared (the animals wearing it make one
    /// herd); a skin the passes cannot move is refused once and stays
    /// refused; a freed skin's entry goes with it.
    #[test]
    fn skins_are_packed_once_and_refusals_kept() {
        let (_, skin) = crate::test_util::two_armed_skin();
        let skin = Arc::new(skin);
        let mut packed = Packed::default();
        let a = packed.of(&skin).unwrap();
        let b = packed.of(&skin).unwrap();
        assert!(Arc::ptr_eq(&a, &b));
        let mut following = (*skin).clone();
        following.follow = vec![(0, 0.5)];
        let following = Arc::new(following);
        assert!(packed.of(&following).is_err());
        assert!(packed.of(&following).is_err());
        assert_eq!(packed.len(), 2);
        drop(following);
        packed.retain(|_, (skin, _)| skin.strong_count() > 0);
        assert_eq!(packed.len(), 1);
    }

    /// Through Bevy, headless on the render device (lavapipe here; skipped
    /// where there is none, unless `FAUNA_GPU_TESTS=require`): three cats
    /// and the two-armed structure with `Backend::Gpu`, each held in its
    /// own pose. The cats move as one herd (one dispatch per pass), the
    /// structure in its own; every skin's GPU state, read back from the
    /// render world, ends within 1e-4 of the diagonal of the CPU's skin
    /// relaxed as many frames in the same pose; and when a cat leaves, the
    /// herd is made again with the other two where they were.
    #[test]
    fn gpu_skins_in_an_app_move_in_herds_and_match_the_cpu() {
        use crate::prelude::*;
        use bevy::prelude::{
            App, AssetPlugin, DefaultPlugins, PluginGroup, Transform, WindowPlugin,
        };
        if crate::skin::gpu::request_device().is_err() {
            assert!(
                std::env::var("FAUNA_GPU_TESTS").as_deref() != Ok("require"),
                "FAUNA_GPU_TESTS=require and no device"
            );
            eprintln!("skipped: no GPU device");
            return;
        }
        let mut app = App::new();
        app.add_plugins((
            DefaultPlugins
                .set(AssetPlugin {
                    file_path: concat!(env!("CARGO_MANIFEST_DIR"), "/assets").into(),
                    ..Default::default()
                })
                .set(WindowPlugin {
                    primary_window: None,
                    exit_condition: bevy::window::ExitCondition::DontExit,
                    ..Default::default()
                })
                .disable::<bevy::winit::WinitPlugin>()
                // The render world stays a sub-app the test can read.
                .disable::<bevy::render::pipelined_rendering::PipelinedRenderingPlugin>(),
            FaunaPlugins::default(),
        ));
        let relax = crate::skin::RelaxSettings {
            sleep: 0.0,
            ..Default::default()
        };
        {
            let mut s = app.world_mut().resource_mut::<FaunaSettings>();
            s.backend = Backend::Gpu;
            s.relax = relax.clone();
        }
        let assets = app.world().resource::<bevy::asset::AssetServer>().clone();
        let cat = assets.load("animals/cat/cat.animal.ron");
        let arms = assets.load("animals/two_armed/two_armed.animal.ron");
        let animals: Vec<Entity> = [&cat, &cat, &cat, &arms]
            .iter()
            .enumerate()
            .map(|(i, h)| {
                app.world_mut()
                    .spawn((
                        Animal((*h).clone()),
                        Transform::from_xyz(3.0 * i as f32, 0.0, 0.0),
                    ))
                    .id()
            })
            .collect();
        app.finish();
        app.cleanup();
        // Until every animal is built, then each held in a pose of its own.
        let mut built = false;
        for _ in 0..600 {
            app.update();
            if animals
                .iter()
                .all(|e| app.world().get::<AnimalRig>(*e).is_some())
            {
                built = true;
                break;
            }
        }
        assert!(built, "the animals did not load");
        for (k, e) in animals.iter().enumerate() {
            let rig = app.world().get::<AnimalRig>(*e).unwrap().anatomy.clone();
            let mut pose = rig.rest_pose();
            for (j, joint) in rig.tree.joints().enumerate() {
                let angle = 0.3 * ((j + k) % 3) as f32;
                pose.set(joint, bevy::math::Quat::from_rotation_x(angle));
            }
            app.world_mut().entity_mut(*e).insert(AnimalPose(pose));
        }
        let skin_of = |app: &App, e: Entity| app.world().get::<RigSkin>(e).unwrap().entity();
        let frames = 40;
        for _ in 0..frames {
            app.update();
        }
        // Every skin went over to the GPU.
        for e in &animals {
            let s = skin_of(&app, *e);
            assert!(
                app.world().get::<SkinOnGpu>(s).is_some(),
                "{e} stayed on the CPU"
            );
        }
        let check = |app: &mut App, animals: &[Entity]| {
            let render = app.sub_app(RenderApp).world();
            let gpu = render.resource::<GpuSkins>();
            let device = render.resource::<RenderDevice>().wgpu_device().clone();
            let queue = render.resource::<RenderQueue>();
            let mut sizes: Vec<usize> = gpu.herds.values().map(|h| h.members.len()).collect();
            sizes.sort_unstable();
            for e in animals {
                let s = skin_of(app, *e);
                let (herd, animal) = gpu
                    .herds
                    .values()
                    .find_map(|h| {
                        let at = h.members.iter().position(|(m, _)| *m == s)?;
                        Some((h, at as u32))
                    })
                    .expect("the skin is in a herd");
                let (positions, _) = herd.buffers.read_back(&device, queue, animal).unwrap();
                // The CPU's skin relaxed over as many frames in the same pose.
                let v = app.world().get::<SkinVertices>(s).unwrap();
                let rig = app.world().get::<RigState>(*e).unwrap();
                let anatomy = &app.world().get::<AnimalRig>(*e).unwrap().anatomy;
                let ellipsoids = rig.placed_ellipsoids().unwrap();
                let mut cpu = crate::skin::SkinState::new(&v.skin, anatomy);
                for _ in 0..200 {
                    cpu.step(&v.skin, ellipsoids, &relax);
                }
                let (lo, hi) = crate::skin::point_bounds(&v.skin.rest_positions);
                let apart = positions
                    .iter()
                    .zip(&cpu.positions)
                    .map(|(g, c)| g.distance(*c))
                    .fold(0.0f32, f32::max)
                    / (hi - lo).length();
                assert!(positions.iter().all(|p| p.is_finite()));
                assert!(apart < 1e-4, "{e}: {apart:e} of the diagonal");
            }
            sizes
        };
        assert_eq!(check(&mut app, &animals), vec![1, 3]);
        // A cat leaves: its herd is made again, the other two where they were.
        app.world_mut().despawn(animals[1]);
        for _ in 0..3 {
            app.update();
        }
        let left = [animals[0], animals[2], animals[3]];
        assert_eq!(check(&mut app, &left), vec![1, 2]);
    }
}
