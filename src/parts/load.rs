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
    /// The parsed content (merged with its bases, if it has any).
    pub value: T,
    /// The files this one inherits from, nearest first, as `(path, text)`.
    pub bases: Vec<(String, String)>,
    /// Names of entries that came from a base file rather than this one.
    pub inherited: Vec<String>,
}

/// Marks, in [`Part::inherited`], that the `defaults` came from a base.
pub const INHERITED_DEFAULTS: &str = "\u{0}defaults";

impl<T: for<'de> Deserialize<'de>> Part<T> {
    /// Parses `text`, read from `path`.
    ///
    /// # Errors
    ///
    /// [`FaunaError::Syntax`], located: text that does not parse as `T`.
    pub fn parse(path: impl Into<String>, text: impl Into<String>) -> Result<Self> {
        let (path, text) = (path.into(), text.into());
        let value = parse(&path, &text)?;
        Ok(Self {
            path,
            text,
            value,
            bases: Vec::new(),
            inherited: Vec::new(),
        })
    }
}

impl<T> Part<T> {
    /// The location of the first use of the quoted name `name`: in this
    /// file, or else in the nearest base file that uses it.
    pub fn locate(&self, name: &str) -> SourceLocation {
        let needle = format!("\"{name}\"");
        std::iter::once((&self.path, &self.text))
            .chain(self.bases.iter().map(|(p, t)| (p, t)))
            .find(|(_, t)| t.contains(&needle))
            .map_or_else(
                || SourceLocation::file(&self.path),
                |(p, t)| SourceLocation::find(p, t, &needle),
            )
    }

