//! File formats: round trips of every format we write, hand-made files of every variant we
//! read, units, and clear refusals of bad files.

use std::path::{Path, PathBuf};

use ballast_core::Unit;
use ballast_mesh::{declared_unit, load, ply, read, stl, write, MeshError, Problem, TriMesh};

/// A closed, outward tetrahedron with awkward coordinates (not representable in f32).
fn tetra() -> TriMesh {
    TriMesh::new(
        vec![
            [0.1, 0.2, 0.3],
            [1.000_000_123_456_789, 0.2, 0.3],
            [0.1, 1.3, 0.3],
            [0.1, 0.2, 1.7],
        ],
        vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    )
}

fn tmp(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn obj_and_binary_ply_round_trip_bit_exactly() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["t.obj", "t.ply", "T.PLY"] {
        let p = dir.path().join(name);
        write(&p, &tetra(), None).unwrap();
        assert_eq!(read(&p, Unit::M).unwrap(), tetra(), "{name}");
        assert_eq!(load(&p, Unit::M).unwrap(), tetra(), "{name}");
    }
    let bytes = std::fs::read(dir.path().join("t.ply")).unwrap();
    assert!(bytes.starts_with(b"ply\nformat binary_little_endian 1.0\n"));
}

#[test]
fn stl_round_trips_to_single_precision_and_welds() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("t.stl");
    write(&p, &tetra(), None).unwrap();
    let back = load(&p, Unit::M).unwrap();
    assert_eq!(back.triangles.len(), 4);
    assert_eq!(back.vertices.len(), 4);
    // STL keeps no vertex order; each corner comes back rounded to f32.
    for a in &back.vertices {
        assert!(tetra()
            .vertices
            .iter()
            .any(|b| (0..3).all(|k| a[k] == b[k] as f32 as f64)));
    }
    assert!((back.signed_volume() - tetra().signed_volume()).abs() < 1e-6);
    let ascii = tmp(dir.path(), "a.stl", stl::to_ascii(&tetra()).as_bytes());
    let back = load(&ascii, Unit::M).unwrap();
    assert!((back.signed_volume() - tetra().signed_volume()).abs() < 1e-6);
}

#[test]
fn ascii_ply_with_float_vertices_and_a_quad_is_read() {
    // A unit cube as six quads, `vertex_index` spelling, int lists, an extra property.
    let text = "ply\nformat ascii 1.0\ncomment hand made\nelement vertex 8\nproperty float x\n\
property float y\nproperty float z\nproperty uchar red\nelement face 6\n\
property list uchar int vertex_index\nend_header\n\
0 0 0 1\n1 0 0 1\n0 1 0 1\n1 1 0 1\n0 0 1 1\n1 0 1 1\n0 1 1 1\n1 1 1 1\n\
4 0 2 3 1\n4 4 5 7 6\n4 0 1 5 4\n4 2 6 7 3\n4 0 4 6 2\n4 1 3 7 5\n";
    let dir = tempfile::tempdir().unwrap();
    let p = tmp(dir.path(), "cube.ply", text.as_bytes());
    let m = load(&p, Unit::Cm).unwrap();
    assert_eq!(m.triangles.len(), 12);
    assert!((m.signed_volume() - 1e-6).abs() < 1e-18, "1 cm^3 in m^3");
}

