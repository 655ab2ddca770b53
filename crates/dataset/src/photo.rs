//! The `[photo]` config section: photographic variation of the colour images (exposure, white
//! balance, sensor noise, slight defocus, JPEG compression), each off unless its key is set.
//! A scene draws one [`Photo`] per image from its own keyed stream (seed, scene, "photo",
//! lighting), saved in the recipe (`scene.json`'s `recipe.photo`); the labels never see it.

use ballast_core::SeedKey;
use ballast_render::photo::{Defocus, Photo};
use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// The `[photo]` section. Every key is optional; a missing key turns its step off.
///
/// ```toml
/// [photo]
/// exposure_ev = [-0.7, 0.7]        # shift of the metered exposure, stops, drawn uniformly
/// white_balance = 0.08             # largest warm-cool error, ln(r gain) = -ln(b gain); tint a third
/// sensor_noise_e = [800.0, 8000.0] # photo-electrons at the white point, drawn log-uniformly
/// defocus_f_number = [5.6, 11.0]   # aperture (focus at the image's median depth)
/// jpeg_quality = [75, 95]          # JPEG round trip at this quality
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct PhotoSection {
    /// Range of the exposure shift, stops.
    pub exposure_ev: Option<[f64; 2]>,
    /// Largest white-balance error (natural log of the red gain; blue gets its inverse, green
    /// a third of an independent draw).
    pub white_balance: Option<f64>,
    /// Range of the photo-electron count at the white point (log-uniform).
    pub sensor_noise_e: Option<[f64; 2]>,
    /// Range of the f-number of the thin-lens defocus.
    pub defocus_f_number: Option<[f64; 2]>,
    /// Range of the JPEG quality.
    pub jpeg_quality: Option<[u8; 2]>,
}

impl PhotoSection {
    /// Checks ranges; the error names the key and value.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |key: &str, value: String, reason: &str| ConfigError::Value {
            key: format!("photo.{key}"),
            value,
            reason: reason.into(),
        };
        let range = |key: &str, r: Option<[f64; 2]>, lo: f64, hi: f64| match r {
            Some([a, b]) if !(a.is_finite() && b.is_finite() && lo <= a && a <= b && b <= hi) => {
                Err(bad(
                    key,
                    format!("[{a}, {b}]"),
                    &format!("need {lo} <= low <= high <= {hi}"),
                ))
            }
            _ => Ok(()),
        };
        range("exposure_ev", self.exposure_ev, -4.0, 4.0)?;
        range("sensor_noise_e", self.sensor_noise_e, 10.0, 1e6)?;
        range("defocus_f_number", self.defocus_f_number, 1.0, 64.0)?;
        if let Some(w) = self.white_balance {
            if !(0.0..=0.5).contains(&w) {
                return Err(bad("white_balance", w.to_string(), "must be in 0..0.5"));
            }
        }
        if let Some([a, b]) = self.jpeg_quality {
            if !(1 <= a && a <= b && b <= 100) {
                return Err(bad(
                    "jpeg_quality",
                    format!("[{a}, {b}]"),
                    "need 1 <= low <= high <= 100",
                ));
            }
        }
        Ok(())
    }

    /// The photographic options of image `image` (lighting index) of scene `index`. Always
    /// the same draws in the same order, so turning one option on or off leaves the others'
    /// values as they were.
    pub fn sample(&self, seed: u64, index: u64, image: u64) -> Photo {
        let mut rng = SeedKey::new(seed, index, "photo").item(image).rng();
        let (u_ev, z_wb, z_tint, u_noise, u_f, u_q) = (
            rng.uniform(),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.uniform(),
            rng.uniform(),
            rng.uniform(),
        );
        let noise_seed = rng.next_u64();
        let lerp = |[a, b]: [f64; 2], u: f64| a + (b - a) * u;
        Photo {
            exposure_ev: self.exposure_ev.map_or(0.0, |r| lerp(r, u_ev) as f32),
            white_balance: self.white_balance.map(|w| {
                let (r, g) = (w * z_wb, w / 3.0 * z_tint);
                [r.exp() as f32, g.exp() as f32, (-r).exp() as f32]
            }),
            noise_full_well_e: self
                .sensor_noise_e
                .map(|[a, b]| lerp([a.ln(), b.ln()], u_noise).exp() as f32),
            defocus: self.defocus_f_number.map(|r| Defocus {
                f_number: lerp(r, u_f) as f32,
                focus_m: None,
            }),
            jpeg_quality: self
                .jpeg_quality
                .map(|[a, b]| (a as f64 + ((b - a) as f64 + 1.0) * u_q).min(b as f64) as u8),
            seed: noise_seed,
        }
    }
}

/// The photographic options of a recipe's `n` images: as recorded, or plain renders for a
/// recipe without them (written before the `[photo]` section).
pub fn photos_of(recipe: &crate::recipe::SceneRecipe, n: usize) -> Vec<Photo> {
    if recipe.photo.len() == n {
        recipe.photo.clone()
    } else {
        vec![Photo::default(); n]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_are_off_unless_set_and_draws_stay_in_their_ranges() {
        let off = PhotoSection::default().sample(4, 2, 0);
        assert_eq!(
            Photo {
                seed: off.seed,
                ..Photo::default()
            },
            off
        );
        let on = PhotoSection {
            exposure_ev: Some([-0.5, 0.5]),
            white_balance: Some(0.1),
            sensor_noise_e: Some([1000.0, 4000.0]),
            defocus_f_number: Some([5.6, 11.0]),
            jpeg_quality: Some([80, 90]),
        };
        on.validate().unwrap();
        for i in 0..50 {
            let p = on.sample(4, i, 1);
            assert!(p.exposure_ev.abs() <= 0.5);
            let wb = p.white_balance.unwrap();
            assert!((wb[0] * wb[2] - 1.0).abs() < 1e-5 && wb[0] <= 0.1f32.exp());
            assert!((1000.0..=4000.0).contains(&p.noise_full_well_e.unwrap()));
            assert!((5.6..=11.0).contains(&p.defocus.unwrap().f_number));
            assert!((80..=90).contains(&p.jpeg_quality.unwrap()));
            assert_eq!(p, on.sample(4, i, 1));
            // Each option's draw does not depend on which others are on.
            let alone = PhotoSection {
                exposure_ev: on.exposure_ev,
                ..Default::default()
            }
            .sample(4, i, 1);
            assert_eq!(alone.exposure_ev, p.exposure_ev);
        }
    }

    #[test]
    fn bad_photo_values_name_the_key() {
        let e = PhotoSection {
            jpeg_quality: Some([90, 80]),
            ..Default::default()
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("photo.jpeg_quality") && e.contains("[90, 80]"),
            "{e}"
        );
        let e = PhotoSection {
            exposure_ev: Some([f64::NAN, 1.0]),
            ..Default::default()
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(e.contains("photo.exposure_ev"), "{e}");
    }
}
