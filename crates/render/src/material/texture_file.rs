//! User image textures (PNG / JPEG) applied by triplanar mapping, so library shapes need no UVs
//! (the paper used Blender's smart UV project for the same purpose).

use std::path::{Path, PathBuf};

use glam::{Vec3, Vec3A};

use crate::{RenderError, Result};

/// A tiling texture in linear RGB.
#[derive(Debug, Clone)]
pub struct ImageTexture {
    width: usize,
    height: usize,
    texels: Vec<Vec3>,
}

/// The sRGB electro-optical transfer function (decode).
#[inline]
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

impl ImageTexture {
    /// Loads an 8-bit sRGB image.
    pub fn load(path: &Path) -> Result<Self> {
        let img = image::open(path)
            .map_err(|e| RenderError::ImageRead {
                path: path.to_path_buf(),
                reason: e.to_string(),
            })?
            .into_rgb8();
        let lut: Vec<f32> = (0..256).map(|i| srgb_to_linear(i as f32 / 255.0)).collect();
        let texels = img
            .pixels()
            .map(|p| {
                Vec3::new(
                    lut[p.0[0] as usize],
                    lut[p.0[1] as usize],
                    lut[p.0[2] as usize],
                )
            })
            .collect();
        Ok(ImageTexture {
            width: img.width() as usize,
            height: img.height() as usize,
            texels,
        })
    }

    /// Width, height and the linear texels (row-major), for upload to a GPU.
    pub fn parts(&self) -> (usize, usize, &[Vec3]) {
        (self.width, self.height, &self.texels)
    }

    /// Bilinear lookup with wrap-around; (s, t) in texture repeats.
    #[inline]
    pub fn lookup(&self, s: f32, t: f32) -> Vec3 {
        let x = s.rem_euclid(1.0) * self.width as f32 - 0.5;
        let y = t.rem_euclid(1.0) * self.height as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let w = self.width as i64;
        let h = self.height as i64;
        let at = |i: i64, j: i64| self.texels[(j.rem_euclid(h) * w + i.rem_euclid(w)) as usize];
        let (i, j) = (x0 as i64, y0 as i64);
        let a = at(i, j).lerp(at(i + 1, j), fx);
        let b = at(i, j + 1).lerp(at(i + 1, j + 1), fx);
        a.lerp(b, fy)
    }

    /// Triplanar mapping: blends the three axis projections of point `p` (metres, object frame)
    /// with weights |n_i|^4 of the object-frame normal; the texture repeats every `tile` metres.
    #[inline]
    pub fn triplanar(&self, p: Vec3A, n: Vec3A, tile: f32) -> Vec3 {
        let w = n.abs().powf(4.0);
        let w = w / (w.x + w.y + w.z).max(1e-8);
        let q = p / tile;
        self.lookup(q.y, q.z) * w.x + self.lookup(q.x, q.z) * w.y + self.lookup(q.x, q.y) * w.z
    }
}

/// The PNG / JPEG files of a texture folder, sorted by name (a stable order, so a recipe can
/// refer to "texture k").
pub fn list_texture_folder(dir: &Path) -> Result<Vec<PathBuf>> {
    let rd = std::fs::read_dir(dir).map_err(|e| RenderError::ImageRead {
        path: dir.to_path_buf(),
        reason: e.to_string(),
    })?;
    let mut out: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .map(|x| {
                    matches!(
                        x.to_string_lossy().to_ascii_lowercase().as_str(),
                        "png" | "jpg" | "jpeg"
                    )
                })
                .unwrap_or(false)
        })
        .collect();
    out.sort();
    if out.is_empty() {
        return Err(RenderError::ImageRead {
            path: dir.to_path_buf(),
            reason: "no .png / .jpg / .jpeg files in the folder".into(),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triplanar_texture_from_a_png_shows_its_colours_on_each_axis() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("checker.png");
        let img = image::RgbImage::from_fn(8, 8, |x, _| {
            if x < 4 {
                image::Rgb([255, 0, 0])
            } else {
                image::Rgb([0, 0, 255])
            }
        });
        img.save(&path).unwrap();
        assert_eq!(list_texture_folder(dir.path()).unwrap(), vec![path.clone()]);
        let t = ImageTexture::load(&path).unwrap();
        // Facing +z, x in the left half of a tile -> red.
        let c = t.triplanar(Vec3A::new(0.01, 0.05, 0.0), Vec3A::Z, 0.08);
        assert!(c.x > 0.9 && c.z < 0.1, "{c}");
        // Facing +x, the y coordinate drives s: y in the right half -> blue.
        let c = t.triplanar(Vec3A::new(0.0, 0.06, 0.01), Vec3A::X, 0.08);
        assert!(c.z > 0.9 && c.x < 0.1, "{c}");
        assert!(ImageTexture::load(&dir.path().join("missing.png")).is_err());
    }
}
