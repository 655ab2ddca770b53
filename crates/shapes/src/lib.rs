//! The particle library: procedural crushed-rock shapes and imported scans, each normalised to
//! volume-equivalent diameter 1 and centred on its centroid, with a collision hull and its
//! morphology.
//!
//! - [`Library::builtin`]: the default 120-shape procedural library (deterministic, built
//!   in parallel at first use and cached for the process).
//! - [`Library::procedural`]: any count and seed ([`procedural`]).
//! - [`Library::import`]: scanned meshes normalised into a library ([`import`]).
//! - [`Library::save`] / [`Library::load`]: the on-disk layout ([`library`]).
//! - [`Morphology::of`]: the shape metrics of any closed mesh ([`morphology`]).

#![warn(missing_docs)]

pub mod elliptic;
mod geom;
pub mod hull;
pub mod import;
pub mod library;
pub mod morphology;
pub mod procedural;

use std::sync::OnceLock;

use ballast_mesh::TriMesh;
use rayon::prelude::*;

pub use hull::HullError;
pub use morphology::MorphologyError;

/// Number of shapes in the built-in library (the paper's library has 120 scans).
pub const DEFAULT_COUNT: usize = 120;
/// Seed of the built-in library.
pub const BUILTIN_SEED: u64 = 2024;

/// Why a shape or library could not be made, read or written.
#[derive(Debug, thiserror::Error)]
pub enum ShapeError {
    /// A mesh file problem (names the file).
    #[error(transparent)]
    Mesh(#[from] ballast_mesh::MeshError),
    /// A convex hull failed.
    #[error(transparent)]
    Hull(#[from] HullError),
    /// Morphology failed.
    #[error(transparent)]
    Morphology(#[from] MorphologyError),
    /// Procedural generation failed.
    #[error("shape generation failed: {0}")]
    Generation(String),
    /// A shape's hull or morphology failed (names the shape: the imported file's stem, or the
    /// procedural rock).
    #[error("shape '{name}': {reason}")]
    Invalid {
        /// The shape's name.
        name: String,
        /// What failed.
        reason: String,
    },
    /// A library folder or its `library.json` is unusable.
    #[error("{path}: {msg}")]
    Library {
        /// The file or folder.
        path: String,
        /// What is wrong.
        msg: String,
    },
    /// Reading or writing a library file failed.
    #[error("{path}: {err}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error (in the message, not the chain, so it prints once).
        err: std::io::Error,
    },
}

/// Morphology of one closed mesh (DESIGN.md "Particle shapes"). Lengths in the mesh's unit.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Morphology {
    /// Enclosed volume (unit^3).
    pub volume: f64,
    /// Surface area (unit^2).
    pub area: f64,
    /// Volume-equivalent diameter 2 (3V / 4 pi)^(1/3).
    pub d_eq: f64,
    /// Shortest Feret dimension (unit); a <= b <= c are the extents of the oriented box on
    /// the principal axes of the convex hull.
    pub a: f64,
    /// Intermediate Feret dimension (unit).
    pub b: f64,
    /// Longest Feret dimension (unit).
    pub c: f64,
    /// Flat-and-elongated ratio c / a.
    pub fer: f64,
    /// (36 pi V^2)^(1/3) / S.
    pub sphericity: f64,
    /// S / S_ellipsoid (same volume, same a:b:c).
    pub angularity: f64,
    /// V / V_hull.
    pub convexity: f64,
    /// Volume of the convex hull (unit^3).
    pub hull_volume: f64,
}

/// One library shape.
#[derive(Debug, Clone)]
pub struct Shape {
    /// Index in the library (0-based, stable).
    pub id: u32,
    /// Human-readable name (file stem or `rock_0042`).
    pub name: String,
    /// Render mesh, d_eq = 1, centroid at the origin, closed and outward-wound.
    pub mesh: TriMesh,
    /// Convex collision hull (<= ~100 faces) in the same frame.
    pub hull: TriMesh,
    /// Morphology of `mesh` (so volume = pi / 6).
    pub morphology: Morphology,
}

/// A set of shapes.
#[derive(Debug, Clone)]
pub struct Library {
    /// The shapes; `shapes[i].id == i`.
    pub shapes: Vec<Shape>,
}

impl Library {
    /// The built-in procedural library: [`DEFAULT_COUNT`] shapes from [`BUILTIN_SEED`]. Built
    /// once per process (in parallel, about a second in release) and cloned from a cache.
    pub fn builtin() -> Library {
        static CACHE: OnceLock<Library> = OnceLock::new();
        CACHE
            .get_or_init(|| {
                // The built-in seed is fixed and covered by tests, so failure here is a bug.
                Library::procedural(DEFAULT_COUNT, BUILTIN_SEED)
                    .expect("the built-in procedural library builds")
            })
            .clone()
    }

    /// `count` procedural rocks from `seed` (see [`procedural`]); identical for any thread
    /// count.
    pub fn procedural(count: usize, seed: u64) -> Result<Library, ShapeError> {
        let shapes = (0..count as u32)
            .into_par_iter()
            .map(|i| procedural::rock(seed, i))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Library { shapes })
    }

    /// Number of shapes.
    pub fn len(&self) -> usize {
        self.shapes.len()
    }

    /// True when there are no shapes.
    pub fn is_empty(&self) -> bool {
        self.shapes.is_empty()
    }
}
