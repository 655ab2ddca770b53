//! Inputs the fuzz targets (fuzz/, issue 17) found crashing a COCO reader, each now a clear
//! error or a correct answer. The inputs are in tests/fuzz/.

use ballast_coco::Rle;

/// A `rle` target input as the target reads it (`arbitrary`): h and w as little-endian u32,
/// then the counts string.
fn rle_input(bytes: &[u8]) -> (u32, u32, &str) {
    let h = u32::from_le_bytes(bytes[0..4].try_into().unwrap());
    let w = u32::from_le_bytes(bytes[4..8].try_into().unwrap());
    (h, w, std::str::from_utf8(&bytes[8..]).unwrap())
}

/// fuzz target `rle` (tests/fuzz/rle-zero-length-run.bin): a 17 x 0 mask whose counts string
/// "00" decodes to a zero-length foreground run; `bbox` subtracted 1 from its (zero) end and
/// overflowed.
#[test]
fn zero_length_foreground_run_has_no_bbox() {
    let (h, w, s) = rle_input(include_bytes!("fuzz/rle-zero-length-run.bin"));
    assert_eq!((h, w, s), (17, 0, "00"));
    let r = Rle::from_string_counts(s, h, w).unwrap();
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
