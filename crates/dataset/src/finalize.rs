//! Finalize: once every scene of the plan is complete, build the dataset manifest
//! (`dataset.json`, with the paper's Table-2 summary) and the COCO file over all scenes and
//! lightings from the scene folders on disk. It reads only what scenes wrote, so it gives the
//! same bytes after one run, after any number of shards, or after a resumed run.

use std::collections::BTreeMap;

use ballast_annotate::masks::DropCounts;
use ballast_coco::{Category, Dataset};
use serde::Serialize;
use serde_json::{json, Value};

use crate::document::SceneDocument;
use crate::layout::{write_atomic, DatasetLayout};
use crate::scene::CocoFragment;
use crate::{io_err, DatasetError};

/// One row of the per-gradation summary (the paper's Table 2).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Table2Row {
    /// Gradation name.
    pub gradation: String,
    /// Target 3/8 in. fouling index (the paper names its gradations by it).
    pub fi: f64,
    /// Scenes.
    pub scenes: usize,
    /// Images (scenes x lightings).
    pub images: usize,
    /// Annotated 2D instances.
    pub instances_2d: usize,
    /// Mean points per fused cloud.
    pub mean_points_3d: f64,
    /// 3D instances (see [`SceneSummary::instances_3d`](crate::scene::SceneSummary)).
    pub instances_3d: usize,
}

fn read_json<T: serde::de::DeserializeOwned>(path: &std::path::Path) -> Result<T, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
    serde_json::from_str(&text).map_err(|e| io_err(path, e))
}

/// The COCO file of the denoised copies, relative to the dataset folder.
pub const DENOISED_COCO: &str = "coco/annotations_denoised.json";

/// Builds `coco/annotations.json` and `dataset.json` for the scenes `ids`, and
/// `coco/annotations_denoised.json` when every image has its denoised copy. `manifest_extra`
/// (tool version, seed, resolved config) is copied into the manifest.
pub fn finalize(
    layout: &DatasetLayout,
    ids: &[String],
    manifest_extra: Value,
) -> Result<Vec<Table2Row>, DatasetError> {
    let missing: Vec<&String> = ids.iter().filter(|id| !layout.is_complete(id)).collect();
    if !missing.is_empty() {
        let mut list: Vec<String> = missing.iter().take(20).map(|s| s.to_string()).collect();
        if missing.len() > 20 {
            list.push(format!("and {} more", missing.len() - 20));
        }
        return Err(DatasetError::Incomplete {
            count: missing.len(),
            total: ids.len(),
            list: list.join(", "),
        });
    }
    let mut coco = Dataset {
        info: Some(json!({
            "description": "ballast-synth: synthetic railroad ballast, instance segmentation",
            "version": env!("CARGO_PKG_VERSION"),
        })),
        licenses: Some(json!([])),
        images: Vec::new(),
        annotations: Vec::new(),
        extra: Default::default(),
        categories: vec![Category {
            id: 1,
            name: "ballast".into(),
            supercategory: Some("rock".into()),
            extra: Default::default(),
        }],
    };
    let mut summaries = Vec::new();
    // Which ray-tracing backends made the scenes: they round differently, so a dataset
    // assembled from shards of different builds says so.
    let mut accels: std::collections::BTreeSet<String> = Default::default();
    for id in ids {
        let dir = layout.scene_dir(id);
        let frag: CocoFragment = read_json(&dir.join("coco.json"))?;
        coco.images.extend(frag.images);
        coco.annotations.extend(frag.annotations);
        let path = dir.join("scene.json");
        let scene: SceneDocument = read_json(&path)?;
        let summary = scene
            .summary
            .ok_or_else(|| io_err(&path, "no summary: not a scene made by `generate`"))?;
        summaries.push(summary);
        if let Some(r) = scene.render {
            accels.insert(r.accel);
        }
    }
    let coco_dir = layout.root.join("coco");
    std::fs::create_dir_all(&coco_dir).map_err(|e| io_err(&coco_dir, e))?;
    let coco_path = coco_dir.join("annotations.json");
    let bytes = serde_json::to_vec(&coco).map_err(|e| io_err(&coco_path, e))?;
    write_atomic(&coco_path, &bytes)?;
    let denoised = write_denoised_coco(&mut coco, layout)?;

    let mut rows: BTreeMap<String, Table2Row> = BTreeMap::new();
    let mut points: BTreeMap<String, usize> = BTreeMap::new();
    for s in &summaries {
        let r = rows
            .entry(s.gradation.clone())
            .or_insert_with(|| Table2Row {
                gradation: s.gradation.clone(),
                fi: s.target_fi_9_5,
                scenes: 0,
                images: 0,
                instances_2d: 0,
                mean_points_3d: 0.0,
                instances_3d: 0,
            });
        r.scenes += 1;
        r.images += s.images;
        r.instances_2d += s.instances_2d;
        r.instances_3d += s.instances_3d_or_placed();
        *points.entry(s.gradation.clone()).or_default() += s.points_3d;
    }
    let mut table: Vec<Table2Row> = rows
        .into_values()
        .map(|mut r| {
            r.mean_points_3d = points[&r.gradation] as f64 / r.scenes as f64;
            r
        })
        .collect();
    table.sort_by(|a, b| a.fi.total_cmp(&b.fi).then(a.gradation.cmp(&b.gradation)));
    let dropped = summaries.iter().fold(
        json!({"too_small": 0, "mostly_hidden": 0, "broken_up": 0}),
        |mut acc, s| {
            // Over every image, as the image and instance totals beside it; a scene from
            // before the count was recorded, its top view's per image times its images.
            let all = s.dropped_all_images.unwrap_or_else(|| {
                let mut d = DropCounts::default();
                d.add_times(&s.dropped, s.images as u64);
                d
            });
            for (k, v) in [
                ("too_small", all.too_small),
                ("mostly_hidden", all.mostly_hidden),
                ("broken_up", all.broken_up),
            ] {
                acc[k] = json!(acc[k].as_u64().unwrap_or(0) + v);
            }
            acc
        },
    );
    let mut manifest = json!({
        "scenes": summaries,
        "table2": table,
        "totals": {
            "scenes": summaries.len(),
            "images": coco.images.len(),
            "instances_2d": coco.annotations.len(),
            "instances_3d": summaries.iter().map(|s| s.instances_3d_or_placed()).sum::<usize>(),
            "masks_dropped": dropped,
        },
        "coco": "coco/annotations.json",
        "render_accel": accels,
    });
    if denoised {
        manifest["coco_denoised"] = json!(DENOISED_COCO);
    }
    if let (Value::Object(m), Value::Object(extra)) = (&mut manifest, manifest_extra) {
        for (k, v) in extra {
            m.insert(k, v);
        }
    }
    let path = layout.root.join("dataset.json");
    let mut text = serde_json::to_string_pretty(&manifest).map_err(|e| io_err(&path, e))?;
    text.push('\n');
    write_atomic(&path, text.as_bytes())?;
    Ok(table)
}

