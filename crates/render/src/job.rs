//! One render job as `ballast-synth render` runs it: read a scene file, render every view under
//! every lighting, write the images, passes, cameras and a `render.json` of timings.
//!
//! The scene file is the JSON serialisation of [`RenderScene`] (see [`crate::scene`]); once the
//! pile stage's `scene.json` exists it will be converted to a `RenderScene` by that stage.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::camera::{ring_views, Camera, TopView, Trajectory, ViewRole};
use crate::integrator::PathSettings;
use crate::light::{LightSetup, LightingSpec};
use crate::photo::Photo;
use crate::render::{
    no_progress, render_setups_with, Adaptive, PreparedScene, Progress, RenderSettings, RenderStats,
};
use crate::scene::RenderScene;
use crate::{RenderError, Result};

/// Which views to render.
#[derive(Debug, Clone, PartialEq)]
pub enum Views {
    /// One top-down view (a generated scene's own, see `ballast-synth render`).
    Top(TopView),
    /// `n` oblique pinhole views (for point clouds), file suffix `_view<k>` (k from 1).
    Ring(u32),
    /// The frames of a camera path taken by the top view `top`, file suffix `_frame<kkk>`.
    Trajectory {
        /// The camera carried along the path.
        top: TopView,
        /// The path.
        path: Trajectory,
    },
}

/// Most oblique views of a ring: one a degree, far more than a fused point cloud needs.
pub const MAX_RING_VIEWS: u32 = 360;

impl Views {
    /// Parses `topdown`, `ortho` or `ring:N`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "topdown" => Ok(Views::Top(TopView::pinhole())),
            "ortho" | "orthographic" => Ok(Views::Top(TopView::orthographic())),
            _ => match s.strip_prefix("ring:").and_then(|n| n.parse::<u32>().ok()) {
                Some(n) if (1..=MAX_RING_VIEWS).contains(&n) => Ok(Views::Ring(n)),
                _ => Err(RenderError::InvalidSetting(format!(
                    "camera '{s}': expected topdown, ortho or ring:N (1 <= N <= {MAX_RING_VIEWS})"
                ))),
            },
        }
    }

    /// The cameras of these views for `scene` at `px` x `px` pixels, each with its role (which
    /// gives its seed and file suffix).
    pub fn cameras(&self, scene: &RenderScene, px: u32) -> Vec<(ViewRole, Camera)> {
        let c = &scene.container;
        match self {
            Views::Top(top) => vec![(ViewRole::Top, top.camera(c, px, px))],
            Views::Ring(n) => (0..)
                .map(ViewRole::Ring)
                .zip(ring_views(c, *n, px))
                .collect(),
            Views::Trajectory { top, path } => (0..)
                .map(ViewRole::Frame)
                .zip(path.cameras(&top.camera(c, px, px), c))
                .collect(),
        }
    }
}

/// Everything a job needs.
#[derive(Debug, Clone)]
pub struct RenderJob {
    /// The scene file (JSON [`RenderScene`]).
    pub scene: PathBuf,
    /// Output folder.
    pub out: PathBuf,
    /// Image size (square), pixels.
    pub resolution: u32,
    /// Samples per pixel.
    pub spp: u32,
    /// Lightings.
    pub lightings: Vec<LightingSpec>,
    /// Views.
    pub views: Views,
    /// Sampler seed.
    pub seed: u64,
    /// Threads (0 = all cores).
    pub threads: usize,
    /// Also write linear EXR images.
    pub linear_exr: bool,
    /// Exposure shift, stops.
    pub exposure_ev: f32,
    /// Path-length controls.
    pub path: PathSettings,
    /// Adaptive sampling (`spp` is then the most a pixel takes); `None` = fixed `spp`.
    pub adaptive: Option<Adaptive>,
    /// Texture folders replacing the scene's looks (see [`apply_texture_folders`]).
    pub textures: TextureFolders,
    /// Also write a denoised copy of each image, `rgb_<lighting>_denoised<suffix>.png`
    /// ([`crate::denoise`], its default settings); the raw images keep their bytes.
    pub denoised: bool,
    /// Photographic options of each lighting's image, in `lightings` order (a generated
    /// scene's own, recorded in its recipe); missing ones are plain renders. `exposure_ev`
    /// shifts every image's on top.
    pub photos: Vec<Photo>,
}

