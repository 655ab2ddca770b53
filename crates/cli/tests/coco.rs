//! `ballast-synth coco ...` end to end: VIA import (checked against pycocotools), label-map
//! round trips, merge + split bookkeeping, YOLO export read back, stats, and bad input.

mod common;

use common::{bin, python};

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use ballast_coco::labelmap::{label_map_of_image, read_label_map, write_tiff_u32, LabelMap};
use ballast_coco::paths::resolve_file_name;
use ballast_coco::yolo::{label_stem, mask_polygon, read_yolo_labels};
use ballast_coco::{Dataset, Rle};
use serde_json::{json, Value};

fn run_ok(args: &[&str]) -> Output {
    let out = bin().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn run_err(args: &[&str]) -> String {
    let out = bin().args(args).output().unwrap();
    assert!(!out.status.success(), "{args:?} should fail");
    let e = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!e.contains("panicked"), "{e}");
    e
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn write_png(path: &Path, w: u32, h: u32) {
    image::RgbImage::from_pixel(w, h, image::Rgb([90, 90, 90]))
        .save(path)
        .unwrap();
}

/// A black `w` x `h` JPEG.
fn jpeg(w: u32, h: u32) -> Vec<u8> {
    let mut jpg = std::io::Cursor::new(Vec::new());
    image::RgbImage::new(w, h)
        .write_to(&mut jpg, image::ImageFormat::Jpeg)
        .unwrap();
    jpg.into_inner()
}

/// A `w` x `h` JPEG as a phone stores a photo taken sideways: EXIF orientation 6 (shown
/// turned a quarter clockwise).
fn sideways_jpeg(w: u32, h: u32) -> Vec<u8> {
    let jpg = jpeg(w, h);
    let app1: &[u8] = b"Exif\0\0MM\0*\0\0\0\x08\0\x01\x01\x12\0\x03\0\0\0\x01\0\x06\0\0\0\0\0\0";
    let mut out = jpg[..2].to_vec();
    out.extend_from_slice(&[0xFF, 0xE1, 0, app1.len() as u8 + 2]);
    out.extend_from_slice(app1);
    out.extend_from_slice(&jpg[2..]);
    out
}

/// A VIA 2.x project over two images with every region shape, categories in attribute "type".
fn via_fixture(dir: &Path) -> PathBuf {
    let imgs = dir.join("imgs");
    std::fs::create_dir_all(&imgs).unwrap();
    write_png(&imgs.join("a.png"), 64, 48);
    write_png(&imgs.join("b.png"), 50, 71);
    let project = json!({
        "_via_settings": {"project": {"name": "fixture"}},
        "_via_img_metadata": {
            "a.png1234": {"filename": "a.png", "size": 1234, "file_attributes": {}, "regions": [
                {"shape_attributes": {"name": "polygon", "all_points_x": [3, 30.5, 20, 4.2], "all_points_y": [2, 5, 40.7, 30]},
                 "region_attributes": {"type": "ballast"}},
                {"shape_attributes": {"name": "polyline", "all_points_x": [40, 60, 62, 45, 41], "all_points_y": [10, 12, 30, 33, 20]},
                 "region_attributes": {"type": "ballast"}},
                {"shape_attributes": {"name": "rect", "x": 10, "y": 30, "width": 17.5, "height": 12},
                 "region_attributes": {"type": "fines"}}
            ]},
            "b.png99": {"filename": "b.png", "size": 99, "file_attributes": {}, "regions": [
                {"shape_attributes": {"name": "circle", "cx": 20.3, "cy": 25, "r": 11},
                 "region_attributes": {"type": "ballast"}},
                {"shape_attributes": {"name": "ellipse", "cx": 30, "cy": 50, "rx": 15, "ry": 7, "theta": 0.6},
                 "region_attributes": {"type": "sleeper"}},
                {"shape_attributes": {"name": "circle", "cx": 48, "cy": 2, "r": 6},
                 "region_attributes": {"type": "ballast"}}
            ]}
        },
        "_via_image_id_list": ["a.png1234", "b.png99"],
        "_via_attributes": {"region": {}, "file": {}}
    });
    let p = dir.join("project.json");
    std::fs::write(&p, serde_json::to_string_pretty(&project).unwrap()).unwrap();
    p
}

/// `coco from-via` of the fixture's project (categories in attribute "type") into `out`.
fn from_via_fixture(dir: &Path, project: &Path, out: &Path) -> Output {
    run_ok(&[
        "coco",
        "from-via",
        s(project),
        "--images",
        s(&dir.join("imgs")),
        "--category-attribute",
        "type",
        "--out",
        s(out),
    ])
}

#[test]
fn via_project_with_every_shape_matches_pycocotools_rasterisation() {
    let dir = tempfile::tempdir().unwrap();
    let project = via_fixture(dir.path());
    let out = dir.path().join("out/coco.json");
    from_via_fixture(dir.path(), &project, &out);
    let ds = Dataset::load(&out).unwrap();
    assert_eq!(ds.images.len(), 2);
    assert_eq!((ds.images[0].width, ds.images[0].height), (64, 48));
    assert_eq!((ds.images[1].width, ds.images[1].height), (50, 71));
    // file_name is relative to the COCO file's folder and resolves to the image.
    for img in &ds.images {
        assert!(
            resolve_file_name(&img.file_name, out.parent().unwrap()).exists(),
            "{}",
            img.file_name
        );
    }
    let names: Vec<&str> = ds.categories.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["ballast", "fines", "sleeper"]);
    assert_eq!(ds.annotations.len(), 6);
    assert!(ds
        .annotations
        .iter()
        .all(|a| a.area.unwrap() > 0.0 && a.category_id >= 1));
    let Some(py) = python("pycocotools interop") else {
        return;
    };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/via_check.py");
    let o = Command::new(py)
        .arg(script)
        .arg(&project)
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "via_check: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["checked"], 6);
}

