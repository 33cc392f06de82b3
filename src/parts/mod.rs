//! The RON part files an animal is made of (paper §3: "Tree, geometry, bones,
//! muscles, stuffing, and skin are all stored in separate files").
//!
//! These are the *serialized* forms, written for people who edit them by
//! hand: everything is referred to by name, lengths are in metres, angles in
//! degrees, and the animal's frame has +Y up. A spec file
//! (`<name>.animal.ron`) names the other files by paths relative to itself,
//! so two animals can share a part file.
//!
//! [`load`] reads them from disk; the Bevy asset loader reads the same forms
//! through its load context. [`convert`] turns them into
//! the model.

#[cfg(test)]
mod tests;

#[macro_use]
mod inherit;
pub mod clip;
pub mod convert;
mod error;
pub mod load;
pub mod save;

use crate::anatomy::MuscleShape;
use crate::skin::SkinParams;
use crate::skin::coat::Coat;
use crate::skin::modify::SkinBrush;
pub use error::{FaunaError, Problem, Result, SourceLocation, find_nth_position, find_position};

use serde::de::{MapAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::marker::PhantomData;

/// A point or vector `(x, y, z)` in metres, or Euler angles in degrees.
pub type V3 = (f32, f32, f32);

/// The largest coordinate, length or angle a part file may give (metres or
/// degrees): beyond it squared lengths overflow `f32`, so larger values are
/// errors rather than NaN later.
pub const MAX_COORDINATE: f32 = 1.0e4;

/// Whether every component is finite and within [`MAX_COORDINATE`]; the
/// first one that is not.
pub fn bad_component(v: V3) -> Option<f32> {
    [v.0, v.1, v.2]
        .into_iter()
        .find(|c| !(c.is_finite() && c.abs() <= MAX_COORDINATE))
}

/// The spec file `<name>.animal.ron`: the animal's name and its part files,
/// by paths relative to the spec file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpecFile {
    /// Display name of the animal.
    pub name: String,
    /// The segment tree ([`TreeFile`]).
    pub tree: String,
    /// Rest joint locations ([`GeometryFile`]).
    pub geometry: String,
    /// Bones ([`BonesFile`]); none when absent.
    #[serde(default)]
    pub bones: Option<String>,
    /// Muscles ([`MusclesFile`]); none when absent.
    #[serde(default)]
    pub muscles: Option<String>,
    /// Stuffing ([`StuffingFile`]); none when absent.
    #[serde(default)]
    pub stuffing: Option<String>,
    /// Skin parameters and baked result; no skin when absent.
    #[serde(default)]
    pub skin: Option<String>,
    /// Keyframe clips ([`crate::parts::clip::ClipFile`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub clips: Vec<String>,
    /// The skin is this model's own mesh, bound to the anatomy of these
    /// part files (what `fauna import --skin model` writes); the skin file,
    /// if named, then only gives its springs' stiffness.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<ModelSkin>,
}

/// A model whose own mesh is the skin of a part-file animal:
///
/// ```ron
/// model: (path: "../../models/Husky.gltf", scale: 0.3, subdivision: 1)
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSkin {
    /// The model (`.gltf` or `.glb`), relative to the spec file.
    pub path: String,
    /// The model's units to metres, as in [`ModelSpecFile::scale`].
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub scale: f32,
    /// Levels of smooth subdivision, as in [`ModelSpecFile::subdivision`].
    #[serde(default = "default_subdivision")]
    pub subdivision: u32,
}

/// A spec that makes the animal from a rigged glTF model in one step (the
/// asset loader imports it, as `fauna import` would, and binds the model's
/// own mesh as the skin):
///
/// ```ron
/// (name: "husky", model: "../../models/Husky.gltf", scale: 0.3)
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpecFile {
    /// Display name of the animal.
    pub name: String,
    /// The model (`.gltf` or `.glb`), relative to this file.
    pub model: String,
    /// The model's units to metres (0.01 for centimetres); default 1.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub scale: f32,
    /// Which skin: the model's own mesh (default) or one grown over the
    /// imported anatomy.
    #[serde(default, skip_serializing_if = "SkinSource::is_model")]
    pub skin: SkinSource,
    /// Levels of smooth (Loop) subdivision of the model's own mesh, each
    /// turning every triangle into four, so a low-poly model bulges as a
    /// curve (0–3).
    #[serde(default = "default_subdivision")]
    pub subdivision: u32,
}

