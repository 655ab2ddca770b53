//! The "pile" and "fines" stages (DESIGN.md, paper section 4.3.1): turn a list of sampled coarse
//! particles into a settled ballast sample with Rapier rigid-body physics, then add the fines:
//! a displaced fines surface whose height satisfies V_f = (1 - n) V_hf, 400-600 small particles
//! (2.54-9.5 mm) dropped onto it, and very small grains (0.76-2.54 mm) scattered on it as
//! instances.
//!
//! Units: SI inside (metres, kilograms, seconds). z is up, the container floor is z = 0 centred
//! on the origin. Rotations are unit quaternions `[x, y, z, w]`.
//!
//! Entry point: [`build_pile`]. Everything is deterministic for a given seed and configuration,
//! whatever the rayon thread count (Rapier's `enhanced-determinism`, keyed random streams, and
//! parallel loops whose results are combined in a fixed order).

pub mod columns;
pub mod fines;
pub mod gltf;
pub mod grains;
pub mod penetration;
mod physics;
mod release;
pub mod scene;
pub mod terrain;

use ballast_core::SeedKey;
use ballast_shapes::Library;
use serde::{Deserialize, Serialize};
use std::time::Instant;

pub use columns::Columns;
pub use fines::{Displacement, DisplacementMode, FinesSurface};
pub use grains::{Grain, Grains};
pub use penetration::{max_penetration, Penetration};
pub use scene::{build_scene, PaperRun, Scene, SceneSpec};
pub use terrain::Terrain;

/// Errors of the pile and fines stages. Each names the field or value at fault.
#[derive(Debug, thiserror::Error)]
pub enum PileError {
    /// A configuration value is out of range.
    #[error(
        "invalid pile setting `{field}` = {}: {reason}",
        ballast_core::text::compact_numbers(.value)
    )]
    InvalidConfig {
        /// Field name as in the config.
        field: &'static str,
        /// The offending value, formatted.
        value: String,
        /// What a valid value looks like.
        reason: &'static str,
    },
    /// Nothing to pile.
    #[error("no coarse particles to pile (the gradation has no material above 9.5 mm, or the sample is empty)")]
    NoCoarse,
    /// A particle refers to a shape the library does not have.
    #[error("particle {particle} uses shape {shape}, but the library has {len} shapes")]
    UnknownShape {
        /// Particle index.
        particle: usize,
        /// Shape id asked for.
        shape: u32,
        /// Library size.
        len: usize,
    },
    /// A particle has a non-positive or non-finite scale.
    #[error("particle {particle} has invalid scale {scale} m (must be finite and > 0)")]
    BadScale {
        /// Particle index.
        particle: usize,
        /// The scale.
        scale: f64,
    },
    /// The collision hull of a shape is degenerate.
    #[error("collision hull of shape {shape} ({name}) is unusable: {reason}")]
    BadHull {
        /// Shape id.
        shape: u32,
        /// Shape name.
        name: String,
        /// Why.
        reason: String,
    },
    /// The particles (or the fines) do not fit the container.
    #[error("the container ({width} m x {depth} m, walls {wall_height} m high) cannot hold {what}: {reason}")]
    ContainerFull {
        /// Container width (x), m.
        width: f64,
        /// Container depth (y), m.
        depth: f64,
        /// Wall height, m.
        wall_height: f64,
        /// What did not fit.
        what: String,
        /// Why.
        reason: String,
    },
    /// The gradation could not be sampled (no coarse part, bad density, ...).
    #[error(transparent)]
    Grading(#[from] ballast_grading::GradingError),
    /// The step cap was reached before every particle came to rest.
    #[error("{stage}: particles not at rest after the step cap of {steps} steps ({sim_time:.2} s simulated): fastest particle moves at {max_speed:.4} m/s (rest threshold {rest_speed} m/s); raise `max_steps` or check the setup")]
    NotSettled {
        /// Which simulation ("coarse pile" or "small particles").
        stage: &'static str,
        /// Steps taken.
        steps: usize,
        /// Simulated seconds.
        sim_time: f64,
        /// Fastest point speed at the end, m/s.
        max_speed: f64,
        /// The rest threshold, m/s.
        rest_speed: f64,
    },
}

