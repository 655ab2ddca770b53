//! Combining and dividing COCO files: `merge` (e.g. real plus synthetic images into the
//! augmented set) and `split` (train / val / test by scene).

use std::collections::BTreeMap;
use std::path::Path;

use ballast_core::SeedKey;
#[cfg(test)]
use serde_json::json;
use serde_json::{Map, Value};

use crate::paths::{relative_file_name, resolve_file_name};
use crate::types::{Category, Dataset};
use crate::CocoError;

/// Merges datasets, each given with the folder its `file_name`s are relative to, into one
/// whose `file_name`s are relative to `out_dir`.
///
/// Ids are renumbered from 1 in input order (images, annotations), so the result depends only
/// on the order of the inputs. Categories are unified by name: the output has one category
/// per distinct name, numbered from 1 in order of first appearance. Each image records where
/// it came from in `source` (input index) and `source_id` (its old id), and each annotation
/// its old id in `source_id`: a generated dataset's ids are stable (DESIGN.md), so a merged
/// record can still be traced to the scene file and particle it was made from.
pub fn merge(inputs: &[(Dataset, &Path)], out_dir: &Path) -> Result<Dataset, CocoError> {
    let mut out = Dataset::default();
    let mut cat_by_name: BTreeMap<String, u64> = BTreeMap::new();
    for (src, (ds, dir)) in inputs.iter().enumerate() {
        let mut cat_map: BTreeMap<u64, u64> = BTreeMap::new();
        for c in &ds.categories {
            let id = match cat_by_name.get(&c.name) {
                Some(&id) => id,
                None => {
                    let id = out.categories.len() as u64 + 1;
                    cat_by_name.insert(c.name.clone(), id);
                    out.categories.push(Category { id, ..c.clone() });
                    id
                }
            };
            if cat_map.insert(c.id, id).is_some() {
                return Err(CocoError::invalid(
                    dir,
                    format!("input {src}: category id {} appears twice", c.id),
                ));
            }
        }
        let mut img_map: BTreeMap<u64, u64> = BTreeMap::new();
        for img in &ds.images {
            let id = out.images.len() as u64 + 1;
            if img_map.insert(img.id, id).is_some() {
                return Err(CocoError::invalid(
                    dir,
                    format!("input {src}: image id {} appears twice", img.id),
                ));
            }
            let mut im = img.clone();
            im.id = id;
            im.file_name = relative_file_name(&resolve_file_name(&img.file_name, dir), out_dir);
            im.extra.insert("source".into(), Value::from(src as u64));
            im.extra.insert("source_id".into(), Value::from(img.id));
            out.images.push(im);
        }
        for (ai, a) in ds.annotations.iter().enumerate() {
            let mut an = a.clone();
            an.id = out.annotations.len() as u64 + 1;
            an.extra.insert("source".into(), Value::from(src as u64));
            an.extra.insert("source_id".into(), Value::from(a.id));
            an.image_id = *img_map.get(&a.image_id).ok_or_else(|| {
                CocoError::invalid(
                    dir,
                    format!(
                        "input {src}, annotation {ai} (id {}): unknown image_id {}",
                        a.id, a.image_id
                    ),
                )
            })?;
            an.category_id = *cat_map.get(&a.category_id).ok_or_else(|| {
                CocoError::invalid(
                    dir,
                    format!(
                        "input {src}, annotation {ai} (id {}): unknown category_id {}",
                        a.id, a.category_id
                    ),
                )
            })?;
            out.annotations.push(an);
        }
        if out.info.is_none() {
            out.info = ds.info.clone();
        }
    }
    Ok(out)
}

/// The scene an image belongs to: its `scene` field if present, else its file's folder.
pub fn scene_key(img: &crate::Image) -> String {
    match img.extra.get("scene") {
        Some(Value::String(s)) => format!("scene:{s}"),
        Some(v) if !v.is_null() => format!("scene:{v}"),
        _ => {
            let p = Path::new(&img.file_name);
            format!(
                "dir:{}",
                p.parent()
                    .map(|d| d.to_string_lossy().replace('\\', "/"))
                    .unwrap_or_default()
            )
        }
    }
}

/// What [`split`] keeps together.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GroupBy {
    /// All images of one scene ([`scene_key`]: the `scene` field, else the image's folder), so
    /// no stone is seen in training and tested on under another light.
    #[default]
    Scene,
    /// Each image on its own: photographs of different places, imported from VIA or label
    /// maps, which carry no `scene` field and often share one folder.
    Image,
}

/// Train / val / test fractions.
#[derive(Debug, Clone, Copy)]
pub struct Fractions {
    /// Share of images for training.
    pub train: f64,
    /// Share for validation.
    pub val: f64,
    /// Share for testing.
    pub test: f64,
}

