//! Stanford PLY through `ply-rs-bw`: ascii, binary little- and big-endian on read (any numeric
//! vertex type, any integer index list, polygons fan-triangulated), binary little-endian on
//! write with double-precision positions so a round trip is exact.

use std::io::Cursor;

use ply_rs_bw::ply::{
    Addable, DefaultElement, ElementDef, Encoding, Ply, Property, PropertyDef, PropertyType,
    ScalarType,
};

use ballast_core::Unit;

use crate::TriMesh;

fn scalar(p: &Property) -> Option<f64> {
    Some(match *p {
        Property::Char(v) => v as f64,
        Property::UChar(v) => v as f64,
        Property::Short(v) => v as f64,
        Property::UShort(v) => v as f64,
        Property::Int(v) => v as f64,
        Property::UInt(v) => v as f64,
        Property::Float(v) => v as f64,
        Property::Double(v) => v,
        _ => return None,
    })
}

/// ply-rs's parse errors span several lines, the last a `Debug` dump of its grammar's
/// expected tokens; the user gets one line: the line number, what was found, and the reason.
fn one_line(msg: &str) -> String {
    let parts: Vec<String> = msg
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with("Error: ParseError"))
        .map(|l| {
            let l = l.strip_prefix("Error: ").unwrap_or(l);
            match l.char_indices().nth(100) {
                Some((i, _)) => format!("{}...", &l[..i]),
                None => l.to_string(),
            }
        })
        .collect();
    parts.join(" ")
}

/// Parses a PLY file with `vertex` (x, y, z) and `face` (`vertex_indices` or `vertex_index`)
/// elements.
pub fn parse(bytes: &[u8]) -> Result<TriMesh, String> {
    check_counts(bytes)?;
    let parser = ply_rs_bw::parser::Parser::<DefaultElement>::new();
    let ply = parser
        .read_ply(&mut Cursor::new(bytes))
        .map_err(|e| one_line(&e.to_string()))?;
    let verts = ply.payload.get("vertex").ok_or("no 'vertex' element")?;
    let mut mesh = TriMesh::default();
    for (i, v) in verts.iter().enumerate() {
        let c = |k: &str| {
            v.get(k)
                .and_then(scalar)
                .ok_or_else(|| format!("vertex {i} has no numeric '{k}'"))
        };
        mesh.vertices.push([c("x")?, c("y")?, c("z")?]);
    }
    let n = mesh.vertices.len() as u32;
    if let Some(faces) = ply.payload.get("face") {
        for (f, face) in faces.iter().enumerate() {
            let list = face
                .get("vertex_indices")
                .or_else(|| face.get("vertex_index"))
                .and_then(|p| p.to_u32_list())
                .ok_or_else(|| format!("face {f} has no integer 'vertex_indices' list"))?;
            if let Some(&bad) = list.iter().find(|&&i| i >= n) {
                return Err(format!("face {f} refers to vertex {bad} of {n}"));
            }
            mesh.triangles.extend(crate::fan(&list));
        }
    }
    Ok(mesh)
}

/// Bytes of one PLY scalar type, `None` for a name PLY does not define.
fn scalar_bytes(name: &str) -> Option<u64> {
    Some(match name {
        "char" | "uchar" | "int8" | "uint8" => 1,
        "short" | "ushort" | "int16" | "uint16" => 2,
        "int" | "uint" | "float" | "int32" | "uint32" | "float32" => 4,
        "double" | "float64" => 8,
        _ => return None,
    })
}

