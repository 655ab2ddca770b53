//! An opt-in denoiser for the radiance images (issue 12): non-local means guided by albedo and
//! normal, after Rousselle, Manzi and Zwicker, "Robust denoising using feature and color
//! information" (Pacific Graphics 2013). The raw render stays the product; the denoised images
//! are an extra output (`rgb_<lighting>_denoised.png`), judged by the same relMSE as the raw ones
//! (`cargo bench -p ballast-dataset --bench render_quality`, `BENCH_DENOISE=1`).
//!
//! Written here because no maintained Rust crate denoises path-traced images without a native
//! library (the `oidn` crate needs Intel's, which Debian does not package).
//!
//! **How.** Each pixel's image values are divided by its mean first-hit albedo, so the stones'
//! and fines' texture is not what the filter smooths, only the lighting on it; the result is
//! multiplied back. Each lighting's image is filtered on its own (their noise differs: sharp sun
//! shadows, smooth sky occlusion). A pixel's neighbours within [`DenoiseSettings::radius`] get a
//! weight, the product of
//! - a colour weight, from the non-local-means distance of the two pixels' patches
//!   ([`DenoiseSettings::patch`]) in that image, each squared difference less the noise it is
//!   expected to hold (the pixels' own sample variances, [`Guides::variance`]) and over that
//!   noise; and
//! - a guide weight, from the difference of the two pixels' mean normals and relative albedos,
//!   which keeps edges between stones, grains and fines that the colour alone cannot tell from
//!   noise at low spp.
//!
//! Over those weights the pixel's value is a first-order fit ([`DenoiseSettings::regression`])
//! of its neighbours' values in their normal, albedo and sun visibility ([`Guides::visibility`])
//! relative to its own, evaluated at the pixel (NFOR's idea, Bitterli et al. 2016, on these
//! weights): what the guides explain (bump shading, a shadow edge) is kept, the rest averaged.
//! Where the fit is singular the weighted mean stands.
//!
//! The filter works in bands of rows and tiles, each reading nothing but the render's own films
//! and guides, so its output is the same bytes at any thread count and band height.

use std::borrow::Borrow;

use glam::Vec3;
use rayon::prelude::*;

use crate::film::Film;
use crate::render::RenderOutput;
use crate::{RenderError, Result};

/// What the renderer gathers for the denoiser, per pixel of a render (row-major), when
/// [`crate::RenderSettings::guides`] is set.
#[derive(Debug, Clone, PartialEq)]
pub struct Guides {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Mean first-hit albedo of the pixel's samples (one for samples that see the sky).
    pub albedo: Vec<Vec3>,
    /// Mean first-hit shading normal of the pixel's samples (zero for samples that see the sky).
    pub normal: Vec<Vec3>,
    /// Per lighting, the estimated variance of each pixel's mean radiance, per channel (the
    /// sample variance over the sample count).
    pub variance: Vec<Vec<Vec3>>,
    /// Per lighting, the share of the pixel's first-vertex sun samples that reached the sun: a
    /// sun-shadow mask as the samples saw it (one where the camera sees the sky, one half for a
    /// lighting without a sun).
    pub visibility: Vec<Vec<f32>>,
}

impl Guides {
    /// Empty guides of a `width` x `height` render with `lightings` images.
    pub fn new(width: u32, height: u32, lightings: usize) -> Self {
        let n = width as usize * height as usize;
        Guides {
            width,
            height,
            albedo: vec![Vec3::ZERO; n],
            normal: vec![Vec3::ZERO; n],
            variance: vec![vec![Vec3::ZERO; n]; lightings],
            visibility: vec![vec![0.0; n]; lightings],
        }
    }
}