/// The container layouts (DESIGN.md; docs/paper-fidelity.md says what each follows).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    /// The published runner behind the paper's Table 2: 0.5 m x 0.5 m floor, 600-450 coarse
    /// particles and 100-400 small ones by FI, a base terrain at high FI ([`PaperRun`]).
    Paper,
    /// The paper's text: 1 m x 1 m floor, 400-600 coarse particles in a sparse layer.
    Sparse,
    /// 0.5 m x 0.5 m floor, count derived from a target depth (default two median-size layers).
    #[default]
    Dense,
}

impl Layout {
    /// The layout's container.
    pub fn container(self) -> Container {
        match self {
            Layout::Sparse => Container {
                width: 1.0,
                depth: 1.0,
                wall_height: 2.0,
            },
            Layout::Paper | Layout::Dense => Container {
                width: 0.5,
                depth: 0.5,
                wall_height: 2.0,
            },
        }
    }

    /// Parses `paper`, `sparse` or `dense`.
    pub fn parse(s: &str) -> Option<Layout> {
        match s {
            "paper" => Some(Layout::Paper),
            "sparse" => Some(Layout::Sparse),
            "dense" => Some(Layout::Dense),
            _ => None,
        }
    }
}

/// Coarse rock mass (kg) that fills `area` (m^2) to a bulk `depth` (m) at bulk `porosity`,
/// with rock of `density` (kg/m^3): how the dense layout turns a target depth into a sample size.
pub fn coarse_mass_for_depth(depth: f64, area: f64, porosity: f64, density: f64) -> f64 {
    depth * area * (1.0 - porosity) * density
}

/// The box the pile is built in: floor at z = 0 centred on the origin, walls around it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Container {
    /// Floor size along x, m.
    pub width: f64,
    /// Floor size along y, m.
    pub depth: f64,
    /// Wall height, m.
    pub wall_height: f64,
}

impl Container {
    /// Floor area, m^2.
    pub fn area(&self) -> f64 {
        self.width * self.depth
    }
}

/// Shaking: gravity is tilted away from -z by `tilt_deg`, towards a new azimuth each shake, for
/// half of each period, then vertical for the other half (paper: "periodically changing the
/// direction of gravity").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Shake {
    /// Number of shakes (0: none).
    pub count: u32,
    /// Tilt of gravity from vertical, degrees.
    pub tilt_deg: f64,
    /// Length of one shake (tilted half + vertical half), s.
    pub period_s: f64,
}

/// Settings of the fines stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinesConfig {
    /// Porosity n of the fine material (V_f = (1 - n) V_hf).
    pub porosity: f64,
    /// Side of a height-field cell for the volume integral, m.
    pub cell: f64,
    /// RMS amplitude of the procedural surface displacement, m (0: flat).
    pub displacement_rms: f64,
    /// Number of sinusoidal displacement modes.
    pub displacement_modes: u32,
    /// Highest wave number of a mode along x or y (waves across the floor): 8 gives relief of
    /// 6 cm and longer on a 0.5 m floor; the runner's image displacement has millimetre detail.
    #[serde(default = "default_max_wave")]
    pub displacement_max_wave: u32,
    /// Range (inclusive) of the number of small particles drawn for the surface. Fewer are
    /// dropped where the gradation cannot hold them: none of a size whose sieve interval is
    /// full, and none past half the fines mass (a clean gradation in a large container).
    pub small_count: (usize, usize),
    /// Size range of the small particles (sieve size, uniform), m.
    pub small_size: (f64, f64),
    /// Size range of the grains (sieve size, uniform), m.
    pub grain_size: (f64, f64),
    /// Grains per m^2 of exposed fines surface.
    pub grain_density: f64,
    /// Cap on the number of grains in a scene.
    pub max_grains: usize,
    /// How far below the fines surface the small particles are dropped onto, m: the runner
    /// lowers its fines layer by 0.2 in. while they fall, so they end up sunk into it.
    #[serde(default)]
    pub small_sink: f64,
    /// `small_size` is the volume-equivalent diameter (the runner's `--top_fine_min_d` /
    /// `--top_fine_max_d`), not the sieve size, and so is each small particle's `size`: the
    /// layout that sets it measures its coarse stones the same way.
    #[serde(default)]
    pub small_size_is_deq: bool,
}

