//! `ballast_mesh::load` on a .stl file: parse, unit scaling, repair and validation, as
//! `shapes import` and the library loader read meshes.
#![no_main]

use ballast_core::Unit;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = ballast_fuzz::put("mesh.stl", data);
    let _ = ballast_mesh::load(&path, Unit::Mm);
});
