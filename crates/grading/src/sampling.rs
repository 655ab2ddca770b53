//! Particle sampling: the coarse particles of one scene, drawn so that their mass per sieve
//! interval matches the gradation using each shape's true volume, plus the fines mass the
//! gradation then requires.
//!
//! A particle's sieve size is its intermediate Feret dimension b: a square-mesh sieve passes a
//! particle whose b fits the opening. A library shape normalised to volume-equivalent diameter
//! one, with intermediate dimension `b` and volume `v`, scaled by `s`, has sieve size `s b` and
//! mass `rho v s^3`.
//!
//! Within an interval, mass is spread uniformly in log(size) (the gradation's own interpolation),
//! i.e. the number of particles per log-size falls as size^-3. Each interval is filled until its
//! target mass, and the last particle is sized to land on the target exactly, so the realised
//! curve matches the gradation at every point that defines it (up to half the mass of one of the
//! interval's smallest particles where an interval is too light for any particle).

use ballast_core::SeedKey;

use crate::error::GradingError;
use crate::gradation::Gradation;
use crate::sieve::{COARSE_LIMIT_M, NO200_M, SIEVES};

/// What sampling needs to know of a library shape (normalised to d_eq = 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapeDims {
    /// Volume of the normalised mesh (pi / 6 for a d_eq = 1 mesh), in units^3.
    pub volume: f64,
    /// Intermediate Feret dimension of the normalised mesh.
    pub b: f64,
}

/// How many coarse particles to draw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SampleTarget {
    /// A particle count drawn uniformly in `min..=max` (the paper's 400-600).
    Count {
        /// Fewest particles.
        min: usize,
        /// Most particles.
        max: usize,
    },
    /// A total coarse mass in kg (the dense layout derives it from a target depth).
    CoarseMass(f64),
}

/// One coarse particle.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CoarseParticle {
    /// Library shape index.
    pub shape: u32,
    /// Scale applied to the normalised mesh, in metres (= the particle's d_eq).
    pub scale: f64,
    /// Sieve size (intermediate dimension b) in metres.
    pub sieve_size: f64,
    /// Mass in kg.
    pub mass: f64,
}

/// The coarse particles of one scene and the fines they require.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CoarseSample {
    /// Particles, largest sieve interval first.
    pub particles: Vec<CoarseParticle>,
    /// Total coarse mass, kg.
    pub coarse_mass: f64,
    /// Mass of material passing 3/8 in. that the gradation requires with this coarse mass, kg.
    pub fines_mass: f64,
    /// The fines split by size interval: `(lo m, hi m, kg)`, finest first; the pan has lo = 0.
    pub fines_by_interval: Vec<(f64, f64, f64)>,
}