/// The denoiser's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DenoiseSettings {
    /// Neighbours within this many pixels (in x and y) enter a pixel's mean.
    pub radius: u32,
    /// Half-width of the patches compared for the colour weight.
    pub patch: u32,
    /// Colour bandwidth, in units of the noise: larger smooths more.
    pub k_colour: f32,
    /// Normal bandwidth: the difference of mean normals (unit vectors) at which the weight is
    /// 1/e.
    pub sigma_normal: f32,
    /// Albedo bandwidth: the relative difference of mean albedos at which the weight is 1/e.
    pub sigma_albedo: f32,
    /// Fit a first-order model of the values in the guides (normal and albedo) over the
    /// weighted neighbourhood, instead of taking the weighted mean.
    pub regression: bool,
    /// Ridge of the regression, relative to the summed weight.
    pub ridge: f32,
    /// Visibility bandwidth: the difference of sun visibility ([`Guides::visibility`])
    /// scaled by it enters the regression.
    pub sigma_visibility: f32,
}

impl Default for DenoiseSettings {
    fn default() -> Self {
        DenoiseSettings {
            radius: 5,
            patch: 1,
            k_colour: 1.0,
            sigma_normal: 0.3,
            sigma_albedo: 0.15,
            regression: true,
            ridge: 0.01,
            sigma_visibility: 0.3,
        }
    }
}

/// Regression features: constant, normal (3), albedo (3), sun visibility.
const NF: usize = 8;

/// Entries of the upper triangle of the regression's NF x NF matrix.
const NT: usize = NF * (NF + 1) / 2;

/// Neighbours whose distance exceeds this (a weight below e^-6, 0.25% of the centre's) are
/// left out: most of a window's pixels are another stone or the shadow's other side, and their
/// accumulation is most of the filter's time.
const CUTOFF: f32 = 6.0;

/// Side of the tiles the filter works in.
const TILE: usize = 32;

/// Rows of a band (a multiple of [`TILE`], so tiles do not straddle bands).
const BAND: usize = 8 * TILE;

/// Albedo floor of the demodulation, so a black texel does not divide by zero.
const ALBEDO_FLOOR: f32 = 0.01;

/// The denoised images of `films` (one per lighting, all of `guides`'s size).
pub fn denoise<F: Borrow<Film>>(
    films: &[F],
    guides: &Guides,
    s: &DenoiseSettings,
) -> Result<Vec<Film>> {
    denoise_in_bands(films, guides, s, BAND)
}

/// The name of lighting `lighting`'s denoised image (its file `rgb_<name><view suffix>.png`):
/// one rule for the renderer's writer and the dataset's COCO file of the copies.
pub fn denoised_name(lighting: &str) -> String {
    format!("{lighting}_denoised")
}

/// The denoised copies of `out`'s images, named by [`denoised_name`], from the guides the
/// render gathered ([`crate::RenderSettings::guides`], on every backend), which it takes from
/// `out` and frees. The time goes to `out.stats.denoise_seconds`.
pub fn denoise_output(out: &mut RenderOutput, s: &DenoiseSettings) -> Result<Vec<(String, Film)>> {
    let t = std::time::Instant::now();
    let guides = out.guides.take().ok_or_else(|| {
        RenderError::InvalidSetting(
            "denoise: the render gathered no guides (RenderSettings::guides was off)".into(),
        )
    })?;
    let films: Vec<&Film> = out.images.iter().map(|(_, f)| f).collect();
    let clean = denoise(&films, &guides, s)?;
    drop(guides);
    out.stats.denoise_seconds = Some(t.elapsed().as_secs_f64());
    Ok(out
        .images
        .iter()
        .map(|(n, _)| denoised_name(n))
        .zip(clean)
        .collect())
}

