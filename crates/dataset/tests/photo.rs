//! Photographic variation (issue 18): with every `[photo]` option on, a generated scene's labels
//! (instance ids, depth, normals, COCO masks) are byte for byte those of the plain scene, its
//! colour images differ, `scene.json` records what each image got, and a second run gives the
//! same bytes.

use std::path::Path;

use ballast_dataset::config::Config;
use ballast_dataset::scene::generate_scene;
use ballast_shapes::Library;

const BASE: &str = "seed = 5\ngradations = [\"fi23\"]\n\
    [pile]\nlayout = \"sparse\"\ncount_min = 30\ncount_max = 40\ncontainer_m = [0.3, 0.3]\n\
    [render]\nresolution = 96\nspp = 2\nlightings = [\"sun\", \"overcast\"]\n\
    [annotate]\nmin_pixels = 10\noblique_views = 0\nheightmap_resolution = 32\n\
    [outputs]\npointcloud = false\nnormal_exr = true\n";

const PHOTO: &str = "[photo]\nexposure_ev = [-0.7, 0.7]\nwhite_balance = 0.1\n\
    sensor_noise_e = [500.0, 2000.0]\ndefocus_f_number = [1.4, 2.0]\njpeg_quality = [60, 80]\n";

fn generate(text: &str, dir: &Path) {
    let config = Config::parse(text, "photo.toml").unwrap();
    let g = config.gradations[0].resolve(Path::new(".")).unwrap();
    let id = &config.scene_ids()[0];
    generate_scene(&config, &Library::builtin(), &g, 0, id, dir, &|_: &str| {}).unwrap();
}

fn bytes(dir: &Path, name: &str) -> Vec<u8> {
    std::fs::read(dir.join(name)).unwrap_or_else(|e| panic!("{}/{name}: {e}", dir.display()))
}

#[test]
fn photo_options_change_the_colour_images_only_and_repeat_exactly() {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("photo_options");
    let _ = std::fs::remove_dir_all(&root);
    let (plain, on, again) = (root.join("plain"), root.join("on"), root.join("again"));
    generate(BASE, &plain);
    let with_photo = format!("{BASE}{PHOTO}");
    generate(&with_photo, &on);
    generate(&with_photo, &again);
    for name in [
        "instance.png",
        "depth.exr",
        "normal.exr",
        "coco.json",
        "heightmap.exr",
    ] {
        assert!(
            bytes(&plain, name) == bytes(&on, name),
            "{name} differs with the photo options on"
        );
    }
    for name in ["rgb_sun.png", "rgb_overcast.png"] {
        assert!(bytes(&plain, name) != bytes(&on, name), "{name} unchanged");
        assert!(
            bytes(&on, name) == bytes(&again, name),
            "{name} not repeatable"
        );
    }
    let doc: serde_json::Value = serde_json::from_slice(&bytes(&on, "scene.json")).unwrap();
    let photo = doc["recipe"]["photo"].as_array().expect("recipe.photo");
    assert_eq!(photo.len(), 2);
    for p in photo {
        assert!(p["exposure_ev"].as_f64().unwrap().abs() <= 0.7);
        assert_eq!(p["white_balance"].as_array().unwrap().len(), 3);
        assert!((500.0..=2000.0).contains(&p["noise_full_well_e"].as_f64().unwrap()));
        assert!(p["defocus"]["f_number"].as_f64().unwrap() >= 1.4);
        assert!((60..=80).contains(&p["jpeg_quality"].as_u64().unwrap()));
    }
    let doc: serde_json::Value = serde_json::from_slice(&bytes(&plain, "scene.json")).unwrap();
    for p in doc["recipe"]["photo"].as_array().expect("recipe.photo") {
        assert_eq!(p["exposure_ev"].as_f64(), Some(0.0));
        for off in [
            "white_balance",
            "noise_full_well_e",
            "defocus",
            "jpeg_quality",
        ] {
            assert!(p[off].is_null(), "{off} recorded as on: {p}");
        }
    }
}

/// Each camera-path frame is its own exposure: its sensor noise is drawn afresh, not the top
/// view's pattern again (which a model could learn as fixed-pattern noise).
#[test]
fn every_frame_of_a_camera_path_gets_its_own_sensor_noise() {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("photo_frames");
    let _ = std::fs::remove_dir_all(&root);
    let base = BASE.replace("resolution = 96", "resolution = 64").replace(
        "lightings = [\"sun\", \"overcast\"]",
        "lightings = [\"uniform\"]",
    ) + "[render.trajectory]\nframes = 2\n";
    let (plain, noisy) = (root.join("plain"), root.join("noisy"));
    generate(&base, &plain);
    generate(
        &format!("{base}[photo]\nsensor_noise_e = [50.0, 50.0]\n"),
        &noisy,
    );
    // The sign of (noisy - plain) per pixel and channel, where the noise moved it.
    let residual = |name: &str| -> Vec<f64> {
        let a = image::load_from_memory(&bytes(&plain, name))
            .unwrap()
            .to_rgb8();
        let b = image::load_from_memory(&bytes(&noisy, name))
            .unwrap()
            .to_rgb8();
        a.as_raw()
            .iter()
            .zip(b.as_raw())
            .map(|(&x, &y)| (y as f64 - x as f64).signum())
            .collect()
    };
    let corr = |a: &[f64], b: &[f64]| {
        let n = a.len() as f64;
        let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
        let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
        let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
        let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
        cov / (va * vb).sqrt()
    };
    let top = residual("rgb_uniform.png");
    let f0 = residual("rgb_uniform_frame000.png");
    let f1 = residual("rgb_uniform_frame001.png");
    assert!(top.iter().filter(|&&s| s != 0.0).count() > top.len() / 2);
    for (what, r) in [
        ("top / frame 0", corr(&top, &f0)),
        ("top / frame 1", corr(&top, &f1)),
        ("frame 0 / frame 1", corr(&f0, &f1)),
    ] {
        assert!(r.abs() < 0.1, "{what}: noise sign correlation {r:.3}");
    }
}
