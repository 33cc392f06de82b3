//! Writing part files without ever leaving a truncated one behind, and
//! turning a built anatomy back into explicit part-file entries.

use super::{
    Attachment, BoneEntry, BonesFile, Defaults, EllipsoidEntry, MuscleEntry, MuscleShape,
    MusclesFile, StuffingEntry, StuffingFile, V3,
};
use crate::anatomy::Anatomy;
use crate::ellipsoid::Ellipsoid;
use bevy::math::{EulerRot, Isometry3d, Quat, Vec3};
use std::io::Write;
use std::path::Path;

/// Writes `contents` to `path` atomically: into a temporary file beside it,
/// flushed to disk, then renamed over the target. A reader (or a crash, or
/// a failed write) sees the old file or the new one, never a part. The
/// previous version is kept as `<path>.bak`.
pub fn write_atomic(path: &Path, contents: &[u8]) -> std::io::Result<()> {
    write_atomic_with(path, contents, &mut |_| Ok(()))
}

/// A point in [`write_atomic`]'s sequence, for fault injection in tests.
#[doc(hidden)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SaveStage {
    /// The temporary file exists, empty.
    Created,
    /// This many bytes of the temporary file are written.
    Wrote(usize),
    /// The temporary file is complete and flushed.
    Synced,
    /// The backup of the old file is in place.
    BackedUp,
}

/// [`write_atomic`] with a hook called at every stage; an error from the
/// hook is treated as a failure of the write at that point.
#[doc(hidden)]
pub fn write_atomic_with(
    path: &Path,
    contents: &[u8],
    hook: &mut dyn FnMut(SaveStage) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let file_name = path
        .file_name()
        .ok_or_else(|| std::io::Error::other("no file name"))?
        .to_string_lossy()
        .into_owned();
    let tmp = path.with_file_name(format!(".{file_name}.tmp"));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        hook(SaveStage::Created)?;
        // In chunks, so a test can fail the write midway.
        let mut written = 0;
        for chunk in contents.chunks(64 * 1024) {
            f.write_all(chunk)?;
            written += chunk.len();
            hook(SaveStage::Wrote(written))?;
        }
        f.sync_all()?;
        hook(SaveStage::Synced)?;
        if path.exists() {
            backup(path, &path.with_file_name(format!("{file_name}.bak")))?;
            hook(SaveStage::BackedUp)?;
        }
        std::fs::rename(&tmp, path)?;
        // Make the rename itself durable (best effort: not every platform
        // can open a directory).
        if let Some(dir) = path.parent()
            && let Ok(d) = std::fs::File::open(if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            })
        {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Replaces `bak` with the current contents of `path`, itself atomically:
/// a hard link to the old file where the file system allows it (the rename
/// that follows leaves that inode to the backup alone), else a copy renamed
/// into place.
fn backup(path: &Path, bak: &Path) -> std::io::Result<()> {
    let staged = bak.with_extension("bak.tmp");
    let _ = std::fs::remove_file(&staged);
    if std::fs::hard_link(path, &staged).is_err() {
        std::fs::copy(path, &staged)?;
    }
    std::fs::rename(&staged, bak)
}

fn v(v: impl Into<Vec3>) -> V3 {
    let v = v.into();
    // Rounded to 0.1 µm: keeps saved files readable, far below any use.
    let r = |x: f32| (x as f64 * 1e7).round() as f32 / 1e7;
    (r(v.x), r(v.y), r(v.z))
}

fn degrees(q: Quat) -> V3 {
    let (x, y, z) = q.to_euler(EulerRot::XYZ);
    let r = |a: f32| ((a.to_degrees() as f64) * 1e4).round() as f32 / 1e4;
    (r(x), r(y), r(z))
}

fn entry(e: &Ellipsoid) -> EllipsoidEntry {
    EllipsoidEntry {
        center: v(e.frame.translation),
        axes: v(e.axes),
        rotate: degrees(e.frame.rotation),
    }
}

fn frame_parts(f: &Isometry3d) -> (V3, V3) {
    (v(f.translation), degrees(f.rotation))
}

impl Anatomy {
    /// The bones as a bones file with every bone listed explicitly
    /// (defaults baked in).
    pub fn bones_file(&self) -> BonesFile {
        BonesFile {
            base: None,
            remove: Vec::new(),
            defaults: Defaults::None,
            bones: self
                .bones
                .iter()
                .map(|b| {
                    let (at, rotate) = frame_parts(&b.frame);
                    BoneEntry {
                        name: b.name.clone(),
                        segment: self.tree.get(b.segment).name.clone(),
                        at,
                        rotate,
                        ellipsoids: b.ellipsoids.iter().map(entry).collect(),
                    }
                })
                .collect(),
        }
    }

    /// The muscles as a muscles file with every muscle listed explicitly.
    pub fn muscles_file(&self) -> MusclesFile {
        MusclesFile {
            base: None,
            remove: Vec::new(),
            defaults: Defaults::None,
            muscles: self
                .muscles
                .iter()
                .map(|m| MuscleEntry {
                    name: m.name.clone(),
                    origin: Attachment {
                        segment: self.tree.get(m.origin_segment).name.clone(),
                        point: v(m.origin),
                    },
                    insertion: Attachment {
                        segment: self.tree.get(m.insertion_segment).name.clone(),
                        point: v(m.insertion),
                    },
                    shape: MuscleShape {
                        proportions: (
                            m.shape.proportions[0],
                            m.shape.proportions[1],
                            m.shape.proportions[2],
                        ),
                        width: m.shape.width,
                        ratio: m.shape.ratio,
                    },
                })
                .collect(),
        }
    }

    /// The stuffing as a stuffing file.
    pub fn stuffing_file(&self) -> StuffingFile {
        StuffingFile {
            base: None,
            remove: Vec::new(),
            stuffings: self
                .stuffings
                .iter()
                .map(|s| {
                    let e = entry(&s.ellipsoid);
                    StuffingEntry {
                        name: s.name.clone(),
                        segment: self.tree.get(s.segment).name.clone(),
                        center: e.center,
                        axes: e.axes,
                        rotate: e.rotate,
                    }
                })
                .collect(),
        }
    }
}
