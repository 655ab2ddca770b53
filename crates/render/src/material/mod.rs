//! Materials: rough diffuse rock with bump from procedural noise, textured by a procedural solid
//! texture or a user image (triplanar), with the paper's adaptive texture mixing of fines.

pub mod bsdf;
pub mod isotropy;
pub mod noise;
pub mod procedural;
pub mod texture_file;
pub mod texture_mixing;

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

use glam::{Vec3, Vec3A};
use serde::{Deserialize, Serialize};

pub use procedural::RockLook;
use texture_file::ImageTexture;

use crate::Result;

/// Where a surface's colour comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Look {
    /// A built-in procedural solid texture.
    Procedural(RockLook),
    /// One constant albedo (linear RGB, each in [0, 1]).
    Constant([f32; 3]),
    /// A PNG / JPEG image mapped triplanarly, repeating every `tile_m` metres.
    Image {
        /// The image file.
        path: PathBuf,
        /// Tile size, metres.
        tile_m: f32,
    },
}

fn default_fine() -> Look {
    Look::Procedural(RockLook::FinesSoil)
}
fn default_roughness() -> f32 {
    0.35
}
fn default_bump() -> f32 {
    0.35
}
fn default_feature() -> f32 {
    0.004
}
fn default_tint() -> [f32; 3] {
    [1.0; 3]
}

/// A surface material.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// The coarse (clean rock, or fines-surface) texture.
    pub coarse: Look,
    /// The fines texture mixed in by [`texture_mixing`].
    #[serde(default = "default_fine")]
    pub fine: Look,
    /// Texture-mixing parameter r of paper Eq. (5) (0 = clean).
    #[serde(default)]
    pub mix_r: f32,
    /// Oren–Nayar roughness σ, radians (0 = Lambert).
    #[serde(default = "default_roughness")]
    pub roughness: f32,
    /// Bump strength (dimensionless slope of the noise relief; 0 = flat facets).
    #[serde(default = "default_bump")]
    pub bump: f32,
    /// Feature size of the procedural colour and bump noise, metres.
    #[serde(default = "default_feature")]
    pub feature_size: f32,
    /// Multiplier of the coarse albedo per channel (linear RGB): one stone's own hue and value
    /// within its look. [1, 1, 1] leaves the look as it is. Fines mixed onto the stone take
    /// its square root.
    #[serde(default = "default_tint")]
    pub tint: [f32; 3],
    /// Dust settled on top: the share (0..1) of upward-facing surface under a fines coating,
    /// falling to nothing on vertical and downward faces. Adds to the mixing of `mix_r`.
    #[serde(default)]
    pub dust: f32,
    /// Wetness (0..1): wet rock and fines are darker and more saturated (each albedo channel
    /// raised to the power 1 + wet, so the weaker channels darken most).
    #[serde(default)]
    pub wet: f32,
}

impl Default for Material {
    fn default() -> Self {
        Material {
            coarse: Look::Procedural(RockLook::Granite),
            fine: default_fine(),
            mix_r: 0.0,
            roughness: default_roughness(),
            bump: default_bump(),
            feature_size: default_feature(),
            tint: default_tint(),
            dust: 0.0,
            wet: 0.0,
        }
    }
}

impl Material {
    /// A plain diffuse material of one albedo, no bump, no mixing (tests, floors).
    pub fn constant(albedo: [f32; 3], roughness: f32) -> Self {
        Material {
            coarse: Look::Constant(albedo),
            fine: Look::Constant(albedo),
            mix_r: 0.0,
            roughness,
            bump: 0.0,
            feature_size: default_feature(),
            tint: default_tint(),
            dust: 0.0,
            wet: 0.0,
        }
    }

    /// Checks ranges; the message names the field.
    pub fn validate(&self) -> std::result::Result<(), String> {
        for (name, look) in [("coarse", &self.coarse), ("fine", &self.fine)] {
            match look {
                Look::Constant(a) if !a.iter().all(|v| (0.0..=1.0).contains(v)) => {
                    return Err(format!("{name} albedo {a:?} must be in [0, 1]"))
                }
                Look::Image { tile_m, .. } if tile_m.is_nan() || *tile_m <= 0.0 => {
                    return Err(format!("{name} tile_m {tile_m} must be > 0"))
                }
                _ => {}
            }
        }
        if !(self.mix_r >= 0.0 && self.mix_r.is_finite()) {
            return Err(format!("mix_r {} must be >= 0", self.mix_r));
        }
        if !(0.0..=1.5).contains(&self.roughness) {
            return Err(format!(
                "roughness {} must be in [0, 1.5] rad",
                self.roughness
            ));
        }
        if !(self.bump >= 0.0 && self.bump.is_finite()) {
            return Err(format!("bump {} must be >= 0", self.bump));
        }
        if self.feature_size.is_nan() || self.feature_size <= 0.0 {
            return Err(format!("feature_size {} must be > 0", self.feature_size));
        }
        if !self.tint.iter().all(|v| (0.0..=4.0).contains(v)) {
            return Err(format!("tint {:?} must be in [0, 4]", self.tint));
        }
        for (name, v) in [("dust", self.dust), ("wet", self.wet)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("{name} {v} must be in [0, 1]"));
            }
        }
        Ok(())
    }
}

