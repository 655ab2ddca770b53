//! `ballast-synth pile --gradation fi23 --seed 1 [--layout paper|dense] --out DIR [--gltf]`:
//! one settled ballast pile with its fines, written as `scene.json` (recipe + result, with
//! wall-clock figures apart under "timings"), `meshes/particle_XXXX.ply` (world-space render
//! meshes of the coarse particles), `grains.bin` (see `ballast_pile::grains`) and, with
//! `--gltf`, `scene.glb`.

use std::fs;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use ballast_grading::spec::resolve_name;
use ballast_pile::{build_scene, max_penetration, Layout, Scene, SceneSpec};
use ballast_shapes::Library;
use serde_json::{json, Value};

/// Build one physics pile with its fines surface, small particles and grains.
#[derive(clap::Args)]
pub struct Args {
    /// Gradation: a preset (fi7, fi14, fi23, fi30, fi39, arema4a, ...), a fouled mix
    /// (`arema4a+fi25`) or a .toml gradation file.
    #[arg(long, default_value = "fi23")]
    gradation: String,
    /// Dataset seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Scene index within the dataset.
    #[arg(long, default_value_t = 0)]
    scene: u64,
    /// Container layout: `dense` (0.5 m x 0.5 m, two median-size layers), `paper` (the
    /// published runner: 0.5 m x 0.5 m, 600-450 coarse particles by FI) or `sparse` (the
    /// paper's text: 1 m x 1 m, 400-600 coarse particles).
    #[arg(long, default_value = "dense")]
    layout: String,
    /// Output folder (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Also write the settled scene as binary glTF (`scene.glb`).
    #[arg(long)]
    gltf: bool,
    /// Rock density, kg/m^3.
    #[arg(long, default_value_t = 2650.0, allow_negative_numbers = true)]
    density: f64,
    /// Paper and sparse layouts: coarse particle count, `N` or `MIN-MAX` (default: the
    /// runner's count for the FI in `paper`, 400-600 in `sparse`).
    #[arg(long)]
    count: Option<String>,
    /// Dense layout: pile depth in coarse median sizes.
    #[arg(long, default_value_t = 2.0, allow_negative_numbers = true)]
    depth_layers: f64,
    /// Rock friction coefficient.
    #[arg(long, allow_negative_numbers = true)]
    friction: Option<f64>,
    /// Restitution coefficient.
    #[arg(long, allow_negative_numbers = true)]
    restitution: Option<f64>,
    /// Number of shakes (gravity tilts).
    #[arg(long)]
    shakes: Option<u32>,
    /// Gravity tilt of a shake, degrees.
    #[arg(long, allow_negative_numbers = true)]
    tilt_deg: Option<f64>,
    /// Fines porosity n.
    #[arg(long, allow_negative_numbers = true)]
    fines_porosity: Option<f64>,
    /// Grains per m^2 of exposed fines surface.
    #[arg(long, allow_negative_numbers = true)]
    grain_density: Option<f64>,
    /// Worker threads (default: all cores). The output does not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// Also measure the largest interpenetration of the coarse render meshes (slow on dense
    /// piles) and record it in scene.json.
    #[arg(long)]
    check_penetration: bool,
    /// Skip the per-particle PLY meshes.
    #[arg(long)]
    no_meshes: bool,
}