/// The denoised copy of the image `file_name` (`scenes/<id>/rgb_<lighting><suffix>.png`, as
/// `scene::coco_entries` names it) under the name `render::output::write_denoised` gives it,
/// `rgb_<denoised name><suffix>.png`: the suffix (`_frame<kkk>` for path frames) stays last.
fn denoised_file_name(file_name: &str, lighting: &str) -> Option<String> {
    let (dir, file) = file_name.rsplit_once('/').unwrap_or(("", file_name));
    let suffix = file.strip_prefix(&format!("rgb_{lighting}"))?;
    let suffix = suffix.strip_suffix(".png")?;
    let file = format!(
        "rgb_{}{suffix}.png",
        ballast_render::denoise::denoised_name(lighting)
    );
    Some(if dir.is_empty() {
        file
    } else {
        format!("{dir}/{file}")
    })
}

/// Writes [`DENOISED_COCO`], the same images and annotations with each image's file name
/// that of its denoised copy, so detection frameworks that take image paths from a COCO file
/// (torchvision, Detectron2, MMDetection) train on the copies with no renaming of their own.
/// It is written only when every image has its copy on disk: a dataset made partly without
/// `outputs.denoised` gets none, and a stale one from an earlier finalize is removed.
/// Returns whether it was written.
fn write_denoised_coco(coco: &mut Dataset, layout: &DatasetLayout) -> Result<bool, DatasetError> {
    let path = layout.root.join(DENOISED_COCO);
    let names: Option<Vec<String>> = coco
        .images
        .iter()
        .map(|im| {
            let lighting = im.extra.get("lighting").and_then(Value::as_str)?;
            denoised_file_name(&im.file_name, lighting)
                .filter(|name| layout.root.join(name).is_file())
        })
        .collect();
    let Some(mut names) = names.filter(|n| !n.is_empty()) else {
        return match std::fs::remove_file(&path) {
            Ok(()) => Ok(false),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
            Err(e) => Err(io_err(&path, e)),
        };
    };
    // The names are swapped in and back out rather than the file cloned: the annotations'
    // masks are most of a large dataset's COCO file.
    let swap = |coco: &mut Dataset, names: &mut [String]| {
        for (im, name) in coco.images.iter_mut().zip(names.iter_mut()) {
            std::mem::swap(&mut im.file_name, name);
        }
    };
    swap(coco, &mut names);
    let bytes = serde_json::to_vec(&*coco);
    swap(coco, &mut names);
    let bytes = bytes.map_err(|e| io_err(&path, e))?;
    write_atomic(&path, &bytes)?;
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::denoised_file_name;

    #[test]
    fn denoised_names_keep_the_frame_suffix_last_as_the_renderer_writes_them() {
        assert_eq!(
            denoised_file_name("scenes/s00000-fi7/rgb_sun.png", "sun").as_deref(),
            Some("scenes/s00000-fi7/rgb_sun_denoised.png")
        );
        assert_eq!(
            denoised_file_name("scenes/s00000-fi7/rgb_sun_2_frame003.png", "sun_2").as_deref(),
            Some("scenes/s00000-fi7/rgb_sun_2_denoised_frame003.png")
        );
        // A file that is not the lighting's image has no copy to name.
        assert_eq!(denoised_file_name("scenes/s/rgb_sun.png", "shade"), None);
        assert_eq!(denoised_file_name("scenes/s/rgb_sun.jpg", "sun"), None);
    }
}
