//! The fines stage: surface height from the volume balance, procedural displacement, small
//! particles dropped on the surface, grains scattered on it.
//!
//! Volume balance (DESIGN.md, paper Eq. 4): the solid volume of fines V_f (the mass passing
//! 9.5 mm that the gradation requires for the placed coarse mass, over the rock density) equals
//! (1 - n) V_hf + V_small + V_grains, where V_hf is the void between the floor and the displaced
//! surface z = max(0, h_f + D(x, y)) outside every particle, n the fines porosity, and V_small,
//! V_grains the solid volumes of the small particles and grains (they are fines too). V_hf is a
//! sum over a [`Columns`] height field; h_f is found by bisection (V_hf is monotone in h_f).
//!
//! Displacement: D(x, y) = sum_m a_m sin(2 pi (kx_m u + ky_m v) + phi_m) with u, v the
//! position across the container in [0, 1] and integer wave numbers (not both zero), so every
//! mode has exactly zero mean over the floor (and over the cell centres of the grid, for wave
//! numbers below the grid size): the displacement moves fines around, it adds or removes none.
//! Amplitudes fall as 1/|k| and are scaled to the configured RMS. Because the balance is solved
//! with D included, the volume holds to the grid's accuracy even where the surface meets the
//! floor or passes through particles.

use crate::columns::Columns;
use crate::grains::{Grain, Grains};
use crate::physics::{self, BodyInit, ShapeCache, SimSetup, SurfaceField};
use crate::release::place_spheres;
use crate::terrain::Terrain;
use crate::{key_rng, FinesTarget, Particle, PileConfig, PileError, SettleStats, Shake, Timings};
use ballast_core::SeedKey;
use ballast_mesh::TriMesh;
use ballast_shapes::Library;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// One sinusoidal displacement mode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DisplacementMode {
    /// Whole waves across the container width (x).
    pub kx: i32,
    /// Whole waves across the container depth (y).
    pub ky: i32,
    /// Amplitude, m.
    pub amplitude: f64,
    /// Phase, rad.
    pub phase: f64,
}

/// The zero-mean procedural displacement of the fines surface (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Displacement {
    /// Container width the wave numbers refer to, m.
    pub width: f64,
    /// Container depth the wave numbers refer to, m.
    pub depth: f64,
    /// The modes.
    pub modes: Vec<DisplacementMode>,
}

impl Displacement {
    /// Draws `n` modes with RMS amplitude `rms` for a `width` x `depth` floor, wave numbers
    /// in `-max_wave..max_wave` along each axis.
    pub fn random(width: f64, depth: f64, n: u32, rms: f64, max_wave: u32, key: SeedKey) -> Self {
        let mut rng = key_rng(key, "fines-displacement", 0);
        let mut modes = Vec::new();
        let span = 2 * u64::from(max_wave.max(1));
        let half = max_wave.max(1) as i32;
        for _ in 0..n {
            let (kx, ky) = loop {
                let kx = rng.int_range(0, span) as i32 - half;
                let ky = rng.int_range(0, span) as i32 - half;
                if kx != 0 || ky != 0 {
                    break (kx, ky);
                }
            };
            let k = ((kx * kx + ky * ky) as f64).sqrt();
            modes.push(DisplacementMode {
                kx,
                ky,
                amplitude: 1.0 / k,
                phase: rng.range(0.0, std::f64::consts::TAU),
            });
        }
        // RMS of a sum of sines with distinct or equal frequencies: use the sampled field's RMS
        // for the scale so "rms" is what a user measures.
        let mut d = Displacement {
            width,
            depth,
            modes,
        };
        let probe = 64;
        let mut s2 = 0.0;
        for j in 0..probe {
            for i in 0..probe {
                let x = -width / 2.0 + (i as f64 + 0.5) * width / probe as f64;
                let y = -depth / 2.0 + (j as f64 + 0.5) * depth / probe as f64;
                s2 += d.at(x, y).powi(2);
            }
        }
        let cur = (s2 / (probe * probe) as f64).sqrt();
        let f = if cur > 0.0 { rms / cur } else { 0.0 };
        for m in &mut d.modes {
            m.amplitude *= f;
        }
        d
    }

