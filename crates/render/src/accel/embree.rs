//! Embree 3 backend (cargo feature `embree`; needs the system library, Debian `libembree-dev`).
//!
//! The same two-level layout as [`super::two_level::TwoLevelBvh`]: one Embree scene per library
//! shape (a triangle geometry, built once and shared by all its instances) and a top scene over
//! the placed shapes. Particles and the floor are Embree instance geometries (geometry id =
//! record index). Grains are one Embree user geometry whose primitive k is grain k, an *instance
//! array*: its bounds are the grain's world box and its intersector carries the ray into the
//! grain's frame and traces the shape's scene. A native Embree instance costs about 400 bytes
//! (600 more through the `embree3` wrapper), which for 10 million grains would be 4-10 GB; a
//! grain in the array costs about 125 bytes with its record (measured with a million), and
//! renders as fast as a native instance on the generate scene.
//!
//! The fines height field stays on our own DDA ([`HeightFieldAccel`]), traced first as in the
//! default backend, so a [`Hit`] means the same thing in both: `instance` indexes
//! [`Accel::instance`] (here: the native instances, then the grains, then the height field),
//! `triangle` indexes the list that [`Accel::triangle`] reads (here the shape's triangles in
//! input order, which is Embree's primitive id).
//!
//! Determinism: the device has one build thread (`threads=1`), so no BVH can depend on how a
//! task scheduler split its build (builds with 2, 8, 16 and all threads gave bit-identical hits
//! on 400,000 rays, but one thread makes it hold by construction, and costs nothing measurable
//! on 2 cores: about a second for the generate scene). The render threads only query. Embree's device creation turns
//! on flush-to-zero / denormals-are-zero in the calling thread's MXCSR; we restore it, so our
//! own arithmetic on that thread (and in threads it spawns later, which inherit the register)
//! stays the same as on every other thread.

use std::sync::Arc;

use embree3::{
    Bounds, BufferUsage, BuildQuality, Device, Format, GeometryKind, Hit as EmbreeHit,
    IntersectContext, IntersectFunctionNArgs, OccludedFunctionNArgs, RayHit, Scene, SceneFlags,
    INVALID_ID,
};
use glam::{Mat3A, Vec3A};

use super::height_field::HeightFieldAccel;
use super::{Accel, Hit, InstanceRecord, Ray};
use crate::geometry::{SceneGeometry, TopLevelRecords};
use crate::{RenderError, Result};

/// The Embree acceleration structure.
pub struct EmbreeAccel {
    // Field order is drop order: the top scene references the shape scenes.
    top: Scene<'static>,
    _shapes: Arc<Vec<Scene<'static>>>,
    _device: Device,
    /// Shape triangles (shape frame), input order, for [`Accel::triangle`].
    tris: Arc<Vec<Vec<[Vec3A; 3]>>>,
    /// The native instances' records, then the height field's (if any).
    instances: Vec<InstanceRecord>,
    /// The grains (records `first..first + n`); the grain geometry's callbacks share them.
    grains: Option<Arc<GrainArray>>,
    height_field: Option<HeightFieldAccel>,
    /// Native instances (records `0..native`; grains follow).
    native: usize,
    /// Records in the top scene (native instances and grains): the height field's index.
    top_count: usize,
}

/// What the grain array's callbacks read: the grains and the shape scenes they instance.
struct GrainArray {
    grains: Vec<InstanceRecord>,
    /// Index of the first grain among the accel's records.
    first: u32,
    shapes: Arc<Vec<Scene<'static>>>,
    /// Each shape's triangles, for the grains' world boxes.
    tris: Arc<Vec<Vec<[Vec3A; 3]>>>,
}

/// Saves the MXCSR control register and restores it when dropped.
struct MxcsrGuard(#[cfg(target_arch = "x86_64")] u32);

impl MxcsrGuard {
    fn save() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            #[allow(deprecated)]
            // SAFETY: reading MXCSR has no preconditions on x86-64 (SSE is baseline).
            let v = unsafe { std::arch::x86_64::_mm_getcsr() };
            MxcsrGuard(v)
        }
        #[cfg(not(target_arch = "x86_64"))]
        MxcsrGuard()
    }
}