/// Draws the coarse particles of one scene. Deterministic in `key`.
pub fn sample_coarse(
    grad: &Gradation,
    shapes: &[ShapeDims],
    target: SampleTarget,
    density_kg_m3: f64,
    key: SeedKey,
) -> Result<CoarseSample, GradingError> {
    let err = |m: String| GradingError::Sampling(m);
    if !(density_kg_m3.is_finite() && density_kg_m3 > 0.0) {
        return Err(err(format!(
            "density must be positive, got {density_kg_m3} kg/m^3"
        )));
    }
    if shapes.is_empty() {
        return Err(err("the shape library is empty".into()));
    }
    if let Some((i, s)) = shapes
        .iter()
        .enumerate()
        .find(|(_, s)| !(s.volume > 0.0 && s.b > 0.0 && s.volume.is_finite() && s.b.is_finite()))
    {
        return Err(err(format!(
            "shape {i} has volume {} and intermediate dimension {}; both must be positive",
            s.volume, s.b
        )));
    }
    match target {
        SampleTarget::Count { min, max } if min == 0 || min > max => {
            return Err(err(format!(
                "particle count range {min}..{max} is empty or starts at zero"
            )))
        }
        SampleTarget::CoarseMass(m) if !(m.is_finite() && m > 0.0) => {
            return Err(err(format!("coarse mass must be positive, got {m} kg")))
        }
        _ => {}
    }
    let coarse_pct = grad.coarse_percent();
    if coarse_pct <= 1e-9 {
        return Err(GradingError::NoCoarsePart {
            name: grad.name.clone(),
            passing: grad.passing(COARSE_LIMIT_M),
        });
    }
    // Mass fraction of the coarse part in each interval, largest first.
    let intervals: Vec<(f64, f64, f64)> = grad
        .intervals(COARSE_LIMIT_M, grad.top_size())
        .into_iter()
        .rev()
        .map(|(lo, hi)| (lo, hi, (grad.passing(hi) - grad.passing(lo)) / coarse_pct))
        .filter(|iv| iv.2 > 0.0)
        .collect();
    let mean_v_over_b3 =
        shapes.iter().map(|s| s.volume / s.b.powi(3)).sum::<f64>() / shapes.len() as f64;

    let particles = match target {
        SampleTarget::CoarseMass(m) => fill(&intervals, shapes, m, density_kg_m3, key.item(0)),
        SampleTarget::Count { min, max } => {
            let n = key.item(u64::MAX).rng().int_range(min as u64, max as u64) as f64;
            // Expected particle mass per interval under the size^-3 number density.
            let per_mass: f64 = intervals
                .iter()
                .map(|&(lo, hi, f)| {
                    let e_d3 = (hi / lo).ln() / ((lo.powi(-3) - hi.powi(-3)) / 3.0);
                    f / (density_kg_m3 * mean_v_over_b3 * e_d3)
                })
                .sum();
            let mut mass = n / per_mass;
            let mut found = None;
            // The count of a fill is random around the target; rescale and redraw until it
            // lands in range. Each attempt has its own stream, so the result is deterministic.
            for attempt in 0..400u64 {
                let p = fill(&intervals, shapes, mass, density_kg_m3, key.item(attempt));
                let c = p.len();
                if (min..=max).contains(&c) {
                    found = Some(p);
                    break;
                }
                let goal = n.clamp(min as f64, max as f64);
                mass *= (goal / c.max(1) as f64).clamp(0.5, 2.0);
            }
            found.ok_or_else(|| {
                err(format!(
                    "could not draw between {min} and {max} particles for '{}'; widen the range",
                    grad.name
                ))
            })?
        }
    };
    let coarse_mass: f64 = particles.iter().map(|p| p.mass).sum();
    let p_fine = grad.passing(COARSE_LIMIT_M);
    let fines_mass = coarse_mass * p_fine / coarse_pct;
    let finest = grad.points[0].0.min(NO200_M);
    let mut fines_by_interval = Vec::new();
    if p_fine > 0.0 {
        let pan = grad.passing(finest);
        if pan > 0.0 {
            fines_by_interval.push((0.0, finest, fines_mass * pan / p_fine));
        }
        for (lo, hi) in grad.intervals(finest, COARSE_LIMIT_M) {
            let m = fines_mass * (grad.passing(hi) - grad.passing(lo)) / p_fine;
            if m > 0.0 {
                fines_by_interval.push((lo, hi, m));
            }
        }
    }
    Ok(CoarseSample {
        particles,
        coarse_mass,
        fines_mass,
        fines_by_interval,
    })
}

/// Fills every interval to its share of `total` kg.
fn fill(
    intervals: &[(f64, f64, f64)],
    shapes: &[ShapeDims],
    total: f64,
    rho: f64,
    key: SeedKey,
) -> Vec<CoarseParticle> {
    let mut rng = key.rng();
    let mut out = Vec::new();
    for &(lo, hi, frac) in intervals {
        let target = frac * total;
        let start = out.len();
        let mut acc = 0.0;
        let particle = |shape: usize, d: f64| {
            let s = shapes[shape];
            let scale = d / s.b;
            CoarseParticle {
                shape: shape as u32,
                scale,
                sieve_size: d,
                mass: rho * s.volume * scale.powi(3),
            }
        };
        loop {
            let shape = rng.index(shapes.len());
            let u = rng.uniform();
            // Inverse CDF of the density ~ d^-4 on [lo, hi].
            let d = (lo.powi(-3) + u * (hi.powi(-3) - lo.powi(-3))).powf(-1.0 / 3.0);
            let p = particle(shape, d);
            if acc + p.mass <= target {
                acc += p.mass;
                out.push(p);
                continue;
            }
            let rest = target - acc;
            // The rest goes to the shape that is lightest at a given sieve size (least V / b^3),
            // so that a small remainder still makes a particle within the interval: with the
            // drawn shape only, an interval whose whole share is less than one particle (the top
            // one of a 400-stone pile) could stay empty, 3 points off the PSD.
            let shape = (0..shapes.len())
                .min_by(|&i, &j| {
                    let r = |k: usize| shapes[k].volume / shapes[k].b.powi(3);
                    r(i).total_cmp(&r(j)).then(i.cmp(&j))
                })
                .unwrap_or(shape);
            let s = shapes[shape];
            let d_rest = s.b * (rest / (rho * s.volume)).cbrt();
            if d_rest >= lo {
                out.push(particle(shape, d_rest.min(hi)));
            } else if out.len() > start {
                // Too little left for one more particle: grow the interval's particles a
                // little instead, never past the interval.
                let c = (target / acc).cbrt();
                for q in &mut out[start..] {
                    *q = particle(q.shape as usize, (q.sieve_size * c).min(hi));
                }
            } else if 2.0 * rest >= particle(shape, lo).mass {
                out.push(particle(shape, lo));
            }
            break;
        }
    }
    out
}