/// [`denoise`], `band` rows at a time (a multiple of [`TILE`]; any gives the same bytes).
fn denoise_in_bands<F: Borrow<Film>>(
    films: &[F],
    guides: &Guides,
    s: &DenoiseSettings,
    band: usize,
) -> Result<Vec<Film>> {
    let films: Vec<&Film> = films.iter().map(Borrow::borrow).collect();
    let (w, h) = (guides.width as usize, guides.height as usize);
    if films.len() != guides.variance.len()
        || films
            .iter()
            .any(|f| (f.width as usize, f.height as usize) != (w, h))
        || guides.albedo.len() != w * h
        || guides.normal.len() != w * h
        || guides.variance.iter().any(|v| v.len() != w * h)
        || guides.visibility.len() != films.len()
        || guides.visibility.iter().any(|v| v.len() != w * h)
    {
        return Err(RenderError::InvalidSetting(format!(
            "denoise: {} images and guides of {} x {} px with {} variance images do not match",
            films.len(),
            w,
            h,
            guides.variance.len()
        )));
    }
    let nl = films.len();
    let exposure: Vec<f32> = films
        .iter()
        .map(|f| crate::tonemap::exposure(f.horizontal_irradiance, 0.0))
        .collect();
    let mut out: Vec<Film> = films
        .iter()
        .map(|f| Film::new(f.width, f.height, f.horizontal_irradiance))
        .collect();
    let divisor = |p: usize| guides.albedo[p].max(Vec3::splat(ALBEDO_FLOOR));
    // Bands of rows, each with the rows its filter reads above and below, so the demodulated
    // copies the filter works on take a band's memory, not the image's (a 2500 x 2500 image
    // of four lightings would need 0.9 GB of them). A pixel's output does not depend on the
    // band it falls in: the band's planes hold every row its window reaches.
    let reach = (s.radius + s.patch) as usize;
    let tiles_x = w.div_ceil(TILE);
    for band0 in (0..h).step_by(band) {
        let band1 = (band0 + band).min(h);
        let (row0, row1) = (band0.saturating_sub(reach), (band1 + reach).min(h));
        let n = (row1 - row0) * w;
        // Demodulated, exposed values and variances, pixel-major: [pixel][lighting].
        let mut u = vec![Vec3::ZERO; n * nl];
        let mut v = vec![Vec3::ZERO; n * nl];
        let mut vis = vec![0f32; n * nl];
        let mut normal = vec![Vec3::ZERO; n];
        let mut albedo = vec![Vec3::ZERO; n];
        for i in 0..n {
            let p = row0 * w + i;
            let d = divisor(p);
            for k in 0..nl {
                u[i * nl + k] = films[k].pixels[p] * exposure[k] / d;
                v[i * nl + k] = guides.variance[k][p] * (exposure[k] * exposure[k]) / (d * d);
                vis[i * nl + k] = guides.visibility[k][p];
            }
            normal[i] = guides.normal[p];
            let a = guides.albedo[p];
            albedo[i] = a / (a.length() + ALBEDO_FLOOR);
        }
        let img = Planes {
            w,
            h,
            nl,
            row0,
            u: &u,
            v: &v,
            normal: &normal,
            albedo: &albedo,
            vis: &vis,
        };
        let tiles_y = (band1 - band0).div_ceil(TILE);
        let tiles: Vec<(usize, usize, Vec<Vec3>)> = (0..tiles_x * tiles_y)
            .into_par_iter()
            .map(|t| {
                let (x0, y0) = (t % tiles_x * TILE, band0 + t / tiles_x * TILE);
                let y1 = (y0 + TILE).min(band1);
                (x0, y0, img.filter_tile(x0, y0, y1 - y0, s))
            })
            .collect();
        for (x0, y0, vals) in tiles {
            let tw = TILE.min(w - x0);
            let th = vals.len() / (tw * nl);
            for ty in 0..th {
                for tx in 0..tw {
                    let p = (y0 + ty) * w + x0 + tx;
                    let d = divisor(p);
                    for k in 0..nl {
                        out[k].pixels[p] = vals[(ty * tw + tx) * nl + k] * d / exposure[k];
                    }
                }
            }
        }
    }
    Ok(out)
}

/// The demodulated images and guides of a band of rows, from image row `row0` on, that the
/// tiles read.
struct Planes<'a> {
    w: usize,
    h: usize,
    nl: usize,
    row0: usize,
    u: &'a [Vec3],
    v: &'a [Vec3],
    normal: &'a [Vec3],
    albedo: &'a [Vec3],
    vis: &'a [f32],
}

