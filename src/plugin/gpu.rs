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
fn choose_backend(
    skins: Query<Candidate>,
    animals: Query<Option<&AnimalBackend>>,
    overrides: Query<&AnimalRelax>,
    settings: Res<FaunaSettings>,
    meshes: Res<Assets<Mesh>>,
    available: Option<Res<GpuAvailable>>,
    mut commands: Commands,
) {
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
                match (GpuSkinData::new(&v.skin), layout) {
                    (Ok(data), Some(layout)) => {
                        bevy::log::debug!("skin {e} moves on the GPU ({} points)", data.len());
                        commands.entity(e).try_insert(SkinOnGpu {
                            data: Arc::new(data),
                            start: Arc::new(m.state.clone()),
                            skin: v.skin.clone(),
                            settings: relax.clone(),
                            layout,
                        });
                    }
                    (Err(why), _) => {
                        bevy::log::debug!("skin {e} stays on the CPU: {why}");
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

/// The render world's GPU skins: the pipelines, and per skin entity of the
/// main world its buffers (made on its first frame) and this frame's
/// matrices.
#[derive(Resource, Default)]
struct GpuSkins {
    relax: Option<GpuRelax>,
    frame: HashMap<Entity, Extracted>,
    buffers: HashMap<Entity, (Arc<crate::skin::SkinState>, GpuSkinBuffers)>,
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

/// Steps every GPU skin and writes its mesh, before the cameras draw.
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
    let frame = &gpu.frame;
    gpu.buffers.retain(|e, _| frame.contains_key(e));
    for (e, x) in frame {
        let fresh = match gpu.buffers.get(e) {
            Some((start, _)) => !Arc::ptr_eq(start, &x.on.start),
            None => true,
        };
        if fresh {
            let b = GpuSkinBuffers::new(
                device,
                relax,
                &x.on.data,
                &x.on.skin,
                &x.on.start,
                &x.on.settings,
            );
            gpu.buffers.insert(*e, (x.on.start.clone(), b));
        }
        let Some((_, b)) = gpu.buffers.get_mut(e) else {
            continue;
        };
        let Some(slice) = allocator.mesh_vertex_slice(&x.mesh) else {
            continue;
        };
        b.write_frames(&queue, &x.frames);
        let encoder = ctx.command_encoder();
        b.encode(relax, encoder);
        b.encode_mesh_write(
            device,
            relax,
            encoder,
            slice.buffer,
            slice.range.start,
            x.on.layout,
        );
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
}
