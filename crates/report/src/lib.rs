//! `ballast-report`: one self-contained HTML page about a generated dataset folder — the
//! Table-2 summary per fouling index, target vs realised PSD per gradation, morphology
//! histograms and thumbnails with mask overlays. The figures are PNG files written beside the
//! page (`<page stem>_files/`) and also embedded in it as base64, so the HTML alone is
//! complete and can be mailed or archived.
//!
//! # What is read (the contract with the generator)
//!
//! Paths are relative to the dataset folder (DESIGN.md "Outputs").
//!
//! - `dataset.json` — **required**, a JSON object. Optional fields: `tool_version` (string),
//!   `seed` (integer), `scenes` (array of objects with a string `id`, e.g. the generator's
//!   scene summaries: the scene order; without it, the folders under `scenes/` in name order).
//! - `scenes/<id>/scene.json` — **required** for every scene, a JSON object. Each value is
//!   looked up in the generator's `summary` object first, then under the flat name:
//!   - `summary.target_fi_9_5` | `fi` (number, **required**): target fouling index in the
//!     paper's 3/8 in. naming; Table 2 groups by it;
//!   - `summary.gradation` | `gradation` (string, **required**): PSD plots group by it;
//!   - `summary.realised_fi_9_5` | `fi_realised` (number, optional): shown with the target;
//!   - `summary.points_3d` | `points_3d` (integer, optional): points of the fused cloud;
//!   - `summary.instances_3d` | `instances_3d` | `summary.particles` (integer, optional): 3D
//!     instances (older scenes have only the coarse particles placed), else the length of the
//!     `particles` array if present;
//!   - `summary.images`, `summary.instances_2d` (integers, optional): the scene's top-view
//!     images and their annotations, as `dataset.json`'s Table 2 counts them; without them,
//!     counted from the COCO file.
//! - `scenes/<id>/psd.csv` — optional; a header with columns `size_mm` (or `sieve_mm`),
//!   `target_passing_percent` (or `target_passing_pct`) and `realised_passing_percent` (or
//!   `realised_passing_pct`), other columns ignored; one row per sieve (mm, percent passing).
//! - `scenes/<id>/morphology.csv` — optional; a header naming the columns, one row per
//!   particle; every column except `particle_id` and `shape` (ids) whose values all parse as
//!   numbers gets a histogram over all scenes (e.g. `size_mm`, `fer`, `sphericity`), of the
//!   rows whose `size_mm` (if there is one) is over 3/8 in., as the paper's statistics are.
//! - `scenes/<id>/rgb_*.png` — optional; the first in name order is the thumbnail, and their
//!   count is the scene's image count when neither COCO file nor `summary.images` exists.
//!   Denoised copies (`rgb_<lighting>_denoised[_frame<kkk>].png`, `outputs.denoised`) are not
//!   images of their own: the thumbnail's copy, if present, is shown beside it at full scale.
//! - `scenes/<id>/instance.png` — optional; 16-bit (or 8-bit) visible particle id per pixel,
//!   0 = none, same size as the RGB: instance outlines are drawn over the thumbnail.
//! - `coco/annotations.json` — optional COCO file whose images carry `scene` (the scene id,
//!   string); images and 2D instances per scene are counted from it when the summary lacks
//!   them, leaving out camera-path frames (images with a `frame` field), which Table 2 does
//!   not count.
//!
//! Missing required items are errors naming the file and field; malformed optional files are
//! errors too (a silently missing plot would hide a generator bug); absent optional files
//! just leave their section out.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use ballast_core::plot::{histogram, line_chart, LineChart, Series};
use serde_json::Value;

/// Errors while reading a dataset or writing its report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file could not be read or written.
    #[error("{path}: {err}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error (in the message, not the chain, so it prints once).
        err: std::io::Error,
    },
    /// A file's content is malformed or lacks a required field.
    #[error("{path}: {msg}")]
    Invalid {
        /// The file.
        path: String,
        /// What is wrong (names the field / line).
        msg: String,
    },
    /// Drawing a figure failed.
    #[error(transparent)]
    Plot(#[from] ballast_core::plot::PlotError),
    /// The COCO file could not be read (the message names it).
    #[error(transparent)]
    Coco(#[from] ballast_coco::CocoError),
}

fn invalid(path: &Path, msg: impl Into<String>) -> ReportError {
    ReportError::Invalid {
        path: path.display().to_string(),
        msg: msg.into(),
    }
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.display().to_string(),
        err: source,
    }
}

