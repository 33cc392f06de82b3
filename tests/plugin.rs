//! The plugin in a headless app: MinimalPlugins, assets, animation, a
//! manual clock.

use bevy::animation::AnimationPlugin;
use bevy::asset::AssetPlugin;
use bevy::mesh::{Mesh, VertexAttributeValues};
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy::transform::TransformPlugin;
use bevy_fauna::components::{AuthoredMuscle, PresentEllipsoids};
use bevy_fauna::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Duration;

const SPEC: &str = "animals/two_armed/two_armed.animal.ron";

fn app_with_root(root: &Path, watch: bool) -> App {
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        AssetPlugin {
            file_path: root.to_string_lossy().into_owned(),
            watch_for_changes_override: Some(watch),
            ..Default::default()
        },
        TransformPlugin,
        AnimationPlugin,
        FaunaPlugins::default(),
    ))
    .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f32(
        1.0 / 60.0,
    )));
    app
}

fn app() -> App {
    app_with_root(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets"), false)
}

/// Runs `n` frames.
fn tick_app(app: &mut App, n: usize) {
    for _ in 0..n {
        app.update();
    }
}

/// Updates until `done` or a time limit (asset loads run on other threads).
fn tick_until(app: &mut App, mut done: impl FnMut(&mut App) -> bool) {
    let start = std::time::Instant::now();
    while !done(app) {
        assert!(start.elapsed() < Duration::from_secs(60), "timed out");
        app.update();
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn spawn(app: &mut App) -> Entity {
    let handle = app.world().resource::<AssetServer>().load(SPEC);
    let e = app.world_mut().spawn(Animal(handle)).id();
    tick_until(app, |app| app.world().get::<AnimalRig>(e).is_some());
    tick_app(app, 2);
    e
}

/// The relaxed skin's points of `animal` (its skin state, not the mesh).
fn state_positions(app: &App, animal: Entity) -> Vec<Vec3> {
    let skin = app.world().get::<RigSkin>(animal).unwrap().entity();
    let motion = app.world().get::<SkinMotion>(skin).unwrap();
    motion.state.positions.clone()
}

fn mesh_positions(app: &App, animal: Entity) -> Vec<Vec3> {
    let skin = app.world().get::<RigSkin>(animal).unwrap().entity();
    let motion = app.world().get::<SkinMotion>(skin).unwrap();
    let mesh = app
        .world()
        .resource::<Assets<Mesh>>()
        .get(&motion.mesh)
        .unwrap();
    match mesh.attribute(Mesh::ATTRIBUTE_POSITION).unwrap() {
        VertexAttributeValues::Float32x3(v) => v.iter().map(|p| Vec3::from(*p)).collect(),
        _ => panic!("positions are Float32x3"),
    }
}

/// Poses the two-armed structure with its left elbow bent a right angle.
fn bend_left_elbow(app: &mut App, e: Entity) {
    let rig = app.world().get::<AnimalRig>(e).unwrap().clone();
    let elbow = rig.anatomy.tree.find("l_lower_arm").unwrap();
    let mut pose = rig.anatomy.rest_pose();
    pose.set(elbow, Quat::from_rotation_x(std::f32::consts::FRAC_PI_2));
    app.world_mut().entity_mut(e).insert(AnimalPose(pose));
}

/// How many points moved more than 5 cm.
fn moved_points(now: &[Vec3], before: &[Vec3]) -> usize {
    now.iter()
        .zip(before)
        .filter(|(a, b)| (**a - **b).length() > 0.05)
        .count()
}

/// Plays the animal's clip `name` on its AnimationPlayer, repeating.
fn play_clip(app: &mut App, animal: Entity, name: &str) {
    let handle = app.world().get::<Animal>(animal).unwrap().0.clone();
    let node = app
        .world()
        .resource::<Assets<AnimalAsset>>()
        .get(&handle)
        .unwrap()
        .clip(name)
        .unwrap_or_else(|| panic!("no clip {name}"))
        .node;
    app.world_mut()
        .get_mut::<AnimationPlayer>(animal)
        .unwrap()
        .play(node)
        .repeat();
}

fn muscle_entity(app: &mut App, name: &str) -> Entity {
    let mut q = app.world_mut().query::<(Entity, &AuthoredMuscle)>();
    q.iter(app.world())
        .find(|(_, m)| m.0.name == name)
        .map(|(e, _)| e)
        .unwrap()
}

#[test]
fn spawning_builds_segments_parts_and_a_skin_mesh() {
    let mut app = app();
    let e = spawn(&mut app);
    let segments = app.world().get::<RigSegments>(e).unwrap().clone();
    assert_eq!(segments.len(), 7);
    assert_eq!(app.world().get::<RigParts>(e).unwrap().len(), 7 + 24 + 2);
    let skin = app
        .world()
        .get::<RigSkin>(e)
        .map(RigSkin::entity)
        .expect("two_armed has a skin");
    let vertices = app.world().get::<SkinVertices>(skin).unwrap().skin.len();
    assert!(vertices > 1000);
    assert_eq!(mesh_positions(&app, e).len(), vertices);
    assert!(app.world().get::<Mesh3d>(skin).is_some());
    // Segment entities form a hierarchy under the animal.
    let root_seg = segments[0];
    assert_eq!(app.world().get::<ChildOf>(root_seg).unwrap().parent(), e);
    let names: Vec<String> = segments
        .iter()
        .map(|s| app.world().get::<Name>(s).unwrap().to_string())
        .collect();
    assert!(names.contains(&"l_lower_arm".to_string()));
}

#[test]
fn bending_an_elbow_bulges_the_flexor_and_the_skin_follows() {
    let mut app = app();
    let e = spawn(&mut app);
    let rest_positions = mesh_positions(&app, e);
    let flexor = muscle_entity(&mut app, "l_lower_arm_flexor");
    let rest_body = app.world().get::<PresentEllipsoids>(flexor).unwrap().0[1];

    bend_left_elbow(&mut app, e);
    tick_app(&mut app, 3);

    let body = app.world().get::<PresentEllipsoids>(flexor).unwrap().0[1];
    assert!(body.axes.z < rest_body.axes.z, "the flexor shortens");
    assert!(body.axes.x > rest_body.axes.x, "and bulges");
    let v = |a: Vec3| a.x * a.y * a.z;
    assert!(
        (v(body.axes) / v(rest_body.axes) - 1.0).abs() < 1e-4,
        "volume constant"
    );

    let positions = mesh_positions(&app, e);
    assert!(
        positions.iter().all(|p| p.is_finite()),
        "no NaN in the mesh"
    );
    let moved = moved_points(&positions, &rest_positions);
    assert!(moved > 50, "the skin follows ({moved} points moved)");
    let skin = app.world().get::<RigSkin>(e).unwrap().entity();
    let motion = app.world().get::<SkinMotion>(skin).unwrap();
    assert!(motion.state.max_distance_to_virtual_anchor() < 0.3);
    let r = &motion.state.residuals;
    assert!(!r.is_empty());
    assert!(r.windows(2).all(|w| w[1] <= w[0] * 1.001 + 1e-7), "{r:?}");
}

/// What a user system in `FaunaStep::StoreLocal` sees and does: the skin
/// has moved this frame by then (reprojection, relaxation and store run in
/// one pass in `Relax`), and points it moves reach the mesh (gathered in
/// `WriteMesh`, then swapped in). Parts carry no transform to propagate.
#[test]
fn a_system_after_the_skin_pass_sees_this_frame_and_its_edits_reach_the_mesh() {
    #[derive(Resource, Default)]
    struct Seen(Vec<Vec3>);
    fn lift(mut skins: Query<&mut SkinMotion>, mut seen: ResMut<Seen>) {
        for mut m in &mut skins {
            seen.0 = m.state.positions.clone();
            m.state.positions[0] += Vec3::Y;
        }
    }
    let mut app = app();
    app.init_resource::<Seen>();
    app.add_systems(PostUpdate, lift.in_set(FaunaStep::StoreLocal));
    let e = spawn(&mut app);
    for part in app.world().get::<RigParts>(e).unwrap().iter() {
        assert!(app.world().get::<Transform>(part).is_none());
    }
    let before = mesh_positions(&app, e);
    bend_left_elbow(&mut app, e);
    app.update();
    let seen = app.world().resource::<Seen>().0.clone();
    let after = mesh_positions(&app, e);
    let moved = moved_points(&seen, &before);
    assert!(
        moved > 50,
        "the system saw this frame's skin ({moved} moved)"
    );
    assert_eq!(after[0], seen[0] + Vec3::Y, "its edit reached the mesh");
    assert_eq!(after[1..], seen[1..]);
}

#[test]
fn a_clip_drives_the_joints_through_the_animation_player() {
    let mut app = app();
    let e = spawn(&mut app);
    play_clip(&mut app, e, "wave");
    let before = mesh_positions(&app, e);
    tick_app(&mut app, 40);
    let after = mesh_positions(&app, e);
    let moved = before
        .iter()
        .zip(&after)
        .filter(|(a, b)| (**a - **b).length() > 0.02)
        .count();
    assert!(moved > 50, "{moved} points moved");
    assert!(after.iter().all(|p| p.is_finite()));
}

#[test]
fn baked_playback_reproduces_the_relaxed_frames() {
    use bevy_fauna::skin::motion::playback::bake_clip;
    let mut app = app();
    let e = spawn(&mut app);
    let asset = asset_of(&app, e);
    let settings = app.world().resource::<FaunaSettings>().relax.clone();
    let clip = asset.clip("wave").unwrap().joints.clone();
    let skin = asset.skin.clone().unwrap();
    let baked = std::sync::Arc::new(bake_clip(&asset.anatomy, &skin, &clip, 60.0, &settings));
    assert_eq!(baked.frames(), 120);
    // The baked frames are the relaxed ones: run the same frames live.
    let mut pose = asset.anatomy.rest_pose();
    let mut state = AnatomyState::default();
    let mut sim = bevy_fauna::skin::SkinState::new(&skin, &asset.anatomy);
    for f in 0..=30 {
        clip.sample(f as f32 / 60.0, &mut pose);
        state.update(&asset.anatomy, &pose);
        sim.step(&skin, &state.ellipsoids, &settings);
    }
    assert_eq!(baked.frame(30).0, &sim.positions[..]);
    // Playing it writes those frames into the mesh without relaxing.
    let skin_entity = app.world().get::<RigSkin>(e).map(RigSkin::entity).unwrap();
    app.world_mut()
        .entity_mut(skin_entity)
        .insert(BakedPlayback::new(baked.clone()));
    tick_app(&mut app, 1);
    let t = app.world().get::<BakedPlayback>(skin_entity).unwrap().time;
    let f = baked.frame_at(t);
    assert_eq!(mesh_positions(&app, e), baked.frame(f).0);
}

/// The animal's loaded asset.
fn asset_of(app: &App, e: Entity) -> AnimalAsset {
    let handle = app.world().get::<Animal>(e).unwrap().0.clone();
    app.world()
        .resource::<Assets<AnimalAsset>>()
        .get(&handle)
        .unwrap()
        .clone()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for f in std::fs::read_dir(from).unwrap() {
        let f = f.unwrap().path();
        if f.is_file() {
            std::fs::copy(&f, to.join(f.file_name().unwrap())).unwrap();
        }
    }
}

fn temp_assets(tag: &str) -> PathBuf {
    let root = std::env::temp_dir().join(format!("fauna-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    copy_dir(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/animals/two_armed"),
        &root.join("animals/two_armed"),
    );
    root
}

fn hand_axes(app: &App, e: Entity) -> Vec3 {
    let rig = app.world().get::<AnimalRig>(e).unwrap();
    rig.anatomy.stuffings[0].ellipsoid.axes
}

#[test]
fn hot_reload_updates_the_live_animal_and_survives_a_broken_file() {
    let root = temp_assets("reload");
    let mut app = app_with_root(&root, true);
    let e = spawn(&mut app);
    let stuffing = root.join("animals/two_armed/two_armed.stuffing.ron");
    let text = std::fs::read_to_string(&stuffing).unwrap();
    let before = hand_axes(&app, e);
    tick_app(&mut app, 5);
    std::fs::write(
        &stuffing,
        text.replace("(0.08, 0.045, 0.13)", "(0.1, 0.05, 0.15)"),
    )
    .unwrap();
    tick_until(&mut app, |app| (hand_axes(app, e) - before).length() > 1e-3);
    let grown = hand_axes(&app, e);
    assert!((grown - Vec3::new(0.1, 0.05, 0.15)).length() < 1e-5);

    // A broken edit: logged (waited for: the error arrives, so the edit
    // was processed), and the animal stays as it was.
    std::fs::write(&stuffing, "(stuffings: [(name: \"x\", segment: \"tail\"").unwrap();
    tick_until(&mut app, |app| load_error(app, e).is_some());
    assert_eq!(hand_axes(&app, e), grown);
    assert!(mesh_positions(&app, e).iter().all(|p| p.is_finite()));

    // A later good file is picked up.
    std::fs::write(&stuffing, text).unwrap();
    tick_until(&mut app, |app| (hand_axes(app, e) - before).length() < 1e-6);
    let _ = std::fs::remove_dir_all(&root);
}

fn load_error(app: &App, e: Entity) -> Option<String> {
    app.world().get::<AnimalLoadError>(e).map(|m| m.0.clone())
}

#[test]
fn hot_reload_faults_keep_the_last_good_animal() {
    let root = temp_assets("faults");
    let mut app = app_with_root(&root, true);
    let e = spawn(&mut app);
    let stuffing = root.join("animals/two_armed/two_armed.stuffing.ron");
    let text = std::fs::read_to_string(&stuffing).unwrap();
    let good = hand_axes(&app, e);
    // Settled at rest first (the first frames relax the grown skin by
    // 1e-4 m), so "where it was" is a fixed place.
    tick_app(&mut app, 120);
    let mesh = mesh_positions(&app, e);
    let skin = app.world().get::<RigSkin>(e).unwrap().entity();
    let unchanged = |app: &App| {
        assert_eq!(hand_axes(app, e), good);
        // Not rebuilt: the same skin entity, its mesh where it was (the
        // animal stands at rest; relaxation still creeps by 1e-5 m).
        assert_eq!(app.world().get::<RigSkin>(e).unwrap().entity(), skin);
        let now = mesh_positions(app, e);
        assert_eq!(now.len(), mesh.len());
        let moved = now
            .iter()
            .zip(&mesh)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0f32, f32::max);
        assert!(moved < 1e-3, "the skin moved by {moved}");
    };

    // Deleted: Bevy's watcher reports nothing on a deletion (no reload, no
    // error: nothing to wait for), so what is observable is the file
    // coming back: a broken one below is reported as that file's error,
    // not a missing file's, and the animal is the one it was before the
    // deletion.
    std::fs::remove_file(&stuffing).unwrap();
    tick_app(&mut app, 3);
    assert!(load_error(&app, e).is_none());
    unchanged(&app);

    // Half-written: an error naming the file, the animal as it was.
    std::fs::write(&stuffing, &text[..text.len() / 2]).unwrap();
    tick_until(&mut app, |app| load_error(app, e).is_some());
    let message = load_error(&app, e).unwrap();
    assert!(
        message.contains("two_armed.stuffing.ron:"),
        "the error names no file and line: {message}"
    );
    unchanged(&app);

    // Replaced with garbage bytes.
    std::fs::write(&stuffing, b"\x00\xff\x89PNG\r\n\x1a\n garbage").unwrap();
    tick_until(&mut app, |app| {
        load_error(app, e).is_some_and(|m| m.contains("not UTF-8"))
    });
    unchanged(&app);

    // A later good file is picked up and clears the error.
    std::fs::write(
        &stuffing,
        text.replace("(0.08, 0.045, 0.13)", "(0.1, 0.05, 0.15)"),
    )
    .unwrap();
    tick_until(&mut app, |app| {
        (hand_axes(app, e) - Vec3::new(0.1, 0.05, 0.15)).length() < 1e-5
            && load_error(app, e).is_none()
    });
    assert!(mesh_positions(&app, e).iter().all(|p| p.is_finite()));
    let _ = std::fs::remove_dir_all(&root);
}

/// A headless app with the editor open on the two-armed structure.
fn editor_app() -> (App, Entity) {
    use bevy_fauna::edit::{Editor, FaunaEditPlugin};
    let mut app = app();
    app.add_plugins(FaunaEditPlugin);
    let e = spawn(&mut app);
    let spec = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets")
        .join(SPEC);
    app.insert_resource(Editor::new(spec.to_string_lossy(), e));
    tick_until(&mut app, |app| {
        app.world().resource::<Editor>().document.is_some()
    });
    (app, e)
}

/// A muscle entry of default shape from `origin` to `insertion`, each a
/// segment and a point in its frame.
fn muscle_entry(
    name: &str,
    origin: (&str, bevy_fauna::parts::V3),
    insertion: (&str, bevy_fauna::parts::V3),
) -> bevy_fauna::parts::MuscleEntry {
    use bevy_fauna::anatomy::MuscleShape;
    use bevy_fauna::parts::{Attachment, MuscleEntry};
    let at = |(segment, point): (&str, bevy_fauna::parts::V3)| Attachment {
        segment: segment.into(),
        point,
    };
    MuscleEntry {
        name: name.into(),
        origin: at(origin),
        insertion: at(insertion),
        shape: MuscleShape::default(),
    }
}

/// A muscle the two-armed structure does not have.
fn brachialis() -> bevy_fauna::parts::MuscleEntry {
    muscle_entry(
        "l_brachialis",
        ("l_upper_arm", (0.0, 0.03, 0.25)),
        ("l_lower_arm", (0.0, 0.02, 0.08)),
    )
}

/// The editor without its window: an edit reaches the live animal, the skin
/// regrows in the background (the app keeps updating meanwhile), and undo
/// brings the animal back.
#[test]
fn editor_edits_reach_the_live_animal() {
    use bevy_fauna::edit::Edit;
    use bevy_fauna::edit::Editor;
    let (mut app, e) = editor_app();
    let muscles = |app: &App| {
        app.world()
            .get::<AnimalRig>(e)
            .unwrap()
            .anatomy
            .muscles
            .len()
    };
    assert_eq!(muscles(&app), 24);
    app.world_mut()
        .resource_mut::<Editor>()
        .apply(Edit::AddMuscle(brachialis()));
    let mut updates_while_growing = 0;
    tick_until(&mut app, |app| {
        let growing = app.world().resource::<Editor>().is_regrowing();
        updates_while_growing += growing as usize;
        muscles(app) == 25
            && !growing
            && app.world().get::<RigSkin>(e).map(RigSkin::entity).is_some()
    });
    assert!(
        updates_while_growing > 0,
        "the skin regrew inside one frame"
    );
    assert!(mesh_positions(&app, e).iter().all(|p| p.is_finite()));
    app.world_mut().resource_mut::<Editor>().undo();
    tick_until(&mut app, |app| {
        muscles(app) == 24 && app.world().get::<RigSkin>(e).map(RigSkin::entity).is_some()
    });
}

/// The editor's skin brush: the first stroke grows the plain skin once in
/// the background; later strokes show on the live skin at once, without
/// growing; a regrow for an anatomy edit keeps the strokes; undo takes a
/// stroke off.
#[test]
fn editor_brush_strokes_reach_the_live_skin() {
    use bevy_fauna::edit::Edit;
    use bevy_fauna::edit::Editor;
    let (mut app, e) = editor_app();
    // The anchor k of the live skin's points (what the relaxation uses).
    let live = |app: &App| {
        let skin = app.world().get::<RigSkin>(e).map(RigSkin::entity)?;
        let v = app.world().get::<SkinVertices>(skin)?;
        Some(v.skin.clone())
    };
    let skin = live(&app).unwrap();
    let (lo, hi) = bevy_fauna::skin::point_bounds(&skin.rest_positions);
    let radius = 0.06 * (hi - lo).length();
    let at = |i: usize| skin.rest_positions[i * skin.len() / 5];
    let stroke = |app: &mut App, center: Vec3, k: f32| {
        let mut editor = app.world_mut().resource_mut::<Editor>();
        editor.brush.stroke.center = center.into();
        editor.brush.stroke.radius = radius;
        editor.brush.stroke.anchor_stiffness = Some(k);
        editor.brush.placed = true;
        editor.paint();
        assert!(editor.status.is_empty(), "{}", editor.status);
    };
    let shows = |app: &App, center: Vec3, k: f32| {
        live(app).is_some_and(|s| {
            let points = s.brush_points(center, radius);
            !points.is_empty() && points.iter().all(|&p| s.anchor_stiffness[p as usize] == k)
        })
    };
    stroke(&mut app, at(1), 0.1);
    tick_until(&mut app, |app| {
        !app.world().resource::<Editor>().is_regrowing() && shows(app, at(1), 0.1)
    });
    stroke(&mut app, at(4), 0.4);
    app.update();
    assert!(!app.world().resource::<Editor>().is_regrowing());
    tick_app(&mut app, 2);
    assert!(shows(&app, at(4), 0.4) && shows(&app, at(1), 0.1));
    // An anatomy edit regrows the skin; the strokes are applied to it.
    app.world_mut()
        .resource_mut::<Editor>()
        .apply(Edit::AddMuscle(brachialis()));
    tick_until(&mut app, |app| {
        let rig = app.world().get::<AnimalRig>(e).unwrap();
        rig.anatomy.muscles.len() == 25 && !app.world().resource::<Editor>().is_regrowing()
    });
    tick_app(&mut app, 2);
    assert!(shows(&app, at(4), 0.4) && shows(&app, at(1), 0.1));
    // Undo the muscle, then the second stroke.
    app.world_mut().resource_mut::<Editor>().undo();
    tick_until(&mut app, |app| {
        let rig = app.world().get::<AnimalRig>(e).unwrap();
        rig.anatomy.muscles.len() == 24
            && !app.world().resource::<Editor>().is_regrowing()
            && live(app).is_some()
    });
    assert!(shows(&app, at(4), 0.4));
    app.world_mut().resource_mut::<Editor>().undo();
    tick_app(&mut app, 3);
    assert!(!shows(&app, at(4), 0.4) && shows(&app, at(1), 0.1));
    assert!(mesh_positions(&app, e).iter().all(|p| p.is_finite()));
}

/// `FaunaPlugins::new(schedule)` hands the schedule to every member: with
/// the group in `Update`, the rig and the skin run there, in set order, and
/// the skin follows a bent elbow in the same frame the pose is set.
#[test]
fn the_group_runs_every_member_in_the_schedule_it_is_given() {
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        AssetPlugin {
            file_path: Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("assets")
                .to_string_lossy()
                .into_owned(),
            ..Default::default()
        },
        TransformPlugin,
        AnimationPlugin,
        FaunaPlugins::new(Update),
    ));
    let e = spawn(&mut app);
    let rest = mesh_positions(&app, e);
    bend_left_elbow(&mut app, e);
    app.update();
    let moved = moved_points(&mesh_positions(&app, e), &rest);
    assert!(
        moved > 50,
        "one Update frame moves the skin ({moved} points)"
    );
    // The steps are in Update, none in the default schedule.
    fn has(app: &App, label: impl bevy::ecs::schedule::ScheduleLabel) -> bool {
        app.get_schedule(label)
            .is_some_and(|s| s.graph().system_sets.contains(FaunaStep::Relax))
    }
    assert!(has(&app, Update), "the steps are in Update");
    assert!(!has(&app, PostUpdate), "no fauna step in PostUpdate");
}

