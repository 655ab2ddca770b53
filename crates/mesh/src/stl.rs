//! STL, ascii (through `stl_io`) or binary, written binary. STL stores single-precision
//! corners per face, so positions round to f32 and vertices are only shared after
//! [`crate::validate::repair`] merges them.

use std::collections::HashMap;
use std::io::Cursor;

use crate::{cross, norm, sub, TriMesh};

/// Bytes before the first triangle of a binary STL: an 80-byte header and a u32 count.
const BINARY_HEADER: usize = 84;
/// Bytes per triangle of a binary STL: normal, three corners (12 f32) and a u16 attribute.
const BINARY_TRIANGLE: u64 = 50;

/// Parses an ascii or binary STL file.
///
/// A file whose size is exactly that of a binary STL with the count in its header is binary,
/// even when its header starts with `solid ` (many exporters write that); otherwise `solid `
/// means ascii. A binary header claiming more triangles than the file holds is refused before
/// anything is read.
pub fn parse(bytes: &[u8]) -> Result<TriMesh, String> {
    let claimed = bytes
        .get(80..BINARY_HEADER)
        .and_then(|c| <[u8; 4]>::try_from(c).ok())
        .map(|c| u32::from_le_bytes(c) as u64);
    let exact_binary =
        claimed.is_some_and(|n| BINARY_HEADER as u64 + BINARY_TRIANGLE * n == bytes.len() as u64);
    if exact_binary || !bytes.starts_with(b"solid ") {
        return binary(bytes, claimed);
    }
    let m = match stl_io::read_stl(&mut Cursor::new(bytes)) {
        Ok(m) => m,
        // "solid " also begins many binary headers; if the ascii reading fails, say what the
        // file would be as binary too.
        Err(e) => {
            return binary(bytes, claimed)
                .map_err(|b| format!("as ascii STL: {e}; as binary STL: {b}"))
        }
    };
    Ok(TriMesh {
        vertices: m
            .vertices
            .iter()
            .map(|v| [v[0] as f64, v[1] as f64, v[2] as f64])
            .collect(),
        triangles: m
            .faces
            .iter()
            .map(|f| f.vertices.map(|i| i as u32))
            .collect(),
    })
}

/// A binary STL whose header claims `claimed` triangles, refused before reading when the file
/// is too short for them.
fn binary(bytes: &[u8], claimed: Option<u64>) -> Result<TriMesh, String> {
    let Some(n) = claimed else {
        return Err(format!(
            "{} bytes: too short for a binary STL header ({BINARY_HEADER} bytes) and not \
             ascii (no leading \"solid \")",
            bytes.len()
        ));
    };
    let body = bytes.get(BINARY_HEADER..).unwrap_or_default();
    let room = body.len() as u64 / BINARY_TRIANGLE;
    if n > room {
        return Err(format!(
            "the binary header claims {n} triangles, but the file holds at most {room} \
             ({} bytes after the {BINARY_HEADER}-byte header, {BINARY_TRIANGLE} per triangle)",
            body.len()
        ));
    }
    Ok(parse_binary(body, n as usize))
}

/// The `n` triangles of a binary STL body (the caller has checked they fit). Corners with the
/// same bits become one vertex, as `stl_io` indexes ascii files, so both encodings of one
/// mesh read the same. Decoded here because `stl_io` 0.11 exposes its binary reader only
/// behind its `solid ` probe, which sends binary files with such a header down the ascii path.
fn parse_binary(body: &[u8], n: usize) -> TriMesh {
    let mut mesh = TriMesh::default();
    let mut index: HashMap<[u32; 3], u32> = HashMap::new();
    for rec in body.chunks_exact(BINARY_TRIANGLE as usize).take(n) {
        let mut words = rec
            .chunks_exact(4)
            .map(|w| u32::from_le_bytes(w.try_into().unwrap_or_default()));
        // The stored normal is ignored: repair derives orientation from the winding.
        let _normal: [u32; 3] = std::array::from_fn(|_| words.next().unwrap_or(0));
        let tri: [u32; 3] = std::array::from_fn(|_| {
            let bits: [u32; 3] = std::array::from_fn(|_| words.next().unwrap_or(0));
            *index.entry(bits).or_insert_with(|| {
                mesh.vertices.push(bits.map(|b| f32::from_bits(b) as f64));
                (mesh.vertices.len() - 1) as u32
            })
        });
        mesh.triangles.push(tri);
    }
    mesh
}

/// Binary STL of `mesh` (positions rounded to f32, face normals from the winding).
pub fn to_bytes(mesh: &TriMesh) -> Vec<u8> {
    let tris: Vec<stl_io::Triangle> = (0..mesh.triangles.len())
        .map(|t| {
            let [a, b, c] = mesh.corners(t);
            let n = cross(sub(b, a), sub(c, a));
            let l = norm(n).max(f64::MIN_POSITIVE);
            let v = |p: [f64; 3]| stl_io::Vector::new(p.map(|x| x as f32));
            stl_io::Triangle {
                normal: stl_io::Vector::new(n.map(|x| (x / l) as f32)),
                vertices: [v(a), v(b), v(c)],
            }
        })
        .collect();
    let mut out = Vec::with_capacity(84 + 50 * tris.len());
    // Writing into a Vec cannot fail.
    let _ = stl_io::write_stl(&mut out, tris.iter());
    out
}

/// Ascii STL of `mesh`, for tools that want text.
pub fn to_ascii(mesh: &TriMesh) -> String {
    use std::fmt::Write as _;
    let mut s = String::from("solid ballast\n");
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t);
        let n = cross(sub(b, a), sub(c, a));
        let l = norm(n).max(f64::MIN_POSITIVE);
        let _ = writeln!(s, "facet normal {} {} {}", n[0] / l, n[1] / l, n[2] / l);
        s.push_str(" outer loop\n");
        for p in [a, b, c] {
            let _ = writeln!(
                s,
                "  vertex {} {} {}",
                p[0] as f32, p[1] as f32, p[2] as f32
            );
        }
        s.push_str(" endloop\nendfacet\n");
    }
    s.push_str("endsolid ballast\n");
    s
}
