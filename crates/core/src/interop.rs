//! Where the interop tests find the Python with the field's own tools (pycocotools, plyfile,
//! scipy, trimesh ...): one lookup for every crate's tests, so CI cannot skip in one crate what
//! it checks in another.

use std::path::{Path, PathBuf};

/// `BALLAST_PYTHON`, else `target/venv/bin/python` of this workspace as `.ci/run` makes it.
/// Outside CI a missing one skips the check with a notice naming `what`; with `CI` set it
/// panics, so an interop check can never pass silently there.
pub fn python(what: &str) -> Option<PathBuf> {
    if let Ok(p) = std::env::var("BALLAST_PYTHON") {
        return Some(PathBuf::from(p));
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/venv/bin/python");
    if venv.exists() {
        return Some(venv);
    }
    if std::env::var_os("CI").is_some() {
        panic!("CI is set but no Python found for {what} (BALLAST_PYTHON or target/venv)");
    }
    eprintln!("skipping {what}: no BALLAST_PYTHON and no target/venv (run .ci/run once)");
    None
}