/// A model's own mesh subdivided once by default.
pub const DEFAULT_SUBDIVISION: u32 = 1;

fn default_subdivision() -> u32 {
    DEFAULT_SUBDIVISION
}

/// Where an animal made from a model gets its skin.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum SkinSource {
    /// The model's own mesh, bound to the anatomy (its look, its UV seams).
    #[default]
    Model,
    /// A skin grown over the imported anatomy (the paper's way).
    Grown,
}

impl SkinSource {
    fn is_model(&self) -> bool {
        *self == SkinSource::Model
    }
}

fn one() -> f32 {
    1.0
}

fn is_one(v: &f32) -> bool {
    *v == 1.0
}

/// Why a model's `scale` or `subdivision` cannot be used: the field's name
/// and the problem.
///
/// # Errors
///
/// The field (`scale:` or `subdivision:`) and what is wrong with it.
pub fn check_model_numbers(scale: f32, subdivision: u32) -> Result<(), (&'static str, String)> {
    if !(scale.is_finite() && scale > 0.0 && scale <= MAX_COORDINATE) {
        return Err(("scale:", format!("scale must be positive, got {scale}")));
    }
    let max = crate::skin::bind::MAX_SUBDIVISION;
    if subdivision > max {
        return Err((
            "subdivision:",
            format!("subdivision must be at most {max}, got {subdivision}"),
        ));
    }
    Ok(())
}

/// [`check_model_numbers`] as an error located in the spec giving them.
///
/// # Errors
///
/// [`FaunaError::Invalid`] located at the field in `spec`.
pub fn check_model_numbers_in<T>(spec: &load::Part<T>, scale: f32, subdivision: u32) -> Result<()> {
    check_model_numbers(scale, subdivision).map_err(|(field, problem)| FaunaError::Invalid {
        location: SourceLocation::find(&spec.path, &spec.text, field),
        problem: Problem::Other(problem),
    })
}

impl ModelSpecFile {
    /// Whether `text` is a model spec rather than a part-file spec (it
    /// names a `model:` and no `tree:`), judged before parsing so errors
    /// come from the right form.
    pub fn is_model_spec(text: &str) -> bool {
        names_field(text, "model") && !names_field(text, "tree")
    }
}

/// Whether `text` (RON, comments aside) names the field `field`.
fn names_field(text: &str, field: &str) -> bool {
    let key = format!("{field}:");
    text.lines()
        .map(|l| l.split("//").next().unwrap_or_default())
        .any(|l| {
            l.trim_start().starts_with(&key)
                || l.contains(&format!(", {key}"))
                || l.contains(&format!("({key}"))
        })
}

inheriting_file! {
/// The tree file: named segments and their parents. Exactly one segment (the
/// root) has no parent.
///
/// ```ron
/// (segments: [
///     (name: "body"),
///     (name: "l_upper_arm", parent: "body"),
/// ])
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TreeFile {
    /// Segments, in any order.
    #[serde(default)]
    pub segments: Vec<TreeEntry>,
}
}

/// One segment of the tree file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TreeEntry {
    /// Unique segment name.
    pub name: String,
    /// The proximal (parent) segment; absent for the root.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parent: Option<String>,
}

inheriting_file! {
/// The geometry file: where each segment's joint is in the rest pose.
///
/// ```ron
/// (segments: {
///     "body": (joint: (0.0, 1.0, 0.0), tip: (0.0, 1.6, 0.0)),
///     "l_upper_arm": (joint: (0.2, 1.5, 0.0)),
/// })
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeometryFile {
    /// Per segment (by name) its rest joint geometry.
    #[serde(default)]
    pub segments: NamedMap<JointGeometry>,
}
}

/// Rest geometry of one segment, in the animal's frame (metres, +Y up).
///
/// The segment frame has its origin at `joint` and its Z axis (the
/// longitudinal axis, §3.2) towards `tip`, which defaults to the mean of the
/// child segments' joints. Its Y axis is `up` made perpendicular to Z.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointGeometry {
    /// The joint to the parent (for the root: the segment origin).
    pub joint: V3,
    /// The distal end of the segment; needed for leaf segments, whose length
    /// is otherwise zero.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tip: Option<V3>,
    /// Which way the segment's Y axis points; default the animal's +Y.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub up: Option<V3>,
}

