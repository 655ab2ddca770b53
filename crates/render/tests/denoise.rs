//! The opt-in denoiser (issue 12): gathering its guides leaves the raw images' bytes alone, its
//! output is closer to a high-spp reference than the raw render at the same spp, it keeps a
//! flat image's level, and it is the same bytes at any thread count.

use ballast_render::camera::Camera;
use ballast_render::denoise::{denoise, DenoiseSettings, Guides};
use ballast_render::film::Film;
use ballast_render::integrator::PathSettings;
use ballast_render::light::{LightSetup, LightingSpec};
use ballast_render::test_scene::{
    check_denoised, cube_on_floor, denoise_case, rock_scene, scatter_grains,
};
use ballast_render::{render_window, PreparedScene, RenderScene, RenderSettings};

fn settings(spp: u32, seed: u64, guides: bool) -> RenderSettings {
    RenderSettings {
        spp,
        seed,
        path: PathSettings::default(),
        threads: 2,
        adaptive: None,
        guides,
    }
}

fn lightings() -> Vec<LightingSpec> {
    vec![
        LightingSpec::default_sun(),
        LightingSpec::Shade { turbidity: 3.0 },
    ]
}

fn rocks() -> RenderScene {
    let mut scene = rock_scene(30, 0.3, true, 4);
    scatter_grains(&mut scene, 300, 4);
    scene
}

fn films(out: &ballast_render::RenderOutput) -> Vec<Film> {
    out.images.iter().map(|(_, f)| f.clone()).collect()
}

#[test]
fn gathering_guides_leaves_the_images_bytes_alone() {
    let scene = rocks();
    let prepared = PreparedScene::build(&scene).unwrap();
    let cam = Camera::top_down_pinhole(&scene.container, 24, 20, 40.0);
    let plain =
        ballast_render::render(&prepared, &cam, &lightings(), &settings(8, 3, false)).unwrap();
    let guided =
        ballast_render::render(&prepared, &cam, &lightings(), &settings(8, 3, true)).unwrap();
    assert!(plain.guides.is_none());
    let g = guided.guides.as_ref().expect("guides were asked for");
    for (a, b) in plain.images.iter().zip(&guided.images) {
        assert_eq!(a.1.bits(), b.1.bits(), "{}", a.0);
    }
    // The guides say what the pixels saw: rocks and fines have albedos in (0, 1), sky-facing
    // normals point up (the camera looks down), the sun lighting's visibility lies in [0, 1].
    assert_eq!((g.width, g.height), (24, 20));
    assert!(g
        .albedo
        .iter()
        .all(|a| a.min_element() >= 0.0 && a.max_element() <= 1.0));
    assert!(
        g.normal.iter().all(|n| n.z > 0.0),
        "a mean normal faces away from the camera"
    );
    assert!(g.visibility[0].iter().all(|v| (0.0..=1.0).contains(v)));
    assert!(
        g.visibility[0].iter().any(|&v| v < 0.5),
        "no pixel in the sun's shadow"
    );
    assert!(
        g.visibility[0].iter().any(|&v| v > 0.9),
        "no pixel in the sun"
    );
    assert!(g.variance.iter().flatten().all(|v| v.min_element() >= 0.0));
    assert!(g.variance[1].iter().any(|v| v.max_element() > 0.0));
}

#[test]
fn denoised_images_are_closer_to_the_reference_than_the_raw_ones() {
    let case = denoise_case();
    let prepared = PreparedScene::build(&case.scene).unwrap();
    let setups = LightSetup::build_all(&case.lightings).unwrap();
    let window = |spp, seed, guides| {
        let s = settings(spp, seed, guides);
        render_window(&prepared, &case.camera, &setups, &s, case.window).unwrap()
    };
    let reference = window(512, 99, false);
    let noisy = window(8, 5, true);
    let clean = denoise(
        &noisy.films,
        noisy.guides.as_ref().unwrap(),
        &DenoiseSettings::default(),
    )
    .unwrap();
    check_denoised(&setups, &noisy.films, &clean, &reference.films)
        .unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn a_flat_lit_floor_keeps_its_level_and_loses_its_noise() {
    // The floor far from the cube under an overcast sky: one level, noise from the sky samples.
    let scene = cube_on_floor(0.4, 0.06);
    let prepared = PreparedScene::build(&scene).unwrap();
    let cam = Camera::top_down_pinhole(&scene.container, 32, 32, 40.0);
    let l = [LightingSpec::Overcast];
    let out = ballast_render::render(&prepared, &cam, &l, &settings(4, 8, true)).unwrap();
    let clean = denoise(
        &films(&out),
        out.guides.as_ref().unwrap(),
        &DenoiseSettings::default(),
    )
    .unwrap();
    let corner = |f: &Film| -> Vec<f32> {
        (0..8)
            .flat_map(|y| (0..8).map(move |x| (x, y)))
            .map(|(x, y)| f.at(x, y).x)
            .collect()
    };
    let stats = |v: &[f32]| {
        let m = v.iter().sum::<f32>() / v.len() as f32;
        let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f32>() / v.len() as f32;
        (m, var)
    };
    let (m_raw, v_raw) = stats(&corner(&out.images[0].1));
    let (m_dn, v_dn) = stats(&corner(&clean[0]));
    assert!(
        v_raw > 0.0,
        "the raw floor is not noisy: the test says nothing"
    );
    assert!(v_dn < 0.25 * v_raw, "variance {v_dn} denoised, {v_raw} raw");
    assert!(
        (m_dn - m_raw).abs() < 0.03 * m_raw,
        "level {m_dn} denoised, {m_raw} raw"
    );
}

#[test]
fn denoised_bytes_do_not_depend_on_the_thread_count() {
    let scene = rocks();
    let prepared = PreparedScene::build(&scene).unwrap();
    // Wider than a tile of the filter, so several tiles meet.
    let cam = Camera::top_down_pinhole(&scene.container, 70, 40, 40.0);
    let out = ballast_render::render(&prepared, &cam, &lightings(), &settings(4, 5, true)).unwrap();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                denoise(
                    &films(&out),
                    out.guides.as_ref().unwrap(),
                    &DenoiseSettings::default(),
                )
                .unwrap()
            })
    };
    let (a, b) = (run(1), run(2));
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.bits(), y.bits());
    }
}

#[test]
fn guides_of_another_size_are_refused() {
    let film = Film::new(8, 8, 1.0);
    let guides = Guides::new(8, 7, 1);
    let e = denoise(&[film], &guides, &DenoiseSettings::default()).unwrap_err();
    assert!(e.to_string().contains("8 x 7"), "{e}");
}
