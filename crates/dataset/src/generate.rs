//! The one entry point of a dataset run, shared by the CLI (`ballast-synth generate`) and the
//! Python binding (`ballast_synth.generate`): config resolution and the overrides a front end
//! offers, pinning the config into the dataset, library and gradation resolution, the scene
//! plan, the parallel resumable run and finalize once every scene is there. Front ends only
//! parse their arguments into a [`GenerateRequest`] and show [`Progress`] their own way, so the
//! two cannot drift apart (same request, same bytes).

use std::path::{Path, PathBuf};
use std::time::Instant;

use ballast_grading::{Gradation, GradationSpec, GradingError};
use serde::Serialize;

use crate::config::{Config, ConfigError};
use crate::finalize::{finalize, Table2Row};
use crate::layout::DatasetLayout;
use crate::run::{run_scenes, SceneOutcome};
use crate::scene::{generate_scene, SceneProgress, SceneSummary};
use crate::shard::Shard;
use crate::DatasetError;
use ballast_core::files::Pinned;
use ballast_core::progress::LogThrottle;

/// Where the config comes from.
#[derive(Debug, Clone)]
pub enum ConfigSource {
    /// The built-in defaults; relative paths in it resolve against the current directory.
    Default,
    /// A TOML file; relative paths in it (library folder, gradation files) resolve against
    /// the file's folder.
    File(PathBuf),
    /// A parsed document (e.g. a Python dict) with the config's structure; `name` labels it
    /// in errors and `base` is where its relative paths resolve.
    Value {
        /// The document.
        value: serde_json::Value,
        /// How errors name it, e.g. `config dict`.
        name: String,
        /// Folder its relative paths resolve against.
        base: PathBuf,
    },
}

/// The knobs a front end may set over the config (each `None` keeps the config's value).
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// Scenes per gradation.
    pub scenes: Option<u32>,
    /// The paper's gradations by 3/8 in. fouling index (replaces `gradations`).
    pub fi: Option<Vec<u32>>,
    /// Dataset seed.
    pub seed: Option<u64>,
    /// Image size, pixels.
    pub resolution: Option<u32>,
    /// Samples per pixel.
    pub spp: Option<u32>,
    /// Adaptive sampling's noise threshold (`render.noise_threshold`).
    pub noise_threshold: Option<f32>,
    /// Write denoised copies of the images too (`outputs.denoised`).
    pub denoised: Option<bool>,
    /// Library shapes plus poses instead of world meshes (`outputs.meshes = "compact"`).
    pub compact_meshes: Option<bool>,
}

impl Overrides {
    /// Does it set nothing?
    pub fn is_empty(&self) -> bool {
        let Overrides {
            scenes,
            fi,
            seed,
            resolution,
            spp,
            noise_threshold,
            denoised,
            compact_meshes,
        } = self;
        scenes.is_none()
            && fi.is_none()
            && seed.is_none()
            && resolution.is_none()
            && spp.is_none()
            && noise_threshold.is_none()
            && denoised.is_none()
            && compact_meshes.is_none()
    }
}

/// One run of `generate`.
#[derive(Debug, Clone)]
pub struct GenerateRequest {
    /// The config.
    pub config: ConfigSource,
    /// Overrides on top of it.
    pub overrides: Overrides,
    /// Dataset folder.
    pub out: PathBuf,
    /// Which scenes this process generates.
    pub shard: Shard,
    /// Scenes generated at once (each also uses the global rayon pool inside).
    pub workers: usize,
    /// Only build the manifest and the COCO file from the scenes on disk.
    pub finalize_only: bool,
}

/// What a front end is told while a run goes on. Every method has a quiet default.
pub trait Progress: Sync {
    /// A line for the log: the plan, the totals, what was left alone.
    fn note(&self, _line: &str) {}
    /// The run is about to generate `scenes` scenes (for a bar).
    fn planned(&self, _scenes: usize) {}
    /// Scene `id` starts.
    fn scene_started(&self, _id: &str) {}
    /// Scene `id` enters stage `stage` (pile, render, masks, ...).
    fn stage(&self, _id: &str, _stage: &str) {}
    /// Scene `id`'s render has done the share `done` (0 to 1) of its tracing; called from the
    /// render's threads, often (once per image row on the CPU, per tile on the GPU).
    fn rendered(&self, _id: &str, _done: f64) {}
    /// Scene `id` ended; `line` describes it when it succeeded.
    fn scene_finished(&self, _id: &str, _line: Option<&str>) {}
}