/// One scene as the report sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneInfo {
    /// Scene id (folder name).
    pub id: String,
    /// Target fouling index.
    pub fi: f64,
    /// Realised fouling index, if recorded.
    pub fi_realised: Option<f64>,
    /// Gradation name.
    pub gradation: String,
    /// Points in the fused cloud, if recorded.
    pub points_3d: Option<u64>,
    /// 3D particle instances.
    pub instances_3d: Option<u64>,
    /// Images of the scene (COCO images with this scene, else rgb_*.png files).
    pub images: u64,
    /// 2D instances (COCO annotations on this scene's images), if a COCO file exists.
    pub instances_2d: Option<u64>,
    /// PSD rows: (sieve mm, target % passing, realised % passing).
    pub psd: Vec<(f64, f64, f64)>,
    /// Morphology columns: name -> values, of the particles over 3/8 in. when the file has a
    /// `size_mm` column ([`MORPHOLOGY_MIN_SIZE_MM`]).
    pub morphology: BTreeMap<String, Vec<f64>>,
    /// The thumbnail source, if any.
    pub rgb: Option<PathBuf>,
    /// The thumbnail source's denoised copy, if the scene has one.
    pub rgb_denoised: Option<PathBuf>,
    /// The instance-id map, if any.
    pub instance: Option<PathBuf>,
}

/// One row of the paper's Table 2.
#[derive(Debug, Clone, PartialEq)]
pub struct Table2Row {
    /// Target fouling index.
    pub fi: f64,
    /// Scenes with this FI.
    pub scenes: usize,
    /// Images.
    pub images: u64,
    /// 2D instances (None without a COCO file).
    pub instances_2d: Option<u64>,
    /// Mean 3D points per scene over scenes that record it.
    pub mean_points_3d: Option<f64>,
    /// 3D instances summed over scenes that record them.
    pub instances_3d: Option<u64>,
}

/// A dataset folder, read.
#[derive(Debug, Clone)]
pub struct DatasetInfo {
    /// The folder.
    pub root: PathBuf,
    /// `tool_version` from dataset.json.
    pub tool_version: Option<String>,
    /// `seed` from dataset.json.
    pub seed: Option<u64>,
    /// Scenes in order.
    pub scenes: Vec<SceneInfo>,
}

fn read_json(path: &Path) -> Result<Value, ReportError> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    serde_json::from_str(&text).map_err(|e| invalid(path, e.to_string()))
}

/// A CSV file's rows, each with its line number in the file.
type CsvRows = Vec<(usize, Vec<String>)>;

/// A CSV file's header and rows, each row with its line number in the file (blank lines are
/// skipped, so errors must name the line from here).
fn read_csv(path: &Path) -> Result<(Vec<String>, CsvRows), ReportError> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let header: Vec<String> = lines
        .next()
        .ok_or_else(|| invalid(path, "empty file (a header line is required)"))?
        .1
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    let rows = lines
        .map(|(i, l)| (i + 1, l.split(',').map(|s| s.trim().to_string()).collect()))
        .collect();
    Ok((header, rows))
}

