//! A camera path (`[render.trajectory]`) through `generate_scene`: every frame's COCO masks
//! are exactly its instance pass, its camera is written beside its images and in scene.json,
//! and a particle seen from several frames carries one id in all of them: the id's particle
//! (its pose in scene.json, its library mesh) covers the mask in every frame that shows it.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use ballast_annotate::silhouette::silhouette;
use ballast_coco::Image;
use ballast_dataset::config::Config;
use ballast_dataset::saved::{default_lightings_and_seed, load_saved_scene, views_for};
use ballast_dataset::scene::{generate_scene, CocoFragment, SceneProgress, FRAME_IMAGE_ID_BASE};
use ballast_pile::Particle;
use ballast_render::camera::Camera;
use ballast_render::integrator::PathSettings;
use ballast_render::job::{run_job_with, RenderJob, TextureFolders};
use ballast_shapes::Library;

const FRAMES: u32 = 3;

/// What `generate_scene` told its caller.
#[derive(Default)]
struct Told {
    stages: std::sync::Mutex<Vec<String>>,
    shares: std::sync::Mutex<Vec<f64>>,
}

impl SceneProgress for Told {
    fn stage(&self, name: &str) {
        self.stages.lock().unwrap().push(name.to_string());
    }
    fn rendered(&self, done: f64) {
        self.shares.lock().unwrap().push(done);
    }
}

fn config() -> Config {
    // Tiny and fast: a sparse layer of a few dozen rocks on 0.3 m, 64 px, one lighting and
    // two (sun plus overcast) on the frames alike, no point cloud. The path crosses a third of
    // the floor, so neighbouring frames share most of what they see.
    Config::parse(
        "seed = 3\ngradations = [\"fi7\"]\n\
         [library]\ncount = 12\nseed = 5\n\
         [pile]\nlayout = \"sparse\"\ncount_min = 30\ncount_max = 40\ncontainer_m = [0.3, 0.3]\n\
         [render]\nresolution = 64\nspp = 1\nlightings = [\"sun\", \"overcast\"]\n\
         [render.trajectory]\nframes = 3\nstart_m = [-0.05, -0.02]\nend_m = [0.05, 0.02]\n\
         [annotate]\nmin_pixels = 10\nheightmap_resolution = 32\n\
         [outputs]\npointcloud = false\nmeshes = \"compact\"\n",
        "trajectory.toml",
    )
    .unwrap()
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

fn particles(scene: &serde_json::Value) -> BTreeMap<u32, Particle> {
    scene["particles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            fn f<T: serde::de::DeserializeOwned>(p: &serde_json::Value, k: &str) -> T {
                serde_json::from_value(p[k].clone()).unwrap()
            }
            let q = Particle {
                id: f(p, "id"),
                shape: f(p, "shape"),
                scale: f(p, "scale"),
                size: p["size_mm"].as_f64().unwrap() * 1e-3,
                mass: f(p, "mass_kg"),
                translation: f(p, "translation"),
                rotation: f(p, "rotation"),
            };
            (q.id, q)
        })
        .collect()
}

