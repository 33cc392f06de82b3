use super::load::{AnimalParts, Part};
use super::*;
use crate::anatomy::Anatomy;
use bevy::math::Quat;
use std::collections::HashMap;

const SPEC: &str = r#"(name: "t", tree: "t.tree.ron", geometry: "t.geometry.ron",
    bones: "t.bones.ron", muscles: "t.muscles.ron", stuffing: "t.stuffing.ron")"#;
const TREE: &str = r#"(segments: [
    (name: "a"),
    (name: "b", parent: "a"),
    (name: "c", parent: "b"),
])"#;
const GEOMETRY: &str = r#"(segments: {
    "a": (joint: (0.0, 0.0, 0.0)),
    "b": (joint: (0.0, 0.0, 1.0)),
    "c": (joint: (0.0, 0.0, 2.0), tip: (0.0, 0.0, 3.0)),
})"#;
const BONES: &str = "(defaults: All)";
const MUSCLES: &str = r#"(defaults: All, muscles: [
    (name: "long", origin: (segment: "a", point: (0.1, 0.0, 0.2)),
     insertion: (segment: "c", point: (0.1, 0.0, 0.3))),
])"#;
const STUFFING: &str =
    r#"(stuffings: [(name: "s", segment: "c", center: (0.0, 0.0, 0.5), axes: (0.2, 0.2, 0.4))])"#;

/// Builds the test animal from memory with one file replaced.
fn build_with(file: &str, text: &str) -> Result<Anatomy> {
    let mut files: HashMap<&str, &str> = HashMap::from([
        ("dir/t.animal.ron", SPEC),
        ("dir/t.tree.ron", TREE),
        ("dir/t.geometry.ron", GEOMETRY),
        ("dir/t.bones.ron", BONES),
        ("dir/t.muscles.ron", MUSCLES),
        ("dir/t.stuffing.ron", STUFFING),
    ]);
    if text.is_empty() {
        files.remove(file);
    } else {
        files.insert(file, text);
    }
    let parts = AnimalParts::read_with("dir/t.animal.ron", |p| {
        files
            .get(p)
            .map(|s| s.as_bytes().to_vec())
            .ok_or_else(|| "No such file or directory".to_string())
    })?;
    Anatomy::try_from(&parts)
}

/// Asserts the error names `file`, has a line if `line` is given, and says
/// `what`.
#[track_caller]
fn assert_error(result: Result<Anatomy>, file: &str, line: Option<usize>, what: &str) {
    let err = result.expect_err("must fail");
    let msg = err.to_string();
    assert_eq!(err.path(), file, "{msg}");
    if let Some(line) = line {
        assert_eq!(err.position().map(|p| p.0), Some(line), "{msg}");
        assert!(msg.starts_with(&format!("{file}:{line}:")), "{msg}");
    }
    assert!(msg.contains(what), "{msg:?} should say {what:?}");
}

#[test]
fn the_test_animal_builds() {
    let a = build_with("", "").unwrap();
    assert_eq!(a.tree.len(), 3);
    assert_eq!(a.bones.len(), 3);
    assert_eq!(a.muscles.len(), 9, "4 per joint and one across two joints");
    assert_eq!(a.stuffings.len(), 1);
}

#[test]
fn missing_file() {
    assert_error(
        build_with("dir/t.bones.ron", ""),
        "dir/t.bones.ron",
        None,
        "cannot read",
    );
}

#[test]
fn ron_syntax_error() {
    assert_error(
        build_with(
            "dir/t.tree.ron",
            "(segments: [\n  (name: \"a\"\n  (name: \"b\")])",
        ),
        "dir/t.tree.ron",
        Some(3),
        "",
    );
    assert_error(
        build_with("dir/t.bones.ron", "(defaults: Everything)"),
        "dir/t.bones.ron",
        Some(1),
        "Everything",
    );
}

