//! The report of a small fixture dataset: its Table 2, figures and errors.

mod fixture;

use ballast_report::{read_dataset, table2, write_report};

#[test]
fn table2_counts_scenes_images_and_instances_per_fi() {
    let dir = tempfile::tempdir().unwrap();
    fixture::write_fixture(dir.path());
    let ds = read_dataset(dir.path()).unwrap();
    let t = table2(&ds);
    assert_eq!(t.len(), 2);
    assert_eq!((t[0].fi, t[0].scenes, t[0].images), (7.0, 2, 4));
    // Scene 0: 2 images x 2 instances, scene 1: 2 x 3; path frames not counted.
    assert_eq!(t[0].instances_2d, Some(10));
    assert_eq!(t[0].mean_points_3d, Some(1500.0));
    // The summary's 3D instances (3 x 10 + 3 x 11), not its coarse particles placed.
    assert_eq!(t[0].instances_3d, Some(63));
    assert_eq!(
        (
            t[1].fi,
            t[1].scenes,
            t[1].images,
            t[1].instances_2d,
            t[1].instances_3d
        ),
        (23.0, 1, 2, Some(8), Some(36))
    );
}

#[test]
fn morphology_figures_are_of_the_particles_over_three_eighths_inch() {
    let dir = tempfile::tempdir().unwrap();
    fixture::write_fixture(dir.path());
    let all = read_dataset(dir.path()).unwrap();
    let before: usize = all
        .scenes
        .iter()
        .map(|s| s.morphology["size_mm"].len())
        .sum();
    // One scene gains two small particles (the paper layout labels them), 5 and 9.5 mm.
    let scene = &all.scenes[0].id;
    let f = dir.path().join("scenes").join(scene).join("morphology.csv");
    let mut text = std::fs::read_to_string(&f).unwrap();
    text.push_str("900,1,5.00,0.5,0.5,0.7,small\n901,1,9.52,0.5,0.5,0.7,small\n");
    std::fs::write(&f, text).unwrap();
    let ds = read_dataset(dir.path()).unwrap();
    let after: usize = ds
        .scenes
        .iter()
        .map(|s| s.morphology["size_mm"].len())
        .sum();
    assert_eq!(after, before);
    assert!(ds
        .scenes
        .iter()
        .flat_map(|s| &s.morphology["size_mm"])
        .all(|&mm| mm > 9.525));
}

#[test]
fn report_embeds_every_figure_and_writes_them_beside_the_page() {
    let dir = tempfile::tempdir().unwrap();
    fixture::write_fixture(&dir.path().join("ds"));
    let out = dir.path().join("out/report.html");
    std::fs::create_dir_all(out.parent().unwrap()).unwrap();
    let r = write_report(&dir.path().join("ds"), &out).unwrap();
    let html = std::fs::read_to_string(&out).unwrap();
    // What `report --out` looks for before it writes over a file.
    assert!(html[..4096.min(html.len())].contains(ballast_report::TITLE_TAG));
    // 2 gradations, 4 numeric morphology columns (the text column is skipped), 3 thumbnails.
    assert_eq!(r.figures.len(), 2 + 4 + 3);
    for f in &r.figures {
        let img = image::open(f).unwrap();
        assert!(img.width() > 100, "{}", f.display());
        let rel = format!("report_files/{}", f.file_name().unwrap().to_string_lossy());
        assert!(html.contains(&rel), "{rel} not referenced");
    }
    assert_eq!(
        html.matches("src=\"data:image/png;base64,").count(),
        r.figures.len()
    );
    assert!(html.contains("<td>7</td><td>2</td><td>4</td><td>10</td><td>1500</td><td>63</td>"));
    assert!(!html.contains("\"shape\""));
}

#[test]
fn missing_required_field_names_the_scene_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    fixture::write_fixture(dir.path());
    let sp = dir.path().join("scenes/s001/scene.json");
    std::fs::write(&sp, r#"{"gradation": "fi7"}"#).unwrap();
    let e = read_dataset(dir.path()).unwrap_err().to_string();
    assert!(e.contains("s001/scene.json") && e.contains("\"fi\""), "{e}");
    // A broken COCO file is named once, with the parser's line.
    let coco = dir.path().join("coco/annotations.json");
    std::fs::write(&coco, "{trunc").unwrap();
    let e = read_dataset(dir.path()).unwrap_err().to_string();
    assert!(
        e.matches("annotations.json").count() == 1 && e.contains("line 1"),
        "{e}"
    );
    fixture::write_fixture(dir.path());
    std::fs::write(&sp, r#"{"gradation": "fi7"}"#).unwrap();
    std::fs::remove_file(dir.path().join("dataset.json")).unwrap();
    let e = read_dataset(dir.path()).unwrap_err().to_string();
    assert!(e.contains("dataset.json") && e.contains("required"), "{e}");
}

#[test]
fn malformed_psd_row_names_the_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    fixture::write_fixture(dir.path());
    std::fs::write(
        dir.path().join("scenes/s002/psd.csv"),
        "sieve_mm,target_passing_pct,realised_passing_pct\n1,2,3\n4,x,6\n",
    )
    .unwrap();
    let e = read_dataset(dir.path()).unwrap_err().to_string();
    assert!(
        e.contains("psd.csv") && e.contains("line 3") && e.contains("target_passing_pct"),
        "{e}"
    );
}

