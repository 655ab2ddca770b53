//! Procedural solid textures (albedo as a function of the 3-D point, so no UVs are needed and
//! every rock shows a different cut): the lab materials of the paper and several fines looks.
//!
//! Points are in units of the material's feature size (see [`super::Material::feature_size`]).
//! Albedos are linear RGB, chosen from measured-range values for the rock types (limestone
//! 0.45–0.65, quartzite 0.15–0.35 red-dominant, basalt 0.05–0.10, granite 0.2–0.4 speckled).

use glam::{Vec3, Vec3A};
use serde::{Deserialize, Serialize};

use super::noise::{direction, fbm, noise};

/// A built-in solid texture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RockLook {
    /// White limestone: light, warm grey with soft mottling and dark specks.
    Limestone,
    /// Dark red quartzite: red-brown with lighter veins.
    Quartzite,
    /// Dark grey basalt: near-black, fine grain.
    Basalt,
    /// Granite: grey with black (biotite) and white (feldspar) grains.
    Granite,
    /// Dolomite: light buff grey, finely mottled, with a few dark pits.
    Dolomite,
    /// Greywacke / trap rock: dark grey, fine grain with pale specks.
    Greywacke,
    /// Pink granite: pinkish feldspar with black and white grains.
    GranitePink,
    /// Gneiss: grey with faint darker and lighter foliation in a direction of the stone's own.
    Gneiss,
    /// Brown soil fines.
    FinesSoil,
    /// Grey rock-dust fines (ground ballast).
    FinesDust,
    /// Ochre clay fines.
    FinesClay,
    /// Sand fines.
    FinesSand,
}

fn mix(a: Vec3, b: Vec3, t: f32) -> Vec3 {
    a + (b - a) * t.clamp(0.0, 1.0)
}

fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

