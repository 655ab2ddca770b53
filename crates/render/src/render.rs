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

/// Adaptive sampling: every pixel takes at least `min_spp` samples and stops, at most at
/// [`RenderSettings::spp`], once its own samples say it has converged.
///
/// The test after a batch: for every lighting and channel, the pixel's exposed value (radiance
/// times the image's exposure, [`crate::tonemap::exposure`], so an up-facing white surface in
/// full light reads 1.2 whatever the lighting's scale) has sample mean m and sample variance s²
/// over n samples; the estimated squared error of the pixel is (s² / n) / (m² + 0.01), the
/// per-pixel term of the relative MSE the quality benchmark measures
/// ([`crate::quality::rel_mse`]). The pixel stops once the square root of that, averaged over
/// channels, is below `threshold` for every lighting. The decision uses nothing but the pixel's
/// own samples, which depend only on (seed, pixel, sample), so the image is the same at any
/// thread count, window or shard layout. The test follows every `min_spp` samples, and the
/// samples come from [`PixelSampler::progressive`] in batches of `min_spp`, so a pixel stops
/// on a stratified set of points whatever its count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Adaptive {
    /// Estimated relative standard error of the pixel at which it stops (> 0).
    pub threshold: f32,
    /// Samples before the first test and between tests (>= 2).
    pub min_spp: u32,
}

/// Sampling settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderSettings {
    /// Samples per pixel (>= 1); with adaptive sampling, the most a pixel takes.
    pub spp: u32,
    /// Seed of the per-pixel sampler (use a SeedKey-derived value per scene and view).
    pub seed: u64,
    /// Path-length controls.
    pub path: PathSettings,
    /// Worker threads; 0 = rayon's default. The image does not depend on it.
    pub threads: usize,
    /// Adaptive sampling; `None` = every pixel takes `spp` samples.
    pub adaptive: Option<Adaptive>,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            spp: 16,
            seed: 0,
            path: PathSettings::default(),
            threads: 0,
            adaptive: None,
        }
    }
}

impl RenderSettings {
    /// Checks the sample counts and the adaptive settings.
    pub fn validate(&self) -> Result<()> {
        if self.spp == 0 {
            return Err(RenderError::InvalidSetting("spp must be >= 1".into()));
        }
        if let Some(a) = self.adaptive {
            if !(a.threshold > 0.0 && a.threshold.is_finite()) {
                return Err(RenderError::InvalidSetting(format!(
                    "noise threshold {} must be a positive number",
                    a.threshold
                )));
            }
            if a.min_spp < 2 {
                return Err(RenderError::InvalidSetting(format!(
                    "adaptive minimum spp {} must be >= 2 (a variance needs two samples)",
                    a.min_spp
                )));
            }
        }
        Ok(())
    }
}

/// Counters of one render.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RenderStats {
    /// Rays cast for the RGB images (camera, bounce and shadow rays; passes excluded).
    pub rays: u64,
    /// Wall-clock seconds of the RGB images.
    pub seconds: f64,
    /// Wall-clock seconds of the passes.
    pub pass_seconds: f64,
    /// Camera samples traced (the sum of every pixel's samples; shared by all lightings).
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
    /// Samples each pixel took, row-major (all equal to `spp` without adaptive sampling).
    pub samples_per_pixel: Vec<u32>,
}

/// A rectangle of a camera's pixels: columns `x0..x0 + width`, rows `y0..y0 + height`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelRect {
    /// First column.
    pub x0: u32,
    /// First row.
    pub y0: u32,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
}

