//! The skin moved on the GPU (paper §3.8): reprojection, the relaxation
//! (eq. 16–17), the store back into the ellipsoid frames and the normals,
//! as WGSL compute passes (`skin.wgsl`) on a `wgpu` device: Bevy's render
//! device in an app, or one of its own headless ([`request_device`]) for
//! tests and tools.
//!
//! - [`GpuSkinData`]: what a skin's passes read and never change (per
//!   point its anchor slot, half-edges, triangles, `1 / Σk` and anchor
//!   `k`, a model's follow terms; the virtual anchors and rest positions;
//!   a model's drawing map), packed once per skin.
//! - [`GpuRelax`]: the pipelines, made once per device.
//! - [`GpuSkinBuffers`]: a herd's buffers (per animal its state: the
//!   stored local positions, the two iterates, the virtual anchors in the
//!   animal frame, the normals), filled from [`SkinState`]s and stepped by
//!   [`GpuSkinBuffers::encode`] once its frames are written
//!   ([`GpuSkinData::frames`]: two 3×4 matrices per anchor ellipsoid, and
//!   one per followed segment, all that goes up per frame).
//! - [`GpuTimer`]: the device's own time for the passes (timestamp
//!   queries).
//!
//! The iteration is the CPU's [`SweepOrder::GaussSeidel`] (one dispatch
//! per colour) or plain [`SweepOrder::Jacobi`], with the normalised sum,
//! without sleeping, Chebyshev steps, collision, crease contact, the
//! tissue floor or Delta Mush ([`GpuSkinData::supports`] says which
//! settings it runs; the rest stays on the CPU). A model's own mesh moves
//! as on the CPU: its points' [`Skin::follow`] share of their segments'
//! blend added at reprojection and taken off at the store, its vertices
//! drawn through the drawing map. Each point gathers its own springs (the
//! CPU sweep scatters each spring's reaction to its other end): the same
//! sums in another order, so the two agree to rounding (tested on
//! lavapipe, `tests/gpu.rs`, within 1e-5 of the diagonal).

use crate::ellipsoid::PlacedEllipsoid;
use crate::skin::mesh::Drawing;
use crate::skin::{RelaxSettings, Skin, SkinState, SpringSum, SweepOrder};
use bevy::math::{Affine3A, Mat3A, Vec3, Vec3A};
use wgpu::util::DeviceExt;

mod timer;
pub use timer::GpuTimer;

/// The WGSL source of the passes.
pub const SHADER: &str = include_str!("skin.wgsl");

/// Invocations per workgroup of every pass (the shader's
/// `@workgroup_size`).
pub const WORKGROUP: u32 = 64;

/// Why a skin or its settings stay on the CPU, or why no device was found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GpuError {
    /// Settings the GPU passes do not implement (named).
    #[error("the GPU skin does not run {0}")]
    Unsupported(&'static str),
    /// The skin has no points, or inconsistent tables.
    #[error("the skin cannot go to the GPU: {0}")]
    Skin(String),
    /// No adapter or device could be had.
    #[error("no GPU device: {0}")]
    NoDevice(String),
}

/// What a skin's GPU passes read and never change, packed once per skin
/// and shared by every animal wearing it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GpuSkinData {
    /// Per point, the shader's `Point` as its eight words: anchor slot,
    /// half-edge run, triangle run, `1 / Σk` and anchor `k` (bits), the end
    /// of its follow terms (after its half-edges in `edges`).
    points: Vec<[u32; 8]>,
    /// Per half-edge from the point reading it, the shader's `Edge`: the
    /// other end, this end's `k` and the rest length (bits), pad; each
    /// point's follow terms after its half-edges (segment, β).
    edges: Vec<[u32; 4]>,
    /// Per point its triangles' corners, in triangle order.
    triangles: Vec<[u32; 4]>,
    /// The virtual anchors (parameterised), then the rest positions.
    statics: Vec<[f32; 4]>,
    /// The ellipsoids points are anchored to, ascending (a slot each).
    anchors: Vec<u32>,
    /// The points by colour (no edge joins two of one colour), and each
    /// colour's run of them.
    order: Vec<u32>,
    colors: Vec<(u32, u32)>,
    /// Compressed springs push (the skin's own setting).
    compressed_push: bool,
    /// Segments whose motion from rest the follow terms read (the highest
    /// named, plus one; 0 without follow terms).
    segments: u32,
    /// Per drawn vertex its point (a drawing map: a model's own mesh with
    /// its seams split); empty when vertex `v` is point `v`.
    vertex_point: Vec<u32>,
}

