//! Mutated glTF models (numbers of the accessors, views, nodes, skins,
//! meshes and animations replaced by hostile ones, component types and
//! element types swapped, keys removed, words of the binary buffer
//! overwritten by NaN, infinities, huge floats and out-of-range indices):
//! reading, importing, binding and comparing must end in a clear error or
//! a model that moves without NaN, never a panic. Deterministic, so a
//! failure reproduces (the round is in the message).
#![cfg(feature = "gltf")]

mod common;

use common::Rng;

use base64::Engine;
use bevy_fauna::gltf::{ImportOptions, Model, bind::bind_model};
use bevy_fauna::skin::RelaxSettings;
use bevy_fauna::skin::blend::BlendSkinning;
use bevy_fauna::skin::compare::{CompareRun, compare};
use serde_json::{Value, json};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Mutations tried, and how many of the models still read are imported,
/// bound and moved (each takes about a second in a debug build).
const ROUNDS: usize = 160;
const MOVED: usize = 8;

/// Every number of the document outside `buffers` (whose URI holds the
/// data), by its path of keys and indices.
fn numbers(v: &Value, path: &mut Vec<Value>, out: &mut Vec<Vec<Value>>) {
    match v {
        Value::Number(_) => out.push(path.clone()),
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                path.push(json!(i));
                numbers(x, path, out);
                path.pop();
            }
        }
        Value::Object(o) => {
            for (k, x) in o {
                if path.is_empty() && (k == "buffers" || k == "images" || k == "asset") {
                    continue;
                }
                path.push(json!(k));
                numbers(x, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

fn at<'a>(v: &'a mut Value, path: &[Value]) -> &'a mut Value {
    path.iter().fold(v, |v, k| match k {
        Value::String(s) => &mut v[s.as_str()],
        Value::Number(i) => &mut v[i.as_u64().unwrap() as usize],
        _ => unreachable!(),
    })
}

/// One damage to the document or its buffer; what it did, for messages.
fn mutate(rng: &mut Rng, doc: &mut Value, blob: &mut [u8], paths: &[Vec<Value>]) -> String {
    let hostile_numbers = [
        json!(-1),
        json!(0),
        json!(1),
        json!(3),
        json!(2_147_483_647u64),
        json!(4_294_967_295u64),
        json!(1e30),
        json!(-1e30),
        json!(0.5),
        json!(5126),
        json!(5121),
        json!(5125),
    ];
    match rng.below(8) {
        0..=3 => {
            let path = &paths[rng.below(paths.len())];
            let x = hostile_numbers[rng.below(hostile_numbers.len())].clone();
            let what = format!("{path:?} = {x}");
            *at(doc, path) = x;
            what
        }
        4 => {
            let accessors = doc["accessors"].as_array().map_or(0, Vec::len);
            let a = rng.below(accessors);
            let t = ["SCALAR", "VEC2", "VEC3", "VEC4", "MAT4", "MAT2", "BOGUS"][rng.below(7)];
            doc["accessors"][a]["type"] = json!(t);
            format!("accessor {a} type {t}")
        }
        5 => {
            // A key removed from an object somewhere in the document.
            let path = &paths[rng.below(paths.len())];
            let parent = &path[..path.len() - 1];
            let key = path.last().cloned().unwrap();
            match (at(doc, parent), key) {
                (Value::Object(o), Value::String(k)) => {
                    o.remove(&k);
                    format!("{path:?} removed")
                }
                (Value::Array(a), Value::Number(i)) if a.len() > 1 => {
                    a.remove(i.as_u64().unwrap() as usize);
                    format!("{path:?} removed from its list")
                }
                _ => "nothing".into(),
            }
        }
        _ => {
            // Words of the buffer overwritten.
            let words = [
                f32::NAN.to_bits(),
                f32::INFINITY.to_bits(),
                1e30f32.to_bits(),
                (-1e30f32).to_bits(),
                u32::MAX,
                0x0000_ffff,
                0,
            ];
            let mut what = Vec::new();
            for _ in 0..1 + rng.below(6) {
                let o = rng.below(blob.len() / 4) * 4;
                let w = words[rng.below(words.len())];
                blob[o..o + 4].copy_from_slice(&w.to_le_bytes());
                what.push(format!("byte {o} = {w:#x}"));
            }
            what.join(", ")
        }
    }
}

#[test]
fn mutated_models_give_errors_or_move_without_nan_never_panics() {
    let text = std::fs::read_to_string(Path::new(ROOT).join("assets/models/Husky.gltf")).unwrap();
    let doc: Value = serde_json::from_str(&text).unwrap();
    let b64 = base64::engine::general_purpose::STANDARD;
    let uri = doc["buffers"][0]["uri"].as_str().unwrap();
    let blob = b64.decode(uri.split_once(";base64,").unwrap().1).unwrap();
    let mut paths = Vec::new();
    numbers(&doc, &mut Vec::new(), &mut paths);
    assert!(paths.len() > 1000, "{} numbers", paths.len());
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let (mut errors, mut moved) = (0, 0);
    for round in 0..ROUNDS {
        let (mut d, mut b) = (doc.clone(), blob.clone());
        let what = mutate(&mut rng, &mut d, &mut b, &paths);
        d["buffers"][0]["uri"] = json!(format!(
            "data:application/octet-stream;base64,{}",
            b64.encode(&b)
        ));
        let bytes = d.to_string();
        let label = format!("round {round} ({what})");
        let read = catch_unwind(AssertUnwindSafe(|| {
            Model::from_slice(bytes.as_bytes(), Path::new(ROOT))
        }))
        .unwrap_or_else(|_| panic!("{label}: reading panicked"));
        let model = match read {
            Ok(m) => m,
            Err(e) => {
                let message = e.to_string();
                assert!(
                    message.len() > 10,
                    "{label}: an error saying little: {message:?}"
                );
                errors += 1;
                continue;
            }
        };
        assert!(
            model.positions.iter().all(|p| p.is_finite()),
            "{label}: a model read with a position not finite"
        );
        if moved >= MOVED {
            continue;
        }
        moved += 1;
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            let b = match bind_model(&model, "husky", &ImportOptions::default(), 0) {
                Ok(b) => b,
                Err(e) => return Err(e.to_string()),
            };
            let Some(clip) = b.clips.first() else {
                return Ok(0);
            };
            let lbs = BlendSkinning::new(
                &b.anatomy,
                &b.bound.skin.rest_positions,
                &b.bound.point_weights,
            );
            let c = compare(
                &b.anatomy,
                &b.bound.skin,
                &lbs,
                &CompareRun {
                    clip,
                    frames: 4,
                    fps: 10.0,
                    settings: &RelaxSettings {
                        mush: 3,
                        tissue_floor: true,
                        ..Default::default()
                    },
                    joint: None,
                    authored: None,
                },
            );
            Ok(c.nan_count)
        }))
        .unwrap_or_else(|_| panic!("{label}: importing, binding or moving panicked"));
        match outcome {
            Ok(nan) => assert_eq!(nan, 0, "{label}: NaN in the moving skin"),
            Err(message) => {
                assert!(
                    message.len() > 10,
                    "{label}: an error saying little: {message:?}"
                );
                errors += 1;
            }
        }
    }
    // Most damage is caught where the model is read; some (a node moved,
    // a key's value changed) leaves a model that still moves.
    assert!(
        errors > ROUNDS / 4,
        "only {errors} of {ROUNDS} mutations were errors"
    );
    assert!(moved > 0, "no mutated model was left to move");
}
