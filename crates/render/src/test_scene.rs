//! Procedural test scenes for the tests, the benchmark and the CLI's `--demo` scene: faceted
//! "crushed" rocks (convex polyhedra cut by random planes, sampled on an icosphere) dropped
//! without physics onto the floor of a container, optionally over a displaced fines field.
//! Not a substitute for the pile stage: rocks may overlap one another.

use ballast_core::SeedKey;
use glam::{Quat, Vec3A};

use crate::material::{Look, Material, RockLook};
use crate::scene::{Container, Grain, HeightField, Instance, RenderScene, ShapeMesh, Transform};

/// A cube of side `side` standing on the floor of a `floor` x `floor` container, floor and
/// cube of albedo 0.5: the scene of the shadow and convergence tests.
pub fn cube_on_floor(floor: f32, side: f32) -> RenderScene {
    RenderScene {
        container: Container {
            size: [floor, floor],
            wall_height: 2.0,
        },
        shapes: vec![cube_mesh()],
        instances: vec![Instance {
            shape: 0,
            transform: Transform {
                rotation: [0.0, 0.0, 0.0, 1.0],
                translation: [0.0, 0.0, side / 2.0],
                scale: side,
            },
            particle_id: 1,
            material: 0,
        }],
        fines: None,
        grains: vec![],
        materials: vec![Material::constant([0.5; 3], 0.0)],
        floor_material: 0,
    }
}

/// A unit cube centred on the origin (side 1), 12 outward-wound triangles.
pub fn cube_mesh() -> ShapeMesh {
    let v: Vec<[f32; 3]> = (0..8)
        .map(|k| {
            [
                if k & 1 == 0 { -0.5 } else { 0.5 },
                if k & 2 == 0 { -0.5 } else { 0.5 },
                if k & 4 == 0 { -0.5 } else { 0.5 },
            ]
        })
        .collect();
    let t = vec![
        [0, 2, 3],
        [0, 3, 1], // -z
        [4, 5, 7],
        [4, 7, 6], // +z
        [0, 1, 5],
        [0, 5, 4], // -y
        [2, 6, 7],
        [2, 7, 3], // +y
        [0, 4, 6],
        [0, 6, 2], // -x
        [1, 3, 7],
        [1, 7, 5], // +x
    ];
    ShapeMesh {
        vertices: v,
        triangles: t,
    }
}

/// An icosphere of radius 1 with `subdiv` subdivisions (20 * 4^subdiv triangles).
pub fn icosphere(subdiv: u32) -> ShapeMesh {
    let p = (1.0 + 5f32.sqrt()) / 2.0;
    let mut v: Vec<Vec3A> = [
        [-1.0, p, 0.0],
        [1.0, p, 0.0],
        [-1.0, -p, 0.0],
        [1.0, -p, 0.0],
        [0.0, -1.0, p],
        [0.0, 1.0, p],
        [0.0, -1.0, -p],
        [0.0, 1.0, -p],
        [p, 0.0, -1.0],
        [p, 0.0, 1.0],
        [-p, 0.0, -1.0],
        [-p, 0.0, 1.0],
    ]
    .iter()
    .map(|a| Vec3A::from(*a).normalize())
    .collect();
    let mut t: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdiv {
        let mut mid = std::collections::HashMap::new();
        let mut m = |a: u32, b: u32, v: &mut Vec<Vec3A>| -> u32 {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                v.push(((v[a as usize] + v[b as usize]) * 0.5).normalize());
                v.len() as u32 - 1
            })
        };
        let mut nt = Vec::with_capacity(t.len() * 4);
        for [a, b, c] in t {
            let (ab, bc, ca) = (m(a, b, &mut v), m(b, c, &mut v), m(c, a, &mut v));
            nt.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        t = nt;
    }
    ShapeMesh {
        vertices: v.iter().map(|x| x.to_array()).collect(),
        triangles: t,
    }
}

/// A faceted rock of about unit diameter: the icosphere's directions pushed to the surface of a
/// random convex polyhedron (an ellipsoid cut by 14 random planes).
pub fn rock_mesh(key: SeedKey) -> ShapeMesh {
    faceted_mesh(key, 2)
}

/// A faceted rock on an icosphere of `subdiv` subdivisions (0 = 20 triangles, for grains).
pub fn faceted_mesh(key: SeedKey, subdiv: u32) -> ShapeMesh {
    let mut rng = key.rng();
    let axes = Vec3A::new(
        0.5,
        rng.range(0.35, 0.5) as f32,
        rng.range(0.25, 0.42) as f32,
    );
    let planes: Vec<(Vec3A, f32)> = (0..14)
        .map(|_| {
            let n = Vec3A::from(rng.unit_vector().map(|x| x as f32));
            // Support of the ellipsoid in direction n, cut a little inside it.
            let support = (n * axes).length();
            (n, support * rng.range(0.78, 0.97) as f32)
        })
        .collect();
    let mut m = icosphere(subdiv);
    for v in &mut m.vertices {
        let d = Vec3A::from(*v);
        let mut r = (d / axes).length().recip();
        for (n, off) in &planes {
            let c = d.dot(*n);
            if c > 1e-3 {
                r = r.min(off / c);
            }
        }
        *v = (d * r).to_array();
    }
    m
}

