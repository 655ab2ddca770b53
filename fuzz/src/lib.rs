//! Helpers shared by the fuzz targets: every reader under test takes a path (that is how users
//! hand it files), so each input is written into a per-process scratch folder first, and
//! targets that read several files split one input into parts.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Separates the files of one multi-file input (e.g. `scene.json` and `grains.bin`). Printable
/// and long, so it is easy to write in a seed and unlikely inside binary data.
pub const PART_SEPARATOR: &[u8] = b"\n%%ballast-fuzz-part%%\n";

/// A folder for this target's files (RAM-backed `/dev/shm` where it exists, since every
/// execution writes a file), created on first use. It is named after the target, not the
/// process, so fork mode's many short-lived processes reuse one folder instead of leaving one
/// each; libFuzzer runs one input at a time per target, so files in it are overwritten freely
/// (do not run one target twice at once, e.g. with -jobs).
pub fn scratch() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let base = if Path::new("/dev/shm").is_dir() {
            PathBuf::from("/dev/shm")
        } else {
            std::env::temp_dir()
        };
        let target = std::env::current_exe()
            .ok()
            .and_then(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
            .unwrap_or_else(|| "target".into());
        let dir = base.join(format!("ballast-fuzz-{target}"));
        std::fs::create_dir_all(&dir).expect("create the fuzz scratch folder");
        dir
    })
}

/// Writes `bytes` to `rel` under [`scratch`] (creating parent folders) and returns the path.
pub fn put(rel: &str, bytes: &[u8]) -> PathBuf {
    let path = scratch().join(rel);
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).expect("create a scratch subfolder");
    }
    std::fs::write(&path, bytes).expect("write a scratch file");
    path
}

/// Removes `rel` under [`scratch`] if present (a part missing from an input means the file is
/// absent, which readers must handle too).
pub fn remove(rel: &str) {
    let _ = std::fs::remove_file(scratch().join(rel));
}

/// The first `n` parts of `data` split on [`PART_SEPARATOR`]; missing parts are `None`, and
/// anything after the `n`-th separator stays in the last part.
pub fn split(data: &[u8], n: usize) -> Vec<Option<&[u8]>> {
    let mut out = Vec::with_capacity(n);
    let mut rest = Some(data);
    for i in 0..n {
        let Some(r) = rest else {
            out.push(None);
            continue;
        };
        if i + 1 == n {
            out.push(Some(r));
            rest = None;
            continue;
        }
        match find(r, PART_SEPARATOR) {
            Some(at) => {
                out.push(Some(&r[..at]));
                rest = Some(&r[at + PART_SEPARATOR.len()..]);
            }
            None => {
                out.push(Some(r));
                rest = None;
            }
        }
    }
    out
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

/// Joins parts with [`PART_SEPARATOR`] (for writing seeds).
pub fn join(parts: &[&[u8]]) -> Vec<u8> {
    parts.join(PART_SEPARATOR)
}
