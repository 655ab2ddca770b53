//! Triangle meshes: the type every stage shares, file formats (OBJ, PLY ascii/binary, STL),
//! unit conversion, and validation/repair.
//!
//! Reading a file for use goes through [`load`]: parse by extension, scale the file's unit to
//! metres, then [`validate::repair`] (merge duplicate vertices, drop degenerate faces, orient
//! outward) and refuse what stays open or non-manifold. [`read`] is the same without repair.

#![warn(missing_docs)]
// A reader of untrusted files (issue 17): no unwrap, expect or unchecked indexing; the few
// places that index data already validated say so with a scoped `allow` and the invariant.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

pub mod obj;
pub mod ply;
pub mod stl;
pub mod validate;
pub mod vec3;

use std::path::Path;

use ballast_core::Unit;

pub use validate::{Problem, RepairReport};

/// An indexed triangle mesh in f64 (metres unless stated). Triangles wind counter-clockwise
/// seen from outside, so face normals point out of the solid.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions.
    pub vertices: Vec<[f64; 3]>,
    /// Vertex indices of each triangle.
    pub triangles: Vec<[u32; 3]>,
}

/// Everything that can go wrong reading, writing or validating a mesh file. Each message names
/// the file and the problem.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// The file could not be read or written.
    #[error("{path}: {err}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error (in the message, not the chain, so it prints once).
        err: std::io::Error,
    },
    /// The extension is not one of `.obj`, `.ply`, `.stl`.
    #[error("{path}: unknown mesh format (expected .obj, .ply or .stl)")]
    UnknownFormat {
        /// The file.
        path: String,
    },
    /// The file's content does not parse as its format.
    #[error("{path}: not a valid {format} file: {msg}")]
    Parse {
        /// The file.
        path: String,
        /// `OBJ`, `PLY` or `STL`.
        format: &'static str,
        /// What was wrong.
        msg: String,
    },
    /// The mesh parsed but is not a usable closed solid.
    #[error("{path}: {problem}")]
    Invalid {
        /// The file.
        path: String,
        /// What is wrong with the geometry.
        problem: Problem,
    },
}

/// A mesh file format, chosen by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Wavefront OBJ (geometry only: `v` and `f`).
    Obj,
    /// Stanford PLY, ascii or binary (either endianness) on read, binary little-endian on write.
    Ply,
    /// STL, ascii or binary on read, binary on write.
    Stl,
}

impl Format {
    /// The format of `path` from its extension (case-insensitive).
    pub fn of(path: &Path) -> Result<Format, MeshError> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .as_deref()
        {
            Some("obj") => Ok(Format::Obj),
            Some("ply") => Ok(Format::Ply),
            Some("stl") => Ok(Format::Stl),
            _ => Err(MeshError::UnknownFormat {
                path: path.display().to_string(),
            }),
        }
    }
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> MeshError + '_ {
    move |err| MeshError::Io {
        path: path.display().to_string(),
        err,
    }
}

/// Parses `path` (format by extension) and scales coordinates from `unit` to metres. No repair:
/// the mesh is as stored. An empty file is refused here, and so is a finite coordinate
/// beyond [`validate::MAX_COORDINATE`] as written ([`Problem::TooFar`]).
pub fn read(path: &Path, unit: Unit) -> Result<TriMesh, MeshError> {
    let format = Format::of(path)?;
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    let name = path.display().to_string();
    if bytes.iter().all(|b| b.is_ascii_whitespace()) {
        return Err(MeshError::Invalid {
            path: name,
            problem: Problem::Empty,
        });
    }
    let parse = |format: &'static str| {
        move |msg: String| MeshError::Parse {
            path: name.clone(),
            format,
            msg,
        }
    };
    let mut mesh = match format {
        Format::Obj => obj::parse(&bytes).map_err(parse("OBJ"))?,
        Format::Ply => ply::parse(&bytes).map_err(parse("PLY"))?,
        Format::Stl => stl::parse(&bytes).map_err(parse("STL"))?,
    };
    // Checked as written, before the unit's scale: the message shows the file's own number.
    if let Some(problem) = validate::too_far(&mesh.vertices) {
        return Err(MeshError::Invalid {
            path: path.display().to_string(),
            problem,
        });
    }
    let s = unit.metres();
    if s != 1.0 {
        mesh.scale(s);
    }
    Ok(mesh)
}

