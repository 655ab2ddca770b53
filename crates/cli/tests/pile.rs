//! End-to-end: `ballast-synth pile` writes a complete, reproducible scene folder.

use std::path::Path;
use std::process::Command;

use ballast_dataset::document::{SceneDocument, FORMAT, VERSION};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ballast-synth"))
}

/// A small paper-layout pile (quick) into `out` with `threads` threads.
fn run_pile(out: &Path, threads: usize, gltf: bool) {
    let mut c = bin();
    c.args([
        "pile",
        "--gradation",
        "fi23",
        "--seed",
        "1",
        "--layout",
        "paper",
    ])
    .args(["--count", "400", "--threads", &threads.to_string()])
    .arg("--out")
    .arg(out);
    if gltf {
        c.arg("--gltf");
    }
    let o = c.output().expect("runs");
    assert!(
        o.status.success(),
        "pile failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// scene.json without its "timings" object (wall-clock figures are the only part allowed to
/// differ between runs), as bytes.
fn without_timings(path: &Path) -> Vec<u8> {
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    assert!(
        v["timings"]["pile_detail"]["settle_s"].is_number(),
        "timings recorded"
    );
    v.as_object_mut().unwrap().remove("timings");
    serde_json::to_vec(&v).unwrap()
}

#[test]
fn pile_writes_scene_meshes_grains_and_glb_identically_on_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    run_pile(&a, 1, true);
    run_pile(&b, 2, false);
    assert_eq!(
        without_timings(&a.join("scene.json")),
        without_timings(&b.join("scene.json")),
        "scene.json differs between 1 and 2 threads"
    );
    assert_eq!(
        std::fs::read(a.join("grains.bin")).unwrap(),
        std::fs::read(b.join("grains.bin")).unwrap()
    );
    let bytes = std::fs::read(a.join("scene.json")).unwrap();
    // The same typed document as a generated scene's scene.json (generate.rs checks its round
    // trip too), without the image parts: parsing and writing it back loses or adds nothing.
    let doc: SceneDocument = serde_json::from_slice(&bytes).unwrap();
    let mut again = serde_json::to_vec_pretty(&doc).unwrap();
    again.push(b'\n');
    assert_same_lines(&bytes, &again, "pile's scene.json");
    assert_eq!((doc.format.as_str(), doc.version), (FORMAT, VERSION));
    assert!(doc.summary.is_none() && doc.recipe.is_none() && doc.cameras.is_none());
    let spec = &doc.pile_recipe.as_ref().unwrap().spec;
    assert_eq!((spec.gradation.name.as_str(), spec.seed), ("fi23", 1));
    assert_eq!(doc.particles.len(), 400);
    assert!(doc
        .particles
        .iter()
        .all(|p| !p.shape_name.is_empty() && p.mass_kg > 0.0));
    assert!(doc.pile.fines.height > 0.0);
    assert!(doc.psd.max_deviation.points <= 2.0);
    assert!(doc.psd.realised_indices.fi > 0.0);
    // The target's void contamination takes compacted ballast's coarse porosity, as `gradation
    // show` does, and the fines porosity the pile was filled at; not the dense layout's sizing
    // porosity.
    let spec_fines = doc.pile_recipe.as_ref().unwrap().spec.config.fines.porosity;
    assert_eq!(
        doc.psd.target_indices,
        ballast_grading::FoulingIndices::with_porosities(
            &ballast_grading::presets::preset("fi23").unwrap(),
            spec_fines,
            ballast_grading::fouling_index::DEFAULT_COARSE_POROSITY,
        )
    );
    // `render` takes generated scenes only, and says so for a pile folder.
    let o = bin()
        .args(["render", "--out"])
        .arg(dir.path().join("r"))
        .arg(&a)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("pile folder"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let stats = doc.pile.stats.as_ref().unwrap();
    assert_eq!(stats.coarse_count, 400);
    assert!(
        stats.fines_balance_error.abs() < 1e-3,
        "{}",
        stats.fines_balance_error
    );
    // One world-space mesh per coarse particle, readable by the mesh crate.
    let m =
        ballast_mesh::read(&a.join("meshes/particle_00001.ply"), ballast_core::Unit::M).unwrap();
    assert!(!m.triangles.is_empty());
    assert_eq!(std::fs::read_dir(a.join("meshes")).unwrap().count(), 400);
    // The meshes say they are in metres, so `morph` measures them without `--unit` and
    // finds the particle's own size (its scale is its d_eq); `--unit mm` reports in mm, saying
    // the file's own unit won.
    let p1 = doc.particles.iter().find(|p| p.id == 1).unwrap();
    for (flag, unit, per_m) in [(None, "m", 1.0), (Some("mm"), "mm", 1e3)] {
        let o = bin()
            .args(["morph", "--json"])
            .args(flag.map(|u| ["--unit", u]).into_iter().flatten())
            .arg(a.join("meshes/particle_00001.ply"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        let told =
            flag.is_none() || err.contains("its header declares m: read in m, reported in mm");
        assert!(o.status.success() && told, "{err}");
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v[0]["unit"], unit);
        let d_eq = v[0]["morphology"]["d_eq"].as_f64().unwrap();
        assert!(
            (d_eq / (p1.scale * per_m) - 1.0).abs() < 1e-6,
            "{d_eq} {unit}"
        );
    }
    let glb = std::fs::read(a.join("scene.glb")).unwrap();
    assert_eq!(&glb[0..4], b"glTF");
    check_glb_with_python(&a.join("scene.glb"), 400);
}

/// Loads the .glb with pygltflib when a Python environment is at hand (BALLAST_PYTHON or
/// target/venv); in CI its absence is an error.
fn check_glb_with_python(glb: &Path, coarse: usize) {
    let py = std::env::var("BALLAST_PYTHON")
        .ok()
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/venv/bin/python")
        });
    if !py.exists() {
        if std::env::var("CI").is_ok() {
            panic!("no Python at {} (set BALLAST_PYTHON)", py.display());
        }
        eprintln!(
            "skipping the pygltflib check: no Python at {}",
            py.display()
        );
        return;
    }
    let script = r#"
import sys, pygltflib
g = pygltflib.GLTF2().load(sys.argv[1])
names = [n.name for n in g.nodes]
coarse = sum(1 for n in names if n and n.startswith("particle_"))
assert coarse == int(sys.argv[2]), coarse
assert "fines_surface" in names
blob = g.binary_blob()
assert len(blob) == g.buffers[0].byteLength
for a in g.accessors:
    v = g.bufferViews[a.bufferView]
    assert v.byteOffset + v.byteLength <= len(blob)
print("ok", coarse)
"#;
    let o = Command::new(&py)
        .args(["-c", script])
        .arg(glb)
        .arg(coarse.to_string())
        .output()
        .expect("python runs");
    let err = String::from_utf8_lossy(&o.stderr);
    if err.contains("No module named 'pygltflib'") && std::env::var("CI").is_err() {
        eprintln!("skipping the pygltflib check: pygltflib not installed");
        return;
    }
    assert!(o.status.success(), "pygltflib rejected the glb: {err}");
}

#[test]
fn a_clean_gradations_pile_says_it_has_no_fines() {
    // A clean gradation's fines surface height is negative by construction; the summary line
    // says "no fines" rather than print it.
    let dir = tempfile::tempdir().unwrap();
    let o = bin()
        .args(["pile", "--gradation", "arema24", "--layout", "sparse"])
        .args(["--count", "30", "--no-meshes", "--out"])
        .arg(dir.path().join("p"))
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        out.contains("no fines") && !out.contains("fines height"),
        "{out}"
    );
    let doc: SceneDocument =
        serde_json::from_slice(&std::fs::read(dir.path().join("p/scene.json")).unwrap()).unwrap();
    assert_eq!(doc.pile.fines.target_solid_volume, 0.0);
}

