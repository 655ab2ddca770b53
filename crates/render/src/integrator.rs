//! Unidirectional path tracing with next-event estimation and multiple importance sampling.
//!
//! **Several lightings per path.** Everything a path does except light sampling is independent
//! of the lighting: camera ray, hits, textures, BSDF-sampled bounces and Russian roulette
//! (decided on the throughput, which holds only albedos). So each sample traces *one* path and,
//! at every vertex, does next-event estimation for *every* requested lighting (a sun shadow ray
//! and an environment shadow ray each), accumulating into one film per lighting. Rendering k
//! lightings costs one path plus 2k shadow rays per vertex instead of k full paths: for the
//! usual sun / overcast / shade set about half the rays of separate renders. Each lighting's
//! image is still an unbiased estimator on its own.
//!
//! **MIS.** Sun and environment are separate lights; each is estimated with two strategies,
//! light sampling and BSDF sampling, combined with the power heuristic (Veach 1997). At each
//! vertex one of the two lights is chosen for the shadow ray with probability proportional to
//! its irradiance share ([`LightSetup::sun_probability`]); the light-sampling densities in the
//! weights include that selection probability.

use glam::{Vec3, Vec3A};

use crate::accel::{Hit, Ray};
use crate::light::envmap::EnvDir;
use crate::light::LightSetup;
use crate::material::bsdf::{Frame, OrenNayar};
use crate::render::PreparedScene;
use crate::sampler::PixelSampler;

/// Path-length controls.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSettings {
    /// Maximum number of surface interactions per path.
    pub max_depth: u32,
    /// Depth from which Russian roulette may end a path.
    pub rr_depth: u32,
}

impl Default for PathSettings {
    fn default() -> Self {
        PathSettings {
            max_depth: 6,
            rr_depth: 2,
        }
    }
}

/// A shaded surface point (world frame).
#[derive(Debug, Clone, Copy)]
pub struct Surface {
    /// Position, metres.
    pub p: Vec3A,
    /// Geometric normal, unit, facing the incoming ray.
    pub ng: Vec3A,
    /// Shading normal, unit, same side as `ng`.
    pub ns: Vec3A,
    /// Albedo.
    pub albedo: Vec3,
    /// Oren–Nayar σ.
    pub roughness: f32,
    /// Instance-pass id.
    pub particle_id: u32,
    /// Weight of the fines texture in the albedo ([`crate::material::ShadePoint::fines_cover`]).
    pub fines_cover: f32,
}

#[inline]
fn power_heuristic(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 > 0.0 {
        a2 / (a2 + b2)
    } else {
        0.0
    }
}

/// Geometric normal (world, unit, facing -`dir`) of a hit and its instance id: cheap, no shading.
pub fn hit_normal(scene: &PreparedScene, hit: &Hit, dir: Vec3A) -> (Vec3A, u32) {
    let acc = scene.accel();
    let inst = acc.instance(hit.instance);
    let [a, b, c] = acc.triangle(hit.instance, hit.triangle);
    let n = inst.dir_to_world((b - a).cross(c - a).normalize_or_zero());
    let n = if n.dot(dir) > 0.0 { -n } else { n };
    (n, inst.particle_id)
}

/// Shades hit `hit` of `ray`.
pub fn surface(scene: &PreparedScene, hit: &Hit, ray: &Ray) -> Surface {
    let acc = scene.accel();
    let inst = acc.instance(hit.instance);
    let [a, b, c] = acc.triangle(hit.instance, hit.triangle);
    let mut n_obj = (b - a).cross(c - a).normalize_or_zero();
    let p = ray.origin + ray.dir * hit.t;
    let q = inst.quat();
    let local_dir = q.conjugate().mul_vec3a(ray.dir);
    if n_obj.dot(local_dir) > 0.0 {
        n_obj = -n_obj;
    }
    let p_obj = q.conjugate().mul_vec3a(p - Vec3A::from(inst.translation));
    let seed = inst.translation.iter().fold(0x2545_f491u32, |h, x| {
        (h ^ x.to_bits()).wrapping_mul(0x0100_0193)
    });
    let mat = &scene.materials()[inst.material as usize];
    let ng = inst.dir_to_world(n_obj);
    let sp = mat.shade(p_obj, n_obj, ng.z, p.z, seed);
    Surface {
        p,
        ng,
        ns: inst.dir_to_world(sp.normal),
        albedo: sp.albedo,
        roughness: mat.roughness,
        particle_id: inst.particle_id,
        fines_cover: sp.fines_cover,
    }
}

/// Offsets a ray origin off the surface along the geometric normal (scene scale ~1 m).
#[inline]
fn spawn(p: Vec3A, ng: Vec3A, d: Vec3A) -> Vec3A {
    let eps = 2e-6 * (1.0 + p.abs().max_element());
    p + ng * if d.dot(ng) > 0.0 { eps } else { -eps }
}

/// What a camera sample's first vertex looked like: the denoiser's guides
/// ([`crate::denoise`]), averaged over a pixel's samples.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FirstHit {
    /// Albedo at the first hit; one for a camera ray that escapes (the sky it sees is its
    /// radiance as it is).
    pub albedo: Vec3,
    /// Shading normal at the first hit (world, unit, facing the camera); zero for an escape.
    pub normal: Vec3,
    /// Bit k: lighting k's first-vertex light sample was of its sun, so bit k of `sun_lit` says
    /// something (lightings past the 32nd are not recorded).
    pub sun_sampled: u32,
    /// Bit k: that sample reached the sun (facing it and unoccluded).
    pub sun_lit: u32,
}

