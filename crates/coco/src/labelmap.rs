//! Instance label maps (one image per view, each non-zero value one instance) to COCO, and
//! back.
//!
//! Accepted encodings: 8- and 16-bit grey PNG or TIFF (the value is the instance id), 32-bit
//! grey TIFF (unsigned integer samples, or signed ones that are not negative: what numpy's
//! int32 arrays save as), palette PNG (the index is the id, as in PASCAL VOC's object maps;
//! the palette's colours are not read), and 8-bit RGB / RGBA PNG or TIFF, where the id is
//! R + 256 G + 65536 B (alpha ignored; 32 bits per pixel for RGBA).

// A reader of untrusted files (issue 17): no unwrap, expect or unchecked indexing.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::collections::BTreeMap;
use std::ffi::OsString;
use std::path::{Path, PathBuf};

use image::ImageDecoder as _;
use serde_json::{Map, Value};

use crate::paths::relative_file_name;
use crate::rle::Rle;
use crate::types::{Annotation, Category, Dataset, Image, Segmentation};
use crate::CocoError;

/// A decoded label map: `w` x `h` instance ids, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LabelMap {
    /// Width in pixels.
    pub w: u32,
    /// Height in pixels.
    pub h: u32,
    /// Ids, `ids[y * w + x]`; 0 = no instance.
    pub ids: Vec<u32>,
}

/// Reads a label map in any of the accepted encodings (module docs).
pub fn read_label_map(path: &Path) -> Result<LabelMap, CocoError> {
    let err = |msg: String| CocoError::Image {
        path: path.display().to_string(),
        msg,
    };
    let file_len = std::fs::metadata(path)
        .map_err(|e| CocoError::io(path, e))?
        .len();
    let is_png = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if is_png {
        if let Some(map) = read_png_indices(path, file_len).map_err(err)? {
            return Ok(map);
        }
    }
    // Errors below are the decoder's own words; `err` adds the path once.
    let decoded = image::ImageReader::open(path)
        .map_err(|e| CocoError::io(path, e))?
        .into_decoder()
        .map_err(|e| e.to_string())
        .and_then(|d| {
            let (w, h) = d.dimensions();
            check_claim(w, h, file_len)?;
            image::DynamicImage::from_decoder(d).map_err(|e| e.to_string())
        });
    match decoded {
        Ok(img) => {
            let (w, h) = (img.width(), img.height());
            use image::DynamicImage as D;
            let ids: Vec<u32> = match img {
                D::ImageLuma8(b) => b.into_raw().into_iter().map(u32::from).collect(),
                D::ImageLumaA8(b) => b.pixels().map(|p| p.0[0] as u32).collect(),
                D::ImageLuma16(b) => b.into_raw().into_iter().map(u32::from).collect(),
                D::ImageLumaA16(b) => b.pixels().map(|p| p.0[0] as u32).collect(),
                D::ImageRgb8(b) => b.pixels().map(|p| rgb_id(p.0[0], p.0[1], p.0[2])).collect(),
                D::ImageRgba8(b) => b.pixels().map(|p| rgb_id(p.0[0], p.0[1], p.0[2])).collect(),
                other => {
                    return Err(err(format!(
                        "unsupported label-map pixel type {:?} (use 8/16-bit grey, 32-bit grey TIFF or 8-bit RGB(A))",
                        other.color()
                    )))
                }
            };
            Ok(LabelMap { w, h, ids })
        }
        Err(e) => {
            let is_tiff = path
                .extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| e.eq_ignore_ascii_case("tif") || e.eq_ignore_ascii_case("tiff"));
            if is_tiff {
                read_tiff_u32(path).map_err(|e2| err(format!("{e}; as 32-bit grey TIFF: {e2}")))
            } else {
                Err(err(e))
            }
        }
    }
}

/// Most pixels one byte of a label-map file can stand for: LZW (TIFF) at its best codes
/// 4096 bytes in 12 bits and deflate (PNG) about 1032 to 1, so no honest file claims more.
/// Bounding the claimed size by the file size makes a 100-byte file that claims 10^9 pixels
/// fail before the decoder allocates gigabytes.
pub const MAX_PIXELS_PER_FILE_BYTE: u64 = 4096;

