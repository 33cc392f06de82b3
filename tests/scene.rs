//! A glTF scene spawned the Bevy way (`WorldAssetRoot`) and taken over by
//! `AnatomySkin`: a leg the test writes, with two skinned meshes (other
//! joint orders, other materials, one textured), an unskinned ball on the
//! knee, and two clips, one of which moves the root. Headless: Bevy's
//! loader, scene spawner and animation, the crate's plugins, no renderer.
#![cfg(feature = "gltf")]

use bevy::animation::graph::{AnimationGraph, AnimationGraphHandle};
use bevy::asset::{AssetPlugin, LoadContext};
use bevy::gltf::extensions::{GltfExtensionHandler, GltfExtensionHandlers};
use bevy::gltf::{Gltf, GltfMaterial, GltfPlugin};
use bevy::mesh::VertexAttributeValues;
use bevy::mesh::skinning::{SkinnedMesh, SkinnedMeshInverseBindposes};
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy::world_serialization::{WorldInstanceReady, WorldSerializationPlugin};
use bevy_fauna::prelude::*;
use bevy_fauna::scene::{AnatomySkinState, SceneSkin, TakenOverMesh};
use serde_json::json;
use std::collections::HashMap;
use std::time::{Duration, Instant};

/// A 2×2 PNG (red, green / blue, white): the upper mesh's texture.
const PNG: &str = "iVBORw0KGgoAAAANSUhEUgAAAAIAAAACCAIAAAD91JpzAAAAEklEQVR4nGP4z8DAAMIM/4EAAB/uBfsL2WiLAAAAAElFTkSuQmCC";

const SIDES: usize = 12;
const RADIUS: f32 = 0.2;

/// Appends `values` (f32s or u16s as bytes) to the buffer, with a view
/// and an accessor; returns the accessor's index.
struct Writer {
    bytes: Vec<u8>,
    views: Vec<serde_json::Value>,
    accessors: Vec<serde_json::Value>,
}

