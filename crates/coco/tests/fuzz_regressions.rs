//! Inputs the fuzz targets (fuzz/, issue 17) found crashing a COCO reader, each now a clear
//! error or a correct answer. Fixture files are in tests/fuzz/; RLE inputs are inline.

use ballast_coco::Rle;

/// fuzz target `rle`: a 27 x 0 mask whose counts string "00" decodes to a zero-length
/// foreground run; `bbox` subtracted 1 from its (zero) end and overflowed.
#[test]
fn zero_length_foreground_run_has_no_bbox() {
    let r = Rle::from_string_counts("00", 27, 0).unwrap();
    assert_eq!(r.bbox(), [0.0; 4]);
    // The same zero-length run inside a real mask adds nothing to its box.
    let r = Rle {
        h: 4,
        w: 3,
        counts: vec![2, 0, 3, 2, 5],
    };
    r.validate().unwrap();
    assert_eq!(r.bbox(), [1.0, 1.0, 1.0, 2.0]);
}
