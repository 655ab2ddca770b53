//! The dataset config TOML: parse, validate, and resolve its gradations and scene ids, as
//! `generate` does before any work.
#![no_main]

use ballast_dataset::config::Config;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = ballast_fuzz::put("config.toml", data);
    let Ok(config) = Config::load(&path) else {
        return;
    };
    if config.validate().is_err() {
        return;
    }
    for g in &config.gradations {
        let _ = g.resolve(ballast_fuzz::scratch());
    }
    let _ = config.scene_ids();
    let _ = config.to_toml();
});