/// Reads `path` like [`read`], then repairs and validates it ([`validate::repair`]): the result
/// is closed, manifold, consistently wound with outward normals, in metres.
pub fn load(path: &Path, unit: Unit) -> Result<TriMesh, MeshError> {
    load_with_report(path, unit).map(|(m, _)| m)
}

/// [`load`] in the unit `path` declares ([`declared_unit`]), else in `fallback`; also
/// returns the unit it was read in. What `morph`, `shapes import` and Python's `morph` read a
/// user's meshes with.
pub fn load_in_declared_unit(path: &Path, fallback: Unit) -> Result<(TriMesh, Unit), MeshError> {
    let unit = declared_unit(path)?.unwrap_or(fallback);
    Ok((load(path, unit)?, unit))
}

/// [`load`], also returning what the repair changed.
pub fn load_with_report(path: &Path, unit: Unit) -> Result<(TriMesh, RepairReport), MeshError> {
    let mesh = read(path, unit)?;
    validate::repair(&mesh).map_err(|problem| MeshError::Invalid {
        path: path.display().to_string(),
        problem,
    })
}

/// Writes `mesh` to `path` in the format of its extension (PLY and STL binary, OBJ text).
/// Coordinates are written as stored (no unit conversion); `unit`, where given, is what they
/// are in, recorded in the header where the format has one (PLY and OBJ; see
/// [`declared_unit`]). Library shapes, scaled to d_eq = 1, have none. Through a temporary file
/// and a rename, flushed: a full disk leaves an earlier mesh of that name whole.
pub fn write(path: &Path, mesh: &TriMesh, unit: Option<Unit>) -> Result<(), MeshError> {
    ballast_core::files::write_atomic(path, &encode(path, mesh, unit)?).map_err(io_err(path))
}

/// [`write`] without the temporary file and the flush, for a file no earlier one stands in
/// for: thousands of particle meshes in a scene folder that its writer makes whole as one
/// (a partial folder, flushed and renamed into place), where a flush each cost seconds.
pub fn write_new(path: &Path, mesh: &TriMesh, unit: Option<Unit>) -> Result<(), MeshError> {
    std::fs::write(path, encode(path, mesh, unit)?).map_err(io_err(path))
}

/// The bytes [`write`] writes for `path`'s format.
fn encode(path: &Path, mesh: &TriMesh, unit: Option<Unit>) -> Result<Vec<u8>, MeshError> {
    let format = Format::of(path)?;
    let bytes = match format {
        Format::Obj => obj::to_bytes(mesh, unit),
        Format::Ply => ply::to_bytes(mesh, unit).map_err(|msg| MeshError::Parse {
            path: path.display().to_string(),
            format: "PLY",
            msg,
        })?,
        Format::Stl => stl::to_bytes(mesh),
    };
    Ok(bytes)
}

/// The first word of a unit declaration: PLY `comment unit m`, OBJ `# unit m`.
pub(crate) const UNIT_WORD: &str = "unit";

/// How many bytes of a file's head [`declared_unit`] reads: a PLY header or an OBJ file's
/// leading comments are far shorter.
const HEAD_BYTES: u64 = 64 * 1024;

