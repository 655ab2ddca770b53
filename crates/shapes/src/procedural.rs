//! Procedural crushed rock.
//!
//! Each rock starts as the convex hull of 16-30 random points on a radially perturbed
//! ellipsoid (random a:b:c, flat-and-elongated ratio drawn log-normally around 1.9), which
//! gives large planar facets meeting at sharp edges. A few planar fracture cuts take off caps,
//! as crushing does. The faceted polyhedron is subdivided (midpoints, so facets stay flat and
//! edges sharp) to 2k-8k triangles and displaced inward along vertex normals by a few smooth
//! dents and a faint ripple, fading to zero at the sharp edges. That makes it slightly
//! non-convex (median convexity 0.965 for the built-in library) while every render vertex
//! stays inside the original polyhedron, which is also its convex hull. Finally it is centred
//! on its centroid and scaled to volume-equivalent diameter 1.
//!
//! Randomness comes from `SeedKey { seed, scene: 0, stage: "shapes", item: index }`, so any
//! shape can be built alone, in any order, on any thread, with identical bytes.

use std::collections::HashMap;

use ballast_core::{Rng, SeedKey};
use ballast_mesh::{validate, TriMesh};

use crate::geom::{add, cross, dot, norm, normalize, scale, sub};
use crate::hull::{collision_hull, convex_hull};
use crate::{Morphology, Shape, ShapeError};

/// Render meshes are subdivided until they have at least this many triangles.
pub const MIN_RENDER_TRIANGLES: usize = 2000;
/// Collision hulls have at most this many triangles.
pub const MAX_HULL_FACES: usize = 100;
/// No render vertex may lie farther outside the collision hull than this fraction of d_eq.
pub const HULL_TOLERANCE: f64 = 0.005;

/// Builds shape `index` of the procedural library with dataset `seed`.
pub fn rock(seed: u64, index: u32) -> Result<Shape, ShapeError> {
    let mut rng = SeedKey::new(seed, 0, "shapes").item(index as u64).rng();
    // A draw can (rarely) produce a degenerate polyhedron; draw again from the same stream.
    let mut last = None;
    for _ in 0..8 {
        match attempt(&mut rng) {
            Ok(mesh) => return finish(index, format!("rock_{index:04}"), mesh, MAX_HULL_FACES),
            Err(e) => last = Some(e),
        }
    }
    Err(last.unwrap_or(ShapeError::Generation("no attempt".into())))
}

/// Normalises `mesh` (centroid at origin, d_eq = 1), builds its collision hull (at most
/// `max_hull_faces` triangles) and morphology.
pub(crate) fn finish(
    id: u32,
    name: String,
    mut mesh: TriMesh,
    max_hull_faces: usize,
) -> Result<Shape, ShapeError> {
    let c = mesh.centroid();
    mesh.translate(scale(c, -1.0));
    let v = mesh.signed_volume();
    if v.is_nan() || v <= 0.0 {
        return Err(ShapeError::Generation(format!("{name}: no volume")));
    }
    let d_eq = 2.0 * (3.0 * v / (4.0 * std::f64::consts::PI)).cbrt();
    mesh.scale(1.0 / d_eq);
    let named = |e: &dyn std::fmt::Display| ShapeError::Invalid {
        name: name.clone(),
        reason: e.to_string(),
    };
    let full = convex_hull(&mesh.vertices).map_err(|e| named(&e))?;
    let (hull, _) = collision_hull(&full, max_hull_faces, HULL_TOLERANCE).map_err(|e| named(&e))?;
    let morphology = Morphology::with_hull(&mesh, &full).map_err(|e| named(&e))?;
    Ok(Shape {
        id,
        name,
        mesh,
        hull,
        morphology,
    })
}