impl RockLook {
    /// Albedo at point `p` (feature-size units), `seed` varies the pattern per object.
    pub fn albedo(self, p: Vec3A, seed: u32) -> Vec3 {
        match self {
            RockLook::Limestone => {
                let base = Vec3::new(0.60, 0.58, 0.53);
                let m = fbm(p * 0.5, 3, seed);
                let speck = smoothstep(0.82, 0.9, noise(p * 6.0, seed ^ 77));
                mix(
                    base * (0.8 + 0.35 * m),
                    Vec3::new(0.33, 0.32, 0.30),
                    0.6 * speck,
                )
            }
            RockLook::Quartzite => {
                let base = Vec3::new(0.28, 0.10, 0.075);
                let m = fbm(p * 0.7, 3, seed);
                // Bedding runs in a direction of the stone's own, not of the object axes.
                let band = (p.dot(direction(seed)) * 1.5 + 5.0 * fbm(p * 0.3, 2, seed ^ 5))
                    .sin()
                    .abs();
                let vein = smoothstep(0.93, 0.99, 1.0 - band);
                mix(base * (0.75 + 0.5 * m), Vec3::new(0.55, 0.36, 0.30), vein)
            }
            RockLook::Basalt => {
                let base = Vec3::new(0.075, 0.075, 0.08);
                let m = fbm(p * 2.0, 3, seed);
                let speck = smoothstep(0.86, 0.94, noise(p * 4.5, seed ^ 11));
                mix(
                    base * (0.75 + 0.5 * m),
                    Vec3::new(0.28, 0.28, 0.27),
                    0.7 * speck,
                )
            }
            RockLook::Granite => {
                let n = noise(p * 5.0, seed);
                let n2 = noise(p * 5.0 + Vec3A::splat(17.3), seed ^ 3);
                let grey = Vec3::new(0.32, 0.31, 0.30) * (0.85 + 0.3 * fbm(p, 2, seed ^ 9));
                let c = mix(grey, Vec3::new(0.04, 0.04, 0.04), smoothstep(0.28, 0.2, n));
                let c = mix(c, Vec3::new(0.66, 0.63, 0.60), smoothstep(0.75, 0.85, n2));
                mix(
                    c,
                    Vec3::new(0.45, 0.33, 0.30),
                    0.5 * smoothstep(0.8, 0.9, n),
                )
            }
            RockLook::Dolomite => {
                let base = Vec3::new(0.46, 0.43, 0.37);
                let m = fbm(p * 0.8, 3, seed);
                let pit = smoothstep(0.84, 0.92, noise(p * 4.0, seed ^ 31));
                mix(
                    base * (0.8 + 0.4 * m),
                    Vec3::new(0.22, 0.21, 0.19),
                    0.7 * pit,
                )
            }
            RockLook::Greywacke => {
                let base = Vec3::new(0.135, 0.135, 0.13);
                let m = fbm(p * 1.5, 3, seed);
                let speck = smoothstep(0.85, 0.93, noise(p * 4.5, seed ^ 13));
                mix(
                    base * (0.75 + 0.5 * m),
                    Vec3::new(0.36, 0.36, 0.33),
                    0.6 * speck,
                )
            }
            RockLook::GranitePink => {
                let n = noise(p * 3.5, seed);
                let n2 = noise(p * 3.5 + Vec3A::splat(17.3), seed ^ 3);
                let pink = Vec3::new(0.42, 0.29, 0.25) * (0.85 + 0.3 * fbm(p, 2, seed ^ 9));
                let c = mix(pink, Vec3::new(0.05, 0.05, 0.05), smoothstep(0.2, 0.12, n));
                mix(c, Vec3::new(0.62, 0.60, 0.57), smoothstep(0.8, 0.88, n2))
            }
            RockLook::Gneiss => {
                let base = Vec3::new(0.27, 0.27, 0.26);
                let band =
                    (p.dot(direction(seed ^ 0x9e)) * 2.2 + 3.0 * fbm(p * 0.4, 2, seed ^ 7)).sin();
                let grain = noise(p * 3.0, seed ^ 21);
                // Subtle foliation: a slight lightness swing, mostly carried by the grain.
                base * (0.93 + 0.1 * band) * (0.82 + 0.36 * grain)
            }
            RockLook::FinesSoil => fines(p, seed, Vec3::new(0.20, 0.14, 0.09)),
            RockLook::FinesDust => fines(p, seed, Vec3::new(0.40, 0.38, 0.35)),
            RockLook::FinesClay => fines(p, seed, Vec3::new(0.42, 0.28, 0.16)),
            RockLook::FinesSand => fines(p, seed, Vec3::new(0.55, 0.46, 0.33)),
        }
    }
}

impl RockLook {
    /// The coarse rock looks, in a fixed order.
    pub const ROCKS: [RockLook; 8] = [
        RockLook::Limestone,
        RockLook::Quartzite,
        RockLook::Basalt,
        RockLook::Granite,
        RockLook::Dolomite,
        RockLook::Greywacke,
        RockLook::GranitePink,
        RockLook::Gneiss,
    ];
    /// The fines looks, in a fixed order.
    pub const FINES: [RockLook; 4] = [
        RockLook::FinesSoil,
        RockLook::FinesDust,
        RockLook::FinesClay,
        RockLook::FinesSand,
    ];

    /// Mean linear albedo of the look over a fixed set of 2000 points (deterministic): how
    /// light the look is, for choosing looks that can share a scene.
    pub fn mean_albedo(self) -> Vec3 {
        let mut s = Vec3::ZERO;
        for i in 0..2000 {
            let p = Vec3A::new(
                i as f32 * 0.37,
                (i % 61) as f32 * 0.53,
                (i % 17) as f32 * 0.71,
            );
            s += self.albedo(p, 1 + (i % 7) as u32);
        }
        s / 2000.0
    }
}