/// Reports nothing.
pub struct NoProgress;

impl Progress for NoProgress {}

/// Plain lines on stderr: one per stage and per finished scene (logs, batch jobs, Python),
/// and during a long render one a minute with its share done and the time left.
pub struct LogProgress {
    /// Least time between two lines about one render.
    every: std::time::Duration,
    /// Per scene in its render stage: when the render began and when a line was last printed.
    renders: std::sync::Mutex<std::collections::HashMap<String, LogThrottle>>,
}

impl Default for LogProgress {
    fn default() -> Self {
        LogProgress::every(std::time::Duration::from_secs(60))
    }
}

impl LogProgress {
    /// At most one line a render per `every` (the default: a minute).
    pub fn every(every: std::time::Duration) -> Self {
        LogProgress {
            every,
            renders: Default::default(),
        }
    }

    /// The line to print now that scene `id`'s render has done `done`, if one is due.
    fn render_line(&self, id: &str, done: f64, now: Instant) -> Option<String> {
        let mut renders = self.renders.lock().unwrap_or_else(|e| e.into_inner());
        let share = renders.get_mut(id)?.due(done, now)?;
        Some(format!("scene {id}: render {share}"))
    }
}

impl Progress for LogProgress {
    fn note(&self, line: &str) {
        eprintln!("{line}");
    }
    fn stage(&self, id: &str, stage: &str) {
        let mut renders = self.renders.lock().unwrap_or_else(|e| e.into_inner());
        if stage == RENDER_STAGE {
            let now = Instant::now();
            renders.insert(id.to_string(), LogThrottle::new(now, self.every));
        } else {
            renders.remove(id);
        }
        eprintln!("scene {id}: {stage}");
    }
    fn rendered(&self, id: &str, done: f64) {
        if let Some(line) = self.render_line(id, done, Instant::now()) {
            eprintln!("{line}");
        }
    }
    fn scene_finished(&self, id: &str, line: Option<&str>) {
        self.renders
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(id);
        if let Some(l) = line {
            eprintln!("{l}");
        }
    }
}

/// The name [`Progress::stage`] is given when a scene's render starts.
pub const RENDER_STAGE: &str = "render";

/// One scene's view of the run's [`Progress`].
struct ScenePart<'a> {
    id: &'a str,
    progress: &'a dyn Progress,
}

impl SceneProgress for ScenePart<'_> {
    fn stage(&self, name: &str) {
        self.progress.stage(self.id, name)
    }
    fn rendered(&self, done: f64) {
        self.progress.rendered(self.id, done)
    }
}

/// What a run did.
#[derive(Debug, Clone, Serialize)]
pub struct GenerateReport {
    /// The dataset folder.
    pub root: PathBuf,
    /// Scene ids generated by this run.
    pub generated: Vec<String>,
    /// Scene ids already complete on disk.
    pub skipped: Vec<String>,
    /// Scene ids another live process is generating.
    pub busy: Vec<String>,
    /// The per-gradation summary, once the dataset was finalized (every scene present).
    pub table: Option<Vec<Table2Row>>,
    /// Wall-clock seconds of the scene run (0 for `finalize_only`).
    pub seconds: f64,
}

/// Why a run stopped; the message is what the user sees (one line, naming file, key or value).
#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    /// The config could not be read or is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A gradation of the config could not be resolved.
    #[error(transparent)]
    Gradation(#[from] GradingError),
    /// The dataset folder or a scene failed.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// Anything else (library, pinned config), already worded.
    #[error("{0}")]
    Other(String),
}

