//! The procedural library's acceptance statistics (issue 2), determinism, and the library
//! folder round trip, including imported scans.

use std::path::PathBuf;

use ballast_core::Unit;
use ballast_mesh::validate;
use ballast_shapes::hull::convex_hull;
use ballast_shapes::library::{hull_excess, Spread};
use ballast_shapes::{procedural, Library, DEFAULT_COUNT};

fn scans() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/scans")
}

#[test]
fn built_library_of_120_meets_the_morphology_targets() {
    let lib = Library::builtin();
    assert_eq!(lib.len(), DEFAULT_COUNT);
    let st = lib.stats();
    let Spread { median, .. } = st.sphericity;
    assert!(
        (0.65..=0.85).contains(&median),
        "median sphericity {median}"
    );
    assert!(
        st.fer.min <= 1.3 && st.fer.max >= 3.0,
        "FER spread {:?}",
        st.fer
    );
    assert!(
        (1.5..=2.5).contains(&st.fer.median),
        "median FER {}",
        st.fer.median
    );
    assert!(
        (0.90..=0.99).contains(&st.convexity.median),
        "median convexity {:?}",
        st.convexity
    );
    for s in &lib.shapes {
        assert!(
            s.morphology.angularity > 1.0,
            "{}: AI {}",
            s.name,
            s.morphology.angularity
        );
    }
}

#[test]
fn every_library_mesh_is_closed_outward_and_normalised() {
    for s in &Library::builtin().shapes {
        let (_, report) = validate::repair(&s.mesh).unwrap_or_else(|p| panic!("{}: {p}", s.name));
        assert_eq!(report.flipped_faces, 0, "{} winding", s.name);
        assert_eq!(s.mesh.boundary_edge_count(), 0);
        let n = s.mesh.triangles.len();
        assert!((2000..=10_000).contains(&n), "{}: {n} triangles", s.name);
        assert!((s.morphology.d_eq - 1.0).abs() < 1e-9, "{} d_eq", s.name);
        let c = s.mesh.centroid();
        assert!(
            c.iter().all(|x| x.abs() < 1e-9),
            "{} centroid {c:?}",
            s.name
        );
    }
}

#[test]
fn collision_hulls_are_convex_small_and_contain_the_render_mesh() {
    for s in &Library::builtin().shapes {
        let h = &s.hull;
        assert!(
            h.triangles.len() <= 100,
            "{}: {} hull faces",
            s.name,
            h.triangles.len()
        );
        validate::repair(h).unwrap_or_else(|p| panic!("{} hull: {p}", s.name));
        // Convex: its own hull has the same volume.
        let again = convex_hull(&h.vertices).unwrap();
        assert!((again.signed_volume() - h.signed_volume()).abs() < 1e-9 * h.signed_volume());
        let render_hull = convex_hull(&s.mesh.vertices).unwrap().signed_volume();
        let ratio = h.signed_volume() / render_hull;
        assert!(
            (0.97..=1.0 + 1e-9).contains(&ratio),
            "{}: hull volume ratio {ratio}",
            s.name
        );
        let excess = hull_excess(s);
        assert!(
            excess <= 0.005,
            "{}: render vertex {excess} d_eq outside hull",
            s.name
        );
    }
}

