//! `ballast-synth generate`: the main job. Config, CLI overrides, the scene plan, the
//! parallel resumable driver, and finalize.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use ballast_dataset::config::Config;
use ballast_dataset::finalize::finalize;
use ballast_dataset::scene::generate_scene;
use ballast_dataset::{run_scenes, DatasetLayout, SceneOutcome, Shard};
use ballast_grading::{Gradation, GradationSpec};

/// Generate a dataset (with no arguments: a small one on the built-in defaults).
#[derive(clap::Args)]
pub struct Args {
    /// Config file (TOML); every knob has a default.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Output dataset folder.
    #[arg(long, value_name = "DIR", default_value = "ballast-dataset")]
    out: PathBuf,
    /// Scenes per gradation.
    #[arg(long, value_name = "N")]
    scenes: Option<u32>,
    /// The paper's gradations by fouling index, e.g. 7,14,23,30,39 (replaces `gradations`).
    #[arg(long, value_name = "LIST", value_delimiter = ',')]
    fi: Option<Vec<u32>>,
    /// Dataset seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Image size, pixels.
    #[arg(long, value_name = "PX")]
    resolution: Option<u32>,
    /// Samples per pixel.
    #[arg(long, value_name = "N")]
    spp: Option<u32>,
    /// Adaptive sampling: a pixel stops once its estimated relative standard error is below
    /// this (`render.noise_threshold`; --spp is then the most a pixel takes).
    #[arg(long, value_name = "T")]
    noise_threshold: Option<f32>,
    /// Generate only scenes i with i mod N = K (default: from SLURM_ARRAY_TASK_ID /
    /// JOB_COMPLETION_INDEX when set, else all).
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Shard count when the index comes from JOB_COMPLETION_INDEX (Kubernetes) or overrides
    /// SLURM_ARRAY_TASK_COUNT.
    #[arg(long, value_name = "N")]
    shards: Option<u64>,
    /// Worker threads (default: all cores). Output does not depend on it.
    #[arg(long, value_name = "T")]
    threads: Option<usize>,
    /// Only build dataset.json and coco/annotations.json from the scenes on disk.
    #[arg(long)]
    finalize: bool,
}

fn resolved_config(a: &Args) -> anyhow::Result<(Config, PathBuf)> {
    let (mut c, base) = match &a.config {
        Some(p) => (
            Config::load(p)?,
            p.parent().map(Path::to_path_buf).unwrap_or_default(),
        ),
        None => (Config::default(), PathBuf::from(".")),
    };
    if let Some(n) = a.scenes {
        c.scenes_per_gradation = n;
    }
    if let Some(fis) = &a.fi {
        c.gradations = fis
            .iter()
            .map(|f| GradationSpec::Named(format!("fi{f}")))
            .collect();
    }
    if let Some(s) = a.seed {
        c.seed = s;
    }
    if let Some(r) = a.resolution {
        c.render.resolution = r;
    }
    if let Some(s) = a.spp {
        c.render.spp = s;
    }
    if let Some(t) = a.noise_threshold {
        c.render.noise_threshold = Some(t);
    }
    c.validate()?;
    Ok((c, base))
}

/// The shard from the flag, else the scheduler's environment, else all scenes.
fn shard_of(a: &Args) -> anyhow::Result<Shard> {
    if let Some(s) = &a.shard {
        return Ok(s.parse()?);
    }
    Ok(Shard::from_env(|k| std::env::var(k).ok(), a.shards)?.unwrap_or(Shard::ALL))
}

/// Writes the resolved config, or checks that a dataset already there was made with the
/// same one (resuming or sharding with another config would mix incompatible scenes).
fn pin_config(layout: &DatasetLayout, c: &Config) -> anyhow::Result<()> {
    let path = layout.root.join("config.toml");
    let text = c.to_toml();
    match std::fs::read_to_string(&path) {
        Ok(old) if old == text => Ok(()),
        Ok(_) => bail!(
            "{}: this dataset was made with another config; use a new --out folder or the same settings",
            path.display()
        ),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            ballast_dataset::layout::write_atomic(&path, text.as_bytes())?;
            Ok(())
        }
        Err(e) => Err(e).with_context(|| path.display().to_string()),
    }
}

fn manifest_extra(c: &Config) -> serde_json::Value {
    serde_json::json!({
        "tool": { "name": "ballast-synth", "version": env!("CARGO_PKG_VERSION") },
        "seed": c.seed,
        "config": c,
    })
}

