//! The typed input of the renderer: what the pile / fines stages hand over.
//!
//! All lengths are metres in the world frame of DESIGN.md (z up, container floor at z = 0,
//! centred on the origin). Meshes are f32: the renderer never needs more precision than that
//! at scene scale (1 m scene, 1e-7 m resolution), and f32 halves the memory of 10 million grains.
//!
//! JSON: the struct derives serde, so `serde_json::to_string(&scene)` is the file format that
//! `ballast-synth render` reads until the pile stage's `scene.json` exists. Example (one cube):
//!
//! ```json
//! { "container": { "size": [0.5, 0.5], "wall_height": 2.0 },
//!   "shapes": [ { "vertices": [[-0.5,-0.5,-0.5], ...], "triangles": [[0,1,2], ...] } ],
//!   "instances": [ { "shape": 0, "particle_id": 1, "material": 0,
//!                    "transform": { "rotation": [0,0,0,1], "translation": [0,0,0.02], "scale": 0.04 } } ],
//!   "materials": [ { "coarse": { "procedural": "limestone" }, "mix_r": 0.2 } ] }
//! ```

use serde::{Deserialize, Serialize};

use crate::material::Material;
use crate::{RenderError, Result};

/// A library shape: an indexed triangle mesh in its own frame (the shape library normalises to
/// volume-equivalent diameter 1, centred on the centroid; any size works here).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShapeMesh {
    /// Vertex positions (shape frame).
    pub vertices: Vec<[f32; 3]>,
    /// Vertex indices of each triangle; orientation is not required (surfaces are two-sided).
    pub triangles: Vec<[u32; 3]>,
}

impl ShapeMesh {
    /// Converts f64 vertices (e.g. the fields of `ballast_mesh::TriMesh`) to the f32 render mesh.
    pub fn from_f64(vertices: &[[f64; 3]], triangles: &[[u32; 3]]) -> Self {
        ShapeMesh {
            vertices: vertices
                .iter()
                .map(|v| [v[0] as f32, v[1] as f32, v[2] as f32])
                .collect(),
            triangles: triangles.to_vec(),
        }
    }
}

/// A similarity transform: `world = translation + scale * rotate(rotation, local)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Transform {
    /// Unit quaternion `[x, y, z, w]` (the order of `ballast_core::Rng::rotation`).
    pub rotation: [f32; 4],
    /// Translation in metres.
    pub translation: [f32; 3],
    /// Uniform scale (metres per shape unit); must be > 0.
    pub scale: f32,
}

impl Transform {
    /// The identity.
    pub const IDENTITY: Transform = Transform {
        rotation: [0.0, 0.0, 0.0, 1.0],
        translation: [0.0; 3],
        scale: 1.0,
    };
}

/// One placed particle: a library shape under a transform.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Instance {
    /// Index into [`RenderScene::shapes`].
    pub shape: u32,
    /// Pose and size.
    pub transform: Transform,
    /// The id written to the instance pass (1..N for annotated particles; 0 means "background"
    /// and is legal for unannotated small particles).
    pub particle_id: u32,
    /// Index into [`RenderScene::materials`].
    pub material: u32,
}

/// A very small grain (0.76–2.54 mm, the paper's hair system): an instance of a library shape
/// without an id of its own (it shows as 0 in the instance pass). Kept compact (36 bytes) because
/// a scene may hold 10 million of them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Grain {
    /// Index into [`RenderScene::shapes`].
    pub shape: u32,
    /// Pose and size.
    pub transform: Transform,
    /// Index into [`RenderScene::materials`].
    pub material: u32,
}

/// The fines surface as a regular grid of heights (metres above the floor).
///
/// Sample (i, j) sits at `(origin[0] + i * cell, origin[1] + j * cell)` and is stored at
/// `heights[j * nx + i]`. The grid is triangulated (two triangles per cell) into its own BLAS.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeightField {
    /// World (x, y) of sample (0, 0), metres.
    pub origin: [f32; 2],
    /// Grid spacing, metres.
    pub cell: f32,
    /// Samples along x (>= 2).
    pub nx: u32,
    /// Samples along y (>= 2).
    pub ny: u32,
    /// Heights, row-major in y, metres.
    pub heights: Vec<f32>,
    /// Index into [`RenderScene::materials`].
    pub material: u32,
}

