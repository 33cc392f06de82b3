//! Editing an animal without a window: operations on its authored part
//! files ([`Edit`]), each undoable, and saving them back atomically; and
//! [`FaunaEditPlugin`], the headless session that keeps a live animal in
//! step with its [`Document`]. The interactive editor ([`crate::editor`],
//! feature `editor`) drives these; tests call them directly.
//!
//! A [`Document`] holds the bones, muscles and stuffing files in explicit
//! form (defaults and base files' entries written out, as `fauna explicit`
//! does), so every part can be addressed by name; a save writes them that
//! way. It rebuilds the anatomy after every edit: an edit the anatomy
//! rejects (an unknown segment, a non-positive axis) is refused with that
//! error and changes nothing.

mod session;
#[cfg(test)]
mod tests;

pub use session::{Editor, FaunaEditPlugin, Selection, SkinBrushTool};

use crate::anatomy::{Anatomy, MuscleShape, Pose};
use crate::parts::load::{AnimalParts, Part};
use crate::parts::save::write_atomic;
use crate::parts::{
    BoneEntry, BonesFile, Defaults, FaunaError, MuscleEntry, MusclesFile, SkinFile, StuffingEntry,
    StuffingFile, V3, to_ron,
};
use bevy::math::{EulerRot, Quat};
use std::path::{Path, PathBuf};

/// One edit of an animal.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Edit {
    /// Sets a joint's rotation from rest (Euler degrees X, Y, Z, as clips).
    Pose {
        /// The joint (its distal segment; the root turns the animal).
        joint: String,
        /// Degrees.
        degrees: V3,
    },
    /// Replaces a stuffing ellipsoid's centre, axes and rotation.
    SetStuffing(StuffingEntry),
    /// Replaces a bone (frame and ellipsoids).
    SetBone(BoneEntry),
    /// Moves a muscle's origin point (in its segment's frame); the tendons
    /// and body re-size between the new ends (§3.3).
    MoveOrigin {
        /// The muscle.
        muscle: String,
        /// The new point.
        point: V3,
    },
    /// Moves a muscle's insertion point.
    MoveInsertion {
        /// The muscle.
        muscle: String,
        /// The new point.
        point: V3,
    },
    /// Sets a muscle's proportions, width and ratio.
    SetMuscleShape {
        /// The muscle.
        muscle: String,
        /// The shape.
        shape: MuscleShape,
    },
    /// The paper's reset (§3.3): tendons and body sized afresh between
    /// origin and insertion with the default proportions, width and ratio.
    ResetMuscle(String),
    /// Adds a muscle.
    AddMuscle(MuscleEntry),
    /// Adds a bone.
    AddBone(BoneEntry),
    /// Adds a stuffing ellipsoid.
    AddStuffing(StuffingEntry),
    /// Removes the bone, muscle or stuffing of this name.
    Remove(String),
    /// Adds the default bone of a segment (§3.2).
    DefaultBone(String),
    /// Adds the four default muscles of a joint (§3.3).
    DefaultMuscles(String),
    /// Replaces the skin file: new parameters regrow the skin; per-segment
    /// settings, moves and brushes (§3.7) apply to the grown skin.
    SetSkin(SkinFile),
}

/// Why an edit was refused.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EditError {
    /// No part of that name.
    #[error("no bone, muscle or stuffing is called \"{0}\"")]
    NoSuchPart(String),
    /// A name already in use.
    #[error("\"{0}\" is already the name of a part")]
    NameTaken(String),
    /// No joint of that name.
    #[error("no joint \"{0}\"")]
    NoSuchJoint(String),
    /// The animal has no skin file to edit.
    #[error("the animal has no skin file")]
    NoSkin,
    /// The edited anatomy does not build.
    #[error(transparent)]
    Invalid(#[from] FaunaError),
}

/// What undo restores.
#[derive(Clone, Debug, PartialEq)]
struct Snapshot {
    bones: BonesFile,
    muscles: MusclesFile,
    stuffing: StuffingFile,
    skin: Option<SkinFile>,
    pose: Pose,
}

/// An animal being edited.
#[derive(Clone, Debug)]
pub struct Document {
    /// The part files as loaded (paths, and the files edits do not touch).
    pub parts: AnimalParts,
    /// The anatomy built from the current files.
    pub anatomy: Anatomy,
    /// The pose being shown.
    pub pose: Pose,
    current: Snapshot,
    undo: Vec<Snapshot>,
    redo: Vec<Snapshot>,
    saved: Snapshot,
}

