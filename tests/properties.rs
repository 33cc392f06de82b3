//! Property tests: arbitrary text into every parser, random (often
//! degenerate) animals built, posed and skinned. Whatever comes in, the
//! result is an error naming a file, or an animal with no NaN anywhere.

use bevy::math::{DVec3, EulerRot, Quat, Vec3};
use bevy_fauna::anatomy::{Anatomy, AnatomyState};
use bevy_fauna::ellipsoid::closest_point;
use bevy_fauna::parts::clip::ClipFile;
use bevy_fauna::parts::load::AnimalParts;
use bevy_fauna::parts::{
    BonesFile, GeometryFile, MusclesFile, SkinFile, SpecFile, StuffingFile, TreeFile, parse,
};
use bevy_fauna::{
    parts::convert::load_or_grow,
    skin::{RelaxSettings, SkinState},
};
use proptest::prelude::*;
use std::collections::HashMap;

/// Every parser on `text`: an error or a value, never a panic.
fn parse_all(text: &str) {
    let _ = parse::<SpecFile>("x.ron", text);
    let _ = parse::<TreeFile>("x.ron", text);
    let _ = parse::<GeometryFile>("x.ron", text);
    let _ = parse::<BonesFile>("x.ron", text);
    let _ = parse::<MusclesFile>("x.ron", text);
    let _ = parse::<StuffingFile>("x.ron", text);
    let _ = parse::<SkinFile>("x.ron", text);
    let _ = parse::<ClipFile>("x.ron", text);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_text_never_panics_a_parser(text in any::<String>()) {
        parse_all(&text);
    }

    #[test]
    fn ron_shaped_text_never_panics_a_parser(
        text in r#"[(){}\[\],:" a-z_0-9.eE+\-\n]{0,200}"#
    ) {
        parse_all(&text);
    }

    /// Newton–Raphson with its fallback, on any ellipsoid from a micron to
    /// a kilometre and any point (at the centre, on an axis, far away).
    #[test]
    fn closest_points_are_finite_and_on_the_surface(
        a in 1e-6f32..1e3, b in 1e-6f32..1e3, c in 1e-6f32..1e3,
        p in prop::array::uniform3(-2e3f32..2e3),
        scale in prop::sample::select(vec![0.0f32, 1e-6, 1e-3, 1.0]),
    ) {
        let axes = DVec3::new(a as f64, b as f64, c as f64);
        let p = Vec3::from(p).as_dvec3() * scale as f64;
        let q = closest_point(axes, p);
        prop_assert!(q.is_finite(), "{q:?}");
        let s = (q / axes).length_squared();
        prop_assert!((s - 1.0).abs() < 1e-3, "|q/axes|² = {s} for {q:?}");
    }
}

/// A random animal as part-file text: a chain-and-branch tree whose joints
/// may coincide, tips that may be missing, stuffing that may be tiny or far
/// away, muscles that may coincide or span unrelated segments.
#[derive(Debug, Clone)]
struct RandomAnimal {
    files: HashMap<String, Vec<u8>>,
}

fn coordinate() -> impl Strategy<Value = f32> + Clone {
    prop_oneof![
        4 => -1.0f32..1.0,
        1 => Just(0.0f32),
        1 => -50.0f32..50.0,
    ]
}

fn axis() -> impl Strategy<Value = f32> + Clone {
    prop_oneof![
        4 => 0.02f32..0.3,
        1 => 1e-6f32..1e-3,
        1 => 1.0f32..5.0,
    ]
}

fn v3(s: impl Strategy<Value = f32> + Clone) -> impl Strategy<Value = (f32, f32, f32)> {
    (s.clone(), s.clone(), s)
}

fn random_animal() -> impl Strategy<Value = RandomAnimal> {
    (2usize..7)
        .prop_flat_map(|n| {
            (
                // Parent of segment i (i ≥ 1) among 0..i.
                proptest::collection::vec(any::<prop::sample::Index>(), n - 1),
                proptest::collection::vec(v3(coordinate()), n),
                proptest::collection::vec(prop::option::weighted(0.97, v3(coordinate())), n),
                proptest::collection::vec((any::<prop::sample::Index>(), v3(coordinate()), v3(axis())), 0..4),
                proptest::collection::vec(
                    (any::<prop::sample::Index>(), prop::option::weighted(0.2, any::<prop::sample::Index>()), v3(coordinate()), v3(coordinate())),
                    0..3,
                ),
                prop::bool::ANY,
            )
        })
        .prop_map(|(parents, joints, tips, stuffing, muscles, default_muscles)| {
            let n = joints.len();
            let name = |i: usize| format!("s{i}");
            let mut tree = String::from("(segments: [(name: \"s0\"),");
            for (i, p) in parents.iter().enumerate() {
                tree += &format!("(name: \"{}\", parent: \"{}\"),", name(i + 1), name(p.index(i + 1)));
            }
            tree += "])";
            let mut geometry = String::from("(segments: {");
            for i in 0..n {
                let (x, y, z) = joints[i];
                geometry += &format!("\"{}\": (joint: ({x}, {y}, {z})", name(i));
                if let Some((a, b, c)) = tips[i] {
                    geometry += &format!(", tip: ({a}, {b}, {c})");
                }
                geometry += "),";
            }
            geometry += "})";
            let mut stuff = String::from("(stuffings: [");
            for (k, (seg, c, a)) in stuffing.iter().enumerate() {
                stuff += &format!(
                    "(name: \"f{k}\", segment: \"{}\", center: {c:?}, axes: {a:?}),",
                    name(seg.index(n))
                );
            }
            stuff += "])";
            let mut musc = format!("(defaults: {}, muscles: [", if default_muscles { "All" } else { "None" });
            for (k, (i, o, po, pi)) in muscles.iter().enumerate() {
                // Mostly across one joint; sometimes between any two
                // segments (often unrelated ones).
                let insertion = 1 + i.index(n - 1);
                let origin = o.map_or(parents[insertion - 1].index(insertion), |o| o.index(n));
                musc += &format!(
                    "(name: \"m{k}\", origin: (segment: \"{}\", point: {po:?}), insertion: (segment: \"{}\", point: {pi:?})),",
                    name(origin),
                    name(insertion)
                );
            }
            musc += "])";
            let spec = "(name: \"random\", tree: \"r.tree.ron\", geometry: \"r.geometry.ron\", bones: \"r.bones.ron\", muscles: \"r.muscles.ron\", stuffing: \"r.stuffing.ron\", skin: \"r.skin.ron\")";
            let files = [
                ("r.animal.ron", spec.to_string()),
                ("r.tree.ron", tree),
                ("r.geometry.ron", geometry),
                ("r.bones.ron", "(defaults: All)".to_string()),
                ("r.muscles.ron", musc),
                ("r.stuffing.ron", stuff),
                // Coarse, so a case grows in milliseconds.
                ("r.skin.ron", "(resolution: 14, filter_iterations: 2)".to_string()),
            ]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v.into_bytes()))
            .collect();
            RandomAnimal { files }
        })
}

