//! The library folder on disk:
//!
//! ```text
//! DIR/library.json            every shape: id, name, files, morphology (+ source for scans)
//! DIR/meshes/<name>.ply       render mesh, binary PLY, d_eq = 1, centroid at the origin
//! DIR/hulls/<name>.ply        convex collision hull, same frame
//! DIR/fer.png, sphericity.png, angularity.png   histograms (the paper's Fig. 3)
//! ```
//!
//! Lengths are in units of each shape's volume-equivalent diameter (all shapes have d_eq = 1);
//! imported scans also record their original size in metres. Loading re-validates every mesh
//! (closed, manifold, outward), checks each hull is convex, and recomputes the morphology,
//! refusing a `library.json` whose volumes disagree with its meshes.

// A reader of untrusted files (issue 17): no unwrap, expect or unchecked indexing.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::path::{Path, PathBuf};

use ballast_core::Unit;
use serde::{Deserialize, Serialize};

use crate::hull::max_outside;
use crate::{Library, Morphology, Shape, ShapeError};

/// `format` field of `library.json`.
pub const FORMAT: &str = "ballast-synth shape library";
/// `version` field of `library.json`.
pub const VERSION: u32 = 1;

/// Where an imported shape came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Source {
    /// The scan file as given.
    pub file: String,
    /// The unit it was read in.
    pub unit: Unit,
    /// Its volume-equivalent diameter before normalisation, in metres.
    pub d_eq_m: f64,
}

/// One shape's entry in `library.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Entry {
    /// Index in the library.
    pub id: u32,
    /// Name (also the file stem).
    pub name: String,
    /// Render mesh, relative to the folder.
    pub mesh: String,
    /// Collision hull, relative to the folder.
    pub hull: String,
    /// Triangles of the render mesh.
    pub mesh_triangles: usize,
    /// Triangles of the collision hull.
    pub hull_triangles: usize,
    /// Largest distance of a render vertex outside the collision hull, fraction of d_eq.
    pub hull_excess: f64,
    /// Morphology of the render mesh (d_eq = 1).
    pub morphology: Morphology,
    /// For imported scans: the original file and size.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<Source>,
}

/// Median, minimum and maximum of one metric over a library.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// Median.
    pub median: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
}

impl Spread {
    /// Spread of `values` (all NaN-free); zeros for an empty slice.
    #[allow(clippy::indexing_slicing)] // n >= 1 past the early return, so every index is < n
    pub fn of(values: &[f64]) -> Spread {
        if values.is_empty() {
            return Spread {
                median: 0.0,
                min: 0.0,
                max: 0.0,
            };
        }
        let mut v = values.to_vec();
        v.sort_by(|a, b| a.total_cmp(b));
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        Spread {
            median,
            min: v[0],
            max: v[n - 1],
        }
    }
}

/// Summary statistics of a library (`shapes stats`, and the `summary` of `library.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LibraryStats {
    /// Number of shapes.
    pub count: usize,
    /// 3D sphericity.
    pub sphericity: Spread,
    /// Flat-and-elongated ratio c / a.
    pub fer: Spread,
    /// Angularity index.
    pub angularity: Spread,
    /// Convexity V / V_hull.
    pub convexity: Spread,
    /// Render-mesh triangle counts.
    pub mesh_triangles: Spread,
    /// Collision-hull triangle counts.
    pub hull_triangles: Spread,
    /// Render-vertex excess outside the collision hull (fraction of d_eq).
    pub hull_excess: Spread,
    /// Collision-hull volume / volume of the render mesh's convex hull.
    pub hull_volume_ratio: Spread,
}

#[derive(Debug, Serialize, Deserialize)]
struct LibraryFile {
    format: String,
    version: u32,
    summary: LibraryStats,
    histograms: Vec<String>,
    shapes: Vec<Entry>,
}

/// Largest distance of `shape`'s render vertices outside its collision hull, fraction of d_eq.
pub fn hull_excess(shape: &Shape) -> f64 {
    max_outside(&shape.hull, &shape.mesh.vertices).max(0.0) / shape.morphology.d_eq
}

impl Library {
    /// Summary statistics of the library.
    pub fn stats(&self) -> LibraryStats {
        let col = |f: &dyn Fn(&Shape) -> f64| self.shapes.iter().map(f).collect::<Vec<f64>>();
        LibraryStats {
            count: self.shapes.len(),
            sphericity: Spread::of(&col(&|s| s.morphology.sphericity)),
            fer: Spread::of(&col(&|s| s.morphology.fer)),
            angularity: Spread::of(&col(&|s| s.morphology.angularity)),
            convexity: Spread::of(&col(&|s| s.morphology.convexity)),
            mesh_triangles: Spread::of(&col(&|s| s.mesh.triangles.len() as f64)),
            hull_triangles: Spread::of(&col(&|s| s.hull.triangles.len() as f64)),
            hull_excess: Spread::of(&col(&hull_excess)),
            hull_volume_ratio: Spread::of(&col(&|s| {
                s.hull.signed_volume() / s.morphology.hull_volume
            })),
        }
    }

    /// Writes the library folder `dir` (created if missing; existing files are replaced).
    pub fn save(&self, dir: &Path) -> Result<(), ShapeError> {
        save_with_sources(self, &[], dir)
    }

    /// Reads and validates a library folder written by [`Library::save`].
    pub fn load(dir: &Path) -> Result<Library, ShapeError> {
        load(dir).map(|(lib, _)| lib)
    }
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> ShapeError + '_ {
    move |err| ShapeError::Io {
        path: path.display().to_string(),
        err,
    }
}

fn bad(path: &Path, msg: impl Into<String>) -> ShapeError {
    ShapeError::Library {
        path: path.display().to_string(),
        msg: msg.into(),
    }
}

