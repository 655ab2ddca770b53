//! Wavefront OBJ: geometry only (`v` positions and `f` faces; polygons are fan-triangulated,
//! `v/vt/vn` references and negative (relative) indices are understood, everything else is
//! ignored). Parsed here rather than with `tobj`, which renumbers vertices in order of first
//! use and so breaks index-exact round trips and vertex-count checks against scan READMEs.

use std::fmt::Write as _;

use ballast_core::Unit;

use crate::TriMesh;

/// Parses OBJ text. Every object/group in the file goes into one mesh; materials and texture
/// coordinates are ignored (an `mtllib` line is not followed).
pub fn parse(bytes: &[u8]) -> Result<TriMesh, String> {
    let text = std::str::from_utf8(bytes).map_err(|e| format!("not UTF-8 text: {e}"))?;
    let mut mesh = TriMesh::default();
    let mut poly: Vec<u32> = Vec::new();
    for (ln, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("");
        let mut it = line.split_whitespace();
        let Some(tag) = it.next() else { continue };
        let at = |msg: String| format!("line {}: {msg}", ln + 1);
        match tag {
            "v" => {
                let mut p = [0.0; 3];
                for x in p.iter_mut() {
                    let tok = it.next().ok_or_else(|| at("vertex needs x y z".into()))?;
                    *x = tok
                        .parse()
                        .map_err(|_| at(format!("'{tok}' is not a number")))?;
                }
                mesh.vertices.push(p);
            }
            "f" => {
                poly.clear();
                let n = mesh.vertices.len() as i64;
                for tok in it {
                    let idx = tok.split('/').next().unwrap_or("");
                    let i: i64 = idx
                        .parse()
                        .map_err(|_| at(format!("'{tok}' is not a vertex index")))?;
                    let i = if i < 0 { n + i } else { i - 1 };
                    if i < 0 || i >= n {
                        return Err(at(format!(
                            "face refers to vertex {tok}, but only {n} are defined"
                        )));
                    }
                    poly.push(i as u32);
                }
                if poly.len() < 3 {
                    return Err(at("a face needs at least three vertices".into()));
                }
                mesh.triangles.extend(crate::fan(&poly));
            }
            _ => {}
        }
    }
    Ok(mesh)
}

/// OBJ text of `mesh`, with a `# unit m` comment line where `unit` is given. Coordinates are
/// printed with Rust's shortest round-trip formatting, so reading the file back gives
/// bit-identical positions.
pub fn to_bytes(mesh: &TriMesh, unit: Option<Unit>) -> Vec<u8> {
    let mut s = String::with_capacity(mesh.vertices.len() * 40 + mesh.triangles.len() * 24);
    s.push_str("# ballast-synth\n");
    if let Some(u) = unit {
        let _ = writeln!(s, "# {} {u}", crate::UNIT_WORD);
    }
    for p in &mesh.vertices {
        let _ = writeln!(s, "v {} {} {}", p[0], p[1], p[2]);
    }
    for t in &mesh.triangles {
        let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    s.into_bytes()
}
