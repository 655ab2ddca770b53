//! Instance masks from the id pass.
//!
//! The id pass holds, per pixel, the particle id of the first surface the camera ray through
//! the pixel centre hits (0 = fines, floor or nothing). Each particle's mask is the set of its
//! pixels. Encoding goes straight from the id buffer to COCO's column-major run lengths inside
//! the particle's bounding box, so writing 500 masks of a 2500 x 2500 image costs a few passes
//! over the image, not one per particle.

use std::collections::BTreeMap;

use ballast_coco::Rle;

use crate::{check_len, AnnotateError};

/// One particle's visible mask in one image.
#[derive(Debug, Clone, PartialEq)]
pub struct InstanceMask {
    /// Particle id (value in the id pass).
    pub id: u32,
    /// Visible pixel count (COCO `area`).
    pub pixels: u64,
    /// Inclusive pixel bounds `[x_min, y_min, x_max, y_max]`.
    pub bounds: [u32; 4],
    /// Pixels of the largest 8-connected piece.
    pub largest_piece: u64,
    /// Number of 8-connected pieces.
    pub pieces: u32,
    /// Compressed-RLE-ready run lengths.
    pub rle: Rle,
}

impl InstanceMask {
    /// COCO bbox `[x, y, w, h]` with w = x_max - x_min + 1.
    pub fn bbox(&self) -> [f64; 4] {
        let [x0, y0, x1, y1] = self.bounds;
        [
            x0 as f64,
            y0 as f64,
            (x1 - x0 + 1) as f64,
            (y1 - y0 + 1) as f64,
        ]
    }
}

/// Every non-zero id's mask, ordered by id.
pub fn instance_masks(ids: &[u32], w: u32, h: u32) -> Result<Vec<InstanceMask>, AnnotateError> {
    check_len("instance id pass", ids.len(), w, h)?;
    let mut acc: BTreeMap<u32, (u64, [u32; 4])> = BTreeMap::new();
    for y in 0..h {
        let row = &ids[(y * w) as usize..((y + 1) * w) as usize];
        for (x, &id) in row.iter().enumerate() {
            if id == 0 {
                continue;
            }
            let x = x as u32;
            let e = acc.entry(id).or_insert((0, [x, y, x, y]));
            e.0 += 1;
            let b = &mut e.1;
            b[0] = b[0].min(x);
            b[1] = b[1].min(y);
            b[2] = b[2].max(x);
            b[3] = b[3].max(y);
        }
    }
    Ok(acc
        .into_iter()
        .map(|(id, (pixels, bounds))| {
            let (largest_piece, pieces) = pieces(ids, w, id, bounds);
            InstanceMask {
                id,
                pixels,
                bounds,
                largest_piece,
                pieces,
                rle: rle_in_bounds(ids, w, h, id, bounds),
            }
        })
        .collect())
}

/// Column-major runs (background first) of `ids == id`, scanning only inside `bounds`.
fn rle_in_bounds(ids: &[u32], w: u32, h: u32, id: u32, bounds: [u32; 4]) -> Rle {
    let [x0, y0, x1, y1] = bounds;
    let mut counts = Vec::new();
    let mut fg = false;
    let mut run: u64 = x0 as u64 * h as u64;
    let push = |run: &mut u64, fg: &mut bool, counts: &mut Vec<u32>| {
        counts.push(*run as u32);
        *run = 0;
        *fg = !*fg;
    };
    for x in x0..=x1 {
        // Rows above the box are background.
        if fg && y0 > 0 {
            push(&mut run, &mut fg, &mut counts);
        }
        run += y0 as u64;
        for y in y0..=y1 {
            let v = ids[(y * w + x) as usize] == id;
            if v != fg {
                push(&mut run, &mut fg, &mut counts);
            }
            run += 1;
        }
        if fg && y1 + 1 < h {
            push(&mut run, &mut fg, &mut counts);
        }
        run += (h - 1 - y1) as u64;
    }
    if fg && x1 + 1 < w {
        push(&mut run, &mut fg, &mut counts);
    }
    run += (w - 1 - x1) as u64 * h as u64;
    counts.push(run as u32);
    // A trailing zero-length run carries no information; pycocotools never emits one.
    if counts.len() > 1 && *counts.last().expect("non-empty") == 0 {
        counts.pop();
    }
    Rle { h, w, counts }
}

