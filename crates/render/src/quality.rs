//! Image error against a reference: the relative MSE of Rousselle et al. (2011), the measure the
//! issue-12 quality benchmark (`cargo bench -p ballast-dataset --bench render_quality`) and the
//! adaptive sampler's stopping test ([`crate::render::Adaptive`]) share.
//!
//! relMSE = mean over pixels and channels of (x - r)² / (r² + ε), ε = [`REL_MSE_EPSILON`], on
//! *exposed* linear radiance: each film times its lighting's exposure
//! ([`crate::tonemap::exposure`] of the film's horizontal irradiance, no EV shift). Exposed, an
//! up-facing white surface in full light reads [`crate::tonemap::KEY`] under every lighting, so ε
//! means the same in a sun image and in a shade image (raw radiance of shade is ~5x below sun's,
//! and ε would swamp it).

use crate::film::Film;
use crate::{RenderError, Result};

/// ε of the relative MSE: keeps near-black pixels from dominating it.
pub const REL_MSE_EPSILON: f64 = 0.01;

/// The relative MSE of `image` against `reference` (same size; exposure from the reference).
pub fn rel_mse(image: &Film, reference: &Film) -> Result<f64> {
    if (image.width, image.height) != (reference.width, reference.height) {
        return Err(RenderError::InvalidSetting(format!(
            "relMSE of a {} x {} image against a {} x {} reference",
            image.width, image.height, reference.width, reference.height
        )));
    }
    let e = crate::tonemap::exposure(reference.horizontal_irradiance, 0.0) as f64;
    let mut sum = 0.0;
    for (x, r) in image.pixels.iter().zip(&reference.pixels) {
        for c in 0..3 {
            let (x, r) = (x[c] as f64 * e, r[c] as f64 * e);
            sum += (x - r) * (x - r) / (r * r + REL_MSE_EPSILON);
        }
    }
    Ok(sum / (3 * image.pixels.len().max(1)) as f64)
}

/// The mean of two films of the same size (an estimate from both halves of a reference).
pub fn mean_of(a: &Film, b: &Film) -> Film {
    Film {
        pixels: a
            .pixels
            .iter()
            .zip(&b.pixels)
            .map(|(x, y)| (*x + *y) * 0.5)
            .collect(),
        ..a.clone()
    }
}

/// The relative MSE of the mean of two independent, equally good estimates `a` and `b` of one
/// image (a reference rendered in two halves with different seeds), estimated from the halves
/// alone: a - (a + b) / 2 = (a - b) / 2 has variance 2σ² / 4 = σ² / 2, the mean's own variance,
/// so relMSE(a, mean) estimates the mean's relMSE. It says how far the reference itself is from
/// the converged image, to know it is small next to the errors measured against it.
pub fn rel_mse_of_mean(a: &Film, b: &Film) -> Result<f64> {
    rel_mse(a, &mean_of(a, b))
}

/// How two renderers' images of one scene and lighting compare, from two renders of each with
/// independent seeds (`a1`, `a2` from one renderer, `b1`, `b2` from the other).
#[derive(Debug, Clone, Copy)]
pub struct Agreement {
    /// relMSE of `a1` against `b1`.
    pub between: f64,
    /// The first renderer's noise: relMSE of `a1` against `a2`, twice one render's own error.
    pub noise_a: f64,
    /// The second renderer's noise, likewise.
    pub noise_b: f64,
    /// Mean radiance of `a1`.
    pub mean_a: glam::Vec3,
    /// Mean radiance of `b1`.
    pub mean_b: glam::Vec3,
}

/// Measures how `a1` (with `a2`) and `b1` (with `b2`) agree; errors on size mismatch.
pub fn agreement(a1: &Film, a2: &Film, b1: &Film, b2: &Film) -> Result<Agreement> {
    Ok(Agreement {
        between: rel_mse(a1, b1)?,
        noise_a: rel_mse(a1, a2)?,
        noise_b: rel_mse(b1, b2)?,
        mean_a: a1.mean(),
        mean_b: b1.mean(),
    })
}

impl Agreement {
    /// The verdict: unbiased renderers give `between` about half of `noise_a + noise_b` (a bias
    /// of the noise's size doubles it), so it must stay below the sum; and the means must agree
    /// within `mean_tolerance` relative in every channel (a global bias hides in relMSE's
    /// noise otherwise).
    pub fn check(&self, mean_tolerance: f32) -> std::result::Result<(), String> {
        if self.between >= self.noise_a + self.noise_b {
            return Err(format!(
                "relMSE between the renderers {} >= noise {} + {}",
                self.between, self.noise_a, self.noise_b
            ));
        }
        let off = ((self.mean_a - self.mean_b).abs() / self.mean_b.max(glam::Vec3::splat(1e-6)))
            .max_element();
        if off >= mean_tolerance {
            return Err(format!("mean {} against {}", self.mean_a, self.mean_b));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn film(values: &[f32], e_h: f32) -> Film {
        Film {
            width: values.len() as u32,
            height: 1,
            pixels: values.iter().map(|&v| Vec3::splat(v)).collect(),
            horizontal_irradiance: e_h,
        }
    }

    #[test]
    fn rel_mse_is_zero_on_itself_and_relative_to_the_exposed_reference() {
        let e_h = std::f32::consts::PI * crate::tonemap::KEY; // exposure 1
        let r = film(&[1.0, 0.0], e_h);
        assert_eq!(rel_mse(&r, &r).unwrap(), 0.0);
        // 10% off a pixel of 1: 0.01 / 1.01; 0.1 over black: 0.01 / 0.01.
        let x = film(&[1.1, 0.1], e_h);
        let want = (0.01 / 1.01 + 1.0) / 2.0;
        assert!((rel_mse(&x, &r).unwrap() - want).abs() < 1e-6);
        // Scaling radiance and irradiance together (a dimmer lighting) changes nothing.
        let (r2, x2) = (film(&[0.2, 0.0], e_h / 5.0), film(&[0.22, 0.02], e_h / 5.0));
        assert!((rel_mse(&x2, &r2).unwrap() - want).abs() < 1e-6);
        assert!(rel_mse(&film(&[1.0], e_h), &r).is_err());
    }

    #[test]
    fn noise_of_a_two_half_mean_is_estimated_from_the_halves() {
        // Halves of a constant 1 with independent noise of standard deviation 0.1 each:
        // the mean has variance 0.005, relMSE about 0.005 / 1.01.
        let e_h = std::f32::consts::PI * crate::tonemap::KEY;
        let mut h = 0x1234_5678u64;
        let mut noisy = || {
            let v: Vec<f32> = (0..20000)
                .map(|_| {
                    // Uniform noise of standard deviation 0.1: half width 0.1 * sqrt(3).
                    h = crate::sampler::mix64(h);
                    let u = (h >> 11) as f64 / (1u64 << 53) as f64;
                    1.0 + ((u * 2.0 - 1.0) * 0.1 * 3f64.sqrt()) as f32
                })
                .collect();
            film(&v, e_h)
        };
        let (a, b) = (noisy(), noisy());
        let est = rel_mse_of_mean(&a, &b).unwrap();
        assert!((est / (0.005 / 1.01) - 1.0).abs() < 0.05, "{est}");
    }
}