#[test]
fn via_regions_that_cover_no_pixel_are_left_out_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let project = via_fixture(dir.path());
    // Image a.png (64 x 48) gains a rectangle beyond its right edge and a polygon thinner
    // than a pixel, each of a category no other region has.
    let mut v: Value = serde_json::from_slice(&std::fs::read(&project).unwrap()).unwrap();
    let regions = v["_via_img_metadata"]["a.png1234"]["regions"]
        .as_array_mut()
        .unwrap();
    regions.push(
        json!({"shape_attributes": {"name": "rect", "x": 70, "y": 5, "width": 8, "height": 8},
        "region_attributes": {"type": "outside"}}),
    );
    regions.push(json!({"shape_attributes": {"name": "polygon", "all_points_x": [5, 30, 30.2], "all_points_y": [5.1, 5.2, 5.3]},
        "region_attributes": {"type": "sliver"}}));
    std::fs::write(&project, v.to_string()).unwrap();
    let out = dir.path().join("out/coco.json");
    let o = from_via_fixture(dir.path(), &project, &out);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("warning: 2 region(s) cover no pixel")
            && err.contains("e.g. image 'a.png', region 3"),
        "{err}"
    );
    let ds = Dataset::load(&out).unwrap();
    assert_eq!(ds.annotations.len(), 6, "the fixture's six, no empty one");
    assert!(ds.annotations.iter().all(|a| a.area.unwrap() > 0.0));
    let names: Vec<&str> = ds.categories.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["ballast", "fines", "sleeper"]);
}

#[test]
fn via_bad_input_names_the_file_and_the_region_or_image() {
    let dir = tempfile::tempdir().unwrap();
    let project = via_fixture(dir.path());
    let imgs = dir.path().join("imgs");
    let out = dir.path().join("o.json");
    let via_err = |project: &Path| {
        run_err(&[
            "coco",
            "from-via",
            s(project),
            "--images",
            s(&imgs),
            "--out",
            s(&out),
        ])
    };
    // Malformed JSON: file and line.
    let bad = dir.path().join("broken.json");
    std::fs::write(
        &bad,
        "{\n  \"a.png1\": {\n    \"filename\": \"a.png\",,\n  }\n}\n",
    )
    .unwrap();
    let e = via_err(&bad);
    assert!(e.contains("broken.json") && e.contains("line 3"), "{e}");
    // A polygon with two points: file, image and region index.
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(&project).unwrap()).unwrap();
    v["_via_img_metadata"]["b.png99"]["regions"][1]["shape_attributes"] =
        json!({"name": "polygon", "all_points_x": [1, 5], "all_points_y": [1, 9]});
    let two = dir.path().join("two.json");
    std::fs::write(&two, v.to_string()).unwrap();
    let e = via_err(&two);
    assert!(
        e.contains("two.json")
            && e.contains("'b.png'")
            && e.contains("region 1")
            && e.contains("2 points"),
        "{e}"
    );
    // A phone photo stored sideways (EXIF orientation 6): VIA in a browser shows it turned,
    // the Python readers do not, so it is refused with the remedy.
    std::fs::write(imgs.join("b.jpg"), sideways_jpeg(50, 71)).unwrap();
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(&project).unwrap()).unwrap();
    v["_via_img_metadata"]["b.png99"]["filename"] = json!("b.jpg");
    let sideways = dir.path().join("sideways.json");
    std::fs::write(&sideways, v.to_string()).unwrap();
    let e = via_err(&sideways);
    assert!(
        e.contains("b.jpg") && e.contains("EXIF orientation 6") && e.contains("exiftran -ai"),
        "{e}"
    );
    // ... unless its regions were drawn on it as stored.
    run_ok(&[
        "coco",
        "from-via",
        s(&sideways),
        "--images",
        s(&imgs),
        "--exif-as-stored",
        "--out",
        s(&out),
    ]);
    let ds = Dataset::load(&out).unwrap();
    assert_eq!((ds.images[1].width, ds.images[1].height), (50, 71));
    // An image cut short (an interrupted copy): its header gives a size, but it is refused.
    let whole = std::fs::read(imgs.join("b.png")).unwrap();
    std::fs::write(imgs.join("b.png"), &whole[..50]).unwrap();
    let e = via_err(&project);
    assert!(e.contains("b.png") && e.contains("cut short"), "{e}");
    // A missing image file.
    std::fs::remove_file(imgs.join("b.png")).unwrap();
    let e = via_err(&project);
    assert!(
        e.contains("project.json") && e.contains("b.png") && e.contains("does not exist"),
        "{e}"
    );
    // A region without the category attribute.
    write_png(&imgs.join("b.png"), 50, 71);
    let e = run_err(&[
        "coco",
        "from-via",
        s(&project),
        "--images",
        s(&imgs),
        "--category-attribute",
        "kind",
        "--out",
        s(&out),
    ]);
    assert!(e.contains("region 0") && e.contains("'kind'"), "{e}");
}