#[test]
fn big_endian_binary_ply_is_read() {
    let mut b = b"ply\nformat binary_big_endian 1.0\nelement vertex 4\nproperty double x\n\
property double y\nproperty double z\nelement face 4\nproperty list uchar uint vertex_indices\nend_header\n"
        .to_vec();
    for v in &tetra().vertices {
        for x in v {
            b.extend_from_slice(&x.to_be_bytes());
        }
    }
    for t in &tetra().triangles {
        b.push(3);
        for i in t {
            b.extend_from_slice(&i.to_be_bytes());
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let p = tmp(dir.path(), "be.ply", &b);
    assert_eq!(read(&p, Unit::M).unwrap(), tetra());
    // And the library's own writer in the other encodings.
    for enc in [ply::PlyEncoding::Ascii, ply::PlyEncoding::BinaryBigEndian] {
        let p = tmp(
            dir.path(),
            "w.ply",
            &ply::to_bytes_with(&tetra(), enc, None).unwrap(),
        );
        let m = read(&p, Unit::M).unwrap();
        assert_eq!(m.triangles, tetra().triangles);
        assert!((m.signed_volume() - tetra().signed_volume()).abs() < 1e-12);
    }
}

#[test]
fn units_scale_coordinates_to_metres() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("t.obj");
    write(&p, &tetra(), None).unwrap();
    let v_m = read(&p, Unit::M).unwrap().signed_volume();
    for (u, s) in [(Unit::Mm, 1e-3), (Unit::Cm, 1e-2), (Unit::In, 0.0254)] {
        let v = read(&p, u).unwrap().signed_volume();
        assert!((v - v_m * s * s * s).abs() < 1e-12 * v.abs(), "{u}");
    }
}

fn problem(err: MeshError) -> (String, Problem) {
    let msg = err.to_string();
    match err {
        MeshError::Invalid { problem, .. } => (msg, problem),
        other => panic!("expected a geometry problem, got {other}"),
    }
}

#[test]
fn open_mesh_file_is_refused_naming_file_and_problem() {
    let dir = tempfile::tempdir().unwrap();
    let p = tmp(
        dir.path(),
        "open.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\n",
    );
    let (msg, pr) = problem(load(&p, Unit::Mm).unwrap_err());
    assert_eq!(pr, Problem::Open(3));
    assert!(msg.contains("open.obj") && msg.contains("open"), "{msg}");
}

#[test]
fn non_manifold_mesh_file_is_refused_naming_file_and_problem() {
    // Two tetrahedra sharing the edge (v1, v2) plus a fin: that edge has three faces.
    let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 1 1 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\nf 2 3 5\n";
    let dir = tempfile::tempdir().unwrap();
    let p = tmp(dir.path(), "fin.obj", obj.as_bytes());
    let (msg, pr) = problem(load(&p, Unit::M).unwrap_err());
    assert!(matches!(pr, Problem::NonManifold(_)), "{pr:?}");
    assert!(
        msg.contains("fin.obj") && msg.contains("non-manifold"),
        "{msg}"
    );
}

#[test]
fn empty_files_of_every_format_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["e.obj", "e.ply", "e.stl"] {
        let p = tmp(dir.path(), name, b"");
        let (msg, pr) = problem(load(&p, Unit::M).unwrap_err());
        assert_eq!(pr, Problem::Empty);
        assert!(msg.contains(name) && msg.contains("empty"), "{msg}");
    }
    // A file with only comments parses but holds nothing.
    let p = tmp(dir.path(), "c.obj", b"# nothing here\nv 1 2 3\n");
    assert_eq!(problem(load(&p, Unit::M).unwrap_err()).1, Problem::Empty);
}

#[test]
fn garbage_and_unknown_formats_are_refused_with_the_file_name() {
    let dir = tempfile::tempdir().unwrap();
    let p = tmp(
        dir.path(),
        "bad.ply",
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\nzz\n",
    );
    let e = load(&p, Unit::M).unwrap_err().to_string();
    assert!(e.contains("bad.ply") && e.contains("PLY"), "{e}");
    let p = tmp(dir.path(), "mesh.gltf", b"{}");
    let e = load(&p, Unit::M).unwrap_err().to_string();
    assert!(
        e.contains("mesh.gltf") && e.contains("unknown mesh format"),
        "{e}"
    );
    let e = load(&dir.path().join("missing.obj"), Unit::M)
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.obj"), "{e}");
}

#[test]
fn real_scan_is_closed_and_keeps_its_vertex_count() {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/scans/Ballast_1.obj");
    let (m, report) = ballast_mesh::load_with_report(&p, Unit::Mm).unwrap();
    assert_eq!(m.vertices.len(), 1439);
    assert_eq!(m.triangles.len(), 2874);
    assert_eq!(report.flipped_faces, 0);
}