/// The relationships are real: the animal's targets list exactly the
/// entities pointing at it, and despawning the skin removes its target.
#[test]
fn segments_parts_and_skin_are_relationships_of_the_animal() {
    let mut app = app();
    let e = spawn(&mut app);
    let world = app.world_mut();
    let mut q = world.query::<(Entity, &SegmentOf)>();
    let mut pointing: Vec<Entity> = q
        .iter(world)
        .filter(|(_, s)| s.animal == e)
        .map(|(x, _)| x)
        .collect();
    let mut listed: Vec<Entity> = world.get::<RigSegments>(e).unwrap().to_vec();
    pointing.sort();
    listed.sort();
    assert_eq!(pointing, listed);
    let parts = world.get::<RigParts>(e).unwrap().len();
    let mut q = world.query::<&PartOf>();
    assert_eq!(q.iter(world).filter(|p| p.animal == e).count(), parts);
    let skin = world.get::<RigSkin>(e).unwrap().entity();
    assert_eq!(world.get::<SkinOf>(skin).unwrap().0, e);
    // Despawning the skin entity removes the animal's target.
    world.entity_mut(skin).despawn();
    assert!(world.get::<RigSkin>(e).is_none());
}

/// Spawns the animal of the spec at `path` (loading, not waiting).
fn spawn_spec(app: &mut App, path: &str) -> Entity {
    let handle = app.world().resource::<AssetServer>().load(path.to_string());
    app.world_mut().spawn(Animal(handle)).id()
}

