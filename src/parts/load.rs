//! Reading an animal's part files from disk (the CLI and tests) or from any
//! other source of bytes (the Bevy asset loader).

use super::{
    BonesFile, FaunaError, GeometryFile, MusclesFile, Problem, Result, SkinFile, SourceLocation,
    SpecFile, StuffingFile, TreeFile, parse,
};
use serde::Deserialize;
use std::path::{Component, Path, PathBuf};

/// One part file as read: its path (named in errors), its text (to find the
/// line of a name it uses) and its parsed value.
#[derive(Clone, Debug, PartialEq)]
pub struct Part<T> {
    /// The file's path, as errors name it.
    pub path: String,
    /// The file's text.
    pub text: String,
    /// The parsed content.
    pub value: T,
}

impl<T: for<'de> Deserialize<'de>> Part<T> {
    /// Parses `text`, read from `path`.
    pub fn parse(path: impl Into<String>, text: impl Into<String>) -> Result<Self> {
        let (path, text) = (path.into(), text.into());
        let value = parse(&path, &text)?;
        Ok(Self { path, text, value })
    }
}

impl<T> Part<T> {
    /// The location of the first use of the quoted name `name` in the file.
    pub fn locate(&self, name: &str) -> SourceLocation {
        SourceLocation::find(&self.path, &self.text, &format!("\"{name}\""))
    }

    /// A [`Problem::Duplicate`] at the second use of `name`.
    pub fn duplicate(&self, kind: &'static str, name: &str) -> FaunaError {
        let needle = format!("\"{name}\"");
        let position = super::find_nth_position(&self.text, &needle, 1)
            .or_else(|| super::find_position(&self.text, &needle));
        FaunaError::Invalid {
            location: SourceLocation {
                path: self.path.clone(),
                position,
            },
            problem: Problem::Duplicate {
                kind,
                name: name.to_string(),
            },
        }
    }

    /// An [`FaunaError::Invalid`] at the first use of `name`.
    pub fn invalid(&self, name: &str, problem: Problem) -> FaunaError {
        FaunaError::Invalid {
            location: self.locate(name),
            problem,
        }
    }
}

/// All part files of one animal, parsed but not yet checked against each
/// other (that is [`crate::anatomy::Anatomy::build`]).
#[derive(Clone, Debug, PartialEq)]
pub struct AnimalParts {
    /// The spec file.
    pub spec: Part<SpecFile>,
    /// The segment tree.
    pub tree: Part<TreeFile>,
    /// Rest joint geometry.
    pub geometry: Part<GeometryFile>,
    /// Bones, if the spec names a bones file.
    pub bones: Option<Part<BonesFile>>,
    /// Muscles, if the spec names a muscles file.
    pub muscles: Option<Part<MusclesFile>>,
    /// Stuffing, if the spec names a stuffing file.
    pub stuffing: Option<Part<StuffingFile>>,
    /// Skin parameters, if the spec names a skin file.
    pub skin: Option<Part<SkinFile>>,
    /// Keyframe clips.
    pub clips: Vec<Part<crate::animation::ClipFile>>,
    /// The baked skin the skin file names, as `(path, bytes)`, if it exists.
    /// A missing baked file is not an error: the skin is grown instead.
    pub baked_skin: Option<(String, Vec<u8>)>,
}

impl AnimalParts {
    /// Reads a spec file and the part files it names from disk.
    pub fn load(spec_path: impl AsRef<Path>) -> Result<Self> {
        let spec_path = spec_path.as_ref().to_string_lossy().into_owned();
        Self::read_with(&spec_path, |p| std::fs::read(p).map_err(|e| e.to_string()))
    }