/// The config of `source` with `overrides` applied and validated, and the folder its relative
/// paths resolve against.
pub fn resolve_config(
    source: &ConfigSource,
    overrides: &Overrides,
) -> Result<(Config, PathBuf), ConfigError> {
    let (mut c, base) = match source {
        ConfigSource::Default => (Config::default(), PathBuf::from(".")),
        ConfigSource::File(p) => (
            Config::load(p)?,
            p.parent().map(Path::to_path_buf).unwrap_or_default(),
        ),
        ConfigSource::Value { value, name, base } => {
            // A dict has no text to give a line of, so the error names the key path instead
            // (`render.spp: invalid type ...`), as a file's error names its line.
            let c: Config = ballast_core::de::with_path(value.clone()).map_err(|message| {
                ConfigError::Parse {
                    file: name.clone(),
                    message,
                }
            })?;
            // Checked before the overrides, as a file is, so that its errors name it.
            c.validate().map_err(|e| e.located(name, None))?;
            (c, base.clone())
        }
    };
    apply_overrides(&mut c, overrides);
    let o = overrides;
    // The config itself was checked when read, so what fails now an override set: named as
    // the option (`spp`: the CLI's --spp, Python's spp=).
    c.validate().map_err(|e| {
        let by = |key: &str| match key {
            "scenes_per_gradation" if o.scenes.is_some() => Some("scenes"),
            "render.resolution" if o.resolution.is_some() => Some("resolution"),
            "render.spp" if o.spp.is_some() => Some("spp"),
            "render.noise_threshold" if o.noise_threshold.is_some() => Some("noise_threshold"),
            _ => None,
        };
        match &e {
            ConfigError::Value { key, .. } => match by(key) {
                Some(option) => e.located(&format!("option {option}"), None),
                None => e,
            },
            _ => e,
        }
    })?;
    Ok((c, base))
}

/// Sets what the options (`--spp`, `--fi`, ...) override.
fn apply_overrides(c: &mut Config, o: &Overrides) {
    if let Some(n) = o.scenes {
        c.scenes_per_gradation = n;
    }
    if let Some(fis) = &o.fi {
        c.gradations = fis
            .iter()
            .map(|f| GradationSpec::Named(format!("fi{f}")))
            .collect();
    }
    if let Some(s) = o.seed {
        c.seed = s;
    }
    if let Some(r) = o.resolution {
        c.render.resolution = r;
    }
    if let Some(s) = o.spp {
        c.render.spp = s;
    }
    if let Some(t) = o.noise_threshold {
        c.render.noise_threshold = Some(t);
    }
    if let Some(d) = o.denoised {
        c.outputs.denoised = d;
    }
    if let Some(compact) = o.compact_meshes {
        c.outputs.meshes = if compact { "compact" } else { "world" }.into();
    }
}

/// A gradation that does not resolve, named where it was given: the `fi` override, or the
/// config's `gradations[i]` with its file and line.
fn gradation_error(request: &GenerateRequest, i: usize, e: GradingError) -> GenerateError {
    match gradations_at(request) {
        None => GenerateError::Other(format!("fi: {e}")),
        Some(at) => GenerateError::Other(format!("{at}: gradations[{i}]: {e}")),
    }
}

/// The config's name in messages: its file, or what stands for it.
fn config_name(request: &GenerateRequest) -> String {
    match &request.config {
        ConfigSource::Default => "config".to_string(),
        ConfigSource::Value { name, .. } => name.clone(),
        ConfigSource::File(p) => p.display().to_string(),
    }
}

/// Where the gradations were given: `None` for the `fi` override, else the config (its file
/// and the line of `gradations`).
fn gradations_at(request: &GenerateRequest) -> Option<String> {
    if request.overrides.fi.is_some() {
        return None;
    }
    let file = config_name(request);
    let line = match &request.config {
        ConfigSource::File(p) => std::fs::read_to_string(p)
            .ok()
            .and_then(|t| crate::config::line_of(&t, "gradations")),
        _ => None,
    };
    Some(match line {
        Some(n) => format!("{file}: line {n}"),
        None => file,
    })
}

/// Refuses two gradations of one name with different curves: Table 2 and the report group
/// scenes by gradation name, so the second's scenes would be counted under the first's FI
/// (two unnamed tables are both "custom"; two files may share a stem).
fn check_gradation_names(
    request: &GenerateRequest,
    gradations: &[Gradation],
) -> Result<(), GenerateError> {
    for (j, g) in gradations.iter().enumerate() {
        if let Some(i) = gradations[..j]
            .iter()
            .position(|h| h.name == g.name && h.points != g.points)
        {
            let at = gradations_at(request).unwrap_or_else(|| "fi".into());
            return Err(GenerateError::Other(format!(
                "{at}: gradations[{j}]: named '{}' as gradations[{i}] is, with another curve; \
                 Table 2 groups scenes by name, so give each its own (`name = \"...\"` in a \
                 table, or another file name)",
                g.name
            )));
        }
    }
    Ok(())
}

