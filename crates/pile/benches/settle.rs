//! Settling benchmark (not a test): `cargo bench -p ballast-pile --bench settle`.
//!
//! Times the coarse settle (release, drop, shake, settle, relax) of 500 particles in the
//! paper layout and of the default dense pile, plus the whole pile stage, and prints the
//! figures the acceptance asks for (targets on the 2-core machine: <= 4 s and <= 10 s wall).

use ballast_grading::presets::preset;
use ballast_pile::{build_scene, Layout, SceneSpec};
use std::time::Instant;

fn main() {
    let lib = ballast_shapes::Library::builtin();
    let threads = rayon::current_num_threads();
    for (layout, name) in [
        (
            Layout::Sparse,
            "sparse (the paper text's 1 m^2), 500 coarse",
        ),
        (Layout::Dense, "dense default"),
    ] {
        let mut spec = SceneSpec::new(preset("fi23").expect("preset"), layout, 1);
        spec.count = (500, 500);
        let t = Instant::now();
        let scene = build_scene(&lib, &spec).expect("pile builds");
        let total = t.elapsed().as_secs_f64();
        let p = &scene.pile;
        println!(
            "{name}: {} coarse particles, settle {:.2} s wall ({} steps, {:.2} s simulated), \
             whole pile stage {:.2} s (fines {:.2}, small {:.2}, grains {:.2}), {} threads",
            p.particles.len(),
            p.timings.settle_s,
            p.coarse_settle.steps,
            p.coarse_settle.sim_time_s,
            total,
            p.timings.fines_s,
            p.timings.small_s,
            p.timings.grains_s,
            threads
        );
    }
}
