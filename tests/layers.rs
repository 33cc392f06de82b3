//! The crate's layers (docs/architecture.md) hold: no top-level module of
//! `src/` uses one above it, so there is no import cycle; and every module
//! with files of its own is a folder with `mod.rs`, never `name.rs` beside a
//! `name/` folder.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The top-level modules, bottom-up. A module may use only those before it
/// (and itself); `test_util` and the binary are not modules of the library.
const LAYERS: &[&[&str]] = &[
    &["ellipsoid"],
    &["anatomy"],
    &["animation"],
    &["skin"],
    &["parts"],
    &["gltf"],
    &["asset"],
    &["plugin"],
    &["edit"],
    &["editor"],
];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The top-level module a file of `src/` belongs to (`None` for `lib.rs`,
/// the unit tests' helpers and the binary).
fn module_of(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).unwrap();
    let first = rel
        .components()
        .next()?
        .as_os_str()
        .to_string_lossy()
        .into_owned();
    match first.as_str() {
        "lib.rs" | "test_util.rs" | "bin" => None,
        f => Some(f.trim_end_matches(".rs").to_string()),
    }
}

/// Every `crate::name` a file's code names, comments left out.
fn uses(text: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for line in text.lines() {
        let code = line.split("//").next().unwrap_or_default();
        let mut rest = code;
        while let Some(i) = rest.find("crate::") {
            let after = &rest[i + "crate::".len()..];
            let name: String = after
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            // `$crate::` in macros counts the same.
            if !name.is_empty() {
                out.insert(name);
            }
            rest = after;
        }
    }
    out
}

#[test]
fn no_module_uses_a_layer_above_it() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let rank: BTreeMap<&str, usize> = LAYERS
        .iter()
        .enumerate()
        .flat_map(|(i, l)| l.iter().map(move |m| (*m, i)))
        .collect();
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut seen = BTreeSet::new();
    let mut wrong = Vec::new();
    for file in &files {
        let Some(module) = module_of(&src, file) else {
            continue;
        };
        let own = *rank.get(module.as_str()).unwrap_or_else(|| {
            panic!("{module} is in no layer: add it to LAYERS and docs/architecture.md")
        });
        seen.insert(module.clone());
        let text = std::fs::read_to_string(file).unwrap();
        for used in uses(&text) {
            // Re-exports at the crate root name a module's own items.
            let Some(&r) = rank.get(used.as_str()) else {
                continue;
            };
            if r > own {
                wrong.push(format!(
                    "{}: {module} uses crate::{used}, a layer above it",
                    file.strip_prefix(&src).unwrap().display()
                ));
            }
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    // The check sees the modules it ranks (a renamed module is not skipped).
    for m in [
        "ellipsoid",
        "anatomy",
        "animation",
        "skin",
        "parts",
        "asset",
        "plugin",
        "edit",
    ] {
        assert!(seen.contains(m), "no files of {m}");
    }
}

/// The root re-exports name modules only through their layers: `lib.rs`
/// declares each top-level module (public or not) in LAYERS order.
#[test]
fn lib_declares_the_modules_in_layer_order() {
    let lib = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/src/lib.rs")).unwrap();
    let declared: Vec<&str> = lib
        .lines()
        .filter_map(|l| {
            let l = l.trim();
            l.strip_prefix("pub mod ")
                .or_else(|| l.strip_prefix("mod "))
        })
        .filter_map(|l| l.strip_suffix(';'))
        .filter(|m| *m != "test_util")
        .collect();
    assert!(declared.len() >= 8, "{declared:?}");
    let order: Vec<&str> = LAYERS.iter().flat_map(|l| l.iter().copied()).collect();
    let ranked: Vec<&str> = order
        .iter()
        .copied()
        .filter(|m| declared.contains(m))
        .collect();
    assert_eq!(declared, ranked, "lib.rs declares its modules bottom-up");
}

#[test]
fn one_module_convention() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let beside: Vec<String> = files
        .iter()
        .filter(|f| {
            f.file_name()
                .is_some_and(|n| n != "mod.rs" && n != "lib.rs")
        })
        .filter(|f| f.with_extension("").is_dir())
        .map(|f| f.strip_prefix(&src).unwrap().display().to_string())
        .collect();
    assert!(
        beside.is_empty(),
        "name.rs beside a name/ folder (use name/mod.rs): {beside:?}"
    );
}

/// The check itself: a use of a higher layer is found, a comment is not.
#[test]
fn the_use_scan_finds_uses_and_skips_comments() {
    let found = uses(
        "use crate::parts::load;\n// crate::asset in a comment\nlet x = crate::skin::grow(a);",
    );
    assert_eq!(
        found,
        ["parts", "skin"].iter().map(|s| s.to_string()).collect()
    );
}
