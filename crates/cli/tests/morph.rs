//! `ballast-synth morph` end to end: the table and JSON on the real scans, and clear errors
//! with a non-zero exit on bad meshes.

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ballast-synth"))
}

fn scan(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/scans")
        .join(name)
}

/// The two shipped scans.
fn scans() -> [PathBuf; 2] {
    [scan("Ballast_1.obj"), scan("Ballast_41.obj")]
}

/// `morph --json --unit mm` of both scans, parsed.
fn morph_json_of_scans() -> serde_json::Value {
    let out = bin()
        .args(["morph", "--json", "--unit", "mm"])
        .args(scans())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn morph_json_reports_scan_volume_and_area_in_millimetres() {
    let v = morph_json_of_scans();
    let rows = v.as_array().unwrap();
    assert_eq!(rows.len(), 2);
    let m = &rows[0]["morphology"];
    let vol = m["volume"].as_f64().unwrap();
    let area = m["area"].as_f64().unwrap();
    assert!((vol - 26597.9).abs() < 26.6, "volume {vol}");
    assert!((area - 5156.4).abs() < 5.2, "area {area}");
    let m41 = &rows[1]["morphology"];
    assert!((m41["volume"].as_f64().unwrap() - 38336.7).abs() < 38.3);
    assert!((m41["sphericity"].as_f64().unwrap() - 0.8308).abs() < 0.001);
    assert_eq!(rows[0]["unit"], "mm");
}

#[test]
fn morph_table_lists_every_file_with_its_metrics() {
    let out = bin()
        .arg("morph")
        .arg(scan("Ballast_41.obj"))
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("Ballast_41.obj") && text.contains("FER") && text.contains("0.8308"),
        "{text}"
    );
}

#[test]
fn a_scan_in_metres_keeps_its_digits_and_one_read_in_the_wrong_unit_is_flagged() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("b1_m.obj");
    let text: String = std::fs::read_to_string(scan("Ballast_1.obj"))
        .unwrap()
        .lines()
        .map(|l| match l.strip_prefix("v ") {
            Some(v) => {
                let p: Vec<f64> = v.split_whitespace().map(|x| x.parse().unwrap()).collect();
                format!("v {} {} {}\n", p[0] * 1e-3, p[1] * 1e-3, p[2] * 1e-3)
            }
            None => format!("{l}\n"),
        })
        .collect();
    std::fs::write(&m, text).unwrap();
    let out = bin()
        .args(["morph", "--unit", "m"])
        .arg(&m)
        .output()
        .unwrap();
    let table = String::from_utf8_lossy(&out.stdout);
    // Five significant digits of a 26,598 mm^3 stone's volume and 37.035 mm d_eq, in metres.
    assert!(
        table.contains("0.000026598") && table.contains("0.037035"),
        "{table}"
    );
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = bin().arg("morph").arg(&m).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && err.contains("warning") && err.contains("--unit"),
        "{err}"
    );
}

fn refused(name: &str, content: &[u8], expect: &str) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join(name);
    std::fs::write(&p, content).unwrap();
    let out = bin().arg("morph").arg(&p).output().unwrap();
    assert!(!out.status.success(), "{name} accepted");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(name) && err.contains(expect), "{name}: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn open_non_manifold_and_empty_meshes_exit_non_zero_with_a_clear_error() {
    refused(
        "open.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\n",
        "open",
    );
    refused(
        "fin.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 1 1 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\nf 2 3 5\n",
        "non-manifold",
    );
    refused(
        "far.obj",
        b"v 1e300 0 0\nv 0 1 0\nv 0 0 1\nv 0 0 0\nf 1 2 3\nf 1 4 2\nf 1 3 4\nf 2 4 3\n",
        "vertex 0 has a coordinate of 1e300",
    );
    refused(
        "inf.obj",
        b"v inf 0 0\nv 0 1 0\nv 0 0 1\nv 0 0 0\nf 1 2 3\nf 1 4 2\nf 1 3 4\nf 2 4 3\n",
        "vertex 0 has a non-finite coordinate",
    );
    refused("empty.ply", b"", "empty");
    refused("empty.stl", b"", "empty");
    refused("notes.txt", b"hello", "unknown mesh format");
}

#[test]
fn unknown_unit_is_refused() {
    let out = bin()
        .args(["morph", "--unit", "ft"])
        .arg(scan("Ballast_1.obj"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("ft"));
}

/// trimesh (with scipy's Qhull for the hull) on the same files gives the same volume, area and
/// convexity: the figures researchers would otherwise compute in Python.
#[test]
fn morph_of_the_scans_agrees_with_trimesh_within_1e_6() {
    let Some(py) = ballast_core::interop::python("trimesh morphology cross-check") else {
        return;
    };
    let files = scans();
    let ours = morph_json_of_scans();
    let script = "import json, sys, trimesh\n\
                  rows = []\n\
                  for f in sys.argv[1:]:\n    \
                      m = trimesh.load(f, process=False, force='mesh')\n    \
                      rows.append([m.volume, m.area, m.volume / m.convex_hull.volume])\n\
                  print(json.dumps(rows))\n";
    let t = std::process::Command::new(py)
        .arg("-c")
        .arg(script)
        .args(&files)
        .output()
        .unwrap();
    assert!(t.status.success(), "{}", String::from_utf8_lossy(&t.stderr));
    let theirs: Vec<[f64; 3]> = serde_json::from_slice(&t.stdout).unwrap();
    for (row, want) in ours.as_array().unwrap().iter().zip(&theirs) {
        let m = &row["morphology"];
        for (k, key) in ["volume", "area", "convexity"].iter().enumerate() {
            let got = m[key].as_f64().unwrap();
            let rel = (got - want[k]).abs() / want[k].abs();
            assert!(
                rel < 1e-6,
                "{}: {key} {got} but trimesh says {}",
                row["file"],
                want[k]
            );
        }
    }
}
