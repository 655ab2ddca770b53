//! COCOeval on structurally valid inputs: ground truth and detections generated with
//! `arbitrary` (consistent ids, small images, polygons, plain and compressed RLE, crowd
//! regions, boxes, scores), written as JSON and read back through `Dataset::load` and
//! `load_results`, so the matching and accumulation logic is reached on every execution
//! instead of the JSON syntax stopping the mutator.
#![no_main]

use arbitrary::Arbitrary;
use ballast_coco::eval::{evaluate, IouType, Params};
use ballast_coco::types::load_results;
use ballast_coco::Dataset;
use libfuzzer_sys::fuzz_target;
use serde_json::{json, Value};

#[derive(Debug, Arbitrary)]
struct Input {
    images: Vec<(u8, u8)>,
    gts: Vec<Ann>,
    dts: Vec<Ann>,
    max_dets: [u8; 3],
}

#[derive(Debug, Arbitrary)]
struct Ann {
    image: u8,
    category: u8,
    seg: Seg,
    crowd: bool,
    score: u16,
    bbox: Option<[i8; 4]>,
    area: Option<u16>,
}

#[derive(Debug, Arbitrary)]
enum Seg {
    None,
    Polygons(Vec<Vec<i8>>),
    Counts(Vec<u8>),
    Compressed(String),
}

fn ann(a: &Ann, id: usize, images: &[(u8, u8)], with_score: bool) -> Value {
    let n = images.len().max(1);
    let img = a.image as usize % n;
    let (w, h) = images.get(img).copied().unwrap_or((1, 1));
    let mut v = json!({
        "id": id + 1,
        "image_id": img + 1,
        "category_id": 1 + a.category % 3,
        "iscrowd": u8::from(a.crowd),
    });
    let size = json!([h, w]);
    match &a.seg {
        Seg::None => {}
        Seg::Polygons(p) => v["segmentation"] = json!(p),
        Seg::Counts(c) => v["segmentation"] = json!({"size": size, "counts": c}),
        Seg::Compressed(s) => v["segmentation"] = json!({"size": size, "counts": s}),
    }
    if let Some(b) = a.bbox {
        v["bbox"] = json!(b);
    }
    if let Some(area) = a.area {
        v["area"] = json!(area);
    }
    if with_score {
        v["score"] = json!(a.score as f64 / 1000.0);
    }
    v
}

fuzz_target!(|input: Input| {
    let images: Vec<Value> = input
        .images
        .iter()
        .enumerate()
        .map(|(i, &(w, h))| json!({"id": i + 1, "file_name": format!("{i}.png"), "width": w, "height": h}))
        .collect();
    let cats: Vec<Value> = (1..=3)
        .map(|c| json!({"id": c, "name": format!("c{c}")}))
        .collect();
    let gts: Vec<Value> = input
        .gts
        .iter()
        .enumerate()
        .map(|(i, a)| ann(a, i, &input.images, false))
        .collect();
    let dts: Vec<Value> = input
        .dts
        .iter()
        .enumerate()
        .map(|(i, a)| ann(a, i, &input.images, true))
        .collect();
    let gt = json!({"images": images, "annotations": gts, "categories": cats});
    let gt_path = ballast_fuzz::put("evals/gt.json", gt.to_string().as_bytes());
    let dt_path = ballast_fuzz::put("evals/dt.json", Value::Array(dts).to_string().as_bytes());
    let (Ok(gt), Ok(dts)) = (Dataset::load(&gt_path), load_results(&dt_path)) else {
        return;
    };
    let mut max_dets = input.max_dets.map(|m| m as usize);
    max_dets.sort_unstable();
    for iou_type in [IouType::Segm, IouType::Bbox] {
        let params = Params {
            iou_type,
            max_dets,
            ..Params::default()
        };
        if let Ok(s) = evaluate(&gt, "gt.json", &dts, "dt.json", &params) {
            for v in s.stats {
                assert!(
                    v == -1.0 || (0.0..=1.0).contains(&v),
                    "stat {v} outside [0, 1]"
                );
            }
        }
    }
});
