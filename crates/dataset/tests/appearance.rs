//! Appearance of generated scenes against what real ballast photos show (issue 18): stones
//! differ from each other in colour and brightness as much as real stones do, and the fouling
//! a camera sees on the top layer rises with the fouling index.
//!
//! Each scene is planned exactly as `generate` plans it (pile, recipe, render scene), traced
//! under overcast light at a small resolution, tone-mapped as `rgb_overcast.png` is, and
//! measured against its instance pass (`instance.png`).

use ballast_dataset::appearance::{stone_stats, StoneStats};
use ballast_dataset::config::Config;
use ballast_dataset::scene::plan_scene;
use ballast_render::output::film_to_srgb8;
use ballast_render::passes::fines_cover_pass;
use ballast_render::render::render_setups;
use ballast_render::PreparedScene;
use ballast_shapes::Library;

/// Stone statistics and the mean fines cover of stone pixels of one overcast scene.
fn measure(layout: &str, fi: &str, res: u32) -> (StoneStats, f64) {
    let text = format!(
        "seed = 8\ngradations = [\"{fi}\"]\n[pile]\nlayout = \"{layout}\"\n\
         [render]\nresolution = {res}\nspp = 4\nlightings = [\"overcast\"]\n"
    );
    let config = Config::parse(&text, "appearance.toml").unwrap();
    let g = config.gradations[0]
        .resolve(std::path::Path::new("."))
        .unwrap();
    let lib = Library::builtin();
    let id = &config.scene_ids()[0];
    let plan = plan_scene(&config, &lib, &g, 0, id).unwrap();
    let prepared = PreparedScene::build(&plan.render).unwrap();
    let out = render_setups(&prepared, plan.top(), &plan.setups, &plan.settings).unwrap();
    let rgb = film_to_srgb8(&out.images[0].1, 0.0);
    // Issue 18 counted stones of at least 200 pixels at 768 px; the same share of the image.
    let min_pixels = (200.0 * (res as f64 / 768.0).powi(2)).max(12.0) as usize;
    let stats = stone_stats(rgb.as_raw(), &out.passes.instance, min_pixels);
    let cover = fines_cover_pass(&prepared, plan.top());
    let (mut sum, mut n) = (0.0f64, 0usize);
    for (c, &id) in cover.iter().zip(&out.passes.instance) {
        if id != 0 {
            sum += *c as f64;
            n += 1;
        }
    }
    (stats, sum / n.max(1) as f64)
}

fn check_layout(layout: &str, res: u32) {
    let mut prev_cover = -1.0;
    for fi in ["fi7", "fi23", "fi39"] {
        let (s, cover) = measure(layout, fi, res);
        eprintln!(
            "{layout} {fi}: {} stones, colour spread {:.4}, luminance CV {:.3}, fines cover of \
             stone pixels {:.3}",
            s.stones, s.colour_spread, s.luminance_cv, cover
        );
        assert!(s.stones >= 30, "{layout} {fi}: only {} stones", s.stones);
        assert!(
            s.colour_spread >= 0.01,
            "{layout} {fi}: colour spread {:.4} < 0.01 (real gravel 0.012-0.018)",
            s.colour_spread
        );
        assert!(
            (0.15..=0.35).contains(&s.luminance_cv),
            "{layout} {fi}: luminance CV {:.3} outside 0.15-0.35 (real gravel 0.20-0.33)",
            s.luminance_cv
        );
        assert!(
            cover > prev_cover,
            "{layout} {fi}: fines cover {cover:.3} does not exceed the previous FI's {prev_cover:.3}"
        );
        prev_cover = cover;
    }
}

#[test]
fn dense_scenes_have_varied_stones_and_fouling_rising_with_fi() {
    check_layout("dense", 160);
}

#[test]
fn paper_layout_scenes_have_varied_stones_and_fouling_rising_with_fi() {
    check_layout("paper", 256);
}