fn default_max_wave() -> u32 {
    8
}

impl Default for FinesConfig {
    fn default() -> Self {
        FinesConfig {
            porosity: 0.35,
            cell: 0.002,
            displacement_rms: 0.003,
            displacement_modes: 12,
            displacement_max_wave: default_max_wave(),
            small_count: (400, 600),
            small_size: (0.00254, 0.0095),
            grain_size: (0.000762, 0.00254),
            grain_density: 100_000.0,
            max_grains: 10_000_000,
            small_sink: 0.0,
            small_size_is_deq: false,
        }
    }
}

/// Longest side of a container, m. The fines stage keeps a few f64 per 2 mm cell of the floor
/// (6.25 million cells at 5 m, hundreds of MB with the render's copy), so a side of a
/// kilometre asked for a terabyte and aborted; a track bed's sample box is well under this.
pub const MAX_CONTAINER_M: f64 = 5.0;

/// Why [`MAX_CONTAINER_M`] bounds the container, for error messages.
pub const CONTAINER_LIMIT: &str =
    "must be at most 5 m: the fines grid of 2 mm cells would not fit in memory";

/// Rock densities a pile takes, kg/m^3: ballast rock and slag are 2,400-3,600, and these
/// bounds are far outside them, so no config that ever worked is refused; 1e300 was taken,
/// its masses overflowed and the scene.json it wrote (`null` masses) could not be read back.
pub const DENSITY_KG_M3: std::ops::RangeInclusive<f64> = 1.0..=100_000.0;

/// Why [`DENSITY_KG_M3`] bounds the density, for error messages.
pub const DENSITY_LIMIT: &str = "must be 1 to 100000 kg/m^3 (ballast rock is 2400-3600)";

/// Settings of the pile stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PileConfig {
    /// The container.
    pub container: Container,
    /// Rock density, kg/m^3 (specific gravity 2.65 by default).
    pub density: f64,
    /// Rock-on-rock (and rock-on-wall) Coulomb friction coefficient.
    pub friction: f64,
    /// Restitution coefficient.
    pub restitution: f64,
    /// Linear velocity damping, 1/s (a little air drag: it keeps tiny rocking from
    /// postponing rest without changing where particles come to rest).
    pub linear_damping: f64,
    /// Angular velocity damping, 1/s.
    pub angular_damping: f64,
    /// Time step, s.
    pub dt: f64,
    /// Solver iterations per step.
    pub solver_iterations: usize,
    /// Shaking.
    pub shake: Shake,
    /// Longest free fall before shaking starts, s (the drop phase ends earlier once at rest).
    pub drop_time_s: f64,
    /// A particle is at rest when its fastest point (|v| + |w| r) is slower than this, m/s.
    pub rest_speed: f64,
    /// Every particle must stay at rest this long, s.
    pub rest_hold_s: f64,
    /// Step cap of each simulation; reaching it is an error ([`PileError::NotSettled`]).
    pub max_steps: usize,
    /// Fines stage settings.
    pub fines: FinesConfig,
    /// Peak height of the base terrain under the rocks, m (0: flat floor).
    #[serde(default)]
    pub terrain_height: f64,
}

