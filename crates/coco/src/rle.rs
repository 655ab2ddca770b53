//! Run-length encoded binary masks, bit-for-bit as pycocotools' `maskApi.c` makes them.
//!
//! Written by hand because no small, maintained crate reproduces pycocotools' exact encoding
//! (DEPENDENCIES.md): a mask of `h` rows and `w` columns is read in column-major (Fortran)
//! order, the runs alternate background / foreground starting with background (so the first
//! count may be 0), and the compressed string stores each count as little-endian 5-bit groups
//! (bit 0x20 = "more follows", bit 0x10 of the last group = sign) offset by 48 into printable
//! ASCII, where counts from index 3 on are stored as the difference to the count two places
//! earlier (pycocotools' `i > 2` rule, not `i >= 2`).

// A reader of untrusted files (issue 17): no unwrap, expect or unchecked indexing.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use crate::CocoError;

/// A binary mask of `h` x `w` pixels as column-major run lengths starting with background.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rle {
    /// Image height in pixels (rows).
    pub h: u32,
    /// Image width in pixels (columns).
    pub w: u32,
    /// Alternating run lengths, background first; they sum to `h * w`.
    pub counts: Vec<u32>,
}

impl Rle {
    /// Encodes a row-major mask (`mask[y * w + x]`, non-zero = foreground).
    pub fn from_mask(mask: &[u8], w: u32, h: u32) -> Rle {
        debug_assert_eq!(mask.len(), (w as usize) * (h as usize));
        let (wu, hu) = (w as usize, h as usize);
        let mut counts = Vec::new();
        let mut prev = false;
        let mut run = 0u32;
        for x in 0..wu {
            for y in 0..hu {
                let v = mask.get(y * wu + x).is_some_and(|&m| m != 0);
                if v != prev {
                    counts.push(run);
                    run = 0;
                    prev = v;
                }
                run += 1;
            }
        }
        counts.push(run);
        Rle { h, w, counts }
    }

    /// Encodes a mask given by a predicate on (x, y) pixel coordinates.
    pub fn from_fn(w: u32, h: u32, mut f: impl FnMut(u32, u32) -> bool) -> Rle {
        let mut counts = Vec::new();
        let mut prev = false;
        let mut run = 0u32;
        for x in 0..w {
            for y in 0..h {
                let v = f(x, y);
                if v != prev {
                    counts.push(run);
                    run = 0;
                    prev = v;
                }
                run += 1;
            }
        }
        counts.push(run);
        Rle { h, w, counts }
    }

    /// An all-background mask.
    pub fn empty(w: u32, h: u32) -> Rle {
        Rle {
            h,
            w,
            // Readers refuse masks of more than u32::MAX pixels; saturate rather than wrap.
            counts: vec![w.saturating_mul(h)],
        }
    }

    /// Decodes to a row-major mask of 0/1 bytes (`mask[y * w + x]`).
    pub fn to_mask(&self) -> Vec<u8> {
        let (wu, hu) = (self.w as usize, self.h as usize);
        let mut out = vec![0u8; wu * hu];
        let mut pos = 0usize;
        for (i, &c) in self.counts.iter().enumerate() {
            if i % 2 == 1 {
                for p in pos..(pos + c as usize).min(wu * hu) {
                    let (x, y) = (p / hu, p % hu);
                    if let Some(o) = out.get_mut(y * wu + x) {
                        *o = 1;
                    }
                }
            }
            pos += c as usize;
        }
        out
    }

    /// Checks that the counts sum to `h * w` (what a decoder of untrusted input must verify)
    /// and that `h * w` fits 32-bit run lengths.
    pub fn validate(&self) -> Result<(), CocoError> {
        check_pixels(self.h, self.w)?;
        let sum: u64 = self.counts.iter().map(|&c| c as u64).sum();
        let want = self.h as u64 * self.w as u64;
        if sum != want {
            return Err(CocoError::Rle(format!(
                "run lengths sum to {sum}, but the mask has {} x {} = {want} pixels",
                self.h, self.w
            )));
        }
        Ok(())
    }