#[test]
fn unknown_segment() {
    let stuffing = STUFFING.replace("segment: \"c\"", "segment: \"tail\"");
    assert_error(
        build_with("dir/t.stuffing.ron", &stuffing),
        "dir/t.stuffing.ron",
        Some(1),
        "unknown segment \"tail\"",
    );
    let tree = TREE.replace("parent: \"b\"", "parent: \"bb\"");
    assert_error(
        build_with("dir/t.tree.ron", &tree),
        "dir/t.tree.ron",
        Some(4),
        "\"bb\"",
    );
    let geometry = GEOMETRY.replace("\"c\":", "\"d\":");
    assert_error(
        build_with("dir/t.geometry.ron", &geometry),
        "dir/t.geometry.ron",
        Some(4),
        "unknown segment \"d\"",
    );
    let bones = "(defaults: AllExcept([\"x\"]))";
    assert_error(
        build_with("dir/t.bones.ron", bones),
        "dir/t.bones.ron",
        Some(1),
        "\"x\"",
    );
}

#[test]
fn unknown_joint() {
    assert_error(
        build_with("dir/t.muscles.ron", "(defaults: Only([\"a\"]))"),
        "dir/t.muscles.ron",
        Some(1),
        "unknown joint \"a\"",
    );
}

#[test]
fn cycle_and_second_root() {
    let tree = r#"(segments: [
    (name: "a"),
    (name: "b", parent: "c"),
    (name: "c", parent: "b"),
])"#;
    assert_error(
        build_with("dir/t.tree.ron", tree),
        "dir/t.tree.ron",
        Some(3),
        "cycle",
    );
    let tree = r#"(segments: [
    (name: "a"),
    (name: "b", parent: "a"),
    (name: "c"),
])"#;
    assert_error(
        build_with("dir/t.tree.ron", tree),
        "dir/t.tree.ron",
        Some(4),
        "second root \"c\"",
    );
}

#[test]
fn duplicate_names() {
    let tree = TREE.replace(
        "(name: \"c\", parent: \"b\")",
        "(name: \"b\", parent: \"a\")",
    );
    assert_error(
        build_with("dir/t.tree.ron", &tree),
        "dir/t.tree.ron",
        Some(4),
        "defined twice",
    );
    let stuffing = r#"(stuffings: [
    (name: "s", segment: "c", center: (0.0, 0.0, 0.5), axes: (0.2, 0.2, 0.4)),
    (name: "s", segment: "c", center: (0.0, 0.0, 0.5), axes: (0.2, 0.2, 0.4)),
])"#;
    assert_error(
        build_with("dir/t.stuffing.ron", stuffing),
        "dir/t.stuffing.ron",
        Some(3),
        "stuffing \"s\" is defined twice",
    );
    let geometry = GEOMETRY.replace("\"c\": (joint", "\"b\": (joint");
    assert_error(
        build_with("dir/t.geometry.ron", &geometry),
        "dir/t.geometry.ron",
        Some(4),
        "given twice",
    );
}

#[test]
fn muscle_not_distal() {
    let muscles = MUSCLES
        .replace("segment: \"a\"", "segment: \"x_tmp\"")
        .replace("segment: \"c\"", "segment: \"a\"")
        .replace("x_tmp", "c");
    assert_error(
        build_with("dir/t.muscles.ron", &muscles),
        "dir/t.muscles.ron",
        Some(2),
        "not distal",
    );
}

#[test]
fn non_positive_and_non_finite_numbers() {
    for axes in [
        "(0.2, 0.0, 0.4)",
        "(0.2, -1.0, 0.4)",
        "(0.2, NaN, 0.4)",
        "(inf, 0.2, 0.4)",
    ] {
        let stuffing = STUFFING.replace("(0.2, 0.2, 0.4)", axes);
        assert_error(
            build_with("dir/t.stuffing.ron", &stuffing),
            "dir/t.stuffing.ron",
            Some(1),
            "must be finite and between 1e-5 and 1e4",
        );
    }
    let geometry = GEOMETRY.replace("(0.0, 0.0, 2.0)", "(0.0, NaN, 2.0)");
    assert_error(
        build_with("dir/t.geometry.ron", &geometry),
        "dir/t.geometry.ron",
        Some(4),
        "must be finite",
    );
    let muscles = MUSCLES.replace("(0.1, 0.0, 0.3)", "(0.1, inf, 0.3)");
    assert_error(
        build_with("dir/t.muscles.ron", &muscles),
        "dir/t.muscles.ron",
        Some(2),
        "insertion point must be finite",
    );
    let muscles = MUSCLES.replace(
        "point: (0.1, 0.0, 0.3))",
        "point: (0.1, 0.0, 0.3)), shape: (width: -0.4)",
    );
    assert_error(
        build_with("dir/t.muscles.ron", &muscles),
        "dir/t.muscles.ron",
        Some(2),
        "shape width",
    );
}