fn attempt(rng: &mut Rng) -> Result<TriMesh, ShapeError> {
    // Proportions: c = 1, FER = c/a log-normal, b geometrically between.
    let fer = (0.62 + 0.25 * rng.normal()).exp().clamp(1.15, 3.3);
    let a = 1.0 / fer;
    let b = a * fer.powf(rng.range(0.25, 0.75));
    let semi = [a, b, 1.0];
    let n_points = rng.int_range(16, 30) as usize;
    let mut pts = Vec::with_capacity(n_points);
    for _ in 0..n_points {
        let d = rng.unit_vector();
        let r = (1.0 + 0.16 * rng.normal()).clamp(0.65, 1.35);
        pts.push([0, 1, 2].map(|i| d[i] * semi[i] * r));
    }
    let mut poly = convex_hull(&pts)?;
    let cuts = rng.int_range(1, 4);
    for _ in 0..cuts {
        let n = rng.unit_vector();
        let reach = poly
            .vertices
            .iter()
            .map(|p| dot(*p, n))
            .fold(f64::NEG_INFINITY, f64::max);
        let depth = rng.range(0.70, 0.92);
        poly = cut(&poly, n, reach * depth)?;
    }
    let edges = feature_edges(&poly);
    let mut mesh = poly;
    while mesh.triangles.len() < MIN_RENDER_TRIANGLES {
        mesh = subdivide(&mesh);
    }
    displace(&mut mesh, &edges, rng);
    let (mesh, _) = validate::repair(&mesh)
        .map_err(|p| ShapeError::Generation(format!("generated mesh invalid: {p}")))?;
    Ok(mesh)
}

/// The convex polyhedron `poly` with the part beyond the plane n . x = d removed: the hull of
/// its vertices inside plus the points where its edges cross the plane.
fn cut(poly: &TriMesh, n: [f64; 3], d: f64) -> Result<TriMesh, ShapeError> {
    let side: Vec<f64> = poly.vertices.iter().map(|p| dot(*p, n) - d).collect();
    let mut pts: Vec<[f64; 3]> = poly
        .vertices
        .iter()
        .zip(&side)
        .filter(|(_, &s)| s <= 0.0)
        .map(|(p, _)| *p)
        .collect();
    let mut seen = HashMap::new();
    for t in &poly.triangles {
        for e in 0..3 {
            let (i, j) = (t[e] as usize, t[(e + 1) % 3] as usize);
            if (side[i] > 0.0) != (side[j] > 0.0) && seen.insert((i.min(j), i.max(j)), ()).is_none()
            {
                let f = side[i] / (side[i] - side[j]);
                let (p, q) = (poly.vertices[i], poly.vertices[j]);
                pts.push(add(p, scale(sub(q, p), f)));
            }
        }
    }
    Ok(convex_hull(&pts)?)
}

/// The sharp edges of a convex polyhedron: edges whose two faces are not coplanar (the
/// diagonals that triangulate a planar facet are not features).
fn feature_edges(poly: &TriMesh) -> Vec<([f64; 3], [f64; 3])> {
    let mut faces: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    for (f, t) in poly.triangles.iter().enumerate() {
        for e in 0..3 {
            let (a, b) = (t[e], t[(e + 1) % 3]);
            faces.entry((a.min(b), a.max(b))).or_default().push(f);
        }
    }
    let normal = |f: usize| {
        let [a, b, c] = poly.corners(f);
        normalize(cross(sub(b, a), sub(c, a)))
    };
    let mut out: Vec<_> = faces
        .into_iter()
        .filter(|(_, fs)| fs.len() != 2 || dot(normal(fs[0]), normal(fs[1])) < 1.0 - 1e-6)
        .map(|((a, b), _)| (poly.vertices[a as usize], poly.vertices[b as usize]))
        .collect();
    // HashMap order is random; the displacement does not depend on order, but keep it fixed.
    out.sort_by(|x, y| x.0.partial_cmp(&y.0).unwrap_or(std::cmp::Ordering::Equal));
    out
}

