//! Hostile input from a bad-input hunt over every subcommand: each case ends in one line
//! naming the file, field or value, exit status 1 and no panic, or (a preset, a closed pipe)
//! is no error at all.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};

use common::{bin, generate, ok, tiny_config};

/// Runs `cmd`, which must fail with one line on stderr holding every one of `what`.
fn fails(cmd: &mut Command, what: &[&str]) {
    let o = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(1), "{cmd:?}: {err}");
    assert!(!err.contains("panicked"), "{cmd:?}: {err}");
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "{cmd:?}: not one line: {err}"
    );
    for w in what {
        assert!(err.contains(w), "{cmd:?}: no '{w}' in: {err}");
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn a_closed_pipe_is_no_error_and_a_full_disk_on_stdout_is_one_line() {
    // `| head`: the reader is gone before the command writes.
    let mut child = bin()
        .args(["gradation", "show", "fi7"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success() && err.is_empty(),
        "{:?}: {err}",
        o.status
    );
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    fails(
        bin().args(["gradation", "show", "fi7"]).stdout(full),
        &["writing to stdout", "No space left"],
    );
}

#[test]
fn a_preset_without_fines_makes_a_pile() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("pile");
    let o = bin()
        .args(["pile", "--gradation", "arema24", "--layout", "sparse"])
        .args(["--count", "10", "--no-meshes", "--out", s(&out)])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("scene.json").is_file());
}

#[test]
fn sizes_and_counts_without_a_bound_are_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    for (body, key, value) in [
        (
            "[annotate]\noblique_resolution = 4000000000\n",
            "annotate.oblique_resolution",
            "4000000000",
        ),
        (
            "[annotate]\nheightmap_resolution = 0\n",
            "annotate.heightmap_resolution",
            "0",
        ),
        (
            "[annotate]\noblique_views = 100000\n",
            "annotate.oblique_views",
            "100000",
        ),
        (
            "[pile]\nlayout = \"dense\"\ndepth_layers = 1e9\n",
            "pile.depth_layers",
            "1000000000",
        ),
        ("[render]\nspp = 4294967295\n", "render.spp", "4294967295"),
        // A kilometre floor asked the fines grid for a terabyte and aborted.
        (
            "[pile]\ncontainer_m = [1000, 1000]\n",
            "pile.container_m",
            "[1000, 1000]",
        ),
        ("[pile]\nfriction = nan\n", "pile.friction", "NaN"),
        ("[pile]\nrestitution = inf\n", "pile.restitution", "inf"),
        // Found only at the first scene, these left the folder pinned to them.
        ("[pile]\nshakes = 100\n", "pile.shakes", "at most 79"),
        (
            "gradations = [\"nocoarse.toml\"]\n",
            "gradations[0]",
            "coarse",
        ),
    ] {
        std::fs::write(
            dir.path().join("nocoarse.toml"),
            "name = \"nocoarse\"\nsieves_mm = [9.5, 4.75, 0.075]\npassing = [100, 50, 10]\n",
        )
        .unwrap();
        let cfg = dir.path().join("c.toml");
        std::fs::write(&cfg, body).unwrap();
        fails(
            bin().args([
                "generate",
                "--config",
                s(&cfg),
                "--out",
                s(&dir.path().join("ds")),
            ]),
            &[key, value],
        );
        assert!(
            !dir.path().join("ds").exists(),
            "{key}: the output folder was made (and pinned to the bad config)"
        );
    }
    fails(
        bin().args([
            "generate",
            "--threads",
            "100000",
            "--out",
            s(&dir.path().join("ds")),
        ]),
        &["threads 100000", "at most"],
    );
    fails(
        bin().args([
            "generate",
            "--threads",
            "0",
            "--out",
            s(&dir.path().join("ds")),
        ]),
        &["threads 0", "at least one"],
    );
    assert!(!dir.path().join("ds/scenes").exists());
    let scene = dir.path().join("demo.json");
    fails(
        bin().args(["render", "--demo", "4000000000", s(&scene)]),
        &["--demo", "4000000000"],
    );
    fails(
        bin().args([
            "pile",
            "--layout",
            "sparse",
            "--count",
            "4000000000",
            "--out",
            s(&dir.path().join("p")),
        ]),
        &["--count", "4000000000"],
    );
    fails(
        bin().args(["pile", "--threads", "0", "--out", s(&dir.path().join("p"))]),
        &["--threads", "threads 0", "at least one"],
    );
    assert!(!dir.path().join("p").exists(), "pile --threads 0 wrote");
    fails(
        bin().args([
            "shapes",
            "build",
            "--count",
            "4000000000",
            "--out",
            s(&dir.path().join("l")),
        ]),
        &["--count", "4000000000"],
    );
    ok(&bin()
        .args(["render", "--demo", "3", s(&scene)])
        .output()
        .unwrap());
    let out = dir.path().join("r");
    let render = |extra: &[&str]| {
        let mut c = bin();
        c.args([
            "render",
            s(&scene),
            "--out",
            s(&out),
            "--resolution",
            "16",
            "--spp",
            "1",
        ])
        .args(extra);
        c
    };
    fails(
        &mut render(&["--camera", "ring:4000000000"]),
        &["ring:4000000000"],
    );
    fails(
        bin().args(["render", s(&scene), "--out", s(&out), "--spp", "4000000000"]),
        &["--spp", "4000000000"],
    );
    fails(
        &mut render(&["--exposure-ev", "nan"]),
        &["--exposure-ev", "NaN"],
    );
    fails(
        &mut render(&["--lighting", "sun,"]),
        &["'sun,'", "empty name"],
    );
    assert!(!out.exists(), "a refused render wrote files");
    // A render scene's numbers overflow f32 bounds long before they are infinite.
    let mut doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&scene).unwrap()).unwrap();
    doc["instances"][0]["transform"]["scale"] = serde_json::json!(1e30);
    std::fs::write(&scene, doc.to_string()).unwrap();
    fails(
        &mut render(&[]),
        &["demo.json", "instances[0].transform.scale"],
    );
}

