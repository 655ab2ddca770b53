//! The one `scene.json` document: what `generate` writes into every scene folder and what
//! `pile` writes into its folder, read back by `render` (re-rendering a generated scene),
//! `finalize`, `report` and the Python package. One typed schema with [`Serialize`] and
//! [`Deserialize`], so the writers cannot drift apart and the readers get a parse error naming
//! the field instead of a missing key.
//!
//! A `pile` folder is the same document without the parts only a rendered scene has
//! (`summary`, `recipe`, `cameras`, `render`): those are `None` and absent from the file.
//! Documents written before this schema (no `format` / `version`, generate's old layout) still
//! parse: every field added since has a default.

// A reader of untrusted files (issue 17): no unwrap, expect or unchecked indexing.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::path::Path;

use ballast_grading::{FoulingIndices, Gradation, SIEVES};
use ballast_pile::{Container, FinesSurface, Particle, Penetration, SceneSpec, SettleStats};
use ballast_render::camera::Camera;
use ballast_render::render::RenderStats;
use ballast_shapes::{Library, Morphology};
use serde::{Deserialize, Serialize};

use crate::recipe::SceneRecipe;
use crate::scene::SceneSummary;

/// `format` of every scene document.
pub const FORMAT: &str = "ballast-synth scene";
/// `version` of the schema written now (1: the old `pile` folder layout and generate's untagged
/// one; 2: this one, shared by both).
pub const VERSION: u32 = 2;
/// `units` of every scene document.
pub const UNITS: &str = "SI (m, kg, s) unless a field says _mm or _pct; z up, floor z = 0 \
centred on the origin; quaternions [x, y, z, w]";
/// How to evaluate the fines surface from `pile.fines` (written beside it for readers in other
/// languages).
pub const FINES_FORMULA: &str =
    "z = max(base, height + sum_m amplitude_m sin(2 pi (kx_m u + ky_m v) + phase_m)), \
u = (x + width/2)/width, v = (y + depth/2)/depth; base = the terrain where there is one, else 0";
/// The byte layout of `grains.bin`.
pub const GRAINS_LAYOUT: &str = "little-endian: b'BGRN', u32 version 1, u64 count, then per \
grain f32 x y z (m), i16 qx qy qz qw (/32767), u16 size (um), u16 shape";

/// A scene folder's `scene.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneDocument {
    /// Always [`FORMAT`].
    #[serde(default = "default_format")]
    pub format: String,
    /// Schema version ([`VERSION`] when written now; 1 for documents without one).
    #[serde(default = "default_version")]
    pub version: u32,
    /// The program that wrote it, with its version.
    #[serde(default)]
    pub tool: String,
    /// The units and conventions of every number below.
    #[serde(default)]
    pub units: String,
    /// The manifest's row of the scene (generated scenes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub summary: Option<SceneSummary>,
    /// Looks, lightings and seeds of the images (generated scenes); with `pile_recipe` and the
    /// library it rebuilds the renderer's input exactly.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recipe: Option<SceneRecipe>,
    /// What decided the pile: gradation, layout, seeds, physics and fines settings, library.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pile_recipe: Option<PileRecipe>,
    /// The settled pile: container, fines, small particles, grains and statistics.
    pub pile: PileRecord,
    /// The coarse particles with their poses and scaled morphology.
    pub particles: Vec<ParticleRecord>,
    /// Target and realised size distributions.
    pub psd: PsdRecord,
    /// The cameras of the images and of the heightmap (generated scenes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cameras: Option<Cameras>,
    /// Which renderer made the images (generated scenes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub render: Option<RenderRecord>,
    /// Wall-clock figures: they differ run to run, so determinism checks skip this section.
    #[serde(default)]
    pub timings: Timings,
}

fn default_format() -> String {
    FORMAT.into()
}

fn default_version() -> u32 {
    1
}

/// How a pile was built.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PileRecipe {
    /// The pile stage's full input besides the library.
    pub spec: SceneSpec,
    /// The shape library it used.
    pub library: LibraryRecord,
}

/// Which shape library a scene used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LibraryRecord {
    /// `"builtin"` or the library folder as the config names it.
    pub source: String,
    /// Number of shapes.
    pub shapes: usize,
    /// Seed of the procedural shapes (`builtin` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
}

/// The settled pile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PileRecord {
    /// The container.
    pub container: Container,
    /// Rock density, kg/m^3.
    pub density: f64,
    /// Share of the floor the coarse particles cover seen from above.
    pub coverage: f64,
    /// Mean height of the coarse pile's top over the floor, m.
    pub mean_top_height_m: f64,
    /// How the coarse settle went.
    pub coarse_settle: SettleStats,
    /// How the small particles' settle went.
    pub small_settle: SettleStats,
    /// The fines surface and its volume balance.
    pub fines: FinesSurface,
    /// [`FINES_FORMULA`].
    #[serde(default)]
    pub fines_formula: String,
    /// The small particles on the fines (2.54-9.5 mm).
    pub small_particles: Vec<Particle>,
    /// Where the grains are.
    pub grains: GrainsRecord,
    /// Derived figures of the pile (absent in documents before version 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stats: Option<PileStats>,
}