fn label_pattern(w: u32, h: u32, scale: u32) -> Vec<u32> {
    (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            // Blobs with holes, touching neighbours and ids that need the full bit depth.
            let cell = (x / 9) + 7 * (y / 7);
            if (x % 9 == 0 && y % 3 == 0) || (x * 3 + y) % 11 == 0 {
                0
            } else {
                (cell + 1) * scale
            }
        })
        .collect()
}

#[test]
fn label_maps_of_8_16_32_bit_round_trip_through_coco() {
    let dir = tempfile::tempdir().unwrap();
    let maps = dir.path().join("maps");
    std::fs::create_dir_all(&maps).unwrap();
    let (w, h) = (61u32, 43u32);
    let l8 = label_pattern(w, h, 3);
    image::GrayImage::from_raw(w, h, l8.iter().map(|&v| v as u8).collect())
        .unwrap()
        .save(maps.join("a_8bit.png"))
        .unwrap();
    let l16 = label_pattern(w, h, 1000);
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(
        w,
        h,
        l16.iter().map(|&v| v as u16).collect(),
    )
    .unwrap()
    .save(maps.join("b_16bit.png"))
    .unwrap();
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(
        w,
        h,
        l16.iter().map(|&v| v as u16).collect(),
    )
    .unwrap()
    .save(maps.join("c_16bit.tif"))
    .unwrap();
    let l32 = label_pattern(w, h, 100_003);
    write_tiff_u32(
        &maps.join("d_32bit.tif"),
        &LabelMap {
            w,
            h,
            ids: l32.clone(),
        },
    )
    .unwrap();
    let lrgba = label_pattern(w, h, 70_001);
    image::RgbaImage::from_fn(w, h, |x, y| {
        let v = lrgba[(y * w + x) as usize];
        image::Rgba([v as u8, (v >> 8) as u8, (v >> 16) as u8, 255])
    })
    .save(maps.join("e_rgba.png"))
    .unwrap();
    let out = dir.path().join("coco.json");
    run_ok(&["coco", "from-masks", s(&maps), "--out", s(&out)]);
    let ds = Dataset::load(&out).unwrap();
    let expected = [&l8, &l16, &l16, &l32, &lrgba];
    assert_eq!(ds.images.len(), 5);
    for (img, want) in ds.images.iter().zip(expected) {
        let back = label_map_of_image(&ds, img.id).unwrap();
        assert_eq!(&back.ids, want, "{}", img.file_name);
        // The file itself decodes to the same ids (the reader is what from-masks used).
        let src = resolve_file_name(&img.file_name, dir.path());
        assert_eq!(&read_label_map(&src).unwrap().ids, want);
    }
    let distinct = |v: &Vec<u32>| {
        v.iter()
            .filter(|&&x| x != 0)
            .collect::<std::collections::BTreeSet<_>>()
            .len()
    };
    assert_eq!(
        ds.annotations.len(),
        expected.iter().map(|v| distinct(v)).sum::<usize>()
    );
}