/// Most pixels in one label map: 16384 x 16384, the largest render. A map is held as 32-bit
/// ids beside its decoded image, up to 8 bytes a pixel, so this bounds one map to 2 GB; a
/// 60000 x 60000 map (a 3.5 MB file of mostly background) asked for 18 GB and aborted where
/// memory was short: such a map is to be cut into tiles.
pub const MAX_LABEL_PIXELS: u64 = 16384 * 16384;

/// Refuses dimensions beyond [`MAX_LABEL_PIXELS`], or that the file is too small to hold (see
/// [`MAX_PIXELS_PER_FILE_BYTE`]).
fn check_claim(w: u32, h: u32, file_len: u64) -> Result<(), String> {
    let pixels = w as u64 * h as u64;
    let most = file_len.saturating_mul(MAX_PIXELS_PER_FILE_BYTE);
    if pixels > most {
        return Err(format!(
            "the header claims {w} x {h} = {pixels} pixels, more than a {file_len}-byte file \
             can hold (at most {most})"
        ));
    }
    if pixels > MAX_LABEL_PIXELS {
        return Err(format!(
            "{w} x {h} = {pixels} pixels: at most {MAX_LABEL_PIXELS} (16384 x 16384) in one \
             label map; cut it into tiles"
        ));
    }
    Ok(())
}

fn rgb_id(r: u8, g: u8, b: u8) -> u32 {
    r as u32 | (g as u32) << 8 | (b as u32) << 16
}

/// A palette PNG's indices, or `None` for any other PNG. `image` applies the palette, which
/// would make every index a colour and index 0 (the background) an instance; the `png` crate
/// (already under `image`) gives the indices themselves.
fn read_png_indices(path: &Path, file_len: u64) -> Result<Option<LabelMap>, String> {
    let f = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut dec = png::Decoder::new(std::io::BufReader::new(f));
    let info = dec.read_header_info().map_err(|e| e.to_string())?;
    if info.color_type != png::ColorType::Indexed {
        return Ok(None);
    }
    let (w, h, bits) = (info.width, info.height, info.bit_depth as usize);
    check_claim(w, h, file_len)?;
    dec.set_transformations(png::Transformations::IDENTITY);
    let mut reader = dec.read_info().map_err(|e| e.to_string())?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| format!("{w} x {h} pixels do not fit in memory"))?;
    let mut buf = vec![0u8; size];
    let out = reader.next_frame(&mut buf).map_err(|e| e.to_string())?;
    if out.line_size == 0 || !matches!(bits, 1 | 2 | 4 | 8) {
        return Err(format!(
            "palette PNG of {bits}-bit indices and {} bytes a row",
            out.line_size
        ));
    }
    let mask = ((1u16 << bits) - 1) as u8;
    let mut ids = Vec::with_capacity(w as usize * h as usize);
    for row in buf.chunks(out.line_size).take(h as usize) {
        for x in 0..w as usize {
            let bit = x * bits;
            let byte = *row
                .get(bit / 8)
                .ok_or_else(|| format!("row of {} bytes is short", row.len()))?;
            ids.push(((byte >> (8 - bits - bit % 8)) & mask) as u32);
        }
    }
    if ids.len() != w as usize * h as usize {
        return Err(format!(
            "{} indices decoded for {w} x {h} pixels",
            ids.len()
        ));
    }
    Ok(Some(LabelMap { w, h, ids }))
}

/// image 0.25 rejects 32-bit grey TIFFs, so those go through the `tiff` crate directly.
fn read_tiff_u32(path: &Path) -> Result<LabelMap, String> {
    let f = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut dec =
        tiff::decoder::Decoder::new(std::io::BufReader::new(f)).map_err(|e| e.to_string())?;
    let ct = dec.colortype().map_err(|e| e.to_string())?;
    if ct != tiff::ColorType::Gray(32) {
        return Err(format!("colour type {ct:?}"));
    }
    let (w, h) = dec.dimensions().map_err(|e| e.to_string())?;
    let file_len = std::fs::metadata(path).map_err(|e| e.to_string())?.len();
    check_claim(w, h, file_len)?;
    match dec.read_image().map_err(|e| e.to_string())? {
        tiff::decoder::DecodingResult::U32(ids) if ids.len() as u64 == w as u64 * h as u64 => {
            Ok(LabelMap { w, h, ids })
        }
        tiff::decoder::DecodingResult::U32(ids) => Err(format!(
            "{} samples decoded for {w} x {h} pixels (more than one sample per pixel?)",
            ids.len()
        )),
        // numpy's int32 label arrays save as signed samples; ids are never negative.
        tiff::decoder::DecodingResult::I32(v) if v.len() as u64 == w as u64 * h as u64 => {
            let ids = v
                .iter()
                .enumerate()
                .map(|(k, &id)| {
                    u32::try_from(id).map_err(|_| {
                        let k = k as u64;
                        format!(
                            "pixel ({}, {}) holds {id}: an instance id cannot be negative",
                            k % w as u64,
                            k / w as u64
                        )
                    })
                })
                .collect::<Result<_, _>>()?;
            Ok(LabelMap { w, h, ids })
        }
        _ => Err("32-bit samples that are not integers".into()),
    }
}