#[test]
fn bad_pile_input_fails_with_a_clear_message() {
    let dir = tempfile::tempdir().unwrap();
    for (args, needle) in [
        (vec!["--density", "0"], "density"),
        (vec!["--density", "-5"], "density"),
        (vec!["--density", "1e300"], "= 1e300: must be 1 to 100000"),
        (vec!["--gradation", "nosuch"], "nosuch"),
        (vec!["--layout", "round"], "--layout 'round'"),
        (
            vec!["--layout", "sparse", "--count", "9-3"],
            "--count '9-3'",
        ),
        // Each layout's own size setting; the other one is not silently ignored.
        (
            vec!["--count", "20"],
            "--count applies to the paper and sparse",
        ),
        (
            vec!["--layout", "paper", "--depth-layers", "3"],
            "--depth-layers applies to the dense",
        ),
    ] {
        let o = bin()
            .args(["pile", "--out"])
            .arg(dir.path().join("x"))
            .args(&args)
            .output()
            .unwrap();
        assert!(!o.status.success(), "{args:?} succeeded");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    }
    // A folder holding anything (another pile, a dataset scene) is not written into.
    let used = dir.path().join("used");
    std::fs::create_dir_all(&used).unwrap();
    std::fs::write(used.join("COMPLETE"), "").unwrap();
    let o = bin()
        .args(["pile", "--layout", "paper", "--count", "5", "--out"])
        .arg(&used)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("not empty"), "{err}");
    assert_eq!(std::fs::read_dir(&used).unwrap().count(), 1);
}

/// Panics at the first line where `written` and `reparsed` (the file parsed as a
/// `SceneDocument` and written again) differ: a field the type does not know, or one it writes
/// differently.
fn assert_same_lines(written: &[u8], reparsed: &[u8], what: &str) {
    let (a, b) = (
        String::from_utf8_lossy(written),
        String::from_utf8_lossy(reparsed),
    );
    for (i, (x, y)) in a.lines().zip(b.lines()).enumerate() {
        assert_eq!(
            x,
            y,
            "{what} is not one SceneDocument: line {} differs",
            i + 1
        );
    }
    assert_eq!(
        a.lines().count(),
        b.lines().count(),
        "{what}: line counts differ"
    );
}