fn pad(v: Vec3) -> [f32; 4] {
    [v.x, v.y, v.z, 0.0]
}

impl GpuSkinData {
    /// Packs `skin` (its springs as each end reads them: its own `k`, the
    /// lower end's rest length, as the CPU sweep does; a model's own
    /// mesh's [`Skin::follow`] terms beside them).
    ///
    /// # Errors
    ///
    /// [`GpuError::Skin`] for an empty skin or tables of another size.
    pub fn new(skin: &Skin) -> Result<Self, GpuError> {
        let n = skin.len();
        if n == 0 {
            return Err(GpuError::Skin("it has no points".into()));
        }
        let follows = skin.follow_first.len() == n + 1;
        if follows
            && (skin.follow_first.windows(2).any(|w| w[0] > w[1])
                || skin.follow_first[n] as usize > skin.follow.len())
        {
            return Err(GpuError::Skin(
                "its follow terms do not match its points".into(),
            ));
        }
        let adj = &skin.adjacency;
        let halves = adj.neighbors.len();
        if adj.offsets.len() != n + 1
            || skin.reverse.len() != halves
            || skin.edge_stiffness.len() != halves
            || skin.rest_length.len() != halves
            || skin.anchor_stiffness.len() != n
            || skin.virtual_anchor.len() != n
            || skin.ellipsoid.len() != n
            || skin.triangles.iter().flatten().any(|&v| v as usize >= n)
        {
            return Err(GpuError::Skin("its tables do not match its points".into()));
        }
        let table = skin.spring_table();
        let (anchors, slot, inv_ksum) = if table.fits(skin) {
            (
                table.anchor_ellipsoids().to_vec(),
                table.slots().to_vec(),
                table.inv_ksum().to_vec(),
            )
        } else {
            let t = crate::skin::SpringTable::new(skin);
            (
                t.anchor_ellipsoids().to_vec(),
                t.slots().to_vec(),
                t.inv_ksum().to_vec(),
            )
        };
        let mut corners: Vec<Vec<[u32; 4]>> = vec![Vec::new(); n];
        for &[a, b, c] in &skin.triangles {
            for v in [a, b, c] {
                corners[v as usize].push([a, b, c, 0]);
            }
        }
        let mut data = Self {
            anchors,
            compressed_push: skin.compressed_edges_push,
            ..Default::default()
        };
        for i in 0..n {
            let edge_first = data.edges.len() as u32;
            for h in adj.range(i) {
                let j = adj.neighbors[h];
                // The lower end's rest length, as the CPU's spring table.
                let rest = if (j as usize) > i {
                    skin.rest_length[h]
                } else {
                    skin.rest_length[skin.reverse[h] as usize]
                };
                data.edges
                    .push([j, skin.edge_stiffness[h].to_bits(), rest.to_bits(), 0]);
            }
            let edge_end = data.edges.len() as u32;
            if follows {
                let terms = skin.follow_first[i] as usize..skin.follow_first[i + 1] as usize;
                for &(segment, beta) in &skin.follow[terms] {
                    data.edges.push([segment, beta.to_bits(), 0, 0]);
                    data.segments = data.segments.max(segment + 1);
                }
            }
            let tri_first = data.triangles.len() as u32;
            data.triangles.extend_from_slice(&corners[i]);
            data.points.push([
                slot[i],
                edge_first,
                edge_end,
                tri_first,
                data.triangles.len() as u32,
                inv_ksum[i].to_bits(),
                skin.anchor_stiffness[i].to_bits(),
                data.edges.len() as u32,
            ]);
        }
        // Never an empty binding (a skin without edges or triangles).
        if data.edges.is_empty() {
            data.edges.push([0; 4]);
        }
        if data.triangles.is_empty() {
            data.triangles.push([0; 4]);
        }
        (data.order, data.colors) = coloring(skin);
        data.statics
            .extend(skin.virtual_anchor.iter().map(|&v| pad(v)));
        data.statics
            .extend(skin.rest_positions.iter().map(|&v| pad(v)));
        Ok(data)
    }