#[derive(Debug, Clone)]
enum PreparedLook {
    Procedural(RockLook),
    Constant(Vec3),
    Image(Arc<ImageTexture>, f32),
}

impl PreparedLook {
    fn new(look: &Look, cache: &mut HashMap<PathBuf, Arc<ImageTexture>>) -> Result<Self> {
        Ok(match look {
            Look::Procedural(l) => PreparedLook::Procedural(*l),
            Look::Constant(a) => PreparedLook::Constant(Vec3::from(*a)),
            Look::Image { path, tile_m } => {
                let tex = match cache.get(path) {
                    Some(t) => t.clone(),
                    None => {
                        let t = Arc::new(ImageTexture::load(path)?);
                        cache.insert(path.clone(), t.clone());
                        t
                    }
                };
                PreparedLook::Image(tex, *tile_m)
            }
        })
    }

    #[inline]
    fn albedo(&self, p: Vec3A, n: Vec3A, inv_feature: f32, seed: u32) -> Vec3 {
        match self {
            PreparedLook::Procedural(l) => l.albedo(p * inv_feature, seed),
            PreparedLook::Constant(c) => *c,
            PreparedLook::Image(t, tile) => t.triplanar(p, n, *tile),
        }
    }
}

/// A material with its images loaded, ready to shade.
#[derive(Debug, Clone)]
pub struct PreparedMaterial {
    coarse: PreparedLook,
    fine: PreparedLook,
    mix_r: f32,
    /// Oren–Nayar σ.
    pub roughness: f32,
    bump: f32,
    inv_feature: f32,
    tint: Vec3,
    coat_tint: Vec3,
    dust: f32,
    wet: f32,
}

/// What shading a point yields: albedo and the bumped shading normal (object frame).
#[derive(Debug, Clone, Copy)]
pub struct ShadePoint {
    /// Linear RGB albedo.
    pub albedo: Vec3,
    /// Unit shading normal, object frame, on the same side as the geometric normal.
    pub normal: Vec3A,
    /// Weight of the fines texture in the albedo (0 = clean rock, 1 = all fines): the mixing
    /// rate of Eq. (5) combined with the dust coating.
    pub fines_cover: f32,
}

impl PreparedMaterial {
    /// Loads the images of `materials` (each file once).
    pub fn prepare_all(materials: &[Material]) -> Result<Vec<Self>> {
        let mut cache = HashMap::new();
        materials
            .iter()
            .map(|m| {
                Ok(PreparedMaterial {
                    coarse: PreparedLook::new(&m.coarse, &mut cache)?,
                    fine: PreparedLook::new(&m.fine, &mut cache)?,
                    mix_r: m.mix_r,
                    roughness: m.roughness,
                    bump: m.bump,
                    inv_feature: 1.0 / m.feature_size,
                    tint: Vec3::from(m.tint),
                    coat_tint: Vec3::from(m.tint.map(|t| t.powf(0.75))),
                    dust: m.dust,
                    wet: m.wet,
                })
            })
            .collect()
    }

