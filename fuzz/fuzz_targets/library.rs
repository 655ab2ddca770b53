//! A shape-library folder (`Library::load`, what `shapes stats` and `generate` read):
//! `library.json`, `meshes/a.ply` and `hulls/a.ply` are the three parts of the input.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let parts = ballast_fuzz::split(data, 3);
    for (part, rel) in parts
        .iter()
        .zip(["lib/library.json", "lib/meshes/a.ply", "lib/hulls/a.ply"])
    {
        match part {
            Some(bytes) => {
                ballast_fuzz::put(rel, bytes);
            }
            None => ballast_fuzz::remove(rel),
        }
    }
    if let Ok(lib) = ballast_shapes::Library::load(&ballast_fuzz::scratch().join("lib")) {
        let _ = lib.stats();
    }
});
