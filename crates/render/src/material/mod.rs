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
pub use texture_file::ImageTexture;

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
fn default_relief_size() -> f32 {
    0.01
}
fn default_gap_band() -> f32 {
    0.02
}

/// A surface material.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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
    /// Fracture relief: slope of a ridged relief whose features are `relief_size` across, so
    /// that a stone's large facets are not flat planes (shading normal only; 0 = none).
    #[serde(default)]
    pub relief: f32,
    /// Feature size of the fracture relief, metres (scaled to the particle: a few per facet).
    #[serde(default = "default_relief_size")]
    pub relief_size: f32,
    /// Fines lodged in the voids: the largest share (0..1) of surface they cover, reached
    /// below `fines_level` and fading out over `gap_band` above it (0 = none).
    #[serde(default)]
    pub gap_fill: f32,
    /// World height below which lodged fines cover their full share (at most the fines
    /// surface under the object), metres.
    #[serde(default)]
    pub fines_level: f32,
    /// Height above `fines_level` over which lodged fines fade out, metres.
    #[serde(default = "default_gap_band")]
    pub gap_band: f32,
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
            relief: 0.0,
            relief_size: default_relief_size(),
            gap_fill: 0.0,
            fines_level: 0.0,
            gap_band: default_gap_band(),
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
            relief: 0.0,
            relief_size: default_relief_size(),
            gap_fill: 0.0,
            fines_level: 0.0,
            gap_band: default_gap_band(),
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
        if !(self.relief >= 0.0 && self.relief <= 2.0) {
            return Err(format!("relief {} must be in [0, 2]", self.relief));
        }
        for (name, v) in [
            ("relief_size", self.relief_size),
            ("gap_band", self.gap_band),
        ] {
            if v.is_nan() || v <= 0.0 || v.is_infinite() {
                return Err(format!("{name} {v} must be > 0"));
            }
        }
        if !self.fines_level.is_finite() {
            return Err(format!("fines_level {} must be finite", self.fines_level));
        }
        for (name, v) in [
            ("dust", self.dust),
            ("wet", self.wet),
            ("gap_fill", self.gap_fill),
        ] {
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
    relief: f32,
    inv_relief: f32,
    gap_fill: f32,
    fines_level: f32,
    inv_gap_band: f32,
}

/// One look of a [`FlatMaterial`].
#[derive(Debug, Clone)]
pub enum FlatLook {
    /// A constant linear albedo.
    Constant([f32; 3]),
    /// A procedural look, by its index in [`RockLook`]'s declaration order.
    Procedural(u32),
    /// An image texture (shared between the materials that use the same file) and its tile
    /// size, metres.
    Image(Arc<ImageTexture>, f32),
}

