//! Seeded 3-D simplex gradient noise and fractal sums (written here: a few lines, exact control
//! over the output, and DEPENDENCIES.md advises against the `noise` crate).
//!
//! Why simplex and why rotated: value noise on a cubic lattice shows its grid as axis-aligned
//! squares wherever it is thresholded into speckle, and a detector trained on such images can
//! learn the grid instead of the stone (the isotropy test of [`super::procedural`] measures it).
//! Simplex noise has no cubic cells, its gradients come from a table of 32 directions spread
//! evenly over the sphere (not the 12 cube edges of Perlin's), and every evaluation first
//! rotates the point by a fixed generic rotation, octave after octave, so no lattice direction
//! lines up with the object axes or with the lattice of another octave. All constants are
//! literals and the arithmetic is plain f32, so the values are the same on every platform.

use glam::{Mat3A, Vec3A};

/// 32 unit gradients on a Fibonacci sphere.
const GRADIENTS: [[f32; 3]; 32] = [
    [0.248039, 0.000000, 0.968750],
    [-0.311717, -0.285558, 0.906250],
    [0.046925, 0.534681, 0.843750],
    [0.379799, -0.495380, 0.781250],
    [-0.684640, 0.121103, 0.718750],
    [0.636650, 0.404985, 0.656250],
    [-0.208890, -0.777062, 0.593750],
    [-0.390487, 0.751860, 0.531250],
    [0.829732, -0.303017, 0.468750],
    [-0.844632, -0.348652, 0.406250],
    [0.398017, 0.850540, 0.343750],
    [0.287203, -0.915649, 0.281250],
    [-0.844257, 0.489264, 0.218750],
    [0.964680, 0.212082, 0.156250],
    [-0.572596, -0.814459, 0.093750],
    [-0.128448, 0.991224, 0.031250],
    [0.764276, -0.644132, -0.031250],
    [-0.994746, -0.041136, -0.093750],
    [0.700123, 0.696716, -0.156250],
    [-0.045073, -0.974739, -0.218750],
    [-0.614847, 0.736792, -0.281250],
    [0.930675, -0.125221, -0.343750],
    [-0.750069, -0.521879, -0.406250],
    [0.193875, 0.861792, -0.468750],
    [0.421219, -0.735084, -0.531250],
    [-0.766584, 0.244561, -0.593750],
    [0.684968, 0.316473, -0.656250],
    [-0.268416, -0.641367, -0.718750],
    [-0.211268, 0.587379, -0.781250],
    [0.475113, -0.249706, -0.843750],
    [-0.408779, -0.107753, -0.906250],
    [0.134149, 0.208632, -0.968750],
];

/// A rotation by 0.9 rad about (0.4, 0.7, -0.3) (columns of the matrix).
const ROTATION: Mat3A = Mat3A::from_cols_array(&[
    0.703_424, -0.1300051, -0.6987799, 0.4163543, 0.8721655, 0.2568587, 0.5760588, -0.4716206,
    0.6676304,
]);

/// Scale that brings the kernel sum to about [-1, 1]: at 70 (the usual factor for r² = 0.6)
/// 400 000 samples reached at most 0.65 with this table and r² = 0.5; 105 gives 0.97.
const SCALE: f32 = 105.0;

/// The simplex lattice's unskewing factor in 3-D, (1 - 1/sqrt(4)) / 3.
const G3: f32 = 1.0 / 6.0;

#[inline]
fn hash3(x: i32, y: i32, z: i32, seed: u32) -> u32 {
    let mut h = seed ^ 0x9e37_79b9;
    h ^= (x as u32).wrapping_mul(0x8da6_b343);
    h ^= (y as u32).wrapping_mul(0xd816_3841);
    h ^= (z as u32).wrapping_mul(0xcb1a_b31f);
    h ^= h >> 16;
    h = h.wrapping_mul(0x7feb_352d);
    h ^= h >> 15;
    h = h.wrapping_mul(0x846c_a68b);
    h ^ (h >> 16)
}

#[inline]
fn gradient(x: i32, y: i32, z: i32, seed: u32) -> Vec3A {
    Vec3A::from(GRADIENTS[(hash3(x, y, z, seed) >> 27) as usize])
}

/// A unit direction drawn from `seed` (one of 32 spread over the sphere): a per-object grain or
/// bedding direction.
#[inline]
pub fn direction(seed: u32) -> Vec3A {
    gradient(0, 0, 0, seed ^ 0x51ed_270b)
}