/// Writes the resolved config, or checks that a dataset already there was made with the
/// same one (resuming or sharding with another config would mix incompatible scenes). Of two
/// runs starting at once, one writes it and the other compares against that.
fn pin_config(layout: &DatasetLayout, c: &Config) -> Result<(), GenerateError> {
    let path = layout.root.join("config.toml");
    match ballast_core::files::pin(&path, c.to_toml().as_bytes()) {
        Ok(Pinned::Created) => Ok(()),
        Ok(Pinned::Existing(old)) => same_config(&path, &String::from_utf8_lossy(&old), c),
        Err(e) => Err(GenerateError::Other(format!("{}: {e}", path.display()))),
    }
}

/// The file pinning what `config.toml` names by path only: gradation files and a library
/// folder can change between two runs into one dataset while the config's text does not.
pub const INPUTS_FILE: &str = "inputs.json";

/// The contents `config.toml` refers to, as [`INPUTS_FILE`] records them.
#[derive(Debug, Serialize, serde::Deserialize, PartialEq)]
struct Inputs {
    /// Each of the config's gradations, resolved (a preset's table or a file's).
    gradations: Vec<Gradation>,
    /// The shape library: where from, how many shapes, a checksum of their meshes.
    library: LibraryPrint,
}

/// A shape library's fingerprint.
#[derive(Debug, Serialize, serde::Deserialize, PartialEq)]
struct LibraryPrint {
    source: String,
    shapes: usize,
    /// CRC-32 of every shape's name, mesh and hull, in order: meant to catch an edited or
    /// replaced library, not tampering.
    crc32: String,
}

fn library_print(source: &str, lib: &ballast_shapes::Library) -> LibraryPrint {
    let mut h = crc32fast::Hasher::new();
    for s in &lib.shapes {
        h.update(s.name.as_bytes());
        for m in [&s.mesh, &s.hull] {
            h.update(&(m.vertices.len() as u64).to_le_bytes());
            for v in &m.vertices {
                for x in v {
                    h.update(&x.to_le_bytes());
                }
            }
            for t in &m.triangles {
                for i in t {
                    h.update(&i.to_le_bytes());
                }
            }
        }
    }
    LibraryPrint {
        source: source.to_owned(),
        shapes: lib.shapes.len(),
        crc32: format!("{:08x}", h.finalize()),
    }
}

/// Writes [`INPUTS_FILE`], or checks that the gradations and library are the ones the dataset
/// there was made with. A dataset from before the file existed gets it now.
fn pin_inputs(
    layout: &DatasetLayout,
    c: &Config,
    gradations: &[Gradation],
    library: &ballast_shapes::Library,
) -> Result<(), GenerateError> {
    let path = layout.root.join(INPUTS_FILE);
    let inputs = Inputs {
        gradations: gradations.to_vec(),
        library: library_print(&c.library.source, library),
    };
    let mut text = serde_json::to_string_pretty(&inputs)
        .map_err(|e| GenerateError::Other(format!("{}: {e}", path.display())))?;
    text.push('\n');
    let old = match ballast_core::files::pin(&path, text.as_bytes()) {
        Ok(Pinned::Created) => return Ok(()),
        Ok(Pinned::Existing(old)) => old,
        Err(e) => return Err(GenerateError::Other(format!("{}: {e}", path.display()))),
    };
    // Compared as records, not bytes: another serde_json may print the same floats otherwise.
    let was = match serde_json::from_slice::<Inputs>(&old) {
        Ok(was) if was == inputs => return Ok(()),
        Ok(was) => was,
        Err(e) => {
            return Err(GenerateError::Other(format!(
                "{}: not an inputs record this tool wrote ({e}); use a new --out folder",
                path.display()
            )))
        }
    };
    let changed: Vec<String> = c
        .gradations
        .iter()
        .enumerate()
        .filter(|&(i, _)| was.gradations.get(i) != gradations.get(i))
        .map(|(i, g)| match g {
            GradationSpec::Named(n) if n.trim().to_ascii_lowercase().ends_with(".toml") => {
                format!("gradations[{i}]: the file '{n}' was edited")
            }
            GradationSpec::Named(n) => {
                format!("gradations[{i}]: this version's '{n}' is another gradation")
            }
            GradationSpec::Table(_) => format!("gradations[{i}]: the table resolves otherwise"),
        })
        .chain((was.library != inputs.library).then(|| {
            format!(
                "the library '{}': {} shapes, crc32 {} there, {} shapes, crc32 {} now ({})",
                c.library.source,
                was.library.shapes,
                was.library.crc32,
                inputs.library.shapes,
                inputs.library.crc32,
                if c.library.source == "builtin" {
                    "this version builds other shapes"
                } else {
                    "its folder was changed"
                }
            )
        }))
        .collect();
    Err(GenerateError::Other(format!(
        "{}: this dataset's scenes were made from other inputs than this run resolves ({}); \
         restore them, or use a new --out folder",
        path.display(),
        if changed.is_empty() {
            "their record differs".to_string()
        } else {
            changed.join("; ")
        }
    )))
}

