//! `ballast-synth pile --gradation fi23 --seed 1 [--layout paper|dense] --out DIR [--gltf]`:
//! one settled ballast pile with its fines, written as `scene.json` (the scene document that
//! `generate` writes too, `ballast_dataset::document`, without the image parts; wall-clock
//! figures apart under "timings"), `meshes/particle_XXXXX.ply` (world-space render
//! meshes of the coarse particles), `grains.bin` (see `ballast_pile::grains`) and, with
//! `--gltf`, `scene.glb`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use ballast_dataset::pile_folder::{write_folder, FolderOptions};
use ballast_grading::spec::resolve_name;
use ballast_pile::{build_scene, max_penetration, Layout, SceneSpec};
use ballast_shapes::Library;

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
    /// Output folder: a new or empty one (a pile's files are one pile's).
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
    /// Dense layout: pile depth in coarse median sizes [default: 2].
    #[arg(long, allow_negative_numbers = true)]
    depth_layers: Option<f64>,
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
    anyhow::ensure!(
        b <= ballast_dataset::config::MAX_PILE_PARTICLES,
        "--count '{s}': at most {} particles in one pile",
        ballast_dataset::config::MAX_PILE_PARTICLES
    );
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
    // Each layout takes one of the two size settings; the other would be silently ignored.
    let dense = matches!(layout, Layout::Dense);
    if dense && args.count.is_some() {
        bail!("--count applies to the paper and sparse layouts; a dense pile's size is --depth-layers");
    }
    if !dense && args.depth_layers.is_some() {
        bail!(
            "--depth-layers applies to the dense layout; a {} pile's size is --count",
            args.layout
        );
    }
    // Stale meshes of another pile, or a dataset scene's labels, would sit beside this one.
    if let Ok(mut entries) = std::fs::read_dir(&args.out) {
        if entries.next().is_some() {
            bail!(
                "--out {}: not empty; pile writes a new folder (remove it or name another)",
                args.out.display()
            );
        }
    }
    let mut spec = SceneSpec::new(gradation, layout, args.seed);
    spec.scene = args.scene;
    if let Some(c) = &args.count {
        spec.count = parse_count(c)?;
    }
    if let Some(d) = args.depth_layers {
        spec.depth_layers = d;
    }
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
            ballast_dataset::generate::check_worker_threads(t).context("--threads")?;
            b = b.num_threads(t);
        }
        b.build().context("starting the worker threads")?
    };
    let busy = super::busy::start("building the shape library");
    let t0 = Instant::now();
    let lib = pool.install(Library::builtin);
    let library_s = t0.elapsed().as_secs_f64();
    busy.step(&format!(
        "settling the {} pile of '{}'",
        args.layout, args.gradation
    ));
    let scene = pool
        .install(|| build_scene(&lib, &spec))
        .with_context(|| format!("building the {} pile of '{}'", args.layout, args.gradation))?;
    let penetration = if args.check_penetration {
        busy.step("measuring the interpenetration of the render meshes");
        let p = pool
            .install(|| max_penetration(&lib, &scene.pile.particles))
            .map_err(|e| anyhow::anyhow!("measuring penetration: {e}"))?;
        Some(p)
    } else {
        None
    };

    let out = &args.out;
    busy.step(&format!("writing {}", out.display()));
    write_folder(
        out,
        &spec,
        &scene,
        &lib,
        penetration,
        library_s,
        FolderOptions {
            meshes: !args.no_meshes,
            gltf: args.gltf,
        },
    )
    .map_err(anyhow::Error::msg)?;
    drop(busy);
    let p = &scene.pile;
    // A clean gradation's surface sits below the floor by construction (see
    // `FinesSurface::height`); a negative height would read as a fault.
    let fines = if p.fines.target_solid_volume > 0.0 {
        format!("fines height {:.1} mm", p.fines.height * 1e3)
    } else {
        "no fines".to_owned()
    };
    outln!(
        "{}: {} coarse + {} small particles, {} grains; {fines}; depth {:.1} mm \
         ({:.2} median sizes); coverage {:.1}%; PSD within {:.3} points; settle {:.2} s",
        out.display(),
        p.particles.len(),
        p.small.len(),
        p.grains.len(),
        p.mean_top_height * 1e3,
        p.mean_top_height / scene.target_coarse_median,
        100.0 * p.coverage,
        scene.psd_max_deviation.1,
        p.timings.settle_s
    )?;
    Ok(())
}
