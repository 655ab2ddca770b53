//! The cumulative particle size distribution.

use crate::error::GradingError;
use crate::fouling_index::FoulingIndices;
use crate::sieve::{COARSE_LIMIT_M, SIEVES};

/// A cumulative particle size distribution: percent passing by mass at increasing sizes,
/// interpolated linearly in log(size) between points.
///
/// Invariants (checked by [`Gradation::new`]): at least two points, sizes (metres) positive and
/// strictly increasing, passing within 0..=100 and non-decreasing, and 100 at the largest size.
/// Below the smallest size the passing stays at the smallest point's value: that mass is the
/// pan (material finer than the finest sieve).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Gradation {
    /// Name shown in reports (`fi23`, `arema4a`, a file stem ...).
    pub name: String,
    /// `(size in metres, percent passing)`, increasing in size.
    pub points: Vec<(f64, f64)>,
}

impl Gradation {
    /// The sieve table, the curve's points, the coarse median and the fouling indices as JSON
    /// (`gradation show --json`, Python's `gradation`); sizes in mm, passing in percent.
    pub fn to_json(&self) -> serde_json::Value {
        let sieves: Vec<_> = SIEVES
            .iter()
            .map(|s| {
                serde_json::json!({
                    "sieve": s.label,
                    "size_mm": s.size * 1e3,
                    "passing_percent": self.passing(s.size),
                })
            })
            .collect();
        let points: Vec<_> = self
            .points
            .iter()
            .map(|&(s, p)| serde_json::json!({"size_mm": s * 1e3, "passing_percent": p}))
            .collect();
        serde_json::json!({
            "name": self.name,
            "sieves": sieves,
            "points": points,
            "coarse_median_mm": self.coarse_median().map(|d| d * 1e3),
            "indices": self.indices(),
        })
    }

    /// Builds a gradation from `(size m, % passing)` points in any order, validating it.
    pub fn new(name: impl Into<String>, mut points: Vec<(f64, f64)>) -> Result<Self, GradingError> {
        let name = name.into();
        let bad = |problem: String| GradingError::Invalid {
            name: name.clone(),
            problem,
        };
        if points.len() < 2 {
            return Err(bad(format!(
                "needs at least two sieves, got {}",
                points.len()
            )));
        }
        for &(s, p) in &points {
            if !(s.is_finite() && s > 0.0) {
                return Err(bad(format!("sieve size {} mm is not positive", s * 1e3)));
            }
            // Ballast sieves stop at a few inches; a metre-sized stone fits no container.
            if s > 1.0 {
                return Err(bad(format!(
                    "sieve size {} mm is beyond 1000 mm (a size in the wrong unit?)",
                    s * 1e3
                )));
            }
            if !(p.is_finite() && (0.0..=100.0).contains(&p)) {
                return Err(bad(format!(
                    "percent passing {p} at {} mm is outside 0..100",
                    s * 1e3
                )));
            }
        }
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        for w in points.windows(2) {
            if w[0].0 == w[1].0 {
                return Err(bad(format!("sieve {} mm appears twice", w[0].0 * 1e3)));
            }
            if w[1].1 < w[0].1 {
                return Err(bad(format!(
                    "not monotone: {:.3}% passes {} mm but only {:.3}% passes the larger {} mm",
                    w[0].1,
                    w[0].0 * 1e3,
                    w[1].1,
                    w[1].0 * 1e3
                )));
            }
        }
        let top = *points.last().expect("two points");
        if (top.1 - 100.0).abs() > 1e-9 {
            return Err(bad(format!(
                "the largest sieve ({} mm) must pass 100%, got {}%",
                top.0 * 1e3,
                top.1
            )));
        }
        Ok(Gradation { name, points })
    }

