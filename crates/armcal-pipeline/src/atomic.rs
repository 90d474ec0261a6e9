//! Outputs written atomically: each file goes to a temporary file in its own folder, is flushed to
//! disk (fsync) and renamed over the old one, so a reader sees the old file or the new one, never
//! half of one. A [`Staged`] set writes every temporary file first and renames only when all of
//! them are written: a failure before the renames leaves every earlier output as it was.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{PipelineError, io_err};

static NEXT: AtomicU64 = AtomicU64::new(0);

/// Files written but not yet put in place; dropped without [`Staged::commit`], the temporary files
/// are removed and the old files stay.
#[derive(Debug, Default)]
pub struct Staged {
    files: Vec<(PathBuf, PathBuf)>,
}

fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.tmp-{}-{n}", std::process::id()))
}

impl Staged {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// Writes `bytes` to a temporary file beside `path` and flushes it to disk. A `path` that is a
    /// folder is refused here, before anything is renamed.
    pub fn add(&mut self, path: &Path, bytes: &[u8]) -> Result<(), PipelineError> {
        if path.is_dir() {
            return Err(PipelineError::Io {
                path: path.to_path_buf(),
                source: std::io::Error::new(
                    std::io::ErrorKind::IsADirectory,
                    "is a folder, not a file that can be replaced",
                ),
            });
        }
        let tmp = temp_path(path);
        let written = (|| {
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(bytes)?;
            f.sync_all()
        })();
        if let Err(e) = written {
            std::fs::remove_file(&tmp).ok();
            return Err(io_err(path)(e));
        }
        self.files.push((tmp, path.to_path_buf()));
        Ok(())
    }

    /// Renames every temporary file over its destination, in the order added, and flushes the folders.
    pub fn commit(mut self) -> Result<(), PipelineError> {
        let files = std::mem::take(&mut self.files);
        let mut rest = files.iter();
        while let Some((tmp, path)) = rest.next() {
            if let Err(e) = std::fs::rename(tmp, path) {
                for (t, _) in rest {
                    std::fs::remove_file(t).ok();
                }
                std::fs::remove_file(tmp).ok();
                return Err(io_err(path)(e));
            }
        }
        for (_, path) in &files {
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                // A folder's entry reaches the disk with an fsync of the folder (best effort: some
                // file systems refuse to open a folder for it).
                if let Ok(d) = std::fs::File::open(dir) {
                    d.sync_all().ok();
                }
            }
        }
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        for (tmp, _) in &self.files {
            std::fs::remove_file(tmp).ok();
        }
    }
}

/// Writes one file atomically (temporary file, fsync, rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), PipelineError> {
    let mut s = Staged::new();
    s.add(path, bytes)?;
    s.commit()
}

/// Writes `bytes` to `path` atomically, first copying an existing file at `path` to the first free
/// `<name>.bak`, `<name>.bak.2`, … beside it (nothing already there is lost); returns the backup
/// made, if any. An existing file with the same content is left as it is, without a backup.
pub fn write_keeping_backup(path: &Path, bytes: &[u8]) -> Result<Option<PathBuf>, PipelineError> {
    let backup = match std::fs::read(path) {
        Ok(old) if old == bytes => return Ok(None),
        Ok(_) => {
            let name = path
                .file_name()
                .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
            let mut n = 1;
            let free = loop {
                let candidate = if n == 1 {
                    path.with_file_name(format!("{name}.bak"))
                } else {
                    path.with_file_name(format!("{name}.bak.{n}"))
                };
                if !candidate.exists() {
                    break candidate;
                }
                n += 1;
            };
            std::fs::copy(path, &free).map_err(io_err(&free))?;
            Some(free)
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => {
            return Err(PipelineError::Io {
                path: path.to_path_buf(),
                source: e,
            });
        }
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    }
    write_atomic(path, bytes)?;
    Ok(backup)
}

/// Writes a simulated bench's setup files ([`armcal_sim::Bench::setup_files`]) into `dir` (made if
/// missing), all new or all old.
pub fn write_bench_setup(bench: &armcal_sim::Bench, dir: &Path) -> Result<(), PipelineError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let mut staged = Staged::new();
    for (name, text) in bench.setup_files()? {
        staged.add(&dir.join(name), text.as_bytes())?;
    }
    staged.commit()
}

/// Writes `image` as a PNG at `path`, atomically.
pub fn write_png(path: &Path, image: &image::RgbImage) -> Result<(), PipelineError> {
    let mut bytes = std::io::Cursor::new(Vec::new());
    image
        .write_to(&mut bytes, image::ImageFormat::Png)
        .map_err(|e| PipelineError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(e),
        })?;
    write_atomic(path, bytes.get_ref())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn a_set_that_fails_before_the_renames_leaves_every_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a.txt");
        let b = dir.path().join("b.txt");
        std::fs::write(&a, "old a").unwrap();
        std::fs::create_dir(&b).unwrap();
        let mut s = Staged::new();
        s.add(&a, b"new a").unwrap();
        assert!(s.add(&b, b"new b").is_err());
        drop(s);
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "old a");
        // No temporary file is left behind.
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 2);
    }

    #[test]
    fn a_committed_set_replaces_every_file() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a.txt");
        std::fs::write(&a, "old").unwrap();
        let mut s = Staged::new();
        s.add(&a, b"new").unwrap();
        s.add(&dir.path().join("b.txt"), b"b").unwrap();
        s.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "new");
        assert_eq!(
            std::fs::read_to_string(dir.path().join("b.txt")).unwrap(),
            "b"
        );
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    }

    #[test]
    fn writing_over_a_file_keeps_every_earlier_version_as_a_backup() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("sub").join("arm.json");
        assert_eq!(write_keeping_backup(&a, b"one").unwrap(), None);
        let b1 = write_keeping_backup(&a, b"two").unwrap().unwrap();
        assert_eq!(b1, a.with_file_name("arm.json.bak"));
        assert_eq!(write_keeping_backup(&a, b"two").unwrap(), None);
        let b2 = write_keeping_backup(&a, b"three").unwrap().unwrap();
        assert_eq!(b2, a.with_file_name("arm.json.bak.2"));
        let read = |p: &Path| std::fs::read_to_string(p).unwrap();
        assert_eq!(
            (read(&a), read(&b1), read(&b2)),
            ("three".into(), "one".into(), "two".into())
        );
    }
}
