//! Mutated part files (truncated, bytes changed, numbers replaced by NaN,
//! infinities, negatives and huge values, names changed): loading and
//! building must return an error naming a file, never panic. Deterministic,
//! so a failure reproduces.

mod common;

use common::Rng;

use bevy_fauna::anatomy::Anatomy;
use bevy_fauna::parts::load::AnimalParts;
use std::collections::HashMap;
use std::panic::{AssertUnwindSafe, catch_unwind};

fn files(animal: &str) -> HashMap<String, Vec<u8>> {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/animals");
    let mut out = HashMap::new();
    for dir in std::fs::read_dir(root).unwrap() {
        let dir = dir.unwrap().path();
        for f in std::fs::read_dir(&dir).unwrap() {
            let f = f.unwrap().path();
            if f.extension().is_some_and(|e| e == "ron") {
                let rel = format!(
                    "animals/{}/{}",
                    dir.file_name().unwrap().to_string_lossy(),
                    f.file_name().unwrap().to_string_lossy()
                );
                out.insert(rel, std::fs::read(&f).unwrap());
            }
        }
    }
    assert!(out.keys().any(|k| k.contains(animal)));
    out
}

fn mutate(rng: &mut Rng, bytes: &[u8]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    match rng.below(6) {
        0 => b.truncate(rng.below(b.len())),
        1 => {
            for _ in 0..1 + rng.below(4) {
                let i = rng.below(b.len());
                b[i] = b"(){}[],:\"0.-ea \n"[rng.below(16)];
            }
        }
        _ => {
            // Replace one number with a hostile one, or one name with another.
            let text = String::from_utf8_lossy(&b).to_string();
            let numbers: Vec<(usize, usize)> = text
                .match_indices(|c: char| c.is_ascii_digit())
                .map(|(i, _)| i)
                .filter(|&i| {
                    i == 0
                        || !text.as_bytes()[i - 1].is_ascii_digit()
                            && text.as_bytes()[i - 1] != b'.'
                })
                .map(|i| {
                    let end = text[i..]
                        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
                        .map_or(text.len(), |e| i + e);
                    (i, end)
                })
                .collect();
            let names: Vec<(usize, usize)> = text
                .match_indices('"')
                .map(|(i, _)| i)
                .collect::<Vec<_>>()
                .chunks(2)
                .filter(|c| c.len() == 2)
                .map(|c| (c[0] + 1, c[1]))
                .collect();
            let hostile = [
                "NaN",
                "inf",
                "-inf",
                "-1.0",
                "0.0",
                "1e30",
                "-0.0",
                "1e-30",
                "4294967295",
            ];
            if !numbers.is_empty() && rng.below(3) > 0 {
                let (s, e) = numbers[rng.below(numbers.len())];
                b = format!(
                    "{}{}{}",
                    &text[..s],
                    hostile[rng.below(hostile.len())],
                    &text[e..]
                )
                .into_bytes();
            } else if names.len() >= 2 {
                let (s, e) = names[rng.below(names.len())];
                let (s2, e2) = names[rng.below(names.len())];
                b = format!("{}{}{}", &text[..s], &text[s2..e2], &text[e..]).into_bytes();
            }
        }
    }
    b
}

#[test]
fn mutated_part_files_give_errors_not_panics() {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut errors = 0;
    let mut skinned = 0;
    let animals = shipped_animals();
    assert_eq!(animals.len(), 8, "{animals:?}");
    let rounds = 1200 / animals.len();
    for animal in &animals {
        let original = files(animal);
        let spec = format!("animals/{animal}/{animal}.animal.ron");
        // Its own files, and those of the animals it is made from
        // (`base: "../cat/..."`).
        let own = format!("animals/{animal}/");
        let bases: Vec<String> = original
            .iter()
            .filter(|(k, _)| k.starts_with(&own))
            .flat_map(|(_, text)| {
                String::from_utf8_lossy(text)
                    .split("\"../")
                    .skip(1)
                    .filter_map(|r| r.split('/').next().map(|d| format!("animals/{d}/")))
                    .collect::<Vec<_>>()
            })
            .collect();
        let mut targets: Vec<String> = original
            .keys()
            .filter(|k| k.starts_with(&own) || bases.iter().any(|b| k.starts_with(b)))
            .cloned()
            .collect();
        targets.sort();
        for round in 0..rounds {
            let mut files = original.clone();
            let target = &targets[rng.below(targets.len())];
            let mutated = mutate(&mut rng, &files[target]);
            files.insert(target.clone(), mutated);
            let result = catch_unwind(AssertUnwindSafe(|| {
                let parts = read_from(&spec, &files)?;
                let anatomy = Anatomy::try_from(&parts)?;
                let clips = parts.joint_clips(&anatomy)?;
                // The (maybe mutated) skin file's parameters.
                let params = parts
                    .skin
                    .as_ref()
                    .map(|f| f.value.params.clone())
                    .unwrap_or_default();
                Ok::<_, bevy_fauna::parts::FaunaError>((anatomy, clips, params))
            }));
            match result {
                Err(_) => panic!("{animal} round {round}: panicked on a mutated {target}"),
                Ok(Err(e)) => {
                    errors += 1;
                    let msg = e.to_string();
                    assert!(msg.starts_with("animals/"), "error names no file: {msg}");
                    assert!(!e.path().is_empty());
                }
                Ok(Ok((anatomy, _, params))) => {
                    // Accepted input must still be sane, and skin: the skin
                    // file's parameters (at most 24 cells, for time) either
                    // fail their check with an error or grow a skin, and a
                    // frame of motion on it stays finite.
                    let params = bevy_fauna::skin::SkinParams {
                        resolution: params.resolution.min(24),
                        ..params
                    };
                    if params.validate().is_err() {
                        errors += 1;
                    } else {
                        let (skin, _) =
                            bevy_fauna::skin::grow(&anatomy, &params).unwrap_or_else(|e| {
                                panic!(
                                    "{animal} round {round}: a mutated {target} was accepted but does not grow: {e}\n{}",
                                    String::from_utf8_lossy(&files[target])
                                )
                            });
                        let state =
                            bevy_fauna::anatomy::AnatomyState::new(&anatomy, &anatomy.rest_pose());
                        let mut sim = bevy_fauna::skin::SkinState::new(&skin, &anatomy);
                        sim.step(&skin, &state.ellipsoids, &Default::default());
                        assert_eq!(
                            sim.nan_count(),
                            0,
                            "{animal} round {round}: NaN in the skin"
                        );
                        skinned += 1;
                    }
                    let state =
                        bevy_fauna::anatomy::AnatomyState::new(&anatomy, &anatomy.rest_pose());
                    for (i, e) in state.ellipsoids.iter().enumerate() {
                        assert!(
                            e.axes.is_finite()
                                && e.axes.min_element() > 0.0
                                && e.to_world.translation.is_finite(),
                            "{animal} round {round}: {target} accepted but {} is {:?}\n{}",
                            anatomy.describe(&anatomy.ellipsoid_tags()[i]),
                            e,
                            String::from_utf8_lossy(&files[target])
                        );
                    }
                }
            }
        }
    }
    assert!(errors > 300, "mutations found only {errors} errors");
    assert!(skinned > 100, "only {skinned} accepted inputs were skinned");
}

