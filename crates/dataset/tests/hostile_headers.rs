//! Dataset-side files that claim far more than they hold fail fast, in little memory, naming
//! the file and the claim (issue 17): a `grains.bin` header claiming 10^12 grains beside a
//! real `scene.json`, and a config asking for 4 x 10^9 scenes.

use std::path::Path;

use ballast_core::alloc_probe::{assert_refused_fast, PeakAlloc};
use ballast_dataset::config::Config;

#[global_allocator]
static ALLOC: PeakAlloc = PeakAlloc;

fn check<T, E: std::fmt::Display>(what: &str, f: impl FnOnce() -> Result<T, E>, expect: &[&str]) {
    assert_refused_fast(what, f, expect);
}

// One test, so the process-wide allocation counters see one reader at a time.
#[test]
fn files_claiming_far_more_than_they_hold_fail_fast_and_small() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    std::fs::write(root.join("config.toml"), "seed = 1\n").unwrap();
    let scene = root.join("scenes/s00000-fi23");
    std::fs::create_dir_all(&scene).unwrap();
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/small_scene.json");
    std::fs::copy(fixture, scene.join("scene.json")).unwrap();
    // The scene reads fine with no grains (the built-in library is built here, outside the
    // measurement: it is the same for every scene).
    let none = std::fs::File::create(scene.join("grains.bin")).unwrap();
    ballast_pile::Grains::default().write(none).unwrap();
    ballast_dataset::saved::load_saved_scene(&scene).unwrap();

    let mut grains = b"BGRN".to_vec();
    grains.extend_from_slice(&1u32.to_le_bytes());
    grains.extend_from_slice(&1_000_000_000_000u64.to_le_bytes());
    grains.extend_from_slice(&[0; 24]);
    std::fs::write(scene.join("grains.bin"), &grains).unwrap();
    check(
        "grains.bin claiming 10^12 grains",
        || ballast_dataset::saved::load_saved_scene(&scene).map(|_| ()),
        &["grains.bin", "claims 1000000000000 grains", "ends after 1"],
    );

    let text = "gradations = [\"fi7\", \"fi23\"]\nscenes_per_gradation = 4000000000\n";
    check(
        "config asking for 8e9 scenes",
        || Config::parse(text, "huge.toml"),
        &["scenes_per_gradation", "4000000000"],
    );
    let text = "[pile]\ncount_min = 1\ncount_max = 1000000000000\n";
    check(
        "config asking for 10^12 particles",
        || Config::parse(text, "huge.toml"),
        &["pile.count_max", "1000000000000"],
    );
    let text = "[library]\ncount = 1000000000000\n";
    check(
        "config asking for 10^12 shapes",
        || Config::parse(text, "huge.toml"),
        &["library.count", "1000000000000"],
    );
}
