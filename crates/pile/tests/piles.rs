//! Acceptance properties of the pile and fines stages on real settled piles: fi7, fi23 and fi39
//! in both layouts. Each pile is built once and shared by every test that looks at it.

use ballast_core::SeedKey;
use ballast_grading::presets::preset;
use ballast_grading::{Gradation, SIEVES};
use ballast_pile::fines::{base_grid, displacement_grid, void_volume};
use ballast_pile::{
    build_pile, build_scene, max_penetration, CoarseInput, Columns, FinesTarget, Grains, Layout,
    PileConfig, PileError, Scene, SceneSpec,
};
use ballast_shapes::Library;
use std::sync::{LazyLock, OnceLock};

static LIB: LazyLock<Library> = LazyLock::new(Library::builtin);

const GRADATIONS: [&str; 3] = ["fi7", "fi23", "fi39"];
const LAYOUTS: [Layout; 2] = [Layout::Paper, Layout::Dense];

/// One shared pile per (gradation, layout), built on first use.
fn scene(g: &str, layout: Layout) -> &'static Scene {
    static CELLS: [[OnceLock<Scene>; 2]; 3] = [
        [OnceLock::new(), OnceLock::new()],
        [OnceLock::new(), OnceLock::new()],
        [OnceLock::new(), OnceLock::new()],
    ];
    let gi = GRADATIONS
        .iter()
        .position(|&x| x == g)
        .expect("known gradation");
    let li = LAYOUTS
        .iter()
        .position(|&x| x == layout)
        .expect("known layout");
    CELLS[gi][li].get_or_init(|| {
        let spec = SceneSpec::new(preset(g).expect("preset"), layout, 1);
        build_scene(&LIB, &spec).unwrap_or_else(|e| panic!("{g} {layout:?}: {e}"))
    })
}

fn all() -> impl Iterator<Item = (&'static str, Layout)> {
    GRADATIONS
        .iter()
        .flat_map(|&g| LAYOUTS.iter().map(move |&l| (g, l)))
}

#[test]
fn no_particle_leaves_the_container() {
    for (g, l) in all() {
        let s = scene(g, l);
        let c = s.pile.container;
        let tol = 0.001;
        for p in s.pile.particles.iter().chain(&s.pile.small) {
            for v in p.world_mesh(&LIB).vertices {
                assert!(
                    v[0].abs() <= c.width / 2.0 + tol
                        && v[1].abs() <= c.depth / 2.0 + tol
                        && v[2] >= -tol
                        && v[2] <= c.wall_height,
                    "{g} {l:?}: particle {} has a vertex at {v:?}, outside the container",
                    p.id
                );
            }
        }
    }
}

#[test]
fn coarse_render_meshes_interpenetrate_by_at_most_one_millimetre() {
    for (g, l) in all() {
        let s = scene(g, l);
        let pen = max_penetration(&LIB, &s.pile.particles).expect("library meshes are closed");
        assert!(
            pen.pairs_checked > 0,
            "{g} {l:?}: no touching pairs at all?"
        );
        assert!(
            pen.depth <= 0.001,
            "{g} {l:?}: particles {:?} interpenetrate by {:.2} mm",
            pen.pair,
            pen.depth * 1e3
        );
    }
}

#[test]
fn every_particle_comes_to_rest_before_the_step_cap() {
    for (g, l) in all() {
        let s = scene(g, l);
        let cap = PileConfig::for_layout(l).max_steps;
        for (what, st) in [
            ("coarse", s.pile.coarse_settle),
            ("small", s.pile.small_settle),
        ] {
            assert!(st.at_rest, "{g} {l:?}: {what} particles not at rest");
            assert!(
                st.steps < cap + 100,
                "{g} {l:?}: {what} used {} steps",
                st.steps
            );
            // The relaxation only separates overlaps: nothing travels.
            assert!(
                st.relax_max_shift < 0.1 * s.target_coarse_median,
                "{g} {l:?}: {what} relaxation moved a particle {:.2} mm",
                st.relax_max_shift * 1e3
            );
        }
    }
}

#[test]
fn realised_psd_matches_target_within_two_points_at_every_sieve() {
    for (g, l) in all() {
        let s = scene(g, l);
        for sv in SIEVES {
            let (t, r) = (s.target.passing(sv.size), s.realised.passing(sv.size));
            assert!(
                (t - r).abs() <= 2.0,
                "{g} {l:?}: at {} mm the target passes {t:.2}% and the pile {r:.2}%",
                sv.size * 1e3
            );
        }
    }
}

