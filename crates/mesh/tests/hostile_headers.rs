//! Files whose header claims far more elements than they hold fail fast, in little memory,
//! with an error naming the file and the claim (issue 17: a stranger's file must not cost a
//! 50 GB allocation or an hour).

use ballast_core::alloc_probe::{assert_refused_fast, PeakAlloc};
use ballast_core::Unit;

#[global_allocator]
static ALLOC: PeakAlloc = PeakAlloc;

fn refuse(name: &str, bytes: &[u8], expect_in_msg: &str) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    std::fs::write(&path, bytes).unwrap();
    assert_refused_fast(
        name,
        || ballast_mesh::read(&path, Unit::M),
        &[name, expect_in_msg],
    );
}

fn ply_header(format: &str, vertices: u64, faces: u64) -> Vec<u8> {
    format!(
        "ply\nformat {format} 1.0\nelement vertex {vertices}\nproperty float x\nproperty float y\n\
         property float z\nelement face {faces}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    .into_bytes()
}

// One test, so the process-wide allocation counters see one reader at a time.
#[test]
fn headers_claiming_a_billion_elements_fail_fast_and_small() {
    let mut ply = ply_header("ascii", 1_000_000_000, 1);
    ply.extend_from_slice(b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
    refuse("huge_ascii.ply", &ply, "1000000000 'vertex'");

    let mut ply = ply_header("binary_little_endian", 3, 1_000_000_000);
    for v in [[0f32, 0., 0.], [1., 0., 0.], [0., 1., 0.]] {
        for x in v {
            ply.extend_from_slice(&x.to_le_bytes());
        }
    }
    ply.extend_from_slice(&[3, 0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0]);
    refuse("huge_binary.ply", &ply, "1000000000 'face'");

    let mut ply = ply_header("binary_big_endian", 4_000_000_000, 0);
    ply.extend_from_slice(&[0; 24]);
    refuse("huge_big_endian.ply", &ply, "4000000000 'vertex'");

    let mut stl = vec![0u8; 80];
    stl.extend_from_slice(&1_000_000_000u32.to_le_bytes());
    stl.extend_from_slice(&[0; 50]);
    // Found by fuzzing: elements without properties take no bytes, yet each is a record.
    refuse(
        "empty_elements.ply",
        b"ply\nformat binary_big_endian 1.0\nelement vertex 2130238821\nend_header\n\0\0\x01\0",
        "2130238821 'vertex'",
    );
    refuse("huge.stl", &stl, "claims 1000000000 triangles");

    // A binary STL whose header starts with "solid " is still refused by its count.
    let mut stl = b"solid exported-by-a-cad-tool".to_vec();
    stl.resize(80, b' ');
    stl.extend_from_slice(&u32::MAX.to_le_bytes());
    stl.extend_from_slice(&[0; 100]);
    refuse("huge_solid_header.stl", &stl, "claims 4294967295 triangles");

    // OBJ has no header; its claims are face indices.
    refuse(
        "huge_index.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 1000000000\n",
        "vertex 1000000000",
    );
}

#[test]
fn binary_stl_with_a_solid_header_reads_as_binary() {
    // Many exporters begin binary headers with "solid"; the exact file size decides.
    let mut stl = b"solid cube".to_vec();
    stl.resize(80, b' ');
    stl.extend_from_slice(&1u32.to_le_bytes());
    let corners = [[0f32, 0., 0.], [0., 0., 1.], [1., 0., 0.], [0., 1., 0.]];
    for v in corners {
        for x in v {
            stl.extend_from_slice(&x.to_le_bytes());
        }
    }
    stl.extend_from_slice(&[0, 0]);
    let m = ballast_mesh::stl::parse(&stl).expect("binary STL with a 'solid' header");
    assert_eq!(m.triangles, vec![[0, 1, 2]]);
    assert_eq!(m.vertices[1], [1.0, 0.0, 0.0]);
}
