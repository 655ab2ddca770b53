//! `ballast-synth render`: path-trace a scene file under several lightings, with exact
//! instance-id, depth and normal passes and the camera of every image.
//!
//! SCENE is either a generated scene (its folder `<dataset>/scenes/<id>` or that folder's
//! `scene.json`: poses, fines and grains are read back, the library comes from the dataset's
//! `config.toml`), or the JSON serialisation of `ballast_render::RenderScene` (documented in
//! `ballast_render::scene`); `--demo N` writes such a file with N procedural rocks. A generated
//! scene re-rendered at its dataset's resolution and spp, with its own lightings, photo options
//! and seed (the defaults), reproduces the dataset's images byte for byte.

use std::path::PathBuf;

use anyhow::Context;
use ballast_dataset::saved::{
    default_lightings_and_seed, is_saved_scene, lightings_for, load_saved_scene, views_for,
};
use ballast_render::integrator::PathSettings;
use ballast_render::job::{read_scene, run_job_with, RenderJob, TextureFolders};
use ballast_render::Adaptive;

/// Arguments.
#[derive(clap::Args)]
pub struct Args {
    /// A generated scene (folder or its scene.json) or a RenderScene JSON file.
    pub scene: PathBuf,
    /// Output folder: rgb_<lighting>.png (and rgb_<lighting>_denoised.png), instance.png, depth.exr, normal.exr, camera.json, render.json.
    #[arg(long, default_value = "render-out")]
    pub out: PathBuf,
    /// Image size in pixels (square).
    #[arg(long, default_value_t = 1000)]
    pub resolution: u32,
    /// Samples per pixel.
    #[arg(long, default_value_t = 16)]
    pub spp: u32,
    /// Comma-separated lightings: sun, sun:ELEV:AZ (degrees), overcast, shade, uniform, hdr:FILE
    /// (.hdr/.exr). Default: a generated scene's own lightings, else sun,overcast,shade. For a
    /// generated scene a name keeps what the scene drew for it (the k-th `sun` is its k-th sun,
    /// with its image's [photo] options); `sun:ELEV:AZ` and names it has no lighting of are
    /// fixed defaults.
    #[arg(long)]
    pub lighting: Option<String>,
    /// Views: topdown, ortho (line scan), ring:N (oblique views for point clouds) or
    /// trajectory. For a generated scene, topdown is its dataset's own top camera and
    /// trajectory its dataset's camera path ([render.trajectory]); else topdown is a pinhole
    /// covering the container.
    #[arg(long, default_value = "topdown")]
    pub camera: String,
    /// Sampler seed. Default: a generated scene's own render seed, else 0.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Worker threads (0 = all cores); the images do not depend on it.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Also write linear-radiance EXR images.
    #[arg(long)]
    pub exr: bool,
    /// Exposure shift in stops, -8 to 8 (the default meters a white card, see
    /// ballast_render::tonemap).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub exposure_ev: f32,
    /// Maximum path length (surface interactions).
    #[arg(long, default_value_t = 6)]
    pub max_depth: u32,
    /// Folder of PNG / JPEG rock textures replacing the scene's rock looks (triplanar mapping).
    #[arg(long)]
    pub rock_textures: Option<PathBuf>,
    /// Folder of PNG / JPEG fines textures for the fines surface and the texture mixing.
    #[arg(long)]
    pub fines_textures: Option<PathBuf>,
    /// Tile size of the image textures, metres.
    #[arg(long, default_value_t = 0.05)]
    pub texture_tile: f32,
    /// Adaptive sampling: a pixel stops once its estimated relative standard error is below
    /// this (--spp is then the most a pixel takes; see ballast_render::Adaptive). Default: off.
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    pub noise_threshold: Option<f32>,
    /// Samples every pixel takes before adaptive sampling may stop it (default 16); only
    /// with --noise-threshold.
    #[arg(long, value_name = "N")]
    pub min_spp: Option<u32>,
    /// Also write a denoised copy of each image, rgb_<lighting>_denoised.png; the raw images
    /// are written as always and keep their bytes.
    #[arg(long)]
    pub denoised: bool,
    /// Instead of rendering, write a procedural test scene with this many rocks to SCENE.
    #[arg(long)]
    pub demo: Option<usize>,
}