impl PileConfig {
    /// Defaults for a layout.
    pub fn for_layout(layout: Layout) -> Self {
        PileConfig {
            container: layout.container(),
            density: 2650.0,
            friction: 0.6,
            restitution: 0.1,
            linear_damping: 0.1,
            angular_damping: 1.0,
            dt: 1.0 / 100.0,
            // The paper layout's 600 stones on 0.25 m^2 needed more iterations than the dense
            // pile to keep render meshes within 1 mm of each other (1.8 mm at 8, fi7).
            solver_iterations: if layout == Layout::Paper { 16 } else { 8 },
            shake: Shake {
                count: 4,
                tilt_deg: 20.0,
                period_s: 0.5,
            },
            drop_time_s: 1.5,
            rest_speed: 0.01,
            rest_hold_s: 0.3,
            max_steps: 4000,
            fines: match layout {
                // The runner's fill rate (`--fine_density 0.74`), top particles up to exactly
                // 3/8 in., sunk 0.2 in., and its hair-system grain density per real m^2.
                Layout::Paper => FinesConfig {
                    porosity: 0.26,
                    small_size: (0.00254, 0.0095),
                    small_size_is_deq: true,
                    small_sink: 0.00508,
                    grain_density: 10_000.0,
                    ..FinesConfig::default()
                },
                Layout::Sparse | Layout::Dense => FinesConfig::default(),
            },
            terrain_height: 0.0,
        }
    }

    /// Checks every value; the first bad one is the error.
    pub fn validate(&self) -> Result<(), PileError> {
        fn pos(field: &'static str, v: f64) -> Result<(), PileError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(PileError::InvalidConfig {
                    field,
                    value: format!("{v}"),
                    reason: "must be a finite number > 0",
                })
            }
        }
        fn nonneg(field: &'static str, v: f64) -> Result<(), PileError> {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(PileError::InvalidConfig {
                    field,
                    value: format!("{v}"),
                    reason: "must be a finite number >= 0",
                })
            }
        }
        pos("container.width", self.container.width)?;
        pos("container.depth", self.container.depth)?;
        for (field, v) in [
            ("container.width", self.container.width),
            ("container.depth", self.container.depth),
        ] {
            if v > MAX_CONTAINER_M {
                return Err(PileError::InvalidConfig {
                    field,
                    value: format!("{v} m"),
                    reason: CONTAINER_LIMIT,
                });
            }
        }
        pos("container.wall_height", self.container.wall_height)?;
        if !DENSITY_KG_M3.contains(&self.density) {
            return Err(PileError::InvalidConfig {
                field: "density",
                value: format!("{}", self.density),
                reason: DENSITY_LIMIT,
            });
        }
        nonneg("friction", self.friction)?;
        nonneg("restitution", self.restitution)?;
        if self.restitution > 1.0 {
            return Err(PileError::InvalidConfig {
                field: "restitution",
                value: format!("{}", self.restitution),
                reason: "must be in [0, 1]",
            });
        }
        nonneg("linear_damping", self.linear_damping)?;
        nonneg("angular_damping", self.angular_damping)?;
        pos("dt", self.dt)?;
        if self.solver_iterations == 0 {
            return Err(PileError::InvalidConfig {
                field: "solver_iterations",
                value: "0".into(),
                reason: "must be >= 1",
            });
        }
        nonneg("shake.tilt_deg", self.shake.tilt_deg)?;
        if self.shake.tilt_deg >= 90.0 {
            return Err(PileError::InvalidConfig {
                field: "shake.tilt_deg",
                value: format!("{}", self.shake.tilt_deg),
                reason: "must be below 90 degrees",
            });
        }
        if self.shake.count > 0 {
            pos("shake.period_s", self.shake.period_s)?;
        }
        nonneg("drop_time_s", self.drop_time_s)?;
        pos("rest_speed", self.rest_speed)?;
        nonneg("rest_hold_s", self.rest_hold_s)?;
        if self.max_steps == 0 {
            return Err(PileError::InvalidConfig {
                field: "max_steps",
                value: "0".into(),
                reason: "must be >= 1",
            });
        }
        // Past this, the settle certainly runs into its step cap (the shakes run in full, and
        // the pile must then hold still for rest_hold_s; the drop may end early), whose error
        // could only advise raising a cap no config exposes.
        let budget = self.max_steps as f64 * self.dt - self.rest_hold_s;
        if self.shake.count > 0 && f64::from(self.shake.count) * self.shake.period_s > budget {
            let most = (budget / self.shake.period_s).floor().max(0.0);
            return Err(PileError::InvalidConfig {
                field: "shake.count",
                value: format!(
                    "{} (at most {most} shakes of {} s)",
                    self.shake.count, self.shake.period_s
                ),
                reason: "the shakes must end before the settle's step cap, with time left for \
                         the pile to come to rest",
            });
        }
        let f = &self.fines;
        if !(f.porosity.is_finite() && (0.0..1.0).contains(&f.porosity)) {
            return Err(PileError::InvalidConfig {
                field: "fines.porosity",
                value: format!("{}", f.porosity),
                reason: "must be in [0, 1)",
            });
        }
        pos("fines.cell", f.cell)?;
        nonneg("fines.displacement_rms", f.displacement_rms)?;
        if !(1..=4096).contains(&f.displacement_max_wave) {
            return Err(PileError::InvalidConfig {
                field: "fines.displacement_max_wave",
                value: f.displacement_max_wave.to_string(),
                reason: "must be in 1..=4096 waves across the floor",
            });
        }
        if f.displacement_modes > 100_000 {
            return Err(PileError::InvalidConfig {
                field: "fines.displacement_modes",
                value: f.displacement_modes.to_string(),
                reason: "must be at most 100000",
            });
        }
        if f.small_count.0 > f.small_count.1 {
            return Err(PileError::InvalidConfig {
                field: "fines.small_count",
                value: format!("{:?}", f.small_count),
                reason: "min must not exceed max",
            });
        }
        for (field, (lo, hi)) in [
            ("fines.small_size", f.small_size),
            ("fines.grain_size", f.grain_size),
        ] {
            pos(field, lo)?;
            if !(hi.is_finite() && hi >= lo) {
                return Err(PileError::InvalidConfig {
                    field,
                    value: format!("({lo}, {hi})"),
                    reason: "must be 0 < min <= max",
                });
            }
        }
        nonneg("fines.grain_density", f.grain_density)?;
        nonneg("fines.small_sink", f.small_sink)?;
        nonneg("terrain_height", self.terrain_height)?;

        if self.terrain_height >= self.container.wall_height {
            return Err(PileError::InvalidConfig {
                field: "terrain_height",
                value: format!("{}", self.terrain_height),
                reason: "must be below the top of the walls",
            });
        }
        Ok(())
    }
}