/// Runs the subcommand.
pub fn run(a: Args) -> anyhow::Result<()> {
    let (config, base) = resolved_config(&a)?;
    if let Some(t) = a.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t.max(1))
            .build_global()
            .context("setting the thread count")?;
    }
    let layout = DatasetLayout::new(&a.out);
    let ids = config.scene_ids();
    if a.finalize {
        let table = finalize(&layout, &ids, manifest_extra(&config))?;
        print_table(&layout, &table);
        return Ok(());
    }
    let shard = shard_of(&a)?;
    let gradations: Vec<Gradation> = config
        .gradations
        .iter()
        .map(|g| g.resolve(&base))
        .collect::<Result<_, _>>()?;
    layout.prepare()?;
    pin_config(&layout, &config)?;
    let t0 = Instant::now();
    let library =
        ballast_dataset::saved::library_for(&config, &base).map_err(anyhow::Error::msg)?;
    let owned = (0..ids.len() as u64).filter(|&i| shard.owns(i)).count();
    eprintln!(
        "generating {owned} of {} scenes (shard {shard}) into {} with {} shapes",
        ids.len(),
        a.out.display(),
        library.len()
    );
    // A terminal gets a bar over the scenes and a spinner per scene in flight naming its
    // stage; logs get one plain line per stage and per finished scene.
    let multi = std::io::stderr()
        .is_terminal()
        .then(indicatif::MultiProgress::new);
    let bar = multi.as_ref().map(|m| {
        let b = m.add(indicatif::ProgressBar::new(owned as u64));
        b.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} scenes  {elapsed}")
                .expect("valid template"),
        );
        b
    });
    let spg = config.scenes_per_gradation as u64;
    let workers = a.threads.unwrap_or_else(rayon::current_num_threads);
    let report = run_scenes(&layout, &ids, shard, workers, |index, id, dir| {
        let ts = Instant::now();
        let spinner = multi.as_ref().map(|m| {
            let s = m.add(indicatif::ProgressBar::new_spinner());
            s.enable_steady_tick(std::time::Duration::from_millis(200));
            s
        });
        let stage = |name: &str| match &spinner {
            Some(s) => s.set_message(format!("{id}: {name}")),
            None => eprintln!("scene {id}: {name}"),
        };
        let g = &gradations[(index / spg) as usize];
        let result = generate_scene(&config, &library, g, index, id, dir, &stage);
        if let Some(s) = &spinner {
            s.finish_and_clear();
        }
        let s = result?;
        let line = format!(
            "scene {id}: {} particles, {} masks over {} images, FI {:.1} (target {:.1}), {:.1} s",
            s.particles,
            s.instances_2d,
            s.images,
            s.realised_fi_9_5,
            s.target_fi_9_5,
            ts.elapsed().as_secs_f64()
        );
        match (&multi, &bar) {
            (Some(m), Some(b)) => {
                let _ = m.println(line);
                b.inc(1);
            }
            _ => eprintln!("{line}"),
        }
        Ok(())
    });
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let report = report?;
    eprintln!(
        "{} scenes generated, {} already complete, in {:.1} s",
        report.count(SceneOutcome::Generated),
        report.count(SceneOutcome::Skipped),
        t0.elapsed().as_secs_f64()
    );
    let busy: Vec<&str> = report
        .scenes
        .iter()
        .filter(|s| s.1 == SceneOutcome::Busy)
        .map(|s| s.0.as_str())
        .collect();
    if !busy.is_empty() {
        eprintln!(
            "{} scenes left alone: another live process is generating them ({})",
            busy.len(),
            busy.join(", ")
        );
    }
    if ids.iter().all(|id| layout.is_complete(id)) {
        let table = finalize(&layout, &ids, manifest_extra(&config))?;
        print_table(&layout, &table);
    } else {
        eprintln!(
            "other shards' scenes are still missing; run `generate --finalize` when all are done"
        );
    }
    Ok(())
}

fn print_table(layout: &DatasetLayout, table: &[ballast_dataset::finalize::Table2Row]) {
    println!("dataset {}", layout.root.display());
    println!(
        "{:<14} {:>6} {:>7} {:>7} {:>13} {:>14} {:>13}",
        "gradation", "FI", "scenes", "images", "2D instances", "mean 3D points", "3D instances"
    );
    for r in table {
        println!(
            "{:<14} {:>6.1} {:>7} {:>7} {:>13} {:>14.0} {:>13}",
            r.gradation, r.fi, r.scenes, r.images, r.instances_2d, r.mean_points_3d, r.instances_3d
        );
    }
}
