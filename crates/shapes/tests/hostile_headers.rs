//! A library folder from a stranger whose mesh header claims far more vertices than the file
//! holds fails fast, in little memory, naming the mesh file and the claim (issue 17).

use ballast_core::alloc_probe::{assert_refused_fast, PeakAlloc};
use ballast_shapes::Library;

#[global_allocator]
static ALLOC: PeakAlloc = PeakAlloc;

#[test]
fn library_mesh_claiming_a_billion_vertices_fails_fast_and_small() {
    let dir = tempfile::tempdir().unwrap();
    let lib = Library::procedural(1, 7).unwrap();
    lib.save(dir.path()).unwrap();
    let name = &lib.shapes[0].name;
    let mesh = dir.path().join(format!("meshes/{name}.ply"));
    std::fs::write(
        &mesh,
        "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000\nproperty double x\n\
         property double y\nproperty double z\nend_header\n\x01\x02\x03",
    )
    .unwrap();
    let file = format!("{name}.ply");
    assert_refused_fast(
        "library with a lying mesh",
        || Library::load(dir.path()),
        &[&file, "1000000000 'vertex'"],
    );
}
