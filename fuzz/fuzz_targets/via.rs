//! VIA projects and region exports (`from_via`) against a fixed images folder holding
//! `a.png` (64 x 48) and `b.tif` (20 x 30). The first byte picks the options.
#![no_main]

use ballast_coco::via::{from_via, ViaOptions};
use libfuzzer_sys::fuzz_target;

fuzz_target!(
    init: {
        ballast_fuzz::put("via/images/a.png", include_bytes!("../assets/a.png"));
        ballast_fuzz::put("via/images/b.tif", include_bytes!("../assets/b.tif"));
    },
    |data: &[u8]| {
        let Some((&flags, project)) = data.split_first() else {
            return;
        };
        let opts = ViaOptions {
            category_attribute: (flags & 1 != 0).then(|| "type".to_string()),
            keep_polygons: flags & 2 != 0,
            exif_as_stored: flags & 4 != 0,
        };
        let path = ballast_fuzz::put("via/project.json", project);
        let dir = ballast_fuzz::scratch().join("via");
        let _ = from_via(&path, &dir.join("images"), &dir, &opts);
    }
);
