//! Ultralytics YOLO segmentation export: one `labels/<name>.txt` per image with a line
//! `class x1 y1 x2 y2 ...` per instance (coordinates normalised by image width and height),
//! plus `data.yaml`.
//!
//! The polygon is the outer contour of the mask's largest 8-connected component, traced with
//! Moore-neighbour following (written here: a dozen lines, and the only contour tracers in
//! crates.io come with image-processing stacks far larger than this crate). Vertices are
//! pixel centres (x + 0.5, y + 0.5) of the boundary pixels, with collinear runs collapsed.

use std::collections::VecDeque;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::paths::resolve_file_name;
use crate::types::Dataset;
use crate::CocoError;

/// Clockwise neighbour order in image coordinates (y down), starting west.
const NBRS: [(i64, i64); 8] = [
    (-1, 0),
    (-1, -1),
    (0, -1),
    (1, -1),
    (1, 0),
    (1, 1),
    (0, 1),
    (-1, 1),
];

/// The largest 8-connected component of a row-major mask (ties: the first in raster order),
/// as a row-major 0/1 mask; all zero for an empty mask.
pub fn largest_component(mask: &[u8], w: u32, h: u32) -> Vec<u8> {
    let (w, h) = (w as usize, h as usize);
    let mut label = vec![0u32; w * h];
    let (mut best, mut best_n, mut next) = (0u32, 0usize, 0u32);
    let mut q = VecDeque::new();
    for start in 0..w * h {
        if mask[start] == 0 || label[start] != 0 {
            continue;
        }
        next += 1;
        label[start] = next;
        q.push_back(start);
        let mut n = 0usize;
        while let Some(p) = q.pop_front() {
            n += 1;
            let (x, y) = ((p % w) as i64, (p / w) as i64);
            for (dx, dy) in NBRS {
                let (nx, ny) = (x + dx, y + dy);
                if nx >= 0 && ny >= 0 && (nx as usize) < w && (ny as usize) < h {
                    let np = ny as usize * w + nx as usize;
                    if mask[np] != 0 && label[np] == 0 {
                        label[np] = next;
                        q.push_back(np);
                    }
                }
            }
        }
        if n > best_n {
            best_n = n;
            best = next;
        }
    }
    label
        .iter()
        .map(|&l| u8::from(l != 0 && l == best))
        .collect()
}

/// Outer boundary pixels of the (single, 8-connected) component in `mask`, clockwise from its
/// top-left pixel; empty for an empty mask.
pub fn trace_outer(mask: &[u8], w: u32, h: u32) -> Vec<(u32, u32)> {
    let (wi, hi) = (w as i64, h as i64);
    let fg =
        |x: i64, y: i64| x >= 0 && y >= 0 && x < wi && y < hi && mask[(y * wi + x) as usize] != 0;
    let Some(start) = mask.iter().position(|&v| v != 0) else {
        return Vec::new();
    };
    let s = ((start as i64) % wi, (start as i64) / wi);
    let mut out = vec![s];
    // Enter the start pixel from the west (background: it is the first in raster order).
    let (mut cur, mut back) = (s, (s.0 - 1, s.1));
    let mut second: Option<(i64, i64)> = None;
    let limit = 4 * (w as usize) * (h as usize) + 16;
    for _ in 0..limit {
        let k = NBRS
            .iter()
            .position(|&(dx, dy)| (cur.0 + dx, cur.1 + dy) == back)
            .expect("backtrack is a neighbour");
        let mut found = None;
        for i in 1..=8 {
            let idx = (k + i) % 8;
            let p = (cur.0 + NBRS[idx].0, cur.1 + NBRS[idx].1);
            if fg(p.0, p.1) {
                let b = NBRS[(idx + 7) % 8];
                found = Some((p, (cur.0 + b.0, cur.1 + b.1)));
                break;
            }
        }
        let Some((next, nb)) = found else {
            break; // a single pixel
        };
        // Jacob's criterion: stop on leaving the start the same way as the first time.
        if cur == s && second == Some(next) {
            break;
        }
        if second.is_none() {
            second = Some(next);
        }
        out.push(next);
        cur = next;
        back = nb;
    }
    if out.len() > 1 && out.last() == Some(&s) {
        out.pop();
    }
    out.into_iter().map(|(x, y)| (x as u32, y as u32)).collect()
}

