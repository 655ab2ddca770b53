//! From a settled pile to the renderer's input: shared library meshes, one instance per
//! particle, the fines surface sampled as a height field, grains as instances, materials from
//! the scene recipe.

use ballast_pile::{Container as PileContainer, FinesSurface, Grains, Particle, Pile};
use ballast_render::material::{Look, Material};
use ballast_render::{Container, Grain, HeightField, Instance, RenderScene, ShapeMesh, Transform};
use ballast_shapes::Library;

use ballast_core::SeedKey;

use crate::appearance::{StoneLook, StonePlace};
use crate::recipe::SceneRecipe;

/// Material indices used by [`build`]. The scene's primary rock look without per-stone
/// variation (no instance uses it since issue 18; kept so material indices stay stable).
pub const COARSE_MATERIAL: u32 = 0;
/// Small particles and grains.
pub const SMALL_MATERIAL: u32 = 1;
/// The fines surface.
pub const FINES_MATERIAL: u32 = 2;
/// Coarse particle k (in pile order) has material `FIRST_STONE_MATERIAL + k`: its own look.
pub const FIRST_STONE_MATERIAL: u32 = 3;

fn transform(p: &Particle) -> Transform {
    Transform {
        rotation: p.rotation.map(|v| v as f32),
        translation: p.translation.map(|v| v as f32),
        scale: p.scale as f32,
    }
}

/// The height of the pile's top (90th percentile of the coarse particles' tops) and the
/// median particle size, metres (0 for an empty pile).
fn top_and_median_size(particles: &[Particle]) -> (f64, f64) {
    if particles.is_empty() {
        return (0.0, 0.0);
    }
    let mut tops: Vec<f64> = particles
        .iter()
        .map(|p| p.translation[2] + 0.5 * p.scale)
        .collect();
    let mut sizes: Vec<f64> = particles.iter().map(|p| p.scale).collect();
    tops.sort_by(f64::total_cmp);
    sizes.sort_by(f64::total_cmp);
    (tops[tops.len() * 9 / 10], sizes[sizes.len() / 2])
}

/// The render scene of `pile`. Coarse particles carry their ids (1..N) into the instance pass;
/// small particles carry theirs (N+1..) when `label_small` (the `paper` layout labels them,
/// as the published code did), else they are fines (id 0) like the grains.
pub fn build(pile: &Pile, lib: &Library, recipe: &SceneRecipe, label_small: bool) -> RenderScene {
    build_parts(
        &PileParts {
            container: &pile.container,
            particles: &pile.particles,
            small: &pile.small,
            fines: &pile.fines,
            grains: &pile.grains,
            label_small,
        },
        lib,
        recipe,
    )
}

/// `scene` (built by [`build`] from `pile`) without the fines: the surface replaced by the base
/// terrain (or removed), no grains. Its id pass is the reference of the `paper` layout's label
/// rule (the published code renders its labels a second time with the fines layer hidden).
pub fn without_fines(scene: &RenderScene, fines: &FinesSurface) -> RenderScene {
    let mut out = scene.clone();
    out.grains.clear();
    out.fines = match (&fines.terrain, &scene.fines) {
        (Some(t), Some(hf)) => {
            let mut hf = hf.clone();
            for j in 0..hf.ny {
                for i in 0..hf.nx {
                    let x = hf.origin[0] as f64 + i as f64 * hf.cell as f64;
                    let y = hf.origin[1] as f64 + j as f64 * hf.cell as f64;
                    hf.heights[(j * hf.nx + i) as usize] = t.at(x, y) as f32;
                }
            }
            Some(hf)
        }
        _ => None,
    };
    out
}

/// What the renderer needs of a pile: the parts a saved `scene.json` and `grains.bin` hold.
pub struct PileParts<'a> {
    /// The container.
    pub container: &'a PileContainer,
    /// Coarse particles (ids 1..N).
    pub particles: &'a [Particle],
    /// Small particles.
    pub small: &'a [Particle],
    /// The fines surface.
    pub fines: &'a FinesSurface,
    /// The grains.
    pub grains: &'a Grains,
    /// Small particles carry their ids into the instance pass.
    pub label_small: bool,
}

