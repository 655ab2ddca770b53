//! Render benchmark (harness = false): the 500-rock paper-layout test scene (1 m x 1 m floor,
//! rocks 9.5–63 mm, a displaced fines field) rendered top-down under sun + sky, the baseline's
//! setting. Prints rays per second and CPU-seconds per sample per megapixel (Cycles on this
//! machine: about 3.4).
//!
//!     cargo bench -p ballast-render --bench render_bench
//!     BENCH_RES=2500 BENCH_SPP=16 BENCH_LIGHTINGS=sun,overcast,shade cargo bench -p ballast-render --bench render_bench
//!
//! Environment: BENCH_RES (default 1000), BENCH_SPP (16), BENCH_ROCKS (500), BENCH_LIGHTINGS
//! (sun), BENCH_THREADS (0 = all), BENCH_FINES (1), BENCH_GRAINS (0; e.g. 10000000 for the
//! memory check), BENCH_FLAT (0; 1 = every material a constant albedo, to compare backends
//! without texture cost: `BALLAST_ACCEL=gpu BENCH_FLAT=1 cargo bench -p ballast-render --features
//! gpu --bench render_bench`), BENCH_OUT (folder for the images; unset = none).

use std::time::Instant;

use ballast_render::camera::Camera;
use ballast_render::light::LightingSpec;
use ballast_render::test_scene::rock_scene;
use ballast_render::{PreparedScene, RenderSettings};

/// Process CPU time (user + system) in seconds, from /proc/self/stat (Linux, USER_HZ = 100).
fn cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ut: f64 = f.get(11)?.parse().ok()?;
    let st: f64 = f.get(12)?.parse().ok()?;
    Some((ut + st) / 100.0)
}

fn env<T: std::str::FromStr>(k: &str, d: T) -> T {
    std::env::var(k)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(d)
}

fn main() {
    let res: u32 = env("BENCH_RES", 1000);
    let spp: u32 = env("BENCH_SPP", 16);
    let rocks: usize = env("BENCH_ROCKS", 500);
    let threads: usize = env("BENCH_THREADS", 0);
    let lightings = LightingSpec::parse_list(
        &std::env::var("BENCH_LIGHTINGS").unwrap_or_else(|_| "sun".into()),
    )
    .expect("BENCH_LIGHTINGS");
    let fines = env("BENCH_FINES", 1u32) != 0;
    let mut scene = rock_scene(rocks, 1.0, fines, 1);
    let grains: usize = env("BENCH_GRAINS", 0);
    if grains > 0 {
        ballast_render::test_scene::scatter_grains(&mut scene, grains, 1);
    }
    if env("BENCH_FLAT", 0u32) != 0 {
        let n = scene.materials.len();
        scene.materials = (0..n)
            .map(|k| {
                let v = 0.3 + 0.1 * (k % 4) as f32;
                ballast_render::material::Material::constant([v, v * 0.95, v * 0.9], 0.35)
            })
            .collect();
    }
    let t = Instant::now();
    let prepared = PreparedScene::build(&scene).expect("scene");
    let build = t.elapsed().as_secs_f64();
    let cam = Camera::top_down_pinhole(&scene.container, res, res, 40.0);
    let settings = RenderSettings {
        spp,
        seed: 1,
        threads,
        ..RenderSettings::default()
    };
    let c0 = cpu_seconds();
    let out = ballast_render::render(&prepared, &cam, &lightings, &settings).expect("render");
    let c1 = cpu_seconds();
    let s = &out.stats;
    let mp = (res as f64 * res as f64) / 1e6;
    let peak_mib = std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kib| kib / 1024.0);
    let cpu = match (c0, c1) {
        (Some(a), Some(b)) => b - a,
        _ => f64::NAN,
    };
    // The passes are part of what a scene needs; count them in the CPU time but not in rays.
    let per = cpu / (spp as f64 * mp);
    println!(
        "render_bench: {rocks} rocks, {res}x{res}, {spp} spp, lightings [{}], threads {}",
        lightings
            .iter()
            .map(|l| l.name())
            .collect::<Vec<_>>()
            .join(","),
        rayon::current_num_threads()
    );
    println!("  grains           {grains}");
    println!("  backend          {}", prepared.backend().name());
    if let Some(d) = prepared.device() {
        println!(
            "  device           {} / {} / {}",
            d.adapter, d.driver, d.api
        );
    }
    println!("  BVH build        {build:.3} s");
    println!("  peak RSS         {peak_mib:.0} MiB (whole process: scene, BVH, films, passes)");
    println!(
        "  RGB wall         {:.3} s   passes wall {:.3} s",
        s.seconds, s.pass_seconds
    );
    println!(
        "  rays             {} ({:.2} Mrays/s wall)",
        s.rays,
        s.rays as f64 / s.seconds / 1e6
    );
    println!("  CPU              {cpu:.2} s = {per:.3} CPU-s per sample per MP (all lightings of a sample together)");
    println!(
        "  per lighting     {:.3} CPU-s per sample per MP per lighting (Cycles baseline: ~3.4)",
        per / lightings.len() as f64
    );
    if let Ok(dir) = std::env::var("BENCH_OUT") {
        let files = ballast_render::output::write_all(
            &out,
            &cam,
            std::path::Path::new(&dir),
            "",
            false,
            0.0,
        )
        .expect("write");
        println!("  wrote {} files to {dir}", files.len());
    }
}