impl Drop for MxcsrGuard {
    fn drop(&mut self) {
        #[cfg(target_arch = "x86_64")]
        #[allow(deprecated)]
        // SAFETY: writes back a value read from the same register of the same thread.
        unsafe {
            std::arch::x86_64::_mm_setcsr(self.0)
        };
    }
}

fn embree_error(what: &str, e: embree3::Error) -> RenderError {
    RenderError::InvalidSetting(format!("Embree backend: {what}: {e:?}"))
}

/// The column-major 4x4 matrix of `world = translation + scale * rotation(local)`.
fn instance_matrix(r: &InstanceRecord) -> [f32; 16] {
    let m = Mat3A::from_quat(r.quat()) * r.scale;
    let (x, y, z) = (m.x_axis, m.y_axis, m.z_axis);
    let t = r.translation;
    [
        x.x, x.y, x.z, 0.0, y.x, y.y, y.z, 0.0, z.x, z.y, z.z, 0.0, t[0], t[1], t[2], 1.0,
    ]
}

/// The ray `(o, d)` in `r`'s shape frame, with the same parameter t.
#[inline]
fn local_ray(r: &InstanceRecord, o: [f32; 3], d: [f32; 3]) -> ([f32; 3], [f32; 3]) {
    let inv = r.quat().conjugate();
    let s = 1.0 / r.scale;
    let lo = inv.mul_vec3a(Vec3A::from(o) - Vec3A::from(r.translation)) * s;
    let ld = inv.mul_vec3a(Vec3A::from(d)) * s;
    (lo.to_array(), ld.to_array())
}

fn grain_intersect(a: &GrainArray, args: &mut IntersectFunctionNArgs<'_, ()>) {
    let k = args.prim_id();
    let g = &a.grains[k as usize];
    let shape = &a.shapes[g.shape as usize];
    let id = a.first + k;
    for i in 0..args.len() {
        if args.valid_n()[i] == 0 {
            continue;
        }
        let ray = args.ray(i);
        let (o, d) = local_ray(g, ray.org(), ray.dir());
        let mut rh = RayHit::from(embree3::Ray::segment(o, d, ray.tnear, ray.tfar));
        shape.intersect(&mut IntersectContext::incoherent(), &mut rh);
        if rh.hit.is_valid() {
            let hit = EmbreeHit {
                instID: [id],
                geomID: args.geom_id(),
                ..rh.hit
            };
            let ray = embree3::Ray {
                tfar: rh.ray.tfar,
                ..ray
            };
            args.commit_hit(i, &ray, &hit);
        }
    }
}

fn grain_occluded(a: &GrainArray, args: &mut OccludedFunctionNArgs<'_, ()>) {
    let g = &a.grains[args.prim_id() as usize];
    let shape = &a.shapes[g.shape as usize];
    for i in 0..args.len() {
        if args.valid_n()[i] == 0 {
            continue;
        }
        let ray = args.ray(i);
        let (o, d) = local_ray(g, ray.org(), ray.dir());
        let mut r = embree3::Ray::segment(o, d, ray.tnear, ray.tfar);
        if shape.occluded(&mut IntersectContext::incoherent(), &mut r) {
            args.set_occluded(i);
        }
    }
}

fn grain_bounds(a: &GrainArray, b: &mut Bounds, prim: u32) {
    let g = &a.grains[prim as usize];
    let (mut lo, mut hi) = (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY));
    for &v in a.tris[g.shape as usize].iter().flatten() {
        let w = g.to_world(v);
        lo = lo.min(w);
        hi = hi.max(w);
    }
    // f32 rounding of the transformed vertices: pad by a few ulps of the scene scale, as the
    // default backend pads its instance boxes.
    let pad = 1e-6 * (1.0 + lo.abs().max(hi.abs()).max_element());
    (b.lower_x, b.lower_y, b.lower_z) = (lo.x - pad, lo.y - pad, lo.z - pad);
    (b.upper_x, b.upper_y, b.upper_z) = (hi.x + pad, hi.y + pad, hi.z + pad);
}

