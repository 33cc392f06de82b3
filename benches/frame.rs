//! The per-frame skin update (muscles, reprojection, relaxation, store,
//! normals) against a plain CPU linear-blend-skinning pass over the same
//! mesh, and a headless app with 100 animals animating.
//! Run with `cargo bench --bench frame`; figures go in README.

use bevy::math::Vec3;
use bevy_fauna::anatomy::{Anatomy, AnatomyState, Pose};
use bevy_fauna::animation::JointClip;
use bevy_fauna::parts::load::AnimalParts;
use bevy_fauna::skin::blend::BlendSkinning;
use bevy_fauna::skin::{RelaxSettings, SkinParams, SkinState, SweepOrder, grow};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn two_armed() -> Anatomy {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/animals/two_armed/two_armed.animal.ron"
    );
    Anatomy::try_from(&AnimalParts::load(path).expect("parts")).expect("anatomy")
}

fn frame(c: &mut Criterion) {
    let anatomy = two_armed();
    let clip = JointClip::sweep(&anatomy, 60.0, 0.5);
    let mut group = c.benchmark_group("frame");
    for resolution in [60, 83] {
        let params = SkinParams {
            resolution,
            filter_iterations: 7,
            min_anchor_distance: 0.01,
            ..Default::default()
        };
        let (skin, _) = grow(&anatomy, &params).expect("skin");
        println!("two_armed at {resolution}: {} vertices", skin.len());
        // The default (3 over-relaxed Gauss–Seidel sweeps), without
        // sleeping, one sweep, the previous default (4 Chebyshev-accelerated
        // Jacobi iterations) and the paper's 5 plain Jacobi iterations.
        let default = RelaxSettings::default();
        for (iterations, sleep, order, chebyshev) in [
            (1, true, SweepOrder::GaussSeidel, false),
            (default.iterations, true, SweepOrder::GaussSeidel, false),
            (default.iterations, false, SweepOrder::GaussSeidel, false),
            (4, true, SweepOrder::Jacobi, true),
            (5, true, SweepOrder::Jacobi, false),
        ] {
            let settings = RelaxSettings {
                iterations,
                sleep: if sleep { default.sleep } else { 0.0 },
                order,
                chebyshev,
                ..Default::default()
            };
            let tag = match (sleep, order, chebyshev) {
                (_, SweepOrder::Jacobi, true) => "_chebyshev",
                (_, SweepOrder::Jacobi, false) => "_jacobi",
                (false, ..) => "_nosleep",
                _ => "",
            };
            let mut pose = Pose::rest(&anatomy.tree);
            let mut state = AnatomyState::default();
            let mut sim = SkinState::new(&skin, &anatomy);
            let mut t = 0.0;
            group.bench_function(
                format!("two_armed_{}v_{iterations}it{tag}", skin.len()),
                |b| {
                    b.iter(|| {
                        t += 1.0 / 60.0;
                        clip.sample(t, &mut pose);
                        state.update(&anatomy, &pose);
                        black_box(sim.step(&skin, &state.ellipsoids, &settings))
                    })
                },
            );
        }
        // The stages alone, in a bent pose (where the springs work; without
        // sleeping, which would soon skip the repeated relaxation).
        let settings = RelaxSettings {
            iterations: 1,
            sleep: 0.0,
            ..Default::default()
        };
        let mut pose = Pose::rest(&anatomy.tree);
        clip.sample(0.3, &mut pose);
        let state = AnatomyState::new(&anatomy, &pose);
        let mut sim = SkinState::new(&skin, &anatomy);
        let e = &state.ellipsoids;
        let n = skin.len();
        group.bench_function(format!("stage_reproject_{n}v"), |b| {
            b.iter(|| sim.reproject(&skin, e))
        });
        group.bench_function(format!("stage_relax_1it_{n}v"), |b| {
            b.iter(|| black_box(sim.relax(&skin, e, &settings)))
        });
        group.bench_function(format!("stage_store_{n}v"), |b| {
            b.iter(|| sim.store_local(&skin, e))
        });
        group.bench_function(format!("stage_normals_{n}v"), |b| {
            b.iter(|| sim.compute_normals(&skin))
        });
        let mut anatomy_state = AnatomyState::default();
        group.bench_function(format!("stage_anatomy_{n}v"), |b| {
            b.iter(|| {
                clip.sample(0.3, &mut pose);
                anatomy_state.update(&anatomy, &pose);
            })
        });
        // Held still in a bent pose once settled: sleeping skin costs only
        // its reprojection, store and normals.
        let settings = RelaxSettings::default();
        let mut sim = SkinState::new(&skin, &anatomy);
        for _ in 0..600 {
            sim.step(&skin, e, &settings);
        }
        println!("held still: {} of {n} points awake", sim.awake_count());
        group.bench_function(format!("two_armed_{n}v_held_still"), |b| {
            b.iter(|| black_box(sim.step(&skin, e, &settings)))
        });
        let mut lbs = BlendSkinning::nearest_segments(&anatomy, &skin.rest_positions);
        let mut pose = Pose::rest(&anatomy.tree);
        let mut frames = Vec::new();
        let mut out = vec![Vec3::ZERO; skin.len()];
        let mut t = 0.0;
        group.bench_function(format!("lbs_baseline_{}v", skin.len()), |b| {
            b.iter(|| {
                t += 1.0 / 60.0;
                clip.sample(t, &mut pose);
                anatomy.tree.frames(&pose, &mut frames);
                lbs.pose(&frames, &mut out);
                black_box(&out);
            })
        });
    }
    group.finish();
}

