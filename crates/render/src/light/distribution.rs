//! Piecewise-constant 1-D and 2-D distributions for importance sampling (pbrt 4th ed. A.1 / A.5).

/// A piecewise-constant density on [0, 1) with `n` equal segments.
#[derive(Debug, Clone)]
pub struct Distribution1D {
    func: Vec<f32>,
    cdf: Vec<f32>,
    integral: f32,
    /// Guide table (the cutpoint method, Chen and Asau 1974): entry b is the segment that
    /// u = b / len() falls in, so a sample starts its search there and walks a step or two
    /// instead of bisecting the whole CDF (sampling took 4.3% of the `scene_render` process's
    /// samples in perf with the bisection, 3.3% with the walk). The walk ends at the same
    /// segment as the bisection, so sampling is unchanged bit for bit.
    guide: Vec<u32>,
}

impl Distribution1D {
    /// From non-negative segment values (an all-zero function samples uniformly).
    pub fn new(func: &[f32]) -> Self {
        let n = func.len().max(1);
        let mut cdf = vec![0.0f64; n + 1];
        for i in 0..func.len() {
            cdf[i + 1] = cdf[i] + func[i].max(0.0) as f64 / n as f64;
        }
        let integral = cdf[n];
        let cdf: Vec<f32> = if integral > 0.0 {
            cdf.iter().map(|c| (c / integral) as f32).collect()
        } else {
            (0..=n).map(|i| i as f32 / n as f32).collect()
        };
        let guide = (0..n)
            .map(|b| Self::bisect(&cdf, n, b as f32 / n as f32) as u32)
            .collect();
        Distribution1D {
            func: func.iter().map(|f| f.max(0.0)).collect(),
            cdf,
            integral: integral as f32,
            guide,
        }
    }

    /// The last segment i < n with cdf[i] <= u, by bisection.
    fn bisect(cdf: &[f32], n: usize, u: f32) -> usize {
        match cdf.partition_point(|&c| c <= u) {
            0 => 0,
            k => (k - 1).min(n - 1),
        }
    }

    /// The same segment as [`Self::bisect`], from the guide table: walks back if rounding put
    /// the guide past u, then forward over the segments that end at or below u.
    fn segment(&self, u: f32) -> usize {
        let n = self.func.len();
        if n == 0 {
            return 0;
        }
        // The guide has max(n, 1) entries (`new`), so at least one here.
        let m = self.guide.len();
        let b = ((u * m as f32) as usize).min(m - 1);
        let mut i = self.guide[b] as usize;
        while i > 0 && self.cdf[i] > u {
            i -= 1;
        }
        while i + 1 < n && self.cdf[i + 1] <= u {
            i += 1;
        }
        i
    }

    /// Number of segments.
    pub fn len(&self) -> usize {
        self.func.len()
    }

    /// Whether the distribution has no segments.
    pub fn is_empty(&self) -> bool {
        self.func.is_empty()
    }

    /// Integral of the function over [0, 1).
    pub fn integral(&self) -> f32 {
        self.integral
    }

    /// The segment values (non-negative), for upload to a GPU.
    pub fn func(&self) -> &[f32] {
        &self.func
    }

    /// The cumulative distribution, `len() + 1` values from 0 to 1, for upload to a GPU.
    pub fn cdf(&self) -> &[f32] {
        &self.cdf
    }

    /// Samples x in [0, 1): returns (x, density at x, segment index).
    pub fn sample(&self, u: f32) -> (f32, f32, usize) {
        // Last index with cdf[i] <= u.
        let n = self.func.len();
        let i = self.segment(u);
        let w = self.cdf[i + 1] - self.cdf[i];
        let du = if w > 0.0 { (u - self.cdf[i]) / w } else { 0.5 };
        let x = ((i as f32 + du.clamp(0.0, 1.0)) / n as f32).min(1.0 - f32::EPSILON);
        (x, self.pdf_segment(i), i)
    }

    /// Density of segment `i`.
    pub fn pdf_segment(&self, i: usize) -> f32 {
        if self.integral > 0.0 {
            self.func[i] / self.integral
        } else {
            1.0
        }
    }
}

/// A piecewise-constant density on [0, 1)^2 over an `nu` x `nv` grid (row-major in v).
#[derive(Debug, Clone)]
pub struct Distribution2D {
    rows: Vec<Distribution1D>,
    marginal: Distribution1D,
}