/// A COCO file in `dir` with `n_scenes` scenes of two images each (`scene` field), images on
/// disk under `dir/img/<scene>/`.
fn scene_dataset(dir: &Path, tag: &str, n_scenes: usize, cat_names: &[&str]) -> PathBuf {
    let mut images = Vec::new();
    let mut anns = Vec::new();
    for sc in 0..n_scenes {
        for v in 0..2 {
            let rel = format!("img/{tag}{sc}/view{v}.png");
            std::fs::create_dir_all(dir.join(format!("img/{tag}{sc}"))).unwrap();
            write_png(&dir.join(&rel), 40, 30);
            let id = 100 + images.len() as u64;
            images.push(json!({"id": id, "file_name": rel, "width": 40, "height": 30, "scene": format!("{tag}{sc}")}));
            for k in 0..(1 + (sc + v) % 3) {
                let rle = Rle::from_fn(40, 30, |x, y| {
                    x >= 3 * k as u32 && x < 3 * k as u32 + 5 && y > 4 && y < 20
                });
                anns.push(json!({"id": 7 + anns.len(), "image_id": id, "category_id": 10 + (k % cat_names.len()),
                    "segmentation": {"size": [30, 40], "counts": rle.to_string_counts()},
                    "area": rle.area() as f64, "bbox": rle.bbox(), "iscrowd": 0, "particle_id": k + 1}));
            }
        }
    }
    let cats: Vec<Value> = cat_names
        .iter()
        .enumerate()
        .map(|(i, n)| json!({"id": 10 + i, "name": n}))
        .collect();
    let p = dir.join(format!("{tag}.json"));
    std::fs::write(
        &p,
        json!({"images": images, "annotations": anns, "categories": cats}).to_string(),
    )
    .unwrap();
    p
}

/// A file whose categories start at 0 (some exporters' convention) trains its first class as
/// torchvision's background; `coco merge` of that one file renumbers them from 1, the
/// annotations with them.
#[test]
fn merge_of_one_file_renumbers_its_categories_from_one() {
    let dir = tempfile::tempdir().unwrap();
    let a = scene_dataset(dir.path(), "z", 2, &["ballast", "fines"]);
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(&a).unwrap()).unwrap();
    // Ids 10 and 11 become 0 and 11: one at zero, one left where it was.
    for c in v["categories"].as_array_mut().unwrap() {
        if c["id"] == 10 {
            c["id"] = json!(0);
        }
    }
    for an in v["annotations"].as_array_mut().unwrap() {
        if an["category_id"] == 10 {
            an["category_id"] = json!(0);
        }
    }
    std::fs::write(&a, v.to_string()).unwrap();
    let out = dir.path().join("renumbered.json");
    run_ok(&["coco", "merge", s(&a), "--out", s(&out)]);
    let (before, after) = (Dataset::load(&a).unwrap(), Dataset::load(&out).unwrap());
    let ids: Vec<(u64, &str)> = after
        .categories
        .iter()
        .map(|c| (c.id, c.name.as_str()))
        .collect();
    assert_eq!(ids, [(1, "ballast"), (2, "fines")]);
    assert_eq!(after.annotations.len(), before.annotations.len());
    for (b, n) in before.annotations.iter().zip(&after.annotations) {
        assert_eq!(n.category_id, if b.category_id == 0 { 1 } else { 2 });
        assert_eq!(n.segmentation, b.segmentation);
    }
    for img in &after.images {
        assert!(resolve_file_name(&img.file_name, dir.path()).exists());
    }
}