/// Simplex noise in about [-1, 1] (not rotated) and its analytic gradient.
///
/// Branch-free: which simplex of the cell holds the point is decided by three comparisons
/// combined as masks, and corners beyond the kernel's reach add an exact zero instead of being
/// skipped. Both choices were branches the CPU could not predict (the point falls in any of six
/// simplices, and one to three of the four corners reach it), and every shading point evaluates
/// about twenty of these. The values are the bits of the branching version
/// (`tests::branching_simplex`): the same arithmetic in the same order, and adding +0 or -0 to a
/// sum that starts at +0 leaves it unchanged.
#[inline]
pub fn simplex_grad(p: Vec3A, seed: u32) -> (f32, Vec3A) {
    let (cell, d0) = skew(p);
    let (i, j, k) = (cell.x as i32, cell.y as i32, cell.z as i32);
    let mut sum = (0.0f32, Vec3A::ZERO);
    for (o, d) in corners(d0, simplex_corners(d0)) {
        // max(t, 0): a corner out of reach contributes t⁴ = 0 times finite values.
        let t = (0.5 - d.length_squared()).max(0.0);
        add_corner(&mut sum, t, d, gradient(i + o[0], j + o[1], k + o[2], seed));
    }
    (SCALE * sum.0, sum.1 * SCALE)
}

/// Adds a corner's kernel t⁴ (g · d) and its gradient to the running (value, gradient).
#[inline]
fn add_corner(sum: &mut (f32, Vec3A), t: f32, d: Vec3A, gr: Vec3A) {
    let gd = gr.dot(d);
    let t2 = t * t;
    let t4 = t2 * t2;
    sum.0 += t4 * gd;
    sum.1 += gr * t4 - d * (8.0 * t * t2 * gd);
}

/// The lattice cell of `p` in the skewed frame and `p`'s offset from its first corner.
#[inline]
fn skew(p: Vec3A) -> (Vec3A, Vec3A) {
    const F3: f32 = 1.0 / 3.0;
    let s = (p.x + p.y + p.z) * F3;
    let cell = (p + Vec3A::splat(s)).floor();
    let t = (cell.x + cell.y + cell.z) * G3;
    (cell, p - (cell - Vec3A::splat(t)))
}

/// The four corners of the simplex (lattice offsets and the point's offsets from them), given
/// its second and third corners.
#[inline]
fn corners(d0: Vec3A, (o1, o2): ([i32; 3], [i32; 3])) -> [([i32; 3], Vec3A); 4] {
    let off = |o: [i32; 3]| Vec3A::new(o[0] as f32, o[1] as f32, o[2] as f32);
    [
        ([0, 0, 0], d0),
        (o1, d0 - off(o1) + Vec3A::splat(G3)),
        (o2, d0 - off(o2) + Vec3A::splat(2.0 * G3)),
        ([1, 1, 1], d0 - Vec3A::splat(1.0 - 3.0 * G3)),
    ]
}

/// The second and third corners of the simplex that holds offset `d0` within its cell, as
/// masks of the comparisons x >= y, y >= z, x >= z (ties broken as the usual six-way branch).
#[inline]
fn simplex_corners(d0: Vec3A) -> ([i32; 3], [i32; 3]) {
    let a = d0.x >= d0.y;
    let b = d0.y >= d0.z;
    let c = d0.x >= d0.z;
    let bit = |v: bool| v as i32;
    (
        [bit(a & (b | c)), bit(!a & b), bit(!b & !(a & c))],
        [
            bit(a | (b & c)),
            bit(!a | b),
            bit((a & !b) | (!a & !(b & c))),
        ],
    )
}

/// Rotated simplex noise mapped to [0, 1) (about 0.5 on average), lattice spacing about 1.
#[inline]
pub fn noise(p: Vec3A, seed: u32) -> f32 {
    (0.5 + 0.5 * simplex_grad(ROTATION * p, seed).0).clamp(0.0, 0.999_999)
}

/// Gradient of [`fbm`] (the value is not needed by the bump mapping).
#[inline]
pub fn fbm_grad(p: Vec3A, octaves: u32, seed: u32) -> Vec3A {
    // d/dp of 0.5 + 0.5 Σ a_k s(M_k p) / Σ a_k with M_k = f_k R^(k+1): 0.5 Σ a_k M_kᵀ ∇s / Σ a_k.
    let (mut g, mut amp, mut norm, mut freq) = (Vec3A::ZERO, 1.0, 0.0, 1.0);
    let mut q = ROTATION * p;
    let mut back = ROTATION.transpose();
    for k in 0..octaves {
        let (_, gs) = simplex_grad(q, seed.wrapping_add(k * 1013));
        g += back * gs * (amp * freq);
        norm += amp;
        amp *= 0.5;
        freq *= 2.03;
        q = ROTATION * q * 2.03;
        back *= ROTATION.transpose();
    }
    g * (0.5 / norm)
}

