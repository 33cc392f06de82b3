//! glTF in and out: the Husky and the Horse (CC0, `assets/models/`)
//! imported, skinned and animated by their own clips; a baked export loaded
//! back by Bevy's glTF loader.
#![cfg(feature = "gltf")]

use bevy::math::Vec3;
use bevy_fauna::anatomy::{Anatomy, AnatomyState};
use bevy_fauna::gltf::import::{ImportOptions, import, silhouette_error};
use bevy_fauna::gltf::{Model, export::ExportOptions, export::export_glb};
use bevy_fauna::parts::load::AnimalParts;
use bevy_fauna::skin::topology::Topology;
use bevy_fauna::skin::{RelaxSettings, SkinState, load_or_grow};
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
    let anatomy = Anatomy::build(&parts).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        anatomy.tree.len() >= 40,
        "{name}: {} segments",
        anatomy.tree.len()
    );
    assert_eq!(anatomy.muscles.len(), 4 * (anatomy.tree.len() - 1));
    let (skin, _) = load_or_grow(&anatomy, &parts).unwrap().unwrap();
    let topology = Topology::of(&skin.triangles);
    assert!(topology.is_closed_manifold(), "{name}: {topology:?}");
    // The grown skin has the model's shape.
    let silhouette = silhouette_error(&model, &skin.rest_positions);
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
    let anatomy = Anatomy::build(&parts).unwrap();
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
