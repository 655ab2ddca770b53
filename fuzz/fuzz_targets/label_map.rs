//! Instance label maps (`read_label_map`: PNG, TIFF, 32-bit grey TIFF) and the per-instance
//! masks made from them. The first byte picks the file extension.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&which, bytes)) = data.split_first() else {
        return;
    };
    let name = ["label.png", "label.tif", "label.tiff", "label.PNG"][(which % 4) as usize];
    let path = ballast_fuzz::put(&format!("labels/{name}"), bytes);
    if let Ok(map) = ballast_coco::labelmap::read_label_map(&path) {
        assert_eq!(map.ids.len() as u64, map.w as u64 * map.h as u64);
        let _ = map.instances();
    }
});
