//! Checks of the photos the importers take, which they read only the header of, for the size.
//!
//! - [`check_whole`]: a copy cut short (an interrupted upload, a full disk) would pass into a
//!   dataset and fail only at training time, in the data loader. Decoding every photo to be
//!   sure costs more than the import itself (a 24 MP JPEG takes ~0.3 s); this reads the
//!   structure only.
//! - [`turned`]: a phone photo stored sideways with an EXIF orientation is shown turned by a
//!   browser, and so annotated in VIA, but read as stored by PIL, pycocotools and torchvision.

// A reader of untrusted files (issue 17): no unwrap, expect or unchecked indexing.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

const PNG_MAGIC: &[u8; 8] = b"\x89PNG\r\n\x1a\n";
/// A JPEG's start-of-image marker and the first byte of the next marker.
const JPEG_MAGIC: [u8; 3] = [0xFF, 0xD8, 0xFF];

/// `Err` with the reason where `path` is a PNG or JPEG that ends before its end marker: a PNG
/// without its `IEND` chunk (chunks are walked by their lengths), a JPEG whose data has no
/// end-of-image marker after its first scan (data after that marker, such as the video of a
/// phone's motion photo, is allowed). Other formats, and files too short to tell, are left to
/// the reader of the header.
pub fn check_whole(path: &Path) -> Result<(), String> {
    let mut f = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let len = f.metadata().map_err(|e| e.to_string())?.len();
    let mut magic = [0u8; 8];
    if f.read_exact(&mut magic).is_err() {
        return Ok(());
    }
    f.seek(SeekFrom::Start(0)).map_err(|e| e.to_string())?;
    if &magic == PNG_MAGIC {
        png_whole(f, len)
    } else if magic.starts_with(&JPEG_MAGIC) {
        jpeg_whole(BufReader::new(f))
    } else {
        Ok(())
    }
}

/// The size of the photo at `path` from its header, once [`check_whole`] finds it whole: what
/// the importers record for an image.
pub fn whole_size(path: &Path) -> Result<(u32, u32), crate::CocoError> {
    image::image_dimensions(path)
        .map_err(|e| e.to_string())
        .and_then(|wh| check_whole(path).map(|_| wh))
        .map_err(|msg| crate::CocoError::Image {
            path: path.display().to_string(),
            msg,
        })
}

/// Whether `path` starts as a JPEG does (whatever its name says).
pub fn is_jpeg(path: &Path) -> bool {
    let mut magic = [0u8; 3];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut magic))
        .is_ok()
        && magic == JPEG_MAGIC
}

/// The EXIF orientation of the photo at `path` (2-8), where it has one that changes how it is
/// shown; `None` for 1 (as stored), for none, and for formats without one.
pub fn turned(path: &Path) -> Option<u8> {
    use image::ImageDecoder as _;
    let mut decoder = image::ImageReader::open(path)
        .ok()?
        .with_guessed_format()
        .ok()?
        .into_decoder()
        .ok()?;
    let o = decoder.orientation().ok()?;
    (o != image::metadata::Orientation::NoTransforms).then(|| o.to_exif())
}

fn png_whole(mut f: std::fs::File, len: u64) -> Result<(), String> {
    let mut at = PNG_MAGIC.len() as u64;
    loop {
        let mut head = [0u8; 8];
        f.seek(SeekFrom::Start(at)).map_err(|e| e.to_string())?;
        if f.read_exact(&mut head).is_err() {
            return Err(format!(
                "the PNG is cut short: it ends at byte {len} without its IEND chunk"
            ));
        }
        let [l0, l1, l2, l3, t0, t1, t2, t3] = head;
        let chunk_len = u32::from_be_bytes([l0, l1, l2, l3]) as u64;
        // Length, type, data and CRC.
        let end = at + 12 + chunk_len;
        if end > len {
            let kind = String::from_utf8_lossy(&[t0, t1, t2, t3]).into_owned();
            return Err(format!(
                "the PNG is cut short: its '{kind}' chunk at byte {at} needs {} bytes, the \
                 file has {}",
                end - at,
                len - at
            ));
        }
        if [t0, t1, t2, t3] == *b"IEND" {
            return Ok(());
        }
        at = end;
    }
}