/// Refuses `c` unless it is the config pinned at `path` (whose text is `old`).
fn same_config(path: &Path, old: &str, c: &Config) -> Result<(), GenerateError> {
    let text = c.to_toml();
    if old == text {
        return Ok(());
    }
    Err(GenerateError::Other(format!(
        "{}: this dataset was made with another config ({}); use a new --out folder or the same settings",
        path.display(),
        first_difference(old, &text)
    )))
}

/// The config a finalize-only run works with: the one the dataset was made with. A request
/// that names no config takes the pinned `config.toml`, and any options it gives must leave
/// it as it is; one that names a config must name that same config. Else the manifest would
/// record settings its images were not made with.
fn finalize_config(
    layout: &DatasetLayout,
    request: &GenerateRequest,
    asked: Config,
) -> Result<Config, GenerateError> {
    let path = layout.root.join("config.toml");
    let old = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(GenerateError::Other(format!(
                "{}: not a dataset folder (it has no config.toml); finalize collects the scenes that generate wrote there",
                layout.root.display()
            )))
        }
        Err(e) => return Err(GenerateError::Other(format!("{}: {e}", path.display()))),
    };
    if matches!(request.config, ConfigSource::Default) {
        let mut pinned = Config::parse(&old, &path.display().to_string())?;
        // Options with no config change the pinned config, not the defaults: a refusal then
        // names the option's own key (`render.spp there: 64, asked: 4`), not the first key
        // where the dataset's config and the defaults differ.
        let before = pinned.to_toml();
        apply_overrides(&mut pinned, &request.overrides);
        same_config(&path, &before, &pinned)?;
        return Ok(pinned);
    }
    same_config(&path, &old, &asked)?;
    Ok(asked)
}

/// Where the config on disk (`old`) and the one asked for (`new`), both as
/// [`Config::to_toml`] writes them, first differ: the first key (in sorted order) whose
/// value differs, or that only one of them sets.
fn first_difference(old: &str, new: &str) -> String {
    if toml::from_str::<Config>(old).is_err() {
        return "the file there is not a config this tool wrote".into();
    }
    match (old.parse::<toml::Table>(), new.parse::<toml::Table>()) {
        (Ok(a), Ok(b)) => {
            table_difference("", &a, &b).unwrap_or_else(|| "they differ in layout only".into())
        }
        _ => "the file there is not a config this tool wrote".into(),
    }
}

fn table_difference(at: &str, a: &toml::Table, b: &toml::Table) -> Option<String> {
    let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
    keys.into_iter().find_map(|k| {
        let key = if at.is_empty() {
            k.clone()
        } else {
            format!("{at}.{k}")
        };
        let show = |v: Option<&toml::Value>| v.map_or("not set".to_string(), |v| format!("`{v}`"));
        match (a.get(k), b.get(k)) {
            (Some(toml::Value::Table(x)), Some(toml::Value::Table(y))) => {
                table_difference(&key, x, y)
            }
            (x, y) if x == y => None,
            (x, y) => Some(format!("`{key}` there: {}, asked: {}", show(x), show(y))),
        }
    })
}

/// What the manifest records about the run besides the scenes.
fn manifest_extra(c: &Config) -> serde_json::Value {
    serde_json::json!({
        "tool": { "name": "ballast-synth", "version": env!("CARGO_PKG_VERSION") },
        "seed": c.seed,
        "config": c,
    })
}