#[test]
fn a_generated_scene_with_a_broken_scene_json_is_named_as_such() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = tiny_config(dir.path(), "");
    let ds = dir.path().join("ds");
    ok(&generate(
        &cfg,
        &ds,
        &["--fi", "7", "--resolution", "32", "--spp", "1"],
    ));
    let scene = ds.join("scenes/s00000-fi7");
    let json = scene.join("scene.json");
    let good = std::fs::read_to_string(&json).unwrap();
    let render = || {
        let mut c = bin();
        c.args(["render", s(&scene), "--out", s(&dir.path().join("r"))])
            .args(["--resolution", "16", "--spp", "1"]);
        c
    };
    let mut doc: serde_json::Value = serde_json::from_str(&good).unwrap();
    doc["recipe"]["appearance"]["fines_images"] = serde_json::json!([]);
    std::fs::write(&json, doc.to_string()).unwrap();
    fails(&mut render(), &["scene.json", "fines_images"]);
    std::fs::write(&json, &good[..good.len() / 2]).unwrap();
    fails(&mut render(), &["scene.json", "EOF"]);
}

#[test]
fn coco_and_eval_inputs_name_the_file_and_item_at_fault() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, v: serde_json::Value| {
        let p = dir.path().join(name);
        std::fs::write(&p, v.to_string()).unwrap();
        p
    };
    let image =
        |w: u64| serde_json::json!({"id": 1, "file_name": "a.png", "width": w, "height": w});
    let ann = |cat: u64| {
        serde_json::json!({"id": 1, "image_id": 1, "category_id": cat, "bbox": [0, 0, 2, 2],
            "area": 4.0, "iscrowd": 0, "segmentation": [[0.0, 0.0, 2.0, 0.0, 2.0, 2.0]]})
    };
    let cats = serde_json::json!([{"id": 1, "name": "ballast"}]);
    let good = write(
        "good.json",
        serde_json::json!({"images": [image(8)], "annotations": [ann(1)], "categories": cats}),
    );
    let huge = write(
        "huge.json",
        serde_json::json!({"images": [image(1_000_000)], "annotations": [ann(1)], "categories": cats}),
    );
    let badcat = write(
        "badcat.json",
        serde_json::json!({"images": [image(8)], "annotations": [ann(7)], "categories": cats}),
    );
    let yolo = dir.path().join("yolo");
    fails(
        bin().args(["coco", "to-yolo", s(&huge), "--out", s(&yolo)]),
        &["huge.json", "1000000 x 1000000"],
    );
    let merged = dir.path().join("m.json");
    fails(
        bin().args(["coco", "merge", s(&good), s(&badcat), "--out", s(&merged)]),
        &["badcat.json", "unknown category_id 7"],
    );
    assert!(!merged.exists());
    fails(
        bin().args([
            "coco",
            "split",
            s(&badcat),
            "--out",
            s(&dir.path().join("split")),
        ]),
        &["badcat.json", "unknown category_id 7"],
    );
    let not_gt = write("manifest.json", serde_json::json!({"scenes": []}));
    let dets = write("dets.json", serde_json::json!([]));
    fails(
        bin().args(["eval", "--gt", s(&not_gt), "--dt", s(&dets)]),
        &["manifest.json", "not a COCO ground-truth file"],
    );
    let dt = write("dt.json", serde_json::json!({"a": 1}));
    fails(
        bin().args(["eval", "--gt", s(&good), "--dt", s(&dt)]),
        &["dt.json", "annotations"],
    );
}