#[test]
fn merge_then_split_keeps_every_annotation_once_with_unique_ids_and_valid_paths() {
    let dir = tempfile::tempdir().unwrap();
    let real_dir = dir.path().join("real");
    let syn_dir = dir.path().join("synthetic");
    let a = scene_dataset(&real_dir, "r", 3, &["ballast"]);
    let b = scene_dataset(&syn_dir, "s", 9, &["sleeper", "ballast"]);
    let merged = dir.path().join("aug/merged.json");
    run_ok(&["coco", "merge", s(&a), s(&b), "--out", s(&merged)]);
    let m = Dataset::load(&merged).unwrap();
    let (da, db) = (Dataset::load(&a).unwrap(), Dataset::load(&b).unwrap());
    assert_eq!(m.images.len(), da.images.len() + db.images.len());
    assert_eq!(
        m.annotations.len(),
        da.annotations.len() + db.annotations.len()
    );
    let names: Vec<&str> = m.categories.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["ballast", "sleeper"], "categories unified by name");
    // Every merged record names the input and the id it had there.
    for (i, mi) in m.images.iter().enumerate() {
        let src = if i < da.images.len() {
            &da.images[i]
        } else {
            &db.images[i - da.images.len()]
        };
        assert_eq!(mi.extra["source"], u64::from(i >= da.images.len()));
        assert_eq!(mi.extra["source_id"], src.id);
    }
    for (i, ma) in m.annotations.iter().enumerate() {
        let n = da.annotations.len();
        let src = if i < n {
            &da.annotations[i]
        } else {
            &db.annotations[i - n]
        };
        assert_eq!(ma.extra["source"], u64::from(i >= n));
        assert_eq!(ma.extra["source_id"], src.id);
    }
    // The 'ballast' annotations of input b keep their category by name.
    let ballast_b = db
        .annotations
        .iter()
        .filter(|x| x.category_id == 11)
        .count();
    let ballast_m = m.annotations.iter().filter(|x| x.category_id == 1).count();
    assert_eq!(ballast_m, da.annotations.len() + ballast_b);
    for img in &m.images {
        assert!(
            resolve_file_name(&img.file_name, merged.parent().unwrap()).exists(),
            "{}",
            img.file_name
        );
    }
    // Merging is deterministic.
    let merged2 = dir.path().join("aug/merged2.json");
    run_ok(&["coco", "merge", s(&a), s(&b), "--out", s(&merged2)]);
    assert_eq!(
        std::fs::read(&merged).unwrap(),
        std::fs::read(&merged2).unwrap()
    );

    let split_dir = dir.path().join("splits");
    run_ok(&[
        "coco",
        "split",
        s(&merged),
        "--train",
        "0.6",
        "--val",
        "0.2",
        "--test",
        "0.2",
        "--seed",
        "5",
        "--out",
        s(&split_dir),
    ]);
    let parts: Vec<Dataset> = ["train", "val", "test"]
        .iter()
        .map(|n| Dataset::load(&split_dir.join(format!("{n}.json"))).unwrap())
        .collect();
    let mut ann_ids: Vec<u64> = parts
        .iter()
        .flat_map(|p| p.annotations.iter().map(|a| a.id))
        .collect();
    ann_ids.sort_unstable();
    let mut want: Vec<u64> = m.annotations.iter().map(|a| a.id).collect();
    want.sort_unstable();
    assert_eq!(ann_ids, want, "every annotation exactly once");
    let mut img_ids: Vec<u64> = parts
        .iter()
        .flat_map(|p| p.images.iter().map(|i| i.id))
        .collect();
    img_ids.sort_unstable();
    img_ids.dedup();
    assert_eq!(img_ids.len(), m.images.len());
    for (pi, p) in parts.iter().enumerate() {
        assert!(!p.images.is_empty(), "split {pi} is empty");
        for img in &p.images {
            assert!(
                resolve_file_name(&img.file_name, &split_dir).exists(),
                "{}",
                img.file_name
            );
            // A scene never straddles splits.
            for (qi, q) in parts.iter().enumerate() {
                if qi != pi {
                    assert!(!q
                        .images
                        .iter()
                        .any(|o| o.extra["scene"] == img.extra["scene"]));
                }
            }
        }
        for a in &p.annotations {
            assert!(p.images.iter().any(|i| i.id == a.image_id));
        }
    }
    assert_eq!(
        parts[0].images.len(),
        14,
        "24 images at 0.6 give 14 (7 scenes of 2)"
    );
    // Same seed, same bytes; another seed, another split.
    let again = dir.path().join("splits2");
    run_ok(&[
        "coco",
        "split",
        s(&merged),
        "--train",
        "0.6",
        "--val",
        "0.2",
        "--test",
        "0.2",
        "--seed",
        "5",
        "--out",
        s(&again),
    ]);
    assert_eq!(
        std::fs::read(split_dir.join("val.json")).unwrap(),
        std::fs::read(again.join("val.json")).unwrap()
    );
    let e = run_err(&[
        "coco",
        "split",
        s(&merged),
        "--train",
        "0.7",
        "--val",
        "0.2",
        "--test",
        "0.2",
        "--out",
        s(&again),
    ]);
    assert!(e.contains("sum to 1"), "{e}");

    // Split into a folder named `coco` (beside a dataset's annotations.json): its parts name
    // their images from the folder's parent, as every reader of such a file looks for them.
    let beside = dir.path().join("aug/coco");
    run_ok(&[
        "coco",
        "split",
        s(&merged),
        "--train",
        "0.5",
        "--val",
        "0",
        "--test",
        "0.5",
        "--out",
        s(&beside),
    ]);
    for n in ["train", "test"] {
        let f = beside.join(format!("{n}.json"));
        let part = Dataset::load(&f).unwrap();
        assert!(!part.images.is_empty());
        for img in &part.images {
            let p = resolve_file_name(&img.file_name, &ballast_coco::paths::image_root(&f));
            assert!(p.exists(), "{n}: {} is not {}", img.file_name, p.display());
        }
    }
}

