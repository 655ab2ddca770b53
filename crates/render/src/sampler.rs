//! Low-discrepancy, deterministic per-pixel sampling.
//!
//! Each 2-D dimension pair of a pixel uses the first two dimensions of the Sobol sequence (a
//! (0, 2)-sequence: every aligned block of 2^m points has one point in each of the 2^m boxes of
//! any dyadic shape), with a nested uniform (Owen) scramble per (pixel, dimension pair), *padded*
//! the way pbrt-v4's `PaddedSobolSampler` pads: the sample index is shuffled by a hash-keyed
//! permutation of 0..spp for every (pixel, dimension pair). So within one dimension pair the spp
//! points of a pixel are stratified in every dyadic shape at once, while different dimensions
//! (and bounces) are decorrelated. Every value depends only on (seed, pixel, sample, dimension),
//! never on the thread or the order of work: the image is identical whatever the thread count.
//! (No crate offers this small piece with a stable-output promise, hence written here.)
//!
//! It replaced padded R2 points (Roberts 2018) with a Cranley–Patterson shift, which are
//! stratified in squares only roughly: at 64 spp the sun images' relMSE fell 4-36% and the sky
//! images' 0-9%, at no CPU cost the machine resolves (BENCHMARKS.md, "Sobol points").

/// A 64-bit finaliser (SplitMix64) used as the hash of (seed, pixel, dimension).
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A pseudo-random permutation of `0..n` keyed by `key` (cycle-walking over a bijective
/// xor-shift / odd-multiply mix of the next power of two, after Kensler 2013).
#[inline]
pub fn permute(mut i: u32, n: u32, key: u32) -> u32 {
    if n <= 1 {
        return 0;
    }
    let mut w = n - 1;
    w |= w >> 1;
    w |= w >> 2;
    w |= w >> 4;
    w |= w >> 8;
    w |= w >> 16;
    loop {
        // Every step is a bijection on the low bits selected by w.
        i ^= key;
        i = i.wrapping_mul(0xe170_893d);
        i ^= key >> 16;
        i ^= (i & w) >> 4;
        i ^= key >> 8;
        i = i.wrapping_mul(0x0929_eb3f);
        i ^= key >> 23;
        i ^= (i & w) >> 1;
        i = i.wrapping_mul(1 | (key >> 27));
        i = i.wrapping_mul(0x6935_fa69);
        i ^= (i & w) >> 11;
        i = i.wrapping_mul(0x74dc_b303);
        i ^= (i & w) >> 2;
        i = i.wrapping_mul(0x9e50_1cc3);
        i ^= (i & w) >> 2;
        i = i.wrapping_mul(0xc860_a3df);
        i &= w;
        i ^= i >> 5;
        if i < n {
            break;
        }
    }
    (i.wrapping_add(key)) % n
}

/// The sampler of one pixel sample. Dimensions are consumed in 2-D pairs by [`Self::get_2d`];
/// the integrator asks for them in a fixed order, so dimension `d` means the same thing in every
/// pixel and sample.
#[derive(Debug, Clone)]
pub struct PixelSampler {
    key: u64,
    /// Index within the batch.
    sample: u32,
    /// Batch size: the points permuted together.
    spp: u32,
    /// First sequence index of the batch.
    base: u32,
    /// Permutation key of the batch (0 for the first, so one batch is the fixed-spp sampler).
    salt: u64,
    dim: u32,
}

impl PixelSampler {
    /// The sampler for `sample` (of `spp`) of pixel `pixel` (row-major index) under `seed`.
    pub fn new(seed: u64, pixel: u64, sample: u32, spp: u32) -> Self {
        PixelSampler {
            key: mix64(seed ^ mix64(pixel)),
            sample,
            spp: spp.max(1),
            base: 0,
            salt: 0,
            dim: 0,
        }
    }

    /// The sampler for `sample` of pixel `pixel` when the pixel's sample count is not known
    /// beforehand (adaptive sampling). Samples come in batches of `batch`; batch b takes the
    /// sequence points b * batch .. (b + 1) * batch, shuffled by a permutation of its own, so
    /// whenever a pixel stops after a whole batch its points of every dimension pair are a
    /// prefix of one scrambled Sobol sequence, stratified at that count (a prefix of one
    /// permutation of all `spp` points, [`Self::new`], is only a random subset). With a
    /// `batch` of at least the samples taken it is [`Self::new`] with `spp = batch`.
    pub fn progressive(seed: u64, pixel: u64, sample: u32, batch: u32) -> Self {
        let batch = batch.max(1);
        let b = sample / batch;
        PixelSampler {
            key: mix64(seed ^ mix64(pixel)),
            sample: sample % batch,
            spp: batch,
            base: b * batch,
            salt: if b == 0 { 0 } else { mix64(b as u64) },
            dim: 0,
        }
    }

    /// The next 2-D point in [0, 1)^2.
    #[inline]
    pub fn get_2d(&mut self) -> [f32; 2] {
        let h = mix64(self.key ^ (self.dim as u64).wrapping_mul(0xd6e8_feb8_6659_fd93));
        self.dim += 1;
        let n = self.base + permute(self.sample, self.spp, (h ^ self.salt) as u32);
        // The scramble does not depend on the batch: a pixel's batches are consecutive blocks
        // of one scrambled sequence, so any number of whole batches is stratified together.
        scrambled_sobol(n, mix64(h ^ 0x5851_f42d_4c95_7f2d))
    }

    /// The next 1-D value in [0, 1) (uses a whole dimension pair; kept simple).
    #[inline]
    pub fn get_1d(&mut self) -> f32 {
        self.get_2d()[0]
    }
}

/// Point `n` of the first two Sobol dimensions, each Owen-scrambled by one half of `key`.
#[inline]
fn scrambled_sobol(n: u32, key: u64) -> [f32; 2] {
    [
        to_unit(owen_scramble(sobol_dim0(n), key as u32)),
        to_unit(owen_scramble(sobol_dim1(n), (key >> 32) as u32)),
    ]
}

/// First Sobol dimension (van der Corput in base 2) of point `n`, as 32 fraction bits.
#[inline]
fn sobol_dim0(n: u32) -> u32 {
    n.reverse_bits()
}

/// Second Sobol dimension of point `n` (direction numbers v_k = v_{k-1} ^ v_{k-1} >> 1).
#[inline]
fn sobol_dim1(mut n: u32) -> u32 {
    let mut v = 1u32 << 31;
    let mut r = 0;
    while n != 0 {
        if n & 1 != 0 {
            r ^= v;
        }
        n >>= 1;
        v ^= v >> 1;
    }
    r
}

/// A nested uniform (Owen) scramble of 32 fraction bits keyed by `seed`: the hash-based
/// scrambler of Burley 2020 / pbrt-v4.
#[inline]
fn owen_scramble(v: u32, seed: u32) -> u32 {
    let mut v = v.reverse_bits();
    v ^= v.wrapping_mul(0x3d20_adea);
    v = v.wrapping_add(seed);
    v = v.wrapping_mul((seed >> 16) | 1);
    v ^= v.wrapping_mul(0x0552_6c56);
    v ^= v.wrapping_mul(0x53a2_2864);
    v.reverse_bits()
}

/// 32 fraction bits to [0, 1) in f32 (rounded down to 24 bits, so never 1).
#[inline]
fn to_unit(v: u32) -> f32 {
    (v >> 8) as f32 * (1.0 / 16_777_216.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permutation_is_a_bijection_for_every_size() {
        for n in [1u32, 2, 3, 7, 16, 17, 64, 100] {
            for key in [0u32, 1, 0xdead_beef, 12345] {
                let mut seen = vec![false; n as usize];
                for i in 0..n {
                    let p = permute(i, n, key) as usize;
                    assert!(!seen[p], "n={n} key={key}: {p} twice");
                    seen[p] = true;
                }
            }
        }
    }

    #[test]
    fn progressive_prefixes_are_stratified_where_a_prefix_of_one_permutation_is_not() {
        // A pixel that stops after 16 of at most 64 samples: count the empty cells of a 4 x 4
        // grid of one dimension pair over many pixels. Progressive batches of 16 hold the first
        // 16 or 32 sequence points; the first 16 of a 64-point permutation are a random subset
        // (iid uniform points leave 16 * (15/16)^16 = 5.7 of 16 cells empty on average; 16 or 32
        // points of a scrambled (0, 2)-sequence leave none).
        let empty = |point: &dyn Fn(u64, u32) -> [f32; 2], n: u32| -> f64 {
            let mut total = 0;
            for pixel in 0..200u64 {
                let mut cells = [0u32; 16];
                for s in 0..n {
                    let [x, y] = point(pixel, s);
                    cells[(y * 4.0) as usize * 4 + (x * 4.0) as usize] += 1;
                }
                total += cells.iter().filter(|&&c| c == 0).count();
            }
            total as f64 / 200.0
        };
        let dim1 = |mut smp: PixelSampler| {
            smp.get_2d();
            smp.get_2d()
        };
        let prog = |p: u64, s: u32| dim1(PixelSampler::progressive(9, p, s, 16));
        let prefix = |p: u64, s: u32| dim1(PixelSampler::new(9, p, s, 64));
        let (e_prog, e_prefix) = (empty(&prog, 16), empty(&prefix, 16));
        assert!(e_prog == 0.0 && e_prefix > 4.0, "{e_prog} {e_prefix}");
        // After two batches (32 points) still far better than 32 of the 64-point permutation.
        let (p32, q32) = (empty(&prog, 32), empty(&prefix, 32));
        assert!(p32 == 0.0 && q32 > 0.5, "{p32} {q32}");
        // The first batch is the fixed-spp sampler.
        for s in 0..16 {
            let mut a = PixelSampler::progressive(3, 5, s, 16);
            let mut b = PixelSampler::new(3, 5, s, 16);
            assert_eq!((a.get_2d(), a.get_2d()), (b.get_2d(), b.get_2d()));
        }
    }

    #[test]
    fn every_power_of_two_block_is_a_net_in_every_dyadic_shape() {
        // 2^m consecutive points (a batch, or a pixel's spp when a power of two) put exactly one
        // point in each box of every 2^a x 2^(m-a) grid: what stratifies pixel areas, light
        // directions and bounces alike. The scramble and the shuffle must keep it.
        for m in 0..=8u32 {
            let n = 1u32 << m;
            for (seed, base) in [(1u64, 0u32), (77, 3 * n)] {
                for k in 0..3u64 {
                    let key = mix64(mix64(seed) ^ k);
                    let pts: Vec<[f32; 2]> =
                        (base..base + n).map(|i| scrambled_sobol(i, key)).collect();
                    for a in 0..=m {
                        let (nx, ny) = ((1u32 << a) as f32, (1u32 << (m - a)) as f32);
                        let mut seen = vec![false; n as usize];
                        for [x, y] in &pts {
                            assert!((0.0..1.0).contains(x) && (0.0..1.0).contains(y));
                            let c = (y * ny) as usize * (1 << a) + (x * nx) as usize;
                            assert!(!seen[c], "m={m} a={a}: two points in box {c}");
                            seen[c] = true;
                        }
                    }
                }
            }
        }
        // And the sampler's own points of one pixel at 64 spp, in its shuffled order: one in
        // each cell of an 8 x 8 grid in every dimension pair (iid uniform points leave about
        // 64 x (63/64)^64 = 23 cells empty).
        for dim in 0..4 {
            let mut cells = [0u32; 64];
            for s in 0..64 {
                let mut smp = PixelSampler::new(5, 4321, s, 64);
                let [x, y] = (0..=dim).map(|_| smp.get_2d()).last().unwrap();
                cells[(y * 8.0) as usize * 8 + (x * 8.0) as usize] += 1;
            }
            assert!(
                cells.iter().all(|&c| c == 1),
                "dimension pair {dim}: {cells:?}"
            );
        }
    }

    #[test]
    fn samples_depend_only_on_seed_pixel_sample() {
        let a: Vec<[f32; 2]> = (0..5).map(|_| [0.0; 2]).collect();
        let mut s1 = PixelSampler::new(3, 99, 5, 16);
        let mut s2 = PixelSampler::new(3, 99, 5, 16);
        for _ in &a {
            assert_eq!(s1.get_2d(), s2.get_2d());
        }
        let mut s3 = PixelSampler::new(4, 99, 5, 16);
        assert_ne!(PixelSampler::new(3, 99, 5, 16).get_2d(), s3.get_2d());
    }
}