/// Refuses a header whose element counts the rest of the file cannot hold, before the parser
/// reserves or loops over them: in a binary file every element takes at least the bytes of its
/// scalar properties and list counts, in an ascii file at least one line of two bytes. A header
/// this does not understand is left for the parser to report.
fn check_counts(bytes: &[u8]) -> Result<(), String> {
    const END: &[u8] = b"end_header";
    let Some(at) = bytes.windows(END.len()).position(|w| w == END) else {
        return Ok(());
    };
    let body = bytes.len().saturating_sub(at + END.len()) as u64;
    let Ok(header) = std::str::from_utf8(bytes.get(..at).unwrap_or_default()) else {
        return Ok(());
    };
    let mut binary = false;
    // (element name, count, least bytes per element in binary)
    let mut elements: Vec<(&str, u64, u64)> = Vec::new();
    for line in header.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["format", f, ..] => binary = f.starts_with("binary"),
            ["element", name, count] => match count.parse::<u64>() {
                Ok(n) => elements.push((name, n, 0)),
                Err(_) => return Ok(()),
            },
            ["property", "list", count_type, _, _] => {
                match (scalar_bytes(count_type), elements.last_mut()) {
                    (Some(b), Some(e)) => e.2 += b,
                    _ => return Ok(()),
                }
            }
            ["property", t, _] => match (scalar_bytes(t), elements.last_mut()) {
                (Some(b), Some(e)) => e.2 += b,
                _ => return Ok(()),
            },
            _ => {}
        }
    }
    let mut need: u64 = 0;
    for &(name, count, size) in &elements {
        // An element without properties holds no bytes, but the parser still builds a record
        // for each one claimed (fuzz: 2e9 empty vertices in a 110-byte file took 3 GB).
        let each = if binary { size.max(1) } else { 2 };
        need = need.saturating_add(count.saturating_mul(each));
        if need > body {
            return Err(format!(
                "the header claims {count} '{name}' elements, but the {body} bytes after \
                 end_header cannot hold them ({} {} each at least)",
                each,
                if binary { "bytes" } else { "bytes (one line)" }
            ));
        }
    }
    Ok(())
}

fn build(mesh: &TriMesh, encoding: Encoding, unit: Option<Unit>) -> Ply<DefaultElement> {
    let mut ply = Ply::<DefaultElement>::new();
    ply.header.encoding = encoding;
    ply.header.comments.push("ballast-synth".to_string());
    if let Some(u) = unit {
        ply.header
            .comments
            .push(format!("{} {u}", crate::UNIT_WORD));
    }
    let mut vdef = ElementDef::new("vertex".to_string());
    for k in ["x", "y", "z"] {
        vdef.properties.add(PropertyDef::new(
            k.to_string(),
            PropertyType::Scalar(ScalarType::Double),
        ));
    }
    ply.header.elements.add(vdef);
    let mut fdef = ElementDef::new("face".to_string());
    fdef.properties.add(PropertyDef::new(
        "vertex_indices".to_string(),
        PropertyType::List(ScalarType::UChar, ScalarType::UInt),
    ));
    ply.header.elements.add(fdef);
    let verts = mesh
        .vertices
        .iter()
        .map(|p| {
            let mut e = DefaultElement::new();
            e.insert("x".into(), Property::Double(p[0]));
            e.insert("y".into(), Property::Double(p[1]));
            e.insert("z".into(), Property::Double(p[2]));
            e
        })
        .collect();
    ply.payload.insert("vertex".into(), verts);
    let faces = mesh
        .triangles
        .iter()
        .map(|t| {
            let mut e = DefaultElement::new();
            e.insert("vertex_indices".into(), Property::ListUInt(t.to_vec()));
            e
        })
        .collect();
    ply.payload.insert("face".into(), faces);
    ply
}

fn encode(mesh: &TriMesh, encoding: Encoding, unit: Option<Unit>) -> Result<Vec<u8>, String> {
    let mut ply = build(mesh, encoding, unit);
    let mut out = Vec::new();
    ply_rs_bw::writer::Writer::new()
        .write_ply(&mut out, &mut ply)
        .map_err(|e| e.to_string())?;
    Ok(out)
}

/// Binary little-endian PLY of `mesh` (double positions, `list uchar uint vertex_indices`),
/// with a `comment unit m` line where `unit` is given.
pub fn to_bytes(mesh: &TriMesh, unit: Option<Unit>) -> Result<Vec<u8>, String> {
    encode(mesh, Encoding::BinaryLittleEndian, unit)
}

/// The same PLY in another encoding (ascii or big-endian), for tools and tests.
pub fn to_bytes_with(
    mesh: &TriMesh,
    encoding: Encoding,
    unit: Option<Unit>,
) -> Result<Vec<u8>, String> {
    encode(mesh, encoding, unit)
}

pub use ply_rs_bw::ply::Encoding as PlyEncoding;
