//! Writing a file so that a reader, a crash or a full disk never leaves it half written, and
//! pinning a file that several processes (shards of one dataset) may create at once.
//!
//! Temporary files are siblings named `.<name>.tmp-<host>-<pid>-<n>`: unique among processes
//! on every node sharing the folder, and recognisable, so that a later run on the same node
//! can remove the ones a killed process left ([`remove_stale_temps`]).

use std::io::{ErrorKind, Write};
use std::path::{Path, PathBuf};

/// This machine's host name as it appears in temporary names: letters, digits and `-` only.
fn host() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_default();
    host.trim()
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || *c == '-')
        .collect()
}

/// A name part unique to this write among every process on every node sharing the folder:
/// array tasks on different nodes of a cluster may have the same process id.
fn writer_tag() -> String {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    format!(
        "{}-{}-{}",
        host(),
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    )
}

/// A sibling of `path` no other writer uses, `.<name>.tmp-<host>-<pid>-<n>`: for a temporary
/// file, or a probe, that [`remove_stale_temps`] may clear once its process is gone.
pub fn temp_for(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", writer_tag()))
}

/// Writes `bytes` to a new temporary sibling of `path`, flushed to the disk; removes it again
/// when that fails (a full disk).
fn write_temp(path: &Path, bytes: &[u8]) -> std::io::Result<PathBuf> {
    let tmp = temp_for(path);
    let written = std::fs::File::create(&tmp).and_then(|mut f| {
        f.write_all(bytes)?;
        // Without it a power loss after the rename can leave an empty file under the name.
        f.sync_all()
    });
    match written {
        Ok(()) => Ok(tmp),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// Where a replacing write of `path` lands: through a symbolic link to its target, and never
/// onto something that is not a regular file.
fn replace_target(path: &Path) -> std::io::Result<PathBuf> {
    let target = match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => match std::fs::canonicalize(path) {
            Ok(t) => t,
            // A link to a file not made yet: the write makes it, as a plain write would.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                let t = std::fs::read_link(path)?;
                match path.parent() {
                    Some(dir) if t.is_relative() => dir.join(t),
                    _ => t,
                }
            }
            Err(e) => return Err(e),
        },
        _ => path.to_path_buf(),
    };
    if let Ok(m) = std::fs::metadata(&target) {
        if !m.is_file() {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "not a regular file; it is left as it is",
            ));
        }
    }
    Ok(target)
}

/// [`write_atomic`] for writers that want a path of their own (image and EXR encoders):
/// `write` writes a temporary sibling, which is flushed and renamed over `path` only when it
/// succeeded, so a full disk or a failed encoder leaves an earlier file whole.
pub fn write_with(
    path: &Path,
    write: impl FnOnce(&Path) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let target = replace_target(path)?;
    let tmp = temp_for(&target);
    let done = write(&tmp)
        .and_then(|()| std::fs::File::open(&tmp)?.sync_all())
        .and_then(|()| std::fs::rename(&tmp, &target));
    if done.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    done
}

/// Writes `bytes` to `path` through a temporary file and a rename, so the file is never seen
/// half written and an interrupted write leaves the old file as it was.
///
/// A symbolic link is written through (its target is replaced, the link kept), as a plain
/// write would; something that is not a regular file (a device, a pipe, a folder) is refused
/// rather than replaced by one: a rename over `/dev/full` replaced the device.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let target = replace_target(path)?;
    let tmp = write_temp(&target, bytes)?;
    std::fs::rename(&tmp, &target).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

/// Encodes `img` as PNG and writes it with [`write_atomic`]: a figure is never left half
/// written, and an interrupted rewrite keeps the old one.
pub fn write_png<P, C>(path: &Path, img: &image::ImageBuffer<P, C>) -> Result<(), image::ImageError>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )?;
    write_atomic(path, &bytes).map_err(image::ImageError::IoError)
}

/// What [`pin`] found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Pinned {
    /// `path` did not exist; this call created it with the bytes given.
    Created,
    /// `path` was there (written by an earlier run or by another process at the same time);
    /// its bytes, for the caller to compare.
    Existing(Vec<u8>),
}