#[test]
fn fines_volume_balance_holds_within_one_percent_on_an_independent_grid() {
    for (g, l) in all() {
        let s = scene(g, l);
        let f = &s.pile.fines;
        let c = s.pile.container;
        // Re-integrate the void on a grid twice as fine, from the world meshes.
        let meshes: Vec<_> = s
            .pile
            .particles
            .iter()
            .chain(&s.pile.small)
            .map(|p| p.world_mesh(&LIB))
            .collect();
        let cols = Columns::over_floor(c.width, c.depth, f.cell / 2.0, &meshes);
        let disp = displacement_grid(&cols, &f.displacement);
        let base = base_grid(&cols, f.terrain.as_ref());
        let void = void_volume(&cols, &disp, &base, f.height);
        let realised = (1.0 - f.porosity) * void + f.small_volume + f.grain_volume;
        let target = s.fines_target.mass / s.pile.density;
        assert!(target > 0.0);
        let err = realised / target - 1.0;
        assert!(
            err.abs() <= 0.01,
            "{g} {l:?}: fines solids {realised:.6} m^3 against {target:.6} m^3 required ({:+.2}%)",
            100.0 * err
        );
    }
}

#[test]
fn dense_pile_is_two_median_sizes_deep_and_covers_the_floor_at_fi7() {
    for g in GRADATIONS {
        let s = scene(g, Layout::Dense);
        let depth = s.pile.mean_top_height / s.target_coarse_median;
        assert!(
            depth >= 2.0,
            "{g}: mean top height {:.1} mm is {depth:.2} median sizes",
            s.pile.mean_top_height * 1e3
        );
    }
    let s = scene("fi7", Layout::Dense);
    assert!(
        s.pile.coverage >= 0.85,
        "fi7 dense: coarse particles cover {:.1}% of the floor",
        100.0 * s.pile.coverage
    );
}

#[test]
fn fines_height_rises_with_fouling_index() {
    for l in LAYOUTS {
        let h: Vec<f64> = GRADATIONS
            .iter()
            .map(|g| scene(g, l).pile.fines.height)
            .collect();
        assert!(h[0] < h[1] && h[1] < h[2], "{l:?}: fines heights {h:?} m");
        let b7 = scene("fi7", l).pile.fines.buried_fraction;
        let b39 = scene("fi39", l).pile.fines.buried_fraction;
        assert!(
            b39 > b7,
            "{l:?}: fi39 buries {b39:.3} of the coarse volume, fi7 {b7:.3}"
        );
    }
}

#[test]
fn small_particles_and_grains_are_in_the_configured_ranges() {
    for (g, l) in all() {
        let s = scene(g, l);
        let fc = SceneSpec::new(preset(g).unwrap(), l, 1).config.fines;
        assert!(
            (fc.small_count.0..=fc.small_count.1).contains(&s.pile.small.len()),
            "{g} {l:?}: {} small particles",
            s.pile.small.len()
        );
        for p in &s.pile.small {
            assert!(p.size >= fc.small_size.0 && p.size <= fc.small_size.1);
            // The paper layout counts every stone in the PSD at its equivalent diameter.
            if fc.small_size_is_deq {
                assert_eq!(p.size, p.scale, "{g} {l:?}: small particle {}", p.id);
            }
        }
        assert!(!s.pile.grains.is_empty(), "{g} {l:?}: no grains");
        for gr in &s.pile.grains.items {
            let d = gr.size();
            assert!(d >= fc.grain_size.0 - 1e-6 && d <= fc.grain_size.1 + 1e-6);
            let p = gr.position();
            let surf = s.pile.fines.surface_at(p[0] as f64, p[1] as f64);
            assert!((p[2] as f64 - surf).abs() < 1e-5, "grain off the surface");
        }
    }
}

#[test]
fn grains_file_round_trips_with_the_documented_layout() {
    let s = scene("fi23", Layout::Paper);
    let mut buf = Vec::new();
    s.pile.grains.write(&mut buf).unwrap();
    assert_eq!(&buf[0..4], b"BGRN");
    assert_eq!(u32::from_le_bytes(buf[4..8].try_into().unwrap()), 1);
    let n = u64::from_le_bytes(buf[8..16].try_into().unwrap()) as usize;
    assert_eq!(n, s.pile.grains.len());
    assert_eq!(buf.len(), 16 + 24 * n);
    // First record, field by field.
    let g = s.pile.grains.items[0];
    let x = f32::from_le_bytes(buf[16..20].try_into().unwrap());
    assert_eq!(x, g.position()[0]);
    let size = u16::from_le_bytes(buf[36..38].try_into().unwrap());
    assert_eq!(size, g.size_um);
    let back = Grains::read(&buf[..]).unwrap();
    assert_eq!(back, s.pile.grains);
    assert!(Grains::read(&b"NOPE0000000000000000"[..]).is_err());
}