    /// The compressed counts string of pycocotools (`rleToString`).
    pub fn to_string_counts(&self) -> String {
        let mut s = Vec::with_capacity(self.counts.len() * 2);
        for (i, &c) in self.counts.iter().enumerate() {
            let mut x = c as i64;
            if i > 2 {
                x -= self.counts.get(i - 2).copied().unwrap_or(0) as i64;
            }
            loop {
                let mut ch = (x & 0x1f) as u8;
                x >>= 5;
                let more = if ch & 0x10 != 0 { x != -1 } else { x != 0 };
                if more {
                    ch |= 0x20;
                }
                s.push(ch + 48);
                if !more {
                    break;
                }
            }
        }
        // Every byte is in 48..=111, plain ASCII, so each is one char.
        s.into_iter().map(char::from).collect()
    }

    /// Parses a compressed counts string (`rleFrString`) for an `h` x `w` mask.
    pub fn from_string_counts(s: &str, h: u32, w: u32) -> Result<Rle, CocoError> {
        let bytes = s.as_bytes();
        let mut counts: Vec<u32> = Vec::new();
        let mut p = 0usize;
        while p < bytes.len() {
            let mut x: i64 = 0;
            let mut k = 0u32;
            while let Some(&b) = bytes.get(p) {
                if !(48..=111).contains(&b) {
                    return Err(CocoError::Rle(format!(
                        "byte {p} of the counts string is {:?}, outside the RLE alphabet '0'..'o'",
                        b as char
                    )));
                }
                if k >= 12 {
                    return Err(CocoError::Rle(format!("count too long at byte {p}")));
                }
                let c = (b - 48) as i64;
                x |= (c & 0x1f) << (5 * k);
                p += 1;
                k += 1;
                if c & 0x20 == 0 {
                    if c & 0x10 != 0 {
                        x |= -1i64 << (5 * k);
                    }
                    break;
                }
                if p >= bytes.len() {
                    return Err(CocoError::Rle("counts string ends inside a count".into()));
                }
            }
            let m = counts.len();
            if m > 2 {
                x += counts.get(m - 2).copied().unwrap_or(0) as i64;
            }
            if !(0..=u32::MAX as i64).contains(&x) {
                return Err(CocoError::Rle(format!("count {m} decodes to {x}")));
            }
            counts.push(x as u32);
        }
        if counts.is_empty() {
            // An empty string is an empty mask (pycocotools gives it no runs; ours start with one).
            counts.push(0);
        }
        let r = Rle { h, w, counts };
        r.validate()?;
        Ok(r)
    }

    /// Foreground pixel count (`rleArea`).
    pub fn area(&self) -> u64 {
        self.counts
            .iter()
            .skip(1)
            .step_by(2)
            .map(|&c| c as u64)
            .sum()
    }

    /// Bounding box `[x, y, w, h]` of the foreground (`rleToBbox`): w = x_max - x_min + 1;
    /// all zeros for an empty mask.
    pub fn bbox(&self) -> [f64; 4] {
        let (h, w) = (self.h as u64, self.w as u64);
        let m = (self.counts.len() / 2) * 2;
        if m == 0 || h == 0 {
            return [0.0; 4];
        }
        let (mut xs, mut ys, mut xe, mut ye) = (w, h, 0u64, 0u64);
        let mut cc = 0u64;
        let mut any = false;
        // pycocotools walks the first and last pixel of every foreground run; a zero-length
        // run (only in non-canonical strings) has neither, and its "last pixel" would be
        // cc - 1 before its start (an unsigned wrap in C), so it is skipped.
        for pair in self.counts.chunks_exact(2) {
            let &[bg, fg] = pair else { continue };
            let (bg, fg) = (bg as u64, fg as u64);
            let start = cc + bg;
            cc = start + fg;
            if fg == 0 {
                continue;
            }
            any = true;
            let (y0, x0) = (start % h, start / h);
            let end = cc - 1;
            let (y1, x1) = (end % h, end / h);
            if x0 < x1 {
                // The run wraps into the next column: it covers the full height.
                ys = 0;
                ye = h - 1;
            }
            xs = xs.min(x0).min(x1);
            xe = xe.max(x0).max(x1);
            ys = ys.min(y0).min(y1);
            ye = ye.max(y0).max(y1);
        }
        if !any {
            return [0.0; 4];
        }
        [
            xs as f64,
            ys as f64,
            (xe - xs + 1) as f64,
            (ye - ys + 1) as f64,
        ]
    }