/// Writes `lib` to `dir`; `sources[i]`, where given, is recorded for shape i.
pub fn save_with_sources(lib: &Library, sources: &[Source], dir: &Path) -> Result<(), ShapeError> {
    for sub in ["meshes", "hulls"] {
        std::fs::create_dir_all(dir.join(sub)).map_err(io(&dir.join(sub)))?;
    }
    let mut entries = Vec::with_capacity(lib.shapes.len());
    for (i, s) in lib.shapes.iter().enumerate() {
        let mesh = format!("meshes/{}.ply", s.name);
        let hull = format!("hulls/{}.ply", s.name);
        ballast_mesh::write(&dir.join(&mesh), &s.mesh, None)?;
        ballast_mesh::write(&dir.join(&hull), &s.hull, None)?;
        entries.push(Entry {
            id: s.id,
            name: s.name.clone(),
            mesh,
            hull,
            mesh_triangles: s.mesh.triangles.len(),
            hull_triangles: s.hull.triangles.len(),
            hull_excess: hull_excess(s),
            morphology: s.morphology,
            source: sources.get(i).cloned(),
        });
    }
    let m: Vec<Morphology> = lib.shapes.iter().map(|s| s.morphology).collect();
    let plots: [(&str, &str, &str, Vec<f64>); 3] = [
        (
            "fer.png",
            "Flat and elongated ratio",
            "FER = c / a",
            m.iter().map(|x| x.fer).collect(),
        ),
        (
            "sphericity.png",
            "Sphericity",
            "sphericity",
            m.iter().map(|x| x.sphericity).collect(),
        ),
        (
            "angularity.png",
            "Angularity index",
            "AI = S / S_ellipsoid",
            m.iter().map(|x| x.angularity).collect(),
        ),
    ];
    let mut histograms = Vec::new();
    for (file, title, label, values) in &plots {
        let path = dir.join(file);
        ballast_core::plot::histogram(&path, title, label, values, 12, None)
            .map_err(|e| bad(&path, e.to_string()))?;
        histograms.push(file.to_string());
    }
    let file = LibraryFile {
        format: FORMAT.into(),
        version: VERSION,
        summary: lib.stats(),
        histograms,
        shapes: entries,
    };
    let path = dir.join("library.json");
    let json = serde_json::to_string_pretty(&file).map_err(|e| bad(&path, e.to_string()))?;
    ballast_core::files::write_atomic(&path, (json + "\n").as_bytes()).map_err(io(&path))
}

/// `dir/rel` for a file a library names, refused unless `rel` is a plain relative path below
/// `dir`: a library copied from someone else must not make us read `/etc/...` or `../..`.
fn inside(
    dir: &Path,
    json: &Path,
    shape: &str,
    field: &str,
    rel: &str,
) -> Result<PathBuf, ShapeError> {
    use std::path::Component;
    let p = Path::new(rel);
    let plain = !rel.is_empty() && p.components().all(|c| matches!(c, Component::Normal(_)));
    if !plain {
        return Err(bad(
            json,
            format!(
                "shape '{shape}': {field} path '{rel}' is not a file inside the library folder \
                 (paths in library.json are relative to it, like 'meshes/rock_0000.ply', \
                 without '..')"
            ),
        ));
    }
    Ok(dir.join(p))
}

/// Reads and validates the library folder `dir`; returns the library and each shape's source
/// (for imported scans).
pub fn load(dir: &Path) -> Result<(Library, Vec<Option<Source>>), ShapeError> {
    let path = dir.join("library.json");
    let text = std::fs::read_to_string(&path).map_err(io(&path))?;
    let file: LibraryFile =
        serde_json::from_str(&text).map_err(|e| bad(&path, format!("invalid JSON: {e}")))?;
    if file.format != FORMAT {
        return Err(bad(
            &path,
            format!("format is '{}', expected '{FORMAT}'", file.format),
        ));
    }
    if file.version != VERSION {
        return Err(bad(
            &path,
            format!(
                "version {} is not supported (expected {VERSION})",
                file.version
            ),
        ));
    }
    let mut shapes = Vec::with_capacity(file.shapes.len());
    let mut sources = Vec::with_capacity(file.shapes.len());
    for (i, e) in file.shapes.into_iter().enumerate() {
        if e.id as usize != i {
            return Err(bad(
                &path,
                format!("shape {i} ('{}') has id {}", e.name, e.id),
            ));
        }
        let mesh_path = inside(dir, &path, &e.name, "mesh", &e.mesh)?;
        let hull_path = inside(dir, &path, &e.name, "hull", &e.hull)?;
        let mesh = ballast_mesh::load(&mesh_path, Unit::M)?;
        let hull = ballast_mesh::load(&hull_path, Unit::M)?;
        let morphology = Morphology::of(&mesh)
            .map_err(|err| bad(&mesh_path, format!("shape '{}': {err}", e.name)))?;
        if (morphology.volume - e.morphology.volume).abs() > 1e-9 * morphology.volume {
            return Err(bad(
                &path,
                format!(
                    "shape '{}': stored volume {} but {} has volume {}",
                    e.name,
                    e.morphology.volume,
                    mesh_path.display(),
                    morphology.volume
                ),
            ));
        }
        if max_outside(&hull, &hull.vertices) > 1e-9 * hull.diagonal() {
            return Err(bad(&hull_path, "collision hull is not convex"));
        }
        shapes.push(Shape {
            id: e.id,
            name: e.name,
            mesh,
            hull,
            morphology,
        });
        sources.push(e.source);
    }
    if shapes.is_empty() {
        return Err(bad(&path, "the library has no shapes"));
    }
    Ok((Library { shapes }, sources))
}