/// A temporary asset folder holding the CC0 husky and a spec that names it.
fn model_assets(tag: &str, spec: &str) -> PathBuf {
    let root = std::env::temp_dir().join(format!("fauna-model-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(root.join("models")).unwrap();
    std::fs::create_dir_all(root.join("animals")).unwrap();
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models/Husky.gltf"),
        root.join("models/Husky.gltf"),
    )
    .unwrap();
    std::fs::write(root.join("animals/husky.animal.ron"), spec).unwrap();
    root
}

fn mesh_of(app: &App, animal: Entity) -> Mesh {
    let skin = app.world().get::<RigSkin>(animal).unwrap().entity();
    let motion = app.world().get::<SkinMotion>(skin).unwrap();
    app.world()
        .resource::<Assets<Mesh>>()
        .get(&motion.mesh)
        .unwrap()
        .clone()
}

fn positions_of(mesh: &Mesh) -> Vec<Vec3> {
    match mesh.attribute(Mesh::ATTRIBUTE_POSITION) {
        Some(VertexAttributeValues::Float32x3(p)) => p.iter().map(|p| Vec3::from(*p)).collect(),
        _ => panic!("positions"),
    }
}

/// One step from a spec naming a model: the animal is imported in the
/// loader, its skin is the model's own mesh drawn through the model's own
/// (split) vertices with its colours, the seams stay closed while it moves,
/// and editing the spec reloads it.
#[test]
fn a_spec_naming_a_model_spawns_it_with_its_own_mesh() {
    let spec = "(name: \"husky\", model: \"../models/Husky.gltf\", scale: 0.3)";
    let root = model_assets("spawn", spec);
    let mut app = app_with_root(&root, true);
    let e = spawn_spec(&mut app, "animals/husky.animal.ron");
    tick_until(&mut app, |app| {
        assert!(load_error(app, e).is_none(), "{:?}", load_error(app, e));
        app.world().get::<RigSkin>(e).is_some()
    });
    tick_app(&mut app, 2);
    let model = bevy_fauna::gltf::Model::read(&root.join("models/Husky.gltf")).unwrap();
    let skin = app.world().get::<RigSkin>(e).unwrap().entity();
    let v = app.world().get::<SkinVertices>(skin).unwrap().clone();
    let drawing = v
        .drawing
        .clone()
        .expect("drawn through the model's vertices");
    // Subdivided once (the default): the model's own vertices first, then
    // one per drawn edge; about four points per welded one.
    let welded = {
        let (lo, hi) = bevy_fauna::skin::point_bounds(&model.positions);
        bevy_fauna::skin::bind::weld(
            &model.positions,
            bevy_fauna::skin::bind::WELD_TOLERANCE * (hi - lo).length(),
        )
        .0
        .len()
    };
    assert!(drawing.vertex_point.len() > model.positions.len());
    assert!(
        (3 * welded..5 * welded).contains(&v.skin.len()),
        "{} points from {welded}",
        v.skin.len()
    );
    assert!(v.skin.len() < drawing.vertex_point.len(), "seams welded");
    let mesh = mesh_of(&app, e);
    assert_eq!(mesh.count_vertices(), drawing.vertex_point.len());
    assert!(
        mesh.attribute(Mesh::ATTRIBUTE_COLOR).is_some(),
        "the model's colours"
    );
    // The model's own texture coordinates, when it has them.
    assert_eq!(
        mesh.attribute(Mesh::ATTRIBUTE_UV_0).map(|a| a.len()),
        (!model.uvs.is_empty()).then_some(drawing.vertex_point.len()),
        "UVs as the model has them ({} of {})",
        model.uvs.len(),
        model.positions.len()
    );
    // Bend every joint; split vertices of one point stay together.
    let rig = app.world().get::<AnimalRig>(e).unwrap().clone();
    let mut pose = rig.anatomy.rest_pose();
    for j in rig.anatomy.tree.joints() {
        pose.set(j, Quat::from_rotation_x(0.6));
    }
    app.world_mut().entity_mut(e).insert(AnimalPose(pose));
    tick_app(&mut app, 5);
    let moved = positions_of(&mesh_of(&app, e));
    assert!(moved.iter().all(|p| p.is_finite()));
    let mut at_point: Vec<Option<Vec3>> = vec![None; v.skin.len()];
    for (vertex, &p) in drawing.vertex_point.iter().enumerate() {
        let here = moved[vertex];
        match at_point[p as usize] {
            Some(first) => assert_eq!(first, here, "seam at point {p} opened"),
            None => at_point[p as usize] = Some(here),
        }
    }
    let rest = positions_of(&mesh);
    assert!(
        moved.iter().zip(&rest).any(|(a, b)| a.distance(*b) > 0.01),
        "the skin follows the pose"
    );
    // Hot reload of the spec: twice the scale, twice the size.
    let extent = |p: &[Vec3]| {
        let (lo, hi) = bevy_fauna::skin::point_bounds(p);
        (hi - lo).max_element()
    };
    let before = extent(&rest);
    std::fs::write(
        root.join("animals/husky.animal.ron"),
        spec.replace("0.3", "0.6"),
    )
    .unwrap();
    tick_until(&mut app, |app| {
        extent(&positions_of(&mesh_of(app, e))) > 1.5 * before
    });
    let _ = std::fs::remove_dir_all(&root);
}

/// A spec naming a model that is not there: the error names the model.
#[test]
fn a_spec_naming_a_missing_model_is_a_located_error() {
    let root = model_assets(
        "missing",
        "(name: \"husky\", model: \"../models/Wolf.glb\")",
    );
    let mut app = app_with_root(&root, false);
    let e = spawn_spec(&mut app, "animals/husky.animal.ron");
    tick_until(&mut app, |app| load_error(app, e).is_some());
    let err = load_error(&app, e).unwrap();
    assert!(
        err.contains("models/Wolf.glb") && err.contains("cannot read"),
        "{err}"
    );
    assert!(
        err.contains("husky.animal.ron:1:"),
        "located in the spec: {err}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// The real path, frame by frame: the wave clip played by Bevy's
/// `AnimationPlayer` through `to_animation_clip`, then the scheduled
/// systems. Each frame the segment transforms equal `JointClip::sample` at
/// the player's time (through the loop's wrap), and the mesh equals the
/// bake of the same clip at that time.
#[test]
fn the_animation_player_path_matches_the_sampled_clip_and_the_bake() {
    use bevy_fauna::skin::motion::playback::bake_clip;
    let mut app = app();
    let e = spawn(&mut app);
    let asset = asset_of(&app, e);
    let wave = asset.clip("wave").unwrap();
    let (clip, node) = (wave.joints.clone(), wave.node);
    let settings = app.world().resource::<FaunaSettings>().relax.clone();
    let skin = asset.skin.clone().unwrap();
    let baked = bake_clip(&asset.anatomy, &skin, &clip, 60.0, &settings);
    let (lo, hi) = bevy_fauna::skin::point_bounds(&skin.rest_positions);
    let diagonal = (hi - lo).length();
    app.world_mut()
        .get_mut::<AnimationPlayer>(e)
        .unwrap()
        .play(node)
        .repeat();
    let tree = &asset.anatomy.tree;
    let segments = app.world().get::<RigSegments>(e).unwrap().to_vec();
    let (mut worst_joint, mut worst_mesh, mut wrapped) = (0.0f32, 0.0f32, false);
    let mut pose = asset.anatomy.rest_pose();
    for _ in 0..150 {
        app.update();
        let player = app.world().get::<AnimationPlayer>(e).unwrap();
        let t = player.animation(node).unwrap().seek_time();
        wrapped |= t < 0.5 && player.animation(node).unwrap().completions() > 0;
        clip.sample(t, &mut pose);
        for (i, &s) in segments.iter().enumerate() {
            let id = SegmentId(i as u32);
            let want = tree.local_frame(id, pose.get(id));
            let have = app.world().get::<Transform>(s).unwrap();
            worst_joint = worst_joint.max(have.rotation.angle_between(want.rotation));
        }
        // The bake's frame for this time, while the first pass lasts (the
        // bake is one pass from rest; the player's second pass, and its last
        // instant, which shows frame 0's pose, start from the end of the
        // first).
        if !wrapped && t < clip.duration - 0.5 / 60.0 {
            let f = baked.frame_at(t);
            let mesh = mesh_positions(&app, e);
            let d = mesh
                .iter()
                .zip(baked.frame(f).0)
                .map(|(a, b)| a.distance(*b))
                .fold(0.0f32, f32::max);
            worst_mesh = worst_mesh.max(d / diagonal);
        }
    }
    assert!(wrapped, "the clip looped within the run");
    assert!(
        worst_joint < 1e-3,
        "Bevy's clip against JointClip::sample: {worst_joint} rad"
    );
    assert!(
        worst_mesh < 1e-5,
        "the live mesh against the bake: {worst_mesh}"
    );
}

/// Bad models give errors naming the file and what is wrong, and the app
/// keeps running: a buffer file that is not there, a file that is not
/// glTF, a glTF with no skinned mesh, and the husky damaged as
/// `tests/broken_gltf.rs` damages it (a channel of a node that is not
/// there, which panicked inside the glTF reader; a vertex a light year
/// away).
#[test]
fn bad_models_are_located_errors() {
    let root = model_assets("bad", "(name: \"husky\", model: \"../models/broken.gltf\")");
    let husky: serde_json::Value = serde_json::from_slice(
        &std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models/Husky.gltf"))
            .unwrap(),
    )
    .unwrap();
    let mut lost_node = husky.clone();
    lost_node["animations"][0]["channels"][0]["target"]["node"] = serde_json::json!(5125);
    let lost_node = lost_node.to_string().into_bytes();
    let mut far = husky;
    far["nodes"][0]["translation"] = serde_json::json!([1e30, 0.0, 0.0]);
    let far = far.to_string().into_bytes();
    let cases: [(&str, &[u8], &str); 5] = [
        (
            "broken.gltf",
            br#"{"asset": {"version": "2.0"}, "buffers": [{"uri": "missing.bin", "byteLength": 12}]}"#,
            "missing.bin: cannot read",
        ),
        ("broken.gltf", b"\x00\x01 not json", "broken.gltf"),
        (
            "broken.gltf",
            br#"{"asset": {"version": "2.0"}}"#,
            "no skinned mesh",
        ),
        ("broken.gltf", &lost_node, "targets node 5125"),
        ("broken.gltf", &far, "translation"),
    ];
    for (file, bytes, expect) in cases {
        std::fs::write(root.join("models").join(file), bytes).unwrap();
        let mut app = app_with_root(&root, false);
        let e = spawn_spec(&mut app, "animals/husky.animal.ron");
        tick_until(&mut app, |app| load_error(app, e).is_some());
        let err = load_error(&app, e).unwrap();
        assert!(err.contains(expect), "{expect:?} in {err}");
        assert!(
            err.contains("husky.animal.ron:1:"),
            "located in the spec: {err}"
        );
        // The app keeps running.
        tick_app(&mut app, 3);
        assert!(app.world().get::<AnimalRig>(e).is_none());
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// The lifecycle events, observed on the animal: ready once, when its
/// bounds are known; reloaded after an edit; load failed, with the located
/// message, after a broken edit (and ready never again).
#[test]
fn lifecycle_events_reach_observers() {
    use std::sync::{Arc, Mutex};
    let root = temp_assets("events");
    let mut app = app_with_root(&root, true);
    let log: Arc<Mutex<Vec<String>>> = Arc::default();
    let handle = app.world().resource::<AssetServer>().load(SPEC);
    let e = app.world_mut().spawn(Animal(handle)).id();
    let (l1, l2, l3) = (log.clone(), log.clone(), log.clone());
    app.world_mut()
        .entity_mut(e)
        .observe(move |ev: On<AnimalReady>, rigs: Query<&RigState>| {
            // Its bounds are known when it says it is ready.
            let (lo, hi) = rigs.get(ev.entity).unwrap().present.bounds();
            assert!(lo.is_finite() && hi.is_finite());
            l1.lock().unwrap().push("ready".into());
        })
        .observe(move |_: On<AnimalReloaded>| l2.lock().unwrap().push("reloaded".into()))
        .observe(move |ev: On<AnimalLoadFailed>| {
            l3.lock().unwrap().push(format!("failed {}", ev.message));
        });
    let count = |log: &Mutex<Vec<String>>, what: &str| {
        log.lock()
            .unwrap()
            .iter()
            .filter(|l| l.starts_with(what))
            .count()
    };
    tick_until(&mut app, |_| count(&log, "ready") == 1);
    tick_app(&mut app, 10);
    assert_eq!(*log.lock().unwrap(), vec!["ready".to_string()]);
    let stuffing = root.join("animals/two_armed/two_armed.stuffing.ron");
    let text = std::fs::read_to_string(&stuffing).unwrap();
    std::fs::write(
        &stuffing,
        text.replace("(0.08, 0.045, 0.13)", "(0.1, 0.05, 0.15)"),
    )
    .unwrap();
    tick_until(&mut app, |_| count(&log, "reloaded") >= 1);
    std::fs::write(&stuffing, &text[..text.len() / 2]).unwrap();
    // (The watcher may see the write twice: at least one failure.)
    tick_until(&mut app, |_| count(&log, "failed") >= 1);
    let log = log.lock().unwrap().clone();
    assert_eq!(log.iter().filter(|l| *l == "ready").count(), 1, "{log:?}");
    let failed = log.iter().find(|l| l.starts_with("failed")).unwrap();
    assert!(failed.contains("two_armed.stuffing.ron:"), "{failed}");
    assert_eq!(
        load_error(&app, e).as_deref(),
        failed.strip_prefix("failed ")
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// Despawning an animal removes every entity it made (segments, parts, the
/// skin) and the skin's mesh asset: the counts are back where they were.
#[test]
fn despawning_an_animal_removes_what_it_made() {
    let mut app = app();
    tick_app(&mut app, 2);
    let entities = |app: &mut App| app.world_mut().query::<Entity>().iter(app.world()).count();
    let meshes = |app: &App| app.world().resource::<Assets<Mesh>>().len();
    let (entities_before, meshes_before) = (entities(&mut app), meshes(&app));
    let e = spawn(&mut app);
    assert!(entities(&mut app) > entities_before + 30);
    assert_eq!(meshes(&app), meshes_before + 1, "the skin's mesh");
    app.world_mut().entity_mut(e).despawn();
    tick_app(&mut app, 3);
    assert_eq!(
        entities(&mut app),
        entities_before,
        "every entity it made is gone"
    );
    assert_eq!(meshes(&app), meshes_before, "its mesh is gone");
}

/// A 2×2 RGBA PNG (red, green / red, green).
const TINY_PNG: &str = "iVBORw0KGgoAAAANSUhEUgAAAAIAAAACCAYAAABytg0kAAAAEElEQVR4nGP4z8DwHwohFABFzAf5Zsv/OQAAAABJRU5ErkJggg==";

/// A small rigged, textured model: a closed tube of two joints (body, arm)
/// with UVs split along a seam, one material whose base colour is `image`
/// (a glTF image object), and one clip bending the arm; with `eye`, an
/// unskinned tetrahedron (mesh node under the arm joint) in that material.
fn textured_tube_gltf(image: serde_json::Value, eye: bool) -> String {
    use base64::Engine as _;
    use serde_json::json;
    let (rings, around) = (8usize, 12usize);
    let mut positions: Vec<[f32; 3]> = Vec::new();
    let mut uvs: Vec<[f32; 2]> = Vec::new();
    let mut weights: Vec<[f32; 4]> = Vec::new();
    let at = |i: usize, j: usize| (i * (around + 1) + j) as u32;
    for i in 0..=rings {
        let y = i as f32 / rings as f32;
        let w = ((y - 0.35) / 0.3).clamp(0.0, 1.0);
        for j in 0..=around {
            // Column `around` repeats column 0 with u = 1: a UV seam.
            let t = j as f32 / around as f32 * std::f32::consts::TAU;
            positions.push([0.1 * t.cos(), y, 0.1 * t.sin()]);
            uvs.push([j as f32 / around as f32, y]);
            weights.push([1.0 - w, w, 0.0, 0.0]);
        }
    }
    let mut tris: Vec<[u32; 3]> = Vec::new();
    for i in 0..rings {
        for j in 0..around {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            tris.push([a, b, c]);
            tris.push([a, c, d]);
        }
    }
    for (y, ring, flip) in [(0.0, 0, false), (1.0, rings, true)] {
        let c = positions.len() as u32;
        positions.push([0.0, y, 0.0]);
        uvs.push([0.5, 0.5]);
        weights.push(if y < 0.5 {
            [1.0, 0.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0, 0.0]
        });
        for j in 0..around {
            let (p, q) = (at(ring, j), at(ring, (j + 1) % around));
            tris.push(if flip { [c, q, p] } else { [c, p, q] });
        }
    }
    let n = positions.len();
    let mut bin: Vec<u8> = Vec::new();
    let mut views = Vec::new();
    let mut push = |bytes: Vec<u8>| {
        views.push(json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()}));
        bin.extend(bytes);
        views.len() - 1
    };
    let f32s = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let pos = push(f32s(&positions.concat()));
    let uv = push(f32s(&uvs.concat()));
    let joints = push(
        (0..n)
            .flat_map(|_| [0u16, 1, 0, 0])
            .flat_map(|x| x.to_le_bytes())
            .collect(),
    );
    let wts = push(f32s(&weights.concat()));
    let idx = push(tris.concat().iter().flat_map(|x| x.to_le_bytes()).collect());
    let ibm = push(f32s(
        &[
            Mat4::IDENTITY,
            Mat4::from_translation(Vec3::new(0.0, -0.5, 0.0)),
        ]
        .iter()
        .flat_map(|m| m.to_cols_array())
        .collect::<Vec<f32>>(),
    ));
    let times = push(f32s(&[0.0, 1.0]));
    let eye_positions: Vec<f32> = [
        [0.0, 0.0, 0.0],
        [0.03, 0.0, 0.0],
        [0.0, 0.03, 0.0],
        [0.0, 0.0, 0.03],
    ]
    .concat();
    let eye_pos = push(f32s(&eye_positions));
    let eye_idx = push(
        [0u32, 2, 1, 0, 1, 3, 1, 2, 3, 2, 0, 3]
            .iter()
            .flat_map(|x| x.to_le_bytes())
            .collect(),
    );
    let rots = push(f32s(
        &[Quat::IDENTITY, Quat::from_rotation_x(1.2)]
            .iter()
            .flat_map(|q| q.to_array())
            .collect::<Vec<f32>>(),
    ));
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bin)
    );
    let mut arm = json!({"name": "arm", "translation": [0.0, 0.5, 0.0]});
    if eye {
        arm["children"] = json!([4]);
    }
    json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 3]}],
        "nodes": [
            {"name": "Armature", "children": [1]},
            {"name": "body", "children": [2]},
            arm,
            {"name": "Tube", "mesh": 0, "skin": 0},
            {"name": "eye", "mesh": 1, "translation": [0.12, 0.2, 0.0]}
        ],
        "skins": [{"joints": [1, 2], "inverseBindMatrices": 5}],
        "meshes": [{"primitives": [{
            "attributes": {"POSITION": 0, "TEXCOORD_0": 1, "JOINTS_0": 2, "WEIGHTS_0": 3},
            "indices": 4, "material": 0
        }]}, {"primitives": [{"attributes": {"POSITION": 8}, "indices": 9, "material": 0}]}],
        "materials": [{"name": "tube", "pbrMetallicRoughness": {
            "baseColorTexture": {"index": 0}, "metallicFactor": 0.0, "roughnessFactor": 0.7
        }}],
        "textures": [{"source": 0}],
        "images": [image],
        "animations": [{"name": "bend", "channels": [{"sampler": 0, "target": {"node": 2, "path": "rotation"}}],
            "samplers": [{"input": 6, "output": 7}]}],
        "accessors": [
            {"bufferView": pos, "componentType": 5126, "count": n, "type": "VEC3",
             "min": [-0.1, 0.0, -0.1], "max": [0.1, 1.0, 0.1]},
            {"bufferView": uv, "componentType": 5126, "count": n, "type": "VEC2"},
            {"bufferView": joints, "componentType": 5123, "count": n, "type": "VEC4"},
            {"bufferView": wts, "componentType": 5126, "count": n, "type": "VEC4"},
            {"bufferView": idx, "componentType": 5125, "count": tris.len() * 3, "type": "SCALAR"},
            {"bufferView": ibm, "componentType": 5126, "count": 2, "type": "MAT4"},
            {"bufferView": times, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0.0], "max": [1.0]},
            {"bufferView": rots, "componentType": 5126, "count": 2, "type": "VEC4"},
            {"bufferView": eye_pos, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": [0.0, 0.0, 0.0], "max": [0.03, 0.03, 0.03]},
            {"bufferView": eye_idx, "componentType": 5125, "count": 12, "type": "SCALAR"}
        ],
        "bufferViews": views,
        "buffers": [{"uri": uri, "byteLength": bin.len()}]
    })
    .to_string()
}