impl EmbreeAccel {
    /// Builds one Embree scene per shape of `shapes` (triangles in shape frames) and the top
    /// scene over `instances` (Embree instances) and `grains` (the instance array), both kept in
    /// the given order. `height_field` is the fines surface with its record, as in
    /// [`super::two_level::TwoLevelBvh::build`].
    pub fn build(
        shapes: &[Vec<[Vec3A; 3]>],
        instances: Vec<InstanceRecord>,
        grains: Vec<InstanceRecord>,
        height_field: Option<(HeightFieldAccel, InstanceRecord)>,
    ) -> Result<Self> {
        let device = {
            let _mxcsr = MxcsrGuard::save();
            Device::with_config(embree3::Config {
                threads: 1,
                ..embree3::Config::default()
            })
            .map_err(|e| embree_error("cannot create a device", e))?
        };
        let mut shape_scenes = Vec::with_capacity(shapes.len());
        for (k, tris) in shapes.iter().enumerate() {
            let mut scene = device
                .create_scene()
                .map_err(|e| embree_error("cannot create a scene", e))?;
            // A shape's BVH is traced by every one of its instances: spatial splits pay.
            scene.set_build_quality(BuildQuality::HIGH);
            if !tris.is_empty() {
                let mut g = device
                    .create_geometry(GeometryKind::TRIANGLE)
                    .map_err(|e| embree_error("cannot create a triangle geometry", e))?;
                let n = tris.len();
                g.set_new_buffer::<[f32; 3]>(BufferUsage::VERTEX, 0, Format::FLOAT3, 12, 3 * n)
                    .map_err(|e| embree_error(&format!("shape {k}: vertex buffer"), e))?
                    .iter_mut()
                    .zip(tris.iter().flatten())
                    .for_each(|(d, v)| *d = v.to_array());
                g.set_new_buffer::<[u32; 3]>(BufferUsage::INDEX, 0, Format::UINT3, 12, n)
                    .map_err(|e| embree_error(&format!("shape {k}: index buffer"), e))?
                    .iter_mut()
                    .enumerate()
                    .for_each(|(i, d)| {
                        let b = 3 * i as u32;
                        *d = [b, b + 1, b + 2];
                    });
                scene.attach_geometry(&g.commit());
            }
            scene.commit();
            shape_scenes.push(scene);
        }
        let shape_scenes = Arc::new(shape_scenes);

        let mut top = device
            .create_scene()
            .map_err(|e| embree_error("cannot create the top scene", e))?;
        // Rays start a few ulps of the scene scale off a surface; robust box tests keep a
        // neighbouring grain or rock from being skipped by rounding (no measurable cost).
        top.set_flags(SceneFlags::ROBUST);
        for (i, rec) in instances.iter().enumerate() {
            let mut g = device
                .create_geometry(GeometryKind::INSTANCE)
                .map_err(|e| embree_error("cannot create an instance geometry", e))?;
            g.set_instanced_scene(&shape_scenes[rec.shape as usize]);
            g.set_transform(0, &instance_matrix(rec));
            top.attach_geometry_by_id(&g.commit(), i as u32);
        }
        let first = instances.len() as u32;
        let tris = Arc::new(shapes.to_vec());
        let grains = (!grains.is_empty())
            .then(|| -> Result<Arc<GrainArray>> {
                let mut g = device
                    .create_geometry(GeometryKind::USER)
                    .map_err(|e| embree_error("cannot create the grain geometry", e))?;
                g.set_primitive_count(grains.len() as u32);
                let array = Arc::new(GrainArray {
                    grains,
                    first,
                    shapes: Arc::clone(&shape_scenes),
                    tris: Arc::clone(&tris),
                });
                let a = Arc::clone(&array);
                g.set_bounds_function(move |b: &mut Bounds, prim, _time_step, _: Option<&()>| {
                    grain_bounds(&a, b, prim)
                });
                let a = Arc::clone(&array);
                g.set_intersect_function(move |args: &mut IntersectFunctionNArgs<'_, ()>| {
                    grain_intersect(&a, args)
                });
                let a = Arc::clone(&array);
                g.set_occluded_function(move |args: &mut OccludedFunctionNArgs<'_, ()>| {
                    grain_occluded(&a, args)
                });
                top.attach_geometry_by_id(&g.commit(), first);
                Ok(array)
            })
            .transpose()?;
        top.commit();
        // Commit reports failure (e.g. out of memory) only through the device's error code.
        let err = device.get_error();
        if err != embree3::Error::NONE {
            return Err(embree_error("scene commit failed", err));
        }

        let top_count = first as usize + grains.as_ref().map_or(0, |g| g.grains.len());
        let records = TopLevelRecords::new(instances, top_count, height_field);
        Ok(EmbreeAccel {
            top,
            _shapes: shape_scenes,
            _device: device,
            tris,
            instances: records.records,
            grains,
            height_field: records.height_field,
            native: first as usize,
            top_count: records.top_count,
        })
    }

    /// [`EmbreeAccel::build`] over a lowered scene: particles and the floor as Embree
    /// instances, the grains (possibly millions) as one instance array.
    pub fn from_geometry(geometry: SceneGeometry) -> Result<Self> {
        let SceneGeometry {
            shapes,
            mut instances,
            grains,
            floor,
            height_field,
        } = geometry;
        instances.push(floor);
        EmbreeAccel::build(&shapes, instances, grains, height_field)
    }

    /// Number of instance records.
    pub fn instance_count(&self) -> usize {
        self.top_count + self.height_field.is_some() as usize
    }
}

