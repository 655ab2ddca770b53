//! COCO evaluation: a faithful reimplementation of pycocotools' `COCOeval` (`evaluate`,
//! `accumulate`, `summarize`) for `segm` and `bbox`, checked against pycocotools 2.0.11 in the
//! CLI's interop tests (all twelve numbers within 1e-6).
//!
//! Reproduced on purpose, because they change the numbers:
//! - IoU and recall thresholds are numpy's `linspace` values bit for bit (i * step + start,
//!   the last exactly 0.95 / 1.0; the "0.9" threshold is 0.8999999999999999), because IoUs
//!   of small integer masks often land exactly on a threshold.
//! - Detections are ranked by a *stable* sort on descending score, per image and again across
//!   images (numpy's mergesort), ties keeping file order.
//! - Matching: each detection takes the best-IoU gt not yet matched (crowd gts may match many),
//!   never moving from a non-ignored gt to an ignored one; crowd IoU is intersection over the
//!   detection's area; a matched gt id of 0 counts as "unmatched" (pycocotools stores ids).
//! - Detection `area` and `bbox` follow `loadRes`: if the file's *first* detection has a
//!   non-empty `bbox`, every detection's area is its box w*h (and a missing segmentation is the
//!   box as a polygon); otherwise area is the mask pixel count and bbox the mask's box.
//! - Precision is made monotone from the right, sampled at 101 recall points by a left
//!   `searchsorted`, zero past the last reached recall; categories or area ranges without
//!   ground truth give -1 and are left out of means (all -1 gives -1).
//!
//! One deliberate difference: pycocotools computes the first number (AP@[.5:.95], all areas)
//! at a hard-coded maxDets of 100, giving -1 when 100 is not among maxDets. We use the largest
//! maxDets, which is the same for the default `1,10,100` and meaningful for ballast images
//! with hundreds of particles (`--max-dets 1,10,1000`).
//!
//! Where pycocotools would crash on input (a gt without `area`), we compute the value (mask
//! pixel count, or box w*h for `bbox`).

// A reader of untrusted files (issue 17): no unwrap, expect or unchecked indexing.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::collections::{BTreeSet, HashMap};

use crate::rle::{bbox_iou, rle_iou, Rle};
use crate::types::{Annotation, Dataset};
use crate::CocoError;

/// Which overlap measure matches detections to ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IouType {
    /// Mask IoU.
    Segm,
    /// Box IoU.
    Bbox,
}

/// Evaluation parameters (pycocotools' `Params` for detection).
#[derive(Debug, Clone)]
pub struct Params {
    /// Overlap measure.
    pub iou_type: IouType,
    /// Three detection limits per image, ascending (default 1, 10, 100).
    pub max_dets: [usize; 3],
    /// Area ranges in pixels (`[lo, hi]`, inclusive): all, small, medium, large.
    pub area_rng: [[f64; 2]; 4],
}

impl Default for Params {
    fn default() -> Self {
        Params {
            iou_type: IouType::Segm,
            max_dets: [1, 10, 100],
            area_rng: Params::area_ranges(32.0 * 32.0, 96.0 * 96.0),
        }
    }
}

impl Params {
    /// Area ranges from the small/medium and medium/large boundaries (pixels); COCO's are
    /// 32² and 96². The "all" and "large" upper bound is pycocotools' 1e5².
    pub fn area_ranges(small_max: f64, medium_max: f64) -> [[f64; 2]; 4] {
        let top = 1e5f64 * 1e5f64;
        [
            [0.0, top],
            [0.0, small_max],
            [small_max, medium_max],
            [medium_max, top],
        ]
    }
}

/// numpy's `linspace(start, stop, num)` bit for bit: `i * step + start`, last = `stop`.
fn linspace(start: f64, stop: f64, num: usize) -> Vec<f64> {
    let step = (stop - start) / (num - 1) as f64;
    let mut v: Vec<f64> = (0..num).map(|i| i as f64 * step + start).collect();
    if let Some(last) = v.last_mut() {
        *last = stop;
    }
    v
}

