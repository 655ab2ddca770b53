//! The instance pass of real settled scenes (dense layout, fi7 / fi23 / fi39) against an
//! independent z-buffer rasteriser of the same geometry: every particle the geometry says is
//! visible is in the pass, every id in the pass is visible, and pixels and depths agree.
//!
//! The rasteriser shares nothing with the path tracer but the camera model: it projects every
//! triangle of every coarse particle, small particle, grain and the fines surface in f64 and
//! keeps, at each pixel centre, the nearest surface (perspective-correct depth). The tracer's
//! pass comes from f32 BVH traversal of the same scene, so they can differ only where two
//! surfaces are within f32 rounding of each other at a pixel centre.

use std::collections::{BTreeMap, BTreeSet};

use ballast_dataset::config::Config;
use ballast_dataset::scene::plan_scene;
use ballast_render::camera::Camera;
use ballast_render::passes::render_passes;
use ballast_render::{PreparedScene, RenderScene, Transform};
use ballast_shapes::Library;

/// Nearest surface per pixel centre.
struct ZBuffer {
    width: usize,
    height: usize,
    depth: Vec<f64>,
    id: Vec<u32>,
    /// Distance (pixels) from the pixel centre to the nearest edge of the triangle seen there.
    edge: Vec<f64>,
}

impl ZBuffer {
    fn new(cam: &Camera) -> Self {
        let n = (cam.width * cam.height) as usize;
        ZBuffer {
            width: cam.width as usize,
            height: cam.height as usize,
            depth: vec![f64::INFINITY; n],
            id: vec![0; n],
            edge: vec![f64::INFINITY; n],
        }
    }

    /// Rasterises one world-space triangle with the pixel-centre rule of the id pass (a centre
    /// on an edge is covered) and a perspective-correct depth (1/z is affine on the image).
    fn triangle(&mut self, cam: &Camera, v: [[f64; 3]; 3], id: u32) {
        let p = v.map(|x| cam.project(x));
        if p.iter().any(|q| q.2 <= 0.0) {
            return;
        }
        let area = (p[1].0 - p[0].0) * (p[2].1 - p[0].1) - (p[1].1 - p[0].1) * (p[2].0 - p[0].0);
        if area == 0.0 {
            return;
        }
        let x0 = p
            .iter()
            .map(|q| q.0)
            .fold(f64::INFINITY, f64::min)
            .ceil()
            .max(0.0);
        let y0 = p
            .iter()
            .map(|q| q.1)
            .fold(f64::INFINITY, f64::min)
            .ceil()
            .max(0.0);
        let x1 = p
            .iter()
            .map(|q| q.0)
            .fold(f64::NEG_INFINITY, f64::max)
            .floor()
            .min(self.width as f64 - 1.0);
        let y1 = p
            .iter()
            .map(|q| q.1)
            .fold(f64::NEG_INFINITY, f64::max)
            .floor()
            .min(self.height as f64 - 1.0);
        if x0 > x1 || y0 > y1 {
            return;
        }
        let edge = |a: (f64, f64, f64), b: (f64, f64, f64), x: f64, y: f64| {
            (b.0 - a.0) * (y - a.1) - (b.1 - a.1) * (x - a.0)
        };
        for py in y0 as usize..=y1 as usize {
            for px in x0 as usize..=x1 as usize {
                let (x, y) = (px as f64, py as f64);
                // Barycentric weights of vertices 0, 1, 2.
                let l0 = edge(p[1], p[2], x, y) / area;
                let l1 = edge(p[2], p[0], x, y) / area;
                let l2 = edge(p[0], p[1], x, y) / area;
                if l0 < 0.0 || l1 < 0.0 || l2 < 0.0 {
                    continue;
                }
                let z = 1.0 / (l0 / p[0].2 + l1 / p[1].2 + l2 / p[2].2);
                let k = py * self.width + px;
                if z < self.depth[k] {
                    self.depth[k] = z;
                    self.id[k] = id;
                    let len = |a: (f64, f64, f64), b: (f64, f64, f64)| (b.0 - a.0).hypot(b.1 - a.1);
                    self.edge[k] = (l0 * area.abs() / len(p[1], p[2]))
                        .min(l1 * area.abs() / len(p[2], p[0]))
                        .min(l2 * area.abs() / len(p[0], p[1]));
                }
            }
        }
    }