#[test]
fn obj_with_groups_texture_refs_relative_indices_and_quads_is_read() {
    // A unit cube: quads, `v/vt/vn` references, negative indices, comments, a group, mtllib.
    let obj = "mtllib rock.mtl\no cube\n# corners\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n\
v 0 0 1\nv 1 0 1\nv 0 1 1\nv 1 1 1\nvt 0 0\nvn 0 0 1\ng sides\n\
f 1/1/1 3/1/1 4/1/1 2/1/1\nf -4//1 -3//1 -1//1 -2//1\nf 1 2 6 5\nf 3 7 8 4\nf 1 5 7 3\nf 2 4 8 6\n";
    let dir = tempfile::tempdir().unwrap();
    let p = tmp(dir.path(), "cube.obj", obj.as_bytes());
    let m = load(&p, Unit::M).unwrap();
    assert_eq!((m.vertices.len(), m.triangles.len()), (8, 12));
    assert!((m.signed_volume() - 1.0).abs() < 1e-12);
    let p = tmp(dir.path(), "bad.obj", b"v 0 0 0\nf 1 2 3\n");
    let e = load(&p, Unit::M).unwrap_err().to_string();
    assert!(e.contains("bad.obj") && e.contains("line 2"), "{e}");
}

#[test]
fn truncated_or_garbage_files_give_errors_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    let mut big = tetra();
    for k in 0..50 {
        big.vertices.push([k as f64, 0.5, 0.25]);
    }
    for name in ["t.ply", "t.stl", "t.obj"] {
        let p = dir.path().join(name);
        write(&p, &big, None).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        for cut in [1, 7, 40, 83, 84, 100, bytes.len() / 2, bytes.len() - 3] {
            let q = tmp(
                dir.path(),
                &format!("cut_{cut}_{name}"),
                &bytes[..cut.min(bytes.len())],
            );
            let r = std::panic::catch_unwind(|| load(&q, Unit::M));
            assert!(r.is_ok(), "{name} cut at {cut} panicked");
        }
    }
    // Garbage that claims to be a binary STL with a huge triangle count.
    let mut g = vec![b'x'; 80];
    g.extend_from_slice(&u32::MAX.to_le_bytes());
    g.extend_from_slice(&[7u8; 60]);
    let q = tmp(dir.path(), "huge.stl", &g);
    assert!(load(&q, Unit::M).is_err());
    let q = tmp(dir.path(), "huge.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty double x\nproperty double y\nproperty double z\nend_header\n\x01\x02");
    assert!(load(&q, Unit::M).is_err());
}

/// What the writers declare, `declared_unit` reads back; other tools' spellings are
/// understood, an unknown unit is an error naming it, and files that say nothing (the
/// MeshLab scans, STL, a unit word after the first OBJ statement) declare nothing.
#[test]
fn declared_units_round_trip_and_foreign_spellings_are_read() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["t.ply", "t.obj", "t.stl"] {
        let p = dir.path().join(name);
        write(&p, &tetra(), Some(Unit::Cm)).unwrap();
        let want = (!name.ends_with("stl")).then_some(Unit::Cm);
        assert_eq!(declared_unit(&p).unwrap(), want, "{name}");
        // The declaration changes no coordinate (STL rounds them to f32 anyway).
        if !name.ends_with("stl") {
            assert_eq!(read(&p, Unit::M).unwrap(), tetra(), "{name}");
        }
        write(&p, &tetra(), None).unwrap();
        assert_eq!(declared_unit(&p).unwrap(), None, "{name}");
    }
    let ply = |comment: &str| {
        format!(
            "ply\nformat ascii 1.0\ncomment {comment}\nelement vertex 0\nproperty float x\n\
             property float y\nproperty float z\nend_header\n"
        )
    };
    for (comment, want) in [
        ("Units: millimeters", Some(Unit::Mm)),
        ("units metres", Some(Unit::M)),
        ("UNIT in", Some(Unit::In)),
        ("unit is arbitrary here", None),
        ("made by a scanner", None),
    ] {
        let p = tmp(dir.path(), "c.ply", ply(comment).as_bytes());
        assert_eq!(declared_unit(&p).unwrap(), want, "{comment}");
    }
    // A word that is no unit declares nothing: the caller's unit applies.
    let p = tmp(dir.path(), "c.ply", ply("unit furlongs").as_bytes());
    assert_eq!(declared_unit(&p).unwrap(), None);
    let p = tmp(
        dir.path(),
        "late.obj",
        b"# made by hand\nv 0 0 0\n# unit m\n",
    );
    assert_eq!(declared_unit(&p).unwrap(), None);
    let p = tmp(
        dir.path(),
        "early.obj",
        b"\n# made by hand\n#unit: mm\nv 0 0 0\n",
    );
    assert_eq!(declared_unit(&p).unwrap(), Some(Unit::Mm));
    let scans = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/scans");
    assert_eq!(declared_unit(&scans.join("Ballast_1.obj")).unwrap(), None);
}
