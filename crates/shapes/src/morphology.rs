//! Morphology of a closed particle mesh (DESIGN.md "Particle shapes"): volume, surface area,
//! volume-equivalent diameter, Feret dimensions on the convex hull's principal axes,
//! flat-and-elongated ratio, sphericity, angularity index and convexity.
//!
//! Principal axes are those of the convex hull as a uniform solid (its covariance, i.e.
//! inertia, not the vertex scatter), so they depend on the shape, not on how finely it was
//! triangulated. When two or three eigenvalues coincide (a cube, a square prism, a sphere) the
//! eigenvectors are arbitrary, and so would be the box; there we pick, among the admissible
//! frames, the box of least volume (rotating calipers in the degenerate plane, with hull facet
//! normals as candidate first axes when all three coincide), which is rotation-invariant.

use ballast_mesh::TriMesh;

use crate::elliptic::ellipsoid_area;
use crate::geom::{add, cross, dot, normalize, scale, sub, symmetric_eigen};
use crate::hull::{convex_hull, HullError};
use crate::Morphology;

/// Eigenvalues closer than this (relative to the largest) are treated as equal: the
/// eigenvectors' numerical error grows as eps / gap, so below this gap they stop being a
/// reproducible frame.
pub const DEGENERATE_GAP: f64 = 1e-4;

/// Why morphology could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MorphologyError {
    /// The mesh encloses no positive volume (inside-out, flat or empty).
    #[error("the mesh encloses no positive volume ({0})")]
    NoVolume(f64),
    /// The convex hull failed.
    #[error(transparent)]
    Hull(#[from] HullError),
    /// The hull given encloses less than the mesh: it is not the mesh's convex hull.
    #[error("the convex hull ({hull}) encloses less than the mesh itself ({mesh}): not its hull")]
    HullSmallerThanMesh {
        /// Hull volume.
        hull: f64,
        /// Mesh volume.
        mesh: f64,
    },
}

/// An orthonormal frame, and the mesh's extents along its axes.
#[derive(Debug, Clone, Copy)]
pub struct FeretBox {
    /// Unit axes.
    pub axes: [[f64; 3]; 3],
    /// Extent (max - min of the projections) along each axis, in the mesh's unit.
    pub extents: [f64; 3],
}

impl Morphology {
    /// Morphology of a closed, outward-wound mesh (lengths in the mesh's unit).
    pub fn of(mesh: &TriMesh) -> Result<Morphology, MorphologyError> {
        let hull = convex_hull(&mesh.vertices)?;
        Self::with_hull(mesh, &hull)
    }

    /// Morphology of `mesh` given its convex hull (saves recomputing it).
    pub fn with_hull(mesh: &TriMesh, hull: &TriMesh) -> Result<Morphology, MorphologyError> {
        let volume = mesh.signed_volume();
        if !volume.is_finite() || volume <= 0.0 {
            return Err(MorphologyError::NoVolume(volume));
        }
        let area = mesh.area();
        let hull_volume = hull.signed_volume();
        // A closed mesh lies inside its convex hull; only rounding may make it larger (a NaN
        // hull volume is refused too).
        if hull_volume.is_nan() || hull_volume < volume * (1.0 - 1e-9) {
            return Err(MorphologyError::HullSmallerThanMesh {
                hull: hull_volume,
                mesh: volume,
            });
        }
        let fb = feret_box(hull);
        let mut e = fb.extents;
        e.sort_by(|x, y| x.total_cmp(y));
        let [a, b, c] = e;
        let pi = std::f64::consts::PI;
        let d_eq = 2.0 * (3.0 * volume / (4.0 * pi)).cbrt();
        let sphericity = (36.0 * pi * volume * volume).cbrt() / area;
        // Ellipsoid with semi-axes k a/2, k b/2, k c/2 and the particle's volume.
        let k = (6.0 * volume / (pi * a * b * c)).cbrt();
        let s_ell = ellipsoid_area(0.5 * k * a, 0.5 * k * b, 0.5 * k * c);
        Ok(Morphology {
            volume,
            area,
            d_eq,
            a,
            b,
            c,
            fer: c / a,
            sphericity,
            angularity: area / s_ell,
            convexity: volume / hull_volume,
            hull_volume,
        })
    }

    /// The same morphology for the particle scaled by `s` (lengths times s, areas s^2,
    /// volumes s^3; ratios unchanged).
    pub fn scaled(&self, s: f64) -> Morphology {
        Morphology {
            volume: self.volume * s * s * s,
            area: self.area * s * s,
            d_eq: self.d_eq * s,
            a: self.a * s,
            b: self.b * s,
            c: self.c * s,
            hull_volume: self.hull_volume * s * s * s,
            ..*self
        }
    }
}

/// Centroid and covariance (second moment about the centroid per unit volume) of a closed,
/// outward-wound mesh taken as a uniform solid.
pub fn solid_covariance(mesh: &TriMesh) -> ([f64; 3], [[f64; 3]; 3]) {
    let n = mesh.vertices.len().max(1) as f64;
    let o = mesh
        .vertices
        .iter()
        .fold([0.0; 3], |s, p| add(s, scale(*p, 1.0 / n)));
    let (mut vol, mut first) = (0.0, [0.0; 3]);
    let mut second = [[0.0; 3]; 3];
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t).map(|p| sub(p, o));
        // Tetrahedron (0, a, b, c): V = det/6, int x = V (a+b+c)/4,
        // int x x^T = V/20 (a a^T + b b^T + c c^T + s s^T), s = a + b + c.
        let v = dot(a, cross(b, c)) / 6.0;
        let s = add(add(a, b), c);
        vol += v;
        first = add(first, scale(s, v / 4.0));
        for i in 0..3 {
            for j in 0..3 {
                second[i][j] += v / 20.0 * (a[i] * a[j] + b[i] * b[j] + c[i] * c[j] + s[i] * s[j]);
            }
        }
    }
    let m = scale(first, 1.0 / vol);
    let mut cov = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            cov[i][j] = second[i][j] / vol - m[i] * m[j];
        }
    }
    (add(o, m), cov)
}