#[test]
fn broken_meshes_and_missing_files_are_one_line_with_the_reason_once() {
    let dir = tempfile::tempdir().unwrap();
    let ply = dir.path().join("cut.ply");
    std::fs::write(
        &ply,
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty flo",
    )
    .unwrap();
    fails(
        bin().args(["morph", s(&ply)]),
        &["cut.ply", "Line 4", "property flo"],
    );
    let o = bin()
        .args(["morph", "/nonexistent/rock.obj"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(err.matches("No such file").count(), 1, "{err}");
}

#[test]
fn a_negative_threshold_and_a_half_given_scheduler_shard_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    // A negative number is a value to check, not an unknown flag.
    fails(
        bin().args(["generate", "--noise-threshold", "-1", "--out", s(&out)]),
        &[
            "option noise_threshold",
            "render.noise_threshold",
            "-1",
            "positive",
        ],
    );
    fails(
        bin()
            .args(["generate", "--out", s(&out)])
            .env("JOB_COMPLETION_INDEX", "0"),
        &["JOB_COMPLETION_INDEX=0", "--shards N"],
    );
    fails(
        bin()
            .args(["generate", "--out", s(&out)])
            .env("SLURM_ARRAY_TASK_ID", "x"),
        &["SLURM_ARRAY_TASK_ID=x", "not a whole number"],
    );
    assert!(!out.exists());
}

/// An output named like an input of another kind, or like any file that is not one of its
/// own kind, is refused and left as it is: these each replaced hand-made or generated work,
/// exit 0.
#[test]
fn an_output_that_would_overwrite_an_input_or_a_foreign_file_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let coco =
        serde_json::json!({"images": [{"id": 1, "file_name": "a.png", "width": 8, "height": 8}],
        "annotations": [], "categories": [{"id": 1, "name": "ballast"}]})
        .to_string();
    std::fs::write(d.join("a.json"), &coco).unwrap();
    std::fs::write(d.join("dataset.json"), "{\"format\": \"x\"}").unwrap();
    let maps = d.join("maps");
    std::fs::create_dir_all(&maps).unwrap();
    image::GrayImage::from_pixel(8, 8, image::Luma([1]))
        .save(maps.join("a.png"))
        .unwrap();
    let via = d.join("via.json");
    std::fs::write(&via, "{\"_via_img_metadata\": {}}").unwrap();
    let before = |p: &Path| std::fs::read(p).unwrap();
    let (a, map, ds) = (d.join("a.json"), maps.join("a.png"), d.join("dataset.json"));
    // Merge reads every input before it writes, whole: into one of them is no loss.
    ok(&bin()
        .args(["coco", "merge", s(&a), s(&a), "--out", s(&a)])
        .output()
        .unwrap());
    let merged: serde_json::Value = serde_json::from_slice(&before(&a)).unwrap();
    assert_eq!(merged["images"].as_array().unwrap().len(), 2);
    let (a0, map0, ds0, via0) = (before(&a), before(&map), before(&ds), before(&via));

    fails(
        bin().args([
            "coco",
            "from-via",
            s(&via),
            "--images",
            s(d),
            "--out",
            s(&via),
        ]),
        &["--out", "via.json", "is the input"],
    );
    fails(
        bin().args(["coco", "from-masks", s(&maps), "--out", s(&map)]),
        &["--out", "a.png", "not a COCO file"],
    );
    std::fs::copy(&a, d.join("train.json")).unwrap();
    fails(
        bin().args(["coco", "split", s(&d.join("train.json")), "--out", s(d)]),
        &["--out", "train.json", "is the input"],
    );
    fails(
        bin().args(["report", s(d), "--out", s(&ds)]),
        &["--out", "dataset.json", ".html"],
    );
    let page = d.join("notes.html");
    std::fs::write(&page, "<html>my notes</html>").unwrap();
    fails(
        bin().args(["report", s(d), "--out", s(&page)]),
        &["notes.html", "not a ballast-synth report"],
    );
    assert_eq!(before(&page), b"<html>my notes</html>");
    fails(
        bin().args(["report", s(&a)]),
        &["a.json", "not a dataset folder"],
    );
    fails(
        bin().args(["generate", "--out", s(&a)]),
        &["a.json", "a file, not a folder"],
    );
    assert_eq!(
        (before(&a), before(&map), before(&ds), before(&via)),
        (a0, map0, ds0, via0)
    );
}