fn parse_count(s: &str) -> anyhow::Result<(usize, usize)> {
    let bad = || anyhow::anyhow!("--count '{s}': expected N or MIN-MAX with 1 <= MIN <= MAX");
    let (a, b) = match s.split_once('-') {
        Some((a, b)) => (
            a.trim().parse().map_err(|_| bad())?,
            b.trim().parse().map_err(|_| bad())?,
        ),
        None => {
            let n = s.trim().parse().map_err(|_| bad())?;
            (n, n)
        }
    };
    if a == 0 || a > b {
        return Err(bad());
    }
    Ok((a, b))
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    let layout = Layout::parse(&args.layout).ok_or_else(|| {
        anyhow::anyhow!(
            "--layout '{}': expected 'paper', 'sparse' or 'dense'",
            args.layout
        )
    })?;
    let gradation = resolve_name(&args.gradation, Path::new("."))
        .with_context(|| format!("--gradation '{}'", args.gradation))?;
    let mut spec = SceneSpec::new(gradation, layout, args.seed);
    spec.scene = args.scene;
    if let Some(c) = &args.count {
        spec.count = parse_count(c)?;
    }
    spec.depth_layers = args.depth_layers;
    let c = &mut spec.config;
    c.density = args.density;
    if let Some(v) = args.friction {
        c.friction = v;
    }
    if let Some(v) = args.restitution {
        c.restitution = v;
    }
    if let Some(v) = args.shakes {
        c.shake.count = v;
    }
    if let Some(v) = args.tilt_deg {
        c.shake.tilt_deg = v;
    }
    if let Some(v) = args.fines_porosity {
        c.fines.porosity = v;
    }
    if let Some(v) = args.grain_density {
        c.fines.grain_density = v;
    }
    let pool = {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(t) = args.threads {
            if t == 0 {
                bail!("--threads 0: need at least one thread");
            }
            b = b.num_threads(t);
        }
        b.build().context("starting the worker threads")?
    };
    let t0 = Instant::now();
    let lib = pool.install(Library::builtin);
    let library_s = t0.elapsed().as_secs_f64();
    let scene = pool
        .install(|| build_scene(&lib, &spec))
        .with_context(|| format!("building the {} pile of '{}'", args.layout, args.gradation))?;
    let penetration = if args.check_penetration {
        let p = pool
            .install(|| max_penetration(&lib, &scene.pile.particles))
            .map_err(|e| anyhow::anyhow!("measuring penetration: {e}"))?;
        Some(p)
    } else {
        None
    };

    let out = &args.out;
    fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let t1 = Instant::now();
    if !args.no_meshes {
        let dir = out.join("meshes");
        fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        for p in &scene.pile.particles {
            let path = dir.join(format!("particle_{:04}.ply", p.id));
            ballast_mesh::write(&path, &p.world_mesh(&lib))
                .with_context(|| format!("writing {}", path.display()))?;
        }
    }
    let gpath = out.join("grains.bin");
    let f = fs::File::create(&gpath).with_context(|| format!("creating {}", gpath.display()))?;
    scene
        .pile
        .grains
        .write(BufWriter::new(f))
        .with_context(|| format!("writing {}", gpath.display()))?;
    if args.gltf {
        let path = out.join("scene.glb");
        let f = fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        ballast_pile::gltf::write_glb(&scene.pile, &lib, BufWriter::new(f))
            .with_context(|| format!("writing {}", path.display()))?;
    }
    let write_s = t1.elapsed().as_secs_f64();
    let doc = scene_json(&spec, &scene, &lib, penetration, library_s, write_s);
    let path = out.join("scene.json");
    let mut bytes = serde_json::to_vec_pretty(&doc)?;
    bytes.push(b'\n');
    fs::write(&path, bytes).with_context(|| format!("writing {}", path.display()))?;
    let p = &scene.pile;
    println!(
        "{}: {} coarse + {} small particles, {} grains; fines height {:.1} mm; depth {:.1} mm \
         ({:.2} median sizes); coverage {:.1}%; PSD within {:.3} points; settle {:.2} s",
        out.display(),
        p.particles.len(),
        p.small.len(),
        p.grains.len(),
        p.fines.height * 1e3,
        p.mean_top_height * 1e3,
        p.mean_top_height / scene.target_coarse_median,
        100.0 * p.coverage,
        scene.psd_max_deviation.1,
        p.timings.settle_s
    );
    Ok(())
}