#[test]
fn yolo_labels_read_back_to_the_mask_contours_within_a_pixel() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (90u32, 70u32);
    write_png(&dir.path().join("pic.png"), w, h);
    let shapes: Vec<Rle> = vec![
        Rle::from_fn(w, h, |x, y| {
            (x as f64 - 30.0).powi(2) / 200.0 + (y as f64 - 30.0).powi(2) / 90.0 <= 1.0
        }),
        Rle::from_polygon(&[50.0, 5.0, 85.0, 20.0, 70.0, 60.0, 60.0, 30.0], h, w),
        // Two pieces: the export keeps the larger.
        Rle::from_fn(w, h, |x, y| {
            (x < 12 && y > 55) || (x > 20 && x < 24 && y > 62)
        }),
    ];
    let mut anns: Vec<Value> = shapes
        .iter()
        .enumerate()
        .map(|(i, r)| {
            json!({"id": i + 1, "image_id": 3, "category_id": 1, "segmentation": {"size": [h, w], "counts": r.to_string_counts()},
            "area": r.area() as f64, "bbox": r.bbox(), "iscrowd": 0})
        })
        .collect();
    // A crowd region marks an area to ignore, not an object: it gets no label line.
    let crowd = &shapes[0];
    anns.push(json!({"id": 9, "image_id": 3, "category_id": 1, "segmentation": {"size": [h, w], "counts": crowd.to_string_counts()},
        "area": crowd.area() as f64, "bbox": crowd.bbox(), "iscrowd": 1}));
    let coco = dir.path().join("c.json");
    std::fs::write(
        &coco,
        json!({"images": [{"id": 3, "file_name": "pic.png", "width": w, "height": h}], "annotations": anns,
        "categories": [{"id": 1, "name": "ballast"}]})
        .to_string(),
    )
    .unwrap();
    let out = dir.path().join("yolo");
    run_ok(&["coco", "to-yolo", s(&coco), "--out", s(&out)]);
    let yaml = std::fs::read_to_string(out.join("data.yaml")).unwrap();
    assert!(
        yaml.contains("names:\n  0: 'ballast'") && yaml.contains("train: images"),
        "{yaml}"
    );
    assert!(out
        .join(format!("images/{}.png", label_stem(3, "pic.png")))
        .exists());
    let labels = read_yolo_labels(
        &out.join(format!("labels/{}.txt", label_stem(3, "pic.png"))),
        w,
        h,
    )
    .unwrap();
    assert_eq!(labels.len(), 3);
    for ((cls, poly), r) in labels.iter().zip(&shapes) {
        assert_eq!(*cls, 0);
        let want = mask_polygon(&r.to_mask(), w, h);
        assert_eq!(poly.len(), want.len());
        for (a, b) in poly.iter().zip(&want) {
            assert!((a - b).abs() < 1.0, "vertex {a} vs {b}");
        }
        // The polygon outlines the (largest piece of the) mask: every vertex sits on a mask
        // pixel centre, and it covers most of the piece.
        let m = r.to_mask();
        for v in poly.chunks(2) {
            let (x, y) = ((v[0] - 0.5).round() as usize, (v[1] - 0.5).round() as usize);
            assert_eq!(
                m[y * w as usize + x],
                1,
                "vertex ({}, {}) off the mask",
                v[0],
                v[1]
            );
        }
        let comp = Rle::from_mask(&ballast_coco::yolo::largest_component(&m, w, h), w, h);
        let back = Rle::from_polygon(poly, h, w);
        let iou = ballast_coco::rle::rle_iou(&back, &comp, false).unwrap();
        assert!(iou > 0.75, "IoU {iou}");
    }
    // The same folder again would mix two exports: refused.
    let e = run_err(&["coco", "to-yolo", s(&coco), "--out", s(&out)]);
    assert!(e.contains("holds an earlier export"), "{e}");
}

