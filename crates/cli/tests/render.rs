//! `ballast-synth render` end to end: a real render of a small scene file, and clear refusals.

use std::path::Path;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ballast-synth"))
}

/// (width, height, bit depth, colour type) from a PNG's IHDR chunk.
fn png_header(path: &Path) -> (u32, u32, u8, u8) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[1..4], b"PNG", "{} is not a PNG", path.display());
    let be = |o: usize| u32::from_be_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    (be(16), be(20), b[24], b[25])
}

/// A scene file written by hand in the documented RenderScene JSON: one 10 cm cube, id 3.
const CUBE_SCENE: &str = r#"{
  "container": { "size": [0.4, 0.4], "wall_height": 2.0 },
  "shapes": [ { "vertices": [[-0.5,-0.5,-0.5],[0.5,-0.5,-0.5],[-0.5,0.5,-0.5],[0.5,0.5,-0.5],
                             [-0.5,-0.5,0.5],[0.5,-0.5,0.5],[-0.5,0.5,0.5],[0.5,0.5,0.5]],
                "triangles": [[0,2,3],[0,3,1],[4,5,7],[4,7,6],[0,1,5],[0,5,4],
                              [2,6,7],[2,7,3],[0,4,6],[0,6,2],[1,3,7],[1,7,5]] } ],
  "instances": [ { "shape": 0, "particle_id": 3, "material": 0,
                   "transform": { "rotation": [0,0,0,1], "translation": [0,0,0.05], "scale": 0.1 } } ],
  "materials": [ { "coarse": { "procedural": "limestone" }, "mix_r": 0.2 },
                 { "coarse": { "procedural": "fines_soil" } } ],
  "floor_material": 1
}"#;

