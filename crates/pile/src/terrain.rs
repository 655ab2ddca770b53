//! The base terrain of the `paper` layout at high FI: the published runner (AggreSyn,
//! `main_displacement.py`) lays a noise landscape under the rocks for FI30 and FI39, of height
//! `0.05 x scene size x P9.5 / 12.5%` with the noise feature as large as the scene. Ours is a
//! fractal value noise of the same peak height (docs/paper-fidelity.md): four octaves, the first
//! one lattice cell across the floor, each next twice as fine at half the amplitude, shifted and
//! scaled so that its lowest point over the floor is z = 0 and its highest `height`.
//!
//! The terrain is a base under the sample: a collider for the rocks, drawn in the fines
//! material, but neither coarse nor fines in the PSD (the fines fill it from its surface up).

use crate::key_rng;
use ballast_core::SeedKey;
use serde::{Deserialize, Serialize};

/// Octaves of the noise.
const OCTAVES: u32 = 4;
/// Probe grid (per side) on which the noise is normalised.
const PROBE: usize = 129;

/// A smooth random height field over the floor, 0 at its lowest and `height` at its highest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Terrain {
    /// Floor width (x), m.
    pub width: f64,
    /// Floor depth (y), m.
    pub depth: f64,
    /// Peak height over the floor, m.
    pub height: f64,
    /// Lattice values of each octave, row-major, (2^o + 1)^2 values for octave o.
    pub lattice: Vec<Vec<f64>>,
    /// Raw noise value mapped to z = 0.
    pub offset: f64,
    /// Metres per unit of raw noise.
    pub scale: f64,
}

fn smooth(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

impl Terrain {
    /// Draws a terrain of peak `height` m over a `width` x `depth` floor.
    pub fn random(width: f64, depth: f64, height: f64, key: SeedKey) -> Self {
        let mut rng = key_rng(key, "terrain", 0);
        let lattice = (0..OCTAVES)
            .map(|o| {
                let n = (1usize << o) + 1;
                (0..n * n).map(|_| rng.range(-1.0, 1.0)).collect()
            })
            .collect();
        let mut t = Terrain {
            width,
            depth,
            height,
            lattice,
            offset: 0.0,
            scale: 1.0,
        };
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for j in 0..PROBE {
            for i in 0..PROBE {
                let u = i as f64 / (PROBE - 1) as f64;
                let v = j as f64 / (PROBE - 1) as f64;
                let r = t.raw(u, v);
                lo = lo.min(r);
                hi = hi.max(r);
            }
        }
        t.offset = lo;
        t.scale = if hi > lo { height / (hi - lo) } else { 0.0 };
        t
    }

    /// Noise at (u, v) in [0, 1]^2 before normalisation.
    fn raw(&self, u: f64, v: f64) -> f64 {
        let mut sum = 0.0;
        let mut amp = 1.0;
        for (o, lat) in self.lattice.iter().enumerate() {
            let cells = 1usize << o;
            let n = cells + 1;
            let x = u.clamp(0.0, 1.0) * cells as f64;
            let y = v.clamp(0.0, 1.0) * cells as f64;
            let i = (x.floor() as usize).min(cells - 1);
            let j = (y.floor() as usize).min(cells - 1);
            let (fx, fy) = (smooth(x - i as f64), smooth(y - j as f64));
            let at = |a: usize, b: usize| lat[b * n + a];
            let bottom = at(i, j) + (at(i + 1, j) - at(i, j)) * fx;
            let top = at(i, j + 1) + (at(i + 1, j + 1) - at(i, j + 1)) * fx;
            sum += amp * (bottom + (top - bottom) * fy);
            amp *= 0.5;
        }
        sum
    }

    /// Terrain height at world (x, y), m (never below the floor, never above `height`).
    pub fn at(&self, x: f64, y: f64) -> f64 {
        let u = (x + self.width / 2.0) / self.width;
        let v = (y + self.depth / 2.0) / self.depth;
        ((self.raw(u, v) - self.offset) * self.scale).clamp(0.0, self.height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn terrain_spans_floor_to_peak_and_is_reproducible() {
        let key = SeedKey::new(3, 1, "pile");
        let t = Terrain::random(0.5, 0.5, 0.07, key);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for j in 0..=200 {
            for i in 0..=200 {
                let z = t.at(-0.25 + i as f64 * 0.0025, -0.25 + j as f64 * 0.0025);
                lo = lo.min(z);
                hi = hi.max(z);
            }
        }
        assert!(lo < 0.002 && hi > 0.068 && hi <= 0.07, "{lo} {hi}");
        assert_eq!(t, Terrain::random(0.5, 0.5, 0.07, key));
        assert_ne!(
            t,
            Terrain::random(0.5, 0.5, 0.07, SeedKey::new(3, 2, "pile"))
        );
    }
}