/// The twelve standard numbers, in pycocotools' order, at the default `max_dets` (1, 10, 100).
pub const STAT_NAMES: [&str; 12] = [
    "AP", "AP50", "AP75", "APs", "APm", "APl", "AR1", "AR10", "AR100", "ARs", "ARm", "ARl",
];

/// `max_dets` sorted, if they are three different positive limits (the recalls are named by
/// them, [`stat_names`], so two equal ones would share a name); else what is wrong.
pub fn sorted_max_dets(max_dets: &[usize]) -> Result<[usize; 3], String> {
    let bad =
        || format!("expected three different positive limits like 1,10,100, got {max_dets:?}");
    let [a, b, c] = *max_dets else {
        return Err(bad());
    };
    let mut md = [a, b, c];
    md.sort_unstable();
    if md[0] == 0 || md[0] == md[1] || md[1] == md[2] {
        return Err(bad());
    }
    Ok(md)
}

/// [`STAT_NAMES`] for the limits `max_dets` (sorted): the three recalls are named by the
/// limit they were taken at (`AR5` for 5), so a report never calls AR@5 "AR10".
pub fn stat_names(max_dets: &[usize; 3]) -> Vec<String> {
    let [a, b, c] = *max_dets;
    STAT_NAMES
        .iter()
        .enumerate()
        .map(|(i, n)| match i {
            6 => format!("AR{a}"),
            7 => format!("AR{b}"),
            8 => format!("AR{c}"),
            _ => n.to_string(),
        })
        .collect()
}

/// Result of one evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// The twelve numbers in pycocotools' order ([`STAT_NAMES`]; AR1/AR10/AR100 are at the
    /// three `max_dets`); -1 where undefined.
    pub stats: [f64; 12],
    /// F1 = 2 mAP mAR / (mAP + mAR) with mAP = stats[0] (AP@[.5:.95], all areas, largest
    /// maxDets) and mAR = stats[8] (AR, all areas, largest maxDets), as the paper reports it;
    /// -1 when either is undefined, 0 when both are 0.
    pub f1: f64,
}

impl Summary {
    /// AP@[.5:.95] (stats[0]).
    pub fn map(&self) -> f64 {
        self.stats[0]
    }
    /// AR at the largest maxDets (stats[8]).
    pub fn mar(&self) -> f64 {
        self.stats[8]
    }
}

/// F1 of mAP and mAR (see [`Summary::f1`]).
pub fn f1(map: f64, mar: f64) -> f64 {
    if map < 0.0 || mar < 0.0 {
        -1.0
    } else if map + mar == 0.0 {
        0.0
    } else {
        2.0 * map * mar / (map + mar)
    }
}

struct Gt {
    id: u64,
    area: f64,
    crowd: bool,
    rle: Option<Rle>,
    bbox: [f64; 4],
}

struct Dt {
    id: u64,
    area: f64,
    score: f64,
    rle: Option<Rle>,
    bbox: [f64; 4],
}

struct EvalImg {
    dt_scores: Vec<f64>,
    /// T x D: matched gt id (0 = none).
    dt_matches: Vec<Vec<u64>>,
    gt_ignore: Vec<bool>,
    /// T x D.
    dt_ignore: Vec<Vec<bool>>,
}