#[test]
fn glb_is_a_gltf_binary_with_one_node_per_particle() {
    let s = scene("fi7", Layout::Paper);
    let mut buf = Vec::new();
    ballast_pile::gltf::write_glb(&s.pile, &LIB, &mut buf).unwrap();
    assert_eq!(&buf[0..4], b"glTF");
    assert_eq!(u32::from_le_bytes(buf[4..8].try_into().unwrap()), 2);
    assert_eq!(
        u32::from_le_bytes(buf[8..12].try_into().unwrap()) as usize,
        buf.len()
    );
    let jlen = u32::from_le_bytes(buf[12..16].try_into().unwrap()) as usize;
    assert_eq!(&buf[16..20], b"JSON");
    let doc: serde_json::Value = serde_json::from_slice(&buf[20..20 + jlen]).unwrap();
    let nodes = doc["nodes"].as_array().unwrap();
    let n = s.pile.particles.len() + s.pile.small.len();
    // Particles, the fines surface and the z-up root.
    assert_eq!(nodes.len(), n + 2);
    let bin_len = doc["buffers"][0]["byteLength"].as_u64().unwrap() as usize;
    assert_eq!(
        u32::from_le_bytes(buf[20 + jlen..24 + jlen].try_into().unwrap()) as usize,
        bin_len
    );
    assert_eq!(&buf[24 + jlen..28 + jlen], b"BIN\0");
}

/// A small paper-layout pile (fast) built on a pool of `threads` threads.
fn small_pile(threads: usize) -> ballast_pile::Pile {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut spec = SceneSpec::new(preset("fi23").unwrap(), Layout::Paper, 7);
        spec.count = (120, 120);
        spec.config.fines.small_count = (100, 100);
        build_scene(&LIB, &spec).unwrap().pile
    })
}

#[test]
fn same_seed_gives_identical_piles_on_one_and_two_threads() {
    let a = small_pile(1);
    let b = small_pile(2);
    assert_eq!(a.particles, b.particles);
    assert_eq!(a.small, b.small);
    assert_eq!(a.fines, b.fines);
    assert_eq!(a.grains, b.grains);
}

fn coarse_of(n: usize, scale: f64) -> Vec<CoarseInput> {
    (0..n)
        .map(|i| CoarseInput {
            shape: (i % LIB.shapes.len()) as u32,
            scale,
            sieve_size: scale,
        })
        .collect()
}

fn no_fines() -> FinesTarget {
    FinesTarget {
        mass: 0.0,
        by_interval: Vec::new(),
    }
}

#[test]
fn a_count_the_container_cannot_hold_is_a_clear_error() {
    let cfg = PileConfig::for_layout(Layout::Dense);
    let err = build_pile(
        &LIB,
        &coarse_of(20_000, 0.06),
        &no_fines(),
        &cfg,
        SeedKey::new(1, 0, "pile"),
    )
    .unwrap_err();
    assert!(matches!(err, PileError::ContainerFull { .. }), "{err}");
    assert!(
        err.to_string().contains("cannot hold 20000 particles"),
        "{err}"
    );
}

#[test]
fn zero_or_negative_density_is_a_clear_error() {
    for d in [0.0, -2650.0] {
        let mut cfg = PileConfig::for_layout(Layout::Dense);
        cfg.density = d;
        let err = build_pile(
            &LIB,
            &coarse_of(5, 0.03),
            &no_fines(),
            &cfg,
            SeedKey::new(1, 0, "pile"),
        )
        .unwrap_err();
        assert!(err.to_string().contains("`density`"), "{err}");
        let mut spec = SceneSpec::new(preset("fi7").unwrap(), Layout::Paper, 1);
        spec.config.density = d;
        let err = build_scene(&LIB, &spec).unwrap_err();
        assert!(err.to_string().contains("density"), "{err}");
    }
}

#[test]
fn fines_relief_outside_its_range_is_a_clear_error() {
    for (max_wave, modes, field) in [
        (0, 12, "fines.displacement_max_wave"),
        (5000, 12, "fines.displacement_max_wave"),
        (8, 200_000, "fines.displacement_modes"),
    ] {
        let mut cfg = PileConfig::for_layout(Layout::Paper);
        cfg.fines.displacement_max_wave = max_wave;
        cfg.fines.displacement_modes = modes;
        let err = cfg.validate().unwrap_err().to_string();
        assert!(err.contains(field), "{err}");
    }
}

#[test]
fn a_gradation_without_coarse_part_is_a_clear_error() {
    let fines_only = Gradation::new(
        "fines-only",
        vec![(0.000075, 5.0), (0.00475, 60.0), (0.0095, 100.0)],
    )
    .unwrap();
    let spec = SceneSpec::new(fines_only, Layout::Dense, 1);
    let err = build_scene(&LIB, &spec).unwrap_err();
    assert!(err.to_string().contains("no coarse part"), "{err}");
    let err = build_pile(
        &LIB,
        &[],
        &no_fines(),
        &PileConfig::for_layout(Layout::Dense),
        SeedKey::new(1, 0, "pile"),
    )
    .unwrap_err();
    assert!(matches!(err, PileError::NoCoarse), "{err}");
}