impl Planes<'_> {
    /// The filtered demodulated values of the tile of `th` rows at image pixel (`x0`, `y0`),
    /// [pixel][lighting].
    fn filter_tile(&self, x0: usize, y0: usize, th: usize, s: &DenoiseSettings) -> Vec<Vec3> {
        let (w, h, nl) = (self.w, self.h, self.nl);
        let tw = TILE.min(w - x0);
        // Image row y is plane row y - row0.
        let off = self.row0 * w;
        let r = s.radius as isize;
        let f = s.patch as isize;
        // The distance map covers the tile plus the patch apron.
        let (dw, dh) = (tw + 2 * f as usize, th + 2 * f as usize);
        let mut dist = vec![0f32; dw * dh * nl];
        let mut rows = vec![0f32; dw * th * nl];
        let mut num = vec![Vec3::ZERO; tw * th * nl];
        let mut den = vec![0f32; tw * th * nl];
        // Regression: per pixel and lighting the normal equations' matrix (upper triangle of
        // NF x NF) and right-hand sides (NF x 3).
        let mut xtx = if s.regression {
            vec![0f32; tw * th * nl * NT]
        } else {
            Vec::new()
        };
        let mut xty = if s.regression {
            vec![Vec3::ZERO; tw * th * nl * NF]
        } else {
            Vec::new()
        };
        let inv_sn = 1.0 / s.sigma_normal;
        let inv_sa = 1.0 / s.sigma_albedo;
        let inv_sv = 1.0 / s.sigma_visibility;
        let k2 = s.k_colour * s.k_colour;
        let inv_n = 1.0 / 3.0;
        let patch_area = ((2 * f + 1) * (2 * f + 1)) as f32;
        let clamp = |c: isize, n: usize| c.clamp(0, n as isize - 1) as usize;
        for oy in -r..=r {
            for ox in -r..=r {
                // Per-pixel colour distance between p and p + o, over the tile and its apron;
                // apron pixels outside the image are clamped to its edge.
                for dy in 0..dh {
                    let py = clamp(y0 as isize + dy as isize - f, h);
                    let qy = clamp(py as isize + oy, h);
                    for dx in 0..dw {
                        let px = clamp(x0 as isize + dx as isize - f, w);
                        let qx = clamp(px as isize + ox, w);
                        let (p, q) = (py * w + px - off, qy * w + qx - off);
                        for k in 0..nl {
                            let (up, uq) = (self.u[p * nl + k], self.u[q * nl + k]);
                            let (vp, vq) = (self.v[p * nl + k], self.v[q * nl + k]);
                            let diff = (up - uq) * (up - uq) - (vp + vp.min(vq));
                            let scale = (vp + vq) * k2 + Vec3::splat(1e-10);
                            dist[(dy * dw + dx) * nl + k] = (diff / scale).element_sum() * inv_n;
                        }
                    }
                }
                // Box filter over the patch: rows, then columns.
                for ty in 0..th {
                    for dx in 0..dw {
                        for k in 0..nl {
                            let mut acc = 0.0;
                            for j in 0..=2 * f as usize {
                                acc += dist[((ty + j) * dw + dx) * nl + k];
                            }
                            rows[(ty * dw + dx) * nl + k] = acc;
                        }
                    }
                }
                for ty in 0..th {
                    let y = y0 + ty;
                    let qy = y as isize + oy;
                    if qy < 0 || qy >= h as isize {
                        continue;
                    }
                    for tx in 0..tw {
                        let x = x0 + tx;
                        let qx = x as isize + ox;
                        if qx < 0 || qx >= w as isize {
                            continue;
                        }
                        let (p, q) = (y * w + x - off, qy as usize * w + qx as usize - off);
                        // The guide differences in bandwidths: the regression's features,
                        // and their squared lengths the guide distances.
                        let dnv = (self.normal[q] - self.normal[p]) * inv_sn;
                        let dav = (self.albedo[q] - self.albedo[p]) * inv_sa;
                        let (dn, da) = (dnv.length_squared(), dav.length_squared());
                        if dn + da > CUTOFF {
                            continue;
                        }
                        let t = ty * tw + tx;
                        let mut xv = [1.0, dnv.x, dnv.y, dnv.z, dav.x, dav.y, dav.z, 0.0];
                        for k in 0..nl {
                            xv[7] = (self.vis[q * nl + k] - self.vis[p * nl + k]) * inv_sv;
                            let mut acc = 0.0;
                            for i in 0..=2 * f as usize {
                                acc += rows[(ty * dw + tx + i) * nl + k];
                            }
                            let d = (acc / patch_area).max(0.0) + dn + da;
                            if d > CUTOFF {
                                continue;
                            }
                            let wgt = (-d).exp();
                            let uq = self.u[q * nl + k];
                            den[t * nl + k] += wgt;
                            num[t * nl + k] += uq * wgt;
                            if s.regression {
                                let m = &mut xtx[(t * nl + k) * NT..(t * nl + k + 1) * NT];
                                let mut e = 0;
                                for i in 0..NF {
                                    let wi = wgt * xv[i];
                                    for xj in &xv[i..] {
                                        m[e] += wi * xj;
                                        e += 1;
                                    }
                                }
                                let b = &mut xty[(t * nl + k) * NF..(t * nl + k + 1) * NF];
                                for (bi, xi) in b.iter_mut().zip(xv) {
                                    *bi += uq * (wgt * xi);
                                }
                            }
                        }
                    }
                }
            }
        }
        for t in 0..tw * th {
            // The centre's own weight is 1 (distance 0), so den >= 1.
            for k in 0..nl {
                let i = t * nl + k;
                num[i] /= den[i];
                if s.regression {
                    if let Some(b0) = solve_intercept(
                        &xtx[i * NT..(i + 1) * NT],
                        &xty[i * NF..(i + 1) * NF],
                        s.ridge,
                    ) {
                        num[i] = b0.max(Vec3::ZERO);
                    }
                }
            }
        }
        num
    }
}

