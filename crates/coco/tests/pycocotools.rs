//! Interop with pycocotools 2.0.11: evaluation numbers and polygon rasterisation must agree.
//! The cases (random masks and boxes, crowd regions, empty images, images without detections,
//! more than 100 detections per image, several categories, a category without ground truth)
//! are generated and answered by tests/python/coco_cases.py.

use std::path::{Path, PathBuf};
use std::process::Command;

use ballast_coco::eval::{evaluate, IouType, Params, STAT_NAMES};
use ballast_coco::types::load_results;
use ballast_coco::{Dataset, Rle};
use serde_json::Value;

/// The Python interpreter with pycocotools, or `None` (skip) outside CI.
fn python() -> Option<PathBuf> {
    ballast_core::interop::python("pycocotools interop test")
}

fn generate_cases() -> Option<tempfile::TempDir> {
    let py = python()?;
    let dir = tempfile::tempdir().unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/coco_cases.py");
    let out = Command::new(py)
        .arg(script)
        .arg(dir.path())
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "coco_cases.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(dir)
}

#[test]
fn all_twelve_numbers_equal_pycocotools_within_1e_6() {
    let Some(dir) = generate_cases() else { return };
    let mut n_cases = 0;
    for entry in std::fs::read_dir(dir.path()).unwrap() {
        let case = entry.unwrap().path();
        if !case.is_dir() {
            continue;
        }
        n_cases += 1;
        let gt = Dataset::load(&case.join("gt.json")).unwrap();
        let dts = load_results(&case.join("dt.json")).unwrap();
        let params: Value =
            serde_json::from_str(&std::fs::read_to_string(case.join("params.json")).unwrap())
                .unwrap();
        let expected: Value =
            serde_json::from_str(&std::fs::read_to_string(case.join("expected.json")).unwrap())
                .unwrap();
        let md: Vec<usize> = params["max_dets"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as usize)
            .collect();
        let mut p = Params {
            iou_type: if params["iou_type"] == "bbox" {
                IouType::Bbox
            } else {
                IouType::Segm
            },
            max_dets: [md[0], md[1], md[2]],
            ..Params::default()
        };
        if let Some(a) = params["area_rng"].as_array() {
            for (i, r) in a.iter().enumerate() {
                p.area_rng[i] = [r[0].as_f64().unwrap(), r[1].as_f64().unwrap()];
            }
        }
        let s = evaluate(&gt, "gt.json", &dts, "dt.json", &p).unwrap();
        let want: Vec<f64> = expected["stats"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        for i in 0..12 {
            assert!(
                (s.stats[i] - want[i]).abs() <= 1e-6,
                "{}: {} is {} but pycocotools says {}",
                case.display(),
                STAT_NAMES[i],
                s.stats[i],
                want[i]
            );
        }
        // The cases must exercise real matching, not just -1s and zeros.
        assert!(want[1] > 0.1, "{}: degenerate case", case.display());
    }
    assert_eq!(n_cases, 5);
}

#[test]
fn polygon_masks_equal_pycocotools_frpyobjects() {
    let Some(dir) = generate_cases() else { return };
    let cases: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("polygons.json")).unwrap())
            .unwrap();
    let cases = cases.as_array().unwrap();
    assert!(cases.len() >= 300);
    for (i, c) in cases.iter().enumerate() {
        let (h, w) = (
            c["h"].as_u64().unwrap() as u32,
            c["w"].as_u64().unwrap() as u32,
        );
        let poly: Vec<f64> = c["poly"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let r = Rle::from_polygon(&poly, h, w);
        assert_eq!(
            r.to_string_counts(),
            c["counts"].as_str().unwrap(),
            "polygon {i}: {poly:?} on {w}x{h}"
        );
        assert_eq!(r.area(), c["area"].as_u64().unwrap(), "polygon {i}");
        let bb: Vec<f64> = c["bbox"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(r.bbox().to_vec(), bb, "polygon {i}");
        let back = Rle::from_string_counts(c["counts"].as_str().unwrap(), h, w).unwrap();
        assert_eq!(back, r);
    }
}
