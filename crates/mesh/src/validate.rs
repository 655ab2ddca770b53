//! Validation and repair of triangle meshes read from files.
//!
//! Scanned meshes arrive with duplicated vertices (STL stores every corner per face), zero-area
//! faces and inconsistent winding. [`repair`] fixes what has one right answer and refuses what
//! has none: a mesh that stays open (boundary edges) or non-manifold (an edge shared by more
//! than two faces) cannot be given a volume, so it is an error, never guessed at.

use std::collections::{HashMap, VecDeque};

use crate::{cross, dot, norm, sub, TriMesh};

/// Vertices closer than this fraction of the bounding-box diagonal are one vertex. Scanners
/// and STL exporters round coordinates to ~1e-7 relative, so this merges their duplicates
/// without collapsing real detail (a 1 m object keeps features down to 1 um).
pub const MERGE_TOLERANCE: f64 = 1e-6;

/// What is wrong with a mesh that repair could not fix.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Problem {
    /// No vertices or no faces.
    #[error("the file is empty (no vertices or no triangles)")]
    Empty,
    /// A coordinate is NaN or infinite.
    #[error("vertex {0} has a non-finite coordinate")]
    NonFinite(usize),
    /// A coordinate so large that areas and volumes overflow: an export or unit error.
    #[error("vertex {vertex} has a coordinate of {value:e}, beyond +-{MAX_COORDINATE:e} (an export or unit error?)")]
    TooFar {
        /// Vertex index.
        vertex: usize,
        /// The coordinate.
        value: f64,
    },
    /// A face refers to a vertex that does not exist.
    #[error("triangle {triangle} refers to vertex {index}, but there are only {count} vertices")]
    IndexOutOfRange {
        /// Face index.
        triangle: usize,
        /// The bad vertex index.
        index: u32,
        /// Number of vertices.
        count: usize,
    },
    /// Every face was degenerate.
    #[error("all triangles are degenerate (zero area)")]
    AllDegenerate,
    /// Edges used by only one face remain after merging vertices.
    #[error("the mesh is open: {0} boundary edges (holes); a closed surface is required")]
    Open(usize),
    /// Edges used by more than two faces.
    #[error("the mesh is non-manifold: {0} edges are shared by more than two triangles")]
    NonManifold(usize),
    /// No consistent winding exists (a Moebius-like surface).
    #[error("the mesh is not orientable: its triangles cannot be wound consistently")]
    NonOrientable,
    /// The closed surface encloses no volume.
    #[error("the mesh encloses no volume")]
    ZeroVolume,
    /// More than one closed surface: a stray fragment beside the particle, or a cavity's
    /// inner shell. Their volumes, axes and hull would be of no one particle.
    #[error("the mesh is {0} separate closed surfaces (a stray fragment, or a cavity's inner shell); a particle is one")]
    Pieces(u32),
}

/// The largest coordinate [`repair`] takes, in the mesh's unit. Far beyond any real mesh,
/// georeferenced scans included (a UTM northing is ~5e6 m), and far below where the cross
/// products of areas and volumes overflow (~1e100): a mesh at 1e300 was refused as "all
/// triangles degenerate", which sent its user looking for the wrong fault.
pub const MAX_COORDINATE: f64 = 1e12;

/// [`Problem::TooFar`] for the first finite coordinate beyond [`MAX_COORDINATE`], if any
/// (a non-finite one is [`Problem::NonFinite`]'s).
pub fn too_far(vertices: &[[f64; 3]]) -> Option<Problem> {
    vertices.iter().enumerate().find_map(|(vertex, p)| {
        p.iter()
            .find(|x| x.is_finite() && x.abs() > MAX_COORDINATE)
            .map(|&value| Problem::TooFar { vertex, value })
    })
}

/// What [`repair`] changed.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RepairReport {
    /// Vertices merged into an earlier one (duplicates) or dropped as unused.
    pub merged_vertices: usize,
    /// Faces dropped because two corners coincide or the area is zero.
    pub degenerate_faces: usize,
    /// Faces dropped because another face has the same three vertices.
    pub duplicate_faces: usize,
    /// Faces whose winding was reversed.
    pub flipped_faces: usize,
}

/// Number of faces on each undirected edge `(min, max)`.
pub fn edge_face_counts(triangles: &[[u32; 3]]) -> HashMap<(u32, u32), u32> {
    let mut m = HashMap::with_capacity(triangles.len() * 3 / 2 + 1);
    for t in triangles {
        for (a, b) in directed_edges(t) {
            *m.entry((a.min(b), a.max(b))).or_insert(0) += 1;
        }
    }
    m
}

