//! Importing scanned particles: each file is read in its unit, repaired and validated
//! (closed, manifold, outward), centred on its centroid, scaled to d_eq = 1, and given a
//! collision hull and its morphology, exactly like a procedural rock.

// A reader of untrusted files (issue 17): no unwrap, expect or unchecked indexing.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::path::{Path, PathBuf};

use ballast_core::Unit;
use rayon::prelude::*;

use crate::library::Source;
use crate::{procedural, Library, ShapeError};

/// Imports `files` (OBJ, PLY or STL, coordinates in `unit` unless a file declares its own,
/// [`ballast_mesh::declared_unit`]) as a library, in the given order,
/// with collision hulls of at most [`procedural::MAX_HULL_FACES`] triangles; also returns
/// where each shape came from. Names are the file stems, made unique with a numeric suffix.
///
/// Scans are rounder than procedural rocks: 100 hull faces leave render vertices up to ~2% of
/// d_eq outside the hull (the scans in `data/scans` need ~280 faces for 0.5%); see
/// [`import_with`] to trade hull size for tightness.
pub fn import(files: &[PathBuf], unit: Unit) -> Result<(Library, Vec<Source>), ShapeError> {
    import_with(files, unit, procedural::MAX_HULL_FACES)
}

/// [`import`] with collision hulls of at most `max_hull_faces` triangles (refinement stops
/// earlier once no render vertex is more than 0.5% of d_eq outside).
pub fn import_with(
    files: &[PathBuf],
    unit: Unit,
    max_hull_faces: usize,
) -> Result<(Library, Vec<Source>), ShapeError> {
    let mut names: Vec<String> = Vec::with_capacity(files.len());
    for f in files {
        let stem = sanitise(f);
        let mut name = stem.clone();
        let mut k = 2;
        while names.contains(&name) {
            name = format!("{stem}_{k}");
            k += 1;
        }
        names.push(name);
    }
    let shapes = files
        .par_iter()
        .zip(names)
        .enumerate()
        .map(|(i, (f, name))| {
            let (mesh, unit) = ballast_mesh::load_in_declared_unit(f, unit)?;
            let v = mesh.signed_volume();
            let d_eq_m = 2.0 * (3.0 * v / (4.0 * std::f64::consts::PI)).cbrt();
            let shape = procedural::finish(i as u32, name, mesh, max_hull_faces)?;
            Ok((
                shape,
                Source {
                    file: f.display().to_string(),
                    unit,
                    d_eq_m,
                },
            ))
        })
        .collect::<Result<Vec<_>, ShapeError>>()?;
    let (shapes, sources) = shapes.into_iter().unzip();
    Ok((Library { shapes }, sources))
}

/// File stem with anything but ASCII letters, digits, `-` and `_` replaced, so it is a safe
/// file name in the library folder.
fn sanitise(path: &Path) -> String {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let s: String = stem
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() {
        "shape".into()
    } else {
        s
    }
}

impl Library {
    /// Imports scans; see [`import`].
    pub fn import(files: &[PathBuf], unit: Unit) -> Result<(Library, Vec<Source>), ShapeError> {
        import(files, unit)
    }
}