/// User texture folders (PNG / JPEG, as the paper's 25 ballast + 38 fines library).
#[derive(Debug, Clone, Default)]
pub struct TextureFolders {
    /// Images for the rocks' coarse texture.
    pub rock: Option<PathBuf>,
    /// Images for the fines surface and for the fines mixed onto rocks.
    pub fines: Option<PathBuf>,
    /// Tile size of the triplanar mapping, metres.
    pub tile_m: f32,
}

/// Replaces looks by images from the folders: material k of the rocks gets rock image
/// k mod n (files sorted by name, so the assignment is stable), the fines / floor material gets a
/// fines image, and the fines mixed onto rock k gets fines image k mod n.
pub fn apply_texture_folders(scene: &mut RenderScene, t: &TextureFolders) -> Result<()> {
    use crate::material::{texture_file::list_texture_folder, Look};
    let rock = t.rock.as_deref().map(list_texture_folder).transpose()?;
    let fines = t.fines.as_deref().map(list_texture_folder).transpose()?;
    if (t.tile_m.is_nan() || t.tile_m <= 0.0) && (rock.is_some() || fines.is_some()) {
        return Err(RenderError::InvalidSetting(format!(
            "texture tile {} m must be > 0",
            t.tile_m
        )));
    }
    let ground: Vec<u32> = std::iter::once(scene.floor_material)
        .chain(scene.fines.as_ref().map(|f| f.material))
        .collect();
    for (k, m) in scene.materials.iter_mut().enumerate() {
        let img = |list: &Vec<PathBuf>| Look::Image {
            path: list[k % list.len()].clone(),
            tile_m: t.tile_m,
        };
        if ground.contains(&(k as u32)) {
            if let Some(f) = &fines {
                m.coarse = img(f);
            }
        } else {
            if let Some(r) = &rock {
                m.coarse = img(r);
            }
            if let Some(f) = &fines {
                m.fine = img(f);
            }
        }
    }
    Ok(())
}

/// What a job reports (also written as `render.json`).
#[derive(Debug, Clone, Serialize)]
pub struct JobReport {
    /// Seconds to read the scene and build the BVH.
    pub build_seconds: f64,
    /// Per view: counters.
    pub views: Vec<RenderStats>,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Rays per second over all views (RGB images).
    pub rays_per_second: f64,
    /// Files of the kinds a render writes (`rgb_*`, `instance*`, `depth*`, `normal*`,
    /// `camera*`) that were in the folder and that this render did not write again: other
    /// lightings or views of an earlier render, which may not match the passes now beside them
    /// (another resolution, camera or scene). Not in `render.json`.
    #[serde(skip)]
    pub left_from_earlier: Vec<PathBuf>,
}

/// The files in `dir` named as a render names its outputs (see
/// [`JobReport::left_from_earlier`]); none if `dir` cannot be read: this only feeds a warning.
fn render_outputs_in(dir: &Path) -> Vec<PathBuf> {
    const STEMS: [&str; 5] = ["rgb_", "instance", "depth", "normal", "camera"];
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut found: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            STEMS.iter().any(|s| name.starts_with(s))
                && [".png", ".exr", ".json"].iter().any(|x| name.ends_with(x))
                && p.is_file()
        })
        .collect();
    found.sort();
    found
}

/// Removes what an earlier render into `dir` left of an image just written that this one did
/// not write again: its linear EXR, its denoised copy or that copy's EXR. Left there, they would
/// pass for versions of the new image (a re-render without `--denoised` kept the old copies).
fn remove_stale_variants(
    dir: &Path,
    out: &crate::render::RenderOutput,
    suffix: &str,
    written: &[PathBuf],
) -> Result<()> {
    for (name, _) in &out.images {
        for variant in [
            format!("rgb_{name}{suffix}.exr"),
            format!("rgb_{name}_denoised{suffix}.png"),
            format!("rgb_{name}_denoised{suffix}.exr"),
        ] {
            let p = dir.join(variant);
            if written.contains(&p) {
                continue;
            }
            match std::fs::remove_file(&p) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(RenderError::Write {
                        path: p,
                        reason: format!("an earlier render's file, not rewritten: {e}"),
                    })
                }
                _ => {}
            }
        }
    }
    Ok(())
}