    /// D(x, y), m.
    pub fn at(&self, x: f64, y: f64) -> f64 {
        let u = (x + self.width / 2.0) / self.width;
        let v = (y + self.depth / 2.0) / self.depth;
        self.modes
            .iter()
            .map(|m| {
                m.amplitude
                    * (std::f64::consts::TAU * (m.kx as f64 * u + m.ky as f64 * v) + m.phase).sin()
            })
            .sum()
    }
}

/// The fines surface and its volume balance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinesSurface {
    /// Porosity n of the fines.
    pub porosity: f64,
    /// Final surface height h_f (the surface is max(0, h_f + D(x, y))), m. Negative when there
    /// are so few fines that they only show where the displacement lifts the surface above the
    /// floor (clean gradations in the sparse paper layout).
    pub height: f64,
    /// h_f before the small particles and grains were taken out of the balance, m.
    pub initial_height: f64,
    /// The displacement D.
    pub displacement: Displacement,
    /// Height-field cell used for the volume integral, m.
    pub cell: f64,
    /// Solid volume of fines the gradation requires, V_f, m^3.
    pub target_solid_volume: f64,
    /// Void under the surface outside every particle, V_hf, m^3.
    pub void_volume: f64,
    /// Solid volume of the surface material, (1 - n) V_hf, m^3.
    pub solid_volume: f64,
    /// Solid volume of the small particles, m^3.
    pub small_volume: f64,
    /// Solid volume of the grains, m^3.
    pub grain_volume: f64,
    /// Share of the floor where the fines surface is exposed (no particle above it).
    pub exposed_fraction: f64,
    /// Share of the coarse particles' volume below the fines surface.
    pub buried_fraction: f64,
    /// The base terrain the fines fill from (none: the flat floor).
    #[serde(default)]
    pub terrain: Option<Terrain>,
}

impl FinesSurface {
    /// Surface height at (x, y), m: the fines, or the terrain where it rises above them.
    pub fn surface_at(&self, x: f64, y: f64) -> f64 {
        (self.height + self.displacement.at(x, y)).max(self.base_at(x, y))
    }

    /// Height of what the fines lie on at (x, y), m: the terrain, or the floor (0).
    pub fn base_at(&self, x: f64, y: f64) -> f64 {
        self.terrain.as_ref().map_or(0.0, |t| t.at(x, y))
    }

    /// Realised solid volume of all fines (surface + small particles + grains), m^3.
    pub fn realised_solid_volume(&self) -> f64 {
        self.solid_volume + self.small_volume + self.grain_volume
    }

    /// Relative error of the volume balance: realised / required - 1.
    pub fn balance_error(&self) -> f64 {
        if self.target_solid_volume > 0.0 {
            self.realised_solid_volume() / self.target_solid_volume - 1.0
        } else {
            self.realised_solid_volume()
        }
    }
}

/// The displacement at every cell centre of `cols`.
pub fn displacement_grid(cols: &Columns, d: &Displacement) -> Vec<f64> {
    let mut out = vec![0.0; cols.nx * cols.ny];
    out.par_chunks_mut(cols.nx)
        .enumerate()
        .for_each(|(j, row)| {
            for (i, v) in row.iter_mut().enumerate() {
                let (x, y) = cols.centre(i, j);
                *v = d.at(x, y);
            }
        });
    out
}

/// The base (terrain height, or 0 without one) at every cell centre of `cols`.
pub fn base_grid(cols: &Columns, terrain: Option<&Terrain>) -> Vec<f64> {
    let mut out = vec![0.0; cols.nx * cols.ny];
    if let Some(t) = terrain {
        for j in 0..cols.ny {
            for i in 0..cols.nx {
                let (x, y) = cols.centre(i, j);
                out[cols.index(i, j)] = t.at(x, y);
            }
        }
    }
    out
}

/// Void volume V_hf between the base `base[c]` and the surface max(base[c], h + disp[c])
/// outside all solids, m^3. Summed in fixed-size chunks so the result does not depend on the
/// thread count.
pub fn void_volume(cols: &Columns, disp: &[f64], base: &[f64], h: f64) -> f64 {
    let parts: Vec<f64> = (0..cols.nx * cols.ny)
        .collect::<Vec<_>>()
        .par_chunks(4096)
        .map(|cs| {
            cs.iter()
                .map(|&c| {
                    let b = base[c];
                    let s = (h + disp[c]).max(b);
                    if b > 0.0 {
                        s - b - (cols.occupied_below(c, s) - cols.occupied_below(c, b))
                    } else {
                        s - cols.occupied_below(c, s)
                    }
                })
                .sum::<f64>()
        })
        .collect();
    parts.iter().sum::<f64>() * cols.cell_area()
}