#[test]
fn zero_length_segment_for_defaults() {
    let geometry = GEOMETRY.replace(", tip: (0.0, 0.0, 3.0)", "");
    assert_error(
        build_with("dir/t.geometry.ron", &geometry),
        "dir/t.geometry.ron",
        Some(4),
        "zero length",
    );
}

#[test]
fn missing_geometry() {
    let geometry = GEOMETRY.replace(
        "    \"c\": (joint: (0.0, 0.0, 2.0), tip: (0.0, 0.0, 3.0)),\n",
        "",
    );
    assert_error(
        build_with("dir/t.geometry.ron", &geometry),
        "dir/t.tree.ron",
        Some(4),
        "no entry in the geometry file",
    );
}

#[test]
fn paths_resolve_relative_to_the_spec() {
    assert_eq!(load::resolve("a/b/x.animal.ron", "y.ron"), "a/b/y.ron");
    assert_eq!(load::resolve("a/b/x.animal.ron", "../c/y.ron"), "a/c/y.ron");
    assert_eq!(load::resolve("x.animal.ron", "../../y.ron"), "../../y.ron");
    assert_eq!(load::resolve("a/x.animal.ron", "./y.ron"), "a/y.ron");
}

/// Every part file under `assets/animals` parses, writes back and parses
/// to the same value.
#[test]
fn every_part_file_round_trips() {
    fn check<
        T: for<'de> serde::Deserialize<'de> + serde::Serialize + PartialEq + std::fmt::Debug,
    >(
        path: &str,
        text: &str,
    ) {
        let a: T = parse(path, text).unwrap();
        let written = to_ron(&a);
        let b: T = parse(path, &written).unwrap_or_else(|e| panic!("{e}\n{written}"));
        assert_eq!(a, b, "{path}");
    }
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/animals");
    let mut n = 0;
    for dir in std::fs::read_dir(root).unwrap() {
        for f in std::fs::read_dir(dir.unwrap().path()).unwrap() {
            let p = f.unwrap().path();
            let name = p.to_string_lossy().to_string();
            let Ok(text) = std::fs::read_to_string(&p) else {
                continue;
            };
            match name.rsplit('/').next().unwrap().split('.').rev().nth(1) {
                Some("animal") => check::<SpecFile>(&name, &text),
                Some("tree") => check::<TreeFile>(&name, &text),
                Some("geometry") => check::<GeometryFile>(&name, &text),
                Some("bones") => check::<BonesFile>(&name, &text),
                Some("muscles") => check::<MusclesFile>(&name, &text),
                Some("stuffing") => check::<StuffingFile>(&name, &text),
                Some("skin") => check::<SkinFile>(&name, &text),
                Some("clip") => check::<crate::parts::clip::ClipFile>(&name, &text),
                _ => continue,
            }
            n += 1;
        }
    }
    assert!(n >= 6, "found {n} part files");
}

/// An animal made from the test animal's files, as the toad is made from
/// the cat's.
fn build_derived(files: &[(&str, &str)]) -> Result<Anatomy> {
    let mut map: HashMap<String, String> = HashMap::from(
        [
            ("base/t.tree.ron", TREE),
            ("base/t.geometry.ron", GEOMETRY),
            ("base/t.bones.ron", BONES),
            ("base/t.muscles.ron", MUSCLES),
            ("base/t.stuffing.ron", STUFFING),
        ]
        .map(|(a, b)| (a.to_string(), b.to_string())),
    );
    map.insert(
        "d/d.animal.ron".into(),
        r#"(name: "d", tree: "d.tree.ron", geometry: "d.geometry.ron", bones: "d.bones.ron",
            muscles: "d.muscles.ron", stuffing: "d.stuffing.ron")"#
            .into(),
    );
    for kind in ["tree", "geometry", "bones", "muscles", "stuffing"] {
        map.insert(
            format!("d/d.{kind}.ron"),
            format!("(base: \"../base/t.{kind}.ron\")"),
        );
    }
    for (p, t) in files {
        map.insert(p.to_string(), t.to_string());
    }
    let parts = AnimalParts::read_with("d/d.animal.ron", |p| {
        map.get(p)
            .map(|s| s.as_bytes().to_vec())
            .ok_or_else(|| "No such file or directory".to_string())
    })?;
    Anatomy::try_from(&parts)
}