/// The RGB images of a window of a camera ([`render_window`]).
pub struct WindowOutput {
    /// One film per lighting, the window's size, in the order given.
    pub films: Vec<Film>,
    /// Samples each pixel of the window took, row-major.
    pub samples_per_pixel: Vec<u32>,
    /// Rays cast.
    pub rays: u64,
    /// Camera samples traced (sum over the window's pixels).
    pub samples: u64,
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

fn check_inputs(camera: &Camera, lights: &[LightSetup], settings: &RenderSettings) -> Result<()> {
    settings.validate()?;
    if camera.width == 0 || camera.height == 0 {
        return Err(RenderError::InvalidSetting(format!(
            "image size {} x {} is empty",
            camera.width, camera.height
        )));
    }
    if lights.is_empty() {
        return Err(RenderError::InvalidSetting("no lighting given".into()));
    }
    Ok(())
}

fn pool(settings: &RenderSettings) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(settings.threads)
        .build()
        .map_err(|e| RenderError::InvalidSetting(format!("thread pool: {e}")))
}

/// As [`render`], with lightings already built (avoids reloading HDR files per view).
pub fn render_setups(
    scene: &PreparedScene,
    camera: &Camera,
    lights: &[LightSetup],
    settings: &RenderSettings,
) -> Result<RenderOutput> {
    check_inputs(camera, lights, settings)?;
    let pool = pool(settings)?;
    let full = PixelRect {
        x0: 0,
        y0: 0,
        width: camera.width,
        height: camera.height,
    };
    let t0 = Instant::now();
    let win = pool.install(|| trace_rect(scene, camera, lights, settings, full));
    let seconds = t0.elapsed().as_secs_f64();
    let images = lights
        .iter()
        .map(|l| l.name.clone())
        .zip(win.films)
        .collect();
    let t1 = Instant::now();
    let passes = pool.install(|| render_passes(scene, camera));
    let pass_seconds = t1.elapsed().as_secs_f64();
    Ok(RenderOutput {
        images,
        passes,
        stats: RenderStats {
            rays: win.rays,
            seconds,
            pass_seconds,
            samples: win.samples,
        },
        samples_per_pixel: win.samples_per_pixel,
    })
}

/// The RGB images of the pixels `rect` of `camera`, no passes. Every pixel is exactly the pixel
/// of the same position in the whole-camera render ([`render_setups`]): windows are how the
/// quality benchmark affords high-spp references of full-resolution cameras.
pub fn render_window(
    scene: &PreparedScene,
    camera: &Camera,
    lights: &[LightSetup],
    settings: &RenderSettings,
    rect: PixelRect,
) -> Result<WindowOutput> {
    check_inputs(camera, lights, settings)?;
    let inside = rect.width > 0
        && rect.height > 0
        && rect
            .x0
            .checked_add(rect.width)
            .is_some_and(|x| x <= camera.width)
        && rect
            .y0
            .checked_add(rect.height)
            .is_some_and(|y| y <= camera.height);
    if !inside {
        return Err(RenderError::InvalidSetting(format!(
            "window {rect:?} is empty or not inside the {} x {} image",
            camera.width, camera.height
        )));
    }
    let pool = pool(settings)?;
    Ok(pool.install(|| trace_rect(scene, camera, lights, settings, rect)))
}

/// Per-pixel running sums of one pixel's samples, for the adaptive test.
struct PixelMoments {
    sum: Vec<[f64; 3]>,
    sum_sq: Vec<[f64; 3]>,
}

impl PixelMoments {
    fn new(nl: usize) -> Self {
        PixelMoments {
            sum: vec![[0.0; 3]; nl],
            sum_sq: vec![[0.0; 3]; nl],
        }
    }

    fn clear(&mut self) {
        self.sum.iter_mut().for_each(|s| *s = [0.0; 3]);
        self.sum_sq.iter_mut().for_each(|s| *s = [0.0; 3]);
    }

    fn add(&mut self, sample: &[Vec3], exposure: &[f32]) {
        for (k, v) in sample.iter().enumerate() {
            for c in 0..3 {
                let x = (v[c] * exposure[k]) as f64;
                self.sum[k][c] += x;
                self.sum_sq[k][c] += x * x;
            }
        }
    }

