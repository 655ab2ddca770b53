//! `ballast-synth coco from-via | from-masks | merge | split | to-yolo | stats`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use ballast_coco::ops::{merge, split, Fractions, GroupBy};
use ballast_coco::via::{from_via, ViaOptions};
use ballast_coco::Dataset;

/// Import, combine, divide and export COCO instance-segmentation files.
#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    action: Action,
}

#[derive(clap::Subcommand)]
enum Action {
    /// Convert a VGG Image Annotator 2.x project (or its via_region_data export) to COCO:
    /// polygon, polyline (closed), rect, circle and ellipse regions; image sizes are read
    /// from the image files.
    FromVia {
        /// The VIA project or region-data JSON.
        project: PathBuf,
        /// Folder holding the project's images.
        #[arg(long)]
        images: PathBuf,
        /// Region attribute naming each region's category (default: all "ballast").
        #[arg(long, value_name = "NAME")]
        category_attribute: Option<String>,
        /// Write polygons as segmentation instead of compressed RLE.
        #[arg(long)]
        keep_polygons: bool,
        /// Take photos with an EXIF orientation as stored, for regions drawn on them unturned.
        /// Without it such a photo is refused: VIA in a browser shows it, and so it is
        /// annotated, turned, while PIL and pycocotools read it as stored. A PNG or JPEG cut
        /// short is refused either way.
        #[arg(long)]
        exif_as_stored: bool,
        /// Output COCO file.
        #[arg(long)]
        out: PathBuf,
    },
    /// Convert instance label maps (8/16-bit grey PNG or TIFF, 32-bit grey TIFF, palette PNG
    /// by index, RGB(A) PNG with id = R + 256 G + 65536 B) in a folder to COCO: each non-zero
    /// value one instance.
    FromMasks {
        /// Folder of label-map images.
        dir: PathBuf,
        /// Folder of the photos the maps label, each named as its map (`p1.png` labels
        /// `p1.jpg`); without it, `file_name` names the maps themselves (fine to evaluate
        /// against, not to train on).
        #[arg(long, value_name = "DIR")]
        images: Option<PathBuf>,
        /// Category name of all instances.
        #[arg(long, default_value = "ballast")]
        category: String,
        /// A value that is no instance, as 0 is (repeatable; PASCAL VOC marks uncertain
        /// boundaries with 255).
        #[arg(long, value_name = "ID")]
        ignore: Vec<u32>,
        /// Output COCO file.
        #[arg(long)]
        out: PathBuf,
    },
    /// Merge COCO files (e.g. real plus synthetic): ids renumbered in input order, categories
    /// unified by name, image paths rewritten relative to the output file. One input renumbers
    /// it alone: categories from 1, as torchvision's detection models need (label 0 is their
    /// background).
    Merge {
        /// Input COCO files, in order.
        #[arg(required = true, num_args = 1..)]
        inputs: Vec<PathBuf>,
        /// Output COCO file.
        #[arg(long)]
        out: PathBuf,
    },
    /// Split a COCO file into train/val/test by scene (image field `scene`, else the image's
    /// folder) or image by image, deterministically for a seed; writes
    /// OUT/{train,val,test}.json. A share asked for that would get no image is an error.
    Split {
        /// Input COCO file.
        input: PathBuf,
        /// What stays together: `scene` (every image of a scene, or of a folder when images
        /// have no `scene` field, in one split) or `image` (independent photos, e.g. from
        /// `from-via`).
        #[arg(long, value_enum, default_value = "scene")]
        by: SplitBy,
        /// Share of images for training.
        #[arg(long, default_value_t = 0.8)]
        train: f64,
        /// Share for validation.
        #[arg(long, default_value_t = 0.1)]
        val: f64,
        /// Share for testing.
        #[arg(long, default_value_t = 0.1)]
        test: f64,
        /// Seed of the scene shuffle.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Export Ultralytics YOLO segmentation labels (outer contour of each mask's largest
    /// component), images and data.yaml into a folder.
    ToYolo {
        /// Input COCO file (the training set with --val).
        input: PathBuf,
        /// A held-out COCO file (`coco split`'s val.json or test.json) for `data.yaml`'s
        /// `val:`; the input then goes to images/train, this to images/val. Without it both
        /// name the input's images, so validation scores would be training scores.
        #[arg(long, value_name = "FILE")]
        val: Option<PathBuf>,
        /// Output folder (new, or without images/ and labels/).
        #[arg(long)]
        out: PathBuf,
    },
    /// Counts, instances per image and size histograms of a COCO file.
    Stats {
        /// Input COCO file.
        input: PathBuf,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

/// The folder `file_name`s of the COCO file `p` are relative to (a dataset's `coco/` files
/// name images from the dataset folder).
fn dir_of(p: &Path) -> PathBuf {
    ballast_coco::paths::image_root(p)
}

/// Whether `a` and `b` name one existing file.
fn same_file(a: &Path, b: &Path) -> bool {
    std::fs::canonicalize(a).is_ok_and(|a| std::fs::canonicalize(b).is_ok_and(|b| a == b))
}

/// Refuses an output that would overwrite an input of another kind, or a file that is not a
/// COCO one (a label map, a photo): `from-via --out` on its own project, `split --out` over
/// its input, `from-masks --out` on a map all replaced hand-made work with no word. (Merge
/// may write over one of its inputs: it reads them all first and writes whole.)
fn check_out(out: &Path, inputs: &[&Path]) -> anyhow::Result<()> {
    if !out.exists() {
        return Ok(());
    }
    if let Some(input) = inputs.iter().find(|i| same_file(out, i)) {
        anyhow::bail!(
            "--out {}: that is the input {}; name another file (the input is left as it is)",
            out.display(),
            input.display()
        );
    }
    // The first non-blank byte is enough: a COCO file is a JSON object.
    let head = super::file_head(out)?;
    let first = head.iter().find(|c| !c.is_ascii_whitespace());
    anyhow::ensure!(
        first.is_none_or(|&c| c == b'{'),
        "--out {}: exists and is not a COCO file (a JSON object); name another file (it is left \
         as it is)",
        out.display()
    );
    Ok(())
}

fn save(ds: &Dataset, out: &Path) -> anyhow::Result<()> {
    ds.save(out)
        .with_context(|| format!("writing {}", out.display()))
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.action {
        Action::FromVia {
            project,
            images,
            category_attribute,
            keep_polygons,
            exif_as_stored,
            out,
        } => {
            check_out(&out, &[&project])?;
            let opts = ViaOptions {
                category_attribute,
                keep_polygons,
                exif_as_stored,
            };
            let import = from_via(&project, &images, &dir_of(&out), &opts)
                .context("converting VIA project")?;
            let ds = import.dataset;
            save(&ds, &out)?;
            if let Some(first) = import.empty_regions.first() {
                eprintln!(
                    "warning: {} region(s) cover no pixel (outside the image or thinner than a \
                     pixel) and are left out, e.g. {first}",
                    import.empty_regions.len()
                );
            }
            eprintln!(
                "{}: {} images, {} regions, {} categories",
                out.display(),
                ds.images.len(),
                ds.annotations.len(),
                ds.categories.len()
            );
        }
        Action::FromMasks {
            dir,
            images,
            category,
            ignore,
            out,
        } => {
            check_out(&out, &[])?;
            let ds = ballast_coco::labelmap::from_label_maps(
                &dir,
                images.as_deref(),
                &dir_of(&out),
                &category,
                &ignore,
            )
            .context("converting label maps")?;
            save(&ds, &out)?;
            if images.is_none() {
                eprintln!(
                    "note: each image's file_name is its label map (no --images DIR of photos): \
                     fine for evaluating, not for training"
                );
            }
            eprintln!(
                "{}: {} images, {} instances",
                out.display(),
                ds.images.len(),
                ds.annotations.len()
            );
        }
        Action::Merge { inputs, out } => {
            check_out(&out, &[])?;
            let mut loaded = Vec::new();
            for p in &inputs {
                loaded.push((load_checked(p).context("reading merge input")?, dir_of(p)));
            }
            let refs: Vec<(Dataset, &Path)> = loaded
                .iter()
                .map(|(d, p)| (d.clone(), p.as_path()))
                .collect();
            let ds = merge(&refs, &dir_of(&out)).context("merging")?;
            save(&ds, &out)?;
            eprintln!(
                "{}: {} images, {} annotations, {} categories",
                out.display(),
                ds.images.len(),
                ds.annotations.len(),
                ds.categories.len()
            );
        }
        Action::Split {
            input,
            by,
            train,
            val,
            test,
            seed,
            out,
        } => {
            for name in ["train", "val", "test"] {
                check_out(&out.join(format!("{name}.json")), &[&input])?;
            }
            let ds = load_checked(&input).context("reading split input")?;
            // The parts' names are relative to the image root their readers take, which for
            // an --out folder named `coco` is its parent (`paths::image_root`).
            let parts = split(
                &ds,
                &dir_of(&input),
                &dir_of(&out.join("train.json")),
                Fractions { train, val, test },
                match by {
                    SplitBy::Scene => GroupBy::Scene,
                    SplitBy::Image => GroupBy::Image,
                },
                seed,
            )
            .with_context(|| format!("splitting {}", input.display()))?;
            for (name, part) in ["train", "val", "test"].iter().zip(&parts) {
                let p = out.join(format!("{name}.json"));
                save(part, &p)?;
                eprintln!(
                    "{}: {} images, {} annotations",
                    p.display(),
                    part.images.len(),
                    part.annotations.len()
                );
            }
        }
        Action::ToYolo { input, val, out } => {
            let train = load_checked(&input).context("reading to-yolo input")?;
            let held = match &val {
                Some(v) => Some((load_checked(v).context("reading --val")?, dir_of(v))),
                None => None,
            };
            let train_dir = dir_of(&input);
            let splits: Vec<(&str, &Dataset, &Path)> = match &held {
                Some((v, vdir)) => vec![("train", &train, &train_dir), ("val", v, vdir)],
                None => vec![("", &train, &train_dir)],
            };
            let sums =
                ballast_coco::yolo::to_yolo_splits(&splits, &out).context("writing YOLO labels")?;
            for ((name, _, _), s) in splits.iter().zip(&sums) {
                let at = out.join("labels").join(name);
                eprintln!(
                    "{}: {} label files, {} instances, {} images linked",
                    at.display(),
                    s.label_files,
                    s.instances,
                    s.images_copied
                );
                if s.crowd_skipped > 0 {
                    eprintln!(
                        "{} crowd regions (iscrowd 1) left out: YOLO labels have no ignore regions",
                        s.crowd_skipped
                    );
                }
                if !s.images_missing.is_empty() {
                    eprintln!(
                        "warning: {} image files not found, e.g. {}",
                        s.images_missing.len(),
                        s.images_missing[0]
                    );
                }
            }
            if held.is_none() {
                eprintln!(
                    "note: data.yaml validates on the training images (no --val FILE of held-out ones)"
                );
            } else if val.as_deref().is_some_and(|v| same_file(v, &input)) {
                eprintln!(
                    "warning: --val is the training file itself: data.yaml validates on the training images"
                );
            }
        }
        Action::Stats { input, json } => {
            let ds = Dataset::load(&input).context("reading stats input")?;
            let s = ballast_coco::stats::stats(&ds);
            if json {
                outln!("{}", serde_json::to_string_pretty(&s)?)?;
                return Ok(());
            }
            outln!("images        {}", s.images)?;
            outln!("annotations   {} ({} crowd)", s.annotations, s.crowd)?;
            outln!("empty images  {}", s.empty_images)?;
            let [mn, mean, mx] = s.instances_per_image;
            outln!("per image     min {mn} / mean {mean:.1} / max {mx}")?;
            for (k, v) in &s.per_category {
                outln!("category      {k}: {v}")?;
            }
            for (k, v) in &s.size_classes {
                outln!("size {k:<8} {v}")?;
            }
            outln!("area histogram (pixels):")?;
            for (k, v) in &s.area_log2_histogram {
                outln!("  [{:>8}, {:>8})  {v}", 1u64 << k, 1u64 << (k + 1))?;
            }
            outln!("longer box side histogram (pixels):")?;
            for (k, v) in &s.bbox_side_histogram {
                outln!("  [{:>5}, {:>5})  {v}", k * 8, k * 8 + 8)?;
            }
        }
    }
    Ok(())
}

/// `coco split --by`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum SplitBy {
    Scene,
    Image,
}

/// A COCO file read and checked ([`Dataset::validate`]), so that merge, split and to-yolo
/// refuse the same faults and name the file that has them.
fn load_checked(path: &Path) -> anyhow::Result<Dataset> {
    let ds = Dataset::load(path)?;
    ds.validate(path)?;
    Ok(ds)
}
