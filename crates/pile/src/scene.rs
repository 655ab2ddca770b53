//! From a gradation to a settled pile: sample the coarse particles for the layout (a count in
//! the paper layout, a mass from the target depth in the dense one), build the pile, and
//! measure the realised PSD and fouling indices against the target.

use crate::{
    build_pile, coarse_mass_for_depth, CoarseInput, FinesTarget, Layout, Pile, PileConfig,
    PileError,
};
use ballast_core::SeedKey;
use ballast_grading::fouling_index::DEFAULT_COARSE_POROSITY;
use ballast_grading::sampling::{max_deviation, realised};
use ballast_grading::{
    sample_coarse, CoarseSample, FoulingIndices, Gradation, SampleTarget, ShapeDims,
};
use ballast_shapes::Library;
use serde::{Deserialize, Serialize};

/// Deepest dense pile, in median coarse sizes (the paper's piles are about 2 deep): deeper
/// asks for tens of thousands of stones that no container holds.
pub const MAX_DEPTH_LAYERS: f64 = 20.0;

/// Whether `depth_layers` is a depth a dense pile can be built to: more than 0 and at most
/// [`MAX_DEPTH_LAYERS`]. One check for the pile and the dataset config.
pub fn depth_layers_ok(depth_layers: f64) -> bool {
    depth_layers.is_finite() && depth_layers > 0.0 && depth_layers <= MAX_DEPTH_LAYERS
}

/// Everything that decides a scene's pile (with the library), so re-running it gives the
/// same bytes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneSpec {
    /// Target gradation.
    pub gradation: Gradation,
    /// Container layout.
    pub layout: Layout,
    /// Dataset seed.
    pub seed: u64,
    /// Scene index.
    pub scene: u64,
    /// Physics and fines settings (container included).
    pub config: PileConfig,
    /// Paper layout: coarse particle count range.
    pub count: (usize, usize),
    /// Dense layout: target depth in coarse median sizes.
    pub depth_layers: f64,
    /// Dense layout: bulk porosity assumed to turn the depth into a coarse mass. A sizing rule
    /// only: the scene's void contamination uses compacted ballast's porosity, as
    /// `gradation show` does.
    pub coarse_porosity: f64,
}

/// What the published runner (AggreSyn `runners/run_displacement.sh`, `main_displacement.py`)
/// sets per gradation, for the `paper` layout: its five FIs exactly, others interpolated
/// linearly in the 3/8 in. FI (held flat beyond FI 7 and FI 39).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PaperRun {
    /// Coarse particles released (`--num_ballasts`).
    pub coarse: usize,
    /// Small particles dropped on the fines (`--top_fine_num`).
    pub small: usize,
    /// Peak height of the base terrain, m (0 below FI 26.5: the runner lays one for FI30 and
    /// FI39 only, of height 0.05 x scene x P9.5 / 12.5%).
    pub terrain_height: f64,
}

/// The runner's (3/8 in. FI, coarse count, small count) for FI 7, 14, 23, 30, 39.
const RUNNER: [(f64, f64, f64); 5] = [
    (7.0, 600.0, 100.0),
    (14.0, 600.0, 100.0),
    (23.0, 500.0, 200.0),
    (30.0, 450.0, 300.0),
    (39.0, 450.0, 400.0),
];

impl PaperRun {
    /// The runner's settings for `gradation` on a floor `width` m wide.
    pub fn for_gradation(gradation: &Gradation, width: f64) -> Self {
        let fi = FoulingIndices::of(gradation).fi_9_5;
        let lerp = |k: usize| -> f64 {
            let first = RUNNER[0];
            let last = RUNNER[RUNNER.len() - 1];
            let pick = |r: (f64, f64, f64)| if k == 1 { r.1 } else { r.2 };
            if fi <= first.0 {
                return pick(first);
            }
            if fi >= last.0 {
                return pick(last);
            }
            let i = RUNNER
                .iter()
                .position(|r| r.0 > fi)
                .unwrap_or(RUNNER.len() - 1);
            let (a, b) = (RUNNER[i - 1], RUNNER[i]);
            let t = (fi - a.0) / (b.0 - a.0);
            pick(a) + t * (pick(b) - pick(a))
        };
        // 0.05 x scene x P9.5 / 0.125 with P9.5 a fraction: 0.4 x width x P9.5.
        let p9_5 = gradation.passing(ballast_grading::COARSE_LIMIT_M) / 100.0;
        PaperRun {
            coarse: lerp(1).round() as usize,
            small: lerp(2).round() as usize,
            terrain_height: if fi >= 26.5 { 0.4 * width * p9_5 } else { 0.0 },
        }
    }
}

impl SceneSpec {
    /// Defaults for `gradation` in `layout` with `seed`, scene 0. The `paper` layout takes its
    /// counts and terrain from [`PaperRun`].
    pub fn new(gradation: Gradation, layout: Layout, seed: u64) -> Self {
        let mut config = PileConfig::for_layout(layout);
        let mut count = (400, 600);
        if layout == Layout::Paper {
            let run = PaperRun::for_gradation(&gradation, config.container.width);
            count = (run.coarse, run.coarse);
            config.fines.small_count = (run.small, run.small);
            config.terrain_height = run.terrain_height;
        }
        SceneSpec {
            gradation,
            layout,
            seed,
            scene: 0,
            config,
            count,
            depth_layers: 2.0,
            // Below compacted ballast's 0.40, i.e. more rock per depth: a dropped and shaken
            // pile settles looser than track ballast, and at 0.30 its top reaches at least the
            // target depth (measured at 2 layers: fi7 and fi39 2.30 median sizes, arema24 2.25).
            coarse_porosity: 0.30,
        }
    }
}

