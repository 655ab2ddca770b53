//! A settled pile written as a folder (`ballast-synth pile`): `scene.json` (recipe and result,
//! with wall-clock figures apart under `timings`), `meshes/particle_XXXX.ply` (world-space
//! render meshes of the coarse particles), `grains.bin` (see [`crate::grains`]) and optionally
//! `scene.glb`. In the library so that every front end writes the same folder.

use std::fs;
use std::io::BufWriter;
use std::path::Path;
use std::time::Instant;

use ballast_shapes::Library;
use serde_json::{json, Value};

use crate::{Penetration, Scene, SceneSpec};

/// Which optional files [`write_folder`] writes.
#[derive(Debug, Clone, Copy)]
pub struct FolderOptions {
    /// The per-particle PLY meshes.
    pub meshes: bool,
    /// `scene.glb`.
    pub gltf: bool,
}

/// Writes `scene` (built from `spec` with `lib`) into the folder `out`, creating it;
/// `penetration` and `library_s` (seconds spent building the library) go into `scene.json`.
/// Errors name the file and what failed.
pub fn write_folder(
    out: &Path,
    spec: &SceneSpec,
    scene: &Scene,
    lib: &Library,
    penetration: Option<Penetration>,
    library_s: f64,
    opts: FolderOptions,
) -> Result<(), String> {
    let creating = |p: &Path, e: std::io::Error| format!("creating {}: {e}", p.display());
    fs::create_dir_all(out).map_err(|e| creating(out, e))?;
    let t1 = Instant::now();
    if opts.meshes {
        let dir = out.join("meshes");
        fs::create_dir_all(&dir).map_err(|e| creating(&dir, e))?;
        for p in &scene.pile.particles {
            let path = dir.join(format!("particle_{:04}.ply", p.id));
            ballast_mesh::write(&path, &p.world_mesh(lib))
                .map_err(|e| format!("writing {}: {e}", path.display()))?;
        }
    }
    let gpath = out.join("grains.bin");
    let f = fs::File::create(&gpath).map_err(|e| creating(&gpath, e))?;
    scene
        .pile
        .grains
        .write(BufWriter::new(f))
        .map_err(|e| format!("writing {}: {e}", gpath.display()))?;
    if opts.gltf {
        let path = out.join("scene.glb");
        let f = fs::File::create(&path).map_err(|e| creating(&path, e))?;
        crate::gltf::write_glb(&scene.pile, lib, BufWriter::new(f))
            .map_err(|e| format!("writing {}: {e}", path.display()))?;
    }
    let write_s = t1.elapsed().as_secs_f64();
    let doc = scene_document(spec, scene, lib, penetration, library_s, write_s);
    let path = out.join("scene.json");
    let mut bytes =
        serde_json::to_vec_pretty(&doc).map_err(|e| format!("writing {}: {e}", path.display()))?;
    bytes.push(b'\n');
    fs::write(&path, bytes).map_err(|e| format!("writing {}: {e}", path.display()))
}

/// The `scene.json` document of a pile folder.
pub fn scene_document(
    spec: &SceneSpec,
    s: &Scene,
    lib: &Library,
    penetration: Option<Penetration>,
    library_s: f64,
    write_s: f64,
) -> Value {
    let p = &s.pile;
    let particles: Vec<Value> = p
        .particles
        .iter()
        .map(|q| {
            let sh = &lib.shapes[q.shape as usize];
            json!({
                "id": q.id,
                "shape": q.shape,
                "shape_name": sh.name,
                "size_mm": q.size * 1e3,
                "scale_m": q.scale,
                "mass_kg": q.mass,
                "pose": {"translation": q.translation, "rotation_xyzw": q.rotation},
                "morphology": sh.morphology.scaled(q.scale),
            })
        })
        .collect();
    let small: Vec<Value> = p
        .small
        .iter()
        .map(|q| {
            json!({
                "id": q.id, "shape": q.shape, "size_mm": q.size * 1e3, "scale_m": q.scale,
                "mass_kg": q.mass,
                "pose": {"translation": q.translation, "rotation_xyzw": q.rotation},
            })
        })
        .collect();
    let curve = |g: &ballast_grading::Gradation| -> Vec<Value> {
        g.at_sieves()
            .into_iter()
            .map(|(size, passing)| json!({"sieve_mm": size * 1e3, "passing_pct": passing}))
            .collect()
    };
    json!({
        "format": "ballast-synth scene",
        "version": 1,
        "tool": concat!("ballast-synth ", env!("CARGO_PKG_VERSION")),
        "units": "SI (m, kg, s) unless a field says _mm or _pct; z up, floor z = 0 centred on the origin; quaternions [x, y, z, w]",
        "recipe": {
            "seed": spec.seed,
            "scene": spec.scene,
            "layout": spec.layout,
            "gradation": spec.gradation,
            "count": spec.count,
            "depth_layers": spec.depth_layers,
            "coarse_porosity": spec.coarse_porosity,
            "pile": spec.config,
            "library": {"source": "builtin", "shapes": lib.shapes.len()},
        },
        "result": {
            "container": p.container,
            "particles": particles,
            "small_particles": small,
            "fines": {
                "surface": "z = max(0, height + sum_m amplitude_m sin(2 pi (kx_m u + ky_m v) + phase_m)), u = (x + width/2)/width, v = (y + depth/2)/depth",
                "params": p.fines,
                "balance_error": p.fines.balance_error(),
                "target_mass_kg": s.fines_target.mass,
                "realised_mass_kg": p.fines_mass(),
            },
            "grains": {"file": "grains.bin", "count": p.grains.len(),
                       "layout": "little-endian: b'BGRN', u32 version 1, u64 count, then per grain f32 x y z (m), i16 qx qy qz qw (/32767), u16 size (um), u16 shape"},
            "psd": {
                "target": curve(&s.target),
                "realised": curve(&s.realised),
                "max_deviation": {"sieve_mm": s.psd_max_deviation.0 * 1e3, "points": s.psd_max_deviation.1},
            },
            "fouling": {"target": s.target_indices, "realised": s.realised_indices},
            "pile": {
                "coarse_count": p.particles.len(),
                "coarse_mass_kg": p.coarse_mass(),
                "coarse_median_target_mm": s.target_coarse_median * 1e3,
                "coarse_d50_placed_mm": p.coarse_d50() * 1e3,
                "mean_top_height_mm": p.mean_top_height * 1e3,
                "depth_in_median_sizes": p.mean_top_height / s.target_coarse_median,
                "coverage": p.coverage,
                "coarse_settle": p.coarse_settle,
                "small_settle": p.small_settle,
                "max_penetration_mm": penetration.map(|x| x.depth * 1e3),
            },
        },
        "timings": {
            "library_s": library_s,
            "settle_s": p.timings.settle_s,
            "fines_s": p.timings.fines_s,
            "small_s": p.timings.small_s,
            "grains_s": p.timings.grains_s,
            "write_s": write_s,
        },
    })
}
