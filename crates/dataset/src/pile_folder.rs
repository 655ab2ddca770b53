//! A settled pile written as a folder (`ballast-synth pile`): `scene.json` (the one scene
//! document of [`crate::document`], without the parts only a rendered scene has),
//! `meshes/particle_XXXXX.ply` (world-space render meshes of the coarse particles, named as
//! `generate` names them), `grains.bin`
//! (see [`ballast_pile::grains`]) and optionally `scene.glb`. In the library so that every front
//! end writes the same folder.

use std::fs;
use std::io::BufWriter;
use std::path::Path;
use std::time::Instant;

use ballast_pile::{Penetration, Scene, SceneSpec};
use ballast_shapes::Library;

use crate::document::{LibraryRecord, SceneDocument};

/// Which optional files [`write_folder`] writes.
#[derive(Debug, Clone, Copy)]
pub struct FolderOptions {
    /// The per-particle PLY meshes.
    pub meshes: bool,
    /// `scene.glb`.
    pub gltf: bool,
}

/// Writes `scene` (built from `spec` with the built-in `lib`) into the folder `out`, creating
/// it; `penetration` and `library_s` (seconds spent building the library) go into
/// `scene.json`. Errors name the file and what failed.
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
            let path = dir.join(format!("particle_{:05}.ply", p.id));
            ballast_mesh::write_new(&path, &p.world_mesh(lib), Some(ballast_core::Unit::M))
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
        ballast_pile::gltf::write_glb(&scene.pile, lib, BufWriter::new(f))
            .map_err(|e| format!("writing {}: {e}", path.display()))?;
    }
    let library = LibraryRecord {
        source: "builtin".into(),
        shapes: lib.shapes.len(),
        seed: Some(ballast_shapes::BUILTIN_SEED),
    };
    let mut doc = SceneDocument::of_pile(spec, scene, lib, library, penetration)?;
    doc.timings.library_s = Some(library_s);
    doc.timings.export_s = Some(t1.elapsed().as_secs_f64());
    doc.write(&out.join("scene.json"))
}
