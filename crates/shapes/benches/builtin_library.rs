//! Build time of the built-in library (120 shapes, all cores) and its statistics:
//! `cargo bench -p ballast-shapes --bench builtin_library`. Plain `main` (no harness): one
//! build is the figure of interest, as `Library::builtin()` runs once per process.

use std::time::Instant;

use ballast_shapes::{library::hull_excess, Library};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn main() {
    let t = Instant::now();
    let lib = Library::builtin();
    let dt = t.elapsed();
    let t = Instant::now();
    let one = ballast_shapes::procedural::rock(ballast_shapes::BUILTIN_SEED, 0).expect("rock 0");
    let single = t.elapsed();
    std::hint::black_box(one);
    let m: Vec<_> = lib.shapes.iter().map(|s| s.morphology).collect();
    let col = |f: fn(&ballast_shapes::Morphology) -> f64| m.iter().map(f).collect::<Vec<f64>>();
    let range = |v: &[f64]| {
        (
            v.iter().cloned().fold(f64::INFINITY, f64::min),
            v.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        )
    };
    println!(
        "{} shapes in {:.3} s on {} threads; one shape alone {:.1} ms",
        lib.len(),
        dt.as_secs_f64(),
        rayon::current_num_threads(),
        single.as_secs_f64() * 1e3
    );
    for (name, v) in [
        ("sphericity", col(|m| m.sphericity)),
        ("fer", col(|m| m.fer)),
        ("angularity", col(|m| m.angularity)),
        ("convexity", col(|m| m.convexity)),
    ] {
        let (lo, hi) = range(&v);
        println!(
            "{name:<11} median {:.3}  min {:.3}  max {:.3}",
            median(v.clone()),
            lo,
            hi
        );
    }
    let tris: Vec<f64> = lib
        .shapes
        .iter()
        .map(|s| s.mesh.triangles.len() as f64)
        .collect();
    let hf: Vec<f64> = lib
        .shapes
        .iter()
        .map(|s| s.hull.triangles.len() as f64)
        .collect();
    let ex: Vec<f64> = lib.shapes.iter().map(hull_excess).collect();
    let hv: Vec<f64> = lib
        .shapes
        .iter()
        .map(|s| s.hull.signed_volume() / s.morphology.hull_volume)
        .collect();
    println!("render triangles {:?}", range(&tris));
    println!("hull faces {:?} median {}", range(&hf), median(hf.clone()));
    println!("hull excess (fraction of d_eq) {:?}", range(&ex));
    println!("hull volume / render hull volume {:?}", range(&hv));
    // The convex hull alone (Qhull plus its validation) of every render mesh, one thread.
    let t = Instant::now();
    for s in &lib.shapes {
        std::hint::black_box(ballast_shapes::hull::convex_hull(&s.mesh.vertices).expect("hull"));
    }
    let dt = t.elapsed().as_secs_f64();
    println!(
        "convex hull of the {} render meshes: {:.1} ms ({:.2} ms per mesh, one thread)",
        lib.len(),
        dt * 1e3,
        dt * 1e3 / lib.len() as f64
    );
}