/// The grains file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GrainsRecord {
    /// Number of grains.
    pub count: usize,
    /// File name, relative to the scene folder.
    pub file: String,
    /// [`GRAINS_LAYOUT`].
    #[serde(default)]
    pub layout: String,
}

/// Derived figures of a pile, for reports and checks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PileStats {
    /// Coarse particles placed.
    pub coarse_count: usize,
    /// Their mass, kg.
    pub coarse_mass_kg: f64,
    /// Coarse median size of the target gradation, mm.
    pub coarse_median_target_mm: f64,
    /// Mass-median sieve size of the placed coarse particles, mm.
    pub coarse_d50_placed_mm: f64,
    /// Mean top height in target coarse median sizes.
    pub depth_in_median_sizes: f64,
    /// Fines mass the gradation asked for, kg.
    pub fines_target_mass_kg: f64,
    /// Fines mass placed, kg.
    pub fines_realised_mass_kg: f64,
    /// Relative error of the fines volume balance.
    pub fines_balance_error: f64,
    /// Deepest vertex of one particle inside another, mm (when it was measured).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_penetration_mm: Option<f64>,
}

/// One coarse particle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParticleRecord {
    /// Particle id (the instance id in every pass and label).
    pub id: u32,
    /// Library shape index.
    pub shape: u32,
    /// Library shape name.
    #[serde(default)]
    pub shape_name: String,
    /// Size the scene's PSD counts the particle at, mm: the sieve size (intermediate Feret
    /// dimension b), or in the `paper` layout the volume-equivalent diameter.
    pub size_mm: f64,
    /// Mass, kg.
    pub mass_kg: f64,
    /// World position of the shape's origin, m.
    pub translation: [f64; 3],
    /// Orientation, quaternion [x, y, z, w].
    pub rotation: [f64; 4],
    /// Uniform scale applied to the library shape.
    pub scale: f64,
    /// Morphology of the scaled shape (m, m^2, m^3); always written, optional to read (the
    /// renderer does not need it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub morphology: Option<Morphology>,
}

impl ParticleRecord {
    /// The record of `p`, with its shape's name and morphology from `lib`; an error when
    /// `lib` has no such shape.
    pub fn new(p: &Particle, lib: &Library) -> Result<Self, String> {
        let s = lib.shapes.get(p.shape as usize).ok_or_else(|| {
            format!(
                "particle {} uses shape {}, but the library has {} shapes",
                p.id,
                p.shape,
                lib.shapes.len()
            )
        })?;
        let (shape_name, morphology) = (s.name.clone(), Some(s.morphology.scaled(p.scale)));
        Ok(ParticleRecord {
            id: p.id,
            shape: p.shape,
            shape_name,
            size_mm: p.size * 1e3,
            mass_kg: p.mass,
            translation: p.translation,
            rotation: p.rotation,
            scale: p.scale,
            morphology,
        })
    }

    /// The placed particle this record describes.
    pub fn particle(&self) -> Particle {
        Particle {
            id: self.id,
            shape: self.shape,
            scale: self.scale,
            size: self.size_mm * 1e-3,
            mass: self.mass_kg,
            translation: self.translation,
            rotation: self.rotation,
        }
    }
}

/// Target and realised size distributions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PsdRecord {
    /// The target gradation.
    pub target: Gradation,
    /// Placed particles plus fines.
    pub realised: Gradation,
    /// Fouling indices of the target.
    pub target_indices: FoulingIndices,
    /// Fouling indices realised.
    pub realised_indices: FoulingIndices,
    /// The largest deviation over the standard sieves.
    pub max_deviation: MaxDeviation,
    /// Both curves at the standard sieves (absent in documents before version 2).
    #[serde(default)]
    pub sieves: Vec<SievePoint>,
}

/// Where target and realised curves differ most.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MaxDeviation {
    /// The sieve, mm.
    pub sieve_mm: f64,
    /// |realised - target| percent passing.
    pub points: f64,
}

/// Percent passing one standard sieve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SievePoint {
    /// Sieve name (e.g. `3/8 in.`).
    pub sieve: String,
    /// Opening, mm.
    pub size_mm: f64,
    /// Target percent passing.
    pub target_pct: f64,
    /// Realised percent passing.
    pub realised_pct: f64,
}

