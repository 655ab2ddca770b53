//! `ballast-synth generate`: the main job. The arguments become a
//! [`GenerateRequest`]; the run itself is `ballast_dataset::generate`, shared with Python.

use std::collections::HashMap;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

use ballast_dataset::generate::{
    generate, resolve_config, set_threads, ConfigSource, GenerateRequest, LogProgress, Overrides,
    Progress, RENDER_STAGE,
};
use ballast_dataset::{DatasetLayout, Shard};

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
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    noise_threshold: Option<f32>,
    /// Also write a denoised copy of each image, rgb_<lighting>_denoised.png
    /// (`outputs.denoised`); the raw render is written as always.
    #[arg(long)]
    denoised: bool,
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
    /// Write each particle's library shape once (meshes/shape_<id>.ply) and leave its pose
    /// in scene.json, instead of a world-space mesh per particle (`outputs.meshes = "compact"`).
    #[arg(long)]
    compact_meshes: bool,
    /// Only build dataset.json, coco/ and report.html from the scenes on disk, with the
    /// dataset's own config.toml (a --config or override given must match it).
    #[arg(long)]
    finalize: bool,
}

/// The shard from the flag, else the scheduler's environment, else all scenes.
fn shard_of(a: &Args) -> anyhow::Result<Shard> {
    Ok(Shard::resolve(a.shard.as_deref(), a.shards, |k| {
        std::env::var(k).ok()
    })?)
}

/// A terminal gets a bar over the scenes and a spinner per scene in flight naming its stage;
/// the render stage shows its share done and the time left. Logs get one plain line per stage
/// and per finished scene, and one a minute during a long render ([`LogProgress`]).
struct TerminalProgress {
    multi: indicatif::MultiProgress,
    bar: Mutex<Option<indicatif::ProgressBar>>,
    /// Per scene in flight: its spinner and, in its render stage, when the render began.
    spinners: Mutex<HashMap<String, (indicatif::ProgressBar, Option<Instant>)>>,
}

impl Progress for TerminalProgress {
    fn note(&self, line: &str) {
        eprintln!("{line}");
    }
    fn planned(&self, scenes: usize) {
        let b = self.multi.add(indicatif::ProgressBar::new(scenes as u64));
        b.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} scenes  {elapsed}")
                .expect("valid template"),
        );
        *self.bar.lock().expect("no panics while held") = Some(b);
    }
    fn scene_started(&self, id: &str) {
        let s = self.multi.add(indicatif::ProgressBar::new_spinner());
        s.enable_steady_tick(std::time::Duration::from_millis(200));
        self.spinners
            .lock()
            .expect("no panics while held")
            .insert(id.to_string(), (s, None));
    }
    fn stage(&self, id: &str, stage: &str) {
        if let Some((s, render)) = self
            .spinners
            .lock()
            .expect("no panics while held")
            .get_mut(id)
        {
            s.set_message(format!("{id}: {stage}"));
            *render = (stage == RENDER_STAGE).then(Instant::now);
        }
    }
    fn rendered(&self, id: &str, done: f64) {
        if let Some((s, Some(began))) = self.spinners.lock().expect("no panics while held").get(id)
        {
            let share = ballast_core::progress::share_text(done, began.elapsed());
            s.set_message(format!("{id}: {RENDER_STAGE} {share}"));
        }
    }
    fn scene_finished(&self, id: &str, line: Option<&str>) {
        if let Some(s) = self
            .spinners
            .lock()
            .expect("no panics while held")
            .remove(id)
        {
            s.0.finish_and_clear();
        }
        if let Some(l) = line {
            let _ = self.multi.println(l);
            if let Some(b) = self.bar.lock().expect("no panics while held").as_ref() {
                b.inc(1);
            }
        }
    }
}

impl TerminalProgress {
    fn finish(&self) {
        if let Some(b) = self.bar.lock().expect("no panics while held").take() {
            b.finish_and_clear();
        }
    }
}