/// The three edges of a triangle in its winding order.
fn directed_edges(&[a, b, c]: &[u32; 3]) -> [(u32, u32); 3] {
    [(a, b), (b, c), (c, a)]
}

/// Merges duplicate vertices (within [`MERGE_TOLERANCE`] of the bbox diagonal), drops
/// degenerate and duplicate faces and unused vertices, checks the surface is closed and
/// manifold, winds every connected component consistently (breadth-first over shared edges)
/// and flips each component whose signed volume is negative, so normals point outward.
/// Vertex order is kept (first occurrence wins), so a clean mesh comes back unchanged.
// Indexes vertex arrays of `n` entries by vertex indices checked `< n` on entry.
#[allow(clippy::indexing_slicing)]
pub fn repair(mesh: &TriMesh) -> Result<(TriMesh, RepairReport), Problem> {
    if mesh.vertices.is_empty() || mesh.triangles.is_empty() {
        return Err(Problem::Empty);
    }
    if let Some(i) = mesh
        .vertices
        .iter()
        .position(|p| !p.iter().all(|x| x.is_finite()))
    {
        return Err(Problem::NonFinite(i));
    }
    if let Some(far) = too_far(&mesh.vertices) {
        return Err(far);
    }
    let n = mesh.vertices.len();
    for (t, tri) in mesh.triangles.iter().enumerate() {
        if let Some(&index) = tri.iter().find(|&&i| i as usize >= n) {
            return Err(Problem::IndexOutOfRange {
                triangle: t,
                index,
                count: n,
            });
        }
    }
    let mut report = RepairReport::default();
    let tol = MERGE_TOLERANCE * mesh.diagonal();
    let remap = merge_vertices(&mesh.vertices, tol);

    // Faces on the merged vertices; drop collapsed, zero-area and repeated ones.
    let mut seen = HashMap::with_capacity(mesh.triangles.len());
    let mut faces = Vec::with_capacity(mesh.triangles.len());
    let area_eps = (tol * tol).max(f64::MIN_POSITIVE);
    for tri in &mesh.triangles {
        let t = tri.map(|i| remap[i as usize]);
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            report.degenerate_faces += 1;
            continue;
        }
        let [a, b, c] = t.map(|i| mesh.vertices[i as usize]);
        if norm(cross(sub(b, a), sub(c, a))) <= area_eps {
            report.degenerate_faces += 1;
            continue;
        }
        let mut key = t;
        key.sort_unstable();
        if seen.insert(key, ()).is_some() {
            report.duplicate_faces += 1;
            continue;
        }
        faces.push(t);
    }
    if faces.is_empty() {
        return Err(Problem::AllDegenerate);
    }

    // Compact: keep only referenced vertices, in their original order.
    let mut new_index = vec![u32::MAX; n];
    let mut vertices = Vec::new();
    for t in &faces {
        for &i in t {
            if new_index[i as usize] == u32::MAX {
                new_index[i as usize] = 0;
            }
        }
    }
    for (i, slot) in new_index.iter_mut().enumerate() {
        if *slot != u32::MAX {
            *slot = vertices.len() as u32;
            vertices.push(mesh.vertices[i]);
        }
    }
    report.merged_vertices = n - vertices.len();
    for t in &mut faces {
        *t = t.map(|i| new_index[i as usize]);
    }

    let counts = edge_face_counts(&faces);
    let non_manifold = counts.values().filter(|&&c| c > 2).count();
    if non_manifold > 0 {
        return Err(Problem::NonManifold(non_manifold));
    }
    let open = counts.values().filter(|&&c| c == 1).count();
    if open > 0 {
        return Err(Problem::Open(open));
    }

    let mut out = TriMesh::new(vertices, faces);
    report.flipped_faces = orient(&mut out)?;
    if out.signed_volume() <= 0.0 {
        return Err(Problem::ZeroVolume);
    }
    Ok((out, report))
}