    /// Every surface of a render scene: instances (with their ids), grains (id 0) and the
    /// fines height field (id 0), triangulated as the renderer's DDA does.
    fn scene(cam: &Camera, rs: &RenderScene) -> Self {
        let mut zb = ZBuffer::new(cam);
        let placed = |tf: &Transform, v: [f32; 3]| -> [f64; 3] {
            let [x, y, z, w] = tf.rotation.map(f64::from);
            let n = (x * x + y * y + z * z + w * w).sqrt();
            let (q, w) = ([x / n, y / n, z / n], w / n);
            let p = v.map(|c| c as f64 * tf.scale as f64);
            let cross = |a: [f64; 3], b: [f64; 3]| {
                [
                    a[1] * b[2] - a[2] * b[1],
                    a[2] * b[0] - a[0] * b[2],
                    a[0] * b[1] - a[1] * b[0],
                ]
            };
            // v' = v + 2w (q x v) + 2 q x (q x v) for a unit quaternion (q, w).
            let t = cross(q, p).map(|c| 2.0 * c);
            let u = cross(q, t);
            std::array::from_fn(|k| tf.translation[k] as f64 + p[k] + w * t[k] + u[k])
        };
        let mut draw = |shape: u32, tf: &Transform, id: u32| {
            let s = &rs.shapes[shape as usize];
            let world: Vec<[f64; 3]> = s.vertices.iter().map(|&v| placed(tf, v)).collect();
            for t in &s.triangles {
                zb.triangle(cam, t.map(|i| world[i as usize]), id);
            }
        };
        for i in &rs.instances {
            draw(i.shape, &i.transform, i.particle_id);
        }
        for g in &rs.grains {
            draw(g.shape, &g.transform, 0);
        }
        let f = rs
            .fines
            .as_ref()
            .expect("generate scenes have a fines surface");
        let vert = |i: usize, j: usize| {
            [
                (f.origin[0] + i as f32 * f.cell) as f64,
                (f.origin[1] + j as f32 * f.cell) as f64,
                f.heights[j * f.nx as usize + i] as f64,
            ]
        };
        for j in 0..f.ny as usize - 1 {
            for i in 0..f.nx as usize - 1 {
                let (a, b, c, d) = (
                    vert(i, j),
                    vert(i + 1, j),
                    vert(i + 1, j + 1),
                    vert(i, j + 1),
                );
                zb.triangle(cam, [a, b, c], 0);
                zb.triangle(cam, [a, c, d], 0);
            }
        }
        zb
    }
}