impl LabelMap {
    /// Masks of each non-zero id, in increasing id order.
    pub fn instances(&self) -> Vec<(u32, Rle)> {
        let mut ids: Vec<u32> = self.ids.iter().copied().filter(|&v| v != 0).collect();
        ids.sort_unstable();
        ids.dedup();
        // One pass over the pixels in column-major order builds every instance's runs.
        let mut runs: BTreeMap<u32, (Vec<u32>, u64)> =
            ids.iter().map(|&i| (i, (Vec::new(), 0u64))).collect();
        let (w, h) = (self.w as usize, self.h as usize);
        for x in 0..w {
            for y in 0..h {
                let Some(&v) = self.ids.get(y * w + x) else {
                    continue;
                };
                if v == 0 {
                    continue;
                }
                let p = (x * h + y) as u64;
                let Some((c, end)) = runs.get_mut(&v) else {
                    continue; // every non-zero id has an entry (collected above)
                };
                // counts alternate bg, fg; `end` is the pixel index after the last fg run.
                if let (Some(last), true) = (c.last_mut(), *end == p) {
                    *last += 1;
                } else {
                    c.push((p - *end) as u32);
                    c.push(1);
                }
                *end = p + 1;
            }
        }
        let total = (w * h) as u64;
        runs.into_iter()
            .map(|(id, (mut c, end))| {
                c.push((total - end) as u32);
                (
                    id,
                    Rle {
                        h: self.h,
                        w: self.w,
                        counts: c,
                    },
                )
            })
            .collect()
    }
}

/// Photo extensions [`from_label_maps`] pairs a label map with, by file stem.
pub const PHOTO_EXTENSIONS: [&str; 6] = ["png", "jpg", "jpeg", "tif", "tiff", "bmp"];

/// The photos in `photos` by file stem ([`PHOTO_EXTENSIONS`], any case), read once for all
/// maps.
fn photos_by_stem(photos: &Path) -> Result<BTreeMap<OsString, Vec<PathBuf>>, CocoError> {
    let mut by_stem = BTreeMap::<OsString, Vec<PathBuf>>::new();
    for e in std::fs::read_dir(photos).map_err(|e| CocoError::io(photos, e))? {
        let p = e.map_err(|e| CocoError::io(photos, e))?.path();
        let photo = p
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| PHOTO_EXTENSIONS.iter().any(|x| e.eq_ignore_ascii_case(x)));
        if let (true, Some(stem)) = (photo, p.file_stem()) {
            by_stem.entry(stem.to_os_string()).or_default().push(p);
        }
    }
    for v in by_stem.values_mut() {
        v.sort();
    }
    Ok(by_stem)
}

/// The photo of the label map `map` in `photos` (indexed by [`photos_by_stem`]): exactly one
/// file of its stem other than the map itself (photos may sit beside their maps), of the
/// map's size.
fn photo_of(
    map: &Path,
    photos: &Path,
    by_stem: &BTreeMap<OsString, Vec<PathBuf>>,
    w: u32,
    h: u32,
) -> Result<PathBuf, CocoError> {
    let stem = map.file_stem().unwrap_or_default();
    let itself = crate::paths::normalise(map);
    let found: Vec<&PathBuf> = by_stem
        .get(stem)
        .map(|v| {
            v.iter()
                .filter(|p| crate::paths::normalise(p) != itself)
                .collect()
        })
        .unwrap_or_default();
    let photo = match found.as_slice() {
        [one] => (*one).clone(),
        [] => {
            return Err(CocoError::invalid(
                map,
                format!(
                    "no photo named {}.<{}> in {}",
                    stem.to_string_lossy(),
                    PHOTO_EXTENSIONS.join("|"),
                    photos.display()
                ),
            ))
        }
        several => {
            let names: Vec<String> = several
                .iter()
                .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
                .collect();
            return Err(CocoError::invalid(
                map,
                format!(
                    "{} photos in {} could be its image: {}",
                    several.len(),
                    photos.display(),
                    names.join(", ")
                ),
            ));
        }
    };
    let (pw, ph) = crate::photo::whole_size(&photo)?;
    if (pw, ph) != (w, h) {
        // A map drawn over the photo as a viewer shows it, turned by its EXIF orientation.
        let hint = match crate::photo::turned(&photo) {
            Some(o @ 5..=8) if (ph, pw) == (w, h) => format!(
                " as stored; its EXIF orientation {o} shows it turned to {w} x {h}, which PIL \
                 and pycocotools do not do: turn its pixels (`mogrify -auto-orient`)"
            ),
            _ => String::new(),
        };
        return Err(CocoError::invalid(
            map,
            format!(
                "is {w} x {h}, its photo {} is {pw} x {ph}{hint}",
                photo.display()
            ),
        ));
    }
    Ok(photo)
}

