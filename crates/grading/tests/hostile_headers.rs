//! Gradation files a stranger could hand over fail fast, in little memory, naming the file
//! (issue 17). TOML has no element counts to lie about, so the hostile cases here are the
//! ones that cost work: a sieve list far longer than any sieve stack, mismatched list
//! lengths in a large file, and arrays nested deep enough to exhaust a recursive parser.

use ballast_core::alloc_probe::{assert_refused_fast, PeakAlloc};
use ballast_grading::spec::from_file;

#[global_allocator]
static ALLOC: PeakAlloc = PeakAlloc;

fn refuse(dir: &std::path::Path, name: &str, text: &str, expect: &str) {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    assert_refused_fast(name, || from_file(&path), &[name, expect]);
}

// One test, so the process-wide allocation counters see one reader at a time.
#[test]
fn hostile_gradation_files_fail_fast_and_small() {
    let dir = tempfile::tempdir().unwrap();
    let n = 200_000;
    let sieves: Vec<String> = (0..n)
        .map(|i| format!("{}", 100.0 - i as f64 * 1e-4))
        .collect();
    let passing: Vec<String> = (0..n - 1).map(|_| "50".to_string()).collect();
    let text = format!(
        "sieves_mm = [{}]\npassing = [{}]\n",
        sieves.join(","),
        passing.join(",")
    );
    refuse(dir.path(), "long_mismatched.toml", &text, "passing");

    let deep = format!(
        "sieves_mm = {}{}\n",
        "[".repeat(100_000),
        "]".repeat(100_000)
    );
    refuse(dir.path(), "deep.toml", &deep, "deep.toml");
}