/// Distance from `p` to the segment `ab`.
fn segment_distance(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> f64 {
    let ab = sub(b, a);
    let t = (dot(sub(p, a), ab) / dot(ab, ab).max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
    norm(sub(p, add(a, scale(ab, t))))
}

/// One 1-to-4 midpoint subdivision; shared edges get one shared midpoint, so the result is
/// closed whenever the input is.
fn subdivide(m: &TriMesh) -> TriMesh {
    let mut vertices = m.vertices.clone();
    let mut mid: HashMap<(u32, u32), u32> = HashMap::with_capacity(m.triangles.len() * 2);
    let mut midpoint = |a: u32, b: u32, vertices: &mut Vec<[f64; 3]>| {
        *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
            let p = scale(add(vertices[a as usize], vertices[b as usize]), 0.5);
            vertices.push(p);
            (vertices.len() - 1) as u32
        })
    };
    let mut triangles = Vec::with_capacity(m.triangles.len() * 4);
    for &[a, b, c] in &m.triangles {
        let ab = midpoint(a, b, &mut vertices);
        let bc = midpoint(b, c, &mut vertices);
        let ca = midpoint(c, a, &mut vertices);
        triangles.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    TriMesh::new(vertices, triangles)
}

/// Inward displacement along area-weighted vertex normals: a few Gaussian dents (the
/// concavities of real ballast) and a faint ripple (surface roughness), both >= 0 so no
/// vertex moves outside the faceted polyhedron. Both fade to zero at the polyhedron's sharp
/// edges, which therefore stay sharp and stay the hull: the render mesh's convex hull is the
/// faceted polyhedron itself, and a ~100-face collision hull can contain it exactly.
fn displace(mesh: &mut TriMesh, edges: &[([f64; 3], [f64; 3])], rng: &mut Rng) {
    let mut normals = vec![[0.0; 3]; mesh.vertices.len()];
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t);
        let n = cross(sub(b, a), sub(c, a));
        for &i in &mesh.triangles[t] {
            normals[i as usize] = add(normals[i as usize], n);
        }
    }
    let normals: Vec<[f64; 3]> = normals.into_iter().map(normalize).collect();
    let (lo, hi) = mesh.bounds();
    let size = norm(sub(hi, lo)) / 3f64.sqrt();
    let n_dents = rng.int_range(2, 6) as usize;
    let dents: Vec<([f64; 3], f64, f64)> = (0..n_dents)
        .map(|_| {
            let v = mesh.vertices[rng.index(mesh.vertices.len())];
            let sigma = size * rng.range(0.10, 0.25);
            let depth = size * rng.range(0.01, 0.035);
            (v, 1.0 / (2.0 * sigma * sigma), depth)
        })
        .collect();
    let ripple_amp = size * rng.range(0.002, 0.006);
    let waves: Vec<([f64; 3], f64)> = (0..6)
        .map(|_| {
            let k = scale(rng.unit_vector(), rng.range(6.0, 14.0) / size);
            (k, rng.range(0.0, std::f64::consts::TAU))
        })
        .collect();
    let fade = size * 0.08;
    for (p, n) in mesh.vertices.iter_mut().zip(&normals) {
        let e = edges
            .iter()
            .map(|(a, b)| segment_distance(*p, *a, *b))
            .fold(f64::INFINITY, f64::min);
        let x = (e / fade).min(1.0);
        let weight = x * x * (3.0 - 2.0 * x);
        if weight <= 0.0 {
            continue;
        }
        let mut d = 0.0;
        for (c, inv, depth) in &dents {
            let r = sub(*p, *c);
            d += depth * (-dot(r, r) * inv).exp();
        }
        let w: f64 = waves
            .iter()
            .map(|(k, ph)| (dot(*k, *p) + ph).sin())
            .sum::<f64>();
        d += ripple_amp * (0.5 + w / (2.0 * waves.len() as f64));
        *p = sub(*p, scale(*n, d * weight));
    }
}