    /// Union (or intersection) of masks of one size (`rleMerge`); `None` if the sizes differ
    /// or the list is empty.
    pub fn merge(rles: &[Rle], intersect: bool) -> Option<Rle> {
        let first = rles.first()?;
        let mut acc = first.clone();
        for b in rles.iter().skip(1) {
            if b.h != acc.h || b.w != acc.w {
                return None;
            }
            acc = merge_two(&acc, b, intersect);
        }
        Some(acc)
    }

    /// Rasterises one polygon `[x0, y0, x1, y1, ...]` (pixel coordinates) exactly as
    /// pycocotools' `rleFrPoly`: the outline is walked on a 5x upsampled grid, the points where
    /// it crosses a pixel-centre column are kept, and the mask is filled between them by the
    /// alternating-run property of column-major RLE (even-odd rule).
    // Every index is bounded by a vector this function built itself: `x`, `y` have `k + 1`
    // entries for `j + 1 <= k`, `u` and `v` grow together, `a` holds at least `h * w`.
    #[allow(clippy::indexing_slicing)]
    pub fn from_polygon(xy: &[f64], h: u32, w: u32) -> Rle {
        let k = xy.len() / 2;
        let scale = 5.0f64;
        // C's (int) cast truncates toward zero, as `as i32` does.
        let mut x: Vec<i64> = (0..k)
            .map(|j| (scale * xy[2 * j] + 0.5) as i32 as i64)
            .collect();
        let mut y: Vec<i64> = (0..k)
            .map(|j| (scale * xy[2 * j + 1] + 0.5) as i32 as i64)
            .collect();
        if k == 0 {
            return Rle::empty(w, h);
        }
        x.push(x[0]);
        y.push(y[0]);
        let mut u: Vec<i64> = Vec::new();
        let mut v: Vec<i64> = Vec::new();
        for j in 0..k {
            let (mut xs, mut xe, mut ys, mut ye) = (x[j], x[j + 1], y[j], y[j + 1]);
            let dx = (xe - xs).abs();
            let dy = (ys - ye).abs();
            let flip = (dx >= dy && xs > xe) || (dx < dy && ys > ye);
            if flip {
                std::mem::swap(&mut xs, &mut xe);
                std::mem::swap(&mut ys, &mut ye);
            }
            let s = if dx >= dy {
                if dx == 0 {
                    f64::NAN
                } else {
                    (ye - ys) as f64 / dx as f64
                }
            } else {
                (xe - xs) as f64 / dy as f64
            };
            if dx >= dy {
                for d in 0..=dx {
                    let t = if flip { dx - d } else { d };
                    u.push(t + xs);
                    // dx == 0 means a single point: C computes ys + NaN * 0 = NaN, whose int
                    // cast is undefined; the point never enters a column crossing below
                    // (u[j] == u[j-1] for any neighbour on the same column) so its y is moot.
                    let yy = if dx == 0 {
                        ys as f64
                    } else {
                        ys as f64 + s * t as f64 + 0.5
                    };
                    v.push(yy as i32 as i64);
                }
            } else {
                for d in 0..=dy {
                    let t = if flip { dy - d } else { d };
                    v.push(t + ys);
                    u.push((xs as f64 + s * t as f64 + 0.5) as i32 as i64);
                }
            }
        }
        // Keep the crossings of pixel-centre columns, downsampled to pixel coordinates.
        let (hf, wf) = (h as f64, w as f64);
        let mut a: Vec<u64> = Vec::new();
        for j in 1..u.len() {
            if u[j] == u[j - 1] {
                continue;
            }
            let mut xd = (if u[j] < u[j - 1] { u[j] } else { u[j] - 1 }) as f64;
            xd = (xd + 0.5) / scale - 0.5;
            if xd.floor() != xd || xd < 0.0 || xd > wf - 1.0 {
                continue;
            }
            let mut yd = (if v[j] < v[j - 1] { v[j] } else { v[j - 1] }) as f64;
            yd = (yd + 0.5) / scale - 0.5;
            yd = yd.clamp(0.0, hf).ceil();
            a.push(xd as u64 * h as u64 + yd as u64);
        }
        a.push(h as u64 * w as u64);
        a.sort_unstable();
        let mut prev = 0u64;
        for e in a.iter_mut() {
            let t = *e;
            *e -= prev;
            prev = t;
        }
        // Zero-length runs are folded: a 0 between two runs joins its neighbours.
        let mut b: Vec<u32> = Vec::with_capacity(a.len());
        let mut j = 0usize;
        b.push(a[j] as u32);
        j += 1;
        while j < a.len() {
            if a[j] > 0 {
                b.push(a[j] as u32);
                j += 1;
            } else {
                j += 1;
                if j < a.len() {
                    if let Some(last) = b.last_mut() {
                        *last += a[j] as u32;
                    }
                    j += 1;
                }
            }
        }
        Rle { h, w, counts: b }
    }