impl Accel for EmbreeAccel {
    fn intersect(&self, ray: &Ray) -> Option<Hit> {
        // The height field first, as in the default backend: its t prunes the instances.
        let best: Option<Hit> = self.height_field.as_ref().and_then(|hf| {
            hf.intersect(ray.origin, ray.dir, ray.tmax)
                .map(|(t, id)| Hit {
                    t,
                    instance: self.top_count as u32,
                    triangle: id,
                })
        });
        if self.top_count == 0 {
            return best;
        }
        let tmax = best.map_or(ray.tmax, |h| h.t);
        let mut rh = RayHit::from(embree3::Ray::segment(
            ray.origin.to_array(),
            ray.dir.to_array(),
            0.0,
            tmax,
        ));
        self.top
            .intersect(&mut IntersectContext::incoherent(), &mut rh);
        if rh.hit.is_valid() {
            // Native instance hits carry the instance's geometry id in instID[0]; grain hits
            // the grain's record index, set by `grain_intersect`.
            debug_assert_ne!(rh.hit.instID[0], INVALID_ID);
            Some(Hit {
                t: rh.ray.tfar,
                instance: rh.hit.instID[0],
                triangle: rh.hit.primID,
            })
        } else {
            best
        }
    }

    fn occluded(&self, ray: &Ray) -> bool {
        if let Some(hf) = &self.height_field {
            if hf.intersect(ray.origin, ray.dir, ray.tmax).is_some() {
                return true;
            }
        }
        if self.top_count == 0 {
            return false;
        }
        let mut r = embree3::Ray::segment(ray.origin.to_array(), ray.dir.to_array(), 0.0, ray.tmax);
        self.top
            .occluded(&mut IntersectContext::incoherent(), &mut r)
    }

    fn instance(&self, i: u32) -> &InstanceRecord {
        let i = i as usize;
        match &self.grains {
            Some(g) if i >= self.native && i < self.top_count => &g.grains[i - self.native],
            // The height field's record follows the native ones.
            _ if i >= self.native => &self.instances[self.native],
            _ => &self.instances[i],
        }
    }

    fn triangle(&self, i: u32, tri: u32) -> [Vec3A; 3] {
        if i as usize == self.top_count {
            if let Some(hf) = &self.height_field {
                return hf.triangle(tri);
            }
        }
        self.tris[self.instance(i).shape as usize][tri as usize]
    }
}