/// The intercept of the ridge-regularised weighted least-squares fit whose normal equations are
/// `m` (upper triangle of the symmetric [`NF`] x [`NF`] matrix, row by row) and `b` (one right-hand side
/// per channel): the fitted value at the pixel itself, whose features are the origin. The ridge
/// (`ridge` times the summed weight, on the slopes only) keeps a neighbourhood whose guides barely
/// vary from fitting noise. `None` when the matrix is not positive definite.
// Index loops are how a Cholesky factorisation reads; iterators would hide the triangle.
#[allow(clippy::needless_range_loop)]
fn solve_intercept(m: &[f32], b: &[Vec3], ridge: f32) -> Option<Vec3> {
    const N: usize = NF;
    let mut a = [[0f64; N]; N];
    let mut e = 0;
    for i in 0..N {
        for j in i..N {
            a[i][j] = m[e] as f64;
            a[j][i] = m[e] as f64;
            e += 1;
        }
    }
    let lambda = ridge as f64 * a[0][0];
    for (i, row) in a.iter_mut().enumerate().skip(1) {
        row[i] += lambda;
    }
    // Cholesky: a = L L^T.
    let mut l = [[0f64; N]; N];
    for i in 0..N {
        for j in 0..=i {
            let mut sum = a[i][j];
            for k in 0..j {
                sum -= l[i][k] * l[j][k];
            }
            if i == j {
                if sum <= 1e-12 * a[0][0].max(1e-30) {
                    return None;
                }
                l[i][i] = sum.sqrt();
            } else {
                l[i][j] = sum / l[j][j];
            }
        }
    }
    let mut out = [0f64; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let mut y = [0f64; N];
        for i in 0..N {
            let mut sum = b[i][c] as f64;
            for k in 0..i {
                sum -= l[i][k] * y[k];
            }
            y[i] = sum / l[i][i];
        }
        let mut x = [0f64; N];
        for i in (0..N).rev() {
            let mut sum = y[i];
            for k in i + 1..N {
                sum -= l[k][i] * x[k];
            }
            x[i] = sum / l[i][i];
        }
        *o = x[0];
    }
    let v = Vec3::new(out[0] as f32, out[1] as f32, out[2] as f32);
    v.is_finite().then_some(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic noisy render of `lightings` images with guides: two albedo regions, a
    /// shadow edge and hash noise.
    #[allow(clippy::needless_range_loop)]
    fn noisy(w: u32, h: u32, lightings: usize) -> (Vec<Film>, Guides) {
        let mut g = Guides::new(w, h, lightings);
        let mut films = vec![Film::new(w, h, 100.0); lightings];
        let hash = |i: u64| (crate::sampler::mix64(i) >> 40) as f32 / (1u64 << 24) as f32;
        for y in 0..h as usize {
            for x in 0..w as usize {
                let p = y * w as usize + x;
                let a = if (x / 7 + y / 5) % 2 == 0 { 0.2 } else { 0.45 };
                g.albedo[p] = Vec3::splat(a);
                g.normal[p] = Vec3::new(0.1 * (x as f32 * 0.3).sin(), 0.0, 1.0).normalize();
                let lit = if x + y / 3 > w as usize / 2 { 1.0 } else { 0.1 };
                for k in 0..lightings {
                    g.visibility[k][p] = lit;
                    let n = hash((p * lightings + k) as u64) - 0.5;
                    films[k].pixels[p] = Vec3::splat(a * lit * (30.0 + 20.0 * n));
                    g.variance[k][p] = Vec3::splat((a * lit * 20.0).powi(2) / 12.0);
                }
            }
        }
        (films, g)
    }

    #[test]
    fn bands_of_any_height_give_the_same_bytes() {
        let (films, g) = noisy(40, 300, 2);
        let s = DenoiseSettings::default();
        let one = denoise_in_bands(&films, &g, &s, 1024).unwrap();
        for band in [TILE, 3 * TILE, BAND] {
            let banded = denoise_in_bands(&films, &g, &s, band).unwrap();
            for (a, b) in one.iter().zip(&banded) {
                assert_eq!(a.bits(), b.bits(), "band {band}");
            }
        }
    }

    #[test]
    fn the_regression_recovers_an_exact_linear_model() {
        // Values exactly linear in the features: the fitted intercept is the value at the
        // origin, 2, whatever the weights.
        let xs = [
            [1.0, 0.3, -0.2, 0.1, 0.0, 0.4, -0.1, 0.2],
            [1.0, -0.5, 0.1, 0.0, 0.2, -0.3, 0.3, -0.1],
            [1.0, 0.1, 0.4, -0.3, -0.2, 0.1, 0.0, 0.5],
            [1.0, 0.0, -0.1, 0.5, 0.3, 0.0, 0.2, -0.4],
            [1.0, 0.2, 0.2, 0.2, -0.4, -0.2, -0.3, 0.0],
            [1.0, -0.1, -0.4, -0.2, 0.1, 0.3, 0.4, 0.3],
            [1.0, 0.4, 0.0, 0.3, 0.0, -0.4, 0.1, -0.3],
            [1.0, -0.3, 0.3, -0.1, 0.4, 0.2, -0.2, 0.1],
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ];
        let beta = [2.0, 0.5, -1.0, 0.25, 0.7, -0.3, 0.9, 1.5];
        let mut m = [0f32; NT];
        let mut b = [Vec3::ZERO; NF];
        for (n, x) in xs.iter().enumerate() {
            let w = 0.3 + 0.1 * n as f32;
            let y: f32 = x.iter().zip(&beta).map(|(a, b)| a * b).sum();
            let mut e = 0;
            for i in 0..NF {
                for j in i..NF {
                    m[e] += w * x[i] * x[j];
                    e += 1;
                }
                b[i] += Vec3::new(y, 2.0 * y, -y) * (w * x[i]);
            }
        }
        let got = solve_intercept(&m, &b, 0.0).unwrap();
        assert!(
            (got - Vec3::new(2.0, 4.0, -2.0)).abs().max_element() < 1e-4,
            "{got}"
        );
        // A singular system (every sample at the origin) is refused, not divided by zero.
        let mut m0 = [0f32; NT];
        m0[0] = 1.0;
        assert!(solve_intercept(&m0, &[Vec3::ONE; NF], 0.0).is_none());
    }
}
