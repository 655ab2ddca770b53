//! Convex hulls in f64 (Qhull), validated, and the simplified collision hull.
//!
//! The hull is Qhull's (the `qhull` crate, which compiles Qhull's own C sources: the library
//! scipy and trimesh use). Measured on `shared/data/hull-cases`, the two shipped scans and the
//! 120 render meshes of the built-in library before choosing (2026-12-15):
//! - Qhull: every hull right (every point inside, volumes equal to scipy's within 1e-10);
//!   ~1 ms per rock mesh.
//! - parry3d-f64 0.31.1 (`try_convex_hull`): non-convex output on 30 of the 120 built-in rock
//!   meshes (input points up to 2.3% of the diagonal outside), which have many exactly coplanar
//!   facet points; 2-3x faster, but speed does not matter here.
//! - the incremental hull written here before: hulls 1.9-2.1x too large on two of the four
//!   hull-cases (a visible region that was not the true one on dented, subdivided meshes).
//!
//! Every hull is checked before it is returned ([`validate`]): closed, outward-wound, every
//! input point inside every face plane, so a wrong hull is an error and never a silent number.
//! Output vertices are bit-exact copies of the input points, so volumes and moments are
//! f64-exact.

use std::collections::HashMap;

use ballast_mesh::TriMesh;

use crate::geom::{cross, dot, norm, sub};

/// Why a hull could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HullError {
    /// Fewer than four points, all coplanar or collinear: no solid hull exists.
    #[error("no convex hull: the points are degenerate ({0})")]
    Degenerate(String),
    /// The hull failed its check (a Qhull failure, or a result that is not the hull).
    #[error("convex hull failed its check: {0}")]
    Invalid(String),
}

/// Relative tolerance (of the points' bounding-box diagonal) within which a point counts as on
/// a face plane, and below which a point set counts as flat.
pub const HULL_TOLERANCE_REL: f64 = 1e-9;

/// Convex hull of `points` as a closed, outward-wound triangle mesh whose vertices are exactly
/// (bit for bit) a subset of `points`. Points on a facet but not at its corners are left out.
pub fn convex_hull(points: &[[f64; 3]]) -> Result<TriMesh, HullError> {
    check_solid(points)?;
    let hull = qhull_hull(points)?;
    validate(&hull, points)?;
    Ok(hull)
}

/// Refuses point sets without a solid hull before Qhull sees them, so that Qhull only reports
/// real failures (it would print a long diagnostic for each flat input).
fn check_solid(points: &[[f64; 3]]) -> Result<(), HullError> {
    let deg = |m: &str| Err(HullError::Degenerate(m.to_string()));
    if points.len() < 4 {
        return deg("fewer than four points");
    }
    if points.iter().any(|p| !p.iter().all(|x| x.is_finite())) {
        return deg("non-finite point");
    }
    let diag = diagonal(points);
    if diag.is_nan() || diag <= 0.0 {
        return deg("all points coincide");
    }
    let far = |from: &dyn Fn(&[f64; 3]) -> f64| {
        (0..points.len())
            .max_by(|&i, &j| {
                from(&points[i])
                    .total_cmp(&from(&points[j]))
                    .then(j.cmp(&i))
            })
            .unwrap_or(0)
    };
    let p0 = points[far(&|p| -p[0])];
    let p1 = points[far(&|p| norm(sub(*p, p0)))];
    let axis = sub(p1, p0);
    let p2 = points[far(&|p| norm(cross(sub(*p, p0), axis)))];
    let n = cross(axis, sub(p2, p0));
    let eps = HULL_TOLERANCE_REL * diag;
    if norm(n) <= eps * norm(axis) {
        return deg("collinear points");
    }
    let p3 = points[far(&|p| dot(sub(*p, p0), n).abs())];
    if dot(sub(p3, p0), n).abs() <= eps * norm(n) {
        return deg("coplanar points");
    }
    Ok(())
}

fn diagonal(points: &[[f64; 3]]) -> f64 {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for i in 0..3 {
            lo[i] = lo[i].min(p[i]);
            hi[i] = hi[i].max(p[i]);
        }
    }
    norm(sub(hi, lo))
}