#[test]
fn a_derived_animal_inherits_everything_by_default() {
    let a = build_derived(&[]).unwrap();
    let b = build_with("", "").unwrap();
    assert_eq!(a.tree.len(), b.tree.len());
    assert_eq!(a.bones.len(), b.bones.len());
    assert_eq!(a.muscles.len(), b.muscles.len());
    assert_eq!(a.stuffings, b.stuffings);
}

#[test]
fn removing_a_segment_drops_what_was_inherited_on_it() {
    let a = build_derived(&[
        ("d/d.tree.ron", r#"(base: "../base/t.tree.ron", remove: ["c"])"#),
        (
            "d/d.geometry.ron",
            r#"(base: "../base/t.geometry.ron", segments: {"b": (joint: (0.0, 0.0, 1.5), tip: (0.0, 0.0, 2.5))})"#,
        ),
    ])
    .unwrap();
    assert_eq!(a.tree.len(), 2);
    assert_eq!(a.bones.len(), 2);
    assert_eq!(a.muscles.len(), 4, "the a–c muscle went with c");
    assert!(a.stuffings.is_empty(), "the stuffing on c went with it");
    let b = a.tree.get(a.tree.find("b").unwrap());
    assert!((b.length - 1.0).abs() < 1e-5, "geometry override");
}

#[test]
fn overriding_and_removing_entries_by_name() {
    let a = build_derived(&[
        (
            "d/d.stuffing.ron",
            r#"(base: "../base/t.stuffing.ron", stuffings: [
                (name: "s", segment: "c", center: (0.0, 0.0, 0.5), axes: (0.3, 0.3, 0.3)),
                (name: "extra", segment: "b", center: (0.0, 0.0, 0.5), axes: (0.1, 0.1, 0.1)),
            ])"#,
        ),
        (
            "d/d.muscles.ron",
            r#"(base: "../base/t.muscles.ron", remove: ["long"])"#,
        ),
    ])
    .unwrap();
    assert_eq!(a.stuffings.len(), 2);
    assert_eq!(a.stuffings[0].ellipsoid.axes.x, 0.3);
    assert_eq!(a.muscles.len(), 8);
}

#[test]
fn own_entries_on_missing_segments_are_still_errors() {
    let err = build_derived(&[
        ("d/d.tree.ron", r#"(base: "../base/t.tree.ron", remove: ["c"])"#),
        (
            "d/d.geometry.ron",
            r#"(base: "../base/t.geometry.ron", segments: {"b": (joint: (0.0, 0.0, 1.0), tip: (0.0, 0.0, 2.0))})"#,
        ),
        (
            "d/d.stuffing.ron",
            r#"(base: "../base/t.stuffing.ron", stuffings: [
    (name: "ear", segment: "c", center: (0.0, 0.0, 0.5), axes: (0.1, 0.1, 0.1)),
])"#,
        ),
    ])
    .unwrap_err();
    assert_eq!(err.path(), "d/d.stuffing.ron");
    assert_eq!(err.position().map(|p| p.0), Some(2));
    assert!(err.to_string().contains("unknown segment \"c\""), "{err}");
}

#[test]
fn errors_in_inherited_entries_point_into_the_base_file() {
    let err = build_derived(&[(
        "base/t.stuffing.ron",
        r#"(stuffings: [(name: "s", segment: "c", center: (0.0, 0.0, 0.5), axes: (0.2, -0.2, 0.4))])"#,
    )])
    .unwrap_err();
    assert_eq!(err.path(), "base/t.stuffing.ron", "{err}");
}