/// Reads a dataset folder (see the crate docs for the fields used).
pub fn read_dataset(root: &Path) -> Result<DatasetInfo, ReportError> {
    let manifest_path = root.join("dataset.json");
    if !manifest_path.exists() {
        return Err(invalid(
            &manifest_path,
            "missing: not a ballast dataset folder (dataset.json is required)",
        ));
    }
    let manifest = read_json(&manifest_path)?;
    let Value::Object(manifest) = manifest else {
        return Err(invalid(&manifest_path, "expected a JSON object"));
    };
    let scenes_dir = root.join("scenes");
    let ids: Vec<String> = match manifest.get("scenes") {
        Some(Value::Array(a)) => a
            .iter()
            .enumerate()
            .map(|(i, s)| {
                s.get("id")
                    .and_then(|v| v.as_str())
                    .map(String::from)
                    .ok_or_else(|| {
                        invalid(
                            &manifest_path,
                            format!("scenes[{i}].id: missing or not a string"),
                        )
                    })
            })
            .collect::<Result<_, _>>()?,
        _ => {
            let rd = std::fs::read_dir(&scenes_dir).map_err(io(&scenes_dir))?;
            let mut v: Vec<String> = rd
                .filter_map(|e| e.ok())
                .filter(|e| e.path().is_dir())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect();
            v.sort();
            v
        }
    };
    if ids.is_empty() {
        return Err(invalid(&scenes_dir, "no scenes"));
    }
    // COCO counts per scene id.
    let coco_path = root.join("coco/annotations.json");
    let coco_counts: Option<BTreeMap<String, (u64, u64)>> = if coco_path.exists() {
        let ds = ballast_coco::Dataset::load(&coco_path)?;
        let mut scene_of: BTreeMap<u64, String> = BTreeMap::new();
        let mut m: BTreeMap<String, (u64, u64)> = BTreeMap::new();
        for img in &ds.images {
            let s = match img.extra.get("scene") {
                Some(Value::String(s)) => s.clone(),
                Some(v) if !v.is_null() => v.to_string(),
                _ => continue,
            };
            if img.extra.get("frame").is_some_and(|f| !f.is_null()) {
                continue;
            }
            m.entry(s.clone()).or_default().0 += 1;
            scene_of.insert(img.id, s);
        }
        for a in &ds.annotations {
            if let Some(s) = scene_of.get(&a.image_id) {
                m.entry(s.clone()).or_default().1 += 1;
            }
        }
        Some(m)
    } else {
        None
    };
    let mut scenes = Vec::new();
    for id in ids {
        let dir = scenes_dir.join(&id);
        let sp = dir.join("scene.json");
        if !sp.exists() {
            return Err(invalid(&sp, "missing (every scene needs scene.json)"));
        }
        let sj = read_json(&sp)?;
        // The generator's `summary` object first, then the flat fallback names.
        let get = |keys: &[&str]| -> Option<&Value> {
            keys.iter().find_map(|k| {
                let v = match k.split_once('.') {
                    Some((a, b)) => sj.get(a).and_then(|o| o.get(b)),
                    None => sj.get(*k),
                };
                v.filter(|v| !v.is_null())
            })
        };
        let fi = get(&["summary.target_fi_9_5", "fi"])
            .and_then(|v| v.as_f64())
            .ok_or_else(|| {
                invalid(
                    &sp,
                    "field \"summary.target_fi_9_5\" (or \"fi\"), a number, is required",
                )
            })?;
        let gradation = get(&["summary.gradation", "gradation"])
            .and_then(|v| v.as_str())
            .ok_or_else(|| {
                invalid(
                    &sp,
                    "field \"summary.gradation\" (or \"gradation\"), a string, is required",
                )
            })?
            .to_string();
        let opt_u64 = |keys: &[&str]| -> Result<Option<u64>, ReportError> {
            match get(keys) {
                None => Ok(None),
                Some(v) => v.as_u64().map(Some).ok_or_else(|| {
                    invalid(
                        &sp,
                        format!("field \"{}\" must be a non-negative integer", keys[0]),
                    )
                }),
            }
        };
        let points_3d = opt_u64(&["summary.points_3d", "points_3d"])?;
        let instances_3d =
            match opt_u64(&["summary.instances_3d", "instances_3d", "summary.particles"])? {
                Some(n) => Some(n),
                None => sj
                    .get("particles")
                    .and_then(|p| p.as_array())
                    .map(|a| a.len() as u64),
            };
        let summary_images = opt_u64(&["summary.images"])?;
        let summary_2d = opt_u64(&["summary.instances_2d"])?;
        let fi_realised = get(&["summary.realised_fi_9_5", "fi_realised"]).and_then(|v| v.as_f64());
        let mut rgbs: Vec<PathBuf> = std::fs::read_dir(&dir)
            .map_err(io(&dir))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                let n = p
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                n.starts_with("rgb_") && n.ends_with(".png") && denoised_name(&n).is_none()
            })
            .collect();
        rgbs.sort();
        let psd_path = dir.join("psd.csv");
        let mut psd = Vec::new();
        if psd_path.exists() {
            let (h, rows) = read_csv(&psd_path)?;
            let col = |names: &[&str]| {
                h.iter()
                    .position(|c| names.contains(&c.as_str()))
                    .ok_or_else(|| {
                        invalid(
                            &psd_path,
                            format!("header lacks column \"{}\"", names.join("\" or \"")),
                        )
                    })
            };
            let (cs, ct, cr) = (
                col(&["size_mm", "sieve_mm"])?,
                col(&["target_passing_percent", "target_passing_pct"])?,
                col(&["realised_passing_percent", "realised_passing_pct"])?,
            );
            for (line, r) in &rows {
                let num = |c: usize| {
                    r.get(c).and_then(|s| s.parse::<f64>().ok()).ok_or_else(|| {
                        invalid(
                            &psd_path,
                            format!("line {line}: column \"{}\" is not a number", h[c]),
                        )
                    })
                };
                psd.push((num(cs)?, num(ct)?, num(cr)?));
            }
        }
        let morph_path = dir.join("morphology.csv");
        let mut morphology: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        if morph_path.exists() {
            let (h, mut rows) = read_csv(&morph_path)?;
            // A cut or edited file dropped its broken columns' figures without a word.
            if !h.iter().any(|n| n == "particle_id") {
                return Err(invalid(&morph_path, "header lacks column \"particle_id\""));
            }
            if let Some((line, r)) = rows.iter().find(|(_, r)| r.len() != h.len()) {
                return Err(invalid(
                    &morph_path,
                    format!(
                        "line {line}: {} fields, the header has {}",
                        r.len(),
                        h.len()
                    ),
                ));
            }
            let not_a_number = |line: &usize, name: &str| {
                invalid(
                    &morph_path,
                    format!("line {line}: column \"{name}\" is not a number"),
                )
            };
            // The paper's shape statistics are of the particles over 3/8 in. (section 4.1);
            // the file also holds the paper layout's labelled small particles.
            if let Some(c) = h.iter().position(|n| n == "size_mm") {
                if let Some((line, _)) = rows.iter().find(|(_, r)| r[c].parse::<f64>().is_err()) {
                    return Err(not_a_number(line, "size_mm"));
                }
                rows.retain(|(_, r)| {
                    r[c].parse::<f64>()
                        .is_ok_and(|mm| mm > MORPHOLOGY_MIN_SIZE_MM)
                });
            }
            for (c, name) in h.iter().enumerate() {
                // Ids are not measurements.
                if name == "particle_id" || name == "shape" {
                    continue;
                }
                let vals: Vec<Option<f64>> =
                    rows.iter().map(|(_, r)| r[c].parse::<f64>().ok()).collect();
                // A column none of whose values is a number is text (a note), with no figure;
                // the generator's own columns are all numbers, so one of them never is.
                if !MORPHOLOGY_COLUMNS.contains(&name.as_str()) && vals.iter().all(Option::is_none)
                {
                    continue;
                }
                if let Some(k) = vals.iter().position(Option::is_none) {
                    return Err(not_a_number(&rows[k].0, name));
                }
                morphology.insert(name.clone(), vals.into_iter().flatten().collect());
            }
        }
        let inst = dir.join("instance.png");
        let (images, instances_2d) = match (summary_images, summary_2d, coco_counts.as_ref()) {
            (Some(i), Some(a), _) => (i, Some(a)),
            (_, _, Some(m)) => {
                let (i, a) = m.get(&id).copied().unwrap_or((0, 0));
                (i, Some(a))
            }
            (i, a, None) => (i.unwrap_or(rgbs.len() as u64), a),
        };
        scenes.push(SceneInfo {
            id,
            fi,
            fi_realised,
            gradation,
            points_3d,
            instances_3d,
            images,
            instances_2d,
            psd,
            morphology,
            rgb_denoised: rgbs.first().and_then(|p| {
                let raw = p.file_name()?.to_string_lossy().into_owned();
                Some(p.with_file_name(denoised_name_of(&raw)?)).filter(|d| d.is_file())
            }),
            rgb: rgbs.first().cloned(),
            instance: inst.exists().then_some(inst),
        });
    }
    Ok(DatasetInfo {
        root: root.to_path_buf(),
        tool_version: manifest
            .get("tool_version")
            .and_then(|v| v.as_str())
            .map(String::from),
        seed: manifest.get("seed").and_then(|v| v.as_u64()),
        scenes,
    })
}

