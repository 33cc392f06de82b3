//! How a part file merges with its base (see [`Inherit`]).

use super::load::{INHERITED_DEFAULTS, Inherit};
use super::{
    BonesFile, Defaults, GeometryFile, MusclesFile, NamedMap, SkinFile, StuffingFile, TreeFile,
};
use crate::animation::ClipFile;

/// Base entries not removed and not replaced, then `own` (replacements in
/// the base entry's place, new ones after).
fn merge_named<T>(
    base: Vec<T>,
    own: Vec<T>,
    remove: &[String],
    name: impl Fn(&T) -> &str,
) -> (Vec<T>, Vec<String>) {
    let mut own: Vec<Option<T>> = own.into_iter().map(Some).collect();
    let mut out = Vec::new();
    let mut inherited = Vec::new();
    for b in base {
        if remove.iter().any(|r| r == name(&b)) {
            continue;
        }
        let replacement = own
            .iter_mut()
            .find(|o| o.as_ref().is_some_and(|o| name(o) == name(&b)))
            .and_then(Option::take);
        match replacement {
            Some(r) => out.push(r),
            None => {
                inherited.push(name(&b).to_string());
                out.push(b);
            }
        }
    }
    out.extend(own.into_iter().flatten());
    (out, inherited)
}

fn merge_defaults(own: Defaults, base: Defaults, inherited: &mut Vec<String>) -> Defaults {
    if own == Defaults::None && base != Defaults::None {
        inherited.push(INHERITED_DEFAULTS.to_string());
        base
    } else {
        own
    }
}

impl Inherit for TreeFile {
    fn base(&self) -> Option<&str> {
        self.base.as_deref()
    }

    fn merge(self, base: Self) -> (Self, Vec<String>) {
        // Removing a segment removes everything distal to it.
        let mut gone: Vec<String> = self.remove.clone();
        loop {
            let more: Vec<String> = base
                .segments
                .iter()
                .filter(|e| {
                    !gone.contains(&e.name) && e.parent.as_ref().is_some_and(|p| gone.contains(p))
                })
                .map(|e| e.name.clone())
                .collect();
            if more.is_empty() {
                break;
            }
            gone.extend(more);
        }
        let (segments, inherited) =
            merge_named(base.segments, self.segments, &gone, |e| e.name.as_str());
        (
            TreeFile {
                base: self.base,
                remove: self.remove,
                segments,
            },
            inherited,
        )
    }
}

impl Inherit for GeometryFile {
    fn base(&self) -> Option<&str> {
        self.base.as_deref()
    }

    fn merge(self, base: Self) -> (Self, Vec<String>) {
        let (segments, inherited) =
            merge_named(base.segments.0, self.segments.0, &self.remove, |e| {
                e.0.as_str()
            });
        (
            GeometryFile {
                base: self.base,
                remove: self.remove,
                segments: NamedMap(segments),
            },
            inherited,
        )
    }
}

impl Inherit for BonesFile {
    fn base(&self) -> Option<&str> {
        self.base.as_deref()
    }

    fn merge(self, base: Self) -> (Self, Vec<String>) {
        let (bones, mut inherited) =
            merge_named(base.bones, self.bones, &self.remove, |e| e.name.as_str());
        let defaults = merge_defaults(self.defaults, base.defaults, &mut inherited);
        (
            BonesFile {
                base: self.base,
                remove: self.remove,
                defaults,
                bones,
            },
            inherited,
        )
    }
}

impl Inherit for MusclesFile {
    fn base(&self) -> Option<&str> {
        self.base.as_deref()
    }

    fn merge(self, base: Self) -> (Self, Vec<String>) {
        let (muscles, mut inherited) = merge_named(base.muscles, self.muscles, &self.remove, |e| {
            e.name.as_str()
        });
        let defaults = merge_defaults(self.defaults, base.defaults, &mut inherited);
        (
            MusclesFile {
                base: self.base,
                remove: self.remove,
                defaults,
                muscles,
            },
            inherited,
        )
    }
}

impl Inherit for StuffingFile {
    fn base(&self) -> Option<&str> {
        self.base.as_deref()
    }

    fn merge(self, base: Self) -> (Self, Vec<String>) {
        let (stuffings, inherited) =
            merge_named(base.stuffings, self.stuffings, &self.remove, |e| {
                e.name.as_str()
            });
        (
            StuffingFile {
                base: self.base,
                remove: self.remove,
                stuffings,
            },
            inherited,
        )
    }
}

/// Skin files do not inherit: every field has a default already.
impl Inherit for SkinFile {
    fn base(&self) -> Option<&str> {
        None
    }

    fn merge(self, _: Self) -> (Self, Vec<String>) {
        (self, Vec::new())
    }
}

/// Clip files do not inherit.
impl Inherit for ClipFile {
    fn base(&self) -> Option<&str> {
        None
    }

    fn merge(self, _: Self) -> (Self, Vec<String>) {
        (self, Vec::new())
    }
}
