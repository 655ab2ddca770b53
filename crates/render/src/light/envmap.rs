//! Equirectangular environment light with importance sampling.
//!
//! Mapping (z up): a direction with polar angle θ from +z and azimuth φ = atan2(y, x) (rotated by
//! `rotation`) sits at u = φ / 2π (wrapped to [0, 1)), v = θ / π; row 0 is the zenith, as in the
//! usual lat-long HDR files. Radiance is piecewise constant per texel (nearest lookup), and the
//! sampling density is proportional to texel luminance x sin θ (a 2-D piecewise-constant
//! distribution), so the estimator's density matches the function it samples exactly.

use std::f32::consts::PI;
use std::path::Path;

use glam::{Vec3, Vec3A};

use super::distribution::Distribution2D;
use crate::{RenderError, Result};

/// An environment map in linear radiance.
#[derive(Debug, Clone)]
pub struct EnvMap {
    width: usize,
    height: usize,
    texels: Vec<Vec3>,
    dist: Option<Distribution2D>,
    rotation: f32,
}

/// An [`EnvMap`] as plain arrays, for upload to a GPU: the texels and the importance-sampling
/// tables of its [`Distribution2D`], so a device samples and evaluates it exactly as
/// [`EnvMap::sample`], [`EnvMap::eval`] and [`EnvMap::pdf`] do.
#[derive(Debug, Clone, PartialEq)]
pub struct FlatEnvMap {
    /// Texels per row.
    pub width: u32,
    /// Rows (row 0 = zenith).
    pub height: u32,
    /// Rotation about +z, radians.
    pub rotation: f32,
    /// Linear radiance, row-major.
    pub texels: Vec<[f32; 3]>,
    /// Whether the map has radiance to sample (else the tables are empty).
    pub sampled: bool,
    /// Each row's conditional segment values, row-major (`width * height`).
    pub row_func: Vec<f32>,
    /// Each row's conditional CDF, row-major (`(width + 1) * height`).
    pub row_cdf: Vec<f32>,
    /// Each row's integral (`height`).
    pub row_integral: Vec<f32>,
    /// The marginal's CDF over rows (`height + 1`).
    pub marginal_cdf: Vec<f32>,
    /// The marginal's integral (the 2-D function's integral).
    pub integral: f32,
}

/// Rec. 709 luminance of linear RGB.
#[inline]
pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// A direction's angles as every environment map looks them up: the polar coordinate v = θ / π,
/// the azimuth atan2(y, x) before a map's rotation, and sin θ. Maps differ only in their rotation,
/// so a ray that escapes computes these once for all the lightings it is weighed under (the
/// inverse trigonometry was a third of what evaluating four lightings cost).
#[derive(Debug, Clone, Copy)]
pub struct EnvDir {
    v: f32,
    azimuth: f32,
    sin_t: f32,
}

impl EnvDir {
    /// The angles of `d` (unit).
    #[inline]
    pub fn new(d: Vec3A) -> Self {
        let theta = d.z.clamp(-1.0, 1.0).acos();
        let v = (theta / PI).min(1.0 - f32::EPSILON);
        EnvDir {
            v,
            azimuth: d.y.atan2(d.x),
            sin_t: (PI * v).sin(),
        }
    }
}

/// `x.rem_euclid(1.0)`, without the `fmodf` call: for |x| < 2^23, `x - trunc(x)` is exact
/// (Sterbenz), as `x % 1.0` is, so both give the same bits; larger values keep the library call.
#[inline]
fn rem_euclid_one(x: f32) -> f32 {
    if x.abs() < 8_388_608.0 {
        let r = x - (x as i32) as f32;
        if r == 0.0 {
            // `%` keeps the sign of x on an exact zero (and -0.0 < 0.0 is false).
            0.0f32.copysign(x)
        } else if r < 0.0 {
            r + 1.0
        } else {
            r
        }
    } else {
        x.rem_euclid(1.0)
    }
}

impl EnvMap {
    /// From `width * height` linear texels (row 0 = zenith); `rotation` (radians) turns the map
    /// about +z.
    pub fn new(width: usize, height: usize, texels: Vec<Vec3>, rotation: f32) -> Self {
        assert_eq!(texels.len(), width * height, "EnvMap size");
        let func: Vec<f32> = (0..height)
            .flat_map(|v| {
                let s = (PI * (v as f32 + 0.5) / height as f32).sin();
                texels[v * width..(v + 1) * width]
                    .iter()
                    .map(move |&c| luminance(c).max(0.0) * s)
            })
            .collect();
        let dist = if func.iter().any(|&f| f > 0.0) {
            Some(Distribution2D::new(&func, width, height))
        } else {
            None
        };
        EnvMap {
            width,
            height,
            texels,
            dist,
            rotation,
        }
    }

