//! `ballast-synth eval` end to end against pycocotools 2.0.11 (cases from
//! tests/python/coco_cases.py), several detection files, and bad input.

mod common;

use common::{bin, python};

use std::path::Path;
use std::process::Command;

use serde_json::Value;

fn eval_json(args: &[&str]) -> Value {
    let out = bin().arg("eval").args(args).arg("--json").output().unwrap();
    assert!(
        out.status.success(),
        "eval {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

const NAMES: [&str; 12] = [
    "AP", "AP50", "AP75", "APs", "APm", "APl", "AR1", "AR10", "AR100", "ARs", "ARm", "ARl",
];

#[test]
fn eval_cli_equals_pycocotools_on_every_case_and_takes_maxima_over_files() {
    let Some(py) = python("pycocotools interop") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/coco_cases.py");
    let o = Command::new(py)
        .arg(script)
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut checked = 0;
    for name in [
        "segm_default",
        "segm_dets_with_boxes",
        "segm_many_dets",
        "bbox_default",
        "bbox_custom_areas",
    ] {
        let case = dir.path().join(format!("case_{name}"));
        let params: Value =
            serde_json::from_str(&std::fs::read_to_string(case.join("params.json")).unwrap())
                .unwrap();
        let want: Value =
            serde_json::from_str(&std::fs::read_to_string(case.join("expected.json")).unwrap())
                .unwrap();
        let md: Vec<String> = params["max_dets"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.to_string())
            .collect();
        let md = md.join(",");
        let (gt, dt) = (case.join("gt.json"), case.join("dt.json"));
        let mut args = vec![
            "--gt",
            gt.to_str().unwrap(),
            "--dt",
            dt.to_str().unwrap(),
            "--iou-type",
            params["iou_type"].as_str().unwrap(),
            "--max-dets",
            &md,
        ];
        let rng;
        if let Some(a) = params["area_rng"].as_array() {
            rng = format!("{},{}", a[1][1], a[2][1]);
            args.extend(["--area-rng", rng.as_str()]);
        }
        let v = eval_json(&args);
        let stats = &v["files"][0]["stats"];
        // The recalls are named by the case's limits (AR300 for 300), not 1/10/100.
        let limits: Vec<&str> = md.split(',').collect();
        let names: Vec<String> = NAMES
            .iter()
            .enumerate()
            .map(|(i, n)| match i {
                6..=8 => format!("AR{}", limits[i - 6]),
                _ => n.to_string(),
            })
            .collect();
        for (i, n) in names.iter().enumerate() {
            let (got, exp) = (
                stats[n].as_f64().unwrap(),
                want["stats"][i].as_f64().unwrap(),
            );
            assert!(
                (got - exp).abs() <= 1e-6,
                "{name}: {n} = {got}, pycocotools {exp}"
            );
        }
        let (map, mar) = (
            stats["AP"].as_f64().unwrap(),
            stats[&names[8]].as_f64().unwrap(),
        );
        let f1 = v["files"][0]["F1"].as_f64().unwrap();
        assert!((f1 - 2.0 * map * mar / (map + mar)).abs() < 1e-12);
        checked += 1;
    }
    assert_eq!(checked, 5);

    // Several detection files: per-file results and the maxima over them.
    let c1 = dir.path().join("case_segm_default");
    let c2 = dir.path().join("case_segm_default/dt_half.json");
    let dts: Vec<Value> =
        serde_json::from_str(&std::fs::read_to_string(c1.join("dt.json")).unwrap()).unwrap();
    let half: Vec<Value> = dts.iter().step_by(2).cloned().collect();
    std::fs::write(&c2, serde_json::to_string(&half).unwrap()).unwrap();
    let gt = c1.join("gt.json");
    let dt = c1.join("dt.json");
    let v = eval_json(&[
        "--gt",
        gt.to_str().unwrap(),
        "--dt",
        c2.to_str().unwrap(),
        dt.to_str().unwrap(),
    ]);
    let files = v["files"].as_array().unwrap();
    assert_eq!(files.len(), 2);
    let maps: Vec<f64> = files.iter().map(|f| f["mAP"].as_f64().unwrap()).collect();
    let f1s: Vec<f64> = files.iter().map(|f| f["F1"].as_f64().unwrap()).collect();
    assert!(maps[0] != maps[1]);
    assert_eq!(v["mAP_max"].as_f64().unwrap(), maps[0].max(maps[1]));
    assert_eq!(v["F1_max"].as_f64().unwrap(), f1s[0].max(f1s[1]));
    let best = if maps[0] > maps[1] { 0 } else { 1 };
    assert_eq!(v["mAP_max_dt"], files[best]["dt"]);
}

#[test]
fn eval_bad_input_names_the_file_and_item() {
    let dir = tempfile::tempdir().unwrap();
    let gt = dir.path().join("gt.json");
    std::fs::write(&gt, r#"{"images":[{"id":1,"file_name":"a.png","width":4,"height":4}],"annotations":[],"categories":[{"id":1,"name":"ballast"}]}"#).unwrap();
    let dt = dir.path().join("dt.json");
    let run = |dt_text: &str, extra: &[&str]| {
        std::fs::write(&dt, dt_text).unwrap();
        let out = bin()
            .args([
                "eval",
                "--gt",
                gt.to_str().unwrap(),
                "--dt",
                dt.to_str().unwrap(),
            ])
            .args(extra)
            .output()
            .unwrap();
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let e = run(
        "[\n{\"image_id\": 1,\n \"category_id\": 1 \"score\": 0.3}]",
        &[],
    );
    assert!(e.contains("dt.json") && e.contains("line 3"), "{e}");
    let e = run(
        r#"[{"image_id": 9, "category_id": 1, "score": 0.3, "bbox": [0,0,1,1]}]"#,
        &[],
    );
    assert!(e.contains("detection 0") && e.contains("image_id 9"), "{e}");
    let e = run(
        r#"[{"image_id": 1, "category_id": 1, "bbox": [0,0,1,1]}]"#,
        &[],
    );
    assert!(e.contains("detection 0: no score"), "{e}");
    let e = run(
        r#"[{"image_id": 1, "category_id": 1, "score": 1, "segmentation": {"size": [4, 4], "counts": "9"}}]"#,
        &[],
    );
    assert!(e.contains("detection 0") && e.contains("RLE"), "{e}");
    // Polygons pycocotools refuses, and an odd count of coordinates.
    for (poly, expect) in [
        ("[[1,2,3]]", "polygon 0 has 3 numbers"),
        ("[]", "empty polygon list"),
        ("[[0,0,3,0,3,3,1]]", "polygon 0 has an odd count"),
    ] {
        let e = run(
            &format!(
                r#"[{{"image_id": 1, "category_id": 1, "score": 1, "segmentation": {poly}}}]"#
            ),
            &[],
        );
        assert!(
            e.contains("detection 0") && e.contains(expect),
            "{poly}: {e}"
        );
    }
    let e = run("[]", &["--max-dets", "1,10"]);
    assert!(e.contains("--max-dets"), "{e}");
    // Two equal limits would give two recalls one name.
    let e = run("[]", &["--max-dets", "10,10,100"]);
    assert!(e.contains("--max-dets") && e.contains("different"), "{e}");
}
