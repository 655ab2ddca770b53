//! Finalize: once every scene of the plan is complete, build the dataset manifest
//! (`dataset.json`, with the paper's Table-2 summary) and the COCO file over all scenes and
//! lightings from the scene folders on disk. It reads only what scenes wrote, so it gives the
//! same bytes after one run, after any number of shards, or after a resumed run.

use std::collections::BTreeMap;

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

/// Builds `coco/annotations.json` and `dataset.json` for the scenes `ids`. `manifest_extra`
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
            for (k, v) in [
                ("too_small", s.dropped.too_small),
                ("mostly_hidden", s.dropped.mostly_hidden),
                ("broken_up", s.dropped.broken_up),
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
