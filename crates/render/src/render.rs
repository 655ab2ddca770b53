//! The top-level entry points: prepare a scene once, render it from a camera under lightings.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use glam::{Vec3, Vec3A};
use rayon::prelude::*;

use crate::accel::height_field::HeightFieldAccel;
use crate::accel::{Accel, Backend, InstanceRecord, TwoLevelBvh};
use crate::camera::Camera;
use crate::film::Film;
use crate::integrator::{trace_sample, PathSettings};
use crate::light::{LightSetup, LightingSpec};
use crate::material::PreparedMaterial;
use crate::passes::{render_passes, Passes};
use crate::sampler::PixelSampler;
use crate::scene::RenderScene;
use crate::{RenderError, Result};

/// A scene with its acceleration structure built and its textures loaded; reusable for any
/// number of cameras and lightings.
pub struct PreparedScene {
    accel: Box<dyn Accel>,
    backend: Backend,
    materials: Vec<PreparedMaterial>,
}

impl PreparedScene {
    /// Validates `scene` and builds the two-level BVH: one BLAS per library shape and one for the
    /// floor plane (z = 0; just below the fines when there are fines, for oblique views past the
    /// field's edge), a TLAS over all instances and grains, and the fines height field, traced
    /// by its own grid walk ([`crate::accel::height_field`]). The backend is
    /// [`Backend::from_env`]'s (environment `BALLAST_ACCEL`).
    pub fn build(scene: &RenderScene) -> Result<Self> {
        Self::build_with(scene, Backend::from_env()?)
    }

    /// As [`PreparedScene::build`], traced with `backend`.
    pub fn build_with(scene: &RenderScene, backend: Backend) -> Result<Self> {
        scene.validate()?;
        let mut shapes: Vec<Vec<[Vec3A; 3]>> = scene
            .shapes
            .iter()
            .map(|s| {
                s.triangles
                    .iter()
                    .map(|t| t.map(|i| Vec3A::from(s.vertices[i as usize])))
                    .collect()
            })
            .collect();
        let mut records: Vec<InstanceRecord> =
            Vec::with_capacity(scene.instances.len() + scene.grains.len() + 2);
        for i in &scene.instances {
            records.push(InstanceRecord {
                rotation: normalised(i.transform.rotation),
                translation: i.transform.translation,
                scale: i.transform.scale,
                shape: i.shape,
                particle_id: i.particle_id,
                material: i.material,
            });
        }
        for g in &scene.grains {
            records.push(InstanceRecord {
                rotation: normalised(g.transform.rotation),
                translation: g.transform.translation,
                scale: g.transform.scale,
                shape: g.shape,
                particle_id: 0,
                material: g.material,
            });
        }
        let half = 1.5 * scene.container.size[0].max(scene.container.size[1]);
        let floor_z = if scene.fines.is_some() { -1e-4 } else { 0.0 };
        let (a, b, c, d) = (
            Vec3A::new(-half, -half, floor_z),
            Vec3A::new(half, -half, floor_z),
            Vec3A::new(half, half, floor_z),
            Vec3A::new(-half, half, floor_z),
        );
        shapes.push(vec![[a, b, c], [a, c, d]]);
        records.push(InstanceRecord {
            rotation: [0.0, 0.0, 0.0, 1.0],
            translation: [0.0; 3],
            scale: 1.0,
            shape: shapes.len() as u32 - 1,
            particle_id: 0,
            material: scene.floor_material,
        });
        let height_field = scene.fines.as_ref().map(|h| {
            let rec = InstanceRecord {
                rotation: [0.0, 0.0, 0.0, 1.0],
                translation: [0.0; 3],
                scale: 1.0,
                shape: u32::MAX,
                particle_id: 0,
                material: h.material,
            };
            (HeightFieldAccel::new(h), rec)
        });
        let accel: Box<dyn Accel> = match backend {
            Backend::Obvhs => Box::new(TwoLevelBvh::build(&shapes, records, height_field)),
            #[cfg(feature = "embree")]
            Backend::Embree => {
                // Particles and the floor become Embree instances; the grains, possibly
                // millions, one instance array (see `accel::embree`).
                let mut records = records;
                let floor = records.pop().expect("the floor record is last");
                let grains = records.split_off(scene.instances.len());
                records.push(floor);
                Box::new(crate::accel::embree::EmbreeAccel::build(
                    &shapes,
                    records,
                    grains,
                    height_field,
                )?)
            }
            #[cfg(not(feature = "embree"))]
            Backend::Embree => return Err(Backend::no_embree()),
        };
        Ok(PreparedScene {
            accel,
            backend,
            materials: PreparedMaterial::prepare_all(&scene.materials)?,
        })
    }

    /// The acceleration structure.
    pub fn accel(&self) -> &dyn Accel {
        self.accel.as_ref()
    }

    /// The backend the acceleration structure was built with.
    pub fn backend(&self) -> Backend {
        self.backend
    }

    /// The prepared materials, indexed like [`RenderScene::materials`].
    pub fn materials(&self) -> &[PreparedMaterial] {
        &self.materials
    }
}

