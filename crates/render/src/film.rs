//! The film: per-pixel mean linear radiance of one lighting.

use glam::Vec3;

/// A linear-radiance image, row-major from the top-left pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct Film {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Mean radiance per pixel (linear RGB, the lighting's units).
    pub pixels: Vec<Vec3>,
    /// Horizontal irradiance of the lighting (luminance), used for the exposure.
    pub horizontal_irradiance: f32,
}

impl Film {
    /// A black film.
    pub fn new(width: u32, height: u32, horizontal_irradiance: f32) -> Self {
        Film {
            width,
            height,
            pixels: vec![Vec3::ZERO; width as usize * height as usize],
            horizontal_irradiance,
        }
    }

    /// Pixel (x, y).
    pub fn at(&self, x: u32, y: u32) -> Vec3 {
        self.pixels[(y * self.width + x) as usize]
    }

    /// Mean over all pixels.
    pub fn mean(&self) -> Vec3 {
        self.pixels.iter().copied().sum::<Vec3>() / self.pixels.len().max(1) as f32
    }

    /// The bit pattern of every channel of every pixel: what "the same bytes" compares.
    pub fn bits(&self) -> Vec<u32> {
        self.pixels
            .iter()
            .flat_map(|p| p.to_array().map(f32::to_bits))
            .collect()
    }
}