    /// A map of one constant radiance (64 x 32 so that sampling roughly follows sin θ).
    pub fn uniform(radiance: Vec3) -> Self {
        EnvMap::new(64, 32, vec![radiance; 64 * 32], 0.0)
    }

    /// A black environment.
    pub fn black() -> Self {
        EnvMap::new(1, 1, vec![Vec3::ZERO], 0.0)
    }

    /// Tabulates `f(direction)` at texel centres.
    pub fn from_fn(width: usize, height: usize, f: impl Fn(Vec3A) -> Vec3) -> Self {
        let mut texels = Vec::with_capacity(width * height);
        for v in 0..height {
            for u in 0..width {
                let d = Self::dir_of(
                    (
                        (u as f32 + 0.5) / width as f32,
                        (v as f32 + 0.5) / height as f32,
                    ),
                    0.0,
                );
                texels.push(f(d));
            }
        }
        EnvMap::new(width, height, texels, 0.0)
    }

    /// Loads an equirectangular `.hdr` or `.exr` file, scaled by `intensity`.
    pub fn load(path: &Path, rotation: f32, intensity: f32) -> Result<Self> {
        let img = image::open(path)
            .map_err(|e| RenderError::ImageRead {
                path: path.to_path_buf(),
                reason: e.to_string(),
            })?
            .into_rgb32f();
        let (w, h) = (img.width() as usize, img.height() as usize);
        if w < 2 || h < 1 {
            return Err(RenderError::ImageRead {
                path: path.to_path_buf(),
                reason: format!("{w} x {h} is too small"),
            });
        }
        let texels: Vec<Vec3> = img
            .pixels()
            .map(|p| {
                let c = Vec3::new(p.0[0], p.0[1], p.0[2]) * intensity;
                if c.is_finite() {
                    c.max(Vec3::ZERO)
                } else {
                    Vec3::ZERO
                }
            })
            .collect();
        Ok(EnvMap::new(w, h, texels, rotation))
    }

    fn dir_of((u, v): (f32, f32), rotation: f32) -> Vec3A {
        Self::dir_at(u, (PI * v).sin_cos(), rotation)
    }

    /// The direction at azimuth coordinate `u` and polar angle θ given as (sin θ, cos θ).
    #[inline]
    fn dir_at(u: f32, (st, ct): (f32, f32), rotation: f32) -> Vec3A {
        let phi = 2.0 * PI * u + rotation;
        Vec3A::new(st * phi.cos(), st * phi.sin(), ct)
    }

    fn uv_of(&self, d: &EnvDir) -> (f32, f32) {
        let phi = d.azimuth - self.rotation;
        let u = rem_euclid_one(phi / (2.0 * PI));
        (u.min(1.0 - f32::EPSILON), d.v)
    }

    /// Radiance arriving from direction `d` (unit, pointing away from the scene).
    #[inline]
    pub fn eval(&self, d: Vec3A) -> Vec3 {
        self.eval_at(&EnvDir::new(d))
    }

    /// [`Self::eval`] for a direction whose angles are already known (the same bits).
    #[inline]
    pub fn eval_at(&self, d: &EnvDir) -> Vec3 {
        let (u, v) = self.uv_of(d);
        let iu = ((u * self.width as f32) as usize).min(self.width - 1);
        let iv = ((v * self.height as f32) as usize).min(self.height - 1);
        self.texels[iv * self.width + iu]
    }

    /// The map as plain arrays ([`FlatEnvMap`]).
    pub fn flatten(&self) -> FlatEnvMap {
        let texels = self.texels.iter().map(|t| t.to_array()).collect();
        let mut flat = FlatEnvMap {
            width: self.width as u32,
            height: self.height as u32,
            rotation: self.rotation,
            texels,
            sampled: self.dist.is_some(),
            row_func: Vec::new(),
            row_cdf: Vec::new(),
            row_integral: Vec::new(),
            marginal_cdf: Vec::new(),
            integral: 0.0,
        };
        if let Some(d) = &self.dist {
            for r in d.rows() {
                flat.row_func.extend_from_slice(r.func());
                flat.row_cdf.extend_from_slice(r.cdf());
                flat.row_integral.push(r.integral());
            }
            flat.marginal_cdf = d.marginal().cdf().to_vec();
            flat.integral = d.integral();
        }
        flat
    }

    /// Whether the map has any radiance to sample.
    pub fn is_black(&self) -> bool {
        self.dist.is_none()
    }