fn random_poses() -> impl Strategy<Value = Vec<Vec<(f32, f32, f32)>>> {
    let angle = prop_oneof![3 => -1.6f32..1.6, 1 => -3.2f32..3.2];
    proptest::collection::vec(proptest::collection::vec(v3(angle), 7), 3)
}

#[derive(Default, Debug)]
struct Reached {
    parsed: usize,
    built: usize,
    skinned: usize,
}

/// Built, posed to extremes and skinned: an error that names a file and a
/// line, or finite ellipsoids and a finite skin.
fn check_random_animal(
    animal: &RandomAnimal,
    poses: &[Vec<(f32, f32, f32)>],
    reached: &mut Reached,
) -> Result<(), TestCaseError> {
    let read = |p: &str| {
        animal
            .files
            .get(p)
            .cloned()
            .ok_or_else(|| format!("no file {p}"))
    };
    let parts = match AnimalParts::read_with("r.animal.ron", read) {
        Ok(p) => p,
        Err(e) => {
            prop_assert!(e.path().ends_with(".ron"), "{e}");
            return Ok(());
        }
    };
    reached.parsed += 1;
    let anatomy = match Anatomy::try_from(&parts) {
        Ok(a) => a,
        Err(e) => {
            let msg = e.to_string();
            prop_assert!(msg.starts_with("r.") && e.position().is_some(), "{msg}");
            return Ok(());
        }
    };
    reached.built += 1;
    let mut pose = anatomy.rest_pose();
    let mut state = AnatomyState::new(&anatomy, &pose);
    let skin = match load_or_grow(&anatomy, &parts) {
        Ok(s) => s.map(|(s, _)| s),
        Err(e) => {
            prop_assert!(e.to_string().starts_with("r.skin.ron"), "{e}");
            None
        }
    };
    reached.skinned += skin.is_some() as usize;
    let mut sim = skin.as_ref().map(|s| SkinState::new(s, &anatomy));
    // The default relaxation (no collision, every point relaxing) on the
    // same poses: its residual must fall within every frame (README: it
    // converges without oscillating).
    let mut plain = skin.as_ref().map(|s| SkinState::new(s, &anatomy));
    let plain_settings = RelaxSettings {
        sleep: 0.0,
        ..RelaxSettings::default()
    };
    let settings = RelaxSettings {
        collide: true,
        ..RelaxSettings::default()
    };
    for angles in poses {
        for (i, id) in anatomy.tree.joints().enumerate() {
            let (x, y, z) = angles[i % angles.len()];
            pose.set(id, Quat::from_euler(EulerRot::XYZ, x, y, z));
        }
        state.update(&anatomy, &pose);
        for e in &state.ellipsoids {
            prop_assert!(
                e.axes.is_finite()
                    && e.axes.min_element() > 0.0
                    && e.to_world.translation.is_finite()
                    && e.to_world.rotation.is_finite(),
                "{e:?}"
            );
        }
        if let (Some(skin), Some(sim)) = (&skin, &mut sim) {
            sim.step(skin, &state.ellipsoids, &settings);
            prop_assert_eq!(sim.nan_count(), 0);
        }
        if let (Some(skin), Some(plain)) = (&skin, &mut plain) {
            plain.step(skin, &state.ellipsoids, &plain_settings);
            prop_assert_eq!(plain.nan_count(), 0);
            // Below the resolution of f32 coordinates the residual is noise.
            let (lo, hi) = bevy_fauna::skin::point_bounds(&skin.rest_positions);
            let noise = 4.0 * f32::EPSILON * (hi - lo).length();
            let r = &plain.residuals;
            prop_assert!(
                r.windows(2).all(|w| w[1] <= w[0] * (1.0 + 1e-4) + noise),
                "the residual rose within a frame: {:?}",
                r
            );
        }
    }
    Ok(())
}

#[test]
fn random_animals_are_errors_or_finite() {
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
        cases: 128,
        ..ProptestConfig::default()
    });
    let reached = std::cell::RefCell::new(Reached::default());
    let result = runner.run(&(random_animal(), random_poses()), |(animal, poses)| {
        check_random_animal(&animal, &poses, &mut reached.borrow_mut())
    });
    let reached = reached.into_inner();
    if let Err(e) = result {
        panic!("{e}");
    }
    // The generator must reach every stage often, or the test proves little.
    println!("{reached:?}");
    assert!(
        reached.built >= 24 && reached.skinned >= 16,
        "too few cases got far: {reached:?}"
    );
}
