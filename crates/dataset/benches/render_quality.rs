//! Image quality against cost (issue 12; harness = false): relMSE against a high-spp reference,
//! and CPU seconds, of the real `generate` scenes (`plan_scene`) of the paper-spec run, so render
//! changes are judged at equal image quality, not at equal sample count.
//!
//!     cargo bench -p ballast-dataset --bench render_quality
//!     BENCH_SCENES=paper:0 BENCH_SPPS=16,64 BENCH_ADAPTIVE= cargo bench -p ballast-dataset --bench render_quality
//!
//! Scenes: `BENCH_SCENES`, comma-separated `CONFIG:INDEX` where CONFIG is `paper` or `dense`
//! (bench/paper-spec/{paper,dense}.toml, 2500 x 2500 px, four lightings sun, sun, overcast,
//! shade) and INDEX the scene of its plan; default `paper:0,paper:4,dense:0,dense:4` (fi7 and
//! fi39 of both).
//!
//! What is rendered: `BENCH_WINDOWS` (4) square windows of `BENCH_WINDOW` (48) px of the
//! full-resolution camera, centred on the quadrants' centres (1, 2 or 4 windows: the first
//! ones of that list). Windows of the real camera keep the real pixel footprint (0.4 mm at the
//! paper camera: grains and fines cells a few pixels wide), which a downscaled image would not;
//! every window pixel is exactly the pixel of the whole render (`render_window`). The benchmark
//! prints the share of window pixels on particles next to the whole image's, to show the
//! windows are typical.
//!
//! Reference: `BENCH_REF_SPP` (2048) samples per pixel in two halves with independent seeds,
//! cached under target/render-quality/ with its spp, scene, windows, renderer commit and CPU
//! seconds in `reference.json` (rendered again when any of spp, scene config, windows differ,
//! or with `BENCH_REFRESH=1`). Its own noise is estimated from the two halves
//! (`quality::rel_mse_of_mean`) and printed: a relMSE measured against it is the image's own
//! plus about that much.
//!
//! Measured: fixed spp `BENCH_SPPS` (8,16,32,64,128), and adaptive sampling at thresholds
//! `BENCH_ADAPTIVE` (0.1,0.07) with at most `BENCH_MAX_SPP` (256) and at least
//! `BENCH_MIN_SPP` (16) samples, each `BENCH_REPEATS` (1) times (median CPU-s). Per render: the
//! process's CPU seconds over all lightings (they share their paths), mean samples per pixel,
//! and relMSE per lighting. `BENCH_THREADS` (0 = all cores). Results also go to
//! target/render-quality/results.jsonl.
//!
//! Denoiser (`BENCH_DENOISE=1`): the fixed-spp and adaptive renders also gather the guides, and each window
//! is denoised on its own (`ballast_render::denoise`, its defaults, each overridable:
//! `BENCH_DN_RADIUS`, `BENCH_DN_PATCH`, `BENCH_DN_K`, `BENCH_DN_SN`, `BENCH_DN_SA`,
//! `BENCH_DN_SV`, `BENCH_DN_REG`, `BENCH_DN_RIDGE`); a second row gives the denoised relMSE and
//! the render's CPU-s plus the denoiser's. `BENCH_DUMP=DIR` writes every window stack as PNGs,
//! raw, denoised and reference side by side in name (`<config><index>_<spp>_{raw,dn,ref}<k>.png`).

use std::io::Write;
use std::path::{Path, PathBuf};

use ballast_dataset::config::Config;
use ballast_dataset::saved::library_for;
use ballast_dataset::scene::{plan_scene, ScenePlan};
use ballast_render::denoise::{denoise, DenoiseSettings};
use ballast_render::film::Film;
use ballast_render::quality::{mean_of, rel_mse, rel_mse_of_mean};
use ballast_render::{render_window, Adaptive, PixelRect, PreparedScene, RenderSettings};

mod common;
use common::{cpu_seconds, env};

