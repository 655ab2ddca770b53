//! Traversal of obvhs's compressed wide BVH8 nodes, written here for speed; the same answers,
//! bit for bit, as obvhs's `ray_traverse` and `ray_traverse_miss`.
//!
//! Why not obvhs's own: its node test builds each child's quantised plane as a float with a
//! scalar load and conversion per byte (48 a node) and folds the 8 box results into the hit mask
//! with a branch per child, and every traversal zeroes a 256-byte stack. Traversal is most of a
//! render (BENCHMARKS.md), and every ray descends the TLAS and one or more BLASes. Here the bytes
//! are widened eight at a time with SSE2 unpacks (exact: a byte is an exact f32), the hit mask is
//! built without branches and the stack is left uninitialised. The box arithmetic is obvhs's,
//! operation for operation (multiply then add, the same max / min order, the same epsilon), and
//! the children are visited in the same order (Ylitie et al. 2017, the octant-sorted slots), so
//! every hit, and every image, stays the same bytes (tests below). Targets other than x86_64
//! use obvhs's own node test.

use std::mem::MaybeUninit;

use obvhs::cwbvh::node::{extract_byte64, CwBvhNode};
use obvhs::cwbvh::{firstbithigh, CwBvh};
use obvhs::ray::Ray;

/// obvhs's node-test epsilon (`cwbvh::node::EPSILON`, crate-private): the near end of every box
/// interval, so a ray never enters a child box behind this distance.
const NODE_EPSILON: f32 = 0.0001;

/// BVH8s built by obvhs are validated shallower than this (its `TRAVERSAL_STACK_SIZE`).
const STACK_SIZE: usize = 32;

/// A node group: the first child or primitive index and the mask of those still to visit.
#[derive(Clone, Copy)]
struct Group {
    base: u32,
    mask: u32,
}

const EMPTY: Group = Group { base: 0, mask: 0 };

/// The octant code obvhs orders children by: its bits are set where the direction is not negative.
#[inline(always)]
fn octant_inv4(d: glam::Vec3A) -> u32 {
    (if d.x < 0.0 { 0 } else { 0x0404_0404 })
        | (if d.y < 0.0 { 0 } else { 0x0202_0202 })
        | (if d.z < 0.0 { 0 } else { 0x0101_0101 })
}

/// Per-child hit bits of `node` for `ray`, laid out as obvhs's `intersect_ray`: internal children
/// in the high byte at their octant-sorted slot, leaves' unary primitive counts in the low 24 bits.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn intersect_node(node: &CwBvhNode, ray: &Ray, oct_inv4: u32) -> u32 {
    let boxes = box_mask(node, ray);
    let (child_bits8, bit_index8) = node.get_child_and_index_bits(oct_inv4);
    let mut hit_mask = 0u32;
    for j in 0..8 {
        let keep = ((boxes >> j) & 1).wrapping_neg();
        hit_mask |= (extract_byte64(child_bits8, j) << extract_byte64(bit_index8, j)) & keep;
    }
    hit_mask
}

/// obvhs's own node test where [`box_mask`]'s SSE2 is not available.
#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
fn intersect_node(node: &CwBvhNode, ray: &Ray, oct_inv4: u32) -> u32 {
    node.intersect_ray(ray, oct_inv4)
}

/// Bit j set where the ray's [epsilon, tmax] interval meets child j's box.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn box_mask(node: &CwBvhNode, ray: &Ray) -> u32 {
    use std::arch::x86_64::*;
    let adj_dir_inv = node.compute_extent() * ray.inv_direction;
    let adj_origin = (glam::Vec3A::from(node.p) - ray.origin) * ray.inv_direction;
    // The near plane of each axis is the max plane where the direction is negative.
    fn pick<'a>(neg: bool, lo: &'a [u8; 8], hi: &'a [u8; 8]) -> (&'a [u8; 8], &'a [u8; 8]) {
        if neg {
            (hi, lo)
        } else {
            (lo, hi)
        }
    }
    let (x_near, x_far) = pick(ray.direction.x < 0.0, &node.child_min_x, &node.child_max_x);
    let (y_near, y_far) = pick(ray.direction.y < 0.0, &node.child_min_y, &node.child_max_y);
    let (z_near, z_far) = pick(ray.direction.z < 0.0, &node.child_min_z, &node.child_max_z);
    // SAFETY: SSE2 is part of the x86_64 baseline; the loads read exactly the 8 bytes of each array.
    unsafe {
        let zero = _mm_setzero_si128();
        // Eight bytes to two vectors of four exact floats (children 0-3 and 4-7).
        let widen = |v: &[u8; 8]| {
            let b = _mm_loadl_epi64(v.as_ptr() as *const __m128i);
            let w = _mm_unpacklo_epi8(b, zero);
            (
                _mm_cvtepi32_ps(_mm_unpacklo_epi16(w, zero)),
                _mm_cvtepi32_ps(_mm_unpackhi_epi16(w, zero)),
            )
        };
        let plane = |q: __m128, scale: f32, offset: f32| {
            _mm_add_ps(_mm_mul_ps(q, _mm_set1_ps(scale)), _mm_set1_ps(offset))
        };
        let (xn0, xn1) = widen(x_near);
        let (xf0, xf1) = widen(x_far);
        let (yn0, yn1) = widen(y_near);
        let (yf0, yf1) = widen(y_far);
        let (zn0, zn1) = widen(z_near);
        let (zf0, zf1) = widen(z_far);
        let eps = _mm_set1_ps(NODE_EPSILON);
        let tmax_ray = _mm_set1_ps(ray.tmax);
        let half = |xn, xf, yn, yf, zn, zf| {
            let tmin = _mm_max_ps(
                plane(xn, adj_dir_inv.x, adj_origin.x),
                _mm_max_ps(
                    plane(yn, adj_dir_inv.y, adj_origin.y),
                    plane(zn, adj_dir_inv.z, adj_origin.z),
                ),
            );
            let tmax = _mm_min_ps(
                plane(xf, adj_dir_inv.x, adj_origin.x),
                _mm_min_ps(
                    plane(yf, adj_dir_inv.y, adj_origin.y),
                    plane(zf, adj_dir_inv.z, adj_origin.z),
                ),
            );
            let tmin = _mm_max_ps(tmin, eps);
            let tmax = _mm_min_ps(tmax, tmax_ray);
            _mm_movemask_ps(_mm_cmple_ps(tmin, tmax)) as u32
        };
        half(xn0, xf0, yn0, yf0, zn0, zf0) | (half(xn1, xf1, yn1, yf1, zn1, zf1) << 4)
    }
}