    /// Reads a spec file and its part files with `read`, which maps a path to
    /// the file's bytes or an error message.
    pub fn read_with(
        spec_path: &str,
        mut read: impl FnMut(&str) -> std::result::Result<Vec<u8>, String>,
    ) -> Result<Self> {
        let mut get = |path: &str| {
            read(path).map_err(|message| FaunaError::Io {
                path: path.to_string(),
                message,
            })
        };
        let spec = Part::parse(spec_path, text(spec_path, get(spec_path)?)?)?;
        let mut files = Vec::new();
        for path in Self::part_paths(&spec) {
            let bytes = get(&path)?;
            files.push((path, bytes));
        }
        let mut parts = Self::assemble(spec, files)?;
        if let Some(path) = parts.baked_skin_path() {
            parts.baked_skin = get(&path).ok().map(|bytes| (path, bytes));
        }
        Ok(parts)
    }

    /// The paths of the part files `spec` names (resolved against it), in
    /// the order [`AnimalParts::assemble`] expects them.
    pub fn part_paths(spec: &Part<SpecFile>) -> Vec<String> {
        let s = &spec.value;
        [Some(&s.tree), Some(&s.geometry)]
            .into_iter()
            .chain([&s.bones, &s.muscles, &s.stuffing, &s.skin].map(Option::as_ref))
            .flatten()
            .chain(&s.clips)
            .map(|rel| resolve(&spec.path, rel))
            .collect()
    }

    /// Parses the part files read for `spec` (as `(path, bytes)`, in the
    /// order of [`AnimalParts::part_paths`]).
    pub fn assemble(spec: Part<SpecFile>, files: Vec<(String, Vec<u8>)>) -> Result<Self> {
        let mut files = files.into_iter();
        let mut next = || -> Result<(String, String)> {
            let (path, bytes) = files.next().ok_or_else(|| FaunaError::Io {
                path: spec.path.clone(),
                message: "a part file was not read".into(),
            })?;
            let t = text(&path, bytes)?;
            Ok((path, t))
        };
        let s = spec.value.clone();
        let (p, t) = next()?;
        let tree = Part::parse(p, t)?;
        let (p, t) = next()?;
        let geometry = Part::parse(p, t)?;
        let bones = s
            .bones
            .as_ref()
            .map(|_| next().and_then(|(p, t)| Part::parse(p, t)))
            .transpose()?;
        let muscles = s
            .muscles
            .as_ref()
            .map(|_| next().and_then(|(p, t)| Part::parse(p, t)))
            .transpose()?;
        let stuffing = s
            .stuffing
            .as_ref()
            .map(|_| next().and_then(|(p, t)| Part::parse(p, t)))
            .transpose()?;
        let skin = s
            .skin
            .as_ref()
            .map(|_| next().and_then(|(p, t)| Part::parse(p, t)))
            .transpose()?;
        let clips = s
            .clips
            .iter()
            .map(|_| next().and_then(|(p, t)| Part::parse(p, t)))
            .collect::<Result<_>>()?;
        Ok(Self {
            spec,
            tree,
            geometry,
            bones,
            muscles,
            stuffing,
            skin,
            clips,
            baked_skin: None,
        })
    }

    /// The baked skin file the skin file names, resolved.
    pub fn baked_skin_path(&self) -> Option<String> {
        let skin = self.skin.as_ref()?;
        Some(resolve(&skin.path, skin.value.baked.as_deref()?))
    }
}

fn text(path: &str, bytes: Vec<u8>) -> Result<String> {
    String::from_utf8(bytes).map_err(|e| FaunaError::Io {
        path: path.to_string(),
        message: format!("not UTF-8 text ({e})"),
    })
}

/// The path of `relative` (as written in the file at `spec_path`), joined to
/// that file's folder with `.` and `..` folded away.
pub fn resolve(spec_path: &str, relative: &str) -> String {
    let base = Path::new(spec_path).parent().unwrap_or(Path::new(""));
    let mut out = PathBuf::new();
    for c in base.join(relative).components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                if matches!(out.components().next_back(), Some(Component::Normal(_))) {
                    out.pop();
                } else {
                    out.push("..");
                }
            }
            other => out.push(other.as_os_str()),
        }
    }
    out.to_string_lossy().replace('\\', "/")
}