/// One coarse particle to place, as the sampler drew it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CoarseInput {
    /// Library shape id.
    pub shape: u32,
    /// Scale applied to the d_eq = 1 mesh, m (so the particle's d_eq is `scale` metres).
    pub scale: f64,
    /// Size the PSD counts it at, m: the sieve size (intermediate Feret dimension b), or in
    /// the `paper` layout the volume-equivalent diameter.
    pub sieve_size: f64,
}

/// What the fines must weigh, from the gradation and the coarse sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinesTarget {
    /// Mass of material passing 9.5 mm, kg.
    pub mass: f64,
    /// The same split by sieve interval: (lower m, upper m, kg).
    pub by_interval: Vec<(f64, f64, f64)>,
}

/// A placed rigid particle (coarse or small).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Particle {
    /// Particle id: coarse particles 1..=N (as in instance masks), small particles continue.
    pub id: u32,
    /// Library shape id.
    pub shape: u32,
    /// Scale of the d_eq = 1 mesh, m (= volume-equivalent diameter).
    pub scale: f64,
    /// Size the scene's PSD counts it at, m: the sieve size (intermediate Feret dimension b),
    /// or in the `paper` layout the volume-equivalent diameter, as the runner sizes stones.
    pub size: f64,
    /// Mass = true mesh volume x density, kg.
    pub mass: f64,
    /// World position of the mesh origin (its centroid), m.
    pub translation: [f64; 3],
    /// Orientation, unit quaternion [x, y, z, w].
    pub rotation: [f64; 4],
}

impl Particle {
    /// A point of the d_eq = 1 library frame in world coordinates, m.
    pub fn to_world(&self, p: [f64; 3]) -> [f64; 3] {
        let s = [p[0] * self.scale, p[1] * self.scale, p[2] * self.scale];
        let r = quat_rotate(self.rotation, s);
        [
            r[0] + self.translation[0],
            r[1] + self.translation[1],
            r[2] + self.translation[2],
        ]
    }

