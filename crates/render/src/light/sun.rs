//! The sun: a disc of finite angular size and uniform radiance, sampled uniformly in its cone.

use std::f32::consts::PI;

use glam::{Vec3, Vec3A};

use crate::material::bsdf::Frame;

/// A distant disc light.
#[derive(Debug, Clone)]
pub struct Sun {
    /// Unit direction towards the sun's centre.
    pub dir: Vec3A,
    /// 1 - cos(angular radius), kept separately for precision (the sun's is about 1e-5).
    one_minus_cos: f32,
    /// Radiance of the disc (linear RGB).
    pub radiance: Vec3,
    frame: Frame,
}

impl Sun {
    /// A sun at `elevation` and `azimuth` (radians; azimuth from +x towards +y) with angular
    /// *diameter* `diameter` (radians), giving irradiance `irradiance` (per channel) on a
    /// surface facing it: radiance = E / (π sin² α) for angular radius α.
    pub fn new(elevation: f32, azimuth: f32, diameter: f32, irradiance: Vec3) -> Self {
        let dir = Vec3A::new(
            elevation.cos() * azimuth.cos(),
            elevation.cos() * azimuth.sin(),
            elevation.sin(),
        );
        let alpha = (diameter as f64 / 2.0).max(1e-5);
        let one_minus_cos = (2.0 * (alpha / 2.0).sin().powi(2)) as f32;
        let sin2 = alpha.sin().powi(2) as f32;
        Sun {
            dir,
            one_minus_cos,
            radiance: irradiance / (PI * sin2),
            frame: Frame::from_z(dir),
        }
    }

    /// 1 - cos(angular radius) (for upload to a GPU, which samples the disc as [`Self::sample`]).
    pub fn one_minus_cos(&self) -> f32 {
        self.one_minus_cos
    }

    /// Solid angle of the disc, sr.
    pub fn solid_angle(&self) -> f32 {
        2.0 * PI * self.one_minus_cos
    }

    /// Whether direction `d` (unit) lies in the disc.
    #[inline]
    pub fn contains(&self, d: Vec3A) -> bool {
        // 1 - cos of the angle to the centre, computed without cancellation.
        let diff = (d - self.dir).length_squared() * 0.5;
        diff <= self.one_minus_cos
    }

    /// A uniformly sampled direction in the disc and its solid-angle density.
    #[inline]
    pub fn sample(&self, u: [f32; 2]) -> (Vec3A, f32) {
        let omc = u[0] * self.one_minus_cos;
        let cos_t = 1.0 - omc;
        let sin_t = (omc * (2.0 - omc)).max(0.0).sqrt();
        let phi = 2.0 * PI * u[1];
        let local = Vec3A::new(sin_t * phi.cos(), sin_t * phi.sin(), cos_t);
        (self.frame.to_world(local), 1.0 / self.solid_angle())
    }

    /// Density of [`Self::sample`] at `d`.
    #[inline]
    pub fn pdf(&self, d: Vec3A) -> f32 {
        if self.contains(d) {
            1.0 / self.solid_angle()
        } else {
            0.0
        }
    }

    /// Irradiance on a horizontal surface (luminance).
    pub fn horizontal_irradiance(&self) -> f32 {
        crate::light::envmap::luminance(self.radiance)
            * PI
            * (self.one_minus_cos * (2.0 - self.one_minus_cos))
            * self.dir.z.max(0.0)
    }
}