/// A scene of `n_rocks` rocks (sizes log-uniform in 9.5–63 mm) on a container floor of `size`
/// metres, 24 distinct shapes shared by all rocks, the four lab rock looks with texture mixing
/// r = 0.15, particle ids 1..=n, and with `fines` a 200 x 200 displaced fines field (soil look).
pub fn rock_scene(n_rocks: usize, size: f32, fines: bool, seed: u64) -> RenderScene {
    let key = SeedKey::new(seed, 0, "render-test-scene");
    let shapes: Vec<ShapeMesh> = (0..24)
        .map(|k| rock_mesh(key.item(1_000_000 + k)))
        .collect();
    let looks = [
        RockLook::Limestone,
        RockLook::Quartzite,
        RockLook::Basalt,
        RockLook::Granite,
    ];
    let mut materials: Vec<Material> = looks
        .iter()
        .map(|l| Material {
            coarse: Look::Procedural(*l),
            mix_r: 0.15,
            ..Material::default()
        })
        .collect();
    materials.push(Material {
        coarse: Look::Procedural(RockLook::FinesSoil),
        bump: 0.5,
        ..Material::default()
    });
    let floor = materials.len() as u32 - 1;
    let instances = (0..n_rocks)
        .map(|i| {
            let mut rng = key.item(i as u64).rng();
            let shape = rng.index(shapes.len()) as u32;
            let d =
                (9.5e-3f64.ln() + rng.uniform() * (63e-3f64.ln() - 9.5e-3f64.ln())).exp() as f32;
            let q = Quat::from_array(rng.rotation().map(|x| x as f32)).normalize();
            let min_z = shapes[shape as usize]
                .vertices
                .iter()
                .map(|v| q.mul_vec3a(Vec3A::from(*v)).z)
                .fold(f32::INFINITY, f32::min);
            let half = size / 2.0 - d / 2.0;
            let x = rng.range(-half as f64, half as f64) as f32;
            let y = rng.range(-half as f64, half as f64) as f32;
            Instance {
                shape,
                transform: Transform {
                    rotation: q.to_array(),
                    translation: [x, y, -min_z * d + 0.002],
                    scale: d,
                },
                particle_id: i as u32 + 1,
                material: rng.index(looks.len()) as u32,
            }
        })
        .collect();
    let fines = fines.then(|| {
        let n = 200u32;
        let cell = size / (n - 1) as f32;
        let heights = (0..n * n)
            .map(|k| {
                let p = Vec3A::new((k % n) as f32 * cell, (k / n) as f32 * cell, 0.0);
                0.002 + 0.004 * crate::material::noise::fbm(p * 40.0, 4, seed as u32)
            })
            .collect();
        HeightField {
            origin: [-size / 2.0, -size / 2.0],
            cell,
            nx: n,
            ny: n,
            heights,
            material: floor,
        }
    });
    RenderScene {
        container: Container {
            size: [size, size],
            wall_height: 2.0,
        },
        shapes,
        instances,
        fines,
        grains: Vec::new(),
        materials,
        floor_material: floor,
    }
}

/// Scatters `n` very small grains (0.76–2.54 mm, paper Fig. 4i) over the fines surface of
/// `scene` (or the floor), as instances of 4 shared 20-triangle grain shapes with the fines
/// material; heights follow the fines field at the grain's (x, y).
pub fn scatter_grains(scene: &mut RenderScene, n: usize, seed: u64) {
    let key = SeedKey::new(seed, 0, "render-test-grains");
    let first = scene.shapes.len() as u32;
    for k in 0..4 {
        scene.shapes.push(faceted_mesh(key.item(u64::MAX - k), 0));
    }
    let material = scene
        .fines
        .as_ref()
        .map_or(scene.floor_material, |f| f.material);
    let [sx, sy] = scene.container.size;
    let height = |x: f32, y: f32| -> f32 {
        let Some(h) = &scene.fines else { return 0.0 };
        let i = (((x - h.origin[0]) / h.cell).round().max(0.0) as usize).min(h.nx as usize - 1);
        let j = (((y - h.origin[1]) / h.cell).round().max(0.0) as usize).min(h.ny as usize - 1);
        h.heights[j * h.nx as usize + i]
    };
    let grains: Vec<Grain> = (0..n)
        .map(|i| {
            let mut rng = key.item(i as u64).rng();
            let d = rng.range(0.76e-3, 2.54e-3) as f32;
            let x = rng.range(-0.5, 0.5) as f32 * sx;
            let y = rng.range(-0.5, 0.5) as f32 * sy;
            let q = Quat::from_array(rng.rotation().map(|v| v as f32)).normalize();
            Grain {
                shape: first + rng.index(4) as u32,
                transform: Transform {
                    rotation: q.to_array(),
                    translation: [x, y, height(x, y) + 0.2 * d],
                    scale: d,
                },
                material,
            }
        })
        .collect();
    scene.grains.extend(grains);
}

