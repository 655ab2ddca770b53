//! The eval input: a COCO ground-truth file and a detections file (two parts of the input),
//! read by `Dataset::load` and `load_results`, then COCOeval on masks and on boxes.
#![no_main]

use ballast_coco::eval::{evaluate, IouType, Params};
use ballast_coco::types::load_results;
use ballast_coco::Dataset;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let parts = ballast_fuzz::split(data, 2);
    let gt_path = ballast_fuzz::put("eval/gt.json", parts[0].unwrap_or_default());
    let dt_path = ballast_fuzz::put("eval/dt.json", parts[1].unwrap_or_default());
    let gt = Dataset::load(&gt_path);
    let dts = load_results(&dt_path);
    let (Ok(gt), Ok(dts)) = (gt, dts) else {
        return;
    };
    for iou_type in [IouType::Segm, IouType::Bbox] {
        let params = Params {
            iou_type,
            ..Params::default()
        };
        let _ = evaluate(&gt, "gt.json", &dts, "dt.json", &params);
    }
});
