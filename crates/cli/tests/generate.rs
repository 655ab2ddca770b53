//! `ballast-synth generate` end to end on a tiny config: the labels agree with the field's
//! tools, the bytes do not depend on threads, interruption or sharding, and bad input fails
//! cleanly with completed scenes intact.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use ballast_dataset::document::{SceneDocument, FORMAT, VERSION};
use common::{assert_same, bin, check_with_python_tools, generate, ok, snapshot, tiny_config};

/// One reference dataset (2 threads), shared by the tests of this file.
fn reference() -> &'static PathBuf {
    static REF: OnceLock<PathBuf> = OnceLock::new();
    REF.get_or_init(|| {
        // Under target/tmp, named by process so concurrent runs do not collide; folders of
        // earlier runs whose process is gone are removed.
        let base = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"));
        if let Ok(entries) = std::fs::read_dir(base) {
            for e in entries.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if let Some(pid) = name.strip_prefix("ballast-gen-ref-") {
                    if !std::path::Path::new("/proc").join(pid).exists() {
                        let _ = std::fs::remove_dir_all(e.path());
                    }
                }
            }
        }
        let dir = base.join(format!("ballast-gen-ref-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let cfg = tiny_config(&dir, "");
        let out = dir.join("ds");
        ok(&generate(&cfg, &out, &["--threads", "2"]));
        out
    })
}

#[test]
fn dataset_has_every_output_of_the_layout() {
    let root = reference();
    for f in ["dataset.json", "config.toml", "coco/annotations.json"] {
        assert!(root.join(f).is_file(), "{f}");
    }
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(root.join("dataset.json")).unwrap()).unwrap();
    let table = m["table2"].as_array().unwrap();
    assert_eq!(table.len(), 2);
    // Three lightings, two of them suns at different places: three images per scene.
    assert_eq!(table[0]["images"], 3);
    for scene in ["s00000-fi7", "s00001-fi39"] {
        let d = root.join("scenes").join(scene);
        for f in [
            "COMPLETE",
            "scene.json",
            "rgb_sun.png",
            "rgb_overcast.png",
            "rgb_sun_2.png",
            "instance.png",
            "depth.exr",
            "heightmap.exr",
            "heightmap.png",
            "overlay.png",
            "pointcloud.ply",
            "boxes3d.json",
            "psd.csv",
            "morphology.csv",
            "camera.json",
            "coco.json",
            "grains.bin",
        ] {
            assert!(d.join(f).is_file(), "{scene}/{f}");
        }
        let bytes = std::fs::read(d.join("scene.json")).unwrap();
        // The file is exactly one typed scene document (the one `pile` writes too): parsing
        // and writing it back loses or adds nothing.
        let doc: SceneDocument = serde_json::from_slice(&bytes).unwrap();
        let mut again = serde_json::to_vec_pretty(&doc).unwrap();
        again.push(b'\n');
        assert!(
            again == bytes,
            "{scene}/scene.json is not one SceneDocument"
        );
        assert_eq!((doc.format.as_str(), doc.version), (FORMAT, VERSION));
        assert!(doc.summary.is_some() && doc.recipe.is_some() && doc.cameras.is_some());
        let s: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
        let n = s["particles"].as_array().unwrap().len();
        assert!((30..=40).contains(&n), "{n} particles");
        assert_eq!(std::fs::read_dir(d.join("meshes")).unwrap().count(), n);
        // The realised PSD is measured from what was placed; a few dozen rocks cannot follow
        // the coarse curve closely (the pile tests check that at full counts), but the fines
        // balance holds the fouling index.
        let (t, r) = (
            s["summary"]["target_fi_9_5"].as_f64().unwrap(),
            s["summary"]["realised_fi_9_5"].as_f64().unwrap(),
        );
        assert!((t - r).abs() <= 1.0, "{scene}: FI {r} vs target {t}");
        assert!(s["summary"]["psd_max_deviation"].as_f64().unwrap() >= 0.0);
        assert!(s["summary"]["instances_2d"].as_u64().unwrap() > 0);
    }
    // Fouling shows: fi39's target FI is the higher.
    let fi = |i: usize| table[i]["fi"].as_f64().unwrap();
    assert!(fi(0) < fi(1));
}

#[test]
fn pycocotools_masks_equal_the_instance_pass_and_plyfile_reads_the_clouds() {
    check_with_python_tools(reference());
}

/// Reads the fixed-layout binary PLY our point clouds use: (xyz, normal, particle id) per point.
fn read_cloud(path: &Path) -> Vec<([f32; 3], [f32; 3], i32)> {
    let bytes = std::fs::read(path).unwrap();
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .unwrap()
        + 11;
    bytes[end..]
        .chunks_exact(31)
        .map(|c| {
            let f = |o: usize| f32::from_le_bytes(c[o..o + 4].try_into().unwrap());
            (
                [f(0), f(4), f(8)],
                [f(15), f(19), f(23)],
                i32::from_le_bytes(c[27..31].try_into().unwrap()),
            )
        })
        .collect()
}