impl Writer {
    fn push(
        &mut self,
        raw: &[u8],
        component: u32,
        kind: &str,
        count: usize,
        extra: serde_json::Value,
    ) -> usize {
        while !self.bytes.len().is_multiple_of(4) {
            self.bytes.push(0);
        }
        self.views
            .push(json!({"buffer": 0, "byteOffset": self.bytes.len(), "byteLength": raw.len()}));
        self.bytes.extend_from_slice(raw);
        let mut a = json!({"bufferView": self.views.len() - 1, "componentType": component, "type": kind, "count": count});
        if let (Some(a), Some(e)) = (a.as_object_mut(), extra.as_object()) {
            a.extend(e.clone());
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    fn floats(&mut self, v: &[f32], kind: &str, per: usize, bounds: bool) -> usize {
        let raw: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        let extra = if bounds {
            let mut lo = vec![f32::INFINITY; per];
            let mut hi = vec![f32::NEG_INFINITY; per];
            for c in v.chunks(per) {
                for k in 0..per {
                    lo[k] = lo[k].min(c[k]);
                    hi[k] = hi[k].max(c[k]);
                }
            }
            json!({"min": lo, "max": hi})
        } else {
            json!({})
        };
        self.push(&raw, 5126, kind, v.len() / per, extra)
    }

    fn shorts(&mut self, v: &[u16], kind: &str, per: usize) -> usize {
        let raw: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.push(&raw, 5123, kind, v.len() / per, json!({}))
    }

    fn ints(&mut self, v: &[u32]) -> usize {
        let raw: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.push(&raw, 5125, "SCALAR", v.len(), json!({}))
    }
}

/// The knee's share of a vertex at height `y` (the hip has the rest).
fn knee_weight(y: f32) -> f32 {
    let t = ((y - 0.8) / 0.4).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// One of the leg's two meshes: rings `rings` of the tube with a cap at
/// its far end, with normals (so Bevy keeps the vertices as they are); joints in the order `[hip, knee]` or swapped.
fn tube(
    w: &mut Writer,
    rings: std::ops::RangeInclusive<usize>,
    swapped: bool,
    cap_at_bottom: bool,
) -> serde_json::Value {
    let (mut pos, mut normal, mut uv) = (vec![], vec![], vec![]);
    let (mut joints, mut weights, mut idx) = (vec![], vec![], vec![]);
    let (hip, knee) = if swapped { (1u16, 0u16) } else { (0, 1) };
    let first = *rings.start();
    for r in rings.clone() {
        let y = r as f32 * 0.1;
        for s in 0..SIDES {
            let a = s as f32 / SIDES as f32 * std::f32::consts::TAU;
            pos.extend([RADIUS * a.cos(), y, RADIUS * a.sin()]);
            normal.extend([a.cos(), 0.0, a.sin()]);
            uv.extend([s as f32 / SIDES as f32, y / 2.0]);
            let k = knee_weight(y);
            joints.extend([hip, knee, 0, 0]);
            weights.extend([1.0 - k, k, 0.0, 0.0]);
        }
    }
    let n_rings = rings.count();
    for r in 0..n_rings - 1 {
        for s in 0..SIDES {
            let a = (r * SIDES + s) as u32;
            let b = (r * SIDES + (s + 1) % SIDES) as u32;
            let (c, d) = (a + SIDES as u32, b + SIDES as u32);
            idx.extend([a, c, b, b, c, d]);
        }
    }
    // The cap: a centre vertex closing the tube's open end.
    let cap_ring = if cap_at_bottom { 0 } else { n_rings - 1 };
    let y = (first + cap_ring) as f32 * 0.1;
    let centre = (pos.len() / 3) as u32;
    pos.extend([0.0, y, 0.0]);
    normal.extend([0.0, if cap_at_bottom { -1.0 } else { 1.0 }, 0.0]);
    uv.extend([0.5, y / 2.0]);
    let k = knee_weight(y);
    joints.extend([hip, knee, 0, 0]);
    weights.extend([1.0 - k, k, 0.0, 0.0]);
    for s in 0..SIDES {
        let a = (cap_ring * SIDES + s) as u32;
        let b = (cap_ring * SIDES + (s + 1) % SIDES) as u32;
        if cap_at_bottom {
            idx.extend([centre, a, b]);
        } else {
            idx.extend([centre, b, a]);
        }
    }
    let p = w.floats(&pos, "VEC3", 3, true);
    let nm = w.floats(&normal, "VEC3", 3, false);
    let t = w.floats(&uv, "VEC2", 2, false);
    let j = w.shorts(&joints, "VEC4", 4);
    let wt = w.floats(&weights, "VEC4", 4, false);
    let i = w.ints(&idx);
    json!({"POSITION": p, "NORMAL": nm, "TEXCOORD_0": t, "JOINTS_0": j, "WEIGHTS_0": wt, "_indices": i})
}

fn mat4(m: Mat4) -> Vec<f32> {
    m.to_cols_array().to_vec()
}

/// Writes the leg as `NAME.gltf` and its buffer `NAME.bin` (the image a
/// data URI): nodes
/// Armature → Hip → Knee → Ball (an unskinned cube), and the skinned
/// meshes Lower (joints Hip, Knee; a plain material) and Upper (joints
/// Knee, Hip; a textured one), which share the ring at the knee. Clips
/// `Bend` (the knee about Z) and `Stride` (the hip translated 2 along X,
/// the knee about X). `skinned: false` leaves only the ball.
fn write_leg(dir: &std::path::Path, name: &str, skinned: bool) {
    let mut w = Writer {
        bytes: Vec::new(),
        views: Vec::new(),
        accessors: Vec::new(),
    };
    let lower = tube(&mut w, 0..=10, false, true);
    let upper = tube(&mut w, 10..=20, true, false);
    let ibm_a = w.floats(
        &[
            mat4(Mat4::IDENTITY),
            mat4(Mat4::from_translation(Vec3::new(0.0, -1.0, 0.0))),
        ]
        .concat(),
        "MAT4",
        16,
        false,
    );
    let ibm_b = w.floats(
        &[
            mat4(Mat4::from_translation(Vec3::new(0.0, -1.0, 0.0))),
            mat4(Mat4::IDENTITY),
        ]
        .concat(),
        "MAT4",
        16,
        false,
    );
    // The ball: a cube of side 0.1.
    let mut cube = Vec::new();
    for k in 0..8 {
        cube.extend([
            (k & 1) as f32 * 0.1 - 0.05,
            ((k >> 1) & 1) as f32 * 0.1 - 0.05,
            ((k >> 2) & 1) as f32 * 0.1 - 0.05,
        ]);
    }
    let cube_p = w.floats(&cube, "VEC3", 3, true);
    let cube_i = w.ints(&[
        0, 1, 3, 0, 3, 2, 4, 6, 7, 4, 7, 5, 0, 4, 5, 0, 5, 1, 2, 3, 7, 2, 7, 6, 0, 2, 6, 0, 6, 4,
        1, 5, 7, 1, 7, 3,
    ]);
    // Clips.
    let times = w.floats(&[0.0, 1.0, 2.0], "SCALAR", 1, true);
    let bend: Vec<f32> = [0.0f32, 80.0, 0.0]
        .iter()
        .flat_map(|d| Quat::from_rotation_z(d.to_radians()).to_array())
        .collect();
    let bend = w.floats(&bend, "VEC4", 4, false);
    let swing: Vec<f32> = [0.0f32, 40.0, 0.0]
        .iter()
        .flat_map(|d| Quat::from_rotation_x(d.to_radians()).to_array())
        .collect();
    let swing = w.floats(&swing, "VEC4", 4, false);
    let stride = w.floats(
        &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0],
        "VEC3",
        3,
        false,
    );
    let primitive = |attrs: &serde_json::Value, material: usize| {
        let mut a = attrs.clone();
        let indices = a["_indices"].clone();
        a.as_object_mut().unwrap().remove("_indices");
        json!({"attributes": a, "indices": indices, "material": material})
    };
    let mut nodes = vec![
        json!({"name": "Armature", "children": [1]}),
        json!({"name": "Hip", "children": [2]}),
        json!({"name": "Knee", "translation": [0.0, 1.0, 0.0], "children": [3]}),
        json!({"name": "Ball", "translation": [0.3, 0.5, 0.0], "mesh": 2}),
    ];
    let mut roots = vec![0];
    if skinned {
        nodes.push(json!({"name": "Lower", "mesh": 0, "skin": 0}));
        nodes.push(json!({"name": "Upper", "mesh": 1, "skin": 1}));
        roots.extend([4, 5]);
    }
    let gltf = json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": roots}],
        "nodes": nodes,
        "meshes": [
            {"name": "Lower", "primitives": [primitive(&lower, 0)]},
            {"name": "Upper", "primitives": [primitive(&upper, 1)]},
            {"name": "Ball", "primitives": [{"attributes": {"POSITION": cube_p}, "indices": cube_i, "material": 0}]},
        ],
        "materials": [
            {"name": "Plain", "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.3, 0.2, 1.0]}},
            {"name": "Textured", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}},
        ],
        "textures": [{"source": 0, "sampler": 0}],
        "samplers": [{}],
        "images": [{"uri": format!("data:image/png;base64,{PNG}")}],
        "skins": [
            {"joints": [1, 2], "inverseBindMatrices": ibm_a},
            {"joints": [2, 1], "inverseBindMatrices": ibm_b},
        ],
        "animations": [
            {"name": "Bend", "samplers": [{"input": times, "output": bend}],
             "channels": [{"sampler": 0, "target": {"node": 2, "path": "rotation"}}]},
            {"name": "Stride", "samplers": [{"input": times, "output": stride}, {"input": times, "output": swing}],
             "channels": [{"sampler": 0, "target": {"node": 1, "path": "translation"}},
                          {"sampler": 1, "target": {"node": 2, "path": "rotation"}}]},
        ],
        "buffers": [{"byteLength": w.bytes.len(), "uri": format!("{name}.bin")}],
        "bufferViews": w.views,
        "accessors": w.accessors,
    });
    std::fs::write(dir.join(format!("{name}.bin")), &w.bytes).unwrap();
    std::fs::write(
        dir.join(format!("{name}.gltf")),
        serde_json::to_string(&gltf).unwrap(),
    )
    .unwrap();
}