/// What the white-furnace test measures: a scene of albedo-1 objects under a uniform sky of
/// radiance 1 must render 1 everywhere, whatever the backend.
#[derive(Debug, Clone, Copy)]
pub struct Furnace {
    /// Mean radiance over the image.
    pub mean: glam::Vec3,
    /// Pixels off 1 by more than 10% in some channel.
    pub far: usize,
    /// Pixels in the image.
    pub pixels: usize,
    /// Pixels that see an object (so the test is about more than the sky).
    pub object_pixels: usize,
}

impl Furnace {
    /// The furnace test's verdict: mean within 1% of white, at most 2% of pixels off by more
    /// than 10%, and objects in view (so the test is about more than the sky).
    pub fn check(&self) -> Result<(), String> {
        if (self.mean - glam::Vec3::ONE).abs().max_element() >= 0.01 {
            return Err(format!("mean radiance {}, expected 1", self.mean));
        }
        if self.object_pixels <= 20 {
            return Err(format!("only {} pixels see an object", self.object_pixels));
        }
        if self.far > self.pixels / 50 {
            return Err(format!(
                "{} of {} pixels off by > 10%",
                self.far, self.pixels
            ));
        }
        Ok(())
    }
}

/// Renders `prepared` from a 20 x 20 top-down camera over `container` under a uniform white
/// sky at `spp` with `seed`, with paths long enough to carry the whole energy, and measures how
/// far it is from white.
pub fn white_furnace(
    prepared: &crate::PreparedScene,
    container: &Container,
    spp: u32,
    seed: u64,
) -> Result<Furnace, crate::RenderError> {
    let cam = crate::camera::Camera::top_down_pinhole(container, 20, 20, 40.0);
    let st = crate::RenderSettings {
        spp,
        seed,
        path: crate::integrator::PathSettings {
            max_depth: 200,
            rr_depth: 4,
        },
        threads: 2,
        adaptive: None,
        guides: false,
    };
    let out = crate::render(
        prepared,
        &cam,
        &[crate::light::LightingSpec::Uniform { radiance: [1.0; 3] }],
        &st,
    )?;
    let film = &out.images[0].1;
    Ok(Furnace {
        mean: film.mean(),
        far: film
            .pixels
            .iter()
            .filter(|p| (**p - glam::Vec3::ONE).abs().max_element() > 0.1)
            .count(),
        pixels: film.pixels.len(),
        object_pixels: out.passes.instance.iter().filter(|&&i| i > 0).count(),
    })
}

/// The denoiser's test case ([`crate::denoise`], its CPU and GPU tests): 30 rocks with 300
/// grains on fines, lit by the sun and by a clear sky alone, seen through a 40 x 40 window of a
/// 240 px top camera, fine enough that stones span tens of pixels as in a real scene (a 0.4 mm
/// pixel at the paper camera), not a thumbnail whose pixels each hold an edge.
pub struct DenoiseCase {
    /// The scene.
    pub scene: RenderScene,
    /// The camera.
    pub camera: crate::camera::Camera,
    /// The window of the camera that is rendered.
    pub window: crate::PixelRect,
    /// Sun, then shade.
    pub lightings: Vec<crate::light::LightingSpec>,
}

/// See [`DenoiseCase`].
pub fn denoise_case() -> DenoiseCase {
    let mut scene = rock_scene(30, 0.3, true, 4);
    scatter_grains(&mut scene, 300, 4);
    let camera = crate::camera::Camera::top_down_pinhole(&scene.container, 240, 240, 40.0);
    DenoiseCase {
        scene,
        camera,
        window: crate::PixelRect {
            x0: 100,
            y0: 100,
            width: 40,
            height: 40,
        },
        lightings: vec![
            crate::light::LightingSpec::default_sun(),
            crate::light::LightingSpec::Shade { turbidity: 3.0 },
        ],
    }
}

