//! The Embree backend (feature `embree`) against the default obvhs backend: the same hits on an
//! instanced rock scene, and images that do not depend on the thread count.
//!
//!     cargo test -p ballast-render --features embree --test embree -- --nocapture

use ballast_render::accel::{Accel, Backend, Ray};
use ballast_render::camera::Camera;
use ballast_render::integrator::PathSettings;
use ballast_render::light::LightingSpec;
use ballast_render::test_scene::{rock_scene, scatter_grains};
use ballast_render::{PreparedScene, RenderScene, RenderSettings};
use glam::Vec3A;

/// 200 rocks over the fines field with 5,000 grains: every kind of instance the renderer draws.
fn scene() -> RenderScene {
    let mut s = rock_scene(200, 0.4, true, 21);
    scatter_grains(&mut s, 5000, 21);
    s
}

fn unit(rng: &mut ballast_core::Rng) -> Vec3A {
    Vec3A::from(rng.unit_vector().map(|x| x as f32))
}

/// Camera-like rays from above, rays leaving the surfaces the first family hit (as shadow and
/// bounce rays do), and rays between random points inside the container.
fn rays(obvhs: &dyn Accel, n: usize, size: f32) -> Vec<Ray> {
    let mut rng = ballast_core::Rng::from_seed(77);
    let mut out = Vec::with_capacity(3 * n);
    let h = size as f64 / 2.0;
    for _ in 0..n {
        let o = Vec3A::new(rng.range(-h, h) as f32, rng.range(-h, h) as f32, 0.8);
        let target = Vec3A::new(rng.range(-h, h) as f32, rng.range(-h, h) as f32, 0.0);
        let d = (target - o).normalize() + 0.05 * unit(&mut rng);
        let r = Ray::new(o, d, f32::INFINITY);
        out.push(r);
        if let Some(hit) = obvhs.intersect(&r) {
            let inst = obvhs.instance(hit.instance);
            let [a, b, c] = obvhs.triangle(hit.instance, hit.triangle);
            let mut n = inst.dir_to_world((b - a).cross(c - a).normalize_or_zero());
            if n.dot(r.dir) > 0.0 {
                n = -n;
            }
            let p = r.origin + r.dir * hit.t;
            let mut w = unit(&mut rng);
            if w.dot(n) < 0.0 {
                w = -w;
            }
            out.push(Ray::new(
                p + n * 2e-6 * (1.0 + p.abs().max_element()),
                w,
                f32::INFINITY,
            ));
        }
        let p = Vec3A::new(rng.range(-h, h) as f32, rng.range(-h, h) as f32, 0.05);
        out.push(Ray::new(p, unit(&mut rng), rng.range(0.01, 0.5) as f32));
    }
    out
}

#[test]
fn embree_hits_agree_with_obvhs_on_random_rays() {
    let scene = scene();
    let a = PreparedScene::build_with(&scene, Backend::Obvhs).unwrap();
    let b = PreparedScene::build_with(&scene, Backend::Embree).unwrap();
    assert_eq!(b.backend(), Backend::Embree);
    let (oa, ob) = (a.accel(), b.accel());
    let rays = rays(oa, 40_000, scene.container.size[0]);
    let first_grain_shape = scene.grains.iter().map(|g| g.shape).min().unwrap();
    let grain_shapes = first_grain_shape..scene.shapes.len() as u32;
    let (mut hits, mut grain_hits, mut miss_mismatch, mut inst_mismatch) = (0, 0, 0, 0);
    let (mut t_off, mut t_off_strict, mut tri_mismatch, mut occ_mismatch) = (0, 0, 0, 0);
    let mut worst_t = 0f32;
    for r in &rays {
        if oa.occluded(r) != ob.occluded(r) {
            occ_mismatch += 1;
        }
        match (oa.intersect(r), ob.intersect(r)) {
            (None, None) => {}
            (Some(ha), Some(hb)) => {
                hits += 1;
                let (ia, ib) = (oa.instance(ha.instance), ob.instance(hb.instance));
                if grain_shapes.contains(&ia.shape) {
                    grain_hits += 1;
                }
                // Records are reordered by obvhs, so compare what they hold, not their index.
                if ia != ib {
                    inst_mismatch += 1;
                    continue;
                }
                // Relative to t, or to the size of the ray's coordinates for hits closer than
                // that: f32 coordinates round at ~6e-8 of their magnitude whatever t is, and a
                // ray leaving a surface hits its neighbours at t of a few micrometres.
                let dt = (ha.t - hb.t).abs();
                worst_t = worst_t.max(dt / ha.t);
                let scale = ha.t.max(r.origin.length() / r.dir.length());
                if dt > 1e-5 * ha.t {
                    t_off_strict += 1;
                }
                if dt > 1e-5 * scale {
                    t_off += 1;
                }
                if oa.triangle(ha.instance, ha.triangle) != ob.triangle(hb.instance, hb.triangle) {
                    tri_mismatch += 1;
                }
            }
            _ => miss_mismatch += 1,
        }
    }
    let n = rays.len();
    eprintln!(
        "{n} rays, {hits} hit in both ({grain_hits} grains); hit/miss differ {miss_mismatch}, \
         instance differs {inst_mismatch}, t off by > 1e-5 of the ray's scale {t_off} (of t \
         {t_off_strict}, worst {worst_t:.2e}), \
         triangle differs {tri_mismatch} (an edge between two), occluded differs {occ_mismatch}"
    );
    // The rays exercise rocks, grains and the fines, not just empty space.
    assert!(
        hits > n / 2 && grain_hits > 100,
        "{hits} hits, {grain_hits} on grains"
    );
    let bad = miss_mismatch + inst_mismatch + t_off;
    assert!(bad * 1000 < n, "{bad} of {n} rays disagree");
    assert!(
        occ_mismatch * 1000 < n,
        "{occ_mismatch} of {n} shadow rays disagree"
    );
}

#[test]
fn embree_images_are_identical_with_one_and_two_threads() {
    let scene = scene();
    let cam = Camera::top_down_pinhole(&scene.container, 32, 28, 40.0);
    let l = [
        LightingSpec::default_sun(),
        LightingSpec::Shade { turbidity: 3.0 },
    ];
    let settings = |threads| RenderSettings {
        spp: 3,
        seed: 5,
        path: PathSettings::default(),
        threads,
        adaptive: None,
        guides: false,
    };
    // Two separate builds as well: the BVH must not depend on anything but the scene.
    let p1 = PreparedScene::build_with(&scene, Backend::Embree).unwrap();
    let p2 = PreparedScene::build_with(&scene, Backend::Embree).unwrap();
    let a = ballast_render::render(&p1, &cam, &l, &settings(1)).unwrap();
    let b = ballast_render::render(&p2, &cam, &l, &settings(2)).unwrap();
    for k in 0..l.len() {
        assert_eq!(a.images[k].1.bits(), b.images[k].1.bits(), "lighting {k}");
    }
    assert_eq!(a.passes, b.passes);
    assert!(a.passes.instance.iter().any(|&i| i > 0), "rocks in view");
    // The obvhs image of the same scene is close (same hits) but was traced by other code.
    let o = PreparedScene::build_with(&scene, Backend::Obvhs).unwrap();
    let c = ballast_render::render(&o, &cam, &l, &settings(2)).unwrap();
    let same_ids = a
        .passes
        .instance
        .iter()
        .zip(&c.passes.instance)
        .filter(|(x, y)| x == y)
        .count();
    assert!(
        same_ids * 100 >= 99 * a.passes.instance.len(),
        "{same_ids} ids agree"
    );
}
