//! The photo checks that `from_via` and `from-masks --images` run on every photo: whether it
//! is whole (`check_whole`: a PNG's chunks walked by their lengths, a JPEG's segments and scan
//! data) and whether its EXIF orientation turns it (`turned`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = ballast_fuzz::put("photo/p", data);
    let _ = ballast_coco::photo::check_whole(&path);
    let _ = ballast_coco::photo::turned(&path);
});