/// Finalizes the dataset (manifest, COCO files) and writes its `report.html`, the page a
/// user opens first (thumbnails, overlays, PSD curves, Table 2), as `ballast-synth report`
/// does.
fn finish(
    layout: &DatasetLayout,
    ids: &[String],
    c: &Config,
) -> Result<Vec<Table2Row>, GenerateError> {
    layout.remove_stale_temps();
    let table = finalize(layout, ids, manifest_extra(c))?;
    let page = layout.root.join("report.html");
    // Every report error names its file already.
    ballast_report::write_report(&layout.root, &page)
        .map_err(|e| GenerateError::Other(e.to_string()))?;
    Ok(table)
}

/// The line logged for a finished scene.
fn scene_line(id: &str, s: &SceneSummary, seconds: f64) -> String {
    format!(
        "scene {id}: {} particles, {} masks over {} images, FI {:.1} (P4.75 + P0.075; target {:.1}), 3/8 in. FI {:.1} (P9.5 + P0.075; target {:.1}), {:.1} s",
        s.particles,
        s.instances_2d,
        s.images,
        s.realised_fi,
        s.target_fi,
        s.realised_fi_9_5,
        s.target_fi_9_5,
        seconds
    )
}

/// Runs `request`: generates the scenes its shard owns that are not complete yet and, when
/// every scene of the plan is there, finalizes the dataset. A failing scene stops the run with
/// its error; completed scenes stay intact and a re-run resumes.
pub fn generate(
    request: &GenerateRequest,
    progress: &dyn Progress,
) -> Result<GenerateReport, GenerateError> {
    let (config, base) = resolve_config(&request.config, &request.overrides)?;
    if request.out.as_os_str().is_empty() {
        return Err(GenerateError::Other(
            "the output folder is an empty path; name one (--out DIR, out=...)".into(),
        ));
    }
    if request.out.is_file() {
        return Err(GenerateError::Other(format!(
            "{}: a file, not a folder; name the dataset's folder (--out DIR, out=...)",
            request.out.display()
        )));
    }
    let layout = DatasetLayout::new(&request.out);
    let ids = config.scene_ids();
    let mut report = GenerateReport {
        root: request.out.clone(),
        generated: Vec::new(),
        skipped: Vec::new(),
        busy: Vec::new(),
        table: None,
        seconds: 0.0,
    };
    if request.finalize_only {
        let config = finalize_config(&layout, request, config)?;
        report.table = Some(finish(&layout, &config.scene_ids(), &config)?);
        return Ok(report);
    }
    let shard = request.shard;
    let gradations: Vec<Gradation> = config
        .gradations
        .iter()
        .enumerate()
        .map(|(i, g)| g.resolve(&base).map_err(|e| gradation_error(request, i, e)))
        .collect::<Result<_, _>>()?;
    check_gradation_names(request, &gradations)?;
    // What a scene's pile would refuse is refused now: found at the first scene, it left a
    // folder pinned to the bad settings, which refused the corrected config.
    for (i, g) in gradations.iter().enumerate() {
        crate::scene::check_pile(&config, g).map_err(|e| match e {
            ballast_pile::PileError::Grading(e) => gradation_error(request, i, e),
            ballast_pile::PileError::InvalidConfig {
                field,
                value,
                reason,
            } => {
                // The pile's names for the settings this config sets.
                let key = match field {
                    "shake.count" => "shakes",
                    "container.width" | "container.depth" => "container_m",
                    "fines.porosity" => "fines_porosity",
                    "fines.displacement_rms" => "fines_displacement_rms_m",
                    "fines.displacement_modes" => "fines_displacement_modes",
                    "fines.displacement_max_wave" => "fines_displacement_max_wave",
                    "density" => "density_kg_m3",
                    other => other,
                };
                GenerateError::Other(format!(
                    "{}: `pile.{key}` = {value}: {reason}",
                    config_name(request)
                ))
            }
            other => GenerateError::Other(format!("{}: pile: {other}", config_name(request))),
        })?;
    }
    // Nothing is written into a folder that turns out to be another dataset's (or no
    // dataset's) before the pins are checked.
    std::fs::create_dir_all(&layout.root)
        .map_err(|e| GenerateError::Other(format!("{}: {e}", layout.root.display())))?;
    pin_config(&layout, &config)?;
    let t0 = Instant::now();
    let library = crate::saved::library_for(&config, &base).map_err(GenerateError::Other)?;
    pin_inputs(&layout, &config, &gradations, &library)?;
    layout.prepare()?;
    let owned = (0..ids.len() as u64).filter(|&i| shard.owns(i)).count();
    progress.note(&format!(
        "generating {owned} of {} scenes (shard {shard}) into {} with {} shapes",
        ids.len(),
        request.out.display(),
        library.len()
    ));
    if let Some(why) = config.render.noise_threshold.and_then(|threshold| {
        ballast_render::Adaptive {
            threshold,
            min_spp: config.render.adaptive_min_spp(),
        }
        .inert_at(config.render.spp)
    }) {
        progress.note(&format!("warning: render.noise_threshold: {why}"));
    }
    if config.render.camera == ballast_render::camera::CameraKind::Orthographic
        && config.photo.defocus_f_number.is_some()
    {
        progress.note(
            "warning: photo.defocus_f_number does nothing through an orthographic camera \
             (render.camera): it has no lens to focus",
        );
    }
    // A warning, not a refusal: frames of bare floor can be wanted (negatives), and a
    // dataset pinned with such a path must still resume and finalize.
    if let Some(Err(e)) = config
        .render
        .trajectory
        .as_ref()
        .map(|t| t.check_over(config.container_m()))
    {
        progress.note(&format!(
            "warning: `render.trajectory.{}` = {}: {}; such frames get no annotation",
            e.field, e.value, e.reason
        ));
    }
    if let (None, Some(n)) = (config.render.noise_threshold, config.render.min_spp) {
        progress.note(&format!(
            "warning: render.min_spp = {n} does nothing without render.noise_threshold: every \
             pixel takes render.spp"
        ));
    }
    progress.planned(owned);
    let spg = config.scenes_per_gradation as u64;
    let run = run_scenes(&layout, &ids, shard, request.workers, |index, id, dir| {
        let ts = Instant::now();
        progress.scene_started(id);
        let part = ScenePart { id, progress };
        let g = &gradations[(index / spg) as usize];
        let result = generate_scene(&config, &library, g, index, id, dir, &part);
        let line = result
            .as_ref()
            .ok()
            .map(|s| scene_line(id, s, ts.elapsed().as_secs_f64()));
        progress.scene_finished(id, line.as_deref());
        result.map(|_| ())
    })?;
    report.seconds = t0.elapsed().as_secs_f64();
    for (id, outcome) in run.scenes {
        match outcome {
            SceneOutcome::Generated => report.generated.push(id),
            SceneOutcome::Skipped => report.skipped.push(id),
            SceneOutcome::Busy => report.busy.push(id),
            SceneOutcome::NotStarted => {}
        }
    }
    progress.note(&format!(
        "{} scenes generated, {} already complete, in {:.1} s",
        report.generated.len(),
        report.skipped.len(),
        report.seconds
    ));
    if !report.busy.is_empty() {
        progress.note(&format!(
            "{} scenes left alone: another live process is generating them ({})",
            report.busy.len(),
            report.busy.join(", ")
        ));
    }
    if ids.iter().all(|id| layout.is_complete(id)) {
        report.table = Some(finish(&layout, &ids, &config)?);
    } else if report.busy.is_empty() {
        progress.note(
            "other shards' scenes are still missing; run `generate --finalize` when all are done",
        );
    }
    Ok(report)
}

