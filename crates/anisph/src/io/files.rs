//! Writing files so that a run's outputs appear complete, together, or not at all.
//!
//! Every file is written to a temporary name beside it (`.name.tmp-PID`), handed to the
//! operating system and renamed: whatever stops the run (an error, a full disk, a signal, a
//! crash), a file is complete or absent. (It is not forced to the disk with `fsync`: a power
//! cut just after a run may lose what the OS had not yet written.) [`OutputSet`] does that for
//! several files: all are written first, then renamed one after the other; if any write fails,
//! or the set is dropped uncommitted, its temporaries are removed and none of its files
//! replaces an old one. Temporaries being written are listed process-wide, so that a handler
//! for SIGINT/SIGTERM can remove them ([`remove_pending_outputs`]; the CLI installs one).

use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Temporaries written but not yet renamed, by every writer of the process.
static PENDING: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn pending() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    PENDING.lock().unwrap_or_else(|e| e.into_inner())
}

fn forget(tmp: &Path) {
    pending().retain(|p| p != tmp);
}

/// Removes every temporary output not yet renamed (for a signal handler: the run stops, and
/// no `.x.tmp-PID` file stays behind). Returns how many were removed.
pub fn remove_pending_outputs() -> usize {
    let mut list = pending();
    let n = list.len();
    for p in list.drain(..) {
        let _ = std::fs::remove_file(p);
    }
    n
}

/// The temporary beside `path`.
fn temporary(path: &Path) -> Result<PathBuf> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path.file_name().ok_or_else(|| {
        let cause = std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file name");
        Error::io(path, cause)
    })?;
    Ok(dir.join(format!(
        ".{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    )))
}

/// Writes the temporary of `path` with `write`; listed in [`PENDING`] until
/// renamed or removed.
fn write_temporary(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<PathBuf> {
    let tmp = temporary(path)?;
    pending().push(tmp.clone());
    let result = (|| {
        let f = std::fs::File::create(&tmp)?;
        let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
        write(&mut w)?;
        // handed to the OS (not `fsync`ed: that would double the time of a large output, and
        // guards only against a power cut, not against the failures of the run itself)
        w.into_inner().map_err(|e| e.into_error())?;
        Ok(())
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        forget(&tmp);
        return Err(Error::io(path, e));
    }
    Ok(tmp)
}

/// Writes `contents` to `path` atomically: to a temporary file beside it, then renamed, so a
/// failed write never leaves a half-written file.
///
/// # Errors
/// [`Error::Io`] naming the path.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<()> {
    write_atomic_with(path, |w| w.write_all(contents))
}

/// As [`write_atomic`], streaming: `write` fills a buffered writer on the temporary file.
///
/// # Errors
/// [`Error::Io`] naming the path.
pub fn write_atomic_with(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    let mut set = OutputSet::new();
    set.write_with(path, write)?;
    set.commit().map(|_| ())
}

/// Files that appear together or not at all: [`OutputSet::write_with`] stages each one,
/// [`OutputSet::commit`] renames them all; dropped without a commit (an error on the way), the
/// staged temporaries are removed.
#[derive(Debug, Default)]
pub struct OutputSet {
    /// (temporary, final path), in the order written.
    staged: Vec<(PathBuf, PathBuf)>,
}

impl OutputSet {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// Stages `path` with `contents`.
    ///
    /// # Errors
    /// [`Error::Io`] naming the path (the set's other temporaries stay staged until it is
    /// dropped).
    pub fn write(&mut self, path: &Path, contents: &[u8]) -> Result<()> {
        self.write_with(path, |w| w.write_all(contents))
    }

    /// Stages `path`, streaming its contents through `write`.
    ///
    /// # Errors
    /// As [`OutputSet::write`].
    pub fn write_with(
        &mut self,
        path: &Path,
        write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
    ) -> Result<()> {
        let tmp = write_temporary(path, write)?;
        self.staged.push((tmp, path.to_path_buf()));
        Ok(())
    }

    /// Renames every staged file to its final name; returns the final paths.
    ///
    /// # Errors
    /// [`Error::Io`] if a final name is a folder (then nothing is renamed), or for a rename
    /// that fails; the files not yet renamed are removed.
    pub fn commit(mut self) -> Result<Vec<PathBuf>> {
        // a rename onto a folder fails: find that before renaming any (the temporaries were
        // written in the same folders, so the other renames do not fail for lack of room or
        // rights)
        if let Some((_, path)) = self.staged.iter().find(|(_, p)| p.is_dir()) {
            let cause = std::io::Error::new(std::io::ErrorKind::IsADirectory, "is a folder");
            return Err(Error::io(path, cause));
        }
        let staged = std::mem::take(&mut self.staged);
        let mut done = Vec::with_capacity(staged.len());
        let mut rest = staged.into_iter();
        for (tmp, path) in rest.by_ref() {
            let renamed = std::fs::rename(&tmp, &path);
            forget(&tmp);
            if let Err(e) = renamed {
                let _ = std::fs::remove_file(&tmp);
                self.staged = rest.collect();
                return Err(Error::io(&path, e));
            }
            done.push(path);
        }
        Ok(done)
    }
}

impl Drop for OutputSet {
    fn drop(&mut self) {
        for (tmp, _) in self.staged.drain(..) {
            let _ = std::fs::remove_file(&tmp);
            forget(&tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_set_appears_together_or_not_at_all() {
        let dir = std::env::temp_dir().join(format!("anisph-set-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (a, b) = (dir.join("a.txt"), dir.join("b.txt"));
        std::fs::write(&a, "old").unwrap();
        // b's name is taken by a folder: the set fails, and a keeps its old contents
        std::fs::create_dir_all(&b).unwrap();
        let mut set = OutputSet::new();
        set.write(&a, b"new").unwrap();
        let failed = set.write(&b, b"new").is_err() || set.commit().is_err();
        assert!(failed);
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "old");
        let left: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
            .collect();
        assert!(left.is_empty(), "{left:?}");
        assert!(!pending().iter().any(|p| p.starts_with(&dir)));
        std::fs::remove_dir_all(&b).unwrap();
        let mut set = OutputSet::new();
        set.write(&a, b"new").unwrap();
        set.write(&b, b"new").unwrap();
        assert_eq!(set.commit().unwrap(), vec![a.clone(), b.clone()]);
        assert_eq!(std::fs::read_to_string(&b).unwrap(), "new");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