fn list<T: std::str::FromStr>(k: &str, d: &str) -> Vec<T> {
    env(k, d)
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| {
            s.trim()
                .parse()
                .unwrap_or_else(|_| panic!("{k}: cannot read '{s}'"))
        })
        .collect()
}

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn commit() -> String {
    let run = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .current_dir(workspace())
            .output()
            .ok()
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_default()
    };
    let head = run(&["rev-parse", "--short=12", "HEAD"]);
    let dirty = !run(&["status", "--porcelain", "--untracked-files=no"]).is_empty();
    if dirty {
        format!("{head}-dirty")
    } else {
        head
    }
}

/// The windows of a `w` x `h` camera.
fn windows(w: u32, h: u32, side: u32, n: usize) -> Vec<PixelRect> {
    let centres = [(1, 1), (3, 3), (3, 1), (1, 3)];
    centres[..n.clamp(1, 4)]
        .iter()
        .map(|&(i, j)| PixelRect {
            x0: (w * i / 4).saturating_sub(side / 2),
            y0: (h * j / 4).saturating_sub(side / 2),
            width: side.min(w),
            height: side.min(h),
        })
        .collect()
}

/// Renders the windows and stacks them top to bottom into one film per lighting.
fn render_stack(
    prepared: &PreparedScene,
    plan: &ScenePlan,
    settings: &RenderSettings,
    rects: &[PixelRect],
) -> (Stacked, f64, u64) {
    let c0 = cpu_seconds();
    let mut films: Vec<Film> = Vec::new();
    let mut samples = 0;
    let mut denoised: Vec<Film> = Vec::new();
    let mut denoise_cpu = 0.0;
    for r in rects {
        let out = render_window(prepared, plan.top(), &plan.setups, settings, *r).expect("render");
        samples += out.samples;
        if let Some(g) = &out.guides {
            let d0 = cpu_seconds();
            let d = denoise(&out.films, g, &denoise_settings()).expect("denoise");
            denoise_cpu += cpu_seconds() - d0;
            stack(&mut denoised, d);
        }
        stack(&mut films, out.films);
    }
    (
        Stacked {
            films,
            denoised,
            denoise_cpu,
        },
        cpu_seconds() - c0 - denoise_cpu,
        samples,
    )
}

/// The windows' films, stacked top to bottom, and their denoised films when the guides were
/// gathered (each window denoised on its own, as its own image).
struct Stacked {
    films: Vec<Film>,
    denoised: Vec<Film>,
    denoise_cpu: f64,
}

fn stack(into: &mut Vec<Film>, films: Vec<Film>) {
    if into.is_empty() {
        *into = films;
    } else {
        for (f, o) in into.iter_mut().zip(films) {
            f.pixels.extend(o.pixels);
            f.height += o.height;
        }
    }
}

/// The denoiser's settings: its defaults, each overridable for tuning (module docs).
fn denoise_settings() -> DenoiseSettings {
    let d = DenoiseSettings::default();
    let get = |k: &str, v: f32| -> f32 {
        std::env::var(k)
            .ok()
            .map(|s| {
                s.parse()
                    .unwrap_or_else(|_| panic!("{k}: cannot read '{s}'"))
            })
            .unwrap_or(v)
    };
    DenoiseSettings {
        radius: get("BENCH_DN_RADIUS", d.radius as f32) as u32,
        patch: get("BENCH_DN_PATCH", d.patch as f32) as u32,
        k_colour: get("BENCH_DN_K", d.k_colour),
        sigma_normal: get("BENCH_DN_SN", d.sigma_normal),
        sigma_albedo: get("BENCH_DN_SA", d.sigma_albedo),
        regression: get("BENCH_DN_REG", d.regression as u8 as f32) != 0.0,
        ridge: get("BENCH_DN_RIDGE", d.ridge),
        sigma_visibility: get("BENCH_DN_SV", d.sigma_visibility),
    }
}

fn write_film(path: &Path, f: &Film) {
    let mut bytes = Vec::with_capacity(f.pixels.len() * 12);
    for p in &f.pixels {
        for c in p.to_array() {
            bytes.extend(c.to_le_bytes());
        }
    }
    std::fs::write(path, bytes).expect("write reference");
}

