//! COCO compressed RLE strings (`Rle::from_string_counts`) for any claimed size, and what is
//! done with a decoded mask: re-encoding, area, bbox, decoding to pixels, merging, IoU.
#![no_main]

use arbitrary::Arbitrary;
use ballast_coco::rle::{rle_iou, Rle};
use libfuzzer_sys::fuzz_target;

#[derive(Debug, Arbitrary)]
struct Input {
    h: u32,
    w: u32,
    counts: String,
}

/// Masks up to this many pixels are also decoded and compared pixel by pixel.
const MAX_DECODED: u64 = 1 << 16;

fuzz_target!(|input: Input| {
    let Ok(rle) = Rle::from_string_counts(&input.counts, input.h, input.w) else {
        return;
    };
    let pixels = input.h as u64 * input.w as u64;
    let again = Rle::from_string_counts(&rle.to_string_counts(), rle.h, rle.w)
        .expect("a re-encoded RLE parses");
    assert_eq!(again, rle, "RLE string round trip");
    let area = rle.area();
    assert!(area <= pixels, "area {area} of a {pixels}-pixel mask");
    let [x, y, bw, bh] = rle.bbox();
    if area > 0 {
        assert!(
            x + bw <= input.w as f64 && y + bh <= input.h as f64,
            "bbox outside the mask"
        );
    }
    if pixels <= MAX_DECODED {
        let mask = rle.to_mask();
        let ones = mask.iter().filter(|&&v| v != 0).count() as u64;
        assert_eq!(ones, area, "decoded pixels vs area");
        let re = Rle::from_mask(&mask, rle.w, rle.h);
        assert_eq!(re.area(), area);
        let merged = Rle::merge(&[rle.clone(), re.clone()], false).expect("same size");
        assert_eq!(merged.area(), area, "union with itself");
        if area > 0 {
            let iou = rle_iou(&rle, &re, false).expect("same size");
            assert!((iou - 1.0).abs() < 1e-12, "IoU with itself is {iou}");
        }
    }
});