/// Walks `bvh` for `ray`, calling `primitive(ray, index)` (the leaf-order primitive index) for
/// every primitive whose leaf box the ray meets; the callback may shorten `ray.tmax` and returns
/// true to stop the walk.
#[inline(always)]
fn walk(bvh: &CwBvh, ray: &mut Ray, mut primitive: impl FnMut(&mut Ray, u32) -> bool) {
    if bvh.nodes.is_empty() {
        return;
    }
    let oct_inv4 = octant_inv4(ray.direction);
    let mut stack = [MaybeUninit::<Group>::uninit(); STACK_SIZE];
    let mut depth = 0usize;
    let mut nodes = Group {
        base: 0,
        mask: 0x8000_0000,
    };
    let mut prims = EMPTY;
    loop {
        while prims.mask != 0 {
            let i = firstbithigh(prims.mask);
            prims.mask &= !(1 << i);
            if primitive(ray, prims.base + i) {
                return;
            }
        }
        if nodes.mask & 0xff00_0000 != 0 {
            let hits_imask = nodes.mask;
            let offset = firstbithigh(hits_imask);
            nodes.mask &= !(1 << offset);
            if nodes.mask & 0xff00_0000 != 0 {
                stack[depth] = MaybeUninit::new(nodes);
                depth = (depth + 1).min(STACK_SIZE - 1);
            }
            let slot = (offset - 24) ^ (oct_inv4 & 0xff);
            let relative = (hits_imask & !(u32::MAX << slot)).count_ones();
            let node = &bvh.nodes[(nodes.base + relative) as usize];
            let hits = intersect_node(node, ray, oct_inv4);
            nodes = Group {
                base: node.child_base_idx,
                mask: (hits & 0xff00_0000) | node.imask as u32,
            };
            prims = Group {
                base: node.primitive_base_idx,
                mask: hits & 0x00ff_ffff,
            };
        } else {
            nodes = EMPTY;
        }
        if prims.mask == 0 && nodes.mask & 0xff00_0000 == 0 {
            if depth == 0 {
                return;
            }
            depth -= 1;
            // SAFETY: slots below `depth` were written by the pushes above.
            nodes = unsafe { stack[depth].assume_init() };
        }
    }
}

/// The closest primitive hit: `hit(ray, index)` gives the primitive's t (infinity for a miss;
/// values not below the current `tmax` are ignored). Returns (t, leaf-order index) as obvhs's
/// `ray_traverse` finds them.
#[inline(always)]
pub fn closest(bvh: &CwBvh, ray: Ray, mut hit: impl FnMut(&Ray, u32) -> f32) -> Option<(f32, u32)> {
    let mut r = ray;
    let mut best = None;
    walk(bvh, &mut r, |r, i| {
        let t = hit(r, i);
        if t < r.tmax {
            best = Some((t, i));
            r.tmax = t;
        }
        false
    });
    best
}

/// Whether any primitive is hit before `ray.tmax`: `hit(ray, index)` as in [`closest`].
#[inline(always)]
pub fn any(bvh: &CwBvh, ray: Ray, mut hit: impl FnMut(&Ray, u32) -> f32) -> bool {
    let mut r = ray;
    let mut found = false;
    walk(bvh, &mut r, |r, i| {
        found = hit(r, i) < r.tmax;
        found
    });
    found
}

#[cfg(test)]
mod tests {
    use super::*;
    use ballast_core::Rng;
    use glam::Vec3A;
    use obvhs::cwbvh::builder::build_cwbvh_from_tris;
    use obvhs::ray::RayHit;
    use obvhs::triangle::Triangle;
    use obvhs::BvhBuildParams;
    use std::time::Duration;