fn read_film(path: &Path, like: &Film) -> Option<Film> {
    let b = std::fs::read(path).ok()?;
    if b.len() != like.pixels.len() * 12 {
        return None;
    }
    let v: Vec<f32> = b
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    let mut f = like.clone();
    for (p, c) in f.pixels.iter_mut().zip(v.chunks_exact(3)) {
        for k in 0..3 {
            p[k] = c[k];
        }
    }
    Some(f)
}

/// The two reference halves per lighting, from the cache or rendered now.
#[allow(clippy::too_many_arguments)]
fn reference(
    dir: &Path,
    key: &serde_json::Value,
    prepared: &PreparedScene,
    plan: &ScenePlan,
    base: &RenderSettings,
    rects: &[PixelRect],
    spp: u32,
) -> Vec<(Film, Film)> {
    let meta = dir.join("reference.json");
    let shape = Film::new(rects[0].width, rects.iter().map(|r| r.height).sum(), 0.0);
    let cached = std::env::var("BENCH_REFRESH").is_err()
        && std::fs::read_to_string(&meta)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .is_some_and(|m| m["key"] == *key);
    if cached {
        let halves: Option<Vec<(Film, Film)>> = plan
            .setups
            .iter()
            .enumerate()
            .map(|(k, l)| {
                let like = Film {
                    horizontal_irradiance: l.horizontal_irradiance(),
                    ..shape.clone()
                };
                Some((
                    read_film(&dir.join(format!("ref{k}_a.f32")), &like)?,
                    read_film(&dir.join(format!("ref{k}_b.f32")), &like)?,
                ))
            })
            .collect();
        if let Some(h) = halves {
            println!("  reference: cached in {}", dir.display());
            return h;
        }
    }
    std::fs::create_dir_all(dir).expect("reference folder");
    let half = |salt: u64| RenderSettings {
        spp: spp / 2,
        adaptive: None,
        seed: ballast_render::sampler::mix64(base.seed ^ salt),
        ..base.clone()
    };
    let (a, ca, _) = render_stack(prepared, plan, &half(0xa11ce), rects);
    let (b, cb, _) = render_stack(prepared, plan, &half(0xb0b), rects);
    let (a, b) = (a.films, b.films);
    for (k, (fa, fb)) in a.iter().zip(&b).enumerate() {
        write_film(&dir.join(format!("ref{k}_a.f32")), fa);
        write_film(&dir.join(format!("ref{k}_b.f32")), fb);
    }
    let m = serde_json::json!({
        "key": key,
        "spp": spp,
        "halves": "two of spp / 2 each, independent seeds; the reference is their mean",
        "renderer_commit": commit(),
        "cpu_seconds": ca + cb,
        "format": "per lighting k: ref{k}_a.f32 and ref{k}_b.f32, little-endian f32 RGB, windows stacked top to bottom",
    });
    std::fs::write(&meta, serde_json::to_string_pretty(&m).unwrap()).expect("reference.json");
    println!(
        "  reference: rendered {spp} spp in {:.0} CPU-s into {}",
        ca + cb,
        dir.display()
    );
    a.into_iter().zip(b).collect()
}