#[test]
fn a_base_chain_that_loops_is_an_error() {
    let err = build_derived(&[
        ("d/d.bones.ron", r#"(base: "../base/t.bones.ron")"#),
        ("base/t.bones.ron", r#"(base: "../d/d.bones.ron")"#),
    ])
    .unwrap_err();
    assert!(err.to_string().contains("loops"), "{err}");
}

#[test]
fn locations_skip_names_in_comments() {
    let text = "// the \"knot\" muscle\n(muscles: [(name: \"knot\")]) // \"knot\"\n";
    assert_eq!(super::find_position(text, "\"knot\""), Some((2, 19)));
    assert_eq!(super::find_nth_position(text, "\"knot\"", 1), None);
    // A `//` inside a string is not a comment.
    let text = "(name: \"a//b\", x: \"knot\")";
    assert_eq!(super::find_position(text, "\"knot\""), Some((1, 19)));
}

#[test]
fn clip_files_are_checked_against_the_tree() {
    let a = crate::test_util::two_armed();
    let ok = r#"(name: "wave", looping: false, keys: [
        (time: 0.0, joints: {"l_lower_arm": (0.0, 0.0, 0.0)}),
        (time: 1.0, joints: {"l_lower_arm": (90.0, 0.0, 0.0)}),
    ])"#;
    let clip =
        crate::parts::clip::joint_clip(&Part::parse("w.clip.ron", ok).unwrap(), &a.tree).unwrap();
    assert_eq!(clip.duration, 1.0);
    let mut pose = a.rest_pose();
    clip.sample(1.0, &mut pose);
    let elbow = a.tree.find("l_lower_arm").unwrap();
    assert!(
        pose.get(elbow)
            .angle_between(Quat::from_rotation_x(90f32.to_radians()))
            < 1e-4
    );

    let bad = ok.replace("l_lower_arm\": (90", "tail\": (90");
    let err = crate::parts::clip::joint_clip(&Part::parse("w.clip.ron", bad).unwrap(), &a.tree)
        .unwrap_err();
    assert!(err.to_string().starts_with("w.clip.ron:3:"), "{err}");
    assert!(err.to_string().contains("unknown joint \"tail\""));
    let bad = ok.replace("time: 1.0", "time: 0.0");
    let err = crate::parts::clip::joint_clip(&Part::parse("w.clip.ron", bad).unwrap(), &a.tree)
        .unwrap_err();
    assert!(err.to_string().contains("increasing"), "{err}");
    // The root may be keyed: it turns the whole animal.
    let root = ok.replace("l_lower_arm\": (90", "body\": (90");
    let clip =
        crate::parts::clip::joint_clip(&Part::parse("w.clip.ron", root).unwrap(), &a.tree).unwrap();
    assert_eq!(clip.channels.len(), 2);
}

/// A scratch copy of the two-armed structure's part files.
fn two_armed_copy(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("fauna-{tag}-{}", std::process::id()));
    let src = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/animals/two_armed");
    std::fs::create_dir_all(&dir).unwrap();
    for f in std::fs::read_dir(src).unwrap() {
        let f = f.unwrap().path();
        std::fs::copy(&f, dir.join(f.file_name().unwrap())).unwrap();
    }
    dir
}