fn jpeg_whole(mut r: impl Read) -> Result<(), String> {
    let cut = |what: &str| Err(format!("the JPEG is cut short: {what}"));
    let byte = |r: &mut dyn Read| -> Option<u8> {
        let mut b = [0u8; 1];
        r.read_exact(&mut b).ok().map(|_| b[0])
    };
    // SOI, then marker segments by their lengths up to the first start of scan.
    let (Some(0xFF), Some(0xD8)) = (byte(&mut r), byte(&mut r)) else {
        return Ok(());
    };
    loop {
        let Some(ff) = byte(&mut r) else {
            return cut("no image data");
        };
        if ff != 0xFF {
            // Not a marker where one must be: malformed, not short. The decoder will say.
            return Ok(());
        }
        let Some(mut marker) = byte(&mut r) else {
            return cut("no image data");
        };
        while marker == 0xFF {
            // Fill bytes before a marker.
            let Some(m) = byte(&mut r) else {
                return cut("no image data");
            };
            marker = m;
        }
        match marker {
            0xD9 => return Ok(()),
            0x01 | 0xD0..=0xD7 => continue,
            _ => {}
        }
        let (Some(hi), Some(lo)) = (byte(&mut r), byte(&mut r)) else {
            return cut("a marker segment has no length");
        };
        let seg = u16::from_be_bytes([hi, lo]) as u64;
        let skip = seg.saturating_sub(2);
        let skipped = std::io::copy(&mut (&mut r).take(skip), &mut std::io::sink())
            .map_err(|e| e.to_string())?;
        if skipped < skip {
            return cut("a marker segment runs past the end of the file");
        }
        if marker == 0xDA {
            break;
        }
    }
    // Entropy-coded data: 0xFF is followed by 0x00 (stuffing), a restart marker, or a marker;
    // the image ends at the first end-of-image marker.
    let mut prev = 0u8;
    let mut buf = [0u8; 64 * 1024];
    loop {
        let n = r.read(&mut buf).map_err(|e| e.to_string())?;
        if n == 0 {
            return cut("its data ends without the end-of-image marker");
        }
        for &b in buf.get(..n).unwrap_or_default() {
            if prev == 0xFF && b == 0xD9 {
                return Ok(());
            }
            prev = b;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn encoded(format: image::ImageFormat) -> Vec<u8> {
        let img =
            image::RgbImage::from_fn(40, 30, |x, y| image::Rgb([x as u8 * 6, y as u8 * 8, 99]));
        let mut out = std::io::Cursor::new(Vec::new());
        image::DynamicImage::ImageRgb8(img)
            .write_to(&mut out, format)
            .unwrap_or_else(|e| panic!("{e}"));
        out.into_inner()
    }

    #[test]
    #[allow(clippy::unwrap_used, clippy::indexing_slicing)]
    fn whole_photos_pass_and_every_cut_is_caught() {
        let dir = tempfile::tempdir().unwrap();
        for (name, bytes) in [
            ("p.png", encoded(image::ImageFormat::Png)),
            ("p.jpg", encoded(image::ImageFormat::Jpeg)),
            // Pillow's baseline and progressive (several scans) JPEGs, the fuzz seeds.
            (
                "pil.jpg",
                include_bytes!("../../../fuzz/assets/p.jpg").to_vec(),
            ),
            (
                "prog.jpg",
                include_bytes!("../../../fuzz/assets/p_prog.jpg").to_vec(),
            ),
        ] {
            let p = dir.path().join(name);
            std::fs::write(&p, &bytes).unwrap();
            assert_eq!(check_whole(&p), Ok(()), "{name}");
            // A motion photo: a video after the JPEG's end marker; any file after IEND.
            let mut more = bytes.clone();
            more.extend_from_slice(b"\0\0\0\x18ftypmp42 and so on");
            std::fs::write(&p, &more).unwrap();
            assert_eq!(check_whole(&p), Ok(()), "{name} with a trailer");
            // Every cut past the magic (the header reader catches shorter ones).
            for cut in 9..bytes.len() {
                std::fs::write(&p, &bytes[..cut]).unwrap();
                let e = check_whole(&p).expect_err(&format!("{name} cut at {cut}"));
                assert!(e.contains("cut short"), "{name} at {cut}: {e}");
            }
        }
        let p = dir.path().join("notes.txt");
        std::fs::write(&p, b"not an image at all").unwrap();
        assert_eq!(check_whole(&p), Ok(()));
        assert_eq!(turned(&p), None);
    }

    /// `jpeg` with an APP1 Exif segment saying `orientation`, as a phone writes it.
    fn with_orientation(jpeg: &[u8], orientation: u8) -> Vec<u8> {
        let mut tiff = b"MM\0*\0\0\0\x08".to_vec();
        tiff.extend_from_slice(&[0, 1, 0x01, 0x12, 0, 3, 0, 0, 0, 1, 0, orientation, 0, 0]);
        tiff.extend_from_slice(&[0, 0, 0, 0]);
        let mut app1 = b"Exif\0\0".to_vec();
        app1.extend_from_slice(&tiff);
        let mut out = jpeg.get(..2).unwrap_or_default().to_vec();
        out.extend_from_slice(&[0xFF, 0xE1]);
        out.extend_from_slice(&(app1.len() as u16 + 2).to_be_bytes());
        out.extend_from_slice(&app1);
        out.extend_from_slice(jpeg.get(2..).unwrap_or_default());
        out
    }

    #[test]
    #[allow(clippy::unwrap_used)]
    fn a_photo_shown_turned_is_told_apart() {
        let dir = tempfile::tempdir().unwrap();
        let jpeg = encoded(image::ImageFormat::Jpeg);
        let p = dir.path().join("p.jpg");
        std::fs::write(&p, &jpeg).unwrap();
        assert_eq!(turned(&p), None);
        for o in [1, 3, 6, 8] {
            std::fs::write(&p, with_orientation(&jpeg, o)).unwrap();
            assert_eq!(turned(&p), (o != 1).then_some(o), "orientation {o}");
            assert_eq!(check_whole(&p), Ok(()));
        }
    }
}