    /// The same, drawn through a model's own vertices: the mesh write puts
    /// each drawn vertex where its point is ([`Drawing::vertex_point`]).
    ///
    /// # Errors
    ///
    /// [`GpuError::Skin`] for a drawing made for another skin.
    pub fn with_drawing(mut self, drawing: &Drawing) -> Result<Self, GpuError> {
        if drawing.points != self.len()
            || drawing
                .vertex_point
                .iter()
                .any(|&p| p as usize >= self.len())
        {
            return Err(GpuError::Skin(
                "its drawing was made for another skin".into(),
            ));
        }
        self.vertex_point.clone_from(&drawing.vertex_point);
        Ok(self)
    }

    /// Vertices the mesh write draws: the drawing's, or one per point.
    pub fn vertices(&self) -> usize {
        if self.vertex_point.is_empty() {
            self.len()
        } else {
            self.vertex_point.len()
        }
    }

    /// Whether the passes run `settings` as the CPU would: the
    /// Gauss–Seidel order (one dispatch per colour) or plain Jacobi, the
    /// normalised sum. Sleeping is a CPU saving the passes do not make:
    /// they relax every point (a sleeping point would move by less than
    /// [`RelaxSettings::sleep`] if it did).
    ///
    /// # Errors
    ///
    /// [`GpuError::Unsupported`] naming the first setting they do not.
    pub fn supports(settings: &RelaxSettings) -> Result<(), GpuError> {
        let no = |what| Err(GpuError::Unsupported(what));
        if settings.sum != SpringSum::Normalized {
            return no("the literal sum");
        }
        if settings.order == SweepOrder::Jacobi && settings.chebyshev {
            return no("Chebyshev acceleration");
        }
        if settings.collide {
            return no("collision");
        }
        if settings.contact {
            return no("crease contact");
        }
        if settings.tissue_floor {
            return no("the tissue floor");
        }
        if settings.mush > 0 {
            return no("Delta Mush");
        }
        Ok(())
    }

    /// Whether a device with `limits` runs the passes: eight storage
    /// buffers in a compute stage, 64 invocations a workgroup, 256-byte
    /// uniform offsets (WebGPU's defaults; WebGL2 has no storage buffers).
    ///
    /// # Errors
    ///
    /// [`GpuError::Unsupported`] naming the first limit that falls short.
    pub fn fits_device(limits: &wgpu::Limits) -> Result<(), GpuError> {
        if limits.max_storage_buffers_per_shader_stage < 8 {
            return Err(GpuError::Unsupported(
                "fewer than 8 storage buffers a stage",
            ));
        }
        if limits.max_compute_invocations_per_workgroup < WORKGROUP
            || limits.max_compute_workgroup_size_x < WORKGROUP
        {
            return Err(GpuError::Unsupported("workgroups of 64 invocations"));
        }
        if u64::from(limits.min_uniform_buffer_offset_alignment) > SWEEP_STRIDE {
            return Err(GpuError::Unsupported("uniform offsets 256 bytes apart"));
        }
        Ok(())
    }

    /// Skin points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether it has no points (never, once made).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Rows of [`Self::frames`] per animal.
    fn rows(&self) -> usize {
        self.anchors.len() * 6 + self.segments as usize * 3 + 1
    }

    /// This frame's matrices, all that goes up per frame: per anchor
    /// ellipsoid, its parameterised → animal-frame map and the inverse
    /// (three rows of a row-major 3×4 each); then, for a skin with follow
    /// terms, each segment's motion from rest (three rows), as `state`'s
    /// reprojection takes it; then a row saying the animal moves this
    /// frame (see [`Self::waiting_into`] for one that waits).
    pub fn frames(&self, state: &SkinState, ellipsoids: &[PlacedEllipsoid]) -> Vec<[f32; 4]> {
        let mut out = Vec::with_capacity(self.rows());
        self.frames_into(state, ellipsoids, &mut out);
        out
    }