/// Most worker threads: past a few per core they only contend, and thousands exhaust the
/// machine before any work is done.
pub const MAX_THREADS: usize = 1024;

/// Refuses a worker count above [`MAX_THREADS`]: the bound `generate`, `render` and `pile` share.
pub fn check_threads(threads: usize) -> Result<(), GenerateError> {
    if threads > MAX_THREADS {
        return Err(GenerateError::Other(format!(
            "threads {threads}: at most {MAX_THREADS} (this machine has {})",
            std::thread::available_parallelism().map_or(1, |n| n.get())
        )));
    }
    Ok(())
}

/// Refuses a worker count `generate`, Python's `generate` and `pile` cannot run: zero (they
/// take "left out" for all cores; only `render` reads 0 that way) or above [`MAX_THREADS`].
pub fn check_worker_threads(threads: usize) -> Result<(), GenerateError> {
    if threads == 0 {
        return Err(GenerateError::Other(
            "threads 0: need at least one thread (leave it out for all cores)".into(),
        ));
    }
    check_threads(threads)
}

/// Sizes the global rayon pool (the work inside scenes) once per process; output does not
/// depend on it. Fails when the pool was already started with another size.
pub fn set_threads(threads: usize) -> Result<(), GenerateError> {
    check_worker_threads(threads)?;
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .map_err(|e| GenerateError::Other(format!("setting the thread count: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_log_gets_a_line_a_minute_about_a_long_render_and_none_about_a_short_one() {
        use std::time::Duration;
        let log = LogProgress::default();
        // Not in its render stage: nothing.
        assert_eq!(log.render_line("s1", 0.5, Instant::now()), None);
        log.stage("s1", RENDER_STAGE);
        let t0 = log.renders.lock().unwrap()["s1"].began;
        let at = |s: u64| t0 + Duration::from_secs(s);
        assert_eq!(log.render_line("s1", 0.2, at(30)), None);
        assert_eq!(
            log.render_line("s1", 0.25, at(60)).as_deref(),
            Some("scene s1: render 25%, about 3 min left")
        );
        assert_eq!(log.render_line("s1", 0.3, at(100)), None);
        assert_eq!(
            log.render_line("s1", 0.5, at(120)).as_deref(),
            Some("scene s1: render 50%, about 2 min left")
        );
        // The end is the next stage's line, not a "100%".
        assert_eq!(log.render_line("s1", 1.0, at(400)), None);
        // Another scene is timed from its own start; a later stage ends the lines.
        log.stage("s2", RENDER_STAGE);
        assert_eq!(log.render_line("s2", 0.9, at(30)), None);
        assert!(log.render_line("s2", 0.9, at(200)).is_some());
        log.stage("s1", "masks");
        assert_eq!(log.render_line("s1", 0.5, at(1000)), None);
        log.scene_finished("s2", None);
        assert!(log.renders.lock().unwrap().is_empty());
    }

    #[test]
    fn a_config_difference_names_the_key_and_both_values() {
        let old = Config::default();
        let mut new = old.clone();
        new.render.spp += 1;
        assert_eq!(
            first_difference(&old.to_toml(), &new.to_toml()),
            format!(
                "`render.spp` there: `{}`, asked: `{}`",
                old.render.spp, new.render.spp
            )
        );
        // A key only one side writes (it was once a blank line against the key).
        let mut new = old.clone();
        new.render.noise_threshold = Some(0.1);
        assert_eq!(
            first_difference(&old.to_toml(), &new.to_toml()),
            "`render.noise_threshold` there: not set, asked: `0.1`"
        );
    }

    fn dict_error(value: serde_json::Value) -> String {
        let source = ConfigSource::Value {
            value,
            name: "config dict".into(),
            base: PathBuf::from("."),
        };
        match resolve_config(&source, &Overrides::default()) {
            Ok(_) => panic!("the dict was accepted"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn a_config_dict_error_names_the_key_path() {
        let e = dict_error(serde_json::json!({"render": {"spp": "many"}}));
        assert!(
            e.starts_with("config dict: render.spp: invalid type"),
            "{e}"
        );
        let e = dict_error(serde_json::json!({"annotate": {"oblique_views": [1]}}));
        assert!(
            e.starts_with("config dict: annotate.oblique_views: "),
            "{e}"
        );
        let e = dict_error(serde_json::json!({"render": {"colour": 1}}));
        assert!(
            e.contains("render.colour") && e.contains("unknown field"),
            "{e}"
        );
        let e = dict_error(serde_json::json!({"render": [96, 2]}));
        assert!(
            e.starts_with("config dict: render: invalid type: sequence, expected a table"),
            "{e}"
        );
        let e = dict_error(serde_json::json!({"render": {"spp": 0}}));
        assert!(e.starts_with("config dict: `render.spp` = 0: "), "{e}");
        // The top level has no path to give, and no "." is printed for it.
        let e = dict_error(serde_json::json!("fi7"));
        assert!(e.starts_with("config dict: invalid type"), "{e}");
    }
}
