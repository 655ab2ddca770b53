//! `ballast-synth shapes build|import|stats` end to end.

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ballast-synth"))
}

fn scans() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/scans")
}

#[test]
fn shapes_build_writes_a_library_that_stats_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lib");
    let st = bin()
        .args(["shapes", "build", "--count", "6", "--seed", "3", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("library.json")).unwrap()).unwrap();
    let shapes = json["shapes"].as_array().unwrap();
    assert_eq!(shapes.len(), 6);
    for s in shapes {
        assert!(out.join(s["mesh"].as_str().unwrap()).is_file());
        assert!(out.join(s["hull"].as_str().unwrap()).is_file());
        let m = &s["morphology"];
        assert!((m["d_eq"].as_f64().unwrap() - 1.0).abs() < 1e-9);
        assert!(m["angularity"].as_f64().unwrap() > 1.0);
    }
    for png in ["fer.png", "sphericity.png", "angularity.png"] {
        let bytes = std::fs::read(out.join(png)).unwrap();
        assert!(bytes.starts_with(b"\x89PNG"), "{png}");
    }
    let st = bin()
        .args(["shapes", "stats", "--json"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let stats: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
    assert_eq!(stats["count"], 6);
    assert_eq!(stats["sphericity"], json["summary"]["sphericity"]);
}

#[test]
fn same_seed_builds_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["a", "b"] {
        let st = bin()
            .args(["shapes", "build", "--count", "3", "--seed", "8", "--out"])
            .arg(dir.path().join(name))
            .output()
            .unwrap();
        assert!(st.status.success());
    }
    for f in [
        "library.json",
        "meshes/rock_0002.ply",
        "hulls/rock_0000.ply",
    ] {
        assert_eq!(
            std::fs::read(dir.path().join("a").join(f)).unwrap(),
            std::fs::read(dir.path().join("b").join(f)).unwrap(),
            "{f}"
        );
    }
}

#[test]
fn shapes_import_normalises_scans_into_a_library() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("scans");
    let st = bin()
        .args(["shapes", "import", "--unit", "mm", "--out"])
        .arg(&out)
        .arg(scans().join("Ballast_1.obj"))
        .arg(scans().join("Ballast_41.obj"))
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("library.json")).unwrap()).unwrap();
    let s = &json["shapes"][1];
    assert_eq!(s["name"], "Ballast_41");
    assert_eq!(s["source"]["unit"], "mm");
    // README: 38336.7 mm^3 -> d_eq = 41.83 mm.
    assert!((s["source"]["d_eq_m"].as_f64().unwrap() - 0.041835).abs() < 5e-5);
    assert!((s["morphology"]["sphericity"].as_f64().unwrap() - 0.8308).abs() < 0.001);
    assert!(out.join("meshes/Ballast_41.ply").is_file());
    assert!(s["hull_triangles"].as_u64().unwrap() <= 100);
    assert!(
        st.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    // The same millimetre scan said to be in metres is a 42 m stone: imported, with a warning.
    let st = bin()
        .args(["shapes", "import", "--unit", "m", "--out"])
        .arg(dir.path().join("in_m"))
        .arg(scans().join("Ballast_41.obj"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(
        st.status.success() && err.contains("Ballast_41.obj") && err.contains("--unit"),
        "{err}"
    );
    // A file that declares its unit is read in it, whatever `--unit` says for the others.
    let mut cm =
        ballast_mesh::read(&scans().join("Ballast_41.obj"), ballast_core::Unit::M).unwrap();
    cm.scale(0.1);
    let declared = dir.path().join("rock_cm.ply");
    ballast_mesh::write(&declared, &cm, Some(ballast_core::Unit::Cm)).unwrap();
    let st = bin()
        .args(["shapes", "import", "--unit", "mm", "--out"])
        .arg(dir.path().join("declared"))
        .arg(&declared)
        .output()
        .unwrap();
    assert!(st.status.success() && st.stderr.is_empty(), "{st:?}");
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("declared/library.json")).unwrap(),
    )
    .unwrap();
    let s = &json["shapes"][0]["source"];
    assert_eq!(s["unit"], "cm");
    assert!(
        (s["d_eq_m"].as_f64().unwrap() - 0.041835).abs() < 5e-5,
        "{s}"
    );
}

#[test]
fn larger_hull_budget_keeps_scan_render_meshes_within_half_a_percent_of_the_hull() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("tight");
    let st = bin()
        .args(["shapes", "import", "--hull-faces", "300", "--out"])
        .arg(&out)
        .arg(scans().join("Ballast_1.obj"))
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("library.json")).unwrap()).unwrap();
    let s = &json["shapes"][0];
    assert!(s["hull_excess"].as_f64().unwrap() <= 0.005, "{s}");
    assert!(s["hull_triangles"].as_u64().unwrap() <= 300);
}

#[test]
fn import_of_a_bad_scan_and_stats_of_a_missing_library_fail_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("open.obj");
    std::fs::write(
        &bad,
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\n",
    )
    .unwrap();
    let st = bin()
        .args(["shapes", "import", "--out"])
        .arg(dir.path().join("lib"))
        .arg(&bad)
        .output()
        .unwrap();
    assert!(!st.status.success());
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(err.contains("open.obj") && err.contains("open"), "{err}");
    let st = bin()
        .args(["shapes", "stats"])
        .arg(dir.path().join("nowhere"))
        .output()
        .unwrap();
    assert!(!st.status.success());
    assert!(String::from_utf8_lossy(&st.stderr).contains("library.json"));
}
