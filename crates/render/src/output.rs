//! Writers: `rgb_<lighting>.png` (8-bit sRGB, see [`crate::tonemap`]), optional
//! `rgb_<lighting>.exr` (linear, the lighting's radiance units), `instance.png` (16-bit grey,
//! particle id; ids above 65,535 are refused), `depth.exr` (one f32 channel "Z", camera-space
//! metres, +inf = no hit), `normal.exr` (f32 RGB = world normal xyz) and `camera.json`
//! (OpenCV intrinsics K, R, t, the 4x4 world-to-camera matrix, image size, projection).

use std::path::{Path, PathBuf};

use ballast_core::files;
use exr::prelude::*;
use serde::Serialize;

use crate::camera::Camera;
use crate::film::Film;
use crate::passes::Passes;
use crate::photo::{develop, Photo};
use crate::render::RenderOutput;
use crate::tonemap;
use crate::{RenderError, Result};

fn werr(path: &Path, e: impl std::fmt::Display) -> RenderError {
    RenderError::Write {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

/// Tone-maps a film to an 8-bit sRGB image.
pub fn film_to_srgb8(film: &Film, exposure_ev: f32) -> image::RgbImage {
    let e = tonemap::exposure(film.horizontal_irradiance, exposure_ev);
    let mut img = image::RgbImage::new(film.width, film.height);
    for (p, c) in img.pixels_mut().zip(&film.pixels) {
        *p = image::Rgb(tonemap::to_srgb8(*c, e));
    }
    img
}

/// The instance pass as 16-bit grey; refuses ids above 65,535 with [`RenderError::IdTooLarge`].
pub fn instance_png(passes: &Passes) -> Result<image::ImageBuffer<image::Luma<u16>, Vec<u16>>> {
    if let Some(&id) = passes.instance.iter().find(|&&id| id > u16::MAX as u32) {
        return Err(RenderError::IdTooLarge { id });
    }
    let data: Vec<u16> = passes.instance.iter().map(|&i| i as u16).collect();
    Ok(image::ImageBuffer::from_raw(passes.width, passes.height, data).expect("size matches"))
}

/// Writes a one-channel f32 EXR (channel name `channel`).
pub fn write_f32_exr(
    path: &Path,
    width: u32,
    height: u32,
    channel: &str,
    values: &[f32],
) -> Result<()> {
    let ch = AnyChannel::new(channel, FlatSamples::F32(values.to_vec()));
    write_exr(path, width, height, channel, vec![ch])
}

/// Writes a linear RGB f32 EXR.
pub fn write_rgb_exr(path: &Path, width: u32, height: u32, values: &[[f32; 3]]) -> Result<()> {
    let channel = |name: &str, k: usize| {
        AnyChannel::new(
            name,
            FlatSamples::F32(values.iter().map(|v| v[k]).collect()),
        )
    };
    let channels = vec![channel("R", 0), channel("G", 1), channel("B", 2)];
    write_exr(path, width, height, "rgb", channels)
}

/// Writes one layer of f32 channels, through a temporary file: a full disk leaves an earlier
/// render's file whole.
fn write_exr(
    path: &Path,
    width: u32,
    height: u32,
    layer: &str,
    channels: Vec<AnyChannel<FlatSamples>>,
) -> Result<()> {
    let layer = Layer::new(
        (width as usize, height as usize),
        LayerAttributes::named(layer),
        DETERMINISTIC,
        AnyChannels::sort(SmallVec::from_vec(channels)),
    );
    let image = Image::from_layer(layer);
    files::write_with(path, |tmp| {
        image.write().to_file(tmp).map_err(std::io::Error::other)
    })
    .map_err(|e| werr(path, e))
}

/// Writes a PNG through a temporary file (`files::write_png`): a full disk leaves an earlier
/// render's file whole (the EXRs are written the same way).
fn write_png<P, C>(path: &Path, img: &image::ImageBuffer<P, C>) -> Result<()>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    files::write_png(path, img).map_err(|e| werr(path, e))
}

/// Lossless EXR encoding with blocks written in increasing order: exr compresses blocks in
/// parallel and, with an unspecified line order, writes them as they finish, so the same image
/// could give different bytes run to run.
const DETERMINISTIC: Encoding = Encoding {
    compression: Compression::ZIP16,
    blocks: Blocks::ScanLines,
    line_order: LineOrder::Increasing,
};

#[derive(Serialize)]
struct CameraFile<'a> {
    convention: &'static str,
    #[serde(flatten)]
    camera: &'a Camera,
    intrinsics: [[f64; 3]; 3],
    world_to_camera: [[f64; 4]; 4],
}