#[test]
fn procedural_shapes_are_identical_whatever_the_order_or_thread() {
    let a = Library::procedural(4, 99).unwrap();
    for i in (0..4).rev() {
        let s = procedural::rock(99, i).unwrap();
        assert_eq!(s.mesh, a.shapes[i as usize].mesh);
        assert_eq!(s.hull, a.shapes[i as usize].hull);
        assert_eq!(s.morphology, a.shapes[i as usize].morphology);
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let b = pool.install(|| Library::procedural(4, 99).unwrap());
    assert!(a
        .shapes
        .iter()
        .zip(&b.shapes)
        .all(|(x, y)| x.mesh == y.mesh));
    let c = Library::procedural(1, 100).unwrap();
    assert_ne!(
        c.shapes[0].mesh, a.shapes[0].mesh,
        "another seed, another rock"
    );
}

#[test]
fn saved_library_loads_back_identical() {
    let lib = Library::procedural(3, 5).unwrap();
    let dir = tempfile::tempdir().unwrap();
    lib.save(dir.path()).unwrap();
    for f in [
        "library.json",
        "fer.png",
        "sphericity.png",
        "angularity.png",
        "meshes/rock_0001.ply",
        "hulls/rock_0002.ply",
    ] {
        assert!(dir.path().join(f).is_file(), "{f} missing");
    }
    let back = Library::load(dir.path()).unwrap();
    assert_eq!(back.len(), 3);
    for (x, y) in lib.shapes.iter().zip(&back.shapes) {
        assert_eq!(x.name, y.name);
        assert_eq!(x.mesh, y.mesh);
        assert_eq!(x.hull, y.hull);
        assert_eq!(x.morphology, y.morphology);
    }
}

#[test]
fn loading_refuses_a_library_whose_meshes_do_not_match_its_json() {
    let lib = Library::procedural(2, 5).unwrap();
    let dir = tempfile::tempdir().unwrap();
    lib.save(dir.path()).unwrap();
    // Swap two meshes: the stored volumes no longer match (both are d_eq = 1, so scale one).
    let mut m = lib.shapes[0].mesh.clone();
    m.scale(1.1);
    ballast_mesh::write(&dir.path().join("meshes/rock_0000.ply"), &m, None).unwrap();
    let err = Library::load(dir.path()).unwrap_err().to_string();
    assert!(err.contains("rock_0000") && err.contains("volume"), "{err}");
    std::fs::write(dir.path().join("meshes/rock_0001.ply"), b"").unwrap();
    std::fs::write(
        dir.path().join("meshes/rock_0000.ply"),
        ballast_mesh::ply::to_bytes(&lib.shapes[0].mesh, None).unwrap(),
    )
    .unwrap();
    let err = Library::load(dir.path()).unwrap_err().to_string();
    assert!(
        err.contains("rock_0001.ply") && err.contains("empty"),
        "{err}"
    );
}

#[test]
fn loading_refuses_mesh_paths_outside_the_library_folder() {
    let lib = Library::procedural(1, 5).unwrap();
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("lib");
    lib.save(&dir).unwrap();
    // A real, valid mesh one folder up: reading it would succeed, so only the path rule stops it.
    std::fs::copy(
        dir.join("meshes/rock_0000.ply"),
        root.path().join("outside.ply"),
    )
    .unwrap();
    let json = std::fs::read_to_string(dir.join("library.json")).unwrap();
    let abs = root.path().join("outside.ply").display().to_string();
    for (field, folder, bad) in [
        ("mesh", "meshes", "../outside.ply"),
        ("hull", "hulls", "hulls/../../outside.ply"),
        ("mesh", "meshes", abs.as_str()),
        ("mesh", "meshes", ""),
    ] {
        let good = format!("{folder}/rock_0000.ply");
        assert!(json.contains(&good));
        std::fs::write(dir.join("library.json"), json.replace(&good, bad)).unwrap();
        let err = Library::load(&dir).unwrap_err().to_string();
        assert!(
            err.contains("library.json") && err.contains(&format!("{field} path '{bad}'")),
            "{bad}: {err}"
        );
    }
    std::fs::write(dir.join("library.json"), &json).unwrap();
    assert_eq!(Library::load(&dir).unwrap().len(), 1);
}

#[test]
fn imported_scans_are_normalised_with_hull_and_morphology() {
    let files = vec![
        scans().join("Ballast_1.obj"),
        scans().join("Ballast_41.obj"),
    ];
    let (lib, sources) = Library::import(&files, Unit::Mm).unwrap();
    assert_eq!(lib.shapes[0].name, "Ballast_1");
    // README: 26597.9 mm^3 -> d_eq = 2 (3 V / 4 pi)^(1/3) = 37.03 mm.
    let d_eq = 2.0 * (3.0 * 26597.9e-9 / (4.0 * std::f64::consts::PI)).cbrt();
    assert!(
        (sources[0].d_eq_m - d_eq).abs() < 1e-3 * d_eq,
        "{}",
        sources[0].d_eq_m
    );
    for s in &lib.shapes {
        assert!((s.morphology.d_eq - 1.0).abs() < 1e-9);
        assert!(
            (s.morphology.sphericity - 0.833).abs() < 0.01,
            "{}",
            s.morphology.sphericity
        );
        assert!(s.hull.triangles.len() <= 100);
        assert!(s.morphology.angularity > 1.0);
    }
    let dir = tempfile::tempdir().unwrap();
    ballast_shapes::library::save_with_sources(&lib, &sources, dir.path()).unwrap();
    let (back, src) = ballast_shapes::library::load(dir.path()).unwrap();
    assert_eq!(back.len(), 2);
    assert_eq!(src[1].as_ref().unwrap().unit, Unit::Mm);
}

#[test]
fn parry_accepts_every_collision_hull_as_a_convex_mesh() {
    use parry3d::math::Vector3;
    for s in &Library::builtin().shapes {
        let pts: Vec<Vector3> = s
            .hull
            .vertices
            .iter()
            .map(|p| Vector3::new(p[0] as f32, p[1] as f32, p[2] as f32))
            .collect();
        assert!(
            parry3d::shape::SharedShape::convex_mesh(pts, &s.hull.triangles).is_some(),
            "{}: parry refused the hull",
            s.name
        );
    }
}
