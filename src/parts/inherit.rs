//! How a part file merges with its base (see [`Inherit`]): the `base` and
//! `remove` fields and the merge are written once, in [`inheriting_file!`];
//! each file type says only how its entries merge.

use super::load::{INHERITED_DEFAULTS, Inherit};
use super::{
    BonesFile, Defaults, GeometryFile, MusclesFile, NamedMap, SkinFile, StuffingFile, TreeFile,
};
use crate::parts::clip::ClipFile;

/// Declares a part file that may inherit from a base file: adds the `base`
/// and `remove` fields in front of the given ones, and implements
/// [`Inherit`] through the type's `merge_entries`.
macro_rules! inheriting_file {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $($(#[$fmeta:meta])* pub $field:ident: $ty:ty,)*
        }
    ) => {
        $(#[$meta])*
        pub struct $name {
            /// A file this one is made from (relative to this one): its
            /// entries, less `remove`, with this file's entries replacing
            /// same-named ones.
            #[serde(default, skip_serializing_if = "Option::is_none")]
            pub base: Option<String>,
            /// Names of the base's entries to leave out (a tree's removed
            /// segments take everything distal to them).
            #[serde(default, skip_serializing_if = "Vec::is_empty")]
            pub remove: Vec<String>,
            $($(#[$fmeta])* pub $field: $ty,)*
        }

        impl $crate::parts::load::Inherit for $name {
            fn base(&self) -> Option<&str> {
                self.base.as_deref()
            }

            fn merge(mut self, base: Self) -> (Self, Vec<String>) {
                let inherited = self.merge_entries(base);
                (self, inherited)
            }
        }
    };
}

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

impl TreeFile {
    pub(crate) fn merge_entries(&mut self, base: Self) -> Vec<String> {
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
        let own = std::mem::take(&mut self.segments);
        let (segments, inherited) = merge_named(base.segments, own, &gone, |e| e.name.as_str());
        self.segments = segments;
        inherited
    }
}

impl GeometryFile {
    pub(crate) fn merge_entries(&mut self, base: Self) -> Vec<String> {
        let own = std::mem::take(&mut self.segments.0);
        let (segments, inherited) =
            merge_named(base.segments.0, own, &self.remove, |e| e.0.as_str());
        self.segments = NamedMap(segments);
        inherited
    }
}

impl BonesFile {
    pub(crate) fn merge_entries(&mut self, base: Self) -> Vec<String> {
        let own = std::mem::take(&mut self.bones);
        let (bones, mut inherited) =
            merge_named(base.bones, own, &self.remove, |e| e.name.as_str());
        self.bones = bones;
        self.defaults = merge_defaults(
            std::mem::take(&mut self.defaults),
            base.defaults,
            &mut inherited,
        );
        inherited
    }
}

impl MusclesFile {
    pub(crate) fn merge_entries(&mut self, base: Self) -> Vec<String> {
        let own = std::mem::take(&mut self.muscles);
        let (muscles, mut inherited) =
            merge_named(base.muscles, own, &self.remove, |e| e.name.as_str());
        self.muscles = muscles;
        self.defaults = merge_defaults(
            std::mem::take(&mut self.defaults),
            base.defaults,
            &mut inherited,
        );
        inherited
    }
}

impl StuffingFile {
    pub(crate) fn merge_entries(&mut self, base: Self) -> Vec<String> {
        let own = std::mem::take(&mut self.stuffings);
        let (stuffings, inherited) =
            merge_named(base.stuffings, own, &self.remove, |e| e.name.as_str());
        self.stuffings = stuffings;
        inherited
    }
}

/// Skin files do not inherit: every field has a default already.
impl Inherit for SkinFile {}

/// Clip files do not inherit.
impl Inherit for ClipFile {}