/// Splits `ds` (whose `file_name`s are relative to `in_dir`) into train, val and test sets
/// with `file_name`s relative to `out_dir`.
///
/// All images of one scene ([`scene_key`]) go to the same split. Scenes are shuffled with the
/// seeded generator (seed, stage "split") and assigned in that order: a scene goes to the
/// split in whose share of the image count its middle image falls, so the realised shares
/// approach the fractions as scenes get small. Deterministic for a seed.
pub fn split(
    ds: &Dataset,
    in_dir: &Path,
    out_dir: &Path,
    f: Fractions,
    by: GroupBy,
    seed: u64,
) -> Result<[Dataset; 3], CocoError> {
    let sum = f.train + f.val + f.test;
    if [f.train, f.val, f.test]
        .iter()
        .any(|&v| !(0.0..=1.0).contains(&v))
        || (sum - 1.0).abs() > 1e-6
    {
        return Err(CocoError::Invalid {
            path: "split".into(),
            msg: format!(
                "fractions train {} + val {} + test {} must each lie in [0, 1] and sum to 1",
                f.train, f.val, f.test
            ),
        });
    }
    let mut groups: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (i, img) in ds.images.iter().enumerate() {
        let key = match by {
            GroupBy::Scene => scene_key(img),
            // Zero-padded, so the map's order is the images' order.
            GroupBy::Image => format!("image:{i:020}"),
        };
        groups.entry(key).or_default().push(i);
    }
    let mut keys: Vec<&String> = groups.keys().collect();
    SeedKey::new(seed, 0, "split").rng().shuffle(&mut keys);
    let n = ds.images.len().max(1) as f64;
    let mut which = vec![0usize; ds.images.len()];
    let mut cum = 0usize;
    for k in keys {
        let g = &groups[k];
        let mid = (cum as f64 + g.len() as f64 / 2.0) / n;
        let s = if mid < f.train {
            0
        } else if mid < f.train + f.val {
            1
        } else {
            2
        };
        for &i in g {
            which[i] = s;
        }
        cum += g.len();
    }
    // A share asked for that gets no image is refused, not written as an empty file: a test
    // set of nothing evaluates to nothing without an error.
    for (s, share) in [f.train, f.val, f.test].into_iter().enumerate() {
        if share > 0.0 && !ds.images.is_empty() && !which.contains(&s) {
            let name = ["train", "val", "test"][s];
            let hint = match by {
                GroupBy::Scene => {
                    " (by their scene field, else their folder); --by image splits images one by one"
                }
                GroupBy::Image => "",
            };
            return Err(CocoError::Invalid {
                path: "split".into(),
                msg: format!(
                    "no image went to {name} ({name} {share}): the {} images form {} groups{hint}",
                    ds.images.len(),
                    groups.len()
                ),
            });
        }
    }
    let mut out: [Dataset; 3] = Default::default();
    let mut img_split: BTreeMap<u64, usize> = BTreeMap::new();
    for (i, img) in ds.images.iter().enumerate() {
        let mut im = img.clone();
        im.file_name = relative_file_name(&resolve_file_name(&img.file_name, in_dir), out_dir);
        img_split.insert(img.id, which[i]);
        out[which[i]].images.push(im);
    }
    for (ai, a) in ds.annotations.iter().enumerate() {
        let s = *img_split.get(&a.image_id).ok_or_else(|| {
            CocoError::invalid(
                in_dir,
                format!(
                    "annotation {ai} (id {}): unknown image_id {}",
                    a.id, a.image_id
                ),
            )
        })?;
        out[s].annotations.push(a.clone());
    }
    for (s, o) in out.iter_mut().enumerate() {
        o.categories = ds.categories.clone();
        o.info = ds.info.clone();
        o.licenses = ds.licenses.clone();
        let mut extra = Map::new();
        extra.insert("split".into(), Value::from(["train", "val", "test"][s]));
        o.extra = extra;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Image;

    fn img(file_name: &str, scene: Option<Value>) -> Image {
        let mut extra = Map::new();
        if let Some(s) = scene {
            extra.insert("scene".into(), s);
        }
        Image {
            id: 1,
            file_name: file_name.into(),
            width: 1,
            height: 1,
            extra,
        }
    }

    fn photos(n: u64) -> Dataset {
        Dataset {
            images: (0..n)
                .map(|i| Image {
                    id: i + 1,
                    ..img(&format!("photos/p{i}.jpg"), None)
                })
                .collect(),
            ..Dataset::default()
        }
    }

    #[test]
    fn photos_of_one_folder_split_by_image_and_an_empty_share_is_refused() {
        let f = Fractions {
            train: 0.7,
            val: 0.0,
            test: 0.3,
        };
        let ds = photos(10);
        let (a, b) = (Path::new("."), Path::new("."));
        // One folder, no scene field: one group, so the test share would be empty.
        let e = split(&ds, a, b, f, GroupBy::Scene, 0)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("no image went to test") && e.contains("10 images form 1 groups"),
            "{e}"
        );
        assert!(e.contains("--by image"), "{e}");
        let [train, val, test] = split(&ds, a, b, f, GroupBy::Image, 0).unwrap();
        assert_eq!(
            (train.images.len(), val.images.len(), test.images.len()),
            (7, 0, 3)
        );
        // Deterministic for a seed, and another seed draws other images.
        let again = split(&ds, a, b, f, GroupBy::Image, 0).unwrap();
        assert_eq!(again[2].images, test.images);
        let other = (1..20)
            .map(|s| {
                split(&ds, a, b, f, GroupBy::Image, s).unwrap()[2]
                    .images
                    .clone()
            })
            .any(|t| t != test.images);
        assert!(other);
    }

    #[test]
    fn scene_is_the_scene_field_else_the_image_folder() {
        assert_eq!(scene_key(&img("a/b/x.png", Some(json!("s7")))), "scene:s7");
        assert_eq!(scene_key(&img("a/b/x.png", Some(json!(7)))), "scene:7");
        assert_eq!(
            scene_key(&img("a/b/x.png", None)),
            scene_key(&img("a/b/y.png", None))
        );
        assert_ne!(
            scene_key(&img("a/b/x.png", None)),
            scene_key(&img("a/c/x.png", None))
        );
    }
}