/// Gives each glTF mesh entity a `StandardMaterial` of its glTF material,
/// as Bevy's PBR plugin does in a rendering app.
#[derive(Clone, Default)]
struct Materials;

impl GltfExtensionHandler for Materials {
    fn dyn_clone(&self) -> Box<dyn bevy::gltf::extensions::ErasedGltfExtensionHandler> {
        Box::new(self.clone())
    }

    fn on_material(
        &mut self,
        load_context: &mut LoadContext<'_>,
        _gltf_material: &bevy::gltf::gltf::Material,
        _material: Handle<GltfMaterial>,
        material_asset: &GltfMaterial,
        material_label: &str,
    ) {
        load_context.add_labeled_asset(
            format!("{material_label}/test"),
            StandardMaterial {
                base_color: material_asset.base_color,
                base_color_texture: material_asset.base_color_texture.clone(),
                ..Default::default()
            },
        );
    }

    fn on_spawn_mesh_and_material(
        &mut self,
        load_context: &mut LoadContext<'_>,
        _primitive: &bevy::gltf::gltf::Primitive,
        _mesh: &bevy::gltf::gltf::Mesh,
        _material: &bevy::gltf::gltf::Material,
        entity: &mut EntityWorldMut,
        material_label: &str,
    ) {
        let handle =
            load_context.get_label_handle::<StandardMaterial>(format!("{material_label}/test"));
        entity.insert(MeshMaterial3d(handle));
    }
}