fn herd(c: &mut Criterion) {
    let mut group = c.benchmark_group("herd");
    group.sample_size(20);
    // The asset's own skin (60 cells), and one grown at 83 cells: the
    // ~5,500-vertex animal of the target.
    for resolution in [None, Some(83)] {
        herd_of(&mut group, resolution);
    }
    group.finish();
}

fn herd_of(
    group: &mut criterion::BenchmarkGroup<criterion::measurement::WallTime>,
    resolution: Option<u32>,
) {
    use bevy::animation::AnimationPlugin;
    use bevy::prelude::*;
    use bevy::transform::TransformPlugin;
    use bevy_fauna::prelude::*;
    let mut app = App::new();
    // On 2 cores Bevy's default split gives the compute pool (which runs
    // `par_iter`) a single thread, beside one for IO and one for async
    // compute; ask for two compute threads so the herd uses both cores.
    let tasks = bevy::app::TaskPoolPlugin {
        task_pool_options: bevy::app::TaskPoolOptions::with_num_threads(4),
    };
    app.add_plugins((
        MinimalPlugins.set(tasks),
        bevy::asset::AssetPlugin {
            file_path: concat!(env!("CARGO_MANIFEST_DIR"), "/assets").into(),
            ..Default::default()
        },
        TransformPlugin,
        AnimationPlugin,
        FaunaPlugins::default(),
    ));
    let handle: Handle<AnimalAsset> = app
        .world()
        .resource::<AssetServer>()
        .load("animals/two_armed/two_armed.animal.ron");
    let animals: Vec<Entity> = (0..100)
        .map(|i| {
            app.world_mut()
                .spawn((
                    Animal(handle.clone()),
                    Transform::from_xyz((i % 10) as f32 * 3.0, 0.0, (i / 10) as f32 * 3.0),
                ))
                .id()
        })
        .collect();
    let start = std::time::Instant::now();
    while animals
        .iter()
        .any(|e| app.world().get::<AnimalRig>(*e).is_none())
    {
        assert!(start.elapsed().as_secs() < 120, "animals did not load");
        app.update();
    }
    if let Some(resolution) = resolution {
        let params = SkinParams {
            resolution,
            filter_iterations: 7,
            min_anchor_distance: 0.01,
            ..Default::default()
        };
        let mut assets = app.world_mut().resource_mut::<Assets<AnimalAsset>>();
        let mut asset = assets.get_mut(&handle).expect("asset");
        let (skin, _) = grow(&asset.anatomy, &params).expect("skin");
        asset.skin = Some(std::sync::Arc::new(skin));
    }
    app.update();
    app.update();
    let vertices = {
        let skin = app
            .world()
            .get::<RigSkin>(animals[0])
            .expect("a skin")
            .entity();
        app.world().get::<SkinVertices>(skin).unwrap().skin.len()
    };
    let node = app
        .world()
        .resource::<Assets<AnimalAsset>>()
        .get(&handle)
        .and_then(|a| a.clip("wave").map(|c| c.node))
        .expect("wave clip");
    for (i, e) in animals.iter().enumerate() {
        let mut player = app.world_mut().get_mut::<AnimationPlayer>(*e).unwrap();
        player.play(node).repeat().seek_to(i as f32 * 0.02);
    }
    group.bench_function(
        format!("app_update_100_two_armed_{vertices}v_default"),
        |b| b.iter(|| app.update()),
    );
    // Level of detail: the herd spread over 100 m in front of one camera,
    // a few near (full relaxation), most far (fewer iterations, or none).
    use bevy::camera::{PerspectiveProjection, Projection};
    for (i, e) in animals.iter().enumerate() {
        let x = ((i % 5) as f32 - 2.0) * 2.0 * (1.0 + i as f32 / 20.0);
        app.world_mut()
            .entity_mut(*e)
            .insert(Transform::from_xyz(x, 0.0, -3.0 - i as f32));
    }
    app.world_mut().spawn((
        Transform::from_xyz(0.0, 1.5, 0.0).looking_at(Vec3::new(0.0, 0.5, -50.0), Vec3::Y),
        Projection::Perspective(PerspectiveProjection::default()),
    ));
    app.world_mut().resource_mut::<FaunaSettings>().lod =
        Some(bevy_fauna::detail::LevelOfDetail::default());
    app.update();
    app.update();
    let levels: Vec<u32> = animals
        .iter()
        .filter_map(|e| {
            let skin = app.world().get::<RigSkin>(*e)?.entity();
            app.world()
                .get::<bevy_fauna::detail::SkinDetail>(skin)
                .map(|d| d.iterations)
        })
        .collect();
    let count = |n: u32| levels.iter().filter(|&&l| l == n).count();
    println!(
        "level of detail over 100 m: {} at {} iterations, {} at 2, {} at 1, {} at 0",
        count(RelaxSettings::default().iterations),
        RelaxSettings::default().iterations,
        count(2),
        count(1),
        count(0)
    );
    group.bench_function(
        format!("app_update_100_two_armed_{vertices}v_lod_spread_100m"),
        |b| b.iter(|| app.update()),
    );
}

