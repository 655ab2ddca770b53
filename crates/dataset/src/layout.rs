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
        // Unique among every process on every node: two shards' probes must never collide.
        let probe = ballast_core::files::temp_for(&dir.join("write-test"));
        std::fs::write(&probe, b"")
            .map_err(|e| io_err(&self.root, format!("not writable: {e}")))?;
        std::fs::remove_file(&probe).map_err(|e| io_err(&probe, e))?;
        self.remove_stale_temps();
        Ok(())
    }

    /// Removes the temporary files that writers killed on this machine left where
    /// whole-dataset files are written: the root, `coco/` and the report's figures. (Scene
    /// files are written in partial folders, which [`DatasetLayout::begin_scene`] clears.)
    pub fn remove_stale_temps(&self) {
        for d in ["", "coco", "report_files"] {
            ballast_core::files::remove_stale_temps(&self.root.join(d));
        }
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
        // The marker says every file is whole: their data must reach the disk before it
        // does, or a node losing power after the rename leaves a "complete" scene of empty
        // or cut files that a resume skips.
        sync_tree(&p)?;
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

/// Flushes every file under `dir` (and the folders' entries) to the disk. A failure to write
/// back is an error, since the data may be lost; a filesystem that cannot sync at all is
/// taken as it is.
fn sync_tree(dir: &Path) -> Result<(), DatasetError> {
    let entries = std::fs::read_dir(dir).map_err(|e| io_err(dir, e))?;
    for entry in entries {
        let entry = entry.map_err(|e| io_err(dir, e))?;
        let path = entry.path();
        let kind = entry.file_type().map_err(|e| io_err(&path, e))?;
        if kind.is_dir() {
            sync_tree(&path)?;
        } else if kind.is_file() {
            let synced = std::fs::File::open(&path).and_then(|f| f.sync_all());
            match synced {
                Err(e)
                    if !matches!(
                        e.kind(),
                        std::io::ErrorKind::Unsupported | std::io::ErrorKind::InvalidInput
                    ) =>
                {
                    return Err(io_err(&path, format!("could not flush to disk: {e}")));
                }
                _ => {}
            }
        }
    }
    sync_dir(dir);
    Ok(())
}

/// Flushes a folder's entries so a completed rename survives a crash (best effort: not every
/// filesystem supports it).
fn sync_dir(dir: &Path) {
    if let Ok(f) = std::fs::File::open(dir) {
        let _ = f.sync_all();
    }
}

/// Writes `bytes` to `path` through a temporary file and a rename, so the file is never seen
/// half written ([`ballast_core::files::write_atomic`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DatasetError> {
    ballast_core::files::write_atomic(path, bytes).map_err(|e| io_err(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prepare_removes_what_a_killed_writer_of_this_machine_left() {
        let d = tempfile::tempdir().unwrap();
        let l = DatasetLayout::new(d.path().join("ds"));
        l.prepare().unwrap();
        // A write of dataset.json through the shared helper, killed before its rename, leaves
        // a temporary named like this one's but with a process id no process has.
        write_atomic(&l.root.join("dataset.json"), b"{}").unwrap();
        std::fs::create_dir_all(l.root.join("coco")).unwrap();
        // The shared naming (`temp_for`), with this process's id swapped for one no process has.
        let dead = |p: std::path::PathBuf| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            let live = format!("-{}-", std::process::id());
            assert!(name.contains(&live), "{name}");
            p.with_file_name(name.replacen(&live, &format!("-{}-", u32::MAX), 1))
        };
        let stale = [
            dead(ballast_core::files::temp_for(&l.root.join("dataset.json"))),
            dead(ballast_core::files::temp_for(
                &l.root.join("coco/annotations.json"),
            )),
        ];
        for p in &stale {
            let f = std::fs::File::create(p).unwrap();
            f.set_modified(std::time::SystemTime::now() - 2 * ballast_core::files::STALE_AFTER)
                .unwrap();
        }
        l.prepare().unwrap();
        if Path::new("/proc/self").exists() {
            for p in &stale {
                assert!(!p.exists(), "{} left", p.display());
            }
        }
        assert_eq!(std::fs::read(l.root.join("dataset.json")).unwrap(), b"{}");
    }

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
        std::fs::create_dir_all(p.join("meshes")).unwrap();
        std::fs::write(p.join("meshes/m.ply"), "z").unwrap();
        let fin = l.commit_scene("s0").unwrap();
        assert!(l.is_complete("s0"));
        assert_eq!(std::fs::read_to_string(fin.join("b.txt")).unwrap(), "y");
        assert_eq!(
            std::fs::read_to_string(fin.join("meshes/m.ply")).unwrap(),
            "z"
        );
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