/// Creates `path` with `bytes` unless it exists, in one step: of several processes pinning
/// the same file at once exactly one creates it, and every other one reads what that one
/// wrote, whole. (A read-then-write would let two processes each write their own.)
pub fn pin(path: &Path, bytes: &[u8]) -> std::io::Result<Pinned> {
    match std::fs::read(path) {
        Ok(old) => return Ok(Pinned::Existing(old)),
        Err(e) if e.kind() == ErrorKind::NotFound => {}
        Err(e) => return Err(e),
    }
    let tmp = write_temp(path, bytes)?;
    // A hard link fails when the name exists, where a rename would replace it.
    let linked = std::fs::hard_link(&tmp, path);
    let _ = std::fs::remove_file(&tmp);
    match linked {
        Ok(()) => Ok(Pinned::Created),
        Err(e) if e.kind() == ErrorKind::AlreadyExists => std::fs::read(path).map(Pinned::Existing),
        // Filesystems without hard links: an exclusive create, then the bytes. Another process
        // can then see the file before its bytes, so it is a fallback only.
        Err(_) => match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
        {
            Ok(mut f) => match f.write_all(bytes).and_then(|()| f.sync_all()) {
                Ok(()) => Ok(Pinned::Created),
                Err(e) => {
                    // A part-written pin would refuse every later run.
                    let _ = std::fs::remove_file(path);
                    Err(e)
                }
            },
            Err(e) if e.kind() == ErrorKind::AlreadyExists => {
                std::fs::read(path).map(Pinned::Existing)
            }
            Err(e) => Err(e),
        },
    }
}

/// How long a temporary must have gone unwritten before [`remove_stale_temps`] takes it: a
/// writer renames its file within moments of its last write, so an older one is no live
/// writer's even where `/proc` cannot tell (another pid namespace under the same host name,
/// `hidepid`).
pub const STALE_AFTER: std::time::Duration = std::time::Duration::from_secs(60);

/// The process id in a temporary's name written on host `host`: `.<name>.tmp-<host>-<pid>-<n>`
/// exactly, so that host `vm` never reads host `vm-4000000`'s files as its own.
fn local_writer(file_name: &str, host: &str) -> Option<u32> {
    let (_, tag) = file_name.strip_prefix('.')?.rsplit_once(".tmp-")?;
    let mut parts = tag.rsplitn(3, '-');
    let (n, pid, h) = (parts.next()?, parts.next()?, parts.next()?);
    n.parse::<u64>().ok()?;
    (h == host).then_some(())?;
    pid.parse().ok()
}