/// The unit `path` says its coordinates are in, if it says: a PLY header's `comment unit m`,
/// or an OBJ comment line `# unit m` among those before its first statement, as [`write`]
/// records them (`units` and a colon are accepted too, and the unit spelled out as
/// [`Unit`]'s parser takes it: `millimetres`, `meters`, `inches`). `Ok(None)` where none is
/// declared, always for STL, which has no such place, and where the word is no unit this
/// knows (`comment Units: arbitrary`): the caller's unit applies then, as to any file.
///
/// Readers take the unit as an argument ([`read`]); the commands that read a user's meshes
/// (`morph`, `shapes import`) ask this first and fall back to their `--unit`
/// ([`load_in_declared_unit`]).
pub fn declared_unit(path: &Path) -> Result<Option<Unit>, MeshError> {
    use std::io::Read as _;
    let format = Format::of(path)?;
    if format == Format::Stl {
        return Ok(None);
    }
    let mut head = Vec::new();
    std::fs::File::open(path)
        .and_then(|f| f.take(HEAD_BYTES).read_to_end(&mut head))
        .map_err(io_err(path))?;
    let text = String::from_utf8_lossy(&head);
    let mut lines = text.lines().map(str::trim);
    let comments: Vec<&str> = match format {
        Format::Ply => lines
            .by_ref()
            .take_while(|l| *l != "end_header")
            .filter_map(|l| l.strip_prefix("comment"))
            .collect(),
        _ => lines
            .take_while(|l| l.is_empty() || l.starts_with('#'))
            .filter_map(|l| l.strip_prefix('#'))
            .collect(),
    };
    Ok(comments.into_iter().find_map(|c| {
        let words: Vec<&str> = c.split_whitespace().collect();
        let [key, value] = words.as_slice() else {
            return None;
        };
        let key = key.trim_end_matches(':').to_ascii_lowercase();
        if key != UNIT_WORD && key != "units" {
            return None;
        }
        value.trim_end_matches('.').parse::<Unit>().ok()
    }))
}

pub(crate) use vec3::{cross, dot, norm, sub};

/// The triangles of a fan over polygon `poly` (its first vertex joined to each edge of the
/// rest), as OBJ and PLY faces with more than three corners are split; none for fewer.
pub(crate) fn fan(poly: &[u32]) -> impl Iterator<Item = [u32; 3]> + '_ {
    let first = poly.first().copied().unwrap_or_default();
    poly.get(1..).unwrap_or_default().windows(2).map(move |w| {
        [
            first,
            w.first().copied().unwrap_or_default(),
            w.last().copied().unwrap_or_default(),
        ]
    })
}

impl TriMesh {
    /// A mesh from its parts.
    pub fn new(vertices: Vec<[f64; 3]>, triangles: Vec<[u32; 3]>) -> Self {
        TriMesh {
            vertices,
            triangles,
        }
    }

    /// The three corner positions of triangle `t`.
    ///
    /// Panics if `t` or one of its vertex indices is out of range; every mesh that [`read`],
    /// [`load`] and [`validate::repair`] return has its indices checked.
    #[allow(clippy::indexing_slicing)] // indices checked by the readers (see above)
    pub fn corners(&self, t: usize) -> [[f64; 3]; 3] {
        let [i, j, k] = self.triangles[t];
        [
            self.vertices[i as usize],
            self.vertices[j as usize],
            self.vertices[k as usize],
        ]
    }

    /// Signed enclosed volume (divergence theorem; positive for outward winding), in unit^3.
    /// Computed relative to the first vertex so large offsets do not cost precision.
    pub fn signed_volume(&self) -> f64 {
        let o = match self.vertices.first() {
            Some(&o) => o,
            None => return 0.0,
        };
        let mut v = 0.0;
        for t in 0..self.triangles.len() {
            let [a, b, c] = self.corners(t);
            v += dot(sub(a, o), cross(sub(b, o), sub(c, o)));
        }
        v / 6.0
    }