#[test]
fn step_cap_reached_is_an_error_not_a_result() {
    let mut spec = SceneSpec::new(preset("fi23").unwrap(), Layout::Paper, 3);
    spec.count = (60, 60);
    spec.config.max_steps = 20;
    // A cap this low holds no shaking (the settings check refuses that): a short drop only.
    spec.config.shake.count = 0;
    spec.config.drop_time_s = 0.1;
    let err = build_scene(&LIB, &spec).unwrap_err();
    assert!(matches!(err, PileError::NotSettled { .. }), "{err}");
    assert!(err.to_string().contains("step cap of 20 steps"), "{err}");
}

#[test]
fn realised_fouling_index_is_within_a_tenth_of_the_target() {
    for (g, l) in all() {
        let s = scene(g, l);
        let (t, r) = (s.target_indices.fi_9_5, s.realised_indices.fi_9_5);
        assert!(
            (r - t).abs() <= 0.1,
            "{g} {l:?}: realised FI {r:.3} against {t:.3}"
        );
    }
}

/// The small particles are fines of their own sizes, and the fines surface can only make up
/// what they lack in a sieve interval, never take back a surplus: so in no interval may they
/// weigh more than the gradation holds there. The sparse fi7 pile (few fines on a 1 m^2 floor)
/// put 0.03 kg too much between 4.75 and 9.5 mm (Selig FI 5.98 against 6.28), and arema4a
/// (nothing passes 4.75 mm) got stones below 4.75 mm.
#[test]
fn small_particles_never_overfill_a_sieve_interval() {
    for (g, layout) in [("fi7", Layout::Sparse), ("arema4a", Layout::Dense)] {
        let spec = SceneSpec::new(preset(g).expect("preset"), layout, 1);
        let s = build_scene(&LIB, &spec).unwrap_or_else(|e| panic!("{g} {layout:?}: {e}"));
        assert!(
            !s.pile.small.is_empty(),
            "{g} {layout:?}: no small particles"
        );
        for p in &s.pile.small {
            let holds = s
                .fines_target
                .by_interval
                .iter()
                .find(|&&(lo, hi, _)| p.size > lo && p.size <= hi);
            assert!(
                holds.is_some(),
                "{g} {layout:?}: a small particle of {:.2} mm, where the gradation has nothing",
                p.size * 1e3
            );
        }
        for &(lo, hi, m) in &s.fines_target.by_interval {
            let placed: f64 = s
                .pile
                .small
                .iter()
                .filter(|p| p.size > lo && p.size <= hi)
                .map(|p| p.mass)
                .sum();
            assert!(
                placed <= m * (1.0 + 1e-9),
                "{g} {layout:?}: {placed:.4} kg of small particles in {:.2}-{:.2} mm, which holds {m:.4} kg",
                lo * 1e3,
                hi * 1e3
            );
        }
        for (what, t, r) in [
            ("P4.75", s.target_indices.p4_75, s.realised_indices.p4_75),
            ("Selig FI", s.target_indices.fi, s.realised_indices.fi),
        ] {
            assert!(
                (r - t).abs() <= 0.01,
                "{g} {layout:?}: realised {what} {r:.3} against {t:.3}"
            );
        }
    }
}

#[test]
fn a_stone_still_jittering_at_the_cap_is_frozen_and_the_pile_kept() {
    // Scene 14 of seed 1 at fi7 (the default dataset's 15th fi7 scene): after 40 s simulated
    // one stone wedged against the wall still moved at 0.03 m/s and the run failed.
    let mut spec = SceneSpec::new(preset("fi7").expect("preset"), Layout::Dense, 1);
    spec.scene = 14;
    let s = build_scene(&LIB, &spec).unwrap_or_else(|e| panic!("{e}"));
    let st = s.pile.coarse_settle;
    assert!(st.at_rest);
    assert!(
        st.forced_to_rest >= 1 && st.forced_to_rest <= s.pile.particles.len() / 50,
        "{st:?}"
    );
    assert!(st.damped_steps > 0, "{st:?}");
    // Frozen where they were: no stone leaves the box or sinks into another.
    let c = s.pile.container;
    for p in &s.pile.particles {
        for v in p.world_mesh(&LIB).vertices {
            assert!(
                v[0].abs() <= c.width / 2.0 + 0.001 && v[1].abs() <= c.depth / 2.0 + 0.001,
                "particle {} at {v:?}",
                p.id
            );
        }
    }
    let pen = max_penetration(&LIB, &s.pile.particles).expect("closed meshes");
    assert!(pen.depth <= 0.001, "{:.2} mm", pen.depth * 1e3);
}