    /// [`GpuSkinData::frames`] appended to `out` (a herd's animals one
    /// after another, in one buffer).
    pub fn frames_into(
        &self,
        state: &SkinState,
        ellipsoids: &[PlacedEllipsoid],
        out: &mut Vec<[f32; 4]>,
    ) {
        out.reserve(self.rows());
        for &e in &self.anchors {
            let Some(e) = ellipsoids.get(e as usize) else {
                out.extend([[0.0; 4]; 6]);
                continue;
            };
            // As the CPU's reprojection and store (`SkinState`).
            let world = Affine3A::from_scale_rotation_translation(
                e.axes,
                e.to_world.rotation,
                e.to_world.translation.into(),
            );
            let inv = e.to_local;
            let r = Mat3A::from_quat(inv.rotation);
            let s = Vec3A::ONE / Vec3A::from(e.axes);
            let local = Affine3A::from_mat3_translation(
                Mat3A::from_cols(r.x_axis * s, r.y_axis * s, r.z_axis * s).into(),
                (inv.translation * s).into(),
            );
            for m in [world, local] {
                let (c, t) = (m.matrix3, m.translation);
                out.push([c.x_axis.x, c.y_axis.x, c.z_axis.x, t.x]);
                out.push([c.x_axis.y, c.y_axis.y, c.z_axis.y, t.y]);
                out.push([c.x_axis.z, c.y_axis.z, c.z_axis.z, t.z]);
            }
        }
        for k in 0..self.segments as usize {
            let m = state.segment_motion(ellipsoids, k);
            let (c, t) = (m.matrix3, m.translation);
            out.push([c.x_axis.x, c.y_axis.x, c.z_axis.x, t.x]);
            out.push([c.x_axis.y, c.y_axis.y, c.z_axis.y, t.y]);
            out.push([c.x_axis.z, c.y_axis.z, c.z_axis.z, t.z]);
        }
        out.push([1.0, 0.0, 0.0, 0.0]);
    }

    /// The rows of an animal of a herd that waits this frame (unseen, or
    /// not its turn under level of detail), appended to `out`: the passes
    /// leave its state and its mesh as they are.
    pub fn waiting_into(&self, out: &mut Vec<[f32; 4]>) {
        out.extend(std::iter::repeat_n([0.0; 4], self.rows()));
    }
}

/// The points by the colour of the CPU's Gauss–Seidel colouring (no edge
/// joins two points of one colour), and each colour's run of them.
fn coloring(skin: &Skin) -> (Vec<u32>, Vec<(u32, u32)>) {
    let n = skin.len();
    let color = crate::skin::greedy_colors(skin);
    let mut order: Vec<u32> = (0..n as u32).collect();
    order.sort_by_key(|&i| (color[i as usize], i));
    let mut runs: Vec<(u32, u32)> = Vec::new();
    for (k, &i) in order.iter().enumerate() {
        match runs.last_mut() {
            Some((first, count)) if color[order[*first as usize] as usize] == color[i as usize] => {
                *count += 1;
            }
            _ => runs.push((k as u32, 1)),
        }
    }
    (order, runs)
}

/// Bytes between two colours' entries in the sweep uniform (WebGPU's
/// `minUniformBufferOffsetAlignment` at its largest).
const SWEEP_STRIDE: u64 = 256;

/// The passes' pipelines on one device, made once.
#[derive(Debug)]
pub struct GpuRelax {
    layout: wgpu::BindGroupLayout,
    sweep_layout: wgpu::BindGroupLayout,
    mesh_state_layout: wgpu::BindGroupLayout,
    mesh_layout: wgpu::BindGroupLayout,
    gauss_seidel: wgpu::ComputePipeline,
    write_mesh: wgpu::ComputePipeline,
    reproject: wgpu::ComputePipeline,
    relax: [wgpu::ComputePipeline; 2],
    /// Store and normals, from either iterate.
    finish: [wgpu::ComputePipeline; 2],
}

impl GpuRelax {
    /// Compiles the passes on `device`.
    pub fn new(device: &wgpu::Device) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("bevy_fauna skin"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let storage = |binding, read_only| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        // A uniform, at a dynamic offset (16 bytes a colour) or not.
        let uniform = |binding, dynamic: bool| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: dynamic,
                min_binding_size: if dynamic {
                    std::num::NonZeroU64::new(16)
                } else {
                    None
                },
            },
            count: None,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("bevy_fauna skin"),
            entries: &[
                uniform(0, false),
                storage(1, true),
                storage(2, true),
                storage(3, true),
                storage(4, true),
                storage(5, true),
                storage(6, false),
                storage(7, true),
            ],
        });
        let sweep_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("bevy_fauna skin sweep"),
            entries: &[uniform(0, true)],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("bevy_fauna skin"),
            bind_group_layouts: &[Some(&layout), Some(&sweep_layout)],
            immediate_size: 0,
        });
        // The mesh write reads the params and the state only, and writes
        // the slab through the drawing map: three storage buffers.
        let mesh_state_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("bevy_fauna skin mesh state"),
            entries: &[uniform(0, false), storage(6, false)],
        });
        let mesh_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("bevy_fauna skin mesh"),
            entries: &[uniform(0, false), storage(1, false), storage(2, true)],
        });
        let mesh_pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("bevy_fauna skin mesh"),
            bind_group_layouts: &[Some(&mesh_state_layout), None, Some(&mesh_layout)],
            immediate_size: 0,
        });
        let write_mesh = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("write_mesh"),
            layout: Some(&mesh_pipeline_layout),
            module: &module,
            entry_point: Some("write_mesh"),
            compilation_options: Default::default(),
            cache: None,
        });
        let pipeline = |entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        Self {
            reproject: pipeline("reproject"),
            relax: [pipeline("relax_ab"), pipeline("relax_ba")],
            finish: [pipeline("finish_a"), pipeline("finish_b")],
            gauss_seidel: pipeline("gauss_seidel"),
            write_mesh,
            layout,
            sweep_layout,
            mesh_state_layout,
            mesh_layout,
        }
    }
}