/// Reads a [`RenderScene`] JSON file.
pub fn read_scene(path: &Path) -> Result<RenderScene> {
    let text = std::fs::read_to_string(path).map_err(|e| RenderError::SceneRead {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    serde_json::from_str(&text).map_err(|e| RenderError::SceneRead {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })
}

/// Runs the job on the scene file `job.scene`.
pub fn run_job(job: &RenderJob) -> Result<JobReport> {
    let t0 = Instant::now();
    let scene = read_scene(&job.scene)?;
    run_job_on(job, scene, t0)
}

/// Runs the job on `scene`, already read (e.g. rebuilt from a generated scene folder);
/// `job.scene` names it in errors. `t0` is when reading began (for `build_seconds`).
pub fn run_job_on(job: &RenderJob, scene: RenderScene, t0: Instant) -> Result<JobReport> {
    run_job_with(job, scene, t0, &no_progress)
}

/// As [`run_job_on`], telling `progress` the share of the whole job's tracing done, over all
/// its views (each weighed by its pixels).
pub fn run_job_with(
    job: &RenderJob,
    mut scene: RenderScene,
    t0: Instant,
    progress: Progress<'_>,
) -> Result<JobReport> {
    if job.resolution == 0 || job.resolution > 16384 {
        return Err(RenderError::InvalidSetting(format!(
            "resolution {} must be in 1..=16384",
            job.resolution
        )));
    }
    apply_texture_folders(&mut scene, &job.textures)?;
    let prepared = PreparedScene::build(&scene).map_err(|e| match e {
        RenderError::InvalidScene(s) => RenderError::SceneRead {
            path: job.scene.clone(),
            reason: s,
        },
        e => e,
    })?;
    let lights = LightSetup::build_all(&job.lightings)?;
    let build_seconds = t0.elapsed().as_secs_f64();
    let settings = RenderSettings {
        spp: job.spp,
        seed: job.seed,
        path: job.path,
        threads: job.threads,
        adaptive: job.adaptive,
        guides: job.denoised,
    };
    let cams = job.views.cameras(&scene, job.resolution);
    let mut files = Vec::new();
    let mut views = Vec::new();
    // Every view takes the same samples and lightings, so its pixels are its share.
    let pixels = |c: &Camera| c.width as f64 * c.height as f64;
    let total: f64 = cams.iter().map(|(_, c)| pixels(c)).sum();
    let mut before = 0.0;
    for (role, cam) in &cams {
        let s = RenderSettings {
            seed: role.seed(settings.seed),
            ..settings.clone()
        };
        let share = pixels(cam) / total;
        let mut out = render_setups_with(&prepared, cam, &lights, &s, &|f| {
            progress(before + f * share)
        })?;
        before += share;
        let photos: Vec<Photo> = (0..out.images.len())
            .map(|i| {
                let mut p = job
                    .photos
                    .get(i)
                    .cloned()
                    .unwrap_or_default()
                    .for_view(*role);
                p.exposure_ev += job.exposure_ev;
                p
            })
            .collect();
        let suffix = role.suffix();
        files.extend(crate::output::write_all_photo(
            &out,
            cam,
            &job.out,
            &suffix,
            job.linear_exr,
            &photos,
        )?);
        if job.denoised {
            files.extend(crate::output::write_denoised(
                &mut out,
                cam,
                &job.out,
                &suffix,
                job.linear_exr,
                &photos,
            )?);
        }
        remove_stale_variants(&job.out, &out, &suffix, &files)?;
        views.push(out.stats);
    }
    let rays: u64 = views.iter().map(|v| v.rays).sum();
    let secs: f64 = views.iter().map(|v| v.seconds).sum();
    let rewritten: std::collections::BTreeSet<_> =
        files.iter().filter_map(|f| f.file_name()).collect();
    let left_from_earlier = render_outputs_in(&job.out)
        .into_iter()
        .filter(|p| p.file_name().is_some_and(|n| !rewritten.contains(n)))
        .collect();
    let mut report = JobReport {
        build_seconds,
        views,
        files,
        rays_per_second: rays as f64 / secs.max(1e-9),
        left_from_earlier,
    };
    let p = job.out.join("render.json");
    report.files.push(p.clone());
    let text = serde_json::to_string_pretty(&report).map_err(|e| RenderError::Write {
        path: p.clone(),
        reason: e.to_string(),
    })?;
    std::fs::write(&p, text).map_err(|e| RenderError::Write {
        path: p.clone(),
        reason: e.to_string(),
    })?;
    Ok(report)
}