/// Qhull with triangulated output (`Qt`), each triangle wound to agree with its facet's
/// outward normal, compacted to the vertices used (kept in input order).
fn qhull_hull(points: &[[f64; 3]]) -> Result<TriMesh, HullError> {
    let failed = |e: qhull::QhError| HullError::Invalid(format!("Qhull: {:?}", e.kind));
    // stderr is not captured: capturing makes the qhull crate open a temporary file per call
    // (and panic when it cannot); `check_solid` keeps Qhull from failing on degenerate input.
    let qh = qhull::Qh::builder()
        .capture_stderr(false)
        .triangulate(true)
        .build_from_iter(points.iter().copied())
        .map_err(failed)?;
    let mut triangles = Vec::with_capacity(qh.num_facets());
    for f in qh.facets() {
        let bad = |m: &str| HullError::Invalid(format!("Qhull facet {}: {m}", f.id()));
        let idx: Vec<usize> = f
            .vertices()
            .ok_or_else(|| bad("no vertices"))?
            .iter()
            .map(|v| v.index(&qh))
            .collect::<Option<_>>()
            .ok_or_else(|| bad("a vertex that is not an input point"))?;
        let normal = f.normal().ok_or_else(|| bad("no normal"))?;
        let [a, b, c] = <[usize; 3]>::try_from(idx.as_slice())
            .map_err(|_| bad(&format!("{} vertices, not 3", idx.len())))?;
        let turn = cross(sub(points[b], points[a]), sub(points[c], points[a]));
        let outward = dot(turn, [normal[0], normal[1], normal[2]]) >= 0.0;
        let t = if outward { [a, b, c] } else { [a, c, b] };
        triangles.push(t.map(|i| i as u32));
    }
    let mut used: Vec<u32> = triangles.iter().flatten().copied().collect();
    used.sort_unstable();
    used.dedup();
    let local: HashMap<u32, u32> = used
        .iter()
        .enumerate()
        .map(|(k, &i)| (i, k as u32))
        .collect();
    Ok(TriMesh::new(
        used.iter().map(|&i| points[i as usize]).collect(),
        triangles.iter().map(|t| t.map(|i| local[&i])).collect(),
    ))
}

/// Checks that `hull` is the convex hull's boundary for `points`: closed (every directed edge
/// has exactly one twin), outward-wound (positive volume, no face plane with `hull` vertices
/// beyond it) and containing every point of `points` within [`HULL_TOLERANCE_REL`] of the
/// diagonal of `points`.
pub fn validate(hull: &TriMesh, points: &[[f64; 3]]) -> Result<(), HullError> {
    let bad = |m: String| Err(HullError::Invalid(m));
    if hull.triangles.len() < 4 {
        return bad(format!("{} triangles", hull.triangles.len()));
    }
    let mut edges: HashMap<(u32, u32), u32> = HashMap::with_capacity(3 * hull.triangles.len());
    for t in &hull.triangles {
        for e in 0..3 {
            *edges.entry((t[e], t[(e + 1) % 3])).or_default() += 1;
        }
    }
    if let Some((&(a, b), n)) = edges
        .iter()
        .find(|(&(a, b), &n)| n != 1 || edges.get(&(b, a)) != Some(&1))
    {
        return bad(format!(
            "not a closed, consistently wound surface (edge {a}-{b} used {n} times, its twin {} times)",
            edges.get(&(b, a)).copied().unwrap_or(0)
        ));
    }
    let volume = hull.signed_volume();
    if !(volume.is_finite() && volume > 0.0) {
        return bad(format!("volume {volume} is not positive (inside-out)"));
    }
    let tol = HULL_TOLERANCE_REL * diagonal(points).max(hull.diagonal());
    let pl = planes(hull);
    for (k, p) in points.iter().chain(&hull.vertices).enumerate() {
        let h = outside(&pl, *p);
        if h > tol {
            let what = if k < points.len() {
                format!("input point {k}")
            } else {
                format!("hull vertex {}", k - points.len())
            };
            return bad(format!(
                "{what} lies {h:.3e} outside a face plane (tolerance {tol:.3e}): not convex"
            ));
        }
    }
    Ok(())
}

