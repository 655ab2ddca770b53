//! VGG Image Annotator (VIA) 2.x projects, and VIA's plain region export
//! (`via_region_data.json`), to COCO.
//!
//! Region shapes: `polygon`, `polyline` (closed into a polygon), `rect`, `circle` and
//! `ellipse`. Circles and ellipses become polygons of [`ELLIPSE_VERTICES`] vertices,
//! vertex k at angle t = 2πk/64: (cx + rx cos t cos θ − ry sin t sin θ,
//! cy + rx cos t sin θ + ry sin t cos θ), θ = VIA's `theta` (radians, 0 if absent). A rect
//! (x, y, width, height) is the polygon (x,y) (x,y+h) (x+w,y+h) (x+w,y), the same outline
//! pycocotools uses for boxes. Masks are those polygons rasterised exactly as pycocotools'
//! `frPyObjects` does; `area` is the mask pixel count and `bbox` the mask's box.

// A reader of untrusted files (issue 17): no unwrap, expect or unchecked indexing.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::{Map, Value};

use crate::paths::relative_file_name;
use crate::rle::Rle;
use crate::types::{Annotation, Category, Dataset, Image, Segmentation};
use crate::CocoError;

/// Vertices of the polygon that stands for a VIA circle or ellipse.
pub const ELLIPSE_VERTICES: usize = 64;

/// A region read but not yet numbered: image id, category name, mask, polygon if kept,
/// extra fields.
type Pending = (u64, String, Rle, Option<Vec<f64>>, Map<String, Value>);

/// Options of the VIA import.
#[derive(Debug, Clone, Default)]
pub struct ViaOptions {
    /// Region attribute whose value names the category; `None`: every region is "ballast".
    pub category_attribute: Option<String>,
    /// Write the polygons as segmentation instead of compressed RLE.
    pub keep_polygons: bool,
    /// Take photos with an EXIF orientation as stored (their sizes unturned), for regions
    /// drawn on the stored pixels; otherwise such a photo is refused ([`crate::photo::turned`]).
    pub exif_as_stored: bool,
}

/// The polygon `[x0, y0, x1, y1, ...]` of a circle or ellipse (see the module docs).
pub fn ellipse_polygon(cx: f64, cy: f64, rx: f64, ry: f64, theta: f64) -> Vec<f64> {
    let (st, ct) = theta.sin_cos();
    let mut out = Vec::with_capacity(2 * ELLIPSE_VERTICES);
    for k in 0..ELLIPSE_VERTICES {
        let t = 2.0 * std::f64::consts::PI * k as f64 / ELLIPSE_VERTICES as f64;
        let (s, c) = t.sin_cos();
        out.push(cx + rx * c * ct - ry * s * st);
        out.push(cy + rx * c * st + ry * s * ct);
    }
    out
}

/// What [`from_via`] made of a project.
#[derive(Debug)]
pub struct ViaImport {
    /// The COCO dataset.
    pub dataset: Dataset,
    /// Regions left out because they cover no pixel (outside the image, or thinner than a
    /// pixel), each as `image '<file>', region <k>`: as annotations they would be ground truth
    /// no detection can match, lowering every recall.
    pub empty_regions: Vec<String>,
}