/// The polygon `[x0, y0, ...]` (pixel units, pixel centres) of the mask's largest component's
/// outer contour, with collinear vertices removed.
pub fn mask_polygon(mask: &[u8], w: u32, h: u32) -> Vec<f64> {
    let comp = largest_component(mask, w, h);
    let pts = trace_outer(&comp, w, h);
    let n = pts.len();
    let mut out = Vec::new();
    for i in 0..n {
        if n > 2 {
            let (p, c, q) = (pts[(i + n - 1) % n], pts[i], pts[(i + 1) % n]);
            let d1 = (c.0 as i64 - p.0 as i64, c.1 as i64 - p.1 as i64);
            let d2 = (q.0 as i64 - c.0 as i64, q.1 as i64 - c.1 as i64);
            if d1 == d2 {
                continue;
            }
        }
        out.push(pts[i].0 as f64 + 0.5);
        out.push(pts[i].1 as f64 + 0.5);
    }
    out
}

/// What [`to_yolo`] wrote.
#[derive(Debug, Clone, Default)]
pub struct YoloSummary {
    /// Label files written.
    pub label_files: usize,
    /// Instance lines written.
    pub instances: usize,
    /// Images linked or copied into `images/`.
    pub images_copied: usize,
    /// Images whose file was not found (labels are still written).
    pub images_missing: Vec<String>,
    /// Crowd regions (`iscrowd` 1) left out: they mark areas to ignore, not objects, and YOLO
    /// labels have no way to say so (Ultralytics' own COCO converter skips them too).
    pub crowd_skipped: usize,
}

/// The label-file stem of an image: its id and file stem, so images from different scene
/// folders with equal names (`rgb_sun.png`) stay apart.
pub fn label_stem(id: u64, file_name: &str) -> String {
    let stem = Path::new(file_name)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    format!("{id:06}_{stem}")
}

/// Writes `out/labels/*.txt`, `out/images/*` (hard links, or copies) and `out/data.yaml` for
/// `ds`, whose `file_name`s are relative to `in_dir`. Class indices are the categories in
/// ascending id order, from 0. `data.yaml` then names the same images for training and
/// validation: [`to_yolo_splits`] with a held-out set is what to train with.
pub fn to_yolo(ds: &Dataset, in_dir: &Path, out: &Path) -> Result<YoloSummary, CocoError> {
    Ok(to_yolo_splits(&[("", ds, in_dir)], out)?.remove(0))
}

/// The classes of `ds`: (category id, name) in ascending id order; index = YOLO class.
fn classes(ds: &Dataset) -> Vec<(u64, &str)> {
    let mut cats: Vec<(u64, &str)> = ds
        .categories
        .iter()
        .map(|c| (c.id, c.name.as_str()))
        .collect();
    cats.sort();
    cats
}

