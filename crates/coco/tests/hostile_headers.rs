//! COCO-side files that claim far more than they hold (a label map whose header claims 10^10
//! pixels, an image of 10^12 pixels, a polygon vertex 10^12 pixels away) fail fast, in little
//! memory, with an error naming the file and the claim (issue 17).

use std::path::Path;

use ballast_coco::eval::{evaluate, Params};
use ballast_coco::types::load_results;
use ballast_coco::via::{from_via, ViaOptions};
use ballast_coco::Dataset;
use ballast_core::alloc_probe::{assert_refused_fast, PeakAlloc};

#[global_allocator]
static ALLOC: PeakAlloc = PeakAlloc;

fn crc32(bytes: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in bytes {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// A grey 8-bit PNG header claiming `w` x `h` pixels, with one tiny IDAT and no more.
fn png_claiming(w: u32, h: u32) -> Vec<u8> {
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut chunk = |kind: &[u8], data: &[u8]| {
        out.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let mut body = kind.to_vec();
        body.extend_from_slice(data);
        out.extend_from_slice(&body);
        out.extend_from_slice(&crc32(&body).to_be_bytes());
    };
    let mut ihdr = w.to_be_bytes().to_vec();
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[8, 0, 0, 0, 0]);
    chunk(b"IHDR", &ihdr);
    chunk(b"IDAT", &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01]);
    chunk(b"IEND", &[]);
    out
}

/// A little-endian 32-bit grey TIFF header claiming `w` x `h` pixels, with 16 bytes of data.
fn tiff32_claiming(w: u32, h: u32) -> Vec<u8> {
    let entries: [(u16, u16, u32); 10] = [
        (256, 4, w),
        (257, 4, h),
        (258, 3, 32),
        (259, 3, 1),
        (262, 3, 1),
        (273, 4, 8 + 2 + 10 * 12 + 4),
        (277, 3, 1),
        (278, 4, h),
        (279, 4, 16),
        (339, 3, 1),
    ];
    let mut out = b"II*\0".to_vec();
    out.extend_from_slice(&8u32.to_le_bytes());
    out.extend_from_slice(&(entries.len() as u16).to_le_bytes());
    for (tag, kind, value) in entries {
        out.extend_from_slice(&tag.to_le_bytes());
        out.extend_from_slice(&kind.to_le_bytes());
        out.extend_from_slice(&1u32.to_le_bytes());
        out.extend_from_slice(&value.to_le_bytes());
    }
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&[0; 16]);
    out
}