/// Which segments (or joints) get default components.
///
/// A joint is named by its distal segment (the joint "l_lower_arm" is the
/// elbow between "l_upper_arm" and "l_lower_arm").
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum Defaults {
    /// No defaults: only the explicit entries.
    #[default]
    None,
    /// Every segment (bones) or every joint (muscles).
    All,
    /// Every one except these.
    AllExcept(Vec<String>),
    /// Only these.
    Only(Vec<String>),
}

impl Defaults {
    /// The names this selection refers to explicitly.
    pub fn names(&self) -> &[String] {
        match self {
            Defaults::AllExcept(v) | Defaults::Only(v) => v,
            _ => &[],
        }
    }

    /// Whether `name` is selected.
    pub fn selects(&self, name: &str) -> bool {
        match self {
            Defaults::None => false,
            Defaults::All => true,
            Defaults::AllExcept(v) => !v.iter().any(|n| n == name),
            Defaults::Only(v) => v.iter().any(|n| n == name),
        }
    }
}

/// An ellipsoid as written in a part file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EllipsoidEntry {
    /// Centre in the owner's frame (metres).
    pub center: V3,
    /// Semi-axes `(a, b, c)` (metres, positive).
    pub axes: V3,
    /// Rotation in the owner's frame: Euler angles in degrees, applied X,
    /// then Y, then Z (intrinsic).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub rotate: V3,
}

inheriting_file! {
/// The bones file.
///
/// ```ron
/// (
///     defaults: AllExcept(["pelvis"]),
///     bones: [(name: "pelvis", segment: "pelvis", ellipsoids: [...])],
/// )
/// ```
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BonesFile {
    /// Segments that get a default bone (named like the segment); a file
    /// with a base inherits the base's unless it gives its own.
    #[serde(default)]
    pub defaults: Defaults,
    /// Explicit bones, e.g. the non-standard pelvis, scapulae and ribs.
    #[serde(default)]
    pub bones: Vec<BoneEntry>,
}
}

/// An explicit bone: a bone frame in its segment and three ellipsoids in
/// that frame (§3.2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoneEntry {
    /// Unique bone name.
    pub name: String,
    /// The segment it belongs to.
    pub segment: String,
    /// Origin of the bone frame (its proximal end) in the segment frame.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub at: V3,
    /// Rotation of the bone frame in the segment frame (degrees, XYZ).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub rotate: V3,
    /// The three ellipsoids, in the bone frame (a list of exactly three).
    pub ellipsoids: Vec<EllipsoidEntry>,
}

inheriting_file! {
/// The muscles file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MusclesFile {
    /// Joints (named by their distal segment) that get the four default
    /// muscles (abductor, adductor, flexor, extensor; §3.3).
    #[serde(default)]
    pub defaults: Defaults,
    /// Explicit muscles.
    #[serde(default)]
    pub muscles: Vec<MuscleEntry>,
}
}

/// Where a muscle attaches: a point in a segment's frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Attachment {
    /// The segment.
    pub segment: String,
    /// The point, in the segment frame (metres).
    pub point: V3,
}

/// An explicit muscle (§3.3): tendon–body–tendon from an origin on a
/// proximal segment to an insertion on a distal one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MuscleEntry {
    /// Unique muscle name.
    pub name: String,
    /// Origin, on the proximal segment.
    pub origin: Attachment,
    /// Insertion, on a segment distal to the origin's.
    pub insertion: Attachment,
    /// Shape of the three ellipsoids; the paper's defaults when absent.
    #[serde(default, skip_serializing_if = "MuscleShape::is_default")]
    pub shape: MuscleShape,
}

inheriting_file! {
/// The stuffing file: soft tissue, ears, eyes, noses... (§3.2).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StuffingFile {
    /// The stuffings.
    #[serde(default)]
    pub stuffings: Vec<StuffingEntry>,
}
}

