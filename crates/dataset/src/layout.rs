//! The dataset folder on disk and the atomic life cycle of a scene folder.
//!
//! ```text
//! DATASET/
//!   scenes/<scene-id>/COMPLETE     written last inside the partial folder, before the rename
//!   scenes/.partial-<scene-id>/    a scene being written (one writer: the shard that owns it)
//! ```

use std::path::{Path, PathBuf};

use crate::{io_err, DatasetError};

/// Name of the completion marker inside a finished scene folder.
pub const COMPLETE_MARKER: &str = "COMPLETE";

/// Paths of one dataset folder.
#[derive(Debug, Clone)]
pub struct DatasetLayout {
    /// The dataset's root folder.
    pub root: PathBuf,
}

impl DatasetLayout {
    /// A dataset rooted at `root` (created on first write).
    pub fn new(root: impl Into<PathBuf>) -> Self {
        DatasetLayout { root: root.into() }
    }

    /// `scenes/`.
    pub fn scenes_dir(&self) -> PathBuf {
        self.root.join("scenes")
    }

    /// The final folder of scene `id`.
    pub fn scene_dir(&self, id: &str) -> PathBuf {
        self.scenes_dir().join(id)
    }

    fn partial_dir(&self, id: &str) -> PathBuf {
        self.scenes_dir().join(format!(".partial-{id}"))
    }

    /// Whether scene `id` is complete on disk.
    pub fn is_complete(&self, id: &str) -> bool {
        self.scene_dir(id).join(COMPLETE_MARKER).is_file()
    }

    /// Creates the dataset and scenes folders, checking that they are writable.
    pub fn prepare(&self) -> Result<(), DatasetError> {
        let dir = self.scenes_dir();
        std::fs::create_dir_all(&dir).map_err(|e| io_err(&dir, e))?;
        let probe = dir.join(format!(".write-test-{}", writer_tag()));
        std::fs::write(&probe, b"")
            .map_err(|e| io_err(&self.root, format!("not writable: {e}")))?;
        std::fs::remove_file(&probe).map_err(|e| io_err(&probe, e))
    }

    /// Claims scene `id` for this process: an exclusive advisory lock on `.locks/<id>.lock`
    /// that the kernel releases when the process ends in any way (SIGKILL, a cancelled job).
    /// `None` means another live process is working on the scene, so its partial folder must
    /// be left alone: two runs over one folder (a resubmitted array task while the original
    /// still runs, a retried pod whose first attempt lingers) never clobber each other. On a
    /// filesystem without locks the claim is granted unchecked, as before locks existed.
    pub fn lock_scene(&self, id: &str) -> Result<Option<SceneLock>, DatasetError> {
        let dir = self.root.join(".locks");
        std::fs::create_dir_all(&dir).map_err(|e| io_err(&dir, e))?;
        let path = dir.join(format!("{id}.lock"));
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(|e| io_err(&path, e))?;
        match file.try_lock() {
            Ok(()) => Ok(Some(SceneLock { _file: file })),
            Err(std::fs::TryLockError::WouldBlock) => Ok(None),
            Err(std::fs::TryLockError::Error(_)) => Ok(Some(SceneLock { _file: file })),
        }
    }

    /// Starts (or restarts) scene `id`: a fresh, empty partial folder. Leftovers of an
    /// interrupted attempt are removed; call it only while holding the scene's lock.
    pub fn begin_scene(&self, id: &str) -> Result<PathBuf, DatasetError> {
        let p = self.partial_dir(id);
        if p.exists() {
            std::fs::remove_dir_all(&p).map_err(|e| io_err(&p, e))?;
        }
        std::fs::create_dir_all(&p).map_err(|e| io_err(&p, e))?;
        Ok(p)
    }

    /// Completes scene `id`: writes the marker into the partial folder and renames it into
    /// place in one step, so readers see either nothing or the whole scene.
    pub fn commit_scene(&self, id: &str) -> Result<PathBuf, DatasetError> {
        let p = self.partial_dir(id);
        let marker = p.join(COMPLETE_MARKER);
        std::fs::write(&marker, format!("{id}\n")).map_err(|e| io_err(&marker, e))?;
        sync_dir(&p);
        let fin = self.scene_dir(id);
        if fin.exists() {
            // An incomplete folder of that name cannot come from us (we rename only complete
            // ones); clear it so the rename can land.
            std::fs::remove_dir_all(&fin).map_err(|e| io_err(&fin, e))?;
        }
        std::fs::rename(&p, &fin).map_err(|e| io_err(&fin, e))?;
        sync_dir(&self.scenes_dir());
        Ok(fin)
    }

    /// Removes the partial folder of a failed scene (best effort: a full disk may refuse).
    pub fn abandon_scene(&self, id: &str) {
        let _ = std::fs::remove_dir_all(self.partial_dir(id));
    }
}

/// A claim on one scene ([`DatasetLayout::lock_scene`]), released when dropped.
#[derive(Debug)]
pub struct SceneLock {
    _file: std::fs::File,
}

/// Flushes a folder's entries so a completed rename survives a crash (best effort: not every
/// filesystem supports it).
fn sync_dir(dir: &Path) {
    if let Ok(f) = std::fs::File::open(dir) {
        let _ = f.sync_all();
    }
}

/// A name part unique to this write among every process on every node sharing the dataset:
/// array tasks on different nodes of a cluster may have the same process id.
fn writer_tag() -> String {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_default();
    let host: String = host
        .trim()
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || *c == '-')
        .collect();
    format!(
        "{host}-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    )
}

/// Writes `bytes` to `path` through a temporary file and a rename, so the file is never seen
/// half written.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DatasetError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", writer_tag()));
    if let Err(e) = std::fs::write(&tmp, bytes) {
        let _ = std::fs::remove_file(&tmp);
        return Err(io_err(path, e));
    }
    std::fs::rename(&tmp, path).map_err(|e| io_err(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scene_appears_only_when_committed() {
        let d = tempfile::tempdir().unwrap();
        let l = DatasetLayout::new(d.path().join("ds"));
        l.prepare().unwrap();
        let p = l.begin_scene("s0").unwrap();
        std::fs::write(p.join("a.txt"), "x").unwrap();
        assert!(!l.is_complete("s0") && !l.scene_dir("s0").exists());
        // A restart throws the partial work away.
        let p = l.begin_scene("s0").unwrap();
        assert!(!p.join("a.txt").exists());
        std::fs::write(p.join("b.txt"), "y").unwrap();
        let fin = l.commit_scene("s0").unwrap();
        assert!(l.is_complete("s0"));
        assert_eq!(std::fs::read_to_string(fin.join("b.txt")).unwrap(), "y");
        assert!(!p.exists());
    }

    #[test]
    fn unwritable_root_is_reported_with_its_path() {
        let d = tempfile::tempdir().unwrap();
        let file = d.path().join("plain-file");
        std::fs::write(&file, "").unwrap();
        let e = DatasetLayout::new(file.join("ds"))
            .prepare()
            .unwrap_err()
            .to_string();
        assert!(e.contains("plain-file"), "{e}");
    }
}