    /// A world point in the d_eq = 1 library frame.
    pub fn to_local(&self, p: [f64; 3]) -> [f64; 3] {
        let d = [
            p[0] - self.translation[0],
            p[1] - self.translation[1],
            p[2] - self.translation[2],
        ];
        let q = self.rotation;
        let r = quat_rotate([-q[0], -q[1], -q[2], q[3]], d);
        [r[0] / self.scale, r[1] / self.scale, r[2] / self.scale]
    }

    /// The particle's render mesh in world coordinates.
    pub fn world_mesh(&self, lib: &Library) -> ballast_mesh::TriMesh {
        let m = &lib.shapes[self.shape as usize].mesh;
        ballast_mesh::TriMesh {
            vertices: m.vertices.iter().map(|&v| self.to_world(v)).collect(),
            triangles: m.triangles.clone(),
        }
    }
}

/// Rotates `v` by the unit quaternion `q` = [x, y, z, w].
pub fn quat_rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let (x, y, z, w) = (q[0], q[1], q[2], q[3]);
    // t = 2 q_vec x v; v' = v + w t + q_vec x t
    let t = [
        2.0 * (y * v[2] - z * v[1]),
        2.0 * (z * v[0] - x * v[2]),
        2.0 * (x * v[1] - y * v[0]),
    ];
    [
        v[0] + w * t[0] + (y * t[2] - z * t[1]),
        v[1] + w * t[1] + (z * t[0] - x * t[2]),
        v[2] + w * t[2] + (x * t[1] - y * t[0]),
    ]
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// How the physics went (deterministic figures: part of the result, unlike [`Timings`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SettleStats {
    /// Steps simulated.
    pub steps: usize,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Fastest particle point (velocity) on the last settle step, m/s. Particles are judged
    /// at rest by not moving over `rest_hold_s`, so this can exceed `rest_speed` by solver
    /// jitter of stones that go nowhere.
    pub final_max_speed: f64,
    /// Largest translation of any particle during the final relaxation (zero gravity, heavy
    /// damping, separating overlaps), m.
    pub relax_max_shift: f64,
    /// Every particle at rest at the end (always true in a returned pile: the cap is an error).
    pub at_rest: bool,
    /// Steps past the cap in which the last few creeping stones (at most 2% of the pile) were
    /// damped; 0 for a pile that came to rest by itself (and then not written).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub damped_steps: usize,
    /// Of those, stones still moving after the damping and frozen where they were.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub forced_to_rest: usize,
}

/// Wall-clock timings, s. Kept apart from the result so determinism checks can ignore them.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Timings {
    /// Coarse release + drop + shake + settle.
    pub settle_s: f64,
    /// Height field and fines height solves.
    pub fines_s: f64,
    /// Small-particle drop.
    pub small_s: f64,
    /// Grain scatter.
    pub grains_s: f64,
}

/// The settled scene: the output of the pile and fines stages.
#[derive(Debug, Clone)]
pub struct Pile {
    /// The container.
    pub container: Container,
    /// Rock density used, kg/m^3.
    pub density: f64,
    /// The coarse particles (> 9.5 mm), ids 1..=N in input order.
    pub particles: Vec<Particle>,
    /// The small particles (2.54-9.5 mm) resting on the fines surface.
    pub small: Vec<Particle>,
    /// The fines surface.
    pub fines: FinesSurface,
    /// The grains scattered on the exposed fines surface.
    pub grains: Grains,
    /// Coarse settle statistics.
    pub coarse_settle: SettleStats,
    /// Small-particle settle statistics.
    pub small_settle: SettleStats,
    /// Mean height of the coarse pile's top surface over the floor (0 where the floor shows), m.
    pub mean_top_height: f64,
    /// Share of the floor covered by coarse particles seen from above.
    pub coverage: f64,
    /// Wall-clock timings.
    pub timings: Timings,
}