    /// A lumpy closed rock-like mesh of `n` x 2n quads, so rays meet many overlapping leaf boxes.
    fn rock(n: usize, seed: u64) -> Vec<Triangle> {
        let mut rng = Rng::from_seed(seed);
        let bumps: Vec<f32> = (0..(n + 1) * (2 * n + 1))
            .map(|_| rng.range(0.8, 1.2) as f32)
            .collect();
        let point = |i: usize, j: usize| {
            let th = std::f32::consts::PI * i as f32 / n as f32;
            let ph = std::f32::consts::PI * j as f32 / n as f32;
            let r = bumps[i * (2 * n + 1) + j % (2 * n)];
            Vec3A::new(
                r * th.sin() * ph.cos() * 1.4,
                r * th.sin() * ph.sin(),
                r * th.cos() * 0.7,
            )
        };
        let mut tris = Vec::new();
        for i in 0..n {
            for j in 0..2 * n {
                let (a, b, c, d) = (
                    point(i, j),
                    point(i + 1, j),
                    point(i + 1, j + 1),
                    point(i, j + 1),
                );
                tris.push(Triangle {
                    v0: a,
                    v1: b,
                    v2: c,
                });
                tris.push(Triangle {
                    v0: a,
                    v1: c,
                    v2: d,
                });
            }
        }
        tris
    }

    fn random_dir(rng: &mut Rng) -> Vec3A {
        loop {
            let v = Vec3A::new(
                rng.range(-1.0, 1.0) as f32,
                rng.range(-1.0, 1.0) as f32,
                rng.range(-1.0, 1.0) as f32,
            );
            if v.length_squared() > 1e-4 && v.length_squared() <= 1.0 {
                // Some axis-aligned directions too: zero components take safe_inverse's branch.
                return match rng.index(8) {
                    0 => Vec3A::new(v.x, 0.0, 0.0).normalize(),
                    1 => Vec3A::new(v.x, v.y, 0.0).normalize(),
                    _ => v.normalize(),
                };
            }
        }
    }

    #[test]
    fn hits_and_misses_are_obvhs_bit_for_bit() {
        let mut rng = Rng::from_seed(7);
        for (k, params) in [BvhBuildParams::slow_build(), BvhBuildParams::fast_build()]
            .into_iter()
            .enumerate()
        {
            let tris = rock(40 + 13 * k, k as u64);
            let params = BvhBuildParams {
                pre_split: false,
                ..params
            };
            let bvh = build_cwbvh_from_tris(&tris, params, &mut Duration::default());
            let tri = |i: u32| tris[bvh.primitive_indices[i as usize] as usize];
            let (mut hits, mut misses) = (0, 0);
            for n in 0..60_000 {
                // Rays from outside, from inside and from on the surface (the renderer's shadow
                // and bounce rays start on a rock), some cut short.
                let origin = match n % 3 {
                    0 => random_dir(&mut rng) * 2.5,
                    1 => random_dir(&mut rng) * rng.range(0.0, 0.6) as f32,
                    _ => {
                        let t = tri(rng.index(tris.len()) as u32);
                        (t.v0 + t.v1 + t.v2) / 3.0
                    }
                };
                let dir = if n % 3 == 0 {
                    (random_dir(&mut rng) * 0.5 - origin).normalize()
                } else {
                    random_dir(&mut rng)
                };
                let tmax = if n % 4 == 0 {
                    rng.range(0.0, 2.0) as f32
                } else {
                    f32::INFINITY
                };
                let ray = Ray::new(origin, dir, 0.0, tmax);
                let mut want = RayHit::none();
                let want_hit = bvh.ray_traverse(ray, &mut want, |r, i| tri(i as u32).intersect(r));
                let got = closest(&bvh, ray, |r, i| tri(i).intersect(r));
                if want_hit {
                    hits += 1;
                    let (t, i) = got.expect("obvhs hit, ours missed");
                    assert_eq!((t.to_bits(), i), (want.t.to_bits(), want.primitive_id));
                } else {
                    misses += 1;
                    assert!(got.is_none(), "ours hit, obvhs missed: {got:?}");
                }
                let want_miss = bvh.ray_traverse_miss(ray, |r, i| tri(i as u32).intersect(r));
                assert_eq!(any(&bvh, ray, |r, i| tri(i).intersect(r)), !want_miss);
                // The box test alone, on every node, against obvhs's.
                let node = &bvh.nodes[n % bvh.nodes.len()];
                let oct = octant_inv4(dir);
                assert_eq!(
                    intersect_node(node, &ray, oct),
                    node.intersect_ray(&ray, oct)
                );
            }
            assert!(
                hits > 10_000 && misses > 4_000,
                "{hits} hits, {misses} misses"
            );
        }
    }

    #[test]
    fn an_empty_bvh_is_never_hit() {
        let bvh = CwBvh::default();
        let ray = Ray::new(Vec3A::ZERO, Vec3A::Z, 0.0, f32::INFINITY);
        assert!(closest(&bvh, ray, |_, _| 0.5).is_none());
        assert!(!any(&bvh, ray, |_, _| 0.5));
    }
}
