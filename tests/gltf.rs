//! glTF in and out: the Husky and the Horse (CC0, `assets/models/`)
//! imported, skinned and animated by their own clips; a baked export loaded
//! back by Bevy's glTF loader.
#![cfg(feature = "gltf")]

use bevy::math::Vec3;
use bevy_fauna::anatomy::{Anatomy, AnatomyState};
use bevy_fauna::gltf::{ImportOptions, import, silhouette_error};
use bevy_fauna::gltf::{Model, export::ExportOptions, export::export_glb};
use bevy_fauna::parts::load::AnimalParts;
use bevy_fauna::skin::topology::Topology;
use bevy_fauna::{
    parts::convert::load_or_grow,
    skin::{RelaxSettings, SkinState},
};
use std::collections::HashMap;
use std::path::Path;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn model(name: &str) -> Model {
    Model::read(&Path::new(ROOT).join("assets/models").join(name)).unwrap_or_else(|e| panic!("{e}"))
}

/// Imports in memory and reads the part files back through the loader.
fn imported(model: &Model, name: &str) -> (bevy_fauna::gltf::ImportReport, AnimalParts) {
    let animal = import(model, name, &ImportOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let files: HashMap<String, Vec<u8>> = animal
        .files
        .iter()
        .map(|(k, v)| (k.clone(), v.clone().into_bytes()))
        .collect();
    let parts = AnimalParts::read_with(&format!("{name}.animal.ron"), |p| {
        files.get(p).cloned().ok_or_else(|| format!("no file {p}"))
    })
    .unwrap_or_else(|e| panic!("{e}"));
    (animal.report, parts)
}

fn diagonal(points: &[Vec3]) -> f32 {
    let (lo, hi) = points.iter().fold((Vec3::MAX, Vec3::MIN), |(lo, hi), p| {
        (lo.min(*p), hi.max(*p))
    });
    (hi - lo).length()
}

fn check_quadruped(file: &str, name: &str) {
    let model = model(file);
    let (report, parts) = imported(&model, name);
    // Controllers without skin weight are dropped; the paws hanging off the
    // IK bones are re-parented into the legs.
    for dropped in ["Body", "PoleTarget.L", "PoleTargetBack.R"] {
        assert!(
            report.dropped.iter().any(|d| d == dropped),
            "{name}: {:?}",
            report.dropped
        );
        assert!(!report.segments.iter().any(|s| s == dropped));
    }
    for (leg, parent) in [
        ("IKFrontLeg.L", "FrontLowerLeg.L"),
        ("IKBackLeg.R", "BackLowerLeg.R"),
    ] {
        assert!(
            report
                .reparented
                .iter()
                .any(|(j, p)| j == leg && p == parent),
            "{name}: {:?}",
            report.reparented
        );
    }
    let anatomy = Anatomy::try_from(&parts).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        anatomy.tree.len() >= 40,
        "{name}: {} segments",
        anatomy.tree.len()
    );
    assert_eq!(anatomy.muscles.len(), 4 * (anatomy.tree.len() - 1));
    let (skin, _) = load_or_grow(&anatomy, &parts).unwrap().unwrap();
    let topology = Topology::of(&skin.triangles);
    assert!(topology.is_closed_manifold(), "{name}: {topology:?}");
    // One sphere: no leg grown into another.
    assert_eq!(
        topology.euler(skin.len(), skin.triangles.len()),
        2,
        "{name}: a handle"
    );
    // The grown skin has the model's shape.
    let silhouette = silhouette_error(&model.positions, &skin.rest_positions, &skin.triangles);
    println!(
        "{name}: {} vertices, silhouette error {silhouette:.4}",
        skin.len()
    );
    assert!(silhouette < 0.025, "{name}: silhouette error {silhouette}");

    // The model's own clips, converted: joint positions follow the glTF
    // skeleton (relative to the root, whose translation is not kept), at
    // key times.
    let clips = parts.joint_clips(&anatomy).unwrap();
    let size = diagonal(&model.positions);
    let joint_node: HashMap<&str, usize> = model
        .joints
        .iter()
        .map(|&n| (model.nodes[n].name.as_str(), n))
        .collect();
    let root_node = joint_node[anatomy.tree.segments()[0].name.as_str()];
    for clip_name in ["Walk", "Gallop"] {
        let clip = clips.iter().find(|c| c.name == clip_name).unwrap();
        let anim = model
            .animations
            .iter()
            .find(|a| a.name == clip_name)
            .unwrap();
        let mut pose = anatomy.rest_pose();
        let mut frames = Vec::new();
        let mut worst = 0.0f32;
        let mut worst_joint = String::new();
        for k in 0..10 {
            let t = (anim.duration * k as f32 / 10.0 * 30.0).round() / 30.0;
            clip.sample(t, &mut pose);
            anatomy.tree.frames(&pose, &mut frames);
            let world = model.world_transforms(&model.locals_at(anim, t));
            let g_root = Vec3::from(world[root_node].translation);
            let ours_root = Vec3::from(frames[0].translation);
            for (i, s) in anatomy.tree.segments().iter().enumerate() {
                let n = joint_node[s.name.as_str()];
                let theirs = Vec3::from(world[n].translation) - g_root;
                let ours = Vec3::from(frames[i].translation) - ours_root;
                let d = (theirs - ours).length() / size;
                if d > worst {
                    worst = d;
                    worst_joint = s.name.clone();
                }
            }
        }
        println!(
            "{name}/{clip_name}: joints within {worst:.4} of the diagonal (worst {worst_joint})"
        );
        // Exact where the clip only rotates (the husky's walk: 0.0000); the
        // gallops also translate and stretch bones, which segments cannot.
        assert!(
            worst < 0.03,
            "{name}/{clip_name}: joint {worst_joint} {worst} of the diagonal off"
        );

        // Headless: no NaN, the skin near its virtual anchors.
        let mut state = AnatomyState::default();
        let mut sim = SkinState::new(&skin, &anatomy);
        let settings = RelaxSettings::default();
        let skin_size = diagonal(&skin.rest_positions);
        for f in 0..90 {
            clip.sample(f as f32 / 60.0, &mut pose);
            state.update(&anatomy, &pose);
            sim.step(&skin, &state.ellipsoids, &settings);
            assert_eq!(sim.nan_count(), 0, "{name}/{clip_name}: NaN at frame {f}");
        }
        let d = sim.max_distance_to_virtual_anchor() / skin_size;
        assert!(
            d < 0.1,
            "{name}/{clip_name}: {d} of the diagonal from a virtual anchor"
        );
    }
}

