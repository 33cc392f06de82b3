//! Writing part files without ever leaving a truncated one behind (the
//! model → file conversion is [`super::convert::save`]).

use std::io::Write;
use std::path::Path;

/// Writes `contents` to `path` atomically: into a temporary file beside it,
/// flushed to disk, then renamed over the target. A reader (or a crash, or
/// a failed write) sees the old file or the new one, never a part. The
/// previous version is kept as `<path>.bak`.
///
/// # Errors
///
/// The I/O error of the stage that failed; the target then still holds
/// its previous contents (the temporary file is removed).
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
///
/// # Errors
///
/// As [`write_atomic`], or the hook's error.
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
