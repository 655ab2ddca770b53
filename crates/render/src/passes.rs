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
                    let (ray, _) = camera.generate_ray(x as f64, y as f64);
                    match scene.accel().intersect(&ray) {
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