    /// Samples a direction: (direction, radiance, solid-angle density); None for a black map.
    pub fn sample(&self, u: [f32; 2]) -> Option<(Vec3A, Vec3, f32)> {
        let dist = self.dist.as_ref()?;
        let ([su, sv], pdf_uv) = dist.sample(u);
        // One sine for the density and the direction: `sin_cos` is `(sin, cos)`, so these are
        // the bits `sin` and `dir_of` give.
        let (sin_t, cos_t) = (PI * sv).sin_cos();
        if pdf_uv <= 0.0 || sin_t <= 0.0 {
            return None;
        }
        let d = Self::dir_at(su, (sin_t, cos_t), self.rotation);
        let iu = ((su * self.width as f32) as usize).min(self.width - 1);
        let iv = ((sv * self.height as f32) as usize).min(self.height - 1);
        Some((
            d,
            self.texels[iv * self.width + iu],
            pdf_uv / (2.0 * PI * PI * sin_t),
        ))
    }

    /// Solid-angle density of [`Self::sample`] for direction `d`.
    pub fn pdf(&self, d: Vec3A) -> f32 {
        self.pdf_at(&EnvDir::new(d))
    }

    /// [`Self::pdf`] for a direction whose angles are already known (the same bits).
    pub fn pdf_at(&self, d: &EnvDir) -> f32 {
        let Some(dist) = &self.dist else { return 0.0 };
        if d.sin_t <= 0.0 {
            return 0.0;
        }
        let (u, v) = self.uv_of(d);
        dist.pdf([u, v]) / (2.0 * PI * PI * d.sin_t)
    }