/// A textured model's own look: its one material on the skin, its texture
/// decoded by Bevy's image support (a file beside it, or embedded), its UVs
/// on the mesh; a missing texture file is an error naming it.
#[test]
fn a_textured_model_wears_its_own_material_and_texture() {
    use base64::Engine as _;
    use bevy::pbr::{MeshMaterial3d, StandardMaterial};
    let root = std::env::temp_dir().join(format!("fauna-textured-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(root.join("models")).unwrap();
    let png = base64::engine::general_purpose::STANDARD
        .decode(TINY_PNG)
        .unwrap();
    std::fs::write(root.join("models/tube.png"), &png).unwrap();
    let spec = "(name: \"tube\", model: \"tube.gltf\")";
    std::fs::write(root.join("models/tube.animal.ron"), spec).unwrap();
    let cases = [
        serde_json::json!({"uri": "tube.png"}),
        serde_json::json!({"uri": format!("data:image/png;base64,{TINY_PNG}")}),
    ];
    // Headless: the asset types of a look, as Bevy's image and PBR plugins
    // would register them.
    let app_with_look = |root: &Path| {
        let mut app = App::new();
        app.add_plugins((
            MinimalPlugins,
            AssetPlugin {
                file_path: root.to_string_lossy().into_owned(),
                ..Default::default()
            },
        ));
        app.init_asset::<Image>()
            .init_asset::<StandardMaterial>()
            .add_plugins((TransformPlugin, AnimationPlugin, FaunaPlugins::default()));
        app
    };
    for image in cases {
        std::fs::write(
            root.join("models/tube.gltf"),
            textured_tube_gltf(image.clone(), false),
        )
        .unwrap();
        let mut app = app_with_look(&root);
        let e = spawn_spec(&mut app, "models/tube.animal.ron");
        tick_until(&mut app, |app| {
            assert!(
                load_error(app, e).is_none(),
                "{image}: {:?}",
                load_error(app, e)
            );
            app.world().get::<RigSkin>(e).is_some()
        });
        let skin = app.world().get::<RigSkin>(e).unwrap().entity();
        let material = app
            .world()
            .get::<MeshMaterial3d<StandardMaterial>>(skin)
            .expect("a material on the skin");
        let material = app
            .world()
            .resource::<Assets<StandardMaterial>>()
            .get(&material.0)
            .expect("the model's material is loaded")
            .clone();
        assert!((material.perceptual_roughness - 0.7).abs() < 1e-6);
        assert_eq!(material.metallic, 0.0);
        let texture = material.base_color_texture.expect("its texture");
        let image_asset = app
            .world()
            .resource::<Assets<Image>>()
            .get(&texture)
            .expect("decoded");
        assert_eq!(image_asset.size(), UVec2::new(2, 2), "{image}");
        let mesh = mesh_of(&app, e);
        assert_eq!(
            mesh.attribute(Mesh::ATTRIBUTE_UV_0).map(|a| a.len()),
            Some(mesh.count_vertices()),
            "the model's UVs"
        );
        assert!(
            mesh.attribute(Mesh::ATTRIBUTE_COLOR).is_none(),
            "the material gives the colour, not the vertices too"
        );
        // The seam's split vertices are one point each.
        let v = app.world().get::<SkinVertices>(skin).unwrap();
        assert!(v.skin.len() < mesh.count_vertices());
    }
    // A texture file that is not there: a located error naming it.
    std::fs::remove_file(root.join("models/tube.png")).unwrap();
    std::fs::write(
        root.join("models/tube.gltf"),
        textured_tube_gltf(serde_json::json!({"uri": "tube.png"}), false),
    )
    .unwrap();
    let mut app = app_with_look(&root);
    let e = spawn_spec(&mut app, "models/tube.animal.ron");
    tick_until(&mut app, |app| load_error(app, e).is_some());
    let err = load_error(&app, e).unwrap();
    assert!(err.contains("tube.png: cannot read"), "{err}");
    assert!(err.contains("tube.animal.ron:1:"), "{err}");
    tick_app(&mut app, 3);
    let _ = std::fs::remove_dir_all(&root);
}

/// A mesh node under a joint with no skin of its own (an eye) is read as
/// a rigid part of the model and carried by that joint as one body.
#[test]
fn a_model_part_with_no_skin_weight_is_carried_rigidly() {
    use bevy_fauna::gltf::{ImportOptions, Model, bind::bind_model};
    let text = textured_tube_gltf(
        serde_json::json!({"uri": format!("data:image/png;base64,{TINY_PNG}")}),
        true,
    );
    let model = Model::from_slice(text.as_bytes(), Path::new(".")).unwrap();
    let eye: Vec<usize> = (0..model.positions.len())
        .filter(|&v| model.rigid[v])
        .collect();
    assert_eq!(eye.len(), 4, "the eye's four vertices");
    assert_eq!(model.materials.len(), 1, "one material for tube and eye");
    // At rest the eye sits where its node puts it (under the arm joint).
    assert!(model.positions[eye[0]].distance(Vec3::new(0.12, 0.7, 0.0)) < 1e-5);
    // Subdivided once: the eye's new points are rigid too.
    let b = bind_model(&model, "tube", &ImportOptions::default(), 1).unwrap();
    let skin = &b.bound.skin;
    let points: Vec<usize> = eye
        .iter()
        .map(|&v| b.bound.vertex_point[v] as usize)
        .collect();
    let clip = &b.clips[0];
    let mut pose = b.anatomy.rest_pose();
    let mut state = bevy_fauna::anatomy::AnatomyState::default();
    let mut sim = bevy_fauna::skin::SkinState::new(skin, &b.anatomy);
    for f in 0..60 {
        clip.sample(f as f32 / 60.0, &mut pose);
        state.update(&b.anatomy, &pose);
        sim.step(
            skin,
            &state.ellipsoids,
            &bevy_fauna::skin::RelaxSettings::default(),
        );
        for (i, &p) in points.iter().enumerate() {
            for &q in &points[i + 1..] {
                let rest = skin.rest_positions[p].distance(skin.rest_positions[q]);
                let now = sim.positions[p].distance(sim.positions[q]);
                assert!((rest - now).abs() < 1e-5, "frame {f}: {rest} vs {now}");
            }
        }
    }
    assert!(sim.positions[points[0]].distance(skin.rest_positions[points[0]]) > 0.05);
}

/// The tiny texture as a `data:` URI image of the tube's material.
fn embedded_image() -> serde_json::Value {
    serde_json::json!({"uri": format!("data:image/png;base64,{TINY_PNG}")})
}

/// A fresh temporary asset folder with `models/`, and `spec` (when given)
/// as `models/tube.animal.ron`.
fn tube_root(tag: &str, spec: Option<&str>) -> PathBuf {
    let root = std::env::temp_dir().join(format!("fauna-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(root.join("models")).unwrap();
    if let Some(spec) = spec {
        std::fs::write(root.join("models/tube.animal.ron"), spec).unwrap();
    }
    root
}

/// What `fauna import --skin model` writes: part files for editing whose
/// spec names the model. The loader binds the model's mesh to the part
/// files' anatomy, drawn through the model's own vertices; editing the
/// model reloads the animal with the new mesh.
#[test]
fn part_files_naming_a_model_wear_its_mesh_and_reload_with_it() {
    use bevy_fauna::gltf::{ImportOptions, import_gltf};
    let root = tube_root("parts-model", None);
    let image = embedded_image();
    let model_path = root.join("models/tube.gltf");
    std::fs::write(&model_path, textured_tube_gltf(image.clone(), false)).unwrap();
    let options = ImportOptions {
        skin: bevy_fauna::parts::SkinSource::Model,
        subdivision: 0,
        ..Default::default()
    };
    let report = import_gltf(&model_path, &root.join("animals"), &options).unwrap();
    let spec = std::fs::read_to_string(&report.files[0]).unwrap();
    assert!(spec.contains("\"../models/tube.gltf\""), "{spec}");
    assert!(spec.contains("tree:"), "part files, for editing: {spec}");
    let mut app = app_with_root(&root, true);
    app.add_plugins(bevy_fauna::edit::FaunaEditPlugin);
    let e = spawn_spec(&mut app, "animals/tube.animal.ron");
    tick_until(&mut app, |app| {
        assert!(load_error(app, e).is_none(), "{:?}", load_error(app, e));
        app.world().get::<RigSkin>(e).is_some()
    });
    let model = bevy_fauna::gltf::Model::read(&model_path).unwrap();
    let skin_points = |app: &App| {
        let skin = app.world().get::<RigSkin>(e).unwrap().entity();
        let v = app.world().get::<SkinVertices>(skin).unwrap();
        let drawn = v.drawing.as_ref().map(|d| d.vertex_point.len());
        (v.skin.len(), drawn)
    };
    let (points, drawn) = skin_points(&app);
    assert_eq!(drawn, Some(model.positions.len()), "the model's vertices");
    assert!(points < model.positions.len(), "its seam welded");
    assert_eq!(mesh_of(&app, e).count_vertices(), model.positions.len());
    // Edited: a new muscle moves the anchors' ellipsoids, and the model's
    // mesh is bound again (not a skin grown in its place).
    {
        use bevy_fauna::edit::{Edit, Editor};
        app.insert_resource(Editor::new(report.files[0].to_string_lossy(), e));
        tick_until(&mut app, |app| {
            app.world().resource::<Editor>().document.is_some()
        });
        let muscles = |app: &App| {
            app.world()
                .get::<AnimalRig>(e)
                .unwrap()
                .anatomy
                .muscles
                .len()
        };
        let before = muscles(&app);
        app.world_mut()
            .resource_mut::<Editor>()
            .apply(Edit::AddMuscle(muscle_entry(
                "flexor",
                ("body", (0.05, 0.2, 0.0)),
                ("arm", (0.05, 0.1, 0.0)),
            )));
        tick_until(&mut app, |app| {
            muscles(app) == before + 1
                && !app.world().resource::<Editor>().is_regrowing()
                && app.world().get::<RigSkin>(e).is_some()
        });
        tick_app(&mut app, 2);
        assert_eq!(skin_points(&app), (points, Some(model.positions.len())));
        app.world_mut().remove_resource::<Editor>();
    }
    // The model gains an eye: the animal reloads with four more points.
    std::fs::write(&model_path, textured_tube_gltf(image, true)).unwrap();
    tick_until(&mut app, |app| skin_points(app).0 == points + 4);
    assert!(load_error(&app, e).is_none());
    let _ = std::fs::remove_dir_all(&root);
}

/// A model whose skinned mesh is drawn as lines is a located error that
/// says why; one with no animation still loads (posed by the game), with
/// no clips.
#[test]
fn a_model_of_lines_is_an_error_and_one_without_clips_loads() {
    let root = tube_root("modes", Some("(name: \"tube\", model: \"tube.gltf\")"));
    let mut doc: serde_json::Value =
        serde_json::from_str(&textured_tube_gltf(embedded_image(), false)).unwrap();
    doc["meshes"][0]["primitives"][0]["mode"] = serde_json::json!(1);
    std::fs::write(root.join("models/tube.gltf"), doc.to_string()).unwrap();
    let mut app = app_with_root(&root, false);
    let e = spawn_spec(&mut app, "models/tube.animal.ron");
    tick_until(&mut app, |app| load_error(app, e).is_some());
    let err = load_error(&app, e).unwrap();
    assert!(
        err.contains("tube.gltf") && err.contains("Lines") && err.contains("only a triangle mesh"),
        "{err}"
    );
    assert!(err.contains("tube.animal.ron:1:"), "{err}");
    tick_app(&mut app, 3);
    // Triangles again, and no animation.
    doc["meshes"][0]["primitives"][0]["mode"] = serde_json::json!(4);
    doc.as_object_mut().unwrap().remove("animations");
    std::fs::write(root.join("models/tube.gltf"), doc.to_string()).unwrap();
    let mut app = app_with_root(&root, false);
    let e = spawn_spec(&mut app, "models/tube.animal.ron");
    tick_until(&mut app, |app| {
        assert!(load_error(app, e).is_none(), "{:?}", load_error(app, e));
        app.world().get::<RigSkin>(e).is_some()
    });
    assert!(asset_of(&app, e).clips.is_empty());
    let _ = std::fs::remove_dir_all(&root);
}

/// `Skinning::LinearBlend` on an animal: its skin is the linear blend of
/// the model's own weights over the same points (what the game had);
/// `Skinning::DualQuaternion` their dual-quaternion blend; and back to the
/// anatomy when taken off.
#[test]
fn linear_blend_skinning_is_the_models_own_blend_and_can_be_switched() {
    use bevy_fauna::prelude::Skinning;
    let root = tube_root(
        "lbs-mode",
        Some("(name: \"tube\", model: \"tube.gltf\", subdivision: 0)"),
    );
    std::fs::write(
        root.join("models/tube.gltf"),
        textured_tube_gltf(embedded_image(), false),
    )
    .unwrap();
    let mut app = app_with_root(&root, false);
    let e = spawn_spec(&mut app, "models/tube.animal.ron");
    tick_until(&mut app, |app| {
        assert!(load_error(app, e).is_none(), "{:?}", load_error(app, e));
        app.world().get::<RigSkin>(e).is_some()
    });
    let rig = app.world().get::<AnimalRig>(e).unwrap().clone();
    let arm = rig.anatomy.tree.find("arm").unwrap();
    let mut pose = rig.anatomy.rest_pose();
    pose.set(arm, Quat::from_rotation_x(1.6));
    app.world_mut()
        .entity_mut(e)
        .insert((AnimalPose(pose.clone()), Skinning::LinearBlend));
    tick_app(&mut app, 3);
    let skin = app.world().get::<RigSkin>(e).unwrap().entity();
    let v = app.world().get::<SkinVertices>(skin).unwrap().clone();
    let weights = v.weights.clone().expect("the model's own weights");
    let live_positions = |app: &App| {
        app.world()
            .get::<SkinMotion>(skin)
            .unwrap()
            .state
            .positions
            .clone()
    };
    let farthest = |a: &[Vec3], b: &[Vec3]| {
        a.iter()
            .zip(b)
            .map(|(p, q)| p.distance(*q))
            .fold(0.0f32, f32::max)
    };
    let mut lbs =
        bevy_fauna::skin::blend::BlendSkinning::new(&rig.anatomy, &v.skin.rest_positions, &weights);
    let state = bevy_fauna::anatomy::AnatomyState::new(&rig.anatomy, &pose);
    let mut expected = Vec::new();
    lbs.pose(&state.frames, &mut expected);
    let live = live_positions(&app);
    let worst = farthest(&live, &expected);
    assert!(worst < 1e-5, "{worst} from the model's own blend");
    // Mesh drawn from it.
    let drawing = v.drawing.clone().unwrap();
    let mesh = positions_of(&mesh_of(&app, e));
    for (vertex, &p) in drawing.vertex_point.iter().enumerate() {
        assert!(mesh[vertex].distance(live[p as usize]) < 1e-6);
    }
    // Dual quaternions: the same weights blended as rigid transforms, off
    // the linear blend where a point is shared by the bent joint.
    app.world_mut()
        .entity_mut(e)
        .insert(Skinning::DualQuaternion);
    tick_app(&mut app, 3);
    let mut dqs = lbs.with_method(bevy_fauna::skin::blend::BlendMethod::DualQuaternion);
    let mut expected_dqs = Vec::new();
    dqs.pose(&state.frames, &mut expected_dqs);
    let live_dqs = live_positions(&app);
    let worst = farthest(&live_dqs, &expected_dqs);
    assert!(worst < 1e-5, "{worst} from the model's own weights as DQS");
    let off = farthest(&live_dqs, &live);
    assert!(off > 1e-3, "DQS is not LBS at a bent joint: {off}");
    // Back to the anatomy: relaxed over the ellipsoids, not the blend.
    app.world_mut().entity_mut(e).insert(Skinning::Anatomy);
    tick_app(&mut app, 5);
    assert!(
        app.world()
            .get::<bevy_fauna::components::BlendedSkin>(skin)
            .is_none()
    );
    let relaxed = live_positions(&app);
    assert!(relaxed.iter().all(|p| p.is_finite()));
    let apart = farthest(&relaxed, &expected);
    assert!(
        apart > 1e-3,
        "the anatomy moves the skin otherwise ({apart})"
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// A camera at `eye` looking at `target` with Bevy's default perspective
/// (enough for level of detail: no render plugins).
fn spawn_camera(app: &mut App, eye: Vec3, target: Vec3) -> Entity {
    use bevy::camera::{PerspectiveProjection, Projection};
    app.world_mut()
        .spawn((
            Transform::from_translation(eye).looking_at(target, Vec3::Y),
            Projection::Perspective(PerspectiveProjection::default()),
        ))
        .id()
}

/// Level of detail counts what Bevy's visibility saw, not only the
/// cameras' view cones: a skin no camera sees but whose shadow is in a
/// light's view (Bevy then marks its `ViewVisibility`) still moves. And the
/// skin's bounds follow its anatomy while the skin waits, so that culling
/// never tests a stale box.
#[test]
fn a_skin_seen_only_by_its_shadow_moves_and_its_bounds_follow_the_anatomy() {
    use bevy::camera::primitives::Aabb;
    use bevy::camera::visibility::ViewVisibility;
    use bevy_fauna::detail::{LevelOfDetail, SkinDetail};
    let mut app = app();
    app.world_mut().resource_mut::<FaunaSettings>().lod = Some(LevelOfDetail::default());
    let e = spawn(&mut app);
    // The camera looks away from the animal.
    spawn_camera(
        &mut app,
        Vec3::new(0.0, 1.0, 3.0),
        Vec3::new(0.0, 1.0, 10.0),
    );
    tick_app(&mut app, 3);
    let skin = app.world().get::<RigSkin>(e).unwrap().entity();
    let detail = |app: &App| *app.world().get::<SkinDetail>(skin).unwrap();
    assert!(!detail(&app).seen, "no camera sees it");
    let still = state_positions(&app, e);
    let rig = app.world().get::<AnimalRig>(e).unwrap().clone();
    let elbow = rig.anatomy.tree.find("l_lower_arm").unwrap();
    let mut pose = rig.anatomy.rest_pose();
    pose.set(elbow, Quat::from_rotation_x(1.2));
    app.world_mut()
        .entity_mut(e)
        .insert(AnimalPose(pose.clone()));
    tick_app(&mut app, 3);
    assert_eq!(still, state_positions(&app, e), "unseen: not worked on");
    // Its bounds hold the anatomy as it is now, not the skin as it was.
    let (lo, hi) = app.world().get::<RigState>(e).unwrap().present.bounds();
    let aabb = *app.world().get::<Aabb>(skin).expect("the skin has bounds");
    let (min, max) = (Vec3::from(aabb.min()), Vec3::from(aabb.max()));
    assert!(
        min.cmple(lo + 1e-4).all() && max.cmpge(hi - 1e-4).all(),
        "bounds {min}..{max} hold the anatomy's {lo}..{hi}"
    );
    // A light's view marks it visible (its shadow is on screen): it moves.
    app.world_mut()
        .entity_mut(skin)
        .insert(ViewVisibility::VISIBLE);
    tick_app(&mut app, 2);
    assert!(detail(&app).seen && detail(&app).moves);
    let moved = state_positions(&app, e);
    let far = still
        .iter()
        .zip(&moved)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0f32, f32::max);
    assert!(far > 0.05, "seen by its shadow, the skin caught up ({far})");
    // Once moved, its bounds hold every point of it.
    let aabb = *app.world().get::<Aabb>(skin).unwrap();
    let (min, max) = (Vec3::from(aabb.min()), Vec3::from(aabb.max()));
    assert!(
        moved
            .iter()
            .all(|p| p.cmpge(min - 1e-4).all() && p.cmple(max + 1e-4).all())
    );
}

/// Level of detail: near the camera the skin relaxes fully; far, it is
/// only reprojected; the switch does not move the skin (the relaxed state
/// is carried in the ellipsoid frames); unseen, its work stops, and the
/// first frame it is seen again it is where a fully relaxed twin is.
#[test]
fn level_of_detail_follows_the_camera_without_popping() {
    use bevy_fauna::detail::{AnimalLod, LevelOfDetail, SkinDetail};
    let mut app = app();
    app.world_mut().resource_mut::<FaunaSettings>().lod = Some(LevelOfDetail::default());
    let e = spawn(&mut app);
    // A twin that always relaxes fully, for reference.
    let twin = {
        let handle = app.world().resource::<AssetServer>().load(SPEC);
        let t = app
            .world_mut()
            .spawn((Animal(handle), AnimalLod(None)))
            .id();
        tick_until(&mut app, |app| app.world().get::<RigSkin>(t).is_some());
        t
    };
    let camera = spawn_camera(&mut app, Vec3::new(0.0, 1.0, 3.0), Vec3::new(0.0, 1.0, 0.0));
    let rig = app.world().get::<AnimalRig>(e).unwrap().clone();
    let elbow = rig.anatomy.tree.find("l_lower_arm").unwrap();
    let mut pose = rig.anatomy.rest_pose();
    pose.set(elbow, Quat::from_rotation_x(1.2));
    for a in [e, twin] {
        app.world_mut()
            .entity_mut(a)
            .insert(AnimalPose(pose.clone()));
    }
    tick_app(&mut app, 40);
    let skin = app.world().get::<RigSkin>(e).unwrap().entity();
    let detail = |app: &App| *app.world().get::<SkinDetail>(skin).unwrap();
    // Near: the full relaxation of the default settings, every frame.
    let near_detail = detail(&app);
    assert_eq!(
        near_detail.iterations,
        bevy_fauna::skin::RelaxSettings::default().iterations
    );
    assert!(near_detail.seen && near_detail.moves);
    assert_eq!(near_detail.interval, 1);
    let positions = state_positions;
    let worst = |a: &[Vec3], b: &[Vec3]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| x.distance(*y))
            .fold(0.0f32, f32::max)
    };
    // Far away: reprojection only, and the skin stays put.
    let near = positions(&app, e);
    app.world_mut()
        .entity_mut(camera)
        .insert(Transform::from_xyz(0.0, 1.0, 300.0).looking_at(Vec3::new(0.0, 1.0, 0.0), Vec3::Y));
    tick_app(&mut app, 3);
    assert_eq!(detail(&app).iterations, 0);
    assert!(worst(&near, &positions(&app, e)) < 1e-4, "popped going far");
    // Turned away: no work; the pose changes, the skin does not.
    app.world_mut()
        .entity_mut(camera)
        .insert(Transform::from_xyz(0.0, 1.0, 3.0).looking_at(Vec3::new(0.0, 1.0, 10.0), Vec3::Y));
    tick_app(&mut app, 2);
    assert!(!detail(&app).seen);
    let hidden = positions(&app, e);
    pose.set(elbow, Quat::from_rotation_x(0.4));
    for a in [e, twin] {
        app.world_mut()
            .entity_mut(a)
            .insert(AnimalPose(pose.clone()));
    }
    tick_app(&mut app, 30);
    assert_eq!(hidden, positions(&app, e), "unseen skins are not worked on");
    // Seen again, near: caught up at once with the twin.
    app.world_mut()
        .entity_mut(camera)
        .insert(Transform::from_xyz(0.0, 1.0, 3.0).looking_at(Vec3::new(0.0, 1.0, 0.0), Vec3::Y));
    tick_app(&mut app, 2);
    assert!(detail(&app).seen);
    let (lo, hi) = bevy_fauna::skin::point_bounds(&hidden);
    let diagonal = (hi - lo).length();
    let first = worst(&positions(&app, e), &positions(&app, twin)) / diagonal;
    assert!(
        worst(&hidden, &positions(&app, e)) > 0.01,
        "it moved to the new pose"
    );
    tick_app(&mut app, 10);
    let later = worst(&positions(&app, e), &positions(&app, twin)) / diagonal;
    println!("from the twin: {first:.5} of the diagonal when seen, {later:.6} ten frames on");
    assert!(
        first < 0.005,
        "{first} of the diagonal from the fully relaxed twin"
    );
    assert!(
        later < 0.2 * first && later < 5e-4,
        "{later}: converges over a few frames"
    );
}

/// Level of detail's intervals: far skins move in turns (each once every
/// `interval` frames, the herd's turns spread over the frames), their
/// meshes untouched between turns, and each lags its anatomy by no more
/// than its interval: near again, it moves every frame and is where a
/// twin that was never far is.
#[test]
fn far_skins_move_in_turns_and_catch_up_with_their_anatomy() {
    use bevy_fauna::detail::{AnimalLod, LevelOfDetail, SkinDetail};
    let mut app = app();
    app.world_mut().resource_mut::<FaunaSettings>().lod = Some(LevelOfDetail::default());
    let handle: Handle<AnimalAsset> = app.world().resource::<AssetServer>().load(SPEC);
    let herd: Vec<Entity> = (0..8)
        .map(|i| {
            let at = Transform::from_xyz(i as f32 * 3.0 - 10.5, 0.0, 0.0);
            app.world_mut().spawn((Animal(handle.clone()), at)).id()
        })
        .collect();
    // A twin off to the side that always relaxes fully, every frame.
    let twin = app
        .world_mut()
        .spawn((
            Animal(handle.clone()),
            AnimalLod(None),
            Transform::from_xyz(-10.5, 0.0, 0.0),
        ))
        .id();
    let all: Vec<Entity> = herd.iter().copied().chain([twin]).collect();
    tick_until(&mut app, |app| {
        all.iter().all(|e| app.world().get::<RigSkin>(*e).is_some())
    });
    let camera = spawn_camera(
        &mut app,
        Vec3::new(0.0, 1.0, 400.0),
        Vec3::new(0.0, 1.0, 0.0),
    );
    let rig = app.world().get::<AnimalRig>(herd[0]).unwrap().clone();
    let elbow = rig.anatomy.tree.find("l_lower_arm").unwrap();
    let mut frame = 0;
    // Every frame a new pose (the elbow bending on), the same for all.
    let mut step = |app: &mut App| {
        frame += 1;
        let mut pose = rig.anatomy.rest_pose();
        pose.set(elbow, Quat::from_rotation_x(0.3 + 0.04 * frame as f32));
        for e in &all {
            app.world_mut()
                .entity_mut(*e)
                .insert(AnimalPose(pose.clone()));
        }
        app.update();
    };
    let skin_of = |app: &App, e: Entity| app.world().get::<RigSkin>(e).unwrap().entity();
    let detail = |app: &App, e: Entity| *app.world().get::<SkinDetail>(skin_of(app, e)).unwrap();
    let positions = state_positions;
    for _ in 0..4 {
        step(&mut app);
    }
    for e in &herd {
        let d = detail(&app, *e);
        assert_eq!((d.interval, d.iterations), (4, 0), "far: {d:?}");
    }
    let mut before: Vec<Vec<Vec3>> = herd.iter().map(|e| positions(&app, *e)).collect();
    let mut meshes: Vec<Vec<Vec3>> = herd.iter().map(|e| mesh_positions(&app, *e)).collect();
    let mut moved = vec![0usize; herd.len()];
    for _ in 0..12 {
        step(&mut app);
        let mut this_frame = 0;
        for (i, e) in herd.iter().enumerate() {
            let now = positions(&app, *e);
            let changed = now != before[i];
            let mesh = mesh_positions(&app, *e);
            assert_eq!(
                detail(&app, *e).moves,
                changed,
                "a skin moves exactly on its turns"
            );
            if changed {
                this_frame += 1;
                moved[i] += 1;
            } else {
                assert_eq!(mesh, meshes[i], "a waiting skin's mesh is not touched");
            }
            before[i] = now;
            meshes[i] = mesh;
        }
        assert_eq!(this_frame, 2, "eight skins every fourth frame: two a frame");
    }
    assert!(
        moved.iter().all(|&m| m == 3),
        "each moved on 3 of 12 frames: {moved:?}"
    );
    // Near again: every frame, fully relaxed, and caught up with the twin.
    let near = Transform::from_xyz(-10.5, 1.0, 3.0).looking_at(Vec3::new(-10.5, 1.0, 0.0), Vec3::Y);
    app.world_mut().entity_mut(camera).insert(near);
    for _ in 0..2 {
        step(&mut app);
    }
    let d = detail(&app, herd[0]);
    assert!(d.moves && d.interval == 1, "near: {d:?}");
    let (lo, hi) = bevy_fauna::skin::point_bounds(&positions(&app, twin));
    let diagonal = (hi - lo).length();
    let apart = |app: &App| {
        positions(app, herd[0])
            .iter()
            .zip(positions(app, twin))
            .map(|(a, b)| a.distance(b))
            .fold(0.0f32, f32::max)
            / diagonal
    };
    let first = apart(&app);
    for _ in 0..10 {
        step(&mut app);
    }
    let later = apart(&app);
    println!("from the twin: {first:.5} of the diagonal when near, {later:.6} ten frames on");
    assert!(first < 0.005, "{first} of the diagonal from the twin");
    assert!(later < 5e-4, "{later}: converges with the twin");
}

/// A jiggling skin under level of detail's intervals swings on its turns
/// only, by the whole wait (its step is exact for any time): far, it
/// moves every fourth frame, its swing bounded and finite; near again,
/// every frame.
#[test]
fn a_far_jiggling_skin_swings_on_its_turns() {
    use bevy_fauna::components::SkinJiggle;
    use bevy_fauna::detail::{LevelOfDetail, SkinDetail};
    let mut app = app();
    {
        let mut settings = app.world_mut().resource_mut::<FaunaSettings>();
        settings.lod = Some(LevelOfDetail::default());
        settings.jiggle = true;
    }
    let e = spawn(&mut app);
    let camera = spawn_camera(
        &mut app,
        Vec3::new(0.0, 1.0, 400.0),
        Vec3::new(0.0, 1.0, 0.0),
    );
    let rig = app.world().get::<AnimalRig>(e).unwrap().clone();
    let elbow = rig.anatomy.tree.find("l_lower_arm").unwrap();
    let skin = app.world().get::<RigSkin>(e).unwrap().entity();
    let mut frame = 0;
    let mut step = |app: &mut App| {
        frame += 1;
        let mut pose = rig.anatomy.rest_pose();
        // A fast swing of the forearm: the jiggle has something to follow.
        pose.set(
            elbow,
            Quat::from_rotation_x(1.0 + 0.8 * (frame as f32 * 0.3).sin()),
        );
        app.world_mut().entity_mut(e).insert(AnimalPose(pose));
        app.update();
    };
    for _ in 0..8 {
        step(&mut app);
    }
    let positions = |app: &App| mesh_positions(app, e);
    let mut before = positions(&app);
    let mut moved = 0;
    for _ in 0..16 {
        step(&mut app);
        let d = *app.world().get::<SkinDetail>(skin).unwrap();
        assert_eq!(d.interval, 4, "far: {d:?}");
        let now = positions(&app);
        assert!(now.iter().all(|p| p.is_finite()), "no NaN reaches the mesh");
        assert_eq!(now != before, d.moves, "it swings on its turns only");
        moved += usize::from(d.moves);
        before = now;
    }
    assert_eq!(moved, 4, "every fourth frame");
    let (lo, hi) = bevy_fauna::skin::point_bounds(&before);
    let diagonal = (hi - lo).length();
    let swing = app.world().get::<SkinJiggle>(skin).unwrap().0.max_offset();
    assert!(
        swing.is_finite() && swing < 0.05 * diagonal,
        "{swing} of {diagonal}"
    );
    // Near: every frame.
    let near = Transform::from_xyz(0.0, 1.0, 3.0).looking_at(Vec3::new(0.0, 1.0, 0.0), Vec3::Y);
    app.world_mut().entity_mut(camera).insert(near);
    for _ in 0..3 {
        step(&mut app);
        let d = *app.world().get::<SkinDetail>(skin).unwrap();
        assert!(d.moves && d.interval == 1, "near: {d:?}");
    }
}

/// The user's own material on the skin (`SkinMaterial<M>` on the animal,
/// `FaunaMaterialPlugin::<M>`): on the skin entity instead of the default,
/// and again on the new skin entity after a hot reload rebuilt it. With
/// `default_material` off, a skin without one has no material at all.
#[test]
fn the_users_own_material_is_worn_and_survives_a_hot_reload() {
    use bevy::pbr::{MeshMaterial3d, StandardMaterial};
    let root = temp_assets("material");
    let mut app = app_with_root(&root, true);
    app.init_asset::<StandardMaterial>()
        .add_plugins(FaunaMaterialPlugin::<StandardMaterial>::default());
    let mine = app
        .world_mut()
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial {
            unlit: true,
            ..Default::default()
        });
    let handle = app.world().resource::<AssetServer>().load(SPEC);
    let e = app
        .world_mut()
        .spawn((Animal(handle.clone()), SkinMaterial(mine.clone())))
        .id();
    let plain = app.world_mut().spawn(Animal(handle)).id();
    tick_until(&mut app, |app| {
        [e, plain]
            .iter()
            .all(|a| app.world().get::<RigSkin>(*a).is_some())
    });
    tick_app(&mut app, 2);
    let worn = |app: &App, a: Entity| {
        let skin = app.world().get::<RigSkin>(a).unwrap().entity();
        app.world()
            .get::<MeshMaterial3d<StandardMaterial>>(skin)
            .map(|m| m.0.clone())
    };
    assert_eq!(worn(&app, e), Some(mine.clone()));
    let default = worn(&app, plain).expect("the default material");
    assert_ne!(default, mine);
    // Hot reload: a new skin entity, the same material.
    let first_skin = app.world().get::<RigSkin>(e).unwrap().entity();
    let stuffing = root.join("animals/two_armed/two_armed.stuffing.ron");
    let text = std::fs::read_to_string(&stuffing).unwrap();
    tick_app(&mut app, 5);
    std::fs::write(
        &stuffing,
        text.replace("(0.08, 0.045, 0.13)", "(0.1, 0.05, 0.15)"),
    )
    .unwrap();
    tick_until(&mut app, |app| {
        app.world()
            .get::<RigSkin>(e)
            .is_some_and(|s| s.entity() != first_skin)
    });
    tick_app(&mut app, 2);
    assert_eq!(worn(&app, e), Some(mine));
    // No default material: the skin has none.
    app.world_mut()
        .resource_mut::<FaunaSettings>()
        .default_material = false;
    let handle = app.world().resource::<AssetServer>().load(SPEC);
    let bare = app.world_mut().spawn(Animal(handle)).id();
    tick_until(&mut app, |app| app.world().get::<RigSkin>(bare).is_some());
    tick_app(&mut app, 2);
    assert_eq!(worn(&app, bare), None);
    let _ = std::fs::remove_dir_all(&root);
}

/// Jiggle (off by default) on one animal of two: while the elbows swing
/// and a moment after they stop its skin lags and overshoots the other's;
/// a few seconds later the two agree again. Turned off, its oscillators go.
#[test]
fn a_jiggling_animal_swings_past_the_quasi_static_one_and_settles() {
    let mut app = app();
    let still = spawn(&mut app);
    let jiggly = spawn(&mut app);
    app.world_mut()
        .entity_mut(jiggly)
        .insert(AnimalJiggle(true));
    tick_app(&mut app, 1);
    let skin_of = |app: &App, e: Entity| app.world().get::<RigSkin>(e).unwrap().entity();
    assert!(
        app.world()
            .get::<SkinJiggle>(skin_of(&app, jiggly))
            .is_some()
    );
    assert!(
        app.world()
            .get::<SkinJiggle>(skin_of(&app, still))
            .is_none()
    );
    let rig = app.world().get::<AnimalRig>(still).unwrap().clone();
    let elbow = rig.anatomy.tree.find("l_lower_arm").unwrap();
    let gap = |app: &App| {
        mesh_positions(app, still)
            .iter()
            .zip(mesh_positions(app, jiggly))
            .map(|(a, b)| (*a - b).length())
            .fold(0.0f32, f32::max)
    };
    let mut largest = 0.0f32;
    for f in 0..=20 {
        let mut pose = rig.anatomy.rest_pose();
        let angle = std::f32::consts::FRAC_PI_2 * (f as f32 / 20.0);
        pose.set(elbow, Quat::from_rotation_x(angle));
        for e in [still, jiggly] {
            app.world_mut()
                .entity_mut(e)
                .insert(AnimalPose(pose.clone()));
        }
        app.update();
        largest = largest.max(gap(&app));
    }
    for _ in 0..10 {
        app.update();
        largest = largest.max(gap(&app));
    }
    assert!(
        largest > 0.01,
        "the jiggling skin lags ({largest} m at most)"
    );
    tick_app(&mut app, 240);
    let settled = gap(&app);
    assert!(settled < 1e-3, "settled within {settled} m");
    assert!(
        mesh_positions(&app, jiggly).iter().all(|p| p.is_finite()),
        "no NaN"
    );
    app.world_mut()
        .entity_mut(jiggly)
        .insert(AnimalJiggle(false));
    tick_app(&mut app, 2);
    assert!(
        app.world()
            .get::<SkinJiggle>(skin_of(&app, jiggly))
            .is_none()
    );
}

/// The human's flex clip keys its elbow flexors' activation: played by the
/// animal's AnimationPlayer it reaches each flexor's `MuscleActivation`
/// and the belly bulges (constant volume) with the elbow held still; set by
/// hand, an activation does the same.
#[test]
fn a_clip_keys_muscle_activation_and_the_belly_bulges() {
    let mut app = app();
    let handle = app
        .world()
        .resource::<AssetServer>()
        .load("animals/human/human.animal.ron");
    let e = app.world_mut().spawn(Animal(handle.clone())).id();
    tick_until(&mut app, |app| app.world().get::<AnimalRig>(e).is_some());
    tick_app(&mut app, 2);
    let flexor = muscle_entity(&mut app, "l_forearm_flexor");
    let body = |app: &App| app.world().get::<PresentEllipsoids>(flexor).unwrap().0[1];
    play_clip(&mut app, e, "flex");
    // A few frames in, the elbow is bent and the flexor nearly relaxed.
    tick_app(&mut app, 3);
    let relaxed = body(&app);
    let a0 = app.world().get::<MuscleActivation>(flexor).unwrap().0;
    assert!(a0 < 0.2, "{a0}");
    // A second in (60 frames), fully tense: same volume, wider, shorter.
    tick_app(&mut app, 57);
    let a1 = app.world().get::<MuscleActivation>(flexor).unwrap().0;
    assert!(a1 > 0.9, "{a1}");
    let tense = body(&app);
    assert!(
        tense.axes.x > 1.05 * relaxed.axes.x,
        "{tense:?} {relaxed:?}"
    );
    assert!(tense.axes.z < relaxed.axes.z);
    let v = |a: Vec3| a.x * a.y * a.z;
    assert!((v(tense.axes) / v(relaxed.axes) - 1.0).abs() < 1e-4);
    assert!(mesh_positions(&app, e).iter().all(|p| p.is_finite()));

    // Set by hand on the two-armed structure (no clip playing).
    let mut app = self::app();
    let e = spawn(&mut app);
    let flexor = muscle_entity(&mut app, "l_lower_arm_flexor");
    let rest = app.world().get::<PresentEllipsoids>(flexor).unwrap().0[1];
    let before = mesh_positions(&app, e);
    app.world_mut()
        .entity_mut(flexor)
        .insert(MuscleActivation(1.0));
    tick_app(&mut app, 5);
    let now = app.world().get::<PresentEllipsoids>(flexor).unwrap().0[1];
    assert!(now.axes.x > rest.axes.x && now.axes.z < rest.axes.z);
    let moved = before
        .iter()
        .zip(mesh_positions(&app, e))
        .filter(|(a, b)| (**a - *b).length() > 1e-3)
        .count();
    assert!(moved > 5, "the skin over it moves ({moved} points)");
}

/// Reflexes (off by default): an elbow bent quickly tenses its flexor
/// beyond the passive bulge of the same pose; held still, it relaxes again.
#[test]
fn reflexes_tense_a_flexor_while_its_joint_flexes() {
    let run = |reflex: bool| {
        let mut app = app();
        app.world_mut().resource_mut::<FaunaSettings>().reflex = reflex;
        let e = spawn(&mut app);
        let flexor = muscle_entity(&mut app, "l_lower_arm_flexor");
        let rig = app.world().get::<AnimalRig>(e).unwrap().clone();
        let elbow = rig.anatomy.tree.find("l_lower_arm").unwrap();
        for f in 1..=12 {
            let mut pose = rig.anatomy.rest_pose();
            pose.set(elbow, Quat::from_rotation_x(1.2 * f as f32 / 12.0));
            app.world_mut().entity_mut(e).insert(AnimalPose(pose));
            app.update();
        }
        let moving = app.world().get::<PresentEllipsoids>(flexor).unwrap().0[1];
        tick_app(&mut app, 90);
        let held = app.world().get::<PresentEllipsoids>(flexor).unwrap().0[1];
        (moving, held)
    };
    let (passive, passive_held) = run(false);
    let (tense, relaxed) = run(true);
    assert!(
        tense.axes.x > 1.02 * passive.axes.x,
        "{tense:?} against {passive:?}"
    );
    assert!(
        (relaxed.axes.x / passive_held.axes.x - 1.0).abs() < 1e-3,
        "held still, the reflex fades"
    );
}
