//! Convex hulls that are always right: the meshes whose hull we once got wrong, against Qhull's
//! figures; a thousand generated non-convex rocks and the degenerate inputs, checked for
//! containment, convexity and volume, and against scipy's `ConvexHull` where Python is at hand.

mod common;

use std::path::PathBuf;
use std::process::Command;

use ballast_core::{Rng, Unit};
use ballast_mesh::TriMesh;
use ballast_shapes::hull::{convex_hull, max_outside, validate, HullError, HULL_TOLERANCE_REL};
use ballast_shapes::Morphology;
use common::icosphere;

fn hull_cases() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/hull-cases")
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn hull_cases_have_qhulls_hull_volume_and_convexity_within_1e_9() {
    let csv = std::fs::read_to_string(hull_cases().join("expected.csv")).unwrap();
    let mut rows = 0;
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let (file, volume, hull_volume, convexity) = (
            f[0],
            f[2].parse::<f64>().unwrap(),
            f[3].parse::<f64>().unwrap(),
            f[4].parse::<f64>().unwrap(),
        );
        // Unit::M keeps the file's numbers (mm) as they are, like expected.csv.
        let mesh = ballast_mesh::load(&hull_cases().join(file), Unit::M).unwrap();
        let hull = convex_hull(&mesh.vertices).unwrap();
        let m = Morphology::of(&mesh).unwrap();
        assert!(
            rel(mesh.signed_volume(), volume) < 1e-9,
            "{file}: mesh volume"
        );
        assert!(
            rel(hull.signed_volume(), hull_volume) < 1e-9,
            "{file}: hull volume {} against Qhull's {hull_volume}",
            hull.signed_volume()
        );
        assert!(
            rel(m.hull_volume, hull_volume) < 1e-9 && rel(m.convexity, convexity) < 1e-9,
            "{file}: convexity {} against Qhull's {convexity}",
            m.convexity
        );
        rows += 1;
    }
    assert_eq!(rows, 4);
}

/// A closed, consistently wound, non-convex rock: an icosphere with radial noise, one or two
/// dents, and flat fracture cuts (vertices beyond a plane pulled onto it along their ray, which
/// leaves many nearly coplanar points, the hard case for hulls); then stretched, rotated and
/// moved far from the origin, in mm or in m. Star-shaped about its centre, so never
/// self-intersecting.
fn rock(rng: &mut Rng, k: usize) -> TriMesh {
    let mut m = icosphere(if k.is_multiple_of(3) { 3 } else { 2 });
    let dents: Vec<([f64; 3], f64, f64)> = (0..1 + k % 2)
        .map(|_| (rng.unit_vector(), rng.range(0.5, 0.9), rng.range(0.2, 0.5)))
        .collect();
    let cuts: Vec<([f64; 3], f64)> = (0..rng.int_range(0, 4))
        .map(|_| (rng.unit_vector(), rng.range(0.6, 0.9)))
        .collect();
    for v in &mut m.vertices {
        let mut r = 1.0 + 0.12 * rng.normal().clamp(-2.5, 2.5);
        for (d, cos_max, depth) in &dents {
            let c = v[0] * d[0] + v[1] * d[1] + v[2] * d[2];
            if c > *cos_max {
                let t = (c - cos_max) / (1.0 - cos_max);
                r *= 1.0 - depth * t * t * (3.0 - 2.0 * t);
            }
        }
        *v = v.map(|x| x * r);
        for (n, d) in &cuts {
            let h = v[0] * n[0] + v[1] * n[1] + v[2] * n[2];
            if h > *d {
                *v = v.map(|x| x * d / h);
            }
        }
    }
    let semi = [rng.range(0.4, 1.0), rng.range(0.6, 1.0), 1.0];
    let q = rng.rotation();
    let size = if k.is_multiple_of(2) {
        rng.range(10.0, 60.0) // mm
    } else {
        rng.range(0.01, 0.06) // m
    };
    let far = rng
        .unit_vector()
        .map(|x| x * size * rng.range(100.0, 3000.0));
    for v in &mut m.vertices {
        let s = [v[0] * semi[0], v[1] * semi[1], v[2] * semi[2]];
        let r = rotate(q, s);
        *v = [0, 1, 2].map(|i| r[i] * size + far[i]);
    }
    m
}

/// `v` rotated by the unit quaternion `q` = [w, x, y, z].
fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [w, x, y, z] = q;
    let u = [x, y, z];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let t = cross(u, v).map(|c| 2.0 * c);
    let ut = cross(u, t);
    [0, 1, 2].map(|i| v[i] + w * t[i] + ut[i])
}

/// The properties every hull must have: valid (closed, outward, convex, containing), every
/// point inside by Euclidean distance, vertices taken from the input bit for bit, and at least
/// the mesh's own volume.
fn assert_hull_of(mesh: &TriMesh, what: &str) -> TriMesh {
    let hull = convex_hull(&mesh.vertices).unwrap_or_else(|e| panic!("{what}: {e}"));
    validate(&hull, &mesh.vertices).unwrap_or_else(|e| panic!("{what}: {e}"));
    let tol = HULL_TOLERANCE_REL * mesh.diagonal();
    let out = max_outside(&hull, &mesh.vertices);
    assert!(
        out <= tol,
        "{what}: a point {out:e} outside (tolerance {tol:e})"
    );
    assert!(
        hull.vertices.iter().all(|v| mesh.vertices.contains(v)),
        "{what}: hull vertex not an input point"
    );
    let (hv, mv) = (hull.signed_volume(), mesh.signed_volume());
    assert!(mv > 0.0, "{what}: generated mesh inside out");
    assert!(hv >= mv * (1.0 - 1e-12), "{what}: hull {hv} < mesh {mv}");
    hull
}