    /// Irradiance on a horizontal surface facing +z (sum over texels of L cos θ dω).
    pub fn horizontal_irradiance(&self) -> f32 {
        let mut e = 0.0f64;
        let sub = 8;
        for v in 0..self.height {
            for su in 0..sub {
                let t0 = PI as f64 * (v as f64 + su as f64 / sub as f64) / self.height as f64;
                let t1 = PI as f64 * (v as f64 + (su + 1) as f64 / sub as f64) / self.height as f64;
                // ∫ cos θ sin θ dθ over the strip, upper hemisphere only.
                let t1c = t1.min(std::f64::consts::FRAC_PI_2);
                if t0 >= t1c {
                    continue;
                }
                let w = 0.5 * (t1c.sin().powi(2) - t0.sin().powi(2));
                let dphi = 2.0 * std::f64::consts::PI / self.width as f64;
                for u in 0..self.width {
                    e += luminance(self.texels[v * self.width + u]) as f64 * w * dphi;
                }
            }
        }
        e as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rem_euclid_one_gives_the_library_bits() {
        let mut xs = vec![
            0.0f32,
            -0.0,
            1.0,
            -1.0,
            -2.0,
            0.5,
            -0.5,
            1e-30,
            -1e-30,
            f32::EPSILON,
            -f32::EPSILON,
            0.999_999_94,
            -0.999_999_94,
            8_388_607.5,
            -8_388_607.5,
            8_388_608.0,
            -1.5e9,
            f32::MAX,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ];
        let mut s = 0x2468_ace1u32;
        for _ in 0..200_000 {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            xs.push(f32::from_bits(s));
            xs.push((s as f32 / u32::MAX as f32 - 0.5) * 3.0);
        }
        for x in xs {
            let (a, b) = (rem_euclid_one(x), x.rem_euclid(1.0));
            assert!(
                a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                "x = {x}: {a} vs {b}"
            );
        }
    }

    #[test]
    fn sampled_directions_are_the_bits_of_the_texel_mapping() {
        let m = EnvMap::new(
            64,
            32,
            EnvMap::from_fn(64, 32, |d| {
                Vec3::splat(1.0 + 5.0 * d.x.max(0.0) + d.z.abs())
            })
            .texels,
            0.7,
        );
        let dist = m.dist.as_ref().unwrap();
        for k in 0..20_000 {
            let u = [(k as f32 * 0.618_034).fract(), (k as f32 + 0.5) / 20_000.0];
            let Some((d, _, pdf)) = m.sample(u) else {
                continue;
            };
            let ([su, sv], pdf_uv) = dist.sample(u);
            let want = EnvMap::dir_of((su, sv), m.rotation);
            assert_eq!(
                d.to_array().map(f32::to_bits),
                want.to_array().map(f32::to_bits)
            );
            let want_pdf = pdf_uv / (2.0 * PI * PI * (PI * sv).sin());
            assert_eq!(pdf.to_bits(), want_pdf.to_bits());
        }
    }

    #[test]
    fn shared_angles_give_the_bits_of_looking_each_map_up_alone() {
        // What eval and pdf computed before the angles were shared (inverse trigonometry per
        // call, the library's rem_euclid): every image's bytes depend on these being equal.
        let reference = |m: &EnvMap, d: Vec3A| -> (Vec3, f32) {
            let theta = d.z.clamp(-1.0, 1.0).acos();
            let phi = d.y.atan2(d.x) - m.rotation;
            let u = (phi / (2.0 * PI)).rem_euclid(1.0).min(1.0 - f32::EPSILON);
            let v = (theta / PI).min(1.0 - f32::EPSILON);
            let iu = ((u * m.width as f32) as usize).min(m.width - 1);
            let iv = ((v * m.height as f32) as usize).min(m.height - 1);
            let sin_t = (PI * v).sin();
            let pdf = match &m.dist {
                Some(dist) if sin_t > 0.0 => dist.pdf([u, v]) / (2.0 * PI * PI * sin_t),
                _ => 0.0,
            };
            (m.texels[iv * m.width + iu], pdf)
        };
        let base = EnvMap::from_fn(64, 32, |d| {
            Vec3::new(
                1.0 + 5.0 * d.x.max(0.0),
                0.5 + d.y.abs(),
                0.2 + d.z.max(0.0),
            )
        });
        let maps = [
            base.clone(),
            EnvMap::new(64, 32, base.texels.clone(), 1.3),
            EnvMap::new(64, 32, base.texels.clone(), -2.9),
            EnvMap::black(),
        ];
        let mut rng = ballast_core::Rng::from_seed(11);
        let mut dirs: Vec<Vec3A> = (0..50_000)
            .map(|_| Vec3A::from(rng.unit_vector().map(|x| x as f32)))
            .collect();
        dirs.extend([
            Vec3A::Z,
            -Vec3A::Z,
            Vec3A::X,
            -Vec3A::X,
            Vec3A::Y,
            -Vec3A::Y,
        ]);
        for d in dirs {
            let a = EnvDir::new(d);
            for m in &maps {
                let (l, p) = reference(m, d);
                assert_eq!(
                    m.eval_at(&a).to_array().map(f32::to_bits),
                    l.to_array().map(f32::to_bits),
                    "{d}"
                );
                assert_eq!(m.pdf_at(&a).to_bits(), p.to_bits(), "{d}");
            }
        }
    }

    #[test]
    fn uniform_sky_irradiance_is_pi_times_radiance() {
        let m = EnvMap::uniform(Vec3::splat(2.0));
        assert!((m.horizontal_irradiance() - 2.0 * PI).abs() < 1e-3);
    }

    #[test]
    fn sampled_direction_has_the_radiance_and_pdf_eval_reports() {
        let m = EnvMap::from_fn(32, 16, |d| {
            Vec3::splat(1.0 + 5.0 * d.x.max(0.0) + d.z.abs())
        });
        let m = EnvMap { rotation: 0.4, ..m };
        for k in 0..50 {
            let u = [(k as f32 * 0.618_034).fract(), (k as f32 + 0.5) / 50.0];
            let (d, l, pdf) = m.sample(u).unwrap();
            assert!((d.length() - 1.0).abs() < 1e-5);
            assert!((m.eval(d) - l).abs().max_element() < 1e-5);
            assert!(
                (m.pdf(d) / pdf - 1.0).abs() < 1e-3,
                "{} vs {}",
                m.pdf(d),
                pdf
            );
        }
    }
}

#[cfg(test)]
mod chi2_tests {
    use super::*;
    use crate::chi2::{chi2_sphere_test, Chi2Outcome};

    #[test]
    fn environment_importance_sampling_passes_chi_square() {
        // A map with a bright sun-like spot, a gradient and a dark band: sampling must follow
        // luminance x solid angle, including near the poles.
        let m = EnvMap::from_fn(48, 24, |d| {
            let spot = if d.dot(Vec3A::new(0.6, 0.3, 0.74).normalize()) > 0.97 {
                40.0
            } else {
                0.0
            };
            let band = if d.z.abs() < 0.15 { 0.05 } else { 1.0 };
            Vec3::new(1.0 + d.x, 0.5 + d.z * d.z, 0.3) * band + Vec3::splat(spot)
        });
        let m = EnvMap { rotation: 0.9, ..m };
        let out = chi2_sphere_test(300_000, 77, |u| m.sample(u).map(|s| s.0), |d| m.pdf(d));
        assert!(matches!(out, Chi2Outcome::Pass { .. }), "{out:?}");
    }
}