/// Converts a VIA project (`project`) whose images lie in `images_dir` into a COCO dataset
/// whose `file_name`s are relative to `out_dir`.
pub fn from_via(
    project: &Path,
    images_dir: &Path,
    out_dir: &Path,
    opts: &ViaOptions,
) -> Result<ViaImport, CocoError> {
    let text = std::fs::read_to_string(project).map_err(|e| CocoError::io(project, e))?;
    let root: Value = serde_json::from_str(&text).map_err(|e| CocoError::json(project, e))?;
    let Value::Object(mut root) = root else {
        return Err(CocoError::invalid(
            project,
            "expected a JSON object (a VIA project or region export)",
        ));
    };
    // A project keeps its images under `_via_img_metadata` (and their order in
    // `_via_image_id_list`); the plain export is that map itself.
    let order: Option<Vec<String>> = root
        .get("_via_image_id_list")
        .and_then(|v| v.as_array())
        .map(|a| {
            a.iter()
                .filter_map(|s| s.as_str().map(String::from))
                .collect()
        });
    let meta = match root.remove("_via_img_metadata") {
        Some(Value::Object(m)) => m,
        Some(_) => {
            return Err(CocoError::invalid(
                project,
                "_via_img_metadata is not an object",
            ))
        }
        None => root,
    };
    let keys: Vec<String> = match order {
        Some(o) if !o.is_empty() => o,
        _ => meta.keys().cloned().collect(),
    };
    // VIA lists each image once; a repeated id would convert the image (and rasterise all its
    // regions) again per repeat, a cost quadratic in the file size.
    let mut seen = std::collections::HashSet::with_capacity(keys.len());
    if let Some(dup) = keys.iter().find(|k| !seen.insert(k.as_str())) {
        return Err(CocoError::invalid(
            project,
            format!("image '{dup}' is listed twice in _via_image_id_list"),
        ));
    }
    let mut ds = Dataset::default();
    let mut cats: BTreeMap<String, u64> = BTreeMap::new();
    let mut pending: Vec<Pending> = Vec::new();
    let mut empty_regions = Vec::new();
    for key in &keys {
        let Some(entry) = meta.get(key) else {
            return Err(CocoError::invalid(
                project,
                format!("image '{key}' is listed in _via_image_id_list but has no metadata"),
            ));
        };
        let filename = entry
            .get("filename")
            .and_then(|v| v.as_str())
            .ok_or_else(|| {
                CocoError::invalid(project, format!("image '{key}': no \"filename\""))
            })?;
        let path = images_dir.join(filename);
        if !path.exists() {
            return Err(CocoError::invalid(
                project,
                format!("image '{filename}': file {} does not exist", path.display()),
            ));
        }
        let (w, h) = crate::photo::whole_size(&path)?;
        if let Some(o) = crate::photo::turned(&path).filter(|_| !opts.exif_as_stored) {
            let p = path.display();
            let jpeg = crate::photo::is_jpeg(&path);
            let turn = if jpeg {
                format!("losslessly: `exiftran -ai {p}`; or `mogrify -auto-orient {p}`")
            } else {
                format!("`mogrify -auto-orient {p}`")
            };
            return Err(CocoError::Image {
                path: p.to_string(),
                msg: format!(
                    "EXIF orientation {o}: a browser, and VIA in it, shows this photo turned, \
                     while PIL, pycocotools and torchvision read its pixels as stored, so the \
                     regions would miss the stones. Turn its pixels to match ({turn}) and \
                     check the regions in VIA again, or pass --exif-as-stored if they were \
                     drawn on it unturned"
                ),
            });
        }
        let img_id = ds.images.len() as u64 + 1;
        ds.images.push(Image {
            id: img_id,
            file_name: relative_file_name(&path, out_dir),
            width: w,
            height: h,
            extra: Map::new(),
        });
        let regions: Vec<&Value> = match entry.get("regions") {
            None | Some(Value::Null) => Vec::new(),
            Some(Value::Array(a)) => a.iter().collect(),
            // VIA 1.x stored regions as {"0": {...}, "1": {...}}.
            Some(Value::Object(o)) => {
                let mut v: Vec<(usize, &Value)> = o
                    .iter()
                    .map(|(k, v)| (k.parse::<usize>().unwrap_or(usize::MAX), v))
                    .collect();
                v.sort_by_key(|p| p.0);
                v.into_iter().map(|p| p.1).collect()
            }
            Some(_) => {
                return Err(CocoError::invalid(
                    project,
                    format!("image '{filename}': \"regions\" is not a list"),
                ))
            }
        };
        for (ri, region) in regions.iter().enumerate() {
            let at = |msg: String| {
                CocoError::invalid(project, format!("image '{filename}', region {ri}: {msg}"))
            };
            let sa = region
                .get("shape_attributes")
                .ok_or_else(|| at("no shape_attributes".into()))?;
            let shape = sa
                .get("name")
                .and_then(|v| v.as_str())
                .ok_or_else(|| at("shape_attributes has no \"name\"".into()))?;
            let num = |k: &str| -> Result<f64, CocoError> {
                sa.get(k)
                    .and_then(|v| v.as_f64())
                    .ok_or_else(|| at(format!("{shape} without numeric \"{k}\"")))
            };
            let poly: Vec<f64> = match shape {
                "polygon" | "polyline" => {
                    let xs = num_list(sa.get("all_points_x")).ok_or_else(|| at(format!("{shape} without numeric all_points_x")))?;
                    let ys = num_list(sa.get("all_points_y")).ok_or_else(|| at(format!("{shape} without numeric all_points_y")))?;
                    if xs.len() != ys.len() {
                        return Err(at(format!("{} x but {} y coordinates", xs.len(), ys.len())));
                    }
                    if xs.len() < 3 {
                        return Err(at(format!("{shape} has {} points; at least 3 are needed for an area", xs.len())));
                    }
                    xs.iter().zip(&ys).flat_map(|(&x, &y)| [x, y]).collect()
                }
                "rect" => {
                    let (x, y, rw, rh) = (num("x")?, num("y")?, num("width")?, num("height")?);
                    if rw <= 0.0 || rh <= 0.0 {
                        return Err(at(format!("rect of size {rw} x {rh} has no area")));
                    }
                    vec![x, y, x, y + rh, x + rw, y + rh, x + rw, y]
                }
                "circle" => {
                    let r = num("r")?;
                    if r <= 0.0 {
                        return Err(at(format!("circle of radius {r} has no area")));
                    }
                    ellipse_polygon(num("cx")?, num("cy")?, r, r, 0.0)
                }
                "ellipse" => {
                    let (rx, ry) = (num("rx")?, num("ry")?);
                    if rx <= 0.0 || ry <= 0.0 {
                        return Err(at(format!("ellipse with radii {rx}, {ry} has no area")));
                    }
                    let theta = sa.get("theta").and_then(|v| v.as_f64()).unwrap_or(0.0);
                    ellipse_polygon(num("cx")?, num("cy")?, rx, ry, theta)
                }
                other => return Err(at(format!("shape '{other}' has no area (supported: polygon, polyline, rect, circle, ellipse)"))),
            };
            let cat = match &opts.category_attribute {
                None => "ballast".to_string(),
                Some(attr) => {
                    let v = region.get("region_attributes").and_then(|r| r.get(attr));
                    match v {
                        Some(Value::String(s)) if !s.is_empty() => s.clone(),
                        Some(Value::Number(n)) => n.to_string(),
                        // VIA checkbox attributes: {"option": true}; take the single checked one.
                        Some(Value::Object(o)) => {
                            let on: Vec<&String> = o
                                .iter()
                                .filter(|(_, v)| v.as_bool() == Some(true))
                                .map(|(k, _)| k)
                                .collect();
                            let [one] = on.as_slice() else {
                                return Err(at(format!(
                                    "attribute '{attr}' has {} checked options, need exactly 1",
                                    on.len()
                                )));
                            };
                            (*one).clone()
                        }
                        _ => {
                            return Err(at(format!(
                                "no region attribute '{attr}' (or it is empty)"
                            )))
                        }
                    }
                }
            };
            let rle = Rle::try_from_polygons(std::slice::from_ref(&poly), h, w)
                .map_err(|e| at(e.to_string()))?;
            if rle.area() == 0 {
                empty_regions.push(format!("image '{filename}', region {ri}"));
                continue;
            }
            cats.entry(cat.clone()).or_insert(0);
            let mut extra = Map::new();
            extra.insert("via_shape".into(), Value::String(shape.to_string()));
            pending.push((img_id, cat, rle, opts.keep_polygons.then_some(poly), extra));
        }
    }
    // Categories by name, ids 1.. in name order (deterministic, never 0).
    for (i, (name, id)) in cats.iter_mut().enumerate() {
        *id = i as u64 + 1;
        ds.categories.push(Category {
            id: *id,
            name: name.clone(),
            supercategory: None,
            extra: Map::new(),
        });
    }
    for (n, (image_id, cat, rle, poly, extra)) in pending.into_iter().enumerate() {
        let seg = match poly {
            Some(p) => Segmentation::Polygons(vec![p]),
            None => Segmentation::from_rle(&rle),
        };
        ds.annotations.push(Annotation {
            id: n as u64 + 1,
            image_id,
            // Every pending region's category was entered in `cats` beside it.
            category_id: cats.get(&cat).copied().unwrap_or_default(),
            segmentation: Some(seg),
            area: Some(rle.area() as f64),
            bbox: Some(rle.bbox()),
            iscrowd: 0,
            score: None,
            extra,
        });
    }
    Ok(ViaImport {
        dataset: ds,
        empty_regions,
    })
}

fn num_list(v: Option<&Value>) -> Option<Vec<f64>> {
    v?.as_array()?.iter().map(|x| x.as_f64()).collect()
}