    /// Whether the entry called `name` came from a base file.
    pub fn is_inherited(&self, name: &str) -> bool {
        self.inherited.iter().any(|n| n == name)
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
/// other (that is `Anatomy::try_from(&parts)`, in [`super::convert`]).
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
    pub clips: Vec<Part<crate::parts::clip::ClipFile>>,
    /// The baked skin the skin file names, as `(path, bytes)`, if it exists.
    /// A missing baked file is not an error: the skin is grown instead.
    pub baked_skin: Option<(String, Vec<u8>)>,
    /// The model the skin file's `fit:` names, as `(path, bytes)`: read
    /// with the parts (a missing one is an error), taken and turned into
    /// [`AnimalParts::fit_target`] by `gltf::read_fit_target` (parts sit
    /// below the glTF reader).
    pub fit_model: Option<(String, Vec<u8>)>,
    /// The surface of that model (animal frame, metres) the grown skin is
    /// fitted onto; `None` until read, and without the `gltf` feature
    /// (the skin then grows unfitted, with a warning).
    pub fit_target: Option<crate::skin::TriMesh>,
}

/// Where part files come from: the disk, memory, or Bevy's asset sources.
pub trait PartSource {
    /// The bytes of the file at `path`, or what went wrong.
    fn read(
        &mut self,
        path: &str,
    ) -> impl std::future::Future<Output = std::result::Result<Vec<u8>, String>> + Send;
}

/// A [`PartSource`] from a function.
pub struct FnSource<F>(pub F);

impl<F: FnMut(&str) -> std::result::Result<Vec<u8>, String> + Send> PartSource for FnSource<F> {
    fn read(
        &mut self,
        path: &str,
    ) -> impl std::future::Future<Output = std::result::Result<Vec<u8>, String>> + Send {
        std::future::ready((self.0)(path))
    }
}

/// Part files that can inherit from a base file (`base: "../cat/cat.bones.ron"`):
/// the base's entries, less those named in `remove`, with this file's
/// entries replacing same-named ones or added after them.
///
/// Files declared with `inheriting_file!` get the `base` and `remove`
/// fields and this trait's methods; the others (skin, clip) keep the
/// defaults: no base, nothing to merge.
pub trait Inherit: Sized + for<'de> Deserialize<'de> {
    /// The base file, relative to this one.
    fn base(&self) -> Option<&str> {
        None
    }
    /// Merges `base` under `self`; returns the merged value and the names of
    /// the entries taken from the base.
    fn merge(self, base: Self) -> (Self, Vec<String>) {
        let _ = base;
        (self, Vec::new())
    }
}

/// How deep a chain of base files may be.
pub const MAX_BASE_DEPTH: usize = 8;

async fn read_text<S: PartSource>(src: &mut S, path: &str) -> Result<String> {
    let bytes = src.read(path).await.map_err(|message| FaunaError::Io {
        path: path.to_string(),
        message,
    })?;
    text(path, bytes)
}

/// Reads the part file at `path` and its chain of base files, merged.
pub async fn read_part<T: Inherit, S: PartSource>(src: &mut S, path: String) -> Result<Part<T>> {
    let t = read_text(src, &path).await?;
    let part: Part<T> = Part::parse(path, t)?;
    let mut chain: Vec<(String, String, T)> = Vec::new();
    let mut next = part.value.base().map(|b| resolve(&part.path, b));
    while let Some(p) = next {
        if chain.len() >= MAX_BASE_DEPTH || p == part.path || chain.iter().any(|(q, ..)| *q == p) {
            return Err(FaunaError::Invalid {
                location: SourceLocation::file(&part.path),
                problem: Problem::BaseChain {
                    at: p,
                    max: MAX_BASE_DEPTH,
                },
            });
        }
        let t = read_text(src, &p)
            .await
            .map_err(|e| named_at(e, &part.path, &part.text, part.value.base().unwrap_or("")))?;
        let v: T = parse(&p, &t)?;
        next = v.base().map(|b| resolve(&p, b));
        chain.push((p, t, v));
    }
    let mut merged: Option<T> = None;
    let mut bases = Vec::with_capacity(chain.len());
    for (p, t, v) in chain.into_iter().rev() {
        merged = Some(match merged {
            None => v,
            Some(base) => v.merge(base).0,
        });
        bases.insert(0, (p, t));
    }
    let Part {
        path, text, value, ..
    } = part;
    let (value, inherited) = match merged {
        Some(base) => value.merge(base),
        None => (value, Vec::new()),
    };
    Ok(Part {
        path,
        text,
        value,
        bases,
        inherited,
    })
}

async fn optional<T: Inherit, S: PartSource>(
    src: &mut S,
    spec: &Part<SpecFile>,
    rel: &Option<String>,
) -> Result<Option<Part<T>>> {
    match rel {
        Some(rel) => Ok(Some(child(src, spec, rel).await?)),
        None => Ok(None),
    }
}

/// The part file `rel` names in the spec; a file that cannot be read is
/// reported with the place in the spec that names it.
async fn child<T: Inherit, S: PartSource>(
    src: &mut S,
    spec: &Part<SpecFile>,
    rel: &str,
) -> Result<Part<T>> {
    read_part(src, resolve(&spec.path, rel))
        .await
        .map_err(|e| named_at(e, &spec.path, &spec.text, rel))
}

/// Adds to a read error on a file the place (`path:line:col`) that names it.
fn named_at(e: FaunaError, path: &str, text: &str, rel: &str) -> FaunaError {
    match e {
        FaunaError::Io {
            path: missing,
            message,
        } => {
            let at = SourceLocation::find(path, text, &format!("\"{rel}\""));
            FaunaError::Io {
                path: missing,
                message: format!("{message} (named at {at})"),
            }
        }
        e => e,
    }
}

impl AnimalParts {
    /// Reads a spec file and the part files it names from disk.
    ///
    /// # Errors
    /// [`FaunaError`]: a file that cannot be
    /// read, or that does not parse or is invalid, located as
    /// `file:line:col: problem`.
    ///
    /// # Example
    /// ```no_run
    /// # use bevy_fauna::prelude::*;
    /// let parts = AnimalParts::load("assets/animals/two_armed/two_armed.animal.ron")?;
    /// let anatomy = Anatomy::try_from(&parts)?;
    /// assert!(anatomy.tree.find("l_lower_arm").is_some());
    /// # Ok::<(), FaunaError>(())
    /// ```
    pub fn load(spec_path: impl AsRef<Path>) -> Result<Self> {
        let spec_path = spec_path.as_ref().to_string_lossy().into_owned();
        Self::read_with(&spec_path, |p| std::fs::read(p).map_err(|e| e.to_string()))
    }