/// Messages of `AnimalLoadFailed`.
#[derive(Resource, Default)]
struct Failures(Vec<(Entity, String)>);

/// A headless app with Bevy's glTF loader, scene spawner and animation,
/// and the crate's plugins; assets from `dir`; a fixed 1/30 s step.
fn app(dir: &std::path::Path) -> App {
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        AssetPlugin {
            file_path: dir.to_string_lossy().into_owned(),
            ..Default::default()
        },
        TransformPlugin,
        bevy::image::ImagePlugin::default(),
        bevy::animation::AnimationPlugin,
        WorldSerializationPlugin,
        GltfPlugin::default(),
        FaunaPlugins::default(),
    ));
    app.init_asset::<Mesh>().init_asset::<StandardMaterial>();
    app.register_type::<MeshMaterial3d<StandardMaterial>>();
    app.world()
        .resource::<GltfExtensionHandlers>()
        .0
        .write_blocking()
        .push(Box::new(Materials));
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f32(
        1.0 / 30.0,
    )));
    app.init_resource::<Failures>();
    app.add_observer(|f: On<AnimalLoadFailed>, mut failures: ResMut<Failures>| {
        failures.0.push((f.entity, f.message.clone()));
    });
    app.finish();
    app
}

/// Updates `app` until `done` holds (at most a minute of wall time).
fn until(app: &mut App, what: &str, mut done: impl FnMut(&mut World) -> bool) {
    let start = Instant::now();
    while !done(app.world_mut()) {
        app.update();
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "timed out waiting for {what}"
        );
    }
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("fauna-scene-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn state_of(world: &World, root: Entity) -> Option<&AnatomySkinState> {
    world.get::<AnatomySkinState>(root)
}

/// The primitives below `root`, by their glTF node's name, with their
/// world positions as the crate wrote them.
fn written(world: &mut World, root: Entity) -> HashMap<String, Vec<Vec3>> {
    let mut q = world.query::<(Entity, &TakenOverMesh, &Mesh3d, &GlobalTransform, &ChildOf)>();
    let meshes = world.resource::<Assets<Mesh>>();
    let mut out = HashMap::new();
    for (_, t, m, g, parent) in q.iter(world) {
        if t.root != root {
            continue;
        }
        let Some(VertexAttributeValues::Float32x3(p)) = meshes
            .get(&m.0)
            .unwrap()
            .attribute(Mesh::ATTRIBUTE_POSITION)
        else {
            panic!("no positions");
        };
        let name = world.get::<Name>(parent.parent()).unwrap().to_string();
        out.insert(
            name,
            p.iter()
                .map(|&v| g.transform_point(Vec3::from(v)))
                .collect(),
        );
    }
    out
}

/// The world normals the crate wrote into `root`'s mesh `name`.
fn written_normals(world: &mut World, root: Entity, name: &str) -> Vec<Vec3> {
    let mut q = world.query::<(&TakenOverMesh, &Mesh3d, &GlobalTransform, &ChildOf)>();
    let meshes = world.resource::<Assets<Mesh>>();
    for (t, m, g, parent) in q.iter(world) {
        if t.root != root || world.get::<Name>(parent.parent()).unwrap().as_str() != name {
            continue;
        }
        let Some(VertexAttributeValues::Float32x3(n)) =
            meshes.get(&m.0).unwrap().attribute(Mesh::ATTRIBUTE_NORMAL)
        else {
            panic!("no normals");
        };
        return n
            .iter()
            .map(|&v| g.affine().transform_vector3(Vec3::from(v)).normalize())
            .collect();
    }
    panic!("no mesh {name}")
}

/// Where the node named `name` below `root` is (world).
fn node_at(world: &mut World, root: Entity, name: &str) -> Vec3 {
    let mut below = world.query::<&Children>();
    let mut stack = vec![root];
    let mut found = None;
    while let Some(e) = stack.pop() {
        if world.get::<Name>(e).is_some_and(|n| n.as_str() == name) {
            found = Some(e);
        }
        if let Ok(c) = below.get(world, e) {
            stack.extend(c.iter());
        }
    }
    world
        .get::<GlobalTransform>(found.expect("the node"))
        .unwrap()
        .translation()
}

fn hip(world: &mut World, root: Entity) -> Vec3 {
    node_at(world, root, "Hip")
}

fn ball(world: &mut World, root: Entity) -> Vec3 {
    node_at(world, root, "Ball")
}