/// Converts every label map in `dir` (`.png`, `.tif`, `.tiff`, sorted by name) into a COCO
/// dataset with one category `category`; each annotation keeps its map value as `label`.
/// Values in `ignore` are background, as 0 is: PASCAL VOC's object maps, for one, mark
/// uncertain boundaries with 255, which is no object. With `photos`, each image's `file_name`
/// is the photo of the map's file stem there (of the map's size); without, the map itself,
/// which suits evaluation but is no image to train on. `file_name`s are relative to `out_dir`.
pub fn from_label_maps(
    dir: &Path,
    photos: Option<&Path>,
    out_dir: &Path,
    category: &str,
    ignore: &[u32],
) -> Result<Dataset, CocoError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| CocoError::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                ["png", "tif", "tiff"]
                    .iter()
                    .any(|x| e.eq_ignore_ascii_case(x))
            })
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(CocoError::invalid(
            dir,
            "no .png/.tif/.tiff label maps in this folder",
        ));
    }
    let mut ds = Dataset {
        categories: vec![Category {
            id: 1,
            name: category.to_string(),
            supercategory: None,
            extra: Map::new(),
        }],
        ..Dataset::default()
    };
    let by_stem = photos.map(photos_by_stem).transpose()?;
    for (i, f) in files.iter().enumerate() {
        let mut map = read_label_map(f)?;
        if !ignore.is_empty() {
            for v in map.ids.iter_mut().filter(|v| ignore.contains(v)) {
                *v = 0;
            }
        }
        let image_id = i as u64 + 1;
        let image = match (photos, &by_stem) {
            (Some(p), Some(index)) => photo_of(f, p, index, map.w, map.h)?,
            _ => f.clone(),
        };
        ds.images.push(Image {
            id: image_id,
            file_name: relative_file_name(&image, out_dir),
            width: map.w,
            height: map.h,
            extra: Map::new(),
        });
        for (label, rle) in map.instances() {
            let mut extra = Map::new();
            extra.insert("label".into(), Value::from(label));
            ds.annotations.push(Annotation {
                id: ds.annotations.len() as u64 + 1,
                image_id,
                category_id: 1,
                area: Some(rle.area() as f64),
                bbox: Some(rle.bbox()),
                segmentation: Some(Segmentation::from_rle(&rle)),
                iscrowd: 0,
                score: None,
                extra,
            });
        }
    }
    Ok(ds)
}

/// Writes a label map as a 32-bit grey TIFF (unsigned integer samples), for instance counts
/// beyond 16-bit PNG.
pub fn write_tiff_u32(path: &Path, map: &LabelMap) -> Result<(), CocoError> {
    let f = std::fs::File::create(path).map_err(|e| CocoError::io(path, e))?;
    let mut enc = tiff::encoder::TiffEncoder::new(std::io::BufWriter::new(f)).map_err(|e| {
        CocoError::Image {
            path: path.display().to_string(),
            msg: e.to_string(),
        }
    })?;
    enc.write_image::<tiff::encoder::colortype::Gray32>(map.w, map.h, &map.ids)
        .map_err(|e| CocoError::Image {
            path: path.display().to_string(),
            msg: e.to_string(),
        })
}