#[test]
fn the_husky_imports_and_walks_and_gallops() {
    check_quadruped("Husky.gltf", "husky");
}

#[test]
fn the_horse_imports_and_walks_and_gallops() {
    check_quadruped("Horse.gltf", "horse");
}

#[test]
fn a_file_that_is_not_a_rigged_model_is_an_error() {
    let e = Model::from_slice(b"{\"asset\": {\"version\": \"2.0\"}}", Path::new(".")).unwrap_err();
    assert!(e.to_string().contains("no skinned mesh"), "{e}");
    assert!(Model::from_slice(b"garbage", Path::new(".")).is_err());
    assert!(Model::from_slice(&[], Path::new(".")).is_err());
}

/// Exported, then loaded by Bevy's own glTF loader in a headless app: the
/// mesh's rest positions plus a frame's morph target give that frame of the
/// live relaxation.
#[test]
fn an_exported_clip_loads_in_bevy_and_matches_the_live_skin() {
    use bevy::asset::{AssetPlugin, LoadState};
    use bevy::gltf::{Gltf, GltfMesh, GltfPlugin};
    use bevy::mesh::{Mesh, VertexAttributeValues};
    use bevy::prelude::*;

    let spec = Path::new(ROOT).join("assets/animals/two_armed/two_armed.animal.ron");
    let parts = AnimalParts::load(&spec).unwrap();
    let anatomy = Anatomy::try_from(&parts).unwrap();
    let (skin, _) = load_or_grow(&anatomy, &parts).unwrap().unwrap();
    let clip = parts.joint_clips(&anatomy).unwrap().remove(0);
    let options = ExportOptions::default();
    let coat = parts.skin.as_ref().and_then(|s| s.value.coat.clone());
    let (glb, baked) = export_glb(&anatomy, &skin, coat.as_ref(), &clip, &options).unwrap();
    let dir = std::env::temp_dir().join(format!("fauna-export-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("wave.glb"), &glb).unwrap();

    // The live relaxation over the same frames.
    let frame = baked.frames() / 2;
    let mut pose = anatomy.rest_pose();
    let mut state = AnatomyState::default();
    let mut sim = SkinState::new(&skin, &anatomy);
    for f in 0..=frame {
        clip.sample(f as f32 / baked.fps, &mut pose);
        state.update(&anatomy, &pose);
        sim.step(&skin, &state.ellipsoids, &options.relax);
    }

    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        AssetPlugin {
            file_path: dir.to_string_lossy().into_owned(),
            ..Default::default()
        },
        bevy::image::ImagePlugin::default(),
        bevy::animation::AnimationPlugin,
        bevy::world_serialization::WorldSerializationPlugin,
        GltfPlugin::default(),
    ));
    app.init_asset::<Mesh>().init_asset::<StandardMaterial>();
    app.finish();
    let handle: Handle<Gltf> = app.world().resource::<AssetServer>().load("wave.glb");
    let start = std::time::Instant::now();
    loop {
        app.update();
        let server = app.world().resource::<AssetServer>();
        match server.load_state(&handle) {
            LoadState::Loaded => break,
            LoadState::Failed(e) => panic!("Bevy could not load the export: {e}"),
            _ => {}
        }
        assert!(start.elapsed().as_secs() < 60, "timed out");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let world = app.world();
    let gltf = world.resource::<Assets<Gltf>>().get(&handle).unwrap();
    assert!(gltf.named_animations.contains_key(clip.name.as_str()));
    let gmesh = world
        .resource::<Assets<GltfMesh>>()
        .get(&gltf.meshes[0])
        .unwrap();
    let mesh = world
        .resource::<Assets<Mesh>>()
        .get(&gmesh.primitives[0].mesh)
        .unwrap();
    let Some(VertexAttributeValues::Float32x3(rest)) = mesh.attribute(Mesh::ATTRIBUTE_POSITION)
    else {
        panic!("no positions");
    };
    let targets = mesh.get_morph_targets().expect("no morph targets");
    let v = rest.len();
    assert_eq!(v, skin.len());
    assert_eq!(targets.len(), v * baked.frames());
    let mut worst = 0.0f32;
    for (i, live) in sim.positions.iter().enumerate() {
        let p = Vec3::from(rest[i]) + targets[frame * v + i].position;
        worst = worst.max(p.distance(*live));
    }
    assert!(worst < 1e-5, "frame {frame}: {worst} from the live skin");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A rig from another source, with other conventions: the cat's skeleton
/// and skin written as a glTF binary, bones along their local Z (not +Y),
/// an armature node that turns and scales everything, other joint names,
/// and the left hind paw hanging off an unweighted controller under the
/// armature (as IK rigs do). Its skin weights are rigid (one joint per
/// vertex), so the paw can only be re-parented by mesh edges.
#[test]
fn a_rig_from_another_source_imports_too() {
    use bevy::math::{Affine3A, Mat4, Quat};
    use serde_json::json;

    let spec = Path::new(ROOT).join("assets/animals/cat/cat.animal.ron");
    let parts = AnimalParts::load(&spec).unwrap();
    let cat = Anatomy::try_from(&parts).unwrap();
    let (cat_skin, _) = load_or_grow(&cat, &parts).unwrap().unwrap();
    let tags = cat.ellipsoid_tags();
    let tree = &cat.tree;
    let n = tree.len();
    let armature = Affine3A::from_scale_rotation_translation(
        Vec3::splat(2.0),
        Quat::from_rotation_y(std::f32::consts::FRAC_PI_2),
        Vec3::new(0.0, 0.5, 0.0),
    );
    let paw = tree.find("l_hind_foot").unwrap().index();
    // Nodes: 0 armature, 1..=n segments, n+1 the controller, n+2 the mesh.
    let ik = n + 1;
    let mut nodes = vec![json!({"name": "Armature", "children": [1, ik],
        "scale": [2.0, 2.0, 2.0], "rotation": Quat::from_rotation_y(std::f32::consts::FRAC_PI_2).to_array(),
        "translation": [0.0, 0.5, 0.0]})];
    for (i, s) in tree.segments().iter().enumerate() {
        let (t, r) = if i == paw {
            (Vec3::ZERO, Quat::IDENTITY)
        } else {
            (Vec3::from(s.rest.translation), s.rest.rotation)
        };
        let children: Vec<usize> = s
            .children
            .iter()
            .map(|c| c.index() + 1)
            .filter(|&c| c != paw + 1)
            .collect();
        let mut node = json!({"name": format!("bone_{}", s.name), "translation": t.to_array(), "rotation": r.to_array()});
        if !children.is_empty() {
            node["children"] = json!(children);
        }
        nodes.push(node);
    }
    let paw_rest = tree
        .get(bevy_fauna::anatomy::SegmentId(paw as u32))
        .rest_world;
    nodes.push(json!({"name": "ik_paw", "children": [paw + 1],
        "translation": Vec3::from(paw_rest.translation).to_array(), "rotation": paw_rest.rotation.to_array()}));
    nodes.push(json!({"name": "Cat", "mesh": 0, "skin": 0}));
    // World rest transforms, for the inverse bind matrices.
    let world = |i: usize| -> Mat4 {
        let f = if i == ik {
            paw_rest
        } else {
            tree.get(bevy_fauna::anatomy::SegmentId((i - 1) as u32))
                .rest_world
        };
        Mat4::from(armature)
            * Mat4::from_rotation_translation(f.rotation, Vec3::from(f.translation))
    };
    let joints: Vec<usize> = (1..=n + 1).collect();
    let mut bin: Vec<u8> = Vec::new();
    let mut views = Vec::new();
    let mut accessors = Vec::new();
    let mut push = |bytes: Vec<u8>,
                    component: u32,
                    count: usize,
                    kind: &str,
                    extra: serde_json::Value| {
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        views.push(json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()}));
        bin.extend(bytes);
        let mut a = json!({"bufferView": views.len() - 1, "componentType": component, "count": count, "type": kind});
        if let serde_json::Value::Object(m) = extra {
            for (k, v) in m {
                a[k] = v;
            }
        }
        accessors.push(a);
        accessors.len() - 1
    };
    let f32s = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let ibm: Vec<f32> = joints
        .iter()
        .flat_map(|&j| world(j).inverse().to_cols_array())
        .collect();
    let ibm = push(f32s(&ibm), 5126, joints.len(), "MAT4", json!({}));
    let positions: Vec<Vec3> = cat_skin
        .rest_positions
        .iter()
        .map(|p| armature.transform_point3(*p))
        .collect();
    let (lo, hi) = positions
        .iter()
        .fold((Vec3::MAX, Vec3::MIN), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    let pos = push(
        f32s(
            &positions
                .iter()
                .flat_map(|p| p.to_array())
                .collect::<Vec<_>>(),
        ),
        5126,
        positions.len(),
        "VEC3",
        json!({"min": lo.to_array(), "max": hi.to_array()}),
    );
    let joint_of: Vec<u16> = cat_skin
        .ellipsoid
        .iter()
        .map(|&e| tags[e as usize].segment.index() as u16)
        .collect();
    let j0 = push(
        joint_of
            .iter()
            .flat_map(|&j| [j, 0, 0, 0])
            .flat_map(u16::to_le_bytes)
            .collect(),
        5123,
        positions.len(),
        "VEC4",
        json!({}),
    );
    let w0 = push(
        f32s(&[1.0, 0.0, 0.0, 0.0].repeat(positions.len())),
        5126,
        positions.len(),
        "VEC4",
        json!({}),
    );
    let idx = push(
        cat_skin
            .triangles
            .iter()
            .flatten()
            .flat_map(|i| i.to_le_bytes())
            .collect(),
        5125,
        cat_skin.triangles.len() * 3,
        "SCALAR",
        json!({}),
    );
    // A clip swinging a front leg and the neck.
    let arm = tree.find("l_upper_arm").unwrap();
    let neck = tree.find("neck").unwrap();
    let times = push(
        f32s(&[0.0, 0.5, 1.0]),
        5126,
        3,
        "SCALAR",
        json!({"min": [0.0], "max": [1.0]}),
    );
    let swing = |id: bevy_fauna::anatomy::SegmentId, angle: f32| {
        let r = tree.get(id).rest.rotation;
        [r, r * Quat::from_rotation_x(angle), r]
            .iter()
            .flat_map(|q| q.to_array())
            .collect::<Vec<f32>>()
    };
    let arm_keys = push(f32s(&swing(arm, 0.8)), 5126, 3, "VEC4", json!({}));
    let neck_keys = push(f32s(&swing(neck, -0.5)), 5126, 3, "VEC4", json!({}));
    let doc = json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, n + 2]}],
        "nodes": nodes,
        "skins": [{"joints": joints, "inverseBindMatrices": ibm}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": pos, "JOINTS_0": j0, "WEIGHTS_0": w0}, "indices": idx}]}],
        "animations": [{"name": "Swing",
            "channels": [
                {"sampler": 0, "target": {"node": arm.index() + 1, "path": "rotation"}},
                {"sampler": 1, "target": {"node": neck.index() + 1, "path": "rotation"}}],
            "samplers": [
                {"input": times, "output": arm_keys, "interpolation": "LINEAR"},
                {"input": times, "output": neck_keys, "interpolation": "LINEAR"}]}],
        "buffers": [{"byteLength": bin.len()}],
        "bufferViews": views,
        "accessors": accessors,
    });
    let mut json_bytes = serde_json::to_vec(&doc).unwrap();
    while !json_bytes.len().is_multiple_of(4) {
        json_bytes.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let mut glb = b"glTF".to_vec();
    glb.extend(2u32.to_le_bytes());
    glb.extend(((28 + json_bytes.len() + bin.len()) as u32).to_le_bytes());
    glb.extend((json_bytes.len() as u32).to_le_bytes());
    glb.extend(b"JSON");
    glb.extend(&json_bytes);
    glb.extend((bin.len() as u32).to_le_bytes());
    glb.extend(b"BIN\0");
    glb.extend(&bin);

    let model = Model::from_slice(&glb, Path::new(".")).unwrap_or_else(|e| panic!("{e}"));
    let (report, parts) = imported(&model, "rigid_cat");
    // Segments with skin anchored to them (the cat's front paws have none).
    let weighted: std::collections::BTreeSet<u16> = joint_of.iter().copied().collect();
    assert_eq!(
        report.segments.len(),
        weighted.len(),
        "{:?}",
        report.segments
    );
    assert!(
        report.dropped.contains(&"ik_paw".to_string()),
        "{:?}",
        report.dropped
    );
    assert_eq!(report.dropped.len(), n + 1 - weighted.len());
    assert_eq!(
        report.reparented,
        vec![("bone_l_hind_foot".to_string(), "bone_l_shin".to_string())]
    );
    let anatomy = Anatomy::try_from(&parts).unwrap_or_else(|e| panic!("{e}"));
    let (skin, _) = load_or_grow(&anatomy, &parts).unwrap().unwrap();
    assert!(Topology::of(&skin.triangles).is_closed_manifold());
    let silhouette = silhouette_error(&model.positions, &skin.rest_positions, &skin.triangles);
    println!("rigid cat: silhouette error {silhouette:.4}");
    assert!(silhouette < 0.03, "silhouette error {silhouette}");
    // Pure rotations: the converted clip puts every joint where glTF does.
    let clips = parts.joint_clips(&anatomy).unwrap();
    let clip = &clips[0];
    let anim = &model.animations[0];
    let size = diagonal(&model.positions);
    let mut pose = anatomy.rest_pose();
    let mut frames = Vec::new();
    for k in 0..=6 {
        let t = k as f32 / 6.0;
        clip.sample(t, &mut pose);
        anatomy.tree.frames(&pose, &mut frames);
        let world = model.world_transforms(&model.locals_at(anim, t));
        for (i, s) in anatomy.tree.segments().iter().enumerate() {
            let node = model.nodes.iter().position(|nd| nd.name == s.name).unwrap();
            let theirs = Vec3::from(world[node].translation);
            let ours = Vec3::from(frames[i].translation);
            assert!(
                theirs.distance(ours) / size < 0.005,
                "{} at {t}: {theirs} vs {ours}",
                s.name
            );
        }
    }
    // Its own mesh as the skin (`--skin model`): welded closed, every point
    // anchored to its own joint's segment (rigid weights), and a clip
    // through it keeps seams shut and stays finite.
    let bound = bevy_fauna::gltf::bind::bind_model(
        &model,
        "rigid_cat",
        &bevy_fauna::gltf::ImportOptions::default(),
        0,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let skin = &bound.bound.skin;
    assert!(Topology::of(&skin.triangles).is_closed_manifold());
    assert_eq!(bound.bound.vertex_point.len(), model.positions.len());
    let tags = bound.anatomy.ellipsoid_tags();
    for (p, w) in bound.bound.point_weights.iter().enumerate() {
        let t = tags[skin.ellipsoid[p] as usize];
        let mut owners = vec![t.segment.0];
        if matches!(
            t.tissue,
            bevy_fauna::anatomy::Tissue::Muscle | bevy_fauna::anatomy::Tissue::Tendon
        ) {
            owners.push(
                bound.anatomy.muscles[t.component as usize]
                    .insertion_segment
                    .0,
            );
        }
        assert!(
            owners.contains(&w[0].0),
            "point {p}: {owners:?} vs {:?}",
            w[0]
        );
    }
    let lbs = bevy_fauna::skin::blend::BlendSkinning::new(
        &bound.anatomy,
        &skin.rest_positions,
        &bound.bound.point_weights,
    );
    let c = bevy_fauna::skin::compare::compare(
        &bound.anatomy,
        skin,
        &lbs,
        &bevy_fauna::skin::compare::CompareRun {
            clip: &bound.clips[0],
            frames: 60,
            fps: 60.0,
            settings: &RelaxSettings::default(),
            joint: None,
            authored: None,
        },
    );
    assert_eq!(c.nan_count, 0);
    assert!(c.deviation.0 < 0.01, "follows the rig: {:?}", c.deviation);
}

/// The husky and the horse with their own meshes (subdivided once, the
/// default) on the clip with the deepest bends and on the walk: no NaN,
/// at least LBS's volume, the skin following the animation (mean ≤ 1 % of
/// the diagonal from LBS, every point within 5 %); and the reason for
/// [`Skin::follow`]: riding one anchor rigidly, shared points stray
/// further and the surface stretches more (the rump tears in the jump).
#[test]
fn the_models_own_meshes_follow_their_clips_within_the_targets() {
    use bevy_fauna::skin::blend::BlendSkinning;
    use bevy_fauna::skin::compare::{CompareRun, compare};
    for (file, scale) in [("Husky.gltf", 0.3), ("Horse.gltf", 0.45)] {
        let mut m = model(file);
        m.scale(scale);
        let b = bevy_fauna::gltf::bind::bind_model(
            &m,
            "animal",
            &bevy_fauna::gltf::ImportOptions {
                scale,
                ..Default::default()
            },
            bevy_fauna::parts::DEFAULT_SUBDIVISION,
        )
        .unwrap();
        let skin = &b.bound.skin;
        let settings = RelaxSettings::default();
        for name in ["Gallop_Jump", "Walk"] {
            let clip = b.clips.iter().find(|c| c.name == name).unwrap();
            let frames = (clip.duration * 60.0).round() as usize;
            let run_with = |skin: &bevy_fauna::skin::Skin, settings: &RelaxSettings| {
                let lbs =
                    BlendSkinning::new(&b.anatomy, &skin.rest_positions, &b.bound.point_weights);
                let run = CompareRun {
                    clip,
                    frames,
                    fps: 60.0,
                    settings,
                    joint: None,
                    authored: None,
                };
                compare(&b.anatomy, skin, &lbs, &run)
            };
            let run = |skin: &bevy_fauna::skin::Skin| run_with(skin, &settings);
            let c = run(skin);
            println!(
                "{file} {name}: volume LBS {:.3} fauna {:.3}, from LBS {:.4} / {:.4}",
                c.volume_ratio.lbs.0, c.volume_ratio.fauna.0, c.deviation.0, c.deviation.1
            );
            assert_eq!(c.nan_count, 0, "{file} {name}");
            assert!(
                c.volume_ratio.fauna.0 >= c.volume_ratio.lbs.0,
                "{file} {name}: {c:?}"
            );
            assert!(c.deviation.0 <= 0.01, "{file} {name}: {c:?}");
            assert!(c.deviation.1 <= 0.05, "{file} {name}: {c:?}");
            if file == "Husky.gltf" && name == "Gallop_Jump" {
                // Delta Mush with the tissue floor: as smooth as LBS (the
                // issue's margins: +1 degree at p95, +5 at p99), where the
                // relaxed skin alone is not, and more volume than either
                // blend.
                let held = RelaxSettings {
                    mush: 3,
                    tissue_floor: true,
                    ..RelaxSettings::default()
                };
                let m = run_with(skin, &held);
                let (lbs, fauna) = (m.surface_change_deg.lbs, m.surface_change_deg.fauna);
                println!(
                    "mush and floor: surface {fauna:?} against LBS {lbs:?}, volume {:?}",
                    m.volume_ratio
                );
                assert!(
                    c.surface_change_deg.fauna.1 > c.surface_change_deg.lbs.1 + 5.0,
                    "{c:?}"
                );
                assert!(fauna.0 <= lbs.0 + 1.0 && fauna.1 <= lbs.1 + 5.0, "{m:?}");
                let best = m.volume_ratio.lbs.0.max(m.volume_ratio.dqs.0);
                assert!(m.volume_ratio.fauna.0 >= best, "{m:?}");
                assert_eq!(m.nan_count, 0);
                let mut rigid = skin.clone();
                rigid.follow_first.clear();
                rigid.follow.clear();
                let r = run(&rigid);
                assert!(
                    r.deviation.1 > 0.05 && r.deviation.1 > 1.5 * c.deviation.1,
                    "{r:?}"
                );
            }
        }
    }
}

/// Damaged models, as a broken export or a truncated download has them:
/// each is an error that names what is wrong (never a panic inside the glTF
/// reader, never minutes of work on absurd coordinates) from reading the
/// model, which `fauna import` and `compare`, binding and the asset loader
/// all go through.
#[test]
fn damaged_models_are_errors_naming_what_is_wrong() {
    use base64::Engine;
    use serde_json::{Value, json};
    type Damage = Box<dyn Fn(&mut Value, &mut Vec<u8>)>;
    let text = std::fs::read_to_string(Path::new(ROOT).join("assets/models/Husky.gltf")).unwrap();
    let doc: Value = serde_json::from_str(&text).unwrap();
    let b64 = base64::engine::general_purpose::STANDARD;
    let uri = doc["buffers"][0]["uri"].as_str().unwrap();
    let blob = b64.decode(uri.split_once(";base64,").unwrap().1).unwrap();
    // Where element `k` of accessor `a` starts in the buffer (the file's
    // accessors are tightly packed).
    let at = |doc: &Value, a: usize, k: usize, size: usize| {
        let acc = &doc["accessors"][a];
        let view = &doc["bufferViews"][acc["bufferView"].as_u64().unwrap() as usize];
        view["byteOffset"].as_u64().unwrap_or(0) as usize
            + acc["byteOffset"].as_u64().unwrap_or(0) as usize
            + k * size
    };
    let put = move |doc: &Value, blob: &mut Vec<u8>, a: usize, k: usize, x: f32| {
        let o = at(doc, a, k, 4);
        blob[o..o + 4].copy_from_slice(&x.to_le_bytes());
    };
    let prim = &doc["meshes"][0]["primitives"][0];
    let attr = |name: &str| prim["attributes"][name].as_u64().unwrap() as usize;
    let (positions, joints, weights) = (attr("POSITION"), attr("JOINTS_0"), attr("WEIGHTS_0"));
    let indices = prim["indices"].as_u64().unwrap() as usize;
    let matrices = doc["skins"][0]["inverseBindMatrices"].as_u64().unwrap() as usize;
    let sampler = &doc["animations"][0]["samplers"][0];
    let (times, count) = (
        sampler["input"].as_u64().unwrap() as usize,
        doc["accessors"][sampler["input"].as_u64().unwrap() as usize]["count"]
            .as_u64()
            .unwrap() as usize,
    );
    let rotation = doc["animations"][0]["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["target"]["path"] == "rotation")
        .map(|c| {
            doc["animations"][0]["samplers"][c["sampler"].as_u64().unwrap() as usize]["output"]
                .as_u64()
                .unwrap() as usize
        })
        .unwrap();
    let weights_view = doc["accessors"][weights]["bufferView"].as_u64().unwrap() as usize;
    let cases: Vec<(&str, Damage, Vec<String>)> = vec![
        (
            "joints of floats",
            Box::new(move |d, _| d["accessors"][joints]["componentType"] = json!(5126)),
            vec![
                format!("accessor {joints}"),
                "JOINTS_0".into(),
                "must be".into(),
            ],
        ),
        (
            "indices of floats",
            Box::new(move |d, _| d["accessors"][indices]["componentType"] = json!(5126)),
            vec!["indices".into(), "must be".into()],
        ),
        (
            "no positions",
            Box::new(move |d, _| d["accessors"][positions]["count"] = json!(0)),
            vec!["POSITION".into(), "no elements".into()],
        ),
        (
            "positions past their view",
            Box::new(move |d, _| d["accessors"][positions]["byteOffset"] = json!(4_000_000_000u64)),
            vec!["POSITION".into(), "run past".into()],
        ),
        (
            "a view past its buffer",
            Box::new(move |d, _| d["bufferViews"][weights_view]["byteOffset"] = json!(1_436_000)),
            vec!["WEIGHTS_0".into(), "runs past its buffer".into()],
        ),
        (
            "rotation keys of scalars",
            Box::new(move |d, _| d["accessors"][rotation]["type"] = json!("SCALAR")),
            vec!["animation".into(), "must be".into()],
        ),
        (
            "a vertex at 1e30",
            Box::new(move |d, b| put(d, b, positions, 15, 1e30)),
            vec!["vertex 5".into(), "more than".into()],
        ),
        (
            "a node far away",
            Box::new(move |d, _| d["nodes"][0]["translation"] = json!([1e30, 0.0, 0.0])),
            vec!["translation".into(), "more than".into()],
        ),
        (
            "a key at 1e30 s",
            Box::new(move |d, b| put(d, b, times, count - 1, 1e30)),
            vec!["animation".into(), "3600".into()],
        ),
        (
            "a singular bind matrix",
            Box::new(move |d, b| {
                for k in 0..16 {
                    put(d, b, matrices, k, 0.0);
                }
            }),
            vec!["inverse bind matrix of joint 0".into()],
        ),
    ];
    for (name, damage, expect) in cases {
        let (mut d, mut b) = (doc.clone(), blob.clone());
        damage(&mut d, &mut b);
        d["buffers"][0]["uri"] = json!(format!(
            "data:application/octet-stream;base64,{}",
            b64.encode(&b)
        ));
        let bytes = d.to_string();
        let err = match Model::from_slice(bytes.as_bytes(), Path::new(ROOT)) {
            Ok(m) => panic!(
                "{name}: read without an error ({} vertices)",
                m.positions.len()
            ),
            Err(e) => e.to_string(),
        };
        for e in &expect {
            assert!(err.contains(e.as_str()), "{name}: {e:?} in {err:?}");
        }
    }
}

/// The reference of `pose_deviation`: where the model's own animation puts
/// the points riding one joint. With no channel every point is at rest;
/// a clip that only slides the model's top node moves every one of them by
/// that slide; and the husky's own clips, resampled with their root motion,
/// keep those points within 0.3 % of the diagonal of it.
#[test]
fn the_models_own_animation_places_the_points_riding_one_joint() {
    use bevy_fauna::gltf::{Animation, Channel, Interpolation, Path3};
    use bevy_fauna::skin::blend::BlendSkinning;
    use bevy_fauna::skin::compare::{CompareRun, compare};
    let mut m = model("Husky.gltf");
    m.scale(0.3);
    let b = bevy_fauna::gltf::bind::bind_model(
        &m,
        "husky",
        &bevy_fauna::gltf::ImportOptions {
            scale: 0.3,
            ..Default::default()
        },
        0,
    )
    .unwrap();
    let skin = &b.bound.skin;
    let weights = &b.bound.point_weights;
    let top = (0..m.nodes.len())
        .find(|&n| {
            m.nodes[n].parent.is_none()
                && m.joints.iter().any(|&j| {
                    let mut at = Some(j);
                    while let Some(x) = at {
                        if x == n {
                            return true;
                        }
                        at = m.nodes[x].parent;
                    }
                    false
                })
        })
        .unwrap();
    let t0 = m.nodes[top].trs.0;
    let slide = Vec3::new(0.5, 0.0, 0.0);
    let mut moved = m.clone();
    moved.animations = vec![
        Animation {
            name: "still".into(),
            channels: Vec::new(),
            duration: 1.0,
        },
        Animation {
            name: "slide".into(),
            channels: vec![Channel {
                node: top,
                path: Path3::Translation,
                interpolation: Interpolation::Linear,
                times: vec![0.0, 1.0],
                values: vec![t0.extend(0.0), (t0 + slide).extend(0.0)],
            }],
            duration: 1.0,
        },
    ];
    let still = bevy_fauna::gltf::bind::authored(&moved, "still", &b.anatomy, skin, weights)
        .expect("points ride one joint");
    // A fifth of the husky's points (its weights are smooth).
    assert!(
        still.points.len() > skin.len() / 8,
        "{} of {}",
        still.points.len(),
        skin.len()
    );
    let mut at = vec![Vec3::ZERO; still.points.len()];
    (still.at)(0.7, &mut at);
    for (&i, p) in still.points.iter().zip(&at) {
        assert!(
            p.distance(skin.rest_positions[i as usize]) < 1e-4,
            "point {i}"
        );
    }
    let slid =
        bevy_fauna::gltf::bind::authored(&moved, "slide", &b.anatomy, skin, weights).unwrap();
    (slid.at)(1.0, &mut at);
    // The top node's own frame may scale the slide (the file's units).
    let shift = at[0] - skin.rest_positions[slid.points[0] as usize];
    assert!(shift.length() > 0.01, "{shift}");
    for (&i, p) in slid.points.iter().zip(&at) {
        let d = *p - skin.rest_positions[i as usize];
        assert!(d.distance(shift) < 1e-3, "point {i}: {d} vs {shift}");
    }
    assert!(bevy_fauna::gltf::bind::authored(&moved, "nope", &b.anatomy, skin, weights).is_none());
    // On the husky's own clips, resampled onto the segment tree with their
    // root motion: within 0.3 % of the diagonal, the idle and the jump
    // alike; the jump without its root motion (as the clips were before)
    // strays by several per cent.
    let lbs = BlendSkinning::new(&b.anatomy, &skin.rest_positions, weights);
    let deviation = |clip: &bevy_fauna::animation::JointClip| {
        let reference = bevy_fauna::gltf::bind::authored(&m, &clip.name, &b.anatomy, skin, weights);
        let settings = RelaxSettings::default();
        compare(
            &b.anatomy,
            skin,
            &lbs,
            &CompareRun {
                clip,
                frames: (clip.duration * 60.0) as usize,
                fps: 60.0,
                settings: &settings,
                joint: None,
                authored: reference.as_ref(),
            },
        )
        .pose_deviation
        .unwrap()
    };
    let clip = |name: &str| b.clips.iter().find(|c| c.name == name).unwrap().clone();
    let (idle, jump) = (deviation(&clip("Idle")), deviation(&clip("Gallop_Jump")));
    for d in [idle, jump] {
        assert!(
            d.fauna <= 0.003 && d.lbs <= 0.003 && d.dqs <= 0.003,
            "{idle:?} {jump:?}"
        );
    }
    let mut grounded = clip("Gallop_Jump");
    assert!(!grounded.root.is_empty(), "the jump has root motion");
    grounded.root.clear();
    let lost = deviation(&grounded);
    assert!(lost.lbs > 0.02, "{lost:?}");
}