fn point_triangle_distance(p: [f64; 3], a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    // Ericson, Real-Time Collision Detection 5.1.5: closest point on a triangle.
    let sub = |x: [f64; 3], y: [f64; 3]| [x[0] - y[0], x[1] - y[1], x[2] - y[2]];
    let dot = |x: [f64; 3], y: [f64; 3]| x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
    let at = |u: f64, v: f64| {
        let q = [
            a[0] + u * (b[0] - a[0]) + v * (c[0] - a[0]),
            a[1] + u * (b[1] - a[1]) + v * (c[1] - a[1]),
            a[2] + u * (b[2] - a[2]) + v * (c[2] - a[2]),
        ];
        dot(sub(p, q), sub(p, q)).sqrt()
    };
    let (ab, ac, ap) = (sub(b, a), sub(c, a), sub(p, a));
    let (d1, d2) = (dot(ab, ap), dot(ac, ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return at(0.0, 0.0);
    }
    let bp = sub(p, b);
    let (d3, d4) = (dot(ab, bp), dot(ac, bp));
    if d3 >= 0.0 && d4 <= d3 {
        return at(1.0, 0.0);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return at(d1 / (d1 - d3), 0.0);
    }
    let cp = sub(p, c);
    let (d5, d6) = (dot(ab, cp), dot(ac, cp));
    if d6 >= 0.0 && d5 <= d6 {
        return at(0.0, 1.0);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return at(0.0, d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return at(1.0 - w, w);
    }
    let denom = 1.0 / (va + vb + vc);
    at(vb * denom, vc * denom)
}

/// Every point of a particle lies on its mesh with that surface's normal (the normal pass's,
/// not one estimated from the depth map, which was 2.4 degrees off at the median and over 10
/// degrees for a fifth of the points), and no point lies under the fines: an oblique view
/// that looks in through the sample's open side sees the floor and buried faces under the
/// one-sided fines sheet, which no camera could see through real fines.
#[test]
fn cloud_points_lie_on_their_mesh_with_its_normal_and_none_under_the_fines() {
    for scene in ["s00000-fi7", "s00001-fi39"] {
        let d = reference().join("scenes").join(scene);
        let cloud = read_cloud(&d.join("pointcloud.ply"));
        let doc: SceneDocument =
            serde_json::from_slice(&std::fs::read(d.join("scene.json")).unwrap()).unwrap();
        let fines = &doc.pile.fines;
        let mut under = 0;
        for (p, _, _) in &cloud {
            let [x, y, z] = p.map(f64::from);
            // The rendered surface is the analytic one sampled on a grid of a few mm.
            if z < fines.surface_at(x, y) - 1e-3 {
                under += 1;
            }
        }
        assert_eq!(
            under,
            0,
            "{scene}: {under} of {} points under the fines",
            cloud.len()
        );

        let (mut checked, mut off) = (0, 0);
        let mut meshes = BTreeMap::new();
        for (i, (p, n, id)) in cloud.iter().enumerate() {
            // Every 7th point keeps the brute-force distance cheap.
            if *id == 0 || i % 7 != 0 {
                continue;
            }
            let mesh = meshes.entry(*id).or_insert_with(|| {
                ballast_mesh::read(
                    &d.join(format!("meshes/particle_{id:05}.ply")),
                    ballast_core::Unit::M,
                )
                .unwrap()
            });
            let q = [p[0] as f64, p[1] as f64, p[2] as f64];
            let (dist, tri) = mesh
                .triangles
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|k| mesh.vertices[k as usize]);
                    (point_triangle_distance(q, a, b, c), [a, b, c])
                })
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .unwrap();
            assert!(
                dist <= 1e-3,
                "{scene}: point {i} of particle {id} is {:.2} mm from its mesh",
                dist * 1e3
            );
            let [a, b, c] = tri;
            let (u, v) = (
                [0, 1, 2].map(|k| b[k] - a[k]),
                [0, 1, 2].map(|k| c[k] - a[k]),
            );
            let m = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            let cos = (m[0] * n[0] as f64 + m[1] * n[1] as f64 + m[2] * n[2] as f64)
                / (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
            // A point on an edge may be nearest to the face beside the one the ray hit.
            if cos.abs() < 1f64.to_radians().cos() {
                off += 1;
            }
            checked += 1;
        }
        assert!(checked > 100, "{scene}: only {checked} points checked");
        assert!(
            off * 100 <= checked * 3,
            "{scene}: {off} of {checked} normals more than 1 degree from their mesh's"
        );
    }
}

#[test]
fn one_and_two_threads_give_identical_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = tiny_config(dir.path(), "");
    let out = dir.path().join("ds");
    ok(&generate(&cfg, &out, &["--threads", "1"]));
    assert_same(reference(), &out);
}

