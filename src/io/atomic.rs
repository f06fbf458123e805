//! Writing a file so that a failure never leaves it half written: the bytes go to a temporary
//! file beside the target, which is flushed, synced and renamed over the target only once it is
//! complete (then the folder is synced, where the platform allows, so the rename is durable).
//! Saves and every export go through here.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Distinguishes the temporary files of writes running at once in one process.
static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// A file being written in place of `path`: [`AtomicFile::commit`] makes it `path`; dropping
/// it uncommitted removes the temporary file and leaves `path` as it was. An existing file
/// keeps its permissions.
pub struct AtomicFile {
    path: PathBuf,
    dir: PathBuf,
    tmp: PathBuf,
    file: Option<BufWriter<File>>,
}

impl AtomicFile {
    pub fn create(path: &Path) -> io::Result<AtomicFile> {
        let dir = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
        let tmp = dir.join(format!(".{name}.tmp-{}-{n}", std::process::id()));
        let file = File::create(&tmp)?;
        let mut atomic = AtomicFile {
            path: path.to_path_buf(),
            dir: dir.to_path_buf(),
            tmp,
            file: Some(BufWriter::with_capacity(1 << 20, file)),
        };
        if let Ok(meta) = std::fs::metadata(path) {
            atomic
                .writer()
                .get_ref()
                .set_permissions(meta.permissions())?;
        }
        Ok(atomic)
    }

    pub fn writer(&mut self) -> &mut BufWriter<File> {
        self.file.as_mut().expect("an uncommitted file is open")
    }

    pub fn commit(mut self) -> io::Result<()> {
        let file = self.file.take().expect("an uncommitted file is open");
        let result = (|| {
            let file = file.into_inner().map_err(|e| e.into_error())?;
            file.sync_all()?;
            drop(file);
            std::fs::rename(&self.tmp, &self.path)
        })();
        if result.is_err() {
            let _ = std::fs::remove_file(&self.tmp);
        }
        result?;
        // Not every platform can open a folder; the file is complete either way.
        if let Ok(d) = File::open(&self.dir) {
            let _ = d.sync_all();
        }
        Ok(())
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `bytes` as the whole of `path`, atomically.
pub fn write(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let mut file = AtomicFile::create(path)?;
    file.writer().write_all(bytes)?;
    file.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_uncommitted_file_leaves_nothing_behind_and_a_committed_one_replaces_the_old() {
        let dir = std::env::temp_dir().join(format!("tripaint-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("x.json");
        {
            let mut f = AtomicFile::create(&path).unwrap();
            f.writer().write_all(b"partial").unwrap();
            // Dropped without commit.
        }
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        write(&path, b"first").unwrap();
        let mut f = AtomicFile::create(&path).unwrap();
        f.writer().write_all(b"whole").unwrap();
        assert_eq!(
            std::fs::read(&path).unwrap(),
            b"first",
            "not before the commit"
        );
        f.commit().unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"whole");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        std::fs::remove_dir_all(&dir).ok();
    }
}