    /// [`Rle::from_polygons`] for untrusted input: refuses non-finite coordinates, masks of
    /// more pixels than 32-bit run lengths can count, and outlines longer than
    /// [`MAX_OUTLINE_TURNS`] times around the image (rasterising walks the outline on a 5x grid,
    /// so a vertex 10^9 pixels away would cost billions of steps and as many bytes).
    pub fn try_from_polygons(polys: &[Vec<f64>], h: u32, w: u32) -> Result<Rle, CocoError> {
        check_pixels(h, w)?;
        // pycocotools reads a list whose first entry has 4 numbers as boxes, one with more as
        // polygons, and refuses anything else ("input type is not supported").
        match polys.first().map(Vec::len) {
            None => return Err(CocoError::Rle("an empty polygon list".into())),
            Some(n @ 0..=3) => {
                return Err(CocoError::Rle(format!(
                    "polygon 0 has {n} numbers: a box is 4, a polygon at least 6 (x y pairs)"
                )))
            }
            _ => {}
        }
        let boxes = polys.first().is_some_and(|p| p.len() == 4);
        let budget = MAX_OUTLINE_TURNS * 2.0 * (h as f64 + w as f64 + 2.0);
        for (i, p) in polys.iter().enumerate() {
            if let Some(v) = p.iter().find(|v| !v.is_finite()) {
                return Err(CocoError::Rle(format!(
                    "polygon {i} has the coordinate {v}"
                )));
            }
            if !boxes && p.len() % 2 == 1 {
                return Err(CocoError::Rle(format!(
                    "polygon {i} has an odd count of numbers ({}): x y pairs",
                    p.len()
                )));
            }
            if boxes && p.len() != 4 {
                return Err(CocoError::Rle(format!(
                    "the segmentation starts with a 4-number box, but entry {i} has {} numbers",
                    p.len()
                )));
            }
            let len = if boxes {
                2.0 * (p.get(2).map_or(0.0, |v| v.abs()) + p.get(3).map_or(0.0, |v| v.abs()))
            } else {
                let pts: Vec<&[f64]> = p.chunks_exact(2).collect();
                let next = pts.iter().cycle().skip(1);
                pts.iter()
                    .zip(next)
                    .map(|(a, b)| match (a, b) {
                        (&[ax, ay], &[bx, by]) => (bx - ax).abs().max((by - ay).abs()),
                        _ => 0.0,
                    })
                    .sum()
            };
            if len > budget {
                return Err(CocoError::Rle(format!(
                    "polygon {i}'s outline is {len:.0} px long, more than {MAX_OUTLINE_TURNS} \
                     times around the {w} x {h} image"
                )));
            }
        }
        Ok(Rle::from_polygons(polys, h, w))
    }

