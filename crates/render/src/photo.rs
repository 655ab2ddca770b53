//! Photographic variation: what a real camera adds to the rendered radiance before the image
//! reaches a detector. Each step is off unless asked for; all work on the colour image only,
//! so the exact passes (ids, depth, normals) and the masks made from them never change.
//!
//! In order, as a camera takes them: defocus (a thin-lens circle of confusion per pixel from
//! the depth pass, blurring linear radiance), white balance (per-channel gains), exposure
//! (a shift of the metered exposure, stops), sensor noise (shot noise of the photo-electrons
//! plus read noise, on the exposed linear signal), the tone curve and sRGB encoding of
//! [`crate::tonemap`], then JPEG compression (encoded and decoded again, so the saved PNG holds
//! the JPEG's artefacts and the file names stay as they are).
//!
//! Everything is deterministic: the noise of pixel row y is drawn from its own stream of
//! (`seed`, y), whatever thread develops it.

use ballast_core::rng::Rng;
use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::camera::{Camera, Projection};
use crate::film::Film;
use crate::tonemap;

/// Width of the sensor the circle of confusion is measured on (full frame), metres.
pub const SENSOR_WIDTH_M: f64 = 0.036;
/// Read noise of the sensor model, electrons.
pub const READ_NOISE_E: f32 = 3.0;
/// Largest circle-of-confusion radius drawn, pixels: "slight" defocus, and the blur's cost
/// grows with its square.
pub const MAX_COC_RADIUS_PX: f32 = 4.0;

/// Thin-lens defocus of a pinhole camera's image.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Defocus {
    /// Aperture, f-number.
    pub f_number: f32,
    /// Focus distance, metres (camera-space depth); absent: the median depth of the image,
    /// where an autofocus would settle on a pile filling the frame.
    #[serde(default)]
    pub focus_m: Option<f32>,
}

/// The photographic options of one image; `Photo::default()` is the plain render.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Photo {
    /// Shift of the metered exposure, stops (0 = metered).
    #[serde(default)]
    pub exposure_ev: f32,
    /// White-balance gains on linear r, g, b (absent: neutral).
    #[serde(default)]
    pub white_balance: Option<[f32; 3]>,
    /// Sensor noise: photo-electrons at the tone curve's white point (fewer = noisier; absent:
    /// no noise). Read noise is [`READ_NOISE_E`].
    #[serde(default)]
    pub noise_full_well_e: Option<f32>,
    /// Thin-lens defocus (absent: all in focus).
    #[serde(default)]
    pub defocus: Option<Defocus>,
    /// JPEG quality 1-100 (absent: no compression).
    #[serde(default)]
    pub jpeg_quality: Option<u8>,
    /// Seed of the sensor noise.
    #[serde(default)]
    pub seed: u64,
}

/// The largest exposure shift, in stops, either way: 2^8 brighter or darker than the metered
/// white card already clips or blackens a whole image.
pub const MAX_EXPOSURE_EV: f32 = 8.0;

impl Photo {
    /// These options for the image of `role`: the same camera settings (one camera on one
    /// pass), but the sensor noise of its own exposure. With one noise seed, every frame of a
    /// camera path carried the top view's noise pattern pixel for pixel (sign correlation
    /// 0.985), a fixed pattern a model can learn. The top view keeps the recorded seed.
    pub fn for_view(&self, role: crate::camera::ViewRole) -> Photo {
        let seed = match role {
            crate::camera::ViewRole::Top => self.seed,
            other => other.seed(self.seed),
        };
        Photo {
            seed,
            ..self.clone()
        }
    }

    /// Checks ranges; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        if !self.exposure_ev.is_finite() || self.exposure_ev.abs() > MAX_EXPOSURE_EV {
            return Err(format!(
                "exposure_ev {} must be within +-{MAX_EXPOSURE_EV} stops",
                self.exposure_ev
            ));
        }
        if let Some(g) = self.white_balance {
            if !g.iter().all(|v| v.is_finite() && *v > 0.0 && *v <= 4.0) {
                return Err(format!("white_balance gains {g:?} must be in (0, 4]"));
            }
        }
        if let Some(e) = self.noise_full_well_e {
            if !(e.is_finite() && e >= 1.0) {
                return Err(format!("noise_full_well_e {e} must be >= 1 electron"));
            }
        }
        if let Some(d) = self.defocus {
            if !(d.f_number.is_finite() && d.f_number >= 0.5) {
                return Err(format!("defocus f_number {} must be >= 0.5", d.f_number));
            }
            if let Some(f) = d.focus_m {
                if !(f.is_finite() && f > 0.0) {
                    return Err(format!("defocus focus_m {f} must be > 0"));
                }
            }
        }
        if let Some(q) = self.jpeg_quality {
            if !(1..=100).contains(&q) {
                return Err(format!("jpeg_quality {q} must be in 1..100"));
            }
        }
        Ok(())
    }
}