fn normalised(q: [f32; 4]) -> [f32; 4] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    q.map(|x| x / n)
}

/// Sampling settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderSettings {
    /// Samples per pixel (>= 1).
    pub spp: u32,
    /// Seed of the per-pixel sampler (use a SeedKey-derived value per scene and view).
    pub seed: u64,
    /// Path-length controls.
    pub path: PathSettings,
    /// Worker threads; 0 = rayon's default. The image does not depend on it.
    pub threads: usize,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            spp: 16,
            seed: 0,
            path: PathSettings::default(),
            threads: 0,
        }
    }
}

/// Counters of one render.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RenderStats {
    /// Rays cast for the RGB images (camera, bounce and shadow rays; passes excluded).
    pub rays: u64,
    /// Wall-clock seconds of the RGB images.
    pub seconds: f64,
    /// Wall-clock seconds of the passes.
    pub pass_seconds: f64,
    /// Camera samples traced (pixels x spp; shared by all lightings).
    pub samples: u64,
}

/// What [`render`] produces.
pub struct RenderOutput {
    /// One film per lighting, in the order given, with its lighting label.
    pub images: Vec<(String, Film)>,
    /// Exact instance id, depth and normal passes.
    pub passes: Passes,
    /// Counters.
    pub stats: RenderStats,
}

/// Renders `lightings` of `scene` from `camera` (see [`crate::integrator`] for how lightings
/// share paths) plus the exact passes.
pub fn render(
    scene: &PreparedScene,
    camera: &Camera,
    lightings: &[LightingSpec],
    settings: &RenderSettings,
) -> Result<RenderOutput> {
    let setups = lightings
        .iter()
        .map(LightSetup::build)
        .collect::<Result<Vec<_>>>()?;
    render_setups(scene, camera, &setups, settings)
}

/// As [`render`], with lightings already built (avoids reloading HDR files per view).
pub fn render_setups(
    scene: &PreparedScene,
    camera: &Camera,
    lights: &[LightSetup],
    settings: &RenderSettings,
) -> Result<RenderOutput> {
    if settings.spp == 0 {
        return Err(RenderError::InvalidSetting("spp must be >= 1".into()));
    }
    if camera.width == 0 || camera.height == 0 {
        return Err(RenderError::InvalidSetting(format!(
            "image size {} x {} is empty",
            camera.width, camera.height
        )));
    }
    if lights.is_empty() {
        return Err(RenderError::InvalidSetting("no lighting given".into()));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(settings.threads)
        .build()
        .map_err(|e| RenderError::InvalidSetting(format!("thread pool: {e}")))?;
    let (w, h) = (camera.width as usize, camera.height as usize);
    let nl = lights.len();
    let rays = AtomicU64::new(0);
    let t0 = Instant::now();
    // Rows are independent; each pixel's value depends only on (seed, pixel, sample), and the
    // samples of a pixel are summed in order, so the result is the same for any thread count.
    let rows: Vec<Vec<Vec3>> = pool.install(|| {
        (0..h)
            .into_par_iter()
            .map(|y| {
                let mut row = vec![Vec3::ZERO; w * nl];
                let mut acc = vec![Vec3::ZERO; nl];
                let mut row_rays = 0u64;
                for x in 0..w {
                    let pixel = (y * w + x) as u64;
                    acc.iter_mut().for_each(|a| *a = Vec3::ZERO);
                    for s in 0..settings.spp {
                        let mut smp = PixelSampler::new(settings.seed, pixel, s, settings.spp);
                        let [jx, jy] = smp.get_2d();
                        let (ray, _) = camera
                            .generate_ray(x as f64 + jx as f64 - 0.5, y as f64 + jy as f64 - 0.5);
                        row_rays +=
                            trace_sample(scene, lights, ray, &mut smp, &settings.path, &mut acc);
                    }
                    for k in 0..nl {
                        row[x * nl + k] = acc[k] / settings.spp as f32;
                    }
                }
                rays.fetch_add(row_rays, Ordering::Relaxed);
                row
            })
            .collect()
    });
    let seconds = t0.elapsed().as_secs_f64();
    let mut images: Vec<(String, Film)> = lights
        .iter()
        .map(|l| {
            (
                l.name.clone(),
                Film::new(camera.width, camera.height, l.horizontal_irradiance()),
            )
        })
        .collect();
    for (y, row) in rows.iter().enumerate() {
        for x in 0..w {
            for (k, img) in images.iter_mut().enumerate() {
                img.1.pixels[y * w + x] = row[x * nl + k];
            }
        }
    }
    let t1 = Instant::now();
    let passes = pool.install(|| render_passes(scene, camera));
    let pass_seconds = t1.elapsed().as_secs_f64();
    Ok(RenderOutput {
        images,
        passes,
        stats: RenderStats {
            rays: rays.into_inner(),
            seconds,
            pass_seconds,
            samples: (w * h) as u64 * settings.spp as u64,
        },
    })
}
