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
//! A model's own mesh (a spec's `model:` skin: its follow terms, its
//! vertices drawn through a map to the points) moves there as a grown
//! skin does. A skin stays on the CPU (and says why, once, at debug level)
//! where the passes do not cover it: jiggle, a baked or blended skin, a
//! taken-over glTF scene (its primitives are written on the CPU, each in
//! its own frame), and the settings [`GpuSkinData::supports`] refuses;
//! and while what draws the skin's CPU state is on (the wireframe and
//! anchors display layers: every skin comes back to the CPU; the editor
//! puts the animal it edits on the CPU). While on the GPU the skin's
//! [`SkinMotion`] state is not moved (it holds where the skin was when it
//! went over), and an animal switched back to [`Backend::Cpu`] goes on
//! from there. Level of detail's waits hold for a GPU skin as for a
//! CPU one (unseen, or not its turn: its passes and mesh write wait); its
//! fewer iterations for a small skin on screen do not (a herd runs one
//! count).

use super::components::*;
use super::{FaunaSettings, FaunaStep};
use crate::skin::gpu::{GpuRelax, GpuSkinBuffers, GpuSkinData, GpuTimer, MeshLayout, MeshWrite};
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
    /// On the CPU: every setting, jiggle, level of detail, and the state
    /// readable every frame.
    Cpu,
    /// In compute passes on the render device, where the device's limits,
    /// the skin and its settings allow (else on the CPU), a software
    /// adapter included.
    Gpu,
    /// The default: the GPU where the app renders on a hardware GPU whose
    /// limits fit the passes ([`GpuSkinData::fits_device`]) and the skin
    /// and its settings allow, else the CPU. A software adapter (Mesa's
    /// lavapipe, WARP: `wgpu::DeviceType::Cpu`) runs the passes on the
    /// CPU's own cores, far slower than the CPU path's SIMD sweeps: there
    /// it is the CPU.
    #[default]
    Auto,
}

/// What the GPU skins cost, measured in the render world every frame they
/// move and readable from the main world (a resource in both: the same
/// shared figures). Also in Bevy's `DiagnosticsStore` as
/// [`GpuSkinCost::RENDER_CPU`] and [`GpuSkinCost::GPU`].
#[derive(Resource, Clone, Debug, Default)]
pub struct GpuSkinCost(Arc<std::sync::Mutex<Option<GpuSkinFrame>>>);

/// One frame's [`GpuSkinCost`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GpuSkinFrame {
    /// The render world's CPU time for the GPU skins, in milliseconds:
    /// their extraction, the matrices made and written, every herd's
    /// passes and mesh writes recorded.
    pub render_cpu_ms: f64,
    /// The device's time running the passes and mesh writes of an earlier
    /// frame (timestamp queries read back without waiting, so a figure
    /// comes every frame or two), in milliseconds; `None` where this frame
    /// brought none or the device has no timestamp queries.
    pub gpu_ms: Option<f64>,
    /// How many skins moved on the GPU (those waiting under level of
    /// detail left out).
    pub skins: usize,
    /// How many of their meshes were written (a mesh not yet in Bevy's
    /// slabs is not).
    pub written: usize,
    /// Counts the frames recorded (a new figure has a new number).
    pub frame: u64,
}

impl GpuSkinCost {
    /// [`GpuSkinFrame::render_cpu_ms`] in Bevy's diagnostics.
    pub const RENDER_CPU: bevy::diagnostic::DiagnosticPath =
        bevy::diagnostic::DiagnosticPath::const_new("fauna/gpu_skin/render_cpu_ms");
    /// [`GpuSkinFrame::gpu_ms`] in Bevy's diagnostics.
    pub const GPU: bevy::diagnostic::DiagnosticPath =
        bevy::diagnostic::DiagnosticPath::const_new("fauna/gpu_skin/gpu_ms");