/// As [`to_yolo`] for named splits (`("train", ds, in_dir)`, `("val", ...)`): each into
/// `out/images/<name>` and `out/labels/<name>`, with `data.yaml`'s `train:` the first and `val:`
/// the second (Ultralytics' layout); a split named `""` writes `images/` and `labels/`
/// themselves. The splits must have the same categories (one class list). An `out` that
/// already holds images or labels is refused: a file left from another export would join this
/// one.
pub fn to_yolo_splits(
    splits: &[(&str, &Dataset, &Path)],
    out: &Path,
) -> Result<Vec<YoloSummary>, CocoError> {
    let Some(&(_, first, _)) = splits.first() else {
        return Err(CocoError::invalid(out, "no dataset to export"));
    };
    let cats = classes(first);
    for (name, ds, dir) in splits {
        if classes(ds) != cats {
            return Err(CocoError::invalid(
                dir,
                format!(
                    "the {name} set's categories {:?} are not the {} set's {cats:?}: one class list \
                     serves both",
                    classes(ds),
                    splits[0].0
                ),
            ));
        }
    }
    for d in ["labels", "images"] {
        let p = out.join(d);
        if std::fs::read_dir(&p).is_ok_and(|mut e| e.next().is_some()) {
            return Err(CocoError::invalid(
                &p,
                "holds an earlier export; remove it or name another --out",
            ));
        }
    }
    let mut sums = Vec::new();
    for (name, ds, in_dir) in splits {
        match export_split(ds, in_dir, out, name, &cats) {
            Ok(s) => sums.push(s),
            Err(e) => {
                // They were empty or absent: leaving a part-export would refuse the rerun.
                for d in ["labels", "images"] {
                    let _ = std::fs::remove_dir_all(out.join(d));
                }
                return Err(e);
            }
        }
    }
    let mut yaml = String::new();
    let abs = crate::paths::normalise(out);
    writeln!(
        yaml,
        "# Ultralytics YOLO segmentation dataset written by ballast-synth coco to-yolo"
    )
    .expect("string");
    writeln!(yaml, "path: {}", yaml_str(&abs.to_string_lossy())).expect("string");
    let folder = |name: &str| {
        if name.is_empty() {
            "images".to_string()
        } else {
            format!("images/{name}")
        }
    };
    let train = folder(splits[0].0);
    let val = splits.get(1).map_or(train.clone(), |s| folder(s.0));
    // Folder names of this function's own making, plain YAML as they are.
    writeln!(yaml, "train: {train}\nval: {val}\nnames:").expect("string");
    for (i, (_, name)) in cats.iter().enumerate() {
        writeln!(yaml, "  {i}: {}", yaml_str(name)).expect("string");
    }
    let yf = out.join("data.yaml");
    std::fs::write(&yf, yaml).map_err(|e| CocoError::io(&yf, e))?;
    Ok(sums)
}

/// One split's labels and images, under `out/{labels,images}/<name>`.
fn export_split(
    ds: &Dataset,
    in_dir: &Path,
    out: &Path,
    name: &str,
    cats: &[(u64, &str)],
) -> Result<YoloSummary, CocoError> {
    let labels = out.join("labels").join(name);
    let images = out.join("images").join(name);
    for d in [&labels, &images] {
        std::fs::create_dir_all(d).map_err(|e| CocoError::io(d, e))?;
    }
    let mut sum = YoloSummary::default();
    for img in &ds.images {
        let stem = label_stem(img.id, &img.file_name);
        let mut text = String::new();
        for (ai, a) in ds
            .annotations
            .iter()
            .enumerate()
            .filter(|(_, a)| a.image_id == img.id)
        {
            let Some(cls) = cats.iter().position(|c| c.0 == a.category_id) else {
                return Err(CocoError::invalid(
                    in_dir,
                    format!(
                        "annotation {ai} (id {}): unknown category_id {}",
                        a.id, a.category_id
                    ),
                ));
            };
            if a.iscrowd != 0 {
                sum.crowd_skipped += 1;
                continue;
            }
            let Some(seg) = &a.segmentation else { continue };
            let rle = seg.to_rle(img.width, img.height).map_err(|e| {
                CocoError::invalid(in_dir, format!("annotation {ai} (id {}): {e}", a.id))
            })?;
            let poly = mask_polygon(&rle.to_mask(), img.width, img.height);
            if poly.len() < 6 {
                continue; // YOLO needs an area; one- and two-pixel masks have none.
            }
            write!(text, "{cls}").expect("string");
            for p in poly.chunks(2) {
                write!(
                    text,
                    " {:.6} {:.6}",
                    p[0] / img.width as f64,
                    p[1] / img.height as f64
                )
                .expect("string");
            }
            text.push('\n');
            sum.instances += 1;
        }
        let lf = labels.join(format!("{stem}.txt"));
        std::fs::write(&lf, text).map_err(|e| CocoError::io(&lf, e))?;
        sum.label_files += 1;
        let src = resolve_file_name(&img.file_name, in_dir);
        let ext = src
            .extension()
            .map(|e| e.to_string_lossy().into_owned())
            .unwrap_or_else(|| "png".into());
        let dst: PathBuf = images.join(format!("{stem}.{ext}"));
        if src.exists() {
            let _ = std::fs::remove_file(&dst);
            if std::fs::hard_link(&src, &dst).is_err() {
                std::fs::copy(&src, &dst).map_err(|e| CocoError::io(&dst, e))?;
            }
            sum.images_copied += 1;
        } else {
            sum.images_missing.push(src.display().to_string());
        }
    }
    // Ultralytics skips a label file without its image: with none found, the export trains on
    // nothing, so it is an error, not a warning (images are looked for from `in_dir`).
    if sum.images_copied == 0 {
        if let Some(first) = sum.images_missing.first() {
            return Err(CocoError::invalid(
                in_dir,
                format!(
                    "none of the {} images of the {} set is there ({first} is not); its \
                     file_names are read from this folder",
                    ds.images.len(),
                    if name.is_empty() { "exported" } else { name }
                ),
            ));
        }
    }
    Ok(sum)
}