impl PsdRecord {
    /// The distributions of a built pile scene.
    pub fn of(scene: &ballast_pile::Scene) -> Self {
        PsdRecord {
            target: scene.target.clone(),
            realised: scene.realised.clone(),
            target_indices: scene.target_indices,
            realised_indices: scene.realised_indices,
            max_deviation: MaxDeviation {
                sieve_mm: scene.psd_max_deviation.0 * 1e3,
                points: scene.psd_max_deviation.1,
            },
            sieves: SIEVES
                .iter()
                .map(|s| SievePoint {
                    sieve: s.label.to_string(),
                    size_mm: s.size * 1e3,
                    target_pct: scene.target.passing(s.size),
                    realised_pct: scene.realised.passing(s.size),
                })
                .collect(),
        }
    }
}

/// The cameras of a generated scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cameras {
    /// The camera of the images and their labels.
    pub top: Camera,
    /// The orthographic camera of `heightmap.exr`.
    pub heightmap: Camera,
    /// The camera-path frames (`[render.trajectory]`), in path order; absent without a path.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub frames: Vec<Camera>,
}

/// Which renderer made a scene's images.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RenderRecord {
    /// The ray-tracing backend (backends round differently, so a dataset's scenes must all
    /// come from one of them).
    pub accel: String,
    /// The GPU adapter and driver of a GPU render (`BALLAST_ACCEL=gpu`): same seed, adapter
    /// and driver give the same bytes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub device: Option<ballast_render::render::DeviceInfo>,
}

/// Wall-clock figures, s, and ray counts (their seconds vary run to run).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// Building the shape library (`pile`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub library_s: Option<f64>,
    /// The pile stage.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pile_s: Option<f64>,
    /// The images.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub render_s: Option<f64>,
    /// Masks and COCO.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub masks_s: Option<f64>,
    /// Heightmap and point cloud.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heightmap_pointcloud_s: Option<f64>,
    /// Writing the scene's files.
    #[serde(default, skip_serializing_if = "Option::is_none", alias = "write_s")]
    pub export_s: Option<f64>,
    /// The whole scene.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub total_s: Option<f64>,
    /// The pile stage's parts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pile_detail: Option<ballast_pile::Timings>,
    /// Rays and samples of the images.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub render_stats: Option<RenderStats>,
}

impl SceneDocument {
    /// The document of a built pile, without the parts only a rendered scene has (add them by
    /// setting the fields).
    pub fn of_pile(
        spec: &SceneSpec,
        scene: &ballast_pile::Scene,
        lib: &Library,
        library: LibraryRecord,
        penetration: Option<Penetration>,
    ) -> Result<Self, String> {
        let p = &scene.pile;
        Ok(SceneDocument {
            format: FORMAT.into(),
            version: VERSION,
            tool: concat!("ballast-synth ", env!("CARGO_PKG_VERSION")).into(),
            units: UNITS.into(),
            summary: None,
            recipe: None,
            pile_recipe: Some(PileRecipe {
                spec: spec.clone(),
                library,
            }),
            pile: PileRecord {
                container: p.container,
                density: p.density,
                coverage: p.coverage,
                mean_top_height_m: p.mean_top_height,
                coarse_settle: p.coarse_settle,
                small_settle: p.small_settle,
                fines: p.fines.clone(),
                fines_formula: FINES_FORMULA.into(),
                small_particles: p.small.clone(),
                grains: GrainsRecord {
                    count: p.grains.len(),
                    file: "grains.bin".into(),
                    layout: GRAINS_LAYOUT.into(),
                },
                stats: Some(PileStats {
                    coarse_count: p.particles.len(),
                    coarse_mass_kg: p.coarse_mass(),
                    coarse_median_target_mm: scene.target_coarse_median * 1e3,
                    coarse_d50_placed_mm: p.coarse_d50() * 1e3,
                    depth_in_median_sizes: p.mean_top_height / scene.target_coarse_median,
                    fines_target_mass_kg: scene.fines_target.mass,
                    fines_realised_mass_kg: p.fines_mass(),
                    fines_balance_error: p.fines.balance_error(),
                    max_penetration_mm: penetration.map(|x| x.depth * 1e3),
                }),
            },
            particles: p
                .particles
                .iter()
                .map(|q| ParticleRecord::new(q, lib))
                .collect::<Result<_, _>>()?,
            psd: PsdRecord::of(scene),
            cameras: None,
            render: None,
            timings: Timings {
                pile_detail: Some(p.timings),
                ..Timings::default()
            },
        })
    }

    /// Reads `path`; errors name the file and, for a bad document, the field.
    pub fn read(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Writes the document to `path` (pretty-printed, newline-terminated); errors name the file.
    pub fn write(&self, path: &Path) -> Result<(), String> {
        let mut bytes = serde_json::to_vec_pretty(self)
            .map_err(|e| format!("writing {}: {e}", path.display()))?;
        bytes.push(b'\n');
        std::fs::write(path, bytes).map_err(|e| format!("writing {}: {e}", path.display()))
    }
}