/// The median finite depth of a depth pass (where a camera would focus), metres; 1 when the
/// pass holds no hit.
pub fn median_depth(depth: &[f32]) -> f32 {
    let mut d: Vec<f32> = depth
        .iter()
        .copied()
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    if d.is_empty() {
        return 1.0;
    }
    let mid = d.len() / 2;
    *d.select_nth_unstable_by(mid, f32::total_cmp).1
}

/// Circle-of-confusion radius in pixels of a point at depth `d` for `camera` (pinhole, a
/// full-frame sensor) with aperture `f_number` focused at `focus_m`:
/// c = f² / (N (S1 - f)) |1 - S1 / d| over the pixel pitch, halved, at most
/// [`MAX_COC_RADIUS_PX`]. 0 for an orthographic camera, which has no lens.
pub fn coc_radius_px(camera: &Camera, f_number: f32, focus_m: f32, d: f32) -> f32 {
    if camera.projection != Projection::Pinhole || !(d.is_finite() && d > 0.0) {
        return 0.0;
    }
    let pitch = SENSOR_WIDTH_M / camera.width as f64;
    let f = camera.fx * pitch;
    let s1 = focus_m as f64;
    if s1 <= f {
        return MAX_COC_RADIUS_PX;
    }
    let c = f * f / (f_number as f64 * (s1 - f)) * (1.0 - s1 / d as f64).abs();
    ((0.5 * c / pitch) as f32).min(MAX_COC_RADIUS_PX)
}

/// Blurs `film` by each pixel's circle of confusion: every pixel spreads its radiance evenly
/// over its own disc (gathered: a pixel sums the neighbours whose disc covers it, each by one
/// over its disc's area, then divides by the weights it got), so in-focus pixels stay sharp
/// and a blurred foreground spreads over the background as through a lens.
fn defocus_film(film: &Film, depth: &[f32], camera: &Camera, d: &Defocus) -> Vec<Vec3> {
    let (w, h) = (film.width as i64, film.height as i64);
    let focus = d.focus_m.unwrap_or_else(|| median_depth(depth));
    let radius: Vec<f32> = depth
        .iter()
        .map(|&z| coc_radius_px(camera, d.f_number, focus, z))
        .collect();
    let reach = radius.iter().copied().fold(0.0f32, f32::max).ceil() as i64;
    if reach == 0 {
        return film.pixels.clone();
    }
    (0..h)
        .into_par_iter()
        .flat_map_iter(|y| {
            let radius = &radius;
            (0..w).map(move |x| {
                let (mut sum, mut wsum) = (Vec3::ZERO, 0.0f32);
                for yy in (y - reach).max(0)..=(y + reach).min(h - 1) {
                    for xx in (x - reach).max(0)..=(x + reach).min(w - 1) {
                        let k = (yy * w + xx) as usize;
                        // A disc of radius r covers pixel centres within r + 0.5 (so r = 0
                        // still covers its own pixel); its area in pixels is π (r + 0.5)².
                        let r = radius[k] + 0.5;
                        let (dx, dy) = ((xx - x) as f32, (yy - y) as f32);
                        if dx * dx + dy * dy <= r * r {
                            let wt = 1.0 / (r * r);
                            sum += film.pixels[k] * wt;
                            wsum += wt;
                        }
                    }
                }
                sum / wsum
            })
        })
        .collect()
}

fn row_rng(seed: u64, y: u32) -> Rng {
    Rng::from_seed(seed ^ (y as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15))
}