/// Solves (1 - n) V_hf(h) = `solid` for h by bisection.
fn solve_height(
    cols: &Columns,
    disp: &[f64],
    base: &[f64],
    porosity: f64,
    solid: f64,
    cfg: &PileConfig,
) -> Result<(f64, f64), PileError> {
    let dmax = disp.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
    let mut lo = -dmax - 1e-6;
    let mut hi = cfg.container.wall_height;
    let cap = (1.0 - porosity) * void_volume(cols, disp, base, hi);
    if solid > cap {
        let c = cfg.container;
        return Err(PileError::ContainerFull {
            width: c.width,
            depth: c.depth,
            wall_height: c.wall_height,
            what: format!("{solid:.4} m^3 of fines solids"),
            reason: format!("the void up to the top of the walls holds only {cap:.4} m^3"),
        });
    }
    if solid <= 0.0 {
        return Ok((lo, 0.0));
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if (1.0 - porosity) * void_volume(cols, disp, base, mid) < solid {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-9 {
            break;
        }
    }
    let h = 0.5 * (lo + hi);
    Ok((h, void_volume(cols, disp, base, h)))
}

/// A collider height field over the container on a grid of about `cell` m, from `height`.
pub(crate) fn surface_field(
    c: &crate::Container,
    cell: f64,
    height: &(dyn Fn(f64, f64) -> f64 + Sync),
) -> SurfaceField {
    let nxv = (c.width / cell).round() as usize + 1;
    let nyv = (c.depth / cell).round() as usize + 1;
    let mut heights = vec![0.0; nxv * nyv];
    heights
        .par_chunks_mut(nxv)
        .enumerate()
        .for_each(|(j, row)| {
            let y = -c.depth / 2.0 + j as f64 * c.depth / (nyv - 1) as f64;
            for (i, h) in row.iter_mut().enumerate() {
                let x = -c.width / 2.0 + i as f64 * c.width / (nxv - 1) as f64;
                *h = height(x, y);
            }
        });
    SurfaceField {
        nx: nxv,
        ny: nyv,
        heights,
        solid: false,
    }
}

/// World-space render meshes of particles.
pub(crate) fn world_meshes(lib: &Library, ps: &[Particle]) -> Vec<TriMesh> {
    ps.par_iter().map(|p| p.world_mesh(lib)).collect()
}

pub(crate) struct FinesOut {
    pub surface: FinesSurface,
    pub small: Vec<Particle>,
    pub grains: Grains,
    pub small_settle: SettleStats,
    pub mean_top_height: f64,
    pub coverage: f64,
    pub timings: Timings,
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn build_fines(
    lib: &Library,
    shapes: &ShapeCache,
    coarse: &[Particle],
    target: &FinesTarget,
    cfg: &PileConfig,
    key: SeedKey,
    coarse_median_scale: f64,
    terrain: Option<Terrain>,
) -> Result<FinesOut, PileError> {
    let fc = &cfg.fines;
    let c = cfg.container;
    let t0 = Instant::now();
    let coarse_meshes = world_meshes(lib, coarse);
    let coarse_cols = Columns::over_floor(c.width, c.depth, fc.cell, &coarse_meshes);
    let coverage = coarse_cols.coverage();
    let mean_top_height = coarse_cols.mean_top();
    let displacement = Displacement::random(
        c.width,
        c.depth,
        fc.displacement_modes,
        fc.displacement_rms,
        fc.displacement_max_wave,
        key,
    );
    let disp = displacement_grid(&coarse_cols, &displacement);
    let base = base_grid(&coarse_cols, terrain.as_ref());
    let base_at = |x: f64, y: f64| terrain.as_ref().map_or(0.0, |t| t.at(x, y));
    let v_f = target.mass / cfg.density;
    let (h0, _) = solve_height(&coarse_cols, &disp, &base, fc.porosity, v_f, cfg)?;
    let fines_s1 = t0.elapsed().as_secs_f64();

    // Small particles (2.54-9.5 mm, uniform sizes) dropped on the surface.
    let t1 = Instant::now();
    let mut rng = key_rng(key, "small", 0);
    let n_small = rng.int_range(fc.small_count.0 as u64, fc.small_count.1 as u64) as usize;
    let mut small_specs: Vec<(u32, f64, f64, f64)> = Vec::with_capacity(n_small); // shape, size, scale, mass
    let mut v_small = 0.0;
    // What each sieve interval of the target still holds, kg. The small particles and the
    // grains are fines of their own sizes: neither may put more in an interval than the
    // gradation holds there, since the surface material can only make up what they lack
    // (`Pile::realised_parts`), never take back a surplus. Without a split (a bare mass) only
    // the half-budget cap below applies.
    let mut room = target.by_interval.clone();
    for _ in 0..n_small {
        let shape = rng.index(lib.shapes.len()) as u32;
        let drawn = rng.range(fc.small_size.0, fc.small_size.1);
        let m = &lib.shapes[shape as usize].morphology;
        let (size, scale) = if fc.small_size_is_deq {
            // The layout measures every stone by its volume-equivalent diameter (the coarse
            // ones too), so the realised PSD has one measure: a flat stone's b above 9.5 mm
            // does not make it coarse, as it does not in the runner.
            (drawn, drawn)
        } else {
            (drawn, drawn / m.b)
        };
        let vol = m.volume * scale.powi(3);
        // Small particles are fines: never let them take more than half the fines budget
        // (only bites for nearly clean gradations in a small container).
        if v_small + vol > 0.5 * v_f {
            break;
        }
        let mass = vol * cfg.density;
        if !room.is_empty() {
            match room.iter_mut().find(|r| size > r.0 && size <= r.1) {
                Some(r) if r.2 >= mass => r.2 -= mass,
                // Its interval is full (or the gradation has none at this size): a stone of
                // another size may still fit, so draw on rather than stop.
                _ => continue,
            }
        }
        v_small += vol;
        small_specs.push((shape, size, scale, mass));
    }
    let surface0 = |x: f64, y: f64| (h0 + displacement.at(x, y)).max(base_at(x, y));
    let radii: Vec<f64> = small_specs
        .iter()
        .map(|s| shapes.radius[s.0 as usize] * s.2)
        .collect();
    let cols = &coarse_cols;
    let local_top = |x: f64, y: f64, r: f64| -> f64 {
        // Highest coarse solid or fines surface within the particle's footprint.
        let i0 = (((x - r - cols.x0) / cols.cell).floor().max(0.0)) as usize;
        let i1 = (((x + r - cols.x0) / cols.cell).floor() as usize).min(cols.nx - 1);
        let j0 = (((y - r - cols.y0) / cols.cell).floor().max(0.0)) as usize;
        let j1 = (((y + r - cols.y0) / cols.cell).floor() as usize).min(cols.ny - 1);
        let mut top = surface0(x, y) + fc.displacement_rms * 4.0;
        for j in j0..=j1 {
            for i in i0..=i1 {
                top = top.max(cols.top(cols.index(i, j)));
            }
        }
        top
    };
    let small_pos = place_spheres(&radii, &c, &local_top, key, "small-release")?;
    let small_init: Vec<BodyInit> = small_specs
        .iter()
        .zip(&small_pos)
        .enumerate()
        .map(|(k, (s, &p))| BodyInit {
            shape: s.0,
            scale: s.2,
            mass: s.3,
            translation: p,
            rotation: key_rng(key, "small-rotation", k as u64).rotation(),
        })
        .collect();
    let fixed: Vec<BodyInit> = coarse
        .iter()
        .map(|p| BodyInit {
            shape: p.shape,
            scale: p.scale,
            mass: p.mass,
            translation: p.translation,
            rotation: p.rotation,
        })
        .collect();
    // The surface as a collider on a grid of at least 4 mm: its displacement has wavelengths
    // of an eighth of the container and more, and a finer mesh only slows the contacts.
    // The fines part of it lowered by `small_sink` while they fall (never below the base).
    let hf_cell = (0.5 * fc.small_size.0).max(fc.cell).max(0.004);
    let field = surface_field(&c, hf_cell, &|x, y| {
        (h0 + displacement.at(x, y) - fc.small_sink).max(base_at(x, y))
    });
    let mut sorted: Vec<f64> = small_specs.iter().map(|s| s.2).collect();
    sorted.sort_by(f64::total_cmp);
    let small_lu = sorted
        .get(sorted.len() / 2)
        .copied()
        .unwrap_or(coarse_median_scale);
    let setup = SimSetup {
        container: c,
        length_unit: small_lu,
        dt: cfg.dt / 2.0,
        solver_iterations: cfg.solver_iterations,
        friction: cfg.friction,
        restitution: cfg.restitution,
        linear_damping: cfg.linear_damping,
        angular_damping: cfg.angular_damping,
        shake: Shake {
            count: 0,
            tilt_deg: 0.0,
            period_s: 0.0,
        },
        drop_time_s: 0.0,
        rest_speed: cfg.rest_speed,
        rest_hold_s: cfg.rest_hold_s,
        max_steps: cfg.max_steps,
        stage: "small particles",
        shake_azimuth0: 0.0,
        // Small particles settle into the fines surface they rest on; separating them from it
        // in zero gravity would only lift them off it.
        relax: false,
    };
    let (small_poses, small_settle) = if small_init.is_empty() {
        (
            Vec::new(),
            SettleStats {
                steps: 0,
                sim_time_s: 0.0,
                final_max_speed: 0.0,
                relax_max_shift: 0.0,
                at_rest: true,
                damped_steps: 0,
                forced_to_rest: 0,
            },
        )
    } else {
        physics::simulate(shapes, &small_init, &fixed, Some(&field), &setup)?
    };
    let first_id = coarse.len() as u32 + 1;
    let small: Vec<Particle> = small_specs
        .iter()
        .zip(&small_poses)
        .enumerate()
        .map(|(k, (s, &(t, r)))| Particle {
            id: first_id + k as u32,
            shape: s.0,
            scale: s.2,
            size: s.1,
            mass: s.3,
            translation: t,
            rotation: r,
        })
        .collect();
    let small_s = t1.elapsed().as_secs_f64();

    // Re-solve with the small particles in the height field and in the balance, then scatter
    // grains and take their volume out too (a few fixed-point rounds: their number follows the
    // exposed area, which follows the height).
    let t2 = Instant::now();
    let mut all_meshes = coarse_meshes;
    all_meshes.extend(world_meshes(lib, &small));
    let all_cols = Columns::over_floor(c.width, c.depth, fc.cell, &all_meshes);
    let grain_band = grain_mass_cap(&room, fc.grain_size.0, fc.grain_size.1) / cfg.density;
    let mut v_grain = 0.0;
    let mut grains;
    let mut h;
    let mut void;
    let mut rounds = 0;
    loop {
        let (hh, vv) = solve_height(
            &all_cols,
            &disp,
            &base,
            fc.porosity,
            (v_f - v_small - v_grain).max(0.0),
            cfg,
        )?;
        h = hh;
        void = vv;
        // Grains are fines of their own sizes: never more than the gradation holds between
        // their smallest and largest size (so the PSD still holds), nor half the fines left.
        let budget = (0.5 * (v_f - v_small).max(0.0)).min(grain_band);
        let surf = |x: f64, y: f64| (h + displacement.at(x, y)).max(base_at(x, y));
        grains = scatter_grains(lib, &all_cols, &disp, &base, &surf, h, fc, budget, key);
        let vg = grains.solid_volume(lib);
        rounds += 1;
        let converged = (vg - v_grain).abs() <= 1e-4 * v_f.max(1e-12);
        v_grain = vg;
        if converged || rounds >= 6 {
            break;
        }
    }
    // Final balance from the final height and grains.
    let solid = (1.0 - fc.porosity) * void;
    let n = all_cols.nx * all_cols.ny;
    let exposed = (0..n)
        .filter(|&k| all_cols.top(k) <= (h + disp[k]).max(base[k]))
        .count() as f64
        / n as f64;
    let (mut below, mut total) = (0.0, 0.0);
    for (k, &d) in disp.iter().enumerate().take(n) {
        let s = (h + d).max(base[k]);
        below += coarse_cols.occupied_below(k, s);
        total += coarse_cols.occupied_below(k, f64::INFINITY);
    }
    let surface = FinesSurface {
        porosity: fc.porosity,
        height: h,
        initial_height: h0,
        displacement,
        cell: all_cols.cell,
        target_solid_volume: v_f,
        void_volume: void,
        solid_volume: solid,
        small_volume: v_small,
        grain_volume: v_grain,
        exposed_fraction: exposed,
        buried_fraction: if total > 0.0 { below / total } else { 0.0 },
        terrain,
    };
    let grains_s = t2.elapsed().as_secs_f64();
    Ok(FinesOut {
        surface,
        small,
        grains,
        small_settle,
        mean_top_height,
        coverage,
        timings: Timings {
            settle_s: 0.0,
            fines_s: fines_s1,
            small_s,
            grains_s,
        },
    })
}

/// Most grain mass (kg) the intervals `room` (lo m, hi m, kg left) take with grain sizes
/// uniform in [`lo`, `hi`] (m): in every interval the grains' share (mass goes as size^3, so
/// the share of [x, y] is (y^4 - x^4) / (hi^4 - lo^4)) must not exceed that interval's mass
/// within the band (interpolated in log(size), as the gradation is).
fn grain_mass_cap(room: &[(f64, f64, f64)], lo: f64, hi: f64) -> f64 {
    if hi <= lo {
        return 0.0;
    }
    let mut cap = f64::INFINITY;
    let mut covered = 0.0;
    for &(a, b, m) in room {
        let (x, y) = (lo.max(a), hi.min(b));
        if y <= x || a <= 0.0 {
            continue;
        }
        let share = (y.powi(4) - x.powi(4)) / (hi.powi(4) - lo.powi(4));
        covered += share;
        let have = m * (y / x).ln() / (b / a).ln();
        cap = cap.min(have / share);
    }
    // Sizes outside every target interval have no room at all.
    if covered < 1.0 - 1e-9 || !cap.is_finite() {
        return 0.0;
    }
    cap
}

/// Grains on every exposed cell (no solid above the surface there): per cell floor(lambda)
/// plus one with probability frac(lambda), lambda = density x cell area, the density lowered if
/// needed to stay within `max_grains` and within `volume_budget` m^3 of solids. One random
/// stream per grid row, rows concatenated in order: deterministic for any thread count.
#[allow(clippy::too_many_arguments)]
fn scatter_grains(
    lib: &Library,
    cols: &Columns,
    disp: &[f64],
    base: &[f64],
    surface: &(dyn Fn(f64, f64) -> f64 + Sync),
    h: f64,
    fc: &crate::FinesConfig,
    volume_budget: f64,
    key: SeedKey,
) -> Grains {
    let exposed: Vec<bool> = (0..cols.nx * cols.ny)
        .map(|k| cols.top(k) <= (h + disp[k]).max(base[k]))
        .collect();
    let exposed_area = exposed.iter().filter(|&&e| e).count() as f64 * cols.cell_area();
    // Mean grain volume: sizes uniform in [lo, hi], shapes uniform over the library.
    let (lo, hi) = fc.grain_size;
    let mean_d3 = if hi > lo {
        (hi.powi(4) - lo.powi(4)) / (4.0 * (hi - lo))
    } else {
        lo.powi(3)
    };
    let shape_k: f64 = lib
        .shapes
        .iter()
        .map(|s| s.morphology.volume / s.morphology.b.powi(3))
        .sum::<f64>()
        / lib.shapes.len() as f64;
    let mean_vol = shape_k * mean_d3;
    let mut density = fc.grain_density;
    if exposed_area > 0.0 {
        density = density.min(fc.max_grains as f64 / exposed_area);
        if mean_vol > 0.0 {
            density = density.min(volume_budget / mean_vol / exposed_area);
        }
    }
    let lambda = density.max(0.0) * cols.cell_area();
    let rows: Vec<Vec<Grain>> = (0..cols.ny)
        .into_par_iter()
        .map(|j| {
            let mut rng = key_rng(key, "grains", j as u64);
            let mut out = Vec::new();
            for i in 0..cols.nx {
                let k = cols.index(i, j);
                if !exposed[k] {
                    continue;
                }
                let n = lambda.floor() as usize + usize::from(rng.uniform() < lambda.fract());
                let (cx, cy) = cols.centre(i, j);
                for _ in 0..n {
                    let x = cx + (rng.uniform() - 0.5) * cols.cell;
                    let y = cy + (rng.uniform() - 0.5) * cols.cell;
                    let z = surface(x, y);
                    let q = rng.rotation();
                    let size = rng.range(lo, hi);
                    let shape = rng.index(lib.shapes.len()) as u32;
                    out.push(Grain::new([x, y, z], q, size, shape));
                }
            }
            out
        })
        .collect();
    let mut items: Vec<Grain> = rows.into_iter().flatten().collect();
    items.truncate(fc.max_grains);
    Grains { items }
}
