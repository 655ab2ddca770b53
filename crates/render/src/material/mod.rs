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
}

/// What shading a point yields: albedo and the bumped shading normal (object frame).
#[derive(Debug, Clone, Copy)]
pub struct ShadePoint {
    /// Linear RGB albedo.
    pub albedo: Vec3,
    /// Unit shading normal, object frame, on the same side as the geometric normal.
    pub normal: Vec3A,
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
                })
            })
            .collect()
    }

    /// Shades point `p` (metres, object frame) with geometric normal `n` (object frame, unit);
    /// `seed` decorrelates the noise of different objects.
    #[inline]
    pub fn shade(&self, p: Vec3A, n: Vec3A, seed: u32) -> ShadePoint {
        let q = p + Vec3A::splat((seed & 0xffff) as f32 * 0.731);
        let coarse = self.coarse.albedo(q, n, self.inv_feature, seed);
        let albedo = if self.mix_r > 0.0 {
            let noise = noise::fbm(q * (0.5 * self.inv_feature), 2, seed ^ 0xf1e5);
            let m = texture_mixing::mixing_rate(self.mix_r, noise);
            let fine = self.fine.albedo(q, n, self.inv_feature, seed ^ 0x5a5a);
            texture_mixing::mix_textures(m, fine, coarse)
        } else {
            coarse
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
        }
    }
}