fn part<T>(path: String, value: T) -> Part<T>
where
    T: serde::Serialize,
{
    Part {
        text: to_ron(&value),
        path,
        value,
        bases: Vec::new(),
        inherited: Vec::new(),
    }
}

impl Document {
    /// Opens the animal whose spec is at `spec` on disk.
    ///
    /// # Errors
    ///
    /// [`FaunaError`]: a part file that cannot be read, parses badly or is
    /// invalid (located), or a skin file's `fit:` model that cannot be read.
    pub fn open(spec: impl AsRef<Path>) -> Result<Self, FaunaError> {
        #[cfg_attr(
            not(feature = "gltf"),
            expect(unused_mut, reason = "only `gltf` changes it")
        )]
        let mut parts = AnimalParts::load(spec)?;
        #[cfg(feature = "gltf")]
        crate::gltf::read_fit_target(&mut parts)?;
        Self::from_parts(parts)
    }

    /// Starts editing loaded parts.
    ///
    /// # Errors
    ///
    /// [`FaunaError`]: parts that do not make an anatomy (located).
    pub fn from_parts(parts: AnimalParts) -> Result<Self, FaunaError> {
        let anatomy = Anatomy::try_from(&parts)?;
        let pose = anatomy.rest_pose();
        let current = Snapshot {
            bones: BonesFile::from(&anatomy),
            muscles: MusclesFile::from(&anatomy),
            stuffing: StuffingFile::from(&anatomy),
            skin: parts.skin.as_ref().map(|s| s.value.clone()),
            pose: pose.clone(),
        };
        Ok(Self {
            parts,
            anatomy,
            pose,
            saved: current.clone(),
            current,
            undo: Vec::new(),
            redo: Vec::new(),
        })
    }

    /// The bones, muscles and stuffing as they are now.
    pub fn files(&self) -> (&BonesFile, &MusclesFile, &StuffingFile) {
        (
            &self.current.bones,
            &self.current.muscles,
            &self.current.stuffing,
        )
    }

    /// The skin file as it is now.
    pub fn skin(&self) -> Option<&SkinFile> {
        self.current.skin.as_ref()
    }

    /// The skin file as it is now, as a part (its path as loaded, its text
    /// as it would be saved), for [`SkinFile::grow`] and [`SkinFile::apply`].
    pub fn skin_part(&self) -> Option<Part<SkinFile>> {
        let path = self.parts.skin.as_ref()?.path.clone();
        Some(part(path, self.current.skin.clone()?))
    }

    /// Whether there are edits not yet saved.
    pub fn is_dirty(&self) -> bool {
        // The pose is not saved, so it does not count.
        let (c, s) = (&self.current, &self.saved);
        c.bones != s.bones || c.muscles != s.muscles || c.stuffing != s.stuffing || c.skin != s.skin
    }

    /// Whether [`Document::undo`] / [`Document::redo`] would do anything.
    pub fn can_undo(&self) -> bool {
        !self.undo.is_empty()
    }

    /// See [`Document::can_undo`].
    pub fn can_redo(&self) -> bool {
        !self.redo.is_empty()
    }

    fn paths(&self) -> (String, String, String) {
        let dir = self.parts.spec.path.rsplit_once('/').map_or("", |(d, _)| d);
        let name = &self.parts.spec.value.name;
        let default = |kind: &str| {
            if dir.is_empty() {
                format!("{name}.{kind}.ron")
            } else {
                format!("{dir}/{name}.{kind}.ron")
            }
        };
        (
            self.parts
                .bones
                .as_ref()
                .map_or_else(|| default("bones"), |p| p.path.clone()),
            self.parts
                .muscles
                .as_ref()
                .map_or_else(|| default("muscles"), |p| p.path.clone()),
            self.parts
                .stuffing
                .as_ref()
                .map_or_else(|| default("stuffing"), |p| p.path.clone()),
        )
    }

    /// Parts with `s`'s files in place of the loaded ones.
    fn parts_with(&self, s: &Snapshot) -> AnimalParts {
        let (bones, muscles, stuffing) = self.paths();
        let mut parts = self.parts.clone();
        parts.bones = Some(part(bones, s.bones.clone()));
        parts.muscles = Some(part(muscles, s.muscles.clone()));
        parts.stuffing = Some(part(stuffing, s.stuffing.clone()));
        if let (Some(p), Some(skin)) = (&mut parts.skin, &s.skin) {
            *p = part(p.path.clone(), skin.clone());
        }
        parts
    }

    fn has_part(s: &Snapshot, name: &str) -> bool {
        s.bones.bones.iter().any(|b| b.name == name)
            || s.muscles.muscles.iter().any(|m| m.name == name)
            || s.stuffing.stuffings.iter().any(|t| t.name == name)
    }

    fn muscle<'a>(s: &'a mut Snapshot, name: &str) -> Result<&'a mut MuscleEntry, EditError> {
        s.muscles
            .muscles
            .iter_mut()
            .find(|m| m.name == name)
            .ok_or_else(|| EditError::NoSuchPart(name.to_string()))
    }

    /// Entries the default rules make for `bones` / `muscles` alone.
    fn defaults(
        &self,
        bones: Defaults,
        muscles: Defaults,
    ) -> Result<(Vec<BoneEntry>, Vec<MuscleEntry>), EditError> {
        let mut parts = self.parts.clone();
        let (b, m, _) = self.paths();
        parts.bones = Some(part(
            b,
            BonesFile {
                base: None,
                remove: Vec::new(),
                defaults: bones,
                bones: Vec::new(),
            },
        ));
        parts.muscles = Some(part(
            m,
            MusclesFile {
                base: None,
                remove: Vec::new(),
                defaults: muscles,
                muscles: Vec::new(),
            },
        ));
        parts.stuffing = None;
        parts.skin = None;
        let a = Anatomy::try_from(&parts)?;
        Ok((BonesFile::from(&a).bones, MusclesFile::from(&a).muscles))
    }

    /// Applies an edit. A refused edit changes nothing.
    ///
    /// # Errors
    ///
    /// [`EditError`]: a name the anatomy lacks, a value out of range, or an
    /// edit that leaves no valid anatomy; the document is then unchanged.
    pub fn apply(&mut self, edit: Edit) -> Result<(), EditError> {
        let mut s = self.current.clone();
        match edit {
            Edit::Pose { joint, degrees } => {
                let id = self
                    .anatomy
                    .tree
                    .find(&joint)
                    .ok_or(EditError::NoSuchJoint(joint))?;
                let r = |d: f32| d.to_radians();
                s.pose.set(
                    id,
                    Quat::from_euler(EulerRot::XYZ, r(degrees.0), r(degrees.1), r(degrees.2)),
                );
            }
            Edit::SetStuffing(e) => {
                let t = s
                    .stuffing
                    .stuffings
                    .iter_mut()
                    .find(|t| t.name == e.name)
                    .ok_or_else(|| EditError::NoSuchPart(e.name.clone()))?;
                *t = e;
            }
            Edit::SetBone(e) => {
                let b = s
                    .bones
                    .bones
                    .iter_mut()
                    .find(|b| b.name == e.name)
                    .ok_or_else(|| EditError::NoSuchPart(e.name.clone()))?;
                *b = e;
            }
            Edit::MoveOrigin { muscle, point } => {
                Self::muscle(&mut s, &muscle)?.origin.point = point
            }
            Edit::MoveInsertion { muscle, point } => {
                Self::muscle(&mut s, &muscle)?.insertion.point = point
            }
            Edit::SetMuscleShape { muscle, shape } => Self::muscle(&mut s, &muscle)?.shape = shape,
            Edit::ResetMuscle(muscle) => {
                Self::muscle(&mut s, &muscle)?.shape = MuscleShape::default()
            }
            Edit::AddMuscle(m) => {
                if Self::has_part(&s, &m.name) {
                    return Err(EditError::NameTaken(m.name));
                }
                s.muscles.muscles.push(m);
            }
            Edit::AddBone(b) => {
                if Self::has_part(&s, &b.name) {
                    return Err(EditError::NameTaken(b.name));
                }
                s.bones.bones.push(b);
            }
            Edit::AddStuffing(t) => {
                if Self::has_part(&s, &t.name) {
                    return Err(EditError::NameTaken(t.name));
                }
                s.stuffing.stuffings.push(t);
            }
            Edit::Remove(name) => {
                let before =
                    s.bones.bones.len() + s.muscles.muscles.len() + s.stuffing.stuffings.len();
                s.bones.bones.retain(|b| b.name != name);
                s.muscles.muscles.retain(|m| m.name != name);
                s.stuffing.stuffings.retain(|t| t.name != name);
                if s.bones.bones.len() + s.muscles.muscles.len() + s.stuffing.stuffings.len()
                    == before
                {
                    return Err(EditError::NoSuchPart(name));
                }
            }
            Edit::DefaultBone(segment) => {
                let (bones, _) = self.defaults(Defaults::Only(vec![segment]), Defaults::None)?;
                for b in bones {
                    if Self::has_part(&s, &b.name) {
                        return Err(EditError::NameTaken(b.name));
                    }
                    s.bones.bones.push(b);
                }
            }
            Edit::DefaultMuscles(joint) => {
                let (_, muscles) = self.defaults(Defaults::None, Defaults::Only(vec![joint]))?;
                for m in muscles {
                    if Self::has_part(&s, &m.name) {
                        return Err(EditError::NameTaken(m.name));
                    }
                    s.muscles.muscles.push(m);
                }
            }
            Edit::SetSkin(skin) => {
                let path = match &self.parts.skin {
                    Some(p) if s.skin.is_some() => p.path.clone(),
                    _ => return Err(EditError::NoSkin),
                };
                // Named by file only: a line would be in the file as it will
                // be saved, not as it is on disk.
                let unlocated = |problem: crate::parts::Problem| {
                    EditError::Invalid(FaunaError::Invalid {
                        location: crate::parts::SourceLocation::file(&path),
                        problem,
                    })
                };
                skin.params
                    .validate()
                    .map_err(|e| unlocated(crate::parts::Problem::Skin(e)))?;
                // Segment names and brush values, checked on an empty skin.
                skin.apply(
                    &self.anatomy,
                    &mut crate::skin::Skin::default(),
                    &part(path.clone(), skin.clone()),
                )
                .map_err(|e| match e {
                    FaunaError::Invalid { problem, .. } => unlocated(problem),
                    e => EditError::Invalid(e),
                })?;
                s.skin = Some(skin);
            }
        }
        let anatomy = Anatomy::try_from(&self.parts_with(&s))?;
        self.undo.push(std::mem::replace(&mut self.current, s));
        self.redo.clear();
        self.anatomy = anatomy;
        self.pose = self.current.pose.clone();
        Ok(())
    }

    fn restore(&mut self, s: Snapshot) {
        // Every snapshot was built once, so it builds again.
        if let Ok(a) = Anatomy::try_from(&self.parts_with(&s)) {
            self.anatomy = a;
        }
        self.pose = s.pose.clone();
        self.current = s;
    }

    /// Undoes the last edit; false when there is none.
    pub fn undo(&mut self) -> bool {
        let Some(s) = self.undo.pop() else {
            return false;
        };
        let now = std::mem::replace(&mut self.current, s.clone());
        self.redo.push(now);
        self.restore(s);
        true
    }

    /// Redoes the last undone edit; false when there is none.
    pub fn redo(&mut self) -> bool {
        let Some(s) = self.redo.pop() else {
            return false;
        };
        let now = std::mem::replace(&mut self.current, s.clone());
        self.undo.push(now);
        self.restore(s);
        true
    }

    /// Writes the bones, muscles, stuffing and skin files (each atomically,
    /// the previous version kept as `.bak`), and the spec when it did not
    /// name all of them yet. Paths are as loaded (relative to the working
    /// directory for [`Document::open`]). Returns the files written.
    ///
    /// # Errors
    ///
    /// The first file that cannot be written; the files before it are
    /// written, it and those after keep their previous contents.
    pub fn save(&mut self) -> std::io::Result<Vec<PathBuf>> {
        let (bones, muscles, stuffing) = self.paths();
        let header = "// Written by the bevy_fauna editor: every part explicit.\n";
        let mut written = Vec::new();
        let mut write = |path: &str, text: String| -> std::io::Result<()> {
            write_atomic(Path::new(path), format!("{header}{text}").as_bytes())?;
            written.push(PathBuf::from(path));
            Ok(())
        };
        write(&bones, to_ron(&self.current.bones))?;
        write(&muscles, to_ron(&self.current.muscles))?;
        write(&stuffing, to_ron(&self.current.stuffing))?;
        if let (Some(p), Some(skin)) = (&self.parts.skin, &self.current.skin) {
            write(&p.path, to_ron(skin))?;
        }
        let spec = &self.parts.spec.value;
        let new_spec = (spec.bones.is_none() || spec.muscles.is_none() || spec.stuffing.is_none())
            .then(|| {
                let file = |p: &str| p.rsplit('/').next().unwrap_or(p).to_string();
                let mut v = spec.clone();
                v.bones = Some(file(&bones));
                v.muscles = Some(file(&muscles));
                v.stuffing = Some(file(&stuffing));
                v
            });
        if let Some(v) = &new_spec {
            write(&self.parts.spec.path, to_ron(v))?;
        }
        if let Some(v) = new_spec {
            self.parts.spec = part(self.parts.spec.path.clone(), v);
        }
        self.parts = self.parts_with(&self.current);
        self.saved = self.current.clone();
        Ok(written)
    }
}