/// A model's own mesh as the skin (the husky, subdivided once as a spec
/// does by default): the stages and
/// the LBS pass over the same points with the model's own weights.
#[cfg(feature = "gltf")]
fn model(c: &mut Criterion) {
    use bevy_fauna::gltf::{ImportOptions, Model, bind::bind_model};
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/models/Husky.gltf");
    let mut model = Model::read(std::path::Path::new(path)).expect("model");
    model.scale(0.3);
    let options = ImportOptions {
        scale: 0.3,
        ..Default::default()
    };
    let bound = bind_model(
        &model,
        "husky",
        &options,
        bevy_fauna::parts::DEFAULT_SUBDIVISION,
    )
    .expect("bound");
    let (anatomy, skin) = (&bound.anatomy, &bound.bound.skin);
    let clip = bound
        .clips
        .iter()
        .find(|c| c.name == "Gallop_Jump")
        .expect("clip");
    let n = skin.len();
    let mut group = c.benchmark_group("model");
    let mut pose = Pose::rest(&anatomy.tree);
    clip.sample(0.4, &mut pose);
    let state = AnatomyState::new(anatomy, &pose);
    let e = &state.ellipsoids;
    let settings = RelaxSettings {
        iterations: 1,
        sleep: 0.0,
        ..Default::default()
    };
    let mut sim = SkinState::new(skin, anatomy);
    group.bench_function(format!("husky_{n}v_stage_reproject"), |b| {
        b.iter(|| sim.reproject(skin, e))
    });
    group.bench_function(format!("husky_{n}v_stage_relax_1it"), |b| {
        b.iter(|| black_box(sim.relax(skin, e, &settings)))
    });
    group.bench_function(format!("husky_{n}v_stage_store"), |b| {
        b.iter(|| sim.store_local(skin, e))
    });
    group.bench_function(format!("husky_{n}v_stage_normals"), |b| {
        b.iter(|| sim.compute_normals(skin))
    });
    let settings = RelaxSettings::default();
    group.bench_function(format!("husky_{n}v_step_default"), |b| {
        b.iter(|| black_box(sim.step(skin, e, &settings)))
    });
    let mut lbs = BlendSkinning::new(anatomy, &skin.rest_positions, &bound.bound.point_weights);
    let mut out = Vec::new();
    group.bench_function(format!("husky_{n}v_lbs"), |b| {
        b.iter(|| {
            lbs.pose(&state.frames, &mut out);
            black_box(&out);
        })
    });
    let mut dqs = lbs
        .clone()
        .with_method(bevy_fauna::skin::blend::BlendMethod::DualQuaternion);
    group.bench_function(format!("husky_{n}v_dqs"), |b| {
        b.iter(|| {
            dqs.pose(&state.frames, &mut out);
            black_box(&out);
        })
    });
    group.finish();
}

#[cfg(not(feature = "gltf"))]
fn model(_: &mut Criterion) {}

criterion_group!(benches, frame, herd, model);
criterion_main!(benches);