#[test]
fn a_run_killed_mid_scene_and_rerun_ends_identical() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = tiny_config(dir.path(), "");
    let out = dir.path().join("ds");
    let mut child = bin()
        .args(["generate", "--threads", "1", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Kill it once the first scene is complete and the second is under way.
    let t0 = Instant::now();
    while !out.join("scenes/s00000-fi7/COMPLETE").exists()
        && t0.elapsed() < Duration::from_secs(300)
    {
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(
        !out.join("dataset.json").exists(),
        "the run finished before it was killed"
    );
    ok(&generate(&cfg, &out, &["--threads", "2"]));
    assert!(!out.join("scenes/.partial-s00001-fi39").exists());
    assert_same(reference(), &out);
}

#[test]
fn two_shards_plus_finalize_equal_one_unsharded_run() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = tiny_config(dir.path(), "");
    let out = dir.path().join("ds");
    ok(&generate(&cfg, &out, &["--shard", "1/2"]));
    assert!(!out.join("dataset.json").exists());
    let o = generate(&cfg, &out, &["--finalize"]);
    assert!(
        !o.status.success(),
        "finalize must refuse while scenes are missing"
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("s00000-fi7") && err.contains("not complete"),
        "{err}"
    );
    // A scene another live process holds is left to it, and the run says so with exit
    // status 75 (try again later): a scheduler retries the task instead of counting it done.
    let held = ballast_dataset::DatasetLayout::new(&out)
        .lock_scene("s00000-fi7")
        .unwrap()
        .unwrap();
    let o = generate(&cfg, &out, &["--shard", "0/2"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.code() == Some(75) && err.contains("s00000-fi7") && err.contains("live process"),
        "{:?} {err}",
        o.status
    );
    assert!(!out.join("scenes/s00000-fi7").exists());
    drop(held);
    ok(&generate(&cfg, &out, &["--shard", "0/2"]));
    // Finalize records the config the scenes were made with: another one is refused...
    let o = generate(&cfg, &out, &["--finalize", "--spp", "9"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("config.toml") && err.contains("spp"),
        "{err}"
    );
    // ... an option with no config named is checked against the dataset's config, so the
    // refusal names that option's key, not the first where its config and the defaults differ...
    let o = bin()
        .args(["generate", "--finalize", "--spp", "9", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("render.spp") && err.contains('9'),
        "{err}"
    );
    // ... and with no config named, the dataset's own is taken (not the built-in defaults).
    let o = bin()
        .args(["generate", "--finalize", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    ok(&o);
    // The report page is part of the dataset, the same bytes as the unsharded run's.
    assert!(std::fs::read_to_string(out.join("report.html"))
        .unwrap()
        .contains("Table 2"));
    assert_same(reference(), &out);
    // A folder that generate never wrote is no dataset, and is not created.
    let none = dir.path().join("none");
    let o = bin()
        .args(["generate", "--finalize", "--out"])
        .arg(&none)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("not a dataset folder"),
        "{err}"
    );
    assert!(!none.exists());
}

#[test]
fn a_gradation_file_or_library_changed_between_shards_is_refused() {
    // config.toml names a gradation file and a library folder by path: editing either between
    // two runs into one dataset would mix scenes of two inputs under one config.
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let site = d.join("site.toml");
    std::fs::write(&site, "clean = \"fi7\"\nfouled_to_fi = 10\n").unwrap();
    for (lib, seed) in [("lib5", "5"), ("lib6", "6")] {
        let o = bin()
            .args(["shapes", "build", "--count", "4", "--seed", seed, "--out"])
            .arg(d.join(lib))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let tiny = common::TINY.replace(
        "gradations = [\"fi7\", \"fi39\"]",
        "gradations = [\"site.toml\", \"fi39\"]",
    );
    let tiny = tiny.replace(
        "[library]\ncount = 12\nseed = 5\n",
        "[library]\nsource = \"lib\"\n",
    );
    assert!(tiny.contains("site.toml") && tiny.contains("source = \"lib\""));
    let cfg = d.join("t.toml");
    std::fs::write(&cfg, tiny).unwrap();
    let use_lib = |name: &str| {
        let _ = std::fs::remove_file(d.join("lib"));
        std::os::unix::fs::symlink(d.join(name), d.join("lib")).unwrap();
    };
    let refused = |o: std::process::Output, what: &[&str]| {
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "accepted: {err}");
        assert!(what.iter().all(|w| err.contains(w)), "{err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    };
    let out = d.join("ds");
    use_lib("lib5");
    ok(&generate(&cfg, &out, &["--shard", "0/2"]));
    std::fs::write(&site, "clean = \"fi7\"\nfouled_to_fi = 25\n").unwrap();
    refused(
        generate(&cfg, &out, &["--shard", "1/2"]),
        &[
            "inputs.json",
            "gradations[0]: the file 'site.toml' was edited",
        ],
    );
    std::fs::write(&site, "clean = \"fi7\"\nfouled_to_fi = 10\n").unwrap();
    use_lib("lib6");
    refused(
        generate(&cfg, &out, &["--shard", "1/2"]),
        &[
            "inputs.json",
            "the library 'lib': 4 shapes",
            "folder was changed",
        ],
    );
    assert!(!out.join("scenes/s00001-fi39").exists());
    // With both restored, the second shard runs and the dataset finalizes; the record is
    // compared by value, so one written with other formatting (another serde_json) passes.
    use_lib("lib5");
    let pinned = out.join("inputs.json");
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&pinned).unwrap()).unwrap();
    std::fs::write(&pinned, record.to_string()).unwrap();
    ok(&generate(&cfg, &out, &["--shard", "1/2"]));
    assert!(out.join("dataset.json").is_file());
}

#[test]
fn adaptive_sampling_gives_the_same_bytes_at_one_and_two_threads_and_in_two_shards() {
    // 8 spp with a test after every 4 samples, so pixels do stop at different counts.
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("adaptive.toml");
    let text = common::TINY.replace("spp = 2\n", "spp = 8\nmin_spp = 4\n");
    assert_ne!(text, common::TINY);
    std::fs::write(&cfg, text).unwrap();
    let flag = ["--noise-threshold", "0.3"];
    let whole = dir.path().join("whole");
    ok(&generate(
        &cfg,
        &whole,
        &[&["--threads", "1"][..], &flag].concat(),
    ));
    let config = std::fs::read_to_string(whole.join("config.toml")).unwrap();
    assert!(config.contains("noise_threshold = 0.3"), "{config}");
    // Adaptive sampling did act: some pixels of the top view stopped at 4 samples, others not.
    let scene: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(whole.join("scenes/s00000-fi7/scene.json")).unwrap(),
    )
    .unwrap();
    let samples = scene["timings"]["render_stats"]["samples"]
        .as_u64()
        .unwrap();
    assert!(
        samples < 96 * 96 * 8 && samples > 96 * 96 * 4,
        "{samples} samples: no pixel stopped early, or none went on"
    );
    let sharded = dir.path().join("sharded");
    for shard in ["1/2", "0/2"] {
        let args = [&["--threads", "2", "--shard", shard][..], &flag].concat();
        ok(&generate(&cfg, &sharded, &args));
    }
    ok(&generate(
        &cfg,
        &sharded,
        &[&["--finalize"][..], &flag].concat(),
    ));
    assert_same(&whole, &sharded);
}

#[test]
fn denoised_copies_sit_beside_raw_images_that_keep_their_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = tiny_config(dir.path(), "");
    let out = dir.path().join("ds");
    ok(&generate(&cfg, &out, &["--threads", "2", "--denoised"]));
    let config = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(config.contains("denoised = true"), "{config}");
    let reference = reference();
    let mut compared = 0;
    for scene in std::fs::read_dir(reference.join("scenes")).unwrap() {
        let scene = scene.unwrap().path();
        let name = scene.file_name().unwrap().to_owned();
        for f in std::fs::read_dir(&scene).unwrap() {
            let f = f.unwrap().path();
            let file = f.file_name().unwrap().to_string_lossy().into_owned();
            assert!(!file.contains("denoised"), "{file} without --denoised");
            let Some(stem) = file
                .strip_prefix("rgb_")
                .and_then(|s| s.strip_suffix(".png"))
            else {
                continue;
            };
            // The raw image is the same bytes as without the option.
            let ours = out.join("scenes").join(&name).join(&file);
            assert_eq!(
                std::fs::read(&f).unwrap(),
                std::fs::read(&ours).unwrap(),
                "{file}"
            );
            // Its denoised copy: same size, about the same light, less pixel-to-pixel noise.
            let dn = out
                .join("scenes")
                .join(&name)
                .join(format!("rgb_{stem}_denoised.png"));
            let raw = image::open(&f).unwrap().to_luma32f();
            let clean = image::open(&dn).unwrap().to_luma32f();
            assert_eq!(raw.dimensions(), clean.dimensions(), "{}", dn.display());
            let mean = |i: &image::ImageBuffer<image::Luma<f32>, Vec<f32>>| {
                i.pixels().map(|p| p.0[0] as f64).sum::<f64>() / i.len() as f64
            };
            let roughness = |i: &image::ImageBuffer<image::Luma<f32>, Vec<f32>>| {
                let (w, h) = i.dimensions();
                let mut s = 0.0;
                for y in 0..h {
                    for x in 1..w {
                        let d = i.get_pixel(x, y).0[0] - i.get_pixel(x - 1, y).0[0];
                        s += (d * d) as f64;
                    }
                }
                s / ((w - 1) * h) as f64
            };
            let (m_raw, m_dn) = (mean(&raw), mean(&clean));
            assert!(
                (m_dn - m_raw).abs() < 0.03 * m_raw,
                "{file}: mean {m_dn} against {m_raw}"
            );
            assert_ne!(raw, clean, "{file}: the denoised copy is the raw image");
            // At 2 spp and 3 mm pixels the sun images' pixel-to-pixel differences are mostly
            // edges and texture, the overcast one's mostly noise (how much closer to a
            // reference the denoiser gets is tested in ballast-render's tests/denoise.rs).
            assert!(
                stem.starts_with("sun") || roughness(&clean) < 0.7 * roughness(&raw),
                "{file}: denoised {} against raw {}",
                roughness(&clean),
                roughness(&raw)
            );
            compared += 1;
        }
        let doc: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join("scenes").join(&name).join("scene.json")).unwrap(),
        )
        .unwrap();
        assert!(doc["timings"]["render_stats"]["denoise_seconds"]
            .as_f64()
            .is_some());
    }
    assert_eq!(compared, 6, "two scenes of three lightings");
    // The copies' own COCO file: the raw file's images and annotations, each image's file
    // that of its copy; none for a dataset without copies.
    let read = |p: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let coco = read(&out.join("coco/annotations.json"));
    let mut dn = read(&out.join("coco/annotations_denoised.json"));
    assert_eq!(dn["annotations"], coco["annotations"]);
    let images = dn["images"].as_array_mut().unwrap();
    assert_eq!(images.len(), 6);
    for (im, raw) in images.iter_mut().zip(coco["images"].as_array().unwrap()) {
        let name = im["file_name"].as_str().unwrap().to_owned();
        let lighting = raw["lighting"].as_str().unwrap();
        assert!(
            name.ends_with(&format!("/rgb_{lighting}_denoised.png")),
            "{name}"
        );
        assert!(out.join(&name).is_file(), "{name}");
        im["file_name"] = raw["file_name"].clone();
    }
    assert_eq!(dn["images"], coco["images"]);
    let manifest = read(&out.join("dataset.json"));
    assert_eq!(manifest["coco_denoised"], "coco/annotations_denoised.json");
    assert!(!reference.join("coco/annotations_denoised.json").exists());
    assert!(read(&reference.join("dataset.json"))
        .get("coco_denoised")
        .is_none());
    // `render --denoised` of a generated scene, at the dataset's resolution and spp, writes
    // the very denoised copies generate wrote, beside the very raw images.
    let scene = out.join("scenes/s00001-fi39");
    let again = dir.path().join("again");
    let o = bin()
        .args(["render", "--resolution", "96", "--spp", "2", "--denoised"])
        .arg("--out")
        .arg(&again)
        .arg(&scene)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut same = 0;
    for f in std::fs::read_dir(&scene).unwrap() {
        let file = f.unwrap().file_name().to_string_lossy().into_owned();
        if file.starts_with("rgb_") && file.ends_with(".png") {
            assert!(
                std::fs::read(scene.join(&file)).unwrap()
                    == std::fs::read(again.join(&file)).unwrap(),
                "{file} differs from the generated one"
            );
            same += 1;
        }
    }
    assert_eq!(same, 6, "three raw images and their denoised copies");
    // A copy gone (say, a scene re-made without the option): finalize no longer lists the
    // copies rather than list a missing file.
    std::fs::remove_file(scene.join("rgb_sun_denoised.png")).unwrap();
    ok(&generate(&cfg, &out, &["--finalize", "--denoised"]));
    assert!(!out.join("coco/annotations_denoised.json").exists());
    assert!(read(&out.join("dataset.json"))
        .get("coco_denoised")
        .is_none());
}

#[test]
fn bad_config_and_unwritable_output_fail_with_one_clear_line() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = tiny_config(dir.path(), "\n[render]\nspp = 2\n");
    let o = generate(&cfg, &dir.path().join("ds"), &[]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("tiny.toml") && err.contains("line"), "{err}");
    // A key that does nothing alone is said so (a shard that owns no scene: nothing is made).
    let idle = dir.path().join("idle.toml");
    let text = common::TINY.replace(
        "spp = 2\n",
        "spp = 2\nmin_spp = 4\ncamera = \"orthographic\"\n",
    );
    std::fs::write(
        &idle,
        format!(
            "{text}\n[photo]\ndefocus_f_number = [2.0, 4.0]\n\
             [render.trajectory]\nframes = 2\nstart_m = [0.0, 0.0]\nend_m = [5.0, 5.0]\n"
        ),
    )
    .unwrap();
    let o = generate(&idle, &dir.path().join("idle"), &["--shard", "5/6"]);
    let err = String::from_utf8_lossy(&o.stderr);
    for said in [
        "warning: render.min_spp = 4 does nothing without render.noise_threshold",
        "warning: photo.defocus_f_number does nothing through an orthographic camera",
        "warning: `render.trajectory.end_m` = [5, 5]: the path leaves the 0.3 x 0.3 m sample",
    ] {
        assert!(o.status.success() && err.contains(said), "{err}");
    }
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[pile]\nlayout = \"heap\"\n").unwrap();
    let err =
        String::from_utf8_lossy(&generate(&bad, &dir.path().join("ds"), &[]).stderr).into_owned();
    assert!(err.contains("bad.toml") && err.contains("heap"), "{err}");
    // Values out of range and unknown gradations name the file and line too.
    std::fs::write(&bad, "seed = 1\n\n[render]\nspp = 0\n").unwrap();
    let err =
        String::from_utf8_lossy(&generate(&bad, &dir.path().join("ds"), &[]).stderr).into_owned();
    assert!(
        err.starts_with("error: ") && err.contains("bad.toml: line 4: `render.spp` = 0"),
        "{err}"
    );
    std::fs::write(&bad, "seed = 1\ngradations = [\"fi7\", \"fi8\"]\n").unwrap();
    let err =
        String::from_utf8_lossy(&generate(&bad, &dir.path().join("ds"), &[]).stderr).into_owned();
    assert!(
        err.contains("bad.toml: line 2: gradations[1]: unknown gradation 'fi8'"),
        "{err}"
    );
    // Two unnamed tables are both "custom": Table 2 would count the second's scenes under
    // the first's FI. Two equal ones (or fi7 twice) are one gradation.
    let table = |p: &str| {
        format!("{{ sieves_mm = [76.2, 38.1, 9.5, 4.75, 0.075], passing = [100, {p}, 1] }}")
    };
    std::fs::write(
        &bad,
        format!(
            "seed = 1\ngradations = [{}, {}]\n",
            table("45, 6, 4"),
            table("60, 30, 25")
        ),
    )
    .unwrap();
    let err =
        String::from_utf8_lossy(&generate(&bad, &dir.path().join("ds"), &[]).stderr).into_owned();
    assert!(
        err.contains("bad.toml: line 2: gradations[1]: named 'custom' as gradations[0] is, with another curve"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(!dir.path().join("ds").exists());
    let file = dir.path().join("a-file");
    std::fs::write(&file, "").unwrap();
    let o = generate(&tiny_config(dir.path(), ""), &file.join("ds"), &[]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("a-file") && !err.contains("panicked"), "{err}");
    // A folder holding another tool's config.toml is refused before anything is written there.
    let foreign = dir.path().join("foreign");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("config.toml"), "[tool]\nname = \"other\"\n").unwrap();
    let o = generate(&tiny_config(dir.path(), ""), &foreign, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("config.toml"), "{err}");
    let names: Vec<_> = std::fs::read_dir(&foreign)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        names,
        ["config.toml"],
        "a refused run wrote into the folder"
    );
}