/// A material as the plain numbers [`PreparedMaterial::shade`] works from, for upload to a
/// GPU that shades it the same way.
#[derive(Debug, Clone)]
pub struct FlatMaterial {
    /// The coarse look.
    pub coarse: FlatLook,
    /// The fines look.
    pub fine: FlatLook,
    /// Texture-mixing r.
    pub mix_r: f32,
    /// Oren–Nayar σ.
    pub roughness: f32,
    /// Bump strength.
    pub bump: f32,
    /// 1 / feature size.
    pub inv_feature: f32,
    /// Coarse tint.
    pub tint: [f32; 3],
    /// Tint of the fines coating (the tint to the power 0.75).
    pub coat_tint: [f32; 3],
    /// Dust share.
    pub dust: f32,
    /// Wetness.
    pub wet: f32,
    /// Fracture relief slope.
    pub relief: f32,
    /// 1 / relief feature size.
    pub inv_relief: f32,
    /// Lodged-fines share.
    pub gap_fill: f32,
    /// Lodged-fines level, metres.
    pub fines_level: f32,
    /// 1 / gap band.
    pub inv_gap_band: f32,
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
                    relief: m.relief,
                    inv_relief: 1.0 / m.relief_size,
                    gap_fill: m.gap_fill,
                    fines_level: m.fines_level,
                    inv_gap_band: 1.0 / m.gap_band,
                })
            })
            .collect()
    }

    /// The material as plain numbers ([`FlatMaterial`]).
    pub fn flatten(&self) -> FlatMaterial {
        let look = |l: &PreparedLook| match l {
            PreparedLook::Constant(c) => FlatLook::Constant(c.to_array()),
            PreparedLook::Procedural(r) => FlatLook::Procedural(*r as u32),
            PreparedLook::Image(t, tile) => FlatLook::Image(t.clone(), *tile),
        };
        FlatMaterial {
            coarse: look(&self.coarse),
            fine: look(&self.fine),
            mix_r: self.mix_r,
            roughness: self.roughness,
            bump: self.bump,
            inv_feature: self.inv_feature,
            tint: self.tint.to_array(),
            coat_tint: self.coat_tint.to_array(),
            dust: self.dust,
            wet: self.wet,
            relief: self.relief,
            inv_relief: self.inv_relief,
            gap_fill: self.gap_fill,
            fines_level: self.fines_level,
            inv_gap_band: self.inv_gap_band,
        }
    }

    /// Shades point `p` (metres, object frame) at world height `z` with geometric normal `n`
    /// (object frame, unit) whose world z component is `up` (1 facing the sky); `seed`
    /// decorrelates the noise of different objects.
    #[inline]
    pub fn shade(&self, p: Vec3A, n: Vec3A, up: f32, z: f32, seed: u32) -> ShadePoint {
        // A per-object shift (under 0.5 m, so image textures start at another place on each
        // stone). It must stay small: noise is evaluated at q / feature x up to 5, and an f32
        // near 10^7 (what a shift of thousands of metres gave) is quantised to whole noise
        // cells, which showed as blocks of a few pixels with straight edges.
        let shift = |bits: u32| ((seed >> bits) & 0x3ff) as f32 * (0.5 / 1024.0);
        let q = p + Vec3A::new(shift(0), shift(10), shift(20));
        let coarse = self.coarse.albedo(q, n, self.inv_feature, seed) * self.tint;
        let dust = self.dust * texture_mixing::upward_share(up);
        let lodged = if self.gap_fill > 0.0 {
            // Fines work up into the voids from their surface and lodge on ledges and in the
            // crevices between stones, so the deeper a point sits in a gap the more of it they
            // cover; less on steep or downward faces.
            let t = (1.0 - (z - self.fines_level) * self.inv_gap_band).clamp(0.0, 1.0);
            self.gap_fill * t.sqrt() * (0.5 + 0.5 * texture_mixing::upward_share(up))
        } else {
            0.0
        };
        let (albedo, fines_cover) = if self.mix_r > 0.0 || dust > 0.0 || lodged > 0.0 {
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
            if lodged > 0.0 {
                // Its own coverage field, larger than the dust's: fines fill whole crevices.
                let fill = noise::fbm(q * (0.2 * self.inv_feature), 2, seed ^ 0x9a95);
                m = m.max(texture_mixing::dust_cover(lodged, fill));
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
        let normal = if self.bump > 0.0 || self.relief > 0.0 {
            // Relief h(q) = bump fbm(q / feature) + relief ridged(q / relief_size) (grain and
            // fracture steps); shading normal n - ∇h projected on the plane. Shading only: the
            // exact passes take the geometric normal.
            let mut g = Vec3A::ZERO;
            if self.bump > 0.0 {
                g = noise::fbm_grad(q * self.inv_feature, 2, seed ^ 0xb0b) * self.bump;
            }
            if self.relief > 0.0 {
                g += noise::ridged_grad(q * self.inv_relief, 2, seed ^ 0x7e1e) * self.relief;
            }
            let gt = g - n * g.dot(n);
            let b = (n - gt).normalize_or(n);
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
                        .shade(Vec3A::new(x, y, 0.0123), Vec3A::Z, 1.0, 0.0123, seed)
                        .albedo;
                    l += 0.25 * (0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z);
                }
                l
            })
            .collect()
    }

    /// Angle (degrees) of each 1 cm block's mean shading normal from the facet's normal, over a
    /// flat 8 cm facet: how far the shading of a large facet is from a plane's.
    fn block_tilts(m: &Material) -> Vec<f32> {
        let prepared = PreparedMaterial::prepare_all(std::slice::from_ref(m))
            .unwrap()
            .remove(0);
        let mut tilts = Vec::new();
        for by in 0..8 {
            for bx in 0..8 {
                let mut sum = Vec3A::ZERO;
                for k in 0..64 {
                    let x = (bx as f32 + (k % 8) as f32 / 8.0) * 0.01;
                    let y = (by as f32 + (k / 8) as f32 / 8.0) * 0.01;
                    sum += prepared
                        .shade(Vec3A::new(x, y, 0.0), Vec3A::Z, 1.0, 0.0, 77)
                        .normal;
                }
                tilts.push(
                    sum.normalize()
                        .dot(Vec3A::Z)
                        .clamp(-1.0, 1.0)
                        .acos()
                        .to_degrees(),
                );
            }
        }
        tilts
    }

    #[test]
    fn fracture_relief_bends_large_facets_that_the_grain_bump_leaves_flat() {
        // A 60 mm stone (relief features 18 mm, as the dataset scales them): the 4 mm grain
        // bump averages out over a centimetre, so alone it leaves a facet a plane; the relief
        // tilts whole centimetre patches by several degrees.
        let grain_only = Material::default();
        let relief = Material {
            relief: 0.25,
            relief_size: 0.018,
            ..Material::default()
        };
        let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
        let (flat, bent) = (block_tilts(&grain_only), block_tilts(&relief));
        let (f, b) = (mean(&flat), mean(&bent));
        assert!(
            f < 2.0 && b > 4.0,
            "grain bump alone {f:.2} deg, with relief {b:.2} deg"
        );
        // Shading stays plausible: no patch tilted past 45 degrees.
        assert!(bent.iter().all(|t| *t < 45.0), "{bent:?}");
    }

    #[test]
    fn relief_and_lodged_fines_change_the_colour_image_but_not_the_exact_passes() {
        use crate::camera::Camera;
        use crate::light::LightingSpec;
        use crate::test_scene::rock_scene;
        let plain = rock_scene(10, 0.3, true, 4);
        let mut shaded = plain.clone();
        for m in &mut shaded.materials {
            m.relief = 0.2;
            m.relief_size = 0.01;
            m.gap_fill = 0.8;
            m.fines_level = 0.0;
            m.gap_band = 0.05;
        }
        let cam = Camera::top_down_pinhole(&plain.container, 24, 24, 40.0);
        let settings = crate::RenderSettings {
            spp: 2,
            seed: 3,
            threads: 1,
            ..Default::default()
        };
        let render = |s: &crate::RenderScene| {
            let p = crate::PreparedScene::build(s).unwrap();
            crate::render(&p, &cam, &[LightingSpec::Overcast], &settings).unwrap()
        };
        let (a, b) = (render(&plain), render(&shaded));
        assert_eq!(a.passes, b.passes);
        assert_ne!(a.images[0].1.pixels, b.images[0].1.pixels);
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