    /// Surface area, in unit^2.
    pub fn area(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| {
                let [a, b, c] = self.corners(t);
                0.5 * norm(cross(sub(b, a), sub(c, a)))
            })
            .sum()
    }

    /// Centroid of the enclosed solid (uniform density). Falls back to the vertex mean when the
    /// volume is zero.
    pub fn centroid(&self) -> [f64; 3] {
        let n = self.vertices.len().max(1) as f64;
        let mut mean = [0.0; 3];
        for p in &self.vertices {
            for (m, x) in mean.iter_mut().zip(p) {
                *m += x / n;
            }
        }
        let (mut v, mut c) = (0.0, [0.0; 3]);
        for t in 0..self.triangles.len() {
            let [a, b, cc] = self.corners(t);
            let (a, b, cc) = (sub(a, mean), sub(b, mean), sub(cc, mean));
            let w = dot(a, cross(b, cc));
            v += w;
            let s = [
                a[0] + b[0] + cc[0],
                a[1] + b[1] + cc[1],
                a[2] + b[2] + cc[2],
            ];
            for (ci, si) in c.iter_mut().zip(s) {
                *ci += w * si;
            }
        }
        if v.abs() < f64::MIN_POSITIVE {
            return mean;
        }
        [
            mean[0] + c[0] / (4.0 * v),
            mean[1] + c[1] / (4.0 * v),
            mean[2] + c[2] / (4.0 * v),
        ]
    }

    /// Axis-aligned bounds `(min, max)`; both zero for an empty mesh.
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        if self.vertices.is_empty() {
            return ([0.0; 3], [0.0; 3]);
        }
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in &self.vertices {
            for ((l, h), &x) in lo.iter_mut().zip(hi.iter_mut()).zip(p) {
                *l = l.min(x);
                *h = h.max(x);
            }
        }
        (lo, hi)
    }

    /// Length of the bounding-box diagonal.
    pub fn diagonal(&self) -> f64 {
        let (lo, hi) = self.bounds();
        norm(sub(hi, lo))
    }

    /// Multiplies every coordinate by `s`.
    pub fn scale(&mut self, s: f64) {
        for p in &mut self.vertices {
            for x in p.iter_mut() {
                *x *= s;
            }
        }
    }

    /// Adds `t` to every vertex.
    pub fn translate(&mut self, t: [f64; 3]) {
        for p in &mut self.vertices {
            for (x, d) in p.iter_mut().zip(t) {
                *x += d;
            }
        }
    }

    /// Rotates every vertex by the unit quaternion `q = [x, y, z, w]` (the convention of
    /// `ballast_core::Rng::rotation`).
    pub fn rotate(&mut self, q: [f64; 4]) {
        let [x, y, z, w] = q;
        let m = [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - z * w),
                2.0 * (x * z + y * w),
            ],
            [
                2.0 * (x * y + z * w),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - x * w),
            ],
            [
                2.0 * (x * z - y * w),
                2.0 * (y * z + x * w),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ];
        for p in &mut self.vertices {
            *p = [dot(m[0], *p), dot(m[1], *p), dot(m[2], *p)];
        }
    }

    /// Reverses the winding of every triangle (turns normals inside out).
    pub fn flip(&mut self) {
        for t in &mut self.triangles {
            t.swap(1, 2);
        }
    }

    /// Number of undirected edges used by exactly one triangle (0 for a closed mesh).
    pub fn boundary_edge_count(&self) -> usize {
        validate::edge_face_counts(&self.triangles)
            .values()
            .filter(|&&n| n == 1)
            .count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_cube() -> TriMesh {
        validate::tests::cube()
    }

    #[test]
    fn cube_volume_area_and_centroid_are_exact() {
        let mut m = unit_cube();
        m.translate([10.0, -3.0, 2.0]);
        assert!((m.signed_volume() - 1.0).abs() < 1e-12);
        assert!((m.area() - 6.0).abs() < 1e-12);
        let c = m.centroid();
        assert!((c[0] - 10.5).abs() < 1e-12 && (c[1] + 2.5).abs() < 1e-12);
        m.flip();
        assert!((m.signed_volume() + 1.0).abs() < 1e-12);
    }

    #[test]
    fn rotation_preserves_volume() {
        let mut m = unit_cube();
        let q = ballast_core::Rng::from_seed(3).rotation();
        m.rotate(q);
        assert!((m.signed_volume() - 1.0).abs() < 1e-12);
    }
}