#[test]
fn a_thousand_dented_rocks_have_hulls_that_contain_them_and_agree_with_scipy() {
    let mut rng = Rng::from_seed(20261215);
    let mut volumes = Vec::new();
    let mut points = Vec::new();
    let mut non_convex = 0;
    for k in 0..1000 {
        let mesh = rock(&mut rng, k);
        let hull = assert_hull_of(&mesh, &format!("rock {k}"));
        if mesh.signed_volume() < 0.995 * hull.signed_volume() {
            non_convex += 1;
        }
        volumes.push(hull.signed_volume());
        points.push(mesh.vertices);
    }
    // The generator must really make non-convex meshes, or the test checks too little.
    assert!(non_convex > 900, "only {non_convex} of 1000 are non-convex");
    let Some(py) = ballast_core::interop::python("scipy ConvexHull cross-check") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("points.json");
    std::fs::write(&input, serde_json::to_vec(&points).unwrap()).unwrap();
    let script = "import json, sys\nfrom scipy.spatial import ConvexHull\n\
                  pts = json.load(open(sys.argv[1]))\n\
                  print(json.dumps([ConvexHull(p).volume for p in pts]))\n";
    let out = Command::new(py)
        .arg("-c")
        .arg(script)
        .arg(&input)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let scipy: Vec<f64> = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(scipy.len(), volumes.len());
    for (k, (ours, theirs)) in volumes.iter().zip(&scipy).enumerate() {
        assert!(
            rel(*ours, *theirs) < 1e-9,
            "rock {k}: hull volume {ours} but scipy's is {theirs}"
        );
    }
}

#[test]
fn duplicated_points_and_thin_slabs_still_get_the_right_hull() {
    let mut rng = Rng::from_seed(7);
    let mesh = rock(&mut rng, 1);
    let plain = convex_hull(&mesh.vertices).unwrap();
    let mut dup = mesh.vertices.clone();
    dup.extend_from_slice(&mesh.vertices);
    dup.extend(mesh.vertices.iter().step_by(3));
    let h = convex_hull(&dup).unwrap();
    assert!(rel(h.signed_volume(), plain.signed_volume()) < 1e-12);
    // A slab 1e-6 of its width thick: a hull still exists and holds every point.
    for thickness in [1e-3, 1e-6] {
        let pts: Vec<[f64; 3]> = (0..400)
            .map(|_| {
                let (x, y) = (rng.range(-1.0, 1.0), rng.range(-1.0, 1.0));
                let z = if rng.uniform() < 0.5 { 0.0 } else { thickness };
                [x * 30.0 + 500.0, y * 20.0 - 800.0, z * 30.0 + 1200.0]
            })
            .collect();
        let h = convex_hull(&pts).unwrap();
        validate(&h, &pts).unwrap();
        assert!(max_outside(&h, &pts) <= HULL_TOLERANCE_REL * 80.0);
    }
}

#[test]
fn flat_collinear_and_tiny_inputs_are_a_clear_error_not_a_hull() {
    let degenerate = |pts: &[[f64; 3]], why: &str| match convex_hull(pts) {
        Err(HullError::Degenerate(m)) => assert!(m.contains(why), "{why}: {m}"),
        other => panic!("{why}: expected a degenerate-input error, got {other:?}"),
    };
    let mut rng = Rng::from_seed(3);
    // Coplanar in a tilted plane, far from the origin.
    let (u, v) = ([0.6, 0.8, 0.0], [0.0, 0.0, 1.0]);
    let plane: Vec<[f64; 3]> = (0..200)
        .map(|_| {
            let (a, b) = (rng.range(-10.0, 10.0), rng.range(-10.0, 10.0));
            [0, 1, 2].map(|i| 1e3 + a * u[i] + b * v[i])
        })
        .collect();
    degenerate(&plane, "coplanar");
    let line: Vec<[f64; 3]> = (0..50).map(|i| [i as f64, 2.0 * i as f64, 0.5]).collect();
    degenerate(&line, "collinear");
    degenerate(&[[1.0, 2.0, 3.0]; 20], "coincide");
    degenerate(&plane[..3], "fewer than four");
    degenerate(
        &[
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, f64::NAN],
        ],
        "non-finite",
    );
}

#[test]
fn a_hull_that_leaves_a_point_out_or_is_open_fails_validation() {
    let cube = common::box_mesh(1.0, 1.0, 1.0);
    let hull = convex_hull(&cube.vertices).unwrap();
    let mut outside = cube.vertices.clone();
    outside.push([0.0, 0.0, 0.5 + 1e-6]);
    assert!(matches!(
        validate(&hull, &outside),
        Err(HullError::Invalid(_))
    ));
    let mut open = hull.clone();
    open.triangles.pop();
    assert!(matches!(
        validate(&open, &cube.vertices),
        Err(HullError::Invalid(_))
    ));
    let mut inside_out = hull.clone();
    for t in &mut inside_out.triangles {
        t.swap(1, 2);
    }
    assert!(matches!(
        validate(&inside_out, &cube.vertices),
        Err(HullError::Invalid(_))
    ));
    // The mesh itself (non-convex) passed off as its hull is refused.
    let mut rng = Rng::from_seed(11);
    let rock = rock(&mut rng, 4);
    assert!(matches!(
        validate(&rock, &rock.vertices),
        Err(HullError::Invalid(_))
    ));
}