    /// Shades point `p` (metres, object frame) with geometric normal `n` (object frame, unit)
    /// whose world z component is `up` (1 facing the sky); `seed` decorrelates the noise of
    /// different objects.
    #[inline]
    pub fn shade(&self, p: Vec3A, n: Vec3A, up: f32, seed: u32) -> ShadePoint {
        // A per-object shift (under 0.5 m, so image textures start at another place on each
        // stone). It must stay small: noise is evaluated at q / feature x up to 5, and an f32
        // near 10^7 (what a shift of thousands of metres gave) is quantised to whole noise
        // cells, which showed as blocks of a few pixels with straight edges.
        let shift = |bits: u32| ((seed >> bits) & 0x3ff) as f32 * (0.5 / 1024.0);
        let q = p + Vec3A::new(shift(0), shift(10), shift(20));
        let coarse = self.coarse.albedo(q, n, self.inv_feature, seed) * self.tint;
        let dust = self.dust * texture_mixing::upward_share(up);
        let (albedo, fines_cover) = if self.mix_r > 0.0 || dust > 0.0 {
            let field = noise::fbm(q * (0.5 * self.inv_feature), 2, seed ^ 0xf1e5);
            let mut m = texture_mixing::mixing_rate(self.mix_r, field);
            if dust > 0.0 {
                // The dust's coverage field: the low-frequency field of Eq. (5) roughened by a
                // fine speckle (grains of rock flour), so the coating thins out in grains.
                let speck = noise::noise(q * (5.0 * self.inv_feature), seed ^ 0xd057);
                m = m.max(texture_mixing::dust_cover(
                    dust,
                    field + 0.3 * (speck - 0.5),
                ));
            }
            // The coating takes three quarters of the stone's tint (in log terms): rock flour of the stone
            // itself and its moisture make the dust on one stone lighter or darker than on the
            // next, so fouled stones still differ from each other as real ones do.
            let fine = self.fine.albedo(q, n, self.inv_feature, seed ^ 0x5a5a) * self.coat_tint;
            (texture_mixing::mix_textures(m, fine, coarse), m)
        } else {
            (coarse, 0.0)
        };
        let albedo = if self.wet > 0.0 {
            let e = 1.0 + self.wet;
            Vec3::new(albedo.x.powf(e), albedo.y.powf(e), albedo.z.powf(e))
        } else {
            albedo
        };
        let normal = if self.bump > 0.0 {
            // Relief h(q) = fbm(q / feature); shading normal n - bump * (∇h projected on the plane).
            let g = noise::fbm_grad(q * self.inv_feature, 2, seed ^ 0xb0b);
            let gt = g - n * g.dot(n);
            let b = (n - gt * self.bump).normalize_or(n);
            if b.dot(n) > 0.05 {
                b
            } else {
                n
            }
        } else {
            n
        };
        ShadePoint {
            albedo: albedo.clamp(Vec3::ZERO, Vec3::ONE),
            normal,
            fines_cover,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::isotropy::{axis_excess, orientation_histogram};

    /// Luminance of a stone's face as shaded (look, tint, fines mixing and dust), on the plane
    /// z = 0.0123 m facing up, `n` x `n` pixels of `pixel` metres, 2 x 2 sub-samples each.
    fn face_image(m: &PreparedMaterial, n: usize, pixel: f32, seed: u32) -> Vec<f32> {
        (0..n * n)
            .map(|i| {
                let mut l = 0.0;
                for s in 0..4 {
                    let x = ((i % n) as f32 + 0.25 + 0.5 * (s % 2) as f32) * pixel;
                    let y = ((i / n) as f32 + 0.25 + 0.5 * (s / 2) as f32) * pixel;
                    let c = m
                        .shade(Vec3A::new(x, y, 0.0123), Vec3A::Z, 1.0, seed)
                        .albedo;
                    l += 0.25 * (0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z);
                }
                l
            })
            .collect()
    }

    #[test]
    fn shaded_faces_show_no_lattice_and_no_blocks() {
        // As the renderer shades a stone: seeds are 32-bit hashes of the stone's position, the
        // look is mixed with fines (Eq. 5) and dusted. Gradient energy within 7.5° of the image
        // axes over its isotropic share must stay within 1 ± 0.15 at three zooms.
        let mut worst = (1.0f64, String::new());
        for look in [RockLook::Granite, RockLook::Limestone, RockLook::Basalt] {
            let mat = Material {
                coarse: Look::Procedural(look),
                fine: Look::Procedural(RockLook::FinesSand),
                mix_r: 0.3,
                dust: 0.4,
                ..Material::default()
            };
            let prepared = PreparedMaterial::prepare_all(&[mat]).unwrap().remove(0);
            for pixel in [1.2e-5f32, 4e-5, 1.2e-4] {
                let mut h = vec![0.0; 36];
                for k in 1..=8u32 {
                    let seed = k.wrapping_mul(0x9e37_79b9) ^ 0x2545_f491;
                    let img = face_image(&prepared, 96, pixel, seed);
                    let hs = orientation_histogram(&img, 96, 96, 36);
                    h.iter_mut().zip(hs).for_each(|(a, b)| *a += b / 8.0);
                }
                let e = axis_excess(&h, 7.5);
                if (e - 1.0).abs() > (worst.0 - 1.0).abs() {
                    worst = (e, format!("{look:?} at {pixel} m per pixel"));
                }
            }
        }
        assert!(
            (worst.0 - 1.0).abs() < 0.15,
            "{}: axis excess {:.3}",
            worst.1,
            worst.0
        );
    }
}
