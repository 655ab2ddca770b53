//! The GPU backend (feature `gpu`) on a real `generate` scene: a settled fi23 pile planned
//! exactly as `generate` plans it (pile, grains, fines field, appearance recipe, lightings),
//! rendered at 200 x 200 on the GPU and on the CPU; the images must agree within their own
//! noise for every lighting.
//!
//!     CI=1 cargo test -p ballast-dataset --features gpu --test gpu -- --nocapture
//!
//! `.ci/run` runs it on lavapipe. There, on 2 otherwise idle cores, the test took 112 s
//! (2026-12-18, kernel already in Mesa's shader cache; compiling it adds about a minute):
//! 45 s per GPU render, 4.3 s per CPU render; relMSE GPU-CPU 0.055 / 0.052 / 0.069 against
//! noise sums 0.111 / 0.106 / 0.139 for sun / overcast / shade (GPU and CPU noise equal
//! within 1%, since the kernel samples as the CPU does). On a real GPU it takes seconds.
//!
//! Without an adapter the test prints a notice and passes, unless `CI` is set (CI installs
//! lavapipe), where it fails. Without the feature it is ignored, but still compiled (and so
//! linted by the workspace's clippy).

use ballast_dataset::config::Config;
use ballast_dataset::scene::plan_scene;
use ballast_render::accel::Backend;
use ballast_render::quality::agreement;
use ballast_render::render::render_setups;
use ballast_render::{PreparedScene, RenderError, RenderSettings};
use ballast_shapes::Library;

#[test]
#[cfg_attr(
    not(feature = "gpu"),
    ignore = "needs the feature gpu: cargo test -p ballast-dataset --features gpu --test gpu"
)]
fn settled_fi23_scene_renders_alike_on_gpu_and_cpu_under_every_lighting() {
    let text = "seed = 23\ngradations = [\"fi23\"]\n[pile]\nlayout = \"dense\"\n\
                [render]\nresolution = 200\nspp = 16\n\
                lightings = [\"sun\", \"overcast\", \"shade\"]\n";
    let config = Config::parse(text, "gpu.toml").unwrap();
    let g = config.gradations[0]
        .resolve(std::path::Path::new("."))
        .unwrap();
    let lib = Library::builtin();
    let id = &config.scene_ids()[0];
    let plan = plan_scene(&config, &lib, &g, 0, id).unwrap();
    let gpu = match PreparedScene::build_with(&plan.render, Backend::Gpu) {
        Ok(p) => p,
        Err(RenderError::Gpu(msg)) if msg.contains("no GPU adapter") => {
            if std::env::var_os("CI").is_some() {
                panic!("CI is set but the GPU backend has no adapter: {msg}");
            }
            eprintln!("skipped: {msg}");
            return;
        }
        Err(e) => panic!("GPU backend: {e}"),
    };
    let cpu = PreparedScene::build_with(&plan.render, Backend::Obvhs).unwrap();
    let settings = |seed: u64| RenderSettings {
        seed,
        adaptive: None,
        ..plan.settings.clone()
    };
    let render = |p: &PreparedScene, seed: u64| {
        render_setups(p, plan.top(), &plan.setups, &settings(seed)).unwrap()
    };
    let (g1, g2) = (render(&gpu, 1), render(&gpu, 2));
    let (c1, c2) = (render(&cpu, 1), render(&cpu, 2));
    eprintln!(
        "fi23 {} particles, {} grains, {} x {}, {} spp; GPU {:.1} s, CPU {:.1} s per render",
        plan.render.instances.len(),
        plan.render.grains.len(),
        plan.top().width,
        plan.top().height,
        plan.settings.spp,
        g1.stats.seconds,
        c1.stats.seconds
    );
    assert_eq!(g1.passes, c1.passes, "passes come from the CPU BVH on both");
    for k in 0..plan.setups.len() {
        let name = &g1.images[k].0;
        let a = agreement(
            &g1.images[k].1,
            &g2.images[k].1,
            &c1.images[k].1,
            &c2.images[k].1,
        )
        .unwrap();
        eprintln!(
            "{name}: relMSE gpu-cpu {:.5}, noise gpu {:.5}, cpu {:.5}",
            a.between, a.noise_a, a.noise_b
        );
        a.check(0.03)
            .unwrap_or_else(|e| panic!("{name}: GPU against CPU: {e}"));
    }
}
