//! `ballast-synth eval --gt GT.json --dt DT.json... [--iou-type segm|bbox] [--max-dets 1,10,100]
//! [--area-rng 1024,9216] [--json]`: COCO evaluation equal to pycocotools' COCOeval, plus the
//! paper's F1 and, over several detection files (e.g. one per epoch), mAP_max and F1_max.

use std::path::PathBuf;

use anyhow::{bail, Context};
use ballast_coco::eval::{evaluate, sorted_max_dets, stat_names, IouType, Params, Summary};
use ballast_coco::types::load_results;
use ballast_coco::Dataset;
use serde_json::json;

/// Score detection files against ground truth.
#[derive(clap::Args)]
pub struct Args {
    /// Ground-truth COCO file.
    #[arg(long, value_name = "GT.json")]
    gt: PathBuf,
    /// Detection results (pycocotools `loadRes` format: a JSON array with image_id,
    /// category_id, score and segmentation (RLE or polygons) and/or bbox). Several files give
    /// one result each plus the maxima.
    #[arg(long, value_name = "DT.json", num_args = 1.., required = true)]
    dt: Vec<PathBuf>,
    /// Overlap measure: mask IoU or box IoU.
    #[arg(long, value_enum, default_value = "segm")]
    iou_type: IouArg,
    /// The three per-image detection limits (AR1, AR10, AR100 are reported at these; AP at
    /// the largest). Ballast images hold hundreds of particles: try 1,10,1000.
    #[arg(long, value_delimiter = ',', default_value = "1,10,100")]
    max_dets: Vec<usize>,
    /// Small/medium and medium/large area boundaries in pixels (COCO: 32², 96²).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "1024,9216",
        value_name = "SMALL_MAX,MEDIUM_MAX"
    )]
    area_rng: Vec<f64>,
    /// Print JSON instead of the pycocotools-style table.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum IouArg {
    Segm,
    Bbox,
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    let max_dets =
        sorted_max_dets(&args.max_dets).map_err(|e| anyhow::anyhow!("--max-dets: {e}"))?;
    let [small, medium] = args.area_rng[..] else {
        bail!(
            "--area-rng: expected two boundaries SMALL_MAX,MEDIUM_MAX, got {:?}",
            args.area_rng
        );
    };
    if !(small >= 0.0 && medium >= small) {
        bail!("--area-rng: boundaries must satisfy 0 <= {small} <= {medium}");
    }
    let params = Params {
        iou_type: match args.iou_type {
            IouArg::Segm => IouType::Segm,
            IouArg::Bbox => IouType::Bbox,
        },
        max_dets,
        area_rng: Params::area_ranges(small, medium),
    };
    let gt = Dataset::load(&args.gt).context("reading ground truth")?;
    let gt_name = args.gt.display().to_string();
    let mut results: Vec<(String, Summary)> = Vec::new();
    for dt in &args.dt {
        let dts = load_results(dt).context("reading detections")?;
        let name = dt.display().to_string();
        // The error already names the detection file and the item.
        let s = evaluate(&gt, &gt_name, &dts, &name, &params)?;
        results.push((name, s));
    }
    let best = |f: fn(&Summary) -> f64| {
        results
            .iter()
            .max_by(|a, b| f(&a.1).total_cmp(&f(&b.1)))
            .map(|(n, s)| (n.clone(), f(s)))
            .expect("at least one file")
    };
    let (map_file, map_max) = best(|s| s.map());
    let (f1_file, f1_max) = best(|s| s.f1);
    if args.json {
        let files: Vec<_> = results
            .iter()
            .map(|(n, s)| {
                let stats: serde_json::Map<String, serde_json::Value> =
                    stat_names(&params.max_dets)
                        .into_iter()
                        .zip(s.stats)
                        .map(|(k, v)| (k, json!(v)))
                        .collect();
                json!({"dt": n, "stats": stats, "mAP": s.map(), "mAR": s.mar(), "F1": s.f1})
            })
            .collect();
        let out = json!({
            "gt": gt_name,
            "iou_type": match params.iou_type { IouType::Segm => "segm", IouType::Bbox => "bbox" },
            "max_dets": params.max_dets,
            "area_rng": params.area_rng,
            "files": files,
            "mAP_max": map_max, "mAP_max_dt": map_file,
            "F1_max": f1_max, "F1_max_dt": f1_file,
        });
        outln!("{}", serde_json::to_string_pretty(&out)?)?;
        return Ok(());
    }
    let md = params.max_dets;
    let rows: [(&str, &str, &str, usize); 12] = [
        ("Average Precision  (AP)", "0.50:0.95", "all", md[2]),
        ("Average Precision  (AP)", "0.50", "all", md[2]),
        ("Average Precision  (AP)", "0.75", "all", md[2]),
        ("Average Precision  (AP)", "0.50:0.95", "small", md[2]),
        ("Average Precision  (AP)", "0.50:0.95", "medium", md[2]),
        ("Average Precision  (AP)", "0.50:0.95", "large", md[2]),
        ("Average Recall     (AR)", "0.50:0.95", "all", md[0]),
        ("Average Recall     (AR)", "0.50:0.95", "all", md[1]),
        ("Average Recall     (AR)", "0.50:0.95", "all", md[2]),
        ("Average Recall     (AR)", "0.50:0.95", "small", md[2]),
        ("Average Recall     (AR)", "0.50:0.95", "medium", md[2]),
        ("Average Recall     (AR)", "0.50:0.95", "large", md[2]),
    ];
    for (name, s) in &results {
        outln!("{name}")?;
        for (i, (t, iou, area, m)) in rows.iter().enumerate() {
            outln!(
                " {t} @[ IoU={iou:<9} | area={area:>6} | maxDets={m:>4} ] = {:.3}",
                s.stats[i]
            )?;
        }
        outln!(
            " F1 = 2 mAP mAR / (mAP + mAR) with mAP = AP above, mAR = AR@{} = {:.3}",
            md[2],
            s.f1
        )?;
    }
    if results.len() > 1 {
        outln!("mAP_max = {map_max:.3} ({map_file})")?;
        outln!("F1_max  = {f1_max:.3} ({f1_file})")?;
    }
    Ok(())
}