/// (largest piece size, number of pieces) of `ids == id` under 8-connectivity.
fn pieces(ids: &[u32], w: u32, id: u32, bounds: [u32; 4]) -> (u64, u32) {
    let [x0, y0, x1, y1] = bounds;
    let bw = (x1 - x0 + 1) as usize;
    let bh = (y1 - y0 + 1) as usize;
    let mut seen = vec![false; bw * bh];
    let at = |bx: usize, by: usize| ids[(y0 as usize + by) * w as usize + x0 as usize + bx] == id;
    let (mut largest, mut n) = (0u64, 0u32);
    let mut stack = Vec::new();
    for sy in 0..bh {
        for sx in 0..bw {
            if seen[sy * bw + sx] || !at(sx, sy) {
                continue;
            }
            n += 1;
            let mut size = 0u64;
            seen[sy * bw + sx] = true;
            stack.push((sx, sy));
            while let Some((x, y)) = stack.pop() {
                size += 1;
                for dy in -1i64..=1 {
                    for dx in -1i64..=1 {
                        let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                        if nx < 0 || ny < 0 || nx >= bw as i64 || ny >= bh as i64 {
                            continue;
                        }
                        let (nx, ny) = (nx as usize, ny as usize);
                        if !seen[ny * bw + nx] && at(nx, ny) {
                            seen[ny * bw + nx] = true;
                            stack.push((nx, ny));
                        }
                    }
                }
            }
            largest = largest.max(size);
        }
    }
    (largest, n)
}

/// The paper's mask filters (its source code drops masks below visible fraction 0.2).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaskFilter {
    /// Fewest visible pixels an annotated mask may have.
    pub min_pixels: u64,
    /// Lowest visible fraction (visible pixels / unoccluded silhouette pixels).
    pub min_visible_fraction: f64,
    /// Lowest share of the mask its largest piece must hold (broken-up masks are dropped).
    pub min_largest_piece_share: f64,
}

impl Default for MaskFilter {
    fn default() -> Self {
        MaskFilter {
            min_pixels: 30,
            min_visible_fraction: 0.2,
            min_largest_piece_share: 0.8,
        }
    }
}

/// Why a mask was not annotated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DropReason {
    /// Fewer than `min_pixels`.
    TooSmall,
    /// Visible fraction below the minimum.
    MostlyHidden,
    /// Largest piece below the minimum share.
    BrokenUp,
}

/// Counts of dropped masks by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct DropCounts {
    /// Masks below the minimum pixel count.
    pub too_small: u64,
    /// Masks below the minimum visible fraction.
    pub mostly_hidden: u64,
    /// Masks broken into pieces.
    pub broken_up: u64,
}

impl DropCounts {
    /// Counts one more drop.
    pub fn add(&mut self, r: DropReason) {
        match r {
            DropReason::TooSmall => self.too_small += 1,
            DropReason::MostlyHidden => self.mostly_hidden += 1,
            DropReason::BrokenUp => self.broken_up += 1,
        }
    }

    /// `n` times these counts added to `self` (a view's drops over its `n` images, one per
    /// lighting, which share its masks).
    pub fn add_times(&mut self, other: &DropCounts, n: u64) {
        self.too_small += other.too_small * n;
        self.mostly_hidden += other.mostly_hidden * n;
        self.broken_up += other.broken_up * n;
    }

    /// All drops.
    pub fn total(&self) -> u64 {
        self.too_small + self.mostly_hidden + self.broken_up
    }
}

impl MaskFilter {
    /// `None` if the mask is kept, else the first reason it fails (size, visibility, pieces).
    pub fn judge(&self, m: &InstanceMask, silhouette_pixels: u64) -> Option<DropReason> {
        if m.pixels < self.min_pixels {
            return Some(DropReason::TooSmall);
        }
        if visible_fraction(m.pixels, silhouette_pixels) < self.min_visible_fraction {
            return Some(DropReason::MostlyHidden);
        }
        if (m.largest_piece as f64) < self.min_largest_piece_share * m.pixels as f64 {
            return Some(DropReason::BrokenUp);
        }
        None
    }
}

/// Which reference a mask's pixels are measured against (docs/paper-fidelity.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LabelRule {
    /// The `dense` and `sparse` layouts: visible pixels over the particle's unoccluded
    /// silhouette, so rock-on-rock occlusion counts, plus the largest-piece rule.
    Silhouette,
    /// The `paper` layout, as the published code filtered labels: pixels with the fines over
    /// the particle's pixels in an id pass without the fines surface and grains. Other
    /// particles hide it in both passes, so only burial by fines drops a label.
    FinesBurial,
}

impl MaskFilter {
    /// [`LabelRule::FinesBurial`]: `None` if the mask is kept, else why not. `without_fines`
    /// is the particle's pixel count in the id pass without the fines; the ratio must reach
    /// `min_visible_fraction`.
    pub fn judge_burial(&self, m: &InstanceMask, without_fines: u64) -> Option<DropReason> {
        if m.pixels < self.min_pixels {
            return Some(DropReason::TooSmall);
        }
        if unburied_fraction(m.pixels, without_fines) < self.min_visible_fraction {
            return Some(DropReason::MostlyHidden);
        }
        None
    }
}

