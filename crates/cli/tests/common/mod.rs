//! Helpers shared by the end-to-end tests.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The binary under test.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ballast-synth"))
}

/// The Python with the interop tools (see `ballast_core::interop::python`).
pub fn python(what: &str) -> Option<PathBuf> {
    ballast_core::interop::python(what)
}

/// A repository file, from the cli crate's folder.
pub fn repo_file(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

/// Small enough for the dev profile: a sparse layer of a few dozen rocks, 96 px images.
pub const TINY: &str = include_str!("../../../../tests/fixtures/tiny.toml");

/// Writes `dir/tiny.toml`: [`TINY`] followed by `extra`.
pub fn tiny_config(dir: &Path, extra: &str) -> PathBuf {
    let p = dir.join("tiny.toml");
    std::fs::write(&p, format!("{TINY}{extra}")).unwrap();
    p
}

/// Writes `dir/tiny.toml`: [`TINY`] with `n` scenes per gradation (so `2 n` scenes), for tests
/// that need more scenes than shards.
pub fn tiny_config_scenes(dir: &Path, n: u32) -> PathBuf {
    let one = "\nscenes_per_gradation = 1\n";
    assert!(TINY.contains(one));
    let p = dir.join("tiny.toml");
    std::fs::write(
        &p,
        TINY.replace(one, &format!("\nscenes_per_gradation = {n}\n")),
    )
    .unwrap();
    p
}

/// Runs `ballast-synth generate --config CONFIG --out OUT ARGS...`.
pub fn generate(config: &Path, out: &Path, args: &[&str]) -> std::process::Output {
    bin()
        .arg("generate")
        .arg("--config")
        .arg(config)
        .arg("--out")
        .arg(out)
        .args(args)
        .output()
        .unwrap()
}

/// Asserts that a `generate` run succeeded, showing its log when not.
pub fn ok(o: &std::process::Output) {
    assert!(
        o.status.success(),
        "generate failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Every file's bytes, with the timing fields of JSON files removed.
pub fn snapshot(root: &Path) -> BTreeMap<String, Vec<u8>> {
    fn strip(v: &mut serde_json::Value) {
        if let serde_json::Value::Object(m) = v {
            m.remove("timings");
            m.values_mut().for_each(strip);
        } else if let serde_json::Value::Array(a) = v {
            a.iter_mut().for_each(strip);
        }
    }
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            let rel = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
            let mut bytes = std::fs::read(&p).unwrap();
            if rel.ends_with(".json") {
                let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
                strip(&mut v);
                bytes = serde_json::to_vec(&v).unwrap();
            }
            out.insert(rel, bytes);
        }
    }
    out
}

/// Asserts that two dataset folders hold the same files with the same bytes, timing fields
/// aside.
pub fn assert_same(a: &Path, b: &Path) {
    let (sa, sb) = (snapshot(a), snapshot(b));
    let ka: Vec<&String> = sa.keys().collect();
    let kb: Vec<&String> = sb.keys().collect();
    assert_eq!(ka, kb, "different file sets");
    for (k, v) in &sa {
        assert!(
            v == &sb[k],
            "{k} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

/// Runs tests/python/check_generate.py (pycocotools masks against the instance pass, plyfile
/// on the clouds) on a dataset; skips as [`python`] does.
pub fn check_with_python_tools(dataset: &Path) {
    let Some(py) = python("pycocotools / plyfile checks") else {
        return;
    };
    let out = Command::new(py)
        .arg(repo_file("tests/python/check_generate.py"))
        .arg(dataset)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