/// Removes the temporary files in `dir` that processes of this machine left when they were
/// killed mid-write: those whose process is gone and that were last written
/// [`STALE_AFTER`] ago. Other machines' files are left alone (their processes may still be
/// writing); so is everything else. Best effort: returns how many were removed.
pub fn remove_stale_temps(dir: &Path) -> usize {
    // Without /proc nothing can be known to be dead: keep everything.
    if !Path::new("/proc/self").exists() {
        return 0;
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let host = host();
    let mut removed = 0;
    for e in entries.flatten() {
        let Some(pid) = local_writer(&e.file_name().to_string_lossy(), &host) else {
            continue;
        };
        let alive = pid == std::process::id() || Path::new(&format!("/proc/{pid}")).exists();
        let old = e
            .metadata()
            .ok()
            .filter(|m| m.is_file())
            .and_then(|m| m.modified().ok())
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age >= STALE_AFTER);
        if !alive && old && std::fs::remove_file(e.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(unix)]
    #[test]
    fn an_atomic_write_goes_through_a_link_and_leaves_a_pipe_alone() {
        use std::os::unix::fs::FileTypeExt;
        let d = tempfile::tempdir().unwrap();
        let real = d.path().join("real.json");
        std::fs::write(&real, b"old").unwrap();
        let link = d.path().join("link.json");
        std::os::unix::fs::symlink(&real, &link).unwrap();
        write_atomic(&link, b"new").unwrap();
        assert!(std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read(&real).unwrap(), b"new");
        // A link whose file is not there yet makes it.
        std::fs::remove_file(&real).unwrap();
        write_atomic(&link, b"made").unwrap();
        assert_eq!(std::fs::read(&real).unwrap(), b"made");
        let fifo = d.path().join("pipe");
        let made = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .is_ok_and(|s| s.success());
        if made {
            let e = write_atomic(&fifo, b"x").unwrap_err();
            assert!(e.to_string().contains("not a regular file"), "{e}");
            assert!(std::fs::symlink_metadata(&fifo)
                .unwrap()
                .file_type()
                .is_fifo());
        }
        // Nothing but the file, the link and the pipe: no temporary left.
        assert_eq!(
            std::fs::read_dir(d.path()).unwrap().count(),
            2 + usize::from(made)
        );
    }

    /// An encoder that fails half way (a full disk) leaves the earlier file whole and no
    /// temporary behind; one that succeeds replaces it.
    #[test]
    fn a_failed_write_with_keeps_the_earlier_file() {
        use std::io::Write as _;
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("rgb_sun.png");
        std::fs::write(&p, b"earlier render").unwrap();
        let e = write_with(&p, |tmp| {
            std::fs::File::create(tmp)?.write_all(b"half a")?;
            Err(std::io::Error::other("No space left on device"))
        })
        .unwrap_err();
        assert!(e.to_string().contains("No space"), "{e}");
        assert_eq!(std::fs::read(&p).unwrap(), b"earlier render");
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
        write_with(&p, |tmp| std::fs::write(tmp, b"new render")).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new render");
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
    }

    #[test]
    fn an_atomic_write_replaces_the_file_and_leaves_no_temporary() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.json");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
        // A rename onto a folder fails; its temporary goes too.
        let folder = d.path().join("b.json");
        std::fs::create_dir(&folder).unwrap();
        assert!(write_atomic(&folder, b"x").is_err());
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 2);
    }

    #[test]
    fn pin_creates_once_and_then_reports_what_is_there() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("config.toml");
        assert_eq!(pin(&p, b"seed = 3\n").unwrap(), Pinned::Created);
        assert_eq!(
            pin(&p, b"seed = 4\n").unwrap(),
            Pinned::Existing(b"seed = 3\n".to_vec())
        );
        assert_eq!(std::fs::read(&p).unwrap(), b"seed = 3\n");
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
    }

    #[test]
    fn pins_racing_from_many_threads_agree_on_one_winner() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("config.toml");
        let results: Vec<Pinned> = std::thread::scope(|s| {
            let hs: Vec<_> = (0..8)
                .map(|i| {
                    let p = &p;
                    s.spawn(move || pin(p, format!("seed = {i}\n").as_bytes()).unwrap())
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let on_disk = std::fs::read(&p).unwrap();
        assert_eq!(results.iter().filter(|r| **r == Pinned::Created).count(), 1);
        for r in &results {
            if let Pinned::Existing(b) = r {
                assert_eq!(b, &on_disk);
            }
        }
    }

    /// Writes `name` in `dir`, last modified `age` ago.
    fn aged(dir: &Path, name: &str, age: std::time::Duration) {
        let f = std::fs::File::create(dir.join(name)).unwrap();
        f.set_modified(std::time::SystemTime::now() - age).unwrap();
    }

    #[test]
    fn only_dead_local_writers_old_temporaries_are_swept() {
        let d = tempfile::tempdir().unwrap();
        let h = host();
        let old = STALE_AFTER * 2;
        // No process has the largest pid; this one is alive; another host's is unknown, even
        // one whose name starts with this host's and a dash; a recent one may be a writer in
        // another pid namespace.
        let dead = format!(".dataset.json.tmp-{h}-{}-0", u32::MAX);
        let keep = [
            format!(".dataset.json.tmp-{h}-{}-0", std::process::id()),
            ".dataset.json.tmp-elsewhere9-1-0".to_string(),
            format!(".dataset.json.tmp-{h}-{}-7-0", u32::MAX),
            format!(".coco.json.tmp-{h}-{}-1", u32::MAX - 1),
            "dataset.json".to_string(),
        ];
        aged(d.path(), &dead, old);
        for (i, n) in keep.iter().enumerate() {
            let age = if i == 3 {
                std::time::Duration::ZERO
            } else {
                old
            };
            aged(d.path(), n, age);
        }
        let swept = remove_stale_temps(d.path());
        let mut left: Vec<String> = std::fs::read_dir(d.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        if Path::new("/proc/self").exists() {
            assert_eq!(swept, 1);
            let mut want = keep.to_vec();
            want.sort();
            assert_eq!(left, want);
        }
        assert_eq!(local_writer(&format!(".a.tmp-{h}-12-3"), &h), Some(12));
        assert_eq!(local_writer(&format!(".a.tmp-{h}-4000000-12-3"), &h), None);
    }
}
