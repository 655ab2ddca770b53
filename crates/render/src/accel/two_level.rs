//! Two-level BVH on obvhs CWBVH8 (pure Rust; the default backend): obvhs builds the BVHs,
//! [`super::cwbvh`] traverses them.
//!
//! Memory per instance: one 44-byte [`InstanceRecord`] plus its share of the TLAS (one 24-byte
//! AABB during the build, about 80 / 8 bytes of CWBVH node after it), so 10 million grains cost
//! well under 1 GB; shapes are stored once however often they are used.

use std::collections::HashMap;
use std::time::Duration;

use glam::{Quat, Vec3A};
use obvhs::aabb::Aabb;
use obvhs::cwbvh::builder::{build_cwbvh, build_cwbvh_from_tris};
use obvhs::cwbvh::CwBvh;
use obvhs::triangle::Triangle;
use obvhs::BvhBuildParams;
use rayon::prelude::*;

use super::cwbvh;
use super::height_field::HeightFieldAccel;
use super::{Accel, Hit, Ray};
use crate::geometry::{SceneGeometry, TopLevelRecords};

/// One placed shape, compact: `world = translation + scale * rotation(local)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InstanceRecord {
    /// Unit quaternion [x, y, z, w].
    pub rotation: [f32; 4],
    /// Translation, metres.
    pub translation: [f32; 3],
    /// Uniform scale.
    pub scale: f32,
    /// Shape (BLAS) index.
    pub shape: u32,
    /// Id for the instance pass (0 = background).
    pub particle_id: u32,
    /// Material index.
    pub material: u32,
}

impl InstanceRecord {
    /// Rotation as a glam quaternion.
    #[inline]
    pub fn quat(&self) -> Quat {
        Quat::from_array(self.rotation)
    }
    /// World point from a shape-frame point.
    #[inline]
    pub fn to_world(&self, p: Vec3A) -> Vec3A {
        Vec3A::from(self.translation) + self.quat().mul_vec3a(p) * self.scale
    }
    /// Shape-frame direction to world (rotation only; normals too, the scale being uniform).
    #[inline]
    pub fn dir_to_world(&self, d: Vec3A) -> Vec3A {
        self.quat().mul_vec3a(d)
    }
    /// The ray in the shape frame, with the same parameter t (direction scaled by 1/scale).
    #[inline]
    fn local_ray(&self, ray: &obvhs::ray::Ray) -> obvhs::ray::Ray {
        let inv = self.quat().conjugate();
        let s = 1.0 / self.scale;
        let o = inv.mul_vec3a(ray.origin - Vec3A::from(self.translation)) * s;
        let d = inv.mul_vec3a(ray.direction) * s;
        obvhs::ray::Ray::new(o, d, ray.tmin, ray.tmax)
    }
}

/// A shape's BVH and its triangles, indexed.
///
/// Rock shapes are render meshes of 2k-8k triangles, so a scene's BLASes are the bulk of its
/// render memory. As obvhs `Triangle`s (three 16-byte `Vec3A`) a triangle took 48 bytes; as u16
/// indices into the shape's deduplicated 12-byte vertices it takes about 12 (6 for the indices,
/// half a vertex), u32 indices for shapes of more than 65,536 vertices (a dense 1000 px scene:
/// peak RSS 494 -> 434 MB, BENCHMARKS.md). The vertices are the same f32 values and the
/// intersection the same obvhs routine, so every hit is bit-identical.
struct Blas {
    bvh: CwBvh,
    vertices: Vec<[f32; 3]>,
    /// Triangles in BVH leaf order (so leaf ids index them directly).
    indices: Indices,
}

enum Indices {
    U16(Vec<[u16; 3]>),
    U32(Vec<[u32; 3]>),
}

impl Blas {
    fn new(bvh: CwBvh, tris: &[Triangle]) -> Self {
        let mut vertices: Vec<[f32; 3]> = Vec::new();
        let mut index: HashMap<[u32; 3], u32> = HashMap::new();
        let mut corner = |v: Vec3A| -> u32 {
            let key = v.to_array().map(f32::to_bits);
            *index.entry(key).or_insert_with(|| {
                vertices.push(v.to_array());
                vertices.len() as u32 - 1
            })
        };
        let ordered: Vec<[u32; 3]> = bvh
            .primitive_indices
            .iter()
            .map(|&i| {
                let t = &tris[i as usize];
                [corner(t.v0), corner(t.v1), corner(t.v2)]
            })
            .collect();
        let indices = if vertices.len() <= 1 << 16 {
            Indices::U16(ordered.iter().map(|t| t.map(|i| i as u16)).collect())
        } else {
            Indices::U32(ordered)
        };
        Blas {
            bvh,
            vertices,
            indices,
        }
    }