/// Bevy's own skinning of `mesh` (original, with its `SkinnedMesh`) in
/// world space: what its GPU skinning draws this frame.
fn bevy_skinned(world: &World, mesh: &Mesh, skinned: &SkinnedMesh) -> Vec<Vec3> {
    let ibm = world
        .resource::<Assets<SkinnedMeshInverseBindposes>>()
        .get(&skinned.inverse_bindposes)
        .unwrap();
    let mats: Vec<Mat4> = skinned
        .joints
        .iter()
        .zip(ibm.iter())
        .map(|(j, ib)| world.get::<GlobalTransform>(*j).unwrap().to_matrix() * *ib)
        .collect();
    let Some(VertexAttributeValues::Float32x3(p)) = mesh.attribute(Mesh::ATTRIBUTE_POSITION) else {
        panic!()
    };
    let Some(VertexAttributeValues::Uint16x4(j)) = mesh.attribute(Mesh::ATTRIBUTE_JOINT_INDEX)
    else {
        panic!()
    };
    let Some(VertexAttributeValues::Float32x4(w)) = mesh.attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT)
    else {
        panic!()
    };
    p.iter()
        .zip(j)
        .zip(w)
        .map(|((p, j), w)| {
            let mut m = Mat4::ZERO;
            for k in 0..4 {
                m += mats[j[k] as usize] * w[k];
            }
            m.transform_point3(Vec3::from(*p))
        })
        .collect()
}

