//! Adaptive sampling (issue 12): the stop decision depends on nothing but a pixel's own samples,
//! so images are the same bytes at any thread count and in any window; converged pixels stop
//! early while noisy ones keep sampling.

use ballast_render::camera::Camera;
use ballast_render::integrator::PathSettings;
use ballast_render::light::{LightSetup, LightingSpec};
use ballast_render::test_scene::{
    check_adaptive_stops, rock_scene, scatter_grains, shadow_edge_case,
};
use ballast_render::{Adaptive, PixelRect, PreparedScene, RenderSettings};

fn adaptive(spp: u32, threshold: f32, min_spp: u32, threads: usize) -> RenderSettings {
    RenderSettings {
        spp,
        seed: 21,
        path: PathSettings::default(),
        threads,
        adaptive: Some(Adaptive { threshold, min_spp }),
        guides: false,
    }
}

#[test]
fn adaptive_images_are_identical_at_one_and_two_threads_and_in_windows() {
    let mut scene = rock_scene(30, 0.3, true, 4);
    scatter_grains(&mut scene, 300, 4);
    let prepared = PreparedScene::build(&scene).unwrap();
    let cam = Camera::top_down_pinhole(&scene.container, 28, 24, 40.0);
    let l = [
        LightingSpec::default_sun(),
        LightingSpec::Shade { turbidity: 3.0 },
    ];
    let a = ballast_render::render(&prepared, &cam, &l, &adaptive(64, 0.08, 8, 1)).unwrap();
    let b = ballast_render::render(&prepared, &cam, &l, &adaptive(64, 0.08, 8, 2)).unwrap();
    for (k, light) in l.iter().enumerate() {
        assert_eq!(
            a.images[k].1.bits(),
            b.images[k].1.bits(),
            "{}",
            light.name()
        );
    }
    assert_eq!(a.samples_per_pixel, b.samples_per_pixel);
    assert_eq!(a.stats.samples, b.stats.samples);
    // The test is not vacuous: pixels stopped at different counts, some early, some not at all.
    let spp = &a.samples_per_pixel;
    assert!(spp.iter().any(|&n| n <= 16), "no pixel stopped early");
    assert!(spp.contains(&64), "every pixel stopped early");
    // A window (a shard of the image, as the quality benchmark renders) holds the very pixels
    // of the whole render, whatever thread count each used.
    let setups = LightSetup::build_all(&l).unwrap();
    let rect = PixelRect {
        x0: 5,
        y0: 7,
        width: 13,
        height: 9,
    };
    let w =
        ballast_render::render_window(&prepared, &cam, &setups, &adaptive(64, 0.08, 8, 2), rect)
            .unwrap();
    for k in 0..l.len() {
        for y in 0..rect.height {
            for x in 0..rect.width {
                let whole = a.images[k].1.at(rect.x0 + x, rect.y0 + y);
                let part = w.films[k].at(x, y);
                assert_eq!(
                    whole.to_array().map(f32::to_bits),
                    part.to_array().map(f32::to_bits)
                );
            }
        }
    }
    // A window outside the image is refused, naming it.
    let bad = PixelRect { x0: 20, ..rect };
    let err = ballast_render::render_window(&prepared, &cam, &setups, &adaptive(4, 0.1, 2, 1), bad)
        .err()
        .unwrap();
    assert!(
        err.to_string().contains("not inside the 28 x 24 image"),
        "{err}"
    );
}

#[test]
fn adaptive_sampling_without_stops_is_the_fixed_spp_render_up_to_noise() {
    let scene = rock_scene(20, 0.3, true, 2);
    let prepared = PreparedScene::build(&scene).unwrap();
    let cam = Camera::top_down_pinhole(&scene.container, 16, 16, 40.0);
    let l = [LightingSpec::default_sun(), LightingSpec::Overcast];
    let fixed = |spp| RenderSettings {
        adaptive: None,
        ..adaptive(spp, 1.0, 4, 2)
    };
    // One batch: the adaptive sampler's first batch is the fixed sampler, bit for bit.
    let a = ballast_render::render(&prepared, &cam, &l, &fixed(16)).unwrap();
    let b = ballast_render::render(&prepared, &cam, &l, &adaptive(16, 1e-30, 16, 2)).unwrap();
    for k in 0..l.len() {
        assert_eq!(a.images[k].1.bits(), b.images[k].1.bits());
    }
    assert_eq!(a.stats.rays, b.stats.rays);
    // A threshold no estimate reaches: every pixel takes all 64 samples, in four batches of
    // their own points, and the image agrees with the fixed 64-spp one to within the noise.
    let a = ballast_render::render(&prepared, &cam, &l, &fixed(64)).unwrap();
    let b = ballast_render::render(&prepared, &cam, &l, &adaptive(64, 1e-30, 16, 2)).unwrap();
    assert!(b.samples_per_pixel.iter().all(|&n| n == 64));
    assert_eq!(b.stats.samples, 64 * 256);
    for (k, light) in l.iter().enumerate() {
        let (ma, mb) = (a.images[k].1.mean(), b.images[k].1.mean());
        assert!(
            ((mb - ma) / ma).abs().max_element() < 0.02,
            "{}: mean {mb} against {ma}",
            light.name()
        );
        assert_ne!(a.images[k].1.bits(), b.images[k].1.bits());
    }
}

#[test]
fn bad_adaptive_settings_are_refused_with_the_value() {
    let scene = rock_scene(2, 0.2, false, 1);
    let prepared = PreparedScene::build(&scene).unwrap();
    let cam = Camera::top_down_pinhole(&scene.container, 4, 4, 40.0);
    let l = [LightingSpec::Overcast];
    for (s, want) in [
        (adaptive(16, 0.0, 4, 1), "noise threshold 0"),
        (adaptive(16, f32::NAN, 4, 1), "noise threshold NaN"),
        (adaptive(16, 0.1, 1, 1), "adaptive minimum spp 1"),
    ] {
        let err = ballast_render::render(&prepared, &cam, &l, &s)
            .err()
            .unwrap();
        assert!(err.to_string().contains(want), "{err}");
    }
}

#[test]
fn flat_lit_plane_stops_early_while_the_shadow_edge_keeps_sampling() {
    let (scene, cam, sun, lit) = shadow_edge_case();
    let prepared = PreparedScene::build(&scene).unwrap();
    let (min_spp, max_spp) = (8, 256);
    let out = ballast_render::render(
        &prepared,
        &cam,
        &[sun],
        &adaptive(max_spp, 0.02, min_spp, 2),
    )
    .unwrap();
    check_adaptive_stops(&out, lit, min_spp).unwrap_or_else(|e| panic!("{e}"));
}