    /// Builds a gradation from masses retained between consecutive sizes.
    ///
    /// `bounds` are sizes in metres from largest to smallest (`n + 1` values for `n` intervals
    /// of `retained`), followed by one more mass in `retained` for the pan below the last bound.
    pub fn from_retained(
        name: impl Into<String>,
        bounds: &[f64],
        retained: &[f64],
    ) -> Result<Self, GradingError> {
        let name = name.into();
        if retained.len() != bounds.len() {
            return Err(GradingError::Invalid {
                name,
                problem: format!(
                    "{} sizes need {} retained masses (intervals plus pan), got {}",
                    bounds.len(),
                    bounds.len(),
                    retained.len()
                ),
            });
        }
        if let Some(m) = retained.iter().find(|m| !(m.is_finite() && **m >= 0.0)) {
            return Err(GradingError::Invalid {
                name,
                problem: format!("retained mass {m} is negative or not a number"),
            });
        }
        let total: f64 = retained.iter().sum();
        if total <= 0.0 {
            return Err(GradingError::Invalid {
                name,
                problem: "total mass is zero".into(),
            });
        }
        // Passing at bounds[i] = everything retained in intervals i.. and the pan.
        let points = bounds
            .iter()
            .enumerate()
            .map(|(i, &s)| {
                // Summation order can overshoot 100 by an ulp; the top passes 100 by definition.
                let p = if i == 0 {
                    100.0
                } else {
                    100.0 * retained[i..].iter().sum::<f64>() / total
                };
                (s, p.min(100.0))
            })
            .collect();
        Self::new(name, points)
    }

    /// Percent passing at `size` metres (log-size interpolation).
    pub fn passing(&self, size: f64) -> f64 {
        let pts = &self.points;
        if size <= pts[0].0 {
            return pts[0].1;
        }
        if size >= pts[pts.len() - 1].0 {
            return 100.0;
        }
        let i = pts.partition_point(|p| p.0 <= size);
        let (s0, p0) = pts[i - 1];
        let (s1, p1) = pts[i];
        let t = (size.ln() - s0.ln()) / (s1.ln() - s0.ln());
        p0 + t * (p1 - p0)
    }

    /// Size (metres) at which `percent` passes, the inverse of [`passing`](Self::passing).
    /// `None` where the curve never reaches it (below the pan) .
    pub fn size_at(&self, percent: f64) -> Option<f64> {
        let pts = &self.points;
        if percent < pts[0].1 || percent > 100.0 {
            return None;
        }
        if percent == pts[0].1 {
            return Some(pts[0].0);
        }
        let i = pts.partition_point(|p| p.1 < percent);
        let (s0, p0) = pts[i - 1];
        let (s1, p1) = pts[i];
        let t = (percent - p0) / (p1 - p0);
        Some((s0.ln() + t * (s1.ln() - s0.ln())).exp())
    }

    /// Largest size (metres): the top sieve, passing 100%.
    pub fn top_size(&self) -> f64 {
        self.points[self.points.len() - 1].0
    }

    /// Percent of the mass coarser than 3/8 in.
    pub fn coarse_percent(&self) -> f64 {
        100.0 - self.passing(COARSE_LIMIT_M)
    }

    /// Median size of the coarse part (metres): the size that halves the mass above 3/8 in.
    pub fn coarse_median(&self) -> Option<f64> {
        let p = self.passing(COARSE_LIMIT_M);
        if p >= 100.0 {
            return None;
        }
        self.size_at(p + 0.5 * (100.0 - p))
    }

    /// Percent passing at every sieve of the standard series, largest first.
    pub fn at_sieves(&self) -> Vec<(f64, f64)> {
        SIEVES
            .iter()
            .map(|s| (s.size, self.passing(s.size)))
            .collect()
    }

