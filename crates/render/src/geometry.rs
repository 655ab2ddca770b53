//! The backend-neutral lowering of a [`RenderScene`]: what every ray-tracing backend (obvhs,
//! Embree, the GPU) builds its structures from, computed once.
//!
//! A scene becomes library shapes (triangles in shape frames; the floor's two triangles are the
//! last shape), one [`InstanceRecord`] per particle, one per grain, the floor's record, and the
//! fines height field with its own record. The backends differ only in how they arrange the
//! records they trace; [`TopLevelRecords`] is the one place that fixes how the height field's
//! record follows them, so a [`crate::accel::Hit`] means the same thing in all of them.

use glam::Vec3A;

use crate::accel::height_field::HeightFieldAccel;
use crate::accel::InstanceRecord;
use crate::scene::RenderScene;

/// A scene lowered to what acceleration structures are built from.
#[derive(Debug, Clone)]
pub struct SceneGeometry {
    /// Triangles of each library shape in its own frame, then the floor's (last).
    pub shapes: Vec<Vec<[Vec3A; 3]>>,
    /// The particles' records, in scene order.
    pub instances: Vec<InstanceRecord>,
    /// The grains' records, in scene order (particle id 0).
    pub grains: Vec<InstanceRecord>,
    /// The floor plane's record (identity pose, shape `shapes.len() - 1`).
    pub floor: InstanceRecord,
    /// The fines surface and its record (identity pose, shape `u32::MAX`).
    pub height_field: Option<(HeightFieldAccel, InstanceRecord)>,
}

impl SceneGeometry {
    /// Lowers `scene` (validated by the caller): normalised rotations, the floor plane at z = 0
    /// (just below the fines when there are fines, for oblique views past the field's edge)
    /// reaching 1.5 container sizes out, and the fines height field.
    pub fn lower(scene: &RenderScene) -> Self {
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
        let instances = scene
            .instances
            .iter()
            .map(|i| InstanceRecord {
                rotation: normalised(i.transform.rotation),
                translation: i.transform.translation,
                scale: i.transform.scale,
                shape: i.shape,
                particle_id: i.particle_id,
                material: i.material,
            })
            .collect();
        let grains = scene
            .grains
            .iter()
            .map(|g| InstanceRecord {
                rotation: normalised(g.transform.rotation),
                translation: g.transform.translation,
                scale: g.transform.scale,
                shape: g.shape,
                particle_id: 0,
                material: g.material,
            })
            .collect();
        let half = 1.5 * scene.container.size[0].max(scene.container.size[1]);
        let floor_z = if scene.fines.is_some() { -1e-4 } else { 0.0 };
        let (a, b, c, d) = (
            Vec3A::new(-half, -half, floor_z),
            Vec3A::new(half, -half, floor_z),
            Vec3A::new(half, half, floor_z),
            Vec3A::new(-half, half, floor_z),
        );
        shapes.push(vec![[a, b, c], [a, c, d]]);
        let floor = InstanceRecord {
            rotation: [0.0, 0.0, 0.0, 1.0],
            translation: [0.0; 3],
            scale: 1.0,
            shape: shapes.len() as u32 - 1,
            particle_id: 0,
            material: scene.floor_material,
        };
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
        SceneGeometry {
            shapes,
            instances,
            grains,
            floor,
            height_field,
        }
    }

    /// Every traced record in one list: particles, grains, then the floor (what a backend with
    /// one top-level structure over all of them builds it from).
    pub fn all_records(&self) -> Vec<InstanceRecord> {
        let mut records = Vec::with_capacity(self.instances.len() + self.grains.len() + 1);
        records.extend_from_slice(&self.instances);
        records.extend_from_slice(&self.grains);
        records.push(self.floor);
        records
    }
}

/// The records a backend indexes hits by: the ones in its top-level structure (`top_count` of
/// them, in the backend's order; some may be stored elsewhere, as Embree's grain array is), then
/// the height field's record, whose index is therefore `top_count`.
pub struct TopLevelRecords {
    /// Records stored in the list (the stored top-level ones, then the height field's).
    pub records: Vec<InstanceRecord>,
    /// The fines surface, if any (its record is `records.last()`).
    pub height_field: Option<HeightFieldAccel>,
    /// Records in the top-level structure: the height field's hit index.
    pub top_count: usize,
}

impl TopLevelRecords {
    /// Appends the height field's record after `stored`, for a top-level structure of
    /// `top_count` records.
    pub fn new(
        mut stored: Vec<InstanceRecord>,
        top_count: usize,
        height_field: Option<(HeightFieldAccel, InstanceRecord)>,
    ) -> Self {
        let height_field = height_field.map(|(hf, rec)| {
            stored.push(rec);
            hf
        });
        TopLevelRecords {
            records: stored,
            height_field,
            top_count,
        }
    }
}

fn normalised(q: [f32; 4]) -> [f32; 4] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    q.map(|x| x / n)
}