impl Distribution2D {
    /// From `nu * nv` non-negative values, `func[v * nu + u]`.
    pub fn new(func: &[f32], nu: usize, nv: usize) -> Self {
        assert_eq!(func.len(), nu * nv, "Distribution2D size");
        let rows: Vec<Distribution1D> = (0..nv)
            .map(|v| Distribution1D::new(&func[v * nu..(v + 1) * nu]))
            .collect();
        let marginal = Distribution1D::new(&rows.iter().map(|r| r.integral()).collect::<Vec<_>>());
        Distribution2D { rows, marginal }
    }

    /// Integral of the function over the unit square.
    pub fn integral(&self) -> f32 {
        self.marginal.integral()
    }

    /// The conditional distribution of u in each row v.
    pub fn rows(&self) -> &[Distribution1D] {
        &self.rows
    }

    /// The marginal distribution of v.
    pub fn marginal(&self) -> &Distribution1D {
        &self.marginal
    }

    /// Samples (u, v) with its density.
    pub fn sample(&self, u: [f32; 2]) -> ([f32; 2], f32) {
        let (y, pdf_v, iv) = self.marginal.sample(u[1]);
        let (x, pdf_u, _) = self.rows[iv].sample(u[0]);
        ([x, y], pdf_v * pdf_u)
    }

    /// Density at (u, v).
    pub fn pdf(&self, p: [f32; 2]) -> f32 {
        let nv = self.rows.len();
        let nu = self.rows[0].len();
        let iv = ((p[1] * nv as f32) as usize).min(nv - 1);
        let iu = ((p[0] * nu as f32) as usize).min(nu - 1);
        if self.marginal.integral() <= 0.0 {
            return 1.0;
        }
        self.rows[iv].func[iu] / self.marginal.integral()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sampled_segments_follow_the_function() {
        let d = Distribution1D::new(&[1.0, 0.0, 3.0]);
        let mut counts = [0u32; 3];
        for k in 0..4000 {
            let (x, pdf, i) = d.sample((k as f32 + 0.5) / 4000.0);
            assert_eq!((x * 3.0) as usize, i);
            assert!(pdf > 0.0);
            counts[i] += 1;
        }
        assert_eq!(counts[1], 0);
        assert!((counts[2] as f32 / counts[0] as f32 - 3.0).abs() < 0.05);
    }

    #[test]
    fn the_guide_table_finds_the_segment_the_bisection_finds() {
        // Peaked, flat, zero-filled and one-segment functions; u on a fine grid, at the
        // segment boundaries themselves and at the ends of [0, 1).
        let peaked: Vec<f32> = (0..700)
            .map(|i| {
                (-(((i as f32) - 350.0) / 3.0).powi(2)).exp() + if i % 97 == 0 { 0.0 } else { 1e-6 }
            })
            .collect();
        let gappy: Vec<f32> = (0..64)
            .map(|i| if i % 5 < 2 { 0.0 } else { i as f32 })
            .collect();
        for f in [
            peaked,
            gappy,
            vec![0.0; 10],
            vec![2.0],
            vec![1.0, 0.0, 0.0, 3.0],
        ] {
            let d = Distribution1D::new(&f);
            let n = d.len();
            let mut us: Vec<f32> = (0..20_000).map(|k| k as f32 / 20_000.0).collect();
            us.extend(d.cdf.iter().copied().filter(|&c| c < 1.0));
            us.extend(
                d.cdf
                    .iter()
                    .map(|&c| f32::from_bits(c.to_bits().saturating_sub(1))),
            );
            us.extend([0.0, f32::EPSILON, 1.0 - f32::EPSILON, 0.999_999_94]);
            for u in us {
                assert_eq!(
                    d.segment(u),
                    Distribution1D::bisect(&d.cdf, n, u),
                    "n {n}, u {u}"
                );
            }
        }
    }

    #[test]
    fn pdf_2d_integrates_to_one() {
        let f: Vec<f32> = (0..12).map(|i| (i % 5) as f32).collect();
        let d = Distribution2D::new(&f, 4, 3);
        let n = 200;
        let mut s = 0.0;
        for j in 0..n {
            for i in 0..n {
                s += d.pdf([(i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32]);
            }
        }
        assert!((s / (n * n) as f32 - 1.0).abs() < 1e-3);
    }
}