/// Runs the subcommand.
pub fn run(a: Args) -> anyhow::Result<()> {
    let config = match &a.config {
        Some(p) => ConfigSource::File(p.clone()),
        None => ConfigSource::Default,
    };
    let overrides = Overrides {
        scenes: a.scenes,
        fi: a.fi.clone(),
        seed: a.seed,
        resolution: a.resolution,
        spp: a.spp,
        noise_threshold: a.noise_threshold,
        denoised: a.denoised.then_some(true),
        compact_meshes: a.compact_meshes.then_some(true),
    };
    // The config is checked before anything else happens (the thread pool, the shard).
    resolve_config(&config, &overrides)?;
    if let Some(t) = a.threads {
        set_threads(t)?;
    }
    let shard = if a.finalize {
        Shard::ALL
    } else {
        shard_of(&a)?
    };
    let request = GenerateRequest {
        config,
        overrides,
        out: a.out.clone(),
        shard,
        workers: a.threads.unwrap_or_else(rayon::current_num_threads),
        finalize_only: a.finalize,
    };
    let report = if std::io::stderr().is_terminal() {
        let p = TerminalProgress {
            multi: indicatif::MultiProgress::new(),
            bar: Mutex::new(None),
            spinners: Mutex::new(HashMap::new()),
        };
        let r = generate(&request, &p);
        p.finish();
        r
    } else {
        generate(&request, &LogProgress::default())
    }?;
    if let Some(table) = &report.table {
        print_table(&DatasetLayout::new(&a.out), table)?;
    }
    if !report.busy.is_empty() {
        return Err(ScenesBusy(report.busy).into());
    }
    Ok(())
}

/// The run did all it could, but left scenes to another live process that holds their locks
/// (a resubmitted task while the first still runs, a lingering pod, a dead node's lock
/// before its lease ends). Not success: a Slurm `afterok` finalize or a Kubernetes Job must
/// not count the shard done. The exit status is [`ScenesBusy::EXIT`], "try again later".
#[derive(Debug)]
pub struct ScenesBusy(pub Vec<String>);

impl ScenesBusy {
    /// `EX_TEMPFAIL` of `sysexits.h`.
    pub const EXIT: i32 = 75;
}

impl std::fmt::Display for ScenesBusy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // The list is in the note above; the first few say which.
        let shown: Vec<&str> = self.0.iter().take(3).map(String::as_str).collect();
        let more = match self.0.len().saturating_sub(shown.len()) {
            0 => String::new(),
            n => format!(" and {n} more"),
        };
        write!(
            f,
            "{} scene(s) left to another live process that is generating them ({}{more}); \
             the rest is done: run this again once that process has ended",
            self.0.len(),
            shown.join(", ")
        )
    }
}

impl std::error::Error for ScenesBusy {}

fn print_table(
    layout: &DatasetLayout,
    table: &[ballast_dataset::finalize::Table2Row],
) -> anyhow::Result<()> {
    outln!("dataset {}", layout.root.display())?;
    // "FI 3/8": the paper names its gradations by the 3/8 in. index (P9.5 + P0.075), which is
    // not Selig's FI (P4.75 + P0.075, the scenes' `target_fi` in dataset.json).
    let w = table
        .iter()
        .map(|r| r.gradation.len())
        .max()
        .unwrap_or(0)
        .max(14);
    outln!(
        "{:<w$} {:>6} {:>7} {:>7} {:>13} {:>14} {:>13}",
        "gradation",
        "FI 3/8",
        "scenes",
        "images",
        "2D instances",
        "mean 3D points",
        "3D instances"
    )?;
    for r in table {
        outln!(
            "{:<w$} {:>6.1} {:>7} {:>7} {:>13} {:>14.0} {:>13}",
            r.gradation,
            r.fi,
            r.scenes,
            r.images,
            r.instances_2d,
            r.mean_points_3d,
            r.instances_3d
        )?;
    }
    Ok(())
}
