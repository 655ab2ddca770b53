//! Writes swatches of every procedural look on a flat face (feature-size units) to a folder,
//! for looking at the textures without a render: `cargo run -p ballast-render --example
//! look_swatch -- OUT_DIR [pixel]`.
use ballast_render::material::RockLook;
use glam::Vec3A;

fn main() {
    let mut args = std::env::args().skip(1);
    let out = std::path::PathBuf::from(args.next().expect("usage: look_swatch OUT_DIR [pixel]"));
    let pixel: f32 = args.next().map_or(0.03, |s| s.parse().expect("pixel"));
    std::fs::create_dir_all(&out).expect("create OUT_DIR");
    let n = 256u32;
    for look in RockLook::ROCKS.into_iter().chain(RockLook::FINES) {
        let img = image::RgbImage::from_fn(n, n, |x, y| {
            let c = look.albedo(Vec3A::new(x as f32 * pixel, y as f32 * pixel, 0.37), 7);
            let s = |v: f32| (v.clamp(0.0, 1.0).powf(1.0 / 2.2) * 255.0) as u8;
            image::Rgb([s(c.x), s(c.y), s(c.z)])
        });
        img.save(out.join(format!("{look:?}.png")))
            .expect("write png");
    }
}