fn check(fi: &str) {
    let text = format!(
        "seed = 11\ngradations = [\"{fi}\"]\n[pile]\nlayout = \"dense\"\n[render]\nresolution = 256\nspp = 1\n"
    );
    let config = Config::parse(&text, "visible_ids.toml").unwrap();
    let g = config.gradations[0]
        .resolve(std::path::Path::new("."))
        .unwrap();
    let lib = Library::builtin();
    let id = &config.scene_ids()[0];
    let plan = plan_scene(&config, &lib, &g, 0, id).unwrap();
    let prepared = PreparedScene::build(&plan.render).unwrap();
    let pass = render_passes(&prepared, plan.top());
    let zb = ZBuffer::scene(plan.top(), &plan.render);

    let count = |ids: &[u32]| {
        let mut m: BTreeMap<u32, usize> = BTreeMap::new();
        for &i in ids.iter().filter(|&&i| i != 0) {
            *m.entry(i).or_default() += 1;
        }
        m
    };
    let traced = count(&pass.instance);
    let raster = count(&zb.id);
    let n = pass.instance.len();
    let differ = (0..n).filter(|&k| pass.instance[k] != zb.id[k]).count();
    // Where both see the same particle, the traced depth is that surface's depth. Id 0 is
    // several surfaces (fines, small particles, grains): at an edge between two of them the
    // two methods may pick either, so there only the count of such pixels is bounded.
    let same = |k: &usize| pass.instance[*k] == zb.id[*k] && zb.depth[*k].is_finite();
    let depth_error = |k: usize| (pass.depth[k] as f64 - zb.depth[k]).abs();
    // A camera ray is f32: at 0.6 m its origin and direction are good to ~1e-7 m, so where the
    // pixel centre lies within that of the edge of the triangle it sees, the traced ray may
    // pass on the other side of the edge. On a silhouette ridge of a non-convex rock it then
    // hits the same rock centimetres deeper. Those pixels (within 1e-3 px, i.e. ~2 um, of an
    // edge) are counted instead of held to the depth bound; every other pixel must match.
    let on_edge = |k: &usize| zb.edge[*k] < 1e-3;
    let worst_depth = (0..n)
        .filter(|k| same(k) && zb.id[*k] != 0 && !on_edge(k))
        .map(depth_error)
        .fold(0.0, f64::max);
    let grazing = (0..n)
        .filter(|k| same(k) && zb.id[*k] != 0 && on_edge(k) && depth_error(*k) > 2e-5)
        .count();
    let fines_edges = (0..n)
        .filter(|k| same(k) && zb.id[*k] == 0 && depth_error(*k) > 2e-5)
        .count();
    let worst_area = raster
        .iter()
        .map(|(i, &a)| a.abs_diff(*traced.get(i).unwrap_or(&0)))
        .max()
        .unwrap_or(0);
    eprintln!(
        "{fi}: {} particles, {} visible to the rasteriser, {} in the pass; {differ} of {n} \
         pixels differ; worst area difference {worst_area} px; worst particle depth difference \
         {worst_depth:.2e} m; {grazing} pixels grazing an edge deeper; {fines_edges} id-0 \
         pixels on another id-0 surface",
        plan.scene.pile.particles.len(),
        raster.len(),
        traced.len()
    );
    // The pass holds real particles only, and exactly those the geometry shows (a particle
    // showing at one or two pixel centres may tie with a neighbour at f32 precision).
    let all: BTreeSet<u32> = plan.scene.pile.particles.iter().map(|p| p.id).collect();
    assert!(
        traced.keys().all(|i| all.contains(i)),
        "unknown id in the pass"
    );
    for (i, &a) in &raster {
        assert!(
            traced.contains_key(i) || a <= 2,
            "{fi}: particle {i} covers {a} px in the geometry but is missing from the pass"
        );
    }
    for (i, &a) in &traced {
        assert!(
            raster.contains_key(i) || a <= 2,
            "{fi}: particle {i} has {a} px in the pass but the geometry hides it"
        );
    }
    assert!(
        raster.len() > 100,
        "{fi}: only {} visible particles",
        raster.len()
    );
    assert!(
        differ * 10_000 <= n,
        "{fi}: {differ} of {n} pixels have another id than the geometry's nearest surface"
    );
    assert!(worst_area <= 2, "{fi}: a mask differs by {worst_area} px");
    assert!(worst_depth < 2e-5, "{fi}: depth differs by {worst_depth} m");
    assert!(
        grazing * 10_000 <= n,
        "{fi}: {grazing} pixels on a triangle edge see a deeper surface"
    );
    assert!(
        fines_edges * 2000 <= n,
        "{fi}: {fines_edges} id-0 pixels see another surface"
    );
}

#[test]
fn fi7_dense_pass_shows_exactly_the_visible_particles() {
    check("fi7");
}

#[test]
fn fi23_dense_pass_shows_exactly_the_visible_particles() {
    check("fi23");
}

#[test]
fn fi39_dense_pass_shows_exactly_the_visible_particles() {
    check("fi39");
}