/// Most rocks of a `--demo` scene (instances of 24 shapes: memory is not the bound, the
/// settling and the JSON are).
const MAX_DEMO_ROCKS: usize = 100_000;

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    if let Some(n) = args.demo {
        anyhow::ensure!(
            (1..=MAX_DEMO_ROCKS).contains(&n),
            "--demo {n}: 1 to {MAX_DEMO_ROCKS} rocks"
        );
        // A new file only: SCENE is the file a render reads, and may be a dataset's scene.json.
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&args.scene)
            .map_err(|e| match e.kind() {
                std::io::ErrorKind::AlreadyExists => anyhow::anyhow!(
                    "{}: exists; --demo writes a new scene file (remove it or name another)",
                    args.scene.display()
                ),
                _ => anyhow::anyhow!("writing {}: {e}", args.scene.display()),
            })?;
        let scene = ballast_render::test_scene::rock_scene(n, 0.5, true, args.seed.unwrap_or(0));
        serde_json::to_writer(std::io::BufWriter::new(file), &scene)
            .with_context(|| format!("writing {}", args.scene.display()))?;
        outln!(
            "wrote demo scene with {n} rocks to {}",
            args.scene.display()
        )?;
        return Ok(());
    }
    if args.max_depth == 0 {
        anyhow::bail!("--max-depth must be >= 1");
    }
    ballast_dataset::generate::check_threads(args.threads).context("--threads")?;
    let most = ballast_render::photo::MAX_EXPOSURE_EV;
    if !(args.exposure_ev.is_finite() && args.exposure_ev.abs() <= most) {
        anyhow::bail!(
            "--exposure-ev {}: must be a number of stops within +-{most}",
            args.exposure_ev
        );
    }
    // A generated scene's folder holds its dataset's labels for exactly its images: a render
    // into it would replace them with images those labels do not describe.
    if args
        .out
        .join(ballast_dataset::layout::COMPLETE_MARKER)
        .exists()
    {
        anyhow::bail!(
            "--out {}: a generated scene's folder (it holds {}); render into another folder",
            args.out.display(),
            ballast_dataset::layout::COMPLETE_MARKER
        );
    }
    // generate's bound: 4 billion samples a pixel rendered on and on.
    let most = ballast_dataset::config::MAX_SPP;
    anyhow::ensure!(
        (1..=most).contains(&args.spp),
        "--spp {}: must be 1..{most} samples a pixel",
        args.spp
    );
    if let (None, Some(n)) = (args.noise_threshold, args.min_spp) {
        eprintln!(
            "warning: --min-spp {n} does nothing without --noise-threshold (adaptive \
             sampling): every pixel takes --spp"
        );
    }
    let min_spp = args
        .min_spp
        .unwrap_or(ballast_dataset::config::DEFAULT_MIN_SPP);
    if let Some(t) = args.noise_threshold {
        if !(t > 0.0 && t.is_finite()) {
            anyhow::bail!("--noise-threshold {t} must be a positive number");
        }
        if min_spp < 2 {
            anyhow::bail!("--min-spp {min_spp} must be >= 2");
        }
        let adaptive = ballast_render::Adaptive {
            threshold: t,
            min_spp,
        };
        if let Some(why) = adaptive.inert_at(args.spp) {
            eprintln!("warning: --noise-threshold: {why}");
        }
    }
    let t0 = std::time::Instant::now();
    // A folder can only be a generated scene's: its scene.json is read (and its faults named)
    // as one, not the folder as a render scene file.
    let saved = if args.scene.is_dir() || is_saved_scene(&args.scene) {
        Some(load_saved_scene(&args.scene).map_err(anyhow::Error::msg)?)
    } else {
        None
    };
    let (_, own_seed) = default_lightings_and_seed(saved.as_ref());
    let (lightings, photos) = lightings_for(saved.as_ref(), args.lighting.as_deref())
        .map_err(anyhow::Error::msg)
        .context("--lighting")?;
    let seed = args.seed.unwrap_or(own_seed);
    let job = RenderJob {
        scene: args.scene.clone(),
        out: args.out.clone(),
        resolution: args.resolution,
        spp: args.spp,
        lightings,
        views: views_for(saved.as_ref(), &args.camera)
            .map_err(anyhow::Error::msg)
            .context("--camera")?,
        seed,
        threads: args.threads,
        linear_exr: args.exr,
        exposure_ev: args.exposure_ev,
        path: PathSettings {
            max_depth: args.max_depth,
            ..PathSettings::default()
        },
        adaptive: args
            .noise_threshold
            .map(|threshold| Adaptive { threshold, min_spp }),
        textures: TextureFolders {
            rock: args.rock_textures.clone(),
            fines: args.fines_textures.clone(),
            tile_m: args.texture_tile,
        },
        denoised: args.denoised,
        photos,
    };
    let what = format!(
        "rendering {} at {} px / {} spp, {} lighting(s)",
        args.scene.display(),
        args.resolution,
        args.spp,
        job.lightings.len()
    );
    let busy = super::busy::start(&what);
    let progress = |done: f64| busy.share(&what, done);
    let report = match saved {
        Some(s) => run_job_with(&job, s.render, t0, &progress),
        None => {
            let t0 = std::time::Instant::now();
            read_scene(&job.scene).and_then(|scene| run_job_with(&job, scene, t0, &progress))
        }
    }
    .with_context(|| format!("rendering {}", args.scene.display()))?;
    drop(busy);
    if let Some(first) = report.left_from_earlier.first() {
        eprintln!(
            "warning: {} file(s) of an earlier render in {} were not rewritten and may not match \
             this render's passes, e.g. {}",
            report.left_from_earlier.len(),
            args.out.display(),
            first.display()
        );
    }
    let rays: u64 = report.views.iter().map(|v| v.rays).sum();
    let secs: f64 = report.views.iter().map(|v| v.seconds).sum();
    outln!(
        "rendered {} view(s) x {} lighting(s) at {}x{} / {} spp in {:.2} s ({:.2} Mrays/s); {} files in {}",
        report.views.len(),
        job.lightings.len(),
        args.resolution,
        args.resolution,
        args.spp,
        secs,
        rays as f64 / secs.max(1e-9) / 1e6,
        report.files.len(),
        args.out.display()
    )?;
    Ok(())
}
