//! Low-discrepancy, deterministic per-pixel sampling.
//!
//! Each 2-D dimension pair of a pixel uses the R2 sequence (Roberts 2018, the generalised golden
//! ratio: x_n = frac(0.5 + n * (1/g, 1/g^2)), g = 1.32471795...), *padded* the way pbrt pads its
//! samplers: for every (pixel, dimension) the sample index is shuffled by a hash-keyed
//! permutation of 0..spp and the point gets a hash-keyed Cranley–Patterson shift. So within one
//! dimension pair the spp points of a pixel are well stratified, while different dimensions (and
//! bounces) are decorrelated. Every value depends only on (seed, pixel, sample, dimension), never
//! on the thread or the order of work: the image is identical whatever the thread count.
//! (No crate offers this small piece with a stable-output promise, hence written here.)

/// 1/g and 1/g^2 for the plastic number g.
const R2_A1: f64 = 0.754_877_666_246_692_7;
const R2_A2: f64 = 0.569_840_290_998_053_2;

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
    /// prefix of the R2 sequence, stratified at that count (a prefix of one permutation of all
    /// `spp` points, [`Self::new`], is only a random subset). With `batch` >= the samples
    /// taken it is [`Self::new`] with `spp = batch`.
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
        let idx = permute(self.sample, self.spp, (h ^ self.salt) as u32);
        let n = self.base as f64 + idx as f64;
        let sx = (h >> 32) as f64 / 4_294_967_296.0;
        let sy = ((h >> 8) & 0xff_ffff) as f64 / 16_777_216.0;
        let x = fract_pos(0.5 + R2_A1 * n + sx);
        let y = fract_pos(0.5 + R2_A2 * n + sy);
        [clamp_open(x as f32), clamp_open(y as f32)]
    }

    /// The next 1-D value in [0, 1) (uses a whole dimension pair; kept simple).
    #[inline]
    pub fn get_1d(&mut self) -> f32 {
        self.get_2d()[0]
    }
}

/// `x.fract()` for 0 <= x < 2^53 (here x < 2^33), without the libm `trunc` call that
/// `f64::fract` is on a target without SSE4.1: the integer part converts exactly.
#[inline]
fn fract_pos(x: f64) -> f64 {
    x - (x as u64) as f64
}

/// Keeps f32 rounding from producing exactly 1.0.
#[inline]
fn clamp_open(x: f32) -> f32 {
    x.min(1.0 - f32::EPSILON / 2.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fract_pos_is_fract_over_the_sampler_range() {
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..100_000 {
            s = mix64(s);
            // The sampler's arguments: 0.5 + a * n + shift, n below 2^32.
            let x = 0.5 + R2_A1 * (s >> 32) as f64 + (s & 0xffff_ffff) as f64 / 4_294_967_296.0;
            assert_eq!(fract_pos(x).to_bits(), x.fract().to_bits(), "x = {x}");
        }
        for x in [0.0, 0.5, 1.0, 1.5, 4_294_967_295.999, 9.007e15] {
            assert_eq!(fract_pos(x).to_bits(), x.fract().to_bits(), "x = {x}");
        }
    }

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
    fn one_pixel_dimension_is_stratified_better_than_random() {
        // 64 points of one dimension pair: every cell of an 8 x 8 grid should be close to one
        // point; count empty cells (iid uniform leaves about 64 * (63/64)^64 = 23 empty).
        let spp = 64;
        let mut cells = [0u32; 64];
        for s in 0..spp {
            let mut smp = PixelSampler::new(7, 12345, s, spp);
            smp.get_2d();
            let [x, y] = smp.get_2d();
            cells[(y * 8.0) as usize * 8 + (x * 8.0) as usize] += 1;
        }
        let empty = cells.iter().filter(|&&c| c == 0).count();
        assert!(empty <= 12, "{empty} of 64 cells empty");
    }

    #[test]
    fn progressive_prefixes_are_stratified_where_a_prefix_of_one_permutation_is_not() {
        // A pixel that stops after 16 of at most 64 samples: count the empty cells of a 4 x 4
        // grid of one dimension pair over many pixels. Progressive batches of 16 hold the first
        // 16 or 32 sequence points; the first 16 of a 64-point permutation are a random subset
        // (iid uniform points leave 16 * (15/16)^16 = 5.7 of 16 cells empty on average; 16 R2 points
        // leave about 2, R2 not being a (0, 4, 2)-net).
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
        assert!(e_prog < 2.5 && e_prefix > 4.0, "{e_prog} {e_prefix}");
        // After two batches (32 points) still far better than 32 of the 64-point permutation.
        let (p32, q32) = (empty(&prog, 32), empty(&prefix, 32));
        assert!(p32 < 0.5 * q32, "{p32} {q32}");
        // The first batch is the fixed-spp sampler.
        for s in 0..16 {
            let mut a = PixelSampler::progressive(3, 5, s, 16);
            let mut b = PixelSampler::new(3, 5, s, 16);
            assert_eq!((a.get_2d(), a.get_2d()), (b.get_2d(), b.get_2d()));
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