/// One stuffing: a single ellipsoid in its segment frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StuffingEntry {
    /// Unique stuffing name.
    pub name: String,
    /// The segment it belongs to.
    pub segment: String,
    /// Centre in the segment frame (metres).
    pub center: V3,
    /// Semi-axes `(a, b, c)` (metres, positive).
    pub axes: V3,
    /// Rotation in the segment frame (degrees, XYZ).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub rotate: V3,
}

impl StuffingEntry {
    /// The stuffing's ellipsoid as an [`EllipsoidEntry`].
    pub fn ellipsoid(&self) -> EllipsoidEntry {
        EllipsoidEntry {
            center: self.center,
            axes: self.axes,
            rotate: self.rotate,
        }
    }
}

/// The skin file `<name>.skin.ron` (§3.5): generation parameters and, once
/// baked, the binary file holding the result (mesh, anchors, per-point
/// settings), so the skin loads without regenerating and edits persist.
///
/// Every field may be left out; the defaults are the paper's. The file
/// writes the [`SkinParams`] fields at its top level, beside the settings
/// applied after growing.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(from = "wire::SkinFile", into = "wire::SkinFile")]
pub struct SkinFile {
    /// Generation parameters.
    pub params: SkinParams,
    /// Per-segment settings for the points anchored to the segment's
    /// ellipsoids (§3.7), applied after growing.
    pub segments: NamedMap<SegmentSkin>,
    /// Rest points to move (§3.7; the cat's raised ear tips), applied after
    /// growing.
    pub moves: Vec<PointMove>,
    /// Brush strokes over skin points (§3.7), applied in order after the
    /// per-segment settings and moves. Kept as positions, not point
    /// numbers, so they still apply after the skin regrows.
    pub brushes: Vec<SkinBrush>,
    /// How the skin is coloured (a solid texture as vertex colours).
    pub coat: Option<Coat>,
    /// The baked skin, relative to this file; regenerated when absent or
    /// when the anatomy or these settings changed since it was baked.
    pub baked: Option<String>,
    /// The model the anatomy was imported from, whose surface the grown
    /// skin is fitted onto (`crate::skin::grow::fit`); `fauna import
    /// --skin grown` writes it.
    pub fit: Option<SkinFit>,
}

/// The model a grown skin is fitted onto:
/// `fit: (model: "../../models/Husky.gltf", scale: 0.3)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkinFit {
    /// The model (`.gltf` or `.glb`), relative to the skin file.
    pub model: String,
    /// The model's units to metres, as the import's `--scale`.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub scale: f32,
}

/// The skin file as written: RON structs cannot flatten, so the
/// parameters' fields are listed here once more, and nowhere else.
mod wire {
    use super::{Coat, NamedMap, PointMove, SegmentSkin, SkinBrush, SkinFit, SkinParams};
    use serde::{Deserialize, Serialize};