impl HeightField {
    /// Height of the rendered surface at world (x, y), metres: the triangle of its cell that
    /// holds the point (cells split along the (i, j)-(i+1, j+1) diagonal, as the renderer
    /// triangulates them). `None` outside the grid, and for a grid that is not one (fewer than
    /// two samples a side, or not `nx * ny` heights: a scene file not yet validated).
    pub fn height_at(&self, x: f64, y: f64) -> Option<f64> {
        let cell = f64::from(self.cell);
        let u = (x - f64::from(self.origin[0])) / cell;
        let v = (y - f64::from(self.origin[1])) / cell;
        let (nx, ny) = (self.nx as usize, self.ny as usize);
        if nx < 2 || ny < 2 || self.heights.len() != nx * ny {
            return None;
        }
        if !(u >= 0.0 && v >= 0.0 && u <= (nx - 1) as f64 && v <= (ny - 1) as f64) {
            return None;
        }
        let i = (u.floor() as usize).min(nx - 2);
        let j = (v.floor() as usize).min(ny - 2);
        let (fx, fy) = (u - i as f64, v - j as f64);
        let h = |di: usize, dj: usize| f64::from(self.heights[(j + dj) * nx + i + di]);
        Some(if fx >= fy {
            h(0, 0) + fx * (h(1, 0) - h(0, 0)) + fy * (h(1, 1) - h(1, 0))
        } else {
            h(0, 0) + fy * (h(0, 1) - h(0, 0)) + fx * (h(1, 1) - h(0, 1))
        })
    }
}

/// The container: floor centred on the origin at z = 0; transparent walls (not rendered).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Container {
    /// Floor size (x, y), metres.
    pub size: [f32; 2],
    /// Wall height, metres (used to place the cameras above the pile).
    pub wall_height: f32,
}

/// Everything the renderer needs about a scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderScene {
    /// The container.
    pub container: Container,
    /// Library shapes, shared by all instances and grains that use them.
    pub shapes: Vec<ShapeMesh>,
    /// Annotated (and other) particles.
    #[serde(default)]
    pub instances: Vec<Instance>,
    /// The fines surface; when absent a floor plane at z = 0 is rendered instead.
    #[serde(default)]
    pub fines: Option<HeightField>,
    /// Very small grains.
    #[serde(default)]
    pub grains: Vec<Grain>,
    /// Materials referred to by index.
    #[serde(default = "default_materials")]
    pub materials: Vec<Material>,
    /// Material of the floor plane (used when `fines` is absent).
    #[serde(default)]
    pub floor_material: u32,
}

fn default_materials() -> Vec<Material> {
    vec![Material::default()]
}

/// Largest coordinate, size or scale a scene may hold, in metres: a pile is a metre or two
/// across, and products of such values stay far inside f32 (the BVH builders take the
/// scene's bounds, and overflow to infinity there panics them).
pub const MAX_COORDINATE_M: f32 = 1.0e4;

/// Finite and no larger than [`MAX_COORDINATE_M`] in magnitude.
fn in_range(v: f32) -> bool {
    v.is_finite() && v.abs() <= MAX_COORDINATE_M
}