/// Evaluates detections `dts` (from a results file named `dt_name`, for messages) against the
/// ground truth `gt` (from `gt_name`).
// pycocotools' loops, kept index for index so the port can be read beside `cocoeval.py`:
// every index runs over a vector built here with that length (detections per image and
// category, ground truths, thresholds, the flat precision / recall tables), never over a
// number read from a file.
#[allow(clippy::indexing_slicing)]
pub fn evaluate(
    gt: &Dataset,
    gt_name: &str,
    dts: &[Annotation],
    dt_name: &str,
    params: &Params,
) -> Result<Summary, CocoError> {
    // pycocotools scores such a file -1 everywhere; a dataset manifest or a misspelt key
    // passed as ground truth must not read as a model that found nothing.
    if gt.images.is_empty() || gt.categories.is_empty() {
        return Err(CocoError::invalid(
            std::path::Path::new(gt_name),
            "no images or no categories: not a COCO ground-truth file",
        ));
    }
    let p = params;
    let mut max_dets = p.max_dets;
    max_dets.sort_unstable();
    let iou_thrs = linspace(0.5, 0.95, 10);
    let rec_thrs = linspace(0.0, 1.0, 101);
    let img_ids: Vec<u64> = gt
        .images
        .iter()
        .map(|i| i.id)
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let cat_ids: Vec<u64> = gt
        .categories
        .iter()
        .map(|c| c.id)
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let sizes: HashMap<u64, (u32, u32)> = gt
        .images
        .iter()
        .map(|i| (i.id, (i.width, i.height)))
        .collect();
    let cat_set: BTreeSet<u64> = cat_ids.iter().copied().collect();
    let segm = p.iou_type == IouType::Segm;
    let bad = |name: &str, msg: String| CocoError::Invalid {
        path: name.to_string(),
        msg,
    };

    // Ground truth grouped by (image, category), file order kept.
    let mut gts: HashMap<(u64, u64), Vec<Gt>> = HashMap::new();
    for (i, a) in gt.annotations.iter().enumerate() {
        let Some(&(w, h)) = sizes.get(&a.image_id) else {
            return Err(bad(
                gt_name,
                format!(
                    "annotation {i} (id {}): image_id {} is not among the images",
                    a.id, a.image_id
                ),
            ));
        };
        if !cat_set.contains(&a.category_id) {
            continue;
        }
        let rle = match (&a.segmentation, segm) {
            (Some(s), true) => Some(
                s.to_rle(w, h)
                    .map_err(|e| bad(gt_name, format!("annotation {i} (id {}): {e}", a.id)))?,
            ),
            (None, true) => {
                return Err(bad(
                    gt_name,
                    format!(
                        "annotation {i} (id {}): no segmentation (needed for --iou-type segm)",
                        a.id
                    ),
                ))
            }
            _ => None,
        };
        let bbox = match (a.bbox, &rle, &a.segmentation) {
            (Some(b), _, _) => b,
            (None, Some(r), _) => r.bbox(),
            (None, None, Some(s)) => s
                .to_rle(w, h)
                .map_err(|e| bad(gt_name, format!("annotation {i} (id {}): {e}", a.id)))?
                .bbox(),
            (None, None, None) => {
                return Err(bad(
                    gt_name,
                    format!(
                        "annotation {i} (id {}): neither bbox nor segmentation",
                        a.id
                    ),
                ))
            }
        };
        let area = match (a.area, &rle) {
            (Some(v), _) => v,
            (None, Some(r)) => r.area() as f64,
            (None, None) => bbox[2] * bbox[3],
        };
        gts.entry((a.image_id, a.category_id))
            .or_default()
            .push(Gt {
                id: a.id,
                area,
                crowd: a.iscrowd != 0,
                rle,
                bbox,
            });
    }

    // Detections as loadRes prepares them: ids 1.., area/bbox by the first detection's keys.
    let box_branch = dts.first().is_some_and(|d| d.bbox.is_some());
    let mut dtg: HashMap<(u64, u64), Vec<Dt>> = HashMap::new();
    for (i, d) in dts.iter().enumerate() {
        let Some(&(w, h)) = sizes.get(&d.image_id) else {
            return Err(bad(
                dt_name,
                format!(
                    "detection {i}: image_id {} is not an image of {gt_name}",
                    d.image_id
                ),
            ));
        };
        let Some(score) = d.score else {
            return Err(bad(dt_name, format!("detection {i}: no score")));
        };
        let id = i as u64 + 1;
        let (rle, bbox, area) = if box_branch {
            let Some(b) = d.bbox else {
                return Err(bad(
                    dt_name,
                    format!(
                        "detection {i}: no bbox (the first detection has one, so all need one)"
                    ),
                ));
            };
            let rle = if segm {
                Some(match &d.segmentation {
                    Some(s) => s
                        .to_rle(w, h)
                        .map_err(|e| bad(dt_name, format!("detection {i}: {e}")))?,
                    None => Rle::try_from_polygons(
                        &[vec![
                            b[0],
                            b[1],
                            b[0],
                            b[1] + b[3],
                            b[0] + b[2],
                            b[1] + b[3],
                            b[0] + b[2],
                            b[1],
                        ]],
                        h,
                        w,
                    )
                    .map_err(|e| bad(dt_name, format!("detection {i}: bbox {b:?}: {e}")))?,
                })
            } else {
                None
            };
            (rle, b, b[2] * b[3])
        } else {
            let Some(s) = &d.segmentation else {
                return Err(bad(
                    dt_name,
                    format!("detection {i}: neither bbox nor segmentation"),
                ));
            };
            let r = s
                .to_rle(w, h)
                .map_err(|e| bad(dt_name, format!("detection {i}: {e}")))?;
            let area = r.area() as f64;
            let bbox = d.bbox.unwrap_or_else(|| r.bbox());
            (if segm { Some(r) } else { None }, bbox, area)
        };
        if !cat_set.contains(&d.category_id) {
            continue;
        }
        dtg.entry((d.image_id, d.category_id))
            .or_default()
            .push(Dt {
                id,
                area,
                score,
                rle,
                bbox,
            });
    }

    // Per (image, category): stable sort by descending score, IoUs against gt in file order.
    let max_det = max_dets[2];
    let sort_desc = |v: &mut Vec<usize>, scores: &dyn Fn(usize) -> f64| {
        v.sort_by(|&a, &b| {
            scores(b)
                .partial_cmp(&scores(a))
                .unwrap_or(std::cmp::Ordering::Equal)
        });
    };
    let empty_g: Vec<Gt> = Vec::new();
    let empty_d: Vec<Dt> = Vec::new();
    let t_n = iou_thrs.len();
    let a_n = p.area_rng.len();
    let i_n = img_ids.len();
    // eval_imgs[k][a][i]
    let mut eval_imgs: Vec<Vec<Vec<Option<EvalImg>>>> = Vec::with_capacity(cat_ids.len());
    for &cat in &cat_ids {
        let mut per_area: Vec<Vec<Option<EvalImg>>> =
            (0..a_n).map(|_| Vec::with_capacity(i_n)).collect();
        for &img in &img_ids {
            let g = gts.get(&(img, cat)).unwrap_or(&empty_g);
            let d = dtg.get(&(img, cat)).unwrap_or(&empty_d);
            if g.is_empty() && d.is_empty() {
                for pa in per_area.iter_mut() {
                    pa.push(None);
                }
                continue;
            }
            let mut order: Vec<usize> = (0..d.len()).collect();
            sort_desc(&mut order, &|j| d[j].score);
            order.truncate(max_det);
            // ious[dj][gi] for the sorted, truncated detections.
            let ious: Vec<Vec<f64>> = if g.is_empty() || d.is_empty() {
                Vec::new()
            } else {
                order
                    .iter()
                    .map(|&dj| {
                        let dd = &d[dj];
                        g.iter()
                            .map(|gg| match p.iou_type {
                                IouType::Bbox => bbox_iou(&dd.bbox, &gg.bbox, gg.crowd),
                                IouType::Segm => {
                                    // Every mask was decoded above for segm evaluation.
                                    let (Some(dr), Some(gr)) = (dd.rle.as_ref(), gg.rle.as_ref())
                                    else {
                                        return -1.0;
                                    };
                                    // pycocotools first compares the masks' boxes and skips
                                    // pairs whose boxes do not overlap (IoU 0 either way).
                                    if bbox_iou(&dr.bbox(), &gr.bbox(), gg.crowd) <= 0.0 {
                                        0.0
                                    } else {
                                        rle_iou(dr, gr, gg.crowd).unwrap_or(-1.0)
                                    }
                                }
                            })
                            .collect()
                    })
                    .collect()
            };
            for (ai, rng) in p.area_rng.iter().enumerate() {
                let ign: Vec<bool> = g
                    .iter()
                    .map(|gg| gg.crowd || gg.area < rng[0] || gg.area > rng[1])
                    .collect();
                let mut gtind: Vec<usize> = (0..g.len()).collect();
                gtind.sort_by_key(|&i| ign[i]);
                let gt_ignore: Vec<bool> = gtind.iter().map(|&i| ign[i]).collect();
                let crowd: Vec<bool> = gtind.iter().map(|&i| g[i].crowd).collect();
                let dn = order.len();
                let gn = g.len();
                let mut dtm = vec![vec![0u64; dn]; t_n];
                let mut dtig = vec![vec![false; dn]; t_n];
                let mut gtm = vec![vec![0u64; gn]; t_n];
                if !ious.is_empty() {
                    for (ti, &t) in iou_thrs.iter().enumerate() {
                        for (di, &dj) in order.iter().enumerate() {
                            let mut iou = t.min(1.0 - 1e-10);
                            let mut m: Option<usize> = None;
                            for gi in 0..gn {
                                if gtm[ti][gi] > 0 && !crowd[gi] {
                                    continue;
                                }
                                if let Some(mm) = m {
                                    if !gt_ignore[mm] && gt_ignore[gi] {
                                        break;
                                    }
                                }
                                let v = ious[di][gtind[gi]];
                                if v < iou {
                                    continue;
                                }
                                iou = v;
                                m = Some(gi);
                            }
                            if let Some(mm) = m {
                                dtig[ti][di] = gt_ignore[mm];
                                dtm[ti][di] = g[gtind[mm]].id;
                                gtm[ti][mm] = d[dj].id;
                            }
                        }
                    }
                }
                for (di, &dj) in order.iter().enumerate() {
                    let out = d[dj].area < rng[0] || d[dj].area > rng[1];
                    for ti in 0..t_n {
                        dtig[ti][di] = dtig[ti][di] || (dtm[ti][di] == 0 && out);
                    }
                }
                per_area[ai].push(Some(EvalImg {
                    dt_scores: order.iter().map(|&dj| d[dj].score).collect(),
                    dt_matches: dtm,
                    gt_ignore,
                    dt_ignore: dtig,
                }));
            }
        }
        eval_imgs.push(per_area);
    }

    // accumulate: precision[t][r][k][a][m], recall[t][k][a][m].
    let (r_n, k_n, m_n) = (rec_thrs.len(), cat_ids.len(), 3usize);
    let pidx = |t: usize, r: usize, k: usize, a: usize, m: usize| {
        (((t * r_n + r) * k_n + k) * a_n + a) * m_n + m
    };
    let ridx = |t: usize, k: usize, a: usize, m: usize| ((t * k_n + k) * a_n + a) * m_n + m;
    let mut precision = vec![-1.0f64; t_n * r_n * k_n * a_n * m_n];
    let mut recall = vec![-1.0f64; t_n * k_n * a_n * m_n];
    let eps = f64::EPSILON; // np.spacing(1)
    for k in 0..k_n {
        for a in 0..a_n {
            for (m, &md) in max_dets.iter().enumerate() {
                let es: Vec<&EvalImg> = eval_imgs[k][a].iter().flatten().collect();
                if es.is_empty() {
                    continue;
                }
                // Concatenate per image (first md of each), then stable sort on -score.
                let mut scores = Vec::new();
                let mut src: Vec<(usize, usize)> = Vec::new();
                for (ei, e) in es.iter().enumerate() {
                    for (di, &s) in e.dt_scores.iter().take(md).enumerate() {
                        scores.push(s);
                        src.push((ei, di));
                    }
                }
                let mut inds: Vec<usize> = (0..scores.len()).collect();
                sort_desc(&mut inds, &|j| scores[j]);
                let npig = es
                    .iter()
                    .flat_map(|e| e.gt_ignore.iter())
                    .filter(|&&x| !x)
                    .count();
                if npig == 0 {
                    continue;
                }
                for t in 0..t_n {
                    let nd = inds.len();
                    let mut rc = Vec::with_capacity(nd);
                    let mut pr = Vec::with_capacity(nd);
                    let (mut tp, mut fp) = (0.0f64, 0.0f64);
                    for &j in &inds {
                        let (ei, di) = src[j];
                        let matched = es[ei].dt_matches[t][di] != 0;
                        let ig = es[ei].dt_ignore[t][di];
                        if matched && !ig {
                            tp += 1.0;
                        }
                        if !matched && !ig {
                            fp += 1.0;
                        }
                        rc.push(tp / npig as f64);
                        pr.push(tp / (fp + tp + eps));
                    }
                    recall[ridx(t, k, a, m)] = if nd > 0 { rc[nd - 1] } else { 0.0 };
                    for i in (1..nd).rev() {
                        if pr[i] > pr[i - 1] {
                            pr[i - 1] = pr[i];
                        }
                    }
                    for (ri, &thr) in rec_thrs.iter().enumerate() {
                        let pi = rc.partition_point(|&v| v < thr);
                        precision[pidx(t, ri, k, a, m)] = if pi < nd { pr[pi] } else { 0.0 };
                    }
                }
            }
        }
    }

    // summarize
    let mean_valid = |vals: &mut dyn Iterator<Item = f64>| {
        let (mut s, mut n) = (0.0f64, 0usize);
        for v in vals {
            if v > -1.0 {
                s += v;
                n += 1;
            }
        }
        if n == 0 {
            -1.0
        } else {
            s / n as f64
        }
    };
    let thr_index = |v: f64| iou_thrs.iter().position(|&t| t == v);
    let ap = |thr: Option<f64>, a: usize, m: usize| -> f64 {
        let ts: Vec<usize> = match thr {
            None => (0..t_n).collect(),
            Some(v) => thr_index(v).into_iter().collect(),
        };
        let mut it = ts
            .iter()
            .flat_map(|&t| (0..r_n).flat_map(move |r| (0..k_n).map(move |k| (t, r, k))))
            .map(|(t, r, k)| precision[pidx(t, r, k, a, m)]);
        mean_valid(&mut it)
    };
    let ar = |a: usize, m: usize| -> f64 {
        let mut it = (0..t_n)
            .flat_map(|t| (0..k_n).map(move |k| (t, k)))
            .map(|(t, k)| recall[ridx(t, k, a, m)]);
        mean_valid(&mut it)
    };
    let stats = [
        ap(None, 0, 2),
        ap(Some(0.5), 0, 2),
        ap(Some(0.75), 0, 2),
        ap(None, 1, 2),
        ap(None, 2, 2),
        ap(None, 3, 2),
        ar(0, 0),
        ar(0, 1),
        ar(0, 2),
        ar(1, 2),
        ar(2, 2),
        ar(3, 2),
    ];
    Ok(Summary {
        f1: f1(stats[0], stats[8]),
        stats,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::{Category, Image, Segmentation};
    use serde_json::Map;

    fn ann(id: u64, image_id: u64, r: &Rle, score: Option<f64>, crowd: u8) -> Annotation {
        Annotation {
            id,
            image_id,
            category_id: 1,
            segmentation: Some(Segmentation::from_rle(r)),
            area: Some(r.area() as f64),
            bbox: if score.is_some() {
                None
            } else {
                Some(r.bbox())
            },
            iscrowd: crowd,
            score,
            extra: Map::new(),
        }
    }

    fn gt_with(masks: &[Rle]) -> Dataset {
        Dataset {
            images: vec![Image {
                id: 1,
                file_name: "a.png".into(),
                width: 40,
                height: 30,
                extra: Map::new(),
            }],
            annotations: masks
                .iter()
                .enumerate()
                .map(|(i, r)| ann(i as u64 + 1, 1, r, None, 0))
                .collect(),
            categories: vec![Category {
                id: 1,
                name: "ballast".into(),
                supercategory: None,
                extra: Map::new(),
            }],
            ..Dataset::default()
        }
    }

    fn squares() -> Vec<Rle> {
        vec![
            Rle::from_fn(40, 30, |x, y| x < 10 && y < 10),
            Rle::from_fn(40, 30, |x, y| (20..26).contains(&x) && (5..25).contains(&y)),
        ]
    }

    #[test]
    fn perfect_detections_score_one_and_absent_sizes_minus_one() {
        let m = squares();
        let gt = gt_with(&m);
        let dts: Vec<Annotation> = m.iter().map(|r| ann(0, 1, r, Some(0.9), 0)).collect();
        let s = evaluate(&gt, "gt", &dts, "dt", &Params::default()).unwrap();
        // Both masks are small (< 32²): medium and large have no ground truth.
        assert_eq!(
            s.stats,
            [1.0, 1.0, 1.0, 1.0, -1.0, -1.0, 0.5, 1.0, 1.0, 1.0, -1.0, -1.0]
        );
        assert_eq!(s.f1, 1.0);
    }

    #[test]
    fn no_detections_score_zero_and_false_positives_lower_precision_only() {
        let m = squares();
        let gt = gt_with(&m);
        let s = evaluate(&gt, "gt", &[], "dt", &Params::default()).unwrap();
        assert_eq!((s.stats[0], s.stats[8], s.f1), (0.0, 0.0, 0.0));
        // One true positive ranked below a false positive: recall 1/2 at precision 1/2.
        let fp = Rle::from_fn(40, 30, |x, y| x > 30 && y > 20);
        let dts = vec![ann(0, 1, &fp, Some(0.9), 0), ann(0, 1, &m[0], Some(0.5), 0)];
        let s = evaluate(&gt, "gt", &dts, "dt", &Params::default()).unwrap();
        assert_eq!(s.stats[8], 0.5);
        // Precision 0.5 at recall thresholds 0..=0.5 (51 of 101), 0 above.
        assert!(
            (s.stats[0] - 0.5 * 51.0 / 101.0).abs() < 1e-9,
            "{}",
            s.stats[0]
        );
    }

    #[test]
    fn a_detection_inside_a_crowd_region_is_neither_hit_nor_miss() {
        let m = squares();
        let mut gt = gt_with(&m[..1]);
        let crowd = Rle::from_fn(40, 30, |x, _| x >= 15);
        gt.annotations.push(ann(2, 1, &crowd, None, 1));
        let inside = &m[1];
        let dts = vec![
            ann(0, 1, inside, Some(0.95), 0),
            ann(0, 1, &m[0], Some(0.5), 0),
        ];
        let s = evaluate(&gt, "gt", &dts, "dt", &Params::default()).unwrap();
        // The crowd match is ignored, so the only counted detection is a true positive.
        // Precision is tp / (tp + fp + eps), so "1" is 1 - 1e-16 as in pycocotools.
        assert!(
            (s.stats[0] - 1.0).abs() < 1e-12 && s.stats[8] == 1.0,
            "{:?}",
            s.stats
        );
        assert_eq!(rle_iou(inside, &crowd, true), Some(1.0));
    }

    #[test]
    fn linspace_matches_numpy_values() {
        // numpy.linspace(.5, .95, 10), printed by numpy 2.4.
        let numpy = [
            0.5,
            0.55,
            0.6,
            0.65,
            0.7,
            0.75,
            0.8,
            0.85,
            0.8999999999999999,
            0.95,
        ];
        assert_eq!(linspace(0.5, 0.95, 10), numpy);
        let r = linspace(0.0, 1.0, 101);
        assert_eq!(r[7], 0.07);
        assert_eq!(r[100], 1.0);
    }
}