/// Table 2: one row per target FI, ascending.
pub fn table2(ds: &DatasetInfo) -> Vec<Table2Row> {
    let mut groups: Vec<(f64, Vec<&SceneInfo>)> = Vec::new();
    for s in &ds.scenes {
        match groups.iter_mut().find(|g| g.0 == s.fi) {
            Some(g) => g.1.push(s),
            None => groups.push((s.fi, vec![s])),
        }
    }
    groups.sort_by(|a, b| a.0.total_cmp(&b.0));
    groups
        .into_iter()
        .map(|(fi, ss)| {
            let pts: Vec<u64> = ss.iter().filter_map(|s| s.points_3d).collect();
            let i3: Vec<u64> = ss.iter().filter_map(|s| s.instances_3d).collect();
            Table2Row {
                fi,
                scenes: ss.len(),
                images: ss.iter().map(|s| s.images).sum(),
                instances_2d: if ss.iter().all(|s| s.instances_2d.is_some()) {
                    Some(ss.iter().filter_map(|s| s.instances_2d).sum())
                } else {
                    None
                },
                mean_points_3d: (!pts.is_empty())
                    .then(|| pts.iter().sum::<u64>() as f64 / pts.len() as f64),
                instances_3d: (!i3.is_empty()).then(|| i3.iter().sum()),
            }
        })
        .collect()
}