impl RenderScene {
    /// Checks every index and number; the error names the field and value.
    pub fn validate(&self) -> Result<()> {
        let bad = |s: String| Err(RenderError::InvalidScene(s));
        let c = &self.container;
        if !(c.size[0] > 0.0 && c.size[1] > 0.0 && c.size.iter().all(|&v| in_range(v))) {
            return bad(format!(
                "container.size {:?} must be positive and at most {MAX_COORDINATE_M} m",
                c.size
            ));
        }
        if self.materials.is_empty() {
            return bad("materials is empty".into());
        }
        for (k, m) in self.materials.iter().enumerate() {
            m.validate()
                .map_err(|e| RenderError::InvalidScene(format!("materials[{k}]: {e}")))?;
        }
        for (s, shape) in self.shapes.iter().enumerate() {
            if shape.triangles.is_empty() {
                return bad(format!("shapes[{s}] has no triangles"));
            }
            if let Some(v) = shape
                .vertices
                .iter()
                .position(|v| !v.iter().all(|&x| in_range(x)))
            {
                return bad(format!(
                    "shapes[{s}].vertices[{v}] = {:?} is not finite or beyond {MAX_COORDINATE_M} m",
                    shape.vertices[v]
                ));
            }
            let n = shape.vertices.len() as u32;
            if let Some(t) = shape
                .triangles
                .iter()
                .position(|t| t.iter().any(|&i| i >= n))
            {
                return bad(format!(
                    "shapes[{s}].triangles[{t}] = {:?} refers past {} vertices",
                    shape.triangles[t], n
                ));
            }
        }
        let ns = self.shapes.len() as u32;
        let nm = self.materials.len() as u32;
        let check_tf = |what: &str, k: usize, shape: u32, mat: u32, tf: &Transform| -> Result<()> {
            if shape >= ns {
                return bad(format!(
                    "{what}[{k}].shape = {shape} but there are {ns} shapes"
                ));
            }
            if mat >= nm {
                return bad(format!(
                    "{what}[{k}].material = {mat} but there are {nm} materials"
                ));
            }
            let q = tf.rotation;
            let norm = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
            if norm.is_nan() || (norm - 1.0).abs() >= 1e-3 {
                return bad(format!(
                    "{what}[{k}].transform.rotation {q:?} is not a unit quaternion"
                ));
            }
            if !(tf.scale > 0.0 && in_range(tf.scale)) {
                return bad(format!(
                    "{what}[{k}].transform.scale = {} must be > 0 and at most {MAX_COORDINATE_M}",
                    tf.scale
                ));
            }
            if !tf.translation.iter().all(|&x| in_range(x)) {
                return bad(format!(
                    "{what}[{k}].transform.translation {:?} is not finite or beyond {MAX_COORDINATE_M} m",
                    tf.translation
                ));
            }
            Ok(())
        };
        // Two instances under one id would paint one mask; 0 ("no particle") may repeat.
        let mut first_of: std::collections::HashMap<u32, usize> = Default::default();
        for (k, i) in self.instances.iter().enumerate() {
            check_tf("instances", k, i.shape, i.material, &i.transform)?;
            if i.particle_id != 0 {
                if let Some(j) = first_of.insert(i.particle_id, k) {
                    return bad(format!(
                        "instances[{k}].particle_id = {} is also instances[{j}]'s: ids name one particle each (0 for none)",
                        i.particle_id
                    ));
                }
            }
        }
        for (k, g) in self.grains.iter().enumerate() {
            check_tf("grains", k, g.shape, g.material, &g.transform)?;
        }
        if self.floor_material >= nm {
            return bad(format!(
                "floor_material = {} but there are {nm} materials",
                self.floor_material
            ));
        }
        if let Some(h) = &self.fines {
            if h.nx < 2 || h.ny < 2 {
                return bad(format!(
                    "fines grid {} x {} needs at least 2 x 2 samples",
                    h.nx, h.ny
                ));
            }
            if h.heights.len() != (h.nx as usize) * (h.ny as usize) {
                return bad(format!(
                    "fines.heights has {} values, expected nx * ny = {}",
                    h.heights.len(),
                    h.nx as usize * h.ny as usize
                ));
            }
            if !(h.cell > 0.0 && in_range(h.cell)) {
                return bad(format!(
                    "fines.cell = {} must be > 0 and at most {MAX_COORDINATE_M} m",
                    h.cell
                ));
            }
            if !h.origin.iter().all(|&x| in_range(x)) {
                return bad(format!(
                    "fines.origin {:?} is not finite or beyond {MAX_COORDINATE_M} m",
                    h.origin
                ));
            }
            if let Some(k) = h.heights.iter().position(|&v| !in_range(v)) {
                return bad(format!(
                    "fines.heights[{k}] = {} is not finite or beyond {MAX_COORDINATE_M} m",
                    h.heights[k]
                ));
            }
            if h.material >= nm {
                return bad(format!(
                    "fines.material = {} but there are {nm} materials",
                    h.material
                ));
            }
        }
        Ok(())
    }
}