/// Traces one camera sample and adds its radiance under each of `lights` to `out[k]`; its first
/// vertex's albedo and normal go to `first`. Returns the number of rays cast.
pub fn trace_sample(
    scene: &PreparedScene,
    lights: &[LightSetup],
    camera_ray: Ray,
    sampler: &mut PixelSampler,
    settings: &PathSettings,
    out: &mut [Vec3],
    first: &mut FirstHit,
) -> u64 {
    let acc = scene.accel();
    let mut rays = 0u64;
    let mut ray = camera_ray;
    let mut beta = Vec3::ONE;
    let mut prev_pdf = 0.0f32;
    for depth in 0..settings.max_depth {
        rays += 1;
        let Some(hit) = acc.intersect(&ray) else {
            if depth == 0 {
                *first = FirstHit {
                    albedo: Vec3::ONE,
                    normal: Vec3::ZERO,
                    sun_sampled: u32::MAX,
                    sun_lit: u32::MAX,
                };
            }
            let d = ray.dir.normalize();
            let angles = EnvDir::new(d);
            for (k, l) in lights.iter().enumerate() {
                let mut le = l.env.eval_at(&angles)
                    * if depth == 0 {
                        1.0
                    } else {
                        power_heuristic(prev_pdf, (1.0 - l.sun_probability) * l.env.pdf_at(&angles))
                    };
                if let Some(sun) = &l.sun {
                    if sun.contains(d) {
                        le += sun.radiance
                            * if depth == 0 {
                                1.0
                            } else {
                                power_heuristic(prev_pdf, l.sun_probability * sun.pdf(d))
                            };
                    }
                }
                out[k] += beta * le;
            }
            return rays;
        };
        let s = surface(scene, &hit, &ray);
        let wo = -ray.dir.normalize();
        // A bump normal facing away from the viewer would make the BSDF black: fall back.
        let ns = if s.ns.dot(wo) > 0.0 { s.ns } else { s.ng };
        if depth == 0 {
            *first = FirstHit {
                albedo: s.albedo,
                normal: Vec3::from(ns),
                sun_sampled: 0,
                sun_lit: 0,
            };
        }
        let frame = Frame::from_z(ns);
        let wo_l = frame.to_local(wo);
        let bsdf = OrenNayar::new(s.albedo, s.roughness);
        let u_sun = sampler.get_2d();
        let u_env = sampler.get_2d();
        let u_bsdf = sampler.get_2d();
        let [u_rr, u_sel] = sampler.get_2d();

        for (k, l) in lights.iter().enumerate() {
            // One shadow ray per vertex and lighting: the sun or the sky, chosen with
            // probability `sun_probability` (its share of the irradiance), as Cycles does.
            let ps = l.sun_probability;
            let bit = if depth == 0 && k < 32 { 1u32 << k } else { 0 };
            if u_sel < ps {
                let sun = l.sun.as_ref().expect("sun_probability > 0 implies a sun");
                let (wi, pdf) = sun.sample(u_sun);
                let pdf = pdf * ps;
                first.sun_sampled |= bit;
                if wi.dot(s.ng) > 0.0 {
                    let wi_l = frame.to_local(wi);
                    let f = bsdf.eval(wo_l, wi_l);
                    if f != Vec3::ZERO {
                        rays += 1;
                        if !acc.occluded(&Ray::new(spawn(s.p, s.ng, wi), wi, f32::INFINITY)) {
                            first.sun_lit |= bit;
                            let w = power_heuristic(pdf, bsdf.pdf(wo_l, wi_l));
                            out[k] += beta * f * wi_l.z * sun.radiance * (w / pdf);
                        }
                    }
                }
            } else if let Some((wi, le, pdf)) = l.env.sample(u_env) {
                let pdf = pdf * (1.0 - ps);
                if wi.dot(s.ng) > 0.0 && le != Vec3::ZERO {
                    let wi_l = frame.to_local(wi);
                    let f = bsdf.eval(wo_l, wi_l);
                    if f != Vec3::ZERO {
                        rays += 1;
                        if !acc.occluded(&Ray::new(spawn(s.p, s.ng, wi), wi, f32::INFINITY)) {
                            let w = power_heuristic(pdf, bsdf.pdf(wo_l, wi_l));
                            out[k] += beta * f * wi_l.z * le * (w / pdf);
                        }
                    }
                }
            }
        }

        let Some((wi_l, f, pdf)) = bsdf.sample(wo_l, u_bsdf) else {
            return rays;
        };
        let wi = frame.to_world(wi_l);
        if wi.dot(s.ng) <= 0.0 {
            return rays;
        }
        beta *= f * (wi_l.z / pdf);
        if depth + 1 >= settings.rr_depth {
            let p = beta.max_element().min(0.95);
            if u_rr >= p {
                return rays;
            }
            beta /= p;
        }
        prev_pdf = pdf;
        ray = Ray::new(spawn(s.p, s.ng, wi), wi, f32::INFINITY);
    }
    rays
}