/// What [`write_report`] produced.
#[derive(Debug, Clone)]
pub struct ReportFiles {
    /// The HTML page.
    pub html: PathBuf,
    /// The PNG figures beside it.
    pub figures: Vec<PathBuf>,
}

/// The 3/8 in. sieve (9.525 mm, `ballast_grading::COARSE_LIMIT_M`): the morphology figures
/// are of the particles over it, as the paper's shape statistics are (section 4.1).
pub const MORPHOLOGY_MIN_SIZE_MM: f64 = 9.525;

const THUMB_W: u32 = 360;
/// Side of the full-scale crops of raw and denoised images: downscaled thumbnails average
/// the noise away, so the comparison is made at the renderer's own pixels.
const CROP: u32 = 192;
/// Scenes whose raw and denoised crops are shown (the first in scene order): enough to judge
/// the filter, few enough to keep a large dataset's page small.
const MAX_CROPS: usize = 6;

/// An image stem (`<lighting>[_denoised][_frame<kkk>]`, without `rgb_` and `.png`) split
/// before its path-frame suffix, which the renderer always writes last.
fn split_frame(stem: &str) -> (&str, &str) {
    match stem.rfind("_frame") {
        Some(i) if stem.len() > i + 6 && stem[i + 6..].bytes().all(|c| c.is_ascii_digit()) => {
            stem.split_at(i)
        }
        _ => (stem, ""),
    }
}

/// The raw image's name if `name` is a denoised copy's (`rgb_<l>_denoised.png` or
/// `rgb_<l>_denoised_frame<kkk>.png`, as `ballast_render::output::write_denoised` writes them).
fn denoised_name(name: &str) -> Option<String> {
    let (base, frame) = split_frame(name.strip_prefix("rgb_")?.strip_suffix(".png")?);
    Some(format!(
        "rgb_{}{frame}.png",
        base.strip_suffix("_denoised")?
    ))
}

/// The name of raw image `name`'s denoised copy (the inverse of [`denoised_name`]).
fn denoised_name_of(name: &str) -> Option<String> {
    let (base, frame) = split_frame(name.strip_prefix("rgb_")?.strip_suffix(".png")?);
    Some(format!("rgb_{base}_denoised{frame}.png"))
}

/// The columns the generator writes to `morphology.csv`, in its order, every one a number (the
/// writer takes its header from here).
pub const MORPHOLOGY_COLUMNS: [&str; 14] = [
    "particle_id",
    "shape",
    "size_mm",
    "mass_kg",
    "volume_mm3",
    "area_mm2",
    "d_eq_mm",
    "a_mm",
    "b_mm",
    "c_mm",
    "fer",
    "sphericity",
    "angularity",
    "convexity",
];

/// The page's title element: `report --out` writes only over a file that has it, so it never
/// replaces a file that is not an earlier report.
pub const TITLE_TAG: &str = "<title>ballast dataset report</title>";