/// The realised gradation of placed particles `(sieve size m, kg)` plus fines intervals
/// `(lo m, hi m, kg)`, evaluated at the standard sieves (and the fines' bounds) up to the first
/// sieve every particle passes.
pub fn realised(
    name: &str,
    particles: &[(f64, f64)],
    fines: &[(f64, f64, f64)],
) -> Result<Gradation, GradingError> {
    let total: f64 =
        particles.iter().map(|p| p.1).sum::<f64>() + fines.iter().map(|f| f.2).sum::<f64>();
    let largest = particles
        .iter()
        .map(|p| p.0)
        .chain(fines.iter().map(|f| f.1))
        .fold(0.0, f64::max);
    if total.is_nan() || total <= 0.0 {
        return Err(GradingError::Invalid {
            name: name.into(),
            problem: "no mass to grade".into(),
        });
    }
    let top = SIEVES
        .iter()
        .rev()
        .map(|s| s.size)
        .find(|&s| s >= largest)
        .unwrap_or(largest);
    let mut sizes: Vec<f64> = SIEVES
        .iter()
        .map(|s| s.size)
        .chain(fines.iter().flat_map(|f| [f.0, f.1]))
        .filter(|&s| s > 0.0 && s <= top)
        .collect();
    sizes.push(top);
    sizes.sort_by(f64::total_cmp);
    sizes.dedup();
    let points = sizes
        .into_iter()
        .map(|s| {
            let coarse: f64 = particles.iter().filter(|p| p.0 <= s).map(|p| p.1).sum();
            let fine: f64 = fines
                .iter()
                .map(|&(lo, hi, m)| {
                    if s >= hi {
                        m
                    } else if s <= lo {
                        0.0
                    } else if lo <= 0.0 {
                        m // the pan has no size spread to interpolate
                    } else {
                        m * (s / lo).ln() / (hi / lo).ln()
                    }
                })
                .sum();
            (s, (100.0 * (coarse + fine) / total).min(100.0))
        })
        .collect();
    Gradation::new(name, points)
}

/// One coarse sieve interval's share of the coarse mass: what the gradation asks and what a
/// particle list holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntervalFraction {
    /// Lower sieve size, m (exclusive).
    pub lo: f64,
    /// Upper sieve size, m (inclusive).
    pub hi: f64,
    /// Target percent of the coarse mass.
    pub target: f64,
    /// Realised percent of the particles' mass.
    pub realised: f64,
}

/// Target and realised mass fractions of every coarse interval of `grad` for `particles`.
pub fn coarse_interval_fractions(
    grad: &Gradation,
    particles: &[CoarseParticle],
) -> Vec<IntervalFraction> {
    let coarse_pct = grad.coarse_percent();
    let total: f64 = particles.iter().map(|p| p.mass).sum();
    grad.intervals(COARSE_LIMIT_M, grad.top_size())
        .into_iter()
        .map(|(lo, hi)| {
            let mass: f64 = particles
                .iter()
                .filter(|p| p.sieve_size > lo && p.sieve_size <= hi)
                .map(|p| p.mass)
                .sum();
            IntervalFraction {
                lo,
                hi,
                target: 100.0 * (grad.passing(hi) - grad.passing(lo)) / coarse_pct,
                realised: 100.0 * mass / total,
            }
        })
        .collect()
}

