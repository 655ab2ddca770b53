//! Crops the same box out of two or more PNG renders, enlarges it (nearest neighbour, so pixels
//! stay visible) and writes the crops side by side, for before / after comparisons:
//! `cargo run -p ballast-render --example side_by_side -- OUT.png X Y SIZE ZOOM A.png B.png ...`.
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 6 {
        eprintln!("usage: side_by_side OUT.png X Y SIZE ZOOM A.png [B.png ...]");
        std::process::exit(2);
    }
    let num = |i: usize| -> u32 { args[i].parse().expect("X, Y, SIZE and ZOOM are integers") };
    let (x, y, size, zoom) = (num(1), num(2), num(3), num(4));
    let inputs = &args[5..];
    let gap = 8;
    let w = inputs.len() as u32 * (size * zoom + gap) - gap;
    let mut out = image::RgbImage::from_pixel(w, size * zoom, image::Rgb([255, 255, 255]));
    for (k, path) in inputs.iter().enumerate() {
        let img = image::open(path)
            .unwrap_or_else(|e| panic!("{path}: {e}"))
            .into_rgb8();
        let x0 = k as u32 * (size * zoom + gap);
        for j in 0..size * zoom {
            for i in 0..size * zoom {
                let (sx, sy) = (x + i / zoom, y + j / zoom);
                if sx < img.width() && sy < img.height() {
                    out.put_pixel(x0 + i, j, *img.get_pixel(sx, sy));
                }
            }
        }
    }
    out.save(&args[0]).expect("write OUT.png");
}