/// [`build`] from the parts of a pile.
pub fn build_parts(pile: &PileParts, lib: &Library, recipe: &SceneRecipe) -> RenderScene {
    let c = pile.container;
    let container = Container {
        size: [c.width as f32, c.depth as f32],
        wall_height: c.wall_height as f32,
    };
    // Grains (0.76-2.54 mm) are a few pixels wide even at 2500 px over a metre, so they are
    // drawn with the shape's collision hull (34-100 faces, within 0.5% of d_eq of the render
    // mesh) instead of its 2-8 thousand-triangle render mesh: tens of thousands of grains sit
    // on the fines, and every shadow and bounce ray leaving the surface walks their BVHs.
    // Shapes 0..n are the render meshes, n..2n the hulls.
    let n_shapes = lib.shapes.len() as u32;
    let shapes = lib
        .shapes
        .iter()
        .map(|s| ShapeMesh::from_f64(&s.mesh.vertices, &s.mesh.triangles))
        .chain(
            lib.shapes
                .iter()
                .map(|s| ShapeMesh::from_f64(&s.hull.vertices, &s.hull.triangles)),
        )
        .collect();
    let mut instances: Vec<Instance> = pile
        .particles
        .iter()
        .enumerate()
        .map(|(k, p)| Instance {
            shape: p.shape,
            transform: transform(p),
            particle_id: p.id,
            material: FIRST_STONE_MATERIAL + k as u32,
        })
        .collect();
    instances.extend(pile.small.iter().map(|p| Instance {
        shape: p.shape,
        transform: transform(p),
        particle_id: if pile.label_small { p.id } else { 0 },
        material: SMALL_MATERIAL,
    }));
    let grains = pile
        .grains
        .items
        .iter()
        .map(|g| Grain {
            shape: n_shapes + g.shape as u32,
            transform: Transform {
                rotation: g.rotation().map(|v| v as f32),
                translation: g.position(),
                scale: (g.size() / lib.shapes[g.shape as usize].morphology.b) as f32,
            },
            material: SMALL_MATERIAL,
        })
        .collect();
    // The surface is sampled at the resolution the volume balance was solved on.
    let cell = pile.fines.cell;
    let nx = (c.width / cell).ceil() as u32 + 1;
    let ny = (c.depth / cell).ceil() as u32 + 1;
    let (x0, y0) = (-c.width / 2.0, -c.depth / 2.0);
    let (dx, dy) = (cell, cell);
    let mut heights = Vec::with_capacity((nx * ny) as usize);
    for j in 0..ny {
        for i in 0..nx {
            let (x, y) = (x0 + i as f64 * dx, y0 + j as f64 * dy);
            heights.push(pile.fines.surface_at(x, y) as f32);
        }
    }
    let fines = HeightField {
        origin: [x0 as f32, y0 as f32],
        cell: dx as f32,
        nx,
        ny,
        heights,
        material: FINES_MATERIAL,
    };
    let a = &recipe.appearance;
    let fines_look = match &a.fines_images {
        // The fines surface shows one image; the stones' coatings use the same.
        Some(files) => Look::Image {
            path: files[0].clone(),
            tile_m: a.tile_m as f32,
        },
        None => Look::Procedural(recipe.fines_look),
    };
    let rock = Material {
        coarse: Look::Procedural(recipe.rock_look),
        fine: fines_look.clone(),
        mix_r: recipe.mix_r as f32,
        ..Material::default()
    };
    let small = Material {
        coarse: Look::Procedural(recipe.rock_look),
        fine: fines_look.clone(),
        mix_r: (recipe.mix_r * 1.5).min(1.0) as f32,
        dust: a.dust as f32,
        wet: a.wet as f32,
        ..Material::default()
    };
    let fines_mat = Material {
        coarse: fines_look.clone(),
        fine: fines_look.clone(),
        mix_r: 0.0,
        wet: a.wet as f32,
        ..Material::default()
    };
    let stone = StoneLook {
        appearance: a,
        rock_look: recipe.rock_look,
        fines: fines_look,
        mix_r: recipe.mix_r,
    };
    let key = SeedKey::new(recipe.seed, recipe.index, "appearance");
    let (top, d50) = top_and_median_size(pile.particles);
    // Lodged fines cover their full share in the voids more than a stone's size below the top
    // of the pile (or below the fines surface where that is higher) and fade out toward the
    // top, so the tops of the top stones stay cleanest. Measured from the fines surface alone
    // they never showed at FI 14-30: that surface lies two or three stone sizes down in a dense
    // pile, deeper than a camera sees into the gaps.
    let full_below = |s: f64| s.max(top - d50);
    let band = |level: f64| (top - level).max(0.5 * d50).max(1e-3);
    let mean_level = full_below(pile.fines.height.max(0.0));
    let small = Material {
        gap_fill: a.gap_fill as f32,
        fines_level: mean_level as f32,
        gap_band: band(mean_level) as f32,
        ..small
    };
    let mut materials = vec![rock, small, fines_mat];
    materials.extend(pile.particles.iter().map(|p| {
        // Share of the stone's height (its volume-equivalent diameter) below the fines surface.
        let r = 0.5 * p.scale;
        let s = pile.fines.surface_at(p.translation[0], p.translation[1]);
        let burial = ((s - (p.translation[2] - r)) / (2.0 * r)).clamp(0.0, 1.0);
        let level = full_below(s);
        let place = StonePlace {
            burial,
            size: p.scale,
            fines_level: level,
            gap_band: band(level),
        };
        stone.material(key.item(p.id as u64), place)
    }));
    RenderScene {
        container,
        shapes,
        instances,
        fines: Some(fines),
        grains,
        materials,
        floor_material: FINES_MATERIAL,
    }
}