/// A cut or edited morphology.csv dropped the figures of its broken columns (10 or 13 of 14)
/// and the report passed for whole.
#[test]
fn a_cut_or_edited_morphology_table_names_the_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    fixture::write_fixture(dir.path());
    let f = dir.path().join("scenes/s002/morphology.csv");
    let text = std::fs::read_to_string(&f).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    // The line is the file's: counted past a blank line and a small particle's row (which
    // the figures leave out).
    let edited = format!(
        "{}\n{}\n\n900,1,5.00,0.5,0.5,0.7,small\n{}\n",
        lines[0],
        lines[1],
        lines[2].replacen(",0.", ",abc", 1)
    );
    std::fs::write(&f, edited).unwrap();
    let e = read_dataset(dir.path()).unwrap_err().to_string();
    assert!(
        e.contains("morphology.csv") && e.contains("line 5") && e.contains("flatness"),
        "{e}"
    );
    // A generator column is numbers even when every value of it is broken.
    let header = lines[0]
        .replace("flatness", "sphericity_x")
        .replace("sphericity,", "fer,");
    let broken: String = std::iter::once(header)
        .chain(lines[1..].iter().map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f[5] = "nan?";
            f.join(",")
        }))
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&f, broken).unwrap();
    let e = read_dataset(dir.path()).unwrap_err().to_string();
    assert!(e.contains("line 2") && e.contains("\"fer\""), "{e}");
    // Cut in the middle of a row, and cut inside the header.
    std::fs::write(&f, &text[..lines[0].len() + lines[1].len() + 8]).unwrap();
    let e = read_dataset(dir.path()).unwrap_err().to_string();
    assert!(e.contains("line 3") && e.contains("fields"), "{e}");
    std::fs::write(&f, &text[..5]).unwrap();
    let e = read_dataset(dir.path()).unwrap_err().to_string();
    assert!(e.contains("particle_id"), "{e}");
}

#[test]
fn denoised_copies_are_shown_beside_their_raw_images_at_full_scale_not_counted_as_images() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    fixture::write_fixture(&root);
    // Copies for s000's images (its thumbnail, rgb_overcast.png, first in name order) and a
    // path frame's copy, which names the frame last; none for the other scenes.
    let s0 = root.join("scenes/s000");
    for (raw, dn) in [
        ("rgb_overcast.png", "rgb_overcast_denoised.png"),
        ("rgb_sun.png", "rgb_sun_denoised.png"),
        ("rgb_sun.png", "rgb_sun_denoised_frame000.png"),
    ] {
        let mut img = image::open(s0.join(raw)).unwrap().to_rgb8();
        img.pixels_mut().for_each(|p| p.0[2] = 255 - p.0[2]);
        img.save(s0.join(dn)).unwrap();
    }
    // Without a COCO file or summary.images, the images are counted from the files.
    std::fs::remove_file(root.join("coco/annotations.json")).unwrap();
    let sp = s0.join("scene.json");
    let mut doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&sp).unwrap()).unwrap();
    doc["summary"].as_object_mut().unwrap().remove("images");
    std::fs::write(&sp, doc.to_string()).unwrap();
    let ds = read_dataset(&root).unwrap();
    assert_eq!(
        ds.scenes[0].images, 2,
        "the copies are no images of their own"
    );
    assert_eq!(
        ds.scenes[0].rgb.as_deref(),
        Some(s0.join("rgb_overcast.png").as_path())
    );
    assert_eq!(
        ds.scenes[0].rgb_denoised.as_deref(),
        Some(s0.join("rgb_overcast_denoised.png").as_path())
    );
    assert!(ds.scenes[1].rgb_denoised.is_none());

    let out = dir.path().join("report.html");
    let r = write_report(&root, &out).unwrap();
    let html = std::fs::read_to_string(&out).unwrap();
    assert_eq!(r.figures.len(), 2 + 4 + 3 + 1);
    assert!(html.contains("<h2>Denoised copies</h2>"));
    assert!(html.contains("s000 &middot; rgb_overcast.png: raw | denoised"));
    // The pair is the two images' own pixels, unscaled: the fixture's 160 x 120 images are
    // smaller than the crop, so each side is the whole image.
    let pair = image::open(r.figures.last().unwrap()).unwrap().to_rgb8();
    let raw = image::open(s0.join("rgb_overcast.png")).unwrap().to_rgb8();
    let dn = image::open(s0.join("rgb_overcast_denoised.png"))
        .unwrap()
        .to_rgb8();
    let (w, h) = raw.dimensions();
    assert_eq!(pair.height(), h);
    let gap = pair.width() - 2 * w;
    assert!((1..=16).contains(&gap), "gap {gap}");
    for (x, y) in [(0, 0), (w - 1, h - 1), (w / 2, h / 3)] {
        assert_eq!(pair.get_pixel(x, y), raw.get_pixel(x, y));
        assert_eq!(pair.get_pixel(w + gap + x, y), dn.get_pixel(x, y));
    }
}