/// For each vertex, the index of the first earlier vertex within `tol` (or itself). A hash
/// grid with cell size `tol` so only the 27 neighbouring cells are searched.
// The grid holds indices of vertices already visited, so every lookup is in range.
#[allow(clippy::indexing_slicing)]
fn merge_vertices(vertices: &[[f64; 3]], tol: f64) -> Vec<u32> {
    if tol <= 0.0 {
        // A single point: every vertex is the same.
        let mut exact: HashMap<[u64; 3], u32> = HashMap::new();
        return vertices
            .iter()
            .enumerate()
            .map(|(i, p)| *exact.entry(p.map(f64::to_bits)).or_insert(i as u32))
            .collect();
    }
    let cell = |p: &[f64; 3]| p.map(|x| (x / tol).floor() as i64);
    let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::with_capacity(vertices.len());
    let mut remap = Vec::with_capacity(vertices.len());
    for (i, p) in vertices.iter().enumerate() {
        let c = cell(p);
        let mut found = None;
        'search: for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(list) = grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) {
                        for &j in list {
                            if norm(sub(vertices[j as usize], *p)) <= tol {
                                found = Some(j);
                                break 'search;
                            }
                        }
                    }
                }
            }
        }
        match found {
            Some(j) => remap.push(j),
            None => {
                grid.entry(c).or_default().push(i as u32);
                remap.push(i as u32);
            }
        }
    }
    remap
}

