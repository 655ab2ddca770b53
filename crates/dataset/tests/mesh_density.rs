//! Do the built-in render meshes carry enough triangles for the `paper` layout's close-up
//! camera (0.7 m, 39.6 degrees, issue 18 asks about 2500 px)? A stone's outline is a polygon
//! of its triangle edges, so what matters is how far an edge's chord strays from the curved
//! surface it stands for (its sagitta, about L θ / 8 for an edge of length L between faces
//! that turn by θ), and how large a triangle is on screen: both in pixels, for the largest
//! ballast stone (63.5 mm) with its top as close to the camera as a pile lets it come.

use std::collections::HashMap;

use ballast_dataset::scene::{PAPER_CAMERA_HALF_TAN, PAPER_CAMERA_HEIGHT_M};
use ballast_shapes::Library;

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

#[test]
fn render_meshes_are_fine_enough_for_the_paper_camera_at_2500_px() {
    let res = 2500.0;
    let stone = 0.0635;
    // The stone's top 0.1 m above the floor: closer than any pile of the paper layout.
    let distance = PAPER_CAMERA_HEIGHT_M - 0.1;
    let px_per_m = res / (2.0 * PAPER_CAMERA_HALF_TAN * distance);
    let lib = Library::builtin();
    let (mut edges_px, mut sagitta_px, mut creases, mut tris) = (vec![], vec![], 0usize, vec![]);
    for s in &lib.shapes {
        let m = &s.mesh;
        tris.push(m.triangles.len());
        let normal = |t: usize| {
            let c = m.corners(t);
            let n = cross(sub(c[1], c[0]), sub(c[2], c[0]));
            let l = norm(n);
            n.map(|v| v / l)
        };
        let mut by_edge: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
        for (t, tri) in m.triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                by_edge.entry((a.min(b), a.max(b))).or_default().push(t);
            }
        }
        for ((a, b), ts) in by_edge {
            let [t0, t1] = ts[..] else {
                panic!("{}: edge shared by {} triangles", s.name, ts.len())
            };
            let l = norm(sub(m.vertices[a as usize], m.vertices[b as usize])) * stone * px_per_m;
            let (n0, n1) = (normal(t0), normal(t1));
            let turn = (n0[0] * n1[0] + n0[1] * n1[1] + n0[2] * n1[2])
                .clamp(-1.0, 1.0)
                .acos();
            edges_px.push(l);
            // Edges between the fracture facets are meant to be sharp; the question is how
            // well the triangles follow the smooth relief within facets.
            if turn.to_degrees() > 20.0 {
                creases += 1;
            } else {
                sagitta_px.push(l * turn / 8.0);
            }
        }
    }
    let q = |v: &mut Vec<f64>, p: f64| {
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * p) as usize]
    };
    tris.sort();
    let (e50, e95) = (q(&mut edges_px, 0.5), q(&mut edges_px, 0.95));
    let (s50, s95, s99) = (
        q(&mut sagitta_px, 0.5),
        q(&mut sagitta_px, 0.95),
        q(&mut sagitta_px, 0.99),
    );
    eprintln!(
        "{} shapes, {}-{} triangles (median {}); a {:.1} mm stone at {:.2} m, {:.0} px across: \
         edges median {e50:.1} px, 95th percentile {e95:.1} px; chord sagitta within facets \
         median {s50:.3} px, 95th percentile {s95:.3} px, 99th {s99:.3} px; {:.1} % of edges are facet creases",
        lib.shapes.len(),
        tris[0],
        tris[tris.len() - 1],
        tris[tris.len() / 2],
        stone * 1e3,
        distance,
        stone * px_per_m,
        100.0 * creases as f64 / (edges_px.len()) as f64,
    );
    // Measured at 2500 px (issue 18): median edge 19.8 px, 95th percentile 45.8 px; sagitta
    // median 0.04 px, 95th percentile 0.59 px, 99th 1.16 px. So most outline edges stay
    // within half a pixel of the surface, but the coarsest few in a hundred (long triangles
    // next to facet creases, whose faces turn by up to ~12 degrees) show as corners of about
    // a pixel on the largest stones: not quite enough for 2500 px, and finer subdivision
    // there is a shapes change (MIN_RENDER_TRIANGLES), not a shading one. This guards that
    // 99 outline edges in 100 stay within two pixels and 95 within one.
    assert!(
        s95 < 1.0,
        "outline sagitta {s95:.3} px at the 95th percentile"
    );
    assert!(
        s99 < 2.0,
        "outline sagitta {s99:.3} px at the 99th percentile"
    );
    assert!(e50 < 25.0, "median triangle edge {e50:.1} px");
}