/// Every shipped animal (a folder under assets/animals with its spec).
fn shipped_animals() -> Vec<String> {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/animals");
    let mut out: Vec<String> = std::fs::read_dir(root)
        .unwrap()
        .map(|d| d.unwrap().path())
        .filter(|d| {
            let name = d.file_name().unwrap().to_string_lossy().into_owned();
            d.join(format!("{name}.animal.ron")).exists()
        })
        .map(|d| d.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    out.sort();
    out
}

/// Reads an animal's parts from files held in memory.
fn read_from(
    spec: &str,
    files: &HashMap<String, Vec<u8>>,
) -> Result<AnimalParts, bevy_fauna::parts::FaunaError> {
    AnimalParts::read_with(spec, |p| {
        files
            .get(p)
            .cloned()
            .ok_or_else(|| "no such file".to_string())
    })
}

/// Reads the `// replaces:` and `// expect:` header of a corpus file.
fn header(text: &str, key: &str) -> Option<String> {
    text.lines()
        .take_while(|l| l.starts_with("//"))
        .find_map(|l| l.strip_prefix(&format!("// {key}: ")))
        .map(str::to_string)
}

/// Loads two_armed with one file replaced, through every stage a load goes
/// through (parts, anatomy, clips, skin).
fn load_two_armed(files: &HashMap<String, Vec<u8>>) -> Result<(), bevy_fauna::parts::FaunaError> {
    let parts = read_from("animals/two_armed/two_armed.animal.ron", files)?;
    let anatomy = Anatomy::try_from(&parts)?;
    parts.joint_clips(&anatomy)?;
    bevy_fauna::parts::convert::load_or_grow(&anatomy, &parts)?;
    Ok(())
}

/// The corpus in `tests/broken/`: each file replaces one of two_armed's
/// files and must give exactly the error its `// expect:` line names (file,
/// line, column and what is wrong). Some errors rightly name another file:
/// a segment missing from the geometry file is reported where the tree
/// defines it, a missing part file by its own path and the spec line that
/// names it.
#[test]
fn every_broken_file_in_the_corpus_gives_its_error() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/broken");
    let original = files("two_armed");
    let mut failures = Vec::new();
    let mut count = 0;
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for path in entries {
        let bytes = std::fs::read(&path).unwrap();
        let text = String::from_utf8_lossy(&bytes);
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let replaces =
            header(&text, "replaces").unwrap_or_else(|| panic!("{name}: no `// replaces:`"));
        let expect = header(&text, "expect").unwrap_or_default();
        let target = format!("animals/two_armed/{replaces}");
        assert!(
            original.contains_key(&target),
            "{name}: no such file {replaces}"
        );
        let mut files = original.clone();
        files.insert(target.clone(), bytes);
        count += 1;
        match catch_unwind(AssertUnwindSafe(|| load_two_armed(&files))) {
            Err(_) => failures.push(format!("{name}: panicked")),
            Ok(Ok(())) => failures.push(format!("{name}: accepted")),
            Ok(Err(e)) => {
                let msg = e.to_string();
                // The expectation holds the path, line and column.
                if expect.is_empty() || msg != expect {
                    failures.push(format!("{name}:\n    expect: {expect}\n    got:    {msg}"));
                }
            }
        }
    }
    // Every file of the folder ran, as many as the docs say there are.
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/robustness.md"))
            .unwrap();
    let claimed: usize = readme
        .split("is a corpus of ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .expect("docs/robustness.md: `is a corpus of N broken part files`");
    assert_eq!(
        count, claimed,
        "docs/robustness.md says {claimed} broken files, the folder has {count}"
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