#[test]
fn every_frame_is_annotated_from_its_own_pass_and_particles_keep_their_ids() {
    let config = config();
    let lib = Library::procedural(12, 5).unwrap();
    let g = config.gradations[0].resolve(Path::new(".")).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    // Laid out as a dataset (config.toml over scenes/<id>) so it can be read back below.
    let id = &config.scene_ids()[0];
    let root = tmp.path().join("ds");
    let dir = root.join("scenes").join(id);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(root.join("config.toml"), config.to_toml()).unwrap();
    let told = Told::default();
    let summary = generate_scene(&config, &lib, &g, 0, id, &dir, &told).unwrap();
    assert_eq!(summary.images, 2);
    assert_eq!(summary.frame_images, 2 * FRAMES as usize);
    // Progress: the stages in order, and the render's share once per image row over the top
    // view and the frames (equal views, so equal shares), in increasing order up to 1.
    let stages = told.stages.into_inner().unwrap();
    assert_eq!(stages[..3], ["pile", "render", "masks"], "{stages:?}");
    let shares = told.shares.into_inner().unwrap();
    let rows = 64 * (1 + FRAMES as usize);
    assert_eq!(shares.len(), rows);
    for (i, f) in shares.iter().enumerate() {
        assert!((f - (i + 1) as f64 / rows as f64).abs() < 1e-12, "{i}: {f}");
    }

    let scene = read_json(&dir.join("scene.json"));
    let coco: CocoFragment = serde_json::from_value(read_json(&dir.join("coco.json"))).unwrap();
    let pile = particles(&scene);
    let frames: Vec<Camera> = serde_json::from_value(scene["cameras"]["frames"].clone()).unwrap();
    assert_eq!(frames.len(), FRAMES as usize);
    let top: Camera = serde_json::from_value(scene["cameras"]["top"].clone()).unwrap();

    // Which frames each particle is annotated in (one lighting's images suffice: every
    // lighting of a frame shares its pass, checked below).
    let mut seen_in: BTreeMap<u32, BTreeSet<u32>> = BTreeMap::new();
    let mut frame_annotations = 0;
    for (k, cam) in frames.iter().enumerate() {
        let k = k as u32;
        // The frame's camera file is the one scene.json records, at the top camera's
        // intrinsics, moved along the path.
        let file: Camera =
            serde_json::from_value(read_json(&dir.join(format!("camera_frame{k:03}.json"))))
                .unwrap();
        assert_eq!(&file, cam);
        assert_eq!(cam.intrinsics(), top.intrinsics());
        let pass = image::open(dir.join(format!("instance_frame{k:03}.png")))
            .unwrap()
            .into_luma16();
        let (w, h) = pass.dimensions();
        let images: Vec<&Image> = coco
            .images
            .iter()
            .filter(|i| i.extra.get("frame") == Some(&serde_json::json!(k)))
            .collect();
        assert_eq!(images.len(), 2, "frame {k}: one image per lighting");
        let mut per_image: Vec<BTreeMap<u32, Vec<u8>>> = Vec::new();
        for img in &images {
            assert!(img.id > FRAME_IMAGE_ID_BASE);
            let name = img.extra["lighting"].as_str().unwrap();
            assert_eq!(
                img.file_name,
                format!("scenes/{id}/rgb_{name}_frame{k:03}.png")
            );
            assert!(dir.join(format!("rgb_{name}_frame{k:03}.png")).is_file());
            let mut masks = BTreeMap::new();
            for a in coco.annotations.iter().filter(|a| a.image_id == img.id) {
                assert_eq!(a.category_id, 1);
                let pid = a.extra["particle_id"].as_u64().unwrap() as u32;
                let mask = a
                    .segmentation
                    .as_ref()
                    .unwrap()
                    .to_rle(w, h)
                    .unwrap()
                    .to_mask();
                // Decoded row-major, as the pass.
                for x in 0..w {
                    for y in 0..h {
                        let in_mask = mask[(y * w + x) as usize] != 0;
                        let in_pass = pass.get_pixel(x, y)[0] as u32 == pid;
                        assert_eq!(
                            in_mask, in_pass,
                            "frame {k}, particle {pid}: pixel ({x}, {y}) differs from the pass"
                        );
                    }
                }
                // The annotation describes the particle the pile has under that id.
                let p = &pile[&pid];
                assert!((a.extra["size_mm"].as_f64().unwrap() - p.size * 1e3).abs() < 1e-9);
                assert!(masks.insert(pid, mask).is_none(), "particle {pid} twice");
            }
            per_image.push(masks);
        }
        // Every lighting of a frame carries the same masks.
        assert_eq!(per_image[0], per_image[1], "frame {k}");
        for (pid, mask) in &per_image[0] {
            // The particle with this id covers its mask from this frame's camera: its
            // library mesh at its pose, rasterised with the frame camera, contains every
            // mask pixel (pixel-centre rule, as the pass).
            let wm = pile[pid].world_mesh(&lib);
            let sil = silhouette(cam, &wm.vertices, &wm.triangles);
            let [x0, y0, x1, _] = sil.bounds.expect("visible particle has a silhouette");
            let sw = x1 - x0 + 1;
            let outside = (0..w)
                .flat_map(|x| (0..h).map(move |y| (x, y)))
                .filter(|&(x, y)| mask[(y * w + x) as usize] != 0)
                .filter(|&(x, y)| {
                    !(x >= x0
                        && y >= y0
                        && x <= x1
                        && sil
                            .covered
                            .get(((y - y0) * sw + (x - x0)) as usize)
                            .copied()
                            .unwrap_or(false))
                })
                .count();
            // f32 rays may fall either side of an edge through a pixel centre.
            assert!(
                outside <= 1,
                "frame {k}: {outside} pixels of particle {pid}'s mask lie outside its silhouette"
            );
            seen_in.entry(*pid).or_default().insert(k);
            frame_annotations += 1;
        }
    }
    assert_eq!(summary.frame_instances_2d, 2 * frame_annotations);
    let shared = seen_in.values().filter(|f| f.len() >= 2).count();
    assert!(
        shared >= 5,
        "only {shared} particles annotated in two or more frames"
    );
    // The frames are different pictures: the path moved the camera.
    assert_ne!(frames[0], frames[2]);
    let p0 = image::open(dir.join("instance_frame000.png")).unwrap();
    let p2 = image::open(dir.join("instance_frame002.png")).unwrap();
    assert_ne!(p0.as_bytes(), p2.as_bytes());

    // `render --camera trajectory` of the generated scene, at its resolution and spp with its
    // own lightings and seed, traces the very frames generate wrote.
    let saved = load_saved_scene(&dir).unwrap();
    let (lightings, seed) = default_lightings_and_seed(Some(&saved));
    let again = tmp.path().join("again");
    let job = RenderJob {
        scene: dir.clone(),
        out: again.clone(),
        resolution: 64,
        spp: 1,
        lightings,
        views: views_for(Some(&saved), "trajectory").unwrap(),
        seed,
        threads: 1,
        linear_exr: false,
        exposure_ev: 0.0,
        path: PathSettings::default(),
        adaptive: None,
        textures: TextureFolders::default(),
        denoised: false,
        photos: Vec::new(),
    };
    let shares = std::sync::Mutex::new(Vec::new());
    let report = run_job_with(&job, saved.render, std::time::Instant::now(), &|f| {
        shares.lock().unwrap().push(f)
    })
    .unwrap();
    // One share per row of every view, increasing, the views weighed alike (equal sizes).
    let shares = shares.into_inner().unwrap();
    let rows = 64 * report.views.len();
    assert!(report.views.len() >= FRAMES as usize);
    assert_eq!(shares.len(), rows);
    for (i, f) in shares.iter().enumerate() {
        assert!((f - (i + 1) as f64 / rows as f64).abs() < 1e-12, "{i}: {f}");
    }
    for k in 0..FRAMES {
        for f in [
            format!("rgb_sun_frame{k:03}.png"),
            format!("rgb_overcast_frame{k:03}.png"),
            format!("instance_frame{k:03}.png"),
        ] {
            assert!(
                std::fs::read(again.join(&f)).unwrap() == std::fs::read(dir.join(&f)).unwrap(),
                "{f} differs from the generated one"
            );
        }
    }
}

#[test]
fn a_bad_trajectory_field_is_named_with_its_value() {
    for (line, key, value) in [
        ("frames = 0", "render.trajectory.frames", "0"),
        ("frames = 500", "render.trajectory.frames", "500"),
        (
            "frames = 2\nstart_m = [0.0, 0.0]",
            "render.trajectory.end_m",
            "missing",
        ),
        (
            "frames = 2\nheight_m = -1.0",
            "render.trajectory.height_m",
            "-1",
        ),
        (
            "frames = 2\nlength_m = 1e9",
            "render.trajectory.length_m",
            "1000000000",
        ),
    ] {
        let e = Config::parse(&format!("[render.trajectory]\n{line}\n"), "t.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains(key) && e.contains(value), "{line}: {e}");
    }
    // Unknown and missing keys are the parser's errors, with the file and line.
    let e = Config::parse("[render.trajectory]\nframes = 2\nfrmaes = 3\n", "t.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("frmaes") && e.contains("line 3"), "{e}");
    let e = Config::parse("[render.trajectory]\nheight_m = 1.0\n", "t.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("frames"), "{e}");
}