    /// Reads a spec file and its part files with `read`, which maps a path to
    /// the file's bytes or an error message.
    ///
    /// # Errors
    ///
    /// As [`AnimalParts::load`]; an error from `read` names the file.
    pub fn read_with(
        spec_path: &str,
        read: impl FnMut(&str) -> std::result::Result<Vec<u8>, String> + Send,
    ) -> Result<Self> {
        bevy::tasks::block_on(Self::read(spec_path, &mut FnSource(read)))
    }

    /// Reads a spec file and its part files (and their bases) from `src`.
    pub async fn read<S: PartSource>(spec_path: &str, src: &mut S) -> Result<Self> {
        let t = read_text(src, spec_path).await?;
        let spec: Part<SpecFile> = Part::parse(spec_path, t)?;
        let tree = child(src, &spec, &spec.value.tree).await?;
        let geometry = child(src, &spec, &spec.value.geometry).await?;
        let bones = optional(src, &spec, &spec.value.bones).await?;
        let muscles = optional(src, &spec, &spec.value.muscles).await?;
        let stuffing = optional(src, &spec, &spec.value.stuffing).await?;
        let skin: Option<Part<SkinFile>> = optional(src, &spec, &spec.value.skin).await?;
        let mut clips = Vec::new();
        for rel in &spec.value.clips {
            clips.push(child(src, &spec, rel).await?);
        }
        let mut parts = Self {
            spec,
            tree,
            geometry,
            bones,
            muscles,
            stuffing,
            skin,
            clips,
            baked_skin: None,
            fit_model: None,
            fit_target: None,
        };
        if let Some(path) = parts.baked_skin_path() {
            parts.baked_skin = src.read(&path).await.ok().map(|bytes| (path, bytes));
        }
        if let Some(skin) = &parts.skin
            && let Some(fit) = &skin.value.fit
        {
            let path = resolve(&skin.path, &fit.model);
            let invalid = |problem: String| FaunaError::Invalid {
                location: SourceLocation::find(&skin.path, &skin.text, "fit:"),
                problem: Problem::Model {
                    path: path.clone(),
                    why: problem,
                },
            };
            if !(fit.scale.is_finite() && fit.scale > 0.0) {
                return Err(invalid(format!(
                    "scale must be positive, got {}",
                    fit.scale
                )));
            }
            let bytes = src.read(&path).await.map_err(&invalid)?;
            parts.fit_model = Some((path, bytes));
        }
        Ok(parts)
    }

    /// The baked skin file the skin file names, resolved.
    pub fn baked_skin_path(&self) -> Option<String> {
        let skin = self.skin.as_ref()?;
        Some(resolve(&skin.path, skin.value.baked.as_deref()?))
    }
}

fn text(path: &str, bytes: Vec<u8>) -> Result<String> {
    String::from_utf8(bytes).map_err(|e| {
        // Located at the first bad byte, counting lines of the valid part.
        let at = e.utf8_error().valid_up_to();
        let bytes = e.as_bytes();
        let valid = String::from_utf8_lossy(&bytes[..at]);
        let line = valid.matches('\n').count() + 1;
        let col = valid.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        FaunaError::Invalid {
            location: SourceLocation {
                path: path.to_string(),
                position: Some((line, col)),
            },
            problem: Problem::NotUtf8 { byte: bytes[at] },
        }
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