#[test]
fn a_gltf_scene_spawned_the_bevy_way_is_taken_over_whole() {
    let dir = temp_dir("whole");
    write_leg(&dir, "leg", true);
    let mut app = app(&dir);
    // What each mesh entity had when its scene spawned.
    #[derive(Resource, Default)]
    struct Before(HashMap<Entity, (AssetId<StandardMaterial>, Handle<Mesh>)>);
    app.init_resource::<Before>();
    app.add_observer(
        |ready: On<WorldInstanceReady>,
         children: Query<&Children>,
         meshes: Query<(&MeshMaterial3d<StandardMaterial>, &Mesh3d)>,
         mut before: ResMut<Before>| {
            for e in children.iter_descendants(ready.entity) {
                if let Ok((m, mesh)) = meshes.get(e) {
                    before.0.insert(e, (m.0.id(), mesh.0.clone()));
                }
            }
        },
    );
    let server = app.world().resource::<AssetServer>().clone();
    let scene = server.load(GltfAssetLabel::Scene(0).from_asset("leg.gltf"));
    let gltf: Handle<Gltf> = server.load("leg.gltf");
    let a = app
        .world_mut()
        .spawn((WorldAssetRoot(scene.clone()), AnatomySkin))
        .id();
    let b = app
        .world_mut()
        .spawn((
            WorldAssetRoot(scene.clone()),
            AnatomySkin,
            Transform::from_xyz(5.0, 0.0, 0.0),
        ))
        .id();
    // A third instance Bevy skins, to compare with.
    app.world_mut().spawn(WorldAssetRoot(scene));
    until(&mut app, "both takeovers", |w| {
        [a, b]
            .iter()
            .all(|&r| matches!(state_of(w, r), Some(AnatomySkinState::Active)))
    });
    assert!(app.world().resource::<Failures>().0.is_empty());

    // Every skinned mesh of a taken over; the materials as they were; the
    // ball untouched.
    let world = app.world_mut();
    let scene_a = world.get::<SceneSkin>(a).unwrap().clone();
    let scene_b = world.get::<SceneSkin>(b).unwrap().clone();
    assert_eq!(scene_a.primitives().len(), 2, "both skinned meshes found");
    assert!(
        std::sync::Arc::ptr_eq(scene_a.binding().unwrap(), scene_b.binding().unwrap()),
        "two instances share one anatomy"
    );
    let before = world.resource::<Before>().0.clone();
    let mut balls = 0;
    for (&e, (material, mesh)) in &before {
        let now = world.get::<MeshMaterial3d<StandardMaterial>>(e).unwrap();
        assert_eq!(now.0.id(), *material, "material handle kept");
        let taken = world.get::<TakenOverMesh>(e);
        let under_a_or_b = taken.is_some_and(|t| t.root == a || t.root == b);
        if world.get::<SkinnedMesh>(e).is_some() {
            // Only the instance Bevy skins keeps its SkinnedMesh.
            assert!(taken.is_none());
            assert_eq!(&world.get::<Mesh3d>(e).unwrap().0, mesh);
        } else if under_a_or_b {
            assert_ne!(
                &world.get::<Mesh3d>(e).unwrap().0,
                mesh,
                "a mesh of its own"
            );
        } else {
            balls += 1;
            assert_eq!(
                &world.get::<Mesh3d>(e).unwrap().0,
                mesh,
                "the ball keeps its mesh"
            );
        }
    }
    assert_eq!(balls, 3, "one ball per instance, untouched");
    assert_eq!(
        world.query::<&TakenOverMesh>().iter(world).count(),
        4,
        "two meshes each of a and b"
    );

    // A blend of both clips through a graph of the test's own, on every
    // instance's player.
    let (bend, stride) = {
        let g = world.resource::<Assets<Gltf>>().get(&gltf).unwrap();
        (
            g.named_animations["Bend"].clone(),
            g.named_animations["Stride"].clone(),
        )
    };
    let mut graph = AnimationGraph::new();
    let blend = graph.add_blend(1.0, graph.root);
    let n_bend = graph.add_clip(bend, 0.5, blend);
    let n_stride = graph.add_clip(stride, 0.5, blend);
    let graph = world.resource_mut::<Assets<AnimationGraph>>().add(graph);
    let players: Vec<Entity> = world
        .query_filtered::<Entity, With<AnimationPlayer>>()
        .iter(world)
        .collect();
    assert_eq!(players.len(), 3, "one player per instance");
    for p in players {
        let mut player = world.get_mut::<AnimationPlayer>(p).unwrap();
        player.play(n_bend);
        player.play(n_stride);
        world
            .entity_mut(p)
            .insert(AnimationGraphHandle(graph.clone()));
    }
    let rest_a = written(world, a);
    let hip_rest = hip(world, a);
    let ball_rest = ball(world, a);
    for _ in 0..30 {
        app.update();
    }
    let world = app.world_mut();

    // The skin moved as the blend moved the joints: close to Bevy's own
    // skinning of the same frame (instance c) but not equal.
    let moved_a = written(world, a);
    let mut bevy_c: HashMap<String, Vec<Vec3>> = HashMap::new();
    {
        let mut q = world.query::<(&SkinnedMesh, &Mesh3d, &ChildOf)>();
        let items: Vec<(SkinnedMesh, Handle<Mesh>, Entity)> = q
            .iter(world)
            .map(|(s, m, p)| (s.clone(), m.0.clone(), p.parent()))
            .collect();
        for (s, m, parent) in items {
            let mesh = world.resource::<Assets<Mesh>>().get(&m).unwrap();
            let name = world.get::<Name>(parent).unwrap().to_string();
            bevy_c.insert(name, bevy_skinned(world, mesh, &s));
        }
    }
    assert_eq!(bevy_c.len(), 2, "instance c's two meshes, skinned by Bevy");
    let (mut worst, mut sum, mut count, mut travel) = (0.0f32, 0.0f32, 0usize, 0.0f32);
    for (name, points) in &moved_a {
        let reference = &bevy_c[name];
        assert_eq!(points.len(), reference.len());
        for ((p, r), rest) in points.iter().zip(reference).zip(&rest_a[name]) {
            assert!(p.is_finite(), "no NaN in {name}");
            let d = p.distance(*r);
            worst = worst.max(d);
            sum += d;
            count += 1;
            travel = travel.max(p.distance(*rest));
        }
    }
    let mean = sum / count as f32;
    // The leg is 2 long: the knee bent 40 and swung 20 degrees, the hip
    // moved 0.5 along X.
    assert!(travel > 0.4, "the blend moved the skin (at most {travel})");
    assert!(
        mean < 0.05,
        "the skin follows the joints as Bevy's skinning does (mean {mean})"
    );
    assert!(worst > 1e-4, "and is not Bevy's skinning (worst {worst})");

    // The ball on the knee, Bevy's own mesh, went with its joint.
    let ball_moved = ball(world, a).distance(ball_rest);
    assert!(ball_moved > 0.3, "the ball follows the knee ({ball_moved})");

    // Root motion: the hip's own ring went where the hip went.
    let hip_now = hip(world, a);
    let moved = hip_now - hip_rest;
    assert!(moved.x > 0.5, "the clip moves the root: {moved}");
    let bottom = |pts: &HashMap<String, Vec<Vec3>>| {
        pts["Lower"][..SIDES].iter().copied().sum::<Vec3>() / SIDES as f32
    };
    let shift = bottom(&moved_a) - bottom(&rest_a);
    assert!(
        shift.distance(moved) < 0.02,
        "root motion moves the whole animal: {shift} with the hip's {moved}"
    );

    // Welded: the ring at the knee is the same points in both meshes.
    let ring = |pts: &[Vec3], first: usize| pts[first..first + SIDES].to_vec();
    let lower = ring(&moved_a["Lower"], 10 * SIDES);
    let upper = ring(&moved_a["Upper"], 0);
    for (l, u) in lower.iter().zip(&upper) {
        assert!(
            l.distance(*u) < 1e-5,
            "the meshes stay welded at the knee: {l} vs {u}"
        );
    }

    // The normals as authored: the bottom ring (all on the hip, which only
    // moved) keeps its radial normals, though its points are welded with
    // the cap's (whose smooth normal there leans 45 degrees down).
    let normals = written_normals(world, a, "Lower");
    for (s, n) in normals[..SIDES].iter().enumerate() {
        let a = s as f32 / SIDES as f32 * std::f32::consts::TAU;
        let radial = Vec3::new(a.cos(), 0.0, a.sin());
        let angle = n.angle_between(radial).to_degrees();
        assert!(
            angle < 5.0,
            "side {s}: the authored normal turned {angle} degrees"
        );
    }

    // Removing the component gives b's meshes back to Bevy's skinning.
    let skin_b = scene_b.skin().unwrap();
    world.entity_mut(b).remove::<AnatomySkin>();
    app.update();
    let world = app.world_mut();
    for &p in scene_b.primitives() {
        assert!(
            world.get::<SkinnedMesh>(p).is_some(),
            "SkinnedMesh restored"
        );
        assert!(world.get::<TakenOverMesh>(p).is_none());
        assert_eq!(
            &world.get::<Mesh3d>(p).unwrap().0,
            &before[&p].1,
            "its own mesh again"
        );
    }
    assert!(world.get_entity(skin_b).is_err(), "b's skin entity is gone");
    assert!(world.get::<AnimalRig>(b).is_none());

    // `Skinning::LinearBlend` gives a's meshes back; the anatomy takes
    // them again.
    world.entity_mut(a).insert(Skinning::LinearBlend);
    app.update();
    let world = app.world_mut();
    assert!(matches!(
        state_of(world, a),
        Some(AnatomySkinState::GivenBack)
    ));
    assert!(
        scene_a
            .primitives()
            .iter()
            .all(|&p| world.get::<SkinnedMesh>(p).is_some())
    );
    world.entity_mut(a).insert(Skinning::Anatomy);
    app.update();
    let world = app.world_mut();
    assert!(matches!(state_of(world, a), Some(AnatomySkinState::Active)));
    assert!(
        scene_a
            .primitives()
            .iter()
            .all(|&p| world.get::<TakenOverMesh>(p).is_some())
    );

    // Despawning a leaves nothing of the crate's: no skin entity, no mesh
    // copy.
    let copies: Vec<AssetId<Mesh>> = scene_a
        .primitives()
        .iter()
        .map(|&p| world.get::<Mesh3d>(p).unwrap().0.id())
        .collect();
    world.entity_mut(a).despawn();
    for _ in 0..3 {
        app.update();
    }
    let world = app.world_mut();
    assert_eq!(
        world.query::<&SkinOf>().iter(world).count(),
        0,
        "no skin entity left"
    );
    assert_eq!(world.query::<&TakenOverMesh>().iter(world).count(), 0);
    let meshes = world.resource::<Assets<Mesh>>();
    for id in copies {
        assert!(meshes.get(id).is_none(), "the mesh copy is freed");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_scene_that_cannot_be_taken_over_is_an_error_and_left_as_bevy_made_it() {
    let dir = temp_dir("errors");
    write_leg(&dir, "ball", false);
    let mut app = app(&dir);
    let server = app.world().resource::<AssetServer>().clone();
    let scene = server.load(GltfAssetLabel::Scene(0).from_asset("ball.gltf"));
    let no_skin = app
        .world_mut()
        .spawn((WorldAssetRoot(scene), AnatomySkin))
        .id();

    // A skinned mesh without joint weights, spawned by hand.
    let mut mesh = Mesh::new(
        bevy::mesh::PrimitiveTopology::TriangleList,
        bevy::asset::RenderAssetUsages::default(),
    )
    .with_inserted_attribute(
        Mesh::ATTRIBUTE_POSITION,
        vec![[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
    )
    .with_inserted_attribute(
        Mesh::ATTRIBUTE_JOINT_INDEX,
        VertexAttributeValues::Uint16x4(vec![[0, 0, 0, 0]; 3]),
    );
    mesh.insert_indices(bevy::mesh::Indices::U32(vec![0, 1, 2]));
    let mesh = app.world_mut().resource_mut::<Assets<Mesh>>().add(mesh);
    let ibm = app
        .world_mut()
        .resource_mut::<Assets<SkinnedMeshInverseBindposes>>()
        .add(SkinnedMeshInverseBindposes::from(vec![Mat4::IDENTITY]));
    let unweighted = app
        .world_mut()
        .spawn((Name::new("hand-made"), AnatomySkin, Transform::default()))
        .id();
    let joint = app
        .world_mut()
        .spawn((
            Name::new("joint"),
            Transform::default(),
            ChildOf(unweighted),
        ))
        .id();
    let skinned = app
        .world_mut()
        .spawn((
            Name::new("weightless"),
            Mesh3d(mesh.clone()),
            SkinnedMesh {
                inverse_bindposes: ibm,
                joints: vec![joint],
            },
            Transform::default(),
            ChildOf(unweighted),
        ))
        .id();
    until(&mut app, "both errors", |w| {
        w.resource::<Failures>().0.len() >= 2
    });
    let world = app.world();
    let failures = &world.resource::<Failures>().0;
    let of = |e: Entity| {
        failures
            .iter()
            .find(|(f, _)| *f == e)
            .map(|(_, m)| m.clone())
            .unwrap_or_default()
    };
    let m = of(no_skin);
    assert!(
        m.contains("ball.gltf") && m.contains("no skinned mesh"),
        "{m}"
    );
    let m = of(unweighted);
    assert!(
        m.contains("weightless") && m.contains("joint weights"),
        "{m}"
    );
    for root in [no_skin, unweighted] {
        assert!(matches!(
            state_of(world, root),
            Some(AnatomySkinState::Failed)
        ));
        assert!(world.get::<AnimalLoadError>(root).is_some());
        assert!(world.get::<AnimalRig>(root).is_none());
    }
    // Left as Bevy (here, the test) made it.
    assert!(world.get::<SkinnedMesh>(skinned).is_some());
    assert_eq!(world.get::<Mesh3d>(skinned).unwrap().0, mesh);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn part_files_named_on_the_root_replace_the_automatic_fit() {
    use bevy_fauna::gltf::{ImportOptions, import_gltf};
    let dir = temp_dir("parts");
    write_leg(&dir, "leg", true);
    // `fauna import --skin model --scale 2` of the same file: part files
    // in other units than the scene.
    let options = ImportOptions {
        skin: bevy_fauna::parts::SkinSource::Model,
        scale: 2.0,
        ..Default::default()
    };
    import_gltf(&dir.join("leg.gltf"), &dir.join("parts"), &options).unwrap();
    let mut app = app(&dir);
    let server = app.world().resource::<AssetServer>().clone();
    let parts: Handle<AnimalAsset> = server.load("parts/leg.animal.ron");
    let scene = server.load(GltfAssetLabel::Scene(0).from_asset("leg.gltf"));
    let root = app
        .world_mut()
        .spawn((
            WorldAssetRoot(scene),
            AnatomySkin,
            SceneAnatomy(parts.clone()),
        ))
        .id();
    until(&mut app, "the takeover", |w| {
        matches!(
            state_of(w, root),
            Some(AnatomySkinState::Active | AnatomySkinState::Failed)
        )
    });
    let failures = &app.world().resource::<Failures>().0;
    assert!(failures.is_empty(), "{failures:?}");
    for _ in 0..3 {
        app.update();
    }
    let world = app.world_mut();
    let scene = world.get::<SceneSkin>(root).unwrap().clone();
    let binding = scene.binding().unwrap();
    let asset = world.resource::<Assets<AnimalAsset>>().get(&parts).unwrap();
    assert!(
        std::sync::Arc::ptr_eq(&binding.anatomy, &asset.anatomy),
        "the part files' anatomy, not a fit of its own"
    );
    assert!(
        (binding.scale - 2.0).abs() < 1e-3,
        "their scale read from the segments: {}",
        binding.scale
    );
    // At rest (no clip), the skin lies where Bevy's skinning puts the mesh.
    let taken: Vec<(TakenOverMesh, Entity)> = world
        .query::<(&TakenOverMesh, &ChildOf)>()
        .iter(world)
        .map(|(t, p)| (t.clone(), p.parent()))
        .collect();
    assert_eq!(taken.len(), 2);
    let written = written(world, root);
    for (t, parent) in taken {
        let name = world.get::<Name>(parent).unwrap().to_string();
        let mesh = world.resource::<Assets<Mesh>>().get(&t.original).unwrap();
        let reference = bevy_skinned(world, mesh, &t.skinned);
        let worst = written[&name]
            .iter()
            .zip(&reference)
            .map(|(p, r)| p.distance(*r))
            .fold(0.0f32, f32::max);
        assert!(worst < 0.01, "{name}: {worst} from the mesh at rest");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