    /// The last frame measured, if the GPU skins ever moved.
    pub fn last(&self) -> Option<GpuSkinFrame> {
        *self
            .0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn record(&self, render_cpu_ms: f64, gpu_ms: Option<f64>, skins: usize, written: usize) {
        let mut last = self
            .0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let frame = last.map_or(0, |l| l.frame + 1);
        *last = Some(GpuSkinFrame {
            render_cpu_ms,
            gpu_ms,
            skins,
            written,
            frame,
        });
    }
}

/// The render world's newest [`GpuSkinCost`] into Bevy's diagnostics.
fn publish_cost(
    cost: Res<GpuSkinCost>,
    mut seen: Local<Option<u64>>,
    mut diagnostics: bevy::diagnostic::Diagnostics,
) {
    let Some(last) = cost.last() else {
        return;
    };
    if *seen == Some(last.frame) {
        return;
    }
    *seen = Some(last.frame);
    diagnostics.add_measurement(&GpuSkinCost::RENDER_CPU, || last.render_cpu_ms);
    if let Some(ms) = last.gpu_ms {
        diagnostics.add_measurement(&GpuSkinCost::GPU, || ms);
    }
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

/// What [`choose_backend`] asks of the app: a render world, its device and
/// adapter, and the display layers shown.
#[derive(bevy::ecs::system::SystemParam)]
struct Offer<'w> {
    available: Option<Res<'w, GpuAvailable>>,
    device: Option<Res<'w, RenderDevice>>,
    adapter: Option<Res<'w, bevy::render::renderer::RenderAdapterInfo>>,
    layers: Option<Res<'w, crate::debug::DisplayLayers>>,
}

/// What the render device offers the passes: whether they fit its limits,
/// and whether it is hardware (not a software adapter).
fn device_offers(
    device: Option<&RenderDevice>,
    adapter: Option<&bevy::render::renderer::RenderAdapterInfo>,
) -> (bool, bool) {
    let fits = device.is_some_and(|d| GpuSkinData::fits_device(&d.limits()).is_ok());
    let hardware = adapter.is_some_and(|a| a.device_type != wgpu::DeviceType::Cpu);
    (fits, hardware)
}

impl Plugin for FaunaGpuPlugin {
    fn build(&self, app: &mut App) {
        app.register_type::<AnimalBackend>()
            .register_type::<Backend>()
            .add_systems(self.schedule, choose_backend.in_set(FaunaStep::Reproject));
        let Some(render_app) = app.get_sub_app_mut(RenderApp) else {
            return;
        };
        let cost = GpuSkinCost::default();
        render_app
            .insert_resource(cost.clone())
            .init_resource::<GpuSkins>()
            .add_systems(ExtractSchedule, extract_gpu_skins)
            .add_systems(
                RenderGraph,
                run_gpu_skins.before(bevy::core_pipeline::schedule::camera_driver),
            );
        {
            use bevy::diagnostic::{Diagnostic, RegisterDiagnostic};
            app.register_diagnostic(Diagnostic::new(GpuSkinCost::RENDER_CPU).with_suffix("ms"))
                .register_diagnostic(Diagnostic::new(GpuSkinCost::GPU).with_suffix("ms"));
        }
        app.insert_resource(GpuAvailable)
            .insert_resource(cost)
            .add_systems(bevy::app::First, publish_cost);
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
    offer: Offer,
    mut packed: Local<Packed>,
    mut commands: Commands,
) {
    packed.forget_freed();
    let (fits, hardware) = device_offers(offer.device.as_deref(), offer.adapter.as_deref());
    // The wireframe and anchor layers draw the skin's CPU state.
    let shown = offer.layers.is_some_and(|l| l.wireframe || l.anchors);
    let available = offer.available;
    for (e, of, v, m, on, jiggles, baked, blended) in &skins {
        let backend = animals
            .get(of.0)
            .ok()
            .flatten()
            .map_or(settings.backend, |b| b.0);
        let relax = settings.relax_for(of.0, &overrides);
        // (A taken-over glTF scene's skin has no mesh of its own: its
        // primitives are written on the CPU, and `layout_of` finds none.)
        let on_device = match backend {
            Backend::Cpu => false,
            Backend::Gpu => true,
            Backend::Auto => hardware,
        };
        let wanted = available.is_some()
            && fits
            && on_device
            && !shown
            && !(jiggles || baked || blended)
            && GpuSkinData::supports(relax).is_ok();
        match (wanted, on) {
            (true, Some(g)) if Arc::ptr_eq(&g.skin, &v.skin) && g.settings == *relax => {}
            (true, _) => {
                let data = packed.of(&v.skin, v.drawing.as_ref());
                let layout = data.as_ref().ok().and_then(|d| {
                    meshes
                        .get(&m.mesh)
                        .and_then(|mesh| layout_of(mesh, d.vertices()))
                });
                match (data, layout) {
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

/// Each skin's packed tables (with the drawing it is drawn through), made
/// once and shared by every animal wearing it (so they move in one herd),
/// or why it stays on the CPU (said once, at debug level): by the skin's
/// and drawing's addresses, with weak references to tell a freed one's
/// reused address.
#[derive(Default, Deref, DerefMut)]
struct Packed(HashMap<(usize, usize), PackedEntry>);

/// A [`Packed`] entry: who it was made for, and the tables.
type PackedEntry = (
    std::sync::Weak<crate::skin::Skin>,
    Option<std::sync::Weak<crate::skin::mesh::Drawing>>,
    PackedSkin,
);

impl Packed {
    fn of(
        &mut self,
        skin: &Arc<crate::skin::Skin>,
        drawing: Option<&Arc<crate::skin::mesh::Drawing>>,
    ) -> PackedSkin {
        let key = (
            Arc::as_ptr(skin) as usize,
            drawing.map_or(0, |d| Arc::as_ptr(d) as usize),
        );
        if let Some((weak, drawn, data)) = self.get(&key)
            && weak.upgrade().is_some_and(|s| Arc::ptr_eq(&s, skin))
            && drawn.as_ref().and_then(std::sync::Weak::upgrade).as_ref() == drawing
        {
            return data.clone();
        }
        let data = GpuSkinData::new(skin)
            .and_then(|d| match drawing {
                Some(drawing) => d.with_drawing(drawing),
                None => Ok(d),
            })
            .map(Arc::new);
        if let Err(why) = &data {
            bevy::log::debug!("a skin of {} points stays on the CPU: {why}", skin.len());
        }
        self.insert(
            key,
            (
                Arc::downgrade(skin),
                drawing.map(Arc::downgrade),
                data.clone(),
            ),
        );
        data
    }

    /// Drops the entries of freed skins and drawings.
    fn forget_freed(&mut self) {
        self.retain(|_, (skin, drawing, _)| {
            skin.strong_count() > 0 && drawing.as_ref().is_none_or(|d| d.strong_count() > 0)
        });
    }
}

/// Where a mesh of `vertices` vertices keeps its positions and normals in
/// the slab (its attributes interleaved in id order), in floats; `None`
/// for a mesh the passes cannot write (another vertex count, no normals).
fn layout_of(mesh: &Mesh, vertices: usize) -> Option<MeshLayout> {
    if mesh.count_vertices() != vertices {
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
    /// Its animal's placed ellipsoids (made into the passes' matrices in
    /// [`run_gpu_skins`]).
    ellipsoids: Vec<crate::ellipsoid::PlacedEllipsoid>,
    /// Whether it moves this frame (not waiting under level of detail:
    /// unseen, or not its turn).
    moves: bool,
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
    /// The device's timer, once asked for (`Some(None)`: no timestamps).
    timer: Option<Option<GpuTimer>>,
    /// This frame's extraction time, in milliseconds.
    extract_ms: f64,
}

/// A GPU skin as [`extract_gpu_skins`] reads it.
type GpuSkinItem<'a> = (
    Entity,
    &'a SkinOnGpu,
    &'a SkinOf,
    &'a SkinMotion,
    Option<&'a crate::detail::SkinDetail>,
);

/// Each GPU skin's matrices for this frame, from its animal's placed
/// ellipsoids.
fn extract_gpu_skins(
    skins: Extract<Query<GpuSkinItem>>,
    rigs: Extract<Query<&RigState>>,
    mut gpu: ResMut<GpuSkins>,
) {
    let t = std::time::Instant::now();
    gpu.frame.clear();
    for (e, on, of, m, detail) in &skins {
        let Some(ellipsoids) = rigs.get(of.0).ok().and_then(|r| r.placed_ellipsoids()) else {
            continue;
        };
        let moves = !crate::detail::SkinDetail::waits(detail);
        gpu.frame.insert(
            e,
            Extracted {
                on: on.clone(),
                mesh: m.mesh.id(),
                ellipsoids: if moves {
                    ellipsoids.to_vec()
                } else {
                    Vec::new()
                },
                moves,
            },
        );
    }
    gpu.extract_ms = t.elapsed().as_secs_f64() * 1e3;
}

/// Steps every herd of GPU skins (one dispatch per pass for all of a
/// herd) and writes each skin's mesh, before the cameras draw. A herd
/// whose members changed is made again, each animal that stays keeping
/// its state. Timed into [`GpuSkinCost`] (the CPU's time, and the
/// device's where it has timestamp queries).
fn run_gpu_skins(
    mut ctx: RenderContext,
    mut gpu: ResMut<GpuSkins>,
    allocator: Res<MeshAllocator>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
    cost: Res<GpuSkinCost>,
) {
    if gpu.frame.is_empty() && gpu.herds.is_empty() {
        return;
    }
    let t = std::time::Instant::now();
    let gpu = &mut *gpu;
    let mut timer = gpu
        .timer
        .take()
        .unwrap_or_else(|| GpuTimer::new(device.wgpu_device(), &queue));
    let gpu_ms = timer.as_mut().and_then(GpuTimer::take);
    let encoder = ctx.command_encoder();
    if let Some(timer) = &mut timer {
        timer.begin(encoder);
    }
    let written = step_herds(gpu, encoder, &allocator, &device, &queue);
    if let Some(timer) = &mut timer {
        timer.end(encoder);
    }
    gpu.timer = Some(timer);
    let render_cpu_ms = gpu.extract_ms + t.elapsed().as_secs_f64() * 1e3;
    let moved = gpu.frame.values().filter(|x| x.moves).count();
    cost.record(render_cpu_ms, gpu_ms, moved, written);
}

/// [`run_gpu_skins`]' work, recorded into `encoder`; how many meshes it
/// wrote.
fn step_herds(
    gpu: &mut GpuSkins,
    encoder: &mut bevy::render::render_resource::CommandEncoder,
    allocator: &MeshAllocator,
    device: &RenderDevice,
    queue: &RenderQueue,
) -> usize {
    let mut written = 0;
    let device = device.wgpu_device();
    let relax = gpu.relax.get_or_insert_with(|| GpuRelax::new(device));
    // This frame's herds, members in entity order.
    let mut wanted: HashMap<HerdKey, Vec<Entity>> = HashMap::default();
    for (e, x) in &gpu.frame {
        wanted.entry(HerdKey::of(&x.on)).or_default().push(*e);
    }
    gpu.herds.retain(|k, _| wanted.contains_key(k));
    let mut frames = Vec::new();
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
        frames.clear();
        for (e, _) in &herd.members {
            let x = &frame[e];
            if x.moves {
                x.on.data
                    .frames_into(&x.on.start, &x.ellipsoids, &mut frames);
            } else {
                x.on.data.waiting_into(&mut frames);
            }
        }
        herd.buffers.write_frames(queue, &frames);
        herd.buffers.encode(relax, encoder);
        let slices: Vec<_> = herd
            .members
            .iter()
            .enumerate()
            .filter_map(|(animal, (e, _))| {
                let x = &frame[e];
                if !x.moves {
                    return None;
                }
                let slice = allocator.mesh_vertex_slice(&x.mesh)?;
                Some((animal as u32, slice, x.on.layout))
            })
            .collect();
        let writes: Vec<MeshWrite> = slices
            .iter()
            .map(|(animal, slice, layout)| MeshWrite {
                animal: *animal,
                slab: slice.buffer,
                first: slice.range.start,
                layout: *layout,
            })
            .collect();
        written += writes.len();
        herd.buffers
            .encode_mesh_writes(device, relax, encoder, &writes);
    }
    written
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
    /// herd), once more for each drawing it is drawn through; a skin the
    /// passes cannot move is refused once and stays refused; a freed
    /// skin's or drawing's entry goes with it.
    #[test]
    fn skins_are_packed_once_and_refusals_kept() {
        let (_, skin) = crate::test_util::two_armed_skin();
        let n = skin.len();
        let skin = Arc::new(skin);
        let mut packed = Packed::default();
        let a = packed.of(&skin, None).unwrap();
        let b = packed.of(&skin, None).unwrap();
        assert!(Arc::ptr_eq(&a, &b));
        // Drawn through a map (every point twice): packed on its own.
        let drawing = Arc::new(crate::skin::mesh::Drawing {
            vertex_point: (0..2 * n as u32).map(|v| v / 2).collect(),
            triangles: Vec::new(),
            colors: Vec::new(),
            uvs: Vec::new(),
            points: n,
        });
        let drawn = packed.of(&skin, Some(&drawing)).unwrap();
        assert_eq!((drawn.vertices(), a.vertices()), (2 * n, n));
        assert!(Arc::ptr_eq(
            &drawn,
            &packed.of(&skin, Some(&drawing)).unwrap()
        ));
        // Follow terms past the end of the table: refused, once.
        let mut broken = (*skin).clone();
        broken.follow_first = vec![0; n + 1];
        broken.follow_first[n] = 3;
        let broken = Arc::new(broken);
        assert!(packed.of(&broken, None).is_err());
        assert!(packed.of(&broken, None).is_err());
        assert_eq!(packed.len(), 3);
        drop((broken, drawing));
        packed.forget_freed();
        assert_eq!(packed.len(), 1);
    }

    /// Through Bevy, headless on the render device (lavapipe here; skipped
    /// where there is none, unless `FAUNA_GPU_TESTS=require`): three cats,
    /// the two-armed structure and the husky's own mesh with
    /// `Backend::Gpu`, each held in its own pose. The cats move as one herd
    /// (one dispatch per pass), the others in their own; every skin's GPU
    /// state, read back from the render world, ends within 1e-4 of the
    /// diagonal of the CPU's skin relaxed as many frames in the same pose,
    /// inside its bounds; what they cost is measured; and when a cat
    /// leaves, the herd is made again with the other two where they were.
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
        // A model's own mesh: follow terms, drawn through its map.
        let husky = assets.load("models/husky.animal.ron");
        let animals: Vec<Entity> = [&cat, &cat, &cat, &arms, &husky]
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
                // Its bounds (from the anatomy, never read back) hold it.
                let aabb = app
                    .world()
                    .get::<bevy::camera::primitives::Aabb>(s)
                    .expect("bounds");
                let (lo, hi) = (aabb.min(), aabb.max());
                assert!(
                    positions
                        .iter()
                        .all(|p| p.cmpge(lo.into()).all() && p.cmple(hi.into()).all()),
                    "{e}: a GPU skin's point outside its bounds"
                );
            }
            sizes
        };
        assert_eq!(check(&mut app, &animals), vec![1, 1, 3]);
        // What they cost, measured in the render world, in the main world's
        // resource and Bevy's diagnostics.
        let cost = app.world().resource::<GpuSkinCost>().last().unwrap();
        assert_eq!((cost.skins, cost.written), (5, 5));
        assert!(cost.render_cpu_ms > 0.0 && cost.frame >= frames as u64 / 2);
        let store = app.world().resource::<bevy::diagnostic::DiagnosticsStore>();
        let measured = store
            .get(&GpuSkinCost::RENDER_CPU)
            .and_then(|d| d.measurement())
            .map(|m| m.value);
        assert!(measured.is_some_and(|ms| ms > 0.0), "{measured:?}");
        // A cat leaves: its herd is made again, the other two where they were.
        app.world_mut().despawn(animals[1]);
        for _ in 0..3 {
            app.update();
        }
        let left = [animals[0], animals[2], animals[3], animals[4]];
        assert_eq!(check(&mut app, &left), vec![1, 1, 2]);
        let on_gpu = |app: &mut App| {
            left.iter()
                .filter(|e| app.world().get::<SkinOnGpu>(skin_of(app, **e)).is_some())
                .count()
        };
        // The anchors layer draws the skins' CPU state: they come back.
        app.insert_resource(crate::debug::DisplayLayers {
            anchors: true,
            ..Default::default()
        });
        app.update();
        app.update();
        assert_eq!(
            on_gpu(&mut app),
            0,
            "the anchors layer shows the CPU's skin"
        );
        app.world_mut()
            .remove_resource::<crate::debug::DisplayLayers>();
        app.update();
        app.update();
        assert_eq!(on_gpu(&mut app), left.len());
        // `Auto`: on the GPU where it is hardware, not on a software
        // adapter such as lavapipe.
        app.world_mut().resource_mut::<FaunaSettings>().backend = Backend::Auto;
        app.update();
        app.update();
        let hardware = app
            .world()
            .resource::<bevy::render::renderer::RenderAdapterInfo>()
            .device_type
            != wgpu::DeviceType::Cpu;
        let want = if hardware { left.len() } else { 0 };
        assert_eq!(on_gpu(&mut app), want, "Auto on hardware: {hardware}");
    }
}
