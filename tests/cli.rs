//! The `fauna` command line, run as a user would.
#![cfg(feature = "cli")]

use std::process::Command;

fn fauna(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_fauna"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("fauna runs")
}

/// Runs the CLI, which must succeed, and parses its one JSON object.
fn fauna_json(args: &[&str]) -> serde_json::Value {
    let out = fauna(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Runs `fauna` with `args`, which must fail with every one of `says` in
/// its error output.
fn fails_saying(args: &[&str], says: &[&str]) {
    let out = fauna(args);
    assert!(!out.status.success(), "{args:?} succeeded");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(says.iter().all(|s| err.contains(s)), "{args:?}: {err}");
}

const TWO_ARMED: &str = "assets/animals/two_armed/two_armed.animal.ron";
const CAT: &str = "assets/animals/cat/cat.animal.ron";

#[test]
fn inspect_json_is_one_object_with_the_counts() {
    let out = fauna(&["inspect", TWO_ARMED, "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["segments"], 7);
    assert_eq!(v["joints"], 6);
    assert_eq!(v["bones"], 7);
    assert_eq!(v["muscles"], 24);
    assert_eq!(v["stuffings"], 2);
    assert_eq!(v["ellipsoids"], 95);
    assert!(v["muscle_volume_drift"].as_f64().unwrap() < 1e-5);
    assert!(v["muscle_span_error"].as_f64().unwrap() < 1e-5);
    let skin = &v["skin"];
    assert!(skin["vertices"].as_u64().unwrap() > 1000);
    assert_eq!(skin["boundary_edges"], 0);
    assert_eq!(skin["nonmanifold_edges"], 0);
    assert_eq!(skin["inside_points"], 0);
    assert_eq!(skin["euler"], 2);
    assert_eq!(skin["filter_iterations"], 7);
    // Smoothed and flipped (the default): at most 80 % of the paper's raw
    // isosurface's angles (7.2° / 22° at these settings).
    assert_eq!(skin["smoothing"], 10);
    assert!(skin["flipped_edges"].as_u64().unwrap() > 100);
    let (mean, p95) = (
        skin["dihedral_mean_deg"].as_f64().unwrap(),
        skin["dihedral_p95_deg"].as_f64().unwrap(),
    );
    assert!(
        mean > 1.0 && mean < 0.8 * 7.2 && p95 > mean && p95 < 0.8 * 22.0,
        "{mean} {p95}"
    );
    assert_eq!(skin["resolution"].as_array().unwrap().len(), 3);
    // Genus 0 already: nothing to cut (the human's cut is a unit test).
    assert_eq!(skin["separation"], 2);
    assert_eq!(skin["separated_samples"], 0);
    assert_eq!(skin["separated_pairs"], serde_json::json!([]));
    assert!(skin["max_closest_point_error"].as_f64().unwrap() < 1e-4);
    // The stage times are all there and add up to no more than the whole.
    let stages: f64 = [
        "voxelize_ms",
        "filter_ms",
        "separate_ms",
        "extract_ms",
        "anchor_ms",
    ]
    .iter()
    .map(|k| skin[*k].as_f64().unwrap_or_else(|| panic!("{k}")))
    .sum();
    let total = skin["build_ms"].as_f64().unwrap();
    assert!(stages <= total * 1.001 + 1e-6, "{stages} > {total}");
    let (v, e, f) = (
        skin["vertices"].as_i64().unwrap(),
        skin["edges"].as_i64().unwrap(),
        skin["triangles"].as_i64().unwrap(),
    );
    assert_eq!(v - e + f, 2);
}

#[test]
fn bake_writes_the_skin_and_names_it() {
    let dir = std::env::temp_dir().join(format!("fauna-bake-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/animals/two_armed");
    for f in std::fs::read_dir(&root).unwrap() {
        let f = f.unwrap().path();
        if f.extension().is_some_and(|e| e == "ron") {
            std::fs::copy(&f, dir.join(f.file_name().unwrap())).unwrap();
        }
    }
    std::fs::write(
        dir.join("two_armed.skin.ron"),
        "// mine\n(resolution: 20)\n",
    )
    .unwrap();
    let spec = dir.join("two_armed.animal.ron");
    let out = fauna(&["bake", spec.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(dir.join("two_armed.skin.ron")).unwrap();
    assert!(
        text.starts_with("// mine") && text.contains("baked: \"two_armed.skin.bin\""),
        "{text}"
    );
    let parts = bevy_fauna::parts::load::AnimalParts::load(&spec).unwrap();
    let a = bevy_fauna::anatomy::Anatomy::try_from(&parts).unwrap();
    let (_, origin) = bevy_fauna::parts::convert::load_or_grow(&a, &parts)
        .unwrap()
        .unwrap();
    assert_eq!(origin, bevy_fauna::parts::convert::SkinOrigin::Baked);
    // Bad parameters: a clear error, exit non-zero.
    std::fs::write(dir.join("two_armed.skin.ron"), "(decay: -1.0)").unwrap();
    let out = fauna(&["bake", spec.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("decay"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn inspect_without_json_is_readable() {
    let out = fauna(&["inspect", TWO_ARMED]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("muscles") && text.contains("24"), "{text}");
    assert!(
        text.contains("(closed)"),
        "the skin is reported closed: {text}"
    );
}

#[test]
fn errors_go_to_stderr_with_a_non_zero_exit() {
    let out = fauna(&["inspect", "assets/animals/none/none.animal.ron"]);
    assert!(!out.status.success());
    assert!(out.stdout.is_empty());
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("assets/animals/none/none.animal.ron") && err.contains("cannot read"),
        "{err}"
    );
    let out = fauna(&["frobnicate"]);
    assert!(!out.status.success());
}

#[test]
fn explicit_bakes_defaults_into_entries_that_rebuild_the_same_animal() {
    let dir = std::env::temp_dir().join(format!("fauna-explicit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = fauna(&["explicit", TWO_ARMED, "--out", dir.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bones = std::fs::read_to_string(dir.join("two_armed.bones.ron")).unwrap();
    let muscles = std::fs::read_to_string(dir.join("two_armed.muscles.ron")).unwrap();
    assert_eq!(bones.matches("ellipsoids").count(), 7);
    assert!(muscles.contains("l_lower_arm_flexor"));
    // Rebuild with the explicit files instead of the defaults.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/animals/two_armed");
    for f in std::fs::read_dir(&root).unwrap() {
        let f = f.unwrap().path();
        let name = f.file_name().unwrap().to_string_lossy().to_string();
        if name.ends_with(".ron") && !name.contains(".bones.") && !name.contains(".muscles.") {
            std::fs::copy(&f, dir.join(name)).unwrap();
        }
    }
    let spec = dir.join("two_armed.animal.ron");
    let a = bevy_fauna::anatomy::Anatomy::try_from(
        &bevy_fauna::parts::load::AnimalParts::load(&spec).unwrap(),
    )
    .unwrap();
    let b = bevy_fauna::anatomy::Anatomy::try_from(
        &bevy_fauna::parts::load::AnimalParts::load(root.join("two_armed.animal.ron")).unwrap(),
    )
    .unwrap();
    assert_eq!(a.bones.len(), b.bones.len());
    assert_eq!(a.muscles.len(), b.muscles.len());
    for (x, y) in a.muscles.iter().zip(&b.muscles) {
        assert_eq!(x.name, y.name);
        assert!((x.rest.length - y.rest.length).abs() < 1e-5);
        for (e, f) in x.rest.ellipsoids.iter().zip(&y.rest.ellipsoids) {
            assert!((e.axes - f.axes).length() < 1e-5);
        }
    }
    for (x, y) in a.bones.iter().zip(&b.bones) {
        for (e, f) in x.ellipsoids.iter().zip(&y.ellipsoids) {
            assert!((e.axes - f.axes).length() < 1e-5);
            assert!((e.frame.translation - f.frame.translation).length() < 1e-5);
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn animate_json_reports_a_healthy_skin() {
    let out = fauna(&["animate", TWO_ARMED, "--frames", "40", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["frames"], 40);
    assert_eq!(v["nan_count"], 0);
    assert!(v["vertices"].as_u64().unwrap() > 1000);
    assert!(v["max_dist_to_virtual_anchor"].as_f64().unwrap() < 0.1);
    let (lo, hi) = (
        v["volume_ratio_min"].as_f64().unwrap(),
        v["volume_ratio_max"].as_f64().unwrap(),
    );
    assert!(lo > 0.8 && hi < 1.2 && lo <= hi, "{lo} {hi}");
    assert!(v["frame_ms_median"].as_f64().unwrap() > 0.0);
    assert!(
        v["lbs_frame_ms_median"].as_f64().unwrap() > 0.0,
        "the baseline, same run"
    );
    assert!(v["relax_residual_last"].as_f64().unwrap() < 1e-2);
    assert!(v["herd_frame_ms_median"].is_null(), "no herd unless asked");
    assert_eq!(v["jiggle"], false);
    assert_eq!(v["jiggle_max_offset"], 0.0);
    // Self-intersections: counted every frame; none in the rest pose the
    // sweep starts from.
    assert!(v["self_intersections_max"].as_u64().is_some(), "{v}");
    let out = fauna(&["animate", TWO_ARMED, "--frames", "1", "--json"]);
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["self_intersections_max"], 0);
    // --jiggle: the waving arms swing the skin past the relaxed one, by a
    // little, with no NaN.
    let j = fauna_json(&[
        "animate", TWO_ARMED, "--clip", "wave", "--frames", "40", "--jiggle", "--json",
    ]);
    assert_eq!(j["jiggle"], true);
    assert_eq!(j["nan_count"], 0);
    let offset = j["jiggle_max_offset"].as_f64().unwrap();
    assert!(offset > 1e-4 && offset < 0.05, "{offset}");
    // --contact: the elbows folded to 150° cross less with crease contact
    // (the hand reaching into the body still crosses: not a crease).
    let bend = |contact: bool| {
        let mut args = vec![
            "animate", TWO_ARMED, "--clip", "bend", "--frames", "70", "--json",
        ];
        if contact {
            args.push("--contact");
        }
        let out = fauna(&args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let (plain, held) = (bend(false), bend(true));
    assert_eq!(
        (plain["contact"].clone(), held["contact"].clone()),
        (false.into(), true.into())
    );
    assert_eq!(held["nan_count"], 0);
    let crossings = |v: &serde_json::Value| v["self_intersections_max"].as_u64().unwrap();
    assert!(
        crossings(&held) < crossings(&plain),
        "{held} against {plain}"
    );
    // A herd in a headless app, beside the one animal.
    let h = fauna_json(&[
        "animate", TWO_ARMED, "--frames", "8", "--herd", "4", "--json",
    ]);
    assert_eq!(h["herd"], 4);
    let herd = h["herd_frame_ms_median"].as_f64().unwrap();
    assert!(herd > 0.0 && herd.is_finite(), "{h}");
    assert_eq!(h["herd_levels"], serde_json::Value::Null, "no --lod: {h}");
    // Spread in front of a camera, level of detail on: every animal
    // counted once by iterations and once by interval, near and far at
    // different levels.
    let h = fauna_json(&[
        "animate", TWO_ARMED, "--frames", "8", "--herd", "4", "--lod", "--json",
    ]);
    let levels = h["herd_levels"].as_object().expect("herd_levels");
    let sum = |prefix: &str| {
        levels
            .iter()
            .filter(|(k, _)| k.starts_with(prefix))
            .map(|(_, v)| v.as_u64().unwrap())
            .sum::<u64>()
    };
    assert_eq!(
        sum("iterations_") + levels["unseen"].as_u64().unwrap(),
        4,
        "{h}"
    );
    assert_eq!(sum("every_") + levels["unseen"].as_u64().unwrap(), 4, "{h}");
    let kinds = |prefix: &str| levels.keys().filter(|k| k.starts_with(prefix)).count();
    assert!(
        kinds("iterations_") >= 2 && kinds("every_") >= 2,
        "near and far differ: {h}"
    );
    let out = fauna(&["animate", TWO_ARMED, "--lod"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--lod needs --herd N"));
    let out = fauna(&["animate", TWO_ARMED, "--herd", "many"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("invalid value 'many' for '--herd <N>'"));
    // --sleep reaches the relaxation: on a held pose the default lets the
    // whole skin sleep; 0 relaxes every point every frame.
    let clip = std::env::temp_dir().join(format!("fauna-hold-{}.clip.ron", std::process::id()));
    std::fs::write(
        &clip,
        "(name: \"hold\", looping: false, keys: [\
         (time: 0.0, joints: {\"l_lower_arm\": (30.0, 0.0, 0.0)}),\
         (time: 1.0, joints: {\"l_lower_arm\": (30.0, 0.0, 0.0)})])",
    )
    .unwrap();
    let awake = |sleep: Option<&str>| {
        let mut args = vec!["animate", TWO_ARMED, "--clip", clip.to_str().unwrap()];
        args.extend(["--frames", "60", "--json"]);
        if let Some(s) = sleep {
            args.extend(["--sleep", s]);
        }
        let out = fauna(&args);
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        (
            v["awake_last"].as_u64().unwrap(),
            v["vertices"].as_u64().unwrap(),
        )
    };
    let (none, n) = awake(None);
    assert_eq!(none, 0, "held still, all of it sleeps");
    let (all, _) = awake(Some("0"));
    assert_eq!(all, n, "--sleep 0: every point relaxes");
    let _ = std::fs::remove_file(&clip);
}

#[test]
fn animate_exports_one_obj_per_frame_and_takes_clips_by_name() {
    let dir = std::env::temp_dir().join(format!("fauna-obj-{}", std::process::id()));
    let out = fauna(&[
        "animate",
        TWO_ARMED,
        "--clip",
        "wave",
        "--frames",
        "3",
        "--iterations",
        "2",
        "--collide",
        "--export-obj",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let objs: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
    assert_eq!(objs.len(), 3);
    let text = std::fs::read_to_string(dir.join("two_armed_00002.obj")).unwrap();
    assert!(text.lines().filter(|l| l.starts_with("f ")).count() > 1000);
    let out = fauna(&["animate", TWO_ARMED, "--clip", "nope"]);
    assert!(!out.status.success());
    let out = fauna(&["animate", TWO_ARMED, "--frames", "many"]);
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("invalid value 'many' for '--frames <N>'")
    );
    std::fs::remove_dir_all(&dir).ok();
}

fn soak_json(args: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_fauna"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .arg("soak")
        .args(args)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Random poses hold joints up to 80° from rest: the bound on the distance
/// to the virtual anchors (of the bounding-box diagonal) is wider than the
/// clips' 0.1.
fn check_soak(v: &serde_json::Value, frames: u64, animals: usize) {
    assert_eq!(v["frames"], frames);
    assert_eq!(v["nan_count"], 0);
    let list = v["animals"].as_array().unwrap();
    assert_eq!(list.len(), animals, "{v}");
    for a in list {
        let d = a["max_dist_to_virtual_anchor"].as_f64().unwrap();
        assert!(d < 0.2, "{a}");
    }
    if cfg!(target_os = "linux") {
        assert!(v["rss_start_kib"].as_u64().unwrap() > 0, "{v}");
    }
}

#[test]
fn soak_animates_random_poses_and_reports_memory() {
    let v = soak_json(&[TWO_ARMED, "--frames", "300", "--collide"]);
    check_soak(&v, 300, 1);
    assert_eq!(v["jiggle"], false);
    // Jiggle on: the displayed skin is checked for NaN every frame too.
    let v = soak_json(&[TWO_ARMED, "--frames", "300", "--jiggle"]);
    check_soak(&v, 300, 1);
    assert_eq!(v["jiggle"], true);
}

/// Progress goes to stderr only (forced on here, since the test's stderr is
/// not a terminal), `--json` stays one object on stdout, and `--quiet`
/// silences it.
#[test]
fn progress_is_drawn_on_stderr_never_on_stdout_and_quiet_silences_it() {
    let run = |quiet: bool| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_fauna"));
        c.current_dir(env!("CARGO_MANIFEST_DIR"))
            .env("FAUNA_PROGRESS", "always")
            .args(["soak", TWO_ARMED, "--frames", "600", "--json"]);
        if quiet {
            c.arg("--quiet");
        }
        let out = c.output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
        check_soak(&v, 600, 1);
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let drawn = run(false);
    assert!(
        drawn.contains("soak two_armed") && drawn.contains("/600"),
        "{drawn:?}"
    );
    assert_eq!(run(true), "");
    // Without the override the test's stderr (a pipe) gets none.
    let out = fauna(&["soak", TWO_ARMED, "--frames", "50"]);
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The long run: `cargo test --release --features cli --test cli -- --ignored soak_million`.
#[test]
#[ignore = "the million-frame soak run, minutes in release"]
fn soak_million_frames() {
    let v = soak_json(&["--frames", "1000000"]);
    println!("{v}");
    // Every shipped animal (the README says all eight).
    let shipped = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/animals"))
        .unwrap()
        .filter(|d| {
            let d = d.as_ref().unwrap().path();
            let name = d.file_name().unwrap().to_string_lossy().into_owned();
            d.join(format!("{name}.animal.ron")).exists()
        })
        .count();
    assert_eq!(shipped, 8);
    check_soak(&v, 1_000_000, shipped);
    // Memory flat: nothing grows with the frame count.
    let start = v["rss_start_kib"].as_u64().unwrap() as i64;
    let end = v["rss_end_kib"].as_u64().unwrap() as i64;
    assert!(
        end - start < 16 * 1024,
        "resident memory grew {start} → {end} KiB"
    );
}

#[test]
fn import_writes_an_animal_that_inspects_clean() {
    let out_dir = std::env::temp_dir().join(format!("fauna-import-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out_dir);
    let v = fauna_json(&[
        "import",
        "assets/models/Husky.gltf",
        "--out",
        out_dir.to_str().unwrap(),
        "--name",
        "dog",
        "--skin",
        "grown",
        "--json",
    ]);
    assert_eq!(v["name"], "dog");
    assert_eq!(v["skin"], "grown");
    assert_eq!(v["closed"], true);
    // Fitted onto the model's surface: the grown-skin issue's target.
    assert!(v["mean_model_distance"].as_f64().unwrap() <= 0.006, "{v}");
    assert_eq!(v["mean_model_distance"], v["silhouette_error"]);
    assert!(v["clips"].as_array().unwrap().iter().any(|c| c == "Gallop"));
    let skin_file = std::fs::read_to_string(out_dir.join("dog.skin.ron")).unwrap();
    assert!(
        skin_file.contains("fit:") && skin_file.contains("Husky.gltf"),
        "{skin_file}"
    );
    let spec = out_dir.join("dog.animal.ron");
    let out = fauna(&["inspect", spec.to_str().unwrap(), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let a = fauna_json(&[
        "animate",
        spec.to_str().unwrap(),
        "--clip",
        "Gallop",
        "--frames",
        "20",
        "--json",
    ]);
    assert_eq!(a["nan_count"], 0);
    // Not a model: a clear error, non-zero exit.
    let out = fauna(&["import", TWO_ARMED, "--out", out_dir.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("two_armed.animal.ron"));
    let _ = std::fs::remove_dir_all(&out_dir);
}

/// `fauna import --skin model` (the default): part files for editing,
/// whose spec names the model; every command takes them, with the model's
/// own (welded) mesh as the skin.
#[test]
fn import_with_the_models_own_mesh_writes_part_files_naming_it() {
    let out_dir = std::env::temp_dir().join(format!("fauna-import-model-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out_dir);
    let v = fauna_json(&[
        "import",
        "assets/models/Husky.gltf",
        "--out",
        out_dir.to_str().unwrap(),
        "--name",
        "dog",
        "--scale",
        "0.3",
        "--subdivision",
        "0",
        "--json",
    ]);
    assert_eq!(v["skin"], "model");
    // The model's own surface: its vertices are the skin's points.
    assert!(v["silhouette_error"].as_f64().unwrap() < 1e-4, "{v}");
    // How far the model's surface rests from the imported tissue: near it
    // for most points (the stuffing is fitted to the mesh), further at
    // the tail and ears.
    let median = v["tissue_distance_median"].as_f64().unwrap();
    let p95 = v["tissue_distance_p95"].as_f64().unwrap();
    assert!(
        median > 0.0 && median < 0.02 && p95 >= median && p95 < 0.1,
        "{v}"
    );
    let points = v["vertices"].as_u64().unwrap();
    assert!((800..1200).contains(&points), "{v}");
    let spec = out_dir.join("dog.animal.ron");
    let text = std::fs::read_to_string(&spec).unwrap();
    assert!(
        text.contains("model:") && text.contains("Husky.gltf"),
        "{text}"
    );
    let spec = spec.to_str().unwrap();
    let c = fauna_json(&[
        "compare", spec, "--clip", "Gallop", "--frames", "12", "--json",
    ]);
    assert_eq!(c["vertices"], points, "{c}");
    assert_eq!(c["nan_count"], 0);
    assert!(c["deviation_mean"].as_f64().unwrap() < 0.01, "{c}");
    // A model with no animation: compare says what to do instead.
    let mut doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string("assets/models/Husky.gltf").unwrap())
            .unwrap();
    doc.as_object_mut().unwrap().remove("animations");
    let still = out_dir.join("still.gltf");
    std::fs::write(&still, doc.to_string()).unwrap();
    fails_saying(
        &["compare", still.to_str().unwrap(), "--json"],
        &["still.gltf", "no animation", "--bend"],
    );
    // A bad scale in the written spec: located in it.
    let broken = out_dir.join("broken.animal.ron");
    std::fs::write(&broken, text.replace("scale: 0.3", "scale: -1.0")).unwrap();
    fails_saying(
        &["animate", broken.to_str().unwrap(), "--frames", "2"],
        &["broken.animal.ron:", "scale must be positive"],
    );
    // The same in a spec naming the model.
    let one_step = out_dir.join("one.animal.ron");
    let model = std::fs::canonicalize("assets/models/Husky.gltf").unwrap();
    std::fs::write(
        &one_step,
        format!(
            "(name: \"one\", model: {:?}, scale: 0.0)",
            model.to_str().unwrap()
        ),
    )
    .unwrap();
    fails_saying(
        &["animate", one_step.to_str().unwrap(), "--frames", "2"],
        &["one.animal.ron:1:", "scale must be positive"],
    );
    // Nothing to bake: a clear error.
    fails_saying(&["bake", spec], &["the model's own mesh"]);
    // Bad flags name themselves.
    for (flag, value, says) in [
        ("--skin", "fur", "--skin takes model or grown"),
        (
            "--subdivision",
            "9",
            "--subdivision: subdivision must be at most 3",
        ),
    ] {
        let out = fauna(&[
            "import",
            "assets/models/Husky.gltf",
            "--out",
            out_dir.to_str().unwrap(),
            flag,
            value,
        ]);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says), "{err}");
    }
    let _ = std::fs::remove_dir_all(&out_dir);
}

#[test]
fn export_writes_a_glb_and_obj_frames() {
    let dir = std::env::temp_dir().join(format!("fauna-export-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let glb = dir.join("wave.glb");
    std::fs::create_dir_all(&dir).unwrap();
    let out = fauna(&[
        "export",
        TWO_ARMED,
        "--clip",
        "wave",
        "--gltf",
        glb.to_str().unwrap(),
        "--obj-dir",
        dir.join("obj").to_str().unwrap(),
        "--fps",
        "10",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&glb).unwrap();
    assert_eq!(&bytes[..4], b"glTF");
    assert_eq!(
        u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize,
        bytes.len()
    );
    let objs = std::fs::read_dir(dir.join("obj")).unwrap().count();
    assert!(objs >= 10, "{objs} OBJ files");
    let out = fauna(&["export", TWO_ARMED, "--clip", "nope", "--gltf", "x.glb"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no clip \"nope\""));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_closed_stdout_is_not_a_panic() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_fauna"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["inspect", TWO_ARMED])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Close the read end before it writes.
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
}

/// Every subcommand has its own `--help` (on stdout, exit 0) listing its
/// flags; bad flags are refused naming the flag; `--flag=value` works.
#[test]
fn each_command_has_help_and_bad_flags_are_named() {
    for (command, flag) in [
        ("inspect", "--json"),
        ("bake", "SPEC"),
        ("animate", "--export-obj"),
        ("soak", "--seed"),
        ("import", "--scale"),
        ("export", "--obj-dir"),
        ("explicit", "--out"),
    ] {
        let out = fauna(&[command, "--help"]);
        assert!(out.status.success(), "{command} --help");
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains(flag), "{command} --help lists {flag}: {text}");
    }
    let out = fauna(&["--help"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        [
            "inspect", "bake", "animate", "soak", "import", "export", "explicit"
        ]
        .iter()
        .all(|c| text.contains(c)),
        "{text}"
    );
    let out = fauna(&["inspect", TWO_ARMED, "--jsn"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--jsn"), "names the bad flag: {err}");
    assert!(err.contains("--json"), "and suggests the right one: {err}");
    let out = fauna(&["animate", TWO_ARMED, "--frames"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--frames"));
    let out = fauna(&["export", TWO_ARMED, "--gltf", "x.glb"]);
    assert!(!out.status.success(), "export needs --clip");
    assert!(String::from_utf8_lossy(&out.stderr).contains("--clip"));
    let v = fauna_json(&[
        "animate",
        TWO_ARMED,
        "--frames=2",
        "--iterations=1",
        "--json",
    ]);
    assert_eq!(v["frames"], 2);
    assert_eq!(v["iterations"], 1);
}

/// `fauna compare` prints one object with the figures the README quotes,
/// for a grown skin (LBS from the nearest segments) and for a model's own
/// mesh (LBS from its own weights), and the skin keeps the volume LBS loses
/// at the two-armed structure's bent elbows.
#[test]
fn compare_reports_the_skin_against_linear_blend_skinning() {
    let keys = [
        "frames",
        "vertices",
        "lbs_volume_ratio_min",
        "lbs_volume_ratio_max",
        "dqs_volume_ratio_min",
        "dqs_volume_ratio_max",
        "fauna_volume_ratio_min",
        "fauna_volume_ratio_max",
        "deviation_mean",
        "deviation_max",
        "nan_count",
        "lbs_frame_ms",
        "dqs_frame_ms",
        "fauna_frame_ms",
        "joints",
        "surface_change_p95_deg",
        "surface_change_p99_deg",
        "crossings_max",
    ];
    let run = |args: &[&str]| {
        let out = fauna(args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8(out.stdout).unwrap();
        assert_eq!(text.trim().lines().count(), 1, "one object: {text}");
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        for k in keys {
            assert!(v.get(k).is_some(), "{k} in {v}");
        }
        assert_eq!(v["nan_count"], 0);
        v
    };
    let grown = run(&["compare", TWO_ARMED, "--frames", "90", "--json"]);
    assert_eq!(grown["skin"], "grown");
    let (lbs, skin) = (
        grown["lbs_volume_ratio_min"].as_f64().unwrap(),
        grown["fauna_volume_ratio_min"].as_f64().unwrap(),
    );
    assert!(lbs < 0.95, "LBS collapses at the elbows: {lbs}");
    assert!(
        skin > lbs + 0.05,
        "the skin keeps its volume: {skin} vs {lbs}"
    );
    let compare_model = |subdivision: &str| {
        run(&[
            "compare",
            "assets/models/Husky.gltf",
            "--scale",
            "0.3",
            "--clip",
            "Walk",
            "--subdivision",
            subdivision,
            "--json",
        ])
    };
    let plain = compare_model("0");
    assert_eq!(plain["skin"], "model");
    // Welded: fewer points than the file's split vertices, the same surface.
    let points = plain["vertices"].as_u64().unwrap();
    assert!((500..2000).contains(&points), "{points}");
    // Subdivided once (the default): a point per old point and per edge.
    let model = compare_model("1");
    let finer = model["vertices"].as_u64().unwrap();
    assert!(
        (3 * points..5 * points).contains(&finer),
        "{finer} from {points}"
    );
    assert!(model["deviation_mean"].as_f64().unwrap() < 0.01);
    // A spec naming the model gives the same animal as the model itself.
    let spec = run(&[
        "compare",
        "assets/models/husky.animal.ron",
        "--clip",
        "Walk",
        "--json",
    ]);
    assert_eq!(spec["skin"], "model");
    assert_eq!(spec["vertices"], model["vertices"]);
    assert_eq!(spec["deviation_max"], model["deviation_max"]);
    // The joint-collapse figure: the elbow bent 120°.
    let bent = run(&[
        "compare",
        TWO_ARMED,
        "--joint",
        "l_lower_arm",
        "--bend",
        "120",
        "--frames",
        "90",
        "--json",
    ]);
    let elbow = &bent["joints"][0];
    assert_eq!(elbow["joint"], "l_lower_arm", "{bent}");
    // At least the 120° key (the clip's spline overshoots it a little).
    let bend = elbow["bend_deg"].as_f64().unwrap();
    assert!((120.0..135.0).contains(&bend), "{bend}");
    let k = |m: &str| elbow["collapse_p5"][m].as_f64().unwrap();
    assert!(
        k("fauna") > k("lbs") + 0.05 && k("dqs") > k("lbs"),
        "the inner side of the elbow: {elbow}"
    );
    for m in ["lbs", "dqs", "fauna"] {
        let (p95, p99) = (
            bent["surface_change_p95_deg"][m].as_f64().unwrap(),
            bent["surface_change_p99_deg"][m].as_f64().unwrap(),
        );
        assert!((0.0..=180.0).contains(&p95) && p95 <= p99, "{bent}");
    }
    for (args, expect) in [
        (
            &["compare", TWO_ARMED, "--clip", "nope"][..],
            "no clip \"nope\"",
        ),
        (
            &["compare", TWO_ARMED, "--bend", "90"][..],
            "--bend needs --joint",
        ),
        (
            &["compare", TWO_ARMED, "--joint", "tail"][..],
            "no segment \"tail\"",
        ),
    ] {
        let out = fauna(args);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(expect), "{expect:?} in {err}");
    }
}

/// The exit status says what kind of failure it was: 2 for flags that are
/// wrong or do not go together (as the argument parser's own), 1 for
/// input that cannot be used.
#[test]
fn usage_errors_exit_with_2_and_bad_input_with_1() {
    let code = |args: &[&str]| {
        let out = fauna(args);
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (c, err) = code(&["animate", TWO_ARMED, "--herd", "many"]);
    assert_eq!(c, Some(2), "{err}");
    let (c, err) = code(&["compare", TWO_ARMED, "--bend", "30"]);
    assert_eq!(c, Some(2), "{err}");
    assert!(err.contains("--bend needs --joint"), "{err}");
    let (c, err) = code(&["inspect", "assets/animals/none/none.animal.ron"]);
    assert_eq!(c, Some(1), "{err}");
    assert!(err.contains("none.animal.ron"), "{err}");
}

/// `fauna animate --backend gpu` runs the compute passes beside the CPU
/// path on the same frames and says how far apart they end (lavapipe
/// here; skipped, saying so, where no device can be had unless
/// `FAUNA_GPU_TESTS=require`).
#[test]
fn animate_on_the_gpu_reports_its_distance_from_the_cpu() {
    let out = fauna(&[
        "animate",
        TWO_ARMED,
        "--frames",
        "12",
        "--backend",
        "gpu",
        "--json",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    if !out.status.success()
        && err.contains("no GPU device")
        && std::env::var("FAUNA_GPU_TESTS").as_deref() != Ok("require")
    {
        eprintln!("skipped: {err}");
        return;
    }
    assert!(out.status.success(), "{err}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["backend"], "gpu");
    let gpu = &v["gpu"];
    assert_eq!(gpu["nan_count"], 0, "{v}");
    // The default settings: the GPU relaxes the points the CPU lets sleep
    // (they move by less than the sleep threshold).
    let d = gpu["gpu_deviation_max"].as_f64().unwrap();
    assert!(d < 1e-4, "{v}");
    assert!(v["cpu_skin_ms_median"].as_f64().unwrap() > 0.0);
    // A herd in a headless render app: the same animals on the CPU
    // backend first, then in the render world's passes.
    let v = fauna_json(&[
        "animate",
        CAT,
        "--frames",
        "4",
        "--herd",
        "3",
        "--backend",
        "gpu",
        "--json",
    ]);
    let h = &v["herd_skin"];
    assert_eq!(h["backend"], "gpu", "{v}");
    assert_eq!(h["on_gpu"], 3, "every cat moved on the GPU: {v}");
    assert_eq!(h["meshes_written"], 3, "and its mesh was written: {v}");
    let ms = |x: &serde_json::Value| x.as_f64().filter(|m| m.is_finite() && *m > 0.0);
    assert!(ms(&v["herd_frame_ms_median"]).is_some(), "{v}");
    let (skin, render) = (
        ms(&h["cpu_skin_ms_median"]),
        ms(&h["render_world_cpu_ms_median"]),
    );
    assert!(
        skin.zip(render).is_some_and(|(s, r)| s > r),
        "the main world's part and the render world's: {v}"
    );
    assert!(ms(&h["cpu_backend"]["cpu_skin_ms_median"]).is_some(), "{v}");
    assert!(
        ms(&h["cpu_backend"]["herd_frame_ms_median"]).is_some(),
        "{v}"
    );
    // The device's time, where it has timestamp queries (lavapipe has).
    assert!(h["gpu_skin_ms_median"].is_null() || ms(&h["gpu_skin_ms_median"]).is_some());
    // What the passes do not run is refused, named.
    fails_saying(
        &["animate", TWO_ARMED, "--backend", "gpu", "--tissue-floor"],
        &["--backend gpu", "tissue floor"],
    );
}
