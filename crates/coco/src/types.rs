//! COCO JSON types. Unknown fields are kept (flattened maps), so files written by other tools,
//! or ballast's own per-annotation extras (`particle_id`, `scene`, `size_mm`,
//! `visible_fraction`), survive a load / save round trip.

// A reader of untrusted files (issue 17): no unwrap, expect or unchecked indexing.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::io::BufReader;
use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::rle::Rle;
use crate::CocoError;

/// A COCO instance-segmentation file.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Dataset {
    /// Free-form `info` block.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub info: Option<Value>,
    /// Free-form `licenses` list.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub licenses: Option<Value>,
    /// Images.
    #[serde(default)]
    pub images: Vec<Image>,
    /// Object instances.
    #[serde(default)]
    pub annotations: Vec<Annotation>,
    /// Categories.
    #[serde(default)]
    pub categories: Vec<Category>,
    /// Any other top-level fields.
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

/// One image.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Image {
    /// Unique image id.
    pub id: u64,
    /// Path of the image file, relative to the COCO file's image root (its folder, or for a
    /// dataset's `coco/` files the dataset folder; see [`crate::paths::image_root`]) or absolute.
    pub file_name: String,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Other fields (e.g. `scene`, `lighting`).
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

/// One category.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Category {
    /// Unique category id (ballast uses 1 for "ballast"; never 0).
    pub id: u64,
    /// Category name; `merge` unifies categories by it.
    pub name: String,
    /// Optional super-category.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub supercategory: Option<String>,
    /// Other fields.
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

/// One object instance (ground truth) or detection (with `score`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Annotation {
    /// Unique annotation id (detection files may omit it).
    #[serde(default)]
    pub id: u64,
    /// The image it belongs to.
    pub image_id: u64,
    /// Its category.
    pub category_id: u64,
    /// Mask as polygons or RLE.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub segmentation: Option<Segmentation>,
    /// Mask pixel count (COCO's `area`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub area: Option<f64>,
    /// Box `[x, y, w, h]` in pixels, w = x_max - x_min + 1 for masks.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bbox: Option<[f64; 4]>,
    /// 1 for crowd regions (matched by intersection over detection area, never penalised).
    #[serde(default)]
    pub iscrowd: u8,
    /// Detection confidence (results files only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub score: Option<f64>,
    /// Other fields (ballast writes `particle_id`, `scene`, `size_mm`, `visible_fraction`).
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

/// A mask: polygons (each `[x0, y0, x1, y1, ...]`) or run lengths.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum Segmentation {
    /// One or more polygons of one object.
    Polygons(Vec<Vec<f64>>),
    /// Run-length encoding.
    Rle(RleJson),
}

/// RLE as stored in JSON: `size` is `[height, width]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RleJson {
    /// `[height, width]`.
    pub size: [u32; 2],
    /// Compressed string or plain run lengths.
    pub counts: Counts,
}

/// RLE counts: compressed string (pycocotools) or uncompressed list.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum Counts {
    /// pycocotools' compressed string.
    Compressed(String),
    /// Plain run lengths (column-major, background first).
    Uncompressed(Vec<u32>),
}

impl Segmentation {
    /// Compressed-RLE segmentation of a mask, as ballast writes it.
    pub fn from_rle(r: &Rle) -> Segmentation {
        Segmentation::Rle(RleJson {
            size: [r.h, r.w],
            counts: Counts::Compressed(r.to_string_counts()),
        })
    }

    /// The mask on an image of `w` x `h` pixels (polygons are rasterised as pycocotools does).
    pub fn to_rle(&self, w: u32, h: u32) -> Result<Rle, CocoError> {
        match self {
            Segmentation::Polygons(p) => Rle::try_from_polygons(p, h, w),
            Segmentation::Rle(r) => {
                let [rh, rw] = r.size;
                let rle = match &r.counts {
                    Counts::Compressed(s) => Rle::from_string_counts(s, rh, rw)?,
                    Counts::Uncompressed(c) => {
                        let rle = Rle {
                            h: rh,
                            w: rw,
                            counts: if c.is_empty() { vec![0] } else { c.clone() },
                        };
                        rle.validate()?;
                        rle
                    }
                };
                Ok(rle)
            }
        }
    }
}

impl Dataset {
    /// Reads a COCO file; malformed JSON is reported with the file, line and column.
    pub fn load(path: &Path) -> Result<Dataset, CocoError> {
        let f = std::fs::File::open(path).map_err(|e| CocoError::io(path, e))?;
        serde_json::from_reader(BufReader::new(f)).map_err(|e| CocoError::json(path, e))
    }

    /// Writes the file (compact JSON, deterministic field order).
    pub fn save(&self, path: &Path) -> Result<(), CocoError> {
        write_json(path, self)
    }

    /// The image with this id.
    pub fn image(&self, id: u64) -> Option<&Image> {
        self.images.iter().find(|i| i.id == id)
    }

