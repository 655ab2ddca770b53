//! `ballast-synth report` on a fixture dataset folder.

#[path = "../../report/tests/fixture/mod.rs"]
mod fixture;

use std::process::Command;

#[test]
fn report_command_writes_a_page_with_its_figures() {
    let dir = tempfile::tempdir().unwrap();
    fixture::write_fixture(dir.path());
    let out = Command::new(env!("CARGO_BIN_EXE_ballast-synth"))
        .arg("report")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let html = std::fs::read_to_string(dir.path().join("report.html")).unwrap();
    assert!(html.contains("Table 2") && html.contains("PSD fi7") && html.contains("PSD fi23"));
    assert_eq!(
        std::fs::read_dir(dir.path().join("report_files"))
            .unwrap()
            .count(),
        9
    );
}

#[test]
fn report_of_a_folder_that_is_no_dataset_fails_naming_dataset_json() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_ballast-synth"))
        .arg("report")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("dataset.json") && !e.contains("panicked"), "{e}");
}

#[test]
fn report_out_naming_a_folder_is_refused_before_any_figure_is_written() {
    let dir = tempfile::tempdir().unwrap();
    fixture::write_fixture(&dir.path().join("ds"));
    let folder = dir.path().join("pages");
    std::fs::create_dir_all(&folder).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_ballast-synth"))
        .arg("report")
        .arg(dir.path().join("ds"))
        .arg("--out")
        .arg(&folder)
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && e.contains("a folder"), "{e}");
    assert!(!dir.path().join("pages_files").exists());
}