fn yaml_str(s: &str) -> String {
    format!("'{}'", s.replace('\'', "''"))
}

/// Reads a YOLO segmentation label file: (class, polygon in pixel units) per line.
pub fn read_yolo_labels(path: &Path, w: u32, h: u32) -> Result<Vec<(usize, Vec<f64>)>, CocoError> {
    let text = std::fs::read_to_string(path).map_err(|e| CocoError::io(path, e))?;
    let mut out = Vec::new();
    for (ln, line) in text.lines().enumerate() {
        let mut it = line.split_whitespace();
        let Some(c) = it.next() else { continue };
        let bad = || CocoError::invalid(path, format!("line {}: not `class x y x y ...`", ln + 1));
        let cls: usize = c.parse().map_err(|_| bad())?;
        let v: Vec<f64> = it
            .map(|s| s.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| bad())?;
        if v.len() < 6 || !v.len().is_multiple_of(2) {
            return Err(bad());
        }
        let poly = v
            .chunks(2)
            .flat_map(|p| [p[0] * w as f64, p[1] * h as f64])
            .collect();
        out.push((cls, poly));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contour_of_a_rectangle_is_its_four_corner_pixels() {
        let (w, h) = (8u32, 6u32);
        let m: Vec<u8> = (0..w * h)
            .map(|i| u8::from((2..6).contains(&(i % w)) && (1..4).contains(&(i / w))))
            .collect();
        let p = mask_polygon(&m, w, h);
        assert_eq!(p, vec![2.5, 1.5, 5.5, 1.5, 5.5, 3.5, 2.5, 3.5]);
    }

    #[test]
    fn contour_visits_every_boundary_pixel_of_a_thin_shape() {
        // A two-pixel line and an L shape: tracing must terminate and cover the pixels.
        let m = vec![1u8, 1, 0, 0];
        assert_eq!(trace_outer(&m, 2, 2), vec![(0, 0), (1, 0)]);
        let l = vec![1u8, 0, 0, 1, 0, 0, 1, 1, 1];
        let t = trace_outer(&l, 3, 3);
        for p in [(0, 0), (0, 1), (0, 2), (1, 2), (2, 2)] {
            assert!(t.contains(&p), "{p:?} missing from {t:?}");
        }
    }

    #[test]
    fn largest_component_is_kept() {
        let m = vec![1u8, 0, 0, 0, 0, 1, 0, 1, 1];
        let c = largest_component(&m, 3, 3);
        assert_eq!(c, vec![0, 0, 0, 0, 0, 1, 0, 1, 1]);
    }
}