    /// Leaf-order triangle `k`, exactly as it was given to the build.
    #[inline]
    fn triangle(&self, k: usize) -> Triangle {
        let [a, b, c] = match &self.indices {
            Indices::U16(t) => t[k].map(usize::from),
            Indices::U32(t) => t[k].map(|i| i as usize),
        };
        Triangle {
            v0: Vec3A::from_array(self.vertices[a]),
            v1: Vec3A::from_array(self.vertices[b]),
            v2: Vec3A::from_array(self.vertices[c]),
        }
    }
}

/// The default acceleration structure.
pub struct TwoLevelBvh {
    blas: Vec<Blas>,
    tlas: CwBvh,
    /// Instance records in TLAS leaf order, then the height field's record (if any).
    instances: Vec<InstanceRecord>,
    /// The fines surface, traced by its own DDA (record index `tlas_count`).
    height_field: Option<HeightFieldAccel>,
    tlas_count: usize,
}

/// A shape's triangles as obvhs builds them (the CPU BLASes here and the GPU's flattened ones).
pub(crate) fn shape_triangles(shape: &[[Vec3A; 3]]) -> Vec<Triangle> {
    shape
        .iter()
        .map(|t| Triangle {
            v0: t[0],
            v1: t[1],
            v2: t[2],
        })
        .collect()
}

impl TwoLevelBvh {
    /// Builds BLASes for `shapes` (triangles in shape frames) and the TLAS over `instances`.
    /// Instances are reordered (their order is internal); a shape without instances costs only its BLAS.
    /// `height_field` is the fines surface with its record (identity pose; particle id and
    /// material used).
    pub fn build(
        shapes: &[Vec<[Vec3A; 3]>],
        instances: Vec<InstanceRecord>,
        height_field: Option<(HeightFieldAccel, InstanceRecord)>,
    ) -> Self {
        let blas: Vec<Blas> = shapes
            .par_iter()
            .map(|tris| {
                let tris = shape_triangles(tris);
                // Build quality pays for itself: a shape's BLAS is traced by every instance.
                let params = if tris.len() > 200_000 {
                    BvhBuildParams::fast_build()
                } else {
                    BvhBuildParams::slow_build()
                };
                let params = BvhBuildParams {
                    pre_split: false,
                    ..params
                };
                let bvh = build_cwbvh_from_tris(&tris, params, &mut Duration::default());
                Blas::new(bvh, &tris)
            })
            .collect();
        // Exact world boxes from the transformed vertices (tighter than transforming the local
        // box, which matters for rotated elongated rocks); grains (tiny shapes) cost ~20 vertices.
        let verts: Vec<Vec<Vec3A>> = shapes
            .iter()
            .map(|tris| tris.iter().flatten().copied().collect())
            .collect();
        let boxes: Vec<Aabb> = instances
            .par_iter()
            .map(|inst| {
                let mut w = Aabb::empty();
                for &v in &verts[inst.shape as usize] {
                    w.extend(inst.to_world(v));
                }
                // f32 rounding of the transformed vertices: pad by a few ulps of the scene scale.
                let pad = Vec3A::splat(1e-6 * (1.0 + w.max.abs().max(w.min.abs()).max_element()));
                Aabb::new(w.min - pad, w.max + pad)
            })
            .collect();
        drop(verts);
        let tlas = if boxes.is_empty() {
            CwBvh::default()
        } else {
            let params = match boxes.len() {
                0..=100_000 => BvhBuildParams::slow_build(),
                100_001..=1_000_000 => BvhBuildParams::medium_build(),
                _ => BvhBuildParams::fast_build(),
            };
            build_cwbvh(&boxes, params, &mut Duration::default())
        };
        drop(boxes);
        let instances: Vec<InstanceRecord> = if instances.is_empty() {
            instances
        } else {
            tlas.primitive_indices
                .iter()
                .map(|&i| instances[i as usize])
                .collect()
        };
        let top_count = instances.len();
        let top = TopLevelRecords::new(instances, top_count, height_field);
        TwoLevelBvh {
            blas,
            tlas,
            instances: top.records,
            height_field: top.height_field,
            tlas_count: top.top_count,
        }
    }