/// Largest absolute difference in percent passing between two gradations over the standard
/// sieves, with the sieve (metres) where it occurs.
pub fn max_deviation(a: &Gradation, b: &Gradation) -> (f64, f64) {
    SIEVES
        .iter()
        .map(|s| (s.size, (a.passing(s.size) - b.passing(s.size)).abs()))
        .fold((0.0, 0.0), |m, x| if x.1 > m.1 { x } else { m })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::presets::preset;

    /// A spread of shapes like a crushed-rock library: d_eq = 1, b between 0.8 and 1.1.
    fn shapes() -> Vec<ShapeDims> {
        (0..40)
            .map(|i| ShapeDims {
                volume: std::f64::consts::PI / 6.0,
                b: 0.8 + 0.3 * (i as f64 / 39.0),
            })
            .collect()
    }

    fn sample(name: &str, seed: u64) -> CoarseSample {
        sample_coarse(
            &preset(name).unwrap(),
            &shapes(),
            SampleTarget::Count { min: 500, max: 500 },
            2650.0,
            SeedKey::new(seed, 0, "sampling"),
        )
        .unwrap()
    }

    #[test]
    fn coarse_mass_fractions_match_the_psd_within_two_points() {
        for name in ["fi7", "fi39"] {
            let g = preset(name).unwrap();
            let s = sample(name, 1);
            assert_eq!(s.particles.len(), 500);
            for f in coarse_interval_fractions(&g, &s.particles) {
                assert!(
                    (f.realised - f.target).abs() <= 2.0,
                    "{name} {}-{} mm: {:.2}% vs {:.2}%",
                    f.lo * 1e3,
                    f.hi * 1e3,
                    f.realised,
                    f.target
                );
            }
            // The particles are real: sizes inside the coarse range, masses from true volume.
            for p in &s.particles {
                assert!(p.sieve_size > COARSE_LIMIT_M * 0.999 && p.sieve_size <= g.top_size());
                let v = shapes()[p.shape as usize].volume * p.scale.powi(3);
                assert!((p.mass - 2650.0 * v).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn realised_psd_with_fines_matches_target_at_every_sieve() {
        for name in ["fi7", "fi23", "fi39"] {
            let g = preset(name).unwrap();
            let s = sample(name, 2);
            let parts: Vec<(f64, f64)> =
                s.particles.iter().map(|p| (p.sieve_size, p.mass)).collect();
            let r = realised("r", &parts, &s.fines_by_interval).unwrap();
            let (at, dev) = max_deviation(&g, &r);
            assert!(dev <= 2.0, "{name}: {dev:.2} points at {} mm", at * 1e3);
            assert!((r.indices().fi_9_5 - g.indices().fi_9_5).abs() < 0.5);
            let fines: f64 = s.fines_by_interval.iter().map(|f| f.2).sum();
            assert!((fines - s.fines_mass).abs() < 1e-9 * s.fines_mass);
        }
    }

    #[test]
    fn same_seed_same_list_and_another_seed_another() {
        assert_eq!(sample("fi23", 5), sample("fi23", 5));
        assert_ne!(sample("fi23", 5).particles, sample("fi23", 6).particles);
    }

    #[test]
    fn count_range_and_mass_targets_are_honoured() {
        let g = preset("fi23").unwrap();
        let s = sample_coarse(
            &g,
            &shapes(),
            SampleTarget::Count { min: 400, max: 600 },
            2650.0,
            SeedKey::new(3, 1, "s"),
        )
        .unwrap();
        assert!((400..=600).contains(&s.particles.len()));
        let m = sample_coarse(
            &g,
            &shapes(),
            SampleTarget::CoarseMass(30.0),
            2650.0,
            SeedKey::new(3, 1, "s"),
        )
        .unwrap();
        assert!((m.coarse_mass - 30.0).abs() < 0.3, "{}", m.coarse_mass);
    }

    #[test]
    fn bad_sampling_inputs_are_refused_with_the_value() {
        let g = preset("fi23").unwrap();
        let k = SeedKey::new(1, 0, "s");
        let e = sample_coarse(&g, &shapes(), SampleTarget::CoarseMass(10.0), 0.0, k).unwrap_err();
        assert!(e.to_string().contains("density"), "{e}");
        let e = sample_coarse(&g, &shapes(), SampleTarget::CoarseMass(10.0), -5.0, k).unwrap_err();
        assert!(e.to_string().contains("-5"), "{e}");
        let e = sample_coarse(&g, &[], SampleTarget::CoarseMass(10.0), 2650.0, k).unwrap_err();
        assert!(e.to_string().contains("empty"), "{e}");
        let e = sample_coarse(
            &g,
            &shapes(),
            SampleTarget::Count { min: 10, max: 5 },
            2650.0,
            k,
        )
        .unwrap_err();
        assert!(e.to_string().contains("10..5"), "{e}");
        let fines = Gradation::new("dust", vec![(0.000075, 10.0), (0.00475, 100.0)]).unwrap();
        let e = sample_coarse(&fines, &shapes(), SampleTarget::CoarseMass(10.0), 2650.0, k)
            .unwrap_err();
        assert!(matches!(e, GradingError::NoCoarsePart { .. }), "{e}");
    }
}