fn extent(points: &[[f64; 3]], axis: [f64; 3]) -> f64 {
    let (lo, hi) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
            let d = dot(*p, axis);
            (l.min(d), h.max(d))
        });
    hi - lo
}

/// Any unit vector perpendicular to `n`.
fn perpendicular(n: [f64; 3]) -> [f64; 3] {
    let t = if n[0].abs() < 0.6 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    normalize(cross(n, t))
}

/// 2D convex hull (Andrew's monotone chain), counter-clockwise, no collinear points.
fn hull2(mut p: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let turn = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut h: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = h.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while h.len() >= start + 2 && turn(h[h.len() - 2], h[h.len() - 1], q) <= 0.0 {
                h.pop();
            }
            h.push(q);
        }
        h.pop();
    }
    h
}

/// In the plane spanned by `u`, `v`: the unit direction (as a 3D vector) of the least-area
/// enclosing rectangle of `points` (one side is collinear with a 2D hull edge), and its area.
fn min_area_rectangle(points: &[[f64; 3]], u: [f64; 3], v: [f64; 3]) -> ([f64; 3], f64) {
    let h = hull2(points.iter().map(|p| [dot(*p, u), dot(*p, v)]).collect());
    let mut best = (u, f64::INFINITY);
    for i in 0..h.len() {
        let j = (i + 1) % h.len();
        let d = [h[j][0] - h[i][0], h[j][1] - h[i][1]];
        let l = (d[0] * d[0] + d[1] * d[1]).sqrt();
        if l <= 0.0 {
            continue;
        }
        let d = [d[0] / l, d[1] / l];
        let (mut lo0, mut hi0, mut lo1, mut hi1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for q in &h {
            let s = q[0] * d[0] + q[1] * d[1];
            let t = -q[0] * d[1] + q[1] * d[0];
            lo0 = lo0.min(s);
            hi0 = hi0.max(s);
            lo1 = lo1.min(t);
            hi1 = hi1.max(t);
        }
        let area = (hi0 - lo0) * (hi1 - lo1);
        if area < best.1 * (1.0 - 1e-12) {
            best = (normalize(add(scale(u, d[0]), scale(v, d[1]))), area);
        }
    }
    best
}

/// Frame completing `n` with the least-area rectangle in the plane perpendicular to it.
fn frame_about(points: &[[f64; 3]], n: [f64; 3]) -> ([[f64; 3]; 3], f64) {
    let u = perpendicular(n);
    let v = cross(n, u);
    let (d, area) = min_area_rectangle(points, u, v);
    ([n, d, normalize(cross(n, d))], area * extent(points, n))
}

/// The Feret box of a convex hull: its principal axes (solid covariance), or, where
/// eigenvalues are degenerate, the least-volume box among the admissible frames.
pub fn feret_box(hull: &TriMesh) -> FeretBox {
    let (_, cov) = solid_covariance(hull);
    let (l, e) = symmetric_eigen(cov);
    let top = l[2].abs().max(f64::MIN_POSITIVE);
    let g01 = (l[1] - l[0]) / top < DEGENERATE_GAP;
    let g12 = (l[2] - l[1]) / top < DEGENERATE_GAP;
    let pts = &hull.vertices;
    let axes = match (g01, g12) {
        (false, false) => e,
        // One distinct axis: the other two may turn freely about it.
        (true, false) => frame_about(pts, e[2]).0,
        (false, true) => frame_about(pts, e[0]).0,
        (true, true) => {
            // Isotropic: try each large hull facet's normal as the first axis.
            // Coplanar triangles are one facet: group them by quantised normal.
            let mut groups: std::collections::HashMap<[i64; 3], ([f64; 3], f64)> =
                std::collections::HashMap::new();
            for t in 0..hull.triangles.len() {
                let [a, b, c] = hull.corners(t);
                let n = cross(sub(b, a), sub(c, a));
                let area = 0.5 * dot(n, n).sqrt();
                if area <= 0.0 {
                    continue;
                }
                let n = normalize(n);
                let g = groups
                    .entry(n.map(|x| (x * 1e6).round() as i64))
                    .or_insert((n, 0.0));
                g.1 += area;
            }
            let mut facets: Vec<([i64; 3], [f64; 3], f64)> =
                groups.into_iter().map(|(k, (n, a))| (k, n, a)).collect();
            facets.sort_by(|x, y| y.2.total_cmp(&x.2).then(x.0.cmp(&y.0)));
            facets.truncate(24);
            let mut best = (e, f64::INFINITY);
            for (_, n, _) in facets {
                let (axes, vol) = frame_about(pts, n);
                if vol < best.1 * (1.0 - 1e-9) {
                    best = (axes, vol);
                }
            }
            best.0
        }
    };
    FeretBox {
        axes,
        extents: axes.map(|a| extent(pts, a)),
    }
}