/// Writes the report of the dataset in `root` to `out` (HTML) and its figures to
/// `<out stem>_files/`.
pub fn write_report(root: &Path, out: &Path) -> Result<ReportFiles, ReportError> {
    let ds = read_dataset(root)?;
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "report".into());
    let fig_dir_name = format!("{stem}_files");
    let out_dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let fig_dir = out_dir.join(&fig_dir_name);
    std::fs::create_dir_all(&fig_dir).map_err(io(&fig_dir))?;
    // A page inside its dataset (as finalize writes it) does not name the folder, so two
    // copies of one dataset (a sharded run and a whole one) hold the same bytes.
    let inside = match (out_dir.canonicalize(), root.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    let title = if inside {
        "Dataset report".to_string()
    } else {
        format!("Dataset report: {}", ds.root.display())
    };
    let mut figures = Vec::new();
    let mut html = String::new();
    let esc = |s: &str| {
        s.replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;")
            .replace('"', "&quot;")
    };
    let img_tag = |path: &Path, rel: &str, alt: &str| -> Result<String, ReportError> {
        let bytes = std::fs::read(path).map_err(io(path))?;
        Ok(format!(
            "<img src=\"data:image/png;base64,{}\" alt=\"{}\" data-file=\"{}\">",
            base64(&bytes),
            esc(alt),
            esc(rel)
        ))
    };
    let _ = write!(
        html,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">{TITLE_TAG}\n<style>\
body{{font-family:sans-serif;margin:24px;color:#222;max-width:1180px}}h1{{font-size:1.6em}}h2{{margin-top:1.6em;border-bottom:1px solid #ccc}}\
table{{border-collapse:collapse}}td,th{{border:1px solid #bbb;padding:4px 10px;text-align:right}}th{{background:#eee}}\
.grid{{display:flex;flex-wrap:wrap;gap:12px}}.grid figure{{margin:0}}.grid img{{max-width:100%}}figure.plot img{{width:560px}}\
figcaption{{font-size:.85em;color:#555}}</style></head><body>\n<h1>{}</h1>\n<p>{} scenes",
        esc(&title),
        ds.scenes.len()
    );
    if let Some(v) = &ds.tool_version {
        let _ = write!(html, " &middot; ballast-synth {}", esc(v));
    }
    if let Some(s) = ds.seed {
        let _ = write!(html, " &middot; seed {s}");
    }
    html.push_str("</p>\n<h2>Summary per fouling index (Table 2)</h2>\n<table><tr><th>FI</th><th>scenes</th><th>images</th><th>2D instances</th><th>mean 3D points</th><th>3D instances</th></tr>\n");
    let dash = || "&ndash;".to_string();
    for r in table2(&ds) {
        let _ = writeln!(
            html,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            fmt_fi(r.fi),
            r.scenes,
            r.images,
            r.instances_2d.map(|v| v.to_string()).unwrap_or_else(dash),
            r.mean_points_3d
                .map(|v| format!("{v:.0}"))
                .unwrap_or_else(dash),
            r.instances_3d.map(|v| v.to_string()).unwrap_or_else(dash)
        );
    }
    html.push_str("</table>\n");

    // PSD per gradation: the target (first scene's) and each scene's realised curve.
    // Gradations in order of first appearance (scene order), not by name: "fi7" before "fi23".
    let mut by_grad: Vec<(&str, Vec<&SceneInfo>)> = Vec::new();
    for s in ds.scenes.iter().filter(|s| !s.psd.is_empty()) {
        match by_grad.iter_mut().find(|g| g.0 == s.gradation) {
            Some(g) => g.1.push(s),
            None => by_grad.push((s.gradation.as_str(), vec![s])),
        }
    }
    if !by_grad.is_empty() {
        html.push_str(
            "<h2>Particle size distribution: target vs realised</h2>\n<div class=\"grid\">\n",
        );
        for (gi, (g, ss)) in by_grad.iter().enumerate() {
            let mut series = vec![Series {
                name: "target".into(),
                points: ss[0]
                    .psd
                    .iter()
                    .filter(|r| r.0 > 0.0)
                    .map(|r| (r.0, r.1))
                    .collect(),
            }];
            // The palette has six colours: the target and up to five scenes.
            for s in ss.iter().take(5) {
                series.push(Series {
                    name: format!("realised {}", s.id),
                    points: s
                        .psd
                        .iter()
                        .filter(|r| r.0 > 0.0)
                        .map(|r| (r.0, r.2))
                        .collect(),
                });
            }
            let name = format!("psd_{gi}.png");
            let p = fig_dir.join(&name);
            let title = format!("PSD {g}");
            line_chart(
                &p,
                &LineChart {
                    title: &title,
                    x_label: "sieve size (mm)",
                    y_label: "passing (%)",
                    log_x: true,
                    y_range: Some((0.0, 100.0)),
                },
                &series,
            )?;
            let rel = format!("{fig_dir_name}/{name}");
            let note = if ss.len() > 5 {
                format!(" (first 5 of {} scenes)", ss.len())
            } else {
                String::new()
            };
            let _ = writeln!(
                html,
                "<figure class=\"plot\">{}<figcaption>{}{}</figcaption></figure>",
                img_tag(&p, &rel, &title)?,
                esc(&title),
                note
            );
            figures.push(p);
        }
        html.push_str("</div>\n");
    }

    // Morphology histograms over all scenes.
    let mut morph: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    for s in &ds.scenes {
        for (k, v) in &s.morphology {
            morph
                .entry(k.as_str())
                .or_default()
                .extend(v.iter().copied().filter(|x| x.is_finite()));
        }
    }
    if !morph.is_empty() {
        html.push_str("<h2>Morphology of the particles</h2>\n<div class=\"grid\">\n");
        for (mi, (k, v)) in morph.iter().enumerate() {
            let name = format!("morph_{mi}.png");
            let p = fig_dir.join(&name);
            let title = format!("{k} ({} particles over 9.5 mm)", v.len());
            histogram(&p, &title, k, v, 30, None)?;
            let rel = format!("{fig_dir_name}/{name}");
            let _ = writeln!(
                html,
                "<figure class=\"plot\">{}<figcaption>{}</figcaption></figure>",
                img_tag(&p, &rel, &title)?,
                esc(&title)
            );
            figures.push(p);
        }
        html.push_str("</div>\n");
    }

    // Thumbnails with instance outlines.
    let thumbs: Vec<&SceneInfo> = ds.scenes.iter().filter(|s| s.rgb.is_some()).collect();
    if !thumbs.is_empty() {
        html.push_str("<h2>Scenes</h2>\n<div class=\"grid\">\n");
        for (ti, s) in thumbs.iter().enumerate() {
            let rgb = s.rgb.as_ref().expect("filtered");
            let name = format!("thumb_{ti}.png");
            let p = fig_dir.join(&name);
            thumbnail(rgb, s.instance.as_deref(), &p)?;
            let rel = format!("{fig_dir_name}/{name}");
            let cap = format!(
                "{} &middot; FI {}{} &middot; {}",
                esc(&s.id),
                fmt_fi(s.fi),
                s.fi_realised
                    .map(|v| format!(" (realised {v:.1})"))
                    .unwrap_or_default(),
                esc(&s.gradation)
            );
            let _ = writeln!(
                html,
                "<figure>{}<figcaption>{cap}</figcaption></figure>",
                img_tag(&p, &rel, &s.id)?
            );
            figures.push(p);
        }
        html.push_str("</div>\n");
    }

    // Raw and denoised side by side, at the renderer's pixels.
    let pairs: Vec<(&SceneInfo, &Path, &Path)> = ds
        .scenes
        .iter()
        .filter_map(|s| Some((s, s.rgb.as_deref()?, s.rgb_denoised.as_deref()?)))
        .take(MAX_CROPS)
        .collect();
    if !pairs.is_empty() {
        let _ = writeln!(
            html,
            "<h2>Denoised copies</h2>\n<p>The raw render (left) and its denoised copy (right), \
             {CROP} x {CROP} px at the image centre, one image pixel per screen pixel; the raw \
             render is the dataset's product (the first {MAX_CROPS} scenes that have copies).</p>\n<div class=\"grid\">"
        );
        for (ci, &(s, raw, dn)) in pairs.iter().enumerate() {
            let name = format!("denoised_{ci}.png");
            let p = fig_dir.join(&name);
            side_by_side(raw, dn, &p)?;
            let rel = format!("{fig_dir_name}/{name}");
            let file = raw
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let cap = format!("{} &middot; {}", esc(&s.id), esc(&file));
            let _ = writeln!(
                html,
                "<figure>{}<figcaption>{cap}: raw | denoised</figcaption></figure>",
                img_tag(&p, &rel, &format!("{} raw and denoised", s.id))?
            );
            figures.push(p);
        }
        html.push_str("</div>\n");
    }
    html.push_str("</body></html>\n");
    // Through a rename: a finalize killed here, or a full disk, leaves the old page whole.
    ballast_core::files::write_atomic(out, html.as_bytes()).map_err(io(out))?;
    Ok(ReportFiles {
        html: out.to_path_buf(),
        figures,
    })
}