    /// Checks what merging, splitting and exporting rely on, so that each of them refuses
    /// the same malformed files (read from `path`, which the error names) instead of
    /// dropping what does not fit: unique image and category ids, image sizes of at least
    /// one and at most [`MAX_IMAGE_PIXELS`] pixels, and annotations whose image and category
    /// exist, with RLE masks of their image's size (a mask is read at the size it states,
    /// and written out at its image's).
    pub fn validate(&self, path: &Path) -> Result<(), CocoError> {
        let bad = |msg: String| Err(CocoError::invalid(path, msg));
        let mut images = std::collections::BTreeMap::new();
        for (k, im) in self.images.iter().enumerate() {
            if images.insert(im.id, [im.height, im.width]).is_some() {
                return bad(format!("images[{k}]: image id {} appears twice", im.id));
            }
            let pixels = im.width as u64 * im.height as u64;
            if pixels == 0 || pixels > MAX_IMAGE_PIXELS {
                return bad(format!(
                    "images[{k}] (id {}): size {} x {} must be at least 1 x 1 and at most {MAX_IMAGE_PIXELS} pixels",
                    im.id, im.width, im.height
                ));
            }
        }
        let mut categories = std::collections::BTreeSet::new();
        for (k, c) in self.categories.iter().enumerate() {
            if !categories.insert(c.id) {
                return bad(format!(
                    "categories[{k}]: category id {} appears twice",
                    c.id
                ));
            }
        }
        for (k, a) in self.annotations.iter().enumerate() {
            let Some(&size) = images.get(&a.image_id) else {
                return bad(format!(
                    "annotations[{k}] (id {}): unknown image_id {}",
                    a.id, a.image_id
                ));
            };
            if let Some(Segmentation::Rle(r)) = &a.segmentation {
                if r.size != size {
                    return bad(format!(
                        "annotations[{k}] (id {}): RLE size {:?} (height, width) is not its image's {size:?} (image id {})",
                        a.id, r.size, a.image_id
                    ));
                }
            }
            if !categories.contains(&a.category_id) {
                return bad(format!(
                    "annotations[{k}] (id {}): unknown category_id {}",
                    a.id, a.category_id
                ));
            }
        }
        Ok(())
    }
}

/// Largest image [`Dataset::validate`] accepts, in pixels (2^30, a 32k x 32k image): a mask is
/// decoded to a byte per pixel.
pub const MAX_IMAGE_PIXELS: u64 = 1 << 30;

/// Reads a detection-results file: a JSON array of annotations with `score` (pycocotools'
/// `loadRes` format), or a COCO file whose `annotations` carry scores.
pub fn load_results(path: &Path) -> Result<Vec<Annotation>, CocoError> {
    let text = std::fs::read_to_string(path).map_err(|e| CocoError::io(path, e))?;
    // Parse straight into the types so serde's messages keep their line and column.
    match text.trim_start().chars().next() {
        Some('[') => serde_json::from_str(&text).map_err(|e| CocoError::json(path, e)),
        Some('{') => {
            // Unlike a dataset's, a results object's `annotations` is required: an object
            // without it is not a results file, and must not score as no detections.
            #[derive(Deserialize)]
            struct Results {
                annotations: Vec<Annotation>,
            }
            let r: Results = serde_json::from_str(&text).map_err(|e| CocoError::json(path, e))?;
            Ok(r.annotations)
        }
        _ => Err(CocoError::invalid(
            path,
            "expected a JSON array of detections (or a COCO object with \"annotations\")",
        )),
    }
}

/// A JSON array of results (`loadRes` format) given as text, not a file (a list handed over
/// from Python): an error names the item and field, `[3].bbox: invalid type ...`.
pub fn parse_results(text: &str) -> Result<Vec<Annotation>, String> {
    let mut de = serde_json::Deserializer::from_str(text);
    let results = ballast_core::de::with_path(&mut de)?;
    de.end().map_err(|e| e.to_string())?;
    Ok(results)
}

/// Writes any serialisable value as compact JSON, creating parent folders. Through a
/// temporary file and a rename: a full disk or a kill mid-write leaves an earlier file of that
/// name whole, where writing in place truncated it first.
pub fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<(), CocoError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| CocoError::io(dir, e))?;
    }
    // Streamed: a large COCO file is not held twice in memory.
    ballast_core::files::write_with(path, |tmp| {
        let mut w = std::io::BufWriter::new(std::fs::File::create(tmp)?);
        serde_json::to_writer(&mut w, v)?;
        std::io::Write::flush(&mut w)
    })
    .map_err(|e| CocoError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_rle_of_another_size_than_its_image_is_refused_by_name() {
        let ds = |size: [u32; 2]| -> Dataset {
            serde_json::from_value(serde_json::json!({
                "images": [{"id": 4, "file_name": "a.png", "width": 120, "height": 100}],
                "categories": [{"id": 1, "name": "ballast"}],
                "annotations": [{"id": 9, "image_id": 4, "category_id": 1,
                    "segmentation": {"size": size, "counts": [size[0] * size[1]]}}],
            }))
            .unwrap()
        };
        assert!(ds([100, 120]).validate(Path::new("x.json")).is_ok());
        let e = ds([96, 96])
            .validate(Path::new("x.json"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("x.json")
                && e.contains("annotations[0] (id 9): RLE size [96, 96] (height, width) is not its image's [100, 120]"),
            "{e}"
        );
        // Width and height swapped is as wrong.
        assert!(ds([120, 100]).validate(Path::new("x.json")).is_err());
    }

    #[test]
    fn a_results_list_error_names_the_item_and_field() {
        let ok = r#"[{"image_id": 1, "category_id": 1, "bbox": [0, 0, 2, 2], "score": 0.5}]"#;
        let r = parse_results(ok).unwrap();
        assert_eq!((r.len(), r[0].image_id, r[0].score), (1, 1, Some(0.5)));
        let bad = r#"[{"image_id": 1, "category_id": 1, "score": 1},
                      {"image_id": 1, "category_id": 1, "bbox": "wide"}]"#;
        let e = parse_results(bad).unwrap_err();
        assert!(e.starts_with("[1].bbox: invalid type"), "{e}");
        assert!(
            parse_results("[] x").is_err(),
            "trailing text is not a list"
        );
    }
}