fn check<T: std::fmt::Debug, E: std::fmt::Display>(
    what: &str,
    f: impl FnOnce() -> Result<T, E>,
    expect_in_msg: &[&str],
) {
    assert_refused_fast(what, f, expect_in_msg);
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

// One test, so the process-wide allocation counters see one reader at a time.
#[test]
fn files_claiming_far_more_than_they_hold_fail_fast_and_small() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let read = ballast_coco::labelmap::read_label_map;

    let p = write(d, "huge.png", &png_claiming(30_000, 30_000));
    check(
        "png 9e8 px",
        || read(&p),
        &["huge.png", "claims 30000 x 30000"],
    );
    let p = write(d, "enormous.png", &png_claiming(100_000, 100_000));
    check(
        "png 1e10 px",
        || read(&p),
        &["enormous.png", "claims 100000 x 100000"],
    );
    // A file large enough for its claim (mostly background compresses ~1000:1) is still
    // refused past one render's size, before the decoder allocates gigabytes.
    let mut padded = png_claiming(60_000, 60_000);
    padded.extend(std::iter::repeat_n(0u8, 1 << 20));
    let p = write(d, "orthomosaic.png", &padded);
    check(
        "png 3.6e9 px",
        || read(&p),
        &["orthomosaic.png", "60000 x 60000", "tiles"],
    );
    let p = write(d, "huge.tif", &tiff32_claiming(50_000, 50_000));
    check(
        "tiff 2.5e9 px",
        || read(&p),
        &["huge.tif", "claims 50000 x 50000"],
    );

    // Ground truth whose image claims 10^12 pixels.
    let gt = r#"{"images":[{"id":1,"file_name":"a.png","width":1000000,"height":1000000}],
        "categories":[{"id":1,"name":"b"}],
        "annotations":[{"id":1,"image_id":1,"category_id":1,"iscrowd":0,
                        "segmentation":[[0,0,10,0,10,10]]}]}"#;
    let gt_path = write(d, "gt_huge_image.json", gt.as_bytes());
    let dt_path = write(d, "dt.json", b"[]");
    let gt = Dataset::load(&gt_path).unwrap();
    let dts = load_results(&dt_path).unwrap();
    check(
        "10^12-pixel image",
        || {
            evaluate(
                &gt,
                "gt_huge_image.json",
                &dts,
                "dt.json",
                &Params::default(),
            )
        },
        &["gt_huge_image.json", "annotation 0", "32-bit"],
    );

    // A polygon vertex 10^12 pixels outside a 100 x 100 image.
    let gt = r#"{"images":[{"id":1,"file_name":"a.png","width":100,"height":100}],
        "categories":[{"id":1,"name":"b"}],
        "annotations":[{"id":1,"image_id":1,"category_id":1,"iscrowd":0,
                        "segmentation":[[0,0,1e12,0,10,10]]}]}"#;
    let gt_path = write(d, "gt_far_vertex.json", gt.as_bytes());
    let gt = Dataset::load(&gt_path).unwrap();
    check(
        "far polygon vertex",
        || {
            evaluate(
                &gt,
                "gt_far_vertex.json",
                &dts,
                "dt.json",
                &Params::default(),
            )
        },
        &["gt_far_vertex.json", "outline"],
    );

    // A detection box 10^12 pixels wide, rasterised for mask IoU.
    let gt = r#"{"images":[{"id":1,"file_name":"a.png","width":100,"height":100}],
        "categories":[{"id":1,"name":"b"}],
        "annotations":[{"id":1,"image_id":1,"category_id":1,"iscrowd":0,
                        "segmentation":[[0,0,10,0,10,10]]}]}"#;
    let gt_path = write(d, "gt.json", gt.as_bytes());
    let gt = Dataset::load(&gt_path).unwrap();
    let dt_path = write(
        d,
        "dt_huge_box.json",
        br#"[{"image_id":1,"category_id":1,"bbox":[0,0,1e12,1e12],"score":0.5}]"#,
    );
    let dts = load_results(&dt_path).unwrap();
    check(
        "huge detection box",
        || evaluate(&gt, "gt.json", &dts, "dt_huge_box.json", &Params::default()),
        &["dt_huge_box.json", "detection 0", "outline"],
    );

    // An RLE claiming a 60000 x 60000 mask with two runs.
    let dt_path = write(
        d,
        "dt_huge_rle.json",
        br#"[{"image_id":1,"category_id":1,"score":0.5,
              "segmentation":{"size":[60000,60000],"counts":"03"}}]"#,
    );
    let dts = load_results(&dt_path).unwrap();
    check(
        "RLE claiming 3.6e9 pixels",
        || evaluate(&gt, "gt.json", &dts, "dt_huge_rle.json", &Params::default()),
        &["dt_huge_rle.json", "detection 0", "60000 x 60000"],
    );

    // A VIA circle of radius 10^15 pixels on a small image.
    let images = d.join("images");
    std::fs::create_dir_all(&images).unwrap();
    write(&images, "a.png", &small_png());
    let via = r#"{"a.png1":{"filename":"a.png","size":1,"regions":[
        {"shape_attributes":{"name":"circle","cx":5,"cy":5,"r":1e15},"region_attributes":{}}]}}"#;
    let via_path = write(d, "via_huge_circle.json", via.as_bytes());
    check(
        "VIA circle r = 1e15",
        || from_via(&via_path, &images, d, &ViaOptions::default()),
        &["via_huge_circle.json", "region 0", "outline"],
    );

    // One image listed 100 000 times: each repeat would convert it again (quadratic work).
    let ids = vec!["\"a.png1\""; 100_000].join(",");
    let via = format!(
        r#"{{"_via_img_metadata":{{"a.png1":{{"filename":"a.png","size":1,"regions":[
        {{"shape_attributes":{{"name":"rect","x":1,"y":1,"width":2,"height":2}},
          "region_attributes":{{}}}}]}}}},"_via_image_id_list":[{ids}]}}"#
    );
    let via_path = write(d, "via_repeated_ids.json", via.as_bytes());
    check(
        "VIA image listed 10^5 times",
        || from_via(&via_path, &images, d, &ViaOptions::default()),
        &["via_repeated_ids.json", "'a.png1' is listed twice"],
    );
}

/// A real 4 x 3 grey PNG.
fn small_png() -> Vec<u8> {
    let img = image::GrayImage::new(4, 3);
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}