    /// Several polygons of one object, merged (what pycocotools' `annToRLE` does). As in
    /// pycocotools' `frPyObjects`, a list whose first entry has exactly four numbers is read
    /// as `[x, y, w, h]` boxes.
    pub fn from_polygons(polys: &[Vec<f64>], h: u32, w: u32) -> Rle {
        let parts: Vec<Rle> = if polys.first().is_some_and(|p| p.len() == 4) {
            polys
                .iter()
                .map(|b| {
                    // A shorter entry in a list of boxes is read with zeros (no panic);
                    // `try_from_polygons` refuses such lists.
                    let g = |k: usize| b.get(k).copied().unwrap_or(0.0);
                    Rle::from_bbox(&[g(0), g(1), g(2), g(3)], h, w)
                })
                .collect()
        } else {
            polys.iter().map(|p| Rle::from_polygon(p, h, w)).collect()
        };
        Rle::merge(&parts, false).unwrap_or_else(|| Rle::empty(w, h))
    }

    /// Rasterises a box `[x, y, w, h]` (`rleFrBbox`: the box as a polygon).
    pub fn from_bbox(bb: &[f64; 4], h: u32, w: u32) -> Rle {
        let (xs, ys) = (bb[0], bb[1]);
        let (xe, ye) = (xs + bb[2], ys + bb[3]);
        Rle::from_polygon(&[xs, ys, xs, ye, xe, ye, xe, ys], h, w)
    }
}

/// How many times around the image a polygon's outline may go (see
/// [`Rle::try_from_polygons`]); real outlines, however detailed, stay far below.
pub const MAX_OUTLINE_TURNS: f64 = 64.0;

/// Refuses masks of more pixels than a u32 run length can count (pycocotools' limit too).
fn check_pixels(h: u32, w: u32) -> Result<(), CocoError> {
    let n = h as u64 * w as u64;
    if n > u32::MAX as u64 {
        return Err(CocoError::Rle(format!(
            "a {h} x {w} mask has {n} pixels, more than 32-bit run lengths can count"
        )));
    }
    Ok(())
}

fn merge_two(a: &Rle, b: &Rle, intersect: bool) -> Rle {
    let mut cnts: Vec<u32> = Vec::new();
    let first = |r: &Rle| r.counts.first().copied().unwrap_or(0);
    let (mut ca, mut cb) = (first(a), first(b));
    let (mut va, mut vb, mut v) = (false, false, false);
    let (mut ia, mut ib) = (1usize, 1usize);
    let mut cc = 0u32;
    loop {
        let c = ca.min(cb);
        cc += c;
        let mut ct = 0u64;
        ca -= c;
        if let (0, Some(&n)) = (ca, a.counts.get(ia)) {
            ca = n;
            ia += 1;
            va = !va;
        }
        ct += ca as u64;
        cb -= c;
        if let (0, Some(&n)) = (cb, b.counts.get(ib)) {
            cb = n;
            ib += 1;
            vb = !vb;
        }
        ct += cb as u64;
        let vp = v;
        v = if intersect { va && vb } else { va || vb };
        if v != vp || ct == 0 {
            cnts.push(cc);
            cc = 0;
        }
        if ct == 0 {
            break;
        }
    }
    Rle {
        h: a.h,
        w: a.w,
        counts: cnts,
    }
}