#[test]
fn render_writes_rgb_per_lighting_16_bit_ids_depth_and_camera() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene.json");
    std::fs::write(&scene, CUBE_SCENE).unwrap();
    let out = dir.path().join("out");
    let o = bin()
        .args([
            "render",
            scene.to_str().unwrap(),
            "--resolution",
            "40",
            "--spp",
            "2",
            "--lighting",
            "sun,overcast",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(png_header(&out.join("rgb_sun.png")), (40, 40, 8, 2));
    assert_eq!(png_header(&out.join("rgb_overcast.png")), (40, 40, 8, 2));
    assert_eq!(png_header(&out.join("instance.png")), (40, 40, 16, 0));
    assert!(std::fs::metadata(out.join("depth.exr")).unwrap().len() > 100);
    assert!(out.join("normal.exr").exists());
    let cam: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("camera.json")).unwrap()).unwrap();
    assert_eq!(cam["width"], 40);
    assert_eq!(cam["world_to_camera"].as_array().unwrap().len(), 4);
    let k = &cam["intrinsics"];
    assert_eq!(
        k[0][2].as_f64().unwrap(),
        19.5,
        "principal point at the centre of a 40 px image"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("render.json")).unwrap()).unwrap();
    assert!(report["views"][0]["rays"].as_u64().unwrap() > 40 * 40 * 2);
    // The files counted and listed are every file in the folder, render.json too.
    let on_disk = std::fs::read_dir(&out).unwrap().count();
    assert_eq!(report["files"].as_array().unwrap().len(), on_disk);
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains(&format!("; {on_disk} files in")), "{said}");

    // Rendered again into the same folder with linear EXRs and denoised copies, then once more
    // without them: the third render's sun image has no EXR or copy left from the second.
    let again = |extra: &[&str]| {
        let o = bin()
            .args(["render", scene.to_str().unwrap(), "--resolution", "40"])
            .args(["--spp", "2", "--lighting", "sun", "--out"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let variants = [
        "rgb_sun.exr",
        "rgb_sun_denoised.png",
        "rgb_sun_denoised.exr",
    ];
    again(&["--exr", "--denoised"]);
    for f in variants {
        assert!(out.join(f).is_file(), "{f}");
    }
    again(&[]);
    for f in variants {
        assert!(
            !out.join(f).exists(),
            "{f} outlived the render it belonged to"
        );
    }
    // Another lighting's image is another picture of the scene: it stays, with a warning that
    // it was not rewritten (here at another size than the passes now beside it).
    assert!(out.join("rgb_overcast.png").is_file());
    let o = bin()
        .args(["render", scene.to_str().unwrap(), "--resolution", "20"])
        .args(["--spp", "1", "--lighting", "sun", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("warning: 1 file(s) of an earlier render") && err.contains("rgb_overcast.png"),
        "{err}"
    );
}

#[test]
fn demo_scene_renders_from_a_ring_of_oblique_views() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("demo.json");
    let o = bin()
        .args(["render", scene.to_str().unwrap(), "--demo", "30"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.path().join("ring");
    let o = bin()
        .args([
            "render",
            scene.to_str().unwrap(),
            "--resolution",
            "24",
            "--spp",
            "1",
            "--lighting",
            "shade",
            "--camera",
            "ring:3",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Named as generate names its ring views: view1 .. view3.
    for k in 1..=3 {
        assert!(out.join(format!("rgb_shade_view{k}.png")).exists());
        assert!(out.join(format!("camera_view{k}.json")).exists());
    }

    // A noise threshold that cannot stop any pixel (its first test after --min-spp 16, the
    // most a pixel takes --spp 4) renders as asked, with a warning saying why.
    let o = bin()
        .args(["render", scene.to_str().unwrap(), "--resolution", "8"])
        .args([
            "--spp",
            "4",
            "--noise-threshold",
            "0.1",
            "--lighting",
            "shade",
        ])
        .arg("--out")
        .arg(dir.path().join("inert"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("warning: --noise-threshold: adaptive sampling has no effect")
            && err.contains("min_spp 16"),
        "{err}"
    );
    // --min-spp alone does nothing, and says so.
    let o = bin()
        .args(["render", scene.to_str().unwrap(), "--resolution", "8"])
        .args(["--spp", "2", "--min-spp", "4", "--lighting", "shade"])
        .arg("--out")
        .arg(dir.path().join("alone"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success() && err.contains("warning: --min-spp 4 does nothing without"),
        "{err}"
    );
}

#[test]
fn bad_inputs_fail_with_one_clear_line() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene.json");
    std::fs::write(&scene, CUBE_SCENE).unwrap();
    let run = |args: &[&str]| {
        let o = bin().arg("render").args(args).output().unwrap();
        assert!(!o.status.success(), "{args:?} should fail");
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let e = run(&[scene.to_str().unwrap(), "--lighting", "sunny"]);
    assert!(e.contains("unknown lighting 'sunny'"), "{e}");
    let e = run(&[scene.to_str().unwrap(), "--camera", "ring:0"]);
    assert!(e.contains("ring:N (1 <= N <= 360), or trajectory"), "{e}");

    let e = run(&[dir.path().join("missing.json").to_str().unwrap()]);
    assert!(e.contains("missing.json"), "{e}");
    let broken = dir.path().join("broken.json");
    std::fs::write(
        &broken,
        CUBE_SCENE.replace("\"scale\": 0.1", "\"scale\": -1"),
    )
    .unwrap();
    let e = run(&[broken.to_str().unwrap(), "--resolution", "8", "--spp", "1"]);
    assert!(
        e.contains("broken.json") && e.contains("instances[0].transform.scale"),
        "{e}"
    );
    let e = run(&[scene.to_str().unwrap(), "--camera", "sideways"]);
    assert!(e.contains("camera 'sideways'"), "{e}");
    // Two stones under one id would paint one mask; a misspelt key would silently be ignored.
    let twice = dir.path().join("twice.json");
    let inst = r#"{ "shape": 0, "particle_id": 3, "material": 0,
                   "transform": { "rotation": [0,0,0,1], "translation": [0,0,0.05], "scale": 0.1 } }"#;
    std::fs::write(
        &twice,
        CUBE_SCENE.replacen(
            inst,
            &format!("{inst}, {}", inst.replace("0.05]", "0.2]")),
            1,
        ),
    )
    .unwrap();
    let e = run(&[twice.to_str().unwrap(), "--resolution", "8", "--spp", "1"]);
    assert!(
        e.contains("instances[1].particle_id = 3") && e.contains("instances[0]"),
        "{e}"
    );
    for (from, to, key) in [
        ("\"floor_material\"", "\"floor_materal\"", "floor_materal"),
        ("\"mix_r\"", "\"mixr\"", "mixr"),
        ("\"scale\": 0.1", "\"scale\": 0.1, \"size\": 1", "size"),
    ] {
        let typo = dir.path().join("typo.json");
        std::fs::write(&typo, CUBE_SCENE.replacen(from, to, 1)).unwrap();
        let e = run(&[typo.to_str().unwrap(), "--resolution", "8", "--spp", "1"]);
        assert!(
            e.contains("typo.json") && e.contains(&format!("unknown field `{key}`")),
            "{e}"
        );
    }
}

#[test]
fn rock_texture_folder_images_appear_on_the_rocks() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene.json");
    std::fs::write(&scene, CUBE_SCENE).unwrap();
    let tex = dir.path().join("rock_textures");
    std::fs::create_dir(&tex).unwrap();
    image::RgbImage::from_pixel(4, 4, image::Rgb([30, 200, 40]))
        .save(tex.join("green.png"))
        .unwrap();
    std::fs::write(tex.join("notes.txt"), "not an image").unwrap();
    let out = dir.path().join("out");
    let o = bin()
        .args([
            "render",
            scene.to_str().unwrap(),
            "--resolution",
            "32",
            "--spp",
            "4",
            "--lighting",
            "overcast",
            "--rock-textures",
        ])
        .arg(&tex)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rgb = image::open(out.join("rgb_overcast.png"))
        .unwrap()
        .into_rgb8();
    let ids = image::open(out.join("instance.png")).unwrap().into_luma16();
    let (mut rock, mut green) = (0, 0);
    for (p, id) in rgb.pixels().zip(ids.pixels()) {
        if id.0[0] == 3 {
            rock += 1;
            green += (p.0[1] > p.0[0] + 40 && p.0[1] > p.0[2] + 40) as u32;
        }
    }
    assert!(
        rock > 20 && green == rock,
        "{green} of {rock} rock pixels green"
    );
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let o = bin()
        .args(["render", scene.to_str().unwrap(), "--rock-textures"])
        .arg(&empty)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("no .png"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}