/// Downscaled RGB with instance boundaries (pixels whose id differs from a neighbour's, id
/// non-zero) drawn in yellow.
fn thumbnail(rgb: &Path, instance: Option<&Path>, out: &Path) -> Result<(), ReportError> {
    let img = image::open(rgb)
        .map_err(|e| invalid(rgb, e.to_string()))?
        .to_rgb8();
    let (w, h) = img.dimensions();
    let mut img = img;
    if let Some(ip) = instance {
        let ids = image::open(ip)
            .map_err(|e| invalid(ip, e.to_string()))?
            .to_luma16();
        if ids.dimensions() != (w, h) {
            return Err(invalid(
                ip,
                format!(
                    "{}x{} but the RGB image is {w}x{h}",
                    ids.width(),
                    ids.height()
                ),
            ));
        }
        for y in 0..h {
            for x in 0..w {
                let v = ids.get_pixel(x, y).0[0];
                if v == 0 {
                    continue;
                }
                let edge = [(1i64, 0i64), (0, 1), (-1, 0), (0, -1)]
                    .iter()
                    .any(|&(dx, dy)| {
                        let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                        nx < 0
                            || ny < 0
                            || nx >= w as i64
                            || ny >= h as i64
                            || ids.get_pixel(nx as u32, ny as u32).0[0] != v
                    });
                if edge {
                    img.put_pixel(x, y, image::Rgb([255, 230, 0]));
                }
            }
        }
    }
    let tw = THUMB_W.min(w.max(1));
    let th = ((h as u64 * tw as u64) / w.max(1) as u64).max(1) as u32;
    let small = image::imageops::resize(&img, tw, th, image::imageops::FilterType::Triangle);
    ballast_core::files::write_png(out, &small).map_err(|e| invalid(out, e.to_string()))
}