/// A built scene: the pile plus its sampling and PSD check.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The settled pile.
    pub pile: Pile,
    /// The coarse sample it was built from.
    pub sample: CoarseSample,
    /// What the fines had to weigh.
    pub fines_target: FinesTarget,
    /// Target gradation.
    pub target: Gradation,
    /// Realised gradation of placed particles plus fines.
    pub realised: Gradation,
    /// Largest |realised - target| percent passing over the standard sieves: (sieve m, points).
    pub psd_max_deviation: (f64, f64),
    /// Target indices.
    pub target_indices: FoulingIndices,
    /// Realised indices.
    pub realised_indices: FoulingIndices,
    /// Coarse median size of the target gradation, m.
    pub target_coarse_median: f64,
}

impl SceneSpec {
    /// Checks everything [`build_scene`] would refuse before it samples: the pile settings,
    /// a coarse part in the gradation, the count range or depth. Cheap, so a dataset can check
    /// every gradation's scenes before it writes anything.
    pub fn validate(&self) -> Result<f64, PileError> {
        self.config.validate()?;
        let grad = &self.gradation;
        let median = grad.coarse_median().ok_or_else(|| {
            PileError::Grading(ballast_grading::GradingError::NoCoarsePart {
                name: grad.name.clone(),
                passing: grad.passing(ballast_grading::COARSE_LIMIT_M),
            })
        })?;
        match self.layout {
            Layout::Paper | Layout::Sparse => {
                if self.count.0 == 0 || self.count.0 > self.count.1 {
                    return Err(PileError::InvalidConfig {
                        field: "count",
                        value: format!("{}..{}", self.count.0, self.count.1),
                        reason: "must be a range 1 <= min <= max",
                    });
                }
            }
            Layout::Dense => {
                if !depth_layers_ok(self.depth_layers) {
                    return Err(PileError::InvalidConfig {
                        field: "depth_layers",
                        value: format!("{}", self.depth_layers),
                        reason: "must be more than 0 and at most 20",
                    });
                }
                if !(self.coarse_porosity.is_finite() && (0.0..1.0).contains(&self.coarse_porosity))
                {
                    return Err(PileError::InvalidConfig {
                        field: "coarse_porosity",
                        value: format!("{}", self.coarse_porosity),
                        reason: "must be in [0, 1)",
                    });
                }
            }
        }
        Ok(median)
    }
}

/// Samples and builds the pile of one scene.
pub fn build_scene(lib: &Library, spec: &SceneSpec) -> Result<Scene, PileError> {
    let median = spec.validate()?;
    let dims: Vec<ShapeDims> = lib
        .shapes
        .iter()
        .map(|s| ShapeDims {
            volume: s.morphology.volume,
            b: match spec.layout {
                // The runner sizes every stone by its volume-equivalent diameter, drawn
                // uniform in the sieve interval (`gen_ballast`, `diameter_calculate`), so its
                // stones are about 1.2x our sieve-sized ones and carry 1.75x the volume (and
                // the fines that go with it): the paper layout measures size the same way.
                Layout::Paper => (6.0 * s.morphology.volume / std::f64::consts::PI).cbrt(),
                Layout::Sparse | Layout::Dense => s.morphology.b,
            },
        })
        .collect();
    let grad = &spec.gradation;
    let target = match spec.layout {
        Layout::Paper | Layout::Sparse => SampleTarget::Count {
            min: spec.count.0,
            max: spec.count.1,
        },
        Layout::Dense => SampleTarget::CoarseMass(coarse_mass_for_depth(
            spec.depth_layers * median,
            spec.config.container.area(),
            spec.coarse_porosity,
            spec.config.density,
        )),
    };
    let key = SeedKey::new(spec.seed, spec.scene, "sampling");
    let sample = sample_coarse(grad, &dims, target, spec.config.density, key)?;
    let coarse: Vec<CoarseInput> = sample
        .particles
        .iter()
        .map(|p| CoarseInput {
            shape: p.shape,
            scale: p.scale,
            sieve_size: p.sieve_size,
        })
        .collect();
    let fines_target = FinesTarget {
        mass: sample.fines_mass,
        by_interval: sample.fines_by_interval.clone(),
    };
    let pile = build_pile(
        lib,
        &coarse,
        &fines_target,
        &spec.config,
        SeedKey::new(spec.seed, spec.scene, "pile"),
    )?;
    let (items, fines) = pile.realised_parts(lib, &fines_target);
    let real = realised(&format!("{} (realised)", grad.name), &items, &fines)?;
    let dev = max_deviation(grad, &real);
    Ok(Scene {
        // Void contamination is a field measure of track ballast, so it takes compacted
        // ballast's porosity, not the looser sizing rule above.
        target_indices: FoulingIndices::with_porosities(
            grad,
            spec.config.fines.porosity,
            DEFAULT_COARSE_POROSITY,
        ),
        realised_indices: FoulingIndices::with_porosities(
            &real,
            spec.config.fines.porosity,
            DEFAULT_COARSE_POROSITY,
        ),
        pile,
        sample,
        fines_target,
        target: grad.clone(),
        realised: real,
        psd_max_deviation: dev,
        target_coarse_median: median,
    })
}