#[test]
fn yolo_export_with_a_held_out_set_validates_on_it() {
    let dir = tempfile::tempdir().unwrap();
    let all = scene_dataset(dir.path(), "r", 4, &["ballast"]);
    let parts = dir.path().join("parts");
    run_ok(&[
        "coco",
        "split",
        s(&all),
        "--train",
        "0.5",
        "--val",
        "0.5",
        "--test",
        "0",
        "--out",
        s(&parts),
    ]);
    let (train, val) = (parts.join("train.json"), parts.join("val.json"));
    let out = dir.path().join("yolo");
    let o = run_ok(&[
        "coco",
        "to-yolo",
        s(&train),
        "--val",
        s(&val),
        "--out",
        s(&out),
    ]);
    assert!(!String::from_utf8_lossy(&o.stderr).contains("note:"));
    let yaml = std::fs::read_to_string(out.join("data.yaml")).unwrap();
    assert!(
        yaml.contains("train: images/train\nval: images/val\n"),
        "{yaml}"
    );
    for (name, file) in [("train", &train), ("val", &val)] {
        let ds = Dataset::load(file).unwrap();
        let stems = |sub: &str| {
            let mut v: Vec<String> = std::fs::read_dir(out.join(sub).join(name))
                .unwrap()
                .map(|e| {
                    let p = e.unwrap().path();
                    p.file_stem().unwrap().to_string_lossy().into_owned()
                })
                .collect();
            v.sort();
            v
        };
        let mut want: Vec<String> = ds
            .images
            .iter()
            .map(|i| label_stem(i.id, &i.file_name))
            .collect();
        want.sort();
        assert_eq!(stems("labels"), want, "{name}");
        assert_eq!(stems("images"), want, "{name}");
    }
    // Without --val, a note says the validation images are the training ones.
    let o = run_ok(&[
        "coco",
        "to-yolo",
        s(&train),
        "--out",
        s(&dir.path().join("y2")),
    ]);
    assert!(String::from_utf8_lossy(&o.stderr)
        .contains("note: data.yaml validates on the training images"));
    let o = run_ok(&[
        "coco",
        "to-yolo",
        s(&train),
        "--val",
        s(&train),
        "--out",
        s(&dir.path().join("y4")),
    ]);
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("warning: --val is the training file itself")
    );
    // Moved away from its images, a set exports no image: refused (Ultralytics would train on
    // nothing), and nothing is left to refuse the rerun.
    let moved = dir.path().join("elsewhere/deeper/train.json");
    std::fs::create_dir_all(moved.parent().unwrap()).unwrap();
    std::fs::copy(&train, &moved).unwrap();
    let y5 = dir.path().join("y5");
    let e = run_err(&["coco", "to-yolo", s(&moved), "--out", s(&y5)]);
    assert!(e.contains("elsewhere") && e.contains("none of the"), "{e}");
    assert!(!y5.join("labels").exists() && !y5.join("images").exists());
    // Sets of other categories cannot share one class list.
    let other = scene_dataset(&dir.path().join("o"), "o", 2, &["ballast", "sleeper"]);
    let e = run_err(&[
        "coco",
        "to-yolo",
        s(&train),
        "--val",
        s(&other),
        "--out",
        s(&dir.path().join("y3")),
    ]);
    assert!(
        e.contains("categories") && e.contains("one class list"),
        "{e}"
    );
}

#[test]
fn stats_counts_instances_and_sizes() {
    let dir = tempfile::tempdir().unwrap();
    let p = scene_dataset(dir.path(), "x", 2, &["ballast", "fines"]);
    let o = run_ok(&["coco", "stats", s(&p), "--json"]);
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    // Scenes 0,1 x views 0,1: 1 + (sc + v) % 3 instances = 1, 2, 2, 3.
    assert_eq!(v["images"], 4);
    assert_eq!(v["annotations"], 8);
    assert_eq!(v["instances_per_image"], json!([1.0, 2.0, 3.0]));
    assert_eq!(v["per_category"], json!({"ballast": 5, "fines": 3}));
    assert_eq!(v["size_classes"]["small"], 8);
    let text = run_ok(&["coco", "stats", s(&p)]);
    assert!(String::from_utf8_lossy(&text.stdout).contains("annotations   8"));
    let e = run_err(&["coco", "stats", s(&dir.path().join("none.json"))]);
    assert!(e.contains("none.json"), "{e}");
}