/// Outward unit normal and offset of each face of a convex mesh: points x inside satisfy
/// n . x <= d for every face.
fn planes(hull: &TriMesh) -> Vec<([f64; 3], f64)> {
    // Sliver triangles (nearly collinear corners, which hulls of cut polyhedra have) have
    // ill-defined normals; the faces around them bound the solid on their own.
    let d = hull.diagonal();
    let min_double_area = 1e-9 * d * d;
    (0..hull.triangles.len())
        .filter_map(|t| {
            let [a, b, c] = hull.corners(t);
            let n = cross(sub(b, a), sub(c, a));
            let l = norm(n);
            (l > min_double_area).then(|| {
                let n = n.map(|x| x / l);
                (n, dot(n, a))
            })
        })
        .collect()
}

/// How far `p` lies outside a convex mesh given by its face planes (<= 0 inside). This is the
/// largest plane distance, a lower bound of the Euclidean distance to the hull that is exact
/// whenever the nearest hull point is on a face.
fn outside(planes: &[([f64; 3], f64)], p: [f64; 3]) -> f64 {
    planes
        .iter()
        .map(|(n, d)| dot(*n, p) - d)
        .fold(f64::NEG_INFINITY, f64::max)
}

/// For each of `points`, how far it lies beyond the farthest face plane of the convex mesh
/// `hull` (<= 0 inside): a lower bound of its Euclidean distance outside, cheaper than
/// [`max_outside`]'s.
pub fn plane_excess(hull: &TriMesh, points: &[[f64; 3]]) -> Vec<f64> {
    let pl = planes(hull);
    points.iter().map(|&p| outside(&pl, p)).collect()
}