    /// Whether every lighting's estimated relative standard error after `n` samples is below
    /// `threshold` (see [`Adaptive`]).
    fn converged(&self, n: u32, threshold: f32) -> bool {
        let n = n as f64;
        let t2 = threshold as f64 * threshold as f64;
        self.sum.iter().zip(&self.sum_sq).all(|(s, q)| {
            let mut e = 0.0;
            for c in 0..3 {
                let m = s[c] / n;
                let var = ((q[c] - n * m * m) / (n - 1.0)).max(0.0);
                e += (var / n) / (m * m + crate::quality::REL_MSE_EPSILON);
            }
            e / 3.0 < t2
        })
    }
}

/// Traces the RGB samples of `rect` (inside the caller's rayon pool).
fn trace_rect(
    scene: &PreparedScene,
    camera: &Camera,
    lights: &[LightSetup],
    settings: &RenderSettings,
    rect: PixelRect,
) -> WindowOutput {
    let (w, h) = (rect.width as usize, rect.height as usize);
    let nl = lights.len();
    let exposure: Vec<f32> = lights
        .iter()
        .map(|l| crate::tonemap::exposure(l.horizontal_irradiance(), 0.0))
        .collect();
    let rays = AtomicU64::new(0);
    // Rows are independent; each pixel's value depends only on (seed, pixel, sample), its
    // samples are summed in order, and the adaptive stop looks at nothing but them, so the
    // result is the same for any thread count.
    let rows: Vec<(Vec<Vec3>, Vec<u32>)> = (0..h)
        .into_par_iter()
        .map(|ry| {
            let y = rect.y0 as usize + ry;
            let mut row = vec![Vec3::ZERO; w * nl];
            let mut counts = vec![0u32; w];
            let mut acc = vec![Vec3::ZERO; nl];
            let mut one = vec![Vec3::ZERO; nl];
            let mut moments = PixelMoments::new(nl);
            let mut row_rays = 0u64;
            for rx in 0..w {
                let x = rect.x0 as usize + rx;
                let pixel = (y * camera.width as usize + x) as u64;
                acc.iter_mut().for_each(|a| *a = Vec3::ZERO);
                moments.clear();
                let mut n = 0u32;
                while n < settings.spp {
                    let mut smp = match settings.adaptive {
                        None => PixelSampler::new(settings.seed, pixel, n, settings.spp),
                        Some(a) => PixelSampler::progressive(settings.seed, pixel, n, a.min_spp),
                    };
                    let [jx, jy] = smp.get_2d();
                    let (ray, _) =
                        camera.generate_ray(x as f64 + jx as f64 - 0.5, y as f64 + jy as f64 - 0.5);
                    one.iter_mut().for_each(|a| *a = Vec3::ZERO);
                    row_rays +=
                        trace_sample(scene, lights, ray, &mut smp, &settings.path, &mut one);
                    for (a, v) in acc.iter_mut().zip(&one) {
                        *a += *v;
                    }
                    n += 1;
                    if let Some(ad) = settings.adaptive {
                        moments.add(&one, &exposure);
                        if n.is_multiple_of(ad.min_spp) && moments.converged(n, ad.threshold) {
                            break;
                        }
                    }
                }
                counts[rx] = n;
                for k in 0..nl {
                    row[rx * nl + k] = acc[k] / n as f32;
                }
            }
            rays.fetch_add(row_rays, Ordering::Relaxed);
            (row, counts)
        })
        .collect();
    let mut films: Vec<Film> = lights
        .iter()
        .map(|l| Film::new(rect.width, rect.height, l.horizontal_irradiance()))
        .collect();
    let mut samples_per_pixel = Vec::with_capacity(w * h);
    for (y, (row, counts)) in rows.iter().enumerate() {
        for x in 0..w {
            for (k, img) in films.iter_mut().enumerate() {
                img.pixels[y * w + x] = row[x * nl + k];
            }
        }
        samples_per_pixel.extend_from_slice(counts);
    }
    WindowOutput {
        films,
        samples: samples_per_pixel.iter().map(|&n| n as u64).sum(),
        samples_per_pixel,
        rays: rays.into_inner(),
    }
}