/// Share of pixel-centre rays on particles over a grid of the camera (or of a window).
fn particle_share(prepared: &PreparedScene, plan: &ScenePlan, rect: PixelRect, step: u32) -> f64 {
    let (mut on, mut all) = (0u64, 0u64);
    for y in (rect.y0..rect.y0 + rect.height).step_by(step as usize) {
        for x in (rect.x0..rect.x0 + rect.width).step_by(step as usize) {
            let (ray, _) = plan.top().generate_ray(x as f64, y as f64);
            if let Some(hit) = prepared.accel().intersect(&ray) {
                let (_, id) = ballast_render::integrator::hit_normal(prepared, &hit, ray.dir);
                on += (id > 0) as u64;
            }
            all += 1;
        }
    }
    on as f64 / all.max(1) as f64
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() {
    let scenes: Vec<String> = list("BENCH_SCENES", "paper:0,paper:4,dense:0,dense:4");
    let side: u32 = env("BENCH_WINDOW", "48").parse().expect("BENCH_WINDOW");
    let nwin: usize = env("BENCH_WINDOWS", "4").parse().expect("BENCH_WINDOWS");
    let ref_spp: u32 = env("BENCH_REF_SPP", "2048").parse().expect("BENCH_REF_SPP");
    let spps: Vec<u32> = list("BENCH_SPPS", "8,16,32,64,128");
    let thresholds: Vec<f32> = list("BENCH_ADAPTIVE", "0.1,0.07");
    let max_spp: u32 = env("BENCH_MAX_SPP", "256").parse().expect("BENCH_MAX_SPP");
    let min_spp: u32 = env("BENCH_MIN_SPP", "16").parse().expect("BENCH_MIN_SPP");
    let repeats: usize = env("BENCH_REPEATS", "1").parse().expect("BENCH_REPEATS");
    let threads: usize = env("BENCH_THREADS", "0").parse().expect("BENCH_THREADS");
    let denoise_on = env("BENCH_DENOISE", "") == "1";
    let out_dir = workspace().join("target/render-quality");
    std::fs::create_dir_all(&out_dir).expect("target/render-quality");
    let mut results = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(out_dir.join("results.jsonl"))
        .expect("results.jsonl");
    let commit = commit();
    println!("render_quality at {commit}: windows {nwin} x {side} px, reference {ref_spp} spp");
    for spec in &scenes {
        let (name, index) = spec.split_once(':').expect("BENCH_SCENES: CONFIG:INDEX");
        let index: u64 = index.parse().expect("BENCH_SCENES index");
        let path = workspace().join(format!("bench/paper-spec/{name}.toml"));
        let config = Config::load(&path).expect("config");
        let base = path.parent().unwrap().to_path_buf();
        let id = config.scene_ids()[index as usize].clone();
        let g = config.gradations[(index / config.scenes_per_gradation as u64) as usize]
            .resolve(&base)
            .expect("gradation");
        let lib = library_for(&config, &base).expect("library");
        let plan = plan_scene(&config, &lib, &g, index, &id).expect("scene");
        let prepared = PreparedScene::build(&plan.render).expect("render scene");
        let rects = windows(plan.top().width, plan.top().height, side, nwin);
        let names: Vec<String> = plan.setups.iter().map(|l| l.name.clone()).collect();
        let share_windows: f64 = rects
            .iter()
            .map(|r| particle_share(&prepared, &plan, *r, 1))
            .sum::<f64>()
            / rects.len() as f64;
        let full = PixelRect {
            x0: 0,
            y0: 0,
            width: plan.top().width,
            height: plan.top().height,
        };
        let share_image = particle_share(&prepared, &plan, full, 10);
        println!(
            "{name}:{index} = {id} ({:?} layout, {} x {} camera, {} particles, {} grains), lightings [{}]",
            config.pile.layout,
            plan.top().width,
            plan.top().height,
            plan.scene.pile.particles.len(),
            plan.render.grains.len(),
            names.join(",")
        );
        println!(
            "  pixels on particles: windows {:.1}%, whole image {:.1}%",
            100.0 * share_windows,
            100.0 * share_image
        );
        let base_settings = RenderSettings {
            threads,
            guides: false,
            ..plan.settings.clone()
        };
        let key = serde_json::json!({
            "config": config.to_toml(),
            "scene": index,
            "windows": rects.iter().map(|r| [r.x0, r.y0, r.width, r.height]).collect::<Vec<_>>(),
            "spp": ref_spp,
            "seed": base_settings.seed,
        });
        let dir = out_dir.join(format!("{name}-{index}-w{nwin}x{side}-ref{ref_spp}"));
        let halves = reference(
            &dir,
            &key,
            &prepared,
            &plan,
            &base_settings,
            &rects,
            ref_spp,
        );
        let refs: Vec<Film> = halves.iter().map(|(a, b)| mean_of(a, b)).collect();
        let ref_noise: Vec<f64> = halves
            .iter()
            .map(|(a, b)| rel_mse_of_mean(a, b).unwrap())
            .collect();
        println!(
            "  reference noise (relMSE of the reference itself): {}",
            names
                .iter()
                .zip(&ref_noise)
                .map(|(n, e)| format!("{n} {e:.5}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        println!(
            "  {:<22} {:>8} {:>8}  relMSE per lighting [{}]",
            "setting",
            "CPU-s",
            "spp",
            names.join(", ")
        );
        let mut runs: Vec<(String, RenderSettings)> = spps
            .iter()
            .map(|&s| {
                (
                    format!("fixed {s}"),
                    RenderSettings {
                        spp: s,
                        adaptive: None,
                        guides: denoise_on,
                        ..base_settings.clone()
                    },
                )
            })
            .collect();
        for &t in &thresholds {
            runs.push((
                format!("adaptive {t} ({min_spp}-{max_spp})"),
                RenderSettings {
                    spp: max_spp,
                    adaptive: Some(Adaptive {
                        threshold: t,
                        min_spp,
                    }),
                    guides: denoise_on,
                    ..base_settings.clone()
                },
            ));
        }
        for (label, s) in runs {
            let mut cpu = Vec::new();
            let mut last = None;
            for _ in 0..repeats.max(1) {
                let (films, c, samples) = render_stack(&prepared, &plan, &s, &rects);
                cpu.push(c);
                last = Some((films, samples));
            }
            let (stacked, samples) = last.unwrap();
            let films = &stacked.films;
            let px = films[0].pixels.len() as f64;
            let errors = |films: &[Film]| -> Vec<f64> {
                films
                    .iter()
                    .zip(&refs)
                    .map(|(f, r)| rel_mse(f, r).unwrap())
                    .collect()
            };
            let show = |e: &[f64]| {
                e.iter()
                    .map(|e| format!("{e:.5}"))
                    .collect::<Vec<_>>()
                    .join("  ")
            };
            let errs = errors(films);
            let cpu_s = median(cpu.clone());
            println!(
                "  {label:<22} {cpu_s:>8.2} {:>8.1}  {}",
                samples as f64 / px,
                show(&errs)
            );
            let denoised_errs = (!stacked.denoised.is_empty()).then(|| errors(&stacked.denoised));
            if let Ok(d) = std::env::var("BENCH_DUMP") {
                std::fs::create_dir_all(&d).unwrap();
                let save = |f: &Film, n: &str| {
                    ballast_render::output::film_to_srgb8(f, 0.0)
                        .save(format!("{d}/{name}{index}_{}_{n}.png", s.spp))
                        .unwrap()
                };
                for (k, f) in films.iter().enumerate() {
                    save(f, &format!("raw{k}"));
                    save(&refs[k], &format!("ref{k}"));
                    if let Some(dn) = stacked.denoised.get(k) {
                        save(dn, &format!("dn{k}"));
                    }
                }
            }
            if let Some(e) = &denoised_errs {
                println!(
                    "  {:<22} {:>8.2} {:>8.1}  {}",
                    format!("  denoised ({:.2} s)", stacked.denoise_cpu),
                    cpu_s + stacked.denoise_cpu,
                    samples as f64 / px,
                    show(e)
                );
            }
            let row = serde_json::json!({
                "commit": commit,
                "scene": spec,
                "id": id,
                "setting": label,
                "spp": s.spp,
                "adaptive": s.adaptive.map(|a| [a.threshold as f64, a.min_spp as f64]),
                "cpu_seconds": cpu,
                "mean_spp": samples as f64 / px,
                "lightings": names,
                "rel_mse": errs,
                "denoised_rel_mse": denoised_errs,
                "denoise_settings": denoise_on.then(|| format!("{:?}", denoise_settings())),
                "denoise_cpu_seconds": stacked.denoise_cpu,
                "reference_spp": ref_spp,
                "reference_noise": ref_noise,
                "window_px": px,
            });
            writeln!(results, "{row}").expect("results.jsonl");
        }
    }
}