#[test]
fn from_masks_leaves_ignored_values_out_and_names_a_broken_map_once() {
    let dir = tempfile::tempdir().unwrap();
    let maps = dir.path().join("maps");
    std::fs::create_dir_all(&maps).unwrap();
    let (w, h) = (40u32, 30u32);
    // Two objects, and a VOC-style 255 border around the first.
    let ids: Vec<u8> = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            match (x, y) {
                (5..=14, 5..=14) => 3,
                (4..=15, 4..=15) => 255,
                (25..=34, 10..=20) => 7,
                _ => 0,
            }
        })
        .collect();
    image::GrayImage::from_raw(w, h, ids.clone())
        .unwrap()
        .save(maps.join("a.png"))
        .unwrap();
    let labels = |extra: &[&str]| {
        let out = dir.path().join("coco.json");
        let mut args = vec!["coco", "from-masks", s(&maps), "--out", s(&out)];
        args.extend_from_slice(extra);
        run_ok(&args);
        Dataset::load(&out)
            .unwrap()
            .annotations
            .iter()
            .map(|a| (a.extra["label"].as_u64().unwrap(), a.area.unwrap() as u64))
            .collect::<Vec<_>>()
    };
    assert_eq!(labels(&[]), [(3, 100), (7, 110), (255, 44)]);
    assert_eq!(labels(&["--ignore", "255"]), [(3, 100), (7, 110)]);
    assert_eq!(labels(&["--ignore", "255", "--ignore", "7"]), [(3, 100)]);

    // With --images, each image is the photo of its map's name, which readers then open; the
    // maps' own file_name otherwise, with a note saying so.
    let photos = dir.path().join("photos");
    std::fs::create_dir_all(&photos).unwrap();
    image::RgbImage::from_pixel(w, h, image::Rgb([90, 90, 90]))
        .save(photos.join("a.JPG"))
        .unwrap();
    let out = dir.path().join("real/coco.json");
    let o = run_ok(&[
        "coco",
        "from-masks",
        s(&maps),
        "--images",
        s(&photos),
        "--out",
        s(&out),
    ]);
    assert!(!String::from_utf8_lossy(&o.stderr).contains("note:"));
    let ds = Dataset::load(&out).unwrap();
    assert_eq!(ds.images[0].file_name, "../photos/a.JPG");
    assert!(resolve_file_name(&ds.images[0].file_name, out.parent().unwrap()).is_file());
    let o = run_ok(&["coco", "from-masks", s(&maps), "--out", s(&out)]);
    assert!(String::from_utf8_lossy(&o.stderr)
        .contains("note: each image's file_name is its label map"));
    // A photo of another size, a second candidate, or none: refused, naming the map.
    image::RgbImage::new(w + 1, h)
        .save(photos.join("a.JPG"))
        .unwrap();
    let refusal = || {
        run_err(&[
            "coco",
            "from-masks",
            s(&maps),
            "--images",
            s(&photos),
            "--out",
            s(&out),
        ])
    };
    let refused = |what: &str| {
        let e = refusal();
        assert!(
            e.contains(s(&maps.join("a.png"))) && e.contains(what),
            "{e}"
        );
    };
    refused("is 40 x 30, its photo");
    // The photo stored sideways, shown turned to the map's size: said so.
    std::fs::write(photos.join("a.JPG"), sideways_jpeg(h, w)).unwrap();
    refused("is 30 x 40 as stored; its EXIF orientation 6 shows it turned to 40 x 30");
    // A photo cut short: refused, naming it.
    let jpg = jpeg(w, h);
    std::fs::write(photos.join("a.JPG"), &jpg[..jpg.len() - 2]).unwrap();
    let e = refusal();
    assert!(e.contains("a.JPG") && e.contains("cut short"), "{e}");
    image::RgbImage::new(w, h)
        .save(photos.join("a.JPG"))
        .unwrap();
    image::RgbImage::new(w, h)
        .save(photos.join("a.png"))
        .unwrap();
    refused("2 photos in");
    std::fs::remove_dir_all(&photos).unwrap();
    std::fs::create_dir_all(&photos).unwrap();
    refused("no photo named a.<png|jpg|jpeg|tif|tiff|bmp>");
    // Photos beside their maps: the map is not its own photo.
    let e = run_err(&[
        "coco",
        "from-masks",
        s(&maps),
        "--images",
        s(&maps),
        "--out",
        s(&out),
    ]);
    assert!(e.contains("no photo named a."), "{e}");
    image::RgbImage::new(w, h).save(maps.join("a.jpg")).unwrap();
    run_ok(&[
        "coco",
        "from-masks",
        s(&maps),
        "--images",
        s(&maps),
        "--out",
        s(&out),
    ]);
    assert_eq!(
        Dataset::load(&out).unwrap().images[0].file_name,
        "../maps/a.jpg"
    );
    std::fs::remove_file(maps.join("a.jpg")).unwrap();

    std::fs::write(maps.join("b.tif"), b"II*\0 not a tiff at all").unwrap();
    let e = run_err(&["coco", "from-masks", s(&maps), "--out", "x.json"]);
    let path = maps.join("b.tif");
    assert_eq!(e.matches(s(&path)).count(), 1, "{e}");
}