    /// The size intervals (metres, `(lo, hi)`) the mass is split into between `lo_limit` and
    /// `hi_limit`: the gradation's own points and the standard sieves inside that range, so
    /// that masses per interval reproduce the curve exactly at every point that defines it.
    pub fn intervals(&self, lo_limit: f64, hi_limit: f64) -> Vec<(f64, f64)> {
        let mut cuts: Vec<f64> = self
            .points
            .iter()
            .map(|p| p.0)
            .chain(SIEVES.iter().map(|s| s.size))
            .filter(|&s| s > lo_limit && s < hi_limit)
            .collect();
        cuts.push(lo_limit);
        cuts.push(hi_limit);
        cuts.sort_by(f64::total_cmp);
        // Customary and exact sieve sizes differ by < 0.5%; one cut stands for both.
        cuts.dedup_by(|a, b| (*a / *b - 1.0).abs() < 5e-3);
        if let Some(last) = cuts.last_mut() {
            *last = hi_limit;
        }
        cuts.windows(2).map(|w| (w[0], w[1])).collect()
    }

    /// Fouling indices of this gradation.
    pub fn indices(&self) -> FoulingIndices {
        FoulingIndices::of(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn g() -> Gradation {
        Gradation::new("t", vec![(0.001, 10.0), (0.01, 50.0), (0.1, 100.0)]).unwrap()
    }

    #[test]
    fn passing_interpolates_in_log_size_and_inverts() {
        let g = g();
        assert!((g.passing(0.01) - 50.0).abs() < 1e-12);
        // Geometric mean of 1 and 10 mm is half way in log size.
        assert!((g.passing((0.001f64 * 0.01).sqrt()) - 30.0).abs() < 1e-9);
        assert_eq!(g.passing(1e-5), 10.0);
        assert_eq!(g.passing(1.0), 100.0);
        for p in [10.0, 20.0, 50.0, 77.0, 100.0] {
            let s = g.size_at(p).unwrap();
            assert!((g.passing(s) - p).abs() < 1e-9);
        }
        assert!(g.size_at(5.0).is_none());
    }

    #[test]
    fn non_monotone_table_is_refused_naming_the_sieves() {
        let e = Gradation::new("bad", vec![(0.001, 60.0), (0.01, 50.0), (0.1, 100.0)])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bad") && e.contains("not monotone") && e.contains("10 mm"),
            "{e}"
        );
        let e = Gradation::new("top", vec![(0.001, 10.0), (0.1, 90.0)])
            .unwrap_err()
            .to_string();
        assert!(e.contains("must pass 100%"), "{e}");
        assert!(Gradation::new("neg", vec![(-0.001, 10.0), (0.1, 100.0)]).is_err());
        assert!(Gradation::new("pct", vec![(0.001, 110.0), (0.1, 100.0)]).is_err());
        assert!(Gradation::new("one", vec![(0.1, 100.0)]).is_err());
        // A sieve beyond a metre is a size in the wrong unit (here 50 m).
        let e = Gradation::new("um", vec![(0.001, 10.0), (50.0, 100.0)])
            .unwrap_err()
            .to_string();
        assert!(e.contains("50000 mm") && e.contains("unit"), "{e}");
        // ... and one of 1e300 m is shown so, not as 304 digits.
        let e = Gradation::new("huge", vec![(0.001, 10.0), (1e300, 100.0)])
            .unwrap_err()
            .to_string();
        assert!(e.contains("sieve size 1e303 mm") && e.len() < 120, "{e}");
        assert!(Gradation::new("ok", vec![(0.001, 10.0), (1.0, 100.0)]).is_ok());
    }

    #[test]
    fn retained_masses_give_cumulative_passing() {
        let g = Gradation::from_retained("r", &[0.1, 0.01, 0.001], &[50.0, 40.0, 10.0]).unwrap();
        assert_eq!(g.points, vec![(0.001, 10.0), (0.01, 50.0), (0.1, 100.0)]);
    }

    #[test]
    fn intervals_cover_the_range_without_gaps() {
        let g = g();
        let iv = g.intervals(COARSE_LIMIT_M, g.top_size());
        assert_eq!(iv.first().unwrap().0, COARSE_LIMIT_M);
        assert_eq!(iv.last().unwrap().1, 0.1);
        assert!(iv.windows(2).all(|w| w[0].1 == w[1].0));
        assert!(iv.iter().all(|(a, b)| b > a));
    }
}
