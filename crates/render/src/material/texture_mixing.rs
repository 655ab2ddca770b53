//! Adaptive texture mixing, paper Eq. (5)–(6): fines adhering to the ballast surface.
//!
//! `m(c, r) = min(1, r + r N(c))` with N(c) in [0, 1) a noise over the surface point c, and the
//! final texture `T = m T_fine + (1 - m) T_coarse`. `r` is the share of the surface covered by
//! fines and rises with the fouling index (the recipe stage chooses it); r = 0 gives the clean
//! coarse texture, r >= 1 the fines texture everywhere.

use glam::Vec3;

/// The mixing rate m(c, r) for noise value `n = N(c)` in [0, 1).
#[inline]
pub fn mixing_rate(r: f32, n: f32) -> f32 {
    (r + r * n).clamp(0.0, 1.0)
}

/// How much of a dust coating a face keeps by its orientation: `up` is the world z of its unit
/// normal; 1 on horizontal top faces, falling smoothly to 0 at 70° from horizontal (dust slides
/// off steep faces and never settles under overhangs).
#[inline]
pub fn upward_share(up: f32) -> f32 {
    let t = ((up - 0.35) / 0.6).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Dust coating: with coverage `d` in [0, 1] and a coverage field `n` (the 2-octave fbm of
/// Eq. (5), about normal with mean 0.5 and standard deviation 0.145, plus a fine speckle),
/// the weight of the fines texture. A veil rather than blobs: about the share `d` of the
/// surface where the field is highest is covered, through a smoothstep over a wide band (so
/// sparse dust thins out into grains instead of ending at an edge), and at partial opacity
/// that grows with `d` (thin dust lets the rock show through). The threshold is the field's
/// (1 - d) quantile by a logistic approximation of the normal quantile, so coverage is
/// continuous in d.
#[inline]
pub fn dust_cover(d: f32, n: f32) -> f32 {
    if d <= 0.0 {
        return 0.0;
    }
    let d = d.clamp(0.002, 0.998);
    let threshold = 0.5 - 0.145 * 0.59 * (d / (1.0 - d)).ln();
    let t = ((n - threshold) / 0.24 + 0.5).clamp(0.0, 1.0);
    dust_opacity(d) * t * t * (3.0 - 2.0 * t)
}

/// Largest weight of the dust coating for coverage `d`: thin where sparse.
#[inline]
pub fn dust_opacity(d: f32) -> f32 {
    0.5 + 0.4 * d.clamp(0.0, 1.0)
}

/// T = m T_fine + (1 - m) T_coarse.
#[inline]
pub fn mix_textures(m: f32, fine: Vec3, coarse: Vec3) -> Vec3 {
    fine * m + coarse * (1.0 - m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn larger_r_covers_more_surface_with_fines() {
        // Paper rule: a larger r gives a larger covered rate, for every noise value.
        let noise: Vec<f32> = (0..1000).map(|i| (i as f32 * 0.618_034).fract()).collect();
        let mean =
            |r: f32| noise.iter().map(|&n| mixing_rate(r, n)).sum::<f32>() / noise.len() as f32;
        assert_eq!(mean(0.0), 0.0);
        assert!((mean(1.0) - 1.0).abs() < 1e-6);
        let mut prev = 0.0;
        for k in 1..=10 {
            let m = mean(k as f32 * 0.1);
            assert!(m > prev, "r = {}: {m} <= {prev}", k as f32 * 0.1);
            prev = m;
        }
        assert_eq!(mix_textures(1.0, Vec3::ONE, Vec3::ZERO), Vec3::ONE);
        assert_eq!(mix_textures(0.0, Vec3::ONE, Vec3::ZERO), Vec3::ZERO);
    }

    #[test]
    fn dust_covers_about_the_requested_share_of_a_top_face_and_nothing_of_a_wall() {
        use crate::material::noise::fbm;
        use glam::Vec3A;
        let noise: Vec<f32> = (0..20_000)
            .map(|i| {
                fbm(
                    Vec3A::new((i % 150) as f32 * 0.21, (i / 150) as f32 * 0.23, 0.5),
                    2,
                    3,
                )
            })
            .collect();
        let share =
            |d: f32| noise.iter().map(|&n| dust_cover(d, n)).sum::<f32>() / noise.len() as f32;
        let mut prev = 0.0;
        for d in [0.05f32, 0.2, 0.4, 0.6, 0.8, 0.95] {
            let s = share(d);
            let want = d * dust_opacity(d);
            assert!((s - want).abs() < 0.08, "dust {d}: covers {s}, want {want}");
            assert!(s > prev, "dust {d}: {s} <= {prev}");
            prev = s;
        }
        assert_eq!(share(0.0), 0.0);
        assert_eq!(upward_share(1.0), 1.0);
        assert_eq!(upward_share(0.3), 0.0);
        assert_eq!(upward_share(-1.0), 0.0);
    }
}