    macro_rules! skin_file {
        ($($(#[$doc:meta])* $param:ident: $ty:ty,)*) => {
            /// The serialized skin file (named like the public one, so
            /// RON's errors read the same).
            #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
            #[serde(deny_unknown_fields, default)]
            pub struct SkinFile {
                $($(#[$doc])* pub $param: $ty,)*
                #[serde(skip_serializing_if = "NamedMap::is_empty")]
                pub segments: NamedMap<SegmentSkin>,
                #[serde(skip_serializing_if = "Vec::is_empty")]
                pub moves: Vec<PointMove>,
                #[serde(skip_serializing_if = "Vec::is_empty")]
                pub brushes: Vec<SkinBrush>,
                #[serde(skip_serializing_if = "Option::is_none")]
                pub coat: Option<Coat>,
                #[serde(skip_serializing_if = "Option::is_none")]
                pub baked: Option<String>,
                #[serde(skip_serializing_if = "Option::is_none")]
                pub fit: Option<SkinFit>,
            }

            impl Default for SkinFile {
                fn default() -> Self {
                    super::SkinFile::default().into()
                }
            }

            impl From<SkinFile> for super::SkinFile {
                fn from(w: SkinFile) -> Self {
                    Self {
                        params: SkinParams { $($param: w.$param,)* },
                        segments: w.segments,
                        moves: w.moves,
                        brushes: w.brushes,
                        coat: w.coat,
                        baked: w.baked,
                        fit: w.fit,
                    }
                }
            }

            impl From<super::SkinFile> for SkinFile {
                fn from(f: super::SkinFile) -> Self {
                    Self {
                        $($param: f.params.$param,)*
                        segments: f.segments,
                        moves: f.moves,
                        brushes: f.brushes,
                        coat: f.coat,
                        baked: f.baked,
                        fit: f.fit,
                    }
                }
            }
        };
    }

    skin_file! {
        resolution: u32,
        filter_iterations: u32,
        decay: f32,
        threshold: f32,
        min_anchor_distance: f32,
        edge_stiffness: f32,
        anchor_stiffness: f32,
        smoothing: u32,
        separation: u32,
        free_limbs: bool,
        adaptive: bool,
    }
}

/// Skin settings for the points of one segment (§3.7).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SegmentSkin {
    /// `k` of these points' virtual-anchor edges (small: baggy skin).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub anchor_stiffness: Option<f32>,
    /// `k` of the edges among these points.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub edge_stiffness: Option<f32>,
    /// Their distance to their anchors, times this (below 1: skin drawn
    /// closer to the tissue, as the cat's head).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub anchor_length_scale: Option<f32>,
    /// Their mass for jiggle (relative, default 1: more jiggles slower and
    /// farther, a belly's 4).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mass: Option<f32>,
    /// Their damping ratio for jiggle (default 0.3; 1 settles without
    /// overshoot).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub damping: Option<f32>,
}

/// Moves the rest position of the skin point nearest to `near` by `by`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointMove {
    /// A position near the point, in the animal frame at rest (metres).
    pub near: V3,
    /// How far to move it (metres).
    pub by: V3,
}

fn is_zero(v: &V3) -> bool {
    *v == (0.0, 0.0, 0.0)
}

/// A map from names to values that keeps the file's order and rejects a
/// name given twice (with the position of the second).
#[derive(Clone, Debug, PartialEq)]
pub struct NamedMap<T>(pub Vec<(String, T)>);

impl<T> Default for NamedMap<T> {
    fn default() -> Self {
        Self(Vec::new())
    }
}

impl<T> NamedMap<T> {
    /// The value for `name`.
    pub fn get(&self, name: &str) -> Option<&T> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, v)| v)
    }

    /// Whether there is no entry.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// Entries in file order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &T)> {
        self.0.iter().map(|(n, v)| (n.as_str(), v))
    }
}

impl<T: Serialize> Serialize for NamedMap<T> {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_map(self.0.iter().map(|(k, v)| (k, v)))
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for NamedMap<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V<T>(PhantomData<T>);
        impl<'de, T: Deserialize<'de>> Visitor<'de> for V<T> {
            type Value = NamedMap<T>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a map from names to entries")
            }
            fn visit_map<A: MapAccess<'de>>(
                self,
                mut map: A,
            ) -> std::result::Result<Self::Value, A::Error> {
                let mut out: Vec<(String, T)> = Vec::new();
                while let Some(k) = map.next_key::<String>()? {
                    if out.iter().any(|(n, _)| *n == k) {
                        return Err(serde::de::Error::custom(format!("\"{k}\" is given twice")));
                    }
                    let v = map.next_value()?;
                    out.push((k, v));
                }
                Ok(NamedMap(out))
            }
        }
        d.deserialize_map(V(PhantomData))
    }
}

/// RON options used for every part file: `Some(..)` may be left out.
pub fn ron_options() -> ron::Options {
    ron::Options::default().with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
}

/// Parses one part file, mapping RON errors to [`FaunaError::Syntax`].
///
/// # Errors
///
/// [`FaunaError::Syntax`], located at the line and column RON reports.
pub fn parse<T: for<'de> Deserialize<'de>>(path: &str, text: &str) -> Result<T> {
    ron_options()
        .from_str(text)
        .map_err(|error| FaunaError::Syntax {
            path: path.to_string(),
            error: Box::new(error),
        })
}

/// Writes a part file as pretty RON, the way people read it.
pub fn to_ron<T: Serialize>(value: &T) -> String {
    let config = ron::ser::PrettyConfig::new()
        .depth_limit(4)
        .struct_names(false)
        .indentor("    ".to_string());
    ron_options()
        .to_string_pretty(value, config)
        .expect("part files contain only serializable data")
}