impl Pile {
    /// Mass-median sieve size of the coarse particles, m.
    pub fn coarse_d50(&self) -> f64 {
        mass_median(self.particles.iter().map(|p| (p.size, p.mass)))
    }

    /// Total coarse mass, kg.
    pub fn coarse_mass(&self) -> f64 {
        self.particles.iter().map(|p| p.mass).sum()
    }

    /// Realised fines mass (surface + small particles + grains), kg.
    pub fn fines_mass(&self) -> f64 {
        self.fines.realised_solid_volume() * self.density
    }

    /// What the realised PSD is measured from: every discrete particle as (sieve size m, kg)
    /// (coarse, small and grains), and the fines surface's solid mass as (lo m, hi m, kg)
    /// intervals. The surface material has no individual sizes: it is taken to make up,
    /// interval by interval, what the discrete fines lack of the target split
    /// `target.by_interval` (shared in proportion when it is short or long overall).
    pub fn realised_parts(&self, lib: &Library, target: &FinesTarget) -> RealisedParts {
        let mut items: Vec<(f64, f64)> = Vec::new();
        items.extend(self.particles.iter().map(|p| (p.size, p.mass)));
        items.extend(self.small.iter().map(|p| (p.size, p.mass)));
        items.extend(self.grains.size_mass(lib, self.density));
        let surface_mass = self.fines.solid_volume * self.density;
        let mut open: Vec<(f64, f64, f64)> = target
            .by_interval
            .iter()
            .map(|&(lo, hi, m)| {
                let have: f64 = items
                    .iter()
                    .filter(|(s, _)| *s > lo && *s <= hi)
                    .map(|(_, m)| m)
                    .sum();
                (lo, hi, (m - have).max(0.0))
            })
            .collect();
        if open.iter().map(|o| o.2).sum::<f64>() <= 0.0 {
            open = target.by_interval.clone();
        }
        let share: f64 = open.iter().map(|o| o.2).sum();
        let fines = if share > 0.0 {
            open.iter()
                .map(|&(lo, hi, m)| (lo, hi, surface_mass * m / share))
                .collect()
        } else {
            Vec::new()
        };
        (items, fines)
    }
}

/// (sieve size m, kg) of every discrete particle, and (lo m, hi m, kg) fines intervals.
pub type RealisedParts = (Vec<(f64, f64)>, Vec<(f64, f64, f64)>);

/// Mass-weighted median of (size, mass) pairs.
pub fn mass_median(items: impl Iterator<Item = (f64, f64)>) -> f64 {
    let mut v: Vec<(f64, f64)> = items.collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = v.iter().map(|x| x.1).sum();
    let mut acc = 0.0;
    for (s, m) in &v {
        acc += m;
        if acc >= 0.5 * total {
            return *s;
        }
    }
    v.last().map(|x| x.0).unwrap_or(0.0)
}