/// Closest point to `p` on triangle `abc` (Ericson, Real-Time Collision Detection, 5.1.5:
/// classify `p` against the triangle's Voronoi regions).
fn closest_on_triangle(p: [f64; 3], a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> [f64; 3] {
    let at = |o: [f64; 3], d: [f64; 3], t: f64| [o[0] + d[0] * t, o[1] + d[1] * t, o[2] + d[2] * t];
    let (ab, ac, ap) = (sub(b, a), sub(c, a), sub(p, a));
    let (d1, d2) = (dot(ab, ap), dot(ac, ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = sub(p, b);
    let (d3, d4) = (dot(ab, bp), dot(ac, bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return at(a, ab, d1 / (d1 - d3));
    }
    let cp = sub(p, c);
    let (d5, d6) = (dot(ab, cp), dot(ac, cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return at(a, ac, d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        return at(b, sub(c, b), (d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    at(at(a, ab, vb * denom), ac, vc * denom)
}

/// Euclidean distance from `p` to the convex mesh `hull` when `p` is outside it (then the
/// nearest solid point is on the surface); the (negative or zero) plane distance inside.
fn distance_outside(hull: &TriMesh, planes: &[([f64; 3], f64)], p: [f64; 3]) -> f64 {
    let h = outside(planes, p);
    if h <= 0.0 {
        return h;
    }
    (0..hull.triangles.len())
        .map(|t| {
            let [a, b, c] = hull.corners(t);
            norm(sub(p, closest_on_triangle(p, a, b, c)))
        })
        .fold(f64::INFINITY, f64::min)
}

/// Largest Euclidean distance by which any of `points` lies outside the convex mesh `hull`
/// (<= 0 when all are inside).
pub fn max_outside(hull: &TriMesh, points: &[[f64; 3]]) -> f64 {
    let pl = planes(hull);
    points
        .iter()
        .map(|&p| distance_outside(hull, &pl, p))
        .fold(f64::NEG_INFINITY, f64::max)
}

/// A simplified convex collision hull of `full` (itself a convex hull): start from the six
/// axis-extreme vertices, then repeatedly add the vertex of `full` that lies farthest outside
/// the current hull (greedy refinement), until none is more than `tolerance` outside or the
/// next step would exceed `max_faces` triangles. Returns the hull and the largest remaining
/// outside distance (same unit as the mesh).
pub fn collision_hull(
    full: &TriMesh,
    max_faces: usize,
    tolerance: f64,
) -> Result<(TriMesh, f64), HullError> {
    let cand = &full.vertices;
    if full.triangles.len() <= max_faces {
        return Ok((full.clone(), 0.0));
    }
    let mut chosen: Vec<usize> = Vec::new();
    for axis in 0..3 {
        let by = |i: &usize, j: &usize| cand[*i][axis].total_cmp(&cand[*j][axis]).then(i.cmp(j));
        let all: Vec<usize> = (0..cand.len()).collect();
        for idx in [
            all.iter().min_by(|a, b| by(a, b)),
            all.iter().max_by(|a, b| by(a, b)),
        ]
        .into_iter()
        .flatten()
        {
            if !chosen.contains(idx) {
                chosen.push(*idx);
            }
        }
    }
    let hull_of = |chosen: &[usize]| {
        let pts: Vec<[f64; 3]> = chosen.iter().map(|&i| cand[i]).collect();
        convex_hull(&pts)
    };
    // Six extremes can be coplanar for very flat input; add the farthest point off that
    // plane set until a solid hull exists.
    let mut hull = loop {
        match hull_of(&chosen) {
            Ok(h) => break h,
            Err(e) => {
                if chosen.len() >= cand.len() {
                    return Err(e);
                }
                let c0 = cand[chosen[0]];
                let far = (0..cand.len())
                    .filter(|i| !chosen.contains(i))
                    .max_by(|&i, &j| {
                        let d = |k: usize| norm(sub(cand[k], c0));
                        d(i).total_cmp(&d(j)).then(j.cmp(&i))
                    })
                    .ok_or(e)?;
                chosen.push(far);
            }
        }
    };
    loop {
        let pl = planes(&hull);
        let (best, dist) = (0..cand.len())
            .map(|i| (i, distance_outside(&hull, &pl, cand[i])))
            .fold((usize::MAX, f64::NEG_INFINITY), |acc, x| {
                if x.1 > acc.1 {
                    x
                } else {
                    acc
                }
            });
        if dist <= tolerance || best == usize::MAX {
            return Ok((hull, dist.max(0.0)));
        }
        chosen.push(best);
        let next = hull_of(&chosen)?;
        if next.triangles.len() > max_faces {
            return Ok((hull, dist));
        }
        hull = next;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_of_cube_corners_and_interior_points_is_the_cube() {
        let mut pts: Vec<[f64; 3]> = (0..8)
            .map(|i| [(i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64])
            .collect();
        pts.push([0.5, 0.5, 0.5]);
        pts.push([0.2, 0.7, 0.3]);
        let h = convex_hull(&pts).unwrap();
        assert!((h.signed_volume() - 1.0).abs() < 1e-12);
        assert_eq!(h.vertices.len(), 8);
        assert!(h.vertices.iter().all(|v| pts[..8].contains(v)));
    }

    #[test]
    fn outside_distance_is_euclidean_at_faces_edges_and_corners() {
        let pts: Vec<[f64; 3]> = (0..8)
            .map(|i| [(i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64])
            .collect();
        let h = convex_hull(&pts).unwrap();
        let d = |p: [f64; 3]| max_outside(&h, &[p]);
        assert!((d([2.0, 0.5, 0.5]) - 1.0).abs() < 1e-12);
        assert!((d([2.0, 2.0, 0.5]) - 2f64.sqrt()).abs() < 1e-12);
        assert!((d([2.0, 2.0, 2.0]) - 3f64.sqrt()).abs() < 1e-12);
        assert!(d([0.5, 0.5, 0.75]) <= -0.25 + 1e-12);
    }

    #[test]
    fn flat_points_have_no_hull() {
        let pts: Vec<[f64; 3]> = (0..10).map(|i| [i as f64, (i * i) as f64, 0.0]).collect();
        assert!(convex_hull(&pts).is_err());
        assert!(convex_hull(&pts[..3]).is_err());
    }
}