/// Winds every connected component consistently and outward. Requires a closed 2-manifold
/// (every edge on exactly two faces). Returns the number of faces flipped.
// Runs on the output of `repair`: indices compacted and in range, every edge on exactly two
// faces (so each edge lookup finds its entry and both slots are set), `nf` faces per array.
#[allow(clippy::indexing_slicing)]
fn orient(mesh: &mut TriMesh) -> Result<usize, Problem> {
    let nf = mesh.triangles.len();
    // Edge -> the (at most two) faces on it.
    let mut edge_faces: HashMap<(u32, u32), [u32; 2]> = HashMap::with_capacity(nf * 3 / 2);
    for (f, t) in mesh.triangles.iter().enumerate() {
        for (a, b) in directed_edges(t) {
            let slot = edge_faces
                .entry((a.min(b), a.max(b)))
                .or_insert([u32::MAX; 2]);
            if slot[0] == u32::MAX {
                slot[0] = f as u32;
            } else {
                slot[1] = f as u32;
            }
        }
    }
    let has_directed = |t: &[u32; 3], a: u32, b: u32| directed_edges(t).contains(&(a, b));
    let mut component = vec![u32::MAX; nf];
    let mut flipped = vec![false; nf];
    let mut n_components = 0u32;
    let mut queue = VecDeque::new();
    for start in 0..nf {
        if component[start] != u32::MAX {
            continue;
        }
        component[start] = n_components;
        queue.push_back(start);
        while let Some(f) = queue.pop_front() {
            let t = mesh.triangles[f];
            for (a, b) in directed_edges(&t) {
                let pair = edge_faces[&(a.min(b), a.max(b))];
                let g = if pair[0] as usize == f {
                    pair[1]
                } else {
                    pair[0]
                } as usize;
                // Consistent neighbours traverse the shared edge in opposite directions.
                let consistent = !has_directed(&mesh.triangles[g], a, b);
                if component[g] == u32::MAX {
                    component[g] = n_components;
                    if !consistent {
                        mesh.triangles[g].swap(1, 2);
                        flipped[g] = !flipped[g];
                    }
                    queue.push_back(g);
                } else if !consistent {
                    return Err(Problem::NonOrientable);
                }
            }
        }
        n_components += 1;
    }
    if n_components > 1 {
        return Err(Problem::Pieces(n_components));
    }
    // Signed volume per component, about the mesh's first vertex.
    let o = mesh.vertices[0];
    let mut vol = vec![0.0; n_components as usize];
    for f in 0..nf {
        let [a, b, c] = mesh.corners(f);
        vol[component[f] as usize] += dot(sub(a, o), cross(sub(b, o), sub(c, o)));
    }
    for f in 0..nf {
        if vol[component[f] as usize] < 0.0 {
            mesh.triangles[f].swap(1, 2);
            flipped[f] = !flipped[f];
        }
    }
    Ok(flipped.iter().filter(|&&x| x).count())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Unit cube [0,1]^3, 12 outward triangles.
    pub(crate) fn cube() -> TriMesh {
        let v = (0..8)
            .map(|i| [(i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64])
            .collect();
        let t = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        TriMesh::new(v, t)
    }

    /// The cube as STL stores it: three fresh vertices per face.
    fn soup(m: &TriMesh) -> TriMesh {
        let mut out = TriMesh::default();
        for t in 0..m.triangles.len() {
            let base = out.vertices.len() as u32;
            out.vertices.extend(m.corners(t));
            out.triangles.push([base, base + 1, base + 2]);
        }
        out
    }

    /// `a` and `b` as one mesh (b's vertices moved by `shift`, scaled by `scale` about 0.5).
    fn two(shift: f64, scale: f64) -> TriMesh {
        let (a, b) = (cube(), cube());
        let mut v = a.vertices.clone();
        let n = v.len() as u32;
        v.extend(
            b.vertices
                .iter()
                .map(|p| p.map(|x| 0.5 + (x - 0.5) * scale + shift)),
        );
        let mut t = a.triangles.clone();
        t.extend(b.triangles.iter().map(|f| f.map(|i| i + n)));
        TriMesh::new(v, t)
    }

    #[test]
    fn a_fragment_beside_the_particle_or_a_cavity_inside_it_is_refused() {
        // A stray piece 2 units away, and an inner shell (a void), each a second surface.
        for m in [two(2.0, 1.0), two(0.0, 0.5)] {
            assert_eq!(repair(&m).unwrap_err(), Problem::Pieces(2));
        }
        assert!(Problem::Pieces(2)
            .to_string()
            .contains("2 separate closed surfaces"));
    }

    #[test]
    fn clean_mesh_comes_back_unchanged() {
        let (m, r) = repair(&cube()).unwrap();
        assert_eq!(m, cube());
        assert_eq!(r, RepairReport::default());
    }

    #[test]
    fn triangle_soup_is_welded_into_a_closed_cube() {
        let mut s = soup(&cube());
        s.vertices[5][0] += 1e-9; // scanner rounding
        let (m, r) = repair(&s).unwrap();
        assert_eq!(m.vertices.len(), 8);
        assert_eq!(m.triangles.len(), 12);
        assert_eq!(r.merged_vertices, 36 - 8);
        assert!((m.signed_volume() - 1.0).abs() < 1e-8);
    }

    #[test]
    fn inconsistent_and_inward_winding_is_made_outward() {
        let mut c = cube();
        c.triangles[3].swap(0, 1);
        c.triangles[7].swap(1, 2);
        let (m, r) = repair(&c).unwrap();
        assert_eq!(r.flipped_faces, 2);
        assert!((m.signed_volume() - 1.0).abs() < 1e-12);
        let mut inside_out = cube();
        inside_out.flip();
        let (m, r) = repair(&inside_out).unwrap();
        assert_eq!(r.flipped_faces, 12);
        assert_eq!(m, cube());
    }

    #[test]
    fn degenerate_and_duplicate_faces_are_dropped() {
        let mut c = cube();
        c.triangles.push([0, 0, 1]);
        c.triangles.push([2, 1, 0]);
        // zero-area sliver on collinear points is dropped too
        c.vertices.push([0.5, 0.0, 0.0]);
        c.triangles.push([0, 8, 1]);
        let (m, r) = repair(&c).unwrap();
        assert_eq!(r.degenerate_faces, 2);
        assert_eq!(r.duplicate_faces, 1);
        assert_eq!(m.triangles.len(), 12);
    }

    #[test]
    fn open_mesh_is_refused_with_its_hole_count() {
        let mut c = cube();
        c.triangles.pop();
        assert_eq!(repair(&c).unwrap_err(), Problem::Open(3));
    }

    #[test]
    fn non_manifold_mesh_is_refused() {
        // A fin glued onto the edge (0,1) of the cube: that edge now has three faces.
        let mut c = cube();
        c.vertices.push([0.5, -1.0, -1.0]);
        c.triangles.push([0, 1, 8]);
        assert_eq!(repair(&c).unwrap_err(), Problem::NonManifold(1));
    }

    #[test]
    fn empty_and_broken_input_is_refused() {
        assert_eq!(repair(&TriMesh::default()).unwrap_err(), Problem::Empty);
        let mut c = cube();
        c.vertices[2][1] = f64::NAN;
        assert_eq!(repair(&c).unwrap_err(), Problem::NonFinite(2));
        let mut c = cube();
        c.vertices[3][0] = -1e300;
        let e = repair(&c).unwrap_err();
        assert_eq!(
            e.to_string(),
            "vertex 3 has a coordinate of -1e300, beyond +-1e12 (an export or unit error?)"
        );
        let mut c = cube();
        c.vertices.iter_mut().for_each(|p| p[2] += 5.5e6); // a UTM northing
        assert!(repair(&c).is_ok());
        let mut c = cube();
        c.triangles[0][0] = 99;
        assert!(matches!(
            repair(&c).unwrap_err(),
            Problem::IndexOutOfRange { index: 99, .. }
        ));
    }
}
