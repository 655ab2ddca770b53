//! Renders exactly what `generate` renders for one scene of a config (harness = false): the
//! settled pile with its small particles, grains and fines, the recipe's looks and lightings.
//! It prints the cost per sample per megapixel per lighting (the figure compared with Cycles'
//! ~3.4 CPU-s) and the ray mix, so render changes are judged on real scenes, not test scenes.
//!
//!     cargo bench -p ballast-dataset --bench scene_render
//!     BENCH_LAYOUT=dense BENCH_FI=fi39 BENCH_RES=1000 cargo bench -p ballast-dataset --bench scene_render
//!     BENCH_CONFIG=$PWD/bench/paper-spec/paper.toml BENCH_SCENE=3 cargo bench -p ballast-dataset --bench scene_render
//!
//! Environment: BENCH_CONFIG (a generate TOML; cargo bench runs in crates/dataset, so give an
//! absolute path), BENCH_SCENE (plan index, 0), BENCH_THREADS (0 = all), and, without a config,
//! BENCH_LAYOUT (paper), BENCH_FI (fi23), BENCH_RES (500), BENCH_SPP (16) and BENCH_LIGHTINGS
//! (sun,sun,overcast,shade).

use std::path::{Path, PathBuf};
use std::time::Instant;

use ballast_dataset::config::Config;
use ballast_dataset::saved::library_for;
use ballast_dataset::scene::plan_scene;
use ballast_render::render::render_setups;
use ballast_render::{PreparedScene, RenderSettings};

mod common;
use common::{cpu_seconds, env};

/// The scene `BENCH_FI` / `BENCH_LAYOUT` / `BENCH_RES` / `BENCH_SPP` / `BENCH_LIGHTINGS` describe.
fn default_config() -> Config {
    let text = format!(
        "seed = 1\ngradations = [\"{}\"]\n[pile]\nlayout = \"{}\"\n[render]\nresolution = {}\nspp = {}\nlightings = [{}]\n",
        env("BENCH_FI", "fi23"),
        env("BENCH_LAYOUT", "paper"),
        env("BENCH_RES", "500"),
        env("BENCH_SPP", "16"),
        env("BENCH_LIGHTINGS", "sun,sun,overcast,shade")
            .split(',')
            .map(|l| format!("\"{l}\""))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Config::parse(&text, "the BENCH_* variables").expect("config")
}

fn main() {
    // Relative paths in a config (gradation files, a library folder) are resolved against the
    // config's folder, as `generate` does.
    let (config, base) = match std::env::var_os("BENCH_CONFIG").map(PathBuf::from) {
        Some(path) => (
            Config::load(&path).expect("config"),
            path.parent().map(Path::to_path_buf).unwrap_or_default(),
        ),
        None => (default_config(), PathBuf::from(".")),
    };
    let index: u64 = env("BENCH_SCENE", "0").parse().expect("BENCH_SCENE");
    let threads: usize = env("BENCH_THREADS", "0").parse().expect("BENCH_THREADS");
    let ids = config.scene_ids();
    let id = ids
        .get(index as usize)
        .expect("BENCH_SCENE within the plan");
    let g = config.gradations[(index / config.scenes_per_gradation as u64) as usize]
        .resolve(&base)
        .expect("gradation");
    let lib = library_for(&config, &base).expect("library");
    let plan = plan_scene(&config, &lib, &g, index, id).expect("scene");
    let t = Instant::now();
    let prepared = PreparedScene::build(&plan.render).expect("render scene");
    let build = t.elapsed().as_secs_f64();
    let settings = RenderSettings {
        threads,
        ..plan.settings.clone()
    };
    let c0 = cpu_seconds();
    let out = render_setups(&prepared, plan.top(), &plan.setups, &settings).expect("render");
    let cpu = cpu_seconds() - c0;
    let s = &out.stats;
    let (w, h) = (plan.top().width as f64, plan.top().height as f64);
    let mp = w * h / 1e6;
    let nl = plan.setups.len() as f64;
    let per = cpu / (settings.spp as f64 * mp * nl);
    let names: Vec<&str> = plan.setups.iter().map(|l| l.name.as_str()).collect();
    println!(
        "scene_render: {id} ({:?} layout), {w}x{h}, {} spp, lightings [{}]",
        config.pile.layout,
        settings.spp,
        names.join(",")
    );
    println!(
        "  instances        {} particles, {} small, {} grains; fines {} x {} cells",
        plan.scene.pile.particles.len(),
        plan.scene.pile.small.len(),
        plan.render.grains.len(),
        plan.render.fines.as_ref().map_or(0, |f| f.nx - 1),
        plan.render.fines.as_ref().map_or(0, |f| f.ny - 1)
    );
    println!("  pile {:.2} s, BVH build {build:.3} s", plan.pile_seconds);
    println!(
        "  RGB wall {:.2} s, passes wall {:.2} s, rays {} ({:.2} per sample, {:.2} M per CPU-s)",
        s.seconds,
        s.pass_seconds,
        s.rays,
        s.rays as f64 / (settings.spp as f64 * w * h),
        s.rays as f64 / cpu / 1e6
    );
    println!("  CPU {cpu:.2} s = {per:.3} CPU-s per sample per MP per lighting (Cycles: ~3.4)");
}