/// Intersection-over-union of two masks (`rleIou`); with `crowd`, intersection over the
/// detection's area. `None` if the sizes differ (pycocotools reports -1).
pub fn rle_iou(dt: &Rle, gt: &Rle, crowd: bool) -> Option<f64> {
    if dt.h != gt.h || dt.w != gt.w {
        return None;
    }
    let first = |r: &Rle| r.counts.first().copied().unwrap_or(0);
    let (mut ca, mut cb) = (first(dt), first(gt));
    let (mut va, mut vb) = (false, false);
    let (mut ia, mut ib) = (1usize, 1usize);
    let (mut i, mut u) = (0u64, 0u64);
    loop {
        let c = ca.min(cb);
        if va || vb {
            u += c as u64;
            if va && vb {
                i += c as u64;
            }
        }
        let mut ct = 0u64;
        ca -= c;
        if let (0, Some(&n)) = (ca, dt.counts.get(ia)) {
            ca = n;
            ia += 1;
            va = !va;
        }
        ct += ca as u64;
        cb -= c;
        if let (0, Some(&n)) = (cb, gt.counts.get(ib)) {
            cb = n;
            ib += 1;
            vb = !vb;
        }
        ct += cb as u64;
        if ct == 0 {
            break;
        }
    }
    if i == 0 {
        return Some(0.0);
    }
    if crowd {
        u = dt.area();
    }
    Some(i as f64 / u as f64)
}

/// Box IoU as pycocotools' `bbIou` (boxes `[x, y, w, h]`); with `crowd`, intersection over the
/// detection box's area.
pub fn bbox_iou(d: &[f64; 4], g: &[f64; 4], crowd: bool) -> f64 {
    let ga = g[2] * g[3];
    let da = d[2] * d[3];
    let w = (d[2] + d[0]).min(g[2] + g[0]) - d[0].max(g[0]);
    if w <= 0.0 {
        return 0.0;
    }
    let h = (d[3] + d[1]).min(g[3] + g[1]) - d[1].max(g[1]);
    if h <= 0.0 {
        return 0.0;
    }
    let i = w * h;
    let u = if crowd { da } else { da + ga - i };
    i / u
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn string_code_round_trips_long_and_negative_deltas() {
        let r = Rle {
            h: 100,
            w: 1000,
            counts: vec![0, 5, 40000, 3, 3, 12, 59977],
        };
        let s = r.to_string_counts();
        let back = Rle::from_string_counts(&s, 100, 1000).unwrap();
        assert_eq!(back.counts, r.counts);
    }

    #[test]
    fn corrupt_counts_string_is_an_error_not_a_panic() {
        assert!(Rle::from_string_counts("52203", 5, 5).is_err());
        assert!(Rle::from_string_counts("5~", 4, 4).is_err());
        assert!(Rle::from_string_counts("5j", 4, 4).is_err());
    }

    #[test]
    fn known_pycocotools_string_for_small_square() {
        // pycocotools.mask.encode of a 4x4 mask with rows/cols 1..=2 set gives "52203".
        let mut m = vec![0u8; 16];
        for y in 1..3 {
            for x in 1..3 {
                m[y * 4 + x] = 1;
            }
        }
        let r = Rle::from_mask(&m, 4, 4);
        assert_eq!(r.counts, vec![5, 2, 2, 2, 5]);
        assert_eq!(r.to_string_counts(), "52203");
        assert_eq!(r.area(), 4);
        assert_eq!(r.bbox(), [1.0, 1.0, 2.0, 2.0]);
        assert_eq!(r.to_mask(), m);
    }

    #[test]
    fn union_and_intersection_match_pixelwise_logic() {
        let a = Rle::from_fn(7, 5, |x, y| x < 4 && y > 1);
        let b = Rle::from_fn(7, 5, |x, y| x > 2 && y < 4);
        let u = Rle::merge(&[a.clone(), b.clone()], false).unwrap();
        let i = Rle::merge(&[a.clone(), b.clone()], true).unwrap();
        assert_eq!(
            u,
            Rle::from_fn(7, 5, |x, y| (x < 4 && y > 1) || (x > 2 && y < 4))
        );
        assert_eq!(
            i,
            Rle::from_fn(7, 5, |x, y| (x < 4 && y > 1) && (x > 2 && y < 4))
        );
        let iou = rle_iou(&a, &b, false).unwrap();
        assert!((iou - i.area() as f64 / u.area() as f64).abs() < 1e-15);
    }
}