#[test]
fn load_or_grow_uses_a_current_bake_and_regrows_a_stale_one() {
    use crate::parts::convert::{SkinOrigin, load_or_grow};
    let dir = two_armed_copy("bake");
    let skin_ron = dir.join("two_armed.skin.ron");
    std::fs::write(&skin_ron, "(resolution: 24, baked: \"two_armed.skin.bin\")").unwrap();
    let spec = dir.join("two_armed.animal.ron");
    let parts = AnimalParts::load(&spec).unwrap();
    let a = crate::anatomy::Anatomy::try_from(&parts).unwrap();
    let (skin, origin) = load_or_grow(&a, &parts).unwrap().unwrap();
    assert!(matches!(origin, SkinOrigin::Grown(_)), "no baked file yet");
    let file = &parts.skin.as_ref().unwrap().value;
    let mut edited = skin.clone();
    edited.anchor_stiffness[0] = 0.25;
    std::fs::write(
        dir.join("two_armed.skin.bin"),
        crate::skin::bake::encode(&edited, file.input_hash(&a)),
    )
    .unwrap();
    let parts = AnimalParts::load(&spec).unwrap();
    let (skin, origin) = load_or_grow(&a, &parts).unwrap().unwrap();
    assert_eq!(origin, SkinOrigin::Baked);
    assert_eq!(skin.anchor_stiffness[0], 0.25, "edits persist");
    // Changing a parameter makes the bake stale.
    std::fs::write(&skin_ron, "(resolution: 25, baked: \"two_armed.skin.bin\")").unwrap();
    let parts = AnimalParts::load(&spec).unwrap();
    let (_, origin) = load_or_grow(&a, &parts).unwrap().unwrap();
    assert!(matches!(origin, SkinOrigin::Grown(_)));
    // A damaged bake is an error naming it.
    std::fs::write(dir.join("two_armed.skin.bin"), b"garbage").unwrap();
    let parts = AnimalParts::load(&spec).unwrap();
    let err = load_or_grow(&a, &parts).unwrap_err().to_string();
    assert!(err.contains("two_armed.skin.bin"), "{err}");
    // Bad parameters name the skin file.
    std::fs::write(&skin_ron, "(resolution: 0)").unwrap();
    let parts = AnimalParts::load(&spec).unwrap();
    let err = load_or_grow(&a, &parts).unwrap_err().to_string();
    assert!(
        err.contains("two_armed.skin.ron") && err.contains("resolution"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A part-file spec may name a model whose mesh is the skin; it is still
/// a part-file spec (it names a tree), not a model spec.
#[test]
fn a_part_file_spec_naming_a_model_parses_and_is_not_a_model_spec() {
    use crate::parts::{ModelSkin, ModelSpecFile, SpecFile};
    let text = r#"(name: "dog", tree: "dog.tree.ron", geometry: "dog.geometry.ron",
        model: (path: "../models/Husky.gltf", scale: 0.3))"#;
    assert!(!ModelSpecFile::is_model_spec(text));
    assert!(ModelSpecFile::is_model_spec(
        r#"(name: "dog", model: "Husky.gltf")"#
    ));
    let parse = |t: &str| {
        crate::parts::load::Part::<SpecFile>::parse("dog.animal.ron", t.to_string())
            .map(|p| p.value)
    };
    let spec = parse(text).unwrap();
    assert_eq!(
        spec.model,
        Some(ModelSkin {
            path: "../models/Husky.gltf".into(),
            scale: 0.3,
            subdivision: crate::parts::DEFAULT_SUBDIVISION,
        })
    );
    // Written back and read again: the same.
    let again = parse(&crate::parts::to_ron(&spec)).unwrap();
    assert_eq!(again, spec);
    // Unknown fields in it are located errors.
    let bad = text.replace("scale: 0.3", "scael: 0.3");
    let err = parse(&bad).unwrap_err().to_string();
    assert!(err.contains("dog.animal.ron:2:"), "{err}");
    assert!(crate::parts::check_model_numbers(0.0, 1).is_err());
    assert_eq!(
        crate::parts::check_model_numbers(1.0, 4).unwrap_err().0,
        "subdivision:"
    );
    assert!(crate::parts::check_model_numbers(0.3, 3).is_ok());
}

/// A skin file's `fit:` names a model that must be there and usable; what
/// is wrong is an error at the skin file's `fit:` line.
#[test]
fn a_skin_files_fit_model_is_read_and_its_errors_name_the_line() {
    let dir = two_armed_copy("fit");
    let skin_ron = dir.join("two_armed.skin.ron");
    let spec = dir.join("two_armed.animal.ron");
    for (text, problem) in [
        (
            "(resolution: 24,\n fit: (model: \"missing.gltf\"))",
            "missing.gltf",
        ),
        (
            "(resolution: 24,\n fit: (model: \"two_armed.tree.ron\", scale: -1))",
            "scale must be positive",
        ),
    ] {
        std::fs::write(&skin_ron, text).unwrap();
        let err = AnimalParts::load(&spec).unwrap_err().to_string();
        assert!(
            err.contains("two_armed.skin.ron:2:") && err.contains(problem),
            "{err}"
        );
    }
    // A real model is read with the parts, as bytes.
    let husky = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/models/Husky.gltf");
    std::fs::write(
        &skin_ron,
        format!("(resolution: 24, fit: (model: {husky:?}, scale: 0.3))"),
    )
    .unwrap();
    let parts = AnimalParts::load(&spec).unwrap();
    assert!(
        parts
            .fit_model
            .as_ref()
            .is_some_and(|(p, b)| p.ends_with("Husky.gltf") && b.len() > 1000)
    );
    assert!(parts.fit_target.is_none(), "parsed by the glTF layer");
    std::fs::remove_dir_all(&dir).ok();
}