/// The centre [`CROP`] x [`CROP`] pixels (or the whole image, if smaller) of `raw` and of
/// `denoised`, side by side with a white gap, unscaled.
fn side_by_side(raw: &Path, denoised: &Path, out: &Path) -> Result<(), ReportError> {
    let open = |p: &Path| {
        image::open(p)
            .map(|i| i.to_rgb8())
            .map_err(|e| invalid(p, e.to_string()))
    };
    let (a, b) = (open(raw)?, open(denoised)?);
    if a.dimensions() != b.dimensions() {
        return Err(invalid(
            denoised,
            format!(
                "{}x{} but the raw image is {}x{}",
                b.width(),
                b.height(),
                a.width(),
                a.height()
            ),
        ));
    }
    let (w, h) = a.dimensions();
    let (cw, ch) = (CROP.min(w), CROP.min(h));
    let (x0, y0) = ((w - cw) / 2, (h - ch) / 2);
    const GAP: u32 = 6;
    let mut pair = image::RgbImage::from_pixel(2 * cw + GAP, ch, image::Rgb([255, 255, 255]));
    for (img, dx) in [(&a, 0), (&b, cw + GAP)] {
        let crop = image::imageops::crop_imm(img, x0, y0, cw, ch).to_image();
        image::imageops::replace(&mut pair, &crop, dx as i64, 0);
    }
    ballast_core::files::write_png(out, &pair).map_err(|e| invalid(out, e.to_string()))
}

/// A fouling index with at most two decimals and no trailing zeros (7, 7.01, 23.5).
fn fmt_fi(v: f64) -> String {
    let s = format!("{v:.2}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// Standard base64 (RFC 4648, padded): ten lines here rather than a dependency.
fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let n = (c[0] as u32) << 16
            | (*c.get(1).unwrap_or(&0) as u32) << 8
            | *c.get(2).unwrap_or(&0) as u32;
        for i in 0..4 {
            if i <= c.len() {
                s.push(A[(n >> (18 - 6 * i) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc4648_vectors() {
        assert_eq!(base64(b""), "");
        assert_eq!(base64(b"f"), "Zg==");
        assert_eq!(base64(b"fo"), "Zm8=");
        assert_eq!(base64(b"foo"), "Zm9v");
        assert_eq!(base64(b"foobar"), "Zm9vYmFy");
    }

    #[test]
    fn fouling_indices_print_without_float_noise() {
        assert_eq!(fmt_fi(7.0), "7");
        assert_eq!(fmt_fi(7.0103), "7.01");
        assert_eq!(fmt_fi(23.5), "23.5");
    }

    #[test]
    fn denoised_names_map_both_ways_with_the_frame_suffix_last() {
        for (raw, dn) in [
            ("rgb_sun.png", "rgb_sun_denoised.png"),
            ("rgb_sun_2.png", "rgb_sun_2_denoised.png"),
            ("rgb_shade_frame007.png", "rgb_shade_denoised_frame007.png"),
        ] {
            assert_eq!(denoised_name_of(raw).as_deref(), Some(dn));
            assert_eq!(denoised_name(dn).as_deref(), Some(raw));
            assert_eq!(denoised_name(raw), None, "{raw} is no copy");
        }
        assert_eq!(denoised_name_of("instance.png"), None);
    }
}
