//! Exact auxiliary passes from the camera ray through each pixel centre (never inferred from
//! colour): visible particle id (u32; 0 = fines, floor, grains or nothing), camera-space depth
//! in metres (+inf where the ray escapes) and the world-space geometric normal facing the camera
//! (zero where the ray escapes).

use glam::Vec3A;
use rayon::prelude::*;

use crate::camera::Camera;
use crate::integrator::{hit_normal, surface};
use crate::render::PreparedScene;

/// The passes of one view, row-major from the top-left pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct Passes {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Visible particle id per pixel.
    pub instance: Vec<u32>,
    /// Camera-space z of the first hit, metres.
    pub depth: Vec<f32>,
    /// World geometric normal of the first hit.
    pub normal: Vec<[f32; 3]>,
}

/// Traces the pixel-centre rays (inside the caller's rayon pool).
pub fn render_passes(scene: &PreparedScene, camera: &Camera) -> Passes {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let rows: Vec<Vec<(u32, f32, [f32; 3])>> = (0..h)
        .into_par_iter()
        .map(|y| {
            (0..w)
                .map(|x| {
                    let (ray, hit) = first_hit(scene, camera, x as f64, y as f64);
                    match hit {
                        Some(hit) => {
                            let (n, id) = hit_normal(scene, &hit, ray.dir);
                            let p: Vec3A = ray.origin + ray.dir * hit.t;
                            // Depth from the hit point (camera-space z), the same for both projections.
                            (id, camera.depth_of(p) as f32, n.to_array())
                        }
                        None => (0, f32::INFINITY, [0.0; 3]),
                    }
                })
                .collect()
        })
        .collect();
    let mut p = Passes {
        width: camera.width,
        height: camera.height,
        instance: Vec::with_capacity(w * h),
        depth: Vec::with_capacity(w * h),
        normal: Vec::with_capacity(w * h),
    };
    for row in rows {
        for (id, d, n) in row {
            p.instance.push(id);
            p.depth.push(d);
            p.normal.push(n);
        }
    }
    p
}

/// Offsets (pixels) of the pixel-centre ray's retries, a thousandth of a pixel each way.
const NUDGES: [(f64, f64); 4] = [(1e-3, 0.0), (0.0, 1e-3), (-1e-3, 0.0), (0.0, -1e-3)];

/// The first hit of the camera ray through pixel (x, y). The f32 ray-triangle test is not
/// watertight: a ray through the shared edge of two triangles of a stone can miss both and
/// meet the stone's far side from within, a depth centimetres too deep under the right id
/// (about one pixel in 10^4). A ray from outside never meets a closed stone's back face first,
/// so such a pixel is traced again a thousandth of a pixel off its centre; the first retry
/// that meets a front face is kept (else the centre's hit, which no retry improved on).
fn first_hit(
    scene: &PreparedScene,
    camera: &Camera,
    x: f64,
    y: f64,
) -> (crate::accel::Ray, Option<crate::accel::Hit>) {
    let trace = |u: f64, v: f64| {
        let (ray, _) = camera.generate_ray(u, v);
        let hit = scene.accel().intersect(&ray);
        (ray, hit)
    };
    let through_a_seam = |ray: &crate::accel::Ray, hit: &Option<crate::accel::Hit>| {
        hit.as_ref().is_some_and(|h| {
            let acc = scene.accel();
            let inst = acc.instance(h.instance);
            // Stones only (particle ids): their meshes are closed and wound outward; the
            // fines surface and the floor have no inside, and grains carry no id.
            inst.particle_id != 0 && {
                let [a, b, c] = acc.triangle(h.instance, h.triangle);
                inst.dir_to_world((b - a).cross(c - a)).dot(ray.dir) > 0.0
            }
        })
    };
    let centre = trace(x, y);
    if !through_a_seam(&centre.0, &centre.1) {
        return centre;
    }
    NUDGES
        .iter()
        .map(|(dx, dy)| trace(x + dx, y + dy))
        .find(|(ray, hit)| !through_a_seam(ray, hit))
        .unwrap_or(centre)
}

/// A debug pass of the fouling a camera sees: per pixel the weight of the fines texture in the
/// albedo at the pixel-centre hit (texture mixing of Eq. (5) and dust coating; 0 where the ray
/// escapes). With the instance pass it gives the share of each stone's visible surface that
/// reads as fines.
pub fn fines_cover_pass(scene: &PreparedScene, camera: &Camera) -> Vec<f32> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let rows: Vec<Vec<f32>> = (0..h)
        .into_par_iter()
        .map(|y| {
            (0..w)
                .map(|x| {
                    let (ray, _) = camera.generate_ray(x as f64, y as f64);
                    scene
                        .accel()
                        .intersect(&ray)
                        .map_or(0.0, |hit| surface(scene, &hit, &ray).fines_cover)
                })
                .collect()
        })
        .collect();
    rows.concat()
}