fn scene_json(
    spec: &SceneSpec,
    s: &Scene,
    lib: &Library,
    penetration: Option<ballast_pile::Penetration>,
    library_s: f64,
    write_s: f64,
) -> Value {
    let p = &s.pile;
    let particles: Vec<Value> = p
        .particles
        .iter()
        .map(|q| {
            let sh = &lib.shapes[q.shape as usize];
            json!({
                "id": q.id,
                "shape": q.shape,
                "shape_name": sh.name,
                "size_mm": q.size * 1e3,
                "scale_m": q.scale,
                "mass_kg": q.mass,
                "pose": {"translation": q.translation, "rotation_xyzw": q.rotation},
                "morphology": sh.morphology.scaled(q.scale),
            })
        })
        .collect();
    let small: Vec<Value> = p
        .small
        .iter()
        .map(|q| {
            json!({
                "id": q.id, "shape": q.shape, "size_mm": q.size * 1e3, "scale_m": q.scale,
                "mass_kg": q.mass,
                "pose": {"translation": q.translation, "rotation_xyzw": q.rotation},
            })
        })
        .collect();
    let curve = |g: &ballast_grading::Gradation| -> Vec<Value> {
        g.at_sieves()
            .into_iter()
            .map(|(size, passing)| json!({"sieve_mm": size * 1e3, "passing_pct": passing}))
            .collect()
    };
    json!({
        "format": "ballast-synth scene",
        "version": 1,
        "tool": concat!("ballast-synth ", env!("CARGO_PKG_VERSION")),
        "units": "SI (m, kg, s) unless a field says _mm or _pct; z up, floor z = 0 centred on the origin; quaternions [x, y, z, w]",
        "recipe": {
            "seed": spec.seed,
            "scene": spec.scene,
            "layout": spec.layout,
            "gradation": spec.gradation,
            "count": spec.count,
            "depth_layers": spec.depth_layers,
            "coarse_porosity": spec.coarse_porosity,
            "pile": spec.config,
            "library": {"source": "builtin", "shapes": lib.shapes.len()},
        },
        "result": {
            "container": p.container,
            "particles": particles,
            "small_particles": small,
            "fines": {
                "surface": "z = max(0, height + sum_m amplitude_m sin(2 pi (kx_m u + ky_m v) + phase_m)), u = (x + width/2)/width, v = (y + depth/2)/depth",
                "params": p.fines,
                "balance_error": p.fines.balance_error(),
                "target_mass_kg": s.fines_target.mass,
                "realised_mass_kg": p.fines_mass(),
            },
            "grains": {"file": "grains.bin", "count": p.grains.len(),
                       "layout": "little-endian: b'BGRN', u32 version 1, u64 count, then per grain f32 x y z (m), i16 qx qy qz qw (/32767), u16 size (um), u16 shape"},
            "psd": {
                "target": curve(&s.target),
                "realised": curve(&s.realised),
                "max_deviation": {"sieve_mm": s.psd_max_deviation.0 * 1e3, "points": s.psd_max_deviation.1},
            },
            "fouling": {"target": s.target_indices, "realised": s.realised_indices},
            "pile": {
                "coarse_count": p.particles.len(),
                "coarse_mass_kg": p.coarse_mass(),
                "coarse_median_target_mm": s.target_coarse_median * 1e3,
                "coarse_d50_placed_mm": p.coarse_d50() * 1e3,
                "mean_top_height_mm": p.mean_top_height * 1e3,
                "depth_in_median_sizes": p.mean_top_height / s.target_coarse_median,
                "coverage": p.coverage,
                "coarse_settle": p.coarse_settle,
                "small_settle": p.small_settle,
                "max_penetration_mm": penetration.map(|x| x.depth * 1e3),
            },
        },
        "timings": {
            "library_s": library_s,
            "settle_s": p.timings.settle_s,
            "fines_s": p.timings.fines_s,
            "small_s": p.timings.small_s,
            "grains_s": p.timings.grains_s,
            "write_s": write_s,
        },
    })
}