/// Gradient of a ridged fractal sum, h = Σ a_k (1 - |s_k|) / Σ a_k over `octaves` rotated
/// simplex noises s_k (lacunarity 2.03, gain 0.5). Its relief has creases where a noise crosses
/// zero, which read as the ridges and steps of a fracture surface; the smooth [`fbm`] reads as
/// weathered, rounded rock.
#[inline]
pub fn ridged_grad(p: Vec3A, octaves: u32, seed: u32) -> Vec3A {
    let (mut g, mut amp, mut norm, mut freq) = (Vec3A::ZERO, 1.0, 0.0, 1.0);
    let mut q = ROTATION * p;
    let mut back = ROTATION.transpose();
    for k in 0..octaves {
        let (v, gs) = simplex_grad(q, seed.wrapping_add(k * 7919));
        g -= back * gs * (amp * freq * v.signum());
        norm += amp;
        amp *= 0.5;
        freq *= 2.03;
        q = ROTATION * q * 2.03;
        back *= ROTATION.transpose();
    }
    g / norm
}

/// Fractal sum of `octaves` rotated simplex noises (lacunarity 2.03, gain 0.5), mapped to
/// [0, 1) with mean about 0.5.
#[inline]
pub fn fbm(p: Vec3A, octaves: u32, seed: u32) -> f32 {
    let (mut sum, mut amp, mut norm) = (0.0, 1.0, 0.0);
    let mut q = ROTATION * p;
    for k in 0..octaves {
        sum += amp * simplex_grad(q, seed.wrapping_add(k * 1013)).0;
        norm += amp;
        amp *= 0.5;
        q = ROTATION * q * 2.03;
    }
    (0.5 + 0.5 * sum / norm).clamp(0.0, 0.999_999)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The branching simplex noise that [`simplex_grad`] replaced, kept as its reference.
    fn branching_simplex(p: Vec3A, seed: u32) -> (f32, Vec3A) {
        let (cell, d0) = skew(p);
        let (i, j, k) = (cell.x as i32, cell.y as i32, cell.z as i32);
        let mut sum = (0.0f32, Vec3A::ZERO);
        for (o, d) in corners(d0, branching_corners(d0)) {
            let t = 0.5 - d.length_squared();
            if t > 0.0 {
                add_corner(&mut sum, t, d, gradient(i + o[0], j + o[1], k + o[2], seed));
            }
        }
        (SCALE * sum.0, sum.1 * SCALE)
    }

    /// The six-way branch that [`simplex_corners`] replaced.
    fn branching_corners(d0: Vec3A) -> ([i32; 3], [i32; 3]) {
        if d0.x >= d0.y {
            if d0.y >= d0.z {
                ([1, 0, 0], [1, 1, 0])
            } else if d0.x >= d0.z {
                ([1, 0, 0], [1, 0, 1])
            } else {
                ([0, 0, 1], [1, 0, 1])
            }
        } else if d0.y < d0.z {
            ([0, 0, 1], [0, 1, 1])
        } else if d0.x < d0.z {
            ([0, 1, 0], [0, 1, 1])
        } else {
            ([0, 1, 0], [1, 1, 0])
        }
    }

    #[test]
    fn branch_free_simplex_gives_the_bits_of_the_branching_one() {
        let mut rng = ballast_core::Rng::from_seed(21);
        let mut pts: Vec<Vec3A> = (0..1_000_000)
            .map(|k| {
                let scale = [0.01, 1.0, 30.0, 4000.0][k % 4];
                Vec3A::new(
                    rng.range(-scale, scale) as f32,
                    rng.range(-scale, scale) as f32,
                    rng.range(-scale, scale) as f32,
                )
            })
            .collect();
        // Lattice points, cell faces and the ties between the offset's components.
        for a in -3..=3 {
            for b in -3..=3 {
                for c in -3..=3 {
                    let v = Vec3A::new(a as f32, b as f32, c as f32);
                    pts.extend([v, v * 0.5, v * (1.0 / 3.0), v * 0.25 + Vec3A::splat(0.125)]);
                }
            }
        }
        for p in pts {
            for seed in [0u32, 0x9e37_79b9] {
                let (n, g) = simplex_grad(p, seed);
                let (rn, rg) = branching_simplex(p, seed);
                assert_eq!(n.to_bits(), rn.to_bits(), "{p}");
                assert_eq!(
                    g.to_array().map(f32::to_bits),
                    rg.to_array().map(f32::to_bits),
                    "{p}"
                );
            }
        }
    }

    #[test]
    fn simplex_corner_masks_are_the_six_way_branch() {
        for x in [-1.0f32, 0.0, 1.0] {
            for y in [-1.0f32, 0.0, 1.0] {
                for z in [-1.0f32, 0.0, 1.0] {
                    let d = Vec3A::new(x, y, z);
                    let want = branching_corners(d);
                    assert_eq!(simplex_corners(d), want, "{d}");
                }
            }
        }
    }

    #[test]
    fn analytic_gradients_match_finite_differences() {
        let h = 1e-3;
        for i in 0..200 {
            let p = Vec3A::new(
                i as f32 * 0.37 + 0.1,
                i as f32 * 0.21 - 3.0,
                (i % 7) as f32 * 0.53,
            );
            let (_, g) = simplex_grad(p, 4);
            let fd = |f: &dyn Fn(Vec3A) -> f32| {
                Vec3A::new(
                    f(p + Vec3A::X * h) - f(p - Vec3A::X * h),
                    f(p + Vec3A::Y * h) - f(p - Vec3A::Y * h),
                    f(p + Vec3A::Z * h) - f(p - Vec3A::Z * h),
                ) / (2.0 * h)
            };
            let s = fd(&|q| simplex_grad(q, 4).0);
            assert!((s - g).abs().max_element() < 2e-2, "{p}: {s} vs {g}");
            // fbm clamps only outside its range, which these points do not reach.
            let f = fd(&|q| fbm(q, 3, 9));
            let fg = fbm_grad(p, 3, 9);
            assert!((f - fg).abs().max_element() < 2e-2, "fbm {p}: {f} vs {fg}");
        }
    }

    #[test]
    fn ridged_gradient_matches_finite_differences_off_the_creases() {
        let ridged = |q: Vec3A| {
            let (mut h, mut amp, mut norm) = (0.0, 1.0, 0.0);
            let mut r = ROTATION * q;
            for k in 0..2u32 {
                h += amp * (1.0 - simplex_grad(r, 5u32.wrapping_add(k * 7919)).0.abs());
                norm += amp;
                amp *= 0.5;
                r = ROTATION * r * 2.03;
            }
            h / norm
        };
        let h = 1e-3;
        let mut checked = 0;
        for i in 0..300 {
            let p = Vec3A::new(
                i as f32 * 0.29 + 0.3,
                i as f32 * 0.17 - 2.0,
                (i % 5) as f32 * 0.61,
            );
            let g = ridged_grad(p, 2, 5);
            let fd = Vec3A::new(
                ridged(p + Vec3A::X * h) - ridged(p - Vec3A::X * h),
                ridged(p + Vec3A::Y * h) - ridged(p - Vec3A::Y * h),
                ridged(p + Vec3A::Z * h) - ridged(p - Vec3A::Z * h),
            ) / (2.0 * h);
            // Across a crease the difference quotient averages two slopes; skip those points.
            let near_crease = (0..2u32).any(|k| {
                let r = (0..=k).fold(
                    ROTATION * p,
                    |r, j| if j == 0 { r } else { ROTATION * r * 2.03 },
                );
                simplex_grad(r, 5u32.wrapping_add(k * 7919)).0.abs() < 0.05
            });
            if near_crease {
                continue;
            }
            checked += 1;
            assert!((fd - g).abs().max_element() < 3e-2, "{p}: {fd} vs {g}");
        }
        assert!(checked > 200, "only {checked} points off the creases");
    }

    #[test]
    fn noise_is_continuous_spans_the_unit_range_and_is_centred() {
        let mut prev = noise(Vec3A::new(0.0, 0.0, 0.5), 1);
        let (mut lo, mut hi, mut sum) = (1.0f32, 0.0f32, 0.0f64);
        let n = 20_000;
        for i in 1..=n {
            let p = Vec3A::new(i as f32 * 0.003, i as f32 * 0.002, 0.5 + i as f32 * 1e-4);
            let v = noise(p, 1);
            assert!((0.0..1.0).contains(&v));
            assert!((v - prev).abs() < 0.05, "jump at {p}");
            prev = v;
            lo = lo.min(v);
            hi = hi.max(v);
            sum += v as f64;
        }
        // The thresholds of the looks assume this spread: most of [0, 1) is reached.
        assert!(lo < 0.12 && hi > 0.88, "range [{lo}, {hi}]");
        assert!(
            (sum / n as f64 - 0.5).abs() < 0.05,
            "mean {}",
            sum / n as f64
        );
        let f = fbm(Vec3A::new(3.3, 1.2, 0.1), 4, 9);
        assert!((0.0..1.0).contains(&f));
    }
}