#[test]
fn a_full_disk_fails_cleanly_and_leaves_completed_scenes_intact() {
    // A small tmpfs stands in for a full disk; mounting needs root (as CI runs).
    let dir = tempfile::tempdir().unwrap();
    let mnt = dir.path().join("small-disk");
    std::fs::create_dir_all(&mnt).unwrap();
    let scene0 = reference().join("scenes/s00000-fi7");
    let used: u64 = snapshot(&scene0).values().map(|v| v.len() as u64).sum();
    let size = used + 256 * 1024;
    let mounted = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", &format!("size={size}")])
        .arg("tmpfs")
        .arg(&mnt)
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !mounted {
        if std::env::var_os("CI").is_some() {
            panic!("CI is set but a tmpfs could not be mounted for the full-disk test");
        }
        eprintln!("skipping full-disk test: cannot mount a tmpfs here (needs root)");
        return;
    }
    let out = mnt.join("ds");
    let res = {
        // The first scene is already done; the second cannot fit.
        std::fs::create_dir_all(out.join("scenes")).unwrap();
        let copy = std::process::Command::new("cp")
            .arg("-r")
            .arg(&scene0)
            .arg(out.join("scenes/s00000-fi7"))
            .status()
            .unwrap();
        assert!(copy.success());
        let before = snapshot(&out.join("scenes/s00000-fi7"));
        let cfg = tiny_config(dir.path(), "");
        let o = generate(&cfg, &out, &[]);
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        let after = snapshot(&out.join("scenes/s00000-fi7"));
        (
            o.status.success(),
            err,
            before == after,
            out.join("scenes/s00001-fi39").exists(),
        )
    };
    let _ = std::process::Command::new("umount").arg(&mnt).status();
    let (success, err, intact, second) = res;
    assert!(!success, "generate succeeded on a full disk");
    assert!(
        err.contains("No space left") && err.contains("s00001-fi39"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(intact, "the completed scene changed");
    assert!(!second, "a partial scene was left in place");
}

#[test]
fn render_of_a_generated_scene_reproduces_its_images_and_takes_new_settings() {
    let r = reference();
    let scene = r.join("scenes/s00000-fi7");
    let tmp = tempfile::tempdir().unwrap();
    // At the dataset's resolution and spp, with the scene's own lightings and seed (the
    // defaults), the poses, fines and grains read back from scene.json and grains.bin give
    // the very bytes generate wrote.
    let same = tmp.path().join("same");
    let o = bin()
        .args(["render", "--resolution", "96", "--spp", "2", "--out"])
        .arg(&same)
        .arg(&scene)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "rgb_sun.png",
        "rgb_overcast.png",
        "rgb_sun_2.png",
        "instance.png",
        "depth.exr",
        "camera.json",
    ] {
        assert!(
            std::fs::read(same.join(f)).unwrap() == std::fs::read(scene.join(f)).unwrap(),
            "{f} differs from the generated one"
        );
    }
    // Another lighting and resolution, from the scene.json path itself.
    let other = tmp.path().join("other");
    let o = bin()
        .args([
            "render",
            "--resolution",
            "48",
            "--spp",
            "1",
            "--lighting",
            "shade",
        ])
        .arg("--out")
        .arg(&other)
        .arg(scene.join("scene.json"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = image::open(other.join("rgb_shade.png")).unwrap();
    assert_eq!((img.width(), img.height()), (48, 48));
    // A scene folder copied out of its dataset has no config.toml to name its library.
    let lone = tmp.path().join("lone/scenes/s00000-fi7");
    std::fs::create_dir_all(&lone).unwrap();
    std::fs::copy(scene.join("scene.json"), lone.join("scene.json")).unwrap();
    let o = bin()
        .args(["render", "--out"])
        .arg(tmp.path().join("x"))
        .arg(&lone)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("config.toml"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn render_leaves_a_generated_scene_alone_and_needs_its_grains() {
    let r = reference();
    let scene = r.join("scenes/s00000-fi7");
    let before = std::fs::read(scene.join("scene.json")).unwrap();
    let fails = |args: &[&std::ffi::OsStr], expect: &[&str]| {
        let o = bin().arg("render").args(args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} should fail");
        assert!(
            !err.contains("panicked") && err.lines().count() == 1,
            "{err}"
        );
        for e in expect {
            assert!(err.contains(e), "{args:?}: {err}");
        }
    };
    // Into its own folder (its labels describe its images), or a demo over its scene.json.
    // A 16 px, 1 spp render of `from` into `out`.
    let tiny = |out: &Path, from: &Path, expect: &[&str]| {
        let args = ["--resolution", "16", "--spp", "1", "--out"].map(std::ffi::OsStr::new);
        let mut all: Vec<&std::ffi::OsStr> = args.to_vec();
        all.extend([out.as_os_str(), from.as_os_str()]);
        fails(&all, expect)
    };
    tiny(&scene, &scene, &["--out", "COMPLETE"]);
    let json = scene.join("scene.json");
    fails(
        &["--demo".as_ref(), "2".as_ref(), json.as_os_str()],
        &["scene.json", "exists"],
    );
    assert_eq!(std::fs::read(scene.join("scene.json")).unwrap(), before);
    // Out of range before any pixel is traced.
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("x");
    fails(
        &[
            "--exposure-ev".as_ref(),
            "20".as_ref(),
            "--out".as_ref(),
            out.as_os_str(),
            scene.as_os_str(),
        ],
        &["--exposure-ev 20", "8"],
    );
    assert!(!out.exists());
    // A copy of the dataset whose scene lost grains.bin is refused, naming the file.
    let copy = tmp.path().join("ds");
    let sc = copy.join("scenes/s00000-fi7");
    std::fs::create_dir_all(&sc).unwrap();
    std::fs::copy(r.join("config.toml"), copy.join("config.toml")).unwrap();
    for f in std::fs::read_dir(&scene).unwrap() {
        let f = f.unwrap().path();
        if f.is_file() && f.file_name().unwrap() != "grains.bin" {
            std::fs::copy(&f, sc.join(f.file_name().unwrap())).unwrap();
        }
    }
    tiny(&out, &sc, &["grains.bin"]);
}

#[test]
fn compact_meshes_are_library_shapes_whose_poses_give_the_world_meshes() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = tiny_config(dir.path(), "");
    let out = dir.path().join("ds");
    ok(&generate(
        &cfg,
        &out,
        &["--threads", "2", "--compact-meshes"],
    ));
    let reference = reference();
    let scene = "scenes/s00000-fi7";
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join(scene).join("scene.json")).unwrap())
            .unwrap();
    let particles = doc["particles"].as_array().unwrap();
    assert!(particles.len() > 10, "{} particles", particles.len());
    let mesh = |p: &Path| ballast_mesh::read(p, ballast_core::Unit::M).unwrap();
    for p in particles {
        let id = p["id"].as_u64().unwrap();
        assert!(!out
            .join(scene)
            .join(format!("meshes/particle_{id:05}.ply"))
            .exists());
        let shape = mesh(&out.join(scene).join(format!(
            "meshes/shape_{:05}.ply",
            p["shape"].as_u64().unwrap()
        )));
        let world = mesh(
            &reference
                .join(scene)
                .join(format!("meshes/particle_{id:05}.ply")),
        );
        let f = |k: &str| -> Vec<f64> {
            p[k].as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        };
        let (t, q, s) = (
            f("translation"),
            f("rotation"),
            p["scale"].as_f64().unwrap(),
        );
        assert_eq!(shape.vertices.len(), world.vertices.len(), "particle {id}");
        assert_eq!(shape.triangles, world.triangles, "particle {id}");
        for (v, w) in shape.vertices.iter().zip(&world.vertices) {
            // rotation [x, y, z, w] applied to the scaled library point, then translation.
            let v = [v[0] * s, v[1] * s, v[2] * s];
            let u = [q[0], q[1], q[2]];
            let cross = |a: [f64; 3], b: [f64; 3]| {
                [
                    a[1] * b[2] - a[2] * b[1],
                    a[2] * b[0] - a[0] * b[2],
                    a[0] * b[1] - a[1] * b[0],
                ]
            };
            let c = cross(u, v);
            let c2 = cross(
                u,
                [c[0] + q[3] * v[0], c[1] + q[3] * v[1], c[2] + q[3] * v[2]],
            );
            for k in 0..3 {
                let r = v[k] + 2.0 * c2[k] + t[k];
                assert!(
                    (r - w[k]).abs() < 1e-6,
                    "particle {id}: {r} against {}",
                    w[k]
                );
            }
        }
    }
    // Only the meshes differ: the images and masks are the same bytes.
    for f in ["rgb_sun.png", "instance.png"] {
        assert_eq!(
            std::fs::read(out.join(scene).join(f)).unwrap(),
            std::fs::read(reference.join(scene).join(f)).unwrap(),
            "{f}"
        );
    }
}

#[test]
fn a_re_render_keeps_the_scenes_photo_options_and_its_drawn_lightings_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let photo = "\n[photo]\nexposure_ev = [-0.7, 0.7]\nwhite_balance = 0.1\n\
                 sensor_noise_e = [500.0, 2000.0]\n";
    let cfg = tiny_config(dir.path(), photo);
    let out = dir.path().join("ds");
    ok(&generate(&cfg, &out, &["--threads", "2", "--fi", "7"]));
    let scene = out.join("scenes/s00000-fi7");
    let render = |lighting: Option<&str>, to: &str| {
        let again = dir.path().join(to);
        let mut c = bin();
        c.arg("render")
            .arg(&scene)
            .args(["--resolution", "96", "--spp", "2", "--out"])
            .arg(&again);
        if let Some(l) = lighting {
            c.args(["--lighting", l]);
        }
        ok(&c.output().unwrap());
        again
    };
    let same = |a: &Path, f: &str, b: &str| {
        std::fs::read(a.join(f)).unwrap() == std::fs::read(scene.join(b)).unwrap()
    };
    // The photo options are recorded per image and applied again: the same bytes.
    let own = render(None, "own");
    for f in ["rgb_sun.png", "rgb_sun_2.png", "rgb_overcast.png"] {
        assert!(same(&own, f, f), "{f} differs from the generated one");
    }
    // Named, each lighting is the scene's own of that name, the k-th sun its k-th sun.
    let named = render(Some("overcast,sun"), "named");
    assert!(same(&named, "rgb_overcast.png", "rgb_overcast.png"));
    assert!(same(&named, "rgb_sun.png", "rgb_sun.png"));
    let suns = render(Some("sun,sun"), "suns");
    assert!(same(&suns, "rgb_sun_2.png", "rgb_sun_2.png"));
    // A sun placed by hand is another picture.
    let placed = render(Some("sun:50:135"), "placed");
    assert!(!same(&placed, "rgb_sun.png", "rgb_sun.png"));
}

#[test]
fn the_paper_layout_gives_its_labelled_small_particles_3d_labels_too() {
    // The published runner labels the small particles on the fines (ids after the coarse
    // ones); the 2D masks and the cloud name them, so they need meshes, boxes and morphology.
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("paper.toml");
    std::fs::write(
        &cfg,
        "seed = 3\ngradations = [\"fi30\"]\n[library]\ncount = 12\nseed = 5\n\
         [pile]\nlayout = \"paper\"\ncount_min = 40\ncount_max = 50\n\
         [render]\nresolution = 96\nspp = 1\nlightings = [\"sun\", \"overcast\"]\n\
         [annotate]\nmin_pixels = 10\npointcloud_points = 20000\noblique_views = 2\n\
         oblique_resolution = 64\nheightmap_resolution = 64\n",
    )
    .unwrap();
    let out = dir.path().join("ds");
    ok(&generate(&cfg, &out, &["--threads", "2"]));
    let scene = out.join("scenes/s00000-fi30");
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(scene.join("scene.json")).unwrap()).unwrap();
    let small = doc["pile"]["small_particles"].as_array().unwrap();
    assert!(!small.is_empty());
    for p in small {
        let id = p["id"].as_u64().unwrap();
        assert!(
            scene.join(format!("meshes/particle_{id:05}.ply")).is_file(),
            "{id}"
        );
    }
    // report.html's Table 2 row is dataset.json's: 3D instances with the small particles.
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("dataset.json")).unwrap()).unwrap();
    let row = &manifest["table2"][0];
    let coarse = doc["summary"]["particles"].as_u64().unwrap();
    assert!(row["instances_3d"].as_u64().unwrap() > coarse, "{row}");
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    let cells = format!(
        "<td>{}</td><td>{}</td><td>{}</td>",
        row["images"],
        row["instances_2d"],
        row["mean_points_3d"].as_f64().unwrap().round()
    );
    assert!(
        html.contains(&format!("{cells}<td>{}</td>", row["instances_3d"])),
        "{row}"
    );
    // Boxes hold their meshes, a, b, c are their sides, the overlay outlines the annotated
    // masks and the drop count is the unannotated visible particles (tests/python/check_generate.py).
    check_with_python_tools(&out);
}