/// The label map of one image rebuilt from a COCO file: each annotation's mask painted with
/// its `label` field (or its position among the image's annotations, from 1, without one).
pub fn label_map_of_image(ds: &Dataset, image_id: u64) -> Result<LabelMap, CocoError> {
    let img = ds
        .image(image_id)
        .ok_or_else(|| CocoError::Rle(format!("no image with id {image_id}")))?;
    let (w, h) = (img.width, img.height);
    let mut ids = vec![0u32; w as usize * h as usize];
    for (k, a) in ds
        .annotations
        .iter()
        .filter(|a| a.image_id == image_id)
        .enumerate()
    {
        let Some(seg) = &a.segmentation else { continue };
        let label = a
            .extra
            .get("label")
            .and_then(|v| v.as_u64())
            .unwrap_or(k as u64 + 1) as u32;
        for (p, &m) in seg.to_rle(w, h)?.to_mask().iter().enumerate() {
            if let (1.., Some(id)) = (m, ids.get_mut(p)) {
                *id = label;
            }
        }
    }
    Ok(LabelMap { w, h, ids })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instances_decode_back_to_the_label_map() {
        let (w, h) = (9u32, 7u32);
        let ids: Vec<u32> = (0..w * h)
            .map(|i| ((i * 7919) % 5) * ((i / 3) % 2))
            .collect();
        let map = LabelMap {
            w,
            h,
            ids: ids.clone(),
        };
        let mut back = vec![0u32; ids.len()];
        for (id, r) in map.instances() {
            r.validate().unwrap();
            assert_eq!(
                r,
                Rle::from_fn(w, h, |x, y| ids[(y * w + x) as usize] == id)
            );
            for (p, &m) in r.to_mask().iter().enumerate() {
                if m != 0 {
                    back[p] = id;
                }
            }
        }
        assert_eq!(back, ids);
    }

    #[test]
    #[allow(clippy::unwrap_used, clippy::indexing_slicing)]
    fn palette_pngs_give_their_indices_and_signed_tiffs_their_values() {
        let dir = tempfile::tempdir().unwrap();
        let (w, h) = (13u32, 5u32);
        // Indices 0..=255 at 8 bits, and 0..=3 at 2 bits (four pixels to a byte, rows padded).
        for (bits, depth, top) in [
            (8u32, png::BitDepth::Eight, 256u32),
            (2, png::BitDepth::Two, 4),
        ] {
            let ids: Vec<u32> = (0..w * h).map(|i| (i * 37 + 11) % top).collect();
            let mut rows = Vec::new();
            for y in 0..h {
                let mut row = vec![0u8; (w * bits).div_ceil(8) as usize];
                for x in 0..w {
                    let bit = (x * bits) as usize;
                    row[bit / 8] |=
                        (ids[(y * w + x) as usize] as u8) << (8 - bits as usize - bit % 8);
                }
                rows.extend(row);
            }
            let path = dir.path().join(format!("p{bits}.png"));
            let mut enc = png::Encoder::new(
                std::io::BufWriter::new(std::fs::File::create(&path).unwrap()),
                w,
                h,
            );
            enc.set_color(png::ColorType::Indexed);
            enc.set_depth(depth);
            // Index 0 is a colour in the palette, not black: the map must not read colours.
            enc.set_palette(
                (0..top * 3)
                    .map(|k| (k * 89 + 200) as u8)
                    .collect::<Vec<u8>>(),
            );
            enc.write_header().unwrap().write_image_data(&rows).unwrap();
            let map = read_label_map(&path).unwrap();
            assert_eq!((map.w, map.h), (w, h));
            assert_eq!(map.ids, ids, "{bits}-bit palette");
        }
        let ids: Vec<i32> = (0..(w * h) as i32).map(|i| (i % 3) * 1_000_000).collect();
        let path = dir.path().join("s.tif");
        let mut enc =
            tiff::encoder::TiffEncoder::new(std::fs::File::create(&path).unwrap()).unwrap();
        enc.write_image::<tiff::encoder::colortype::GrayI32>(w, h, &ids)
            .unwrap();
        let map = read_label_map(&path).unwrap();
        assert_eq!(map.ids, ids.iter().map(|&i| i as u32).collect::<Vec<_>>());
        let mut neg = ids.clone();
        neg[w as usize + 2] = -4;
        let mut enc =
            tiff::encoder::TiffEncoder::new(std::fs::File::create(&path).unwrap()).unwrap();
        enc.write_image::<tiff::encoder::colortype::GrayI32>(w, h, &neg)
            .unwrap();
        let e = read_label_map(&path).unwrap_err().to_string();
        assert!(e.contains("pixel (2, 1) holds -4"), "{e}");
    }
}