/// Where a mesh's vertex holds its position and normal, in floats (the
/// interleaved layout of Bevy's mesh slabs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MeshLayout {
    /// Floats per vertex.
    pub stride: u32,
    /// The position's first float.
    pub position: u32,
    /// The normal's first float.
    pub normal: u32,
}

/// One mesh write of [`GpuSkinBuffers::encode_mesh_writes`]: the herd's
/// animal, the slab holding its mesh, the mesh's first vertex there and
/// its layout.
#[derive(Clone, Copy, Debug)]
pub struct MeshWrite<'a> {
    /// The animal, in the herd.
    pub animal: u32,
    /// The vertex buffer (with `STORAGE` usage).
    pub slab: &'a wgpu::Buffer,
    /// The mesh's first vertex in it.
    pub first: u32,
    /// Where a vertex holds its position and normal.
    pub layout: MeshLayout,
}

/// The buffers of a herd wearing one skin (one animal or many: every
/// pass is one dispatch for all of them) and the bind group over them.
#[derive(Debug)]
pub struct GpuSkinBuffers {
    points: u32,
    /// Animals.
    animals: u32,
    /// Each colour's run, for the dispatches.
    colors: Vec<(u32, u32)>,
    /// The Gauss–Seidel order, or Jacobi.
    gauss_seidel: bool,
    iterations: u32,
    sweep_group: wgpu::BindGroup,
    /// Per animal, the mesh write's bind group, for the slab, first vertex
    /// and layout it was made for (a mesh stays where it is from frame to
    /// frame).
    mesh_groups: Vec<Option<MeshGroup>>,
    /// The mesh write's group 0 (the params and the state).
    mesh_state_group: wgpu::BindGroup,
    /// The drawing map (one word when there is none), and the vertices
    /// drawn.
    vertex_point: wgpu::Buffer,
    vertices: u32,
    mapped: bool,
    /// Rows of frames per animal.
    rows: u32,
    frames: wgpu::Buffer,
    state: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
}

/// A mesh write's bind group and what it was made for.
type MeshGroup = ((wgpu::Buffer, u32, MeshLayout), wgpu::BindGroup);

fn bytes_of<T: Copy + ToBytes, const N: usize>(v: &[[T; N]]) -> Vec<u8> {
    v.iter().flatten().flat_map(|x| x.to_bytes()).collect()
}

/// Little-endian bytes of a 32-bit scalar (what the buffers hold).
trait ToBytes {
    fn to_bytes(&self) -> [u8; 4];
}

impl ToBytes for f32 {
    fn to_bytes(&self) -> [u8; 4] {
        self.to_le_bytes()
    }
}

impl ToBytes for u32 {
    fn to_bytes(&self) -> [u8; 4] {
        self.to_le_bytes()
    }
}

