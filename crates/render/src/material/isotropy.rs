//! Orientation statistics of a texture image: does the pattern favour the image axes?
//!
//! Lattice noise (value noise, unrotated Perlin) evaluated on an axis-aligned plane shows its
//! integer grid as squares, whose edges put extra gradient energy at 0° and 90°. A detector
//! trained on such images can learn the grid instead of the stone, so the procedural looks are
//! checked with this measure (see the tests of [`super::procedural`]).

/// Gradient-orientation histogram of a grey image (row-major, `w` x `h`), weighted by gradient
/// magnitude, over `bins` equal bins of [0°, 180°). Gradients are Scharr's 3x3 operator, whose
/// response to a rotated edge is nearly rotation invariant (unlike central differences, which
/// bias a smooth isotropic field towards the diagonals). The histogram sums to 1.
pub fn orientation_histogram(img: &[f32], w: usize, h: usize, bins: usize) -> Vec<f64> {
    assert_eq!(img.len(), w * h, "image size");
    let at = |x: usize, y: usize| img[y * w + x] as f64;
    let mut hist = vec![0.0f64; bins];
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let gx = 3.0 * (at(x + 1, y - 1) - at(x - 1, y - 1))
                + 10.0 * (at(x + 1, y) - at(x - 1, y))
                + 3.0 * (at(x + 1, y + 1) - at(x - 1, y + 1));
            let gy = 3.0 * (at(x - 1, y + 1) - at(x - 1, y - 1))
                + 10.0 * (at(x, y + 1) - at(x, y - 1))
                + 3.0 * (at(x + 1, y + 1) - at(x + 1, y - 1));
            let m = (gx * gx + gy * gy).sqrt();
            if m == 0.0 {
                continue;
            }
            let a = gy.atan2(gx).rem_euclid(std::f64::consts::PI);
            let k = ((a / std::f64::consts::PI * bins as f64) as usize).min(bins - 1);
            hist[k] += m;
        }
    }
    let s: f64 = hist.iter().sum();
    if s > 0.0 {
        hist.iter_mut().for_each(|v| *v /= s);
    }
    hist
}

/// How much more gradient energy lies along the image axes than on average: the mean
/// histogram density of the bins whose centre is within `half_width_deg` of 0° or 90°, over the
/// mean density of all bins. 1 for an isotropic texture; a visible square lattice gives more.
pub fn axis_excess(hist: &[f64], half_width_deg: f64) -> f64 {
    let bins = hist.len();
    let mean = 1.0 / bins as f64;
    let (mut s, mut n) = (0.0, 0usize);
    for (k, &v) in hist.iter().enumerate() {
        let c = (k as f64 + 0.5) * 180.0 / bins as f64;
        let d0 = c.min(180.0 - c);
        let d90 = (c - 90.0).abs();
        if d0 <= half_width_deg || d90 <= half_width_deg {
            s += v;
            n += 1;
        }
    }
    (s / n as f64) / mean
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_excess_is_one_for_rotated_stripes_at_45_degrees_and_large_for_a_checkerboard() {
        let (w, h) = (128, 128);
        let checker: Vec<f32> = (0..w * h)
            .map(|i| (((i % w) / 8 + (i / w) / 8) % 2) as f32)
            .collect();
        let e = axis_excess(&orientation_histogram(&checker, w, h, 36), 7.5);
        assert!(e > 3.0, "checkerboard: {e}");
        let diag: Vec<f32> = (0..w * h)
            .map(|i| (((i % w) + (i / w)) as f32 * 0.3).sin())
            .collect();
        let e = axis_excess(&orientation_histogram(&diag, w, h, 36), 7.5);
        assert!(e < 0.1, "45° stripes: {e}");
    }
}