/// Checks denoised images `clean` of `raw` against `reference` (one per lighting of
/// `setups`): relMSE below 0.8x the raw image's under a sun and 0.5x under a sky alone (on the
/// CPU, [`denoise_case`] at 8 spp measured sun 0.0019 against 0.0027, shade 0.0038 against
/// 0.0150: the sun image's error is mostly its sharp shadow edges and bump shading, which the
/// guides keep, so it gains least), and means within 3% of the reference beyond the raw
/// image's own offset (denoising moves light around, it does not make or lose it). Returns
/// the relMSE pairs (raw, denoised), or what failed.
pub fn check_denoised(
    setups: &[crate::light::LightSetup],
    raw: &[crate::film::Film],
    clean: &[crate::film::Film],
    reference: &[crate::film::Film],
) -> Result<Vec<(f64, f64)>, String> {
    let mut errors = Vec::new();
    for (k, l) in setups.iter().enumerate() {
        let name = &l.name;
        let (r, raw, dn) = (&reference[k], &raw[k], &clean[k]);
        let err = |f| crate::quality::rel_mse(f, r).map_err(|e| format!("{name}: {e}"));
        let (e_raw, e_dn) = (err(raw)?, err(dn)?);
        let bound = if l.sun.is_some() { 0.8 } else { 0.5 };
        if e_dn >= bound * e_raw {
            return Err(format!(
                "{name}: relMSE {e_dn:.5} denoised against {e_raw:.5} raw"
            ));
        }
        let (m_raw, m_dn, m_ref) = (raw.mean(), dn.mean(), r.mean());
        for c in 0..3 {
            if (m_dn[c] - m_ref[c]).abs() >= 0.03 * m_ref[c] + (m_raw[c] - m_ref[c]).abs() {
                return Err(format!(
                    "{name}: mean {m_dn} denoised, {m_raw} raw, {m_ref} reference"
                ));
            }
        }
        errors.push((e_raw, e_dn));
    }
    Ok(errors)
}

/// The adaptive-sampling case ([`crate::Adaptive`], its CPU and GPU tests): a 6 cm cube on a
/// 0.4 m plane of albedo 0.5 under a sun alone at 35 degrees, 2 W/m^2, seen by a 40 x 40 top
/// camera: the lit plane is converged after its first samples, the cube's shadow edge (sun
/// visibility that changes across a pixel) never. Returns the scene, camera, lighting and the
/// lit plane's radiance.
pub fn shadow_edge_case() -> (
    RenderScene,
    crate::camera::Camera,
    crate::light::LightingSpec,
    f32,
) {
    let scene = cube_on_floor(0.4, 0.06);
    let camera = crate::camera::Camera::top_down_pinhole(&scene.container, 40, 40, 40.0);
    let (elevation, irradiance) = (35.0f32, 2.0);
    let sun = crate::light::LightingSpec::SunOnly {
        elevation_deg: elevation,
        azimuth_deg: 20.0,
        irradiance,
    };
    let lit = 0.5 / std::f32::consts::PI * irradiance * elevation.to_radians().sin();
    (scene, camera, sun, lit)
}

/// Checks an adaptive render of [`shadow_edge_case`] (`lit`: its lit radiance) with batches
/// of `min_spp`: at least 95% of the fully lit plane's pixels stopped by `2 min_spp` samples (one
/// sun sample already says what every sample will; only light bounced off the cube differs), and
/// the shadow-edge pixels (part of the pixel in the sun) took at least `8 min_spp` on average.
/// Returns (flat pixels, edge pixels, the edge's mean samples), or what failed.
pub fn check_adaptive_stops(
    out: &crate::RenderOutput,
    lit: f32,
    min_spp: u32,
) -> Result<(usize, usize, f64), String> {
    let img = &out.images[0].1;
    let (mut flat, mut flat_early, mut edge, mut edge_spp) = (0usize, 0usize, 0usize, 0u64);
    for (k, p) in img.pixels.iter().enumerate() {
        if out.passes.instance[k] != 0 {
            continue; // the cube itself
        }
        let n = out.samples_per_pixel[k];
        let r = p.x / lit;
        if (r - 1.0).abs() < 0.01 {
            flat += 1;
            flat_early += (n <= 2 * min_spp) as usize;
        } else if (0.1..0.9).contains(&r) {
            edge += 1;
            edge_spp += n as u64;
        }
    }
    if flat <= 800 || edge < 10 {
        return Err(format!("{flat} flat lit pixels, {edge} edge pixels"));
    }
    if (flat_early as f64) < 0.95 * flat as f64 {
        return Err(format!(
            "{flat_early} of {flat} flat lit pixels stopped by {} samples",
            2 * min_spp
        ));
    }
    let edge_mean = edge_spp as f64 / edge as f64;
    if edge_mean < 8.0 * min_spp as f64 {
        return Err(format!(
            "shadow-edge pixels took {edge_mean:.1} samples on average"
        ));
    }
    Ok((flat, edge, edge_mean))
}