/// Writes `camera.json`-style metadata of `camera` to `path`.
pub fn write_camera_json(path: &Path, camera: &Camera) -> Result<()> {
    let f = CameraFile {
        convention: "OpenCV: camera x right, y down, z forward; integer pixel coordinates are pixel centres; \
                     Xc = R X + t; pinhole u = fx Xc.x/Xc.z + cx; orthographic u = fx Xc.x + cx (fx in px/m); metres",
        camera,
        intrinsics: camera.intrinsics(),
        world_to_camera: camera.world_to_camera(),
    };
    let s = serde_json::to_string_pretty(&f).map_err(|e| werr(path, e))?;
    files::write_atomic(path, s.as_bytes()).map_err(|e| werr(path, e))
}

/// Writes every image and pass of `out` into `dir` (created if needed) with file names suffixed
/// by `suffix` (e.g. `""` or `"_view2"`); returns the paths written.
pub fn write_all(
    out: &RenderOutput,
    camera: &Camera,
    dir: &Path,
    suffix: &str,
    linear_exr: bool,
    exposure_ev: f32,
) -> Result<Vec<PathBuf>> {
    let photos: Vec<Photo> = out
        .images
        .iter()
        .map(|_| Photo {
            exposure_ev,
            ..Photo::default()
        })
        .collect();
    write_all_photo(out, camera, dir, suffix, linear_exr, &photos)
}

/// Denoises `out`'s images ([`crate::denoise::denoise_output`], its default settings, which
/// takes the guides from `out`) and writes the copies as `rgb_<lighting>_denoised<suffix>.png`
/// (and `.exr` with `linear_exr`), each developed with its image's entry of `photos`.
pub fn write_denoised(
    out: &mut RenderOutput,
    camera: &Camera,
    dir: &Path,
    suffix: &str,
    linear_exr: bool,
    photos: &[Photo],
) -> Result<Vec<PathBuf>> {
    let named = crate::denoise::denoise_output(out, &crate::denoise::DenoiseSettings::default())?;
    write_photos(
        &named,
        &out.passes.depth,
        camera,
        dir,
        suffix,
        linear_exr,
        photos,
    )
}

/// Writes each named film as `rgb_<name><suffix>.png`, developed by [`crate::photo::develop`]
/// with its entry of `photos` (`depth`: the view's depth pass), and as `rgb_<name><suffix>.exr`
/// (linear) with `linear_exr`. Returns the paths written.
pub fn write_photos(
    images: &[(String, Film)],
    depth: &[f32],
    camera: &Camera,
    dir: &Path,
    suffix: &str,
    linear_exr: bool,
    photos: &[Photo],
) -> Result<Vec<PathBuf>> {
    if photos.len() != images.len() {
        return Err(werr(
            dir,
            format!(
                "{} photo settings for {} images",
                photos.len(),
                images.len()
            ),
        ));
    }
    let mut written = Vec::new();
    for ((name, film), photo) in images.iter().zip(photos) {
        let p = dir.join(format!("rgb_{name}{suffix}.png"));
        write_png(
            &p,
            &develop(film, depth, camera, photo).map_err(|e| werr(&p, e))?,
        )?;
        written.push(p);
        if linear_exr {
            let p = dir.join(format!("rgb_{name}{suffix}.exr"));
            let px: Vec<[f32; 3]> = film.pixels.iter().map(|c| c.to_array()).collect();
            write_rgb_exr(&p, film.width, film.height, &px)?;
            written.push(p);
        }
    }
    Ok(written)
}

/// [`write_all`] with each image developed by [`crate::photo::develop`] with its entry of
/// `photos` (one per image of `out`); the linear EXRs and the passes are written as rendered.
pub fn write_all_photo(
    out: &RenderOutput,
    camera: &Camera,
    dir: &Path,
    suffix: &str,
    linear_exr: bool,
    photos: &[Photo],
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| werr(dir, e))?;
    // Check ids first so a refused scene writes nothing misleading.
    let inst = instance_png(&out.passes)?;
    let mut written = write_photos(
        &out.images,
        &out.passes.depth,
        camera,
        dir,
        suffix,
        linear_exr,
        photos,
    )?;
    let p = dir.join(format!("instance{suffix}.png"));
    write_png(&p, &inst)?;
    written.push(p);
    let ps = &out.passes;
    let p = dir.join(format!("depth{suffix}.exr"));
    write_f32_exr(&p, ps.width, ps.height, "Z", &ps.depth)?;
    written.push(p);
    let p = dir.join(format!("normal{suffix}.exr"));
    write_rgb_exr(&p, ps.width, ps.height, &ps.normal)?;
    written.push(p);
    let p = dir.join(format!("camera{suffix}.json"));
    write_camera_json(&p, camera)?;
    written.push(p);
    Ok(written)
}