/// Fines: a base colour with patchy moisture (darker) and a granular speckle.
fn fines(p: Vec3A, seed: u32, base: Vec3) -> Vec3 {
    let patches = fbm(p * 0.25, 3, seed);
    let grain = noise(p * 8.0, seed ^ 101);
    base * (0.7 + 0.45 * patches) * (0.8 + 0.4 * grain)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn looks_have_their_characteristic_brightness_and_hue() {
        let avg = |l: RockLook| {
            let mut s = Vec3::ZERO;
            for i in 0..4000 {
                let p = Vec3A::new(
                    i as f32 * 0.37,
                    (i % 61) as f32 * 0.53,
                    (i % 17) as f32 * 0.71,
                );
                s += l.albedo(p, 1);
            }
            s / 4000.0
        };
        let lime = avg(RockLook::Limestone);
        let quartz = avg(RockLook::Quartzite);
        let basalt = avg(RockLook::Basalt);
        assert!(lime.y > 0.4, "limestone {lime}");
        assert!(basalt.y < 0.12, "basalt {basalt}");
        assert!(quartz.x > 1.8 * quartz.y, "quartzite not red: {quartz}");
        for l in RockLook::ROCKS.into_iter().chain(RockLook::FINES) {
            let a = avg(l);
            assert!(a.max_element() < 1.0 && a.min_element() > 0.0, "{l:?} {a}");
            eprintln!("{l:?}: mean albedo {:.3}", l.mean_albedo());
        }
    }

    /// Luminance of `look` on the plane z = 0.37 (feature units), `n` x `n` pixels of
    /// `pixel` feature units each: the look as an orthographic camera sees a flat face.
    /// Each pixel averages 2 x 2 sub-samples, as the renderer's pixel filter does: point
    /// samples of a hard-edged round speckle would show the pixel grid's staircase instead.
    fn plane_image(look: RockLook, n: usize, pixel: f32, seed: u32) -> Vec<f32> {
        (0..n * n)
            .map(|i| {
                let mut l = 0.0;
                for s in 0..4 {
                    let x = ((i % n) as f32 + 0.25 + 0.5 * (s % 2) as f32) * pixel;
                    let y = ((i / n) as f32 + 0.25 + 0.5 * (s / 2) as f32) * pixel;
                    let c = look.albedo(Vec3A::new(x, y, 0.37), seed);
                    l += 0.25 * (0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z);
                }
                l
            })
            .collect()
    }

    #[test]
    fn looks_show_no_lattice_at_any_scale() {
        // Gradient energy within ±7.5° of the image axes, relative to its isotropic share, for
        // every look at three zooms (from a few pixels per speckle to many speckles per pixel
        // row). An isotropic pattern gives 1 up to sampling noise (about ±0.05 over twelve 96 px images);
        // value-noise speckle, whose cells are axis-aligned squares, gives 1.3 and more.
        let looks = RockLook::ROCKS.into_iter().chain(RockLook::FINES);
        let mut worst = (1.0f64, RockLook::Limestone, 0.0f32);
        let mut report = String::new();
        for look in looks {
            for pixel in [0.003f32, 0.007, 0.015] {
                // Averaged over twelve stones: a look may have a grain direction of its own
                // (quartzite bedding), drawn per stone, but no direction tied to the axes.
                let mut h = vec![0.0; 36];
                // Banded looks give each small image one direction: more stones average it.
                let stones = if matches!(look, RockLook::Quartzite | RockLook::Gneiss) {
                    48
                } else {
                    12
                };
                for seed in 1..=stones {
                    let img = plane_image(look, 96, pixel, seed);
                    let hs = super::super::isotropy::orientation_histogram(&img, 96, 96, 36);
                    h.iter_mut()
                        .zip(hs)
                        .for_each(|(a, b)| *a += b / stones as f64);
                }
                let e = super::super::isotropy::axis_excess(&h, 7.5);
                report += &format!("{look:?} @ {pixel}: {e:.3}\n");
                if (e - 1.0).abs() > (worst.0 - 1.0).abs() {
                    worst = (e, look, pixel);
                }
            }
        }
        eprintln!("{report}");
        assert!(
            (worst.0 - 1.0).abs() < 0.15,
            "{:?} at {} feature units per pixel: axis excess {:.3}\n{report}",
            worst.1,
            worst.2,
            worst.0
        );
    }
}