/// Develops `film` into an 8-bit sRGB image as the options of `photo` say; `depth` is the
/// camera's depth pass (used by defocus only). With `Photo::default()` the result is exactly
/// [`crate::output::film_to_srgb8`] at 0 EV.
pub fn develop(
    film: &Film,
    depth: &[f32],
    camera: &Camera,
    photo: &Photo,
) -> Result<image::RgbImage, String> {
    photo.validate()?;
    let n = film.width as usize * film.height as usize;
    if film.pixels.len() != n || depth.len() != n {
        return Err(format!(
            "film of {} pixels and depth of {} for a {}x{} image",
            film.pixels.len(),
            depth.len(),
            film.width,
            film.height
        ));
    }
    let mut px = match &photo.defocus {
        Some(d) => defocus_film(film, depth, camera, d),
        None => film.pixels.clone(),
    };
    let e = tonemap::exposure(film.horizontal_irradiance, photo.exposure_ev);
    let gains = photo.white_balance.map_or(Vec3::ONE, Vec3::from);
    for p in &mut px {
        *p *= gains * e;
    }
    if let Some(full_well) = photo.noise_full_well_e {
        // Exposed values are in tone-curve units (white point WHITE); electrons scale with
        // them, and shot noise has the variance of the electron count (Gaussian here: even
        // the darkest pixels of a metered image hold tens of electrons).
        let per_unit = full_well / tonemap::WHITE;
        px.par_chunks_mut(film.width as usize)
            .enumerate()
            .for_each(|(y, row)| {
                let mut rng = row_rng(photo.seed, y as u32);
                for p in row {
                    for c in 0..3 {
                        let electrons = p[c].max(0.0) * per_unit;
                        let sigma = (electrons + READ_NOISE_E * READ_NOISE_E).sqrt();
                        p[c] = (electrons + sigma * rng.normal() as f32) / per_unit;
                    }
                }
            });
    }
    let mut img = image::RgbImage::new(film.width, film.height);
    for (o, c) in img.pixels_mut().zip(&px) {
        *o = image::Rgb(tonemap::to_srgb8(*c, 1.0));
    }
    if let Some(q) = photo.jpeg_quality {
        let mut buf = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut buf, q)
            .encode_image(&img)
            .map_err(|e| format!("jpeg encode: {e}"))?;
        img = image::load_from_memory_with_format(&buf, image::ImageFormat::Jpeg)
            .map_err(|e| format!("jpeg decode: {e}"))?
            .to_rgb8();
    }
    Ok(img)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::film_to_srgb8;

    fn test_film(w: u32, h: u32) -> (Film, Vec<f32>, Camera) {
        let mut film = Film::new(w, h, std::f32::consts::PI);
        for y in 0..h {
            for x in 0..w {
                // A checker of 4-pixel squares under a smooth ramp: edges to blur and compress.
                let v = if (x / 4 + y / 4) % 2 == 0 { 0.6 } else { 0.15 };
                let ramp = 0.5 + 0.5 * x as f32 / w as f32;
                film.pixels[(y * w + x) as usize] = Vec3::new(v * ramp, v, v * 0.8);
            }
        }
        // Depth: near on the left, far on the right.
        let depth = (0..w * h)
            .map(|i| 0.5 + 0.4 * (i % w) as f32 / w as f32)
            .collect();
        // The paper's camera: 39.6 degrees across.
        let fx = 0.5 * w as f64 / (19.8f64).to_radians().tan();
        let cam = Camera::look_at(
            Projection::Pinhole,
            (w, h),
            (fx, fx),
            [0.0, 0.0, 0.7],
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
        );
        (film, depth, cam)
    }

    #[test]
    fn default_photo_is_the_plain_tone_mapped_render() {
        let (film, depth, cam) = test_film(40, 30);
        let plain = film_to_srgb8(&film, 0.0);
        let dev = develop(&film, &depth, &cam, &Photo::default()).unwrap();
        assert_eq!(plain, dev);
    }

    fn mean_channels(img: &image::RgbImage) -> [f64; 3] {
        let mut m = [0.0; 3];
        for p in img.pixels() {
            for c in 0..3 {
                m[c] += p[c] as f64 / img.len() as f64 * 3.0;
            }
        }
        m
    }

    /// Mean absolute difference of horizontal neighbours over columns `cols`: edge energy.
    fn edge_energy(img: &image::RgbImage, cols: std::ops::Range<u32>) -> f64 {
        let mut e = 0.0;
        let mut n = 0.0;
        for y in 0..img.height() {
            for x in cols.clone() {
                e += (img.get_pixel(x + 1, y)[1] as f64 - img.get_pixel(x, y)[1] as f64).abs();
                n += 1.0;
            }
        }
        e / n
    }

    #[test]
    fn each_option_changes_the_image_as_a_camera_would_and_repeats_exactly() {
        // Wide enough that a lens's circle of confusion spans pixels.
        let (film, depth, cam) = test_film(480, 48);
        let plain = develop(&film, &depth, &cam, &Photo::default()).unwrap();
        let with = |p: Photo| {
            let a = develop(&film, &depth, &cam, &p).unwrap();
            assert!(
                a == develop(&film, &depth, &cam, &p).unwrap(),
                "{p:?} repeats"
            );
            assert!(a != plain, "{p:?} changes the image");
            a
        };
        let m0 = mean_channels(&plain);

        // Exposure: one stop up brightens every pixel that is not already white.
        let bright = with(Photo {
            exposure_ev: 1.0,
            ..Photo::default()
        });
        assert!(plain
            .pixels()
            .zip(bright.pixels())
            .all(|(a, b)| (0..3).all(|c| b[c] >= a[c])));
        assert!(mean_channels(&bright)[1] > m0[1] + 20.0);

        // White balance: warmer gains raise red and lower blue, green as it was.
        let warm = mean_channels(&with(Photo {
            white_balance: Some([1.1, 1.0, 1.0 / 1.1]),
            ..Photo::default()
        }));
        assert!(
            warm[0] > m0[0] + 2.0 && warm[2] < m0[2] - 2.0,
            "{warm:?} vs {m0:?}"
        );
        assert!((warm[1] - m0[1]).abs() < 1e-9);

        // Sensor noise: zero-mean, stronger with fewer electrons, another seed another draw.
        let noisy = |e: f32, seed: u64| {
            with(Photo {
                noise_full_well_e: Some(e),
                seed,
                ..Photo::default()
            })
        };
        let rms = |a: &image::RgbImage| {
            (a.as_raw()
                .iter()
                .zip(plain.as_raw())
                .map(|(x, y)| (*x as f64 - *y as f64).powi(2))
                .sum::<f64>()
                / a.as_raw().len() as f64)
                .sqrt()
        };
        let (n_low, n_high) = (noisy(500.0, 1), noisy(5000.0, 1));
        assert!(
            rms(&n_low) > 2.0 * rms(&n_high),
            "{} {}",
            rms(&n_low),
            rms(&n_high)
        );
        assert!((mean_channels(&n_low)[1] - m0[1]).abs() < 1.5);
        assert!(n_low != noisy(500.0, 2));

        // Defocus: focused at 0.6 m, the far right (0.9 m) loses its edges, the focus band
        // (0.6 m, a quarter of the way in) keeps them; a wider aperture blurs more.
        let blur = |f_number: f32| {
            with(Photo {
                defocus: Some(Defocus {
                    f_number,
                    focus_m: Some(0.6),
                }),
                ..Photo::default()
            })
        };
        let (wide, narrow) = (blur(2.0), blur(8.0));
        let far = 420..470;
        let focus = 116..124;
        assert!(edge_energy(&wide, far.clone()) < 0.5 * edge_energy(&plain, far.clone()));
        assert!(edge_energy(&wide, far.clone()) < edge_energy(&narrow, far.clone()));
        assert!(edge_energy(&wide, focus.clone()) > 0.7 * edge_energy(&plain, focus));

        // JPEG: a lossy copy, closer to the render at higher quality.
        let err = |q: u8| {
            rms(&with(Photo {
                jpeg_quality: Some(q),
                ..Photo::default()
            }))
        };
        let (q30, q95) = (err(30), err(95));
        assert!(q95 > 0.0 && q95 < 4.0 && q30 > q95, "q30 {q30}, q95 {q95}");
    }

    #[test]
    fn thin_lens_blur_is_zero_at_focus_and_grows_away_from_it() {
        let (_, _, cam) = test_film(2500, 2500);
        assert_eq!(coc_radius_px(&cam, 8.0, 0.7, 0.7), 0.0);
        let near = coc_radius_px(&cam, 8.0, 0.7, 0.6);
        let nearer = coc_radius_px(&cam, 8.0, 0.7, 0.55);
        assert!(near > 0.5 && nearer > near, "{near} {nearer}");
        // Stopping down halves the circle.
        assert!((coc_radius_px(&cam, 16.0, 0.7, 0.6) - near / 2.0).abs() < 1e-3);
    }
}