    /// [`TwoLevelBvh::build`] over a lowered scene: all its records in one TLAS.
    pub fn from_geometry(geometry: SceneGeometry) -> Self {
        let records = geometry.all_records();
        TwoLevelBvh::build(&geometry.shapes, records, geometry.height_field)
    }

    /// Number of instance records.
    pub fn instance_count(&self) -> usize {
        self.instances.len()
    }
}

impl Accel for TwoLevelBvh {
    fn intersect(&self, ray: &Ray) -> Option<Hit> {
        // The height field first: it is cheap and usually hit, and its t prunes the TLAS.
        let mut best: Option<Hit> = self.height_field.as_ref().and_then(|hf| {
            hf.intersect(ray.origin, ray.dir, ray.tmax)
                .map(|(t, id)| Hit {
                    t,
                    instance: self.tlas_count as u32,
                    triangle: id,
                })
        });
        if self.tlas_count == 0 {
            return best;
        }
        let tmax = best.map_or(ray.tmax, |h| h.t);
        let r = obvhs::ray::Ray::new(ray.origin, ray.dir, 0.0, tmax);
        cwbvh::closest(&self.tlas, r, |wr, inst_id| {
            let inst = &self.instances[inst_id as usize];
            let blas = &self.blas[inst.shape as usize];
            match cwbvh::closest(&blas.bvh, inst.local_ray(wr), |lr, tri| {
                blas.triangle(tri as usize).intersect(lr)
            }) {
                Some((t, triangle)) => {
                    best = Some(Hit {
                        t,
                        instance: inst_id,
                        triangle,
                    });
                    t
                }
                None => f32::INFINITY,
            }
        });
        best
    }

    fn occluded(&self, ray: &Ray) -> bool {
        if let Some(hf) = &self.height_field {
            if hf.intersect(ray.origin, ray.dir, ray.tmax).is_some() {
                return true;
            }
        }
        if self.tlas_count == 0 {
            return false;
        }
        let r = obvhs::ray::Ray::new(ray.origin, ray.dir, 0.0, ray.tmax);
        cwbvh::any(&self.tlas, r, |wr, inst_id| {
            let inst = &self.instances[inst_id as usize];
            let blas = &self.blas[inst.shape as usize];
            if cwbvh::any(&blas.bvh, inst.local_ray(wr), |lr, tri| {
                blas.triangle(tri as usize).intersect(lr)
            }) {
                0.0
            } else {
                f32::INFINITY
            }
        })
    }

    fn instance(&self, i: u32) -> &InstanceRecord {
        &self.instances[i as usize]
    }

    fn triangle(&self, i: u32, tri: u32) -> [Vec3A; 3] {
        if i as usize == self.tlas_count {
            if let Some(hf) = &self.height_field {
                return hf.triangle(tri);
            }
        }
        let t = self.blas[self.instances[i as usize].shape as usize].triangle(tri as usize);
        [t.v0, t.v1, t.v2]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube() -> Vec<[Vec3A; 3]> {
        crate::test_scene::cube_mesh()
            .triangles
            .iter()
            .map(|t| t.map(|i| Vec3A::from(crate::test_scene::cube_mesh().vertices[i as usize])))
            .collect()
    }

    #[test]
    fn instanced_cube_is_hit_at_its_scaled_rotated_place() {
        let q = Quat::from_rotation_z(0.7);
        let rec = InstanceRecord {
            rotation: q.to_array(),
            translation: [0.3, -0.2, 0.5],
            scale: 0.1,
            shape: 0,
            particle_id: 9,
            material: 0,
        };
        let bvh = TwoLevelBvh::build(&[cube()], vec![rec], None);
        let ray = Ray::new(
            Vec3A::new(0.3, -0.2, 2.0),
            Vec3A::new(0.0, 0.0, -1.0),
            f32::INFINITY,
        );
        let h = bvh.intersect(&ray).expect("hit");
        assert!((h.t - (2.0 - 0.55)).abs() < 1e-5, "t = {}", h.t);
        assert_eq!(bvh.instance(h.instance).particle_id, 9);
        assert!(bvh.occluded(&Ray::new(ray.origin, ray.dir, 10.0)));
        assert!(!bvh.occluded(&Ray::new(ray.origin, ray.dir, 1.0)));
        let miss = Ray::new(
            Vec3A::new(0.5, 0.0, 2.0),
            Vec3A::new(0.0, 0.0, -1.0),
            f32::INFINITY,
        );
        assert!(bvh.intersect(&miss).is_none());
    }
}