/// Pixels with the fines over pixels without them. Not capped: grains and the fines surface
/// only take pixels away, so above 1 only by a pixel's centre ray landing differently.
pub fn unburied_fraction(with_fines: u64, without_fines: u64) -> f64 {
    if without_fines == 0 {
        return if with_fines > 0 { 1.0 } else { 0.0 };
    }
    with_fines as f64 / without_fines as f64
}

/// Pixel count of every non-zero id in an id pass.
pub fn id_pixel_counts(ids: &[u32]) -> std::collections::BTreeMap<u32, u64> {
    let mut out = std::collections::BTreeMap::new();
    for &id in ids.iter().filter(|&&id| id != 0) {
        *out.entry(id).or_insert(0) += 1;
    }
    out
}

/// Visible pixels over unoccluded pixels, capped at 1 (a silhouette sampled at pixel centres
/// can miss a sliver the id pass caught).
pub fn visible_fraction(visible: u64, silhouette: u64) -> f64 {
    if silhouette == 0 {
        return if visible > 0 { 1.0 } else { 0.0 };
    }
    (visible as f64 / silhouette as f64).min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ballast_core::Rng;

    #[test]
    fn burial_rule_keeps_rock_occluded_particles_and_drops_buried_ones() {
        // Particle 1: 40 px without fines, 10 with (25%): kept at 0.2. Particle 2: 40 px
        // without fines, 7 with (17.5%): dropped as hidden. Particle 3: 5 px both ways (a
        // rock hides most of it, no fines): kept by the ratio, dropped only by size.
        let mut without = vec![0u32; 100];
        let mut with = vec![0u32; 100];
        for (i, v) in without.iter_mut().enumerate() {
            *v = match i {
                0..40 => 1,
                40..80 => 2,
                80..85 => 3,
                _ => 0,
            };
        }
        with[..10].fill(1);
        with[40..47].fill(2);
        with[80..85].fill(3);
        let reference = id_pixel_counts(&without);
        assert_eq!(reference.get(&1), Some(&40));
        let masks = instance_masks(&with, 10, 10).unwrap();
        let f = MaskFilter {
            min_pixels: 1,
            min_visible_fraction: 0.2,
            min_largest_piece_share: 0.8,
        };
        let verdict: Vec<_> = masks
            .iter()
            .map(|m| (m.id, f.judge_burial(m, reference[&m.id])))
            .collect();
        assert_eq!(
            verdict,
            [(1, None), (2, Some(DropReason::MostlyHidden)), (3, None)]
        );
        let f = MaskFilter { min_pixels: 6, ..f };
        let m3 = masks.iter().find(|m| m.id == 3).unwrap();
        assert_eq!(f.judge_burial(m3, 5), Some(DropReason::TooSmall));
    }

    #[test]
    fn masks_equal_the_reference_encoding_of_each_id() {
        let (w, h) = (37u32, 23u32);
        let mut rng = Rng::from_seed(4);
        // Blobs of a few ids, plus noise pixels, so runs cross column and box edges.
        let mut ids = vec![0u32; (w * h) as usize];
        for _ in 0..12 {
            let id = 1 + rng.index(5) as u32;
            let (cx, cy, r) = (
                rng.range(0.0, w as f64),
                rng.range(0.0, h as f64),
                rng.range(1.0, 7.0),
            );
            for y in 0..h {
                for x in 0..w {
                    if (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2) < r * r {
                        ids[(y * w + x) as usize] = id;
                    }
                }
            }
        }
        ids[0] = 9; // a corner pixel
        ids[(w * h - 1) as usize] = 9; // and the opposite corner
        let masks = instance_masks(&ids, w, h).unwrap();
        assert!(masks.len() >= 3);
        for m in &masks {
            let bin: Vec<u8> = ids.iter().map(|&v| (v == m.id) as u8).collect();
            assert_eq!(m.rle, Rle::from_mask(&bin, w, h), "id {}", m.id);
            assert_eq!(m.pixels, bin.iter().map(|&b| b as u64).sum::<u64>());
            assert_eq!(m.rle.area(), m.pixels);
            assert_eq!(m.bbox(), m.rle.bbox());
        }
        let nine = masks.iter().find(|m| m.id == 9).unwrap();
        assert_eq!((nine.pieces, nine.largest_piece), (2, 1));
    }

    #[test]
    fn filter_drops_small_hidden_and_broken_masks_for_the_right_reason() {
        let f = MaskFilter::default();
        let m = |pixels, largest| InstanceMask {
            id: 1,
            pixels,
            bounds: [0, 0, 0, 0],
            largest_piece: largest,
            pieces: 1,
            rle: Rle::empty(1, 1),
        };
        assert_eq!(f.judge(&m(10, 10), 10), Some(DropReason::TooSmall));
        assert_eq!(f.judge(&m(100, 100), 1000), Some(DropReason::MostlyHidden));
        assert_eq!(f.judge(&m(100, 50), 120), Some(DropReason::BrokenUp));
        assert_eq!(f.judge(&m(100, 95), 120), None);
    }
}