impl GpuSkinBuffers {
    /// The buffers of a herd wearing `data`'s skin, one animal per entry of
    /// `states`, each animal's state taken from its entry (the stored local
    /// positions, the normals) as the CPU has it now: the GPU goes on from
    /// where the CPU is.
    pub fn new(
        device: &wgpu::Device,
        relax: &GpuRelax,
        data: &GpuSkinData,
        skin: &Skin,
        states: &[&SkinState],
        settings: &RelaxSettings,
    ) -> Self {
        let n = data.len();
        let animals = states.len().max(1);
        let anchors = data.anchors.len();
        let usage = wgpu::BufferUsages::STORAGE;
        let init = |label, contents: &[u8], usage| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage,
            })
        };
        let wrinkles = u32::from(settings.wrinkles || data.compressed_push);
        let params = init(
            "bevy_fauna skin params",
            &bytes_of(&[[
                n as u32,
                wrinkles,
                anchors as u32,
                states.len() as u32,
                data.segments,
                0,
                0,
                0,
            ]]),
            wgpu::BufferUsages::UNIFORM,
        );
        let frames = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("bevy_fauna skin frames"),
            size: (animals * data.rows() * 16) as u64,
            usage: usage | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let points = init("bevy_fauna skin points", &bytes_of(&data.points), usage);
        let edges = init("bevy_fauna skin edges", &bytes_of(&data.edges), usage);
        let triangles = init(
            "bevy_fauna skin triangles",
            &bytes_of(&data.triangles),
            usage,
        );
        let statics = init("bevy_fauna skin statics", &bytes_of(&data.statics), usage);
        let order: Vec<u8> = data.order.iter().flat_map(|i| i.to_le_bytes()).collect();
        let order = init("bevy_fauna skin order", &order, usage);
        // One entry per colour, `SWEEP_STRIDE` apart.
        let mut sweeps = vec![0u8; data.colors.len().max(1) * SWEEP_STRIDE as usize];
        for (c, &(first, count)) in data.colors.iter().enumerate() {
            let at = c * SWEEP_STRIDE as usize;
            let entry = [first, count, settings.over_relaxation.to_bits(), 0];
            sweeps[at..at + 16].copy_from_slice(&bytes_of(&[entry]));
        }
        let sweeps = init(
            "bevy_fauna skin sweeps",
            &sweeps,
            wgpu::BufferUsages::UNIFORM,
        );
        let sweep_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("bevy_fauna skin sweep"),
            layout: &relax.sweep_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &sweeps,
                    offset: 0,
                    size: std::num::NonZeroU64::new(16),
                }),
            }],
        });
        let mut start = vec![[0.0f32; 4]; 5 * n * animals];
        for (a, state) in states.iter().enumerate() {
            let base = 5 * n * a;
            for (i, l) in state.local(skin).iter().take(n).enumerate() {
                start[base + i] = pad(*l);
            }
            for (i, v) in state.normals.iter().take(n).enumerate() {
                start[base + 4 * n + i] = pad(*v);
            }
        }
        let state = init(
            "bevy_fauna skin state",
            &bytes_of(&start),
            usage | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
        );
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("bevy_fauna skin"),
            layout: &relax.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: params.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: frames.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: points.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: edges.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: triangles.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 5,
                    resource: statics.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 6,
                    resource: state.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 7,
                    resource: order.as_entire_binding(),
                },
            ],
        });
        let mesh_state_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("bevy_fauna skin mesh state"),
            layout: &relax.mesh_state_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: params.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 6,
                    resource: state.as_entire_binding(),
                },
            ],
        });
        let map: Vec<u8> = if data.vertex_point.is_empty() {
            vec![0; 4]
        } else {
            data.vertex_point
                .iter()
                .flat_map(|i| i.to_le_bytes())
                .collect()
        };
        let vertex_point = init("bevy_fauna skin drawing map", &map, usage);
        Self {
            mesh_state_group,
            vertex_point,
            vertices: data.vertices() as u32,
            mapped: !data.vertex_point.is_empty(),
            rows: data.rows() as u32,
            points: n as u32,
            animals: states.len() as u32,
            colors: data.colors.clone(),
            gauss_seidel: settings.order == SweepOrder::GaussSeidel,
            iterations: settings.iterations,
            sweep_group,
            mesh_groups: vec![None; states.len()],
            frames,
            state,
            bind_group,
        }
    }

    /// Writes this frame's matrices: each animal's [`GpuSkinData::frames`],
    /// one after another in the herd's order.
    /// Rows past the herd's are left out.
    pub fn write_frames(&self, queue: &wgpu::Queue, frames: &[[f32; 4]]) {
        let rows = (self.rows * self.animals) as usize;
        let frames = &frames[..frames.len().min(rows)];
        if !frames.is_empty() {
            queue.write_buffer(&self.frames, 0, &bytes_of(frames));
        }
    }

    /// Records one frame's passes: reproject, the iterations (per colour
    /// in the Gauss–Seidel order, or Jacobi's ping-pong), store, normals.
    pub fn encode(&self, relax: &GpuRelax, encoder: &mut wgpu::CommandEncoder) {
        if self.animals == 0 {
            return;
        }
        let groups = self.points.div_ceil(WORKGROUP);
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("bevy_fauna skin"),
            timestamp_writes: None,
        });
        pass.set_bind_group(0, &self.bind_group, &[]);
        pass.set_bind_group(1, &self.sweep_group, &[0]);
        pass.set_pipeline(&relax.reproject);
        pass.dispatch_workgroups(groups, self.animals, 1);
        if self.gauss_seidel {
            pass.set_pipeline(&relax.gauss_seidel);
            for _ in 0..self.iterations {
                for (c, &(_, count)) in self.colors.iter().enumerate() {
                    let offset = (c as u64 * SWEEP_STRIDE) as u32;
                    pass.set_bind_group(1, &self.sweep_group, &[offset]);
                    pass.dispatch_workgroups(count.div_ceil(WORKGROUP), self.animals, 1);
                }
            }
        } else {
            for it in 0..self.iterations {
                pass.set_pipeline(&relax.relax[(it % 2) as usize]);
                pass.dispatch_workgroups(groups, self.animals, 1);
            }
        }
        let last = self.last_iterate();
        pass.set_pipeline(&relax.finish[last]);
        pass.dispatch_workgroups(groups, self.animals, 1);
    }

    /// Records the write of animal `animal`'s relaxed positions and normals
    /// into its mesh's vertex buffer in place: `slab` (a buffer with
    /// `STORAGE` usage, Bevy's mesh slab), the mesh's vertices starting at
    /// vertex `first`, each `layout` (in floats: stride, position and
    /// normal offsets), vertex `v` being skin point `v` or, with a drawing
    /// ([`GpuSkinData::with_drawing`]), its point. After [`Self::encode`].
    #[expect(clippy::too_many_arguments, reason = "what a mesh write needs")]
    pub fn encode_mesh_write(
        &mut self,
        device: &wgpu::Device,
        relax: &GpuRelax,
        encoder: &mut wgpu::CommandEncoder,
        animal: u32,
        slab: &wgpu::Buffer,
        first: u32,
        layout: MeshLayout,
    ) {
        let write = MeshWrite {
            animal,
            slab,
            first,
            layout,
        };
        self.encode_mesh_writes(device, relax, encoder, &[write]);
    }

    /// [`Self::encode_mesh_write`] for several of the herd's meshes, in
    /// one compute pass.
    pub fn encode_mesh_writes(
        &mut self,
        device: &wgpu::Device,
        relax: &GpuRelax,
        encoder: &mut wgpu::CommandEncoder,
        writes: &[MeshWrite<'_>],
    ) {
        // Each animal's bind group, made again only where its mesh moved.
        for w in writes {
            let Some(cached) = self.mesh_groups.get(w.animal as usize) else {
                continue;
            };
            let key = (w.slab.clone(), w.first, w.layout);
            if cached.as_ref().is_none_or(|(k, _)| *k != key) {
                let group = self.mesh_group_for(device, relax, w.animal, w.slab, w.first, w.layout);
                self.mesh_groups[w.animal as usize] = Some((key, group));
            }
        }
        if writes.is_empty() {
            return;
        }
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("bevy_fauna skin mesh"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&relax.write_mesh);
        pass.set_bind_group(0, &self.mesh_state_group, &[]);
        for w in writes {
            if let Some(Some((_, group))) = self.mesh_groups.get(w.animal as usize) {
                pass.set_bind_group(2, group, &[]);
                pass.dispatch_workgroups(self.vertices.div_ceil(WORKGROUP), 1, 1);
            }
        }
    }

    /// The mesh write's uniform and bind group over `slab`.
    fn mesh_group_for(
        &self,
        device: &wgpu::Device,
        relax: &GpuRelax,
        animal: u32,
        slab: &wgpu::Buffer,
        first: u32,
        layout: MeshLayout,
    ) -> wgpu::BindGroup {
        let uniform = [
            first * layout.stride,
            layout.stride,
            layout.position,
            layout.normal,
            self.positions_at() as u32,
            animal,
            self.vertices,
            u32::from(self.mapped),
        ];
        let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("bevy_fauna skin mesh layout"),
            contents: &bytes_of(&[uniform]),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("bevy_fauna skin mesh"),
            layout: &relax.mesh_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: uniform.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: slab.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: self.vertex_point.as_entire_binding(),
                },
            ],
        })
    }

    /// Which iterate holds the relaxed positions (0: the first).
    fn last_iterate(&self) -> usize {
        if self.gauss_seidel {
            0
        } else {
            (self.iterations % 2) as usize
        }
    }

    /// Copies animal `from`'s state in `other` (a herd of the same skin)
    /// into animal `to`'s here: an animal keeps where it was when its herd
    /// is made again (one joined or left).
    pub fn copy_animal(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        other: &GpuSkinBuffers,
        from: u32,
        to: u32,
    ) {
        if other.points != self.points || from >= other.animals || to >= self.animals {
            return;
        }
        let size = 5 * u64::from(self.points) * 16;
        encoder.copy_buffer_to_buffer(
            &other.state,
            u64::from(from) * size,
            &self.state,
            u64::from(to) * size,
            size,
        );
    }

    /// Animals in the herd.
    pub fn animals(&self) -> u32 {
        self.animals
    }

    /// Where in an animal's state (in points) the relaxed positions are.
    pub fn positions_at(&self) -> u64 {
        u64::from(self.points) * (1 + self.last_iterate() as u64)
    }

    /// The state buffer: per animal, the stored local positions, the two
    /// iterates, the virtual anchors in the animal frame and the normals,
    /// `n` points (16 bytes each) apiece.
    pub fn state(&self) -> &wgpu::Buffer {
        &self.state
    }

    /// Skin points (of each animal).
    pub fn len(&self) -> usize {
        self.points as usize
    }

    /// Whether it has no points (never, once made).
    pub fn is_empty(&self) -> bool {
        self.points == 0
    }

    /// Reads animal `animal`'s relaxed positions and normals back (waiting
    /// for the device): for tests and tools, never per frame in a game.
    ///
    /// # Errors
    ///
    /// [`GpuError::NoDevice`] when the device is lost or the map fails.
    pub fn read_back(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        animal: u32,
    ) -> Result<(Vec<Vec3>, Vec<Vec3>), GpuError> {
        if animal >= self.animals {
            return Err(GpuError::Skin(format!(
                "animal {animal} of a herd of {}",
                self.animals
            )));
        }
        let n = self.points as u64;
        let base = 5 * n * 16 * u64::from(animal);
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("bevy_fauna skin read back"),
            size: 2 * n * 16,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(
            &self.state,
            base + self.positions_at() * 16,
            &staging,
            0,
            n * 16,
        );
        encoder.copy_buffer_to_buffer(&self.state, base + 4 * n * 16, &staging, n * 16, n * 16);
        queue.submit([encoder.finish()]);
        let slice = staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::NoDevice(e.to_string()))?;
        rx.recv()
            .map_err(|e| GpuError::NoDevice(e.to_string()))?
            .map_err(|e| GpuError::NoDevice(e.to_string()))?;
        let bytes = slice.get_mapped_range();
        let f: Vec<f32> = bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        let v: Vec<Vec3> = f
            .chunks_exact(4)
            .map(|c| Vec3::new(c[0], c[1], c[2]))
            .collect();
        drop(bytes);
        staging.unmap();
        let (p, nrm) = v.split_at(n as usize);
        Ok((p.to_vec(), nrm.to_vec()))
    }
}

/// A headless device of its own (no window, no Bevy app): the first
/// adapter the platform offers (on a machine without a GPU, Mesa's
/// lavapipe where it is installed), and what the adapter says it is.
///
/// # Errors
///
/// [`GpuError::NoDevice`] when there is no adapter or it gives no device.
pub fn request_device() -> Result<(wgpu::Device, wgpu::Queue, wgpu::AdapterInfo), GpuError> {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle());
    let adapter = bevy::tasks::block_on(instance.request_adapter(&Default::default()))
        .map_err(|e| GpuError::NoDevice(e.to_string()))?;
    let (device, queue) = bevy::tasks::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("bevy_fauna"),
        required_limits: adapter.limits(),
        // For a `GpuTimer`, where the adapter has them.
        required_features: adapter.features() & wgpu::Features::TIMESTAMP_QUERY,
        ..Default::default()
    }))
    .map_err(|e| GpuError::NoDevice(e.to_string()))?;
    Ok((device, queue, adapter.get_info()))
}