/// Builds the pile: release, drop, shake and settle the coarse particles; solve the fines
/// height; drop the small particles; re-solve; scatter grains.
///
/// `key` identifies the scene (seed, scene index); each stage derives its own streams from it.
/// Runs on the calling rayon pool (use `ThreadPool::install` to choose the thread count; the
/// result does not depend on it).
pub fn build_pile(
    lib: &Library,
    coarse: &[CoarseInput],
    fines_target: &FinesTarget,
    cfg: &PileConfig,
    key: SeedKey,
) -> Result<Pile, PileError> {
    cfg.validate()?;
    if coarse.is_empty() {
        return Err(PileError::NoCoarse);
    }
    if lib.shapes.is_empty() {
        return Err(PileError::InvalidConfig {
            field: "library",
            value: "0 shapes".into(),
            reason: "the particle library must hold at least one shape",
        });
    }
    if !(fines_target.mass.is_finite() && fines_target.mass >= 0.0) {
        return Err(PileError::InvalidConfig {
            field: "fines_mass",
            value: format!("{}", fines_target.mass),
            reason: "must be a finite mass >= 0 kg",
        });
    }
    for (i, c) in coarse.iter().enumerate() {
        if c.shape as usize >= lib.shapes.len() {
            return Err(PileError::UnknownShape {
                particle: i,
                shape: c.shape,
                len: lib.shapes.len(),
            });
        }
        if !(c.scale.is_finite() && c.scale > 0.0) {
            return Err(PileError::BadScale {
                particle: i,
                scale: c.scale,
            });
        }
    }
    let shapes = physics::ShapeCache::new(lib)?;

    let t0 = Instant::now();
    let bodies: Vec<release::Spec> = coarse
        .iter()
        .map(|c| release::Spec {
            shape: c.shape,
            scale: c.scale,
            radius: shapes.radius[c.shape as usize] * c.scale,
        })
        .collect();
    let terrain = (cfg.terrain_height > 0.0).then(|| {
        Terrain::random(
            cfg.container.width,
            cfg.container.depth,
            cfg.terrain_height,
            key,
        )
    });
    let spawn = release::release(&bodies, &cfg.container, cfg.terrain_height, key)?;
    let median_scale = {
        let mut s: Vec<f64> = coarse.iter().map(|c| c.scale).collect();
        s.sort_by(f64::total_cmp);
        s[s.len() / 2]
    };
    let dyn_bodies: Vec<physics::BodyInit> = coarse
        .iter()
        .zip(&spawn)
        .map(|(c, &(t, r))| physics::BodyInit {
            shape: c.shape,
            scale: c.scale,
            mass: lib.shapes[c.shape as usize].morphology.volume * c.scale.powi(3) * cfg.density,
            translation: t,
            rotation: r,
        })
        .collect();
    let sim = physics::SimSetup {
        container: cfg.container,
        length_unit: median_scale,
        dt: cfg.dt,
        solver_iterations: cfg.solver_iterations,
        friction: cfg.friction,
        restitution: cfg.restitution,
        linear_damping: cfg.linear_damping,
        angular_damping: cfg.angular_damping,
        shake: cfg.shake,
        drop_time_s: cfg.drop_time_s,
        rest_speed: cfg.rest_speed,
        rest_hold_s: cfg.rest_hold_s,
        max_steps: cfg.max_steps,
        stage: "coarse pile",
        shake_azimuth0: key_rng(key, "shake", 0).range(0.0, std::f64::consts::TAU),
        relax: true,
    };
    let terrain_field = terrain.as_ref().map(|t| physics::SurfaceField {
        solid: true,
        ..fines::surface_field(&cfg.container, TERRAIN_CELL, &|x, y| t.at(x, y))
    });
    let (poses, coarse_settle) =
        physics::simulate(&shapes, &dyn_bodies, &[], terrain_field.as_ref(), &sim)?;
    let particles: Vec<Particle> = coarse
        .iter()
        .zip(&dyn_bodies)
        .zip(&poses)
        .enumerate()
        .map(|(i, ((c, b), &(t, r)))| Particle {
            id: i as u32 + 1,
            shape: c.shape,
            scale: c.scale,
            size: c.sieve_size,
            mass: b.mass,
            translation: t,
            rotation: r,
        })
        .collect();
    let settle_s = t0.elapsed().as_secs_f64();

    let out = fines::build_fines(
        lib,
        &shapes,
        &particles,
        fines_target,
        cfg,
        key,
        median_scale,
        terrain,
    )?;
    let mut timings = out.timings;
    timings.settle_s = settle_s;
    Ok(Pile {
        container: cfg.container,
        density: cfg.density,
        particles,
        small: out.small,
        fines: out.surface,
        grains: out.grains,
        coarse_settle,
        small_settle: out.small_settle,
        mean_top_height: out.mean_top_height,
        coverage: out.coverage,
        timings,
    })
}

/// Grid of the terrain collider, m: its finest octave spans an eighth of the floor, so 1 cm
/// columns follow it to a millimetre or two, and the smallest rock (9.5 mm) spans one.
const TERRAIN_CELL: f64 = 0.01;

/// A random stream for (`key`'s seed and scene, `stage`, `item`).
pub(crate) fn key_rng(key: SeedKey, stage: &'static str, item: u64) -> ballast_core::Rng {
    SeedKey { stage, item, ..key }.rng()
}
