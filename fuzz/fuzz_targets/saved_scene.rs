//! A generated scene as `render scenes/<id>` reads it: `scene.json` and `grains.bin` (the two
//! parts of the input; a missing second part means no grains file) inside a dataset whose
//! `config.toml` names the built-in library.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(
    init: {
        ballast_fuzz::put("ds/config.toml", b"seed = 1\n");
        // Built once here so the first input is not charged for it.
        let _ = ballast_shapes::Library::builtin();
    },
    |data: &[u8]| {
        let parts = ballast_fuzz::split(data, 2);
        ballast_fuzz::put("ds/scenes/s/scene.json", parts[0].unwrap_or_default());
        match parts[1] {
            Some(g) => {
                ballast_fuzz::put("ds/scenes/s/grains.bin", g);
            }
            None => ballast_fuzz::remove("ds/scenes/s/grains.bin"),
        }
        let dir = ballast_fuzz::scratch().join("ds/scenes/s");
        if let Ok(scene) = ballast_dataset::saved::load_saved_scene(&dir) {
            let _ = scene.render.validate();
        }
    }
);
